"""A small TOML writer for scenario mappings (``tomllib`` reads, nothing in the standard
library writes).

It writes what scenario files hold: strings, booleans, numbers, arrays,
tables and arrays of tables. ``tomllib.loads(dumps(m)) == m`` for such a
mapping; anything else (an instance, a class) is refused naming its key.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

from gimbal_sim.validation import SpecError

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def dumps(mapping: Mapping[str, Any]) -> str:
    """``mapping`` as a TOML document."""
    lines: list[str] = []
    _table(mapping, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def _table(mapping: Mapping[str, Any], path: list[str], lines: list[str]) -> None:
    # a table's own keys come before its sub-tables, as TOML requires
    nested = {k: v for k, v in mapping.items() if isinstance(v, Mapping) or _is_table_array(v)}
    for key, value in mapping.items():
        if key not in nested:
            lines.append(f"{_key(key)} = {_value(value, [*path, key])}")
    for key, value in nested.items():
        name = ".".join(_key(k) for k in [*path, key])
        if isinstance(value, Mapping):
            lines += ["", f"[{name}]"]
            _table(value, [*path, key], lines)
        else:
            for item in value:
                lines += ["", f"[[{name}]]"]
                _table(item, [*path, key], lines)


def _value(value: Any, path: list[str]) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v, path) for v in value) + "]"
    if isinstance(value, Mapping):
        items = ", ".join(f"{_key(k)} = {_value(v, [*path, k])}" for k, v in value.items())
        return "{ " + items + " }" if items else "{}"
    raise SpecError(
        f"{'.'.join(path)} = {value!r} cannot be written to TOML; allowed: strings, "
        "numbers, booleans, arrays and tables"
    )
