"""The structural mode: a compliant coupling between each axis's motor side and its load.

A real gimbal's rate loop is limited by its first structural mode (yoke,
bearing or payload mount). Per axis, :class:`~gimbal_sim.plant.model.GimbalParameters`
``resonance_hz`` and ``resonance_damping`` put a second hinge in series with
the axis's joint, about the same axis, with a torsional stiffness k and a
damping c: a two-inertia system.

Which inertia goes where (the joint added, and the bodies on each side):

=========  ===================================  ===================================
axis       motor side J_m (the axis's joint)    load side J_l (the mode joint)
=========  ===================================  ===================================
azimuth    rotor (armature) + outer frame       inner frame + payload
           (yoke)                               (``azimuth_mode``, first joint of
                                                ``inner_frame``)
elevation  rotor (armature) + inner frame       payload (``elevation_mode``, joint
           (ring)                               of ``payload``)
=========  ===================================  ===================================

The encoder (the ``*_angle``/``*_rate`` joint sensors) reads the axis's own
joint, the motor side; the gyro and the accelerometers, on the payload, read
the load side, as on real hardware. The line of sight is the payload's.

From the joint-space inertia M at the model's reference pose (``mj_fullM``;
both joints turn about the same axis, so M_lm = M_ll), J_l = M_ll and
J_m = M_mm − M_ll. With the reduced inertia J_r = J_m J_l/(J_m + J_l), the
requested resonance ω_r and damping ratio ζ give

.. math::

    k = J_r\\,\\omega_r^2,\\qquad c = 2\\,\\zeta\\,J_r\\,\\omega_r,

so that ω_r = √(k (J_m + J_l)/(J_m J_l)) (the free–free resonance of the two
inertias) and the anti-resonance of the motor-side (encoder) response is
ω_a = √(k/J_l) = ω_r √(J_m/(J_m + J_l)).

Integration: implicitfast integrates joint damping implicitly but the spring
explicitly (semi-implicit Euler), whose oscillation at step h has the
frequency ω_d = (2/h)·asin(ωh/2): a relative error ≈ (ωh)²/24, stable only for
ωh < 2. :data:`STEPS_PER_PERIOD` = 20 physics steps per period of the mode
(ωh = 0.31) keeps the error at 0.4 %; a plant refuses a coarser physics rate
and names the rate the mode needs. At exactly that rate (3 kHz for a 150 Hz
mode, ζ = 0.02) the simulated torque → gyro response stays within 0.7 dB and
2.5° of the exact ZOH model from 1 to 400 Hz (``tests/plant/test_structural_mode.py``).

k and c are fixed when the plant is built: :meth:`GimbalPlant.vary`'s inertia
factor f moves a varied gimbal's mode to ω_r/√f, as it would on hardware.
The mode joints start undeflected at a reset; under gravity and imbalance
their equilibrium is a few µrad away, a transient that the mode's own
damping removes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from gimbal_sim.signals import AXES
from gimbal_sim.validation import SpecError

MODE_JOINTS = ("azimuth_mode", "elevation_mode")
"""Names of the joints a structural mode adds, per axis."""

_LOAD_BODIES = ("inner_frame", "payload")
"""The body whose first joint is the mode joint of each axis (the load side's root)."""

STEPS_PER_PERIOD = 20
"""Physics steps per period of the mode that the plant requires (module docstring)."""

# joint attributes that define the joint's physics (everything but its identity);
# copied when the elevation joint moves behind the azimuth mode joint
_IDENTITY = frozenset(
    {"id", "name", "parent", "signature", "info", "classname", "frame", "compiler"}
)


def _hinge_axis(spec: mujoco.MjSpec, axis: int) -> np.ndarray:
    return np.array(spec.joint(AXES[axis]).axis, dtype=float)


def add_mode_joints(spec: mujoco.MjSpec, active: tuple[bool, bool], path: Path) -> None:
    """Add the mode joint of each ``active`` axis (azimuth, elevation) to ``spec``, in place.

    The joints get no stiffness or damping here: :func:`set_mode` computes
    them from the compiled model's inertias. The azimuth mode joint must
    come before the elevation joint in ``inner_frame`` (MuJoCo composes a
    body's joints in order, so the azimuth axis would otherwise tilt with
    elevation): the elevation joint is removed and added again after it,
    every attribute kept.
    """
    for axis, on in enumerate(active):
        if not on:
            continue
        body = spec.body(_LOAD_BODIES[axis])
        if body is None or spec.joint(AXES[axis]) is None:
            raise SpecError(
                f"model {path}: resonance_hz on {AXES[axis]} needs a body "
                f"{_LOAD_BODIES[axis]!r} and a joint {AXES[axis]!r}"
            )
        hinge = _hinge_axis(spec, axis)
        existing = list(body.joints)
        moved = [_attributes(j) for j in existing]
        for joint in existing:
            spec.delete(joint)
        body.add_joint(name=MODE_JOINTS[axis], type=mujoco.mjtJoint.mjJNT_HINGE, axis=hinge)
        for attributes in moved:
            joint = body.add_joint(name=attributes.pop("name"))
            for key, value in attributes.items():
                setattr(joint, key, value)


def mode_edit(active: tuple[bool, bool]) -> Callable[[mujoco.MjSpec, Path], None] | None:
    """The edit of the model specification that adds the ``active`` axes' mode joints
    (None for rigid axes); see :func:`gimbal_sim.plant.model.load_model`."""
    if not any(active):
        return None
    return lambda spec, path: add_mode_joints(spec, active, path)


def _attributes(joint: mujoco.MjsJoint) -> dict:
    """A joint's name and physics attributes, as copies that outlive the joint."""
    out: dict = {"name": joint.name}
    for key in dir(joint):
        value = getattr(joint, key)
        if key.startswith("_") or key in _IDENTITY or callable(value):
            continue
        if isinstance(value, np.ndarray):
            value = value.copy()
        elif isinstance(value, mujoco.MjDoubleVec):
            value = list(value)
        out[key] = value
    return out


def mode_dofs(model: mujoco.MjModel) -> tuple[int, int]:
    """The dof of each axis's mode joint, −1 where the axis has none."""
    out = []
    for name in MODE_JOINTS:
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        out.append(-1 if joint < 0 else int(model.jnt_dofadr[joint]))
    return out[0], out[1]


def two_inertias(model: mujoco.MjModel, axis: int) -> tuple[float, float]:
    """(J_m, J_l) in kg·m² of ``axis``'s two-inertia system at the reference pose (qpos0).

    J_l = M_ll and J_m = M_mm − M_ll from the joint-space inertia M, m being
    the axis's joint and l its mode joint (module docstring).
    """
    load = mode_dofs(model)[axis]
    if load < 0:
        raise SpecError(f"{AXES[axis]} has no structural mode (resonance_hz)")
    motor = int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, AXES[axis])])
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return float(full[motor, motor] - full[load, load]), float(full[load, load])


