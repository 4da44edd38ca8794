"""Layer update rules of C1: decay, caps, max aggregation, admission, persistence, occlusion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from companion.belief.config import BeliefConfig
from companion.testing import Box
from companion.types import DistanceBand, MatchType, ParseStatus, ViewObservation, ViewSet

from .scenes import (
    ALTITUDE_M,
    POST,
    claim,
    east_of_cells,
    make_map,
    north_of_cells,
    nothing_seen,
    point_at,
    pose,
    views,
)


def _post_claim(
    vs: ViewSet, match: MatchType = MatchType.EXACT, confidence: float = 0.9
) -> dict[str, ViewObservation]:
    uv = point_at(vs, "front", POST.north_m - POST.half_north_m, POST.east_m, 1.5)
    return {"front": claim("front", match, confidence, DistanceBand.MID, uv)}


def test_intuition_decays_by_gamma_and_clears_below_tau() -> None:
    cfg = BeliefConfig()
    bm = make_map(cfg)
    vs = views(pose())
    bm.update(vs, {"front": claim("front", MatchType.WEAK_CONTEXTUAL, 1.0)}, {})
    # Unlocalised weak claim inside its band: Delta = alpha_I(weak) * kappa * flat weight.
    delta = cfg.alpha_intuition.weak_contextual * cfg.unlocalised_weight_intuition
    assert bm.intuition.max() == pytest.approx(cfg.gamma * delta, rel=1e-6)
    previous = bm.intuition.copy()
    for _ in range(60):
        bm.update(vs, {}, {})
        expected = previous * np.float32(cfg.gamma)
        expected[expected < cfg.tau_clear] = 0.0
        np.testing.assert_allclose(bm.intuition, expected, rtol=1e-6)
        assert not ((bm.intuition > 0) & (bm.intuition < cfg.tau_clear)).any()
        previous = bm.intuition.copy()
    assert not bm.intuition.any()


@pytest.mark.parametrize(
    ("overrides", "layer", "expected"),
    [
        ({"delta_cap_intuition": 0.3}, "intuition", 0.95 * 0.3),
        ({"intuition_cap": 0.2}, "intuition", 0.95 * 0.2),
        ({"delta_cap_evidence": 0.4}, "evidence", 0.4),
        ({"evidence_cap": 0.3}, "evidence", 0.3),
    ],
)
def test_caps_bound_one_contribution_and_the_stored_value(
    overrides: dict[str, float], layer: str, expected: float
) -> None:
    cfg = BeliefConfig(gamma=0.95, **overrides)
    bm = make_map(cfg)
    vs = views(pose(), [POST])
    for _ in range(3):
        bm.update(vs, _post_claim(vs, confidence=1.0), {})
        assert float(getattr(bm, layer).max()) == pytest.approx(expected, rel=1e-6)


def test_same_observation_twice_does_not_raise_a_value() -> None:
    vs = views(pose(), [POST])
    obs = _post_claim(vs)
    once = make_map()
    once.update(vs, obs, {})
    twice = make_map()
    twice.update(vs, obs, {})
    twice.update(vs, obs, {})
    np.testing.assert_array_equal(twice.evidence, once.evidence)
    np.testing.assert_allclose(twice.intuition, once.intuition, rtol=1e-6)


def test_two_views_with_the_same_contribution_are_max_aggregated() -> None:
    vs = views(pose(), [POST])
    obs = _post_claim(vs)["front"]
    twin_frame = dataclasses.replace(vs["front"], name="twin")
    doubled = ViewSet(vs.pose, {"front": vs["front"], "twin": twin_frame}, vs.timestamp_us)
    single = make_map()
    single.update(vs, {"front": obs}, {})
    both = make_map()
    info = both.update(doubled, {"front": obs, "twin": dataclasses.replace(obs, view="twin")}, {})
    assert info.evidence_views == ("front", "twin")
    np.testing.assert_array_equal(both.evidence, single.evidence)
    np.testing.assert_array_equal(both.intuition, single.intuition)


def test_weaker_later_claim_keeps_the_stronger_evidence() -> None:
    vs = views(pose(), [POST])
    bm = make_map()
    bm.update(vs, _post_claim(vs, confidence=0.95), {})
    strong = bm.evidence.copy()
    bm.update(vs, _post_claim(vs, confidence=0.7), {})
    np.testing.assert_array_equal(bm.evidence, strong)


def test_evidence_persists_after_the_target_leaves_view_while_intuition_decays() -> None:
    bm = make_map()
    vs = views(pose(), [POST])
    bm.update(vs, _post_claim(vs), {})
    evidence = bm.evidence.copy()
    intuition = bm.intuition.copy()
    assert evidence.any()
    claimed = intuition > 0
    away = views(pose(yaw_deg=180.0), [POST])
    for _ in range(5):
        bm.update(away, nothing_seen(), {})
    np.testing.assert_array_equal(bm.evidence, evidence)
    assert (bm.intuition[claimed] < intuition[claimed]).all()


@pytest.mark.parametrize("with_point", [False, True])
def test_nothing_is_written_behind_an_occluding_wall(with_point: bool) -> None:
    wall = Box(20.0, 0.0, 0.5, 30.0, 0.0, 3.0 * ALTITUDE_M)
    behind = (
        north_of_cells(make_map()) > wall.north_m + wall.half_north_m + BeliefConfig().surface_tolerance_m
    )

    def run(boxes: list[Box]) -> tuple[np.ndarray, np.ndarray]:
        bm = make_map()
        vs = views(pose(), boxes)
        point = (0.5, 0.45) if with_point else None
        bm.update(vs, {"front": claim("front", MatchType.EXACT, 0.9, DistanceBand.FAR, point)}, {})
        return bm.intuition, bm.evidence

    open_i, open_e = run([])
    assert open_i[behind].any() and open_e[behind].any()  # the far claim does land far without the wall
    walled_i, walled_e = run([wall])
    assert not walled_i[behind].any()
    assert not walled_e[behind].any()


def test_point_claim_is_localised_at_the_surface_it_points_at() -> None:
    bm = make_map()
    vs = views(pose(), [POST])
    bm.update(vs, _post_claim(vs), {})
    i, j = np.unravel_index(np.argmax(bm.evidence), bm.shape)
    north, east = bm.cell_to_world(i, j)
    assert abs(north - (POST.north_m - POST.half_north_m)) < 2.0
    assert abs(east - POST.east_m) < 2.0


def test_weak_contextual_never_enters_evidence() -> None:
    bm = make_map()
    vs = views(pose(), [POST])
    info = bm.update(vs, _post_claim(vs, MatchType.WEAK_CONTEXTUAL, 1.0), {})
    assert info.evidence_views == () and info.evidence_cells == 0
    assert not bm.evidence.any()
    assert bm.intuition.any()


def test_confidence_below_tau_evidence_never_enters_evidence() -> None:
    cfg = BeliefConfig()
    vs = views(pose(), [POST])
    below = make_map(cfg)
    below.update(vs, _post_claim(vs, confidence=cfg.tau_evidence - 0.01), {})
    assert not below.evidence.any()
    assert below.intuition.any()
    at = make_map(cfg)
    at.update(vs, _post_claim(vs, confidence=cfg.tau_evidence), {})
    assert at.evidence.any()


def test_failed_observations_write_nothing() -> None:
    bm = make_map()
    vs = views(pose(), [POST])
    obs = dataclasses.replace(_post_claim(vs)["front"], parse_status=ParseStatus.TIMEOUT)
    info = bm.update(vs, {"front": obs}, {"front": 1.0})
    assert info.intuition_cells == 0 and not bm.intuition.any() and not bm.evidence.any()


def test_scene_prior_is_small_bounded_and_needs_eta() -> None:
    cfg = BeliefConfig()
    vs = views(pose())
    low = make_map(cfg)
    low.update(vs, nothing_seen(), {"front": cfg.scene_prior_eta - 0.01})
    assert not low.intuition.any()
    bm = make_map(cfg)
    for _ in range(20):
        info = bm.update(vs, nothing_seen(), {"front": 1.0})
    assert info.prior_views == ("front",) and info.intuition_views == ()
    assert 0 < bm.intuition.max() <= cfg.scene_prior_weight
    assert bm.intuition.max() < cfg.alpha_intuition.weak_contextual * cfg.unlocalised_weight_intuition
    assert not bm.evidence.any()


def test_none_views_attenuate_near_intuition_but_never_evidence() -> None:
    cfg = BeliefConfig()
    vs = views(pose(), [Box(12.0, 0.0, 0.5, 0.5, 0.0, 2.0)])
    near_claim = {
        "front": claim(
            "front", MatchType.EXACT, 0.9, DistanceBand.NEAR, point_at(vs, "front", 11.5, 0.0, 1.0)
        )
    }

    def after_one_more_step(obs: dict[str, ViewObservation]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        bm = make_map(cfg)
        bm.update(vs, near_claim, {})
        before, evidence = bm.intuition.copy(), bm.evidence.copy()
        bm.update(vs, obs, {})
        np.testing.assert_array_equal(bm.evidence, evidence)
        return before, bm.intuition, evidence

    failed = {"front": ViewObservation.empty("front")}
    before, decayed, _ = after_one_more_step(failed)
    expected = before * np.float32(cfg.gamma)
    expected[expected < cfg.tau_clear] = 0.0
    np.testing.assert_allclose(decayed, expected, rtol=1e-6)
    before, attenuated, evidence = after_one_more_step(nothing_seen())
    assert (attenuated <= decayed).all()
    assert (attenuated < decayed).any()
    assert evidence.any()


def test_downward_view_writes_into_its_footprint_around_the_point() -> None:
    bm = make_map()
    vs = views(pose())
    uv = point_at(vs, "down", 4.0, -3.0, 0.0)
    info = bm.update(vs, {"down": claim("down", MatchType.STRONG_SEMANTIC, 0.9, DistanceBand.NEAR, uv)}, {})
    assert info.evidence_views == ("down",)
    written = bm.evidence > 0
    half_footprint = ALTITUDE_M + bm.resolution_m  # 90 degree field of view straight down
    assert (np.abs(north_of_cells(bm)[written]) <= half_footprint).all()
    assert (np.abs(east_of_cells(bm)[written]) <= half_footprint).all()
    i, j = np.unravel_index(np.argmax(bm.evidence), bm.shape)
    north, east = bm.cell_to_world(i, j)
    assert np.hypot(north - 4.0, east + 3.0) <= 1.5


def test_a_tower_shadows_only_the_bearings_behind_it() -> None:
    tower = Box(20.0, 0.0, 1.0, 4.0, 0.0, 3.0 * ALTITUDE_M)
    bm = make_map()
    vs = views(pose(), [tower], size=128)
    bm.update(vs, {"front": claim("front", MatchType.EXACT, 0.9, DistanceBand.FAR)}, {})
    north, east = bm.cell_centers()
    bearing = np.degrees(np.arctan2(east, north))
    far = np.hypot(north, east) > 45.0
    shadow = far & (np.abs(bearing) < 6.0)
    beside = far & (np.abs(bearing) > 20.0) & (np.abs(bearing) < 40.0)
    assert not bm.evidence[shadow].any() and not bm.intuition[shadow].any()
    assert (bm.evidence[beside & (np.hypot(north, east) < 95.0)] > 0).all()


def test_unlocalised_claim_is_flat_and_lower_over_the_whole_field_of_view() -> None:
    cfg = BeliefConfig()
    bm = make_map(cfg)
    bm.update(views(pose()), {"front": claim("front", MatchType.EXACT, 1.0, DistanceBand.MID)}, {})
    north, east = bm.cell_centers()
    bearing, range_m = np.degrees(np.arctan2(east, north)), np.hypot(north, east)
    in_band = (range_m > 16.0) & (range_m < 39.0) & (np.abs(bearing) < 43.0)
    np.testing.assert_allclose(
        bm.evidence[in_band], cfg.alpha_evidence.exact * cfg.unlocalised_weight_evidence
    )
    np.testing.assert_allclose(
        bm.intuition[in_band],
        cfg.gamma * cfg.alpha_intuition.exact * cfg.unlocalised_weight_intuition,
        rtol=1e-6,
    )
    assert not bm.evidence[np.abs(bearing) > 46.0].any()  # outside the front camera's 90 degrees


def test_downward_claim_without_point_covers_the_footprint_evenly() -> None:
    bm = make_map()
    bm.update(views(pose()), {"down": claim("down", MatchType.EXACT, 1.0, DistanceBand.NEAR)}, {})
    written = bm.evidence > 0
    north, east = bm.cell_centers()
    inner = (np.abs(north) < ALTITUDE_M - 1.0) & (np.abs(east) < ALTITUDE_M - 1.0)
    assert written[inner].all()
    assert np.unique(bm.evidence[written]).size == 1
