"""The autopilot's MAVLink, byte by byte, from a bare pymavlink ground station on the GCS link."""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim.autopilot.config import Px4Params
from sim.autopilot.flight import FlightMode, px4_custom_mode

from .helpers import RawGcs, Sitl

pytestmark = pytest.mark.sitl

GCS_SYSID, GCS_COMPID = 255, 190


def command(gcs: RawGcs, target: int, cmd: int, *params: float) -> None:
    p = [*params, *([0.0] * (7 - len(params)))]
    gcs.send(mavlink.MAVLink_command_long_message(target, 1, cmd, 0, *p))


def ack_for(gcs: RawGcs, cmd: int, timeout_s: float = 3.0) -> mavlink.MAVLink_message | None:
    return gcs.wait_for("COMMAND_ACK", lambda m: m.command == cmd, timeout_s)


def read_tlog(path: Path) -> list[mavlink.MAVLink_message]:
    """Split a .tlog (8-byte big-endian µs timestamp before each MAVLink 2 frame) into messages."""
    data, out, i = path.read_bytes(), [], 0
    parser = mavlink.MAVLink(None)
    while i + 8 < len(data):
        (stamp_us,) = struct.unpack(">Q", data[i : i + 8])
        assert stamp_us > 1_600_000_000_000_000
        frame = data[i + 8 :]
        assert frame[0] == mavlink.PROTOCOL_MARKER_V2
        size = 12 + frame[1] + (13 if frame[2] & mavlink.MAVLINK_IFLAG_SIGNED else 0)
        out += [m for m in (parser.parse_buffer(frame[:size]) or []) if m.get_type() != "BAD_DATA"]
        i += 8 + size
    return out


@pytest.mark.slow
def test_px4_protocol_rules(start_sitl: Callable[..., Sitl], tmp_path: Path) -> None:
    tlog = tmp_path / "flight.tlog"
    sitl = start_sitl(speed=1.0, tlog=tlog)
    gcs = RawGcs(sitl.gcs_port, GCS_SYSID, GCS_COMPID)
    me = sitl.sysid
    try:
        beat = gcs.wait_for("HEARTBEAT", lambda m: m.get_srcSystem() == me, 15.0)
        assert beat is not None, sitl.log()
        assert beat.autopilot == mavlink.MAV_AUTOPILOT_PX4 and beat.type == mavlink.MAV_TYPE_QUADROTOR
        assert beat.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert beat.custom_mode == px4_custom_mode(FlightMode.HOLD)
        status = gcs.wait_for("SYS_STATUS")
        assert (
            status is not None and status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
        )

        # Offboard without a setpoint stream: PX4 answers TEMPORARILY_REJECTED, to the sender.
        offboard = px4_custom_mode(FlightMode.OFFBOARD) >> 16
        command(gcs, me, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, offboard)
        ack = ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        assert (ack.target_system, ack.target_component) == (GCS_SYSID, GCS_COMPID)

        # Unknown commands are acknowledged as unsupported; commands for another system get no answer.
        command(gcs, me, mavlink.MAV_CMD_DO_DIGICAM_CONTROL)
        ack = ack_for(gcs, mavlink.MAV_CMD_DO_DIGICAM_CONTROL)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_UNSUPPORTED
        command(gcs, me + 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        assert ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) is None

        # AUTOPILOT_VERSION carries MISSION_INT (without it MAVSDK refuses fence uploads).
        command(gcs, me, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        version = gcs.wait_for("AUTOPILOT_VERSION")
        assert version is not None and version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT

        # The parameter list has the right count and indices; INT32 values are bytewise.
        gcs.send(mavlink.MAVLink_param_request_list_message(me, 1))
        values = {}
        while (m := gcs.wait_for("PARAM_VALUE", timeout_s=1.0)) is not None:
            values[m.param_index] = m
        assert sorted(values) == list(range(len(Px4Params.model_fields)))
        gf = next(m for m in values.values() if m.param_id == "GF_ACTION")
        assert gf.param_type == mavlink.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", gf.param_value))[0] == Px4Params().GF_ACTION

        # Setpoints streaming: offboard is accepted; when they stop, COM_OBL_RC_ACT (0 -> hold) takes over.
        for _ in range(10):
            gcs.send(
                mavlink.MAVLink_set_position_target_local_ned_message(
                    0, me, 1, mavlink.MAV_FRAME_LOCAL_NED, 0x9C7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
                )
            )
            gcs.receive(0.05)
        command(gcs, me, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, offboard)
        ack = ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        offboard_mode = px4_custom_mode(FlightMode.OFFBOARD)
        assert gcs.wait_for(
            "HEARTBEAT", lambda m: m.get_srcSystem() == me and m.custom_mode == offboard_mode, 2.0
        )
        hold_mode = px4_custom_mode(FlightMode.HOLD)
        assert gcs.wait_for(
            "HEARTBEAT", lambda m: m.get_srcSystem() == me and m.custom_mode == hold_mode, 4.0
        )
    finally:
        gcs.close()
        sitl.process.terminate()
        sitl.process.wait(timeout=5)
    logged = read_tlog(tlog)
    kinds = {m.get_type() for m in logged}
    assert {
        "HEARTBEAT",
        "COMMAND_LONG",
        "COMMAND_ACK",
        "PARAM_VALUE",
        "SET_POSITION_TARGET_LOCAL_NED",
    } <= kinds
