"""The `Vehicle` interface: all that differs between the kinematic bench, SITL and real flight."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from companion.types import Action, Pose


@dataclass(frozen=True, slots=True)
class VehicleState:
    pose: Pose
    timestamp_us: int
    altitude_agl_m: float
    armed: bool = True
    flight_mode: str = "OFFBOARD"
    collided: bool = False


@dataclass(frozen=True, slots=True)
class ActionResult:
    """What an action did: the commanded target against what was achieved."""

    action: Action
    commanded: Pose
    achieved: Pose
    duration_s: float
    collided: bool = False
    completed: bool = True
    note: str = ""


class Vehicle(Protocol):
    async def state(self) -> VehicleState: ...

    async def execute(self, action: Action) -> ActionResult: ...

    async def hold(self) -> None: ...

    async def land(self) -> None: ...
