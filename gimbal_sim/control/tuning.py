"""The tuning contract (:mod:`gimbal_sim.tunable`) for per-axis parameters and composed parts.

A controller part's parameter ``p`` has one tunable value per axis, named
``p_azimuth`` and ``p_elevation``; a part inside a composed controller puts
its own prefix in front (``dob_bandwidth_hz_elevation``). These helpers build
those spaces, pick the values of one part back out of a tuner's mapping and
apply them to the part's per-gimbal arrays (B, 2), so that every controller
implements ``tunable_parameters``/``set_parameters``/``tuned_table`` the same way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gimbal_sim.signals import AXES
from gimbal_sim.tunable import Tunable, check_values
from gimbal_sim.validation import SpecError

TUNING_SPAN = 10.0
"""A gain is searched within a factor of this either side of its spec value."""


def axis_space(
    parameter: str,
    values: Sequence[float],
    unit: str,
    *,
    bounds: tuple[float, float] | None = None,
    log: bool = True,
) -> dict[str, Tunable]:
    """``{parameter}_{axis}`` for each axis whose value is > 0 (a zero part is not tuned).

    ``bounds`` (low, high) are the same for both axes; without them a factor
    of :data:`TUNING_SPAN` either side of each axis's value.
    """
    out = {}
    for axis, name in enumerate(AXES):
        value = float(values[axis])
        if value > 0:
            low, high = bounds or (value / TUNING_SPAN, value * TUNING_SPAN)
            out[f"{parameter}_{name}"] = Tunable(value, low, high, log, unit)
    return out


def axis_values(
    parameter: str, values: Mapping[str, np.ndarray], current: np.ndarray, batch: int
) -> np.ndarray:
    """``current`` as (batch, 2), with the axes ``values`` gives (``{parameter}_{axis}``) in."""
    out = np.broadcast_to(current, (batch, 2)).copy()
    for axis, name in enumerate(AXES):
        key = f"{parameter}_{name}"
        if key in values:
            out[:, axis] = values[key]
    return out


def prefixed(mapping: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """``mapping`` with ``{prefix}_`` in front of every name."""
    return {f"{prefix}_{k}": v for k, v in mapping.items()}


def unprefixed(mapping: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """The entries of ``mapping`` named ``{prefix}_...``, without the prefix."""
    head = f"{prefix}_"
    return {k[len(head) :]: v for k, v in mapping.items() if k.startswith(head)}


def spec_table(spec: Any, values: Mapping[str, float] | None = None) -> dict[str, Any]:
    """A spec dataclass as a TOML table (pairs as lists, ``None`` left out), ``values`` put in.

    ``values`` are per-axis tunables (``{field}_{axis}``) of that spec.
    """
    table = {
        k: list(v) if isinstance(v, tuple) else v
        for k, v in dataclasses.asdict(spec).items()
        if v is not None
    }
    for name, value in (values or {}).items():
        field, axis = name.rsplit("_", 1)
        table[field] = list(table[field])
        table[field][AXES.index(axis)] = float(value)
    return table


class TunableWrapper:
    """The tuning contract of a controller wrapped around an ``inner`` one.

    The space is the inner controller's (if it offers one) and the wrapper's
    own parameters under ``prefix``; the table is the inner's with the
    wrapper's own table under ``prefix``. A wrapper provides ``inner``,
    ``prefix``, ``_batch`` and overrides ``_own_space``, ``_set_own`` and
    ``_own_table``.
    """

    inner: Any
    prefix: str
    _batch: int | None

    def _own_space(self) -> dict[str, Tunable]:
        return {}

    def _set_own(self, values: Mapping[str, np.ndarray]) -> None:
        """Apply the wrapper's own values (checked, each (B,))."""

    def _own_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        raise NotImplementedError

    def _inner_space(self) -> dict[str, Tunable]:
        tunable = callable(getattr(self.inner, "tunable_parameters", None))
        return self.inner.tunable_parameters() if tunable else {}

    def tunable_parameters(self) -> dict[str, Tunable]:
        """The inner controller's parameters, then the wrapper's own as ``{prefix}_...``."""
        return self._inner_space() | prefixed(self._own_space(), self.prefix)

    def _split(self, values: Mapping[str, Any], batch: int) -> tuple[dict, dict]:
        check_values(values, self.tunable_parameters(), batch)
        inner_names = self._inner_space()
        inner = {k: v for k, v in values.items() if k in inner_names}
        own = {k: v for k, v in values.items() if k not in inner_names}
        return inner, unprefixed(own, self.prefix)

    def set_parameters(self, values: Mapping[str, np.ndarray]) -> None:
        """Per-gimbal values (each (B,)) of :meth:`tunable_parameters`, after a reset."""
        if self._batch is None:
            raise SpecError("set_parameters before reset: the values are per gimbal")
        inner, own = self._split(values, self._batch)
        if inner:
            self.inner.set_parameters(inner)
        self._set_own(check_values(own, self._own_space(), self._batch))

    def tuned_table(self, values: Mapping[str, float]) -> dict[str, Any]:
        """The inner controller's table with the wrapper's under ``prefix``, ``values`` put in."""
        inner, own = self._split(values, 1)
        return {**self.inner.tuned_table(inner), self.prefix: self._own_table(own)}
