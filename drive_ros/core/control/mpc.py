"""Flatness-based long-horizon MPC torque controller for the PMSM (seed chapter 5, EPE paper).

Per period (call at ``t_k`` with the measurement ``i[k]``; returns ``u[k+1]`` for
``[t_{k+1}, t_{k+2})``, the timing of :mod:`drive_ros.core.control.deadbeat`):

1. Disturbance observer, (3.10) as in chapter 4 (5.2.4: "the design is identical as in the previous
   chapter"), on the MPC's own model, which includes the back-EMF (5.7)/(5.8)::

       d[k] = u[k-1] - B⁺ (i[k] - f(i[k-1]))          (Euler model, f includes ω ψ_PM)
       û[k+1] = û[k] + α (d[k] - û[k-1]),   α = T_s / (T_s + T_LP)

   saturated to the voltage rectangle. ``û`` is a voltage the plant loses
   (``L di/dt = … + u − û``), passed to the problem as ``u_dist``.
2. Delay compensation (2.29): ``i[k+1|k]`` from ``i[k]`` under the voltage ``u[k]`` being applied,
   exact ZOH of the controller's model.
3. Mixed initial condition (5.2.4, as (3.40)): ``i0 = q i[k+1|k] + (1 − q) i_plan(t_{k+1})``,
   with ``i_plan`` the trajectory planned in the previous period (``q = 1``: plain feedback).
4. The QP of :class:`drive_ros.core.mpc.MPCProblem` (cost (5.10), constraints (5.12)–(5.14), Ritz
   parameterization (5.17)–(5.19)) solved by the chosen solver (``"daqp"`` exact, the fast
   default; ``"seed_lp"`` the seed's method (5.23)–(5.29); ``"osqp"``). If the solver reports no
   usable solution, the coefficients are zero (hold the current: feasible whenever i0 and its
   steady-state voltage are inside the limits).
5. ``u[k+1] = u(0)`` of the optimal trajectory (the paper; "u_dq[k] = u_dq(0)"), clipped to the
   voltage circle ``u_max`` as a last safety net.

Reluctance torque is neglected in the controller model, as the seeds do (the plant keeps it).
Speeds: ``omega_m`` is mechanical (rad/s).
"""
from __future__ import annotations

import math

import numpy as np

from drive_ros.core.mpc import MPCProblem
from drive_ros.core.mpc.solvers import Solution, make_solver

SOLVER_STATUS = {"optimal": 0.0}  # anything else: 1 (fallback used)


