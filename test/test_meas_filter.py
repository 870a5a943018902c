"""Current-measurement (anti-aliasing) filter, ``sensor.filter_time_constant``: the first-order-hold
discretization against closed forms, against ``solve_ivp`` of plant and filter together, against
the analysis' filtered PI loop, determinism, and bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drive_ros.core import scenario
from drive_ros.core.analysis import pi_loop
from drive_ros.core.analysis.closed_form import analysis_summary
from drive_ros.core.bench import SensorStage, machine_params
from drive_ros.core.sensor import CurrentSensor, FirstOrderHoldFilter
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.transforms import ab_to_abc, abc_to_ab

from conftest import SCENARIOS, run_cli

T_S, T_F = 62.5e-6, 23e-6


def _filter_samples(T_f, u, n):
    """The filter's outputs at t_k = k T_s for the input function ``u`` (same on all phases)."""
    f = FirstOrderHoldFilter(T_S, T_f)
    return np.array([f.step(u(k * T_S), 0.0, 0.0)[0] for k in range(n)])


@pytest.mark.parametrize("T_f", [2e-6, T_F, 200e-6, 600e-6])
def test_a_ramp_is_filtered_exactly(T_f):
    """Linear input u = 3 t + 1 (A, s) from y(0) = u(0): y(t) = u(t) − 3 T_f (1 − e^{−t/T_f})."""
    k = np.arange(200)
    t = k * T_S
    y = _filter_samples(T_f, lambda s: 3e3 * s + 1.0, k.size)
    np.testing.assert_allclose(y, 3e3 * t + 1.0 - 3e3 * T_f * (1.0 - np.exp(-t / T_f)),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("T_f", [2e-6, T_F, 200e-6])
def test_a_parabola_misses_by_at_most_the_stated_bound(T_f):
    """u = c t² (ü = 2c): y(t) = c (t² − 2 T_f t + 2 T_f² (1 − e^{−t/T_f})) from y(0) = 0; the
    line between the samples leaves an error within min(T_s²/8, T_s T_f/2)·|ü| and not far
    below it (so the bound is what the discretization does, not slack)."""
    c = 1e6
    k = np.arange(400)
    t = k * T_S
    exact = c * (t * t - 2 * T_f * t + 2 * T_f * T_f * (1 - np.exp(-t / T_f)))
    err = np.max(np.abs(_filter_samples(T_f, lambda s: c * s * s, k.size) - exact))
    bound = min(T_S ** 2 / 8, T_S * T_f / 2) * 2 * c
    assert 0.3 * bound < err <= bound


def test_the_filter_starts_at_the_first_sample_and_has_unit_dc_gain():
    f = FirstOrderHoldFilter(T_S, T_F)
    assert f.a + f.b0 + f.b1 == pytest.approx(1.0, abs=1e-15)
    assert f.step(2.0, -1.0, -1.0) == (2.0, -1.0, -1.0)
    for _ in range(3):
        assert f.step(2.0, -1.0, -1.0) == pytest.approx((2.0, -1.0, -1.0), abs=1e-15)


def test_noise_and_quantization_come_after_the_filter():
    """A/D noise and the LSB act on the filtered value: a quantized step of the input gives
    multiples of the LSB that rise over several samples (filtered, then quantized)."""
    s = CurrentSensor(T_S, lsb=0.01, filter_time_constant=200e-6)
    s.sample([0.0, 0.0, 0.0])
    out = [s.sample([1.0, -0.5, -0.5])[0] for _ in range(4)]
    assert all(abs(x / 0.01 - round(x / 0.01)) < 1e-9 for x in out)
    assert 0.0 < out[0] < out[1] < out[2] < out[3] < 1.0


def _reference(sc, sig):
    """solve_ivp (Radau, rtol 1e-11) of the PMSM dq equations (2.x of the seed: L_d i_d' = u_d −
    R i_d + ω L_q i_q, L_q i_q' = u_q − R i_q − ω (L_d i_d + ψ)) at the imposed constant speed
    under the bench's held αβ voltages, with the filter T_f y' = i_ab − y on αβ (the filter is
    linear and per phase, so on αβ as on abc). Returns the true and filtered αβ current at t_k
    and max|ï| (A/s²) within the periods (second differences on 32 steps per period)."""
    p = machine_params(sc)
    rs = sig["rotor_state"]
    th0, w = p.n_p * rs["position"][0], p.n_p * rs["velocity"][0]
    u_ab = np.column_stack([sig["u_s_ab_applied"]["x"], sig["u_s_ab_applied"]["y"]])
    T_f = sc.sensor.filter_time_constant

    def i_ab(t, x):
        th = th0 + w * t
        c, s = np.cos(th), np.sin(th)
        return np.array([c * x[0] - s * x[1], s * x[0] + c * x[1]])

    def f(t, x, u):
        th = th0 + w * t
        c, s = math.cos(th), math.sin(th)
        u_d, u_q = c * u[0] + s * u[1], -s * u[0] + c * u[1]
        di_d = (u_d - p.R_s * x[0] + w * p.L_q * x[1]) / p.L_d
        di_q = (u_q - p.R_s * x[1] - w * (p.L_d * x[0] + p.psi_pm)) / p.L_q
        i = i_ab(t, x)
        return [di_d, di_q, (i[0] - x[2]) / T_f, (i[1] - x[3]) / T_f]

    i0 = np.asarray(abc_to_ab([sig["i_s_abc"][k][0] for k in ("x", "y", "z")]))
    c0, s0 = math.cos(th0), math.sin(th0)
    x = np.array([c0 * i0[0] + s0 * i0[1], -s0 * i0[0] + c0 * i0[1], i0[0], i0[1]])
    true, filt, curv = [i0.copy()], [i0.copy()], 0.0
    for k in range(len(u_ab) - 1):
        t = np.linspace(k * T_S, (k + 1) * T_S, 33)
        r = solve_ivp(f, (t[0], t[-1]), x, method="Radau", rtol=1e-11, atol=1e-12, t_eval=t,
                      args=(u_ab[k],))
        x = r.y[:, -1]
        fine = i_ab(t, r.y)
        curv = max(curv, float(np.max(np.abs(np.diff(fine, 2, axis=1)))) / (t[1] - t[0]) ** 2)
        true.append(fine[:, -1])
        filt.append(x[2:].copy())
    return np.array(true), np.array(filt), curv


def _openloop_run(rpm, u_q):
    sc = scenario.validate(dict(
        name="mf", T_s=T_S, duration=0.004, inverter={"limit": "circle", "u_max": 400.0,
                                                      "hold": "ab"},
        load={"mode": "speed", "speed_rpm": rpm}, sensor={"filter_time_constant": T_F},
        controller={"type": "openloop", "openloop": {"frame": "dq", "u_1": 0.0,
                                                    "u_2": [[0.0, 0.0], [0.001, u_q]]}}))
    col = SignalCollector(sc)
    run(sc, sink=col)
    return sc, col.signals()


def _abc(sig, topic):
    return np.column_stack([sig[topic][k] for k in ("x", "y", "z")])


@pytest.mark.parametrize("rpm, u_q", [(0, 40.0), (2000, 230.0)])
def test_bench_filter_matches_solve_ivp_of_plant_and_filter(rpm, u_q):
    """A q voltage step at standstill and at 2000 rpm (the αβ current rotates at 628 rad/s):
    the measured phase currents equal the filtered currents of the independent integration within
    min(T_s²/8, T_s T_f/2)·max|ï| (the stated bound, max|ï| of the reference within the periods),
    and the unfiltered current is far off (the comparison sees the filter)."""
    sc, sig = _openloop_run(rpm, u_q)
    true, filt, curv = _reference(sc, sig)
    plant, meas = _abc(sig, "i_s_abc"), _abc(sig, "i_s_abc_meas")
    ref_t = np.array([ab_to_abc(v) for v in true])
    ref_f = np.array([ab_to_abc(v) for v in filt])
    assert np.max(np.abs(plant - ref_t)) < 1e-7 * max(1.0, np.max(np.abs(ref_t)))
    err = np.max(np.abs(meas - ref_f))
    assert err <= min(T_S ** 2 / 8, T_S * T_F / 2) * curv * 1.01 + 1e-7
    assert np.max(np.abs(plant - ref_f)) > 20 * err


def _pi_run(scale=1.0, T_f=T_F, duration=0.008, u_max=220.0):
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml",
                       [f"sensor.filter_time_constant={T_f}", f"duration={duration}",
                        f"controller.scale.L_d={scale}", f"controller.scale.L_q={scale}",
                        f"inverter.u_max={u_max}"])
    col = SignalCollector(sc)
    run(sc, sink=col)
    sig = col.signals()
    k0 = int(np.argmax(np.asarray(sig["i_s_dq_ref"]["y"]) > 0.0))
    return sc, sig, k0


