"""Link configuration: broker URLs, TLS, credentials, ids, the command key."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from companion.telemetry.config import CommandConfig, LinkConfig, PublisherConfig, TelemetryConfig, TopicRates


def test_plain_url_with_credentials() -> None:
    link = LinkConfig.from_url("mqtt://drone:s%40cret@broker.local:1884", vehicle_id="uav7")
    assert (link.host, link.port, link.username, link.password) == ("broker.local", 1884, "drone", "s@cret")
    assert link.tls is None and link.vehicle_id == "uav7" and link.identifier == "aerobelief-uav7"
    assert link.url() == "mqtt://drone:***@broker.local:1884"
    assert link.url(with_password=True) == "mqtt://drone:s@cret@broker.local:1884"


def test_tls_url_defaults_to_8883_and_takes_paths() -> None:
    link = LinkConfig.from_url(
        "mqtts://gs.example?ca=/etc/ca.pem&cert=/c.pem&key=/k.pem&client_id=c1&insecure=1"
    )
    assert link.port == 8883 and link.client_id == "c1" and link.identifier == "c1"
    assert link.tls is not None
    assert (link.tls.ca_path, link.tls.cert_path, link.tls.key_path) == (
        Path("/etc/ca.pem"),
        Path("/c.pem"),
        Path("/k.pem"),
    )
    assert link.tls.insecure and link.url() == "mqtts://gs.example:8883"


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("tcp://host:1883", "scheme must be"),
        ("mqtt://", "no host"),
        ("mqtt://host?colour=red", "unknown parameter"),
        ("mqtt://host?ca=/ca.pem", "TLS parameters need mqtts"),
        ("mqtts://host?cert=/c.pem", "cert_path and key_path go together"),
        ("mqtt://host?vehicle_id=a/b", "vehicle_id"),
    ],
)
def test_bad_urls_say_why(url: str, why: str) -> None:
    with pytest.raises((ValueError, ValidationError), match=why):
        LinkConfig.from_url(url)


def test_vehicle_ids_are_one_topic_level() -> None:
    for bad in ("a/b", "a+b", "#", "", "x" * 65):
        with pytest.raises(ValidationError):
            LinkConfig(vehicle_id=bad)


def test_telemetry_section_resolves_url_or_link() -> None:
    cfg = TelemetryConfig.model_validate(
        {"broker_url": "mqtt://10.0.0.2:1999", "publisher": {"rates": {"pose_hz": 5}}}
    )
    assert cfg.resolved_link("uav3").port == 1999 and cfg.resolved_link("uav3").vehicle_id == "uav3"
    assert cfg.publisher.rates.of("telemetry/pose") == 5.0
    plain = TelemetryConfig.model_validate({"link": {"host": "h", "vehicle_id": "v"}})
    assert plain.resolved_link().host == "h" and plain.resolved_link("w").vehicle_id == "w"
    with pytest.raises(ValidationError):
        plain.resolved_link("bad/id")
    with pytest.raises(ValidationError, match=r"unknown|Extra"):
        TelemetryConfig.model_validate({"publisher": {"ratez": {}}})


def test_every_rate_limited_topic_has_a_rate() -> None:
    rates = TopicRates()
    for leaf in (
        "telemetry/pose",
        "telemetry/battery",
        "telemetry/link",
        "state/mission",
        "state/belief",
        "state/coverage",
        "state/views",
    ):
        assert rates.of(leaf) > 0
    with pytest.raises(ValidationError, match="reconnect_min_s"):
        PublisherConfig(reconnect_min_s=10, reconnect_max_s=1)


def test_command_key_from_env_or_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AB_KEY", "00" * 32)
    assert CommandConfig(key_env="AB_KEY").load_key() == bytes(32)
    f = tmp_path / "key"
    f.write_text("a passphrase of some length\n")
    assert CommandConfig(key_file=f).load_key() == b"a passphrase of some length"
    monkeypatch.setenv("AB_KEY", "tooshort")
    with pytest.raises(ValueError, match="need at least 16"):
        CommandConfig(key_env="AB_KEY").load_key()
    monkeypatch.delenv("AB_KEY")
    with pytest.raises(ValueError, match="empty or unset"):
        CommandConfig(key_env="AB_KEY").load_key()
