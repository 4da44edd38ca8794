"""The flight commands end to end against the simulated autopilot (each test its own process and ports).

The autopilot runs at 5x; missions are a few actions long (a YAML written per test)."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from companion.agent import AeroBeliefAgent, Decision, StepInput
from companion.cli import main as cli_main
from companion.config import MissionConfig
from companion.flight import OUTCOMES, SUMMARY_KEYS, FlightApp, FlightConfig
from companion.planning.context import PlannerContext, PlannerDecision
from companion.telemetry.config import LinkConfig
from companion.types import Action, Pose, TargetCue, TargetSpec
from sim.sitl import (
    DEMO_EPISODE_INDEX,
    SitlProcess,
    autopilot_scene_args,
    free_udp_port,
    place_episode,
    run_sitl_flight,
    split_episode,
)

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
SPEED = 5.0
FLIGHT_TIMEOUT_S = 150
DEMO_TIMEOUT_S = 420
"""150 actions at about 1.3 s each at 3x, take-off and a return-to-launch landing."""
BIG_TARGET_EPISODE_INDEX = 3


def write_mission(path: Path, max_actions: int, **sections: Any) -> Path:
    path.write_text(yaml.safe_dump({"name": path.stem, "actions": {"max_actions": max_actions}, **sections}))
    return path


def aerobelief(*args: str, cwd: Path = REPO, **kwargs: Any) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "companion.cli", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **kwargs,
    )


def only_flight_dir(out: Path) -> Path:
    dirs = [p for p in out.iterdir() if p.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


def jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def tlog(path: Path, kinds: set[str]) -> list[Any]:
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := log.recv_match(type=list(kinds))) is not None:
        out.append(msg)
    return out


def companion_status_texts(path: Path) -> list[str]:
    """The STATUSTEXT the companion sent the autopilot (for the ground station), from the tlog."""
    return [m.text for m in tlog(path, {"STATUSTEXT"}) if m.get_srcComponent() != 1]


def assert_landed_in_tlog(path: Path) -> None:
    kinds = {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "EXTENDED_SYS_STATE", "STATUSTEXT"}
    messages = tlog(path, kinds)
    assert {m.get_type() for m in messages} == kinds
    landed = [m.landed_state for m in messages if m.get_type() == "EXTENDED_SYS_STATE"]
    assert mavlink.MAV_LANDED_STATE_IN_AIR in landed
    texts = [m.text for m in messages if m.get_type() == "STATUSTEXT"]
    assert texts.index("Armed") < texts.index("Landing detected")
    assert texts.index("Landing detected") < texts.index("Disarmed: auto-disarm after landing")
    autopilot = [
        m for m in messages if m.get_type() == "HEARTBEAT" and m.autopilot == mavlink.MAV_AUTOPILOT_PX4
    ]
    assert not autopilot[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def assert_flight_dir(flight: Path) -> dict[str, Any]:
    """Decisions, events, tlog and summary are all there and readable; the summary."""
    summary = json.loads((flight / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert key in summary, key
    assert summary["outcome"] in OUTCOMES
    decisions = jsonl(flight / "decisions.jsonl")
    assert [d["step"] for d in decisions] == list(range(len(decisions)))
    assert summary["decisions"] == len(decisions)
    events = [e["kind"] for e in jsonl(flight / "events.jsonl")]
    assert events[0] == "connected" and events[-1] == "flight_end"
    return summary


# ------------------------------------------------------------------------------------- sitl


def test_sitl_command_flies_a_short_mission_and_writes_the_flight_directory(tmp_path: Path) -> None:
    mission = write_mission(tmp_path / "short.yaml", max_actions=3)
    # Run from another directory with a relative --out: every flight file, the autopilot's tlog
    # included, lands in that flight directory.
    proc = aerobelief("sitl", "--mission", str(mission), "--speed", str(SPEED), "--out", "out", cwd=tmp_path)
    out, _ = proc.communicate(timeout=FLIGHT_TIMEOUT_S)
    assert proc.returncode == 0, out
    flight = only_flight_dir(tmp_path / "out")
    # Progress: the phases, then a line per action with its reason and the distance flown.
    assert "waiting for a heartbeat on udpin://" in out and "taking off…" in out
    steps = [line for line in out.splitlines() if line.startswith("step ")]
    assert len(steps) >= 1 and all("; flown " in line for line in steps), out
    summary = assert_flight_dir(flight)
    episode = split_episode(DEMO_EPISODE_INDEX)
    assert summary["episode_id"] == episode.episode_id and episode.episode_id in out
    assert 1 <= summary["actions"] <= 3 and summary["landing"] == "landed"
    spot = next(e for e in jsonl(flight / "events.jsonl") if e["kind"] == "landing_spot")  # landing: auto
    assert summary["landing_mode"] == ("in place" if spot["clear"] else "return to launch")
    assert summary["collisions"] == 0 and summary["fence_breaches"] == 0
    assert summary["final_distance_m"] is not None and summary["path_length_m"] > 0
    assert 1.0 < summary["real_time_factor"] <= SPEED * 1.1
    assert 0 < summary["mission_wall_s"] < summary["wall_s"]
    assert set(summary["time_share"]) == {"capture", "perception", "decision", "execution", "other"}
    decisions = jsonl(flight / "decisions.jsonl")
    assert all({"pose", "action", "reason", "achieved"} <= set(d) for d in decisions if d["action"] != "stop")
    # The autopilot's own record of the same flight: armed, flown offboard, landed and disarmed.
    assert_landed_in_tlog(flight / "flight.tlog")


def test_the_demo_mission_ends_in_a_verified_stop(tmp_path: Path) -> None:
    """``make demo`` itself (README's first command): the demo episode ends in a verified stop, and
    lands. Not always at the target: the stop passed on a look-alike's claims (10-14 m from the UAV,
    the target 21-41 m away) in 4 of 40 flights on 2026-12-24; success rates are the benchmark's to
    measure."""
    proc = aerobelief(
        "sitl", "--mission", str(REPO / "mission_configs" / "demo.yaml"), "--out", str(tmp_path)
    )
    try:
        # Usually 15 to 35 actions; SITL is not deterministic, and a long search may take all 150.
        out, _ = proc.communicate(timeout=DEMO_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)  # lands and stops its autopilot
        out, _ = proc.communicate(timeout=90)
        raise AssertionError(f"the demo took longer than {DEMO_TIMEOUT_S} s:\n{out}") from None
    assert proc.returncode == 0, out
    summary = assert_flight_dir(only_flight_dir(tmp_path))
    assert summary["episode_id"] == split_episode(DEMO_EPISODE_INDEX).episode_id
    assert summary["termination"] == "stop" and summary["outcome"] in {"success", "failure"}, out
    assert summary["landing"] == "landed" and summary["collisions"] == 0 and summary["fence_breaches"] == 0
    texts = companion_status_texts(only_flight_dir(tmp_path) / "flight.tlog")
    assert texts[0].startswith("AeroBelief: mission start, find ")
    assert "AeroBelief: target verified, stop" in texts


def test_sigint_lands_the_vehicle_and_leaves_complete_logs(tmp_path: Path) -> None:
    mission = write_mission(tmp_path / "long.yaml", max_actions=150, extra={"flight": {"landing": "land"}})
    out_dir = tmp_path / "out"
    proc = aerobelief(
        "sitl",
        "--mission",
        str(mission),
        "--episode-index",
        "0",
        "--speed",
        str(SPEED),
        "--out",
        str(out_dir),
    )
    deadline = time.monotonic() + FLIGHT_TIMEOUT_S
    while True:
        assert proc.poll() is None, proc.communicate()[0]
        decisions = list(out_dir.glob("*/decisions.jsonl"))
        if decisions and len(decisions[0].read_text().splitlines()) >= 2:
            break
        assert time.monotonic() < deadline
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, out  # interrupted, after a clean landing
    flight = only_flight_dir(out_dir)
    summary = assert_flight_dir(flight)
    assert summary["outcome"] == "aborted" and summary["abort_reason"] == "signal SIGINT"
    assert (
        summary["landing"] == "landed" and summary["landing_mode"] == "in place" and summary["actions"] >= 2
    )
    events = [e["kind"] for e in jsonl(flight / "events.jsonl")]
    assert events.index("abort_requested") < events.index("mission_end") < events.index("flight_end")
    assert_landed_in_tlog(flight / "flight.tlog")
    texts = companion_status_texts(flight / "flight.tlog")
    assert texts.index("AeroBelief: abort: signal SIGINT") < texts.index("AeroBelief: mission aborted")
    # ... and the autopilot process is gone (stopped by its PID).
    pid = int((flight / "autopilot.log").read_text().split("sitl[", 1)[1].split("]", 1)[0])
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


# -------------------------------------------------------------------- the safety paths in flight


class AlwaysForward:
    """A planner that always wants to fly on: the backbone must keep it inside the fence."""

    def decide(self, ctx: PlannerContext) -> PlannerDecision:
        return PlannerDecision(Action.FORWARD, "test: always forward")


def test_an_action_that_would_leave_the_fence_is_refused(tmp_path: Path) -> None:
    half_m = 8.0  # one forward step from the start brings the vehicle 3 m from the fence
    base = MissionConfig()
    mission = base.model_copy(
        update={
            "actions": base.actions.model_copy(update={"max_actions": 3}),
            "method": base.method.model_copy(update={"search_half_extent_m": half_m}),
        }
    )
    agent = AeroBeliefAgent(
        mission.method, mission.actions.steps(), 3, planner_factory=lambda: AlwaysForward()
    )
    # A big target: the start height lies inside its preferred band, so altitude regulation leaves
    # the forward proposals to the fence check.
    episode = split_episode(BIG_TARGET_EPISODE_INDEX)
    assert episode.size_class == "big"
    summary = run_sitl_flight(
        mission,
        episode,
        tmp_path,
        speed=SPEED,
        agent=agent,
        config=FlightConfig(landing="rtl"),
        autopilot_params={"RTL_RETURN_ALT": 12.0},
        handle_signals=False,
    )
    assert summary["actions"] == 3 and summary["landing"] == "landed"
    # landing: rtl flew home (the autopilot's origin) and landed there.
    assert summary["landing_mode"] == "return to launch"
    last = tlog(tmp_path / "flight.tlog", {"LOCAL_POSITION_NED"})[-1]
    assert abs(last.x) < 1.5 and abs(last.y) < 1.5 and abs(last.z) < 0.3
    decisions = jsonl(tmp_path / "decisions.jsonl")
    refused = [d for d in decisions if d["proposal"] == "forward" and d["action"] != "forward"]
    assert refused and any("fence" in d["reason"] for d in refused), [d["reason"] for d in decisions]
    assert summary["fence_breaches"] == 0 and summary["autopilot_geofence_reports"] == []
    fence = next(e for e in jsonl(tmp_path / "events.jsonl") if e["kind"] == "geofence_uploaded")
    # The box is centred on the start pose by the estimate, which a noisy estimator puts off home.
    north, east = zip(*fence["vertices_ne"], strict=True)
    assert (max(north) - min(north)) / 2 == pytest.approx(half_m, abs=0.01)
    assert (max(east) - min(east)) / 2 == pytest.approx(half_m, abs=0.01)
    assert max(abs(c) for v in fence["vertices_ne"] for c in v) < half_m + 1.5
    start = decisions[0]["pose"]
    for d in decisions:
        p = d.get("achieved", d["pose"])
        assert max(abs(p["north_m"] - start["north_m"]), abs(p["east_m"] - start["east_m"])) < half_m - 0.9


class StallingAgent:
    """The AeroBelief agent, whose first decision step takes ``stall_s``; records the flight mode then."""

    def __init__(self, inner: AeroBeliefAgent, stall_s: float) -> None:
        self.inner = inner
        self.name = inner.name
        self.stall_s = stall_s
        self.probe: Callable[[], str] = lambda: "?"
        self.mode_in_stall: str | None = None

    @property
    def wants_cue(self) -> bool:
        return self.inner.wants_cue

    def reset(self, target: TargetSpec, start_pose: Pose, cue: TargetCue | None) -> None:
        self.inner.reset(target, start_pose, cue)

    def step(self, inp: StepInput) -> Decision:
        if self.mode_in_stall is None:
            time.sleep(self.stall_s)
            self.mode_in_stall = self.probe()
        return self.inner.step(inp)


def test_a_planner_stall_makes_the_vehicle_hold(tmp_path: Path) -> None:
    base = MissionConfig()
    mission = base.model_copy(update={"actions": base.actions.model_copy(update={"max_actions": 2})})
    agent = StallingAgent(AeroBeliefAgent(mission.method, mission.actions.steps(), 2), stall_s=2.5)

    def watch(app: FlightApp) -> None:
        agent.probe = lambda: app.mavsdk.flight_mode

    summary = run_sitl_flight(
        mission,
        split_episode(DEMO_EPISODE_INDEX),
        tmp_path,
        speed=SPEED,
        agent=agent,
        config=FlightConfig(planner_timeout_s=1.0, landing="land"),
        handle_signals=False,
        on_app=watch,
    )
    assert agent.mode_in_stall == "HOLD"  # PX4's AUTO_LOITER, as MAVSDK names it
    assert summary["planner_stalls"] == 1
    stall = next(e for e in jsonl(tmp_path / "events.jsonl") if e["kind"] == "planner_stall")
    assert stall["timeout_s"] == 1.0
    # The next decision re-entered offboard and flew.
    assert summary["actions"] >= 1 and summary["outcome"] != "error" and summary["landing"] == "landed"
    heartbeats = tlog(tmp_path / "flight.tlog", {"HEARTBEAT"})
    modes = [m.custom_mode for m in heartbeats if m.autopilot == mavlink.MAV_AUTOPILOT_PX4]
    hold, offboard = (4 << 16) | (3 << 24), 6 << 16
    first_hold = modes.index(hold, modes.index(offboard))
    assert offboard in modes[first_hold:]


# ------------------------------------------------------------------------------------------- fly


def test_fly_against_the_simulated_autopilot(tmp_path: Path) -> None:
    index = 5
    mission = write_mission(
        tmp_path / "fly.yaml",
        max_actions=3,
        # landing: auto checks the spot below and returns home when it is not clear; landing in
        # place after three actions came down on scene geometry once in this episode.
        extra={"cameras": {"source": "sim", "episode_index": index}, "flight": {"landing": "auto"}},
    )
    episode = split_episode(index)
    _, frame, _ = place_episode(episode)
    with SitlProcess.start(
        tmp_path / "autopilot.log", speed=SPEED, extra_args=autopilot_scene_args(episode, frame)
    ) as autopilot:
        proc = aerobelief(
            "fly", "--connect", autopilot.url, "--mission", str(mission), "--out", str(tmp_path / "out")
        )
        out, _ = proc.communicate(timeout=FLIGHT_TIMEOUT_S)
    assert proc.returncode == 0, out
    flight = only_flight_dir(tmp_path / "out")
    summary = assert_flight_dir(flight)
    assert summary["runner"] == "fly" and summary["episode_id"] == episode.episode_id
    assert 1 <= summary["actions"] <= 3 and summary["landing"] == "landed"
    assert json.loads((flight / "flight.json").read_text())["connect"] == autopilot.url


def test_sitl_on_a_model_server_with_the_mllm_planner(tmp_path: Path) -> None:
    pytest.importorskip("httpx")
    from vlm.openai_server import Reply, ScriptedServer

    model = "tiny-test-vlm"
    claim = json.dumps(  # a weak claim on every view: it can never stop the mission
        {"match_type": "weak_contextual", "confidence": 0.5, "distance_band": "far",
         "semantic_role": "ambiguous", "stop_ready": True, "scene_categories": ["road"]}
    )  # fmt: skip
    mission = write_mission(tmp_path / "m.yaml", max_actions=2, extra={"flight": {"landing": "land"}})
    with ScriptedServer(model, default=Reply(content=claim)) as server:
        rc = cli_main(
            ["sitl", "--mission", str(mission), "--speed", str(SPEED), "--out", str(tmp_path / "out"),
             "--perception", "openai", "--endpoint", server.url, "--model", model, "--planner", "mllm"]
        )  # fmt: skip
        assert rc == 0 and server.violations == []
        assert len(server.requests) >= 2 * 4  # four views a step, the cue and the planner besides
    flight = only_flight_dir(tmp_path / "out")
    summary = assert_flight_dir(flight)
    assert summary["outcome"] == "failure" and summary["termination"] == "step_limit"
    decisions = jsonl(flight / "decisions.jsonl")
    assert all(d["planner"].startswith("fallback") for d in decisions)  # the planner got no valid action
    assert any(o["match"] == "weak_contextual" for d in decisions for o in d["observations"])


# ---------------------------------------------------------------------------------------- doctor


def test_doctor_ok_on_a_healthy_link_and_fail_on_a_closed_port(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with SitlProcess.start(tmp_path / "autopilot.log", speed=1.0) as autopilot:
        assert cli_main(["doctor", "--connect", autopilot.url, "--timeout", "10"]) == 0
    healthy = capsys.readouterr().out
    assert f"OK   link      autopilot heartbeat on {autopilot.url}" in healthy
    assert "FAIL" not in healthy and "failed" not in healthy and "skipped (cameras, model, broker" in healthy
    closed = f"udpin://0.0.0.0:{free_udp_port()}"
    assert cli_main(["doctor", "--connect", closed, "--timeout", "2"]) == 1
    report = capsys.readouterr().out
    assert f"FAIL link      no autopilot heartbeat on {closed} within 2 s" in report
    assert "-> is the autopilot on and sending to this port?" in report
    assert "1 failed (link)" in report


# ------------------------------------------------------------------------------------------ perf


def test_perf_sitl_reports_the_autopilot_and_a_short_flight(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["perf", "sitl", "--json", "--actions", "2", "--speed", str(SPEED)]) == 0
    perf = json.loads(capsys.readouterr().out)
    assert perf["autopilot"]["realtime_factor"] > 1.0  # JSBSim and the cascade alone, far above 1x
    flight = perf["flight"]
    assert flight["decisions"] >= 1 and flight["mean_step_s"] > 0
    shares = flight["time_share"]
    assert set(shares) == {"capture", "perception", "decision", "execution", "other"}
    assert sum(shares.values()) == pytest.approx(1.0, abs=0.01) and shares["execution"] > 0
    assert {"qualification", "belief", "planner", "backbone"} <= set(flight["decision_ms"])


# ------------------------------------------------------------------------------ ground station


@pytest.mark.mqtt
def test_sitl_with_a_broker_publishes_and_obeys_an_abort_from_the_ground(
    link: LinkConfig, tmp_path: Path
) -> None:
    from mqtt.helpers import KEY, collecting, publish_raw

    from companion.telemetry.commands import sign_command

    mission = write_mission(tmp_path / "m.yaml", max_actions=150, extra={"flight": {"landing": "land"}})
    broker_url = f"mqtt://{link.host}:{link.port}?vehicle_id={link.vehicle_id}"

    async def scenario() -> tuple[int, str, Any]:
        async with collecting(link) as ground:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "companion.cli", "sitl", "--mission", str(mission),
                "--speed", str(SPEED), "--episode-index", "0", "--out", str(tmp_path / "out"),
                "--broker", broker_url,
                cwd=REPO, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
                env={**os.environ, "AEROBELIEF_CMD_KEY": KEY.hex()},
            )  # fmt: skip

            def searching_step(n: int) -> bool:
                return any(
                    m.parsed().phase.value == "searching" and m.parsed().step >= n
                    for m in ground.of("state/mission")
                )

            await ground.wait_for(lambda: searching_step(2), timeout_s=FLIGHT_TIMEOUT_S)
            abort = sign_command(KEY, "abort", link.vehicle_id, issuer="test").to_bytes()
            await publish_raw(link, "cmd/abort", abort)
            out, _ = await asyncio.wait_for(proc.communicate(), 90)
            await ground.wait_for(lambda: any(m.parsed().kind == "mission_end" for m in ground.of("events")))
            return proc.returncode or 0, out.decode(), ground

    code, out, ground = asyncio.run(scenario())
    assert code == 0, out
    summary = assert_flight_dir(only_flight_dir(tmp_path / "out"))
    assert summary["outcome"] == "aborted" and summary["abort_reason"] == "ground station: abort"
    assert summary["landing"] == "landed"
    # QoS 1 is at least once: the same reply may arrive twice.
    replies = {(r.nonce, r.result.value) for r in (m.parsed() for m in ground.of("cmd/abort/reply"))}
    assert len(replies) == 1 and replies.pop()[1] == "accepted"
    assert ground.of("telemetry/pose") and ground.of("state/views") and ground.of("state/belief")
    # Events too are at least once: deduplicate on (session_id, seq).
    events = {(e.session_id, e.seq): e for e in (m.parsed() for m in ground.of("events"))}
    phases = [e.data["to"] for _, e in sorted(events.items()) if e.kind == "phase"]
    assert phases[-2:] == ["landing", "landed"]
