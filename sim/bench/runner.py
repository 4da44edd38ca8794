"""Episode runner and benchmark driver: the mission supervisor on the kinematic vehicle, many episodes.

Each episode writes one JSON record atomically to ``DIR/<agent>/episodes/<episode_id>.json``;
``DIR/<agent>/summary.json`` is computed from the records on disk only. Records carry no wall-clock
data, so they are identical whichever executor and worker count produced them.

Everything that can be checked without running an episode (agent and observer names, the episode
set, the model backend's packages and server, the output folder, what ``--resume`` would continue) is
checked before the first episode starts, and fails with a ``ConfigError``.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import json
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import AbstractContextManager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from companion.agent import Agent, structured_planner
from companion.config import CameraConfig, ConfigError, MethodConfig, MissionConfig
from companion.coverage.quadtree import CoverageQuadtree
from companion.mission import MissionSettings, MissionSupervisor
from companion.perception.health import ViewFailureCounter
from companion.types import Pose, ViewSet
from sim.bench.checks import agent_names, check_run, require_simulatable, simulatable
from sim.bench.episodes import Episode
from sim.bench.metrics import UNFINISHED, episode_metrics, summarize
from sim.bench.protocol import UAV_ON, BenchmarkProtocol
from sim.bench.sensor_realism import SensorRealism, preset
from sim.world.scene import Scene

RECORD_SCHEMA_VERSION = 2
"""2: scored under the benchmark protocol (``protocol``: its radius, the budget run, the search box
checked as ``metrics.box_breaches``, a breach failing S and OS), not the mission; error records name
the target. 1 records read as before, their box unchecked."""


def to_json(data: Any) -> str:
    """JSON text of a record or summary. NaN and infinities are refused (they are not JSON, and a
    reader would take them for numbers): the error names where the first one sits."""
    try:
        return json.dumps(data, indent=1, allow_nan=False)
    except ValueError:
        where = _non_finite_at(data)
        if where is None:
            raise
        raise ValueError(f"{where} is not a finite number; JSON has no NaN or infinity") from None


def _non_finite_at(data: Any, at: str = "") -> str | None:
    """The path (``metrics.spl``, ``trajectory[3].north_m``) of the first non-finite float in ``data``."""
    if isinstance(data, float):
        return None if math.isfinite(data) else (at or "the value")
    items: Iterable[tuple[str, Any]] = ()
    if isinstance(data, dict):
        items = ((f"{at}.{k}" if at else str(k), v) for k, v in data.items())
    elif isinstance(data, list | tuple):
        items = ((f"{at}[{i}]", v) for i, v in enumerate(data))
    for path, value in items:
        if (found := _non_finite_at(value, path)) is not None:
            return found
    return None


def write_text_atomic(path: Path, text: str) -> None:
    """Write through a temp file and rename, so a record is either whole or absent."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def write_json_atomic(path: Path, data: Any) -> None:
    """``to_json`` then ``write_text_atomic``: serialised first, so a refused value leaves no file."""
    write_text_atomic(path, to_json(data))


@lru_cache(maxsize=4)
def _scene(seed: int, kind: str) -> Scene:
    from sim.world.generator import generate_scene

    return generate_scene(seed, kind)


_renderers: dict[tuple[Any, ...], Any] = {}


def _renderer(seed: int, kind: str, cams: CameraConfig, with_rgb: bool) -> Any:
    """One renderer per worker, kept while episodes share the scene. RGB only for a real model:
    the simulated observer reads ids and depth. The kinematic vehicle lands exactly on its commanded
    poses, so a pose met again (an agent turning back) is exactly one rendered before: its images
    are kept (``BENCH_VIEW_CACHE_SETS``)."""
    from sim.render import RenderConfig, make_renderer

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
            config=RenderConfig(view_cache_sets=BENCH_VIEW_CACHE_SETS),
        )
    return _renderers[key]


