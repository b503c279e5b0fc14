"""The scenario JSON Schema: a valid draft-2020-12 schema that accepts every shipped
scenario and refuses what the loader refuses for type, name and key reasons."""

from __future__ import annotations

import json
import tomllib
from importlib import resources

import jsonschema
import pytest

from gimbal_sim.cli import main
from gimbal_sim.scenario.schema import scenario_schema

VALIDATOR = jsonschema.Draft202012Validator(scenario_schema())


def test_schema_is_valid_and_written_by_the_cli(tmp_path):
    jsonschema.Draft202012Validator.check_schema(scenario_schema())
    assert main(["schema", "--out", str(tmp_path / "s.json")]) == 0
    assert json.loads((tmp_path / "s.json").read_text()) == scenario_schema()


@pytest.mark.parametrize(
    "path",
    [p for p in resources.files("gimbal_sim.envs").iterdir() if p.name.endswith(".toml")],
    ids=lambda p: p.name,
)
def test_shipped_scenarios_validate(path):
    assert not list(VALIDATOR.iter_errors(tomllib.loads(path.read_text())))


@pytest.mark.parametrize(
    "text",
    [
        "durations = 3\n",
        'duration = "0.2"\n',
        "[filter]\ntype = 'wiener'\n",
        "[filter]\ntype = 'lowpass'\ncutof_hz = 20\n",
        "[controller]\ntype = 'pi'\nkp = 'big'\n",
        "[sensors]\npreset = 'nope'\n",
        "[plant]\nmass = 3\n",
        "[[carrier]]\ntype = 'sine'\nchannel = 'heave'\n",
        "[[carrier]]\ntype = 'sine'\nchannel = 'pitch'\namplitude_dg = 2\n",
        "[[carrier]]\ntype = 'random_vibration'\nchannel = 'z'\npsd = [1, 2]\n",
    ],
)
def test_schema_refuses_what_the_loader_refuses(text):
    assert list(VALIDATOR.iter_errors(tomllib.loads(text)))


def test_user_stages_pass_the_schema():
    doc = {"filter": {"type": "my_pkg.filters:Mine", "gain": 2}, "controller": "my_pkg:Ctl"}
    assert not list(VALIDATOR.iter_errors(doc))