class MPCController:
    """MPC torque controller; the controller's own (possibly wrong) parameters in ``params``.

    Parameters
    ----------
    params : PMSMParams
        Controller model (L_d, L_q, R_s, ψ_PM, n_p, k_Fe, rated current).
    T_s : float
        Sampling period (s).
    u_max : float
        Voltage circle radius (V) the constraints are expanded to (Fig. 5.3).
    horizon, n, w_L : float, int, float
        Horizon T (s), polynomial degree, loss weight of (5.10).
    solver : str
        ``"daqp"``, ``"seed_lp"``, ``"osqp"``, or ``"unconstrained"`` (constraints ignored, Fig.
        5.9 a/b; the applied voltage is still clipped to the circle).
    q : float
        Mixed initial condition weight (1 = delay-compensated measurement only).
    estimator : bool
        Disturbance observer on/off.
    T_LP : float or None
        Observer low-pass (s); None or 0: α = 1.
    method : str
        Constraint sampling: ``"interlay"`` (the seed's Δ, default) or ``"bernstein"`` (sound).
    i_max : float or None
        Current limit of the i_q box (A); default the rated current (Fig. 5.9: τ ≤ 11 N·m).
    """

    SIGNALS = ("i_pred", "e_hat", "i_plan_end", "solver")

    def __init__(self, params, T_s: float, u_max: float, horizon: float = 2e-3, n: int = 3,
                 w_L: float = 0.05, solver: str = "daqp", q: float = 1.0,
                 estimator: bool = True, T_LP: float | None = None, method: str = "interlay",
                 i_max: float | None = None):
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"q: must be in [0, 1], got {q!r}")
        self.problem = MPCProblem(params, T_s, horizon, n, w_L, i_max=i_max, u_max=u_max,
                                  method=method)
        self.solver = None if solver == "unconstrained" else make_solver(solver)
        self.solver_name = solver
        self.T_s, self.q, self.u_max = float(T_s), float(q), float(u_max)
        self.L = (params.L_d, params.L_q)
        T_LP = 3.0 * T_s if T_LP is None else float(T_LP)
        self.alpha = (T_s / (T_s + T_LP)) if estimator else 0.0
        self.U = tuple(float(v) for v in self.problem.u_limit)
        self._s_next = [(T_s / self.problem.T) ** k for k in range(1, self.problem.n + 1)]
        self.reset()

    def reset(self) -> None:
        self.u_out = ((0.0, 0.0), (0.0, 0.0))   # u[k-1], u[k] (V)
        self.u_hat = ((0.0, 0.0), (0.0, 0.0))   # û parts of them (V)
        self.i_prev = None
        self.plan = None  # (x, i0) of the previous period
        self._signals = {"i_pred": (0.0, 0.0), "e_hat": (0.0, 0.0), "i_plan_end": (0.0, 0.0),
                         "solver": (0.0, 0.0, 0.0)}
        self.last_solution = None

    def _observer(self, i: tuple[float, float], omega_m: float) -> tuple[float, float]:
        """(3.10) on the MPC model; returns û for the new command."""
        if self.alpha == 0.0 or self.i_prev is None:
            return self.u_hat[1]
        f_d, f_q = self.problem.predict(self.i_prev, (0.0, 0.0), omega_m, method="euler")
        (u_d, u_q), (h0_d, h0_q), (h1_d, h1_q) = self.u_out[0], self.u_hat[0], self.u_hat[1]
        d_d = u_d - (i[0] - f_d) * self.L[0] / self.T_s
        d_q = u_q - (i[1] - f_q) * self.L[1] / self.T_s
        U_d, U_q = self.U
        return (min(max(h1_d + self.alpha * (d_d - h0_d), -U_d), U_d),
                min(max(h1_q + self.alpha * (d_q - h0_q), -U_q), U_q))

    def step(self, i_dq_meas, tau_ref: float, omega_m: float) -> np.ndarray:
        """u[k+1] (V, dq) from the sample i[k] (A), the torque reference (N·m) and speed."""
        P, n = self.problem, self.problem.n
        i = (float(i_dq_meas[0]), float(i_dq_meas[1]))
        u_hat = self._observer(i, omega_m)
        i_pred = P.predict(i, self.u_out[1], omega_m, u_dist=self.u_hat[1])
        i0 = i_pred
        if self.q < 1.0 and self.plan is not None:
            # planned current at t_k+1 = T_s into the previous plan: (5.15) at s = T_s/T
            x_prev, i0_prev = self.plan
            planned = (i0_prev[0] + sum(a * s for a, s in zip(x_prev[:n], self._s_next)),
                       i0_prev[1] + sum(a * s for a, s in zip(x_prev[n:], self._s_next)))
            i0 = (self.q * i_pred[0] + (1.0 - self.q) * planned[0],
                  self.q * i_pred[1] + (1.0 - self.q) * planned[1])
        H, f, A, b = P.qp(i0, tau_ref, omega_m, u_hat)
        if self.solver is None:  # Fig. 5.9 (a)/(b): constraints off, x = -H⁻¹ f
            x = np.linalg.solve(H, -f)
            sol = Solution(x=x, status="optimal", iterations=0, active=A @ x >= b,
                           solve_time_s=0.0, qp=(H, f))
        else:
            sol = self.solver.solve(H, f, A, b)
        xl = sol.x.tolist()
        ok = sol.ok and all(map(math.isfinite, xl))
        if not ok:
            xl = [0.0] * P.nx
        u_d, u_q = P.voltage0(xl, i0, omega_m, u_hat).tolist()
        mag = math.hypot(u_d, u_q)
        if mag > self.u_max:
            u_d, u_q = u_d * (self.u_max / mag), u_q * (self.u_max / mag)
        self._signals = {"i_pred": i_pred, "e_hat": u_hat,     # (5.15) at s = 1: i0 + Σ α_k
                         "i_plan_end": (i0[0] + sum(xl[:n]), i0[1] + sum(xl[n:])),
                         "solver": (float(sol.iterations),
                                    float(np.count_nonzero(sol.active)) if ok else 0.0,
                                    0.0 if ok else 1.0)}
        self.last_solution = sol
        self.plan = (xl, i0)
        self.i_prev = i
        self.u_out = (self.u_out[1], (u_d, u_q))
        self.u_hat = (self.u_hat[1], u_hat)
        return np.array((u_d, u_q))

    def signals(self) -> dict[str, np.ndarray]:
        """i[k+1|k], û, planned i(T), and (iterations, active constraints, fallback flag)."""
        return {k: np.array(v, dtype=float) for k, v in self._signals.items()}