BENCH_VIEW_CACHE_SETS = 16
"""View sets a benchmark renderer keeps: 14.4 % of the steps of 200 held-out episodes of the full
method meet a pose again, all but 0.2 % of them within 16 distinct poses (and 12.5 % within 4)."""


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
        factory = _planner_factory(mission, method)
        return AeroBeliefAgent(method, steps, mission.actions.max_actions, name=name, planner_factory=factory)
    if name in BASELINES:
        return BASELINES[name](mission, name)
    raise ConfigError(f"unknown agent {name!r}; known agents: {', '.join(agent_names())}")


def _planner_factory(mission: MissionConfig, method: MethodConfig) -> Callable[[], Any] | None:
    """The MLLM planner over the perception model when the mission asks for it, with ``method``'s
    structured planner as its fallback."""
    if mission.planner != "mllm":
        return None
    from companion.perception.backends.factory import make_chat_model
    from companion.planning.mllm_planner import MllmPlanner

    chat_cfg = mission.perception.vlm_config().chat
    steps = mission.actions.steps()
    return lambda: MllmPlanner(make_chat_model(chat_cfg), structured_planner(method, steps), steps)


def make_perception(mission: MissionConfig, observer: Callable[[], Any]) -> Any:
    """The perception backend the mission names; ``observer`` builds the simulated one."""
    if mission.perception.backend == "sim":
        return observer()
    from companion.perception.backends.factory import make_perception_backend

    return make_perception_backend(mission.perception.vlm_config(), mission.method.bands)


def run_episode(
    episode: Episode,
    agent_name: str,
    mission: MissionConfig,
    observer_profile: str,
    realism: str | SensorRealism = "exact",
) -> dict[str, Any]:
    """Run one episode to its end and return its record (metrics included)."""
    return simulate_episode(episode, agent_name, mission, observer_profile, realism=realism).record


@dataclass(frozen=True, slots=True)
class SimulatedEpisode:
    record: dict[str, Any]
    agent: Agent
    scene: Any
    coverage: CoverageQuadtree


