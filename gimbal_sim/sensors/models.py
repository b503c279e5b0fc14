"""Gyroscope and accelerometer error models, batch-first, stepped once per physics tick.

One tick of a sensor (input rate f = the physics rate, output rate f_o = f/D):

1. x = diag(1 + s)·A·u + G·f_sf + b + b₀ + n_N + n_B + n_K + Σ n_GM + Σ s_j + ε_R·R·t,
   with u the true input (B, 3), A the misalignment, G the g-sensitivity (gyro
   only), b the constant and b₀ the turn-on bias (drawn at reset), n_N white
   noise of std N·√f, n_B flicker noise, n_K a random walk with steps K/√f,
   n_GM the first-order Gauss–Markov terms (exact AR(1) discretization), s_j
   the sinusoid terms (phase drawn at reset) and a ramp R·t of random sign ε_R
   per axis;
2. the part's digital filter: a 2nd-order Butterworth low-pass at
   ``bandwidth`` or, when there is none and D > 1, the mean of the last D ticks
   (the boxcar first stage of a decimator, which keeps the white-noise density);
3. every D-th tick (the last of each D: tick % D = D − 1) an output sample is taken:
   y_j = x_j + (e_j − e_{j−1})·f_o with e white of std Q (angle quantization on
   the output's integral), saturated at ``range``, rounded to ``lsb``;
   between outputs the last sample is held;
4. the output is delayed by ``delay`` (whole ticks).

The filter and the delay line start settled on the first input after a reset.
Noise comes in blocks, each row from its own generators
(:mod:`gimbal_sim.sensors.noise`).

The row kernels (``sensor_row`` and its parts, the state they read) are in
(:mod:`gimbal_sim.sensors.kernels`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import butter, lfilter_zi

from gimbal_sim.kernels import OK
from gimbal_sim.sensors.kernels import InertialSensorState, sensor_rows
from gimbal_sim.sensors.noise import FlickerNoise, GaussMarkov, RandomWalk, Sinusoid, WhiteNoise
from gimbal_sim.sensors.spec import AccelerometerSpec, GyroSpec, InertialSensorSpec
from gimbal_sim.sensors.stream import SILENT, NoiseState, NoiseStream
from gimbal_sim.validation import SpecError, require_positive, require_reset_indices

CHANNELS = 3
FILTER_ORDER = 2
"""Order of the Butterworth low-pass that models the part's ``bandwidth``."""

_RATIO_TOLERANCE = 1e-9


def whole_ratio(name: str, numerator: float, denominator: float, what: str) -> int:
    """``numerator/denominator`` as an int ≥ 1, or a :class:`SpecError` naming both."""
    ratio = numerator / denominator
    whole = round(ratio)
    if whole < 1 or abs(ratio - whole) > _RATIO_TOLERANCE * max(1.0, ratio):
        raise SpecError(f"{name}: {what} (ratio {ratio:.6g} is not a whole number ≥ 1)")
    return int(whole)


