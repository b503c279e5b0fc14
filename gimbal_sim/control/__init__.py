"""Controllers: the stage that turns a rate command and the filter's estimate into torque.

Any object with the :class:`gimbal_sim.stages.Controller` methods plugs into
the loop. The shipped ones, built by name or table with :func:`make_controller`
(see :mod:`gimbal_sim.control.factory` for the ``[controller]`` table):

=========================  ==========================================  ===========================
part                       class                                       module
=========================  ==========================================  ===========================
PI/PID rate loop           :class:`RateController`                     :mod:`~.rate`
disturbance observer       :class:`DisturbanceObserver` (``_dob``)     :mod:`~.dob`
friction feed-forward      :class:`FrictionFeedforward` (``_ff``)      :mod:`~.friction`
rate loop + both           :class:`CompensatedRateController`          :mod:`~.compensated`
pointing (angle) loop      :class:`PointingController`                 :mod:`~.pointing`
zero-rate calibration      :class:`ZeroRateCalibration`                :mod:`~.calibration`
torque shaping (biquads)   :class:`TorqueShaping`                      :mod:`~.shaping`
=========================  ==========================================  ===========================

Every shipped controller offers the tuning contract of :mod:`gimbal_sim.tunable`,
and its per-tick math is compiled row kernels that its ``step`` runs and that
the fast path composes through ``kernel_state()`` and
:func:`~gimbal_sim.control.base.controller_row` (see :mod:`gimbal_sim.control.base`).
"""

from gimbal_sim.control.base import ControllerBase, NonFiniteInputError, checked_input
from gimbal_sim.control.calibration import ZeroRateCalibration, ZeroRateCalibrationSpec
from gimbal_sim.control.compensated import CompensatedRateController
from gimbal_sim.control.dob import (
    DisturbanceObserver,
    DisturbanceObserverSpec,
    observer_coefficients,
)
from gimbal_sim.control.factory import (
    CONTROLLER_TYPES,
    ControllerChoice,
    ControllerSpec,
    controller_stage,
    controller_tables,
    make_controller,
)
from gimbal_sim.control.friction import FrictionFeedforward, FrictionFeedforwardSpec
from gimbal_sim.control.nominal import SHIPPED_AXES
from gimbal_sim.control.pointing import PointingController, PointingSpec
from gimbal_sim.control.rate import (
    ANTI_WINDUP,
    DERIVATIVE_ON,
    RateController,
    RateControllerSpec,
)
from gimbal_sim.control.shaping import (
    SECTION_TYPES,
    ShapingSection,
    TorqueShaping,
    shaping_response,
)

__all__ = [
    "ANTI_WINDUP",
    "CONTROLLER_TYPES",
    "DERIVATIVE_ON",
    "SECTION_TYPES",
    "SHIPPED_AXES",
    "CompensatedRateController",
    "ControllerBase",
    "ControllerChoice",
    "ControllerSpec",
    "DisturbanceObserver",
    "DisturbanceObserverSpec",
    "FrictionFeedforward",
    "FrictionFeedforwardSpec",
    "NonFiniteInputError",
    "PointingController",
    "PointingSpec",
    "RateController",
    "RateControllerSpec",
    "ShapingSection",
    "TorqueShaping",
    "ZeroRateCalibration",
    "ZeroRateCalibrationSpec",
    "checked_input",
    "controller_stage",
    "controller_tables",
    "make_controller",
    "observer_coefficients",
    "shaping_response",
]
