"""Flights through MAVSDK (the companion's MavsdkVehicle) against the SITL autopilot process."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mavlink

from companion.types import Action, ActionSteps
from companion.vehicle.base import ActionResult
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle, MavsdkVehicleConfig
from companion.vehicle.perf import STALL_OVERSHOOT_M, stall_flight
from sim.autopilot.flight import FlightMode, px4_custom_mode

from .helpers import RawGcs, Sitl

pytestmark = pytest.mark.sitl

MAX_POSITION_ERROR_M = MavsdkVehicleConfig().arrival_tolerance_m
"""An action is done within the vehicle's arrival tolerance (1.0 m: PX4's own hold wanders that far)."""
MAX_YAW_ERROR_DEG = MavsdkVehicleConfig().arrival_yaw_tolerance_deg


def position_error_m(r: ActionResult) -> float:
    return r.achieved.distance_to(r.commanded.north_m, r.commanded.east_m, r.commanded.down_m)


def yaw_error_deg(r: ActionResult) -> float:
    return abs((r.achieved.yaw_deg - r.commanded.yaw_deg + 180.0) % 360.0 - 180.0)


@pytest.mark.slow
def test_fly_every_action_then_land(
    start_sitl: Callable[..., Sitl], vehicle_config: MavsdkVehicleConfig
) -> None:
    """Connect, arm, take off, offboard, every action within the arrival tolerances, watchdog hold, land."""
    sitl = start_sitl(speed=3.0)
    config = vehicle_config.model_copy(update={"watchdog_timeout_s": 1.5})
    steps = ActionSteps()
    moves = (Action.FORWARD, Action.LEFT, Action.RIGHT, Action.ASCEND, Action.DESCEND,
             Action.ROTATE_LEFT, Action.ROTATE_RIGHT, Action.STOP)  # fmt: skip

    async def fly() -> tuple[float, list[ActionResult], ActionResult, bool, str]:
        vehicle = MavsdkVehicle(config, steps)
        async with vehicle.session(sitl.url):
            await vehicle.wait_ready()
            start = time.monotonic()
            await vehicle.arm_and_takeoff(6.0)
            takeoff_wall_s = time.monotonic() - start
            state = await vehicle.state()
            assert state.armed and -state.pose.down_m > 5.7
            await vehicle.start_offboard()
            assert vehicle.flight_mode == "OFFBOARD"
            results = [await vehicle.execute(a) for a in moves]
            # Nobody decides for longer than the watchdog allows: the vehicle holds ...
            async with asyncio.timeout(10):
                await vehicle.watchdog_tripped.wait()
            await asyncio.sleep(0.5)
            held_mode = vehicle.flight_mode
            # ... and the next action re-enters offboard by itself.
            again = await vehicle.execute(Action.FORWARD)
            await vehicle.land()
            await vehicle.wait_for("auto-disarm", lambda: not vehicle.armed, 15.0)
            return takeoff_wall_s, results, again, vehicle.failsafe.is_set(), held_mode

    takeoff_wall_s, results, again, failsafe, held_mode = asyncio.run(fly())
    print(f"\ntake-off to 6 m: {takeoff_wall_s:.2f} s wall at {sitl.speed}x")
    for r in results:
        print(f"{r.action.value:>12}: {position_error_m(r) * 100:5.2f} cm, {yaw_error_deg(r):4.2f} deg, "
              f"{r.duration_s:4.2f} s wall")  # fmt: skip
    for r in [*results, again]:
        assert r.completed, f"{r.action}: {r.note}"
        assert position_error_m(r) <= MAX_POSITION_ERROR_M, r
        assert yaw_error_deg(r) <= MAX_YAW_ERROR_DEG, r
    by_action = {r.action: r for r in results}
    forward = by_action[Action.FORWARD]
    assert forward.commanded.north_m - forward.achieved.north_m < MAX_POSITION_ERROR_M
    assert abs(by_action[Action.ASCEND].commanded.down_m - by_action[Action.ASCEND].achieved.down_m) < 0.5
    assert held_mode == "HOLD"
    assert not failsafe


@pytest.mark.slow
def test_a_stalled_companion_does_not_carry_the_vehicle_past_the_commanded_end(
    start_sitl: Callable[..., Sitl], vehicle_config: MavsdkVehicleConfig
) -> None:
    """The companion's event loop blocks for 1 s in the middle of a forward: 3 s of autopilot time at
    3x, as on a saturated machine (CI, where a forward overshot 3.4 m into a wall). MAVSDK keeps
    re-sending the last setpoint meanwhile; the vehicle must stop near the commanded end, not
    fly on (velocity setpoints carried it to 15 m along a 5 m forward)."""
    sitl = start_sitl(speed=3.0)
    steps = ActionSteps()
    probe = asyncio.run(stall_flight(sitl.url, vehicle_config, steps, takeoff_m=6.0))
    print(f"\n{probe}")
    assert probe.stalled_s >= 0.95
    assert probe.result.completed, probe.result.note
    assert probe.farthest_m <= steps.horizontal_m + STALL_OVERSHOOT_M, probe


@pytest.mark.slow
def test_dead_companion_triggers_offboard_loss_failsafe(
    start_sitl: Callable[..., Sitl], vehicle_config: MavsdkVehicleConfig
) -> None:
    """The companion vanishes mid-offboard (MAVSDK closed, no more setpoints): COM_OBL_RC_ACT=4 lands."""
    sitl = start_sitl(speed=3.0, params={"COM_OBL_RC_ACT": 4, "COM_OF_LOSS_T": 1.0})
    gcs = RawGcs(sitl.gcs_port)
    try:

        async def fly_then_die() -> None:
            vehicle = MavsdkVehicle(vehicle_config)
            async with vehicle.session(sitl.url):
                await vehicle.wait_ready()
                await vehicle.arm_and_takeoff(4.0)
                await vehicle.start_offboard()
                result = await vehicle.execute(Action.RIGHT)
                assert result.completed, result.note

        asyncio.run(fly_then_die())
        gone = time.monotonic()
        land_mode = px4_custom_mode(FlightMode.LAND)
        beat = gcs.wait_for(
            "HEARTBEAT", lambda m: m.get_srcSystem() == sitl.sysid and m.custom_mode == land_mode, 6.0
        )
        assert beat is not None, sitl.log()
        delay_s = time.monotonic() - gone
        print(f"\noffboard-loss failsafe after {delay_s:.2f} s wall (COM_OF_LOSS_T 1.0 s)")
        assert 0.3 <= delay_s <= 4.0
        disarmed = gcs.wait_for(
            "HEARTBEAT",
            lambda m: (
                m.get_srcSystem() == sitl.sysid and not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            ),
            15.0,
        )
        assert disarmed is not None, "landed and auto-disarmed"
        assert "Failsafe land: offboard lost" in sitl.log()
    finally:
        gcs.close()


@pytest.mark.slow
def test_geofence_breach_triggers_gf_action(
    start_sitl: Callable[..., Sitl], vehicle_config: MavsdkVehicleConfig
) -> None:
    """An inclusion fence of +/-7 m; the second forward step crosses it and GF_ACTION=3 returns home."""
    sitl = start_sitl(speed=3.0, params={"GF_ACTION": 3, "RTL_RETURN_ALT": 5.0})

    async def fly() -> tuple[ActionResult, ActionResult, str | None, float]:
        vehicle = MavsdkVehicle(vehicle_config)
        async with vehicle.session(sitl.url):
            await vehicle.wait_ready()
            await vehicle.upload_geofence([(7.0, -7.0), (7.0, 7.0), (-7.0, 7.0), (-7.0, -7.0)])
            await vehicle.arm_and_takeoff(4.0)
            await vehicle.start_offboard()
            inside = await vehicle.execute(Action.FORWARD)
            crossing = await vehicle.execute(Action.FORWARD)
            await vehicle.wait_for(
                "RTL over home", lambda: vehicle.pose().horizontal_distance_to(0, 0) < 1.5, 20.0
            )
            distance = (await vehicle.state()).pose.horizontal_distance_to(0.0, 0.0)
            return inside, crossing, vehicle.failsafe_mode, distance

    inside, crossing, failsafe_mode, distance = asyncio.run(fly())
    assert inside.completed
    assert not crossing.completed and "failsafe" in crossing.note
    assert crossing.achieved.north_m < crossing.commanded.north_m - 1.0
    assert failsafe_mode == "RETURN_TO_LAUNCH"
    assert distance <= 1.5
    assert "Failsafe return: geofence, outside inclusion fence" in sitl.log()


def test_parameters_read_and_write(
    start_sitl: Callable[..., Sitl], vehicle_config: MavsdkVehicleConfig
) -> None:
    """Float and INT32 (bytewise) parameters through MAVSDK; a --param override is visible."""
    sitl = start_sitl(speed=1.0, params={"GF_ACTION": 5})

    async def exchange() -> dict[str, float | int]:
        vehicle = MavsdkVehicle(vehicle_config)
        async with vehicle.session(sitl.url):
            out: dict[str, float | int] = {
                "takeoff_default": await vehicle.get_parameter("MIS_TAKEOFF_ALT"),
                "gf_action": await vehicle.get_parameter("GF_ACTION", integer=True),
            }
            await vehicle.set_parameter("MIS_TAKEOFF_ALT", 7.25)
            await vehicle.set_parameter("COM_OBL_RC_ACT", 3)
            await vehicle.set_parameter("COM_DISARM_LAND", -1.0)
            out["takeoff_set"] = await vehicle.get_parameter("MIS_TAKEOFF_ALT")
            out["obl_set"] = await vehicle.get_parameter("COM_OBL_RC_ACT", integer=True)
            out["disarm_set"] = await vehicle.get_parameter("COM_DISARM_LAND")
            return out

    out = asyncio.run(exchange())
    assert out["takeoff_default"] == pytest.approx(2.5)
    assert out["gf_action"] == 5
    assert out["takeoff_set"] == pytest.approx(7.25)
    assert out["obl_set"] == 3
    assert out["disarm_set"] == pytest.approx(-1.0)
    assert math.isfinite(float(out["takeoff_set"]))


@pytest.mark.slow
def test_crash_reaches_the_companion(
    start_sitl: Callable[..., Sitl], vehicle_config: MavsdkVehicleConfig
) -> None:
    """A forced disarm at 4 m (from the ground station) drops the vehicle: the companion sees the crash."""
    sitl = start_sitl(speed=3.0)
    gcs = RawGcs(sitl.gcs_port)

    async def fly_and_fall() -> tuple[bool, bool, ActionResult]:
        vehicle = MavsdkVehicle(vehicle_config)
        async with vehicle.session(sitl.url):
            await vehicle.wait_ready()
            await vehicle.arm_and_takeoff(4.0)
            await vehicle.start_offboard()
            await asyncio.to_thread(gcs.wait_for, "HEARTBEAT", lambda m: True, 2.0)
            force_disarm = mavlink.MAVLink_command_long_message(
                sitl.sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, 21196.0, 0, 0, 0, 0, 0
            )
            gcs.send(force_disarm)
            async with asyncio.timeout(10):
                await vehicle.crashed.wait()
            collided = (await vehicle.state()).collided
            return collided, vehicle.armed, await vehicle.execute(Action.FORWARD)

    try:
        collided, armed, after = asyncio.run(fly_and_fall())
    finally:
        gcs.close()
    assert collided and not armed
    assert not after.completed and after.note.startswith("crash: CRASH: ")
