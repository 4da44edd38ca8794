"""Geometry queries on a scene: swept-sphere collision, clearance, voxel occupancy and geodesic distance.

``SceneCollider`` answers where a sphere moving along a straight segment first touches a primitive or
the terrain. Primitives are indexed in a uniform horizontal bucket grid, so a query only tests the
primitives near the motion. Each candidate gets a conservative bound (the box grown by the radius in
its own frame; the cylinder / cone's bounding cylinder grown by the radius); the exact contact is then
found analytically (box faces, cylinder sides and caps) or, at edges, corners, rims and cones, by
refining on the exact point-to-solid distance, which is convex along a straight motion (tolerance
``ColliderConfig.tolerance_m``). Cones are exact solids of revolution (no frustum approximation).
Terrain contact means the sphere centre is within the radius *vertically* of the bilinear height field,
sampled every ``terrain_sample_m`` along the motion (on a slope of angle a the sphere may come within
``r * cos(a)`` of the ground before contact is reported).

``Occupancy`` voxelises the free space (primitives and ground grown by ``inflate_m``), labels its
26-connected components, and measures the geodesic distance by A* (octile heuristic, admissible and
consistent) between the free voxels nearest the start and the goal, shortened by line-of-sight
string pulling and closed by the straight pieces to the true start and goal (UAV-ON
``info.geodesic_distance``).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import numpy.typing as npt

from companion.geometry import GridMap
from sim.world.config import ColliderConfig, OccupancyConfig
from sim.world.scene import PrimitiveKind, Scene

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
Point = tuple[float, float, float]

_BOX, _CYL, _CONE = 0, 1, 2
_KIND_CODE = {PrimitiveKind.BOX: _BOX, PrimitiveKind.CYLINDER: _CYL, PrimitiveKind.CONE: _CONE}


class _PrimitiveTable:
    """All primitives of a scene as flat arrays (local frame: base centre, yaw-rotated axes, z up)."""

    def __init__(self, scene: Scene):
        prims = [p for o in scene.objects for p in o.primitives]
        self.count = len(prims)
        self.kind = np.array([_KIND_CODE[p.kind] for p in prims], dtype=np.int64)
        self.north = np.array([p.north_m for p in prims], dtype=np.float64)
        self.east = np.array([p.east_m for p in prims], dtype=np.float64)
        self.base = np.array([p.base_up_m for p in prims], dtype=np.float64)
        self.height = np.array([p.height_m for p in prims], dtype=np.float64)
        self.half_x = np.array([0.5 * p.size_x_m for p in prims], dtype=np.float64)
        round_kind = self.kind != _BOX
        self.half_y = np.where(round_kind, self.half_x, [0.5 * p.size_y_m for p in prims] if prims else 0.0)
        yaw = np.radians([p.yaw_deg for p in prims]) if prims else np.zeros(0)
        # Round primitives are rotation invariant: give them the identity frame.
        self.cos = np.where(round_kind, 1.0, np.cos(yaw))
        self.sin = np.where(round_kind, 0.0, np.sin(yaw))
        self.reach = np.where(round_kind, self.half_x, np.hypot(self.half_x, self.half_y))
        """Horizontal bounding radius about the centre."""

    def local(self, idx: I64, north: F64 | float, east: F64 | float, up: F64 | float) -> tuple[F64, F64, F64]:
        """World points (broadcast against ``idx``) in the primitives' frames: x, y level, z above base."""
        dn, de = north - self.north[idx], east - self.east[idx]
        c, s = self.cos[idx], self.sin[idx]
        return c * dn + s * de, -s * dn + c * de, up - self.base[idx]

    def distance(self, idx: I64, x: F64, y: F64, z: F64) -> F64:
        """Exact distance from local points to the solids (0 inside), broadcast against ``idx``."""
        kind, hx, hy, h = self.kind[idx], self.half_x[idx], self.half_y[idx], self.height[idx]
        first = int(kind.flat[0])
        if (kind == first).all():
            return _DISTANCE[first](x, y, z, hx, hy, h)
        box, cyl, cone = (f(x, y, z, hx, hy, h) for f in _DISTANCE)
        return np.where(kind == _BOX, box, np.where(kind == _CYL, cyl, cone))


