"""N gimbals whose episodes restart within the step they end on (same-step reset), batched.

Stable-Baselines3 wants, at the step a gimbal's episode ends, the first
observation of its next episode. That observation comes from the new episode's
reset tick (the sensors' first sample, see :class:`~gimbal_sim.env.GimbalEnv`),
a control tick of its own; in one batch-first loop, where every tick steps
every gimbal, a gimbal cannot take that extra tick without all the others
taking it too. (:class:`~gimbal_sim.env.GimbalVectorEnv` therefore resets on
the next step instead, Gymnasium's default.)

So the gimbals here live in *cohorts*: one :class:`~gimbal_sim.env.task.GimbalTask`
per group of gimbals whose episodes began on the same step. Each step ticks
every cohort once; the gimbals whose episodes end leave their cohorts
together, as a new cohort that is reset and takes its reset tick at once, no
other gimbal ticking with it. A cohort none of whose gimbals is left is kept
(one idle task per size) for the next cohort of that size, so gimbals that all
end together (a time limit, the common case) reuse their task and stay one
batch. Each gimbal draws only from its own generator and every computation is
row by row, so gimbal i runs bit for bit as a single
:class:`~gimbal_sim.env.GimbalEnv` reset with that generator, whatever cohort
it is in. Gimbals that end on different steps (terminations) split into more
cohorts, and each costs one batched tick a step; the rows of gimbals gone are
still ticked (with zero action) until their cohort empties.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gimbal_sim.env.task import GimbalTask, action_array, build_environment
from gimbal_sim.validation import SpecError


@dataclass(frozen=True)
class Transition:
    """What one :meth:`SameStepBatch.step` gave the N gimbals.

    Attributes
    ----------
    observation : ndarray, shape (N, :data:`~gimbal_sim.env.observation.OBSERVATION_SIZE`), float32
        What each gimbal observed at this step (for a gimbal whose episode
        ended, its episode's last observation).
    reward : ndarray, shape (N,)
    terminated, truncated : ndarray, shape (N,), bool
    info : list of dict
        Each gimbal's info of this step, as :class:`~gimbal_sim.env.GimbalEnv` gives it.
    restart : dict
        Gimbal index → (first observation, info) of the episode it began at
        this step, for every gimbal whose episode ended.
    """

    observation: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: list[dict[str, Any]]
    restart: dict[int, tuple[np.ndarray, dict[str, Any]]]


@dataclass
class _Cohort:
    """Gimbals whose episodes began on the same step, one task row each."""

    task: GimbalTask
    gimbals: np.ndarray
    """Gimbal index of each task row."""
    alive: np.ndarray = field(init=False)
    """Rows whose gimbal is still in this episode (the others tick, unread)."""

    def __post_init__(self) -> None:
        self.alive = np.ones(self.gimbals.size, dtype=bool)


class SameStepBatch:
    """N gimbals of one scenario, stepped together, each restarted within its ending step.

    Parameters
    ----------
    num_envs : int
    max_episode_steps : int, optional
        Steps before truncation (the scenario's ``duration`` × ``control_rate`` /
        ``action_repeat``).
    **kwargs
        The arguments of :class:`~gimbal_sim.env.GimbalEnv` (scenario, stages,
        task settings), rendering aside.
    """

    def __init__(self, num_envs: int, max_episode_steps: int | None = None, **kwargs: Any) -> None:
        self.setup = build_environment(num_envs, max_episode_steps, kwargs)
        """What the batch was built from (:func:`~gimbal_sim.env.task.build_environment`,
        as :class:`~gimbal_sim.env.GimbalVectorEnv` is): its task is the first cohort's."""
        setup = self.setup
        self.num_envs, self.scenario, self._spec = setup.num_envs, setup.scenario, setup.spec
        self.dt, self.high = setup.task.step_period, setup.task.high
        self.max_episode_steps = setup.max_episode_steps
        self._idle: dict[int, GimbalTask] = {self.num_envs: setup.task}
        self._cohorts: list[_Cohort] = []
        self._home: dict[int, tuple[_Cohort, int]] = {}
        """Gimbal index → its cohort and row there."""
        self.rngs: list[np.random.Generator] = []
        self._steps = np.zeros(self.num_envs, dtype=np.int64)

    def reset(
        self, rngs: Sequence[np.random.Generator]
    ) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Start every gimbal's episode, gimbal i from ``rngs[i]``: first observations (N, n)
        and infos."""
        if len(rngs) != self.num_envs:
            raise SpecError(
                f"{len(rngs)} generators; one per gimbal ({self.num_envs}) is required"
            )
        self.rngs = list(rngs)
        for cohort in self._cohorts:
            self._idle[cohort.task.batch] = cohort.task
        self._cohorts = []
        first = self._start(np.arange(self.num_envs))
        obs = np.stack([first[i][0] for i in range(self.num_envs)])
        return obs, [first[i][1] for i in range(self.num_envs)]

    def step(self, actions: Any) -> Transition:
        """One control tick of every gimbal with ``actions`` (N, 2) in [−1, 1]; the gimbals
        whose episodes end are restarted (see :class:`Transition`).

        A refused action (wrong shape, NaN or ±inf) raises a
        :class:`~gimbal_sim.validation.SpecError` and changes nothing.
        """
        if not self._cohorts:
            raise SpecError("SameStepBatch.step before reset")
        actions = action_array("actions", actions, self.num_envs)
        # every cohort's actions are checked before any cohort ticks
        checked = [c.task.check_action(actions[c.gimbals], ignore=~c.alive) for c in self._cohorts]
        obs = np.empty((self.num_envs, self.high.size), dtype=np.float32)
        reward = np.empty(self.num_envs)
        terminated = np.empty(self.num_envs, dtype=bool)
        info: list[dict[str, Any]] = [{}] * self.num_envs
        for cohort, (action, clipped) in zip(self._cohorts, checked, strict=True):
            o, r, t, i = cohort.task.step(action, clipped)
            rows = np.flatnonzero(cohort.alive)
            gimbals = cohort.gimbals[rows]
            obs[gimbals], reward[gimbals], terminated[gimbals] = o[rows], r[rows], t[rows]
            for row, gimbal in zip(rows, gimbals, strict=True):
                info[gimbal] = i.row(row)
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps
        ended = np.flatnonzero(terminated | truncated)
        restart = self._restart(ended) if ended.size else {}
        return Transition(obs, reward, terminated, truncated, info, restart)

    def locate(self, gimbal: int) -> tuple[GimbalTask, int]:
        """The task gimbal ``gimbal`` is in now, and its row there (for rendering)."""
        cohort, row = self._home[gimbal]
        return cohort.task, row

    def _restart(self, ended: np.ndarray) -> dict[int, tuple[np.ndarray, dict[str, Any]]]:
        """Take the ``ended`` gimbals out of their cohorts and start them as a new one."""
        for gimbal in ended:
            cohort, row = self._home[int(gimbal)]
            cohort.alive[row] = False
        # emptied tasks are freed first, so that gimbals all ending together reuse theirs
        for cohort in self._cohorts:
            if not cohort.alive.any():
                self._idle[cohort.task.batch] = cohort.task
        self._cohorts = [c for c in self._cohorts if c.alive.any()]
        return self._start(ended)

    def _start(self, gimbals: np.ndarray) -> dict[int, tuple[np.ndarray, dict[str, Any]]]:
        """Reset ``gimbals`` as one new cohort and run its reset tick: each one's first
        observation and info."""
        task = self._idle.pop(gimbals.size, None)
        if task is None:
            task = GimbalTask(self.scenario, self._spec, gimbals.size)
        task.reset([self.rngs[i] for i in gimbals])
        tick = task.tick(np.zeros((gimbals.size, 2)))
        obs, _, _, info = task.outcome(tick, np.zeros(gimbals.size, dtype=bool))
        cohort = _Cohort(task, gimbals.copy())
        self._cohorts.append(cohort)
        for row, gimbal in enumerate(gimbals):
            self._home[int(gimbal)] = (cohort, row)
        self._steps[gimbals] = 0
        return {int(g): (obs[row], info.row(row)) for row, g in enumerate(gimbals)}
