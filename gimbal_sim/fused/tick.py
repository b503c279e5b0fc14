"""One control tick of the shipped stages through compiled kernels (:mod:`gimbal_sim.fused`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gimbal_sim.control.rate import RateController
from gimbal_sim.control.shaping import TorqueShaping
from gimbal_sim.filters.kalman.filter import FusionKalmanFilter
from gimbal_sim.fused.composed import after_physics, before_physics, sense
from gimbal_sim.fused.stage_arrays import (
    LiveProfileArrays,
    SuiteBridge,
    kalman_ages,
    kalman_arrays,
    kalman_ticked,
    other_component,
    rate_arrays,
    zero_profile_arrays,
)
from gimbal_sim.kernels import NONFINITE_CONTROLLER_INPUT, NONFINITE_MEASUREMENT, OK, UNSTABLE
from gimbal_sim.loop import ClosedLoop, GeneralTick, Tick
from gimbal_sim.plant.gimbal_plant import GimbalPlant, PlantKernelState
from gimbal_sim.plant.truth import TruthRows
from gimbal_sim.profiles.base import Profile
from gimbal_sim.sensors.models import AccelerometerModel, GyroModel
from gimbal_sim.sensors.suite import SensorSuite
from gimbal_sim.signals import Estimate, Measurement, PlantTruth
from gimbal_sim.validation import SpecError

_STAGE_NAMES = ("plant", "sensors", "filter", "controller", "carrier", "command")


class FusedRefusal(SpecError):
    """``fused = True`` with a loop the kernels do not implement; ``reason`` says what.

    :meth:`naming` rewords it with the stage names the user wrote (a scenario
    knows them; the loop has only the built classes).
    """

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(
            f"fused = True is refused: {reason}. The fused tick takes only the shipped "
            "stages and options its kernels implement (gimbal_sim.fused.FusedTick."
            "supports); allowed: fused = false, the general path, for anything else"
        )

    def naming(self, names: dict[str, str]) -> FusedRefusal:
        """The same refusal naming the stage as given: ``controller 'pi_dob' (class ...)``."""
        kind, _, built = self.reason.partition(" ")
        if kind not in names or not built:
            return self
        return FusedRefusal(f"{kind} {names[kind]!r} (class {built})")


class FusedTick(GeneralTick):
    """The tick engine (:class:`~gimbal_sim.loop.TickEngine`) of compiled kernels.

    A loop built with ``LoopSpec(fused=True)`` makes one and steps through
    it. It returns the same :class:`~gimbal_sim.loop.Tick` and leaves every
    stage as the general engine (:class:`~gimbal_sim.loop.GeneralTick`), which
    it hands back to for what its kernels do not handle, would, to the tolerance
    ``tests/test_fused.py`` states (operations that differ in the last bit:
    libm's sin, cos, asin and atan2 against NumPy's SIMD ones, sequential sums
    against BLAS's small products; with those swapped, bit for bit).

    Parameters
    ----------
    loop : ClosedLoop
        Its stages must pass :meth:`supports`.
    """

    def __init__(self, loop: ClosedLoop) -> None:
        reason = self.refusal(loop)
        if reason is not None:
            raise FusedRefusal(reason)
        super().__init__(loop)
        self._stages = tuple(getattr(loop, name) for name in _STAGE_NAMES)
        self._suite = SuiteBridge(loop.sensors, loop.plant.columns)
        self._zero_command = zero_profile_arrays(2)
        self._carrier = LiveProfileArrays(loop.carrier)
        self._command = None if loop.command is None else LiveProfileArrays(loop.command)
        self._no_offset = np.empty((0, 2))
        self._no_gain = np.empty((0, 0))
        self._age_range = np.zeros(2, dtype=np.int64)
        self._fields: tuple | None = None
        self._gain: tuple | None = None

    # -- what the kernels implement ---------------------------------------------------

    @staticmethod
    def refusal(loop: ClosedLoop) -> str | None:
        """Why :meth:`supports` refuses ``loop`` (None when it accepts it)."""
        if type(loop.plant) is not GimbalPlant:
            return f"plant {type(loop.plant).__name__}"
        columns = loop.plant.columns
        for name, width in (
            ("imu_gyro", 3),
            ("imu_accelerometer", 3),
            ("pairs", 12),
            ("joint_angle", 2),
            ("axes", 9),
            ("angacc", 3),
        ):
            cols = columns[name]
            if not isinstance(cols, slice) or cols.stop - cols.start != width:
                return f"sensordata columns of {name} not contiguous"
        for name, profile, width in (("carrier", loop.carrier, 6), ("command", loop.command, 2)):
            if profile is None and name == "command":
                continue
            if type(profile) is not Profile or len(profile.channels) != width:
                return f"{name} {type(profile).__name__} (a Profile of sine components needed)"
            other = other_component(profile)
            if other is not None:
                return f"{name} component {other} (not a sine sum)"
        suite = loop.sensors
        if type(suite) is not SensorSuite:
            return f"sensors {type(suite).__name__}"
        for model, kind in ((suite.gyro, GyroModel), (suite.accelerometers, AccelerometerModel)):
            spec = model.spec
            if type(model) is not kind:
                return f"sensor model {type(model).__name__}"
            if model.check_rate(suite.physics_rate) != 1:
                return f"{kind.__name__} decimates (output_rate {spec.output_rate} Hz)"
            if spec.delay > 0:
                return f"{kind.__name__} delay {spec.delay} s"
            if spec.quantization > 0:
                return f"{kind.__name__} angle quantization {spec.quantization}"
        if type(loop.filter) is not FusionKalmanFilter:
            return f"filter {type(loop.filter).__name__}"
        if isinstance(loop.controller, TorqueShaping):
            return "torque shaping ([[controller.shaping]])"
        if type(loop.controller) is not RateController:
            return f"controller {type(loop.controller).__name__}"
        return None

    @classmethod
    def supports(cls, loop: ClosedLoop) -> bool:
        """True if every stage of ``loop`` is a shipped type with options the kernels implement.

        Profiles (carrier and command) of sine-sum components only (``sine``,
        ``multisine``, ``random_vibration``); a :class:`SensorSuite` whose gyro
        and accelerometer have decimation 1, no delay, no angle quantization
        (any Butterworth bandwidth, range, LSB, bias, ramp, misalignment,
        g-sensitivity); the :class:`FusionKalmanFilter`; the
        :class:`RateController` (PI or PID, every anti-windup mode, secant
        compensation or not); any :class:`GimbalPlant` (its own kernels: any
        number of physics steps per tick, drive, friction, structural modes).
        Everything else runs on the general path.
        """
        return cls.refusal(loop) is None

    # -- the tick ----------------------------------------------------------------------

    def step(self, torque: np.ndarray | None, rate_offset: np.ndarray | None) -> Tick:
        """One tick (:meth:`ClosedLoop.step`): the kernels around each physics step, or the
        general engine from where they hand over."""
        loop = self.loop
        if any(getattr(loop, n) is not s for n, s in zip(_STAGE_NAMES, self._stages, strict=True)):
            self._refuse_replaced()
        plant, substeps = loop.plant, loop.substeps
        state = plant.kernel_state()
        applied = self.torque_command if torque is None else torque
        last = None
        for step in range(substeps):
            held = applied if step == substeps - 1 else self.held
            self._suite.draw()
            age = kalman_ages(loop.filter)
            if before_physics(state, self._carrier.get(), held, age, self._age_range) != OK:
                return self._general_from(step, applied, rate_offset, last)
            plant.step_gimbals()
            if step == substeps - 1:
                break
            outputs = plant.outputs()
            truth, out = self._rows(state, outputs[0])
            sensors = self._suite.layout, *self._suite.arrays()
            if sense(state, *outputs, truth, *sensors, out) != OK:
                return self._general_from(step + 1, applied, rate_offset, self._unstable())
            self._suite.ticked()
            last = self._measured(truth, out)
        if substeps > 1:
            self.held = applied.copy()
        return self._after_physics(state, rate_offset)

    def _rows(self, state: PlantKernelState, sensordata: np.ndarray) -> tuple[TruthRows, _Outputs]:
        """Fresh arrays for a physics step's truth (``sensordata`` (B, n) its outputs) and
        the tick's outputs."""
        batch, width = sensordata.shape
        fields = len(self.loop.filter.layout.fields)
        return TruthRows.empty(batch, width, state.acc_dofs.size), _Outputs.empty(
            batch, 2 * fields
        )

    def _measured(self, truth: TruthRows, out: _Outputs) -> tuple[PlantTruth, Measurement]:
        """The truth and the measurement the kernels wrote, as the stages return them."""
        measurement = Measurement(
            time=truth.time.copy(), gyro=out.gyro, accel_pairs=out.pairs, encoder=out.encoder
        )
        return truth.truth(self.loop.plant.columns), measurement

    def _unstable(self) -> tuple[PlantTruth, Measurement]:
        """A physics step the kernels found unstable, ended by the stages' own code: the
        plant marks the divergence, the sensors measure."""
        loop = self.loop
        truth = loop.plant.finish_step(loop.plant.time)
        self.check_divergence(truth)
        return truth, loop.sensors.step(truth)

    def _general_from(
        self,
        step: int,
        applied: np.ndarray,
        offset: np.ndarray | None,
        last: tuple[PlantTruth, Measurement] | None,
    ) -> Tick:
        """The rest of the tick from physics step ``step`` through the general engine."""
        truth, measurement = self.physics(applied, step, last)
        return self.finish(truth, measurement, self.loop.filter.step(measurement), offset)

    def _after_physics(self, state: PlantKernelState, offset: np.ndarray | None) -> Tick:
        """The kernels after the last physics step
        (:func:`~gimbal_sim.fused.composed.after_physics`) and the tick they give, or the
        general engine's end of it."""
        loop = self.loop
        plant, filt = loop.plant, loop.filter
        outputs = plant.outputs()
        truth, out = self._rows(state, outputs[0])
        kalman = kalman_arrays(filt, int(self._age_range[1]), self._frozen_gain(filt))
        status = after_physics(
            state,
            *outputs,
            truth,
            self._suite.layout,
            *self._suite.arrays(),
            kalman,
            self._zero_command if self._command is None else self._command.get(),
            self._no_offset if offset is None else offset,
            rate_arrays(loop.controller),
            out,
        )
        if status == UNSTABLE:
            truth, measurement = self._unstable()
            return self.finish(truth, measurement, filt.step(measurement), offset)
        self._suite.ticked()
        plant_truth, measurement = self._measured(truth, out)
        if status == NONFINITE_MEASUREMENT:
            return self.finish(plant_truth, measurement, filt.step(measurement), offset)
        kalman_ticked(filt, int(self._age_range[0]))
        estimate = Estimate(
            rejected=out.rejected,
            **{name: out.estimate[:, columns] for name, columns in self._estimate_fields(filt)},
        )
        if status == NONFINITE_CONTROLLER_INPUT:
            return self.finish(plant_truth, measurement, estimate, offset)
        self.torque_command = out.torque
        return Tick(plant_truth, measurement, estimate, out.command, out.torque)

    def _refuse_replaced(self) -> None:
        name = next(
            n
            for n, stage in zip(_STAGE_NAMES, self._stages, strict=True)
            if getattr(self.loop, n) is not stage
        )
        raise SpecError(
            f"the loop's {name} was replaced after the fused loop was built, and the kernels "
            "run the stages checked then; build a new ClosedLoop with the new stage (it "
            "checks them again), or one with fused = False"
        )

    def _frozen_gain(self, filt: FusionKalmanFilter) -> np.ndarray:
        """K∞ as a C-ordered array (the DARE's is Fortran-ordered: another kernel compile)."""
        gain = filt.schedule.frozen_gain
        if gain is None:
            return self._no_gain
        if self._gain is None or self._gain[0] is not gain:
            self._gain = (gain, np.ascontiguousarray(gain))
        return self._gain[1]

    def _estimate_fields(self, filt: FusionKalmanFilter) -> list[tuple[str, slice]]:
        """(field, columns of the kernel's estimate) for each field the filter's model has."""
        fields = filt.layout.fields
        if self._fields is None or self._fields[0] is not fields:
            self._fields = (fields, [(n, slice(2 * f, 2 * f + 2)) for f, n in enumerate(fields)])
        return self._fields[1]


class _Outputs(NamedTuple):
    """What :func:`~gimbal_sim.fused.composed.after_physics` writes, (B, ...) each."""

    gyro: np.ndarray
    pairs: np.ndarray
    encoder: np.ndarray
    estimate: np.ndarray
    rejected: np.ndarray
    command: np.ndarray
    torque: np.ndarray

    @classmethod
    def empty(cls, batch: int, estimate: int) -> _Outputs:
        """Uninitialised outputs for ``batch`` gimbals and ``estimate`` estimate columns."""
        return cls(
            np.empty((batch, 3)),
            np.empty((batch, 2, 2)),
            np.empty((batch, 2)),
            np.empty((batch, estimate)),
            np.empty(batch, dtype=bool),
            np.empty((batch, 2)),
            np.empty((batch, 2)),
        )
