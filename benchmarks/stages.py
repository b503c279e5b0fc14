"""The stage rows: a closed-loop tick of the default scenario and each of its stages, then
every shipped sensor preset, controller and profile.

:func:`bench_loop` times a whole ``ClosedLoop.step`` of the default scenario
and each of its stages (plant, sensors, filter, controller, carrier motion),
each by its own ``step`` or ``evaluate``. :func:`bench_stages` times each
stage below alone through its public ``step`` (or ``evaluate``), on the
inputs of a tick of the default scenario at the same batch, so that the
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

from benchmarks.timing import entry, repeated, timed
from gimbal_sim.control import CONTROLLER_TYPES
from gimbal_sim.scenario.loader import DEFAULT_SCENARIO, load_scenario, shipped_scenarios
from gimbal_sim.sensors import SensorSuite, available_presets, load_preset


def stage_ticks(batch: int, args: argparse.Namespace) -> int:
    """Ticks per timed block of a stage row: ``--ticks``, fewer at large batches (at least
    20), so that a block steps about 20 000 gimbal-ticks at most."""
    return min(args.ticks, max(20, 20000 // batch))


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
    ticks = stage_ticks(batch, args)
    return [
        entry(name, batch, "stage", timed(repeated(call), ticks, args.repeat), ticks)
        for name, call in stage_calls(batch, args.seed).items()
    ]


def bench_loop(batch: int, args: argparse.Namespace) -> list[dict]:
    """The closed loop of the shipped default scenario: a whole tick, then each stage.

    The filter is first stepped untimed for as many ticks as the timed rows
    step it, then the loop is reset: a lazily built table (the Kalman gain
    schedule, kept across full resets) is then ready, so the rows show the
    steady cost of an episode after the first.
    """
    loop = load_scenario(DEFAULT_SCENARIO).build()
    ticks = stage_ticks(batch, args)
    loop.reset(batch, np.random.default_rng(args.seed))
    warm = loop.step().measurement
    for _ in range(2 * args.repeat * ticks + 1):  # "loop tick" and "  filter" both step it
        loop.filter.step(warm)
    loop.reset(batch, np.random.default_rng(args.seed))
    tick = loop.step()
    still = np.zeros((batch, 2))
    stages = {
        "loop tick": loop.step,
        "  plant step": lambda: loop.plant.step(still, loop.carrier.evaluate(loop.plant.time)),
        "  sensors": lambda: loop.sensors.step(tick.truth),
        "  filter": lambda: loop.filter.step(tick.measurement),
        "  controller": lambda: loop.controller.step(
            tick.command, tick.estimate, tick.measurement
        ),
        "  carrier motion": lambda: loop.carrier.evaluate(tick.truth.time),
    }
    return [
        entry(name, batch, DEFAULT_SCENARIO, timed(repeated(call), ticks, args.repeat), ticks)
        for name, call in stages.items()
    ]
