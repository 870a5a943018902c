"""Solvers for the MPC's quadratic program (seed dissertation 5.2.2–5.2.4, EPE paper section III).

Problem form shared by every solver of this module::

    minimize    ½ xᵀ H x + fᵀ x
    subject to  A x ≤ b                      H symmetric positive definite (n ≈ 6, m ≈ 28)

The seed writes the cost as ``J = αᵀ Q α + qᵀ α + q₀`` (5.20); in this form ``H = 2Q`` and
``f = q`` (q₀ is dropped: it does not move the minimizer).

Three solvers, one interface (``solver.solve(H, f, A, b) -> Solution``):

``SeedLPSolver`` — the seeds' suboptimal method (5.23)–(5.29)
    1. unconstrained optimum  x₀ = −H⁻¹ f           (5.23: α₀* = −½ Q⁻¹ q); if A x₀ ≤ b it is
       returned directly, no LP is run (the seed's "a difference only appears if a constraint is
       active").
    2. Cholesky least-distance transform  β = R (x − x₀)  with  RᵀR = Q = H/2  (5.24)–(5.25), so
       that  J − J(x₀) = βᵀβ  (5.26).
    3. 1-norm linearization  βᵀβ ≈ Σ|βᵢ|  (5.27), with  β = β⁺ − β⁻,  β⁺, β⁻ ≥ 0 — a 2n-variable LP
       (12 variables for n = 6, the seed's Table 5.1 row "12 parameters, 28 constraints")::

           minimize 1ᵀ(β⁺ + β⁻)   s.t.  A R⁻¹ (β⁺ − β⁻) ≤ b − A x₀,   β⁺, β⁻ ≥ 0

    4. back-transform  x = x₀ + R⁻¹ β*  (5.29).

    The LP is solved by a simplex, as in the seed ([PTVF92] there). Two back ends:
    ``lp="dense"`` (default) is a small dense *dual* simplex written here: the cost vector is
    all ones, so the slack basis (β = 0, i.e. x = x₀) is dual feasible from the start and the
    dual simplex only has to restore primal feasibility of the violated rows — exactly the
    "start from the unconstrained optimum and include the constraints" picture of the seed.
    Dantzig pricing (most violated row) with a switch to Bland's rule after ``m + 2n`` pivots
    against cycling; on an iteration limit or a numerical failure it falls back to HiGHS.
    ``lp="highs-ds"`` is ``scipy.optimize.linprog(method="highs-ds")`` (HiGHS dual simplex).
    Both are tested against each other (same LP optimum value; the LP optimum is often not unique,
    so the two may return different, equally good vertices).

    The result is feasible but *suboptimal* for the QP whenever a constraint is active: the
    1-norm and the 2-norm least-distance problems have different minimizers. Bound: since
    ‖β_lp‖₂ ≤ ‖β_lp‖₁ ≤ ‖β_qp‖₁ ≤ √n ‖β_qp‖₂, the least-distance cost satisfies
    ‖β_lp‖² ≤ n ‖β_qp‖²  (cf. the seed's worst case  J' = J₀ + 2n J_C  (5.28)).
    Measured on :func:`random_mpc_qp` (cond(H) up to 1e3, :func:`bench`, 3 × 500 problems, ~63 %
    of them constrained): in the constrained instances x differs from the QP optimum in 97–99 %,
    and the least-distance cost ‖β‖² (= J − J₀, the cost the constraints add) is +23…29 % above
    the QP's in the median, ~+100 % at p90 and up to +230…290 % (bound: +500 % for n = 6).
    On the MPC QP of :class:`~drive_ros.core.mpc.problem.MPCProblem` (600 random operating points,
    u_max 560 V / 330 V; 55–70 % constrained): the least-distance excess is +15…40 % median, up to
    +114 %; relative to the *total* MPC cost J (q₀ included) it is only +0.02…0.03 % median,
    +0.3…1.8 % p90, up to +2.8…6.8 % — the applied voltage u(0) differs from the QP's by
    2.6–4.7 V at p90, up to 17–38 V. (An earlier note quoted "+2 % median, up to +57 %" without
    saying which metric.) Note that the 1-norm, unlike the 2-norm, depends on the
    orientation of the β coordinates, i.e. on the choice of the Cholesky factor.

``DaqpSolver`` — exact QP, dual active-set (``daqp``, reused ``daqp.Model`` workspace)
    Solutions agree with an independent reference (SLSQP + exact active-set refinement, and a
    brute-force active-set enumeration on small problems) to < 1e-9 and satisfy the KKT
    conditions with residuals ~1e-13. An indefinite H that arrives through the cached workspace
    (``update``) is only noticed after daqp's iteration limit (~10 ms), then confirmed by a fresh
    setup and reported as ``"nonconvex"``.
    ``warm_start=True`` keeps the previous active set as the initial working set (daqp's own
    mechanism); for unrelated consecutive problems this costs iterations, for slowly varying MPC
    problems it saves a few. Default off (the seed, 5.2.2: a reference step changes the problem
    drastically, so warm start helps only marginally).

``OsqpSolver`` — ADMM first-order QP solver (``osqp`` 1.1.3)
    Accuracy, honestly: with the defaults ``eps_abs = eps_rel = 1e-3`` (no polishing) OSQP stops
    when its primal/dual *residuals* are below ~1e-3 (+ 1e-3 relative); that does **not** bound
    the error of x by 1e-3. Measured against daqp (∞-norm of x, :func:`bench`): 50–60 % of the
    solutions are off by > 1e-3 on :func:`random_mpc_qp` with cond(H) up to 1e3 (median error
    ~1e-3, max ~0.2–0.3), ~18 % with cond(H) ≤ 10 (an earlier note quoted 10–20 %). Constraints are
    violated by up to ~3e-3 (feasible only to the tolerance). ``polish=True`` roughly halves the
    fraction; eps 1e-5 brings it to ~2 % at ~2× the iterations.
    On the SI-unit MPC QP of :class:`~drive_ros.core.mpc.problem.MPCProblem` (power basis,
    cond(H) ≈ 5e5; 600 random operating points, u_max 560 V / 330 V) it is much worse: 97–98 %
    of the x are off by > 1e-3 A (median ~5–10 A in the Ritz coefficients), the applied voltage
    u(0) is off by 4–9 V in the median and up to ~50 V, rows are violated by up to ~0.2–0.7 V, and
    the cost is +0.03…0.06 % (median) / up to +6 % off. eps 1e-5 still leaves u(0) errors of a
    few V at p90. Use daqp (exact) for anything quantitative; OSQP is here as the "generic
    first-order solver" comparison.
    Status ``"optimal"`` means "OSQP_SOLVED to its tolerances". The workspace is kept and only
    ``q``/``u`` (and ``P``/``A`` values, when they changed) are updated between calls, so the
    previous iterate warm-starts the next solve (``warm_start=True``).

Common conventions
    * ``Solution.x`` is ``NaN`` when there is no usable point (``"infeasible"``, ``"nonconvex"``,
      ``"error"``, and daqp's ``"max_iter"``); OSQP's ``"inaccurate"``/``"max_iter"`` return its
      last iterate. No solver raises on an infeasible or non-convex problem.
    * ``Solution.active`` is the mask ``|A x − b| ≤ active_tol · (1 + |b|)`` evaluated on the
      returned x (for OSQP the default ``active_tol`` is its ``eps_abs``).
    * ``Solution.objective`` is ½ xᵀHx + fᵀx at the returned x (``NaN`` if there is none),
      computed on first access.
    * ``Solution.solve_time_s`` is the wall time of the whole ``solve`` call
      (``time.perf_counter``), Python overhead and data copies included — what a Python controller
      would pay per sample.

No rclpy here (drive_ros/core is ROS-free).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

__all__ = [
    "Solution",
    "QPSolver",
    "SeedLPSolver",
    "DaqpSolver",
    "OsqpSolver",
    "make_solver",
    "SOLVER_NAMES",
    "qp_objective",
    "kkt_residuals",
    "dense_dual_simplex",
    "random_mpc_qp",
    "bench",
]

OPTIMAL = "optimal"
INFEASIBLE = "infeasible"
MAX_ITER = "max_iter"
NONCONVEX = "nonconvex"
INACCURATE = "inaccurate"
ERROR = "error"


@dataclass
class Solution:
    """Result of one QP solve.

    ``status``: ``"optimal"`` | ``"infeasible"`` | ``"max_iter"`` | ``"nonconvex"`` |
    ``"inaccurate"`` (OSQP solved-inaccurate) | ``"error"``.
    ``iterations``: solver iterations (simplex pivots for the seed LP, 0 when the unconstrained
    optimum was feasible; active-set iterations for daqp; ADMM iterations for OSQP).
    ``info``: solver-specific extras (e.g. ``lam`` multipliers for daqp, ``y`` for OSQP,
    ``lp_backend``/``lp_objective`` for the seed LP, ``raw_status``).
    ``qp``: the ``(H, f)`` given to ``solve``, not copied: :attr:`objective` is computed from them
    on first access (a controller that never reads it does not pay for it).
    """

    x: np.ndarray
    status: str
    iterations: int
    active: np.ndarray
    solve_time_s: float
    info: dict = field(default_factory=dict)
    qp: tuple | None = field(default=None, repr=False)

    @cached_property
    def objective(self) -> float:
        """½ xᵀHx + fᵀx at ``x`` (``NaN`` if there is no point)."""
        if self.qp is None or not np.isfinite(self.x).all():
            return float("nan")
        H, f = self.qp
        return float(self.x.dot(0.5 * H.dot(self.x) + f))

    @property
    def ok(self) -> bool:
        """True iff ``status == "optimal"`` (OSQP: solved to its eps, see the module docstring).

        OSQP's ``"inaccurate"``/``"max_iter"`` iterates are returned in ``x`` but are not ``ok``."""
        return self.status == OPTIMAL


