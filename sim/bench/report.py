"""`aerobelief report DIR`: Markdown tables in the shape of the paper's `tab:main` and `tab:ablation`
with 95 % confidence intervals, and PNG plots, all computed from the episode records on disk.

Bar charts carry a 95 % interval on every bar (Wilson for rates, Student t for mean SPL) and its
value; a zero bar still shows as a thin stub. Trajectory figures re-simulate the chosen episodes
(episodes replay identically) to recover the final intuition, evidence and fused layers and the
coverage quadtree, as in `fig:qualitative`; every panel shares one north-up extent that covers the
search box, the whole trajectory and the target, under one legend and the layers' colour bars.

A record that cannot be read (cut off mid-write, not JSON, fields missing) is left out and listed
in the report; a directory where no record can be read is refused.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from companion.config import ConfigError, MissionConfig, parse_config
from companion.geometry import GridMap
from companion.telemetry.replay import RecordError, read_json
from sim.bench.metrics import SIZE_CLASSES, TERMINATIONS, UNFINISHED, score, scored, summarize
from sim.bench.protocol import UAV_ON
from sim.figures import (
    BLACK,
    BOX_BGR,
    END_BGR,
    NO_DATA_BGR,
    START_BGR,
    TARGET_BGR,
    Figure,
    LegendEntry,
    colour_bar,
    draw_end_point,
    draw_target,
    fit_scale,
    hstack,
    legend_strip,
    text_width,
    titled,
    vstack,
)
from sim.world.preview import (
    MAP_PX_PER_M,
    SEARCH_HALF_M,
    top_down_map,
)

Z95 = 1.959964
T975 = (12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
        2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
        2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423)  # fmt: skip
"""Student t 97.5 % quantiles for 1..30 degrees of freedom."""
EXTENT_MARGIN_M = 5.0
"""World margin of an episode figure around the search box, trajectory and target."""
TRAJECTORY_BGR = (255, 255, 0)
BAR_BGR = ((200, 120, 40), (60, 160, 60), (60, 60, 200), (40, 180, 200))
ABLATION_ORDER = (
    "vanilla",
    "no-dual-layer",
    "no-evidence",
    "no-object-reasoning",
    "no-qualification",
    "no-regional",
    "no-commitment",
    "aerobelief",
)
ABLATION_LABELS = {
    "vanilla": "Vanilla",
    "no-dual-layer": "w/o Dual-Layer Belief Mapping",
    "no-evidence": "w/o Evidence Layer",
    "no-object-reasoning": "w/o Object-Conditioned Reasoning",
    "no-qualification": "w/o Evidence Qualification",
    "no-regional": "w/o Regional Guidance",
    "no-commitment": "w/o Commitment Memory",
    "aerobelief": "AeroBelief",
}
METRIC_KEYS = ("success", "oracle_success", "spl", "collision", "max_cov", "distance_to_target_m")
FINISHED_FIELDS = (
    "map_name",
    "episode",
    "observer",
    "start_pose",
    "trajectory",
    "actions",
    "target.name",
    "target.size_class",
    "target.position_ned",
    *(f"metrics.{k}" for k in METRIC_KEYS),
)
"""What a finished record must hold for the tables, the figures and the export."""
POSE_KEYS = ("north_m", "east_m", "down_m", "yaw_deg")


@dataclass(frozen=True, slots=True)
class Estimate:
    """A rate or mean in [0, 1] over ``n`` episodes and its 95 % interval."""

    value: float
    lo: float
    hi: float
    n: int

    def cell(self) -> str:
        """``value [lo, hi]`` in %, as the tables print it."""
        return f"{_pct(self.value)} [{_pct(self.lo)}, {_pct(self.hi)}]"


def wilson_interval(successes: float, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return 0.0, 0.0
    p = successes / n
    denom = 1.0 + Z95**2 / n
    centre = (p + Z95**2 / (2 * n)) / denom
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def t_quantile_975(dof: int) -> float:
    """Student t 97.5 % quantile: tabled to 30 degrees of freedom, then the Cornish-Fisher expansion
    (error below 1e-4 there)."""
    if dof <= len(T975):
        return T975[dof - 1]
    z, v = Z95, float(dof)
    return (
        z
        + (z**3 + z) / (4 * v)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * v**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * v**3)
    )


def mean_interval(values: Sequence[float]) -> tuple[float, float]:
    """95 % Student t interval of the mean of values in [0, 1] (SPL, MaxCov), clipped to [0, 1].

    One value bounds nothing: the interval is then all of [0, 1]; none gives (0, 0)."""
    n = len(values)
    if n < 2:
        return (0.0, 1.0) if n else (0.0, 0.0)
    m = float(np.mean(values))
    half = t_quantile_975(n - 1) * float(np.std(values, ddof=1)) / math.sqrt(n)
    return max(0.0, m - half), min(1.0, m + half)


def rate_estimate(successes: float, n: int) -> Estimate:
    lo, hi = wilson_interval(successes, n)
    return Estimate(successes / n if n else 0.0, lo, hi, n)


def mean_estimate(values: Sequence[float]) -> Estimate:
    lo, hi = mean_interval(values)
    return Estimate(float(np.mean(values)) if values else 0.0, lo, hi, len(values))


def mcnemar_exact_p(wins: int, losses: int) -> float:
    """Two-sided exact McNemar (sign) test of paired successes.

    Over the discordant episodes only (one agent succeeded, the other did not), ``wins + losses = n``;
    under "no difference" the wins are Binomial(n, 1/2), so
    ``p = min(1, 2 * sum_{i <= min(wins, losses)} C(n, i) / 2**n)``.
    """
    n = wins + losses
    tail = sum(math.comb(n, i) for i in range(min(wins, losses) + 1))
    return min(1.0, 2.0 * tail / 2.0**n)


def paired_table(agents: dict[str, list[dict[str, Any]]], reference: str = "aerobelief") -> str:
    """``reference`` against every other agent on the episodes both ran (an errored or aborted one a
    failure): SR of each there, the discordant pairs (reference won / lost) and the exact McNemar
    p-value of the difference."""
    by_id = {r["episode_id"]: r for r in scored(agents[reference])}
    rows = [
        f"| Agent | Paired episodes | SR {reference} | SR agent | {reference} won | {reference} lost "
        "| McNemar p |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, recs in agents.items():
        if name == reference:
            continue
        pairs = [
            (bool(score(by_id[r["episode_id"]], "success")), bool(score(r, "success")))
            for r in scored(recs)
            if r["episode_id"] in by_id
        ]
        if not pairs:
            continue
        won = sum(ref and not other for ref, other in pairs)
        lost = sum(other and not ref for ref, other in pairs)
        rows.append(
            f"| {name} | {len(pairs)} | {_pct(sum(ref for ref, _ in pairs) / len(pairs))} | "
            f"{_pct(sum(other for _, other in pairs) / len(pairs))} | {won} | {lost} | "
            f"{mcnemar_exact_p(won, lost):.3g} |"
        )
    return "\n".join(rows)


# ---- reading records ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BenchRecords:
    """The readable episode records of a bench directory per agent, and the files that were not."""

    agents: dict[str, list[dict[str, Any]]]
    unreadable: list[RecordError]


def _field(record: dict[str, Any], dotted: str) -> Any:
    value: Any = record
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def _is_pose(v: Any) -> bool:
    return isinstance(v, dict) and all(_is_number(v.get(k)) for k in POSE_KEYS)


def record_problem(record: Any) -> str | None:
    """Why an episode record cannot be used by the report or the export, or None."""
    if not isinstance(record, dict):
        return f"expected a JSON object, got {type(record).__name__}"
    termination = record.get("termination")
    if termination is not None and termination not in (*TERMINATIONS, *UNFINISHED):
        return f"unknown termination {termination!r} (one of {', '.join((*TERMINATIONS, *UNFINISHED))})"
    required = ("episode_id", "termination", *(FINISHED_FIELDS if termination in TERMINATIONS else ()))
    # A missing section is named once ("metrics"), not as each of its fields.
    missing = [f if _field(record, f.split(".")[0]) is not None else f.split(".")[0] for f in required]
    missing = list(dict.fromkeys(f for f in missing if _field(record, f) is None))
    if missing:
        return f"missing field{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
    if termination in UNFINISHED:  # counted, not scored: the id and termination are enough
        return None
    traj = record["trajectory"]
    if not isinstance(traj, list) or not traj or not all(_is_pose(p) for p in traj):
        return "trajectory is not a non-empty list of poses (north_m, east_m, down_m, yaw_deg)"
    if not _is_pose(record["start_pose"]):
        return "start_pose is not a pose (north_m, east_m, down_m, yaw_deg)"
    actions = record["actions"]
    if not isinstance(actions, list) or not all(isinstance(a, dict) and "action" in a for a in actions):
        return "actions is not a list of decisions with an action each"
    bad = [k for k in METRIC_KEYS if not _is_number(record["metrics"][k])]
    if bad:
        return f"metrics {', '.join(bad)} not numbers"
    pos = record["target"]["position_ned"]
    if not isinstance(pos, list) or len(pos) != 3 or not all(_is_number(v) for v in pos):
        return "target.position_ned is not [north, east, down]"
    if record["target"]["size_class"] not in SIZE_CLASSES:
        return f"target.size_class {record['target']['size_class']!r} not one of {', '.join(SIZE_CLASSES)}"
    return None


def read_record(path: Path) -> dict[str, Any]:
    """One episode record; RecordError saying why it cannot be used."""
    record = read_json(path)
    problem = record_problem(record)
    if problem is not None:
        raise RecordError(path, problem)
    assert isinstance(record, dict)
    return record


def read_records(bench_dir: Path, agents: Sequence[str] | None = None) -> BenchRecords:
    """The records of ``bench_dir/<agent>/episodes/*.json`` (every agent, or ``agents``), each file
    that cannot be used left out and listed. ConfigError naming the directory when it holds no
    records of those agents, or none of them can be read."""
    if not bench_dir.is_dir():
        raise ConfigError(f"{bench_dir}: no such directory; pass the --out directory of `aerobelief bench`")
    dirs = {p.name: p for p in sorted(bench_dir.iterdir()) if (p / "episodes").is_dir()}
    if agents is not None:
        for a in agents:
            if a not in dirs:
                raise ConfigError(
                    f"{bench_dir}: no records for agent {a!r} (agents there: {', '.join(dirs) or 'none'}); "
                    "pass --agent NAME"
                )
        dirs = {a: dirs[a] for a in agents}
    readable: dict[str, list[dict[str, Any]]] = {}
    unreadable: list[RecordError] = []
    files = 0
    for name, folder in dirs.items():
        for path in sorted((folder / "episodes").glob("*.json")):
            files += 1
            try:
                rec = read_record(path)
            except RecordError as err:
                unreadable.append(err)
                continue
            readable.setdefault(name, []).append(rec)  # an agent without one readable record is left out
    if files == 0:
        raise ConfigError(
            f"{bench_dir}: no <agent>/episodes/*.json records; run `aerobelief bench --out {bench_dir}` first"
        )
    if not readable:
        raise ConfigError(
            f"{bench_dir}: none of its {files} episode records can be read (first: {unreadable[0]}); "
            f"delete them and run `aerobelief bench --out {bench_dir} --resume` to run those episodes again"
        )
    return BenchRecords(readable, unreadable)


def unreadable_lines(unreadable: Sequence[RecordError], bench_dir: Path) -> list[str]:
    """The report's note of the records left out, paths relative to ``bench_dir``."""
    if not unreadable:
        return []
    items = [f"{_relative(e.path, bench_dir)}: {e.reason}" for e in unreadable]
    if len(items) == 1:
        return [f"1 record could not be read: {items[0]}", ""]
    return [f"{len(items)} records could not be read:", "", *(f"- {i}" for i in items), ""]


def _relative(path: Path, root: Path) -> Path:
    try:
        return path.relative_to(root)
    except ValueError:
        return path


# ---- tables ---------------------------------------------------------------------------------------


def _ok(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in records if r.get("termination") in TERMINATIONS]


def _pct(x: float) -> str:
    return f"{100.0 * x:.2f}"


def _rate(records: Sequence[dict[str, Any]], key: str) -> Estimate:
    """``metrics.Rate`` with its interval: an errored or aborted record counts 0."""
    return rate_estimate(sum(score(r, key) for r in records), len(records))


def _mean(records: Sequence[dict[str, Any]], key: str) -> Estimate:
    return mean_estimate([score(r, key) for r in records])


def _share(records: Sequence[dict[str, Any]], termination: str) -> Estimate:
    return rate_estimate(sum(r["termination"] == termination for r in records), len(records))


def _stop_precision(records: Sequence[dict[str, Any]]) -> Estimate:
    """Successful explicit stops over explicit stops (as ``metrics.StopPrecision``), with its interval."""
    return _rate([r for r in records if r["termination"] == "stop"], "success")


def main_table(agents: dict[str, list[dict[str, Any]]]) -> str:
    head = "| Method | " + " | ".join(
        f"{s.capitalize()} SR | {s.capitalize()} OSR | {s.capitalize()} SPL" for s in SIZE_CLASSES
    )
    head += " | Total SR [95% CI] | Total OSR [95% CI] | Total SPL [95% CI] |"
    sep = "|" + "---|" * (1 + 3 * len(SIZE_CLASSES) + 3)
    rows = [head, sep]
    for name, recs in agents.items():
        done = scored(recs)
        cells = [name]
        for s in SIZE_CLASSES:
            rs = [r for r in done if _field(r, "target.size_class") == s]
            for key in ("success", "oracle_success", "spl"):
                cells.append(_pct(float(np.mean([score(r, key) for r in rs]))) if rs else "-")
        cells += [
            _rate(done, "success").cell(),
            _rate(done, "oracle_success").cell(),
            _mean(done, "spl").cell(),
        ]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def ablation_table(agents: dict[str, list[dict[str, Any]]]) -> str:
    rows = ["| Variant | SR [95% CI] | OSR | SPL | Coll. | MaxCov |", "|---|---|---|---|---|---|"]
    for name in ABLATION_ORDER:
        if name not in agents:
            continue
        done = scored(agents[name])
        s = summarize(name, done, 0.0)
        rows.append(
            f"| {ABLATION_LABELS[name]} | {_rate(done, 'success').cell()} | {_pct(s['osr'])} | "
            f"{_pct(s['spl'])} | {_pct(s['collision_rate'])} | {_pct(s['max_cov'])} |"
        )
    return "\n".join(rows)


def termination_table(agents: dict[str, list[dict[str, Any]]]) -> str:
    rows = [
        "| Agent | Collision | Step limit | Explicit stop | Errored | Aborted | Stop precision [95% CI] "
        "| Left the box |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, recs in agents.items():
        s = summarize(name, recs, 0.0)
        t = s["termination"]
        unchecked = f" ({s['box_unchecked']} unchecked)" if s["box_unchecked"] else ""
        rows.append(
            f"| {name} | {_pct(t['collision'])} | {_pct(t['step_limit'])} | {_pct(t['stop'])} | "
            f"{_pct(t['error'])} | {_pct(t['aborted'])} | {_stop_precision(_ok(recs)).cell()} | "
            f"{s['box_breaches']}{unchecked} |"
        )
    return "\n".join(rows)


def unfinished_lines(agents: dict[str, list[dict[str, Any]]]) -> list[str]:
    """The report's list of errored and aborted episodes (failures in every rate), or nothing."""
    items = [
        f"- {name} {u['episode_id']} ({u['termination']}): "
        + " ".join(str(u["error"] or "no reason recorded").split())[:200]
        for name, recs in agents.items()
        for u in summarize(name, recs, 0.0)["unfinished"]
    ]
    if not items:
        return []
    head = f"{len(items)} episode{'s' * (len(items) != 1)} did not finish, each a failure in SR, OSR and SPL:"
    return ["## Unfinished episodes", "", head, "", *items, ""]


# ---- bar charts -----------------------------------------------------------------------------------


def bar_chart(
    labels: Sequence[str], series: Mapping[str, Sequence[Estimate]], title: str, note: str
) -> Figure:
    """Grouped bars of values in [0, 1], one group per label: each bar with its 95 % interval as a
    whisker and its value (in %) above; under each group the label and its episode count.

    ``marks`` names each bar ``SERIES/LABEL/bar`` and each whisker ``SERIES/LABEL/interval``."""
    bar_w, gap, pad, left, top, plot_h = 36, 6, 28, 58, 70, 240
    label_scale, value_scale = 0.42, 0.36
    bars_w = len(series) * (bar_w + gap) - gap
    groups_w = [max(bars_w + pad, text_width(label, label_scale) + 16) for label in labels]
    width = max(520, left + 10 + sum(groups_w) + 20)
    base = top + plot_h
    fig = Figure(np.full((base + 46, width, 3), 255, np.uint8))
    img = fig.image
    fig.text(title, (left, 26), fit_scale(title, width - left - 10, 0.6))

    def y(v: float) -> int:
        return top + round(plot_h * (1.0 - min(1.0, max(0.0, v))))

    for k in range(6):
        cv2.line(img, (left, y(k / 5)), (width - 10, y(k / 5)), (225, 225, 225), 1)
        tick = f"{k * 20}%"
        fig.text(tick, (left - 8 - text_width(tick, 0.4), y(k / 5) + 4), 0.4, (80, 80, 80))
    x0 = left + 10
    for gi, (label, group_w) in enumerate(zip(labels, groups_w, strict=True)):
        bx = x0 + (group_w - bars_w) // 2
        for si, (name, estimates) in enumerate(series.items()):
            e = estimates[gi]
            xa = bx + si * (bar_w + gap)
            xb, xc = xa + bar_w - 1, xa + bar_w // 2
            # A zero bar keeps a 3 px stub: a measured 0 must not look like a missing bar.
            y_top = min(y(e.value), base - 3)
            cv2.rectangle(img, (xa, y_top), (xb, base), BAR_BGR[si % len(BAR_BGR)], -1)
            y_hi, y_lo = y(e.hi), y(e.lo)
            cv2.line(img, (xc, y_hi), (xc, y_lo), BLACK, 1)
            for yy in (y_hi, y_lo):
                cv2.line(img, (xc - 5, yy), (xc + 5, yy), BLACK, 1)
            fig.marks[f"{name}/{label}/bar"] = (xa, y_top, xb, base)
            fig.marks[f"{name}/{label}/interval"] = (xc - 5, y_hi, xc + 5, y_lo)
            value = f"{100.0 * e.value:.1f}"
            fig.text(value, (xc - text_width(value, value_scale) // 2, min(y_hi, y_top) - 5), value_scale)
        centre = x0 + group_w // 2
        # The group's episodes; a ratio over a subset (stop precision: of the stops) counts fewer.
        n = f"n={max(est[gi].n for est in series.values())}"
        fig.text(label, (centre - text_width(label, label_scale) // 2, base + 18), label_scale)
        fig.text(n, (centre - text_width(n, 0.36) // 2, base + 36), 0.36, (80, 80, 80))
        x0 += group_w
    cv2.line(img, (left, base), (width - 10, base), BLACK, 1)
    legend = legend_strip(
        [LegendEntry(name, "fill", BAR_BGR[i % len(BAR_BGR)]) for i, name in enumerate(series)], width
    )
    caption = Figure(np.full((22, width, 3), 255, np.uint8))
    caption.text(note, (left, 15), 0.38, (80, 80, 80))
    return vstack([fig, legend, caption])


INTERVAL_NOTE = "whiskers: 95 % intervals (Wilson for rates, Student t for mean SPL)"


def outcome_chart(agents: dict[str, list[dict[str, Any]]]) -> Figure:
    """SR, OSR and SPL per agent over all its episodes (an errored or aborted one a failure)."""
    done = {n: scored(recs) for n, recs in agents.items()}
    series = {
        "SR": [_rate(done[n], "success") for n in agents],
        "OSR": [_rate(done[n], "oracle_success") for n in agents],
        "SPL": [_mean(done[n], "spl") for n in agents],
    }
    return bar_chart(
        list(agents), series, "SR / OSR / SPL per agent (%)", INTERVAL_NOTE + "; n: episodes run"
    )


def termination_chart(agents: dict[str, list[dict[str, Any]]]) -> Figure:
    """How the episodes ended (the rest errored or aborted), and the stop precision, per agent."""
    done = {n: scored(recs) for n, recs in agents.items()}
    series = {
        "collision": [_share(done[n], "collision") for n in agents],
        "step limit": [_share(done[n], "step_limit") for n in agents],
        "explicit stop": [_share(done[n], "stop") for n in agents],
        "stop precision": [_stop_precision(done[n]) for n in agents],
    }
    return bar_chart(
        list(agents),
        series,
        "Termination modes (% of episodes), stop precision (% of stops)",
        "whiskers: 95 % Wilson intervals; n: episodes run (stop precision: of the explicit stops)",
    )


# ---- episode figures ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Extent:
    """A square of ``half_m`` around (north_m, east_m) drawn as ``size_px`` pixels, north up, east
    right: the one world-to-pixel mapping every panel of an episode figure shares."""

    north_m: float
    east_m: float
    half_m: float
    size_px: int

    @property
    def m_per_px(self) -> float:
        return 2.0 * self.half_m / self.size_px

    def px(self, north_m: float, east_m: float) -> tuple[int, int]:
        return (
            math.floor((east_m - self.east_m + self.half_m) / self.m_per_px),
            math.floor((self.north_m + self.half_m - north_m) / self.m_per_px),
        )

    def pixel_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(north, east) of every pixel centre, each of shape (size_px, size_px)."""
        c = (np.arange(self.size_px) + 0.5) * self.m_per_px
        north = np.repeat((self.north_m + self.half_m - c)[:, None], self.size_px, axis=1)
        east = np.repeat((self.east_m - self.half_m + c)[None, :], self.size_px, axis=0)
        return north, east


def episode_extent(record: dict[str, Any], search_half_m: float, size_px: int) -> Extent:
    """Around the start: the search box, the whole trajectory and the target, plus a margin."""
    s = record["start_pose"]
    n0, e0 = float(s["north_m"]), float(s["east_m"])
    t = record["target"]["position_ned"]
    points = [(p["north_m"], p["east_m"]) for p in record["trajectory"]] + [(t[0], t[1])]
    reach = max([search_half_m] + [max(abs(n - n0), abs(e - e0)) for n, e in points])
    return Extent(n0, e0, reach + EXTENT_MARGIN_M, size_px)


def _scene_panel(scene: Any, extent: Extent) -> np.ndarray:
    """The scene from above over ``extent``; ground beyond the generated terrain is NO_DATA grey."""
    terrain = scene.terrain
    full = top_down_map(scene)
    s = extent.m_per_px * MAP_PX_PER_M  # map pixels per panel pixel
    # Panel pixel u spans east e0 - half + [u, u + 1) * m_per_px, map pixel x spans origin +
    # [x, x + 1) / MAP_PX_PER_M; warpAffine puts pixel centres at integers, hence the half pixels.
    bx = (extent.east_m - extent.half_m - terrain.origin_east_m) * MAP_PX_PER_M + 0.5 * s - 0.5
    top_n = extent.north_m + extent.half_m
    by = full.shape[0] - (top_n - terrain.origin_north_m) * MAP_PX_PER_M + 0.5 * s - 0.5
    m = np.array([[s, 0.0, bx], [0.0, s, by]], np.float64)
    return cv2.warpAffine(
        full, m, (extent.size_px, extent.size_px), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT, borderValue=NO_DATA_BGR,
    )  # fmt: skip


def _layer_panel(grid: GridMap, values: np.ndarray, extent: Extent) -> np.ndarray:
    """One belief layer (values 0..1, rows north, columns east) over ``extent`` in the INFERNO colour
    map; cells outside the grid NO_DATA grey."""
    north, east = extent.pixel_centres()
    i, j = grid.world_to_cell(north, east)
    inside = grid.in_bounds(i, j)
    v = np.zeros(north.shape, np.float32)
    v[inside] = np.clip(np.nan_to_num(values[i[inside], j[inside]].astype(np.float32)), 0.0, 1.0)
    img = cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    img[~inside] = NO_DATA_BGR
    return img


def _quadtree_panel(tree: Any, extent: Extent) -> np.ndarray:
    """The coverage quadtree's leaves over ``extent``, filled by coverage in the VIRIDIS colour map."""
    img = np.full((extent.size_px, extent.size_px, 3), NO_DATA_BGR, np.uint8)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[None, :], cv2.COLORMAP_VIRIDIS)[0]
    for lf in tree.leaves():
        a = extent.px(lf.north_min + lf.size_m, lf.east_min)
        b = extent.px(lf.north_min, lf.east_min + lf.size_m)
        colour = tuple(int(c) for c in lut[round(255 * min(1.0, max(0.0, float(lf.coverage))))])
        cv2.rectangle(img, a, b, colour, -1)
        cv2.rectangle(img, a, b, (90, 90, 90), 1)
    return img


def _draw_box(img: np.ndarray, extent: Extent, half_m: float) -> None:
    """The search box of ``half_m`` around the start (the extent's centre)."""
    n0, e0 = extent.north_m, extent.east_m
    cv2.rectangle(img, extent.px(n0 + half_m, e0 - half_m), extent.px(n0 - half_m, e0 + half_m), BOX_BGR, 1)


def _draw_episode(img: np.ndarray, extent: Extent, record: dict[str, Any]) -> None:
    """Trajectory, start, end point and target, as the legend shows them."""
    traj = record["trajectory"]
    pts = np.array([extent.px(p["north_m"], p["east_m"]) for p in traj], np.int32)
    cv2.polylines(img, [pts], False, TRAJECTORY_BGR, 2, cv2.LINE_AA)
    s = record["start_pose"]
    cv2.circle(img, extent.px(s["north_m"], s["east_m"]), 6, START_BGR, 2, cv2.LINE_AA)
    draw_end_point(img, extent.px(traj[-1]["north_m"], traj[-1]["east_m"]))
    t = record["target"]["position_ned"]
    draw_target(img, extent.px(t[0], t[1]))


def _panel(img: np.ndarray, name: str, title: str) -> Figure:
    """A titled panel; ``marks`` keeps its image area as ``panel/NAME``."""
    fig = Figure(img, marks={f"panel/{name}": (0, 0, img.shape[1] - 1, img.shape[0] - 1)})
    return titled(fig, title)


def trajectory_figure(sim: Any, search_half_m: float = SEARCH_HALF_M, size_px: int = 300) -> Figure:
    """The episode over the scene and the fused map, beside the intuition and evidence layers and the
    coverage quadtree: one extent, one legend, a colour bar per colour map. ``marks`` holds each
    panel's area (``panel/scene``, ``panel/fused``, ``panel/intuition``, ``panel/evidence``,
    ``panel/quadtree``), all drawn at ``episode_extent``."""
    record, agent = sim.record, sim.agent
    extent = episode_extent(record, search_half_m, size_px)
    scene = _scene_panel(sim.scene, extent)
    _draw_box(scene, extent, search_half_m)
    _draw_episode(scene, extent, record)
    panels = [_panel(scene, "scene", "scene + trajectory")]
    belief = getattr(agent, "belief", None)
    if belief is not None:
        for name, values in (
            ("fused", belief.fused),
            ("intuition", belief.intuition),
            ("evidence", belief.evidence),
        ):
            img = _layer_panel(belief, values, extent)
            _draw_box(img, extent, search_half_m)
            if name == "fused":
                _draw_episode(img, extent, record)
            panels.append(_panel(img, name, f"{name} belief" + (" + trajectory" if name == "fused" else "")))
    tree = getattr(agent, "coverage", None) or sim.coverage
    quad = _quadtree_panel(tree, extent)
    _draw_box(quad, extent, search_half_m)
    panels.append(_panel(quad, "quadtree", "coverage quadtree"))
    body = hstack(panels)
    t = record["target"]
    legend = legend_strip(
        [
            LegendEntry("trajectory", "line", TRAJECTORY_BGR),
            LegendEntry("start", "circle", START_BGR),
            LegendEntry(f"end point ({record['termination']})", "cross", END_BGR),
            LegendEntry(f"target: {t['name']}", "star", TARGET_BGR),
            LegendEntry(f"search box +/-{search_half_m:g} m", "box", BOX_BGR),
            LegendEntry("no data (outside terrain / grid)", "fill", NO_DATA_BGR),
        ],
        body.width,
    )
    bars = [colour_bar("quadtree leaf coverage", size_px, cv2.COLORMAP_VIRIDIS)]
    if belief is not None:
        bars.insert(0, colour_bar("belief value (fused, intuition, evidence)", size_px, cv2.COLORMAP_INFERNO))
    m = record["metrics"]
    caption = (
        f"{record['episode_id']} {t['name']} ({t['size_class']}): {record['termination']} at "
        f"{m['distance_to_target_m']:.1f} m, success {int(m['success'])}; "
        f"+/-{extent.half_m:.0f} m around the start, north up"
    )
    return titled(vstack([body, legend, hstack(bars)]), caption, strip_px=26)


# ---- the report -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Report:
    path: Path
    """``report.md``."""
    unreadable: list[RecordError]
    """The records left out, each naming its file and why."""


def _mission(bench_dir: Path, agent: str) -> MissionConfig:
    """The mission an agent ran with (its ``mission.json``), the defaults when the run kept none."""
    path = bench_dir / agent / "mission.json"
    return parse_config(MissionConfig, read_json(path), str(path)) if path.exists() else MissionConfig()


def write_report(out_dir: Path, episodes_to_plot: int = 3, agent_for_figures: str = "aerobelief") -> Report:
    """Write ``out_dir/report.md`` and its PNG plots from the records that can be read."""
    records = read_records(out_dir)
    agents = records.agents
    figs = out_dir / "figures"
    figs.mkdir(exist_ok=True)
    names = list(agents)
    sums = {n: summarize(n, recs, 0.0) for n, recs in agents.items()}
    outcome_chart(agents).save(figs / "sr_spl.png")
    termination_chart(agents).save(figs / "termination.png")
    lines = [
        f"# AeroBelief benchmark report: {out_dir.name}",
        "",
        f"Agents: {', '.join(names)}. Episodes per agent: "
        + ", ".join(f"{n} {sums[n]['episodes']}" for n in names)
        + ". Rates and SPL in %, 95 % intervals in brackets (Wilson for rates, Student t for SPL). "
        f"Every rate counts all episodes run, an errored or aborted one as a failure; success is a stop "
        f"within {UAV_ON.success_radius_m:g} m of the target without leaving the "
        f"+/-{UAV_ON.search_half_extent_m:g} m search box (the benchmark protocol's, not the mission's).",
        "",
        *unreadable_lines(records.unreadable, out_dir),
        *unfinished_lines(agents),
        "## Overall and size-stratified (shape of tab:main)",
        "",
        main_table(agents),
        "",
    ]
    if any(n in agents for n in ABLATION_ORDER[:-1]):
        lines += ["## Ablations (shape of tab:ablation)", "", ablation_table(agents), ""]
    if len(agents) > 1 and agent_for_figures in agents:
        lines += [
            f"## Paired against {agent_for_figures} (same episodes)",
            "",
            paired_table(agents, agent_for_figures),
            "",
        ]
    lines += ["## Termination modes and stop precision", "", termination_table(agents), ""]
    lines += ["![SR/SPL](figures/sr_spl.png)", "", "![Termination](figures/termination.png)", ""]
    if episodes_to_plot > 0 and agent_for_figures in agents:
        from sim.bench.episodes import episode_from_uavon
        from sim.bench.runner import simulate_episode

        mission = _mission(out_dir, agent_for_figures)
        done = _ok(agents[agent_for_figures])
        chosen = sorted(done, key=lambda r: (-r["metrics"]["success"], r["episode_id"]))[:episodes_to_plot]
        lines += ["## Qualitative episodes (shape of fig:qualitative)", ""]
        for rec in chosen:
            sim = simulate_episode(
                episode_from_uavon(rec["episode"]), agent_for_figures, mission, rec["observer"]
            )
            fig = figs / f"episode_{rec['episode_id']}.png"
            trajectory_figure(sim, UAV_ON.search_half_extent_m).save(fig)
            lines += [f"![{rec['episode_id']}](figures/{fig.name})", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return Report(path, records.unreadable)
