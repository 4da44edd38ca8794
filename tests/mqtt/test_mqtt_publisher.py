"""The publisher never blocks the flight loop and never loses an event, whatever the broker does."""

from __future__ import annotations

import asyncio
import contextlib
import json
import statistics
import time
from pathlib import Path
from typing import Any, cast

import aiomqtt
import pytest

from companion.telemetry.broker import MosquittoBroker
from companion.telemetry.config import LinkConfig, PublisherConfig, TopicRates
from companion.telemetry.contract import (
    EventPayload,
    MissionPayload,
    MissionPhase,
    PosePayload,
    StatusPayload,
    TaskPayload,
    now_us,
)
from companion.telemetry.publisher import TelemetryPublisher, _Outgoing

from .helpers import collecting, run, sample_payloads

FAST_RECONNECT = PublisherConfig(reconnect_min_s=0.05, reconnect_max_s=0.3, shutdown_flush_s=2.0)


def pose(north_m: float) -> PosePayload:
    return PosePayload(
        timestamp_us=now_us(),
        north_m=north_m,
        east_m=0.0,
        down_m=-10.0,
        yaw_deg=0.0,
        altitude_agl_m=10.0,
        armed=True,
        flight_mode="OFFBOARD",
        vehicle_timestamp_us=0,
    )


def event_seqs(messages: list[Any], session_id: str) -> list[int]:
    """Sequence numbers in arrival order, first arrival only (delivery is at least once)."""
    seen: list[int] = []
    for m in messages:
        e = m.parsed()
        assert isinstance(e, EventPayload)
        if e.session_id == session_id and e.seq not in seen:
            seen.append(e.seq)
    return seen


@pytest.mark.mqtt
def test_broker_outage_loses_no_events_and_never_blocks_the_loop(
    own_broker: MosquittoBroker, link: LinkConfig, tmp_path: Path
) -> None:
    spool = tmp_path / "spool.jsonl"
    period_s = 0.02
    phases = {"before": 30, "outage": 40, "after": 30}

    async def scenario() -> dict[str, Any]:
        pub = TelemetryPublisher(link, FAST_RECONNECT, spool)
        step_ms: list[float] = []
        late_ms: list[float] = []
        counter = 0

        async def mission_steps(n: int) -> None:
            nonlocal counter
            for _ in range(n):
                t0 = time.perf_counter()
                pub.publish("telemetry/pose", pose(float(counter)))
                pub.publish_event("detection", {"i": counter}, step=counter)
                step_ms.append((time.perf_counter() - t0) * 1e3)
                counter += 1
                t1 = time.perf_counter()
                await asyncio.sleep(period_s)
                late_ms.append((time.perf_counter() - t1 - period_s) * 1e3)

        async with collecting(link, persistent=True) as ground, asyncio.TaskGroup() as tg:
            runner = tg.create_task(pub.run())
            await asyncio.wait_for(pub.connected.wait(), 5)
            await mission_steps(phases["before"])
            stopping = tg.create_task(asyncio.to_thread(own_broker.stop))
            await mission_steps(phases["outage"])
            await stopping
            pending_during_outage = pub.events_pending
            spooled_lines = len(spool.read_text().splitlines())
            restarted_at = time.monotonic()
            starting = tg.create_task(asyncio.to_thread(own_broker.start))
            await mission_steps(phases["after"])
            await starting
            total = sum(phases.values())
            await ground.wait_for(lambda: len(event_seqs(ground.of("events"), pub.session_id)) == total, 15)
            reconnect_s = time.monotonic() - restarted_at
            await asyncio.wait_for(_until(lambda: pub.events_pending == 0), 5)
            runner.cancel()
        return {
            "seqs": event_seqs(ground.of("events"), pub.session_id),
            "pending_during_outage": pending_during_outage,
            "spooled_lines": spooled_lines,
            "step_ms": step_ms,
            "late_ms": late_ms,
            "connects": pub.stats.connects_total,
            "reconnect_s": reconnect_s,
            "poses": len(ground.of("telemetry/pose")),
        }

    r = run(scenario(), timeout_s=60)
    total = sum(phases.values())
    assert r["seqs"] == list(range(total)), r["seqs"]  # none lost, first arrivals in order
    assert r["pending_during_outage"] > 0 and r["spooled_lines"] >= r["pending_during_outage"], r
    assert r["connects"] >= 2
    assert spool.stat().st_size == 0  # trimmed once everything was acknowledged
    # The flight loop: publishing (including the fsync'd spool append) and the loop's own latency. A
    # blocking reconnect would cost the connect timeout (2 s); the bounds leave room for a busy machine
    # (the typical cost is for a benchmark, not this test: it was 0.7 ms idle, 3.6 ms on a loaded one;
    # one step, with its fsync, took 113 ms in a CI run on 2026-12-24: the bound sits between that and 2 s).
    assert max(r["step_ms"]) < 500.0, r["step_ms"]
    assert statistics.quantiles(r["late_ms"], n=20)[-1] < 25.0, r["late_ms"]
    print(
        f"\noutage: step median {statistics.median(r['step_ms']):.3f} ms max {max(r['step_ms']):.3f} ms; "
        f"loop lateness p95 {statistics.quantiles(r['late_ms'], n=20)[-1]:.2f} ms "
        f"max {max(r['late_ms']):.2f} ms; "
        f"{r['pending_during_outage']} events held during the outage; all {total} delivered "
        f"{r['reconnect_s']:.2f} s after the restart began; {r['poses']} poses received"
    )


