"""How well and how fast the MAVSDK vehicle flies the discrete actions on a real autopilot
(``aerobelief perf actions --connect URL`` or ``aerobelief perf px4``).

Take off, enter offboard, fly a fixed sequence with every action type ``repeats`` times, land. Per action
type: achieved-vs-commanded position and heading error (median, p95), wall time per action (median,
p95, max) against the least time the autopilot's own limits allow for it (``AutopilotLimits``, read
from its parameters), and how many actions ended ``inexact``.
"""

from __future__ import annotations

import asyncio
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from companion.types import Action, ActionSteps, Pose, commanded_pose, wrap_deg
from companion.vehicle.base import ActionResult
from companion.vehicle.mavsdk_vehicle import MavsdkVehicle, MavsdkVehicleConfig

ROUND: tuple[Action, ...] = (
    Action.FORWARD,
    Action.ROTATE_LEFT,
    Action.LEFT,
    Action.ASCEND,
    Action.ROTATE_RIGHT,
    Action.RIGHT,
    Action.DESCEND,
    Action.ROTATE_RIGHT,
    Action.ROTATE_LEFT,
)
"""One round of the benchmark: every motion action, ending near where it began."""


def _quantile(values: Sequence[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def action_errors(result: ActionResult) -> tuple[float, float]:
    """(3-D position error in m, heading error in deg) of the achieved pose against the commanded."""
    c, a = result.commanded, result.achieved
    return a.distance_to(c.north_m, c.east_m, c.down_m), abs(wrap_deg(a.yaw_deg - c.yaw_deg))


def least_time_s(vehicle: MavsdkVehicle, action: Action, steps: ActionSteps) -> float:
    """The least time the autopilot's own limits allow for ``action`` (rest to rest)."""
    assert vehicle.limits is not None
    origin = Pose(0.0, 0.0, 0.0, 0.0)
    c = commanded_pose(origin, action, steps)
    return vehicle.limits.least_time_s(c.north_m, c.east_m, c.down_m, c.yaw_deg)


STALL_OVERSHOOT_M = 1.5
"""How far past a forward's end a stalled companion may let the vehicle go, by the farthest of the
estimates (noisy) ``forward_through_a_stall`` watches. The feed-forward bound lets a frozen setpoint
settle at most the arrival tolerance (1.0 m) past the end; PX4's estimate overshoots a plain 5 m move
by up to 0.9 m when nothing stalls, and the collision capsule's clearance is 3 m. Velocity setpoints
went 3.8 m past it on PX4 and 10 m on our SITL autopilot."""


@dataclass(frozen=True, slots=True)
class StallProbe:
    """What ``forward_through_a_stall`` measured."""

    stalled_s: float
    """How long the event loop was blocked (wall)."""
    result: ActionResult
    farthest_m: float
    """The farthest the position estimate went along the forward's heading, from its start."""


async def forward_through_a_stall(
    vehicle: MavsdkVehicle, steps: ActionSteps, stall_at_m: float = 1.5, stall_s: float = 1.0
) -> StallProbe:
    """Fly one forward (the vehicle in offboard) and block the event loop for ``stall_s`` once the
    estimate is ``stall_at_m`` along (near cruise speed): a saturated companion, whose setpoint loop
    stops while MAVSDK keeps re-sending its last setpoint. Watches the estimate until a second after
    the action."""
    start = vehicle.pose()
    axis = (math.cos(math.radians(start.yaw_deg)), math.sin(math.radians(start.yaw_deg)))
    farthest_m = -math.inf
    stalled_s = 0.0

    async def watch() -> None:
        nonlocal farthest_m, stalled_s
        while True:
            here = vehicle.pose()
            along_m = (here.north_m - start.north_m) * axis[0] + (here.east_m - start.east_m) * axis[1]
            farthest_m = max(farthest_m, along_m)
            if along_m >= stall_at_m and not stalled_s:
                t0 = time.monotonic()
                time.sleep(stall_s)  # noqa: ASYNC251 - the point: the whole event loop blocks, setpoints with it
                stalled_s = time.monotonic() - t0
            await asyncio.sleep(0.01)

    watcher = asyncio.create_task(watch())
    try:
        result = await vehicle.execute(Action.FORWARD)
        await asyncio.sleep(1.0)
    finally:
        watcher.cancel()
    return StallProbe(stalled_s, result, farthest_m)


async def stall_flight(
    url: str, config: MavsdkVehicleConfig, steps: ActionSteps, takeoff_m: float = 10.0
) -> StallProbe:
    """Connect, take off, enter offboard, ``forward_through_a_stall``, land."""
    vehicle = MavsdkVehicle(config, steps)
    async with vehicle.session(url):
        await vehicle.wait_ready()
        await vehicle.arm_and_takeoff(takeoff_m)
        await vehicle.start_offboard()
        probe = await forward_through_a_stall(vehicle, steps)
        await vehicle.land()
    return probe


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, float | int]]:
    """Per action type: error and time statistics of the rows ``perf_actions`` measured."""
    out: dict[str, dict[str, float | int]] = {}
    for action in dict.fromkeys(r["action"] for r in rows):
        mine = [r for r in rows if r["action"] == action]
        err = [r["error_m"] for r in mine]
        yaw = [r["yaw_error_deg"] for r in mine]
        wall = [r["wall_s"] for r in mine]
        ratio = [r["wall_s"] / r["least_time_s"] for r in mine]
        out[action] = {
            "count": len(mine),
            "error_m_median": round(statistics.median(err), 3),
            "error_m_p95": round(_quantile(err, 0.95), 3),
            "yaw_error_deg_median": round(statistics.median(yaw), 2),
            "yaw_error_deg_p95": round(_quantile(yaw, 0.95), 2),
            "wall_s_median": round(statistics.median(wall), 3),
            "wall_s_p95": round(_quantile(wall, 0.95), 3),
            "least_time_s": round(mine[0]["least_time_s"], 3),
            "ratio_median": round(statistics.median(ratio), 3),
            "ratio_max": round(max(ratio), 3),
            "inexact": sum(1 for r in mine if r["inexact"]),
        }
    return out


