"""The written contract (docs/asyncapi.yaml) and the pydantic models agree; every topic round-trips."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import aiomqtt
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from companion.geometry import GridMap
from companion.telemetry.commands import ALLOWED_IN
from companion.telemetry.config import LinkConfig
from companion.telemetry.contract import (
    SPECS_BY_LEAF,
    TOPIC_SPECS,
    BatteryPayload,
    GridImage,
    Topics,
    parse_payload,
    spec_for,
)

from .helpers import collecting, run, sample_payloads

ASYNCAPI = Path(__file__).resolve().parents[2] / "docs" / "asyncapi.yaml"
_KEPT = (
    "type",
    "enum",
    "minimum",
    "maximum",
    "exclusiveMinimum",
    "exclusiveMaximum",
    "pattern",
    "maxLength",
    "minLength",
)


def _resolve(schema: dict[str, Any], root: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        node: Any = root
        for part in schema["$ref"].removeprefix("#/").split("/"):
            node = node[part]
        schema = node
    return schema


def normalise(schema: dict[str, Any], root: dict[str, Any]) -> dict[str, Any]:
    """What both sides must agree on: types, bounds, enums, required, nesting; not prose or titles."""
    schema = _resolve(schema, root)
    out: dict[str, Any] = {}
    options = schema.get("anyOf")
    if options is not None:
        rest = [o for o in options if _resolve(o, root) != {"type": "null"}]
        assert len(rest) == 1, f"only 'X or null' unions are in the contract: {options}"
        out = normalise(rest[0], root)
        out["nullable"] = len(rest) < len(options)
        return out
    for key in _KEPT:
        if key in schema:
            out[key] = schema[key]
    if "const" in schema:
        out["enum"] = [schema["const"]]
    if isinstance(out.get("type"), list):
        types = [t for t in out["type"] if t != "null"]
        out["nullable"] = len(types) < len(out["type"])
        out["type"] = types[0]
    if "properties" in schema:
        out["properties"] = {k: normalise(v, root) for k, v in schema["properties"].items()}
        out["required"] = sorted(schema.get("required", []))
        out["additionalProperties"] = schema.get("additionalProperties", True)
    if "items" in schema:
        out["items"] = normalise(schema["items"], root)
    out.setdefault("nullable", False)
    return out


@pytest.fixture(scope="module")
def asyncapi() -> dict[str, Any]:
    doc: dict[str, Any] = yaml.safe_load(ASYNCAPI.read_text())
    return doc


def _channel_leaves(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    out = {}
    for channel in doc["channels"].values():
        address: str = channel["address"]
        assert address.startswith("aerobelief/{vehicle_id}/"), address
        out[address.removeprefix("aerobelief/{vehicle_id}/")] = channel
    return out


def test_every_topic_of_the_file_has_a_model_and_back(asyncapi: dict[str, Any]) -> None:
    assert asyncapi["asyncapi"].startswith("3.")
    leaves = _channel_leaves(asyncapi)
    assert set(leaves) == set(SPECS_BY_LEAF)


def test_qos_and_retain_match(asyncapi: dict[str, Any]) -> None:
    by_channel = {name: ch for name, ch in asyncapi["channels"].items()}
    leaf_of = {
        name: ch["address"].removeprefix("aerobelief/{vehicle_id}/") for name, ch in by_channel.items()
    }
    seen = set()
    for op in asyncapi["operations"].values():
        leaf = leaf_of[op["channel"]["$ref"].split("/")[-1]]
        binding = op["bindings"]["mqtt"]
        spec = SPECS_BY_LEAF[leaf]
        assert (binding["qos"], binding["retain"]) == (spec.qos, spec.retain), leaf
        seen.add(leaf)
    assert seen == set(SPECS_BY_LEAF)


@pytest.mark.parametrize("spec", TOPIC_SPECS, ids=lambda s: s.leaf)
def test_payload_schema_equals_model(asyncapi: dict[str, Any], spec: Any) -> None:
    channel = _channel_leaves(asyncapi)[spec.leaf]
    (message_ref,) = channel["messages"].values()
    message = _resolve(message_ref, asyncapi)
    written = normalise(message["payload"], asyncapi)
    model_schema = spec.model.model_json_schema()
    assert written == normalise(model_schema, model_schema)


def test_the_admission_table_is_the_one_written_down(asyncapi: dict[str, Any]) -> None:
    written = {name: set(phases) for name, phases in asyncapi["info"]["x-command-admission"].items()}
    assert written == {c.value: {p.value for p in phases} for c, phases in ALLOWED_IN.items()}


def test_sample_payloads_cover_the_contract() -> None:
    samples = sample_payloads("uav1")
    assert {spec_for(leaf).leaf for leaf in samples} == set(SPECS_BY_LEAF)


@pytest.mark.parametrize("bad", [-0.1, 100.01, 150.0])
def test_remaining_percent_is_0_to_100(bad: float) -> None:
    BatteryPayload(timestamp_us=1, remaining_percent=100.0)
    BatteryPayload(timestamp_us=1, remaining_percent=0.0)
    with pytest.raises(ValidationError, match="remaining_percent"):
        BatteryPayload(timestamp_us=1, remaining_percent=bad)


def test_unknown_fields_and_other_schema_versions_are_refused() -> None:
    good = sample_payloads("uav1")["telemetry/pose"].model_dump()
    with pytest.raises(ValidationError):
        parse_payload("telemetry/pose", json.dumps({**good, "speed": 3}))
    with pytest.raises(ValidationError):
        parse_payload("telemetry/pose", json.dumps({**good, "schema_version": 2}))
    with pytest.raises(ValueError, match="no topic"):
        parse_payload("telemetry/wind", b"{}")


@settings(max_examples=40, deadline=None)
@given(
    rows=st.integers(1, 40),
    cols=st.integers(1, 40),
    value_max=st.floats(0.1, 10.0),
    seed=st.integers(0, 2**16),
)
def test_grid_image_round_trip_quantises_within_half_a_step(
    rows: int, cols: int, value_max: float, seed: int
) -> None:
    values = np.random.default_rng(seed).uniform(0.0, value_max, (rows, cols))
    grid = GridMap(3.0, -7.5, 0.5, rows, cols)
    image = GridImage.model_validate_json(GridImage.from_array(values, grid, value_max).model_dump_json())
    back = image.to_array()
    assert back.shape == (rows, cols)
    assert np.max(np.abs(back - values)) <= value_max / 255 / 2 + 1e-5
    g = image.grid_map()
    assert (g.origin_north_m, g.origin_east_m, g.resolution_m, g.shape) == (3.0, -7.5, 0.5, (rows, cols))


@pytest.mark.mqtt
def test_round_trip_of_every_topic_through_the_broker(link: LinkConfig) -> None:
    samples = sample_payloads(link.vehicle_id)
    topics = Topics(link.topic_prefix, link.vehicle_id)

    async def exchange() -> dict[str, Any]:
        async with collecting(link) as got:
            async with aiomqtt.Client(link.host, link.port) as client:
                for leaf, payload in samples.items():
                    spec = spec_for(leaf)
                    await client.publish(topics.of(leaf), payload.to_bytes(), spec.qos, spec.retain)
            await got.wait_for(lambda: {m.leaf for m in got.messages} >= set(samples))
            return {m.leaf: m.parsed() for m in got.messages}

    received = run(exchange())
    for leaf, payload in samples.items():
        assert received[leaf] == payload, leaf


@pytest.mark.mqtt
def test_retained_topics_reach_a_late_subscriber(link: LinkConfig) -> None:
    samples = sample_payloads(link.vehicle_id)
    topics = Topics(link.topic_prefix, link.vehicle_id)

    async def exchange() -> set[str]:
        async with aiomqtt.Client(link.host, link.port) as client:
            for leaf, payload in samples.items():
                spec = spec_for(leaf)
                await client.publish(topics.of(leaf), payload.to_bytes(), spec.qos, spec.retain)
        await asyncio.sleep(0.1)
        async with collecting(link) as got:
            await got.wait_for(lambda: len(got.messages) >= 2)
            await asyncio.sleep(0.2)
            return {m.leaf for m in got.messages if m.retain}

    assert run(exchange()) == {s.leaf for s in TOPIC_SPECS if s.retain}
