"""QP solvers of the MPC (drive_ros.core.mpc.solvers): exactness of daqp, the honest accuracy of
OSQP at eps 1e-3, and the properties of the seeds' 1-norm LP substitute (dissertation 5.2.3).

Random problems: n = 6 variables, m = 28 constraints (the seed's size), H strictly convex,
always feasible, unconstrained optimum inside (reach 0) or 0.5…4 away (active constraints).
Measured numbers are printed (run with ``-s`` to see them) and asserted against the documented
ranges, so a change in solver behaviour fails a test instead of silently changing the report.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from drive_ros.core.mpc.solvers import (
    SOLVER_NAMES, DaqpSolver, OsqpSolver, QPSolver, SeedLPSolver, Solution, bench,
    dense_dual_simplex, kkt_residuals, make_solver, qp_objective, random_mpc_qp)

N, M = 6, 28
REACHES = (0.0, 0.5, 1.0, 2.0, 4.0)


def problems(count, seed, n=N, m=M, cond=1e3):
    rng = np.random.default_rng(seed)
    return [random_mpc_qp(rng, n, m, reach=REACHES[k % len(REACHES)], cond=cond)
            for k in range(count)]


def unconstrained(H, f):
    return np.linalg.solve(H, -f)


def reference_qp(H, f, A, b):
    """Independent reference: SLSQP (tight tolerance), then refined on its active set by solving
    the equality-constrained KKT system exactly; the refined point is checked for primal and dual
    feasibility (then it is *the* optimum of the strictly convex QP)."""
    x0 = np.zeros(len(f))
    res = minimize(lambda x: 0.5 * x @ H @ x + f @ x, x0, jac=lambda x: H @ x + f,
                   constraints=[{"type": "ineq", "fun": lambda x: b - A @ x, "jac": lambda x: -A}],
                   method="SLSQP", options={"ftol": 1e-15, "maxiter": 1000})
    act = np.flatnonzero(np.abs(A @ res.x - b) <= 1e-6 * (1 + np.abs(b)))
    n, k = len(f), len(act)
    K = np.zeros((n + k, n + k))
    K[:n, :n] = H
    K[:n, n:] = A[act].T
    K[n:, :n] = A[act]
    sol = np.linalg.lstsq(K, np.concatenate([-f, b[act]]), rcond=None)[0]
    x = sol[:n]
    lam = np.zeros(len(b))
    lam[act] = sol[n:]
    return x, lam


def brute_force_qp(H, f, A, b):
    """Exact optimum by enumerating active sets (small m only): the unique KKT point."""
    n, m = len(f), len(b)
    for k in range(0, n + 1):
        for act in itertools.combinations(range(m), k):
            act = list(act)
            K = np.zeros((n + k, n + k))
            K[:n, :n] = H
            K[:n, n:] = A[act].T
            K[n:, :n] = A[act]
            try:
                sol = np.linalg.solve(K, np.concatenate([-f, b[act]]))
            except np.linalg.LinAlgError:
                continue
            x, lam_a = sol[:n], sol[n:]
            if np.all(lam_a >= -1e-10) and np.all(A @ x - b <= 1e-10):
                return x
    raise AssertionError("no KKT point found")


def infeasible_variant(H, f, A, b):
    """Replace the last two rows with aᵀx ≤ −1 and −aᵀx ≤ −1 (contradictory)."""
    A2, b2 = A.copy(), b.copy()
    A2[-2], A2[-1] = A[0], -A[0]
    b2[-2:] = -1.0
    return H, f, A2, b2


# ------------------------------------------------------------------------------------------ daqp

def test_daqp_matches_reference_and_kkt():
    solver = DaqpSolver()
    n_active = 0
    for H, f, A, b in problems(60, seed=1):
        sol = solver.solve(H, f, A, b)
        assert sol.status == "optimal"
        x_ref, lam_ref = reference_qp(H, f, A, b)
        ref_kkt = kkt_residuals(H, f, A, b, x_ref, lam_ref)
        assert ref_kkt["primal"] < 1e-9 and ref_kkt["dual"] < 1e-9, ref_kkt  # reference is sound
        scale = 1.0 + np.max(np.abs(x_ref))
        assert np.max(np.abs(sol.x - x_ref)) <= 1e-9 * scale
        k = kkt_residuals(H, f, A, b, sol.x, sol.info["lam"])
        gscale = 1.0 + np.max(np.abs(f))
        assert k["stationarity"] <= 1e-9 * gscale, k
        assert k["primal"] <= 1e-9 and k["dual"] <= 1e-12, k
        assert k["complementarity"] <= 1e-9 * gscale, k
        assert sol.objective == pytest.approx(qp_objective(H, f, sol.x), rel=1e-12, abs=1e-12)
        # positive multiplier ⇒ flagged active
        assert np.all(sol.active[sol.info["lam"] > 1e-8])
        n_active += sol.active.any()
    assert n_active >= 30  # the set really exercises constraints


def test_daqp_and_seed_lp_against_brute_force_small():
    """Independent of scipy: enumerate active sets on n = 3, m = 8."""
    daqp_s, seed_s = DaqpSolver(), SeedLPSolver()
    for H, f, A, b in problems(40, seed=2, n=3, m=8):
        x_bf = brute_force_qp(H, f, A, b)
        x_d = daqp_s.solve(H, f, A, b).x
        assert np.max(np.abs(x_d - x_bf)) <= 1e-9 * (1 + np.max(np.abs(x_bf)))
        s = seed_s.solve(H, f, A, b)
        assert s.objective >= qp_objective(H, f, x_bf) - 1e-9 * (1 + abs(s.objective))


def test_daqp_warm_start_same_solutions():
    rng = np.random.default_rng(5)
    H, f, A, b = random_mpc_qp(rng, reach=2.0)
    cold, warm = DaqpSolver(), DaqpSolver(warm_start=True)
    it_cold = it_warm = 0
    for _ in range(50):  # slowly varying problem, as between MPC samples
        f = f + 0.01 * np.sqrt(np.mean(f ** 2)) * rng.normal(size=N)
        b = b + 0.01 * rng.normal(size=M)
        sc, sw = cold.solve(H, f, A, b), warm.solve(H, f, A, b)
        assert sc.status == sw.status == "optimal"
        assert np.max(np.abs(sc.x - sw.x)) <= 1e-9
        it_cold += sc.iterations
        it_warm += sw.iterations
    print(f"\ndaqp iterations on a slowly varying sequence: cold {it_cold}, warm {it_warm}")
    assert it_warm < it_cold


def test_daqp_settings_passed():
    H, f, A, b = problems(5, seed=9)[4]  # reach 4: several active constraints
    sol = DaqpSolver(iter_limit=1).solve(H, f, A, b)
    assert sol.status == "max_iter"
    assert np.all(np.isnan(sol.x))


# ------------------------------------------------------------------------------------------ osqp

def test_osqp_accuracy_reported_honestly():
    """OSQP guarantees its residual tolerances, not an x error of 1e-3: measure how many
    solutions are farther than 1e-3 from the exact optimum."""
    osqp_s, daqp_s = OsqpSolver(), DaqpSolver()
    errs, viols = [], []
    for H, f, A, b in problems(200, seed=3):
        s = osqp_s.solve(H, f, A, b)
        assert s.status == "optimal", s.status
        x_ex = daqp_s.solve(H, f, A, b).x
        errs.append(np.max(np.abs(s.x - x_ex)))
        # what OSQP does guarantee (eps_abs = eps_rel = 1e-3, unscaled termination):
        Ax = A @ s.x
        viol = np.max(Ax - b)
        viols.append(viol)
        assert viol <= 1e-3 + 1e-3 * max(np.max(np.abs(Ax)), np.max(np.abs(b))) + 1e-9
        y = s.info["y"]
        dres = np.max(np.abs(H @ s.x + f + A.T @ y))
        assert dres <= 1e-3 + 1e-3 * max(np.max(np.abs(H @ s.x)), np.max(np.abs(A.T @ y)),
                                         np.max(np.abs(f))) + 1e-9
    errs = np.asarray(errs)
    frac = float(np.mean(errs > 1e-3))
    print(f"\nosqp eps 1e-3: {100 * frac:.1f} % of 200 solutions off by > 1e-3 (∞-norm); "
          f"median err {np.median(errs):.2e}, p90 {np.percentile(errs, 90):.2e}, "
          f"max {errs.max():.2e}; max violation {max(viols):.2e}")
    # documented range (module docstring): a sizeable fraction, not exact, not garbage
    assert 0.05 <= frac <= 0.75
    assert np.median(errs) < 1e-2
    assert max(viols) > 1e-6  # it really is only feasible to its tolerance


def test_osqp_tight_eps_and_update_path_exact():
    """With tight eps OSQP converges to the exact optimum, also through the cached-workspace
    update path when H and A values change between calls (checks the P/A data ordering)."""
    s = make_solver("osqp", eps_abs=1e-9, eps_rel=1e-9, max_iter=200000, polish=True)
    d = DaqpSolver()
    for H, f, A, b in problems(15, seed=4, cond=30):
        so = s.solve(H, f, A, b)
        assert so.status == "optimal"
        assert np.max(np.abs(so.x - d.solve(H, f, A, b).x)) <= 1e-5
    assert s._solver is not None  # one workspace, updated in place


# ------------------------------------------------------------------------------------ seed LP

def test_seed_lp_equals_qp_when_unconstrained_feasible():
    seed_s, daqp_s = SeedLPSolver(), DaqpSolver()
    count = 0
    for H, f, A, b in problems(100, seed=6):
        x0 = unconstrained(H, f)
        if np.any(A @ x0 > b):
            continue
        count += 1
        s = seed_s.solve(H, f, A, b)
        assert s.status == "optimal" and s.iterations == 0  # returned directly, no LP
        assert s.info["lp_backend"] is None
        assert np.max(np.abs(s.x - x0)) <= 1e-10 * (1 + np.max(np.abs(x0)))
        assert np.max(np.abs(s.x - daqp_s.solve(H, f, A, b).x)) <= 1e-9 * (1 + np.max(np.abs(x0)))
    assert count >= 15


def test_seed_lp_feasible_suboptimal_and_bounded():
    """Always feasible; cost ≥ the QP's; least-distance cost ‖β‖² at most n times the QP's
    (‖β‖₂ ≤ ‖β‖₁ ≤ ‖β_qp‖₁ ≤ √n‖β_qp‖₂); differs from the QP in most constrained instances."""
    seed_s, daqp_s = SeedLPSolver(), DaqpSolver()
    excess, differs = [], []
    for H, f, A, b in problems(300, seed=7):
        s = seed_s.solve(H, f, A, b)
        q = daqp_s.solve(H, f, A, b)
        assert s.status == "optimal"
        assert np.max(A @ s.x - b) <= 1e-9 * (1 + np.max(np.abs(b)))
        assert s.objective >= q.objective - 1e-9 * (1 + abs(q.objective))
        j0 = qp_objective(H, f, unconstrained(H, f))
        jqp, jlp = q.objective - j0, s.objective - j0
        assert jlp <= N * jqp + 1e-9 * (1 + abs(j0))
        if jqp > 1e-9 * (1 + abs(j0)):
            excess.append(jlp / jqp - 1.0)
            differs.append(np.max(np.abs(s.x - q.x)) > 1e-6)
        if s.iterations > 0:
            assert s.info["lp_objective"] == pytest.approx(np.abs(s.info["beta"]).sum())
    e = np.asarray(excess)
    frac_diff = float(np.mean(differs))
    print(f"\nseed LP over {len(e)} constrained instances: least-distance cost excess "
          f"median {100 * np.median(e):+.1f} %, p90 {100 * np.percentile(e, 90):+.1f} %, "
          f"max {100 * e.max():+.1f} %; x differs from the QP in {100 * frac_diff:.0f} %")
    assert len(e) >= 100
    assert frac_diff > 0.5                   # "differs in most constrained instances"
    assert 0.0 < np.median(e) < 1.0          # suboptimal, but not wildly
    assert e.max() <= N - 1 + 1e-9


def test_dense_simplex_matches_highs():
    """The own dense dual simplex against scipy's HiGHS dual simplex: same LP optimum value
    (vertices may differ when the optimum is not unique) and the same infeasibility verdicts."""
    dense, highs = SeedLPSolver(lp="dense"), SeedLPSolver(lp="highs-ds")
    for H, f, A, b in problems(120, seed=8) + [infeasible_variant(*p) for p in problems(10, 11)]:
        sd, sh = dense.solve(H, f, A, b), highs.solve(H, f, A, b)
        assert sd.status == sh.status
        if sd.status == "optimal" and sd.iterations > 0:
            assert sd.info["lp_objective"] == pytest.approx(sh.info["lp_objective"], rel=1e-8,
                                                            abs=1e-10)
            assert sd.info["lp_backend"] == "dense"
    # raw LPs with c ≥ 0, random signs of h (some infeasible)
    rng = np.random.default_rng(12)
    verdicts = set()
    for _ in range(200):
        G = rng.normal(size=(10, 6))
        h = rng.normal(size=10)
        c = rng.uniform(0, 2, size=6)
        z, st, _ = dense_dual_simplex(G, h, c)
        ref = linprog(c, A_ub=G, b_ub=h, bounds=(0, None), method="highs-ds")
        verdicts.add(st)
        assert st == {0: "optimal", 2: "infeasible"}[ref.status]
        if st == "optimal":
            assert np.all(z >= -1e-12) and np.all(G @ z <= h + 1e-9)
            assert c @ z == pytest.approx(ref.fun, rel=1e-8, abs=1e-10)
    assert verdicts == {"optimal", "infeasible"}


# ------------------------------------------------------------------------------------- common

@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_infeasible_returns_status_and_recovers(name):
    solver = make_solver(name)
    ref = DaqpSolver()
    for H, f, A, b in problems(5, seed=10):
        si = solver.solve(*infeasible_variant(H, f, A, b))
        assert si.status == "infeasible"
        assert np.all(np.isnan(si.x)) and np.isnan(si.objective) and not si.active.any()
        assert si.solve_time_s > 0
        sf = solver.solve(H, f, A, b)  # the cached / warm state must not be poisoned
        assert sf.status == "optimal"
        if name == "osqp":  # approximate: only its tolerance is guaranteed
            assert np.max(A @ sf.x - b) <= 2e-3
        else:  # deterministic: same answer as a fresh instance
            fresh = make_solver(name).solve(H, f, A, b)
            assert np.max(np.abs(sf.x - fresh.x)) <= 1e-12
            assert np.max(A @ sf.x - b) <= 1e-9
        if name == "daqp":
            assert np.max(np.abs(sf.x - ref.solve(H, f, A, b).x)) <= 1e-12


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_nonconvex_no_exception(name):
    H, f, A, b = problems(3, seed=13)[2]
    solver = make_solver(name)
    assert solver.solve(-H, f, A, b).status == "nonconvex"
    assert solver.solve(H, f, A, b).status == "optimal"


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_solution_fields(name):
    solver = make_solver(name)
    assert isinstance(solver, QPSolver)
    for H, f, A, b in problems(10, seed=14):
        s = solver.solve(H, f, A, b)
        assert isinstance(s, Solution)
        assert s.x.shape == (N,) and s.active.shape == (M,) and s.active.dtype == bool
        assert np.isfinite(s.solve_time_s) and 0 < s.solve_time_s < 5.0
        assert isinstance(s.iterations, int) and s.iterations >= 0
        assert s.objective == pytest.approx(qp_objective(H, f, s.x), rel=1e-12, abs=1e-12)
        tol = solver.active_tol
        np.testing.assert_array_equal(s.active, np.abs(A @ s.x - b) <= tol * (1 + np.abs(b)))
    # constrained problems have active constraints in every solver's answer
    H, f, A, b = problems(5, seed=15)[4]
    assert solver.solve(H, f, A, b).active.any()


def test_make_solver():
    assert isinstance(make_solver("seed_lp"), SeedLPSolver)
    assert isinstance(make_solver("daqp"), DaqpSolver)
    o = make_solver("osqp", eps_abs=1e-5)
    assert isinstance(o, OsqpSolver) and o.osqp_settings["eps_abs"] == 1e-5
    assert o.osqp_settings["polishing"] is False and o.osqp_settings["warm_starting"] is True
    assert make_solver("seed_lp", lp="highs-ds").lp == "highs-ds"
    with pytest.raises(ValueError):
        make_solver("quadprog")
    with pytest.raises(ValueError):
        SeedLPSolver(lp="simplex")


def test_bench_runs():
    r = bench(n_problems=10)
    assert set(r) == set(SOLVER_NAMES)
    for d in r.values():
        assert d["n"] == 10 and d["median_s"] > 0 and d["p99_s"] >= d["median_s"]
        assert sum(d["statuses"].values()) == 10
    assert r["daqp"]["max_err"] == 0.0  # same algorithm as the reference
