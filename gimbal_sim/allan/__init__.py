"""Allan analysis of static rate records: deviation, confidence, the fit, the plot.

======================================  ==============================================
:mod:`~gimbal_sim.allan.model`          the five-term model, :class:`AllanCoefficients`
:mod:`~gimbal_sim.allan.deviation`      overlapping Allan deviation, averaging factors,
                                        EDF and confidence intervals of the points
:mod:`~gimbal_sim.allan.fit`            the weighted NNLS five-term fit, slope
                                        readings, :func:`analyse`
:mod:`~gimbal_sim.allan.covariance`     the exact covariance of the Allan points
:mod:`~gimbal_sim.allan.intervals`      confidence intervals of the coefficients
:mod:`~gimbal_sim.allan.plot`           :func:`plot_allan`
======================================  ==============================================

Values are SI (a gyro in rad/s, an accelerometer in m/s²); datasheet units
appear only in :meth:`AllanCoefficients.datasheet` and the plot.
"""

from gimbal_sim.allan.covariance import (
    COVARIANCE_BLOCKS,
    FLICKER_TAIL,
    allan_covariance,
    covariance_components,
)
from gimbal_sim.allan.deviation import (
    ONE_SIGMA,
    TAU_SPACINGS,
    allan_deviation,
    averaging_factors,
    confidence_interval,
    equivalent_dof,
    mixed_dof,
)
from gimbal_sim.allan.fit import (
    AllanAnalysis,
    analyse,
    fit_allan,
    flicker_band,
    slope_readings,
)
from gimbal_sim.allan.intervals import (
    COEFFICIENT_CONFIDENCE,
    INTERVAL_KINDS,
    INTERVAL_POINTS,
    NOT_FITTED,
    TWO_SIDED,
    UPPER_LIMIT,
    AllanIntervals,
    coefficient_intervals,
    require_confidence,
)
from gimbal_sim.allan.model import (
    NOISE_ALPHA,
    SENSORS,
    TERM_SLOPES,
    AllanCoefficients,
    tau_range_mask,
    term_mask,
    term_shapes,
)
from gimbal_sim.allan.plot import PLOT_UNITS, UNIT_LABELS, plot_allan

__all__ = [
    "COEFFICIENT_CONFIDENCE",
    "COVARIANCE_BLOCKS",
    "FLICKER_TAIL",
    "INTERVAL_KINDS",
    "INTERVAL_POINTS",
    "NOISE_ALPHA",
    "NOT_FITTED",
    "ONE_SIGMA",
    "PLOT_UNITS",
    "SENSORS",
    "TAU_SPACINGS",
    "TERM_SLOPES",
    "TWO_SIDED",
    "UNIT_LABELS",
    "UPPER_LIMIT",
    "AllanAnalysis",
    "AllanCoefficients",
    "AllanIntervals",
    "allan_covariance",
    "allan_deviation",
    "analyse",
    "averaging_factors",
    "coefficient_intervals",
    "confidence_interval",
    "covariance_components",
    "equivalent_dof",
    "fit_allan",
    "flicker_band",
    "mixed_dof",
    "plot_allan",
    "require_confidence",
    "slope_readings",
    "tau_range_mask",
    "term_mask",
    "term_shapes",
]
