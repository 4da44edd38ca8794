"""The ground-station page in headless Chromium: a moving vehicle moves on the page, maps and views
arrive, and the pause button sends a signed command that the vehicle admits."""

from __future__ import annotations

import asyncio
import contextlib
from pathlib import Path
from typing import Any

import aiomqtt
import pytest
from mqtt.helpers import BOXES, run, sample_payloads, vehicle_side

from companion.telemetry.config import LinkConfig, ViewsConfig
from companion.telemetry.contract import MissionPhase, Topics, ViewsPayload, now_us
from companion.telemetry.recorder import thumbnail
from companion.testing import render_viewset
from companion.types import Pose

from .cdp import Chromium, find_chromium
from .test_gcs_server import station

pytestmark = pytest.mark.mqtt
CHROMIUM = find_chromium()


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (Debian: apt-get install chromium)")
def test_the_page_shows_the_vehicle_moving_and_commands_work(link: LinkConfig, tmp_path: Path) -> None:
    assert CHROMIUM is not None
    topics = Topics(link.topic_prefix, link.vehicle_id)
    samples = sample_payloads(link.vehicle_id)
    views = render_viewset(Pose(0.0, 0.0, -10.0, 0.0), BOXES, size=96)
    thumbs = ViewsPayload(
        timestamp_us=now_us(),
        step=4,
        views=[thumbnail(f.rgb, n, ViewsConfig()) for n, f in views.frames.items()],
    )

    async def fly_north(client: aiomqtt.Client) -> None:
        """A vehicle flying north-east at 10 Hz."""
        for i in range(10_000):
            pose = samples["telemetry/pose"].model_copy(
                update={"timestamp_us": now_us(), "north_m": 0.4 * i, "east_m": 0.1 * i, "yaw_deg": 14.0}
            )
            await client.publish(topics.of("telemetry/pose"), pose.to_bytes())
            await asyncio.sleep(0.1)

    async def scenario() -> dict[str, Any]:
        async with (
            station(link) as url,
            vehicle_side(link, MissionPhase.SEARCHING) as calls,
            aiomqtt.Client(link.host, link.port) as client,
            Chromium(CHROMIUM, tmp_path / "profile", tmp_path / "chromium.log") as browser,
        ):
            for leaf in (
                "state/mission",
                "state/belief",
                "state/coverage",
                "telemetry/battery",
                "telemetry/link",
            ):
                await client.publish(
                    topics.of(leaf), samples[leaf].to_bytes(), retain=leaf == "state/mission"
                )
            await client.publish(topics.of("state/views"), thumbs.to_bytes())
            flying = asyncio.ensure_future(fly_north(client))
            try:
                page = await browser.open(url)
                await page.wait_for(f"window.gcs && gcs.state.vehicle_id === '{link.vehicle_id}'")
                await page.wait_for("gcs.poseCount >= 3")
                first = await page.evaluate(
                    "[gcs.lastPose.north_m, document.getElementById('pose-north').textContent]"
                )
                await asyncio.sleep(0.6)
                second = await page.evaluate(
                    "[gcs.lastPose.north_m, document.getElementById('pose-north').textContent]"
                )
                layers = await page.wait_for(
                    "gcs.layers.belief && gcs.layers.coverage && "
                    "[gcs.layers.belief.grid.rows, gcs.state.trajectory.length, gcs.renders]"
                )
                front = await page.evaluate("document.getElementById('view-front').naturalWidth")
                phase = await page.evaluate("document.getElementById('m-phase').textContent")
                await page.evaluate("document.getElementById('cmd-pause').click()")
                reply = await page.wait_for(
                    "document.getElementById('cmd-result').textContent.includes('accepted') && "
                    "document.getElementById('cmd-result').textContent"
                )
                await page.screenshot(tmp_path / "gcs.png")
            finally:
                flying.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await flying
            return {
                "first": first,
                "second": second,
                "layers": layers,
                "front": front,
                "phase": phase,
                "reply": reply,
                "calls": list(calls),
            }

    r = run(scenario(), timeout_s=60)
    first, second = r["first"], r["second"]
    assert second[0] > first[0] and second[1] != first[1]
    assert f"{second[0]:.2f}" == second[1]
    rows, trajectory_points, renders = r["layers"]
    assert rows == 120 and trajectory_points >= 3 and renders > 0
    assert r["front"] == thumbs.views[0].width_px  # the JPEG thumbnail decoded
    assert r["phase"] == "searching"
    assert r["reply"].startswith("pause: accepted") and r["calls"] == ["pause"]
    assert (tmp_path / "gcs.png").stat().st_size > 10_000
