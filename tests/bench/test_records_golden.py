"""Speed work must not change what an episode does: a sample of records against stored digests.

The sample spans four scenes (one of each kind in turn), the full method and a baseline under the
benchmark's default observer, and one episode under stereo sensor realism. The digests are the
sha256 of the record as the runner writes it. An intended change of behaviour regenerates them:

    AEROBELIEF_UPDATE_GOLDEN=1 python -m pytest tests/bench/test_records_golden.py

and the commit that does so says why the records changed.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from companion.config import MissionConfig
from sim.bench.episodes import episode_at
from sim.bench.runner import simulate_episode, to_json

pytestmark = [pytest.mark.render, pytest.mark.slow]

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "records_golden.json"
SAMPLE: tuple[tuple[int, str, str], ...] = (
    *((index, agent, "exact") for index in (0, 30, 60, 90) for agent in ("aerobelief", "vanilla")),
    (55, "aerobelief", "stereo"),
)
"""(dev episode index, agent, sensor realism)."""


def _digests() -> dict[str, str]:
    mission = MissionConfig()
    out = {}
    for index, agent, realism in SAMPLE:
        record = simulate_episode(
            episode_at(index, "dev"), agent, mission, "vlm-realistic", realism=realism
        ).record
        out[f"dev-{index}/{agent}/{realism}"] = hashlib.sha256(to_json(record).encode()).hexdigest()
    return out


def test_sample_records_are_byte_identical_to_the_stored_ones() -> None:
    digests = _digests()
    if os.environ.get("AEROBELIEF_UPDATE_GOLDEN") == "1":
        GOLDEN.write_text(json.dumps(digests, indent=2) + "\n", encoding="utf-8")
    stored = json.loads(GOLDEN.read_text(encoding="utf-8"))
    changed = sorted(k for k in stored.keys() | digests.keys() if stored.get(k) != digests.get(k))
    assert not changed, f"records changed: {changed} (see this file's docstring if that is intended)"


def test_views_kept_for_poses_met_again_change_no_record(monkeypatch: pytest.MonkeyPatch) -> None:
    from sim.bench import runner

    episode, mission = episode_at(30, "dev"), MissionConfig()  # 32 of its 150 steps meet a pose again
    kept = to_json(simulate_episode(episode, "aerobelief", mission, "vlm-realistic").record)
    monkeypatch.setattr(runner, "BENCH_VIEW_CACHE_SETS", 0)
    monkeypatch.setattr(runner, "_renderers", {})
    rendered = to_json(simulate_episode(episode, "aerobelief", mission, "vlm-realistic").record)
    assert kept == rendered
