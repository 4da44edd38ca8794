"""Baseline agents behind the same `Agent` interface as AeroBelief.

* ``random``: UAV-ON's rule: uniform over the motion actions; ``stop`` allowed from step 10 on.
* ``clip-h``: UAV-ON's CLIP heuristic: moves toward the view whose image-text similarity is highest
  and stops when it passes a threshold; no depth check.
* ``frontier``: nearest-frontier exploration on the coverage quadtree through the shared execution
  backbone's feasibility checks; stops on the first exact match.
* ``vlfm``: after VLFM, one semantic value map filled by confidence-weighted averaging of the per-view
  similarity, frontier selection by value; stops on an exact or strong match seen near.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable

import numpy as np
from pydantic import Field

from companion.agent import Agent, Decision, StepInput
from companion.config import MissionConfig
from companion.configbase import StrictModel
from companion.coverage.quadtree import CoverageQuadtree
from companion.geometry import GridMap, depth_to_world_points
from companion.planning.backbone import ExecutionBackbone
from companion.planning.context import CoverageStats, GatingState, PlannerContext, PlannerDecision
from companion.safety.geofence import Geofence
from companion.types import (
    MOTION_ACTIONS,
    Action,
    DistanceBand,
    MatchType,
    Pose,
    TargetCue,
    TargetSpec,
    ViewObservation,
)


class BaselineConfig(StrictModel):
    random_min_stop_step: int = Field(10, ge=0)
    """UAV-ON Random: stop may be chosen only from this step on."""
    clip_h_stop_similarity: float = Field(0.8, ge=0, le=1)
    """UAV-ON CLIP-H: stop when the best view's similarity reaches this."""
    frontier_min_unknown: float = Field(0.5, ge=0, le=1)
    """A point below this coverage is unexplored; frontier = unexplored next to explored space."""
    frontier_sample_m: float = Field(2.0, gt=0)
    """Spacing of the frontier search grid over the search box."""
    frontier_min_distance_m: float = Field(6.0, ge=0)
    """Frontiers closer than this are ignored (already being observed)."""
    vlfm_cell_m: float = Field(2.0, gt=0)
    """Cell size of the VLFM value map."""
    vlfm_half_fov_deg: float = Field(45.0, gt=0)
    """VLFM's confidence c = cos^2(theta / half_fov * pi/2) of a cell at angle theta off the optical axis."""
    vlfm_max_range_m: float = Field(60.0, gt=0)
    """Cells farther than this from the camera are not written."""


def _seed_of(target: TargetSpec, pose: Pose) -> int:
    return zlib.crc32(f"{target.name}|{pose.north_m:.3f}|{pose.east_m:.3f}|{pose.yaw_deg:.3f}".encode())


def _decision(
    action: Action, reason: str, source: str, obs: tuple[ViewObservation, ...] = (), coverage: float = 0.0
) -> Decision:
    return Decision(
        action=action,
        reason=reason,
        proposal=PlannerDecision(action, reason, source),
        execution=None,
        observations=obs,
        coverage_fraction=coverage,
    )


class RandomAgent:
    def __init__(self, mission: MissionConfig, name: str = "random") -> None:
        self.name = name
        self.cfg = BaselineConfig.model_validate(mission.extra.get("baselines", {}))
        self.rng = np.random.default_rng(0)

    @property
    def wants_cue(self) -> bool:
        return False

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None:
        self.rng = np.random.default_rng(_seed_of(target, start_pose))

    def step(self, inp: StepInput) -> Decision:
        choices = list(MOTION_ACTIONS) + ([Action.STOP] if inp.step >= self.cfg.random_min_stop_step else [])
        action = choices[int(self.rng.integers(len(choices)))]
        return _decision(action, "uniform random", "random")


_CLIP_MOVE = {"front": Action.FORWARD, "left": Action.LEFT, "right": Action.RIGHT, "down": Action.DESCEND}


class ClipHeuristicAgent:
    def __init__(self, mission: MissionConfig, name: str = "clip-h") -> None:
        self.name = name
        self.cfg = BaselineConfig.model_validate(mission.extra.get("baselines", {}))

    @property
    def wants_cue(self) -> bool:
        return False

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None:
        pass

    def step(self, inp: StepInput) -> Decision:
        scored = [(o.similarity if o.similarity is not None else 0.0, v) for v, o in inp.observations.items()]
        best, view = max(scored)
        obs = tuple(inp.observations.values())
        if best >= self.cfg.clip_h_stop_similarity:
            return _decision(
                Action.STOP, f"similarity {best:.2f} in {view} view passed the threshold", "clip-h", obs
            )
        return _decision(
            _CLIP_MOVE.get(view, Action.FORWARD), f"best similarity {best:.2f} in {view} view", "clip-h", obs
        )


