"""Our autopilot's offboard steps and holds next to the real PX4's: ``python -m sim.autopilot.responses``.

PX4: PX4 main (2026-03, EKF2) in SITL with its SIH quadrotor, through MAVSDK (``set_velocity_ned``,
50 Hz telemetry; reported = estimated values). Ours: the same steps in-process on simulated time from
a hover at 10 m, read from the estimate as telemetry reports it (defaults, estimator seed 0;
``--perfect`` turns the estimator error off). Speeds in m/s, yaw in degrees, at the times (s) after
the step that PX4 was sampled at:

::

    north 0->3 m/s   t (s)   0.3   0.5   0.7   1.0   1.5   2.0   4.0
                     PX4    0.46  1.08  1.53  1.93  2.19  2.24  2.46
                     ours   0.11  0.63  1.33  2.37  3.20  3.10  2.96   peak 3.36 at 1.4 s
    north 3->0 m/s   t (s)   0.1   0.4   0.7   1.0   1.5   2.5   4.0
                     PX4    2.45  1.71  0.98  0.64  0.47  0.34  0.28
                     ours   3.04  2.62  1.66  0.74  0.26  0.10  0.03
    up 0->3 m/s      t (s)   0.1   0.2   0.3   0.5   1.0   2.0
                     PX4    0.57  1.30  1.88  2.36  2.62  2.70
                     ours   0.67  1.60  2.24  2.85  3.24  3.17
    up 3->0 m/s      t (s)   0.2   0.4   0.8   2.0
                     PX4    1.26  0.52  0.20  0.10
                     ours   2.02  0.65 -0.12 -0.20
    yaw +90 deg      t (s)   0.3   0.6   1.0   1.3   2.4   3.4
                     PX4       7    40    89   104    81    89   peak 103.6 at 1.3 s
                     ours     12    46    95   108    82    92   peak 107.8 at 1.4 s
    yaw +15 deg      t (s)   0.3   0.6   0.9   1.2   2.0
                     PX4     1.5     9    14    19    15        peak 19 at 1.2 s
                     ours    2.8    11  17.7  18.9  13.5        peak 19.2 at 1.1 s
    position hold    error median, p95 (m), speed median (m/s): PX4 0.61, 1.0, 0.44;
                     ours 0.55, 0.73, 0.50 (median of seeds 0-7: 0.33, 0.62, 0.31)
    zero-vel. hold   speed median (m/s), true drift in 15 s (m): PX4 0.086, 1.9;
                     ours 0.088, 3.1 (median of seeds 0-7: 0.091, 2.2)

The horizontal rise (half speed after 0.7 s) and both yaw steps agree within ~30 %, the climb too.
What does not: PX4's SIH body has a linear drag of 1 N per m/s on 1 kg (SIH_KDV), about 20 times our
airframe's at 3 m/s, so PX4 levels off near 2.4 m/s while its slow velocity integrator winds up, and
creeps after a stop (0.28 m/s 4 s later); ours reaches the setpoint (7 % overshoot) and stops within
1.5 s. PX4 itself shapes no offboard setpoint (``mc_pos_control`` hands the trajectory setpoint to its
controller; MPC_ACC_HOR, MPC_JERK_AUTO, MPC_ACC_UP/DOWN_MAX and MPC_YAWRAUTO_* shape its auto modes):
on our lighter-drag airframe PX4's measured rise needs MPC_ACC_HOR and MPC_JERK_MAX on offboard
velocity, while the climb and the yaw steps match unshaped (yaw: a yaw-rate loop gain of 3, not 6).
"""

from __future__ import annotations

import argparse
import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass

from companion.geometry import GeoPoint
from sim.autopilot.config import AutopilotConfig
from sim.autopilot.control import Setpoint
from sim.autopilot.flight import FlightCore
from sim.autopilot.params import ParamStore
from sim.fdm.jsbsim_fdm import FdmState, JsbsimQuad

NAN = math.nan


@dataclass(frozen=True, slots=True)
class StepSpec:
    """One offboard step: the setpoint after it and the reported quantity PX4 was measured on."""

    name: str
    unit: str
    px4: tuple[tuple[float, float], ...]
    """(seconds after the step, PX4's reported value)."""


