"""Current sensor (A/D model, Fig. 2.4 timing) and encoder tests."""
import math

import numpy as np
import pytest

from drive_ros.core.sensor import CurrentSensor, Encoder

T_S = 62.5e-6


def test_ideal_sensor_passes_the_current_at_t_k():
    s = CurrentSensor(T_S, conversion_time=6e-6)  # test bench: about 6 µs latency (appendix B)
    i = np.array([1.5, -0.25, -1.25])
    assert np.array_equal(s.sample(i), i)
    assert s.compute_budget == pytest.approx(T_S - 6e-6)


def test_gain_offset_and_quantization():
    s = CurrentSensor(T_S, gain=(1.02, 0.98, 1.0), offset=(0.1, -0.05, 0.0), lsb=0.01)
    y = s.sample([2.0, 2.0, -4.0])
    # 2.14, 1.91, -4.0 on the 10 mA grid
    assert np.allclose(y, [2.14, 1.91, -4.0], atol=1e-12)
    y = CurrentSensor(T_S, lsb=0.5).sample([0.74, 0.76, -1.6])
    assert np.array_equal(y, [0.5, 1.0, -1.5])


def test_noise_statistics_and_seeded_determinism():
    def run(seed, n=20000):
        s = CurrentSensor(T_S, noise_std=0.05, offset=(0.2, 0.0, 0.0),
                          rng=np.random.default_rng(seed))
        return np.array([s.sample([1.0, 0.0, -1.0]) for _ in range(n)])

    y = run(42)
    err = y - np.array([1.2, 0.0, -1.0])
    assert np.all(np.abs(err.mean(axis=0)) < 4 * 0.05 / math.sqrt(len(y)))
    assert np.allclose(err.std(axis=0), 0.05, rtol=0.03)
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 0.05  # independent phases
    assert np.array_equal(y, run(42))
    assert not np.array_equal(y[:10], run(43, 10))


def test_noise_then_quantization():
    s = CurrentSensor(T_S, noise_std=0.3, lsb=0.25, rng=np.random.default_rng(1))
    y = np.array([s.sample([0.1, 0.0, -0.1]) for _ in range(1000)])
    assert np.array_equal(y, 0.25 * np.round(y / 0.25))
    assert len(np.unique(y[:, 0])) > 3  # the noise dithers across several steps


def test_extra_delay_is_a_fifo_holding_the_first_sample():
    s = CurrentSensor(T_S, extra_delay=2)
    inputs = [np.array([k, -k, 0.0]) for k in range(1, 7)]
    out = [s.sample(i) for i in inputs]
    assert np.array_equal(out[0], inputs[0]) and np.array_equal(out[1], inputs[0])
    for k in range(2, 6):
        assert np.array_equal(out[k], inputs[k - 2])


@pytest.mark.parametrize("kwargs, field", [
    (dict(conversion_time=T_S), "conversion_time"),
    (dict(conversion_time=-1e-6), "conversion_time"),
    (dict(extra_delay=-1), "extra_delay"), (dict(extra_delay=1.5), "extra_delay"),
    (dict(noise_std=-0.1), "noise_std"), (dict(noise_std=0.1), "rng"), (dict(lsb=-1.0), "lsb"),
    (dict(gain=(1.0, 1.0)), "gain"), (dict(offset=(0.0, math.nan, 0.0)), "offset")])
def test_sensor_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CurrentSensor(T_S, **kwargs)


def test_ideal_encoder_passes_through():
    e = Encoder(T_S)
    assert e.sample(1.234567, -98.7) == (1.234567, -98.7)


def test_encoder_quantizes_the_unwrapped_angle_down():
    e = Encoder(T_S, counts_per_rev=4096)
    step = 2 * math.pi / 4096
    for theta in (0.0, 0.3 * step, 1000.7 * step, 40 * math.pi + 0.5 * step, -0.5 * step):
        e = Encoder(T_S, counts_per_rev=4096)
        q, _ = e.sample(theta, 0.0)
        assert q == pytest.approx(math.floor(theta / step) * step, abs=1e-12)
        assert q <= theta < q + step


def test_encoder_speed_difference_quotient():
    cpr, W, omega = 1024, 8, 157.0
    e = Encoder(T_S, counts_per_rev=cpr, speed_window=W)
    step = 2 * math.pi / cpr
    thetas = [0.01 + omega * k * T_S for k in range(50)]
    meas = [e.sample(th, omega) for th in thetas]
    q = [m[0] for m in meas]
    for k in range(W, 50):
        assert meas[k][1] == pytest.approx((q[k] - q[k - W]) / (W * T_S), rel=1e-12)
        assert abs(meas[k][1] - omega) <= step / (W * T_S) + 1e-9  # within one count / window
    # the first sample assumes the rotor turned at omega before: no start-up artefact
    assert abs(meas[0][1] - omega) <= step / (W * T_S) + 1e-9
    e1 = Encoder(T_S, counts_per_rev=cpr, speed_window=1)
    assert e1.sample(0.0, 0.0)[1] == 0.0
    assert e1.sample(3.5 * step, 0.0)[1] == pytest.approx(3 * step / T_S)


def test_encoder_validation():
    for kwargs, field in [(dict(counts_per_rev=-1), "counts_per_rev"),
                          (dict(speed_window=0), "speed_window")]:
        with pytest.raises(ValueError, match=field):
            Encoder(T_S, **kwargs)
    with pytest.raises(ValueError, match="T_s"):
        Encoder(0.0)


def test_ping_hits_exactly_the_scheduled_samples():
    """Fig. 4.12's periodic interference: one sample every ping_period, from ping_start on."""
    from drive_ros.core.sensor import CurrentSensor as CS
    s = CS(62.5e-6, ping=(0.0, 1.0, -1.0), ping_period=5, ping_start=2)
    out = np.array([s.sample(np.zeros(3)) for _ in range(14)])
    hit = np.flatnonzero(out[:, 1] != 0.0)
    np.testing.assert_array_equal(hit, [2, 7, 12])
    np.testing.assert_array_equal(out[hit], [[0.0, 1.0, -1.0]] * 3)
