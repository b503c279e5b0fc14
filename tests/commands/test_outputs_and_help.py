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


def test_a_gyro_offset_is_named_as_the_cause_of_the_pointing_drift():
    """Ideal sensors but for a known constant z-gyro bias b (the azimuth gyro), pitch sway:
    the metrics find the rate estimate b off the truth and the line of sight drifting at
    −b (the loop holds the biased estimate at zero), and say so; azimuth isolation is null
    with its reason (the carrier turns only the elevation axis)."""
    import dataclasses

    import numpy as np

    from gimbal_sim.analysis.metrics import loop_metrics
    from gimbal_sim.scenario.loader import load_scenario
    from gimbal_sim.sensors import load_preset

    bias_deg = 0.5
    ideal = load_preset("ideal")
    gyro = dataclasses.replace(ideal.gyro, bias=np.deg2rad([0.0, 0.0, bias_deg]))
    scenario = load_scenario("sway").with_stages(
        sensors=dataclasses.replace(ideal, gyro=gyro),
        filter="passthrough",
        carrier=[{"type": "sine", "channel": "pitch", "amplitude_deg": 2.0, "frequency_hz": 1.0}],
    )
    record = scenario.build().run(2.0, 1, np.random.default_rng(0))
    metrics = loop_metrics(record)
    assert metrics["rate_estimate_offset_deg_per_s"]["azimuth"] == pytest.approx(
        bias_deg, rel=0.01
    )
    assert metrics["pointing_drift_deg_per_s"]["azimuth"] == pytest.approx(-bias_deg, rel=0.05)
    note = metrics["notes"]["azimuth"]
    assert "drifts at -0.5" in note and "zero-rate calibration" in note
    assert "elevation" not in metrics["notes"]
    assert metrics["isolation_db"]["azimuth"] is None
    assert "below 5 %" in metrics["undefined"]["isolation_db"]["azimuth"]
    assert metrics["isolation_db"]["elevation"] is not None
    assert "elevation" not in metrics["undefined"]["isolation_db"]


def test_run_explains_in_metrics_json_and_on_the_console(tmp_path, capsys):
    import json

    from gimbal_sim.cli import main

    out = tmp_path / "run"
    assert main(["run", "--duration", "1.5", "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert metrics["isolation_db"]["azimuth"] is None
    reason = metrics["undefined"]["isolation_db"]["azimuth"]
    printed = capsys.readouterr().out
    assert "azimuth — (see below)" in printed
    assert f"note: azimuth isolation_db undefined: {reason}" in printed
    assert "drifts" in metrics["notes"]["azimuth"]


def test_the_progress_bar_counts_simulated_seconds(monkeypatch):
    """ClosedLoop.run's bar, rendered by tqdm's own formatter: seconds of simulated time and
    simulated seconds per wall second, not ticks labelled as seconds."""
    import numpy as np
    from tqdm import tqdm

    import gimbal_sim.loop as loop_module
    from gimbal_sim.scenario.loader import load_scenario

    made = {}
    real = loop_module.tqdm

    def spy(*args, **kwargs):
        made.update(kwargs)
        return real(*args, **{**kwargs, "disable": True})

    monkeypatch.setattr(loop_module, "tqdm", spy)
    loop = load_scenario("sway").build()
    loop.run(0.005, 1, np.random.default_rng(0), progress=True)
    assert made["total"] == 5
    text = tqdm.format_meter(
        n=2500,  # ticks of 1 ms
        total=5000,
        elapsed=2.0,
        unit=made["unit"],
        unit_scale=made["unit_scale"],
        bar_format=made["bar_format"],
    )
    assert "2.50/5.00 s simulated" in text and "1.25 sim-s/s" in text, text
