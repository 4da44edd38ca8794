"""Report figures and statistics: the belief layers are drawn north up, east right, like the trajectory
over them; paired comparisons count discordant episodes and test them exactly."""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.bench.report import _layer_panel, mcnemar_exact_p, paired_table


def test_a_layer_is_drawn_north_up_and_east_right() -> None:
    rows, cols, size = 10, 20, 200
    values = np.zeros((rows, cols))
    values[rows - 1, 0] = 1.0  # the north-west corner cell (rows grow north, columns east)
    values[0, cols - 1] = 0.5  # the south-east corner cell
    img = _layer_panel(values, "", size_px=size)
    dark = img[size // 2, size // 2].sum()
    # A cell is 20 px high and 10 px wide: top-left and bottom-right lit, the other corners dark.
    assert img[10, 5].sum() > dark and img[size - 10, size - 5].sum() > dark
    assert img[10, size - 5].sum() == dark and img[size - 10, 5].sum() == dark


def test_mcnemar_exact_p_values() -> None:
    assert mcnemar_exact_p(0, 0) == 1.0
    assert mcnemar_exact_p(5, 0) == mcnemar_exact_p(0, 5) == 2 / 32
    assert mcnemar_exact_p(1, 1) == 1.0
    # 18 won / 10 lost: 2 * P(X <= 10), X ~ Binomial(28, 1/2) = 0.185 (scipy.stats.binomtest)
    assert abs(mcnemar_exact_p(18, 10) - 0.184933) < 1e-6


def record(episode_id: str, success: bool, termination: str = "stop") -> dict[str, Any]:
    return {"episode_id": episode_id, "termination": termination, "metrics": {"success": float(success)}}


def test_the_paired_table_counts_only_episodes_both_agents_completed() -> None:
    agents = {
        "aerobelief": [record("a", True), record("b", True), record("c", False), record("d", True)],
        "no-commitment": [
            record("a", False),
            record("b", True),
            record("c", True),
            record("d", False, termination="error"),  # not completed: not paired
            record("e", True),  # no counterpart
        ],
    }
    rows = paired_table(agents).splitlines()
    assert len(rows) == 3
    assert rows[2] == "| no-commitment | 3 | 66.67 | 66.67 | 1 | 1 | 1 |"
