"""The realistic plant's features against independent physics: stiction and the Stribeck
curve, the dcmotor's back-EMF, current loop and cogging, the mass properties, solver
independence, and one clear error per bad value."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from gimbal_sim.analysis.linear import AxisModel, gyro_row, isolation
from gimbal_sim.analysis.metrics import loop_metrics
from gimbal_sim.control import RateControllerSpec
from gimbal_sim.plant.drive import DriveSpec
from gimbal_sim.plant.gimbal_plant import GimbalParameters, GimbalPlant
from gimbal_sim.scenario.loader import load_scenario, scenario_from_mapping
from gimbal_sim.signals import AXES
from gimbal_sim.validation import SpecError

COULOMB = np.array([0.03, 0.02])  # N·m
BREAKAWAY = np.array([0.045, 0.03])  # N·m
STRIBECK = np.array([0.02, 0.03])  # rad/s
VISCOUS = np.array([0.005, 0.003])  # N·m·s/rad
STICTION = GimbalParameters(
    friction=tuple(COULOMB),
    breakaway_torque=tuple(BREAKAWAY),
    stribeck_velocity=tuple(STRIBECK),
    damping=tuple(VISCOUS),
    cable_stiffness=0.0,
    imbalance=(0.0, 0.0, 0.0),
)
STILL = tuple(np.zeros((1, 6)) for _ in range(3))
MOTOR = {
    "type": "dcmotor",
    "torque_constant": (0.20, 0.12),
    "resistance": (5.0, 4.0),
    "inductance": (2.0e-3, 1.2e-3),
    "bus_voltage": 24.0,
}


def weightless(plant: GimbalPlant) -> GimbalPlant:
    """Gravity off: friction (and the motor) are then the only torques on a still carrier."""
    plant.model.opt.gravity[:] = 0.0
    plant.reset(1)
    return plant


def stribeck_curve(axis: int, omega: float) -> float:
    """The sliding friction the parameters describe (Simscape's parameterization)."""
    drop = (BREAKAWAY[axis] - COULOMB[axis]) * np.exp(-((omega / STRIBECK[axis]) ** 2))
    return COULOMB[axis] + drop + VISCOUS[axis] * omega


@pytest.mark.parametrize("axis", [0, 1])
def test_torque_ramp_breaks_away_at_the_breakaway_torque_without_creep(axis):
    plant = weightless(GimbalPlant(parameters=STICTION))
    steps = 3000
    torque = np.linspace(0.0, 1.2 * BREAKAWAY[axis], steps)
    rate = np.empty(steps)
    for k, tau in enumerate(torque):
        command = np.zeros((1, 2))
        command[0, axis] = tau
        plant.step(command, STILL)
        rate[k] = plant.data[0].qvel[6 + axis]
    moving = np.flatnonzero(np.abs(rate) > 1e-6)
    assert moving.size, "the joint never broke away"
    print(f"axis {axis}: breakaway at {torque[moving[0]]:.5f} N·m, T_brk {BREAKAWAY[axis]}")
    assert torque[moving[0]] == pytest.approx(BREAKAWAY[axis], rel=0.02)
    # below breakaway, (more than the 2 % band) the joint stands: no creep
    assert np.abs(rate[torque < 0.98 * BREAKAWAY[axis]]).max() < 1e-6


@pytest.mark.parametrize("axis", [0, 1])
def test_steady_sliding_friction_follows_the_stribeck_curve(axis):
    """A stiff velocity loop holds five rates; its mean torque is then the friction."""
    plant = weightless(GimbalPlant(parameters=STICTION))
    inertia = plant.effective_inertia[axis]
    crossover = 2 * np.pi * 30.0
    kp, ki = inertia * crossover, inertia * crossover**2 / 4
    for omega in STRIBECK[axis] * np.array([0.5, 1.0, 2.0, 4.0, 20.0]):
        plant.reset(1)
        integral, torques = 0.0, []
        for _ in range(1500):
            error = omega - plant.data[0].qvel[6 + axis]
            integral += error * plant.timestep
            command = np.zeros((1, 2))
            command[0, axis] = kp * error + ki * integral
            plant.step(command, STILL)
            torques.append(command[0, axis])
        held = np.mean(torques[-500:])
        assert held == pytest.approx(stribeck_curve(axis, omega), rel=0.02), omega


def test_the_ideal_plant_has_no_stiction_switch_on():
    plant = GimbalPlant()
    assert (
        plant.model.opt.noslip_iterations
        == mujoco.MjModel.from_xml_path(str(plant.model_file)).opt.noslip_iterations
    )
    assert plant._stribeck is None
    assert np.array_equal(plant.friction, plant.model.dof_frictionloss[6:8])


@pytest.mark.parametrize("axis", [0, 1])
def test_voltage_drive_back_emf_drag_is_kt_ke_over_r(axis):
    """Loop open (a voltage-mode drive at 0 V): the free decay of a spinning axis has the
    rate K²/(R·J), J from the model's joint-space inertia."""
    drive = DriveSpec(**MOTOR, current_loop=False)
    frictionless = dataclasses.replace(
        STICTION, friction=0.0, damping=0.0, breakaway_torque=None, stribeck_velocity=None
    )
    plant = weightless(GimbalPlant(parameters=frictionless, drive=drive))
    rate = np.zeros((1, 2))
    rate[0, axis] = 1.0
    # elevation starts low (the decay swings it up); azimuth at the zero pose, where
    # effective_inertia is taken
    angle = np.array([[0.0, -1.0 if axis == 1 else 0.0]])
    plant.reset(1, joint_angle=angle, joint_rate=rate)
    speeds = []
    for _ in range(300):
        plant.step(np.zeros((1, 2)), STILL)
        speeds.append(plant.data[0].qvel[6 + axis])
    t0, t1 = 20, 299  # after the 0.4 ms electrical transient
    decay = np.log(speeds[t0] / speeds[t1]) / ((t1 - t0) * plant.timestep)
    expected = drive.back_emf_damping[axis] / plant.effective_inertia[axis]
    assert decay == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("axis", [0, 1])
def test_current_loop_bandwidth_is_its_design(axis):
    """A torque step: the delivered torque's first-order time constant is L/R, i.e. the
    −3 dB bandwidth R/(2πL), within 5 %."""
    drive = DriveSpec(**MOTOR)
    plant = weightless(GimbalPlant(parameters=STICTION, physics_rate=50_000.0, drive=drive))
    command = np.zeros((1, 2))
    command[0, axis] = 0.5
    torque = []
    for _ in range(100):
        plant.step(command, STILL)
        torque.append(plant.data[0].actuator_force[6 + axis])
    time = plant.timestep * np.arange(1, 101)
    remaining = 1.0 - np.array(torque) / 0.5
    fit = -np.polyfit(time[:40], np.log(remaining[:40]), 1)[0]
    design = 1.0 / (2 * np.pi * drive.electrical_time_constant[axis])
    assert fit / (2 * np.pi) == pytest.approx(design, rel=0.05)


def test_cogging_line_in_the_los_rate_at_the_linear_prediction():
    """Slewing at a constant rate, cogging A·sin(N·q) is a torque line at N·|q̇|/2π; its
    LOS-rate level is A·|s·T(s)/(a s² + b s + k)| with T the linear model's isolation."""
    amplitude, poles, slew = 0.008, 84, np.deg2rad(30.0)
    data = {
        "plant": {
            "parameters": {"friction": 0.0, "cable_stiffness": 0.0, "imbalance": [0.0] * 3},
            "drive": {**MOTOR, "cogging_torque": [amplitude, 0.0], "cogging_poles": [poles, 0]},
        },
        "sensors": "ideal",
        "filter": "passthrough",
        "controller": "pi",
        "command": [{"type": "constant", "channel": "azimuth", "offset": float(slew)}],
    }
    loop = scenario_from_mapping(data, "cogging").build()
    a = loop.run(2.0, 1, np.random.default_rng(0)).arrays
    t = a["time"][0]
    keep = t >= 0.5
    t = t[keep]
    error = a["true_rate"][0, keep, 2] - slew
    rate = np.polyfit(t, a["joint_angle"][0, keep, 0], 1)[0]
    line = poles * abs(rate) / (2 * np.pi)
    n = int(int((t[-1] - t[0]) * line) / line / (t[1] - t[0]))  # whole periods
    simulated = abs(2 * np.mean(error[:n] * np.exp(-2j * np.pi * line * t[:n])))

    spectrum = np.abs(np.fft.rfft(error * np.hanning(error.size)))
    frequency = np.fft.rfftfreq(error.size, t[1] - t[0])
    assert abs(frequency[1 + np.argmax(spectrum[1:])] - line) <= frequency[1]

    spec = RateControllerSpec()
    axis = AxisModel.of_plant(loop.plant, "azimuth")
    s = 2j * np.pi * line
    iso = isolation(axis, spec.kp[0], spec.ki[0], gyro_row(np.ones(1, complex)), np.array([line]))
    coupling = axis.rotor * s**2 + axis.damping * s + axis.stiffness
    predicted = amplitude * abs(s * iso[0] / coupling)
    print(f"cogging line {line:.2f} Hz: {simulated:.3e} rad/s, linear {predicted:.3e}")
    assert 20 * np.log10(simulated / predicted) == pytest.approx(0.0, abs=2.0)


def test_payload_inertia_tensor_and_outer_imbalance_reach_the_dynamics():
    tensor = np.array([[6.5e-4, 2e-5, -3e-5], [2e-5, 1.29e-3, 1.5e-5], [-3e-5, 1.5e-5, 1.29e-3]])
    offset = np.array([5e-4, 3e-4, 0.0])
    plant = GimbalPlant(
        parameters=GimbalParameters(
            payload_inertia=tuple(map(tuple, tensor)), outer_imbalance=offset
        )
    )
    m = plant.model
    payload = m.body("payload").id
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, m.body_iquat[payload])
    rotation = rotation.reshape(3, 3)
    assert rotation @ np.diag(m.body_inertia[payload]) @ rotation.T == pytest.approx(
        tensor, abs=1e-12
    )

    # gravity torque about the azimuth axis with the carrier rolled by φ: m·g·x·sin φ
    # from the outer frame's offset x (the payload and inner frame are balanced about it)
    def azimuth_gravity(p: GimbalPlant) -> float:
        d = mujoco.MjData(p.model)
        d.qpos[p.model.joint("carrier_roll").qposadr[0]] = 0.2
        mujoco.mj_forward(p.model, d)
        return float(d.qfrc_bias[p.model.joint("azimuth").dofadr[0]])

    plain = GimbalPlant()
    outer_mass = m.body_mass[m.body("outer_frame").id]
    moved = azimuth_gravity(plant) - azimuth_gravity(plain)
    assert abs(moved) == pytest.approx(outer_mass * 9.80665 * offset[0] * np.sin(0.2), rel=1e-6)


