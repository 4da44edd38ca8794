"""Mission recorders for a flight: the on-disk flight log and the MQTT fan-out.

``FlightLog`` writes ``decisions.jsonl`` (one decision record per line) and ``events.jsonl``, each line
flushed as it is written, plus ``flight.json`` (metadata) and ``views/step_NNNN_<view>.jpg``; it
depends on nothing but the disk, so it is complete whatever the broker does. ``MqttRecorder`` turns
the supervisor's callbacks into ``state/*`` messages and events and forwards every callback to the
inner recorders (a flight log, an episode recorder)::

    log = FlightLog(flight_dir, meta={"bin_size_m": 10.0})
    recorder = MqttRecorder(publisher, mission_state, inner=[log], maps=AgentMaps(agent), views=tap)
    MissionSupervisor(vehicle, tap, perception, agent, target, settings, recorder, side_tasks=[...])
"""

from __future__ import annotations

import base64
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from companion.belief.belief_map import BeliefMap
from companion.coverage.config import BinsConfig
from companion.coverage.quadtree import CoverageQuadtree
from companion.geometry import GridMap
from companion.mission import MissionRecorder
from companion.perception.base import CameraRig
from companion.telemetry.config import ViewsConfig
from companion.telemetry.contract import (
    BeliefPayload,
    CoveragePayload,
    GridImage,
    ViewsPayload,
    ViewThumbnail,
    now_us,
)
from companion.telemetry.mission_state import MissionState
from companion.telemetry.publisher import TelemetryPublisher
from companion.telemetry.records import committed_world, hotspots_world
from companion.types import MatchType, Pose, ViewSet

DETECTION_MATCHES = frozenset({MatchType.EXACT.value, MatchType.STRONG_SEMANTIC.value})
"""Observations reported as ``detection`` events (target-specific claims after qualification)."""


class FlightLog:
    """A flight's log directory; also a ``MissionRecorder`` on its own."""

    def __init__(self, directory: Path, meta: dict[str, Any] | None = None, fsync: bool = False) -> None:
        self.directory = Path(directory)
        self.views_dir = self.directory / "views"
        self.views_dir.mkdir(parents=True, exist_ok=True)
        self.fsync = fsync
        (self.directory / "flight.json").write_text(
            json.dumps({"started_us": now_us(), **(meta or {})}, indent=1), encoding="utf-8"
        )
        self._decisions = (self.directory / "decisions.jsonl").open("a", encoding="utf-8")
        self._events = (self.directory / "events.jsonl").open("a", encoding="utf-8")

    def _line(self, f: Any, data: dict[str, Any]) -> None:
        f.write(json.dumps(data, default=str) + "\n")
        f.flush()
        if self.fsync:
            os.fsync(f.fileno())

    def on_step(self, record: dict[str, Any]) -> None:
        self._line(self._decisions, {"timestamp_us": now_us(), **record})

    def on_event(self, kind: str, data: dict[str, Any]) -> None:
        self._line(self._events, {"timestamp_us": now_us(), "kind": kind, **data})

    def save_views(self, step: int, thumbnails: Sequence[ViewThumbnail]) -> None:
        for t in thumbnails:
            (self.views_dir / f"step_{step:04d}_{t.name}.jpg").write_bytes(base64.b64decode(t.jpeg_b64))

    def close(self) -> None:
        self._decisions.close()
        self._events.close()


# --------------------------------------------------------------------------------------------------
# Maps
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BeliefSnapshot:
    grid: GridMap
    fused: npt.NDArray[np.float32]
    gating: str


@dataclass(frozen=True, slots=True)
class CoverageSnapshot:
    grid: GridMap
    coverage: npt.NDArray[np.float64]
    covered_fraction: float


class MapSource(Protocol):
    """Copies of the agent's maps, taken between two decision steps (the agent is not running then)."""

    def belief(self) -> BeliefSnapshot | None: ...

    def coverage(self) -> CoverageSnapshot | None: ...


class AgentMaps:
    """The ``MapSource`` of an agent with ``belief`` (BeliefMap) and ``coverage`` (CoverageQuadtree)
    attributes, as ``AeroBeliefAgent`` has after ``reset``; agents without them give None."""

    def __init__(self, agent: object, coverage_resolution_m: float) -> None:
        self.agent = agent
        self.coverage_resolution_m = coverage_resolution_m

    def belief(self) -> BeliefSnapshot | None:
        belief = getattr(self.agent, "belief", None)
        if not isinstance(belief, BeliefMap):
            return None
        grid = GridMap(
            belief.origin_north_m, belief.origin_east_m, belief.resolution_m, belief.rows, belief.cols
        )
        return BeliefSnapshot(grid, belief.fused.copy(), str(belief.gating))

    def coverage(self) -> CoverageSnapshot | None:
        tree = getattr(self.agent, "coverage", None)
        if not isinstance(tree, CoverageQuadtree):
            return None
        depth = min(tree.max_depth, max(0, math.floor(math.log2(tree.size_m / self.coverage_resolution_m))))
        mean, _ = tree.node_summary(depth)
        n = 1 << depth
        grid = GridMap(tree.north_min, tree.east_min, tree.size_m / n, n, n)
        return CoverageSnapshot(grid, mean, tree.covered_fraction())


# --------------------------------------------------------------------------------------------------
# Views
# --------------------------------------------------------------------------------------------------


