"""The gimbal model: compiling and checking the MJCF, resolving it by name, and its parameters."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from gimbal_sim import units
from gimbal_sim.plant.compliance import set_mode
from gimbal_sim.resources import model_path
from gimbal_sim.signals import AXES, CARRIER_CHANNELS
from gimbal_sim.validation import (
    SpecError,
    as_numbers,
    per_axis,
    require_finite,
    require_nonnegative,
    require_positive,
    require_shape,
    spec_from_mapping,
)

MOTORS = ("azimuth_motor", "elevation_motor")
"""The MJCF actuators of the gimbal motors, one per axis of :data:`~gimbal_sim.signals.AXES`
(azimuth, elevation): the one list of their names."""

PAIR_SITES = (
    ("accel_azimuth_plus", "accel_azimuth_minus"),
    ("accel_elevation_plus", "accel_elevation_minus"),
)
"""The sites of the accelerometer pairs, (plus, minus) at ±d from the axis, azimuth first."""
_REQUIRED_SENSORS = (
    "imu_gyro",
    "imu_accelerometer",
    "payload_quat",
    "payload_angacc",
    "payload_xaxis",
    "payload_yaxis",
    "payload_zaxis",
    *(name for pair in PAIR_SITES for name in pair),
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
    breakaway_torque : float or (2,), N·m
        Static (breakaway) friction T_brk ≥ ``friction`` (T_C). Setting it turns
        on stiction without creep (MuJoCo's noslip solver) and the Stribeck
        sliding curve, see :mod:`gimbal_sim.plant.friction`. TOML also
        ``breakaway_torque_mnm`` (mN·m).
    stribeck_velocity : float or (2,), rad/s
        ω_s of the Stribeck curve T_C + (T_brk − T_C)·exp(−(ω/ω_s)²) + b·ω,
        > 0; required where T_brk > T_C. TOML also ``stribeck_velocity_deg_per_s``.
    outer_imbalance : (3,), m
        Displacement of the outer frame's centre of mass from its place in the
        MJCF (on the azimuth axis), outer-frame coordinates; x, y put it off
        the azimuth axis. TOML also ``outer_imbalance_mm``.
    payload_inertia : (3, 3), kg·m²
        The payload's full inertia tensor about its centre of mass, payload
        frame (products of inertia off the diagonal): symmetric, positive
        definite, its principal moments obeying the triangle inequality.
        TOML also ``payload_inertia_g_cm2``.
    resonance_hz : float or (2,), Hz
        First structural resonance ω_r/2π of each axis: a compliant joint
        between the motor side and the load side (a two-inertia system, see
        :mod:`gimbal_sim.plant.compliance`). 0 on an axis: no mode there;
        ``None`` (the default): rigid axes, the model unchanged.
    resonance_damping : float or (2,)
        Damping ratio ζ > 0 of that resonance; required with ``resonance_hz``.
    """

    friction: float | tuple[float, float] | None = None
    damping: float | tuple[float, float] | None = None
    cable_stiffness: float | tuple[float, float] | None = None
    armature: float | tuple[float, float] | None = None
    torque_limit: float | tuple[float, float] | None = None
    motor_time_constant: float | tuple[float, float] | None = None
    imbalance: tuple[float, float, float] | None = None
    pair_distance: float | tuple[float, float] | None = None
    breakaway_torque: float | tuple[float, float] | None = None
    stribeck_velocity: float | tuple[float, float] | None = None
    outer_imbalance: tuple[float, float, float] | None = None
    payload_inertia: tuple[tuple[float, ...], ...] | None = None
    resonance_hz: float | tuple[float, float] | None = None
    resonance_damping: float | tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for key in ("friction", "damping", "cable_stiffness", "armature", "breakaway_torque"):
            if _axis_pair(key, getattr(self, key)) is not None:
                require_nonnegative(key, getattr(self, key))
        for key in ("torque_limit", "motor_time_constant", "pair_distance", "stribeck_velocity"):
            if _axis_pair(key, getattr(self, key)) is not None:
                require_positive(key, getattr(self, key))
        for key in ("imbalance", "outer_imbalance"):
            if getattr(self, key) is not None:
                require_shape(key, getattr(self, key), (3,))
                require_finite(key, getattr(self, key))
        if self.stribeck_velocity is not None and self.breakaway_torque is None:
            raise SpecError(
                f"stribeck_velocity = {self.stribeck_velocity!r} without breakaway_torque; "
                "the Stribeck curve needs the breakaway torque T_brk (N·m) it falls from"
            )
        if self.breakaway_torque is not None and self.friction is not None:
            check_breakaway(np.array(per_axis("friction", self.friction)), self)
        if self.payload_inertia is not None:
            tensor = require_inertia_tensor("payload_inertia", self.payload_inertia)
            object.__setattr__(self, "payload_inertia", tuple(map(tuple, tensor.tolist())))
        if self.resonance_hz is not None:
            require_nonnegative("resonance_hz", self.resonance_hz)
            if self.resonance_damping is None:
                raise SpecError(
                    f"resonance_hz = {self.resonance_hz!r} needs resonance_damping "
                    "(damping ratio ζ > 0, e.g. 0.02–0.05 for a bolted aluminium structure)"
                )
        if self.resonance_damping is not None:
            if self.resonance_hz is None:
                raise SpecError(
                    f"resonance_damping = {self.resonance_damping!r} without resonance_hz; "
                    "give the mode's frequency (Hz) too"
                )
            require_positive("resonance_damping", self.resonance_damping)

    @property
    def mode_axes(self) -> tuple[bool, bool]:
        """Whether each axis (azimuth, elevation) has a structural mode."""
        frequency = _axis_pair("resonance_hz", self.resonance_hz)
        return (False, False) if frequency is None else (bool(frequency[0]), bool(frequency[1]))


