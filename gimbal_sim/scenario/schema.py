"""The scenario format as a JSON Schema, generated from the specs themselves.

``gimbal-sim schema > scenario.schema.json`` writes it; an editor with a TOML
language server (Taplo, Even Better TOML) then checks a scenario while it is
typed: unknown keys, a string where a number belongs, a filter type that does
not exist. The schema is built from the same registries and spec dataclasses
that :func:`gimbal_sim.scenario.loader.load_scenario` validates against, so the two
cannot drift apart; the loader stays the authority on ranges (the schema
knows types, names and choices, not every bound).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from gimbal_sim.control import (
    CONTROLLER_TYPES,
    RateControllerSpec,
    ShapingSection,
    controller_tables,
)
from gimbal_sim.filters import FILTERS
from gimbal_sim.plant.drive import DRIVE_TYPES, DRIVE_UNITS, DriveSpec
from gimbal_sim.plant.gimbal_plant import GimbalParameters
from gimbal_sim.plant.model import PARAMETER_UNITS
from gimbal_sim.profiles import CHANNEL_KINDS, COMPONENT_TYPES
from gimbal_sim.scenario.task_spec import ACTION_MODES, FACTORS, TaskSpec
from gimbal_sim.sensors import DATASHEET_KEYS, AccelerometerSpec, GyroSpec, available_presets
from gimbal_sim.signals import AXES, CARRIER_CHANNELS

DOTTED_PATH = r"^[A-Za-z_][\w.]*[:.][A-Za-z_][\w.]*$"
"""A ``package.module:Name`` stage type (see :mod:`gimbal_sim.plugins`)."""

_SCALARS = {
    "float": {"type": "number"},
    "int": {"type": "integer"},
    "bool": {"type": "boolean"},
    "str": {"type": "string"},
    "PerAxis": {"type": "number"},
}


def _split(annotation: str) -> list[str]:
    """Top-level alternatives of a ``A | B[...] | None`` annotation string."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(annotation):
        depth += ch == "["
        depth -= ch == "]"
        if ch == "|" and depth == 0:
            parts.append(annotation[start:i].strip())
            start = i + 1
    parts.append(annotation[start:].strip())
    return parts


