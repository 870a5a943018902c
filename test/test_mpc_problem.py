"""MPC problem of seed chapter 5 / Appendix F / EPE paper (drive_ros.core.mpc): interlay constant,
Ritz parameterization, cost (5.10), steady state (F.6)–(F.8), losses (5.1)–(5.4), constraints.

Reference numbers are recomputed here from the seed's equations (not tuned to them): the seed's own
numbers are printed beside them where they differ.

- Δ(N) of Appendix F.3: 0.125, 0.06415, 0.04167 (= 1/24), 0.01182, 0.00486 for N = 2, 3, 4, 10, 20
  (seed table: 0.125, 0.064, 0.041, 0.012, 0.005 — each within one unit of its last printed digit;
  an earlier recomputation: 0.0050 for N = 20, exact arithmetic gives 0.00486).
- F.3 proves less than it states: the sampled conditions (F.25)/(F.26) are not sufficient in general
  (the step (F.20) ⇒ (F.22) needs Q⁻¹ ≥ 0); tested below with a counterexample, the sound
  Bernstein alternative is checked densely.
- Losses, Table B.1, 10.5 N·m (i_q = 6.986 A), 3000 rpm: hysteresis 204.8 W (seed 200 W), copper
  67.35 W (seed 47 W dissertation / 43 W paper), loss reduction by (F.6) 2.14 % (3000 rpm) and
  1.28 % (2000 rpm) (seed: ≈ 4 % paper, 2.5 % dissertation at 2000 rpm).
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import linprog, minimize

from drive_ros.core.mpc import (MPCProblem, bernstein_matrix, i_d_min, interlay_delta,
                                interlay_epsilon, loss_components, loss_power, loss_reduction,
                                optimal_id_steady_state, sampling_matrix, steady_state_optimum,
                                torque_offset)
from drive_ros.core.params import TABLE_B1 as P

T_S = 125e-6                                  # 8 kHz (seed 5.3)
RPM = 2.0 * math.pi / 60.0
W_RATED = 3000 * RPM
C_TAU = 1.5 * P.n_p * P.psi_pm                # N·m/A, (5.9)


def problem(**kw) -> MPCProblem:
    kw.setdefault("u_max", 560.0)
    return MPCProblem(P, T_S, **kw)


# -- Appendix F.3: interlay constant ------------------------------------------------------------
SEED_DELTA = {2: 0.125, 3: 0.064, 4: 0.041, 10: 0.012, 20: 0.005}


def delta_vandermonde(N: int, grid: int = 20001) -> float:
    """Δ(N) literally by (F.21)–(F.23): ε(s) = -1 + sᵀ Q⁻¹ 1 on a grid (fine for N ≤ 10)."""
    k = np.arange(1, N + 1)
    Q = (k[:, None] / N) ** k[None, :]
    c = np.linalg.solve(Q, np.ones(N))
    s = np.linspace(0, 1, grid)
    return float((-1 + (s[:, None] ** k[None, :]) @ c).max())


def delta_exact_lower(N: int, points: int) -> float:
    """max of ε on a rational grid, in exact arithmetic (a lower bound of Δ)."""
    best = None
    for j in range(points + 1):
        s = Fraction(j, points)
        p = Fraction(-1)
        for k in range(1, N + 1):
            p *= 1 - N * s / k
        best = p if best is None or p > best else best
    return float(best)


@pytest.mark.parametrize("N", sorted(SEED_DELTA))
def test_interlay_delta_matches_seed_table(N):
    d = interlay_delta(N)
    print(f"N = {N:2d}: Δ = {d:.5f}   (seed table: {SEED_DELTA[N]})")
    # to the printed digits: within one unit of the last printed digit (the seed's 0.041 for 1/24
    # is truncated, its 0.012 and 0.005 rounded)
    assert abs(d - SEED_DELTA[N]) < 1e-3
    assert d >= delta_exact_lower(N, 400 * N) - 1e-15      # no grid point of ε is higher
    assert d - delta_exact_lower(N, 400 * N) < 1e-5          # and the grid gets close
    if N <= 10:
        assert d == pytest.approx(delta_vandermonde(N), abs=1e-7)


def test_interlay_delta_exact_values():
    assert interlay_delta(1) == 0.0
    assert interlay_delta(2) == pytest.approx(1 / 8, abs=1e-15)
    assert interlay_delta(4) == pytest.approx(1 / 24, abs=1e-14)
    assert [round(interlay_delta(N), 4) for N in (3, 10, 20)] == [0.0642, 0.0118, 0.0049]
    # decreasing in N
    ds = [interlay_delta(N) for N in range(2, 21)]
    assert all(a > b for a, b in zip(ds, ds[1:]))


@pytest.mark.parametrize("N", [2, 3, 4, 5])
def test_interlay_bound_is_tight_for_zero_samples(N):
    """ε is the polynomial with P(0) = -1 and P(k/N) = 0: it reaches exactly Δ, so no smaller
    interlay can work even for this simplest case."""
    s = np.linspace(0, 1, 200001)
    e = interlay_epsilon(s, N)
    assert e[0] == -1
    assert np.allclose(interlay_epsilon(np.arange(1, N + 1) / N, N), 0, atol=1e-12)
    assert e.max() == pytest.approx(interlay_delta(N), abs=1e-9)
    for c0 in (-0.3, -2.0):
        assert (c0 * -e).max() == pytest.approx(-interlay_delta(N) * c0, abs=1e-9)


@pytest.mark.parametrize("N", [2, 3, 4])
def test_interlay_bound_holds_from_coefficient_condition(N):
    """What F.3 does prove: from (F.22), c ≤ -c_0 Q⁻¹ 1 componentwise, (F.24) P(s) ≤ -Δ P(0)."""
    rng = np.random.default_rng(N)
    k = np.arange(1, N + 1)
    Q = (k[:, None] / N) ** k[None, :]
    q1 = np.linalg.solve(Q, np.ones(N))
    s = np.linspace(0, 1, 5001)
    S = s[:, None] ** k[None, :]
    d = interlay_delta(N)
    for _ in range(2000):
        c0 = -rng.uniform(0.01, 3.0)
        c = -c0 * q1 - rng.exponential(1.0, N) * rng.integers(0, 2, N)
        P_s = c0 + S @ c
        assert P_s.max() <= -d * c0 + 1e-12


def test_sampled_interlay_conditions_are_not_sufficient_in_general():
    """(F.20) ⇒ (F.22) needs Q⁻¹ ≥ 0, which fails; then sampled conditions (F.25)/(F.26) do not
    bound P between the samples. N = 2: P(0) = -1, P(1/2) = -Δ, P(1) = -5 has P(1/4) > 0."""
    for N in (2, 3, 4):
        k = np.arange(1, N + 1)
        Q = (k[:, None] / N) ** k[None, :]
        assert (np.linalg.inv(Q) < 0).any()
    d = interlay_delta(2)
    nodes = np.array([0, 0.5, 1.0])
    coef = np.polynomial.polynomial.polyfit(nodes, [-1.0, -d, -5.0], 2)
    W = sampling_matrix(2, "interlay")
    assert (W @ coef <= 1e-12).all()                              # (F.25), (F.26) hold
    assert np.polynomial.polynomial.polyval(0.25, coef) > 0.1    # but P(1/4) > 0


@pytest.mark.parametrize("N", [2, 3, 5])
def test_dense_check_random_polynomials_two_sided(N):
    """Random polynomials whose samples satisfy a two-sided box lo ≤ P ≤ hi in the sampled form:

    - Bernstein rows (sound): never leave the box on a dense grid;
    - interlay rows (seed): leave it for some (the overshoot is printed), because a swing between
      the samples is bounded by the Lebesgue function of the nodes, not by Δ·(initial distance).
    """
    rng = np.random.default_rng(10 + N)
    s = np.linspace(0, 1, 4001)
    V = s[:, None] ** np.arange(N + 1)[None, :]
    lo, hi = -1.0, 1.0
    Wi, Wb = sampling_matrix(N, "interlay"), bernstein_matrix(N)
    nodes = np.arange(N + 1) / N
    worst_interlay, n_viol, n_tested_b = 0.0, 0, 0
    for _ in range(3000):
        p0 = rng.uniform(lo, hi)
        # interlay: samples in the shrunk box [lo + Δ(p0 - lo), hi - Δ(hi - p0)]
        dl = interlay_delta(N)
        smp = rng.uniform(lo + dl * (p0 - lo), hi - dl * (hi - p0), N)
        c = np.polynomial.polynomial.polyfit(nodes, np.r_[p0, smp], N)
        assert (Wi @ (c - np.r_[hi, np.zeros(N)]) <= 1e-9).all()
        assert (Wi @ (np.r_[lo, np.zeros(N)] - c) <= 1e-9).all()
        over = max((V @ c).max() - hi, lo - (V @ c).min())
        worst_interlay = max(worst_interlay, over)
        n_viol += over > 1e-9
        # Bernstein: coefficients b_j in [lo, hi] (b_0 = p0)
        b = np.r_[p0, rng.uniform(lo, hi, N)]
        cb = np.linalg.solve(Wb, b)
        assert ((V @ cb) <= hi + 1e-9).all() and ((V @ cb) >= lo - 1e-9).all()
        n_tested_b += 1
    print(f"N = {N}: interlay violates the box for {n_viol}/3000 random polynomials, worst "
          f"overshoot {worst_interlay:.3f} of a box of width 2; Bernstein: 0/{n_tested_b}")
    assert n_viol > 0


def _slsqp(H, f, A, b):
    r = minimize(lambda x: 0.5 * x @ H @ x + f @ x, np.zeros(len(f)), jac=lambda x: H @ x + f,
                 constraints=[{"type": "ineq", "fun": lambda x: b - A @ x, "jac": lambda x: -A}],
                 method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
    return r.x, bool(r.success) and (A @ r.x - b).max() < 1e-6


def test_mpc_trajectories_stay_within_continuous_constraints():
    """Constrained optima of qp() (SLSQP), dense grid over [0, T]: with method='bernstein' the
    continuous constraints hold; the seed's interlay rows are printed for comparison (at 220 V,
    where many voltage constraints are active, they are exceeded slightly between samples)."""
    rng = np.random.default_rng(7)
    t = np.linspace(0, 2e-3, 1001)
    for u_max, w_max in ((560.0, W_RATED), (220.0, 1800 * RPM)):
        for method in ("bernstein", "interlay"):
            pr = problem(u_max=u_max, method=method)
            worst_i = worst_u = 0.0
            solved = 0
            for _ in range(60):
                w = rng.uniform(-w_max, w_max)
                i0 = np.array([rng.uniform(pr.i_d_bounds[0], 0), rng.uniform(-8, 8)])
                tau = rng.uniform(-12, 12)
                x, ok = _slsqp(*pr.qp(i0, tau, w))
                if not ok:
                    continue
                solved += 1
                i_traj, U = pr.trajectory(x, i0, w, t)
                worst_i = max(worst_i, i_traj[:, 0].max(), pr.i_d_bounds[0] - i_traj[:, 0].min(),
                              np.abs(i_traj[:, 1]).max() - pr.i_max)
                worst_u = max(worst_u, np.abs(U[:, 0]).max() - pr.u_limit[0],
                              np.abs(U[:, 1]).max() - pr.u_limit[1])
            print(f"u_max = {u_max:.0f} V, {method:9s}: {solved}/60 solved, worst excess "
                  f"i {worst_i:.3g} A, u {worst_u:.3g} V")
            assert solved >= 55
            if method == "bernstein":
                assert worst_i < 1e-6 and worst_u < 1e-5


# -- Ritz parameterization: voltages follow from the model -----------------------------------------
STATES = [((0.0, 0.0), 10.5, 0.0), ((0.0, 0.0), 10.5, 2000 * RPM), ((-1.0, 5.0), -8.0, 2400 * RPM),
          ((-0.5, -3.0), 3.0, -1500 * RPM), ((-2.0, 7.0), 0.0, W_RATED)]


@pytest.mark.parametrize("i0, tau, w", STATES)
def test_unconstrained_voltages_follow_model(i0, tau, w):
    """x = -H⁻¹ f; u(t) of trajectory() satisfies (5.18)/(5.19) with di/dt by finite differences
    (5.17), and the model (5.7)/(5.8) driven by u(t) reproduces i(t)."""
    pr = problem()
    H, f, _, _ = pr.qp(i0, tau, w)
    x = np.linalg.solve(H, -f)
    t = np.linspace(1e-5, pr.T - 1e-5, 50)
    h = 1e-7
    i_traj, U = pr.trajectory(x, i0, w, t)
    Ip, _ = pr.trajectory(x, i0, w, t + h)
    Im, _ = pr.trajectory(x, i0, w, t - h)
    dI = (Ip - Im) / (2 * h)
    we = P.n_p * w
    ud = P.R_s * i_traj[:, 0] + P.L_d * dI[:, 0] - we * P.L_q * i_traj[:, 1]
    uq = P.R_s * i_traj[:, 1] + P.L_q * dI[:, 1] + we * P.L_d * i_traj[:, 0] + we * P.psi_pm
    assert np.allclose(U[:, 0], ud, atol=1e-4 * (1 + abs(U).max()))
    assert np.allclose(U[:, 1], uq, atol=1e-4 * (1 + abs(U).max()))
    assert np.allclose(pr.voltage0(x, i0, w), pr.trajectory(x, i0, w, [0.0])[1][0])
    assert np.allclose(pr.trajectory(x, i0, w, [0.0])[0][0], i0)

    def rhs(tt, i):
        u = pr.trajectory(x, i0, w, [tt])[1][0]
        return [(-P.R_s * i[0] + we * P.L_q * i[1] + u[0]) / P.L_d,
                (-P.R_s * i[1] - we * P.L_d * i[0] - we * P.psi_pm + u[1]) / P.L_q]
    sol = solve_ivp(rhs, (0, pr.T), list(i0), t_eval=t, rtol=1e-10, atol=1e-10)
    assert np.allclose(sol.y.T, i_traj, atol=1e-6)


def test_quadratic_form_equals_cost_functional():
    """½xᵀHx + fᵀx + J_0 equals (5.10) by quadrature, with the end weight T·P_Ctrl(T)."""
    rng = np.random.default_rng(3)
    pr = problem()
    s = np.linspace(0, 1, 20001)
    for _ in range(10):
        i0 = rng.uniform([-3, -8], [0, 8])
        tau, w = rng.uniform(-11, 11), rng.uniform(-W_RATED, W_RATED)
        x = rng.normal(0, 3, pr.nx)
        i_traj, _ = pr.trajectory(x, i0, w, s * pr.T)
        Pc = (C_TAU * i_traj[:, 1] - tau) ** 2
        Pl = np.array([loss_power(P, a, b, w) for a, b in i_traj])
        J = np.trapezoid(Pc + pr.w_L * Pl, s * pr.T) + pr.T * Pc[-1]
        assert pr.cost(x, i0, tau, w) == pytest.approx(J, rel=1e-7)
    H, _, _, _ = pr.qp((0, 0), 0, W_RATED)
    assert np.allclose(H, H.T) and np.linalg.eigvalsh(H).min() > 0        # convex (F.2 proof)


# -- steady state: (F.6), (F.7), (F.8) -------------------------------------------------------------
@pytest.mark.parametrize("rpm", [0, 1000, 2000, 3000, -2000])
@pytest.mark.parametrize("tau", [0.0, 5.25, 10.5])
def test_steady_state_id_is_F6(rpm, tau):
    """From i_d0 = (F.6) the optimal d trajectory stays constant (α_d = 0); the receding-horizon
    loop on the controller's model converges to i_d = (F.6) from i_d = 0 and to equilibrium()."""
    w = rpm * RPM
    pr = problem()
    idopt = optimal_id_steady_state(P, w, tau)
    x = pr.unconstrained((idopt, 2.0), tau, w)
    assert np.abs(x[:pr.n]).max() < 1e-9
    i = np.zeros(2)
    for _ in range(300):
        x = pr.unconstrained(i, tau, w)
        i = pr.predict(i, pr.voltage0(x, i, w), w)
    assert i[0] == pytest.approx(idopt, abs=1e-6)
    assert np.allclose(i, pr.equilibrium(tau, w), atol=1e-6)


