"""The `aerobelief` command line."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
from collections.abc import Coroutine
from pathlib import Path
from typing import Any, NoReturn

from companion.config import ConfigError, MissionConfig, RunFailed, load_mission, parse_config

EXIT_FAILED = 1
"""A run that started but did not do its job."""
EXIT_BAD_INPUT = 2
"""Input that cannot be used; argparse uses 2 for its own errors too."""
EXIT_INTERRUPTED = 130
"""Ctrl-C, after a clean stop (128 + SIGINT, as shells report it)."""
EXIT_TERMINATED = 143
"""SIGTERM, after a clean stop (a flight lands first)."""


def bounded(
    kind: type[int] | type[float], low: float, high: float | None = None, low_open: bool = False
) -> Any:
    """An argparse ``type`` for a number in ``[low, high]`` (``(low, high]`` with ``low_open``)."""

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            kind_name = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind_name}") from None
        if (
            value != value
            or (value <= low if low_open else value < low)
            or (high is not None and value > high)
        ):
            where = f"{'more than' if low_open else 'at least'} {low:g}" + (
                f" and at most {high:g}" if high else ""
            )
            raise argparse.ArgumentTypeError(f"{text} is out of range: give a value {where}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def _mission(path: str | None) -> MissionConfig:
    return load_mission(path) if path else MissionConfig()


def with_model_overrides(mission: MissionConfig, args: argparse.Namespace) -> MissionConfig:
    """Apply ``--perception/--endpoint/--model/--planner`` to a mission config (validated again)."""
    perception = mission.perception.model_dump()
    for key in ("backend", "endpoint", "model"):
        value = getattr(args, "perception" if key == "backend" else key, None)
        if value is not None:
            perception[key] = value
    data = {**mission.model_dump(), "perception": perception}
    if getattr(args, "planner", None) is not None:
        data["planner"] = args.planner
    return parse_config(MissionConfig, data, "command line")


def add_model_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--perception", choices=["sim", "openai", "transformers"], default=None)
    p.add_argument(
        "--endpoint", default=None, help="OpenAI-compatible base URL, e.g. http://127.0.0.1:8000/v1"
    )
    p.add_argument("--model", default=None, help="served model name, or a local checkpoint directory")
    p.add_argument("--planner", choices=["structured", "mllm"], default=None)


def _progress(line: str) -> None:
    """Progress of long work goes to stderr, so stdout stays the result."""
    print(line, file=sys.stderr, flush=True)


def _print_json(data: Any) -> None:
    print(json.dumps(data, indent=2))


def cmd_perf(args: argparse.Namespace) -> int:
    if args.what == "core":
        from companion.perf import perf_core

        pinned = hasattr(os, "sched_setaffinity")
        if pinned:
            cores = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {min(cores)})  # "on one core of this machine"
        try:
            result = perf_core(steps_total=args.steps, progress=_progress)
        finally:
            if pinned:
                os.sched_setaffinity(0, cores)
    elif args.what == "vlm":
        import asyncio

        from companion.perception.backends.perf import perf_vlm

        if not args.endpoint:
            raise ConfigError("perf vlm: give --endpoint URL (an OpenAI-compatible server)")
        result = asyncio.run(perf_vlm(args.endpoint, args.model, n_views=args.views))
    elif args.what == "render":
        from sim.render import RenderConfig, benchmark_render
        from sim.world.generator import generate_scene

        config = RenderConfig(lp_num_threads=args.lp_threads)
        result = benchmark_render(generate_scene(args.seed, None), seconds=args.seconds, config=config)
        result["lp_num_threads"] = os.environ.get("LP_NUM_THREADS", "all cores")
    elif args.what in ("actions", "px4"):
        result = _perf_actions(args)
    elif args.what == "bench":
        from sim.bench.perf import perf_bench

        result = perf_bench(
            episodes=args.episodes,
            workers=args.workers,
            split=args.split,
            agent=args.agent,
            observer=args.observer,
            progress=_progress,
            scaling=args.scaling,
            executor=args.executor,
        )
    else:
        from sim.autopilot.perf import measure_realtime_factor
        from sim.sitl import perf_sitl_flight

        if args.speed is not None and args.speed > 5:
            raise ConfigError(f"perf sitl: --speed {args.speed:g}: the simulated autopilot runs at most 5x")

        result = {
            "autopilot": measure_realtime_factor(),
            "flight": perf_sitl_flight(args.actions, args.episode_index, args.speed or 3.0, _progress),
        }
    if args.json:
        _print_json(result)
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


def _perf_actions(args: argparse.Namespace) -> dict[str, Any]:
    """``perf actions --connect URL``: any autopilot; ``perf px4``: a PX4 SITL started from ``--px4``."""
    import asyncio

    from companion.vehicle.perf import perf_actions

    if args.what == "actions":
        if not args.connect:
            raise ConfigError("perf actions: give --connect URL (the autopilot's MAVSDK connection string)")
        return asyncio.run(perf_actions(args.connect, repeats=args.repeats, progress=_progress))
    from sim.px4sih import Px4Sih, Px4SihError, find_px4_sih

    root = Path(args.px4) if args.px4 else find_px4_sih()
    if root is None or not (root / "px4-sih").is_file():
        raise ConfigError(
            "perf px4: no PX4 SITL folder (one holding the px4-sih script): give --px4 DIR "
            "or set AEROBELIEF_PX4_SIH"
        )
    speed = args.speed or 1.0
    try:
        with Px4Sih(root, instance=args.instance, speed=speed) as px4:
            _progress(f"PX4 SITL (SIH) instance {args.instance} at speed {speed:g}, pid {px4.pid}")
            result = asyncio.run(perf_actions(px4.url, repeats=args.repeats, progress=_progress))
    except Px4SihError as err:
        raise ConfigError(f"perf px4: {err}") from None
    return {"px4": {"folder": str(root), "speed": speed, "instance": args.instance}, **result}


def cmd_episodes(args: argparse.Namespace) -> int:
    from sim.bench.episodes import episode_stats, generate_episodes, read_episodes, write_episodes

    if args.action == "generate":
        eps = generate_episodes(args.count, split=args.split, seed=args.seed)
        try:
            write_episodes(eps, args.out)
        except OSError as err:
            why = err.strerror or err
            raise ConfigError(f"--out {args.out}: cannot write the episode file ({why})") from None
        print(f"wrote {len(eps)} episodes to {args.out}", file=sys.stderr)
        return 0
    res = read_episodes(args.file)  # an unusable file is an EpisodeError naming it
    stats = episode_stats(res.episodes)
    stats["rejected"] = res.rejected
    _print_json(stats)
    return 0


def cmd_world(args: argparse.Namespace) -> int:
    from sim.world.preview import write_preview

    for path in write_preview(args.seed, Path(args.out), kind=args.kind):
        print(path)
    return 0


def _episodes_for(args: argparse.Namespace) -> tuple[list[Any], str]:
    """The episodes ``bench`` runs, and where they come from in words (for the console line)."""
    from sim.bench.checks import require_simulatable
    from sim.bench.episodes import generate_episodes, read_episodes

    if args.episodes:
        res = read_episodes(args.episodes)
        for why in res.rejected:
            print(f"skipped: {why}", file=sys.stderr)
        if not res.episodes:
            raise ConfigError(
                f"--episodes {args.episodes}: none of its {len(res.rejected)} records can be used (see above)"
            )
        # Checked on the whole file: a file bench cannot simulate is refused however it is cut.
        require_simulatable(res.episodes, f"--episodes {args.episodes}")
        episodes = res.episodes[: args.count]
        n, total = len(episodes), len(res.episodes)
        which = f"all {n}" if n == total else f"the first {n} of {total} (--count {args.count})"
        return episodes, f"{which} in {args.episodes}"
    episodes = generate_episodes(args.count, split=args.split, seed=args.seed, workers=args.workers)
    where = f"split {args.split}" if args.split is not None else f"seed {args.seed}"
    return episodes, f"{where}, --count {args.count}"


def cmd_bench(args: argparse.Namespace) -> int:
    from sim.bench.checks import check_run
    from sim.bench.runner import AgentPlan, iter_agents, run_bench

    mission = with_model_overrides(_mission(args.mission), args)
    agents = list(iter_agents(args.agent))
    out = Path(args.out)
    check_run(agents, mission, args.observer, out)  # before generating episodes, which takes a while
    episodes, source = _episodes_for(args)
    executor_factory = None
    if args.executor == "ray":
        from sim.bench.ray_executor import ray_executor_factory

        executor_factory = ray_executor_factory(args.address)

    def started(plans: list[AgentPlan]) -> None:
        # After every check passed, before the first episode: what runs, and what a resume keeps.
        print(
            f"bench: {len(episodes)} episode{'s' * (len(episodes) != 1)} ({source}) for {', '.join(agents)}; "
            f"observer {args.observer}, perception {mission.perception.backend}, "
            f"{args.workers} worker(s) -> {out}",
            file=sys.stderr,
        )
        if args.resume:
            for plan in plans:
                print(f"resuming: {plan.kept} of {len(episodes)} done ({plan.agent})", file=sys.stderr)
        sys.stderr.flush()

    result = run_bench(
        agents,
        episodes,
        out,
        mission,
        workers=args.workers,
        resume=args.resume,
        observer=args.observer,
        executor_factory=executor_factory,
        progress=not args.quiet,
        on_start=started,
        realism=args.realism,
    )
    unfinished: list[tuple[str, dict[str, Any]]] = []
    for name, s in result.summaries.items():
        unfinished += [(name, u) for u in s["unfinished"]]
        failed = f" ({s['errors']} errored, {s['aborted']} aborted)" if s["unfinished"] else ""
        print(
            f"{name}: episodes {s['episodes']} of {len(episodes)}{failed} SR {s['sr']:.3f} "
            f"OSR {s['osr']:.3f} SPL {s['spl']:.3f} collisions {s['collision_rate']:.3f} "
            f"stop precision {s['stop_precision']:.3f} ({s['episodes_per_s']:.2f} episodes/s) "
            f"-> {out / name / 'summary.json'}"
        )
    if unfinished:
        name, first = unfinished[0]
        errors = sum(u["termination"] == "error" for _, u in unfinished)
        why = " ".join(str(first.get("error") or "no reason recorded").split())
        raise RunFailed(
            f"bench: {len(unfinished)} of {len(episodes) * len(agents)} episodes did not finish "
            f"({errors} errored, {len(unfinished) - errors} aborted); first: {name} {first['episode_id']} "
            f"({first['termination']}): {why[:300]}; all are listed under 'unfinished' in the summary.json "
            "files; fix the cause and rerun with --resume to run only those again"
        )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from sim.bench.report import write_report

    report = write_report(Path(args.dir), episodes_to_plot=args.plot_episodes)
    for bad in report.unreadable:
        print(f"warning: skipped {bad}", file=sys.stderr)
    print(report.path)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from sim.bench.export import export_uavon

    res = export_uavon(Path(args.dir), Path(args.out), args.agent)
    for bad in res.unreadable:
        print(f"warning: skipped {bad}", file=sys.stderr)
    print(f"exported {res.tasks} tasks of {args.agent} to {args.out}")
    return 0


def cmd_gcs(args: argparse.Namespace) -> int:
    import asyncio

    from companion.gcs.server import NO_KEY, serve_gcs
    from companion.telemetry.config import CommandConfig

    no_key = ""
    try:
        key: bytes | None = CommandConfig(key_env=args.key_env).load_key()
    except ValueError as err:
        no_key = f"no command key given to `aerobelief gcs`: {str(err).removeprefix('command key: ')}"
        print(f"warning: {no_key}; the command buttons are off", file=sys.stderr)
        key = None
    asyncio.run(
        until_signalled(
            serve_gcs(
                args.broker,
                args.host,
                args.port,
                args.vehicle_id,
                command_key=key,
                no_key_reason=no_key or NO_KEY,
                ready=lambda url: print(f"ground station at {url}", flush=True),
            )
        )
    )
    return 0


async def until_signalled(main: Coroutine[Any, Any, None]) -> None:
    """Run ``main`` until SIGINT or SIGTERM cancels it (a clean exit).

    The handlers are the loop's own, so they hold where the process started with SIGINT ignored, as
    a script's background job does, and a service manager's SIGTERM ends it as cleanly as Ctrl-C."""
    import asyncio
    import signal

    task = asyncio.ensure_future(main)
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, task.cancel)
    try:
        with contextlib.suppress(asyncio.CancelledError):
            await task
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)


def cmd_replay(args: argparse.Namespace) -> int:
    from companion.telemetry.replay import replay

    res = replay(Path(args.flightdir), Path(args.out))
    for bad in res.skipped:
        print(f"warning: skipped {bad}", file=sys.stderr)
    print(f"{len(res.frames)} frames in {args.out}" + (f", video {res.video}" if res.video else ""))
    return 0


def _flight_report(summary: dict[str, Any], flight_dir: Path) -> int:
    dist = summary["final_distance_m"]
    rtf = summary["real_time_factor"]
    print(
        f"{summary.get('episode_id', 'flight')}: {summary['outcome']} ({summary['termination']}) after "
        f"{summary['actions']} actions, distance {'?' if dist is None else f'{dist:.1f} m'}, "
        f"path {summary['path_length_m']:.1f} m, landing: {summary['landing']}, "
        f"{summary['wall_s']:.0f} s wall, real-time factor {'?' if rtf is None else f'{rtf:.2f}'}; "
        f"flight log {flight_dir}"
    )
    if summary.get("error"):
        print(f"error: {summary['error']}", file=sys.stderr)
    if summary["outcome"] == "error":
        return EXIT_FAILED
    # A flight ended by a signal landed cleanly: say so the way a shell reports an interrupted command.
    reason = str(summary.get("abort_reason") or "")
    return {"signal SIGINT": EXIT_INTERRUPTED, "signal SIGTERM": EXIT_TERMINATED}.get(reason, 0)


def cmd_sitl(args: argparse.Namespace) -> int:
    """One dev episode through MAVSDK against the simulated autopilot (JSBSim quadrotor)."""
    from companion.flight import new_flight_dir
    from sim.bench.checks import check_model_backend
    from sim.sitl import DEMO_EPISODE_INDEX, SitlError, run_sitl_flight, split_episode

    mission = with_model_overrides(_mission(args.mission), args)
    check_model_backend(mission)  # packages installed, a server listening: before the autopilot starts
    episode = split_episode(DEMO_EPISODE_INDEX if args.episode_index is None else args.episode_index)
    flight_dir = new_flight_dir(Path(args.out), episode.episode_id)
    print(
        f"{episode.episode_id}: find {episode.true_name} ({episode.size_class.value}: "
        f"{episode.description}); autopilot at {args.speed:g}x, flight log {flight_dir}",
        flush=True,
    )
    try:
        summary = run_sitl_flight(
            mission,
            episode,
            flight_dir,
            speed=args.speed,
            broker_url=args.broker,
            gcs_port=args.gcs_port or None,
            progress=None if args.quiet else _progress,
        )
    except SitlError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return _flight_report(summary, flight_dir)


def cmd_fly(args: argparse.Namespace) -> int:
    """The same application against any autopilot; cameras as the mission's extra.cameras says."""
    import asyncio

    from companion.flight import FlightApp, FlightSetup, cameras_config, flight_config, new_flight_dir
    from sim.bench.checks import check_model_backend

    mission = with_model_overrides(_mission(args.mission), args)
    check_model_backend(mission)  # packages installed, a server listening: before connecting
    url = args.connect or flight_config(mission).vehicle.connection_url
    cams = cameras_config(mission)
    if cams.source == "opencv":  # real cameras (companion.cameras): the mission names the target
        from companion.flight.cameras import fly_with_cameras

        progress = None if args.quiet else _progress
        return _flight_report(*fly_with_cameras(mission, url, Path(args.out), args.broker, progress))
    from sim.bench.runner import make_perception
    from sim.sitl import SimWorld, SitlError, mission_agent, split_episode

    episode = split_episode(cams.episode_index, cams.split)
    with_rgb = args.broker is not None or mission.perception.backend != "sim"
    try:
        world = SimWorld.for_episode(episode, mission, rgb=with_rgb)
    except SitlError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    flight_dir = new_flight_dir(Path(args.out), episode.episode_id)
    try:
        app = FlightApp(
            FlightSetup(
                url=url,
                mission=mission,
                rig=world.rig,
                perception=make_perception(mission, lambda: world.observer),
                agent=mission_agent(mission),
                target=episode.target_spec(),
                flight_dir=flight_dir,
                takeoff_altitude_m=world.start_agl_m,
                start_yaw_deg=episode.start_pose.yaw_deg,
                target_ned=world.target_ned,
                meta={**world.meta(), "runner": "fly"},
                broker_url=args.broker,
                progress=None if args.quiet else _progress,
            )
        )
        summary = asyncio.run(app.run())
    finally:
        world.close()
    return _flight_report(summary, flight_dir)


