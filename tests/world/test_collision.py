"""Swept-sphere collision and clearance: analytic contacts for boxes, cylinders, cones and terrain."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.world.collision import SceneCollider
from sim.world.generator import generate_scene
from sim.world.scene import Scene
from tests.world.scenes import box, cone, cylinder, scene_with

R = 0.5


Point = tuple[float, float, float]


def hit(
    scene_or_collider: Scene | SceneCollider, start: Point, end: Point, radius: float = R
) -> float | None:
    collider = (
        scene_or_collider
        if isinstance(scene_or_collider, SceneCollider)
        else SceneCollider(scene_or_collider)
    )
    return collider.segment_hit(start, end, radius)


def test_segment_through_box_hits_at_the_face() -> None:
    scene = scene_with(box(0.0, 0.0, 2.0, 2.0, 4.0))
    # From n=-10 to n=10 at 2 m up: the sphere touches the face n=-1 when its centre is at n=-1.5.
    t = hit(scene, (-10.0, 0.0, -2.0), (10.0, 0.0, -2.0))
    assert t == pytest.approx((10.0 - 1.5) / 20.0, abs=1e-9)


def test_segment_beside_box_clears_and_radius_matters() -> None:
    collider = SceneCollider(scene_with(box(0.0, 0.0, 2.0, 2.0, 4.0)))
    assert hit(collider, (-10.0, 1.52, -2.0), (10.0, 1.52, -2.0)) is None
    assert hit(collider, (-10.0, 1.48, -2.0), (10.0, 1.48, -2.0)) is not None
    assert hit(collider, (-10.0, 1.52, -2.0), (10.0, 1.52, -2.0), radius=0.6) is not None
    # Passing over the top: clear by 0.1 m with r=0.5, hit with r=0.7.
    assert hit(collider, (-10.0, 0.0, -4.6), (10.0, 0.0, -4.6)) is None
    assert hit(collider, (-10.0, 0.0, -4.6), (10.0, 0.0, -4.6), radius=0.7) is not None


def test_box_vertical_edge_contact_is_rounded() -> None:
    scene = scene_with(box(0.0, 0.0, 2.0, 2.0, 4.0))
    # Line e=1.3 passes 0.3 m outside the face e=1; the sphere first touches the vertical edge (n=-1, e=1)
    # where hypot(n + 1, 0.3) = 0.5, i.e. n = -1.4 (a square-cornered bound would say n = -1.5).
    t = hit(scene, (-10.0, 1.3, -2.0), (10.0, 1.3, -2.0))
    assert t is not None
    assert -10.0 + 20.0 * t == pytest.approx(-1.4, abs=1e-5)


def test_yawed_box_uses_its_own_axes() -> None:
    # 4 m long along the 45-degree axis, 1 m wide.
    scene = scene_with(box(0.0, 0.0, 4.0, 1.0, 4.0, yaw_deg=45.0))
    along = np.array([math.cos(math.radians(45.0)), math.sin(math.radians(45.0))])
    across = np.array([-along[1], along[0]])
    for axis, half in ((along, 2.0), (across, 0.5)):
        start = -10.0 * axis
        t = hit(scene, (start[0], start[1], -2.0), (-start[0], -start[1], -2.0))
        assert t is not None
        assert 20.0 * t == pytest.approx(10.0 - half - R, abs=1e-6)
    # The easternmost corner is 2 * along + 0.5 * across = (1.06, 1.77): lines past it by more than r clear.
    assert hit(scene, (-10.0, 2.4, -2.0), (10.0, 2.4, -2.0)) is None
    assert hit(scene, (-10.0, 2.2, -2.0), (10.0, 2.2, -2.0)) is not None


def test_cylinder_side_cap_and_rim() -> None:
    collider = SceneCollider(scene_with(cylinder(0.0, 0.0, 2.0, 3.0)))
    t = hit(collider, (-10.0, 0.0, -1.0), (10.0, 0.0, -1.0))
    assert t is not None
    assert 20.0 * t == pytest.approx(10.0 - 1.0 - R, abs=1e-9)
    t = hit(collider, (0.5, 0.0, -10.0), (0.5, 0.0, 0.0))  # straight down onto the top cap
    assert t is not None
    assert 10.0 * t == pytest.approx(10.0 - 3.0 - R, abs=1e-9)
    t = hit(collider, (1.3, 0.0, -10.0), (1.3, 0.0, -2.0))  # down past the rim, 0.3 m outside the side
    assert t is not None
    assert 10.0 - 8.0 * t == pytest.approx(3.0 + 0.4, abs=1e-5)
    assert hit(collider, (-10.0, 1.51, -1.0), (10.0, 1.51, -1.0)) is None


def test_cone_apex_and_slant() -> None:
    radius, height = 2.0, 6.0
    collider = SceneCollider(scene_with(cone(0.0, 0.0, 2 * radius, height)))
    t = hit(collider, (0.0, 0.0, -20.0), (0.0, 0.0, -5.0))  # onto the apex
    assert t is not None
    assert 20.0 - 15.0 * t == pytest.approx(height + R, abs=1e-5)
    z = 3.0
    t = hit(collider, (-10.0, 0.0, -z), (10.0, 0.0, -z))
    # Contact where the distance to the slant line rho/R + z/H = 1 equals r.
    rho = radius * (1 - z / height) + R * radius * math.sqrt(1 / radius**2 + 1 / height**2)
    assert t is not None
    assert -10.0 + 20.0 * t == pytest.approx(-rho, abs=1e-5)
    # Beside the apex region, where a bounding cylinder would report a contact.
    assert hit(collider, (-10.0, 1.5, -(height - 0.2)), (10.0, 1.5, -(height - 0.2)), radius=0.2) is None


def test_terrain_contact_flat_and_sloped() -> None:
    flat = scene_with()
    t = hit(flat, (0.0, 0.0, -5.0), (0.0, 0.0, 1.0))
    assert t is not None
    assert 6.0 * t == pytest.approx(5.0 - R, abs=1e-9)
    sloped = scene_with(slope_north=0.2)
    # Level flight northwards at 3 m up: ground (0.2 n) reaches 3 - r = 2.5 m at n = 12.5.
    t = hit(sloped, (0.0, 0.0, -3.0), (20.0, 0.0, -3.0))
    assert t is not None
    assert 20.0 * t == pytest.approx(12.5, abs=1e-6)
    assert hit(sloped, (0.0, 0.0, -3.0), (10.0, 0.0, -3.0)) is None


def test_point_clear() -> None:
    collider = SceneCollider(scene_with(box(0.0, 0.0, 2.0, 2.0, 4.0), cone(10.0, 0.0, 4.0, 6.0)))
    assert not collider.point_clear(0.0, 0.0, -2.0, R)
    assert not collider.point_clear(0.0, 1.4, -2.0, R)
    assert collider.point_clear(0.0, 1.6, -2.0, R)
    assert not collider.point_clear(20.0, 20.0, -0.4, R)  # ground
    assert collider.point_clear(20.0, 20.0, -0.6, R)
    assert not collider.point_clear(10.0, 0.0, -6.4, R)  # just above the cone apex
    assert collider.point_clear(10.0, 0.0, -6.6, R)


def test_start_in_contact_and_zero_length() -> None:
    collider = SceneCollider(scene_with(box(0.0, 0.0, 2.0, 2.0, 4.0)))
    assert hit(collider, (0.0, 1.2, -2.0), (0.0, 8.0, -2.0)) == 0.0
    assert hit(collider, (0.0, 1.2, -2.0), (0.0, 1.2, -2.0)) == 0.0
    assert hit(collider, (0.0, 5.0, -2.0), (0.0, 5.0, -2.0)) is None


def _brute_distance(kind: str, p: np.ndarray, size: tuple[float, float, float], yaw_deg: float) -> np.ndarray:
    """Independent distance: clamp into the solid in its frame (box / cylinder)."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    x, y = c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]
    z = p[:, 2]
    zc = np.clip(z, 0.0, size[2])
    if kind == "box":
        xc, yc = np.clip(x, -size[0] / 2, size[0] / 2), np.clip(y, -size[1] / 2, size[1] / 2)
    else:
        rho = np.hypot(x, y)
        scale = np.minimum(1.0, (size[0] / 2) / np.maximum(rho, 1e-12))
        xc, yc = x * scale, y * scale
    return np.sqrt((x - xc) ** 2 + (y - yc) ** 2 + (z - zc) ** 2)


