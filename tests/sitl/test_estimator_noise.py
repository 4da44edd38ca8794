"""Our autopilot is no perfect servo: it flies and reports a noisy, drifting estimate (as PX4 flies on
EKF2), wind pushes it, and PX4's limits shape its setpoints. In-process on simulated time; the PX4
numbers are in ``sim.autopilot.responses``."""

from __future__ import annotations

import itertools
import math

import pytest

from sim.autopilot import responses as r
from sim.autopilot.config import AutopilotConfig, EstimatorConfig, Px4Params, WindConfig
from sim.autopilot.control import Setpoint
from sim.autopilot.estimator import EstimatorModel
from sim.autopilot.flight import FlightCore
from sim.autopilot.params import ParamStore
from sim.autopilot.shaping import ShapeLimits, TrajectoryShaper
from sim.autopilot.wind import WindModel
from sim.fdm.jsbsim_fdm import FdmState

FACTOR = 2.5
"""Our statistics must lie within this factor of PX4's (the brief's "factor ~2", with room for one seed)."""

PERFECT = AutopilotConfig(estimator=EstimatorConfig(enabled=False))


def within_factor(ours: float, px4: float) -> bool:
    return px4 / FACTOR <= ours <= px4 * FACTOR


def true_accelerations(speeds_m_s: list[float], dt_s: float, window_s: float = 0.1) -> list[float]:
    """Acceleration over sliding windows (the vehicle's, not the setpoint's)."""
    w = round(window_s / dt_s)
    return [(speeds_m_s[i + w] - speeds_m_s[i]) / window_s for i in range(len(speeds_m_s) - w)]


@pytest.mark.slow
def test_position_hold_is_as_noisy_as_px4() -> None:
    """One offboard position setpoint, sampled as PX4 was: never 3 samples within 1 cm and below
    0.05 m/s, errors within a factor of PX4's, and the estimate is not the truth."""
    got = r.position_hold(r.hover())
    assert got["longest_arrival_samples"] < 3, got
    assert got["min_error_m"] > 0.01 or got["min_speed_m_s"] > 0.05, got
    for key, px4 in r.PX4_POSITION_HOLD.items():
        assert within_factor(got[key], px4), (key, got[key], px4)
    assert got["estimate_minus_truth_median_m"] > 0.05, got


@pytest.mark.slow
def test_zero_velocity_hold_drifts_like_px4() -> None:
    """Holding zero velocity holds the estimate: the vehicle drifts by the velocity error."""
    got = r.velocity_hold(r.hover())
    for key, px4 in r.PX4_VELOCITY_HOLD.items():
        assert within_factor(got[key], px4), (key, got[key], px4)
    assert got["true_drift_m"] > 0.5 > got["speed_median_m_s"]


def test_the_perfect_servo_reports_the_truth() -> None:
    core = r.hover(PERFECT, altitude_m=3.0)
    assert core.state is core.truth
    hold = r.position_hold(core, settle_s=3.0, seconds=2.0)
    assert hold["longest_arrival_samples"] == 40, "the perfect servo arrives to the centimetre"


def _truth(north_m: float = 0.0) -> FdmState:
    return FdmState(0.0, north_m, 0.0, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0, False)


def test_estimator_errors_are_seeded_and_correlated() -> None:
    dt = 1.0 / 250.0

    def errors(seed: int) -> list[float]:
        model = EstimatorModel(EstimatorConfig(seed=seed), dt)
        return [model.estimate(_truth()).north_m for _ in range(2500)]

    a, b = errors(3), errors(3)
    assert a == b, "one seed, one run"
    assert a != errors(4)
    # 10 s of a ~0.36 m error (drift and wander): it moves, slowly, and never by a jump.
    assert 0.05 < max(a) - min(a) < 2.0
    assert max(abs(x - y) for x, y in itertools.pairwise(a)) < 0.05
    untouched = EstimatorModel(EstimatorConfig(enabled=False), dt).estimate(_truth(1.0))
    assert untouched == _truth(1.0)


