"""Error messages name what the user wrote: the flag they forgot, a default they never
typed as a default, a stage by the name they gave it. Every case fails before running."""

from __future__ import annotations

import pytest

from gimbal_sim.cli import main
from gimbal_sim.fused import numba_available


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (
            ["sweep", "Sway", "--random", "carrier.0.frequency_hz=1:2"],
            "--random needs --samples N",
        ),
        (["sweep", "Sway", "--grid", "seed=0,1", "--samples", "3"], "--samples 3 draws only"),
        (["run", "--duration", "0.5"], "--duration 0.5 s must exceed --settle (default 0.5 s)"),
        (["run", "--settle", "10"], "the scenario's duration (5.0 s; set it with --duration)"),
        (["run", "--duration", "0.5005"], "--settle (default) = 0.5 s leaves"),
        (["run", "--duration", "0.5", "--settle", "0.5"], "must exceed --settle 0.5 s"),
    ],
)
def test_the_message_names_what_the_user_wrote(tmp_path, capsys, argv, named):
    out = tmp_path / "out"
    assert main([*argv, "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert named in err and len(err.splitlines()) == 1, err
    assert "samples = 0" not in err
    assert not out.exists()


@pytest.mark.skipif(not numba_available(), reason="the fused tick needs numba (gimbal-sim[fast])")
def test_a_fused_refusal_names_the_controller_as_given(tmp_path, capsys):
    argv = ["run", "--fused", "--controller", "pi_dob", "--quiet", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "controller 'pi_dob' (class CompensatedRateController)" in err, err