async def perf_actions(
    url: str,
    *,
    repeats: int = 3,
    altitude_m: float = 10.0,
    config: MavsdkVehicleConfig | None = None,
    steps: ActionSteps | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Fly ``repeats`` rounds of every action on the autopilot at ``url``; the statistics as a dict."""
    steps = steps or ActionSteps()
    vehicle = MavsdkVehicle(config, steps)
    say = progress or (lambda _line: None)
    rows: list[dict[str, Any]] = []
    say(f"waiting for an autopilot heartbeat on {url} ...")
    async with vehicle.session(url):
        await vehicle.wait_ready()
        limits = await vehicle.read_limits()
        say(f"limits: {limits.source}")
        await vehicle.arm_and_takeoff(altitude_m)
        await vehicle.start_offboard()
        try:
            for k, action in enumerate(ROUND * repeats):
                t0 = time.monotonic()
                result = await vehicle.execute(action)
                wall_s = time.monotonic() - t0
                error_m, yaw_error_deg = action_errors(result)
                row = {
                    "action": action.value,
                    "wall_s": round(wall_s, 3),
                    "least_time_s": least_time_s(vehicle, action, steps),
                    "error_m": round(error_m, 3),
                    "yaw_error_deg": round(yaw_error_deg, 2),
                    "inexact": result.inexact,
                    "completed": result.completed,
                    "note": result.note,
                }
                rows.append(row)
                say(
                    f"{k + 1}/{len(ROUND) * repeats} {action.value}: {wall_s:.2f} s "
                    f"(least {row['least_time_s']:.2f} s), {error_m:.2f} m, {yaw_error_deg:.1f} deg"
                    + (f" - {result.note}" if result.note else "")
                )
                if not result.completed:
                    break
        finally:
            await vehicle.hold()
            await vehicle.land()
    per_action = summarise(rows)
    return {
        "connect": url,
        "limits": limits.source,
        "config": {
            k: getattr(vehicle.config, k)
            for k in (
                "profile_fraction",
                "position_gain_1_s",
                "velocity_lead_s",
                "yaw_lead_s",
                "arrival_tolerance_m",
                "arrival_speed_m_s",
                "arrival_yaw_tolerance_deg",
                "arrival_updates",
                "settle_timeout_s",
            )
        },
        "actions": len(rows),
        "per_action": per_action,
        "worst_ratio": max((v["ratio_max"] for v in per_action.values()), default=math.nan),
        "rows": rows,
    }
