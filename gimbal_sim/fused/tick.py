"""One control tick of the shipped stages through compiled kernels (:mod:`gimbal_sim.fused`)."""

from __future__ import annotations

import numpy as np

from gimbal_sim.control.rate import RateController
from gimbal_sim.control.shaping import TorqueShaping
from gimbal_sim.filters.kalman.filter import FusionKalmanFilter
from gimbal_sim.filters.kalman.model import CANDIDATE_ROW
from gimbal_sim.filters.kalman.schedule import GainSchedule
from gimbal_sim.fused import _numba
from gimbal_sim.fused.stage_arrays import (
    SINE_COMPONENTS,
    LiveProfileArrays,
    noise_buffer,
    sensor_constants,
    zero_profile_arrays,
)
from gimbal_sim.loop import ClosedLoop, Tick
from gimbal_sim.plant.compliance import mode_dofs
from gimbal_sim.plant.gimbal_plant import _INSTABILITY, GimbalPlant
from gimbal_sim.plant.truth import assemble_truth, plant_truth
from gimbal_sim.profiles.base import Profile
from gimbal_sim.sensors.models import AccelerometerModel, GyroModel
from gimbal_sim.sensors.suite import SensorSuite
from gimbal_sim.signals import AXES, Estimate, Measurement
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


