"""``PerceptionBackend`` over any ``ChatModel``: the cue once per episode, per-view reasoning
concurrently under a bound, every answer parsed leniently into a safe observation.

Nothing raises into the caller: a timeout, a transport error or an unreadable answer becomes
``ViewObservation.empty`` with status TIMEOUT, ERROR or FALLBACK (no match, never stop-ready), and
a failed cue becomes the name-only cue (no priors: qualification then behaves as without a cue).
Each call is recorded in ``stats`` with its latency, attempts and token use.
"""

from __future__ import annotations

import asyncio
import logging

from companion.perception.backends.chat import ChatModel, ChatRequest, Outcome, complete_with_retries
from companion.perception.backends.config import VlmConfig
from companion.perception.backends.parsing import parse_cue, parse_view
from companion.perception.backends.prompts import cue_request, view_request
from companion.perception.backends.stats import CallRecord, CallStats
from companion.planning.config import DistanceBands
from companion.types import CameraFrame, ParseStatus, TargetCue, TargetSpec, ViewObservation, ViewSet

log = logging.getLogger(__name__)

_CueKey = tuple[TargetSpec, int, float, float, float, float]


class VlmPerceptionBackend:
    """Object-conditioned visual reasoning (`sec:c2`) through a vision-language model."""

    def __init__(
        self,
        chat: ChatModel,
        config: VlmConfig,
        bands: DistanceBands | None = None,
        stats: CallStats | None = None,
    ) -> None:
        self.chat = chat
        self.config = config
        self.bands = bands or DistanceBands()
        self.stats = stats or CallStats(config.stats_max_records)
        self._semaphore = asyncio.Semaphore(config.max_concurrency)
        self._cue_cache: dict[_CueKey, TargetCue] = {}
        self._cue_lock = asyncio.Lock()
        self.last_cue_status: ParseStatus | None = None

    async def _call(self, request: ChatRequest) -> Outcome:
        async with self._semaphore:
            return await complete_with_retries(self.chat, request, self.config.chat)

    def _record(self, kind: str, label: str, outcome: Outcome, status: ParseStatus) -> None:
        reply = outcome.reply
        self.stats.add(
            CallRecord(
                kind=kind,
                label=label,
                status=status,
                attempts=outcome.attempts,
                latency_s=outcome.latency_s,
                prompt_tokens=reply.prompt_tokens if reply else None,
                completion_tokens=reply.completion_tokens if reply else None,
                finish_reason=reply.finish_reason if reply else None,
                error=outcome.error,
            )
        )

    async def target_cue(self, target: TargetSpec, views: ViewSet) -> TargetCue:
        """q for this episode, computed once per (target, initial view set) and cached."""
        p = views.pose
        key: _CueKey = (target, views.timestamp_us, p.north_m, p.east_m, p.down_m, p.yaw_deg)
        async with self._cue_lock:
            cached = self._cue_cache.get(key)
            if cached is not None:
                return cached
            outcome = await self._call(cue_request(target, views, self.config, self.bands))
            if outcome.reply is None:
                cue, status = TargetCue(target_name=target.name), outcome.status
            else:
                cue, status = parse_cue(outcome.reply.text, target.name, self.config.parsing)
            self._record("cue", target.name, outcome, status)
            self.last_cue_status = status
            if status in (ParseStatus.OK, ParseStatus.REPAIRED):
                self._cue_cache = {key: cue}
            else:
                log.warning("target cue for %r unavailable (%s): %s", target.name, status, outcome.error)
            return cue

    async def observe(self, frame: CameraFrame, target: TargetSpec, cue: TargetCue | None) -> ViewObservation:
        """r_t^v for one view; never raises, never stop-ready unless parsed and target-specific."""
        try:
            request = view_request(frame, target, cue, self.config, self.bands)
        except Exception as err:  # an unusable frame must not end the mission
            log.warning("view %s: cannot build the request: %r", frame.name, err)
            self._record(
                "view", frame.name, Outcome(None, ParseStatus.ERROR, 0, 0.0, repr(err)), ParseStatus.ERROR
            )
            return ViewObservation.empty(frame.name, ParseStatus.ERROR)
        outcome = await self._call(request)
        if outcome.reply is None:
            obs = ViewObservation.empty(frame.name, outcome.status)
        else:
            obs = parse_view(outcome.reply.text, frame.name, self.config.parsing)
        self._record("view", frame.name, outcome, obs.parse_status)
        return obs

    async def observe_all(
        self, views: ViewSet, target: TargetSpec, cue: TargetCue | None
    ) -> dict[str, ViewObservation]:
        """Every view of ``views`` concurrently (bounded by ``max_concurrency``)."""
        names = list(views.frames)
        results = await asyncio.gather(*(self.observe(views[n], target, cue) for n in names))
        return dict(zip(names, results, strict=True))

    async def aclose(self) -> None:
        await self.chat.aclose()