def cmd_doctor(args: argparse.Namespace) -> int:
    import asyncio

    from companion.doctor import doctor_verdict, run_doctor

    mission = load_mission(args.mission) if args.mission else None
    checks = asyncio.run(
        run_doctor(args.connect, mission, args.broker, args.endpoint, args.model, args.timeout)
    )
    for check in checks:
        print(check.line(), flush=True)
    print(doctor_verdict(checks))
    return EXIT_FAILED if any(c.status == "FAIL" for c in checks) else 0


def cmd_demo(args: argparse.Namespace) -> int:
    """One benchmark episode on the kinematic vehicle: the fastest end-to-end path."""
    from sim.bench.episodes import episode_at
    from sim.bench.runner import episode_path, make_agent, run_episode, write_json_atomic
    from sim.observer.config import load_profile

    mission = _mission(args.mission)
    make_agent(args.agent, mission)  # an unknown name fails here, before any work
    load_profile(args.observer)
    ep = episode_at(args.index, split="dev")
    rec = run_episode(ep, args.agent, mission, args.observer)
    path = episode_path(Path(args.out), args.agent, ep.episode_id)
    write_json_atomic(path, rec)
    m = rec["metrics"]
    print(
        f"{ep.episode_id}: target {ep.true_name} ({ep.size_class.value}) -> {rec['termination']} after "
        f"{rec['steps']} actions, distance {m['distance_to_target_m']:.1f} m, success {bool(m['success'])}, "
        f"SPL {m['spl']:.3f}; record {path}"
    )
    return 0


