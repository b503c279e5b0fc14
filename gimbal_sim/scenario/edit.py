"""A scenario as its TOML mapping, edited: overrides, dotted keys and a tuned controller table.

Tuning writes its result as a scenario file (the source's tables with the
tuned controller put in); a sweep varies a scenario by dotted keys into the
same mapping. Both start from :func:`source_mapping`.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gimbal_sim.scenario.arguments import STAGE_ARGUMENTS, TASK_ARGUMENTS
from gimbal_sim.scenario.loader import Scenario, scenario_from_mapping
from gimbal_sim.validation import SpecError


def source_mapping(scenario: Scenario) -> dict[str, Any]:
    """The parsed TOML the scenario was read from, its model path made independent of the
    file's folder (so the mapping can be written elsewhere)."""
    if scenario.source is None:
        raise SpecError(
            f"scenario {scenario.name!r} was not read from a TOML file; a scenario file "
            "can only be written from one"
        )
    data = tomllib.loads(scenario.source.read_text(encoding="utf-8"))
    plant = data.get("plant", {})
    if isinstance(plant, dict) and "model" in plant and scenario.model is not None:
        shipped_name = (
            Path(str(plant["model"])).parent == Path(".")
            and not (scenario.source.parent / str(plant["model"])).is_file()
        )
        if not shipped_name:
            plant["model"] = str(scenario.model.absolute())
    return data


def with_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` with environment arguments put in: stages as their tables, task settings in
    ``[env]``, ``control_rate`` at the top."""
    out = copy.deepcopy(dict(data))
    for key, value in overrides.items():
        if key in STAGE_ARGUMENTS or key == "control_rate":
            out[key] = value
        elif key in TASK_ARGUMENTS:
            out.setdefault("env", {})[key] = value
        else:
            raise SpecError(f"unknown override {key!r}")
    return out


def with_controller(
    data: Mapping[str, Any], scenario: Scenario, table: Mapping[str, Any]
) -> dict[str, Any]:
    """``data`` with ``table`` where the scenario's active controller is read from.

    If the scenario runs a ``[controller.per_filter.NAME]`` table (its filter
    has one), the tuned keys go there; otherwise into ``[controller]``,
    keeping its other keys and its ``per_filter`` tables, unless the tuned
    table names another controller type, which replaces it.
    """
    out = copy.deepcopy(dict(data))
    base = out.get("controller")
    if not isinstance(base, dict) or base.get("type") != table.get("type"):
        out["controller"] = dict(table)
        return out
    name = scenario.stage_names()["filter"]
    per_filter = base.get("per_filter", {})
    if name in per_filter:
        per_filter[name] = {**per_filter[name], **table}
    else:
        base.update(table)
    return out


def tuned_description(data: Mapping[str, Any], scenario: Scenario, method: str) -> str:
    """The description of a tuned scenario file, made from what ``data`` holds.

    The source's own description names the stages it ran (".., Kalman, PI"),
    which the tuning may have replaced; this one is read off the parsed
    mapping instead: its carrier components, sensors, filter and controller.
    """
    tuned = scenario_from_mapping(data, scenario.name, scenario.source)
    names = tuned.stage_names()
    carrier = data.get("carrier", [])
    motion = " + ".join(
        " ".join(str(c[k]) for k in ("type", "channel") if k in c)
        for c in (carrier if isinstance(carrier, list) else [carrier])
        if isinstance(c, Mapping)
    )
    return (
        f"{scenario.name} tuned by gimbal-sim tune ({method}): carrier {motion or 'still'}; "
        f"sensors {names['sensors']}, filter {names['filter']}, "
        f"controller {names['controller']}"
    )


def set_dotted(data: Mapping[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A copy of ``data`` with the entry at ``key`` set, e.g. ``carrier.0.frequency_hz`` or
    ``plant.parameters.friction``; tables on the way are created, list indices must exist."""
    out = copy.deepcopy(dict(data))
    parts = key.split(".")
    node: Any = out
    for depth, part in enumerate(parts[:-1]):
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            node = node[_index(node, part, where)]
        else:
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict | list):
                raise SpecError(f"{key}: {where} = {nxt!r} is not a table or an array")
            node = nxt
    last = parts[-1]
    if isinstance(node, list):
        node[_index(node, last, key)] = value
    else:
        node[last] = value
    return out


def _index(items: list, part: str, where: str) -> int:
    if not part.isdigit() or int(part) >= len(items):
        raise SpecError(f"{where}: {part!r} is not an index of an array of {len(items)}")
    return int(part)


def with_settings(scenario: Scenario, settings: Mapping[str, Any]) -> Scenario:
    """``scenario`` re-read with dotted keys set (``plant.parameters.friction = 0``), the
    overrides ``gimbal-sim sweep`` applies per point; every value is parsed and checked."""
    if not settings:
        return scenario
    data = source_mapping(scenario)
    for key, value in settings.items():
        data = set_dotted(data, key, value)
    return scenario_from_mapping(data, scenario.name, scenario.source)
