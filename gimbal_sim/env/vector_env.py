"""``GimbalVectorEnv``: N gimbals stepped through one batch-first loop per call."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from gimbal_sim.env.rendering import VIDEO_FPS, frame_interval
from gimbal_sim.env.task import INFO_KEYS, INFO_METRIC_KEYS, build_environment, gimbal_seeds
from gimbal_sim.loop import Tick
from gimbal_sim.validation import SpecError

_MASK_KEYS = {key: f"_{key}" for key in (*INFO_KEYS, *INFO_METRIC_KEYS.values())}
"""The ``_key`` of each info key, as ``SyncVectorEnv`` names its masks."""


class GimbalVectorEnv(VectorEnv):
    """N independent :class:`~gimbal_sim.env.GimbalEnv` in one batch, for speed.

    The same environment as :class:`~gimbal_sim.env.GimbalEnv` (see its
    docstring for spaces, reward and episode end), N at a time: one call
    steps N gimbals through one batch-first loop instead of N loops.

    It gives the numbers ``gymnasium.vector.SyncVectorEnv`` of N single
    environments gives, bit for bit: observations, rewards, terminations,
    truncations and infos, across autoresets. Gimbal i draws only from its own
    generator, seeded ``seed + i`` (or ``seed[i]``) as Gymnasium seeds the
    i-th environment of a ``SyncVectorEnv``; every computation is row by row.
    :func:`gimbal_sim.testing.check_vector_env` compares the two.

    Autoreset is next-step (Gymnasium's default, ``metadata["autoreset_mode"]``):
    a gimbal that terminated or was truncated is reset at the next ``step``,
    which returns its first observation with reward 0 and ignores its action.
    The time limit (``max_episode_steps``, the scenario's length by default) is
    kept inside. ``info`` holds every key of the single environment's info as
    an array over the N gimbals, each with its ``_key`` mask (the arrays are views
    of one copy of the step's info, :class:`~gimbal_sim.env.info.StepInfo`).

    Parameters
    ----------
    num_envs : int
    max_episode_steps : int, optional
        Steps before truncation (the scenario's ``duration`` × ``control_rate`` /
        ``action_repeat``).
    render_mode : {"rgb_array"}, optional
        ``render()`` then gives one frame per gimbal.
    **kwargs
        The arguments of :class:`~gimbal_sim.env.GimbalEnv` (scenario, stages,
        task settings).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": VIDEO_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        setup = build_environment(num_envs, max_episode_steps, kwargs)
        self.num_envs, self._task, self.scenario = setup.num_envs, setup.task, setup.scenario
        self.max_episode_steps = setup.max_episode_steps
        self.single_observation_space = setup.single_observation_space
        self.single_action_space = setup.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_names = setup.observation_names
        self.observation_structure = setup.observation_structure
        """Observation field name → its slice of a gimbal's observation (the last axis)."""
        # the video rate of a frame every k-th step, as GimbalEnv's (see its Rendering)
        step_rate = 1.0 / self._task.step_period
        self.metadata = {**self.metadata, "render_fps": step_rate / frame_interval(step_rate)}
        self.render_mode = render_mode
        self._renderer = None
        self._rngs: list[np.random.Generator] = []
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    @property
    def loop(self):
        """The underlying :class:`~gimbal_sim.loop.ClosedLoop` (batch N)."""
        return self._task.loop

    @property
    def last_tick(self) -> Tick | None:
        """The :class:`~gimbal_sim.loop.Tick` of the last ``reset`` or ``step`` (all N
        gimbals, truth beside measurement): what :class:`~gimbal_sim.loop.Record` keeps
        for :func:`~gimbal_sim.analysis.metrics.loop_metrics`."""
        return self._task.last_tick

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = gimbal_seeds(seed, self.num_envs)
        parameters = self._task.reset_parameters(options)
        self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._task.reset(self._rngs, parameters=parameters)
        tick = self._task.tick(np.zeros((self.num_envs, 2)))
        obs, _, _, info = self._task.outcome(tick, np.zeros(self.num_envs, dtype=bool))
        self._steps[:] = 0
        self._autoreset[:] = False
        return obs, _with_masks(info)

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._rngs:
            raise SpecError("GimbalVectorEnv.step before reset")
        fresh = self._autoreset.copy()
        action, clipped = self._task.check_action(actions, ignore=fresh)
        if fresh.any():
            rows = np.flatnonzero(fresh)
            self._task.reset([self._rngs[i] for i in rows], rows)
            self._steps[rows] = 0
        obs, reward, terminated, info = self._task.step(action, clipped & ~fresh)
        self._steps += ~fresh
        truncated = self._steps >= self.max_episode_steps
        if fresh.any():
            reward[fresh] = 0.0
            terminated[fresh] = False
            truncated[fresh] = False
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, _with_masks(info)

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode != "rgb_array":
            gym.logger.warn(
                "You are calling render method without specifying any render mode. You can "
                'specify the render_mode at initialization, e.g. render_mode="rgb_array"'
            )
            return None
        from gimbal_sim.env.rendering import make_renderer, render_rgb

        if self._renderer is None:
            self._renderer = make_renderer(self.loop.plant.model)
        return tuple(render_rgb(self._renderer, self.loop.plant, i) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _with_masks(info: dict[str, np.ndarray]) -> dict[str, Any]:
    """Batched info as ``SyncVectorEnv`` builds it: each key with its ``_key`` mask."""
    out: dict[str, Any] = {}
    # one allocation for every mask: each key's is a row of its own
    masks = np.ones((len(info), len(info["time"])), dtype=bool)
    for (key, value), mask in zip(info.items(), masks, strict=True):
        out[key] = value
        out[_MASK_KEYS[key]] = mask
    return out