def _worker_counts(text: str) -> tuple[int, ...]:
    """``1,2,4`` -> (1, 2, 4): increasing positive worker counts."""
    try:
        counts = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        counts = ()
    if not counts or min(counts) < 1 or list(counts) != sorted(set(counts)):
        raise argparse.ArgumentTypeError(f"{text!r}: give increasing worker counts, e.g. 1,2,4")
    return counts


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="aerobelief", description=__doc__)
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", required=True)

    perf = sub.add_parser("perf", help="benchmarks printing JSON")
    perf.add_argument("what", choices=["core", "render", "sitl", "vlm", "actions", "px4", "bench"])
    perf.add_argument("--endpoint", default=None, help="perf vlm: OpenAI-compatible base URL")
    perf.add_argument("--model", default="Qwen/Qwen3-VL-8B-Instruct", help="perf vlm: served model name")
    perf.add_argument("--views", type=bounded(int, 1), default=8, help="perf vlm: number of view requests")
    perf.add_argument("--json", action="store_true")
    perf.add_argument("--steps", type=bounded(int, 1), default=150, help="perf core: decision steps")
    perf.add_argument("--seed", type=int, default=1, help="perf render: scene seed")
    perf.add_argument(
        "--seconds", type=bounded(float, 0, low_open=True), default=2.0, help="perf render: duration"
    )
    perf.add_argument(
        "--lp-threads",
        type=bounded(int, 0),
        default=1,
        help="perf render: Mesa llvmpipe threads unless LP_NUM_THREADS is set (1, as a benchmark "
        "worker uses; 0: all cores)",
    )
    perf.add_argument(
        "--actions", type=bounded(int, 1), default=5, help="perf sitl: actions of the short flight"
    )
    perf.add_argument(
        "--episode-index", type=bounded(int, 0), default=None, help="perf sitl: dev episode flown"
    )
    perf.add_argument(
        "--speed",
        type=bounded(float, 0, 10, low_open=True),
        default=None,
        help="autopilot speed-up (perf sitl: 3, at most 5; perf px4: 1)",
    )
    perf.add_argument("--connect", default=None, help="perf actions: MAVSDK connection string")
    perf.add_argument("--px4", default=None, help="perf px4: PX4 SITL folder (default ../shared/px4-sih)")
    perf.add_argument(
        "--instance", type=bounded(int, 0, 9), default=0, help="perf px4: PX4 instance (ports 14540+i)"
    )
    perf.add_argument(
        "--repeats", type=bounded(int, 1), default=3, help="perf actions/px4: rounds of every action"
    )
    perf.add_argument(
        "--episodes", type=bounded(int, 1), default=20, help="perf bench: the first N episodes of --split"
    )
    perf.add_argument(
        "--workers", type=bounded(int, 1), default=2, help="perf bench: processes of the pooled run"
    )
    perf.add_argument("--split", choices=["dev", "test"], default="dev", help="perf bench: episode split")
    perf.add_argument(
        "--scaling",
        type=_worker_counts,
        default=(),
        help="perf bench: also time the run with each of these worker counts, e.g. 1,2,4",
    )
    perf.add_argument(
        "--executor",
        choices=["process", "ray"],
        default="process",
        help="perf bench --scaling: process pool or a local Ray instance",
    )
    perf.add_argument("--agent", default="aerobelief", help="perf bench: agent")
    perf.add_argument("--observer", default="vlm-realistic", help="perf bench: simulated observer profile")
    perf.set_defaults(func=cmd_perf)

    eps = sub.add_parser("episodes", help="generate or inspect episode sets")
    eps_sub = eps.add_subparsers(dest="action", required=True)
    gen = eps_sub.add_parser("generate", help="write a generated episode set")
    grp = gen.add_mutually_exclusive_group(required=True)
    grp.add_argument("--split", choices=["dev", "test"])
    grp.add_argument("--seed", type=int)
    gen.add_argument("--count", type=bounded(int, 1), required=True, help="episodes to generate")
    gen.add_argument("--out", required=True, help="episode file to write (.json, or .json.gz)")
    st = eps_sub.add_parser("stats", help="UAV-ON distributions of an episode file (ours or UAV-ON's)")
    st.add_argument("file", help="episode file (.json, or .json.gz)")
    eps.set_defaults(func=cmd_episodes)

    world = sub.add_parser("world", help="look at generated scenes")
    world_sub = world.add_subparsers(dest="action", required=True)
    prev = world_sub.add_parser("preview")
    prev.add_argument("--seed", type=int, required=True)
    prev.add_argument("--kind", default=None)
    prev.add_argument("--out", required=True)
    world.set_defaults(func=cmd_world)

    bench = sub.add_parser("bench", help="run agents over episode sets")
    bench.add_argument("--agent", required=True, help="NAME[,NAME...]: method variants and baselines")
    which = bench.add_mutually_exclusive_group(required=True)
    which.add_argument("--split", choices=["dev", "test"], help="a generated split")
    which.add_argument("--seed", type=int, help="generated episodes of any seed")
    which.add_argument("--episodes", help="a file of generated episodes (`episodes generate`)")
    bench.add_argument(
        "--count",
        type=bounded(int, 1),
        default=200,
        help="episodes to run; with --episodes the first COUNT of the file (default: %(default)s)",
    )
    bench.add_argument("--workers", type=bounded(int, 1), default=1, help="episodes run at once (default: 1)")
    bench.add_argument("--out", required=True, help="records go to OUT/<agent>/episodes/")
    bench.add_argument(
        "--resume",
        action="store_true",
        help="keep the finished records in OUT (same episodes, observer and mission) and run the rest",
    )
    bench.add_argument("--observer", default="vlm-realistic", help="simulated observer profile")
    bench.add_argument("--mission", help="mission YAML or packaged name (demo, bench) for method parameters")
    bench.add_argument("--executor", choices=["process", "ray"], default="process")
    bench.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    bench.add_argument("--quiet", action="store_true", help="no progress bar")
    bench.add_argument(
        "--realism",
        choices=["exact", "stereo", "monocular"],
        default="exact",
        help="what the agent's sensors get wrong (sim.bench.sensor_realism): exact (default: rendered "
        "depth, true height and pose), stereo (stereo depth camera: error growing with range, holes, "
        "40 m limit; noisy height; VIO pose drift), monocular (model depth: ~10%% error, 60 m limit)",
    )
    add_model_options(bench)
    bench.set_defaults(func=cmd_bench)

    rep = sub.add_parser("report", help="Markdown report and plots from a bench directory")
    rep.add_argument("dir")
    rep.add_argument("--plot-episodes", type=int, default=3)
    rep.set_defaults(func=cmd_report)

    exp = sub.add_parser("export", help="write records in another harness's layout")
    exp.add_argument("format", choices=["uavon"])
    exp.add_argument("dir")
    exp.add_argument("out")
    exp.add_argument("--agent", default="aerobelief")
    exp.set_defaults(func=cmd_export)

    gcs = sub.add_parser("gcs", help="serve the live ground-station web page from an MQTT broker")
    gcs.add_argument("--broker", required=True, help="mqtt://[user:pass@]HOST:PORT or mqtts://...")
    gcs.add_argument("--vehicle-id", default="uav1")
    gcs.add_argument("--host", default="127.0.0.1")
    gcs.add_argument(
        "--port", type=bounded(int, 0, 65535), default=8080, help="HTTP port of the page (0: any free one)"
    )
    gcs.add_argument("--key-env", default="AEROBELIEF_CMD_KEY", help="env var holding the command HMAC key")
    gcs.set_defaults(func=cmd_gcs)

    rp = sub.add_parser("replay", help="render a flight or benchmark episode as PNG frames (and MP4)")
    rp.add_argument("flightdir", help="a flight directory or an episode record JSON")
    rp.add_argument("--out", required=True)
    rp.set_defaults(func=cmd_replay)

    sitl = sub.add_parser("sitl", help="one dev episode through MAVSDK against the simulated autopilot")
    sitl.add_argument(
        "--mission", default=None, help="mission YAML or packaged name (default: the embedded defaults)"
    )
    sitl.add_argument(
        "--speed", type=bounded(float, 0, 5, low_open=True), default=3.0, help="autopilot physics speed-up"
    )
    sitl.add_argument("--out", default="runs/sitl", help="flight logs go to OUT/<episode>-<time>/")
    sitl.add_argument(
        "--episode-index", type=bounded(int, 0), default=None, help="dev episode (default: the demo's)"
    )
    sitl.add_argument("--broker", default=None, help="ground-station link, mqtt://host:port")
    sitl.add_argument(
        "--gcs-port",
        type=bounded(int, 0, 65535),
        default=0,
        help="also stream MAVLink to QGroundControl here",
    )
    sitl.add_argument("--quiet", action="store_true", help="no line per phase and per action")
    add_model_options(sitl)
    sitl.set_defaults(func=cmd_sitl)

    fly = sub.add_parser("fly", help="one mission against any autopilot (PX4 hardware or SITL)")
    fly.add_argument(
        "--connect",
        default=None,
        help="udpin://0.0.0.0:14540 or serial:///dev/ttyACM0:921600 (default: extra.flight.vehicle)",
    )
    fly.add_argument(
        "--mission", required=True, help="mission YAML or packaged name (extra.cameras, extra.flight)"
    )
    fly.add_argument("--out", default="runs/fly", help="flight logs go to OUT/<name>-<time>/")
    fly.add_argument("--broker", default=None, help="ground-station link, mqtt://host:port")
    fly.add_argument("--quiet", action="store_true", help="no line per phase and per action")
    add_model_options(fly)
    fly.set_defaults(func=cmd_fly)

    doctor = sub.add_parser("doctor", help="check link, cameras, model, broker, renderer, packages")
    doctor.add_argument("--connect", default=None, help="autopilot link to listen on for a heartbeat")
    doctor.add_argument("--mission", default=None, help="mission YAML or packaged name")
    doctor.add_argument("--broker", default=None, help="mqtt://host:port")
    doctor.add_argument("--endpoint", default=None, help="OpenAI-compatible base URL")
    doctor.add_argument("--model", default=None, help="model the endpoint must serve")
    doctor.add_argument(
        "--timeout", type=bounded(float, 0, low_open=True), default=5.0, help="seconds per check"
    )
    doctor.set_defaults(func=cmd_doctor)

    demo = sub.add_parser("demo", help="one dev episode on the kinematic vehicle")
    demo.add_argument("--agent", default="aerobelief", help="agent (method variant or baseline)")
    demo.add_argument("--index", type=bounded(int, 0), default=0, help="dev episode")
    demo.add_argument("--observer", default="vlm-default", help="simulated observer profile")
    demo.add_argument("--mission", default=None, help="mission YAML or packaged name")
    demo.add_argument("--out", default="runs/demo", help="records go to OUT/<agent>/episodes/")
    demo.set_defaults(func=cmd_demo)
    _show_defaults(p)
    return p


