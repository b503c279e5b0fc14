"""Whole episodes of many gimbals in one native vector-env run: what tuning and sweeps share.

A batch of gimbals is reset with one seed each, optionally given per-gimbal
controller parameters (:mod:`gimbal_sim.tunable`), then stepped with the zero
action (rate mode: the scenario's own filter and controller, unchanged) for
the episode length, summing each gimbal's rewards.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gimbal_sim.loop import Record
from gimbal_sim.scenario.loader import Scenario, load_scenario

EARLY_END_COST = 500.0
"""Cost charged per step an episode did not run because it ended early.

A gimbal that terminates (its elevation reached the stop, or the physics
diverged) before ``max_episode_steps`` keeps its return so far, minus, for
every step it missed, this or its own mean cost per step so far, whichever
is larger: so ending early never scores better than carrying on as it went,
and a run that ends early scores worse than any that keeps to the end with
an error below ~30 scales on one axis (30²/2 = 450 a tick; see
:class:`~gimbal_sim.scenario.task_spec.TaskSpec`).
"""


def resolve_scenario(target: str | os.PathLike[str] | Scenario) -> Scenario:
    """``target`` if a Scenario, else :func:`~gimbal_sim.scenario.loader.load_scenario` of it.

    ``"gimbal_sim/Sway-v0"``, ``"Sway"``, ``"sway"`` and ``"envs/sway.toml"``
    all give the shipped sway scenario (:mod:`gimbal_sim.scenario.names`).
    """
    return target if isinstance(target, Scenario) else load_scenario(target)


@dataclass(frozen=True)
class EpisodeBatch:
    """What :func:`run_episodes` gives back.

    Attributes
    ----------
    returns : ndarray (B,)
        Each gimbal's summed reward, with the early-end cost (:data:`EARLY_END_COST`).
    steps : ndarray (B,)
        Steps each gimbal ran before its episode ended.
    record : Record or None
        Every step's signals (all B gimbals), when asked for.
    """

    returns: np.ndarray
    steps: np.ndarray
    record: Record | None


def run_episodes(
    env: Any,
    seeds: Sequence[int],
    parameters: Mapping[str, np.ndarray] | None = None,
    record: bool = False,
) -> EpisodeBatch:
    """One episode of each of the env's gimbals, with the zero action, from ``seeds``.

    Parameters
    ----------
    env : GimbalVectorEnv
        Its ``num_envs`` equals ``len(seeds)``; ``max_episode_steps`` is the length.
    seeds : sequence of int
        One per gimbal (``reset(seed=[...])``).
    parameters : mapping of name to array (B,), optional
        Per-gimbal controller parameters, given to the reset (``options``).
    record : bool
        Keep every step's signals (for :func:`~gimbal_sim.analysis.metrics.loop_metrics`).
    """
    n, length = env.num_envs, env.max_episode_steps
    seeds = [int(s) for s in seeds]
    # set between the stages' reset and the reset's own tick, so that every tick of
    # the episode runs with them
    env.reset(seed=seeds, options={"controller_parameters": parameters} if parameters else None)
    returns = np.zeros(n)
    steps = np.zeros(n, dtype=np.int64)
    alive = np.ones(n, dtype=bool)
    kept = Record(length) if record else None
    zero = np.zeros((n, 2), dtype=np.float32)
    for k in range(length):
        _, reward, terminated, truncated, _ = env.step(zero)
        if kept is not None:
            kept.store(k, env.last_tick)
        # a gimbal whose episode ended is autoreset at the next step: keep it out of the sum
        returns += np.where(alive, reward, 0.0)
        steps += alive
        ended = alive & terminated
        if ended.any():
            missed = length - steps[ended]
            per_step = np.maximum(EARLY_END_COST, -returns[ended] / steps[ended])
            returns[ended] -= missed * per_step
        alive &= ~(terminated | truncated)
        if not alive.any() and kept is None:
            break
    return EpisodeBatch(returns, steps, kept)
