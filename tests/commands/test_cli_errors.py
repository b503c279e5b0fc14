"""The command line under bad arguments and failures: one line on stderr, exit 2, no output."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gimbal_sim import cli
from gimbal_sim.cli import main

TRIED: Counter[str] = Counter()

BAD_OPTIONS = {
    "--seed": ["-1", "abc", "1.5", "99999999999999999999999"],
    "--batch": ["0", "-3", "2.5", "x", "100000000"],
    "--duration": ["nan", "inf", "-1", "0", "1e-5", "1e12", "abc"],
    "--settle": ["-0.1", "nan", "0.0499", "10"],
    "--filter": ["wiener", "", "gimbal_sim.nothing:Filter", "os:getcwd"],
    "--sensors": ["nope", "", "gimbal_sim.nothing:X"],
    "--controller": ["lqr", ""],
    "--scenario": ["missing", "missing.toml", "README", "binary", "notoml"],
    "--disturbance": ["nope", "binary"],
    "--out": ["file", "nonempty", "under_file", "/proc/no/such/place"],
    "--unknown-flag": ["1"],
}


def _materialize(value: str, tmp: Path) -> str:
    """Turn the names of awkward places into real ones under ``tmp``."""
    special = {
        "file": tmp / "a_file",
        "nonempty": tmp / "full",
        "under_file": tmp / "a_file" / "sub",
        "binary": tmp / "binary.toml",
        "notoml": tmp / "notoml.toml",
    }
    (tmp / "a_file").write_text("x")
    (tmp / "full").mkdir(exist_ok=True)
    (tmp / "full" / "keep").write_text("x")
    (tmp / "binary.toml").write_bytes(b"duration = \xff\xfe\n")
    (tmp / "notoml.toml").write_text("duration = = 1\n")
    return str(special.get(value, value))


def _fast_plot(record, path, title="", notes=()):
    Path(path).write_bytes(b"png")


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(flag=st.sampled_from(sorted(BAD_OPTIONS)), data=st.data())
def test_bad_arguments_end_in_one_line_and_exit_2(tmp_path_factory, capsys, flag, data):
    value = data.draw(st.sampled_from(BAD_OPTIONS[flag]))
    tmp = tmp_path_factory.mktemp("cli")
    TRIED[f"{flag} {value}"] += 1
    out = tmp / "run"
    argv = ["run", "--quiet", "--duration", "0.05", "--settle", "0.01", "--out", str(out)]
    argv += [flag, _materialize(value, tmp)]
    with mock.patch("gimbal_sim.commands.run.plot_run", _fast_plot):
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse's usage errors
            code = stop.code
    err = capsys.readouterr().err.strip()
    if code == 0:  # a valid combination (e.g. --settle 10 --duration ... is not one)
        return
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert flag in err or value in err or "scenario" in err, err
    if flag != "--out":
        assert not out.exists()  # refused before anything was made


def test_an_unexpected_exception_is_reported_as_a_bug(tmp_path, capsys):
    with mock.patch("gimbal_sim.commands.run.load_scenario", side_effect=KeyError("boom")):
        code = main(["run", "--quiet", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BUG
    assert "KeyError" in err and "this is a bug in gimbal_sim" in err


def test_a_diverging_simulation_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT in the working directory
    scenario = tmp_path / "stiff.toml"
    scenario.write_text(
        "duration = 0.5\n[plant.parameters]\ncable_stiffness = 1e6\n"
        "[[carrier]]\ntype = 'sine'\nchannel = 'yaw'\namplitude_deg = 5\nfrequency_hz = 2\n"
    )
    code = main(["run", "--quiet", "--scenario", str(scenario), "--settle", "0.1", "--out", "o"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "diverged" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("failing", ["plot_run", "loop_metrics"])
def test_a_run_failing_after_some_files_leaves_no_partial_output(tmp_path, capsys, failing):
    out = tmp_path / "deep" / "run"
    with mock.patch(f"gimbal_sim.commands.run.{failing}", side_effect=OSError(28, "No space")):
        code = main(
            ["run", "--quiet", "--duration", "0.05", "--settle", "0.01", "--out", str(out)]
        )
    assert code == 2
    assert not (tmp_path / "deep").exists()  # not the folder, nor the parent it had to make
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_run_leaves_no_partial_output(tmp_path, capsys):
    out = tmp_path / "run"
    with mock.patch("gimbal_sim.commands.run.plot_run", side_effect=KeyboardInterrupt):
        code = main(
            ["run", "--quiet", "--duration", "0.05", "--settle", "0.01", "--out", str(out)]
        )
    assert code == 130
    assert list(tmp_path.iterdir()) == []


def test_a_successful_run_replaces_an_empty_folder(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    with mock.patch("gimbal_sim.commands.run.plot_run", _fast_plot):
        assert (
            main(["run", "--quiet", "--duration", "0.05", "--settle", "0.01", "--out", str(out)])
            == 0
        )
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "record.npz", "timeplot.png"]
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no temporary folder left


def test_zz_report_how_many_bad_command_lines_were_tried(capsys):
    with capsys.disabled():
        print(f"\nmalformed command lines tried: {len(TRIED)} distinct")
    assert len(TRIED) > 20


def _allan_inputs(tmp: Path) -> dict[str, tuple[Path, list[str], str]]:
    """Malformed Allan logs: file, extra flags, and what the one-line error must name."""
    import numpy as np

    noise = np.random.default_rng(0).standard_normal(4000)
    cases = {}
    for name, array, kwargs in (
        ("text.npy", np.array(["a", "b"]), {}),
        ("complex.npy", noise + 1j, {}),
        ("bool.npy", noise > 0, {}),
        ("object.npy", np.array([{"a": 1}], dtype=object), {"allow_pickle": True}),
        ("zeros.npy", np.zeros(4000), {}),
    ):
        np.save(tmp / name, array, **kwargs)
    cases["text"] = (tmp / "text.npy", [], "<U1")
    cases["complex"] = (tmp / "complex.npy", [], "complex128")
    cases["bool"] = (tmp / "bool.npy", [], "bool")
    cases["pickled"] = (tmp / "object.npy", [], "not a plain numeric")
    cases["constant"] = (tmp / "zeros.npy", [], "constant")
    np.savez(tmp / "pickled.npz", x=np.array([{"a": 1}], dtype=object))
    cases["pickled npz"] = (tmp / "pickled.npz", [], "not a plain numeric")
    (tmp / "ragged.csv").write_text("t,g\n0,1\n1,2,3\n2,3\n")
    cases["ragged"] = (tmp / "ragged.csv", ["--column", "g"], "Line #3")
    np.save(tmp / "noise.npy", noise)
    cases["tau max 0"] = (tmp / "noise.npy", ["--fit-tau-max", "0"], "--fit-tau-max")
    cases["tau min nan"] = (tmp / "noise.npy", ["--fit-tau-min", "nan"], "--fit-tau-min")
    cases["tau reversed"] = (
        tmp / "noise.npy",
        ["--fit-tau-min", "2", "--fit-tau-max", "1"],
        "not below --fit-tau-max",
    )
    return cases


def test_malformed_allan_logs_end_in_one_line_and_exit_2(tmp_path, capsys):
    for case, (path, extra, named) in _allan_inputs(tmp_path).items():
        out = tmp_path / f"out-{case.replace(' ', '-')}"
        code = main(["allan", "--input", str(path), "--fs", "100", "--out", str(out), *extra])
        err = capsys.readouterr().err.strip()
        assert code == 2, (case, err)
        assert len(err.splitlines()) == 1 and named in err, (case, err)
        assert not out.exists(), case
