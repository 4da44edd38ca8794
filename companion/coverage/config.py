"""C3 parameters (`sec:c3`, `app:quadtree`)."""

from __future__ import annotations

from pydantic import Field

from companion.configbase import StrictModel


class QuadtreeConfig(StrictModel):
    min_cell_m: float = Field(2.0, gt=0)
    """Smallest leaf edge of the adaptive split (`alg:quadtree_update`)."""


class BinsConfig(StrictModel):
    bin_size_m: float = Field(10.0, gt=0)
    """Edge of one of the 5x5 egocentric yaw-aligned bins R_ij (`eq:egocentric_bins`)."""


class CommitmentConfig(StrictModel):
    min_duration_steps: int = Field(4, ge=0)
    """Minimum commitment duration before a switch is considered (`eq:region_commitment`)."""
    hysteresis: float = Field(0.15, ge=0)
    """Switching hysteresis: a candidate must beat the committed bin's score by this margin."""


class CoverageConfig(StrictModel):
    quadtree: QuadtreeConfig = QuadtreeConfig()
    bins: BinsConfig = BinsConfig()
    commitment: CommitmentConfig = CommitmentConfig()
