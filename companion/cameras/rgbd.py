"""RGB-D depth: a sensor's 16-bit values to the stack's metric ray depth (``companion.types``).

* ``value * depth_scale_m`` is metres; 0 means no depth (no return, no stereo match) and becomes NaN:
  unknown, never free space.
* Sensors give z-depth (along the optical axis); the stack needs the distance along each pixel's ray:
  ``ray = z / r_z`` with ``r_z`` the optical-axis component of the pixel's unit ray at the depth
  image's intrinsics once it is undistorted, registered to the view's RGB and resampled to the rig's
  depth size (nearest neighbours keep each pixel's own value, so its ray is the one it was measured
  along; the depth camera shares the RGB's axes, so z is the same for both).
* Readings outside the trusted band ``[min_depth_m, max_depth_m]`` are NaN too; the rest is clipped at
  the camera's ``max_range_m`` (far, free), as the simulated cameras clip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from companion.cameras.calibration import Resampler
from companion.cameras.depth import DepthImage
from companion.geometry import z_to_ray_factor
from companion.types import CameraIntrinsics

DepthKind = Literal["z", "ray"]
NO_READING = np.uint16(65535)
"""Stands for 0 (no reading) during the minimum filter (a reading of 65535 units is read as none)."""


@dataclass(frozen=True, slots=True)
class DepthTrust:
    """Which metric readings the rig trusts (``DepthConfig``) and where far begins."""

    min_depth_m: float = 0.0
    max_depth_m: float | None = None
    max_range_m: float = 100.0

    def apply(self, depth_m: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """NaN outside the trusted band, the rest clipped at ``max_range_m`` (NaN stays NaN)."""
        out = depth_m.copy()
        with np.errstate(invalid="ignore"):
            out[out < self.min_depth_m] = np.nan
            if self.max_depth_m is not None:
                out[out > self.max_depth_m] = np.nan
        return np.minimum(out, np.float32(self.max_range_m)).astype(np.float32, copy=False)


def metric_ray_depth(
    raw: npt.NDArray[np.uint16], scale_m: float, kind: DepthKind, intrinsics: CameraIntrinsics
) -> npt.NDArray[np.float32]:
    """Metres along each pixel's ray of a 16-bit depth image at ``intrinsics``; 0 -> NaN."""
    depth = raw.astype(np.float32) * np.float32(scale_m)
    depth[raw == 0] = np.nan
    if kind == "z":
        depth *= z_to_ray_factor(intrinsics)
    return depth


class RgbdDepth:
    """A view's 16-bit depth frames as ``DepthImage``s at the rig's depth size (the rig applies the
    ``DepthTrust``, as it does to the model's depth).

    Downsampling keeps the nearest reading of each output pixel's footprint (a minimum filter before
    the nearest-neighbour resampling): a pole thinner than the output's pixels must not vanish from
    the collision check. Pixels without any reading stay 0 (NaN)."""

    def __init__(self, resampler: Resampler, scale_m: float, kind: DepthKind) -> None:
        self.resampler = resampler
        self.scale_m = scale_m
        self.kind = kind
        (w, h), (ow, oh) = resampler.calibration.size, resampler.out_size
        kx, ky = math.ceil(w / ow), math.ceil(h / oh)
        self._kernel = np.ones((ky, kx), np.uint8) if kx > 1 or ky > 1 else None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self.resampler.intrinsics

    def __call__(self, raw: npt.NDArray[np.uint16], timestamp_us: int) -> DepthImage:
        if self._kernel is not None:
            # 0 is no reading, not the nearest one: out of the minimum's way, then back to 0.
            raw = np.asarray(cv2.erode(np.where(raw == 0, NO_READING, raw), self._kernel), np.uint16)
            raw[raw == NO_READING] = 0
        resampled = np.asarray(self.resampler(raw), dtype=np.uint16)
        depth = metric_ray_depth(resampled, self.scale_m, self.kind, self.intrinsics)
        return DepthImage(depth, self.intrinsics, timestamp_us)