def qp_objective(H: np.ndarray, f: np.ndarray, x: np.ndarray) -> float:
    """½ xᵀ H x + fᵀ x."""
    return float(0.5 * x @ H @ x + f @ x)


def kkt_residuals(H, f, A, b, x, lam) -> dict:
    """KKT residuals of (x, λ) for ``min ½xᵀHx + fᵀx s.t. Ax ≤ b``.

    Returns the ∞-norms of stationarity ``Hx + f + Aᵀλ``, primal infeasibility ``max(Ax − b, 0)``,
    dual infeasibility ``max(−λ, 0)`` and complementarity ``λᵢ (bᵢ − aᵢx)``.
    """
    H, f, A, b, x, lam = (np.asarray(v, dtype=float) for v in (H, f, A, b, x, lam))
    r = A @ x - b
    return {
        "stationarity": float(np.max(np.abs(H @ x + f + A.T @ lam), initial=0.0)),
        "primal": float(np.max(np.maximum(r, 0.0), initial=0.0)),
        "dual": float(np.max(np.maximum(-lam, 0.0), initial=0.0)),
        "complementarity": float(np.max(np.abs(lam * r), initial=0.0)),
    }


class QPSolver:
    """Base class: ``solve(H, f, A, b) -> Solution``; subclasses implement ``_solve``.

    ``reset()`` drops any warm-start state (cached workspace, previous iterate/active set).
    ``active_tol`` sets the tolerance of ``Solution.active`` (relative: ``tol · (1 + |bᵢ|)``).
    """

    name = "base"

    def __init__(self, active_tol: float = 1e-7):
        self.active_tol = float(active_tol)

    def reset(self) -> None:  # pragma: no cover - trivial default
        pass

    def _solve(self, H, f, A, b) -> tuple[np.ndarray, str, int, dict]:
        """``(x, status, iterations, info)``; ``x`` a fresh array (the Solution keeps it)."""
        raise NotImplementedError

    def solve(self, H, f, A, b) -> Solution:
        t0 = time.perf_counter()
        H = np.ascontiguousarray(H, dtype=float)
        f = np.ascontiguousarray(f, dtype=float).ravel()
        n = f.shape[0]
        A = np.ascontiguousarray(A, dtype=float).reshape(-1, n)
        b = np.ascontiguousarray(b, dtype=float).ravel()
        if H.shape != (n, n) or b.shape[0] != A.shape[0]:
            raise ValueError(f"inconsistent shapes H{H.shape} f{f.shape} A{A.shape} b{b.shape}")
        try:
            x, status, iters, info = self._solve(H, f, A, b)
        except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:  # never raise on data
            x, status, iters, info = np.full(n, np.nan), ERROR, 0, {"error": repr(exc)}
        x = np.asarray(x, dtype=float)
        if all(map(math.isfinite, x.tolist())):  # cheaper than a ufunc for n ≈ 6
            active = np.abs(A.dot(x) - b) <= self.active_tol * (1.0 + np.abs(b))
        else:
            active = np.zeros(A.shape[0], dtype=bool)
        return Solution(x=x, status=status, iterations=int(iters), active=active,
                        solve_time_s=time.perf_counter() - t0, info=info, qp=(H, f))