@pytest.mark.slow
def test_steady_wind_pushes_the_vehicle_and_the_hold_holds() -> None:
    """8 m/s of wind from the west, switched on in a hover: the airframe's drag pushes it east, then the
    velocity integrator holds it (the estimate is off, so the push is the wind's)."""
    core = r.hover(PERFECT)
    start_e = core.truth.east_m
    core.wind = WindModel(WindConfig(east_m_s=8.0), core.fdm.dt_s)
    east = []
    for _ in range(round(15.0 / core.fdm.dt_s)):
        core.step()
        east.append(core.truth.east_m - start_e)
    assert max(east) > 0.15, "pushed downwind"
    assert abs(east[-1]) < 0.1, "and back on its hold"
    assert core.cascade.i_vel[1] < -0.5, "the integrator leans into the wind (m/s^2)"
    assert core.crash is None


@pytest.mark.slow
def test_gusts_are_seeded_and_the_hold_survives_them() -> None:
    wind = WindConfig(east_m_s=5.0, gust_sigma_m_s=2.0, gust_tau_s=2.0, seed=7)
    config = PERFECT.model_copy(update={"wind": wind})
    core = r.hover(config)
    distances = []
    for _ in range(round(10.0 / core.fdm.dt_s)):
        core.step()
        distances.append(math.hypot(core.truth.north_m, core.truth.east_m))
    assert 0.02 < max(distances) < 1.0
    gusts = WindModel(wind, core.fdm.dt_s)
    again = WindModel(wind, core.fdm.dt_s)
    assert [gusts.update() for _ in range(50)] == [again.update() for _ in range(50)]


@pytest.mark.slow
def test_offboard_velocity_steps_are_limited_by_mpc_acc_hor() -> None:
    """A 0 -> 3 m/s step: the shaped setpoint never accelerates faster than MPC_ACC_HOR, the vehicle at
    most by its attitude lag more; halving MPC_ACC_HOR (a PARAM_SET) halves both."""
    for acc_m_s2 in (Px4Params().MPC_ACC_HOR, 1.5):
        core = r.hover(PERFECT)
        core.params.set("MPC_ACC_HOR", acc_m_s2)
        r.run_for_hold(core, 2.0)
        core.set_offboard_setpoint(Setpoint(v_north_m_s=3.0, v_east_m_s=0.0, v_down_m_s=0.0, yaw_rad=0.0))
        speeds, shaped = [], []
        for _ in range(round(4.0 / core.fdm.dt_s)):
            core.step()
            speeds.append(core.truth.v_north_m_s)
            shaped.append(core.trajectory.acceleration[0])
        assert max(shaped) <= acc_m_s2 + 1e-9
        assert max(true_accelerations(speeds, core.fdm.dt_s)) < 1.4 * acc_m_s2
        assert speeds[-1] == pytest.approx(3.0, abs=0.1)


@pytest.mark.slow
def test_offboard_climb_and_yaw_are_as_fast_as_px4s() -> None:
    """PX4 shapes neither in offboard: a 3 m/s climb passes 2 m/s within 0.3 s (MPC_ACC_UP_MAX would
    take 0.5 s), and a 15 deg turn takes about a second with PX4's overshoot."""
    core = r.hover(PERFECT)
    r.run_for_hold(core, 1.0)
    climb = r.trace(core, Setpoint(v_north_m_s=0.0, v_east_m_s=0.0, v_down_m_s=-3.0, yaw_rad=0.0), 1.0,
                    lambda s: -s.v_down_m_s)  # fmt: skip
    assert next(t for t, v in climb if v > 2.0) < 0.3
    core = r.hover(PERFECT)
    r.run_for_hold(core, 1.0)
    yaw0 = core.state.yaw_rad
    turn = r.trace(core, r._velocity_setpoint(0.0, 0.0, yaw0 + math.radians(15.0)), 3.0, r._yaw_from(yaw0))
    assert 0.5 < next(t for t, v in turn if v > 14.0) < 1.2, "PX4: 14 deg after 0.9 s"
    assert 16.0 < max(v for _, v in turn) < 21.0, "PX4: peak 19 deg"
    assert abs(turn[-1][1] - 15.0) < 1.0


