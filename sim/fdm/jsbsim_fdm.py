"""The one adapter between JSBSim (feet, slugs, pounds, structural frame) and AeroBelief (SI, local NED).

Everything JSBSim-specific lives here: loading a model, placing it, reading its state, writing rotor
commands, measuring its rotor map, and detecting crashes (JSBSim never flags one itself).
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import NamedTuple

import jsbsim

from sim.fdm.config import AirframeSpec, FdmConfig, aircraft_path, load_airframe

FT_TO_M = 0.3048
LBF_TO_N = 4.4482216152605
SLUG_TO_KG = 14.593902937
SLUGFT2_TO_KGM2 = 1.3558179483
LBFFT_TO_NM = 1.3558179483
GRAVITY_M_S2 = 9.80665

ObstacleCheck = Callable[[float, float, float], bool]
"""``obstacle_check(north_m, east_m, down_m) -> True`` when the vehicle at that point hits scene geometry."""


class FdmState(NamedTuple):
    """Vehicle state in SI units; position in local NED at the settled spawn point (the home).

    A named tuple, not a frozen dataclass: one is built every physics step (twice with the estimator),
    and a frozen dataclass takes ~4 us to build against ~0.5 us.
    """

    time_s: float
    north_m: float
    east_m: float
    down_m: float
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    yaw_rate_rad_s: float
    height_agl_m: float
    """Height above ground of the resting reference (0 when sitting on the skids)."""
    on_ground: bool
    """Any landing skid carries load."""


class CrashReason(StrEnum):
    STRUCTURE_CONTACT = "structure_contact"
    HARD_TOUCHDOWN = "hard_touchdown"
    TIP_OVER = "tip_over"
    OBSTACLE = "obstacle"


@dataclass(frozen=True, slots=True)
class CrashReport:
    reason: CrashReason
    time_s: float
    north_m: float
    east_m: float
    down_m: float
    detail: str


@dataclass(frozen=True, slots=True)
class RotorMap:
    """What the mixer needs, measured from the model: per-rotor thrust and moment arms, the thrust curve.

    ``*_arm_m`` are body moments (roll, pitch, yaw; N·m) per newton of that rotor's thrust.
    ``curve_fraction[k]`` is the static thrust, as a fraction of full thrust, at ``curve_command[k]``.
    """

    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    max_thrust_n: tuple[float, ...]
    roll_arm_m: tuple[float, ...]
    pitch_arm_m: tuple[float, ...]
    yaw_arm_m: tuple[float, ...]
    curve_command: tuple[float, ...]
    curve_fraction: tuple[float, ...]

    def command_for_fraction(self, fraction: float) -> float:
        """Invert the thrust curve (piecewise linear) for one rotor."""
        fr = self.curve_fraction
        if fraction <= fr[0]:
            return self.curve_command[0]
        if fraction >= fr[-1]:
            return self.curve_command[-1]
        lo, hi = 0, len(fr) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if fr[mid] <= fraction:
                lo = mid
            else:
                hi = mid
        span = fr[hi] - fr[lo]
        t = (fraction - fr[lo]) / span if span > 0 else 0.0
        return self.curve_command[lo] + t * (self.curve_command[hi] - self.curve_command[lo])


class FdmError(RuntimeError):
    """JSBSim refused the model or its placement; the message carries JSBSim's own output."""


@contextlib.contextmanager
def _captured_c_output() -> Iterator[list[str]]:
    """Route the C++ library's stdout/stderr to a buffer (JSBSim prints banners and warnings on load)."""
    captured: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            yield captured
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            captured.append(sink.read().decode("utf-8", "replace"))