# ---------------------------------------------------------------------------------------------
# Seed method: unconstrained optimum + Cholesky least-distance + 1-norm LP (5.23)–(5.29)
# ---------------------------------------------------------------------------------------------

def dense_dual_simplex(G: np.ndarray, h: np.ndarray, c: np.ndarray, *, tol: float = 1e-9,
                       max_iter: int | None = None, bland_after: int | None = None):
    """Dense dual simplex for ``min cᵀz s.t. G z ≤ h, z ≥ 0`` with ``c ≥ 0``.

    With c ≥ 0 the all-slack basis (z = 0) is dual feasible, so no phase 1 is needed; each pivot
    removes (part of) the most violated row's infeasibility while keeping the reduced costs ≥ 0.
    Dantzig's rule for the leaving row, min-ratio test (ties → smallest index) for the entering
    column, Bland's rule (smallest infeasible basic index) after ``bland_after`` pivots.

    Returns ``(z, status, iterations)`` with status ``"optimal"``, ``"infeasible"`` (a violated
    row whose nonbasic coefficients are all ≥ 0: dual unbounded) or ``"max_iter"``.
    """
    G = np.asarray(G, dtype=float)
    m, N = G.shape
    if np.any(c < -tol):
        raise ValueError("dense_dual_simplex needs c >= 0 (dual feasible slack basis)")
    if max_iter is None:
        max_iter = 20 * (m + N)
    if bland_after is None:
        bland_after = m + N
    # tableau [G | I | h], reduced-cost row [c | 0 | -obj]
    T = np.zeros((m + 1, N + m + 1))
    T[:m, :N] = G
    T[:m, N:N + m] = np.eye(m)
    T[:m, -1] = h
    T[m, :N] = c
    basis = np.arange(N, N + m)
    it = 0
    while True:
        rhs = T[:m, -1]
        infeas = rhs < -tol
        if not infeas.any():
            z = np.zeros(N + m)
            z[basis] = rhs
            return z[:N], OPTIMAL, it
        if it >= max_iter:
            return None, MAX_ITER, it
        if it < bland_after:
            r = int(np.argmin(rhs))
        else:
            cand = np.flatnonzero(infeas)
            r = int(cand[np.argmin(basis[cand])])
        row = T[r, :-1]
        neg = row < -tol
        if not neg.any():
            return None, INFEASIBLE, it
        ratios = np.full(row.shape, np.inf)
        ratios[neg] = T[m, :-1][neg] / -row[neg]
        j = int(np.argmin(ratios))  # first minimum → smallest index among ties
        piv = T[r, j]
        T[r] /= piv
        col = T[:, j].copy()
        col[r] = 0.0
        T -= np.outer(col, T[r])
        basis[r] = j
        it += 1


