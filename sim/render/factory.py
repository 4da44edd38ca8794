"""Choosing a backend, the simulated camera rig, and the renderer benchmark."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from companion.types import Pose, ViewSet, wrap_deg
from sim.render.base import GLContextUnavailable, Renderer
from sim.render.camera import RigSpec
from sim.render.config import RenderConfig
from sim.render.embree_backend import EmbreeRenderer
from sim.render.mesh import SceneLike, SceneMesh, build_scene_mesh

logger = logging.getLogger("sim.render")

BACKENDS: tuple[str, ...] = ("auto", "moderngl", "embree")


def _moderngl(mesh: SceneMesh, rig: RigSpec, config: RenderConfig) -> Renderer:
    # Imported here so that a machine without the GL stack can still use the embree backend.
    try:
        from sim.render.gl_backend import ModernGLRenderer
    except ImportError as err:
        raise GLContextUnavailable(f"moderngl is not importable: {err}") from err
    return ModernGLRenderer(mesh, rig, config)


def make_renderer(
    scene: SceneLike,
    backend: str = "auto",
    rgb_size: tuple[int, int] | None = (512, 512),
    depth_size: tuple[int, int] = (256, 256),
    hfov_deg: float = 90.0,
    max_range_m: float = 100.0,
    config: RenderConfig | None = None,
) -> Renderer:
    """A renderer of the four UAV-ON views of ``scene``; sizes are (width, height).

    ``backend``: "moderngl" (headless EGL; fails if no context can be made), "embree" (CPU ray
    casting), or "auto": moderngl, falling back to embree when no EGL context can be created. Exactly
    one log line (logger "sim.render") says which backend runs and why. ``rgb_size=None`` skips the
    colour pass (frames then carry an empty (0, 0, 3) RGB array). Mesa's LP_NUM_THREADS is set to
    ``config.lp_num_threads`` (default 1, leaving a core for the rest) unless already set.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown render backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    config = config or RenderConfig()
    rig = RigSpec.make(rgb_size, depth_size, hfov_deg, max_range_m)
    mesh = build_scene_mesh(scene, config)
    if backend == "embree":
        renderer = EmbreeRenderer(mesh, rig, config)
        logger.info("render backend: embree (requested), %d triangles", mesh.triangle_count)
        return renderer
    try:
        gl = _moderngl(mesh, rig, config)
    except GLContextUnavailable as err:
        if backend == "moderngl":
            raise GLContextUnavailable(
                f"moderngl backend requested but no headless EGL context could be created ({err}); "
                "install libegl1 and libgl1 (Mesa) or use backend='embree'"
            ) from err
        logger.warning(
            "render backend: embree (fallback: no EGL context for moderngl: %s), %d triangles",
            err,
            mesh.triangle_count,
        )
        return EmbreeRenderer(mesh, rig, config)
    reason = "requested" if backend == "moderngl" else "auto"
    logger.info(
        "render backend: moderngl (%s; EGL on %s), %d triangles", reason, gl.device, mesh.triangle_count
    )
    return gl


class SimCameraRig:
    """companion.perception.base.CameraRig over a Renderer: renders at the given pose off the event
    loop (``Renderer.render_async``: kept images at once, else on the renderer's thread). Timestamps
    are the wall clock in microseconds unless a clock is given."""

    def __init__(self, renderer: Renderer, clock_us: Callable[[], int] | None = None):
        self.renderer = renderer
        self._clock_us = clock_us or (lambda: time.time_ns() // 1000)

    async def capture(self, pose: Pose) -> ViewSet:
        return await self.renderer.render_async(pose, int(self._clock_us()))

    def close(self) -> None:
        self.renderer.close()


def benchmark_poses(
    scene: SceneLike, count: int = 36, altitude_agl_m: float = 12.0, radius_fraction: float = 0.25
) -> list[Pose]:
    """``count`` poses on a circle around the terrain centre (radius ``radius_fraction`` of the
    terrain's smaller side) at ``altitude_agl_m`` above the mean ground, heading along the circle."""
    t = scene.terrain
    rows, cols = t.heights_up_m.shape
    centre_n = t.origin_north_m + 0.5 * rows * t.cell_m
    centre_e = t.origin_east_m + 0.5 * cols * t.cell_m
    radius = radius_fraction * min(rows, cols) * t.cell_m
    down = -(float(t.heights_up_m.mean()) + altitude_agl_m)
    poses = []
    for i in range(count):
        a = 2.0 * math.pi * i / count
        heading = wrap_deg(math.degrees(a) + 90.0)
        poses.append(Pose(centre_n + radius * math.cos(a), centre_e + radius * math.sin(a), down, heading))
    return poses


PASSES: tuple[str, ...] = ("rgb+depth+ids", "depth+ids")
"""What a benchmarked render produces: everything (a VLM, the ground station), or only what the
simulated observer and the execution backbone read."""


def benchmark_render(
    scene: SceneLike,
    backends: Sequence[str] = ("moderngl", "embree"),
    sizes: Sequence[tuple[int, int]] = ((256, 256), (512, 512)),
    seconds: float = 2.0,
    config: RenderConfig | None = None,
    passes: Sequence[str] = PASSES,
) -> dict[str, Any]:
    """Four-view sets per second per backend, size and pass (``PASSES``; RGB, when rendered, at the
    depth's size).

    Returns ``{"<backend>": {"device": str, "<w>x<h>": {"<pass>": {"sets_per_s": float, "sets": int,
    "seconds": float}}}}``; a backend that cannot start maps to ``{"error": "<why>"}``. Scene set-up
    is not timed.
    """
    unknown = set(passes) - set(PASSES)
    if unknown:
        raise ValueError(f"unknown render passes {sorted(unknown)}; allowed: {', '.join(PASSES)}")
    results: dict[str, Any] = {}
    poses = benchmark_poses(scene)
    # Every set is rendered: this measures the renderer, not its cache of poses met again.
    config = (config or RenderConfig()).model_copy(update={"view_cache_sets": 0})
    for backend in backends:
        per_size: dict[str, Any] = {}
        try:
            for size in sizes:
                for name in passes:
                    rgb = size if name == "rgb+depth+ids" else None
                    renderer = make_renderer(scene, backend, rgb_size=rgb, depth_size=size, config=config)
                    with renderer:
                        per_size["device"] = renderer.device
                        renderer.render(poses[0])
                        sets, start = 0, time.perf_counter()
                        while (elapsed := time.perf_counter() - start) < seconds:
                            renderer.render(poses[sets % len(poses)])
                            sets += 1
                    per_size.setdefault(f"{size[0]}x{size[1]}", {})[name] = {
                        "sets_per_s": sets / elapsed,
                        "sets": sets,
                        "seconds": elapsed,
                    }
        except Exception as err:  # a missing backend is a result, not a crash
            per_size = {"error": f"{type(err).__name__}: {err}"}
        results[backend] = per_size
    return results
