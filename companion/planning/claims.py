"""Claim memory and stop verification.

The memory keeps the depth-located world point of every recent target claim and whether it met the
target cue. A stop passes only with a current qualified, stop-ready, target-specific observation
*and* a metric range to the claimed target (depth at the claimed image point / box, else the evidence
hotspot), corrected for the target's size, inside the success radius minus a margin; with a target
cue the observation must meet the cue's core verification cues, and the claimed world point must be
corroborated by claims from other recent steps (a one-view hallucination or a passing confuser cannot
stop the episode). A claim that names an image point (its point, else its box centre) needs trusted
depth there: on unknown (NaN) depth, or in a view without depth, it is refused and not remembered;
a point on far depth (sky) has no depth range and falls back to the hotspot as before. Every check
also gives the claim's direction, which a rejected stop approaches.

With ``metric=False`` the paper's stop applies instead (see :meth:`StopVerifier.verify`); the memory
is kept either way, for the look-alike statistics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from companion.belief.projection import Claim
from companion.geometry import MOUNTS_BY_NAME, pixel_ray_world, tf_camera_to_world
from companion.planning.config import ExecutionConfig
from companion.planning.context import Hotspot, PlannerContext
from companion.types import CameraFrame, Pose, TargetCue, TargetSpec, ViewObservation, ViewSet, wrap_deg

WorldPoint = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class StopCheck:
    """The outcome of verifying one stop proposal."""

    passed: bool
    reason: str
    range_m: float | None
    """Estimated 3-D range to the target's reference point (measured range + size correction)."""
    source: str
    """"depth_point", "depth_box", "hotspot", "vlm" (the paper's stop: the model's judgement) or "none"."""
    measured_range_m: float | None = None
    """Range to what the source measured (the target's near surface for depth)."""
    correction_m: float = 0.0
    threshold_m: float = 0.0
    view: str | None = None


@dataclass(frozen=True, slots=True)
class ClaimDirection:
    """Direction of a stop claim seen from the vehicle: relative bearing and angle below the horizon."""

    bearing_deg: float
    below_deg: float


@dataclass(frozen=True, slots=True)
class CueShares:
    """Shares of the cue's verification cues a claim met: the category-level ones (every instance of
    the category meets them) and the instance attributes (what tells the target from its
    category-mates); None where the cue has none of that kind."""

    category: float | None
    attributes: float | None

    def describe(self, config: ExecutionConfig) -> str:
        """The shares against their thresholds, as a stop reason shows them."""
        parts = []
        if self.category is not None:
            parts.append(f"category {self.category:.0%} met (>= {config.stop_min_cue_share:.0%})")
        if self.attributes is not None:
            parts.append(f"attributes {self.attributes:.0%} met (>= {config.stop_min_attribute_share:.0%})")
        return ", ".join(parts)


def _share(met: list[bool]) -> float | None:
    return sum(met) / len(met) if met else None


class RecentClaim(NamedTuple):
    """One remembered target claim: its step, depth-located world point, whether it met the cue, and
    where the vehicle was (north_m, east_m, down_m) when it was made."""

    step: int
    point: WorldPoint
    met_cue: bool
    vantage: WorldPoint


