"""The plant tells the truth: each check against rigid-body mechanics worked out here."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gimbal_sim.plant.gimbal_plant import GimbalParameters, GimbalPlant
from gimbal_sim.plant.kinematics import stabilizing_joint_rates
from gimbal_sim.signals import SensorGeometry, pair_angle_and_acceleration
from gimbal_sim.validation import SpecError

FRICTIONLESS = GimbalParameters(
    friction=0.0, damping=0.0, cable_stiffness=0.0, imbalance=(0.0, 0.0, 0.0)
)


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def elevation_inertia_from_bodies(plant: GimbalPlant) -> float:
    """I_yy about the elevation axis by the parallel-axis theorem, plus the rotor."""
    m = plant.model
    total = 0.0
    for name in ("inner_frame", "payload"):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        # both bodies sit on the axis with their principal axes along it (iquat = 1)
        np.testing.assert_allclose(m.body_iquat[b], [1, 0, 0, 0])
        x, _, z = m.body_ipos[b] + m.body_pos[b] * (name == "payload")
        total += m.body_inertia[b][1] + m.body_mass[b] * (x * x + z * z)
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "elevation")
    return total + m.dof_armature[m.jnt_dofadr[j]]


def fixed_base_plant() -> GimbalPlant:
    """A frictionless plant whose carrier is too heavy to recoil measurably.

    The motor's reaction otherwise turns the 40 kg·m² carrier by J/I ≈ 1e-4 of
    the payload's motion, more than these 1e-6 and 1e-9 checks allow.
    """
    plant = GimbalPlant(parameters=FRICTIONLESS)
    carrier = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, "carrier")
    plant.model.body_inertia[carrier] *= 1e9
    return plant


def still_carrier(batch: int):
    z = np.zeros((batch, 6))
    return z, z, z


def sine_reference(t, amplitude, frequency, phase=0.0):
    w = 2 * np.pi * frequency
    arg = w * t[:, None] + phase
    return (
        amplitude * np.sin(arg),
        amplitude * w * np.cos(arg),
        -amplitude * w * w * np.sin(arg),
    )


def test_torque_step_gives_torque_over_inertia():
    plant = fixed_base_plant()
    inertia = elevation_inertia_from_bodies(plant)
    plant.reset(1)
    command = np.array([[0.0, 0.3]])
    tau = plant.model.actuator_dynprm[7, 0]
    dt = plant.timestep
    for k in range(1, 6):
        truth = plant.step(command, still_carrier(1))
        # first-order lag integrated exactly, the new current acting within the step
        expected_torque = 0.3 * (1 - np.exp(-k * dt / tau))
        np.testing.assert_allclose(truth.motor_torque[0, 1], expected_torque, rtol=1e-9)
        np.testing.assert_allclose(
            truth.imu_angular_acceleration[0, 1], expected_torque / inertia, rtol=1e-6
        )


@pytest.mark.parametrize("angle_deg", [-60.0, -20.0, 0.0, 15.0, 45.0])
@pytest.mark.parametrize("torque", [0.0, -0.4, 0.8])
def test_accelerometer_pair_static_carrier(angle_deg, torque):
    plant = fixed_base_plant()
    inertia = elevation_inertia_from_bodies(plant)
    theta = np.deg2rad(angle_deg)
    plant.reset(1, joint_angle=np.array([[0.3, theta]]))
    truth = plant.step(np.array([[0.0, torque]]), still_carrier(1))
    delivered = truth.motor_torque[0, 1]
    plus, minus = truth.accel_specific_force[0, 1, :, 0]
    g = 9.80665
    d = 0.05
    assert (plus + minus) / 2 == pytest.approx(-g * np.sin(theta), abs=1e-9)
    assert (plus - minus) / (2 * d) == pytest.approx(delivered / inertia, abs=1e-9)
    angle, alpha = pair_angle_and_acceleration(
        truth.accel_specific_force[..., 0], SensorGeometry(np.array([d, d]), g)
    )
    assert angle[0, 1] == pytest.approx(theta, abs=1e-9)
    assert np.isnan(angle[0, 0])
    assert alpha[0, 1] == pytest.approx(delivered / inertia, abs=1e-9)


def test_accelerometer_pair_on_moving_carrier():
    """Carrier pitching, heaving and surging: the pair sum sees gravity plus the
    acceleration of the elevation axis point, the difference the inertial α."""
    plant = GimbalPlant(parameters=FRICTIONLESS)
    plant.reset(1, joint_angle=np.array([[0.0, 0.2]]))
    height = 0.12 + 0.1  # elevation axis above the carrier's rotation centre (m)
    g = np.array([0.0, 0.0, -9.80665])
    d = 0.05
    for k in range(400):
        t = plant.time
        pos, vel, acc = (np.zeros((1, 6)) for _ in range(3))
        for channel, amp, freq in ((0, 0.02, 1.3), (2, 0.01, 2.1), (4, 0.1, 1.7)):
            p, v, a = sine_reference(t, amp, freq)
            pos[:, channel], vel[:, channel], acc[:, channel] = p[:, 0], v[:, 0], a[:, 0]
        truth = plant.step(np.array([[0.0, 0.2 * np.sin(k / 30)]]), (pos, vel, acc))
        cq, cv, ca = (
            truth.carrier_position[0],
            truth.carrier_velocity[0],
            truth.carrier_acceleration[0],
        )
        pitch, rate, accel = cq[4], cv[4], ca[4]
        arm = rot_y(pitch) @ np.array([0.0, 0.0, height])
        omega = np.array([0.0, rate, 0.0])
        alpha_c = np.array([0.0, accel, 0.0])
        axis_acc = (
            np.array([ca[0], 0.0, ca[2]])
            + np.cross(alpha_c, arm)
            + np.cross(omega, np.cross(omega, arm))
        )
        los = rot_y(pitch + truth.joint_angle[0, 1]) @ np.array([1.0, 0.0, 0.0])
        plus, minus = truth.accel_specific_force[0, 1, :, 0]
        assert (plus + minus) / 2 == pytest.approx((axis_acc - g) @ los, abs=1e-9)
        alpha = accel + truth.joint_acceleration[0, 1]
        assert (plus - minus) / (2 * d) == pytest.approx(alpha, abs=1e-9)


def test_payload_rate_is_composition_of_carrier_and_joint_rates():
    rng = np.random.default_rng(7)
    plant = GimbalPlant()
    batch = 3
    plant.reset(batch, joint_angle=rng.uniform(-0.5, 0.5, (batch, 2)))
    amp = rng.uniform(0.01, 0.3, (batch, 6))
    freq = rng.uniform(0.3, 4.0, (batch, 6))
    phase = rng.uniform(0, 2 * np.pi, (batch, 6))
    for k in range(300):
        t = plant.time[:, None]
        w = 2 * np.pi * freq
        ref = (
            amp * np.sin(w * t + phase),
            amp * w * np.cos(w * t + phase),
            -amp * w * w * np.sin(w * t + phase),
        )
        torque = 0.3 * np.sin(np.array([[k / 20, k / 13]]) + np.arange(batch)[:, None])
        truth = plant.step(torque, ref)
        for b in range(batch):
            roll, pitch, yaw = truth.carrier_position[b, 3:]
            droll, dpitch, dyaw = truth.carrier_velocity[b, 3:]
            az, el = truth.joint_angle[b]
            daz, del_ = truth.joint_rate[b]
            r_yaw = rot_z(yaw)
            r_pitch = r_yaw @ rot_y(pitch)
            r_carrier = r_pitch @ rot_x(roll)
            r_outer = r_carrier @ rot_z(az)
            r_payload = r_outer @ rot_y(el)
            omega = (
                dyaw * np.array([0, 0, 1.0])
                + dpitch * r_yaw[:, 1]
                + droll * r_pitch[:, 0]
                + daz * r_carrier[:, 2]
                + del_ * r_outer[:, 1]
            )
            np.testing.assert_allclose(truth.imu_rate[b], r_payload.T @ omega, atol=1e-9)
            np.testing.assert_allclose(truth.payload_rotation[b], r_payload, atol=1e-9)


@pytest.mark.parametrize("frequency", [0.1, 1.0, 5.0, 20.0])
def test_carrier_follows_sine_profiles(frequency):
    plant = GimbalPlant()
    channels = np.arange(6)
    batch = 6
    amplitude = np.where(channels < 3, 0.02, np.deg2rad(3.0))  # 2 cm, 3°
    amp = np.zeros((batch, 6))
    amp[channels, channels] = amplitude
    _, vel0, _ = sine_reference(np.zeros(1), 1.0, frequency)
    plant.reset(batch, carrier_velocity=amp * vel0[0, 0])
    worst = np.zeros(batch)
    for _ in range(1000):
        t = plant.time
        p, v, a = sine_reference(t, 1.0, frequency)
        truth = plant.step(np.zeros((batch, 2)), (amp * p, amp * v, amp * a))
        error = np.abs(truth.carrier_position[channels, channels] - (amp * p)[channels, channels])
        worst = np.maximum(worst, error)
    assert np.all(worst < 0.01 * amplitude), worst / amplitude


def test_partial_reset_only_touches_chosen_gimbals():
    plant = GimbalPlant()
    plant.reset(3)
    for _ in range(20):
        plant.step(np.full((3, 2), 0.2), still_carrier(3))
    before = plant.step(np.zeros((3, 2)), still_carrier(3))
    plant.reset(3, indices=np.array([1]))
    after = plant.step(np.zeros((3, 2)), still_carrier(3))
    assert after.time[1] == 0.0 and after.joint_angle[1, 1] == 0.0
    assert after.time[0] > before.time[0] and after.joint_angle[0, 1] != 0.0


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"friction": -0.1}, "friction"),
        ({"damping": (0.0, np.nan)}, "damping"),
        ({"armature": -1e-4}, "armature"),
        ({"motor_time_constant": 0.0}, "motor_time_constant"),
        ({"torque_limit": -1.0}, "torque_limit"),
        ({"imbalance": (0.0, 0.0)}, "imbalance"),
    ],
)
def test_bad_parameters_are_refused(kwargs, key):
    with pytest.raises(SpecError, match=key):
        GimbalParameters(**kwargs)


def test_missing_and_malformed_models_are_refused(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        GimbalPlant(model=tmp_path / "absent.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint/></body></mujoco>")
    with pytest.raises(SpecError, match="does not compile"):
        GimbalPlant(model=bad)
    other = tmp_path / "other.xml"
    other.write_text("<mujoco><worldbody/></mujoco>")
    with pytest.raises(SpecError, match="no sensor named 'imu_gyro'"):
        GimbalPlant(model=other)


def test_non_finite_command_is_refused():
    plant = GimbalPlant()
    plant.reset(2)
    with pytest.raises(SpecError, match="motor_command"):
        plant.step(np.array([[0.0, 0.0], [np.nan, 0.0]]), still_carrier(2))


def test_absurd_carrier_reference_is_refused():
    plant = GimbalPlant()
    plant.reset(1)
    huge = np.zeros((1, 6))
    huge[0, 4] = 1e30
    with pytest.raises(SpecError, match="carrier reference"):
        plant.step(np.zeros((1, 2)), (np.zeros((1, 6)), np.zeros((1, 6)), huge))


def test_divergence_is_flagged_not_silent(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT in the cwd
    plant = GimbalPlant()
    plant.reset(2, joint_rate=np.array([[0.0, 0.0], [1e30, 1e30]]))
    truth = plant.step(np.zeros((2, 2)), still_carrier(2))
    assert plant.diverged.tolist() == [False, True]
    assert np.isfinite(truth.imu_rate[0]).all() and np.isnan(truth.imu_rate[1]).all()
    plant.step(np.zeros((2, 2)), still_carrier(2))
    assert plant.diverged.tolist() == [False, True]  # stays flagged until its reset
    plant.reset(2, indices=np.array([1]))
    assert plant.diverged.tolist() == [False, False]


def test_divergence_mid_run_is_flagged_by_mujocos_reset(tmp_path, monkeypatch):
    """MuJoCo answers a state gone bad after the first step by resetting that data (its
    clock restarts); the plant flags exactly that gimbal and keeps the others' time."""
    monkeypatch.chdir(tmp_path)
    plant = GimbalPlant()
    plant.reset(3)
    for _ in range(5):
        plant.step(np.zeros((3, 2)), still_carrier(3))
    plant.data[2].qvel[:] = 1e30
    truth = plant.step(np.zeros((3, 2)), still_carrier(3))
    assert plant.diverged.tolist() == [False, False, True]
    assert plant.data[2].warning[mujoco.mjtWarning.mjWARN_BADQVEL].number == 1
    assert np.isnan(truth.imu_rate[2]).all() and np.isfinite(truth.imu_rate[:2]).all()


