"""Camera and grid geometry shared by belief mapping, coverage and the execution backbone.

Cameras are gimbal-stabilised: their extrinsics depend on the vehicle position and heading only
(roll and pitch of the airframe are compensated), which is how the four UAV-ON cameras behave.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from functools import lru_cache
from typing import Self

import numpy as np
import numpy.typing as npt

from companion.types import CameraFrame, CameraIntrinsics, Pose

FloatArray = npt.NDArray[np.float64]
_FLOAT64 = np.finfo(np.float64)


@dataclass(frozen=True, slots=True)
class CameraMount:
    """Mounting of one camera on the body (FRD): yaw right of the nose, pitch down from level."""

    name: str
    yaw_deg: float
    pitch_down_deg: float


DEFAULT_MOUNTS: tuple[CameraMount, ...] = (
    CameraMount("front", 0.0, 0.0),
    CameraMount("left", -90.0, 0.0),
    CameraMount("right", 90.0, 0.0),
    CameraMount("down", 0.0, 90.0),
)
MOUNTS_BY_NAME: dict[str, CameraMount] = {m.name: m for m in DEFAULT_MOUNTS}

# Optical frame (x right, y down, z forward) expressed in the body frame (x fwd, y right, z down)
# for a camera looking straight ahead.
_R_BODY_FROM_OPTICAL_FRONT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _rot_z(angle_deg: float) -> FloatArray:
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(angle_deg: float) -> FloatArray:
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_x(angle_deg: float) -> FloatArray:
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def r_world_from_body(yaw_deg: float, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> FloatArray:
    """Body FRD to world NED for the aerospace Z-Y-X Euler angles (yaw, then pitch, then roll)."""
    return _rot_z(yaw_deg) @ _rot_y(pitch_deg) @ _rot_x(roll_deg)


def r_optical_roll(roll_deg: float) -> FloatArray:
    """A camera turned about its optical axis (z): positive turns the image's right edge down."""
    return _rot_z(roll_deg)


def r_body_from_optical(mount: CameraMount) -> FloatArray:
    """Rotation taking optical-frame vectors to body FRD vectors for a mounted camera."""
    return _rot_z(mount.yaw_deg) @ _rot_y(-mount.pitch_down_deg) @ _R_BODY_FROM_OPTICAL_FRONT


def tf_camera_to_world(pose: Pose, mount: CameraMount) -> FloatArray:
    """4x4 transform from the camera optical frame to world NED for a vehicle at ``pose``."""
    tf = np.eye(4)
    tf[:3, :3] = _rot_z(pose.yaw_deg) @ r_body_from_optical(mount)
    tf[:3, 3] = (pose.north_m, pose.east_m, pose.down_m)
    return tf


