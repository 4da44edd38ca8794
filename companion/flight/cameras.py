"""Real cameras: four OpenCV capture sources as a ``CameraRig`` (no metric depth, so not flyable yet)."""

from __future__ import annotations

import asyncio
import time
from typing import Any

import cv2
import numpy as np

from companion.flight.config import OpenCvCamerasConfig
from companion.geometry import MOUNTS_BY_NAME, tf_camera_to_world
from companion.types import VIEW_NAMES, CameraFrame, CameraIntrinsics, Pose, ViewSet


class CameraError(RuntimeError):
    """A camera did not deliver a frame."""


NO_DEPTH = (
    "the cameras give no metric depth: the execution backbone's collision check and stop verification "
    "need it, so flying with them is not supported yet (`aerobelief doctor --mission FILE` checks that "
    "they open); fly with simulated cameras (extra.cameras.source: sim)"
)


_CV_APIS = {
    "any": cv2.CAP_ANY,
    "gstreamer": cv2.CAP_GSTREAMER,
    "v4l2": cv2.CAP_V4L2,
    "ffmpeg": cv2.CAP_FFMPEG,
}


class OpenCvCameraRig:
    """Four OpenCV capture sources as a ``CameraRig``: RGB frames with gimbal-stabilised extrinsics and
    **no depth** (``depth_m`` is empty). The execution backbone needs metric depth for its collision
    check and stop verification, so ``FlightApp`` refuses to fly with this rig (``has_depth``); ``doctor``
    uses it to check that the cameras open and deliver frames."""

    has_depth = False

    def __init__(self, config: OpenCvCamerasConfig, hfov_deg: float, rgb_size: tuple[int, int]) -> None:
        self.config = config
        self.hfov_deg = hfov_deg
        self.rgb_size = rgb_size
        self._captures: dict[str, cv2.VideoCapture] = {}

    def open(self) -> dict[str, str | None]:
        """Open every source; per view None when it opened, else why not."""
        problems: dict[str, str | None] = {}
        for name in VIEW_NAMES:
            source = self.config.views[name]
            cap = cv2.VideoCapture(source, _CV_APIS[self.config.api])
            if cap.isOpened():
                self._captures[name] = cap
                problems[name] = None
            else:
                cap.release()
                shown = str(source) if len(str(source)) <= 40 else f"{str(source)[:37]}..."
                problems[name] = f"cannot open {shown!r} with the {self.config.api} backend"
        return problems

    def _read(self, name: str) -> np.ndarray[Any, np.dtype[np.uint8]]:
        cap = self._captures.get(name)
        if cap is None:
            raise CameraError(f"camera {name} is not open")
        ok, bgr = cap.read()
        if not ok or bgr is None:
            raise CameraError(f"camera {name}: no frame from {self.config.views[name]!r}")
        rgb = cv2.cvtColor(cv2.resize(bgr, self.rgb_size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
        return np.asarray(rgb, dtype=np.uint8)

    async def read_frame(self, name: str) -> np.ndarray[Any, np.dtype[np.uint8]]:
        """One RGB frame of a view, bounded by ``read_timeout_s``."""
        async with asyncio.timeout(self.config.read_timeout_s):
            return await asyncio.to_thread(self._read, name)

    async def capture(self, pose: Pose) -> ViewSet:
        stamp_us = time.time_ns() // 1000
        w, h = self.rgb_size
        k = CameraIntrinsics.from_fov(w, h, self.hfov_deg)
        frames = {}
        for name in VIEW_NAMES:
            frames[name] = CameraFrame(
                name=name,
                rgb=await self.read_frame(name),
                depth_m=np.zeros((0, 0), dtype=np.float32),
                rgb_intrinsics=k,
                depth_intrinsics=k,
                tf_camera_to_world=tf_camera_to_world(pose, MOUNTS_BY_NAME[name]),
                timestamp_us=stamp_us,
            )
        return ViewSet(pose, frames, stamp_us)

    def close(self) -> None:
        for cap in self._captures.values():
            cap.release()
        self._captures.clear()