class _SafeExplorer:
    """Shared part of the frontier and VLFM baselines: coverage, fence and the backbone's checks."""

    def __init__(self, mission: MissionConfig, name: str) -> None:
        self.name = name
        self.mission = mission
        self.cfg = BaselineConfig.model_validate(mission.extra.get("baselines", {}))
        self.steps = mission.actions.steps()

    @property
    def wants_cue(self) -> bool:
        return False

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None:
        m = self.mission.method
        half = m.search_half_extent_m
        self.target = target
        self.fence = Geofence.box(
            start_pose.north_m,
            start_pose.east_m,
            half,
            m.execution.min_altitude_agl_m,
            m.execution.max_altitude_agl_m,
        )
        self.coverage = CoverageQuadtree(m.coverage.quadtree, start_pose.north_m, start_pose.east_m, half)
        self.backbone = ExecutionBackbone(m.execution, self.steps, self.fence, target)
        self.grid = GridMap.around(start_pose.north_m, start_pose.east_m, half, self.cfg.frontier_sample_m)
        self._history: list[Pose] = []
        self._actions: list[Action] = []

    def _frontier_cells(self) -> tuple[np.ndarray, np.ndarray]:
        n, e = self.grid.cell_centers()
        cov = self.coverage.coverage_at(n, e).reshape(self.grid.shape)
        unknown = cov < self.cfg.frontier_min_unknown
        known = ~unknown
        near_known = np.zeros_like(known)
        near_known[1:, :] |= known[:-1, :]
        near_known[:-1, :] |= known[1:, :]
        near_known[:, 1:] |= known[:, :-1]
        near_known[:, :-1] |= known[:, 1:]
        mask = unknown & near_known
        return n[mask], e[mask]

    def _head_to(
        self, pose: Pose, north_m: float, east_m: float, feasible: set[Action]
    ) -> tuple[Action, str]:
        bearing = pose.bearing_to_deg(north_m, east_m)
        if abs(bearing) > self.steps.yaw_deg / 2.0:
            return (
                Action.ROTATE_RIGHT if bearing > 0 else Action.ROTATE_LEFT
            ), f"turn to goal at {bearing:+.0f} deg"
        if Action.FORWARD in feasible:
            return Action.FORWARD, "forward to goal"
        for a in (Action.ASCEND, Action.LEFT, Action.RIGHT):
            if a in feasible:
                return a, "forward blocked, sidestep"
        return Action.ROTATE_RIGHT, "boxed in, turn"

    def _finish(self, inp: StepInput, action: Action, reason: str, source: str, covered: float) -> Decision:
        ctx = PlannerContext(
            target=self.target,
            step=inp.step,
            max_steps=self.mission.actions.max_actions,
            pose=inp.pose,
            altitude_agl_m=inp.altitude_agl_m,
            pose_history=tuple(self._history[-12:]),
            action_history=tuple(self._actions[-12:]),
            observations=tuple(inp.observations.values()),
            hotspots=(),
            gating=GatingState.MISSING,
            guidance=None,
            coverage=CoverageStats(covered, 0.0, 0),
            feasible_actions=tuple(Action),
        )
        proposal = PlannerDecision(action, reason, source)
        # These baselines stop on their own rule: only the motion safety of the backbone applies.
        ex = None if action is Action.STOP else self.backbone.filter(proposal, ctx, inp.views)
        executed = action if ex is None else ex.action
        self._history.append(inp.pose)
        self._actions.append(executed)
        why = reason if ex is None else ex.reason
        return Decision(executed, why, proposal, ex, ctx.observations, coverage_fraction=covered)


class FrontierAgent(_SafeExplorer):
    def __init__(self, mission: MissionConfig, name: str = "frontier") -> None:
        super().__init__(mission, name)

    def step(self, inp: StepInput) -> Decision:
        self.coverage.update(inp.views)
        covered = self.coverage.covered_fraction()
        if any(o.match is MatchType.EXACT for o in inp.observations.values()):
            return self._finish(inp, Action.STOP, "exact match seen", "frontier", covered)
        feas = self.backbone.feasibility(inp.pose, inp.altitude_agl_m, inp.views)
        feasible = {a for a, why in feas.items() if why is None}
        fn, fe = self._frontier_cells()
        if fn.size:
            d = np.hypot(fn - inp.pose.north_m, fe - inp.pose.east_m)
            d = np.where(d < self.cfg.frontier_min_distance_m, np.inf, d)
            k = int(np.argmin(d))
            if math.isfinite(float(d[k])):
                action, why = self._head_to(inp.pose, float(fn[k]), float(fe[k]), feasible)
                return self._finish(inp, action, f"nearest frontier {d[k]:.0f} m: {why}", "frontier", covered)
        return self._finish(inp, Action.ROTATE_RIGHT, "no frontier left", "frontier", covered)