PX4_STEPS: tuple[StepSpec, ...] = (
    StepSpec(
        "north 0->3 m/s",
        "m/s",
        ((0.0, 0.10), (0.3, 0.46), (0.5, 1.08), (0.7, 1.53), (1.0, 1.93), (1.5, 2.19), (2.0, 2.24),
         (3.0, 2.36), (4.0, 2.46)),
    ),
    StepSpec(
        "north 3->0 m/s",
        "m/s",
        ((0.1, 2.45), (0.4, 1.71), (0.7, 0.98), (1.0, 0.64), (1.5, 0.47), (2.5, 0.34), (4.0, 0.28)),
    ),
    StepSpec("up 0->3 m/s", "m/s",
             ((0.1, 0.57), (0.2, 1.30), (0.3, 1.88), (0.5, 2.36), (1.0, 2.62), (2.0, 2.7))),
    StepSpec("up 3->0 m/s", "m/s", ((0.2, 1.26), (0.4, 0.52), (0.8, 0.2), (2.0, 0.1))),
    StepSpec("yaw +90 deg", "deg",
             ((0.3, 7.0), (0.6, 40.0), (1.0, 89.0), (1.3, 103.6), (2.4, 81.0), (3.4, 89.0))),
    StepSpec("yaw +15 deg", "deg", ((0.3, 1.5), (0.6, 9.0), (0.9, 14.0), (1.2, 19.0), (2.0, 15.0))),
)  # fmt: skip
"""The real PX4's offboard step responses (see the module docstring)."""

PX4_POSITION_HOLD = {"error_median_m": 0.61, "error_p95_m": 1.0, "speed_median_m_s": 0.44,
                     "yaw_error_median_deg": 0.3, "yaw_error_p95_deg": 1.0}  # fmt: skip
"""PX4 holding one offboard position setpoint (6 s after entering offboard, 10 s at 20 Hz)."""

PX4_VELOCITY_HOLD = {"speed_median_m_s": 0.086, "speed_p95_m_s": 0.18, "reported_drift_m": 2.3,
                     "true_drift_m": 1.9, "error_deviation_median_m": 0.19, "error_deviation_p95_m": 0.34,
                     "error_change_m": 0.3, "velocity_bias_m_s": 0.1, "yaw_error_median_deg": 0.16,
                     "yaw_error_p95_deg": 0.64}  # fmt: skip
"""PX4 holding a zero-velocity offboard setpoint for 15 s (reported drift 1.4 N, 1.75 E, 0.5 D)."""


def make_core(config: AutopilotConfig | None = None) -> FlightCore:
    """A flight core of ``config`` (default: the autopilot's defaults), on the ground at home."""
    cfg = config or AutopilotConfig()
    home = GeoPoint(cfg.fdm.origin_lat_deg, cfg.fdm.origin_lon_deg, cfg.fdm.origin_alt_m)
    return FlightCore(
        JsbsimQuad(cfg.airframe, cfg.fdm),
        ParamStore(cfg.params),
        cfg.controller,
        home,
        estimator=cfg.estimator,
        wind=cfg.wind,
    )


def run_for(core: FlightCore, seconds: float) -> None:
    for _ in range(round(seconds / core.fdm.dt_s)):
        core.step()


def hover(config: AutopilotConfig | None = None, altitude_m: float = 10.0) -> FlightCore:
    """Armed, taken off to ``altitude_m`` and settled in HOLD."""
    core = make_core(config)
    core.arm()
    core.takeoff(altitude_m)
    run_for(core, altitude_m / core.params.get_float("MPC_TKO_SPEED") + 6.0)
    return core


def offboard_hold_setpoint(core: FlightCore) -> Setpoint:
    """Zero velocity at the current heading (what ``set_velocity_ned(0, 0, 0, yaw)`` sends)."""
    return Setpoint(v_north_m_s=0.0, v_east_m_s=0.0, v_down_m_s=0.0, yaw_rad=core.state.yaw_rad)


def trace(
    core: FlightCore, sp: Setpoint, seconds: float, value: Callable[[FdmState], float], period_s: float = 0.02
) -> list[tuple[float, float]]:
    """Fly ``sp`` in offboard for ``seconds``; (time after the start, value of the estimate) per period."""
    core.set_offboard_setpoint(sp)
    core.start_offboard()
    dt = core.fdm.dt_s
    every = max(1, round(period_s / dt))
    out = [(0.0, value(core.state))]
    for k in range(1, round(seconds / dt) + 1):
        core.step()
        if k % every == 0:
            out.append((k * dt, value(core.state)))
    return out


