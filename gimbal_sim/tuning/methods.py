"""The search methods, each driving an :class:`~gimbal_sim.tuning.objective.Objective`.

Every method searches the unit cube [0, 1]^P from the controller's current
values, draws only from generators seeded with ``seed``, and evaluates a
whole population as one batch:

==========  ============================================================
``cma``     pycma's CMA-ES, ask/tell, one generation per batch
``scipy``   :func:`scipy.optimize.differential_evolution` (``vectorized``:
            one generation per batch) on :data:`DE_SHARE` of the budget,
            then a Nelder–Mead polish from its best, one candidate a batch
``optuna``  an Optuna study (TPE, CMA-ES or GP sampler) asked a batch of
            trials at a time, told when the batch is done (see
            :mod:`gimbal_sim.tuning.optuna_method`)
==========  ============================================================

Each spends the budget exactly unless its own stopping rule ends it first
(CMA-ES's ``stop()``, Nelder–Mead's convergence); a runner returns the
reason then, and :func:`budget_plan` says beforehand how the budget splits
into batches.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy.optimize

from gimbal_sim.tuning.objective import BudgetSpent, Objective
from gimbal_sim.validation import SpecError

METHODS = ("cma", "scipy", "optuna")

CMA_SIGMA = 0.2
"""CMA-ES's initial step size in the unit cube (a fifth of every parameter's range)."""

DE_SHARE = 0.8
"""Share of the budget differential evolution gets before the Nelder–Mead polish."""


def default_population(dimension: int) -> int:
    """CMA-ES's default population, 4 + ⌊3 ln P⌋, used by every method's batches."""
    return 4 + math.floor(3 * math.log(dimension))


def _de_shape(dimension: int, population: int, budget: int) -> tuple[int, int]:
    """Differential evolution's generation size (a multiple of P, at least ``population``)
    and generation count within :data:`DE_SHARE` of ``budget``."""
    size = max(1, math.ceil(population / dimension)) * dimension
    return size, int(DE_SHARE * budget) // size


def budget_plan(method: str, budget: int, population: int, dimension: int) -> str:
    """How ``method`` spends ``budget`` evaluations in batches, in one sentence, e.g.
    "40 evaluations: 4 CMA-ES generations of 9, then a last partial one of 4 (...)"."""
    full, rest = divmod(budget, population)
    if method == "cma":
        text = f"{budget} evaluations: {full} CMA-ES generation{'s' * (full != 1)} of {population}"
        if rest:
            text += (
                f", then a last partial one of {rest} (evaluated; CMA-ES learns from whole "
                "generations only)"
            )
        return text + ", unless CMA-ES stops first"
    if method == "scipy":
        size, generations = _de_shape(dimension, population, budget)
        if generations < 1:
            return f"{budget} evaluations of Nelder–Mead, one a batch, unless it converges first"
        return (
            f"{budget} evaluations: {generations} differential-evolution generation"
            f"{'s' * (generations != 1)} of {size}, then Nelder–Mead on the other "
            f"{budget - generations * size}, one a batch, unless it converges first"
        )
    last = f", the last of {rest}" if rest else ""
    return f"{budget} evaluations in batches of {population}{last}"


def run_cma(objective: Objective, population: int, seed: int, folder: Path | None) -> str | None:
    """CMA-ES until the budget is spent or the strategy stops (then: why, else None).

    A budget that is not a whole number of generations ends with a partial
    generation: the first candidates CMA-ES asked for, evaluated (they can be
    the best) but not told, since CMA-ES updates from whole generations."""
    import cma

    rng = np.random.default_rng(seed)
    options = {
        "bounds": [0.0, 1.0],
        "popsize": population,
        # pycma draws from its own `randn` option; its `seed` would seed numpy's
        # global generator, so NaN turns that off and every draw comes from `rng`
        "seed": math.nan,
        "randn": lambda *shape: rng.standard_normal(shape),
        "verbose": -9,
    }
    es = cma.CMAEvolutionStrategy(objective.space.initial_unit(), CMA_SIGMA, options)
    while objective.remaining > 0 and not es.stop():
        candidates = np.array(es.ask())
        if objective.remaining < population:
            objective(candidates[: objective.remaining])
            return None
        es.tell(list(candidates), objective(candidates).tolist())
    if objective.remaining > 0:
        return f"CMA-ES stopped ({', '.join(f'{k} = {v}' for k, v in es.stop().items())})"
    return None


def run_scipy(objective: Objective, population: int, seed: int, folder: Path | None) -> str | None:
    """Differential evolution, then a Nelder–Mead polish, within the budget; why Nelder–Mead
    stopped if it converged before the budget was spent, else None."""
    dimension = objective.space.dimension
    size, generations = _de_shape(dimension, population, objective.remaining)
    multiplier = size // dimension
    x0 = objective.space.initial_unit()
    if generations >= 1:

        def batch(x: np.ndarray) -> np.ndarray:  # vectorized: x is (P, S)
            return objective(x.T)

        try:
            scipy.optimize.differential_evolution(
                batch,
                [(0.0, 1.0)] * dimension,
                popsize=multiplier,
                maxiter=generations - 1,  # the initial population is the first
                rng=np.random.default_rng(seed),
                x0=x0,
                polish=False,
                vectorized=True,
                updating="deferred",
            )
        except BudgetSpent:
            pass
        x0 = np.array(objective.best()["unit"])
    try:
        polish = scipy.optimize.minimize(
            lambda u: objective(u[None, :])[0],
            x0,
            method="Nelder-Mead",
            bounds=[(0.0, 1.0)] * dimension,
            options={"maxfev": objective.remaining},
        )
    except BudgetSpent:
        return None
    return f"Nelder–Mead: {polish.message}" if objective.remaining > 0 else None


def method_runner(method: str) -> Callable[[Objective, int, int, Path | None], str | None]:
    """The function that runs ``method`` (see the module docstring)."""
    if method == "cma":
        _require("cma", "cma")
        return run_cma
    if method == "scipy":
        return run_scipy
    if method == "optuna":
        _require("optuna", "optuna")
        from gimbal_sim.tuning.optuna_method import run_optuna

        return run_optuna
    raise SpecError(f"method = {method!r}; allowed: {', '.join(METHODS)}")


def _require(module: str, package: str) -> None:
    """Refuse, before any work, a method whose package is not installed."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise SpecError(
            f"method {package!r} needs {package}: pip install 'gimbal-sim[tune]' "
            f"(or pip install {package})"
        )
