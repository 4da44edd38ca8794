"""Ground-station link configuration: broker connection, topic rates, queues, command security, views.

The section lives under ``extra.telemetry`` of a mission YAML (parsed with ``TelemetryConfig``); the
broker can also be given as one URL::

    link = LinkConfig.from_url("mqtts://drone:secret@broker.example:8883", vehicle_id="uav1")
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Self
from urllib.parse import parse_qs, unquote, urlsplit

from pydantic import Field, model_validator

from companion.configbase import StrictModel

_ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"
"""A vehicle id is one MQTT topic level: no '/', '+', '#' and nothing a shell or URL would mangle."""


class TlsConfig(StrictModel):
    """TLS towards the broker (``mqtts://``); paths are PEM files."""

    ca_path: Path | None = None
    """CA bundle that signs the broker's certificate (None: the system store)."""
    cert_path: Path | None = None
    """Client certificate for mutual TLS."""
    key_path: Path | None = None
    """Private key of ``cert_path``."""
    insecure: bool = False
    """Skip the broker hostname check (test brokers with self-signed certificates only)."""

    @model_validator(mode="after")
    def _pair(self) -> TlsConfig:
        if (self.cert_path is None) != (self.key_path is None):
            raise ValueError("tls: cert_path and key_path go together")
        return self


class LinkConfig(StrictModel):
    """Where the broker is and who we are on it."""

    host: str = "127.0.0.1"
    port: int = Field(1883, ge=1, le=65535)
    username: str | None = None
    password: str | None = None
    tls: TlsConfig | None = None
    """None: plain TCP (``mqtt://``); set: TLS (``mqtts://``)."""
    vehicle_id: str = Field("uav1", pattern=_ID_PATTERN)
    """The ``<vehicle_id>`` level of every topic."""
    client_id: str | None = None
    """MQTT client identifier; None: ``aerobelief-<vehicle_id>``."""
    topic_prefix: str = Field("aerobelief", pattern=_ID_PATTERN)
    """The ``<org>`` level of every topic."""
    keepalive_s: int = Field(10, ge=1)
    """MQTT keepalive: the broker fires the last will after about 1.5x this without traffic."""
    timeout_s: float = Field(5.0, gt=0)
    """Connect and QoS-1 acknowledgement timeout."""

    @property
    def identifier(self) -> str:
        return self.client_id or f"aerobelief-{self.vehicle_id}"

    @classmethod
    def from_url(cls, url: str, **overrides: Any) -> Self:
        """``mqtt://[user[:pass]@]host[:port][?vehicle_id=..&client_id=..&ca=..&cert=..&key=..&insecure=1]``.

        ``mqtts://`` turns TLS on (default port 8883). Keyword overrides win over the URL.
        """
        parts = urlsplit(url)
        if parts.scheme not in ("mqtt", "mqtts"):
            raise ValueError(f"broker URL {url!r}: scheme must be mqtt:// or mqtts://")
        if not parts.hostname:
            raise ValueError(f"broker URL {url!r}: no host")
        query = {k: v[-1] for k, v in parse_qs(parts.query).items()}
        known = {"vehicle_id", "client_id", "ca", "cert", "key", "insecure"}
        if unknown := set(query) - known:
            raise ValueError(
                f"broker URL {url!r}: unknown parameter(s) {sorted(unknown)}; known: {sorted(known)}"
            )
        tls: TlsConfig | None = None
        if parts.scheme == "mqtts":
            tls = TlsConfig(
                ca_path=Path(query["ca"]) if "ca" in query else None,
                cert_path=Path(query["cert"]) if "cert" in query else None,
                key_path=Path(query["key"]) if "key" in query else None,
                insecure=query.get("insecure", "0").lower() in ("1", "true", "yes"),
            )
        elif {"ca", "cert", "key", "insecure"} & set(query):
            raise ValueError(f"broker URL {url!r}: TLS parameters need mqtts://")
        fields: dict[str, Any] = {
            "host": parts.hostname,
            "port": parts.port or (8883 if tls else 1883),
            "username": unquote(parts.username) if parts.username else None,
            "password": unquote(parts.password) if parts.password else None,
            "tls": tls,
        }
        fields.update({k: query[k] for k in ("vehicle_id", "client_id") if k in query})
        fields.update(overrides)
        return cls(**fields)

    def url(self, with_password: bool = False) -> str:
        """The URL form (password masked unless asked for): logs and the GCS use it."""
        auth = ""
        if self.username:
            secret = (self.password if with_password else "***") if self.password else None
            auth = self.username + (f":{secret}" if secret else "") + "@"
        scheme = "mqtts" if self.tls else "mqtt"
        return f"{scheme}://{auth}{self.host}:{self.port}"


class TopicRates(StrictModel):
    """Upper publication rates per telemetry/state topic; between two sends the newest sample wins."""

    pose_hz: float = Field(10.0, gt=0)
    """telemetry/pose."""
    battery_hz: float = Field(1.0, gt=0)
    """telemetry/battery."""
    link_hz: float = Field(1.0, gt=0)
    """telemetry/link (the publisher's own queue and connection health)."""
    mission_hz: float = Field(5.0, gt=0)
    """state/mission (retained)."""
    belief_hz: float = Field(0.5, gt=0)
    """state/belief (a PNG of the fused map: the largest payload)."""
    coverage_hz: float = Field(0.5, gt=0)
    """state/coverage."""
    views_hz: float = Field(0.5, gt=0)
    """state/views (four JPEG thumbnails)."""

    def of(self, leaf: str) -> float:
        """The rate of a topic leaf such as ``telemetry/pose``."""
        return float(getattr(self, f"{leaf.rsplit('/', 1)[-1]}_hz"))


class PublisherConfig(StrictModel):
    """The non-blocking publisher: queues, reconnect backoff, shutdown flush."""

    rates: TopicRates = TopicRates()
    telemetry_queue: int = Field(64, ge=1)
    """Telemetry messages waiting for the broker; when full the oldest is dropped (events never are)."""
    reconnect_min_s: float = Field(0.2, gt=0)
    """First reconnect delay after the broker went away."""
    reconnect_max_s: float = Field(5.0, gt=0)
    """Reconnect delays double up to this."""
    reconnect_factor: float = Field(2.0, ge=1)
    """Backoff growth per failed attempt."""
    command_inbox: int = Field(64, ge=1)
    """Received commands waiting for the command handler; more are dropped (and logged)."""
    shutdown_flush_s: float = Field(3.0, ge=0)
    """``close()`` waits at most this long to deliver pending events and the ``offline`` status."""
    grid_resolution_m: float = Field(2.0, gt=0)
    """Coverage maps are published at about this cell size (coarser quadtree levels above it)."""

    @model_validator(mode="after")
    def _ordered(self) -> PublisherConfig:
        if self.reconnect_min_s > self.reconnect_max_s:
            raise ValueError("reconnect_min_s must not exceed reconnect_max_s")
        return self


class CommandConfig(StrictModel):
    """Command authentication (HMAC-SHA256 with a shared key) and admission."""

    key_env: str = "AEROBELIEF_CMD_KEY"
    """Environment variable holding the shared key (hex or text); used when ``key_file`` is None."""
    key_file: Path | None = None
    """File holding the shared key (hex or text, surrounding whitespace ignored)."""
    min_key_bytes: int = Field(16, ge=16)
    """Shorter keys are refused (HMAC-SHA256 wants at least 128 bits)."""
    window_s: float = Field(10.0, gt=0)
    """A command's timestamp must lie within +/- this of the vehicle clock."""
    nonce_cache_size: int = Field(4096, ge=16)
    """Nonces remembered (each for 2x window_s) against replay; when full, new commands are refused."""
    max_payload_bytes: int = Field(2048, ge=256)
    """Bigger command messages are malformed without being parsed."""

    def load_key(self) -> bytes:
        """The shared key from ``key_file`` or ``key_env``; ValueError says what is missing or weak."""
        if self.key_file is not None:
            text = self.key_file.read_text(encoding="utf-8").strip()
            where = str(self.key_file)
        else:
            text = os.environ.get(self.key_env, "").strip()
            where = f"${self.key_env}"
        if not text:
            raise ValueError(f"command key: {where} is empty or unset; commands cannot be authenticated")
        key = bytes.fromhex(text) if re.fullmatch(r"(?:[0-9a-fA-F]{2})+", text) else text.encode()
        if len(key) < self.min_key_bytes:
            raise ValueError(
                f"command key: {where} holds {len(key)} bytes, need at least {self.min_key_bytes}"
            )
        return key


class ViewsConfig(StrictModel):
    """Camera thumbnails for the ground station (state/views) and the flight log."""

    thumbnail_px: int = Field(160, ge=16, le=1024)
    """Longest side of a thumbnail."""
    jpeg_quality: int = Field(70, ge=10, le=100)
    save_to_log: bool = True
    """Also keep each step's thumbnails in the flight log (``views/``) for replay."""


class SamplerConfig(StrictModel):
    """The telemetry sampling side task."""

    pose_hz: float = Field(10.0, gt=0)
    """How often ``vehicle.state()`` is read (publication is further limited by ``rates.pose_hz``)."""
    battery_hz: float = Field(1.0, gt=0)
    state_timeout_s: float = Field(1.0, gt=0)
    """One vehicle read longer than this counts as a failed sample."""


class ReplayConfig(StrictModel):
    """Frame layout of ``replay`` (pixels) and the video rate."""

    map_px: int = Field(600, ge=100)
    """Edge of the square top-down map."""
    view_px: int = Field(200, ge=32)
    """Edge of one camera thumbnail (2x2 beside the map)."""
    margin_px: int = Field(10, ge=0)
    fps: float = Field(4.0, gt=0)
    """Steps per second of the MP4."""
    pad_m: float = Field(10.0, ge=0)
    """World margin around what the map shows."""
    min_span_m: float = Field(40.0, gt=0)
    """Smallest map extent."""
    hotspot_radius_px: int = Field(14, ge=1)
    """Radius of a hotspot of score 1 (scaled by the score)."""


class TelemetryConfig(StrictModel):
    """Everything of the ground-station link; ``extra.telemetry`` of a mission YAML."""

    broker_url: str | None = None
    """Shorthand for ``link`` (``mqtt://user:pass@host:port``); ``link`` fields are then ignored."""
    link: LinkConfig = LinkConfig()
    publisher: PublisherConfig = PublisherConfig()
    commands: CommandConfig = CommandConfig()
    views: ViewsConfig = ViewsConfig()
    sampler: SamplerConfig = SamplerConfig()
    flight_log_fsync: bool = False
    """fsync the flight log after each line (it is always flushed per line)."""

    def resolved_link(self, vehicle_id: str | None = None) -> LinkConfig:
        """``link``, or the one ``broker_url`` describes; ``vehicle_id`` overrides either."""
        over = {"vehicle_id": vehicle_id} if vehicle_id else {}
        if self.broker_url:
            return LinkConfig.from_url(self.broker_url, **over)
        return LinkConfig.model_validate({**self.link.model_dump(), **over}) if over else self.link
