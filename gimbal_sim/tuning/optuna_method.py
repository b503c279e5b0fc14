"""Tuning with Optuna: batches of asked trials, told when their one vector-env run is done.

The study lives in Optuna's own journal (``optuna-journal.log`` in the output
folder, :class:`optuna.storages.journal.JournalFileBackend`), which is what a
resume reloads; ``history.jsonl`` is written beside it as for every method.
The sampler is made anew for each batch, seeded from (``seed``, batch
number): the samplers keep nothing between batches that the study does not
hold (Optuna's CMA-ES keeps its state in the trials), so a resumed study
asks exactly what the uninterrupted one would. Trials a killed run left
running are evaluated (or taken from ``history.jsonl``) and told first. (A
run killed within the few milliseconds of asking a batch leaves trials without
all their parameters: those are marked failed, and the resumed study then
goes its own way from there.)
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.tuning.objective import Objective
from gimbal_sim.validation import SpecError

SAMPLERS = ("tpe", "cmaes", "gp")
JOURNAL_NAME = "optuna-journal.log"
STUDY_NAME = "gimbal_sim-tune"


def check_sampler(name: str) -> None:
    """Refuse an unknown sampler, or one whose packages are missing, before any work."""
    if name not in SAMPLERS:
        raise SpecError(f"sampler = {name!r}; allowed: {', '.join(SAMPLERS)}")
    needs = {"cmaes": "cmaes", "gp": "torch"}.get(name)
    if needs and importlib.util.find_spec(needs) is None:
        raise SpecError(f"Optuna's {name} sampler needs {needs}: pip install {needs}")


def _sampler(name: str, seed: int, population: int) -> Any:
    import optuna

    if name == "tpe":
        # constant_liar: the trials of a batch are asked before any is told
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
    if name == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, popsize=population)
    return optuna.samplers.GPSampler(seed=seed)


def _batch_seed(seed: int, batch: int) -> int:
    """The sampler seed of one batch: a distinct stream per (seed, batch)."""
    return int(np.random.SeedSequence([seed, batch]).generate_state(1)[0])


def run_optuna(
    objective: Objective, population: int, seed: int, folder: Path | None, sampler: str = "tpe"
) -> None:
    """Optuna's ``sampler`` over the space until the budget is spent (always all of it)."""
    import optuna
    from optuna.distributions import FloatDistribution
    from optuna.trial import TrialState

    check_sampler(sampler)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = objective.space
    distributions = {
        name: FloatDistribution(t.low, t.high, log=t.log) for name, t in space.parameters.items()
    }
    if folder is None:
        storage: Any = optuna.storages.InMemoryStorage()
    else:
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        storage = JournalStorage(JournalFileBackend(str(folder / JOURNAL_NAME)))
    study = optuna.create_study(storage=storage, study_name=STUDY_NAME, load_if_exists=True)
    trials = study.get_trials(deepcopy=False)
    if not trials:
        # start, as every method does, from the controller's current values
        initial = space.from_unit(space.initial_unit()[None, :])[0]
        study.enqueue_trial(space.as_dict(initial))
    for trial in trials:
        if trial.state == TrialState.COMPLETE:
            objective.resumed(space.to_unit(_values(trial.params, space.names)))

    while True:
        trials = study.get_trials(deepcopy=False)
        running = [t.number for t in trials if t.state == TrialState.RUNNING]
        for trial in trials:
            if trial.state == TrialState.RUNNING and set(trial.params) != set(space.names):
                # killed while it was being asked: it never ran, and is dropped
                study.tell(trial.number, state=TrialState.FAIL)
                running.remove(trial.number)
        if not running:
            count = min(population, objective.remaining)
            if count <= 0:
                return
            study.sampler = _sampler(
                sampler, _batch_seed(seed, len(trials) // population), population
            )
            running = [study.ask(distributions).number for _ in range(count)]
        frozen = {t.number: t for t in study.get_trials(deepcopy=False)}
        values = np.array([_values(frozen[n].params, space.names) for n in running])
        costs = objective(space.to_unit(values))
        for number, cost in zip(running, costs, strict=True):
            study.tell(number, float(cost))


def _values(params: dict[str, float], names: list[str]) -> list[float]:
    return [float(params[n]) for n in names]
