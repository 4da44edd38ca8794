"""A multimodal-LLM planner behind the ``Planner`` protocol (`fig:planner_interface`).

Input: the rendered fused-belief and quadtree-coverage maps as images, and the task, UAV, visual,
semantic-belief, coverage and regional-guidance context as organised text (the target cue is not
inserted; it acts through the qualified observations). Output: one action of
``ctx.feasible_actions`` as ``{"action": ..., "reason": ...}``.

``decide`` is synchronous (the mission supervisor calls the decision step in a worker thread): the
model call runs on a private event loop thread, bounded by ``deadline_s`` overall and by the chat
model's per-attempt timeout and retries. On a timeout, an error, an unreadable or an infeasible
answer the structured planner decides instead and the decision says so: ``source = "mllm"`` or
``"fallback:<why>"``.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import math
import threading
from collections.abc import Coroutine, Sequence
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

import cv2
import numpy as np
import numpy.typing as npt
from pydantic import Field

from companion.configbase import StrictModel
from companion.geometry import GridMap
from companion.perception.backends.chat import (
    ChatModel,
    ChatRequest,
    ImagePart,
    Outcome,
    RgbImage,
    complete_with_retries,
    fit_image,
)
from companion.perception.backends.config import ChatModelConfig, ParsingConfig
from companion.perception.backends.parsing import parse_action
from companion.perception.backends.prompts import SIZE_CLASS_TEXT, sanitize_text
from companion.perception.backends.schemas import PLAN_SCHEMA_NAME, plan_schema
from companion.perception.backends.stats import CallRecord, CallStats
from companion.planning.context import Hotspot, PlannerContext, PlannerDecision
from companion.planning.planner import Planner
from companion.types import ActionSteps, ParseStatus, Pose, ViewObservation

T = TypeVar("T")

COLORMAPS: dict[str, int] = {
    "inferno": cv2.COLORMAP_INFERNO,
    "viridis": cv2.COLORMAP_VIRIDIS,
    "bone": cv2.COLORMAP_BONE,
    "jet": cv2.COLORMAP_JET,
}
Colormap = Literal["inferno", "viridis", "bone", "jet"]
WHITE_BGR = (255, 255, 255)
GREY_BGR = (160, 160, 160)
CYAN_BGR = (255, 255, 0)


class MllmPlannerConfig(StrictModel):
    """The MLLM planner: model connection, time budget, what the prompt shows."""

    chat: ChatModelConfig = ChatModelConfig(
        timeout_s=2.0, max_retries=1, retry_backoff_s=0.1, retry_backoff_max_s=0.5, image_max_side_px=256
    )
    deadline_s: float = Field(4.0, gt=0)
    """Bound on one decision, retries included; keep below the mission's planner_timeout_s (5 s)."""
    max_tokens: int = Field(160, ge=8)
    """Completion budget of the action answer."""
    map_size_px: int = Field(256, ge=32)
    """Longer side of each rendered map image."""
    map_marker_px: int = Field(7, ge=2)
    """Size of the UAV marker and of the hotspot circles on the maps (text is this tall)."""
    belief_colormap: Colormap = "inferno"
    coverage_colormap: Colormap = "bone"
    max_hotspots: int = Field(5, ge=0)
    """Top-K belief hotspots listed (and drawn)."""
    history_steps: int = Field(8, ge=0)
    """Recent actions and positions listed."""
    max_objects_per_view: int = Field(6, ge=0)
    """Visible objects listed per view summary."""
    max_text_chars: int = Field(200, ge=16)
    """Target name and description are sanitised and cut to this."""
    max_reason_chars: int = Field(240, ge=16)
    """The model's reason is cut to this in the decision."""
    parsing: ParsingConfig = ParsingConfig()


# --------------------------------------------------------------------------------------------------
# Map inputs
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class MapLayer:
    """One map raster with its grid: ``values[i, j]`` in [0, 1] for cell (i, j) (rows north)."""

    grid: GridMap
    values: npt.NDArray[np.floating[Any]]


@dataclass(frozen=True, slots=True)
class PlannerMaps:
    """The two map inputs of `fig:planner_interface`."""

    belief: MapLayer
    coverage: MapLayer


def planner_maps(belief: Any, coverage: Any) -> PlannerMaps:
    """Map inputs from a ``BeliefMap`` (a GridMap with ``fused``) and a ``CoverageQuadtree``
    (coverage of its finest level)."""
    n = 1 << coverage.max_depth
    cov_grid = GridMap(coverage.north_min, coverage.east_min, coverage.min_leaf_m, n, n)
    return PlannerMaps(
        belief=MapLayer(belief, belief.fused),
        coverage=MapLayer(cov_grid, coverage.node_summary(coverage.max_depth)[0]),
    )