class _Parser(argparse.ArgumentParser):
    """Argument errors in one line that names the command's help, not the usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


class _DefaultsFormatter(argparse.HelpFormatter):
    """Help that shows an option's default where it has one and its help does not already say it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if default in (None, False, argparse.SUPPRESS) or "default" in text or action.option_strings == []:
            return text
        return f"{text} (default: %(default)s)" if text else "default: %(default)s"


def _show_defaults(parser: argparse.ArgumentParser) -> None:
    """Every (sub)command's --help shows the defaults of its options."""
    parser.formatter_class = _DefaultsFormatter
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                _show_defaults(child)


def main(argv: list[str] | None = None) -> int:
    """Run one command. A user's mistake ends in one line on stderr and a distinct exit code; a
    traceback only with ``--debug``."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        return int(args.func(args))
    except (KeyboardInterrupt, Exception) as err:
        if args.debug:
            raise
        return _report_error(err)


def _report_error(err: BaseException) -> int:
    """One line on stderr for ``err`` (the first leaf of an exception group), and its exit code."""
    while isinstance(err, BaseExceptionGroup):
        err = err.exceptions[0]
    if isinstance(err, KeyboardInterrupt):
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    what = str(err) or type(err).__name__
    if isinstance(err, ConfigError):
        print(f"error: {what}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not isinstance(err, RunFailed):
        what = f"{type(err).__name__}: {what} (run with --debug for the traceback)"
    print(f"error: {what}", file=sys.stderr)
    return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