class SeedLPSolver(QPSolver):
    """The seeds' near-optimal LQ algorithm (dissertation 5.2.3, EPE paper III): feasible, exact
    when no constraint is active, suboptimal (1-norm least distance) otherwise.

    ``lp``: ``"dense"`` (own dense dual simplex, HiGHS fallback) or ``"highs-ds"`` (scipy linprog,
    HiGHS dual simplex). ``feas_tol``: tolerance for accepting the unconstrained optimum as
    feasible (relative, ``A x₀ ≤ b + feas_tol (1 + |b|)``). ``lp_tol``: pivot/feasibility tolerance
    of the dense simplex (on row-normalized constraints) and primal/dual feasibility tolerance
    passed to HiGHS. No warm start (the seed has none; the LP always starts from x₀); the Cholesky
    factor is cached while H stays the same.
    """

    name = "seed_lp"

    def __init__(self, lp: str = "dense", feas_tol: float = 1e-9, lp_tol: float = 1e-9,
                 active_tol: float = 1e-7, max_iter: int | None = None):
        super().__init__(active_tol)
        if lp not in ("dense", "highs-ds"):
            raise ValueError(f"lp must be 'dense' or 'highs-ds', not {lp!r}")
        self.lp = lp
        self.feas_tol = float(feas_tol)
        self.lp_tol = float(lp_tol)
        self.max_iter = max_iter
        self.reset()

    def reset(self) -> None:
        self._H = None  # cached factorization of the last H (the only state; no warm start)
        self._Rinv = None

    def _lp_highs(self, G, h, c):
        from scipy.optimize import linprog

        res = linprog(c, A_ub=G, b_ub=h, bounds=(0, None), method="highs-ds",
                      options={"primal_feasibility_tolerance": max(self.lp_tol, 1e-10),
                               "dual_feasibility_tolerance": max(self.lp_tol, 1e-10)})
        status = {0: OPTIMAL, 1: MAX_ITER, 2: INFEASIBLE}.get(res.status, ERROR)
        iters = int(getattr(res, "nit", 0) or 0)
        return (res.x if status == OPTIMAL else None), status, iters

    def _solve(self, H, f, A, b):
        n = f.shape[0]
        if self._H is not None and self._H.shape == H.shape and np.array_equal(H, self._H):
            Rinv = self._Rinv  # H unchanged since the last call: reuse the factorization
        else:
            Q = 0.25 * (H + H.T)  # the seed's Q = H/2 (symmetrized)
            try:
                # upper R with RᵀR = Q: the seed's A in (5.24)–(5.25) ("Aᵀ = Cholesky(Qᵀ)")
                R = np.linalg.cholesky(Q).T
            except np.linalg.LinAlgError:
                self._H = None
                return np.full(n, np.nan), NONCONVEX, 0, {"lp_backend": None}
            Rinv = np.linalg.inv(R)  # 6×6 triangular; cheaper than repeated triangular solves
            self._H, self._Rinv = H.copy(), Rinv
        # (5.23) α₀* = −½ Q⁻¹ q  with  Q⁻¹ = R⁻¹R⁻ᵀ   (⇔ x₀ = −H⁻¹ f)
        x0 = -0.5 * Rinv.dot(Rinv.T.dot(f))
        slack = b - A.dot(x0)
        if A.shape[0] == 0 or (slack >= -self.feas_tol * (1.0 + np.abs(b))).all():
            return x0, OPTIMAL, 0, {"lp_backend": None, "lp_objective": 0.0, "x_unconstrained": x0}
        # constraints in β: A (x₀ + R⁻¹β) ≤ b  ⇔  (A R⁻¹) β ≤ b − A x₀   (5.24)
        B = A.dot(Rinv)
        scale = np.sqrt(np.einsum("ij,ij->i", B, B))
        scale[scale == 0.0] = 1.0
        Bn = B / scale[:, None]  # row normalization: same LP, better conditioned pivots
        hn = slack / scale
        G = np.hstack([Bn, -Bn])  # β = β⁺ − β⁻  (5.27)
        c = np.ones(2 * n)
        backend = self.lp
        if self.lp == "dense":
            z, status, iters = dense_dual_simplex(G, hn, c, tol=self.lp_tol, max_iter=self.max_iter)
            if status == MAX_ITER:
                backend = "highs-ds (fallback)"
                z, status, it2 = self._lp_highs(G, hn, c)
                iters += it2
        else:
            z, status, iters = self._lp_highs(G, hn, c)
        info = {"lp_backend": backend, "x_unconstrained": x0}
        if status != OPTIMAL:
            return np.full(n, np.nan), status, iters, info
        beta = z[:n] - z[n:]
        info["lp_objective"] = float(np.abs(beta).sum())
        info["beta"] = beta
        x = x0 + Rinv.dot(beta)  # (5.29) α = α₀* + A⁻¹β*
        return x, OPTIMAL, iters, info


