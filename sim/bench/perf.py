"""`aerobelief perf bench`: benchmark throughput, and where a benchmark step's time goes.

Part A runs the episodes in this process, one at a time, through ``simulate_episode`` with
``StepTimers`` around each mission. The timers wrap the supervisor's collaborators from the outside,
for that episode only: the renderer's ``_render_views`` (timed inside the thread that renders, wall
and ``thread_time``), the simulated camera rig's capture (the thread hand-off is capture less render), the
metric-side ``MeasuringRig`` (its MaxCov quadtree update is its capture less the camera rig's), the
perception calls (the simulated observer, through the failure counter), the agent's step (timed
inside the decision thread, with the agent's own ``timings_ms``), and the vehicle's ``execute``
(the collision query) and ``state``. What a step's wall time holds beyond those parts is the event
loop and the supervisor. cProfile in the main thread would see only the loop waiting on the threads.

Part B times ``run_bench``, the code path of ``aerobelief bench --workers K``, on the same episodes
into a temporary folder, and checks that its records are the ones Part A produced. Part C (with
``scaling``) does the same for each worker count of a list, on the process pool or a local Ray
instance (``aerobelief bench --executor ray``), and reports the efficiency of each added worker.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from companion.agent import Decision, StepInput
from companion.config import MissionConfig
from companion.mission import MissionSupervisor
from companion.types import Pose, ViewSet

PARTS: tuple[str, ...] = (
    "render",
    "render_handoff",
    "coverage_metric",
    "perception",
    "agent_step",
    "decide_handoff",
    "vehicle_execute",
    "vehicle_state",
)
"""The parts of a step, in the order the supervisor runs them; they do not overlap."""


class _TimedRenderer:
    """A renderer's ``_render_views`` timed in the thread that runs it (the backend's own or a
    worker): wall, that thread's CPU time, and the process's CPU time (Mesa's llvmpipe rasterises in
    threads of its own, which the calling thread's CPU time does not see; the event loop and the
    decision thread are idle meanwhile). ``attach`` shadows the method on the instance, ``detach``
    removes the shadow."""

    def __init__(self, renderer: Any) -> None:
        self.renderer = renderer
        self._render = renderer._render_views
        self.last_ms = self.last_cpu_ms = self.last_process_cpu_ms = 0.0

    def _timed(self, *args: Any) -> Any:
        t0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
        try:
            return self._render(*args)
        finally:
            self.last_process_cpu_ms = (time.process_time() - p0) * 1e3
            self.last_cpu_ms = (time.thread_time() - c0) * 1e3
            self.last_ms = (time.perf_counter() - t0) * 1e3

    def attach(self) -> None:
        setattr(self.renderer, "_render_views", self._timed)  # noqa: B010 (an instance's method)

    def detach(self) -> None:
        delattr(self.renderer, "_render_views")


class _TimedCapture:
    """A camera rig whose ``capture`` wall time is kept (``last_ms``); ``on_start`` runs before each
    capture, ``on_end`` after it."""

    def __init__(
        self,
        inner: Any,
        on_start: Callable[[], None] | None = None,
        on_end: Callable[[], None] | None = None,
    ) -> None:
        self.inner = inner
        self.on_start = on_start
        self.on_end = on_end
        self.last_ms = 0.0

    async def capture(self, pose: Pose) -> ViewSet:
        if self.on_start is not None:
            self.on_start()
        t0 = time.perf_counter()
        try:
            views: ViewSet = await self.inner.capture(pose)
            return views
        finally:
            self.last_ms = (time.perf_counter() - t0) * 1e3
            if self.on_end is not None:
                self.on_end()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class _TimedAgent:
    """The agent, its ``step`` timed in the decision thread."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.last_ms = 0.0
        self.last_cpu_ms = 0.0

    def step(self, inp: StepInput) -> Decision:
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            decision: Decision = self.inner.step(inp)
            return decision
        finally:
            self.last_cpu_ms = (time.thread_time() - c0) * 1e3
            self.last_ms = (time.perf_counter() - t0) * 1e3

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class _TimedAsync:
    """An object whose named coroutine methods add their wall time to ``add(part, ms)``."""

    def __init__(self, inner: Any, parts: dict[str, str], add: Callable[[str, float], None]) -> None:
        self.inner = inner
        self._parts = parts
        self._add = add

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self.inner, name)
        part = self._parts.get(name)
        if part is None:
            return attr

        async def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return await attr(*args, **kwargs)
            finally:
                self._add(part, (time.perf_counter() - t0) * 1e3)

        return timed


def _measuring_rig(rig: Any) -> Any:
    """The ``MeasuringRig`` in a chain of rig wrappers (``inner`` attributes)."""
    from sim.bench.runner import MeasuringRig

    while rig is not None and not isinstance(rig, MeasuringRig):
        rig = getattr(rig, "inner", None)
    if rig is None:
        raise ValueError("perf bench: the supervisor's rig holds no MeasuringRig")
    return rig


