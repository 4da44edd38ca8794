"""Flight modes, arming, landing detection, failsafes and the geofence around the cascade: the vehicle
logic of the simulated autopilot, free of MAVLink (the server translates messages into these calls).

It flies on the state estimate (``state``: the truth plus ``EstimatorModel``'s errors, as PX4 flies on
EKF2), so a held setpoint is held by the estimate and the vehicle (``truth``) wanders by its error;
crashes and ground contact come from the physics. Auto modes shape their setpoints with PX4's limits
(MPC_ACC_HOR, MPC_JERK_AUTO, MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX, MPC_YAWRAUTO_MAX, MPC_YAWRAUTO_ACC);
offboard setpoints are shaped horizontally only (MPC_ACC_HOR, MPC_JERK_MAX): see
``sim.autopilot.responses`` for why and for the comparison with PX4.

Its timers (auto-disarm) run on simulated time; protocol timers (offboard loss) belong to the server,
which keeps them on wall time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, StrEnum

from pymavlink.dialects.v20 import common as mavlink

from companion.vehicle.mavsdk_vehicle import GeoPoint
from sim.autopilot.config import ControllerConfig, EstimatorConfig, WindConfig
from sim.autopilot.control import Cascade, Setpoint
from sim.autopilot.estimator import EstimatorModel
from sim.autopilot.geofence import Geofence
from sim.autopilot.params import ParamStore
from sim.autopilot.shaping import UNSHAPED, HeadingShaper, ShapeLimits, TrajectoryShaper, stopping_distance
from sim.autopilot.wind import WindModel
from sim.fdm.jsbsim_fdm import CrashReport, FdmState, JsbsimQuad

NAN = math.nan


class FlightMode(StrEnum):
    HOLD = "HOLD"
    TAKEOFF = "TAKEOFF"
    LAND = "LAND"
    RETURN_TO_LAUNCH = "RETURN_TO_LAUNCH"
    OFFBOARD = "OFFBOARD"


PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_MODES: dict[FlightMode, tuple[int, int]] = {
    FlightMode.HOLD: (PX4_MAIN_AUTO, 3),
    FlightMode.TAKEOFF: (PX4_MAIN_AUTO, 2),
    FlightMode.RETURN_TO_LAUNCH: (PX4_MAIN_AUTO, 5),
    FlightMode.LAND: (PX4_MAIN_AUTO, 6),
    FlightMode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
}
"""(main mode, sub mode) of PX4's custom_mode = main << 16 | sub << 24."""


def px4_custom_mode(mode: FlightMode) -> int:
    main, sub = PX4_MODES[mode]
    return (main << 16) | (sub << 24)


def mode_from_px4(main: int, sub: int) -> FlightMode | None:
    for mode, (m, s) in PX4_MODES.items():
        if m == main and (s == sub or main == PX4_MAIN_OFFBOARD):
            return mode
    return None


OFFBOARD_LOSS_ACTIONS: dict[int, FlightMode] = {
    0: FlightMode.HOLD,  # position mode: no RC here, so hold
    1: FlightMode.HOLD,  # altitude mode
    2: FlightMode.HOLD,  # manual
    3: FlightMode.RETURN_TO_LAUNCH,
    4: FlightMode.LAND,
    5: FlightMode.HOLD,
    6: FlightMode.LAND,  # terminate is not simulated
    7: FlightMode.LAND,  # disarm in the air would drop the vehicle; land, then auto-disarm
}
"""COM_OBL_RC_ACT value -> mode."""

GEOFENCE_ACTIONS: dict[int, FlightMode | None] = {
    0: None,
    1: None,
    2: FlightMode.HOLD,
    3: FlightMode.RETURN_TO_LAUNCH,
    4: FlightMode.LAND,  # terminate is not simulated
    5: FlightMode.LAND,
}
"""GF_ACTION value -> mode (None: at most a warning)."""


_MODE_WORDS = {
    FlightMode.HOLD: "hold",
    FlightMode.TAKEOFF: "takeoff",
    FlightMode.LAND: "land",
    FlightMode.RETURN_TO_LAUNCH: "return",
    FlightMode.OFFBOARD: "offboard",
}


