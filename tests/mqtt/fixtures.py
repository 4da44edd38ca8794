"""Broker fixtures (imported by the conftest of tests/mqtt and tests/gcs).

``AEROBELIEF_TEST_BROKER=mqtt://host:port`` points the tests at an existing broker; otherwise each test
starts its own mosquitto on a free loopback port with a generated config. Each test gets its own
vehicle id, so topics never collide.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from companion.telemetry.broker import MosquittoBroker, find_mosquitto
from companion.telemetry.config import LinkConfig

BROKER_ENV = "AEROBELIEF_TEST_BROKER"


@dataclass(frozen=True)
class ExternalBroker:
    url: str


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[MosquittoBroker | ExternalBroker]:
    if url := os.environ.get(BROKER_ENV):
        yield ExternalBroker(url)
        return
    if find_mosquitto() is None:
        pytest.skip(
            f"mosquitto is not installed (Debian: apt-get install mosquitto) and {BROKER_ENV} is unset"
        )
    with MosquittoBroker(tmp_path / "broker") as b:
        yield b


@pytest.fixture
def own_broker(broker: MosquittoBroker | ExternalBroker) -> MosquittoBroker:
    """A broker this test may stop and restart."""
    if not isinstance(broker, MosquittoBroker):
        pytest.skip(f"needs a broker it can restart; {BROKER_ENV} points at a shared one")
    return broker


@pytest.fixture
def vehicle_id() -> str:
    return f"t{uuid.uuid4().hex[:10]}"


@pytest.fixture
def link(broker: MosquittoBroker | ExternalBroker, vehicle_id: str) -> LinkConfig:
    return LinkConfig.from_url(broker.url, vehicle_id=vehicle_id, keepalive_s=2, timeout_s=2.0)