@pytest.mark.parametrize("rpm", [0, 2000, 3000])
@pytest.mark.parametrize("tau", [2.0, 10.5, -7.0])
def test_stationary_optimum_of_cost_is_F6_F7_F8(rpm, tau):
    """Minimizing (5.10) over constant trajectories (x = 0, i0 free) gives (F.6), (F.7) and the
    torque (F.8); torque_offset() is (F.8) and its first-order form is close."""
    w = rpm * RPM
    pr = problem()
    r = minimize(lambda i: pr.cost(np.zeros(pr.nx), i, tau, w), [0.0, 0.0], method="BFGS",
                 options={"gtol": 1e-12})
    i_d, i_q, t_opt = steady_state_optimum(P, w, tau)
    assert r.x[0] == pytest.approx(i_d, abs=1e-5)
    assert r.x[1] == pytest.approx(i_q, abs=1e-5)
    assert C_TAU * r.x[1] == pytest.approx(t_opt, abs=1e-4)
    off = torque_offset(P, w, tau)
    assert off == pytest.approx(t_opt - tau, abs=1e-12)
    assert torque_offset(P, w, tau, approx=True) == pytest.approx(off, rel=0.03)
    eq = pr.equilibrium(tau, w)
    print(f"{rpm} rpm, τ* = {tau}: (F.8) τ = {t_opt:.3f} N·m (offset {off:+.3f}); receding-horizon "
          f"equilibrium τ = {C_TAU * eq[1]:.3f} N·m (offset {C_TAU * eq[1] - tau:+.3f})")
    # the closed loop's offset is larger than (F.8)'s (end weight pulls the polynomial, not i0)
    assert abs(C_TAU * eq[1] - tau) > abs(off) or tau == 0


