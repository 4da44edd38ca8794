"""Retained status and the last will: a companion that dies is shown offline by the broker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from companion.telemetry.config import LinkConfig
from companion.telemetry.contract import StatusPayload

from .helpers import collecting, run

CHILD = textwrap.dedent(
    """
    import asyncio, sys
    from companion.telemetry.config import LinkConfig
    from companion.telemetry.publisher import TelemetryPublisher

    async def main():
        pub = TelemetryPublisher(LinkConfig.model_validate_json(sys.argv[1]))
        async with asyncio.TaskGroup() as tg:
            tg.create_task(pub.run())
            await pub.connected.wait()
            print("connected", pub.session_id, flush=True)

    asyncio.run(main())
    """
)


@pytest.mark.mqtt
def test_a_killed_companion_goes_offline_through_its_last_will(link: LinkConfig) -> None:
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, link.model_dump_json()],
        stdout=subprocess.PIPE,
        text=True,
        cwd=os.getcwd(),
    )
    try:
        assert child.stdout is not None
        line = child.stdout.readline().split()
        assert line[:1] == ["connected"], line
        session = line[1]

        async def online_then_killed() -> tuple[StatusPayload, StatusPayload]:
            async with collecting(link) as late_joiner:  # subscribes after the fact: sees the retained one
                await late_joiner.wait_for(lambda: len(late_joiner.of("status")) >= 1)
                first = late_joiner.of("status")[0]
                assert first.retain
                child.send_signal(signal.SIGKILL)
                await late_joiner.wait_for(lambda: len(late_joiner.of("status")) >= 2, timeout_s=10)
                return first.parsed(), late_joiner.of("status")[1].parsed()

        online, will = run(online_then_killed())
    finally:
        child.kill()
        child.wait()
    assert (online.state, online.session_id, online.vehicle_id) == ("online", session, link.vehicle_id)
    assert (will.state, will.reason, will.session_id) == ("offline", "last_will", session)

    async def afterwards() -> StatusPayload:
        async with collecting(link) as observer:
            await observer.wait_for(lambda: len(observer.of("status")) >= 1)
            msg = observer.of("status")[0]
            assert msg.retain
            return msg.parsed()

    assert run(afterwards()).state == "offline"  # retained: whoever looks later sees it too
