"""The episode reader on real UAV-ON records (tests/data: 61 records from the public harness)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from sim.bench.episodes import EpisodeError, episode_from_uavon, parse_size, read_episodes, write_episodes

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "uavon_sample_episodes.json"


def test_reads_every_real_record_as_is() -> None:
    res = read_episodes(SAMPLE)
    assert len(res.episodes) == 61 and res.rejected == []
    for e in res.episodes:
        assert e.true_name == e.true_name.strip() and e.description == e.description.strip()
        spec = e.target_spec()
        # The simulator's internal actor id must never reach the agent.
        assert "SM_" not in repr(spec) and not hasattr(spec, "object_name")
    first = res.episodes[0]
    assert first.true_name == "MonkeyBars" and first.size_dims_m == (2.0, 0.5) and first.footprint_m2 == 1.0
    assert first.start_pose.yaw_deg == pytest.approx(149.9, abs=0.1)


def test_bad_record_reported_with_id_and_reason(tmp_path: Path) -> None:
    data = json.loads(SAMPLE.read_text())
    bad = copy.deepcopy(data[0])
    bad["episode_id"] = "bad-1"
    bad["size"] = "tiny"
    del data[1]["pose"]
    path = tmp_path / "eps.json"
    path.write_text(json.dumps([*data, bad]))
    res = read_episodes(path)
    assert len(res.episodes) == 60
    assert any("bad-1" in r and "size" in r for r in res.rejected)
    assert any("pose" in r for r in res.rejected)


def test_round_trip(tmp_path: Path) -> None:
    eps = read_episodes(SAMPLE).episodes
    out = tmp_path / "eps.json.gz"
    write_episodes(eps, out)
    again = read_episodes(out).episodes
    assert [e.episode_id for e in again] == [e.episode_id for e in eps]
    for a, b in zip(eps, again, strict=True):
        assert a.target_ned == b.target_ned and a.size_class == b.size_class
        assert a.start_pose.yaw_deg == pytest.approx(b.start_pose.yaw_deg, abs=1e-6)


def test_size_strings() -> None:
    assert parse_size(" small(2.0*0.5=1.0 squares)")[1] == (2.0, 0.5)
    assert parse_size("large(10*6=60 squares)")[0].value == "big"
    with pytest.raises(EpisodeError, match="size"):
        episode_from_uavon({"episode_id": "z", "size": "huge"})
