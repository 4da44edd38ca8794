"""UAV-ON metrics as small classes; each docstring states its formula.

Per-episode metrics read one episode record (a plain dict, as written to disk); the summary is
computed from records only. A collision ends the episode and counts as failure for SR and OSR.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, ClassVar

Record = Mapping[str, Any]

SIZE_CLASSES: tuple[str, ...] = ("small", "mid", "big")
TERMINATIONS: tuple[str, ...] = ("collision", "step_limit", "stop")


def _target_xyz(record: Record) -> tuple[float, float, float]:
    t = record["target"]["position_ned"]
    return float(t[0]), float(t[1]), float(t[2])


def _distance(pose: Mapping[str, float], target: tuple[float, float, float]) -> float:
    return math.sqrt(
        (pose["north_m"] - target[0]) ** 2
        + (pose["east_m"] - target[1]) ** 2
        + (pose["down_m"] - target[2]) ** 2
    )


class EpisodeMetric:
    """A per-episode quantity computed from the record alone."""

    name: ClassVar[str]

    def __init__(self, success_radius_m: float = 20.0) -> None:
        self.success_radius_m = success_radius_m

    def compute(self, record: Record) -> float:
        raise NotImplementedError


class DistanceToTarget(EpisodeMetric):
    """d_T = || x_T - x_g ||_2, the 3-D distance from the final position to the target."""

    name = "distance_to_target_m"

    def compute(self, record: Record) -> float:
        return _distance(record["trajectory"][-1], _target_xyz(record))


class Collision(EpisodeMetric):
    """C = 1[the episode ended in a collision]."""

    name = "collision"

    def compute(self, record: Record) -> float:
        return float(record["termination"] == "collision")


class Success(EpisodeMetric):
    """S = 1[a_T = stop  and  d_T <= delta  and  no collision], delta = 20 m."""

    name = "success"

    def compute(self, record: Record) -> float:
        if record["termination"] != "stop":
            return 0.0
        return float(DistanceToTarget(self.success_radius_m).compute(record) <= self.success_radius_m)


class OracleSuccess(EpisodeMetric):
    """OS = 1[min_t || x_t - x_g || <= delta  and  no collision]."""

    name = "oracle_success"

    def compute(self, record: Record) -> float:
        if record["termination"] == "collision":
            return 0.0
        target = _target_xyz(record)
        return float(min(_distance(p, target) for p in record["trajectory"]) <= self.success_radius_m)


class PathLength(EpisodeMetric):
    """p = sum over executed actions of the commanded step length (5 m horizontal, 2 m vertical, 0 rotate)."""

    name = "path_length_m"

    def compute(self, record: Record) -> float:
        return float(sum(a.get("commanded_length_m", 0.0) for a in record["actions"]))


class SPL(EpisodeMetric):
    """SPL = S * l / max(p, l), l the geodesic start-target distance, p the commanded path length.

    With l = p = 0 (a success at the start, geodesic 0) SPL = S.
    """

    name = "spl"

    def compute(self, record: Record) -> float:
        s = Success(self.success_radius_m).compute(record)
        if s == 0.0:
            return 0.0
        geodesic = float(record["geodesic_distance_m"])
        path = PathLength(self.success_radius_m).compute(record)
        denom = max(path, geodesic)
        return s if denom <= 0.0 else s * geodesic / denom


class MaxCoverage(EpisodeMetric):
    """MaxCov = max_t area(explored_t ∩ box) / area(box), from the per-step coverage series."""

    name = "max_cov"

    def compute(self, record: Record) -> float:
        series = record.get("coverage") or [0.0]
        return float(max(series))


EPISODE_METRICS: tuple[type[EpisodeMetric], ...] = (
    Success,
    OracleSuccess,
    SPL,
    DistanceToTarget,
    Collision,
    PathLength,
    MaxCoverage,
)


def episode_metrics(record: Record, success_radius_m: float = 20.0) -> dict[str, float]:
    """All per-episode metrics of one record."""
    return {m.name: m(success_radius_m).compute(record) for m in EPISODE_METRICS}


def _mean(values: Sequence[float]) -> float:
    return float(sum(values) / len(values)) if values else 0.0


class StopPrecision:
    """StopPrecision = #(successful explicit stops) / #(explicit stops); 0 when there is no stop."""

    name = "stop_precision"

    def compute(self, records: Sequence[Record]) -> float:
        stops = [r for r in records if r["termination"] == "stop"]
        return _mean([r["metrics"]["success"] for r in stops])


class TerminationShares:
    """share_k = #(episodes ending by k) / N for k in {collision, step_limit, stop}."""

    name = "termination"

    def compute(self, records: Sequence[Record]) -> dict[str, float]:
        n = len(records)
        return {k: (sum(r["termination"] == k for r in records) / n if n else 0.0) for k in TERMINATIONS}


def summarize(
    agent: str, records: Iterable[Record], wall_s: float, episodes_run: int | None = None
) -> dict[str, Any]:
    """The summary.json of one agent, computed from its (non-error) records only.

    ``episodes_per_s`` counts the episodes run in ``wall_s`` (``episodes_run``, e.g. after a resume),
    all finished records when not given."""
    records = list(records)
    done = [r for r in records if r.get("termination") in TERMINATIONS]
    errors = sum(1 for r in records if r.get("termination") == "error")

    def col(rs: Sequence[Record], key: str) -> list[float]:
        return [float(r["metrics"][key]) for r in rs]

    by_size: dict[str, dict[str, float]] = {}
    for size in SIZE_CLASSES:
        rs = [r for r in done if r["target"]["size_class"] == size]
        by_size[size] = {
            "sr": _mean(col(rs, "success")),
            "osr": _mean(col(rs, "oracle_success")),
            "spl": _mean(col(rs, "spl")),
            "episodes": len(rs),
        }
    return {
        "agent": agent,
        "episodes": len(done),
        "errors": errors,
        "sr": _mean(col(done, "success")),
        "osr": _mean(col(done, "oracle_success")),
        "spl": _mean(col(done, "spl")),
        "collision_rate": _mean(col(done, "collision")),
        "stop_precision": StopPrecision().compute(done),
        "max_cov": _mean(col(done, "max_cov")),
        "distance_to_target_m": _mean(col(done, "distance_to_target_m")),
        "termination": TerminationShares().compute(done),
        "by_size": by_size,
        "wall_s": wall_s,
        "episodes_per_s": ((len(done) if episodes_run is None else episodes_run) / wall_s)
        if wall_s > 0
        else 0.0,
    }
