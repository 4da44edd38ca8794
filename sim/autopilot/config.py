"""Configuration of the simulated autopilot.

``Px4Params`` are the parameters the autopilot exposes over MAVLink, with PX4's names, units and
meanings (so MAVSDK and ground stations read and write them as on PX4). ``ControllerConfig`` holds the
tunings that have no PX4 equivalent (our rate loop works in physical units). ``AutopilotConfig`` is
the process: ports, identity, speed, home, streams.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from companion.configbase import StrictModel
from sim.fdm.config import FdmConfig


class Px4Params(StrictModel):
    """Defaults of the MAVLink parameters (PX4 names; int fields are INT32, float fields REAL32)."""

    MIS_TAKEOFF_ALT: float = 2.5
    """Take-off altitude above home (m) when the take-off command gives none."""
    RTL_RETURN_ALT: float = 30.0
    """Return altitude above home (m); RTL first climbs to at least this."""
    NAV_ACC_RAD: float = 1.0
    """Horizontal acceptance radius (m) of auto waypoints (RTL arrival over home)."""
    NAV_MC_ALT_RAD: float = 0.8
    """Vertical acceptance (m): take-off is complete within this of its altitude."""
    MPC_XY_P: float = 0.95
    """Horizontal position gain (1/s)."""
    MPC_Z_P: float = 1.0
    """Vertical position gain (1/s)."""
    MPC_XY_VEL_P_ACC: float = 3.0
    """Horizontal velocity P gain ((m/s^2)/(m/s)); PX4's 1.8 overshoots a 5 m step by 13 % here."""
    MPC_XY_VEL_I_ACC: float = 0.4
    """Horizontal velocity I gain ((m/s^2)/m)."""
    MPC_XY_VEL_D_ACC: float = 0.1
    """Horizontal velocity D gain ((m/s^2)/(m/s^2))."""
    MPC_Z_VEL_P_ACC: float = 4.0
    """Vertical velocity P gain."""
    MPC_Z_VEL_I_ACC: float = 2.0
    """Vertical velocity I gain."""
    MPC_Z_VEL_D_ACC: float = 0.0
    """Vertical velocity D gain."""
    MPC_XY_CRUISE: float = 5.0
    """Horizontal cruise speed of auto modes (m/s)."""
    MPC_XY_VEL_MAX: float = 12.0
    """Absolute horizontal speed limit (m/s)."""
    MPC_Z_VEL_MAX_UP: float = 3.0
    """Climb speed limit (m/s)."""
    MPC_Z_VEL_MAX_DN: float = 1.5
    """Descent speed limit (m/s)."""
    MPC_TKO_SPEED: float = 1.5
    """Take-off climb speed (m/s)."""
    MPC_LAND_SPEED: float = 0.7
    """Landing descent speed (m/s)."""
    MPC_TILTMAX_AIR: float = 45.0
    """Tilt limit in flight (deg)."""
    MPC_YAWRAUTO_MAX: float = 45.0
    """Yaw rate limit of auto modes and offboard (deg/s)."""
    MC_ROLL_P: float = 6.5
    """Roll attitude gain (1/s)."""
    MC_PITCH_P: float = 6.5
    """Pitch attitude gain (1/s)."""
    MC_YAW_P: float = 2.8
    """Yaw attitude gain (1/s)."""
    MC_ROLLRATE_MAX: float = 220.0
    """Roll rate limit (deg/s)."""
    MC_PITCHRATE_MAX: float = 220.0
    """Pitch rate limit (deg/s)."""
    MC_YAWRATE_MAX: float = 200.0
    """Yaw rate limit (deg/s)."""
    COM_OF_LOSS_T: float = 1.0
    """Offboard loss timeout (s of wall time): no setpoint for this long triggers COM_OBL_RC_ACT."""
    COM_OBL_RC_ACT: int = 0
    """Offboard-loss failsafe (PX4 values): 0 position, 1 altitude, 2 manual, 5 hold -> Hold;
    3 Return; 4 Land; 6 terminate, 7 disarm -> Land (neither is simulated in the air)."""
    COM_DISARM_PRFLT: float = 10.0
    """Disarm after this long armed on the ground without taking off (s; <= 0 disables)."""
    COM_DISARM_LAND: float = 2.0
    """Disarm after this long landed (s; <= 0 disables)."""
    GF_ACTION: int = 2
    """Geofence breach action (PX4 values): 0 none, 1 warning, 2 hold, 3 return, 4 terminate (lands
    here), 5 land."""
    GF_MAX_HOR_DIST: float = 0.0
    """Maximum horizontal distance from home (m; 0 disables)."""
    GF_MAX_VER_DIST: float = 0.0
    """Maximum altitude above home (m; 0 disables)."""