# -- losses at the rated point ---------------------------------------------------------------------
def test_losses_at_rated_point():
    i_q = P.i_q_for_torque(10.5)
    assert i_q == pytest.approx(6.986, abs=1e-3)
    lc = loss_components(P, 0.0, i_q, W_RATED)
    print(f"rated point, i_d = 0: hysteresis {lc.hysteresis:.1f} W (seed 200 W), copper "
          f"{lc.copper:.1f} W (seed 47 W dissertation, 43 W paper)")
    assert lc.hysteresis == pytest.approx(204.8, abs=0.1)
    assert lc.copper == pytest.approx(67.35, abs=0.01)
    assert lc.eddy == 0.0
    assert loss_power(P, 0.0, i_q, W_RATED) == pytest.approx(lc.copper + lc.hysteresis)
    red3000 = loss_reduction(P, W_RATED, 10.5)
    red2000 = loss_reduction(P, 2000 * RPM, 10.5)
    print(f"loss reduction by (F.6) at rated torque: {100 * red3000:.2f} % at 3000 rpm "
          f"(paper ≈ 4 %), {100 * red2000:.2f} % at 2000 rpm (dissertation ≈ 2.5 %)")
    assert red3000 == pytest.approx(0.0214, abs=5e-4)
    assert red2000 == pytest.approx(0.0128, abs=5e-4)
    # (5.12) and its doubling
    assert optimal_id_steady_state(P, W_RATED) == pytest.approx(-2.0251, abs=1e-4)
    assert i_d_min(P) == pytest.approx(-4.0502, abs=1e-4)
    assert problem().i_d_bounds == (pytest.approx(-4.0502, abs=1e-4), 0.0)


