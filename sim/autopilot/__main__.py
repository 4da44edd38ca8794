"""``python -m sim.autopilot``: the SITL autopilot, a JSBSim quadrotor behind a PX4-like MAVLink interface."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from sim.autopilot.config import AutopilotConfig
from sim.autopilot.scene import SceneCollisionConfig, load_scene_obstacles
from sim.autopilot.server import SitlAutopilot, install_signal_handlers
from sim.fdm.config import AirframeError


def _origin(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        if len(parts) == 3:
            return float(parts[0]), float(parts[1]), float(parts[2])
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"{text!r}: expected NORTH_M,EAST_M,UP_M (three numbers)")


def _wind(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) == 2:
            return float(parts[0]), float(parts[1])
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"{text!r}: expected NORTH_M_S,EAST_M_S (two numbers)")


def parse_args(argv: list[str] | None = None) -> tuple[AutopilotConfig, SceneCollisionConfig | None]:
    d = AutopilotConfig()
    ap = argparse.ArgumentParser(prog="python -m sim.autopilot", description=__doc__)
    ap.add_argument("--airframe", default=d.airframe, help="a packaged airframe (aerobelief_quad, F450)")
    ap.add_argument("--sysid", type=int, default=d.sysid, help="MAVLink system id")
    ap.add_argument(
        "--mavlink-port", type=int, default=d.mavlink_port, help="API/offboard client port (MAVSDK)"
    )
    ap.add_argument("--mavlink-host", default=d.mavlink_host)
    ap.add_argument("--local-port", type=int, default=d.local_port, help="our end of the API link (0 = any)")
    ap.add_argument(
        "--gcs-port", type=int, default=d.gcs_port, help="ground-station port; 0 disables the link"
    )
    ap.add_argument("--gcs-host", default=d.gcs_host)
    ap.add_argument("--speed", type=float, default=d.speed, help="physics speed-up over wall time (<= 5)")
    ap.add_argument("--home-lat", type=float, default=d.fdm.origin_lat_deg, help="home latitude (deg)")
    ap.add_argument("--home-lon", type=float, default=d.fdm.origin_lon_deg, help="home longitude (deg)")
    ap.add_argument("--home-alt", type=float, default=d.fdm.origin_alt_m, help="home altitude AMSL (m)")
    ap.add_argument("--tlog", type=Path, default=None, help="write all MAVLink traffic to this .tlog")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override a parameter")
    ap.add_argument(
        "--scene-seed", type=int, default=None, help="collide with this generated scene (with --scene-kind)"
    )
    ap.add_argument("--scene-kind", default=None, help="kind of the scene (city_street, park, ...)")
    ap.add_argument(
        "--scene-origin",
        type=_origin,
        default=(0.0, 0.0, 0.0),
        metavar="N,E,UP",
        help="scene-frame position of home (metres; UP = the ground height there)",
    )
    ap.add_argument(
        "--estimator-seed", type=int, default=d.estimator.seed, help="seed of the state estimate's errors"
    )
    ap.add_argument(
        "--perfect-estimate",
        action="store_true",
        help="fly and report the true state (no estimator error): the perfect servo, unlike PX4",
    )
    ap.add_argument(
        "--wind",
        type=_wind,
        default=(d.wind.north_m_s, d.wind.east_m_s),
        metavar="N,E",
        help="mean wind, m/s towards north and east (default calm)",
    )
    ap.add_argument("--gust-sigma", type=float, default=d.wind.gust_sigma_m_s, help="gusts, m/s per axis")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args(argv)
    if (a.scene_seed is None) != (a.scene_kind is None):
        ap.error("--scene-seed and --scene-kind go together")
    params = d.params.model_dump()
    for item in a.param:
        name, sep, value = item.partition("=")
        if not sep or name not in params:
            ap.error(f"--param {item!r}: expected NAME=VALUE with NAME one of {', '.join(params)}")
        params[name] = int(value) if isinstance(params[name], int) else float(value)
    logging.basicConfig(
        level=logging.DEBUG if a.verbose else logging.INFO,
        format="%(asctime)s sitl[%(process)d] %(message)s",
        stream=sys.stderr,
    )
    scene = None
    if a.scene_seed is not None:
        n, e, up = a.scene_origin
        scene = SceneCollisionConfig(
            seed=a.scene_seed, kind=a.scene_kind, origin_north_m=n, origin_east_m=e, origin_up_m=up
        )
    config = AutopilotConfig.model_validate(
        {
            **d.model_dump(),
            "airframe": a.airframe,
            "sysid": a.sysid,
            "mavlink_port": a.mavlink_port,
            "mavlink_host": a.mavlink_host,
            "local_port": a.local_port,
            "gcs_port": a.gcs_port or None,
            "gcs_host": a.gcs_host,
            "speed": a.speed,
            "fdm": {
                **d.fdm.model_dump(),
                "origin_lat_deg": a.home_lat,
                "origin_lon_deg": a.home_lon,
                "origin_alt_m": a.home_alt,
            },
            "tlog": a.tlog,
            "params": params,
            "estimator": {
                **d.estimator.model_dump(),
                "enabled": d.estimator.enabled and not a.perfect_estimate,
                "seed": a.estimator_seed,
            },
            "wind": {
                **d.wind.model_dump(),
                "north_m_s": a.wind[0],
                "east_m_s": a.wind[1],
                "gust_sigma_m_s": a.gust_sigma,
            },
        }
    )
    return config, scene


def main(argv: list[str] | None = None) -> int:
    config, scene = parse_args(argv)
    obstacles = load_scene_obstacles(scene) if scene is not None else None
    try:
        autopilot = SitlAutopilot(config, obstacle_check=obstacles)
    except AirframeError as err:  # a wrong --airframe is a usage error, not a crash
        print(f"error: {err}", file=sys.stderr)
        return 2
    if obstacles is not None:
        obstacles.bind(autopilot.core)
        c = obstacles.config
        logging.getLogger("sim.autopilot").info(
            "scene collisions: %s seed %d, home at scene (%.2f, %.2f, %.2f)", c.kind, c.seed, *c.origin
        )
    install_signal_handlers(autopilot)
    autopilot.run()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
