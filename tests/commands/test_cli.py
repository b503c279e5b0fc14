"""The command line and the scenario files, as a user meets them."""

from __future__ import annotations

import json
from importlib import resources

import pytest

from gimbal_sim.cli import main
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.validation import SpecError

SHIPPED = sorted(
    p.name.removesuffix(".toml")
    for p in resources.files("gimbal_sim.envs").iterdir()
    if p.name.endswith(".toml")
)


def test_help_lists_the_subcommands(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    assert "run" in capsys.readouterr().out


def test_run_writes_metrics_record_and_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--duration", "0.6", "--settle", "0.1", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "metrics.json").read_text())
    metrics = summary["metrics"]
    assert set(metrics["los_rate_rms_deg_per_s"]) == {"azimuth", "elevation"}
    # the default sway turns the carrier about the elevation axis: the loop must isolate it
    assert metrics["isolation_db"]["elevation"] < -10.0
    assert (out / "timeplot.png").stat().st_size > 10_000
    assert (out / "record.npz").is_file()
    assert "isolation_db" in capsys.readouterr().out


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load(name):
    scenario = load_scenario(name)
    assert scenario.description


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("durations = 3\n", "unknown key.*durations"),
        ("duration = -1\n", "duration = -1"),
        ("[plant.parameters]\nfriction = -0.1\n", "friction = -0.1"),
        ("[filter]\ntype = 'wiener'\n", "'wiener'"),
        ("[controller]\ntype = 'lqr'\n", "'lqr'"),
        ("[[carrier]]\ntype = 'sine'\nchannel = 'heave'\nfrequency_hz = 1\n", "heave"),
        ("[sensors]\npreset = 'nope'\n", "nope"),
        ("[plant]\nmodel = 'missing.xml'\n", "missing.xml"),
    ],
)
def test_bad_scenarios_fail_before_running_and_name_the_value(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SpecError, match=message):
        load_scenario(path)


def test_cli_reports_bad_input_with_exit_code_2(tmp_path, capsys):
    code = main(["run", "--filter", "wiener", "--out", str(tmp_path / "x"), "--quiet"])
    assert code == 2
    assert "wiener" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # nothing was started
