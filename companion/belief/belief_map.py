"""C1: the dual-layer semantic-spatial belief map (`sec:c1`).

Two float32 layers over one world-frame grid: intuition I_t (contextual support, decays) and evidence
E_t (qualified target evidence, persists), fused by evidence gating into F_t, from which the top-K
directional hotspots are drawn. One ``update`` per decision step:

1. per view, Delta_L^v = clip(alpha_L(m) * kappa * Phi_L^v, 0, Delta-bar_L)  (`eq:view_projection`);
2. valid ``none`` views attenuate intuition in their visible near band (max over views; never evidence);
3. per-cell max over views into the layers  (`eq:multiview_aggregation`, `eq:intuition_local_update`,
   `eq:evidence_update`): max is idempotent, so an observation seen twice adds nothing;
4. intuition decay and clearing (`eq:intuition_decay`), gating and fusion (`eq:evidence_gated_fusion`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from companion.belief.config import BeliefConfig
from companion.belief.hotspots import ExploredRegion, sector_of, sector_winners
from companion.belief.projection import Claim, FootprintView, HorizontalView, Kernel, ViewProjector
from companion.geometry import GridMap
from companion.planning.context import GatingState, Hotspot
from companion.types import DistanceBand, MatchType, ParseStatus, Pose, ViewObservation, ViewSet

if TYPE_CHECKING:
    from companion.config import AblationConfig
    from companion.planning.config import DistanceBands

INTUITION_MATCHES = frozenset({MatchType.EXACT, MatchType.STRONG_SEMANTIC, MatchType.WEAK_CONTEXTUAL})
"""M_I (`eq:intuition_match_set`)."""
EVIDENCE_MATCHES = frozenset({MatchType.EXACT, MatchType.STRONG_SEMANTIC})
"""M_E (`eq:evidence_match_set`)."""
_INFORMATIVE = frozenset({ParseStatus.OK, ParseStatus.REPAIRED})
"""Observations a model actually produced; fallbacks say nothing about the scene, not even 'none'."""


@dataclass(frozen=True, slots=True)
class BeliefStepInfo:
    """What one ``BeliefMap.update`` did."""

    intuition_cells: int
    """Cells that received a positive intuition contribution Delta_I(c) > 0."""
    evidence_cells: int
    """Cells that received a positive evidence contribution Delta_E(c) > 0."""
    attenuated_cells: int
    """Non-zero intuition cells scaled down by a valid 'none' view."""
    intuition_views: tuple[str, ...]
    """Views whose target claim (exact / strong / weak) wrote into intuition."""
    prior_views: tuple[str, ...]
    """Views that wrote only the bounded scene prior (no target match, eta >= threshold)."""
    evidence_views: tuple[str, ...]
    """Views admitted to the evidence layer (M_E and kappa >= tau_E) that wrote into it."""
    gating: GatingState
    peak_intuition: float
    peak_evidence: float
    peak_fused: float


@dataclass(frozen=True, slots=True)
class _Write:
    view: str
    kernel: Kernel
    scale_intuition: float
    scale_evidence: float
    prior: bool


class BeliefMap(GridMap):
    """Intuition, evidence and fused layers over the search box plus ``config.margin_m``."""

    def __init__(
        self,
        config: BeliefConfig,
        bands: DistanceBands,
        ablation: AblationConfig,
        center_north_m: float,
        center_east_m: float,
        half_extent_m: float,
    ) -> None:
        box = GridMap.around(
            center_north_m, center_east_m, half_extent_m + config.margin_m, config.cell_size_m
        )
        super().__init__(box.origin_north_m, box.origin_east_m, box.resolution_m, box.rows, box.cols)
        self.config = config
        self.ablation = ablation
        self.intuition = np.zeros(self.shape, dtype=np.float32)
        self.evidence = np.zeros(self.shape, dtype=np.float32)
        self.fused = np.zeros(self.shape, dtype=np.float32)
        self.gating = GatingState.MISSING
        self.evidence_observations = 0
        """Admitted evidence observations so far (feeds the gating state)."""
        self.explored = ExploredRegion(self, config.explored_radius_m)
        self._projector = ViewProjector(self, config, bands)
        self._touched_intuition = np.zeros(self.shape, dtype=bool)
        self._touched_evidence = np.zeros(self.shape, dtype=bool)
        self._attenuation = np.zeros(self.shape, dtype=np.float32)

    @property
    def evidence_enabled(self) -> bool:
        return self.ablation.dual_layer and self.ablation.evidence_layer

    # ---- update ---------------------------------------------------------------------------------

    def update(
        self, views: ViewSet, observations: Mapping[str, ViewObservation], eta: Mapping[str, float]
    ) -> BeliefStepInfo:
        """One belief step from the qualified observation and scene supportiveness eta_t^v of each view."""
        if not self.ablation.dual_layer:
            return self._info(0, 0, 0, (), (), ())
        cfg = self.config
        writes, attenuations = self._project(views, observations, eta)
        attenuated = self._attenuate(attenuations)
        self._touched_intuition.fill(False)
        self._touched_evidence.fill(False)
        intuition_views: list[str] = []
        prior_views: list[str] = []
        evidence_views: list[str] = []
        for w in writes:
            if self._write(
                self.intuition,
                self._touched_intuition,
                w.kernel,
                w.scale_intuition,
                cfg.delta_cap_intuition,
                cfg.intuition_cap,
            ):
                (prior_views if w.prior else intuition_views).append(w.view)
            if self._write(
                self.evidence,
                self._touched_evidence,
                w.kernel,
                w.scale_evidence,
                cfg.delta_cap_evidence,
                cfg.evidence_cap,
            ):
                evidence_views.append(w.view)
        self.evidence_observations += len(evidence_views)

        self.intuition *= np.float32(cfg.gamma)
        self.intuition[self.intuition < cfg.tau_clear] = 0.0
        self.gating = self._gating()
        self._fuse()
        return self._info(
            int(np.count_nonzero(self._touched_intuition)),
            int(np.count_nonzero(self._touched_evidence)),
            attenuated,
            tuple(intuition_views),
            tuple(prior_views),
            tuple(evidence_views),
        )

    def _project(
        self, views: ViewSet, observations: Mapping[str, ViewObservation], eta: Mapping[str, float]
    ) -> tuple[list[_Write], list[Kernel]]:
        """Kernels of this step: positive contributions (claims, scene prior) and near-band attenuations.

        Views that contribute nothing are skipped before any geometry is computed.
        """
        cfg = self.config
        writes: list[_Write] = []
        attenuations: list[Kernel] = []
        attenuate = cfg.negative_attenuation > 0.0 and bool(self.intuition.any())
        for name, obs in observations.items():
            frame = views.frames.get(name)
            if frame is None or obs.parse_status not in _INFORMATIVE:
                continue
            view: HorizontalView | FootprintView | None = None
            if obs.match in INTUITION_MATCHES:
                kappa = min(max(float(obs.confidence), 0.0), 1.0)
                scale_i = cfg.alpha_intuition.of(obs.match) * kappa
                admitted = (
                    self.evidence_enabled and obs.match in EVIDENCE_MATCHES and kappa >= cfg.tau_evidence
                )
                scale_e = cfg.alpha_evidence.of(obs.match) * kappa if admitted else 0.0
                if scale_i <= 0.0 and scale_e <= 0.0:
                    continue
                kernel = self._projector.kernel(self._projector.view(frame), Claim.of(obs))
                if kernel is not None:
                    if not kernel.localised:
                        scale_i *= cfg.unlocalised_weight_intuition
                        scale_e *= cfg.unlocalised_weight_evidence
                    writes.append(_Write(name, kernel, scale_i, scale_e, prior=False))
                continue
            eta_v = float(eta.get(name, 0.0))
            if eta_v >= cfg.scene_prior_eta and cfg.scene_prior_weight > 0.0:
                view = self._projector.view(frame)
                kernel = self._projector.kernel(view, Claim(obs.band))
                if kernel is not None:
                    writes.append(_Write(name, kernel, cfg.scene_prior_weight * eta_v, 0.0, prior=True))
            if attenuate:
                view = view or self._projector.view(frame)
                kernel = self._projector.kernel(view, Claim(DistanceBand.NEAR), skip_if_zero=self.intuition)
                if kernel is not None:
                    attenuations.append(kernel)
        return writes, attenuations

    def _attenuate(self, kernels: list[Kernel]) -> int:
        """Smooth intuition down where valid 'none' views saw their near band: I *= 1 - beta * max_v Phi_v
        (max over views, like the positive contributions). Returns the number of cells lowered."""
        if not kernels:
            return 0
        # Only the kernels' bounding window changes: elsewhere Phi is 0 and the factor exactly 1.
        window = (
            slice(min(k.rows.start for k in kernels), max(k.rows.stop for k in kernels)),
            slice(min(k.cols.start for k in kernels), max(k.cols.stop for k in kernels)),
        )
        phi = self._attenuation
        for k in kernels:
            np.maximum(phi[k.rows, k.cols], k.phi, out=phi[k.rows, k.cols])
        phi_w, intuition_w = phi[window], self.intuition[window]
        lowered = int(np.count_nonzero((phi_w > 0.0) & (intuition_w > 0.0)))
        intuition_w *= np.float32(1.0) - np.float32(self.config.negative_attenuation) * phi_w
        phi_w.fill(0.0)
        return lowered

    def _write(
        self,
        layer: npt.NDArray[np.float32],
        touched: npt.NDArray[np.bool_],
        kernel: Kernel,
        scale: float,
        delta_cap: float,
        cap: float,
    ) -> bool:
        """layer = min(cap, max(layer, clip(scale * Phi, 0, delta_cap))) on the kernel's window.

        Returns whether any cell received a contribution."""
        if scale <= 0.0:
            return False
        delta = np.minimum(kernel.phi * np.float32(scale), np.float32(min(delta_cap, cap)))
        # Contributions below the minimum are dropped (copyto: faster than a masked assignment).
        np.copyto(delta, np.float32(0.0), where=delta < self.config.min_contribution)
        positive = delta > 0.0
        if not positive.any():
            return False
        np.maximum(layer[kernel.rows, kernel.cols], delta, out=layer[kernel.rows, kernel.cols])
        touched[kernel.rows, kernel.cols] |= positive
        return True

    def _gating(self) -> GatingState:
        if not self.evidence_enabled:
            return GatingState.MISSING
        cfg = self.config
        peak = float(self.evidence.max())
        if peak < cfg.gating_present_peak:
            return GatingState.MISSING
        if (
            self.evidence_observations < cfg.gating_sufficient_observations
            or peak < cfg.gating_sufficient_peak
        ):
            return GatingState.SPARSE
        return GatingState.SUFFICIENT

    def _fuse(self) -> None:
        """F = clip(clip(I, 0, I-bar_F) + lambda(g) * clip(E, 0, E-bar_F), 0, 1); intuition-only without E."""
        cfg = self.config
        np.clip(self.intuition, 0.0, cfg.intuition_fusion_cap, out=self.fused)
        weight = cfg.fusion_lambda.of(self.gating) if self.evidence_enabled else 0.0
        if weight > 0.0:
            self.fused += np.float32(weight) * np.clip(self.evidence, 0.0, cfg.evidence_fusion_cap)
        np.clip(self.fused, 0.0, 1.0, out=self.fused)

    def _info(
        self,
        intuition_cells: int,
        evidence_cells: int,
        attenuated_cells: int,
        intuition_views: tuple[str, ...],
        prior_views: tuple[str, ...],
        evidence_views: tuple[str, ...],
    ) -> BeliefStepInfo:
        return BeliefStepInfo(
            intuition_cells=intuition_cells,
            evidence_cells=evidence_cells,
            attenuated_cells=attenuated_cells,
            intuition_views=intuition_views,
            prior_views=prior_views,
            evidence_views=evidence_views,
            gating=self.gating,
            peak_intuition=float(self.intuition.max()),
            peak_evidence=float(self.evidence.max()),
            peak_fused=float(self.fused.max()),
        )

    # ---- planner interface ----------------------------------------------------------------------

    def mark_visited(self, pose: Pose) -> None:
        """Feed the explored-region penalty of the hotspots."""
        self.explored.mark(pose.north_m, pose.east_m)

    def hotspots(self, pose: Pose) -> tuple[Hotspot, ...]:
        """Top-K directional hotspots of F_t relative to ``pose`` (`eq:belief_hotspots`)."""
        cfg = self.config
        if not self.ablation.dual_layer:
            return ()
        # The penalty only lowers scores, so cells at or below the minimum can be dropped first.
        flat = np.flatnonzero(self.fused.ravel() > cfg.hotspot_min_score)
        if flat.size == 0:
            return ()
        explored = self.explored.mask.ravel()[flat]
        one = np.float32(1.0)
        score = np.minimum(self.intuition.ravel()[flat], np.float32(cfg.intuition_fusion_cap))
        score *= np.where(explored, np.float32(1.0 - cfg.explored_penalty_intuition), one)
        evidence = self.evidence.ravel()[flat]
        weight = cfg.fusion_lambda.of(self.gating) if self.evidence_enabled else 0.0
        if weight > 0.0:
            evidence_term = np.float32(weight) * np.minimum(evidence, np.float32(cfg.evidence_fusion_cap))
            score += evidence_term * np.where(explored, np.float32(1.0 - cfg.explored_penalty_evidence), one)
        keep = score > cfg.hotspot_min_score
        flat, score, evidence = flat[keep], score[keep], evidence[keep]
        polar = self._projector.polar_at(pose.north_m, pose.east_m)
        distance = polar.range_m.ravel()[flat]
        bearing = np.degrees(polar.bearing_rad.ravel()[flat]) - np.float32(pose.yaw_deg)
        bearing = np.where(bearing >= 180.0, bearing - 360.0, bearing)
        bearing = np.where(bearing < -180.0, bearing + 360.0, bearing)
        score = np.clip(score, 0.0, 1.0)
        winners = sector_winners(distance, bearing, score, cfg.hotspot_sectors, cfg.hotspot_k)
        sectors = sector_of(bearing[winners], cfg.hotspot_sectors)
        north, east = self.cell_to_world(*np.divmod(flat[winners], self.cols))
        return tuple(
            Hotspot(
                sector=int(sectors[n]),
                bearing_deg=float(bearing[c]),
                distance_m=float(distance[c]),
                score=float(score[c]),
                north_m=float(north[n]),
                east_m=float(east[n]),
                evidence=float(evidence[c]),
            )
            for n, c in enumerate(winners)
        )
