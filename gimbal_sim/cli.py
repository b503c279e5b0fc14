"""``gimbal-sim``: the command line. Each subcommand lives in ``gimbal_sim.commands``."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from gimbal_sim.validation import SpecError

COMMANDS = ("run", "allan", "bench", "schema")
"""Subcommand modules in ``gimbal_sim.commands``; each has ``register(subparsers)``."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gimbal-sim",
        description="Simulate a two-axis stabilized gimbal with MEMS sensors, filters and "
        "rate control.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"gimbal_sim.commands.{name}").register(sub)
    return parser


def _headless_backend() -> None:
    """Draw figures off-screen when nothing says where to show them (no display, no MPLBACKEND)."""
    if not (os.environ.get("MPLBACKEND") or os.environ.get("DISPLAY")):
        import matplotlib

        matplotlib.use("Agg")


def main(argv: Sequence[str] | None = None) -> int:
    _headless_backend()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except SpecError as err:
        print(f"gimbal-sim {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
