"""Replay of flight logs and benchmark episode records into frames and a video."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from companion.telemetry.config import ReplayConfig
from companion.telemetry.records import committed_world, hotspots_world
from companion.telemetry.replay import load_flight, replay

from .helpers import read_image

TARGET_BGR = (91, 158, 46)
HOT_BGR = (32, 176, 255)


def step_record(step: int, north_m: float) -> dict[str, Any]:
    return {
        "step": step,
        "pose": {"north_m": north_m, "east_m": 0.0, "down_m": -10.0, "yaw_deg": 0.0},
        "achieved": {"north_m": north_m + 5.0, "east_m": 0.0, "down_m": -10.0, "yaw_deg": 0.0},
        "action": "forward",
        "reason": "committed region ahead, the long way round to test the wrapping of reasons",
        "proposal": "forward",
        "planner": "structured",
        "gating": "sparse",
        "coverage": 0.1 * step,
        "observations": [{"view": "front", "match": "exact", "confidence": 0.9, "band": "mid"}],
        "hotspots": [{"bearing_deg": 0.0, "distance_m": 20.0, "score": 0.8, "evidence": 0.5}],
        "guidance": {"bin": [0, 2], "status": "keep", "action": "forward", "score": 0.7},
    }


def episode_record(tmp_path: Path, steps: int = 4) -> Path:
    record = {
        "episode_id": "ep-7",
        "agent": "aerobelief",
        "start_pose": {"north_m": 0.0, "east_m": 0.0, "down_m": -10.0, "yaw_deg": 0.0},
        "target": {"name": "crate", "position_ned": [35.0, 10.0, 0.0]},
        "termination": "stop",
        "metrics": {"success": True},
        "actions": [step_record(k, 5.0 * k) for k in range(steps)],
    }
    path = tmp_path / "ep-7.json"
    path.write_text(json.dumps(record))
    return path


def test_records_place_hotspots_and_the_committed_bin_in_the_world() -> None:
    rec = step_record(0, 10.0)
    rec["pose"]["yaw_deg"] = 90.0  # facing east: ahead is +east
    (h,) = hotspots_world(rec)
    assert (round(h.north_m, 6), round(h.east_m, 6)) == (10.0, 20.0)
    c = committed_world(rec, bin_size_m=10.0)
    assert c is not None and (round(c.north_m, 6), round(c.east_m, 6)) == (10.0, 20.0)  # row 0: 2 bins ahead
    rec["guidance"]["bin"] = [2, 4]  # two bins right of the UAV
    c = committed_world(rec, bin_size_m=10.0)
    assert c is not None and (round(c.north_m, 6), round(c.east_m, 6)) == (-10.0, 0.0)
    rec["guidance"]["status"] = "none"
    assert committed_world(rec, 10.0) is None


def test_an_episode_record_becomes_frames_with_target_and_hotspots(tmp_path: Path) -> None:
    result = replay(episode_record(tmp_path), tmp_path / "out")
    assert [p.name for p in result.frames] == [f"frame_{k:04d}.png" for k in range(4)]
    frame = read_image(result.frames[-1])
    cfg = ReplayConfig()
    assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0
    map_area = frame[:, : cfg.map_px]
    assert np.any(np.all(map_area == TARGET_BGR, axis=-1)), "target star"
    assert np.any(np.all(map_area == HOT_BGR, axis=-1)), "hotspots"
    # No saved views for an episode: the side panel holds text only, its lower half stays empty.
    side = frame[cfg.map_px // 2 :, cfg.map_px + 1 :]
    assert len(np.unique(side.reshape(-1, 3), axis=0)) == 1
    if result.video is not None:
        cap = cv2.VideoCapture(str(result.video))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4
        cap.release()


def test_the_trajectory_grows_frame_by_frame(tmp_path: Path) -> None:
    result = replay(episode_record(tmp_path, steps=6), tmp_path / "out", video=False)
    assert result.video is None
    white = [int(np.sum(np.all(read_image(p) == (245, 238, 232), axis=-1))) for p in result.frames]
    assert all(b > a for a, b in itertools.pairwise(white)), white


def test_inputs_that_are_not_flights_are_refused(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"decisions\.jsonl"):
        load_flight(tmp_path)
    bad = tmp_path / "x.json"
    bad.write_text("{}")
    with pytest.raises(ValueError, match="not an episode record"):
        load_flight(bad)
