"""Stop verification: metric, size-aware range checks; a rejected stop becomes an approach."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from test_backbone_support import BIG_TARGET, MID_TARGET, make_backbone, make_ctx

from companion.geometry import world_to_pixel
from companion.planning.backbone import ExecutionBackbone
from companion.planning.context import Hotspot, PlannerDecision
from companion.testing import Box, render_viewset
from companion.types import (
    Action,
    DistanceBand,
    MatchType,
    ParseStatus,
    Pose,
    SemanticRole,
    SizeClass,
    TargetCue,
    TargetSpec,
    ViewObservation,
    ViewSet,
)

STOP = PlannerDecision(Action.STOP, "target reached")
POSE = Pose(0.0, 0.0, -6.0, 0.0)


def _truck_scene(near_face_m: float, east_m: float = 0.0) -> tuple[ViewSet, tuple[float, float]]:
    """An 11.5 m x 3 m x 4 m truck seen side on, its near face ``near_face_m`` ahead; the claimed point."""
    truck = Box(near_face_m + 1.5, east_m, 1.5, 5.75, 0.0, 4.0)
    views = render_viewset(POSE, [truck], size=256)
    u, v, _ = world_to_pixel(views["front"], near_face_m, east_m, -2.0)
    return views, (u, v)


def _claim(
    point_uv: tuple[float, float] | None = None,
    box_uv: tuple[float, float, float, float] | None = None,
    *,
    view: str = "front",
    match: MatchType = MatchType.EXACT,
    status: ParseStatus = ParseStatus.OK,
) -> ViewObservation:
    return ViewObservation(
        view=view,
        match=match,
        confidence=0.95,
        band=DistanceBand.NEAR,  # the optimistic band a VLM gives a big, salient target
        role=SemanticRole.CANONICAL_TARGET,
        stop_ready=True,
        target_point_uv=point_uv,
        target_box_uv=box_uv,
        parse_status=status,
    )


def test_stop_ready_big_target_35_m_away_is_rejected_and_approached() -> None:
    views, uv = _truck_scene(35.0)
    decision = make_backbone(BIG_TARGET).filter(
        STOP, make_ctx(POSE, 6.0, target=BIG_TARGET, observations=[_claim(uv)]), views
    )
    check = decision.stop_check
    assert check is not None and not check.passed
    assert check.source == "depth_point"
    assert check.measured_range_m == pytest.approx(math.hypot(35.0, 4.0), abs=0.5)
    assert check.correction_m == pytest.approx(0.5 * math.sqrt(34.5))
    assert decision.action is Action.FORWARD and decision.overridden
    assert decision.reason.startswith("stop rejected")


def test_stop_ready_big_target_8_m_away_passes() -> None:
    views, uv = _truck_scene(8.0)
    decision = make_backbone(BIG_TARGET).filter(
        STOP, make_ctx(POSE, 6.0, target=BIG_TARGET, observations=[_claim(uv)]), views
    )
    assert decision.action is Action.STOP and not decision.overridden
    assert decision.stop_check is not None and decision.stop_check.passed
    assert decision.stop_check.range_m == pytest.approx(math.hypot(8.0, 4.0) + 0.5 * math.sqrt(34.5), abs=0.3)


def test_size_correction_uses_the_class_default_without_a_footprint() -> None:
    views, uv = _truck_scene(12.5)
    observations = [_claim(uv)]
    # 13.1 m to the near face: a mid target (0.5 * sqrt(7.3) = 1.35 m) passes, a big one (2.47 m) ...
    mid = make_backbone(MID_TARGET).verify_stop(make_ctx(POSE, 6.0, observations=observations), views)
    assert mid.passed
    big = TargetSpec("truck", SizeClass.BIG, "a truck")
    strict = make_backbone(big, stop_range_margin_m=5.0).verify_stop(
        make_ctx(POSE, 6.0, target=big, observations=observations), views
    )
    assert not strict.passed  # ... does not, with a 15 m threshold
    assert strict.correction_m == pytest.approx(0.5 * math.sqrt(24.5))


@pytest.mark.parametrize("status", [ParseStatus.FALLBACK, ParseStatus.TIMEOUT, ParseStatus.ERROR])
def test_a_fallback_observation_never_passes_a_stop(status: ParseStatus) -> None:
    views, uv = _truck_scene(3.0)
    decision = make_backbone(BIG_TARGET).filter(
        STOP, make_ctx(POSE, 6.0, target=BIG_TARGET, observations=[_claim(uv, status=status)]), views
    )
    assert decision.action is not Action.STOP
    assert decision.stop_check is not None and decision.stop_check.source == "none"


def test_a_contextual_match_never_passes_a_stop() -> None:
    views, uv = _truck_scene(3.0)
    obs = _claim(uv, match=MatchType.WEAK_CONTEXTUAL)
    assert not make_backbone(BIG_TARGET).verify_stop(make_ctx(POSE, 6.0, observations=[obs]), views).passed


def test_box_median_is_used_and_the_more_conservative_estimate_wins() -> None:
    views, uv = _truck_scene(30.0)
    box = (uv[0] - 0.05, uv[1] - 0.05, uv[0] + 0.05, uv[1] + 0.02)
    backbone = make_backbone(BIG_TARGET)
    from_box = backbone.verify_stop(make_ctx(POSE, 6.0, observations=[_claim(box_uv=box)]), views)
    assert from_box.source == "depth_box" and from_box.measured_range_m == pytest.approx(30.3, abs=1.0)
    # A point on a thin post in front of the truck would pass alone, but not against the far box.
    post = Box(6.0, 0.0, 0.1, 0.1, 0.0, 8.0)
    cluttered = render_viewset(POSE, [Box(31.5, 0.0, 1.5, 5.75, 0.0, 4.0), post], size=256)
    pu, pv, _ = world_to_pixel(cluttered["front"], 5.9, 0.0, -6.0)
    point_only = backbone.verify_stop(make_ctx(POSE, 6.0, observations=[_claim((pu, pv))]), cluttered)
    assert point_only.passed and point_only.measured_range_m == pytest.approx(5.9, abs=0.2)
    both = backbone.verify_stop(make_ctx(POSE, 6.0, observations=[_claim((pu, pv), box)]), cluttered)
    assert not both.passed and both.source == "depth_box"


def test_claim_on_the_sky_falls_back_to_an_evidence_hotspot_in_view() -> None:
    views = render_viewset(POSE, size=64)
    sky = _claim((0.5, 0.1))
    near = Hotspot(
        sector=0, bearing_deg=0.0, distance_m=8.0, score=0.9, north_m=8.0, east_m=0.0, evidence=0.8
    )
    behind = Hotspot(
        sector=6, bearing_deg=180.0, distance_m=5.0, score=0.9, north_m=-5.0, east_m=0.0, evidence=0.9
    )
    backbone = make_backbone(MID_TARGET)
    check = backbone.verify_stop(make_ctx(POSE, 6.0, observations=[sky], hotspots=[near, behind]), views)
    assert check.source == "hotspot" and check.passed
    assert check.measured_range_m == pytest.approx(10.0)  # hypot(8 m horizontal, 6 m AGL)
    lone = backbone.verify_stop(make_ctx(POSE, 6.0, observations=[sky], hotspots=[behind]), views)
    assert lone.source == "none" and not lone.passed


def test_rejected_stop_turns_toward_a_claim_off_to_the_side() -> None:
    views, uv = _truck_scene(35.0, east_m=20.0)
    decision = make_backbone(BIG_TARGET).filter(STOP, make_ctx(POSE, 6.0, observations=[_claim(uv)]), views)
    assert decision.action is Action.ROTATE_RIGHT


def test_rejected_stop_descends_toward_a_claim_below() -> None:
    pose = Pose(0.0, 0.0, -30.0, 0.0)
    views = render_viewset(pose, [Box(0.0, 0.0, 1.0, 1.0, 0.0, 1.5)], size=128)
    obs = _claim((0.5, 0.5), view="down")
    decision = make_backbone(MID_TARGET).filter(STOP, make_ctx(pose, 30.0, observations=[obs]), views)
    assert decision.stop_check is not None and decision.stop_check.measured_range_m == pytest.approx(
        28.5, abs=0.2
    )
    assert decision.action is Action.DESCEND


def test_stop_without_any_claim_keeps_searching() -> None:
    decision = make_backbone().filter(STOP, make_ctx(POSE, 6.0), render_viewset(POSE, size=64))
    assert decision.action is Action.FORWARD
    assert decision.stop_check is not None and not decision.stop_check.passed


def test_a_single_step_claim_is_not_enough_to_stop() -> None:
    views, uv = _truck_scene(8.0)
    # From one place: whether that is enough is test_looks_from_one_place_are_one_piece_of_evidence's.
    backbone = make_backbone(BIG_TARGET, stop_corroboration_steps=2, stop_corroboration_baseline_m=0.0)
    first = backbone.filter(
        STOP, make_ctx(POSE, 6.0, step=3, target=BIG_TARGET, observations=[_claim(uv)]), views
    )
    assert first.action is not Action.STOP
    assert first.stop_check is not None and "corroborated by 1 step" in first.stop_check.reason
    # The same place claimed again on the next step corroborates it.
    second = backbone.filter(
        STOP, make_ctx(POSE, 6.0, step=4, target=BIG_TARGET, observations=[_claim(uv)]), views
    )
    assert second.action is Action.STOP and second.stop_check is not None and second.stop_check.passed


def test_claims_elsewhere_do_not_corroborate() -> None:
    backbone = make_backbone(BIG_TARGET, stop_corroboration_steps=2)
    far_views, far_uv = _truck_scene(8.0, east_m=-20.0)
    backbone.filter(
        STOP, make_ctx(POSE, 6.0, step=3, target=BIG_TARGET, observations=[_claim(far_uv)]), far_views
    )
    views, uv = _truck_scene(8.0)
    decision = backbone.filter(
        STOP, make_ctx(POSE, 6.0, step=4, target=BIG_TARGET, observations=[_claim(uv)]), views
    )
    assert decision.action is not Action.STOP


def test_with_a_cue_the_core_verification_cues_must_be_met() -> None:
    views, uv = _truck_scene(8.0)
    cue = TargetCue("cement truck", verification_cues=("rotating drum", "white cab"))
    backbone = make_backbone(BIG_TARGET, cue=cue)
    unmet = backbone.verify_stop(make_ctx(POSE, 6.0, target=BIG_TARGET, observations=[_claim(uv)]), views)
    assert not unmet.passed and "verification cues: category 0% met" in unmet.reason
    met = replace(_claim(uv), verification_cues_met=("rotating drum", "white cab"))
    # Half of the claims at that place verified: a look-alike is claimed too, but rarely verified.
    half = backbone.verify_stop(make_ctx(POSE, 6.0, step=11, target=BIG_TARGET, observations=[met]), views)
    assert not half.passed and "look-alike" in half.reason
    ok = backbone.verify_stop(make_ctx(POSE, 6.0, step=12, target=BIG_TARGET, observations=[met]), views)
    assert ok.passed


HYDRANT_CUE = TargetCue(
    "fire hydrant",
    discriminative_attributes=("red color", "chained cap"),
    verification_cues=("two side nozzles", "domed cap", "short post", "red color", "chained cap"),
)


def test_category_mates_are_told_apart_by_the_attributes_not_the_category_cues() -> None:
    """Every hydrant meets the category cues, so a VLM's miss of one of them says little; only the
    attributes tell the target from another hydrant."""
    views, uv = _truck_scene(8.0)
    backbone = make_backbone(
        BIG_TARGET, cue=HYDRANT_CUE, stop_min_cue_share=0.6, stop_min_attribute_share=1.0
    )

    def check(*met: str) -> str | None:
        obs = replace(_claim(uv), verification_cues_met=met)
        backbone.reset()
        result = backbone.verify_stop(make_ctx(POSE, 6.0, target=BIG_TARGET, observations=[obs]), views)
        return None if result.passed else result.reason

    mate = check("two side nozzles", "domed cap", "short post", "red color")
    assert mate is not None and "category 100% met (>= 60%), attributes 50% met (>= 100%)" in mate
    assert check("two side nozzles", "domed cap", "red color", "chained cap") is None  # one missed
    assert check("two side nozzles", "red color", "chained cap") is not None  # 1 of 3 < 60 %


def test_looks_from_one_place_are_one_piece_of_evidence() -> None:
    views, uv = _truck_scene(8.0)
    backbone = make_backbone(BIG_TARGET, stop_corroboration_steps=2, stop_corroboration_baseline_m=4.0)
    for step in (3, 4):  # turning in place: the same viewpoint twice
        here = backbone.filter(
            STOP, make_ctx(POSE, 6.0, step=step, target=BIG_TARGET, observations=[_claim(uv)]), views
        )
        assert here.action is not Action.STOP
    assert here.stop_check is not None and "one viewpoint repeats its mistakes" in here.stop_check.reason
    # The truck seen again from 5 m to the side (its near face's point moves with the pose).
    aside = Pose(0.0, -5.0, -6.0, 0.0)
    truck = Box(9.5, 0.0, 1.5, 5.75, 0.0, 4.0)
    views2 = render_viewset(aside, [truck], size=256)
    u, v, _ = world_to_pixel(views2["front"], 8.0, 0.0, -2.0)
    ctx = make_ctx(aside, 6.0, step=5, target=BIG_TARGET, observations=[_claim((u, v))])
    decision = backbone.filter(STOP, ctx, views2)
    assert decision.action is Action.STOP, decision.reason


TRUCK_CUE = TargetCue("cement truck", verification_cues=("rotating drum", "white cab"))


def _claim_steps(backbone: ExecutionBackbone, views: ViewSet, claim: ViewObservation, steps: range) -> None:
    """One claim per step through the backbone, as the agent hands it a stop proposal."""
    for step in steps:
        ctx = make_ctx(POSE, 6.0, step=step, target=BIG_TARGET, observations=[claim])
        backbone.filter(STOP, ctx, views)


def test_a_place_claimed_mostly_without_the_cue_is_reported_as_a_look_alike() -> None:
    views, uv = _truck_scene(8.0)
    backbone = make_backbone(BIG_TARGET, cue=TRUCK_CUE, lookalike_min_claims=3)
    unverified = _claim(uv)
    _claim_steps(backbone, views, unverified, range(2))
    assert backbone.lookalike_places() == ()  # too few claims to judge the place
    _claim_steps(backbone, views, unverified, range(2, 3))
    (place,) = backbone.lookalike_places()
    assert math.hypot(place[0] - 8.0, place[1]) < 1.0  # on the truck's near face, 8 m ahead
    # Claims that meet the cue lift the share there: the place is no longer a look-alike.
    met = replace(unverified, verification_cues_met=TRUCK_CUE.verification_cues)
    _claim_steps(backbone, views, met, range(3, 8))
    assert backbone.lookalike_places() == ()


def test_claims_that_qualification_demoted_still_count_at_their_place() -> None:
    views, uv = _truck_scene(8.0)
    backbone = make_backbone(BIG_TARGET, cue=TRUCK_CUE, lookalike_min_claims=2)
    demoted = replace(
        _claim(uv), match=MatchType.WEAK_CONTEXTUAL, raw_match=MatchType.EXACT, stop_ready=False
    )
    _claim_steps(backbone, views, demoted, range(2))
    assert len(backbone.lookalike_places()) == 1
    # A contextual match the model itself made is no target claim at all.
    backbone.reset()
    _claim_steps(backbone, views, replace(demoted, raw_match=None), range(2))
    assert backbone.lookalike_places() == ()


def test_a_look_alike_mark_outlives_the_claim_window() -> None:
    views, uv = _truck_scene(8.0)
    backbone = make_backbone(BIG_TARGET, cue=TRUCK_CUE, lookalike_min_claims=2)
    _claim_steps(backbone, views, _claim(uv), range(2))
    empty = render_viewset(POSE, size=64)
    late = backbone.config.stop_corroboration_window_steps + 5
    backbone.filter(STOP, make_ctx(POSE, 6.0, step=late, target=BIG_TARGET), empty)
    assert len(backbone.lookalike_places()) == 1
