"""Controllers by name, table, spec, class or dotted path: what ``[controller]`` means.

The ``type`` names the rate loop and its torque compensation; two tables put
a wrapper around any of them::

    [controller]
    type = "pi_dob_ff"            # pi | pid, then _dob (observer), then _ff (friction)
    kp = [1.74, 0.454]            # the rate loop's keys (RateControllerSpec)
    [controller.dob]              # DisturbanceObserverSpec (types with _dob only)
    bandwidth_hz = 80.0
    [controller.friction]         # FrictionFeedforwardSpec (types with _ff only)
    smoothing_rate = 0.03
    [controller.pointing]         # PointingSpec: an angle-hold loop over it (any type)
    kp = 31.4
    [controller.calibration]      # ZeroRateCalibrationSpec: a zero-rate calibration first
    duration = 0.5
    [[controller.shaping]]        # ShapingSection: torque shaping, one entry per section
    type = "notch"                # notch | lowpass | leadlag (gimbal_sim.control.shaping)
    frequency_hz = 150.0
    width_hz = 60.0

Why types for the compensation and tables for the wrappers: the observer and
the feed-forward live inside the rate loop's saturation (one controller,
:class:`~gimbal_sim.control.compensated.CompensatedRateController`), while
the pointing loop and the calibration wrap any controller, so a type for
each of their combinations would only multiply the names.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from gimbal_sim.control.calibration import ZeroRateCalibration, ZeroRateCalibrationSpec
from gimbal_sim.control.compensated import CompensatedRateController, type_name
from gimbal_sim.control.dob import DisturbanceObserverSpec
from gimbal_sim.control.friction import FrictionFeedforwardSpec
from gimbal_sim.control.pointing import PointingController, PointingSpec
from gimbal_sim.control.rate import RateController, RateControllerSpec
from gimbal_sim.control.shaping import ShapingSection, TorqueShaping, shaping_sections
from gimbal_sim.plugins import StagePlan, plan_of
from gimbal_sim.stages import Controller
from gimbal_sim.units import DEG
from gimbal_sim.validation import SpecError, as_float, require_choice, spec_from_mapping


@dataclass(frozen=True, kw_only=True)
class ControllerSpec:
    """A shipped controller beyond the plain PI/PID: its rate loop and the parts around it.

    Attributes
    ----------
    rate : RateControllerSpec
        The PI/PID rate loop.
    dob : DisturbanceObserverSpec or None
        A disturbance observer inside the rate loop.
    friction : FrictionFeedforwardSpec or None
        A friction feed-forward inside the rate loop.
    pointing : PointingSpec or None
        A pointing loop over the rate loop.
    calibration : ZeroRateCalibrationSpec or None
        A zero-rate calibration before the loop closes.
    shaping : tuple of ShapingSection
        Torque-command shaping between the rate loop and the motor (empty: none).
    """

    rate: RateControllerSpec
    dob: DisturbanceObserverSpec | None = None
    friction: FrictionFeedforwardSpec | None = None
    pointing: PointingSpec | None = None
    calibration: ZeroRateCalibrationSpec | None = None
    shaping: tuple[ShapingSection, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "shaping", shaping_sections(self.shaping))

    @property
    def type(self) -> str:
        """The ``type`` of this composition's rate loop (``"pi_dob"``, ...)."""
        return type_name(self.rate, self.dob is not None, self.friction is not None)


ControllerChoice = RateControllerSpec | ControllerSpec | StagePlan
"""What :func:`controller_stage` returns: a shipped spec, or a user's controller to build."""

_RATE_LOOPS = {
    "pi": RateControllerSpec(kd=0.0),
    # kd = 0.2·J: the derivative acts like 20 % more inertia, damping the
    # resonance the cable spring and the loop delay leave.
    "pid": RateControllerSpec(kd=(2.2e-3, 5.8e-4), derivative_time_constant=1e-3),
}
_COMPENSATION = {
    "": {},
    "_dob": {"dob": DisturbanceObserverSpec()},
    "_ff": {"friction": FrictionFeedforwardSpec()},
    "_dob_ff": {"dob": DisturbanceObserverSpec(), "friction": FrictionFeedforwardSpec()},
}
_PART_SPECS = {
    "dob": DisturbanceObserverSpec,
    "friction": FrictionFeedforwardSpec,
    "pointing": PointingSpec,
    "calibration": ZeroRateCalibrationSpec,
}
_WRAPPERS = ("pointing", "calibration")

CONTROLLER_TYPES: dict[str, RateControllerSpec | ControllerSpec] = {
    loop + suffix: ControllerSpec(rate=rate, **parts) if parts else rate
    for suffix, parts in _COMPENSATION.items()
    for loop, rate in _RATE_LOOPS.items()
}
"""The named controllers and their default specs: ``pi``, ``pid`` (:class:`RateControllerSpec`),
``pi_dob``, ``pid_dob``, ``pi_ff``, ``pid_ff``, ``pi_dob_ff``, ``pid_dob_ff``
(:class:`ControllerSpec`)."""

_DERIVATIVE_KEYS = ("kd", "derivative_time_constant", "derivative_on")


