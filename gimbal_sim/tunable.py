"""Tunable parameters: what a stage offers a tuner, with bounds and scale.

A stage that can be tuned (the shipped controllers) has, besides its protocol
methods,

- ``tunable_parameters() -> dict[str, Tunable]``: each parameter's name, its
  current value, its bounds and whether to search it on a log scale;
- ``set_parameters(values)``: after a reset, give every gimbal of the batch
  values of its own (each an array (B,)), so that a population of candidates
  runs as one batch;
- ``tuned_table(values) -> dict``: the stage's TOML table with the given
  values, for a scenario file that runs the tuned stage.

:func:`gimbal_sim.tuning.tune` needs nothing else from a stage.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gimbal_sim.validation import SpecError, as_float, per_gimbal


@dataclass(frozen=True)
class Tunable:
    """A parameter's current value, bounds and search scale.

    Attributes
    ----------
    value : float
        Its value in the stage as built.
    low, high : float
        Bounds of the search, low < high (> 0 on a log scale).
    log : bool
        Search log10(value) (gains spanning decades) rather than the value.
    unit : str
        SI unit, for tables and plots.
    """

    value: float
    low: float
    high: float
    log: bool = True
    unit: str = ""

    def __post_init__(self) -> None:
        for key in ("value", "low", "high"):
            object.__setattr__(self, key, as_float(key, getattr(self, key)))
        if not self.low < self.high or (self.log and self.low <= 0):
            raise SpecError(
                f"bounds [{self.low}, {self.high}]; allowed: low < high"
                + (", low > 0 on a log scale" if self.log else "")
            )

    def to_unit(self, value: np.ndarray) -> np.ndarray:
        """The search coordinate in [0, 1] of ``value``."""
        lo, hi, v = (np.log10(x) if self.log else x for x in (self.low, self.high, value))
        return (np.asarray(v) - lo) / (hi - lo)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """The value at search coordinate ``u`` in [0, 1]."""
        lo, hi = (math.log10(x) if self.log else x for x in (self.low, self.high))
        v = lo + np.asarray(u, dtype=float) * (hi - lo)
        return 10.0**v if self.log else v


@runtime_checkable
class TunableStage(Protocol):
    """A stage a tuner can search over (see the module docstring)."""

    def tunable_parameters(self) -> dict[str, Tunable]: ...

    def set_parameters(self, values: Mapping[str, np.ndarray]) -> None: ...

    def tuned_table(self, values: Mapping[str, float]) -> dict[str, Any]: ...


def check_values(
    values: Mapping[str, Any], space: Mapping[str, Tunable], batch: int
) -> dict[str, np.ndarray]:
    """``values`` as arrays (batch,), refusing unknown names and values out of bounds."""
    unknown = sorted(set(values) - set(space))
    if unknown:
        raise SpecError(f"unknown parameter(s) {', '.join(unknown)}; tunable: {', '.join(space)}")
    out = {}
    for name, value in values.items():
        arr = per_gimbal(name, value, batch)
        t = space[name]
        if not np.isfinite(arr).all() or (arr < t.low).any() or (arr > t.high).any():
            raise SpecError(
                f"{name} = {arr.tolist()} is outside its bounds [{t.low:g}, {t.high:g}]"
            )
        out[name] = arr
    return out
