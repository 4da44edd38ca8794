"""Execution backbone: collision, fence and altitude feasibility; alternatives; altitude regulation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from test_backbone_support import MID_TARGET, make_backbone, make_ctx

from companion.geometry import depth_to_world_points
from companion.planning.backbone import ExecutionDecision
from companion.planning.config import ExecutionConfig
from companion.planning.context import PlannerDecision
from companion.safety.geofence import Geofence
from companion.testing import Box, render_viewset
from companion.types import Action, ActionSteps, Pose, SizeClass, TargetSpec, ViewSet, commanded_pose

ROTATIONS = (Action.ROTATE_LEFT, Action.ROTATE_RIGHT)


def _propose(action: Action) -> PlannerDecision:
    return PlannerDecision(action, "test proposal")


# ---- collision ------------------------------------------------------------------------------------


def test_wall_ahead_blocks_forward_but_not_rotations_or_sidesteps() -> None:
    pose = Pose(0.0, 0.0, -10.0, 0.0)
    wall = Box(north_m=4.5, east_m=0.0, half_north_m=0.5, half_east_m=20.0, bottom_up_m=0.0, top_up_m=30.0)
    feas = make_backbone().feasibility(pose, 10.0, render_viewset(pose, [wall], size=256))
    assert (feas[Action.FORWARD] or "").startswith("collision: front")
    for action in (*ROTATIONS, Action.LEFT, Action.RIGHT, Action.ASCEND, Action.DESCEND, Action.STOP):
        assert feas[action] is None, (action, feas[action])


def test_box_to_the_left_blocks_left_only() -> None:
    pose = Pose(0.0, 0.0, -6.0, 90.0)  # heading east: the vehicle's left is north
    box = Box(north_m=4.0, east_m=0.0, half_north_m=1.0, half_east_m=1.0, bottom_up_m=0.0, top_up_m=12.0)
    feas = make_backbone().feasibility(pose, 6.0, render_viewset(pose, [box], size=128))
    assert (feas[Action.LEFT] or "").startswith("collision: left")
    assert feas[Action.RIGHT] is None
    assert feas[Action.FORWARD] is None


@pytest.mark.parametrize("east_m", [0.0, 0.05, 0.1, 0.15])
def test_thin_pole_is_not_missed_at_full_depth_resolution(east_m: float) -> None:
    """A 20 cm pole near the far end of the swept path, at several sub-pixel phases: the stride is
    chosen so that at least one sampled ray hits it."""
    pose = Pose(0.0, 0.0, -5.0, 0.0)
    pole = Box(north_m=6.5, east_m=east_m, half_north_m=0.1, half_east_m=0.1, bottom_up_m=0.0, top_up_m=12.0)
    views = render_viewset(pose, [pole], size=256)
    assert (make_backbone().feasibility(pose, 5.0, views)[Action.FORWARD] or "").startswith("collision")


def test_ground_is_an_obstacle() -> None:
    """With minimum-altitude protection relaxed, the ground itself refuses a descent into it."""
    fence = Geofence.box(0.0, 0.0, 50.0, 0.0, 40.0)
    pose = Pose(0.0, 0.0, -3.5, 0.0)
    feas = make_backbone(fence=fence, min_altitude_agl_m=0.5).feasibility(pose, 3.5, render_viewset(pose))
    assert (feas[Action.DESCEND] or "").startswith("collision: down")
    assert feas[Action.FORWARD] is None


def test_motion_away_from_a_close_obstacle_stays_feasible() -> None:
    pose = Pose(0.0, 0.0, -6.0, 0.0)
    wall_left = Box(
        north_m=0.0, east_m=-2.0, half_north_m=10.0, half_east_m=0.5, bottom_up_m=0.0, top_up_m=15.0
    )
    feas = make_backbone().feasibility(pose, 6.0, render_viewset(pose, [wall_left], size=128))
    assert feas[Action.LEFT] is not None
    assert feas[Action.RIGHT] is None


def test_missing_view_refuses_its_direction_but_ascend_is_judged_by_what_is_seen() -> None:
    pose = Pose(0.0, 0.0, -10.0, 0.0)
    views = render_viewset(pose)
    no_down = ViewSet(pose, {k: v for k, v in views.frames.items() if k != "down"}, 0)
    feas = make_backbone().feasibility(pose, 10.0, no_down)
    assert (feas[Action.DESCEND] or "").startswith("unseen")
    assert feas[Action.ASCEND] is None


def test_feasibility_is_cached_per_view_set() -> None:
    pose = Pose(0.0, 0.0, -10.0, 0.0)
    backbone, views = make_backbone(), render_viewset(pose)
    first = backbone.feasibility(pose, 10.0, views)
    first[Action.FORWARD] = "mutated by the caller"
    assert backbone.feasibility(pose, 10.0, views)[Action.FORWARD] is None


def test_feasibility_of_a_pose_met_again_with_the_kept_images_is_not_recomputed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pose = Pose(0.0, 0.0, -10.0, 0.0)
    backbone = make_backbone()
    views = render_viewset(pose, (Box(4.0, 0.0, 2.0, 2.0, 0.0, 20.0),))
    for f in views.frames.values():
        for image in (f.depth_m, f.instance_id):
            assert image is not None
            image.setflags(write=False)  # as sim.render keeps them
    computed: list[int] = []
    shield = backbone.shield
    inner = shield._collision_reasons
    monkeypatch.setattr(shield, "_collision_reasons", lambda *a: computed.append(1) or inner(*a))
    want = backbone.feasibility(pose, 10.0, views)
    assert want[Action.FORWARD] is not None  # the box ahead
    backbone.feasibility(pose, 10.0, render_viewset(Pose(0.0, 0.0, -10.0, 90.0)))
    again = ViewSet(pose, {n: dataclasses.replace(f, timestamp_us=7) for n, f in views.frames.items()}, 7)
    assert backbone.feasibility(pose, 10.0, again) == want
    assert len(computed) == 2
    # Writable images may have been refilled in place: judged anew.
    fresh = render_viewset(pose)
    refilled = ViewSet(pose, {n: dataclasses.replace(f, timestamp_us=8) for n, f in fresh.frames.items()}, 8)
    backbone.feasibility(pose, 10.0, fresh)
    assert backbone.feasibility(pose, 10.0, refilled)[Action.FORWARD] is None
    assert len(computed) == 4


# ---- fence and altitude band ----------------------------------------------------------------------


@pytest.mark.parametrize(("yaw_deg", "turn"), [(10.0, Action.ROTATE_RIGHT), (-10.0, Action.ROTATE_LEFT)])
def test_forward_at_the_fence_is_refused_and_the_alternative_turns_inward(
    yaw_deg: float, turn: Action
) -> None:
    pose = Pose(47.0, 0.0, -10.0, yaw_deg)  # 3 m from the north edge, nearly facing it
    views = render_viewset(pose)
    backbone = make_backbone()
    assert (backbone.feasibility(pose, 10.0, views)[Action.FORWARD] or "").startswith("fence")
    decision = backbone.filter(_propose(Action.FORWARD), make_ctx(pose, 10.0), views)
    assert decision.action is turn and decision.overridden
    assert "interior" in decision.reason


def test_inside_the_margin_band_only_inward_motions_are_feasible() -> None:
    pose = Pose(49.5, 0.0, -10.0, 180.0)  # 0.5 m from the north edge (margin 1 m), facing south
    feas = make_backbone().feasibility(pose, 10.0, render_viewset(pose))
    assert feas[Action.FORWARD] is None
    assert feas[Action.LEFT] is not None and feas[Action.RIGHT] is not None


def test_altitude_band_and_minimum_altitude() -> None:
    pose = Pose(0.0, 0.0, -39.0, 0.0)
    backbone = make_backbone()
    high = backbone.feasibility(pose, 39.0, render_viewset(pose))
    assert (high[Action.ASCEND] or "").startswith("altitude band")
    low_pose = Pose(0.0, 0.0, -4.0, 0.0)
    low = backbone.feasibility(low_pose, 4.0, render_viewset(low_pose))
    assert (low[Action.DESCEND] or "").startswith("min altitude")
    decision = backbone.filter(_propose(Action.ASCEND), make_ctx(pose, 39.0), render_viewset(pose))
    assert decision.action is Action.FORWARD


def test_the_stricter_altitude_band_of_config_and_fence_applies() -> None:
    fence = Geofence.box(0.0, 0.0, 50.0, 8.0, 30.0)
    pose = Pose(0.0, 0.0, -9.0, 0.0)
    feas = make_backbone(fence=fence).feasibility(pose, 9.0, render_viewset(pose))
    assert (feas[Action.DESCEND] or "").startswith("min altitude")
    with pytest.raises(ValueError, match="empty altitude band"):
        make_backbone(fence=Geofence.box(0.0, 0.0, 50.0, 45.0, 60.0))


# ---- alternatives ---------------------------------------------------------------------------------


def test_blocked_forward_turns_toward_the_open_side_and_keeps_turning() -> None:
    pose = Pose(0.0, 0.0, -6.0, 0.0)
    boxes = [
        Box(north_m=4.5, east_m=0.0, half_north_m=0.5, half_east_m=20.0, bottom_up_m=0.0, top_up_m=20.0),
        Box(north_m=0.0, east_m=8.0, half_north_m=6.0, half_east_m=0.5, bottom_up_m=0.0, top_up_m=20.0),
    ]
    backbone = make_backbone()
    first = backbone.filter(
        _propose(Action.FORWARD), make_ctx(pose, 6.0, step=3), render_viewset(pose, boxes)
    )
    assert first.action is Action.ROTATE_LEFT  # the right side is walled in 8 m away, the left is open
    turned = commanded_pose(pose, Action.ROTATE_LEFT, ActionSteps())
    second = backbone.filter(
        _propose(Action.FORWARD), make_ctx(turned, 6.0, step=4), render_viewset(turned, boxes)
    )
    assert second.action is Action.ROTATE_LEFT and "previous avoidance turn" in second.reason


# ---- target-size-aware altitude regulation --------------------------------------------------------


def _regulate(backbone_steps: int, *, history: tuple[Action, ...] = ()) -> list[ExecutionDecision]:
    backbone = make_backbone()
    out = []
    for i in range(backbone_steps):
        agl = 24.0 - 2.0 * i
        pose = Pose(0.0, 0.0, -agl, 0.0)
        ctx = make_ctx(pose, agl, step=10 + i, action_history=history)
        out.append(backbone.filter(_propose(Action.FORWARD), ctx, render_viewset(pose)))
    return out


def test_regulation_descends_above_the_preferred_band_and_is_bounded() -> None:
    limit = ExecutionConfig().regulation_max_consecutive
    decisions = _regulate(limit + 1)
    assert [d.action for d in decisions[:limit]] == [Action.DESCEND] * limit
    assert all("altitude regulation" in d.reason for d in decisions[:limit])
    assert decisions[limit].action is Action.FORWARD


def test_regulation_pauses_after_an_ascend_and_needs_a_clear_down_view() -> None:
    assert _regulate(1, history=(Action.ASCEND,))[0].action is Action.FORWARD
    pose = Pose(0.0, 0.0, -20.0, 0.0)
    roof = Box(north_m=0.0, east_m=0.0, half_north_m=5.0, half_east_m=5.0, bottom_up_m=0.0, top_up_m=17.0)
    decision = make_backbone().filter(
        _propose(Action.FORWARD), make_ctx(pose, 20.0), render_viewset(pose, [roof])
    )
    assert decision.action is Action.FORWARD


def test_regulation_follows_the_size_class() -> None:
    pose = Pose(0.0, 0.0, -16.0, 0.0)
    big = TargetSpec("silo", SizeClass.BIG, "a grain silo")
    assert (
        make_backbone(big)
        .filter(_propose(Action.ROTATE_LEFT), make_ctx(pose, 16.0, target=big), render_viewset(pose))
        .action
        is Action.ROTATE_LEFT
    )
    assert (
        make_backbone(MID_TARGET)
        .filter(_propose(Action.ROTATE_LEFT), make_ctx(pose, 16.0), render_viewset(pose))
        .action
        is Action.DESCEND
    )


# ---- the invariant --------------------------------------------------------------------------------


def _path_distance_m(points: np.ndarray, start: Pose, end: Pose) -> np.ndarray:
    p0 = np.array([start.north_m, start.east_m, start.down_m])
    d = np.array([end.north_m, end.east_m, end.down_m]) - p0
    q = points - p0
    t = np.clip((q @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
    return np.linalg.norm(q - t[:, None] * d, axis=1)


# Box centres are offsets from the vehicle, so that obstacles are near the swept paths.
boxes_strategy = st.lists(
    st.builds(
        Box,
        north_m=st.floats(-9, 9),
        east_m=st.floats(-9, 9),
        half_north_m=st.floats(0.2, 4),
        half_east_m=st.floats(0.2, 4),
        bottom_up_m=st.floats(0, 6),
        top_up_m=st.floats(7, 45),
    ),
    min_size=1,
    max_size=4,
)


edge_biased = st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1.0, -0.9, 0.9, 1.0]))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    rel_north=edge_biased,
    rel_east=edge_biased,
    agl_m=st.one_of(st.floats(3.0, 40.0), st.sampled_from([3.0, 4.5, 38.5, 40.0])),
    yaw_deg=st.floats(-180, 180),
    boxes=boxes_strategy,
    fence_half_m=st.floats(6, 30),
    fence_center=st.tuples(st.floats(-8, 8), st.floats(-8, 8)),
    proposal=st.sampled_from(list(Action)),
)
# Found by hypothesis: starts on the margin's edge (a float below it, and exactly on it), flying along.
@example(
    rel_north=0.0,
    rel_east=-1.0,
    agl_m=3.0,
    yaw_deg=0.0,
    boxes=[Box(0.0, 3.0, 1.0, 1.0, 0.0, 7.0)],
    fence_half_m=6.0,
    fence_center=(0.0, 0.0),
    proposal=Action.FORWARD,
)
@example(
    rel_north=0.0,
    rel_east=1.0,
    agl_m=3.0,
    yaw_deg=-1.0,
    boxes=[Box(0.0, 3.0, 1.0, 1.0, 0.0, 7.0)],
    fence_half_m=25.0,
    fence_center=(0.0, 7.078420618742825),
    proposal=Action.FORWARD,
)
def test_emitted_motion_never_leaves_the_fence_or_band_or_enters_an_obstacle(
    rel_north: float,
    rel_east: float,
    agl_m: float,
    yaw_deg: float,
    boxes: list[Box],
    fence_half_m: float,
    fence_center: tuple[float, float],
    proposal: Action,
) -> None:
    fence = Geofence.box(*fence_center, fence_half_m, 0.0, 40.0)
    config = ExecutionConfig()
    inner_m = fence_half_m - config.fence_margin_m
    north_m, east_m = fence_center[0] + rel_north * inner_m, fence_center[1] + rel_east * inner_m
    pose = Pose(north_m, east_m, -agl_m, yaw_deg)
    boxes = [dataclasses.replace(b, north_m=b.north_m + north_m, east_m=b.east_m + east_m) for b in boxes]
    views = render_viewset(pose, boxes, size=48)
    points = np.concatenate(
        [pts[hit] for pts, hit in (depth_to_world_points(f) for f in views.frames.values())]
    )
    p0 = np.array([north_m, east_m, -agl_m])
    assume(points.size == 0 or float(np.linalg.norm(points - p0, axis=1).min()) >= config.clearance_m)
    backbone = make_backbone(fence=fence)
    decision = backbone.filter(_propose(proposal), make_ctx(pose, agl_m), views)
    action = decision.action
    assert action is not Action.STOP or proposal is Action.STOP
    if not action.is_translation:
        return
    end = commanded_pose(pose, action, ActionSteps())
    if action in (Action.FORWARD, Action.LEFT, Action.RIGHT):
        # The path keeps the margin, or (starting on the margin's edge) gains clearance.
        assert fence.segment_inside(
            (north_m, east_m), (end.north_m, end.east_m), config.fence_margin_m
        ) or fence.clearance_m(end.north_m, end.east_m) > fence.clearance_m(north_m, east_m)
    end_agl_m = agl_m + (end.up_m - pose.up_m)
    assert config.min_altitude_agl_m - 1e-9 <= end_agl_m <= config.max_altitude_agl_m + 1e-9
    if points.size:
        assert float(_path_distance_m(points, pose, end).min()) >= config.clearance_m - 1e-9
