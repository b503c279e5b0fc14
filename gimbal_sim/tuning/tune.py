"""``tune``: search a controller's tunable parameters for the lowest cost on fixed seeds.

A run checks everything first (scenario, space, budget, seeds, method, the
Ray address, the output folder), then evaluates the untuned parameters and
hands an :class:`~gimbal_sim.tuning.objective.Objective` to the method.
With ``out``, every candidate goes to ``history.jsonl`` as its batch
completes, and the result files are written at the end
(:mod:`gimbal_sim.tuning.results`).

Resuming (:func:`resume`) reruns the journalled settings from the start with
the same seeds: each batch the method asks for that the journal already holds
is answered from it instead of being simulated again, so the method goes
through exactly the states of the interrupted run and then on, and ends
where an uninterrupted run ends. (Optuna resumes from its own journal; see
:mod:`gimbal_sim.tuning.optuna_method`.)
"""

from __future__ import annotations

import functools
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.distributed import connect
from gimbal_sim.limits import MAX_SEED
from gimbal_sim.outputs import check_output_dir
from gimbal_sim.scenario.edit import (
    source_mapping,
    tuned_description,
    with_controller,
    with_overrides,
)
from gimbal_sim.scenario.loader import Scenario
from gimbal_sim.signals import AXES
from gimbal_sim.toml_writer import dumps
from gimbal_sim.tuning.constraints import (
    MARGIN_QUANTITIES,
    Constraint,
    ConstraintSet,
)
from gimbal_sim.tuning.evaluate import Evaluator, Target
from gimbal_sim.tuning.journal import Journal
from gimbal_sim.tuning.methods import METHODS, budget_plan, default_population, method_runner
from gimbal_sim.tuning.objective import Objective, progress_bar
from gimbal_sim.tuning.optuna_method import check_sampler
from gimbal_sim.tuning.results import write_results
from gimbal_sim.tuning.space import SearchSpace, SpaceChoice, resolve_space
from gimbal_sim.validation import SpecError, require_choice, require_int

MAX_BUDGET = 1_000_000
MAX_SEEDS = 10_000
MAX_POPULATION = 100_000
MAX_METHOD_SEED = 2**32 - 1
"""Largest seed of the method's draws (CMA-ES and Optuna take a 32-bit seed)."""


@dataclass(frozen=True)
class TuneResult:
    """What a tuning run found.

    Attributes
    ----------
    parameters : dict
        The best candidate's values by name.
    cost : float
        Its cost (minus the mean episode return over the seeds).
    initial_parameters : dict
        The values before tuning.
    initial_cost : float
        Their cost on the same seeds.
    evaluations : int
        Candidates evaluated by the search (the initial one not counted).
    entries : list of dict
        Every evaluation, as journalled (:mod:`gimbal_sim.tuning.journal`).
    table : dict
        The controller's TOML table with the best values.
    folder : Path or None
        Where the results were written.
    """

    parameters: dict[str, float]
    cost: float
    initial_parameters: dict[str, float]
    initial_cost: float
    evaluations: int
    entries: list[dict[str, Any]]
    table: dict[str, Any]
    folder: Path | None
    constraints: dict[str, Any] | None = None
    """With constraints: each one's linear and measured value, and the margins."""

    @property
    def improvement(self) -> float:
        """How many times lower the cost is than before tuning."""
        return self.initial_cost / self.cost


