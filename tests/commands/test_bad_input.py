"""Malformed input, as a hostile but realistic user types it: one clear SpecError or a valid run.

Each property test mutates one place of a valid input (a scenario table, the
shipped model, a replay CSV, a loop call) and asserts that the result is
either accepted (and then builds and steps) or refused with a
:class:`SpecError` naming the offending key or file, never any other
exception. ``TRIED`` counts the distinct inputs each surface tried; the last
test prints the counts.
"""

from __future__ import annotations

import copy
import math
import re
from collections import defaultdict

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gimbal_sim.control import make_controller
from gimbal_sim.filters.passthrough import PassThrough
from gimbal_sim.limits import RECORD_BYTES_PER_TICK, run_ticks
from gimbal_sim.loop import ClosedLoop
from gimbal_sim.plant.gimbal_plant import GimbalPlant, load_model
from gimbal_sim.profiles import CsvReplaySpec, make_profile
from gimbal_sim.resources import model_path
from gimbal_sim.scenario.loader import load_scenario, scenario_from_mapping
from gimbal_sim.sensors import SensorSuite, load_preset
from gimbal_sim.signals import CARRIER_CHANNELS
from gimbal_sim.validation import SpecError

TRIED: dict[str, set[str]] = defaultdict(set)
"""Distinct malformed inputs tried, per surface."""

PROPERTY = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

VALID = {
    "duration": 0.5,
    "control_rate": 1000.0,
    "plant": {"physics_rate": 1000.0, "parameters": {"friction": [0.03, 0.02], "damping": 0.01}},
    "sensors": {"preset": "mpu6050"},
    "filter": {"type": "lowpass", "cutoff_hz": 20.0, "order": 2},
    "controller": {"type": "pi", "kp": [1.74, 0.454], "ki": [54.7, 14.3]},
    "carrier": [{"type": "sine", "channel": "pitch", "amplitude_deg": 2.0, "frequency_hz": 1.0}],
    "command": [
        {"type": "square", "channel": "elevation", "amplitude_deg_per_s": 5.0, "frequency_hz": 1.0}
    ],
}

BAD_VALUES = st.sampled_from(
    [
        "0.2",
        "abc",
        "",
        True,
        False,
        math.nan,
        math.inf,
        -math.inf,
        -1,
        -1e-9,
        0,
        0.0,
        1e-12,
        1e12,
        10**12,
        -1e300,
        2.5,
        [],
        [1, 2, 3],
        [True, 1],
        ["a", "b"],
        [[1, 2], [3]],
        {},
        {"x": 1},
        5,
    ]
)


def _leaves(node, path=()):
    """Every path of the document whose value can be replaced (tables and their keys)."""
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        yield (*path, key)
        if isinstance(value, dict) or (isinstance(value, list) and isinstance(value[0], dict)):
            yield from _leaves(value, (*path, key))


LEAVES = sorted(set(_leaves(VALID)), key=repr)


def _named(path) -> str:
    """The key a message must name for a change at ``path``: the last string on it."""
    return next(p for p in reversed(path) if isinstance(p, str))


def _mutate(doc, path, action, value):
    parent = doc
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    if action == "replace":
        parent[key] = value
    elif action == "delete":
        del parent[key]
    elif action == "unknown" and isinstance(parent, dict):
        parent[f"{key}_typo"] = value
        return f"{key}_typo"
    else:
        parent[key] = value
    return _named(path)


def _accepted_runs(scenario):
    loop = scenario.build()
    loop.reset(1, np.random.default_rng(0))
    for _ in range(2):
        loop.step()


@PROPERTY
@given(
    path=st.sampled_from(LEAVES),
    action=st.sampled_from(["replace", "delete", "unknown"]),
    value=BAD_VALUES,
)
def test_malformed_scenario_tables_fail_naming_the_key_and_file(tmp_path, path, action, value):
    doc = copy.deepcopy(VALID)
    named = _mutate(doc, path, action, value)
    TRIED["TOML"].add(repr((path, action, value)))
    source = tmp_path / "bad.toml"
    try:
        scenario = scenario_from_mapping(doc, "bad", source)
    except SpecError as err:
        message = str(err)
        assert str(source) in message, message
        # the key the user typed, or for a deleted required key, the key now missing
        # (a unit-suffixed key's SI field when it is missing: amplitude for amplitude_deg)
        assert named in message or named.split("_")[0] in message, (named, message)
        return
    try:  # some checks need the control period, known when the loop is built
        _accepted_runs(scenario)
    except SpecError as err:
        assert named in str(err), (named, str(err))


MODEL_TEXT = model_path().read_text()
ATTRIBUTES = [
    (m.start(2), m.end(2), m.group(1)) for m in re.finditer(r'(\w+)="([^"]*)"', MODEL_TEXT)
]


