"""Broker credentials and TLS reach the broker as configured (real mosquitto with a password file and a
TLS listener whose certificate is made here)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import aiomqtt
import pytest

from companion.telemetry.broker import MosquittoBroker, find_mosquitto
from companion.telemetry.config import LinkConfig
from companion.telemetry.publisher import make_client

from .helpers import run

pytestmark = [
    pytest.mark.mqtt,
    pytest.mark.skipif(
        find_mosquitto() is None, reason="mosquitto is not installed (apt-get install mosquitto)"
    ),
]


async def can_publish(link: LinkConfig) -> bool:
    try:
        async with make_client(link) as client:
            await client.publish(f"{link.topic_prefix}/{link.vehicle_id}/status", b"{}", qos=1)
        return True
    except aiomqtt.MqttError:
        return False


@pytest.mark.skipif(shutil.which("mosquitto_passwd") is None, reason="mosquitto_passwd missing")
def test_username_and_password_from_the_url(tmp_path: Path) -> None:
    with MosquittoBroker(tmp_path / "b", users={"drone": "s3cret:pw"}) as broker:
        base = f"127.0.0.1:{broker.port}"

        async def attempts() -> list[bool]:
            return [
                await can_publish(LinkConfig.from_url(f"mqtt://drone:s3cret%3Apw@{base}", timeout_s=2)),
                await can_publish(LinkConfig.from_url(f"mqtt://drone:wrong@{base}", timeout_s=2)),
                await can_publish(LinkConfig.from_url(f"mqtt://{base}", timeout_s=2)),
            ]

        assert run(attempts()) == [True, False, False]


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


_EC_KEY = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes")


def _self_signed_ca(pki: Path, name: str, common_name: str) -> None:
    """``pki/<name>.pem`` and its key: a one-day CA certificate."""
    _openssl(
        "req", "-x509", *_EC_KEY, "-keyout", f"{name}.key", "-out", f"{name}.pem",
        "-days", "1", "-subj", f"/CN={common_name}", cwd=pki,
    )  # fmt: skip


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl missing")
def test_tls_checks_the_ca_and_the_hostname(tmp_path: Path) -> None:
    pki = tmp_path / "pki"
    pki.mkdir()
    _self_signed_ca(pki, "ca", "test-ca")
    _openssl(
        "req",
        *_EC_KEY,
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=localhost",
        cwd=pki,
    )
    (pki / "san.ext").write_text("subjectAltName=DNS:localhost\n")
    _openssl(
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.pem",
        "-days",
        "1",
        "-extfile",
        "san.ext",
        cwd=pki,
    )
    _self_signed_ca(pki, "other", "other-ca")
    tls = (pki / "ca.pem", pki / "server.pem", pki / "server.key")
    with MosquittoBroker(tmp_path / "b", tls=tls) as broker:
        port = broker.port

        async def attempts() -> list[bool]:
            return [
                await can_publish(LinkConfig.from_url(broker.url, timeout_s=2)),  # localhost, our CA
                await can_publish(
                    LinkConfig.from_url(f"mqtts://127.0.0.1:{port}?ca={pki}/ca.pem", timeout_s=2)
                ),
                await can_publish(
                    LinkConfig.from_url(f"mqtts://127.0.0.1:{port}?ca={pki}/ca.pem&insecure=1", timeout_s=2)
                ),
                await can_publish(
                    LinkConfig.from_url(f"mqtts://localhost:{port}?ca={pki}/other.pem", timeout_s=2)
                ),
                # plain MQTT to a TLS port: no CONNACK ever comes
                await can_publish(LinkConfig.from_url(f"mqtt://127.0.0.1:{port}", timeout_s=0.3)),
            ]

        # right CA and name; IP not in the certificate; same with the name check off; wrong CA; no TLS
        assert run(attempts()) == [True, False, True, False, False]
