"""Per-gimbal input of a vector environment: a wrong length names the key and the length.

Reset options (``controller_parameters``), seeds and the randomization ranges
are refused with a :class:`SpecError` that names what was given and what is
expected, never NumPy's broadcast error or a TypeError from inside.
"""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_sim.env.vector_env import GimbalVectorEnv
from gimbal_sim.limits import MAX_SEED
from gimbal_sim.scenario.task_spec import Randomization
from gimbal_sim.validation import SpecError, per_gimbal

N = 3


@pytest.fixture(scope="module")
def env():
    vector = GimbalVectorEnv(num_envs=N, scenario="sway")
    yield vector
    vector.close()


@pytest.mark.parametrize(
    "value",
    [[1.0, 2.0], [1.0] * (N + 1), [[1.0] * N], np.ones((N, 1)), "x", None, [1.0, "2", 3.0], []],
)
def test_a_controller_parameter_of_the_wrong_shape_names_the_key(env, value):
    with pytest.raises(SpecError) as caught:
        env.reset(seed=0, options={"controller_parameters": {"kp_azimuth": value}})
    text = str(caught.value)
    assert "kp_azimuth" in text and "broadcast" not in text, text
    if isinstance(value, list | np.ndarray) and np.asarray(value, dtype=object).size > 1:
        assert f"one per gimbal ({N} values)" in text or "not a number" in text, text


def test_a_number_or_one_value_per_gimbal_is_taken(env):
    for value in (1.2, np.float32(1.2), [0.9, 1.2, 1.5], np.array([0.9, 1.2, 1.5])):
        env.reset(seed=0, options={"controller_parameters": {"kp_azimuth": value}})


@pytest.mark.parametrize(
    ("seed", "named"),
    [
        (-1, "seed = -1"),
        (MAX_SEED, f"[0, {MAX_SEED - (N - 1)}]"),  # gimbal 2 would get MAX_SEED + 2
        (2**70, "seed = "),
        (1.5, "seed = 1.5"),
        (True, "seed = True"),
        ("7", "seed = '7'"),
        ([0, 1], "2 entries"),
        ([0, 1, -5], "seed[2] = -5"),
        ([0, 1, 2.0], "seed[2] = 2.0"),
    ],
)
def test_a_bad_seed_is_named(env, seed, named):
    with pytest.raises(SpecError) as caught:
        env.reset(seed=seed)
    assert named in str(caught.value), str(caught.value)


def test_per_gimbal_against_numpy():
    np.testing.assert_array_equal(per_gimbal("k", 2, 4), np.full(4, 2.0))
    np.testing.assert_array_equal(per_gimbal("k", [1, 2, 3], 3), np.array([1.0, 2.0, 3.0]))
    with pytest.raises(SpecError, match=r"k has shape \(2,\); allowed: .*\(1 value\)"):
        per_gimbal("k", [1, 2], 1)


def test_a_randomization_range_that_is_not_a_pair_names_the_key():
    for value in (1.0, [0.9], [0.9, 1.0, 1.1], "0.9:1.1"):
        with pytest.raises(SpecError, match=r"inertia = .*a range \[low, high\]"):
            Randomization(inertia=value)
