"""Bounding extents, surface samples, apparent size and visible fraction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.types import Pose
from sim.observer.visibility import (
    apparent_size_deg,
    bounding_extent,
    inside_primitive,
    surface_samples,
)
from sim.world.scene import ObjectKind, Primitive, PrimitiveKind, Scene, SceneObject

from .scenes import BoxSpec, make_observer, make_scene, render

BOX = Primitive(PrimitiveKind.BOX, 3.0, -2.0, 1.0, 2.0, 1.0, 3.0, yaw_deg=30.0)
CYLINDER = Primitive(PrimitiveKind.CYLINDER, 0.0, 0.0, 0.0, 1.0, 1.0, 2.0)
CONE = Primitive(PrimitiveKind.CONE, -4.0, 5.0, 0.5, 2.0, 2.0, 1.5)


def _obj(*prims: Primitive) -> SceneObject:
    return SceneObject(7, "thing", ObjectKind.CATALOGUE, prims)


@pytest.mark.parametrize("prim", [BOX, CYLINDER, CONE], ids=["box", "cylinder", "cone"])
def test_samples_lie_on_the_surface_with_outward_normals(prim: Primitive) -> None:
    s = surface_samples(_obj(prim), 300)
    assert 250 <= len(s.points_ned) <= 350
    pts = s.points_ned * np.array([1.0, 1.0, -1.0])  # back to (north, east, up)
    nrm = s.normals_ned * np.array([1.0, 1.0, -1.0])
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-9)
    eps = 1e-3
    assert inside_primitive(prim, pts, eps_m=1e-6).all()
    assert not inside_primitive(prim, pts + eps * nrm, eps_m=0.0).any()
    assert inside_primitive(prim, pts - eps * nrm, eps_m=0.0).all()
    # No sample on the bottom face: it rests on the ground and is never seen.
    assert (nrm[:, 2] > -1e-9).all()


def test_faces_joined_to_another_part_are_not_sampled() -> None:
    body = Primitive(PrimitiveKind.BOX, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    cap = Primitive(PrimitiveKind.BOX, 0.0, 0.0, 1.0, 1.0, 1.0, 0.5, part="cap", part_index=1)
    s = surface_samples(_obj(body, cap), 300)
    up = -s.points_ned[:, 2]
    assert not (np.isclose(up, 1.0) & np.isclose(-s.normals_ned[:, 2], 1.0)).any()
    assert np.isclose(up, 1.5).any()


def test_bounding_extent_of_a_yawed_box() -> None:
    ext = bounding_extent(_obj(BOX))
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    half_n = c * 1.0 + s * 0.5
    half_e = s * 1.0 + c * 0.5
    assert ext.center_ned == pytest.approx((3.0, -2.0, -2.5))
    assert ext.radius_m == pytest.approx(math.sqrt(half_n**2 + half_e**2 + 1.5**2))


def test_apparent_size_is_the_angular_diameter() -> None:
    assert float(apparent_size_deg(1.0, 1.0)) == pytest.approx(90.0)
    assert float(apparent_size_deg(0.5, 50.0)) == pytest.approx(math.degrees(2 * math.atan(0.01)))


def _occluded_scene(hidden_share: float) -> Scene:
    """Camera at (0, 0, up 0.5) looking north; only the target's south face (east -0.5..0.5, at 9.5 m)
    faces it. A wall at 5 m covering east up to x hides target east up to 1.9 x."""
    x = (hidden_share - 0.5) / 1.9
    wall = BoxSpec("building", 5.0, (x - 2.0) / 2.0, 0.1, x + 2.0, 3.0)
    return make_scene([BoxSpec("fire_hydrant", 10.0, 0.0, 1.0, 1.0, 1.0), wall])


def test_visible_fraction_unoccluded_occluded_and_cut() -> None:
    pose = Pose(0.0, 0.0, -0.5, 0.0)
    clear = make_scene([BoxSpec("fire_hydrant", 10.0, 0.0, 1.0, 1.0, 1.0)])
    obs = make_observer(clear, 2)
    assert obs.visible_fraction(render(clear, pose, size=256), 2) >= 0.97
    for hidden in (0.6, 0.8):
        scene = _occluded_scene(hidden)
        obs = make_observer(scene, 2)
        assert obs.visible_fraction(render(scene, pose, size=256), 2) == pytest.approx(1.0 - hidden, abs=0.08)
    # Yawed 45 deg left, the face straddles the right image border: half of it is in the image.
    obs = make_observer(clear, 2)
    cut = render(clear, Pose(0.0, 0.0, -0.5, -45.0), size=256)
    assert obs.visible_fraction(cut, 2) == pytest.approx(0.5, abs=0.08)
    behind = render(clear, Pose(0.0, 0.0, -0.5, 180.0), size=256)
    assert obs.visible_fraction(behind, 2) == 0.0


def test_apparent_size_from_the_observer_matches_geometry() -> None:
    scene = make_scene([BoxSpec("fire_hydrant", 30.0, 4.0, 1.0, 2.0, 2.0)])
    obs = make_observer(scene, 2)
    frame = render(scene, Pose(0.0, 0.0, -5.0, 0.0))
    distance = math.dist((30.0, 4.0, 1.0), (0.0, 0.0, 5.0))
    radius = math.sqrt(1.0 + 4.0 + 4.0) / 2.0
    assert obs.apparent_size_deg(frame, 2) == pytest.approx(math.degrees(2 * math.atan2(radius, distance)))
