"""The benchmark runner: records, resume, executors, error isolation."""

from __future__ import annotations

import json
import os
import signal
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from companion.config import ConfigError, MissionConfig
from sim.bench import runner
from sim.bench.episodes import generate_episodes
from sim.bench.runner import episode_path, load_records, run_bench

pytestmark = pytest.mark.render

MISSION = MissionConfig.model_validate({"actions": {"max_actions": 25}})


@pytest.fixture(scope="module")
def episodes():
    return generate_episodes(3, seed=77)


def _records(out: Path, agent: str) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out / agent / "episodes").glob("*.json"))]


def test_records_summary_and_resume(tmp_path: Path, episodes) -> None:
    res = run_bench(["aerobelief"], episodes, tmp_path, MISSION, progress=False)
    s = res.summaries["aerobelief"]
    assert s["episodes"] == 3 and s["episodes_run"] == 3
    on_disk = json.loads((tmp_path / "aerobelief" / "summary.json").read_text())
    assert on_disk["sr"] == s["sr"]
    for key in (
        "agent",
        "episodes",
        "sr",
        "osr",
        "spl",
        "collision_rate",
        "stop_precision",
        "max_cov",
        "termination",
        "by_size",
        "wall_s",
        "episodes_per_s",
    ):
        assert key in on_disk
    rec = load_records(tmp_path, "aerobelief")[0]
    assert rec["termination"] in ("stop", "collision", "step_limit")
    assert rec["trajectory"][0] == rec["start_pose"]
    assert all("reason" in a and "action" in a for a in rec["actions"])
    assert "object_name" not in json.dumps(rec["cue"])
    # Resume skips what is on disk.
    again = run_bench(["aerobelief"], episodes, tmp_path, MISSION, resume=True, progress=False)
    assert again.summaries["aerobelief"]["episodes_run"] == 0
    assert again.summaries["aerobelief"]["episodes_per_s"] == 0.0  # the rate counts this run only
    assert again.summaries["aerobelief"]["sr"] == s["sr"]


def test_identical_records_across_executors(tmp_path: Path, episodes) -> None:
    run_bench(["aerobelief", "random"], episodes, tmp_path / "a", MISSION, workers=1, progress=False)
    run_bench(["aerobelief", "random"], episodes, tmp_path / "b", MISSION, workers=2, progress=False)
    run_bench(
        ["aerobelief", "random"],
        episodes,
        tmp_path / "c",
        MISSION,
        workers=2,
        progress=False,
        executor_factory=lambda n: ThreadPoolExecutor(max_workers=n),
    )
    for agent in ("aerobelief", "random"):
        a = _records(tmp_path / "a", agent)
        assert a == _records(tmp_path / "b", agent) == _records(tmp_path / "c", agent)


def test_a_crash_in_one_episode_is_recorded_and_the_run_goes_on(
    tmp_path: Path, episodes, monkeypatch
) -> None:
    real = runner.simulate_episode
    bad = episodes[1].episode_id

    def flaky(ep, *args, **kwargs):
        if ep.episode_id == bad:
            raise RuntimeError("renderer exploded")
        return real(ep, *args, **kwargs)

    monkeypatch.setattr(runner, "simulate_episode", flaky)
    res = run_bench(["aerobelief"], episodes, tmp_path, MISSION, progress=False)
    err = json.loads(episode_path(tmp_path, "aerobelief", bad).read_text())
    assert err["termination"] == "error" and "renderer exploded" in err["error"]
    failed = res.summaries["aerobelief"]
    assert failed["episodes"] == 3 and failed["finished"] == 2 and failed["errors"] == 1
    assert err["target"]["size_class"] == episodes[1].size_class.value  # counted in its stratum
    # Resume runs the failed episode again and leaves the finished ones alone.
    monkeypatch.setattr(runner, "simulate_episode", real)
    again = run_bench(["aerobelief"], episodes, tmp_path, MISSION, resume=True, progress=False)
    assert again.summaries["aerobelief"]["episodes_run"] == 1
    assert again.summaries["aerobelief"]["episodes"] == 3 and again.summaries["aerobelief"]["errors"] == 0


def test_ctrl_c_in_one_process_lets_the_running_episode_write_its_record(
    tmp_path: Path, episodes, monkeypatch
) -> None:
    real = runner.simulate_episode

    def interrupted(ep, *args, **kwargs):
        if ep.episode_id == episodes[0].episode_id:
            os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C lands while the first episode flies
        return real(ep, *args, **kwargs)

    monkeypatch.setattr(runner, "simulate_episode", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_bench(["aerobelief"], episodes, tmp_path, MISSION, progress=False)
    records = _records(tmp_path, "aerobelief")
    assert [r["episode_id"] for r in records] == [episodes[0].episode_id]
    assert records[0]["termination"] != "error"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_unknown_agent_is_refused(tmp_path: Path, episodes) -> None:
    with pytest.raises(ConfigError, match="known agents: aerobelief"):
        run_bench(["nope"], episodes, tmp_path, MISSION, progress=False)


@pytest.mark.slow
def test_ray_executor_gives_the_same_records(tmp_path: Path, episodes) -> None:
    pytest.importorskip("ray")
    from sim.bench.ray_executor import ray_executor_factory

    run_bench(["aerobelief"], episodes[:2], tmp_path / "local", MISSION, workers=1, progress=False)
    run_bench(
        ["aerobelief"],
        episodes[:2],
        tmp_path / "ray",
        MISSION,
        workers=2,
        progress=False,
        executor_factory=ray_executor_factory(None),
    )
    assert _records(tmp_path / "local", "aerobelief") == _records(tmp_path / "ray", "aerobelief")