def render_map(
    layer: MapLayer,
    pose: Pose,
    size_px: int,
    marker_px: int,
    colormap: Colormap,
    hotspots: Sequence[Hotspot] = (),
    trail: Sequence[Pose] = (),
) -> RgbImage:
    """A map raster as an RGB image, north up and east right: the values through ``colormap``, the
    recent trail (grey), numbered hotspots (cyan) and the UAV as a white arrow along its heading."""
    grid = layer.grid
    values = np.clip(np.nan_to_num(np.asarray(layer.values, dtype=np.float64), nan=0.0), 0.0, 1.0)
    raster = np.round(values[::-1] * 255.0).astype(np.uint8)  # row 0 of the image = northmost row
    scale = size_px / max(grid.rows, grid.cols)
    size = (max(1, round(grid.cols * scale)), max(1, round(grid.rows * scale)))
    img = cv2.resize(cv2.applyColorMap(raster, COLORMAPS[colormap]), size, interpolation=cv2.INTER_NEAREST)

    def pixel(north_m: float, east_m: float) -> tuple[int, int]:
        i, j = grid.world_to_cell(north_m, east_m)
        return round((float(j) + 0.5) * scale), round((grid.rows - float(i) - 0.5) * scale)

    if len(trail) > 1:
        pts = np.array([pixel(p.north_m, p.east_m) for p in trail], dtype=np.int32)
        cv2.polylines(img, [pts], isClosed=False, color=GREY_BGR, thickness=1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    font_scale = cv2.getFontScaleFromHeight(font, marker_px)
    for rank, h in enumerate(hotspots, start=1):
        centre = pixel(h.north_m, h.east_m)
        cv2.circle(img, centre, marker_px, CYAN_BGR, thickness=1)
        cv2.putText(img, str(rank), centre, font, font_scale, CYAN_BGR, 1, cv2.LINE_AA)
    x, y = pixel(pose.north_m, pose.east_m)
    yaw = math.radians(pose.yaw_deg)  # 0 = north = up, 90 = east = right
    tip = (round(x + 2 * marker_px * math.sin(yaw)), round(y - 2 * marker_px * math.cos(yaw)))
    cv2.arrowedLine(img, (x, y), tip, WHITE_BGR, thickness=2)
    cv2.circle(img, (x, y), max(1, marker_px // 2), WHITE_BGR, thickness=-1)
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), dtype=np.uint8)


# --------------------------------------------------------------------------------------------------
# The prompt
# --------------------------------------------------------------------------------------------------

PLANNER_SYSTEM = (
    "You are the high-level planner of a search drone looking for one described object in an unknown "
    "outdoor area. Each step you choose one discrete action from the feasible actions; a safety layer "
    "checks it and verifies any stop. Answer with a single JSON object "
    '{"action": <one feasible action>, "reason": <one short sentence>} and no other text.'
)


def _action_meanings(steps: ActionSteps) -> str:
    return (
        f"forward / left / right: move {steps.horizontal_m:g} m along / across the heading; "
        f"ascend / descend: change height by {steps.vertical_m:g} m; rotate_left / rotate_right: turn "
        f"{steps.yaw_deg:g} degrees; stop: end the search here (the target must be within reach)"
    )


def _view_summary(o: ViewObservation, max_objects: int) -> str:
    parts = [f"{o.view}: match {o.match}, confidence {o.confidence:.2f}, role {o.role}, band {o.band}"]
    if o.raw_match is not None and o.raw_match != o.match:
        parts.append(f"revised from {o.raw_match} ({', '.join(o.qualification)})")
    if o.stop_ready:
        parts.append("stop-ready")
    if o.target_point_uv is not None:
        parts.append(f"target at image point ({o.target_point_uv[0]:.2f}, {o.target_point_uv[1]:.2f})")
    if o.parse_status not in (ParseStatus.OK, ParseStatus.REPAIRED):
        parts.append(f"no usable observation ({o.parse_status})")
    objects = [sanitize_text(x, 64) for x in o.visible_objects[:max_objects]]
    if objects:
        parts.append("sees " + ", ".join(objects))
    return "- " + "; ".join(parts)


def planner_text(ctx: PlannerContext, steps: ActionSteps, cfg: MllmPlannerConfig, with_maps: bool) -> str:
    """The organised textual context of `fig:planner_interface`."""
    n = cfg.max_text_chars
    p = ctx.pose
    k = cfg.history_steps
    actions = ", ".join(str(a) for a in ctx.action_history[-k:]) if k else ""
    trail = "; ".join(f"({q.north_m:.0f}, {q.east_m:.0f})" for q in ctx.pose_history[-k:]) if k else ""
    lines = [
        "Task context",
        f"- target: {sanitize_text(ctx.target.name, n)}",
        f"- size class: {SIZE_CLASS_TEXT[ctx.target.size_class]}",
        f"- description: {sanitize_text(ctx.target.description, n)}",
        f"- episode progress: step {ctx.step} of {ctx.max_steps}",
        "UAV context",
        f"- position: north {p.north_m:.1f} m, east {p.east_m:.1f} m; heading {p.yaw_deg:.0f} deg "
        f"(0 = north, clockwise); height above ground {ctx.altitude_agl_m:.1f} m",
        f"- feasible actions: {', '.join(str(a) for a in ctx.feasible_actions)}",
        f"- action meanings: {_action_meanings(steps)}",
        f"- recent actions (oldest first): {actions or 'none'}",
        f"- recent positions (north, east): {trail or 'none'}",
        "Visual context (qualified per-view observations)",
        *(_view_summary(o, cfg.max_objects_per_view) for o in ctx.observations),
        "Semantic belief context",
        f"- evidence gating: {ctx.gating}",
    ]
    hotspots = ctx.hotspots[: cfg.max_hotspots]
    lines += [
        f"- hotspot {i}: bearing {h.bearing_deg:+.0f} deg (0 = ahead, + = right), {h.distance_m:.0f} m, "
        f"score {h.score:.2f}, evidence {h.evidence:.2f}"
        for i, h in enumerate(hotspots, start=1)
    ] or ["- no belief hotspots"]
    lines += [
        f"- look-alike at bearing {ctx.pose.bearing_to_deg(n, e):+.0f} deg, "
        f"{ctx.pose.horizontal_distance_to(n, e):.0f} m: claims there mostly fail the verification cues"
        for n, e in ctx.lookalike_places[: cfg.max_hotspots]
    ]
    c = ctx.coverage
    lines += [
        "Coverage context",
        f"- covered {c.covered_fraction:.0%} of the search area; last gain {c.recent_gain_m2:.0f} m²; "
        f"{c.steps_since_gain} steps since coverage last grew",
        "Regional guidance",
    ]
    g = ctx.guidance
    if g is None or g.status == "none":
        lines.append("- no committed direction")
    else:
        lines.append(
            f"- committed direction ({g.status}): {g.forward_m:.0f} m ahead, {g.right_m:.0f} m right "
            f"(bin row {g.bin_row}, col {g.bin_col}), score {g.score:.2f}, preferred action "
            f"{g.preferred_action}"
        )
    lines += [f"- note: {sanitize_text(x, n)}" for x in ctx.notes]
    if with_maps:
        lines.append(
            "Maps: the first image is the fused belief map (bright = target likely), the second the "
            "coverage map (bright = already observed); north up, east right; the white arrow is the "
            "drone along its heading, grey its recent path, cyan circles the numbered hotspots."
        )
    lines.append(
        "Choose exactly one of the feasible actions. Prefer target evidence, then belief hotspots, "
        "then the regional guidance; stop only when a stop-ready observation shows the target close by."
    )
    return "\n".join(lines)


def planner_request(
    ctx: PlannerContext, steps: ActionSteps, cfg: MllmPlannerConfig, maps: PlannerMaps | None
) -> ChatRequest:
    images: tuple[ImagePart, ...] = ()
    if maps is not None:
        hotspots = ctx.hotspots[: cfg.max_hotspots]
        trail = ctx.pose_history[-cfg.history_steps :] if cfg.history_steps else ()

        def draw(layer: MapLayer, cmap: Colormap) -> RgbImage:
            img = render_map(layer, ctx.pose, cfg.map_size_px, cfg.map_marker_px, cmap, hotspots, trail)
            return fit_image(img, cfg.chat.image_max_side_px)

        images = (
            ImagePart("Fused belief map:", draw(maps.belief, cfg.belief_colormap)),
            ImagePart("Coverage map:", draw(maps.coverage, cfg.coverage_colormap)),
        )
    return ChatRequest(
        system=PLANNER_SYSTEM,
        images=images,
        user=planner_text(ctx, steps, cfg, with_maps=maps is not None),
        schema_name=PLAN_SCHEMA_NAME,
        schema=plan_schema(ctx.feasible_actions),
        max_tokens=cfg.max_tokens,
    )


# --------------------------------------------------------------------------------------------------
# The planner
# --------------------------------------------------------------------------------------------------


class _LoopThread:
    """A private asyncio loop on a daemon thread, so that a sync caller can bound an async call."""

    def __init__(self) -> None:
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="mllm-planner", daemon=True)
        self._thread.start()

    def submit(self, coro: Coroutine[Any, Any, T]) -> concurrent.futures.Future[T]:
        return asyncio.run_coroutine_threadsafe(coro, self._loop)

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join()
        self._loop.close()


