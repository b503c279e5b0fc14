"""Measured frequency responses of the closed loop, and its stability margins.

An excitation d is injected at one point of the running loop, and the
response of an output y to the signal x at the injection point is estimated
from their Welch spectra. Every excitation is periodic, of period N ticks
(T the control period), and only whole periods after a settling time are
analysed, in segments of one period with a rectangular window: the loop's
response to a periodic input is periodic, so the spectra have no leakage and
need no taper.

Injection points (:data:`INJECTIONS`):

==================  ==========================================  ===========================
injection           x (input), what d is added to               default output y → FRF
==================  ==========================================  ===========================
``torque``          U, the torque command the motor receives    ``rate`` → plant P = Ω/U
``controller``      U (d added at the controller's output)      ``controller`` → L = −U_c/U
``command``         R, the rate command                         ``rate`` → T = Ω/R
``carrier.CHANNEL`` the carrier's rate on CHANNEL               ``rate`` → isolation Ω/Ω_c
``noise``           N, an error added to the axis's gyro        ``rate`` → Ω/N
==================  ==========================================  ===========================

Ω is the payload's true inertial rate about the axis; the ``controller``
output is −U_c, U_c the wrapped controller's own output, so that
−U_c/U = L is the open loop broken at the plant input (the broken-loop
method: u = u_c + d). ``torque`` and ``controller`` are the same physical
injection (the motor follows the controller), read at two outputs; both
give the margins. Other outputs (:data:`OUTPUTS`): ``measured_rate`` (the
gyro), ``estimated_rate`` (the filter's).

Excitations (:data:`METHODS`), each of peak ``amplitude`` (N·m for torque,
rad/s for a command, a carrier rate or gyro noise):

* ``sine``: stepped sine, one frequency per gimbal of one batch, each a bin
  m/(N T) of the period (so lock-in over whole periods is exact: the
  Welch bin at the tone is the lock-in detector);
* ``multisine``: every bin in the band at equal amplitude, Schroeder phases
  φ_m = −π m (m − 1)/M (low crest factor), or random phases (one draw per
  realization, from the handed-in Generator);
* ``chirp``: a logarithmic sweep from f_min to f_max over each period;
* ``prbs``: a maximum-length binary sequence (``scipy.signal.max_len_seq``) of
  2ⁿ − 1 ticks, ±amplitude, randomly shifted per realization.

Estimators, from cross-spectra averaged over periods and realizations
(``scipy.signal.csd``/``welch``): H1 = S_xy/S_xx (unbiased by noise on y),
H2 = S_yy/S_yx (unbiased by noise on x), and the coherence
γ² = |S_xy|²/(S_xx S_yy). In a closed loop x itself carries the loop's
response to any noise, so with noisy sensors H1 and H2 bracket the true
response and a low coherence says where.

Amplitude matters: bearing friction, motor saturation and the
controller's anti-windup make the loop nonlinear, so an FRF measured on a
plant with friction holds for that amplitude only (stated in the output).

Margins (:func:`loop_margins`, python-control's ``stability_margins`` on the
response as ``control.frd``): gain margin, phase margin, the gain crossover,
the peak sensitivity max|1/(1 + L)| and the closed-loop bandwidth (the first
frequency where |L/(1 + L)| falls below −3 dB), from the measured L and from
the linear model (:func:`gimbal_sim.analysis.linear.open_loop`) side by side. The linear
model's filter row carries the shipped sensors' own low-pass and delay
(:meth:`~gimbal_sim.sensors.models.GyroModel.frequency_response`) when the loop
samples every physics step; it knows no friction, imbalance or saturation,
which is where a measured FRF departs from it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from gimbal_sim.analysis import linear
from gimbal_sim.control import RateController
from gimbal_sim.control.shaping import TorqueShaping
from gimbal_sim.loop import ClosedLoop
from gimbal_sim.outputs import atomic_output_dir, check_output_dir
from gimbal_sim.plant.model import MOTORS
from gimbal_sim.scenario.loader import Scenario
from gimbal_sim.sensors import SensorSuite
from gimbal_sim.signals import AXES, CARRIER_CHANNELS, GYRO_COMPONENT, Estimate, Measurement
from gimbal_sim.validation import (
    SpecError,
    require_choice,
    require_int,
    require_positive,
    require_range,
)

INJECTIONS = (
    "torque",
    "controller",
    "command",
    "noise",
    *(f"carrier.{c}" for c in CARRIER_CHANNELS),
)
OUTPUTS = ("rate", "measured_rate", "estimated_rate", "controller")
DEFAULT_OUTPUT = {"torque": "rate", "controller": "controller"}
"""The output of an injection when none is given (``rate`` for the others)."""

METHODS = {"sine": 0.1, "multisine": 0.1, "chirp": 0.3, "prbs": 0.3}
"""Each method's stated tolerance (dB, and ×10 in degrees) against the linear plant on an
ideal, friction-free loop over its band (what ``tests/analysis/test_frf.py`` checks)."""

ESTIMATORS = ("h1", "h2")
DEFAULT_AMPLITUDE = {"torque": 0.2, "controller": 0.2, "command": 0.05, "noise": 0.01}
"""Peak excitation by injection: N·m, or rad/s (a carrier channel: 0.05 rad/s or m/s).
The torque is a fifth of the shipped motors' limit and ten times their bearings' Coulomb
friction (0.03, 0.02 N·m), so the joints slide: at 0.02 N·m the shipped elevation bearing
sticks and the measured open loop loses its crossover."""

SATURATION_SHARE = 0.5
"""An excitation may use at most this share of the motor's torque limit (the controller
needs the rest)."""

CARRIER_AXIS_CHANNEL = {"azimuth": "yaw", "elevation": "pitch"}
"""The carrier channel whose rotation each axis isolates (at zero gimbal angles)."""

AMPLITUDE_NOTE = (
    "friction, saturation and anti-windup make the loop nonlinear: an FRF measured with "
    "friction holds for this excitation amplitude only"
)


@dataclass(frozen=True)
class FrfSpec:
    """What to measure and how.

    Attributes
    ----------
    axis : {"azimuth", "elevation"}
    injection : str
        One of :data:`INJECTIONS`.
    output : str or None
        One of :data:`OUTPUTS`; None takes the injection's default (module docstring).
    method : {"sine", "multisine", "chirp", "prbs"}
    min_frequency_hz, max_frequency_hz : float
        The band (Hz), 0 < f_min < f_max < Nyquist (checked against the loop's rate).
    resolution_hz : float or None
        Bin spacing 1/(N T) (Hz); f_min by default. PRBS rounds N up to 2ⁿ − 1.
    points : int
        Stepped-sine frequencies, log-spaced over the band (snapped to bins; duplicates
        merge), one gimbal each.
    amplitude : float or None
        Peak excitation (N·m or rad/s); :data:`DEFAULT_AMPLITUDE` by default.
    periods : int
        Whole periods analysed (≥ 2, so that the coherence means something).
    settle : float
        Seconds run before the analysed periods (rounded up to whole periods).
    realizations : int
        Gimbals of one batch with independent excitations (random multisine phases,
        shifted PRBS), averaged; the stepped sine uses one gimbal per frequency instead.
    phases : {"schroeder", "random"}
        Multisine phases.
    estimator : {"h1", "h2"}
    keep_carrier : bool
        Keep the scenario's carrier motion (a disturbance during the measurement); by
        default the carrier is still, so the FRF is the loop's alone. A carrier injection
        always replaces it.
    """

    axis: str = "elevation"
    injection: str = "controller"
    output: str | None = None
    method: str = "sine"
    min_frequency_hz: float = 1.0
    max_frequency_hz: float = 300.0
    resolution_hz: float | None = None
    points: int = 20
    amplitude: float | None = None
    periods: int = 3
    settle: float = 0.5
    realizations: int = 1
    phases: str = "schroeder"
    estimator: str = "h1"
    keep_carrier: bool = False

    def __post_init__(self) -> None:
        require_choice("axis", self.axis, AXES)
        require_choice("injection", self.injection, INJECTIONS)
        if self.output is not None:
            require_choice("output", self.output, OUTPUTS)
        require_choice("method", self.method, tuple(METHODS))
        require_choice("estimator", self.estimator, ESTIMATORS)
        require_choice("phases", self.phases, ("schroeder", "random"))
        require_positive("min_frequency_hz", self.min_frequency_hz)
        require_positive("max_frequency_hz", self.max_frequency_hz)
        if self.min_frequency_hz >= self.max_frequency_hz:
            raise SpecError(
                f"min_frequency_hz = {self.min_frequency_hz!r} ≥ max_frequency_hz = "
                f"{self.max_frequency_hz!r}; allowed: min < max"
            )
        if self.resolution_hz is not None:
            require_range(
                "resolution_hz", self.resolution_hz, 0.0, self.min_frequency_hz, low_open=True
            )
        if self.amplitude is not None:
            require_positive("amplitude", self.amplitude)
        require_int("points", self.points, 1, 1000)
        require_int("periods", self.periods, 2, 10_000)
        require_int("realizations", self.realizations, 1, 10_000)
        require_range("settle", self.settle, 0.0, 1e4)
        if self.injection.startswith("carrier.") and self.method not in ("sine", "multisine"):
            raise SpecError(
                f"method = {self.method!r} with injection = {self.injection!r}: a carrier "
                "excitation needs smooth position, rate and acceleration; allowed: 'sine', "
                "'multisine'"
            )
        if self.output == "controller" and self.injection not in ("torque", "controller"):
            raise SpecError(
                f"output = 'controller' with injection = {self.injection!r}: −U_c/U is the "
                "open loop of an injection at the plant input; allowed with 'torque', "
                "'controller'"
            )

    @property
    def response_output(self) -> str:
        """The output actually measured (the default filled in)."""
        return self.output or DEFAULT_OUTPUT.get(self.injection, "rate")

    @property
    def peak(self) -> float:
        """The excitation's peak (N·m or rad/s)."""
        return self.amplitude or DEFAULT_AMPLITUDE.get(self.injection, 0.05)


@dataclass(frozen=True)
class Excitation:
    """A periodic excitation of B gimbals.

    Sinusoidal ones (sine, multisine) keep their lines, ``frequency`` (B, M) Hz,
    ``amplitude`` (B, M) and ``phase`` (B, M) rad, so that a carrier profile can
    evaluate them (and their derivatives) at any time; every excitation keeps one
    period of tick samples, ``period`` (B, N).
    """

    period: np.ndarray
    dt: float
    bins: np.ndarray
    """The analysed bin of each gimbal (sine, (B,)) or the analysed bins (others, (F,))."""
    frequency: np.ndarray | None = None
    amplitude: np.ndarray | None = None
    phase: np.ndarray | None = None

    @property
    def length(self) -> int:
        return self.period.shape[1]

    def at(self, tick: int) -> np.ndarray:
        """d at tick ``tick`` for every gimbal, (B,)."""
        return self.period[:, tick % self.length]

    def derivatives(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """∫d, d, ḋ at ``time`` (B,) s: position, rate, acceleration of a carrier channel
        whose rate is d = Σ a cos(2πft + φ)."""
        w = 2 * np.pi * self.frequency
        arg = w * np.asarray(time)[:, None] + self.phase
        return (
            np.sum(self.amplitude / w * np.sin(arg), axis=1),
            np.sum(self.amplitude * np.cos(arg), axis=1),
            np.sum(-self.amplitude * w * np.sin(arg), axis=1),
        )


def design_excitation(spec: FrfSpec, dt: float, rng: np.random.Generator) -> Excitation:
    """The excitation of ``spec`` at control period ``dt`` (s), Nyquist checked."""
    nyquist = 0.5 / dt
    if spec.max_frequency_hz >= nyquist:
        raise SpecError(
            f"max_frequency_hz = {spec.max_frequency_hz!r} is at or above the loop's Nyquist "
            f"frequency {nyquist:g} Hz; allowed: (min_frequency_hz, {nyquist:g})"
        )
    resolution = spec.resolution_hz or spec.min_frequency_hz
    length = round(1.0 / (resolution * dt))
    if spec.method == "prbs":
        bits = max(2, math.ceil(math.log2(length + 1)))
        length = 2**bits - 1
    require_int("period ticks (1 / (resolution_hz · dt))", length, 4, 10**7)
    step = 1.0 / (length * dt)
    k = np.arange(length)
    low, high = (
        math.ceil(spec.min_frequency_hz / step - 1e-9),
        math.floor(spec.max_frequency_hz / step + 1e-9),
    )
    band = np.arange(max(low, 1), high + 1)
    if band.size == 0:
        raise SpecError(
            f"no bin of spacing {step:g} Hz lies in [{spec.min_frequency_hz}, "
            f"{spec.max_frequency_hz}] Hz; lower resolution_hz"
        )
    if spec.method == "sine":
        wanted = np.geomspace(spec.min_frequency_hz, spec.max_frequency_hz, spec.points)
        bins = np.unique(np.clip(np.round(wanted / step).astype(int), band[0], band[-1]))
        lines = bins[:, None].astype(float)
        amplitude = np.full(lines.shape, spec.peak)
        phase = np.zeros(lines.shape)
        return _sinusoids(bins, lines * step, amplitude, phase, k, dt, spec.peak)
    batch = spec.realizations
    if spec.method == "multisine":
        count = band.size
        if spec.phases == "schroeder":
            m = np.arange(1, count + 1)
            phase = np.broadcast_to(-np.pi * m * (m - 1) / count, (batch, count))
        else:
            phase = rng.uniform(-np.pi, np.pi, (batch, count))
        frequency = np.broadcast_to(band * step, (batch, count))
        return _sinusoids(band, frequency, np.ones((batch, count)), phase, k, dt, spec.peak)
    if spec.method == "chirp":
        t = k * dt
        span = length * dt / math.log(spec.max_frequency_hz / spec.min_frequency_hz)
        one = np.cos(2 * np.pi * spec.min_frequency_hz * span * np.expm1(t / span))
        period = np.broadcast_to(spec.peak * one, (batch, length)).copy()
        return Excitation(period, dt, band)
    sequence = 2.0 * signal.max_len_seq(bits)[0] - 1.0
    shifts = rng.integers(0, length, batch)
    period = spec.peak * np.stack([np.roll(sequence, s) for s in shifts])
    return Excitation(period, dt, band)


def _sinusoids(
    bins: np.ndarray,
    frequency: np.ndarray,
    amplitude: np.ndarray,
    phase: np.ndarray,
    k: np.ndarray,
    dt: float,
    peak: float,
) -> Excitation:
    """Σ a cos(2πf t_k + φ) over one period, scaled so its peak is ``peak``."""
    arg = 2 * np.pi * frequency[:, :, None] * (k * dt) + phase[:, :, None]
    period = np.einsum("bm,bmk->bk", amplitude, np.cos(arg))
    scale = peak / np.abs(period).max(axis=1, keepdims=True)
    return Excitation(period * scale, dt, bins, frequency, amplitude * scale, phase)


class InjectingController:
    """The loop's controller with the excitation added at its output: u = u_c + d.

    Keeps u_c (``own``) and u (``applied``) of the last step, (B, 2) N·m.
    """

    def __init__(self, inner: Any, excitation: Excitation | None, axis: int) -> None:
        self.inner, self.excitation, self.axis = inner, excitation, axis
        self.tick = 0

    def reset(self, batch: int, dt: float, indices: np.ndarray | None = None) -> None:
        self.inner.reset(batch, dt, indices)

    def step(self, command: np.ndarray, estimate: Estimate, measurement: Measurement):
        self.own = np.asarray(self.inner.step(command, estimate, measurement), dtype=float)
        self.applied = self.own.copy()
        if self.excitation is not None:
            self.applied[:, self.axis] += self.excitation.at(self.tick)
        return self.applied


class InjectingSensors:
    """The loop's sensors with the excitation added to one axis's gyro (rad/s)."""

    def __init__(self, inner: Any, excitation: Excitation, component: int) -> None:
        self.inner, self.excitation, self.component = inner, excitation, component
        self.tick = 0

    def reset(self, batch: int, rng: np.random.Generator, indices=None) -> None:
        self.inner.reset(batch, rng, indices)

    def step(self, truth: Any) -> Measurement:
        measured = self.inner.step(truth)
        gyro = measured.gyro.copy()
        gyro[:, self.component] += self.excitation.at(self.tick)
        return dataclasses.replace(measured, gyro=gyro)


class ExcitationCarrier:
    """A carrier profile whose ``channel`` turns (or moves) at the excitation's rate."""

    def __init__(self, excitation: Excitation, channel: int) -> None:
        self.excitation, self.channel = excitation, channel

    def reset(self, batch: int, rng: np.random.Generator, indices=None) -> None:
        """Deterministic: nothing to draw."""

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = [np.zeros((np.size(time), len(CARRIER_CHANNELS))) for _ in range(3)]
        for array, values in zip(out, self.excitation.derivatives(time), strict=True):
            array[:, self.channel] = values
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class FrequencyResponse:
    """A measured FRF beside the linear model's.

    ``response`` and ``linear`` are complex (F,) at ``frequency_hz``; ``linear`` is None
    where the model has no such path (a controller or filter it cannot write as a
    linear filter). ``margins`` maps each margin to ``{"measured", "linear"}``.
    """

    spec: FrfSpec
    frequency_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    linear: np.ndarray | None
    margins: dict[str, dict[str, float | None]]
    open_loop: np.ndarray | None
    """The measured L at ``frequency_hz`` (torque and controller injections), else None."""
    linear_open_loop: np.ndarray | None
    """The linear model's L at ``frequency_hz``, where it has one."""
    saturated: bool
    wall_time_s: float
    description: str = ""


def _linear_controller(
    controller: Any, axis: int, frequency: np.ndarray, dt: float
) -> tuple[float, float, np.ndarray | None] | None:
    """kp, ki of a PI rate controller (the linear model's) and the response of a torque
    shaping around it (None without one), at ``frequency``; None for anything else."""
    shaping = None
    if isinstance(controller, TorqueShaping):
        shaping = controller.response(frequency, dt)[axis]
        controller = controller.inner
    if type(controller) is not RateController or controller.spec.kd[axis] != 0:
        return None
    return controller.spec.kp[axis], controller.spec.ki[axis], shaping


def linear_responses(
    loop: ClosedLoop, controller: Any, spec: FrfSpec, frequency: np.ndarray
) -> dict[str, Any]:
    """The linear model's plant, L, T, isolation and noise response at ``frequency``, for
    the loop's plant and filter and ``controller`` (the one inside any injection)."""
    axis = AXES.index(spec.axis)
    gains = _linear_controller(controller, axis, frequency, loop.dt)
    model = linear.AxisModel.of_plant(loop.plant, spec.axis, dt=loop.dt)
    out: dict[str, Any] = {"plant": linear.plant_response(model, frequency)}
    try:
        row = linear.filter_row(loop.filter, axis, frequency, loop.dt)
    except TypeError:
        return out
    if gains is None:
        return out
    gyro, accelerometers = _sensor_responses(loop, frequency)
    row = row * np.array([accelerometers, gyro, accelerometers])
    kp, ki, shaping = gains
    out["open_loop"] = linear.open_loop(model, kp, ki, row, frequency, shaping=shaping)
    out["command"] = linear.command_response(model, kp, ki, row, frequency, shaping=shaping)
    # the injected gyro error enters after the gyro's own filter: take it out of ω/n's path
    noise = linear.noise_to_output(model, kp, ki, row, frequency, shaping=shaping)
    out["noise"] = noise / gyro
    out["carrier"] = linear.isolation(model, kp, ki, row, frequency, shaping=shaping)
    return out


def _sensor_responses(loop: ClosedLoop, frequency: np.ndarray) -> tuple[Any, Any]:
    """The gyro's and the accelerometers' own responses (their low-pass and delay, read at
    the control rate) for the shipped suite; 1 otherwise (an array of the frequencies'
    shape either way, so the filter row broadcasts)."""
    one = np.ones(frequency.shape)
    sensors = getattr(loop.sensors, "inner", loop.sensors)
    if not isinstance(sensors, SensorSuite):
        return one, one
    fs, read = 1.0 / loop.plant.timestep, 1.0 / loop.dt
    responses = [
        m.frequency_response(frequency, fs, read) for m in (sensors.gyro, sensors.accelerometers)
    ]
    return tuple(one if r is None else r for r in responses)


def _linear_for(spec: FrfSpec, responses: dict[str, Any]) -> np.ndarray | None:
    output, injection = spec.response_output, spec.injection
    if output == "controller":
        return responses.get("open_loop")
    if output != "rate":
        return None
    if injection == "torque" or injection == "controller":
        return responses["plant"]
    if injection.startswith("carrier."):
        if injection != f"carrier.{CARRIER_AXIS_CHANNEL[spec.axis]}":
            return None
        return responses.get("carrier")
    return responses.get(injection)


def _torque_limit(loop: ClosedLoop, axis: str) -> float:
    return float(loop.plant.model.actuator(MOTORS[AXES.index(axis)]).forcerange[1])


def _check_saturation(loop: ClosedLoop, spec: FrfSpec, excitation: Excitation) -> None:
    """Refuse an excitation whose torque (direct, or predicted by the linear model)
    exceeds :data:`SATURATION_SHARE` of the motor's limit, before any work."""
    limit = _torque_limit(loop, spec.axis)
    peak = float(np.abs(excitation.period).max())
    if spec.injection in ("torque", "controller"):
        torque, how = peak, ""
    elif spec.injection in ("command", "noise"):
        frequency = np.geomspace(spec.min_frequency_hz, spec.max_frequency_hz, 200)
        model = linear.AxisModel.of_plant(loop.plant, spec.axis, dt=loop.dt)
        loop.filter.reset(1, loop.dt)  # a filter's coefficients exist from its first reset
        responses = linear_responses(loop, loop.controller, spec, frequency)
        if "open_loop" not in responses:
            return
        axis = AXES.index(spec.axis)
        kp, ki, _ = _linear_controller(loop.controller, axis, frequency, loop.dt)
        gain = np.abs(model.controller(kp, ki, frequency) / (1.0 + responses["open_loop"]))
        torque, how = peak * float(gain.max()), " (linear model: peak · max|C/(1 + L)|)"
    else:
        return
    if torque > SATURATION_SHARE * limit:
        raise SpecError(
            f"amplitude = {spec.peak!r} drives {torque:.3g} N·m{how} on the {spec.axis} "
            f"motor, more than {SATURATION_SHARE:g} of its {limit:g} N·m limit; allowed: an "
            "amplitude that keeps the motor linear"
        )


def require_control() -> Any:
    """The python-control module, or a SpecError saying how to install it."""
    try:
        import control
    except ImportError:
        raise SpecError(
            "margins need python-control: pip install 'gimbal-sim[control]' "
            "(or pip install control)"
        ) from None
    return control


def loop_margins(frequency_hz: np.ndarray, open_loop: np.ndarray) -> dict[str, float | None]:
    """Gain margin (dB), phase margin (°), crossover (Hz), peak sensitivity (dB) and
    closed-loop bandwidth (Hz) of the open loop L at ``frequency_hz`` (python-control's
    ``stability_margins`` of ``control.frd``; None where the band holds no crossing)."""
    control = require_control()
    order = np.argsort(frequency_hz)
    f, loop = np.asarray(frequency_hz)[order], np.asarray(open_loop)[order]
    gm, pm, sm, _, wgc, _ = control.stability_margins(control.frd(loop, 2 * np.pi * f))

    def finite(value: float, transform=lambda v: v) -> float | None:
        return float(transform(value)) if np.isfinite(value) and value > 0 else None

    closed_db = 20 * np.log10(np.abs(loop / (1.0 + loop)))
    below = np.flatnonzero(closed_db < -3.0)
    bandwidth = None
    if below.size and below[0] > 0:
        i = below[0]
        x = np.log([f[i - 1], f[i]])
        bandwidth = float(np.exp(np.interp(-3.0, closed_db[[i, i - 1]], x[::-1])))
    return {
        "gain_margin_db": finite(gm, lambda v: 20 * np.log10(v)),
        "phase_margin_deg": float(pm) if np.isfinite(pm) else None,
        "crossover_hz": finite(wgc, lambda v: v / (2 * np.pi)),
        "peak_sensitivity_db": finite(sm, lambda v: -20 * np.log10(v)),
        "bandwidth_hz": bandwidth,
    }


MARGINS = (
    "gain_margin_db",
    "phase_margin_deg",
    "crossover_hz",
    "peak_sensitivity_db",
    "bandwidth_hz",
)


def _estimate(
    x: np.ndarray, y: np.ndarray, length: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S_xy, S_xx, S_yy per bin, (B, N//2 + 1), averaged over one-period segments of x, y
    (B, K)."""
    kw = {"fs": 1.0 / dt, "window": "boxcar", "nperseg": length, "noverlap": 0}
    kw |= {"detrend": False, "axis": -1}
    _, sxy = signal.csd(x, y, **kw)
    _, sxx = signal.welch(x, **kw)
    _, syy = signal.welch(y, **kw)
    return sxy, sxx, syy


def measure_frf(scenario: Scenario, spec: FrfSpec, rng: np.random.Generator) -> FrequencyResponse:
    """Run the loop of ``scenario`` with the excitation of ``spec`` and estimate its FRF.

    Every input is checked (injection, output, band against Nyquist, amplitude against
    the motor's limit, python-control present) before the simulation starts.
    """
    require_control()
    still = scenario if spec.keep_carrier else scenario.with_stages(carrier=[])
    loop = dataclasses.replace(still, fused=False).build()
    excitation = design_excitation(spec, loop.dt, rng)
    axis = AXES.index(spec.axis)
    _check_saturation(loop, spec, excitation)
    injection = spec.injection
    inner = loop.controller
    controller = InjectingController(
        inner, excitation if injection in ("torque", "controller") else None, axis
    )
    loop.controller = controller
    sensors = None
    if injection == "noise":
        sensors = loop.sensors = InjectingSensors(loop.sensors, excitation, GYRO_COMPONENT[axis])
    channel = None
    if injection.startswith("carrier."):
        channel = CARRIER_CHANNELS.index(injection.split(".", 1)[1])
        loop.carrier = ExcitationCarrier(excitation, channel)
    length = excitation.length
    settle = math.ceil(spec.settle / (length * loop.dt) - 1e-9) * length
    ticks = settle + spec.periods * length
    batch = excitation.period.shape[0]
    component = GYRO_COMPONENT[axis]
    x, y, own = (np.empty((batch, ticks - settle)) for _ in range(3))
    offset = np.zeros((batch, 2))
    read = {
        "rate": lambda t: t.truth.imu_rate[:, component],
        "measured_rate": lambda t: t.measurement.gyro[:, component],
        "estimated_rate": lambda t: t.estimate.rate[:, axis],
        "controller": lambda t: -controller.own[:, axis],
    }[spec.response_output]
    started = time.perf_counter()
    loop.reset(batch, rng)
    saturated = False
    limit = _torque_limit(loop, spec.axis)
    for k in range(ticks):
        controller.tick = k
        if sensors is not None:
            sensors.tick = k
        if injection == "command":
            offset[:, axis] = excitation.at(k)
        tick = loop.step(rate_offset=offset if injection == "command" else None)
        saturated |= bool(np.any(np.abs(controller.applied[:, axis]) >= limit))
        if k < settle:
            continue
        j = k - settle
        if injection in ("torque", "controller"):
            x[:, j] = controller.applied[:, axis]
        elif injection == "command":
            x[:, j] = tick.command[:, axis]
        elif channel is not None:
            x[:, j] = tick.truth.carrier_velocity[:, channel]
        else:
            x[:, j] = excitation.at(k)
        own[:, j] = -controller.own[:, axis]
        y[:, j] = read(tick)
    wall = time.perf_counter() - started
    if saturated:
        warnings.warn(
            f"the {spec.axis} motor reached its {limit:g} N·m limit during the measurement; "
            "the FRF is not that of the linear loop (lower --amplitude)",
            RuntimeWarning,
            stacklevel=2,
        )
    frequency, response, coherence = _spectra(x, y, excitation, spec)
    loop_response = None
    if injection in ("torque", "controller"):
        _, loop_response, _ = _spectra(x, own, excitation, spec)
    model = linear_responses(loop, inner, spec, frequency)
    dense = np.geomspace(min(0.1, spec.min_frequency_hz), 0.98 * 0.5 / loop.dt, 2000)
    dense_model = linear_responses(loop, inner, spec, dense).get("open_loop")
    measured = loop_margins(frequency, loop_response) if loop_response is not None else {}
    modelled = loop_margins(dense, dense_model) if dense_model is not None else {}
    margins = {m: {"measured": measured.get(m), "linear": modelled.get(m)} for m in MARGINS}
    return FrequencyResponse(
        spec=spec,
        frequency_hz=frequency,
        response=response,
        coherence=coherence,
        linear=_linear_for(spec, model),
        margins=margins,
        open_loop=loop_response,
        linear_open_loop=model.get("open_loop"),
        saturated=saturated,
        wall_time_s=wall,
        description=scenario.summary(),
    )


def _spectra(
    x: np.ndarray, y: np.ndarray, excitation: Excitation, spec: FrfSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies (F,), H (F,) and γ² (F,) at the excited bins."""
    sxy, sxx, syy = _estimate(x, y, excitation.length, excitation.dt)
    step = 1.0 / (excitation.length * excitation.dt)
    if spec.method == "sine":
        rows = np.arange(x.shape[0])
        sxy, sxx, syy = (s[rows, excitation.bins] for s in (sxy, sxx, syy))
    else:
        sxy, sxx, syy = (s.mean(axis=0)[excitation.bins] for s in (sxy, sxx, syy))
    response = sxy / sxx if spec.estimator == "h1" else syy / np.conj(sxy)
    coherence = np.abs(sxy) ** 2 / (sxx * syy)
    return excitation.bins * step, response, coherence


def _db(h: np.ndarray) -> list[float]:
    return (20 * np.log10(np.abs(h))).tolist()


def _deg(h: np.ndarray) -> list[float]:
    return np.rad2deg(np.angle(h)).tolist()


def frf_document(result: FrequencyResponse) -> dict[str, Any]:
    """The JSON document of ``frf.json``."""
    spec = result.spec
    doc: dict[str, Any] = {
        "scenario": result.description,
        "axis": spec.axis,
        "injection": spec.injection,
        "output": spec.response_output,
        "method": spec.method,
        "estimator": spec.estimator,
        "amplitude": spec.peak,
        "amplitude_unit": "N·m" if spec.injection in ("torque", "controller") else "rad/s",
        "note": AMPLITUDE_NOTE,
        "saturated": result.saturated,
        "wall_time_s": result.wall_time_s,
        "settings": dataclasses.asdict(spec),
        "frequency_hz": result.frequency_hz.tolist(),
        "magnitude_db": _db(result.response),
        "phase_deg": _deg(result.response),
        "coherence": result.coherence.tolist(),
        "linear": None
        if result.linear is None
        else {"magnitude_db": _db(result.linear), "phase_deg": _deg(result.linear)},
        "margins": result.margins,
    }
    return doc


def write_frf(result: FrequencyResponse, out: str | os.PathLike[str]) -> Path:
    """``frf.json``, ``bode.png`` and (when L was measured) ``nyquist.png`` in ``out``."""
    check_output_dir(out)
    with atomic_output_dir(out) as work:
        text = json.dumps(frf_document(result), indent=2, allow_nan=False)
        (work / "frf.json").write_text(text + "\n", encoding="utf-8")
        plot_bode(result, work / "bode.png")
        if result.open_loop is not None:
            plot_nyquist(result, work / "nyquist.png")
    return Path(out)


def _margin_text(margins: dict[str, dict[str, float | None]]) -> str:
    def show(v: float | None) -> str:
        return "—" if v is None else f"{v:.3g}"

    return "\n".join(
        f"{name}: {show(v['measured'])} measured, {show(v['linear'])} linear"
        for name, v in margins.items()
    )


def plot_bode(result: FrequencyResponse, path: Path) -> None:
    """Magnitude, phase and coherence of the measured FRF over the linear model's."""
    import matplotlib.pyplot as plt

    spec = result.spec
    fig, (mag, ph, coh) = plt.subplots(
        3, 1, figsize=(8, 8), sharex=True, height_ratios=[3, 3, 1.3], constrained_layout=True
    )
    f = result.frequency_hz
    style = "o" if spec.method == "sine" else "."
    for h, label, fmt in ((result.response, "measured", style), (result.linear, "linear", "-")):
        if h is None:
            continue
        mag.semilogx(f, 20 * np.log10(np.abs(h)), fmt, label=label, ms=4)
        ph.semilogx(f, np.rad2deg(np.unwrap(np.angle(h))), fmt, label=label, ms=4)
    coh.semilogx(f, result.coherence, style, ms=3)
    mag.set_ylabel("magnitude (dB)")
    ph.set_ylabel("phase (°)")
    coh.set_ylabel("coherence γ²")
    coh.set_ylim(0, 1.05)
    coh.set_xlabel("frequency (Hz)")
    for ax in (mag, ph, coh):
        ax.grid(True, which="both", alpha=0.3)
    mag.legend()
    if any(v["measured"] is not None or v["linear"] is not None for v in result.margins.values()):
        mag.text(
            0.01, 0.02, _margin_text(result.margins), transform=mag.transAxes, fontsize=7,
            va="bottom", family="monospace",
        )  # fmt: skip
    fig.suptitle(
        f"{result.description}\n{spec.axis}: {spec.injection} → {spec.response_output}, "
        f"{spec.method}, peak {spec.peak:g}",
        fontsize=9,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_nyquist(result: FrequencyResponse, path: Path) -> None:
    """The measured open loop L in the complex plane, the linear model's beside it."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6), constrained_layout=True)
    circle = np.exp(1j * np.linspace(0, 2 * np.pi, 200))
    ax.plot(circle.real, circle.imag, ":", color="0.6", lw=1, label="|L| = 1")
    ax.plot(result.open_loop.real, result.open_loop.imag, ".", ms=4, label="measured L")
    model = result.linear_open_loop
    if model is not None:
        ax.plot(model.real, model.imag, "-", lw=1, label="linear L")
    ax.plot([-1], [0], "r+", ms=12, label="−1")
    ax.set_xlim(-3, 1.5)
    ax.set_ylim(-3, 1.5)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.legend(fontsize=8)
    ax.set_title(f"{result.description}\n{result.spec.axis} open loop", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
