"""Step-response metrics (rise time, overshoot, settling time, steady-state error, ripple).

All metrics are measured on the samples with ``t >= t_step``, normalized by the step height
``y_final - y_initial`` (so steps down work as steps up). A metric that the data do not determine
(no 10 %/90 % crossing, never settles within the record) is NaN, never an exception.
"""
from __future__ import annotations

import numpy as np

__all__ = ["step_metrics", "rms"]

_TAIL = 0.2  # fraction of the window [t_step, t_end] used for the steady-state figures


def rms(x) -> float:
    """Root mean square of ``x`` (units of ``x``); NaN for an empty array."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _first_crossing(t: np.ndarray, yn: np.ndarray, level: float) -> float:
    """Time where ``yn`` first reaches ``level`` (linear interpolation between samples), else
    NaN."""
    idx = np.flatnonzero(yn >= level)
    if idx.size == 0:
        return float("nan")
    j = idx[0]
    if j == 0:
        return float(t[0])
    return float(t[j - 1] + (level - yn[j - 1]) * (t[j] - t[j - 1]) / (yn[j] - yn[j - 1]))


def _settling_time(t: np.ndarray, yn: np.ndarray, band: float) -> float:
    """Time after which ``|yn - 1| <= band`` holds to the end of the record, else NaN."""
    dev = np.abs(yn - 1.0)
    outside = np.flatnonzero(dev > band)
    if outside.size == 0:
        return float(t[0])
    j = outside[-1]
    if j == len(t) - 1:
        return float("nan")
    return float(t[j] + (dev[j] - band) * (t[j + 1] - t[j]) / (dev[j] - dev[j + 1]))


def step_metrics(t, y, t_step: float, y_final: float, y_initial: float = 0.0,
                 band: float = 0.02) -> dict:
    """Metrics of the response ``y(t)`` to a step from ``y_initial`` to ``y_final`` at ``t_step``.

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    y : array_like
        Response (any unit), same length as ``t``.
    t_step : float
        Time of the reference step (s).
    y_final, y_initial : float
        Target and initial value (units of ``y``); ``y_final != y_initial``.
    band : float
        Settling band as a fraction of the step height (0.02 = ±2 %).

    Returns
    -------
    dict
        ``rise_time`` (s): 10 % to 90 % of the step height. ``overshoot`` (% of the step height; 0
        if the response never passes ``y_final``). ``settling_time`` (s, from ``t_step``): from then
        on within ``±band``. ``steady_state_error`` (units of ``y``): ``y_final`` minus the mean of
        ``y`` over the last 20 % of the window ``[t_step, t_end]``. ``ripple_rms`` (units of ``y``):
        RMS of ``y`` minus its mean over that last 20 %. Crossing times are interpolated linearly
        between samples.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError("t and y must be 1-D arrays of the same length")
    height = float(y_final) - float(y_initial)
    if height == 0.0:
        raise ValueError("y_final must differ from y_initial")
    keep = t >= t_step
    t, y = t[keep], y[keep]
    nan = float("nan")
    if t.size == 0:
        return dict(rise_time=nan, overshoot=nan, settling_time=nan, steady_state_error=nan,
                    ripple_rms=nan)
    yn = (y - y_initial) / height
    tail = y[t >= t[-1] - _TAIL * (t[-1] - t_step)]
    mean_tail = float(np.mean(tail))
    return dict(
        rise_time=_first_crossing(t, yn, 0.9) - _first_crossing(t, yn, 0.1),
        overshoot=100.0 * max(0.0, float(np.max(yn)) - 1.0),
        settling_time=_settling_time(t, yn, band) - t_step,
        steady_state_error=float(y_final) - mean_tail,
        ripple_rms=rms(tail - mean_tail),
    )


def error_growth(t, y, ref, t_step: float) -> float:
    """Growth of the tracking error after ``t_step``: max |y − ref| over the last quarter of the
    window divided by the max over its second quarter. < 1: the response settles; ≥ 1: an
    undamped or growing oscillation (or a permanent offset). NaN if the window is too short."""
    t = np.asarray(t, dtype=float)
    e = np.abs(np.asarray(y, dtype=float) - np.asarray(ref, dtype=float))[t >= t_step]
    n = e.size // 4
    if n < 2:
        return float("nan")
    early = float(e[n:2 * n].max())
    late = float(e[-n:].max())
    return late / early if early > 0 else (0.0 if late == 0 else float("inf"))


def iq_spectrum(signal, T_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided magnitude spectrum of a sampled signal (e.g. ``i_q``).

    The mean is removed and a Hann window applied; the magnitude is scaled so that a sinusoid of
    amplitude ``A`` (between bins: up to 15 % less) shows a peak of ``A``.

    Returns
    -------
    f : numpy.ndarray
        Frequencies (Hz), 0 … 1/(2 T_s).
    mag : numpy.ndarray
        Amplitude (units of ``signal``, peak).
    """
    x = np.asarray(signal, dtype=float)
    x = x - x.mean()
    w = np.hanning(x.size)
    mag = 2.0 * np.abs(np.fft.rfft(x * w)) / w.sum()
    return np.fft.rfftfreq(x.size, T_s), mag
