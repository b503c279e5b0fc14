"""Scenarios: a whole closed-loop set-up in one TOML file.

A scenario names the model and its parameters, the sensors, the filter, the
controller, the carrier motion and the rate command. The shipped ones live in
``envs/`` (installed as ``gimbal_sim.envs``); a user's own file works the same
way. Every table is optional; what is left out takes the default below.

.. code-block:: toml

    description = "1 Hz carrier sway, 2° in pitch and 1° in roll"
    duration = 5.0                     # s, default length of `gimbal-sim run`
    control_rate = 1000.0              # Hz, a whole fraction of the physics rate

    [plant]
    model = "gimbal.xml"               # a shipped model, or a path
    physics_rate = 1000.0              # Hz; the model's timestep when absent
    [plant.parameters]                 # gimbal_sim.plant.GimbalParameters
    friction = [0.03, 0.02]            # N·m, (azimuth, elevation)

    [sensors]                          # gimbal_sim.sensors: a preset, or inline specs
    preset = "mpu6050"

    [filter]                           # gimbal_sim.filters.make_filter
    type = "kalman"

    [controller]                       # gimbal_sim.control.make_controller
    type = "pi"

    [[carrier]]                        # gimbal_sim.profiles components, carrier channels
    type = "sine"
    channel = "pitch"
    amplitude_deg = 2.0
    frequency_hz = 1.0

    [[command]]                        # components on the azimuth/elevation rate channels
    type = "square"
    channel = "elevation"
    amplitude_deg_per_s = 5.0
    frequency_hz = 1.0
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.control import make_controller
from gimbal_sim.filters import make_filter
from gimbal_sim.loop import ClosedLoop, LoopSpec
from gimbal_sim.plant import GimbalParameters, GimbalPlant
from gimbal_sim.profiles import make_profile
from gimbal_sim.resources import model_path, shipped_file
from gimbal_sim.sensors import SensorSuite, SensorSuiteSpec, load_preset
from gimbal_sim.signals import AXES, CARRIER_CHANNELS, SensorGeometry
from gimbal_sim.validation import SpecError, require_positive, spec_from_mapping

DEFAULT_SCENARIO = "sway"

_TOP_KEYS = {
    "description",
    "duration",
    "control_rate",
    "plant",
    "sensors",
    "filter",
    "controller",
    "carrier",
    "command",
}
_PLANT_KEYS = {"model", "physics_rate", "parameters"}


def sensor_suite_spec(table: Mapping[str, Any] | str) -> SensorSuiteSpec:
    """The ``[sensors]`` table: a preset name, ``{preset = NAME}``, or an inline preset."""
    if isinstance(table, str):
        return load_preset(table)
    if "preset" in table:
        if len(table) > 1:
            others = ", ".join(sorted(set(table) - {"preset"}))
            raise SpecError(
                f"[sensors] gives preset = {table['preset']!r} and also {others}; give a preset "
                "name alone, or the whole sensor description inline"
            )
        return load_preset(table["preset"])
    return SensorSuiteSpec.from_mapping(table, "[sensors]")


def check_pair_distance(sensors: SensorSuiteSpec, geometry: SensorGeometry) -> None:
    """Refuse a sensor preset whose ``[pairs] distance_m`` is not the plant's pair distance.

    The plant (model and ``[plant.parameters] pair_distance``) owns d; a
    preset states the d its pair-combined noise was converted with, and the
    two must agree, or the angular-acceleration noise would be silently
    rescaled by (d_plant/d_preset)².
    """
    if sensors.pair_distance is None:
        return
    plant_d = np.asarray(geometry.pair_distance, dtype=float)
    if not np.allclose(plant_d, sensors.pair_distance, rtol=1e-9, atol=0.0):
        raise SpecError(
            f"[sensors] pair distance_m = {sensors.pair_distance!r} m, but the plant's "
            f"accelerometer pairs sit at d = {plant_d.tolist()} m (azimuth, elevation); the "
            "plant owns d: set [plant.parameters] pair_distance to the preset's, or give "
            "the preset's [pairs] values for the plant's d"
        )


@dataclass(frozen=True)
class Scenario:
    """A closed-loop set-up; see the module docstring for the TOML form.

    The stage tables are kept as mappings and turned into stages by
    :meth:`build`; :func:`load_scenario` builds once to validate them, so a bad
    key fails when the file is read.
    """

    name: str
    description: str = ""
    duration: float = 5.0
    control_rate: float = 1000.0
    model: str | None = None
    physics_rate: float | None = None
    parameters: GimbalParameters = field(default_factory=GimbalParameters)
    sensors: Mapping[str, Any] | str = "ideal"
    filter: Mapping[str, Any] | str = "passthrough"
    controller: Mapping[str, Any] | str = "pi"
    carrier: tuple[Mapping[str, Any], ...] = ()
    command: tuple[Mapping[str, Any], ...] = ()

    def __post_init__(self) -> None:
        require_positive("duration", self.duration)
        require_positive("control_rate", self.control_rate)
        if self.physics_rate is not None:
            require_positive("physics_rate", self.physics_rate)

    def with_stages(self, **stages: Any) -> Scenario:
        """A copy with some stage tables replaced (``sensors=``, ``filter=``, ...)."""
        return replace(self, **{k: v for k, v in stages.items() if v is not None})

    def summary(self) -> str:
        """One line naming the stages, for titles and logs."""

        def name(table: Mapping[str, Any] | str, key: str) -> str:
            return table if isinstance(table, str) else str(table.get(key, "inline"))

        return (
            f"{self.name}: sensors {name(self.sensors, 'preset')}, "
            f"filter {name(self.filter, 'type')}, controller {name(self.controller, 'type')}"
        )

    def build(self, on_divergence: str = "raise") -> ClosedLoop:
        """The closed loop this scenario describes."""
        model = self.model
        if model is not None and not Path(model).is_file():
            model = str(model_path(model))
        plant = GimbalPlant(model, self.parameters, self.physics_rate)
        sensors = sensor_suite_spec(self.sensors)
        check_pair_distance(sensors, plant.geometry)
        return ClosedLoop(
            plant,
            SensorSuite(sensors, 1.0 / plant.timestep),
            make_filter(self.filter, gyro=sensors.gyro, accelerometer=sensors.accelerometer),
            make_controller(self.controller),
            make_profile(list(self.carrier), CARRIER_CHANNELS),
            make_profile(list(self.command), AXES) if self.command else None,
            LoopSpec(control_rate=self.control_rate, on_divergence=on_divergence),
        )


def scenario_from_mapping(data: Mapping[str, Any], name: str) -> Scenario:
    """A :class:`Scenario` from a parsed TOML document, refusing unknown keys."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise SpecError(
            f"scenario {name}: unknown key(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(sorted(_TOP_KEYS))}"
        )
    plant = dict(data.get("plant", {}))
    bad = sorted(set(plant) - _PLANT_KEYS)
    if bad:
        raise SpecError(
            f"scenario {name}: unknown key(s) {', '.join(bad)} in [plant]; "
            f"allowed: {', '.join(sorted(_PLANT_KEYS))}"
        )
    parameters = spec_from_mapping(
        GimbalParameters,
        {
            k: tuple(v) if isinstance(v, list) else v
            for k, v in plant.get("parameters", {}).items()
        },
        f"scenario {name} [plant.parameters]",
    )
    for key in ("carrier", "command"):
        if not isinstance(data.get(key, []), list):
            raise SpecError(f"scenario {name}: {key} must be an array of tables ([[{key}]])")
    scenario = Scenario(
        name=name,
        description=str(data.get("description", "")),
        duration=data.get("duration", 5.0),
        control_rate=data.get("control_rate", 1000.0),
        model=plant.get("model"),
        physics_rate=plant.get("physics_rate"),
        parameters=parameters,
        sensors=data.get("sensors", "ideal"),
        filter=data.get("filter", "passthrough"),
        controller=data.get("controller", "pi"),
        carrier=tuple(data.get("carrier", ())),
        command=tuple(data.get("command", ())),
    )
    return scenario


def load_scenario(name_or_path: str | os.PathLike[str] = DEFAULT_SCENARIO) -> Scenario:
    """Read a scenario: a TOML file path, or the name of a shipped one (``envs/NAME.toml``)."""
    path = Path(name_or_path)
    if not path.is_file():
        path = shipped_file("gimbal_sim.envs", f"{name_or_path}.toml", "scenario")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise SpecError(f"scenario {path}: not valid TOML: {err}") from None
    scenario = scenario_from_mapping(data, path.stem)
    # Every stage validates its table now, before any simulation; some checks
    # (a filter's rank tests, a sensor's rates) need the time step, so reset too.
    scenario.build().reset(1, np.random.default_rng(0))
    return scenario