class StopVerifier:
    """Remembers recent target claims and verifies stop proposals against them."""

    def __init__(
        self,
        config: ExecutionConfig,
        target: TargetSpec,
        cue: TargetCue | None = None,
        metric: bool = True,
    ) -> None:
        self.config = config
        self.cue = cue
        self.metric = metric
        self.size_correction_m = config.reference_offset_factor * math.sqrt(config.footprint_m2(target))
        self.reset()

    def reset(self) -> None:
        """Forget the remembered claims."""
        self.recent: list[RecentClaim] = []

    def remember(self, ctx: PlannerContext, views: ViewSet) -> None:
        """Keep the depth-located world point of every current target claim on trusted depth, qualified
        or not: how
        often claims at a place meet the cue is what tells a look-alike, and qualification removes
        exactly the claims that do not."""
        horizon = ctx.step - self.config.stop_corroboration_window_steps
        # Idempotent per step: a second look at the same step replaces that step's claims.
        self.recent = [c for c in self.recent if horizon < c.step != ctx.step]
        for obs in ctx.observations:
            frame = views.frames.get(obs.view)
            if obs.claims_target and frame is not None and not _untrusted(obs, frame):
                measured = self._depth_range(obs, frame, ctx.pose)
                if measured is not None:
                    self.recent.append(
                        RecentClaim(
                            ctx.step,
                            measured[2],
                            self._meets_cue(self._cue_share(obs)),
                            (ctx.pose.north_m, ctx.pose.east_m, ctx.pose.down_m),
                        )
                    )

    def verify(self, ctx: PlannerContext, views: ViewSet) -> tuple[StopCheck, ClaimDirection | None]:
        """Whether a stop passes now, and the direction of the claim it rests on (None: no claim)."""
        threshold = self.config.stop_threshold_m
        candidates = [o for o in ctx.observations if o.can_support_stop and o.stop_ready]
        if candidates and not self.metric:
            return self._paper_check(max(candidates, key=lambda o: o.confidence), ctx, views)
        if not candidates:
            hotspot = max(self._evidence_hotspots(ctx), key=lambda h: h.evidence, default=None)
            claim = (
                None
                if hotspot is None
                else _claim_at(
                    ctx.pose, hotspot.north_m, hotspot.east_m, ctx.pose.down_m + ctx.altitude_agl_m
                )
            )
            reason = "no current qualified stop-ready target-specific observation"
            return StopCheck(False, reason, None, "none", threshold_m=threshold), claim
        checks = [self._check_claim(o, ctx, views) for o in candidates]
        passed = [c for c in checks if c[0].passed]
        if passed:
            return min(passed, key=lambda c: c[0].range_m or 0.0)
        ranged = [c for c in checks if c[0].range_m is not None]
        if ranged:
            return min(ranged, key=lambda c: c[0].range_m or 0.0)
        return checks[0]

    def _paper_check(
        self, obs: ViewObservation, ctx: PlannerContext, views: ViewSet
    ) -> tuple[StopCheck, ClaimDirection]:
        """The paper's stop: a proposed stop is rejected only when the current observations do not
        meet the shared target-verification criteria (`app:backbone`, "Shared Execution Pipeline"),
        which are the VLM's qualified match strength, coarse distance and stop readiness, not a
        distance measurement (Supplementary Analysis, "Target-Size Sensitivity"). ``obs`` is such an
        observation: the stop passes on it, whatever its depth says."""
        reason = f"{obs.view} {obs.match} claim is stop-ready, band {obs.band} (the paper's stop)"
        check = StopCheck(True, reason, None, "vlm", threshold_m=self.config.stop_threshold_m, view=obs.view)
        return check, _view_claim(obs, views.frames.get(obs.view), ctx.pose)

    def _corroboration(self, point: WorldPoint) -> tuple[int, float, float]:
        """Distinct recent steps whose claims near ``point`` met the cue, the share of claims near it
        that did (1.0 without a cue): a look-alike is claimed too, but rarely fully verified; and the
        widest horizontal baseline (metres) between the places those verified claims were made from
        (climbing or descending over an object keeps looking at the same side of it)."""
        r = self.config.stop_corroboration_radius_m
        near = [c for c in self.recent if math.dist(c.point, point) <= r]
        verified = [c for c in near if c.met_cue]
        places = list(dict.fromkeys(c.vantage for c in verified))
        baseline_m = max(
            (math.dist(a[:2], b[:2]) for i, a in enumerate(places) for b in places[i + 1 :]), default=0.0
        )
        share = len(verified) / len(near) if near else 0.0
        return len({c.step for c in verified}), share, baseline_m

    def _from_one_place(self, baseline_m: float) -> bool:
        """Whether corroboration over several steps came from one place (a lone claim has no baseline)."""
        config = self.config
        return config.stop_corroboration_steps > 1 and baseline_m < config.stop_corroboration_baseline_m

    def _meets_cue(self, shares: CueShares | None) -> bool:
        """A claim counts as verified (None: there is no cue to check)."""
        if shares is None:
            return True
        category_ok = shares.category is None or shares.category >= self.config.stop_min_cue_share
        attribute_ok = shares.attributes is None or shares.attributes >= self.config.stop_min_attribute_share
        return category_ok and attribute_ok

    def _cue_share(self, obs: ViewObservation) -> CueShares | None:
        if self.cue is None or not self.cue.verification_cues:
            return None
        met = {c.lower() for c in obs.verification_cues_met}
        attributes = {a.lower() for a in self.cue.discriminative_attributes}
        cues = [c.lower() for c in self.cue.verification_cues]
        return CueShares(
            _share([c in met for c in cues if c not in attributes]),
            _share([c in met for c in cues if c in attributes]),
        )

    def _evidence_hotspots(self, ctx: PlannerContext) -> list[Hotspot]:
        return [h for h in ctx.hotspots if h.evidence > self.config.stop_hotspot_min_evidence]

    def _check_claim(
        self, obs: ViewObservation, ctx: PlannerContext, views: ViewSet
    ) -> tuple[StopCheck, ClaimDirection]:
        pose, threshold = ctx.pose, self.config.stop_threshold_m
        frame = views.frames.get(obs.view)
        if _untrusted(obs, frame):
            reason = f"{obs.view} claim has no trusted depth at the claimed point"
            check = StopCheck(False, reason, None, "none", threshold_m=threshold, view=obs.view)
            return check, _view_claim(obs, frame, pose)
        measured: tuple[float, str, WorldPoint] | None = None
        if frame is not None:
            measured = self._depth_range(obs, frame, pose)
        if measured is None:
            in_view = [h for h in self._evidence_hotspots(ctx) if self._hotspot_in_view(h, frame, ctx)]
            hotspot = max(in_view, key=lambda h: h.evidence, default=None)
            if hotspot is not None:
                horizontal_m = pose.horizontal_distance_to(hotspot.north_m, hotspot.east_m)
                ground_down_m = pose.down_m + ctx.altitude_agl_m
                measured = (
                    math.hypot(horizontal_m, ctx.altitude_agl_m),
                    "hotspot",
                    (hotspot.north_m, hotspot.east_m, ground_down_m),
                )
        if measured is None:
            reason = f"{obs.view} claim has no metric range (no depth at it, no evidence hotspot in view)"
            check = StopCheck(False, reason, None, "none", threshold_m=threshold, view=obs.view)
            return check, _view_claim(obs, frame, pose)
        range_m, source, point = measured
        estimate = range_m + self.size_correction_m
        passed = estimate <= threshold
        reason = (
            f"{obs.view} {source} range {range_m:.1f} m + {self.size_correction_m:.1f} m size correction "
            f"= {estimate:.1f} m {'<=' if passed else '>'} {threshold:.1f} m"
        )
        share = self._cue_share(obs)
        if passed and share is not None and not self._meets_cue(share):
            passed = False
            reason += f"; core verification cues: {share.describe(self.config)}"
        if passed and source != "hotspot":
            seen, consistency, baseline_m = self._corroboration(point)
            if seen < self.config.stop_corroboration_steps:
                passed = False
                reason += f"; corroborated by {seen} step(s) < {self.config.stop_corroboration_steps}"
            elif self._from_one_place(baseline_m):
                passed = False
                reason += (
                    f"; verified from places {baseline_m:.1f} m apart < "
                    f"{self.config.stop_corroboration_baseline_m:.1f} m (one viewpoint repeats its mistakes)"
                )
            elif consistency < self.config.stop_min_verified_share:
                passed = False
                reason += (
                    f"; only {consistency:.0%} of the claims there met the cue "
                    f"< {self.config.stop_min_verified_share:.0%} (a look-alike?)"
                )
        check = StopCheck(
            passed, reason, estimate, source, range_m, self.size_correction_m, threshold, obs.view
        )
        return check, _claim_at(pose, *point)

    def _depth_range(
        self, obs: ViewObservation, frame: CameraFrame, pose: Pose
    ) -> tuple[float, str, WorldPoint] | None:
        """Conservative (largest) 3-D range among the claimed point's patch and the claimed box."""
        h, w = frame.depth_m.shape
        estimates: list[tuple[float, str, WorldPoint]] = []
        if obs.target_point_uv is not None:
            u, v = obs.target_point_uv
            col, row = _pixel(u, w), _pixel(v, h)
            r = self.config.stop_point_patch_px
            depth = _median_hit(
                frame, frame.depth_m[max(0, row - r) : row + r + 1, max(0, col - r) : col + r + 1]
            )
            if depth is not None:
                estimates.append(_range_along(frame, pose, u, v, depth, "depth_point"))
        if obs.target_box_uv is not None:
            u0, v0, u1, v1 = obs.target_box_uv
            u0, u1 = sorted((u0, u1))
            v0, v1 = sorted((v0, v1))
            c0, c1 = _pixel(u0, w), max(_pixel(u1, w), _pixel(u0, w)) + 1
            r0, r1 = _pixel(v0, h), max(_pixel(v1, h), _pixel(v0, h)) + 1
            step = max(1, math.ceil(math.sqrt((c1 - c0) * (r1 - r0) / self.config.stop_box_max_samples)))
            depth = _median_hit(frame, frame.depth_m[r0:r1:step, c0:c1:step])
            if depth is not None:
                estimates.append(
                    _range_along(frame, pose, 0.5 * (u0 + u1), 0.5 * (v0 + v1), depth, "depth_box")
                )
        return max(estimates, key=lambda e: e[0], default=None)

    def _hotspot_in_view(self, hotspot: Hotspot, frame: CameraFrame | None, ctx: PlannerContext) -> bool:
        """Whether the hotspot (on the ground) projects into the claiming view, widened by a tolerance."""
        if frame is None:
            return True
        tol = math.radians(self.config.stop_hotspot_fov_tolerance_deg)
        k = frame.depth_intrinsics
        tf = frame.tf_camera_to_world
        ground = np.array([hotspot.north_m, hotspot.east_m, ctx.pose.down_m + ctx.altitude_agl_m])
        x, y, z = tf[:3, :3].T @ (ground - tf[:3, 3])
        if z <= 0.0:
            return False
        half_h = math.atan(0.5 * k.width / k.fx) + tol
        half_v = math.atan(0.5 * k.height / k.fy) + tol
        return abs(math.atan2(x, z)) <= half_h and abs(math.atan2(y, z)) <= half_v


