"""Episode runner and benchmark driver: the mission supervisor on the kinematic vehicle, many episodes.

Each episode writes one JSON record atomically to ``DIR/<agent>/episodes/<episode_id>.json``;
``DIR/<agent>/summary.json`` is computed from the records on disk only. Records carry no wall-clock
data, so they are identical whichever executor and worker count produced them.
"""

from __future__ import annotations

import asyncio
import json
import multiprocessing
import os
import sys
import time
import traceback
import zlib
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from companion.agent import Agent
from companion.config import CameraConfig, MissionConfig
from companion.coverage.quadtree import CoverageQuadtree
from companion.mission import MissionSettings, MissionSupervisor
from companion.types import Pose, ViewSet
from sim.bench.episodes import Episode
from sim.bench.metrics import episode_metrics, summarize
from sim.world.scene import Scene

RECORD_SCHEMA_VERSION = 1


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temp file and rename, so a record is either whole or absent."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", encoding="utf-8") as f:
        json.dump(data, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


@lru_cache(maxsize=4)
def _scene(seed: int, kind: str) -> Scene:
    from sim.world.generator import generate_scene

    return generate_scene(seed, kind)


_renderers: dict[tuple[Any, ...], Any] = {}


def _renderer(seed: int, kind: str, cams: CameraConfig, with_rgb: bool) -> Any:
    """One renderer per worker, kept while episodes share the scene. RGB only for a real model:
    the simulated observer reads ids and depth."""
    from sim.render import make_renderer

    key = (seed, kind, cams, with_rgb)
    if key not in _renderers:
        for old in list(_renderers):
            _renderers.pop(old).close()
        _renderers[key] = make_renderer(
            _scene(seed, kind),
            rgb_size=cams.rgb_size if with_rgb else None,
            depth_size=cams.depth_size,
            hfov_deg=cams.hfov_deg,
            max_range_m=cams.max_range_m,
        )
    return _renderers[key]


class MeasuringRig:
    """Camera rig that also feeds the metric-side coverage quadtree (MaxCov), the same for every agent."""

    def __init__(self, inner: Any, start: Pose, half_extent_m: float) -> None:
        from companion.coverage.config import QuadtreeConfig

        self.inner = inner
        self.tree = CoverageQuadtree(QuadtreeConfig(), start.north_m, start.east_m, half_extent_m)
        self.series: list[float] = []

    async def capture(self, pose: Pose) -> ViewSet:
        views: ViewSet = await self.inner.capture(pose)
        self.tree.update(views)
        self.series.append(round(self.tree.covered_fraction(), 5))
        return views


class EpisodeRecorder:
    def __init__(self) -> None:
        self.steps: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []

    def on_step(self, record: dict[str, Any]) -> None:
        record.pop("timings_ms", None)
        record.pop("duration_s", None)
        self.steps.append(record)

    def on_event(self, kind: str, data: dict[str, Any]) -> None:
        if kind != "mission_end":
            self.events.append({"kind": kind, **data})


def episode_seed(episode_id: str) -> int:
    """A stable per-episode seed (not Python's salted hash)."""
    return zlib.crc32(episode_id.encode())


def make_agent(name: str, mission: MissionConfig) -> Agent:
    from companion.agent import AeroBeliefAgent
    from companion.baselines import BASELINES
    from companion.config import ABLATIONS

    steps = mission.actions.steps()
    if name in ABLATIONS:
        method = mission.method.model_copy(update={"ablation": ABLATIONS[name]})
        factory = _planner_factory(mission)
        return AeroBeliefAgent(method, steps, mission.actions.max_actions, name=name, planner_factory=factory)
    if name in BASELINES:
        return BASELINES[name](mission, name)
    allowed = ", ".join([*ABLATIONS, *BASELINES])
    raise ValueError(f"unknown agent {name!r}; allowed: {allowed}")


def _planner_factory(mission: MissionConfig) -> Callable[[], Any] | None:
    """The MLLM planner over the perception model when the mission asks for it (structured as fallback)."""
    if mission.planner != "mllm":
        return None
    from companion.perception.backends.factory import make_chat_model
    from companion.planning.mllm_planner import MllmPlanner
    from companion.planning.planner import StructuredPlanner

    chat_cfg = mission.perception.vlm_config().chat
    steps = mission.actions.steps()
    return lambda: MllmPlanner(
        make_chat_model(chat_cfg), StructuredPlanner(mission.method.planner, steps), steps
    )


def make_perception(mission: MissionConfig, observer: Callable[[], Any]) -> Any:
    """The perception backend the mission names; ``observer`` builds the simulated one."""
    if mission.perception.backend == "sim":
        return observer()
    from companion.perception.backends.factory import make_perception_backend

    return make_perception_backend(mission.perception.vlm_config(), mission.method.bands)


def agent_names() -> list[str]:
    from companion.baselines import BASELINES
    from companion.config import ABLATIONS

    return [*ABLATIONS, *BASELINES]


def run_episode(
    episode: Episode, agent_name: str, mission: MissionConfig, observer_profile: str
) -> dict[str, Any]:
    """Run one episode to its end and return its record (metrics included)."""
    return simulate_episode(episode, agent_name, mission, observer_profile).record


@dataclass(frozen=True, slots=True)
class SimulatedEpisode:
    record: dict[str, Any]
    agent: Agent
    scene: Any
    coverage: CoverageQuadtree


def simulate_episode(
    episode: Episode, agent_name: str, mission: MissionConfig, observer_profile: str
) -> SimulatedEpisode:
    """Run one episode; also hand back the agent (its final maps) and the scene, for plots."""
    from sim.bench.kinematic import KinematicVehicle
    from sim.observer import SimulatedObserver, load_profile
    from sim.render import SimCameraRig

    if episode.scene_seed is None or episode.scene_kind is None or episode.target_object_id is None:
        raise ValueError(
            f"episode {episode.episode_id}: no scene reference; only generated episodes can be simulated"
        )
    scene = _scene(episode.scene_seed, episode.scene_kind)
    with_rgb = mission.perception.backend != "sim"
    renderer = _renderer(episode.scene_seed, episode.scene_kind, mission.cameras, with_rgb)
    steps = mission.actions.steps()
    vehicle = KinematicVehicle(scene, episode.start_pose, steps)
    # Frames are stamped with the vehicle's simulated clock: the observer's draws depend on it,
    # so a wall-clock stamp would make records differ from run to run.
    sim_rig = SimCameraRig(renderer, clock_us=lambda: vehicle.clock_us)
    rig = MeasuringRig(sim_rig, episode.start_pose, mission.method.search_half_extent_m)
    target = episode.target_spec()
    object_id = episode.target_object_id
    observer = make_perception(
        mission,
        lambda: SimulatedObserver(
            scene, object_id, target, load_profile(observer_profile), seed=episode_seed(episode.episode_id)
        ),
    )
    agent = make_agent(agent_name, mission)
    recorder = EpisodeRecorder()
    settings = MissionSettings(max_actions=mission.actions.max_actions, steps=steps)
    supervisor = MissionSupervisor(vehicle, rig, observer, agent, target, settings, recorder)
    outcome = asyncio.run(supervisor.run())
    record: dict[str, Any] = {
        "schema_version": RECORD_SCHEMA_VERSION,
        "episode_id": episode.episode_id,
        "agent": agent_name,
        "observer": observer_profile,
        "map_name": episode.map_name,
        "scene": {"seed": episode.scene_seed, "kind": episode.scene_kind},
        "target": {
            "name": target.name,
            "size_class": target.size_class.value,
            "description": target.description,
            "footprint_m2": target.footprint_m2,
            "position_ned": list(episode.target_ned),
        },
        "episode": episode.to_uavon(),
        "start_pose": episode.start_pose.as_dict(),
        "geodesic_distance_m": episode.geodesic_distance_m,
        "euclidean_distance_m": episode.euclidean_distance_m,
        "termination": outcome.termination,
        "steps": outcome.steps,
        "trajectory": [p.as_dict() for p in outcome.trajectory],
        "actions": recorder.steps,
        "events": recorder.events,
        "coverage": rig.series,
        "cue": None if supervisor.cue is None else _cue_dict(supervisor.cue),
    }
    record["metrics"] = episode_metrics(record, mission.method.execution.success_radius_m)
    return SimulatedEpisode(record, agent, scene, rig.tree)


def _cue_dict(cue: Any) -> dict[str, Any]:
    from dataclasses import asdict

    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cue).items()}