def test_sway_metrics_do_not_depend_on_the_friction_solver():
    """The realistic plant's Sway metrics move < 5 % with the friction constraint's
    solref/solimp and with the physics rate doubled at the same control rate."""
    scenario = load_scenario("field-sway").with_stages(sensors="ideal", filter="passthrough")

    def rms(edit=None, physics_rate=None) -> np.ndarray:
        s = (
            scenario
            if physics_rate is None
            else dataclasses.replace(scenario, physics_rate=physics_rate)
        )
        loop = s.build()
        if edit is not None:
            # the two axis joints' dofs (a structural mode's joints sit between them)
            edit(loop.plant.model, [loop.plant.model.joint(n).dofadr[0] for n in AXES])
        record = loop.run(1.5, 1, np.random.default_rng(3))
        return np.array(list(loop_metrics(record)["los_rate_rms_deg_per_s"].values()))

    def softer(m, dofs):
        m.dof_solref[dofs] = (0.005, 1.0)

    def other_impedance(m, dofs):
        m.dof_solimp[dofs] = (0.95, 0.999, 0.001, 0.5, 2.0)

    reference = rms()
    doubled = rms(physics_rate=2 * scenario.physics_rate)
    for changed in (rms(softer), rms(other_impedance), doubled):
        assert changed == pytest.approx(reference, rel=0.05)


