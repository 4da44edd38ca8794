"""Camera maths shared by the backends: the rig, the optical-frame projection and frustum culling.

The projection maps image row ``v`` to framebuffer row ``v`` counted from the bottom, so a plain
read-back of the framebuffer (bottom row first) is already in image order (row 0 = top of the image).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.geometry import DEFAULT_MOUNTS, CameraMount
from companion.types import CameraIntrinsics
from sim.render.config import ShadingConfig

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RigSpec:
    """What the four cameras produce: depth/id intrinsics, optional RGB intrinsics, clip range."""

    depth: CameraIntrinsics
    rgb: CameraIntrinsics | None
    max_range_m: float
    mounts: tuple[CameraMount, ...] = DEFAULT_MOUNTS

    @staticmethod
    def make(
        rgb_size: tuple[int, int] | None, depth_size: tuple[int, int], hfov_deg: float, max_range_m: float
    ) -> RigSpec:
        """Sizes are (width, height) in pixels."""
        for size in (depth_size,) if rgb_size is None else (depth_size, rgb_size):
            if min(size) <= 0:
                raise ValueError(f"image sizes must be positive (width, height), got {size}")
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
        if max_range_m <= 0:
            raise ValueError(f"max_range_m must be positive, got {max_range_m}")
        rgb = None if rgb_size is None else CameraIntrinsics.from_fov(*rgb_size, hfov_deg)
        return RigSpec(CameraIntrinsics.from_fov(*depth_size, hfov_deg), rgb, float(max_range_m))

    @property
    def shared_size(self) -> bool:
        """RGB and depth have the same intrinsics (one pass can produce both)."""
        return self.rgb == self.depth


def clip_from_relative(tf_camera_to_world: F64, k: CameraIntrinsics, near_m: float, far_m: float) -> F64:
    """4x4 clip-space matrix for points given relative to the camera centre in world NED."""
    proj = np.array(
        [
            [2.0 * k.fx / k.width, 0.0, 2.0 * k.cx / k.width - 1.0, 0.0],
            [0.0, 2.0 * k.fy / k.height, 2.0 * k.cy / k.height - 1.0, 0.0],
            [0.0, 0.0, (far_m + near_m) / (far_m - near_m), -2.0 * far_m * near_m / (far_m - near_m)],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )
    view = np.eye(4)
    view[:3, :3] = tf_camera_to_world[:3, :3].T
    return proj @ view


def frustum_visible(
    tf_camera_to_world: F64,
    k: CameraIntrinsics,
    near_m: float,
    far_m: float,
    centers_ned: F64,
    radii_m: F64,
) -> npt.NDArray[np.bool_]:
    """Which bounding spheres (U,) may intersect the view frustum (conservative).

    ``tf_camera_to_world`` may be a stack (V, 4, 4) of views: the answer is then (V, U), in one
    vectorised pass (a renderer culls its four views at once)."""
    tf = np.asarray(tf_camera_to_world, dtype=np.float64)
    stack = tf.reshape(-1, 4, 4)
    rot_t = stack[:, :3, :3].transpose(0, 2, 1)
    # Camera-frame centres, coordinates first (V, 3, U): R^T c - R^T o, one product for all views;
    # reductions over a short leading axis are what NumPy does fast.
    rel = rot_t @ centers_ned.T - (rot_t @ stack[:, :3, 3:4])
    x_lo, x_hi = -k.cx / k.fx, (k.width - k.cx) / k.fx
    y_lo, y_hi = -k.cy / k.fy, (k.height - k.cy) / k.fy
    planes = np.array([[1.0, 0.0, -x_lo], [-1.0, 0.0, x_hi], [0.0, 1.0, -y_lo], [0.0, -1.0, y_hi]])
    planes /= np.linalg.norm(planes, axis=-1, keepdims=True)
    side = (planes @ rel).min(axis=1) >= -radii_m
    z = rel[:, 2]
    visible = side & (z >= near_m - radii_m) & (z <= far_m + radii_m)
    return visible.reshape(tf.shape[:-2] + visible.shape[-1:])


def draw_ranges(
    visible: npt.NDArray[np.bool_], first: npt.NDArray[np.int64], count: npt.NDArray[np.int64], merge_gap: int
) -> list[tuple[int, int]]:
    """(first, count) runs covering the visible units (in the units' element, e.g. triangles);
    gaps of at most ``merge_gap`` elements are bridged."""
    idx = np.flatnonzero(visible)
    if idx.size == 0:
        return []
    starts = first[idx]
    ends = starts + count[idx]
    breaks = np.flatnonzero(starts[1:] - ends[:-1] > merge_gap)
    run_starts = starts[np.concatenate([[0], breaks + 1])]
    run_ends = ends[np.concatenate([breaks, [idx.size - 1]])]
    return [(int(s), int(e - s)) for s, e in zip(run_starts, run_ends, strict=True)]


def sun_direction_ned(shading: ShadingConfig) -> F64:
    """Unit vector from the scene towards the sun, world NED."""
    az, el = math.radians(shading.sun_azimuth_deg), math.radians(shading.sun_elevation_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])


def rgb01(color: tuple[int, int, int]) -> tuple[float, float, float]:
    return color[0] / 255.0, color[1] / 255.0, color[2] / 255.0