def test_loss_model_properties():
    # F.6 minimizes P_Loss over i_d at fixed i_q
    for rpm in (500, 2000, 3000):
        w = rpm * RPM
        ids = np.linspace(-4, 0.5, 45001)
        pl = [loss_power(P, a, 5.0, w) for a in ids]
        assert ids[int(np.argmin(pl))] == pytest.approx(optimal_id_steady_state(P, w), abs=2e-4)
    # direction of rotation does not change the losses; eddy term (5.3) with k_e
    assert loss_power(P, -1, 3, -200.0) == loss_power(P, -1, 3, 200.0)
    psi2 = (P.L_d * -1 + P.psi_pm) ** 2 + (P.L_q * 3) ** 2
    ed = loss_components(P, -1, 3, 200.0, eddy=True, k_e=1e-3).eddy
    assert ed == pytest.approx(1.5 * 1e-3 * (3 * 200.0) ** 2 * psi2)
    assert optimal_id_steady_state(P, 0.0) == 0.0


# -- constraints --------------------------------------------------------------------------------
def test_constraint_structure_and_voltage_rectangle():
    pr = problem()
    assert pr.n_constraints == 28 and pr.nx == 6                 # the seed's 6 parameters, 28 rows
    assert len(set(pr.constraint_names)) == 28
    ud, uq = pr.u_rect_steady                                    # (5.13)/(5.14) at 3000 rpm
    assert ud == (pytest.approx(-58.01, abs=0.01), pytest.approx(54.29, abs=0.01))
    assert uq == (pytest.approx(-340.47, abs=0.01), pytest.approx(322.15, abs=0.01))
    Ud, Uq = pr.u_limit
    assert math.hypot(Ud, Uq) == pytest.approx(560.0)             # corners on the circle
    assert Ud / Uq == pytest.approx(58.01 / 340.47, abs=1e-4)
    assert problem(u_max=330.0).u_limit == (pytest.approx(55.42, abs=0.01),
                                            pytest.approx(325.31, abs=0.01))
    # trapezoid: the slanted side is a chord of the current circle
    tr = problem(current_limit="trapezoid")
    lo = tr.i_d_bounds[0]
    assert 8.0 + tr.trapezoid_slope * lo == pytest.approx(math.sqrt(64 - lo * lo))


