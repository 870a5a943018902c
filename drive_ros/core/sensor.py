"""Current sensor (A/D converter) and encoder models, sampled once per period (Fig. 2.4).

Timing (seed section 2.5, Fig. 2.4): at the interrupt instant ``t_k`` the new voltage ``u[k]`` is
modulated and the phase currents are sampled; the sample is the current **at** ``t_k``. The A/D
conversion time is a latency: the controller can only start once the sample is available, so its
compute budget is ``T_s - conversion_time``. The voltage it computes is applied at ``t_{k+1}``
whatever the conversion time (computational delay), so the conversion time does not change the
sampled value.

Optional analog anti-aliasing filter (``filter_time_constant`` T_f, not in the seed's model): a
first-order low pass ``T_f dy/dt = i - y`` per phase on the continuous current, in front of the
A/D converter (:class:`FirstOrderHoldFilter`).
"""
from __future__ import annotations

import math
import numbers
from collections import deque

import numpy as np

_TWO_PI = 2.0 * math.pi


def _nonneg(x) -> bool:
    return (isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)
            and x >= 0)


def _count(x, minimum: int) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool) and x >= minimum


def _period(T_s) -> float:
    if not (_nonneg(T_s) and T_s > 0):
        raise ValueError(f"T_s: must be a finite number > 0, got {T_s!r}")
    return float(T_s)


