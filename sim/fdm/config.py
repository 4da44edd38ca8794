"""Configuration of the JSBSim flight-dynamics adapter and of the airframe descriptions it loads.

An airframe is a JSBSim model plus a small YAML map (``airframes/<name>.yaml``, the px4-jsbsim-bridge
layout: model XML and an actuator property map side by side). Mass, inertia, rotor geometry and the
thrust curve are not written down twice: the adapter reads them from JSBSim or measures them.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import Field, ValidationError

from companion.configbase import StrictModel

AIRFRAMES_DIR = Path(__file__).resolve().parents[2] / "airframes"
"""The repository's airframe directory (JSBSim models and their actuator maps)."""


class AirframeSpec(StrictModel):
    """One airframe: which JSBSim model, where it lives, and which properties command its rotors."""

    jsbsim_model: str
    """Model name as JSBSim knows it (``<aircraft_dir>/<name>/<name>.xml``)."""
    aircraft_dir: str | None = None
    """Aircraft directory relative to the airframes directory; None = the models shipped with jsbsim."""
    rotor_command_properties: tuple[str, str, str, str]
    """Normalised [0, 1] command property of each rotor, PX4 quad-X order: FR, RL, FL, RR."""
    start_engines: bool = False
    """Set ``propulsion/set-running`` after initialisation (models with JSBSim engines)."""
    description: str = ""


class FdmConfig(StrictModel):
    """The JSBSim adapter: step, placement, settling, calibration and crash rules."""

    dt_s: float = Field(1.0 / 250.0, gt=0, le=0.02)
    """Physics step (s); set before the model is loaded so filters and lags use it."""
    airframes_dir: Path = AIRFRAMES_DIR
    """Where airframe YAML files and our own JSBSim models live."""
    origin_lat_deg: float = Field(47.397742, ge=-90, le=90)
    """Spawn point = home = origin of local NED (PX4 SITL's default home, Zurich)."""
    origin_lon_deg: float = Field(8.545594, ge=-180, le=180)
    origin_alt_m: float = 488.0
    """Ground altitude above mean sea level at the origin."""
    initial_yaw_deg: float = 0.0
    """Heading at spawn (0 = north)."""
    spawn_height_m: float = Field(0.2, gt=0)
    """Initial height of the CG above ground before the vehicle settles on its skids."""
    settle_s: float = Field(1.5, ge=0)
    """Time the vehicle rests on its skids before the local frame datum is taken."""
    calibration_height_m: float = Field(20.0, gt=1)
    """Height at which the rotor thrust and moment maps are measured (held down, out of ground contact)."""
    calibration_settle_s: float = Field(0.8, gt=0)
    """Time each calibration command is held so motor lags and spin-up settle."""
    calibration_points: int = Field(11, ge=3)
    """Commands 0..1 sampled for the thrust curve."""
    crash_touchdown_speed_m_s: float = Field(3.0, gt=0)
    """A touchdown faster than this (descent speed at first skid contact) is a crash."""
    crash_tilt_deg: float = Field(45.0, gt=0, lt=180)
    """Tilt beyond this while on the ground is a crash (tipped over)."""
    obstacle_check_period_s: float = Field(0.02, gt=0)
    """How often the scene-geometry collision hook is asked (s of simulated time)."""


class AirframeError(ValueError):
    """An airframe that cannot be loaded; the message names the file and the reason."""


def load_airframe(name: str, airframes_dir: Path = AIRFRAMES_DIR) -> AirframeSpec:
    """Read ``<airframes_dir>/<name>.yaml``."""
    path = airframes_dir / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in airframes_dir.glob("*.yaml"))
        raise AirframeError(f"{path}: no such airframe; known airframes: {', '.join(known) or 'none'}")
    try:
        return AirframeSpec.model_validate(yaml.safe_load(path.read_text(encoding="utf-8")))
    except (ValidationError, yaml.YAMLError) as err:
        raise AirframeError(f"{path}: {err}") from None
