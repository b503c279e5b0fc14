"""The reinforcement-learning baseline runs in its --quick form and writes what it promises;
a saved policy evaluates again with --policy, beside --compare's scenario files."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.rl

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "rl_torque_stabilize.py"


def run_script(*args: str) -> None:
    subprocess.run(
        [sys.executable, str(SCRIPT), *args],
        check=True,
        capture_output=True,
        env={"MPLBACKEND": "Agg", "PATH": ""},
    )


def test_rl_baseline_quick(tmp_path):
    pytest.importorskip(
        "stable_baselines3", reason="Stable-Baselines3 is not installed (pip install -e '.[rl]')"
    )
    out = tmp_path / "rl"
    run_script("--quick", "--out", str(out))
    summary = json.loads((out / "rl.json").read_text())
    assert summary["quick"] is True and summary["training_steps"] > 0
    assert summary["action_mode"] == "rate" and summary["action_repeat"] == 10
    assert len(summary["evaluation_seeds"]) == 2
    assert set(summary["results"]) == {"ppo", "pi", "pi_dob"}
    for result in summary["results"].values():
        # every control tick of the evaluation episodes observed
        assert result["ticks"] == summary["evaluation_ticks"] == 500
        # at the control period, whatever the policy's repeat (held by the evaluation)
        assert result["simulated_s"] == pytest.approx(500 * 1e-3, rel=1e-9)
        assert all(math.isfinite(v) for v in result["los_rate_rms_deg_per_s"].values())
        # the documented scale: of order one per tick
        assert -50 < result["mean_reward_per_tick"] < 0
    # the rate loops hold the line of sight far better than the carrier moves
    assert summary["results"]["pi"]["isolation_db_elevation"] < -10
    assert (out / "rl.png").stat().st_size > 10_000
    assert (out / "ppo.zip").is_file() and (out / "vecnormalize.pkl").is_file()
    # the saved policy, loaded instead of trained, beside the shipped scenario's file
    again = tmp_path / "again"
    shipped = SCRIPT.parents[1] / "envs" / "torque-stabilize.toml"
    run_script(
        "--quick", "--out", str(again), "--policy", str(out), "--compare", f"file={shipped}"
    )
    loaded = json.loads((again / "rl.json").read_text())
    assert (
        loaded["policy_from"] == str(out) and loaded["training_steps"] == summary["training_steps"]
    )
    assert set(loaded["results"]) == {"ppo", "pi", "pi_dob", "file"}

    def close(a: dict, b: dict) -> None:
        for key in ("mean_reward_per_tick", "isolation_db_elevation"):
            assert a[key] == pytest.approx(b[key], rel=1e-9)
        for axis, value in a["los_rate_rms_deg_per_s"].items():
            assert value == pytest.approx(b["los_rate_rms_deg_per_s"][axis], rel=1e-9)

    # the same policy and observation statistics on the same seeds: the same episodes
    close(loaded["results"]["ppo"], summary["results"]["ppo"])
    # the scenario's own file (general path) is the PI row (fused tick), equal to rounding
    close(loaded["results"]["file"], loaded["results"]["pi"])
