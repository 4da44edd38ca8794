"""The SITL autopilot process: JSBSim + cascade + flight modes behind a PX4-speaking MAVLink 2 UDP interface.

What it says and answers follows PX4 closely enough that MAVSDK treats it as PX4 (see
notes/mavsdk-px4.md): PX4 heartbeats and custom modes, SYS_STATUS with PREARM_CHECK, a COMMAND_ACK to the
sender of every COMMAND_LONG/COMMAND_INT addressed to us, PX4's offboard rules, bytewise INT32
parameters, and the mission protocol for fences. Physics runs ``speed`` times faster than wall time;
heartbeats, streams and the offboard-loss timer stay on wall time.
"""

from __future__ import annotations

import logging
import math
import select
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import FrameType

from pymavlink.dialects.v20 import common as mavlink

from companion.geometry import GeoPoint, global_to_local_ne, local_ne_to_global
from sim.autopilot.config import AutopilotConfig, StreamRates
from sim.autopilot.control import Setpoint
from sim.autopilot.flight import FlightCore, FlightMode, mode_from_px4, px4_custom_mode
from sim.autopilot.geofence import FenceError, FenceItem
from sim.autopilot.link import TlogWriter, UdpLink
from sim.autopilot.params import ParamStore, decode_bytewise
from sim.fdm.jsbsim_fdm import JsbsimQuad, ObstacleCheck

log = logging.getLogger("sim.autopilot")

NAN = math.nan
FORCE_MAGIC = 21196.0
"""param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces the command."""

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
)
PX4_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL

# SET_POSITION_TARGET type_mask bits (set = ignore).
_IGNORE_POSITION = 0b111
_IGNORE_VELOCITY = 0b111 << 3
_IGNORE_YAW = 1 << 10
_IGNORE_YAW_RATE = 1 << 11
_LOCAL_FRAMES = {mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_FRD}
_OFFSET_FRAMES = {mavlink.MAV_FRAME_LOCAL_OFFSET_NED}
_BODY_FRAMES = {mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED, mavlink.MAV_FRAME_BODY_FRD}
_GLOBAL_RELATIVE_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}

_MISSION_RETRY_S = 0.5
_MISSION_RETRIES = 5
_RANGEFINDER_MIN_CM = 10
_RANGEFINDER_MAX_CM = 4000
_GPS_EPH_CM = 70
_GPS_EPV_CM = 100
_GPS_SATELLITES = 12
_CPU_LOAD_PERMILLE = 100
_NO_TEMPERATURE = 32767
_NO_CELL = 65535
_NO_COURSE = 65535


@dataclass(slots=True)
class _Upload:
    """A fence upload in progress (mission protocol, vehicle side)."""

    link: UdpLink
    peer: tuple[int, int]
    count: int
    items: list[FenceItem] = field(default_factory=list)
    last_request_s: float = 0.0
    retries: int = 0