def check_breakaway(coulomb: np.ndarray, p: GimbalParameters) -> None:
    """Refuse T_brk < T_C, or T_brk > T_C without a Stribeck velocity (per axis)."""
    breakaway = np.array(per_axis("breakaway_torque", p.breakaway_torque))
    for axis, name in enumerate(AXES):
        if breakaway[axis] < coulomb[axis]:
            raise SpecError(
                f"breakaway_torque = {float(breakaway[axis])!r} N·m on {name} is below its "
                f"Coulomb friction {float(coulomb[axis])!r} N·m; allowed: breakaway_torque ≥ "
                "friction"
            )
    if p.stribeck_velocity is None and np.any(breakaway > coulomb):
        raise SpecError(
            f"breakaway_torque = {p.breakaway_torque!r} N·m exceeds the Coulomb friction "
            f"{coulomb.tolist()} N·m but stribeck_velocity is not given; allowed: a "
            "stribeck_velocity > 0 (rad/s), or breakaway_torque equal to friction"
        )


def require_inertia_tensor(key: str, value: object) -> np.ndarray:
    """``value`` as a physical 3×3 inertia tensor (kg·m²), or a :class:`SpecError` naming ``key``.

    Physical: symmetric, positive definite, and its principal moments
    λ₁ ≤ λ₂ ≤ λ₃ obey λ₁ + λ₂ ≥ λ₃ (a body's mass lies somewhere).
    """
    tensor = require_shape(key, value, (3, 3)).astype(float)
    require_finite(key, tensor)
    scale = float(np.abs(tensor).max())
    if not np.allclose(tensor, tensor.T, rtol=0.0, atol=1e-9 * scale):
        raise SpecError(
            f"{key} = {tensor.tolist()} is not symmetric; a symmetric tensor is required"
        )
    moments = np.linalg.eigvalsh(tensor)
    if moments[0] <= 0:
        raise SpecError(
            f"{key} = {tensor.tolist()} kg·m² is not positive definite (principal moments "
            f"{moments.tolist()}); allowed: principal moments > 0"
        )
    if moments[0] + moments[1] < moments[2] * (1 - 1e-9):
        raise SpecError(
            f"{key} = {tensor.tolist()} kg·m² breaks the triangle inequality (principal "
            f"moments {moments.tolist()}: {moments[0]:.4g} + {moments[1]:.4g} < "
            f"{moments[2]:.4g}); no body has such an inertia"
        )
    return 0.5 * (tensor + tensor.T)


