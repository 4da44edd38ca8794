"""When ``MavsdkVehicle.arm_and_takeoff`` counts a take-off as over.

PX4 ends a take-off within NAV_MC_ALT_RAD of a target it sets above home in the global frame and then
holds that, so its local hover can stay below the requested altitude: one CI run waited 60 s in HOLD
for the last 0.2 m (2026-12-25) and failed a flight that was fine. And a take-off is never over while
the autopilot is in TAKEOFF: another CI run asked for offboard just as PX4 ended its take-off, and
PX4's own switch to Hold overrode the request it had acknowledged.
"""

from __future__ import annotations

import pytest
from mavsdk.asyncio.plugins.telemetry import FlightMode

from companion.vehicle.mavsdk_vehicle import MavsdkVehicleConfig, _Telemetry, takeoff_complete

CONFIG = MavsdkVehicleConfig()


def _state(above_m: float, mode: FlightMode, v_down_m_s: float = 0.0, in_air: bool = True) -> _Telemetry:
    return _Telemetry(down_m=-above_m, v_down_m_s=v_down_m_s, flight_mode=mode, in_air=in_air)


def test_reaching_the_altitude_ends_the_take_off_once_the_autopilot_left_takeoff() -> None:
    assert takeoff_complete(_state(9.85, FlightMode.HOLD), 10.0, False, CONFIG)
    assert takeoff_complete(_state(10.3, FlightMode.HOLD, 0.4), 10.0, True, CONFIG)
    # Still in TAKEOFF: PX4 would override an offboard request with its own switch to Hold.
    assert not takeoff_complete(_state(10.3, FlightMode.TAKEOFF, -0.4), 10.0, True, CONFIG)


def test_px4_holding_still_after_its_take_off_just_below_the_altitude_ends_it() -> None:
    assert takeoff_complete(_state(9.7, FlightMode.HOLD), 10.0, True, CONFIG)


@pytest.mark.parametrize(
    ("state", "seen_takeoff", "why"),
    [
        (_state(9.7, FlightMode.TAKEOFF, -0.5), True, "still climbing in TAKEOFF"),
        (_state(9.7, FlightMode.HOLD), False, "HOLD before the take-off began (the mode lags the command)"),
        (_state(9.7, FlightMode.HOLD, -0.5), True, "still moving"),
        (_state(9.7, FlightMode.LAND), True, "a failsafe took over"),
        (_state(8.5, FlightMode.HOLD), True, "too far below the altitude"),
        (_state(9.7, FlightMode.HOLD, in_air=False), True, "on the ground"),
    ],
)
def test_a_take_off_is_not_over(state: _Telemetry, seen_takeoff: bool, why: str) -> None:
    assert not takeoff_complete(state, 10.0, seen_takeoff, CONFIG), why
