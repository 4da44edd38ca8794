"""Invariants of the autopilot's pieces: parameter encoding, map projection, fence geometry, mixer, perf."""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from companion.geometry import GeoPoint, global_to_local_ne, local_ne_to_global
from sim.autopilot.config import AutopilotConfig, Px4Params
from sim.autopilot.control import Mixer
from sim.autopilot.flight import FlightMode, mode_from_px4, px4_custom_mode
from sim.autopilot.geofence import (
    FENCE_CIRCLE_EXCLUSION,
    FENCE_CIRCLE_INCLUSION,
    FENCE_POLYGON_INCLUSION,
    FenceError,
    FenceItem,
    Geofence,
)
from sim.autopilot.params import (
    PARAM_TYPE_INT32,
    PARAM_TYPE_REAL32,
    ParamStore,
    decode_bytewise,
    encode_bytewise,
)
from sim.autopilot.perf import measure_realtime_factor
from sim.autopilot.server import SitlAutopilot
from sim.fdm.config import FdmConfig
from sim.fdm.jsbsim_fdm import RotorMap

HOME = GeoPoint(47.397742, 8.545594, 488.0)
QUAD = RotorMap(
    mass_kg=1.5,
    inertia_kg_m2=(0.015, 0.015, 0.027),
    max_thrust_n=(9.0, 9.0, 9.0, 9.0),
    roll_arm_m=(-0.159, 0.159, 0.159, -0.159),
    pitch_arm_m=(0.159, -0.159, 0.159, -0.159),
    yaw_arm_m=(0.016, 0.016, -0.016, -0.016),
    curve_command=(0.0, 1.0),
    curve_fraction=(0.0, 1.0),
)


def _is_signalling_nan_pattern(value: int) -> bool:
    bits = value & 0xFFFFFFFF
    return (bits >> 23) & 0xFF == 0xFF and bits & 0x7FFFFF != 0 and not bits & 0x400000


@given(st.integers(-(2**31), 2**31 - 1).filter(lambda v: not _is_signalling_nan_pattern(v)))
def test_int32_parameters_travel_bytewise(value: int) -> None:
    assert decode_bytewise(encode_bytewise(value, PARAM_TYPE_INT32), PARAM_TYPE_INT32) == value


@given(st.floats(-1e6, 1e6, width=32))
def test_real32_parameters_travel_as_floats(value: float) -> None:
    assert decode_bytewise(encode_bytewise(value, PARAM_TYPE_REAL32), PARAM_TYPE_REAL32) == value


def test_param_store_types_and_order() -> None:
    store = ParamStore(Px4Params())
    assert len(store) == len(Px4Params.model_fields)
    assert (
        store.type_of("GF_ACTION") == PARAM_TYPE_INT32
        and store.type_of("MIS_TAKEOFF_ALT") == PARAM_TYPE_REAL32
    )
    assert store.name_at(store.index_of("COM_OF_LOSS_T")) == "COM_OF_LOSS_T"
    seen: list[str] = []
    store.on_change(seen.append)
    store.set_from_wire("COM_OBL_RC_ACT", encode_bytewise(4, PARAM_TYPE_INT32))
    assert store["COM_OBL_RC_ACT"] == 4 and seen == ["COM_OBL_RC_ACT"]


@given(st.floats(-2000.0, 2000.0), st.floats(-2000.0, 2000.0))
def test_map_projection_round_trip(north_m: float, east_m: float) -> None:
    lat, lon = local_ne_to_global(HOME, north_m, east_m)
    n, e = global_to_local_ne(HOME, lat, lon)
    assert n == pytest.approx(north_m, abs=1e-6) and e == pytest.approx(east_m, abs=1e-6)


def test_map_projection_scale() -> None:
    lat, lon = local_ne_to_global(HOME, 1000.0, 0.0)
    assert lon == pytest.approx(HOME.longitude_deg) and (lat - HOME.latitude_deg) == pytest.approx(
        math.degrees(1000.0 / 6371000.0)
    )


def square_fence(half_m: float) -> Geofence:
    fence = Geofence(HOME)
    corners = [(half_m, -half_m), (half_m, half_m), (-half_m, half_m), (-half_m, -half_m)]
    fence.load(
        tuple(FenceItem(FENCE_POLYGON_INCLUSION, 4.0, *local_ne_to_global(HOME, n, e)) for n, e in corners)
    )
    return fence


@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0))
def test_inclusion_polygon_matches_the_square(north_m: float, east_m: float) -> None:
    fence = square_fence(10.0)
    inside = abs(north_m) < 10.0 - 1e-6 and abs(east_m) < 10.0 - 1e-6
    outside = abs(north_m) > 10.0 + 1e-6 or abs(east_m) > 10.0 + 1e-6
    why = fence.violation(north_m, east_m, -5.0, 0.0, 0.0)
    if inside:
        assert why is None
    if outside:
        assert why == "outside inclusion fence"


def test_incomplete_polygon_is_rejected() -> None:
    fence = square_fence(5.0)
    with pytest.raises(FenceError):
        fence.load((FenceItem(FENCE_POLYGON_INCLUSION, 4.0, HOME.latitude_deg, HOME.longitude_deg),))
    assert len(fence.polygons) == 1, "a rejected upload keeps the previous fence"


