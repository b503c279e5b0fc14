"""The cost of candidate controller parameters: a population in one batched vector-env run.

The cost of a candidate on a seed is minus its episode return (rate mode,
zero action: the scenario's own filter and controller, with the candidate's
parameters). Every candidate runs on the same seeds (common random numbers):
the population × seeds gimbals are one :class:`~gimbal_sim.env.GimbalVectorEnv`,
reset with seeds ``[s for c in candidates for s in seeds]``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from gimbal_sim.distributed import cluster_cpus, connect, ray_map, split
from gimbal_sim.env.episodes import EARLY_END_COST, resolve_scenario, run_episodes
from gimbal_sim.env.vector_env import GimbalVectorEnv
from gimbal_sim.limits import MAX_STEPS
from gimbal_sim.scenario.loader import Scenario
from gimbal_sim.tunable import TunableStage
from gimbal_sim.validation import SpecError, require_int

TORQUE_KEYS = ("torque_rms_nm", "torque_peak_nm")

Target = str | os.PathLike[str] | Scenario
"""An environment id (``gimbal_sim/Sway-v0``, ``Sway``), a scenario name, a TOML path or a
Scenario."""


class Evaluator:
    """Costs of candidates on fixed seeds, for one scenario (its environments kept for reuse).

    Parameters
    ----------
    target : Target
    max_episode_steps : int, optional
        Episode length (the scenario's by default).
    ray : str, optional
        A Ray address (or ``"auto"``): each population is split into one task
        per cluster CPU. None runs in-process.
    **env_kwargs
        Stage and task overrides for the environment (``controller="pid"``, ...).
    """

    def __init__(
        self,
        target: Target,
        max_episode_steps: int | None = None,
        ray: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        self.scenario = resolve_scenario(target)
        self.env_kwargs = env_kwargs
        probe = GimbalVectorEnv(num_envs=1, scenario=self.scenario, **env_kwargs)
        self.max_episode_steps = (
            probe.max_episode_steps
            if max_episode_steps is None
            else require_int("max_episode_steps", max_episode_steps, 1, MAX_STEPS)
        )
        controller = probe.loop.controller
        if not isinstance(controller, TunableStage):
            raise SpecError(
                f"controller {type(controller).__name__} cannot be tuned: it has no "
                "tunable_parameters(), set_parameters() and tuned_table() (gimbal_sim.tunable)"
            )
        self.declared = controller.tunable_parameters()
        self.ray = ray
        self._envs: dict[int, GimbalVectorEnv] = {1: probe}

    def env(self, num_envs: int) -> GimbalVectorEnv:
        """A vector env of ``num_envs`` gimbals (one per batch size, reused)."""
        if num_envs not in self._envs:
            self._envs[num_envs] = GimbalVectorEnv(
                num_envs=num_envs,
                max_episode_steps=self.max_episode_steps,
                scenario=self.scenario,
                **self.env_kwargs,
            )
        env = self._envs[num_envs]
        env.max_episode_steps = self.max_episode_steps
        return env

    def __call__(
        self,
        names: Sequence[str],
        candidates: np.ndarray,
        seeds: Sequence[int],
        measure_torque: bool = False,
    ) -> np.ndarray:
        """Costs (C, S) of ``candidates`` (C, P), columns named ``names``, on ``seeds``.

        ``measure_torque`` (in-process only) also keeps each candidate's torque-command
        RMS and peak |·| per axis, the worst over its seeds, in :attr:`torque`
        (``{"torque_rms_nm": (C, 2), "torque_peak_nm": (C, 2)}``, N·m; inf for a
        refused candidate).
        """
        candidates = np.atleast_2d(np.asarray(candidates, dtype=float))
        seeds = [int(s) for s in seeds]
        if candidates.shape[1] != len(names):
            raise SpecError(
                f"candidates have {candidates.shape[1]} columns for {len(names)} names"
            )
        if not seeds:
            raise SpecError("evaluation seeds: at least one is required")
        if measure_torque:
            if self.ray is not None:
                raise SpecError("torque constraints are measured in-process; drop --ray")
            return self._run(names, candidates, seeds, measure_torque=True)
        if self.ray is not None:
            parts = split(len(candidates), cluster_cpus(connect(self.ray)))
            calls = [
                (
                    self.scenario,
                    self.max_episode_steps,
                    self.env_kwargs,
                    names,
                    candidates[p],
                    seeds,
                )
                for p in parts
            ]
            return np.concatenate(ray_map(self.ray, _evaluate_part, calls), axis=0)
        return self._run(names, candidates, seeds)

    def _run(
        self,
        names: Sequence[str],
        candidates: np.ndarray,
        seeds: list[int],
        measure_torque: bool = False,
    ) -> np.ndarray:
        per = len(seeds)
        costs = np.full((len(candidates), per), self.refused_cost)
        self.torque = {k: np.full((len(candidates), 2), np.inf) for k in TORQUE_KEYS}
        ok = np.array([self._accepted(names, c) for c in candidates], dtype=bool)
        if ok.any():
            run = candidates[ok]
            env = self.env(len(run) * per)
            parameters = {n: np.repeat(run[:, i], per) for i, n in enumerate(names)}
            batch = run_episodes(
                env, [s for _ in range(len(run)) for s in seeds], parameters, measure_torque
            )
            costs[ok] = -batch.returns.reshape(len(run), per)
            if measure_torque:
                torque = batch.record.arrays["torque_command"]  # (C·S, T, 2)
                rms = np.sqrt(np.mean(torque**2, axis=1)).reshape(len(run), per, 2)
                peak = np.abs(torque).max(axis=1).reshape(len(run), per, 2)
                self.torque["torque_rms_nm"][ok] = rms.max(axis=1)
                self.torque["torque_peak_nm"][ok] = peak.max(axis=1)
        return costs

    @property
    def refused_cost(self) -> float:
        """The cost of a candidate the controller refuses: an episode that ends at once
        (:data:`~gimbal_sim.env.episodes.EARLY_END_COST` for every step)."""
        return EARLY_END_COST * self.max_episode_steps

    def _accepted(self, names: Sequence[str], candidate: np.ndarray) -> bool:
        """Whether the controller takes these values (within its bounds, and whatever else
        it requires, e.g. a PI's ki/kp ≤ 1/dt); asked of a one-gimbal environment."""
        probe = self._envs[1]
        if probe.last_tick is None:
            probe.reset(seed=0)
        try:
            probe.loop.controller.set_parameters(
                {n: np.array([v]) for n, v in zip(names, candidate, strict=True)}
            )
        except SpecError:
            return False
        return True


def _evaluate_part(
    scenario: Scenario,
    max_episode_steps: int,
    env_kwargs: dict[str, Any],
    names: Sequence[str],
    candidates: np.ndarray,
    seeds: list[int],
) -> np.ndarray:
    """One Ray task: part of a population, in-process on a worker."""
    return Evaluator(scenario, max_episode_steps, **env_kwargs)._run(names, candidates, seeds)


def evaluate(
    target: Target,
    candidates: np.ndarray,
    seeds: Sequence[int],
    names: Sequence[str] | None = None,
    max_episode_steps: int | None = None,
    ray: str | None = None,
    **env_kwargs: Any,
) -> np.ndarray:
    """Costs (C, S): minus the episode return of each candidate on each seed, in one run.

    A candidate the controller refuses (:meth:`set_parameters` raises) is not
    run: it costs :attr:`Evaluator.refused_cost` on every seed.

    Parameters
    ----------
    target : Target
        The scenario (an environment id, a scenario name, a TOML path, a Scenario).
    candidates : array (C, P)
        Parameter values, one row per candidate.
    seeds : sequence of int
        The evaluation seeds, the same for every candidate.
    names : sequence of str, optional
        The parameter of each column; by default the controller's declared
        tunable parameters, in their order.
    max_episode_steps : int, optional
        Episode length (the scenario's by default).
    ray : str, optional
        Evaluate on a Ray cluster (see :class:`Evaluator`).
    **env_kwargs
        Stage and task overrides for the environment.
    """
    evaluator = Evaluator(target, max_episode_steps, ray, **env_kwargs)
    names = list(evaluator.declared) if names is None else list(names)
    return evaluator(names, candidates, seeds)
