"""The deterministic structured planner (`sec:planner_integration`)."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.planning.context import (
    CoverageStats,
    GatingState,
    Hotspot,
    PlannerContext,
    RegionalGuidance,
)
from companion.planning.planner import ROTATIONS, Planner, PlannerConfig, StructuredPlanner
from companion.types import (
    MOTION_ACTIONS,
    Action,
    ActionSteps,
    DistanceBand,
    MatchType,
    ParseStatus,
    Pose,
    SemanticRole,
    SizeClass,
    TargetSpec,
    ViewObservation,
    commanded_pose,
)

STEPS = ActionSteps()
CFG = PlannerConfig()


def fresh() -> Planner:
    """A new planner: it remembers dismissed hotspots, so tests never share one."""
    return StructuredPlanner(CFG, STEPS)


TARGET = TargetSpec("FireHydrant", SizeClass.SMALL, "a small red fire hydrant next to a sidewalk")
ALL_MOTION = tuple(MOTION_ACTIONS)


def context(**changes: object) -> PlannerContext:
    base = PlannerContext(
        target=TARGET,
        step=10,
        max_steps=150,
        pose=Pose(0.0, 0.0, -20.0, 0.0),
        altitude_agl_m=20.0,
        pose_history=(),
        action_history=(),
        observations=(),
        hotspots=(),
        gating=GatingState.MISSING,
        guidance=None,
        coverage=CoverageStats(covered_fraction=0.2, recent_gain_m2=50.0, steps_since_gain=0),
        feasible_actions=ALL_MOTION,
    )
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def target_obs(view: str = "front", **changes: object) -> ViewObservation:
    base = ViewObservation(
        view=view,
        match=MatchType.EXACT,
        confidence=0.9,
        band=DistanceBand.MID,
        role=SemanticRole.CANONICAL_TARGET,
        target_point_uv=(0.5, 0.55),
    )
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def hotspot_at(
    north_m: float, east_m: float, score: float, evidence: float = 0.0, sector: int = 0
) -> Hotspot:
    p = Pose(0.0, 0.0, -20.0, 0.0)
    return Hotspot(
        sector=sector,
        bearing_deg=p.bearing_to_deg(north_m, east_m),
        distance_m=p.horizontal_distance_to(north_m, east_m),
        score=score,
        north_m=north_m,
        east_m=east_m,
        evidence=evidence,
    )


GUIDE_LEFT = RegionalGuidance(
    bin_row=1,
    bin_col=1,
    forward_m=10.0,
    right_m=-10.0,
    score=0.7,
    preferred_action=Action.ROTATE_LEFT,
    status="keep",
)
GUIDE_FORWARD = dataclasses.replace(GUIDE_LEFT, bin_col=2, right_m=0.0, preferred_action=Action.FORWARD)


def decide(**changes: object) -> Action:
    return fresh().decide(context(**changes)).action


# -- rules 1 and 2: observations ------------------------------------------------------------------


def test_stop_on_stop_ready_target_evidence() -> None:
    d = fresh().decide(context(observations=(target_obs("down", stop_ready=True),), guidance=GUIDE_LEFT))
    assert d.action is Action.STOP
    assert "stop-ready" in d.reason


def test_no_stop_on_weak_or_unparsed_or_unsure_stop_readiness() -> None:
    weak = target_obs("front", match=MatchType.WEAK_CONTEXTUAL, stop_ready=True)
    fallback = target_obs("front", stop_ready=True, parse_status=ParseStatus.FALLBACK)
    unsure = target_obs("front", stop_ready=True, confidence=CFG.stop_min_confidence - 0.1)
    for obs in (weak, fallback):
        assert decide(observations=(obs,)) is Action.FORWARD
    assert decide(observations=(unsure,)) is Action.FORWARD  # still approached


@pytest.mark.parametrize(("view", "action"), [("left", Action.ROTATE_LEFT), ("right", Action.ROTATE_RIGHT)])
def test_rotate_towards_target_in_side_view(view: str, action: Action) -> None:
    assert decide(observations=(target_obs(view),), guidance=GUIDE_FORWARD) is action


@pytest.mark.parametrize(
    ("u", "action"),
    [(0.1, Action.ROTATE_LEFT), (0.9, Action.ROTATE_RIGHT), (0.55, Action.FORWARD), (0.45, Action.FORWARD)],
)
def test_front_target_is_centred_then_approached(u: float, action: Action) -> None:
    # u = 0.55 is ~5.7 deg off-centre at 90 deg fov: inside half a yaw step.
    assert decide(observations=(target_obs("front", target_point_uv=(u, 0.55)),)) is action


def test_target_below_is_descended_to() -> None:
    assert decide(observations=(target_obs("down"),)) is Action.DESCEND
    steep = target_obs("front", target_point_uv=(0.5, 0.98))
    assert decide(observations=(steep,)) is Action.DESCEND
    # At the stop altitude a steep front target is flown over, not descended to.
    assert decide(observations=(steep,), altitude_agl_m=CFG.stop_altitude_agl_m.small) is Action.FORWARD


def test_strongest_observation_wins() -> None:
    strong_left = target_obs("left", match=MatchType.STRONG_SEMANTIC, confidence=0.95)
    exact_right = target_obs("right", confidence=0.6)
    assert decide(observations=(strong_left, exact_right)) is Action.ROTATE_RIGHT


# -- rules 3 to 5: hotspots and guidance ----------------------------------------------------------


def test_follows_guidance_when_nothing_else() -> None:
    d = fresh().decide(context(guidance=GUIDE_LEFT))
    assert d.action is Action.ROTATE_LEFT
    assert "guidance" in d.reason


def test_guidance_without_direction_is_ignored() -> None:
    none = dataclasses.replace(GUIDE_LEFT, status="none")
    assert decide(guidance=none) is Action.FORWARD  # the fallback, forward while gaining


def test_heads_to_evidence_hotspot_over_guidance() -> None:
    right = hotspot_at(0.0, 30.0, score=0.4, evidence=0.3)
    d = fresh().decide(context(hotspots=(right,), gating=GatingState.SPARSE, guidance=GUIDE_LEFT))
    assert d.action is Action.ROTATE_RIGHT
    assert "evidence hotspot" in d.reason
    ahead = hotspot_at(30.0, 2.0, score=0.4, evidence=0.3)
    assert decide(hotspots=(ahead,), gating=GatingState.SUFFICIENT, guidance=GUIDE_LEFT) is Action.FORWARD


def test_evidence_needs_gating() -> None:
    right = hotspot_at(0.0, 30.0, score=0.2, evidence=0.3)
    assert decide(hotspots=(right,), gating=GatingState.MISSING, guidance=GUIDE_LEFT) is Action.ROTATE_LEFT


def test_descends_at_reached_evidence_hotspot_looks_around_then_moves_on() -> None:
    planner = fresh()
    near = hotspot_at(3.0, 2.0, score=0.6, evidence=0.5)
    far_left = hotspot_at(0.0, -40.0, score=0.3, evidence=0.2, sector=1)
    ctx = context(hotspots=(near, far_left), gating=GatingState.SUFFICIENT)
    assert planner.decide(ctx).action is Action.DESCEND
    low = dataclasses.replace(ctx, altitude_agl_m=CFG.stop_altitude_agl_m.small)
    # Nothing target-specific in view there: turn in place a few times, the detector may have missed it.
    for step in range(CFG.hotspot_look_around_steps):
        d = planner.decide(dataclasses.replace(low, step=11 + step))
        assert d.action in ROTATIONS and "look around" in d.reason
    # Still nothing: that place is done with, the next hypothesis is pursued, now and later.
    d = planner.decide(dataclasses.replace(low, step=20))
    assert d.action is Action.ROTATE_LEFT and "score 0.30" in d.reason
    d = planner.decide(dataclasses.replace(ctx, step=21))
    assert d.action is Action.ROTATE_LEFT and "score 0.30" in d.reason


def test_the_pursued_evidence_hotspot_is_kept_until_clearly_beaten() -> None:
    planner = StructuredPlanner(CFG, STEPS)
    right = hotspot_at(0.0, 30.0, score=0.80, evidence=0.8, sector=2)
    left = hotspot_at(0.0, -30.0, score=0.78, evidence=0.8, sector=6)
    assert planner.decide(context(hotspots=(right, left), gating=GatingState.SUFFICIENT)).action is (
        Action.ROTATE_RIGHT
    )
    # The two trade places by a little: the UAV keeps turning the same way instead of flip-flopping.
    swapped = (dataclasses.replace(left, score=0.82), dataclasses.replace(right, score=0.78))
    ctx = context(step=11, hotspots=swapped, gating=GatingState.SUFFICIENT)
    assert planner.decide(ctx).action is Action.ROTATE_RIGHT
    # A clearly better one wins.
    clearly = (dataclasses.replace(left, score=0.78 + CFG.hotspot_switch_margin + 0.05), swapped[1])
    ctx = context(step=12, hotspots=clearly, gating=GatingState.SUFFICIENT)
    assert planner.decide(ctx).action is Action.ROTATE_LEFT


def test_intuition_hotspot_refines_guided_turn() -> None:
    # Guidance turns left towards (-45 deg); a decent hotspot nearly ahead (-6 deg) refines it to forward.
    near_guidance = hotspot_at(40.0, -4.0, score=0.3)
    d = fresh().decide(context(hotspots=(near_guidance,), guidance=GUIDE_LEFT))
    assert d.action is Action.FORWARD
    assert "refined" in d.reason
    weak = hotspot_at(40.0, -4.0, score=0.1)
    assert decide(hotspots=(weak,), guidance=GUIDE_LEFT) is Action.ROTATE_LEFT
    opposite = hotspot_at(0.0, 40.0, score=0.3)
    assert decide(hotspots=(opposite,), guidance=GUIDE_LEFT) is Action.ROTATE_LEFT


def test_strong_intuition_hotspot_departs_from_guidance() -> None:
    opposite = hotspot_at(-10.0, 40.0, score=CFG.guidance_depart_score + 0.01)
    assert decide(hotspots=(opposite,), guidance=GUIDE_LEFT) is Action.ROTATE_RIGHT


def test_intuition_hotspots_only() -> None:
    best = hotspot_at(0.0, -30.0, score=0.4, sector=2)
    worse = hotspot_at(0.0, 30.0, score=0.2, sector=3)
    assert decide(hotspots=(worse, best)) is Action.ROTATE_LEFT
    assert decide(hotspots=(hotspot_at(30.0, 0.0, score=0.4),)) is Action.FORWARD


def test_turn_towards_hotspot_behind_does_not_flip() -> None:
    behind_left = hotspot_at(-30.0, -0.5, score=0.4)  # about -179 deg
    assert decide(hotspots=(behind_left,)) is Action.ROTATE_LEFT
    history = (Action.FORWARD, Action.ROTATE_RIGHT)
    assert decide(hotspots=(behind_left,), action_history=history) is Action.ROTATE_RIGHT


# -- feasibility ------------------------------------------------------------------------------------


def test_infeasible_preference_is_replaced_and_said() -> None:
    feasible = tuple(a for a in ALL_MOTION if a is not Action.ROTATE_LEFT)
    d = fresh().decide(context(guidance=GUIDE_LEFT, feasible_actions=feasible))
    assert d.action is Action.LEFT
    assert "rotate_left infeasible" in d.reason
    d = fresh().decide(context(feasible_actions=()))
    assert d.action is Action.STOP
    assert "no feasible motion" in d.reason


obs_strategy = st.builds(
    ViewObservation,
    view=st.sampled_from(["front", "left", "right", "down", "rear"]),
    match=st.sampled_from(list(MatchType)),
    confidence=st.floats(0.0, 1.0),
    role=st.sampled_from(list(SemanticRole)),
    stop_ready=st.booleans(),
    target_point_uv=st.none() | st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    parse_status=st.sampled_from(list(ParseStatus)),
)
hotspot_strategy = st.builds(
    Hotspot,
    sector=st.integers(0, 11),
    bearing_deg=st.floats(-180.0, 180.0),
    distance_m=st.floats(0.0, 80.0),
    score=st.floats(0.0, 1.0),
    north_m=st.floats(-60.0, 60.0),
    east_m=st.floats(-60.0, 60.0),
    evidence=st.floats(0.0, 1.0),
)
guidance_strategy = st.builds(
    RegionalGuidance,
    bin_row=st.integers(0, 4),
    bin_col=st.integers(0, 4),
    forward_m=st.floats(-20.0, 20.0),
    right_m=st.floats(-20.0, 20.0),
    score=st.floats(0.0, 1.0),
    preferred_action=st.sampled_from(list(Action)),
    status=st.sampled_from(["keep", "update", "candidate", "none"]),
)
context_strategy = st.builds(
    context,
    pose=st.builds(Pose, st.floats(-50, 50), st.floats(-50, 50), st.floats(-40, -3), st.floats(-180, 179.9)),
    altitude_agl_m=st.floats(1.0, 40.0),
    action_history=st.lists(st.sampled_from(list(Action)), max_size=20).map(tuple),
    pose_history=st.lists(
        st.builds(Pose, st.floats(-50, 50), st.floats(-50, 50), st.just(-20.0), st.just(0.0)), max_size=12
    ).map(tuple),
    observations=st.lists(obs_strategy, max_size=4).map(tuple),
    hotspots=st.lists(hotspot_strategy, max_size=3).map(tuple),
    gating=st.sampled_from(list(GatingState)),
    guidance=st.none() | guidance_strategy,
    coverage=st.builds(CoverageStats, st.floats(0, 1), st.floats(0, 500), st.integers(0, 30)),
    feasible_actions=st.lists(st.sampled_from(list(ALL_MOTION)), unique=True).map(tuple),
)


@settings(max_examples=400, deadline=None)
@given(ctx=context_strategy)
def test_never_picks_infeasible_and_is_deterministic(ctx: PlannerContext) -> None:
    # A fresh planner each time: the planner remembers dismissed hotspots within an episode.
    d = StructuredPlanner(CFG, STEPS).decide(ctx)
    assert d.action is Action.STOP or d.action in ctx.feasible_actions
    assert d.reason
    assert StructuredPlanner(CFG, STEPS).decide(ctx) == d


# -- rule 6: coverage-aware fallback ---------------------------------------------------------------


def fly(
    steps: int, feasible_at: Callable[[int], tuple[Action, ...]], steps_since_gain: Callable[[int], int]
) -> list[Action]:
    """Closed loop on a kinematic vehicle with nothing but coverage statistics and history."""
    pose = Pose(0.0, 0.0, -20.0, 0.0)
    poses: list[Pose] = []
    actions: list[Action] = []
    planner = StructuredPlanner(CFG, STEPS)
    for t in range(steps):
        ctx = context(
            step=t,
            pose=pose,
            pose_history=tuple(poses),
            action_history=tuple(actions),
            coverage=CoverageStats(0.1, 0.0, steps_since_gain(t)),
            feasible_actions=feasible_at(t),
        )
        action = planner.decide(ctx).action
        assert action in ctx.feasible_actions
        poses.append(pose)
        actions.append(action)
        pose = commanded_pose(pose, action, STEPS)
    return actions


def direction_switches(actions: list[Action]) -> int:
    turns = [a for a in actions if a in ROTATIONS]
    return sum(1 for a, b in itertools.pairwise(turns) if a != b)


def test_fallback_forward_while_gaining() -> None:
    assert fly(10, lambda t: ALL_MOTION, lambda t: 0) == [Action.FORWARD] * 10


def test_fallback_blocked_turns_one_way_despite_flipping_open_side() -> None:
    # Forward blocked for 20 steps; the open side flips every step, which a greedy rule would chase.
    def feasible(t: int) -> tuple[Action, ...]:
        side = Action.LEFT if t % 2 else Action.RIGHT
        blocked = (*ROTATIONS, side, Action.ASCEND, Action.DESCEND)
        return blocked if t < 20 else ALL_MOTION

    actions = fly(30, feasible, lambda t: 0)
    assert direction_switches(actions) == 0
    assert actions[:20] == [actions[0]] * 20
    assert actions[0] in ROTATIONS
    assert actions[20:] == [Action.FORWARD] * 10


def test_fallback_stagnation_turns_then_flies_without_oscillating() -> None:
    actions = fly(60, lambda t: ALL_MOTION, lambda t: 100)
    turns = [a for a in actions if a in ROTATIONS]
    assert direction_switches(actions) == 0
    assert len(turns) >= 2 * CFG.fallback_turn_steps
    assert actions.count(Action.FORWARD) >= len(actions) // 3
    # A fallback turn is a full run, never a single twitch.
    runs = "".join("r" if a in ROTATIONS else "." for a in actions).split(".")
    assert all(len(r) in (0, CFG.fallback_turn_steps) for r in runs[:-1])


def test_fallback_climbs_when_blocked_all_round() -> None:
    blocked = (*ROTATIONS, Action.ASCEND)
    actions = fly(30, lambda t: blocked, lambda t: 0)
    full_turn = int(360 / STEPS.yaw_deg)
    assert actions[:full_turn] == [actions[0]] * full_turn
    assert Action.ASCEND in actions
    assert direction_switches(actions) == 0


def test_fallback_turns_away_from_visited_area() -> None:
    # Came from the west (visited area on the left of a north heading): turn right, away from it.
    history = tuple(Pose(0.0, -5.0 * k, -20.0, 0.0) for k in range(6, 0, -1))
    blocked = tuple(a for a in ALL_MOTION if a is not Action.FORWARD)
    d = fresh().decide(context(pose_history=history, feasible_actions=blocked))
    assert d.action is Action.ROTATE_RIGHT
    assert "away from the visited area" in d.reason


def test_blocked_forward_climbs_over_below_the_climb_ceiling() -> None:
    planner = StructuredPlanner(CFG, STEPS)
    blocked = tuple(a for a in ALL_MOTION if a is not Action.FORWARD)
    hot = hotspot_at(30.0, 0.0, 0.9, evidence=0.9)
    ctx = context(hotspots=(hot,), gating=GatingState.SPARSE, feasible_actions=blocked, altitude_agl_m=10.0)
    d = planner.decide(ctx)
    assert d.action is Action.ASCEND and "climb over" in d.reason
    high = dataclasses.replace(ctx, altitude_agl_m=CFG.climb_over_max_agl_m)
    assert planner.decide(high).action is not Action.ASCEND


def test_an_evidence_hotspot_is_dismissed_after_its_patience_runs_out() -> None:
    planner = StructuredPlanner(CFG, STEPS)
    hot = hotspot_at(30.0, 0.0, 0.9, evidence=0.9)
    ctx = context(hotspots=(hot,), gating=GatingState.SPARSE, guidance=GUIDE_LEFT)
    for step in range(CFG.hotspot_patience_steps):
        d = planner.decide(dataclasses.replace(ctx, step=step))
        assert "evidence hotspot" in d.reason
    # Its chances are spent: the look-alike's evidence no longer draws the UAV; guidance takes over.
    later = planner.decide(dataclasses.replace(ctx, step=CFG.hotspot_patience_steps))
    assert "evidence hotspot" not in later.reason and later.action is Action.ROTATE_LEFT
    nearby = hotspot_at(33.0, 2.0, 0.9, evidence=0.9)
    again = planner.decide(dataclasses.replace(ctx, step=CFG.hotspot_patience_steps + 1, hotspots=(nearby,)))
    assert "evidence hotspot" not in again.reason


def test_evidence_at_a_look_alike_place_is_not_pursued_even_after_the_uav_left() -> None:
    planner = fresh()
    lookalike = hotspot_at(30.0, 0.0, 0.9, evidence=0.9)
    target = hotspot_at(0.0, -40.0, 0.5, evidence=0.5, sector=6)
    ctx = context(hotspots=(lookalike, target), gating=GatingState.SUFFICIENT)
    assert planner.decide(ctx).action is Action.FORWARD  # the best evidence, ahead
    flagged = dataclasses.replace(ctx, step=11, lookalike_places=((31.0, 1.0),))
    d = planner.decide(flagged)
    assert d.action is Action.ROTATE_LEFT and "score 0.50" in d.reason
    # The backbone's window has moved on; the planner remembers.
    later = dataclasses.replace(ctx, step=40)
    assert planner.decide(later).action is Action.ROTATE_LEFT
