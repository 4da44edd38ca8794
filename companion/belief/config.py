"""C1 parameters (`sec:c1`). Every field names its symbol in the paper."""

from __future__ import annotations

from pydantic import Field

from companion.configbase import MatchWeights, StrictModel


class FusionLambda(StrictModel):
    """lambda_t(g_t) per evidence-gating state (`eq:evidence_gated_fusion`)."""

    missing: float = 0.0
    sparse: float = 0.5
    sufficient: float = 1.0


class BeliefConfig(StrictModel):
    cell_size_m: float = Field(1.0, gt=0)
    """Resolution of the world-frame search grid shared by both layers."""
    margin_m: float = Field(10.0, ge=0)
    """Extra grid beyond the search box on each side."""
    gamma: float = Field(0.95, gt=0, le=1)
    """gamma: global temporal decay of the intuition layer (`eq:intuition_decay`)."""
    tau_clear: float = Field(0.03, ge=0)
    """tau_clear: intuition values decayed below this are cleared to 0 (`eq:intuition_decay`)."""
    intuition_cap: float = Field(0.6, gt=0, le=1)
    """I-bar: upper bound of a stored intuition value (`eq:intuition_local_update`)."""
    evidence_cap: float = Field(1.0, gt=0, le=1)
    """E-bar: upper bound of a stored evidence value (`eq:evidence_update`)."""
    tau_evidence: float = Field(0.6, ge=0, le=1)
    """tau_E: minimum confidence kappa for evidence-layer admission (`eq:evidence_update`)."""
    intuition_fusion_cap: float = Field(0.5, gt=0, le=1)
    """I-bar_F: bound of the intuition term in fusion (`eq:evidence_gated_fusion`)."""
    evidence_fusion_cap: float = Field(1.0, gt=0, le=1)
    """E-bar_F: bound of the evidence term in fusion (`eq:evidence_gated_fusion`)."""
    fusion_lambda: FusionLambda = FusionLambda()
    """lambda(g): fusion weight of the evidence layer per gating state."""
    alpha_intuition: MatchWeights = MatchWeights(exact=1.0, strong_semantic=0.8, weak_contextual=0.4)
    """alpha_I(m): intuition-layer contribution per qualified match type (`eq:view_projection`)."""
    alpha_evidence: MatchWeights = MatchWeights(exact=1.0, strong_semantic=0.75, weak_contextual=0.0)
    """alpha_E(m): evidence-layer contribution per qualified match type (`eq:view_projection`)."""
    delta_cap_intuition: float = Field(0.6, gt=0)
    """Delta-bar_I: bound of one view's intuition contribution (`eq:view_projection`)."""
    delta_cap_evidence: float = Field(1.0, gt=0)
    """Delta-bar_E: bound of one view's evidence contribution (`eq:view_projection`)."""
    hotspot_k: int = Field(3, ge=1)
    """K: number of directional belief hotspots handed to the planner (`eq:belief_hotspots`)."""
