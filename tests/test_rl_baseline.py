"""The reinforcement-learning baseline runs in its --quick form and writes what it promises."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.rl

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "rl_torque_stabilize.py"


def test_rl_baseline_quick(tmp_path):
    pytest.importorskip(
        "stable_baselines3", reason="Stable-Baselines3 is not installed (pip install -e '.[rl]')"
    )
    out = tmp_path / "rl"
    subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out)],
        check=True,
        capture_output=True,
        env={"MPLBACKEND": "Agg", "PATH": ""},
    )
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