def test_px4_custom_modes_round_trip() -> None:
    for mode in FlightMode:
        cm = px4_custom_mode(mode)
        assert mode_from_px4((cm >> 16) & 0xFF, (cm >> 24) & 0xFF) == mode
    assert px4_custom_mode(FlightMode.OFFBOARD) == 6 << 16
    assert px4_custom_mode(FlightMode.HOLD) == (4 << 16) | (3 << 24)


torques = st.floats(-3.0, 3.0)


@settings(max_examples=200)
@given(st.floats(0.0, 40.0), torques, torques, torques)
def test_mixer_stays_in_range(thrust_n: float, roll: float, pitch: float, yaw: float) -> None:
    out = Mixer(QUAD).mix(thrust_n, roll, pitch, yaw)
    assert all(0.0 <= f <= 1.0 for f in out)


@given(st.floats(10.0, 25.0), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.05, 0.05))
def test_mixer_is_exact_when_feasible(thrust_n: float, roll: float, pitch: float, yaw: float) -> None:
    out = Mixer(QUAD).mix(thrust_n, roll, pitch, yaw)
    t = [f * 9.0 for f in out]
    assert sum(t) == pytest.approx(thrust_n, abs=1e-6)
    assert sum(a * x for a, x in zip(QUAD.roll_arm_m, t, strict=True)) == pytest.approx(roll, abs=1e-6)
    assert sum(a * x for a, x in zip(QUAD.pitch_arm_m, t, strict=True)) == pytest.approx(pitch, abs=1e-6)
    assert sum(a * x for a, x in zip(QUAD.yaw_arm_m, t, strict=True)) == pytest.approx(yaw, abs=1e-6)


def test_mixer_keeps_attitude_over_yaw_when_saturated() -> None:
    out = Mixer(QUAD).mix(30.0, 0.5, 0.0, 1.0)
    t = [f * 9.0 for f in out]
    assert sum(a * x for a, x in zip(QUAD.roll_arm_m, t, strict=True)) == pytest.approx(0.5, abs=1e-6)


def test_perf_reports_the_realtime_factor() -> None:
    report = measure_realtime_factor(sim_seconds=2.0)
    assert report["steps"] == 500 and report["physics_rate_hz"] == 250.0
    assert float(report["realtime_factor"]) > 1.0
    assert float(report["us_per_step"]) > float(report["fdm_us_per_step"]) > 0.0


def test_circle_fences() -> None:
    fence = Geofence(HOME)
    lat, lon = local_ne_to_global(HOME, 20.0, 0.0)
    fence.load(
        (
            FenceItem(FENCE_CIRCLE_INCLUSION, 50.0, HOME.latitude_deg, HOME.longitude_deg),
            FenceItem(FENCE_CIRCLE_EXCLUSION, 5.0, lat, lon),
        )
    )
    assert fence.violation(0.0, 0.0, -3.0, 0.0, 0.0) is None
    assert fence.violation(20.0, 3.0, -3.0, 0.0, 0.0) == "inside exclusion fence"
    assert fence.violation(0.0, 51.0, -3.0, 0.0, 0.0) == "outside inclusion fence"
    assert fence.violation(0.0, 0.0, -31.0, 0.0, 30.0) == "over 30 m altitude"


def _received(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """A message as the autopilot receives it (packed by a ground station, parsed back)."""
    parsed = mavlink.MAVLink(None).parse_buffer(
        msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))
    )
    assert parsed
    return parsed[0]


def test_body_frame_velocity_setpoints_follow_the_heading() -> None:
    """MAVSDK's set_velocity_body: BODY_NED, type_mask 0x5C7 (velocity + yaw rate), rotated by the heading."""
    cfg = AutopilotConfig(gcs_port=None, fdm=FdmConfig(initial_yaw_deg=90.0))
    autopilot = SitlAutopilot(cfg)
    link = autopilot.links[0]
    try:
        now = time.monotonic()
        body_velocity = mavlink.MAVLink_set_position_target_local_ned_message(
            0, cfg.sysid, 1, mavlink.MAV_FRAME_BODY_NED, 0x5C7, 0, 0, 0, 2.0, 0, -1.0, 0, 0, 0, 0, 0.0
        )
        autopilot.handle_message(link, _received(body_velocity), now)
        autopilot.core.arm()
        mode = px4_custom_mode(FlightMode.OFFBOARD) >> 16
        set_mode = mavlink.MAVLink_command_long_message(
            cfg.sysid,
            1,
            mavlink.MAV_CMD_DO_SET_MODE,
            0,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            mode,
            0,
            0,
            0,
            0,
            0,
        )
        autopilot.handle_message(link, _received(set_mode), now)
        assert autopilot.core.mode == FlightMode.OFFBOARD
        for _ in range(round(4.0 / autopilot.core.fdm.dt_s)):
            autopilot.core.step()
        s = autopilot.core.state
        assert s.v_east_m_s == pytest.approx(2.0, abs=0.2) and abs(s.v_north_m_s) < 0.2, "forward is east"
        assert s.v_down_m_s == pytest.approx(-1.0, abs=0.1)
        assert math.degrees(s.yaw_rad) == pytest.approx(90.0, abs=1.0)
    finally:
        autopilot.close()
