"""The physics of a batch on several threads (gimbal_sim.plant.threads)."""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_sim.plant.gimbal_plant import GimbalPlant
from gimbal_sim.plant.threads import PARALLEL_BATCH
from gimbal_sim.validation import SpecError


def run(threads: int, batch: int, steps: int = 40) -> np.ndarray:
    """The sensordata of every step of ``batch`` gimbals driven by different torques and a
    swaying carrier, on ``threads`` threads."""
    plant = GimbalPlant()
    plant.physics_threads = threads
    # each gimbal's inputs depend on its row only, so that row 0 of any batch is one run
    row = np.arange(batch)[:, None] + np.array([0.0, 0.5])
    plant.reset(batch, joint_angle=0.3 * np.sin(row))
    torque = 0.2 * np.cos(row)
    rows = []
    for k in range(steps):
        t = plant.time[:, None]
        phase = 2 * np.pi * 2.0 * t + np.arange(6)
        reference = (0.01 * np.sin(phase), 0.1 * np.cos(phase), -np.sin(phase))
        truth = plant.step(torque * np.cos(0.1 * k), reference)
        rows.append(np.concatenate([truth.imu_rate, truth.joint_angle, truth.motor_torque], 1))
    return np.stack(rows)


def test_threads_give_the_one_thread_result_bit_for_bit():
    # a batch the pool splits into parts of unequal length, each data stepped by one thread
    batch = 2 * PARALLEL_BATCH + 3
    one = run(1, batch)
    np.testing.assert_array_equal(run(2, batch), one)
    np.testing.assert_array_equal(run(3, batch), one)
    # and each gimbal as it runs alone
    np.testing.assert_array_equal(run(2, 1)[:, 0], one[:, 0])


@pytest.mark.parametrize("value", [0, -1, 1.5, "2x", True, None])
def test_a_thread_count_that_is_not_a_whole_number_above_zero_is_refused(value):
    plant = GimbalPlant()
    with pytest.raises(SpecError, match=r"physics_threads = .*whole number of threads ≥ 1"):
        plant.physics_threads = value


def test_the_environment_variable_is_checked(monkeypatch):
    monkeypatch.setenv("GIMBAL_SIM_PHYSICS_THREADS", "two")
    with pytest.raises(SpecError, match="GIMBAL_SIM_PHYSICS_THREADS = 'two'"):
        GimbalPlant()
    monkeypatch.setenv("GIMBAL_SIM_PHYSICS_THREADS", "3")
    assert GimbalPlant().physics_threads == 3