def error_record(episode: Episode, agent_name: str, err: BaseException) -> dict[str, Any]:
    return {
        "schema_version": RECORD_SCHEMA_VERSION,
        "episode_id": episode.episode_id,
        "agent": agent_name,
        "termination": "error",
        "error": "".join(traceback.format_exception_only(type(err), err)).strip(),
        "traceback": traceback.format_exc(),
    }


def _run_and_write(
    episode: Episode, agent_name: str, mission: MissionConfig, observer: str, path: str
) -> dict[str, Any]:
    try:
        record = run_episode(episode, agent_name, mission, observer)
    except Exception as err:  # one broken episode is recorded, the run goes on
        record = error_record(episode, agent_name, err)
    write_json_atomic(Path(path), record)
    return record


@dataclass(frozen=True, slots=True)
class BenchResult:
    summaries: dict[str, dict[str, Any]]


def _finished(path: Path) -> bool:
    """A record that ended the episode; error records are run again on resume."""
    if not path.exists():
        return False
    try:
        return bool(json.loads(path.read_text()).get("termination") != "error")
    except json.JSONDecodeError:
        return False


def episode_path(out_dir: Path, agent: str, episode_id: str) -> Path:
    return out_dir / agent / "episodes" / f"{episode_id}.json"


def load_records(out_dir: Path, agent: str) -> list[dict[str, Any]]:
    folder = out_dir / agent / "episodes"
    return [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))] if folder.exists() else []


