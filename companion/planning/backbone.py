"""The shared execution backbone (`app:backbone`, "Shared Execution Pipeline").

Every planner proposal passes through :meth:`ExecutionBackbone.filter`, which never emits a motion
that leaves the geofence or the altitude band or sweeps through a depth return. In order:

1. **Stop verification.** A stop passes only with a current qualified, stop-ready, target-specific
   observation *and* a metric range to the claimed target (depth at the claimed image point / box,
   else the evidence hotspot), corrected for the target's size, inside the success radius minus a
   margin; with a target cue the observation must meet the cue's core verification cues, and the
   claimed world point must be corroborated by claims from other recent steps (a one-view
   hallucination or a passing confuser cannot stop the episode). A rejected stop becomes an
   approach motion toward the claim, never a no-op.
2. **Recovery.** Repeated fence refusals, low net progress or an A,B,A,B oscillation of opposite
   actions start a recovery mode that keeps corrective motion toward the interior / away from the
   stagnant area for a fixed number of steps, whatever the planner proposes.
3. **Target-size-aware altitude regulation.** Above the preferred height band of the target's size
   class, a forward/rotate proposal may become a descent when the down view shows clearance
   (bounded streak, paused after any ascend).
4. **Feasibility.** An infeasible proposal is replaced by a stated alternative: a refused vertical
   motion by forward when feasible; otherwise a rotation, toward the fence interior when the fence
   refused it, else toward the side whose translation is feasible / whose view is more open, keeping
   the same turn direction while consecutive refusals last. Rotations are always feasible.

Collision check: each translation sweeps a capsule from the current position to the commanded one
(radius = vehicle radius + collision margin) that must not contain a depth return of the current
views (ground included) it approaches; returns the vehicle already moves away from do not block it,
so it can always leave a tight spot. Forward, left, right and descend need their camera (front,
left, right, down); ascend has none: it is judged by the returns the side views see near its column
and the unseen column above is assumed free up to the altitude band's ceiling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from companion.geometry import MOUNTS_BY_NAME, depth_to_world_points, pixel_ray_world, tf_camera_to_world
from companion.planning.config import ExecutionConfig
from companion.planning.context import Hotspot, PlannerContext, PlannerDecision
from companion.safety.geofence import Geofence
from companion.types import (
    Action,
    ActionSteps,
    CameraFrame,
    Pose,
    TargetCue,
    TargetSpec,
    ViewObservation,
    ViewSet,
    commanded_pose,
    wrap_deg,
)

FloatArray = npt.NDArray[np.float64]

TRANSLATIONS: tuple[Action, ...] = (Action.FORWARD, Action.LEFT, Action.RIGHT, Action.ASCEND, Action.DESCEND)
_HORIZONTAL: tuple[Action, ...] = (Action.FORWARD, Action.LEFT, Action.RIGHT)
_BODY_BEARING_DEG = {Action.FORWARD: 0.0, Action.RIGHT: 90.0, Action.LEFT: -90.0}
_REQUIRED_VIEW = {Action.FORWARD: "front", Action.LEFT: "left", Action.RIGHT: "right", Action.DESCEND: "down"}
_OPPOSITES = (
    frozenset({Action.ROTATE_LEFT, Action.ROTATE_RIGHT}),
    frozenset({Action.LEFT, Action.RIGHT}),
    frozenset({Action.ASCEND, Action.DESCEND}),
)
_REGULATED = frozenset({Action.FORWARD, Action.ROTATE_LEFT, Action.ROTATE_RIGHT})


@dataclass(frozen=True, slots=True)
class StopCheck:
    """The outcome of verifying one stop proposal."""

    passed: bool
    reason: str
    range_m: float | None
    """Estimated 3-D range to the target's reference point (measured range + size correction)."""
    source: str
    """"depth_point", "depth_box", "hotspot" or "none"."""
    measured_range_m: float | None = None
    """Range to what the source measured (the target's near surface for depth)."""
    correction_m: float = 0.0
    threshold_m: float = 0.0
    view: str | None = None


@dataclass(frozen=True, slots=True)
class ExecutionDecision:
    """What the backbone emits for one planner proposal."""

    action: Action
    reason: str
    overridden: bool
    proposal: Action
    stop_check: StopCheck | None = None
    recovery: str | None = None


