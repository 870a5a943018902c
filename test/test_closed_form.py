"""Closed forms of the seed's equations for a scenario (``metrics.analysis``) and the one plant
discretization of ``drive-ros analyze``: checked against closed forms and the bench itself."""
from __future__ import annotations

import json

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.model import Scenario
from drive_ros.core.analysis import deadbeat_loop as dl
from drive_ros.core.analysis import pi_loop
from drive_ros.core.analysis.closed_form import analysis_summary
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import field_weakening_summary, step_summary

from conftest import SCENARIOS, run_cli

T_S, R, L = 62.5e-6, 0.92, 7.2e-3


def test_printed_2_37_loses_stability_at_seven_halves_without_resistance():
    """(2.37) with R = 0: 32z³ − 64z² + (32 + 9r)z − 8r; the root pair crosses |z| = 1 at
    r = 7/2."""
    assert pi_loop.stability_limit_2_37(T_S, 0.0, L) == pytest.approx(3.5, abs=1e-8)
    assert pi_loop.stability_limit_2_37(T_S, R, L) == pytest.approx(3.50, abs=0.01)


@pytest.mark.parametrize("q", [1.0, 0.5, 0.25])
def test_exact_and_euler_deadbeat_limits_agree_without_resistance(q):
    """With R = 0 the exact plant equals the Euler plant (a = 1, b = T_s/L), and without the
    estimator the limit is 1 + 1/q (section 4.1.3); with R they differ by less than 0.5 %."""
    for plant in ("exact", "euler"):
        assert dl.stability_limit("L_hat_over_L", T_S, 0.0, L, q=q, plant=plant) == \
            pytest.approx(1.0 + 1.0 / q, abs=1e-6)
    ex, eu = (dl.stability_limit("L_hat_over_L", T_S, R, L, q=q, estimator=True, T_LP=3 * T_S,
                                 plant=p) for p in ("exact", "euler"))
    assert ex != eu and abs(ex / eu - 1.0) < 0.005


def test_analysis_overshoot_is_the_benchs_and_the_limits_are_the_analysis():
    """The PI overshoot of the exact closed loop equals the bench's step to 0.05 % (the bench
    integrates the same plant); the limits are those of the analysis functions."""
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml")
    a = analysis_summary(sc)
    col = SignalCollector(sc)
    run(sc, sink=col)
    bench = step_summary(sc, col.signals())["overshoot"]
    assert a["pi_overshoot_pct"] == pytest.approx(bench, abs=0.05)
    assert a["pi_stability_limit"] == pytest.approx(3.52, abs=0.005)
    assert a["pi_stability_limit_euler"] == pytest.approx(3.50, abs=0.01)
    assert a["rated_copper_loss_W"] == pytest.approx(1.5 * 0.92 * (10.5 / (4.5 * 0.334)) ** 2)


def test_analysis_of_a_deadbeat_scenario_follows_its_q_and_estimator():
    sc = scenario.load(SCENARIOS / "fig4_10b_mixed_L_1_7_fast_est.yaml")
    a = analysis_summary(sc)
    assert a["deadbeat_stability_limit_euler"] == pytest.approx(
        dl.stability_limit("L_hat_over_L", T_S, R, L, q=0.5, estimator=True, T_LP=3 * T_S))
    assert a["deadbeat_stability_limit"] == pytest.approx(2.09, abs=0.01)
    assert a["deadbeat_stability_limit_no_estimator"] == pytest.approx(3.0, abs=0.03)  # 1 + 1/q
    assert "error" in analysis_summary(scenario.load(
        SCENARIOS / "fig4_15a_synrm_iq_step_0rpm_id0.yaml"))


def test_im_closed_forms():
    a = analysis_summary(scenario.load(SCENARIOS / "fig6_5a_im_dynamic_torque_step_1_0Nm.yaml"))
    assert a["im_psi_opt_Vs"] == pytest.approx(0.477, abs=1e-3)   # (6.12), 0 rpm, 1 N·m
    assert a["im_t_s_rated_s"] == pytest.approx(0.0987, abs=1e-4)
    assert 0 < a["im_efficiency_10pct_rated_flux_pct"] < a["im_efficiency_10pct_opt_flux_pct"] < 100


