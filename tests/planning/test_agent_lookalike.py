"""The agent on one place claimed again and again without the cue's verification cues: the backbone
judges it a look-alike, and with qualification on the planner is told so (qualification over time)."""

from __future__ import annotations

from dataclasses import replace

import pytest
from test_backbone_stop import POSE, _truck_scene

from companion.agent import AeroBeliefAgent, StepInput
from companion.config import ABLATIONS, MethodConfig
from companion.planning.context import PlannerContext, PlannerDecision
from companion.planning.planner import StructuredPlanner
from companion.types import (
    ActionSteps,
    MatchType,
    SemanticRole,
    SizeClass,
    TargetCue,
    TargetSpec,
    ViewObservation,
)

TRUCK = TargetSpec("cement truck", SizeClass.BIG, "a white cement truck", footprint_m2=34.5)
CUE = TargetCue("cement truck", verification_cues=("rotating drum", "white cab", "chute"))


class Recording(StructuredPlanner):
    def __init__(self, method: MethodConfig) -> None:
        super().__init__(method.planner, ActionSteps())
        self.contexts: list[PlannerContext] = []

    def decide(self, ctx: PlannerContext) -> PlannerDecision:
        self.contexts.append(ctx)
        return super().decide(ctx)


CLAIM_1_OF_3 = ViewObservation(
    view="front",
    match=MatchType.STRONG_SEMANTIC,
    confidence=0.8,
    role=SemanticRole.CANONICAL_TARGET,
    verification_cues_met=("rotating drum",),
)
"""A strong-semantic claim meeting one of the cue's three verification cues (image point set per run)."""


def claim_one_place(
    variant: str, cue: TargetCue | None = CUE, claim: ViewObservation = CLAIM_1_OF_3
) -> tuple[AeroBeliefAgent, Recording]:
    """The ``variant`` agent after ``claim`` at one place 12 m ahead, step after step."""
    method = MethodConfig(ablation=ABLATIONS[variant])
    planner = Recording(method)
    agent = AeroBeliefAgent(method, ActionSteps(), max_actions=150, planner_factory=lambda: planner)
    agent.reset(TRUCK, POSE, cue)
    views, uv = _truck_scene(12.0)
    at = replace(claim, target_point_uv=uv)
    for step in range(method.execution.lookalike_min_claims + 1):
        agent.step(StepInput(step, POSE, 6.0, views, {"front": at}))
    return agent, planner


def places_told(variant: str, cue: TargetCue | None = CUE) -> tuple[tuple[float, float], ...]:
    agent, planner = claim_one_place(variant, cue)
    assert len(agent.backbone.lookalike_places()) == (1 if cue is not None else 0)
    return planner.contexts[-1].lookalike_places


def test_with_qualification_the_planner_hears_of_the_look_alike() -> None:
    (place,) = places_told("aerobelief")
    assert place[0] == pytest.approx(12.0, abs=1.0) and place[1] == pytest.approx(0.0, abs=1.0)


@pytest.mark.parametrize("variant", ["no-qualification", "no-object-reasoning"])
def test_without_qualification_or_a_cue_it_does_not(variant: str) -> None:
    cue = None if variant == "no-object-reasoning" else CUE
    assert places_told(variant, cue) == ()
