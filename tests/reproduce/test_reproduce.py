"""`gimbal-sim reproduce --quick` end to end: figures, summaries, the paper's claims."""

from __future__ import annotations

import json
import re

import pytest

from gimbal_sim.cli import main

# Every number of /work/shared/paper.md, by id, written out here independently of the code
PAPER_IDS = {
    "setup.sample_rate",  # 1 kHz
    "setup.lowpass_bandwidth",  # 20 Hz
    "allan.dominant_terms",  # Q and N
    "sim.gyro_noise_variance",  # 1
    "sim.gyro_noise_mean",  # 0.5
    "sim.accel_noise_variance",  # 5
    "sim.accel_noise_mean",  # 1
    "sim.static.kalman_variance",  # 0.0056
    "sim.static.flp_variance",  # 0.0119
    "sim.static.kalman_psd_reduction",  # 25 dB
    "sim.static.flp_psd_reduction",  # 15 dB
    "sim.dynamic.command",  # 2 deg/s, 1 Hz
    "sim.dynamic.raw_variance",  # 1
    "sim.dynamic.kalman_variance",  # 0.02
    "sim.dynamic.flp_variance",  # 0.093
    "sim.dynamic.kalman_converges_faster",
    "exp.static.raw_variance",  # 0.323
    "exp.static.kalman_variance",  # 0.061
    "exp.static.flp_variance",  # 0.127
    "exp.static.gyro_drift",  # 0.45
    "exp.static.drift_error",  # 0.02
    "exp.static.accel_raw_variance",  # 176
    "exp.static.accel_kalman_variance",  # 36
    "exp.static.accel_drift_error",  # 0.1
    "exp.static.kalman_psd_reduction",  # 30 dB
    "exp.static.flp_psd_reduction",  # 20 dB
    "exp.dynamic.raw_variance",  # 0.56
    "exp.dynamic.kalman_variance",  # 0.11
    "exp.dynamic.flp_variance",  # 0.31
    "exp.random.kalman_better",
    "exp.response.lead",  # 0.01 s
    "exp.loop.rate_difference",
    "exp.loop.accel_psd_reduction_250hz",  # 2.5 dB
    "exp.track.command",  # 5 deg/s, 1 Hz
    "exp.track.filtered_faster",
    "exp.disturbance.unfiltered_variance",  # 0.004
    "exp.disturbance.filtered_variance",  # 0.002
}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "quick"
    assert main(["reproduce", "--quick", "--out", str(out), "--seed", "0"]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_every_figure_and_both_summaries_are_written(quick_run):
    out, doc = quick_run
    figures = [f for study in doc["studies"].values() for f in study["figures"]]
    assert len(figures) >= 7
    for name in figures:
        assert (out / name).stat().st_size > 10_000, name
    assert "| sim.static.kalman_variance |" in (out / "summary.md").read_text()
    assert doc["configuration"]["quick"] is True and doc["configuration"]["seed"] == 0
    assert "numpy" in doc["configuration"]["versions"]


def test_summary_states_results_not_how_the_code_came_to_be(quick_run):
    """summary.md and summary.json speak of the studies, never of the project's history."""
    out, _ = quick_run
    history = re.compile(r"\b(main|merged?|branch|landed|commit|not yet|left for later)\b", re.I)
    for name in ("summary.md", "summary.json"):
        found = history.findall((out / name).read_text())
        assert not found, (name, found)


def test_summary_has_every_number_of_the_paper(quick_run):
    _, doc = quick_run
    assert set(doc["paper"]) == PAPER_IDS
    for key, row in doc["paper"].items():
        assert row["ours"] is not None, key
        assert "paper" in row and "agrees" in row, key


def test_the_papers_qualitative_claims_hold_on_the_quick_run(quick_run):
    _, doc = quick_run
    cases = doc["studies"]["static"]["data"]["cases"]
    for case in (cases["sim"], doc["studies"]["dynamic"]["data"]["sim"]):
        v = case["variance_deg2_per_s2"]
        assert v["kalman"] < v["flp"] < v["raw"]
    assert doc["paper"]["exp.static.drift_error"]["ours"] < 0.02
    assert cases["sim"]["gyro_drift_error_deg_per_s"] < 0.02
    sway = doc["studies"]["disturbance"]["data"]["sway"]
    assert (
        sway["filtered"]["angle_error_variance_deg2"]
        < (sway["unfiltered"]["angle_error_variance_deg2"])
    )


def test_gyro_error_through_the_loop_matches_equation_7(quick_run):
    _, doc = quick_run
    # the quick run's variance of a short record scatters by about 5 % (1σ): over seeds 0-4
    # every filter's ratio lay within 0.93-1.11, so ±0.15 is about 3σ
    for name, row in doc["studies"]["gyro_error"]["data"]["filters"].items():
        assert row["ratio"] == pytest.approx(1.0, abs=0.15), name


def test_the_passthrough_and_lowpass_loops_isolate_as_the_linear_model_says(quick_run):
    # stepped-sine lock-in of the simulation against gimbal_sim.analysis.linear.isolation (a
    # separate, analytic computation); the FLP and the Kalman depart for reasons the
    # summary computes (their weights and gains change within the quick run)
    _, doc = quick_run
    for name in ("passthrough", "lowpass"):
        assert doc["beyond"][f"beyond.isolation.{name}"]["ours"] < 1.0, name


def test_closed_loop_and_convergence_are_reported(quick_run):
    """The Fig. 4 closed loop is the primary variant, the open loop beside it; ≥ 32 runs."""
    _, doc = quick_run
    loop = doc["studies"]["static"]["data"]["closed_loop"]["sim"]["variance"]
    assert loop["kalman"] < loop["flp"] < loop["raw"]
    assert doc["paper"]["sim.static.kalman_variance"]["ours"] == loop["kalman"]
    assert "beyond.open_loop.sim.static.kalman_variance" in doc["beyond"]
    convergence = doc["studies"]["dynamic"]["data"]["convergence"]
    assert convergence["runs"] >= 32
    assert set(convergence["convergence_s"]) >= {"kalman", "flp", "flp (average start)"}


def test_readme_table_is_the_committed_full_runs_summary():
    """The README's table comes from docs/figures/summary.json (experiments/update_docs.py)."""
    from pathlib import Path

    from gimbal_sim.reproduce.summary import readme_table

    root = Path(__file__).resolve().parents[2]
    doc = json.loads((root / "docs" / "figures" / "summary.json").read_text())
    assert doc["configuration"]["quick"] is False
    assert readme_table(doc) in (root / "README.md").read_text()
    for study in doc["studies"].values():
        for name in study["figures"]:
            assert (root / "docs" / "figures" / name).is_file(), name
