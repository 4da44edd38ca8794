"""Replay a flight log or a benchmark episode record as PNG frames (and an MP4 where OpenCV can write one).

One frame per decision: on the left the top-down map (north up) with the trajectory so far, the
current pose, the step's hotspots and committed direction, and (episode records) the target; on the
right the step's four camera thumbnails when the flight log kept them, and the decision in text.

Inputs: a flight directory written by ``FlightLog`` (``decisions.jsonl``, ``flight.json``, ``views/``)
or an episode record JSON written by the benchmark runner (``actions``, ``target``, ``start_pose``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from companion.coverage.config import BinsConfig
from companion.geometry import GridMap
from companion.telemetry.config import ReplayConfig
from companion.telemetry.records import committed_world, hotspots_world, record_pose
from companion.types import VIEW_NAMES, Pose

Image = npt.NDArray[np.uint8]

# BGR colours
_BG = (23, 17, 13)
_GRID = (49, 39, 31)
_TRAJ = (245, 238, 232)
_VEHICLE = (217, 179, 79)
_HOT = (32, 176, 255)
_COMMIT = (217, 179, 79)
_TARGET = (91, 158, 46)
_TEXT = (238, 230, 223)
_MUTED = (163, 150, 138)
_BOX = (90, 90, 90)


@dataclass(slots=True)
class Flight:
    """What a replay needs, from either input kind."""

    title: str
    steps: list[dict[str, Any]]
    start: Pose
    bin_size_m: float
    target_ned: tuple[float, float, float] | None = None
    search_half_extent_m: float | None = None
    views_dir: Path | None = None
    outcome: str = ""


@dataclass(frozen=True, slots=True)
class ReplayResult:
    frames: list[Path]
    video: Path | None
    """None when OpenCV's mp4v writer is unavailable here."""


def load_flight(path: Path) -> Flight:
    """Read a flight directory or an episode record JSON."""
    path = Path(path)
    if path.is_dir():
        decisions = path / "decisions.jsonl"
        if not decisions.exists():
            raise FileNotFoundError(f"{path}: no decisions.jsonl (not a flight log directory)")
        meta_path = path / "flight.json"
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        steps = [json.loads(line) for line in decisions.read_text().splitlines() if line.strip()]
        if not steps:
            raise ValueError(f"{decisions}: no decisions to replay")
        target = meta.get("target_ned")
        return Flight(
            title=str(meta.get("title", path.name)),
            steps=steps,
            start=record_pose(steps[0]),
            bin_size_m=float(meta.get("bin_size_m", BinsConfig().bin_size_m)),
            target_ned=tuple(target) if target else None,
            search_half_extent_m=meta.get("search_half_extent_m"),
            views_dir=path / "views" if (path / "views").is_dir() else None,
        )
    record = json.loads(path.read_text())
    if "actions" not in record or "start_pose" not in record:
        raise ValueError(f"{path}: not an episode record (no actions / start_pose)")
    steps = list(record["actions"])
    if not steps:
        raise ValueError(f"{path}: the episode has no decisions to replay")
    target = record.get("target", {}).get("position_ned")
    metrics = record.get("metrics") or {}
    outcome = f"{record.get('termination', '')}" + (
        f" success={metrics['success']}" if "success" in metrics else ""
    )
    return Flight(
        title=f"{record.get('episode_id', path.stem)} {record.get('agent', '')}".strip(),
        steps=steps,
        start=record_pose(record, "start_pose"),
        bin_size_m=BinsConfig().bin_size_m,
        target_ned=tuple(target) if target else None,
        outcome=outcome,
    )


def _map_grid(flight: Flight, cfg: ReplayConfig) -> GridMap:
    """The map's pixel grid: square, covering the search box (or everything drawn) plus a margin."""
    pts: list[tuple[float, float]] = [(flight.start.north_m, flight.start.east_m)]
    for rec in flight.steps:
        p = record_pose(rec)
        pts.append((p.north_m, p.east_m))
        pts += [(h.north_m, h.east_m) for h in hotspots_world(rec)]
    if flight.target_ned is not None:
        pts.append((flight.target_ned[0], flight.target_ned[1]))
    if flight.search_half_extent_m:
        h = float(flight.search_half_extent_m)
        pts += [
            (flight.start.north_m - h, flight.start.east_m - h),
            (flight.start.north_m + h, flight.start.east_m + h),
        ]
    ns, es = [p[0] for p in pts], [p[1] for p in pts]
    span = max(cfg.min_span_m, max(ns) - min(ns) + 2 * cfg.pad_m, max(es) - min(es) + 2 * cfg.pad_m)
    centre_n, centre_e = (max(ns) + min(ns)) / 2, (max(es) + min(es)) / 2
    return GridMap(centre_n - span / 2, centre_e - span / 2, span / cfg.map_px, cfg.map_px, cfg.map_px)