def json_type(annotation: str) -> dict[str, Any]:
    """The JSON Schema of a spec field's annotation (TOML has no null: ``None`` is absence)."""
    options = []
    for part in _split(annotation):
        if part == "None":
            continue
        if part in _SCALARS:
            options.append(_SCALARS[part])
        elif part.startswith("tuple["):
            items = _split(part[len("tuple[") : -1].replace(",", "|"))
            item = json_type(items[0]) if items[0] != "..." else {}
            fixed = [i for i in items if i != "..."]
            array: dict[str, Any] = {"type": "array", "items": item}
            if "..." not in items:
                array |= {"minItems": len(fixed), "maxItems": len(fixed)}
            options.append(array)
        else:
            options.append({})
    if "PerAxis" in annotation:  # a number or a pair (azimuth, elevation)
        options.append(
            {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
        )
    if not options:
        return {}
    return options[0] if len(options) == 1 else {"anyOf": options}


def spec_properties(cls: type) -> dict[str, Any]:
    """``properties`` of a table that sets the fields of the spec dataclass ``cls``."""
    out = {}
    for f in dataclasses.fields(cls):
        if not f.init:  # derived (a replay's columns), not a key of the table
            continue
        prop = json_type(str(f.type))
        doc = f.metadata.get("doc") if f.metadata else None
        out[f.name] = {**prop, **({"description": doc} if doc else {})}
    return out


def _with_units(cls: type, unit_of: dict[str, str]) -> dict[str, Any]:
    """``spec_properties(cls)`` plus each field's datasheet-unit spelling (``NAME_UNIT``)."""
    props = spec_properties(cls)
    return props | {f"{name}_{unit}": props[name] for name, unit in unit_of.items()}


def _table(properties: dict[str, Any], required: tuple[str, ...] = ()) -> dict[str, Any]:
    table: dict[str, Any] = {
        "type": "object",
        "properties": properties,
        "additionalProperties": False,
    }
    if required:
        table["required"] = list(required)
    return table


def _user_stage(kind: str) -> dict[str, Any]:
    return {
        "type": "object",
        "description": f"a user {kind}: type is a dotted path, the other keys its arguments",
        "properties": {"type": {"type": "string", "pattern": DOTTED_PATH}},
        "required": ["type"],
    }


def _named_stage(kind: str, names: list[str], tables: dict[str, dict[str, Any]]) -> dict:
    shipped = [
        _table({"type": {"const": name}, **props}, ("type",)) for name, props in tables.items()
    ]
    return {
        "anyOf": [
            {"type": "string", "enum": names},
            {"type": "string", "pattern": DOTTED_PATH},
            *shipped,
            _user_stage(kind),
        ]
    }


def _components(channels: tuple[str, ...]) -> dict[str, Any]:
    """One ``[[carrier]]``/``[[command]]`` entry: any shipped component on these channels.

    A value key may name its unit (``amplitude_deg``, ``psd_g2_per_hz``): every
    spelling a component allows on any of these channels' kinds is listed.
    """
    kinds = sorted({CHANNEL_KINDS[c] for c in channels})
    one_or_more = {
        "anyOf": [
            {"type": "string", "enum": list(channels)},
            {"type": "array", "items": {"enum": list(channels)}},
        ]
    }
    entries = []
    for name, cls in COMPONENT_TYPES.items():
        props: dict[str, Any] = {"type": {"const": name}}
        fields = spec_properties(cls)
        if any(f.name == "channels" and f.init for f in dataclasses.fields(cls)):
            props["channel"] = props["channels"] = one_or_more
        for key, value in fields.items():
            if key == "channels":
                continue
            by_kind = getattr(cls, "unit_keys", {}).get(key)
            if by_kind is None:
                props[key] = value
                continue
            for unit in sorted({u for kind in kinds for u in by_kind.get(kind, ())}):
                props[key + (f"_{unit}" if unit else "")] = value
        entries.append(_table(props, ("type",)))
    return {"anyOf": entries}


def _profile(channels: tuple[str, ...], kind: str) -> dict[str, Any]:
    return {"anyOf": [{"type": "array", "items": _components(channels)}, _user_stage(kind)]}


def _sensors() -> dict[str, Any]:
    sensor_tables = {
        name: _table({key: {"anyOf": [{"type": "number"}, {"type": "array"}]} for key in keys})
        for name, keys in (
            ("gyro", [*DATASHEET_KEYS[GyroSpec], "sensitivity_lsb_per_dps"]),
            ("accelerometer", [*DATASHEET_KEYS[AccelerometerSpec]]),
        )
    }
    for table in sensor_tables.values():  # white_noise_variance_* and kin: the loader checks
        table["additionalProperties"] = True
    inline = {
        "type": "object",
        "properties": {
            "description": {"type": "string"},
            "encoder_resolution_deg": {"type": "number"},
            "pairs": {"type": "object"},
            **sensor_tables,
        },
        "additionalProperties": False,
    }
    presets = available_presets()
    return {
        "anyOf": [
            {"type": "string", "enum": presets},
            _table({"preset": {"type": "string", "enum": presets}}, ("preset",)),
            inline,
            _user_stage("sensors"),
        ]
    }


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a scenario TOML file."""
    rate_props = spec_properties(RateControllerSpec)
    rate_props["secant_elevation_limit_deg"] = {"type": "number"}
    controller_props = {}
    for name in CONTROLLER_TYPES:
        props = {
            **rate_props,
            **{key: _table(spec_properties(cls)) for key, cls in controller_tables(name).items()},
            "shaping": {"type": "array", "items": _table(spec_properties(ShapingSection))},
        }
        props["per_filter"] = _table({f: _table(dict(props)) for f in FILTERS})
        controller_props[name] = props
    properties = {
        "description": {"type": "string"},
        "duration": {"type": "number", "exclusiveMinimum": 0, "description": "s"},
        "control_rate": {"type": "number", "exclusiveMinimum": 0, "description": "Hz"},
        "fused": {
            "type": "boolean",
            "description": "compiled control ticks (gimbal_sim.fused)",
        },
        "plant": _table(
            {
                "model": {"type": "string"},
                "physics_rate": {"type": "number", "exclusiveMinimum": 0},
                "parameters": _table(_with_units(GimbalParameters, PARAMETER_UNITS)),
                "drive": {
                    "anyOf": [
                        {"type": "string", "enum": list(DRIVE_TYPES)},
                        _table(
                            {
                                **_with_units(DriveSpec, DRIVE_UNITS),
                                "type": {"enum": list(DRIVE_TYPES)},
                                "current_loop": {"type": "boolean"},
                            }
                        ),
                    ]
                },
            }
        ),
        "sensors": _sensors(),
        "filter": _named_stage(
            "filter", list(FILTERS), {n: spec_properties(s) for n, (s, _) in FILTERS.items()}
        ),
        "controller": _named_stage("controller", list(CONTROLLER_TYPES), controller_props),
        "carrier": _profile(CARRIER_CHANNELS, "carrier profile"),
        "command": _profile(AXES, "command profile"),
        "env": _table(
            {
                **spec_properties(TaskSpec),
                "action_mode": {"enum": list(ACTION_MODES)},
                "max_rate_deg_per_s": {"type": "number"},
                "rate_scale_deg_per_s": {"type": "number"},
                "angle_scale_deg": {"type": "number"},
                "randomize": _table(
                    {
                        **{
                            key: {
                                "type": "array",
                                "items": {"type": "number"},
                                "minItems": 2,
                                "maxItems": 2,
                            }
                            for key in FACTORS
                        },
                        "imbalance": {"type": "number"},
                        "imbalance_m": {"type": "number"},
                        "outer_imbalance": {"type": "number"},
                        "outer_imbalance_m": {"type": "number"},
                    }
                ),
            }
        ),
    }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "gimbal_sim scenario",
        **_table(properties),
    }