class StepTimers:
    """Per-step part timings of the missions it is entered around (``simulate_episode(...,
    instrument=timers.attach)``). A step is one decision of the agent: from one capture to the next
    (the first from the mission's start, the last to its end)."""

    def __init__(self) -> None:
        self.steps: list[dict[str, float]] = []
        """Per step: ``step`` (its wall ms), each part's ms, and the CPU ms ``render_cpu`` (the render
        thread's), ``render_process_cpu`` (the process's while rendering), ``agent_cpu``."""
        self.decision_parts: dict[str, list[float]] = {}
        self.render_backend: str | None = None
        self._bucket: dict[str, float] = {}
        self._mark = 0.0

    def _add(self, part: str, ms: float) -> None:
        self._bucket[part] = self._bucket.get(part, 0.0) + ms

    def _flush(self) -> None:
        now = time.perf_counter()
        if self._bucket:
            self.steps.append({"step": (now - self._mark) * 1e3, **self._bucket})
        self._bucket = {}
        self._mark = now

    @contextlib.contextmanager
    def attach(self, supervisor: MissionSupervisor) -> Iterator[None]:
        """Time ``supervisor``'s collaborators while the block runs, then put them back."""
        sup: Any = supervisor
        measuring = _measuring_rig(sup.rig)
        camera = measuring.inner  # the SimCameraRig: it renders off the event loop
        renderer = _TimedRenderer(camera.renderer)
        self.render_backend = type(camera.renderer).__name__
        inner = _TimedCapture(camera)
        captures = 0

        def step_boundary() -> None:
            nonlocal captures
            if captures:  # the first capture is the first step's (the cue's views)
                self._flush()
            captures += 1
            renderer.last_ms = renderer.last_cpu_ms = renderer.last_process_cpu_ms = inner.last_ms = 0.0

        def captured() -> None:
            self._add("render", renderer.last_ms)
            self._add("render_cpu", renderer.last_cpu_ms)
            self._add("render_process_cpu", renderer.last_process_cpu_ms)
            self._add("render_handoff", inner.last_ms - renderer.last_ms)
            self._add("coverage_metric", outer.last_ms - inner.last_ms)

        outer = _TimedCapture(sup.rig, on_start=step_boundary, on_end=captured)
        agent = _TimedAgent(sup.agent)
        saved = {k: getattr(sup, k) for k in ("rig", "perception", "agent", "vehicle")}
        decide = sup._decide

        async def timed_decide(inp: StepInput) -> Decision | None:
            t0 = time.perf_counter()
            agent.last_ms = agent.last_cpu_ms = 0.0
            try:
                decision: Decision | None = await decide(inp)
            finally:
                wall = (time.perf_counter() - t0) * 1e3
                self._add("agent_step", agent.last_ms)
                self._add("agent_cpu", agent.last_cpu_ms)
                self._add("decide_handoff", wall - agent.last_ms)
            if decision is not None:
                for k, v in decision.timings_ms.items():
                    self.decision_parts.setdefault(k, []).append(v)
            return decision

        renderer.attach()
        measuring.inner = inner
        sup.rig = outer
        sup.perception = _TimedAsync(
            sup.perception, {"observe": "perception", "target_cue": "perception"}, self._add
        )
        sup.agent = agent
        sup.vehicle = _TimedAsync(
            sup.vehicle, {"execute": "vehicle_execute", "state": "vehicle_state"}, self._add
        )
        sup._decide = timed_decide
        self._bucket, self._mark = {}, time.perf_counter()
        try:
            yield
        finally:
            self._flush()
            for k, v in saved.items():
                setattr(sup, k, v)
            del sup._decide  # the class's method again
            measuring.inner = camera
            renderer.detach()


def _stats(values: list[float], total: float | None = None) -> dict[str, float]:
    out = {"mean": round(statistics.fmean(values), 3), "median": round(statistics.median(values), 3)}
    if total is not None:
        out["share"] = round(sum(values) / total, 4) if total > 0 else 0.0
    return out