@lru_cache(maxsize=32)
def _unit_rays_cached(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> FloatArray:
    u = (np.arange(width) + 0.5 - cx) / fx
    v = (np.arange(height) + 0.5 - cy) / fy
    uu, vv = np.meshgrid(u, v)
    rays = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    rays.setflags(write=False)
    return rays


def unit_rays(intrinsics: CameraIntrinsics) -> FloatArray:
    """Unit ray direction of every pixel centre in the optical frame, shape (H, W, 3); cached."""
    k = intrinsics
    return _unit_rays_cached(k.width, k.height, k.fx, k.fy, k.cx, k.cy)


def z_to_ray_factor(intrinsics: CameraIntrinsics) -> npt.NDArray[np.float32]:
    """Per-pixel factor from z-depth to ray depth, sqrt(1 + x^2 + y^2) at pixel centres (x, y the
    normalised image coordinates), from the cached unit rays."""
    return (1.0 / unit_rays(intrinsics)[..., 2]).astype(np.float32)


def centre_patch_below(
    depth_m: npt.NDArray[np.floating], intrinsics: CameraIntrinsics, down_optical: FloatArray, fraction: float
) -> tuple[FloatArray, FloatArray]:
    """The centre patch (``fraction`` of each side) of a depth image and, per pixel, how much of its ray
    points down (``down_optical``: world down in the camera's optical frame): depth times that is the
    height of the return below the camera."""
    rows, cols = depth_m.shape
    half_r = max(1, round(rows * fraction / 2))
    half_c = max(1, round(cols * fraction / 2))
    r0, c0 = max(0, rows // 2 - half_r), max(0, cols // 2 - half_c)
    window = (slice(r0, r0 + 2 * half_r), slice(c0, c0 + 2 * half_c))
    return depth_m[window].astype(np.float64), unit_rays(intrinsics)[window] @ down_optical


_WORLD_RAYS_CACHE_BYTES = 32 << 20
"""Memory for rotated ray grids: gimbal-stabilised cameras turned in fixed yaw steps repeat their
rotations (24 headings x 4 cameras at the strides of the shield and the footprints take about 17 MiB)."""
_world_rays: dict[tuple[CameraIntrinsics, int, bytes], FloatArray] = {}
_world_rays_bytes = 0
"""Bytes held by ``_world_rays`` (kept, not summed per insertion: the cache holds hundreds of grids)."""
_world_rays_lock = threading.Lock()
"""The agent's thread and the caller's (the benchmark's metric quadtree) both fill the cache."""


def world_rays(frame: CameraFrame, stride: int = 1) -> FloatArray:
    """World-frame unit ray of every ``stride``-th depth pixel, coordinates first: shape (3, H', W').

    Cached per intrinsics, stride and camera rotation; the product is the one computed before the
    cache existed, so a hit returns the same bits.
    """
    rot = frame.tf_camera_to_world[:3, :3]
    key = (frame.depth_intrinsics, stride, rot.tobytes())
    rays = _world_rays.get(key)
    if rays is None:
        # Coordinates first: numpy is slow on a trailing axis of length 3.
        rays = np.ascontiguousarray(
            np.moveaxis(unit_rays(frame.depth_intrinsics)[::stride, ::stride] @ rot.T, -1, 0)
        )
        rays.setflags(write=False)
        global _world_rays_bytes
        with _world_rays_lock:
            old = _world_rays.pop(key, None)
            _world_rays[key] = rays
            _world_rays_bytes += rays.nbytes - (0 if old is None else old.nbytes)
            while _world_rays_bytes > _WORLD_RAYS_CACHE_BYTES:
                # Oldest first: dicts keep insertion order.
                _world_rays_bytes -= _world_rays.pop(next(iter(_world_rays))).nbytes
    return rays


def _strided_depth(
    frame: CameraFrame, stride: int, max_range_m: float | None
) -> tuple[FloatArray, npt.NDArray[np.bool_], float]:
    """(strided depth as float64, hit, clip range) shared by the point builders below."""
    depth = frame.depth_m[::stride, ::stride].astype(np.float64)
    clip = frame.max_range_m if max_range_m is None else min(max_range_m, frame.max_range_m)
    return depth, depth < clip - 1e-3, clip  # clip never exceeds the frame's range


def depth_to_world_points(
    frame: CameraFrame, stride: int = 1, max_range_m: float | None = None
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """World NED points of the depth pixels (every ``stride``-th row and column).

    Returns ``(points (H', W', 3), hit)`` where ``hit`` marks pixels whose ray met a surface before
    the clip range (sky and clipped pixels are ``False``; their points lie at the clip range). Pixels
    without trusted depth (NaN) are not hits either, and their points lie at the camera: nothing is
    known to have been seen along their rays (and no NaN reaches the grids built from the points).
    """
    depth, hit, clip = _strided_depth(frame, stride, max_range_m)
    origin = frame.tf_camera_to_world[:3, 3]
    reach = np.minimum(depth, clip)
    # np.nan_to_num(reach, nan=0.0) without its per-call overhead: NaN -> 0, +-inf -> the largest
    # finite magnitudes (finite values pass both bounds unchanged).
    np.maximum(reach, _FLOAT64.min, out=reach)
    np.minimum(reach, _FLOAT64.max, out=reach)
    np.copyto(reach, 0.0, where=np.isnan(reach))
    rays = world_rays(frame, stride)
    points = np.stack([origin[i] + reach * rays[i] for i in range(3)], axis=-1)
    return points, hit


def depth_hit_points(frame: CameraFrame, stride: int = 1, max_range_m: float | None = None) -> FloatArray:
    """World NED points of the hits of ``depth_to_world_points`` only, coordinates first: (3, N), the
    same values as ``points[hit]`` without building the points that are not hits."""
    depth, hit, _ = _strided_depth(frame, stride, max_range_m)
    origin = frame.tf_camera_to_world[:3, 3]
    rays = world_rays(frame, stride)
    reach = depth[hit]
    return np.stack([origin[i] + reach * rays[i][hit] for i in range(3)])


def world_to_pixel(
    frame: CameraFrame, north_m: float, east_m: float, down_m: float
) -> tuple[float, float, float]:
    """Project a world point into ``frame``'s depth image: (u_norm, v_norm, z_forward_m)."""
    tf = frame.tf_camera_to_world
    rel = np.array([north_m, east_m, down_m]) - tf[:3, 3]
    cam = tf[:3, :3].T @ rel
    k = frame.depth_intrinsics
    if cam[2] <= 1e-6:
        return math.nan, math.nan, float(cam[2])
    u = (k.fx * cam[0] / cam[2] + k.cx) / k.width
    v = (k.fy * cam[1] / cam[2] + k.cy) / k.height
    return float(u), float(v), float(cam[2])


def pixel_ray_world(frame: CameraFrame, u_norm: float, v_norm: float) -> FloatArray:
    """Unit world-frame ray through a normalised image point of ``frame``."""
    k = frame.depth_intrinsics
    x = (u_norm * k.width - k.cx) / k.fx
    y = (v_norm * k.height - k.cy) / k.fy
    ray = np.array([x, y, 1.0])
    ray /= np.linalg.norm(ray)
    return frame.tf_camera_to_world[:3, :3] @ ray


class GridMap:
    """A world-aligned 2-D grid: the one owner of origin, resolution and the two converters.

    Cell (i, j) covers north in [origin_north_m + i*res, +res) and east in
    [origin_east_m + j*res, +res); rows follow north, columns follow east.
    """

    def __init__(
        self, origin_north_m: float, origin_east_m: float, resolution_m: float, rows: int, cols: int
    ):
        if resolution_m <= 0:
            raise ValueError(f"resolution_m must be positive, got {resolution_m}")
        self.origin_north_m = float(origin_north_m)
        self.origin_east_m = float(origin_east_m)
        self.resolution_m = float(resolution_m)
        self.rows = int(rows)
        self.cols = int(cols)

    @classmethod
    def around(
        cls, center_north_m: float, center_east_m: float, half_extent_m: float, resolution_m: float
    ) -> Self:
        """A square grid centred on a point, ``half_extent_m`` each side (rounded up to whole cells)."""
        n = math.ceil(2.0 * half_extent_m / resolution_m)
        half = n * resolution_m / 2.0
        return cls(center_north_m - half, center_east_m - half, resolution_m, n, n)

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.cols

    def world_to_cell(
        self, north_m: npt.ArrayLike, east_m: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """World (north, east) -> integer cell indices (may be out of bounds; see ``in_bounds``)."""
        i = np.floor((np.asarray(north_m, dtype=np.float64) - self.origin_north_m) / self.resolution_m)
        j = np.floor((np.asarray(east_m, dtype=np.float64) - self.origin_east_m) / self.resolution_m)
        return i.astype(np.int64), j.astype(np.int64)

    def window(
        self, north_min_m: float, north_max_m: float, east_min_m: float, east_max_m: float
    ) -> tuple[slice, slice] | None:
        """Rows and columns of the cells under a world box, clipped to the grid; None if none is.

        ``world_to_cell`` of the corners in plain floats (the same IEEE operations, without numpy's
        per-call cost: windows are asked for several times per view)."""
        res = self.resolution_m
        i0 = max(math.floor((north_min_m - self.origin_north_m) / res), 0)
        i1 = min(math.floor((north_max_m - self.origin_north_m) / res) + 1, self.rows)
        j0 = max(math.floor((east_min_m - self.origin_east_m) / res), 0)
        j1 = min(math.floor((east_max_m - self.origin_east_m) / res) + 1, self.cols)
        if i0 >= i1 or j0 >= j1:
            return None
        return slice(i0, i1), slice(j0, j1)

    def cell_to_world(self, i: npt.ArrayLike, j: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Cell indices -> world (north, east) of the cell centres."""
        north = self.origin_north_m + (np.asarray(i, dtype=np.float64) + 0.5) * self.resolution_m
        east = self.origin_east_m + (np.asarray(j, dtype=np.float64) + 0.5) * self.resolution_m
        return north, east

    def in_bounds(self, i: npt.ArrayLike, j: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        ii, jj = np.asarray(i), np.asarray(j)
        return (ii >= 0) & (ii < self.rows) & (jj >= 0) & (jj < self.cols)

    def cell_centers(self) -> tuple[FloatArray, FloatArray]:
        """(north, east) of every cell centre, each of shape (rows, cols); cached."""
        cached = getattr(self, "_centers", None)
        if cached is None:
            ii, jj = np.meshgrid(np.arange(self.rows), np.arange(self.cols), indexing="ij")
            cached = self.cell_to_world(ii, jj)
            self._centers = cached
        return cached


# Geodetic <-> local NED (PX4's map projection), for links that speak latitude and longitude.

EARTH_RADIUS_M = 6371000.0
"""PX4's CONSTANTS_RADIUS_OF_EARTH (the sphere its map projection uses)."""


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """A WGS-84 position; ``absolute_altitude_m`` above mean sea level."""

    latitude_deg: float
    longitude_deg: float
    absolute_altitude_m: float = 0.0


def global_to_local_ne(origin: GeoPoint, latitude_deg: float, longitude_deg: float) -> tuple[float, float]:
    """(north_m, east_m) of a position relative to ``origin``: PX4's azimuthal equidistant map projection."""
    lat0, lon0 = math.radians(origin.latitude_deg), math.radians(origin.longitude_deg)
    lat, lon = math.radians(latitude_deg), math.radians(longitude_deg)
    cos_dlon = math.cos(lon - lon0)
    arg = max(-1.0, min(1.0, math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_dlon))
    c = math.acos(arg)
    k = c / math.sin(c) if abs(c) > 1e-12 else 1.0
    north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_dlon) * EARTH_RADIUS_M
    east = k * math.cos(lat) * math.sin(lon - lon0) * EARTH_RADIUS_M
    return north, east


def local_ne_to_global(origin: GeoPoint, north_m: float, east_m: float) -> tuple[float, float]:
    """(latitude_deg, longitude_deg) of a local offset from ``origin``; inverse of ``global_to_local_ne``."""
    lat0, lon0 = math.radians(origin.latitude_deg), math.radians(origin.longitude_deg)
    x, y = north_m / EARTH_RADIUS_M, east_m / EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c < 1e-15:
        return origin.latitude_deg, origin.longitude_deg
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), math.degrees(lon)
