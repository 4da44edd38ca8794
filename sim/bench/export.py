"""`aerobelief export uavon DIR OUT`: episode records in the UAV-ON harness's log layout.

``OUT/<scene>/<group>/task_<id>/`` with ``<group>`` one of ``success_<scene>.json`` (successful
episodes), ``oracle_<scene>.json`` (came within the radius but did not succeed) and ``<scene>.json``
(the rest), each task holding ``object_description.json`` (the UAV-ON episode record) and
``log/trajectory.jsonl``: one line per frame (frame 0 is the start), with ``frame``,
``is_collision``, ``action``, ``steps_size``, ``move_distance`` (cumulative commanded path),
``distance_to_end`` and ``sensors.state.{position, quaternionr}`` (AirSim NED, quaternion x, y, z, w).

The harness's metric script then yields our SR and OSR exactly, and our SPL except for successes
at step 0 (path length 0), which that script scores 0 where the formula S * l / max(p, l) gives 1.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from sim.bench.report import load_agent_records


def _frame_line(
    frame: int,
    pose: dict[str, float],
    action: str | None,
    step_m: float,
    moved_m: float,
    target: list[float],
    collided: bool,
) -> dict[str, Any]:
    yaw = math.radians(pose["yaw_deg"])
    dist = math.dist((pose["north_m"], pose["east_m"], pose["down_m"]), target)
    return {
        "frame": frame,
        "is_collision": collided,
        "action": action,
        "steps_size": step_m,
        "move_distance": round(moved_m, 4),
        "distance_to_end": round(dist, 4),
        "sensors": {
            "state": {
                "position": [pose["north_m"], pose["east_m"], pose["down_m"]],
                "quaternionr": [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)],
            }
        },
    }


def export_record(record: dict[str, Any], out_dir: Path) -> Path:
    """Write one record's task folder and return it."""
    scene = record["map_name"]
    m = record["metrics"]
    if m["success"]:
        group = f"success_{scene}.json"
    elif m["oracle_success"]:
        group = f"oracle_{scene}.json"
    else:
        group = f"{scene}.json"
    task = out_dir / scene / group / f"task_{record['episode_id']}"
    (task / "log").mkdir(parents=True, exist_ok=True)
    (task / "object_description.json").write_text(json.dumps(record["episode"], indent=1))
    target = record["target"]["position_ned"]
    traj = record["trajectory"]
    lines = [_frame_line(0, traj[0], None, 0.0, 0.0, target, False)]
    moved = 0.0
    motions = [a for a in record["actions"] if a["action"] != "stop"]
    for i, (act, pose) in enumerate(zip(motions, traj[1:], strict=False), start=1):
        moved += act["commanded_length_m"]
        last = i == len(traj) - 1
        lines.append(
            _frame_line(
                i,
                pose,
                act["action"],
                act["commanded_length_m"],
                moved,
                target,
                collided=last and record["termination"] == "collision",
            )
        )
    (task / "log" / "trajectory.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    return task


def export_uavon(bench_dir: Path, out_dir: Path, agent: str) -> int:
    """Export every finished record of ``agent``; returns the number of tasks written."""
    records = load_agent_records(bench_dir).get(agent)
    if records is None:
        raise FileNotFoundError(f"{bench_dir}: no records for agent {agent!r}")
    n = 0
    for rec in records:
        if rec.get("termination") in ("stop", "collision", "step_limit"):
            export_record(rec, out_dir)
            n += 1
    return n