def set_mode(
    model: mujoco.MjModel, resonance_hz: tuple[float, float], damping: tuple[float, float]
) -> None:
    """Write k and c of each axis's mode (resonance ω_r = 2π·``resonance_hz``, ratio ζ).

    k = J_r ω_r², c = 2 ζ J_r ω_r with J_r = J_m J_l/(J_m + J_l) (module
    docstring); an axis whose frequency is 0 has no mode joint and is skipped.
    """
    for axis, dof in enumerate(mode_dofs(model)):
        if dof < 0:
            continue
        motor, load = two_inertias(model, axis)
        reduced = motor * load / (motor + load)
        omega = 2.0 * math.pi * resonance_hz[axis]
        model.jnt_stiffness[model.dof_jntid[dof]] = reduced * omega**2
        model.dof_damping[dof] = 2.0 * damping[axis] * reduced * omega


def check_physics_rate(resonance_hz: tuple[float, float], timestep: float) -> None:
    """Refuse a physics step too coarse for the mode (:data:`STEPS_PER_PERIOD` per period)."""
    for axis, frequency in enumerate(resonance_hz):
        needed = STEPS_PER_PERIOD * frequency
        if frequency > 0 and 1.0 / timestep < needed * (1 - 1e-12):
            raise SpecError(
                f"resonance_hz = {frequency:g} on {AXES[axis]} needs physics_rate ≥ "
                f"{needed:g} Hz ({STEPS_PER_PERIOD} steps per period of the mode); the "
                f"physics rate is {1.0 / timestep:g} Hz: raise [plant] physics_rate "
                "(the control rate can stay)"
            )
