"""``reproduce --set STUDY.KEY=VALUE``: every key checked against its study, run or not.

Nothing here runs a study: each bad ``--set`` is refused before the output
folder is made, in one line (exit 2) that lists what the study declares.
"""

from __future__ import annotations

import pytest

from gimbal_sim.cli import main
from gimbal_sim.reproduce import STUDIES, check_parameters, reproduce, study_parameters
from gimbal_sim.validation import SpecError


def test_the_declared_parameters_are_the_studies_keywords():
    assert study_parameters("static") == {
        "flp_order": int,
        "flp_step": float,
        "sample_time_s": float,
        "kalman_gyro_noise_scale": float,
    }
    assert study_parameters("allan") == {}
    for name in STUDIES:  # each declared type is one a --set text can be read as
        assert set(study_parameters(name).values()) <= {int, float, str}, name


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--set", "static.K=3", "--only", "static"], "no parameter 'K'; allowed: flp_order, "),
        (["--set", "static.K=3", "--only", "dynamic"], "no parameter 'K'"),
        (["--set", "static.flp_order=32", "--only", "dynamic"], "study static does not run"),
        (["--set", "static.flp_order=3.5"], "'3.5' is not a whole number"),
        (["--set", "static.flp_step=fast"], "'fast' is not a number"),
        (["--set", "static.flp_step=nan"], "--set static.flp_step = nan is not finite"),
        (["--set", "allan.duration=10"], "allowed: none"),
        (["--set", "nope.x=1"], "study 'nope' is not known"),
        (["--set", "static=1"], "allowed form: STUDY.KEY=VALUE"),
    ],
)
def test_a_bad_set_is_one_line_before_anything_is_written(tmp_path, capsys, argv, named):
    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err, err
    assert "internal error" not in err
    assert not out.exists()


def test_the_library_checks_the_same_way(tmp_path):
    with pytest.raises(SpecError, match="study static does not run"):
        reproduce(tmp_path / "o", only=["dynamic"], parameters={"static": {"flp_order": 32}})
    with pytest.raises(SpecError, match=r"flp_order = 2\.5 is not a whole number"):
        reproduce(tmp_path / "o", only=["static"], parameters={"static": {"flp_order": 2.5}})
    assert not (tmp_path / "o").exists()
    # an int for a float is the float; the values come back as the declared types
    checked = check_parameters({"static": {"flp_order": 8, "flp_step": 1}}, ["static"])
    assert checked == {"static": {"flp_order": 8, "flp_step": 1.0}}
    assert isinstance(checked["static"]["flp_step"], float)
