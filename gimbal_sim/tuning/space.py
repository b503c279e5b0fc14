"""The search space of a tuning run: which of a controller's parameters, within which bounds.

Optimizers search the unit cube [0, 1]^P; :class:`SearchSpace` maps it to the
parameters' values through each :class:`~gimbal_sim.tunable.Tunable`'s scale
(log10 for gains spanning decades).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gimbal_sim.tunable import Tunable
from gimbal_sim.validation import SpecError

SpaceChoice = Sequence[str] | Mapping[str, Any] | None
"""What a user gives as ``space``: None (all declared parameters), names, or name → bounds.

A bound entry is ``(low, high)``, a mapping with any of ``low``, ``high``,
``log``, or a :class:`~gimbal_sim.tunable.Tunable`; what it leaves out is the
controller's.
"""


@dataclass(frozen=True)
class SearchSpace:
    """Named parameters, in a fixed order, each with its bounds and scale."""

    parameters: dict[str, Tunable]

    @property
    def names(self) -> list[str]:
        return list(self.parameters)

    @property
    def dimension(self) -> int:
        return len(self.parameters)

    def initial_unit(self) -> np.ndarray:
        """The stage's current values in the unit cube (clipped into the bounds)."""
        values = np.array([t.value for t in self.parameters.values()])
        return np.clip(self.to_unit(values[None, :])[0], 0.0, 1.0)

    def to_unit(self, values: np.ndarray) -> np.ndarray:
        """Values (C, P) → unit coordinates (C, P)."""
        values = np.atleast_2d(values)
        return np.stack(
            [t.to_unit(values[:, i]) for i, t in enumerate(self.parameters.values())], axis=1
        )

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """Unit coordinates (C, P) → values (C, P), clipped into the bounds."""
        unit = np.clip(np.atleast_2d(unit), 0.0, 1.0)
        return np.stack(
            [t.from_unit(unit[:, i]) for i, t in enumerate(self.parameters.values())], axis=1
        )

    def as_dict(self, values: np.ndarray) -> dict[str, float]:
        """One candidate's values (P,) by name."""
        return {name: float(v) for name, v in zip(self.names, values, strict=True)}

    def describe(self) -> dict[str, dict[str, Any]]:
        """JSON-ready bounds, for the journal's header."""
        return {
            name: {"value": t.value, "low": t.low, "high": t.high, "log": t.log, "unit": t.unit}
            for name, t in self.parameters.items()
        }


def resolve_space(declared: Mapping[str, Tunable], choice: SpaceChoice = None) -> SearchSpace:
    """The space to search, from a controller's declared parameters and the user's choice.

    Raises
    ------
    SpecError
        A name the controller does not declare, bounds reversed, non-finite or
        not positive on a log scale, or an empty space.
    """
    if not declared:
        raise SpecError("the controller declares no tunable parameters (tunable_parameters())")
    if choice is None:
        return SearchSpace(dict(declared))
    if isinstance(choice, str):
        choice = [choice]
    entries = choice if isinstance(choice, Mapping) else {name: None for name in choice}
    unknown = [name for name in entries if name not in declared]
    if unknown:
        raise SpecError(
            f"search space names unknown parameter(s) {', '.join(map(repr, unknown))}; "
            f"the controller's tunable parameters: {', '.join(declared)}"
        )
    if not entries:
        raise SpecError("the search space is empty; name at least one parameter")
    return SearchSpace({name: _bounded(name, declared[name], v) for name, v in entries.items()})


def _bounded(name: str, tunable: Tunable, entry: Any) -> Tunable:
    """``tunable`` with the user's bounds put in, checked."""
    if entry is None:
        return tunable
    if isinstance(entry, Tunable):
        given = {"low": entry.low, "high": entry.high, "log": entry.log}
    elif isinstance(entry, Mapping):
        bad = sorted(set(entry) - {"low", "high", "log"})
        if bad:
            raise SpecError(
                f"search space {name}: unknown key(s) {', '.join(bad)}; allowed: low, high, log"
            )
        given = dict(entry)
    elif isinstance(entry, Sequence) and len(entry) == 2:
        given = {"low": entry[0], "high": entry[1]}
    else:
        raise SpecError(
            f"search space {name} = {entry!r}; allowed: (low, high) or a table with low, high, log"
        )
    for key in ("low", "high"):
        if key in given:
            try:
                value = float(given[key])
            except (TypeError, ValueError):
                value = math.nan
            if not math.isfinite(value):
                raise SpecError(
                    f"search space {name}: {key} = {given[key]!r} is not a finite number"
                )
            given[key] = value
    try:
        return replace(tunable, **given)
    except SpecError as err:
        raise SpecError(f"search space {name}: {err}") from None