def at(samples: list[tuple[float, float]], t_s: float) -> float:
    """The sample nearest to ``t_s``."""
    return min(samples, key=lambda tv: abs(tv[0] - t_s))[1]


def horizontal_speed(s: FdmState) -> float:
    return math.hypot(s.v_north_m_s, s.v_east_m_s)


def _velocity_setpoint(v_north_m_s: float, v_down_m_s: float, yaw_rad: float) -> Setpoint:
    return Setpoint(v_north_m_s=v_north_m_s, v_east_m_s=0.0, v_down_m_s=v_down_m_s, yaw_rad=yaw_rad)


def _yaw_from(yaw0_rad: float) -> Callable[[FdmState], float]:
    return lambda s: math.degrees(math.remainder(s.yaw_rad - yaw0_rad, math.tau))


def step_responses(config: AutopilotConfig | None = None) -> dict[str, list[tuple[float, float]]]:
    """Our traces of the steps of ``PX4_STEPS``, by name (each group from a fresh hover)."""
    out: dict[str, list[tuple[float, float]]] = {}
    core = hover(config)
    run_for_hold(core, 3.0)
    out["north 0->3 m/s"] = trace(
        core, _velocity_setpoint(3.0, 0.0, core.state.yaw_rad), 4.0, horizontal_speed
    )
    out["north 3->0 m/s"] = trace(core, offboard_hold_setpoint(core), 4.0, horizontal_speed)
    core = hover(config)
    run_for_hold(core, 3.0)
    out["up 0->3 m/s"] = trace(
        core, _velocity_setpoint(0.0, -3.0, core.state.yaw_rad), 2.0, lambda s: -s.v_down_m_s
    )
    out["up 3->0 m/s"] = trace(core, offboard_hold_setpoint(core), 2.0, lambda s: -s.v_down_m_s)
    core = hover(config)
    run_for_hold(core, 3.0)
    for name, step_deg, seconds in (("yaw +90 deg", 90.0, 4.0), ("yaw +15 deg", 15.0, 3.0)):
        yaw0 = core.state.yaw_rad
        sp = _velocity_setpoint(0.0, 0.0, yaw0 + math.radians(step_deg))
        out[name] = trace(core, sp, seconds, _yaw_from(yaw0))
    return out


def run_for_hold(core: FlightCore, seconds: float) -> None:
    """Settle in offboard on a zero-velocity setpoint."""
    trace(core, offboard_hold_setpoint(core), seconds, lambda s: 0.0)


def _p95(values: list[float]) -> float:
    return sorted(values)[min(len(values) - 1, round(0.95 * (len(values) - 1)))]


def _yaw_error_deg(s: FdmState, yaw_rad: float) -> float:
    return abs(math.degrees(math.remainder(s.yaw_rad - yaw_rad, math.tau)))


def longest_arrival(errors_m: list[float], speeds_m_s: list[float], within_m: float, below_m_s: float) -> int:
    """The longest run of consecutive samples within ``within_m`` of the setpoint and slower than
    ``below_m_s`` (an arrival test of a companion: PX4 never gives one at 1 cm and 0.05 m/s)."""
    longest = run = 0
    for error, speed in zip(errors_m, speeds_m_s, strict=True):
        run = run + 1 if error < within_m and speed < below_m_s else 0
        longest = max(longest, run)
    return longest


def position_hold(core: FlightCore, settle_s: float = 6.0, seconds: float = 10.0) -> dict[str, float]:
    """PX4's position-hold measurement: one offboard position setpoint where the vehicle is (estimated),
    ``settle_s`` after entering offboard, then ``seconds`` sampled at 20 Hz."""
    s = core.state
    sp = Setpoint(s.north_m, s.east_m, s.down_m, yaw_rad=s.yaw_rad)
    core.set_offboard_setpoint(sp)
    core.start_offboard()
    run_for(core, settle_s)
    errors, speeds, yaw_errors, truth_errors = [], [], [], []
    for _ in range(round(seconds * 20.0)):
        run_for(core, 0.05)
        s, t = core.state, core.truth
        errors.append(math.dist((s.north_m, s.east_m, s.down_m), (sp.north_m, sp.east_m, sp.down_m)))
        speeds.append(math.hypot(s.v_north_m_s, s.v_east_m_s, s.v_down_m_s))
        yaw_errors.append(_yaw_error_deg(s, sp.yaw_rad))
        truth_errors.append(math.dist((s.north_m, s.east_m, s.down_m), (t.north_m, t.east_m, t.down_m)))
    return {
        "error_median_m": statistics.median(errors),
        "error_p95_m": _p95(errors),
        "speed_median_m_s": statistics.median(speeds),
        "yaw_error_median_deg": statistics.median(yaw_errors),
        "yaw_error_p95_deg": _p95(yaw_errors),
        "min_error_m": min(errors),
        "min_speed_m_s": min(speeds),
        "longest_arrival_samples": longest_arrival(errors, speeds, 0.01, 0.05),
        "estimate_minus_truth_median_m": statistics.median(truth_errors),
    }


