"""Planner and shared execution backbone parameters (`app:backbone`)."""

from __future__ import annotations

from pydantic import Field, model_validator

from companion.configbase import StrictModel
from companion.types import SizeClass, TargetSpec


class DistanceBands(StrictModel):
    """Metric extents (m) of the coarse distance bands b (`eq:semantic_observation`)."""

    near_m: tuple[float, float] = (0.0, 15.0)
    mid_m: tuple[float, float] = (15.0, 40.0)
    far_m: tuple[float, float] = (40.0, 100.0)

    def extent(self, band: str) -> tuple[float, float]:
        return {"near": self.near_m, "mid": self.mid_m, "far": self.far_m}.get(
            str(band), (0.0, self.far_m[1])
        )


class SizeClassValues(StrictModel):
    """One positive number per target size class s_g."""

    small: float = Field(gt=0)
    mid: float = Field(gt=0)
    big: float = Field(gt=0)

    def of(self, size_class: SizeClass) -> float:
        return float(getattr(self, str(size_class)))


class SizeClassBands(StrictModel):
    """One (low, high) interval per target size class s_g."""

    small: tuple[float, float]
    mid: tuple[float, float]
    big: tuple[float, float]

    @model_validator(mode="after")
    def _ordered(self) -> SizeClassBands:
        for name in ("small", "mid", "big"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo < hi:
                raise ValueError(f"{name}: band must satisfy 0 <= low < high, got ({lo}, {hi})")
        return self

    def of(self, size_class: SizeClass) -> tuple[float, float]:
        lo, hi = getattr(self, str(size_class))
        return float(lo), float(hi)


class ExecutionConfig(StrictModel):
    """The shared execution backbone (`app:backbone`, "Shared Execution Pipeline")."""

    # ---- collision checking -----------------------------------------------------------------------
    collision_margin_m: float = Field(1.5, ge=0)
    """Clearance the swept volume of a motion keeps from any depth return."""
    vehicle_radius_m: float = Field(0.5, ge=0)
    """Radius of the sphere that bounds the airframe (rotor tips); the swept capsule has radius
    vehicle_radius_m + collision_margin_m + position_uncertainty_m."""
    position_uncertainty_m: float = Field(0.0, ge=0)
    """How far the vehicle may end up from the pose it was sent to. 0 for the bench's vehicle, which
    executes actions exactly. A flight raises it to the vehicle's arrival tolerance
    (``sim.sitl.mission_agent``): an estimator-driven vehicle ends a motion anywhere within it and
    drifts while it turns in place (0.3-0.5 m per rotation measured in SITL), which the collision
    margin alone does not cover."""
    thin_obstacle_width_m: float = Field(0.2, gt=0)
    """Narrowest obstacle (pole, trunk) every translation must see: the depth stride is the largest
    one whose sample spacing at the farthest checked range (step + capsule radius), at the widest
    (central) pixel, stays below this width, so such an obstacle is hit by at least one sampled ray
    (256 px at 90 degrees: stride 3). Wider surfaces are then sampled at most this far apart, a gap
    the collision margin absorbs."""
    max_depth_stride: int = Field(4, ge=1)
    """Upper bound on the depth-image stride of the collision check (speed on coarse cameras)."""

    # ---- boundary and altitude --------------------------------------------------------------------
    fence_margin_m: float = Field(1.0, ge=0)
    """A translation's path and end point keep this horizontal distance inside the fence polygon."""
    min_altitude_agl_m: float = Field(3.0, ge=0)
    """Minimum-altitude protection: no descent below this height above ground."""
    max_altitude_agl_m: float = Field(40.0, gt=0)
    """Top of the altitude band. No camera looks up: ascend is judged by the depth points the side
    views see near its column, and the unseen column above is assumed free up to this ceiling."""

    # ---- choosing an alternative ------------------------------------------------------------------
    open_side_band_deg: float = Field(10.0, gt=0, lt=45)
    """Openness of a side view: mean depth of the rows within this elevation of the horizon."""
    open_side_range_m: float = Field(20.0, gt=0)
    """Depth is clipped at this range when comparing the openness of two views."""

    # ---- target-size-aware altitude regulation ----------------------------------------------------
    preferred_agl_m: SizeClassBands = SizeClassBands(small=(4.0, 10.0), mid=(5.0, 14.0), big=(8.0, 18.0))
    """Preferred height band above ground per target size class s_g: above its top, a descent may
    replace a forward or rotate proposal when the down view shows clearance; it never descends below
    the band's bottom."""
    regulation_max_consecutive: int = Field(3, ge=1)
    """At most this many regulation descents in a row ..."""
    regulation_cooldown_steps: int = Field(5, ge=1)
    """... then (or after any ascend, i.e. the planner wants height) none for this many steps."""

    # ---- recovery ---------------------------------------------------------------------------------
    recovery_duration_steps: int = Field(4, ge=1)
    """A recovery mode keeps its corrective motion for this many steps."""
    boundary_window_steps: int = Field(8, ge=1)
    """Window over which fence refusals are counted ..."""
    boundary_contacts_to_recover: int = Field(3, ge=1)
    """... and this many of them start a boundary recovery toward the interior."""
    progress_window_steps: int = Field(12, ge=2)
    """Low progress: net 3-D displacement over this many steps ..."""
    min_progress_m: float = Field(4.0, gt=0)
    """... below this starts a recovery away from the stagnant area."""
    oscillation_length: int = Field(4, ge=3)
    """Oscillation: the last this-many actions (the proposal included) alternate between two
    opposite actions (rotate_left/rotate_right, left/right, ascend/descend)."""
    recovery_boundary_zone_m: float = Field(5.0, ge=0)
    """Within this fence clearance every recovery heads toward the interior."""
    recovery_min_escape_m: float = Field(1.0, gt=0)
    """Away-from-stagnation needs the current position this far from the window's centroid;
    closer (e.g. rotating in place), recovery heads into the most open view instead."""
    recovery_max_offset_deg: float = Field(50.0, gt=0, le=90)
    """Recovery translates (forward/left/right) only within this angle of its heading; otherwise it
    rotates toward the heading."""

    # ---- stop verification ------------------------------------------------------------------------
    success_radius_m: float = Field(20.0, gt=0)
    """delta: stop succeeds within this 3-D distance of the target."""
    stop_range_margin_m: float = Field(4.0, ge=0)
    """A stop passes only when the estimated 3-D range is within success_radius_m minus this margin."""
    default_footprint_m2: SizeClassValues = SizeClassValues(small=0.75, mid=7.3, big=24.5)
    """Footprint assumed when the target spec has none (UAV-ON medians: small 0.75, mid 7.3; big is the
    median of the sampled big targets)."""
    reference_offset_factor: float = Field(0.5, ge=0)
    """Depth hits the target's near surface; its reference point may be up to this times
    sqrt(footprint) farther (0.5: the centre of a square footprint seen face on; elongated targets
    seen end on exceed it, which the range margin absorbs)."""
    stop_point_patch_px: int = Field(2, ge=0)
    """The depth at a claimed image point is the median over a square patch of this half size."""
    stop_box_max_samples: int = Field(1024, ge=16)
    """The median over a claimed box uses at most about this many depth pixels (strided)."""
    stop_hotspot_min_evidence: float = Field(0.0, ge=0)
    """A hotspot gives a range estimate only when its evidence exceeds this."""
    stop_hotspot_fov_tolerance_deg: float = Field(10.0, ge=0)
    """A hotspot must lie within the claiming view's field of view widened by this."""
    stop_corroboration_steps: int = Field(2, ge=1)
    """A stop needs target claims meeting the cue's core verification cues (qualified or not) from at
    least this many distinct steps (the current one included) whose depth-located world points lie
    within stop_corroboration_radius_m: a single-view hallucination or a passing confuser claim
    cannot end the episode."""
    stop_corroboration_radius_m: float = Field(6.0, gt=0)
    """Claims this close (3-D, metres) to the stop claim's world point corroborate it."""
    stop_corroboration_baseline_m: float = Field(4.0, ge=0)
    """... seen from places at least this far apart horizontally: a model's mistake about an object
    repeats from the same viewpoint (climbing, descending or turning in place keeps looking at the same
    side), so looks from one place are one piece of evidence; 4 m is less than one 5 m forward step."""
    stop_corroboration_window_steps: int = Field(20, ge=1)
    """Only claims from the last this-many steps corroborate (old ones may be from elsewhere)."""
    stop_min_verified_share: float = Field(0.6, ge=0, le=1)
    """Of all recent claims near the stop claim's point, at least this share must meet the cue's
    core verification cues: the target is verified in most of its claims, a look-alike in few."""
    lookalike_min_claims: int = Field(4, ge=1)
    """A place holding at least this many recent claims (within stop_corroboration_radius_m, in the
    corroboration window) of which fewer than stop_min_verified_share met the cue, so that a stop
    there would be refused as a look-alike, is reported to the planner, which stops pursuing it."""
    stop_min_cue_share: float = Field(0.6, ge=0, le=1)
    """With a target cue, the stopping observation must meet at least this share of its category-level
    core verification cues (the shared target-verification criteria of `app:backbone`). Every instance
    of the category meets them, so they confirm the category only, and a model misjudges some of them:
    a majority (2 of 3, 3 of 5) suffices ..."""
    stop_min_attribute_share: float = Field(0.5, ge=0, le=1)
    """... and this share of its instance attributes (``TargetCue.discriminative_attributes`` among the
    verification cues), which alone tell the target from another instance of its category. Half, not
    all: a cue written from a description now and then misreads an attribute, which the target then
    never meets; a category-mate meeting none is still refused, and corroboration over places and
    the look-alike statistics weigh the rest. These three values were chosen on dev episodes 0-59 under
    the vlm-realistic observer (README, "Thresholds re-derived")."""
    approach_descend_elevation_deg: float = Field(60.0, gt=0, le=90)
    """A rejected stop whose claim lies at least this far below the horizon is approached by descending."""

    @model_validator(mode="after")
    def _band(self) -> ExecutionConfig:
        if self.min_altitude_agl_m >= self.max_altitude_agl_m:
            raise ValueError("min_altitude_agl_m must be below max_altitude_agl_m")
        return self

    def footprint_m2(self, target: TargetSpec) -> float:
        """The target's footprint, else its size class's default."""
        return target.footprint_m2 or self.default_footprint_m2.of(target.size_class)

    @property
    def clearance_m(self) -> float:
        """Radius of the swept capsule: vehicle radius, collision margin and position uncertainty."""
        return self.vehicle_radius_m + self.collision_margin_m + self.position_uncertainty_m

    @property
    def stop_threshold_m(self) -> float:
        """Largest estimated range to the target reference point at which a stop passes."""
        return self.success_radius_m - self.stop_range_margin_m
