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
import re
import sys
from collections.abc import Sequence

from gimbal_sim.plant.gimbal_plant import SimulationDiverged
from gimbal_sim.validation import SpecError

EXIT_ERROR = 2
"""Exit status of an expected failure (bad input, unwritable output, divergence)."""

EXIT_BUG = 3
"""Exit status of an unexpected exception, a bug in gimbal_sim."""

EXPECTED = (SpecError, SimulationDiverged, OSError, UnicodeDecodeError, MemoryError)
"""Failures that bad input or the environment can cause; each is reported in one line."""

BUG_REPORT = "this is a bug in gimbal_sim; please report it with the command line"


_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`~?([^`<]*?)\s*(?:<[^`>]*>)?`")
_LITERAL = re.compile(r"``([^`]+)``|`([^`]+)`")


def plain_text(text: str) -> str:
    """``text`` without reStructuredText markup: roles (``:func:`~a.b``` → ``b``, or the
    title of ``:ref:`title <target>```) and literals (````x```` and ```x``` → ``x``).

    Descriptions taken from module docstrings are written for Sphinx; a terminal
    shows --help verbatim, so the markup goes here, in one place for every command.
    """
    text = _ROLE.sub(
        lambda m: m.group(1).rsplit(".", 1)[-1] if "~" in m.group(0) else m.group(1), text
    )
    return _LITERAL.sub(lambda m: m.group(1) or m.group(2), text)


class PlainHelpFormatter(argparse.HelpFormatter):
    """Help in plain text (:func:`plain_text`), each option's default shown the same way.

    An option's help gets "(default: VALUE)" unless it already says its default
    in words, or has none to show (None, an empty list, a flag).
    """

    def _format_text(self, text: str) -> str:
        return super()._format_text(plain_text(text))

    def _get_help_string(self, action: argparse.Action) -> str:
        text = plain_text(action.help or "")
        default = action.default
        # a flag (nargs 0: store_true, ...) has no value to show
        shown = default is not None and default is not argparse.SUPPRESS and default != []
        if shown and action.nargs != 0 and action.option_strings and "default" not in text:
            text += " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line and exit status 2, as the others;
    its help is plain text with every default shown (:class:`PlainHelpFormatter`)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", PlainHelpFormatter)
        super().__init__(*args, **kwargs)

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