def _vec3(x, field: str) -> np.ndarray:
    v = np.array(x, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{field}: must be three finite numbers")
    return v


_F8 = np.dtype(np.float64)
_isfinite = math.isfinite


def _floats3(x, field: str) -> tuple[float, float, float]:
    """:func:`_vec3` as three floats (no array for the common float64 (3,) input)."""
    if not (type(x) is np.ndarray and x.dtype is _F8 and x.shape == (3,)):
        x = _vec3(x, field)
    a, b, c = x.tolist()
    if not (_isfinite(a) and _isfinite(b) and _isfinite(c)):
        raise ValueError(f"{field}: must be three finite numbers")
    return a, b, c


def _round_half_even(x: float) -> float:
    """``numpy.round`` of one float: nearest integer, ties to even, with the sign of ``x``
    (so -0.3 gives -0.0 as in numpy)."""
    return math.copysign(float(round(x)), x) if _isfinite(x) else x


class FirstOrderHoldFilter:
    """First-order low pass ``T_f dy/dt = u - y`` per phase, sampled at ``t_k`` (not in the seed).

    The filter's input is the continuous phase current, of which the bench knows only the samples
    ``u_k = u(t_k)``; between two samples it is taken as the straight line through them (a
    first-order hold). The filter's exact response to that ramp (the triangle-hold equivalent,
    Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed., section 6.3.2) is::

        y_k = a y_{k-1} + b0 u_k + b1 u_{k-1},   a = exp(-T_s/T_f),
        c = (T_f/T_s) (1 - a),   b0 = 1 - c,   b1 = c - a     (a + b0 + b1 = 1: unit DC gain)

    from ``y(T_s) = a y_0 + ∫_0^T_s e^{-(T_s-s)/T_f}/T_f · (u_{k-1} + (u_k - u_{k-1}) s/T_s) ds``.
    Error against the true input: the line through the samples misses a current of curvature
    ``ü`` by at most ``T_s²/8 · max|ü|``, and the filter (unit DC gain, positive impulse response)
    passes at most that much: ``|Δy| <= min(T_s²/8, T_s T_f/2) · max|ü|`` (``T_s T_f/2``: the
    weighting ``e^{-r/T_f}/T_f`` of ``r (T_s - r)/2`` for a filter faster than the period).
    The state starts at the first sample (``y_0 = u_0``: no start transient).
    """

    def __init__(self, T_s: float, T_f: float):
        T_s = _period(T_s)
        if not (_nonneg(T_f) and T_f > 0):
            raise ValueError(f"filter_time_constant: must be a finite number > 0, got {T_f!r}")
        self.T_s, self.T_f = T_s, float(T_f)
        self.a = math.exp(-T_s / self.T_f)
        c = -math.expm1(-T_s / self.T_f) * self.T_f / T_s
        self.b0, self.b1 = 1.0 - c, c - self.a
        self._u: tuple[float, float, float] | None = None
        self._y: tuple[float, float, float] | None = None

    def step(self, a: float, b: float, c: float) -> tuple[float, float, float]:
        """Filter output (per phase, the input's unit) at the sample ``(a, b, c)``'s instant."""
        if self._y is None:
            self._u = self._y = (a, b, c)
            return a, b, c
        k, b0, b1 = self.a, self.b0, self.b1
        (y_a, y_b, y_c), (u_a, u_b, u_c) = self._y, self._u
        y = (k * y_a + b0 * a + b1 * u_a, k * y_b + b0 * b + b1 * u_b,
             k * y_c + b0 * c + b1 * u_c)
        self._u, self._y = (a, b, c), y
        return y


class CurrentSensor:
    """Phase-current measurement: gain/offset error, noise, quantization, extra delay.

    Parameters
    ----------
    T_s : float
        Sampling period (s).
    conversion_time : float
        A/D conversion latency (s), ``0 <= conversion_time < T_s``; shortens
        :attr:`compute_budget`, does not change the sampled value.
    extra_delay : int
        Additional delay in whole samples (FIFO), ≥ 0.
    gain, offset : array_like, shape (3,)
        Per-phase gain (–) and offset (A): ``gain * i + offset``.
    noise_std : float
        Standard deviation of additive white Gaussian noise per phase (A), ≥ 0.
    lsb : float
        Quantization step (A); 0 disables quantization. Rounds to the nearest multiple of ``lsb``
        (ties to even).
    rng : numpy.random.Generator or None
        Noise source; required when ``noise_std > 0`` (three normal draws per sample).
    ping : array_like, shape (3,)
        Per-phase amplitude (A) of a periodic electromagnetic "ping" on the measurement lines, as in
        the seed's noise experiment (Fig. 4.12): added to one sample every ``ping_period`` samples.
    ping_period, ping_start : int
        Samples between pings (0 = no ping) and the sample index of the first one.
    filter_time_constant : float
        Time constant T_f (s) of an analog first-order anti-aliasing filter in front of the A/D
        converter (:class:`FirstOrderHoldFilter`); 0 = none (the seed's model).

    Notes
    -----
    Order per sample: filter (analog, on the transducer's current), gain/offset (transducer and
    amplifier; linear like the filter, so the two commute), noise, ping and quantization (at the
    A/D converter's input: after the filter), then the extra delay. Until the FIFO holds
    ``extra_delay + 1`` samples the output is the first sample taken (the converter's register
    holds it), so ``sample`` returns a defined value from the first call on.
    """

    def __init__(self, T_s: float, conversion_time: float = 0.0, extra_delay: int = 0,
                 gain=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0), noise_std: float = 0.0,
                 lsb: float = 0.0, rng: np.random.Generator | None = None,
                 ping=(0.0, 0.0, 0.0), ping_period: int = 0, ping_start: int = 0,
                 filter_time_constant: float = 0.0):
        self.T_s = _period(T_s)
        if not (_nonneg(conversion_time) and conversion_time < self.T_s):
            raise ValueError(f"conversion_time: must satisfy 0 <= conversion_time < T_s, "
                             f"got {conversion_time!r}")
        if not _count(extra_delay, 0):
            raise ValueError(f"extra_delay: must be an integer >= 0, got {extra_delay!r}")
        if not _nonneg(noise_std):
            raise ValueError(f"noise_std: must be a finite number >= 0, got {noise_std!r}")
        if not _nonneg(lsb):
            raise ValueError(f"lsb: must be a finite number >= 0, got {lsb!r}")
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError("rng: must be a numpy.random.Generator or None")
        if noise_std > 0 and rng is None:
            raise ValueError("rng: a numpy.random.Generator is required when noise_std > 0")
        if not (_count(ping_period, 0) and _count(ping_start, 0)):
            raise ValueError("ping_period, ping_start: must be integers >= 0 (samples)")
        self._ping = _floats3(ping, "ping")
        self._ping_period, self._ping_start = int(ping_period), int(ping_start)
        self._n = 0  # samples taken
        self.conversion_time = float(conversion_time)
        self.extra_delay = int(extra_delay)
        self.gain = _vec3(gain, "gain")
        self.offset = _vec3(offset, "offset")
        self.noise_std = float(noise_std)
        self.lsb = float(lsb)
        self.rng = rng
        self._gain = tuple(self.gain.tolist())
        self._offset = tuple(self.offset.tolist())
        self._fifo: deque[tuple[float, float, float]] = deque(maxlen=self.extra_delay + 1)
        if not _nonneg(filter_time_constant):
            raise ValueError(f"filter_time_constant: must be a finite number >= 0, got "
                             f"{filter_time_constant!r}")
        self.filter = (FirstOrderHoldFilter(self.T_s, filter_time_constant)
                       if filter_time_constant > 0 else None)

    @property
    def compute_budget(self) -> float:
        """Time (s) left for the controller after the conversion: ``T_s - conversion_time``."""
        return self.T_s - self.conversion_time

    def sample(self, i_abc) -> np.ndarray:
        """Measure the phase currents ``i_abc`` (A, shape (3,)) at ``t_k``; returns (3,) A."""
        a, b, c = _floats3(i_abc, "i_abc")
        if self.filter is not None:
            a, b, c = self.filter.step(a, b, c)
        (g_a, g_b, g_c), (o_a, o_b, o_c) = self._gain, self._offset
        a, b, c = g_a * a + o_a, g_b * b + o_b, g_c * c + o_c
        if self.noise_std > 0:
            n_a, n_b, n_c = self.rng.normal(0.0, self.noise_std, 3).tolist()
            a, b, c = a + n_a, b + n_b, c + n_c
        n, self._n = self._n, self._n + 1
        if self._ping_period and n >= self._ping_start and \
                (n - self._ping_start) % self._ping_period == 0:
            p_a, p_b, p_c = self._ping
            a, b, c = a + p_a, b + p_b, c + p_c
        lsb = self.lsb
        if lsb > 0:
            a = lsb * _round_half_even(a / lsb)
            b = lsb * _round_half_even(b / lsb)
            c = lsb * _round_half_even(c / lsb)
        fifo = self._fifo
        fifo.append((a, b, c))
        return np.array(fifo[0])


