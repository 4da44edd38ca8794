"""Wrappers around the mission supervisor's parts: timing, height above ground, pause and abort.

Height above ground for the agent: from the down camera's depth (``companion/vehicle/agl.py``, median
of the centre patch, carried forward by the telemetry altitude between captures) when the rig has
depth; otherwise the vehicle's own (a fresh rangefinder, else the height above home).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable, Coroutine, Iterator, Sequence
from typing import Any, TypeVar

from companion.agent import Agent, Decision, StepInput
from companion.mission import MissionRecorder
from companion.perception.base import CameraRig, PerceptionBackend
from companion.types import (
    Action,
    ActionSteps,
    CameraFrame,
    Pose,
    TargetCue,
    TargetSpec,
    ViewObservation,
    ViewSet,
    commanded_pose,
)
from companion.vehicle.agl import DownCameraAgl
from companion.vehicle.base import ActionResult, VehicleState
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle

log = logging.getLogger("companion.flight")
T = TypeVar("T")

PROFILE_PARTS: tuple[str, ...] = ("capture", "perception", "decision", "execution")


async def run_unless(event: asyncio.Event, coro: Coroutine[Any, Any, T]) -> tuple[bool, T | None]:
    """Run ``coro`` until it ends or ``event`` is set: (True, result), or (False, None) when cut short."""
    if event.is_set():
        coro.close()
        return False, None
    try:
        async with asyncio.TaskGroup() as tg:
            work = tg.create_task(coro)

            async def cut() -> None:
                await event.wait()
                work.cancel()

            watcher = tg.create_task(cut())
            work.add_done_callback(lambda _: watcher.cancel())
    except BaseExceptionGroup as group:
        raise group.exceptions[0] from None
    if work.cancelled():
        return False, None
    return True, work.result()


class StepProfiler:
    """Wall-clock spans per part of the loop; overlapping spans (concurrent views) count once."""

    def __init__(self) -> None:
        self.spans: dict[str, list[tuple[float, float]]] = {p: [] for p in PROFILE_PARTS}

    @contextlib.contextmanager
    def span(self, part: str) -> Iterator[None]:
        t0 = time.monotonic()
        try:
            yield
        finally:
            self.spans[part].append((t0, time.monotonic()))

    def busy_s(self, part: str) -> float:
        total, end = 0.0, -math.inf
        for a, b in sorted(self.spans[part]):
            if b <= end:
                continue
            total += b - max(a, end)
            end = b
        return total

    def shares(self, wall_s: float) -> dict[str, float]:
        """Share of ``wall_s`` spent in each part, and the rest (state reads, logging, waiting)."""
        busy = {p: self.busy_s(p) for p in PROFILE_PARTS}
        out = {p: round(v / wall_s, 4) if wall_s > 0 else 0.0 for p, v in busy.items()}
        out["other"] = round(max(0.0, 1.0 - sum(out.values())), 4)
        return out


class FlightRig:
    """The supervisor's ``CameraRig``: times each capture and hands the views to ``taps``."""

    def __init__(
        self, inner: CameraRig, profiler: StepProfiler, taps: Sequence[Callable[[ViewSet], object]] = ()
    ) -> None:
        self.inner = inner
        self.profiler = profiler
        self.taps = tuple(taps)

    async def capture(self, pose: Pose) -> ViewSet:
        with self.profiler.span("capture"):
            views = await self.inner.capture(pose)
        for tap in self.taps:
            tap(views)
        return views


class TimedPerception:
    """The supervisor's ``PerceptionBackend``: times every call."""

    def __init__(self, inner: PerceptionBackend, profiler: StepProfiler) -> None:
        self.inner = inner
        self.profiler = profiler

    async def target_cue(self, target: TargetSpec, views: ViewSet) -> TargetCue:
        with self.profiler.span("perception"):
            return await self.inner.target_cue(target, views)

    async def observe(self, frame: CameraFrame, target: TargetSpec, cue: TargetCue | None) -> ViewObservation:
        with self.profiler.span("perception"):
            return await self.inner.observe(frame, target, cue)


class FlightAgent:
    """The supervisor's ``Agent``: times each decision step."""

    def __init__(self, inner: Agent, profiler: StepProfiler) -> None:
        self.inner = inner
        self.name = inner.name
        self.profiler = profiler

    @property
    def wants_cue(self) -> bool:
        return self.inner.wants_cue

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None:
        self.inner.reset(target, start_pose, cue)

    def step(self, inp: StepInput) -> Decision:
        with self.profiler.span("decision"):
            return self.inner.step(inp)


