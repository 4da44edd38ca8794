"""Directional hotspots: sectors and bearings relative to the heading, NMS, explored-region penalty."""

from __future__ import annotations

import numpy as np
import pytest

from companion.belief.belief_map import BeliefMap
from companion.belief.config import BeliefConfig
from companion.belief.hotspots import sector_of
from companion.testing import Box
from companion.types import DistanceBand, MatchType

from .scenes import POST, claim, make_map, point_at, pose, views


def test_sector_zero_is_centred_ahead_and_indices_grow_to_the_right() -> None:
    bearings = np.array([-22.4, 0.0, 22.4, 22.6, 90.0, 179.9, -180.0, -90.0, -22.6])
    np.testing.assert_array_equal(sector_of(bearings, 8), [0, 0, 0, 1, 2, 4, 4, 6, 7])
    np.testing.assert_array_equal(sector_of(np.array([-179.0, 0.0, 179.0]), 1), [0, 0, 0])


@pytest.mark.parametrize(
    ("yaw_deg", "sector", "bearing_deg"),
    [(0.0, 0, 0.0), (90.0, 6, -90.0), (-90.0, 2, 90.0), (180.0, 4, 180.0)],
)
def test_hotspot_bearing_and_sector_follow_the_uav_rotation(
    yaw_deg: float, sector: int, bearing_deg: float
) -> None:
    bm = make_map()
    vs = views(pose(), [POST])
    uv = point_at(vs, "front", POST.north_m - POST.half_north_m, POST.east_m, 1.5)
    bm.update(vs, {"front": claim("front", MatchType.EXACT, 0.9, DistanceBand.MID, uv)}, {})
    best = bm.hotspots(pose(yaw_deg=yaw_deg))[0]
    assert best.sector == sector
    assert abs((best.bearing_deg - bearing_deg + 180.0) % 360.0 - 180.0) < 4.0
    assert best.distance_m == pytest.approx(POST.north_m, abs=2.0)
    assert best.north_m == pytest.approx(POST.north_m - POST.half_north_m, abs=2.0)
    assert best.evidence == pytest.approx(float(bm.evidence.max()))
    assert best.score == pytest.approx(float(bm.fused.max()), rel=1e-6)


def test_claim_made_while_rotated_lands_in_the_world_frame() -> None:
    bm = make_map()
    rotated = pose(yaw_deg=90.0)  # the left camera now looks north, at the post
    vs = views(rotated, [POST])
    uv = point_at(vs, "left", POST.north_m - POST.half_north_m, POST.east_m, 1.5)
    bm.update(vs, {"left": claim("left", MatchType.EXACT, 0.9, DistanceBand.MID, uv)}, {})
    best = bm.hotspots(rotated)[0]
    assert best.sector == 6
    assert best.bearing_deg == pytest.approx(-90.0, abs=4.0)
    assert best.north_m == pytest.approx(POST.north_m - POST.half_north_m, abs=2.0)
    assert best.east_m == pytest.approx(POST.east_m, abs=2.0)


def _three_claims(cfg: BeliefConfig) -> BeliefMap:
    boxes = [POST, Box(0.0, 30.0, 0.5, 0.5, 0.0, 3.0), Box(0.0, -30.0, 0.5, 0.5, 0.0, 3.0)]
    bm = make_map(cfg)
    vs = views(pose(), boxes)
    obs = {
        "front": claim(
            "front", MatchType.WEAK_CONTEXTUAL, 0.6, DistanceBand.MID, point_at(vs, "front", 29.5, 0.0, 1.5)
        ),
        "right": claim(
            "right", MatchType.WEAK_CONTEXTUAL, 0.9, DistanceBand.MID, point_at(vs, "right", 0.0, 29.5, 1.5)
        ),
        "left": claim(
            "left", MatchType.WEAK_CONTEXTUAL, 0.75, DistanceBand.MID, point_at(vs, "left", 0.0, -29.5, 1.5)
        ),
    }
    bm.update(vs, obs, {})
    return bm


def test_one_hotspot_per_sector_best_first_at_most_k() -> None:
    bm = _three_claims(BeliefConfig(hotspot_k=2))
    hotspots = bm.hotspots(pose())
    assert [h.sector for h in hotspots] == [2, 6]  # right (kappa 0.9) before left (0.75); front dropped by K
    assert hotspots[0].score > hotspots[1].score
    bm = _three_claims(BeliefConfig(hotspot_k=5))
    hotspots = bm.hotspots(pose())
    assert len(hotspots) == 3 and len({h.sector for h in hotspots}) == 3


def test_min_score_filters_hotspots() -> None:
    bm = _three_claims(BeliefConfig(hotspot_k=5, hotspot_min_score=0.3))
    assert all(h.score > 0.3 for h in bm.hotspots(pose()))
    assert len(bm.hotspots(pose())) < 3


def test_explored_region_penalty_lowers_visited_cells() -> None:
    cfg = BeliefConfig(hotspot_k=5)
    bm = _three_claims(cfg)
    before = {h.sector: h for h in bm.hotspots(pose())}
    bm.mark_visited(pose(0.0, 29.0))  # on the right-hand claim
    north, east = bm.cell_centers()
    np.testing.assert_array_equal(bm.explored.mask, np.hypot(north, east - 29.0) <= cfg.explored_radius_m)
    after = {h.sector: h for h in bm.hotspots(pose())}
    assert after[6] == before[6] and after[0] == before[0]
    # No evidence (weak claims): the score is the intuition term, reduced in explored cells.
    penalised = np.minimum(bm.intuition, cfg.intuition_fusion_cap) * np.where(
        bm.explored.mask, 1.0 - cfg.explored_penalty_intuition, 1.0
    )
    right_sector = sector_of(np.degrees(np.arctan2(east, north)), cfg.hotspot_sectors) == 2
    assert after[2].score == pytest.approx(float(penalised[right_sector].max()), rel=1e-5)
    assert after[2].score < before[2].score
