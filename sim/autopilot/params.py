"""The parameter store: PX4 names, INT32/REAL32 types, and PX4's bytewise MAVLink encoding."""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator

from pymavlink.dialects.v20 import common as mavlink

from sim.autopilot.config import Px4Params

PARAM_TYPE_INT32 = mavlink.MAV_PARAM_TYPE_INT32
PARAM_TYPE_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def encode_bytewise(value: float | int, param_type: int) -> float:
    """The float a PARAM_VALUE carries: INT32 as its raw bits (PX4's bytewise encoding), REAL32 as is.

    Python floats are doubles: an INT32 whose bits form a signalling NaN (-8388607..-4194305 and
    2139095041..2143289343) comes back quietened. PX4's integer parameters never take such values.
    """
    if param_type == PARAM_TYPE_INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(struct.unpack("<f", struct.pack("<f", float(value)))[0])


def decode_bytewise(wire: float, param_type: int) -> float | int:
    """Inverse of :func:`encode_bytewise`."""
    if param_type == PARAM_TYPE_INT32:
        return int(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)


class ParamStore:
    """Runtime parameter values, in the declaration order of ``Px4Params`` (that order is the index)."""

    def __init__(self, defaults: Px4Params) -> None:
        self._values: dict[str, float | int] = dict(defaults.model_dump())
        self._types = {
            name: PARAM_TYPE_INT32 if field.annotation is int else PARAM_TYPE_REAL32
            for name, field in Px4Params.model_fields.items()
        }
        self._names = list(self._values)
        self._listeners: list[Callable[[str], None]] = []

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __getitem__(self, name: str) -> float | int:
        return self._values[name]

    def get_float(self, name: str) -> float:
        return float(self._values[name])

    def get_int(self, name: str) -> int:
        return int(self._values[name])

    def type_of(self, name: str) -> int:
        return self._types[name]

    def index_of(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def set(self, name: str, value: float | int) -> None:
        """Store a value (ints are truncated for INT32 parameters) and tell the listeners."""
        self._values[name] = int(value) if self._types[name] == PARAM_TYPE_INT32 else float(value)
        for listener in self._listeners:
            listener(name)

    def on_change(self, listener: Callable[[str], None]) -> None:
        self._listeners.append(listener)

    def wire_value(self, name: str) -> float:
        return encode_bytewise(self._values[name], self._types[name])

    def set_from_wire(self, name: str, wire: float) -> None:
        self.set(name, decode_bytewise(wire, self._types[name]))