def test_pi_step_with_the_filter_agrees_with_the_analysis():
    """Fig. 2.8 a with T_f = 23 µs: the measured i_q (controller's input) follows the analysis'
    filtered loop pi_closed_loop(T_f) (ZOH discretization of 1/((Ls+R)(T_f s+1)), exact for the
    held voltage) sample by sample within the first-order-hold error (1e-3 of the step); the
    plant's i_q equals that response times P(z)/P_f(z) (unfiltered over filtered plant)."""
    from scipy.signal import cont2discrete, lfilter
    sc, sig, k0 = _pi_run()
    p = machine_params(sc)
    R, L = p.R_s, p.L_q
    num, den = pi_loop.pi_closed_loop(T_S, R, L, L, plant="exact", T_f=T_F)
    n = len(sig["i_s_dq"]["y"]) - k0
    y_meas = pi_loop.step_response(num, den, n)
    step = sig["i_s_dq_ref"]["y"][k0]
    bench_meas = np.asarray(sig["i_s_dq_meas"]["y"][k0:]) / step
    bench_true = np.asarray(sig["i_s_dq"]["y"][k0:]) / step
    np.testing.assert_allclose(bench_meas, y_meas, rtol=0, atol=1e-3)
    nP, dP, _ = cont2discrete(([1.0], [L, R]), T_S, method="zoh")
    nF, dF, _ = cont2discrete(([1.0], np.polymul([L, R], [T_F, 1.0])), T_S, method="zoh")
    nP, nF = np.trim_zeros(np.ravel(nP), "f"), np.trim_zeros(np.ravel(nF), "f")
    y_true = lfilter(np.polymul(nP, dF), np.polymul(dP, nF), y_meas)  # proper: deg 2 / deg 2
    np.testing.assert_allclose(bench_true, y_true, rtol=0, atol=1e-3)
    # the analysis row of the scenario uses the filter
    over = analysis_summary(sc)["pi_overshoot_pct"]
    assert over == pytest.approx(100 * (np.max(y_meas) - 1), abs=1e-9)
    assert 100 * (np.max(bench_meas) - 1) == pytest.approx(over, abs=0.1)
    assert 39.0 < over < 41.5  # the seed's 40.4 % (that is what T_f = 23 µs was chosen for)


