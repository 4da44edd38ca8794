"""Analytic view sets for tests and benchmarks of the decision core: flat ground plus axis-aligned boxes.

A tiny exact ray caster (numpy, vectorised), independent of the simulator's renderers, so that the
decision core can be tested and benchmarked without ``sim``. Instance ids follow the scene convention
(0 sky, 16 ground, ``16 * (k + 2)`` for box k).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.geometry import DEFAULT_MOUNTS, tf_camera_to_world, unit_rays
from companion.types import CameraFrame, CameraIntrinsics, Pose, ViewSet


@dataclass(frozen=True, slots=True)
class Box:
    """Axis-aligned box: horizontal centre, half sizes, and vertical extent (height up, metres)."""

    north_m: float
    east_m: float
    half_north_m: float
    half_east_m: float
    bottom_up_m: float
    top_up_m: float
    color_rgb: tuple[int, int, int] = (180, 60, 60)


def _ray_box(
    origin: npt.NDArray[np.float64], dirs: npt.NDArray[np.float64], box: Box
) -> npt.NDArray[np.float64]:
    """Distance along each unit ray (NED) to the box, inf where missed (slab method)."""
    lo = np.array([box.north_m - box.half_north_m, box.east_m - box.half_east_m, -box.top_up_m])
    hi = np.array([box.north_m + box.half_north_m, box.east_m + box.half_east_m, -box.bottom_up_m])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t1 = (lo - origin) * inv
        t2 = (hi - origin) * inv
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (tmax >= np.maximum(tmin, 0.0)) & np.isfinite(tmin)
    return np.where(hit, np.maximum(tmin, 0.0), np.inf)


def render_frame(
    pose: Pose,
    mount_name: str,
    boxes: Sequence[Box] = (),
    ground_up_m: float = 0.0,
    size: int = 64,
    hfov_deg: float = 90.0,
    max_range_m: float = 100.0,
    timestamp_us: int = 0,
) -> CameraFrame:
    mount = next(m for m in DEFAULT_MOUNTS if m.name == mount_name)
    k = CameraIntrinsics.from_fov(size, size, hfov_deg)
    tf = tf_camera_to_world(pose, mount)
    dirs = unit_rays(k) @ tf[:3, :3].T
    origin = tf[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(dirs[..., 2] > 1e-9, (-ground_up_m - origin[2]) / dirs[..., 2], np.inf)
    t_ground = np.where(t_ground >= 0, t_ground, np.inf)
    depth = t_ground.copy()
    ids = np.where(np.isfinite(t_ground), 16, 0).astype(np.int32)
    for idx, box in enumerate(boxes):
        t = _ray_box(origin, dirs, box)
        closer = t < depth
        depth = np.where(closer, t, depth)
        ids = np.where(closer, 16 * (idx + 2), ids)
    beyond = depth >= max_range_m
    ids[beyond] = 0
    depth = np.minimum(depth, max_range_m).astype(np.float32)
    rgb = np.zeros((size, size, 3), dtype=np.uint8)
    rgb[ids == 0] = (135, 190, 235)
    rgb[ids == 16] = (90, 140, 70)
    for idx, box in enumerate(boxes):
        rgb[ids == 16 * (idx + 2)] = box.color_rgb
    return CameraFrame(
        name=mount_name,
        rgb=rgb,
        depth_m=depth,
        rgb_intrinsics=k,
        depth_intrinsics=k,
        tf_camera_to_world=tf,
        timestamp_us=timestamp_us,
        max_range_m=max_range_m,
        instance_id=ids,
    )


def render_viewset(
    pose: Pose,
    boxes: Sequence[Box] = (),
    ground_up_m: float = 0.0,
    size: int = 64,
    timestamp_us: int = 0,
    max_range_m: float = 100.0,
) -> ViewSet:
    """All four UAV-ON views at ``pose`` over flat ground at ``ground_up_m`` with ``boxes``."""
    frames = {
        m.name: render_frame(
            pose, m.name, boxes, ground_up_m, size, timestamp_us=timestamp_us, max_range_m=max_range_m
        )
        for m in DEFAULT_MOUNTS
    }
    return ViewSet(pose=pose, frames=frames, timestamp_us=timestamp_us)
