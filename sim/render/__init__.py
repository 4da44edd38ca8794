"""Synthetic four-camera rig: RGB, metric ray depth and instance ids of a static scene.

``make_renderer(scene, backend="auto", rgb_size=(512, 512), depth_size=(256, 256), hfov_deg=90,
max_range_m=100)`` triangulates the scene once and returns a ``Renderer`` whose ``render(pose,
timestamp_us)`` gives the four UAV-ON views (front, left, right, down; companion.geometry mounts,
gimbal-stabilised) as a ViewSet of CameraFrames:

* ``rgb``: (H, W, 3) uint8 at ``rgb_size`` (width, height); with ``rgb_size=None`` the colour pass is
  skipped, ``rgb`` is an empty (0, 0, 3) array and ``rgb_intrinsics`` equal ``depth_intrinsics``;
* ``depth_m``: float32 metric distance along each pixel's ray, clipped at ``max_range_m``; sky and
  anything farther read exactly ``max_range_m``;
* ``instance_id``: int32, same size as depth, ``encode_instance(object_id, part_index)``; terrain is
  object 1 with the surface index as part; 0 for sky and anything beyond the range.

Backends: "moderngl" rasterises on a headless EGL context (Mesa llvmpipe on CPU machines; needs the
Debian packages libegl1 and libgl1); "embree" ray-casts on the CPU (embreex, pure PyPI) and gives the
same depth and ids up to edge pixels. "auto" takes moderngl and falls back to embree when no EGL
context can be created, saying so in one log line (logger "sim.render"). Unless LP_NUM_THREADS is
already set, the moderngl backend sets it to ``RenderConfig.lp_num_threads`` (default 1: llvmpipe
rasterises on one thread and leaves the other core to the rest of the stack; Mesa reads it once per
process, when the first context is made).

``SimCameraRig(renderer)`` is the companion CameraRig (renders in a worker thread);
``benchmark_render`` measures four-view sets per second (``aerobelief perf render``);
``python -m sim.render.demo`` writes the sample frames in docs/images.
"""

from sim.render.base import GLContextUnavailable, Renderer
from sim.render.config import RenderConfig, ShadingConfig
from sim.render.factory import SimCameraRig, benchmark_render, make_renderer

__all__ = [
    "GLContextUnavailable",
    "RenderConfig",
    "Renderer",
    "ShadingConfig",
    "SimCameraRig",
    "benchmark_render",
    "make_renderer",
]
