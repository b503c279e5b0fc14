"""``gimbal-sim schema``: the scenario format as a JSON Schema, for editors."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gimbal_sim.scenario.schema import scenario_schema


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "schema",
        help="print the JSON Schema of scenario TOML files",
        description="Write the JSON Schema of the scenario format (to stdout, or --out FILE); "
        "point a TOML language server at it to check scenarios while they are written.",
    )
    p.add_argument("--out", type=Path, help="file to write (default: stdout)")
    p.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    text = json.dumps(scenario_schema(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
    return 0
