# ruff: noqa: E501  (the category table keeps one field group per line)
"""The target catalogue: categories across the UAV-ON size classes, their geometry and knowledge.

Each category has a design (dimension ranges, parts as primitives in normalised object coordinates,
appearance attributes drawn per instance, a UAV-ON style description template) and the knowledge a
target cue needs (parts, verification cues, contexts, confusers).

Object coordinates: ``x`` along the length (forward), ``y`` along the width (right), ``z`` up from the
base; a part's ``cx, cy`` are fractions of length / width in [-0.5, 0.5], ``z0, h`` fractions of the
height, ``sx, sy`` fractions of length / width. A cylinder's or cone's diameter is
``min(sx * length, sy * width)``. Colour roles name an attribute (``"color"``, ``"accent"``) or a fixed
colour word of :data:`COLOR_RGB`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from companion.types import SizeClass
from sim.world.scene import SCENE_KINDS, SURFACE_NAMES, ObjectKind, Primitive, PrimitiveKind, SceneObject

Range = tuple[float, float]

COLOR_RGB: dict[str, tuple[int, int, int]] = {
    "red": (190, 30, 30), "dark red": (120, 20, 25), "maroon": (110, 30, 40), "orange": (235, 120, 30),
    "yellow": (235, 205, 40), "pale yellow": (235, 225, 160), "gold": (205, 165, 50), "golden": (210, 170, 80),
    "lime": (150, 210, 50), "green": (50, 140, 60), "dark green": (30, 80, 40), "pale green": (160, 205, 150),
    "olive": (110, 115, 50), "teal": (30, 120, 120), "turquoise": (60, 190, 190), "light blue": (150, 190, 225),
    "blue": (40, 80, 180), "metallic blue": (60, 100, 170), "navy": (25, 35, 80), "purple": (110, 50, 140),
    "pink": (230, 140, 170), "white": (240, 240, 236), "cream": (238, 228, 200), "beige": (215, 200, 170),
    "tan": (200, 170, 120), "khaki": (180, 170, 120), "brown": (110, 75, 45), "dark brown": (70, 45, 30),
    "chestnut": (140, 70, 40), "bronze": (150, 105, 55), "terracotta": (190, 100, 70), "rust": (160, 80, 40),
    "light gray": (190, 190, 190), "gray": (128, 128, 128), "dark gray": (75, 75, 78), "charcoal": (50, 50, 54),
    "silver": (185, 188, 195), "black": (25, 25, 28),
    # fixed material colours used as colour roles
    "glass": (60, 80, 95), "skin": (205, 160, 130), "wood": (140, 100, 60), "water": (70, 120, 170),
}  # fmt: skip
"""Colour words of attributes and parts, as RGB."""

CONDITION = ("new", "weathered", "worn", "clean", "faded", "dusty")
VEHICLE_COLORS = ("red", "blue", "white", "black", "silver", "gray", "green", "dark red", "navy", "yellow")


@dataclass(frozen=True)
class CategorySpec:
    """What the project knows about one category (the contract with the observer and the renderer)."""

    key: str
    name: str
    size_class: SizeClass
    parts: tuple[str, ...]
    discriminative_attributes: tuple[str, ...]
    verification_cues: tuple[str, ...]
    appearance_by_range: dict[str, str]
    supportive_contexts: tuple[str, ...]
    suppressive_contexts: tuple[str, ...]
    confusers: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class PartShape:
    """One primitive of a category design, in normalised object coordinates (see the module doc)."""

    part: str
    kind: PrimitiveKind
    cx: float
    cy: float
    z0: float
    sx: float
    sy: float
    h: float
    color: str


@dataclass(frozen=True, slots=True)
class CategoryDesign:
    """How instances of a category are drawn: dimensions, parts, attributes, description."""

    length_m: Range
    width_m: Range | None
    """None: round footprint (width equals length)."""
    height_m: Range
    shapes: tuple[PartShape, ...]
    attributes: dict[str, tuple[str, ...]]
    template: str
    silhouette: str


@dataclass(frozen=True, slots=True)
class Instance:
    """One drawn instance before it is placed: dimensions and appearance attributes."""

    key: str
    length_m: float
    width_m: float
    height_m: float
    attributes: dict[str, str]


def _box(part: str, cx: float, cy: float, z0: float, sx: float, sy: float, h: float, color: str) -> PartShape:
    return PartShape(part, PrimitiveKind.BOX, cx, cy, z0, sx, sy, h, color)


def _cyl(part: str, cx: float, cy: float, z0: float, sx: float, sy: float, h: float, color: str) -> PartShape:
    return PartShape(part, PrimitiveKind.CYLINDER, cx, cy, z0, sx, sy, h, color)


def _cone(
    part: str, cx: float, cy: float, z0: float, sx: float, sy: float, h: float, color: str
) -> PartShape:
    return PartShape(part, PrimitiveKind.CONE, cx, cy, z0, sx, sy, h, color)


def _four(
    part: str, x: float, y: float, z0: float, sx: float, sy: float, h: float, color: str
) -> list[PartShape]:
    """Four boxes at (+/-x, +/-y): wheels, legs, posts."""
    return [_box(part, sn * x, se * y, z0, sx, sy, h, color) for sn in (1, -1) for se in (1, -1)]


def _quadruped(head_color: str) -> list[PartShape]:
    return [
        _box("body", 0.0, 0.0, 0.45, 0.62, 1.0, 0.33, "color"),
        *_four("leg", 0.22, 0.3, 0.0, 0.1, 0.3, 0.47, "color"),
        _box("head", 0.38, 0.0, 0.62, 0.24, 0.7, 0.38, head_color),
        _box("tail", -0.4, 0.0, 0.66, 0.2, 0.2, 0.08, "color"),
    ]


_HUMAN = [
    _box("legs", 0.0, 0.0, 0.0, 0.7, 0.8, 0.47, "accent"),
    _box("torso", 0.0, 0.0, 0.47, 1.0, 1.0, 0.36, "color"),
    _cyl("head", 0.0, 0.0, 0.83, 0.42, 0.75, 0.17, "skin"),
]
_CAR_WHEELS = _four("wheel", 0.32, 0.42, 0.0, 0.15, 0.16, 0.36, "black")
_TRUCK_WHEELS = [
    _box("wheel", x, y, 0.0, 0.1, 0.12, 0.28, "black") for x in (0.38, -0.22, -0.36) for y in (0.44, -0.44)
]

DESIGNS: dict[str, CategoryDesign] = {}
CATEGORIES: dict[str, CategorySpec] = {}
"""The catalogue: key -> knowledge (>= 60 categories over small / mid / big)."""

_RANGE_TEXT = {
    SizeClass.SMALL: "tiny {silhouette}, a few pixels wide; colour is the only cue",
    SizeClass.MID: "compact {silhouette}; overall shape recognisable",
    SizeClass.BIG: "large {silhouette}, visible from afar as a landmark",
}
_ATTRIBUTE_PHRASES = {
    "color": "main colour", "accent": "accent colour", "material": "material", "finish": "paint finish",
    "doors": "door count", "extra": "distinctive details", "top": "garment", "sticker": "sticker colour",
    "shape": "sign shape",
}  # fmt: skip


def _define(
    key: str,
    name: str,
    size: SizeClass,
    dims: tuple[Range, Range | None, Range],
    shapes: Sequence[PartShape],
    attributes: dict[str, tuple[str, ...]],
    template: str,
    silhouette: str,
    cues: tuple[str, ...],
    support: tuple[str, ...],
    suppress: tuple[str, ...],
    confusers: tuple[str, ...],
) -> None:
    design = CategoryDesign(dims[0], dims[1], dims[2], tuple(shapes), attributes, template, silhouette)
    parts = tuple(dict.fromkeys(s.part for s in shapes))
    used = [f for f in re.findall(r"{(\w+)}", template) if f != "condition"]
    noun = key.replace("_", " ")
    DESIGNS[key] = design
    CATEGORIES[key] = CategorySpec(
        key=key,
        name=name,
        size_class=size,
        parts=parts,
        discriminative_attributes=(silhouette, *dict.fromkeys(_ATTRIBUTE_PHRASES.get(f, f) for f in used)),
        verification_cues=cues,
        appearance_by_range={
            "near": f"{noun} with {', '.join(cues)}",
            "mid": f"{silhouette}; {', '.join(parts)} distinguishable",
            "far": _RANGE_TEXT[size].format(silhouette=silhouette),
        },
        supportive_contexts=support,
        suppressive_contexts=suppress,
        confusers=confusers,
    )


S, M, B = SizeClass.SMALL, SizeClass.MID, SizeClass.BIG
STREET = ("city_street", "downtown", "old_town", "suburb")
TOWN_NO = ("downtown", "city_street", "old_town")
RURAL_NO = ("farm", "field")

# The category table is kept in its compact layout (one field group per line).
# fmt: off
# ---------------------------------------------------------------------------------------------- small
_define(
    "fire_hydrant", "FireHydrant", S, ((0.35, 0.45), None, (0.7, 0.95)),
    [_cyl("body", 0, 0, 0, 0.6, 0.6, 0.75, "color"), _cone("cap", 0, 0, 0.75, 0.62, 0.62, 0.25, "accent"),
     _box("nozzle", 0, 0, 0.45, 1.0, 0.25, 0.15, "color")],
    {"color": ("red", "yellow", "red", "silver", "green"), "accent": ("silver", "white", "yellow", "black"),
     "material": ("cast iron", "painted steel"), "condition": CONDITION},
    "{condition} {color} {material} fire hydrant with a domed {accent} cap and two side nozzles",
    "short upright post", ("knee-high upright body", "two side nozzles", "domed cap"),
    ("sidewalk", "road", "plaza", *STREET, "winter_town"), ("field", "water", "farm", "park"),
    ("bollard", "parking_meter", "trash_can"),
)
_define(
    "bench", "Bench", S, ((1.5, 2.0), (0.45, 0.6), (0.8, 0.95)),
    [_box("seat", 0, 0, 0.45, 1.0, 0.8, 0.06, "color"), _box("backrest", 0, 0.4, 0.5, 1.0, 0.16, 0.5, "color"),
     _box("leg", 0.42, 0, 0, 0.06, 0.8, 0.45, "accent"), _box("leg", -0.42, 0, 0, 0.06, 0.8, 0.45, "accent")],
    {"color": ("brown", "green", "dark green", "black", "gray", "white", "red"),
     "accent": ("black", "gray", "silver"), "material": ("wood", "metal", "plastic"), "condition": CONDITION},
    "{condition} {color} {material} park bench with a slatted seat, a backrest and {accent} legs",
    "long low seat", ("seat at knee height", "backrest", "legs at both ends"),
    ("grass", "sidewalk", "plaza", "park", "tree", "city_street", "suburb", "old_town"),
    ("road", "water", "field"), ("picnic_table", "table", "bicycle_rack"),
)
_define(
    "barrel", "Barrel", S, ((0.55, 0.65), None, (0.85, 0.95)),
    [_cyl("body", 0, 0, 0, 0.94, 0.94, 1.0, "color"), _cyl("hoop", 0, 0, 0.15, 1.0, 1.0, 0.05, "accent"),
     _cyl("hoop", 0, 0, 0.8, 1.0, 1.0, 0.05, "accent")],
    {"color": ("blue", "red", "yellow", "green", "black", "orange", "brown"),
     "accent": ("silver", "black", "gray"), "material": ("steel", "plastic", "oak wood"), "condition": CONDITION},
    "{condition} {color} {material} barrel with {accent} hoops", "squat cylinder",
    ("waist-high cylinder", "hoops around the body", "flat lid"),
    ("gravel", "dirt", "building", "farm", "hillside_village"), ("water", "road", "park"),
    ("trash_can", "hay_bale", "bollard"),
)
_define(
    "trash_can", "TrashCan", S, ((0.5, 0.7), None, (0.9, 1.1)),
    [_cyl("body", 0, 0, 0, 0.9, 0.9, 0.86, "color"), _cyl("lid", 0, 0, 0.86, 1.0, 1.0, 0.14, "accent")],
    {"color": ("green", "black", "gray", "blue", "dark green", "brown"), "accent": ("black", "gray", "silver"),
     "material": ("plastic", "steel", "galvanised steel"), "condition": CONDITION},
    "{condition} {color} {material} trash can with a {accent} lid", "waist-high bin",
    ("waist-high bin", "lid on top", "no nozzles"),
    ("sidewalk", "plaza", "building", "park", "city_street", "downtown"), ("water", "field"),
    ("barrel", "mailbox", "fire_hydrant"),
)
_define(
    "dog", "Dog", S, ((0.7, 1.0), (0.25, 0.35), (0.5, 0.75)), _quadruped("color"),
    {"color": ("brown", "black", "white", "golden", "gray", "tan"), "material": ("short fur", "long fur", "curly fur"),
     "size": ("small", "medium-sized", "large"), "pose": ("standing", "sniffing the ground", "walking")},
    "{size} {color} dog with {material}, {pose}", "small four-legged animal",
    ("four legs", "head and tail", "fur"),
    ("grass", "sidewalk", "park", "suburb", "farm", "person"), ("road", "water"), ("cat", "goat", "sheep"),
)
_HUMAN_ATTRS = {
    "color": ("red", "blue", "white", "black", "pale green", "yellow", "orange", "gray", "pink"),
    "accent": ("dark gray", "blue", "black", "khaki", "gray", "brown"),
    "material": ("cotton", "denim", "wool", "nylon"), "top": ("shirt", "jacket", "hoodie", "t-shirt"),
}
_define(
    "person", "Human", S, ((0.45, 0.55), (0.25, 0.35), (1.6, 1.85)), _HUMAN,
    {**_HUMAN_ATTRS, "pose": ("standing", "walking", "waiting", "looking at a phone")},
    "a person wearing a {color} {material} {top} and {accent} pants, {pose}", "upright human figure",
    ("upright figure", "head and shoulders", "legs"),
    ("sidewalk", "plaza", "grass", "park", "bench", "bus_stop_shelter", *STREET), ("water", "road"),
    ("child", "statue", "scarecrow"),
)
_define(
    "child", "Child", S, ((0.35, 0.45), (0.2, 0.28), (1.0, 1.35)), _HUMAN,
    {**_HUMAN_ATTRS, "pose": ("standing", "playing", "running")},
    "a child wearing a {color} {material} {top} and {accent} pants, {pose}", "small human figure",
    ("small upright figure", "head", "legs"),
    ("grass", "plaza", "park", "swing_set", "slide", "monkey_bars", "suburb"), ("water", "road"),
    ("person", "dog", "snowman"),
)
_define(
    "bicycle", "Bicycle", S, ((1.6, 1.8), (0.45, 0.6), (0.95, 1.1)),
    [_box("wheel", 0.3, 0, 0, 0.38, 0.08, 0.62, "black"), _box("wheel", -0.3, 0, 0, 0.38, 0.08, 0.62, "black"),
     _box("frame", 0, 0, 0.35, 0.6, 0.08, 0.3, "color"), _box("seat", -0.12, 0, 0.75, 0.15, 0.3, 0.06, "black"),
     _box("handlebar", 0.25, 0, 0.85, 0.06, 1.0, 0.06, "accent")],
    {"color": ("red", "blue", "black", "white", "green", "yellow", "silver", "orange"),
     "accent": ("black", "silver"), "material": ("aluminium", "steel", "carbon"),
     "style": ("road", "mountain", "city"), "condition": CONDITION},
    "{condition} {color} {style} bicycle with a {material} frame and {accent} handlebars", "thin two-wheeler",
    ("two thin wheels", "diamond frame", "handlebars", "no engine"),
    ("sidewalk", "plaza", "bicycle_rack", "building", "park", "city_street", "old_town", "suburb"),
    ("water", "field"), ("motorcycle", "stroller", "bicycle_rack"),
)
_define(
    "motorcycle", "Motorcycle", S, ((1.9, 2.2), (0.7, 0.85), (1.1, 1.3)),
    [_box("wheel", 0.33, 0, 0, 0.3, 0.18, 0.5, "black"), _box("wheel", -0.33, 0, 0, 0.3, 0.18, 0.5, "black"),
     _box("body", 0, 0, 0.35, 0.5, 0.5, 0.3, "color"), _box("seat", -0.15, 0, 0.62, 0.35, 0.4, 0.08, "black"),
     _box("handlebar", 0.25, 0, 0.82, 0.06, 1.0, 0.06, "silver")],
    {"color": ("red", "black", "blue", "orange", "silver", "yellow", "green"),
     "material": ("chrome", "steel", "black steel"), "style": ("sport", "cruiser", "touring"),
     "condition": CONDITION},
    "{condition} {color} {style} motorcycle with a {material} exhaust and a black seat", "two-wheeler with engine",
    ("two wheels", "fuel tank and engine", "black seat"),
    ("road", "sidewalk", "building", *STREET), ("water", "grass", "field"), ("bicycle", "race_car", "golf_cart"),
)
_define(
    "sign_post", "SignPost", S, ((0.5, 0.8), (0.08, 0.12), (2.2, 2.8)),
    [_cyl("pole", 0, 0, 0, 0.1, 0.8, 0.8, "accent"), _box("sign", 0, 0, 0.72, 1.0, 0.5, 0.28, "color")],
    {"color": ("red", "blue", "green", "yellow", "white", "brown"), "accent": ("gray", "silver", "brown"),
     "material": ("aluminium", "steel", "wood"), "shape": ("square", "rectangular", "wide"),
     "condition": CONDITION},
    "{condition} {material} sign post carrying a {shape} {color} sign on a {accent} pole", "thin pole with a panel",
    ("thin pole", "flat sign panel on top", "lettering"),
    ("sidewalk", "road", "grass", "park", "winter_town", *STREET), ("water",),
    ("street_lamp", "traffic_light", "parking_meter"),
)
_define(
    "mailbox", "Mailbox", S, ((0.45, 0.55), (0.35, 0.45), (1.05, 1.3)),
    [_box("post", 0, 0, 0, 0.2, 0.25, 0.7, "accent"), _box("box", 0, 0, 0.7, 1.0, 0.8, 0.3, "color"),
     _box("flag", 0.1, 0.45, 0.75, 0.1, 0.1, 0.2, "red")],
    {"color": ("blue", "black", "red", "green", "white", "silver", "gray"), "accent": ("brown", "black", "white", "gray"),
     "material": ("steel", "aluminium", "plastic"), "condition": CONDITION},
    "{condition} {color} {material} mailbox on a {accent} post with a red flag", "box on a post",
    ("box on a post", "small red flag", "waist height"),
    ("sidewalk", "grass", "building", "suburb", "winter_town", "farm"), ("water", "field", "road"),
    ("trash_can", "parking_meter", "utility_box"),
)
_define(
    "chair", "Chair", S, ((0.45, 0.55), (0.45, 0.55), (0.85, 1.0)),
    [_box("seat", 0, 0, 0.45, 1.0, 1.0, 0.06, "color"), _box("backrest", -0.45, 0, 0.51, 0.1, 1.0, 0.49, "color"),
     *_four("leg", 0.42, 0.42, 0, 0.08, 0.08, 0.45, "accent")],
    {"color": ("white", "black", "red", "blue", "green", "brown", "yellow"), "accent": ("silver", "black", "brown", "white"),
     "material": ("plastic", "wood", "metal", "wicker"), "condition": CONDITION},
    "{condition} {color} {material} chair with {accent} legs and a straight backrest", "single seat",
    ("single seat", "straight backrest", "four legs"),
    ("plaza", "sidewalk", "table", "building", "downtown", "old_town"), ("road", "water", "field"),
    ("bench", "table", "stroller"),
)
_define(
    "table", "Table", S, ((1.0, 1.4), (0.7, 0.9), (0.72, 0.8)),
    [_box("top", 0, 0, 0.9, 1.0, 1.0, 0.1, "color"), *_four("leg", 0.44, 0.42, 0, 0.06, 0.08, 0.9, "accent")],
    {"color": ("white", "brown", "black", "green", "gray"), "accent": ("silver", "black", "brown"),
     "material": ("wood", "plastic", "metal"), "condition": CONDITION},
    "{condition} {color} {material} table with four {accent} legs", "flat top on legs",
    ("flat rectangular top", "four legs", "no bench seats"),
    ("plaza", "sidewalk", "building", "chair", "park", "downtown", "old_town"), ("road", "water"),
    ("picnic_table", "bench", "chair"),
)
_define(
    "piano", "Piano", S, ((1.4, 1.6), (0.55, 0.65), (1.2, 1.35)),
    [_box("case", 0, 0.1, 0, 1.0, 0.8, 1.0, "color"), _box("keyboard", 0, -0.35, 0.55, 0.9, 0.3, 0.05, "white")],
    {"color": ("black", "brown", "white", "dark brown", "red"), "material": ("lacquered wood", "walnut", "oak"),
     "condition": CONDITION},
    "{condition} {color} {material} upright piano with a white keyboard", "tall cabinet",
    ("upright cabinet", "white keyboard", "glossy finish"),
    ("plaza", "building", "old_town", "downtown"), ("road", "water", "field", "farm"),
    ("table", "vending_machine", "utility_box"),
)
_define(
    "street_lamp", "StreetLamp", S, ((1.0, 1.4), (0.25, 0.35), (4.5, 6.5)),
    [_cyl("pole", -0.4, 0, 0, 0.15, 0.6, 1.0, "color"), _box("arm", 0, 0, 0.95, 0.9, 0.3, 0.02, "color"),
     _box("lamp", 0.38, 0, 0.92, 0.24, 0.9, 0.04, "accent")],
    {"color": ("black", "dark green", "gray", "silver"), "accent": ("white", "yellow", "silver"),
     "material": ("steel", "cast iron", "aluminium"), "condition": CONDITION},
    "{condition} {color} {material} street lamp with a curved arm and a {accent} lamp head", "tall thin pole",
    ("tall pole", "arm at the top", "lamp head"),
    ("sidewalk", "road", "plaza", "park", "winter_town", *STREET), ("water", "field"),
    ("sign_post", "traffic_light", "windmill"),
)
_define(
    "traffic_cone", "TrafficCone", S, ((0.35, 0.45), None, (0.5, 0.75)),
    [_box("base", 0, 0, 0, 1.0, 1.0, 0.06, "black"), _cone("cone", 0, 0, 0.06, 0.8, 0.8, 0.94, "color"),
     _cyl("stripe", 0, 0, 0.45, 0.5, 0.5, 0.1, "white")],
    {"color": ("orange", "red", "yellow", "lime"), "material": ("plastic", "rubber", "PVC"), "condition": CONDITION},
    "{condition} {color} {material} traffic cone with a white reflective stripe and a black base", "small cone",
    ("pointed cone", "white stripe", "square black base"),
    ("road", "sidewalk", "building", "city_street", "downtown"), ("grass", "water", "field", "park"),
    ("fire_hydrant", "bollard", "parasol"),
)
_define(
    "phone_booth", "PhoneBooth", S, ((0.9, 1.1), None, (2.2, 2.5)),
    [_box("booth", 0, 0, 0, 0.9, 0.9, 0.92, "color"), _box("window", 0, 0, 0.4, 0.94, 0.94, 0.4, "glass"),
     _box("roof", 0, 0, 0.92, 1.0, 1.0, 0.08, "accent")],
    {"color": ("red", "blue", "green", "silver", "white", "yellow"), "accent": ("black", "white", "gold"),
     "material": ("cast iron", "steel", "aluminium"), "condition": CONDITION},
    "{condition} {color} {material} phone booth with glass panels and a {accent} roof", "narrow upright cabin",
    ("person-sized cabin", "glass panels", "roof sign"),
    ("sidewalk", "plaza", "building", "city_street", "old_town", "downtown"), ("grass", "field", "water", "farm"),
    ("vending_machine", "bus_stop_shelter", "utility_box"),
)
_define(
    "monkey_bars", "MonkeyBars", S, ((2.0, 2.3), (0.5, 0.8), (1.9, 2.3)),
    [*_four("pole", 0.47, 0.4, 0, 0.05, 0.1, 1.0, "color"), _box("bar", 0, 0.4, 0.95, 1.0, 0.08, 0.05, "accent"),
     _box("bar", 0, -0.4, 0.95, 1.0, 0.08, 0.05, "accent"),
     *[_box("bar", x, 0, 0.95, 0.03, 0.8, 0.05, "accent") for x in (-0.25, 0.0, 0.25)]],
    {"color": ("red", "blue", "green", "yellow", "orange"), "accent": ("yellow", "red", "blue", "silver"),
     "material": ("metal", "steel", "painted steel"), "condition": CONDITION},
    "{condition} {color} monkey bars: vertical {color} poles connected by horizontal {accent} bars, "
    "{material} construction, used for climbing in playgrounds",
    "climbing frame", ("vertical poles", "horizontal bars overhead", "playground setting"),
    ("grass", "park", "suburb", "swing_set", "slide"), ("road", "water", "downtown", "field"),
    ("swing_set", "bicycle_rack", "slide"),
)
_define(
    "cat", "Cat", S, ((0.4, 0.55), (0.15, 0.2), (0.25, 0.35)), _quadruped("color"),
    {"color": ("black", "white", "orange", "gray", "brown", "cream"), "material": ("short", "long", "fluffy"),
     "pose": ("sitting", "walking", "stretching")},
    "{color} cat with {material} fur, {pose}", "tiny four-legged animal", ("four legs", "pointed ears", "long tail"),
    ("sidewalk", "grass", "building", "suburb", "old_town", "farm"), ("road", "water", "downtown"),
    ("dog", "goat", "sheep"),
)
_define(
    "parking_meter", "ParkingMeter", S, ((0.25, 0.35), None, (1.2, 1.4)),
    [_cyl("post", 0, 0, 0, 0.4, 0.4, 0.75, "accent"), _box("head", 0, 0, 0.75, 1.0, 0.8, 0.25, "color")],
    {"color": ("gray", "silver", "black", "blue", "green", "yellow"), "accent": ("black", "gray", "silver"),
     "material": ("steel", "aluminium"), "condition": CONDITION},
    "{condition} {color} {material} parking meter on a {accent} post with a digital display", "thin post with a head",
    ("thin post", "meter head", "digital display"),
    ("sidewalk", "road", "city_street", "downtown", "old_town"), ("grass", "field", "water", "park", "farm"),
    ("fire_hydrant", "sign_post", "mailbox"),
)
_define(
    "bollard", "Bollard", S, ((0.2, 0.3), None, (0.8, 1.1)),
    [_cyl("body", 0, 0, 0, 0.9, 0.9, 0.9, "color"), _cyl("stripe", 0, 0, 0.7, 1.0, 1.0, 0.08, "accent"),
     _cone("cap", 0, 0, 0.9, 0.9, 0.9, 0.1, "color")],
    {"color": ("yellow", "black", "gray", "red", "silver", "dark green"), "accent": ("white", "yellow", "black"),
     "material": ("steel", "concrete", "cast iron"), "condition": CONDITION},
    "{condition} {color} {material} bollard with a {accent} reflective band", "short post",
    ("short round post", "reflective band", "rounded cap"),
    ("sidewalk", "plaza", "road", "downtown", "city_street", "old_town"), ("grass", "field", "water", "farm"),
    ("fire_hydrant", "parking_meter", "traffic_cone"),
)
_define(
    "planter", "Planter", S, ((1.0, 1.4), (0.5, 0.7), (0.5, 0.8)),
    [_box("box", 0, 0, 0, 1.0, 1.0, 0.6, "color"), _box("plants", 0, 0, 0.6, 0.9, 0.8, 0.4, "accent")],
    {"color": ("gray", "brown", "terracotta", "white", "black"), "accent": ("green", "pink", "red", "yellow", "purple"),
     "material": ("concrete", "wood", "stone"), "condition": CONDITION},
    "{condition} {color} {material} planter box full of shrubs with {accent} flowers", "low box with greenery",
    ("low rectangular box", "plants on top", "flowers"),
    ("plaza", "sidewalk", "building", "downtown", "old_town", "city_street"), ("road", "field", "water"),
    ("trash_can", "bench", "hay_bale"),
)
_define(
    "vending_machine", "VendingMachine", S, ((0.9, 1.1), (0.7, 0.85), (1.75, 1.95)),
    [_box("cabinet", 0, 0.05, 0, 1.0, 0.9, 1.0, "color"), _box("panel", 0, -0.45, 0.3, 0.8, 0.1, 0.6, "glass")],
    {"color": ("red", "blue", "white", "black", "green", "orange"), "material": ("steel", "sheet metal"),
     "condition": CONDITION},
    "{condition} {color} {material} vending machine with a lit glass front panel", "tall box",
    ("tall cabinet", "glass front", "coin slot"),
    ("plaza", "sidewalk", "building", "bus_stop_shelter", "downtown", "city_street"),
    ("grass", "field", "water", "farm", "park"), ("phone_booth", "piano", "utility_box"),
)
_define(
    "parasol", "Parasol", S, ((1.1, 1.4), None, (2.2, 2.6)),
    [_box("base", 0, 0, 0, 0.3, 0.3, 0.04, "dark gray"), _cyl("pole", 0, 0, 0, 0.04, 0.04, 0.85, "silver"),
     _cone("canopy", 0, 0, 0.7, 1.0, 1.0, 0.3, "color")],
    {"color": ("red", "white", "blue", "yellow", "green", "orange"), "material": ("canvas", "fabric", "polyester"),
     "condition": CONDITION},
    "{condition} {color} {material} parasol on a silver pole with a weighted base", "canopy on a pole",
    ("round canopy", "single pole", "weighted base"),
    ("plaza", "grass", "table", "park", "building"), ("road", "water", "field"), ("tent", "street_lamp", "traffic_cone"),
)
_define(
    "wheelbarrow", "Wheelbarrow", S, ((1.3, 1.5), (0.55, 0.65), (0.6, 0.75)),
    [_box("tray", 0.05, 0, 0.45, 0.6, 1.0, 0.55, "color"), _box("wheel", 0.42, 0, 0, 0.16, 0.15, 0.45, "black"),
     _box("handle", -0.3, 0.4, 0.45, 0.4, 0.08, 0.06, "accent"), _box("handle", -0.3, -0.4, 0.45, 0.4, 0.08, 0.06, "accent")],
    {"color": ("green", "red", "orange", "yellow", "blue", "gray"), "accent": ("wood", "black", "gray"),
     "material": ("steel", "plastic"), "condition": CONDITION},
    "{condition} {color} {material} wheelbarrow with a single black wheel and two {accent} handles", "small tray on a wheel",
    ("open tray", "single front wheel", "two handles"),
    ("dirt", "gravel", "field", "farm", "building", "suburb"), ("road", "water", "downtown", "plaza"),
    ("shopping_cart", "stroller", "sled"),
)
_define(
    "hay_bale", "HayBale", S, ((1.1, 1.4), None, (1.0, 1.3)),
    [_cyl("bale", 0, 0, 0, 0.97, 0.97, 1.0, "color"), _cyl("twine", 0, 0, 0.48, 1.0, 1.0, 0.04, "accent")],
    {"color": ("golden", "tan", "yellow", "pale green"), "accent": ("white", "black", "green"),
     "material": ("straw", "hay", "dry grass"), "condition": CONDITION},
    "{condition} {color} round hay bale of {material} tied with {accent} twine", "round bale",
    ("round bale", "straw texture", "twine band"),
    ("field", "dirt", "farm", "barn", "grain_silo", "tractor"),
    ("road", "sidewalk", "plaza", "water", *TOWN_NO), ("barrel", "tarp", "planter"),
)
_define(
    "sheep", "Sheep", S, ((1.0, 1.3), (0.4, 0.5), (0.75, 0.95)), _quadruped("accent"),
    {"color": ("white", "cream", "gray", "black", "brown"), "accent": ("black", "white", "brown"),
     "material": ("thick wool", "shorn wool", "curly wool"), "pose": ("grazing", "standing", "walking")},
    "{color} sheep with {material} and a {accent} face, {pose}", "woolly four-legged animal",
    ("woolly body", "four thin legs", "small head"),
    ("field", "grass", "farm", "barn", "tree"), ("road", "sidewalk", "plaza", "water", *TOWN_NO),
    ("goat", "dog", "cow"),
)
_define(
    "goat", "Goat", S, ((0.85, 1.1), (0.3, 0.4), (0.7, 0.9)), _quadruped("accent"),
    {"color": ("white", "brown", "black", "gray", "tan"), "accent": ("white", "black", "brown"),
     "material": ("short coat", "shaggy coat"), "pose": ("grazing", "standing", "climbing")},
    "{color} goat with a {material}, a {accent} head and small horns, {pose}", "lean four-legged animal",
    ("four legs", "small horns", "beard"),
    ("field", "grass", "dirt", "farm", "hillside_village", "barn"), ("road", "sidewalk", "plaza", "water", *TOWN_NO),
    ("sheep", "dog", "cow"),
)
_define(
    "scarecrow", "Scarecrow", S, ((1.0, 1.4), (0.25, 0.35), (1.7, 2.0)),
    [_box("pole", 0, 0, 0, 0.06, 0.3, 0.9, "wood"), _box("torso", 0, 0, 0.45, 0.35, 0.8, 0.35, "color"),
     _box("arm", 0, 0, 0.62, 1.0, 0.25, 0.06, "accent"), _cyl("head", 0, 0, 0.8, 0.2, 0.8, 0.12, "tan"),
     _cone("hat", 0, 0, 0.92, 0.3, 1.0, 0.08, "tan")],
    {"color": ("red", "blue", "brown", "green", "orange"), "accent": ("red", "blue", "brown", "green", "khaki"),
     "material": ("straw", "burlap", "cloth"), "condition": CONDITION},
    "{condition} {material} scarecrow wearing a {color} shirt with outstretched {accent} sleeves and a straw hat",
    "cross-shaped figure", ("outstretched arms", "straw hat", "pole instead of legs"),
    ("field", "dirt", "farm", "grain_silo"), ("road", "sidewalk", "plaza", "water", *TOWN_NO),
    ("person", "sign_post", "child"),
)
_define(
    "snowman", "Snowman", S, ((0.7, 0.9), None, (1.5, 1.8)),
    [_cyl("body", 0, 0, 0, 1.0, 1.0, 0.42, "white"), _cyl("body", 0, 0, 0.42, 0.75, 0.75, 0.3, "white"),
     _cyl("scarf", 0, 0, 0.68, 0.6, 0.6, 0.05, "accent"), _cyl("head", 0, 0, 0.72, 0.5, 0.5, 0.2, "white"),
     _cyl("hat", 0, 0, 0.92, 0.4, 0.4, 0.08, "color")],
    {"color": ("black", "red", "blue", "green"), "accent": ("red", "blue", "green", "yellow"),
     "material": ("packed snow", "wet snow", "powdery snow")},
    "{material} snowman with three stacked balls, a {color} hat and a {accent} scarf", "stacked white balls",
    ("stacked snow balls", "hat", "scarf"),
    ("snow", "winter_town", "park"), ("road", "water", "field"), ("child", "person", "statue"),
)
_define(
    "sled", "Sled", S, ((1.0, 1.3), (0.4, 0.55), (0.25, 0.4)),
    [_box("deck", 0, 0, 0.4, 0.9, 1.0, 0.25, "color"), _box("runner", 0, 0.42, 0, 1.0, 0.12, 0.4, "accent"),
     _box("runner", 0, -0.42, 0, 1.0, 0.12, 0.4, "accent")],
    {"color": ("red", "blue", "brown", "green", "yellow"), "accent": ("silver", "black", "red", "brown"),
     "material": ("wood", "plastic", "aluminium"), "condition": CONDITION},
    "{condition} {color} {material} sled with {accent} runners", "low flat board",
    ("low deck", "two runners", "rope at the front"),
    ("snow", "winter_town", "park"), ("road", "water", "field", "farm"), ("wheelbarrow", "bench", "tarp"),
)
_define(
    "gas_pump", "GasPump", S, ((0.8, 1.0), (0.5, 0.6), (1.8, 2.1)),
    [_box("base", 0, 0, 0, 1.0, 1.0, 0.08, "gray"), _box("body", 0, 0, 0.08, 0.9, 0.9, 0.84, "color"),
     _box("top", 0, 0, 0.92, 1.0, 1.0, 0.08, "accent")],
    {"color": ("red", "white", "blue", "green", "yellow"), "accent": ("white", "red", "black"),
     "material": ("steel", "sheet metal"), "condition": CONDITION},
    "{condition} {color} {material} gas pump with a {accent} top and a hose holster", "upright cabinet",
    ("upright cabinet", "hose and nozzle", "price display"),
    ("road", "gravel", "building", "city_street", "suburb", "farm"), ("grass", "water", "park", "plaza"),
    ("vending_machine", "phone_booth", "utility_box"),
)
_define(
    "well", "Well", S, ((1.2, 1.4), None, (1.8, 2.3)),
    [_cyl("wall", 0, 0, 0, 1.0, 1.0, 0.35, "color"), _box("post", 0, 0.44, 0.35, 0.08, 0.08, 0.45, "wood"),
     _box("post", 0, -0.44, 0.35, 0.08, 0.08, 0.45, "wood"), _box("roof", 0, 0, 0.8, 0.6, 1.0, 0.2, "accent")],
    {"color": ("gray", "tan", "brown", "beige"), "accent": ("red", "brown", "dark green", "gray"),
     "material": ("stone", "brick", "fieldstone"), "condition": CONDITION},
    "{condition} {color} {material} well with a round wall and a small {accent} roof on two posts",
    "round wall with a roof", ("round low wall", "two posts", "small roof"),
    ("grass", "dirt", "plaza", "farm", "old_town", "hillside_village"), ("road", "downtown", "water", "sidewalk"),
    ("fountain", "barrel", "gazebo"),
)
_define(
    "stroller", "Stroller", S, ((0.8, 0.95), (0.5, 0.6), (0.95, 1.1)),
    [*_four("wheel", 0.38, 0.42, 0, 0.15, 0.12, 0.22, "black"), _box("seat", 0, 0, 0.22, 0.7, 0.9, 0.4, "color"),
     _box("canopy", -0.15, 0, 0.62, 0.5, 0.95, 0.3, "accent"), _box("handle", -0.45, 0, 0.9, 0.1, 0.9, 0.05, "black")],
    {"color": ("navy", "gray", "red", "black", "pink", "blue", "green"), "accent": ("black", "gray", "beige"),
     "material": ("fabric", "nylon", "canvas"), "condition": CONDITION},
    "{condition} {color} {material} baby stroller with a {accent} canopy and four small wheels", "small pram",
    ("four small wheels", "canopy", "push handle"),
    ("sidewalk", "plaza", "park", "person", "bench", "suburb"), ("road", "field", "water", "farm"),
    ("shopping_cart", "wheelbarrow", "bicycle"),
)
_define(
    "shopping_cart", "ShoppingCart", S, ((0.9, 1.05), (0.55, 0.65), (0.95, 1.05)),
    [*_four("wheel", 0.4, 0.4, 0, 0.1, 0.1, 0.12, "black"), _box("basket", 0.05, 0, 0.4, 0.85, 1.0, 0.45, "color"),
     _box("handle", -0.46, 0, 0.85, 0.08, 1.0, 0.1, "accent")],
    {"color": ("silver", "red", "blue", "green", "gray"), "accent": ("red", "blue", "black"),
     "material": ("wire", "steel", "plastic"), "condition": CONDITION},
    "{condition} {color} {material} shopping cart with a {accent} handle", "wire basket on wheels",
    ("wire basket", "four small wheels", "push handle"),
    ("sidewalk", "plaza", "building", "road", "city_street", "downtown", "suburb"),
    ("grass", "field", "water", "farm", "park"), ("stroller", "wheelbarrow", "bicycle_rack"),
)
_define(
    "statue", "Statue", S, ((0.9, 1.3), None, (2.2, 3.2)),
    [_box("pedestal", 0, 0, 0, 1.0, 1.0, 0.35, "accent"), _box("figure", 0, 0, 0.35, 0.4, 0.4, 0.5, "color"),
     _cyl("head", 0, 0, 0.85, 0.25, 0.25, 0.15, "color")],
    {"color": ("bronze", "gray", "white", "dark green"), "accent": ("gray", "white", "tan"),
     "material": ("bronze", "marble", "granite", "stone"), "condition": CONDITION},
    "{condition} {color} {material} statue of a standing figure on a {accent} stone pedestal", "figure on a plinth",
    ("pedestal", "motionless figure", "single colour"),
    ("plaza", "grass", "park", "old_town", "downtown", "fountain"), ("road", "field", "water", "farm"),
    ("person", "fountain", "street_lamp"),
)
_define(
    "traffic_light", "TrafficLight", S, ((0.8, 1.2), (0.3, 0.4), (3.2, 4.0)),
    [_cyl("pole", -0.4, 0, 0, 0.15, 0.5, 0.85, "color"), _box("arm", 0, 0, 0.85, 0.95, 0.3, 0.04, "color"),
     _box("signal_head", 0.3, 0, 0.6, 0.2, 0.9, 0.25, "accent")],
    {"color": ("gray", "black", "yellow", "dark green", "silver"), "accent": ("black", "yellow", "gray"),
     "material": ("steel", "aluminium"), "condition": CONDITION},
    "{condition} {color} {material} traffic light pole with a {accent} signal head showing red, amber and green lamps",
    "pole with a signal head", ("pole", "signal head with three lamps", "at a road"),
    ("road", "sidewalk", *STREET), ("grass", "field", "water", "farm", "park"),
    ("street_lamp", "sign_post", "parking_meter"),
)
_define(
    "utility_box", "UtilityBox", S, ((0.9, 1.2), (0.45, 0.6), (1.1, 1.5)),
    [_box("plinth", 0, 0, 0, 0.9, 0.9, 0.05, "gray"), _box("cabinet", 0, 0, 0.05, 1.0, 1.0, 0.95, "color")],
    {"color": ("gray", "green", "beige", "dark green", "silver"), "material": ("steel", "sheet metal", "aluminium"),
     "sticker": ("yellow", "red", "white"), "condition": CONDITION},
    "{condition} {color} {material} utility box with a {sticker} warning sticker", "plain cabinet",
    ("plain metal cabinet", "warning sticker", "no display"),
    ("sidewalk", "building", "grass", "city_street", "suburb", "downtown"), ("field", "water", "park"),
    ("vending_machine", "mailbox", "gas_pump"),
)
_define(
    "bicycle_rack", "BicycleRack", S, ((1.6, 2.0), (0.4, 0.6), (0.75, 0.9)),
    [_box("rail", 0, 0, 0, 1.0, 0.2, 0.05, "accent"),
     *[_box("hoop", x, 0, 0.05, 0.03, 1.0, 0.95, "color") for x in (-0.33, 0.0, 0.33)]],
    {"color": ("silver", "black", "green", "blue", "yellow", "red"), "accent": ("gray", "black", "silver"),
     "material": ("galvanised steel", "stainless steel", "steel"), "condition": CONDITION},
    "{condition} {color} {material} bicycle rack with three hoops on a {accent} base rail", "row of hoops",
    ("row of hoops", "base rail", "knee height"),
    ("sidewalk", "plaza", "building", "bicycle", "city_street", "downtown", "park"), ("road", "field", "water", "farm"),
    ("bench", "monkey_bars", "bicycle"),
)
_define(
    "cow", "Cow", S, ((1.9, 2.2), (0.55, 0.7), (1.3, 1.5)), _quadruped("accent"),
    {"color": ("black", "brown", "white", "tan"), "accent": ("white", "black", "brown"),
     "material": ("spotted coat", "plain coat"), "pose": ("grazing", "standing", "lying down")},
    "{color} cow with a {material} and a {accent} head, {pose}", "large four-legged animal",
    ("bulky body", "four legs", "horns or ear tags"),
    ("field", "grass", "farm", "barn", "hay_bale"), ("road", "sidewalk", "plaza", "water", *TOWN_NO),
    ("horse", "sheep", "goat"),
)
_define(
    "horse", "Horse", S, ((2.0, 2.4), (0.5, 0.65), (1.5, 1.75)), _quadruped("accent"),
    {"color": ("brown", "black", "white", "gray", "chestnut"), "accent": ("black", "white", "brown"),
     "material": ("glossy coat", "shaggy coat"), "pose": ("grazing", "standing", "trotting")},
    "{color} horse with a {material} and a {accent} mane, {pose}", "tall four-legged animal",
    ("long legs", "long neck and mane", "tail"),
    ("field", "grass", "dirt", "farm", "barn"), ("road", "sidewalk", "plaza", "water", *TOWN_NO),
    ("cow", "goat", "statue"),
)

# ------------------------------------------------------------------------------------------------ mid
_CAR_ATTRS = {
    "color": VEHICLE_COLORS, "finish": ("metallic", "matte", "glossy"),
    "condition": ("new", "worn", "dusty", "clean", "dented"), "material": ("steel", "aluminium"),
}
_define(
    "car", "Car", M, ((4.2, 4.9), (1.75, 1.95), (1.4, 1.6)),
    [_box("body", 0, 0, 0.18, 1.0, 1.0, 0.42, "color"), _box("cabin", -0.05, 0, 0.6, 0.5, 0.88, 0.4, "glass"),
     *_CAR_WHEELS],
    {**_CAR_ATTRS, "color": (*VEHICLE_COLORS, "green"), "doors": ("two-door", "four-door"),
     "extra": ("with rust patches and tinted windows", "with tinted windows", "with a roof rack", "with chrome trim")},
    "{condition} {finish} {color} {doors} car {extra}", "boxy vehicle",
    ("four wheels", "glass cabin", "car-sized body"),
    ("road", "gravel", "building", *STREET, "winter_town"), ("grass", "water", "plaza", "field", "park"),
    ("van", "pickup_truck", "limousine", "race_car", "golf_cart"),
)
_define(
    "pickup_truck", "PickupTruck", M, ((5.2, 5.8), (1.9, 2.05), (1.8, 1.95)),
    [_box("body", 0, 0, 0.15, 1.0, 1.0, 0.35, "color"), _box("cab", 0.1, 0, 0.5, 0.35, 0.9, 0.5, "color"),
     _box("bed", -0.28, 0, 0.5, 0.44, 1.0, 0.15, "color"), *_CAR_WHEELS],
    {**_CAR_ATTRS, "extra": ("with a loaded bed", "with a toolbox", "with mud-splashed fenders", "with a black bed liner")},
    "{condition} {color} pickup truck with an open cargo bed {extra}", "long vehicle with open bed",
    ("open cargo bed", "cab at the front", "four wheels"),
    ("road", "gravel", "dirt", "farm", "building", "suburb", "hillside_village"), ("plaza", "water", "park"),
    ("car", "van", "truck", "tractor"),
)
_define(
    "van", "Van", M, ((4.8, 5.3), (1.9, 2.05), (2.1, 2.5)),
    [_box("body", -0.025, 0, 0.12, 0.95, 1.0, 0.88, "color"), _box("windshield", 0.475, 0, 0.5, 0.05, 0.9, 0.35, "glass"),
     *_CAR_WHEELS],
    {**_CAR_ATTRS, "extra": ("with a sliding side door", "with a roof ladder", "with company lettering", "with rear windows")},
    "{condition} {color} panel van {extra}", "tall boxy vehicle",
    ("tall box body", "short bonnet", "four wheels"),
    ("road", "building", *STREET), ("grass", "water", "plaza", "park", "field"),
    ("car", "pickup_truck", "food_truck", "truck"),
)
_define(
    "limousine", "Limousine", M, ((6.2, 7.0), (1.85, 2.0), (1.4, 1.55)),
    [_box("body", 0, 0, 0.18, 1.0, 1.0, 0.42, "color"), _box("cabin", -0.05, 0, 0.6, 0.7, 0.88, 0.4, "glass"),
     *_CAR_WHEELS],
    {**_CAR_ATTRS, "color": ("black", "white", "silver", "dark gray", "navy"),
     "extra": ("with tinted windows", "with chrome trim", "with a long passenger cabin")},
    "{condition} {finish} {color} stretch limousine {extra}", "very long car",
    ("very long body", "long row of windows", "four wheels"),
    ("road", "building", "downtown", "city_street"), ("grass", "field", "farm", "water", "plaza"),
    ("car", "van", "race_car"),
)
_define(
    "race_car", "RaceCar", M, ((4.4, 4.9), (1.85, 2.0), (1.0, 1.2)),
    [_box("body", 0, 0, 0.12, 1.0, 0.9, 0.4, "color"), _box("cockpit", -0.05, 0, 0.52, 0.3, 0.4, 0.3, "black"),
     _box("wing", -0.45, 0, 0.6, 0.1, 1.0, 0.1, "accent"), *_four("wheel", 0.33, 0.43, 0, 0.14, 0.14, 0.4, "black")],
    {"color": ("red", "yellow", "blue", "orange", "white", "silver", "green"), "accent": ("black", "white", "red"),
     "material": ("carbon fibre", "fibreglass"), "condition": CONDITION},
    "{condition} {color} {material} race car with a {accent} rear wing and racing numbers", "low flat car",
    ("very low body", "rear wing", "wide exposed wheels"),
    ("road", "gravel", "plaza", "downtown", "city_street"), ("grass", "field", "water", "park"),
    ("car", "limousine", "motorcycle"),
)
_define(
    "tent", "Tent", M, ((2.5, 3.4), (2.2, 3.0), (1.5, 2.2)),
    [_box("body", -0.02, 0, 0, 0.96, 1.0, 0.5, "color"), _box("roof", 0, 0, 0.5, 1.0, 0.5, 0.5, "color"),
     _box("door", 0.48, 0, 0, 0.04, 0.4, 0.45, "accent")],
    {"color": ("orange", "green", "blue", "red", "yellow", "khaki", "gray"), "accent": ("gray", "black", "yellow"),
     "material": ("nylon", "canvas", "polyester"), "condition": CONDITION},
    "{condition} {color} {material} camping tent with a {accent} door flap", "small peaked shelter",
    ("peaked fabric roof", "door flap", "ground level"),
    ("grass", "field", "dirt", "park", "farm", "tree"), ("road", "sidewalk", "plaza", "water", "downtown", "city_street"),
    ("tarp", "parasol", "gazebo"),
)
_define(
    "swing_set", "SwingSet", M, ((3.2, 3.8), (1.8, 2.3), (2.2, 2.6)),
    [*_four("frame", 0.48, 0.45, 0, 0.04, 0.1, 0.95, "color"), _box("frame", 0, 0, 0.95, 1.0, 0.06, 0.05, "color"),
     _box("chain", 0.2, 0, 0.23, 0.02, 0.02, 0.72, "silver"), _box("chain", -0.2, 0, 0.23, 0.02, 0.02, 0.72, "silver"),
     _box("seat", 0.2, 0, 0.2, 0.12, 0.2, 0.03, "accent"), _box("seat", -0.2, 0, 0.2, 0.12, 0.2, 0.03, "accent")],
    {"color": ("blue", "red", "green", "yellow", "silver", "metallic blue"), "accent": ("black", "red", "yellow", "blue"),
     "material": ("steel", "wood", "metal"), "condition": CONDITION},
    "{condition} {color} {material} swing set frame with {accent} swings on chains", "A-frame with swings",
    ("A-frame", "top bar", "seats hanging on chains"),
    ("grass", "park", "suburb", "monkey_bars", "slide"), ("road", "downtown", "water", "field"),
    ("monkey_bars", "slide", "picnic_table"),
)
_define(
    "picnic_table", "PicnicTable", M, ((1.8, 2.1), (1.5, 1.8), (0.75, 0.8)),
    [_box("top", 0, 0, 0.88, 1.0, 0.45, 0.12, "color"), _box("seat", 0, 0.4, 0.55, 1.0, 0.2, 0.08, "color"),
     _box("seat", 0, -0.4, 0.55, 1.0, 0.2, 0.08, "color"), _box("leg", 0.4, 0, 0, 0.06, 0.9, 0.55, "accent"),
     _box("leg", -0.4, 0, 0, 0.06, 0.9, 0.55, "accent")],
    {"color": ("brown", "green", "red", "gray", "tan"), "accent": ("brown", "gray", "black"),
     "material": ("wood", "recycled plastic", "metal"), "condition": CONDITION},
    "{condition} {color} {material} picnic table with two attached bench seats", "table with benches",
    ("table top", "two attached benches", "A-frame legs"),
    ("grass", "plaza", "park", "tree", "suburb", "farm"), ("road", "water", "downtown"),
    ("table", "bench", "bleachers"),
)
_define(
    "bus_stop_shelter", "BusStopShelter", M, ((3.2, 4.0), (1.3, 1.7), (2.4, 2.8)),
    [_box("roof", 0, 0, 0.92, 1.0, 1.0, 0.08, "accent"), _box("wall", 0, 0.45, 0.08, 0.96, 0.08, 0.84, "glass"),
     _box("post", 0.47, -0.45, 0, 0.03, 0.06, 0.92, "color"), _box("post", -0.47, -0.45, 0, 0.03, 0.06, 0.92, "color"),
     _box("bench", 0, 0.3, 0.18, 0.6, 0.2, 0.04, "color")],
    {"color": ("silver", "green", "black", "red", "blue"), "accent": ("gray", "black", "green", "white"),
     "material": ("glass and steel", "aluminium", "steel"), "condition": CONDITION},
    "{condition} {color} {material} bus stop shelter with glass walls, a {accent} roof and a bench",
    "open-front shelter", ("glass back wall", "flat roof on posts", "bench inside"),
    ("sidewalk", "road", "winter_town", *STREET), ("grass", "field", "water", "farm", "park"),
    ("phone_booth", "gazebo", "vending_machine"),
)
_define(
    "tarp", "Tarp", M, ((2.5, 4.0), (2.0, 3.0), (0.4, 1.0)),
    [_box("cover", 0, 0, 0, 0.9, 0.9, 0.6, "color"), _box("cover", 0.1, -0.05, 0.6, 0.5, 0.5, 0.4, "color"),
     *_four("weight", 0.46, 0.46, 0, 0.08, 0.08, 0.25, "accent")],
    {"color": ("blue", "green", "orange", "brown", "gray", "silver"), "accent": ("black", "gray"),
     "material": ("plastic", "canvas", "polyethylene"), "condition": CONDITION},
    "{condition} {color} {material} tarp draped over a pile and held down with {accent} weights", "low draped sheet",
    ("draped sheet", "lumpy shape", "weights at the corners"),
    ("field", "dirt", "gravel", "farm", "building"), ("road", "plaza", "water", "downtown"),
    ("tent", "hay_bale", "car"),
)
_define(
    "tractor", "Tractor", M, ((3.5, 4.2), (1.9, 2.2), (2.5, 2.9)),
    [_box("body", 0.15, 0, 0.3, 0.7, 0.5, 0.3, "color"), _box("cab", -0.2, 0, 0.3, 0.35, 0.7, 0.6, "glass"),
     _box("roof", -0.2, 0, 0.9, 0.4, 0.75, 0.1, "color"), _box("wheel", -0.25, 0.4, 0, 0.35, 0.2, 0.55, "black"),
     _box("wheel", -0.25, -0.4, 0, 0.35, 0.2, 0.55, "black"), _box("wheel", 0.3, 0.38, 0, 0.22, 0.16, 0.33, "black"),
     _box("wheel", 0.3, -0.38, 0, 0.22, 0.16, 0.33, "black")],
    {"color": ("green", "red", "blue", "yellow", "orange"), "material": ("steel",), "condition": CONDITION},
    "{condition} {color} farm tractor with large black rear wheels and a glass cab", "vehicle with big rear wheels",
    ("large rear wheels", "small front wheels", "glass cab"),
    ("field", "dirt", "gravel", "farm", "barn", "hay_bale"), ("plaza", "sidewalk", "water", "park", *TOWN_NO),
    ("pickup_truck", "golf_cart", "truck"),
)
_define(
    "golf_cart", "GolfCart", M, ((2.3, 2.6), (1.15, 1.3), (1.7, 1.9)),
    [_box("body", 0, 0, 0.15, 1.0, 1.0, 0.3, "color"), _box("seat", -0.1, 0, 0.45, 0.3, 0.9, 0.15, "black"),
     *_four("post", 0.35, 0.45, 0.45, 0.03, 0.06, 0.47, "silver"), _box("roof", 0, 0, 0.92, 0.8, 1.0, 0.08, "accent"),
     *_four("wheel", 0.33, 0.42, 0, 0.15, 0.16, 0.2, "black")],
    {"color": ("white", "green", "red", "blue", "tan", "black"), "accent": ("white", "black", "tan"),
     "material": ("fibreglass", "plastic", "aluminium"), "condition": CONDITION},
    "{condition} {color} golf cart with a {accent} {material} roof on four posts", "small open vehicle",
    ("open sides", "roof on four posts", "small wheels"),
    ("grass", "gravel", "plaza", "sidewalk", "park"), ("water", "field", "downtown"),
    ("car", "tractor", "motorcycle"),
)
_define(
    "food_truck", "FoodTruck", M, ((5.5, 6.5), (2.1, 2.35), (2.7, 3.2)),
    [_box("body", -0.02, 0, 0.12, 0.96, 0.94, 0.88, "color"), _box("awning", -0.05, 0.47, 0.6, 0.4, 0.06, 0.05, "accent"),
     _box("windshield", 0.48, 0, 0.5, 0.04, 0.85, 0.3, "glass"), *_CAR_WHEELS],
    {"color": ("yellow", "red", "white", "blue", "orange", "pink", "green"), "accent": ("red", "white", "yellow", "black"),
     "material": ("steel", "aluminium"), "condition": CONDITION},
    "{condition} {color} food truck with a {accent} awning over the serving hatch", "boxy truck with a hatch",
    ("serving hatch", "awning", "menu board"),
    ("plaza", "road", "sidewalk", "park", "downtown", "city_street"), ("field", "water", "farm"),
    ("van", "bus", "truck"),
)
_define(
    "slide", "Slide", M, ((3.5, 4.5), (0.8, 1.1), (2.0, 2.6)),
    [_box("ladder", -0.42, 0, 0, 0.16, 0.7, 0.9, "accent"), _box("platform", -0.32, 0, 0.8, 0.2, 1.0, 0.06, "color"),
     _box("chute", -0.1, 0, 0.55, 0.25, 0.7, 0.05, "color"), _box("chute", 0.15, 0, 0.3, 0.25, 0.7, 0.05, "color"),
     _box("chute", 0.38, 0, 0.05, 0.24, 0.7, 0.05, "color")],
    {"color": ("red", "yellow", "blue", "green", "orange"), "accent": ("silver", "blue", "yellow", "red"),
     "material": ("plastic", "fibreglass", "steel"), "condition": CONDITION},
    "{condition} {color} {material} playground slide with a {accent} ladder", "sloping chute",
    ("ladder", "platform", "sloping chute"),
    ("grass", "park", "suburb", "monkey_bars", "swing_set"), ("road", "downtown", "water", "field"),
    ("swing_set", "monkey_bars", "picnic_table"),
)
_define(
    "trampoline", "Trampoline", M, ((3.0, 4.0), None, (0.85, 1.0)),
    [*_four("leg", 0.32, 0.32, 0, 0.04, 0.04, 0.75, "silver"), _cyl("pad", 0, 0, 0.75, 1.0, 1.0, 0.15, "color"),
     _cyl("mat", 0, 0, 0.9, 0.85, 0.85, 0.04, "black")],
    {"color": ("blue", "green", "red", "yellow", "orange", "black"), "material": ("spring steel", "galvanised steel"),
     "condition": CONDITION},
    "{condition} round trampoline with a black jumping mat and {color} safety padding on a {material} frame",
    "round flat disc", ("round black mat", "padded rim", "low legs"),
    ("grass", "suburb", "park"), ("road", "plaza", "downtown", "water", "sidewalk"),
    ("tarp", "swing_set", "fountain"),
)
_define(
    "gazebo", "Gazebo", M, ((3.5, 4.2), None, (3.0, 3.8)),
    [_box("floor", 0, 0, 0, 1.0, 1.0, 0.05, "accent"), *_four("post", 0.45, 0.45, 0.05, 0.06, 0.06, 0.6, "color"),
     _cone("roof", 0, 0, 0.65, 1.0, 1.0, 0.35, "accent")],
    {"color": ("white", "green", "brown", "red"), "accent": ("green", "red", "gray", "brown"),
     "material": ("wood", "wrought iron", "metal"), "condition": CONDITION},
    "{condition} {color} {material} gazebo with four posts and a {accent} conical roof", "roof on posts",
    ("open sides", "four posts", "conical roof"),
    ("grass", "plaza", "park", "tree", "suburb", "old_town"), ("road", "sidewalk", "water", "field"),
    ("bus_stop_shelter", "tent", "carousel"),
)

# ------------------------------------------------------------------------------------------------ big
_define(
    "shipping_container", "ShippingContainer", B, ((12.0, 12.4), (2.4, 2.5), (2.55, 2.9)),
    [_box("body", -0.005, 0, 0, 0.99, 1.0, 1.0, "color"), _box("doors", 0.495, 0, 0.02, 0.01, 0.94, 0.94, "accent")],
    {"color": ("red", "blue", "green", "orange", "gray", "white", "maroon", "yellow"), "accent": ("gray", "rust", "silver"),
     "material": ("steel", "corten steel"), "condition": CONDITION},
    "{condition} {color} {material} shipping container with corrugated walls and {accent} cargo doors",
    "long box", ("long corrugated box", "cargo doors at one end", "no wheels"),
    ("gravel", "dirt", "road", "building", "farm", "city_street"), ("grass", "plaza", "park", "water", "old_town"),
    ("truck", "bus", "barn"),
)
_define(
    "grain_silo", "GrainSilo", B, ((5.0, 7.0), None, (12.0, 18.0)),
    [_cyl("body", 0, 0, 0, 0.96, 0.96, 0.85, "color"), _cyl("band", 0, 0, 0.3, 1.0, 1.0, 0.02, "accent"),
     _cyl("band", 0, 0, 0.6, 1.0, 1.0, 0.02, "accent"), _cone("roof", 0, 0, 0.85, 0.96, 0.96, 0.15, "accent")],
    {"color": ("silver", "gray", "white", "blue"), "accent": ("silver", "red", "gray", "white"),
     "material": ("corrugated steel", "galvanised steel", "concrete"), "condition": CONDITION},
    "{condition} {color} {material} grain silo with a conical {accent} roof", "tall cylinder",
    ("tall cylinder", "conical roof", "next to farm buildings"),
    ("field", "dirt", "gravel", "farm", "barn", "hillside_village"),
    ("road", "plaza", "park", "water", "sidewalk", *TOWN_NO), ("water_tower", "windmill", "barrel"),
)
_define(
    "windmill", "Windmill", B, ((3.5, 4.5), (10.0, 14.0), (14.0, 20.0)),
    [_cyl("tower", 0, 0, 0, 0.8, 0.28, 0.7, "color"), _box("cap", 0, 0, 0.7, 1.0, 0.3, 0.1, "accent"),
     _box("blade", 0.45, 0, 0.45, 0.1, 0.08, 0.55, "accent"), _box("blade", 0.45, 0, 0.71, 0.1, 1.0, 0.04, "accent")],
    {"color": ("white", "red", "brown", "gray", "cream"), "accent": ("white", "gray", "brown", "black"),
     "material": ("wood", "stone", "brick"), "condition": CONDITION},
    "{condition} {color} {material} windmill with a round tower and four {accent} sails", "tower with sails",
    ("round tower", "four sails", "cap on top"),
    ("field", "grass", "farm", "hillside_village", "park"),
    ("road", "plaza", "sidewalk", "water", *TOWN_NO), ("water_tower", "grain_silo", "street_lamp"),
)
_define(
    "water_tower", "WaterTower", B, ((5.0, 7.0), None, (15.0, 22.0)),
    [*_four("leg", 0.3, 0.3, 0, 0.06, 0.06, 0.6, "gray"), _cyl("tank", 0, 0, 0.6, 1.0, 1.0, 0.3, "color"),
     _cone("roof", 0, 0, 0.9, 1.0, 1.0, 0.1, "accent")],
    {"color": ("white", "silver", "blue", "light blue", "red", "green"), "accent": ("red", "white", "gray", "silver"),
     "material": ("steel", "riveted steel"), "condition": CONDITION},
    "{condition} {color} {material} water tower with a cylindrical tank on four legs and a {accent} conical roof",
    "tank on tall legs", ("tank high on legs", "four legs", "conical roof"),
    ("field", "grass", "gravel", "dirt", "farm", "suburb", "hillside_village", "winter_town"),
    ("road", "plaza", "sidewalk", "water", "downtown", "old_town"), ("grain_silo", "windmill", "street_lamp"),
)
_define(
    "fountain", "Fountain", B, ((5.0, 7.0), None, (1.8, 3.0)),
    [_cyl("basin", 0, 0, 0, 1.0, 1.0, 0.2, "accent"), _cyl("water", 0, 0, 0.2, 0.9, 0.9, 0.02, "water"),
     _cyl("column", 0, 0, 0.2, 0.12, 0.12, 0.6, "accent"), _cyl("bowl", 0, 0, 0.75, 0.35, 0.35, 0.1, "color"),
     _cone("top", 0, 0, 0.85, 0.12, 0.12, 0.15, "color")],
    {"color": ("white", "gray", "bronze", "tan", "beige"), "accent": ("gray", "white", "tan"),
     "material": ("marble", "stone", "granite", "concrete"), "condition": CONDITION},
    "{condition} {color} {material} fountain with a round {accent} basin, a central column and an upper bowl",
    "round basin", ("round water basin", "central column", "upper bowl"),
    ("plaza", "grass", "park", "old_town", "downtown", "city_street"), ("road", "field", "farm", "water", "sidewalk"),
    ("well", "statue", "gazebo", "carousel"),
)
_define(
    "bus", "Bus", B, ((11.0, 12.5), (2.45, 2.55), (3.0, 3.3)),
    [_box("body", -0.01, 0, 0.1, 0.98, 0.96, 0.9, "color"), _box("window", -0.01, 0, 0.5, 0.94, 1.0, 0.3, "glass"),
     _box("windshield", 0.485, 0, 0.4, 0.03, 0.9, 0.45, "glass"), *_four("wheel", 0.32, 0.44, 0, 0.08, 0.12, 0.3, "black")],
    {"color": ("yellow", "red", "blue", "white", "green", "orange"), "material": ("steel", "aluminium"),
     "extra": ("with a route display", "with advertising panels", "with double doors"), "condition": CONDITION},
    "{condition} {color} city bus with a long band of dark windows {extra}", "very long vehicle",
    ("very long body", "band of side windows", "route display"),
    ("road", "bus_stop_shelter", *STREET), ("grass", "plaza", "field", "farm", "water", "park"),
    ("truck", "food_truck", "van", "shipping_container"),
)
_define(
    "barn", "Barn", B, ((10.0, 14.0), (7.0, 10.0), (7.0, 10.0)),
    [_box("wall", -0.01, 0, 0, 0.98, 1.0, 0.6, "color"), _box("roof", 0, 0, 0.6, 1.0, 0.7, 0.25, "accent"),
     _box("roof", 0, 0, 0.85, 1.0, 0.35, 0.15, "accent"), _box("door", 0.49, 0, 0, 0.02, 0.35, 0.45, "white")],
    {"color": ("red", "maroon", "brown", "gray", "white"), "accent": ("gray", "black", "green", "red", "silver"),
     "material": ("wood", "corrugated metal", "timber"), "condition": CONDITION},
    "{condition} {color} {material} barn with a {accent} stepped roof and large white doors", "big shed",
    ("large doors at the gable end", "stepped roof", "farm setting"),
    ("field", "grass", "dirt", "gravel", "farm", "hillside_village"),
    ("road", "plaza", "sidewalk", "water", *TOWN_NO), ("greenhouse", "shipping_container", "grain_silo"),
)
_define(
    "greenhouse", "Greenhouse", B, ((8.0, 12.0), (3.5, 5.0), (2.8, 3.5)),
    [_box("base", 0, 0, 0, 1.0, 1.0, 0.12, "accent"), _box("wall", 0, 0, 0.12, 0.98, 0.98, 0.6, "light blue"),
     _box("roof", 0, 0, 0.72, 0.98, 0.6, 0.28, "light blue"), _box("frame", 0.495, 0, 0.12, 0.01, 0.98, 0.6, "color")],
    {"color": ("white", "green", "silver", "black"), "accent": ("gray", "brown", "red"),
     "material": ("aluminium", "wooden", "steel"), "condition": CONDITION},
    "{condition} {material} greenhouse with {color} frames, glass walls and a pitched glass roof on a {accent} base",
    "long glass house", ("glass walls", "pitched glass roof", "plants inside"),
    ("field", "grass", "dirt", "farm", "suburb"), ("road", "plaza", "sidewalk", "water", "downtown", "city_street"),
    ("barn", "bus_stop_shelter", "tent"),
)
_define(
    "carousel", "Carousel", B, ((7.0, 10.0), None, (4.5, 6.0)),
    [_cyl("platform", 0, 0, 0, 1.0, 1.0, 0.12, "accent"), _cyl("column", 0, 0, 0.12, 0.2, 0.2, 0.6, "color"),
     *[_box("figure", x, y, 0.12, 0.12, 0.04, 0.25, "white") for x, y in ((0.35, 0), (-0.35, 0), (0, 0.35), (0, -0.35))],
     _cone("canopy", 0, 0, 0.7, 1.0, 1.0, 0.3, "color")],
    {"color": ("red", "blue", "gold", "white", "pink", "green"), "accent": ("white", "gold", "red", "yellow"),
     "material": ("painted wood", "fibreglass", "metal"), "condition": CONDITION},
    "{condition} {color} {material} carousel with a striped conical canopy, a {accent} platform and horse figures",
    "round canopy on a platform", ("round platform", "conical canopy", "horse figures"),
    ("plaza", "grass", "park", "old_town", "downtown"), ("road", "field", "farm", "water", "sidewalk"),
    ("gazebo", "fountain", "tent"),
)
_define(
    "truck", "Truck", B, ((8.5, 9.5), (2.45, 2.55), (3.4, 3.9)),
    [_box("cab", 0.4, 0, 0.1, 0.2, 1.0, 0.7, "color"), _box("cargo_box", -0.11, 0, 0.12, 0.78, 1.0, 0.88, "accent"),
     *_TRUCK_WHEELS],
    {"color": ("white", "red", "blue", "green", "yellow", "black"), "accent": ("white", "silver", "gray", "blue"),
     "material": ("steel", "aluminium"), "condition": CONDITION},
    "{condition} {color} box truck with a {accent} {material} cargo box", "long boxy vehicle",
    ("separate cab", "tall cargo box", "six wheels"),
    ("road", "gravel", "building", "city_street", "downtown", "suburb"), ("grass", "plaza", "park", "water", "field"),
    ("bus", "food_truck", "shipping_container", "fire_truck", "van"),
)
_define(
    "fire_truck", "FireTruck", B, ((8.5, 10.0), (2.45, 2.55), (3.0, 3.4)),
    [_box("body", -0.05, 0, 0.12, 0.9, 1.0, 0.6, "color"), _box("cab", 0.42, 0, 0.12, 0.16, 1.0, 0.8, "color"),
     _box("ladder", -0.1, 0, 0.72, 0.8, 0.3, 0.08, "silver"), _box("light_bar", 0.42, 0, 0.92, 0.08, 0.6, 0.06, "accent"),
     *_TRUCK_WHEELS],
    {"color": ("red", "yellow", "white", "lime"), "accent": ("blue", "red", "orange"), "material": ("steel",),
     "condition": CONDITION},
    "{condition} {color} fire truck with a silver ladder on top and a {accent} light bar", "long vehicle with ladder",
    ("ladder on the roof", "light bar", "six wheels"),
    ("road", "building", *STREET, "winter_town"), ("grass", "plaza", "park", "field", "water", "farm"),
    ("truck", "bus", "food_truck"),
)
_define(
    "bleachers", "Bleachers", B, ((8.0, 12.0), (3.0, 4.5), (2.5, 3.5)),
    [_box("tier", 0, -0.33, 0, 1.0, 0.34, 0.23, "color"), _box("tier", 0, 0, 0, 1.0, 0.33, 0.47, "color"),
     _box("tier", 0, 0.33, 0, 1.0, 0.33, 0.7, "color"), _box("rail", 0, 0.48, 0.7, 1.0, 0.04, 0.3, "accent")],
    {"color": ("silver", "blue", "green", "red", "gray"), "accent": ("black", "silver", "yellow"),
     "material": ("aluminium", "wood", "concrete"), "condition": CONDITION},
    "{condition} {color} {material} bleachers with three stepped seating tiers and a {accent} back rail",
    "stepped stand", ("stepped seating tiers", "back rail", "long and low"),
    ("grass", "field", "park", "suburb", "city_street"), ("road", "water", "downtown", "farm", "sidewalk"),
    ("picnic_table", "bench", "bus_stop_shelter"),
)
# fmt: on


def context_vocabulary() -> frozenset[str]:
    """Words a supportive / suppressive context (and an observer's scene category) may use."""
    return frozenset((*SURFACE_NAMES, *SCENE_KINDS, "building", "tree", *CATEGORIES))


def draw_instance(key: str, rng: np.random.Generator) -> Instance:
    """Draw the dimensions and appearance attributes of one instance of ``key``."""
    design = DESIGNS[key]
    length = float(rng.uniform(*design.length_m))
    width = length if design.width_m is None else float(rng.uniform(*design.width_m))
    height = float(rng.uniform(*design.height_m))
    attributes = {
        name: str(options[int(rng.integers(len(options)))]) for name, options in design.attributes.items()
    }
    return Instance(key, length, width, height, attributes)


def build_object(
    instance: Instance,
    object_id: int,
    north_m: float,
    east_m: float,
    base_up_m: float,
    yaw_deg: float,
    color_offset: tuple[int, int, int] = (0, 0, 0),
) -> SceneObject:
    """Place an instance: its parts as primitives around (north, east), base at ``base_up_m``, heading ``yaw_deg``."""
    design = DESIGNS[instance.key]
    parts = CATEGORIES[instance.key].parts
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    length, width, height = instance.length_m, instance.width_m, instance.height_m
    primitives = []
    for shape in design.shapes:
        x, y = shape.cx * length, shape.cy * width
        if shape.kind is PrimitiveKind.BOX:
            size_x, size_y = shape.sx * length, shape.sy * width
        else:
            size_x = size_y = min(shape.sx * length, shape.sy * width)
        word = instance.attributes.get(shape.color, shape.color)
        rgb = tuple(int(np.clip(v + o, 0, 255)) for v, o in zip(COLOR_RGB[word], color_offset, strict=True))
        primitives.append(
            Primitive(
                kind=shape.kind,
                north_m=float(north_m + c * x - s * y),
                east_m=float(east_m + s * x + c * y),
                base_up_m=float(base_up_m + shape.z0 * height),
                size_x_m=float(size_x),
                size_y_m=float(size_y),
                height_m=float(shape.h * height),
                yaw_deg=float(yaw_deg),
                color_rgb=(rgb[0], rgb[1], rgb[2]),
                part=shape.part,
                part_index=parts.index(shape.part),
            )
        )
    return SceneObject(
        object_id, instance.key, ObjectKind.CATALOGUE, tuple(primitives), dict(instance.attributes)
    )


def describe(obj: SceneObject) -> str:
    """UAV-ON style description of a catalogue object from its attributes (colour and category named)."""
    text = DESIGNS[obj.category].template.format_map(obj.attributes)
    return re.sub(r"\s+", " ", text).strip()


def footprint_dims_m(obj: SceneObject) -> tuple[float, float]:
    """(length, width) of the object's horizontal extent in its own frame (the first part's yaw), longer first."""
    yaw = math.radians(obj.primitives[0].yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    xs: list[float] = []
    ys: list[float] = []
    for p in obj.primitives:
        x, y = c * p.north_m + s * p.east_m, -s * p.north_m + c * p.east_m
        if p.kind is PrimitiveKind.BOX:
            rel = math.radians(p.yaw_deg) - yaw
            rc, rs = abs(math.cos(rel)), abs(math.sin(rel))
            half_x = 0.5 * (rc * p.size_x_m + rs * p.size_y_m)
            half_y = 0.5 * (rs * p.size_x_m + rc * p.size_y_m)
        else:
            half_x = half_y = 0.5 * p.size_x_m
        xs += [x - half_x, x + half_x]
        ys += [y - half_y, y + half_y]
    a, b = max(xs) - min(xs), max(ys) - min(ys)
    return (a, b) if a >= b else (b, a)


def footprint_m2(obj: SceneObject) -> float:
    """Horizontal footprint area (length * width of the extent), the UAV-ON size measure."""
    a, b = footprint_dims_m(obj)
    return a * b
