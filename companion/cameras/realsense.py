"""Intel RealSense through ``pyrealsense2`` (the ``realsense`` extra): colour and z16 depth of one
device, or of a recording played back through the same pipeline (``.bag``; librealsense 2.59 records
``.db3``), as one ``TimedFrame`` per frame set.

The depth scale and both streams' intrinsics come from the device. With ``align_to_color`` the SDK
resamples depth into the colour camera's pixels, so depth takes the colour intrinsics. Frames are
stamped with the host clock at arrival, or with the SDK's own stamp when it is in the host's time
domain (``global_time`` of a live device).
"""

from __future__ import annotations

import logging
from types import ModuleType
from typing import Any

import numpy as np

from companion.cameras.calibration import Calibration
from companion.cameras.capture import CameraError, Image, StreamKind, TimedFrame, wall_us
from companion.cameras.config import RealSenseConfig
from companion.configbase import ConfigError
from companion.types import CameraIntrinsics

log = logging.getLogger("companion.cameras")


def import_realsense(what: str) -> ModuleType:
    """``pyrealsense2``, or a ConfigError saying how to install it."""
    try:
        import pyrealsense2  # type: ignore[import-not-found,unused-ignore]
    except ImportError as err:
        raise ConfigError(
            f"{what}: pyrealsense2 cannot be imported ({err}); pip install 'aerobelief[realsense]' "
            "(the wheel needs libusb-1.0: apt-get install libusb-1.0-0)"
        ) from None
    return pyrealsense2


def _calibration(rs: ModuleType, profile: Any, what: str) -> Calibration:
    k = profile.as_video_stream_profile().get_intrinsics()
    intrinsics = CameraIntrinsics(k.width, k.height, k.fx, k.fy, k.ppx + 0.5, k.ppy + 0.5)
    coeffs = np.asarray(k.coeffs, dtype=np.float64)
    if k.model != rs.distortion.brown_conrady and np.any(coeffs != 0.0):
        # OpenCV's model is Brown-Conrady; the others (inverse, modified) would be undistorted wrongly.
        log.warning("%s: distortion model %s is not undistorted", what, k.model)
        coeffs = np.zeros(0)
    return Calibration(intrinsics, coeffs, f"{what} (device intrinsics)")


class RealSenseGrabber:
    """A started RealSense pipeline; ``calibrations`` by stream (``bgr``, ``depth``) and
    ``depth_scale_m`` are the device's."""

    def __init__(self, config: RealSenseConfig, what: str) -> None:
        rs = import_realsense(what)
        self.config = config
        self.playback = config.recording is not None
        rs_config = rs.config()
        if config.recording is not None:
            rs_config.enable_device_from_file(config.recording, repeat_playback=True)
        elif config.serial is not None:
            rs_config.enable_device(config.serial)
        rs_config.enable_stream(rs.stream.depth, *config.depth_size, rs.format.z16, config.fps)
        rs_config.enable_stream(rs.stream.color, *config.color_size, rs.format.bgr8, config.fps)
        # Kept for a restart, and alive as long as the pipeline: a recording's playback device comes
        # from the config (tests/cameras stalled in 2 of 22 runs while it was a local, none in 30 since).
        self._rs_config = rs_config
        self.pipeline = rs.pipeline()
        try:
            profile = self.pipeline.start(rs_config)
            self.depth_scale_m = float(profile.get_device().first_depth_sensor().get_depth_scale())
        except RuntimeError as err:
            source = config.recording or f"device {config.serial or '(the only one)'}"
            raise CameraError(f"{what}: cannot start RealSense {source}: {err}") from None
        color = _calibration(rs, profile.get_stream(rs.stream.color), f"{what} colour")
        depth = _calibration(rs, profile.get_stream(rs.stream.depth), f"{what} depth")
        self.calibrations = {"bgr": color, "depth": color if config.align_to_color else depth}
        self._align = rs.align(rs.stream.color) if config.align_to_color else None
        self._global_time = rs.timestamp_domain.global_time

    def grab(self) -> TimedFrame | None:
        for _ in range(3):  # a frame set without one of the streams: the next one
            try:
                frames = self.pipeline.wait_for_frames(int(self.config.timeout_s * 1000))
            except RuntimeError as err:  # the SDK's timeout, or the device is gone
                if not self.playback or not self._restart(err):
                    return None
                continue
            stamp_us = wall_us()
            if self._align is not None:
                frames = self._align.process(frames)
            color, depth = frames.get_color_frame(), frames.get_depth_frame()
            if not color or not depth:
                continue
            if not self.playback and frames.get_frame_timestamp_domain() == self._global_time:
                stamp_us = int(frames.get_timestamp() * 1000.0)  # the SDK's host-clock stamp
            images: dict[StreamKind, Image] = {
                "bgr": np.array(color.get_data(), dtype=np.uint8),  # copies: the SDK reuses its buffers
                "depth": np.array(depth.get_data(), dtype=np.uint16),
            }
            return TimedFrame(images, stamp_us)
        return None

    def _restart(self, err: RuntimeError) -> bool:
        """Start a stalled playback over, as a live camera goes on (librealsense's playback is known
        to stop delivering now and then: a timeout with frames still in the file)."""
        log.warning("%s: playback stalled (%s); starting it over", self.config.recording, err)
        try:
            self.pipeline.stop()
            self.pipeline.start(self._rs_config)
        except RuntimeError as again:
            log.warning("%s: cannot restart the playback: %s", self.config.recording, again)
            return False
        return True

    def release(self) -> None:
        try:
            self.pipeline.stop()
        except RuntimeError as err:  # never started, or already stopped
            log.debug("realsense stop: %s", err)