class RtlPhase(IntEnum):
    CLIMB = 0
    RETURN = 1
    LAND = 2


@dataclass(frozen=True, slots=True)
class FlightEvent:
    """Something worth a STATUSTEXT: ``severity`` is a MAV_SEVERITY."""

    severity: int
    text: str


class FlightCore:
    """One vehicle: FDM + estimate + cascade + modes. ``step()`` advances one physics step."""

    def __init__(
        self,
        fdm: JsbsimQuad,
        params: ParamStore,
        controller: ControllerConfig,
        home: GeoPoint,
        crash_text_prefix: str = "CRASH",
        *,
        estimator: EstimatorConfig | None = None,
        wind: WindConfig | None = None,
    ) -> None:
        self.fdm = fdm
        self.params = params
        self.config = controller
        self.home = home
        self.crash_text_prefix = crash_text_prefix
        self.cascade = Cascade(fdm.rotor_map, params, controller, fdm.dt_s)
        self.trajectory = TrajectoryShaper(fdm.dt_s)
        self.heading = HeadingShaper(fdm.dt_s)
        self._load_limits()
        params.on_change(lambda _name: self._load_limits())
        self.estimator = EstimatorModel(estimator or EstimatorConfig(), fdm.dt_s)
        self.wind = WindModel(wind or WindConfig(), fdm.dt_s)
        if self.wind.active:
            fdm.set_wind_ned(*self.wind.wind_ned)
        self.geofence = Geofence(home)
        self.truth: FdmState = fdm.state()
        """The physics (for collisions, crashes and tests); nothing the vehicle reports."""
        self.state: FdmState = self.estimator.estimate(self.truth)
        """What the autopilot believes and reports: the estimate."""
        self.mode = FlightMode.HOLD
        self.armed = False
        self.landed = True
        self.has_flown = False
        self.crash: CrashReport | None = None
        self.armed_time_s = 0.0
        self.events: list[FlightEvent] = []
        self.changed = False
        """Mode or arming changed since the server last looked (it sends an extra heartbeat)."""
        self._landed_timer_s = self.config.landed_time_s
        self._disarm_timer_s = 0.0
        self._fence_breached = False
        self._target = (0.0, 0.0, 0.0)
        self._target_yaw = NAN
        self._land_ne = (0.0, 0.0)
        self._rtl_phase = RtlPhase.CLIMB
        self._rtl_alt_m = 0.0
        self._offboard_sp = Setpoint()

    # ------------------------------------------------------------------ events and state

    def _event(self, severity: int, text: str) -> None:
        self.events.append(FlightEvent(severity, text))

    def _set_mode(self, mode: FlightMode) -> None:
        if mode != self.mode:
            if self.mode == FlightMode.OFFBOARD:  # offboard turns unshaped: the heading starts afresh
                self.heading.reset(self.state.yaw_rad, self.state.yaw_rate_rad_s)
            self.mode = mode
            self.changed = True

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE of EXTENDED_SYS_STATE."""
        if self.landed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.mode == FlightMode.TAKEOFF:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.mode == FlightMode.LAND or (
            self.mode == FlightMode.RETURN_TO_LAUNCH and self._rtl_phase == RtlPhase.LAND
        ):
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    @property
    def armable(self) -> bool:
        return self.crash is None

    # -------------------------------------------------- commands (return None = accepted, else the reason)

    def arm(self) -> str | None:
        if self.armed:
            return None
        if self.crash is not None:
            return "vehicle crashed"
        if not self.landed:
            return "not landed"
        s = self.state
        self.armed = True
        self.changed = True
        self.has_flown = False
        self._disarm_timer_s = 0.0
        self.cascade.reset(s.yaw_rad)
        self._hold_at(s.north_m, s.east_m, s.down_m, s.yaw_rad)
        self._event(mavlink.MAV_SEVERITY_INFO, "Armed")
        return None

    def disarm(self, force: bool = False, reason: str = "") -> str | None:
        if not self.armed:
            return None
        if not (self.landed or force):
            return "in the air (use force)"
        self.armed = False
        self.changed = True
        if self.mode in (FlightMode.LAND, FlightMode.RETURN_TO_LAUNCH, FlightMode.TAKEOFF):
            self._set_mode(FlightMode.HOLD)
        self._event(mavlink.MAV_SEVERITY_INFO, f"Disarmed{': ' + reason if reason else ''}")
        return None

    def takeoff(self, altitude_above_home_m: float) -> str | None:
        if not self.armed:
            return "not armed"
        if not math.isfinite(altitude_above_home_m) or altitude_above_home_m <= 0:
            return "invalid take-off altitude"
        s = self.state
        self._target = (s.north_m, s.east_m, -altitude_above_home_m)
        self._target_yaw = s.yaw_rad
        self._set_mode(FlightMode.TAKEOFF)
        return None

    def land(self) -> str | None:
        s = self.state
        self._land_ne = (s.north_m, s.east_m)
        self._target_yaw = s.yaw_rad
        self._set_mode(FlightMode.LAND)
        return None

    def return_to_launch(self) -> str | None:
        s = self.state
        self._rtl_phase = RtlPhase.CLIMB
        self._rtl_alt_m = max(self.params.get_float("RTL_RETURN_ALT"), -s.down_m)
        self._target = (s.north_m, s.east_m, -self._rtl_alt_m)
        self._target_yaw = s.yaw_rad
        self._set_mode(FlightMode.RETURN_TO_LAUNCH)
        return None

    def hold(
        self, north_m: float = NAN, east_m: float = NAN, down_m: float = NAN, yaw_rad: float = NAN
    ) -> str | None:
        """Hold at the given point (DO_REPOSITION), else where the vehicle can stop (PX4's braking stop
        of Hold); NaN components keep the current value."""
        s = self.state
        if not (math.isfinite(north_m) and math.isfinite(east_m)):
            north_m, east_m = self._stopping_point(s)
        self._hold_at(
            north_m,
            east_m,
            down_m if math.isfinite(down_m) else s.down_m,
            yaw_rad if math.isfinite(yaw_rad) else s.yaw_rad,
        )
        self._set_mode(FlightMode.HOLD)
        return None

    def start_offboard(self) -> str | None:
        """Enter offboard; the server has checked that setpoints are streaming."""
        self._set_mode(FlightMode.OFFBOARD)
        return None

    def set_mode(self, mode: FlightMode) -> str | None:
        if mode == self.mode:
            return None
        if mode == FlightMode.TAKEOFF:
            return self.takeoff(self.params.get_float("MIS_TAKEOFF_ALT"))
        if mode == FlightMode.LAND:
            return self.land()
        if mode == FlightMode.RETURN_TO_LAUNCH:
            return self.return_to_launch()
        if mode == FlightMode.OFFBOARD:
            return self.start_offboard()
        return self.hold()

    def set_offboard_setpoint(self, sp: Setpoint) -> None:
        """The latest offboard setpoint, already in local NED (the server converts frames)."""
        self._offboard_sp = sp

    def failsafe(self, mode: FlightMode, reason: str) -> None:
        """Leave the current mode for ``mode`` because of ``reason`` (a STATUSTEXT tells why)."""
        if self.landed and mode != FlightMode.HOLD:
            mode = FlightMode.HOLD
        self._event(mavlink.MAV_SEVERITY_CRITICAL, f"Failsafe {_MODE_WORDS[mode]}: {reason}")
        self.set_mode(mode)

    def offboard_lost(self) -> None:
        """Called by the server when offboard setpoints stop for COM_OF_LOSS_T."""
        if self.mode == FlightMode.OFFBOARD:
            action = OFFBOARD_LOSS_ACTIONS.get(self.params.get_int("COM_OBL_RC_ACT"), FlightMode.HOLD)
            self.failsafe(action, "offboard lost")

    def _stopping_point(self, s: FdmState) -> tuple[float, float]:
        """Where a horizontal stop from ``s`` within the auto-mode limits ends."""
        speed = math.hypot(s.v_north_m_s, s.v_east_m_s)
        if speed == 0.0:
            return s.north_m, s.east_m
        limits = self._auto_limits
        k = stopping_distance(speed, 0.0, limits.horizontal_acc, limits.horizontal_jerk) / speed
        return s.north_m + s.v_north_m_s * k, s.east_m + s.v_east_m_s * k

    def _hold_at(self, north_m: float, east_m: float, down_m: float, yaw_rad: float) -> None:
        self._target = (north_m, east_m, down_m)
        self._target_yaw = yaw_rad

    # ------------------------------------------------------------------ the step

    def _mode_setpoint(self, s: FdmState) -> Setpoint:
        p = self.params
        n, e, d = self._target
        if self.mode == FlightMode.OFFBOARD:
            return self._offboard_sp
        if self.mode == FlightMode.TAKEOFF:
            if abs(s.down_m - d) < p.get_float("NAV_MC_ALT_RAD"):
                self._event(mavlink.MAV_SEVERITY_INFO, "Takeoff complete")
                self._set_mode(FlightMode.HOLD)
            return self._auto_heading(Setpoint(n, e, d, max_climb_speed_m_s=p.get_float("MPC_TKO_SPEED")))
        if self.mode == FlightMode.LAND:
            return self._land_setpoint()
        if self.mode == FlightMode.RETURN_TO_LAUNCH:
            return self._rtl_setpoint(s)
        return self._auto_heading(Setpoint(n, e, d, max_horizontal_speed_m_s=p.get_float("MPC_XY_CRUISE")))

    def _auto_heading(self, sp: Setpoint) -> Setpoint:
        """``sp`` with the mode's heading, shaped by MPC_YAWRAUTO_MAX and MPC_YAWRAUTO_ACC."""
        sp.yaw_rad, sp.yaw_rate_rad_s = self.heading.update(self._target_yaw, *self._yaw_limits)
        return sp

    def _land_setpoint(self) -> Setpoint:
        n, e = self._land_ne
        return self._auto_heading(Setpoint(n, e, v_down_m_s=self.params.get_float("MPC_LAND_SPEED")))

    def _rtl_setpoint(self, s: FdmState) -> Setpoint:
        p = self.params
        cruise = p.get_float("MPC_XY_CRUISE")
        if self._rtl_phase == RtlPhase.CLIMB:
            if abs(-s.down_m - self._rtl_alt_m) < p.get_float("NAV_MC_ALT_RAD"):
                self._rtl_phase = RtlPhase.RETURN
            n, e, _ = self._target
            return self._auto_heading(Setpoint(n, e, -self._rtl_alt_m))
        if self._rtl_phase == RtlPhase.RETURN:
            if (
                math.hypot(s.north_m, s.east_m) < p.get_float("NAV_ACC_RAD")
                and math.hypot(s.v_north_m_s, s.v_east_m_s) < self.config.rtl_arrival_speed_m_s
            ):
                self._rtl_phase = RtlPhase.LAND
                self._land_ne = (0.0, 0.0)
            return self._auto_heading(Setpoint(0.0, 0.0, -self._rtl_alt_m, max_horizontal_speed_m_s=cruise))
        return self._land_setpoint()

    def _idle(self, s: FdmState, thrust_fraction: float) -> list[float]:
        self.trajectory.reset(s)
        self.heading.reset(s.yaw_rad, 0.0)
        return self.cascade.idle(s, thrust_fraction)

    def _load_limits(self) -> None:
        """Refresh the shaping limits from the parameters (on every PARAM_SET)."""
        p = self.params
        acc, jerk = p.get_float("MPC_ACC_HOR"), p.get_float("MPC_JERK_AUTO")
        self._auto_limits = ShapeLimits(
            acc, jerk, p.get_float("MPC_ACC_UP_MAX"), p.get_float("MPC_ACC_DOWN_MAX"), jerk
        )
        # PX4 passes offboard setpoints to its controller unshaped; on SIH its measured response still
        # rises at about MPC_ACC_HOR (drag against MPC_XY_VEL_P_ACC 1.8) and climbs unlimited. Our
        # airframe has a twentieth of that drag, so the horizontal rise is shaped to match.
        self._offboard_limits = UNSHAPED._replace(
            horizontal_acc=acc, horizontal_jerk=p.get_float("MPC_JERK_MAX")
        )
        self._yaw_limits = (
            math.radians(p.get_float("MPC_YAWRAUTO_MAX")),
            math.radians(p.get_float("MPC_YAWRAUTO_ACC")),
        )

    def _shape(self, s: FdmState, sp: Setpoint) -> Setpoint:
        """``sp`` as a trajectory within the mode's acceleration and jerk limits."""
        limits = self._offboard_limits if self.mode == FlightMode.OFFBOARD else self._auto_limits
        return self.trajectory.update(s, sp, limits, self.cascade.speed_limits(sp))

    def step(self) -> FdmState:
        """One physics step; returns the new estimate (``truth`` holds the physics)."""
        s = self.state
        cfg = self.config
        if self.wind.active and (wind := self.wind.update()) is not None:
            self.fdm.set_wind_ned(*wind)
        if not self.armed:
            commands = self._idle(s, 0.0)
        else:
            sp = self._mode_setpoint(s)
            if self.landed and self.cascade.velocity_target(s, sp)[2] >= -cfg.takeoff_trigger_m_s:
                commands = self._idle(s, cfg.idle_thrust_fraction)
            else:
                commands = self.cascade.update(s, self._shape(s, sp), None, self.trajectory.acceleration)
        self.fdm.set_commands(commands)
        truth = self.truth = self.fdm.step()
        s = self.state = self.estimator.estimate(truth)
        self._after_step(s, truth)
        return s

    def _after_step(self, s: FdmState, truth: FdmState) -> None:
        dt, cfg, p = self.fdm.dt_s, self.config, self.params
        # Ground contact is physics (skid load); the estimate's vertical speed is not needed for it.
        if truth.on_ground and abs(truth.v_down_m_s) < cfg.landed_max_speed_m_s:
            self._landed_timer_s += dt
        else:
            self._landed_timer_s = 0.0
        was_landed = self.landed
        self.landed = self._landed_timer_s >= cfg.landed_time_s
        if self.armed:
            self.armed_time_s += dt
            if not self.landed:
                self.has_flown = True
                self._disarm_timer_s = 0.0
            else:
                if not was_landed:
                    self._event(mavlink.MAV_SEVERITY_INFO, "Landing detected")
                self._disarm_timer_s += dt
                limit = p.get_float("COM_DISARM_LAND" if self.has_flown else "COM_DISARM_PRFLT")
                if limit > 0 and self._disarm_timer_s >= limit:
                    self.disarm(
                        reason="auto-disarm after landing" if self.has_flown else "auto-disarm, no take-off"
                    )
        if self.crash is None and self.fdm.crash is not None:
            self.crash = self.fdm.crash
            self.disarm(force=True, reason="crash")
            self._event(
                mavlink.MAV_SEVERITY_EMERGENCY,
                f"{self.crash_text_prefix}: {self.crash.reason.value}: {self.crash.detail}",
            )
        if self.armed and not self.landed:
            self._check_geofence(s)

    def _check_geofence(self, s: FdmState) -> None:
        p = self.params
        why = self.geofence.violation(
            s.north_m, s.east_m, s.down_m, p.get_float("GF_MAX_HOR_DIST"), p.get_float("GF_MAX_VER_DIST")
        )
        if why is None:
            self._fence_breached = False
            return
        if self._fence_breached:
            return
        self._fence_breached = True
        action = GEOFENCE_ACTIONS.get(p.get_int("GF_ACTION"))
        if action is None:
            if p.get_int("GF_ACTION") != 0:
                self._event(mavlink.MAV_SEVERITY_WARNING, f"Geofence: {why}")
            return
        self.failsafe(action, f"geofence, {why}")
