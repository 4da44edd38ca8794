"""Phi_L^v of `eq:view_projection`: where one view's observation lands on the search grid.

A kernel is the spatial factor Phi in [0, 1] on a window of the grid; the belief map scales it by
alpha_L(m) * kappa and clips it. Phi is the product of

* distance-band modulation: the horizontal range of a cell from the camera against the band's metric
  extent (soft edges), or, when the depth image returns a surface at the claimed image point, a spread
  around that surface's range (the band is coarse, the depth return is metric);
* angular support: a von Mises bump around the bearing of the claimed image point (point, else the
  centre of the box); without one the angular term is flat and the caller applies its lower,
  layer-specific weight;
* depth-informed visibility: per bearing (one strided column of the depth image) the horizontal range
  interval the view actually saw, from the nearest to the farthest surface; nothing behind the first
  surface along a ray is written.

Horizontal views are assumed level (the rig is gimbal-stabilised, `companion.geometry`), so every
pixel of one depth column shares one horizontal bearing. The downward view is projected into its
ground footprint: the cells its depth points land in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from companion.belief.config import BeliefConfig
from companion.geometry import GridMap, pixel_ray_world, unit_rays
from companion.planning.config import DistanceBands
from companion.types import CameraFrame, CameraIntrinsics, DistanceBand, ViewObservation

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]

_CLIP_EPS_M = 1e-3
"""A depth within this of the clip range is a miss (same test as ``geometry.depth_to_world_points``)."""


@dataclass(frozen=True, slots=True)
class Claim:
    """What of an observation the projection uses: the band and the claimed image location
    (``box_uv`` is (u_min, v_min, u_max, v_max), normalised like every image point)."""

    band: DistanceBand
    point_uv: tuple[float, float] | None = None
    box_uv: tuple[float, float, float, float] | None = None

    @staticmethod
    def of(obs: ViewObservation) -> Claim:
        return Claim(obs.band, obs.target_point_uv, obs.target_box_uv)

    @property
    def image_point(self) -> tuple[float, float] | None:
        """The claimed point, else the centre of the claimed box."""
        if self.point_uv is not None:
            return self.point_uv
        if self.box_uv is not None:
            u0, v0, u1, v1 = self.box_uv
            return 0.5 * (u0 + u1), 0.5 * (v0 + v1)
        return None

    @property
    def box_half_width_u(self) -> float:
        """Half the box width in normalised image units (0 without a box)."""
        return 0.0 if self.box_uv is None else 0.5 * abs(self.box_uv[2] - self.box_uv[0])


@dataclass(frozen=True, slots=True)
class Kernel:
    """Phi on the window ``[rows, cols]`` of the grid; ``localised``: angular support around a claimed
    point (otherwise the angular term is flat and the caller applies its unlocalised weight)."""

    rows: slice
    cols: slice
    phi: F32
    localised: bool


def _point_depth_m(frame: CameraFrame, u: float, v: float, window_px: int) -> float | None:
    """Nearest depth return within ``window_px`` of a normalised image point; None if all miss."""
    h, w = frame.depth_m.shape
    col = min(max(int(u * w), 0), w - 1)
    row = min(max(int(v * h), 0), h - 1)
    patch = frame.depth_m[
        max(row - window_px, 0) : row + window_px + 1, max(col - window_px, 0) : col + window_px + 1
    ]
    depth = float(patch.min())
    return depth if depth < frame.max_range_m - _CLIP_EPS_M else None


@lru_cache(maxsize=16)
def _strided_rays(intrinsics: CameraIntrinsics, stride: int) -> F64:
    """Optical-frame unit rays of every ``stride``-th depth row and column as a contiguous (3, N) array
    (row-major pixel order), so that rotating them is one small matrix product; cached."""
    rays = np.ascontiguousarray(unit_rays(intrinsics)[::stride, ::stride].reshape(-1, 3).T)
    rays.setflags(write=False)
    return rays


@lru_cache(maxsize=16)
def _column_geometry(
    intrinsics: CameraIntrinsics, stride: int, down_row: tuple[float, float, float]
) -> tuple[F32, npt.NDArray[np.bool_]]:
    """Horizontal fraction of each strided ray and whether it points at or below the horizon, shaped
    like the strided depth image.

    ``down_row`` is the world-down row of the camera rotation: constant for a gimbal-stabilised camera,
    so the cache hits on every frame.
    """
    shape = (len(range(0, intrinsics.height, stride)), len(range(0, intrinsics.width, stride)))
    down = (np.asarray(down_row) @ _strided_rays(intrinsics, stride)).reshape(shape)
    horizontal = np.sqrt(np.clip(1.0 - down * down, 0.0, 1.0)).astype(np.float32)
    horizontal.setflags(write=False)
    level_or_down = down >= 0.0
    level_or_down.setflags(write=False)
    return horizontal, level_or_down


@lru_cache(maxsize=64)
def _bin_columns(
    bins: int,
    heading_rad: float,
    left_rad: float,
    right_rad: float,
    cx: float,
    fx: float,
    stride: int,
    columns: int,
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """World-bearing bins inside a level camera's field of view and the strided depth column each one
    looks through; cached (headings repeat: the vehicle turns in fixed steps)."""
    bin_rad = 2.0 * math.pi / bins
    first = math.floor((heading_rad + left_rad + math.pi) / bin_rad)
    last = math.ceil((heading_rad + right_rad + math.pi) / bin_rad)
    index = np.arange(first, last + 1)
    theta = (index + 0.5) * bin_rad - math.pi - heading_rad
    in_fov = (theta >= left_rad) & (theta < right_rad)
    column = np.minimum(((cx + fx * np.tan(theta[in_fov])) // stride).astype(np.intp), columns - 1)
    index = index[in_fov] % bins
    index.setflags(write=False)
    column.setflags(write=False)
    return index, column


class PolarGrid:
    """Horizontal range, world bearing and bearing bin of every cell centre seen from one position
    (float32; bearings in radians from north, clockwise, in [-pi, pi])."""

    def __init__(self, centers: tuple[F32, F32], north_m: float, east_m: float, bins: int) -> None:
        self.north_m, self.east_m = north_m, east_m
        dn = centers[0] - np.float32(north_m)
        de = centers[1] - np.float32(east_m)
        self.range_m: F32 = np.sqrt(dn * dn + de * de)
        self.bearing_rad: F32 = np.arctan2(de, dn)
        scale = np.float32(bins / (2.0 * math.pi))
        self.bin = np.minimum(((self.bearing_rad + np.float32(math.pi)) * scale).astype(np.intp), bins - 1)


class HorizontalView:
    """A level camera: position, heading and field of view; its visibility lookup is built on demand."""

    def __init__(self, frame: CameraFrame, stride: int) -> None:
        self.frame = frame
        self.stride = stride
        tf = frame.tf_camera_to_world
        self.north_m = float(tf[0, 3])
        self.east_m = float(tf[1, 3])
        self.heading_rad = math.atan2(float(tf[1, 2]), float(tf[0, 2]))
        k = frame.depth_intrinsics
        self.fx, self.cx, self.width = k.fx, k.cx, k.width
        self.left_rad = -math.atan(k.cx / k.fx)
        self.right_rad = math.atan((k.width - k.cx) / k.fx)
        self.visibility: tuple[F32, F32] | None = None
        """(nearest - tolerance, farthest + tolerance) seen range per bearing bin; set by the projector."""

    def profile(self) -> tuple[F32, F32]:
        """Per strided depth column: nearest and farthest horizontal range the view saw.

        Surfaces count at any elevation; rays that escape to the clip range count only at or below the
        horizon (free space above a wall says nothing about the ground behind it).
        """
        frame = self.frame
        row = frame.tf_camera_to_world[2, :3]
        horizontal, level_or_down = _column_geometry(
            frame.depth_intrinsics, self.stride, (float(row[0]), float(row[1]), float(row[2]))
        )
        depth = frame.depth_m[:: self.stride, :: self.stride]
        hit = depth < np.float32(frame.max_range_m - _CLIP_EPS_M)
        ranges = depth * horizontal
        far = np.where(hit | level_or_down, ranges, np.float32(0.0)).max(axis=0)
        near = np.where(hit, ranges, np.float32(np.inf)).min(axis=0)
        return near, far

    def bearing_rad(self, u: float, v: float) -> tuple[float, float]:
        """(world bearing, horizontal fraction) of the ray through a normalised image point."""
        ray = pixel_ray_world(self.frame, u, v)
        return math.atan2(ray[1], ray[0]), math.hypot(ray[0], ray[1])


class FootprintView:
    """A downward camera: the ground cells its depth points land in (sampled on first use)."""

    def __init__(self, frame: CameraFrame, grid: GridMap, coarse_stride: int) -> None:
        self.frame = frame
        self.grid = grid
        self._clip = np.float32(frame.max_range_m - _CLIP_EPS_M)
        coarse = frame.depth_m[::coarse_stride, ::coarse_stride]
        hits = coarse[coarse < self._clip]
        self.valid = hits.size > 0
        self.nearest_m = float(hits.min()) if self.valid else frame.max_range_m
        # No footprint point lies farther from the camera than the farthest return.
        reach = float(hits.max()) if self.valid else 0.0
        tf = frame.tf_camera_to_world
        (i0, i1), (j0, j1) = grid.world_to_cell(
            [tf[0, 3] - reach, tf[0, 3] + reach], [tf[1, 3] - reach, tf[1, 3] + reach]
        )
        self.reach = (
            slice(max(int(i0), 0), max(int(i1) + 1, 0)),
            slice(max(int(j0), 0), max(int(j1) + 1, 0)),
        )
        """A grid window that contains the whole footprint (cheap, from the coarse depth)."""
        self._sampled = False

    def sample(self) -> bool:
        """Project the depth points into cells; False if none lands on the grid."""
        if self._sampled or not self.valid:
            return self.valid
        self._sampled = True
        frame, grid = self.frame, self.grid
        # Over flat ground a nadir pinhole samples the ground every (height / fx) metres per pixel; the
        # nearest return bounds the height, so this stride leaves no footprint cell without a sample.
        k = frame.depth_intrinsics
        per_cell = grid.resolution_m * k.fx
        # (At most the image width, which also covers a zero range.)
        stride = max(int(per_cell / self.nearest_m), 1) if self.nearest_m * k.width > per_cell else k.width
        depth = frame.depth_m[::stride, ::stride].ravel()
        hit = depth < self._clip
        depth = depth[hit]
        tf = frame.tf_camera_to_world
        horizontal = tf[:2, :3] @ _strided_rays(k, stride)
        north = tf[0, 3] + depth * horizontal[0][hit]
        east = tf[1, 3] + depth * horizontal[1][hit]
        i, j = grid.world_to_cell(north, east)
        inside = grid.in_bounds(i, j)
        self.valid = bool(inside.any())
        if not self.valid:
            return False
        self.point_north_m, self.point_east_m = north[inside], east[inside]
        i, j = i[inside], j[inside]
        self.rows = slice(int(i.min()), int(i.max()) + 1)
        self.cols = slice(int(j.min()), int(j.max()) + 1)
        self.window_shape = (self.rows.stop - self.rows.start, self.cols.stop - self.cols.start)
        self.window_index = (i - self.rows.start) * self.window_shape[1] + (j - self.cols.start)
        """Flat index of each point's cell inside the window."""
        axis_depth = _point_depth_m(frame, k.cx / k.width, k.cy / k.height, 0)
        self.axis_depth_m = frame.max_range_m if axis_depth is None else axis_depth
        return True


