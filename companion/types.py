"""Core value types shared by every part of the decision stack.

Frames and units (the conventions of the whole project):

* World frame: local NED at the mission origin (PX4's frame). ``north_m``, ``east_m``, ``down_m``;
  altitude is ``up_m = -down_m``. Maps store x = north, y = east.
* Yaw: ``yaw_deg`` is the heading, 0 = north, positive clockwise seen from above (towards east),
  wrapped to [-180, 180).
* Camera optical frame (OpenCV): x right, y down, z forward. ``tf_camera_to_world`` is a 4x4 matrix
  taking homogeneous optical-frame points to world NED.
* Depth: metric distance along each pixel's ray (not z-depth), clipped at the camera's ``max_range_m``
  (sky and anything farther read as far, i.e. free). NaN marks a pixel without trusted depth: unknown,
  never free space (the execution backbone blocks motions toward it and refuses a stop claimed on it).
* Image points are normalised: ``u`` = column / width, ``v`` = row / height, both in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt


class Action(StrEnum):
    """The eight UAV-ON actions (`app:backbone`)."""

    FORWARD = "forward"
    LEFT = "left"
    RIGHT = "right"
    ASCEND = "ascend"
    DESCEND = "descend"
    ROTATE_LEFT = "rotate_left"
    ROTATE_RIGHT = "rotate_right"
    STOP = "stop"

    @property
    def is_motion(self) -> bool:
        return self is not Action.STOP

    @property
    def is_translation(self) -> bool:
        return self in _TRANSLATIONS


_TRANSLATIONS = frozenset({Action.FORWARD, Action.LEFT, Action.RIGHT, Action.ASCEND, Action.DESCEND})
MOTION_ACTIONS: tuple[Action, ...] = tuple(a for a in Action if a.is_motion)


def wrap_deg(angle_deg: float) -> float:
    """Wrap an angle to [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


@dataclass(frozen=True, slots=True)
class Pose:
    """Vehicle pose in the world NED frame; yaw is the heading in degrees."""

    north_m: float
    east_m: float
    down_m: float
    yaw_deg: float

    @property
    def up_m(self) -> float:
        return -self.down_m

    def distance_to(self, north_m: float, east_m: float, down_m: float) -> float:
        """3-D Euclidean distance to a world point (plain floats: faster than numpy on 3-vectors)."""
        return math.sqrt(
            (self.north_m - north_m) ** 2 + (self.east_m - east_m) ** 2 + (self.down_m - down_m) ** 2
        )

    def horizontal_distance_to(self, north_m: float, east_m: float) -> float:
        return math.hypot(self.north_m - north_m, self.east_m - east_m)

    def body_to_world(self, forward_m: float, right_m: float) -> tuple[float, float]:
        """Rotate a horizontal body-frame offset (forward, right) into a world (north, east) offset."""
        yaw = math.radians(self.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        return forward_m * c - right_m * s, forward_m * s + right_m * c

    def world_to_body(self, north_m: float, east_m: float) -> tuple[float, float]:
        """World point (north, east) -> body-frame horizontal offset (forward, right) from this pose."""
        dn, de = north_m - self.north_m, east_m - self.east_m
        yaw = math.radians(self.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        return dn * c + de * s, -dn * s + de * c

    def bearing_to_deg(self, north_m: float, east_m: float) -> float:
        """Bearing of a world point relative to the heading: 0 ahead, +90 right, wrapped to [-180, 180)."""
        absolute = math.degrees(math.atan2(east_m - self.east_m, north_m - self.north_m))
        return wrap_deg(absolute - self.yaw_deg)

    def as_dict(self) -> dict[str, float]:
        return {
            "north_m": self.north_m,
            "east_m": self.east_m,
            "down_m": self.down_m,
            "yaw_deg": self.yaw_deg,
        }


@dataclass(frozen=True, slots=True)
class ActionSteps:
    """Motion increments of the discrete action space (UAV-ON: 5 m, 2 m, 15°)."""

    horizontal_m: float = 5.0
    vertical_m: float = 2.0
    yaw_deg: float = 15.0


def commanded_pose(pose: Pose, action: Action, steps: ActionSteps) -> Pose:
    """The pose an action commands from ``pose``: what a kinematic vehicle reaches exactly."""
    if action is Action.FORWARD:
        dn, de = pose.body_to_world(steps.horizontal_m, 0.0)
    elif action is Action.LEFT:
        dn, de = pose.body_to_world(0.0, -steps.horizontal_m)
    elif action is Action.RIGHT:
        dn, de = pose.body_to_world(0.0, steps.horizontal_m)
    else:
        dn = de = 0.0
    dd = {Action.ASCEND: -steps.vertical_m, Action.DESCEND: steps.vertical_m}.get(action, 0.0)
    dyaw = {Action.ROTATE_LEFT: -steps.yaw_deg, Action.ROTATE_RIGHT: steps.yaw_deg}.get(action, 0.0)
    return Pose(pose.north_m + dn, pose.east_m + de, pose.down_m + dd, wrap_deg(pose.yaw_deg + dyaw))


# --------------------------------------------------------------------------------------------------
# Target specification and the C2 observation contract (`sec:c2`)
# --------------------------------------------------------------------------------------------------


class SizeClass(StrEnum):
    """UAV-ON size classes by footprint (small ≤ ~2 m², mid, big; the paper's "large" is ``big``)."""

    SMALL = "small"
    MID = "mid"
    BIG = "big"


@dataclass(frozen=True, slots=True)
class TargetSpec:
    """g = (n_g, s_g, d_g): what the agent is told about the target, and nothing else."""

    name: str
    size_class: SizeClass
    description: str
    footprint_m2: float | None = None


class MatchType(StrEnum):
    """m in `eq:semantic_observation`."""

    EXACT = "exact"
    STRONG_SEMANTIC = "strong_semantic"
    WEAK_CONTEXTUAL = "weak_contextual"
    NONE = "none"

    @property
    def is_target_specific(self) -> bool:
        return self in (MatchType.EXACT, MatchType.STRONG_SEMANTIC)


class SemanticRole(StrEnum):
    """rho in `eq:semantic_observation`."""

    CANONICAL_TARGET = "canonical_target"
    COMPONENT = "component"
    ADJACENT_OBJECT = "adjacent_object"
    AMBIGUOUS = "ambiguous"


class DistanceBand(StrEnum):
    """b in `eq:semantic_observation`: coarse range of the claimed target (extents in config)."""

    NEAR = "near"
    MID = "mid"
    FAR = "far"
    UNKNOWN = "unknown"


class ParseStatus(StrEnum):
    """How an observation was obtained; anything but OK is a safe fallback that can never stop."""

    OK = "ok"
    REPAIRED = "repaired"
    FALLBACK = "fallback"
    TIMEOUT = "timeout"
    ERROR = "error"


@dataclass(frozen=True, slots=True)
class TargetCue:
    """q: the episode-level target-conditioned cue (`sec:c2`, `fig:prompt_structure`)."""

    target_name: str
    discriminative_attributes: tuple[str, ...] = ()
    parts: tuple[str, ...] = ()
    appearance_by_range: dict[str, str] = field(default_factory=dict)
    supportive_contexts: tuple[str, ...] = ()
    suppressive_contexts: tuple[str, ...] = ()
    confusers: tuple[str, ...] = ()
    verification_cues: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class ViewObservation:
    """r_t^v (`eq:semantic_observation`) plus what the view showed; the contract with every VLM backend.

    After conservative qualification (`eq:qualified_observation`) ``match``, ``role`` and
    ``stop_ready`` may be revised; ``raw_match`` keeps what the model said and ``qualification`` the
    reasons for any revision.
    """

    view: str
    match: MatchType = MatchType.NONE
    confidence: float = 0.0
    band: DistanceBand = DistanceBand.UNKNOWN
    role: SemanticRole = SemanticRole.AMBIGUOUS
    stop_ready: bool = False
    scene_categories: tuple[str, ...] = ()
    visible_objects: tuple[str, ...] = ()
    verification_cues_met: tuple[str, ...] = ()
    target_point_uv: tuple[float, float] | None = None
    target_box_uv: tuple[float, float, float, float] | None = None
    similarity: float | None = None
    parse_status: ParseStatus = ParseStatus.OK
    raw_match: MatchType | None = None
    qualification: tuple[str, ...] = ()

    @property
    def can_support_stop(self) -> bool:
        return self.parse_status in (ParseStatus.OK, ParseStatus.REPAIRED) and self.match.is_target_specific

    @property
    def claims_target(self) -> bool:
        """Whether the model claimed the target in this view, whatever qualification made of it."""
        raw = self.raw_match if self.raw_match is not None else self.match
        return self.parse_status in (ParseStatus.OK, ParseStatus.REPAIRED) and raw.is_target_specific

    @staticmethod
    def empty(view: str, status: ParseStatus = ParseStatus.FALLBACK) -> ViewObservation:
        """The safe observation used when a backend fails: no match, never stop-ready."""
        return ViewObservation(view=view, parse_status=status)


# --------------------------------------------------------------------------------------------------
# Camera frames
# --------------------------------------------------------------------------------------------------

VIEW_NAMES: tuple[str, ...] = ("front", "left", "right", "down")


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for an image of ``width`` x ``height``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @staticmethod
    def from_fov(width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
        fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
        return CameraIntrinsics(width, height, fx, fx, width / 2.0, height / 2.0)

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One view: RGB, metric ray depth, and (simulation only) per-pixel instance ids.

    ``instance_id`` exists for the simulated observer and the tests; the decision stack never reads it.
    """

    name: str
    rgb: npt.NDArray[np.uint8]
    depth_m: npt.NDArray[np.float32]
    rgb_intrinsics: CameraIntrinsics
    depth_intrinsics: CameraIntrinsics
    tf_camera_to_world: npt.NDArray[np.float64]
    timestamp_us: int
    max_range_m: float = 100.0
    instance_id: npt.NDArray[np.int32] | None = None

    def images_key(self) -> tuple[str, bool, int, int, bytes]:
        """Equal for frames that hold the very same read-only depth and id arrays (not copies) from
        the same camera pose: the simulator hands out the images it kept for a pose met again in a
        new frame, with a new timestamp. A frame with writable images is a key of its own (a source
        could refill a buffer in place). A cache keyed by it holds the frame while the entry lives,
        so that no other object can take those ids."""
        ids = self.instance_id
        shared = not self.depth_m.flags.writeable and (ids is None or not ids.flags.writeable)
        images = (id(self.depth_m), id(ids)) if shared else (id(self), 0)
        return (self.name, shared, *images, self.tf_camera_to_world.tobytes())


@dataclass(frozen=True, slots=True)
class ViewSet:
    """The four views captured at one pose."""

    pose: Pose
    frames: dict[str, CameraFrame]
    timestamp_us: int

    def __getitem__(self, name: str) -> CameraFrame:
        return self.frames[name]

    def images_key(self) -> tuple[tuple[str, bool, int, int, bytes], ...]:
        """``CameraFrame.images_key`` of every view: equal for sets of the same images."""
        return tuple(f.images_key() for f in self.frames.values())
