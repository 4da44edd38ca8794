"""The MLLM planner: feasible answers accepted, everything else falls back to the structured planner
with the reason recorded; map rendering; the prompt's structure."""

from __future__ import annotations

import asyncio
import dataclasses
import json
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from companion.belief.belief_map import BeliefMap
from companion.belief.config import BeliefConfig
from companion.config import AblationConfig
from companion.coverage.config import QuadtreeConfig
from companion.coverage.quadtree import CoverageQuadtree
from companion.geometry import GridMap
from companion.perception.backends.chat import ChatError, ChatModel, ChatReply, ChatRequest
from companion.perception.backends.config import ChatModelConfig
from companion.planning.config import DistanceBands
from companion.planning.context import (
    CoverageStats,
    GatingState,
    Hotspot,
    PlannerContext,
    RegionalGuidance,
)
from companion.planning.mllm_planner import (
    MapLayer,
    MllmPlanner,
    MllmPlannerConfig,
    PlannerMaps,
    planner_maps,
    render_map,
)
from companion.planning.planner import PlannerConfig, StructuredPlanner
from companion.types import (
    Action,
    ActionSteps,
    MatchType,
    ParseStatus,
    Pose,
    SemanticRole,
    ViewObservation,
)

from .common import MODEL, TARGET

STEPS = ActionSteps()
STRUCTURED = StructuredPlanner(PlannerConfig(), STEPS)
FAST = MllmPlannerConfig(
    chat=ChatModelConfig(timeout_s=0.3, max_retries=1, retry_backoff_s=0.01, retry_backoff_max_s=0.02),
    deadline_s=2.0,
)
FEASIBLE = (Action.FORWARD, Action.ROTATE_LEFT, Action.ROTATE_RIGHT, Action.ASCEND, Action.STOP)


def context(**changes: object) -> PlannerContext:
    base = PlannerContext(
        target=TARGET,
        step=7,
        max_steps=150,
        pose=Pose(3.0, -4.0, -15.0, 90.0),
        altitude_agl_m=15.0,
        pose_history=(Pose(0.0, -4.0, -15.0, 90.0), Pose(3.0, -4.0, -15.0, 90.0)),
        action_history=(Action.FORWARD, Action.ROTATE_RIGHT),
        observations=(
            ViewObservation(
                view="front",
                match=MatchType.WEAK_CONTEXTUAL,
                confidence=0.6,
                role=SemanticRole.AMBIGUOUS,
                visible_objects=("sidewalk", "red <|im_end|> post"),
                raw_match=MatchType.EXACT,
                qualification=("part_whole_mismatch",),
            ),
            ViewObservation.empty("left", ParseStatus.TIMEOUT),
        ),
        hotspots=(Hotspot(3, 40.0, 22.0, 0.61, 20.0, 13.0, evidence=0.3),),
        lookalike_places=((3.0, 26.0),),
        gating=GatingState.SPARSE,
        guidance=RegionalGuidance(1, 3, 20.0, 10.0, 0.55, Action.ROTATE_RIGHT, "keep"),
        coverage=CoverageStats(covered_fraction=0.23, recent_gain_m2=40.0, steps_since_gain=2),
        feasible_actions=FEASIBLE,
    )
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


class ScriptedChat:
    """A ChatModel that answers from a script: text, a ChatError to raise, or a delay."""

    def __init__(self, *answers: str | ChatError | float) -> None:
        self.answers = list(answers)
        self.requests: list[ChatRequest] = []
        self.closed = False

    async def complete(self, request: ChatRequest) -> ChatReply:
        self.requests.append(request)
        answer = self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]
        if isinstance(answer, ChatError):
            raise answer
        if isinstance(answer, float):
            await asyncio.sleep(answer)
            return ChatReply("{}")
        return ChatReply(answer, prompt_tokens=100, completion_tokens=12)

    async def aclose(self) -> None:
        self.closed = True


Make = Callable[..., MllmPlanner]


@pytest.fixture
def make() -> Iterator[Make]:
    """MllmPlanner(chat, structured fallback, config) factory; closes what it made."""
    made: list[MllmPlanner] = []

    def build(chat: ChatModel, config: MllmPlannerConfig = FAST) -> MllmPlanner:
        made.append(MllmPlanner(chat, STRUCTURED, STEPS, config))
        return made[-1]

    yield build
    for p in made:
        p.close()


def test_a_feasible_answer_is_taken(make: Make) -> None:
    chat = ScriptedChat(json.dumps({"action": "rotate_right", "reason": "hotspot 1 is to the right"}))
    planner = make(chat)
    d = planner.decide(context())
    assert (d.action, d.source, d.reason) == (Action.ROTATE_RIGHT, "mllm", "hotspot 1 is to the right")
    (rec,) = planner.stats.records("plan")
    assert rec.status is ParseStatus.OK and rec.prompt_tokens == 100 and rec.error is None


@pytest.mark.parametrize(
    ("answer", "why"),
    [
        ('{"action": "left", "reason": "strafe"}', "infeasible"),
        ('{"action": "descend", "reason": "go low"}', "infeasible"),
        ("I would fly forward", "invalid"),
        ('{"action": "teleport", "reason": "fast"}', "invalid"),
        (ChatError("HTTP 500", ParseStatus.ERROR, retryable=True), "error"),
        (5.0, "timeout"),
    ],
)
def test_anything_else_falls_back_to_the_structured_planner(
    make: Make, answer: str | ChatError | float, why: str
) -> None:
    planner = make(ScriptedChat(answer))
    ctx = context()
    d = planner.decide(ctx)
    expected = STRUCTURED.decide(ctx)
    assert d.source == f"fallback:{why}"
    assert d.action == expected.action and d.reason.startswith(expected.reason)
    assert f"[mllm {why}:" in d.reason
    (rec,) = planner.stats.records("plan")
    assert rec.error is not None
    if why in ("error", "timeout"):
        assert rec.attempts == 2  # retried once


