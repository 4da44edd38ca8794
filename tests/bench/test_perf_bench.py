"""`aerobelief perf bench`: the step breakdown sees every part, and timing an episode changes nothing."""

from __future__ import annotations

import json

import pytest

from companion.cli import main
from companion.config import MissionConfig
from sim.bench import runner
from sim.bench.episodes import generate_episodes
from sim.bench.perf import PARTS, StepTimers, perf_bench
from sim.bench.runner import simulate_episode, to_json

pytestmark = pytest.mark.render

MISSION = MissionConfig.model_validate({"actions": {"max_actions": 25}})
TOLERANCE_MS = 0.05
"""Rounding of the reported means (3 decimals each) summed over the parts."""


def _check_breakdown(one: dict) -> None:
    parts = one["parts_ms"]
    assert set(parts) == {*PARTS, "unaccounted"}
    for name, stats in parts.items():
        assert stats["mean"] >= -TOLERANCE_MS and stats["median"] >= -TOLERANCE_MS, (name, stats)
        assert 0.0 <= stats.get("share", 0.0) <= 1.0 + 1e-3, (name, stats)
    accounted = sum(parts[p]["mean"] for p in PARTS)
    assert accounted <= one["step_ms"]["mean"] + TOLERANCE_MS
    assert accounted + parts["unaccounted"]["mean"] == pytest.approx(one["step_ms"]["mean"], abs=TOLERANCE_MS)
    assert parts["render"]["mean"] > 0 and parts["agent_step"]["mean"] > 0
    assert {"belief", "planner"} <= set(one["decision_parts_ms"])
    assert one["episodes_per_s"] > 0 and one["steps_per_s"] > 0


def test_step_timers_see_every_decision_and_leave_the_record_as_it_was() -> None:
    ep = generate_episodes(1, seed=77)[0]
    plain = simulate_episode(ep, "aerobelief", MISSION, "vlm-realistic").record
    timers = StepTimers()
    timed = simulate_episode(ep, "aerobelief", MISSION, "vlm-realistic", instrument=timers.attach).record
    assert to_json(timed) == to_json(plain)
    decisions = plain["steps"] + (plain["termination"] == "stop")
    assert len(timers.steps) == decisions
    for step in timers.steps:
        assert all(step.get(p, 0.0) >= 0.0 for p in PARTS), step
        assert sum(step.get(p, 0.0) for p in PARTS) <= step["step"] + 1e-6
        assert step["render"] > 0 and step["agent_step"] > 0
    # The cached renderer is the renderer again, not the timing wrapper.
    assert all(type(r).__name__ != "_TimedRenderer" for r in runner._renderers.values())
    assert len(timers.decision_parts["belief"]) == decisions


def test_perf_bench_breakdown_and_pooled_throughput() -> None:
    res = perf_bench(episodes=2, workers=2, mission=MISSION, scaling=(1, 2))
    assert (res["episodes"], res["workers"], res["agent"], res["observer"]) == (
        2,
        2,
        "aerobelief",
        "vlm-realistic",
    )
    _check_breakdown(res["one_process"])
    assert res["pooled"]["episodes_per_s"] > 0 and res["pooled"]["efficiency"] > 0
    assert res["pooled"]["records_identical"] is True
    scaling = res["scaling"]
    assert scaling["executor"] == "process" and [r["workers"] for r in scaling["runs"]] == [1, 2]
    one, two = scaling["runs"]
    assert one["efficiency"] == 1.0 and "gain_per_added_worker" not in one
    assert two["gain_per_added_worker"] == pytest.approx(2 * two["efficiency"] - 1.0, abs=2e-4)
    assert all(r["records_identical"] is True and r["episodes_per_s"] > 0 for r in scaling["runs"])
    assert res["machine"]["cpus"] >= 1
    json.dumps(res, allow_nan=False)


@pytest.mark.slow
def test_perf_bench_command_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["perf", "bench", "--scaling", "2,1"])
    assert "increasing worker counts" in capsys.readouterr().err
    assert main(["perf", "bench", "--episodes", "2", "--workers", "2", "--json"]) == 0
    captured = capsys.readouterr()
    res = json.loads(captured.out)
    assert set(res) >= {"episodes", "workers", "agent", "observer", "one_process", "pooled", "machine"}
    _check_breakdown(res["one_process"])
    assert res["pooled"]["records_identical"] is True
    assert "perf bench: episode 2/2" in captured.err
