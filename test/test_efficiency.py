"""IM efficiency optimizer (seed chapter 6): loss model, steady-state optimum, Euler–Lagrange BVP,
the real-time approximation and the per-period optimizer, Table B.2 (drive_ros.core.im.TABLE_B2).

Reference numbers (recomputed from the seed's equations): ψ_opt(0 rpm, 1 N·m) ≈ 0.477 Vs;
at 10 % of the rated 7.4 N·m and 2840 rpm η ≈ 63 % at 0.9 Vs and ≈ 87 % at ψ_opt ≈ 0.33 Vs;
√(k3/k1) ≈ 0.099 s at 2840 rpm.
"""
from __future__ import annotations

import math
import timeit

import numpy as np
import pytest

from drive_ros.core import efficiency as E
from drive_ros.core.im import RPM, TABLE_B2 as P

W_RATED = P.omega_rated
K_RATED = E.loss_coefficients(P, W_RATED)
# Fig. 6.2 cases at rated speed, λ = 200 1/s: (m0, m1) and the bounds asserted on the approximation
# (max flux error vs the BVP, Vs; loss-energy excess over the BVP, relative); measured values in the
# module docstring of drive_ros.core.efficiency.
FIG_6_2 = [((0.0, 7.4), 0.11, 0.01),          # 0 → rated: 0.2 → 0.9 Vs (end value clipped)
           ((7.4, 0.37), 0.035, 0.005),        # rated → 5 %: 0.9 → 0.235 Vs
           ((-3.7, 7.4), 0.035, 0.001)]        # −half → rated: 0.743 → 0.9 Vs (clipped)


def _fig_6_2(m0, m1):
    """BVP, approximation and steady-state criterion on a common fine grid."""
    psi0, psi_end = float(E.psi_sat(P, m0, W_RATED)), float(E.psi_sat(P, m1, W_RATED))
    bvp = E.solve_flux_bvp(K_RATED, psi0, psi_end, m0, m1)
    t = np.linspace(0.0, bvp.T, 100001)
    tau, _ = E.torque_trajectory(t, m0, m1)
    plan = E.plan_flux(K_RATED, psi0, m0, m1, float(E.psi_max(P, W_RATED)))
    return psi0, psi_end, bvp, t, tau, plan


# --- loss model ---------------------------------------------------------------------------------

def test_loss_coefficients_and_time_constant():
    k = K_RATED
    assert k.eta == pytest.approx(P.R_r / P.L_r)
    assert k.t_s == pytest.approx(0.0987, abs=5e-4)                    # recomputed: ≈ 0.099 s
    k0 = E.loss_coefficients(P, 0.0)
    assert (k0.k2, k0.k3, k0.k4) == (k.k2, k.k3, k.k4)                # only k1 depends on speed
    assert k0.k1 == pytest.approx(P.R_s / P.L_m ** 2)


def test_loss_forms_6_8_and_6_17_agree():
    rng = np.random.default_rng(1)
    psi = rng.uniform(0.2, 1.0, 200)
    dpsi = rng.uniform(-20.0, 20.0, 200)
    tau = rng.uniform(-8.0, 8.0, 200)
    omega = rng.uniform(-2 * W_RATED, 2 * W_RATED, 200)
    i_sd, i_sq = E.flat_currents(P, psi, dpsi, tau)
    split = E.controllable_losses(P, i_sd, i_sq, psi, omega)
    # (6.8) as printed, in currents and flux
    R_sig = P.R_s + P.R_r * P.L_m ** 2 / P.L_r ** 2
    p68 = (1.5 * R_sig * i_sd ** 2 - 3 * P.R_r * P.L_m / P.L_r ** 2 * psi * i_sd
           + 1.5 * R_sig * i_sq ** 2
           + 1.5 * (P.R_r / P.L_r ** 2 + P.n_p ** 2 * omega ** 2 * P.L_m ** 2
                    / (P.R_fe * P.L_r ** 2)) * psi ** 2)
    p617 = np.array([E.loss_coefficients(P, w).power(p, d, t)
                     for p, d, t, w in zip(psi, dpsi, tau, omega)])
    np.testing.assert_allclose(split.total, p68, rtol=1e-12)
    np.testing.assert_allclose(split.total, p617, rtol=1e-12)
    # the split itself: stator copper from the currents, iron from the speed
    np.testing.assert_allclose(split.stator_cu, 1.5 * P.R_s * (i_sd ** 2 + i_sq ** 2))
    assert np.all(split.rotor_cu >= 0) and np.all(split.iron >= 0)
    # torque of the flat currents is τ (6.9)
    np.testing.assert_allclose(1.5 * P.n_p * P.L_m / P.L_r * psi * i_sq, tau, rtol=1e-12)


