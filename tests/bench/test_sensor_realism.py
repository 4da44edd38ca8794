"""`aerobelief bench --realism` (sim.bench.sensor_realism): the agent's depth, height and pose err like
a real sensor suite's, the simulator, the observer and the metrics stay true, and ``exact`` changes
nothing."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.cli import build_parser
from companion.config import ConfigError, MissionConfig
from companion.geometry import tf_camera_to_world, unit_rays
from companion.types import Action, ActionSteps, CameraIntrinsics, Pose
from sim.bench import runner
from sim.bench.episodes import generate_episodes
from sim.bench.kinematic import KinematicVehicle
from sim.bench.runner import load_records, run_bench, simulate_episode, to_json
from sim.bench.sensor_realism import (
    EXACT,
    PRESETS,
    STEREO,
    DriftingVehicle,
    RealismRig,
    TrueFrameObserver,
    degrade_depth,
    preset,
    realism_rngs,
)
from sim.render import SimCameraRig

pytestmark = pytest.mark.render

MISSION = MissionConfig.model_validate({"actions": {"max_actions": 25}})
K = CameraIntrinsics.from_fov(256, 256, 90.0)
# Depth noise only: no holes, so every pixel can be compared with the truth.
NOISE_ONLY = dataclasses.replace(STEREO, hole_fraction=0.0, edge_jump=0.0, blob_rate=0.0)


@pytest.fixture(scope="module")
def episodes():
    return generate_episodes(3, seed=77)


def _scene_and_renderer(episode: Any) -> tuple[Any, Any]:
    scene = runner._scene(episode.scene_seed, episode.scene_kind)
    return scene, runner._renderer(episode.scene_seed, episode.scene_kind, MISSION.cameras, False)


def test_presets_and_cli_choices_agree() -> None:
    assert EXACT.is_exact and not STEREO.is_exact and not PRESETS["monocular"].is_exact
    assert preset("exact") is EXACT
    with pytest.raises(ConfigError, match="unknown sensor realism"):
        preset("lidar")
    bench = ["bench", "--agent", "aerobelief", "--split", "dev", "--out", "o"]
    assert build_parser().parse_args(bench).realism == "exact"
    for name in PRESETS:
        assert build_parser().parse_args([*bench, "--realism", name]).realism == name
    with pytest.raises(SystemExit):
        build_parser().parse_args([*bench, "--realism", "lidar"])
    # An errored episode's record names its realism too, for --resume.
    err = runner.error_record(
        generate_episodes(1, seed=77)[0], "aerobelief", ValueError("x"), "vlm-default", "stereo"
    )
    assert runner._realism_of(err) == "stereo"
    assert runner._realism_of({"episode_id": "e"}) == "exact"


def test_exact_is_the_run_without_the_option(episodes) -> None:
    ep = episodes[0]
    plain = simulate_episode(ep, "aerobelief", MISSION, "vlm-default").record
    exact = simulate_episode(ep, "aerobelief", MISSION, "vlm-default", realism="exact").record
    assert to_json(plain) == to_json(exact)
    assert "sensor_realism" not in exact


def test_stereo_depth_error_grows_with_range_as_stereo_does(episodes) -> None:
    ep = episodes[0]
    _, renderer = _scene_and_renderer(ep)
    pose = ep.start_pose
    truth = renderer.render(pose).frames["front"]
    got, max_range = degrade_depth(
        truth.depth_m, truth.depth_intrinsics, truth.max_range_m, NOISE_ONLY, np.random.default_rng(1)
    )
    assert max_range == STEREO.range_limit_m
    true = truth.depth_m.astype(np.float64)
    hit = true < 38.0
    z = true * unit_rays(truth.depth_intrinsics)[..., 2]
    rel = (got - true) / true
    sigmas = []
    for lo, hi in ((2.0, 10.0), (10.0, 20.0), (20.0, 35.0)):
        sel = hit & (true >= lo) & (true < hi)
        assert sel.sum() > 200, f"too few pixels between {lo} and {hi} m"
        sigmas.append(float(np.std(rel[sel])))
        # sigma_z / z = z sigma_d / (f B), the same relative error along the ray.
        expected = float(np.mean(z[sel])) * STEREO.disparity_sigma_px / (STEREO.focal_px * STEREO.baseline_m)
        assert 0.6 * expected < sigmas[-1] < 1.6 * expected
    assert sigmas[0] < sigmas[1] < sigmas[2]
    assert not np.isnan(got).any()


def test_range_limit_reads_far_and_unfilled_holes_are_nan() -> None:
    rng = np.random.default_rng(2)
    depth = np.full((256, 256), 25.0, np.float32)
    depth[:, :64] = 55.0  # a surface beyond the 40 m limit
    depth[:32] = 100.0  # sky (the renderer's far)
    depth[200:, 200:] = np.nan  # unknown stays unknown
    got, limit = degrade_depth(depth, K, 100.0, NOISE_ONLY, rng)
    assert limit == 40.0
    assert np.all(got[:32] == 40.0) and np.all(got[40:190, :60] == 40.0)
    assert np.isnan(got[200:, 200:]).all() and not np.isnan(got[:190]).any()
    # Without filling, the random holes are NaN at their share; with it only the blobs stay NaN.
    raw = dataclasses.replace(NOISE_ONLY, hole_fraction=0.03, hole_fill_px=0)
    got, _ = degrade_depth(np.full((256, 256), 25.0, np.float32), K, 100.0, raw, rng)
    assert 0.025 < np.isnan(got).mean() < 0.035
    filled = dataclasses.replace(raw, hole_fill_px=2)
    got, _ = degrade_depth(np.full((256, 256), 25.0, np.float32), K, 100.0, filled, rng)
    assert not np.isnan(got).any()
    blob = dataclasses.replace(filled, blob_rate=1.0)
    got, _ = degrade_depth(np.full((256, 256), 25.0, np.float32), K, 100.0, blob, rng)
    assert np.isnan(got).sum() >= math.pi * 4**2 * 0.5
    # Occlusion edges lose their match; the conservative fill gives them the nearer side's depth.
    edge = np.full((256, 256), 30.0, np.float32)
    edge[:, 128:] = 8.0
    got, _ = degrade_depth(edge, K, 100.0, dataclasses.replace(NOISE_ONLY, edge_jump=0.1), rng)
    assert np.all(got[:, 127] < 9.0)


def _drift_after(scene: Any, start: Pose, actions: int, seed: int) -> tuple[float, DriftingVehicle]:
    vehicle = DriftingVehicle(KinematicVehicle(scene, start, ActionSteps()), STEREO, realism_rngs(seed)[1])
    for i in range(actions):
        asyncio.run(vehicle.execute(Action.FORWARD if i % 4 else Action.ROTATE_RIGHT))
    return vehicle.drift_m(), vehicle


def test_pose_drift_grows_with_actions_and_the_estimate_follows_the_commands(episodes) -> None:
    ep = episodes[0]
    scene, _ = _scene_and_renderer(ep)
    # Far above everything: nothing to hit.
    start = dataclasses.replace(ep.start_pose, down_m=ep.start_pose.down_m - 300.0)
    short = [_drift_after(scene, start, 8, s)[0] for s in range(12)]
    long = [_drift_after(scene, start, 48, s)[0] for s in range(12)]
    assert np.sqrt(np.mean(np.square(long))) > 1.8 * np.sqrt(np.mean(np.square(short))) > 0.0
    _, vehicle = _drift_after(scene, start, 48, 0)
    est, true = vehicle.estimate, vehicle.true_pose
    # The estimate is dead reckoning of the commands; the truth went elsewhere.
    reckoned = start
    from companion.types import commanded_pose

    for i in range(48):
        reckoned = commanded_pose(reckoned, Action.FORWARD if i % 4 else Action.ROTATE_RIGHT, ActionSteps())
    assert est == reckoned
    assert true.horizontal_distance_to(est.north_m, est.east_m) > 0.05
    state = asyncio.run(vehicle.state())
    assert state.pose == est and not state.collided
    true_agl = true.up_m - float(scene.ground_up_m(true.north_m, true.east_m))
    assert state.altitude_agl_m != true_agl
    assert abs(state.altitude_agl_m - true_agl) < 5 * (0.3 + 0.02 * true_agl)
    assert asyncio.run(vehicle.state()).altitude_agl_m == state.altitude_agl_m  # one reading per instant


class _Recorder:
    def __init__(self) -> None:
        self.frames: list[Any] = []

    async def observe(self, frame: Any, target: Any, cue: Any) -> Any:
        self.frames.append(frame)
        return None


def test_the_observer_sees_the_true_frames_the_agent_a_degraded_copy(episodes) -> None:
    ep = episodes[0]
    scene, renderer = _scene_and_renderer(ep)
    start = dataclasses.replace(ep.start_pose, down_m=ep.start_pose.down_m - 300.0)
    _, vehicle = _drift_after(scene, start, 12, 3)
    rig = RealismRig(
        SimCameraRig(renderer, clock_us=lambda: vehicle.clock_us), vehicle, STEREO, np.random.default_rng(4)
    )
    estimate, true = vehicle.estimate, vehicle.true_pose
    views = asyncio.run(rig.capture(estimate))
    assert views.pose == estimate
    inner = _Recorder()
    observer = TrueFrameObserver(inner, rig)
    truth = renderer.render(true)
    mounts = {m.name: m for m in renderer.rig.mounts}
    for name, frame in views.frames.items():
        asyncio.run(observer.observe(frame, ep.target_spec(), None))
        seen = inner.frames[-1]
        assert seen is not frame
        np.testing.assert_array_equal(seen.depth_m, truth.frames[name].depth_m)
        np.testing.assert_allclose(seen.tf_camera_to_world, tf_camera_to_world(true, mounts[name]))
        np.testing.assert_allclose(
            frame.tf_camera_to_world, tf_camera_to_world(estimate, mounts[name]), atol=1e-9
        )
        assert not np.array_equal(frame.depth_m, seen.depth_m, equal_nan=True)
        assert frame.max_range_m == STEREO.range_limit_m


def test_stereo_episodes_stay_safe_are_scored_on_the_truth_and_resume_checks_the_realism(
    tmp_path: Path, episodes
) -> None:
    res = run_bench(["aerobelief"], episodes, tmp_path, MISSION, progress=False, realism="stereo")
    s = res.summaries["aerobelief"]
    assert s["collision_rate"] == 0.0 and s["sensor_realism"] == "stereo"
    records = load_records(tmp_path, "aerobelief")
    moved = False
    for rec in records:
        assert rec["termination"] in ("stop", "step_limit"), rec["termination"]
        assert rec["metrics"]["collision"] == 0.0
        assert rec["sensor_realism"]["preset"] == "stereo"
        assert rec["trajectory"][0] == rec["start_pose"]
        # The trajectory is the true one: the step poses (the agent's estimate) differ from it.
        for step, after in zip(rec["actions"][1:], rec["trajectory"][1:], strict=False):
            moved |= step["pose"] != after
        assert rec["sensor_realism"]["max_drift_m"] >= rec["sensor_realism"]["final_drift_m"]
    assert moved
    # Deterministic per episode.
    again = simulate_episode(episodes[0], "aerobelief", MISSION, "vlm-default", realism="stereo").record
    first = json.loads((tmp_path / "aerobelief" / "episodes" / f"{episodes[0].episode_id}.json").read_text())
    assert json.loads(to_json(again)) == first
    with pytest.raises(ConfigError, match="--realism stereo"):
        run_bench(["aerobelief"], episodes, tmp_path, MISSION, resume=True, progress=False)
    kept = run_bench(
        ["aerobelief"], episodes, tmp_path, MISSION, resume=True, progress=False, realism="stereo"
    )
    assert kept.summaries["aerobelief"]["episodes_run"] == 0
