"""Setpoint shaping: the acceleration, jerk and yaw limits PX4 puts between a flight mode and its controller.

``TrajectoryShaper`` turns a mode's setpoint into a jerk-limited trajectory (position, velocity and
acceleration feed-forward, as PX4's auto modes fly one instead of a step). A velocity target is
followed on the braking curve of the limits (horizontally as one vector, so a diagonal move keeps its
direction); a position target is approached per axis, braking as late as the limits allow, so the
trajectory arrives at rest and does not overshoot a target that stands still. ``HeadingShaper`` does
the same for the heading with a yaw rate and a yaw acceleration limit. An infinite acceleration
passes that part of the setpoint through unshaped.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sim.autopilot.control import Setpoint
from sim.fdm.jsbsim_fdm import FdmState

INF = math.inf
NAN = math.nan
_SNAP_SPEED_M_S = 0.05
"""A trajectory that crosses its target slower than this lands on it: the discrete braking curve
leaves a sliver that would otherwise dither."""


class ShapeLimits(NamedTuple):
    """Acceleration (m/s^2) and jerk (m/s^3) limits; an ``INF`` acceleration leaves the axis unshaped."""

    horizontal_acc: float
    horizontal_jerk: float
    up_acc: float
    down_acc: float
    vertical_jerk: float


UNSHAPED = ShapeLimits(INF, INF, INF, INF, INF)


def _toward(value: float, target: float, max_step: float) -> float:
    d = target - value
    return target if -max_step <= d <= max_step else value + math.copysign(max_step, d)


def _cubic(v: float, a: float, jerk: float, t: float) -> tuple[float, float]:
    """(distance, end speed) of ``t`` seconds at constant ``jerk`` from speed ``v`` and acceleration ``a``."""
    return v * t + a * t * t / 2.0 + jerk * t**3 / 6.0, v + a * t + jerk * t * t / 2.0


def stopping_distance(v: float, a: float, acc_max: float, jerk: float) -> float:
    """How far a jerk-limited stop from speed ``v`` > 0 and acceleration ``a`` (both along the motion)
    travels: the acceleration ramps down at ``jerk`` until it meets the braking curve ``v = a^2 / 2j``
    (or ``-acc_max`` first, then holds it until it does), then follows the curve to rest."""
    if a < 0.0 and a * a >= 2.0 * jerk * v:  # braking harder than the curve already: follow the curve
        peak = math.sqrt(2.0 * jerk * v)
        return _cubic(v, -peak, jerk, peak / jerk)[0]
    peak = min(math.sqrt(jerk * v + a * a / 2.0), acc_max)  # where the ramp meets the curve
    distance, v_ramp = _cubic(v, a, -jerk, (a + peak) / jerk)
    v_curve = peak * peak / (2.0 * jerk)
    if v_ramp > v_curve:  # held at -acc_max down to the curve
        distance += (v_ramp * v_ramp - v_curve * v_curve) / (2.0 * peak)
    return distance + _cubic(v_curve, -peak, jerk, peak / jerk)[0]


class TrajectoryShaper:
    """A mode's setpoint -> a shaped setpoint with position, velocity and acceleration feed-forward."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.position = [NAN, NAN, NAN]
        """The trajectory point (north, east, down; m); NaN on an axis flown by velocity."""
        self.velocity = [0.0, 0.0, 0.0]
        """Its velocity (m/s)."""
        self.acceleration = [0.0, 0.0, 0.0]
        """Its acceleration (m/s^2): the feed-forward of the velocity loop."""

    def reset(self, s: FdmState) -> None:
        """Start from the vehicle's state at rest in acceleration (PX4 starts where the vehicle is)."""
        self.position = [s.north_m, s.east_m, s.down_m]
        self.velocity = [s.v_north_m_s, s.v_east_m_s, s.v_down_m_s]
        self.acceleration = [0.0, 0.0, 0.0]

    def update(
        self, s: FdmState, sp: Setpoint, limits: ShapeLimits, speeds: tuple[float, float, float]
    ) -> Setpoint:
        """One step of ``sp`` (the vehicle at ``s``) under ``limits`` and the (horizontal, climb,
        descent) speed limits ``speeds``."""
        h_max, up_max, down_max = speeds
        out = Setpoint(yaw_rad=sp.yaw_rad, yaw_rate_rad_s=sp.yaw_rate_rad_s,
                       max_horizontal_speed_m_s=sp.max_horizontal_speed_m_s,
                       max_climb_speed_m_s=sp.max_climb_speed_m_s,
                       max_descent_speed_m_s=sp.max_descent_speed_m_s)  # fmt: skip
        p, v, a = self.position, self.velocity, self.acceleration
        if limits.horizontal_acc == INF:
            out.north_m, out.east_m = sp.north_m, sp.east_m
            out.v_north_m_s, out.v_east_m_s = sp.v_north_m_s, sp.v_east_m_s
            p[0] = p[1] = NAN
            v[0], v[1], a[0], a[1] = s.v_north_m_s, s.v_east_m_s, 0.0, 0.0
        elif math.isfinite(sp.north_m) and math.isfinite(sp.east_m):
            if not math.isfinite(p[0]) or not math.isfinite(p[1]):
                # A new kind of setpoint starts where the vehicle is, as PX4's does: the trajectory of
                # a velocity setpoint before it would carry its stale velocity into the position hold.
                p[0], p[1] = s.north_m, s.east_m
                v[0], v[1], a[0], a[1] = s.v_north_m_s, s.v_east_m_s, 0.0, 0.0
            dn, de = sp.north_m - p[0], sp.east_m - p[1]
            if dn or de or v[0] or v[1] or a[0] or a[1]:  # else arrived: most steps of a hold
                # Per-axis speed limits along the line to the target: the move stays straight at cruise.
                d = math.hypot(dn, de)
                vn_max, ve_max = (h_max * abs(dn) / d, h_max * abs(de) / d) if d > 0.0 else (h_max, h_max)
                acc, jerk = limits.horizontal_acc, limits.horizontal_jerk
                self._to_position(0, sp.north_m, vn_max, vn_max, acc, acc, jerk)
                self._to_position(1, sp.east_m, ve_max, ve_max, acc, acc, jerk)
            out.north_m, out.east_m, out.v_north_m_s, out.v_east_m_s = p[0], p[1], v[0], v[1]
        else:
            if math.isfinite(p[0]):  # from a position setpoint: start from the vehicle, as above
                v[0], v[1], a[0], a[1] = s.v_north_m_s, s.v_east_m_s, 0.0, 0.0
            p[0] = p[1] = NAN
            tn = sp.v_north_m_s if math.isfinite(sp.v_north_m_s) else 0.0
            te = sp.v_east_m_s if math.isfinite(sp.v_east_m_s) else 0.0
            h = math.hypot(tn, te)
            if h > h_max > 0.0:
                tn, te = tn * h_max / h, te * h_max / h
            self._to_velocity_horizontal(tn, te, limits.horizontal_acc, limits.horizontal_jerk)
            out.v_north_m_s, out.v_east_m_s = v[0], v[1]
        if limits.up_acc == INF and limits.down_acc == INF:
            out.down_m, out.v_down_m_s = sp.down_m, sp.v_down_m_s
            p[2], v[2], a[2] = NAN, s.v_down_m_s, 0.0
        elif math.isfinite(sp.down_m):
            if not math.isfinite(p[2]):
                p[2], v[2], a[2] = s.down_m, s.v_down_m_s, 0.0
            # Down is positive: braking a climb accelerates downwards, braking a descent upwards.
            jerk = limits.vertical_jerk
            self._to_position(2, sp.down_m, down_max, up_max, limits.up_acc, limits.down_acc, jerk)
            out.down_m, out.v_down_m_s = p[2], v[2]
        else:
            if math.isfinite(p[2]):
                v[2], a[2] = s.v_down_m_s, 0.0
            p[2] = NAN
            target = min(max(sp.v_down_m_s if math.isfinite(sp.v_down_m_s) else 0.0, -up_max), down_max)
            self._to_velocity(2, target, limits.up_acc, limits.down_acc, limits.vertical_jerk)
            out.v_down_m_s = v[2]
        return out

    def _to_velocity(self, axis: int, target: float, neg_acc: float, pos_acc: float, jerk: float) -> None:
        """One step of ``axis``'s velocity towards ``target`` on the braking curve ``a = sqrt(2 j e)``
        (``pos_acc`` limits acceleration in the positive direction of the axis, ``neg_acc`` in the other)."""
        v, a, dt = self.velocity, self.acceleration, self.dt_s
        e = target - v[axis]
        a_des = math.copysign(min(pos_acc if e > 0.0 else neg_acc, math.sqrt(2.0 * jerk * abs(e))), e)
        a[axis] = _toward(a[axis], a_des, jerk * dt)
        v[axis] += a[axis] * dt
        if (target - v[axis]) * e < 0.0 and abs(a[axis]) <= 2.0 * jerk * dt:
            v[axis], a[axis] = target, 0.0

    def _to_velocity_horizontal(self, tn: float, te: float, acc: float, jerk: float) -> None:
        """The horizontal velocity towards (``tn``, ``te``) as one vector (a diagonal keeps its direction)."""
        v, a, dt = self.velocity, self.acceleration, self.dt_s
        en, ee = tn - v[0], te - v[1]
        e = math.hypot(en, ee)
        if e > 0.0:
            k = min(acc, math.sqrt(2.0 * jerk * e)) / e
            dn, de = en * k - a[0], ee * k - a[1]
        else:
            dn, de = -a[0], -a[1]
        d = math.hypot(dn, de)
        if d > jerk * dt:
            dn, de = dn * jerk * dt / d, de * jerk * dt / d
        a[0] += dn
        a[1] += de
        v[0] += a[0] * dt
        v[1] += a[1] * dt
        if (tn - v[0]) * en + (te - v[1]) * ee < 0.0 and math.hypot(a[0], a[1]) <= 2.0 * jerk * dt:
            v[0], v[1], a[0], a[1] = tn, te, 0.0, 0.0

    def _to_position(
        self,
        axis: int,
        target: float,
        pos_speed: float,
        neg_speed: float,
        neg_acc: float,
        pos_acc: float,
        jerk: float,
    ) -> None:
        """One step of ``axis`` towards the position ``target``: cruise towards it, and brake once the
        stopping distance reaches the distance left. Moving away (an overshoot, or a mode entered at
        speed) it first comes to rest: a stop from rest lands on the target, a turn-around at speed
        would brake too late and circle it."""
        p, v, a = self.position, self.velocity, self.acceleration
        e = target - p[axis]
        if e == 0.0 and v[axis] == 0.0 and a[axis] == 0.0:  # arrived: most steps of a hold
            return
        toward = 1.0 if e > 0.0 else -1.0 if e < 0.0 else (-1.0 if v[axis] > 0.0 else 1.0)
        speed, acc = v[axis] * toward, a[axis] * toward
        brake_acc = neg_acc if toward > 0.0 else pos_acc
        braking = speed < 0.0 or (speed > 0.0 and stopping_distance(speed, acc, brake_acc, jerk) >= abs(e))
        cruise = 0.0 if braking else (pos_speed if toward > 0.0 else neg_speed)
        self._to_velocity(axis, cruise * toward, neg_acc, pos_acc, jerk)
        p[axis] += v[axis] * self.dt_s
        if (target - p[axis]) * e <= 0.0 and abs(v[axis]) < _SNAP_SPEED_M_S:
            p[axis], v[axis], a[axis] = target, 0.0, 0.0


