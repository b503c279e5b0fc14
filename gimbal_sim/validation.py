"""Checks shared by every spec: each failure names the key, the value and what is allowed.

Specs call these in ``__post_init__`` so that bad input fails when the spec is
built, before any simulation starts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")


class SpecError(ValueError):
    """A configuration value is missing, malformed or out of its allowed range."""


def as_numbers(key: str, value: Any) -> np.ndarray:
    """``value`` (a number or a nested list of numbers) as a float array.

    The one numeric coercion behind every ``require_*`` check: booleans,
    strings and anything else that is not a real number are refused with a
    :class:`SpecError` naming ``key``, where ``np.asarray(value, dtype=float)``
    would quietly read ``True`` as 1 and ``"20"`` as 20.
    """
    if _holds_non_number(value):
        raise SpecError(f"{key} = {value!r} is not a number; a finite real number is required")
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError):  # a ragged nesting
        raise SpecError(
            f"{key} = {value!r} is not a number or a regular array of numbers"
        ) from None
    if arr.size == 0:
        raise SpecError(f"{key} = {value!r} is empty; a finite real number is required")
    if arr.dtype.kind in "iuf":
        return arr.astype(float)
    if arr.dtype.kind == "O":
        flat = [as_float(key, v) for v in arr.reshape(-1)]
        return np.array(flat, dtype=float).reshape(arr.shape)
    raise SpecError(f"{key} = {value!r} is not a number; a finite real number is required")


def _holds_non_number(value: Any) -> bool:
    """True if ``value`` is, or a nested list holds, a bool or a string.

    Checked element by element because numpy would fold ``[1, True]`` into an
    int array, hiding the boolean.
    """
    if isinstance(value, list | tuple):
        return any(_holds_non_number(v) for v in value)
    return isinstance(value, bool | np.bool_ | str | bytes)


def require_finite(key: str, value: Any) -> None:
    """Raise unless every element of ``value`` is a finite real number."""
    arr = as_numbers(key, value)
    if not np.all(np.isfinite(arr)):
        raise SpecError(f"{key} = {value!r} is not finite; a finite real number is required")


def require_nonnegative(key: str, value: Any) -> None:
    """Raise unless every element of ``value`` is finite and ≥ 0."""
    require_finite(key, value)
    if np.any(as_numbers(key, value) < 0):
        raise SpecError(f"{key} = {value!r} is negative; allowed: ≥ 0")


def require_positive(key: str, value: Any) -> None:
    """Raise unless every element of ``value`` is finite and > 0."""
    require_finite(key, value)
    if np.any(as_numbers(key, value) <= 0):
        raise SpecError(f"{key} = {value!r} is not positive; allowed: > 0")


def require_range(
    key: str, value: Any, low: float, high: float, *, low_open: bool = False
) -> None:
    """Raise unless ``low ≤ value ≤ high`` (``low < value`` with ``low_open``)."""
    require_finite(key, value)
    arr = as_numbers(key, value)
    too_low = np.any(arr <= low) if low_open else np.any(arr < low)
    if too_low or np.any(arr > high):
        bracket = "(" if low_open else "["
        raise SpecError(f"{key} = {value!r} is outside the allowed range {bracket}{low}, {high}]")


def require_int(key: str, value: Any, low: int, high: int) -> int:
    """``value`` as an int, or a :class:`SpecError` unless it is a whole number in [low, high].

    Floats (``2.0``), booleans and strings are refused: a count is typed as
    an integer. The upper bound is what keeps a typo such as ``tones = 10**12``
    from reaching an allocation.
    """
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise SpecError(
            f"{key} = {value!r} is not a whole number; allowed: an integer in [{low}, {high}]"
        )
    if not low <= value <= high:
        raise SpecError(f"{key} = {value!r} is outside the allowed range [{low}, {high}]")
    return int(value)


def require_bool(key: str, value: Any) -> None:
    """Raise unless ``value`` is True or False (not 0, 1 or a string)."""
    if not isinstance(value, bool):
        raise SpecError(f"{key} = {value!r} is not a boolean; allowed: true, false")


def require_table(mapping: Mapping[str, Any], key: str, prefix: str = "") -> Mapping[str, Any]:
    """``mapping[key]``, an empty table when absent; raise unless it is a table.

    ``prefix`` (e.g. ``"[plant] "``) says where ``mapping`` was read.
    """
    value = mapping.get(key, {})
    if not isinstance(value, Mapping):
        raise SpecError(f"{prefix}{key} = {value!r} is not a table ([{key}])")
    return value


def require_choice(key: str, value: Any, choices: Iterable[Any]) -> None:
    """Raise unless ``value`` is one of ``choices``."""
    options = list(choices)
    if value not in options:
        raise SpecError(
            f"{key} = {value!r} is not recognised; allowed: {', '.join(map(repr, options))}"
        )


def require_shape(key: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``value`` as a float array, raising unless it has ``shape`` (None = any size)."""
    arr = as_numbers(key, value)
    if arr.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
    ):
        wanted = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise SpecError(f"{key} has shape {arr.shape}; expected {wanted}")
    return arr