# --- steady state -------------------------------------------------------------------------------

def test_psi_opt_at_standstill_1nm():
    psi = float(E.psi_opt(P, 1.0, 0.0))
    assert psi == pytest.approx(0.477, abs=1e-3)                        # seed 6.3.1: 0.47 Vs
    # (6.12) as printed
    w = 0.0
    inner = math.sqrt((P.R_s * P.L_r ** 2 + P.R_r * P.L_m ** 2)
                      / (P.R_s * P.L_r ** 2 + P.L_m ** 4 * P.n_p ** 2 * w ** 2 / P.R_fe))
    assert psi == pytest.approx(math.sqrt(1.0 * 2 / 3 * P.L_r / P.n_p * inner), rel=1e-12)


def test_psi_opt_minimizes_steady_state_loss():
    for tau, w in [(1.0, 0.0), (0.74, W_RATED), (3.7, 1000 * RPM)]:
        k = E.loss_coefficients(P, w)
        psi = float(E.psi_opt(P, tau, w))
        grid = np.linspace(0.5 * psi, 1.5 * psi, 1001)
        assert grid[np.argmin(k.power(grid, 0.0, tau))] == pytest.approx(psi, abs=1.5e-3 * psi)


def test_fig_6_1_efficiency_10_percent_load_rated_speed():
    assert P.tau_rated == 7.4                                           # 1 N·m = 13.5 % (6.3.1)
    tau = 0.1 * P.tau_rated
    psi = float(E.psi_opt(P, tau, W_RATED))
    assert psi == pytest.approx(0.33, abs=5e-3)
    eta_rated = float(E.efficiency(P, 0.9, tau, W_RATED))
    eta_opt = float(E.efficiency(P, psi, tau, W_RATED))
    assert eta_rated == pytest.approx(0.634, abs=0.005)                 # seed: about 60 %
    assert eta_opt == pytest.approx(0.866, abs=0.005)                   # seed: about 90 %
    # rated torque at rated speed: the optimum lies above rated flux, (6.13) clips it to 0.9 Vs
    assert float(E.psi_opt(P, P.tau_rated, W_RATED)) == pytest.approx(1.051, abs=1e-3)
    assert float(E.psi_sat(P, P.tau_rated, W_RATED)) == 0.9


def test_efficiency_generating():
    tau, w, psi = -2.0, W_RATED, 0.6
    p_loss = E.loss_coefficients(P, w).power(psi, 0.0, tau)
    assert float(E.efficiency(P, psi, tau, w)) == pytest.approx(1 - p_loss / (2.0 * w))


def test_flux_limits_6_13_and_flux_weakening():
    assert float(E.psi_sat(P, 0.0, 0.0)) == E.PSI_MIN
    assert float(E.psi_sat(P, 50.0, 0.0)) == P.psi_rated
    assert float(E.psi_max(P, -W_RATED)) == P.psi_rated
    assert float(E.psi_max(P, 2 * W_RATED)) == pytest.approx(0.45)
    assert float(E.psi_sat(P, 50.0, 2 * W_RATED)) == pytest.approx(0.45)
    assert float(E.psi_sat(P, 0.0, 10 * W_RATED)) == pytest.approx(0.09)   # voltage limit wins


# --- Euler–Lagrange BVP and the approximation -----------------------------------------------------

def test_remainder_matches_F30_expansion_and_derivative():
    k, lam, t = K_RATED, 200.0, 0.05
    for f0, f1, m0, m1, mu in [(0.2, 1.05, 0.0, 7.4, 30.0), (0.9, 0.235, 7.4, 0.37, 12.0),
                               (0.743, 1.05, -3.7, 7.4, 150.0)]:
        d, x = f0 - f1, math.exp(-mu * t)
        f30 = (x * f1 ** 3 * d * (4 * k.k1 - k.k3 * mu ** 2)
               + x ** 2 * f1 ** 2 * d ** 2 * (6 * k.k1 - 3 * k.k3 * mu ** 2)
               + x ** 3 * f1 * d ** 3 * (4 * k.k1 - 3 * k.k3 * mu ** 2)
               + x ** 4 * d ** 4 * (k.k1 - k.k3 * mu ** 2)
               + k.k1 * f1 ** 4 - k.k4 * (m0 + (m1 - m0) * (1 - math.exp(-lam * t))) ** 2)
        e, de = E.remainder(k, mu, t, f0, f1, m0, m1, lam)
        assert e == pytest.approx(f30, rel=1e-10, abs=1e-10)
        h = 1e-5 * mu
        num = (E.remainder(k, mu + h, t, f0, f1, m0, m1, lam)[0]
               - E.remainder(k, mu - h, t, f0, f1, m0, m1, lam)[0]) / (2 * h)
        assert de == pytest.approx(num, rel=1e-6)


