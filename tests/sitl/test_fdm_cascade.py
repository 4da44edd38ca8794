"""The JSBSim adapter and the cascade without MAVLink: take-off, hover, position steps, crashes.

These fly the perfect servo (``estimator.enabled: false``): they test the controller and the physics,
to the centimetre; ``test_estimator_noise.py`` flies the estimate."""

from __future__ import annotations

import math

import pytest

from companion.geometry import GeoPoint
from sim.autopilot.config import AutopilotConfig, EstimatorConfig
from sim.autopilot.control import Setpoint
from sim.autopilot.flight import FlightCore, FlightMode
from sim.autopilot.params import ParamStore
from sim.fdm.jsbsim_fdm import CrashReason, FdmState, JsbsimQuad, ObstacleCheck

AIRFRAMES = ("aerobelief_quad", "F450")


def make_core(airframe: str = "aerobelief_quad", obstacle_check: ObstacleCheck | None = None) -> FlightCore:
    cfg = AutopilotConfig(airframe=airframe)
    home = GeoPoint(cfg.fdm.origin_lat_deg, cfg.fdm.origin_lon_deg, cfg.fdm.origin_alt_m)
    fdm = JsbsimQuad(airframe, cfg.fdm, obstacle_check=obstacle_check)
    return FlightCore(
        fdm, ParamStore(cfg.params), cfg.controller, home, estimator=EstimatorConfig(enabled=False)
    )


def run(core: FlightCore, seconds: float) -> list[FdmState]:
    return [core.step() for _ in range(round(seconds / core.fdm.dt_s))]


@pytest.fixture(scope="module", params=AIRFRAMES)
def hovering(request: pytest.FixtureRequest) -> tuple[FlightCore, float, list[FdmState]]:
    """Each airframe armed, taken off to 10 m and hovering."""
    core = make_core(request.param)
    assert core.arm() is None
    assert core.takeoff(10.0) is None
    climb = run(core, 12.0)
    reached = next(s.time_s for s in climb if s.down_m < -9.9)
    return core, reached, climb


def test_rotor_map_is_measured_from_the_model() -> None:
    fdm = JsbsimQuad("aerobelief_quad")
    m = fdm.rotor_map
    assert m.mass_kg == pytest.approx(1.5, rel=1e-3)
    assert all(t == pytest.approx(9.0, rel=1e-3) for t in m.max_thrust_n)
    # Quad X arms: front-right rotor rolls left and pitches up; CCW rotors yaw the body clockwise.
    assert m.roll_arm_m[0] == pytest.approx(-0.159, abs=1e-3) and m.pitch_arm_m[0] == pytest.approx(
        0.159, abs=1e-3
    )
    assert [math.copysign(1, y) for y in m.yaw_arm_m] == [1, 1, -1, -1]
    assert m.curve_fraction[0] == pytest.approx(0.0, abs=1e-6) and m.curve_fraction[-1] == 1.0
    assert m.command_for_fraction(0.5) == pytest.approx(0.5, abs=1e-6)  # linear rotors
    f450 = JsbsimQuad("F450").rotor_map
    assert f450.command_for_fraction(0.25) > 0.4  # propeller thrust grows faster than linearly
    s = fdm.state()
    assert s.on_ground and abs(s.down_m) < 1e-6 and abs(s.height_agl_m) < 1e-6


def test_takeoff_to_10_m_and_hover(hovering: tuple[FlightCore, float, list[FdmState]]) -> None:
    core, reached_s, _ = hovering
    assert reached_s < 9.0, "take-off to 10 m at MPC_TKO_SPEED 1.5 m/s"
    assert core.mode == FlightMode.HOLD
    hover = run(core, 3.0)
    rms = math.sqrt(sum(s.north_m**2 + s.east_m**2 + (s.down_m + 10.0) ** 2 for s in hover) / len(hover))
    assert rms < 0.05
    assert core.crash is None and not core.landed