@settings(PROPERTY, max_examples=150)
@given(
    where=st.sampled_from(ATTRIBUTES),
    value=st.sampled_from(["nan", "inf", "-inf", "abc", "", "-1", "0", "1e400", "1 2", "1e30"]),
)
def test_malformed_models_fail_naming_the_file(tmp_path, where, value):
    start, end, attribute = where
    text = MODEL_TEXT[:start] + value + MODEL_TEXT[end:]
    TRIED["model"].add(repr((start, attribute, value)))
    path = tmp_path / "bad.xml"
    path.write_text(text)
    try:
        plant = GimbalPlant(path)
    except SpecError as err:
        assert str(path) in str(err) or path.name in str(err), str(err)
        return
    plant.reset(1)


CELLS = st.sampled_from(["0", "0.1", "-3", "1e3", "nan", "inf", "", "abc", "1,2", "\u00e9"])


@settings(PROPERTY, max_examples=150)
@given(
    header=st.lists(
        st.sampled_from(["time", "pitch_deg", "roll", "z", "heave", "time", "pitch"]),
        min_size=0,
        max_size=4,
    ),
    rows=st.lists(st.lists(CELLS, min_size=0, max_size=5), min_size=0, max_size=5),
    binary=st.booleans(),
)
def test_malformed_replay_csv_fails_naming_the_file(tmp_path, header, rows, binary):
    text = "\n".join([",".join(header), *(",".join(r) for r in rows)])
    TRIED["CSV"].add(repr((header, rows, binary)))
    path = tmp_path / "replay.csv"
    path.write_bytes(b"\xff\xfe" + text.encode() if binary else text.encode())
    try:
        spec = CsvReplaySpec(path=path)
    except SpecError as err:
        assert str(path) in str(err), str(err)
        return
    assert np.isfinite(spec.values).all() and np.all(np.diff(spec.time) > 0)


def _loop() -> ClosedLoop:
    plant = GimbalPlant()
    carrier = [{"type": "sine", "channel": "pitch", "amplitude_deg": 2.0, "frequency_hz": 1.0}]
    return ClosedLoop(
        plant,
        SensorSuite(load_preset("mpu6050"), 1.0 / plant.timestep),
        PassThrough(),
        make_controller("pi"),
        make_profile(carrier, CARRIER_CHANNELS),
    )


def _record(loop: ClosedLoop, ticks: int) -> np.ndarray:
    return np.array(
        [
            np.concatenate(
                [f.ravel() for f in (t.truth.imu_rate, t.measurement.gyro, t.torque_command)]
            )
            for t in (loop.step() for _ in range(ticks))
        ]
    )


RESET_ARGUMENTS = st.sampled_from(
    [
        {"batch": -1},
        {"batch": 0},
        {"batch": 1.5},
        {"batch": "2"},
        {"batch": True},
        {"batch": 2, "indices": [0]},
        {"batch": 1, "indices": [1]},
        {"batch": 1, "indices": [0, 0]},
        {"batch": 1, "indices": [0.0]},
        {"batch": 1, "indices": [True]},
        {"batch": 1, "joint_angle": "abc"},
        {"batch": 1, "joint_angle": [[0.0]]},
        {"batch": 1, "joint_angle": [[0.0, math.nan]]},
        {"batch": 1, "joint_rate": [[math.inf, 0.0]]},
        {"batch": 1, "rng": 3},
        {"batch": 1, "rng": None},
    ]
)


@pytest.fixture(scope="module")
def twins():
    return _loop(), _loop()


@settings(PROPERTY, max_examples=40)
@given(arguments=RESET_ARGUMENTS)
def test_refused_reset_changes_nothing(twins, arguments):
    """A refused reset leaves the loop bit for bit as an untouched twin: 50 ticks agree."""
    refused, twin = twins
    for loop in twins:
        loop.reset(1, np.random.default_rng(7))
        _record(loop, 3)
    TRIED["API"].add(repr(arguments))
    call = {"rng": np.random.default_rng(1), **arguments}
    with pytest.raises(SpecError):
        refused.reset(call.pop("batch"), call.pop("rng"), **call)
    np.testing.assert_array_equal(_record(refused, 50), _record(twin, 50))


def test_refused_start_angle_changes_nothing(twins):
    refused, twin = twins
    for loop in twins:
        loop.reset(1, np.random.default_rng(7))
        _record(loop, 3)
    with pytest.raises(SpecError, match="joint range"):
        refused.reset(2, np.random.default_rng(1), joint_angle=np.full((2, 2), 1e6))
    np.testing.assert_array_equal(_record(refused, 50), _record(twin, 50))


def test_start_angles_beyond_the_model_stops_are_refused():
    plant = GimbalPlant()
    with pytest.raises(SpecError, match=r"joint_angle = 1.3 rad on elevation .*joint range"):
        plant.reset(1, joint_angle=np.array([[0.0, 1.3]]))
    with pytest.raises(SpecError, match=r"joint_angle = 1000000\.0"):
        plant.reset(1, joint_angle=np.array([[0.0, 1e6]]))