# ---------------------------------------------------------------------------------------------
# daqp: exact dual active-set QP
# ---------------------------------------------------------------------------------------------

_DAQP_STATUS = {1: OPTIMAL, 2: OPTIMAL, -1: INFEASIBLE, -2: ERROR, -3: ERROR, -4: MAX_ITER,
                -5: NONCONVEX, -6: ERROR, -7: MAX_ITER}


class DaqpSolver(QPSolver):
    """Exact QP with daqp (dual active-set, Arnström et al.), ``daqp.Model`` workspace reused
    between calls of the same dimensions.

    ``warm_start``: start from the previous active set (else every solve starts cold from the
    empty working set). ``settings`` are passed to daqp (e.g. ``primal_tol``, ``iter_limit``).
    ``Solution.info["lam"]`` holds the multipliers (λ ≥ 0, Hx + f + Aᵀλ = 0).
    """

    name = "daqp"

    def __init__(self, warm_start: bool = False, active_tol: float = 1e-7, **settings):
        super().__init__(active_tol)
        import daqp  # noqa: F401  (fail early if missing)

        self.warm_start = bool(warm_start)
        self.settings = dict(settings)
        self.reset()

    def reset(self) -> None:
        self._model = None
        self._shape = None
        self._last_ok = False
        self._cold = None  # sense flags of an empty working set (daqp copies, never writes them)

    def _setup(self, H, f, A, b) -> int:
        import daqp

        self._model = daqp.Model()
        flag, _ = self._model.setup(H, f, A, b)
        if self.settings:
            s = self._model.settings
            s.update(self.settings)
            self._model.settings = s
        self._shape = (H.shape[0], A.shape[0])
        self._last_ok = False
        self._cold = np.zeros(A.shape[0], dtype=np.int32)
        if flag < 0:
            self.reset()
        return int(flag)

    def _solve(self, H, f, A, b):
        n, m = f.shape[0], A.shape[0]
        if m == 0:  # daqp handles it, but keep the path trivial
            x = np.linalg.solve(H, -f)
            return x, OPTIMAL, 0, {"lam": np.zeros(0), "raw_status": None}
        fresh = self._model is None or self._shape != (n, m)
        if fresh:
            flag = self._setup(H, f, A, b)
            if flag < 0:
                return np.full(n, np.nan), _DAQP_STATUS.get(flag, ERROR), 0, {"raw_status": flag}
        elif self.warm_start and self._last_ok:
            self._model.update(H=H, f=f, A=A, bupper=b)
        else:  # cold: empty working set
            self._model.update(H=H, f=f, A=A, bupper=b, sense=self._cold)
        x, _fval, flag, info = self._model.solve()
        if not fresh and int(flag) in (-2, -4):
            # daqp's update(H=...) does not re-check definiteness: an indefinite H shows up as
            # cycling / iteration limit. Confirm with a fresh setup (which reports "nonconvex").
            flag = self._setup(H, f, A, b)
            if flag < 0:
                return np.full(n, np.nan), _DAQP_STATUS.get(flag, ERROR), 0, {"raw_status": flag}
            x, _fval, flag, info = self._model.solve()
        st = _DAQP_STATUS.get(int(flag), ERROR)
        self._last_ok = st == OPTIMAL
        out = {"raw_status": int(flag), "lam": info["lam"]}  # daqp returns fresh arrays
        if st != OPTIMAL:
            if st == NONCONVEX:
                self.reset()
            return np.full(n, np.nan), st, int(info["iterations"]), out
        return x, st, int(info["iterations"]), out


