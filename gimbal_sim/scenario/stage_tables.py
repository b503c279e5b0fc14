"""The stage tables of a scenario parsed into what :class:`~gimbal_sim.scenario.loader.Scenario`
holds: ``[sensors]`` (:func:`sensor_stage`), a carrier or command profile
(:func:`profile_stage`), ``[controller]`` with its per-filter tables
(:func:`controller_choice`), the check of a sensor preset against the plant
(:func:`check_pair_distance`), and a parsed stage described for JSON
(:func:`describe_stage`). Each refuses a bad value naming its table.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.control import ControllerChoice, controller_stage
from gimbal_sim.filters import FILTERS
from gimbal_sim.plugins import StagePlan, plan_of
from gimbal_sim.profiles import Profile, component_from_mapping
from gimbal_sim.sensors import SensorSuiteSpec, load_preset
from gimbal_sim.signals import SensorGeometry
from gimbal_sim.stages import Profile as ProfileStage
from gimbal_sim.stages import Sensors
from gimbal_sim.validation import SpecError

SensorsStage = SensorSuiteSpec | StagePlan
ProfileChoice = tuple[Any, ...] | StagePlan
"""A profile: its component specs (the sum of shipped waveforms), or a user stage."""


def sensor_stage(value: Any, context: str = "[sensors]") -> SensorsStage:
    """``[sensors]``: a preset name, ``{preset = NAME}``, inline specs or a user stage."""
    plan = plan_of(value, "sensors", Sensors)
    if plan is not None:
        return plan
    if isinstance(value, SensorSuiteSpec):
        return value
    if isinstance(value, str):
        return load_preset(value)
    if not isinstance(value, Mapping):
        raise SpecError(
            f"{context} = {value!r}; allowed: a preset name, a table, a SensorSuiteSpec, "
            "a class or a dotted path"
        )
    if "preset" in value:
        if len(value) > 1:
            others = ", ".join(sorted(set(value) - {"preset"}))
            raise SpecError(
                f"{context} gives preset = {value['preset']!r} and also {others}; give a preset "
                "name alone, or the whole sensor description inline"
            )
        if not isinstance(value["preset"], str):
            raise SpecError(f"{context} preset = {value['preset']!r} is not a preset name")
        return load_preset(value["preset"])
    return SensorSuiteSpec.from_mapping(value, context)


def profile_stage(
    value: Any, channels: tuple[str, ...], key: str, base_dir: Path | None = None
) -> ProfileChoice:
    """A carrier or command: a list of component tables or specs, or a user profile stage."""
    plan = plan_of(value, key, ProfileStage)
    if plan is not None:
        return plan
    if isinstance(value, Mapping | str) or not isinstance(value, list | tuple):
        raise SpecError(
            f"{key} = {value!r}; allowed: an array of tables ([[{key}]]), a profile class, a "
            f"dotted path, or one table whose type is a dotted path ([{key}])"
        )
    specs = tuple(
        component_from_mapping(c, f"{key} {i}", base_dir) if isinstance(c, Mapping) else c
        for i, c in enumerate(value)
    )
    Profile(specs, channels)  # checks every component's channels now
    return specs


def controller_choice(value: Any) -> tuple[ControllerChoice, dict[str, ControllerChoice]]:
    """``[controller]``, with its optional ``[controller.per_filter.NAME]`` tables.

    A lag-adding filter (a 20 Hz low-pass inside a 25 Hz loop) needs gentler
    gains than the rest; ``per_filter`` gives them, each table overriding the
    base table's keys when the scenario runs that filter::

        [controller]
        type = "pi"
        kp = [1.74, 0.454]
        [controller.per_filter.lowpass]
        kp = [0.558, 0.145]
    """
    if not isinstance(value, Mapping) or "per_filter" not in value:
        return controller_stage(value), {}
    base = dict(value)
    tables = base.pop("per_filter")
    if not isinstance(tables, Mapping) or not all(isinstance(t, Mapping) for t in tables.values()):
        raise SpecError(
            f"per_filter = {tables!r}; a table of filter name → table of controller keys "
            "([controller.per_filter.lowpass]) is required"
        )
    unknown = sorted(set(tables) - set(FILTERS))
    if unknown:
        raise SpecError(
            f"per_filter names unknown filter(s) {', '.join(unknown)}; allowed: "
            + ", ".join(FILTERS)
        )
    per_filter = {name: controller_stage({**base, **table}) for name, table in tables.items()}
    return controller_stage(base), per_filter


def check_pair_distance(sensors: SensorsStage, geometry: SensorGeometry) -> None:
    """Refuse a sensor preset whose ``[pairs] distance_m`` is not the plant's pair distance.

    The plant (model and ``[plant.parameters] pair_distance``) owns d; a
    preset states the d its pair-combined noise was converted with, and the
    two must agree, or the angular-acceleration noise would be silently
    rescaled by (d_plant/d_preset)².
    """
    if not isinstance(sensors, SensorSuiteSpec) or sensors.pair_distance is None:
        return
    plant_d = np.asarray(geometry.pair_distance, dtype=float)
    if not np.allclose(plant_d, sensors.pair_distance, rtol=1e-9, atol=0.0):
        raise SpecError(
            f"[sensors] pair distance_m = {sensors.pair_distance!r} m, but the plant's "
            f"accelerometer pairs sit at d = {plant_d.tolist()} m (azimuth, elevation); the "
            "plant owns d: set [plant.parameters] pair_distance to the preset's, or give "
            "the preset's [pairs] values for the plant's d"
        )


def describe_stage(stage: Any) -> Any:
    """A JSON-ready description of a parsed stage (its spec's fields, or a plan's type)."""
    if isinstance(stage, StagePlan):
        return {"type": stage.name, **{k: repr(v) for k, v in stage.kwargs.items()}}
    if dataclasses.is_dataclass(stage):
        return {"class": type(stage).__name__, **dataclasses.asdict(stage)}
    if isinstance(stage, tuple):
        return [describe_stage(s) for s in stage]
    return stage
