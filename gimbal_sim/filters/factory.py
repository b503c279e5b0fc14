"""Filters by name, spec, class or dotted path: ``make_filter("kalman")``,
``make_filter({"type": "lowpass"})``, ``make_filter(MyFilter)``,
``make_filter("my_package.filters:MyFilter")``.

A spec mapping (a TOML table or a dict) names the filter in ``type`` and sets
any of that filter's spec fields; unknown keys are refused::

    [filter]
    type = "lowpass"
    order = 2
    cutoff_hz = 20.0

``make_filter`` passes the sensor specs on to the filters that derive their
noise from them (``kalman``); the others ignore them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gimbal_sim.filters.complementary import ComplementaryFilter, ComplementarySpec
from gimbal_sim.filters.kalman import FusionKalmanFilter, FusionKalmanSpec
from gimbal_sim.filters.lowpass import LowPassFilter, LowPassSpec
from gimbal_sim.filters.passthrough import PassThrough, PassThroughSpec
from gimbal_sim.filters.prediction import ForwardLinearPredictor, ForwardLinearPredictorSpec
from gimbal_sim.plugins import StagePlan, plan_of
from gimbal_sim.signals import SensorGeometry
from gimbal_sim.stages import Filter
from gimbal_sim.validation import SpecError, spec_from_mapping

FilterSpec = (
    PassThroughSpec
    | LowPassSpec
    | ForwardLinearPredictorSpec
    | FusionKalmanSpec
    | ComplementarySpec
)

FILTERS: dict[str, tuple[type, type]] = {
    "passthrough": (PassThroughSpec, PassThrough),
    "lowpass": (LowPassSpec, LowPassFilter),
    "flp": (ForwardLinearPredictorSpec, ForwardLinearPredictor),
    "kalman": (FusionKalmanSpec, FusionKalmanFilter),
    "complementary": (ComplementarySpec, ComplementaryFilter),
}
"""Filter name → (spec class, filter class)."""


def _unknown(name: Any, context: str) -> SpecError:
    where = f"{context}: " if context else ""
    return SpecError(
        f"{where}filter type {name!r} is not known; allowed: {', '.join(map(repr, FILTERS))}"
    )


def filter_spec(value: str | Mapping[str, Any] | FilterSpec, context: str = "") -> FilterSpec:
    """The spec of a filter given by name (its defaults), by mapping with ``type``, or as is."""
    if isinstance(value, str):
        if value not in FILTERS:
            raise _unknown(value, context)
        return FILTERS[value][0]()
    if isinstance(value, Mapping):
        fields = dict(value)
        if "type" not in fields:
            where = f"{context}: " if context else ""
            allowed = ", ".join(map(repr, FILTERS))
            raise SpecError(f"{where}a filter table needs a 'type' key; allowed: {allowed}")
        name = fields.pop("type")
        if not isinstance(name, str) or name not in FILTERS:
            raise _unknown(name, context)
        return spec_from_mapping(FILTERS[name][0], fields, context or f"filter {name!r}")
    for spec_class, _ in FILTERS.values():
        if isinstance(value, spec_class):
            return value
    raise SpecError(
        f"{value!r} is neither a filter name, a mapping with 'type', nor a filter spec"
    )


def filter_name(spec: FilterSpec) -> str:
    """The name under which ``spec``'s filter is known."""
    for name, (spec_class, _) in FILTERS.items():
        if isinstance(spec, spec_class):
            return name
    raise SpecError(f"{spec!r} is not a filter spec")


def filter_stage(value: Any, context: str = "") -> FilterSpec | StagePlan:
    """A shipped filter's spec, or the :class:`~gimbal_sim.plugins.StagePlan` of a user's.

    ``value`` is a shipped name, a table with ``type`` (a shipped name or a
    dotted path), a shipped spec, a filter class, a dotted path or a filter
    instance (see :mod:`gimbal_sim.plugins`).
    """
    plan = plan_of(value, "filter", Filter)
    return plan if plan is not None else filter_spec(value, context)


def make_filter(
    value: Any,
    *,
    gyro: Any = None,
    accelerometer: Any = None,
    geometry: SensorGeometry | None = None,
) -> Filter:
    """A new filter from anything :func:`filter_stage` accepts.

    ``gyro`` and ``accelerometer`` (sensor specs) and ``geometry`` (the pair
    distances the filter assumes; the nominal model's when None) go to the
    filters whose constructor takes them: ``kalman`` derives its noise from
    the sensor specs, ``kalman`` and ``complementary`` use the geometry, and
    a user's filter gets whichever of them its constructor names.
    """
    stage = filter_stage(value)
    if not isinstance(stage, StagePlan):
        stage = StagePlan(FILTERS[filter_name(stage)][1], {"spec": stage}, filter_name(stage))
    return stage.build(gyro=gyro, accelerometer=accelerometer, geometry=geometry)