def test_step_with_text_torque_is_a_spec_error(twins):
    refused, _ = twins
    refused.reset(1, np.random.default_rng(7))
    with pytest.raises(SpecError, match="torque"):
        refused.step("abc")


def test_a_stage_missing_its_protocol_fails_at_construction():
    plant = GimbalPlant()
    with pytest.raises(SpecError, match="filter"):
        ClosedLoop(
            plant,
            SensorSuite(load_preset("ideal"), 1.0 / plant.timestep),
            None,
            make_controller("pi"),
            make_profile([], CARRIER_CHANNELS),
        )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('duration = "0.2"\n', "duration = '0.2' is not a number"),
        ("duration = true\n", "duration = True is not a number"),
        ("duration = 1e12\n", r"duration = 1000000000000.0 is outside the allowed range"),
        ("duration = 1e-4\n", "shorter than one control tick"),
        ("[filter]\ntype = 'lowpass'\ncutoff_hz = '20'\n", "cutoff_hz = '20' is not a number"),
        ("sensors = 5\n", r"\[sensors\] = 5"),
        ("plant = 3\n", "plant = 3 is not a table"),
        ("[plant]\nparameters = 3\n", "parameters = 3 is not a table"),
        ("[plant]\nphysics_rate = 1e9\n", "physics_rate = 1000000000.0 is outside"),
        (
            "[[carrier]]\ntype = 'random_vibration'\nchannel = 'pitch'\nfrequency_hz = [1, 10]\n"
            "psd_deg2_per_s2_per_hz = [1, 1]\ntones = 1000000000000\n",
            r"tones = 1000000000000 is outside the allowed range \[1, 10000\]$",
        ),
        (
            "[[carrier]]\ntype = 'sine'\nchannel = 'pitch'\namplitude_deg = 1\nfrequency_hz = 0\n",
            "frequency_hz = 0.0 is not positive",
        ),
        (
            "[[command]]\ntype = 'sine'\nchannel = 'elevation'\namplitude_deg_per_s = 1e12\n"
            "frequency_hz = 1\n",
            r"amplitude_deg_per_s = 1000000000000.0",
        ),
        (
            "[[carrier]]\ntype = 'sine'\nchannel = 'pitch'\namplitude_deg = 10\n"
            "frequency_hz = 100\n",
            "peak carrier rate of 6283 °/s",
        ),
    ],
)
def test_findings_of_the_issue_are_refused_once_naming_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SpecError, match=message) as caught:
        load_scenario(path)
    assert str(caught.value).count(str(path)) == 1  # the file named once, not once per table


def test_a_missing_model_lists_only_models(tmp_path):
    with pytest.raises(SpecError) as caught:
        model_path("README.md")
    assert "README.md" not in str(caught.value).split("available")[1]
    with pytest.raises(SpecError, match="no such file"):
        load_model(tmp_path / "missing.xml")


def test_a_non_finite_model_value_names_the_model_and_element(tmp_path):
    text = MODEL_TEXT
    path = tmp_path / "nan_timestep.xml"
    path.write_text(re.sub(r'timestep="[^"]*"', 'timestep="nan"', text, count=1))
    with pytest.raises(SpecError, match=r"nan_timestep.xml: <option timestep> = nan"):
        GimbalPlant(path)
    GimbalPlant(path, physics_rate=1000.0)  # the scenario's rate replaces the broken one


def test_a_huge_torque_is_blamed_on_the_torque_not_the_carrier():
    loop = _loop()
    loop.reset(1, np.random.default_rng(0))
    with pytest.raises(SpecError, match="motor_command") as caught:
        loop.plant.step(np.array([[1e12, 0.0]]), loop.carrier.evaluate(loop.plant.time))
    assert "carrier" not in str(caught.value)


def test_a_datasheet_sensor_value_is_reported_under_the_key_typed(tmp_path):
    path = tmp_path / "arw.toml"
    path.write_text("[sensors.gyro]\narw_deg_per_sqrt_h = -0.2\n")
    with pytest.raises(SpecError, match=r"arw_deg_per_sqrt_h = -0\.2"):
        load_scenario(path)


def test_the_memory_estimate_is_what_a_record_takes():
    record = _loop().run(0.003, 2, np.random.default_rng(0))
    taken = sum(a.nbytes for a in record.arrays.values())
    assert taken == 3 * 2 * RECORD_BYTES_PER_TICK
    with pytest.raises(SpecError, match=r"duration = 3600.0 s with batch = 1000 .* GiB"):
        run_ticks(3600.0, 1e-3, 1000)
    with pytest.raises(SpecError, match="shorter than one control tick"):
        run_ticks(1e-5, 1e-3, 1)


def test_zz_report_how_many_malformed_inputs_each_surface_tried(capsys):
    counts = {surface: len(inputs) for surface, inputs in sorted(TRIED.items())}
    with capsys.disabled():
        print(f"\nmalformed inputs tried per surface: {counts}")
    assert all(n > 0 for n in counts.values())
