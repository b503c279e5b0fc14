"""Every number the paper reports (``paper.md``), each under a stable id.

Guo H., Hong H., "Research on Filtering Algorithm of MEMS Gyroscope Based on
Information Fusion", Sensors 2019, 19(16), 3552. A value is a number, or a
word for a claim that the paper states without one ("faster"). ``kind`` says
whether the paper gave the number as an input of its tests (noise injected, a
command, a filter's bandwidth) or reported it as a result; inputs are
compared with what our records really hold.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperNumber:
    """One number of the paper.

    Attributes
    ----------
    id : str
        Stable key, ``<part>.<case>.<quantity>``.
    section : str
        Where the paper gives it.
    quantity : str
        What it is, in words.
    value : float or str
        The paper's value (a word for a claim without a number).
    unit : str
        Its unit; "assumed" where the text lost it.
    kind : {"input", "result"}
    """

    id: str
    section: str
    quantity: str
    value: float | str
    unit: str
    kind: str = "result"


PAPER_NUMBERS: tuple[PaperNumber, ...] = (
    PaperNumber("setup.sample_rate", "§2.1", "gyro sample rate", 1000.0, "Hz", "input"),
    PaperNumber(
        "setup.lowpass_bandwidth", "§4.1.2", "low-pass bandwidth (2nd order)", 20.0, "Hz", "input"
    ),
    PaperNumber("allan.dominant_terms", "§2.1", "dominant Allan terms", "Q and N", "", "result"),
    PaperNumber(
        "sim.gyro_noise_variance",
        "§3.3",
        "injected gyro noise variance",
        1.0,
        "(deg/s)² (assumed)",
        "input",
    ),
    PaperNumber(
        "sim.gyro_noise_mean",
        "§3.3",
        "injected gyro noise mean (drift)",
        0.5,
        "deg/s (assumed)",
        "input",
    ),
    PaperNumber(
        "sim.accel_noise_variance",
        "§3.3",
        "injected angular-acceleration noise variance",
        5.0,
        "(deg/s²)² (assumed)",
        "input",
    ),
    PaperNumber(
        "sim.accel_noise_mean",
        "§3.3",
        "injected angular-acceleration noise mean",
        1.0,
        "deg/s² (assumed)",
        "input",
    ),
    PaperNumber(
        "sim.static.kalman_variance", "§3.3.1", "static noise variance, Kalman", 0.0056, "(deg/s)²"
    ),
    PaperNumber(
        "sim.static.flp_variance", "§3.3.1", "static noise variance, FLP", 0.0119, "(deg/s)²"
    ),
    PaperNumber(
        "sim.static.kalman_psd_reduction", "§3.3.1", "largest PSD reduction, Kalman", 25.0, "dB"
    ),
    PaperNumber(
        "sim.static.flp_psd_reduction", "§3.3.1", "largest PSD reduction, FLP", 15.0, "dB"
    ),
    PaperNumber(
        "sim.dynamic.command",
        "§3.3.2",
        "sine rate command amplitude (1 Hz)",
        2.0,
        "deg/s",
        "input",
    ),
    PaperNumber(
        "sim.dynamic.raw_variance", "§3.3.2", "dynamic noise variance, raw", 1.0, "(deg/s)²"
    ),
    PaperNumber(
        "sim.dynamic.kalman_variance", "§3.3.2", "dynamic noise variance, Kalman", 0.02, "(deg/s)²"
    ),
    PaperNumber(
        "sim.dynamic.flp_variance", "§3.3.2", "dynamic noise variance, FLP", 0.093, "(deg/s)²"
    ),
    PaperNumber(
        "sim.dynamic.kalman_converges_faster", "§3.3.2", "convergence, Kalman vs FLP", "faster", ""
    ),
    PaperNumber(
        "exp.static.raw_variance", "§4.1.1", "static gyro noise variance, raw", 0.323, "(deg/s)²"
    ),
    PaperNumber(
        "exp.static.kalman_variance", "§4.1.1", "static noise variance, Kalman", 0.061, "(deg/s)²"
    ),
    PaperNumber(
        "exp.static.flp_variance", "§4.1.1", "static noise variance, FLP", 0.127, "(deg/s)²"
    ),
    PaperNumber("exp.static.gyro_drift", "§4.1.1", "gyro constant drift", 0.45, "deg/s"),
    PaperNumber(
        "exp.static.drift_error", "§4.1.1", "Kalman drift estimate, mean error", 0.02, "deg/s"
    ),
    PaperNumber(
        "exp.static.accel_raw_variance",
        "§4.1.1",
        "angular-acceleration noise variance, raw",
        176.0,
        "(deg/s²)² (assumed)",
    ),
    PaperNumber(
        "exp.static.accel_kalman_variance",
        "§4.1.1",
        "angular-acceleration noise variance, Kalman",
        36.0,
        "(deg/s²)² (assumed)",
    ),
    PaperNumber(
        "exp.static.accel_drift_error",
        "§4.1.1",
        "accelerometer drift estimate, mean error",
        0.1,
        "deg/s² (assumed)",
    ),
    PaperNumber(
        "exp.static.kalman_psd_reduction", "§4.1.1", "largest PSD reduction, Kalman", 30.0, "dB"
    ),
    PaperNumber(
        "exp.static.flp_psd_reduction", "§4.1.1", "largest PSD reduction, FLP", 20.0, "dB"
    ),
    PaperNumber(
        "exp.dynamic.raw_variance", "§4.1.2", "dynamic noise variance, raw", 0.56, "(deg/s)²"
    ),
    PaperNumber(
        "exp.dynamic.kalman_variance", "§4.1.2", "dynamic noise variance, Kalman", 0.11, "(deg/s)²"
    ),
    PaperNumber(
        "exp.dynamic.flp_variance", "§4.1.2", "dynamic noise variance, FLP", 0.31, "(deg/s)²"
    ),
    PaperNumber(
        "exp.random.kalman_better", "§4.1.2", "random motion, Kalman vs FLP", "better", ""
    ),
    PaperNumber(
        "exp.response.lead", "§4.1.2", "Kalman and FLP lead over the 20 Hz low-pass", 0.01, "s"
    ),
    PaperNumber(
        "exp.loop.rate_difference",
        "§4.2",
        "same PI: rate with vs without filter",
        "little difference",
        "",
    ),
    PaperNumber(
        "exp.loop.accel_psd_reduction_250hz",
        "§4.2",
        "same PI: angular-acceleration PSD reduction at 250 Hz",
        2.5,
        "dB",
    ),
    PaperNumber(
        "exp.track.command",
        "§4.2",
        "square-wave rate command amplitude (1 Hz)",
        5.0,
        "deg/s",
        "input",
    ),
    PaperNumber(
        "exp.track.filtered_faster",
        "§4.2",
        "retuned gains: step response with vs without filter",
        "faster",
        "",
    ),
    PaperNumber(
        "exp.disturbance.unfiltered_variance",
        "§4.2",
        "disturbance angle-error variance, no filter",
        0.004,
        "deg² (assumed)",
    ),
    PaperNumber(
        "exp.disturbance.filtered_variance",
        "§4.2",
        "disturbance angle-error variance, Kalman",
        0.002,
        "deg² (assumed)",
    ),
)
"""The paper's numbers in the order of its text (§5 repeats §4's 30 dB, 0.02 and 0.1)."""

BY_ID = {n.id: n for n in PAPER_NUMBERS}