def _envelope_ratio(sig, k0, a, b, w=20):
    e = np.abs(np.asarray(sig["i_s_dq"]["y"][k0:]) - sig["i_s_dq_ref"]["y"][k0])
    return np.max(e[b:b + w]) / np.max(e[a:a + w])


@pytest.mark.parametrize("scale, T_f", [(3.2, T_F), (3.2, 0.0), (2.8, T_F)])
def test_the_filter_moves_the_bench_pi_stability_limit_as_the_analysis_says(scale, T_f):
    """L̂ = 3.2 L is stable without the filter (largest pole 0.955) and grows with T_f = 23 µs
    (1.014: the analysis limit moves from 3.52 L to 3.07 L); L̂ = 2.8 L decays (0.969). The
    bench's oscillation grows or decays over 100 periods as the analysis' largest pole to the
    100th power (voltage limit lifted: the linear loop of the analysis)."""
    sc, sig, k0 = _pi_run(scale, T_f=T_f, duration=0.02, u_max=1e6)
    p = machine_params(sc)
    r = np.max(np.abs(pi_loop.closed_loop_poles(T_S, p.R_s, p.L_q, scale * p.L_q,
                                                plant="exact", T_f=T_f)))
    assert (r > 1.0) == (T_f > 0 and scale > 3.1)
    assert math.log(_envelope_ratio(sig, k0, 60, 160)) == pytest.approx(100 * math.log(r),
                                                                         rel=0.1)
    limit = analysis_summary(sc)["pi_stability_limit"]
    assert limit == pytest.approx(pi_loop.stability_limit(T_S, p.R_s, p.L_q, plant="exact",
                                                          T_f=T_f), rel=1e-9)
    assert (limit < 3.2) == (T_f > 0)


