"""Timing of ``BeliefMap.update`` + ``hotspots`` on 256x256 depth: ``python -m companion.belief.bench``.

Views come from the analytic ray caster (companion.testing), rendered before timing. Each scenario
replays the same poses with a different observation pattern; the numbers are per decision step.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

from companion.belief.belief_map import BeliefMap
from companion.belief.config import BeliefConfig
from companion.config import AblationConfig
from companion.geometry import world_to_pixel
from companion.planning.config import DistanceBands
from companion.testing import Box, render_viewset
from companion.types import VIEW_NAMES, DistanceBand, MatchType, Pose, ViewObservation, ViewSet

BOXES: tuple[Box, ...] = (
    Box(30.0, 10.0, 6.0, 8.0, 0.0, 18.0),
    Box(-20.0, 25.0, 5.0, 5.0, 0.0, 12.0),
    Box(10.0, -30.0, 10.0, 4.0, 0.0, 25.0),
    Box(18.0, 2.0, 0.4, 0.4, 0.0, 1.0),
)
TARGET = (17.6, 2.0, 0.5)
"""A point on the south face of the small last box (north, east, up)."""

Scenario = Callable[[int, ViewSet], tuple[dict[str, ViewObservation], dict[str, float]]]


def _none(eta: float) -> Scenario:
    def make(step: int, views: ViewSet) -> tuple[dict[str, ViewObservation], dict[str, float]]:
        return {v: ViewObservation(view=v) for v in VIEW_NAMES}, dict.fromkeys(VIEW_NAMES, eta)

    return make


def _front_claim(step: int, views: ViewSet) -> tuple[dict[str, ViewObservation], dict[str, float]]:
    obs, eta = _none(0.0)(step, views)
    u, v, z = world_to_pixel(views["front"], TARGET[0], TARGET[1], -TARGET[2])
    point = (u, v) if z > 0 and 0 <= u < 1 and 0 <= v < 1 else (0.55, 0.6)
    obs["front"] = ViewObservation(
        view="front",
        match=MatchType.STRONG_SEMANTIC,
        confidence=0.8,
        band=DistanceBand.MID,
        target_point_uv=point,
    )
    return obs, eta


def _down_claim(step: int, views: ViewSet) -> tuple[dict[str, ViewObservation], dict[str, float]]:
    obs, eta = _none(0.0)(step, views)
    obs["down"] = ViewObservation(
        view="down", match=MatchType.EXACT, confidence=0.9, band=DistanceBand.NEAR, target_point_uv=(0.4, 0.6)
    )
    return obs, eta


def _poses(count: int) -> list[Pose]:
    return [
        Pose(-20.0 + 1.5 * i, -5.0 + 0.5 * i, -10.0 - (i % 3), (37.0 * i) % 360.0 - 180.0)
        for i in range(count)
    ]


def run(steps: int = 60, depth_px: int = 256) -> dict[str, dict[str, float]]:
    """Median / p95 milliseconds of one update + mark_visited + hotspots per scenario, as wall time and as
    thread CPU time (the latter is robust to a busy machine)."""
    frames = [render_viewset(p, BOXES, size=depth_px) for p in _poses(steps)]
    scenarios: dict[str, Scenario] = {
        "no claim, eta low": _none(0.0),
        "no claim, eta high (scene prior in every view)": _none(1.0),
        "front claim with point": _front_claim,
        "down claim with point": _down_claim,
    }
    results = {}
    for name, scenario in scenarios.items():
        bm = BeliefMap(BeliefConfig(), DistanceBands(), AblationConfig(), 0.0, 0.0, 50.0)
        # A contextual claim first, so that later steps have intuition to decay and attenuate.
        warm_obs, warm_eta = _front_claim(0, frames[0])
        warm_obs["front"] = ViewObservation(view="front", match=MatchType.WEAK_CONTEXTUAL, confidence=0.6)
        bm.update(frames[0], warm_obs, warm_eta)
        wall_ms, cpu_ms = [], []
        for i, views in enumerate(frames):
            obs, eta = scenario(i, views)
            t0, c0 = time.perf_counter(), time.thread_time()
            bm.update(views, obs, eta)
            bm.mark_visited(views.pose)
            bm.hotspots(views.pose)
            wall_ms.append((time.perf_counter() - t0) * 1e3)
            cpu_ms.append((time.thread_time() - c0) * 1e3)
        results[name] = {**_summary("wall", wall_ms), **_summary("cpu", cpu_ms)}
    return results


def _summary(kind: str, times_ms: list[float]) -> dict[str, float]:
    ordered = sorted(times_ms)
    return {
        f"{kind}_median_ms": round(statistics.median(ordered), 3),
        f"{kind}_p95_ms": round(ordered[int(0.95 * (len(ordered) - 1))], 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--depth-px", type=int, default=256)
    args = parser.parse_args()
    print(json.dumps(run(args.steps, args.depth_px), indent=2))


if __name__ == "__main__":
    main()