PARAMETER_UNITS = {
    "breakaway_torque": "mnm",
    "stribeck_velocity": "deg_per_s",
    "outer_imbalance": "mm",
    "payload_inertia": "g_cm2",
}
"""``[plant.parameters]`` keys that may also be given in a datasheet unit
(a name of :data:`gimbal_sim.units.UNITS`)."""


def parameters_from_mapping(table: Mapping[str, Any]) -> GimbalParameters:
    """:class:`GimbalParameters` from a ``[plant.parameters]`` table (datasheet units
    converted)."""
    return spec_from_mapping(GimbalParameters, convert_unit_keys(table, PARAMETER_UNITS))


def convert_unit_keys(table: Mapping[str, Any], unit_of: Mapping[str, str]) -> dict[str, Any]:
    """``table`` with each ``NAME_UNIT`` key of ``unit_of`` replaced by ``NAME`` in SI.

    ``unit_of`` maps a field name to its datasheet unit (``{"stribeck_velocity":
    "deg_per_s"}``: ``stribeck_velocity_deg_per_s = 0.5`` gives
    ``stribeck_velocity`` in rad/s); a field given in both spellings is refused.
    TOML arrays become tuples.
    """
    items: dict[str, Any] = {}
    for key, value in table.items():
        name = next((n for n, unit in unit_of.items() if key == f"{n}_{unit}"), key)
        if name in items:
            raise SpecError(f"{key} gives {name} twice; give {name} or {key}, not both")
        if name != key:
            value = (as_numbers(key, value) * units.factor(unit_of[name])).tolist()
        items[name] = _as_tuples(value)
    return items


def _as_tuples(value: Any) -> Any:
    """TOML arrays (nested lists) as the tuples a frozen spec holds."""
    return tuple(_as_tuples(v) for v in value) if isinstance(value, list) else value


def apply_parameters(m: mujoco.MjModel, lay: ModelLayout, p: GimbalParameters, path: Path) -> None:
    """Write the overrides ``p`` into the compiled model ``m`` (resolved as ``lay``)."""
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
    payload = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload")
    if p.imbalance is not None:
        m.body_ipos[payload] = np.asarray(p.imbalance, dtype=float)
    if p.outer_imbalance is not None:
        outer = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "outer_frame")
        m.body_ipos[outer] += np.asarray(p.outer_imbalance, dtype=float)
    if p.payload_inertia is not None:
        m.body_inertia[payload], m.body_iquat[payload] = principal_axes(
            np.asarray(p.payload_inertia, dtype=float)
        )
    distance = _axis_pair("pair_distance", p.pair_distance)
    if distance is not None:
        for axis, sites in enumerate(lay.pair_site):
            for site in sites:
                m.site_pos[site] *= distance[axis] / np.linalg.norm(m.site_pos[site])
    for name, i in zip(AXES, lay.motor_actuator, strict=True):
        if m.actuator_dynprm[i, 0] <= 0:
            raise SpecError(
                f"model {path}: {name} motor time constant (actuator dynprm) "
                f"= {m.actuator_dynprm[i, 0]!r}; allowed: > 0 s"
            )
    if any(p.mode_axes):
        # last: k and c follow from the inertias every override above has set
        set_mode(
            m,
            _axis_pair("resonance_hz", p.resonance_hz),
            _axis_pair("resonance_damping", p.resonance_damping),
        )


