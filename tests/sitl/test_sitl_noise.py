"""Over MAVLink, the autopilot process reports a noisy estimate, as PX4 does: a held offboard position
setpoint is never reported reached to the centimetre."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sim.autopilot.flight import FlightMode, px4_custom_mode
from sim.autopilot.responses import longest_arrival

from .helpers import RawGcs, Sitl, wait_until
from .test_sitl_protocol import ack_for, command

pytestmark = pytest.mark.sitl

POSITION_ONLY = 0x0DF8
"""SET_POSITION_TARGET type_mask: position and yaw (velocity, acceleration and yaw rate ignored)."""


@pytest.mark.slow
def test_held_position_is_reported_with_px4_like_noise(start_sitl: Callable[..., Sitl]) -> None:
    sitl = start_sitl(speed=3.0)
    gcs = RawGcs(sitl.gcs_port)
    me = sitl.sysid
    target = (0.0, 0.0, -3.0)
    try:
        assert gcs.wait_for("HEARTBEAT", lambda m: m.get_srcSystem() == me, 15.0) is not None, sitl.log()
        command(gcs, me, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        assert (ack := ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)) is not None
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        command(gcs, me, mavlink.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)
        assert gcs.wait_for("LOCAL_POSITION_NED", lambda m: m.z < -2.0, 15.0) is not None, sitl.log()

        def send_target() -> None:
            n, e, d = target
            gcs.send(
                mavlink.MAVLink_set_position_target_local_ned_message(
                    0, me, 1, mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY, n, e, d, 0, 0, 0, 0, 0, 0, 0.0, 0.0
                )
            )

        for _ in range(5):
            send_target()
            gcs.receive(0.05)
        offboard = px4_custom_mode(FlightMode.OFFBOARD) >> 16
        command(gcs, me, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, offboard)
        assert (ack := ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)) is not None
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED

        samples: list[mavlink.MAVLink_message] = []
        settle_until = time.monotonic() + 6.0 / sitl.speed

        def sample() -> bool:
            send_target()  # a setpoint stream, as MAVSDK keeps one (else offboard loss after 1 s)
            for m in gcs.receive(0.05):
                if m.get_type() == "LOCAL_POSITION_NED" and time.monotonic() > settle_until:
                    samples.append(m)
            return len(samples) >= 40

        assert wait_until(sample, 15.0, poll_s=0.0), f"{len(samples)} samples"
    finally:
        gcs.close()
    errors = [math.dist((m.x, m.y, m.z), target) for m in samples]
    speeds = [math.hypot(m.vx, m.vy, m.vz) for m in samples]
    print(f"\nreported error median {statistics.median(errors):.3f} m, speed median "
          f"{statistics.median(speeds):.3f} m/s over {len(samples)} samples")  # fmt: skip
    assert longest_arrival(errors, speeds, 0.01, 0.05) < 3, "never 'arrived' to 1 cm and 0.05 m/s"
    assert 0.05 < statistics.median(errors) < 1.5, "PX4: 0.61 m"
    assert len({(m.x, m.y, m.z) for m in samples}) == len(samples), "every sample differs"
