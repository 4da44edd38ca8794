"""The MAVSDK vehicle: the companion's link to a PX4 autopilot (hardware, PX4 SITL, or the project's SITL).

Each discrete action is one time-optimal profile within the autopilot's own limits
(``companion/vehicle/trajectory.py``), flown as offboard setpoints of the profile's position with its
velocity and yaw as feed-forward (``set_position_velocity_ned``), so that the autopilot closes the
position loop on its own estimate; after the profile, velocity + yaw setpoints closed on the estimate
settle it until the arrival test passes, or it ends ``inexact`` with the pose it reached; between
actions one position setpoint holds the pose. Around that: the guarded offboard entry of
MAVSDK-Python's ``examples/offboard_velocity_body.py`` (on failure disarm or hold, and abort),
flight-mode watching that notices autopilot failsafes, crash reports from STATUSTEXT, and the app's
own setpoint staleness watchdog (MAVSDK re-sends the last setpoint every 50 ms, so the autopilot's
offboard-loss failsafe never sees a hung planner).

Lifecycle::

    vehicle = MavsdkVehicle(MavsdkVehicleConfig(), steps)
    async with vehicle.session("udpin://0.0.0.0:14540", timeout_s=20):   # connect + telemetry watchers
        await vehicle.wait_ready()
        await vehicle.arm_and_takeoff(10.0)
        await vehicle.start_offboard()
        result = await vehicle.execute(Action.FORWARD)
        await vehicle.land()

A supervisor with its own TaskGroup can instead call ``connect()``, run ``monitor()`` as one of its tasks,
and ``close()`` at the end. Every await that talks to MAVSDK has a timeout.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import math
import time
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from mavsdk import LogLevel, log_subscribe
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkError
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import FenceType, GeofenceAsync, GeofenceData, Point, Polygon
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.server_utility import ServerUtilityAsync, StatusTextType
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync
from pydantic import Field

from companion.configbase import StrictModel
from companion.geometry import GeoPoint, local_ne_to_global
from companion.types import Action, ActionSteps, Pose, commanded_pose, wrap_deg
from companion.vehicle.attitude import Attitude, AttitudeHistory
from companion.vehicle.base import INEXACT, ActionResult, VehicleState
from companion.vehicle.trajectory import PX4_LIMIT_DEFAULTS, AutopilotLimits

# --------------------------------------------------------------------------------------------------
# The vehicle
# --------------------------------------------------------------------------------------------------

log = logging.getLogger("companion.vehicle.mavsdk")
T = TypeVar("T")


class MavsdkVehicleConfig(StrictModel):
    """Link, timeouts and the discrete-move controller of ``MavsdkVehicle`` (wall-clock seconds)."""

    connection_url: str = "udpin://0.0.0.0:14540"
    """MAVSDK connection string (``udpin://`` listens; ``serial:///dev/ttyACM0:921600``)."""
    connect_timeout_s: float = Field(20.0, gt=0)
    """Time for the first autopilot heartbeat."""
    command_timeout_s: float = Field(8.0, gt=0)
    """Any single MAVSDK call (MAVSDK retries a command for up to ~2 s per attempt on its own)."""
    ready_timeout_s: float = Field(30.0, gt=0)
    """Health, home and position must be good within this."""
    takeoff_timeout_s: float = Field(60.0, gt=0)
    takeoff_altitude_tolerance_m: float = Field(0.2, gt=0)
    """Take-off is done within this of the requested altitude (above the local origin), once the
    autopilot has left its TAKEOFF mode (``takeoff_complete``)."""
    takeoff_completion_margin_m: float = Field(1.0, gt=0)
    """Take-off is also done when the autopilot ended it itself (TAKEOFF, then HOLD in the air, still)
    within this of the requested altitude. PX4 ends a take-off within NAV_MC_ALT_RAD (0.8 m) of a target
    it sets above home in the global frame, and holds that: on SIH the local hover after a 10 m take-off
    sat at 9.89-10.75 m (16 runs, 2026-12-25), and in one CI run below 9.8 m for 60 s."""
    takeoff_still_m_s: float = Field(0.3, gt=0)
    """Vertical speed below which a vehicle in HOLD after its take-off counts as still."""
    land_timeout_s: float = Field(120.0, gt=0)
    mode_change_timeout_s: float = Field(5.0, gt=0)
    """A requested flight mode must show in the heartbeat within this."""
    telemetry_timeout_s: float = Field(2.0, gt=0)
    """No position update for this long counts as a lost link."""
    telemetry_rate_hz: float = Field(50.0, gt=0)
    """Requested rate of position, velocity and attitude telemetry."""
    profile_fraction: float = Field(1.0, gt=0, le=1.0)
    """Share of the autopilot's own limits (``AutopilotLimits``, read from its MPC_* parameters) that an
    action's motion profile uses. PX4 tracks a profile at its full limits with a lag of about 0.25 s."""
    max_horizontal_speed_m_s: float = Field(5.0, gt=0)
    """Cap on the profile's horizontal speed below MPC_XY_VEL_MAX (a 5 m move peaks at 2.9 m/s anyway)."""
    velocity_lead_s: float = Field(0.25, ge=0, le=1.0)
    """Each setpoint is the profile's point and velocity this far ahead: PX4's velocity response to a
    step lags by about this (0.3 s to 15 % of a 3 m/s step, measured), and with the profile's point of
    the moment PX4 trailed it, so that horizontal moves took 1.45x their least time instead of 1.22x
    (PX4 SITL/SIH, speed 1). The position part is needed: PX4's velocity loop alone leaves 20 % of a
    3 m/s step untracked after 4 s and drifts 0.1 m/s on a zero setpoint."""
    position_gain_1_s: float = Field(1.5, gt=0)
    """After the profile, while settling on the target: the velocity setpoint per metre between the
    target and the estimate. Settling flies velocity setpoints closed here because PX4 holding a
    position setpoint wanders up to 1 m off it (median 0.44 m/s, PX4 SITL/SIH): on position setpoints
    3 of 72 horizontal moves at speed 2 had not settled within the tolerance after 4 s, on these none
    of 54. Near the target they are small: a stall of T seconds then carries the vehicle at most
    (gain T - 1) times the remaining error past it."""
    yaw_lead_s: float = Field(0.25, ge=0, le=1.0)
    """The same for the heading setpoint (PX4 reached 7 % of a 90 deg yaw step after 0.3 s)."""
    arrival_tolerance_m: float = Field(1.0, gt=0)
    """An action has arrived within this 3-D distance of its commanded position (by the estimate) ...
    PX4's own position controller holding one setpoint stays within 1.0 m of it 95 % of the time (median
    0.61 m, PX4 SITL/SIH): a tighter test waits on the estimator's wander, not on the vehicle. With it the
    actions on PX4 end 0.3-0.5 m from their commanded position (``aerobelief perf px4``)."""
    arrival_speed_m_s: float = Field(0.3, gt=0)
    """... while its position estimate moves slower than this over ``arrival_window_s`` ... The reported
    velocity is not used: after a move PX4's estimate reported 0.55 m/s for 2 s while its position
    estimate moved 0.07 m/s (PX4 SITL/SIH, EKF2). Holding still, PX4 drifts 0.09 m/s (median)."""
    arrival_window_s: float = Field(0.4, gt=0)
    """... (the window over which that speed is taken) ..."""
    arrival_yaw_tolerance_deg: float = Field(3.0, gt=0)
    """... within this of its commanded heading (PX4 holding: yaw error p95 1.0 deg; a 15 deg step
    overshoots by 4 deg and reaches 3 deg of its setpoint after 0.76 s) ..."""
    arrival_updates: int = Field(3, ge=1)
    """... for this many consecutive telemetry updates (60 ms at 50 Hz)."""
    settle_timeout_s: float = Field(4.0, gt=0)
    """Time after the profile's end for the arrival test to pass; past it the action ends ``inexact``
    with the pose it achieved, and the mission goes on from there."""
    distance_sensor_max_age_s: float = Field(0.5, gt=0)
    """A rangefinder reading older than this is ignored for the height above ground."""
    watchdog_timeout_s: float = Field(30.0, gt=0)
    """No fresh setpoint decision for this long while in offboard: command hold."""
    watchdog_period_s: float = Field(0.5, gt=0)
    crash_text_prefix: str = "CRASH"
    """STATUSTEXT prefix by which the autopilot reports a crash (the project's SITL uses it)."""
    status_text_timeout_s: float = Field(2.0, gt=0)
    """Bound on sending one STATUSTEXT to the ground station; on close, on sending what is still queued."""
    mavsdk_log_level: int = logging.WARNING
    """MAVSDK's own log lines go to Python logging (logger ``mavsdk``) from this level up."""


class VehicleError(RuntimeError):
    """A vehicle operation failed; the message says which and why."""


def route_mavsdk_logs(level: int = logging.INFO) -> None:
    """Send MAVSDK's C++ log lines to Python logging (logger ``mavsdk``) instead of stdout."""
    mavsdk_log = logging.getLogger("mavsdk")
    levels = {
        LogLevel.DEBUG: logging.DEBUG,
        LogLevel.INFO: logging.INFO,
        LogLevel.WARN: logging.WARNING,
        LogLevel.ERROR: logging.ERROR,
    }

    def handler(lvl: LogLevel, message: str, _file: str | None, _line: int) -> bool:
        py_level = levels.get(lvl, logging.INFO)
        if py_level >= level:
            mavsdk_log.log(py_level, "%s", message)
        return True

    log_subscribe(handler)


@dataclass(slots=True)
class _Telemetry:
    """The latest value of each watched stream (written by ``monitor()``)."""

    north_m: float = math.nan
    east_m: float = math.nan
    down_m: float = math.nan
    v_north_m_s: float = 0.0
    v_east_m_s: float = 0.0
    v_down_m_s: float = 0.0
    yaw_deg: float = math.nan
    attitude_timestamp_us: int = 0
    position_time_s: float = -math.inf
    distance_m: float = math.nan
    distance_max_m: float = math.nan
    distance_time_s: float = -math.inf
    armed: bool = False
    in_air: bool = False
    landed_state: LandedState = LandedState.UNKNOWN
    flight_mode: FlightMode = FlightMode.UNKNOWN
    health_ok: bool = False
    home: GeoPoint | None = None


def takeoff_complete(
    t: _Telemetry, altitude_m: float, seen_takeoff: bool, config: MavsdkVehicleConfig
) -> bool:
    """Whether a take-off to ``altitude_m`` is over: the autopilot is out of its TAKEOFF mode, and the
    vehicle reached the altitude (within the tolerance) or, after that TAKEOFF (``seen_takeoff``), holds
    still in the air near it.

    Never during TAKEOFF: PX4's commander switches a take-off that has just finished to Hold, over a
    mode request taken while it was still on (a CI run asked for offboard once past 9.8 m, got the
    acknowledgement, and stayed in Hold)."""
    if t.flight_mode == FlightMode.TAKEOFF:
        return False
    above_m = -t.down_m
    if above_m >= altitude_m - config.takeoff_altitude_tolerance_m:
        return True
    return (
        seen_takeoff
        and t.in_air
        and t.flight_mode == FlightMode.HOLD
        and abs(t.v_down_m_s) < config.takeoff_still_m_s
        and above_m >= altitude_m - config.takeoff_completion_margin_m
    )


class _Arrival:
    """The arrival test of one action: within the tolerances of its commanded pose and still (by how far
    the position estimate moved over ``arrival_window_s``) for ``arrival_updates`` updates in a row."""

    def __init__(self, config: MavsdkVehicleConfig) -> None:
        self.config = config
        self.track: deque[tuple[float, Pose]] = deque()
        self.settled = 0
        self.speed_m_s = math.inf

    def observe(self, now_s: float, here: Pose) -> None:
        """One telemetry update: keep the window's poses and the speed across it."""
        window_s = self.config.arrival_window_s
        self.track.append((now_s, here))
        while len(self.track) > 2 and self.track[1][0] <= now_s - window_s:
            self.track.popleft()
        then_s, then = self.track[0]
        span_s = now_s - then_s
        self.speed_m_s = (
            here.distance_to(then.north_m, then.east_m, then.down_m) / span_s
            if span_s >= 0.5 * window_s
            else math.inf
        )

    def test(self, error_m: float, yaw_error_deg: float) -> bool:
        """Whether the action has arrived, given the latest update's errors."""
        cfg = self.config
        close = error_m <= cfg.arrival_tolerance_m and yaw_error_deg <= cfg.arrival_yaw_tolerance_deg
        self.settled = self.settled + 1 if close and self.speed_m_s <= cfg.arrival_speed_m_s else 0
        return self.settled >= cfg.arrival_updates


class MavsdkVehicle:
    """A PX4 vehicle through MAVSDK, implementing ``companion.vehicle.base.Vehicle``.

    Attributes the supervisor reads: ``failsafe`` (set when the autopilot leaves offboard on its own;
    ``failsafe_mode`` says for which mode), ``crashed`` (a crash report arrived), ``watchdog_tripped``
    (the staleness watchdog commanded hold), ``flight_mode``.
    """

    def __init__(self, config: MavsdkVehicleConfig | None = None, steps: ActionSteps | None = None) -> None:
        self.config = config or MavsdkVehicleConfig()
        self.steps = steps or ActionSteps()
        self.failsafe = asyncio.Event()
        self.failsafe_mode: str | None = None
        self.crashed = asyncio.Event()
        self.crash_text: str | None = None
        self.watchdog_tripped = asyncio.Event()
        self.status_texts: list[str] = []
        self._t = _Telemetry()
        self._mavsdk: Mavsdk | None = None
        self._plugins: tuple[ActionAsync, TelemetryAsync, OffboardAsync, GeofenceAsync, ParamAsync] | None = (
            None
        )
        self._monitoring = False
        self._monitor_ready = asyncio.Event()
        self._position_event = asyncio.Event()
        self._update_event = asyncio.Event()
        self._expect_offboard = False
        self._nominal: Pose | None = None
        """The last action's target while the vehicle arrived at it: where the next action starts from."""
        self._seen_offboard = False
        self._executing = False
        self._last_decision_s = time.monotonic()
        self._server_utility: ServerUtilityAsync | None = None
        self._announcements: asyncio.Queue[tuple[StatusTextType, str]] = asyncio.Queue()
        self.announced: list[str] = []
        """STATUSTEXT lines sent to the ground station, in order."""
        self.limits: AutopilotLimits | None = None
        """The autopilot's motion limits (``read_limits()``; read at the first action otherwise)."""
        self.attitudes = AttitudeHistory()
        """Roll, pitch and yaw of the last seconds, stamped on arrival (cameras fixed to the airframe)."""

    # ------------------------------------------------------------------ plumbing

    async def _call(self, what: str, make: Callable[[], Awaitable[T]], timeout_s: float | None = None) -> T:
        limit = timeout_s if timeout_s is not None else self.config.command_timeout_s
        try:
            async with asyncio.timeout(limit):
                return await make()
        except TimeoutError:
            raise VehicleError(f"{what}: no answer within {limit:.1f} s") from None
        except MavsdkError as err:
            raise VehicleError(f"{what}: {err}") from err

    def _need(self) -> tuple[ActionAsync, TelemetryAsync, OffboardAsync, GeofenceAsync, ParamAsync]:
        if self._plugins is None:
            raise VehicleError("not connected: call connect() (or use session()) first")
        return self._plugins

    def _need_monitor(self) -> None:
        self._need()
        if not self._monitoring:
            raise VehicleError("telemetry is not watched: run monitor() (session() does) first")

    @property
    def flight_mode(self) -> str:
        return self._t.flight_mode.name

    @property
    def armed(self) -> bool:
        return self._t.armed

    @property
    def home(self) -> GeoPoint | None:
        return self._t.home

    # ------------------------------------------------------------------ connection

    async def connect(self, url: str | None = None, timeout_s: float | None = None) -> None:
        """Listen on ``url`` and wait for the first autopilot."""
        url = url or self.config.connection_url
        limit = timeout_s if timeout_s is not None else self.config.connect_timeout_s
        route_mavsdk_logs(self.config.mavsdk_log_level)
        self._mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        mav = self._mavsdk
        await self._call(f"add connection {url}", lambda: mav.add_any_connection(url))
        system = await self._call(
            "wait for an autopilot", lambda: mav.first_autopilot(timeout_s=limit), timeout_s=limit + 1.0
        )
        if system is None:
            await self.close()
            raise VehicleError(f"no autopilot heartbeat on {url} within {limit:.0f} s")
        self._plugins = (
            ActionAsync(system),
            TelemetryAsync(system),
            OffboardAsync(system),
            GeofenceAsync(system),
            ParamAsync(system),
        )
        self._server_utility = ServerUtilityAsync(system)
        log.info("connected to an autopilot on %s", url)

    async def close(self) -> None:
        """Drop the link (the autopilot's own failsafes take over if it was flying offboard)."""
        self._plugins = None
        self._server_utility = None
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None

    @contextlib.asynccontextmanager
    async def session(
        self, url: str | None = None, timeout_s: float | None = None
    ) -> AsyncIterator[MavsdkVehicle]:
        """Connect, watch telemetry for the body of the ``async with``, then close."""
        await self.connect(url, timeout_s)
        try:
            async with asyncio.TaskGroup() as tg:
                watcher = tg.create_task(self.monitor())
                try:
                    async with asyncio.timeout(self.config.command_timeout_s):
                        await self._monitor_ready.wait()
                    yield self
                finally:
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(self.config.status_text_timeout_s):
                            await self._announcements.join()
                    watcher.cancel()
        finally:
            await self.close()

    # ------------------------------------------------------------------ telemetry watchers

    async def monitor(self) -> None:
        """Watch every telemetry stream the vehicle needs (one coroutine each) and run the watchdog."""
        _, tel, _, _, _ = self._need()
        rate = self.config.telemetry_rate_hz
        for what, setter in (
            ("position rate", tel.set_rate_position_velocity_ned),
            ("attitude rate", tel.set_rate_attitude_euler),
        ):
            try:
                await self._call(what, functools.partial(setter, rate))
            except VehicleError as err:  # an autopilot may refuse rates; its defaults still work
                log.warning("%s", err)
        # Subscriptions do not replay the last value: seed from the getters first.
        self._on_flight_mode(await self._call("flight mode", tel.flight_mode))
        self._t.armed = bool(await self._call("armed", tel.armed))
        self._monitoring = True
        self._monitor_ready.set()
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._watch(tel.subscribe_position_velocity_ned(), self._on_position_velocity))
                tg.create_task(self._watch(tel.subscribe_attitude_euler(), self._on_attitude))
                tg.create_task(self._watch(tel.subscribe_flight_mode(), self._on_flight_mode))
                tg.create_task(self._watch(tel.subscribe_armed(), self._on_armed))
                tg.create_task(self._watch(tel.subscribe_in_air(), self._on_in_air))
                tg.create_task(self._watch(tel.subscribe_landed_state(), self._on_landed_state))
                tg.create_task(self._watch(tel.subscribe_health(), self._on_health))
                tg.create_task(self._watch(tel.subscribe_home(), self._on_home))
                tg.create_task(self._watch(tel.subscribe_distance_sensor(), self._on_distance))
                tg.create_task(self._watch(tel.subscribe_status_text(), self._on_status_text))
                tg.create_task(self._watchdog())
                tg.create_task(self._announcer())
        finally:
            self._monitoring = False
            self._monitor_ready.clear()

    async def _watch(self, stream: AsyncIterator[Any], handler: Callable[[Any], None]) -> None:
        async for value in stream:
            handler(value)
            event, self._update_event = self._update_event, asyncio.Event()
            event.set()

    async def _next_update(self) -> None:
        """Wait for the next telemetry update of any stream (or a short while, for predicates on time)."""
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(self.config.telemetry_timeout_s):
                await self._update_event.wait()

    def _on_position_velocity(self, pv: Any) -> None:
        t = self._t
        t.north_m, t.east_m, t.down_m = pv.position.north_m, pv.position.east_m, pv.position.down_m
        t.v_north_m_s, t.v_east_m_s, t.v_down_m_s = (
            pv.velocity.north_m_s,
            pv.velocity.east_m_s,
            pv.velocity.down_m_s,
        )
        t.position_time_s = time.monotonic()
        event, self._position_event = self._position_event, asyncio.Event()
        event.set()

    def _on_attitude(self, euler: Any) -> None:
        self._t.yaw_deg = wrap_deg(euler.yaw_deg)
        self._t.attitude_timestamp_us = int(euler.timestamp_us)
        self.attitudes.append(
            Attitude(time.time_ns() // 1000, euler.roll_deg, euler.pitch_deg, self._t.yaw_deg)
        )

    def _on_flight_mode(self, mode: FlightMode) -> None:
        previous, self._t.flight_mode = self._t.flight_mode, mode
        if mode == FlightMode.OFFBOARD:
            self._seen_offboard = True
        elif self._expect_offboard and self._seen_offboard and previous == FlightMode.OFFBOARD:
            # The autopilot left offboard without being asked: a failsafe (offboard loss, geofence, ...).
            self._expect_offboard = False
            self.failsafe_mode = mode.name
            log.warning("autopilot left offboard for %s (failsafe)", mode.name)
            self.failsafe.set()

    def _on_armed(self, armed: bool) -> None:
        self._t.armed = bool(armed)

    def _on_in_air(self, in_air: bool) -> None:
        self._t.in_air = bool(in_air)

    def _on_landed_state(self, state: LandedState) -> None:
        self._t.landed_state = state

    def _on_health(self, h: Any) -> None:
        self._t.health_ok = bool(
            h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok and h.is_armable
        )

    def _on_home(self, home: Any) -> None:
        self._t.home = GeoPoint(home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)

    def _on_distance(self, d: Any) -> None:
        t = self._t
        t.distance_m, t.distance_max_m, t.distance_time_s = (
            d.current_distance_m,
            d.maximum_distance_m,
            time.monotonic(),
        )

    def _on_status_text(self, text: Any) -> None:
        self.status_texts.append(text.text)
        if text.text.startswith(self.config.crash_text_prefix):
            self.crash_text = text.text
            log.error("autopilot reports: %s", text.text)
            self.crashed.set()

    async def _watchdog(self) -> None:
        """The app's own setpoint staleness watchdog: no fresh decision in time while offboard -> hold."""
        cfg = self.config
        while True:
            await asyncio.sleep(cfg.watchdog_period_s)
            stale_s = time.monotonic() - self._last_decision_s
            if self._expect_offboard and not self._executing and stale_s > cfg.watchdog_timeout_s:
                log.warning("no setpoint decision for %.1f s: holding", stale_s)
                self.watchdog_tripped.set()
                try:
                    await self.hold()
                except VehicleError as err:
                    log.error("watchdog hold failed: %s", err)

    def announce(self, text: str, severity: StatusTextType = StatusTextType.INFO) -> None:
        """Queue a STATUSTEXT from this onboard computer for the ground station (QGroundControl shows it;
        PX4 forwards it from the offboard link to its ground-station link). Never blocks."""
        self._announcements.put_nowait((severity, text[:50]))  # MAVLink STATUSTEXT carries 50 characters

    async def _announcer(self) -> None:
        while True:
            severity, text = await self._announcements.get()
            try:
                if self._server_utility is not None:
                    send = functools.partial(self._server_utility.send_status_text, severity, text)
                    await self._call("status text", send, self.config.status_text_timeout_s)
                    self.announced.append(text)
            except VehicleError as err:
                log.warning("%s", err)
            finally:
                self._announcements.task_done()

    def note_decision(self) -> None:
        """Tell the staleness watchdog that the decision loop is alive (``execute`` does this itself)."""
        self._last_decision_s = time.monotonic()

    async def _next_position(self) -> bool:
        """Wait for the next position update; False when none comes within the telemetry timeout."""
        try:
            async with asyncio.timeout(self.config.telemetry_timeout_s):
                await self._position_event.wait()
        except TimeoutError:
            return False
        return True

    # ------------------------------------------------------------------ state

    def pose(self) -> Pose:
        """The latest telemetry pose (local NED at home, heading in degrees)."""
        t = self._t
        if math.isnan(t.north_m) or math.isnan(t.yaw_deg):
            raise VehicleError("no position/attitude telemetry yet")
        return Pose(t.north_m, t.east_m, t.down_m, t.yaw_deg)

    @property
    def collided(self) -> bool:
        return self.crashed.is_set()

    def attitude_at(self, timestamp_us: int) -> Attitude | None:
        """The airframe's attitude at a wall-clock time (µs) of the last seconds; None when unknown."""
        return self.attitudes.at(timestamp_us)

    def rangefinder_m(self) -> float | None:
        """The downward rangefinder's distance (DISTANCE_SENSOR) when fresh and within its range."""
        t = self._t
        fresh = time.monotonic() - t.distance_time_s <= self.config.distance_sensor_max_age_s
        in_range = fresh and math.isfinite(t.distance_m) and t.distance_m < t.distance_max_m
        return float(t.distance_m) if in_range else None

    async def state(self) -> VehicleState:
        """Pose from telemetry; ``timestamp_us`` is the autopilot's clock (time since boot) of the attitude;
        height above ground from a fresh downward rangefinder, else the height above home."""
        self._need_monitor()
        t = self._t
        rangefinder_m = self.rangefinder_m()
        return VehicleState(
            pose=self.pose(),
            timestamp_us=t.attitude_timestamp_us,
            altitude_agl_m=-t.down_m if rangefinder_m is None else rangefinder_m,
            armed=t.armed,
            flight_mode=t.flight_mode.name,
            collided=self.collided,
        )

    async def wait_ready(self, timeout_s: float | None = None) -> None:
        """Health (position, home, armable), home and a position fix, or VehicleError."""
        self._need_monitor()
        limit = timeout_s if timeout_s is not None else self.config.ready_timeout_s
        t = self._t
        try:
            async with asyncio.timeout(limit):
                while not (
                    t.health_ok
                    and t.home is not None
                    and math.isfinite(t.north_m)
                    and math.isfinite(t.yaw_deg)
                ):
                    await self._next_update()
        except TimeoutError:
            raise VehicleError(
                f"vehicle not ready within {limit:.0f} s (health ok {t.health_ok}, "
                f"home {t.home is not None}, position {math.isfinite(t.north_m)})"
            ) from None

    async def wait_for(self, what: str, predicate: Callable[[], bool], timeout_s: float) -> None:
        """Wait (on telemetry updates) until ``predicate()``; VehicleError on timeout or crash."""
        try:
            async with asyncio.timeout(timeout_s):
                while not predicate():
                    if self.crashed.is_set():
                        raise VehicleError(f"{what}: {self.crash_text}")
                    await self._next_update()
        except TimeoutError:
            t = self._t
            raise VehicleError(
                f"{what}: not within {timeout_s:.0f} s (mode {self.flight_mode}, "
                f"{-t.down_m:.2f} m above the origin, in air {t.in_air})"
            ) from None

    # ------------------------------------------------------------------ parameters and geofence

    async def set_parameter(self, name: str, value: int | float) -> None:
        """Write an autopilot parameter (an int value writes an INT32 parameter)."""
        _, _, _, _, param = self._need()
        if isinstance(value, int):
            await self._call(f"set {name}", lambda: param.set_param_int(name, value))
        else:
            await self._call(f"set {name}", lambda: param.set_param_float(name, value))

    async def get_parameter(self, name: str, integer: bool = False) -> int | float:
        _, _, _, _, param = self._need()
        if integer:
            return int(await self._call(f"get {name}", lambda: param.get_param_int(name)))
        return float(await self._call(f"get {name}", lambda: param.get_param_float(name)))

    async def upload_geofence(
        self, vertices_ne: list[tuple[float, float]], home: GeoPoint | None = None
    ) -> None:
        """Upload one inclusion polygon given in local (north_m, east_m) around ``home`` (default: the
        vehicle's home position)."""
        _, _, _, geofence, _ = self._need()
        origin = home or self._t.home
        if origin is None:
            raise VehicleError("upload geofence: no home position yet (call wait_ready first)")
        if len(vertices_ne) < 3:
            raise VehicleError(f"upload geofence: a polygon needs 3 or more vertices, got {len(vertices_ne)}")
        points = [Point(*local_ne_to_global(origin, n, e)) for n, e in vertices_ne]
        data = GeofenceData(polygons=[Polygon(points, FenceType.INCLUSION)])
        await self._call("upload geofence", lambda: geofence.upload_geofence(data))

    # ------------------------------------------------------------------ flight

    async def arm_and_takeoff(self, altitude_m: float) -> None:
        """Arm and climb to ``altitude_m`` above home; on failure disarm (if on the ground) and raise."""
        self._need_monitor()
        action, *_ = self._need()
        cfg = self.config
        seen_takeoff = False

        def done() -> bool:
            nonlocal seen_takeoff
            seen_takeoff = seen_takeoff or self._t.flight_mode == FlightMode.TAKEOFF
            return takeoff_complete(self._t, altitude_m, seen_takeoff, cfg)

        try:
            await self._call("set take-off altitude", lambda: action.set_takeoff_altitude(altitude_m))
            await self._call("arm", action.arm)
            await self._call("take off", action.takeoff)
            await self.wait_for("take-off", done, cfg.takeoff_timeout_s)
        except VehicleError:
            if not self._t.in_air:
                with contextlib.suppress(VehicleError):
                    await self._call("disarm", action.disarm)
            raise

    async def _send_velocity(self, v_north: float, v_east: float, v_down: float, yaw_deg: float) -> None:
        _, _, offboard, _, _ = self._need()
        setpoint = VelocityNedYaw(v_north, v_east, v_down, yaw_deg)
        await self._call("velocity setpoint", lambda: offboard.set_velocity_ned(setpoint))

    async def _send_reference(
        self, position_ned: list[float], velocity_ned: list[float], yaw_deg: float
    ) -> None:
        """One position setpoint with a velocity feed-forward (PX4 adds its position loop's output to it)."""
        _, _, offboard, _, _ = self._need()
        position = PositionNedYaw(*position_ned, yaw_deg)
        velocity = VelocityNedYaw(*velocity_ned, yaw_deg)
        await self._call("reference setpoint", lambda: offboard.set_position_velocity_ned(position, velocity))

    async def _hold_position(self, pose: Pose) -> None:
        """Between actions, hold ``pose`` with one offboard position setpoint: on a zero velocity setpoint
        PX4 drifts with its velocity estimate's bias (1.9 m in 15 s, measured), and a slow decision or a
        stalled planner must leave the vehicle where it is."""
        _, _, offboard, _, _ = self._need()
        setpoint = PositionNedYaw(pose.north_m, pose.east_m, pose.down_m, pose.yaw_deg)
        await self._call("position setpoint", lambda: offboard.set_position_ned(setpoint))

    async def start_offboard(self) -> None:
        """Initial setpoint (stay, keep heading), then offboard; on failure disarm on the ground or hold in
        the air, and raise. Clears a previous failsafe or watchdog trip."""
        self._need_monitor()
        action, _, offboard, _, _ = self._need()
        pose = self.pose()
        try:
            await self._send_velocity(0.0, 0.0, 0.0, pose.yaw_deg)
            await self._call("start offboard", offboard.start)
            await self.wait_for(
                "offboard",
                lambda: self._t.flight_mode == FlightMode.OFFBOARD,
                self.config.mode_change_timeout_s,
            )
        except VehicleError:
            with contextlib.suppress(VehicleError):
                if self._t.in_air:
                    await self._call("hold", action.hold)
                else:
                    await self._call("disarm", action.disarm)
            raise
        self._seen_offboard = True
        self._expect_offboard = True
        self._nominal = None
        self.failsafe.clear()
        self.failsafe_mode = None
        self.watchdog_tripped.clear()
        self.note_decision()

    async def hold(self) -> None:
        """Leave offboard for the autopilot's Hold mode (the next ``execute`` re-enters offboard)."""
        action, *_ = self._need()
        self._expect_offboard = False
        await self._call("hold", action.hold)

    async def land(self) -> None:
        """Land where we are and wait until on the ground."""
        action, *_ = self._need()
        self._expect_offboard = False
        await self._call("land", action.land)
        if self._monitoring:
            await self.wait_for(
                "landing", lambda: self._t.landed_state == LandedState.ON_GROUND, self.config.land_timeout_s
            )

    async def return_to_launch(self) -> None:
        action, *_ = self._need()
        self._expect_offboard = False
        await self._call("return to launch", action.return_to_launch)

    async def read_limits(self) -> AutopilotLimits:
        """The autopilot's motion limits from its MPC_* parameters (PX4's default for any it lacks)."""
        params: dict[str, float] = {}
        for name in PX4_LIMIT_DEFAULTS:
            try:
                params[name] = float(await self.get_parameter(name))
            except VehicleError as err:
                log.info("%s; using PX4's default %s", err, PX4_LIMIT_DEFAULTS[name])
        self.limits = AutopilotLimits.from_params(params)
        return self.limits

    def _autopilot_time_s(self) -> float:
        """The autopilot's clock (its attitude timestamps), or ours before the first one."""
        stamp_us = self._t.attitude_timestamp_us
        return stamp_us / 1e6 if stamp_us > 0 else time.monotonic()

    async def _fly_to(self, target: Pose) -> tuple[bool, str]:
        """Fly a motion profile to ``target``, then settle; (completed, note), the note starting
        ``inexact:`` when it did not settle in time. Times run on the autopilot's clock, so a SITL
        autopilot faster than real time flies the same profile.

        Each setpoint is the profile's point with its velocity as feed-forward (``velocity_lead_s``
        ahead), so that the autopilot closes the position loop itself, on its own estimate at its own
        rate. Closed here instead, on telemetry that lags when the companion is loaded, the loop
        oscillated and overshot a cleared 5 m forward into a wall (SITL at 3x beside a browser and a
        broker); a stalled companion left flying on its last velocity. The feed-forward is bounded so
        that a reference that stops updating settles within the arrival tolerance past the commanded
        end (``AutopilotLimits.gain_along_1_s``). Settling after the profile flies small velocity
        setpoints towards the target (``position_gain_1_s``)."""
        cfg = self.config
        limits = (self.limits or await self.read_limits()).scaled(
            cfg.profile_fraction, cfg.max_horizontal_speed_m_s
        )
        start = self.pose()
        delta = (target.north_m - start.north_m, target.east_m - start.east_m, target.down_m - start.down_m)
        length = math.sqrt(sum(x * x for x in delta))
        moves = length > 1e-6
        unit = (delta[0] / length, delta[1] / length, delta[2] / length) if moves else (0.0, 0.0, 0.0)
        path, turn = limits.plan(*delta, wrap_deg(target.yaw_deg - start.yaw_deg))
        duration_s = max(path.duration_s, turn.duration_s)
        gain_1_s = limits.gain_along_1_s(unit) if moves else 0.0
        k = cfg.position_gain_1_s
        start_ned = (start.north_m, start.east_m, start.down_m)
        target_ned = (target.north_m, target.east_m, target.down_m)
        t0 = self._autopilot_time_s()
        arrival = _Arrival(cfg)
        while True:
            if self.crashed.is_set():
                return False, f"crash: {self.crash_text}"
            if self.failsafe.is_set():
                return False, f"failsafe: autopilot switched to {self.failsafe_mode}"
            now_s = self._autopilot_time_s()
            elapsed_s = now_s - t0
            here = self.pose()
            arrival.observe(now_s, here)
            if elapsed_s >= duration_s:
                error_m = here.distance_to(target.north_m, target.east_m, target.down_m)
                yaw_error_deg = abs(wrap_deg(target.yaw_deg - here.yaw_deg))
                arrived = arrival.test(error_m, yaw_error_deg)
                if arrived or elapsed_s > duration_s + cfg.settle_timeout_s:
                    # Arrived: hold the target itself and start the next action from it, so the
                    # estimate's noise (up to the arrival tolerance each time) does not add up into a
                    # walk over many actions (1.5 m in 4 turns in place, measured, into a wall).
                    self._nominal = target if arrived else None
                    await self._hold_position(target if arrived else here)
                    if arrived:
                        return True, ""
                    return True, (
                        f"{INEXACT}: {error_m:.2f} m, {yaw_error_deg:.1f} deg from the commanded pose and "
                        f"{arrival.speed_m_s:.2f} m/s after {elapsed_s:.1f} s (profile {duration_s:.1f} s)"
                    )
            yaw_sp = wrap_deg(start.yaw_deg + turn.at(elapsed_s + cfg.yaw_lead_s)[0])
            here_ned = (here.north_m, here.east_m, here.down_m)
            if elapsed_s < path.duration_s:
                along_m, feed_m_s = path.at(elapsed_s + cfg.velocity_lead_s)
                # A frozen setpoint settles feed / gain beyond its point: at most the arrival
                # tolerance past the end, which a flight's collision check already allows for
                # (``ExecutionConfig.position_uncertainty_m``, raised to it by ``sim.sitl``).
                feed_m_s = min(feed_m_s, gain_1_s * (length + cfg.arrival_tolerance_m - along_m))
                reference = [s0 + u * along_m for u, s0 in zip(unit, start_ned, strict=True)]
                await self._send_reference(reference, [u * feed_m_s for u in unit], yaw_sp)
            else:
                v = [k * (t - h) for t, h in zip(target_ned, here_ned, strict=True)]
                v_h = math.hypot(v[0], v[1])
                if v_h > limits.horizontal.speed:
                    v[0], v[1] = v[0] / v_h * limits.horizontal.speed, v[1] / v_h * limits.horizontal.speed
                v[2] = min(max(v[2], -limits.up.speed), limits.down.speed)
                await self._send_velocity(v[0], v[1], v[2], yaw_sp)
            if not await self._next_position():
                return False, f"no telemetry for {cfg.telemetry_timeout_s:.1f} s"

    def _start_pose(self) -> Pose:
        """Where an action starts from: the last action's target while the vehicle is within the arrival
        tolerances of it, else the pose estimate now (after an inexact action, a failsafe, a hold)."""
        here, nominal = self.pose(), self._nominal
        cfg = self.config
        if (
            nominal is not None
            and here.distance_to(nominal.north_m, nominal.east_m, nominal.down_m) <= cfg.arrival_tolerance_m
            and abs(wrap_deg(nominal.yaw_deg - here.yaw_deg)) <= cfg.arrival_yaw_tolerance_deg
        ):
            return nominal
        return here

    async def _fly_watched(self, target: Pose) -> tuple[bool, str]:
        """``_fly_to`` with the staleness watchdog told that a setpoint loop is running."""
        self._executing = True
        self._nominal = None  # set again only when this motion arrives
        try:
            return await self._fly_to(target)
        finally:
            self._executing = False
            self.note_decision()

    async def execute(self, action: Action) -> ActionResult:
        """Fly one discrete action and report commanded against achieved.

        Re-enters offboard after our own hold (watchdog); after an autopilot failsafe or a crash it does
        not fly and reports ``completed=False`` (the supervisor decides: ``start_offboard()`` resumes).
        """
        self._need_monitor()
        self.note_decision()
        started = time.monotonic()
        start = self._start_pose()
        target = commanded_pose(start, action, self.steps)

        def result(completed: bool, note: str) -> ActionResult:
            achieved = self.pose()
            return ActionResult(
                action, target, achieved, time.monotonic() - started, self.collided, completed, note
            )

        if self.crashed.is_set():
            return result(False, f"crash: {self.crash_text}")
        if self.failsafe.is_set():
            return result(False, f"failsafe: autopilot switched to {self.failsafe_mode}")
        if not self._t.armed:
            return result(False, "not armed")
        if not self._expect_offboard:
            await self.start_offboard()
        if action is Action.STOP:
            await self._send_velocity(0.0, 0.0, 0.0, start.yaw_deg)
            return result(True, "")
        return result(*await self._fly_watched(target))

    async def turn_to(self, yaw_deg: float) -> Pose:
        """Turn on the spot to heading ``yaw_deg`` (offboard, entered if needed); the pose reached (a turn
        that misses by a few degrees is logged, not an error), or VehicleError on a crash or failsafe."""
        self._need_monitor()
        self.note_decision()
        if not self._expect_offboard:
            await self.start_offboard()
        here = self._start_pose()
        completed, note = await self._fly_watched(
            Pose(here.north_m, here.east_m, here.down_m, wrap_deg(yaw_deg))
        )
        if not completed:
            raise VehicleError(f"turn to {yaw_deg:.1f} deg: {note}")
        if note:
            log.warning("turn to %.1f deg: %s", yaw_deg, note)
        return self.pose()
