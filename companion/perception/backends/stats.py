"""Per-call records of model use: latency, tokens, attempts and how the answer was classified."""

from __future__ import annotations

import logging
import statistics
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

from companion.types import ParseStatus

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class CallRecord:
    """One logical request (all its attempts) to a model."""

    kind: str
    """``cue``, ``view`` or ``plan``."""
    label: str
    """The view name, the target name or the planner step."""
    status: ParseStatus
    attempts: int
    latency_s: float
    """Wall time from the first attempt to the final answer, backoffs included."""
    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    finish_reason: str | None = None
    error: str | None = None
    timestamp_s: float = field(default_factory=time.time)


@dataclass(frozen=True, slots=True)
class StatsTotals:
    calls: int
    by_status: dict[str, int]
    prompt_tokens: int
    completion_tokens: int
    latency_s: float


class CallStats:
    """Thread-safe store of call records (the planner calls from a worker thread)."""

    def __init__(self, max_records: int = 4096) -> None:
        self._records: deque[CallRecord] = deque(maxlen=max_records)
        self._lock = threading.Lock()
        self._calls = 0
        self._by_status: dict[str, int] = {}
        self._prompt_tokens = 0
        self._completion_tokens = 0
        self._latency_s = 0.0

    def add(self, record: CallRecord) -> None:
        with self._lock:
            self._records.append(record)
            self._calls += 1
            self._by_status[str(record.status)] = self._by_status.get(str(record.status), 0) + 1
            self._prompt_tokens += record.prompt_tokens or 0
            self._completion_tokens += record.completion_tokens or 0
            self._latency_s += record.latency_s
        log.debug(
            "%s %s: %s after %d attempt(s) in %.3f s, tokens %s/%s%s",
            record.kind,
            record.label,
            record.status,
            record.attempts,
            record.latency_s,
            record.prompt_tokens,
            record.completion_tokens,
            f", {record.error}" if record.error else "",
        )

    def records(self, kind: str | None = None) -> list[CallRecord]:
        with self._lock:
            return [r for r in self._records if kind is None or r.kind == kind]

    def totals(self) -> StatsTotals:
        with self._lock:
            return StatsTotals(
                self._calls,
                dict(self._by_status),
                self._prompt_tokens,
                self._completion_tokens,
                self._latency_s,
            )

    def summary(self, kind: str | None = None) -> dict[str, Any]:
        """Latency median / p95 and token rates over the kept records (of one kind, or all)."""
        recs = self.records(kind)
        lat = sorted(r.latency_s for r in recs)
        completion = sum(r.completion_tokens or 0 for r in recs)
        busy = sum(lat)
        return {
            "calls": len(recs),
            "by_status": {s: sum(1 for r in recs if r.status == s) for s in {str(r.status) for r in recs}},
            "latency_median_s": statistics.median(lat) if lat else None,
            "latency_p95_s": _quantile(lat, 0.95),
            "prompt_tokens": sum(r.prompt_tokens or 0 for r in recs),
            "completion_tokens": completion,
            "completion_tokens_per_call_s": completion / busy if busy > 0 else None,
        }

    def as_dicts(self) -> list[dict[str, Any]]:
        return [{**asdict(r), "status": str(r.status)} for r in self.records()]


def _quantile(sorted_values: list[float], q: float) -> float | None:
    """Linear-interpolation quantile of an ascending list (numpy's default method)."""
    if not sorted_values:
        return None
    pos = q * (len(sorted_values) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (sorted_values[hi] - sorted_values[lo]) * (pos - lo)
