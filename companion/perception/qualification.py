"""C2: scene supportiveness and conservative evidence qualification (`sec:c2`)."""

from __future__ import annotations

from companion.configbase import StrictModel


class QualificationConfig(StrictModel):
    """Parameters of conservative evidence qualification (`eq:qualified_observation`)."""