# ---------------------------------------------------------------------------------------------
# OSQP: ADMM, approximate
# ---------------------------------------------------------------------------------------------

class OsqpSolver(QPSolver):
    """QP with OSQP 1.1.3 (ADMM). Approximate: see the module docstring for the measured
    accuracy — with eps 1e-3 a large fraction of the solutions is off by more than 1e-3.

    ``eps_abs``, ``eps_rel``, ``warm_start`` (OSQP ``warm_starting``), ``polish``
    (``polishing``), ``max_iter`` and any further OSQP setting (``**settings``). The workspace
    (factorization) is kept while the dimensions stay; P and A are passed with a *dense* sparsity
    pattern (explicit zeros kept) so that value updates never change the pattern. ``active_tol``
    defaults to ``eps_abs`` (relative: ``eps_abs·(1 + |bᵢ|)``). ``Solution.info["y"]`` holds
    OSQP's multipliers (y ≥ 0 on active rows, Hx + f + Aᵀy ≈ 0).
    """

    name = "osqp"

    def __init__(self, eps_abs: float = 1e-3, eps_rel: float = 1e-3, warm_start: bool = True,
                 polish: bool = False, max_iter: int = 4000, active_tol: float | None = None,
                 **settings):
        super().__init__(eps_abs if active_tol is None else active_tol)
        from osqp import SolverStatus as S

        self._status = {S.OSQP_SOLVED: OPTIMAL, S.OSQP_SOLVED_INACCURATE: INACCURATE,
                        S.OSQP_PRIMAL_INFEASIBLE: INFEASIBLE,
                        S.OSQP_PRIMAL_INFEASIBLE_INACCURATE: INFEASIBLE,
                        S.OSQP_MAX_ITER_REACHED: MAX_ITER, S.OSQP_TIME_LIMIT_REACHED: MAX_ITER,
                        S.OSQP_NON_CVX: NONCONVEX, S.OSQP_DUAL_INFEASIBLE: NONCONVEX,
                        S.OSQP_DUAL_INFEASIBLE_INACCURATE: NONCONVEX}

        self.osqp_settings: dict[str, Any] = dict(
            eps_abs=float(eps_abs), eps_rel=float(eps_rel), warm_starting=bool(warm_start),
            polishing=bool(polish), max_iter=int(max_iter), verbose=False)
        self.osqp_settings.update(settings)
        self.reset()

    def reset(self) -> None:
        self._solver = self._ext = None
        self._shape = None
        self._H = None
        self._A = None

    def _setup(self, H, f, A, b):
        import osqp
        import scipy.sparse as sp

        n, m = f.shape[0], A.shape[0]
        ci, ri = np.nonzero(np.tril(np.ones((n, n), dtype=bool)))  # column-major upper triangle
        self._P_rows, self._P_cols = ri, ci
        P_indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
        P = sp.csc_matrix((H[ri, ci], ri, P_indptr), shape=(n, n))
        Asp = sp.csc_matrix((A.ravel(order="F"), np.tile(np.arange(m), n), np.arange(n + 1) * m),
                            shape=(m, n))
        s = osqp.OSQP()
        s.setup(P, f, Asp, np.full(m, -np.inf), b, **self.osqp_settings)
        # The solves and updates go to the extension's solver object behind osqp.OSQP (osqp
        # 1.1.3, pinned): OSQP.update/.solve add per-call work this class does not need (a copy
        # of every info field into a namespace, a derivative cache), about half the Python time
        # of a solve. The bound clipping of OSQP.update is kept (self._infty).
        self._solver, self._ext = s, s._solver
        self._infty = s.constant("OSQP_INFTY")
        self._shape = (n, m)
        self._H = H.copy()
        self._A = A.copy()

    def _solve(self, H, f, A, b):
        n, m = f.shape[0], A.shape[0]
        if m == 0:
            x = np.linalg.solve(H, -f)
            return x, OPTIMAL, 0, {"raw_status": None}
        if self._solver is None or self._shape != (n, m):
            from osqp.interface import OSQPException

            try:
                self._setup(H, f, A, b)
            except OSQPException as exc:  # e.g. the KKT factorization fails for indefinite H
                self.reset()
                st = NONCONVEX if np.linalg.eigvalsh(0.5 * (H + H.T)).min() <= 0.0 else ERROR
                return np.full(n, np.nan), st, 0, {"raw_status": f"setup failed: {exc!r}"}
        else:
            self._ext.update_data_vec(q=f, l=None, u=np.minimum(b, self._infty))
            P_x = A_x = None
            if not np.array_equal(H, self._H):
                P_x = H[self._P_rows, self._P_cols]
                self._H = H.copy()
            if not np.array_equal(A, self._A):
                A_x = A.ravel(order="F")
                self._A = A.copy()
            if P_x is not None or A_x is not None:
                self._ext.update_data_mat(P_x=P_x, P_i=None, A_x=A_x, A_i=None)
        ext = self._ext
        ext.solve()
        st = self._status.get(ext.info.status_val, ERROR)
        info = {"raw_status": ext.info.status, "y": np.array(ext.solution.y, copy=True)}
        iters = int(ext.info.iter)
        if st in (OPTIMAL, INACCURATE, MAX_ITER):
            return np.array(ext.solution.x, copy=True), st, iters, info
        # no usable iterate: do not warm-start the next problem from it
        ext.warm_start(np.zeros(n), np.zeros(m))
        if st == NONCONVEX:
            self.reset()
        return np.full(n, np.nan), st, iters, info


