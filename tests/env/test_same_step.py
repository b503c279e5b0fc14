"""SameStepBatch without Stable-Baselines3: restarts within the ending step, cohorts, refusals."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import gimbal_sim  # noqa: F401  (registers the ids)
from gimbal_sim.env.same_step import SameStepBatch
from gimbal_sim.validation import SpecError

# seed-dependent carrier; no sensor noise, whose streams a batch's rows share
EXACT = {"scenario": "vibration", "sensors": "ideal", "filter": "passthrough"}


def test_gimbals_restart_at_their_ending_step_as_single_envs_reset():
    n, limit = 3, 60
    batch = SameStepBatch(n, max_episode_steps=limit, action_mode="torque", **EXACT)
    singles = [
        gym.make("gimbal_sim/Gimbal-v0", max_episode_steps=limit, action_mode="torque", **EXACT)
        for _ in range(n)
    ]
    obs, _ = batch.reset([seeding.np_random(20 + i)[0] for i in range(n)])
    np.testing.assert_array_equal(obs, [e.reset(seed=20 + i)[0] for i, e in enumerate(singles)])
    actions = np.zeros((n, 2), dtype=np.float32)
    actions[:, 1] = np.linspace(0.4, 1.0, n)  # each gimbal reaches its stop at its own step
    restarts = 0
    for _ in range(150):
        step = batch.step(actions)
        for i, env in enumerate(singles):
            o, r, terminated, truncated, _ = env.step(actions[i])
            np.testing.assert_array_equal(step.observation[i], o)
            assert step.reward[i] == r and step.terminated[i] == terminated
            assert step.truncated[i] == truncated
            assert (i in step.restart) == (terminated or truncated)
            if i in step.restart:
                np.testing.assert_array_equal(step.restart[i][0], env.reset()[0])
                restarts += 1
    assert restarts >= 2 * n


def test_gimbals_ending_together_stay_one_batch():
    batch = SameStepBatch(3, max_episode_steps=5, **EXACT)
    batch.reset([np.random.default_rng(i) for i in range(3)])
    task, _ = batch.locate(0)
    for _ in range(5):
        step = batch.step(np.zeros((3, 2)))
    assert sorted(step.restart) == [0, 1, 2]
    assert {batch.locate(i)[0] for i in range(3)} == {task}


def test_a_refused_action_changes_nothing():
    batch = SameStepBatch(2, **EXACT)
    with pytest.raises(SpecError, match="before reset"):
        batch.step(np.zeros((2, 2)))
    batch.reset([np.random.default_rng(i) for i in range(2)])
    with pytest.raises(SpecError, match="2×2"):
        batch.step(np.zeros(3))
    with pytest.raises(SpecError, match="not finite"):
        batch.step([[0.0, 0.0], [np.nan, 0.0]])
    assert batch.step(np.zeros((2, 2))).info[0]["time"] == pytest.approx(batch.dt)
