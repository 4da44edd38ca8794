"""The MAVSDK vehicle against a real PX4 (SITL with SIH): connect, health, home, fence, every action, land.

These are the checks the project's own autopilot cannot give: PX4's estimator, controllers, limits and
failsafes are the ones a user flies.
"""

from __future__ import annotations

import asyncio
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from mavsdk.asyncio.plugins.geofence import GeofenceAsync

from companion.geometry import local_ne_to_global
from companion.safety.geofence import Geofence
from companion.types import ActionSteps
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle, MavsdkVehicleConfig
from companion.vehicle.perf import ROUND, STALL_OVERSHOOT_M, action_errors, stall_flight
from sim.px4sih import Px4Sih, Px4SihError

from .conftest import GcsListener, free_instance, px4_root

pytestmark = [pytest.mark.px4, pytest.mark.slow]


def test_every_action_on_px4_within_the_arrival_tolerances(
    px4: Callable[..., Px4Sih], gcs: Callable[[int], GcsListener]
) -> None:
    sim = px4(speed=2.0)
    ground = gcs(sim.sysid)
    config = MavsdkVehicleConfig()
    vehicle = MavsdkVehicle(config, ActionSteps())

    async def fly() -> None:
        async with vehicle.session(sim.url):
            await vehicle.wait_ready()
            assert vehicle.home is not None
            limits = await vehicle.read_limits()
            assert limits.source["MPC_ACC_HOR"] == pytest.approx(3.0)  # read from PX4, not our default
            here = vehicle.pose()
            fence = Geofence.box(here.north_m, here.east_m, 50.0, 2.0, 120.0)
            await vehicle.upload_geofence(list(fence.vertices_ne))
            assert vehicle._plugins is not None
            downloaded = await asyncio.wait_for(GeofenceAsync.download_geofence(vehicle._plugins[3]), 10)
            points = [(p.latitude_deg, p.longitude_deg) for p in downloaded.polygons[0].points]
            expected = [local_ne_to_global(vehicle.home, n, e)[:2] for n, e in fence.vertices_ne]
            assert len(points) == len(expected)
            for got, want in zip(points, expected, strict=True):
                assert got == pytest.approx(want, abs=1e-6)

            await vehicle.arm_and_takeoff(10.0)
            await vehicle.start_offboard()
            vehicle.announce("AeroBelief: test flight")
            for action in ROUND:
                result = await vehicle.execute(action)
                error_m, yaw_error_deg = action_errors(result)
                assert result.completed, result.note
                assert not result.inexact, f"{action}: {result.note}"
                assert error_m <= config.arrival_tolerance_m, action
                assert yaw_error_deg <= config.arrival_yaw_tolerance_deg, action
            await vehicle.hold()
            await vehicle.land()
            await vehicle.wait_for("auto-disarm", lambda: not vehicle.armed, 20.0)

    asyncio.run(fly())
    assert vehicle.announced == ["AeroBelief: test flight"]  # sent as this onboard computer's STATUSTEXT
    assert [mode for _, mode in ground.modes][-1] in {"HOLD", "LAND"}  # disarmed after the auto-land
    assert "OFFBOARD" in [mode for _, mode in ground.modes]


def test_px4_sih_removes_only_the_working_folder_it_made(tmp_path: Path) -> None:
    """PX4 writes about 15 MB into its working folder each start: one left per test filled /tmp."""
    root = px4_root()
    sim = Px4Sih(root, instance=free_instance())
    sim.start(ready_wait_s=0.5)
    made = sim.workdir
    assert made is not None and (made / "px4.log").is_file() and "INFO" in sim.log()
    sim.stop()
    assert not made.exists() and sim.workdir is None
    given = tmp_path / "px4"
    given.mkdir()
    with Px4Sih(root, instance=free_instance(), workdir=given) as kept:
        time.sleep(0.5)
        assert kept.running
    assert (given / "px4.log").is_file()


def test_a_failed_px4_start_leaves_no_working_folder(tmp_path: Path) -> None:
    """A start script that fails (here one that exits at once): the error names it, nothing is left."""
    root = tmp_path / "px4-sih"
    (root / "bin").mkdir(parents=True)
    script = root / "px4-sih"
    script.write_text("#!/bin/sh\necho 'no SIH airframe' >&2\nexit 3\n", encoding="utf-8")
    script.chmod(0o755)
    sim = Px4Sih(root, instance=free_instance())
    before = set(Path(tempfile.gettempdir()).glob(f"px4-sih-{sim.instance}.*"))
    with pytest.raises(Px4SihError, match=r"failed \(exit 3\): no SIH airframe"):
        sim.start()
    assert sim.workdir is None and sim.pid is None
    assert set(Path(tempfile.gettempdir()).glob(f"px4-sih-{sim.instance}.*")) == before


def test_a_stalled_companion_does_not_carry_px4_past_the_commanded_end(
    px4: Callable[..., Px4Sih], gcs: Callable[[int], GcsListener]
) -> None:
    """The companion's event loop blocks for 1 s in the middle of a forward (2 s of PX4's time at 2x)
    while MAVSDK re-sends the last setpoint: PX4 must stop near the commanded end (on the
    velocity setpoints of before it flew on to 8.8 m along a 5 m forward)."""
    sim = px4(speed=2.0)
    gcs(sim.sysid)
    steps = ActionSteps()
    probe = asyncio.run(stall_flight(sim.url, MavsdkVehicleConfig(), steps))
    print(f"\n{probe}")
    assert probe.stalled_s >= 0.95
    assert probe.result.completed, probe.result.note
    assert probe.farthest_m <= steps.horizontal_m + STALL_OVERSHOOT_M, probe
