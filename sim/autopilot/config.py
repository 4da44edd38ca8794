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
    """Horizontal velocity P gain ((m/s^2)/(m/s)); PX4 1.8, which here overshoots a 5 m reposition by
    0.24 m and settles within 5 cm after 5.4 s (3.0: 0.11 m, 3.5 s), SIH's drag damping it there."""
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
    MPC_ACC_HOR: float = 3.0
    """Horizontal acceleration of auto modes (m/s^2; PX4 3.0); here also of offboard setpoints, which PX4
    does not shape but whose measured rise on SIH it matches (``sim.autopilot.responses``)."""
    MPC_ACC_HOR_MAX: float = 5.0
    """Horizontal acceleration of manual position mode (m/s^2; PX4 5.0; read and written only: no
    manual mode here)."""
    MPC_JERK_AUTO: float = 4.0
    """Jerk limit of auto modes (m/s^3; PX4 4.0)."""
    MPC_JERK_MAX: float = 8.0
    """Jerk limit of manual position mode (m/s^3; PX4 8.0); here that of offboard setpoints (with
    MPC_JERK_AUTO's 4 the measured rise on SIH came 0.3 s late)."""
    MPC_ACC_UP_MAX: float = 4.0
    """Upward acceleration of auto modes (m/s^2; PX4 4.0)."""
    MPC_ACC_DOWN_MAX: float = 3.0
    """Downward acceleration of auto modes (m/s^2; PX4 3.0)."""
    MPC_YAWRAUTO_MAX: float = 60.0
    """Yaw rate limit of the heading setpoint in auto modes (deg/s; PX4 60)."""
    MPC_YAWRAUTO_ACC: float = 20.0
    """Yaw acceleration limit of the heading setpoint in auto modes (deg/s^2; PX4 20)."""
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
    yaw_rate_p_1_s: float = Field(3.0, gt=0)
    """Yaw rate loop P: 3 reproduces PX4's measured offboard yaw steps (90 deg in 1.0 s, 15 % overshoot;
    see ``sim.autopilot.responses``); 6 turned without overshoot."""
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


class EstimatorConfig(StrictModel):
    """Errors of the state estimate the autopilot flies on and reports (EKF2's, not the truth).

    Each error is first-order Gauss-Markov (exponentially correlated: ``sigma`` its standard deviation,
    ``tau`` its correlation time) plus white noise drawn once per estimator sample. Defaults are sized
    to PX4 main (2026-03, EKF2) on SITL + SIH, measured through MAVSDK: holding a zero-velocity setpoint
    for 15 s, estimate minus truth varied by 0.19 m (median deviation, 3-D) and moved 0.3 m, the
    velocity estimate was biased by ~0.1 m/s, the truth drifted 1.9 m; holding a position setpoint, the
    reported error was 0.61 m (median) at 0.44 m/s. Ours, seeds 0-7: ``sim.autopilot.responses``.
    """

    enabled: bool = True
    """False: the perfect servo (the estimate is the truth)."""
    seed: int = 0
    """Seed of the error processes: a run is reproducible."""
    rate_hz: float = Field(50.0, gt=0)
    """Estimator samples per simulated second (errors are held in between): LOCAL_POSITION_NED's 50 Hz."""
    horizontal_position_sigma_m: float = Field(0.2, ge=0)
    """Slow north and east position drift (GPS-like; over a 15 s hold it moves the error ~0.2 m)."""
    horizontal_position_tau_s: float = Field(20.0, gt=0)
    horizontal_wander_sigma_m: float = Field(0.3, ge=0)
    """Faster north and east position wander, which the position loop chases: with it a held position
    setpoint shows PX4's reported error (SIH: 0.61 m median, 0.44 m/s; ours ~0.3 m, ~0.3 m/s) and the
    estimate-minus-truth spread of the zero-velocity hold (SIH: 0.19 m median deviation)."""
    horizontal_wander_tau_s: float = Field(3.0, gt=0)
    vertical_position_sigma_m: float = Field(0.1, ge=0)
    """Down position error (baro-aided: half the horizontal drift)."""
    vertical_position_tau_s: float = Field(20.0, gt=0)
    position_smoothing_s: float = Field(0.5, ge=0)
    """Low-pass time constant of the position errors: EKF2's position integrates its velocity between
    GPS fusions, so it does not jump (a bare Gauss-Markov wander would move ~3 cm per sample)."""
    horizontal_velocity_sigma_m_s: float = Field(0.2, ge=0)
    """North and east velocity error: the controller holds the estimate, so the vehicle drifts by it,
    and a held position sits off by it over MPC_XY_P (SIH: ~0.1 m/s bias against truth and 1.9 m of
    true drift in a 15 s zero-velocity hold; 0.44 m/s reported in a position hold)."""
    horizontal_velocity_tau_s: float = Field(5.0, gt=0)
    vertical_velocity_sigma_m_s: float = Field(0.05, ge=0)
    """Down velocity error (SIH: 0.5 m of vertical drift in 15 s)."""
    vertical_velocity_tau_s: float = Field(5.0, gt=0)
    yaw_sigma_deg: float = Field(0.4, ge=0)
    """Heading error (magnetometer-aided EKF2: a few tenths of a degree)."""
    yaw_tau_s: float = Field(10.0, gt=0)
    position_noise_m: float = Field(0.005, ge=0)
    """White noise per sample on each position axis."""
    velocity_noise_m_s: float = Field(0.03, ge=0)
    """White noise per sample on each velocity axis (SIH hold: reported speed median 0.086 m/s)."""
    yaw_noise_deg: float = Field(0.2, ge=0)
    """White noise per sample on the heading (SIH hold: yaw error median 0.16 deg, p95 0.64 deg)."""


class WindConfig(StrictModel):
    """Wind on the airframe (JSBSim's atmosphere: aerodynamic drag acts on the airspeed); default calm."""

    north_m_s: float = 0.0
    """Mean wind towards north (the air moves north; NED, like JSBSim's wind-north)."""
    east_m_s: float = 0.0
    """Mean wind towards east."""
    down_m_s: float = 0.0
    """Mean wind downwards."""
    gust_sigma_m_s: float = Field(0.0, ge=0)
    """Standard deviation of the gusts on each horizontal axis (0: steady wind)."""
    gust_vertical_sigma_m_s: float = Field(0.0, ge=0)
    """Standard deviation of the vertical gusts."""
    gust_tau_s: float = Field(2.0, gt=0)
    """Correlation time of the gusts (first-order filtered white noise)."""
    seed: int = 1
    """Seed of the gusts."""
    rate_hz: float = Field(50.0, gt=0)
    """Wind updates per simulated second."""

    @property
    def active(self) -> bool:
        return any((self.north_m_s, self.east_m_s, self.down_m_s, self.gust_sigma_m_s,
                    self.gust_vertical_sigma_m_s))  # fmt: skip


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
    estimator: EstimatorConfig = EstimatorConfig()
    """The state estimate's errors: telemetry and control use the estimate, collisions the truth."""
    wind: WindConfig = WindConfig()
    fdm: FdmConfig = FdmConfig()
    """Physics, including the home position (``fdm.origin_*``: the origin of local NED)."""
    battery: BatteryConfig = BatteryConfig()
    crash_text_prefix: str = "CRASH"
    """STATUSTEXT prefix of a crash report (the companion's vehicle watches for it)."""
