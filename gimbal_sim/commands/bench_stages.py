"""The stage rows of ``gimbal-sim bench``: every shipped sensor preset, controller and profile.

Each stage is timed alone through its public ``step`` (or ``evaluate``), on
the inputs of a tick of the default scenario at the same batch, so that the
slowest stage at batch 1 and at batch B is visible:

===========================  ==================================================
row                          what is timed, per control tick
===========================  ==================================================
``sensors (<preset>)``       :class:`~gimbal_sim.sensors.SensorSuite` of every
                             shipped preset: one physics tick of gyro and pairs
``controller (<type>)``      every :data:`~gimbal_sim.control.CONTROLLER_TYPES`
                             entry, with the default scenario's design values
``carrier (<scenario>)``     the carrier profile of every shipped scenario
``command (<scenario>)``     its rate command profile, where it has one
===========================  ==================================================

(Every shipped filter has its own rows, with filterpy beside the Kalman filter.)
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from gimbal_sim.commands.bench_timing import entry, timed
from gimbal_sim.control import CONTROLLER_TYPES
from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, load_scenario, shipped_scenarios
from gimbal_sim.sensors import SensorSuite, available_presets, load_preset


def stage_calls(batch: int, seed: int) -> dict[str, Callable[[], object]]:
    """Row name → a call of one stage step, ready to time."""
    scenario = load_scenario(DEFAULT_SCENARIO)
    loop = scenario.build()
    loop.reset(batch, np.random.default_rng(seed))
    tick = loop.step()
    calls: dict[str, Callable[[], object]] = {}
    physics_rate = 1.0 / loop.plant.timestep
    for name in available_presets():
        sensors = SensorSuite(load_preset(name), physics_rate)
        sensors.reset(batch, np.random.default_rng(seed))
        calls[f"sensors ({name})"] = lambda s=sensors: s.step(tick.truth)
    for name in CONTROLLER_TYPES:
        controller = scenario.with_stages(controller=name).build().controller
        controller.reset(batch, loop.dt)
        calls[f"controller ({name})"] = lambda c=controller: c.step(
            tick.command, tick.estimate, tick.measurement
        )
    time = tick.truth.time
    for name in shipped_scenarios():
        other = load_scenario(name).build()
        other.reset(batch, np.random.default_rng(seed))
        calls[f"carrier ({name})"] = lambda p=other.carrier: p.evaluate(time)
        if other.command is not None:
            calls[f"command ({name})"] = lambda p=other.command: p.evaluate(time)
    return calls


def bench_stages(batch: int, args: argparse.Namespace) -> list[dict]:
    """One entry per stage of :func:`stage_calls` at ``batch`` (regime ``"stage"``)."""
    ticks = min(args.ticks, max(20, 20000 // batch))
    rows = []
    for name, call in stage_calls(batch, args.seed).items():

        def run(n: int, call: Callable[[], object] = call) -> None:
            for _ in range(n):
                call()

        rows.append(entry(name, batch, "stage", timed(run, ticks, args.repeat), ticks))
    return rows
