"""Generated episode sets: determinism, feasibility, and the UAV-ON distributions."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import sim.bench.episodes as episodes_module
import sim.bench.runner as runner
from sim.bench.episodes import (
    START_TERRAIN_MARGIN_M,
    episode_stats,
    generate_episodes,
    read_episodes,
    write_episodes,
)
from sim.world.collision import SceneCollider
from sim.world.generator import generate_scene


@pytest.fixture(scope="module")
def dev200():
    return generate_episodes(200, split="dev")


def test_deterministic_per_seed() -> None:
    a = generate_episodes(6, seed=123)
    b = generate_episodes(6, seed=123)
    c = generate_episodes(6, seed=124)
    assert [e.to_uavon() for e in a] == [e.to_uavon() for e in b]
    assert [e.to_uavon() for e in a] != [e.to_uavon() for e in c]


def test_scenes_made_in_worker_processes_give_the_same_episodes(dev200) -> None:
    assert generate_episodes(200, split="dev", workers=2) == dev200


def test_a_scene_short_of_its_episodes_is_followed_in_turn(monkeypatch: pytest.MonkeyPatch) -> None:
    """The scenes after a short one were asked for too few: they are made again, as in turn."""
    made = episodes_module._scene_episodes
    asked: list[tuple[int, int]] = []

    def short_second(base: int, prefix: str, scene_index: int, count: int) -> list:
        asked.append((scene_index, count))
        out = made(base, prefix, scene_index, count)
        return out[:20] if scene_index == 1 else out

    monkeypatch.setattr(episodes_module, "_scene_episodes", short_second)
    monkeypatch.setattr(runner, "spawn_pool", ThreadPoolExecutor)  # threads see the patch
    in_turn = generate_episodes(130, seed=31)
    assert asked == [(0, 25), (1, 25), (2, 25), (3, 25), (4, 25), (5, 10)]  # 25 + 20 + 25 * 3 + 10
    asked.clear()
    pooled = generate_episodes(130, seed=31, workers=2)
    assert pooled == in_turn and len(pooled) == 130
    assert sorted(asked[:6]) == [(0, 25), (1, 25), (2, 25), (3, 25), (4, 25), (5, 5)]
    assert asked[6:] == [(2, 25), (3, 25), (4, 25), (5, 10)]


def test_feasible(dev200) -> None:
    scenes = {}
    for e in dev200[::7]:
        key = (e.scene_seed, e.scene_kind)
        if key not in scenes:
            scenes[key] = SceneCollider(generate_scene(*key))
        s = e.start_pose
        # Target inside the +/-50 m search box around the start, start free of collision.
        assert abs(e.target_ned[0] - s.north_m) <= 50.0 and abs(e.target_ned[1] - s.east_m) <= 50.0
        assert scenes[key].point_clear(s.north_m, s.east_m, s.down_m, 1.0)
        assert e.geodesic_distance_m >= e.euclidean_distance_m - 2.0  # one voxel of slack


def test_every_start_is_over_the_rendered_terrain(dev200) -> None:
    half_m = generate_scene(dev200[0].scene_seed, dev200[0].scene_kind).half_extent_m
    for e in dev200:
        s = e.start_pose
        assert max(abs(s.north_m), abs(s.east_m)) <= half_m - START_TERRAIN_MARGIN_M, e.episode_id


@pytest.mark.slow
def test_distributions_match_uavon(dev200) -> None:
    st = episode_stats(dev200)
    assert st["count"] == 200
    assert st["size_share"]["small"] == pytest.approx(0.60, abs=0.06)
    assert st["size_share"]["mid"] == pytest.approx(0.23, abs=0.06)
    assert st["size_share"]["big"] == pytest.approx(0.18, abs=0.06)
    assert st["geodesic_m"]["median"] == pytest.approx(58.0, abs=6.0)
    # UAV-ON's p90 (92 m) is out of reach of a true shortest path inside a +/-50 m box here.
    assert st["geodesic_m"]["p90"] > 70.0
    assert 0.05 <= st["within_20m_share"] <= 0.12
    assert st["categories"] >= 40


def test_file_round_trip(tmp_path: Path, dev200) -> None:
    path = tmp_path / "dev.json"
    write_episodes(dev200[:10], path)
    back = read_episodes(path)
    assert back.rejected == []
    assert [e.to_uavon() for e in back.episodes] == [e.to_uavon() for e in dev200[:10]]
    # The agent's view of an episode holds nothing about where the target is.
    spec = back.episodes[0].target_spec()
    assert set(vars(spec) if hasattr(spec, "__dict__") else spec.__slots__) == {
        "name",
        "size_class",
        "description",
        "footprint_m2",
    }