def thumbnail(rgb: npt.NDArray[np.uint8], name: str, config: ViewsConfig) -> ViewThumbnail:
    h, w = rgb.shape[:2]
    scale = config.thumbnail_px / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA) if scale < 1.0 else rgb
    ok, jpeg = cv2.imencode(
        ".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, config.jpeg_quality]
    )
    if not ok:
        raise ValueError(f"JPEG encoding of view {name} failed")
    return ViewThumbnail(
        name=name,
        width_px=small.shape[1],
        height_px=small.shape[0],
        jpeg_b64=base64.b64encode(jpeg.tobytes()).decode(),
    )


class ViewThumbnailTap:
    """A ``CameraRig`` forwarding to ``rig``; keeps the latest views for thumbnails (encoded on demand)."""

    def __init__(self, rig: CameraRig, config: ViewsConfig | None = None) -> None:
        self.rig = rig
        self.config = config or ViewsConfig()
        self.latest: ViewSet | None = None
        self._cache: tuple[ViewSet, list[ViewThumbnail]] | None = None

    async def capture(self, pose: Pose) -> ViewSet:
        views = await self.rig.capture(pose)
        self.latest = views
        return views

    def thumbnails(self, views: ViewSet | None = None) -> list[ViewThumbnail]:
        """Thumbnails of ``views`` (default: the latest capture); the last set encoded is cached."""
        views = views or self.latest
        if views is None:
            return []
        if self._cache is None or self._cache[0] is not views:
            self._cache = (views, [thumbnail(f.rgb, n, self.config) for n, f in views.frames.items()])
        return self._cache[1]


# --------------------------------------------------------------------------------------------------
# The MQTT recorder
# --------------------------------------------------------------------------------------------------


class MqttRecorder:
    """Publishes each decision (state/mission, state/belief, state/coverage, state/views, events) and
    forwards every callback to ``inner``; never waits on the network."""

    def __init__(
        self,
        publisher: TelemetryPublisher,
        mission: MissionState,
        inner: Sequence[MissionRecorder] = (),
        maps: MapSource | None = None,
        views: ViewThumbnailTap | None = None,
        bin_size_m: float = BinsConfig().bin_size_m,
    ) -> None:
        self.publisher = publisher
        self.mission = mission
        self.inner = tuple(inner)
        self.maps = maps
        self.views = views
        self.bin_size_m = bin_size_m

    def on_step(self, record: dict[str, Any]) -> None:
        for rec in self.inner:
            rec.on_step(dict(record))  # each its own copy: an episode recorder pops keys
        step = int(record["step"])
        # ``step`` indexes this decision: afterwards step + 1 decisions are done.
        self.mission.on_step(step + 1, str(record["action"]), str(record.get("reason", "")))
        self._events(record, step)
        self._maps(record, step)
        self._views(step)

    def on_event(self, kind: str, data: dict[str, Any]) -> None:
        for rec in self.inner:
            rec.on_event(kind, dict(data))
        self.publisher.publish_event(kind, data, step=self.mission.step)
        if kind == "mission_end":
            self.mission.finish(str(data.get("termination", "")))

    def _events(self, record: dict[str, Any], step: int) -> None:
        pub = self.publisher
        pose = record["pose"]
        for obs in record.get("observations", ()):
            if obs.get("match") in DETECTION_MATCHES:
                pub.publish_event("detection", {**obs, "pose": pose}, step=step)
        if record["action"] == "stop":
            pub.publish_event(
                "stop",
                {"reason": record.get("reason", ""), "stop_check": record.get("stop_check"), "pose": pose},
                step=step,
            )
        if record.get("overridden"):
            pub.publish_event(
                "override",
                {
                    "proposal": record.get("proposal"),
                    "action": record["action"],
                    "reason": record.get("reason", ""),
                },
                step=step,
            )
        if record.get("recovery"):
            pub.publish_event("recovery", {"recovery": record["recovery"]}, step=step)

    def _maps(self, record: dict[str, Any], step: int) -> None:
        belief = self.maps.belief() if self.maps is not None else None
        hotspots = hotspots_world(record)
        committed = committed_world(record, self.bin_size_m)
        if belief is not None:
            snap = belief

            def make_belief() -> BeliefPayload:
                return BeliefPayload(
                    timestamp_us=now_us(),
                    step=step,
                    fused=GridImage.from_array(snap.fused, snap.grid),
                    hotspots=hotspots,
                    committed=committed,
                    gating=snap.gating,
                )

            self.publisher.publish("state/belief", make_belief)
        coverage = self.maps.coverage() if self.maps is not None else None
        if coverage is not None:
            cov = coverage

            def make_coverage() -> CoveragePayload:
                return CoveragePayload(
                    timestamp_us=now_us(),
                    step=step,
                    covered_fraction=min(1.0, max(0.0, cov.covered_fraction)),
                    coverage=GridImage.from_array(cov.coverage, cov.grid),
                )

            self.publisher.publish("state/coverage", make_coverage)

    def _views(self, step: int) -> None:
        tap = self.views
        if tap is None or tap.latest is None:
            return
        views = tap.latest
        logs = [rec for rec in self.inner if isinstance(rec, FlightLog)]
        if tap.config.save_to_log and logs:
            for log in logs:
                log.save_views(step, tap.thumbnails(views))

        def make_views() -> ViewsPayload:
            return ViewsPayload(timestamp_us=now_us(), step=step, views=tap.thumbnails(views))

        self.publisher.publish("state/views", make_views)
