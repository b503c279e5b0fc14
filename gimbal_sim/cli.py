"""``gimbal-sim``: the command line. Each subcommand lives in ``gimbal_sim.commands``.

Exit status
-----------

===  =====================================================================
0    success
2    an expected failure: bad arguments or input files, an output place
     that cannot be written, a simulation that diverged, not enough
     memory. One line on stderr says what and where; nothing is written.
3    an unexpected failure: a bug in gimbal_sim. A short message names the
     exception and asks for a report with the command line.
130  interrupted (Ctrl-C); nothing is written
===  =====================================================================

This module is the one place that turns exceptions into messages and exit
statuses; the subcommands raise, they never print errors or exit.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from gimbal_sim.plant import SimulationDiverged
from gimbal_sim.validation import SpecError

EXIT_ERROR = 2
"""Exit status of an expected failure (bad input, unwritable output, divergence)."""

EXIT_BUG = 3
"""Exit status of an unexpected exception, a bug in gimbal_sim."""

EXPECTED = (SpecError, SimulationDiverged, OSError, UnicodeDecodeError, MemoryError)
"""Failures that bad input or the environment can cause; each is reported in one line."""

BUG_REPORT = "this is a bug in gimbal_sim; please report it with the command line"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line and exit status 2, as the others."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


COMMANDS = ("run", "allan", "bench", "reproduce", "schema", "envs", "tune", "sweep", "frf")
"""Subcommand modules in ``gimbal_sim.commands``; each has ``register(subparsers)``."""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    """Run ``gimbal-sim``; return its exit status (see the module docstring)."""
    _headless_backend()
    parser = build_parser()
    args = parser.parse_args(argv)
    where = f"gimbal-sim {args.command}"
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print(f"{where}: interrupted; nothing was written", file=sys.stderr)
        return 130
    except EXPECTED as err:
        print(f"{where}: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as err:  # the last resort: anything else is a bug, reported as one
        print(
            f"{where}: internal error: {type(err).__name__}: {_one_line(err)}\n{BUG_REPORT}",
            file=sys.stderr,
        )
        return EXIT_BUG


def _one_line(err: BaseException) -> str:
    """The message of ``err`` on one line (an OSError with its file, a MemoryError named)."""
    if isinstance(err, OSError) and err.filename is not None:
        text = f"{err.filename}: {err.strerror or err}"
    elif isinstance(err, UnicodeDecodeError):
        text = f"not UTF-8 text ({err.reason} at byte {err.start})"
    elif isinstance(err, MemoryError):
        text = f"out of memory{f': {err}' if str(err) else ''}"
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())
