"""The one check of every seed, count and size flag of every subcommand, done while parsing.

Each such flag is declared with ``type=seed()`` or ``type=count(low, high)``:
argparse calls the check on the text the user typed, and a malformed or
out-of-range value ends the command before anything runs, in one line that
names the flag (``gimbal-sim run: error: argument --seed: '-1' is outside the
allowed range [0, 9223372036854775807]``), exit status 2 — never a bug report
from deep inside NumPy. ``tests/commands/test_cli_arguments.py`` checks every flag of
every subcommand that uses these. The ``KEY=VALUE`` settings of ``--set``, ``--grid``
and ``--random`` are split by :func:`key_value` and their values read by
:func:`toml_value`.
"""

from __future__ import annotations

import argparse
import re
import tomllib
from typing import Any

from gimbal_sim.limits import MAX_SEED
from gimbal_sim.validation import SpecError

_INTEGER = re.compile(r"\s*[+-]?[0-9]+\s*")
"""A plain decimal integer in ASCII digits (int() would also take "1_000" and "１２")."""


class WholeNumber:
    """An argparse ``type``: text → an int in [low, high], else ``argparse.ArgumentTypeError``.

    Only a plain decimal integer is taken (``"2.0"``, ``"1e3"``, ``"nan"``,
    ``"0x10"`` and ``""`` are refused): a seed or a count is typed as one.
    """

    def __init__(self, low: int, high: int) -> None:
        self.low, self.high = low, high
        self.__name__ = "whole number"  # argparse's name of the type in its own messages

    def __call__(self, text: str) -> int:
        if not _INTEGER.fullmatch(text):
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a whole number; allowed: an integer in [{self.low}, {self.high}]"
            )
        # int() refuses text of more digits than sys.get_int_max_str_digits() (4300): such
        # a number is far outside any range here
        digits = text.strip().lstrip("+-").lstrip("0")
        value = int(text) if len(digits) < 100 else self.high + 1
        if not self.low <= value <= self.high:
            raise argparse.ArgumentTypeError(
                f"{text!r} is outside the allowed range [{self.low}, {self.high}]"
            )
        return value


def seed(high: int = MAX_SEED) -> WholeNumber:
    """The type of a ``--seed`` flag: a whole number in [0, high]."""
    return WholeNumber(0, high)


def count(low: int, high: int) -> WholeNumber:
    """The type of a count or size flag (``--batch``, ``--samples``, ``--steps``, ...)."""
    return WholeNumber(low, high)


def toml_value(text: str) -> Any:
    """A TOML value (number, array, boolean, quoted string), or the bare text as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def key_value(entry: str, option: str) -> tuple[str, str]:
    """``"KEY=VALUE"`` → ``("KEY", "VALUE")``; a SpecError naming ``option`` (``--set``,
    ``--grid``, ...) when the ``=``, the key or the value is missing."""
    key, sep, value = entry.partition("=")
    if not sep or not key or not value:
        raise SpecError(f"{option} {entry!r}; allowed: KEY=VALUES")
    return key, value