def require_finite_array(key: str, value: np.ndarray) -> None:
    """Raise, naming the first offending index, if ``value`` holds NaN or ±inf."""
    bad = ~np.isfinite(value)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise SpecError(
            f"{key} holds a non-finite value {value[index]!r} at index {index}; "
            "finite values are required"
        )


def spec_from_mapping(cls: type[T], mapping: Mapping[str, Any], context: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``mapping``, refusing unknown keys.

    ``context`` (for example a file name and table) is put in front of the
    message so that the user can find the offending line.
    """
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(mapping) - names)
    where = f"{context}: " if context else ""
    if unknown:
        raise SpecError(
            f"{where}unknown key(s) {', '.join(unknown)} for {cls.__name__}; "
            f"allowed: {', '.join(sorted(names))}"
        )
    missing = [
        f.name
        for f in dataclasses.fields(cls)  # type: ignore[arg-type]
        if f.init
        and f.name not in mapping
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise SpecError(f"{where}missing key(s) {', '.join(missing)} for {cls.__name__}")
    try:
        return cls(**mapping)
    except SpecError as err:
        raise SpecError(f"{where}{err}") from None
    except TypeError as err:
        raise SpecError(f"{where}{cls.__name__}: {err}") from None


def as_float(key: str, value: Any) -> float:
    """``value`` as a float; a :class:`SpecError` naming ``key`` unless it is a finite real number.

    Booleans and strings are refused: ``True`` is not a duration and ``"0.2"``
    is text, however numeric it looks.
    """
    if isinstance(value, bool | str | bytes) or not isinstance(value, int | float | np.number):
        raise SpecError(f"{key} = {value!r} is not a number; a finite real number is required")
    out = float(value)
    if not math.isfinite(out):
        raise SpecError(f"{key} = {value!r} is not finite; a finite real number is required")
    return out


def as_positive_float(key: str, value: Any) -> float:
    """``value`` as a float > 0 (:func:`as_float`, then :func:`require_positive`)."""
    out = as_float(key, value)
    require_positive(key, out)
    return out


def per_axis(key: str, value: Any, *, minimum: float | None = None) -> tuple[float, float]:
    """A per-axis value (azimuth, elevation) from a number or a pair of numbers.

    With ``minimum``, each entry must be ≥ it. The one parser of "scalar or
    pair" that every spec uses.
    """

    def is_list(v: Any) -> bool:
        return isinstance(v, Sequence | np.ndarray) and not isinstance(v, str | bytes)

    if is_list(value) and not (isinstance(value, np.ndarray) and value.ndim == 0):
        items = list(value)
        if len(items) != 2 or any(is_list(v) for v in items):
            raise SpecError(
                f"{key} = {value!r} has {len(items)} entries; allowed: a number or a pair "
                "(azimuth, elevation)"
            )
    else:
        items = [value, value]
    pair = (as_float(key, items[0]), as_float(key, items[1]))
    if minimum is not None and min(pair) < minimum:
        raise SpecError(f"{key} = {value!r} is below {minimum:g}; allowed: ≥ {minimum:g}")
    return pair


def require_batch(batch: Any) -> int:
    """``batch`` as an int, or a :class:`SpecError` unless it is a whole number ≥ 1."""
    if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
        raise SpecError(f"batch = {batch!r}; a whole number ≥ 1 is required")
    return int(batch)


def per_gimbal(key: str, value: Any, batch: int) -> np.ndarray:
    """``value``, a number for every gimbal or one per gimbal, as a float array (batch,).

    Anything else (a list of another length, a nested list, text) is refused
    with a :class:`SpecError` naming ``key`` and the length expected, where
    ``np.broadcast_to`` would raise NumPy's broadcast error.
    """
    arr = as_numbers(key, value)
    if arr.ndim == 0:
        return np.full(batch, float(arr))
    if arr.shape != (batch,):
        raise SpecError(
            f"{key} has shape {arr.shape}; allowed: a number, or one per gimbal "
            f"({batch} value{'s' if batch != 1 else ''})"
        )
    return arr


def require_reset_indices(indices: Any, batch: int) -> np.ndarray | None:
    """Validate the ``indices`` argument of a stage's ``reset``; every stage uses this one.

    Returns ``None`` (reset everything) or a 1-D int array of distinct batch
    indices in ``[0, batch)``. Booleans, floats and duplicates are refused.
    """
    if indices is None:
        return None
    arr = np.asarray(indices)
    if arr.ndim != 1 or not (arr.size == 0 or np.issubdtype(arr.dtype, np.integer)):
        raise SpecError(f"indices = {indices!r}; a 1-D array of batch indices (int) is required")
    if np.any((arr < 0) | (arr >= batch)) or np.unique(arr).size != arr.size:
        problem = "repeats an index" if np.unique(arr).size != arr.size else "is outside the batch"
        raise SpecError(
            f"indices = {arr.tolist()} {problem}; distinct batch indices in [0, {batch - 1}] "
            "are required"
        )
    return arr.astype(np.intp)