def test_position_step_settles(hovering: tuple[FlightCore, float, list[FdmState]]) -> None:
    core, _, _ = hovering
    s0 = core.state
    core.hold(s0.north_m + 5.0, s0.east_m, s0.down_m, math.radians(15.0))
    trace = run(core, 8.0)
    end = trace[-1]
    assert abs(end.north_m - (s0.north_m + 5.0)) < 0.05
    assert abs(math.degrees(end.yaw_rad) - 15.0) < 0.5
    overshoot = max(s.north_m for s in trace) - (s0.north_m + 5.0)
    assert overshoot < 0.25
    assert all(abs(s.north_m - (s0.north_m + 5.0)) < 0.15 for s in trace if s.time_s > trace[0].time_s + 4.0)


def test_offboard_velocity_and_landing_disarm() -> None:
    core = make_core()
    core.arm()
    core.set_offboard_setpoint(Setpoint(v_down_m_s=-2.0, yaw_rad=0.0))
    core.start_offboard()
    run(core, 2.5)
    assert -core.state.down_m > 3.0 and core.state.v_down_m_s == pytest.approx(-2.0, abs=0.15)
    core.set_offboard_setpoint(Setpoint(v_north_m_s=3.0, v_down_m_s=0.0, yaw_rad=0.0))
    run(core, 3.0)
    assert core.state.v_north_m_s == pytest.approx(3.0, abs=0.2)
    core.land()
    run(core, 12.0)
    assert core.landed and not core.armed, "auto-disarm COM_DISARM_LAND after landing"
    assert core.crash is None
    assert any(e.text == "Disarmed: auto-disarm after landing" for e in core.events)


def test_preflight_auto_disarm() -> None:
    core = make_core()
    core.params.set("COM_DISARM_PRFLT", 1.0)
    core.arm()
    run(core, 0.9)
    assert core.armed
    run(core, 0.3)
    assert not core.armed


def test_motor_cut_in_flight_is_a_hard_touchdown_crash() -> None:
    core = make_core()
    core.arm()
    core.takeoff(12.0)
    run(core, 10.0)
    assert core.disarm(force=True) is None
    run(core, 3.0)
    assert core.crash is not None and core.crash.reason in (
        CrashReason.HARD_TOUCHDOWN,
        CrashReason.STRUCTURE_CONTACT,
    )
    assert any(e.text.startswith("CRASH") for e in core.events)
    assert core.arm() == "vehicle crashed"


def test_flip_on_the_ground_is_detected() -> None:
    fdm = JsbsimQuad("aerobelief_quad")
    fdm.set_commands((0.0, 1.0, 1.0, 0.0))  # left side full, right side off: rolls over to the right
    for _ in range(round(3.0 / fdm.dt_s)):
        fdm.step()
        if fdm.crash is not None:
            break
    assert fdm.crash is not None and fdm.crash.reason in (CrashReason.STRUCTURE_CONTACT, CrashReason.TIP_OVER)


def test_obstacle_hook_ends_the_flight() -> None:
    wall_north_m = 3.0
    core = make_core(obstacle_check=lambda n, e, d: n > wall_north_m)
    core.arm()
    core.takeoff(3.0)
    run(core, 4.0)
    core.hold(10.0, 0.0, -3.0)
    run(core, 4.0)
    assert core.crash is not None and core.crash.reason == CrashReason.OBSTACLE
    assert core.crash.north_m == pytest.approx(wall_north_m, abs=0.3)
    assert not core.armed


def test_geofence_and_offboard_loss_actions() -> None:
    core = make_core()
    core.params.set("GF_MAX_HOR_DIST", 4.0)
    core.params.set("GF_ACTION", 5)
    core.arm()
    core.takeoff(3.0)
    run(core, 4.0)
    core.set_offboard_setpoint(Setpoint(v_north_m_s=2.0, yaw_rad=0.0))
    core.start_offboard()
    run(core, 4.0)
    assert core.mode == FlightMode.LAND
    assert core.state.north_m < 6.0
    core.hold()
    core.start_offboard()
    core.params.set("COM_OBL_RC_ACT", 3)
    core.offboard_lost()
    assert core.mode == FlightMode.RETURN_TO_LAUNCH
    assert [e.text for e in core.events if e.text.startswith("Failsafe")] == [
        "Failsafe land: geofence, over 4 m from home",
        "Failsafe return: offboard lost",
    ]
