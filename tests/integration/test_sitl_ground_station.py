"""The ground-station link of a real SITL flight: ``aerobelief sitl --broker`` against a mosquitto of the
test's own, through a broker outage mid-flight, and on the page of ``aerobelief gcs`` in headless Chromium.

Episode 0 searches long (a short mission ends at its step limit) and its observer reports strong
semantic claims every few steps, so events keep coming while the vehicle flies."""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import signal
import sys
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from gcs.cdp import Chromium, find_chromium
from gcs.client import get_json
from gcs.test_gcs_cli import gcs_process
from mqtt.fixtures import ExternalBroker
from mqtt.helpers import KEY, Collector, collecting

from companion.config import MissionConfig
from companion.telemetry.broker import MosquittoBroker
from companion.telemetry.config import CommandConfig, LinkConfig
from companion.telemetry.contract import EventPayload, MissionPhase, TargetPart, now_us
from sim.sitl import split_episode

from .test_sitl_flights import (
    FLIGHT_TIMEOUT_S,
    REPO,
    assert_flight_dir,
    jsonl,
    only_flight_dir,
    write_mission,
)

pytestmark = [pytest.mark.sitl, pytest.mark.mqtt, pytest.mark.slow]

EPISODE_INDEX = 0
SPEED = 3.0
"""Slower than the flight tests' 5x: these flights share two cores with a broker, a ground client and
Chromium. (Loaded so, the companion's velocity loop once lagged in sim time and overshot a cleared 5 m
forward by 3.4 m towards a building, at 3x; actions now fly position setpoints that the autopilot
closes itself, ``tests/sitl``'s stall test, and these flights use the default collision margin.)"""


COMPLETED = {"success", "failure", "stopped"}
"""Summary outcomes of a mission that ran to its end (not aborted, no error, no collision)."""
CHROMIUM = find_chromium()


@contextlib.asynccontextmanager
async def sitl_flight(
    mission: Path, out: Path, link: LinkConfig
) -> AsyncIterator[asyncio.subprocess.Process]:
    """``aerobelief sitl`` on episode 0 with the ground-station link, commands keyed with ``KEY``; a
    flight still going when the test leaves (a failed assertion) is ended with SIGINT (it lands)."""
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "companion.cli", "sitl", "--mission", str(mission),
        "--speed", str(SPEED), "--episode-index", str(EPISODE_INDEX), "--out", str(out),
        "--broker", f"{link.url()}?vehicle_id={link.vehicle_id}",
        cwd=REPO, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
        env={**os.environ, CommandConfig().key_env: KEY.hex()},
    )  # fmt: skip
    try:
        yield proc
    finally:
        if proc.returncode is None:
            proc.send_signal(signal.SIGINT)
            try:
                await asyncio.wait_for(proc.communicate(), FLIGHT_TIMEOUT_S)
            except TimeoutError:
                proc.kill()
                await proc.wait()


def unique_events(ground: Collector) -> list[EventPayload]:
    """Events in order of first arrival, each once (QoS 1 delivers at least once)."""
    seen: dict[tuple[str, int], EventPayload] = {}
    for m in ground.of("events"):
        e = m.parsed()
        seen.setdefault((e.session_id, e.seq), e)
    return list(seen.values())


def said_goodbye(ground: Collector) -> bool:
    """The flight's last event and then its clean offline status have arrived."""
    statuses = ground.of("status")
    ended = any(e.kind == "flight_end" for e in unique_events(ground))
    return ended and bool(statuses) and statuses[-1].parsed().reason == "shutdown"


def horizontal_m(a: dict[str, float], b: dict[str, float]) -> float:
    return math.hypot(a["north_m"] - b["north_m"], a["east_m"] - b["east_m"])


def spooled(path: Path) -> list[EventPayload]:
    """The complete lines of a spool another process is appending to."""
    text = path.read_text() if path.exists() else ""
    lines = text.splitlines(keepends=True)
    return [EventPayload.model_validate_json(line) for line in lines if line.endswith("\n")]