class Progress:
    """One status line on stderr: done/total, running SR and SPL, rate and ETA."""

    def __init__(self, agent: str, total: int, stream: Any = sys.stderr) -> None:
        self.agent, self.total, self.stream = agent, total, stream
        self.done = 0
        self.sr = 0.0
        self.spl = 0.0
        self.t0 = time.monotonic()

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        m = record.get("metrics") or {}
        self.sr += float(m.get("success", 0.0))
        self.spl += float(m.get("spl", 0.0))
        rate = self.done / max(time.monotonic() - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        width = 24
        fill = int(width * self.done / max(self.total, 1))
        line = (
            f"\r{self.agent:>20} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
            f"SR {self.sr / self.done:.3f} SPL {self.spl / self.done:.3f} {rate:.2f} ep/s ETA {eta:5.0f}s"
        )
        self.stream.write(line)
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_bench(
    agents: Sequence[str],
    episodes: Sequence[Episode],
    out_dir: Path,
    mission: MissionConfig,
    workers: int = 1,
    resume: bool = False,
    observer: str = "vlm-default",
    executor_factory: Callable[[int], Executor] | None = None,
    progress: bool = True,
) -> BenchResult:
    """Run every agent on every episode (skipping finished records with ``resume``) and summarise."""
    summaries: dict[str, dict[str, Any]] = {}
    for agent in agents:
        make_agent(agent, mission)  # fail fast on an unknown name
        write_json_atomic(out_dir / agent / "mission.json", mission.model_dump(mode="json"))
        todo = [e for e in episodes if not (resume and _finished(episode_path(out_dir, agent, e.episode_id)))]
        t0 = time.monotonic()
        bar = Progress(agent, len(todo)) if progress and todo else None
        args = [(e, agent, mission, observer, str(episode_path(out_dir, agent, e.episode_id))) for e in todo]
        if workers <= 1 and executor_factory is None:
            for a in args:
                rec = _run_and_write(*a)
                if bar:
                    bar.update(rec)
        else:
            # Spawned, not forked: a forked child would inherit the parent's GL context and its thread.
            factory = executor_factory or (
                lambda n: ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))
            )
            with factory(workers) as pool:
                futures = [pool.submit(_run_and_write, *a) for a in args]
                for fut in as_completed(futures):
                    rec = fut.result()
                    if bar:
                        bar.update(rec)
        wall_s = time.monotonic() - t0
        ids = {e.episode_id for e in episodes}
        records = [r for r in load_records(out_dir, agent) if r["episode_id"] in ids]
        summary = summarize(agent, records, wall_s, episodes_run=len(todo))
        summary["episodes_run"] = len(todo)
        write_json_atomic(out_dir / agent / "summary.json", summary)
        summaries[agent] = summary
    return BenchResult(summaries)


def iter_agents(text: str) -> Iterable[str]:
    return [a.strip() for a in text.split(",") if a.strip()]