def mission_digest(mission: MissionConfig) -> str:
    """A short stable digest of every mission setting, kept in each record for ``--resume``."""
    text = json.dumps(mission.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def simulate_episode(
    episode: Episode,
    agent_name: str,
    mission: MissionConfig,
    observer_profile: str,
    protocol: BenchmarkProtocol = UAV_ON,
    realism: str | SensorRealism = "exact",
    instrument: Callable[[MissionSupervisor], AbstractContextManager[Any]] | None = None,
) -> SimulatedEpisode:
    """Run one episode; also hand back the agent (its final maps) and the scene, for plots.

    The episode runs and is scored under ``protocol``, not the mission: it stops at the protocol's
    action budget (the mission's when smaller), succeeds within the protocol's radius and inside its
    search box. An episode whose perception failed on most views (``ViewFailureCounter``, limits in
    ``perception.vlm``) is ended early and recorded with termination ``error``.

    ``realism`` (``sim.bench.sensor_realism``) degrades what the agent senses (depth, height, pose)
    while the vehicle, the observer and the metrics stay true; ``exact`` builds none of it.

    ``instrument`` (``sim.bench.perf``) is entered around the mission with its supervisor, to time
    the supervisor's collaborators from the outside; it must leave the record as it would be."""
    from sim.bench.kinematic import KinematicVehicle
    from sim.observer import SimulatedObserver, load_profile
    from sim.render import SimCameraRig

    if not simulatable(episode):
        raise ValueError(
            f"episode {episode.episode_id}: no scene reference; only generated episodes can be simulated"
        )
    assert episode.scene_seed is not None and episode.scene_kind is not None  # for mypy: simulatable
    scene = _scene(episode.scene_seed, episode.scene_kind)
    with_rgb = mission.perception.backend != "sim"
    renderer = _renderer(episode.scene_seed, episode.scene_kind, mission.cameras, with_rgb)
    steps = mission.actions.steps()
    sensors = preset(realism)
    seed = episode_seed(episode.episode_id)
    vehicle: Any = KinematicVehicle(scene, episode.start_pose, steps)
    # Frames are stamped with the vehicle's simulated clock: the observer's draws depend on it,
    # so a wall-clock stamp would make records differ from run to run.
    sim_rig = SimCameraRig(renderer, clock_us=lambda: vehicle.clock_us)
    rules = protocol.for_mission(mission)
    rig = MeasuringRig(sim_rig, episode.start_pose, rules.search_half_extent_m)
    agent_rig: Any = rig
    if not sensors.is_exact:
        from sim.bench.sensor_realism import DriftingVehicle, RealismRig, realism_rngs

        depth_rng, vehicle_rng = realism_rngs(seed)
        vehicle = DriftingVehicle(vehicle, sensors, vehicle_rng)
        # The metric-side rig renders and measures at the true pose; the agent gets degraded copies.
        agent_rig = RealismRig(rig, vehicle, sensors, depth_rng)
    target = episode.target_spec()
    object_id = episode.target_object_id
    assert object_id is not None
    limits = mission.perception.vlm

    def observer() -> Any:
        sim_observer = SimulatedObserver(scene, object_id, target, load_profile(observer_profile), seed=seed)
        if sensors.is_exact:
            return sim_observer
        from sim.bench.sensor_realism import TrueFrameObserver

        return TrueFrameObserver(sim_observer, agent_rig)

    perception = ViewFailureCounter(
        make_perception(mission, observer),
        limits.max_failed_view_share,
        limits.failure_min_views,
    )
    # The agent plans with the budget the run has, whatever its mission asked for.
    actions = mission.actions.model_copy(update={"max_actions": rules.max_actions})
    agent = make_agent(agent_name, mission.model_copy(update={"actions": actions}))
    recorder = EpisodeRecorder()
    settings = MissionSettings(
        max_actions=rules.max_actions,
        steps=steps,
        perception_timeout_s=mission.perception.timeout_s,
    )
    supervisor = MissionSupervisor(vehicle, agent_rig, perception, agent, target, settings, recorder)
    # Past the limit the mission ends at its next step: flying on blind would only score the outage.
    perception.on_limit = supervisor.abort_requested.set
    with instrument(supervisor) if instrument is not None else contextlib.nullcontext():
        outcome = asyncio.run(supervisor.run())
    termination, error = outcome.termination, outcome.error
    if perception.tripped:
        termination, error = "error", perception.reason
    record: dict[str, Any] = {
        "schema_version": RECORD_SCHEMA_VERSION,
        "episode_id": episode.episode_id,
        "agent": agent_name,
        "observer": observer_profile,
        "mission_digest": mission_digest(mission),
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
        "protocol": rules.as_dict(),
        "termination": termination,
        "steps": outcome.steps,
        "trajectory": [p.as_dict() for p in outcome.trajectory],
        "actions": recorder.steps,
        "events": recorder.events,
        "coverage": rig.series,
        "cue": None if supervisor.cue is None else _cue_dict(supervisor.cue),
        "perception": perception.as_dict(),
    }
    if error is not None:
        record["error"] = error
    if not sensors.is_exact:
        # The trajectory above is the true one (the vehicle's achieved poses); this is how far the
        # agent's estimate was off, and how much of its depth was unknown.
        record["sensor_realism"] = {"preset": sensors.name, **vehicle.summary(), **agent_rig.summary()}
    record["metrics"] = episode_metrics(record, rules)
    return SimulatedEpisode(record, agent, scene, rig.tree)


def _cue_dict(cue: Any) -> dict[str, Any]:
    from dataclasses import asdict

    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cue).items()}


def error_record(
    episode: Episode,
    agent_name: str,
    err: BaseException,
    observer: str | None = None,
    realism: str = "exact",
) -> dict[str, Any]:
    record: dict[str, Any] = {
        "schema_version": RECORD_SCHEMA_VERSION,
        "episode_id": episode.episode_id,
        "agent": agent_name,
        # The size class puts the failure in its stratum of the summary.
        "target": {"name": episode.true_name, "size_class": episode.size_class.value},
        "termination": "error",
        "error": "".join(traceback.format_exception_only(type(err), err)).strip(),
        "traceback": traceback.format_exc(),
    }
    if observer is not None:
        record["observer"] = observer
    if realism != "exact":  # for --resume, as the finished records carry it
        record["sensor_realism"] = {"preset": realism}
    return record