def _misalignment_matrix(value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        rx, ry, rz = arr
        # a sensor triad rotated by φ sees a body vector as (I − [φ]×)·v
        return np.eye(3) - np.array([[0.0, -rz, ry], [rz, 0.0, -rx], [-ry, rx, 0.0]])
    return np.eye(3) + arr


def _diagonal_or_matrix(value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    return arr if arr.ndim == 2 else np.diag(np.broadcast_to(arr, (3,)))


class _InertialSensorModel:
    """The tick pipeline shared by :class:`GyroModel` and :class:`AccelerometerModel`."""

    spec_type: type = InertialSensorSpec

    def __init__(self, spec: InertialSensorSpec) -> None:
        if not isinstance(spec, self.spec_type):
            wanted = self.spec_type.__name__
            raise SpecError(f"{type(self).__name__} needs a {wanted}, got {spec!r}")
        self.spec = spec
        gain = np.diag(1.0 + np.broadcast_to(np.asarray(spec.scale_factor_error, float), (3,)))
        matrix = gain @ _misalignment_matrix(spec.misalignment)
        self._matrix = None if np.array_equal(matrix, np.eye(3)) else matrix
        self._bias = np.broadcast_to(np.asarray(spec.bias, dtype=float), (3,)).copy()
        self._turn_on_std = np.broadcast_to(np.asarray(spec.turn_on_bias, float), (3,)).copy()
        self._g_matrix: np.ndarray | None = None
        self.batch = 0

    def check_rate(self, fs: float) -> int:
        """Validate the spec against input rate ``fs`` (Hz); return the decimation factor D."""
        require_positive("input rate fs", fs)
        name = type(self.spec).__name__
        spec = self.spec
        decimation = 1
        if 0 < spec.output_rate < math.inf:
            decimation = whole_ratio(
                f"{name}.output_rate",
                fs,
                spec.output_rate,
                f"output_rate = {spec.output_rate!r} Hz must divide the input rate {fs!r} Hz",
            )
        if 0 < spec.bandwidth < math.inf and spec.bandwidth >= 0.5 * fs:
            raise SpecError(
                f"{name}.bandwidth = {spec.bandwidth!r} Hz must be below the input Nyquist "
                f"frequency {0.5 * fs!r} Hz"
            )
        if spec.delay > 0:
            whole_ratio(
                f"{name}.delay",
                spec.delay * fs,
                1.0,
                f"delay = {spec.delay!r} s must be a whole number of input ticks at {fs!r} Hz",
            )
        for index, term in enumerate(spec.sinusoids):
            if term.frequency >= 0.5 * fs:
                raise SpecError(
                    f"{name}.sinusoids[{index}].frequency = {term.frequency!r} Hz must be below "
                    f"the input Nyquist frequency {0.5 * fs!r} Hz"
                )
        low, _ = spec.bias_instability_band
        if spec.bias_instability > 0 and low < 2.0 / fs:
            raise SpecError(
                f"{name}.bias_instability_band = {list(spec.bias_instability_band)}: tau_min "
                f"must be at least 2 samples ({2.0 / fs!r} s at {fs!r} Hz)"
            )
        return decimation

    def reset(
        self,
        batch: int,
        fs: float,
        rng: np.random.Generator,
        indices: np.ndarray | None = None,
    ) -> None:
        """Start ``batch`` sensors at input rate ``fs`` (Hz), or restart rows ``indices`` only.

        Each (re)started row draws from ``rng``, in this order and each for
        all those rows, row after row: the seeds of its rate-noise and then of
        its angle-noise (quantization) generators
        (:func:`~gimbal_sim.sensors.noise.row_generators`), its turn-on bias,
        its ramp signs (if R > 0) and its initial angle errors (if Q > 0); all
        its later noise comes from its own generators. So row ``indices[k]``
        gets, bit for bit, what row k of ``reset(len(indices), fs, rng)`` gets
        (``batch`` and ``fs`` being those of the last full reset), whatever
        the other rows do.
        """
        if indices is not None:
            if self.batch == 0:
                raise SpecError("reset with indices needs a full reset first")
            rows = require_reset_indices(indices, self.batch)
            # the order of a full reset, so that a restarted row draws what a new one does
            for stream in (self._rate_noise, self._angle_noise):
                if stream is not None:
                    stream.restart_rows(rows, rng)
            self._draw_rows(rows, rng)
            return
        if int(batch) != batch or batch < 1:
            raise SpecError(f"batch = {batch!r} must be a positive integer")
        self.decimation = self.check_rate(fs)
        self.fs = float(fs)
        self.batch = int(batch)
        q, n, b, k, r = self.spec.allan_coefficients
        processes = []
        if n > 0:
            processes.append(WhiteNoise(n * math.sqrt(fs)))
        if b > 0:
            processes.append(FlickerNoise(b, self.spec.bias_instability_band, fs))
        if k > 0:
            processes.append(RandomWalk(k / math.sqrt(fs)))
        # after the five terms, so a spec without these terms draws what it always drew
        processes += [GaussMarkov(t.sigma, t.correlation_time, fs) for t in self.spec.gauss_markov]
        processes += [Sinusoid(t.amplitude, t.frequency, fs) for t in self.spec.sinusoids]
        self._rate_noise = NoiseStream(processes, batch, CHANNELS, rng) if processes else None
        self._angle_noise = NoiseStream([WhiteNoise(q)], batch, CHANNELS, rng) if q > 0 else None
        self._ramp = r
        self._output_rate = fs / self.decimation
        self._filter = self._design_filter(fs, self.decimation)
        self._delay_ticks = round(self.spec.delay * fs)
        shape = (batch, CHANNELS)
        self.tick = np.zeros(batch, dtype=np.int64)
        self.turn_on_bias = np.zeros(shape)
        self.ramp_sign = np.ones(shape)
        self._fresh = np.ones(batch, dtype=bool)
        order = 0 if self._filter is None else max(len(self._filter[0]), len(self._filter[1])) - 1
        self._zi = np.zeros((batch, order, CHANNELS))
        self._angle_history = np.zeros((batch, self.decimation, CHANNELS))
        self._held = np.zeros(shape)
        self._delay_line = np.zeros((batch, self._delay_ticks, CHANNELS))
        self._draw_rows(np.arange(batch), rng)
        self._state = self._reset_state()

    @property
    def true_bias(self) -> np.ndarray:
        """The bias each sensor really has (B, 3), SI: the spec's constant plus the turn-on
        draw of its last reset (truth, for ``info``; never an observation)."""
        return self._bias + self.turn_on_bias

    def frequency_response(
        self, frequency: np.ndarray, fs: float, read_rate: float | None = None
    ) -> np.ndarray | None:
        """y/u of the part's own dynamics at ``frequency`` (Hz), input rate ``fs``: its
        low-pass (step 2 of the module docstring) and delay (step 4), as the linear loop
        models see them, for an output read at ``read_rate`` (Hz; the control rate, ``fs``
        when None).

        A decimating part (D > 1) takes its output sample at the last input sample of
        each period, so where every read finds a fresh output (D divides fs/read_rate) a
        sinusoid below the read Nyquist comes out multiplied by the same H(e^{j2πf/fs})
        as without decimation (what lies above it aliases, which no linear model holds);
        None where reads would see a held output (not time-invariant at the read rate).
        """
        decimation = self.check_rate(fs)
        reads = round(fs / (fs if read_rate is None else read_rate))
        if reads % decimation:
            return None
        inverse = np.exp(-2j * np.pi * np.asarray(frequency, dtype=float) / fs)
        response = inverse ** round(self.spec.delay * fs)
        design = self._design_filter(fs, decimation)
        if design is not None:
            b, a = design
            response = response * np.polyval(b[::-1], inverse) / np.polyval(a[::-1], inverse)
        return response

    def _design_filter(self, fs: float, decimation: int) -> tuple[np.ndarray, np.ndarray] | None:
        if 0 < self.spec.bandwidth < math.inf:
            return butter(FILTER_ORDER, self.spec.bandwidth, fs=fs)
        if decimation > 1:
            return np.full(decimation, 1.0 / decimation), np.array([1.0])
        return None

    def kernel_state(self) -> InertialSensorState:
        """The live arrays that :func:`~gimbal_sim.sensors.kernels.sensor_row` reads and
        updates (the stage-kernel contract of :mod:`gimbal_sim.kernels`): take it again
        after a full reset and whenever :meth:`ensure` returns True."""
        if self.batch == 0:
            raise SpecError(f"{type(self).__name__}: reset before kernel_state()")
        return self._state

    def _noise_states(self) -> dict[str, NoiseState]:
        streams = {"rate_noise": self._rate_noise, "angle_noise": self._angle_noise}
        return {k: SILENT if v is None else v.kernel_state() for k, v in streams.items()}

    def _reset_state(self) -> InertialSensorState:
        """:meth:`kernel_state` after a full reset (its constants computed once here)."""
        spec = self.spec
        if self._filter is None:
            b = a = zi_unit = np.empty(0)
        else:
            # one length for both, as lfilter pads a shorter one (filter_row's form)
            size = self._zi.shape[1] + 1
            b, a = (np.pad(np.asarray(c, float), (0, size - len(c))) for c in self._filter)
            zi_unit = lfilter_zi(b, a)
        finite_range = 0 < spec.range < math.inf
        code = math.floor(spec.range / spec.lsb) if finite_range and spec.lsb > 0 else math.inf
        return InertialSensorState(
            matrix=np.empty((0, 0)) if self._matrix is None else self._matrix,
            g_matrix=np.empty((0, 0)) if self._g_matrix is None else self._g_matrix,
            bias=self._bias,
            ramp_step=self._ramp / self.fs if self._ramp > 0 else 0.0,
            b=b,
            a=a,
            zi_unit=zi_unit,
            full_scale=float(spec.range),
            lsb=float(spec.lsb),
            code=float(code),
            output_rate=float(self._output_rate),
            decimation=int(self.decimation),
            turn_on_bias=self.turn_on_bias,
            ramp_sign=self.ramp_sign,
            tick=self.tick,
            fresh=self._fresh,
            zi=self._zi,
            angle_history=self._angle_history,
            held=self._held,
            delay_line=self._delay_line,
            **self._noise_states(),
        )

    def ensure(self, ticks: int) -> bool:
        """Make every row's noise samples for its next ``ticks`` ticks ready (a refill, in
        Python, from the rows' own generators: the samples :meth:`run` would take).
        Returns True when a stream's buffer was replaced, so that a :meth:`kernel_state`
        taken before is stale."""
        streams = (self._rate_noise, self._angle_noise)
        replaced = any([stream.ensure(ticks) for stream in streams if stream is not None])
        if replaced:
            self._state = self._state._replace(**self._noise_states())
        return replaced

    def _draw_rows(self, rows: np.ndarray, rng: np.random.Generator) -> None:
        self.tick[rows] = 0
        self._fresh[rows] = True
        self.turn_on_bias[rows] = self._turn_on_std * rng.standard_normal((rows.size, CHANNELS))
        if self._ramp > 0:
            self.ramp_sign[rows] = np.where(rng.random((rows.size, CHANNELS)) < 0.5, -1.0, 1.0)
        q = self.spec.quantization
        if q > 0:
            draws = rng.standard_normal((rows.size, self.decimation, CHANNELS))
            self._angle_history[rows] = q * draws

    def _run(
        self,
        true: np.ndarray,
        force: np.ndarray | None = None,
        offset: np.ndarray | None = None,
    ) -> np.ndarray:
        """Measured samples for ``true`` shaped (B, n, 3): n ticks at once, every row
        through :func:`~gimbal_sim.sensors.kernels.sensor_row`; ``force`` (B, n, 3) and
        ``offset`` (B, 3) optional."""
        if self.batch == 0:
            raise SpecError(f"{type(self).__name__}: reset before stepping")
        true = self._rows_input("true input", true, 3)
        ticks = true.shape[1]
        # an absent term as rows of no channels, so that the kernel's row views need no branch
        if force is None:
            force = np.empty((self.batch, ticks, 0))
        else:
            force = self._rows_input("specific force", force, 3)
            if force.shape != true.shape:
                raise SpecError(
                    f"specific force has shape {force.shape}; {true.shape} is required"
                )
        offset = (
            np.empty((self.batch, 0)) if offset is None else self._rows_input("offset", offset, 2)
        )
        self.ensure(ticks)
        out = np.empty(true.shape)
        if sensor_rows(self._state, true, force, offset, out) != OK:
            raise RuntimeError("a noise stream ran short after ensure(): a bug")
        return out

    def _rows_input(self, name: str, value: np.ndarray, ndim: int) -> np.ndarray:
        """``value`` as a C-ordered float64 array of shape (B, [n,] 3), or a SpecError (the
        kernel reads it unchecked)."""
        array = np.ascontiguousarray(value, dtype=float)
        if array.ndim != ndim or array.shape[0] != self.batch or array.shape[-1] != CHANNELS:
            wanted = "(B, n, 3)" if ndim == 3 else "(B, 3)"
            raise SpecError(
                f"{name} has shape {array.shape}; {wanted} with B = {self.batch} is required"
            )
        return array


class GyroModel(_InertialSensorModel):
    """A 3-axis gyro with the error terms of a :class:`GyroSpec` (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from gimbal_sim.sensors import GyroModel, GyroSpec
    >>> gyro = GyroModel(GyroSpec(angle_random_walk=1e-3))
    >>> gyro.reset(batch=2, fs=1000.0, rng=np.random.default_rng(0))
    >>> gyro.step(np.zeros((2, 3))).shape
    (2, 3)
    """

    spec_type = GyroSpec

    def __init__(self, spec: GyroSpec) -> None:
        super().__init__(spec)
        g = _diagonal_or_matrix(spec.g_sensitivity)
        self._g_matrix = None if not np.any(g) else g

    def step(self, true_rate: np.ndarray, specific_force: np.ndarray | None = None) -> np.ndarray:
        """Measured rate (B, 3), rad/s, for true rate (B, 3), rad/s, and specific force (m/s²)."""
        force = None if specific_force is None else specific_force[:, None]
        return self.run(true_rate[:, None], force)[:, 0]

    def run(self, true_rate: np.ndarray, specific_force: np.ndarray | None = None) -> np.ndarray:
        """Like :meth:`step` for n ticks at once: inputs and output shaped (B, n, 3)."""
        force = specific_force if self._g_matrix is not None else None
        return self._run(true_rate, force)


class AccelerometerModel(_InertialSensorModel):
    """A 3-axis accelerometer with the error terms of an :class:`AccelerometerSpec`."""

    spec_type = AccelerometerSpec

    def step(self, true_force: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
        """Measured specific force (B, 3), m/s², for the true one (B, 3).

        ``offset`` (B, 3), m/s², is added with the bias (the suite uses it for
        the antisymmetric pair bias).
        """
        return self.run(true_force[:, None], offset)[:, 0]

    def run(self, true_force: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
        """Like :meth:`step` for n ticks at once: input and output shaped (B, n, 3)."""
        return self._run(true_force, None, offset)


def simulate_static(
    spec: GyroSpec | AccelerometerSpec,
    fs: float,
    duration: float,
    rng: np.random.Generator,
    *,
    true: np.ndarray | None = None,
    chunk: int = 1 << 17,
) -> np.ndarray:
    """A static record of one 3-axis sensor, without physics.

    The model runs at input rate ``fs`` with the constant true input ``true``
    (3,) (rad/s or m/s²; default 0) and its output is returned at the part's
    output rate f_o = ``spec.output_rate`` (or ``fs`` when that is 0), one row
    per output sample: ``round(duration·f_o)`` rows.

    Parameters
    ----------
    spec : GyroSpec or AccelerometerSpec
    fs : float
        Input (physics) rate, Hz.
    duration : float
        Record length, s. The flicker band must lie inside it.
    rng : numpy.random.Generator
    true : array_like, shape (3,), optional
    chunk : int
        Ticks simulated per pass (memory ∝ chunk).

    Returns
    -------
    ndarray, shape (round(duration·f_o), 3)
    """
    model = GyroModel(spec) if isinstance(spec, GyroSpec) else AccelerometerModel(spec)
    require_positive("duration", duration)
    decimation = model.check_rate(fs)
    outputs = round(duration * fs / decimation)
    if outputs < 2:
        raise SpecError(f"duration = {duration!r} s holds fewer than 2 output samples")
    low, high = spec.bias_instability_band
    if spec.bias_instability > 0 and high > duration:
        raise SpecError(
            f"bias_instability_band = {[low, high]} reaches beyond the record "
            f"(duration = {duration!r} s)"
        )
    constant = np.zeros(3) if true is None else np.asarray(true, dtype=float)
    if constant.shape != (3,):
        raise SpecError(f"true = {true!r} must be a 3-vector")
    model.reset(1, fs, rng)
    out = np.empty((outputs, 3))
    ticks_per_chunk = max(decimation, chunk - chunk % decimation)
    done = 0
    while done < outputs:
        ticks = min(ticks_per_chunk, (outputs - done) * decimation)
        block = model.run(np.broadcast_to(constant, (1, ticks, 3)))
        samples = block[0, decimation - 1 :: decimation]
        out[done : done + samples.shape[0]] = samples
        done += samples.shape[0]
    return out
