"""The facts several modules rely on, each defined once: the motors' actuator names, the
control bound (MuJoCo's mjMAXVAL) and the anti-windup modes' codes, against MuJoCo."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from gimbal_sim.control.rate import ANTI_WINDUP, ANTI_WINDUP_CODES, RateControllerSpec
from gimbal_sim.plant.gimbal_plant import GimbalPlant
from gimbal_sim.plant.kernels import MAX_CONTROL
from gimbal_sim.plant.model import MOTORS
from gimbal_sim.signals import AXES
from gimbal_sim.validation import SpecError


def test_each_motor_is_the_actuator_of_its_axis_joint():
    model = GimbalPlant().model
    for axis, name in zip(AXES, MOTORS, strict=True):
        actuator = model.actuator(name)
        assert actuator.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT
        assert model.joint(int(actuator.trnid[0])).name == axis


def test_the_control_bound_is_where_mujoco_ignores_a_control():
    """MuJoCo flags (mjWARN_BADCTRL) and ignores a control beyond the bound, not one at it
    (the plant refuses one at it too: a command must be below it)."""
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="j"/><geom size="0.1"/></body></worldbody>'
        '<actuator><motor joint="j"/></actuator></mujoco>'
    )
    for ctrl, flagged in ((MAX_CONTROL, False), (np.nextafter(MAX_CONTROL, np.inf), True)):
        data = mujoco.MjData(model)
        data.ctrl[0] = ctrl
        mujoco.mj_forward(model, data)
        assert (data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number > 0) is flagged, ctrl


def test_a_torque_at_the_bound_is_refused_naming_it():
    plant = GimbalPlant()
    plant.reset(1)
    with pytest.raises(SpecError, match=re.escape(f"bound {MAX_CONTROL:g}")):
        plant.step(np.array([[MAX_CONTROL, 0.0]]), np.zeros((1, 6)))


def test_every_anti_windup_mode_has_its_own_code_and_no_other_is_taken():
    assert sorted(ANTI_WINDUP_CODES) == sorted(ANTI_WINDUP)
    assert sorted(ANTI_WINDUP_CODES.values()) == list(range(len(ANTI_WINDUP)))
    with pytest.raises(SpecError, match="anti_windup"):
        RateControllerSpec(anti_windup="clamp")
