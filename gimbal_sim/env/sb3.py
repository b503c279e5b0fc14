"""``GimbalVecEnv``: N gimbals as a Stable-Baselines3 ``VecEnv`` (``pip install gimbal-sim[rl]``).

::

    from stable_baselines3 import PPO
    from gimbal_sim.env.sb3 import GimbalVecEnv

    env = GimbalVecEnv("gimbal_sim/Sway-v0", num_envs=8, action_repeat=10)
    PPO("MlpPolicy", env).learn(100_000)

The arguments are ``gymnasium.make_vec``'s (the id first, then ``num_envs``
and the environment's keyword arguments); the README's PPO example adds
SB3's ``VecMonitor`` (episode statistics) and ``VecNormalize``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from gimbal_sim.env.registration import env_kwargs
from gimbal_sim.env.same_step import SameStepBatch
from gimbal_sim.env.task import gimbal_seeds
from gimbal_sim.validation import SpecError


class GimbalVecEnv(VecEnv):
    """N independent :class:`~gimbal_sim.env.GimbalEnv` in batches, with SB3's resets.

    The environment of :class:`~gimbal_sim.env.GimbalEnv` (spaces, reward,
    episode end, info: see its docstring), N gimbals at a time, batched as
    :class:`~gimbal_sim.env.same_step.SameStepBatch` says, with the time limit
    inside (``max_episode_steps``).

    Resets are SB3's (same-step, as ``DummyVecEnv`` does them). When gimbal i's
    episode ends at a step (terminated, or truncated at ``max_episode_steps``),
    that same ``step_wait`` restarts it and returns:

    * ``obs[i]``: the first observation of its new episode, that of the new
      episode's reset tick (exactly what ``GimbalEnv.reset`` returns);
    * ``infos[i]["terminal_observation"]``: the last observation of the episode
      that ended (what ``GimbalEnv.step`` returned at that step);
    * ``rewards[i]``, ``infos[i]``: that last step's reward and info;
    * ``dones[i] = terminated or truncated`` and
      ``infos[i]["TimeLimit.truncated"] = truncated and not terminated``
      (on every step, False while running), so PPO, A2C and SAC bootstrap
      from ``terminal_observation`` on a truncation only;
    * ``reset_infos[i]``: the info of the new episode's first observation.

    The action a gimbal gets at the next step is its new episode's first:
    no step is spent on the reset. Gimbal i runs bit for bit as a
    ``DummyVecEnv`` of single environments in which env i was seeded
    ``seed + i`` (``seed(seed)`` before ``reset()``, SB3's convention); without
    a seed a gimbal keeps its generator across ``reset()`` calls, as a single
    environment does (a fresh random one the first time).

    All N gimbals are one environment configuration: ``get_attr`` returns the
    adapter's attribute once per index, ``set_attr`` sets it for all of them
    (a subset is refused), ``env_method`` calls the method once and returns
    its result per index, and ``env_is_wrapped`` is False (no Gymnasium
    wrapper inside). Reset options (SB3's ``set_options``) are refused at the
    next ``reset()``, before anything changes: ``GimbalEnv``'s
    ``controller_parameters`` would have to follow each gimbal from cohort to
    cohort, which the batch does not do (give them to
    :class:`~gimbal_sim.env.GimbalVectorEnv`, or put them in the scenario).

    Parameters
    ----------
    env_id : str
        A registered ``gimbal_sim/<Name>-v0`` id (``gimbal_sim/Gimbal-v0`` with a
        ``scenario`` argument for any scenario), as ``gymnasium.make_vec`` takes it.
    num_envs : int
    max_episode_steps : int, optional
        Steps before truncation (the scenario's ``duration`` × ``control_rate`` /
        ``action_repeat``).
    render_mode : {"rgb_array"}, optional
        ``get_images()`` (and SB3's ``render()``, tiled) then show every gimbal.
    **kwargs
        The arguments of :class:`~gimbal_sim.env.GimbalEnv` (scenario, stages,
        task settings), over the id's.
    """

    def __init__(
        self,
        env_id: str = "gimbal_sim/Gimbal-v0",
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise SpecError(f"render_mode = {render_mode!r}; allowed: None, 'rgb_array'")
        self._batch = SameStepBatch(num_envs, max_episode_steps, **env_kwargs(env_id, kwargs))
        setup = self._batch.setup
        # before VecEnv.__init__, which reads it through get_attr
        self.render_mode = render_mode
        self.observation_names = setup.observation_names
        self.observation_structure = setup.observation_structure
        """Observation field name → its slice of a gimbal's observation (the last axis)."""
        super().__init__(setup.num_envs, setup.single_observation_space, setup.single_action_space)
        self._actions: np.ndarray | None = None
        self._renderer = None

    @property
    def scenario(self):
        """The :class:`~gimbal_sim.scenario.loader.Scenario` every gimbal runs."""
        return self._batch.scenario

    @property
    def dt(self) -> float:
        """Simulated time per step (s): the control period × ``action_repeat``."""
        return self._batch.dt

    @property
    def max_episode_steps(self) -> int:
        return self._batch.max_episode_steps

    def seed(self, seed: int | Sequence[int | None] | None = None) -> Sequence[int | None]:
        """Seed the next ``reset()``: gimbal i with ``seed + i`` (SB3's convention), or
        ``seed[i]`` from a list; None draws ``seed`` at random, as SB3 does. A seed is
        checked as :class:`~gimbal_sim.env.GimbalVectorEnv`'s (one definition,
        :func:`~gimbal_sim.env.task.gimbal_seeds`)."""
        if seed is None:
            return super().seed(None)
        self._seeds = gimbal_seeds(seed, self.num_envs)
        return self._seeds

    def reset(self) -> np.ndarray:
        if any(self._options):
            given = self._options
            self._reset_options()
            raise SpecError(
                f"reset options {given!r} (set_options): GimbalVecEnv takes none; "
                "controller_parameters go to GimbalVectorEnv.reset(options=...) or the "
                "scenario's [controller] table"
            )
        previous = self._batch.rngs
        rngs = [
            previous[i] if seed is None and previous else seeding.np_random(seed)[0]
            for i, seed in enumerate(self._seeds)
        ]
        obs, self.reset_infos = self._batch.reset(rngs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.array(actions, copy=True)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise SpecError("GimbalVecEnv.step_wait without step_async")
        step = self._batch.step(self._actions)
        self._actions = None
        obs = step.observation.copy()
        dones = step.terminated | step.truncated
        infos = step.info
        for i, info in enumerate(infos):
            info["TimeLimit.truncated"] = bool(step.truncated[i] and not step.terminated[i])
        for i, (first, first_info) in step.restart.items():
            infos[i]["terminal_observation"] = step.observation[i].copy()
            obs[i] = first
            self.reset_infos[i] = first_info
        return obs, step.reward.astype(np.float32), dones, infos

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if len(list(self._get_indices(indices))) != self.num_envs:
            raise SpecError(
                f"set_attr({attr_name!r}) for indices {indices!r}: the {self.num_envs} gimbals "
                "share one configuration; set it for all (indices=None)"
            )
        setattr(self, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            gym.logger.warn(f"render_mode = {self.render_mode!r}; get_images needs 'rgb_array'")
            return [None] * self.num_envs
        from gimbal_sim.env.rendering import make_renderer, render_rgb

        frames = []
        for i in range(self.num_envs):
            task, row = self._batch.locate(i)
            if self._renderer is None:
                self._renderer = make_renderer(task.loop.plant.model)
            # one renderer serves every cohort: each builds the same scenario, so the
            # same model, and a frame depends only on the gimbal's MjData
            frames.append(render_rgb(self._renderer, task.loop.plant, row))
        return frames