def test_off_is_the_sensor_of_today():
    """T_f = 0 builds no filter, and a sensor given T_f = 0 samples bit for bit as one without
    the argument (noise, quantization, delay on)."""
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml")
    assert sc.sensor.filter_time_constant == 0.0
    assert SensorStage(sc, np.random.default_rng(1)).current.filter is None
    kw = dict(noise_std=0.05, lsb=0.01, extra_delay=2)
    a = CurrentSensor(T_S, rng=np.random.default_rng(7), **kw)
    b = CurrentSensor(T_S, rng=np.random.default_rng(7), filter_time_constant=0.0, **kw)
    x = np.random.default_rng(3).normal(size=(50, 3))
    for v in x:
        assert a.sample(v).tobytes() == b.sample(v).tobytes()


def _bag(d):
    return (d / "bag" / "bag_0.mcap").read_bytes()


def test_filter_runs_are_deterministic_and_the_graph_equals_in_process(tmp_path):
    """With the filter and a noisy quantizing A/D: two in-process runs and a multi-process graph
    run give the same bag bytes, and the filter changed the bag."""
    args = ["--set", "duration=0.004", "--set", f"sensor.filter_time_constant={T_F}",
            "--set", "sensor.noise_std=0.02", "--set", "sensor.lsb=0.01"]
    scen = SCENARIOS / "fig2_8a_pi_nominal.yaml"
    for name, extra in (("ip1", ["--in-process"]), ("ip2", ["--in-process"]), ("mp", [])):
        run_cli("run", scen, "--out", tmp_path / name, *args, *extra)
    run_cli("run", scen, "--out", tmp_path / "off", *args[:2], *args[4:], "--in-process")
    assert _bag(tmp_path / "ip1") == _bag(tmp_path / "ip2") == _bag(tmp_path / "mp")
    assert _bag(tmp_path / "ip1") != _bag(tmp_path / "off")


@pytest.mark.parametrize("value", ["-1e-6", "nan", "inf", "7e-4", "abc"])
def test_bad_filter_time_constant_exits_2_naming_the_field(tmp_path, value):
    """Negative, non-finite, above 10 T_s (625 µs: the corner would lie 63 times below the
    sampling frequency, a lag in the loop rather than an anti-aliasing filter), not a number."""
    proc = run_cli("run", SCENARIOS / "fig2_8a_pi_nominal.yaml", "--out", tmp_path / "o",
                   "--in-process", "--set", f"sensor.filter_time_constant={value}", check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "sensor.filter_time_constant" in lines[0]
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()


def test_filter_rejects_bad_time_constants():
    for bad in (-1.0, float("nan"), float("inf"), True):
        with pytest.raises(ValueError, match="^filter_time_constant"):
            CurrentSensor(T_S, filter_time_constant=bad)
    with pytest.raises(ValueError, match="^filter_time_constant"):
        FirstOrderHoldFilter(T_S, 0.0)


def test_a_variant_ratio_is_to_the_variant_of_the_bases_other_side():
    """The filtered Fig. 4.12 (b) compares with the filtered (a): its reaction ratio is its own
    reaction over that variant's; a ratio to the unfiltered (a) is refused, naming the field.
    (The ping-amplitude runs that (b)'s row is evaluated over are loaded too.)"""
    from drive_ros import report
    names = ("fig4_12a_conv_ping", "fig4_12b_mixed_ping", "fig4_12a_conv_ping_meas_filter",
             "fig4_12b_mixed_ping_meas_filter", "fig4_12a_conv_ping_0_25A",
             "fig4_12b_mixed_ping_0_25A", "fig4_12a_conv_ping_1_0A", "fig4_12b_mixed_ping_1_0A")
    scs = [scenario.load(SCENARIOS / f"{n}.yaml") for n in names]
    report.check_seed_values(scs)
    res = {sc.name: {"summary": {"ping": {"u_q_reaction_fraction": v}}}
           for sc, v in zip(scs, (0.4, 0.24, 0.5, 0.2, 0.2, 0.12, 0.8, 0.48))}
    rows = {r["scenario"]: r for r in report.comparisons(scs, res)}
    assert rows["fig4_12b_mixed_ping_meas_filter"]["ours"] == pytest.approx(0.2 / 0.5)
    assert rows["fig4_12b_mixed_ping"]["ours"] == pytest.approx(0.24 / 0.4)
    scs[3].seed_values["ping.u_q_reaction_fraction"]["relative_to"] = "fig4_12a_conv_ping"
    with pytest.raises(scenario.ScenarioError,
                       match=r"fig4_12b_mixed_ping_meas_filter: seed_values\..*relative_to"):
        report.check_seed_values(scs)
