"""The README's commands, run as a user would (examples are tests)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from companion.cli import main

pytestmark = pytest.mark.render


def _harness_metrics(root: Path) -> tuple[float, float, float]:
    """SR, OSR and SPL computed from the UAV-ON log layout the way the harness's metric script reads it."""
    success = oracle = fail = 0
    spl_sum = 0.0
    for scene in root.iterdir():
        groups = {
            "success": scene / f"success_{scene.name}.json",
            "oracle": scene / f"oracle_{scene.name}.json",
            "fail": scene / f"{scene.name}.json",
        }
        for kind, folder in groups.items():
            tasks = [t for t in folder.iterdir() if t.name.startswith("task_")] if folder.exists() else []
            if kind == "success":
                success += len(tasks)
                for t in tasks:
                    lines = (t / "log" / "trajectory.jsonl").read_text().splitlines()
                    p = json.loads(lines[-1])["move_distance"]
                    geo = json.loads((t / "object_description.json").read_text())["info"]["geodesic_distance"]
                    if p and geo and p > 0:
                        spl_sum += geo / max(p, geo)
            elif kind == "oracle":
                oracle += len(tasks)
            else:
                fail += len(tasks)
    total = success + oracle + fail
    return success / total, (success + oracle) / total, spl_sum / total


def test_bench_report_export_replay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench"
    mission = tmp_path / "short.yaml"
    mission.write_text("actions:\n  max_actions: 40\n")
    assert (
        main(
            [
                "bench",
                "--agent",
                "aerobelief,random",
                "--seed",
                "5",
                "--count",
                "4",
                "--out",
                str(out),
                "--mission",
                str(mission),
                "--quiet",
            ]
        )
        == 0
    )
    summary = json.loads((out / "aerobelief" / "summary.json").read_text())
    assert summary["episodes"] == 4
    assert main(["report", str(out), "--plot-episodes", "1"]) == 0
    report = (out / "report.md").read_text()
    assert "tab:main" in report and "aerobelief" in report and "random" in report
    assert (out / "figures" / "sr_spl.png").stat().st_size > 1000
    assert any(p.name.startswith("episode_") for p in (out / "figures").iterdir())
    assert main(["export", "uavon", str(out), str(tmp_path / "uavon")]) == 0
    sr, osr, spl = _harness_metrics(tmp_path / "uavon")
    assert sr == pytest.approx(summary["sr"]) and osr == pytest.approx(summary["osr"])
    records = [json.loads(p.read_text()) for p in (out / "aerobelief" / "episodes").glob("*.json")]
    if all(r["metrics"]["path_length_m"] > 0 or not r["metrics"]["success"] for r in records):
        assert spl == pytest.approx(summary["spl"])
    rec = next((out / "aerobelief" / "episodes").glob("*.json"))
    assert main(["replay", str(rec), "--out", str(tmp_path / "replay")]) == 0
    assert any(p.suffix == ".png" for p in (tmp_path / "replay").iterdir())


def test_demo_episodes_world_perf(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    assert "dev-00000" in capsys.readouterr().out
    eps = tmp_path / "eps.json"
    assert main(["episodes", "generate", "--seed", "9", "--count", "5", "--out", str(eps)]) == 0
    assert main(["episodes", "stats", str(eps)]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["count"] == 5 and set(stats) >= {
        "size_share",
        "geodesic_m",
        "euclidean_m",
        "within_20m_share",
        "categories",
    }
    assert main(["world", "preview", "--seed", "2", "--out", str(tmp_path / "prev")]) == 0
    assert {"front_rgb.png", "down_depth.png", "left_ids.png", "top_down.png"} <= set(
        os.listdir(tmp_path / "prev")
    )
    capsys.readouterr()
    assert main(["perf", "core", "--json", "--steps", "20"]) == 0
    perf = json.loads(capsys.readouterr().out)
    assert {"step_median_ms", "step_p95_ms", "peak_rss_mb"} <= set(perf)


def test_bad_mission_file_names_file_and_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("method:\n  belief:\n    gamma: 1.5\n")
    assert main(["demo", "--mission", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "method.belief.gamma" in err
