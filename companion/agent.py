"""The AeroBelief decision step: qualification (C2) -> belief (C1) -> coverage and guidance (C3) ->
planner -> execution backbone. Pure computation: no I/O, no simulator, no network.

Every way of running the stack (bench, SITL, real flight) calls ``Agent.step`` once per action with
the views and the per-view observations the perception backend returned.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

from companion.belief.belief_map import BeliefMap
from companion.config import MethodConfig
from companion.coverage.guidance import RegionalGuidanceModule
from companion.coverage.quadtree import CoverageQuadtree
from companion.perception.qualification import qualify, scene_supportiveness
from companion.planning.backbone import ExecutionBackbone, ExecutionDecision
from companion.planning.context import (
    CoverageStats,
    GatingState,
    Hotspot,
    PlannerContext,
    PlannerDecision,
    RegionalGuidance,
)
from companion.planning.planner import Planner, StructuredPlanner
from companion.safety.geofence import Geofence
from companion.types import Action, ActionSteps, Pose, TargetCue, TargetSpec, ViewObservation, ViewSet

HISTORY_LENGTH = 12
"""Pose/action history handed to the planner (the paper's 'recent pose-action history')."""


@dataclass(frozen=True, slots=True)
class StepInput:
    step: int
    pose: Pose
    altitude_agl_m: float
    views: ViewSet
    observations: Mapping[str, ViewObservation]


@dataclass(frozen=True, slots=True)
class Decision:
    """One decision with everything the episode record keeps about it."""

    action: Action
    reason: str
    proposal: PlannerDecision
    execution: ExecutionDecision | None
    observations: tuple[ViewObservation, ...]
    hotspots: tuple[Hotspot, ...] = ()
    guidance: RegionalGuidance | None = None
    gating: GatingState = GatingState.MISSING
    coverage_fraction: float = 0.0
    timings_ms: dict[str, float] = field(default_factory=dict)


class Agent(Protocol):
    """What the mission supervisor drives; AeroBelief, its ablations and the baselines implement it."""

    name: str

    @property
    def wants_cue(self) -> bool: ...

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None: ...

    def step(self, inp: StepInput) -> Decision: ...


def structured_planner(config: MethodConfig, steps: ActionSteps) -> StructuredPlanner:
    """The structured planner of a method configuration (its ablation decides evidence pursuit)."""
    return StructuredPlanner(config.planner, steps, evidence_pursuit=config.ablation.evidence_pursuit)


class AeroBeliefAgent:
    """The full method; each `tab:ablation` variant is this class with switches in ``config.ablation``."""

    def __init__(
        self,
        config: MethodConfig,
        steps: ActionSteps,
        max_actions: int,
        name: str = "aerobelief",
        planner_factory: Callable[[], Planner] | None = None,
    ) -> None:
        self.name = name
        self.config = config
        self.steps = steps
        self.max_actions = max_actions
        self._planner_factory = planner_factory or (lambda: structured_planner(config, steps))
        # Qualification reads its shares from its config: the paper's are swapped in once, here.
        self._qualification = (
            config.qualification
            if config.ablation.strict_verification
            else config.qualification.with_paper_verification()
        )
        self.planner: Planner = self._planner_factory()
        self._pose_history: list[Pose] = []
        self._action_history: list[Action] = []
        self._cue: TargetCue | None = None
        self._coverage_prev = 0.0
        self._steps_since_gain = 0

    @property
    def wants_cue(self) -> bool:
        return self.config.ablation.object_reasoning

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None:
        cfg = self.config
        half = cfg.search_half_extent_m
        self.target = target
        self._cue = cue if cfg.ablation.object_reasoning else None
        self.planner = self._planner_factory()
        self.fence = Geofence.box(
            start_pose.north_m,
            start_pose.east_m,
            half,
            cfg.execution.min_altitude_agl_m,
            cfg.execution.max_altitude_agl_m,
        )
        self.belief = BeliefMap(
            cfg.belief, cfg.bands, cfg.ablation, start_pose.north_m, start_pose.east_m, half
        )
        footprint = cfg.coverage.quadtree.footprint.for_target(cfg.execution.footprint_m2(target))
        tree_config = cfg.coverage.quadtree.model_copy(update={"footprint": footprint})
        self.coverage = CoverageQuadtree(tree_config, start_pose.north_m, start_pose.east_m, half)
        self.guidance = RegionalGuidanceModule(cfg.coverage, self.steps, cfg.ablation.commitment)
        self.backbone = ExecutionBackbone(
            cfg.execution,
            self.steps,
            self.fence,
            target,
            self._cue,
            stop_verification=cfg.ablation.stop_verification,
            lookalikes=cfg.ablation.lookalikes,
        )
        self._pose_history = []
        self._action_history = []
        self._coverage_prev = 0.0
        self._steps_since_gain = 0

    def _qualify(
        self, observations: Mapping[str, ViewObservation]
    ) -> tuple[dict[str, ViewObservation], dict[str, float]]:
        abl = self.config.ablation
        qualified: dict[str, ViewObservation] = {}
        eta: dict[str, float] = {}
        for view, obs in observations.items():
            if abl.object_reasoning:
                eta[view] = scene_supportiveness(obs, self._cue, self._qualification)
                qualified[view] = (
                    qualify(obs, self._cue, self._qualification, eta[view]) if abl.qualification else obs
                )
            else:
                eta[view] = 0.0
                qualified[view] = obs
        return qualified, eta

    def step(self, inp: StepInput) -> Decision:
        abl = self.config.ablation
        t0 = time.perf_counter()
        qualified, eta = self._qualify(inp.observations)
        t1 = time.perf_counter()
        hotspots: tuple[Hotspot, ...] = ()
        if abl.dual_layer:
            self.belief.update(inp.views, qualified, eta)
            self.belief.mark_visited(inp.pose)
            hotspots = self.belief.hotspots(inp.pose)
        t2 = time.perf_counter()
        self.coverage.update(inp.views)
        covered = self.coverage.covered_fraction()
        gain_m2 = max(covered - self._coverage_prev, 0.0) * (2.0 * self.config.search_half_extent_m) ** 2
        self._steps_since_gain = 0 if gain_m2 > 1.0 else self._steps_since_gain + 1
        self._coverage_prev = covered
        feasibility = self.backbone.feasibility(inp.pose, inp.altitude_agl_m, inp.views)
        blocked = frozenset(a for a, why in feasibility.items() if why is not None)
        guidance = None
        if abl.regional_guidance:
            guidance = self.guidance.step(inp.pose, self.coverage, self.fence, blocked)
        t3 = time.perf_counter()
        ctx = PlannerContext(
            target=self.target,
            step=inp.step,
            max_steps=self.max_actions,
            pose=inp.pose,
            altitude_agl_m=inp.altitude_agl_m,
            pose_history=tuple(self._pose_history[-HISTORY_LENGTH:]),
            action_history=tuple(self._action_history[-HISTORY_LENGTH:]),
            observations=tuple(qualified.values()),
            hotspots=hotspots,
            gating=self.belief.gating if abl.dual_layer else GatingState.MISSING,
            guidance=guidance,
            coverage=CoverageStats(covered, gain_m2, self._steps_since_gain),
            feasible_actions=tuple(a for a in Action if a not in blocked),
            # Judging places by how often their claims meet the cue is qualification over time.
            lookalike_places=(
                self.backbone.lookalike_places() if abl.qualification and abl.lookalikes and self._cue else ()
            ),
        )
        set_maps = getattr(self.planner, "set_maps", None)
        if set_maps is not None and abl.dual_layer:
            from companion.planning.mllm_planner import planner_maps

            set_maps(planner_maps(self.belief, self.coverage))
        proposal = self.planner.decide(ctx)
        t4 = time.perf_counter()
        execution = self.backbone.filter(proposal, ctx, inp.views)
        t5 = time.perf_counter()
        self._pose_history.append(inp.pose)
        self._action_history.append(execution.action)
        return Decision(
            action=execution.action,
            reason=execution.reason,
            proposal=proposal,
            execution=execution,
            observations=ctx.observations,
            hotspots=hotspots,
            guidance=guidance,
            gating=ctx.gating,
            coverage_fraction=covered,
            timings_ms={
                "qualification": (t1 - t0) * 1e3,
                "belief": (t2 - t1) * 1e3,
                "coverage_guidance": (t3 - t2) * 1e3,
                "planner": (t4 - t3) * 1e3,
                "backbone": (t5 - t4) * 1e3,
            },
        )
