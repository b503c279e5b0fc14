"""Constraints on a tuned loop: stability margins and torque, checked per candidate.

A constraint is ``QUANTITY[.AXIS] >= BOUND`` or ``<=`` (``gain_margin_db>=6``,
``phase_margin_deg.elevation>=45``, ``peak_sensitivity_db<=6``,
``torque_rms_nm<=0.1``); without an axis it holds on every axis.

* Margins (:data:`MARGIN_QUANTITIES`) come from the linear model
  (:func:`gimbal_sim.analysis.linear.open_loop` of the loop's plant and filter with the
  candidate's PI gains, margins by :func:`gimbal_sim.analysis.frf.loop_margins`): cheap,
  no simulation. A margin with no crossing in the band (an infinite gain
  margin) satisfies a lower bound and fails an upper one.
* Torque (:data:`TORQUE_QUANTITIES`) comes from the candidate's own episodes:
  the RMS and the peak |torque command| over its seeds (the worst seed).

An infeasible candidate is penalized, not dropped: the method sees
cost + P·(1 + Σ vᵢ), vᵢ each constraint's violation divided by max(|bound|, 1)
and P = :data:`PENALTY_FACTOR` × max(|cost before tuning|, 1), so every
infeasible candidate ranks behind the untuned one unless it is nearly
feasible; the journal keeps its raw cost, its margins and its violations.
After the search the best candidate's margins are measured on the simulated
loop (:func:`gimbal_sim.analysis.frf.measure_frf`, the broken-loop method) and written
beside the linear ones.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gimbal_sim.analysis import linear
from gimbal_sim.analysis.frf import MARGINS, loop_margins, require_control
from gimbal_sim.signals import AXES
from gimbal_sim.validation import SpecError

MARGIN_QUANTITIES = MARGINS
TORQUE_QUANTITIES = ("torque_rms_nm", "torque_peak_nm")
QUANTITIES = MARGIN_QUANTITIES + TORQUE_QUANTITIES

PENALTY_FACTOR = 10.0

MARGIN_POINTS = 400
"""Log-spaced frequencies of the linear open loop per candidate (python-control
interpolates between them; 2.1 % apart from 0.1 Hz to Nyquist)."""

_FORM = re.compile(r"^\s*([a-z_]+)(?:\.([a-z]+))?\s*(>=|<=)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Constraint:
    """``quantity`` (on ``axis``, or every axis when None) ``operator`` ``bound``."""

    quantity: str
    operator: str
    bound: float
    axis: str | None = None

    @classmethod
    def parse(cls, text: str) -> Constraint:
        """``"gain_margin_db>=6"`` → a Constraint; a clear error naming what is wrong."""
        match = _FORM.match(str(text))
        if match is None:
            raise SpecError(
                f"--constraint {text!r}; allowed: QUANTITY[.AXIS]>=BOUND or <=BOUND, "
                f"QUANTITY one of {', '.join(QUANTITIES)}"
            )
        quantity, axis, operator, bound = match.groups()
        if quantity not in QUANTITIES:
            raise SpecError(
                f"--constraint {text!r}: unknown quantity {quantity!r}; allowed: "
                f"{', '.join(QUANTITIES)}"
            )
        if axis is not None and axis not in AXES:
            raise SpecError(
                f"--constraint {text!r}: unknown axis {axis!r}; allowed: {', '.join(AXES)}"
            )
        try:
            value = float(bound)
        except ValueError:
            value = float("nan")
        if not np.isfinite(value):
            raise SpecError(f"--constraint {text!r}: bound {bound!r} is not a finite number")
        return cls(quantity, operator, value, axis)

    def __str__(self) -> str:
        where = f".{self.axis}" if self.axis else ""
        return f"{self.quantity}{where}{self.operator}{self.bound:g}"

    def violation(self, value: float | None) -> float:
        """How far ``value`` is on the wrong side (≥ 0), relative to max(|bound|, 1);
        None (no crossing in the band: an unbounded value) meets only a lower bound."""
        if value is None:
            return 0.0 if self.operator == ">=" else 1.0
        gap = self.bound - value if self.operator == ">=" else value - self.bound
        return max(gap, 0.0) / max(abs(self.bound), 1.0)


class ConstraintSet:
    """The constraints of a tuning run, with what evaluating them needs.

    Parameters
    ----------
    constraints : sequence of Constraint or str
    loop : ClosedLoop
        A built loop of the scenario (its plant and filter give the linear model).
    controller_table : callable
        values (name → float) → the controller's TOML table (``tuned_table``).
    """

    def __init__(self, constraints: Sequence[Constraint | str], loop: Any, controller_table):
        self.items = [c if isinstance(c, Constraint) else Constraint.parse(c) for c in constraints]
        self.table = controller_table
        self.needs_torque = any(c.quantity in TORQUE_QUANTITIES for c in self.items)
        self.axes = [a for a in AXES if any(c.axis in (None, a) for c in self.items)]
        self.frequency = np.geomspace(0.1, 0.98 * 0.5 / loop.dt, MARGIN_POINTS)
        self.models, self.rows = {}, {}
        if any(c.quantity in MARGIN_QUANTITIES for c in self.items):
            require_control()  # before any work
            loop.filter.reset(1, loop.dt)  # a filter's coefficients exist from its reset
            for axis in self.axes:
                i = AXES.index(axis)
                self.models[axis] = linear.AxisModel.of_plant(loop.plant, axis, dt=loop.dt)
                try:
                    self.rows[axis] = linear.filter_row(loop.filter, i, self.frequency, loop.dt)
                except TypeError:
                    raise SpecError(
                        f"margin constraints need a linear model of the filter "
                        f"{type(loop.filter).__name__}; allowed: passthrough, lowpass, flp, "
                        "kalman"
                    ) from None

    def margins(self, values: Mapping[str, float]) -> dict[str, dict[str, float | None]]:
        """The linear model's margins per axis for candidate ``values``."""
        table = self.table(values)
        if table.get("type") != "pi" or any(table.get("kd", [0.0, 0.0])):
            raise SpecError(
                f"margin constraints need a PI rate controller; the tuned table is {table}"
            )
        out = {}
        for axis, model in self.models.items():
            i = AXES.index(axis)
            loop = linear.open_loop(
                model, table["kp"][i], table["ki"][i], self.rows[axis], self.frequency
            )
            out[axis] = loop_margins(self.frequency, loop)
        return out

    def assess(
        self, values: Mapping[str, float], torque: Mapping[str, np.ndarray] | None = None
    ) -> dict[str, Any]:
        """Margins, torque, each constraint's value and violation, and feasibility."""
        margins = self.margins(values) if self.models else {}
        checks = []
        for c in self.items:
            for axis in [c.axis] if c.axis else AXES:
                if c.quantity in TORQUE_QUANTITIES:
                    value = None if torque is None else float(torque[c.quantity][AXES.index(axis)])
                elif axis in margins:
                    value = margins[axis][c.quantity]
                else:
                    continue
                checks.append(
                    {"constraint": str(c), "axis": axis, "value": value,
                     "violation": c.violation(value)}
                )  # fmt: skip
        total = float(sum(ch["violation"] for ch in checks))
        return {"margins": margins, "checks": checks, "violation": total, "feasible": total == 0}
