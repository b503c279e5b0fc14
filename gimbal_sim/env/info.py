"""A step's info: the truth an environment reports beside the observation, laid out
for the outcome kernel (:mod:`gimbal_sim.env.outcome`) and read on request.

:data:`INFO_VALUES` and :data:`INFO_FLAGS` are the one definition of the info's
layout: the real-valued entries side by side in one row per gimbal (their columns
:data:`INFO_SLICES`, their first columns :data:`INFO_OFFSETS`, a constant of the
kernel), the flags in another. :class:`StepInfo` is a step's info over one copy of
those rows; :class:`RowInfo` a single gimbal's, a ``dict`` whose values are made
when first read.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import ItemsView, Iterator, Mapping, ValuesView
from typing import Any

import numpy as np

INFO_VALUES = (
    ("time", 1),
    ("los_rate", 2),
    ("reference", 2),
    ("los_rate_error", 2),
    ("pointing_error", 2),
    ("carrier_position", 6),
    ("carrier_velocity", 6),
    ("motor_torque", 2),
    ("gyro_bias", 3),
)
"""The info's real-valued entries and their widths, in the order of the kernel's info
row (``time`` is one number per gimbal, the others vectors)."""

INFO_FLAGS = ("diverged", "at_stop", "action_clipped")
"""The info's boolean entries, in the order of the kernel's flag row."""

INFO_KEYS = (*(name for name, _ in INFO_VALUES), *INFO_FLAGS, "clipped_steps")
"""The truth an environment reports in ``info`` (never in the observation)."""

SCALAR_INFO_KEYS = frozenset({"time", *INFO_FLAGS, "clipped_steps"})
""":data:`INFO_KEYS` with one number per gimbal (a Python scalar in a single gimbal's info)."""

# built from the table, as ObservationOffsets is, so that the names are written once
InfoOffsets = namedtuple("InfoOffsets", [name for name, _ in INFO_VALUES], module=__name__)
InfoOffsets.__doc__ = "The index of each real-valued info entry's first element, by key."


def _info_slices() -> dict[str, slice | int]:
    slices, start = {}, 0
    for name, width in INFO_VALUES:
        slices[name] = start if name == "time" else slice(start, start + width)
        start += width
    return slices


INFO_SLICES = _info_slices()
"""Key → its column(s) of the info row (an int for the scalar ``time``)."""

INFO_WIDTH = sum(width for _, width in INFO_VALUES)
"""Number of columns of the info row."""

INFO_OFFSETS = InfoOffsets(*(s if isinstance(s, int) else s.start for s in INFO_SLICES.values()))
"""Each real-valued info entry's first column: a constant of the outcome kernel (fewer
arguments to type at each call; an edit here recompiles it, as the kernel cache's stamp
hashes every module, :mod:`gimbal_sim.kernels`)."""


_PENDING = object()
"""A :class:`RowInfo` value not made yet."""

_PENDING_ROW = dict.fromkeys(INFO_KEYS, _PENDING)
"""A :class:`RowInfo`'s storage before it is read: every key, every value pending."""


class StepInfo(Mapping):
    """A step's info (B gimbals): every key of :data:`INFO_KEYS`, each value made when
    it is read, from one copy of the kernel's info arrays taken at the step (so reading
    it later gives the step's values, never a later one's).

    A value is a (B, k) array (``time``, the flags and ``clipped_steps``: (B,)): the
    step's own, shared with nothing the environment changes.
    """

    __slots__ = ("_extra", "_flags", "_keys", "_pending", "_steps", "_values")

    def __init__(
        self,
        values: np.ndarray,
        flags: np.ndarray,
        steps: np.ndarray,
        extra: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        self._values, self._flags, self._steps = values, flags, steps
        self._extra = {} if extra is None else dict(extra)
        self._keys = INFO_KEYS + tuple(self._extra) if self._extra else INFO_KEYS
        self._pending = dict.fromkeys(self._keys, _PENDING) if self._extra else _PENDING_ROW

    def __getitem__(self, key: str) -> np.ndarray:
        where = INFO_SLICES.get(key)
        if where is not None:
            return self._values[:, where]
        if key in INFO_FLAGS:
            return self._flags[:, INFO_FLAGS.index(key)]
        if key == "clipped_steps":
            return self._steps
        return self._extra[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)

    def with_entries(self, extra: Mapping[str, np.ndarray]) -> StepInfo:
        """This info with the entries ``extra`` (key → (B, ...) array) added."""
        return StepInfo(self._values, self._flags, self._steps, {**self._extra, **extra})

    def row(self, i: int) -> RowInfo:
        """Gimbal ``i``'s info as a single environment's, made when first read
        (:class:`RowInfo`): scalars as Python values, vectors as that row of their arrays."""
        return RowInfo(self._pending, self, i)

    def row_values(self, i: int) -> dict[str, Any]:
        """Gimbal ``i``'s info as :meth:`row` makes it, at once."""
        values, flags = self._values[i], self._flags[i].tolist()
        info: dict[str, Any] = {
            key: values.item(where) if key == "time" else values[where]
            for key, where in INFO_SLICES.items()
        }
        info.update(zip(INFO_FLAGS, flags, strict=True))
        info["clipped_steps"] = self._steps.item(i)
        for key, value in self._extra.items():
            info[key] = value[i]
        return info


class RowInfo(dict):
    """A single gimbal's info (:meth:`StepInfo.row`), made when it is first read.

    A ``dict`` (Gymnasium requires one) whose keys are there from the start and whose
    values are made from the step's :class:`StepInfo` at the first read of any value
    (indexing, ``get``, ``items``, ``values``, ``copy``, ``pop``, comparison, ``repr``,
    ``dict(info)``, ``{**info}``, pickling): a step whose info nobody reads pays for
    none of it. Keys set or deleted before that stay as set or deleted. Code that
    reads a dict's storage directly through CPython's C API, bypassing its methods,
    would see placeholders; call ``dict(info)`` first there.
    """

    __slots__ = ("_row", "_source")

    def __init__(self, pending: dict[str, object], source: StepInfo, row: int) -> None:
        # dict's own __init__, not super()'s lookup: a row is made at every step
        dict.__init__(self, pending)
        self._source: StepInfo | None = source
        self._row = row

    def _fill(self) -> None:
        source, self._source = self._source, None
        if source is not None:
            for key, value in source.row_values(self._row).items():
                if dict.get(self, key) is _PENDING:
                    dict.__setitem__(self, key, value)

    def __getitem__(self, key: str) -> Any:
        self._fill()
        return dict.__getitem__(self, key)

    def __iter__(self) -> Iterator[str]:
        # overridden so that dict(info) and {**info} read the values through the
        # methods (CPython copies a dict subclass's storage directly only when its
        # iteration is dict's own)
        return dict.__iter__(self)

    def __eq__(self, other: object) -> bool:
        self._fill()
        if isinstance(other, RowInfo):
            other._fill()
        return dict.__eq__(self, other)

    def __ne__(self, other: object) -> bool:
        return not self == other

    __hash__ = None  # type: ignore[assignment]  # as dict's

    def __repr__(self) -> str:
        self._fill()
        return dict.__repr__(self)

    def __reduce__(self) -> tuple[Any, ...]:
        self._fill()
        return (dict, (dict(self.items()),))

    def __or__(self, other: Any) -> dict[str, Any]:
        self._fill()
        return dict.__or__(self, other)

    def __ror__(self, other: Any) -> dict[str, Any]:
        self._fill()
        return dict.__ror__(self, other)

    def get(self, key: str, default: Any = None) -> Any:
        self._fill()
        return dict.get(self, key, default)

    def items(self) -> ItemsView[str, Any]:
        self._fill()
        return dict.items(self)

    def values(self) -> ValuesView[str, Any]:
        self._fill()
        return dict.values(self)

    def copy(self) -> dict[str, Any]:
        self._fill()
        return dict(dict.items(self))

    def pop(self, key: str, *default: Any) -> Any:
        self._fill()
        return dict.pop(self, key, *default)

    def popitem(self) -> tuple[str, Any]:
        self._fill()
        return dict.popitem(self)

    def setdefault(self, key: str, default: Any = None) -> Any:
        self._fill()
        return dict.setdefault(self, key, default)


__all__ = [
    "INFO_FLAGS",
    "INFO_KEYS",
    "INFO_OFFSETS",
    "INFO_SLICES",
    "INFO_VALUES",
    "INFO_WIDTH",
    "SCALAR_INFO_KEYS",
    "InfoOffsets",
    "RowInfo",
    "StepInfo",
]