class FlightVehicle:
    """The supervisor's ``Vehicle``: a ``MavsdkVehicle`` with the agent's height above ground, a pause
    gate, and an abort that cuts the action in flight short (then holds)."""

    def __init__(
        self,
        inner: MavsdkVehicle,
        steps: ActionSteps,
        profiler: StepProfiler,
        agl: DownCameraAgl | None = None,
        gate: Callable[[], Coroutine[Any, Any, None]] | None = None,
        on_event: Callable[[str, dict[str, Any]], None] | None = None,
    ) -> None:
        self.inner = inner
        self.on_event = on_event
        self.steps = steps
        self.profiler = profiler
        self.agl = agl
        self.gate = gate
        self.abort_requested = asyncio.Event()
        self.abort_reason: str | None = None
        self._interrupt = asyncio.Event()
        self.clock: list[tuple[int, float]] = []
        """(autopilot timestamp_us, wall monotonic s) of the first and the latest state read."""

    def abort(self, reason: str) -> None:
        """End the mission: the action in flight stops, no further one starts (idempotent)."""
        if self.abort_reason is None:
            self.abort_reason = reason
            log.warning("aborting the mission: %s", reason)
        self.abort_requested.set()
        self._interrupt.set()

    async def pause(self) -> None:
        """Cut the action in flight short and hold (the gate keeps further actions waiting)."""
        self._interrupt.set()
        await self.inner.hold()

    async def state(self) -> VehicleState:
        s = await self.inner.state()
        entry = (s.timestamp_us, time.monotonic())
        if len(self.clock) < 2:
            self.clock.append(entry)
        else:
            self.clock[1] = entry
        if self.agl is not None:
            estimate = self.agl.estimate(s.pose.up_m)
            if estimate is not None:
                s = dataclasses.replace(s, altitude_agl_m=estimate)
        return s

    def _not_flown(self, action: Action, note: str) -> ActionResult:
        here = self.inner.pose()
        return ActionResult(
            action, commanded_pose(here, action, self.steps), here, 0.0, self.inner.collided, False, note
        )

    async def execute(self, action: Action) -> ActionResult:
        if self.gate is not None:
            await run_unless(self.abort_requested, self.gate())
        if self.abort_requested.is_set():
            return self._not_flown(action, f"aborted: {self.abort_reason}")
        self._interrupt.clear()
        started = time.monotonic()
        with self.profiler.span("execution"):
            done, result = await run_unless(self._interrupt, self.inner.execute(action))
            if not done:
                await self.inner.hold()
        if result is None:
            why = f"aborted: {self.abort_reason}" if self.abort_requested.is_set() else "paused"
            cut = self._not_flown(action, f"interrupted ({why})")
            return dataclasses.replace(cut, duration_s=time.monotonic() - started)
        if result.note.startswith("failsafe"):
            if self.on_event is not None:
                self.on_event("failsafe", {"action": action.value, "note": result.note})
            self.abort(f"autopilot {result.note}")
        return result

    async def hold(self) -> None:
        await self.inner.hold()

    async def land(self) -> None:
        await self.inner.land()

    def real_time_factor(self) -> float | None:
        """Autopilot (simulated) seconds per wall second between the first and the latest state read."""
        if len(self.clock) < 2:
            return None
        (t0_us, w0), (t1_us, w1) = self.clock
        return round((t1_us - t0_us) / 1e6 / (w1 - w0), 3) if w1 > w0 and t1_us > t0_us else None


class _Recorders:
    """Fans the supervisor's callbacks out to several recorders."""

    def __init__(self, recorders: Sequence[MissionRecorder]) -> None:
        self.recorders = tuple(recorders)

    def on_step(self, record: dict[str, Any]) -> None:
        for r in self.recorders:
            r.on_step(dict(record))

    def on_event(self, kind: str, data: dict[str, Any]) -> None:
        for r in self.recorders:
            r.on_event(kind, dict(data))


class _Collector:
    """Keeps what the summary needs from the mission records."""

    def __init__(self) -> None:
        self.steps: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []

    def on_step(self, record: dict[str, Any]) -> None:
        self.steps.append(record)

    def on_event(self, kind: str, data: dict[str, Any]) -> None:
        self.events.append({"kind": kind, **data})