class SitlAutopilot:
    """The autopilot: owns the FDM, the flight core, the links and the loop."""

    def __init__(self, config: AutopilotConfig, obstacle_check: ObstacleCheck | None = None) -> None:
        self.config = config
        self.sysid = config.sysid
        f = config.fdm
        self.home = GeoPoint(f.origin_lat_deg, f.origin_lon_deg, f.origin_alt_m)
        fdm = JsbsimQuad(config.airframe, f, obstacle_check=obstacle_check)
        self.params = ParamStore(config.params)
        self.core = FlightCore(
            fdm,
            self.params,
            config.controller,
            self.home,
            config.crash_text_prefix,
            estimator=config.estimator,
            wind=config.wind,
        )
        self.tlog = TlogWriter(config.tlog) if config.tlog is not None else None
        self.links = [
            UdpLink(
                "api", (config.mavlink_host, config.mavlink_port), config.local_port, self.sysid, self.tlog
            )
        ]
        streams = {"api": config.api_streams}
        if config.gcs_port is not None:
            self.links.append(
                UdpLink(
                    "gcs", (config.gcs_host, config.gcs_port), config.gcs_local_port, self.sysid, self.tlog
                )
            )
            streams["gcs"] = config.gcs_streams
        self._builders: dict[str, Callable[[], mavlink.MAVLink_message]] = {
            name: getattr(self, f"_msg_{name}") for name in StreamRates.model_fields
        }
        self._stream_by_msgid = {
            getattr(mavlink, f"MAVLINK_MSG_ID_{name.upper()}"): name for name in self._builders
        }
        now = time.monotonic()
        self._streams: dict[str, dict[str, list[float]]] = {
            link.name: {
                name: [1.0 / rate if rate > 0 else 0.0, now]
                for name, rate in streams[link.name].model_dump().items()
            }
            for link in self.links
        }
        self._defaults = {name: dict(rates) for name, rates in self._streams.items()}
        self._last_setpoint_s = -math.inf
        self._upload: _Upload | None = None
        self._stop = False
        self.steps = 0

    # ------------------------------------------------------------------ the loop

    def stop(self, *_args: object) -> None:
        self._stop = True

    def run(self, duration_s: float | None = None) -> None:
        """Serve until ``stop()`` (SIGINT/SIGTERM in the process) or for ``duration_s`` of wall time."""
        cfg = self.config
        dt_wall = self.core.fdm.dt_s / cfg.speed
        start = time.monotonic()
        next_step = start
        sockets = [link.sock for link in self.links]
        log.info(
            "sysid %d airframe %s speed %.1fx: api udp %s:%d (local %d)%s",
            self.sysid,
            cfg.airframe,
            cfg.speed,
            cfg.mavlink_host,
            cfg.mavlink_port,
            self.links[0].local_port,
            f", gcs udp {cfg.gcs_host}:{cfg.gcs_port}" if cfg.gcs_port is not None else "",
        )
        try:
            while not self._stop:
                now = time.monotonic()
                if duration_s is not None and now - start >= duration_s:
                    break
                steps = 0
                while next_step <= now and steps < cfg.max_catch_up_steps:
                    self.core.step()
                    self.steps += 1
                    steps += 1
                    next_step += dt_wall
                if next_step < now:  # behind: run slower rather than burst
                    next_step = now
                self._service(time.monotonic())
                wait = next_step - time.monotonic()
                if wait > 0:
                    select.select(sockets, [], [], wait)
        finally:
            self.close()

    def close(self) -> None:
        for link in self.links:
            link.close()
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None

    def _service(self, now: float) -> None:
        for link in self.links:
            for msg in link.receive():
                self.handle_message(link, msg, now)
        core = self.core
        if core.mode == FlightMode.OFFBOARD and now - self._last_setpoint_s > self.params.get_float(
            "COM_OF_LOSS_T"
        ):
            core.offboard_lost()
        self._retry_upload(now)
        for event in core.events:
            log.info("%s", event.text)
            self._broadcast(
                mavlink.MAVLink_statustext_message(event.severity, event.text[:50].encode(), 0, 0)
            )
        core.events.clear()
        if core.changed:
            core.changed = False
            self._broadcast(self._msg_heartbeat())
        for link in self.links:
            for name, slot in self._streams[link.name].items():
                interval, due = slot
                if interval > 0 and now >= due:
                    link.send(self._builders[name]())
                    slot[1] = due + interval if now - due < interval else now + interval

    def _broadcast(self, msg: mavlink.MAVLink_message) -> None:
        for link in self.links:
            link.send(msg)

    # ------------------------------------------------------------------ dispatch

    def _for_us(self, msg: mavlink.MAVLink_message) -> bool:
        return getattr(msg, "target_system", 0) in (0, self.sysid) and getattr(
            msg, "target_component", 0
        ) in (
            0,
            mavlink.MAV_COMP_ID_AUTOPILOT1,
        )

    def handle_message(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        """Dispatch one received message (``now``: wall-clock monotonic seconds)."""
        kind = msg.get_type()
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                link.send(mavlink.MAVLink_timesync_message(time.monotonic_ns(), msg.ts1))
            return
        if kind in ("HEARTBEAT", "BAD_DATA") or not self._for_us(msg):
            return
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is not None:
            handler(link, msg, now)

    def _ack(
        self, link: UdpLink, msg: mavlink.MAVLink_message, command: int, result: int, reason: str = ""
    ) -> None:
        link.send(
            mavlink.MAVLink_command_ack_message(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )
        if reason:
            log.info("command %d -> %d: %s", command, result, reason)
            link.send(
                mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, reason[:50].encode(), 0, 0)
            )

    # ------------------------------------------------------------------ commands

    def _on_command_long(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(link, msg, msg.command, p, now)

    def _on_command_int(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        lat = msg.x * 1e-7 if msg.x != 0 else NAN
        lon = msg.y * 1e-7 if msg.y != 0 else NAN
        self._command(
            link, msg, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, lat, lon, msg.z), now
        )

    def _command(
        self, link: UdpLink, msg: mavlink.MAVLink_message, command: int, p: tuple[float, ...], now: float
    ) -> None:
        core = self.core
        accepted, denied = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED
        follow: mavlink.MAVLink_message | None = None
        reason: str | None = None
        result = accepted
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                reason = core.arm()
                reason = f"Arming denied: {reason}" if reason else None
            else:
                reason = core.disarm(force=p[1] == FORCE_MAGIC)
                reason = f"Disarming denied: {reason}" if reason else None
        elif command == mavlink.MAV_CMD_NAV_TAKEOFF:
            altitude = (
                p[6] - self.home.absolute_altitude_m
                if math.isfinite(p[6])
                else self.params.get_float("MIS_TAKEOFF_ALT")
            )
            reason = core.takeoff(altitude)
            reason = f"Takeoff denied: {reason}" if reason else None
        elif command == mavlink.MAV_CMD_NAV_LAND:
            reason = core.land()
        elif command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            reason = core.return_to_launch()
        elif command == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            reason = core.hold()
        elif command == mavlink.MAV_CMD_DO_SET_MODE:
            result, reason = self._set_mode(int(p[0]), int(p[1]), int(p[2]), now)
        elif command == mavlink.MAV_CMD_DO_REPOSITION:
            reason = self._reposition(p)
        elif command in (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = (
                int(p[0])
                if command == mavlink.MAV_CMD_REQUEST_MESSAGE
                else mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            )
            follow = self._requested(msg_id)
            if follow is None:
                result = mavlink.MAV_RESULT_UNSUPPORTED
        elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(link, int(p[0]), p[1], now)
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        if reason is not None and result == accepted:
            result = denied
        self._ack(link, msg, command, result, reason or "")
        if follow is not None:
            link.send(follow)

    def _set_mode(self, base_mode: int, main: int, sub: int, now: float) -> tuple[int, str | None]:
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED, "only PX4 custom modes are supported"
        mode = mode_from_px4(main, sub)
        if mode is None:
            return mavlink.MAV_RESULT_DENIED, f"mode {main}/{sub} is not available (no RC, no mission)"
        if mode == FlightMode.OFFBOARD and now - self._last_setpoint_s > self.params.get_float(
            "COM_OF_LOSS_T"
        ):
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "Offboard denied: no setpoints streaming"
        return mavlink.MAV_RESULT_ACCEPTED, self.core.set_mode(mode)

    def _reposition(self, p: tuple[float, ...]) -> str | None:
        if not self.core.armed or self.core.landed:
            return "Reposition denied: not flying"
        s = self.core.state
        north, east = s.north_m, s.east_m
        if math.isfinite(p[4]) and math.isfinite(p[5]):
            north, east = global_to_local_ne(self.home, p[4], p[5])
        down = -(p[6] - self.home.absolute_altitude_m) if math.isfinite(p[6]) else NAN
        return self.core.hold(north, east, down, p[3])

    def _requested(self, msg_id: int) -> mavlink.MAVLink_message | None:
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._msg_autopilot_version()
        name = self._stream_by_msgid.get(msg_id)
        return self._builders[name]() if name is not None else None

    def _set_interval(self, link: UdpLink, msg_id: int, interval_us: float, now: float) -> int:
        name = self._stream_by_msgid.get(msg_id)
        if name is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        slot = self._streams[link.name][name]
        if interval_us < 0:
            slot[0] = 0.0
        elif interval_us == 0:
            slot[0] = self._defaults[link.name][name][0]
        else:
            slot[0] = interval_us * 1e-6
        slot[1] = now
        return mavlink.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ offboard setpoints

    def _on_set_mode(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        self._set_mode(msg.base_mode, (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF, now)

    def _on_set_position_target_local_ned(
        self, link: UdpLink, msg: mavlink.MAVLink_message, now: float
    ) -> None:
        frame, mask = msg.coordinate_frame, msg.type_mask
        s = self.core.state
        if frame in _LOCAL_FRAMES:
            n, e, d = msg.x, msg.y, msg.z
            vn, ve, vd = msg.vx, msg.vy, msg.vz
        elif frame in _OFFSET_FRAMES:
            n, e, d = s.north_m + msg.x, s.east_m + msg.y, s.down_m + msg.z
            vn, ve, vd = msg.vx, msg.vy, msg.vz
        elif frame in _BODY_FRAMES:  # heading-rotated, as PX4 does
            c, si = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
            n, e, d = s.north_m + c * msg.x - si * msg.y, s.east_m + si * msg.x + c * msg.y, s.down_m + msg.z
            vn, ve, vd = c * msg.vx - si * msg.vy, si * msg.vx + c * msg.vy, msg.vz
        else:
            return
        self._accept_setpoint(
            mask,
            (n, e, d),
            (vn, ve, vd),
            msg.yaw + (s.yaw_rad if frame in _BODY_FRAMES else 0.0),
            msg.yaw_rate,
            now,
        )

    def _on_set_position_target_global_int(
        self, link: UdpLink, msg: mavlink.MAVLink_message, now: float
    ) -> None:
        frame = msg.coordinate_frame
        if frame != mavlink.MAV_FRAME_GLOBAL_INT and frame not in _GLOBAL_RELATIVE_FRAMES:
            return
        n, e = global_to_local_ne(self.home, msg.lat_int * 1e-7, msg.lon_int * 1e-7)
        d = -msg.alt if frame in _GLOBAL_RELATIVE_FRAMES else -(msg.alt - self.home.absolute_altitude_m)
        self._accept_setpoint(msg.type_mask, (n, e, d), (msg.vx, msg.vy, msg.vz), msg.yaw, msg.yaw_rate, now)

    def _accept_setpoint(
        self,
        mask: int,
        position: tuple[float, float, float],
        velocity: tuple[float, float, float],
        yaw: float,
        yaw_rate: float,
        now: float,
    ) -> None:
        use_pos = not mask & _IGNORE_POSITION
        use_vel = not mask & _IGNORE_VELOCITY
        if not (use_pos or use_vel):
            return  # attitude/acceleration-only setpoints are not simulated
        n, e, d = position if use_pos else (NAN, NAN, NAN)
        vn, ve, vd = velocity if use_vel else (NAN, NAN, NAN)
        self._last_setpoint_s = now
        self.core.set_offboard_setpoint(
            Setpoint(
                north_m=n,
                east_m=e,
                down_m=d,
                v_north_m_s=vn,
                v_east_m_s=ve,
                v_down_m_s=vd,
                yaw_rad=yaw if not mask & _IGNORE_YAW else NAN,
                yaw_rate_rad_s=yaw_rate if not mask & _IGNORE_YAW_RATE else NAN,
            )
        )

    # ------------------------------------------------------------------ parameters

    def _param_value(self, name: str) -> mavlink.MAVLink_message:
        p = self.params
        return mavlink.MAVLink_param_value_message(
            name.encode(), p.wire_value(name), p.type_of(name), len(p), p.index_of(name)
        )

    def _on_param_request_read(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        name = msg.param_id if msg.param_index < 0 else self.params.name_at(msg.param_index)
        if name is not None and name in self.params:
            link.send(self._param_value(name))

    def _on_param_request_list(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        for name in self.params:
            link.send(self._param_value(name))

    def _on_param_set(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        name = msg.param_id
        if name not in self.params:
            return
        self.params.set(name, decode_bytewise(msg.param_value, msg.param_type))
        self._broadcast(self._param_value(name))

    # ------------------------------------------------------------------ mission protocol (fences)

    def _mission_ack(self, link: UdpLink, peer: tuple[int, int], result: int, mission_type: int) -> None:
        link.send(mavlink.MAVLink_mission_ack_message(peer[0], peer[1], result, mission_type))

    def _request_item(self, up: _Upload, now: float) -> None:
        up.last_request_s = now
        up.link.send(
            mavlink.MAVLink_mission_request_int_message(
                up.peer[0], up.peer[1], len(up.items), mavlink.MAV_MISSION_TYPE_FENCE
            )
        )

    def _on_mission_count(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.mission_type != mavlink.MAV_MISSION_TYPE_FENCE:
            self._mission_ack(link, peer, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        if msg.count == 0:
            self.core.geofence.clear()
            self._upload = None
            self._mission_ack(link, peer, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type)
            return
        self._upload = _Upload(link, peer, msg.count)
        self._request_item(self._upload, now)

    def _on_mission_item_int(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        up = self._upload
        if up is None or msg.mission_type != mavlink.MAV_MISSION_TYPE_FENCE:
            return
        if msg.seq != len(up.items):
            self._request_item(up, now)
            return
        up.items.append(FenceItem(msg.command, msg.param1, msg.x * 1e-7, msg.y * 1e-7, msg.frame))
        up.retries = 0
        if len(up.items) < up.count:
            self._request_item(up, now)
            return
        self._upload = None
        try:
            self.core.geofence.load(tuple(up.items))
        except FenceError as err:
            log.warning("fence rejected: %s", err)
            self._mission_ack(link, up.peer, mavlink.MAV_MISSION_INVALID, mavlink.MAV_MISSION_TYPE_FENCE)
            return
        log.info(
            "geofence: %d polygons, %d circles",
            len(self.core.geofence.polygons),
            len(self.core.geofence.circles),
        )
        self._mission_ack(link, up.peer, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_FENCE)

    def _retry_upload(self, now: float) -> None:
        up = self._upload
        if up is None or now - up.last_request_s < _MISSION_RETRY_S:
            return
        if up.retries >= _MISSION_RETRIES:
            self._mission_ack(
                up.link, up.peer, mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_TYPE_FENCE
            )
            self._upload = None
            return
        up.retries += 1
        self._request_item(up, now)

    def _on_mission_request_list(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        count = len(self.core.geofence.items) if msg.mission_type == mavlink.MAV_MISSION_TYPE_FENCE else 0
        link.send(
            mavlink.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), count, msg.mission_type
            )
        )

    def _on_mission_request_int(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        items = self.core.geofence.items if msg.mission_type == mavlink.MAV_MISSION_TYPE_FENCE else ()
        if not 0 <= msg.seq < len(items):
            self._mission_ack(
                link,
                (msg.get_srcSystem(), msg.get_srcComponent()),
                mavlink.MAV_MISSION_INVALID_SEQUENCE,
                msg.mission_type,
            )
            return
        it = items[msg.seq]
        link.send(
            mavlink.MAVLink_mission_item_int_message(
                msg.get_srcSystem(), msg.get_srcComponent(), msg.seq, it.frame, it.command, 0, 1,
                it.param1, 0.0, 0.0, 0.0, round(it.latitude_deg * 1e7), round(it.longitude_deg * 1e7), 0.0,
                msg.mission_type,
            )
        )  # fmt: skip

    _on_mission_request = _on_mission_request_int

    def _on_mission_clear_all(self, link: UdpLink, msg: mavlink.MAVLink_message, now: float) -> None:
        if msg.mission_type in (mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_ALL):
            self.core.geofence.clear()
        self._mission_ack(
            link,
            (msg.get_srcSystem(), msg.get_srcComponent()),
            mavlink.MAV_MISSION_ACCEPTED,
            msg.mission_type,
        )

    # ------------------------------------------------------------------ telemetry messages

    def _time_boot_ms(self) -> int:
        return int(self.core.state.time_s * 1000.0)

    def _battery_fraction(self) -> float:
        return max(0.0, 1.0 - self.core.armed_time_s / self.config.battery.endurance_s)

    def _battery_cell_v(self) -> float:
        b = self.config.battery
        return b.empty_cell_v + (b.full_cell_v - b.empty_cell_v) * self._battery_fraction()

    def _msg_heartbeat(self) -> mavlink.MAVLink_message:
        core = self.core
        base = (
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
            | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        )
        if core.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = (
            mavlink.MAV_STATE_EMERGENCY
            if core.crash is not None
            else mavlink.MAV_STATE_ACTIVE
            if core.armed
            else mavlink.MAV_STATE_STANDBY
        )
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base, px4_custom_mode(core.mode), status, 3
        )

    def _msg_sys_status(self) -> mavlink.MAVLink_message:
        core = self.core
        present = SENSORS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
        if core.geofence.items:
            present |= mavlink.MAV_SYS_STATUS_GEOFENCE
        health = present if core.armable else present & ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
        return mavlink.MAVLink_sys_status_message(
            onboard_control_sensors_present=present,
            onboard_control_sensors_enabled=present,
            onboard_control_sensors_health=health,
            load=_CPU_LOAD_PERMILLE,
            voltage_battery=round(self._battery_cell_v() * self.config.battery.cells * 1000),
            current_battery=-1,
            battery_remaining=round(100 * self._battery_fraction()),
            drop_rate_comm=0,
            errors_comm=0,
            errors_count1=0,
            errors_count2=0,
            errors_count3=0,
            errors_count4=0,
        )

    def _msg_extended_sys_state(self) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_extended_sys_state_message(
            mavlink.MAV_VTOL_STATE_UNDEFINED, self.core.landed_state
        )

    def _msg_attitude(self) -> mavlink.MAVLink_message:
        s = self.core.state
        return mavlink.MAVLink_attitude_message(
            self._time_boot_ms(),
            s.roll_rad,
            s.pitch_rad,
            s.yaw_rad,
            s.roll_rate_rad_s,
            s.pitch_rate_rad_s,
            s.yaw_rate_rad_s,
        )

    def _msg_attitude_quaternion(self) -> mavlink.MAVLink_message:
        s = self.core.state
        cr, sr = math.cos(s.roll_rad / 2), math.sin(s.roll_rad / 2)
        cp, sp = math.cos(s.pitch_rad / 2), math.sin(s.pitch_rad / 2)
        cy, sy = math.cos(s.yaw_rad / 2), math.sin(s.yaw_rad / 2)
        return mavlink.MAVLink_attitude_quaternion_message(
            self._time_boot_ms(),
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            s.roll_rate_rad_s,
            s.pitch_rate_rad_s,
            s.yaw_rate_rad_s,
            (0.0, 0.0, 0.0, 0.0),
        )

    def _msg_local_position_ned(self) -> mavlink.MAVLink_message:
        s = self.core.state
        return mavlink.MAVLink_local_position_ned_message(
            self._time_boot_ms(), s.north_m, s.east_m, s.down_m, s.v_north_m_s, s.v_east_m_s, s.v_down_m_s
        )

    def _global(self) -> tuple[int, int, int]:
        s = self.core.state
        lat, lon = local_ne_to_global(self.home, s.north_m, s.east_m)
        alt_mm = round((self.home.absolute_altitude_m - s.down_m) * 1000)
        return round(lat * 1e7), round(lon * 1e7), alt_mm

    def _msg_global_position_int(self) -> mavlink.MAVLink_message:
        s = self.core.state
        lat, lon, alt = self._global()
        hdg = round(math.degrees(s.yaw_rad) * 100) % 36000
        return mavlink.MAVLink_global_position_int_message(
            self._time_boot_ms(), lat, lon, alt, round(-s.down_m * 1000),
            round(s.v_north_m_s * 100), round(s.v_east_m_s * 100), round(s.v_down_m_s * 100), hdg,
        )  # fmt: skip

    def _msg_gps_raw_int(self) -> mavlink.MAVLink_message:
        s = self.core.state
        lat, lon, alt = self._global()
        speed = math.hypot(s.v_north_m_s, s.v_east_m_s)
        course = math.degrees(math.atan2(s.v_east_m_s, s.v_north_m_s))
        return mavlink.MAVLink_gps_raw_int_message(
            time_usec=round(s.time_s * 1e6),
            fix_type=mavlink.GPS_FIX_TYPE_3D_FIX,
            lat=lat,
            lon=lon,
            alt=alt,
            eph=_GPS_EPH_CM,
            epv=_GPS_EPV_CM,
            vel=round(speed * 100),
            cog=round(course * 100) % 36000 if speed > 0 else _NO_COURSE,
            satellites_visible=_GPS_SATELLITES,
        )

    def _msg_battery_status(self) -> mavlink.MAVLink_message:
        cells = min(self.config.battery.cells, 10)
        return mavlink.MAVLink_battery_status_message(
            id=0,
            battery_function=mavlink.MAV_BATTERY_FUNCTION_ALL,
            type=mavlink.MAV_BATTERY_TYPE_LIPO,
            temperature=_NO_TEMPERATURE,
            voltages=[round(self._battery_cell_v() * 1000)] * cells + [_NO_CELL] * (10 - cells),
            current_battery=-1,
            current_consumed=-1,
            energy_consumed=-1,
            battery_remaining=round(100 * self._battery_fraction()),
        )

    def _msg_home_position(self) -> mavlink.MAVLink_message:
        h = self.home
        return mavlink.MAVLink_home_position_message(
            round(h.latitude_deg * 1e7), round(h.longitude_deg * 1e7), round(h.absolute_altitude_m * 1000),
            0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, round(self.core.state.time_s * 1e6),
        )  # fmt: skip

    def _msg_distance_sensor(self) -> mavlink.MAVLink_message:
        s = self.core.state
        cm = min(max(round(s.height_agl_m * 100), _RANGEFINDER_MIN_CM), _RANGEFINDER_MAX_CM + 1)
        return mavlink.MAVLink_distance_sensor_message(
            self._time_boot_ms(), _RANGEFINDER_MIN_CM, _RANGEFINDER_MAX_CM, cm,
            mavlink.MAV_DISTANCE_SENSOR_LASER, 0, mavlink.MAV_SENSOR_ROTATION_PITCH_270, 0,
        )  # fmt: skip

    def _msg_altitude(self) -> mavlink.MAVLink_message:
        s = self.core.state
        amsl = self.home.absolute_altitude_m - s.down_m
        return mavlink.MAVLink_altitude_message(
            round(s.time_s * 1e6), amsl, amsl, -s.down_m, -s.down_m, s.height_agl_m, s.height_agl_m
        )

    def _msg_autopilot_version(self) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, PX4_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x5349_544C_0000 + self.sysid
        )


def install_signal_handlers(autopilot: SitlAutopilot) -> None:
    def handler(_signum: int, _frame: FrameType | None) -> None:
        autopilot.stop()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
