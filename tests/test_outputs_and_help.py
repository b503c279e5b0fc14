"""What a user sees around a command: where its results go, their permissions, its --help."""

from __future__ import annotations

import argparse
import os
import stat

import pytest

from gimbal_sim.cli import build_parser, plain_text
from gimbal_sim.outputs import RUNS, atomic_output_dir, output_dir

WRITERS = ("run", "allan", "bench", "reproduce", "tune", "sweep")
"""The subcommands that write a folder of results."""


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o077])
def test_results_folder_takes_the_users_umask(tmp_path, umask):
    """A results folder gets 0o777 & ~umask, as mkdir gives (not mkdtemp's 0o700)."""
    previous = os.umask(umask)
    try:
        with atomic_output_dir(tmp_path / "deep" / "out") as work:
            (work / "a.txt").write_text("x")
        mode = stat.S_IMODE((tmp_path / "deep" / "out").stat().st_mode)
        parent = stat.S_IMODE((tmp_path / "deep").stat().st_mode)
    finally:
        os.umask(previous)
    assert mode == 0o777 & ~umask, oct(mode)
    assert parent == 0o777 & ~umask, oct(parent)


def test_every_writing_subcommand_defaults_to_a_new_folder(tmp_path, monkeypatch):
    """No --out: every subcommand that writes results defaults to None, resolved by the one
    helper to a new runs/<command>-... folder; a second run gets another folder."""
    subparsers = _subparsers()
    for name in WRITERS:
        (out,) = (a for a in subparsers[name]._actions if "--out" in a.option_strings)
        assert out.default is None and not out.required, name
    monkeypatch.chdir(tmp_path)
    first = output_dir(None, "reproduce")
    assert first.parent == RUNS and first.name.startswith("reproduce-")
    first.mkdir(parents=True)
    second = output_dir(None, "reproduce")
    assert second != first and not second.exists()
    assert output_dir(tmp_path / "mine", "reproduce") == tmp_path / "mine"


@pytest.mark.parametrize(
    ("rst", "plain"),
    [
        ("``gimbal-sim allan``: Allan analysis", "gimbal-sim allan: Allan analysis"),
        (":func:`~gimbal_sim.allan.fit` fits", "fit fits"),
        (
            ":meth:`gimbal_sim.sensors.SensorSuiteSpec.from_toml` reads",
            "gimbal_sim.sensors.SensorSuiteSpec.from_toml reads",
        ),
        ("see :ref:`the table <exit-status>`", "see the table"),
        ("100 %% of it, no markup", "100 %% of it, no markup"),
    ],
)
def test_plain_text_strips_restructuredtext(rst, plain):
    assert plain_text(rst) == plain


@pytest.mark.parametrize("name", [None, *sorted(_subparsers())])
def test_help_is_plain_text_and_says_every_default(name):
    """--help of gimbal-sim and every subcommand: no reStructuredText left, every option
    explained, and every option with a value default says it the same way."""
    parser = build_parser() if name is None else _subparsers()[name]
    text = parser.format_help()
    for markup in ("``", ":func:", ":mod:", ":class:", ":meth:", ":data:", "`"):
        assert markup not in text, (name, markup)
    for action in parser._actions:
        if not action.option_strings or action.help == argparse.SUPPRESS:
            continue
        assert action.help, (name, action.option_strings)
        if action.nargs != 0 and action.default not in (None, []):
            assert "default" in parser._get_formatter()._expand_help(action), (
                name,
                action.option_strings,
            )
    if name == "run":
        assert "(default: sway)" in " ".join(text.split())