@pytest.mark.slow
def test_auto_mode_heading_is_limited_by_mpc_yawrauto() -> None:
    """A 90 deg turn in Hold (DO_REPOSITION's yaw) within MPC_YAWRAUTO_MAX and MPC_YAWRAUTO_ACC: at
    20 deg/s^2 the heading setpoint needs 2 sqrt(90 / 20) = 4.2 s."""
    core = r.hover(PERFECT)
    yaw0 = core.state.yaw_rad
    assert core.hold(yaw_rad=yaw0 + math.radians(90.0)) is None
    yaw, rate = [], []
    for _ in range(round(6.0 / core.fdm.dt_s)):
        core.step()
        yaw.append(math.degrees(math.remainder(core.truth.yaw_rad - yaw0, math.tau)))
        rate.append(math.degrees(core.truth.yaw_rate_rad_s))
    p = Px4Params()
    limit_s = 2.0 * math.sqrt(90.0 / p.MPC_YAWRAUTO_ACC)
    reached_s = next(k for k, y in enumerate(yaw) if y > 85.0) * core.fdm.dt_s
    assert 0.75 * limit_s < reached_s < limit_s + 1.0
    assert max(rate) < 1.1 * p.MPC_YAWRAUTO_MAX
    assert abs(yaw[-1] - 90.0) < 1.0


def test_px4_limit_parameters_are_exposed() -> None:
    """Readable and writable like every parameter (PARAM_VALUE / PARAM_SET), with PX4's defaults."""
    store = ParamStore(Px4Params())
    defaults = {"MPC_ACC_HOR": 3.0, "MPC_ACC_HOR_MAX": 5.0, "MPC_JERK_AUTO": 4.0, "MPC_JERK_MAX": 8.0,
                "MPC_ACC_UP_MAX": 4.0, "MPC_ACC_DOWN_MAX": 3.0, "MPC_YAWRAUTO_MAX": 60.0,
                "MPC_YAWRAUTO_ACC": 20.0}  # fmt: skip
    for name, value in defaults.items():
        assert store[name] == value
    core = r.make_core(PERFECT)
    core.params.set("MPC_YAWRAUTO_MAX", 30.0)
    assert core._yaw_limits[0] == pytest.approx(math.radians(30.0)), "a PARAM_SET reaches the shaping"


@pytest.mark.slow
def test_reposition_in_hold_is_shaped() -> None:
    """Hold's trajectory to a point 5 m away: at most MPC_ACC_HOR, and it stops where it was sent."""
    core = r.hover(PERFECT)
    s0 = core.state
    core.hold(s0.north_m + 5.0, s0.east_m, s0.down_m)
    shaped, speeds = [], []
    for _ in range(round(6.0 / core.fdm.dt_s)):
        core.step()
        shaped.append(abs(core.trajectory.acceleration[0]))
        speeds.append(core.trajectory.velocity[0])
    assert max(shaped) <= Px4Params().MPC_ACC_HOR + 1e-9
    assert max(speeds) <= Px4Params().MPC_XY_CRUISE
    assert core.trajectory.position[0] == pytest.approx(s0.north_m + 5.0)
    assert core.state.north_m == pytest.approx(s0.north_m + 5.0, abs=0.05)


def test_flight_core_takes_its_estimator_and_wind_from_config() -> None:
    config = AutopilotConfig(estimator=EstimatorConfig(seed=11), wind=WindConfig(north_m_s=2.0))
    core: FlightCore = r.make_core(config)
    assert core.estimator.config.seed == 11 and core.wind.active
    assert core.state != core.truth


def test_a_switch_between_velocity_and_position_setpoints_starts_from_the_vehicle() -> None:
    """The shaped trajectory of a velocity setpoint must not carry its velocity into a position hold
    (and back): that threw the vehicle 0.6 m the wrong way into a building in a SITL flight."""
    shaper = TrajectoryShaper(0.004)
    limits = ShapeLimits(3.0, 8.0, math.inf, math.inf, math.inf)
    speeds = (12.0, 3.0, 1.5)
    for _ in range(500):  # 2 s of 2.5 m/s north
        shaper.update(_truth(0.0), Setpoint(v_north_m_s=2.5, v_east_m_s=0.0), limits, speeds)
    assert shaper.velocity[0] == pytest.approx(2.5)
    at_rest = _truth(10.0)  # the vehicle itself has stopped
    hold = shaper.update(at_rest, Setpoint(north_m=10.0, east_m=0.0, down_m=-5.0), limits, speeds)
    assert hold.v_north_m_s == pytest.approx(0.0, abs=0.05) and hold.north_m == pytest.approx(10.0, abs=0.01)
    shaper.velocity[0] = 1.0  # whatever the hold's trajectory did, a velocity setpoint starts afresh
    east = shaper.update(at_rest, Setpoint(v_north_m_s=0.0, v_east_m_s=2.0), limits, speeds)
    assert east.v_north_m_s == pytest.approx(0.0, abs=0.05)
