"""Egocentric regional guidance: bins, validity, candidate and temporal commitment."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.coverage.config import CommitmentConfig, CoverageConfig
from companion.coverage.footprint import Footprint
from companion.coverage.guidance import BINS, CENTRE, RegionalGuidanceModule, preferred_action
from companion.coverage.quadtree import CoverageQuadtree
from companion.types import Action, ActionSteps, Pose

CFG = CoverageConfig()
NONE = Footprint()
STEPS = ActionSteps()
ORIGIN = Pose(0.0, 0.0, -15.0, 0.0)


def _tree() -> CoverageQuadtree:
    return CoverageQuadtree(CFG.quadtree, 0.0, 0.0, 50.0)


def _box_fence(half_m: float) -> Callable[[float, float], bool]:
    return lambda north_m, east_m: abs(north_m) <= half_m and abs(east_m) <= half_m


OPEN = _box_fence(1e3)


def _module(commitment: bool = True, **commit: float) -> RegionalGuidanceModule:
    config = CFG.model_copy(update={"commitment": CommitmentConfig.model_validate(commit)})
    return RegionalGuidanceModule(config, STEPS, commitment)


def _bin_box(pose: Pose, row: int, col: int, pad_m: float = 0.0) -> Footprint:
    """World box of bin (row, col) at a north-facing pose, grown by ``pad_m`` on each side."""
    assert pose.yaw_deg == 0.0
    half = CFG.bins.bin_size_m / 2 + pad_m
    north = pose.north_m + (CENTRE - row) * CFG.bins.bin_size_m
    east = pose.east_m + (col - CENTRE) * CFG.bins.bin_size_m
    return Footprint.box(north - half, north + half, east - half, east + half)


def test_preferred_action_forward_strafe_or_rotate_towards() -> None:
    b = CFG.bins  # forward within 45 degrees of the nose, strafe within 30 of abeam, else rotate
    assert preferred_action(20.0, 0.0, b) is Action.FORWARD
    assert preferred_action(10.0, 10.0, b) is Action.FORWARD
    assert preferred_action(10.0, -10.0, b) is Action.FORWARD
    assert preferred_action(0.0, -20.0, b) is Action.LEFT
    assert preferred_action(10.0, -20.0, b) is Action.LEFT
    assert preferred_action(-10.0, 20.0, b) is Action.RIGHT
    assert preferred_action(-10.0, -10.0, b) is Action.ROTATE_LEFT
    assert preferred_action(-20.0, 10.0, b) is Action.ROTATE_RIGHT


def test_bins_rotate_with_yaw() -> None:
    tree = _tree()
    # A covered region 10 m north, on leaf edges (3.125 m) so that it covers the bin's whole area.
    tree.integrate(Footprint.box(3.125, 15.625, -6.25, 6.25), NONE)
    module = _module()
    module.step(ORIGIN, tree, OPEN)
    terms = module.last_terms()
    assert terms is not None
    assert terms.unknown[1, CENTRE] == pytest.approx(0.0)  # ahead
    assert terms.unknown[CENTRE, 1] > 0.95  # left (the covered box overlaps it by a sliver)
    module.step(Pose(0.0, 0.0, -15.0, 90.0), tree, OPEN)  # after a 90 degree right turn
    terms = module.last_terms()
    assert terms is not None
    assert terms.unknown[CENTRE, 1] == pytest.approx(0.0)  # the region is now on the left
    assert terms.unknown[1, CENTRE] > 0.95
    assert module.scores().shape == (BINS, BINS)


def test_outer_bins_point_to_unexplored_space_beyond_the_grid() -> None:
    tree = _tree()
    tree.integrate(Footprint.box(-50.0, 31.25, -50.0, 50.0), NONE)  # all but a strip far north
    module = _module(commitment=False)
    g = module.step(ORIGIN, tree, OPEN)
    terms = module.last_terms()
    assert terms is not None
    assert terms.unknown[1:].max() == pytest.approx(0.0)
    assert terms.unknown[0].min() > 0.2
    assert g.bin_row == 0 and g.preferred_action is Action.FORWARD


@settings(max_examples=40, deadline=None)
@given(
    poses=st.lists(
        st.tuples(st.floats(-60.0, 60.0), st.floats(-60.0, 60.0), st.floats(-180.0, 179.0)),
        min_size=1,
        max_size=4,
    ),
    fence_half_m=st.floats(8.0, 60.0),
    covered=st.tuples(st.floats(-40.0, 30.0), st.floats(-40.0, 30.0)),
    commitment=st.booleans(),
)
def test_candidate_never_outside_the_fence(
    poses: list[tuple[float, float, float]],
    fence_half_m: float,
    covered: tuple[float, float],
    commitment: bool,
) -> None:
    fence = _box_fence(fence_half_m)
    tree = _tree()
    tree.integrate(Footprint.box(covered[0], covered[0] + 15.0, covered[1], covered[1] + 15.0), NONE)
    module = _module(commitment)
    for north, east, yaw in poses:
        pose = Pose(north, east, -15.0, yaw)
        g = module.step(pose, tree, fence)
        terms = module.last_terms()
        assert terms is not None
        if g.status == "none":
            assert not terms.valid.any()
            continue
        assert (g.bin_row, g.bin_col) != (CENTRE, CENTRE)
        dn, de = pose.body_to_world(g.forward_m, g.right_m)
        assert fence(pose.north_m + dn, pose.east_m + de)
        assert terms.fence[g.bin_row, g.bin_col] >= CFG.bins.min_fence_share


def test_no_valid_bin_gives_status_none() -> None:
    g = _module().step(ORIGIN, _tree(), lambda n, e: False)
    assert g.status == "none" and g.preferred_action is CFG.no_direction_action


def test_blocked_actions_exclude_their_bins() -> None:
    module = _module(commitment=False)
    assert module.step(ORIGIN, _tree(), OPEN).preferred_action is Action.FORWARD
    g = module.step(ORIGIN, _tree(), OPEN, frozenset({Action.FORWARD}))
    assert g.preferred_action is not Action.FORWARD


def _commit_then_weaken(hysteresis: float, steps: int) -> list[tuple[str, float]]:
    """Commit at the origin, then observe the committed bin from afar (still useful, weaker).

    Returns (status, candidate margin over the committed bin) for each later step.
    """
    tree = _tree()
    module = _module(min_duration_steps=4, hysteresis=hysteresis, stale_min_gain_m2=0.0)
    first = module.step(ORIGIN, tree, OPEN)
    assert first.status == "update"
    committed = (first.bin_row, first.bin_col)
    tree.integrate(NONE, _bin_box(ORIGIN, *committed))
    out = []
    for _ in range(steps):
        g = module.step(ORIGIN, tree, OPEN)
        s = module.scores()
        terms = module.last_terms()
        assert terms is not None
        best = np.where(terms.valid, s, -np.inf).max()
        out.append((g.status, float(best - s[committed])))
        if g.status == "update":
            assert (g.bin_row, g.bin_col) != committed
            break
    return out


def test_commitment_keeps_for_the_minimum_duration_then_switches() -> None:
    history = _commit_then_weaken(hysteresis=0.15, steps=6)
    assert [status for status, _ in history[:3]] == ["keep"] * 3
    assert history[0][1] > 0.15  # a much stronger candidate existed all along
    assert history[3][0] == "update"


def test_commitment_switches_only_past_the_hysteresis() -> None:
    margin = _commit_then_weaken(hysteresis=0.15, steps=6)[3][1]
    above = _commit_then_weaken(hysteresis=margin + 0.01, steps=8)
    assert [status for status, _ in above] == ["keep"] * 8
    below = _commit_then_weaken(hysteresis=margin - 0.01, steps=8)
    assert [status for status, _ in below] == ["keep"] * 3 + ["update"]


def test_commitment_switches_on_low_progress_within_the_minimum_duration() -> None:
    module = _module(min_duration_steps=10, stale_window_steps=3, stale_min_gain_m2=1e9)
    tree = _tree()
    first = module.step(ORIGIN, tree, OPEN)
    statuses = [module.step(ORIGIN, tree, OPEN) for _ in range(3)]
    assert [g.status for g in statuses] == ["keep", "keep", "update"]
    assert "progress" in statuses[-1].reason
    assert (statuses[-1].bin_row, statuses[-1].bin_col) != (first.bin_row, first.bin_col)


def test_commitment_switches_when_the_committed_bin_is_explored_blocked_or_revisited() -> None:
    module = _module(min_duration_steps=10, stale_min_gain_m2=0.0)
    tree = _tree()
    first = module.step(ORIGIN, tree, OPEN)
    tree.integrate(_bin_box(ORIGIN, first.bin_row, first.bin_col, pad_m=tree.min_leaf_m), NONE)
    g = module.step(ORIGIN, tree, OPEN)
    assert g.status == "update" and "explored" in g.reason

    module = _module(min_duration_steps=10, stale_min_gain_m2=0.0)
    first = module.step(ORIGIN, _tree(), OPEN)
    g = module.step(ORIGIN, _tree(), OPEN, frozenset({first.preferred_action}))
    assert g.status == "update" and "blocked" in g.reason
    assert g.preferred_action is not first.preferred_action

    module = _module(min_duration_steps=10, stale_min_gain_m2=0.0, stale_visit_load=0.25)
    first = module.step(ORIGIN, _tree(), OPEN)
    # Step back so that the committed bin, read in the new body grid, holds the first pose.
    back = Pose(-first.forward_m, -first.right_m, ORIGIN.down_m, 0.0)
    g = module.step(back, _tree(), OPEN)
    assert g.status == "update" and "revisited" in g.reason


def test_a_stale_commitment_is_kept_when_no_bin_is_more_useful() -> None:
    tree = _tree()
    tree.integrate(Footprint.box(-50.0, 50.0, -50.0, 50.0), NONE)  # everything explored
    module = _module(min_duration_steps=3, stale_min_gain_m2=0.0)
    first = module.step(ORIGIN, tree, OPEN)
    later = [module.step(ORIGIN, tree, OPEN) for _ in range(2)]
    assert all(g.status == "keep" and "no more useful bin" in g.reason for g in later)
    assert all((g.bin_row, g.bin_col) == (first.bin_row, first.bin_col) for g in later)


def test_commitment_bin_id_is_kept_across_rotation() -> None:
    module = _module(min_duration_steps=10, stale_min_gain_m2=0.0)
    tree = _tree()
    first = module.step(ORIGIN, tree, OPEN)
    g = module.step(Pose(0.0, 0.0, -15.0, 45.0), tree, OPEN)
    assert g.status == "keep" and (g.bin_row, g.bin_col) == (first.bin_row, first.bin_col)
    assert (g.forward_m, g.right_m) == (first.forward_m, first.right_m)


def test_without_commitment_the_candidate_is_returned_every_step() -> None:
    module = _module(commitment=False)
    tree = _tree()
    seen = []
    for _ in range(3):
        g = module.step(ORIGIN, tree, OPEN)
        terms = module.last_terms()
        assert terms is not None
        flat = int(np.argmax(np.where(terms.valid, module.scores(), -np.inf)))
        best = (flat // BINS, flat % BINS)
        assert g.status == "candidate" and (g.bin_row, g.bin_col) == best
        seen.append(best)
        tree.integrate(_bin_box(ORIGIN, *best), NONE)  # the candidate changes at once
    assert len(set(seen)) == 3


def test_reset_forgets_the_commitment() -> None:
    module = _module()
    module.step(ORIGIN, _tree(), OPEN)
    assert module.committed_bin is not None
    module.reset()
    assert module.committed_bin is None
    assert module.step(ORIGIN, _tree(), OPEN).reason == "initial commitment"
