"""World points from depth: the cached, coordinates-first builders against the plain formula."""

from __future__ import annotations

import dataclasses

import numpy as np

from companion import geometry
from companion.geometry import depth_hit_points, depth_to_world_points, unit_rays
from companion.testing import Box, render_viewset
from companion.types import CameraFrame, Pose


def _reference(frame: CameraFrame, stride: int, max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The formula the builders replace: origin + min(depth, clip) * ray (NaN reach: at the camera)."""
    depth = frame.depth_m[::stride, ::stride].astype(np.float64)
    clip = min(max_range_m, frame.max_range_m)
    hit = depth < clip - 1e-3
    rot, origin = frame.tf_camera_to_world[:3, :3], frame.tf_camera_to_world[:3, 3]
    reach = np.nan_to_num(np.minimum(depth, clip), nan=0.0)
    return origin + reach[..., None] * (unit_rays(frame.depth_intrinsics)[::stride, ::stride] @ rot.T), hit


def test_world_points_and_hit_points_match_the_formula_bit_for_bit() -> None:
    views = render_viewset(Pose(3.0, -2.0, -12.0, 37.0), (Box(15.0, 5.0, 4.0, 4.0, 0.0, 20.0),), size=64)
    for frame in views.frames.values():
        depth = frame.depth_m.copy()
        depth[5:9, 10:20] = np.nan  # unknown depth
        frame = dataclasses.replace(frame, depth_m=depth)
        for stride, reach_m in ((1, 100.0), (3, 25.0)):
            want_points, want_hit = _reference(frame, stride, reach_m)
            points, hit = depth_to_world_points(frame, stride, max_range_m=reach_m)
            assert np.array_equal(hit, want_hit)
            assert np.array_equal(points, want_points)
            hit_points = depth_hit_points(frame, stride, max_range_m=reach_m)
            assert np.array_equal(hit_points, want_points[want_hit].T)


def test_the_ray_cache_stays_within_its_memory_bound() -> None:
    for yaw_deg in range(0, 360, 3):
        for frame in render_viewset(Pose(0.0, 0.0, -10.0, float(yaw_deg)), size=128).frames.values():
            geometry.world_rays(frame, 1)
    held = sum(r.nbytes for r in geometry._world_rays.values())
    assert 0 < held <= geometry._WORLD_RAYS_CACHE_BYTES
    assert geometry._world_rays_bytes == held  # the running count the eviction goes by
