"""The filter stage: estimators of the axis rates (and more) from the sensor measurements.

Every filter follows :class:`gimbal_sim.stages.Filter`: ``reset(batch, dt,
indices=None)`` and ``step(measurement) -> Estimate`` once per tick;
:func:`run_filter` replays a whole record through any filter (see
:mod:`gimbal_sim.filters.base`). Build one by name, spec, class or dotted path
with :func:`make_filter`:

==================  =================================  ==============================
name                filter                             spec
==================  =================================  ==============================
``passthrough``     :class:`PassThrough`               :class:`PassThroughSpec`
``lowpass``         :class:`LowPassFilter`             :class:`LowPassSpec`
``flp``             :class:`ForwardLinearPredictor`    :class:`ForwardLinearPredictorSpec`
``kalman``          :class:`FusionKalmanFilter`        :class:`FusionKalmanSpec`
``complementary``   :class:`ComplementaryFilter`       :class:`ComplementarySpec`
==================  =================================  ==============================

:class:`FilterPyAdapter` wraps filterpy filter objects (built in Python, not by name).
"""

from gimbal_sim.filters.base import (
    ON_NONFINITE,
    Filter,
    FilterBase,
    NonFiniteMeasurementError,
    measurement_at,
    run_filter,
    stack_estimates,
    stack_measurements,
)
from gimbal_sim.filters.complementary import ComplementaryFilter, ComplementarySpec
from gimbal_sim.filters.factory import (
    FILTERS,
    FilterSpec,
    filter_name,
    filter_spec,
    filter_stage,
    make_filter,
)
from gimbal_sim.filters.filterpy_adapter import FilterPyAdapter, predict_update
from gimbal_sim.filters.kalman import (
    MEASUREMENTS,
    SHARED_SCHEDULES,
    STATES,
    FusionKalmanFilter,
    FusionKalmanSpec,
    FusionLayout,
    FusionModel,
    GainSchedule,
    NoiseLevels,
    ScheduleCache,
    fusion_model,
    noise_levels,
    riccati_step,
    steady_state_gain,
)
from gimbal_sim.filters.lowpass import LowPassFilter, LowPassSpec
from gimbal_sim.filters.passthrough import PassThrough, PassThroughSpec
from gimbal_sim.filters.prediction import ForwardLinearPredictor, ForwardLinearPredictorSpec

__all__ = [
    "FILTERS",
    "MEASUREMENTS",
    "ON_NONFINITE",
    "SHARED_SCHEDULES",
    "STATES",
    "ComplementaryFilter",
    "ComplementarySpec",
    "Filter",
    "FilterBase",
    "FilterPyAdapter",
    "FilterSpec",
    "ForwardLinearPredictor",
    "ForwardLinearPredictorSpec",
    "FusionKalmanFilter",
    "FusionKalmanSpec",
    "FusionLayout",
    "FusionModel",
    "GainSchedule",
    "LowPassFilter",
    "LowPassSpec",
    "NoiseLevels",
    "NonFiniteMeasurementError",
    "PassThrough",
    "PassThroughSpec",
    "ScheduleCache",
    "filter_name",
    "filter_spec",
    "filter_stage",
    "fusion_model",
    "make_filter",
    "measurement_at",
    "noise_levels",
    "predict_update",
    "riccati_step",
    "run_filter",
    "stack_estimates",
    "stack_measurements",
    "steady_state_gain",
]
