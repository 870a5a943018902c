"""Step metrics on closed-form first- and second-order responses."""
import numpy as np
import pytest

from drive_ros.core.metrics import rms, step_metrics

TAU = 1e-3


def first_order(t):
    return 1.0 - np.exp(-t / TAU)


def test_first_order_rise_time_is_tau_ln9_settling_tau_ln50():
    t = np.linspace(0.0, 20 * TAU, 20001)
    m = step_metrics(t, first_order(t), 0.0, 1.0)
    assert m["rise_time"] == pytest.approx(TAU * np.log(9.0), rel=1e-5)
    assert m["settling_time"] == pytest.approx(TAU * np.log(50.0), rel=1e-5)
    assert m["overshoot"] == 0.0
    assert abs(m["steady_state_error"]) < 1e-6
    assert m["ripple_rms"] < 1e-6


def test_offset_negative_step_gives_the_same_normalized_metrics():
    t = np.linspace(0.0, 25 * TAU, 25001)
    t_step = 5 * TAU
    y = np.where(t < t_step, 4.0, 4.0 - 3.0 * first_order(np.clip(t - t_step, 0.0, None)))
    m = step_metrics(t, y, t_step, y_final=1.0, y_initial=4.0)
    assert m["rise_time"] == pytest.approx(TAU * np.log(9.0), rel=1e-5)
    assert m["settling_time"] == pytest.approx(TAU * np.log(50.0), rel=1e-5)
    assert m["overshoot"] == 0.0


def test_second_order_overshoot_and_settling_band():
    zeta, w_n = 0.3, 2 * np.pi * 500.0
    w_d = w_n * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 0.04, 200001)
    y = 1 - np.exp(-zeta * w_n * t) * (np.cos(w_d * t)
                                       + zeta / np.sqrt(1 - zeta**2) * np.sin(w_d * t))
    m = step_metrics(t, y, 0.0, 1.0, band=0.02)
    assert m["overshoot"] == pytest.approx(100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)),
                                           rel=1e-5)
    t_s = m["settling_time"]
    after = t > t_s + 1e-9
    assert np.all(np.abs(y[after] - 1) <= 0.02)
    # leaves the band there
    assert np.abs(np.interp(t_s, t, y) - 1) == pytest.approx(0.02, abs=1e-5)
    # the exponential envelope bounds the settling time from above
    assert t_s <= np.log(1 / (0.02 * np.sqrt(1 - zeta**2))) / (zeta * w_n)


def test_ripple_rms_and_steady_state_error_of_a_biased_sine():
    t = np.linspace(0.0, 10e-3, 100001)
    y = 0.97 + 0.1 * np.sin(2 * np.pi * 1e3 * t)        # tail [8, 10] ms: two whole periods
    m = step_metrics(t, y, 0.0, 1.0)
    assert m["ripple_rms"] == pytest.approx(0.1 / np.sqrt(2), rel=1e-3)
    assert m["steady_state_error"] == pytest.approx(0.03, abs=1e-4)


def test_no_crossing_gives_nan_not_exceptions():
    t = np.linspace(0.0, 10 * TAU, 1001)
    m = step_metrics(t, 0.5 * first_order(t), 0.0, 1.0)
    assert np.isnan(m["rise_time"]) and np.isnan(m["settling_time"])
    assert m["overshoot"] == 0.0
    assert m["steady_state_error"] == pytest.approx(0.5, abs=1e-3)
    empty = step_metrics(t, first_order(t), 1.0, 1.0)   # step after the record
    assert all(np.isnan(v) for v in empty.values())
    with pytest.raises(ValueError):
        step_metrics(t, t, 0.0, 1.0, y_initial=1.0)


def test_rms():
    t = np.linspace(0.0, 1.0, 10001)[:-1]
    assert rms(3.0 * np.sin(2 * np.pi * 5 * t)) == pytest.approx(3.0 / np.sqrt(2))
    assert rms([-2.0, 2.0]) == 2.0
    assert np.isnan(rms([]))
