"""The vlm-default error rates hold over many draws (binomial tolerance of 4.5 sigma)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from companion.types import CameraFrame, DistanceBand, MatchType, Pose, SemanticRole, ViewObservation
from sim.observer import SimulatedObserver

from .scenes import (
    CATALOGUE,
    BoxSpec,
    assert_rate,
    make_observer,
    make_scene,
    profile,
    render,
    replays,
)

N = 1500
NO_HALLUCINATION = profile(hallucination={"probability": 0.0})
PRIOR = NO_HALLUCINATION.band.typical_diameter_m


def _observe_many(obs: SimulatedObserver, frame: CameraFrame, n: int = N) -> list[ViewObservation]:
    return [obs.observe_sync(f, obs.target, obs.cue) for f in replays(frame, n)]


def _claims(observations: list[ViewObservation]) -> list[ViewObservation]:
    return [o for o in observations if o.match.is_target_specific]


def _cube_at_size(
    size_deg: float, edge_m: float = 1.0, size_px: int = 256
) -> tuple[SimulatedObserver, CameraFrame]:
    """A cube on the ground, centred on the ray of the central pixel's centre, at the distance where
    its apparent size is ``size_deg`` (so that even a sub-pixel cube covers a pixel centre)."""
    distance = edge_m * math.sqrt(3.0) / 2.0 / math.tan(math.radians(size_deg) / 2.0)
    half_px = 0.5 / (size_px / 2.0)  # half a pixel in tangent units at 90 deg field of view
    ray = np.array([half_px, half_px, 1.0]) / math.sqrt(1.0 + 2.0 * half_px**2)
    scene = make_scene(
        [BoxSpec("fire_hydrant", distance * ray[2], distance * ray[0], edge_m, edge_m, edge_m)]
    )
    obs = make_observer(scene, 2, NO_HALLUCINATION)
    frame = render(scene, Pose(0.0, 0.0, -(edge_m / 2.0 + distance * ray[1]), 0.0), size=size_px)
    assert obs.apparent_size_deg(frame, 2) == pytest.approx(size_deg, rel=1e-6)
    return obs, frame


@pytest.mark.parametrize("size_deg", [0.45, 2.25, 8.0])
def test_detection_probability_curve(size_deg: float) -> None:
    obs, frame = _cube_at_size(size_deg, edge_m=0.3 if size_deg < 1 else 1.0)
    assert frame.instance_id is not None and (frame.instance_id == 32).any(), "target must have pixels"
    fraction = obs.visible_fraction(frame, 2)
    assert fraction >= 0.9
    ramp = min(1.0, max(0.0, (size_deg - 0.5) / 3.5))
    hits = sum(o.match.is_target_specific for o in _observe_many(obs, frame))
    assert_rate(hits, N, 0.9 * ramp * fraction)


def test_detections_split_exact_strong_with_confidence_and_cues() -> None:
    obs, frame = _cube_at_size(8.0)
    claims = _claims(_observe_many(obs, frame))
    assert_rate(sum(o.match is MatchType.EXACT for o in claims), len(claims), 0.6)
    conf = np.array([o.confidence for o in claims])
    assert conf.min() >= 0.6 and conf.max() <= 0.95 and conf.min() < 0.62 and conf.max() > 0.93
    cues = CATALOGUE["fire_hydrant"].verification_cues
    all_met = [o.verification_cues_met == cues for o in claims]
    assert_rate(sum(all_met), len(claims), 0.85)
    for o in claims:
        assert set(o.verification_cues_met) <= set(cues)
        assert o.role is SemanticRole.CANONICAL_TARGET


def _partly_hidden(hidden_share: float) -> tuple[SimulatedObserver, CameraFrame]:
    x = (hidden_share - 0.5) / 1.9
    wall = BoxSpec("building", 5.0, (x - 2.0) / 2.0, 0.1, x + 2.0, 3.0)
    scene = make_scene([BoxSpec("fire_hydrant", 10.0, 0.0, 1.0, 1.0, 1.0), wall])
    obs = make_observer(scene, 2, NO_HALLUCINATION)
    return obs, render(scene, Pose(0.0, 0.0, -0.5, 0.0), size=128)


def test_half_hidden_target_meets_cues_less_often() -> None:
    obs, frame = _partly_hidden(0.6)
    fraction = obs.visible_fraction(frame, 2)
    assert 0.3 <= fraction < 0.5
    observations = _observe_many(obs, frame)
    claims = _claims(observations)
    assert_rate(len(claims), N, 0.9 * fraction)
    cues = CATALOGUE["fire_hydrant"].verification_cues
    assert_rate(sum(o.verification_cues_met == cues for o in claims), len(claims), 0.4)
    assert all(o.role is SemanticRole.CANONICAL_TARGET for o in claims)


def test_mostly_hidden_target_is_claimed_as_component_half_the_time() -> None:
    obs, frame = _partly_hidden(0.8)
    fraction = obs.visible_fraction(frame, 2)
    assert 0.05 < fraction < 0.3
    claims = _claims(_observe_many(obs, frame, 3000))
    assert_rate(sum(o.role is SemanticRole.COMPONENT for o in claims), len(claims), 0.5)
    roles = {o.role for o in claims}
    assert roles == {SemanticRole.COMPONENT, SemanticRole.CANONICAL_TARGET}


def _confuser_scene(
    distance_m: float,
    category: str = "mailbox",
    size: tuple[float, float, float] = (0.6, 0.6, 1.3),
    yaw_deg: float = 0.0,
) -> tuple[SimulatedObserver, CameraFrame]:
    """The confuser ahead at ``distance_m``; the target stands behind the camera (yaw 0: out of view)."""
    scene = make_scene(
        [BoxSpec("fire_hydrant", -30.0, 0.0, 1.0, 1.0, 1.0), BoxSpec(category, distance_m, 0.0, *size)]
    )
    obs = make_observer(scene, 2, NO_HALLUCINATION)
    return obs, render(scene, Pose(0.0, 0.0, -1.0, yaw_deg), size=256)


def test_confuser_claim_rates() -> None:
    obs, frame = _confuser_scene(15.0)
    assert obs.apparent_size_deg(frame, 3) >= 1.0
    observations = _observe_many(obs, frame, 3000)
    matches = Counter(o.match for o in observations)
    assert_rate(matches[MatchType.EXACT], 3000, 0.05)
    assert_rate(matches[MatchType.STRONG_SEMANTIC], 3000, 0.25)
    claims = _claims(observations)
    cues = CATALOGUE["fire_hydrant"].verification_cues
    assert_rate(sum(o.verification_cues_met != cues for o in claims), len(claims), 0.8)
    conf = np.array([o.confidence for o in claims])
    assert conf.min() >= 0.5 and conf.max() <= 0.85
    # A claimed confuser is not also listed as a mailbox; unclaimed it is.
    assert all("mailbox" not in o.visible_objects for o in claims)
    assert all("mailbox" in o.visible_objects for o in observations if o.match is MatchType.NONE)


def test_small_confuser_is_never_claimed() -> None:
    obs, frame = _confuser_scene(45.0, "bollard", (0.4, 0.4, 0.4))
    assert frame.instance_id is not None and (frame.instance_id == 48).any()
    assert obs.apparent_size_deg(frame, 3) < 1.0
    assert not _claims(_observe_many(obs, frame, 500))


def _implied_band(size_deg: float, diameter_m: float) -> DistanceBand:
    implied = diameter_m / 2.0 / math.tan(math.radians(size_deg) / 2.0)
    return DistanceBand.NEAR if implied < 15 else DistanceBand.MID if implied < 40 else DistanceBand.FAR


@pytest.mark.parametrize(("distance_m", "implied", "nearer"), [(85.0, "far", "mid"), (40.0, "mid", "near")])
def test_big_target_band_is_one_step_too_near_in_40_percent(
    distance_m: float, implied: str, nearer: str
) -> None:
    scene = make_scene([BoxSpec("grain_silo", distance_m, 0.0, 10.0, 10.0, 20.0)])
    obs = make_observer(scene, 2, NO_HALLUCINATION)
    frame = render(scene, Pose(0.0, 0.0, -10.0, 0.0), size=128)
    assert _implied_band(obs.apparent_size_deg(frame, 2), PRIOR.big) == implied
    claims = _claims(_observe_many(obs, frame))
    bands = Counter(o.band for o in claims)
    assert set(bands) == {DistanceBand(implied), DistanceBand(nearer)}
    assert_rate(bands[DistanceBand(nearer)], len(claims), 0.4)
    assert all(o.stop_ready == (o.band is DistanceBand.NEAR) for o in claims)


def test_small_target_band_follows_apparent_size_not_range() -> None:
    # A 2 m cube (3.5 m diagonal) is larger than the small-class prior: it looks nearer than it is.
    scene = make_scene([BoxSpec("fire_hydrant", 18.0, 0.0, 2.0, 2.0, 2.0)])
    obs = make_observer(scene, 2, NO_HALLUCINATION)
    frame = render(scene, Pose(0.0, 0.0, -1.0, 0.0), size=128)
    assert _implied_band(obs.apparent_size_deg(frame, 2), PRIOR.small) is DistanceBand.NEAR
    claims = _claims(_observe_many(obs, frame, 200))
    assert claims and all(o.band is DistanceBand.NEAR and o.stop_ready for o in claims)


def test_hallucination_rate_and_points() -> None:
    scene = make_scene([BoxSpec("fire_hydrant", -30.0, 0.0, 1.0, 1.0, 1.0)])
    obs = make_observer(scene, 2)
    frame = render(scene, Pose(0.0, 0.0, -3.0, 0.0), size=128)
    observations = _observe_many(obs, frame, 4000)
    claims = _claims(observations)
    assert_rate(len(claims), 4000, 0.02)
    assert all(o.match is MatchType.STRONG_SEMANTIC for o in claims)
    assert frame.instance_id is not None
    for o in claims:
        assert o.target_point_uv is not None and o.target_box_uv is not None
        col, row = int(o.target_point_uv[0] * 128), int(o.target_point_uv[1] * 128)
        assert frame.instance_id[row, col] != 0
        u0, v0, u1, v1 = o.target_box_uv
        assert u0 <= o.target_point_uv[0] <= u1 and v0 <= o.target_point_uv[1] <= v1
    assert all(o.visible_objects == () for o in observations)


def test_supportive_object_gives_weak_contextual_half_the_time() -> None:
    scene = make_scene(
        [BoxSpec("fire_hydrant", -30.0, 0.0, 1.0, 1.0, 1.0), BoxSpec("bench", 10.0, 0.0, 0.6, 2.0, 0.8)]
    )
    obs = make_observer(scene, 2, NO_HALLUCINATION)
    frame = render(scene, Pose(0.0, 0.0, -2.0, 0.0), size=128)
    observations = _observe_many(obs, frame, 2000)
    weak = [o for o in observations if o.match is MatchType.WEAK_CONTEXTUAL]
    assert_rate(len(weak), 2000, 0.5)
    assert len(weak) + sum(o.match is MatchType.NONE for o in observations) == 2000
    assert frame.instance_id is not None
    for o in weak:
        assert o.role is SemanticRole.ADJACENT_OBJECT and not o.stop_ready and o.verification_cues_met == ()
        assert o.target_point_uv is not None
        col, row = int(o.target_point_uv[0] * 128), int(o.target_point_uv[1] * 128)
        window = frame.instance_id[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3]
        assert (window == 48).any()
    assert all("bench" in o.scene_categories and "bench" in o.visible_objects for o in observations)


def test_supportive_scene_kind_gives_weak_contextual_without_a_point() -> None:
    scene = make_scene([BoxSpec("fire_hydrant", -30.0, 0.0, 1.0, 1.0, 1.0)], kind="city_street")
    obs = make_observer(scene, 2, NO_HALLUCINATION)
    frame = render(scene, Pose(0.0, 0.0, -2.0, 0.0), size=64)
    observations = _observe_many(obs, frame, 1000)
    weak = [o for o in observations if o.match is MatchType.WEAK_CONTEXTUAL]
    assert_rate(len(weak), 1000, 0.5)
    assert all(o.target_point_uv is None and o.band is DistanceBand.UNKNOWN for o in weak)
    assert all(o.scene_categories == ("city_street", "grass") for o in observations)


def test_similarity_is_highest_for_a_large_visible_target() -> None:
    def mean_similarity(obs: SimulatedObserver, frame: CameraFrame) -> float:
        return float(np.mean([o.similarity for o in _observe_many(obs, frame, 200)]))

    big_obs, big = _cube_at_size(15.0)
    small_obs, small = _cube_at_size(2.0)
    conf_obs, conf = _confuser_scene(8.0)
    empty_obs, empty = _confuser_scene(8.0, yaw_deg=90.0)
    s_big, s_small = mean_similarity(big_obs, big), mean_similarity(small_obs, small)
    s_conf, s_empty = mean_similarity(conf_obs, conf), mean_similarity(empty_obs, empty)
    assert s_big > s_conf > s_empty
    assert s_big > s_small > s_empty
    assert 0.1 < s_empty < 0.2