def principal_axes(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's form of an inertia tensor I (3×3, body frame): principal moments λ and the
    unit quaternion q of the principal frame, I = R(q)·diag(λ)·R(q)ᵀ."""
    moments, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:  # a proper rotation: flip one principal axis
        axes[:, 0] = -axes[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.reshape(-1))
    return moments, quat


@dataclass(frozen=True)
class ModelLayout:
    """Indices into the compiled model of everything gimbal_sim reads or drives, resolved
    once by name (:func:`resolve_layout`): each sensor's slice of ``sensordata``, the
    gimbal's and the carrier's ``qpos``/``dof`` addresses, the carrier servos' and the
    motors' actuator ids, and the accelerometer pair sites (axis, plus/minus)."""

    sensor: dict[str, slice]
    gimbal_qpos: np.ndarray
    gimbal_dof: np.ndarray
    carrier_qpos: np.ndarray
    carrier_dof: np.ndarray
    carrier_actuator: np.ndarray
    motor_actuator: np.ndarray
    pair_site: np.ndarray = field(repr=False)


def resolve_layout(model: mujoco.MjModel, path: Path) -> ModelLayout:
    """The :class:`ModelLayout` of ``model``; a SpecError naming the file ``path`` and the
    missing element when the model lacks a joint, actuator, sensor or site gimbal_sim needs."""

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
    motors = [ident(mujoco.mjtObj.mjOBJ_ACTUATOR, m, "actuator") for m in MOTORS]
    sites = [[ident(mujoco.mjtObj.mjOBJ_SITE, s, "site") for s in pair] for pair in PAIR_SITES]
    return ModelLayout(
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


def load_model(
    path: str | os.PathLike[str] | None = None,
    edits: Sequence[Callable[[mujoco.MjSpec, Path], None]] = (),
) -> tuple[mujoco.MjModel, Path]:
    """Compile an MJCF file (the shipped ``gimbal.xml`` by default).

    ``edits`` change the model specification before it compiles (structural
    changes: :func:`gimbal_sim.plant.drive.drive_edit`,
    :func:`gimbal_sim.plant.compliance.mode_edit`); each is called with the
    specification and the file's path (for its error messages). Without them
    the file compiles directly, exactly as before.
    """
    resolved = model_path() if path is None else Path(path)
    if not resolved.is_file():
        raise SpecError(f"model = {str(resolved)!r}: no such file")
    try:
        if not edits:
            return mujoco.MjModel.from_xml_path(str(resolved)), resolved
        spec = mujoco.MjSpec.from_file(str(resolved))
        for edit in edits:
            edit(spec, resolved)
        return spec.compile(), resolved
    except ValueError as err:
        raise SpecError(f"model = {str(resolved)!r} does not compile: {err}") from None


@dataclass(frozen=True)
class PlantVariation:
    """One gimbal's departure from the nominal model (see :meth:`GimbalPlant.vary`).

    Attributes
    ----------
    inertia, friction, damping, cable_stiffness : float
        Factors (> 0) on the masses and inertias of the two frames and the
        payload, on the Coulomb (and breakaway) friction, the viscous damping
        and the cable stiffness of both axes.
    imbalance : (3,) m
        Added to the payload's centre-of-mass offset (payload frame).
    outer_imbalance : (3,) m
        Added to the outer frame's centre-of-mass offset (outer-frame coordinates).
    """

    inertia: float = 1.0
    friction: float = 1.0
    damping: float = 1.0
    cable_stiffness: float = 1.0
    imbalance: tuple[float, float, float] = (0.0, 0.0, 0.0)
    outer_imbalance: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for key in ("inertia", "friction", "damping", "cable_stiffness"):
            require_positive(key, getattr(self, key))
        for key in ("imbalance", "outer_imbalance"):
            require_finite(key, require_shape(key, getattr(self, key), (3,)))
