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
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from gimbal_sim.limits import MAX_RATE_HZ
from gimbal_sim.resources import model_path
from gimbal_sim.signals import AXES, CARRIER_CHANNELS, PlantTruth, SensorGeometry
from gimbal_sim.validation import (
    SpecError,
    per_axis,
    require_batch,
    require_finite,
    require_finite_array,
    require_nonnegative,
    require_positive,
    require_range,
    require_reset_indices,
    require_shape,
)

_MOTORS = ("azimuth_motor", "elevation_motor")
_PAIR_SITES = (
    ("accel_azimuth_plus", "accel_azimuth_minus"),
    ("accel_elevation_plus", "accel_elevation_minus"),
)
_REQUIRED_SENSORS = (
    "imu_gyro",
    "imu_accelerometer",
    "payload_quat",
    "payload_angacc",
    "payload_xaxis",
    "payload_yaxis",
    "payload_zaxis",
    *(name for pair in _PAIR_SITES for name in pair),
    "azimuth_angle",
    "elevation_angle",
    "azimuth_rate",
    "elevation_rate",
    "azimuth_torque",
    "elevation_torque",
    *(f"carrier_{c}_pos" for c in CARRIER_CHANNELS),
    *(f"carrier_{c}_vel" for c in CARRIER_CHANNELS),
)


def _axis_pair(key: str, value: float | tuple[float, float] | None) -> np.ndarray | None:
    return None if value is None else np.array(per_axis(key, value))


@dataclass(frozen=True)
class GimbalParameters:
    """Overrides of the model's disturbance paths, per axis (azimuth, elevation).

    ``None`` keeps the value in the MJCF file. A scalar applies to both axes.

    Attributes
    ----------
    friction : float or (2,), N·m
        Coulomb bearing friction (MuJoCo ``frictionloss``).
    damping : float or (2,), N·m·s/rad
        Viscous friction.
    cable_stiffness : float or (2,), N·m/rad
        Restoring torque of the cable harness about the joint's zero.
    armature : float or (2,), kg·m²
        Motor rotor inertia reflected to the axis.
    torque_limit : float or (2,), N·m
        Peak motor torque (clamps both the command and the delivered torque).
    motor_time_constant : float or (2,), s
        Electrical (current loop) lag of the motor drive.
    imbalance : (3,), m
        Position of the payload's centre of mass relative to the elevation
        axis, in the payload frame (x along the line of sight).
    pair_distance : float or (2,), m
        Distance d of each accelerometer of a pair from its axis.
    """

    friction: float | tuple[float, float] | None = None
    damping: float | tuple[float, float] | None = None
    cable_stiffness: float | tuple[float, float] | None = None
    armature: float | tuple[float, float] | None = None
    torque_limit: float | tuple[float, float] | None = None
    motor_time_constant: float | tuple[float, float] | None = None
    imbalance: tuple[float, float, float] | None = None
    pair_distance: float | tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for key in ("friction", "damping", "cable_stiffness", "armature"):
            if _axis_pair(key, getattr(self, key)) is not None:
                require_nonnegative(key, getattr(self, key))
        for key in ("torque_limit", "motor_time_constant", "pair_distance"):
            if _axis_pair(key, getattr(self, key)) is not None:
                require_positive(key, getattr(self, key))
        if self.imbalance is not None:
            require_shape("imbalance", self.imbalance, (3,))
            require_finite("imbalance", self.imbalance)


@dataclass(frozen=True)
class _Layout:
    """Indices into the model, resolved once by name."""

    sensor: dict[str, slice]
    gimbal_qpos: np.ndarray
    gimbal_dof: np.ndarray
    carrier_qpos: np.ndarray
    carrier_dof: np.ndarray
    carrier_actuator: np.ndarray
    motor_actuator: np.ndarray
    pair_site: np.ndarray = field(repr=False)