class Encoder:
    """Incremental encoder with difference-quotient speed.

    Parameters
    ----------
    T_s : float
        Sampling period (s).
    counts_per_rev : int
        Counts per mechanical revolution; 0 = ideal (angle and speed pass through exactly).
    speed_window : int
        Number of samples of the difference quotient, ≥ 1.

    Notes
    -----
    ``theta_meas = floor(theta_m * cpr / 2 pi) * 2 pi / cpr`` on the unwrapped angle, and
    ``omega_meas[k] = (theta_meas[k] - theta_meas[k - W]) / (W T_s)``. At the first sample the
    history is filled as if the rotor had turned at the given ``omega_m`` before (the quantized
    angles of ``theta_m - j omega_m T_s``), so the first speed is not a start-up artefact.
    """

    def __init__(self, T_s: float, counts_per_rev: int = 0, speed_window: int = 1):
        self.T_s = _period(T_s)
        if not _count(counts_per_rev, 0):
            raise ValueError(f"counts_per_rev: must be an integer >= 0, got {counts_per_rev!r}")
        if not _count(speed_window, 1):
            raise ValueError(f"speed_window: must be an integer >= 1, got {speed_window!r}")
        self.counts_per_rev = int(counts_per_rev)
        self.speed_window = int(speed_window)
        self._hist: deque[float] = deque(maxlen=self.speed_window + 1)

    def _quantize(self, theta_m: float) -> float:
        cpr = self.counts_per_rev
        counts = math.floor(theta_m * cpr / _TWO_PI)
        return counts * 2.0 * math.pi / cpr

    def sample(self, theta_m: float, omega_m: float) -> tuple[float, float]:
        """Measure at ``t_k``: returns ``(theta_m_meas in rad, omega_m_meas in rad/s)``."""
        if self.counts_per_rev == 0:
            return float(theta_m), float(omega_m)
        if not self._hist:
            for j in range(self.speed_window, 0, -1):
                self._hist.append(self._quantize(theta_m - j * omega_m * self.T_s))
        q = self._quantize(theta_m)
        self._hist.append(q)
        return q, (q - self._hist[0]) / (self.speed_window * self.T_s)
