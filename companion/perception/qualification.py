"""C2: scene supportiveness and conservative evidence qualification (`sec:c2`).

``scene_supportiveness`` relates a view's scene categories and visible objects to the supportive and
suppressive context priors of the target cue q and yields eta_t^v in [0, 1]. ``qualify`` turns the raw
structured judgement r_t^v (`eq:semantic_observation`) into the qualified one r-hat_t^v
(`eq:qualified_observation`): a target-level claim (exact / strong semantic) that shows a scene-context
conflict, insufficient core verification or a part-whole mismatch is reclassified as weak contextual,
its role is revised conservatively and it loses stop readiness. Qualification never strengthens
anything: the match never goes up, confidence and distance band are kept, stop readiness never turns on.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable
from enum import StrEnum
from functools import lru_cache

from pydantic import Field, model_validator

from companion.configbase import StrictModel
from companion.types import MatchType, SemanticRole, TargetCue, ViewObservation


class QualificationConfig(StrictModel):
    """Parameters of conservative evidence qualification (`eq:qualified_observation`)."""

    neutral_eta: float = Field(default=0.5, ge=0, le=1)
    """eta_t^v of a view whose content says nothing about the cue's contexts (or when there is no cue)."""
    eta_prior_strength: float = Field(default=1.0, gt=0)
    """Pseudo-count of the neutral prior in eta: how many matched contexts it takes to move eta halfway."""
    supportive_weight: float = Field(default=1.0, ge=0)
    """Weight of one matched supportive context of q in eta."""
    suppressive_weight: float = Field(default=1.5, ge=0)
    """Weight of one matched suppressive context of q in eta (suppressive scenes signal false positives)."""
    eta_conflict_threshold: float = Field(default=0.35, ge=0, le=1)
    """Scene-context conflict: a target-level claim in a view with eta below this is qualified."""
    suppressive_dominance_ratio: float = Field(default=1.0, gt=0)
    """Scene-context conflict: also when matched suppressive contexts exceed this times the supportive."""
    min_verification_share_exact: float = Field(default=1.0, ge=0, le=1)
    """Core verification: share of q's verification cues an exact claim must meet (1.0: all)."""
    min_verification_share_strong: float = Field(default=0.75, ge=0, le=1)
    """Core verification: share of q's verification cues a strong-semantic claim must meet (0.75: all
    of two or three cues, three of four). Stricter than the paper needs: a look-alike meets some cues
    by chance, and a claim kept out of the evidence layer still counts in the backbone's look-alike
    statistics, so the strictness costs no stop precision."""
    paper_verification_share_exact: float = Field(default=0.6, ge=0, le=1)
    paper_verification_share_strong: float = Field(default=0.3, ge=0, le=1)
    """Core verification without ``ablation.strict_verification``: the shares an exact / a
    strong-semantic claim must meet. The paper names the condition (`sec:c2`, "insufficient core
    verification") without a share; these are this implementation's values before it made them strict."""
    ambiguous_role_is_mismatch: bool = True
    """Part-whole mismatch: treat an ambiguous role behind a target-level claim as a mismatch."""

    @model_validator(mode="after")
    def _exact_needs_at_least_strong(self) -> QualificationConfig:
        if self.min_verification_share_exact < self.min_verification_share_strong:
            raise ValueError(
                "min_verification_share_exact must be >= min_verification_share_strong "
                f"(got {self.min_verification_share_exact} < {self.min_verification_share_strong})"
            )
        if self.paper_verification_share_exact < self.paper_verification_share_strong:
            raise ValueError(
                "paper_verification_share_exact must be >= paper_verification_share_strong "
                f"(got {self.paper_verification_share_exact} < {self.paper_verification_share_strong})"
            )
        return self

    def with_paper_verification(self) -> QualificationConfig:
        """This configuration with the paper's (not the strict) per-view core verification shares."""
        return self.model_copy(
            update={
                "min_verification_share_exact": self.paper_verification_share_exact,
                "min_verification_share_strong": self.paper_verification_share_strong,
            }
        )


class QualificationReason(StrEnum):
    """Why a claim was revised; stored in ``ViewObservation.qualification``."""

    SCENE_CONTEXT_CONFLICT = "scene_context_conflict"
    INSUFFICIENT_CORE_VERIFICATION = "insufficient_core_verification"
    PART_WHOLE_MISMATCH = "part_whole_mismatch"
    STOP_WITHOUT_TARGET_CLAIM = "stop_without_target_claim"


_MISMATCH_ROLES = frozenset({SemanticRole.COMPONENT, SemanticRole.ADJACENT_OBJECT})
_WORD_SPLIT = re.compile(r"[^a-z0-9]+")


def _stem(word: str) -> str:
    """A light plural-insensitive stem: trees/tree, benches/bench, buses/bus, bodies/body, houses/house."""
    if len(word) > 3 and word.endswith("ies"):
        return word[:-3] + "y"
    if word.endswith("sses"):
        word = word[:-2]
    elif len(word) > 3 and word.endswith("s") and not word.endswith(("ss", "us", "is")):
        word = word[:-1]
    # Dropping a final "e" makes "boxes" -> "boxe" meet "box" and "houses" -> "house" meet "house".
    return word[:-1] if len(word) > 3 and word.endswith("e") else word


