"""``history.jsonl``: every evaluated candidate, appended and flushed as its batch completes.

The first line is a header with the run's settings (what a resume reruns);
each further line is one candidate::

    {"kind": "header", "version": 2, "settings": {...}}
    {"kind": "candidate", "batch": 0, "role": "initial", "unit": [...],
     "parameters": {"kp_azimuth": 0.35, ...}, "costs": [...], "cost": 3.1e3,
     "wall_time_s": 1.2, "elapsed_s": 1.2}

``unit`` is the candidate in the optimizer's unit cube (exact floats: JSON
keeps a float's shortest round-tripping form), ``costs`` its cost on each
evaluation seed, ``cost`` their mean, ``wall_time_s`` the wall time of the
batch it ran in. A batch's lines are written in one call and flushed to the
operating system, so a killed process loses at most the batch in flight.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gimbal_sim.validation import SpecError

VERSION = 2
"""2: costs at the reward's scale of a mean over the two axes (version 1's were twice as
large), so a resume never mixes the two."""
FILE_NAME = "history.jsonl"


def unit_key(unit: Iterable[float]) -> tuple[float, ...]:
    """A candidate's identity: its unit-cube coordinates as exact floats."""
    return tuple(float(u) for u in unit)


class Journal:
    """An open ``history.jsonl``: its settings, its candidates so far, and appending."""

    def __init__(self, path: Path, settings: dict[str, Any], entries: list[dict[str, Any]]):
        self.path = path
        self.settings = settings
        self.entries = entries
        self._known = {unit_key(e["unit"]): e for e in entries}

    @classmethod
    def create(cls, folder: Path, settings: Mapping[str, Any]) -> Journal:
        """A new journal in ``folder`` (which must not hold one), its header written."""
        path = folder / FILE_NAME
        header = {"kind": "header", "version": VERSION, "settings": dict(settings)}
        with path.open("x", encoding="utf-8") as f:
            f.write(json.dumps(header) + "\n")
        return cls(path, dict(settings), [])

    @classmethod
    def open(cls, folder: Path) -> Journal:
        """The journal in ``folder``; a line that is not a journal entry is refused by number."""
        path = folder / FILE_NAME
        if not path.is_file():
            raise SpecError(f"--resume {str(folder)!r}: no {FILE_NAME} there")
        lines = path.read_text(encoding="utf-8").splitlines()
        entries, settings = [], None
        for number, line in enumerate(lines, start=1):
            where = f"{path}, line {number}"
            try:
                record = json.loads(line)
            except json.JSONDecodeError as err:
                raise SpecError(
                    f"{where} is not valid JSON ({err.msg}); the journal is "
                    "corrupt: remove or repair that line"
                ) from None
            if number == 1:
                if not isinstance(record, dict) or record.get("kind") != "header":
                    raise SpecError(f"{where}: the first line must be the journal's header")
                if record.get("version") != VERSION:
                    raise SpecError(
                        f"{where}: journal version {record.get('version')!r}; "
                        f"this gimbal_sim reads version {VERSION}"
                    )
                settings = record["settings"]
                continue
            _check_entry(record, where)
            entries.append(record)
        if settings is None:
            raise SpecError(f"{path} is empty: no header")
        return cls(path, settings, entries)

    def lookup(self, unit: Iterable[float]) -> dict[str, Any] | None:
        """The journalled entry of this candidate, if it was evaluated already."""
        return self._known.get(unit_key(unit))

    def append(self, entries: list[dict[str, Any]]) -> None:
        """Append one batch's entries in one write, flushed and synced."""
        if not entries:
            return
        text = "".join(json.dumps(e) + "\n" for e in entries)
        with self.path.open("a", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        self.entries.extend(entries)
        self._known.update({unit_key(e["unit"]): e for e in entries})


def _check_entry(record: Any, where: str) -> None:
    """Refuse a candidate line without the fields a resume needs."""
    ok = (
        isinstance(record, dict)
        and record.get("kind") == "candidate"
        and isinstance(record.get("unit"), list)
        and isinstance(record.get("costs"), list)
        and isinstance(record.get("parameters"), dict)
        and all(isinstance(v, int | float) for v in record["unit"] + record["costs"])
    )
    if not ok or not np.isfinite(np.asarray(record["unit"], dtype=float)).all():
        raise SpecError(
            f"{where} is not a candidate entry (kind, unit, parameters, costs); "
            "the journal is corrupt: remove or repair that line"
        )