def _vertical_gap(z: F64, h: F64) -> F64:
    return np.maximum(np.maximum(z - h, -z), 0.0)


def _box_distance(x: F64, y: F64, z: F64, hx: F64, hy: F64, h: F64) -> F64:
    dx, dy = np.maximum(np.abs(x) - hx, 0.0), np.maximum(np.abs(y) - hy, 0.0)
    return np.sqrt(dx * dx + dy * dy + _vertical_gap(z, h) ** 2)


def _cylinder_distance(x: F64, y: F64, z: F64, hx: F64, hy: F64, h: F64) -> F64:
    return np.hypot(np.maximum(np.hypot(x, y) - hx, 0.0), _vertical_gap(z, h))


def _cone_distance(x: F64, y: F64, z: F64, hx: F64, hy: F64, h: F64) -> F64:
    """Distance in the (rho, z) half-plane to the triangle (0,0)-(R,0)-(0,H) of a solid cone."""
    rho = np.hypot(x, y)
    inside = (z >= 0.0) & (rho * h + z * hx <= hx * h)
    zero = np.zeros_like(rho)
    base = _segment_distance_2d(rho, z, zero, zero, hx + zero, zero)
    slant = _segment_distance_2d(rho, z, hx + zero, zero, zero, h + zero)
    return np.where(inside, 0.0, np.minimum(base, slant))


_DISTANCE = (_box_distance, _cylinder_distance, _cone_distance)  # indexed by _BOX, _CYL, _CONE


def _segment_distance_2d(px: F64, py: F64, ax: F64, ay: F64, bx: F64, by: F64) -> F64:
    dx, dy = bx - ax, by - ay
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / np.maximum(dx * dx + dy * dy, 1e-300), 0.0, 1.0)
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