# ------------------------------------------------------------------------------ broker outage

OUTAGE_AT_STEP = 3
"""The broker goes down once the ground has seen this many decisions of the search."""
OUTAGE_S = 6.0
"""The broker stays down at least this long (several decision steps at SPEED) and until the flight has
spooled an event it could not send: a claim, a recovery, or at the latest ``mission_end``."""
OUTAGE_MAX_S = 90.0
"""A hang guard: longer than the rest of the mission."""


def test_a_broker_outage_mid_flight_loses_no_events_and_the_mission_completes(
    own_broker: MosquittoBroker, link: LinkConfig, tmp_path: Path
) -> None:
    # The publisher's reconnect backoff capped low, so the flight is back on the broker soon after it is.
    mission = write_mission(
        tmp_path / "m.yaml",
        max_actions=24,
        extra={"telemetry": {"publisher": {"reconnect_max_s": 1.0}}},
    )
    out_dir = tmp_path / "out"

    async def scenario() -> dict[str, Any]:
        async with collecting(link, persistent=True) as ground, sitl_flight(mission, out_dir, link) as proc:

            def searching(n: int) -> bool:
                return any(
                    m.parsed().phase is MissionPhase.SEARCHING and m.parsed().step >= n
                    for m in ground.of("state/mission")
                )

            await ground.wait_for(lambda: searching(OUTAGE_AT_STEP), timeout_s=FLIGHT_TIMEOUT_S)
            spool = only_flight_dir(out_dir) / "spool.jsonl"
            await asyncio.to_thread(own_broker.stop)
            down_us, down_s = now_us(), time.monotonic()
            held: list[EventPayload] = []
            while time.monotonic() - down_s < OUTAGE_S or not held:
                assert time.monotonic() - down_s < OUTAGE_MAX_S, "no event spooled during the outage"
                assert proc.returncode is None, "the flight ended while the broker was down"
                held = [e for e in spooled(spool) if e.timestamp_us >= down_us]
                await asyncio.sleep(0.2)
            up_us, up_s = now_us(), time.monotonic()
            searched_on = not any(e.kind == "mission_end" for e in held)
            await asyncio.to_thread(own_broker.start)
            out, _ = await asyncio.wait_for(proc.communicate(), FLIGHT_TIMEOUT_S)
            await ground.wait_for(lambda: said_goodbye(ground), 10)
            return {
                "code": proc.returncode,
                "out": out.decode(),
                "ground": ground,
                "held": held,
                "window_us": (down_us, up_us),
                "up_s": up_s,
                "searched_on": searched_on,
            }

    r = asyncio.run(scenario())
    assert r["code"] == 0, r["out"]
    flight = only_flight_dir(out_dir)
    summary = assert_flight_dir(flight)
    assert summary["outcome"] in COMPLETED and summary["termination"] in {"step_limit", "stop"}, summary
    assert summary["landing"] == "landed" and summary["error"] is None

    # The flight kept deciding and flying while the broker was down.
    down_us, up_us = r["window_us"]
    decisions = jsonl(flight / "decisions.jsonl")
    in_outage = [d for d in decisions if down_us <= d["timestamp_us"] <= up_us]
    assert len(in_outage) >= 2, [d["timestamp_us"] for d in decisions]
    assert all(horizontal_m(d["pose"], d["achieved"]) > 1.0 for d in in_outage if d["action"] == "forward")
    assert summary["abort_reason"] is None and summary["planner_stalls"] == 0

    ground: Collector = r["ground"]
    events = unique_events(ground)
    # One session, every sequence number from 0 on, none missing; the last is the flight's end.
    assert {e.session_id for e in events} == {events[0].session_id}
    assert [e.seq for e in events] == list(range(len(events)))  # and in order
    assert [e.kind for e in events][-2:] == ["phase", "flight_end"]
    assert "mission_end" in [e.kind for e in events]
    # The events the flight spooled while the broker was down arrived after it came back.
    held_seqs = {e.seq for e in r["held"]}
    assert held_seqs <= {e.seq for e in events}
    first_arrival: dict[int, float] = {}
    for m in ground.of("events"):
        first_arrival.setdefault(m.parsed().seq, m.at_s)
    assert all(first_arrival[s] > r["up_s"] for s in held_seqs)
    made_in_outage = [e for e in events if down_us <= e.timestamp_us <= up_us]
    assert len(made_in_outage) >= len(held_seqs) >= 1
    # The on-disk event log, in order, is in what the ground got (all but ``connected``: it is logged
    # before the link exists), with the same data.
    logged = [(e.pop("kind"), e) for e in jsonl(flight / "events.jsonl")]
    for _, e in logged:
        e.pop("timestamp_us")
    remote = iter((e.kind, e.data) for e in events)
    missing = [(k, d) for k, d in logged if k != "connected" and (k, d) not in remote]
    assert not missing, missing
    assert flight.joinpath("spool.jsonl").stat().st_size == 0  # all acknowledged
    if r["searched_on"]:  # the mission loop's publisher reconnected, and its link telemetry says so
        assert max(m.parsed().reconnects_total for m in ground.of("telemetry/link")) >= 1
    # The last status is the clean goodbye.
    status = ground.of("status")[-1].parsed()
    assert (status.state, status.reason) == ("offline", "shutdown")
    print(
        f"\noutage {(up_us - down_us) / 1e6:.1f} s: {len(in_outage)} decisions, {len(made_in_outage)} events "
        f"made, {len(held_seqs)} spooled then; broker back {'in' if r['searched_on'] else 'after'} the "
        f"search; {len(events)} events delivered in all, "
        f"{len(ground.of('events')) - len(events)} duplicates; {summary['actions']} actions, "
        f"{summary['wall_s']:.1f} s wall"
    )