class JsbsimQuad:
    """A JSBSim multirotor in SI units: local NED, rotor commands, a measured rotor map, crash rules."""

    def __init__(
        self,
        airframe: str | AirframeSpec,
        config: FdmConfig | None = None,
        *,
        obstacle_check: ObstacleCheck | None = None,
    ) -> None:
        self.config = config or FdmConfig()
        self.airframe = (
            airframe
            if isinstance(airframe, AirframeSpec)
            else load_airframe(airframe, self.config.airframes_dir)
        )
        self.obstacle_check = obstacle_check
        self._fdm = self._load()
        self._gear = self._fdm.get_ground_reactions()
        self._skids, self._structure = self._contact_units()
        self._wow_properties = [f"gear/unit[{i}]/WOW" for i in self._skids]
        self._commands = self.airframe.rotor_command_properties
        self.rotor_map = self._calibrate()
        self.crash: CrashReport | None = None
        self._datum = (0.0, 0.0, 0.0)
        self._rest_agl_ft = 0.0
        self._was_on_ground = True
        self._last_v_down = 0.0
        self._next_obstacle_check_s = 0.0
        self.reset()

    # ------------------------------------------------------------------ loading and placement

    def _load(self) -> jsbsim.FGFDMExec:
        jsbsim.FGJSBBase().debug_lvl = 0
        with (
            _captured_c_output() as output,
            aircraft_path(self.airframe, self.config.airframes_dir) as aircraft_dir,
        ):
            # jsbsim looks for its own data only in the site directories, which misses a jsbsim on
            # sys.path alone (PYTHONPATH, a .pth entry); its package directory is that data root.
            fdm = jsbsim.FGFDMExec(str(Path(jsbsim.__file__).parent))
            fdm.set_debug_level(0)
            if aircraft_dir is not None:
                fdm.set_aircraft_path(str(aircraft_dir.resolve()))
            fdm.set_dt(self.config.dt_s)  # before load_model: lags and filters take the step at load time
            loaded = fdm.load_model(self.airframe.jsbsim_model)
        if not loaded:
            raise FdmError(f"JSBSim could not load {self.airframe.jsbsim_model!r}: {''.join(output).strip()}")
        return fdm

    def _contact_units(self) -> tuple[list[int], list[int]]:
        """Indices of skid (BOGEY) and STRUCTURE contacts; only skids have ``gear/unit[i]/WOW``."""
        pm = self._fdm.get_property_manager()
        skids: list[int] = []
        structure: list[int] = []
        for i in range(self._gear.get_num_gear_units()):
            (skids if pm.hasNode(f"gear/unit[{i}]/WOW") else structure).append(i)
        if not skids:
            raise FdmError(f"{self.airframe.jsbsim_model}: no BOGEY contacts to stand on")
        return skids, structure

    def _place(self, height_agl_m: float) -> None:
        fdm = self._fdm
        lat, lon, alt = self.config.origin_lat_deg, self.config.origin_lon_deg, self.config.origin_alt_m
        fdm["ic/lat-geod-deg"] = lat
        fdm["ic/long-gc-deg"] = lon
        fdm["ic/terrain-elevation-ft"] = alt / FT_TO_M
        fdm["ic/h-agl-ft"] = height_agl_m / FT_TO_M
        fdm["ic/psi-true-deg"] = self.config.initial_yaw_deg
        for prop in ("ic/u-fps", "ic/v-fps", "ic/w-fps", "ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec"):
            fdm[prop] = 0.0
        self.set_commands((0.0, 0.0, 0.0, 0.0))
        with _captured_c_output() as output:
            ok = fdm.run_ic()
        if not ok:
            raise FdmError(f"JSBSim refused the initial conditions: {''.join(output).strip()}")
        if self.airframe.start_engines:
            fdm["propulsion/set-running"] = -1

    def _run(self, seconds: float) -> None:
        for _ in range(round(seconds / self.config.dt_s)):
            self._fdm.run()

    def _calibrate(self) -> RotorMap:
        """Measure thrust and moment arms per rotor and the thrust curve, held down out of ground effect."""
        cfg, fdm = self.config, self._fdm
        self._place(cfg.calibration_height_m)
        fdm["forces/hold-down"] = 1
        n = len(self._commands)

        def wrench(commands: Sequence[float]) -> tuple[float, float, float, float]:
            self.set_commands(commands)
            self._run(cfg.calibration_settle_s)
            return (
                -fdm["forces/fbz-total-lbs"] * LBF_TO_N,
                fdm["moments/l-total-lbsft"] * LBFFT_TO_NM,
                fdm["moments/m-total-lbsft"] * LBFFT_TO_NM,
                fdm["moments/n-total-lbsft"] * LBFFT_TO_NM,
            )

        max_thrust, roll, pitch, yaw = [], [], [], []
        for i in range(n):
            thrust, l_nm, m_nm, n_nm = wrench([1.0 if k == i else 0.0 for k in range(n)])
            if thrust <= 0:
                raise FdmError(f"{self.airframe.jsbsim_model}: rotor {i} gives no thrust at full command")
            max_thrust.append(thrust)
            roll.append(l_nm / thrust)
            pitch.append(m_nm / thrust)
            yaw.append(n_nm / thrust)
        commands = [k / (cfg.calibration_points - 1) for k in range(cfg.calibration_points)]
        fractions = [max(wrench([c] * n)[0], 0.0) / sum(max_thrust) for c in commands]
        for k in range(1, len(fractions)):  # a strictly increasing curve inverts uniquely
            fractions[k] = max(fractions[k], fractions[k - 1] + 1e-9)
        fdm["forces/hold-down"] = 0
        self.set_commands([0.0] * n)
        return RotorMap(
            mass_kg=fdm["inertia/mass-slugs"] * SLUG_TO_KG,
            inertia_kg_m2=(
                fdm["inertia/ixx-slugs_ft2"] * SLUGFT2_TO_KGM2,
                fdm["inertia/iyy-slugs_ft2"] * SLUGFT2_TO_KGM2,
                fdm["inertia/izz-slugs_ft2"] * SLUGFT2_TO_KGM2,
            ),
            max_thrust_n=tuple(max_thrust),
            roll_arm_m=tuple(roll),
            pitch_arm_m=tuple(pitch),
            yaw_arm_m=tuple(yaw),
            curve_command=tuple(commands),
            curve_fraction=tuple(f / fractions[-1] for f in fractions),
        )

    def reset(self) -> None:
        """Spawn at the origin, settle on the skids, and take that point as local (0, 0, 0)."""
        self._place(self.config.spawn_height_m)
        self._run(self.config.settle_s)
        fdm = self._fdm
        self._datum = (
            fdm["position/from-start-neu-n-ft"],
            fdm["position/from-start-neu-e-ft"],
            fdm["position/h-sl-ft"],
        )
        self._rest_agl_ft = fdm["position/h-agl-ft"]
        fdm.set_sim_time(0.0)
        self._was_on_ground = True
        self._last_v_down = 0.0
        self.crash = None
        self._next_obstacle_check_s = fdm.get_sim_time()

    # ------------------------------------------------------------------ stepping

    @property
    def dt_s(self) -> float:
        return self.config.dt_s

    @property
    def time_s(self) -> float:
        return float(self._fdm.get_sim_time())

    def set_commands(self, commands: Sequence[float]) -> None:
        """Normalised rotor commands in [0, 1], PX4 quad-X order."""
        fdm = self._fdm
        for prop, value in zip(self._commands, commands, strict=True):
            fdm[prop] = min(max(value, 0.0), 1.0)

    def set_wind_ned(self, north_m_s: float, east_m_s: float, down_m_s: float) -> None:
        """The air's velocity (NED, where it blows to); the model's aerodynamics act on the airspeed."""
        fdm = self._fdm
        fdm["atmosphere/wind-north-fps"] = north_m_s / FT_TO_M
        fdm["atmosphere/wind-east-fps"] = east_m_s / FT_TO_M
        fdm["atmosphere/wind-down-fps"] = down_m_s / FT_TO_M

    def step(self) -> FdmState:
        """Advance one physics step; returns the new state (and records a crash if one happened)."""
        self._fdm.run()
        state = self.state()
        if self.crash is None:
            self.crash = self._detect_crash(state)
        self._was_on_ground = state.on_ground
        self._last_v_down = state.v_down_m_s
        return state

    def state(self) -> FdmState:
        fdm = self._fdm
        n0, e0, h0 = self._datum
        on_ground = any(fdm[prop] > 0.5 for prop in self._wow_properties)
        return FdmState(
            time_s=fdm.get_sim_time(),
            north_m=(fdm["position/from-start-neu-n-ft"] - n0) * FT_TO_M,
            east_m=(fdm["position/from-start-neu-e-ft"] - e0) * FT_TO_M,
            down_m=-(fdm["position/h-sl-ft"] - h0) * FT_TO_M,
            v_north_m_s=fdm["velocities/v-north-fps"] * FT_TO_M,
            v_east_m_s=fdm["velocities/v-east-fps"] * FT_TO_M,
            v_down_m_s=fdm["velocities/v-down-fps"] * FT_TO_M,
            roll_rad=fdm["attitude/phi-rad"],
            pitch_rad=fdm["attitude/theta-rad"],
            yaw_rad=math.remainder(fdm["attitude/psi-rad"], math.tau),
            roll_rate_rad_s=fdm["velocities/p-rad_sec"],
            pitch_rate_rad_s=fdm["velocities/q-rad_sec"],
            yaw_rate_rad_s=fdm["velocities/r-rad_sec"],
            height_agl_m=(fdm["position/h-agl-ft"] - self._rest_agl_ft) * FT_TO_M,
            on_ground=on_ground,
        )

    # ------------------------------------------------------------------ crash rules

    def _detect_crash(self, s: FdmState) -> CrashReport | None:
        cfg = self.config

        def report(reason: CrashReason, detail: str) -> CrashReport:
            return CrashReport(reason, s.time_s, s.north_m, s.east_m, s.down_m, detail)

        for i in self._structure:
            if self._gear.get_gear_unit(i).get_body_z_force() != 0.0:
                return report(
                    CrashReason.STRUCTURE_CONTACT, f"structure contact point {i} touched the ground"
                )
        if s.on_ground and not self._was_on_ground and self._last_v_down > cfg.crash_touchdown_speed_m_s:
            return report(CrashReason.HARD_TOUCHDOWN, f"touchdown at {self._last_v_down:.1f} m/s")
        if s.on_ground:
            tilt_deg = math.degrees(
                math.acos(max(-1.0, min(1.0, math.cos(s.roll_rad) * math.cos(s.pitch_rad))))
            )
            if tilt_deg > cfg.crash_tilt_deg:
                return report(CrashReason.TIP_OVER, f"tilted {tilt_deg:.0f} deg on the ground")
        if self.obstacle_check is not None and s.time_s >= self._next_obstacle_check_s:
            self._next_obstacle_check_s = s.time_s + cfg.obstacle_check_period_s
            if self.obstacle_check(s.north_m, s.east_m, s.down_m):
                return report(CrashReason.OBSTACLE, "hit scene geometry")
        return None