class HeadingShaper:
    """Yaw-rate- and yaw-acceleration-limited follower of a heading setpoint (radians)."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.yaw_rad = 0.0
        self.yaw_rate_rad_s = 0.0

    def reset(self, yaw_rad: float, yaw_rate_rad_s: float) -> None:
        self.yaw_rad = yaw_rad
        self.yaw_rate_rad_s = yaw_rate_rad_s

    def update(self, target_rad: float, max_rate_rad_s: float, max_acc_rad_s2: float) -> tuple[float, float]:
        """One step towards ``target_rad``: (heading, heading rate) setpoints."""
        if max_acc_rad_s2 == INF or (target_rad == self.yaw_rad and self.yaw_rate_rad_s == 0.0):
            self.yaw_rad, self.yaw_rate_rad_s = target_rad, 0.0
            return target_rad, 0.0
        dt = self.dt_s
        e = math.remainder(target_rad - self.yaw_rad, math.tau)
        rate_des = math.copysign(min(max_rate_rad_s, math.sqrt(2.0 * max_acc_rad_s2 * abs(e))), e)
        rate = self.yaw_rate_rad_s = _toward(self.yaw_rate_rad_s, rate_des, max_acc_rad_s2 * dt)
        self.yaw_rad = math.remainder(self.yaw_rad + rate * dt, math.tau)
        crossed = math.remainder(target_rad - self.yaw_rad, math.tau) * e < 0.0
        if crossed and abs(rate) <= 2.0 * max_acc_rad_s2 * dt:
            self.yaw_rad, self.yaw_rate_rad_s = target_rad, 0.0
        return self.yaw_rad, self.yaw_rate_rad_s
