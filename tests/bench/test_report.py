"""Report figures and statistics: the belief layers are drawn north up, east right, like the trajectory
over them; paired comparisons count discordant episodes and test them exactly; every bar carries its
95 % interval and value; an episode figure covers the search box and the whole trajectory under one
legend; a record that cannot be read is left out, named, and listed in the report."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from companion.cli import main
from companion.coverage.config import QuadtreeConfig
from companion.coverage.quadtree import CoverageQuadtree
from companion.geometry import GridMap
from sim.bench.report import (
    BAR_BGR,
    TRAJECTORY_BGR,
    Extent,
    _layer_panel,
    episode_extent,
    mcnemar_exact_p,
    mean_interval,
    outcome_chart,
    paired_table,
    rate_estimate,
    t_quantile_975,
    termination_chart,
    trajectory_figure,
)
from sim.figures import BOX_BGR, NO_DATA_BGR


def test_a_layer_is_drawn_north_up_and_east_right() -> None:
    rows, cols, size = 10, 10, 200
    grid = GridMap(0.0, 0.0, 1.0, rows, cols)
    values = np.zeros((rows, cols))
    values[rows - 1, 0] = 1.0  # the north-west corner cell (rows grow north, columns east)
    values[0, cols - 1] = 0.5  # the south-east corner cell
    img = _layer_panel(grid, values, Extent(5.0, 5.0, 5.0, size))
    dark = img[size // 2, size // 2].sum()
    # A cell is 20 px square: top-left and bottom-right lit, the other corners dark.
    assert img[10, 10].sum() > dark and img[size - 10, size - 10].sum() > dark
    assert img[10, size - 10].sum() == dark and img[size - 10, 10].sum() == dark


def test_a_layer_outside_its_grid_is_no_data() -> None:
    img = _layer_panel(GridMap(0.0, 0.0, 1.0, 10, 10), np.ones((10, 10)), Extent(5.0, 5.0, 10.0, 200))
    assert tuple(img[5, 5]) == NO_DATA_BGR and tuple(img[100, 100]) != NO_DATA_BGR


def test_mcnemar_exact_p_values() -> None:
    assert mcnemar_exact_p(0, 0) == 1.0
    assert mcnemar_exact_p(5, 0) == mcnemar_exact_p(0, 5) == 2 / 32
    assert mcnemar_exact_p(1, 1) == 1.0
    # 18 won / 10 lost: 2 * P(X <= 10), X ~ Binomial(28, 1/2) = 0.185 (scipy.stats.binomtest)
    assert abs(mcnemar_exact_p(18, 10) - 0.184933) < 1e-6


def test_intervals_wilson_for_rates_student_t_for_means() -> None:
    # 1 of 3: Wilson [0.0615, 0.7923] (statsmodels proportion_confint method="wilson")
    e = rate_estimate(1, 3)
    assert (round(e.lo, 4), round(e.hi, 4)) == (0.0615, 0.7923) and e.value == pytest.approx(1 / 3)
    assert rate_estimate(0, 3).lo == 0.0 and rate_estimate(0, 3).hi > 0.5  # zero successes still bound
    assert t_quantile_975(1) == 12.7062 and t_quantile_975(30) == 2.0423
    assert abs(t_quantile_975(31) - 2.0395) < 1e-4 and abs(t_quantile_975(120) - 1.9799) < 1e-4
    # mean 0.4, sd 0.2, n 3: 0.4 +/- 4.3027 * 0.2 / sqrt(3), the lower end clipped at 0
    lo, hi = mean_interval([0.2, 0.4, 0.6])
    assert lo == 0.0 and hi == pytest.approx(0.4 + 4.3027 * 0.2 / math.sqrt(3))
    assert mean_interval([0.5]) == (0.0, 1.0) and mean_interval([]) == (0.0, 0.0)


def test_t_quantiles_match_scipy() -> None:
    stats = pytest.importorskip("scipy.stats")
    for dof in (1, 2, 5, 29, 30, 31, 45, 100, 1000):
        assert t_quantile_975(dof) == pytest.approx(float(stats.t.ppf(0.975, dof)), abs=1e-4)


def record(episode_id: str, success: bool, termination: str = "stop") -> dict[str, Any]:
    return {"episode_id": episode_id, "termination": termination, "metrics": {"success": float(success)}}


def test_the_paired_table_counts_episodes_both_agents_ran_an_error_a_failure() -> None:
    agents = {
        "aerobelief": [record("a", True), record("b", True), record("c", False), record("d", True)],
        "no-commitment": [
            record("a", False),
            record("b", True),
            record("c", True),
            record("d", True, termination="error"),  # a failure, whatever its record holds: paired
            record("e", True),  # no counterpart
        ],
    }
    rows = paired_table(agents).splitlines()
    assert len(rows) == 3
    assert rows[2] == "| no-commitment | 4 | 75.00 | 50.00 | 2 | 1 | 1 |"


# ---- whole records, as the runner writes them -----------------------------------------------------


def pose(north_m: float, east_m: float) -> dict[str, float]:
    return {"north_m": north_m, "east_m": east_m, "down_m": -10.0, "yaw_deg": 0.0}


def full_record(
    episode_id: str, success: bool = False, termination: str = "stop", trajectory: list[Any] | None = None
) -> dict[str, Any]:
    traj = trajectory or [pose(0.0, 0.0), pose(5.0, 0.0)]
    actions = [
        {"step": k, "pose": p, "action": "forward", "commanded_length_m": 5.0} for k, p in enumerate(traj)
    ]
    return {
        "schema_version": 1,
        "episode_id": episode_id,
        "agent": "aerobelief",
        "observer": "vlm-default",
        "map_name": "scene_1",
        "episode": {"episode_id": episode_id},
        "start_pose": traj[0],
        "termination": termination,
        "trajectory": traj,
        "actions": actions,
        "target": {"name": "crate", "size_class": "small", "position_ned": [10.0, 0.0, 0.0]},
        "metrics": {
            "success": float(success),
            "oracle_success": float(success),
            "spl": 0.8 if success else 0.0,
            "collision": float(termination == "collision"),
            "max_cov": 0.2,
            "distance_to_target_m": 5.0,
            "path_length_m": 5.0,
        },
    }


def bench_dir(root: Path, agents: dict[str, dict[str, str]]) -> Path:
    """``root/<agent>/episodes/<name>`` holding the given texts."""
    for agent, files in agents.items():
        folder = root / agent / "episodes"
        folder.mkdir(parents=True)
        for name, text in files.items():
            (folder / name).write_text(text)
    return root


def good(*ids: str) -> dict[str, str]:
    return {f"{i}.json": json.dumps(full_record(i, success=(k == 0))) for k, i in enumerate(ids)}


CORRUPT = {
    "truncated": (json.dumps(full_record("bad"))[:-40], "truncated JSON"),
    "not-json": ("this is not JSON\n", "not valid JSON"),
    "missing-fields": (json.dumps({"episode_id": "bad", "termination": "stop"}), "missing fields"),
    "wrong-type": (json.dumps({**full_record("bad"), "trajectory": []}), "trajectory is not"),
}


def warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("warning:")]


@pytest.mark.parametrize("kind", sorted(CORRUPT))
def test_report_skips_a_corrupt_record_names_it_and_lists_it(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, reason = CORRUPT[kind]
    out = bench_dir(tmp_path / "bench", {"aerobelief": {**good("a", "b"), "bad.json": text}})
    assert main(["report", str(out), "--plot-episodes", "0"]) == 0
    captured = capsys.readouterr()
    bad = out / "aerobelief" / "episodes" / "bad.json"
    (warning,) = warnings(captured.err)
    assert warning.startswith(f"warning: skipped {bad}: {reason}")
    assert captured.out.strip() == str(out / "report.md")
    report = (out / "report.md").read_text()
    (line,) = [x for x in report.splitlines() if "could not be read" in x]
    assert line.startswith(f"1 record could not be read: aerobelief/episodes/bad.json: {reason}")
    assert "Episodes per agent: aerobelief 2." in report and "tab:main" in report
    assert (out / "figures" / "sr_spl.png").stat().st_size > 1000


def test_report_lists_unfinished_episodes_and_counts_them_as_failures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    aborted = {**full_record("c", termination="aborted"), "error": "planner stalled"}
    errored = {"episode_id": "d", "termination": "error", "error": "RuntimeError:\n renderer exploded"}
    files = {**good("a", "b"), "c.json": json.dumps(aborted), "d.json": json.dumps(errored)}
    out = bench_dir(tmp_path / "bench", {"aerobelief": files})
    assert main(["report", str(out), "--plot-episodes", "0"]) == 0
    capsys.readouterr()
    report = (out / "report.md").read_text()
    assert "Episodes per agent: aerobelief 4." in report
    assert "2 episodes did not finish, each a failure in SR, OSR and SPL:" in report
    assert "- aerobelief c (aborted): planner stalled" in report
    assert "- aerobelief d (error): RuntimeError: renderer exploded" in report
    main_row, term_row = [x for x in report.splitlines() if x.startswith("| aerobelief |")]
    # Total SR 1 of 4 (not 1 of 2) with its Wilson interval; small 1 of 3 (the aborted one is small,
    # the errored record of an older runner names no target).
    assert f"| {rate_estimate(1, 4).cell()} |" in main_row and main_row.startswith("| aerobelief | 33.33 |")
    assert "| 50.00 | 25.00 | 25.00 |" in term_row  # stops, errored, aborted: of all 4
    assert term_row.endswith("| 0 (2 unchecked) |")  # schema 1 records: the box was not checked


def test_report_lists_every_unreadable_record(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    files = {**good("a"), **{f"{k}.json": text for k, (text, _) in CORRUPT.items()}}
    out = bench_dir(tmp_path / "bench", {"aerobelief": files, "random": good("a")})
    assert main(["report", str(out), "--plot-episodes", "0"]) == 0
    assert len(warnings(capsys.readouterr().err)) == len(CORRUPT)
    report = (out / "report.md").read_text()
    assert f"{len(CORRUPT)} records could not be read:" in report
    for k, (_, reason) in CORRUPT.items():
        assert f"- aerobelief/episodes/{k}.json: {reason}" in report


def test_a_directory_without_a_readable_record_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = bench_dir(tmp_path / "bench", {"aerobelief": {"x.json": "{", "y.json": "[]"}})
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"error: {out}: none of its 2 episode records can be read")
    assert "--resume" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["report", str(empty)]) == 2
    assert "no <agent>/episodes/*.json records; run `aerobelief bench" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no such directory" in capsys.readouterr().err


def test_export_skips_a_corrupt_record(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    files = {**good("a", "b"), "bad.json": CORRUPT["truncated"][0]}
    out = bench_dir(tmp_path / "bench", {"aerobelief": files})
    assert main(["export", "uavon", str(out), str(tmp_path / "uavon")]) == 0
    captured = capsys.readouterr()
    (warning,) = warnings(captured.err)
    assert f"{out / 'aerobelief' / 'episodes' / 'bad.json'}: truncated JSON" in warning
    assert "exported 2 tasks of aerobelief" in captured.out
    assert len(list((tmp_path / "uavon").glob("*/*/task_*"))) == 2


def test_export_refuses_an_unknown_agent_or_no_readable_record(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = bench_dir(tmp_path / "bench", {"aerobelief": good("a"), "random": {"x.json": "nope"}})
    assert main(["export", "uavon", str(out), str(tmp_path / "u"), "--agent", "vanilla"]) == 2
    err = capsys.readouterr().err
    assert "no records for agent 'vanilla' (agents there: aerobelief, random)" in err
    assert main(["export", "uavon", str(out), str(tmp_path / "u"), "--agent", "random"]) == 2
    assert "none of its 1 episode records can be read" in capsys.readouterr().err


# ---- bar charts -----------------------------------------------------------------------------------


def chart_agents() -> dict[str, list[dict[str, Any]]]:
    return {
        "aerobelief": [full_record("a", True), full_record("b"), full_record("c", termination="collision")],
        "random": [full_record("a", termination="step_limit"), full_record("b", termination="step_limit")],
    }


def test_every_bar_has_its_interval_and_value_and_a_zero_bar_shows() -> None:
    agents = chart_agents()
    fig = outcome_chart(agents)
    assert fig.legend == ["SR", "OSR", "SPL"]
    assert any("Wilson" in t and "Student t" in t for t in fig.texts)
    values = [t for t in fig.texts if re.fullmatch(r"\d+\.\d", t)]
    assert len(values) == 6  # a value over each of 3 series x 2 agents
    assert values.count("0.0") == 3 and "33.3" in values  # random: all zero; aerobelief SR 1 of 3
    for si, name in enumerate(("SR", "OSR", "SPL")):
        for agent in agents:
            x0, y0, _, y1 = fig.marks[f"{name}/{agent}/bar"]
            assert y1 - y0 >= 3, "a zero bar keeps a visible stub"
            # Beside the whisker (the bar's centre) and above the axis line (its last row).
            assert np.all(fig.image[y0:y1, x0 : x0 + 8] == BAR_BGR[si])
    # The SR of 1 in 3: a whisker from the Wilson bounds, drawn in black through the bar's top.
    _, bar_top, _, base = fig.marks["SR/aerobelief/bar"]
    ix0, hi_y, ix1, lo_y = fig.marks["SR/aerobelief/interval"]
    e = rate_estimate(1, 3)
    assert hi_y < bar_top < lo_y < base
    height = (base - bar_top) / e.value  # pixels of 100 %
    assert base - hi_y == pytest.approx(e.hi * height, abs=2)
    assert base - lo_y == pytest.approx(e.lo * height, abs=2)
    column = fig.image[hi_y : lo_y + 1, (ix0 + ix1) // 2]
    assert np.all(column == 0)
    # A zero rate of 2 episodes still has an upper bound: its whisker rises above the stub.
    _, zero_top, _, _ = fig.marks["SR/random/bar"]
    assert fig.marks["SR/random/interval"][1] < zero_top - 50


def test_the_termination_chart_shows_stop_precision_with_intervals() -> None:
    fig = termination_chart(chart_agents())
    assert fig.legend == ["collision", "step limit", "explicit stop", "stop precision"]
    assert "stop precision/aerobelief/interval" in fig.marks
    assert any(t.startswith("Termination modes") for t in fig.texts) and "n=3" in fig.texts


# ---- episode figures ------------------------------------------------------------------------------


class Belief(GridMap):
    """The layers a figure reads, over the search box."""

    def __init__(self, half_m: float) -> None:
        g = GridMap.around(0.0, 0.0, half_m, 2.0)
        super().__init__(g.origin_north_m, g.origin_east_m, g.resolution_m, g.rows, g.cols)
        self.fused = np.zeros(self.shape, np.float32)
        self.fused[self.rows // 2 :, self.cols // 2 :] = 1.0  # the north-east quarter
        self.intuition = self.fused.copy()
        self.evidence = np.zeros(self.shape, np.float32)


def fake_episode(trajectory: list[dict[str, float]]) -> SimpleNamespace:
    """An episode that flew past the east side of its ±50 m box, over ±60 m of terrain."""
    terrain = SimpleNamespace(
        origin_north_m=-60.0, origin_east_m=-60.0, cell_m=1.0, colors_rgb=np.full((120, 120, 3), 90, np.uint8)
    )
    tree = CoverageQuadtree(QuadtreeConfig(), 0.0, 0.0, 50.0)
    rec = full_record("s1-00003", termination="step_limit", trajectory=trajectory)
    return SimpleNamespace(
        record=rec,
        agent=SimpleNamespace(belief=Belief(50.0), coverage=tree),
        scene=SimpleNamespace(terrain=terrain, objects=[]),
        coverage=tree,
    )


def near(img: np.ndarray, xy: tuple[int, int], bgr: tuple[int, ...]) -> bool:
    x, y = xy
    return bool(np.any(np.all(img[y - 1 : y + 2, x - 1 : x + 2] == bgr, axis=-1)))


def test_an_episode_figure_covers_box_and_trajectory_with_legend_and_colour_bars() -> None:
    traj = [pose(0.0, 0.0), pose(0.0, 40.0), pose(10.0, 72.0)]  # 22 m past the box's east side
    sim = fake_episode(traj)
    fig = trajectory_figure(sim, search_half_m=50.0, size_px=300)
    assert fig.legend == [
        "trajectory",
        "start",
        "end point (step_limit)",
        "target: crate",
        "search box +/-50 m",
        "no data (outside terrain / grid)",
    ]
    assert fig.colorbars == ["belief value (fused, intuition, evidence)", "quadtree leaf coverage"]
    assert any(t.startswith("s1-00003 crate (small): step_limit") for t in fig.texts)
    extent = episode_extent(sim.record, 50.0, 300)
    assert extent.half_m >= 72.0
    sx, sy, sx1, sy1 = fig.marks["panel/scene"]
    assert (sx1 - sx + 1, sy1 - sy + 1) == (300, 300)
    scene = fig.image[sy : sy1 + 1, sx : sx1 + 1]
    for p in (*traj, pose(50.0, 50.0), pose(-50.0, -50.0)):
        x, y = extent.px(p["north_m"], p["east_m"])
        assert 0 <= x < 300 and 0 <= y < 300, "inside the rendered panel"
    assert near(scene, extent.px(5.0, 56.0), TRAJECTORY_BGR), "the leg beyond the box is drawn"
    assert near(scene, extent.px(50.0, -50.0), BOX_BGR), "the box's north-west corner"
    assert tuple(scene[extent.px(-40.0, 68.0)[::-1]]) == NO_DATA_BGR, "no terrain past 60 m east"
    fx, fy, fx1, fy1 = fig.marks["panel/fused"]
    fused = fig.image[fy : fy1 + 1, fx : fx1 + 1]
    ne, sw = fused[extent.px(30.0, 30.0)[::-1]], fused[extent.px(-30.0, -30.0)[::-1]]
    assert int(ne.sum()) > int(sw.sum()) + 300, "the belief's north-east quarter is lit"
    assert near(fused, extent.px(5.0, 56.0), TRAJECTORY_BGR)