def _run_and_write(
    episode: Episode,
    agent_name: str,
    mission: MissionConfig,
    observer: str,
    path: str,
    realism: str = "exact",
) -> dict[str, Any]:
    try:
        record = run_episode(episode, agent_name, mission, observer, realism)
        text = to_json(record)  # a NaN in the record makes the episode an error, not a broken file
    except Exception as err:  # one broken episode is recorded, the run goes on
        record = error_record(episode, agent_name, err, observer, realism)
        text = to_json(record)
    write_text_atomic(Path(path), text)
    return record


def _ignore_sigint() -> None:
    """Pool worker initializer. Ctrl-C in a terminal reaches the whole process group: only the
    parent acts on it (it cancels what has not started), so a worker finishes its episode and writes
    its record instead of dying with a traceback of its own."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@dataclass(frozen=True, slots=True)
class BenchResult:
    summaries: dict[str, dict[str, Any]]


def _read_record(path: Path) -> dict[str, Any] | None:
    """The record in ``path``, or None when it is missing or unreadable (then it is run again)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "episode_id" in data else None


def _finished(record: dict[str, Any] | None) -> bool:
    """A record that ended the episode; error and aborted records are run again on resume."""
    return record is not None and record.get("termination") not in UNFINISHED


def episode_path(out_dir: Path, agent: str, episode_id: str) -> Path:
    return out_dir / agent / "episodes" / f"{episode_id}.json"


def load_records(out_dir: Path, agent: str) -> list[dict[str, Any]]:
    folder = out_dir / agent / "episodes"
    records = (_read_record(p) for p in sorted(folder.glob("*.json"))) if folder.exists() else ()
    return [r for r in records if r is not None]


def _differences(then: Any, now: Any, at: str = "") -> list[str]:
    """Dotted paths where two JSON values differ, with both values."""
    if isinstance(then, dict) and isinstance(now, dict):
        out: list[str] = []
        for key in sorted(set(then) | set(now), key=str):
            path = f"{at}.{key}" if at else str(key)
            out += _differences(then.get(key, "<unset>"), now.get(key, "<unset>"), path)
        return out
    return [] if then == now else [f"{at or '<root>'} ({then!r} then, {now!r} now)"]


@dataclass(frozen=True, slots=True)
class AgentPlan:
    """What one agent's run does: the episodes still to run and how many records it keeps."""

    agent: str
    todo: list[Episode]
    kept: int


def plan_agent(
    out_dir: Path,
    agent: str,
    episodes: Sequence[Episode],
    mission: MissionConfig,
    observer: str,
    resume: bool,
    realism: str = "exact",
) -> AgentPlan:
    """Check the agent's folder against this run; with ``resume`` keep its finished records.

    Records of episodes outside this set are refused either way: the report reads every record on
    disk, so they would be mixed silently with this run's. ``resume`` also refuses records made
    with another observer or other mission settings. Without it, this set's records are run again
    and overwritten (a fresh run), as before."""
    folder = out_dir / agent
    by_id = {e.episode_id: e for e in episodes}
    records = load_records(out_dir, agent)
    how = (
        "--resume continues a run with the same episode set (--split/--seed/--episodes and a --count at "
        "least as large); use another --out for a new one"
        if resume
        else "the report would mix them with this run's; use another --out, or delete that folder"
    )
    foreign = [r for r in records if r["episode_id"] not in by_id]
    if foreign:
        raise ConfigError(
            f"{folder}: {_n(len(foreign), 'record')} of episodes outside this set (e.g. "
            f"{foreign[0]['episode_id']!r}); {how}"
        )
    changed = [
        r for r in records if "episode" in r and r["episode"] != _as_json(by_id[r["episode_id"]].to_uavon())
    ]
    if changed:
        raise ConfigError(
            f"{folder}: {_n(len(changed), 'record')} with another episode under the same id (e.g. "
            f"{changed[0]['episode_id']!r}): they come from another episode set; {how}"
        )
    if resume:
        _check_resumable(folder, records, mission, observer, realism)
        kept = {r["episode_id"] for r in records if _finished(r)}
    else:
        kept = set()
    todo = [e for e in episodes if e.episode_id not in kept]
    return AgentPlan(agent, todo, len(kept))


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _as_json(data: Any) -> Any:
    """``data`` as it reads back from a record file (tuples become lists)."""
    return json.loads(json.dumps(data))


