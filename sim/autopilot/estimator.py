"""The state estimate the autopilot believes: the truth plus EKF2-like errors.

PX4 flies on its EKF2 estimate, not on the truth, so a held setpoint is held by the estimate and the
vehicle wanders by the estimate's error; every telemetry message reports the estimate. This model
gives each estimated quantity a first-order Gauss-Markov error (exponentially correlated,
``x <- a x + sigma sqrt(1 - a^2) n`` with ``a = exp(-dt / tau)``; the position errors low-passed, since
EKF2's position is smooth) plus white noise per sample, redrawn at ``EstimatorConfig.rate_hz`` and
held in between. Attitude other than heading, body rates,
height above ground and ground contact stay true (EKF2's tilt error is a few hundredths of a degree;
the rest are sensors or physics). Plain floats and one seeded generator: a run is reproducible, and
the model costs about a microsecond per physics step.
"""

from __future__ import annotations

import math

import numpy as np

from sim.autopilot.config import EstimatorConfig
from sim.fdm.jsbsim_fdm import FdmState


class NormalSource:
    """Standard normal draws from a seeded generator, drawn a block at a time (per value ten times
    cheaper than ``random.gauss``, which is written in Python)."""

    def __init__(self, seed: int, block: int = 4096) -> None:
        self._rng = np.random.default_rng(seed)
        self._block = block
        self._values: list[float] = []
        self._next = 0

    def take(self, count: int) -> list[float]:
        if self._next + count > len(self._values):
            self._values = self._rng.standard_normal(max(self._block, count)).tolist()
            self._next = 0
        start = self._next
        self._next = start + count
        return self._values[start : self._next]


def gauss_markov_coefficients(sigma: float, tau_s: float, dt_s: float) -> tuple[float, float]:
    """(a, b) of ``x <- a x + b n`` (n standard normal): stationary standard deviation ``sigma``."""
    a = math.exp(-dt_s / tau_s)
    return a, sigma * math.sqrt(1.0 - a * a)


class EstimatorModel:
    """``estimate(truth)`` once per physics step; errors change every ``period_steps`` steps."""

    def __init__(self, config: EstimatorConfig, dt_s: float) -> None:
        self.config = config
        self.enabled = config.enabled
        self.period_steps = max(1, round(1.0 / (config.rate_hz * dt_s)))
        sample_s = self.period_steps * dt_s
        c = config
        yaw_sigma, yaw_noise = math.radians(c.yaw_sigma_deg), math.radians(c.yaw_noise_deg)
        sigma_tau = (
            (c.horizontal_position_sigma_m, c.horizontal_position_tau_s),
            (c.horizontal_position_sigma_m, c.horizontal_position_tau_s),
            (c.vertical_position_sigma_m, c.vertical_position_tau_s),
            (c.horizontal_wander_sigma_m, c.horizontal_wander_tau_s),
            (c.horizontal_wander_sigma_m, c.horizontal_wander_tau_s),
            (c.horizontal_velocity_sigma_m_s, c.horizontal_velocity_tau_s),
            (c.horizontal_velocity_sigma_m_s, c.horizontal_velocity_tau_s),
            (c.vertical_velocity_sigma_m_s, c.vertical_velocity_tau_s),
            (yaw_sigma, c.yaw_tau_s),
        )
        self._sigma = [s for s, _ in sigma_tau]
        self._coefficients = [gauss_markov_coefficients(s, t, sample_s) for s, t in sigma_tau]
        self._noise = [c.position_noise_m] * 3 + [c.velocity_noise_m_s] * 3 + [yaw_noise]
        self._smoothing = (
            1.0 - math.exp(-sample_s / c.position_smoothing_s) if c.position_smoothing_s else 1.0
        )
        self.position_error = [0.0] * 3
        """The low-passed correlated position error (north, east, down; m)."""
        self._normals = NormalSource(c.seed)
        self.bias = [0.0] * 9
        """The correlated errors: north, east, down drift (m), north, east wander (m), v_north, v_east,
        v_down (m/s), yaw (rad)."""
        self.error = [0.0] * 7
        """The errors applied now (north, east, down, v_north, v_east, v_down, yaw): the correlated ones
        plus this sample's white noise."""
        self._countdown = 0
        self.reset()

    def reset(self) -> None:
        """Start from the stationary distribution (an estimator that has run for a while)."""
        self.bias = b = [
            s * n for s, n in zip(self._sigma, self._normals.take(len(self._sigma)), strict=True)
        ]
        self.position_error = [b[0] + b[3], b[1] + b[4], b[2]]
        self._draw_noise()
        self._countdown = self.period_steps

    def _draw_noise(self) -> None:
        b, p = self.bias, self.position_error
        correlated = (p[0], p[1], p[2], b[5], b[6], b[7], b[8])
        draws = self._normals.take(len(correlated))
        self.error = [x + sd * n for x, sd, n in zip(correlated, self._noise, draws, strict=True)]

    def _sample(self) -> None:
        draws = self._normals.take(len(self.bias))
        self.bias = b = [
            a * x + b * n for x, (a, b), n in zip(self.bias, self._coefficients, draws, strict=True)
        ]
        k, p = self._smoothing, self.position_error
        for i, raw in enumerate((b[0] + b[3], b[1] + b[4], b[2])):
            p[i] += k * (raw - p[i])
        self._draw_noise()

    def estimate(self, truth: FdmState) -> FdmState:
        """The estimate of ``truth`` now (``truth`` itself when the model is off)."""
        if not self.enabled:
            return truth
        self._countdown -= 1
        if self._countdown <= 0:
            self._countdown = self.period_steps
            self._sample()
        t, n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r, agl, ground = truth
        en, ee, ed, evn, eve, evd, eyaw = self.error
        yaw += eyaw
        if not -math.pi <= yaw <= math.pi:
            yaw = math.remainder(yaw, math.tau)
        # _make skips the named tuple's Python-level __new__: this runs every physics step.
        pos_vel = (n + en, e + ee, d + ed, vn + evn, ve + eve, vd + evd)
        return FdmState._make((t, *pos_vel, roll, pitch, yaw, p, q, r, agl, ground))