def _slab(origin: F64, direction: F64, lo: F64, hi: F64) -> tuple[F64, F64]:
    """Parameter interval where ``origin + t * direction`` lies in [lo, hi] (per element)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - origin) / direction
        t2 = (hi - origin) / direction
    parallel = direction == 0.0
    inside = (origin >= lo) & (origin <= hi)
    enter = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    leave = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return enter, leave


def _disc(x: F64, y: F64, dx: F64, dy: F64, radius: F64) -> tuple[F64, F64]:
    """Parameter interval where the point (x + t dx, y + t dy) lies within ``radius`` of the axis."""
    a = dx * dx + dy * dy
    b = 2.0 * (x * dx + y * dy)
    c = x * x + y * y - radius * radius
    disc = b * b - 4.0 * a * c
    still = a <= 1e-300
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        enter = np.where(still, np.where(c <= 0, -np.inf, np.inf), (-b - root) / (2.0 * a))
        leave = np.where(still, np.where(c <= 0, np.inf, -np.inf), (-b + root) / (2.0 * a))
    missed = ~still & (disc < 0)
    return np.where(missed, np.inf, enter), np.where(missed, -np.inf, leave)


class SceneCollider:
    """Swept-sphere and clearance queries against a scene's primitives and terrain (NED inputs)."""

    def __init__(self, scene: Scene, config: ColliderConfig | None = None):
        self.scene = scene
        self.config = config if config is not None else ColliderConfig()
        self.prims = _PrimitiveTable(scene)
        t = scene.terrain
        _rows, _cols = t.heights_up_m.shape
        reach = float(self.prims.reach.max()) if self.prims.count else 0.0
        extent = max(scene.half_extent_m, abs(t.origin_north_m), abs(t.origin_east_m)) + reach
        self.buckets = GridMap.around(0.0, 0.0, extent, self.config.bucket_m)
        self._build_index()
        self._terrain_top = self._bucket_terrain_max()
        self._samples = np.linspace(0.0, 1.0, self.config.refine_samples)

    def _build_index(self) -> None:
        p, grid = self.prims, self.buckets
        i0, j0 = grid.world_to_cell(p.north - p.reach, p.east - p.reach)
        i1, j1 = grid.world_to_cell(p.north + p.reach, p.east + p.reach)
        i0, i1 = np.clip(i0, 0, grid.rows - 1), np.clip(i1, 0, grid.rows - 1)
        j0, j1 = np.clip(j0, 0, grid.cols - 1), np.clip(j1, 0, grid.cols - 1)
        cells, owners = [], []
        for k in range(p.count):
            ii, jj = np.meshgrid(np.arange(i0[k], i1[k] + 1), np.arange(j0[k], j1[k] + 1), indexing="ij")
            cells.append((ii * grid.cols + jj).ravel())
            owners.append(np.full(ii.size, k, dtype=np.int64))
        flat = np.concatenate(cells) if cells else np.zeros(0, dtype=np.int64)
        own = np.concatenate(owners) if owners else np.zeros(0, dtype=np.int64)
        order = np.argsort(flat, kind="stable")
        self._bucket_members = own[order]
        self._bucket_start = np.searchsorted(flat[order], np.arange(grid.rows * grid.cols + 1))

    def _bucket_terrain_max(self) -> F64:
        """Highest ground that can lie in each bucket.

        The bilinear ground is bounded by the heights at the cell centres around it, so the maximum over
        the centres in a bucket and its eight neighbours bounds the ground in the bucket. Buckets beyond
        the terrain (where the ground is clamped to the edge cells) take the global maximum.
        """
        grid, t = self.buckets, self.scene.terrain
        rows, cols = t.heights_up_m.shape
        terrain_grid = GridMap(t.origin_north_m, t.origin_east_m, t.cell_m, rows, cols)
        north, east = terrain_grid.cell_centers()
        ii, jj = grid.world_to_cell(north, east)
        keep = grid.in_bounds(ii, jj)
        top = np.full(grid.shape, -np.inf)
        np.maximum.at(top, (ii[keep], jj[keep]), t.heights_up_m[keep].astype(np.float64))
        padded = np.pad(top, 1, constant_values=-np.inf)
        around = np.max(
            [padded[di : di + grid.rows, dj : dj + grid.cols] for di in range(3) for dj in range(3)], axis=0
        )
        return np.where(np.isfinite(around), around, float(t.heights_up_m.max()))

    def _bucket_range(
        self, n_lo: float, n_hi: float, e_lo: float, e_hi: float
    ) -> tuple[int, int, int, int] | None:
        grid = self.buckets
        ii, jj = grid.world_to_cell(np.array((n_lo, n_hi)), np.array((e_lo, e_hi)))
        i0, i1 = max(int(ii[0]), 0), min(int(ii[1]), grid.rows - 1)
        j0, j1 = max(int(jj[0]), 0), min(int(jj[1]), grid.cols - 1)
        return None if i0 > i1 or j0 > j1 else (i0, i1, j0, j1)

    def _candidates(self, cells: tuple[int, int, int, int] | None) -> I64:
        if cells is None:
            return np.zeros(0, dtype=np.int64)
        i0, i1, j0, j1 = cells
        cols, start, members = self.buckets.cols, self._bucket_start, self._bucket_members
        if i0 == i1:
            return members[start[i0 * cols + j0] : start[i0 * cols + j1 + 1]]
        found = np.concatenate(
            [members[start[i * cols + j0] : start[i * cols + j1 + 1]] for i in range(i0, i1 + 1)]
        )
        return np.unique(found)

    def _ground_top(self, cells: tuple[int, int, int, int] | None) -> float:
        if cells is None:
            return -math.inf
        i0, i1, j0, j1 = cells
        return float(self._terrain_top[i0 : i1 + 1, j0 : j1 + 1].max())

    # ------------------------------------------------------------------------------------ queries
    def point_clear(self, north_m: float, east_m: float, down_m: float, radius_m: float) -> bool:
        """Whether a sphere of ``radius_m`` at the point touches no primitive and stays above the ground."""
        up = -down_m
        cells = self._bucket_range(
            north_m - radius_m, north_m + radius_m, east_m - radius_m, east_m + radius_m
        )
        near_ground = up - radius_m <= self._ground_top(cells)
        if near_ground and up - self.scene.ground_up_at(north_m, east_m) <= radius_m:
            return False
        idx = self._candidates(cells)
        if idx.size:
            idx = self._near_segment(idx, (north_m, east_m, up), (0.0, 0.0, 0.0), radius_m)
        if idx.size == 0:
            return True
        x, y, z = self.prims.local(idx, np.float64(north_m), np.float64(east_m), np.float64(up))
        return bool(np.all(self.prims.distance(idx, x, y, z) > radius_m))

    def segment_hit(self, start_ned: Point, end_ned: Point, radius_m: float) -> float | None:
        """Fraction in [0, 1] of the motion where the sphere first touches anything; None if clear."""
        n0, e0, u0 = start_ned[0], start_ned[1], -start_ned[2]
        n1, e1, u1 = end_ned[0], end_ned[1], -end_ned[2]
        length = math.dist((n0, e0, u0), (n1, e1, u1))
        if length <= 0.0:
            return None if self.point_clear(n0, e0, -u0, radius_m) else 0.0
        r = radius_m
        cells = self._bucket_range(min(n0, n1) - r, max(n0, n1) + r, min(e0, e1) - r, max(e0, e1) + r)
        best = self._primitive_hit(
            self._candidates(cells), (n0, e0, u0), (n1 - n0, e1 - e0, u1 - u0), r, length
        )
        if min(u0, u1) - r <= self._ground_top(cells):
            ground = self._terrain_hit(
                (n0, e0, u0), (n1 - n0, e1 - e0, u1 - u0), r, 1.0 if best is None else best
            )
            if ground is not None and (best is None or ground < best):
                best = ground
        return best

    def _near_segment(self, idx: I64, origin: Point, delta: Point, r: float) -> I64:
        """Candidates whose vertical range and horizontal bounding circle (grown by r) meet the segment."""
        p = self.prims
        lo_u, hi_u = min(origin[2], origin[2] + delta[2]), max(origin[2], origin[2] + delta[2])
        base = p.base[idx]
        vertical = (base - r <= hi_u) & (base + p.height[idx] + r >= lo_u)
        idx = idx[vertical]
        if idx.size == 0:
            return idx
        dn, de = p.north[idx] - origin[0], p.east[idx] - origin[1]
        span = delta[0] * delta[0] + delta[1] * delta[1]
        t = np.clip((dn * delta[0] + de * delta[1]) / span, 0.0, 1.0) if span > 0 else 0.0
        gap = np.hypot(dn - t * delta[0], de - t * delta[1])
        return idx[gap <= p.reach[idx] + r]

    def _primitive_hit(self, idx: I64, origin: Point, delta: Point, r: float, length: float) -> float | None:
        if idx.size:
            idx = self._near_segment(idx, origin, delta, r)
        if idx.size == 0:
            return None
        p = self.prims
        x, y, z = p.local(idx, np.float64(origin[0]), np.float64(origin[1]), np.float64(origin[2]))
        c, s = p.cos[idx], p.sin[idx]
        dx, dy, dz = c * delta[0] + s * delta[1], -s * delta[0] + c * delta[1], np.full(idx.size, delta[2])
        hx, hy, h = p.half_x[idx], p.half_y[idx], p.height[idx]
        z_in, z_out = _slab(z, dz, -r + 0.0 * h, h + r)
        is_box = p.kind[idx] == _BOX
        bx_in, bx_out = _slab(x, dx, -hx - r, hx + r)
        by_in, by_out = _slab(y, dy, -hy - r, hy + r)
        d_in, d_out = _disc(x, y, dx, dy, hx + r)
        enter = np.maximum(np.where(is_box, np.maximum(bx_in, by_in), d_in), z_in)
        leave = np.minimum(np.where(is_box, np.minimum(bx_out, by_out), d_out), z_out)
        enter = np.maximum(enter, 0.0)
        leave = np.minimum(leave, 1.0)
        live = enter <= leave
        if not live.any():
            return None
        idx, enter, leave = idx[live], enter[live], leave[live]
        x, y, z, dx, dy, dz = x[live], y[live], z[live], dx[live], dy[live], dz[live]
        # Exact where the entry point of the bound lies on a flat face of the grown solid.
        ex, ey, ez = x + enter * dx, y + enter * dy, z + enter * dz
        kind, hx, hy, h = p.kind[idx], p.half_x[idx], p.half_y[idx], p.height[idx]
        outside = (
            (np.abs(ex) > hx + 1e-12).astype(np.int64)
            + (np.abs(ey) > hy + 1e-12).astype(np.int64)
            + ((ez < -1e-12) | (ez > h + 1e-12)).astype(np.int64)
        )
        rho = np.hypot(ex, ey)
        face = np.where(
            kind == _BOX,
            outside <= 1,
            (kind == _CYL) & (((ez >= 0) & (ez <= h)) | (rho <= hx)),
        )
        face &= p.distance(idx, ex, ey, ez) <= r + self.config.tolerance_m
        hits = list(enter[face])
        rest = ~face
        if rest.any():
            refined = self._refine(
                idx[rest],
                (x[rest], y[rest], z[rest]),
                (dx[rest], dy[rest], dz[rest]),
                enter[rest],
                leave[rest],
                r,
                length,
            )
            hits += list(refined[np.isfinite(refined)])
        return float(min(hits)) if hits else None

    def _refine(
        self,
        idx: I64,
        pos: tuple[F64, F64, F64],
        vel: tuple[F64, F64, F64],
        lo: F64,
        hi: F64,
        r: float,
        length: float,
    ) -> F64:
        """First t in [lo, hi] with distance <= r per candidate (inf if none); distance(t) is convex."""
        p, samples, tol = self.prims, self._samples, self.config.tolerance_m / length
        result = np.full(idx.size, np.inf)
        found = np.zeros(idx.size, dtype=bool)  # bracket (lo, hi] holds the first contact
        active = np.ones(idx.size, dtype=bool)
        col = idx[:, None]
        while active.any():
            ts = lo[:, None] + (hi - lo)[:, None] * samples[None, :]
            d = (
                p.distance(
                    col,
                    pos[0][:, None] + ts * vel[0][:, None],
                    pos[1][:, None] + ts * vel[1][:, None],
                    pos[2][:, None] + ts * vel[2][:, None],
                )
                - r
            )
            touching = d <= 0.0
            first = np.argmax(touching, axis=1)
            any_touch = touching.any(axis=1) & active
            at_start = any_touch & (first == 0)
            result[at_start] = ts[at_start, 0]
            active &= ~at_start
            bracket = any_touch & ~at_start
            rows = np.flatnonzero(bracket)
            lo[rows], hi[rows] = ts[rows, first[rows] - 1], ts[rows, first[rows]]
            found |= bracket
            # No sample touches: the minimum lies next to the lowest sample (convexity); prune by the
            # Lipschitz bound.
            search = active & ~any_touch & ~found
            rows = np.flatnonzero(search)
            if rows.size:
                m = np.argmin(d[rows], axis=1)
                spacing = (hi[rows] - lo[rows]) / (samples.size - 1)
                hopeless = d[rows, m] - length * spacing > 0.0
                active[rows[hopeless]] = False
                keep = rows[~hopeless]
                mk = m[~hopeless]
                lo[keep] = ts[keep, np.maximum(mk - 1, 0)]
                hi[keep] = ts[keep, np.minimum(mk + 1, samples.size - 1)]
            converged = active & ((hi - lo) <= tol)
            done = converged & found
            result[done] = hi[done]
            active &= ~converged
        return result

    def _terrain_hit(self, origin: Point, delta: Point, r: float, upto: float) -> float | None:
        horizontal = math.hypot(delta[0], delta[1]) * upto
        count = max(math.ceil(horizontal / self.config.terrain_sample_m), 1) + 1
        t = np.linspace(0.0, upto, count)
        clearance = (
            origin[2]
            + t * delta[2]
            - self.scene.ground_up_m(origin[0] + t * delta[0], origin[1] + t * delta[1])
            - r
        )
        below = np.flatnonzero(clearance <= 0.0)
        if below.size == 0:
            return None
        k = int(below[0])
        if k == 0:
            return 0.0
        c0, c1 = float(clearance[k - 1]), float(clearance[k])
        return float(t[k - 1] + (t[k] - t[k - 1]) * c0 / (c0 - c1))


