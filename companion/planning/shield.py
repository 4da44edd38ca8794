"""The safety shield: which motions are feasible at a pose, and why the others are not.

A translation is feasible only if it keeps the altitude band, stays inside the geofence by the fence
margin (or, already within that margin, gains clearance) and sweeps through no depth return.
Rotations and stop (hovering) are always feasible.

Collision check: each translation sweeps a capsule from the current position to the commanded one
(radius = vehicle radius + collision margin) that must not contain a depth return of the current
views (ground included) it approaches; returns the vehicle already moves away from do not block it,
so it can always leave a tight spot. Forward, left, right and descend need their camera's depth
(front, left, right, down); ascend has none: it is judged by the returns the side views see near its column
and the unseen column above is assumed free up to the altitude band's ceiling.

Unknown depth (NaN) is never free space: a sampled pixel block holding one stands for a return
anywhere along its ray, sampled every ``thin_obstacle_width_m`` out to the reach, and blocks every
motion whose capsule such a point lies in while the motion approaches it. Near the vehicle the
capsule fills the half-space ahead of the motion, so an unknown pixel blocks each motion its ray
leans toward (and none it leans away from). Far depth (sky and beyond the range: ``max_range_m`` or
+inf) is free, as a known miss.
"""

from __future__ import annotations

import math

import numpy as np

from companion.geometry import FloatArray, depth_hit_points, unit_rays
from companion.lru import Lru
from companion.planning.config import ExecutionConfig
from companion.safety.geofence import Geofence
from companion.types import Action, ActionSteps, CameraFrame, Pose, ViewSet, commanded_pose

TRANSLATIONS: tuple[Action, ...] = (Action.FORWARD, Action.LEFT, Action.RIGHT, Action.ASCEND, Action.DESCEND)
HORIZONTAL: tuple[Action, ...] = (Action.FORWARD, Action.LEFT, Action.RIGHT)
_CACHE_POSES = 16
_Key = tuple[Pose, float, tuple[tuple[str, bool, int, int, bytes], ...]]
_REQUIRED_VIEW = {Action.FORWARD: "front", Action.LEFT: "left", Action.RIGHT: "right", Action.DESCEND: "down"}


