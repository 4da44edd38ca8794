"""C3 parameters (`sec:c3`, `app:quadtree`). Every field names its symbol or meaning in the paper."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from companion.configbase import StrictModel
from companion.types import Action


class FootprintConfig(StrictModel):
    """How the depth views become the ground-plane footprints F^d and F^h (`eq:coverage_overlap`)."""

    downward_view: str = "down"
    """The view whose ground-plane footprint is F^d."""
    horizontal_views: tuple[str, ...] = ("front", "left", "right")
    """The views whose ground-projected visibility makes up F^h."""
    depth_samples: int = Field(32, ge=2)
    """Depth pixels are sampled on about this many rows and columns per view (stride = width // this)."""
    horizontal_range_m: float = Field(30.0, gt=0)
    """F^h reaches at most this far (horizontal distance from the camera) ..."""
    resolvable_size_deg: float = Field(2.5, ge=0, lt=90)
    """... and no farther than where the target (sqrt of its footprint across) spans this angle: ground
    where the model could not have resolved the target is not searched (0: off). 2.5 deg is about one
    14 px vision patch of a 512 px, 90 deg view, the least a Qwen2.5-VL-class model resolves."""

    def for_target(self, footprint_m2: float) -> FootprintConfig:
        """This configuration with F^h's reach bounded by where a target of this footprint is resolvable."""
        if self.resolvable_size_deg <= 0.0:
            return self
        reach_m = math.sqrt(footprint_m2) / math.tan(math.radians(self.resolvable_size_deg))
        return self.model_copy(update={"horizontal_range_m": min(self.horizontal_range_m, reach_m)})

    ground_percentile: float = Field(90.0, ge=0, le=100)
    """Ground level = this percentile of the depth (down_m) of the downward view's surface points."""
    ground_tolerance_m: float = Field(1.0, ge=0)
    """A surface point less than this above ground level is ground; a higher one occludes what lies behind."""
    ground_slope: float = Field(0.05, ge=0)
    """Extra ground tolerance per metre of horizontal distance (gently sloping terrain is no occluder)."""
    shadow_step_m: float = Field(1.0, gt=0)
    """Neighbouring downward samples whose surface heights differ by more than this bound an occlusion
    shadow (the quad between them is cut from F^d)."""


class QuadtreeConfig(StrictModel):
    """The incremental coverage quadtree Q_t (`app:quadtree`, `alg:quadtree_update`)."""

    min_cell_m: float = Field(2.0, gt=0)
    """Smallest leaf edge of the adaptive split (`alg:quadtree_update`); leaves are never smaller."""
    raster_resolution_m: float = Field(0.5, gt=0)
    """Target cell edge of the temporary footprint raster used for rho (the actual one divides the
    smallest leaf by a power of two and is at most this)."""
    coverage_min: float = Field(0.0, ge=0, lt=1)
    """c_min: coverage of never-observed space and the lower clamp of `eq:coverage_update`."""
    coverage_max: float = Field(0.95, gt=0, le=1)
    """c_max: upper clamp of `eq:coverage_update`; a leaf at c_max is saturated and no longer updated."""
    covered_threshold: float = Field(0.5, gt=0, le=1)
    """A leaf with c >= this counts as covered (covered fraction, newly covered area)."""
    downward_trust: float = Field(1.0, ge=0, le=1)
    """kappa_d: weight of the downward overlap rho^d in U (`eq:coverage_update`)."""
    horizontal_trust: float = Field(0.4, ge=0, le=1)
    """kappa_h: weight of the horizontal overlap rho^h in U; at most kappa_d (horizontal is conservative)."""
    split_overlap_min: float = Field(0.1, ge=0, lt=1)
    """Refine(l), lower end: a leaf splits only when the overlap of some F^k with it exceeds this share
    of a smallest leaf's area (rho^k > this * area(smallest) / area(l)); slivers do not split."""
    split_overlap_max: float = Field(0.95, gt=0, le=1)
    """Refine(l), upper end: ... and that rho^k is below this (the leaf is only partly observed)."""
    prune_on_update: bool = True
    """Prune equal sibling leaves into their parent after every update (OctoMap's automatic pruning)."""
    footprint: FootprintConfig = FootprintConfig()

    @model_validator(mode="after")
    def _ordered(self) -> QuadtreeConfig:
        if not self.coverage_min < self.covered_threshold <= self.coverage_max:
            raise ValueError("need coverage_min < covered_threshold <= coverage_max")
        if self.horizontal_trust > self.downward_trust:
            raise ValueError("horizontal_trust must not exceed downward_trust (horizontal is conservative)")
        return self


class BinsConfig(StrictModel):
    """The 5x5 egocentric yaw-aligned bins R_ij (`eq:egocentric_bins`) and their geometric validity."""

    bin_size_m: float = Field(10.0, gt=0)
    """Edge of one of the 5x5 egocentric yaw-aligned bins R_ij (`eq:egocentric_bins`)."""
    samples_per_bin: int = Field(6, ge=2)
    """Coverage is sampled on this many points per bin edge (the bins' share of each quadtree leaf)."""
    fence_subdivisions: int = Field(2, ge=2, multiple_of=2)
    """The fence is tested on a lattice of this many intervals per bin edge (even: bin centres lie on it)."""
    interior_radius_samples: int = Field(2, ge=1)
    """An unknown sample is an interior gap when the covered share within this many samples around it ..."""
    interior_min_covered_share: float = Field(0.5, gt=0, le=1)
    """... is at least this; otherwise an unknown sample next to covered space is a frontier gap."""
    min_fence_share: float = Field(0.5, ge=0, le=1)
    """C_t: a valid bin has at least this share of its area inside the fence (and its centre inside)."""
    min_support: float = Field(0.25, ge=0, le=1)
    """C_t: a valid bin has at least this share of its area inside the search area (the quadtree root)."""
    forward_cone_deg: float = Field(45.0, gt=0, le=90)
    """A bin within this bearing of the heading is reached by ``forward``."""
    lateral_cone_deg: float = Field(30.0, ge=0, le=90)
    """A bin within this angle of abeam is reached by ``left`` / ``right``; any other is rotated towards."""
    visit_cell_m: float = Field(5.0, gt=0)
    """Cell edge of the coarse visitation history (one count per step in the pose's cell)."""
    visit_saturation: float = Field(4.0, gt=0)
    """Visit counts in a bin that make its visitation load 1."""


class ScoreWeights(StrictModel):
    """Weights of S = S_opp + S_reach - S_pen (`eq:regional_score`); belief values never enter."""

    unknown: float = Field(1.0, ge=0)
    """S_opp: unknown-area ratio, mean (1 - normalised coverage) over the bin's part of the search area."""
    frontier: float = Field(0.5, ge=0)
    """S_opp: share of the bin that is unknown space bordering covered space (frontier gaps)."""
    interior: float = Field(0.3, ge=0)
    """S_opp: share of the bin that is unknown space mostly surrounded by coverage (interior gaps)."""
    heading: float = Field(0.3, ge=0)
    """S_reach: heading alignment (1 + cos bearing) / 2."""
    support: float = Field(0.3, ge=0)
    """S_reach: valid spatial support, the bin's share inside the search area."""
    travel: float = Field(0.2, ge=0)
    """S_pen: travel cost in actions (translations plus rotations), normalised by the farthest bin."""
    boundary: float = Field(1.0, ge=0)
    """S_pen: boundary exposure, the bin's share outside the fence."""
    visits: float = Field(0.5, ge=0)
    """S_pen: visitation load of the bin from the coarse pose history."""


class CommitmentConfig(StrictModel):
    """Temporal commitment R^com (`eq:region_commitment`)."""

    min_duration_steps: int = Field(4, ge=0)
    """Minimum commitment duration before a switch is considered (`eq:region_commitment`)."""
    hysteresis: float = Field(0.15, ge=0)
    """Switching hysteresis: a candidate must beat the committed bin's score by this margin."""
    stale_window_steps: int = Field(4, ge=1)
    """Low progress is judged over this many steps since the commitment."""
    stale_min_gain_m2: float = Field(10.0, ge=0)
    """The direction is stale when less than this newly covered area was gained over the window."""
    stale_visit_load: float = Field(1.0, gt=0)
    """The direction is stale when the committed bin's visitation load reaches this (repeated visits)."""
    min_useful_unknown: float = Field(0.1, ge=0, le=1)
    """The committed bin stops being useful when its unknown-area ratio falls below this; a stale
    commitment switches only to a valid bin at or above it (else switching would only oscillate)."""


class CoverageConfig(StrictModel):
    """C3: coverage quadtree, egocentric bins, regional score and temporal commitment."""

    quadtree: QuadtreeConfig = QuadtreeConfig()
    bins: BinsConfig = BinsConfig()
    weights: ScoreWeights = ScoreWeights()
    commitment: CommitmentConfig = CommitmentConfig()
    no_direction_action: Literal[Action.ROTATE_LEFT, Action.ROTATE_RIGHT] = Action.ROTATE_RIGHT
    """Preferred action reported with status "none" (no valid bin): turn in place to scan."""