# ---------------------------------------------------------------------------------------------

SOLVER_NAMES = ("seed_lp", "daqp", "osqp")
_SOLVERS = {"seed_lp": SeedLPSolver, "daqp": DaqpSolver, "osqp": OsqpSolver}


def make_solver(name: str, **options) -> QPSolver:
    """``make_solver("seed_lp"|"daqp"|"osqp", **options)`` → a fresh solver instance."""
    try:
        cls = _SOLVERS[name]
    except KeyError:
        raise ValueError(f"unknown solver {name!r}; choose one of {SOLVER_NAMES}") from None
    return cls(**options)


def random_mpc_qp(rng: np.random.Generator, n: int = 6, m: int = 28, *, reach: float = 2.0,
                  cond: float = 1e3):
    """Random strictly convex QP of the MPC size, always feasible.

    H = V diag(λ) Vᵀ with eigenvalues log-spaced over ``cond``; the constraints are ``m`` random
    unit-norm half-spaces (half of them as ± pairs, like upper/lower voltage or current limits)
    with distance 0.2…1.5 from a center point c (so the polytope is nonempty and bounded with
    probability 1). The unconstrained optimum is c + ``reach``·d with d a random unit direction:
    ``reach = 0`` → unconstrained optimum feasible, larger ``reach`` → more active constraints.
    Returns ``(H, f, A, b)``.
    """
    V, _ = np.linalg.qr(rng.normal(size=(n, n)))
    lam = np.exp(rng.uniform(0.0, np.log(cond), size=n))
    H = (V * lam) @ V.T
    H = 0.5 * (H + H.T)
    npair = m // 4
    G = rng.normal(size=(npair, n))
    G2 = rng.normal(size=(m - 2 * npair, n))
    A = np.vstack([G, -G, G2])
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    c = rng.normal(size=n) * 0.5
    b = A @ c + rng.uniform(0.2, 1.5, size=m)
    d = rng.normal(size=n)
    d /= np.linalg.norm(d)
    x0 = c + reach * d
    f = -H @ x0
    return H, f, A, b


