"""What the planner sees (`fig:planner_interface`) and what it answers; shared by every planner."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from companion.types import Action, Pose, TargetSpec, ViewObservation


class GatingState(StrEnum):
    """g_t in `eq:evidence_gated_fusion`."""

    MISSING = "missing"
    SPARSE = "sparse"
    SUFFICIENT = "sufficient"


@dataclass(frozen=True, slots=True)
class Hotspot:
    """One top-K directional belief hotspot h_k (`eq:belief_hotspots`)."""

    sector: int
    bearing_deg: float
    distance_m: float
    score: float
    north_m: float
    east_m: float
    evidence: float = 0.0


@dataclass(frozen=True, slots=True)
class RegionalGuidance:
    """The committed egocentric direction of C3 (`eq:region_commitment`) as the planner receives it.

    ``bin_row``/``bin_col`` index the 5x5 yaw-aligned grid (row 0 = farthest ahead, col 0 = farthest
    left, (2, 2) = the UAV). ``forward_m``/``right_m`` is the body-frame offset of the bin centre.
    """

    bin_row: int
    bin_col: int
    forward_m: float
    right_m: float
    score: float
    preferred_action: Action
    status: str  # "keep", "update", "candidate" (no commitment memory) or "none"
    reason: str = ""


@dataclass(frozen=True, slots=True)
class CoverageStats:
    covered_fraction: float
    recent_gain_m2: float
    steps_since_gain: int


@dataclass(frozen=True, slots=True)
class PlannerContext:
    """The structured planner input of `fig:planner_interface` (text part; maps are rendered on demand)."""

    target: TargetSpec
    step: int
    max_steps: int
    pose: Pose
    altitude_agl_m: float
    pose_history: tuple[Pose, ...]
    action_history: tuple[Action, ...]
    observations: tuple[ViewObservation, ...]
    hotspots: tuple[Hotspot, ...]
    gating: GatingState
    guidance: RegionalGuidance | None
    coverage: CoverageStats
    feasible_actions: tuple[Action, ...]
    lookalike_places: tuple[tuple[float, float], ...] = ()
    """(north_m, east_m) of places whose claims mostly fail the cue's verification (look-alikes)."""
    notes: tuple[str, ...] = field(default_factory=tuple)


@dataclass(frozen=True, slots=True)
class PlannerDecision:
    action: Action
    reason: str
    source: str = "structured"