def _check_resumable(
    folder: Path,
    records: Sequence[dict[str, Any]],
    mission: MissionConfig,
    observer: str,
    realism: str = "exact",
) -> None:
    old = [r for r in records if r.get("schema_version") != RECORD_SCHEMA_VERSION]
    if old:
        # Records of another schema were scored by other rules (before the benchmark protocol).
        raise ConfigError(
            f"{folder}: {_n(len(old), 'record')} of record schema {old[0].get('schema_version')!r} (e.g. "
            f"{old[0]['episode_id']!r}), this version writes {RECORD_SCHEMA_VERSION}; use another --out"
        )
    others = sorted({str(r["observer"]) for r in records if r.get("observer", observer) != observer})
    if others:
        raise ConfigError(
            f"{folder}: its records were made with observer {others[0]!r}, this run asks for {observer!r} "
            f"(--observer); resume with --observer {others[0]}, or use another --out"
        )
    made = sorted({_realism_of(r) for r in records if _realism_of(r) != realism})
    if made:
        raise ConfigError(
            f"{folder}: its records were made with sensor realism {made[0]!r}, this run asks for "
            f"{realism!r} (--realism); resume with --realism {made[0]}, or use another --out"
        )
    fix = "resume with the first run's --mission and model options, or use another --out"
    mission_file = folder / "mission.json"
    saved = _read_json(mission_file)
    now = _as_json(mission.model_dump(mode="json"))
    if saved is not None and saved != now:
        diff = _differences(saved, now)
        more = f" and {len(diff) - 3} more" if len(diff) > 3 else ""
        raise ConfigError(
            f"{mission_file}: the first run's mission settings differ at {'; '.join(diff[:3])}{more}; {fix}"
        )
    digest = mission_digest(mission)
    stale = [r for r in records if r.get("mission_digest", digest) != digest]
    if stale:
        raise ConfigError(
            f"{folder}: {_n(len(stale), 'record')} made with other mission settings (e.g. "
            f"{stale[0]['episode_id']!r}, an interrupted run with another mission?); {fix}"
        )


def _realism_of(record: dict[str, Any]) -> str:
    """The sensor realism a record was made with (records of ``exact`` carry none)."""
    made = record.get("sensor_realism")
    return str(made.get("preset", "exact")) if isinstance(made, dict) else "exact"


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