def perf_bench(
    episodes: int = 20,
    workers: int = 2,
    split: str = "dev",
    agent: str = "aerobelief",
    observer: str = "vlm-realistic",
    progress: Callable[[str], None] | None = None,
    mission: MissionConfig | None = None,
    scaling: Sequence[int] = (),
    executor: str = "process",
) -> dict[str, Any]:
    """Episodes/s in one process with the per-part step breakdown (Part A), episodes/s of
    ``run_bench`` with ``workers`` processes (Part B) and, for each count in ``scaling``, with that
    many workers of ``executor`` ("process" or "ray", Part C); see the module's docstring.
    ``mission`` defaults to the one ``aerobelief bench`` runs without ``--mission`` or model options."""
    if executor not in ("process", "ray"):
        raise ValueError(f"perf bench: unknown executor {executor!r} (process or ray)")
    from sim.bench.checks import check_agents
    from sim.bench.episodes import generate_episodes
    from sim.bench.runner import episode_path, run_bench, simulate_episode, to_json
    from sim.observer.config import load_profile

    check_agents([agent])
    load_profile(observer)
    mission = mission or MissionConfig()
    eps = generate_episodes(episodes, split=split)
    say = progress or (lambda line: None)

    timers = StepTimers()
    texts: dict[str, str] = {}
    episode_s: list[float] = []
    steps_before = 0
    for i, ep in enumerate(eps):
        t0 = time.perf_counter()
        sim = simulate_episode(ep, agent, mission, observer, instrument=timers.attach)
        episode_s.append(time.perf_counter() - t0)
        texts[ep.episode_id] = to_json(sim.record)
        new = timers.steps[steps_before:]
        steps_before = len(timers.steps)
        per_step = statistics.fmean(s["step"] for s in new) if new else 0.0
        say(
            f"perf bench: episode {i + 1}/{len(eps)} in one process, {len(new)} steps, "
            f"{per_step:.1f} ms/step, {episode_s[-1]:.2f} s"
        )
    one_s = sum(episode_s)
    steps = timers.steps
    step_ms = [s["step"] for s in steps]
    total_ms = sum(step_ms)
    parts = {p: [s.get(p, 0.0) for s in steps] for p in PARTS}
    unaccounted = [s["step"] - sum(s.get(p, 0.0) for p in PARTS) for s in steps]
    parts_ms = {p: _stats(v, total_ms) for p, v in parts.items()}
    parts_ms["unaccounted"] = _stats(unaccounted, total_ms)
    for part, key, cpu in (
        ("render", "thread_cpu_mean", "render_cpu"),
        ("render", "process_cpu_mean", "render_process_cpu"),
        ("agent_step", "thread_cpu_mean", "agent_cpu"),
    ):
        parts_ms[part][key] = round(statistics.fmean(s.get(cpu, 0.0) for s in steps), 3)
    one_eps = len(eps) / one_s
    one_process = {
        "episodes_per_s": round(one_eps, 4),
        "steps": len(steps),
        "steps_per_s": round(len(steps) / (total_ms / 1e3), 3),
        "step_ms": _stats(step_ms),
        "parts_ms": parts_ms,
        "decision_parts_ms": {k: _stats(v) for k, v in timers.decision_parts.items()},
        # Outside the steps: scene generation, renderer and agent set-up, scoring the record.
        "outside_steps_ms_per_episode": round((one_s * 1e3 - total_ms) / len(eps), 1),
        "render_backend": timers.render_backend,
    }

    def timed_run(k: int, factory: Callable[[int], Any] | None) -> dict[str, Any]:
        """``run_bench`` with ``k`` workers into a temporary folder, its records checked."""
        with tempfile.TemporaryDirectory(prefix="aerobelief-perf-bench-") as tmp:
            out = Path(tmp)
            t0 = time.perf_counter()
            run_bench(
                [agent],
                eps,
                out,
                mission,
                workers=k,
                observer=observer,
                executor_factory=factory,
                progress=False,
            )
            wall_s = time.perf_counter() - t0
            same = all(
                episode_path(out, agent, ep_id).read_text(encoding="utf-8") == text
                for ep_id, text in texts.items()
            )
        return {
            "workers": k,
            "episodes_per_s": round(len(eps) / wall_s, 4),
            "wall_s": round(wall_s, 3),
            "records_identical": same,
        }

    say(f"perf bench: run_bench, {len(eps)} episodes with {workers} worker(s)")
    pooled = timed_run(workers, None)
    pooled["efficiency"] = round(pooled["episodes_per_s"] / (workers * one_eps), 4)
    del pooled["workers"]
    result: dict[str, Any] = {
        "episodes": len(eps),
        "workers": workers,
        "agent": agent,
        "observer": observer,
        "split": split,
        "one_process": one_process,
        "pooled": pooled,
    }
    if scaling:
        factory = None
        if executor == "ray":
            from sim.bench.ray_executor import ray_executor_factory

            factory = ray_executor_factory(None)
        runs = []
        for k in scaling:
            say(f"perf bench: scaling, {len(eps)} episodes with {k} {executor} worker(s)")
            runs.append(timed_run(k, factory))
        base = runs[0]["episodes_per_s"] / runs[0]["workers"]
        for prev, run in zip([None, *runs[:-1]], runs, strict=True):
            # Episodes/s per worker against the first count's, and what each added worker brought.
            run["efficiency"] = round(run["episodes_per_s"] / (run["workers"] * base), 4)
            if prev is not None:
                added = run["workers"] - prev["workers"]
                run["gain_per_added_worker"] = round(
                    (run["episodes_per_s"] - prev["episodes_per_s"]) / (added * base), 4
                )
        result["scaling"] = {"executor": executor, "runs": runs}
    result["machine"] = {
        "cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
    }
    return result