def _problem_set(n_problems: int, seed: int = 0, n: int = 6, m: int = 28):
    rng = np.random.default_rng(seed)
    reaches = (0.0, 0.5, 1.0, 2.0, 4.0)
    return [random_mpc_qp(rng, n, m, reach=reaches[k % len(reaches)]) for k in range(n_problems)]


def bench(n_problems: int = 500, seed: int = 0, solvers: dict[str, QPSolver] | None = None) -> dict:
    """Solve ``n_problems`` random MPC-size QPs (:func:`random_mpc_qp`, reach cycling through
    0/0.5/1/2/4) with each solver, sequentially (warm-start state carried over, as in a
    controller loop, although consecutive problems are unrelated).

    Returns ``{name: {median_s, p99_s, max_s, median_s_constrained, p99_s_constrained,
    mean_iterations, n, statuses, max_err, median_err, frac_err_gt_1e-3, max_violation,
    n_constrained, excess_median, excess_p90, excess_max, frac_constrained_differs}}``:
    times of the whole ``solve`` call (all problems / only those with an active constraint at the
    exact optimum); x errors (∞-norm) against a separate cold ``DaqpSolver``; the largest
    constraint violation max(Ax − b); over the constrained instances the least-distance cost
    excess ``(J(x) − J₀)/(J_qp − J₀) − 1`` (= ‖β‖²/‖β_qp‖² − 1, meaningful for the feasible
    solvers; for OSQP it can be negative or huge because its x may be slightly infeasible) and
    the fraction where x differs from the QP's by > 1e-6. No timing is asserted anywhere; the
    numbers depend on the machine and its load.
    """
    problems = _problem_set(n_problems, seed)
    if solvers is None:
        solvers = {name: make_solver(name) for name in SOLVER_NAMES}
    ref_solver = DaqpSolver()
    refs = [ref_solver.solve(*p) for p in problems]
    out: dict[str, dict] = {}
    for name, solver in solvers.items():
        times, iters, statuses, errs, viol, excess, differs = [], [], {}, [], [], [], []
        t_con = []
        for p, ref in zip(problems, refs):
            sol = solver.solve(*p)
            times.append(sol.solve_time_s)
            if ref.active.any():
                t_con.append(sol.solve_time_s)
            iters.append(sol.iterations)
            statuses[sol.status] = statuses.get(sol.status, 0) + 1
            if not np.all(np.isfinite(sol.x)):
                continue
            H, f, A, b = p
            errs.append(float(np.max(np.abs(sol.x - ref.x))))
            viol.append(float(np.max(A @ sol.x - b)))
            x0 = -np.linalg.solve(H, f)
            j0 = qp_objective(H, f, x0)
            jqp = ref.objective - j0
            if jqp > 1e-9 * (1.0 + abs(j0)):  # constrained instance
                excess.append((sol.objective - j0) / jqp - 1.0)
                differs.append(errs[-1] > 1e-6)
        t = np.asarray(times)
        errs_a = np.asarray(errs) if errs else np.full(1, np.nan)
        d = {
            "n": len(problems),
            "median_s": float(np.median(t)),
            "p99_s": float(np.percentile(t, 99)),
            "max_s": float(np.max(t)),
            "median_s_constrained": float(np.median(t_con)) if t_con else float("nan"),
            "p99_s_constrained": float(np.percentile(t_con, 99)) if t_con else float("nan"),
            "mean_iterations": float(np.mean(iters)),
            "statuses": statuses,
            "max_err": float(np.max(errs_a)),
            "median_err": float(np.median(errs_a)),
            "frac_err_gt_1e-3": float(np.mean(errs_a > 1e-3)),
            "max_violation": float(max(viol)) if viol else float("nan"),
        }
        if excess:
            e = np.asarray(excess)
            d.update(n_constrained=len(e), excess_median=float(np.median(e)),
                     excess_p90=float(np.percentile(e, 90)), excess_max=float(np.max(e)),
                     frac_constrained_differs=float(np.mean(differs)))
        out[name] = d
    return out
