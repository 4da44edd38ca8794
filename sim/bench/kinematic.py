"""A kinematic vehicle behind the `Vehicle` interface: UAV-ON actions executed exactly.

It reports the commanded pose, and ends the episode on a collision found by the swept-volume query
of the straight motion against the scene (a sphere of the vehicle's radius along the segment).
"""

from __future__ import annotations

from companion.types import Action, ActionSteps, Pose, commanded_pose
from companion.vehicle.base import ActionResult, VehicleState
from sim.world.collision import SceneCollider
from sim.world.scene import Scene

VEHICLE_RADIUS_M = 0.5
"""Half the 450 mm airframe's rotor span plus props: the sphere swept along each motion."""


class KinematicVehicle:
    def __init__(
        self, scene: Scene, start: Pose, steps: ActionSteps, radius_m: float = VEHICLE_RADIUS_M
    ) -> None:
        self.scene = scene
        self.steps = steps
        self.radius_m = radius_m
        self.collider = SceneCollider(scene)
        self._pose = start
        self._collided = False
        self._t_us = 0

    @property
    def clock_us(self) -> int:
        """Simulated time: one second per executed action."""
        return self._t_us

    def _agl(self, pose: Pose) -> float:
        return pose.up_m - self.scene.ground_up_at(pose.north_m, pose.east_m)

    async def state(self) -> VehicleState:
        return VehicleState(self._pose, self._t_us, self._agl(self._pose), collided=self._collided)

    @property
    def pose(self) -> Pose:
        """The true pose (``state()`` reports it too; a wrapper such as
        ``sim.bench.sensor_realism.DriftingVehicle`` may report an estimate instead)."""
        return self._pose

    async def execute(self, action: Action) -> ActionResult:
        return self.move_to(action, commanded_pose(self._pose, action, self.steps))

    def move_to(self, action: Action, target: Pose) -> ActionResult:
        """Fly ``action`` to ``target`` (the commanded pose, or one a realism wrapper perturbed),
        stopping at the first collision of the straight motion."""
        start = self._pose
        self._t_us += 1_000_000
        # A rotation moves only if a wrapper perturbed its target (drift while turning in place).
        moved = (target.north_m, target.east_m, target.down_m) != (start.north_m, start.east_m, start.down_m)
        if action.is_translation or moved:
            hit = self.collider.segment_hit(
                (start.north_m, start.east_m, start.down_m),
                (target.north_m, target.east_m, target.down_m),
                self.radius_m,
            )
            if hit is not None:
                self._collided = True
                stop = Pose(
                    start.north_m + hit * (target.north_m - start.north_m),
                    start.east_m + hit * (target.east_m - start.east_m),
                    start.down_m + hit * (target.down_m - start.down_m),
                    target.yaw_deg,
                )
                self._pose = stop
                return ActionResult(
                    action, target, stop, 1.0, collided=True, completed=False, note="collision"
                )
        self._pose = target
        return ActionResult(action, target, target, 1.0)

    async def hold(self) -> None:
        pass

    async def land(self) -> None:
        pass
