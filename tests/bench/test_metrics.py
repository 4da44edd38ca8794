"""Metric formulas on hand-made records."""

from __future__ import annotations

import math

import pytest

from sim.bench.metrics import (
    SPL,
    Collision,
    DistanceToTarget,
    MaxCoverage,
    OracleSuccess,
    PathLength,
    StopPrecision,
    Success,
    episode_metrics,
    summarize,
)


def pose(n: float, e: float = 0.0, d: float = -10.0) -> dict[str, float]:
    return {"north_m": n, "east_m": e, "down_m": d, "yaw_deg": 0.0}


def record(
    traj, actions, termination="stop", geodesic=30.0, target=(40.0, 0.0, -10.0), size="small", coverage=None
):
    rec = {
        "trajectory": [pose(*p) if isinstance(p, tuple) else pose(p) for p in traj],
        "actions": [
            {"action": a, "commanded_length_m": {"forward": 5.0, "ascend": 2.0}.get(a, 0.0)} for a in actions
        ],
        "termination": termination,
        "geodesic_distance_m": geodesic,
        "target": {"position_ned": list(target), "size_class": size},
        "coverage": coverage or [0.1, 0.3, 0.2],
    }
    rec["metrics"] = episode_metrics(rec)
    return rec


def test_success_requires_stop_within_radius() -> None:
    near = record([0, 5, 10, 15, 20, 25], ["forward"] * 5)  # ends 15 m away, stopped
    assert Success().compute(near) == 1.0
    far = record([0, 5], ["forward"])  # ends 35 m away
    assert Success().compute(far) == 0.0
    limit = record([0, 5, 10, 15, 20, 25], ["forward"] * 5, termination="step_limit")
    assert Success().compute(limit) == 0.0
    assert OracleSuccess().compute(limit) == 1.0


def test_collision_fails_success_and_oracle() -> None:
    rec = record([0, 5, 10, 15, 20, 25], ["forward"] * 5, termination="collision")
    assert Collision().compute(rec) == 1.0
    assert Success().compute(rec) == 0.0
    assert OracleSuccess().compute(rec) == 0.0


def test_spl_uses_commanded_path_and_geodesic() -> None:
    rec = record([0, 5, 10, 15, 20, 25], ["forward"] * 5 + ["rotate_left", "ascend"], geodesic=20.0)
    assert PathLength().compute(rec) == pytest.approx(27.0)
    assert SPL().compute(rec) == pytest.approx(20.0 / 27.0)
    # Shorter than the geodesic (stopped early inside the radius): SPL capped at S.
    short = record([0, 5, 10, 15, 20, 25], ["forward"] * 5, geodesic=40.0)
    assert SPL().compute(short) == pytest.approx(1.0)


def test_success_at_step_zero() -> None:
    rec = record([(0.0, 0.0, -10.0)], [], target=(10.0, 0.0, -10.0), geodesic=10.0)
    assert Success().compute(rec) == 1.0
    assert SPL().compute(rec) == pytest.approx(1.0)
    zero = record([(0.0, 0.0, -10.0)], [], target=(0.0, 0.0, -10.0), geodesic=0.0)
    assert SPL().compute(zero) == 1.0


def test_distance_is_3d_and_maxcov_is_max() -> None:
    rec = record([(0.0, 0.0, -10.0)], [], target=(3.0, 4.0, -22.0), coverage=[0.1, 0.5, 0.4])
    assert DistanceToTarget().compute(rec) == pytest.approx(13.0)
    assert MaxCoverage().compute(rec) == 0.5


def test_summary_from_records() -> None:
    recs = [
        record([0, 5, 10, 15, 20, 25], ["forward"] * 5, size="small"),
        record([0, 5], ["forward"], size="mid"),
        record([0, 5], ["forward"], termination="collision", size="big"),
        record([0, 5], ["forward"], termination="step_limit", size="small"),
        {"episode_id": "x", "termination": "error", "error": "boom"},
    ]
    s = summarize("a", recs, wall_s=2.0)
    assert s["episodes"] == 4 and s["errors"] == 1
    assert s["sr"] == pytest.approx(0.25)
    assert s["stop_precision"] == pytest.approx(0.5)
    assert s["termination"] == {"collision": 0.25, "step_limit": 0.25, "stop": 0.5}
    assert s["by_size"]["small"]["episodes"] == 2 and s["by_size"]["small"]["sr"] == pytest.approx(0.5)
    assert s["episodes_per_s"] == pytest.approx(2.0)
    assert StopPrecision().compute([]) == 0.0
    assert all(
        0.0 <= s[k] <= 1.0 for k in ("sr", "osr", "spl", "collision_rate", "stop_precision", "max_cov")
    )
    assert not math.isnan(s["spl"])
