"""The ground-station link: MQTT contract, non-blocking publisher, authenticated commands, flight log, replay.

Wiring (the flight side provides the vehicle, the callbacks and the supervisor)::

    cfg = TelemetryConfig.model_validate(mission.extra.get("telemetry", {}))
    link = cfg.resolved_link(vehicle_id)
    publisher = TelemetryPublisher(link, cfg.publisher, spool_path=flight_dir / "spool.jsonl")
    state = MissionState(publisher, max_steps=mission.actions.max_actions)
    verifier = CommandVerifier(cfg.commands.load_key(), link.vehicle_id, cfg.commands)
    commands = CommandHandler(publisher, verifier, state,
                              CommandCallbacks(pause=..., resume=..., abort=..., rtl=..., land=...))
    sampler = TelemetrySampler(vehicle, publisher, cfg.sampler)
    tap = ViewThumbnailTap(rig, cfg.views)
    log = FlightLog(flight_dir, meta={"bin_size_m": mission.method.coverage.bins.bin_size_m,
                                      "search_half_extent_m": mission.method.search_half_extent_m})
    maps = AgentMaps(agent, cfg.publisher.grid_resolution_m)
    recorder = MqttRecorder(publisher, state, inner=[log], maps=maps, views=tap,
                            bin_size_m=mission.method.coverage.bins.bin_size_m)
    state.set_phase(MissionPhase.SEARCHING)         # after takeoff (TAKEOFF before it)
    MissionSupervisor(vehicle, tap, perception, agent, target, settings, recorder,
                      side_tasks=[publisher.run, commands.run, sampler.run])
    state.set_phase(MissionPhase.LANDING); ...; state.set_phase(MissionPhase.LANDED)
    await publisher.close()                          # mission_end and the final state, then offline

Pause makes ``MissionState.wait_while_paused()`` block until resume; abort should hold, set the
supervisor's ``abort_requested`` and land once it has returned.
"""

from companion.telemetry.commands import (
    ALLOWED_IN,
    CommandCallbacks,
    CommandHandler,
    CommandVerifier,
    canonical_bytes,
    sign_command,
)
from companion.telemetry.config import (
    CommandConfig,
    LinkConfig,
    PublisherConfig,
    ReplayConfig,
    TelemetryConfig,
    TlsConfig,
    TopicRates,
)
from companion.telemetry.contract import SCHEMA_VERSION, TOPIC_SPECS, MissionPhase, Topics, parse_payload
from companion.telemetry.mission_state import MissionState
from companion.telemetry.publisher import TelemetryPublisher
from companion.telemetry.recorder import AgentMaps, FlightLog, MqttRecorder, ViewThumbnailTap
from companion.telemetry.replay import ReplayResult, replay
from companion.telemetry.sampler import BatteryReading, TelemetrySampler

__all__ = [
    "ALLOWED_IN",
    "SCHEMA_VERSION",
    "TOPIC_SPECS",
    "AgentMaps",
    "BatteryReading",
    "CommandCallbacks",
    "CommandConfig",
    "CommandHandler",
    "CommandVerifier",
    "FlightLog",
    "LinkConfig",
    "MissionPhase",
    "MissionState",
    "MqttRecorder",
    "PublisherConfig",
    "ReplayConfig",
    "ReplayResult",
    "TelemetryConfig",
    "TelemetryPublisher",
    "TelemetrySampler",
    "TlsConfig",
    "TopicRates",
    "Topics",
    "ViewThumbnailTap",
    "canonical_bytes",
    "parse_payload",
    "replay",
    "sign_command",
]
