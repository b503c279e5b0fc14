"""What every tuning method calls: a batch of unit-cube candidates → mean costs.

:class:`Objective` evaluates a batch as one vector-env run, journals every
candidate, counts the budget, keeps the best so far and moves the progress
bar. A candidate already in the journal (a resumed run replaying its past)
is not run again: its journalled costs are returned.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from gimbal_sim.tuning.constraints import PENALTY_FACTOR, ConstraintSet
from gimbal_sim.tuning.evaluate import Evaluator
from gimbal_sim.tuning.journal import Journal
from gimbal_sim.tuning.space import SearchSpace


class BudgetSpent(Exception):
    """A method asked for more evaluations than the budget has left."""


@dataclass
class Objective:
    """Mean cost over the evaluation seeds of each candidate of a batch (unit cube, (C, P)).

    Attributes
    ----------
    evaluator : Evaluator
    space : SearchSpace
    seeds : list of int
    budget : int
        Candidate evaluations allowed (a candidate on all seeds counts one).
    journal : Journal or None
    bar : tqdm or None
        Advanced by one per batch, showing the best cost so far.
    constraints : ConstraintSet or None
        Each candidate's margins and torque are checked; an infeasible one's cost is
        penalized (its entry keeps ``raw_cost``, ``checks`` and ``feasible``).
    """

    evaluator: Evaluator
    space: SearchSpace
    seeds: list[int]
    budget: int
    journal: Journal | None = None
    bar: Any = None
    constraints: ConstraintSet | None = None
    """Penalize infeasible candidates (:mod:`gimbal_sim.tuning.constraints`)."""
    penalty: float | None = None
    """P of the penalty, set from the first (initial) candidate's cost."""
    spent: int = 0
    batches: int = 0
    entries: list[dict[str, Any]] = field(default_factory=list)
    started: float = field(default_factory=time.perf_counter)

    @property
    def remaining(self) -> int:
        return self.budget - self.spent

    def __call__(self, unit: np.ndarray, role: str = "search") -> np.ndarray:
        """Mean costs (C,) of the candidates ``unit`` (C, P); refuses to exceed the budget.

        ``role`` "initial" marks the untuned parameters, which the budget does not count.
        """
        unit = np.clip(np.atleast_2d(np.asarray(unit, dtype=float)), 0.0, 1.0)
        if role == "search":
            if len(unit) > self.remaining:
                raise BudgetSpent
            self.spent += len(unit)
        known = [self.journal.lookup(u) if self.journal else None for u in unit]
        todo = [i for i, k in enumerate(known) if k is None]
        batch = self.batches
        self.batches += 1
        if todo:
            values = self.space.from_unit(unit[todo])
            start = time.perf_counter()
            torque = self.constraints is not None and self.constraints.needs_torque
            if torque:
                costs = self.evaluator(self.space.names, values, self.seeds, measure_torque=True)
            else:
                costs = self.evaluator(self.space.names, values, self.seeds)
            wall = time.perf_counter() - start
            fresh = [
                self._entry(batch, role, unit[i], v, c, wall)
                for i, v, c in zip(todo, values, costs, strict=True)
            ]
            if self.constraints is not None:
                for k, entry in enumerate(fresh):
                    measured = {n: a[k] for n, a in self.evaluator.torque.items()}
                    self._constrain(entry, measured if torque else None)
            if self.journal is not None:
                self.journal.append(fresh)
            for i, entry in zip(todo, fresh, strict=True):
                known[i] = entry
        self.entries.extend(known)
        if self.bar is not None:
            self.bar.update()
            self.bar.set_postfix(best=f"{self.best()['cost']:.4g}")
        return np.array([k["cost"] for k in known])

    def _entry(
        self,
        batch: int,
        role: str,
        unit: np.ndarray,
        values: np.ndarray,
        costs: np.ndarray,
        wall: float,
    ) -> dict[str, Any]:
        return {
            "kind": "candidate",
            "batch": batch,
            "role": role,
            "unit": [float(u) for u in unit],
            "parameters": self.space.as_dict(values),
            "costs": [float(c) for c in costs],
            "cost": float(np.mean(costs)),
            "wall_time_s": wall,
            "elapsed_s": time.perf_counter() - self.started,
        }

    def _constrain(self, entry: dict[str, Any], torque: dict[str, np.ndarray] | None) -> None:
        """Check ``entry``'s candidate and penalize its cost if infeasible (in place)."""
        assessment = self.constraints.assess(entry["parameters"], torque)
        if self.penalty is None:
            self.penalty = PENALTY_FACTOR * max(abs(entry["cost"]), 1.0)
        entry["raw_cost"] = entry["cost"]
        entry.update(assessment)
        if not assessment["feasible"]:
            entry["cost"] = entry["cost"] + self.penalty * (1.0 + assessment["violation"])

    def resumed(self, unit: np.ndarray) -> None:
        """Count a candidate a resumed study already holds (spent), with its journal entry."""
        self.spent += 1
        entry = self.journal.lookup(unit[0]) if self.journal is not None else None
        if entry is not None:
            self.entries.append(entry)

    def best(self) -> dict[str, Any]:
        """The entry of the lowest cost so far (the first of equals)."""
        return min(self.entries, key=lambda e: e["cost"])


def progress_bar(total: int, desc: str, enabled: bool) -> Any:
    """A bar over batches, on stderr, quiet when stderr is not a terminal."""
    return tqdm(total=total, desc=desc, unit="batch", disable=None if enabled else True)