def _resolve(model: mujoco.MjModel, path: Path) -> _Layout:
    def ident(obj: mujoco.mjtObj, name: str, kind: str) -> int:
        i = mujoco.mj_name2id(model, obj, name)
        if i < 0:
            raise SpecError(f"model {path}: no {kind} named {name!r}, which gimbal_sim requires")
        return i

    sensor = {}
    for name in _REQUIRED_SENSORS:
        i = ident(mujoco.mjtObj.mjOBJ_SENSOR, name, "sensor")
        adr = int(model.sensor_adr[i])
        sensor[name] = slice(adr, adr + int(model.sensor_dim[i]))
    joints = [ident(mujoco.mjtObj.mjOBJ_JOINT, axis, "joint") for axis in AXES]
    carrier_joints = [
        ident(mujoco.mjtObj.mjOBJ_JOINT, f"carrier_{c}", "joint") for c in CARRIER_CHANNELS
    ]
    carrier_act = [
        ident(mujoco.mjtObj.mjOBJ_ACTUATOR, f"carrier_{c}", "actuator") for c in CARRIER_CHANNELS
    ]
    motors = [ident(mujoco.mjtObj.mjOBJ_ACTUATOR, m, "actuator") for m in _MOTORS]
    sites = [[ident(mujoco.mjtObj.mjOBJ_SITE, s, "site") for s in pair] for pair in _PAIR_SITES]
    return _Layout(
        sensor=sensor,
        gimbal_qpos=model.jnt_qposadr[joints].copy(),
        gimbal_dof=model.jnt_dofadr[joints].copy(),
        carrier_qpos=model.jnt_qposadr[carrier_joints].copy(),
        carrier_dof=model.jnt_dofadr[carrier_joints].copy(),
        carrier_actuator=np.asarray(carrier_act),
        motor_actuator=np.asarray(motors),
        pair_site=np.asarray(sites),
    )


_CHECKED_ARRAYS = (
    ("body", "body_mass"),
    ("body", "body_inertia"),
    ("body", "body_ipos"),
    ("body", "body_pos"),
    ("dof", "dof_damping"),
    ("dof", "dof_frictionloss"),
    ("dof", "dof_armature"),
    ("joint", "jnt_stiffness"),
    ("joint", "jnt_range"),
    ("site", "site_pos"),
    ("actuator", "actuator_gainprm"),
    ("actuator", "actuator_biasprm"),
    ("actuator", "actuator_dynprm"),
    ("actuator", "actuator_ctrlrange"),
    ("actuator", "actuator_forcerange"),
)
"""Compiled-model arrays the plant relies on, each of which must be finite."""

_OBJECTS = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "dof": mujoco.mjtObj.mjOBJ_JOINT,  # a hinge or slide has one dof, named by its joint
    "joint": mujoco.mjtObj.mjOBJ_JOINT,
    "site": mujoco.mjtObj.mjOBJ_SITE,
    "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
}


def check_model(model: mujoco.MjModel, path: Path, *, timestep: bool = True) -> None:
    """Refuse a compiled model whose values the simulation relies on are not finite.

    MuJoCo compiles ``mass="nan"`` or ``timestep="nan"`` with only a printed
    warning; the failure would surface much later, far from its cause. The
    message names the file, the element and the attribute. ``timestep=False``
    skips the time step (the scenario's physics rate replaces it).
    """
    if timestep and not (math.isfinite(model.opt.timestep) and model.opt.timestep > 0):
        raise SpecError(
            f"model {path}: <option timestep> = {model.opt.timestep!r}; allowed: a finite "
            "time step > 0 (s), or give [plant] physics_rate"
        )
    if not np.isfinite(model.opt.gravity).all():
        raise SpecError(
            f"model {path}: <option gravity> = {model.opt.gravity.tolist()} is not finite"
        )
    for kind, name in _CHECKED_ARRAYS:
        values = getattr(model, name)
        bad = ~np.isfinite(values).all(axis=tuple(range(1, values.ndim)))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            ident = int(model.dof_jntid[i]) if kind == "dof" else i
            element = mujoco.mj_id2name(model, _OBJECTS[kind], ident) or f"#{ident}"
            raise SpecError(
                f"model {path}: {kind} {element!r} has {name} = {values[i].tolist()}; "
                "finite values are required"
            )