class ControllerConfig(StrictModel):
    """Tunings of the cascade that have no PX4 parameter (physical units, plain floats)."""

    roll_pitch_rate_p_1_s: float = Field(18.0, gt=0)
    """Rate loop P: angular acceleration per rate error ((rad/s^2)/(rad/s))."""
    roll_pitch_rate_i_1_s2: float = Field(8.0, ge=0)
    """Rate loop I."""
    roll_pitch_rate_d: float = Field(0.15, ge=0)
    """Rate loop D on the measured rate (s)."""
    yaw_rate_p_1_s: float = Field(6.0, gt=0)
    """Yaw rate loop P."""
    yaw_rate_i_1_s2: float = Field(2.0, ge=0)
    """Yaw rate loop I."""
    rate_integrator_limit_rad_s2: float = Field(5.0, gt=0)
    """Clamp on each rate integrator (angular acceleration)."""
    rate_d_cutoff_hz: float = Field(30.0, gt=0)
    """Low-pass cut-off of the rate derivative."""
    velocity_d_cutoff_hz: float = Field(5.0, gt=0)
    """Low-pass cut-off of the velocity derivative (the D term of the velocity loop)."""
    velocity_integrator_limit_m_s2: float = Field(4.0, gt=0)
    """Clamp on each velocity integrator (acceleration)."""
    max_yaw_error_deg: float = Field(60.0, gt=0, le=170)
    """The attitude setpoint leads the heading by at most this (keeps the geometric yaw error monotone)."""
    min_thrust_fraction: float = Field(0.08, ge=0, lt=1)
    """Lowest collective thrust in flight, as a fraction of full thrust (keeps attitude authority)."""
    idle_thrust_fraction: float = Field(0.05, ge=0, lt=1)
    """Rotor thrust of an armed vehicle idling on the ground (PX4's spin idle)."""
    landed_time_s: float = Field(0.3, gt=0)
    """Skid contact this long with low vertical speed makes the vehicle landed."""
    landed_max_speed_m_s: float = Field(0.3, gt=0)
    """Vertical speed below which skid contact can count as landed."""
    rtl_arrival_speed_m_s: float = Field(0.5, gt=0)
    """RTL starts its landing over home once slower than this (and within NAV_ACC_RAD)."""
    takeoff_trigger_m_s: float = Field(0.2, gt=0)
    """A landed vehicle leaves ground idle when its velocity target climbs faster than this."""


class StreamRates(StrictModel):
    """Telemetry rates (Hz, wall clock) of one link; 0 disables a stream."""

    heartbeat: float = 1.0
    sys_status: float = 2.0
    extended_sys_state: float = 5.0
    attitude: float = 50.0
    attitude_quaternion: float = 50.0
    local_position_ned: float = 50.0
    global_position_int: float = 50.0
    gps_raw_int: float = 5.0
    battery_status: float = 1.0
    home_position: float = 1.0
    distance_sensor: float = 10.0
    altitude: float = 10.0


class BatteryConfig(StrictModel):
    """A linear battery model (enough for BATTERY_STATUS and SYS_STATUS)."""

    cells: int = Field(4, ge=1)
    full_cell_v: float = 4.2
    empty_cell_v: float = 3.5
    endurance_s: float = Field(1200.0, gt=0)
    """Armed time that empties the battery (simulated seconds)."""


class AutopilotConfig(StrictModel):
    """The SITL autopilot process."""

    airframe: str = "aerobelief_quad"
    """Airframe name (airframes/<name>.yaml)."""
    sysid: int = Field(1, ge=1, le=255)
    """MAVLink system id (the autopilot is component 1)."""
    mavlink_port: int = Field(14540, ge=1, le=65535)
    """UDP port of the API/offboard client (MAVSDK listens here: udpin://0.0.0.0:14540)."""
    mavlink_host: str = "127.0.0.1"
    local_port: int = Field(0, ge=0, le=65535)
    """Our end of the API link (PX4 uses 14580; 0 = any free port)."""
    gcs_port: int | None = Field(14550, ge=1, le=65535)
    """UDP port of a ground station (QGroundControl listens on 14550); None disables the link."""
    gcs_host: str = "127.0.0.1"
    gcs_local_port: int = Field(0, ge=0, le=65535)
    """Our end of the ground-station link (PX4 uses 18570; 0 = any free port)."""
    speed: float = Field(1.0, gt=0, le=5.0)
    """Physics speed-up over wall time; protocol timers (heartbeat, offboard loss) stay on wall time."""
    tlog: Path | None = None
    """Write every MAVLink message in and out to this telemetry log (QGC .tlog format)."""
    max_catch_up_steps: int = Field(50, ge=1)
    """Physics steps per loop pass at most; beyond that the simulation slows instead of bursting."""
    api_streams: StreamRates = StreamRates()
    gcs_streams: StreamRates = StreamRates(
        attitude=10.0, attitude_quaternion=10.0, local_position_ned=10.0, global_position_int=10.0
    )
    params: Px4Params = Px4Params()
    controller: ControllerConfig = ControllerConfig()
    fdm: FdmConfig = FdmConfig()
    """Physics, including the home position (``fdm.origin_*``: the origin of local NED)."""
    battery: BatteryConfig = BatteryConfig()
    crash_text_prefix: str = "CRASH"
    """STATUSTEXT prefix of a crash report (the companion's vehicle watches for it)."""
