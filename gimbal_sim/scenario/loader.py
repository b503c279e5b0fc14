"""Scenarios: a whole closed-loop set-up in one TOML file.

A scenario names the model and its parameters, the sensors, the filter, the
controller, the carrier motion and the rate command. The shipped ones live in
``envs/`` (installed as ``gimbal_sim.envs``); a user's own file works the same
way. Every table is optional; what is left out takes the default below.

.. code-block:: toml

    description = "1 Hz carrier sway, 2° in pitch and 1° in roll"
    duration = 5.0                     # s, default length of `gimbal-sim run`
    control_rate = 1000.0              # Hz, a whole fraction of the physics rate
    fused = false                      # compiled ticks (numba), gimbal_sim.loop.LoopSpec

    [plant]
    model = "gimbal.xml"               # a shipped model, or a path (relative: to this file)
    physics_rate = 1000.0              # Hz; the model's timestep when absent
    drive = "ideal"                    # or a [plant.drive] table, gimbal_sim.plant.drive
    [plant.parameters]                 # gimbal_sim.plant.gimbal_plant.GimbalParameters
    friction = [0.03, 0.02]            # N·m, (azimuth, elevation)

    [sensors]                          # a preset, inline specs, or type = "pkg.mod:Cls"
    preset = "mpu6050"

    [filter]                           # gimbal_sim.filters.make_filter
    type = "kalman"                    # or a dotted path: "my_package.filters:MyFilter"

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

    [env]                              # gimbal_sim.scenario.task_spec.TaskSpec: the gym task
    action_mode = "rate"

A stage table whose ``type`` is a dotted path builds that class with the
table's other keys (see :mod:`gimbal_sim.plugins`); a carrier or command given
as one such table (``[carrier]``, not ``[[carrier]]``) replaces the whole
profile. :func:`load_scenario` parses every table into its typed spec when the
file is read, so a bad key, type or value fails then, naming the file; the
stages themselves are built by :meth:`Scenario.build`.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.control import (
    ControllerChoice,
    ControllerSpec,
    controller_stage,
    make_controller,
    shaping_response,
)
from gimbal_sim.engine import GeneralTick
from gimbal_sim.filters import FilterSpec, filter_name, filter_stage, make_filter
from gimbal_sim.limits import MAX_DURATION, MAX_RATE_HZ, run_ticks
from gimbal_sim.loop import ClosedLoop, LoopSpec
from gimbal_sim.plant.compliance import check_physics_rate
from gimbal_sim.plant.drive import DriveSpec
from gimbal_sim.plant.gimbal_plant import GimbalParameters, GimbalPlant
from gimbal_sim.plant.model import parameters_from_mapping
from gimbal_sim.plugins import StagePlan, importable_from
from gimbal_sim.profiles import Profile
from gimbal_sim.resources import model_path, shipped_file
from gimbal_sim.scenario.names import shipped_scenarios as shipped_scenarios  # re-exported
from gimbal_sim.scenario.names import shipped_stem, unknown_scenario
from gimbal_sim.scenario.stage_tables import (
    ProfileChoice,
    SensorsStage,
    check_pair_distance,
    controller_choice,
    profile_stage,
    sensor_stage,
)
from gimbal_sim.scenario.task_spec import TaskSpec
from gimbal_sim.sensors import SensorSuite, SensorSuiteSpec
from gimbal_sim.signals import AXES, CARRIER_CHANNELS
from gimbal_sim.stages import Profile as ProfileStage
from gimbal_sim.validation import (
    SpecError,
    as_float,
    per_axis,
    require_bool,
    require_range,
    require_table,
)

DEFAULT_SCENARIO = "sway"

TOP_KEYS = (
    "description",
    "duration",
    "control_rate",
    "fused",
    "plant",
    "sensors",
    "filter",
    "controller",
    "carrier",
    "command",
    "env",
)
PLANT_KEYS = ("model", "physics_rate", "parameters", "drive")


def _stage_name(stage: Any, default: str) -> str:
    if isinstance(stage, StagePlan):
        return stage.name
    if isinstance(stage, SensorSuiteSpec):
        return stage.description or default
    return default


@dataclass(frozen=True)
class Scenario:
    """A closed-loop set-up, every stage already parsed into its typed spec.

    Build one with :func:`load_scenario` (a TOML file, or a shipped name) or
    :func:`scenario_from_mapping`; :meth:`with_stages` swaps stages
    (``filter=MyFilter()``, ``controller="pid"``, ...) through the same
    parsers; :meth:`build` makes the :class:`~gimbal_sim.loop.ClosedLoop`.
    """

    name: str
    description: str = ""
    duration: float = 5.0
    control_rate: float = 1000.0
    fused: bool = False
    """Run the loop's ticks through the compiled kernels (:class:`~gimbal_sim.loop.LoopSpec`)."""
    model: Path | None = None
    physics_rate: float | None = None
    parameters: GimbalParameters = field(default_factory=GimbalParameters)
    drive: DriveSpec = field(default_factory=DriveSpec)
    """The motor drive (``[plant] drive`` or ``[plant.drive]``)."""
    sensors: SensorsStage = field(default_factory=SensorSuiteSpec)
    filter: FilterSpec | StagePlan = field(default_factory=lambda: filter_stage("passthrough"))
    controller: ControllerChoice = field(default_factory=lambda: controller_stage("pi"))
    controller_per_filter: Mapping[str, ControllerChoice] = field(default_factory=dict)
    """Controllers to use instead of ``controller`` with particular filters (by name)."""
    carrier: ProfileChoice = ()
    command: ProfileChoice = ()
    task: TaskSpec = field(default_factory=TaskSpec)
    """What an environment over this scenario rewards (the ``[env]`` table)."""
    source: Path | None = None
    """The TOML file read, if any (its folder anchors relative paths)."""

    def __post_init__(self) -> None:
        duration = as_float("duration", self.duration)
        require_range("duration", duration, 0.0, MAX_DURATION, low_open=True)
        control_rate = as_float("control_rate", self.control_rate)
        require_range("control_rate", control_rate, 0.0, MAX_RATE_HZ, low_open=True)
        require_bool("fused", self.fused)
        if self.physics_rate is not None:
            rate = as_float("[plant] physics_rate", self.physics_rate)
            require_range("[plant] physics_rate", rate, 0.0, MAX_RATE_HZ, low_open=True)
            if self.parameters.resonance_hz is not None:
                # the plant checks it again against the model's own step when there is no rate
                check_physics_rate(
                    per_axis("resonance_hz", self.parameters.resonance_hz), 1 / rate
                )
        run_ticks(duration, 1.0 / control_rate, 1)
        # a torque-shaping section at or above Nyquist fails here, not at the first reset
        for choice in (self.controller, *self.controller_per_filter.values()):
            if isinstance(choice, ControllerSpec) and choice.shaping:
                shaping_response(choice.shaping, np.zeros(1), 1.0 / control_rate)

    def with_stages(self, **stages: Any) -> Scenario:
        """A copy with some stages replaced; None leaves a stage as it is.

        Keys: ``sensors``, ``filter``, ``controller``, ``carrier``, ``command``;
        values as in a TOML file, or instances, classes and dotted paths.
        """
        parsers = {
            "sensors": sensor_stage,
            "filter": filter_stage,
            "controller": controller_choice,
            "carrier": lambda v: profile_stage(v, CARRIER_CHANNELS, "carrier", self._base_dir),
            "command": lambda v: profile_stage(v, AXES, "command", self._base_dir),
        }
        unknown = sorted(set(stages) - set(parsers))
        if unknown:
            raise SpecError(
                f"with_stages: unknown stage(s) {', '.join(unknown)}; allowed: "
                + ", ".join(parsers)
            )
        parsed = {k: parsers[k](v) for k, v in stages.items() if v is not None}
        if "controller" in parsed:
            parsed["controller"], parsed["controller_per_filter"] = parsed["controller"]
        return replace(self, **parsed)

    @property
    def _base_dir(self) -> Path | None:
        return None if self.source is None else self.source.parent

    def stage_names(self) -> dict[str, str]:
        """The name of each stage, for titles, logs and result files."""
        filt = self.filter
        return {
            "sensors": _stage_name(self.sensors, "inline"),
            "filter": filt.name if isinstance(filt, StagePlan) else filter_name(filt),
            "controller": _stage_name(
                self.active_controller, getattr(self.active_controller, "type", "pi/pid")
            ),
        }

    def summary(self) -> str:
        """One line naming the stages, for titles and logs."""
        names = self.stage_names()
        return (
            f"{self.name}: sensors {names['sensors']}, filter {names['filter']}, "
            f"controller {names['controller']}"
        )

    @property
    def active_controller(self) -> ControllerChoice:
        """The controller this scenario runs: the one given for its filter, if any."""
        filt = self.filter
        name = filt.name if isinstance(filt, StagePlan) else filter_name(filt)
        return self.controller_per_filter.get(name, self.controller)

    def build_plant(self) -> GimbalPlant:
        """The plant this scenario describes (model, parameters, physics rate, drive)."""
        return GimbalPlant(self.model, self.parameters, self.physics_rate, self.drive)

    def build(self, on_divergence: str = "raise") -> ClosedLoop:
        """The closed loop this scenario describes (new stages each call)."""
        plant = self.build_plant()
        check_pair_distance(self.sensors, plant.geometry)
        physics_rate = 1.0 / plant.timestep
        if isinstance(self.sensors, StagePlan):
            sensors = self.sensors.build(physics_rate=physics_rate)
            gyro = accelerometer = None
        else:
            sensors = SensorSuite(self.sensors, physics_rate)
            gyro, accelerometer = self.sensors.gyro, self.sensors.accelerometer
        # what the filter and controller know of the hardware: the design values
        # of the scenario's model, not anything measured from the simulation
        geometry = plant.geometry
        parts = (
            plant,
            sensors,
            make_filter(self.filter, gyro=gyro, accelerometer=accelerometer, geometry=geometry),
            make_controller(
                self.active_controller,
                geometry=geometry,
                inertia=plant.effective_inertia,
                friction=plant.friction,
                damping=plant.damping,
            ),
            _profile(self.carrier, CARRIER_CHANNELS),
            _profile(self.command, AXES) if self.command else None,
            LoopSpec(
                control_rate=self.control_rate, on_divergence=on_divergence, fused=self.fused
            ),
        )
        if not self.fused:
            return ClosedLoop(*parts, engine=GeneralTick)
        # the fused engine's modules (and their kernels) load only when a scenario asks
        from gimbal_sim.fused import FusedRefusal, FusedTick

        try:
            return ClosedLoop(*parts, engine=FusedTick)
        except FusedRefusal as refusal:
            raise refusal.naming(self.stage_names()) from None


