"""The incremental coverage quadtree: U, adaptive split, pruning, area conservation and queries."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.coverage.config import QuadtreeConfig
from companion.coverage.footprint import Footprint
from companion.coverage.quadtree import CoverageQuadtree, coverage_update
from companion.testing import Box, render_viewset
from companion.types import Pose, ViewSet

CFG = QuadtreeConfig()
NONE = Footprint()
HALF_M = 32.0  # root 64 m: with min_cell_m 2, leaves of 2 m at depth 5


def _tree(config: QuadtreeConfig = CFG) -> CoverageQuadtree:
    return CoverageQuadtree(config, 0.0, 0.0, HALF_M)


def _cov(tree: CoverageQuadtree, north_m: float, east_m: float) -> float:
    return float(tree.coverage_at(np.array([north_m]), np.array([east_m]))[0])


def _probe() -> tuple[np.ndarray, np.ndarray]:
    n, e = np.meshgrid(np.linspace(-31.5, 31.5, 64), np.linspace(-31.5, 31.5, 64), indexing="ij")
    return n.ravel(), e.ravel()


def _tiling_count(tree: CoverageQuadtree) -> np.ndarray:
    """How many leaves cover each smallest cell of the root."""
    n = 1 << tree.max_depth
    count = np.zeros((n, n), np.int64)
    for leaf in tree.leaves():
        i0 = round((leaf.north_min - tree.north_min) / tree.min_leaf_m)
        j0 = round((leaf.east_min - tree.east_min) / tree.min_leaf_m)
        s = round(leaf.size_m / tree.min_leaf_m)
        count[i0 : i0 + s, j0 : j0 + s] += 1
    return count


unit = st.floats(0.0, 1.0, allow_nan=False)


@given(c=st.floats(0.0, 0.95), rd=unit, rh=unit, rd2=unit, rh2=unit)
def test_update_operator_is_monotone_and_clamped(
    c: float, rd: float, rh: float, rd2: float, rh2: float
) -> None:
    def u(c_: float, d: float, h: float) -> float:
        return float(coverage_update(np.array([c_]), np.array([d]), np.array([h]), CFG)[0])

    out = u(c, rd, rh)
    assert CFG.coverage_min <= out <= CFG.coverage_max
    assert out >= c
    assert u(c, max(rd, rd2), max(rh, rh2)) >= u(c, min(rd, rd2), min(rh, rh2))
    assert u(c, 0.0, 0.0) == pytest.approx(c)


def test_downward_is_trusted_more_than_horizontal() -> None:
    full = Footprint.box(-HALF_M, HALF_M, -HALF_M, HALF_M)
    down, horizontal = _tree(), _tree()
    down.integrate(full, NONE)
    horizontal.integrate(NONE, full)
    assert _cov(down, 0.0, 0.0) > _cov(horizontal, 0.0, 0.0) > CFG.coverage_min
    assert down.covered_fraction() == 1.0 and horizontal.covered_fraction() == 0.0


def test_rendered_down_view_covers_more_than_a_horizontal_view_of_the_same_ground() -> None:
    pose = Pose(0.0, 0.0, -10.0, 0.0)
    views = render_viewset(pose, size=64)
    down, front = _tree(), _tree()
    down.update(ViewSet(pose, {"down": views["down"]}, 0))
    front.update(ViewSet(pose, {"down": views["down"], "front": views["front"]}, 0))
    front_only = _tree()
    front_only.update(ViewSet(pose, {"front": views["front"]}, 0))
    assert _cov(down, 0.0, 0.0) == CFG.coverage_max
    assert 0.0 < _cov(front_only, 20.0, 0.0) <= CFG.horizontal_trust + 1e-9
    assert front.covered_fraction() >= down.covered_fraction()


def test_saturation_is_clamped_and_saturated_leaves_return_early() -> None:
    tree = _tree()
    full = Footprint.box(-HALF_M, HALF_M, -HALF_M, HALF_M)
    for _ in range(3):
        tree.integrate(full, full)
    assert _cov(tree, 0.0, 0.0) == CFG.coverage_max
    update = tree.integrate(Footprint.box(1.0, 3.0, 1.0, 3.0), NONE)
    assert update.leaves_touched == 0 and update.leaves_split == 0
    assert tree.leaf_count() == 1


def test_a_full_overlap_does_not_split_a_partial_one_does_down_to_min_cell() -> None:
    tree = _tree()
    tree.integrate(Footprint.box(0.0, HALF_M, 0.0, HALF_M), NONE)  # exactly the north-east quadrant
    assert tree.leaf_count() == 4
    assert sorted(leaf.depth for leaf in tree.leaves()) == [1, 1, 1, 1]

    tree = _tree()
    update = tree.integrate(Footprint.box(-5.3, 4.1, -2.7, 6.6), NONE)
    sizes = [leaf.size_m for leaf in tree.leaves()]
    assert update.leaves_split > 0
    assert min(sizes) == pytest.approx(tree.min_leaf_m)
    assert tree.min_leaf_m >= CFG.min_cell_m
    # The leaf in the middle of the box is fully covered and was not split below the box size.
    inside = [leaf for leaf in tree.leaves() if leaf.coverage == CFG.coverage_max]
    assert max(leaf.size_m for leaf in inside) > tree.min_leaf_m


def test_never_below_min_cell_for_a_non_power_of_two_ratio() -> None:
    config = QuadtreeConfig(min_cell_m=3.0)
    tree = CoverageQuadtree(config, 0.0, 0.0, 50.0)  # 100 / 3 -> 32 leaves of 3.125 m
    tree.integrate(Footprint.box(0.1, 0.9, 0.1, 0.9), Footprint.box(-7.0, -6.2, 3.0, 3.5))
    assert tree.min_leaf_m == pytest.approx(3.125)
    assert min(leaf.size_m for leaf in tree.leaves()) >= config.min_cell_m


def test_pruning_reduces_node_count_and_keeps_coverage() -> None:
    config = QuadtreeConfig(prune_on_update=False)
    tree = _tree(config)
    tree.integrate(Footprint.box(-10.3, 9.7, -12.1, 3.3), NONE)
    tree.integrate(NONE, Footprint.box(-20.0, 25.0, -5.0, 30.0))
    # A second identical downward pass saturates the same leaves again: equal siblings appear.
    tree.integrate(Footprint.box(-30.0, 30.0, -30.0, 30.0), NONE)
    n, e = _probe()
    before_nodes, before_cov = tree.node_count(), tree.coverage_at(n, e)
    before_fraction = tree.covered_fraction()
    removed = tree.prune()
    assert removed > 0
    assert tree.node_count() == before_nodes - removed
    np.testing.assert_array_equal(tree.coverage_at(n, e), before_cov)
    assert tree.covered_fraction() == before_fraction
    assert tree.prune() == 0  # idempotent

    whole = _tree(config)
    whole.integrate(Footprint.box(-3.3, 7.7, 2.2, 9.9), NONE)
    assert whole.node_count() > 1
    whole.integrate(Footprint.box(-HALF_M, HALF_M, -HALF_M, HALF_M), NONE)
    whole.prune()
    assert whole.node_count() == 1 and whole.covered_fraction() == 1.0


def test_prune_on_update_keeps_the_tree_pruned() -> None:
    tree = _tree()
    tree.integrate(Footprint.box(-10.3, 9.7, -12.1, 3.3), NONE)
    tree.integrate(Footprint.box(-HALF_M, HALF_M, -HALF_M, HALF_M), NONE)
    assert tree.node_count() == 1
    assert tree.prune() == 0


boxes = st.tuples(
    st.floats(-40.0, 40.0), st.floats(0.0, 30.0), st.floats(-40.0, 40.0), st.floats(0.0, 30.0), st.booleans()
)


@settings(max_examples=40, deadline=None)
@given(st.lists(boxes, min_size=1, max_size=6), st.booleans())
def test_leaves_always_tile_the_root_and_coverage_never_decreases(
    steps: list[tuple[float, float, float, float, bool]], prune: bool
) -> None:
    tree = _tree(QuadtreeConfig(prune_on_update=prune))
    n, e = _probe()
    previous = tree.coverage_at(n, e)
    for north, height, east, width, downward in steps:
        fp = Footprint.box(north, north + height, east, east + width)
        tree.integrate(fp, NONE) if downward else tree.integrate(NONE, fp)
        leaves = tree.leaves()
        assert sum(leaf.size_m**2 for leaf in leaves) == pytest.approx(tree.root_area_m2)
        assert (_tiling_count(tree) == 1).all()
        assert min(leaf.size_m for leaf in leaves) >= CFG.min_cell_m
        assert all(CFG.coverage_min <= leaf.coverage <= CFG.coverage_max for leaf in leaves)
        assert tree.node_count() == (4 * len(leaves) - 1) // 3
        current = tree.coverage_at(n, e)
        assert (current >= previous).all()
        previous = current


def test_covered_fraction_in_a_box_and_point_queries() -> None:
    tree = _tree()
    tree.integrate(Footprint.box(0.0, HALF_M, 0.0, HALF_M), NONE)
    assert tree.covered_fraction() == pytest.approx(0.25)
    assert tree.covered_fraction_in(0.0, HALF_M, 0.0, HALF_M) == pytest.approx(1.0)
    assert tree.covered_fraction_in(-HALF_M, 0.0, -HALF_M, 0.0) == 0.0
    assert tree.covered_fraction_in(0.0, HALF_M, -HALF_M, HALF_M) == pytest.approx(0.5)
    # Half of this box lies outside the root, which counts as not covered.
    assert tree.covered_fraction_in(0.0, HALF_M, 16.0, 48.0) == pytest.approx(0.5)
    cov = tree.coverage_at(np.array([10.0, -10.0, 100.0]), np.array([10.0, -10.0, 0.0]))
    assert cov[0] == CFG.coverage_max and cov[1] == CFG.coverage_min and np.isnan(cov[2])


def test_internal_nodes_summarise_children_by_mean_and_conservative_min() -> None:
    tree = _tree()
    tree.integrate(Footprint.box(-5.3, 4.1, -2.7, 6.6), Footprint.box(-20.0, 0.0, -20.0, 0.0))
    leaves = tree.leaves()
    mean, low = tree.node_summary(0)
    area = np.array([leaf.size_m**2 for leaf in leaves])
    cov = np.array([leaf.coverage for leaf in leaves])
    assert mean[0, 0] == pytest.approx((area * cov).sum() / area.sum())
    assert low[0, 0] == cov.min()
    child_mean, child_low = tree.node_summary(1)
    assert mean[0, 0] == pytest.approx(child_mean.mean())
    assert low[0, 0] == child_low.min()
    assert (child_low <= child_mean).all()


def test_nothing_covered_behind_an_occluder() -> None:
    pose = Pose(0.0, 0.0, -10.0, 0.0)
    wall = Box(15.0, 0.0, 1.0, 6.0, 0.0, 30.0)
    tree = _tree()
    tree.update(render_viewset(pose, [wall], size=128))
    behind = tree.coverage_at(np.array([20.0, 25.0, 29.0]), np.zeros(3))
    assert (behind == CFG.coverage_min).all()
    assert tree.coverage_at(np.array([12.0]), np.array([0.0]))[0] > CFG.coverage_min


def test_a_tree_in_the_state_of_another_takes_its_integration_and_stays_its_own(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import companion.coverage.quadtree as quadtree

    steps = [
        (Footprint.box(-5.0 + k, 6.0 + k, -3.0, 4.0 + k), Footprint.box(0.0, 14.0, 2.0 * k, 9.0 + k))
        for k in range(6)
    ]
    metric, agent = (CoverageQuadtree(QuadtreeConfig(), 1.0, -2.0, 32.0) for _ in range(2))
    computed: list[int] = []
    inner = quadtree.CoverageQuadtree._integrate
    monkeypatch.setattr(
        quadtree.CoverageQuadtree, "_integrate", lambda self, d, h: computed.append(1) or inner(self, d, h)
    )
    for f_down, f_horizontal in steps:
        want = metric.integrate(f_down, f_horizontal)
        assert agent.integrate(f_down, f_horizontal) == want
    assert len(computed) == len(steps)  # the agent's tree took every result of the metric one
    # The same leaves as a tree that computed each step itself.
    quadtree._integrated.clear()
    kept = quadtree._integrated.size
    monkeypatch.setattr(quadtree._integrated, "size", 0)
    alone = CoverageQuadtree(QuadtreeConfig(), 1.0, -2.0, 32.0)
    for f_down, f_horizontal in steps:
        alone.integrate(f_down, f_horizontal)
    monkeypatch.setattr(quadtree._integrated, "size", kept)
    assert len(computed) == 2 * len(steps)
    for a, b in ((agent, metric), (agent, alone)):
        for x, y in zip(a.leaf_arrays(), b.leaf_arrays(), strict=True):
            assert np.array_equal(x, y)
    # Its own arrays: another footprint for one tree leaves the other as it was.
    before = metric.leaf_arrays()
    agent.integrate(Footprint.box(-20.0, 20.0, -20.0, 20.0), Footprint())
    assert all(np.array_equal(x, y) for x, y in zip(metric.leaf_arrays(), before, strict=True))
    assert agent.covered_fraction() > metric.covered_fraction()
    # A tree built otherwise computes for itself.
    other = CoverageQuadtree(QuadtreeConfig(), 1.0, -2.0, 16.0)
    other.integrate(*steps[0])
    assert len(computed) == 2 * len(steps) + 2
