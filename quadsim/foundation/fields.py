"""Building blocks shared by the scenario schema: strict models, vector/channel types, units.

Units
-----
Every numeric field declares its unit once, in brackets in its description
(``Field(description="plant mass [kg], > 0")``; ``[-]`` for a dimensionless one), or, where a
description cannot say it that way, as ``json_schema_extra={"unit": "..."}``. :func:`field_unit`
is the one reader of that declaration: the scenario reference, figure axes and report columns
all take a parameter's unit from it (plugins' fields included).
"""

from __future__ import annotations

import operator
import re
import weakref
from collections.abc import Iterator
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field
from pydantic.fields import FieldInfo

#: Longest scenario, sweep or controller name [characters]. Names become folder and file names
#: (``<name>-<10-character hash>``, and a temporary ``.<name>-<hash>.<random>.partial`` while a
#: result folder is written), which most file systems cap at 255 bytes: 100 leaves room for
#: the suffixes and for any name a table or a plot legend can show.
MAX_NAME_LENGTH = 100


_BRACKETS = re.compile(r"\[([^\[\]]+)\]")
_INTERVAL = re.compile(r"\s*[^\s,]+\s*,\s*[^\s,]+\s*")


def field_unit(field: FieldInfo) -> str | None:
    """The unit a schema field declares, or None if it declares none.

    ``json_schema_extra={"unit": ...}`` if given, else the first bracketed group of the
    description that is not an interval (two bare items and a comma, such as ``[-pi, pi]`` or
    ``[m_min, m_max]``): ``"gain [1/s^2], in [1, 10]"`` gives ``"1/s^2"``, and
    ``"[m/s^2 for z, rad/s^2 for angles]"`` is a unit.
    """
    extra = field.json_schema_extra
    unit = extra.get("unit") if isinstance(extra, dict) else None
    if isinstance(unit, str):
        return unit
    for group in _BRACKETS.findall(field.description or ""):
        if not _INTERVAL.fullmatch(group):
            return group.strip()
    return None


class FieldValueError(ValueError):
    """A cross-field check that fails because of one field: ``field`` is its location relative
    to the model that raised it (e.g. ``("controllers", 1, "name")``), so that the error
    message names that field instead of the model as a whole."""

    def __init__(self, field: tuple[str | int, ...], message: str):
        super().__init__(message)
        self.field = tuple(field)


#: Field assignments made so far on every :class:`CountedModel` (one counter for all).
_assignments = [0]


class CountedModel(BaseModel):
    """A model whose field assignments are counted, all instances on one counter, so that a
    value derived from a tree of such models (a scenario's fingerprint) can tell cheaply that
    it is still current (:class:`TreeSnapshot`)."""

    def __setattr__(self, name: str, value: Any) -> None:
        super().__setattr__(name, value)
        if not name.startswith("_"):  # private attributes are no part of the content
            _assignments[0] += 1


class TreeSnapshot:
    """What a tree of :class:`CountedModel` holds, to tell later whether it changed.

    A field assigned anywhere moves the assignment counter; a list or dict edited in place
    changes the elements of that container, which the snapshot holds (by reference, so that
    none of them can be freed and another object take its place) and compares with the
    container's elements now (identical objects compare equal at once). Checking costs a pass
    over the tree's few lists and dicts, not a serialisation of the tree.
    """

    __slots__ = ("_count", "_owner", "_held", "_empty")

    def __init__(self, root: CountedModel, containers: list) -> None:
        self._count = _assignments[0]
        self._owner = weakref.ref(root)
        held = [(c, _contents(c)) for c in containers]
        self._held = tuple((c, h) for c, h in held if h)
        #: the containers that were empty: unchanged while they still are
        self._empty = tuple(c for c, h in held if not h)

    @classmethod
    def take(cls, root: CountedModel) -> TreeSnapshot | None:
        """A snapshot of ``root``'s tree; None if it holds a model that is not counted or a
        mutable container other than a list or dict."""
        containers: list = []
        pending: list = [root]
        while pending:
            value = pending.pop()
            kind = type(value)
            if kind in _LEAVES:
                continue
            if isinstance(value, BaseModel):
                if not isinstance(value, CountedModel):
                    return None
                pending.extend(value.__dict__.values())
            elif kind is list:
                containers.append(value)
                pending.extend(value)
            elif kind is dict:
                containers.append(value)
                pending.extend(value.values())
            elif kind is tuple:
                pending.extend(value)
            elif isinstance(value, list | dict | set | bytearray):
                return None  # a subclass of a container, or a set: not followed
        return cls(root, containers)

    def current(self, root: CountedModel) -> bool:
        """Whether ``root`` is the model snapshotted and nothing in its tree changed since."""
        if self._count != _assignments[0] or self._owner() is not root or any(self._empty):
            return False
        for container, held in self._held:
            if _contents(container) != held:
                return False
        return True


#: Types a tree's leaves have: immutable, nothing to follow.
_LEAVES = frozenset({float, int, str, bool, type(None)})