async def _until(predicate: Any, polls: int = 500) -> None:
    for _ in range(polls):
        if predicate():
            return
        await asyncio.sleep(0.01)
    raise TimeoutError("condition not met")


@pytest.mark.mqtt
def test_rate_limit_sends_the_first_and_the_newest(link: LinkConfig) -> None:
    cfg = PublisherConfig(rates=TopicRates(pose_hz=4.0))

    async def scenario() -> list[float]:
        pub = TelemetryPublisher(link, cfg)
        async with collecting(link) as ground, asyncio.TaskGroup() as tg:
            runner = tg.create_task(pub.run())
            await asyncio.wait_for(pub.connected.wait(), 5)
            for i in range(10):
                pub.publish("telemetry/pose", pose(float(i)))
                await asyncio.sleep(0.005)
            await asyncio.sleep(0.5)
            runner.cancel()
        return [p.parsed().north_m for p in ground.of("telemetry/pose")]

    assert run(scenario()) == [0.0, 9.0]


def test_a_full_queue_drops_the_oldest_telemetry_but_no_event(tmp_path: Path) -> None:
    cfg = PublisherConfig(telemetry_queue=4, rates=TopicRates(pose_hz=1e9))

    async def scenario() -> TelemetryPublisher:
        pub = TelemetryPublisher(LinkConfig(port=1), cfg, tmp_path / "spool.jsonl")
        for i in range(10):
            pub.publish("telemetry/pose", pose(float(i)))
        for i in range(100):
            pub.publish_event("detection", {"i": i})
        return pub

    pub = run(scenario())
    assert pub.queue_depth == 4 and pub.stats.telemetry_dropped_total == 6
    assert [cast(PosePayload, o.source).north_m for o in pub._telemetry] == [6.0, 7.0, 8.0, 9.0]
    assert pub.events_pending == 100
    assert len((tmp_path / "spool.jsonl").read_text().splitlines()) == 100
    with pytest.raises(ValueError, match="not a telemetry topic"):
        pub.publish("events", pose(0.0))


