"""One builder (``env.task.build_environment``) for every environment: the same spaces,
time limit and refusals from the single, the native vector and the same-step batch."""

from __future__ import annotations

import pytest

from gimbal_sim.env import GimbalEnv, GimbalVectorEnv
from gimbal_sim.env.same_step import SameStepBatch
from gimbal_sim.validation import SpecError

EXACT = {"scenario": "vibration", "sensors": "ideal", "filter": "passthrough"}


def test_the_environments_share_their_spaces_and_time_limit():
    single = GimbalEnv(**EXACT, action_mode="torque")
    vector = GimbalVectorEnv(num_envs=2, **EXACT, action_mode="torque")
    batch = SameStepBatch(2, **EXACT, action_mode="torque")
    assert single.observation_space == vector.single_observation_space
    assert single.action_space == vector.single_action_space
    assert (batch.high == vector.single_observation_space.high).all()
    # the scenario's duration over the step period, as registration counts it
    expected = round(single.scenario.duration * single.scenario.control_rate)
    assert vector.max_episode_steps == batch.max_episode_steps == expected


@pytest.mark.parametrize(
    ("bad", "named"),
    [
        ({"num_envs": 0}, "num_envs = 0"),
        ({"num_envs": 2.5}, "num_envs = 2.5"),
        ({"num_envs": 2, "max_episode_steps": -3}, "max_episode_steps = -3"),
        ({"num_envs": 2, "max_episode_steps": 10, "scenario": "nope"}, "nope"),
    ],
)
def test_both_batches_refuse_the_same_input_with_the_same_message(bad, named):
    messages = []
    for make in (GimbalVectorEnv, SameStepBatch):
        with pytest.raises(SpecError) as caught:
            make(**{**EXACT, **bad})
        messages.append(str(caught.value))
    assert messages[0] == messages[1] and named in messages[0], messages


def test_a_single_environment_refuses_a_time_limit_of_its_own():
    """Its time limit is ``gymnasium.make``'s wrapper: the argument is not its."""
    with pytest.raises(SpecError, match=r"unknown argument.*max_episode_steps"):
        GimbalEnv(max_episode_steps=5, **EXACT)
