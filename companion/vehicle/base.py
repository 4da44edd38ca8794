"""The `Vehicle` interface: all that differs between the kinematic bench, SITL and real flight."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from companion.types import Action, Pose

INEXACT = "inexact"
"""Prefix of an ``ActionResult.note`` for an action that did not settle at its commanded pose in time."""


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
    """False when the action was not flown to its end (crash, failsafe, cut short)."""
    note: str = ""

    @property
    def inexact(self) -> bool:
        """Flown, but it did not settle at the commanded pose in time (the vehicle goes on from the pose it
        achieved); ``note`` says by how much it missed."""
        return self.note.startswith(INEXACT)


class Vehicle(Protocol):
    async def state(self) -> VehicleState: ...

    async def execute(self, action: Action) -> ActionResult: ...

    async def hold(self) -> None: ...

    async def land(self) -> None: ...
