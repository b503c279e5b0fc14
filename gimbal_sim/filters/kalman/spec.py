"""Configuration of the information-fusion Kalman filter: what each axis estimates and measures.

Per axis the full state is x = [θ, ω, b_ω, α, b_α] (:data:`STATES`: angle
rad, rate rad/s, gyro drift rad/s, angular acceleration rad/s², drift of the
pair's angular acceleration rad/s²) and the full measurement z = [θ_acc,
ω_gyro, α_acc] (:data:`MEASUREMENTS`). A spec picks a subset of each per
axis and may override any noise level that
:func:`~gimbal_sim.filters.kalman.noise.noise_levels` would derive from the
sensor specs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gimbal_sim.filters.base import check_on_nonfinite
from gimbal_sim.signals import AXES
from gimbal_sim.validation import SpecError, per_axis, require_nonnegative, require_positive

STATES = ("angle", "rate", "gyro_drift", "angular_acceleration", "accel_drift")
"""Full per-axis state, in order; the names are those of the Estimate fields."""

MEASUREMENTS = ("angle", "rate", "angular_acceleration")
"""Full per-axis measurement: θ_acc, ω_gyro, α_acc."""

DEFAULT_ANGULAR_JERK_NOISE = 3.0
"""rad/s³/√Hz; see :class:`FusionKalmanSpec`."""

PerAxis = float | tuple[float, float] | None
"""A number for both axes, or (azimuth, elevation); None = derived from the sensor specs."""


def _noise_pair(key: str, value: Any, *, positive: bool) -> tuple[float, float] | None:
    """None (derived from the sensor specs), or the (azimuth, elevation) pair of a number or pair.

    Parsed by :func:`~gimbal_sim.validation.per_axis`; each entry > 0 (``positive``) or ≥ 0.
    """
    if value is None:
        return None
    if not positive:
        return per_axis(key, value, minimum=0.0)
    pair = per_axis(key, value)
    require_positive(key, value)
    return pair


def _names(key: str, value: Any, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if isinstance(value, str) or not all(isinstance(v, str) for v in value):
        raise SpecError(
            f"{key} = {value!r}; a list of names from {', '.join(allowed)} is required"
        )
    unknown = [v for v in value if v not in allowed]
    if unknown or len(set(value)) != len(value) or not value:
        raise SpecError(
            f"{key} = {list(value)!r}; give each of {', '.join(allowed)} at most once, "
            "at least one"
        )
    return tuple(v for v in allowed if v in value)


@dataclass(frozen=True)
class FusionKalmanSpec:
    """Configuration of :class:`~gimbal_sim.filters.kalman.FusionKalmanFilter`.

    SI units; None = derived from the sensor specs. Noise values given as "a
    number or [azimuth, elevation]" apply to both axes or to each.

    Attributes
    ----------
    azimuth_states, elevation_states : list of str
        The states each axis estimates, from :data:`STATES`. Defaults: azimuth
        rate, angular_acceleration, accel_drift; elevation all five.
    azimuth_measurements, elevation_measurements : list of str
        The measurement rows each axis uses, from :data:`MEASUREMENTS`.
        Defaults: azimuth rate, angular_acceleration (no gravity angle there;
        "angle" is refused on azimuth); elevation all three.
    gyro_noise : number or pair, optional
        σ_g, std of one gyro sample (rad/s).
    angle_noise : float, optional
        σ_θ, std of θ_acc (rad), elevation.
    acceleration_noise : number or pair, optional
        σ_α, std of α_acc (rad/s²).
    angular_jerk_noise : float
        S_j^{1/2} (rad/s³/√Hz), the white angular jerk that drives α: a
        tuning parameter that sets the bandwidth of the α estimate. For a
        random walk of intensity S_j seen through white noise σ_α per sample,
        the steady-state gain is K ≈ S_j^{1/2}·√T/σ_α and the −3 dB bandwidth
        K/(2πT) = S_j^{1/2}/(2π σ_α √T). The default 3 rad/s³/√Hz gives about
        50 Hz for a typical MEMS pair (100 µg/√Hz at d = 5 cm, 1 kHz: σ_α ≈
        0.3 rad/s²), above the 5–20 Hz of carrier vibration a stabilized
        platform must follow, and a gain ≈ 0.3 that cuts the α noise variance
        about 5×, the reduction of the paper's experiment (176 → 36). With
        quieter accelerometers the bandwidth rises and α follows α_acc more
        closely. The rate's noise barely depends on this value: the rate is
        fused from the gyro and the integrated α_acc either way.
    gyro_drift_noise : number or pair, optional
        q_ω^{1/2} (rad/s/√s), random-walk density of the gyro drift. A sensor
        with neither bias instability nor a rate random walk derives 0: the
        drift is then a constant, its gain decays to 0 and never freezes, and
        the model is refused as uncontrollable; give a small value here (it
        sets how fast the drift estimate may follow a change).
    accel_drift_noise : number or pair, optional
        q_α^{1/2} (rad/s²/√s), random-walk density of the pair's α drift (the
        same remark applies).
    bias_correlation_time : float, optional
        τ_B (s) at which the random-walk stand-in for bias instability matches it.
    initial_angle_std, initial_rate_std, initial_angular_acceleration_std : float
        Prior std at reset of θ (rad), ω (rad/s), α (rad/s²); the prior mean is 0.
        Defaults 1 rad, 1 rad/s, 10 rad/s²: wide, so the first measurements
        decide.
    initial_gyro_drift_std, initial_accel_drift_std : number or pair, optional
        Prior std of b_ω (rad/s) and b_α (rad/s²).
    gain_tolerance : float
        Relative bound (to max|K_∞|) on the error of every gain used, 1e-15 … 1e-2.
    allow_unobservable, allow_uncontrollable : bool
        Build a model that fails the rank checks anyway (the gain then may
        never freeze, and an unobservable state's estimate means nothing).
    on_nonfinite : {"skip", "raise"}
        See :mod:`gimbal_sim.filters.base`. A skipped batch element only
        predicts; its age still advances, so it keeps using the gain of its
        age although its true covariance is a little larger (an approximation:
        the gain after a gap is slightly too small until the gap is forgotten).
    """

    azimuth_states: tuple[str, ...] = ("rate", "angular_acceleration", "accel_drift")
    azimuth_measurements: tuple[str, ...] = ("rate", "angular_acceleration")
    elevation_states: tuple[str, ...] = STATES
    elevation_measurements: tuple[str, ...] = MEASUREMENTS
    gyro_noise: PerAxis = None
    angle_noise: float | None = None
    acceleration_noise: PerAxis = None
    angular_jerk_noise: float = DEFAULT_ANGULAR_JERK_NOISE
    gyro_drift_noise: PerAxis = None
    accel_drift_noise: PerAxis = None
    bias_correlation_time: float | None = None
    initial_angle_std: float = 1.0
    initial_rate_std: float = 1.0
    initial_angular_acceleration_std: float = 10.0
    initial_gyro_drift_std: PerAxis = None
    initial_accel_drift_std: PerAxis = None
    gain_tolerance: float = 1e-9
    allow_unobservable: bool = False
    allow_uncontrollable: bool = False
    on_nonfinite: str = "skip"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for axis in AXES:
            set_(
                self,
                f"{axis}_states",
                _names(f"{axis}_states", getattr(self, f"{axis}_states"), STATES),
            )
            key = f"{axis}_measurements"
            set_(self, key, _names(key, getattr(self, key), MEASUREMENTS))
        if "angle" in self.azimuth_measurements:
            raise SpecError(
                "azimuth_measurements includes 'angle': gravity gives no angle about the "
                "azimuth (vertical) axis; allowed there: rate, angular_acceleration"
            )
        # measurement noise must be > 0 (R positive definite); a zero drift noise or
        # prior is a statement about the sensor, refused later only if it makes the
        # model uncontrollable
        for key in ("gyro_noise", "acceleration_noise"):
            set_(self, key, _noise_pair(key, getattr(self, key), positive=True))
        for key in (
            "gyro_drift_noise",
            "accel_drift_noise",
            "initial_gyro_drift_std",
            "initial_accel_drift_std",
        ):
            set_(self, key, _noise_pair(key, getattr(self, key), positive=False))
        for key in ("angle_noise", "bias_correlation_time"):
            if getattr(self, key) is not None:
                require_positive(key, getattr(self, key))
        require_nonnegative("angular_jerk_noise", self.angular_jerk_noise)
        for key in ("initial_angle_std", "initial_rate_std", "initial_angular_acceleration_std"):
            require_nonnegative(key, getattr(self, key))
        require_positive("gain_tolerance", self.gain_tolerance)
        if not 1e-15 <= self.gain_tolerance <= 1e-2:
            raise SpecError(
                f"gain_tolerance = {self.gain_tolerance!r} is outside the allowed range "
                "[1e-15, 0.01]"
            )
        for key in ("allow_unobservable", "allow_uncontrollable"):
            if not isinstance(getattr(self, key), bool):
                raise SpecError(f"{key} = {getattr(self, key)!r}; true or false is required")
        check_on_nonfinite(self.on_nonfinite)

    def states(self, axis: int) -> tuple[str, ...]:
        return getattr(self, f"{AXES[axis]}_states")

    def measurements(self, axis: int) -> tuple[str, ...]:
        return getattr(self, f"{AXES[axis]}_measurements")