class Progress:
    """One status line on stderr: done/total, running SR and SPL, rate and ETA."""

    def __init__(self, agent: str, total: int, stream: Any = sys.stderr) -> None:
        self.agent, self.total, self.stream = agent, total, stream
        self.done = 0
        self.sr = 0.0
        self.spl = 0.0
        self.unfinished = 0
        self.t0 = time.monotonic()

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        m = record.get("metrics") or {}
        self.sr += float(m.get("success", 0.0))
        self.spl += float(m.get("spl", 0.0))
        self.unfinished += record.get("termination") in UNFINISHED
        rate = self.done / max(time.monotonic() - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        width = 24
        fill = int(width * self.done / max(self.total, 1))
        errors = f" errors {self.unfinished}" if self.unfinished else ""
        line = (
            f"\r{self.agent:>20} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
            f"SR {self.sr / self.done:.3f} SPL {self.spl / self.done:.3f}{errors} {rate:.2f} ep/s "
            f"ETA {eta:5.0f}s"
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
    on_start: Callable[[list[AgentPlan]], None] | None = None,
    realism: str = "exact",
) -> BenchResult:
    """Run every agent on every episode (skipping finished records with ``resume``) and summarise.

    Every input is checked (``ConfigError``) before the first episode; errored episodes are recorded
    and counted in the summaries, for the caller to report. Ctrl-C cancels the episodes not started,
    lets the running ones write their records, and reaches the caller as KeyboardInterrupt.
    ``on_start`` sees the plans once every check has passed, before the first episode. ``realism``
    names a ``sim.bench.sensor_realism`` preset (``exact``: the sensors as rendered)."""
    preset(realism)  # an unknown name is a ConfigError before anything runs
    check_run(agents, mission, observer, out_dir)
    require_simulatable(episodes)
    # Every agent's folder is checked before any of them runs.
    plans = [plan_agent(out_dir, a, episodes, mission, observer, resume, realism) for a in agents]
    if on_start is not None:
        on_start(plans)
    deviations = UAV_ON.check_mission(mission)
    for why in deviations:
        print(f"warning: {why}", file=sys.stderr)
    summaries: dict[str, dict[str, Any]] = {}
    for plan in plans:
        agent, todo = plan.agent, plan.todo
        write_json_atomic(out_dir / agent / "mission.json", mission.model_dump(mode="json"))
        t0 = time.monotonic()
        bar = Progress(agent, len(todo)) if progress and todo else None
        args: list[tuple[Any, ...]] = [
            (e, agent, mission, observer, str(episode_path(out_dir, agent, e.episode_id))) for e in todo
        ]
        if realism != "exact":
            args = [(*a, realism) for a in args]
        if workers <= 1 and executor_factory is None:
            with _interrupt_between_episodes() as interrupted:
                for a in args:
                    rec = _run_and_write(*a)
                    if bar:
                        bar.update(rec)
                    if interrupted.is_set():
                        raise KeyboardInterrupt
        else:
            _run_pooled(args, workers, executor_factory, bar)
        wall_s = time.monotonic() - t0
        ids = {e.episode_id for e in episodes}
        records = [r for r in load_records(out_dir, agent) if r["episode_id"] in ids]
        summary = summarize(agent, records, wall_s, episodes_run=len(todo))
        summary["episodes_run"] = len(todo)
        summary["protocol"] = UAV_ON.for_mission(mission).as_dict()
        summary["protocol_deviations"] = deviations
        if realism != "exact":
            summary["sensor_realism"] = realism
        write_json_atomic(out_dir / agent / "summary.json", summary)
        summaries[agent] = summary
    return BenchResult(summaries)


@contextlib.contextmanager
def _interrupt_between_episodes() -> Iterator[threading.Event]:
    """Ctrl-C in a one-process run: the running episode ends and writes its record, as a pool
    worker's does, and the run stops after it; a second Ctrl-C stops at once. Yields the event that
    the first one sets. A KeyboardInterrupt raised wherever the signal lands can hit asyncio's own
    set-up or tear-down of an episode's event loop and leave the loop half closed, whose ``__del__``
    then prints a traceback at exit."""
    interrupted = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield interrupted
        return
    before = signal.getsignal(signal.SIGINT)

    def on_sigint(signum: int, frame: Any) -> None:
        interrupted.set()
        signal.signal(signal.SIGINT, signal.default_int_handler)

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield interrupted
    finally:
        signal.signal(signal.SIGINT, before)


def spawn_pool(workers: int) -> ProcessPoolExecutor:
    """Worker processes for the benchmark (Ctrl-C reaches only the parent)."""
    # Spawned, not forked: a forked child would inherit the parent's GL context and its thread.
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint
    )


def _run_pooled(
    args: Sequence[tuple[Any, ...]],
    workers: int,
    executor_factory: Callable[[int], Executor] | None,
    bar: Progress | None,
) -> None:
    pool = (executor_factory or spawn_pool)(workers)
    futures: list[Future[dict[str, Any]]] = []
    try:
        futures = [pool.submit(_run_and_write, *a) for a in args]
        for fut in as_completed(futures):
            rec = fut.result()
            if bar:
                bar.update(rec)
    except BaseException:
        # Ctrl-C (or a failure here): nothing new starts; the running episodes end and write their
        # records, which a --resume then keeps.
        for fut in futures:
            fut.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def iter_agents(text: str) -> Iterable[str]:
    """The agent names of ``--agent A,B``, each once, in order."""
    return list(dict.fromkeys(a.strip() for a in text.split(",") if a.strip()))
