"""Incremental quadtree coverage Q_t (`app:quadtree`, `alg:quadtree_update`).

A linear quadtree: the leaves are kept as parallel arrays (depth d, indices i, j at that depth, coverage
c) sorted in Morton (Z) order, so that every step of `alg:quadtree_update` runs vectorised over all
leaves at once. Leaf (d, i, j) covers north in [north_min + i*s, +s) and east in [east_min + j*s, +s)
with s = root edge / 2^d; the leaves always tile the root square exactly, and in Morton order each leaf
is one contiguous run of smallest cells, four siblings four consecutive leaves. Internal nodes are
implicit: a node's statistics are the mean and (conservative) minimum of the leaves below it
(``node_summary``).

OctoMap's habits: coverage is clamped to [c_min, c_max]; saturated leaves return early (never split,
never updated); four sibling leaves with equal coverage are pruned back into their parent.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Hashable
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from companion.coverage.config import QuadtreeConfig
from companion.coverage.footprint import Footprint, footprints
from companion.geometry import FloatArray, GridMap
from companion.lru import Lru
from companion.types import ViewSet

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class Leaf:
    """One leaf l: its square support Omega(l) and coverage state c(l)."""

    north_min: float
    east_min: float
    size_m: float
    coverage: float
    depth: int


@dataclass(frozen=True, slots=True)
class CoverageUpdate:
    """What one update of `alg:quadtree_update` did."""

    newly_covered_m2: float
    """Area whose coverage crossed ``covered_threshold`` in this update."""
    downward_area_m2: float
    """Area of F^d inside the root."""
    horizontal_area_m2: float
    """Area of F^h inside the root."""
    leaves_touched: int
    """Leaves (after refinement) with a non-zero overlap rho^d or rho^h that were updated."""
    leaves_split: int
    nodes_pruned: int
    leaf_count: int


def coverage_update(
    c_prev: FloatArray, rho_d: FloatArray, rho_h: FloatArray, config: QuadtreeConfig
) -> FloatArray:
    """U(c, rho^d, rho^h) of `eq:coverage_update`.

    c' = clamp(1 - (1 - c)(1 - kappa_d rho^d)(1 - kappa_h rho^h), c_min, c_max): each observation
    removes a share of what is still unobserved, horizontal visibility with the smaller trust kappa_h.
    Monotone non-decreasing in every argument (below the clamp).
    """
    unobserved = (
        (1.0 - c_prev) * (1.0 - config.downward_trust * rho_d) * (1.0 - config.horizontal_trust * rho_h)
    )
    return np.clip(np.maximum(1.0 - unobserved, c_prev), config.coverage_min, config.coverage_max)


class CoverageQuadtree:
    """Coverage over a square search domain, refined where observations end inside a leaf."""

    def __init__(
        self, config: QuadtreeConfig, center_north_m: float, center_east_m: float, half_extent_m: float
    ) -> None:
        if half_extent_m <= 0:
            raise ValueError(f"half_extent_m must be positive, got {half_extent_m}")
        self.config = config
        self.center_north_m = float(center_north_m)
        self.center_east_m = float(center_east_m)
        self.half_extent_m = float(half_extent_m)
        self.size_m = 2.0 * self.half_extent_m
        self.north_min = self.center_north_m - self.half_extent_m
        self.east_min = self.center_east_m - self.half_extent_m
        ratio = self.size_m / config.min_cell_m
        # Deepest level whose leaves are still at least min_cell_m (tolerant of float round-off).
        self.max_depth = max(0, math.floor(math.log2(ratio) + 1e-9)) if ratio >= 1 else 0
        self.min_leaf_m = self.size_m / (1 << self.max_depth)
        sub = max(0, math.ceil(math.log2(self.min_leaf_m / config.raster_resolution_m) - 1e-9))
        self._raster_per_min_leaf = 1 << sub
        n_raster = (1 << self.max_depth) * self._raster_per_min_leaf
        self._raster = GridMap(
            self.north_min, self.east_min, self.min_leaf_m / self._raster_per_min_leaf, n_raster, n_raster
        )
        n_fine = 1 << self.max_depth
        self._fine = GridMap(self.north_min, self.east_min, self.min_leaf_m, n_fine, n_fine)
        # Morton codes at the finest level: bits of the row index on odd, of the column on even places.
        self._spread = _spread_bits(np.arange(n_fine, dtype=np.int64))
        self._cell_code = (self._spread[:, None] << 1) | self._spread[None, :]
        self._depth: IntArray = np.zeros(1, np.int64)
        self._i: IntArray = np.zeros(1, np.int64)
        self._j: IntArray = np.zeros(1, np.int64)
        self._cov: FloatArray = np.full(1, config.coverage_min)
        self._image: FloatArray | None = None
        self._covered: float | None = None
        """``covered_fraction`` of the current leaves (asked more than once per step); None after a change."""
        self._state: Hashable = (config, self.north_min, self.east_min, self.size_m)
        """Equal for trees whose leaves are equal by construction: built alike, then the same
        integrations of the same footprints (see ``integrate``)."""

    # ----------------------------------------------------------------------------------------------
    # Update (`alg:quadtree_update`)
    # ----------------------------------------------------------------------------------------------

    @property
    def root_area_m2(self) -> float:
        return self.size_m * self.size_m

    def update(self, views: ViewSet) -> CoverageUpdate:
        """Project the views to F^d and F^h and integrate them."""
        f_down, f_horizontal = footprints(views, self.config.footprint)
        return self.integrate(f_down, f_horizontal)

    def integrate(self, downward: Footprint, horizontal: Footprint) -> CoverageUpdate:
        """One update of `alg:quadtree_update` from world-frame footprints F^d and F^h.

        The update is a function of the leaves and the footprints alone, so a tree in the state of
        one that has just integrated the same footprint objects takes its result: the benchmark's
        metric quadtree and the agent's are built alike and fed the same footprints for most targets
        (the agent's F^h reach, bounded by its target's size, is the metric one for mid and big ones).
        """
        key = (self._state, id(downward), id(horizontal))
        done = _integrated.get(key)
        if done is not None and done.downward is downward and done.horizontal is horizontal:
            depth, i, j, cov = done.leaves
            self._depth, self._i, self._j, self._cov = depth.copy(), i.copy(), j.copy(), cov.copy()
            self._image = None
            self._covered = None
            self._state = done.state
            return done.update
        update = self._integrate(downward, horizontal)
        self._state = next(_states)
        leaves = (self._depth.copy(), self._i.copy(), self._j.copy(), self._cov.copy())
        # The entry holds its footprints, so that no other footprint can take their ids.
        _integrated.put(key, _Integrated(downward, horizontal, self._state, leaves, update))
        return update

    def _integrate(self, downward: Footprint, horizontal: Footprint) -> CoverageUpdate:
        cfg = self.config
        window = self._window(downward, horizontal)
        if window is None:
            return CoverageUpdate(0.0, 0.0, 0.0, 0, 0, 0, len(self._cov))
        grid, row0, col0 = window
        mask_d, mask_h = downward.rasterise(grid), horizontal.rasterise(grid)
        integral_d, integral_h = (np.asarray(cv2.integral(m), dtype=np.int64) for m in (mask_d, mask_h))
        cell_m2 = grid.resolution_m**2

        saturated = self._cov >= cfg.coverage_max
        area_d_m2, area_h_m2 = float(mask_d.sum()) * cell_m2, float(mask_h.sum()) * cell_m2
        if saturated.all():
            return CoverageUpdate(0.0, area_d_m2, area_h_m2, 0, 0, 0, len(self._cov))
        keep = ~saturated
        pending = (self._depth[keep], self._i[keep], self._j[keep], self._cov[keep])
        done: list[tuple[IntArray, IntArray, IntArray, FloatArray, FloatArray, FloatArray]] = []
        splits = 0
        while pending[0].size:
            d, i, j, c = pending
            rho_d, rho_h = self._overlap((integral_d, integral_h), d, i, j, row0, col0)
            refine = (d < self.max_depth) & self._partial(rho_d, rho_h, d)
            final = ~refine
            done.append((d[final], i[final], j[final], c[final], rho_d[final], rho_h[final]))
            splits += int(refine.sum())
            pending = self._children(d[refine], i[refine], j[refine], c[refine])

        d, i, j, c_old, rho_d, rho_h = (np.concatenate(parts) for parts in zip(*done, strict=True))
        c_new = coverage_update(c_old, rho_d, rho_h, cfg)
        area = self._leaf_area(d)
        crossed = (c_old < cfg.covered_threshold) & (c_new >= cfg.covered_threshold)
        self._depth = np.concatenate([self._depth[saturated], d])
        self._i = np.concatenate([self._i[saturated], i])
        self._j = np.concatenate([self._j[saturated], j])
        self._cov = np.concatenate([self._cov[saturated], c_new])
        self._sort()
        pruned = self.prune() if cfg.prune_on_update else 0
        return CoverageUpdate(
            newly_covered_m2=float(area[crossed].sum()),
            downward_area_m2=area_d_m2,
            horizontal_area_m2=area_h_m2,
            leaves_touched=int(((rho_d > 0) | (rho_h > 0)).sum()),
            leaves_split=splits,
            nodes_pruned=pruned,
            leaf_count=len(self._cov),
        )

    def prune(self) -> int:
        """Merge four sibling leaves with equal coverage into their parent, until none are left.

        Returns the number of nodes removed (four per merge).
        """
        removed = 0
        while len(self._cov) >= 4:
            d, cov = self._depth, self._cov
            # Four consecutive leaves (Morton order) of one depth, the first at its parent's first
            # cell, are exactly the four children of that parent.
            first = self._code()[:-3]
            parent_cells = np.left_shift(1, 2 * (self.max_depth - d[:-3] + 1)) - 1
            merge = (
                (d[:-3] > 0)
                & (d[:-3] == d[1:-2])
                & (d[:-3] == d[2:-1])
                & (d[:-3] == d[3:])
                & ((first & parent_cells) == 0)
                & (cov[:-3] == cov[1:-2])
                & (cov[:-3] == cov[2:-1])
                & (cov[:-3] == cov[3:])
            )
            starts = np.flatnonzero(merge)
            if not starts.size:
                break
            keep = np.ones(len(cov), bool)
            for offset in (1, 2, 3):
                keep[starts + offset] = False
            self._depth[starts] -= 1
            self._i[starts] >>= 1
            self._j[starts] >>= 1
            self._select(keep)
            removed += 4 * starts.size
        if removed:
            self._image = None
            self._state = next(_states)
        return removed

    # ----------------------------------------------------------------------------------------------
    # Queries
    # ----------------------------------------------------------------------------------------------

    def covered_fraction(self) -> float:
        """Share of the root square's area whose coverage is at least ``covered_threshold``."""
        if self._covered is None:
            area = self._leaf_area(self._depth)
            self._covered = float(area[self._cov >= self.config.covered_threshold].sum() / self.root_area_m2)
        return self._covered

    def covered_fraction_in(
        self, north_min: float, north_max: float, east_min: float, east_max: float
    ) -> float:
        """Covered share of an axis-aligned box; any part of it outside the root counts as not covered."""
        box_m2 = max(0.0, north_max - north_min) * max(0.0, east_max - east_min)
        if box_m2 <= 0.0:
            return 0.0
        size = self._leaf_size(self._depth)
        n0 = self.north_min + self._i * size
        e0 = self.east_min + self._j * size
        dn = np.clip(np.minimum(n0 + size, north_max) - np.maximum(n0, north_min), 0.0, None)
        de = np.clip(np.minimum(e0 + size, east_max) - np.maximum(e0, east_min), 0.0, None)
        covered = self._cov >= self.config.covered_threshold
        return float((dn * de)[covered].sum() / box_m2)

    def coverage_at(self, north_m: npt.ArrayLike, east_m: npt.ArrayLike) -> FloatArray:
        """Coverage of the leaf containing each point; NaN outside the root."""
        i, j = self._fine.world_to_cell(north_m, east_m)
        inside = self._fine.in_bounds(i, j)
        out = np.full(inside.shape, np.nan)
        out[inside] = self._coverage_image()[i[inside], j[inside]]
        return out

    def node_summary(self, depth: int) -> tuple[FloatArray, FloatArray]:
        """Statistics of every node at ``depth`` (shape (2^depth, 2^depth), rows north, columns east).

        Returns (mean, minimum) coverage of the leaves below each node, area-weighted; the minimum is
        the conservative "fully covered" test (a node is saturated when its minimum is c_max).
        """
        if not 0 <= depth <= self.max_depth:
            raise ValueError(f"depth must be in [0, {self.max_depth}], got {depth}")
        n, s = 1 << depth, 1 << (self.max_depth - depth)
        blocks = self._coverage_image().reshape(n, s, n, s)
        return blocks.mean(axis=(1, 3)), blocks.min(axis=(1, 3))

    def leaves(self) -> list[Leaf]:
        size = self._leaf_size(self._depth)
        return [
            Leaf(float(self.north_min + i * s), float(self.east_min + j * s), float(s), float(c), int(d))
            for d, i, j, c, s in zip(self._depth, self._i, self._j, self._cov, size, strict=True)
        ]

    def leaf_arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """All leaves at once: (north_center_m, east_center_m, size_m, coverage), Morton order."""
        size = self._leaf_size(self._depth)
        north = self.north_min + (self._i + 0.5) * size
        east = self.east_min + (self._j + 0.5) * size
        return north, east, size, self._cov.copy()

    def leaf_count(self) -> int:
        return len(self._cov)

    def node_count(self) -> int:
        """Leaves plus internal nodes: every internal node has four children, so n = (4 L - 1) / 3."""
        return (4 * len(self._cov) - 1) // 3

    # ----------------------------------------------------------------------------------------------
    # Internals
    # ----------------------------------------------------------------------------------------------

    def _leaf_size(self, depth: IntArray) -> FloatArray:
        return self.size_m / np.left_shift(1, depth).astype(np.float64)

    def _leaf_area(self, depth: IntArray) -> FloatArray:
        return self._leaf_size(depth) ** 2

    def _partial(self, rho_d: FloatArray, rho_h: FloatArray, depth: IntArray) -> npt.NDArray[np.bool_]:
        """Refine(l): partly observed by F^d or F^h, by more than a sliver."""
        smallest_per_leaf = np.left_shift(1, 2 * (self.max_depth - depth)).astype(np.float64)
        sliver = self.config.split_overlap_min / smallest_per_leaf
        top = self.config.split_overlap_max
        return ((rho_d > sliver) & (rho_d < top)) | ((rho_h > sliver) & (rho_h < top))

    @staticmethod
    def _children(
        d: IntArray, i: IntArray, j: IntArray, c: FloatArray
    ) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
        """The four children of each node, which start from their parent's coverage."""
        di = np.array([0, 0, 1, 1])
        dj = np.array([0, 1, 0, 1])
        return (
            np.repeat(d + 1, 4),
            (2 * i[:, None] + di).ravel(),
            (2 * j[:, None] + dj).ravel(),
            np.repeat(c, 4),
        )

    def _window(self, *fps: Footprint) -> tuple[GridMap, int, int] | None:
        """The part of the root raster under the footprints' bounds: (grid, first row, first column)."""
        bounds = [b for b in (f.bounds() for f in fps) if b is not None]
        if not bounds:
            return None
        window = self._raster.window(
            min(b[0] for b in bounds),
            max(b[1] for b in bounds),
            min(b[2] for b in bounds),
            max(b[3] for b in bounds),
        )
        if window is None:
            return None
        rows, cols = window
        res = self._raster.resolution_m
        grid = GridMap(
            self.north_min + rows.start * res,
            self.east_min + cols.start * res,
            res,
            rows.stop - rows.start,
            cols.stop - cols.start,
        )
        return grid, rows.start, cols.start

    def _overlap(
        self,
        integrals: tuple[npt.NDArray[np.integer], ...],
        d: IntArray,
        i: IntArray,
        j: IntArray,
        row0: int,
        col0: int,
    ) -> list[FloatArray]:
        """rho(l) of `eq:coverage_overlap` for each footprint: its share of each leaf, from the
        footprint's integral image over the raster window starting at (row0, col0)."""
        s = self._raster_per_min_leaf * np.left_shift(1, self.max_depth - d)
        rows, cols = integrals[0].shape[0] - 1, integrals[0].shape[1] - 1
        r = i * s - row0
        c = j * s - col0
        r_lo, r_hi = np.minimum(np.maximum(r, 0), rows), np.minimum(np.maximum(r + s, 0), rows)
        c_lo, c_hi = np.minimum(np.maximum(c, 0), cols), np.minimum(np.maximum(c + s, 0), cols)
        area = (s * s).astype(np.float64)
        return [(a[r_hi, c_hi] - a[r_lo, c_hi] - a[r_hi, c_lo] + a[r_lo, c_lo]) / area for a in integrals]

    def _code(self) -> IntArray:
        """Morton code of each leaf's first smallest cell."""
        shift = self.max_depth - self._depth
        return (self._spread[self._i << shift] << 1) | self._spread[self._j << shift]

    def _sort(self) -> None:
        self._select(np.argsort(self._code(), kind="stable"))

    def _select(self, index: npt.NDArray[np.int64] | npt.NDArray[np.bool_]) -> None:
        """Keep (or reorder to) the leaves at ``index``."""
        self._depth = self._depth[index]
        self._i = self._i[index]
        self._j = self._j[index]
        self._cov = self._cov[index]
        self._image = None
        self._covered = None

    def _coverage_image(self) -> FloatArray:
        """Coverage at the finest level (one value per smallest-leaf cell), rebuilt after a change."""
        if self._image is None:
            # In Morton order a leaf at depth d is a run of 4^(D - d) smallest cells.
            runs = np.repeat(self._cov, np.left_shift(1, 2 * (self.max_depth - self._depth)))
            self._image = runs[self._cell_code]
        return self._image


@dataclass(frozen=True, slots=True)
class _Integrated:
    """One tree's integration of two footprints: the state it reached, its leaves (copies: prune
    edits a tree's arrays in place) and the update it reported."""

    downward: Footprint
    horizontal: Footprint
    state: int
    leaves: tuple[IntArray, IntArray, IntArray, FloatArray]
    update: CoverageUpdate


_integrated: Lru[tuple[Hashable, int, int], _Integrated] = Lru(4)
"""The last integrations (the benchmark's metric quadtree integrates in the event loop's thread,
the agent's in its own)."""
_states = itertools.count()
"""Serial numbers of tree states reached by integration (construction states are tuples)."""


def _spread_bits(x: IntArray) -> IntArray:
    """Put bit k of each value at bit 2k (half of a Morton code)."""
    out = np.zeros_like(x)
    for bit in range(int(x.max()).bit_length() if x.size else 0):
        out |= ((x >> bit) & 1) << (2 * bit)
    return out
