"""Allan analysis of static rate records: deviation, confidence, the fit, the plot.

======================================  ==============================================
:mod:`~gimbal_sim.allan.model`          the five-term model, :class:`AllanCoefficients`
:mod:`~gimbal_sim.allan.deviation`      overlapping Allan deviation, averaging factors,
                                        EDF and confidence intervals of the points
:mod:`~gimbal_sim.allan.fit`            the weighted NNLS five-term fit, slope
                                        readings, :func:`analyse`
:mod:`~gimbal_sim.allan.covariance`     the exact covariance of the Allan points
:mod:`~gimbal_sim.allan.intervals`      confidence intervals of the coefficients
:mod:`~gimbal_sim.allan.calibration`    :func:`calibrate`: a preset from a static log
:mod:`~gimbal_sim.allan.io`             :func:`read_log` (CSV, NPY, NPZ, units, rate),
                                        :func:`simulate_preset`
:mod:`~gimbal_sim.allan.report`         allan.json's content and the printed tables
:mod:`~gimbal_sim.allan.plot`           :func:`plot_allan`, :func:`plot_calibration`
======================================  ==============================================

Values are SI (a gyro in rad/s, an accelerometer in m/s²); datasheet units
appear only in :meth:`AllanCoefficients.datasheet`, the reports and the plot.

From a log to a preset, without the command line::

    log = read_log("log.npz", column="gyro_deg_per_s:2")  # unit and rate from the file
    calibration = calibrate(log.samples, log.rate, sensor=log.sensor)
    print(preset_table(calibration, log.source()))
    report = calibration_report(calibration, log.source())  # allan.json's content
"""

from gimbal_sim.allan.calibration import OUTLIER_ACTIONS, Calibration, calibrate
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
from gimbal_sim.allan.io import (
    AXES,
    LOG_UNITS,
    RATE_KEY,
    ArgumentNames,
    PresetRecord,
    RateLog,
    read_log,
    simulate_preset,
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
from gimbal_sim.allan.plot import PLOT_UNITS, UNIT_LABELS, plot_allan, plot_calibration
from gimbal_sim.allan.report import (
    allan_report,
    calibration_report,
    calibration_summary,
    coefficient_table,
    injected_inside,
    interval_text,
    json_safe,
    plot_title,
    preset_table,
    report_json,
)

__all__ = [
    "AXES",
    "COEFFICIENT_CONFIDENCE",
    "COVARIANCE_BLOCKS",
    "FLICKER_TAIL",
    "INTERVAL_KINDS",
    "INTERVAL_POINTS",
    "LOG_UNITS",
    "NOISE_ALPHA",
    "NOT_FITTED",
    "ONE_SIGMA",
    "OUTLIER_ACTIONS",
    "PLOT_UNITS",
    "RATE_KEY",
    "SENSORS",
    "TAU_SPACINGS",
    "TERM_SLOPES",
    "TWO_SIDED",
    "UNIT_LABELS",
    "UPPER_LIMIT",
    "AllanAnalysis",
    "AllanCoefficients",
    "AllanIntervals",
    "ArgumentNames",
    "Calibration",
    "PresetRecord",
    "RateLog",
    "allan_covariance",
    "allan_deviation",
    "allan_report",
    "analyse",
    "averaging_factors",
    "calibrate",
    "calibration_report",
    "calibration_summary",
    "coefficient_intervals",
    "coefficient_table",
    "confidence_interval",
    "covariance_components",
    "equivalent_dof",
    "fit_allan",
    "flicker_band",
    "injected_inside",
    "interval_text",
    "json_safe",
    "mixed_dof",
    "plot_allan",
    "plot_calibration",
    "plot_title",
    "preset_table",
    "read_log",
    "report_json",
    "require_confidence",
    "simulate_preset",
    "slope_readings",
    "tau_range_mask",
    "term_mask",
    "term_shapes",
]
