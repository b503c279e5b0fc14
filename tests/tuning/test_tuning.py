"""Tuning through the vector env: each method improves poor gains; the journal resumes."""

from __future__ import annotations

import importlib.util
import json
import time
import tomllib

import numpy as np
import pytest

from gimbal_sim.cli import main
from gimbal_sim.env.episodes import run_episodes
from gimbal_sim.env.vector_env import GimbalVectorEnv
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.tuning import Evaluator, evaluate, resume, tune
from gimbal_sim.validation import SpecError

# the shipped PI gains, a factor 5 too low on both axes
POOR = {"type": "pi", "kp": [1.74 / 5, 0.454 / 5], "ki": [54.7 / 5, 14.3 / 5]}
SHORT = {"max_episode_steps": 300, "seeds": 2, "controller": POOR, "progress": False}

METHODS = [
    pytest.param({"method": "cma"}, id="cma"),
    pytest.param({"method": "scipy"}, id="scipy"),
    pytest.param({"method": "optuna", "sampler": "tpe"}, id="optuna-tpe"),
    pytest.param({"method": "optuna", "sampler": "cmaes"}, id="optuna-cmaes"),
]


@pytest.mark.parametrize("method", METHODS)
def test_every_method_improves_poor_gains_at_least_twofold(method):
    start = time.perf_counter()
    result = tune("Sway", budget=40, **SHORT, **method)
    print(
        f"{method}: {result.initial_cost:.4g} → {result.cost:.4g} "
        f"({result.improvement:.3g}×) in {time.perf_counter() - start:.1f} s"
    )
    assert result.improvement >= 2.0
    assert result.evaluations <= 40
    assert result.parameters.keys() == {"kp_azimuth", "kp_elevation", "ki_azimuth", "ki_elevation"}


CANDIDATES = np.array([[0.35, 0.09, 11.0, 2.9], [1.74, 0.454, 54.7, 14.3]])


def test_a_population_costs_what_each_candidate_costs_alone():
    noise_free = {"sensors": "ideal", "filter": "passthrough", "max_episode_steps": 100}
    together = evaluate("Sway", CANDIDATES, [3, 4], **noise_free)
    alone = [evaluate("Sway", c[None, :], [3, 4], **noise_free) for c in CANDIDATES]
    assert together.shape == (2, 2)
    np.testing.assert_array_equal(together, np.concatenate(alone))
    assert together[1].mean() < together[0].mean()


def test_with_noisy_sensors_a_candidate_sees_the_noise_of_its_seeds():
    together = evaluate("Sway", CANDIDATES, [3, 4], max_episode_steps=100)
    alone = [evaluate("Sway", c[None, :], [3, 4], max_episode_steps=100) for c in CANDIDATES]
    np.testing.assert_array_equal(together, np.concatenate(alone))


def test_a_candidate_the_controller_refuses_costs_an_episode_ended_at_once():
    evaluator = Evaluator("Sway", max_episode_steps=50)
    # ki/kp = 2000 1/s > 1/dt: the PI's back-calculation refuses it
    costs = evaluator(["kp_azimuth", "ki_azimuth"], np.array([[0.2, 400.0], [1.74, 54.7]]), [0])
    assert costs[0, 0] == evaluator.refused_cost
    assert costs[1, 0] < evaluator.refused_cost