def _px(grid: GridMap, north_m: float, east_m: float) -> tuple[int, int]:
    """Image (x, y) of a world point: GridMap rows follow north, the image's rows run south."""
    i, j = grid.world_to_cell(north_m, east_m)
    return int(j), grid.rows - 1 - int(i)


class _Renderer:
    def __init__(self, flight: Flight, cfg: ReplayConfig) -> None:
        self.flight = flight
        self.cfg = cfg
        self.grid = _map_grid(flight, cfg)
        self.views = flight.views_dir is not None and any(flight.views_dir.glob("step_*.jpg"))
        side = 2 * cfg.view_px + 3 * cfg.margin_px
        self.width = cfg.map_px + side
        self.width += self.width % 2  # mp4v wants even frame sizes
        self.height = cfg.map_px + cfg.map_px % 2
        self._base = self._background()

    def _background(self) -> Image:
        cfg, g = self.cfg, self.grid
        img = np.full((self.height, self.width, 3), _BG, np.uint8)
        span = g.resolution_m * g.rows
        step_m = 10.0 ** math.floor(math.log10(span / 4))
        n_first = math.ceil(g.origin_north_m / step_m) * step_m
        e_first = math.ceil(g.origin_east_m / step_m) * step_m
        for n in np.arange(n_first, g.origin_north_m + span, step_m):
            y = _px(g, float(n), g.origin_east_m)[1]
            cv2.line(img, (0, y), (cfg.map_px - 1, y), _GRID, 1)
        for e in np.arange(e_first, g.origin_east_m + span, step_m):
            x = _px(g, g.origin_north_m, float(e))[0]
            cv2.line(img, (x, 0), (x, cfg.map_px - 1), _GRID, 1)
        f = self.flight
        if f.search_half_extent_m:
            h = float(f.search_half_extent_m)
            cv2.rectangle(img, _px(g, f.start.north_m + h, f.start.east_m - h),
                          _px(g, f.start.north_m - h, f.start.east_m + h), _BOX, 1)  # fmt: skip
        if f.target_ned is not None:
            cv2.drawMarker(img, _px(g, f.target_ned[0], f.target_ned[1]), _TARGET, cv2.MARKER_STAR, 18, 2)
        bar_px = round(step_m / g.resolution_m)
        cv2.line(img, (12, cfg.map_px - 14), (12 + bar_px, cfg.map_px - 14), _MUTED, 3)
        cv2.putText(
            img, f"{step_m:g} m", (12, cfg.map_px - 22), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _MUTED, 1, cv2.LINE_AA
        )
        cv2.putText(img, "N", (cfg.map_px - 22, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, _MUTED, 1, cv2.LINE_AA)
        cv2.line(img, (cfg.map_px - 1, 0), (cfg.map_px - 1, self.height - 1), _GRID, 1)
        return img

    def frame(self, k: int) -> Image:
        cfg, g, f = self.cfg, self.grid, self.flight
        img = self._base.copy()
        rec = f.steps[k]
        poses = [record_pose(r) for r in f.steps[: k + 1]]
        if "achieved" in rec:
            poses.append(record_pose(rec, "achieved"))
        pts = np.array([_px(g, p.north_m, p.east_m) for p in poses], np.int32)
        if len(pts) > 1:
            cv2.polylines(img, [pts], False, _TRAJ, 2, cv2.LINE_AA)
        for h in hotspots_world(rec):
            r = max(2, round(cfg.hotspot_radius_px * min(1.0, max(0.0, h.score))))
            cv2.circle(img, _px(g, h.north_m, h.east_m), r, _HOT, 2, cv2.LINE_AA)
        pose = poses[-1]
        committed = committed_world(rec, f.bin_size_m)
        if committed is not None:
            here = _px(g, record_pose(rec).north_m, record_pose(rec).east_m)
            there = _px(g, committed.north_m, committed.east_m)
            cv2.line(img, here, there, _COMMIT, 1, cv2.LINE_AA)
            cv2.rectangle(img, (there[0] - 6, there[1] - 6), (there[0] + 6, there[1] + 6), _COMMIT, 1)
        self._vehicle(img, pose)
        self._side(img, k, rec)
        return img

    def _vehicle(self, img: Image, pose: Pose) -> None:
        x, y = _px(self.grid, pose.north_m, pose.east_m)
        yaw = math.radians(pose.yaw_deg)
        # Triangle in image coordinates: heading 0 points up (-y), clockwise positive.
        shape = [(0.0, -12.0), (8.0, 9.0), (0.0, 4.0), (-8.0, 9.0)]
        c, s = math.cos(yaw), math.sin(yaw)
        poly = np.array([(x + u * c - v * s, y + u * s + v * c) for u, v in shape], np.int32)
        cv2.fillPoly(img, [poly], _VEHICLE, cv2.LINE_AA)

    def _side(self, img: Image, k: int, rec: dict[str, Any]) -> None:
        cfg = self.cfg
        x0, m, v = cfg.map_px + cfg.margin_px, cfg.margin_px, cfg.view_px
        y = m
        if self.views:
            assert self.flight.views_dir is not None
            for idx, name in enumerate(VIEW_NAMES):
                path = self.flight.views_dir / f"step_{int(rec['step']):04d}_{name}.jpg"
                cell_x, cell_y = x0 + (idx % 2) * (v + m), m + (idx // 2) * (v + m)
                thumb = cv2.imread(str(path)) if path.exists() else None
                if thumb is not None:
                    img[cell_y : cell_y + v, cell_x : cell_x + v] = cv2.resize(thumb, (v, v))
                cv2.putText(
                    img, name, (cell_x + 4, cell_y + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _TEXT, 1, cv2.LINE_AA
                )
            y = m + 2 * (v + m)
        lines = [
            f"{self.flight.title}",
            f"step {rec['step']} / {len(self.flight.steps)}  action {rec['action']}",
            f"proposal {rec.get('proposal', '-')} ({rec.get('planner', '-')})",
            f"gating {rec.get('gating', '-')}  coverage {100 * float(rec.get('coverage', 0.0)):.1f}%",
        ]
        lines += _wrap(f"reason: {rec.get('reason', '')}", 52)[:3]
        for obs in rec.get("observations", [])[:4]:
            lines.append(
                f"{obs['view']}: {obs['match']} {obs.get('confidence', 0):.2f} {obs.get('band', '')}"
            )
        if k == len(self.flight.steps) - 1 and self.flight.outcome:
            lines.append(f"end: {self.flight.outcome}")
        for i, text in enumerate(lines):
            yy = y + 16 + 17 * i
            if yy > self.height - 4:
                break
            colour = _TEXT if i < 2 else _MUTED
            cv2.putText(img, text, (x0, yy), cv2.FONT_HERSHEY_SIMPLEX, 0.42, colour, 1, cv2.LINE_AA)


def _wrap(text: str, width: int) -> list[str]:
    words, lines, line = text.split(), [], ""
    for w in words:
        if line and len(line) + 1 + len(w) > width:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    return [*lines, line] if line else lines


def replay(
    flight_dir: Path, out_dir: Path, config: ReplayConfig | None = None, video: bool = True
) -> ReplayResult:
    """Render ``flight_dir`` (a flight log directory or an episode record JSON) into ``out_dir``:
    ``frame_NNNN.png`` per decision and ``replay.mp4`` when the mp4v writer works."""
    cfg = config or ReplayConfig()
    flight = load_flight(Path(flight_dir))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    renderer = _Renderer(flight, cfg)
    frames: list[Path] = []
    writer: cv2.VideoWriter | None = None
    video_path = out / "replay.mp4"
    if video:
        fourcc = cv2.VideoWriter_fourcc(*"mp4v")  # type: ignore[attr-defined]
        writer = cv2.VideoWriter(str(video_path), fourcc, cfg.fps, (renderer.width, renderer.height))
        if not writer.isOpened():
            writer = None
    try:
        for k in range(len(flight.steps)):
            img = renderer.frame(k)
            path = out / f"frame_{k:04d}.png"
            if not cv2.imwrite(str(path), img):
                raise OSError(f"could not write {path}")
            frames.append(path)
            if writer is not None:
                writer.write(img)
    finally:
        if writer is not None:
            writer.release()
    written = writer is not None and video_path.exists() and video_path.stat().st_size > 0
    return ReplayResult(frames, video_path if written else None)