@pytest.mark.mqtt
def test_spooled_events_survive_a_crash_and_go_out_first(link: LinkConfig, tmp_path: Path) -> None:
    spool = tmp_path / "spool.jsonl"

    async def crashed_run() -> str:
        pub = TelemetryPublisher(link, FAST_RECONNECT, spool)  # never connected, then gone
        for i in range(5):
            pub.publish_event("detection", {"i": i})
        return pub.session_id

    old_session = run(crashed_run())
    with spool.open("a") as f:
        f.write('{"schema_version": 1, "timest')  # a line torn by the crash

    async def next_run() -> tuple[list[int], int, list[Any]]:
        pub = TelemetryPublisher(link, FAST_RECONNECT, spool)
        leftover = pub.events_pending
        async with collecting(link) as ground, asyncio.TaskGroup() as tg:
            runner = tg.create_task(pub.run())
            pub.publish_event("mission_start", {})
            await ground.wait_for(lambda: len(ground.of("events")) >= 6)
            await asyncio.wait_for(_until(lambda: pub.events_pending == 0), 5)
            runner.cancel()
        return (
            event_seqs(ground.of("events"), old_session),
            leftover,
            [m.parsed() for m in ground.of("events")],
        )

    seqs, leftover, events = run(next_run())
    assert leftover == 5 and seqs == [0, 1, 2, 3, 4]
    assert [e.kind for e in events][-1] == "mission_start"
    assert spool.stat().st_size == 0


@pytest.mark.mqtt
def test_clean_exit_says_offline_and_close_delivers_late_events(link: LinkConfig, tmp_path: Path) -> None:
    async def scenario() -> tuple[list[StatusPayload], list[str], bool]:
        pub = TelemetryPublisher(link, FAST_RECONNECT, tmp_path / "spool.jsonl")
        async with collecting(link) as ground:
            async with asyncio.TaskGroup() as tg:
                runner = tg.create_task(pub.run())
                await asyncio.wait_for(pub.connected.wait(), 5)
                pub.publish_event("detection", {})
                await asyncio.sleep(0)
                runner.cancel()
            pub.publish_event(
                "mission_end", {"termination": "stop"}
            )  # as the supervisor does, after its tasks
            delivered = await pub.close()
            await ground.wait_for(lambda: len(ground.of("events")) >= 2)
            statuses = [m.parsed() for m in ground.of("status")]
            kinds = [m.parsed().kind for m in ground.of("events")]
        return statuses, kinds, delivered

    statuses, kinds, delivered = run(scenario())
    assert delivered and kinds == ["detection", "mission_end"]
    assert [(s.state, s.reason) for s in statuses][:2] == [("online", "connected"), ("offline", "shutdown")]


def test_close_without_a_broker_keeps_the_events_spooled(tmp_path: Path) -> None:
    spool = tmp_path / "spool.jsonl"

    async def scenario() -> bool:
        from companion.telemetry.broker import free_tcp_port

        link = LinkConfig(port=free_tcp_port(), timeout_s=0.5)
        pub = TelemetryPublisher(link, PublisherConfig(shutdown_flush_s=1.0), spool)
        pub.publish_event("mission_end", {"termination": "stop"})
        return await pub.close()

    t0 = time.monotonic()
    assert run(scenario()) is False
    assert time.monotonic() - t0 < 2.0
    assert json.loads(spool.read_text())["kind"] == "mission_end"


@pytest.mark.mqtt
def test_a_sign_off_cut_short_leaves_the_final_state_to_close(link: LinkConfig, tmp_path: Path) -> None:
    """The run's last words fail after the events went out (the connection is lost as the final
    ``state/mission`` is sent): ``close`` still delivers that state, retained, and the offline status."""

    def mission(phase: MissionPhase) -> MissionPayload:
        return MissionPayload(timestamp_us=now_us(), phase=phase, step=8, max_steps=8)

    async def scenario() -> tuple[list[MissionPhase], list[int], MissionPhase, bool]:
        pub = TelemetryPublisher(link, FAST_RECONNECT, tmp_path / "spool.jsonl")
        real_send = pub._send
        failed: list[str] = []

        async def connection_lost_on_the_final_state(client: aiomqtt.Client, out: _Outgoing) -> None:
            if out.retain and not failed:
                failed.append(out.topic)
                raise aiomqtt.MqttError("connection lost")
            await real_send(client, out)

        async with collecting(link) as ground:
            async with asyncio.TaskGroup() as tg:
                runner = tg.create_task(pub.run())
                await asyncio.wait_for(pub.connected.wait(), 5)
                pub.publish("state/mission", mission(MissionPhase.LANDING))
                await ground.wait_for(lambda: bool(ground.of("state/mission")))
                pub.publish("state/mission", mission(MissionPhase.LANDED))  # held by the rate limit
                pub.publish_event("flight_end", {})
                pub._send = connection_lost_on_the_final_state  # type: ignore[method-assign]
                runner.cancel()
            delivered = await pub.close()
            await ground.wait_for(lambda: len(ground.of("state/mission")) >= 2)
            phases = [m.parsed().phase for m in ground.of("state/mission")]
            seqs = event_seqs(ground.of("events"), pub.session_id)
        async with collecting(link) as late:  # what a ground station connecting now is told
            await late.wait_for(lambda: bool(late.of("state/mission")))
            retained = late.of("state/mission")[0].parsed().phase
        return phases, seqs, retained, delivered and failed == [pub.topics.of("state/mission")]

    phases, seqs, retained, closed = run(scenario())
    assert closed and seqs == [0]
    assert phases == [MissionPhase.LANDING, MissionPhase.LANDED] and retained == MissionPhase.LANDED


