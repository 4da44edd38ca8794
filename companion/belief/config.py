"""C1 parameters (`sec:c1`). Every field names its symbol in the paper."""

from __future__ import annotations

from pydantic import Field, model_validator

from companion.configbase import MatchWeights, StrictModel


class FusionLambda(StrictModel):
    """lambda_t(g_t) per evidence-gating state (`eq:evidence_gated_fusion`)."""

    missing: float = Field(0.0, ge=0, le=1)
    sparse: float = Field(0.5, ge=0, le=1)
    sufficient: float = Field(1.0, ge=0, le=1)

    @model_validator(mode="after")
    def _increasing(self) -> FusionLambda:
        # The paper: lambda increases with the availability and reliability of qualified evidence.
        if not self.missing <= self.sparse <= self.sufficient:
            raise ValueError("fusion_lambda must satisfy missing <= sparse <= sufficient")
        return self

    def of(self, gating: str) -> float:
        return float(getattr(self, str(gating)))


class BeliefConfig(StrictModel):
    # ---- grid -----------------------------------------------------------------------------------
    cell_size_m: float = Field(1.0, gt=0)
    """Resolution of the world-frame search grid shared by both layers."""
    margin_m: float = Field(10.0, ge=0)
    """Extra grid beyond the search box on each side."""

    # ---- layer updates (`eq:intuition_local_update`, `eq:intuition_decay`, `eq:evidence_update`) ----
    gamma: float = Field(0.95, gt=0, le=1)
    """gamma: global temporal decay of the intuition layer (`eq:intuition_decay`)."""
    tau_clear: float = Field(0.03, ge=0)
    """tau_clear: intuition values decayed below this are cleared to 0 (`eq:intuition_decay`)."""
    intuition_cap: float = Field(0.6, gt=0, le=1)
    """I-bar: upper bound of a stored intuition value (`eq:intuition_local_update`)."""
    evidence_cap: float = Field(1.0, gt=0, le=1)
    """E-bar: upper bound of a stored evidence value (`eq:evidence_update`)."""
    tau_evidence: float = Field(0.6, ge=0, le=1)
    """tau_E: evidence-layer admission needs confidence kappa >= tau_E (`eq:evidence_update`)."""

    # ---- fusion (`eq:evidence_gated_fusion`) ----------------------------------------------------
    intuition_fusion_cap: float = Field(0.5, gt=0, le=1)
    """I-bar_F: bound of the intuition term in fusion (`eq:evidence_gated_fusion`)."""
    evidence_fusion_cap: float = Field(1.0, gt=0, le=1)
    """E-bar_F: bound of the evidence term in fusion (`eq:evidence_gated_fusion`)."""
    fusion_lambda: FusionLambda = FusionLambda()
    """lambda(g): fusion weight of the evidence layer per gating state."""

    # ---- evidence gating g_t (`eq:evidence_gated_fusion`) ---------------------------------------
    gating_present_peak: float = Field(0.05, gt=0, le=1)
    """g_t = missing while the peak of E_t stays below this."""
    gating_sufficient_peak: float = Field(0.5, gt=0, le=1)
    """g_t = sufficient needs a peak of E_t of at least this (below: sparse)."""
    gating_sufficient_observations: int = Field(2, ge=1)
    """g_t = sufficient needs at least this many admitted evidence observations so far (below: sparse)."""

    # ---- view projection (`eq:view_projection`) -------------------------------------------------
    alpha_intuition: MatchWeights = MatchWeights(exact=1.0, strong_semantic=0.8, weak_contextual=0.4)
    """alpha_I(m): intuition-layer contribution per qualified match type (`eq:view_projection`)."""
    alpha_evidence: MatchWeights = MatchWeights(exact=1.0, strong_semantic=0.75, weak_contextual=0.0)
    """alpha_E(m): evidence-layer contribution per qualified match type (`eq:view_projection`)."""
    delta_cap_intuition: float = Field(0.6, gt=0)
    """Delta-bar_I: bound of one view's intuition contribution (`eq:view_projection`)."""
    delta_cap_evidence: float = Field(1.0, gt=0)
    """Delta-bar_E: bound of one view's evidence contribution (`eq:view_projection`)."""
    min_contribution: float = Field(0.01, ge=0)
    """Phi-weighted contributions Delta_L^v(c) below this are not written (kernel tails)."""
    depth_stride: int = Field(4, ge=1)
    """Every this-many-th depth row and column feeds the visible-range profile of a horizontal view
    (the downward footprint picks its own stride: the coarsest that leaves no cell unsampled)."""
    bearing_resolution_deg: float = Field(0.25, gt=0, le=5)
    """Bin width of the per-view bearing lookups (visible range, angular support) the cells index into."""
    surface_tolerance_m: float = Field(1.5, ge=0)
    """Phi visibility: cells up to this far behind the first surface of a bearing still count as seen
    (the surface's own cell); nothing farther behind it is written."""
    band_soft_edge_m: float = Field(5.0, gt=0)
    """Phi band term: the weight falls linearly from 1 to 0 over this distance outside the band b."""
    unknown_band_weight: float = Field(0.6, ge=0, le=1)
    """Phi band term for b = unknown (the whole visible range, at this lower weight)."""
    angular_sigma_deg: float = Field(6.0, gt=0)
    """Phi angular term: spread around the bearing of the claimed image point (or the box half-width
    when larger)."""
    unlocalised_weight_intuition: float = Field(0.5, ge=0, le=1)
    """Phi_I angular term without a claimed image point: flat weight over the whole field of view."""
    unlocalised_weight_evidence: float = Field(0.3, ge=0, le=1)
    """Phi_E angular term without a claimed image point: flat weight over the whole field of view."""
    kernel_support_sigmas: float = Field(3.0, gt=0)
    """The spread-shaped terms of Phi (angle, range around a depth return) end at this many spreads."""
    point_window_px: int = Field(2, ge=0)
    """The claimed point's range is the nearest depth return within this many depth pixels of it."""
    point_range_sigma_m: float = Field(3.0, gt=0)
    """Phi range term with a depth return at the claimed point: minimum spread around its range."""
    point_range_sigma_fraction: float = Field(0.1, ge=0)
    """... and the spread as a fraction of that range (whichever is larger)."""
    footprint_min_pitch_deg: float = Field(45.0, gt=0, le=90)
    """Views pitched down at least this much are projected into their ground footprint (downward view)."""
    footprint_sigma_m: float = Field(3.0, gt=0)
    """Phi for the downward view: spread around the ground point of the claim."""

    # ---- contextual prior and non-positive signals (`sec:c1`) -----------------------------------
    scene_prior_eta: float = Field(0.6, ge=0, le=1)
    """eta threshold: a view without a target match adds the scene prior when eta_t^v >= this."""
    scene_prior_weight: float = Field(0.1, ge=0, le=1)
    """Scale of the bounded contextual prior, Delta_I^v = weight * eta * Phi (kept below alpha_I(weak))."""
    negative_attenuation: float = Field(0.2, ge=0, le=1)
    """A valid ``none`` view scales intuition in its visible near band by (1 - this * Phi); evidence is
    never touched."""

    # ---- hotspots (`eq:belief_hotspots`) --------------------------------------------------------
    hotspot_k: int = Field(3, ge=1)
    """K: number of directional belief hotspots handed to the planner (`eq:belief_hotspots`)."""
    hotspot_sectors: int = Field(8, ge=1)
    """S: bearing sectors of the direction-binned non-maximum suppression (sector 0 centred ahead)."""
    hotspot_min_score: float = Field(0.05, ge=0, le=1)
    """Hotspots need a penalised fused score above this."""
    explored_radius_m: float = Field(5.0, ge=0)
    """Cells within this horizontal distance of a visited position count as explored."""
    explored_penalty_intuition: float = Field(0.6, ge=0, le=1)
    """Explored-region penalty: fraction of the intuition term of F removed in explored cells."""
    explored_penalty_evidence: float = Field(0.2, ge=0, le=1)
    """Explored-region penalty: fraction of the evidence term of F removed in explored cells (smaller, so
    that confirmed evidence next to the UAV stays a candidate for the stop)."""

    @model_validator(mode="after")
    def _consistent(self) -> BeliefConfig:
        if self.alpha_intuition.none != 0.0:
            raise ValueError("alpha_intuition.none must be 0: 'none' is outside M_I (eq:intuition_match_set)")
        if self.alpha_evidence.weak_contextual != 0.0 or self.alpha_evidence.none != 0.0:
            raise ValueError(
                "alpha_evidence.weak_contextual and .none must be 0: only exact and strong_semantic "
                "are in M_E (eq:evidence_match_set)"
            )
        if self.scene_prior_weight >= self.alpha_intuition.weak_contextual:
            raise ValueError(
                "scene_prior_weight must stay below alpha_intuition.weak_contextual: the contextual "
                "prior may not reach the level of a weak contextual match"
            )
        if self.gating_present_peak > self.gating_sufficient_peak:
            raise ValueError("gating_present_peak must not exceed gating_sufficient_peak")
        return self
