"""The scene format shared by the generator, the renderers, the observer and the collision queries.

Geometry lives in the world frame with NED-aligned horizontal axes and height upwards:
``north_m``, ``east_m``, ``up_m`` (``up_m = -down_m`` of the vehicle pose). Every object is a set of
primitives (parts), so that part–whole confusions are possible.

Instance ids in rendered frames: ``pixel_id = object_id * PARTS_PER_OBJECT + part_index``; 0 is sky,
object 1 is the terrain (part 0 ground, 1 road, 2 sidewalk, ...). Catalogue and scenery objects have
object ids from 2 upwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt

PARTS_PER_OBJECT = 16
SKY_ID = 0
TERRAIN_OBJECT_ID = 1


def encode_instance(object_id: int, part_index: int) -> int:
    if not 0 <= part_index < PARTS_PER_OBJECT:
        raise ValueError(f"part_index must be in [0, {PARTS_PER_OBJECT}), got {part_index}")
    return object_id * PARTS_PER_OBJECT + part_index


def decode_instance(pixel_id: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    ids = np.asarray(pixel_id, dtype=np.int64)
    return ids // PARTS_PER_OBJECT, ids % PARTS_PER_OBJECT


class PrimitiveKind(StrEnum):
    BOX = "box"
    CYLINDER = "cylinder"
    CONE = "cone"


@dataclass(frozen=True, slots=True)
class Primitive:
    """One solid part. ``(north_m, east_m, base_up_m)`` is the centre of its bottom face.

    Box: ``size_x_m`` along the yaw-rotated north axis, ``size_y_m`` along the rotated east axis.
    Cylinder / cone: radius ``size_x_m / 2`` (``size_y_m`` equal); a cone tapers to a point at the top.
    """

    kind: PrimitiveKind
    north_m: float
    east_m: float
    base_up_m: float
    size_x_m: float
    size_y_m: float
    height_m: float
    yaw_deg: float = 0.0
    color_rgb: tuple[int, int, int] = (128, 128, 128)
    part: str = "body"
    part_index: int = 0


class ObjectKind(StrEnum):
    """What an object is in the scene; catalogue objects can be episode targets."""

    CATALOGUE = "catalogue"
    BUILDING = "building"
    TREE = "tree"


@dataclass(frozen=True, slots=True)
class SceneObject:
    object_id: int
    category: str
    kind: ObjectKind
    primitives: tuple[Primitive, ...]
    attributes: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Terrain:
    """A height field with a surface class and colour per cell.

    Cell (i, j) has its centre at ``origin + (i + 0.5, j + 0.5) * cell_m`` (rows north, columns east).
    ``surface`` holds indices into ``surface_names`` (e.g. grass, road, sidewalk, dirt, snow, plaza).
    """

    origin_north_m: float
    origin_east_m: float
    cell_m: float
    heights_up_m: npt.NDArray[np.float32]
    surface: npt.NDArray[np.uint8]
    colors_rgb: npt.NDArray[np.uint8]
    surface_names: tuple[str, ...]
