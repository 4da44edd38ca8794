"""Timing of C3 per decision step: quadtree update from four depth views, then the guidance step.

The UAV flies closed loop on the guidance's preferred action over a seeded block of analytic boxes
(``companion.testing``), with actions that would leave the fence blocked; rendering and the
feasibility check are outside the timed sections. Run on one core::

    python -m companion.coverage.benchmark --steps 100 --size 256
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable

import numpy as np

from companion.coverage.config import CoverageConfig
from companion.coverage.guidance import RegionalGuidanceModule
from companion.coverage.quadtree import CoverageQuadtree
from companion.testing import Box, render_viewset
from companion.types import MOTION_ACTIONS, ActionSteps, Pose, commanded_pose


def _scene(rng: np.random.Generator, half_m: float, count: int) -> list[Box]:
    return [
        Box(
            float(rng.uniform(-half_m, half_m)),
            float(rng.uniform(-half_m, half_m)),
            float(rng.uniform(1.0, 6.0)),
            float(rng.uniform(1.0, 6.0)),
            0.0,
            float(rng.uniform(2.0, 25.0)),
        )
        for _ in range(count)
    ]


def _position(pose: Pose) -> tuple[float, float]:
    return pose.north_m, pose.east_m


def run(
    *,
    steps: int = 60,
    size: int = 256,
    seed: int = 0,
    boxes: int = 12,
    altitude_m: float = 15.0,
    half_extent_m: float = 50.0,
    config: CoverageConfig | None = None,
    fence_contains: Callable[[float, float], bool] | None = None,
) -> dict[str, float]:
    """Per section (update, step, total): wall median and 90th percentile, CPU median (ms); plus the
    largest leaf count and the final covered fraction."""
    cfg = config or CoverageConfig()
    action_steps = ActionSteps()
    scene = _scene(np.random.default_rng(seed), half_extent_m, boxes)
    tree = CoverageQuadtree(cfg.quadtree, 0.0, 0.0, half_extent_m)
    module = RegionalGuidanceModule(cfg, action_steps, commitment_enabled=True)
    fence = fence_contains or (lambda n, e: abs(n) <= half_extent_m and abs(e) <= half_extent_m)
    pose = Pose(0.0, 0.0, -altitude_m, 0.0)
    # Wall and thread CPU time per section; CPU time is the fair figure on a shared machine.
    wall = np.zeros((steps, 2))
    cpu = np.zeros((steps, 2))
    leaves = 0
    for k in range(steps):
        views = render_viewset(pose, scene, size=size, timestamp_us=k)
        # The execution backbone's boundary check, reduced to its essence: no step leaves the fence.
        blocked = frozenset(
            a for a in MOTION_ACTIONS if not fence(*_position(commanded_pose(pose, a, action_steps)))
        )
        w0, c0 = time.perf_counter(), time.thread_time()
        tree.update(views)
        w1, c1 = time.perf_counter(), time.thread_time()
        guidance = module.step(pose, tree, fence, blocked)
        w2, c2 = time.perf_counter(), time.thread_time()
        wall[k] = (w1 - w0, w2 - w1)
        cpu[k] = (c1 - c0, c2 - c1)
        leaves = max(leaves, tree.leaf_count())
        pose = commanded_pose(pose, guidance.preferred_action, action_steps)
    out: dict[str, float] = {}
    for name, w, c in (
        ("update", wall[:, 0], cpu[:, 0]),
        ("step", wall[:, 1], cpu[:, 1]),
        ("total", wall.sum(axis=1), cpu.sum(axis=1)),
    ):
        out[f"{name}_median_ms"] = float(np.median(w)) * 1e3
        out[f"{name}_p90_ms"] = float(np.percentile(w, 90)) * 1e3
        out[f"{name}_cpu_median_ms"] = float(np.median(c)) * 1e3
    out["max_leaves"] = float(leaves)
    out["covered_fraction"] = tree.covered_fraction()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--size", type=int, default=256, help="depth frame edge in pixels")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print(json.dumps(run(steps=args.steps, size=args.size, seed=args.seed), indent=2))


if __name__ == "__main__":
    main()