@lru_cache(maxsize=4096)
def normalize_phrase(text: str) -> tuple[str, ...]:
    """Case-, plural-, underscore- and spacing-insensitive form of a phrase, as a tuple of stems (cached:
    cue phrases recur every step)."""
    return tuple(_stem(w) for w in _WORD_SPLIT.split(text.lower()) if w)


def _contains(longer: tuple[str, ...], shorter: tuple[str, ...]) -> bool:
    n = len(shorter)
    return any(longer[i : i + n] == shorter for i in range(len(longer) - n + 1))


@lru_cache(maxsize=4096)
def phrases_match(a: str, b: str) -> bool:
    """Tolerant phrase match: equal after normalisation, or one is a whole-word run inside the other
    (cached like ``normalize_phrase``: the same cue and scene phrases meet every step)."""
    na, nb = normalize_phrase(a), normalize_phrase(b)
    if not na or not nb:
        return False
    return _contains(na, nb) if len(na) >= len(nb) else _contains(nb, na)


def _matched(priors: Iterable[str], observed: tuple[str, ...]) -> int:
    """How many distinct prior phrases are matched by some observed phrase."""
    return sum(1 for p in dict.fromkeys(priors) if any(phrases_match(p, o) for o in observed))


def _context_counts(obs: ViewObservation, cue: TargetCue) -> tuple[int, int]:
    observed = obs.scene_categories + obs.visible_objects
    return _matched(cue.supportive_contexts, observed), _matched(cue.suppressive_contexts, observed)


def scene_supportiveness(obs: ViewObservation, cue: TargetCue | None, config: QualificationConfig) -> float:
    """eta_t^v in [0, 1]: how strongly the view's scene supports the target's presence.

    With s supportive and p suppressive contexts of q matched by the view's scene categories and
    visible objects, eta = (w_s s + c eta_0) / (w_s s + w_p p + c): eta_0 (``neutral_eta``) when
    nothing matches, rising towards 1 with support and falling towards 0 with suppression.
    """
    if cue is None:
        return config.neutral_eta
    supportive, suppressive = _context_counts(obs, cue)
    support = config.supportive_weight * supportive
    prior = config.eta_prior_strength
    eta = (support + prior * config.neutral_eta) / (support + config.suppressive_weight * suppressive + prior)
    return min(1.0, max(0.0, eta))


def _verification_share(obs: ViewObservation, cue: TargetCue) -> float | None:
    required = tuple(dict.fromkeys(cue.verification_cues))
    if not required:
        return None
    met = _matched(required, obs.verification_cues_met)
    return met / len(required)


def _failures(
    obs: ViewObservation, cue: TargetCue | None, config: QualificationConfig, eta: float
) -> list[str]:
    """The qualification conditions a target-level claim fails (`sec:c2`, three conditions)."""
    reasons: list[str] = []
    if cue is not None:
        supportive, suppressive = _context_counts(obs, cue)
        dominated = suppressive > 0 and suppressive > config.suppressive_dominance_ratio * supportive
        if eta < config.eta_conflict_threshold or dominated:
            reasons.append(QualificationReason.SCENE_CONTEXT_CONFLICT)
        share = _verification_share(obs, cue)
        needed = (
            config.min_verification_share_exact
            if obs.match is MatchType.EXACT
            else config.min_verification_share_strong
        )
        if share is not None and share < needed:
            reasons.append(QualificationReason.INSUFFICIENT_CORE_VERIFICATION)
    ambiguous = config.ambiguous_role_is_mismatch and obs.role is SemanticRole.AMBIGUOUS
    if obs.role in _MISMATCH_ROLES or ambiguous:
        reasons.append(QualificationReason.PART_WHOLE_MISMATCH)
    return reasons


def qualify(
    obs: ViewObservation, cue: TargetCue | None, config: QualificationConfig, eta: float
) -> ViewObservation:
    """r-hat_t^v (`eq:qualified_observation`): ``obs`` with match, role and stop readiness revised.

    Only exact / strong-semantic claims are examined; any failed condition reclassifies the match as
    weak contextual, turns a canonical-target role into ambiguous (component and adjacent-object roles
    stay) and clears stop readiness. A non-target claim flagged stop-ready loses that flag. Confidence
    and band are never touched. ``cue=None`` (no object-conditioned reasoning) leaves only the
    part-whole check. Idempotent: ``raw_match`` keeps the model's original answer across passes.
    """
    raw = obs.raw_match if obs.raw_match is not None else obs.match
    if not obs.match.is_target_specific:
        if obs.stop_ready:
            return dataclasses.replace(
                obs,
                stop_ready=False,
                raw_match=raw,
                qualification=(*obs.qualification, QualificationReason.STOP_WITHOUT_TARGET_CLAIM),
            )
        return dataclasses.replace(obs, raw_match=raw)
    reasons = _failures(obs, cue, config, eta)
    if not reasons:
        return dataclasses.replace(obs, raw_match=raw)
    role = SemanticRole.AMBIGUOUS if obs.role is SemanticRole.CANONICAL_TARGET else obs.role
    return dataclasses.replace(
        obs,
        match=MatchType.WEAK_CONTEXTUAL,
        role=role,
        stop_ready=False,
        raw_match=raw,
        qualification=(*obs.qualification, *reasons),
    )