def velocity_hold(core: FlightCore, seconds: float = 15.0) -> dict[str, float]:
    """PX4's zero-velocity-hold measurement: ``seconds`` on ``set_velocity_ned(0, 0, 0, yaw)``, 50 Hz."""
    sp = offboard_hold_setpoint(core)
    core.set_offboard_setpoint(sp)
    core.start_offboard()
    est, tru = [core.state], [core.truth]
    for _ in range(round(seconds * 50.0)):
        run_for(core, 0.02)
        est.append(core.state)
        tru.append(core.truth)

    def ned(s: FdmState) -> tuple[float, float, float]:
        return s.north_m, s.east_m, s.down_m

    errors = [
        tuple(a - b for a, b in zip(ned(e), ned(t), strict=True)) for e, t in zip(est, tru, strict=True)
    ]
    mean = [statistics.fmean(x) for x in zip(*errors, strict=True)]
    deviations = [math.dist(e, mean) for e in errors]
    speeds = [math.hypot(s.v_north_m_s, s.v_east_m_s, s.v_down_m_s) for s in est]
    bias = [
        statistics.fmean(getattr(e, k) - getattr(t, k) for e, t in zip(est, tru, strict=True))
        for k in ("v_north_m_s", "v_east_m_s", "v_down_m_s")
    ]
    yaw_errors = [_yaw_error_deg(s, sp.yaw_rad) for s in est]
    return {
        "speed_median_m_s": statistics.median(speeds),
        "speed_p95_m_s": _p95(speeds),
        "reported_drift_m": math.dist(ned(est[0]), ned(est[-1])),
        "true_drift_m": math.dist(ned(tru[0]), ned(tru[-1])),
        "error_deviation_median_m": statistics.median(deviations),
        "error_deviation_p95_m": _p95(deviations),
        "error_change_m": math.dist(errors[0], errors[-1]),
        "velocity_bias_m_s": math.hypot(*bias),
        "yaw_error_median_deg": statistics.median(yaw_errors),
        "yaw_error_p95_deg": _p95(yaw_errors),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.autopilot.responses", description=__doc__.split("\n")[0])
    ap.add_argument("--perfect", action="store_true", help="no estimator error (the perfect servo)")
    ap.add_argument("--seed", type=int, default=0, help="estimator seed")
    a = ap.parse_args(argv)
    base = AutopilotConfig()
    config = base.model_copy(
        update={"estimator": base.estimator.model_copy(update={"enabled": not a.perfect, "seed": a.seed})}
    )
    ours = step_responses(config)
    for spec in PX4_STEPS:
        print(f"{spec.name} ({spec.unit}):")
        print("  t (s)  " + " ".join(f"{t:6.1f}" for t, _ in spec.px4))
        print("  PX4    " + " ".join(f"{v:6.2f}" for _, v in spec.px4))
        print("  ours   " + " ".join(f"{at(ours[spec.name], t):6.2f}" for t, _ in spec.px4))
        peak_t, peak = max(ours[spec.name], key=lambda tv: tv[1])
        print(f"  our peak {peak:.2f} at {peak_t:.2f} s")
    for name, ref, measure in (
        ("position hold", PX4_POSITION_HOLD, position_hold),
        ("zero-velocity hold", PX4_VELOCITY_HOLD, velocity_hold),
    ):
        got = measure(hover(config))
        print(f"{name}:")
        for key, px4 in ref.items():
            print(f"  {key:26s} PX4 {px4:7.3f}  ours {got[key]:7.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