class ViewProjector:
    """Computes Phi kernels on one grid; everything per resolution is prepared once here."""

    def __init__(self, grid: GridMap, config: BeliefConfig, bands: DistanceBands) -> None:
        self.grid = grid
        self.config = config
        self.bands = bands
        # Band extents by band: DistanceBands.extent builds a dict per call, and kernels ask often.
        self._extent = {band: bands.extent(band) for band in DistanceBand}
        self._footprint_cos = math.cos(math.radians(90.0 - config.footprint_min_pitch_deg))
        self._support = config.kernel_support_sigmas
        centers_n, centers_e = grid.cell_centers()
        self._centers = (centers_n.astype(np.float32), centers_e.astype(np.float32))
        self._bins = math.ceil(360.0 / config.bearing_resolution_deg)
        self._bin_rad = 2.0 * math.pi / self._bins
        self._bin_bearing = -math.pi + (np.arange(self._bins) + 0.5) * self._bin_rad
        self._polar: PolarGrid | None = None

    def view(self, frame: CameraFrame) -> HorizontalView | FootprintView:
        """Classify a frame by its pitch: downward views project into their footprint."""
        looks_down = float(frame.tf_camera_to_world[2, 2]) >= self._footprint_cos
        if looks_down:
            return FootprintView(frame, self.grid, self.config.depth_stride)
        return HorizontalView(frame, self.config.depth_stride)

    def kernel(
        self, view: HorizontalView | FootprintView, claim: Claim, skip_if_zero: F32 | None = None
    ) -> Kernel | None:
        """Phi of ``claim`` seen in ``view``; None where it touches no cell (or, with ``skip_if_zero``,
        where that layer is all zero inside the kernel's window, so that there is nothing to change)."""
        if isinstance(view, FootprintView):
            return self._footprint_kernel(view, claim, skip_if_zero)
        return self._horizontal_kernel(view, claim, skip_if_zero)

    # ---- shared terms ---------------------------------------------------------------------------

    def _band_weight(self, range_m: npt.ArrayLike, band: DistanceBand) -> F32:
        lo, hi = self._band_extent(band)
        range_m = np.asarray(range_m, dtype=np.float32)
        outside = np.maximum(lo - range_m, range_m - hi)
        weight = np.clip(np.float32(1.0) - outside / np.float32(self.config.band_soft_edge_m), 0.0, 1.0)
        if band is DistanceBand.UNKNOWN:
            weight = weight * np.float32(self.config.unknown_band_weight)
        return weight.astype(np.float32, copy=False)

    def _band_extent(self, band: DistanceBand) -> tuple[float, float]:
        extent = self._extent.get(band)
        return self.bands.extent(band) if extent is None else extent

    def _band_support(self, band: DistanceBand) -> tuple[float, float]:
        lo, hi = self._band_extent(band)
        return max(lo - self.config.band_soft_edge_m, 0.0), hi + self.config.band_soft_edge_m

    def _range_sigma_m(self, range_m: float) -> float:
        return max(self.config.point_range_sigma_m, self.config.point_range_sigma_fraction * range_m)

    # ---- horizontal views -----------------------------------------------------------------------

    def polar_at(self, north_m: float, east_m: float) -> PolarGrid:
        """Polar coordinates of the grid around a position; the cameras of one view set and the
        hotspot query of the same step share a position, so one computation serves them all."""
        polar = self._polar
        if polar is None or polar.north_m != north_m or polar.east_m != east_m:
            polar = self._polar = PolarGrid(self._centers, north_m, east_m, self._bins)
        return polar

    def _visibility(self, view: HorizontalView) -> tuple[F32, F32]:
        """Per world-bearing bin: the seen horizontal range interval, widened by the surface tolerance
        (empty outside the field of view)."""
        if view.visibility is None:
            near, far = view.profile()
            index, column = _bin_columns(
                self._bins,
                view.heading_rad,
                view.left_rad,
                view.right_rad,
                view.cx,
                view.fx,
                view.stride,
                near.size,
            )
            tol = np.float32(self.config.surface_tolerance_m)
            lo = np.full(self._bins, np.inf, dtype=np.float32)
            hi = np.full(self._bins, -np.inf, dtype=np.float32)
            lo[index] = near[column] - tol
            hi[index] = far[column] + tol
            view.visibility = (lo, hi)
        return view.visibility

    def _window(
        self, view: HorizontalView, bearing0: float, bearing1: float, r0: float, r1: float
    ) -> tuple[slice, slice] | None:
        """Grid window bounding the annular sector [bearing0, bearing1] x [r0, r1] (relative to the camera
        axis) around a camera."""
        # Axis-aligned extremes of the arcs lie at their ends or at the cardinal directions inside.
        quarter = 0.5 * math.pi
        first = math.ceil((view.heading_rad + bearing0) / quarter)
        last = math.floor((view.heading_rad + bearing1) / quarter)
        angles = [view.heading_rad + bearing0, view.heading_rad + bearing1]
        angles += [q * quarter for q in range(first, last + 1)]
        north = [view.north_m + r * math.cos(a) for a in angles for r in (r0, r1)]
        east = [view.east_m + r * math.sin(a) for a in angles for r in (r0, r1)]
        return self.grid.window(min(north), max(north), min(east), max(east))

    def _horizontal_kernel(
        self, view: HorizontalView, claim: Claim, skip_if_zero: F32 | None
    ) -> Kernel | None:
        cfg = self.config
        point = claim.image_point
        b0, b1 = view.left_rad, view.right_rad
        r0, r1 = self._band_support(claim.band)
        point_range: float | None = None
        angular: F32 | None = None
        if point is not None:
            bearing, horizontal = view.bearing_rad(*point)
            box_half = math.atan(claim.box_half_width_u * view.width / view.fx)
            sigma_rad = max(math.radians(cfg.angular_sigma_deg), box_half)
            relative = math.remainder(bearing - view.heading_rad, 2.0 * math.pi)
            b0 = max(b0, relative - self._support * sigma_rad)
            b1 = min(b1, relative + self._support * sigma_rad)
            concentration = 1.0 / sigma_rad**2
            angular = np.exp((np.cos(self._bin_bearing - bearing) - 1.0) * concentration).astype(np.float32)
            depth = _point_depth_m(view.frame, point[0], point[1], cfg.point_window_px)
            if depth is not None:
                point_range = depth * horizontal
                sigma_r = self._range_sigma_m(point_range)
                r0, r1 = (
                    max(point_range - self._support * sigma_r, 0.0),
                    point_range + self._support * sigma_r,
                )
        r1 = min(r1, view.frame.max_range_m + cfg.surface_tolerance_m)
        window = self._window(view, b0, b1, r0, r1) if b0 < b1 and r0 < r1 else None
        if window is None:
            return None
        rows, cols = window
        if skip_if_zero is not None and not skip_if_zero[rows, cols].any():
            return None

        polar = self.polar_at(view.north_m, view.east_m)
        range_m = polar.range_m[rows, cols]
        bins = polar.bin[rows, cols]
        near, far = self._visibility(view)
        visible = (range_m >= near[bins]) & (range_m <= far[bins])
        if not visible.any():
            return None
        if point_range is None:
            phi = self._band_weight(range_m, claim.band)
        else:
            offset = (range_m - np.float32(point_range)) * np.float32(1.0 / self._range_sigma_m(point_range))
            phi = np.exp(np.float32(-0.5) * offset * offset)
        if angular is not None:
            phi = phi * angular[bins]
        phi = np.where(visible, phi, np.float32(0.0))
        return Kernel(rows, cols, phi, localised=point is not None)

    # ---- downward view --------------------------------------------------------------------------

    def _footprint_kernel(self, view: FootprintView, claim: Claim, skip_if_zero: F32 | None) -> Kernel | None:
        if skip_if_zero is not None and not skip_if_zero[view.reach].any():
            return None
        if not view.sample():
            return None
        cfg = self.config
        point = claim.image_point
        depth = None if point is None else _point_depth_m(view.frame, point[0], point[1], cfg.point_window_px)
        band_weight = float(self._band_weight(view.axis_depth_m if depth is None else depth, claim.band))
        if band_weight <= 0.0:
            return None
        if point is None or depth is None:
            weights = np.full(view.point_north_m.shape, band_weight, dtype=np.float32)
        else:
            ray = pixel_ray_world(view.frame, point[0], point[1])
            origin = view.frame.tf_camera_to_world[:3, 3]
            ground_n, ground_e = origin[0] + depth * ray[0], origin[1] + depth * ray[1]
            k = view.frame.depth_intrinsics
            sigma_m = max(cfg.footprint_sigma_m, depth * claim.box_half_width_u * k.width / k.fx)
            dist2 = (view.point_north_m - ground_n) ** 2 + (view.point_east_m - ground_e) ** 2
            weights = (band_weight * np.exp(-0.5 * dist2 / sigma_m**2)).astype(np.float32)
        phi = np.zeros(view.window_shape, dtype=np.float32)
        np.maximum.at(phi.ravel(), view.window_index, weights)
        return Kernel(view.rows, view.cols, phi, localised=depth is not None)
