"""Egocentric regional guidance with temporal commitment (`sec:c3`, `app:quadtree`).

Every step the quadtree coverage is projected into 5x5 UAV-centred, yaw-aligned bins R_ij
(`eq:egocentric_bins`): row 0 lies farthest ahead, column 0 farthest left, (2, 2) holds the UAV. The
bins are directional: the outer ring reaches out to the edge of the search area, so every leaf falls
in one bin. Near the UAV (inside the 5 x bin_size square) a bin's share of each leaf is measured by
sampling the leaf coverage on a regular grid; a leaf centred farther out is assigned whole to the
outer bin in its direction, which keeps the way to distant unexplored space visible. Each bin
gets S = S_opp + S_reach - S_pen (`eq:regional_score`) from coverage geometry, the fence, the search
area and a coarse visit history only -- belief values are never read. The candidate is the best
geometrically valid bin (`eq:regional_candidate`); the commitment keeps or updates a bin *identifier*
(`eq:region_commitment`), which the next step reads in its own body-frame grid.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

import cv2
import numpy as np
import numpy.typing as npt

from companion.coverage.config import BinsConfig, CoverageConfig, QuadtreeConfig
from companion.coverage.quadtree import CoverageQuadtree
from companion.geometry import FloatArray, GridMap
from companion.planning.context import RegionalGuidance
from companion.types import Action, ActionSteps, Pose

BINS = 5
"""Bins per side of the egocentric grid (fixed by the planner contract, `eq:egocentric_bins`)."""
CENTRE = BINS // 2
BoolArray = npt.NDArray[np.bool_]
_UAV_BIN = np.zeros((BINS, BINS), bool)
_UAV_BIN[CENTRE, CENTRE] = True
_UAV_BIN.setflags(write=False)
# Fence answers are cached per world point at this precision (far below any fence tolerance).
_FENCE_KEY_M = 1e-6


class PointsFence(Protocol):
    """A fence that answers many points at once (``companion.safety.geofence.Geofence``)."""

    def contains_points(self, north_m: FloatArray, east_m: FloatArray) -> BoolArray: ...


FenceTest = Callable[[float, float], bool] | PointsFence
"""The fence of the guidance: a point test (a callable), or a fence that tests whole arrays (much
cheaper; not callable itself)."""


class GuidanceStatus(StrEnum):
    KEEP = "keep"
    UPDATE = "update"
    CANDIDATE = "candidate"
    NONE = "none"


@dataclass(frozen=True, slots=True)
class BinTerms:
    """The per-bin terms of `eq:regional_score`, each of shape (5, 5), for the record and plots."""

    unknown: FloatArray
    """Unknown-area ratio: mean of (1 - normalised coverage) over the bin's area inside the search area
    (for the outer ring, out to the search area's edge); 0 without such area."""
    frontier: FloatArray
    """Share of the bin that is unknown space next to covered space."""
    interior: FloatArray
    """Share of the bin that is unknown space mostly surrounded by covered space."""
    heading: FloatArray
    """(1 + cos bearing) / 2 of the bin centre."""
    support: FloatArray
    """Share of the bin inside the search area (the quadtree root)."""
    travel: FloatArray
    """Actions needed to get there (translations plus rotations), normalised by the farthest bin."""
    fence: FloatArray
    """Share of the bin inside the fence."""
    visits: FloatArray
    """Visitation load in [0, 1] from the coarse pose history."""
    valid: BoolArray
    """Membership of C_t: fence and support shares high enough, centre in the fence, not the UAV's
    own bin, preferred action not blocked."""


def preferred_action(forward_m: float, right_m: float, config: BinsConfig) -> Action:
    """The UAV-ON action that best heads towards a body-frame offset: forward, strafe or rotate towards."""
    bearing_deg = math.degrees(math.atan2(right_m, forward_m))
    if abs(bearing_deg) <= config.forward_cone_deg:
        return Action.FORWARD
    if abs(abs(bearing_deg) - 90.0) <= config.lateral_cone_deg:
        return Action.RIGHT if bearing_deg > 0 else Action.LEFT
    return Action.ROTATE_RIGHT if bearing_deg > 0 else Action.ROTATE_LEFT


class _BinGeometry:
    """Body-frame sample layouts of the 5x5 grid and the terms that depend on geometry only."""

    def __init__(self, config: BinsConfig, steps: ActionSteps) -> None:
        size, n, m = config.bin_size_m, config.samples_per_bin, config.fence_subdivisions
        half = BINS * size / 2.0
        along = half - (np.arange(BINS * n) + 0.5) * size / n
        self.sample_forward, self.sample_right = np.meshgrid(along, -along, indexing="ij")
        lattice = half - np.arange(BINS * m + 1) * size / m
        self.fence_forward, self.fence_right = np.meshgrid(lattice, -lattice, indexing="ij")
        # Trapezoid weights of the m+1 lattice points along one bin edge (they sum to 1).
        self.fence_weights = np.ones(m + 1) / m
        self.fence_weights[[0, -1]] /= 2.0
        offsets = (CENTRE - np.arange(BINS)) * size
        self.centre_forward, self.centre_right = np.meshgrid(offsets, -offsets, indexing="ij")
        self.actions = [
            [
                preferred_action(self.centre_forward[r, c], self.centre_right[r, c], config)
                for c in range(BINS)
            ]
            for r in range(BINS)
        ]
        bearing = np.arctan2(self.centre_right, self.centre_forward)
        self.heading = np.where(_UAV_BIN, 0.0, (1.0 + np.cos(bearing)) / 2.0)
        rotations = np.array(
            [
                [0.0 if a in (Action.FORWARD, Action.LEFT, Action.RIGHT) else 1.0 for a in row]
                for row in self.actions
            ]
        )
        turn_steps = rotations * np.abs(np.degrees(bearing)) / steps.yaw_deg
        travel = np.hypot(self.centre_forward, self.centre_right) / steps.horizontal_m + turn_steps
        self.travel = travel / travel.max()

    @staticmethod
    def to_world(pose: Pose, forward_m: FloatArray, right_m: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Vectorised ``Pose.body_to_world`` plus the pose position."""
        yaw = math.radians(pose.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        return pose.north_m + forward_m * c - right_m * s, pose.east_m + forward_m * s + right_m * c

    @staticmethod
    def to_bins(
        pose: Pose, north_m: FloatArray, east_m: FloatArray, size_m: float
    ) -> tuple[FloatArray, FloatArray]:
        """Bin (row, column) of world points, as floats (outside the grid when not in [0, 5))."""
        yaw = math.radians(pose.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        dn, de = north_m - pose.north_m, east_m - pose.east_m
        forward, right = dn * c + de * s, -dn * s + de * c
        half = BINS * size_m / 2.0
        return np.floor((half - forward) / size_m), np.floor((right + half) / size_m)


def _lattice_share(inside: BoolArray, m: int, weights: FloatArray) -> FloatArray:
    """Trapezoid-rule area share of each bin from a (5m+1, 5m+1) lattice, separably -> (5, 5)."""
    values = inside.astype(np.float64)
    span = BINS * m
    rows = sum(w * values[i : i + span : m] for i, w in enumerate(weights))
    return sum(w * rows[:, i : i + span : m] for i, w in enumerate(weights))


def _unknownness(coverage: FloatArray, config: QuadtreeConfig) -> FloatArray:
    """1 - coverage normalised to [c_min, c_max]: 1 never observed, 0 saturated."""
    span = config.coverage_max - config.coverage_min
    return 1.0 - np.clip((coverage - config.coverage_min) / span, 0.0, 1.0)


def _bin_sum(samples: FloatArray, n: int) -> FloatArray:
    """Sum of a (5n, 5n) sample image over each bin -> (5, 5)."""
    # Two single-axis sums: much faster than one reduction over axes (1, 3) on small inner axes.
    return samples.reshape(BINS, n, BINS, n).sum(axis=3).sum(axis=1)


class RegionalGuidanceModule:
    """C3's regional proposal and temporal commitment; one instance per episode (``reset`` between)."""

    def __init__(self, config: CoverageConfig, steps: ActionSteps, commitment_enabled: bool) -> None:
        self.config = config
        self.commitment_enabled = commitment_enabled
        self._geo = _BinGeometry(config.bins, steps)
        # Coarse visit history: counts per world cell (GridMap converts; the dict holds the cells seen).
        self._visit_grid = GridMap(0.0, 0.0, config.bins.visit_cell_m, 0, 0)
        self.reset()

    def reset(self) -> None:
        """Forget the commitment, the visit history and the progress window (a new episode)."""
        self._visits: dict[tuple[int, int], int] = {}
        self._fence_cache: dict[tuple[int, int], bool] = {}
        self._fence_fn: Callable[[float, float], bool] | None = None
        self._fence_yaw_deg = math.nan
        self._committed: tuple[int, int] | None = None
        self._held_steps = 0
        self._gains: deque[float] = deque(maxlen=self.config.commitment.stale_window_steps)
        self._last_covered_m2: float | None = None
        self._scores = np.zeros((BINS, BINS))
        self._terms: BinTerms | None = None

    def scores(self) -> FloatArray:
        """The last 5x5 score grid S_t(R_ij)."""
        return self._scores.copy()

    def last_terms(self) -> BinTerms | None:
        """The last per-bin terms (None before the first step)."""
        return self._terms

    @property
    def committed_bin(self) -> tuple[int, int] | None:
        return self._committed

    def step(
        self,
        pose: Pose,
        tree: CoverageQuadtree,
        fence_contains: FenceTest,
        blocked_actions: frozenset[Action] = frozenset(),
    ) -> RegionalGuidance:
        """Score the bins at ``pose`` and return the committed (or instantaneous) direction."""
        self._record(pose, tree)
        terms = self._bin_terms(pose, tree, fence_contains, blocked_actions)
        w = self.config.weights
        s_opp = w.unknown * terms.unknown + w.frontier * terms.frontier + w.interior * terms.interior
        s_reach = w.heading * terms.heading + w.support * terms.support
        s_pen = w.travel * terms.travel + w.boundary * (1.0 - terms.fence) + w.visits * terms.visits
        self._scores = s_opp + s_reach - s_pen
        self._terms = terms
        candidate = self._best(terms.valid)
        if not self.commitment_enabled:
            if candidate is None:
                return self._none("no geometrically valid bin")
            return self._guidance(candidate, GuidanceStatus.CANDIDATE, "instantaneous candidate")
        return self._commit(candidate, terms, blocked_actions)

    # ----------------------------------------------------------------------------------------------

    def _record(self, pose: Pose, tree: CoverageQuadtree) -> None:
        i, j = self._visit_grid.world_to_cell(pose.north_m, pose.east_m)
        cell = (int(i), int(j))
        self._visits[cell] = self._visits.get(cell, 0) + 1
        covered_m2 = tree.covered_fraction() * tree.root_area_m2
        if self._last_covered_m2 is not None:
            self._gains.append(covered_m2 - self._last_covered_m2)
        self._last_covered_m2 = covered_m2

    def _bin_terms(
        self,
        pose: Pose,
        tree: CoverageQuadtree,
        fence_contains: FenceTest,
        blocked_actions: frozenset[Action],
    ) -> BinTerms:
        cfg, geo, qt = self.config.bins, self._geo, tree.config
        n = cfg.samples_per_bin
        north, east = geo.to_world(pose, geo.sample_forward, geo.sample_right)
        cov = tree.coverage_at(north, east)
        in_root = ~np.isnan(cov)
        covered = in_root & (cov >= qt.covered_threshold)
        uncovered = in_root & ~covered
        per_bin = float(n * n)

        k = 2 * cfg.interior_radius_samples + 1
        near_covered, near_root = (
            cv2.boxFilter(a.astype(np.float32), -1, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
            for a in (covered, in_root)
        )
        interior = uncovered & (near_covered >= cfg.interior_min_covered_share * np.maximum(near_root, 1.0))
        touching = np.zeros_like(covered)
        touching[1:] |= covered[:-1]
        touching[:-1] |= covered[1:]
        touching[:, 1:] |= covered[:, :-1]
        touching[:, :-1] |= covered[:, 1:]
        frontier = uncovered & touching & ~interior

        inside = self._fence_lattice(pose, fence_contains)
        m = cfg.fence_subdivisions
        fence = _lattice_share(inside, m, geo.fence_weights)
        centre_inside = inside[m // 2 :: m, m // 2 :: m]

        support = _bin_sum(in_root.astype(np.float64), n) / per_bin
        sample_m2 = (cfg.bin_size_m / n) ** 2
        far_unknown_m2, far_m2 = self._far_field(pose, tree)
        unknown_m2 = _bin_sum(np.where(in_root, _unknownness(cov, qt), 0.0), n) * sample_m2
        area_m2 = support * per_bin * sample_m2 + far_m2
        unknown = np.divide(
            unknown_m2 + far_unknown_m2, area_m2, out=np.zeros_like(area_m2), where=area_m2 > 0.0
        )
        valid = (fence >= cfg.min_fence_share) & centre_inside & (support >= cfg.min_support) & ~_UAV_BIN
        if blocked_actions:
            blocked = np.array([[a in blocked_actions for a in row] for row in geo.actions])
            valid &= ~blocked
        return BinTerms(
            unknown=unknown,
            frontier=_bin_sum(frontier.astype(np.float64), n) / per_bin,
            interior=_bin_sum(interior.astype(np.float64), n) / per_bin,
            heading=geo.heading,
            support=support,
            travel=geo.travel,
            fence=fence,
            visits=self._visit_load(pose),
            valid=valid,
        )

    def _fence_lattice(self, pose: Pose, fence_contains: FenceTest) -> BoolArray:
        """Fence membership of the lattice points at ``pose``.

        A fence that tests arrays answers the whole lattice in one call. A scalar callable is the
        dearest part of a step, so its answers are cached by world point while the heading and the
        fence stay the same: a translation by a multiple of the lattice spacing (bin /
        fence_subdivisions: 5 m by default, the UAV-ON step) moves the lattice onto itself and leaves
        one new row or column to ask about.
        """
        north, east = self._geo.to_world(pose, self._geo.fence_forward, self._geo.fence_right)
        if not callable(fence_contains):  # cheaper than isinstance on a runtime-checkable protocol
            return fence_contains.contains_points(north, east)
        if fence_contains != self._fence_fn or pose.yaw_deg != self._fence_yaw_deg:
            self._fence_cache.clear()
            self._fence_fn, self._fence_yaw_deg = fence_contains, pose.yaw_deg
        keys = zip(
            np.round(north.ravel() / _FENCE_KEY_M).astype(np.int64).tolist(),
            np.round(east.ravel() / _FENCE_KEY_M).astype(np.int64).tolist(),
            strict=True,
        )
        cache = self._fence_cache
        out = []
        for key, n, e in zip(keys, north.ravel().tolist(), east.ravel().tolist(), strict=True):
            inside = cache.get(key)
            if inside is None:
                inside = cache[key] = bool(fence_contains(n, e))
            out.append(inside)
        return np.array(out).reshape(north.shape)

    def _far_field(self, pose: Pose, tree: CoverageQuadtree) -> tuple[FloatArray, FloatArray]:
        """(unknown area, area) in m2 per bin of the leaves centred beyond the 5x5 square."""
        north, east, size, cov = tree.leaf_arrays()
        rows, cols = self._geo.to_bins(pose, north, east, self.config.bins.bin_size_m)
        far = (rows < 0) | (rows >= BINS) | (cols < 0) | (cols >= BINS)
        flat = (np.clip(rows[far], 0, BINS - 1) * BINS + np.clip(cols[far], 0, BINS - 1)).astype(np.int64)
        area = size[far] ** 2
        unknown = _unknownness(cov[far], tree.config)
        unknown_m2 = np.asarray(np.bincount(flat, area * unknown, BINS * BINS), np.float64)
        area_m2 = np.asarray(np.bincount(flat, area, BINS * BINS), np.float64)
        return unknown_m2.reshape(BINS, BINS), area_m2.reshape(BINS, BINS)

    def _visit_load(self, pose: Pose) -> FloatArray:
        cells = np.array(list(self._visits.keys()), dtype=np.int64)
        counts = np.array(list(self._visits.values()), dtype=np.float64)
        north, east = self._visit_grid.cell_to_world(cells[:, 0], cells[:, 1])
        rows, cols = self._geo.to_bins(pose, north, east, self.config.bins.bin_size_m)
        inside = (rows >= 0) & (rows < BINS) & (cols >= 0) & (cols < BINS)
        flat = (rows[inside] * BINS + cols[inside]).astype(np.int64)
        # Whole counts: their float sum is exact in any order, so bincount matches np.add.at.
        load = np.bincount(flat, counts[inside], BINS * BINS).reshape(BINS, BINS)
        return np.minimum(load / self.config.bins.visit_saturation, 1.0)

    def _best(self, valid: BoolArray, exclude: tuple[int, int] | None = None) -> tuple[int, int] | None:
        mask = valid.copy()
        if exclude is not None:
            mask[exclude] = False
        if not mask.any():
            return None
        flat = int(np.argmax(np.where(mask, self._scores, -np.inf)))
        return flat // BINS, flat % BINS

    def _commit(
        self, candidate: tuple[int, int] | None, terms: BinTerms, blocked_actions: frozenset[Action]
    ) -> RegionalGuidance:
        """`eq:region_commitment`: KEEP the committed bin id or UPDATE it to the candidate."""
        cfg = self.config.commitment
        com = self._committed
        if com is None:
            return self._switch(candidate, "initial commitment")
        self._held_steps += 1
        if self._geo.actions[com[0]][com[1]] in blocked_actions:
            return self._switch(self._best(terms.valid, exclude=com), "committed direction blocked")
        if not terms.valid[com]:
            return self._switch(candidate, "committed bin no longer valid")
        stale = self._stale_reason(com, terms)
        note = ""
        if stale:
            # Leave a stale direction for one that still has something to explore; when there is
            # none, switching would only oscillate, and the ordinary rules below decide.
            useful = terms.valid & (terms.unknown >= cfg.min_useful_unknown)
            alternative = self._best(useful, exclude=com)
            if alternative is not None:
                return self._switch(alternative, stale)
            note = f"{stale}, no more useful bin; "
        if self._held_steps < cfg.min_duration_steps:
            return self._guidance(com, GuidanceStatus.KEEP, note + "minimum commitment duration")
        if candidate is not None and candidate != com:
            margin = self._scores[candidate] - self._scores[com]
            if margin > cfg.hysteresis:
                return self._switch(candidate, note + f"candidate stronger by {margin:.2f}")
        return self._guidance(com, GuidanceStatus.KEEP, note or "useful and progressing")

    def _stale_reason(self, com: tuple[int, int], terms: BinTerms) -> str:
        cfg = self.config.commitment
        if terms.unknown[com] < cfg.min_useful_unknown:
            return "committed bin explored"
        if terms.visits[com] >= cfg.stale_visit_load:
            return "committed bin revisited"
        window = self._gains.maxlen or 0
        if len(self._gains) == window and sum(self._gains) < cfg.stale_min_gain_m2:
            return "low coverage progress"
        return ""

    def _switch(self, target: tuple[int, int] | None, reason: str) -> RegionalGuidance:
        self._held_steps = 0
        self._gains.clear()
        self._committed = target
        if target is None:
            return self._none(f"{reason}; no geometrically valid bin")
        return self._guidance(target, GuidanceStatus.UPDATE, reason)

    def _guidance(self, bin_id: tuple[int, int], status: GuidanceStatus, reason: str) -> RegionalGuidance:
        r, c = bin_id
        geo = self._geo
        return RegionalGuidance(
            bin_row=r,
            bin_col=c,
            forward_m=float(geo.centre_forward[r, c]),
            right_m=float(geo.centre_right[r, c]),
            score=float(self._scores[r, c]),
            preferred_action=geo.actions[r][c],
            status=status,
            reason=reason,
        )

    def _none(self, reason: str) -> RegionalGuidance:
        return RegionalGuidance(
            bin_row=CENTRE,
            bin_col=CENTRE,
            forward_m=0.0,
            right_m=0.0,
            score=0.0,
            preferred_action=self.config.no_direction_action,
            status=GuidanceStatus.NONE,
            reason=reason,
        )
