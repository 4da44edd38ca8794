"""A PX4-like multicopter cascade in plain floats: position P -> velocity PID -> thrust vector and
attitude -> rate PID -> mixer -> rotor commands.

Plain floats on purpose: numpy on 3-vectors was 8x slower per step. The rotor map (thrust, moment arms,
thrust curve) comes from the FDM's measurement, so the same cascade flies every airframe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.autopilot.config import ControllerConfig
from sim.autopilot.params import ParamStore
from sim.fdm.jsbsim_fdm import GRAVITY_M_S2, FdmState, RotorMap

NAN = math.nan


@dataclass(slots=True)
class Setpoint:
    """What a flight mode asks for, NED and SI; NaN means "not set" (PX4's convention).

    A horizontal position needs both ``north_m`` and ``east_m``; without it the horizontal velocity
    (0 if NaN) is tracked. Velocities given with a position are feed-forward. A finite ``yaw_rad`` is
    the heading, and ``yaw_rate_rad_s`` with it a feed-forward (PX4's yaw and yawspeed); a rate alone
    turns the heading; with neither, the heading is held.
    """

    north_m: float = NAN
    east_m: float = NAN
    down_m: float = NAN
    v_north_m_s: float = NAN
    v_east_m_s: float = NAN
    v_down_m_s: float = NAN
    yaw_rad: float = NAN
    yaw_rate_rad_s: float = NAN
    max_horizontal_speed_m_s: float = NAN
    max_climb_speed_m_s: float = NAN
    max_descent_speed_m_s: float = NAN


_isset = math.isfinite
"""A setpoint component is set when it is not NaN."""


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _lowpass_alpha(dt_s: float, cutoff_hz: float) -> float:
    return dt_s / (dt_s + 1.0 / (2.0 * math.pi * cutoff_hz))


class Mixer:
    """Collective thrust and body torques -> rotor thrust fractions -> rotor commands.

    Saturation follows PX4's priorities: roll and pitch first (collective shifts to make room), yaw only
    with what is left.
    """

    def __init__(self, rotors: RotorMap) -> None:
        self.rotors = rotors
        n = len(rotors.max_thrust_n)
        b = np.array(
            [[1.0] * n, list(rotors.roll_arm_m), list(rotors.pitch_arm_m), list(rotors.yaw_arm_m)],
            dtype=float,
        )
        if b.shape != (4, 4):
            raise ValueError(f"the mixer needs four rotors, got {n}")
        inv = np.linalg.inv(b)
        # Column j of inv: rotor thrusts (N) per unit of [T, L, M, N][j], as fractions of full thrust.
        self._per_unit = [[float(inv[i, j]) / rotors.max_thrust_n[i] for j in range(4)] for i in range(n)]
        self.max_total_thrust_n = float(sum(rotors.max_thrust_n))

    def mix(self, thrust_n: float, roll_nm: float, pitch_nm: float, yaw_nm: float) -> list[float]:
        """Rotor thrust fractions in [0, 1]."""
        pu = self._per_unit
        collective = [row[0] * thrust_n for row in pu]
        rp = [row[1] * roll_nm + row[2] * pitch_nm for row in pu]
        yaw = [row[3] * yaw_nm for row in pu]
        spread = max(rp) - min(rp)
        if spread > 1.0:
            rp = [x / spread for x in rp]
        u = [c + r for c, r in zip(collective, rp, strict=True)]
        low = min(u)
        if low < 0.0:
            u = [x - low for x in u]
        high = max(u)
        if high > 1.0:
            u = [x - (high - 1.0) for x in u]
        k = 1.0
        for ui, yi in zip(u, yaw, strict=True):
            if yi > 0.0:
                k = min(k, (1.0 - ui) / yi)
            elif yi < 0.0:
                k = min(k, -ui / yi)
        k = max(k, 0.0)
        return [_clamp(ui + k * yi, 0.0, 1.0) for ui, yi in zip(u, yaw, strict=True)]

    def commands(self, fractions: list[float]) -> list[float]:
        return [self.rotors.command_for_fraction(f) for f in fractions]


class Cascade:
    """The multicopter controller; one ``update`` per physics step."""

    def __init__(self, rotors: RotorMap, params: ParamStore, config: ControllerConfig, dt_s: float) -> None:
        self.rotors = rotors
        self.mixer = Mixer(rotors)
        self.params = params
        self.config = config
        self.dt_s = dt_s
        self._alpha_rate_d = _lowpass_alpha(dt_s, config.rate_d_cutoff_hz)
        self._alpha_vel_d = _lowpass_alpha(dt_s, config.velocity_d_cutoff_hz)
        roll_pitch = (config.roll_pitch_rate_p_1_s, config.roll_pitch_rate_i_1_s2, config.roll_pitch_rate_d)
        self._rate_gains = (roll_pitch, roll_pitch, (config.yaw_rate_p_1_s, config.yaw_rate_i_1_s2, 0.0))
        self.load_gains()
        params.on_change(lambda _name: self.load_gains())
        self.reset(0.0)

    def load_gains(self) -> None:
        """Refresh the gains from the parameter store (called on every PARAM_SET)."""
        p = self.params
        self.k_xy = p.get_float("MPC_XY_P")
        self.k_z = p.get_float("MPC_Z_P")
        self.kv_xy = (
            p.get_float("MPC_XY_VEL_P_ACC"),
            p.get_float("MPC_XY_VEL_I_ACC"),
            p.get_float("MPC_XY_VEL_D_ACC"),
        )
        self.kv_z = (
            p.get_float("MPC_Z_VEL_P_ACC"),
            p.get_float("MPC_Z_VEL_I_ACC"),
            p.get_float("MPC_Z_VEL_D_ACC"),
        )
        self.v_xy_max = p.get_float("MPC_XY_VEL_MAX")
        self.v_up_max = p.get_float("MPC_Z_VEL_MAX_UP")
        self.v_dn_max = p.get_float("MPC_Z_VEL_MAX_DN")
        self.tan_tilt_max = math.tan(math.radians(_clamp(p.get_float("MPC_TILTMAX_AIR"), 1.0, 89.0)))
        self.k_att = (p.get_float("MC_ROLL_P"), p.get_float("MC_PITCH_P"), p.get_float("MC_YAW_P"))
        self.rate_max = (
            math.radians(p.get_float("MC_ROLLRATE_MAX")),
            math.radians(p.get_float("MC_PITCHRATE_MAX")),
            math.radians(p.get_float("MC_YAWRATE_MAX")),
        )

    def reset(self, yaw_rad: float) -> None:
        """Clear integrators and filters; hold ``yaw_rad`` (used on arming and while idling on the ground)."""
        self.i_vel = [0.0, 0.0, 0.0]
        self.i_rate = [0.0, 0.0, 0.0]
        self.acc_filt = [0.0, 0.0, 0.0]
        self.rate_d_filt = [0.0, 0.0, 0.0]
        self._prev_v: tuple[float, float, float] | None = None
        self._prev_rates: tuple[float, float, float] | None = None
        self.yaw_target_rad = yaw_rad
        self.velocity_setpoint = (0.0, 0.0, 0.0)

    def idle(self, s: FdmState, thrust_fraction: float) -> list[float]:
        """Equal rotor thrust (ground idle or motors off); resets the loops."""
        self.reset(s.yaw_rad)
        return self.mixer.commands([thrust_fraction] * len(self.rotors.max_thrust_n))

    # ------------------------------------------------------------------ the loops

    def speed_limits(self, sp: Setpoint) -> tuple[float, float, float]:
        """(horizontal, climb, descent) speed limits of ``sp``: its own within the parameters'."""
        h_max = (
            min(sp.max_horizontal_speed_m_s, self.v_xy_max)
            if _isset(sp.max_horizontal_speed_m_s)
            else self.v_xy_max
        )
        up = min(sp.max_climb_speed_m_s, self.v_up_max) if _isset(sp.max_climb_speed_m_s) else self.v_up_max
        dn = (
            min(sp.max_descent_speed_m_s, self.v_dn_max)
            if _isset(sp.max_descent_speed_m_s)
            else self.v_dn_max
        )
        return h_max, up, dn

    def velocity_target(self, s: FdmState, sp: Setpoint) -> tuple[float, float, float]:
        """Position P (where a position is set) plus feed-forward, limited in speed."""
        if _isset(sp.north_m) and _isset(sp.east_m):
            vn = self.k_xy * (sp.north_m - s.north_m) + (sp.v_north_m_s if _isset(sp.v_north_m_s) else 0.0)
            ve = self.k_xy * (sp.east_m - s.east_m) + (sp.v_east_m_s if _isset(sp.v_east_m_s) else 0.0)
        else:
            vn = sp.v_north_m_s if _isset(sp.v_north_m_s) else 0.0
            ve = sp.v_east_m_s if _isset(sp.v_east_m_s) else 0.0
        h_max, up, dn = self.speed_limits(sp)
        h = math.hypot(vn, ve)
        if h > h_max > 0.0:
            vn, ve = vn * h_max / h, ve * h_max / h
        if _isset(sp.down_m):
            vd = self.k_z * (sp.down_m - s.down_m) + (sp.v_down_m_s if _isset(sp.v_down_m_s) else 0.0)
        else:
            vd = sp.v_down_m_s if _isset(sp.v_down_m_s) else 0.0
        return vn, ve, _clamp(vd, -up, dn)

    def update(
        self,
        s: FdmState,
        sp: Setpoint,
        velocity_target: tuple[float, float, float] | None = None,
        acceleration_ff: tuple[float, float, float] | list[float] = (0.0, 0.0, 0.0),
    ) -> list[float]:
        """One control step: rotor commands for the state ``s`` and the setpoint ``sp``
        (``velocity_target``: ``self.velocity_target(s, sp)`` or a shaped one; ``acceleration_ff``: the
        shaped setpoint's own acceleration, NED, added to the velocity loop's output as PX4 does)."""
        dt, cfg, rotors = self.dt_s, self.config, self.rotors
        vn_sp, ve_sp, vd_sp = velocity_target or self.velocity_target(s, sp)
        self.velocity_setpoint = (vn_sp, ve_sp, vd_sp)

        # Velocity PID -> acceleration (D on the measured acceleration, low-passed).
        v = (s.v_north_m_s, s.v_east_m_s, s.v_down_m_s)
        if self._prev_v is not None:
            a = self._alpha_vel_d
            for k in range(3):
                self.acc_filt[k] += a * ((v[k] - self._prev_v[k]) / dt - self.acc_filt[k])
        self._prev_v = v
        lim = cfg.velocity_integrator_limit_m_s2
        acc = [0.0, 0.0, 0.0]
        for k, (target, gains) in enumerate(((vn_sp, self.kv_xy), (ve_sp, self.kv_xy), (vd_sp, self.kv_z))):
            err = target - v[k]
            kp, ki, kd = gains
            acc[k] = kp * err + self.i_vel[k] - kd * self.acc_filt[k] + acceleration_ff[k]
            self.i_vel[k] = _clamp(self.i_vel[k] + ki * err * dt, -lim, lim)

        # Specific thrust vector (NED), tilt-limited, at least the minimum collective.
        min_acc = cfg.min_thrust_fraction * self.mixer.max_total_thrust_n / rotors.mass_kg
        fn, fe = acc[0], acc[1]
        fd = min(acc[2] - GRAVITY_M_S2, -min_acc)
        fh = math.hypot(fn, fe)
        fh_max = -fd * self.tan_tilt_max
        if fh > fh_max:
            fn, fe = fn * fh_max / fh, fe * fh_max / fh
        fnorm = math.sqrt(fn * fn + fe * fe + fd * fd)

        # Current attitude (body -> NED rotation, columns rx, ry, rz).
        cr, sr = math.cos(s.roll_rad), math.sin(s.roll_rad)
        cp, spi = math.cos(s.pitch_rad), math.sin(s.pitch_rad)
        cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        rx = (cp * cy, cp * sy, -spi)
        ry = (sr * spi * cy - cr * sy, sr * spi * sy + cr * cy, sr * cp)
        rz = (cr * spi * cy + sr * sy, cr * spi * sy - sr * cy, cr * cp)

        # Heading target.
        yaw_ff = (
            _clamp(sp.yaw_rate_rad_s, -self.rate_max[2], self.rate_max[2])
            if _isset(sp.yaw_rate_rad_s)
            else 0.0
        )
        if _isset(sp.yaw_rad):
            self.yaw_target_rad = sp.yaw_rad
        else:
            self.yaw_target_rad += yaw_ff * dt
        lead = math.radians(cfg.max_yaw_error_deg)
        yaw_err = math.remainder(self.yaw_target_rad - s.yaw_rad, math.tau)
        if abs(yaw_err) > lead:
            yaw_err = math.copysign(lead, yaw_err)
            self.yaw_target_rad = s.yaw_rad + yaw_err
        yaw_d = s.yaw_rad + yaw_err

        # Desired attitude from the thrust direction and the heading (PX4's bodyzToAttitude).
        dz = (-fn / fnorm, -fe / fnorm, -fd / fnorm)
        xc = (math.cos(yaw_d), math.sin(yaw_d), 0.0)
        dy = (dz[1] * xc[2] - dz[2] * xc[1], dz[2] * xc[0] - dz[0] * xc[2], dz[0] * xc[1] - dz[1] * xc[0])
        ny = math.sqrt(dy[0] ** 2 + dy[1] ** 2 + dy[2] ** 2)
        dy = (dy[0] / ny, dy[1] / ny, dy[2] / ny)
        dx = (dy[1] * dz[2] - dy[2] * dz[1], dy[2] * dz[0] - dy[0] * dz[2], dy[0] * dz[1] - dy[1] * dz[0])

        # Geometric attitude error e_R = vee(Rd^T R - R^T Rd) / 2, body frame.
        e = (
            0.5
            * (dz[0] * ry[0] + dz[1] * ry[1] + dz[2] * ry[2] - dy[0] * rz[0] - dy[1] * rz[1] - dy[2] * rz[2]),
            0.5
            * (dx[0] * rz[0] + dx[1] * rz[1] + dx[2] * rz[2] - dz[0] * rx[0] - dz[1] * rx[1] - dz[2] * rx[2]),
            0.5
            * (dy[0] * rx[0] + dy[1] * rx[1] + dy[2] * rx[2] - dx[0] * ry[0] - dx[1] * ry[1] - dx[2] * ry[2]),
        )
        rate_sp = [
            _clamp(-self.k_att[0] * e[0], -self.rate_max[0], self.rate_max[0]),
            _clamp(-self.k_att[1] * e[1], -self.rate_max[1], self.rate_max[1]),
            _clamp(-self.k_att[2] * e[2] + yaw_ff, -self.rate_max[2], self.rate_max[2]),
        ]

        # Rate PID -> angular acceleration -> torque (D on the measured rate).
        rates = (s.roll_rate_rad_s, s.pitch_rate_rad_s, s.yaw_rate_rad_s)
        if self._prev_rates is not None:
            a = self._alpha_rate_d
            for k in range(3):
                self.rate_d_filt[k] += a * ((rates[k] - self._prev_rates[k]) / dt - self.rate_d_filt[k])
        self._prev_rates = rates
        ilim = cfg.rate_integrator_limit_rad_s2
        torque = [0.0, 0.0, 0.0]
        for k in range(3):
            kp, ki, kd = self._rate_gains[k]
            err = rate_sp[k] - rates[k]
            alpha = kp * err + self.i_rate[k] - kd * self.rate_d_filt[k]
            self.i_rate[k] = _clamp(self.i_rate[k] + ki * err * dt, -ilim, ilim)
            torque[k] = rotors.inertia_kg_m2[k] * alpha

        # Collective: the thrust vector projected on the current body z axis.
        thrust_n = rotors.mass_kg * max(-(fn * rz[0] + fe * rz[1] + fd * rz[2]), min_acc)
        return self.mixer.commands(self.mixer.mix(thrust_n, torque[0], torque[1], torque[2]))
