"""The physics floors: a scenario's own physics replayed with nothing else around it.

The floors replay states and controls recorded from the closed loop
(:func:`scenario_physics`), so they do the constraint work the environment's
physics does (a model at rest steps faster):

- :func:`bare_mj_step`: a bare Python loop of ``mujoco.mj_step`` (setting
  ``ctrl``), the floor at one gimbal; at N, gimbal after gimbal on one thread
  (the plant steps a large batch on two, :mod:`gimbal_sim.plant.threads`);
- :func:`rollout_floor`: a persistent ``mujoco.rollout.Rollout`` on 2 threads
  replaying N gimbals one tick per call, the floor at N.
"""

from __future__ import annotations

import gymnasium
import mujoco
import numpy as np

from benchmarks.timing import warm_timed
from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, load_scenario

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
"""What a floor saves and restores of a gimbal's physics (``mj_getState``, ``mj_setState``)."""

Physics = tuple[mujoco.MjModel, np.ndarray, np.ndarray]
"""A model, initial states (B, nstate) and controls (B, steps, nu) to replay."""


def scenario_physics(batch: int, ticks: int, scenario: str = DEFAULT_SCENARIO) -> Physics:
    """A scenario's own physics (the default one's unless named): its model, the initial
    states (B, nstate) of ``batch`` gimbals after a reset and their controls (B, ticks, nu)
    over ``ticks`` loop ticks, recorded from the closed loop (untimed).

    The floors replay these, so they step what the environment steps (the
    same states, the same constraint work) without any of the simulator.
    """
    loop = load_scenario(scenario).build()
    loop.reset(batch, np.random.default_rng(0))
    model = loop.plant.model
    start = np.empty((batch, mujoco.mj_stateSize(model, STATE)))
    for row, data in zip(start, loop.plant.data, strict=True):
        mujoco.mj_getState(model, data, row, STATE)
    n = loop.substeps
    controls = np.empty((batch, ticks * n, model.nu))
    for k in range(ticks):
        loop.step()
        # the tick's control over each of its physics steps (the loop switches the motors'
        # at the tick's last step; the floor's cost does not depend on which value it holds)
        controls[:, k * n : (k + 1) * n] = np.array([data.ctrl for data in loop.plant.data])[
            :, None
        ]
    return model, start, controls


def resting_physics(env: gymnasium.Env, steps: int) -> Physics:
    """A Gymnasium MuJoCo environment's physics after its reset, with zero controls: what
    its ``env.step`` of a zero action steps."""
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    start = np.empty((1, mujoco.mj_stateSize(model, STATE)))
    mujoco.mj_getState(model, data, start[0], STATE)
    return model, start, np.zeros((1, steps, model.nu))


def bare_mj_step(physics: Physics, ticks: int, repeat: int) -> float:
    """A Python loop of ``mj_step`` (with its ``ctrl``) replaying :func:`scenario_physics`,
    gimbal after gimbal each tick on one thread: seconds per tick of the whole batch (the
    best one thread can do; the ``ctrl`` views are made once)."""
    model, start, controls = physics
    datas = [mujoco.MjData(model) for _ in start]
    gimbals = [(data, data.ctrl, rows) for data, rows in zip(datas, controls, strict=True)]
    step = mujoco.mj_step
    substeps = controls.shape[1] // ticks  # physics steps per loop tick

    def run(n: int) -> None:
        for data, state in zip(datas, start, strict=True):
            mujoco.mj_setState(model, data, state, STATE)
        for k in range(n * substeps):
            for data, ctrl, rows in gimbals:
                ctrl[:] = rows[k]
                step(model, data)

    return warm_timed(run, ticks, repeat)


def rollout_floor(physics: Physics, ticks: int, repeat: int) -> float:
    """Seconds per tick of a persistent ``Rollout`` (2 threads) stepping the batch of
    :func:`scenario_physics` one tick per call, as a closed loop would have to."""
    from mujoco import rollout

    model, start, controls = physics
    threads = 2
    datas = [mujoco.MjData(model) for _ in range(threads)]  # one per thread
    models = [model] * len(start)
    substeps = controls.shape[1] // ticks  # physics steps per loop tick
    with rollout.Rollout(nthread=threads) as runner:

        def run(n: int) -> None:
            state = start
            for k in range(n):
                tick = controls[:, k * substeps : (k + 1) * substeps]
                state = runner.rollout(models, datas, state, tick)[0][:, -1]

        return warm_timed(run, ticks, repeat)
