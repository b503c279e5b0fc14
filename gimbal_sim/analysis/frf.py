"""Measured frequency responses of the closed loop, and its stability margins.

An excitation d is injected at one point of the running loop, and the
response of an output y to the signal x at the injection point is estimated
from their Welch spectra. Every excitation is periodic, of period N ticks
(T the control period), and only whole periods after a settling time are
analysed, in segments of one period with a rectangular window: the loop's
response to a periodic input is periodic, so the spectra have no leakage and
need no taper.

Injection points (:data:`~gimbal_sim.analysis.frf_excitation.INJECTIONS`):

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
give the margins. Other outputs (:data:`~gimbal_sim.analysis.frf_excitation.OUTPUTS`):
``measured_rate`` (the gyro), ``estimated_rate`` (the filter's). What is injected,
and how, is :mod:`~gimbal_sim.analysis.frf_excitation`'s; what is written,
:mod:`~gimbal_sim.analysis.frf_output`'s.

Excitations (:data:`~gimbal_sim.analysis.frf_excitation.METHODS`), each of peak
``amplitude`` (N·m for torque, rad/s for a command, a carrier rate or gyro noise):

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
import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from gimbal_sim.analysis import linear
from gimbal_sim.analysis.frf_excitation import (
    Excitation,
    ExcitationCarrier,
    FrfSpec,
    InjectingController,
    InjectingSensors,
    design_excitation,
)
from gimbal_sim.control import RateController
from gimbal_sim.control.shaping import TorqueShaping
from gimbal_sim.loop import ClosedLoop
from gimbal_sim.plant.model import MOTORS
from gimbal_sim.scenario.loader import Scenario
from gimbal_sim.sensors import SensorSuite
from gimbal_sim.signals import AXES, CARRIER_CHANNELS, GYRO_COMPONENT
from gimbal_sim.validation import SpecError

SATURATION_SHARE = 0.5
"""An excitation may use at most this share of the motor's torque limit (the controller
needs the rest)."""

CARRIER_AXIS_CHANNEL = {"azimuth": "yaw", "elevation": "pitch"}
"""The carrier channel whose rotation each axis isolates (at zero gimbal angles)."""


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
    _check_saturation(loop, spec, excitation)
    inner = loop.controller
    started = time.perf_counter()
    x, y, own, saturated = _excite(loop, spec, excitation, rng)
    wall = time.perf_counter() - started
    if saturated:
        warnings.warn(
            f"the {spec.axis} motor reached its {_torque_limit(loop, spec.axis):g} N·m limit "
            "during the measurement; the FRF is not that of the linear loop (lower --amplitude)",
            RuntimeWarning,
            stacklevel=2,
        )
    frequency, response, coherence = _spectra(x, y, excitation, spec)
    loop_response = None
    if spec.injection in ("torque", "controller"):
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


def _excite(
    loop: ClosedLoop, spec: FrfSpec, excitation: Excitation, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Wrap ``loop``'s stages so that they inject ``excitation`` where ``spec`` says, run
    the settling and the analysed periods, and return over the analysed ticks x (the
    signal at the injection point), y (the output), the controller's own output −U_c
    (each (B, K)), and whether the motor reached its torque limit."""
    axis = AXES.index(spec.axis)
    injection = spec.injection
    controller = InjectingController(
        loop.controller, excitation if injection in ("torque", "controller") else None, axis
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
    return x, y, own, saturated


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
