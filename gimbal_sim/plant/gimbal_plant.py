"""The gimbal plant: B copies of the MuJoCo model stepped side by side.

The plant knows physics only. It takes the motor torque commands and the
carrier's prescribed motion, advances every gimbal by one physics step and
returns the true signals (:class:`~gimbal_sim.signals.PlantTruth`). Sensors,
filters and controllers are other stages.

Timing of one :meth:`GimbalPlant.step` (one ``mj_step``): MuJoCo evaluates the
sensors at the state the step starts from, then integrates. The truth returned
by a step therefore describes time t_k (state, and the acceleration the
commands applied during [t_k, t_k+1) produce), while the simulation has moved
on to t_k+1. A controller acting on that truth acts from the next step on: one
sample of computational delay, as in a sampled-data servo.

A step's arithmetic besides MuJoCo's is the plant's row kernels
(:mod:`gimbal_sim.plant.kernels`, the contract of :mod:`gimbal_sim.kernels`):
:func:`~gimbal_sim.plant.kernels.controls_row` (the carrier servos' and
motors' controls), :func:`~gimbal_sim.plant.kernels.unstable_row` (the divergence check) and, in
:mod:`gimbal_sim.plant.truth`, ``derive_row`` (the derived truth). The fast
path (:mod:`gimbal_sim.fused`) calls the same kernels with
:meth:`GimbalPlant.kernel_state`, the plant's live arrays, which it reads and
writes (controls, clock, warning counters) as :meth:`GimbalPlant.step` does,
and steps the physics through :meth:`GimbalPlant.step_gimbals`.
"""

from __future__ import annotations

import copy
import os

import mujoco
import numpy as np

from gimbal_sim.kernels import OK
from gimbal_sim.limits import MAX_RATE_HZ
from gimbal_sim.plant.compliance import check_physics_rate, mode_edit
from gimbal_sim.plant.controls import (
    check_torque,
    refuse_servo,
    servo_feedforward,
    zero_pose_dynamics,
)
from gimbal_sim.plant.drive import DriveSpec, command_scale, drive_edit
from gimbal_sim.plant.friction import install_friction
from gimbal_sim.plant.kernels import (
    DataAddresses,
    PlantKernelState,
    gather_outputs,
    unstable_rows,
    write_controls,
)
from gimbal_sim.plant.model import (
    GimbalParameters,
    PlantVariation,
    apply_parameters,
    check_model,
    load_model,
    resolve_layout,
)
from gimbal_sim.plant.threads import default_threads, require_threads, step_batch
from gimbal_sim.plant.truth import (
    Columns,
    derived_columns,
    plant_truth,
    sensor_columns,
)
from gimbal_sim.signals import AXES, PlantTruth, SensorGeometry
from gimbal_sim.validation import (
    SpecError,
    per_axis,
    require_batch,
    require_finite_array,
    require_range,
    require_reset_indices,
    require_shape,
)

_INSTABILITY = np.array(
    [
        int(w)
        for w in (
            mujoco.mjtWarning.mjWARN_BADQPOS,
            mujoco.mjtWarning.mjWARN_BADQVEL,
            mujoco.mjtWarning.mjWARN_BADQACC,
        )
    ]
)
"""Warnings MuJoCo raises when it resets an unstable simulation."""


class SimulationDiverged(RuntimeError):
    """A gimbal's state became non-finite or MuJoCo flagged an unstable acceleration."""