class VlfmAgent(_SafeExplorer):
    def __init__(self, mission: MissionConfig, name: str = "vlfm") -> None:
        super().__init__(mission, name)

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None:
        super().reset(target, start_pose, cue)
        half = self.mission.method.search_half_extent_m
        self.value_grid = GridMap.around(start_pose.north_m, start_pose.east_m, half, self.cfg.vlfm_cell_m)
        self.value = np.zeros(self.value_grid.shape)
        self.confidence = np.zeros(self.value_grid.shape)

    def _write(self, inp: StepInput) -> None:
        """VLFM's update: v <- (c v + c' s) / (c + c'), c <- (c^2 + c'^2) / (c + c') per visible cell."""
        for name, obs in inp.observations.items():
            if name == "down" or obs.similarity is None:
                continue
            frame = inp.views[name]
            pts, _ = depth_to_world_points(frame, stride=8, max_range_m=self.cfg.vlfm_max_range_m)
            cam = frame.tf_camera_to_world[:3, 3]
            axis = math.degrees(math.atan2(frame.tf_camera_to_world[1, 2], frame.tf_camera_to_world[0, 2]))
            n, e = pts[..., 0].ravel(), pts[..., 1].ravel()
            # Every cell along each ray up to its first surface is seen; sample the ray at cell spacing.
            frac = np.linspace(0.05, 1.0, 16)[:, None]
            rn = cam[0] + frac * (n - cam[0])
            re = cam[1] + frac * (e - cam[1])
            i, j = self.value_grid.world_to_cell(rn.ravel(), re.ravel())
            ok = self.value_grid.in_bounds(i, j)
            i, j = i[ok], j[ok]
            cells = np.unique(i * self.value_grid.cols + j)
            ci, cj = cells // self.value_grid.cols, cells % self.value_grid.cols
            cn, ce = self.value_grid.cell_to_world(ci, cj)
            ang = np.radians(_wrap_deg_array(np.degrees(np.arctan2(ce - cam[1], cn - cam[0])) - axis))
            half = math.radians(self.cfg.vlfm_half_fov_deg)
            c_new = np.cos(np.clip(ang / half, -1.0, 1.0) * (np.pi / 2.0)) ** 2
            c_old = self.confidence[ci, cj]
            v_old = self.value[ci, cj]
            tot = np.maximum(c_old + c_new, 1e-9)
            self.value[ci, cj] = (c_old * v_old + c_new * float(obs.similarity)) / tot
            self.confidence[ci, cj] = (c_old**2 + c_new**2) / tot

    def step(self, inp: StepInput) -> Decision:
        self.coverage.update(inp.views)
        covered = self.coverage.covered_fraction()
        self._write(inp)
        for o in inp.observations.values():
            if o.match in (MatchType.EXACT, MatchType.STRONG_SEMANTIC) and o.band is DistanceBand.NEAR:
                return self._finish(
                    inp, Action.STOP, f"{o.match.value} match near in {o.view} view", "vlfm", covered
                )
        feas = self.backbone.feasibility(inp.pose, inp.altitude_agl_m, inp.views)
        feasible = {a for a, why in feas.items() if why is None}
        target_obs = [o for o in inp.observations.values() if o.match.is_target_specific and o.view != "down"]
        if target_obs:
            o = max(target_obs, key=lambda x: x.confidence)
            turn = {"left": Action.ROTATE_LEFT, "right": Action.ROTATE_RIGHT}.get(o.view)
            if turn is not None:
                return self._finish(inp, turn, f"target claim in {o.view} view", "vlfm", covered)
            action = Action.FORWARD if Action.FORWARD in feasible else Action.DESCEND
            return self._finish(inp, action, "approach target claim ahead", "vlfm", covered)
        fn, fe = self._frontier_cells()
        if fn.size:
            d = np.hypot(fn - inp.pose.north_m, fe - inp.pose.east_m)
            i, j = self.value_grid.world_to_cell(fn, fe)
            ok = self.value_grid.in_bounds(i, j)
            val = np.where(
                ok,
                self.value[np.clip(i, 0, self.value_grid.rows - 1), np.clip(j, 0, self.value_grid.cols - 1)],
                0.0,
            )
            val = np.where(d < self.cfg.frontier_min_distance_m, -np.inf, val)
            k = int(np.argmax(val))
            if math.isfinite(float(val[k])):
                action, why = self._head_to(inp.pose, float(fn[k]), float(fe[k]), feasible)
                return self._finish(
                    inp, action, f"best-value frontier ({val[k]:.2f}): {why}", "vlfm", covered
                )
        return self._finish(inp, Action.ROTATE_RIGHT, "no frontier left", "vlfm", covered)


def _wrap_deg_array(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


BASELINES: dict[str, Callable[[MissionConfig, str], Agent]] = {
    "random": RandomAgent,
    "clip-h": ClipHeuristicAgent,
    "frontier": FrontierAgent,
    "vlfm": VlfmAgent,
}
