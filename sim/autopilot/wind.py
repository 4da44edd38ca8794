"""Wind and gusts for the simulated vehicle: a mean wind plus first-order Gauss-Markov gusts (seeded).

The wind goes to JSBSim's atmosphere, so the airframe's own drag acts on the airspeed: a steady wind
pushes the vehicle downwind until the velocity integrator holds it.
"""

from __future__ import annotations

from sim.autopilot.config import WindConfig
from sim.autopilot.estimator import NormalSource, gauss_markov_coefficients


class WindModel:
    """``update()`` once per physics step: the wind (NED, m/s) when it changes, else None."""

    def __init__(self, config: WindConfig, dt_s: float) -> None:
        self.config = config
        self.active = config.active
        self.period_steps = max(1, round(1.0 / (config.rate_hz * dt_s)))
        sample_s = self.period_steps * dt_s
        h = gauss_markov_coefficients(config.gust_sigma_m_s, config.gust_tau_s, sample_s)
        v = gauss_markov_coefficients(config.gust_vertical_sigma_m_s, config.gust_tau_s, sample_s)
        self._coefficients = (h, h, v)
        self._normals = NormalSource(config.seed, block=256)
        sigma = (config.gust_sigma_m_s, config.gust_sigma_m_s, config.gust_vertical_sigma_m_s)
        self.gust = [s * n for s, n in zip(sigma, self._normals.take(3), strict=True)]
        """The gust part of the wind now (north, east, down; m/s)."""
        self._countdown = 0

    @property
    def wind_ned(self) -> tuple[float, float, float]:
        c, g = self.config, self.gust
        return c.north_m_s + g[0], c.east_m_s + g[1], c.down_m_s + g[2]

    def update(self) -> tuple[float, float, float] | None:
        if not self.active:
            return None
        self._countdown -= 1
        if self._countdown > 0:
            return None
        self._countdown = self.period_steps
        draws = self._normals.take(3)
        self.gust = [a * x + b * n for x, (a, b), n in zip(self.gust, self._coefficients, draws, strict=True)]
        return self.wind_ned