# ------------------------------------------------------------------------------ the web page

PAGE_SAMPLE = """({
    north_m: gcs.lastPose && gcs.lastPose.north_m,
    east_m: gcs.lastPose && gcs.lastPose.east_m,
    shown_north: document.getElementById('pose-north').textContent,
    shown_east: document.getElementById('pose-east').textContent,
    trajectory: gcs.state.trajectory.length,
    renders: gcs.renders,
    step: document.getElementById('m-step').textContent,
    phase: document.getElementById('m-phase').textContent,
    termination: document.getElementById('m-termination').textContent,
    front_px: document.getElementById('view-front').naturalWidth,
})"""
"""What the page shows: the vehicle marker's pose (as drawn and as printed), the trajectory, the mission."""
PAGE_ACTIONS = 8
SAMPLE_S = 0.25
"""How often the test reads the page."""
PAGE_LAG_S = 10.0
"""After the flight process exits, its final state reaches the page within this."""
TRAJECTORY_TOLERANCE_M = 1.0
"""Each pose an action reached lies this close to a point of the page's trajectory (poses at 10 Hz,
points kept 0.2 m apart)."""


async def page_lag_report(
    proc: asyncio.subprocess.Process,
    samples: list[dict[str, Any]],
    url: str,
    broker: MosquittoBroker | ExternalBroker,
) -> str:
    """Why the page did not show the landing in time: what it showed, what its station holds, what
    the flight said and what the broker logged (it tells a lost message from a slow page)."""
    station = await get_json(url + "api/state")
    mission = station["latest"].get("state/mission")
    events = [(e["seq"], e["kind"], e["data"].get("to")) for e in station["events"][-6:]]
    flight = ""
    if proc.returncode is not None and proc.stdout is not None:
        flight = (await proc.stdout.read()).decode()[-3000:]
    log = broker.log_path.read_text()[-2000:] if isinstance(broker, MosquittoBroker) else ""
    return (
        f"the page did not show 'landed' (flight exit {proc.returncode}); last page sample "
        f"{samples[-1:]}; the station's state/mission {mission}, last events {events}, broker "
        f"connected {station['broker_connected']}\n--- flight output\n{flight}\n--- broker log\n{log}"
    )