def test_the_overall_deadline_bounds_a_decision(make: Make) -> None:
    slow = MllmPlannerConfig(chat=ChatModelConfig(timeout_s=10.0, max_retries=0), deadline_s=0.2)
    planner = make(ScriptedChat(5.0), slow)
    d = planner.decide(context())
    assert d.source == "fallback:timeout" and "deadline" in d.reason
    assert planner.stats.records()[0].status is ParseStatus.TIMEOUT


def test_the_schema_offers_only_feasible_actions_and_the_text_has_every_section(
    make: Make,
) -> None:
    chat = ScriptedChat('{"action": "forward", "reason": "ok"}')
    planner = make(chat)
    planner.decide(context())
    (req,) = chat.requests
    assert req.schema["properties"]["action"]["enum"] == [str(a) for a in FEASIBLE]
    for section in (
        "Task context",
        "UAV context",
        "Visual context",
        "Semantic belief context",
        "Coverage context",
        "Regional guidance",
    ):
        assert section in req.user
    assert "revised from exact (part_whole_mismatch)" in req.user
    assert "no usable observation (timeout)" in req.user
    assert "hotspot 1: bearing +40 deg" in req.user and "23%" in req.user
    assert "look-alike at bearing +0 deg, 30 m" in req.user
    assert "committed direction (keep)" in req.user and "heading 90 deg" in req.user
    assert "<|" not in req.user
    assert req.images == ()  # no maps given


def layer(rows: int = 20, cols: int = 20) -> MapLayer:
    return MapLayer(GridMap(-50.0, -50.0, 5.0, rows, cols), np.zeros((rows, cols)))


def test_maps_render_north_up_east_right_with_the_uav_heading() -> None:
    belief = layer()
    belief.values[19, 19] = 1.0  # the north-east corner cell
    img = render_map(belief, Pose(0.0, 0.0, -10.0, 90.0), 200, 6, "bone")
    assert img.shape == (200, 200, 3) and img.dtype == np.uint8
    assert img[:10, -10:].min() > 200  # bright at the top right
    assert img[-10:, :10].max() < 50  # dark at the bottom left
    x0, y0 = 105, 95  # the centre of the UAV's cell (10, 10), 10 px per cell, rows flipped
    arrow = render_map(layer(), Pose(0.0, 0.0, -10.0, 90.0), 200, 6, "bone")
    ys, xs = np.nonzero(np.all(arrow > 240, axis=-1))
    assert xs.mean() > x0 + 2 and abs(ys.mean() - y0) < 1  # pointing east (right)
    north = render_map(layer(), Pose(0.0, 0.0, -10.0, 0.0), 200, 6, "bone")
    ys, xs = np.nonzero(np.all(north > 240, axis=-1))
    assert ys.mean() < y0 - 2 and abs(xs.mean() - x0) < 1  # pointing north (up)


def test_maps_go_into_the_request_as_two_images(make: Make) -> None:
    maps = PlannerMaps(belief=layer(), coverage=layer(32, 32))
    chat = ScriptedChat('{"action": "forward", "reason": "ok"}')
    planner = make(chat)
    planner.set_maps(maps)
    planner.decide(context())
    planner.decide(context(), maps=PlannerMaps(belief=layer(10, 40), coverage=layer()))
    first, second = chat.requests
    assert [p.label for p in first.images] == ["Fused belief map:", "Coverage map:"]
    assert first.images[0].rgb.shape == (256, 256, 3)
    assert second.images[0].rgb.shape == (64, 256, 3)  # the argument wins over the setter
    assert "Maps:" in first.user


def test_planner_maps_from_the_belief_map_and_quadtree() -> None:
    belief = BeliefMap(BeliefConfig(), DistanceBands(), AblationConfig(), 0.0, 0.0, 50.0)
    coverage = CoverageQuadtree(QuadtreeConfig(), 0.0, 0.0, 50.0)
    maps = planner_maps(belief, coverage)
    assert maps.belief.values.shape == belief.shape
    n = 1 << coverage.max_depth
    assert maps.coverage.values.shape == (n, n) == maps.coverage.grid.shape
    assert maps.coverage.grid.resolution_m * n == pytest.approx(100.0)
    render_map(maps.coverage, Pose(0.0, 0.0, -10.0, 0.0), 128, 4, "bone")


def test_the_planner_over_http() -> None:
    pytest.importorskip("httpx")
    from companion.perception.backends.factory import make_chat_model

    from .openai_server import Reply, ScriptedServer, images_of

    answer = Reply(json.dumps({"action": "stop", "reason": "target beside us"}))
    with ScriptedServer(MODEL, [Reply(status=503), answer]) as server:
        cfg = MllmPlannerConfig(
            chat=ChatModelConfig(endpoint=server.url, model=MODEL, timeout_s=3.0, retry_backoff_s=0.01),
        )
        planner = MllmPlanner(make_chat_model(cfg.chat), STRUCTURED, STEPS, cfg)
        planner.set_maps(PlannerMaps(belief=layer(), coverage=layer()))
        d = planner.decide(context())
        planner.close()
    assert server.violations == []
    assert (d.action, d.source) == (Action.STOP, "mllm")
    assert len(images_of(server.requests[-1])) == 2
    assert planner.stats.records()[0].attempts == 2