coord = st.floats(-6.0, 6.0)


@settings(max_examples=150, deadline=None)
@given(
    kind=st.sampled_from(["box", "cylinder"]),
    size=st.tuples(st.floats(0.3, 4.0), st.floats(0.3, 4.0), st.floats(0.5, 5.0)),
    yaw=st.floats(-180.0, 180.0),
    start=st.tuples(coord, coord, st.floats(-2.0, 7.0)),
    end=st.tuples(coord, coord, st.floats(-2.0, 7.0)),
    radius=st.floats(0.1, 1.0),
)
def test_first_contact_matches_brute_force(
    kind: str, size: Point, yaw: float, start: Point, end: Point, radius: float
) -> None:
    base = 1.0
    prim = (
        box(0.0, 0.0, size[0], size[1], size[2], yaw, base)
        if kind == "box"
        else cylinder(0.0, 0.0, size[0], size[2], base)
    )
    if kind == "cylinder":
        size = (size[0], size[0], size[2])
    # Terrain far below so that only the primitive can be touched.
    collider = SceneCollider(scene_with(prim, up_m=-50.0))
    t = np.linspace(0.0, 1.0, 20001)
    a, b = np.array(start), np.array(end)
    pts = a + t[:, None] * (b - a)
    pts[:, 2] -= base
    d = _brute_distance(kind, pts, size, yaw if kind == "box" else 0.0)
    found = collider.segment_hit((a[0], a[1], -a[2]), (b[0], b[1], -b[2]), radius)
    length = float(np.linalg.norm(b - a))
    slack = 1e-9 + 2.0 * length / 20000
    if d.min() > radius + slack:
        assert found is None
    elif d.min() < radius - slack:
        assert found is not None
        first = t[np.argmax(d <= radius)]
        assert found == pytest.approx(first, abs=2.0 / 20000 + 1e-9)


