"""What holds for every view: only visible things are reported, points lie on the claimed pixels,
draws replay exactly, and the oracle never errs."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import numpy.typing as npt
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.geometry import DEFAULT_MOUNTS
from companion.types import CameraFrame, DistanceBand, MatchType, Pose, SemanticRole, ViewObservation
from sim.observer import SimulatedObserver

from .scenes import CATALOGUE, BoxSpec, make_observer, make_scene, object_image, profile, render, target_spec

SCENE = make_scene(
    [
        BoxSpec("fire_hydrant", 12.0, 6.0, 0.8, 0.8, 1.1),  # 2: the target
        BoxSpec("mailbox", 8.0, -5.0, 0.6, 0.6, 1.3),  # 3: confuser
        BoxSpec("fire_hydrant", -9.0, 10.0, 0.8, 0.8, 1.1),  # 4: same category, not the target
        BoxSpec("bench", -6.0, -8.0, 0.6, 2.0, 0.8),  # 5: supportive context
        BoxSpec("building", 25.0, -20.0, 10.0, 12.0, 9.0),  # 6
        BoxSpec("tree", -20.0, -15.0, 2.0, 2.0, 7.0),  # 7
        BoxSpec("car", 3.0, 18.0, 4.5, 1.8, 1.5),  # 8
    ]
)
TARGET = target_spec("fire_hydrant")
CLAIMABLE = {2, 3, 4}
SIZE = 96

poses = st.builds(
    Pose,
    north_m=st.floats(-30.0, 30.0),
    east_m=st.floats(-30.0, 30.0),
    down_m=st.floats(-25.0, -0.5),
    yaw_deg=st.floats(-180.0, 180.0),
)


def _near_mask(mask: npt.NDArray[np.bool_], uv: tuple[float, float], jitter_px: int) -> bool:
    """Whether the normalised point lies within ``jitter_px`` pixels of a pixel of ``mask``."""
    h, w = mask.shape
    col, row = int(uv[0] * w), int(uv[1] * h)
    return bool(
        mask[
            max(row - jitter_px, 0) : row + jitter_px + 1, max(col - jitter_px, 0) : col + jitter_px + 1
        ].any()
    )


def _bbox(mask: npt.NDArray[np.bool_]) -> tuple[float, float, float, float]:
    h, w = mask.shape
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return (cols[0] / w, rows[0] / h, (cols[-1] + 1) / w, (rows[-1] + 1) / h)


def _check_view(obs: SimulatedObserver, frame: CameraFrame, o: ViewObservation, hallucinations: bool) -> None:
    objects = object_image(frame)
    visible = {int(i) for i in np.unique(objects)} - {0, 1}
    categories = {SCENE.objects[i - 2].category for i in visible}
    assert set(o.visible_objects) <= categories - {"fire_hydrant"}
    surfaces = {"grass"} if (objects == 1).any() else set()
    assert set(o.scene_categories) <= {SCENE.kind} | surfaces | categories
    assert set(o.verification_cues_met) <= set(CATALOGUE["fire_hydrant"].verification_cues)
    assert 0.0 <= o.confidence <= 1.0 and o.similarity is not None and 0.0 <= o.similarity <= 1.0
    jitter = obs.profile.pointing.jitter_px
    if o.match is MatchType.NONE:
        assert o.target_point_uv is None and not o.stop_ready
        return
    assert o.stop_ready == (o.match.is_target_specific and o.band is DistanceBand.NEAR)
    if o.match.is_target_specific:
        claimed = [i for i in CLAIMABLE & visible if _near_mask(objects == i, o.target_point_uv, jitter)]  # type: ignore[arg-type]
        if claimed and o.target_box_uv in [_bbox(objects == i) for i in claimed]:
            return
        assert hallucinations, f"claim not on a claimable object: {o}"
        assert o.target_point_uv is not None and _near_mask(objects != 0, o.target_point_uv, 0)
        return
    assert o.match is MatchType.WEAK_CONTEXTUAL and not o.stop_ready
    if o.role is SemanticRole.ADJACENT_OBJECT:
        assert 5 in visible and o.target_point_uv is not None
        assert _near_mask(objects == 5, o.target_point_uv, jitter)
        assert o.target_box_uv == _bbox(objects == 5)


@settings(max_examples=40, deadline=None)
@given(pose=poses, seed=st.integers(0, 2**32))
def test_only_visible_objects_are_reported_and_points_lie_on_claimed_pixels(pose: Pose, seed: int) -> None:
    # Confusers claimed far more often than the default so that the point checks get exercised.
    prof = profile(hallucination={"probability": 0.0}, confusers={"strong_probability": 0.6})
    obs = make_observer(SCENE, 2, prof, seed)
    for mount in DEFAULT_MOUNTS:
        frame = render(SCENE, pose, mount.name, size=SIZE)
        for _ in range(3):
            _check_view(obs, frame, obs.observe_sync(frame, TARGET, obs.cue), hallucinations=False)


@settings(max_examples=25, deadline=None)
@given(pose=poses, seed=st.integers(0, 2**32))
def test_default_profile_reports_only_what_is_visible(pose: Pose, seed: int) -> None:
    prof = profile(hallucination={"probability": 0.3})
    obs = make_observer(SCENE, 2, prof, seed)
    for mount in DEFAULT_MOUNTS:
        frame = render(SCENE, pose, mount.name, size=SIZE)
        _check_view(obs, frame, obs.observe_sync(frame, TARGET, obs.cue), hallucinations=True)


def _true_band(range_m: float) -> DistanceBand:
    return DistanceBand.NEAR if range_m < 15 else DistanceBand.MID if range_m < 40 else DistanceBand.FAR


@settings(max_examples=40, deadline=None)
@given(pose=poses)
def test_oracle_never_errs(pose: Pose) -> None:
    obs = make_observer(SCENE, 2, "oracle")
    cues = CATALOGUE["fire_hydrant"].verification_cues
    for mount in DEFAULT_MOUNTS:
        frame = render(SCENE, pose, mount.name, size=SIZE)
        o = obs.observe_sync(frame, TARGET, obs.cue)
        _check_view(obs, frame, o, hallucinations=False)
        has_pixels = bool((object_image(frame) == 2).any())
        detectable = (
            has_pixels and obs.apparent_size_deg(frame, 2) >= 0.5 and obs.visible_fraction(frame, 2) >= 0.1
        )
        if not detectable:
            assert not o.match.is_target_specific
            continue
        assert o.match is MatchType.EXACT and o.role is SemanticRole.CANONICAL_TARGET
        assert o.verification_cues_met == cues
        cam = frame.tf_camera_to_world[:3, 3]
        assert o.band is _true_band(math.dist(cam, (12.0, 6.0, -0.55)))
        assert o.target_point_uv is not None and (_near_mask(object_image(frame) == 2, o.target_point_uv, 0))


def _episode(obs: SimulatedObserver) -> list[ViewObservation]:
    out = []
    for step in range(12):
        pose = Pose(-20.0 + 3.0 * step, 2.0 * step, -2.0 - step, 20.0 * step)
        for mount in DEFAULT_MOUNTS:
            frame = render(SCENE, pose, mount.name, size=64, timestamp_us=1_000_000 * step)
            out.append(asyncio.run(obs.observe(frame, TARGET, obs.cue)))
    return out


def test_same_seed_replays_identically_and_seeds_differ() -> None:
    prof = profile(hallucination={"probability": 0.3}, confusers={"strong_probability": 0.6})
    first = _episode(make_observer(SCENE, 2, prof, seed=7))
    assert first == _episode(make_observer(SCENE, 2, prof, seed=7))
    assert first != _episode(make_observer(SCENE, 2, prof, seed=8))


def test_draws_of_one_view_do_not_depend_on_other_views() -> None:
    pose = Pose(0.0, 0.0, -3.0, 30.0)
    front = render(SCENE, pose, "front", size=64, timestamp_us=5)
    left = render(SCENE, pose, "left", size=64, timestamp_us=5)
    a = make_observer(SCENE, 2, seed=3)
    b = make_observer(SCENE, 2, seed=3)
    alone = [a.observe_sync(front, TARGET, a.cue) for _ in range(20)]
    mixed = []
    for _ in range(20):
        b.observe_sync(left, TARGET, b.cue)
        mixed.append(b.observe_sync(front, TARGET, b.cue))
    assert alone == mixed


def test_without_a_cue_no_cues_are_met() -> None:
    obs = make_observer(SCENE, 2, "oracle")
    frame = render(SCENE, Pose(0.0, 6.0, -1.0, 0.0), size=SIZE)
    o = obs.observe_sync(frame, TARGET, None)
    assert o.match is MatchType.EXACT and o.verification_cues_met == ()