class SafetyShield:
    """Altitude band, geofence and collision checks of every translation at a pose."""

    def __init__(self, config: ExecutionConfig, steps: ActionSteps, fence: Geofence) -> None:
        self.config = config
        self.steps = steps
        self.fence = fence
        self.min_agl_m = max(config.min_altitude_agl_m, fence.min_altitude_agl_m)
        self.max_agl_m = min(config.max_altitude_agl_m, fence.max_altitude_agl_m)
        if self.min_agl_m >= self.max_agl_m:
            raise ValueError(
                f"empty altitude band: config [{config.min_altitude_agl_m}, {config.max_altitude_agl_m}] m "
                f"and fence [{fence.min_altitude_agl_m}, {fence.max_altitude_agl_m}] m AGL do not overlap"
            )
        self._clearance_m = config.clearance_m
        self._reach_m = max(steps.horizontal_m, steps.vertical_m) + self._clearance_m
        self.reset()

    def reset(self) -> None:
        """Forget the cached feasibility."""
        self._cache: Lru[_Key, tuple[ViewSet, dict[Action, str | None]]] = Lru(_CACHE_POSES)

    def feasibility(self, pose: Pose, altitude_agl_m: float, views: ViewSet) -> dict[Action, str | None]:
        """None for a feasible action, else why not. Rotations and stop (hovering) are always feasible.

        Answers are kept for the last poses: the step asks twice, and a pose met again in the
        simulator brings the images of its last render (the entries hold their views, so that no
        other image can take their ids)."""
        key = (pose, altitude_agl_m, views.images_key())
        cached = self._cache.get(key)
        if cached is not None:
            return dict(cached[1])
        reasons: dict[Action, str | None] = dict.fromkeys(Action)
        ends = {a: commanded_pose(pose, a, self.steps) for a in TRANSLATIONS}
        reasons[Action.ASCEND] = self._altitude_reason(Action.ASCEND, altitude_agl_m)
        reasons[Action.DESCEND] = self._altitude_reason(Action.DESCEND, altitude_agl_m)
        start_clearance_m = self.fence.clearance_m(pose.north_m, pose.east_m)
        for a in HORIZONTAL:
            reasons[a] = self._fence_reason(pose, ends[a], start_clearance_m)
        for a, view in _REQUIRED_VIEW.items():
            frame = views.frames.get(view)
            # An empty depth image (cameras without depth) is as unseen as a missing view.
            if reasons[a] is None and (frame is None or frame.depth_m.size == 0):
                reasons[a] = f"unseen: no {view} depth view to check {a} against"
        pending = [a for a in TRANSLATIONS if reasons[a] is None]
        if pending:
            reasons.update(self._collision_reasons(pose, [ends[a] for a in pending], pending, views))
        self._cache.put(key, (views, reasons))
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
        sources: list[tuple[str, bool]] = []  # (view, from unknown depth) of each chunk
        for name, frame in views.frames.items():
            origin = frame.tf_camera_to_world[:3, 3]
            reach_m = self._reach_m + float(np.linalg.norm(origin - p0))
            stride = self._stride(frame, reach_m)
            if (frame.depth_m[::stride, ::stride] < reach_m).any():
                # Coordinates first: numpy is slow on a trailing axis of length 3.
                points = depth_hit_points(frame, stride, max_range_m=reach_m)
                chunks.append(points - p0[:, None])
                sources.append((name, False))
            rays = _unknown_rays(frame, stride)
            if rays.shape[1]:
                t = np.arange(self.config.thin_obstacle_width_m, reach_m, self.config.thin_obstacle_width_m)
                rel = origin - p0
                chunks.append(np.stack([(rel[i] + t[:, None] * rays[i]).ravel() for i in range(3)]))
                sources.append((name, True))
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
        horizontal2 = q[0] * q[0] + q[1] * q[1]
        qq_all = horizontal2 + q[2] * q[2]
        groups = (
            (level, np.abs(q[2]) < self._clearance_m),
            (vertical, horizontal2 < c2),
            (~level & ~vertical, np.ones(q.shape[1], dtype=bool)),
        )
        for cols, keep in groups:
            if not cols.any() or not keep.any():
                continue
            idx = np.flatnonzero(keep)
            d = disp[cols]
            if idx.size == q.shape[1]:
                sub, qq = q, qq_all
            else:
                # np.take: several times faster than fancy indexing on this layout.
                sub, qq = np.take(q, idx, axis=1), np.take(qq_all, idx)
            proj = d @ sub
            len2 = (d * d).sum(axis=1)
            for j, col in enumerate(np.flatnonzero(cols)):
                # A return blocks a motion only if the motion approaches it (proj > 0): only those
                # points are measured (elementwise the same values, the same first minimum).
                ahead = np.flatnonzero(proj[j] > 0.0)
                if not ahead.size:
                    continue
                p = np.take(proj[j], ahead)
                t = p / len2[j]
                np.clip(t, 0.0, 1.0, out=t)
                # dist2 = qq - 2 t proj + t^2 len2, evaluated in that order, in place.
                dist2 = 2.0 * t
                dist2 *= p
                np.subtract(np.take(qq, ahead), dist2, out=dist2)
                t *= t
                t *= len2[j]
                dist2 += t
                blocked = dist2 < c2
                if not blocked.any():
                    continue
                nearest = int(np.argmin(np.where(blocked, dist2, np.inf)))
                k = int(ahead[nearest])
                view, unknown = sources[int(np.searchsorted(view_ends, idx[k], side="right"))]
                what = (
                    "point of a ray without trusted depth (NaN is not free space)"
                    if unknown
                    else "depth return"
                )
                result[actions[col]] = (
                    f"collision: {view} {what} {math.sqrt(qq[k]):.1f} m away lies "
                    f"{math.sqrt(max(dist2[nearest], 0.0)):.2f} m from the swept path "
                    f"(clearance {self._clearance_m:.2f} m)"
                )
        return result


def _unknown_rays(frame: CameraFrame, stride: int) -> FloatArray:
    """World unit rays (3, N) of the sampled pixels whose ``stride`` x ``stride`` block holds an
    unknown (NaN) depth: pooled, so an unknown pixel between sampled rays still counts."""
    # The minimum is NaN exactly when a pixel is: a cheap test that builds no mask in the usual case.
    if not np.isnan(frame.depth_m.min(initial=np.inf)):
        return np.empty((3, 0))
    unknown = np.isnan(frame.depth_m)
    h, w = unknown.shape
    pooled = np.logical_or.reduceat(
        np.logical_or.reduceat(unknown, np.arange(0, h, stride), axis=0), np.arange(0, w, stride), axis=1
    )
    rays = unit_rays(frame.depth_intrinsics)[::stride, ::stride][pooled]
    return frame.tf_camera_to_world[:3, :3] @ rays.T