def test_zero_torque_eigenvalue_F34():
    mu, n = E.solve_mu(K_RATED, 0.9, 0.0, 0.0, 0.0)
    assert mu == pytest.approx(math.sqrt(K_RATED.k1 / K_RATED.k3), rel=1e-8)
    assert n <= 10


@pytest.mark.parametrize("case", FIG_6_2, ids=["0_to_rated", "rated_to_5pct", "mhalf_to_rated"])
def test_bvp_satisfies_euler_lagrange_and_boundaries(case):
    (m0, m1), _, _ = case
    psi0, psi_end, bvp, t, tau, _ = _fig_6_2(m0, m1)
    psi, dpsi, ddpsi = bvp(t)
    assert psi[0] == pytest.approx(psi0, abs=1e-12)
    assert psi[-1] == pytest.approx(psi_end, abs=1e-12)
    free = t <= bvp.t_free
    res = K_RATED.k1 * psi ** 4 - K_RATED.k3 * psi ** 3 * ddpsi - K_RATED.k4 * tau ** 2
    scale = K_RATED.k4 * max(m0 * m0, m1 * m1)
    assert np.max(np.abs(res[free])) < 1e-5 * scale
    # ψ' is the derivative of ψ
    np.testing.assert_allclose(np.gradient(psi[free], t[free]), dpsi[free], atol=2e-3)
    if bvp.t_entry is not None:                         # the 0.9 Vs limit as a state constraint
        _, dpsi_e, _ = bvp(bvp.t_entry)
        assert abs(float(dpsi_e)) < 1e-9
        assert np.max(psi) <= P.psi_rated + 1e-9
        on = t >= bvp.t_entry                           # multiplier of the active upper limit ≥ 0
        assert np.all(K_RATED.k4 * tau[on] ** 2 / psi_end ** 3 - K_RATED.k1 * psi_end >= 0)
    else:
        assert bvp.T == pytest.approx(E.default_horizon(K_RATED, 200.0))


@pytest.mark.parametrize("case", FIG_6_2, ids=["0_to_rated", "rated_to_5pct", "mhalf_to_rated"])
def test_approximation_close_to_bvp_and_better_than_steady_state(case):
    (m0, m1), err_max, excess_max = case
    psi0, _, bvp, t, tau, plan = _fig_6_2(m0, m1)
    psi_b, dpsi_b, _ = bvp(t)
    psi_a, dpsi_a = plan(t)
    psi_s, dpsi_s = E.steady_state_flux(K_RATED, t, m0, m1, float(E.psi_max(P, W_RATED)))
    assert psi_a[0] == psi0 and psi_s[0] == pytest.approx(psi0)
    j_b = E.loss_energy(K_RATED, t, psi_b, dpsi_b, tau)
    j_a = E.loss_energy(K_RATED, t, psi_a, dpsi_a, tau)
    j_s = E.loss_energy(K_RATED, t, psi_s, dpsi_s, tau)
    assert np.max(np.abs(psi_a - psi_b)) < err_max
    assert 0.0 < (j_a - j_b) / j_b < excess_max                 # the BVP is optimal
    assert j_a < j_s
    assert j_s > 1.1 * j_b
    assert plan.n_iter < 10


def test_newton_raphson_stays_in_bounds():
    for w in (0.0, W_RATED):
        k = E.loss_coefficients(P, w)
        for lam in (20.0, 50.0, 200.0, 1000.0):
            for psi0 in (0.2, 0.5, 0.9):
                for m0 in (-7.4, -1.0, 0.0, 3.7):
                    for m1 in (-7.4, 0.0, 0.5, 7.4):
                        plan = E.plan_flux(k, psi0, m0, m1, 0.9, lam)
                        assert k.eta <= plan.mu <= max(lam, k.eta)
                        assert plan.n_iter <= 10
                        mu1, _ = E.solve_mu(k, psi0, plan.f1, m0, m1, lam, max_iter=1)
                        assert mu1 - k.eta <= lam / 10 + 1e-12        # step limit
    # a root outside (η, λ) ends on the bound: slow transient, λ close to η
    mu, _ = E.solve_mu(K_RATED, 0.2, 1.05, 0.0, 7.4, lam=10.0)
    assert K_RATED.eta <= mu <= 10.0