def test_results_and_a_tuned_scenario_that_runs_the_tuned_gains(tmp_path):
    out = tmp_path / "tuned"
    result = tune("Sway", method="cma", budget=16, population=8, out=out, **SHORT)
    assert {p.name for p in out.iterdir()} == {
        "history.jsonl",
        "best.json",
        "tuned.toml",
        "convergence.png",
    }
    best = json.loads((out / "best.json").read_text())
    assert best["parameters"] == result.parameters
    assert best["cost_before_tuning"] == result.initial_cost > best["cost"] == result.cost
    lines = (out / "history.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 1 + 16  # header, the untuned candidate, the budget
    assert {"parameters", "costs", "wall_time_s"} <= json.loads(lines[2]).keys()
    assert (out / "convergence.png").stat().st_size > 10_000

    scenario = load_scenario(out / "tuned.toml")
    p = result.parameters
    assert scenario.active_controller.kp == (p["kp_azimuth"], p["kp_elevation"])
    assert scenario.active_controller.ki == (p["ki_azimuth"], p["ki_elevation"])
    env = GimbalVectorEnv(num_envs=2, max_episode_steps=300, scenario=scenario)
    returns = run_episodes(env, [0, 1]).returns
    # each gimbal draws from its own seed, whatever its row: the same episodes exactly
    assert -returns.mean() == result.cost


def test_tuned_toml_keeps_the_scenario_s_per_filter_tables(tmp_path):
    out = tmp_path / "tuned"
    tune(
        "Sway",
        space=["kp_elevation"],
        method="scipy",
        budget=6,
        population=3,
        out=out,
        max_episode_steps=100,
        seeds=1,
        filter="lowpass",
        progress=False,
    )
    text = (out / "tuned.toml").read_text()
    assert "[controller.per_filter.lowpass]" in text
    scenario = load_scenario(out / "tuned.toml").with_stages(filter="lowpass")
    best = json.loads((out / "best.json").read_text())["parameters"]["kp_elevation"]
    assert scenario.active_controller.kp[1] == best
    assert load_scenario(out / "tuned.toml").controller.kp == (1.74, 0.454)


def test_the_whole_budget_is_spent_and_the_file_says_what_it_holds(tmp_path, capsys):
    """A budget of 10 with generations of 4: two whole CMA-ES generations and a partial one
    of 2, said before the run and in best.json; tuned.toml's description names the
    controller it holds (pi_dob), not the source's "…, Kalman, PI"."""
    out = tmp_path / "tuned"
    result = tune(
        "Sway",
        space=["kp_elevation", "dob_bandwidth_hz_elevation"],
        method="cma",
        budget=10,
        population=4,
        out=out,
        max_episode_steps=100,
        seeds=1,
        controller="pi_dob",
    )
    assert result.evaluations == 10
    lines = (out / "history.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 1 + 10  # header, the untuned candidate, the budget
    best = json.loads((out / "best.json").read_text())
    assert best["evaluations"] == best["budget"] == 10 and "stopped_early" not in best
    assert "2 CMA-ES generations of 4, then a last partial one of 2" in best["budget_plan"]
    assert best["budget_plan"] in capsys.readouterr().err
    description = tomllib.loads((out / "tuned.toml").read_text())["description"]
    assert "controller pi_dob" in description and "filter kalman" in description
    assert not description.endswith("PI"), description


class _Killed(Exception):
    pass


@pytest.mark.parametrize("method", METHODS[:3])
def test_a_killed_run_resumes_to_the_uninterrupted_result(tmp_path, monkeypatch, method):
    settings = {"budget": 24, "population": 6, **SHORT, **method}
    whole = tune("Sway", out=tmp_path / "whole", **settings)

    run = Evaluator.__call__
    calls = []

    def dies_in_the_third_batch(self, *args):
        calls.append(1)
        if len(calls) == 3:
            raise _Killed
        return run(self, *args)

    monkeypatch.setattr(Evaluator, "__call__", dies_in_the_third_batch)
    with pytest.raises(_Killed):
        tune("Sway", out=tmp_path / "killed", **settings)
    monkeypatch.setattr(Evaluator, "__call__", run)
    journal = (tmp_path / "killed" / "history.jsonl").read_text().splitlines()
    assert 2 < len(journal) < 1 + len(whole.entries)  # two batches survived, not the third

    resumed = resume(tmp_path / "killed", progress=False)
    assert resumed.parameters == whole.parameters
    assert resumed.cost == whole.cost
    assert [e["costs"] for e in resumed.entries] == [e["costs"] for e in whole.entries]


def test_tune_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    argv = [
        "tune",
        "Sway",
        "--controller",
        "pi",
        "--method",
        "cma",
        "--budget",
        "8",
        "--population",
        "4",
        "--seeds",
        "1",
        "--steps",
        "100",
        "--space",
        "kp_elevation",
        "--space",
        "ki_elevation=2:100",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    assert "lower" in capsys.readouterr().out
    best = json.loads((out / "best.json").read_text())
    assert set(best["parameters"]) == {"kp_elevation", "ki_elevation"}
    assert 2 <= best["parameters"]["ki_elevation"] <= 100
    assert main(["tune", "--resume", str(out), "--quiet"]) == 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--space", "kq_azimuth"], "unknown parameter(s) 'kq_azimuth'"),
        (["--space", "kp_azimuth=5:1"], "low < high"),
        (["--space", "kp_azimuth=nan:1"], "not a finite number"),
        (["--budget", "0"], "argument --budget: '0' is outside the allowed range"),
        (["--ray", "127.0.0.1:9"], "no Ray cluster answers"),
        (["--method", "optuna", "--sampler", "gp"], None),
    ],
)
def test_bad_tuning_input_is_one_line_before_any_work(tmp_path, capsys, argv, message):
    if message is None:  # the GP sampler: refused only where torch is missing
        if importlib.util.find_spec("torch") is not None:
            pytest.skip("torch is installed: the GP sampler runs")
        message = "needs torch"
    out = tmp_path / "bad"
    try:
        code = main(["tune", "Sway", "--steps", "50", "--out", str(out), "--quiet", *argv])
    except SystemExit as stop:  # refused by the parser (gimbal_sim.commands.arguments)
        code = stop.code
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_corrupt_journal_line_is_refused_by_number(tmp_path, capsys):
    out = tmp_path / "run"
    tune(
        "Sway",
        method="cma",
        budget=4,
        population=4,
        out=out,
        max_episode_steps=50,
        seeds=1,
        progress=False,
    )
    lines = (out / "history.jsonl").read_text().splitlines()
    lines[3] = lines[3][:20]
    (out / "history.jsonl").write_text("\n".join(lines) + "\n")
    assert main(["tune", "--resume", str(out), "--quiet"]) == 2
    assert "line 4 is not valid JSON" in capsys.readouterr().err
    with pytest.raises(SpecError, match=r"no history\.jsonl"):
        resume(tmp_path / "nothing")