def load_model(path: str | os.PathLike[str] | None = None) -> tuple[mujoco.MjModel, Path]:
    """Compile an MJCF file (the shipped ``gimbal.xml`` by default)."""
    resolved = model_path() if path is None else Path(path)
    if not resolved.is_file():
        raise SpecError(f"model = {str(resolved)!r}: no such file")
    try:
        return mujoco.MjModel.from_xml_path(str(resolved)), resolved
    except ValueError as err:
        raise SpecError(f"model = {str(resolved)!r} does not compile: {err}") from None


_INSTABILITY = [
    int(w)
    for w in (
        mujoco.mjtWarning.mjWARN_BADQPOS,
        mujoco.mjtWarning.mjWARN_BADQVEL,
        mujoco.mjtWarning.mjWARN_BADQACC,
    )
]
"""Warnings MuJoCo raises when it resets an unstable simulation."""

_MAX_CONTROL = 1e10
"""MuJoCo's bound on a control value (mjMAXVAL); beyond it a control is zeroed."""


@dataclass(frozen=True)
class PlantVariation:
    """One gimbal's departure from the nominal model (see :meth:`GimbalPlant.vary`).

    Attributes
    ----------
    inertia, friction, damping, cable_stiffness : float
        Factors (> 0) on the masses and inertias of the two frames and the
        payload, on the Coulomb friction, the viscous damping and the cable
        stiffness of both axes.
    imbalance : (3,) m
        Added to the payload's centre-of-mass offset (payload frame).
    """

    inertia: float = 1.0
    friction: float = 1.0
    damping: float = 1.0
    cable_stiffness: float = 1.0
    imbalance: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for key in ("inertia", "friction", "damping", "cable_stiffness"):
            require_positive(key, getattr(self, key))
        require_finite("imbalance", require_shape("imbalance", self.imbalance, (3,)))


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
    ) -> None:
        self.model, self.model_file = load_model(model)
        check_model(self.model, self.model_file, timestep=physics_rate is None)
        if physics_rate is not None:
            require_range("physics_rate", physics_rate, 0.0, MAX_RATE_HZ, low_open=True)
            self.model.opt.timestep = 1.0 / physics_rate
        self._layout = _resolve(self.model, self.model_file)
        self._columns = self._sensor_columns()
        self._acc_dofs = np.concatenate([self._layout.carrier_dof, self._layout.gimbal_dof])
        self._apply(parameters or GimbalParameters())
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
        self._feedforward_setup()
        self._data: list[mujoco.MjData] = []
        self._models: list[mujoco.MjModel] = []
        self.diverged = np.zeros(0, dtype=bool)
        self._warnings = np.zeros((0, 0), dtype=int)

    # -- model set-up -------------------------------------------------------

    def _sensor_columns(self) -> dict[str, slice | np.ndarray]:
        """Column indices of each truth field in a row of ``sensordata``."""
        s = self._layout.sensor

        def cols(*names: str) -> slice | np.ndarray:
            index = np.concatenate([np.arange(s[n].start, s[n].stop) for n in names])
            if np.array_equal(index, np.arange(index[0], index[0] + index.size)):
                return slice(int(index[0]), int(index[0]) + index.size)  # a view, no copy
            return index

        return {
            "imu_gyro": cols("imu_gyro"),
            "imu_accelerometer": cols("imu_accelerometer"),
            "payload_quat": cols("payload_quat"),
            "angacc": cols("payload_angacc"),
            "axes": cols("payload_xaxis", "payload_yaxis", "payload_zaxis"),
            "pairs": cols(*(name for pair in _PAIR_SITES for name in pair)),
            "joint_angle": cols("azimuth_angle", "elevation_angle"),
            "joint_rate": cols("azimuth_rate", "elevation_rate"),
            "motor_torque": cols("azimuth_torque", "elevation_torque"),
            "carrier_position": cols(*(f"carrier_{c}_pos" for c in CARRIER_CHANNELS)),
            "carrier_velocity": cols(*(f"carrier_{c}_vel" for c in CARRIER_CHANNELS)),
        }

    def _apply(self, p: GimbalParameters) -> None:
        m, lay = self.model, self._layout
        joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, a) for a in AXES]
        for key, target, index in (
            ("friction", m.dof_frictionloss, lay.gimbal_dof),
            ("damping", m.dof_damping, lay.gimbal_dof),
            ("armature", m.dof_armature, lay.gimbal_dof),
            ("cable_stiffness", m.jnt_stiffness, np.asarray(joints)),
        ):
            value = _axis_pair(key, getattr(p, key))
            if value is not None:
                target[index] = value
        limit = _axis_pair("torque_limit", p.torque_limit)
        if limit is not None:
            m.actuator_ctrlrange[lay.motor_actuator] = np.stack([-limit, limit], -1)
            m.actuator_forcerange[lay.motor_actuator] = np.stack([-limit, limit], -1)
        tau = _axis_pair("motor_time_constant", p.motor_time_constant)
        if tau is not None:
            m.actuator_dynprm[lay.motor_actuator, 0] = tau
        if p.imbalance is not None:
            payload = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload")
            m.body_ipos[payload] = np.asarray(p.imbalance, dtype=float)
        distance = _axis_pair("pair_distance", p.pair_distance)
        if distance is not None:
            for axis, sites in enumerate(lay.pair_site):
                for site in sites:
                    m.site_pos[site] *= distance[axis] / np.linalg.norm(m.site_pos[site])
        for name, i in zip(AXES, lay.motor_actuator, strict=True):
            if m.actuator_dynprm[i, 0] <= 0:
                raise SpecError(
                    f"model {self.model_file}: {name} motor time constant (actuator dynprm) "
                    f"= {m.actuator_dynprm[i, 0]!r}; allowed: > 0 s"
                )

    def _zero_pose_dynamics(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal of the joint-space inertia and the bias force at qpos0, at rest."""
        m = self.model
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, data, full)
        return np.diag(full).copy(), data.qfrc_bias.copy()

    def _feedforward_setup(self) -> None:
        m, lay = self.model, self._layout
        inertia, bias = self._zero_pose_dynamics()
        act = lay.carrier_actuator
        kp = m.actuator_gainprm[act, 0].copy()
        kv = -m.actuator_biasprm[act, 2].copy()
        if np.any(kp <= 0):
            raise SpecError("model: carrier servos need a positive gain (gainprm[0] > 0)")
        # u = q_r + (kv·(q̇_r + q̈_r·dt/2) + M·q̈_r + b)/kp, see carrier_control
        self._ff_velocity = kv / kp
        self._ff_acceleration = (inertia[lay.carrier_dof] + 0.5 * self.timestep * kv) / kp
        self._ff_offset = bias[lay.carrier_dof] / kp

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
            self._models[index] = self.model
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
        self._models[index] = model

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
        return float(self.model.opt.timestep)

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
        return self._zero_pose_dynamics()[0][self._layout.gimbal_dof]

    @property
    def time(self) -> np.ndarray:
        """Simulation time of each gimbal since its reset (s), shape (B,)."""
        return np.array([d.time for d in self._data])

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
            Initial carrier state (zeros by default), :data:`CARRIER_CHANNELS` order.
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
            self.diverged = np.zeros(batch, dtype=bool)
            self._warnings = np.zeros((batch, int(mujoco.mjtWarning.mjNWARNING)), int)
        lay = self._layout
        for row, i in enumerate(idx):
            d = self._data[i]
            mujoco.mj_resetData(self._models[i], d)
            d.qpos[lay.carrier_qpos] = states["carrier_position"][row]
            d.qvel[lay.carrier_dof] = states["carrier_velocity"][row]
            d.qpos[lay.gimbal_qpos] = states["joint_angle"][row]
            d.qvel[lay.gimbal_dof] = states["joint_rate"][row]
            self._warnings[i] = d.warning.number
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

    def carrier_control(
        self, position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray
    ) -> np.ndarray:
        """Servo controls (B, 6) that make the carrier follow the given reference.

        implicitfast evaluates the servo's damping at the end-of-step velocity,
        which semi-implicit Euler makes the mean velocity over the step: the
        reference velocity the damping should meet is the one half a step ahead.
        """
        return (
            position
            + self._ff_velocity * velocity
            + self._ff_acceleration * acceleration
            + self._ff_offset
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
            Carrier position, velocity and acceleration at the current time.

        Returns
        -------
        PlantTruth
            The true signals at the time the step started from. Gimbals whose
            state went non-finite are marked in :attr:`diverged` and hold NaN.
        """
        cmd = np.asarray(motor_command, dtype=float)
        if cmd.shape != (self.batch, 2):
            raise SpecError(f"motor_command has shape {cmd.shape}; expected ({self.batch}, 2)")
        require_finite_array("motor_command", cmd)
        lay, m = self._layout, self.model
        # MuJoCo would zero a control beyond its bound with only a warning
        if not (np.abs(cmd) < _MAX_CONTROL).all():
            raise SpecError(
                f"motor_command = {np.abs(cmd).max():.3g} N·m is beyond MuJoCo's control "
                f"bound {_MAX_CONTROL:g}; a torque command must be finite and below it"
            )
        servo = self.carrier_control(*carrier_reference)
        if not (np.abs(servo) < _MAX_CONTROL).all():
            row, column = np.argwhere(~(np.abs(servo) < _MAX_CONTROL))[0]
            channel = CARRIER_CHANNELS[column]
            position, velocity, acceleration = (
                np.asarray(r)[row, column] for r in carrier_reference
            )
            raise SpecError(
                f"the carrier reference of gimbal {row} on {channel} (position {position:.3g}, "
                f"velocity {velocity:.3g}, acceleration {acceleration:.3g}, SI) needs a servo "
                f"control {servo[row, column]:.3g}, beyond MuJoCo's bound {_MAX_CONTROL:g}: "
                "the carrier profile is non-finite or far outside gimbal_sim.limits"
            )
        ctrl = np.empty((self.batch, m.nu))
        ctrl[:, lay.carrier_actuator] = servo
        ctrl[:, lay.motor_actuator] = cmd
        rows = np.empty((self.batch, m.nsensordata))
        qacc = np.empty((self.batch, m.nv))
        time = np.empty(self.batch)
        warnings = np.empty_like(self._warnings)
        for i, (model, d) in enumerate(zip(self._models, self._data, strict=True)):
            d.ctrl = ctrl[i]
            time[i] = d.time
            mujoco.mj_step(model, d)
            rows[i] = d.sensordata
            qacc[i] = d.qacc
            warnings[i] = d.warning.number
        # MuJoCo answers an unstable state by resetting the data with only a
        # warning; a non-finite signal means the same.
        unstable = (warnings[:, _INSTABILITY] > self._warnings[:, _INSTABILITY]).any(axis=1)
        unstable |= ~np.isfinite(rows).all(axis=1)
        self._warnings = warnings
        if unstable.any():
            self.diverged |= unstable
        if self.diverged.any():
            rows[self.diverged] = np.nan
            qacc[self.diverged] = np.nan
        return self._truth(rows, qacc[:, self._acc_dofs], time)

    def _truth(self, rows: np.ndarray, qacc: np.ndarray, time: np.ndarray) -> PlantTruth:
        c = self._columns
        axes = rows[:, c["axes"]].reshape(-1, 3, 3)  # rows: payload x, y, z axes in world
        los = axes[:, 0]
        return PlantTruth(
            time=time,
            imu_rate=rows[:, c["imu_gyro"]],
            imu_specific_force=rows[:, c["imu_accelerometer"]],
            imu_angular_acceleration=(axes @ rows[:, c["angacc"], None])[..., 0],
            accel_specific_force=rows[:, c["pairs"]].reshape(-1, 2, 2, 3),
            joint_angle=rows[:, c["joint_angle"]],
            joint_rate=rows[:, c["joint_rate"]],
            joint_acceleration=qacc[:, 6:],
            payload_quat=rows[:, c["payload_quat"]],
            payload_rotation=axes.transpose(0, 2, 1),
            los_angles=np.stack(
                [np.arctan2(los[:, 1], los[:, 0]), -np.arcsin(np.clip(los[:, 2], -1, 1))], -1
            ),
            carrier_position=rows[:, c["carrier_position"]],
            carrier_velocity=rows[:, c["carrier_velocity"]],
            carrier_acceleration=qacc[:, :6],
            motor_torque=rows[:, c["motor_torque"]],
        )