# --- saturation law and the per-period optimizer ------------------------------------------------

def test_current_saturation_law_6_3_1():
    T_s, i_max = 125e-6, 7.0
    # unsaturated: the flux reference is reached and i_sd ≈ (6.16)
    psi, dpsi, tau = 0.5, 5.0, 2.0
    psi_ref = psi + dpsi * T_s
    cur = E.current_refs(P, psi, psi_ref, tau, T_s, i_max)
    assert not cur.d_limited and not cur.q_limited
    assert cur.psi_rd_next == pytest.approx(psi_ref, rel=1e-12)
    assert cur.i_sd == pytest.approx(E.flat_currents(P, psi, dpsi, tau)[0], rel=1e-3)
    # flux reference too fast: i_sd at its limit, the flux lags, i_sq rises and τ is still tracked
    psi_ref = psi + 100.0 * T_s
    cur = E.current_refs(P, psi, psi_ref, tau, T_s, i_max)
    i_sq_planned = E.flat_currents(P, psi_ref, 0.0, tau)[1]
    assert cur.d_limited and cur.i_sd == i_max and cur.psi_rd_next < psi_ref
    assert cur.i_sq > i_sq_planned
    assert 1.5 * P.n_p * P.L_m / P.L_r * cur.psi_rd_next * cur.i_sq == pytest.approx(tau)
    # i_sq has its own limit
    cur = E.current_refs(P, 0.2, 0.2, 7.4, T_s, i_max)
    assert cur.q_limited and cur.i_sq == i_max


def test_optimizer_modes_and_torque_trajectory():
    T_s, lam, w = 125e-6, 200.0, W_RATED
    outs = {}
    for mode in E.EfficiencyOptimizer.MODES:
        opt = E.EfficiencyOptimizer(P, T_s, mode, lam)
        psi, taus, psis = 0.2, [], []
        for _ in range(2400):                                     # 0.3 s, ideal flux tracking
            psi, tau, info = opt.step(psi, 7.4, w)
            taus.append(tau)
            psis.append(psi)
        outs[mode] = np.array(psis)
        t = T_s * np.arange(1, 2401)
        np.testing.assert_allclose(taus, E.torque_trajectory(t, 0.0, 7.4, lam)[0], atol=1e-12)
        assert info["psi_end"] == 0.9 and info["psi_max"] == 0.9
    assert np.all(outs["rated"] == 0.9)
    t = T_s * np.arange(1, 2401)
    np.testing.assert_allclose(outs["steady_state"],
                               E.psi_sat(P, E.torque_trajectory(t, 0.0, 7.4, lam)[0], w))
    dyn = outs["dynamic"]
    assert np.all(np.diff(dyn) >= 0) and dyn[-1] == pytest.approx(0.9, abs=1e-3)
    # the recomputed (closed-loop) flux stays near the one-shot open-loop plan
    plan = E.plan_flux(K_RATED, 0.2, 0.0, 7.4, 0.9, lam)
    assert np.max(np.abs(dyn - plan(t)[0])) < 0.05


def test_optimizer_step_info_and_validation():
    opt = E.EfficiencyOptimizer(P, mode="dynamic", tau0=1.0)
    psi_next, tau_next, info = opt.step(0.5, 1.0, 0.0)
    assert tau_next == 1.0 and psi_next < 0.5                     # 1 N·m at standstill: 0.477 Vs
    assert K_RATED.eta <= info["mu"] <= 200.0
    assert info["psi_end"] == pytest.approx(0.4768, abs=1e-4)
    assert set(info) >= {"mu", "n_iter", "psi_end", "i_sd", "i_sq", "d_limited", "q_limited"}
    _, tau_next, _ = opt.step(0.5, 3.0, 0.0, tau_now=2.0)
    assert tau_next == pytest.approx(3.0 - math.exp(-200.0 * 125e-6))
    with pytest.raises(ValueError, match="mode"):
        E.EfficiencyOptimizer(P, mode="fast")


def test_step_time_measured():
    """One dynamic step's median time (not asserted; seed: ≈ 10 % of 125 µs on a DSP)."""
    opt = E.EfficiencyOptimizer(P)
    opt.step(0.3, 7.4, W_RATED)
    runs = timeit.repeat(lambda: opt.step(0.3, 7.4, W_RATED), number=200, repeat=15)
    median_us = float(np.median(runs)) / 200 * 1e6
    print(f"EfficiencyOptimizer.step (dynamic): median {median_us:.1f} µs")
    assert math.isfinite(median_us)
