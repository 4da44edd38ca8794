"""The link wired into a real mission loop: the supervisor, the AeroBelief agent, a free-space vehicle."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.agent import AeroBeliefAgent
from companion.config import MethodConfig
from companion.mission import MissionOutcome, MissionSettings, MissionSupervisor
from companion.telemetry.broker import free_tcp_port
from companion.telemetry.commands import CommandCallbacks, CommandHandler, CommandVerifier, sign_command
from companion.telemetry.config import CommandConfig, LinkConfig, PublisherConfig, SamplerConfig, TopicRates
from companion.telemetry.contract import BeliefPayload, CoveragePayload, MissionPhase, ViewsPayload
from companion.telemetry.mission_state import MissionState
from companion.telemetry.publisher import TelemetryPublisher
from companion.telemetry.recorder import AgentMaps, FlightLog, MqttRecorder, ViewThumbnailTap
from companion.telemetry.replay import replay
from companion.telemetry.sampler import TelemetrySampler
from companion.types import ActionSteps, Pose

from .helpers import (
    KEY,
    TARGET,
    AnalyticRig,
    FreeSpaceVehicle,
    ScriptedPerception,
    collecting,
    publish_raw,
    read_image,
    run,
)

MAX_ACTIONS = 8
FAST = PublisherConfig(
    reconnect_min_s=0.05,
    reconnect_max_s=0.2,
    rates=TopicRates(pose_hz=50.0, belief_hz=50.0, coverage_hz=50.0, views_hz=50.0, mission_hz=50.0),
)


class TimedRecorder(MqttRecorder):
    """Measures what the recorder costs the flight loop per step."""

    step_ms: list[float]

    def on_step(self, record: dict[str, Any]) -> None:
        t0 = time.perf_counter()
        super().on_step(record)
        self.step_ms.append((time.perf_counter() - t0) * 1e3)


async def fly(link: LinkConfig, flight_dir: Path, commands: Sequence[tuple[int, str]] = ()) -> dict[str, Any]:
    """Fly MAX_ACTIONS steps with the whole link wired; ``commands``: (after step, command name) to send."""
    steps = ActionSteps()
    vehicle = FreeSpaceVehicle(Pose(0.0, 0.0, -10.0, 0.0), steps)
    agent = AeroBeliefAgent(MethodConfig(), steps, MAX_ACTIONS)
    publisher = TelemetryPublisher(link, FAST, flight_dir / "spool.jsonl")
    state = MissionState(publisher, max_steps=MAX_ACTIONS)
    calls: list[str] = []

    def callback(name: str) -> Any:
        async def act() -> None:
            calls.append(name)
            if name == "abort":
                await vehicle.hold()
                supervisor.abort_requested.set()

        return act

    handler = CommandHandler(
        publisher,
        CommandVerifier(KEY, link.vehicle_id, CommandConfig()),
        state,
        CommandCallbacks(**{n: callback(n) for n in ("pause", "resume", "abort", "rtl", "land")}),
    )
    sampler = TelemetrySampler(vehicle, publisher, SamplerConfig(pose_hz=20.0))
    tap = ViewThumbnailTap(AnalyticRig())
    log = FlightLog(flight_dir, meta={"bin_size_m": 10.0, "search_half_extent_m": 50.0})
    recorder = TimedRecorder(publisher, state, inner=[log], maps=AgentMaps(agent, 2.0), views=tap)
    recorder.step_ms = []
    pending = list(commands)

    class CommandingRecorder:
        """Sends the scripted commands from the ground once the mission reaches their step."""

        def on_step(self, record: dict[str, Any]) -> None:
            while pending and record["step"] >= pending[0][0]:
                _, name = pending.pop(0)
                raw = sign_command(KEY, name, link.vehicle_id, issuer="test").to_bytes()
                sends.append(asyncio.ensure_future(publish_raw(link, f"cmd/{name}", raw)))

        def on_event(self, kind: str, data: dict[str, Any]) -> None:
            pass

    sends: list[asyncio.Future[None]] = []
    recorder.inner = (*recorder.inner, CommandingRecorder())
    supervisor = MissionSupervisor(
        vehicle,
        tap,
        ScriptedPerception(),
        agent,
        TARGET,
        MissionSettings(max_actions=MAX_ACTIONS, steps=steps),
        recorder,
        side_tasks=[publisher.run, handler.run, sampler.run],
    )
    state.set_phase(MissionPhase.SEARCHING, "takeoff done")
    t0 = time.perf_counter()
    outcome: MissionOutcome = await supervisor.run()
    wall_s = time.perf_counter() - t0
    delivered = await publisher.close()
    log.close()
    for s in sends:
        s.cancel()
    return {
        "outcome": outcome,
        "calls": calls,
        "delivered": delivered,
        "step_ms": recorder.step_ms,
        "wall_s": wall_s,
        "phase": state.phase,
        "vehicle_calls": vehicle.calls,
    }


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.mqtt
def test_a_mission_publishes_its_state_maps_views_and_events(link: LinkConfig, tmp_path: Path) -> None:
    async def scenario() -> tuple[dict[str, Any], Any]:
        async with collecting(link) as ground:
            result = await fly(link, tmp_path / "flight")
            await ground.wait_for(lambda: any(m.parsed().kind == "mission_end" for m in ground.of("events")))
            return result, ground

    result, ground = run(scenario(), timeout_s=60)
    outcome = result["outcome"]
    assert outcome.termination == "step_limit" and result["delivered"]
    decisions = _lines(tmp_path / "flight" / "decisions.jsonl")
    assert [d["step"] for d in decisions] == list(range(MAX_ACTIONS))
    assert _lines(tmp_path / "flight" / "events.jsonl")[-1]["kind"] == "mission_end"

    missions = [m.parsed() for m in ground.of("state/mission")]
    assert missions[-1].phase is MissionPhase.FINISHED and missions[-1].termination == "step_limit"
    assert missions[-1].step == MAX_ACTIONS
    beliefs = [m.parsed() for m in ground.of("state/belief")]
    assert beliefs and all(isinstance(b, BeliefPayload) for b in beliefs)
    last: BeliefPayload = beliefs[-1]
    fused = last.fused.to_array()
    assert fused.shape == (last.fused.rows, last.fused.cols) and fused.max() > 0.0
    assert last.hotspots, "the exact claims near the box leave hotspots"
    # The hotspots lie ahead (north) of the start, where the claims came from.
    assert all(h.north_m > 0.0 for h in last.hotspots)
    coverage: CoveragePayload = ground.of("state/coverage")[-1].parsed()
    assert 0.0 < coverage.covered_fraction <= 1.0 and coverage.coverage.to_array().max() > 0.0
    views: ViewsPayload = ground.of("state/views")[-1].parsed()
    assert sorted(v.name for v in views.views) == ["down", "front", "left", "right"]
    kinds = [m.parsed().kind for m in ground.of("events")]
    assert "detection" in kinds and kinds[-2:] == ["mission_end", "phase"]  # then: finished
    assert len(ground.of("telemetry/pose")) >= 2
    assert sorted(p.name for p in (tmp_path / "flight" / "views").iterdir())[:4] == [
        "step_0000_down.jpg",
        "step_0000_front.jpg",
        "step_0000_left.jpg",
        "step_0000_right.jpg",
    ]
    print(
        f"\nrecorder on_step: median {np.median(result['step_ms']):.2f} ms "
        f"max {max(result['step_ms']):.2f} ms "
        f"({MAX_ACTIONS} steps, mission wall {result['wall_s']:.2f} s)"
    )


@pytest.mark.mqtt
def test_an_authenticated_abort_from_the_ground_ends_the_mission(link: LinkConfig, tmp_path: Path) -> None:
    async def scenario() -> tuple[dict[str, Any], Any]:
        async with collecting(link) as ground:
            result = await fly(link, tmp_path / "flight", commands=[(1, "resume"), (2, "abort")])
            return result, ground

    result, ground = run(scenario(), timeout_s=60)
    assert result["outcome"].termination == "aborted"
    assert result["calls"] == ["abort"]  # resume was refused: the mission was not paused
    assert "hold" in result["vehicle_calls"]
    replies = {
        m.parsed().command.value: m.parsed()
        for m in ground.of("cmd/resume/reply") + ground.of("cmd/abort/reply")
    }
    assert replies["resume"].result.value == "not_allowed" and replies["abort"].accepted
    assert result["phase"] is MissionPhase.LANDING  # abort = hold, then land (the flight side lands)


def test_the_mission_flies_on_without_a_broker_and_keeps_everything_on_disk(tmp_path: Path) -> None:
    dead = LinkConfig(port=free_tcp_port(), vehicle_id="nobroker", timeout_s=0.3)
    result = run(fly(dead, tmp_path / "flight"), timeout_s=60)
    assert result["outcome"].termination == "step_limit" and not result["delivered"]
    assert len(_lines(tmp_path / "flight" / "decisions.jsonl")) == MAX_ACTIONS
    spooled = _lines(tmp_path / "flight" / "spool.jsonl")
    assert [e["kind"] for e in spooled][-2:] == ["mission_end", "phase"] and [
        e["seq"] for e in spooled
    ] == list(range(len(spooled)))

    frames = replay(tmp_path / "flight", tmp_path / "replay")
    assert len(frames.frames) == MAX_ACTIONS
    first, last = read_image(frames.frames[0]), read_image(frames.frames[-1])
    assert first.shape == last.shape and not np.array_equal(first, last)
