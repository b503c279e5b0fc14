"""Error messages name what the user wrote: the flag they forgot, a default they never
typed as a default, a stage by the name they gave it. Every case fails before running."""

from __future__ import annotations

import pytest

from gimbal_sim.cli import main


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


USER_CONTROLLER = """
import numpy as np


class ZeroTorque:
    def reset(self, batch, dt, indices=None):
        self.batch = batch

    def step(self, command, estimate, measurement):
        return np.zeros((self.batch, 2))
"""


def test_a_fused_refusal_names_the_controller_as_given(tmp_path, capsys, monkeypatch):
    """A user's controller (no kernels): the fused path refuses it by the name given."""
    (tmp_path / "user_stages.py").write_text(USER_CONTROLLER)
    monkeypatch.syspath_prepend(str(tmp_path))
    given = "user_stages:ZeroTorque"
    argv = ["run", "--fused", "--controller", given, "--quiet", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"controller {given!r} (class ZeroTorque)" in err, err
