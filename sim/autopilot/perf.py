"""Real-time factor of the autopilot loop (JSBSim + cascade + flight modes, no MAVLink): steps/s against the
physics rate. Used by ``aerobelief perf sitl --json``."""

from __future__ import annotations

import time

from companion.geometry import GeoPoint
from sim.autopilot.config import AutopilotConfig
from sim.autopilot.flight import FlightCore
from sim.autopilot.params import ParamStore
from sim.fdm.jsbsim_fdm import JsbsimQuad


def measure_realtime_factor(
    airframe: str = "aerobelief_quad", sim_seconds: float = 10.0, config: AutopilotConfig | None = None
) -> dict[str, float | int | str]:
    """Fly a take-off and hover for ``sim_seconds`` as fast as possible and time it.

    ``realtime_factor`` = steps per wall second / physics steps per simulated second (250 at dt 1/250):
    how many times faster than real time one core runs the loop. ``fdm_us_per_step`` times JSBSim alone.
    """
    cfg = config or AutopilotConfig(airframe=airframe)
    fdm = JsbsimQuad(cfg.airframe, cfg.fdm)
    home = GeoPoint(cfg.fdm.origin_lat_deg, cfg.fdm.origin_lon_deg, cfg.fdm.origin_alt_m)
    core = FlightCore(
        fdm,
        ParamStore(cfg.params),
        cfg.controller,
        home,
        cfg.crash_text_prefix,
        estimator=cfg.estimator,
        wind=cfg.wind,
    )
    core.arm()
    core.takeoff(10.0)
    steps = round(sim_seconds / fdm.dt_s)
    start = time.perf_counter()
    for _ in range(steps):
        core.step()
    wall_s = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(steps):
        fdm.step()
    fdm_wall_s = time.perf_counter() - start
    physics_rate_hz = 1.0 / fdm.dt_s
    steps_per_s = steps / wall_s
    return {
        "airframe": cfg.airframe,
        "dt_s": fdm.dt_s,
        "physics_rate_hz": physics_rate_hz,
        "steps": steps,
        "sim_s": steps * fdm.dt_s,
        "wall_s": wall_s,
        "steps_per_s": steps_per_s,
        "realtime_factor": steps_per_s / physics_rate_hz,
        "us_per_step": 1e6 * wall_s / steps,
        "fdm_us_per_step": 1e6 * fdm_wall_s / steps,
        "altitude_reached_m": -core.state.down_m,
    }