@pytest.mark.parametrize("u_max", [560.0, 330.0, 220.0])
def test_zero_torque_steady_state_is_feasible(u_max):
    """x = 0 (hold the current) satisfies all rows at the zero-torque steady state
    i0 = ((F.6), 0), for every speed whose steady voltage fits the rectangle; and the unconstrained
    optimum there is x = 0 with no row active (at standstill i_d = 0 is on its bound)."""
    pr = problem(u_max=u_max)
    for rpm in np.linspace(-3000, 3000, 25):
        w = rpm * RPM
        i0 = (optimal_id_steady_state(P, w), 0.0)
        uss = pr.steady_state_voltage(i0, w)
        H, f, A, b = pr.qp(i0, 0.0, w)
        fits = abs(uss[0]) <= pr.u_limit[0] and abs(uss[1]) <= pr.u_limit[1]
        assert fits == (b >= -1e-9).all()
        if fits:
            x = np.linalg.solve(H, -f)
            assert np.abs(x).max() < 1e-9
            active = pr.active_constraints(x, i0, w)
            if i0[0] == 0.0:                   # standstill: (F.6) = 0 lies on i_d <= 0
                assert all(a.startswith("i_d <= 0") for a in active)
            else:
                assert active == []


@pytest.mark.parametrize("u_max, current_limit", [(560.0, "box"), (220.0, "box"),
                                                  (330.0, "trapezoid")])
