"""The motor drive: the ideal current-mode drive (a first-order lag) or MuJoCo's ``dcmotor``.

``[plant] drive = "ideal"`` (the default) keeps the MJCF's ``general``
actuators: the torque command, clamped to the torque limit, reaches the joint
through the electrical lag ``motor_time_constant``.

``[plant.drive]`` with ``type = "dcmotor"`` replaces both gimbal motors, in the
model specification before it compiles (:func:`drive_edit`), by MuJoCo's
native ``dcmotor`` actuator: a brushed-equivalent DC motor with torque
constant K = Kt = Ke, terminal resistance R and winding inductance L (the
armature current is an actuator state, integrated exactly), back-EMF K·q̇,
a bus-voltage limit and cogging A·sin(N·q + φ) (q the joint angle, N the
number of cogging periods per revolution, MuJoCo's "poles"):

.. math::

    L\\,\\frac{di}{dt} = v - R\\,i - K\\dot q, \\qquad
    \\tau = \\operatorname{clip}(K\\,i, \\pm\\tau_{max}) + A \\sin(N q + \\varphi).

The current loop (``current_loop = true``, the default) is MuJoCo's dcmotor
controller with a torque feed-forward input only (``input = "ff"``, no PID
gains): the torque command τ_c (N·m) sets the drive voltage

.. math::

    v = \\operatorname{clip}\\big((R/K)\\,\\tau_c + K\\dot q,\\; \\pm V_{bus}\\big),

compensating back-EMF as a current-controlled driver does, so that
i → τ_c/K with the electrical time constant L/R (a first-order current loop
of bandwidth R/(2πL)) until the bus voltage saturates; beyond that the
back-EMF brakes the axis (the base-to-payload coupling path a real drive
has at speed). ``current_loop = false`` is a voltage-mode amplifier:
v = clip((R/K)·τ_c, ±V_bus), and the back-EMF acts as a viscous drag K²/R
on the relative motion of stator and rotor at all times.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from gimbal_sim.plant.model import MOTORS, GimbalParameters, convert_unit_keys
from gimbal_sim.signals import AXES
from gimbal_sim.validation import (
    SpecError,
    as_float,
    per_axis,
    require_bool,
    require_choice,
    require_positive,
    spec_from_mapping,
)

DRIVE_TYPES = ("ideal", "dcmotor")

DRIVE_UNITS = {"inductance": "mh", "cogging_torque": "mnm", "cogging_phase": "deg"}
"""``[plant.drive]`` keys that may also be given in a datasheet unit
(a name of :data:`gimbal_sim.units.UNITS`)."""

_DCMOTOR_KEYS = (
    "torque_constant",
    "resistance",
    "inductance",
    "bus_voltage",
    "cogging_torque",
    "cogging_poles",
    "cogging_phase",
    "current_loop",
)
_REQUIRED = ("torque_constant", "resistance", "inductance", "bus_voltage")
_CURRENT_LOOP_INPUT = mujoco.mjtCtrlInput.mjINPUT_FF
_VOLTAGE_INPUT = mujoco.mjtCtrlInput.mjINPUT_VOLTAGE

PerAxis = float | tuple[float, float]


@dataclass(frozen=True)
class DriveSpec:
    """The motor drive of both gimbal axes (per-axis values: a number or (azimuth, elevation)).

    Attributes
    ----------
    type : {"ideal", "dcmotor"}
        ``"ideal"``: the MJCF's first-order lag; no other key applies.
    torque_constant : float or (2,), N·m/A
        K = Kt = Ke (equivalently V·s/rad), > 0.
    resistance : float or (2,), Ω
        Terminal (phase-to-phase) resistance R, > 0.
    inductance : float or (2,), H
        Winding inductance L, > 0; TOML also ``inductance_mh``.
    bus_voltage : float, V
        Supply voltage: the drive voltage saturates at ±V_bus.
    cogging_torque : float or (2,), N·m
        Cogging amplitude A ≥ 0; TOML also ``cogging_torque_mnm``.
    cogging_poles : int or (2,)
        N, cogging periods per revolution (MuJoCo's ``poles``), a whole number ≥ 0.
    cogging_phase : float or (2,), rad
        φ; TOML also ``cogging_phase_deg``.
    current_loop : bool
        True: MuJoCo's back-EMF-compensating current drive; False: a
        voltage-mode amplifier (module docstring).
    """

    type: str = "ideal"
    torque_constant: PerAxis | None = None
    resistance: PerAxis | None = None
    inductance: PerAxis | None = None
    bus_voltage: float | None = None
    cogging_torque: PerAxis = 0.0
    cogging_poles: int | tuple[int, int] = 0
    cogging_phase: PerAxis = 0.0
    current_loop: bool = True

    def __post_init__(self) -> None:
        require_choice("type", self.type, DRIVE_TYPES)
        if self.type == "ideal":
            given = [k for k in _DCMOTOR_KEYS if getattr(self, k) != _DEFAULTS[k]]
            if given:
                raise SpecError(
                    f"drive type = 'ideal' takes no {', '.join(given)}; those keys are for "
                    "type = 'dcmotor'"
                )
            return
        missing = [k for k in _REQUIRED if getattr(self, k) is None]
        if missing:
            raise SpecError(
                f"drive type = 'dcmotor' needs {', '.join(missing)} (torque_constant N·m/A, "
                "resistance Ω, inductance H, bus_voltage V)"
            )
        for key in ("torque_constant", "resistance", "inductance"):
            require_positive(key, getattr(self, key))
            object.__setattr__(self, key, per_axis(key, getattr(self, key)))
        object.__setattr__(self, "bus_voltage", as_float("bus_voltage", self.bus_voltage))
        require_positive("bus_voltage", self.bus_voltage)
        object.__setattr__(
            self, "cogging_torque", per_axis("cogging_torque", self.cogging_torque, minimum=0.0)
        )
        object.__setattr__(self, "cogging_phase", per_axis("cogging_phase", self.cogging_phase))
        poles = per_axis("cogging_poles", self.cogging_poles, minimum=0.0)
        if any(p != round(p) for p in poles) or any(
            isinstance(p, float) for p in np.atleast_1d(self.cogging_poles)
        ):
            raise SpecError(
                f"cogging_poles = {self.cogging_poles!r} is not a whole number; allowed: an "
                "integer ≥ 0 (cogging periods per revolution), or a pair of them"
            )
        object.__setattr__(self, "cogging_poles", tuple(int(p) for p in poles))
        require_bool("current_loop", self.current_loop)

    @property
    def is_dcmotor(self) -> bool:
        return self.type == "dcmotor"

    @property
    def electrical_time_constant(self) -> np.ndarray:
        """L/R per axis (s): the current loop's time constant, 1/(2π·bandwidth)."""
        return np.asarray(self.inductance) / np.asarray(self.resistance)

    @property
    def back_emf_damping(self) -> np.ndarray:
        """K²/R per axis (N·m·s/rad): the drag of an uncompensated back-EMF."""
        return np.asarray(self.torque_constant) ** 2 / np.asarray(self.resistance)

    @classmethod
    def from_value(cls, value: Any) -> DriveSpec:
        """``[plant] drive``: a type name, or a ``[plant.drive]`` table (datasheet units)."""
        if isinstance(value, DriveSpec):
            return value
        if isinstance(value, str):
            require_choice("drive", value, DRIVE_TYPES)
            return cls(type=value)
        if not isinstance(value, Mapping):
            raise SpecError(
                f"drive = {value!r}; allowed: {' or '.join(map(repr, DRIVE_TYPES))}, or a "
                "[plant.drive] table with type = 'dcmotor'"
            )
        return spec_from_mapping(cls, convert_unit_keys(value, DRIVE_UNITS), "[plant.drive]")


_DEFAULTS = {k: DriveSpec.__dataclass_fields__[k].default for k in _DCMOTOR_KEYS}


def drive_edit(drive: DriveSpec) -> Callable[[mujoco.MjSpec, Path], None] | None:
    """The edit of the model specification that ``drive`` needs (None for the ideal drive)."""
    if not drive.is_dcmotor:
        return None

    def edit(spec: mujoco.MjSpec, path: Path) -> None:
        for axis, name in enumerate(MOTORS):
            actuator = spec.actuator(name)
            if actuator is None:
                raise SpecError(
                    f"model {path}: drive dcmotor: the model has no actuator {name!r} to replace"
                )
            k = drive.torque_constant[axis]
            limit = np.array(actuator.forcerange, dtype=float)
            loop = drive.current_loop
            actuator.set_to_dcmotor(
                motorconst=[k, k],
                resistance=drive.resistance[axis],
                inductance=[drive.inductance[axis], 0.0],
                cogging=[
                    drive.cogging_torque[axis],
                    drive.cogging_poles[axis],
                    drive.cogging_phase[axis],
                ],
                # no PID gains: the torque feed-forward alone, Vmax the bus
                controller=[0.0, 0.0, 0.0, 0.0, 0.0, drive.bus_voltage if loop else 0.0],
                ctrlspec=int(_CURRENT_LOOP_INPUT if loop else _VOLTAGE_INPUT),
            )
            actuator.forcerange = limit
            actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE

    return edit


def command_scale(
    model: mujoco.MjModel, motors: np.ndarray, drive: DriveSpec, p: GimbalParameters
) -> np.ndarray | None:
    """Finish the compiled model for ``drive``; the factor from torque command to control.

    The current-loop and the ideal drive take the torque command (N·m) as
    their control (None: factor 1). A voltage-mode drive takes a voltage:
    the factor is R/K (V per N·m) and the control range is the bus voltage.
    """
    if not drive.is_dcmotor:
        return None
    if p.motor_time_constant is not None:
        raise SpecError(
            f"motor_time_constant = {p.motor_time_constant!r} with drive 'dcmotor': the "
            "dcmotor's electrical time constant is inductance/resistance; give those in "
            "[plant.drive] instead"
        )
    if drive.current_loop:
        return None
    model.actuator_ctrlrange[motors] = [[-drive.bus_voltage, drive.bus_voltage]] * len(AXES)
    return np.asarray(drive.resistance) / np.asarray(drive.torque_constant)
