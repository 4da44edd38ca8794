"""The deterministic structured planner (`sec:planner_integration`)."""

from __future__ import annotations

from companion.configbase import StrictModel


class PlannerConfig(StrictModel):
    """Parameters of the structured planner."""