def _profile(choice: ProfileChoice, channels: tuple[str, ...]) -> ProfileStage:
    return choice.build() if isinstance(choice, StagePlan) else Profile(choice, channels)


def _model_file(value: Any, base_dir: Path | None) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str | os.PathLike):
        raise SpecError(f"[plant] model = {value!r} is not a file name")
    path = Path(value)
    if not path.is_absolute() and base_dir is not None and (base_dir / path).is_file():
        return base_dir / path
    if path.is_file():
        return path
    if path.parent == Path("."):
        try:
            return model_path(str(value))
        except SpecError:
            pass
    where = f" (relative to {base_dir})" if base_dir is not None else ""
    raise SpecError(
        f"[plant] model = {str(value)!r}: no such file{where}, and no shipped "
        f"model of that name; shipped: {model_path().name}"
    )


def scenario_from_mapping(
    data: Mapping[str, Any], name: str, source: Path | None = None
) -> Scenario:
    """A :class:`Scenario` from a parsed TOML document, every table parsed and checked.

    ``source`` is the file it came from: errors name it, and relative paths
    (model, CSV replays) are taken from its folder.
    """
    context = f"scenario {source or name}:"
    base_dir = None if source is None else source.parent
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise SpecError(
            f"{context} unknown key(s) {', '.join(unknown)}; allowed: {', '.join(TOP_KEYS)}"
        )
    plant = require_table(data, "plant", f"{context} ")
    bad = sorted(set(plant) - set(PLANT_KEYS))
    if bad:
        raise SpecError(
            f"{context} unknown key(s) {', '.join(bad)} in [plant]; "
            f"allowed: {', '.join(PLANT_KEYS)}"
        )

    def parse(table: str, parser: Any, *args: Any) -> Any:
        # one prefix per message: the file, then the table unless the message names it
        try:
            return parser(*args)
        except SpecError as err:
            message = str(err)
            if message.startswith(context):
                raise
            named = not table or message.startswith(("[", table))
            raise SpecError(f"{context} {'' if named else f'[{table}] '}{message}") from None

    parameters = parse(
        "plant.parameters",
        lambda: parameters_from_mapping(require_table(plant, "parameters", "[plant] ")),
    )
    drive = parse("plant", lambda: DriveSpec.from_value(plant.get("drive", "ideal")))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SpecError(f"{context} description = {description!r} is not a string")
    with importable_from(base_dir):
        controller, per_filter = parse(
            "controller", controller_choice, data.get("controller", "pi")
        )
        stages = {
            "sensors": parse("sensors", sensor_stage, data.get("sensors", "ideal")),
            "filter": parse("filter", filter_stage, data.get("filter", "passthrough")),
            "controller": controller,
            "controller_per_filter": per_filter,
            "carrier": parse(
                "carrier",
                profile_stage,
                data.get("carrier", []),
                CARRIER_CHANNELS,
                "carrier",
                base_dir,
            ),
            "command": parse(
                "command", profile_stage, data.get("command", []), AXES, "command", base_dir
            ),
        }
    return parse(
        "",
        lambda: Scenario(
            name=name,
            description=description,
            duration=data.get("duration", 5.0),
            control_rate=data.get("control_rate", 1000.0),
            fused=data.get("fused", False),
            model=_model_file(plant.get("model"), base_dir),
            physics_rate=plant.get("physics_rate"),
            parameters=parameters,
            drive=drive,
            task=parse("env", TaskSpec.from_mapping, data.get("env", {})),
            source=source,
            **stages,
        ),
    )


def load_scenario(name_or_path: str | os.PathLike[str] = DEFAULT_SCENARIO) -> Scenario:
    """Read a scenario: a TOML file path, or a shipped one by any of its names.

    A shipped scenario is named by its file stem (``sway-dob``), its id's name
    part (``SwayDob``) or its Gymnasium id (``gimbal_sim/SwayDob-v0``); see
    :mod:`gimbal_sim.scenario.names`. An existing file of that name wins.
    """
    path = Path(name_or_path)
    if not path.is_file():
        stem = shipped_stem(str(name_or_path))
        if stem is not None:
            path = shipped_file("gimbal_sim.envs", f"{stem}.toml", "scenario")
        elif path.suffix == ".toml":
            raise SpecError(f"scenario {str(name_or_path)!r}: no such file")
        else:
            raise unknown_scenario(str(name_or_path))
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as err:
        raise SpecError(
            f"scenario {path}: not UTF-8 text ({err.reason} at byte {err.start})"
        ) from None
    except tomllib.TOMLDecodeError as err:
        raise SpecError(f"scenario {path}: not valid TOML: {err}") from None
    return scenario_from_mapping(data, path.stem, path)