class FusedTick:
    """One control tick of a :class:`~gimbal_sim.loop.ClosedLoop` through compiled kernels.

    A loop built with ``LoopSpec(fused=True)`` makes one and steps through
    it. It returns the same :class:`~gimbal_sim.loop.Tick` and leaves every
    stage as the general path (:meth:`ClosedLoop.general_step
    <gimbal_sim.loop.ClosedLoop.general_step>`) would, to the tolerance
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
        self.loop = loop
        self._stages = tuple(getattr(loop, name) for name in _STAGE_NAMES)
        self._k = _numba.kernels("_kernels")
        plant = loop.plant
        columns = plant._columns
        self._servo_columns = np.arange(plant.model.nu)[plant._servo_columns]
        self._motor_columns = np.arange(plant.model.nu)[plant._motor_columns]
        self._gyro_columns = np.array(
            [columns["imu_gyro"].start, columns["imu_accelerometer"].start]
        )
        self._pair_start = columns["pairs"].start
        self._encoder_start = columns["joint_angle"].start
        controller = loop.controller
        spec = controller.spec
        self._anti_windup = self._k.ANTI_WINDUP_CODES[spec.anti_windup]
        self._secant_limit = spec.secant_elevation_limit if spec.secant_compensation else 0.0
        suite = loop.sensors
        self._pair_offset = np.empty((0, 3)) if suite._pair_offset is None else suite._pair_offset
        self._gyro_g_sensitivity = (
            np.empty((0, 0)) if suite.gyro._g_matrix is None else suite.gyro._g_matrix
        )
        self._truth_columns = np.array([columns["axes"].start, columns["angacc"].start])
        self._derivative_on_error = spec.derivative_on == "error"
        self._zero_command = zero_profile_arrays(2)
        self._carrier = LiveProfileArrays(loop.carrier)
        self._command = None if loop.command is None else LiveProfileArrays(loop.command)
        self._no_offset = np.empty((0, 2))
        self._no_gain = np.empty((0, 0))
        self._age_range = np.zeros(2, dtype=np.int64)
        self._instability = np.array([_INSTABILITY.start, _INSTABILITY.stop], dtype=np.int64)
        self._constants: tuple | None = None
        self._live: tuple | None = None
        self._fields: tuple | None = None
        self._gain: tuple | None = None

    # -- what the kernels implement ---------------------------------------------------

    @staticmethod
    def refusal(loop: ClosedLoop) -> str | None:
        """Why :meth:`supports` refuses ``loop`` (None when it accepts it)."""
        if not _numba.numba_available():
            return "numba is not installed (pip install 'gimbal_sim[fast]')"
        if loop.substeps != 1:
            return f"{loop.substeps} physics steps per control tick (the kernels do 1)"
        if type(loop.plant) is not GimbalPlant:
            return f"plant {type(loop.plant).__name__}"
        if loop.plant.drive.is_dcmotor:
            # its voltage-mode command scaling and motor state are not in the kernels
            return "[plant] drive 'dcmotor'"
        modes = [AXES[i] for i, dof in enumerate(mode_dofs(loop.plant.model)) if dof >= 0]
        if modes:
            # the kernels were checked on the rigid model only
            return f"structural mode (resonance_hz) on {', '.join(modes)}"
        columns = loop.plant._columns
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
            for component, _ in profile._components:
                if type(component) not in SINE_COMPONENTS:
                    return f"{name} component {type(component).__name__} (not a sine sum)"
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
        compensation or not); one physics step per tick; numba installed.
        Everything else runs on the general path.
        """
        return cls.refusal(loop) is None

    # -- the tick ----------------------------------------------------------------------

    def _stage_constants(self) -> tuple:
        """What is fixed between full resets, refreshed when a reset replaced it."""
        loop = self.loop
        suite, filt = loop.sensors, loop.filter
        constants = self._constants
        # arrays every full reset replaces: a changed one means the constants may have too
        if (
            constants is not None
            and constants[0][0] is suite.gyro._zi
            and constants[0][1] is suite.accelerometers._zi
            and constants[0][2] is filt._at
        ):
            return constants
        layout = filt.layout
        z_columns = np.array(
            [CANDIDATE_ROW[row] for row in filt.model.measurements], dtype=np.int64
        )
        geometry = np.array([*layout.geometry.pair_distance, layout.geometry.gravity])
        self._constants = (
            (suite.gyro._zi, suite.accelerometers._zi, filt._at),
            sensor_constants(suite.gyro),
            sensor_constants(suite.accelerometers),
            z_columns,
            geometry,
        )
        return self._constants

    def _outputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The plant's sensordata, qacc and warning counters, (B, n) each: at batch 1 views
        of the live MjData arrays (made once per allocation, MjData never reallocates
        them), else a stack."""
        plant = self.loop.plant
        outputs = plant._outputs
        if len(outputs[0]) > 1:
            return plant._stacked_outputs()
        if self._live is None or self._live[0] is not outputs[0]:
            self._live = (outputs[0], *(views[0][None] for views in outputs))
        return self._live[1:]

    def step(
        self, torque: np.ndarray | None = None, rate_offset: np.ndarray | None = None
    ) -> Tick:
        """Advance one control tick; the arguments and the result as :meth:`ClosedLoop.step`."""
        loop = self.loop
        plant, suite, filt, controller = loop.plant, loop.sensors, loop.filter, loop.controller
        if (
            plant is not self._stages[0]
            or suite is not self._stages[1]
            or filt is not self._stages[2]
            or controller is not self._stages[3]
            or loop.carrier is not self._stages[4]
            or loop.command is not self._stages[5]
        ):
            self._refuse_replaced()
        gyro_model, accel_model = suite.gyro, suite.accelerometers
        gyro_noise, accel_noise = gyro_model._rate_noise, accel_model._rate_noise
        # a stream whose sample of this tick is not ready draws its next block, as its
        # take() would, in the general path's order: the gyro's, then the accelerometers'
        for stream in (gyro_noise, accel_noise):
            if stream is not None and stream._position >= stream._ready:
                stream._refill(stream._position + 1)
        applied = loop._torque if torque is None else loop._checked("torque", torque)
        offset = None if rate_offset is None else loop._checked("rate_offset", rate_offset)
        k = self._k
        time = plant._time
        status = k.before_physics(
            plant.diverged,
            filt._age,
            self._age_range,
            time,
            applied,
            self._carrier.get(),
            plant._ff_velocity,
            plant._ff_acceleration,
            plant._ff_offset,
            self._servo_columns,
            self._motor_columns,
            plant._ctrl,
        )
        if status != k.OK:
            return loop.general_step(torque, rate_offset)
        plant._step_gimbals()

        _, gyro_constants, accel_constants, z_columns, geometry = self._stage_constants()
        schedule = filt.schedule
        frozen = filt._frozen
        if not frozen and schedule.built_through < self._age_range[1]:
            schedule.ensure(int(self._age_range[1]))
        frozen_age = -1 if schedule.frozen_age is None else schedule.frozen_age
        batch = loop.batch
        sensordata, qacc, warnings = self._outputs()
        rows = np.empty(sensordata.shape)
        accelerations = np.empty((batch, plant._acc_dofs.size))
        angular_acceleration = np.empty((batch, 3))
        los_angles = np.empty((batch, 2))
        gyro = np.empty((batch, 3))
        pairs = np.empty((batch, 2, 2))
        encoder = np.empty((batch, 2))
        estimate = np.empty((batch, filt.layout._select.shape[1]))
        rejected = np.empty(batch, dtype=bool)
        command = np.empty((batch, 2))
        torque_out = np.empty((batch, 2))
        gyro_buffer, gyro_position = noise_buffer(gyro_noise, gyro_constants["silent"])
        accel_buffer, accel_position = noise_buffer(accel_noise, accel_constants["silent"])
        status = k.after_physics(
            sensordata,
            qacc,
            warnings,
            plant._warnings,
            self._instability,
            plant._acc_dofs,
            time,
            rows,
            accelerations,
            angular_acceleration,
            los_angles,
            self._truth_columns,
            self._gyro_columns,
            gyro_constants["matrix"],
            self._gyro_g_sensitivity,
            gyro_model._bias,
            gyro_model.turn_on_bias,
            gyro_buffer,
            gyro_position,
            gyro_constants["ramp"],
            gyro_model.tick,
            gyro_model.ramp_sign,
            gyro_constants["b"],
            gyro_constants["a"],
            gyro_model._zi,
            gyro_model._fresh,
            gyro_constants["zi_unit"],
            gyro_constants["limits"],
            self._pair_start,
            accel_constants["matrix"],
            self._pair_offset,
            accel_model._bias,
            accel_model.turn_on_bias,
            accel_buffer,
            accel_position,
            accel_constants["ramp"],
            accel_model.tick,
            accel_model.ramp_sign,
            accel_constants["b"],
            accel_constants["a"],
            accel_model._zi,
            accel_model._fresh,
            accel_constants["zi_unit"],
            accel_constants["limits"],
            self._encoder_start,
            float(suite.spec.encoder_resolution),
            geometry,
            z_columns,
            filt._x,
            filt._age,
            filt._at,
            filt._ct,
            schedule._ages,
            schedule._knots,
            schedule._count,
            frozen,
            frozen_age,
            self._frozen_gain(schedule),
            filt.layout._select,
            filt.layout._blank,
            self._no_offset if offset is None else offset,
            self._zero_command if self._command is None else self._command.get(),
            controller._kp,
            controller._ki,
            controller._kt,
            controller._decay,
            controller._derivative_gain,
            controller._limit,
            self._anti_windup,
            self._derivative_on_error,
            self._secant_limit,
            controller._dt,
            controller._integral,
            controller._derivative,
            controller._previous,
            gyro,
            pairs,
            encoder,
            estimate,
            rejected,
            command,
            torque_out,
        )
        if status == k.UNSTABLE:
            # the plant's own bookkeeping marks the divergence; the rest as the general path
            truth = plant_truth(plant._columns, *plant._collect(time), time)
            loop.check_divergence(truth)
            measurement = suite.step(truth)
            return loop.finish_tick(truth, measurement, filt.step(measurement), offset)
        plant._time = time + plant.timestep
        gyro_model._any_fresh = accel_model._any_fresh = False
        truth = assemble_truth(
            plant._columns, rows, accelerations, time, angular_acceleration, los_angles
        )
        # the sensors have run: each stream's sample of this tick is taken
        for stream in (gyro_noise, accel_noise):
            if stream is not None:
                stream._position += 1
        measurement = Measurement(time=time.copy(), gyro=gyro, accel_pairs=pairs, encoder=encoder)
        if status == k.NONFINITE_MEASUREMENT:
            return loop.finish_tick(truth, measurement, filt.step(measurement), offset)
        if not frozen and frozen_age >= 0 and self._age_range[0] + 1 >= frozen_age:
            filt._frozen = True
        result = Estimate(
            rejected=rejected,
            **{name: estimate[:, columns] for name, columns in self._estimate_fields(filt)},
        )
        if status == k.NONFINITE_CONTROLLER_INPUT:
            return loop.finish_tick(truth, measurement, result, offset)
        loop._torque = torque_out
        return Tick(truth, measurement, result, command, torque_out)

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

    def _frozen_gain(self, schedule: GainSchedule) -> np.ndarray:
        """K∞ as a C-ordered array (the DARE's is Fortran-ordered: another kernel compile)."""
        gain = schedule.frozen_gain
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
