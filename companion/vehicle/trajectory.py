"""Rest-to-rest motion profiles limited in speed, acceleration and jerk (the "double S" of robotics).

One discrete action is one such profile along one axis (a 5 m move, a 2 m climb, a 15° turn). The
MAVSDK vehicle flies it as position setpoints with a velocity feed-forward, and the same profile's
duration is the least time an autopilot's own limits allow for the action (``MotionLimits`` from PX4's
MPC_* parameters), which the ``perf px4`` benchmark compares the measured action times against.

    profile = MotionProfile.plan(5.0, MotionLimits(12.0, 3.0, 4.0))
    profile.duration_s            # 3.44 s
    profile.at(1.0)               # (position, velocity) 1 s in
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """Speed, acceleration and jerk bounds along one axis (units of the axis: m or deg, per s^k).
    ``jerk = inf`` means acceleration may step (PX4 does not limit yaw jerk)."""

    speed: float
    acceleration: float
    jerk: float = math.inf

    def __post_init__(self) -> None:
        if not (self.speed > 0 and self.acceleration > 0 and self.jerk > 0):
            raise ValueError(f"motion limits must be positive, got {self}")


@dataclass(frozen=True, slots=True)
class MotionProfile:
    """A profile of ``distance`` (signed) as segments of constant jerk: (duration_s, jerk)."""

    distance: float
    segments: tuple[tuple[float, float], ...]

    @property
    def duration_s(self) -> float:
        return sum(d for d, _ in self.segments)

    @classmethod
    def plan(cls, distance: float, limits: MotionLimits) -> MotionProfile:
        """The time-optimal rest-to-rest profile over ``distance`` within ``limits``."""
        length = abs(distance)
        if length < 1e-12:
            return cls(distance, ())
        v_peak = limits.speed
        if 2.0 * _ramp_distance(v_peak, limits) > length:
            lo, hi = 0.0, v_peak  # the peak speed the distance allows: bisection on a monotone function
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if 2.0 * _ramp_distance(mid, limits) <= length else (lo, mid)
            v_peak = lo
        t_jerk, t_acc = _ramp_phases(v_peak, limits)
        j = math.copysign(_finite_jerk(limits), distance)
        cruise_s = (length - 2.0 * _ramp_distance(v_peak, limits)) / v_peak
        ramp = [(t_jerk, j), (t_acc, 0.0), (t_jerk, -j)]
        segments = [*ramp, (max(0.0, cruise_s), 0.0), *[(d, -jj) for d, jj in ramp]]
        return cls(distance, tuple(s for s in segments if s[0] > 0))

    def at(self, t_s: float) -> tuple[float, float]:
        """(position, velocity) ``t_s`` after the start (clamped to the profile's ends)."""
        x = v = a = 0.0
        remaining = max(0.0, t_s)
        for d, j in self.segments:
            dt = min(d, remaining)
            x += v * dt + 0.5 * a * dt * dt + j * dt**3 / 6.0
            v += a * dt + 0.5 * j * dt * dt
            a += j * dt
            remaining -= dt
            if remaining <= 0:
                break
        if t_s >= self.duration_s:
            return self.distance, 0.0
        return x, v


def _finite_jerk(limits: MotionLimits) -> float:
    """An unlimited jerk as a very large one (the acceleration steps within 0.1 ms)."""
    return limits.jerk if math.isfinite(limits.jerk) else limits.acceleration * 1e4


def _ramp_phases(v_peak: float, limits: MotionLimits) -> tuple[float, float]:
    """(jerk phase, constant-acceleration phase) durations of a ramp from rest to ``v_peak``."""
    a, j = limits.acceleration, _finite_jerk(limits)
    if v_peak * j < a * a:  # the acceleration limit is never reached
        return math.sqrt(v_peak / j), 0.0
    return a / j, v_peak / a - a / j


def _ramp_distance(v_peak: float, limits: MotionLimits) -> float:
    """Distance of a ramp from rest to ``v_peak`` (symmetric: v_peak times half its duration)."""
    t_jerk, t_acc = _ramp_phases(v_peak, limits)
    return v_peak * (2.0 * t_jerk + t_acc) / 2.0


PX4_LIMIT_DEFAULTS: dict[str, float] = {
    "MPC_XY_VEL_MAX": 12.0,
    "MPC_ACC_HOR": 3.0,
    "MPC_JERK_AUTO": 4.0,
    "MPC_Z_VEL_MAX_UP": 3.0,
    "MPC_ACC_UP_MAX": 4.0,
    "MPC_Z_VEL_MAX_DN": 1.5,
    "MPC_ACC_DOWN_MAX": 3.0,
    "MPC_YAWRAUTO_MAX": 60.0,
    "MPC_YAWRAUTO_ACC": 20.0,
    "MPC_XY_P": 0.95,
    "MPC_Z_P": 1.0,
}
"""PX4's motion-limit parameters and position gains, and their defaults (PX4 main, 2026; read back
from PX4 SITL)."""


@dataclass(frozen=True, slots=True)
class AutopilotLimits:
    """The motion limits of a PX4 multicopter's auto/offboard modes, per axis."""

    horizontal: MotionLimits
    """MPC_XY_VEL_MAX (m/s), MPC_ACC_HOR (m/s^2), MPC_JERK_AUTO (m/s^3)."""
    up: MotionLimits
    """MPC_Z_VEL_MAX_UP, MPC_ACC_UP_MAX, MPC_JERK_AUTO."""
    down: MotionLimits
    """MPC_Z_VEL_MAX_DN, MPC_ACC_DOWN_MAX, MPC_JERK_AUTO."""
    yaw: MotionLimits
    """MPC_YAWRAUTO_MAX (deg/s), MPC_YAWRAUTO_ACC (deg/s^2); no yaw jerk limit."""
    position_gain_xy_1_s: float
    """MPC_XY_P: the velocity the autopilot's position loop adds per metre of horizontal error."""
    position_gain_z_1_s: float
    """MPC_Z_P: the same vertically."""
    source: dict[str, float]
    """The parameter values these came from."""

    @classmethod
    def from_params(cls, params: dict[str, float]) -> AutopilotLimits:
        """From PX4 parameter values; a missing one takes PX4's default."""
        p = {**PX4_LIMIT_DEFAULTS, **params}
        jerk = p["MPC_JERK_AUTO"]
        return cls(
            horizontal=MotionLimits(p["MPC_XY_VEL_MAX"], p["MPC_ACC_HOR"], jerk),
            up=MotionLimits(p["MPC_Z_VEL_MAX_UP"], p["MPC_ACC_UP_MAX"], jerk),
            down=MotionLimits(p["MPC_Z_VEL_MAX_DN"], p["MPC_ACC_DOWN_MAX"], jerk),
            yaw=MotionLimits(p["MPC_YAWRAUTO_MAX"], p["MPC_YAWRAUTO_ACC"]),
            position_gain_xy_1_s=p["MPC_XY_P"],
            position_gain_z_1_s=p["MPC_Z_P"],
            source=p,
        )

    def scaled(self, fraction: float, max_horizontal_speed: float = math.inf) -> AutopilotLimits:
        """Every limit times ``fraction``; the horizontal speed also capped (the gains stay)."""

        def s(m: MotionLimits, cap: float = math.inf) -> MotionLimits:
            return MotionLimits(min(m.speed * fraction, cap), m.acceleration * fraction, m.jerk * fraction)

        return dataclasses.replace(
            self,
            horizontal=s(self.horizontal, max_horizontal_speed),
            up=s(self.up),
            down=s(self.down),
            yaw=s(self.yaw),
        )

    def gain_along_1_s(self, unit_ned: tuple[float, float, float]) -> float:
        """The position loop's gain along a unit direction: a reference held still at ``p`` with a
        feed-forward ``v`` along it settles ``v / gain`` beyond ``p`` along it (per axis
        ``v_i / K_i``, K = MPC_XY_P horizontally and MPC_Z_P vertically)."""
        horizontal2 = unit_ned[0] ** 2 + unit_ned[1] ** 2
        return 1.0 / (horizontal2 / self.position_gain_xy_1_s + unit_ned[2] ** 2 / self.position_gain_z_1_s)

    def line(self, horizontal_m: float, down_m: float) -> MotionLimits:
        """The limits of a straight motion: the vertical ones when it is mostly vertical."""
        if abs(down_m) > horizontal_m:
            return self.down if down_m > 0 else self.up
        return self.horizontal

    def plan(
        self, north_m: float, east_m: float, down_m: float, yaw_deg: float
    ) -> tuple[MotionProfile, MotionProfile]:
        """The profiles of one motion: along its straight line, and of its heading change."""
        horizontal_m = math.hypot(north_m, east_m)
        length_m = math.hypot(horizontal_m, down_m)
        path = MotionProfile.plan(length_m, self.line(horizontal_m, down_m))
        return path, MotionProfile.plan(yaw_deg, self.yaw)

    def least_time_s(self, north_m: float, east_m: float, down_m: float, yaw_deg: float) -> float:
        """The least time these limits allow for the motion, rest to rest."""
        return max(p.duration_s for p in self.plan(north_m, east_m, down_m, yaw_deg))
