"""`aerobelief report DIR`: Markdown tables in the shape of the paper's `tab:main` and `tab:ablation`
with 95 % confidence intervals, and PNG plots, all computed from the episode records on disk.

Trajectory figures re-simulate the chosen episodes (episodes replay identically) to recover the
final intuition, evidence and fused layers and the coverage quadtree, as in `fig:qualitative`.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sim.bench.metrics import SIZE_CLASSES, TERMINATIONS, summarize

Z95 = 1.959964
SCENE_HALF_M = 60.0
"""Half side of the scene panel around the start for agents without a belief grid (box + margin)."""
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


def wilson_interval(successes: float, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return 0.0, 0.0
    p = successes / n
    denom = 1.0 + Z95**2 / n
    centre = (p + Z95**2 / (2 * n)) / denom
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: Sequence[float]) -> tuple[float, float]:
    """95 % normal-approximation interval of a mean (SPL, MaxCov)."""
    n = len(values)
    if n < 2:
        v = values[0] if values else 0.0
        return v, v
    m = float(np.mean(values))
    half = Z95 * float(np.std(values, ddof=1)) / math.sqrt(n)
    return m - half, m + half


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
    """``reference`` against every other agent on the episodes both completed: SR of each there, the
    discordant pairs (reference won / lost) and the exact McNemar p-value of the difference."""
    by_id = {r["episode_id"]: r for r in _ok(agents[reference])}
    rows = [
        f"| Agent | Paired episodes | SR {reference} | SR agent | {reference} won | {reference} lost "
        "| McNemar p |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, recs in agents.items():
        if name == reference:
            continue
        pairs = [
            (bool(by_id[r["episode_id"]]["metrics"]["success"]), bool(r["metrics"]["success"]))
            for r in _ok(recs)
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


def load_agent_records(out_dir: Path) -> dict[str, list[dict[str, Any]]]:
    agents: dict[str, list[dict[str, Any]]] = {}
    for sub in sorted(p for p in out_dir.iterdir() if (p / "episodes").is_dir()):
        agents[sub.name] = [json.loads(f.read_text()) for f in sorted((sub / "episodes").glob("*.json"))]
    return agents


def _ok(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in records if r.get("termination") in TERMINATIONS]


def _pct(x: float) -> str:
    return f"{100.0 * x:.2f}"


def _rate_ci(records: Sequence[dict[str, Any]], key: str) -> str:
    n = len(records)
    k = sum(r["metrics"][key] for r in records)
    lo, hi = wilson_interval(k, n)
    return f"{_pct(k / n if n else 0.0)} [{_pct(lo)}, {_pct(hi)}]"


def _mean_ci(records: Sequence[dict[str, Any]], key: str) -> str:
    vals = [float(r["metrics"][key]) for r in records]
    lo, hi = mean_interval(vals)
    return f"{_pct(float(np.mean(vals)) if vals else 0.0)} [{_pct(lo)}, {_pct(hi)}]"


def main_table(agents: dict[str, list[dict[str, Any]]]) -> str:
    head = "| Method | " + " | ".join(
        f"{s.capitalize()} SR | {s.capitalize()} OSR | {s.capitalize()} SPL" for s in SIZE_CLASSES
    )
    head += " | Total SR [95% CI] | Total OSR [95% CI] | Total SPL [95% CI] |"
    sep = "|" + "---|" * (1 + 3 * len(SIZE_CLASSES) + 3)
    rows = [head, sep]
    for name, recs in agents.items():
        done = _ok(recs)
        cells = [name]
        for s in SIZE_CLASSES:
            rs = [r for r in done if r["target"]["size_class"] == s]
            for key in ("success", "oracle_success", "spl"):
                cells.append(_pct(float(np.mean([r["metrics"][key] for r in rs]))) if rs else "-")
        cells += [_rate_ci(done, "success"), _rate_ci(done, "oracle_success"), _mean_ci(done, "spl")]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def ablation_table(agents: dict[str, list[dict[str, Any]]]) -> str:
    rows = ["| Variant | SR [95% CI] | OSR | SPL | Coll. | MaxCov |", "|---|---|---|---|---|---|"]
    for name in ABLATION_ORDER:
        if name not in agents:
            continue
        done = _ok(agents[name])
        s = summarize(name, done, 0.0)
        rows.append(
            f"| {ABLATION_LABELS[name]} | {_rate_ci(done, 'success')} | {_pct(s['osr'])} | "
            f"{_pct(s['spl'])} | {_pct(s['collision_rate'])} | {_pct(s['max_cov'])} |"
        )
    return "\n".join(rows)


def termination_table(agents: dict[str, list[dict[str, Any]]]) -> str:
    rows = [
        "| Agent | Collision | Step limit | Explicit stop | Stop precision | Errors |",
        "|---|---|---|---|---|---|",
    ]
    for name, recs in agents.items():
        s = summarize(name, recs, 0.0)
        t = s["termination"]
        rows.append(
            f"| {name} | {_pct(t['collision'])} | {_pct(t['step_limit'])} | {_pct(t['stop'])} | "
            f"{_pct(s['stop_precision'])} | {s['errors']} |"
        )
    return "\n".join(rows)


def _bar_chart(path: Path, labels: Sequence[str], series: dict[str, Sequence[float]], title: str) -> None:
    """Grouped bars (values in [0, 1]) drawn with OpenCV: no plotting dependency."""
    colors = [(200, 120, 40), (60, 160, 60), (60, 60, 200), (40, 180, 200)]
    w_group = 40 + 26 * len(series)
    width, height, left, bottom = max(480, 80 + w_group * len(labels)), 420, 60, 120
    img = np.full((height, width, 3), 255, np.uint8)
    top = 40
    plot_h = height - bottom - top
    for k in range(6):
        y = top + int(plot_h * (1 - k / 5))
        cv2.line(img, (left, y), (width - 10, y), (225, 225, 225), 1)
        cv2.putText(img, f"{k * 20}", (10, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (80, 80, 80), 1)
    for gi, label in enumerate(labels):
        x0 = left + 20 + gi * w_group
        for si, (_name, vals) in enumerate(series.items()):
            v = max(0.0, min(1.0, float(vals[gi])))
            x = x0 + si * 26
            cv2.rectangle(
                img, (x, top + int(plot_h * (1 - v))), (x + 22, top + plot_h), colors[si % len(colors)], -1
            )
        org = (x0, top + plot_h + 14)
        cv2.putText(img, label[:18], org, cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1)
    for si, name in enumerate(series):
        cv2.rectangle(
            img,
            (left + si * 130, height - 30),
            (left + si * 130 + 14, height - 16),
            colors[si % len(colors)],
            -1,
        )
        cv2.putText(
            img, name, (left + si * 130 + 20, height - 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1
        )
    cv2.putText(img, title, (left, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def _layer_panel(values: np.ndarray, title: str, size_px: int = 300) -> np.ndarray:
    v = np.clip(np.nan_to_num(values.astype(np.float32)), 0.0, 1.0)
    img = cv2.applyColorMap((v * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)
    img = cv2.resize(img, (size_px, size_px), interpolation=cv2.INTER_NEAREST)
    img = cv2.flip(img, 0)  # rows north -> image up (row 0 at the bottom), columns east -> image right
    cv2.putText(img, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
    return img


def _scene_panel(sim: Any, size_px: int, half_m: float) -> np.ndarray:
    """The scene from above over the square of ``half_m`` around the start (the belief grid's
    extent), with the trajectory, start and target; ground beyond the terrain is left grey."""
    from sim.world.preview import MAP_PX_PER_M, top_down_map

    rec = sim.record
    start, t = rec["start_pose"], rec["target"]["position_ned"]
    pad = math.ceil(half_m * MAP_PX_PER_M)
    img = cv2.copyMakeBorder(
        top_down_map(sim.scene, (start["north_m"], start["east_m"]), (t[0], t[1])),
        pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=(60, 60, 60),
    )  # fmt: skip
    terrain = sim.scene.terrain
    h = img.shape[0] - pad

    def px(n: float, e: float) -> tuple[int, int]:
        return (
            pad + round((e - terrain.origin_east_m) * MAP_PX_PER_M),
            round(h - (n - terrain.origin_north_m) * MAP_PX_PER_M),
        )

    pts = [px(p["north_m"], p["east_m"]) for p in rec["trajectory"]]
    for a, b in itertools.pairwise(pts):
        cv2.line(img, a, b, (255, 255, 0), 2)
    x0, y0 = px(start["north_m"] + half_m, start["east_m"] - half_m)
    x1, y1 = px(start["north_m"] - half_m, start["east_m"] + half_m)
    crop = cv2.resize(img[y0:y1, x0:x1], (size_px, size_px), interpolation=cv2.INTER_AREA)
    cv2.putText(crop, "scene + trajectory", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
    return crop


def trajectory_figure(path: Path, sim: Any) -> None:
    """Trajectory over the fused map, beside the intuition, evidence and fused layers and the quadtree."""
    record, agent = sim.record, sim.agent
    size_px = 300
    panels: list[np.ndarray] = []
    belief = getattr(agent, "belief", None)
    if belief is not None:
        grid = belief

        def to_px(n: float, e: float) -> tuple[int, int]:
            i, j = grid.world_to_cell(n, e)
            return int((int(j) + 0.5) / grid.cols * size_px), int(
                size_px - (int(i) + 0.5) / grid.rows * size_px
            )

        fused = _layer_panel(belief.fused, "fused + trajectory", size_px)
        pts = [to_px(p["north_m"], p["east_m"]) for p in record["trajectory"]]
        for a, b in itertools.pairwise(pts):
            cv2.line(fused, a, b, (255, 255, 0), 1)
        if pts:
            cv2.circle(fused, pts[0], 4, (0, 255, 0), -1)
        t = record["target"]["position_ned"]
        cv2.drawMarker(fused, to_px(t[0], t[1]), (0, 255, 255), cv2.MARKER_STAR, 12, 2)
        panels += [
            fused,
            _layer_panel(belief.intuition, "intuition", size_px),
            _layer_panel(belief.evidence, "evidence", size_px),
        ]
    half_m = belief.rows * belief.resolution_m / 2.0 if belief is not None else SCENE_HALF_M
    panels.insert(0, _scene_panel(sim, size_px, half_m))
    tree = getattr(agent, "coverage", None) or sim.coverage
    quad = np.full((size_px, size_px, 3), 30, np.uint8)
    leaves = tree.leaves()
    if leaves:
        n0 = min(lf.north_min for lf in leaves)
        e0 = min(lf.east_min for lf in leaves)
        span = max(max(lf.north_min + lf.size_m for lf in leaves) - n0, 1e-6)
        for lf in leaves:
            x0 = int((lf.east_min - e0) / span * size_px)
            y1 = int(size_px - (lf.north_min - n0) / span * size_px)
            x1 = int((lf.east_min + lf.size_m - e0) / span * size_px)
            y0 = int(size_px - (lf.north_min + lf.size_m - n0) / span * size_px)
            g = int(40 + 200 * float(lf.coverage))
            cv2.rectangle(quad, (x0, y0), (x1, y1), (g, g, g), -1)
            cv2.rectangle(quad, (x0, y0), (x1, y1), (90, 90, 90), 1)
    cv2.putText(quad, "coverage quadtree", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 200, 255), 1)
    panels.append(quad)
    img = np.concatenate(panels, axis=1)
    m = record["metrics"]
    caption = (
        f"{record['episode_id']} {record['target']['name']} ({record['target']['size_class']}): "
        f"{record['termination']} at {m['distance_to_target_m']:.1f} m, success {int(m['success'])}"
    )
    img = np.concatenate([np.full((26, img.shape[1], 3), 255, np.uint8), img], axis=0)
    cv2.putText(img, caption, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def write_report(out_dir: Path, episodes_to_plot: int = 3, agent_for_figures: str = "aerobelief") -> Path:
    """Write ``out_dir/report.md`` and its PNG plots; returns the Markdown path."""
    agents = load_agent_records(out_dir)
    if not agents:
        raise FileNotFoundError(
            f"{out_dir}: no <agent>/episodes/*.json records; run `aerobelief bench` first"
        )
    figs = out_dir / "figures"
    figs.mkdir(exist_ok=True)
    names = list(agents)
    sums = {n: summarize(n, recs, 0.0) for n, recs in agents.items()}
    _bar_chart(
        figs / "sr_spl.png",
        names,
        {
            "SR": [sums[n]["sr"] for n in names],
            "OSR": [sums[n]["osr"] for n in names],
            "SPL": [sums[n]["spl"] for n in names],
        },
        "SR / OSR / SPL per agent (%)",
    )
    _bar_chart(
        figs / "termination.png",
        names,
        {k: [sums[n]["termination"][k] for n in names] for k in TERMINATIONS},
        "Termination modes (% of episodes)",
    )
    lines = [
        f"# AeroBelief benchmark report: {out_dir.name}",
        "",
        f"Agents: {', '.join(names)}. Episodes per agent: "
        + ", ".join(f"{n} {sums[n]['episodes']}" for n in names)
        + ". Rates and SPL in %, 95 % intervals in brackets (Wilson for rates, normal for SPL).",
        "",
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
        from companion.config import MissionConfig
        from sim.bench.episodes import episode_from_uavon
        from sim.bench.runner import simulate_episode

        mission_file = out_dir / agent_for_figures / "mission.json"
        mission = (
            MissionConfig.model_validate_json(mission_file.read_text())
            if mission_file.exists()
            else MissionConfig()
        )

        done = _ok(agents[agent_for_figures])
        chosen = sorted(done, key=lambda r: (-r["metrics"]["success"], r["episode_id"]))[:episodes_to_plot]
        lines += ["## Qualitative episodes (shape of fig:qualitative)", ""]
        for rec in chosen:
            sim = simulate_episode(
                episode_from_uavon(rec["episode"]), agent_for_figures, mission, rec["observer"]
            )
            fig = figs / f"episode_{rec['episode_id']}.png"
            trajectory_figure(fig, sim)
            lines += [f"![{rec['episode_id']}](figures/{fig.name})", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
