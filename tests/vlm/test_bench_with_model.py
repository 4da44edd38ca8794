"""`aerobelief bench --perception openai --planner mllm` against a local OpenAI-compatible server."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companion.cli import main
from tests.vlm.openai_server import Reply, ScriptedServer

pytest.importorskip("httpx")
pytestmark = pytest.mark.render

MODEL = "tiny-test-vlm"


def test_bench_flies_on_the_model_and_the_mllm_planner(tmp_path: Path) -> None:
    # Every answer is a confident claim that is not stop-ready; the planner's answers are garbage.
    claim = json.dumps(
        {
            "match_type": "weak_contextual",
            "confidence": 0.5,
            "distance_band": "far",
            "semantic_role": "ambiguous",
            "stop_ready": True,
            "scene_categories": ["road"],
        }
    )
    mission = tmp_path / "m.yaml"
    mission.write_text("actions:\n  max_actions: 6\n")
    with ScriptedServer(MODEL, default=Reply(content=claim)) as server:
        rc = main(
            [
                "bench",
                "--agent",
                "aerobelief",
                "--seed",
                "3",
                "--count",
                "1",
                "--out",
                str(tmp_path / "b"),
                "--mission",
                str(mission),
                "--perception",
                "openai",
                "--endpoint",
                server.url,
                "--model",
                MODEL,
                "--planner",
                "mllm",
                "--quiet",
            ]
        )
        assert rc == 0
        assert server.violations == []
        assert len(server.requests) >= 6 * 4  # four views a step, plus the cue and the planner
    rec = json.loads(next((tmp_path / "b" / "aerobelief" / "episodes").glob("*.json")).read_text())
    assert rec["termination"] == "step_limit"  # a weak claim can never stop the episode
    assert rec["steps"] == 6
    # The planner's reply was no valid action: every step fell back to the structured planner.
    assert all(a["planner"].startswith("fallback") for a in rec["actions"])
