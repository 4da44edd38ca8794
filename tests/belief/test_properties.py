"""Invariants of C1 under arbitrary observation sequences (hypothesis)."""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from companion.belief.belief_map import EVIDENCE_MATCHES, INTUITION_MATCHES
from companion.belief.config import BeliefConfig
from companion.planning.context import GatingState
from companion.testing import Box
from companion.types import VIEW_NAMES, DistanceBand, MatchType, ParseStatus, ViewObservation, ViewSet

from .scenes import POST, make_map, pose, views

POSES = (pose(), pose(0.0, 0.0, 90.0), pose(6.0, -4.0, 45.0), pose(-12.0, 9.0, -160.0))
"""The last pose sits on a face of the second box: views with zero-range depth must not break anything."""
BOXES = (POST, Box(-15.0, 10.0, 3.0, 6.0, 0.0, 25.0), Box(5.0, -20.0, 1.0, 1.0, 0.0, 4.0))
CONFIG = BeliefConfig()


@lru_cache(maxsize=len(POSES))
def _views(index: int) -> ViewSet:
    return views(POSES[index], BOXES, size=32)


unit = st.floats(0.0, 1.0, allow_nan=False)
observation = st.builds(
    ViewObservation,
    view=st.just(""),
    match=st.sampled_from(list(MatchType)),
    confidence=st.floats(-0.5, 1.5, allow_nan=False),
    band=st.sampled_from(list(DistanceBand)),
    target_point_uv=st.none() | st.tuples(unit, unit),
    target_box_uv=st.none() | st.tuples(unit, unit, unit, unit),
    parse_status=st.sampled_from(list(ParseStatus)),
)
step = st.tuples(
    st.integers(0, len(POSES) - 1),
    st.dictionaries(st.sampled_from(VIEW_NAMES), st.tuples(observation, unit), max_size=4),
)


def _has_positive_input(observations: dict[str, ViewObservation], eta: dict[str, float]) -> bool:
    for name, obs in observations.items():
        if obs.parse_status not in (ParseStatus.OK, ParseStatus.REPAIRED):
            continue
        if obs.match in INTUITION_MATCHES and obs.confidence > 0:
            return True
        if obs.match is MatchType.NONE and eta[name] >= CONFIG.scene_prior_eta:
            return True
    return False


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(step, min_size=1, max_size=6))
def test_layers_stay_bounded_evidence_never_decreases_intuition_needs_input(
    steps: list[tuple[int, dict[str, tuple[ViewObservation, float]]]],
) -> None:
    bm = make_map(CONFIG)
    admitted_so_far = 0
    for pose_index, per_view in steps:
        observations = {name: _with_view(obs, name) for name, (obs, _) in per_view.items()}
        eta = {name: value for name, (_, value) in per_view.items()}
        before_i, before_e = bm.intuition.copy(), bm.evidence.copy()
        info = bm.update(_views(pose_index), observations, eta)

        assert bm.intuition.min() >= 0 and bm.intuition.max() <= CONFIG.intuition_cap
        assert bm.evidence.min() >= 0 and bm.evidence.max() <= CONFIG.evidence_cap
        assert bm.fused.min() >= 0 and bm.fused.max() <= 1
        assert (bm.evidence >= before_e).all()
        if not _has_positive_input(observations, eta):
            assert (bm.intuition <= before_i).all()
        for name in info.evidence_views:
            obs = observations[name]
            assert obs.match in EVIDENCE_MATCHES and obs.confidence >= CONFIG.tau_evidence
        event("evidence written" if info.evidence_views else "no evidence written")
        event("intuition attenuated" if info.attenuated_cells else "no attenuation")
        admitted_so_far += len(info.evidence_views)
        assert bm.evidence_observations == admitted_so_far
        if bm.gating is GatingState.MISSING:
            np.testing.assert_allclose(
                bm.fused, np.minimum(bm.intuition, CONFIG.intuition_fusion_cap), rtol=1e-6
            )

        hotspots = bm.hotspots(POSES[pose_index])
        assert len(hotspots) <= CONFIG.hotspot_k
        assert len({h.sector for h in hotspots}) == len(hotspots)
        assert all(h.score > CONFIG.hotspot_min_score for h in hotspots)
        assert [h.score for h in hotspots] == sorted((h.score for h in hotspots), reverse=True)
        assert all(-180.0 <= h.bearing_deg < 180.0 for h in hotspots)


def _with_view(obs: ViewObservation, name: str) -> ViewObservation:
    return replace(obs, view=name)
