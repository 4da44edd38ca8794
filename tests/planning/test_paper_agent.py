"""The `aerobelief-paper` agent: the method as the paper specifies it, without this implementation's
additions (metric stop verification, evidence pursuit, look-alike places, strict per-view
verification), each of which a `paper+...` agent switches back on alone."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from test_agent_lookalike import CLAIM_1_OF_3, claim_one_place
from test_backbone_stop import POSE, STOP, _claim, _truck_scene
from test_backbone_support import BIG_TARGET, make_backbone, make_ctx

from companion.cli import main
from companion.config import ABLATIONS, ADDITIONS, PAPER, AblationConfig, load_mission
from companion.planning.context import GatingState, Hotspot
from companion.planning.planner import PlannerConfig, StructuredPlanner
from companion.types import Action, ActionSteps, MatchType
from sim.bench.checks import agent_names

PAPER_AGENTS = ["aerobelief-paper", *(f"paper+{a.replace('_', '-')}" for a in ADDITIONS)]


def test_the_paper_agents_are_known_and_switch_one_addition_each() -> None:
    assert set(PAPER_AGENTS) <= set(agent_names())
    assert ABLATIONS["aerobelief-paper"] == PAPER
    full = AblationConfig().model_dump()
    assert all(full[a] for a in ADDITIONS)  # the defaults keep every other agent as it was
    for addition in ADDITIONS:
        on = ABLATIONS[f"paper+{addition.replace('_', '-')}"].model_dump()
        assert {k for k, v in on.items() if v != PAPER.model_dump()[k]} == {addition}


def test_the_paper_stops_on_a_stop_ready_claim_the_metric_check_refuses() -> None:
    # A stop-ready claim on a big target 35 m away: out of the 16 m range the full method accepts.
    views, uv = _truck_scene(35.0)
    ctx = make_ctx(POSE, 6.0, target=BIG_TARGET, observations=[_claim(uv)])
    full = make_backbone(BIG_TARGET).filter(STOP, ctx, views)
    assert full.action is Action.FORWARD and full.stop_check is not None and not full.stop_check.passed
    paper = make_backbone(BIG_TARGET, stop_verification=False).filter(STOP, ctx, views)
    assert paper.action is Action.STOP and paper.stop_check is not None
    assert paper.stop_check.passed and paper.stop_check.source == "vlm"


def test_the_paper_stop_still_needs_a_stop_ready_target_claim() -> None:
    views, uv = _truck_scene(8.0)
    not_ready = replace(_claim(uv), stop_ready=False)
    ctx = make_ctx(POSE, 6.0, target=BIG_TARGET, observations=[not_ready])
    decision = make_backbone(BIG_TARGET, stop_verification=False).filter(STOP, ctx, views)
    assert decision.action is not Action.STOP and decision.reason.startswith("stop rejected")


@pytest.mark.parametrize(("variant", "places"), [("aerobelief-paper", 0), ("paper+lookalikes", 1)])
def test_the_paper_marks_no_look_alike_places(variant: str, places: int) -> None:
    agent, planner = claim_one_place(variant)
    assert len(agent.backbone.lookalike_places()) == places
    assert len(planner.contexts[-1].lookalike_places) == places


@pytest.mark.parametrize("match", [MatchType.EXACT, MatchType.STRONG_SEMANTIC])
def test_per_view_verification_is_the_papers(match: MatchType) -> None:
    # Two of three cues: the paper's shares (0.6 exact, 0.3 strong) keep the claim, the strict refuse it.
    claim = replace(CLAIM_1_OF_3, match=match, verification_cues_met=("rotating drum", "white cab"))
    for variant, kept in [
        ("aerobelief-paper", match),
        ("paper+strict-verification", MatchType.WEAK_CONTEXTUAL),
        ("aerobelief", MatchType.WEAK_CONTEXTUAL),
    ]:
        _, planner = claim_one_place(variant, claim=claim)
        assert planner.contexts[-1].observations[0].match is kept, variant


def test_the_papers_planner_heads_to_evidence_and_does_not_pursue_a_reached_hotspot() -> None:
    steps = ActionSteps()
    reached = Hotspot(0, 0.0, 3.0, 0.9, 3.0, 0.0, evidence=0.8)
    far = Hotspot(1, 45.0, 42.0, 0.7, 30.0, 30.0, evidence=0.6)
    ctx = replace(
        make_ctx(POSE, 20.0, hotspots=[reached, far]),
        gating=GatingState.SUFFICIENT,
        feasible_actions=tuple(a for a in Action if a is not Action.STOP),
    )
    pursuit = StructuredPlanner(PlannerConfig(), steps).decide(ctx)
    assert pursuit.action is Action.DESCEND  # reached, above stop height: descend there
    paper = StructuredPlanner(PlannerConfig(), steps, evidence_pursuit=False).decide(ctx)
    assert paper.action is Action.ROTATE_RIGHT and "evidence hotspot" in paper.reason  # on to the far one
    # With look-alike places (paper+lookalikes) a hotspot at one is not headed to.
    lookalike = replace(ctx, lookalike_places=((30.0, 30.0),))
    told = StructuredPlanner(PlannerConfig(), steps, evidence_pursuit=False).decide(lookalike)
    assert "evidence hotspot" not in told.reason


def test_demo_runs_the_paper_agent(tmp_path: Path) -> None:
    assert main(["demo", "--agent", "aerobelief-paper", "--out", str(tmp_path / "demo")]) == 0


def test_a_mission_flies_the_paper_agent_by_variant(tmp_path: Path) -> None:
    from sim.sitl import mission_agent

    path = tmp_path / "paper.yaml"
    path.write_text("method:\n  variant: aerobelief-paper\n", encoding="utf-8")
    mission = load_mission(path)
    assert mission.method.ablation == PAPER
    assert mission_agent(mission).name == "aerobelief-paper"