def _clear_at(collider: SceneCollider, a: np.ndarray, b: np.ndarray, f: float, radius: float) -> bool:
    p = a + f * (b - a)
    return collider.point_clear(float(p[0]), float(p[1]), float(p[2]), radius)


@pytest.mark.parametrize("kind", ["old_town", "park"])
def test_contacts_in_a_generated_scene_are_consistent(kind: str) -> None:
    scene = generate_scene(11, kind)
    collider = SceneCollider(scene)
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(300):
        n, e = rng.uniform(-60.0, 60.0, 2)
        up = float(scene.ground_up_m(n, e)) + rng.uniform(0.8, 20.0)
        if not collider.point_clear(n, e, -up, R):
            continue
        heading = rng.uniform(0.0, 2 * math.pi)
        end = (n + 5.0 * math.cos(heading), e + 5.0 * math.sin(heading), -up + rng.choice([-2.0, 0.0, 2.0]))
        t = collider.segment_hit((n, e, -up), end, R)
        a, b = np.array([n, e, -up]), np.array(end)
        if t is None:
            assert all(_clear_at(collider, a, b, f, R) for f in np.linspace(0.0, 1.0, 11))
        else:
            checked += 1
            assert _clear_at(collider, a, b, max(t - 1e-3, 0.0), R - 1e-3)
            assert not _clear_at(collider, a, b, t, R + 1e-3)
    assert checked > 5