def tune(
    target: Target,
    space: SpaceChoice = None,
    method: str = "cma",
    budget: int = 200,
    seeds: int | Sequence[int] = 2,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
    *,
    population: int | None = None,
    sampler: str = "tpe",
    max_episode_steps: int | None = None,
    ray: str | None = None,
    progress: bool = True,
    constraints: Sequence[str] = (),
    **env_kwargs: Any,
) -> TuneResult:
    """Tune the scenario's controller through its native vector environment.

    Parameters
    ----------
    target : str, path or Scenario
        An environment id (``"gimbal_sim/Sway-v0"``, ``"Sway"``), a scenario
        name or a TOML path.
    space : None, names, or name → bounds
        What to search (see :data:`~gimbal_sim.tuning.space.SpaceChoice`);
        all the controller's tunable parameters by default.
    method : {"cma", "scipy", "optuna"}
        See :mod:`gimbal_sim.tuning.methods`.
    budget : int
        Candidate evaluations (each on every seed), ≥ 1.
    seeds : int or sequence of int
        The evaluation seeds, the same for every candidate: a count n gives
        seeds 0 … n − 1.
    seed : int
        Seeds the method's random draws.
    out : path, optional
        A new or empty folder for ``history.jsonl``, ``best.json``,
        ``tuned.toml`` and ``convergence.png``; nothing is written without it.
    population : int, optional
        Candidates per batch (4 + ⌊3 ln P⌋ by default).
    sampler : {"tpe", "cmaes", "gp"}
        Optuna's sampler (``method="optuna"``).
    max_episode_steps : int, optional
        Episode length (the scenario's by default).
    ray : str, optional
        Evaluate batches as Ray tasks: ``"auto"`` or a cluster address.
    progress : bool
        A bar over batches (on a terminal).
    constraints : sequence of str
        ``"gain_margin_db>=6"``, ... (:mod:`gimbal_sim.tuning.constraints`): checked
        on the linear model per candidate, infeasible ones penalized; the best one's
        margins are then measured on the simulated loop (:mod:`gimbal_sim.analysis.frf`).
    **env_kwargs
        Stage and task overrides for the environment (``controller="pid"``, ...).
    """
    require_choice("method", method, METHODS)
    if method == "optuna":
        check_sampler(sampler)
    budget = require_int("budget", budget, 1, MAX_BUDGET)
    seed = require_int("seed", seed, 0, MAX_METHOD_SEED)
    seed_list = _seed_list(seeds)
    settings = {
        "target": _target_text(target, out is not None),
        "env_kwargs": env_kwargs,
        "space": space,
        "method": method,
        "sampler": sampler,
        "budget": budget,
        "seeds": seed_list,
        "seed": seed,
        "population": population,
        "max_episode_steps": max_episode_steps,
        "constraints": [str(Constraint.parse(c)) for c in constraints],
    }
    folder = None if out is None else check_output_dir(out)
    run = _Run(target, settings, ray)
    if folder is None:
        return run.execute(None, None, progress)
    return run.execute(folder, _new_journal(folder, run.settings), progress)  # space resolved


def _new_journal(folder: Path, settings: dict[str, Any]) -> Journal:
    """The journal of a new run in ``folder`` (created), opening with ``settings``; a
    SpecError, before anything is written, when they are not JSON-like."""
    try:
        text = json.dumps(settings)
    except TypeError as err:
        raise SpecError(f"tune arguments must be JSON-like to be journalled: {err}") from None
    folder.mkdir(parents=True, exist_ok=True)
    return Journal.create(folder, json.loads(text))


def resume(folder: str | os.PathLike[str], ray: str | None = None, progress: bool = True):
    """Continue the tuning run journalled in ``folder`` (see the module docstring)."""
    folder = Path(folder)
    journal = Journal.open(folder)
    run = _Run(journal.settings["target"], journal.settings, ray)
    return run.execute(folder, journal, progress)


