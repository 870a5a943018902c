"""Deadbeat-family closed loops (seed section 3.3, Appendix D, Fig. 4.2/4.5/4.9) derived by algebra,
checked against an independent time-domain simulation of the scalar block equations written here.

Table B.1 q axis: R = 0.92 Ω, L = 7.2 mH, T_s = 62.5 µs. "Fast estimator" is T_LP = 3 T_s as in the
seed (Fig. 4.2 b: "fast disturbance estimator T_LP = 3T_s"; 4.1.4: "the proposed setting was
T_LP = 3T_s"); the estimator without low-pass (α = 1) is reported beside it: it is only marginally
stable at nominal parameters, its limit is L̂ = L.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from drive_ros.core.analysis import deadbeat_loop as dl
from drive_ros.core.analysis.deadbeat_loop import (
    deadbeat_tf, disturbance_tf, estimator_poles, estimator_poles_real, lowpass_condition, poles,
    pole_map_png, printed_tf, stability_limit, steady_state_ratio, steady_state_ratio_printed_D48,
    step_response)

T_S, R, L = 62.5e-6, 0.92, 7.2e-3
FAST, SLOW = 3 * T_S, 2e-3
NO_LP = "no-lowpass"          # estimator with α = 1 (T_LP = None)
NO_EST = "no-estimator"


def _est_args(T_LP):
    if T_LP == NO_EST:
        return False, None
    if T_LP == NO_LP:
        return True, None
    return True, T_LP


# --------------------------------------------------------------------------- independent simulation
def simulate(q, T_LP, L_ratio, R_ratio, ref, dist):
    """Scalar block equations in the time domain, zero initial state, written from the seed only.

    Plant (3.45): i[k+1] = (1-a) i[k] + b (u_R[k] + ê[k]) - b e[k]; control (3.44) with (D.3)-(D.5):
    u_R[k] = (i*[k] - (1-â)(q i[k|k-1] + (1-q) i*[k-1]))/b̂, i[k|k-1] = (1-â) i[k-1] + b̂ u_R[k-1];
    estimator (3.10): ê[k] = ê[k-1] + α(u_R[k-2] - i[k-1]/b̂ + (1-â) i[k-2]/b̂).
    """
    R_h, L_h = R_ratio * R, L_ratio * L
    a, b = T_S * R / L, T_S / L
    ah, bh = T_S * R_h / L_h, T_S / L_h
    use_est = T_LP != NO_EST
    alpha = 1.0 if T_LP in (NO_LP, NO_EST) else T_S / (T_S + T_LP)
    n = len(ref)
    i = np.zeros(n + 1)
    u_r = np.zeros(n)
    e_hat = np.zeros(n)

    def past(x, k):
        return x[k] if k >= 0 else 0.0

    for k in range(n):
        i_pred = (1 - ah) * past(i, k - 1) + bh * past(u_r, k - 1)
        i_fb = q * i_pred + (1 - q) * past(ref, k - 1)
        u_r[k] = (ref[k] - (1 - ah) * i_fb) / bh
        if use_est:
            e_hat[k] = past(e_hat, k - 1) + alpha * (past(u_r, k - 2) - past(i, k - 1) / bh
                                                     + (1 - ah) * past(i, k - 2) / bh)
        i[k + 1] = (1 - a) * i[k] + b * (u_r[k] + e_hat[k]) - b * dist[k]
    return i[:n]


CASES = [  # q, T_LP, L̂/L, R̂/R — all stable
    (1.0, NO_EST, 1.5, 1.0),
    (0.5, NO_EST, 0.7, 3.0),
    (0.0, NO_EST, 2.0, 0.1),
    (1.0, FAST, 1.6, 1.0),
    (0.5, FAST, 2.0, 10.0),
    (0.0, FAST, 3.0, 0.5),
    (0.3, 5 * T_S, 0.5, 2.0),
    (1.0, SLOW, 1.7, 1.0),
    (0.5, NO_LP, 0.8, 1.0),
    (1.0, FAST, 1.0, 1.0),
]


@pytest.mark.parametrize("q, T_LP, lr, rr", CASES)
def test_reference_step_matches_simulation(q, T_LP, lr, rr):
    n = 600
    est, tlp = _est_args(T_LP)
    num, den = deadbeat_tf(T_S, R, L, rr * R, lr * L, q, est, tlp)
    y_tf = step_response(num, den, n)
    y_sim = simulate(q, T_LP, lr, rr, np.ones(n), np.zeros(n))
    assert np.max(np.abs(y_tf - y_sim)) < 1e-9 * max(1.0, np.max(np.abs(y_sim)))


@pytest.mark.parametrize("q, T_LP, lr, rr", CASES)
def test_disturbance_step_matches_simulation(q, T_LP, lr, rr):
    n = 600
    est, tlp = _est_args(T_LP)
    num, den = disturbance_tf(T_S, R, L, rr * R, lr * L, q, est, tlp)
    y_tf = step_response(num, den, n)
    y_sim = simulate(q, T_LP, lr, rr, np.zeros(n), np.ones(n))
    assert np.max(np.abs(y_sim)) > 1e-3                       # the disturbance does act
    assert np.max(np.abs(y_tf - y_sim)) < 1e-9 * max(1.0, np.max(np.abs(y_sim)))


def test_nominal_conventional_deadbeat_is_one_step_delay_two_poles_one_zero_at_origin():
    """Section 3.3.1/4.1.1: G_db = z⁻¹ at correct parameters, q = 1; Fig. 4.2a at L̂ = L."""
    num, den = deadbeat_tf(T_S, R, L, R, L)
    np.testing.assert_allclose(num, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(den, [1.0, 0.0, 0.0], atol=1e-12)
    y = step_response(num, den, 5)
    np.testing.assert_allclose(y, [0, 1, 1, 1, 1], atol=1e-12)


def test_feedforward_linearization_poles_do_not_depend_on_inductance():
    """Section 4.1.2: 'the poles of G_db(z) are unaffected at q = 0' (they are 0 and 1 - a)."""
    p = [np.sort(poles(T_S, R, L, R, r * L, q=0.0).real) for r in (0.3, 1.0, 4.0)]
    np.testing.assert_allclose(p[0], p[2], atol=1e-12)
    np.testing.assert_allclose(p[1], [0.0, 1 - T_S * R / L], atol=1e-12)


# --------------------------------------------------------------------------- stability limits
def test_limit_q1_without_estimator_is_2():
    """Section 4.1.1: 'The stability limit is reached once Δ = 1 or L̂ = 2L' (recomputed ≈ 2.0)."""
    assert stability_limit(q=1.0) == pytest.approx(2.0, abs=0.02)


def test_limit_q1_fast_estimator_between_1_7_and_1_8():
    """Seed: 'the stability limit is now L̂ = 1.7L' with T_LP = 3T_s (recomputed ≈ 1.8); derived
    1.753."""
    lim = stability_limit(q=1.0, estimator=True, T_LP=FAST)
    assert 1.7 <= lim <= 1.8
    assert lim < stability_limit(q=1.0)          # "the sensitivity is slightly increased"


def test_limit_q05_without_estimator_is_1_plus_1_over_q():
    """Section 4.1.3: 'stability boundary is now L̂ = 3L', Δ = 1/q."""
    assert stability_limit(q=0.5) == pytest.approx(3.0, abs=0.02)
    assert stability_limit(q=0.25) == pytest.approx(5.0, abs=0.05)


def test_limit_q05_fast_estimator_about_2_1():
    """Recomputed ≈ 2.1 (the seed gives no number for Fig. 4.9 b); derived 2.084."""
    assert stability_limit(q=0.5, estimator=True, T_LP=FAST) == pytest.approx(2.1, abs=0.03)


def test_limit_q0_fast_estimator_is_4():
    """Section 4.1.2: 'The stability limit is reached at L̂ = 4L' (recomputed: 4.05).

    At a = â = 0 the q = 0 loop factors as (z - 1)(z² - z + α L̂/L): limit exactly 1/α = 4.
    """
    assert stability_limit(q=0.0, estimator=True, T_LP=FAST) == pytest.approx(4.0, abs=0.06)
    assert stability_limit(q=0.0, estimator=True, T_LP=FAST) == pytest.approx(4.0, abs=1e-3)


def test_q0_without_estimator_never_unstable_and_slow_estimator_more_robust():
    assert stability_limit(q=0.0, hi=8.0) == math.inf
    assert stability_limit(q=0.0, estimator=True, T_LP=SLOW, hi=8.0) == math.inf   # "even higher"
    assert stability_limit(q=1.0, estimator=True, T_LP=SLOW) > stability_limit(
        q=1.0, estimator=True, T_LP=FAST)


def test_estimator_without_lowpass_is_marginal_at_nominal_and_stable_only_below():
    """α = 1: nominal poles ½ ± j√3/2 on the unit circle (D.42); stable only for L̂ < L."""
    for q in (1.0, 0.5, 0.0):
        assert (np.max(np.abs(poles(T_S, R, L, R, L, q, True, None)))
                == pytest.approx(1.0, abs=1e-12))
        with pytest.raises(ValueError):
            stability_limit(q=q, estimator=True, T_LP=None)
        assert (stability_limit(q=q, estimator=True, T_LP=None, start=0.5)
                == pytest.approx(1.0, abs=1e-6))


# --------------------------------------------------------------------------- T_LP condition, D.3
def test_estimator_poles_real_iff_T_LP_at_least_3_Ts():
    grid = np.array([0.0, 0.5, 1.0, 2.0, 2.9, 2.999, 3.0, 3.001, 4.0, 10.0, 32.0]) * T_S
    for T_LP in grid:
        p = estimator_poles(T_S, T_LP)
        real = bool(np.all(np.abs(p.imag) < 1e-9))
        assert real == (T_LP >= 3 * T_S - 1e-18), T_LP
        assert estimator_poles_real(T_S, T_LP) == real
        assert np.all(np.abs(p) < 1.0) or T_LP == 0.0
    assert dl.critical_T_LP(T_S) == pytest.approx(3 * T_S)


def test_estimator_without_lowpass_poles_on_unit_circle():
    p = estimator_poles(T_S, None)
    np.testing.assert_allclose(np.abs(p), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(p),
                               [0.5 - 1j * math.sqrt(3) / 2, 0.5 + 1j * math.sqrt(3) / 2])
    rows = lowpass_condition(T_S, [None, 2 * T_S, 3 * T_S, 5 * T_S])
    assert [r["real"] for r in rows] == [False, False, True, True]
    assert rows[1]["magnitude"] == pytest.approx(math.sqrt(1 / 3))     # |z| = √α when complex


@pytest.mark.parametrize("q", [1.0, 0.5, 0.0])
@pytest.mark.parametrize("T_LP", [None, 2 * T_S, 3 * T_S, 8 * T_S])
def test_full_loop_nominal_poles_are_estimator_poles_plus_q_pole_D39(q, T_LP):
    """(D.39) = -(z² - z + α)(z - (1-q)); derived at R > 0 too: roots {D.42, (1-â)(1-q), 0}."""
    p = np.sort_complex(poles(T_S, R, L, R, L, q, True, T_LP))
    expect = np.sort_complex(np.concatenate([estimator_poles(T_S, T_LP),
                                             [(1 - T_S * R / L) * (1 - q), 0.0]]))
    np.testing.assert_allclose(p, expect, atol=1e-6)


# --------------------------------------------------------------------------- steady state, D.4
@pytest.mark.parametrize("q, T_LP, lr, rr", [c for c in CASES if c[1] not in (NO_EST, NO_LP)])
def test_steady_state_ratio_is_one_with_estimator_for_any_parameter_error(q, T_LP, lr, rr):
    est, tlp = _est_args(T_LP)
    assert (steady_state_ratio(T_S, R, L, rr * R, lr * L, q, est, tlp)
            == pytest.approx(1.0, abs=1e-9))
    n = 30000
    y = simulate(q, T_LP, lr, rr, np.ones(n), np.zeros(n))
    assert y[-1] == pytest.approx(1.0, abs=1e-6)
    d = simulate(q, T_LP, lr, rr, np.zeros(n), np.ones(n))     # constant disturbance rejected
    assert abs(d[-1]) < 1e-6


def test_printed_D48_is_not_the_steady_state():
    """(D.48) (â+q)/(â+q-âq) differs from 1 for 0 < q; simulation and derivation give 1."""
    q, ah = 0.5, T_S * R / L
    assert steady_state_ratio_printed_D48(ah, q) == pytest.approx(1.0079, abs=1e-4)
    y = simulate(q, FAST, 1.0, 1.0, np.ones(20000), np.zeros(20000))
    assert 1.0 / y[-1] == pytest.approx(1.0, abs=1e-7)
    assert abs(1.0 / y[-1] - steady_state_ratio_printed_D48(ah, q)) > 5e-3


@pytest.mark.parametrize("q, lr, rr", [(1.0, 1.5, 1.0), (0.5, 0.7, 3.0), (0.0, 2.0, 0.1),
                                       (0.5, 1.0, 5.0), (1.0, 1.0, 1.0)])
def test_steady_state_ratio_without_estimator_is_final_value(q, lr, rr):
    ratio = steady_state_ratio(T_S, R, L, rr * R, lr * L, q, estimator=False)
    n = 20000
    y = simulate(q, NO_EST, lr, rr, np.ones(n), np.zeros(n))
    assert 1.0 / y[-1] == pytest.approx(ratio, rel=1e-8)
    if (lr, rr) == (1.0, 1.0):
        assert ratio == pytest.approx(1.0, abs=1e-12)
    elif rr != 1.0 or q != 1.0:
        assert abs(ratio - 1.0) > 1e-3


# ------------------------------------------------------------------------- printed lists vs derived
def _monic(tf):
    num, den = (np.asarray(x, dtype=float) for x in tf)
    return num / den[0], den / den[0]


def test_printed_D6_equals_derivation_only_at_correct_inductance():
    d_n, d_d = deadbeat_tf(T_S, R, L, R, L, 0.5)
    p_n, p_d = _monic(printed_tf("D6", T_S, R, L, R, L, 0.5))
    np.testing.assert_allclose(p_n, d_n, atol=1e-12)
    np.testing.assert_allclose(p_d, d_d, atol=1e-12)
    # at L̂ = 2.5 L the derived loop is unstable, the printed one (no plant gain b) is not
    assert np.max(np.abs(poles(T_S, R, L, R, 2.5 * L))) > 1.0
    assert np.max(np.abs(np.roots(printed_tf("D6", T_S, R, L, R, 2.5 * L)[1]))) < 0.2


@pytest.mark.parametrize("q, lr", [(1.0, 1.0), (1.0, 1.5), (0.5, 1.0), (0.5, 1.6), (0.0, 3.0)])
def test_printed_D18_denominator_is_characteristic_polynomial_over_z(q, lr):
    _, d_d = deadbeat_tf(T_S, R, L, 2 * R, lr * L, q, True, FAST)
    assert d_d[-1] == pytest.approx(0.0, abs=1e-15)           # D(0) = 0 always
    p_n, p_d = _monic(printed_tf("D18", T_S, R, L, 2 * R, lr * L, q, FAST))
    np.testing.assert_allclose(p_d, d_d[:-1], atol=1e-12)
    d_n, _ = deadbeat_tf(T_S, R, L, 2 * R, lr * L, q, True, FAST)
    np.testing.assert_allclose(p_n, d_n[:3], atol=1e-12)     # leading three coefficients agree
    if q == 1.0:
        assert d_n[3] == pytest.approx(0.0, abs=1e-15)        # printed numerator exact for q = 1
    else:                                                      # ... else it drops -bα(1-â)(1-q)
        a_h, b = T_S * 2 * R / (lr * L), T_S / L
        alpha = T_S / (T_S + FAST)
        b_h = T_S / (lr * L)
        assert d_n[3] == pytest.approx(-b * alpha * (1 - a_h) * (1 - q) / b_h, rel=1e-9)


def test_printed_D31_has_opposite_sign_and_bhat_squared():
    d_n, d_d = disturbance_tf(T_S, R, L, R, L, 1.0, True, FAST)
    p_n, p_d = _monic(printed_tf("D31", T_S, R, L, R, L, 1.0, FAST))
    np.testing.assert_allclose(p_d, d_d[:-1], atol=1e-12)
    np.testing.assert_allclose(p_n, -d_n[:-1], atol=1e-12)   # overall sign flipped
    assert step_response(d_n, d_d, 3)[1] == pytest.approx(-T_S / L)   # plant: i[1] = -b e[0]
    # with L̂ ≠ L the printed b̂b̂ terms leave a nonzero DC gain; the derivation rejects e fully
    d_n, d_d = disturbance_tf(T_S, R, L, R, 1.5 * L, 0.5, True, FAST)
    p_n, p_d = printed_tf("D31", T_S, R, L, R, 1.5 * L, 0.5, FAST)
    assert abs(np.polyval(d_n, 1.0)) < 1e-15
    assert abs(np.polyval(p_n, 1.0)) > 1e-6


# --------------------------------------------------------------------------- pole maps
FIGS = {
    "fig4_2_q1": ("Fig. 4.2: conventional deadbeat (q = 1)", [
        dict(q=1.0), dict(q=1.0, estimator=True, T_LP=FAST),
        dict(q=1.0, estimator=True, T_LP=FAST, response="disturbance"),
        dict(q=1.0, estimator=True, T_LP=SLOW)]),
    "fig4_5_q0": ("Fig. 4.5: feedforward linearization (q = 0)", [
        dict(q=0.0, estimator=True, T_LP=FAST, ratios=np.linspace(0.2, 4.5, 44)),
        dict(q=0.0, estimator=True, T_LP=FAST, response="disturbance",
             ratios=np.linspace(0.2, 4.5, 44))]),
    "fig4_9_q05": ("Fig. 4.9: mixed linearization (q = 0.5)", [
        dict(q=0.5, ratios=np.linspace(0.2, 3.5, 34)), dict(q=0.5, estimator=True, T_LP=FAST),
        dict(q=0.5, estimator=True, T_LP=FAST, response="disturbance"),
        dict(q=0.5, estimator=True, T_LP=SLOW)]),
    "fig2_7_pi": ("Fig. 2.7: PI, symmetric optimum",
                  [dict(kind="pi", ratios=np.linspace(0.3, 4, 38))]),
}


@pytest.mark.parametrize("name", sorted(FIGS))
def test_pole_map_png_written(tmp_path, name):
    title, cases = FIGS[name]
    path = tmp_path / f"{name}.png"
    info = pole_map_png(path, cases, title)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 20_000
    assert len(info["panels"]) == len(cases)
    if name == "fig4_2_q1":       # the sweep to L̂ = 2.5 L crosses the unit circle (limit ≈ 2)
        assert info["panels"][0]["max_radius"] > 1.0
