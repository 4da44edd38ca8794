"""The flight application: one mission of the decision stack on a MAVSDK vehicle (``aerobelief sitl`` and
``aerobelief fly``)::

    app = FlightApp(FlightSetup(url, mission, rig, perception, agent, target, flight_dir))
    summary = await app.run()

Sequence: connect (first heartbeat), health, home and position, geofence upload (the search box around
the start: the vertices the agent's own ``Geofence`` uses), arm, take off, offboard, turn to the start
yaw, then the ``MissionSupervisor`` with the agent; afterwards hold, then land in place when the down
camera shows a level footprint there, else return to launch (``FlightConfig.landing``; the ground
station's land and rtl commands choose), unless the autopilot reported a crash. SIGINT/SIGTERM, the ground
station's abort and an autopilot failsafe end the mission as ``aborted``: the action in flight is cut
short, the vehicle holds, then lands. The flight log is complete whatever happens: every line is
flushed as it is written, and ``summary.json`` is written last.

Flight directory: ``decisions.jsonl``, ``events.jsonl`` and ``flight.json`` (``FlightLog``), ``views/``
(with a broker), ``summary.json``; the SITL runner adds the autopilot's ``flight.tlog`` and
``autopilot.log``.

Height above ground for the agent: from the down camera's depth (``companion/vehicle/agl.py``, median
of the centre patch, carried forward by the telemetry altitude between captures) when the rig has
depth; otherwise the vehicle's own (a fresh rangefinder, else the height above home).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import itertools
import json
import logging
import math
import signal
import time
from collections.abc import Awaitable, Callable, Coroutine, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

import cv2
import numpy as np
from pydantic import Field, model_validator

from companion.agent import Agent, Decision, StepInput
from companion.config import ConfigError, MissionConfig, parse_config
from companion.configbase import StrictModel
from companion.geometry import MOUNTS_BY_NAME, tf_camera_to_world
from companion.mission import (
    MissionOutcome,
    MissionRecorder,
    MissionSettings,
    MissionSupervisor,
    NullRecorder,
)
from companion.perception.base import CameraRig, PerceptionBackend
from companion.safety.geofence import Geofence
from companion.telemetry import (
    AgentMaps,
    CommandCallbacks,
    CommandHandler,
    CommandVerifier,
    FlightLog,
    MissionPhase,
    MissionState,
    MqttRecorder,
    TelemetryConfig,
    TelemetryPublisher,
    TelemetrySampler,
    ViewThumbnailTap,
)
from companion.types import (
    VIEW_NAMES,
    Action,
    ActionSteps,
    CameraFrame,
    CameraIntrinsics,
    Pose,
    TargetCue,
    TargetSpec,
    ViewObservation,
    ViewSet,
    commanded_pose,
)
from companion.vehicle.agl import DOWN_VIEW, DownCameraAgl, DownCameraAglConfig, footprint_relief_m
from companion.vehicle.base import ActionResult, VehicleState
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle, MavsdkVehicleConfig, VehicleError

log = logging.getLogger("companion.flight")
T = TypeVar("T")

SUMMARY_KEYS: tuple[str, ...] = (
    "outcome",
    "final_distance_m",
    "actions",
    "path_length_m",
    "collisions",
    "fence_breaches",
    "real_time_factor",
    "wall_s",
)
"""Keys every summary.json has (more follow them)."""
OUTCOMES: tuple[str, ...] = ("success", "failure", "collision", "aborted", "stopped", "error")
"""``stopped``: a stop without ground truth to judge it (a real flight); ``error``: the flight did not run."""
PROFILE_PARTS: tuple[str, ...] = ("capture", "perception", "decision", "execution")


class FlightError(ConfigError):
    """The flight cannot be set up as configured; the message says why and what to do."""


class CameraError(RuntimeError):
    """A camera did not deliver a frame."""


NO_DEPTH = (
    "the cameras give no metric depth: the execution backbone's collision check and stop verification "
    "need it, so flying with them is not supported yet (`aerobelief doctor --mission FILE` checks that "
    "they open); fly with simulated cameras (extra.cameras.source: sim)"
)


# --------------------------------------------------------------------------------------------------
# Configuration (``extra.flight`` and ``extra.cameras`` of a mission YAML)
# --------------------------------------------------------------------------------------------------


class FlightConfig(StrictModel):
    """The flight application around the mission loop (``extra.flight``)."""

    vehicle: MavsdkVehicleConfig = MavsdkVehicleConfig()
    takeoff_altitude_m: float = Field(10.0, gt=0)
    """Take-off height above home (``aerobelief sitl`` uses the episode's start altitude instead)."""
    start_yaw_deg: float | None = None
    """Heading to turn to after take-off (None: keep; ``aerobelief sitl`` uses the episode's)."""
    upload_geofence: bool = True
    """Upload the search box as the autopilot's inclusion fence before arming."""
    agl_source: Literal["down_camera", "vehicle"] = "down_camera"
    """Height above ground for the agent: the down camera's depth, or the vehicle's own estimate."""
    agl: DownCameraAglConfig = DownCameraAglConfig()
    planner_timeout_s: float = Field(5.0, gt=0)
    """Decision-step watchdog (MissionSettings.planner_timeout_s): past it the vehicle holds."""
    max_planner_stalls: int = Field(3, ge=1)
    """Consecutive stalls after which the mission aborts."""
    cue_timeout_s: float = Field(60.0, gt=0)
    """Bound on the episode-level target cue request."""
    landing: Literal["auto", "land", "rtl"] = "auto"
    """After the mission: ``land`` in place, ``rtl`` return to launch, ``auto`` land in place when the
    down camera shows a level footprint there, else return to launch (home is where it took off)."""
    landing_radius_m: float = Field(1.5, gt=0)
    """Horizontal radius of the footprint ``auto`` checks (the vehicle radius plus a margin)."""
    landing_max_relief_m: float = Field(0.5, gt=0)
    """``auto`` lands in place only when the footprint's returns lie within this height of each other."""
    rtl_timeout_s: float = Field(240.0, gt=0)
    """A return to launch must end disarmed on the ground within this."""
    disarm_timeout_s: float = Field(15.0, gt=0)
    """After landing in place, wait this long for the autopilot's auto-disarm (PX4 COM_DISARM_LAND)."""
    vehicle_id: str | None = None
    """Overrides the telemetry link's vehicle id (the ``<vehicle>`` topic level)."""


class OpenCvCamerasConfig(StrictModel):
    """Four ``cv2.VideoCapture`` sources: a device index, a file or URL, or a GStreamer pipeline."""

    views: dict[str, int | str]
    """One source per view: front, left, right, down."""
    api: Literal["any", "gstreamer", "v4l2", "ffmpeg"] = "any"
    """OpenCV capture backend (``gstreamer`` for pipelines ending in ``appsink``)."""
    read_timeout_s: float = Field(2.0, gt=0)
    """One frame read longer than this is a camera failure."""

    @model_validator(mode="after")
    def _four_views(self) -> OpenCvCamerasConfig:
        if set(self.views) != set(VIEW_NAMES):
            raise ValueError(f"views must name exactly {', '.join(VIEW_NAMES)} (got {', '.join(self.views)})")
        return self


class CamerasConfig(StrictModel):
    """Where the four views come from (``extra.cameras``)."""

    source: Literal["sim", "opencv"] = "sim"
    """``sim``: rendered from the generated world of a benchmark episode; ``opencv``: real cameras."""
    split: Literal["dev", "test"] = "dev"
    """Simulated cameras: the episode split ..."""
    episode_index: int = Field(0, ge=0)
    """... and the episode whose world is rendered (its start ground point is the autopilot's home)."""
    opencv: OpenCvCamerasConfig | None = None

    @model_validator(mode="after")
    def _opencv_given(self) -> CamerasConfig:
        if self.source == "opencv" and self.opencv is None:
            raise ValueError("source opencv needs an opencv section with the four views")
        return self


def flight_config(mission: MissionConfig) -> FlightConfig:
    return parse_config(FlightConfig, mission.extra.get("flight"), "extra.flight")


def cameras_config(mission: MissionConfig) -> CamerasConfig:
    return parse_config(CamerasConfig, mission.extra.get("cameras"), "extra.cameras")


def telemetry_config(mission: MissionConfig) -> TelemetryConfig:
    return parse_config(TelemetryConfig, mission.extra.get("telemetry"), "extra.telemetry")


# --------------------------------------------------------------------------------------------------
# Real cameras
# --------------------------------------------------------------------------------------------------

_CV_APIS = {
    "any": cv2.CAP_ANY,
    "gstreamer": cv2.CAP_GSTREAMER,
    "v4l2": cv2.CAP_V4L2,
    "ffmpeg": cv2.CAP_FFMPEG,
}


class OpenCvCameraRig:
    """Four OpenCV capture sources as a ``CameraRig``: RGB frames with gimbal-stabilised extrinsics and
    **no depth** (``depth_m`` is empty). The execution backbone needs metric depth for its collision
    check and stop verification, so ``FlightApp`` refuses to fly with this rig (``has_depth``); ``doctor``
    uses it to check that the cameras open and deliver frames."""

    has_depth = False

    def __init__(self, config: OpenCvCamerasConfig, hfov_deg: float, rgb_size: tuple[int, int]) -> None:
        self.config = config
        self.hfov_deg = hfov_deg
        self.rgb_size = rgb_size
        self._captures: dict[str, cv2.VideoCapture] = {}

    def open(self) -> dict[str, str | None]:
        """Open every source; per view None when it opened, else why not."""
        problems: dict[str, str | None] = {}
        for name in VIEW_NAMES:
            source = self.config.views[name]
            cap = cv2.VideoCapture(source, _CV_APIS[self.config.api])
            if cap.isOpened():
                self._captures[name] = cap
                problems[name] = None
            else:
                cap.release()
                shown = str(source) if len(str(source)) <= 40 else f"{str(source)[:37]}..."
                problems[name] = f"cannot open {shown!r} with the {self.config.api} backend"
        return problems

    def _read(self, name: str) -> np.ndarray[Any, np.dtype[np.uint8]]:
        cap = self._captures.get(name)
        if cap is None:
            raise CameraError(f"camera {name} is not open")
        ok, bgr = cap.read()
        if not ok or bgr is None:
            raise CameraError(f"camera {name}: no frame from {self.config.views[name]!r}")
        rgb = cv2.cvtColor(cv2.resize(bgr, self.rgb_size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
        return np.asarray(rgb, dtype=np.uint8)

    async def read_frame(self, name: str) -> np.ndarray[Any, np.dtype[np.uint8]]:
        """One RGB frame of a view, bounded by ``read_timeout_s``."""
        async with asyncio.timeout(self.config.read_timeout_s):
            return await asyncio.to_thread(self._read, name)

    async def capture(self, pose: Pose) -> ViewSet:
        stamp_us = time.time_ns() // 1000
        w, h = self.rgb_size
        k = CameraIntrinsics.from_fov(w, h, self.hfov_deg)
        frames = {}
        for name in VIEW_NAMES:
            frames[name] = CameraFrame(
                name=name,
                rgb=await self.read_frame(name),
                depth_m=np.zeros((0, 0), dtype=np.float32),
                rgb_intrinsics=k,
                depth_intrinsics=k,
                tf_camera_to_world=tf_camera_to_world(pose, MOUNTS_BY_NAME[name]),
                timestamp_us=stamp_us,
            )
        return ViewSet(pose, frames, stamp_us)

    def close(self) -> None:
        for cap in self._captures.values():
            cap.release()
        self._captures.clear()


# --------------------------------------------------------------------------------------------------
# Wrappers around the supervisor's parts: timing, height above ground, pause and abort
# --------------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------------
# The application
# --------------------------------------------------------------------------------------------------


@dataclass
class FlightSetup:
    """Everything one flight needs; the runner (``sitl``, ``fly``) chooses the implementations."""

    url: str
    """MAVSDK connection string (``udpin://0.0.0.0:14540``, ``serial:///dev/ttyACM0:921600``)."""
    mission: MissionConfig
    rig: CameraRig
    perception: PerceptionBackend
    agent: Agent
    target: TargetSpec
    flight_dir: Path
    config: FlightConfig | None = None
    """None: ``extra.flight`` of the mission."""
    takeoff_altitude_m: float | None = None
    """Overrides ``config.takeoff_altitude_m``."""
    start_yaw_deg: float | None = None
    """Overrides ``config.start_yaw_deg``."""
    target_ned: tuple[float, float, float] | None = None
    """Ground truth in the vehicle's local NED frame, read by the summary only (never by the agent)."""
    meta: dict[str, Any] = field(default_factory=dict)
    """Written into flight.json and summary.json (episode, scene, runner)."""
    broker_url: str | None = None
    """Ground-station link (``mqtt://host:port``); None: flight log only."""
    handle_signals: bool = True
    """Install SIGINT/SIGTERM handlers that abort the mission (only in the main thread)."""


@dataclass
class _Link:
    publisher: TelemetryPublisher
    state: MissionState
    recorder: MqttRecorder
    tap: ViewThumbnailTap
    side_tasks: list[Callable[[], Awaitable[None]]]


class FlightApp:
    def __init__(self, setup: FlightSetup) -> None:
        self.setup = setup
        self.mission = setup.mission
        self.config = setup.config or flight_config(setup.mission)
        self.steps = self.mission.actions.steps()
        self.mavsdk = MavsdkVehicle(self.config.vehicle, self.steps)
        """The autopilot link (tests read its flight mode)."""
        self.profiler = StepProfiler()
        self.end_action: Literal["auto", "land", "rtl"] = self.config.landing
        """How the flight ends after the mission (the ground station's land and rtl commands set it)."""
        self._recorder: MissionRecorder = NullRecorder()
        self.landing = "not started"
        self.landing_mode: str | None = None
        self.phase = "connecting"
        has_depth = bool(getattr(setup.rig, "has_depth", True))
        if not has_depth:
            raise FlightError(NO_DEPTH)
        self.agl_source = self.config.agl_source
        agl = DownCameraAgl(self.config.agl) if self.agl_source == "down_camera" else None
        self.vehicle = FlightVehicle(
            self.mavsdk, self.steps, self.profiler, agl, on_event=lambda kind, data: self._event(kind, **data)
        )
        self._agl = agl

    # ------------------------------------------------------------------ events and signals

    def _event(self, kind: str, **data: Any) -> None:
        self._recorder.on_event(kind, data)
        log.info("%s %s", kind, data or "")

    def request_abort(self, reason: str) -> None:
        """Abort from outside the mission loop (signals, ground station); landing follows."""
        if not self.vehicle.abort_requested.is_set():
            self._event("abort_requested", reason=reason)
        self.vehicle.abort(reason)

    @contextlib.contextmanager
    def _signals(self) -> Iterator[None]:
        loop = asyncio.get_running_loop()
        installed: list[signal.Signals] = []
        if self.setup.handle_signals:
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    loop.add_signal_handler(sig, self.request_abort, f"signal {sig.name}")
                    installed.append(sig)
                except (ValueError, RuntimeError, NotImplementedError):  # not the main thread
                    pass
        try:
            yield
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)

    # ------------------------------------------------------------------ the ground-station link

    def _make_link(
        self, telemetry: TelemetryConfig, rig: CameraRig, inner: Sequence[MissionRecorder]
    ) -> _Link:
        cfg = telemetry.model_copy(update={"broker_url": self.setup.broker_url})
        link = cfg.resolved_link(self.config.vehicle_id)
        publisher = TelemetryPublisher(link, cfg.publisher, spool_path=self.setup.flight_dir / "spool.jsonl")
        state = MissionState(publisher, max_steps=self.mission.actions.max_actions)
        tap = ViewThumbnailTap(rig, cfg.views)
        recorder = MqttRecorder(
            publisher,
            state,
            inner=inner,
            maps=AgentMaps(self.setup.agent, cfg.publisher.grid_resolution_m),
            views=tap,
            bin_size_m=self.mission.method.coverage.bins.bin_size_m,
        )
        sampler = TelemetrySampler(self.vehicle, publisher, cfg.sampler)
        side: list[Callable[[], Awaitable[None]]] = [publisher.run, sampler.run]
        try:
            verifier = CommandVerifier(cfg.commands.load_key(), link.vehicle_id, cfg.commands)
        except ValueError as err:
            self._event("commands_disabled", reason=str(err))
        else:
            commands = CommandHandler(publisher, verifier, state, self._callbacks())
            side.append(commands.run)
        self.vehicle.gate = state.wait_while_paused
        log.info("ground-station link: %s as %s", link.url(), link.vehicle_id)
        return _Link(publisher, state, recorder, tap, side)

    def _callbacks(self) -> CommandCallbacks:
        async def pause() -> None:
            await self.vehicle.pause()

        async def resume() -> None:
            pass  # the phase change opens the gate; the next action re-enters offboard

        async def abort() -> None:
            await self.mavsdk.hold()
            self.request_abort("ground station: abort")

        async def rtl() -> None:
            self.end_action = "rtl"
            self.request_abort("ground station: return to launch")

        async def land() -> None:
            self.end_action = "land"  # the operator's choice: in place, without the footprint check
            self.request_abort("ground station: land")

        return CommandCallbacks(pause=pause, resume=resume, abort=abort, rtl=rtl, land=land)

    # ------------------------------------------------------------------ phases

    async def _preflight(self, link: _Link | None) -> Pose:
        v, cfg, method = self.mavsdk, self.config, self.mission.method
        self.phase = "waiting for health, home and position"
        await v.wait_ready()
        here = v.pose()
        if cfg.upload_geofence:
            self.phase = "uploading the geofence"
            fence = Geofence.box(
                here.north_m,
                here.east_m,
                method.search_half_extent_m,
                method.execution.min_altitude_agl_m,
                method.execution.max_altitude_agl_m,
            )
            await v.upload_geofence(list(fence.vertices_ne))
            self._event("geofence_uploaded", vertices_ne=[list(p) for p in fence.vertices_ne])
        altitude = self.setup.takeoff_altitude_m or cfg.takeoff_altitude_m
        if link is not None:
            link.state.set_phase(MissionPhase.TAKEOFF, f"take-off to {altitude:.1f} m")
        self.phase = "taking off"
        await v.arm_and_takeoff(altitude)
        self._event("airborne", altitude_m=round(-v.pose().down_m, 2))
        self.phase = "entering offboard"
        await v.start_offboard()
        yaw = self.setup.start_yaw_deg if self.setup.start_yaw_deg is not None else cfg.start_yaw_deg
        if yaw is not None:
            self.phase = "turning to the start heading"
            await v.turn_to(yaw)
        start = v.pose()
        self._event("mission_start", pose=start.as_dict())
        return start

    async def _landing_spot_clear(self) -> bool:
        """Whether the down camera shows a level footprint under the vehicle now (``landing: auto``)."""
        cfg = self.config
        try:
            views = await self.setup.rig.capture(self.mavsdk.pose())
        except Exception as err:  # no view: not known to be clear
            self._event("landing_spot", clear=False, reason=f"no view: {err!r}")
            return False
        frame = views.frames.get(DOWN_VIEW)
        relief = footprint_relief_m(frame, cfg.landing_radius_m) if frame is not None else None
        clear = relief is not None and relief <= cfg.landing_max_relief_m
        self._event("landing_spot", clear=clear, relief_m=None if relief is None else round(relief, 3))
        return clear

    async def _finish(self, link: _Link | None) -> None:
        v = self.mavsdk
        if v.crashed.is_set():
            self.landing = f"crashed: {v.crash_text}"
            return
        if not v.armed:
            self.landing = "on the ground"
            return
        try:
            await v.hold()
            if self.end_action == "auto":
                self.end_action = "land" if await self._landing_spot_clear() else "rtl"
            self.landing_mode = "return to launch" if self.end_action == "rtl" else "in place"
            landed = "landed"
            if self.end_action == "rtl":
                if link is not None:
                    link.state.set_phase(MissionPhase.RETURNING, "return to launch")
                self.phase = "returning to launch"
                await v.return_to_launch()
                await v.wait_for("return to launch", lambda: not v.armed, self.config.rtl_timeout_s)
            else:
                if link is not None:
                    link.state.set_phase(MissionPhase.LANDING, "landing")
                self.phase = "landing"
                await v.land()
                self.phase = "waiting for the auto-disarm"
                try:
                    await v.wait_for("auto-disarm", lambda: not v.armed, self.config.disarm_timeout_s)
                except VehicleError as err:  # on the ground, but the autopilot keeps the motors armed
                    landed = f"landed, still armed ({err})"
            self.landing = landed
            if link is not None:
                link.state.set_phase(MissionPhase.LANDED, "on the ground")
        except VehicleError as err:
            self.landing = f"failed: {err}"
            log.error("landing: %s", err)

    def _settings(self) -> MissionSettings:
        cfg = self.config
        return MissionSettings(
            max_actions=self.mission.actions.max_actions,
            steps=self.steps,
            perception_timeout_s=self.mission.perception.timeout_s,
            cue_timeout_s=cfg.cue_timeout_s,
            planner_timeout_s=cfg.planner_timeout_s,
            max_planner_stalls=cfg.max_planner_stalls,
        )

    async def _hold_on_abort(self) -> None:
        """Side task: hold at once on an abort, not only when the loop next looks."""
        await self.vehicle.abort_requested.wait()
        with contextlib.suppress(VehicleError):
            await self.mavsdk.hold()

    # ------------------------------------------------------------------ run

    async def run(self) -> dict[str, Any]:
        """Fly the mission; returns the summary (also written to ``summary.json``)."""
        s = self.setup
        s.flight_dir.mkdir(parents=True, exist_ok=True)
        telemetry = telemetry_config(self.mission)
        meta = {**s.meta, "connect": s.url, "agl_source": self.agl_source}
        self._log = FlightLog(s.flight_dir, meta=meta, fsync=telemetry.flight_log_fsync)
        collector = _Collector()
        self._recorder = _Recorders([self._log, collector])
        started = time.monotonic()
        outcome: MissionOutcome | None = None
        mission_wall_s = 0.0
        error: str | None = None
        link: _Link | None = None
        try:
            with self._signals():
                async with self.mavsdk.session(s.url):
                    self._event("connected", url=s.url)
                    base_rig: CameraRig = s.rig
                    if s.broker_url:
                        link = self._make_link(telemetry, s.rig, [self._log, collector])
                        base_rig = link.tap
                        self._recorder = link.recorder
                    taps = [self._agl.update] if self._agl is not None else []
                    rig = FlightRig(base_rig, self.profiler, taps)
                    supervisor = MissionSupervisor(
                        self.vehicle,
                        rig,
                        TimedPerception(s.perception, self.profiler),
                        FlightAgent(s.agent, self.profiler),
                        s.target,
                        self._settings(),
                        self._recorder,
                        side_tasks=[self._hold_on_abort],
                    )
                    supervisor.abort_requested = self.vehicle.abort_requested
                    # The link lives as long as the flight: take-off and landing are seen and
                    # commanded from the ground too, not only the search.
                    link_tasks = [asyncio.ensure_future(fn()) for fn in link.side_tasks] if link else []
                    try:
                        done, _ = await run_unless(self.vehicle.abort_requested, self._preflight(link))
                        if done:
                            if link is not None:
                                link.state.set_phase(MissionPhase.SEARCHING, "mission started")
                            self.phase = "searching"
                            t0 = time.monotonic()
                            outcome = await supervisor.run()
                            mission_wall_s = time.monotonic() - t0
                    except Exception as err:  # the app's boundary: land, record, report
                        error = f"{self.phase}: {err}"
                        log.exception("%s", error)
                        self._event("error", phase=self.phase, error=str(err))
                    finally:
                        try:
                            await self._finish(link)
                            self._event("flight_end", landing=self.landing)
                        finally:
                            for task in link_tasks:
                                task.cancel()
                            await asyncio.gather(*link_tasks, return_exceptions=True)
        except VehicleError as err:  # connecting failed: there is no link to land with
            error = f"{self.phase}: {err}"
            log.error("%s", error)
            self._event("error", phase=self.phase, error=str(err))
        finally:
            if link is not None:
                await link.publisher.close()
            aclose = getattr(s.perception, "aclose", None)
            if aclose is not None:
                await aclose()
            summary = self._summary(outcome, collector, error, time.monotonic() - started, mission_wall_s)
            self._log.close()
            (s.flight_dir / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
        return summary

    # ------------------------------------------------------------------ the summary

    def _summary(
        self,
        outcome: MissionOutcome | None,
        collector: _Collector,
        error: str | None,
        wall_s: float,
        mission_wall_s: float,
    ) -> dict[str, Any]:
        s, v, method = self.setup, self.mavsdk, self.mission.method
        termination = (
            outcome.termination
            if outcome is not None
            else ("aborted" if self.vehicle.abort_reason else "error")
        )
        trajectory = outcome.trajectory if outcome is not None else []
        final = outcome.final_pose if outcome is not None else None
        distance = (
            final.distance_to(*s.target_ned) if final is not None and s.target_ned is not None else None
        )
        # A crash on the way out (landing onto a roof) is the landing's, not the mission's outcome.
        crashed = termination == "collision" or (outcome is None and v.crashed.is_set())
        if crashed:
            result = "collision"
        elif error is not None and outcome is None and termination != "aborted":
            result = "error"
        elif termination == "aborted":
            result = "aborted"
        elif termination == "stop":
            result = (
                "stopped"
                if distance is None
                else ("success" if distance <= method.execution.success_radius_m else "failure")
            )
        else:
            result = "failure"
        fence = (
            Geofence.box(
                trajectory[0].north_m,
                trajectory[0].east_m,
                method.search_half_extent_m,
                method.execution.min_altitude_agl_m,
                method.execution.max_altitude_agl_m,
            )
            if trajectory
            else None
        )
        breaches = sum(1 for p in trajectory if fence is not None and not fence.contains(p.north_m, p.east_m))
        path = sum(a.distance_to(b.north_m, b.east_m, b.down_m) for a, b in itertools.pairwise(trajectory))
        decisions = len(collector.steps)
        stalls = sum(1 for e in collector.events if e["kind"] == "planner_stall")
        return {
            "outcome": result,
            "final_distance_m": None if distance is None else round(distance, 3),
            "actions": outcome.steps if outcome is not None else 0,
            "path_length_m": round(path, 3),
            "collisions": int(v.crashed.is_set()),
            "fence_breaches": breaches,
            "real_time_factor": self.vehicle.real_time_factor(),
            "wall_s": round(wall_s, 3),
            "termination": termination,
            "decisions": decisions,
            "mission_wall_s": round(mission_wall_s, 3),
            "mean_step_s": round(mission_wall_s / decisions, 3) if decisions else None,
            "time_share": self.profiler.shares(mission_wall_s),
            "planner_stalls": stalls,
            "landing": self.landing,
            "landing_mode": self.landing_mode,
            "abort_reason": self.vehicle.abort_reason,
            "error": error or (outcome.error if outcome is not None else None),
            "crash": v.crash_text,
            "autopilot_geofence_reports": [t for t in v.status_texts if "geofence" in t.lower()],
            "agl_source": self.agl_source,
            "final_pose": final.as_dict() if final is not None else None,
            "target_ned": list(s.target_ned) if s.target_ned is not None else None,
            **{k: val for k, val in s.meta.items() if k not in SUMMARY_KEYS},
        }


def decision_timings_ms(steps: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Mean of each decision-step component (``timings_ms`` of the records)."""
    sums: dict[str, float] = {}
    for rec in steps:
        for k, ms in (rec.get("timings_ms") or {}).items():
            sums[k] = sums.get(k, 0.0) + float(ms)
    return {k: round(v / len(steps), 3) for k, v in sums.items()} if steps else {}


def new_flight_dir(out_dir: Path, name: str) -> Path:
    """A fresh ``out_dir/<name>-<UTC time>`` (a suffix keeps two flights in one second apart)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    base = Path(out_dir) / f"{name}-{stamp}"
    path, k = base, 1
    while path.exists():
        path, k = base.with_name(f"{base.name}-{k}"), k + 1
    path.mkdir(parents=True)
    return path
