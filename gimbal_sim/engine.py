"""The general tick engine of :class:`~gimbal_sim.loop.ClosedLoop`: one control tick as
the stages' own ``step`` one after another, in the order and with the timing of
:mod:`gimbal_sim.loop` (its docstring, Timing), for any stages that keep the protocols
of :mod:`gimbal_sim.stages`.

It is a :class:`~gimbal_sim.loop.TickEngine`, the loop's default, loaded by its dotted
path (:data:`~gimbal_sim.loop.GENERAL_ENGINE`) as the compiled one is, because an
engine builds on the loop, not the other way round.
"""

from __future__ import annotations

import numpy as np

from gimbal_sim.loop import ClosedLoop, Tick
from gimbal_sim.plant.gimbal_plant import SimulationDiverged
from gimbal_sim.signals import Estimate, Measurement, PlantTruth


class GeneralTick:
    """The general tick engine: the stages' own ``step``, one after another (the
    loop's docstring), for any stages that keep the protocols of :mod:`gimbal_sim.stages`.

    A compiled engine (:class:`gimbal_sim.fused.FusedTick`) builds on it and hands
    back to it what its kernels do not handle: a whole tick (:meth:`step`), the
    rest of its physics steps (:meth:`physics`), or the end of one after its
    own physics and sensors (:meth:`check_divergence`, :meth:`finish`).

    Attributes
    ----------
    torque_command : ndarray, shape (B, 2)
        The last tick's torque commands (N·m): what the motors get from the
        next tick on unless the caller gives its own.
    held : ndarray, shape (B, 2)
        The torque acting over a tick's first n − 1 physics steps (:mod:`gimbal_sim.loop`,
        Timing).
    """

    def __init__(self, loop: ClosedLoop) -> None:
        self.loop = loop
        self.torque_command = np.zeros((0, 2))
        self.held = np.zeros((0, 2))

    def reset(self, batch: int, indices: np.ndarray | None) -> None:
        """Zero the reset gimbals' torques (all, reallocated, for ``indices`` None)."""
        if indices is None:
            self.torque_command = np.zeros((batch, 2))
            self.held = np.zeros((batch, 2))
            return
        self.torque_command[indices] = 0.0
        self.held[indices] = 0.0

    def step(self, torque: np.ndarray | None, rate_offset: np.ndarray | None) -> Tick:
        """One tick through the stages' own code (:meth:`~gimbal_sim.loop.ClosedLoop.step`)."""
        applied = self.torque_command if torque is None else torque
        truth, measurement = self.physics(applied, 0)
        return self.finish(truth, measurement, self.loop.filter.step(measurement), rate_offset)

    def physics(
        self, applied: np.ndarray, start: int, last: tuple[PlantTruth, Measurement] | None = None
    ) -> tuple[PlantTruth, Measurement]:
        """A tick's physics steps from number ``start`` on (0 … n − 1), each followed by the
        sensors; the truth and measurement of the last (``last``: those of step
        ``start`` − 1, when no step is left).

        ``applied`` (B, 2) N·m acts from the last step on (:mod:`gimbal_sim.loop`, Timing);
        the steps before it hold :attr:`held`, which then becomes ``applied``. A
        compiled engine resumes here where its kernels stop within a tick.
        """
        loop = self.loop
        substeps = loop.substeps
        for step in range(start, substeps):
            held = applied if step == substeps - 1 else self.held
            truth = loop.plant.step(held, loop.carrier.evaluate(loop.plant.time))
            self.check_divergence(truth)
            last = truth, loop.sensors.step(truth)
        if substeps > 1:  # at one physics step a tick nothing is held over
            # a copy: a partial reset zeroes rows of it in place, and ``applied`` may be
            # a returned Tick's torque_command or the caller's array
            self.held = applied.copy()
        return last

    def check_divergence(self, truth: PlantTruth) -> None:
        """Raise :class:`~gimbal_sim.plant.gimbal_plant.SimulationDiverged` if a gimbal
        diverged and the policy says so."""
        loop = self.loop
        diverged = loop.plant.diverged
        if loop.spec.on_divergence == "raise" and diverged.any():
            which = np.flatnonzero(diverged).tolist()
            raise SimulationDiverged(
                f"gimbal(s) {which} diverged at t = {truth.time[which]} s; the model or "
                "the commands are unstable at this time step"
            )

    def finish(
        self,
        truth: PlantTruth,
        measurement: Measurement,
        estimate: Estimate,
        rate_offset: np.ndarray | None,
    ) -> Tick:
        """The end of a tick after the filter: command, controller (the diverged gimbals'
        inputs zeroed and outputs zero), the :class:`~gimbal_sim.loop.Tick`."""
        loop = self.loop
        diverged = loop.plant.diverged
        command = (
            np.zeros((loop.batch, 2))
            if loop.command is None
            else loop.command.evaluate(truth.time)[0]
        )
        if rate_offset is not None:
            command = command + rate_offset
        if diverged.any():
            self.torque_command = self._frozen_controller_step(
                diverged, command, estimate, measurement
            )
        else:
            self.torque_command = loop.controller.step(command, estimate, measurement)
        return Tick(truth, measurement, estimate, command, self.torque_command)

    def _frozen_controller_step(
        self,
        diverged: np.ndarray,
        command: np.ndarray,
        estimate: Estimate,
        measurement: Measurement,
    ) -> np.ndarray:
        """The controller's step with the diverged gimbals' inputs zeroed and outputs zero."""
        keep = ~diverged[:, None]
        torque = self.loop.controller.step(
            np.where(keep, command, 0.0),
            Estimate(rate=np.where(keep, estimate.rate, 0.0)),
            Measurement(
                time=measurement.time,
                gyro=np.where(keep, measurement.gyro, 0.0),
                accel_pairs=np.where(keep[:, :, None], measurement.accel_pairs, 0.0),
                encoder=np.where(keep, measurement.encoder, 0.0),
            ),
        )
        return np.where(keep, torque, 0.0)
