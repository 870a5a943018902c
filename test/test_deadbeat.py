"""Deadbeat current control of seed chapters 2.5, 3 and 4 (DeadbeatController), against a small
independent discrete plant written here.

Plant: Table B.1 (R = 0.92 Ω, L_d = 4.8 mH, L_q = 7.2 mH, ψ_PM = 0.334 Vs), T_s = 62.5 µs, the dq
model (2.8)/(2.9) with the back-EMF ``ω_el ψ_PM / L_q`` on the q axis (2.9 as printed drops the
1/L_q), held input over each period, either

- "exact": zero-order hold, ``exp`` per axis at speed 0 and ``scipy.linalg.expm`` of the augmented
  dq system at speed ≠ 0, or
- "euler": the Euler-forward model (2.32)/(4.2)–(4.4) itself ("Euler-consistent"), on which a
  controller with correct parameters must be exactly deadbeat.

Timing of Fig. 2.4: at ``t_k`` the controller gets ``i[k]`` and returns ``u[k+1]``; the plant
applies ``u[k]`` over ``[t_k, t_{k+1})``: ``i[k+1] = A i[k] + B u[k] + c``. So a reference first
seen at the call of ``t_k0`` is reached at ``i[k0 + 2]`` (two-step delay).

Stability limits (recomputed: ≈ 2.0, 1.8, 3.0, 4.05 L; seed text: 2 L, 1.7 L, 3 L, 4 L) are checked
by simulation: growth or decay of a small step response, far from the voltage limit. Bisection with
:func:`growth` on this exact plant gives L̂/L = 2.012 (q = 1, no estimator), 1.760
(q = 1, T_LP = 3 T_s), 3.017 (q = 0.5, no estimator), 2.093 (q = 0.5, T_LP = 3 T_s),
4.016 (q = 0, T_LP = 3 T_s).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from drive_ros.core.control.deadbeat import DeadbeatController

T_S = 62.5e-6
R = 0.92
L_D, L_Q = 4.8e-3, 7.2e-3
PSI_PM = 0.334
N_P = 3
OMEGA_2000 = N_P * 2000.0 * 2.0 * math.pi / 60.0      # 628.3 rad/s electrical at 2000 rpm
U_BIG = (1e9, 1e9)                                   # V, a limit the linear tests never reach
K0 = 5                                               # the call that first sees a reference step


# -- independent plant -----------------------------------------------------------------------------

def plant(kind="exact", omega=0.0, psi=0.0, L_d=L_D, L_q=L_Q, R_s=R):
    """``(A, B, c)`` of ``i[k+1] = A i[k] + B u[k] + c`` for the held input over one period."""
    if kind == "euler":
        A = np.array([[1.0 - T_S * R_s / L_d, T_S * omega * L_q / L_d],
                      [-T_S * omega * L_d / L_q, 1.0 - T_S * R_s / L_q]])
        return A, np.diag([T_S / L_d, T_S / L_q]), np.array([0.0, -T_S * omega * psi / L_q])
    assert kind == "exact"
    if omega == 0.0:                                  # exact ZOH of the RL load, per axis
        a = np.exp(-R_s * T_S / np.array([L_d, L_q]))
        return np.diag(a), np.diag((1.0 - a) / R_s), np.zeros(2)
    M = np.zeros((5, 5))                              # d/dt [i; u; 1] with u, 1 held
    M[:2, :2] = [[-R_s / L_d, omega * L_q / L_d], [-omega * L_d / L_q, -R_s / L_q]]
    M[:2, 2:4] = np.diag([1.0 / L_d, 1.0 / L_q])
    M[1, 4] = -omega * psi / L_q
    E = expm(M * T_S)
    return E[:2, :2], E[:2, 2:4], E[:2, 4]


def simulate(ctrl, n, ref, kind="exact", omega=0.0, psi=0.0, u_dist=(0.0, 0.0), **plant_kw):
    """Run ``n`` periods. ``ref(k)`` is the reference given to the call at ``t_k``; ``u_dist`` (V)
    is subtracted from the applied voltage in the plant (a disturbance ``e`` as in (3.7)).

    Returns ``i`` (n, 2) with ``i[k]`` at ``t_k``, ``u`` (n + 1, 2) with ``u[k]`` applied over
    ``[t_k, t_{k+1})`` (``u[0] = 0``), and the controller's signals of each call (n, 2) per key.
    """
    A, B, c = plant(kind, omega, psi, **plant_kw)
    d = B @ np.asarray(u_dist, dtype=float)
    i, u = np.zeros(2), np.zeros(2)
    i_hist, U = np.empty((n, 2)), np.zeros((n + 1, 2))
    sig = {key: np.empty((n, 2)) for key in DeadbeatController.SIGNALS}
    for k in range(n):
        i_hist[k] = i
        u_next = ctrl.step(i, ref(k), omega)
        U[k + 1] = u_next
        for key, v in ctrl.signals().items():
            sig[key][k] = v
        i = A @ i + B @ u + c - d
        u = u_next
    return i_hist, U, sig


def step_ref(i_d=0.0, i_q=1.0, k0=K0):
    return lambda k: (i_d, i_q) if k >= k0 else (0.0, 0.0)


def db(L_ratio=1.0, u_limit=U_BIG, R_ratio=1.0, **kw):
    """Controller with its own parameters L̂ = L_ratio L, R̂ = R_ratio R."""
    return DeadbeatController(L_ratio * L_D, L_ratio * L_Q, R_ratio * R, T_S, u_limit, **kw)


def growth(L_ratio, n=3000, h=1e-3, **kw):
    """Growth of a small q-axis step response (exact plant, speed 0, linear range): the largest
    sample-to-sample change in the last 500 periods over that in the first 500 after the step;
    ``inf`` if the current exceeds 1000 step heights. < 1: decaying (stable), > 1: growing
    (unstable)."""
    ctrl = db(L_ratio, **kw)
    A, B, c = plant("exact")
    i, u = np.zeros(2), np.zeros(2)
    iq = np.empty(n)
    for k in range(n):
        iq[k] = i[1]
        u_next = ctrl.step(i, (0.0, h if k >= K0 else 0.0), 0.0)
        i = A @ i + B @ u + c
        u = u_next
        if abs(i[1]) > 1e3 * h:
            return math.inf
    dq = np.abs(np.diff(iq))
    return dq[-500:].max() / dq[K0:K0 + 500].max()


def bisect_limit(lo, hi, tol=1e-3, **kw):
    """Stability limit L̂/L between a stable ``lo`` and an unstable ``hi`` (used for the
    docstring)."""
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if growth(mid, **kw) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


# -- deadbeat response -----------------------------------------------------------------------------

@pytest.mark.parametrize("estimator", [False, True])
@pytest.mark.parametrize("q", [1.0, 0.5, 0.0])
@pytest.mark.parametrize("omega", [0.0, OMEGA_2000])
def test_reaches_reference_exactly_two_periods_after_step_on_euler_plant(q, omega, estimator):
    """Correct parameters, Euler-consistent plant (with cross-coupling at speed, no back-EMF):
    i[k0+1] still the old value, i[k0+2] = i* and stays (3.2) — for q = 1 (3.31), 0.5 (3.44),
    0 (3.37)."""
    ref = (-2.0, 5.0)
    i, _, sig = simulate(db(q=q, estimator=estimator), 40, step_ref(*ref), "euler", omega)
    np.testing.assert_allclose(i[:K0 + 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(i[K0 + 2:], np.broadcast_to(ref, i[K0 + 2:].shape),
                               rtol=1e-9, atol=0)
    np.testing.assert_allclose(sig["e_hat"], 0.0, atol=1e-9)       # nothing to estimate


@pytest.mark.parametrize("q", [1.0, 0.5, 0.0])
def test_exact_plant_two_period_error_is_the_euler_gain_error(q):
    """On the exact ZOH plant the step is reached at k0+2 up to the Euler model's gain error:
    ``(1 - e^{-a})/(R) = (T_s/L)(1 - a/2 + ...)`` with ``a = R T_s / L``, so i[k0+2] ≈ (1 - a/2) i*
    (0.60 % on d, 0.40 % on q); documented tolerance: within 10 % of a/2."""
    ref = np.array([2.0, 5.0])
    i, _, _ = simulate(db(q=q, estimator=False), 20, step_ref(*ref), "exact")
    a_half = 0.5 * R * T_S / np.array([L_D, L_Q])
    rel = (ref - i[K0 + 2]) / ref
    np.testing.assert_allclose(rel, a_half, rtol=0.1)
    assert np.all(np.abs(i[K0 + 2:] - ref) / ref < 1.1 * a_half)


# -- stability limits ------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, stable, unstable", [
    (dict(q=1.0, estimator=False), 1.9, 2.1),              # seed: L̂ = 2 L; measured limit 2.012
    (dict(q=1.0, T_LP=3 * T_S), 1.7, 1.9),                 # seed: 1.7 L;   measured limit 1.760
    (dict(q=0.5, estimator=False), 2.9, 3.1),              # seed: Δ = 1/q; measured limit 3.017
    (dict(q=0.0, T_LP=3 * T_S), 3.9, 4.2),                 # seed: 4 L;     measured limit 4.016
])
def test_stability_limits_under_inductance_overestimation(kw, stable, unstable):
    assert growth(stable, **kw) < 0.5
    assert growth(unstable, **kw) > 2.0


def test_mixed_q_half_with_fast_estimator_is_less_robust_than_without():
    """q = 0.5 with T_LP = 3 T_s loses stability near L̂ = 2.09 L (recomputed ≈ 2.1), not at the
    (1 + 1/q) L = 3 L the seed states for the mixed design (that is the limit without estimator)."""
    assert growth(2.0, q=0.5, T_LP=3 * T_S) < 1.0
    assert growth(2.2, q=0.5, T_LP=3 * T_S) > 1.0


def test_estimator_without_low_pass_is_marginal_D42():
    """α = 1 (T_LP = None): estimator poles ½ ± j√3/2 on the unit circle (D.42); a disturbance step
    leaves an oscillation of period 6 T_s, while T_LP = 3 T_s (real poles, (3.49)) removes it."""
    def run(T_LP):
        dist = lambda k: (0.0, 10.0)                         # noqa: E731
        ctrl = db(T_LP=T_LP)
        A, B, c = plant("euler")
        i, u, out = np.zeros(2), np.zeros(2), []
        for k in range(600):
            out.append(i[1])
            u_next = ctrl.step(i, (0.0, 0.0), 0.0)
            i = A @ i + B @ (u - (dist(k) if k >= K0 else (0.0, 0.0)))
            u = u_next
        return np.array(out)
    fast, marginal = run(3 * T_S), run(None)
    assert np.max(np.abs(fast[-100:])) < 1e-6
    tail = marginal[-120:]
    assert np.max(np.abs(tail)) > 0.1                        # A, not decaying
    assert np.max(np.abs(tail[6:] - tail[:-6])) < 1e-6 * np.max(np.abs(tail))   # period 6


# -- disturbance estimator -------------------------------------------------------------------------

@pytest.mark.parametrize("q", [1.0, 0.5, 0.0])
def test_estimator_removes_back_emf_at_2000_rpm(q):
    """The back-EMF ω_el ψ_PM ≈ 210 V is not in f (4.2.1); the estimator (3.10) takes it:
    steady-state error → 0 (exact dq plant with cross-coupling), ê_q ≈ ω_el ψ_PM."""
    ref = (0.0, 5.0)
    kw = dict(kind="exact", omega=OMEGA_2000, psi=PSI_PM)
    i, u, sig = simulate(db(u_limit=(400.0, 400.0), q=q), 4000, lambda k: ref, **kw)
    assert np.max(np.abs(i[-200:] - ref)) < 1e-6
    assert sig["e_hat"][-1, 1] == pytest.approx(OMEGA_2000 * PSI_PM, rel=0.01)
    assert np.all(np.abs(u) <= 400.0)
    i_off, _, _ = simulate(db(u_limit=(400.0, 400.0), q=q, estimator=False), 4000,
                           lambda k: ref, **kw)
    assert np.max(np.abs(i_off[-200:] - ref)) > 1.0        # without it: a large offset


@pytest.mark.parametrize("q", [1.0, 0.5])
@pytest.mark.parametrize("R_ratio, e_sign", [(0.1, +1), (10.0, -1), (1.0, 0)])
def test_resistance_error_compensated_no_steady_state_offset(q, R_ratio, e_sign):
    """Fig. 4.1 b/c, 4.8: R̂ = R/10 → u_R too small, ê > 0; R̂ = 10 R → ê < 0; the current is exact.

    With correct parameters the steady-state offset is zero too. The seed's (3.50)/(D.48) predicts
    i*/i = (â + q)/(â + q − â q), 0.8 % for q = 1; solving (D.44)–(D.46) as printed gives i = i*
    exactly (the step to (D.47) drops a −â q term), which is what this loop shows."""
    ref = np.array([1.0, 5.0])
    i, _, sig = simulate(db(R_ratio=R_ratio, q=q), 3000, lambda k: tuple(ref), "exact")
    np.testing.assert_allclose(i[-100:], np.broadcast_to(ref, (100, 2)), rtol=1e-9)
    e_q = sig["e_hat"][-1, 1]
    if e_sign == 0:
        assert abs(e_q) < 0.01 * R * ref[1]
    else:
        assert e_sign * e_q > 0.5 * abs(R_ratio - 1.0) * R * ref[1]    # ≈ (1 - R̂/R) R i_q


# -- saturation (3.11)/(3.12), order of 3.1.3 ------------------------------------------------------

def test_saturation_order_disturbance_first_then_u_R():
    """A 500 V disturbance on q with a 300 V rectangle: ê_q saturates at U_q first, u_R,q is cut to
    U_q − ê_q = 0 (it can only reduce u), u_q stays at U_q; the d axis keeps its deadbeat step."""
    U = (300.0, 300.0)
    ctrl = db(u_limit=U, q=0.5)
    i, u, sig = simulate(ctrl, 80, step_ref(i_d=2.0, i_q=0.0, k0=60), "euler", u_dist=(0.0, 500.0))
    e_q, uR_q = sig["e_hat"][:, 1], sig["u_r"][:, 1]
    assert np.all(np.abs(sig["e_hat"]) <= 300.0)
    k_sat = int(np.argmax(e_q >= 300.0))
    assert 0 < k_sat < 20 and np.all(e_q[k_sat:] == 300.0)
    assert np.all(uR_q[k_sat:] <= 0.0)
    np.testing.assert_allclose(uR_q[k_sat + 1:], 0.0, atol=1e-12)      # wants more, gets U − ê = 0
    assert np.all(np.abs(u[:, 0]) <= U[0]) and np.all(np.abs(u[:, 1]) <= U[1])
    np.testing.assert_allclose(u[1:, :], sig["u_r"] + sig["e_hat"], atol=1e-12)   # (3.8)
    assert i[-1, 1] < -50.0                                   # the q current is lost, as it must be
    np.testing.assert_allclose(i[62:, 0], 2.0, rtol=1e-9)     # d: independent, still deadbeat


def test_saturation_u_R_gets_what_the_estimate_leaves():
    """ê within limits (100 V disturbance, settled), then a step needing far more than U_q:
    u_R,q = U_q − ê_q exactly, u_q = U_q."""
    U = (300.0, 300.0)
    i, u, sig = simulate(db(u_limit=U, q=1.0), 60, step_ref(i_q=50.0, k0=40), "euler",
                         u_dist=(0.0, 100.0))
    k = 40
    assert sig["e_hat"][k, 1] == pytest.approx(100.0, rel=1e-9)
    assert sig["u_r"][k, 1] == pytest.approx(U[1] - sig["e_hat"][k, 1], rel=1e-12)
    assert u[k + 1, 1] == pytest.approx(U[1], rel=1e-12)
    assert np.max(np.abs(u)) <= 300.0 * (1 + 1e-12)


# -- reference governor ----------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["euler", "exact"])
def test_governor_spreads_a_large_step_within_the_limit_without_overshoot(kind):
    """q = 0.5, a step to (−6, 8) A needs (−461, 922) V for one period; U = 100 V on both axes.
    With the governor every command is within the limit, the governed reference moves by at most
    B U per period, and the current reaches the reference with no more overshoot than the nominal
    small q = 0.5 step; without the governor the feedforward part assumes the cut-off step was
    reached and the remaining error is only halved per period (the q-part of the feedback)."""
    U = (100.0, 100.0)
    n, ref = 60, np.array([-6.0, 8.0])
    i, u, sig = simulate(db(u_limit=U, q=0.5), n, step_ref(*ref), kind)
    i_ng, u_ng, _ = simulate(db(u_limit=U, q=0.5, governor=False), n, step_ref(*ref), kind)
    small, _, _ = simulate(db(q=0.5), n, step_ref(-1.0, 1.0), kind)
    assert np.all(np.abs(u) <= 100.0 * (1 + 1e-12))
    assert np.all(np.abs(u_ng) <= 100.0 * (1 + 1e-12))
    for ax, L in ((0, L_D), (1, L_Q)):
        s = np.sign(ref[ax])
        g = s * sig["i_ref_gov"][:, ax]                        # governed reference, step direction
        assert np.all(np.diff(g) <= T_S / L * U[ax] * (1 + 1e-9) + 1e-12)
        assert g[-1] == abs(ref[ax])
        k_done = int(np.argmax(g == abs(ref[ax])))            # first call with the full reference
        n_min = math.ceil(abs(ref[ax]) * L / (T_S * U[ax]))   # periods at full voltage (5 d, 10 q)
        assert K0 + n_min - 1 <= k_done <= K0 + n_min + 1
        overshoot_nominal = max(np.max(s * small[:, ax]) - 1.0, 0.0)   # small step: same signs
        assert np.max(s * i[:, ax]) - abs(ref[ax]) <= abs(ref[ax]) * (overshoot_nominal + 1e-9)
        assert abs(i[k_done + 2, ax] - ref[ax]) < (1e-9 if kind == "euler" else 1e-2) * abs(ref[ax])
        assert abs(ref[ax] - i_ng[k_done + 2, ax]) > 0.05      # plain clipping: still far off


def test_governor_does_not_change_conventional_deadbeat_voltage():
    """For q = 1 the reference memory is not used by (3.31): same voltages with and without it."""
    U = (100.0, 100.0)
    _, u1, s1 = simulate(db(u_limit=U, q=1.0), 40, step_ref(i_q=8.0), "exact")
    _, u2, s2 = simulate(db(u_limit=U, q=1.0, governor=False), 40, step_ref(i_q=8.0), "exact")
    np.testing.assert_array_equal(u1, u2)
    assert np.any(s1["i_ref_gov"][:, 1] < 8.0) and np.all(s2["i_ref_gov"][K0:, 1] == 8.0)


# -- delay compensation (2.29), Fig. 2.5 -----------------------------------------------------------

def test_without_delay_compensation_the_step_oscillates_fig_2_5():
    """Fig. 2.5 a: the old measurement as feedback applies the step voltage twice (115 V here for
    1 A) → ≈ 100 % overshoot and an oscillation (poles of z² − z + 1, damped only by R);
    Fig. 2.5 b: with the prediction (2.29) the step is deadbeat."""
    ref = 1.0
    i0, u0, _ = simulate(db(q=1.0, estimator=False, delay_compensation=False), 200,
                         step_ref(i_q=ref), "exact")
    i1, u1, _ = simulate(db(q=1.0, estimator=False), 200, step_ref(i_q=ref), "exact")
    step_voltage = L_Q / T_S * ref
    assert (u0[K0 + 1, 1] == pytest.approx(step_voltage)
            and u0[K0 + 2, 1] == pytest.approx(step_voltage))
    assert i0[:, 1].max() > 1.9 * ref
    assert np.max(np.abs(i0[100:, 1] - ref)) > 0.5 * ref
    assert u1[K0 + 1, 1] == pytest.approx(step_voltage) and abs(u1[K0 + 2, 1]) < 0.01 * step_voltage
    assert np.max(np.abs(i1[K0 + 2:, 1] - ref)) < 0.005 * ref


def test_estimator_uses_each_period_s_own_speed_on_a_speed_ramp():
    """Euler plant, correct parameters, no back-EMF, speed ramping 0 → 2000 rpm in 200 periods while
    the current steps: f(i[k-1]) of (3.10) must use the speed of the period [t_{k-1}, t_k), then the
    estimator sees nothing (ê ≡ 0) and the prediction i[k+1|k] is exact."""
    n = 200
    w = np.linspace(0.0, OMEGA_2000, n)
    A0, B, _ = plant("euler")
    ctrl = db(q=0.5)
    i, u = np.zeros(2), np.zeros(2)
    e_hat, pred, meas = [], [], []
    for k in range(n):
        meas.append(i)
        u_next = ctrl.step(i, (-2.0, 5.0) if k >= K0 else (0.0, 0.0), w[k])
        e_hat.append(ctrl.signals()["e_hat"])
        pred.append(ctrl.signals()["i_pred"])
        A = plant("euler", omega=w[k])[0]                      # the period [t_k, t_{k+1})
        i, u = A @ i + B @ u, u_next
    np.testing.assert_allclose(np.array(e_hat), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.array(pred[:-1]), np.array(meas[1:]), rtol=1e-12, atol=1e-12)


def test_prediction_is_the_next_sample_with_correct_parameters():
    """i_pred of the call at t_k is i[k+1|k] (2.29): on the Euler plant (at speed, estimator on) it
    equals the next sample i[k+1] exactly, and i_FB is (3.40)."""
    i, _, sig = simulate(db(q=0.5), 100, step_ref(i_d=1.0, i_q=3.0), "euler", omega=OMEGA_2000)
    np.testing.assert_allclose(sig["i_pred"][:-1], i[1:], rtol=1e-12, atol=1e-12)
    # i_FB = q i_pred + (1 - q) i*_gov[k-1]   (3.40)
    np.testing.assert_allclose(sig["i_fb"][1:],
                               0.5 * sig["i_pred"][1:] + 0.5 * sig["i_ref_gov"][:-1],
                               rtol=1e-12, atol=1e-12)


# -- interface -------------------------------------------------------------------------------------

def test_output_update_split_signals_and_reset():
    ctrl = db(u_limit=(300.0, 300.0), q=(0.25, 0.125))
    with pytest.raises(RuntimeError):
        ctrl.update([0.0, 0.0])
    a = ctrl.output([0.1, 0.2], [1.0, 2.0], 100.0)
    b = ctrl.output([0.1, 0.2], [1.0, 2.0], 100.0)
    np.testing.assert_array_equal(a, b)                      # output() changes no state
    ctrl.update(a)
    assert set(ctrl.signals()) == {"u_r", "e_hat", "i_fb", "i_pred", "i_ref_gov"}
    assert all(v.shape == (2,) for v in ctrl.signals().values())
    c = ctrl.step([0.3, 0.1], [1.0, 2.0], 100.0)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.step([0.1, 0.2], [1.0, 2.0], 100.0), a)
    assert not np.array_equal(c, a)
    fresh = db(u_limit=(300.0, 300.0), q=(0.25, 0.125))
    np.testing.assert_array_equal(fresh.step([0.1, 0.2], [1.0, 2.0], 100.0), a)


def test_applied_voltage_from_update_is_what_the_prediction_uses():
    """If a later stage applies less than commanded, update() with that voltage keeps (2.29)
    exact."""
    A, B, c = plant("euler")
    ctrl = db(q=1.0, estimator=False)
    i, u = np.zeros(2), np.zeros(2)
    meas, pred, cmds, applied = [], [], [], []
    for k in range(20):
        meas.append(i)
        cmd = ctrl.output(i, (0.0, 5.0 if k >= K0 else 0.0), 0.0)
        u_next = 0.5 * cmd                                     # e.g. an inverter limit
        ctrl.update(u_next)
        pred.append(ctrl.signals()["i_pred"])                  # i[k+1|k]
        cmds.append(cmd)
        applied.append(u_next)
        i, u = A @ i + B @ u + c, u_next
    np.testing.assert_allclose(np.array(pred[:-1]), np.array(meas[1:]), rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(np.array(meas)[:, 1])) > 1.0          # the halved voltage did move i


def test_per_axis_q_and_defaults():
    ctrl = db(q=(0.25, 0.125))
    assert ctrl.q == (0.25, 0.125)
    assert ctrl.alpha == pytest.approx(0.25)                  # T_LP = 3 T_s default
    assert db(T_LP=None).alpha == 1.0 and db(T_LP=0.0).alpha == 1.0
    assert db(estimator=False).alpha == 0.0
    # q acts per axis: the q-axis step (see growth) tolerates L̂ = 4 L without estimator with
    # q_q = 0.25 (limit Δ = 1/q → 5 L), not with q_q = 1
    assert growth(4.0, q=(0.25, 0.25), estimator=False) < 1.0
    assert growth(4.0, q=(0.25, 1.0), estimator=False) == math.inf


@pytest.mark.parametrize("kw", [dict(q=1.5), dict(q=-0.1), dict(q=(0.5,)), dict(u_limit=(0.0, 1.0)),
                                dict(T_LP=-1.0), dict(u_limit=(1.0, math.inf))])
def test_bad_arguments_rejected(kw):
    args = dict(L_d=L_D, L_q=L_Q, R_s=R, T_s=T_S, u_limit=(300.0, 300.0))
    args.update(kw)
    with pytest.raises(ValueError):
        DeadbeatController(**args)