@dataclass(frozen=True, slots=True)
class _Claim:
    """Direction of a stop claim seen from the vehicle: relative bearing and angle below the horizon."""

    bearing_deg: float
    below_deg: float


@dataclass(slots=True)
class _Recovery:
    kind: str
    detail: str
    heading_deg: float
    steps_left: int


class ExecutionBackbone:
    """Safety filter, altitude regulation, recovery and stop verification shared by every variant."""

    def __init__(
        self,
        config: ExecutionConfig,
        steps: ActionSteps,
        fence: Geofence,
        target: TargetSpec,
        cue: TargetCue | None = None,
    ) -> None:
        self.config = config
        self.cue = cue
        self.steps = steps
        self.fence = fence
        self.target = target
        self.min_agl_m = max(config.min_altitude_agl_m, fence.min_altitude_agl_m)
        self.max_agl_m = min(config.max_altitude_agl_m, fence.max_altitude_agl_m)
        if self.min_agl_m >= self.max_agl_m:
            raise ValueError(
                f"empty altitude band: config [{config.min_altitude_agl_m}, {config.max_altitude_agl_m}] m "
                f"and fence [{fence.min_altitude_agl_m}, {fence.max_altitude_agl_m}] m AGL do not overlap"
            )
        self._clearance_m = config.clearance_m
        self._reach_m = max(steps.horizontal_m, steps.vertical_m) + self._clearance_m
        footprint = target.footprint_m2 or config.default_footprint_m2.of(target.size_class)
        self.size_correction_m = config.reference_offset_factor * math.sqrt(footprint)
        self.reset()

    def reset(self) -> None:
        """Forget the episode: recovery, regulation, boundary contacts and the feasibility cache."""
        self._cache: tuple[Pose, float, ViewSet, dict[Action, str | None]] | None = None
        self._recovery: _Recovery | None = None
        self._history_floor_step: int | None = None
        self._boundary_steps: list[int] = []
        self._regulation_streak = 0
        self._regulation_pause_until = -1
        self._last_avoid: tuple[int, Action] | None = None
        self._claims: list[tuple[int, tuple[float, float, float], float | None]] = []
        self._lookalikes: list[tuple[float, float]] = []

    # ---- feasibility -----------------------------------------------------------------------------

    def feasibility(self, pose: Pose, altitude_agl_m: float, views: ViewSet) -> dict[Action, str | None]:
        """None for a feasible action, else why not. Rotations and stop (hovering) are always feasible."""
        cached = self._cache
        if cached is not None and cached[2] is views and cached[0] == pose and cached[1] == altitude_agl_m:
            return dict(cached[3])
        reasons: dict[Action, str | None] = dict.fromkeys(Action)
        ends = {a: commanded_pose(pose, a, self.steps) for a in TRANSLATIONS}
        reasons[Action.ASCEND] = self._altitude_reason(Action.ASCEND, altitude_agl_m)
        reasons[Action.DESCEND] = self._altitude_reason(Action.DESCEND, altitude_agl_m)
        start_clearance_m = self.fence.clearance_m(pose.north_m, pose.east_m)
        for a in _HORIZONTAL:
            reasons[a] = self._fence_reason(pose, ends[a], start_clearance_m)
        for a, view in _REQUIRED_VIEW.items():
            if reasons[a] is None and view not in views.frames:
                reasons[a] = f"unseen: no {view} depth view to check {a} against"
        pending = [a for a in TRANSLATIONS if reasons[a] is None]
        if pending:
            reasons.update(self._collision_reasons(pose, [ends[a] for a in pending], pending, views))
        self._cache = (pose, altitude_agl_m, views, reasons)
        return dict(reasons)

    def _altitude_reason(self, action: Action, altitude_agl_m: float) -> str | None:
        if action is Action.ASCEND:
            to_m = altitude_agl_m + self.steps.vertical_m
            if to_m > self.max_agl_m:
                return f"altitude band: ascend to {to_m:.1f} m AGL exceeds the {self.max_agl_m:.1f} m ceiling"
            return None
        to_m = altitude_agl_m - self.steps.vertical_m
        if to_m < self.min_agl_m:
            return f"min altitude: descend to {to_m:.1f} m AGL is below the {self.min_agl_m:.1f} m minimum"
        return None

    def _fence_reason(self, pose: Pose, end: Pose, start_clearance_m: float) -> str | None:
        margin = self.config.fence_margin_m
        start_ne, end_ne = (pose.north_m, pose.east_m), (end.north_m, end.east_m)
        end_clearance_m = self.fence.clearance_m(*end_ne)
        if start_clearance_m >= margin:
            if self.fence.segment_inside(start_ne, end_ne, margin):
                return None
            return (
                f"fence: the path must stay {margin:.1f} m inside the boundary "
                f"(end clearance {end_clearance_m:.1f} m)"
            )
        # Already inside the margin band (or outside): only motions that gain clearance.
        if end_clearance_m > start_clearance_m:
            return None
        return (
            f"fence: at {start_clearance_m:.1f} m clearance, only motions toward the interior "
            f"(end clearance {end_clearance_m:.1f} m)"
        )

    def _stride(self, frame: CameraFrame, reach_m: float) -> int:
        k = frame.depth_intrinsics
        # The central pixel subtends the largest angle of a pinhole image.
        pixel_angle_rad = 2.0 * math.atan(0.5 / min(k.fx, k.fy))
        stride = int(self.config.thin_obstacle_width_m / (reach_m * pixel_angle_rad))
        return max(1, min(self.config.max_depth_stride, stride))

    def _collision_reasons(
        self, pose: Pose, ends: list[Pose], actions: list[Action], views: ViewSet
    ) -> dict[Action, str | None]:
        p0 = np.array([pose.north_m, pose.east_m, pose.down_m])
        chunks: list[FloatArray] = []
        names: list[str] = []
        for name, frame in views.frames.items():
            origin = frame.tf_camera_to_world[:3, 3]
            reach_m = self._reach_m + float(np.linalg.norm(origin - p0))
            stride = self._stride(frame, reach_m)
            if not (frame.depth_m[::stride, ::stride] < reach_m).any():
                continue
            points, hit = depth_to_world_points(frame, stride, max_range_m=reach_m)
            # Coordinates first: numpy is slow on a trailing axis of length 3.
            chunks.append(np.stack([points[..., i][hit] - p0[i] for i in range(3)]))
            names.append(name)
        result: dict[Action, str | None] = dict.fromkeys(actions)
        if not chunks:
            return result
        q = np.concatenate(chunks, axis=1)
        view_ends = np.cumsum([c.shape[1] for c in chunks])
        c2 = self._clearance_m**2
        disp = np.array(
            [[e.north_m - pose.north_m, e.east_m - pose.east_m, e.down_m - pose.down_m] for e in ends]
        )
        # Necessary conditions shrink the point set: a return within the clearance of a level path
        # lies within the clearance of its height, one near a vertical path within it horizontally.
        level = disp[:, 2] == 0.0
        vertical = (disp[:, 0] == 0.0) & (disp[:, 1] == 0.0)
        groups = (
            (level, np.abs(q[2]) < self._clearance_m),
            (vertical, q[0] ** 2 + q[1] ** 2 < c2),
            (~level & ~vertical, np.ones(q.shape[1], dtype=bool)),
        )
        for cols, keep in groups:
            if not cols.any() or not keep.any():
                continue
            idx = np.flatnonzero(keep)
            sub, d = q[:, idx], disp[cols]
            qq = sub[0] * sub[0] + sub[1] * sub[1] + sub[2] * sub[2]
            proj = d @ sub
            len2 = (d * d).sum(axis=1)[:, None]
            t = np.clip(proj / len2, 0.0, 1.0)
            dist2 = qq - 2.0 * t * proj + t * t * len2
            # A return blocks a motion only if the motion approaches it (proj > 0).
            blocked = (dist2 < c2) & (proj > 0.0)
            for j, col in enumerate(np.flatnonzero(cols)):
                if not blocked[j].any():
                    continue
                k = int(np.argmin(np.where(blocked[j], dist2[j], np.inf)))
                view = names[int(np.searchsorted(view_ends, idx[k], side="right"))]
                result[actions[col]] = (
                    f"collision: {view} depth return {math.sqrt(qq[k]):.1f} m away lies "
                    f"{math.sqrt(max(dist2[j, k], 0.0)):.2f} m from the swept path "
                    f"(clearance {self._clearance_m:.2f} m)"
                )
        return result

    # ---- filter ----------------------------------------------------------------------------------

    def filter(self, proposal: PlannerDecision, ctx: PlannerContext, views: ViewSet) -> ExecutionDecision:
        """The executed action for a planner proposal (see the module docstring for the order)."""
        feas = self.feasibility(ctx.pose, ctx.altitude_agl_m, views)
        proposed = proposal.action
        if ctx.action_history and ctx.action_history[-1] is Action.ASCEND:
            self._pause_regulation(ctx.step)
        if proposed.is_motion and (feas[proposed] or "").startswith("fence"):
            self._boundary_steps.append(ctx.step)
        self._remember_claims(ctx, views)
        stop_check: StopCheck | None = None
        claim: _Claim | None = None
        if proposed is Action.STOP:
            stop_check, claim = self._verify(ctx, views)
            if stop_check.passed:
                return self._emit(
                    Action.STOP, f"stop verified: {stop_check.reason}", proposal, ctx, stop_check
                )
        recovery = self._recovery_for(ctx, views, proposed)
        if recovery is not None:
            action, why = self._recovery_action(recovery, ctx, views, feas)
            recovery.steps_left -= 1
            label = f"{recovery.kind}: {recovery.detail} ({recovery.steps_left} steps left)"
            if recovery.steps_left <= 0:
                self._recovery = None
                self._history_floor_step = ctx.step + 1
                self._boundary_steps = []
            if stop_check is not None:
                why = f"stop rejected ({stop_check.reason}); {why}"
            return self._emit(action, f"recovery {label}: {why}", proposal, ctx, stop_check, label)
        if stop_check is not None:
            action, why = self._approach(claim, ctx, views, feas)
            return self._emit(
                action, f"stop rejected ({stop_check.reason}); {why}", proposal, ctx, stop_check
            )
        regulated = self._regulation(proposed, ctx, feas)
        if regulated is not None:
            return self._emit(Action.DESCEND, regulated, proposal, ctx, regulating=True)
        if feas[proposed] is None:
            return self._emit(proposed, f"{proposed} feasible", proposal, ctx)
        action, why = self._alternative(proposed, feas, ctx, views)
        return self._emit(action, f"{proposed} refused ({feas[proposed]}); {why}", proposal, ctx)

    def _emit(
        self,
        action: Action,
        reason: str,
        proposal: PlannerDecision,
        ctx: PlannerContext,
        stop_check: StopCheck | None = None,
        recovery: str | None = None,
        regulating: bool = False,
    ) -> ExecutionDecision:
        if regulating:
            self._regulation_streak += 1
            if self._regulation_streak >= self.config.regulation_max_consecutive:
                self._pause_regulation(ctx.step)
        else:
            self._regulation_streak = 0
        return ExecutionDecision(
            action, reason, action is not proposal.action, proposal.action, stop_check, recovery
        )

    def _pause_regulation(self, step: int) -> None:
        self._regulation_streak = 0
        self._regulation_pause_until = step + self.config.regulation_cooldown_steps

    # ---- alternatives ----------------------------------------------------------------------------

    def _alternative(
        self, proposed: Action, feas: dict[Action, str | None], ctx: PlannerContext, views: ViewSet
    ) -> tuple[Action, str]:
        if proposed in (Action.ASCEND, Action.DESCEND) and feas[Action.FORWARD] is None:
            return Action.FORWARD, "holding height, forward instead"
        refused_by_fence = (feas[proposed] or "").startswith("fence") or (
            proposed not in _HORIZONTAL and (feas[Action.FORWARD] or "").startswith("fence")
        )
        return self._avoid_rotation(ctx, views, feas, toward_interior=refused_by_fence)

    def _avoid_rotation(
        self, ctx: PlannerContext, views: ViewSet, feas: dict[Action, str | None], toward_interior: bool
    ) -> tuple[Action, str]:
        last = self._last_avoid
        if last is not None and last[0] == ctx.step - 1:
            action, why = last[1], "keeping the previous avoidance turn"
        elif toward_interior:
            action = self._rotation_toward(self._interior_heading_deg(ctx.pose), ctx.pose)
            why = "toward the fence interior"
        elif (feas[Action.LEFT] is None) != (feas[Action.RIGHT] is None):
            left_ok = feas[Action.LEFT] is None
            action = Action.ROTATE_LEFT if left_ok else Action.ROTATE_RIGHT
            why = f"toward the feasible {'left' if left_ok else 'right'} side"
        else:
            left, right = self._openness_m(views, "left"), self._openness_m(views, "right")
            action = Action.ROTATE_LEFT if left > right else Action.ROTATE_RIGHT
            why = f"toward the more open side (left {left:.1f} m, right {right:.1f} m)"
        self._last_avoid = (ctx.step, action)
        return action, why

    @staticmethod
    def _rotation_toward(heading_deg: float, pose: Pose) -> Action:
        return Action.ROTATE_RIGHT if wrap_deg(heading_deg - pose.yaw_deg) >= 0.0 else Action.ROTATE_LEFT

    def _interior_heading_deg(self, pose: Pose) -> float:
        dn, de = self.fence.inward_direction_ne(pose.north_m, pose.east_m)
        return math.degrees(math.atan2(de, dn))

    def _openness_m(self, views: ViewSet, name: str) -> float:
        """Mean clipped depth near the horizon of a level view; -inf when the view is missing."""
        frame = views.frames.get(name)
        if frame is None:
            return -math.inf
        k = frame.depth_intrinsics
        half_rows = k.fy * math.tan(math.radians(self.config.open_side_band_deg))
        lo, hi = max(0, int(k.cy - half_rows)), min(k.height, math.ceil(k.cy + half_rows))
        step = self.config.max_depth_stride
        band = frame.depth_m[lo:hi:step, ::step]
        return float(np.minimum(band, self.config.open_side_range_m).mean())

    # ---- target-size-aware altitude regulation ---------------------------------------------------

    def _regulation(
        self, proposed: Action, ctx: PlannerContext, feas: dict[Action, str | None]
    ) -> str | None:
        """The reason for a regulation descent replacing the proposal, or None."""
        if proposed not in _REGULATED or ctx.step < self._regulation_pause_until:
            return None
        low_m, high_m = self.config.preferred_agl_m.of(self.target.size_class)
        agl = ctx.altitude_agl_m
        if agl <= high_m or agl - self.steps.vertical_m < low_m or feas[Action.DESCEND] is not None:
            return None
        return (
            f"altitude regulation: {agl:.1f} m AGL is above the preferred {low_m:.0f}-{high_m:.0f} m "
            f"for a {self.target.size_class} target and the down view is clear; descend instead of {proposed}"
        )

    # ---- recovery --------------------------------------------------------------------------------

    def _usable(self, ctx: PlannerContext, available: int) -> int:
        """How many of the latest history entries belong to steps after the last recovery."""
        if self._history_floor_step is None:
            return available
        return max(0, min(available, ctx.step - self._history_floor_step))

    def _recovery_for(self, ctx: PlannerContext, views: ViewSet, proposed: Action) -> _Recovery | None:
        if self._recovery is not None:
            return self._recovery
        cfg = self.config
        self._boundary_steps = [s for s in self._boundary_steps if ctx.step - s < cfg.boundary_window_steps]
        n_actions = self._usable(ctx, len(ctx.action_history))
        actions = list(ctx.action_history[len(ctx.action_history) - n_actions :])
        if proposed.is_motion:
            actions.append(proposed)
        n_poses = self._usable(ctx, len(ctx.pose_history))
        poses = [*ctx.pose_history[len(ctx.pose_history) - n_poses :], ctx.pose]
        trigger: tuple[str, str] | None = None
        if len(self._boundary_steps) >= cfg.boundary_contacts_to_recover:
            trigger = (
                "boundary",
                f"{len(self._boundary_steps)} fence refusals in {cfg.boundary_window_steps} steps",
            )
        elif len(actions) >= cfg.oscillation_length and _oscillates(actions[-cfg.oscillation_length :]):
            trigger = ("oscillation", f"{actions[-2]}/{actions[-1]} alternation")
        elif len(poses) > cfg.progress_window_steps:
            first, now = poses[-cfg.progress_window_steps - 1], poses[-1]
            net_m = now.distance_to(first.north_m, first.east_m, first.down_m)
            if net_m < cfg.min_progress_m:
                trigger = ("low progress", f"{net_m:.1f} m net in {cfg.progress_window_steps} steps")
        if trigger is None:
            return None
        self._boundary_steps = []
        heading_deg, toward = self._recovery_heading(
            trigger[0], ctx, views, poses[-cfg.progress_window_steps - 1 :]
        )
        self._recovery = _Recovery(
            trigger[0],
            f"{trigger[1]}; heading {heading_deg:.0f} deg {toward}",
            heading_deg,
            cfg.recovery_duration_steps,
        )
        return self._recovery

    def _recovery_heading(
        self, kind: str, ctx: PlannerContext, views: ViewSet, window: list[Pose]
    ) -> tuple[float, str]:
        pose = ctx.pose
        if (
            kind == "boundary"
            or self.fence.clearance_m(pose.north_m, pose.east_m) < self.config.recovery_boundary_zone_m
        ):
            return self._interior_heading_deg(pose), "toward the interior"
        cn = sum(p.north_m for p in window) / len(window)
        ce = sum(p.east_m for p in window) / len(window)
        if math.hypot(pose.north_m - cn, pose.east_m - ce) >= self.config.recovery_min_escape_m:
            away_deg = math.degrees(math.atan2(pose.east_m - ce, pose.north_m - cn))
            return away_deg, "away from the stagnant area"
        openness = {name: self._openness_m(views, name) for name in ("front", "left", "right")}
        best = max(openness, key=lambda name: openness[name])
        if not math.isfinite(openness[best]):
            return self._interior_heading_deg(pose), "toward the interior"
        return wrap_deg(pose.yaw_deg + MOUNTS_BY_NAME[best].yaw_deg), f"into the most open ({best}) view"

    def _recovery_action(
        self, recovery: _Recovery, ctx: PlannerContext, views: ViewSet, feas: dict[Action, str | None]
    ) -> tuple[Action, str]:
        bearing = wrap_deg(recovery.heading_deg - ctx.pose.yaw_deg)
        offsets = {a: abs(wrap_deg(bearing - _BODY_BEARING_DEG[a])) for a in _HORIZONTAL if feas[a] is None}
        aligned = [a for a, off in offsets.items() if off <= self.config.recovery_max_offset_deg]
        if aligned:
            return min(aligned, key=lambda a: offsets[a]), "corrective translation"
        if abs(bearing) > 0.5 * self.steps.yaw_deg:
            turn = self._rotation_toward(recovery.heading_deg, ctx.pose)
            return turn, "turning toward the recovery heading"
        action, why = self._avoid_rotation(ctx, views, feas, toward_interior=False)
        return action, f"aligned but blocked; {why}"

    # ---- stop verification -----------------------------------------------------------------------

    def verify_stop(self, ctx: PlannerContext, views: ViewSet) -> StopCheck:
        """Whether a stop would pass now (see the module docstring)."""
        self._remember_claims(ctx, views)
        return self._verify(ctx, views)[0]

    def _verify(self, ctx: PlannerContext, views: ViewSet) -> tuple[StopCheck, _Claim | None]:
        threshold = self.config.stop_threshold_m
        candidates = [o for o in ctx.observations if o.can_support_stop and o.stop_ready]
        if not candidates:
            hotspot = max(self._evidence_hotspots(ctx), key=lambda h: h.evidence, default=None)
            claim = (
                None
                if hotspot is None
                else self._claim_at(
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

    def _remember_claims(self, ctx: PlannerContext, views: ViewSet) -> None:
        """Keep the depth-located world point of every current target claim, qualified or not: how
        often claims at a place meet the cue is what tells a look-alike, and qualification removes
        exactly the claims that do not."""
        horizon = ctx.step - self.config.stop_corroboration_window_steps
        # Idempotent per step: a second look at the same step replaces that step's claims.
        self._claims = [c for c in self._claims if horizon < c[0] != ctx.step]
        for obs in ctx.observations:
            frame = views.frames.get(obs.view)
            if obs.claims_target and frame is not None:
                measured = self._depth_range(obs, frame, ctx.pose)
                if measured is not None:
                    self._claims.append((ctx.step, measured[2], self._cue_share(obs)))
        self._judge_places()

    def _corroboration(self, point: tuple[float, float, float]) -> tuple[int, float]:
        """Distinct recent steps whose claims near ``point`` met the cue, and the share of claims
        near it that did (1.0 without a cue): a look-alike is claimed too, but rarely fully verified."""
        r = self.config.stop_corroboration_radius_m
        near = [(s, share) for s, p, share in self._claims if math.dist(p, point) <= r]
        verified = [s for s, share in near if self._meets_cue(share)]
        return len(set(verified)), (len(verified) / len(near) if near else 0.0)

    def lookalike_places(self) -> tuple[tuple[float, float], ...]:
        """(north_m, east_m) of the places found to be look-alikes so far (see ``_judge_places``)."""
        return tuple(self._lookalikes)

    def _judge_places(self) -> None:
        """Mark and unmark look-alike places from the recent claims.

        A claim with at least ``lookalike_min_claims`` recent claims within the corroboration radius
        is a judged place: fewer than ``stop_min_verified_share`` of them meeting the cue marks it a
        look-alike (a stop there would be refused as one), at least that share clears a mark nearby.
        Marks outlive the window: the UAV leaves, the evidence there stays."""
        cfg = self.config
        if len(self._claims) < cfg.lookalike_min_claims:
            return
        r = cfg.stop_corroboration_radius_m
        points = np.array([p for _, p, _ in self._claims])
        verified = np.array([self._meets_cue(s) for _, _, s in self._claims])
        near = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2) <= r
        count = near.sum(axis=1)
        share = (near & verified[None, :]).sum(axis=1) / count
        judged = count >= cfg.lookalike_min_claims
        for i in np.flatnonzero(judged & (share >= cfg.stop_min_verified_share)):
            n, e = float(points[i, 0]), float(points[i, 1])
            self._lookalikes = [(pn, pe) for pn, pe in self._lookalikes if math.hypot(n - pn, e - pe) > r]
        flagged = np.flatnonzero(judged & (share < cfg.stop_min_verified_share))
        for i in flagged[np.argsort(-count[flagged], kind="stable")]:
            n, e = float(points[i, 0]), float(points[i, 1])
            if all(math.hypot(n - pn, e - pe) > r for pn, pe in self._lookalikes):
                self._lookalikes.append((n, e))

    def _meets_cue(self, share: float | None) -> bool:
        """A claim's cue share counts as verified (None: there is no cue to check)."""
        return share is None or share >= self.config.stop_min_cue_share

    def _cue_share(self, obs: ViewObservation) -> float | None:
        if self.cue is None or not self.cue.verification_cues:
            return None
        met = {c.lower() for c in obs.verification_cues_met}
        return sum(c.lower() in met for c in self.cue.verification_cues) / len(self.cue.verification_cues)

    def _evidence_hotspots(self, ctx: PlannerContext) -> list[Hotspot]:
        return [h for h in ctx.hotspots if h.evidence > self.config.stop_hotspot_min_evidence]

    def _check_claim(
        self, obs: ViewObservation, ctx: PlannerContext, views: ViewSet
    ) -> tuple[StopCheck, _Claim]:
        pose, threshold = ctx.pose, self.config.stop_threshold_m
        frame = views.frames.get(obs.view)
        measured: tuple[float, str, tuple[float, float, float]] | None = None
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
            return check, self._view_claim(obs, frame, pose)
        range_m, source, point = measured
        estimate = range_m + self.size_correction_m
        passed = estimate <= threshold
        reason = (
            f"{obs.view} {source} range {range_m:.1f} m + {self.size_correction_m:.1f} m size correction "
            f"= {estimate:.1f} m {'<=' if passed else '>'} {threshold:.1f} m"
        )
        share = self._cue_share(obs)
        if passed and not self._meets_cue(share):
            passed = False
            reason += f"; core verification cues {share:.0%} met < {self.config.stop_min_cue_share:.0%}"
        if passed and source != "hotspot":
            seen, consistency = self._corroboration(point)
            if seen < self.config.stop_corroboration_steps:
                passed = False
                reason += f"; corroborated by {seen} step(s) < {self.config.stop_corroboration_steps}"
            elif consistency < self.config.stop_min_verified_share:
                passed = False
                reason += (
                    f"; only {consistency:.0%} of the claims there met the cue "
                    f"< {self.config.stop_min_verified_share:.0%} (a look-alike?)"
                )
        check = StopCheck(
            passed, reason, estimate, source, range_m, self.size_correction_m, threshold, obs.view
        )
        return check, self._claim_at(pose, *point)

    def _depth_range(
        self, obs: ViewObservation, frame: CameraFrame, pose: Pose
    ) -> tuple[float, str, tuple[float, float, float]] | None:
        """Conservative (largest) 3-D range among the claimed point's patch and the claimed box."""
        h, w = frame.depth_m.shape
        estimates: list[tuple[float, str, tuple[float, float, float]]] = []
        if obs.target_point_uv is not None:
            u, v = obs.target_point_uv
            col, row = _pixel(u, w), _pixel(v, h)
            r = self.config.stop_point_patch_px
            depth = _median_hit(
                frame, frame.depth_m[max(0, row - r) : row + r + 1, max(0, col - r) : col + r + 1]
            )
            if depth is not None:
                estimates.append(self._range_along(frame, pose, u, v, depth, "depth_point"))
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
                    self._range_along(frame, pose, 0.5 * (u0 + u1), 0.5 * (v0 + v1), depth, "depth_box")
                )
        return max(estimates, key=lambda e: e[0], default=None)

    @staticmethod
    def _range_along(
        frame: CameraFrame, pose: Pose, u: float, v: float, depth_m: float, source: str
    ) -> tuple[float, str, tuple[float, float, float]]:
        n, e, d = frame.tf_camera_to_world[:3, 3] + depth_m * pixel_ray_world(frame, u, v)
        return pose.distance_to(float(n), float(e), float(d)), source, (float(n), float(e), float(d))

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

    @staticmethod
    def _claim_at(pose: Pose, north_m: float, east_m: float, down_m: float) -> _Claim:
        horizontal_m = pose.horizontal_distance_to(north_m, east_m)
        return _Claim(
            pose.bearing_to_deg(north_m, east_m), math.degrees(math.atan2(down_m - pose.down_m, horizontal_m))
        )

    @staticmethod
    def _view_claim(obs: ViewObservation, frame: CameraFrame | None, pose: Pose) -> _Claim:
        """Direction of a claim without range: its image point, box centre or view axis."""
        if obs.target_point_uv is not None:
            u, v = obs.target_point_uv
        elif obs.target_box_uv is not None:
            u0, v0, u1, v1 = obs.target_box_uv
            u, v = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
        else:
            u = v = 0.5
        if frame is not None:
            n, e, d = pixel_ray_world(frame, u, v)
        else:
            mount = MOUNTS_BY_NAME.get(obs.view, MOUNTS_BY_NAME["front"])
            n, e, d = tf_camera_to_world(pose, mount)[:3, 2]
        bearing = wrap_deg(math.degrees(math.atan2(e, n)) - pose.yaw_deg)
        return _Claim(bearing, math.degrees(math.atan2(d, math.hypot(n, e))))

    def _approach(
        self, claim: _Claim | None, ctx: PlannerContext, views: ViewSet, feas: dict[Action, str | None]
    ) -> tuple[Action, str]:
        """A motion toward the claim (descend when steeply below, else turn toward it, else forward)."""
        if claim is None:
            guided = ctx.guidance.preferred_action if ctx.guidance is not None else Action.FORWARD
            for action in (guided, Action.FORWARD):
                if action.is_motion and feas[action] is None:
                    return action, f"nothing to approach; {action} to keep searching"
            return self._avoid_rotation(ctx, views, feas, toward_interior=False)
        order: list[Action] = []
        if claim.below_deg >= self.config.approach_descend_elevation_deg:
            order.append(Action.DESCEND)
        if abs(claim.bearing_deg) > 0.5 * self.steps.yaw_deg:
            order.append(Action.ROTATE_RIGHT if claim.bearing_deg > 0 else Action.ROTATE_LEFT)
        order.append(Action.FORWARD)
        if claim.below_deg > 0.0:
            order.append(Action.DESCEND)
        where = f"claim at bearing {claim.bearing_deg:.0f} deg, {claim.below_deg:.0f} deg below the horizon"
        for action in order:
            if feas[action] is None:
                return action, f"approach: {action} toward the {where}"
        action, why = self._avoid_rotation(ctx, views, feas, toward_interior=False)
        return action, f"approach blocked toward the {where}; {why}"


def _oscillates(tail: list[Action]) -> bool:
    """A,B,A,B,... with {A, B} a pair of opposite actions."""
    a, b = tail[0], tail[1]
    return frozenset({a, b}) in _OPPOSITES and all(x is (a if i % 2 == 0 else b) for i, x in enumerate(tail))


def _pixel(coord: float, size: int) -> int:
    return min(size - 1, max(0, int(coord * size)))


def _median_hit(frame: CameraFrame, depth: npt.NDArray[np.float32]) -> float | None:
    """Median of the depth pixels that hit a surface (sky and clipped pixels excluded)."""
    hits = depth[depth < frame.max_range_m - 1e-3]
    return float(np.median(hits)) if hits.size else None