def shown_step(text: str) -> int:
    """The step of the page's ``k / max`` mission line."""
    return int(text.split("/")[0])


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian: apt-get install chromium)")
def test_the_gcs_page_shows_a_live_sitl_flight_moving(
    broker: MosquittoBroker | ExternalBroker, link: LinkConfig, tmp_path: Path
) -> None:
    assert CHROMIUM is not None
    mission = write_mission(tmp_path / "m.yaml", max_actions=PAGE_ACTIONS)
    out_dir = tmp_path / "out"

    async def scenario() -> dict[str, Any]:
        env = {**os.environ, CommandConfig().key_env: KEY.hex()}
        async with (
            gcs_process(link, env) as url,
            Chromium(CHROMIUM, tmp_path / "profile", tmp_path / "chromium.log") as browser,
        ):
            page = await browser.open(url)
            await page.wait_for(f"window.gcs && gcs.state.vehicle_id === '{link.vehicle_id}'")
            async with sitl_flight(mission, out_dir, link) as proc:
                samples: list[dict[str, Any]] = []
                deadline = time.monotonic() + FLIGHT_TIMEOUT_S
                while not samples or samples[-1]["phase"] != "landed":
                    if proc.returncode is not None:  # the last state is on its way to the page
                        deadline = min(deadline, time.monotonic() + PAGE_LAG_S)
                    if time.monotonic() >= deadline:
                        pytest.fail(await page_lag_report(proc, samples, url, broker))
                    sample = await page.evaluate(PAGE_SAMPLE)
                    samples.append(sample)
                    if (
                        sample["phase"] == "searching"
                        and shown_step(sample["step"]) >= 2
                        and not (tmp_path / "gcs.png").exists()
                    ):
                        await page.screenshot(tmp_path / "gcs.png")
                    await asyncio.sleep(SAMPLE_S)
                out, _ = await asyncio.wait_for(proc.communicate(), 60)
                await page.screenshot(tmp_path / "gcs-landed.png")
                trajectory = await page.evaluate("gcs.state.trajectory")
        return {"code": proc.returncode, "out": out.decode(), "samples": samples, "trajectory": trajectory}

    r = asyncio.run(scenario())
    assert r["code"] == 0, r["out"]
    flight = only_flight_dir(out_dir)
    summary = assert_flight_dir(flight)
    assert summary["outcome"] in COMPLETED and summary["landing"] == "landed"

    samples: list[dict[str, Any]] = r["samples"]
    flying = [s for s in samples if s["phase"] == "searching" and s["north_m"] is not None]
    assert len(flying) >= 4, samples
    first, last = flying[0], flying[-1]
    # The marker moved with the vehicle (sampled 4 times a second, it may miss the farthest point),
    # and the printed pose is the marker's.
    decisions = jsonl(flight / "decisions.jsonl")
    reached = [d["achieved"] for d in decisions if "achieved" in d]
    went_m = max(horizontal_m(decisions[0]["pose"], a) for a in reached)
    shown_m = max(horizontal_m(first, s) for s in flying)
    assert went_m > 2.0 and shown_m > went_m / 2, (went_m, flying)
    assert all(s["shown_north"] == f"{s['north_m']:.2f}" for s in samples if s["north_m"] is not None)
    assert all(s["shown_east"] == f"{s['east_m']:.2f}" for s in samples if s["east_m"] is not None)
    # The trajectory grows, the map is redrawn, the mission step counts up to the end of the mission.
    trajectory = [s["trajectory"] for s in samples]
    assert trajectory == sorted(trajectory) and last["trajectory"] > first["trajectory"]
    assert samples[-1]["renders"] > first["renders"]
    steps = [shown_step(s["step"]) for s in flying]
    assert steps == sorted(steps) and steps[-1] > steps[0], steps
    end = samples[-1]
    assert shown_step(end["step"]) == summary["actions"] and end["termination"] == summary["termination"]
    assert end["front_px"] > 0  # the camera thumbnails arrived and decoded
    # The page's trajectory is the flight's: it passes every pose the vehicle reached.
    points = [{"north_m": p[0], "east_m": p[1]} for p in r["trajectory"]]
    assert all(min(horizontal_m(a, p) for p in points) < TRAJECTORY_TOLERANCE_M for a in reached)
    for shot in ("gcs.png", "gcs-landed.png"):
        assert (tmp_path / shot).stat().st_size > 10_000
    print(
        f"\npage: {len(samples)} samples, {len(flying)} while searching, steps {steps[0]}..{steps[-1]}, "
        f"trajectory {first['trajectory']} -> {end['trajectory']} points, "
        f"marker moved {shown_m:.1f} m (vehicle {went_m:.1f} m); {summary['wall_s']:.1f} s flight wall"
    )


