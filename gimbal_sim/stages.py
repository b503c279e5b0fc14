"""The stage contracts: what each stage of the closed loop receives and returns.

One control tick of :class:`~gimbal_sim.loop.ClosedLoop`::

    carrier profile ──► plant (MuJoCo) ──► sensors ──► filter ──► controller ──► motors
       Profile            PlantTruth      Measurement  Estimate    torque (B, 2)

Every stage is batch-first: it serves B gimbals at once, arrays shaped
``(B, ...)``, and a partial ``reset(..., indices=...)`` restarts only the
listed gimbals, leaving the others exactly as they were. Each protocol below
is the minimum the loop calls; anything more a stage offers (a ``run`` over a
record, a ``spec``) is its own business. Write a stage against these
protocols alone and it plugs in by instance, by class or by dotted path
(``type = "my_package.my_module:MyFilter"`` in a scenario TOML); check it with
:func:`gimbal_sim.testing.check_filter` or
:func:`~gimbal_sim.testing.check_controller`.

Resets come in two forms, by what the stage needs:

================  ======================================  ==========================
stage             reset                                   step
================  ======================================  ==========================
:class:`Profile`  ``reset(batch, rng, indices=None)``     ``evaluate(time)`` → (p, v, a)
:class:`Sensors`  ``reset(batch, rng, indices=None)``     ``step(truth)`` → Measurement
:class:`Filter`   ``reset(batch, dt, indices=None)``      ``step(measurement)`` → Estimate
:class:`Controller` ``reset(batch, dt, indices=None)``    ``step(command, estimate,
                                                          measurement)`` → torque
================  ======================================  ==========================

The random stages get a :class:`numpy.random.Generator` (all their draws come
from it, so the same seed gives the same run bit for bit); the deterministic
ones get the control period ``dt`` (s). What a filter or controller knows of
the hardware (the accelerometer pair distance, the axis inertia) is its own
configuration, given when it is built, never read from the simulated truth.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from gimbal_sim.signals import Estimate, Measurement, PlantTruth

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Position, velocity and acceleration of a profile's channels."""


def protocol_methods(protocol: type) -> tuple[str, ...]:
    """The methods a stage protocol demands (``("reset", "step")`` for :class:`Filter`)."""
    return tuple(
        name for name, value in vars(protocol).items() if callable(value) and name[0] != "_"
    )


@runtime_checkable
class Profile(Protocol):
    """A prescribed motion: the carrier's six channels, or the two axes' rate command.

    ``reset(batch, rng, indices=None)`` draws a new realisation (random
    phases, a vibration's spectrum) for all B gimbals or only ``indices``.
    ``evaluate(time)`` takes each gimbal's time since its reset, shape (B,)
    (s), and returns position, velocity and acceleration, each (B, C): for the
    carrier C = 6 in :data:`~gimbal_sim.signals.CARRIER_CHANNELS` order
    (m and rad, and their first two derivatives); for a rate command C = 2
    (azimuth, elevation), the "position" being the commanded rate (rad/s).

    After any full reset, ``reset(B, g, indices=np.array([i]))`` gives element
    i exactly the realisation that ``reset(1, g)`` gives a single element — its
    reset-time draws (turn-on biases, ramp signs, initial states, sinusoid
    phases) and every sample its later ``step`` calls produce — bit for bit,
    whatever the other elements are doing, and at whatever tick the partial
    reset happens (e.g. in the middle of a noise block). Several indices in one
    call: g is drawn from exactly as by a full ``reset(len(indices), g)``, and
    element ``indices[k]`` gets what element k of that reset gets.

    For a profile, ``step`` means ``evaluate`` at the element's time since its reset.
    """

    def reset(
        self, batch: int, rng: np.random.Generator, indices: np.ndarray | None = None
    ) -> None: ...

    def evaluate(self, time: np.ndarray) -> Triple: ...


@runtime_checkable
class Sensors(Protocol):
    """Turns the plant's truth into what the sensors report; called every physics step.

    ``step(truth)`` receives a :class:`~gimbal_sim.signals.PlantTruth` of B
    gimbals and returns a :class:`~gimbal_sim.signals.Measurement`: the gyro
    (B, 3) in rad/s, the pair accelerometers (B, 2, 2) in m/s², the encoders
    (B, 2) in rad. All noise is drawn from the Generator given to ``reset``,
    under the partial-reset contract written in :class:`Profile`.
    """

    def reset(
        self, batch: int, rng: np.random.Generator, indices: np.ndarray | None = None
    ) -> None: ...

    def step(self, truth: PlantTruth) -> Measurement: ...


@runtime_checkable
class Filter(Protocol):
    """Estimates the axis rates (and more) from the measurements; once per control tick.

    ``reset(batch, dt, indices=None)`` starts B gimbals sampled every ``dt``
    seconds, or restarts only ``indices`` (``batch`` and ``dt`` then those of
    the last full reset). ``step(measurement)`` receives the
    :class:`~gimbal_sim.signals.Measurement` of the tick and returns an
    :class:`~gimbal_sim.signals.Estimate` whose ``rate`` (B, 2) (rad/s;
    azimuth, elevation) the controller uses; the other fields are optional.
    """

    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None: ...

    def step(self, measurement: Measurement) -> Estimate: ...


@runtime_checkable
class Controller(Protocol):
    """Turns the rate command and the filter's estimate into motor torque; once per tick.

    ``reset(batch, dt, indices=None)`` as for :class:`Filter`.
    ``step(command, estimate, measurement)`` receives the rate command (B, 2)
    (rad/s; azimuth, elevation), the tick's :class:`~gimbal_sim.signals.Estimate`
    and :class:`~gimbal_sim.signals.Measurement` (for the encoders), and
    returns the torque command (B, 2) in N·m, applied during the next tick.
    """

    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None: ...

    def step(
        self, command: np.ndarray, estimate: Estimate, measurement: Measurement
    ) -> np.ndarray: ...
