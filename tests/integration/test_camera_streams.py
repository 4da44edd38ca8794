"""End to end through real OpenCV capture: ``aerobelief fly`` against the simulated autopilot, its four
views only the video streams the simulator publishes (``sim.camera_stream``: MJPEG over HTTP for RGB,
16-bit snapshot files for depth and instance ids), read by ``cv2.VideoCapture`` in the companion's
capture threads, as a real rig's would be.

* ``rgbd``: the simulator's ray depth as a 16-bit stream; the demo episode ends in a verified stop.
* ``model``: depth estimated by a tiny random Depth Anything: its scale check must find it untrusted,
  and the flight must stay safe (nothing claimed, no collision, the reason in the flight log).
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from companion.cameras.config import OpenCvCamerasConfig
from companion.cameras.rig import OpenCvCameraRig
from companion.config import MissionConfig, load_mission
from companion.types import VIEW_NAMES, Pose
from sim.camera_stream import READY_MARK
from sim.sitl import DEMO_EPISODE_INDEX, SitlProcess, autopilot_scene_args, free_udp_port, place_episode
from sim.sitl import split_episode as episode_at

from .test_sitl_flights import REPO, aerobelief, assert_flight_dir, jsonl, only_flight_dir, write_mission

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

SPEED = 3.0
"""Camera latency is wall time: the slower the autopilot runs, the less flight it spans."""
FLIGHT_TIMEOUT_S = 260
"""Room for the demo mission's 150 actions: a streamed flight took 84 s for 60 (2026-12-25)."""
DEMO_ACTIONS = load_mission(REPO / "mission_configs" / "demo.yaml").actions.max_actions
"""As many as ``make demo`` has: with 60, 1 streamed flight in 22 ran out of them searching."""
DEPTH_SCALE_M = 0.002
"""2 mm units: the cameras' 100 m range fits in 16 bits (millimetres saturate at 65.5 m)."""


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Streams:
    """Where the running publisher serves the views."""

    http_port: int
    folder: Path

    def view(self, name: str) -> dict[str, Any]:
        """A view of ``extra.cameras.opencv.views``: RGB, depth and ids as the publisher serves them."""
        return {
            "rgb": {"source": f"http://127.0.0.1:{self.http_port}/{name}.mjpg", "api": "ffmpeg"},
            "depth": {
                "source": str(self.folder / f"{name}_depth.png"),
                "snapshot": True,
                "kind": "ray",
                "depth_scale_m": DEPTH_SCALE_M,
            },
            "ids": {"source": str(self.folder / f"{name}_ids.png"), "snapshot": True},
            "mount": {"kind": "gimbal"},
        }


@contextmanager
def streamed_sitl(
    tmp_path: Path, index: int, record: Path | None = None
) -> Iterator[tuple[SitlProcess, Streams]]:
    """The autopilot (collisions with episode ``index``'s scene) and the camera publisher following it
    on the autopilot's ground-station link (keeping what it serves in ``record``); both stopped by
    their PIDs."""
    episode = episode_at(index)
    _, frame, _ = place_episode(episode)
    gcs_port = free_udp_port()
    streams = Streams(free_tcp_port(), tmp_path / "streams")
    with SitlProcess.start(
        tmp_path / "autopilot.log",
        speed=SPEED,
        tlog=tmp_path / "flight.tlog",
        extra_args=autopilot_scene_args(episode, frame),
        gcs_port=gcs_port,
    ) as autopilot:
        log_path = tmp_path / "camera_stream.log"
        with log_path.open("wb") as out:
            args = [
                "--gcs-port", str(gcs_port), "--http-port", str(streams.http_port),
                "--folder", str(streams.folder), "--episode-index", str(index),
                "--depth-scale-m", str(DEPTH_SCALE_M), "--rate", "5",
            ]  # fmt: skip
            args += ["--record", str(record)] if record is not None else []
            proc = subprocess.Popen(
                [sys.executable, "-m", "sim.camera_stream", *args], stdout=out, stderr=subprocess.STDOUT
            )
        try:
            deadline = time.monotonic() + 30
            while READY_MARK not in log_path.read_text():
                assert proc.poll() is None and time.monotonic() < deadline, log_path.read_text()
                time.sleep(0.1)
            yield autopilot, streams
        finally:
            os.kill(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)


def stream_mission(path: Path, streams: Streams, index: int, max_actions: int, depth: dict[str, Any]) -> Path:
    episode = episode_at(index)
    target = {"name": episode.true_name, "size_class": episode.size_class.value}
    target["description"] = episode.description
    opencv = {"views": {name: streams.view(name) for name in VIEW_NAMES}}
    return write_mission(
        path,
        max_actions=max_actions,
        perception={"backend": "sim"},
        extra={
            "flight": {"target": target, "landing": "land"},
            "cameras": {"source": "opencv", "episode_index": index, "opencv": {**opencv, "depth": depth}},
        },
    )