def _contents(container: list | dict) -> tuple:
    """A container's elements (a dict's keys, then its values), in order."""
    if type(container) is dict:
        return (*container.keys(), *container.values())
    return tuple(container)


class StrictModel(CountedModel):
    """Base of every schema model: unknown keys, NaN and infinity are errors."""

    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, populate_by_name=True, validate_default=True
    )


def _broadcast3(value: Any) -> Any:
    # A scalar means "the same on every axis": drag coefficients are often quoted that way.
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (value, value, value)
    return value


Vector3 = tuple[float, float, float]

#: Largest coordinate of a position, a reference or an altitude [m]. Quadrotor experiments span
#: metres to kilometres; beyond 10 km the squared tracking errors and their integrals over the
#: longest run (1e8 samples) would leave the range of doubles for no physical reason.
MAX_COORDINATE = 1e4
#: Largest speed of the vehicle or its reference [m/s]: below the speed of sound, as for wind.
MAX_SPEED = 300.0
#: Largest body rate [rad/s]: about 16 revolutions per second, beyond any rate gyro's range.
MAX_RATE = 100.0
Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE)]
Speed = Annotated[float, Field(ge=-MAX_SPEED, le=MAX_SPEED)]
Rate = Annotated[float, Field(ge=-MAX_RATE, le=MAX_RATE)]
Position2 = tuple[Coordinate, Coordinate]
Position3 = tuple[Coordinate, Coordinate, Coordinate]
Velocity3 = tuple[Speed, Speed, Speed]
Rates3 = tuple[Rate, Rate, Rate]
#: 3-vectors of non-negative or positive numbers; a scalar means the same value on all three
#: axes. A field's default may be one number (validated, so broadcast, like a value given);
#: type checkers see the tuple only, hence the ``type: ignore[assignment]`` of such defaults.
NonNegative3 = Annotated[
    tuple[
        Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]
    ],
    BeforeValidator(_broadcast3),
]
Positive3 = Annotated[
    tuple[
        Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]
    ],
    BeforeValidator(_broadcast3),
]

CHANNELS: tuple[str, ...] = ("z", "roll", "pitch", "yaw")
_CHANNEL_VALUES = operator.attrgetter(*CHANNELS)


def _broadcast_channels(value: Any) -> Any:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return {c: value for c in CHANNELS}
    return value


class _Channels(StrictModel):
    """Values for the four controlled channels: altitude z and the roll, pitch, yaw angles."""

    def as_tuple(self) -> tuple[float, float, float, float]:
        return _CHANNEL_VALUES(self)


def channel_tuples(values: list[Any]) -> Iterator[tuple[float, ...]]:
    """``v.as_tuple()`` of each of ``values``, without a Python call per value when they are
    all per-channel models of this module (thousands of lanes' gains)."""
    if all(issubclass(kind, _Channels) for kind in set(map(type, values))):
        return map(_CHANNEL_VALUES, values)
    return map(operator.methodcaller("as_tuple"), values)


#: Largest per-channel gain [SI units of the gain]. A gain of 1e6 already commands the
#: largest thrust of any quadrotor for an error of micrometres; far larger ones overflow
#: squared inputs (effort metrics) to infinity before the state leaves the envelope.
MAX_GAIN = 1e6


class NonNegativeChannels(_Channels):
    z: float = Field(ge=0, le=MAX_GAIN, description="altitude channel, in [0, 1e6]")
    roll: float = Field(ge=0, le=MAX_GAIN, description="roll channel, in [0, 1e6]")
    pitch: float = Field(ge=0, le=MAX_GAIN, description="pitch channel, in [0, 1e6]")
    yaw: float = Field(ge=0, le=MAX_GAIN, description="yaw channel, in [0, 1e6]")


class PositiveChannels(_Channels):
    z: float = Field(gt=0, le=MAX_GAIN, description="altitude channel, in (0, 1e6]")
    roll: float = Field(gt=0, le=MAX_GAIN, description="roll channel, in (0, 1e6]")
    pitch: float = Field(gt=0, le=MAX_GAIN, description="pitch channel, in (0, 1e6]")
    yaw: float = Field(gt=0, le=MAX_GAIN, description="yaw channel, in (0, 1e6]")


class OrderChannels(_Channels):
    z: float = Field(ge=0, lt=1, description="altitude channel, 0 <= beta < 1")
    roll: float = Field(ge=0, lt=1, description="roll channel, 0 <= beta < 1")
    pitch: float = Field(ge=0, lt=1, description="pitch channel, 0 <= beta < 1")
    yaw: float = Field(ge=0, lt=1, description="yaw channel, 0 <= beta < 1")


#: A per-channel field: one number for every channel, or a mapping of channels. A field's default
#: may be one number (validated, so broadcast, like a value given); type checkers see the
#: channels' model only, hence the ``type: ignore[assignment]`` of such defaults.
NonNegativePerChannel = Annotated[NonNegativeChannels, BeforeValidator(_broadcast_channels)]
PositivePerChannel = Annotated[PositiveChannels, BeforeValidator(_broadcast_channels)]
OrderPerChannel = Annotated[OrderChannels, BeforeValidator(_broadcast_channels)]