@pytest.mark.mqtt
def test_cancelling_the_publisher_ends_it_while_the_broker_hangs(
    own_broker: MosquittoBroker, link: LinkConfig, tmp_path: Path
) -> None:
    """A broker that stops answering mid-flight (frozen, its connections open) must not keep the
    publisher from ending: the flight waits for it before landing is reported and the process exits.
    Its sign-off and the disconnect then time out; the events stay spooled for the next run."""
    config = PublisherConfig(shutdown_flush_s=1.0)

    async def scenario() -> tuple[float, int]:
        pub = TelemetryPublisher(link, config, tmp_path / "spool.jsonl")
        runner = asyncio.create_task(pub.run())
        await asyncio.wait_for(pub.connected.wait(), 5)
        own_broker.freeze()
        try:
            pub.publish_event("flight_end", {})
            await asyncio.sleep(0.2)
            t0 = time.monotonic()
            runner.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await asyncio.wait_for(runner, config.shutdown_flush_s + link.timeout_s + 5.0)
            return time.monotonic() - t0, pub.events_pending
        finally:
            own_broker.thaw()

    ended_s, pending = run(scenario())
    print(f"ended {ended_s:.2f} s after the cancel")
    assert ended_s < config.shutdown_flush_s + link.timeout_s + 1.0 and pending == 1


@pytest.mark.mqtt
def test_retained_task_is_sent_again_on_every_connection(
    own_broker: MosquittoBroker, link: LinkConfig, tmp_path: Path
) -> None:
    """The target and the geofence reach a station that subscribes after a broker restart that lost
    every retained message; they go out before the events queued with them."""
    task = sample_payloads(link.vehicle_id)["state/task"]
    assert isinstance(task, TaskPayload)

    async def scenario() -> tuple[list[str], list[str]]:
        pub = TelemetryPublisher(link, FAST_RECONNECT)
        pub.publish_event("phase", {"to": "takeoff"})
        pub.publish_retained("state/task", task)
        async with collecting(link) as first, asyncio.TaskGroup() as tg:
            runner = tg.create_task(pub.run())
            await first.wait_for(lambda: bool(first.of("state/task")) and bool(first.of("events")))
            await asyncio.to_thread(own_broker.stop)
            for db in own_broker.workdir.glob("*.db"):
                db.unlink()  # a broker without persistence: the retained task is gone
            await asyncio.to_thread(own_broker.start)
            await asyncio.wait_for(_until(lambda: pub.stats.connects_total >= 2), 10)
            async with collecting(link) as late:
                await late.wait_for(lambda: bool(late.of("state/task")), 5)
            runner.cancel()
        return [m.leaf for m in first.messages if m.leaf != "telemetry/link"], [
            m.parsed().target.name for m in late.of("state/task") if m.retain
        ]

    first_leaves, late_targets = run(scenario(), timeout_s=60)
    assert first_leaves.index("state/task") < first_leaves.index("events")
    assert late_targets == [task.target.name]
    with pytest.raises(ValueError, match="not retained QoS-1 state"):
        TelemetryPublisher(link).publish_retained("state/mission", task)
