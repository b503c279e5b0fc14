"""The paper's information-fusion Kalman filter (Guo & Hong, Sensors 2019), batch-first.

One module per step from configuration to estimate:

===============  ===============================================  ==========================
module           job                                              main names
===============  ===============================================  ==========================
:mod:`.spec`     what each axis estimates and measures; overrides :class:`FusionKalmanSpec`
:mod:`.noise`    Allan terms of the sensor specs → Q and R        :func:`noise_levels`
:mod:`.model`    A, C, D, Q, R of both axes; rank checks          :func:`fusion_model`
:mod:`.schedule` gain sequence of an LTI model, shared by cache   :class:`GainSchedule`,
                                                                  :class:`ScheduleCache`
:mod:`.filter`   the filter; z from a Measurement, x → Estimate   :class:`FusionKalmanFilter`
===============  ===============================================  ==========================

Every public name is importable from here.
"""

from gimbal_sim.filters.kalman.filter import FusionKalmanFilter, FusionLayout
from gimbal_sim.filters.kalman.model import (
    FusionModel,
    axis_matrices,
    controllability_matrix,
    fusion_model,
    observability_matrix,
)
from gimbal_sim.filters.kalman.noise import (
    DEFAULT_BIAS_CORRELATION_TIME,
    NoiseLevels,
    noise_levels,
)
from gimbal_sim.filters.kalman.schedule import (
    SHARED_SCHEDULES,
    GainSchedule,
    ScheduleCache,
    riccati_step,
    steady_state_gain,
)
from gimbal_sim.filters.kalman.spec import (
    DEFAULT_ANGULAR_JERK_NOISE,
    MEASUREMENTS,
    STATES,
    FusionKalmanSpec,
    PerAxis,
)

__all__ = [
    "DEFAULT_ANGULAR_JERK_NOISE",
    "DEFAULT_BIAS_CORRELATION_TIME",
    "MEASUREMENTS",
    "SHARED_SCHEDULES",
    "STATES",
    "FusionKalmanFilter",
    "FusionKalmanSpec",
    "FusionLayout",
    "FusionModel",
    "GainSchedule",
    "NoiseLevels",
    "PerAxis",
    "ScheduleCache",
    "axis_matrices",
    "controllability_matrix",
    "fusion_model",
    "noise_levels",
    "observability_matrix",
    "riccati_step",
    "steady_state_gain",
]