def fly(tmp_path: Path, autopilot: SitlProcess, mission: Path) -> tuple[str, Path]:
    proc = aerobelief(
        "fly", "--connect", autopilot.url, "--mission", str(mission), "--out", str(tmp_path / "out")
    )
    try:
        out, _ = proc.communicate(timeout=FLIGHT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)  # lands
        out, _ = proc.communicate(timeout=60)
        raise AssertionError(f"the flight took longer than {FLIGHT_TIMEOUT_S} s:\n{out}") from None
    assert proc.returncode == 0, out
    return out, only_flight_dir(tmp_path / "out")


def test_rgbd_streams_fly_the_demo_episode_to_a_verified_stop(tmp_path: Path) -> None:
    with streamed_sitl(tmp_path, DEMO_EPISODE_INDEX) as (autopilot, streams):
        mission = stream_mission(
            tmp_path / "rgbd.yaml", streams, DEMO_EPISODE_INDEX, DEMO_ACTIONS, {"source": "rgbd"}
        )
        out, flight = fly(tmp_path, autopilot, mission)
    summary = assert_flight_dir(flight)
    assert summary["runner"] == "fly" and summary["cameras"] == "opencv"
    assert summary["episode_id"] == episode_at(DEMO_EPISODE_INDEX).episode_id
    assert summary["collisions"] == 0 and summary["fence_breaches"] == 0 and summary["landing"] == "landed"
    # A verified stop through the streamed views, not always at the target: in 1 run of 8 with the
    # vehicle's velocity loop of before and 3 of 13 with today's setpoints (2026-12-24), the
    # realistic observer's claim on a look-alike about 28 m from the target was verified, where the
    # flight's wall-clock timing had taken it past that; success rates are the benchmark's to measure.
    assert summary["termination"] == "stop", out
    missing = [e for e in jsonl(flight / "events.jsonl") if e["kind"] == "view_missing"]
    assert len(missing) <= summary["decisions"], missing  # the streams kept up


def replay_the_recording(folder: Path) -> None:
    """What the publisher served, kept as numbered files, plays back through the same rig as live
    cameras (``replay_fps``): every view with depth and ids, the depth exactly one recorded frame's."""
    poses = jsonl(folder / "poses.jsonl")
    assert len(poses) >= 10 and [p["index"] for p in poses] == list(range(len(poses)))
    for name in VIEW_NAMES:
        for kind in ("", "_depth", "_ids"):
            assert len(list(folder.glob(f"{name}{kind}_[0-9]*.*"))) == len(poses)

    def stream(name: str, **options: Any) -> dict[str, Any]:
        return {"source": str(folder / name), "replay_fps": 10.0, **options}

    views = {
        name: {
            "rgb": stream(f"{name}_%06d.jpg"),
            "depth": stream(f"{name}_depth_%06d.png", kind="ray", depth_scale_m=DEPTH_SCALE_M),
            "ids": stream(f"{name}_ids_%06d.png"),
        }
        for name in VIEW_NAMES
    }
    config = OpenCvCamerasConfig.model_validate({"views": views, "depth": {"source": "rgbd"}})
    rig = OpenCvCameraRig(config, MissionConfig().cameras)
    try:
        assert all(why is None for why in rig.open().values())
        frames = asyncio.run(rig.capture(Pose(**poses[-1]["pose"]))).frames
    finally:
        rig.close()
    assert set(frames) == set(VIEW_NAMES)
    front = frames["front"]
    assert front.instance_id is not None and front.instance_id.shape == front.depth_m.shape
    units = np.nan_to_num(front.depth_m / DEPTH_SCALE_M, nan=0.0)
    recorded = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted(folder.glob("front_depth_*.png"))]
    assert any(np.abs(units - r).max() < 0.5 for r in recorded)  # the served depth, bit for bit


def test_model_depth_from_a_random_model_is_untrusted_and_the_flight_stays_safe(tmp_path: Path) -> None:
    from tests.vlm.tiny_depth_anything import build_tiny_depth_anything

    checkpoint = build_tiny_depth_anything(tmp_path / "tiny-depth-anything")
    depth = {"source": "model", "model": {"checkpoint_dir": str(checkpoint)}}
    # The publisher also records here (not in the rgbd flight, whose frame rate it would lower).
    with streamed_sitl(tmp_path, DEMO_EPISODE_INDEX, tmp_path / "recording") as (autopilot, streams):
        mission = stream_mission(tmp_path / "model.yaml", streams, DEMO_EPISODE_INDEX, 6, depth)
        out, flight = fly(tmp_path, autopilot, mission)
    summary = assert_flight_dir(flight)
    assert summary["depth_source"] == "model"
    assert summary["collisions"] == 0 and summary["fence_breaches"] == 0 and summary["landing"] == "landed"
    assert summary["outcome"] != "success", out  # nothing verified on depth nobody trusts
    # Untrusted depth is unknown, never free: no translation passes the collision check, so the
    # vehicle only turns in place until its actions run out.
    actions = {d["action"] for d in jsonl(flight / "decisions.jsonl")}
    assert actions <= {"rotate_left", "rotate_right", "stop"}, actions
    assert summary["termination"] in ("step_limit", "aborted"), summary
    events = jsonl(flight / "events.jsonl")
    trust = [e for e in events if e["kind"] == "depth_trust"]
    assert trust and trust[0]["trusted"] is False and trust[0]["note"], events
    assert "model depth trusted: False" in out
    replay_the_recording(tmp_path / "recording")