BAD = [
    ({"parameters": {"friction": 0.03, "breakaway_torque": 0.02}}, "breakaway_torque"),
    (
        {"parameters": {"breakaway_torque": 0.05, "stribeck_velocity_deg_per_s": 0.0}},
        "stribeck_velocity",
    ),
    ({"parameters": {"breakaway_torque": 0.05}}, "stribeck_velocity"),
    ({"drive": {**MOTOR, "resistance": 0.0}}, "resistance"),
    ({"drive": {**MOTOR, "inductance_mh": -1.0, "inductance": None}}, "inductance"),
    ({"drive": {**MOTOR, "cogging_poles": 8.5}}, "cogging_poles"),
    (
        {"parameters": {"payload_inertia": [[1e-3, 0, 0], [0, -1e-3, 0], [0, 0, 1e-3]]}},
        "positive definite",
    ),
    (
        {"parameters": {"payload_inertia": [[1e-3, 0, 0], [0, 1e-3, 0], [0, 0, 3e-3]]}},
        "triangle inequality",
    ),
    ({"drive": "servo"}, "drive"),
    ({"parameters": {"motor_time_constant": 1e-3}, "drive": MOTOR}, "motor_time_constant"),
]


@pytest.mark.parametrize(("plant", "named"), BAD)
def test_each_bad_value_is_refused_with_its_name(plant, named):
    if "drive" in plant and isinstance(plant["drive"], dict):
        plant = {**plant, "drive": {k: v for k, v in plant["drive"].items() if v is not None}}
    with pytest.raises(SpecError, match=named):
        scenario_from_mapping({"plant": plant}, "bad").build_plant()