class _Run:
    """A tuning run's checked settings and evaluator, ready to execute."""

    def __init__(self, target: Target, settings: dict[str, Any], ray: str | None) -> None:
        if ray is not None:
            connect(ray)  # an unreachable cluster fails now, not after the first batch
        self.evaluator = Evaluator(
            target, settings["max_episode_steps"], ray, **settings["env_kwargs"]
        )
        self.space: SearchSpace = resolve_space(self.evaluator.declared, settings["space"])
        population = settings["population"]
        population = (
            default_population(self.space.dimension)
            if population is None
            else require_int("population", population, 2, MAX_POPULATION)
        )
        if settings["method"] == "cma" and settings["budget"] < population:
            raise SpecError(
                f"budget = {settings['budget']} is less than one CMA-ES generation "
                f"(population = {population})"
            )
        self.settings = {
            **settings,
            "space": {
                n: {k: d[k] for k in ("low", "high", "log")}
                for n, d in self.space.describe().items()
            },
            "population": population,
            "max_episode_steps": self.evaluator.max_episode_steps,
        }
        loop = self.evaluator.env(1).loop
        self.constraints = None
        if settings.get("constraints"):
            self.constraints = ConstraintSet(
                settings["constraints"], loop, loop.controller.tuned_table
            )
            if self.constraints.needs_torque and ray is not None:
                raise SpecError("torque constraints are measured in-process; drop --ray")
        self.runner = method_runner(settings["method"])
        if settings["method"] == "optuna":
            self.runner = functools.partial(self.runner, sampler=settings["sampler"])

    def plan(self) -> str:
        """How the budget splits into batches (:func:`~gimbal_sim.tuning.methods.budget_plan`),
        and where a default population came from."""
        s, dimension = self.settings, self.space.dimension
        text = budget_plan(s["method"], s["budget"], s["population"], dimension)
        if s["population"] == default_population(dimension):
            text += (
                f"; population {s['population']} = 4 + ⌊3 ln P⌋ for the P = {dimension} parameters"
            )
        return text

    def execute(self, folder: Path | None, journal: Journal | None, progress: bool) -> TuneResult:
        s, space = self.settings, self.space
        controller = self.evaluator.env(1).loop.controller
        initial = space.from_unit(space.initial_unit()[None, :])[0]
        if folder is not None:  # the scenario file must be writable before any work
            scenario = self.evaluator.env(1).scenario  # with the overrides: its filter
            base = with_overrides(source_mapping(scenario), s["env_kwargs"])

            def mapping(values: dict[str, float]) -> dict[str, Any]:
                tuned = with_controller(base, scenario, controller.tuned_table(values))
                return {**tuned, "description": tuned_description(tuned, scenario, s["method"])}

            dumps(mapping(space.as_dict(initial)))
        plan = self.plan()
        if progress:
            print(f"tune {s['method']}: {plan}", file=sys.stderr)
        batches = -(-s["budget"] // s["population"]) + 1
        with progress_bar(batches, f"tune {s['method']}", progress) as bar:
            objective = Objective(
                self.evaluator, space, s["seeds"], s["budget"], journal, bar, self.constraints
            )
            before = objective(space.initial_unit()[None, :], role="initial")[0]
            stopped = self.runner(objective, s["population"], s["seed"], folder)
        best = objective.best()
        searched = [e for e in objective.entries if e["role"] == "search"]
        table = controller.tuned_table(best["parameters"])
        verified = None
        if self.constraints is not None:
            verified = verify_margins(self.evaluator.env(1).scenario, self.constraints, best)
        result = TuneResult(
            parameters=dict(best["parameters"]),
            cost=float(best["cost"]),
            initial_parameters=space.as_dict(initial),
            initial_cost=float(before),
            evaluations=len(searched),
            entries=list(objective.entries),
            table=table,
            folder=folder,
            constraints=verified,
        )
        if folder is not None:
            summary = {
                "scenario": s["target"],
                "method": s["method"],
                **({"sampler": s["sampler"]} if s["method"] == "optuna" else {}),
                "parameters": result.parameters,
                "cost": result.cost,
                "costs": best["costs"],
                "cost_before_tuning": result.initial_cost,
                "parameters_before_tuning": result.initial_parameters,
                "improvement": result.improvement,
                "evaluations": result.evaluations,
                "budget": s["budget"],
                "population": s["population"],
                "budget_plan": plan,
                **({"stopped_early": stopped} if stopped else {}),
                "seeds": s["seeds"],
                "max_episode_steps": s["max_episode_steps"],
                "controller": table,
            }
            header = ""
            if verified is not None:
                summary["constraints"] = verified
                header = margins_comment(verified)
            title = f"{s['target']}: {s['method']}, {len(s['seeds'])} seed(s)"
            write_results(
                folder, summary, mapping(result.parameters), objective.entries, title, header
            )
        return result


def _seed_list(seeds: int | Sequence[int]) -> list[int]:
    if isinstance(seeds, int | np.integer):
        count = require_int("seeds", seeds, 1, MAX_SEEDS)
        return list(range(count))
    values = [require_int("seeds", s, 0, MAX_SEED) for s in seeds]
    if not values:
        raise SpecError("seeds = []; at least one evaluation seed is required")
    return values


def _target_text(target: Target, journalled: bool) -> str:
    """The target as the journal's header keeps it (a resume reloads it from there)."""
    if isinstance(target, Scenario):
        if target.source is None and journalled:
            raise SpecError(
                f"scenario {target.name!r} has no source file; give a TOML path or a "
                "scenario name to tune with an output folder"
            )
        return str(target.source) if target.source is not None else target.name
    return str(target)


def verify_margins(
    scenario: Scenario, constraints: ConstraintSet, best: dict[str, Any]
) -> dict[str, Any]:
    """The best candidate's constraints on the linear model and, for the margins, on the
    simulated loop: an open-loop FRF per constrained axis
    (:func:`gimbal_sim.analysis.frf.measure_frf`, PRBS at the controller output, the
    scenario's sensors, filter and plant)."""
    from gimbal_sim.analysis.frf import measure_frf
    from gimbal_sim.analysis.frf_excitation import FrfSpec

    table = constraints.table(best["parameters"])
    measured: dict[str, dict[str, float | None]] = {}
    if constraints.models:
        tuned = scenario.with_stages(controller=table)
        for axis in constraints.axes:
            spec = FrfSpec(
                axis=axis,
                injection="controller",
                method="prbs",
                min_frequency_hz=2.0,
                max_frequency_hz=0.98 * 0.5 * tuned.control_rate,
                periods=4,
            )
            result = measure_frf(tuned, spec, np.random.default_rng(0))
            measured[axis] = {m: v["measured"] for m, v in result.margins.items()}
    linear_checks = constraints.assess(best["parameters"], _torque_of(best))
    checks = []
    for check in linear_checks["checks"]:
        c = Constraint.parse(check["constraint"])
        row = {**check, "linear": check["value"]}
        del row["value"]
        if c.quantity in MARGIN_QUANTITIES:
            row["measured"] = measured[check["axis"]][c.quantity]
            row["measured_violation"] = c.violation(row["measured"])
        checks.append(row)
    return {
        "checks": checks,
        "feasible_linear": linear_checks["feasible"],
        "feasible_measured": all(r.get("measured_violation", 0.0) == 0 for r in checks),
        "margins": {
            axis: {
                m: {"linear": linear_checks["margins"][axis][m], "measured": measured[axis][m]}
                for m in MARGIN_QUANTITIES
            }
            for axis in measured
        },
    }


def _torque_of(entry: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """The torque values a journalled entry's checks hold, as :meth:`ConstraintSet.assess`
    takes them (per axis), or None."""
    values: dict[str, np.ndarray] = {}
    for check in entry.get("checks", []):
        quantity = Constraint.parse(check["constraint"]).quantity
        if quantity.startswith("torque") and check["value"] is not None:
            values.setdefault(quantity, np.full(2, np.inf))[AXES.index(check["axis"])] = check[
                "value"
            ]
    return values or None


def margins_comment(verified: dict[str, Any]) -> str:
    """TOML comment lines recording the tuned loop's constraints (linear, measured)."""
    lines = ["# tuned under constraints (linear model; measured on the simulated loop):"]
    for row in verified["checks"]:
        shown = "—" if row["linear"] is None else f"{row['linear']:.3g}"
        measured = row.get("measured")
        extra = (
            ""
            if "measured" not in row
            else f", measured {'—' if measured is None else f'{measured:.3g}'}"
        )
        lines.append(f"#   {row['constraint']} on {row['axis']}: linear {shown}{extra}")
    return "\n".join(lines) + "\n"