# ---------------------------------------------------------------------------------------- occupancy

_SQRT2, _SQRT3 = math.sqrt(2.0), math.sqrt(3.0)


class Occupancy:
    """Voxel grid of occupied space with 26-connected free-space components and an A* geodesic."""

    def __init__(
        self,
        scene: Scene,
        cell_m: float | None = None,
        ceiling_up_m: float | None = None,
        config: OccupancyConfig | None = None,
        half_extent_m: float | None = None,
    ):
        base = config if config is not None else OccupancyConfig()
        updates = {k: v for k, v in (("cell_m", cell_m), ("ceiling_up_m", ceiling_up_m)) if v is not None}
        self.config = base.model_copy(update=updates)
        cell = self.config.cell_m
        self.scene = scene
        self.grid = GridMap.around(
            0.0, 0.0, scene.half_extent_m if half_extent_m is None else half_extent_m, cell
        )
        north, east = self.grid.cell_centers()
        ground = scene.ground_up_m(north, east)
        self.floor_up_m = float(np.floor(ground.min() / cell) * cell - cell)
        levels = max(math.ceil((self.config.ceiling_up_m - self.floor_up_m) / cell), 1)
        self.shape = (self.grid.rows, self.grid.cols, levels)
        up = np.asarray(self.floor_up_m + (np.arange(levels) + 0.5) * cell, dtype=np.float64)
        occupied = up[None, None, :] - ground[..., None] <= self.config.inflate_m
        self._rasterise(occupied, up)
        self.occupied = occupied
        self.free = ~occupied
        self._labels = self._label_components()
        self._prepare_search()

    def _rasterise(self, occupied: npt.NDArray[np.bool_], up: F64) -> None:
        prims, grid, cell = _PrimitiveTable(self.scene), self.grid, self.config.cell_m
        inflate = self.config.inflate_m
        north, east = grid.cell_centers()
        for k in range(prims.count):
            reach = prims.reach[k] + inflate
            cells = (
                grid.world_to_cell(prims.north[k] - reach, prims.east[k] - reach),
                grid.world_to_cell(prims.north[k] + reach, prims.east[k] + reach),
            )
            i0, j0 = max(int(cells[0][0]), 0), max(int(cells[0][1]), 0)
            i1, j1 = min(int(cells[1][0]), grid.rows - 1), min(int(cells[1][1]), grid.cols - 1)
            k0 = max(math.floor((prims.base[k] - inflate - self.floor_up_m) / cell), 0)
            k1 = min(
                math.floor((prims.base[k] + prims.height[k] + inflate - self.floor_up_m) / cell),
                up.size - 1,
            )
            if i0 > i1 or j0 > j1 or k0 > k1:
                continue
            idx = np.array([k])
            n = north[i0 : i1 + 1, j0 : j1 + 1, None]
            e = east[i0 : i1 + 1, j0 : j1 + 1, None]
            x, y, z = prims.local(idx, n, e, up[None, None, k0 : k1 + 1])
            occupied[i0 : i1 + 1, j0 : j1 + 1, k0 : k1 + 1] |= prims.distance(idx, x, y, z) <= inflate

    def _label_components(self) -> npt.NDArray[np.int64]:
        """26-connected component label per voxel (the smallest flat index in it); -1 for occupied voxels."""
        size = self.free.size
        big = np.int64(size)
        labels = np.where(self.free, np.arange(size, dtype=np.int64).reshape(self.shape), big)
        while True:
            grown = labels
            for axis in range(3):
                padded = np.pad(
                    grown, [(1, 1) if a == axis else (0, 0) for a in range(3)], constant_values=big
                )
                lo = np.take(padded, np.arange(0, grown.shape[axis]), axis=axis)
                hi = np.take(padded, np.arange(2, grown.shape[axis] + 2), axis=axis)
                grown = np.minimum(grown, np.minimum(lo, hi))
            grown = np.where(self.free, grown, big)
            flat = grown.ravel()
            # Pointer jumping: adopt the label of the voxel one's label names, until stable.
            while True:
                jumped = np.where(flat < big, flat[np.minimum(flat, size - 1)], big)
                if np.array_equal(jumped, flat):
                    break
                flat = jumped
            grown = flat.reshape(self.shape)
            if np.array_equal(grown, labels):
                break
            labels = grown
        return np.where(self.free, labels, -1)

    def _prepare_search(self) -> None:
        nx, ny, nz = self.shape
        self._padded_shape = (nx + 2, ny + 2, nz + 2)
        padded = np.zeros(self._padded_shape, dtype=bool)
        padded[1:-1, 1:-1, 1:-1] = self.free
        self._free_flat = padded.ravel().tobytes()
        sy, sz = (ny + 2) * (nz + 2), nz + 2
        self._strides = (sy, sz)
        cell = self.config.cell_m
        self._neighbours = [
            (di * sy + dj * sz + dk, cell * math.sqrt(di * di + dj * dj + dk * dk))
            for di in (-1, 0, 1)
            for dj in (-1, 0, 1)
            for dk in (-1, 0, 1)
            if (di, dj, dk) != (0, 0, 0)
        ]

    # ------------------------------------------------------------------------------------ queries
    def voxel_of(self, north_m: float, east_m: float, down_m: float) -> tuple[int, int, int]:
        """Voxel indices (i north, j east, k up) of a world point; may be out of the grid."""
        i, j = self.grid.world_to_cell(north_m, east_m)
        k = math.floor((-down_m - self.floor_up_m) / self.config.cell_m)
        return int(i), int(j), k

    def voxel_center(self, i: int, j: int, k: int) -> Point:
        """World NED centre of a voxel."""
        n, e = self.grid.cell_to_world(i, j)
        return float(n), float(e), -(self.floor_up_m + (k + 0.5) * self.config.cell_m)

    def is_free(self, north_m: float, east_m: float, down_m: float) -> bool:
        i, j, k = self.voxel_of(north_m, east_m, down_m)
        nx, ny, nz = self.shape
        return 0 <= i < nx and 0 <= j < ny and 0 <= k < nz and bool(self.free[i, j, k])

    def _nearest_free(self, point: Point, label: int | None, max_m: float) -> tuple[int, int, int] | None:
        """The free voxel (of component ``label`` if given) nearest the point, within ``max_m``."""
        i, j, k = self.voxel_of(*point)
        nx, ny, nz = self.shape
        cell = self.config.cell_m
        reach = math.ceil(max_m / cell) + 1
        i0, i1 = max(i - reach, 0), min(i + reach, nx - 1)
        j0, j1 = max(j - reach, 0), min(j + reach, ny - 1)
        k0, k1 = max(k - reach, 0), min(k + reach, nz - 1)
        if i0 > i1 or j0 > j1 or k0 > k1:
            return None
        window = self._labels[i0 : i1 + 1, j0 : j1 + 1, k0 : k1 + 1]
        ok = window >= 0 if label is None else window == label
        if not ok.any():
            return None
        ii, jj, kk = np.nonzero(ok)
        cn, ce = self.grid.cell_to_world(ii + i0, jj + j0)
        cu = self.floor_up_m + (kk + k0 + 0.5) * cell
        dist = np.sqrt((cn - point[0]) ** 2 + (ce - point[1]) ** 2 + (cu + point[2]) ** 2)
        best = int(np.argmin(dist))
        if dist[best] > max_m:
            return None
        return int(ii[best] + i0), int(jj[best] + j0), int(kk[best] + k0)

    def geodesic_distance_m(self, start_ned: Point, goal_ned: Point) -> float:
        """Shortest free-space path length from start to goal (metres); ``math.inf`` when unreachable.

        The path runs from the start to its nearest free voxel, through free voxels (A*, then shortened
        by line of sight) to the free voxel of the same component nearest the goal, then straight to the
        goal; that last voxel must lie within ``goal_snap_max_m`` of the goal.
        """
        snap = self.config.goal_snap_max_m
        start_voxel = self._nearest_free(start_ned, None, snap)
        if start_voxel is None:
            return math.inf
        label = int(self._labels[start_voxel])
        goal_voxel = self._nearest_free(goal_ned, label, snap)
        if goal_voxel is None:
            return math.inf
        path = self._astar(start_voxel, goal_voxel)
        points = [start_ned, *(self.voxel_center(*v) for v in path), goal_ned]
        return self._shortened_length(points)

    def _astar(self, start: tuple[int, int, int], goal: tuple[int, int, int]) -> list[tuple[int, int, int]]:
        """Voxel path between two voxels of one component (always exists), by A* with the octile heuristic."""
        sy, sz = self._strides
        free = self._free_flat
        cell = self.config.cell_m
        c1, c2, c3 = cell, cell * (_SQRT2 - 1.0), cell * (_SQRT3 - _SQRT2)

        def flat(v: tuple[int, int, int]) -> int:
            return (v[0] + 1) * sy + (v[1] + 1) * sz + (v[2] + 1)

        s, g = flat(start), flat(goal)
        gi, rem = divmod(g, sy)
        gj, gk = divmod(rem, sz)
        best: dict[int, float] = {s: 0.0}
        parent: dict[int, int] = {s: -1}
        closed: set[int] = set()
        heap: list[tuple[float, float, int]] = [(0.0, 0.0, s)]
        neighbours = self._neighbours
        while heap:
            _, neg_g, node = heapq.heappop(heap)
            if node == g:
                break
            if node in closed:
                continue
            closed.add(node)
            g_node = -neg_g
            for delta, cost in neighbours:
                nb = node + delta
                if not free[nb] or nb in closed:
                    continue
                g_nb = g_node + cost
                if g_nb < best.get(nb, math.inf):
                    best[nb] = g_nb
                    parent[nb] = node
                    i, rem = divmod(nb, sy)
                    j, k = divmod(rem, sz)
                    a, b, c = abs(i - gi), abs(j - gj), abs(k - gk)
                    lo, hi = min(a, b, c), max(a, b, c)
                    heapq.heappush(heap, (g_nb + c1 * hi + c2 * (a + b + c - lo - hi) + c3 * lo, -g_nb, nb))
        out = []
        node = g
        while node != -1:
            i, rem = divmod(node, sy)
            j, k = divmod(rem, sz)
            out.append((i - 1, j - 1, k - 1))
            node = parent[node]
        return out[::-1]

    def _line_of_sight(self, a: Point, b: Point) -> bool:
        """Whether every sample of the straight piece a-b lies in a free voxel."""
        length = math.dist(a, b)
        count = max(math.ceil(length / (self.config.line_of_sight_step * self.config.cell_m)), 1) + 1
        t = np.linspace(0.0, 1.0, count)
        n = a[0] + t * (b[0] - a[0])
        e = a[1] + t * (b[1] - a[1])
        d = a[2] + t * (b[2] - a[2])
        i, j = self.grid.world_to_cell(n, e)
        k = np.floor((-d - self.floor_up_m) / self.config.cell_m).astype(np.int64)
        nx, ny, nz = self.shape
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny) & (k >= 0) & (k < nz)
        if not inside.all():
            return False
        return bool(self.free[i, j, k].all())

    def _shortened_length(self, points: list[Point]) -> float:
        """Length of the polyline after greedy string pulling (consecutive points always connect)."""
        total, anchor = 0.0, 0
        while anchor < len(points) - 1:
            reach = anchor + 1
            while reach + 1 < len(points) and self._line_of_sight(points[anchor], points[reach + 1]):
                reach += 1
            total += math.dist(points[anchor], points[reach])
            anchor = reach
        return total