def _range_along(
    frame: CameraFrame, pose: Pose, u: float, v: float, depth_m: float, source: str
) -> tuple[float, str, WorldPoint]:
    n, e, d = frame.tf_camera_to_world[:3, 3] + depth_m * pixel_ray_world(frame, u, v)
    return pose.distance_to(float(n), float(e), float(d)), source, (float(n), float(e), float(d))


def _claim_at(pose: Pose, north_m: float, east_m: float, down_m: float) -> ClaimDirection:
    horizontal_m = pose.horizontal_distance_to(north_m, east_m)
    return ClaimDirection(
        pose.bearing_to_deg(north_m, east_m), math.degrees(math.atan2(down_m - pose.down_m, horizontal_m))
    )


def _view_claim(obs: ViewObservation, frame: CameraFrame | None, pose: Pose) -> ClaimDirection:
    """Direction of a claim without range: its image point, box centre or view axis."""
    u, v = Claim.of(obs).image_point or (0.5, 0.5)
    if frame is not None:
        n, e, d = pixel_ray_world(frame, u, v)
    else:
        mount = MOUNTS_BY_NAME.get(obs.view, MOUNTS_BY_NAME["front"])
        n, e, d = tf_camera_to_world(pose, mount)[:3, 2]
    bearing = wrap_deg(math.degrees(math.atan2(e, n)) - pose.yaw_deg)
    return ClaimDirection(bearing, math.degrees(math.atan2(d, math.hypot(n, e))))


def _untrusted(obs: ViewObservation, frame: CameraFrame | None) -> bool:
    """Whether the claim names an image point without trusted depth there (unknown, NaN, or no depth)."""
    uv = Claim.of(obs).image_point
    if uv is None:
        return False
    if frame is None or frame.depth_m.size == 0:
        return True
    h, w = frame.depth_m.shape
    return math.isnan(frame.depth_m[_pixel(uv[1], h), _pixel(uv[0], w)])


def _pixel(coord: float, size: int) -> int:
    return min(size - 1, max(0, int(coord * size)))


def _median_hit(frame: CameraFrame, depth: npt.NDArray[np.float32]) -> float | None:
    """Median of the depth pixels that hit a surface (sky and clipped pixels excluded)."""
    hits = depth[depth < frame.max_range_m - 1e-3]
    return float(np.median(hits)) if hits.size else None
