"""Scene collisions for the SITL autopilot: buildings, trees, targets and terrain end the flight as a crash.

JSBSim flies over its own flat ground at home; the generated scene is placed so that home (local NED
0, 0, 0) lies at ``origin`` in the scene frame. ``SceneObstacles`` is the FDM's ``obstacle_check``: a
sphere of the vehicle's radius at the vehicle position must touch no primitive, and, while the vehicle
is flying, must stay above the scene terrain. Terrain contact is not a crash on the ground, in the take-off
climb or in a landing descent: there JSBSim's own ground (flat, at home's altitude) decides, since the
vehicle takes off from and lands on it (so, near the terrain in those phases, nothing is checked).
"""

from __future__ import annotations

from collections.abc import Callable

from pydantic import Field
from pymavlink.dialects.v20 import common as mavlink

from companion.configbase import StrictModel
from sim.autopilot.flight import FlightCore
from sim.bench.kinematic import VEHICLE_RADIUS_M
from sim.world.collision import SceneCollider
from sim.world.scene import Scene


class SceneCollisionConfig(StrictModel):
    """Which scene the autopilot flies in and where home lies in it."""

    seed: int
    """Scene generator seed (``sim.world.generator.generate_scene``)."""
    kind: str
    """Scene kind (``sim.world.scene.SCENE_KINDS``)."""
    origin_north_m: float = 0.0
    """Scene-frame north of home (the local NED origin)."""
    origin_east_m: float = 0.0
    """Scene-frame east of home."""
    origin_up_m: float = 0.0
    """Scene-frame height of home: the ground under the episode start."""
    vehicle_radius_m: float = Field(VEHICLE_RADIUS_M, gt=0)
    """Radius of the sphere that must not touch the scene (the kinematic bench sweeps the same one)."""

    @property
    def origin(self) -> tuple[float, float, float]:
        """(north_m, east_m, up_m) of home in the scene frame."""
        return self.origin_north_m, self.origin_east_m, self.origin_up_m


class SceneObstacles:
    """``ObstacleCheck`` against a scene; ``flying()`` says whether terrain contact counts right now."""

    def __init__(self, scene: Scene, config: SceneCollisionConfig) -> None:
        self.scene = scene
        self.config = config
        self.collider = SceneCollider(scene)
        self.flying: Callable[[], bool] = lambda: True
        """Whether the vehicle is in the air and neither taking off nor landing (see ``bind``)."""

    def bind(self, core: FlightCore) -> None:
        """Count terrain contact only while ``core`` says the vehicle is in the air (MAV_LANDED_STATE)."""
        self.flying = lambda: core.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR

    def __call__(self, north_m: float, east_m: float, down_m: float) -> bool:
        cfg = self.config
        n, e = north_m + cfg.origin_north_m, east_m + cfg.origin_east_m
        up = cfg.origin_up_m - down_m
        r = cfg.vehicle_radius_m
        if self.collider.point_clear(n, e, -up, r):
            return False
        above_terrain_m = up - self.scene.ground_up_at(n, e)
        # Not clear: a primitive if the sphere is off the terrain, else terrain (only a crash in flight).
        return above_terrain_m > r or self.flying()


def load_scene_obstacles(config: SceneCollisionConfig) -> SceneObstacles:
    from sim.world.generator import generate_scene

    return SceneObstacles(generate_scene(config.seed, config.kind), config)
