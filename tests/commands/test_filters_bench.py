"""``gimbal-sim bench`` runs and writes what it promises (a smoke test; no timing is asserted).

The harness is the repository's ``benchmarks/`` folder; ``gimbal-sim bench``
finds it beside the package it was installed from, and says what to do where
it is not there (a wheel install).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import gimbal_sim.commands.bench as bench_command
from gimbal_sim.cli import main
from gimbal_sim.control import CONTROLLER_TYPES
from gimbal_sim.filters import FusionKalmanFilter
from gimbal_sim.scenario.loader import shipped_scenarios
from gimbal_sim.sensors import available_presets


def test_bench_writes_results_and_ratios(tmp_path, capsys):
    code = main(
        [
            "bench",
            "--out",
            str(tmp_path),
            "--batch",
            "1",
            "3",
            "--filters",
            "lowpass",
            "kalman",
            "--ticks",
            "20",
            "--repeat",
            "1",
            "--filterpy-gimbal-ticks",
            "6",
            "--no-env",
        ]
    )
    assert code == 0
    summary = json.loads((tmp_path / "bench.json").read_text())
    seen = {(r["filter"], r["batch"], r["regime"]) for r in summary["results"]}
    for batch in (1, 3):
        assert ("lowpass", batch, "steady") in seen
        assert ("kalman", batch, "transient") in seen and ("kalman", batch, "frozen") in seen
        assert ("filterpy KF", batch, "predict+update") in seen
        for stage in ("loop tick", "  plant step", "  sensors", "  filter", "  controller"):
            assert (stage, batch, "sway") in seen
        # every shipped sensor preset, controller and scenario profile is a stage row
        stages = [f"sensors ({name})" for name in available_presets()]
        stages += [f"controller ({name})" for name in CONTROLLER_TYPES]
        stages += [f"carrier ({name})" for name in shipped_scenarios()]
        for stage in stages:
            assert (stage, batch, "stage") in seen, stage
    for r in summary["results"]:
        assert r["us_per_tick"] > 0
        assert r["us_per_gimbal_tick"] * r["batch"] == pytest.approx(r["us_per_tick"])
    assert "filterpy_over_kalman_frozen_batch_1" in summary["ratios"]
    assert "filterpy KF" in capsys.readouterr().out


def test_bench_refuses_unknown_filter(tmp_path, capsys):
    assert main(["bench", "--out", str(tmp_path), "--filters", "kalmann"]) == 2
    assert "allowed" in capsys.readouterr().err


def test_bench_freeze_ticks_reach_the_frozen_gain():
    """The bench reaches its "frozen" regime by stepping FREEZE_TICKS ticks; check they suffice."""
    bench_command.load_harness()
    from benchmarks.filters import DT, FREEZE_TICKS, bench_kalman_spec

    filt = FusionKalmanFilter(bench_kalman_spec())
    filt.reset(1, DT)
    filt.schedule.ensure(FREEZE_TICKS - 1)
    assert filt.schedule.frozen_age is not None and filt.schedule.frozen_age <= FREEZE_TICKS


def test_bench_quick_writes_every_environment_field(tmp_path, capsys):
    """``--quick``: the floors, env.step, the vector envs, the reference environment and
    the memory figures are all written (values are timings: only their presence and sign
    are checked)."""
    assert main(["bench", "--quick", "--out", str(tmp_path), "--filters", "kalman"]) == 0
    env = json.loads((tmp_path / "bench.json").read_text())["env"]
    rows = {(r["row"], r["batch"]) for r in env["results"]}
    for row in (
        ("mj_step loop", 1),
        ("mj_step loop", 4),
        ("Gymnasium wrappers, empty env", 1),
        ("ClosedLoop.step", 1),
        ("env.step (kalman)", 1),
        ("GimbalVectorEnv", 1),
        ("GimbalVectorEnv", 4),
        ("SyncVectorEnv", 4),
        ("InvertedPendulum-v5 env.step", 1),
        ("InvertedPendulum-v5 mj_step loop", 1),
        ("ClosedLoop.step, fused", 1),
        ("env.step (kalman), fused", 1),
        ("GimbalVectorEnv, fused", 1),
        ("GimbalVectorEnv, fused", 4),
    ):
        assert row in rows, row
    assert any(name == "mujoco.rollout 2 threads" for name, _ in rows)
    assert all(r["us_per_tick"] > 0 for r in env["results"])
    for key in (
        "env_step_over_mj_step",
        "inverted_pendulum_env_over_mj_step",
        "closed_loop_step_over_mj_step",
        "real_time_factor_env_step",
        "gymnasium_wrappers_over_mj_step",
        "calls_per_env_step",
        "vector_env_4_over_rollout_4",
        "sync_4_over_vector_env_4",
        "mj_step_loop_4_over_rollout_4",
        "fused_env_step_over_mj_step",
        "fused_closed_loop_step_over_mj_step",
        "fused_vector_env_4_over_rollout_4",
        "fused_real_time_factor_env_step",
        "field_vector_env_4_over_rollout_4",
    ):
        assert env[key] > 0
    assert env["fused_start"]["first_tick_empty_cache_s"] > 0
    assert env["fused_start"]["first_tick_warm_cache_s"] > 0
    assert env["memory"]["peak_bytes_long"] > 0 and env["memory"]["steps_long"] > 0


def test_bench_without_the_harness_says_where_it_is_and_what_to_do(tmp_path, monkeypatch, capsys):
    """A wheel install has no benchmarks/ folder beside the package: one line, status 2."""
    monkeypatch.setattr(bench_command, "harness_folder", lambda: tmp_path / "benchmarks")
    assert main(["bench", "--quick", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "benchmarks/ folder" in err and str(tmp_path / "benchmarks") in err
    assert "pip install -e ." in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_python_m_benchmarks_is_the_same_command():
    """``python -m benchmarks`` from the repository root: the same options, statuses and
    messages as ``gimbal-sim bench`` (an unknown filter is refused before any timing)."""
    root = Path(bench_command.harness_folder()).parent
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--filters", "kalmann"],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert "gimbal-sim bench: error: --filters: 'kalmann' is not known" in done.stderr
