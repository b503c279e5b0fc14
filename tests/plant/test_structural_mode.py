"""The structural mode (two-inertia axis) and the torque shaping, against independent references.

The mode's simulated response is measured with a lock-in (one gimbal per
frequency) and compared with the two-inertia formulas and with the exact ZOH
discretization of the analytic model; the shaping sections with
``scipy.signal``; the notch's effect with the linear loop's margins and with
the closed loop's behaviour.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from scipy import signal

from gimbal_sim.analysis import linear
from gimbal_sim.control import (
    ShapingSection,
    TorqueShaping,
    controller_stage,
    make_controller,
    shaping_response,
)
from gimbal_sim.control.shaping import analog_coefficients, prewarped_bilinear
from gimbal_sim.plant.gimbal_plant import GimbalParameters, GimbalPlant
from gimbal_sim.scenario.loader import Scenario, scenario_from_mapping
from gimbal_sim.signals import AXES, GYRO_COMPONENT, Estimate, Measurement
from gimbal_sim.validation import SpecError

PHYSICS_RATE = 3000.0
CONTROL_DT = 1e-3
# friction and imbalance off (nonlinear paths); a bearing damping that lets the
# rigid-body transient die within the settling time (J/b < 0.25 s); cable kept
OPEN_LOOP = dict(friction=0.0, damping=0.05, imbalance=(0.0, 0.0, 0.0))


def lock_in_frf(plant: GimbalPlant, axis: np.ndarray, frequency: np.ndarray) -> dict:
    """Torque → gyro rate and → encoder rate of gimbal i driven by a sine at frequency[i]
    on axis[i], from the delivered torque (the actuator force sensor): whole periods
    over 1 s after 0.3 s of settling (frequencies in whole Hz)."""
    batch = frequency.size
    h = plant.timestep
    settle, window = round(0.3 / h), round(1.0 / h)
    plant.reset(batch)
    rest = np.zeros((batch, 6))
    torque = np.zeros((batch, 2))
    rows = np.arange(batch)
    sums = {k: np.zeros(batch, complex) for k in ("torque", "gyro", "encoder")}
    for k in range(settle + window):
        t = k * h
        torque[rows, axis] = 1e-3 * np.sin(2 * np.pi * frequency * t)
        truth = plant.step(torque, (rest, rest, rest))
        if k >= settle:
            ref = np.exp(-2j * np.pi * frequency * t)
            sums["torque"] += truth.motor_torque[rows, axis] * ref
            sums["gyro"] += truth.imu_rate[rows, np.array(GYRO_COMPONENT)[axis]] * ref
            sums["encoder"] += truth.joint_rate[rows, axis] * ref
    return {k: sums[k] / sums["torque"] for k in ("gyro", "encoder")}


def test_mode_frequencies_and_response_match_the_two_inertia_model():
    resonance = 150.0
    plant = GimbalPlant(
        parameters=GimbalParameters(**OPEN_LOOP, resonance_hz=resonance, resonance_damping=0.02),
        physics_rate=PHYSICS_RATE,
    )
    models = [
        dataclasses.replace(
            linear.AxisModel.of_plant(plant, name, dt=plant.timestep), motor_time_constant=0.0
        )
        for name in AXES
    ]
    band = np.array([1.0, 3, 10, 30, 60, 100, 130, 145, 150, 155, 170, 200, 300, 400])
    grids, axes, freqs = [], [], []
    for index, model in enumerate(models):
        anti, res = model.resonance_hz()
        # the formulas: ω_r from the requested frequency, ω_a = ω_r·√(J_m/J)
        jm = model.inertia - model.load_inertia
        assert res == pytest.approx(resonance, rel=1e-9)
        assert anti == pytest.approx(resonance * np.sqrt(jm / model.inertia), rel=1e-9)
        near = [np.arange(round(0.96 * f), round(1.04 * f) + 1.0) for f in (anti, res)]
        grids.append((near[0], near[1]))
        for part in (band, *near):
            freqs.append(part)
            axes.append(np.full(part.size, index))
    frequency, axis = np.concatenate(freqs), np.concatenate(axes)
    frf = lock_in_frf(plant, axis, frequency)

    start = 0
    for index, model in enumerate(models):
        anti, res = model.resonance_hz()
        cut = np.cumsum([band.size, grids[index][0].size, grids[index][1].size])
        chunk = slice(start, start + cut[-1])
        gyro, encoder, f = frf["gyro"][chunk], frf["encoder"][chunk], frequency[chunk]
        start += cut[-1]
        anti_grid, res_grid = slice(cut[0], cut[1]), slice(cut[1], cut[2])
        # the collocated (encoder) response dips at ω_a; both peak at ω_r; the gyro's
        # (non-collocated) response has no anti-resonance, only the resonance
        measured_anti = f[anti_grid][np.argmin(np.abs(encoder[anti_grid]))]
        measured_res = f[res_grid][np.argmax(np.abs(gyro[res_grid]))]
        print(
            f"{AXES[index]}: anti-resonance {measured_anti} Hz (analytic {anti:.1f}), "
            f"resonance {measured_res} Hz (analytic {res:.1f})"
        )
        assert measured_anti == pytest.approx(anti, rel=0.02)
        assert measured_res == pytest.approx(res, rel=0.02)
        # the analytic model, discretized exactly for the held torque of a physics step
        predicted = model.sampled(f[: cut[0]])[1]
        ratio = gyro[: cut[0]] / predicted
        print(
            AXES[index],
            np.round(20 * np.log10(np.abs(ratio)), 2),
            np.round(np.degrees(np.angle(ratio)), 1),
        )
        assert np.abs(20 * np.log10(np.abs(ratio))).max() < 1.0
        assert np.abs(np.degrees(np.angle(ratio))).max() < 5.0


def test_rigid_limit_and_bad_modes():
    rigid = linear.AxisModel(inertia=3e-3, rotor=1e-4, damping=3e-3, stiffness=0.03)
    stiff = dataclasses.replace(rigid, load_inertia=1.3e-3, mode_stiffness=1e9, mode_damping=0.0)
    f = np.geomspace(1, 400, 20)
    np.testing.assert_allclose(stiff.torque_to_rate(f), rigid.torque_to_rate(f), rtol=1e-5)
    with pytest.raises(SpecError, match="physics_rate ≥ 3000 Hz"):
        GimbalPlant(parameters=GimbalParameters(resonance_hz=150, resonance_damping=0.02))
    with pytest.raises(SpecError, match="resonance_damping"):
        GimbalParameters(resonance_hz=150, resonance_damping=0.0)
    with pytest.raises(SpecError, match="needs resonance_damping"):
        GimbalParameters(resonance_hz=150)
    # an axis at 0 Hz has no mode: only the elevation joint is added
    plant = GimbalPlant(
        parameters=GimbalParameters(resonance_hz=(0, 150), resonance_damping=0.03),
        physics_rate=PHYSICS_RATE,
    )
    assert plant.model.njnt == GimbalPlant().model.njnt + 1
    assert not linear.AxisModel.of_plant(plant, "azimuth").compliant


SECTIONS = [
    {"type": "notch", "frequency_hz": [120.0, 150.0], "width_hz": 60.0, "depth_db": 25.0},
    {"type": "lowpass", "frequency_hz": 300.0, "damping": 0.5},
    {"type": "leadlag", "frequency_hz": 40.0, "phase_deg": -20.0},
]


def test_sections_match_scipy_prewarped_bilinear():
    fs = 1.0 / CONTROL_DT
    for entry in SECTIONS:
        section = ShapingSection(**entry)
        f0 = np.array(section.frequency_hz)
        keys = [k for k in ("width_hz", "depth_db", "damping", "phase_deg") if getattr(section, k)]
        values = [np.array(getattr(section, k)) for k in keys]
        width = values[0] if section.type == "notch" else None
        b, a = analog_coefficients(section.type, f0, width, values[-1])
        bz, az = prewarped_bilinear(b, a, f0, CONTROL_DT)
        for axis in range(2):
            # scipy's bilinear (s = 2fs(z−1)/(z+1)) on the prototype with ω₀ prewarped:
            # s → s·ω₀/ω₀', ω₀' = 2fs·tan(ω₀T/2)
            w0 = 2 * np.pi * f0[axis]
            scale = w0 / (2 * fs * np.tan(w0 / (2 * fs)))
            powers = scale ** np.array([2.0, 1.0, 0.0])
            order = 2 if a[axis, 0] else 1
            ref_b, ref_a = signal.bilinear(
                (b[axis] * powers)[2 - order :], (a[axis] * powers)[2 - order :], fs
            )
            # a first-order section: z⁻² coefficient 0
            ref_b, ref_a = np.pad(ref_b, (0, 3 - ref_b.size)), np.pad(ref_a, (0, 3 - ref_a.size))
            np.testing.assert_allclose(bz[axis], ref_b / ref_a[0], rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(az[axis], ref_a / ref_a[0], rtol=1e-9, atol=1e-12)
    # at f₀ the discrete sections are their prototypes: notch depth, lead/lag phase
    response = shaping_response(
        [ShapingSection(**SECTIONS[0])], np.array([120.0, 150.0]), CONTROL_DT
    )
    assert 20 * np.log10(abs(response[0, 0])) == pytest.approx(-25.0, abs=1e-9)
    assert 20 * np.log10(abs(response[1, 1])) == pytest.approx(-25.0, abs=1e-9)
    lag = shaping_response([ShapingSection(**SECTIONS[2])], np.array([40.0]), CONTROL_DT)
    assert np.degrees(np.angle(lag[0, 0])) == pytest.approx(-20.0, abs=1e-9)


class Replay:
    """A controller that outputs a given torque sequence (for the shaping's filter check)."""

    def __init__(self, torque: np.ndarray) -> None:
        self.torque, self.k = torque, 0

    def reset(self, batch, dt, indices=None):
        if indices is None:
            self.k = 0

    def step(self, command, estimate, measurement):
        self.k += 1
        return self.torque[:, self.k - 1]


def test_shaping_filters_as_scipy_sosfilt_with_partial_reset():
    rng = np.random.default_rng(3)
    torque = rng.normal(size=(3, 200, 2))
    sections = [ShapingSection(**s) for s in SECTIONS]
    shaping = TorqueShaping(Replay(torque), sections)
    shaping.reset(3, CONTROL_DT)
    dummy = Estimate(rate=np.zeros((3, 2)))
    measurement = Measurement(
        time=np.zeros(3),
        gyro=np.zeros((3, 3)),
        accel_pairs=np.zeros((3, 2, 2)),
        encoder=np.zeros((3, 2)),
    )
    out = np.array([shaping.step(np.zeros((3, 2)), dummy, measurement) for _ in range(200)])
    b, a = shaping.shaping_state.b, shaping.shaping_state.a
    for axis in range(2):
        sos = np.concatenate([b[0, axis], a[0, axis]], axis=-1)
        np.testing.assert_allclose(
            out[:, 0, axis], signal.sosfilt(sos, torque[0, :, axis]), atol=1e-12
        )
    shaping.reset(3, CONTROL_DT, indices=np.array([1]))
    sections = shaping.shaping_state.state
    assert not sections[1].any() and sections[0].any()


def test_shaping_validation_and_tuning():
    with pytest.raises(SpecError, match="Nyquist frequency 500 Hz"):
        make_controller(
            {"type": "pi", "shaping": [{"type": "notch", "frequency_hz": 600.0, "width_hz": 50.0}]}
        ).reset(1, CONTROL_DT)
    with pytest.raises(SpecError, match=r"width_hz = \[0.0, 0.0\] is not positive"):
        controller_stage(
            {"type": "pi", "shaping": [{"type": "notch", "frequency_hz": 150.0, "width_hz": 0.0}]}
        )
    with pytest.raises(SpecError, match="needs width_hz"):
        controller_stage({"type": "pi", "shaping": [{"type": "notch", "frequency_hz": 150.0}]})
    # a tuned notch frequency per gimbal acts as a controller built with it
    table = {"type": "pi", "shaping": [SECTIONS[0]]}
    tuned = make_controller(table)
    tuned.reset(2, CONTROL_DT)
    tuned.set_parameters({"shaping_0_frequency_hz_elevation": np.array([150.0, 180.0])})
    again = make_controller(tuned.tuned_table({"shaping_0_frequency_hz_elevation": 180.0}))
    again.reset(1, CONTROL_DT)
    np.testing.assert_allclose(tuned.shaping_state.b[1], again.shaping_state.b[0], rtol=1e-12)
    assert tuned.tuned_table({})["shaping"][0]["frequency_hz"] == [120.0, 150.0]


def margins(frequency: np.ndarray, loop: np.ndarray) -> tuple[float, float]:
    """Gain margin (dB) and phase margin (°) of a loop gain L on a dense grid: the least
    −20·log10|L| where L's phase crosses −180° and the least 180° + ∠L where |L| = 1."""
    phase = np.unwrap(np.angle(loop))
    wrapped = np.mod(phase + np.pi, 2 * np.pi)
    cross = np.flatnonzero(np.abs(np.diff(wrapped)) > np.pi)
    gain = min(-20 * np.log10(np.abs(loop[cross])))
    unity = np.flatnonzero(np.diff(np.sign(np.abs(loop) - 1.0)))
    phase_margin = min(np.degrees(np.mod(phase[unity] + np.pi, 2 * np.pi)))
    return gain, phase_margin


def oscillation(mode_hz: float, controller) -> tuple[np.ndarray, float]:
    """Elevation LOS-rate std (rad/s) over [0.1, 0.2) s and [0.8, 0.9) s (detrended), and
    the frequency of the largest spectral line after 0.5 s, of the closed loop with a mode."""
    scenario = Scenario(
        name="mode",
        duration=1.0,
        physics_rate=PHYSICS_RATE,
        parameters=GimbalParameters(
            friction=0.0, imbalance=(0.0, 0.0, 0.0), resonance_hz=mode_hz, resonance_damping=0.02
        ),
        controller=controller_stage(controller),
    ).with_stages(
        carrier=[{"type": "sine", "channel": "pitch", "amplitude_deg": 0.5, "frequency_hz": 1.0}]
    )
    loop = scenario.build(on_divergence="flag")
    arrays = loop.run(1.0, 1, np.random.default_rng(0)).arrays
    t, rate = arrays["time"][0], arrays["true_rate"][0, :, 1]
    spread = []
    for start in (0.1, 0.8):
        seg = (t >= start) & (t < start + 0.1)
        spread.append(np.std(rate[seg] - np.polyval(np.polyfit(t[seg], rate[seg], 2), t[seg])))
    late = rate[t >= 0.5] - rate[t >= 0.5].mean()
    line = np.fft.rfftfreq(late.size, CONTROL_DT)[np.argmax(np.abs(np.fft.rfft(late)))]
    return np.array(spread), float(line)


def test_notch_restores_the_margins_a_mode_takes():
    # today's 25 Hz PI, 1 kHz control on 3 kHz physics, a mode at ζ = 0.02 (the issue's).
    # With the loop's delay of one control period (gimbal_sim.loop, Timing) the issue's
    # 150 Hz mode leaves 5.9 dB of gain margin (not < 3 dB); 120 Hz is where the bare
    # loop goes unstable (GM −1.3 dB; the margins of other modes are in models/README.md)
    mode = 120.0
    notch = {"type": "notch", "frequency_hz": mode, "width_hz": 80.0, "depth_db": 20.0}
    plant = GimbalPlant(
        parameters=GimbalParameters(resonance_hz=mode, resonance_damping=0.02),
        physics_rate=PHYSICS_RATE,
    )
    pi = controller_stage("pi")
    f = np.geomspace(1.0, 499.9, 40000)
    row = linear.gyro_row(np.ones(f.size, complex))
    shaping = shaping_response([ShapingSection(**notch)], f, CONTROL_DT)
    for index, name in enumerate(AXES):
        model = linear.AxisModel.of_plant(plant, name, dt=CONTROL_DT)
        kp, ki = pi.kp[index], pi.ki[index]
        loop = linear.open_loop(model, kp, ki, row, f)
        bare = margins(f, loop)
        shaped = margins(f, linear.open_loop(model, kp, ki, row, f, shaping=shaping[index]))
        print(f"{name}: GM/PM without notch {bare}, with notch {shaped}")
        # unstable, not merely short of margin: |L| > 1 where ∠L crosses −180° near the mode
        assert bare[0] < 0.0
        assert shaped[0] >= 6.0 and shaped[1] >= 45.0
    spread, line = oscillation(mode, "pi")
    print("without notch: LOS-rate std", spread, "line", line)
    assert spread[1] > 20 * spread[0] and line == pytest.approx(mode, rel=0.1)
    spread, _ = oscillation(mode, {"type": "pi", "shaping": [notch]})
    print("with notch: LOS-rate std", spread)
    assert spread[1] < 1e-5


def test_fused_path_takes_shaping_and_the_mode():
    """The torque shaping has kernels of its own (control.shaping) and the structural
    mode is the plant's (tests/test_engines.py runs FieldSway's plant both ways)."""
    from gimbal_sim.fused import FusedTick

    base = Scenario(name="f", duration=0.1).with_stages(filter="kalman")
    shaped = base.with_stages(
        controller={"type": "pi", "shaping": [{"type": "lowpass", "frequency_hz": 200.0}]}
    )
    assert FusedTick.refusal(shaped.build()) is None
    moded = dataclasses.replace(
        base,
        control_rate=4000.0,
        physics_rate=4000.0,
        parameters=GimbalParameters(resonance_hz=150.0, resonance_damping=0.02),
    )
    assert FusedTick.refusal(moded.build()) is None


def test_scenario_tables_reach_the_plant_and_the_controller():
    text = """
    [plant]
    physics_rate = 3000.0
    [plant.parameters]
    resonance_hz = [0.0, 150.0]
    resonance_damping = 0.03
    [controller]
    type = "pi"
    [[controller.shaping]]
    type = "notch"
    frequency_hz = 150.0
    width_hz = 60.0
    """
    scenario = scenario_from_mapping(tomllib.loads(text), "mode")
    loop = scenario.build()
    assert isinstance(loop.controller, TorqueShaping)
    f = np.array([50.0, 150.0])
    np.testing.assert_allclose(
        linear.shaping_of(loop.controller, f, loop.dt),
        shaping_response(scenario.controller.shaping, f, loop.dt),
    )
    assert linear.shaping_of(make_controller("pi"), f, loop.dt) is None
    model = linear.AxisModel.of_plant(loop.plant, "elevation")
    assert model.resonance_hz()[1] == pytest.approx(150.0, rel=1e-9)
    assert np.isfinite(loop.run(0.01, 2, np.random.default_rng(1)).arrays["true_rate"]).all()
    slow = tomllib.loads(text.replace("3000.0", "1000.0"))
    with pytest.raises(SpecError, match="needs physics_rate ≥ 3000 Hz"):
        scenario_from_mapping(slow, "mode")
    above = tomllib.loads(text.replace("frequency_hz = 150.0", "frequency_hz = 600.0"))
    with pytest.raises(SpecError, match="not below the Nyquist frequency 500 Hz"):
        scenario_from_mapping(above, "mode")


class Stepper:
    """A controller that records the measurement times it sees and outputs ``level``
    (N·m, elevation) from tick ``start`` on."""

    def __init__(self, start: int, level: float) -> None:
        self.start, self.level, self.times = start, level, []

    def reset(self, batch, dt, indices=None):
        self.times = []

    def step(self, command, estimate, measurement):
        self.times.append(measurement.time[0])
        torque = np.zeros((1, 2))
        torque[0, 1] = self.level if len(self.times) > self.start else 0.0
        return torque


@pytest.mark.parametrize("substeps", [1, 4])
def test_torque_acts_one_control_period_after_its_sample(substeps):
    """The loop's timing (gimbal_sim.loop, Timing) against its definition: the torque
    computed from the sample at t_m acts over [t_m + T, t_m + 2T), whatever the physics
    steps per tick; an agent's torque (torque mode) switches in the same way."""
    controller = Stepper(start=3, level=0.01)
    scenario = Scenario(name="timing", duration=0.01, physics_rate=substeps * 1000.0)
    loop = scenario.with_stages(controller=controller, carrier=[]).build()
    applied = []
    plant_step = loop.plant.step

    def recording(command, reference):
        applied.append((loop.plant.time[0], command[0, 1]))
        return plant_step(command, reference)

    loop.plant.step = recording
    loop.reset(1, np.random.default_rng(0))
    for _ in range(6):
        loop.step()
    for _ in range(3):
        loop.step(torque=np.array([[0.0, -0.01]]))
    time, torque = np.array(applied).T
    h, period = loop.plant.timestep, loop.dt
    sample = controller.times[controller.start]
    on = np.flatnonzero(torque > 0)
    assert time[on[0]] == pytest.approx(sample + period, abs=1e-9 * period)
    # the agent's first torque goes with the tick after the controller's last sample
    agent = np.flatnonzero(torque < 0)
    assert time[agent[0]] == pytest.approx(controller.times[5] + period, abs=1e-9 * period)
    assert time[agent[0]] - time[on[0]] == pytest.approx(period * (5 - controller.start))
    assert torque[on[0] - 1] == 0.0 and on.size == (agent[0] - on[0])
    assert h * substeps == pytest.approx(period)


def test_isolation_with_a_mode_and_substeps_matches_the_linear_model():
    """The carrier → LOS isolation of a closed loop on a 200 Hz mode (4 physics steps per
    tick) against :func:`gimbal_sim.analysis.linear.isolation` with the two-inertia plant and the
    loop's sample offset, at 40 Hz (lock-in over the last 0.5 s)."""
    frequency = 40.0
    scenario = Scenario(
        name="isolation",
        duration=1.0,
        physics_rate=4000.0,
        parameters=GimbalParameters(
            friction=0.0, imbalance=(0.0, 0.0, 0.0), resonance_hz=200.0, resonance_damping=0.03
        ),
    ).with_stages(
        carrier=[
            {"type": "sine", "channel": "pitch", "amplitude_deg": 0.2, "frequency_hz": frequency}
        ]
    )
    loop = scenario.build()
    arrays = loop.run(1.0, 1, np.random.default_rng(0)).arrays
    keep = arrays["time"][0] >= 0.5
    reference = np.exp(-2j * np.pi * frequency * arrays["time"][0, keep])
    los = np.sum(arrays["true_rate"][0, keep, 1] * reference)
    base = np.sum(arrays["carrier_velocity"][0, keep, 4] * reference)
    model = linear.AxisModel.of_plant(loop.plant, "elevation", loop.dt)
    pi = controller_stage("pi")
    row = linear.gyro_row(np.ones(1, complex))
    predicted = linear.isolation(model, pi.kp[1], pi.ki[1], row, np.array([frequency]))[0]
    ratio = (los / base) / predicted
    print(
        f"isolation at {frequency} Hz: {20 * np.log10(abs(los / base)):.2f} dB simulated, "
        f"{20 * np.log10(abs(predicted)):.2f} dB linear"
    )
    assert abs(20 * np.log10(abs(ratio))) < 1.0
    assert abs(np.degrees(np.angle(ratio))) < 5.0
