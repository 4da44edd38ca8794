"""Execution-level recovery: oscillation, low progress and repeated boundary contact."""

from __future__ import annotations

from collections.abc import Callable

from test_backbone_support import make_backbone, make_ctx

from companion.planning.backbone import ExecutionBackbone, ExecutionDecision
from companion.planning.config import ExecutionConfig
from companion.planning.context import PlannerDecision
from companion.testing import render_viewset
from companion.types import Action, ActionSteps, Pose, commanded_pose

HISTORY = 12  # what the agent hands the planner and the backbone
DURATION = ExecutionConfig().recovery_duration_steps


def _fly(
    backbone: ExecutionBackbone, planner: Callable[[int], Action], start: Pose, steps: int
) -> list[tuple[Pose, ExecutionDecision]]:
    """Closed loop on a kinematic vehicle over flat, empty ground."""
    pose = start
    poses: list[Pose] = []
    actions: list[Action] = []
    log: list[tuple[Pose, ExecutionDecision]] = []
    for step in range(steps):
        ctx = make_ctx(
            pose, -pose.down_m, step=step, pose_history=poses[-HISTORY:], action_history=actions[-HISTORY:]
        )
        decision = backbone.filter(
            PlannerDecision(planner(step), "scripted"), ctx, render_viewset(pose, size=32)
        )
        log.append((pose, decision))
        poses.append(pose)
        actions.append(decision.action)
        pose = commanded_pose(pose, decision.action, ActionSteps())
    return log


def _recovering(log: list[tuple[Pose, ExecutionDecision]]) -> list[bool]:
    return [d.recovery is not None for _, d in log]


def test_oscillation_triggers_a_recovery_that_ends_after_its_duration() -> None:
    def dithering(step: int) -> Action:
        return Action.ROTATE_LEFT if step % 2 == 0 else Action.ROTATE_RIGHT

    log = _fly(make_backbone(), dithering, Pose(0.0, 0.0, -10.0, 0.0), 12)
    flags = _recovering(log)
    # Triggered by the fourth alternating action, held for DURATION steps, re-armed only after
    # another full pattern of the planner's own actions.
    assert flags[:3] == [False] * 3
    assert flags[3 : 3 + DURATION] == [True] * DURATION
    assert flags[3 + DURATION : 6 + DURATION] == [False] * 3
    assert flags[6 + DURATION]
    first = log[3][1]
    assert first.recovery is not None and first.recovery.startswith("oscillation")
    assert all(d.action is Action.FORWARD for _, d in log[3 : 3 + DURATION])  # into the open view
    assert all(d.overridden for _, d in log[4 : 3 + DURATION])


def test_low_progress_triggers_a_recovery_that_moves_away() -> None:
    window = ExecutionConfig().progress_window_steps
    log = _fly(
        make_backbone(), lambda step: Action.ROTATE_LEFT, Pose(0.0, 0.0, -10.0, 0.0), window + DURATION + 2
    )
    flags = _recovering(log)
    assert flags[:window] == [False] * window
    assert flags[window : window + DURATION] == [True] * DURATION
    assert not flags[window + DURATION]
    assert (log[window][1].recovery or "").startswith("low progress")
    start, end = log[window][0], log[window + DURATION][0]
    moved_m = start.horizontal_distance_to(end.north_m, end.east_m)
    assert moved_m >= DURATION * ActionSteps().horizontal_m - 1e-6


def test_repeated_fence_refusals_trigger_a_recovery_toward_the_interior() -> None:
    start = Pose(47.5, 10.0, -10.0, 0.0)  # 2.5 m from the north edge, facing it
    log = _fly(make_backbone(), lambda step: Action.FORWARD, start, 3 + DURATION)
    contacts = ExecutionConfig().boundary_contacts_to_recover
    assert _recovering(log)[: contacts - 1] == [False] * (contacts - 1)
    recovery = log[contacts - 1][1].recovery
    assert recovery is not None and recovery.startswith("boundary") and "interior" in recovery
    assert all(d.recovery is not None for _, d in log[contacts - 1 : contacts - 1 + DURATION])
    final = log[-1][0]
    assert final.north_m <= start.north_m  # never pushed further toward the edge
    assert any(d.action.is_translation for _, d in log[contacts - 1 :])


def test_reset_forgets_an_active_recovery() -> None:
    backbone = make_backbone()
    pose = Pose(0.0, 0.0, -10.0, 0.0)
    history = (Action.ROTATE_LEFT, Action.ROTATE_RIGHT, Action.ROTATE_LEFT)
    views = render_viewset(pose, size=32)
    ctx = make_ctx(pose, 10.0, step=3, pose_history=(pose,) * 3, action_history=history)
    assert backbone.filter(PlannerDecision(Action.ROTATE_RIGHT, "dither"), ctx, views).recovery is not None
    backbone.reset()
    later = make_ctx(pose, 10.0, step=4, pose_history=(pose,) * 3)
    decision = backbone.filter(PlannerDecision(Action.ROTATE_LEFT, "scan"), later, views)
    assert decision.recovery is None and decision.action is Action.ROTATE_LEFT
