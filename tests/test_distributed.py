"""Ray: a sweep and a tuning run dispatched as tasks equal the in-process results."""

from __future__ import annotations

import time

import pytest

from gimbal_sim.analysis.sweep import run_sweep, sweep_points
from gimbal_sim.tuning import tune

ray = pytest.importorskip("ray", reason="Ray tests need gimbal-sim[distributed]")

POOR = {"type": "pi", "kp": [1.74 / 5, 0.454 / 5], "ki": [54.7 / 5, 14.3 / 5]}


@pytest.fixture(scope="session")
def local_ray(tmp_path_factory):
    """One local 2-CPU cluster for every Ray test (it takes 20–30 s to start), its logs and
    temporary files in a temporary folder."""
    temp = tmp_path_factory.mktemp("ray")
    start = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=str(temp), log_to_driver=False)
    print(f"ray started in {time.perf_counter() - start:.1f} s")
    yield "auto"
    ray.shutdown()


def test_a_sweep_on_ray_equals_the_in_process_sweep(local_ray):
    points = sweep_points({"carrier.0.frequency_hz": [0.5, 1.0], "seed": [0, 1]})
    kwargs = {"max_episode_steps": 200, "settle": 0.05, "progress": False}
    start = time.perf_counter()
    on_ray = run_sweep("sway", points, ray=local_ray, **kwargs)
    print(f"sweep on ray: {time.perf_counter() - start:.1f} s")
    assert on_ray.rows == run_sweep("sway", points, **kwargs).rows


def test_two_tuning_generations_on_ray_equal_the_in_process_run(local_ray, tmp_path):
    settings = {
        "method": "cma",
        "budget": 12,
        "population": 6,
        "seeds": 2,
        "max_episode_steps": 200,
        "controller": POOR,
        "progress": False,
        # one row layout for both runs: the sensors' noise depends on the row
        "sensors": "ideal",
        "filter": "passthrough",
    }
    start = time.perf_counter()
    on_ray = tune("Sway", ray=local_ray, out=tmp_path / "ray", **settings)
    print(f"tuning on ray: {time.perf_counter() - start:.1f} s")
    here = tune("Sway", **settings)
    assert [e["costs"] for e in on_ray.entries] == [e["costs"] for e in here.entries]
    assert on_ray.parameters == here.parameters
    assert (tmp_path / "ray" / "history.jsonl").read_text().count("\n") == 1 + 1 + 12
