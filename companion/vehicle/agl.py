"""Height above ground from the down camera: works on any autopilot, with or without a rangefinder.

The down camera is gimbal-stabilised (its optical axis is world down), so a pixel's height below the
camera is its ray depth times the ray's downward component. The estimate is the median of those heights
over a centre patch of the image (objects under the vehicle count: they are what the vehicle would
descend onto). ``DownCameraAgl`` keeps the last measurement and carries it forward with the vehicle's
altitude change since that capture, so a state read between two captures stays current.
``footprint_relief_m`` measures, with the same view, how level the spot under the vehicle is before it
lands there.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from companion.configbase import StrictModel
from companion.geometry import centre_patch_below, depth_to_world_points
from companion.types import CameraFrame, ViewSet

DOWN_VIEW = "down"


class DownCameraAglConfig(StrictModel):
    """The centre-patch estimate of the height above ground."""

    patch_fraction: float = Field(0.1, gt=0, le=1)
    """Side of the centre patch as a fraction of the image side."""
    min_hit_fraction: float = Field(0.5, gt=0, le=1)
    """At least this share of the patch must return depth (not sky, not beyond the clip range)."""


def down_camera_agl_m(frame: CameraFrame, config: DownCameraAglConfig | None = None) -> float | None:
    """Median height of the centre patch's depth returns below the camera; None without enough returns."""
    cfg = config or DownCameraAglConfig()
    depth = frame.depth_m
    if depth.size == 0:
        return None
    down_optical = frame.tf_camera_to_world[:3, :3].T[:, 2]
    patch, down_component = centre_patch_below(
        depth, frame.depth_intrinsics, down_optical, cfg.patch_fraction
    )
    hit = np.isfinite(patch) & (patch > 0.0) & (patch < frame.max_range_m - 1e-3)
    if hit.mean() < cfg.min_hit_fraction:
        return None
    return float(np.median(patch[hit] * down_component[hit]))


class DownCameraAgl:
    """The latest down-camera height, carried forward by the altitude change since it was measured."""

    def __init__(self, config: DownCameraAglConfig | None = None) -> None:
        self.config = config or DownCameraAglConfig()
        self._measured: tuple[float, float] | None = None
        """(height above ground, vehicle up_m) at the last capture that gave a reading."""

    def update(self, views: ViewSet) -> float | None:
        """Measure on a capture (its ``pose`` is where it was taken); None when the down view gives none,
        which also drops the previous reading (it was taken elsewhere)."""
        frame = views.frames.get(DOWN_VIEW)
        agl = down_camera_agl_m(frame, self.config) if frame is not None else None
        self._measured = (agl, views.pose.up_m) if agl is not None else None
        return agl

    def estimate(self, up_m: float) -> float | None:
        """Height above ground at altitude ``up_m`` now; None before any reading."""
        if self._measured is None:
            return None
        agl, at_up_m = self._measured
        return agl + (up_m - at_up_m)


def footprint_relief_m(frame: CameraFrame, radius_m: float, min_points: int = 16) -> float | None:
    """Height spread (highest minus lowest return) within ``radius_m`` horizontally of the camera's
    nadir: how far from level the landing footprint is; None with fewer than ``min_points`` returns."""
    if frame.depth_m.size == 0:
        return None
    points, hit = depth_to_world_points(frame)
    origin = frame.tf_camera_to_world[:3, 3]
    near = hit & (np.hypot(points[..., 0] - origin[0], points[..., 1] - origin[1]) <= radius_m)
    if int(near.sum()) < min_points:
        return None
    down = points[..., 2][near]
    return float(down.max() - down.min())
