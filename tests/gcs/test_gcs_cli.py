"""``aerobelief gcs`` as a process: it reads the command key from the same variable, in the same forms,
as the vehicle side does, so a button on its page is a command the vehicle admits."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import sys
from collections.abc import AsyncIterator, Mapping
from pathlib import Path

import pytest
from mqtt.helpers import KEY, run, vehicle_side

from companion.telemetry.config import CommandConfig, LinkConfig
from companion.telemetry.contract import MissionPhase

from .client import get_json, request

pytestmark = pytest.mark.mqtt
REPO = Path(__file__).resolve().parents[2]
READY = "ground station at "
"""What ``aerobelief gcs`` prints, with the page URL, once it listens."""
STOP_TIMEOUT_S = 20.0
"""A stopped station exits within this (it closes its broker connection and its pages)."""


@contextlib.asynccontextmanager
async def gcs_process(
    link: LinkConfig,
    env: Mapping[str, str],
    stop: signal.Signals = signal.SIGINT,
    started_ignoring_sigint: bool = False,
) -> AsyncIterator[str]:
    """``aerobelief gcs`` for ``link``'s vehicle on a free port, environment ``env``; yields the page URL
    once the station has the broker. Ends it with ``stop``, which must be a clean exit.

    ``started_ignoring_sigint``: as a background job of a shell script starts (SIG_IGN is inherited)."""

    def ignore_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    station = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "companion.cli", "gcs", "--broker", link.url(),
        "--vehicle-id", link.vehicle_id, "--port", "0",
        cwd=REPO, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT, env=dict(env),
        preexec_fn=ignore_sigint if started_ignoring_sigint else None,
    )  # fmt: skip
    assert station.stdout is not None
    try:
        async with asyncio.timeout(30):
            while READY not in (line := (await station.stdout.readline()).decode()):
                assert line, "aerobelief gcs exited before serving"
            url = line.split(READY, 1)[1].strip()
            while not (await get_json(url + "api/state"))["broker_connected"]:  # noqa: ASYNC110
                await asyncio.sleep(0.05)
        yield url
    finally:
        if station.returncode is None:
            station.send_signal(stop)
        out, _ = await asyncio.wait_for(station.communicate(), STOP_TIMEOUT_S)
    assert station.returncode == 0, out.decode()


def test_the_gcs_command_signs_with_the_hex_key_the_vehicle_reads(
    link: LinkConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(CommandConfig().key_env, KEY.hex())
    assert CommandConfig().load_key() == KEY  # the vehicle's reading of the variable

    async def scenario() -> tuple[int, dict[str, object], list[str]]:
        async with gcs_process(link, os.environ) as url, vehicle_side(link, MissionPhase.SEARCHING) as calls:
            status, _, body = await request(url + "api/command/pause", "POST", {"X-AeroBelief-GCS": "1"})
            return status, json.loads(body), list(calls)

    status, reply, calls = run(scenario(), timeout_s=30)
    assert status == 200 and reply["result"] == "accepted", reply
    assert calls == ["pause"]


@pytest.mark.parametrize(
    ("stop", "started_ignoring_sigint"),
    [(signal.SIGTERM, False), (signal.SIGINT, True)],
    ids=["sigterm", "sigint-in-a-background-job"],
)
def test_the_gcs_command_ends_cleanly_on_a_stop_signal(
    link: LinkConfig, stop: signal.Signals, started_ignoring_sigint: bool
) -> None:
    """A service manager's SIGTERM, and SIGINT to a station a script started in the background (which
    inherits SIGINT ignored: before, such a station never ended), both end it with exit status 0."""

    async def scenario() -> None:
        async with gcs_process(link, os.environ, stop, started_ignoring_sigint) as url:
            assert (await get_json(url + "api/state"))["broker_connected"]

    run(scenario(), timeout_s=STOP_TIMEOUT_S + 30)