def test_field_weakening_summary_against_a_closed_form():
    """i_d dips as a triangle of depth 2 A and 10 periods base below its final −1 A: it is more
    than 0.1 A below for the 9 periods where the triangle exceeds 0.1 A."""
    T_s = 1e-4
    i_d = -1.0 - np.concatenate([np.zeros(20), 2.0 * (1 - np.abs(np.arange(-5, 6)) / 5.5),
                                 np.zeros(20)])
    sig = {"i_s_dq": {"t": np.arange(i_d.size), "x": i_d}}
    fw = field_weakening_summary(Scenario(T_s=T_s), sig)
    assert fw["i_d_final_A"] == -1.0
    assert fw["depth_A"] == pytest.approx(2.0 * (1 - 0 / 5.5))
    assert fw["duration_s"] == pytest.approx(np.count_nonzero(
        2.0 * (1 - np.abs(np.arange(-5, 6)) / 5.5) > 0.1) * T_s)


def test_analyze_uses_the_exact_plant_for_both_laws_and_says_so():
    pi = json.loads(run_cli("analyze", "pi").stdout)
    db = json.loads(run_cli("analyze", "deadbeat", "--q", "1", "--T-LP", "fast").stdout)
    for out in (pi, db):
        assert out["plant_discretization"].startswith("exact")
    assert pi["stability_limit_L_hat_over_L"] == pytest.approx(
        pi_loop.stability_limit(T_S, R, L, plant="exact"))
    assert pi["stability_limit_euler"] == pytest.approx(pi_loop.stability_limit(T_S, R, L))
    assert db["stability_limit_L_hat_over_L"] == pytest.approx(dl.stability_limit(
        "L_hat_over_L", T_S, R, L, q=1.0, estimator=True, T_LP=3 * T_S, plant="exact"))
    assert db["stability_limit_euler"] == pytest.approx(1.75, abs=0.005)
    num, den = dl.deadbeat_tf(T_S, R, L, R, L, 1.0, True, 3 * T_S, plant="exact")
    assert db["step_response"][:20] == pytest.approx(
        pi_loop.step_response(num, den, 20).tolist(), abs=1e-12)


def test_pi_loop_with_a_measurement_filter_is_an_independent_simulation():
    """PI (symmetric optimum, backward-Euler integrator) on the RL plant seen through a
    first-order filter T_f: the transfer function's step response equals a direct simulation of
    the continuous plant + filter (matrix exponential of the augmented system) with the
    controller's difference equations and the two-step delay."""
    from scipy.linalg import expm

    from drive_ros.core.control.pi import PITuning

    T_f = 23e-6
    num, den = pi_loop.pi_closed_loop(T_S, R, L, L, plant="exact", T_f=T_f)
    y_tf = pi_loop.step_response(num, den, 200)
    A = np.array([[-R / L, 0.0, 1.0 / L], [1.0 / T_f, -1.0 / T_f, 0.0], [0.0, 0.0, 0.0]])
    Phi = expm(A * T_S)                      # states i, i_f and the held voltage
    tun = PITuning.symmetric_optimum(L, L, T_S)
    V_R, T_n = tun.V_R[0], tun.T_n
    x, integ, y = np.zeros(3), 0.0, []
    for _ in range(200):
        y.append(x[1])                       # the sample of the filtered current at t_k
        e = 1.0 - x[1]
        integ += T_S / T_n * e
        u_next = V_R * (e + integ)           # u[k+1], computed from the sample of t_k
        x = Phi @ x                          # [t_k, t_k+1) under u[k], computed at t_k-1
        x[2] = u_next
    np.testing.assert_allclose(y_tf, y, atol=1e-9)
    assert 100 * (y_tf.max() - 1) > 35.0 > 31.1    # the filter's lag raises the overshoot
    with pytest.raises(ValueError, match="T_f"):
        pi_loop.pi_closed_loop(T_S, R, L, L, plant="euler", T_f=T_f)