class GimbalPlant:
    """B gimbals in MuJoCo, each its own ``MjData`` on one shared ``MjModel``.

    Parameters
    ----------
    model : path-like, optional
        MJCF file; the shipped ``gimbal.xml`` by default. It must name the
        joints, actuators, sites and sensors of the shipped model.
    parameters : GimbalParameters, optional
        Overrides applied to the compiled model.
    physics_rate : float, optional
        Physics steps per second (Hz); the model's ``timestep`` by default.
    drive : DriveSpec, optional
        The motor drive (:mod:`gimbal_sim.plant.drive`); the MJCF's ideal
        lag by default.

    Notes
    -----
    The carrier follows its reference through stiff servos (see the MJCF)
    whose control carries velocity and acceleration feed-forward:

    .. math::

        u = q_r + \\frac{k_v \\dot q_r + M_{ii}\\,\\ddot q_r + b_i}{k_p}

    so that the servo force kp(u − q) − kv·q̇ equals
    M_ii·q̈_r + b_i + kp(q_r − q) + kv(q̇_r − q̇), with M_ii the diagonal of the
    joint-space inertia and b_i the gravity load, both at the reference
    configuration.
    """

    def __init__(
        self,
        model: str | os.PathLike[str] | None = None,
        parameters: GimbalParameters | None = None,
        physics_rate: float | None = None,
        drive: DriveSpec | None = None,
    ) -> None:
        self.drive = drive or DriveSpec()
        parameters = parameters or GimbalParameters()
        edits = (drive_edit(self.drive), mode_edit(parameters.mode_axes))
        self.model, self.model_file = load_model(model, [e for e in edits if e is not None])
        check_model(self.model, self.model_file, timestep=physics_rate is None)
        if physics_rate is not None:
            require_range("physics_rate", physics_rate, 0.0, MAX_RATE_HZ, low_open=True)
            self.model.opt.timestep = 1.0 / physics_rate
        if parameters.resonance_hz is not None:
            check_physics_rate(
                per_axis("resonance_hz", parameters.resonance_hz), self.model.opt.timestep
            )
        # read once: MuJoCo's option struct costs microseconds per attribute read
        self._timestep = float(self.model.opt.timestep)
        self._layout = resolve_layout(self.model, self.model_file)
        self._columns = sensor_columns(self._layout.sensor)
        self._acc_dofs = np.concatenate([self._layout.carrier_dof, self._layout.gimbal_dof])
        self._servo_index = np.asarray(self._layout.carrier_actuator, dtype=np.int64)
        self._motor_index = np.asarray(self._layout.motor_actuator, dtype=np.int64)
        self._derived = derived_columns(self._columns)
        apply_parameters(self.model, self._layout, parameters, self.model_file)
        # the drive and friction features, each a no-op on the ideal plant
        scale = command_scale(self.model, self._layout.motor_actuator, self.drive, parameters)
        self._scale = np.empty(0) if scale is None else np.asarray(scale, dtype=float)
        self._coulomb, self._stribeck = install_friction(self.model, self._layout, parameters)
        self._gimbal_joints = np.array(
            [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, a) for a in AXES]
        )
        self._gimbal_bodies = np.array(
            [
                mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, b)
                for b in ("outer_frame", "inner_frame", "payload")
            ]
        )
        self._payload = int(self._gimbal_bodies[-1])
        self._feedforward = servo_feedforward(self.model, self._layout, self._timestep)
        self._data: list[mujoco.MjData] = []
        self._models: list[mujoco.MjModel] = []
        self._pairs: list[tuple] = []
        self._addresses = DataAddresses.of([])
        self._ctrl = np.zeros((0, 0))
        self._time = np.zeros(0)
        self.diverged = np.zeros(0, dtype=bool)
        self._warnings = np.zeros((0, 0), dtype=int)
        self._physics_threads = default_threads()

    # -- properties ---------------------------------------------------------

    @property
    def batch(self) -> int:
        """Number of gimbals B."""
        return len(self._data)

    def vary(self, index: int, variation: PlantVariation) -> None:
        """Give gimbal ``index`` physical parameters of its own (domain randomization).

        The gimbal then steps on a copy of the model with the variation applied
        to the nominal values; the nominal variation returns it to the shared
        model. Call it before that gimbal's reset (the reset starts it at rest
        on its own model). The carrier servos' feed-forward stays the nominal
        model's (the 200 kg carrier dominates it).
        """
        if not 0 <= index < len(self._data):
            raise SpecError(f"index = {index!r} is outside the batch [0, {len(self._data)})")
        if variation == PlantVariation():
            self._set_model(index, self.model)
            if self._stribeck is not None:
                self._stribeck.vary(index, 1.0)
            return
        model = copy.copy(self.model)
        lay = self._layout
        model.dof_frictionloss[lay.gimbal_dof] *= variation.friction
        model.dof_damping[lay.gimbal_dof] *= variation.damping
        model.jnt_stiffness[self._gimbal_joints] *= variation.cable_stiffness
        bodies = self._gimbal_bodies
        model.body_mass[bodies] *= variation.inertia
        model.body_inertia[bodies] *= variation.inertia
        model.body_ipos[self._payload] += np.asarray(variation.imbalance, dtype=float)
        model.body_ipos[bodies[0]] += np.asarray(variation.outer_imbalance, dtype=float)
        if self._stribeck is not None:
            self._stribeck.vary(index, variation.friction)
        self._set_model(index, model)

    def _set_model(self, index: int, model: mujoco.MjModel) -> None:
        self._models[index] = model
        self._pairs[index] = (model, self._data[index])

    @property
    def models(self) -> tuple[mujoco.MjModel, ...]:
        """The model each gimbal steps on (the shared one unless :meth:`vary` changed it)."""
        return tuple(self._models)

    @property
    def data(self) -> tuple[mujoco.MjData, ...]:
        """The B ``MjData`` (for rendering and inspection; step through :meth:`step`)."""
        return tuple(self._data)

    @property
    def timestep(self) -> float:
        """Physics step (s)."""
        return self._timestep

    @property
    def geometry(self) -> SensorGeometry:
        """Accelerometer pair distances and gravity, read from the model."""
        m = self.model
        distance = np.array(
            [
                0.5 * np.linalg.norm(m.site_pos[plus] - m.site_pos[minus])
                for plus, minus in self._layout.pair_site
            ]
        )
        return SensorGeometry(pair_distance=distance, gravity=float(np.linalg.norm(m.opt.gravity)))

    @property
    def effective_inertia(self) -> np.ndarray:
        """Inertia (kg·m²) about each gimbal axis at the zero pose, rotor included, shape (2,)."""
        return zero_pose_dynamics(self.model)[0][self._layout.gimbal_dof]

    @property
    def friction(self) -> np.ndarray:
        """Coulomb bearing friction T_C (N·m) of each gimbal axis, shape (2,).

        ``frictionloss`` itself, unless stiction is on (then that is T_brk).
        """
        return self._coulomb.copy()

    @property
    def damping(self) -> np.ndarray:
        """Viscous bearing friction (N·m·s/rad) of each gimbal axis, shape (2,)."""
        return self.model.dof_damping[self._layout.gimbal_dof].copy()

    @property
    def time(self) -> np.ndarray:
        """Simulation time of each gimbal since its reset (s), shape (B,)."""
        return self._time.copy()

    # -- stepping -----------------------------------------------------------

    def reset(
        self,
        batch: int,
        indices: np.ndarray | None = None,
        carrier_position: np.ndarray | None = None,
        carrier_velocity: np.ndarray | None = None,
        joint_angle: np.ndarray | None = None,
        joint_rate: np.ndarray | None = None,
    ) -> None:
        """Put gimbals at rest in a given state, at time 0.

        Parameters
        ----------
        batch : int
            Number of gimbals B (a full reset reallocates when it changes).
        indices : int array, optional
            Reset only these gimbals; ``None`` resets all.
        carrier_position, carrier_velocity : ndarray, shape (len(indices), 6), optional
            Initial carrier state (zeros by default), in
            :data:`~gimbal_sim.signals.CARRIER_CHANNELS` order.
        joint_angle, joint_rate : ndarray, shape (len(indices), 2), optional
            Initial gimbal joint angles (rad) and rates (rad/s).
        """
        # every argument is checked before anything changes
        batch = require_batch(batch)
        if indices is None:
            idx = np.arange(batch)
        else:
            if len(self._data) != batch:
                raise SpecError(
                    f"partial reset with batch = {batch} of a plant holding "
                    f"{len(self._data)} gimbals; reset all first"
                )
            idx = require_reset_indices(indices, batch)
        n = idx.size
        states = {}
        for key, value, width in (
            ("carrier_position", carrier_position, 6),
            ("carrier_velocity", carrier_velocity, 6),
            ("joint_angle", joint_angle, 2),
            ("joint_rate", joint_rate, 2),
        ):
            arr = np.zeros((n, width)) if value is None else require_shape(key, value, (n, width))
            require_finite_array(key, arr)
            states[key] = arr
        self.check_joint_angle(states["joint_angle"])
        if indices is None and len(self._data) != batch:
            self._data = [mujoco.MjData(self.model) for _ in range(batch)]
            self._models = [self.model] * batch
            self._ctrl = np.zeros((batch, self.model.nu))
            self._pairs = list(zip(self._models, self._data, strict=True))
            self._addresses = DataAddresses.of(self._data)
            self._time = np.zeros(batch)
            self.diverged = np.zeros(batch, dtype=bool)
            # MuJoCo's own counters' type, so that a stack of them keeps it
            self._warnings = np.zeros((batch, int(mujoco.mjtWarning.mjNWARNING)), np.int32)
            if self._stribeck is not None:
                self._stribeck.allocate(self._data)
        lay = self._layout
        for row, i in enumerate(idx):
            d = self._data[i]
            mujoco.mj_resetData(self._models[i], d)
            d.qpos[lay.carrier_qpos] = states["carrier_position"][row]
            d.qvel[lay.carrier_dof] = states["carrier_velocity"][row]
            d.qpos[lay.gimbal_qpos] = states["joint_angle"][row]
            d.qvel[lay.gimbal_dof] = states["joint_rate"][row]
            self._warnings[i] = d.warning.number
            self._time[i] = d.time
            self.diverged[i] = False

    def check_joint_angle(self, joint_angle: np.ndarray) -> None:
        """Refuse start angles outside the model's joint range.

        Parameters
        ----------
        joint_angle : ndarray, shape (n, 2)
            Gimbal joint angles (rad), azimuth and elevation. An angle past a
            limited joint's stop (``range`` in the MJCF, e.g. ±70° of
            elevation) would start the gimbal inside its end stop.
        """
        joints = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, a) for a in AXES]
        for axis, joint in enumerate(joints):
            if not self.model.jnt_limited[joint]:
                continue
            angle = np.asarray(joint_angle)[:, axis]
            low, high = self.model.jnt_range[joint]
            outside = (angle < low) | (angle > high)
            if outside.any():
                value = float(angle[np.flatnonzero(outside)[0]])
                raise SpecError(
                    f"joint_angle = {value!r} rad on {AXES[axis]} is outside the joint range "
                    f"[{low:.4g}, {high:.4g}] rad of model {self.model_file.name}"
                )

    def kernel_state(self) -> PlantKernelState:
        """The plant's arrays as its kernels take them (module docstring); valid until the
        next full reset that changes the batch."""
        return PlantKernelState(
            self._time,
            self.diverged,
            self._ctrl,
            self._warnings,
            self._servo_index,
            self._motor_index,
            self._feedforward,
            self._scale,
            _INSTABILITY,
            self._acc_dofs,
            *self._derived,
            self._timestep,
            self._addresses,
        )

    def step(
        self,
        motor_command: np.ndarray,
        carrier_reference: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> PlantTruth:
        """Advance every gimbal by one physics step.

        Parameters
        ----------
        motor_command : ndarray, shape (B, 2)
            Torque commands (N·m), azimuth and elevation; clamped to the torque
            limit by the motor, then lagged by its electrical time constant.
        carrier_reference : tuple of 3 ndarrays, shape (B, 6)
            Carrier position, velocity and acceleration at the current time;
            the servos follow it (:func:`~gimbal_sim.plant.kernels.controls_row`, the
            class's Notes).

        Returns
        -------
        PlantTruth
            The true signals at the time the step started from. Gimbals whose
            state went non-finite are marked in :attr:`diverged` and hold NaN.
        """
        cmd = np.asarray(motor_command, dtype=float)
        if cmd.shape != (self.batch, 2):
            raise SpecError(f"motor_command has shape {cmd.shape}; expected ({self.batch}, 2)")
        check_torque(cmd)
        reference = [np.asarray(r, dtype=float) for r in carrier_reference]
        if len(reference) != 3 or any(r.shape != (self.batch, 6) for r in reference):
            raise SpecError(
                f"carrier_reference holds {len(reference)} array(s) of shape(s) "
                f"{[r.shape for r in reference]}; expected position, velocity and "
                f"acceleration, each ({self.batch}, 6)"
            )
        if write_controls(self.kernel_state(), *reference, cmd) != OK:
            refuse_servo(self._feedforward, reference)
        time = self._time.copy()
        self.step_gimbals()
        return self.finish_step(time)

    @property
    def physics_threads(self) -> int:
        """Threads the physics steps of a batch run on (:mod:`gimbal_sim.plant.threads`;
        ``$GIMBAL_SIM_PHYSICS_THREADS``, else up to 2). The results are the same bit for
        bit whatever the count."""
        return self._physics_threads

    @physics_threads.setter
    def physics_threads(self, value: int) -> None:
        self._physics_threads = require_threads("physics_threads", value)

    def step_gimbals(self) -> None:
        """``mj_step`` of every gimbal on the controls its kernels wrote into each ``MjData``
        (:func:`~gimbal_sim.plant.kernels.controls_row`).

        The physics of :meth:`step`, which the fast path (:mod:`gimbal_sim.fused`) calls
        between its kernels; :meth:`outputs` then gives what the step measured.
        """
        if self._stribeck is not None:
            self._stribeck.apply()
        step_batch(self._pairs, self._physics_threads)

    def finish_step(self, time: np.ndarray) -> PlantTruth:
        """The truth of the step from ``time`` (B,) that :meth:`step_gimbals` took: the
        divergence marked (:func:`~gimbal_sim.plant.kernels.unstable_row`), the clock
        advanced in place.

        A diverged gimbal's truth is NaN.
        """
        rows, qacc, warnings = self.outputs()
        # MuJoCo answers an unstable state by resetting the data with only a
        # warning; a non-finite signal means the same
        unstable = np.empty(len(rows), dtype=bool)
        found = unstable_rows(self.kernel_state(), rows, warnings, unstable)
        self._warnings[:] = warnings
        # MuJoCo's own update of d.time (mj_advance); a reset data restarted its clock
        np.add(time, self._timestep, out=self._time)
        if found:
            self.diverged |= unstable
            for i in np.flatnonzero(unstable):
                self._time[i] = self._data[i].time
        if self.diverged.any():
            rows[self.diverged] = np.nan
            qacc[self.diverged] = np.nan
        return plant_truth(self._columns, rows, qacc[:, self._acc_dofs], time)

    @property
    def columns(self) -> Columns:
        """Where each true signal sits in a ``sensordata`` row (:mod:`gimbal_sim.plant.truth`)."""
        return self._columns

    def outputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """New (B, n) arrays of every gimbal's ``sensordata``, ``qacc`` and warning counters
        after a step, copied in one compiled pass from each ``MjData``
        (:func:`~gimbal_sim.plant.kernels.gather_outputs`; the fused tick gathers them
        into its own buffers)."""
        batch = len(self._data)
        outputs = (
            np.empty((batch, self.model.nsensordata)),
            np.empty((batch, self.model.nv)),
            np.empty((batch, int(mujoco.mjtWarning.mjNWARNING)), dtype=np.int32),
        )
        gather_outputs(self._addresses, *outputs)
        return outputs
