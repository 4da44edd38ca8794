"""The C3 timing script runs headless (the example is a test; the numbers are not asserted)."""

from __future__ import annotations

import math

from companion.coverage.benchmark import run


def test_benchmark_runs_closed_loop_and_reports_timings() -> None:
    out = run(steps=4, size=64, boxes=3)
    for key in ("update_median_ms", "step_median_ms", "total_median_ms", "total_p90_ms"):
        assert math.isfinite(out[key]) and out[key] > 0.0
    assert out["max_leaves"] >= 1 and 0.0 < out["covered_fraction"] <= 1.0
