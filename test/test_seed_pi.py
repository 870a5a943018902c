"""Section 2.7 reproduced through the bench (stepper = graph, see test_graph): PI tuned by the
symmetric optimum, and its 2DoF variant, against the discrete closed loop (2.37).

Recomputed: the seed's measured 40.4 % overshoot and "stability limit Δ = 1.7" do not follow from
(2.37); these tests check what the equations give (≈31 %, limit L̂ = 3.5 L).
"""
from __future__ import annotations

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.analysis.pi_loop import pi_closed_loop, stability_limit, step_response
from drive_ros.core.metrics import step_metrics
from drive_ros.core.stepper import SignalCollector, run

from conftest import SCENARIOS

Q_AXIS = dict(T_s=62.5e-6, R=0.92, L=7.2e-3)


def simulate(name: str, *overrides) -> tuple[dict, dict]:
    sc = scenario.load(SCENARIOS / f"{name}.yaml", list(overrides))
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    return sc, collect.signals()


def q_step(sig) -> tuple[np.ndarray, int, float]:
    """True i_q from the sample of the reference step on, the step index and height."""
    ref = sig["i_s_dq_ref"]["y"]
    k0 = int(np.flatnonzero(np.diff(ref))[0] + 1)
    return sig["i_s_dq"]["y"][k0:], k0, float(ref[-1] - ref[k0 - 1])


@pytest.mark.parametrize("name, ratio", [("fig2_8a_pi_nominal", 1.0), ("fig2_8b_pi_L_double", 2.0),
                                         ("fig2_8c_pi_L_half", 0.5)])
def test_pi_step_matches_discrete_closed_loop_2_37(name, ratio):
    """Every sample within 1 % of the step height of the analytical closed loop."""
    sc, sig = simulate(name)
    y, _, height = q_step(sig)
    num, den = pi_closed_loop(**Q_AXIS, L_hat=ratio * Q_AXIS["L"], plant="exact")
    y_tf = height * step_response(num, den, len(y))
    assert np.max(np.abs(y - y_tf)) < 0.01 * height


def _metrics(name):
    sc, sig = simulate(name)
    y, k0, height = q_step(sig)
    t = np.arange(len(y)) * sc.T_s
    return step_metrics(t, y, 0.0, y_final=height)


def test_pi_nominal_overshoot_is_31_percent_not_the_measured_40():
    m = _metrics("fig2_8a_pi_nominal")
    assert m["overshoot"] == pytest.approx(31.1, abs=0.5)


def test_pi_overestimated_inductance_oscillates_more_underestimated_is_slower():
    nominal, double, half = (_metrics(n) for n in
                             ("fig2_8a_pi_nominal", "fig2_8b_pi_L_double", "fig2_8c_pi_L_half"))
    assert double["overshoot"] > nominal["overshoot"] + 15
    assert half["rise_time"] > 1.8 * nominal["rise_time"]
    assert half["settling_time"] > 1.8 * nominal["settling_time"]  # seed: settling time doubled


def test_pi_stability_limit_by_simulation_matches_analysis():
    """Analysis: L̂/L = 3.5 (R = 0: exactly 7/2). Simulation: a small step (linear range)
    decays at 3.3 L and grows at 3.7 L."""
    limit = stability_limit(**Q_AXIS, plant="exact")
    assert limit == pytest.approx(3.52, abs=0.02)

    def envelope(ratio):
        _, sig = simulate("fig2_8a_pi_nominal", f"controller.scale.L_q={ratio}",
                          "references.i_q=[[0,0],[0.002,0.05]]", "duration=0.01")
        y, _, h = q_step(sig)
        e = np.abs(y - h)
        n = len(e) // 4
        return e[n:2 * n].max(), e[-n:].max()

    early, late = envelope(limit - 0.2)
    assert late < 0.5 * early
    early, late = envelope(limit + 0.2)
    assert late > 2 * early


def test_2dof_nominal_is_fast_without_overshoot_and_inherits_the_pi_sensitivity():
    pi, dof = _metrics("fig2_8a_pi_nominal"), _metrics("fig2_9a_2dof_nominal")
    assert dof["overshoot"] < 5 and dof["rise_time"] < 0.5 * pi["rise_time"]
    assert _metrics("fig2_9b_2dof_L_double")["overshoot"] > 50  # oscillation, as seed Fig. 2.9b


def test_pi_ripple_at_2000_rpm_is_at_six_times_the_electrical_frequency():
    """Fig. 2.8 (d): flux harmonics give a 600 Hz current ripple at 2000 rpm (100 Hz electrical)."""
    sc, sig = simulate("fig2_8d_pi_2000rpm_harmonics")
    t = sig["i_s_dq"]["t"] / 1e9
    i_q = sig["i_s_dq"]["y"][t >= 0.01]
    spec = np.abs(np.fft.rfft(i_q - i_q.mean()))
    f = np.fft.rfftfreq(len(i_q), sc.T_s)
    assert f[np.argmax(spec)] == pytest.approx(600.0, abs=1.0 / (len(i_q) * sc.T_s) + 1)


def test_every_scenario_file_is_valid_and_names_its_figure():
    files = sorted(SCENARIOS.glob("*.yaml"))
    assert len(files) >= 9
    for p in files:
        sc = scenario.load(p)
        assert sc.name == p.stem
        assert sc.reproduces and sc.seed_reports, p.name


def _ripple(sig, t_from):
    t = sig["i_s_dq"]["t"] / 1e9
    tail = t >= t_from
    return np.std(sig["i_s_dq"]["y"][tail]), np.std(sig["i_s_dq"]["x"][tail])


def test_2dof_harmonic_ripple_is_that_of_the_sole_pi():
    """Fig. 2.9 (d): "the disturbance response is identical to the sole PI controller"."""
    _, pi = simulate("fig2_8d_pi_2000rpm_harmonics")
    _, dof = simulate("fig2_9d_2dof_2000rpm_harmonics")
    rq_pi, rd_pi = _ripple(pi, 0.015)
    rq_dof, rd_dof = _ripple(dof, 0.015)
    assert rq_dof == pytest.approx(rq_pi, rel=0.05) and rd_dof == pytest.approx(rd_pi, rel=0.05)
    # the calibration of the harmonic amplitudes (scenario file): seed 140 mA q, 50 mA d
    assert rq_pi == pytest.approx(0.140, rel=0.05) and rd_pi == pytest.approx(0.050, rel=0.1)
