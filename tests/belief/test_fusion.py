"""Evidence gating, evidence-gated fusion and the ablation switches."""

from __future__ import annotations

import numpy as np

from companion.belief.config import BeliefConfig
from companion.config import AblationConfig
from companion.planning.context import GatingState
from companion.types import DistanceBand, MatchType

from .scenes import POST, claim, make_map, point_at, pose, views


def _expected_fused(
    cfg: BeliefConfig, intuition: np.ndarray, evidence: np.ndarray, weight: float
) -> np.ndarray:
    return np.clip(
        np.clip(intuition, 0.0, cfg.intuition_fusion_cap)
        + weight * np.clip(evidence, 0.0, cfg.evidence_fusion_cap),
        0.0,
        1.0,
    )


def test_fusion_follows_the_gating_state() -> None:
    cfg = BeliefConfig()
    bm = make_map(cfg)
    vs = views(pose(), [POST])
    uv = point_at(vs, "front", POST.north_m - POST.half_north_m, POST.east_m, 1.5)

    info = bm.update(vs, {"front": claim("front", MatchType.WEAK_CONTEXTUAL, 0.9, DistanceBand.MID, uv)}, {})
    assert info.gating is GatingState.MISSING and bm.gating is GatingState.MISSING
    np.testing.assert_allclose(bm.fused, np.clip(bm.intuition, 0.0, cfg.intuition_fusion_cap), rtol=1e-6)

    exact = {"front": claim("front", MatchType.EXACT, 0.9, DistanceBand.MID, uv)}
    info = bm.update(vs, exact, {})
    assert bm.evidence_observations == 1
    assert info.gating is GatingState.SPARSE
    np.testing.assert_allclose(
        bm.fused,
        _expected_fused(cfg, bm.intuition, bm.evidence, cfg.fusion_lambda.sparse),
        rtol=1e-6,
        atol=1e-7,
    )

    info = bm.update(vs, exact, {})
    assert info.gating is GatingState.SUFFICIENT
    np.testing.assert_allclose(
        bm.fused,
        _expected_fused(cfg, bm.intuition, bm.evidence, cfg.fusion_lambda.sufficient),
        rtol=1e-6,
        atol=1e-7,
    )


def test_low_peak_evidence_stays_sparse() -> None:
    cfg = BeliefConfig(gating_sufficient_peak=0.95)
    bm = make_map(cfg)
    vs = views(pose(), [POST])
    uv = point_at(vs, "front", POST.north_m - POST.half_north_m, POST.east_m, 1.5)
    for _ in range(4):
        info = bm.update(
            vs, {"front": claim("front", MatchType.STRONG_SEMANTIC, 0.9, DistanceBand.MID, uv)}, {}
        )
    assert bm.evidence.max() < 0.95
    assert info.gating is GatingState.SPARSE


def test_without_dual_layer_there_is_no_belief_at_all() -> None:
    bm = make_map(ablation=AblationConfig(dual_layer=False))
    vs = views(pose(), [POST])
    uv = point_at(vs, "front", POST.north_m - POST.half_north_m, POST.east_m, 1.5)
    info = bm.update(
        vs, {"front": claim("front", MatchType.EXACT, 1.0, DistanceBand.MID, uv)}, {"front": 1.0}
    )
    assert info.intuition_cells == 0 and info.evidence_cells == 0
    assert not bm.intuition.any() and not bm.evidence.any() and not bm.fused.any()
    assert bm.gating is GatingState.MISSING
    bm.mark_visited(pose())
    assert bm.hotspots(pose()) == ()


def test_without_evidence_layer_fusion_is_intuition_only() -> None:
    cfg = BeliefConfig()
    bm = make_map(cfg, AblationConfig(evidence_layer=False))
    vs = views(pose(), [POST])
    uv = point_at(vs, "front", POST.north_m - POST.half_north_m, POST.east_m, 1.5)
    for _ in range(3):
        info = bm.update(vs, {"front": claim("front", MatchType.EXACT, 1.0, DistanceBand.MID, uv)}, {})
    assert info.evidence_views == () and not bm.evidence.any()
    assert info.intuition_views == ("front",) and bm.intuition.any()
    assert bm.gating is GatingState.MISSING
    np.testing.assert_allclose(bm.fused, np.clip(bm.intuition, 0.0, cfg.intuition_fusion_cap), rtol=1e-6)
    assert bm.hotspots(pose())[0].evidence == 0.0