class MllmPlanner:
    """``Planner`` through a multimodal model, with the structured planner as the fallback.

    ``chat`` runs on this planner's own event loop: give it its own HTTP client
    (``make_chat_model(config.chat)``); an in-process model may be shared with the perception backend
    (its lock serialises the two). Call ``close`` at the end of the mission.
    """

    def __init__(
        self,
        chat: ChatModel,
        fallback: Planner,
        steps: ActionSteps,
        config: MllmPlannerConfig | None = None,
        stats: CallStats | None = None,
    ) -> None:
        self.chat = chat
        self.fallback = fallback
        self.steps = steps
        self.config = config or MllmPlannerConfig()
        self.stats = stats or CallStats()
        self._maps: PlannerMaps | None = None
        self._runner: _LoopThread | None = None

    def set_maps(self, maps: PlannerMaps | None) -> None:
        """The map inputs for the next decisions (PlannerContext carries no arrays)."""
        self._maps = maps

    def _fallback(self, ctx: PlannerContext, why: str, detail: str) -> PlannerDecision:
        d = self.fallback.decide(ctx)
        return PlannerDecision(d.action, f"{d.reason} [mllm {why}: {detail}]", source=f"fallback:{why}")

    def _record(self, ctx: PlannerContext, outcome: Outcome, status: ParseStatus, error: str | None) -> None:
        r = outcome.reply
        self.stats.add(
            CallRecord(
                kind="plan",
                label=f"step {ctx.step}",
                status=status,
                attempts=outcome.attempts,
                latency_s=outcome.latency_s,
                prompt_tokens=r.prompt_tokens if r else None,
                completion_tokens=r.completion_tokens if r else None,
                finish_reason=r.finish_reason if r else None,
                error=error,
            )
        )

    def decide(self, ctx: PlannerContext, maps: PlannerMaps | None = None) -> PlannerDecision:
        cfg = self.config
        request = planner_request(ctx, self.steps, cfg, maps if maps is not None else self._maps)
        if self._runner is None:
            self._runner = _LoopThread()
        future = self._runner.submit(complete_with_retries(self.chat, request, cfg.chat))
        try:
            outcome = future.result(timeout=cfg.deadline_s)
        except concurrent.futures.TimeoutError:
            future.cancel()
            detail = f"no answer within the {cfg.deadline_s:.1f} s deadline"
            self._record(
                ctx, Outcome(None, ParseStatus.TIMEOUT, 0, cfg.deadline_s), ParseStatus.TIMEOUT, detail
            )
            return self._fallback(ctx, "timeout", detail)
        if outcome.reply is None:
            why = "timeout" if outcome.status is ParseStatus.TIMEOUT else "error"
            self._record(ctx, outcome, outcome.status, outcome.error)
            return self._fallback(ctx, why, outcome.error or why)
        answer = parse_action(outcome.reply.text, cfg.parsing, cfg.max_reason_chars)
        if answer.action is None:
            detail = f"unreadable answer {sanitize_text(outcome.reply.text, cfg.max_reason_chars)!r}"
            self._record(ctx, outcome, answer.status, detail)
            return self._fallback(ctx, "invalid", detail)
        if answer.action not in ctx.feasible_actions:
            detail = f"{answer.action} is not feasible"
            self._record(ctx, outcome, answer.status, detail)
            return self._fallback(ctx, "infeasible", detail)
        self._record(ctx, outcome, answer.status, None)
        return PlannerDecision(answer.action, answer.reason or "mllm proposal", source="mllm")

    def close(self) -> None:
        """Close the model client and stop the private loop."""
        if self._runner is not None:
            self._runner.submit(self.chat.aclose()).result(timeout=self.config.deadline_s)
            self._runner.close()
            self._runner = None
