"""`aerobelief perf vlm`: per-view latency and token throughput of a served vision-language model.

The views are analytic renders (companion.testing) of a flat scene with a few boxes, made before
the clock starts; the cue is requested once, then ``n_views`` per-view requests go out together
under the backend's concurrency bound, as in a mission step.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

from companion.perception.backends.config import VlmConfig
from companion.perception.backends.factory import make_perception_backend
from companion.testing import Box, render_frame, render_viewset
from companion.types import VIEW_NAMES, Pose, SizeClass, TargetSpec

PERF_TARGET = TargetSpec("FireHydrant", SizeClass.SMALL, "a small red fire hydrant next to a sidewalk")
PERF_POSE = Pose(0.0, 0.0, -12.0, 0.0)
PERF_BOXES: tuple[Box, ...] = (
    Box(20.0, 3.0, 0.3, 0.3, 0.0, 0.9, (200, 30, 30)),
    Box(30.0, -12.0, 6.0, 8.0, 0.0, 10.0, (150, 150, 160)),
)


async def perf_vlm(
    endpoint: str, model: str, n_views: int = 8, config: VlmConfig | None = None, image_px: int = 512
) -> dict[str, Any]:
    """Latency per view (median, p95) and tokens/s of ``model`` served at ``endpoint``.

    ``completion_tokens_per_s`` is the aggregate rate over the concurrent batch (wall clock);
    ``completion_tokens_per_s_per_request`` is what one request sees (its tokens over its latency).
    """
    base = (config or VlmConfig()).model_dump()
    base["chat"].update(backend="openai", endpoint=endpoint, model=model)
    cfg = VlmConfig.model_validate(base)
    cue_views = render_viewset(PERF_POSE, PERF_BOXES, size=image_px)
    frames = [
        render_frame(PERF_POSE, VIEW_NAMES[i % len(VIEW_NAMES)], PERF_BOXES, size=image_px)
        for i in range(n_views)
    ]
    backend = make_perception_backend(cfg)
    try:
        cue = await backend.target_cue(PERF_TARGET, cue_views)
        t0 = time.perf_counter()
        results = await asyncio.gather(*(backend.observe(f, PERF_TARGET, cue) for f in frames))
        wall_s = time.perf_counter() - t0
    finally:
        await backend.aclose()
    views = backend.stats.summary("view")
    return {
        "endpoint": endpoint,
        "model": model,
        "n_views": n_views,
        "image_px": image_px,
        "max_concurrency": cfg.max_concurrency,
        "cue": backend.stats.summary("cue"),
        "view_latency_median_s": views["latency_median_s"],
        "view_latency_p95_s": views["latency_p95_s"],
        "view_statuses": views["by_status"],
        "prompt_tokens": views["prompt_tokens"],
        "completion_tokens": views["completion_tokens"],
        "wall_s": wall_s,
        "completion_tokens_per_s": views["completion_tokens"] / wall_s if wall_s > 0 else None,
        "completion_tokens_per_s_per_request": views["completion_tokens_per_call_s"],
        "matches": [str(o.match) for o in results],
    }