def test_feasibility_for_typical_states(u_max, current_limit):
    """Holding the current (x = 0) is feasible exactly when i0 is inside the current limits and
    its steady-state voltage inside the rectangle; those (typical) states all have a feasible QP,
    and an LP finds feasible points also for most other states in the current box."""
    pr = problem(u_max=u_max, current_limit=current_limit)
    rng = np.random.default_rng(11)
    n_typ = n_other = n_other_feas = 0
    for _ in range(400):
        w = rng.uniform(-W_RATED, W_RATED)
        i0 = np.array([rng.uniform(pr.i_d_bounds[0], 0), rng.uniform(-8, 8)])
        if current_limit == "trapezoid" and abs(i0[1]) - pr.trapezoid_slope * i0[0] > 8:
            continue
        _, _, A, b = pr.qp(i0, rng.uniform(-12, 12), w)
        uss = pr.steady_state_voltage(i0, w)
        typical = abs(uss[0]) <= pr.u_limit[0] and abs(uss[1]) <= pr.u_limit[1]
        assert typical == (b >= -1e-9).all()
        lp = linprog(np.zeros(pr.nx), A_ub=A, b_ub=b, bounds=[(None, None)] * pr.nx,
                     method="highs")
        if typical:
            n_typ += 1
            assert lp.status == 0
        else:
            n_other += 1
            n_other_feas += lp.status == 0
    print(f"u_max = {u_max} V, {current_limit}: {n_typ} typical states feasible; "
          f"{n_other_feas}/{n_other} others feasible")
    assert n_typ > 50


# -- helpers for the controller wiring -------------------------------------------------------------
def test_predict_and_voltage_mean():
    pr = problem()
    i0, u, w = np.array([-1.0, 4.0]), np.array([30.0, 250.0]), 2000 * RPM
    we = P.n_p * w

    def rhs(t, i):
        return [(-P.R_s * i[0] + we * P.L_q * i[1] + u[0] - 2.0) / P.L_d,
                (-P.R_s * i[1] - we * P.L_d * i[0] - we * P.psi_pm + u[1] + 1.0) / P.L_q]
    sol = solve_ivp(rhs, (0, T_S), i0, rtol=1e-12, atol=1e-12)
    assert np.allclose(pr.predict(i0, u, w, u_dist=(2.0, -1.0)), sol.y[:, -1], atol=1e-9)
    e = pr.predict(i0, u, w, method="euler", u_dist=(2.0, -1.0))
    assert np.allclose(e, sol.y[:, -1], atol=0.05)
    x = np.random.default_rng(0).normal(0, 3, pr.nx)
    t = np.linspace(0, T_S, 2001)
    assert np.allclose(pr.voltage_mean(x, i0, w),
                       np.trapezoid(pr.trajectory(x, i0, w, t)[1], t, axis=0) / T_S)
    # u_dist adds to the voltage and shifts the voltage rows
    assert np.allclose(pr.voltage0(x, i0, w, (2.0, -1.0)) - pr.voltage0(x, i0, w), (2.0, -1.0))