def rigid_field():
    """FieldSway without its structural mode, at one physics step per tick (its sensors
    decimate at five)."""
    field = load_scenario("field-sway")
    return dataclasses.replace(
        field,
        physics_rate=1000.0,
        parameters=dataclasses.replace(
            field.parameters, resonance_hz=None, resonance_damping=None
        ),
    )


def test_fused_path_runs_the_dcmotor_as_the_general_path():
    """The plant's own control kernel scales the torque command into the dcmotor's
    voltage (R/K), and its state is MuJoCo's: the fused run equals the general one to
    rounding."""
    runs = [
        dataclasses.replace(rigid_field(), fused=fused)
        .build()
        .run(0.2, 2, np.random.default_rng(1))
        .arrays["true_rate"]
        for fused in (False, True)
    ]
    assert np.abs(runs[0] - runs[1]).max() < 1e-12


def test_fused_path_runs_stiction_stribeck_and_mass_properties():
    """The compiled tick steps through the plant's own physics step, Stribeck torque
    included: the same run as the general path (to rounding)."""
    pytest.importorskip("numba")
    scenario = dataclasses.replace(rigid_field(), drive=DriveSpec())
    runs = [
        dataclasses.replace(scenario, fused=fused).build().run(0.2, 2, np.random.default_rng(1))
        for fused in (False, True)
    ]
    general, fused = (run.arrays["true_rate"] for run in runs)
    assert np.abs(general - fused).max() < 1e-12


def test_randomization_draws_the_outer_imbalance_and_scales_the_stribeck_drop():
    import gymnasium

    randomize = {"outer_imbalance_m": 1e-3, "friction": [0.5, 1.5]}
    env = gymnasium.make("gimbal_sim/FieldSway-v0", randomize=randomize).unwrapped
    plant = env.loop.plant
    env.reset(seed=0)
    outer = plant.model.body("outer_frame").id
    offset = plant.models[0].body_ipos[outer] - plant.model.body_ipos[outer]
    assert np.all(np.abs(offset) <= 1e-3) and np.any(offset != 0.0)
    dofs = [plant.model.joint(n).dofadr[0] for n in AXES]
    factor = plant.models[0].dof_frictionloss[dofs[0]] / plant.model.dof_frictionloss[dofs[0]]
    # the Stribeck torque of a sliding joint scales with the friction factor too
    sliding = np.array([[1.0, 1.0]])
    nominal = plant.model.dof_frictionloss[dofs] - plant.friction  # T_brk − T_C
    assert plant._stribeck.torque(sliding)[0] == pytest.approx(factor * nominal, rel=1e-6)
