"""Every seed, count and size flag of every subcommand is checked while parsing, one way.

A property test over the parsers alone (nothing runs): any malformed value of
any such flag ends in exit status 2 and one line naming the flag, never the
"internal error" of status 3. Which values are malformed is decided here by
construction (out-of-range integers, float and non-digit text), not by the
checker under test.
"""

from __future__ import annotations

import argparse
import contextlib
import io

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gimbal_sim.cli import EXIT_ERROR, build_parser
from gimbal_sim.commands.arguments import WholeNumber

PARSER = build_parser()
SUBPARSERS = next(a for a in PARSER._actions if isinstance(a, argparse._SubParsersAction))

REQUIRED = {
    "allan": ["--preset", "mpu6050"],
    "bench": ["--out", "x"],
    "sweep": ["Sway"],
    "frf": ["Sway"],
}
"""Arguments each subcommand needs besides the flag under test, so that only the flag fails."""

CHECKED = [
    (command, action.option_strings[-1], action.type)
    for command, parser in SUBPARSERS.choices.items()
    for action in parser._actions
    if isinstance(action.type, WholeNumber)
]


def test_every_integer_flag_goes_through_the_one_check():
    plain = [
        (command, action.option_strings)
        for command, parser in SUBPARSERS.choices.items()
        for action in parser._actions
        if action.type is int
    ]
    assert plain == []
    flags = {(c, f) for c, f, _ in CHECKED}
    for command in ("run", "allan", "bench", "reproduce", "tune", "sweep", "frf"):
        assert (command, "--seed") in flags
    assert {("run", "--batch"), ("bench", "--batch"), ("sweep", "--samples")} <= flags
    assert {("tune", "--budget"), ("tune", "--seeds"), ("tune", "--steps")} <= flags


@pytest.mark.parametrize(("command", "flag", "check"), CHECKED)
def test_the_bounds_themselves_parse(command, flag, check):
    for value in (check.low, check.high):
        args = PARSER.parse_args([command, *REQUIRED.get(command, []), f"{flag}={value}"])
        got = getattr(args, flag.lstrip("-").replace("-", "_"))
        assert got in (value, [value])


def malformed(check: WholeNumber) -> st.SearchStrategy[str]:
    """Text that is not a whole number in [check.low, check.high]."""
    outside = st.integers(max_value=check.low - 1) | st.integers(min_value=check.high + 1)
    return st.one_of(
        outside.map(str),
        st.floats().map(repr),  # "1.5", "2.0", "nan", "inf", "1e+20": none is an int literal
        st.text(max_size=12).filter(lambda t: not any(c.isdigit() for c in t)),
        st.sampled_from(["", " ", "0x10", "1e3", "１２", "--1", "5 5"]),
    )


@settings(max_examples=300, deadline=None, derandomize=True)
@given(data=st.data())
def test_a_malformed_seed_count_or_size_exits_2_naming_the_flag(data):
    command, flag, check = data.draw(st.sampled_from(CHECKED))
    value = data.draw(malformed(check))
    argv = [command, *REQUIRED.get(command, []), f"{flag}={value}"]
    stderr = io.StringIO()
    with pytest.raises(SystemExit) as stop, contextlib.redirect_stderr(stderr):
        PARSER.parse_args(argv)
    err = stderr.getvalue().strip()
    assert stop.value.code == EXIT_ERROR, (argv, err)
    assert flag in err and len(err.splitlines()) == 1, (argv, err)