# ------------------------------------------------------------------------------ take-off and landing


def test_the_ground_sees_the_take_off_and_the_landing_as_they_happen(
    link: LinkConfig, tmp_path: Path
) -> None:
    mission = write_mission(tmp_path / "m.yaml", max_actions=2)
    wall_minus_monotonic_s = time.time() - time.monotonic()

    async def scenario() -> tuple[int | None, str, Collector]:
        async with collecting(link) as ground, sitl_flight(mission, tmp_path / "out", link) as proc:
            out, _ = await asyncio.wait_for(proc.communicate(), FLIGHT_TIMEOUT_S)
            await ground.wait_for(lambda: said_goodbye(ground), 10)
            return proc.returncode, out.decode(), ground

    code, out, ground = asyncio.run(scenario())
    assert code == 0, out
    arrived_us: dict[int, float] = {}
    for m in ground.of("events"):
        arrived_us.setdefault(m.parsed().seq, (m.at_s + wall_minus_monotonic_s) * 1e6)
    phases = {e.data["to"]: e for e in unique_events(ground) if e.kind == "phase"}
    # The ground knew of the take-off while the vehicle climbed, and of the landing while it came down.
    assert arrived_us[phases["takeoff"].seq] < phases["searching"].timestamp_us
    way_down = phases.get("landing") or phases["returning"]  # landing: auto, in place or home
    assert arrived_us[way_down.seq] < phases["landed"].timestamp_us
    poses = [m.parsed() for m in ground.of("telemetry/pose")]
    # Its poses from the ground up and back down again.
    altitudes_m = [p.altitude_agl_m for p in poses]
    assert altitudes_m[0] < 1.0 and max(altitudes_m) > 5.0 and altitudes_m[-1] < 1.0, altitudes_m
    # What it searched for, and its geofence (the search box) before it took off.
    tasks = [(m.at_s, m.parsed()) for m in ground.of("state/task")]
    target = TargetPart.from_spec(split_episode(EPISODE_INDEX).target_spec())
    assert tasks and all(t.target == target for _, t in tasks), tasks
    fenced_at_s, fenced = next((at, t.geofence) for at, t in tasks if t.geofence is not None)
    takeoff_at_s = min(m.at_s for m in ground.of("events") if m.parsed().seq == phases["takeoff"].seq)
    assert fenced_at_s <= takeoff_at_s
    method = MissionConfig().method
    assert (fenced.min_altitude_agl_m, fenced.max_altitude_agl_m) == (
        method.execution.min_altitude_agl_m,
        method.execution.max_altitude_agl_m,
    )
    north = [v.north_m for v in fenced.vertices]
    assert len(north) == 4 and max(north) - min(north) == pytest.approx(2 * method.search_half_extent_m)