def test_plant_time_is_mujocos_own_clock():
    """The plant's time (what the loop hands the carrier profile) is each data's d.time,
    bit for bit, after many steps and a partial reset."""
    plant = GimbalPlant()
    plant.reset(2)
    for k in range(1500):
        plant.step(np.zeros((2, 2)), still_carrier(2))
        if k == 700:
            plant.reset(2, indices=np.array([0]))
    assert plant.time.tolist() == [d.time for d in plant.data]
    assert plant.time[1] > plant.time[0] > 0


def test_stabilizing_joint_rates_cancel_the_carrier_rotation():
    rng = np.random.default_rng(3)
    position = np.concatenate([np.zeros((4, 3)), rng.uniform(-0.6, 0.6, (4, 3))], axis=1)
    velocity = rng.uniform(-1, 1, (4, 6))
    angle = rng.uniform(-0.8, 0.8, (4, 2))
    plant = GimbalPlant()
    plant.reset(
        4,
        carrier_position=position,
        carrier_velocity=velocity,
        joint_angle=angle,
        joint_rate=stabilizing_joint_rates(position, velocity, angle),
    )
    truth = plant.step(np.zeros((4, 2)), (position, velocity, np.zeros((4, 6))))
    # no inertial rate about the elevation (y) and cross-elevation (z) axes
    np.testing.assert_allclose(truth.imu_rate[:, 1:], 0.0, atol=1e-12)
    assert np.all(np.abs(truth.imu_rate[:, 0]) > 1e-3)  # the roll about the line of sight stays