def controller_tables(name: str) -> dict[str, type]:
    """The sub-tables a controller type allows, and their spec classes."""
    spec = CONTROLLER_TYPES[name]
    return {
        key: cls
        for key, cls in _PART_SPECS.items()
        if key in _WRAPPERS or (isinstance(spec, ControllerSpec) and getattr(spec, key))
    }


def _rate_spec(name: str, items: dict[str, Any]) -> RateControllerSpec:
    base = CONTROLLER_TYPES[name]
    if not any((base.rate if isinstance(base, ControllerSpec) else base).kd):
        given = [k for k in _DERIVATIVE_KEYS if k in items]
        if given:
            raise SpecError(
                f"{', '.join(given)} given for type = {name!r}, which has no derivative; "
                f"use type = {'pid' + name[2:]!r}"
            )
    if "secant_elevation_limit_deg" in items:
        if "secant_elevation_limit" in items:
            raise SpecError("give secant_elevation_limit or secant_elevation_limit_deg, not both")
        degrees = as_float("secant_elevation_limit_deg", items.pop("secant_elevation_limit_deg"))
        if not 0 < degrees < 90:
            raise SpecError(
                f"secant_elevation_limit_deg = {degrees!r} is outside the allowed range (0, 90)"
            )
        items["secant_elevation_limit"] = degrees * DEG
    rate = base.rate if isinstance(base, ControllerSpec) else base
    return spec_from_mapping(RateControllerSpec, {**asdict(rate), **items}, f"controller {name!r}")


def _from_table(value: Mapping[str, Any]) -> RateControllerSpec | ControllerSpec:
    items = dict(value)
    name = items.pop("type", None)
    require_choice("controller type", name, CONTROLLER_TYPES)
    allowed = controller_tables(name)
    base = CONTROLLER_TYPES[name]
    parts: dict[str, Any] = {}
    for key, cls in _PART_SPECS.items():
        default = getattr(base, key, None) if isinstance(base, ControllerSpec) else None
        table = items.pop(key, None)
        if table is None:
            parts[key] = default
            continue
        if key not in allowed:
            suffix = "_dob" if key == "dob" else "_ff"
            raise SpecError(
                f"{key} table given for type = {name!r}, which has none; use a type with "
                f"{suffix} ({', '.join(n for n in CONTROLLER_TYPES if suffix in n)})"
            )
        if not isinstance(table, Mapping):
            raise SpecError(f"{key} = {table!r} is not a table ([controller.{key}])")
        merged = {**(asdict(default) if default is not None else {}), **table}
        parts[key] = spec_from_mapping(cls, merged, f"controller {name!r} {key}")
    shaping = shaping_sections(items.pop("shaping", ()))
    rate = _rate_spec(name, items)
    if not any(parts.values()) and not shaping:
        return rate
    return ControllerSpec(rate=rate, shaping=shaping, **parts)


def controller_stage(value: Any) -> ControllerChoice:
    """A shipped controller's spec, or the :class:`~gimbal_sim.plugins.StagePlan` of a user's.

    A name is one of :data:`CONTROLLER_TYPES` with its default parameters. A
    mapping has ``type`` (a name), overrides any :class:`RateControllerSpec`
    field, e.g. ``{"type": "pi", "kp": [0.4, 0.8], "ki": 12,
    "secant_elevation_limit_deg": 75}``, and may hold the tables of the
    module docstring; a type without a derivative (``"pi..."``) refuses
    derivative keys, one without ``_dob`` a ``dob`` table, one without
    ``_ff`` a ``friction`` table. A class, a dotted path
    (``"my_package.control:MyController"``), a table whose ``type`` is one, or
    an instance names a user's controller (see :mod:`gimbal_sim.plugins`).
    """
    plan = plan_of(value, "controller", Controller)
    if plan is not None:
        return plan
    if isinstance(value, RateControllerSpec | ControllerSpec):
        return value
    if isinstance(value, str):
        require_choice("controller", value, CONTROLLER_TYPES)
        return CONTROLLER_TYPES[value]
    if not isinstance(value, Mapping):
        raise SpecError(
            f"controller = {value!r} is not a name, a table, a RateControllerSpec, a class "
            "or a dotted path"
        )
    return _from_table(value)


def make_controller(value: Any, **context: Any) -> Controller:
    """A new controller from anything :func:`controller_stage` accepts.

    ``context`` goes to a user's controller whose constructor names it; the
    shipped ones use ``inertia``, ``friction`` and ``damping`` (the
    scenario's design values, per axis) where their spec gives none, and
    ignore the rest (``geometry``, ...).
    """
    stage = controller_stage(value)
    if isinstance(stage, StagePlan):
        return stage.build(**context)
    if isinstance(stage, RateControllerSpec):
        return RateController(stage)
    controller: Controller
    if stage.dob is None and stage.friction is None:
        controller = RateController(stage.rate)
    else:
        controller = CompensatedRateController(
            stage.rate,
            stage.dob,
            stage.friction,
            **{k: context.get(k) for k in ("inertia", "friction", "damping")},
        )
    if stage.shaping:
        controller = TorqueShaping(controller, stage.shaping)
    if stage.pointing is not None:
        controller = PointingController(controller, stage.pointing)
    if stage.calibration is not None:
        controller = ZeroRateCalibration(controller, stage.calibration)
    return controller
