"""One name per scenario: every entry point takes a shipped scenario's three names.

The expected names come from Gymnasium's registry (what ``gymnasium.make``
takes) and the files in ``envs/``, not from the resolver under test.
"""

from __future__ import annotations

import re

import gymnasium
import pytest
from gymnasium.envs.registration import registry

import gimbal_sim  # noqa: F401  (registers the ids)
from gimbal_sim.cli import main
from gimbal_sim.env.episodes import resolve_scenario
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.validation import SpecError

SHIPPED_IDS = sorted(
    k for k in registry if k.startswith("gimbal_sim/") and k != "gimbal_sim/Gimbal-v0"
)


def names_of(env_id: str) -> tuple[str, str, str]:
    """(file stem, id name part, id) of a registered shipped environment."""
    stem = registry[env_id].kwargs["scenario"]
    part = re.fullmatch(r"gimbal_sim/(\w+)-v0", env_id).group(1)
    return stem, part, env_id


def test_the_registry_holds_every_shipped_scenario():
    from gimbal_sim.scenario.loader import shipped_scenarios

    assert sorted(names_of(i)[0] for i in SHIPPED_IDS) == shipped_scenarios()
    assert {"sway", "sway-dob"} <= set(shipped_scenarios())


@pytest.mark.parametrize("env_id", SHIPPED_IDS)
def test_the_library_entry_points_take_all_three_names(env_id):
    stem, part, full = names_of(env_id)
    assert part.lower() == stem.replace("-", "").lower()  # the name part is the stem's CamelCase
    for name in (stem, part, full):
        assert load_scenario(name).name == stem, name
        assert resolve_scenario(name).name == stem, name  # tune and sweep


@pytest.mark.parametrize("name", ["sway-dob", "SwayDob", "gimbal_sim/SwayDob-v0"])
def test_gymnasium_generic_id_takes_all_three_names(name):
    with gymnasium.make("gimbal_sim/Gimbal-v0", scenario=name) as env:
        assert env.unwrapped.scenario.name == "sway-dob"


@pytest.mark.parametrize("name", ["Sway", "gimbal_sim/Sway-v0", "sway"])
def test_run_takes_all_three_names(tmp_path, capsys, monkeypatch, name):
    monkeypatch.setattr("gimbal_sim.commands.run.plot_run", lambda *a, **k: None)
    argv = ["run", "--quiet", "--scenario", name, "--duration", "0.05", "--settle", "0.01"]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 0
    assert '"scenario": "sway"' in (tmp_path / "o" / "metrics.json").read_text()


def test_every_entry_point_lists_the_names_the_same_way(tmp_path, capsys):
    with pytest.raises(SpecError) as caught:
        load_scenario("Swaydob")
    expected = str(caught.value)
    assert "sway-dob (SwayDob)" in expected and "gimbal_sim/<Name>-v0" in expected
    commands = {
        "run": ["run", "--scenario", "Swaydob"],
        "run --disturbance": ["run", "--disturbance", "Swaydob"],
        "tune": ["tune", "Swaydob"],
        "sweep": ["sweep", "Swaydob", "--grid", "seed=0,1"],
    }
    for what, argv in commands.items():
        out = tmp_path / what.replace(" ", "_")
        assert main([*argv, "--quiet", "--out", str(out)]) == 2, what
        err = capsys.readouterr().err.strip()
        assert err.split(": error: ", 1)[1] == expected, what
        assert not out.exists()
    with pytest.raises(SpecError) as caught:
        gymnasium.make("gimbal_sim/Gimbal-v0", scenario="Swaydob")
    assert str(caught.value) == expected
