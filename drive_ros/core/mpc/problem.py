"""The MPC torque controller's optimization problem (seed 5.1.4, 5.2.3; EPE paper II–III) as a QP in
the Ritz coefficients ``x = α`` (2n entries, A)::

    minimize ½ xᵀ H x + fᵀ x      subject to   A x ≤ b

Cost (5.10), with the end weight on the control error as the paper's (5) and the text of the
dissertation say (its (5.10) prints ``T·P_Loss(T)``, a misprint)::

    J = ∫_0^T (P_Ctrl(t) + w_L P_Loss(t)) dt + T P_Ctrl(T)
    P_Ctrl = (τ(t) - τ*)² = c² (i_q(t) - i_q*)²,  c = 3/2 n_p ψ_PM,  i_q* = τ*/c    (5.9), (5.11)
    P_Loss = (5.4) (copper + hysteresis; + eddy with ``eddy=True``)

``J = ½ xᵀHx + fᵀx + J_0`` exactly (``J_0`` = :meth:`MPCProblem.cost` at x = 0), units (N·m)²·s.
``P_Ctrl`` and ``P_Loss`` depend only on the currents, so ``J`` separates into a d-axis and a
q-axis part (``H`` block diagonal). With ``Ψ = L i + ψ_PM`` and the iron-loss factor
``K(ω) = k_Fe n_p |ω_M| (+ k_e (n_p ω_M)²)``::

    H = H_0 + K(ω) H_1,        f = F (i_d0, K i_d0, K, i_q0, K i_q0, i_q*)ᵀ

both precomputed (Gram matrix ``∫_0^1 s^(j+k) ds = 1/(j+k+1)`` of the power basis).

Constraints (5.12)–(5.14), Fig. 5.3, each a degree-n polynomial in ``s = t/T`` affine in ``x``,
sampled at ``t = kT/n`` with the interlay Δ(n) of Appendix F.3 (5.21)/(5.22) (``method="interlay"``,
default) or by Bernstein coefficients (``method="bernstein"``, sound; see :mod:`.ritz`):

- ``i_d,min ≤ i_d ≤ 0``, ``i_d,min`` = 2 × (5.12) (the optimum (F.6) at rated speed, "doubled");
- ``|i_q| ≤ i_max`` (``current_limit="box"``, default; i_max = rated current), or the
  ``"trapezoid"`` whose slanted sides are the chords of the current circle ``|i| = i_max`` from
  ``(0, ±i_max)`` to ``(i_d,min, ±√(i_max² − i_d,min²))`` (the seed calls its current constraints
  "trapezoid form", Fig. 5.3 — not in the extracted text);
- ``|u_d| ≤ U_d``, ``|u_q| ≤ U_q``: the steady-state rectangle (5.13)/(5.14) at
  ``ω_M^max`` (default rated speed), ``i_q^max = i_max``, ``i_d^min = i_d,min``, made symmetric
  (half-widths = the larger magnitude of each side) and scaled about the origin until its corners
  lie on the voltage circle of radius ``u_max`` ("expanded such that the outer circle … is hit",
  all four outer corners touching it). Table B.1, 3000 rpm: steady rectangle
  ``u_d ∈ [-58.0, 54.3] V``, ``u_q ∈ [-340.5, 322.2] V`` → aspect 58.0 : 340.5; at
  ``u_max = 560 V``: ``(U_d, U_q) = (94.0, 552.0) V``; at 330 V: (55.4, 325.3) V.

Current rows: samples k = 1..n (``i(0) = i0`` is fixed, (5.21) "does not need to be included");
voltage rows: samples k = 0..n (``u(0)`` depends on ``α_1`` through ``di/dt``); with n = 3 that is
4·3 + 4·4 = 28 rows, the seed's "6 parameters, 28 constraints" (Table 5.2 text).
``A = A_0 + ω_el A_1`` (the cross-coupling terms of the voltages) and
``b = b_0 + B_v (i_d0, i_q0, ω_el i_d0, ω_el i_q0, ω_el, û_d, û_q)ᵀ`` are precomputed too.

Speeds are mechanical ω_M (rad/s), ``ω_el = n_p ω_M``. ``u_dist = (û_d, û_q)`` (V) is a constant
voltage disturbance added to the model voltage (5.18)/(5.19) over the horizon (a disturbance
observer's estimate; the plant is assumed to be ``L di/dt = … + u − û``): the voltage constraints
then bound the total voltage ``u = u_model + û`` and :meth:`voltage0` returns it.
"""
from __future__ import annotations

import math

import numpy as np

from ..zoh import rl_step
from .losses import W_L_DEFAULT, i_d_min as _i_d_min, iron_conductance, loss_power
from .ritz import METHODS, RitzModel, interlay_delta, sampling_matrix

__all__ = ["MPCProblem", "CURRENT_LIMITS"]

CURRENT_LIMITS = ("box", "trapezoid")


def _finite_pos(x, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a finite number > 0, got {x!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: must be a finite number > 0, got {x!r}")
    return v


class MPCProblem:
    """QP of the MPC torque controller (module docstring) for one controller parameter set.

    Parameters
    ----------
    params : PMSMParams
        The controller's copy of the machine parameters (R_s, L_d, L_q, ψ_PM, n_p, k_Fe, ratings).
    T_s : float
        Sampling period (s) (8 kHz in the seed's MPC: 125 µs); used by :meth:`voltage_mean` and
        :meth:`predict`.
    horizon : float
        Prediction/control horizon T (s), 2 ms in the seed.
    n : int
        Polynomial degree (5.16), 3 in the seed; ``x`` has 2n entries.
    w_L : float
        Loss weight of (5.10) ((N·m)²/W), 0.05 in the seed.
    i_max : float, optional
        Current limit (A, peak); default ``params.i_rated`` (8 A).
    u_max : float
        Radius of the voltage circle (V, peak phase voltage) the rectangle is expanded to.
    eddy : bool
        Include the eddy-current term (5.3) with ``k_e`` (A/V) in the loss model.
    k_e : float
        Eddy-current constant (A/V); the seed has no value (negligible), default 0.
    i_d_min : float, optional
        Lower d-current bound (A, < 0); default 2 × (5.12).
    omega_max : float, optional
        ω_M^max (mechanical rad/s) of the steady-state rectangle (5.13)/(5.14); default rated speed.
    u_limit : tuple of float, optional
        Override ``(U_d, U_q)`` (V) instead of the expanded rectangle.
    current_limit : {"box", "trapezoid"}
        Shape of the i_q limit (module docstring).
    method : {"interlay", "bernstein"}
        Sufficient affine conditions for the polynomial constraints (:func:`.ritz.sampling_matrix`).

    Attributes
    ----------
    T, n, nx, delta, model (:class:`.ritz.RitzModel`), c_tau (1.5 n_p ψ_PM, N·m/A), i_d_bounds,
    i_max, u_limit (U_d, U_q), u_rect_steady ((u_d lo, hi), (u_q lo, hi)) of (5.13)/(5.14),
    constraint_names (one per row of A), n_constraints.
    """

    def __init__(self, params, T_s: float, horizon: float = 2e-3, n: int = 3,
                 w_L: float = W_L_DEFAULT, i_max: float | None = None, *, u_max: float,
                 eddy: bool = False, k_e: float = 0.0, i_d_min: float | None = None,
                 omega_max: float | None = None, u_limit: tuple[float, float] | None = None,
                 current_limit: str = "box", method: str = "interlay"):
        self.params = params
        self.T_s = _finite_pos(T_s, "T_s")
        self.T = _finite_pos(horizon, "horizon")
        self.model = RitzModel.from_params(params, self.T, n)
        self.n = n = self.model.n
        self.nx = 2 * n
        w_L = float(w_L)
        if not (math.isfinite(w_L) and w_L >= 0):
            raise ValueError(f"w_L: must be a finite number >= 0, got {w_L!r}")
        self.w_L = w_L
        self.eddy = bool(eddy)
        self.k_e = float(k_e)
        iron_conductance(params, 1.0, self.eddy, self.k_e)          # validates k_e
        if method not in METHODS:
            raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
        if current_limit not in CURRENT_LIMITS:
            raise ValueError(f"current_limit: must be one of {CURRENT_LIMITS}, got "
                             f"{current_limit!r}")
        self.method = method
        self.current_limit = current_limit
        self.delta = interlay_delta(n) if method == "interlay" else 0.0
        self.u_max = _finite_pos(u_max, "u_max")
        self.i_max = _finite_pos(params.i_rated if i_max is None else i_max, "i_max")
        lo = _i_d_min(params) if i_d_min is None else float(i_d_min)
        if not (math.isfinite(lo) and lo < 0):
            raise ValueError(f"i_d_min: must be a finite number < 0 (A), got {lo!r}")
        self.i_d_bounds = (lo, 0.0)
        self.omega_max = (params.omega_rated if omega_max is None
                          else _finite_pos(omega_max, "omega_max"))
        self.c_tau = 1.5 * params.n_p * params.psi_pm
        if not self.c_tau > 0:
            raise ValueError("params.psi_pm: must be > 0 for torque control")

        # -- voltage rectangle (5.13)/(5.14), expanded to the circle ------------------------------
        R, Ld, Lq, psi, n_p = params.R_s, params.L_d, params.L_q, params.psi_pm, params.n_p
        wmax, iqm = n_p * self.omega_max, self.i_max
        ud = (R * lo - wmax * Lq * iqm, wmax * Lq * iqm)
        uq = (-R * iqm + wmax * Ld * lo - wmax * psi, R * iqm + wmax * psi)
        self.u_rect_steady = (ud, uq)
        if u_limit is None:
            Ud0, Uq0 = max(abs(ud[0]), abs(ud[1])), max(abs(uq[0]), abs(uq[1]))
            scale = self.u_max / math.hypot(Ud0, Uq0)
            self.u_limit = (Ud0 * scale, Uq0 * scale)
        else:
            self.u_limit = (_finite_pos(u_limit[0], "u_limit[0]"),
                            _finite_pos(u_limit[1], "u_limit[1]"))

        self._build_cost()
        self._build_constraints()
        self._build_affine_map()
        self._zoh_key = None                    # (ω_el, dt) of the cached (Φ, Γ) of predict

    # -- precomputation ---------------------------------------------------------------------------
    def _build_cost(self) -> None:
        p, n, T, wL, c = self.params, self.n, self.T, self.w_L, self.c_tau
        k = np.arange(1, n + 1)
        M = 1.0 / (k[:, None] + k[None, :] + 1.0)       # ∫ s^j s^k ds, j, k = 1..n
        m = 1.0 / (k + 1.0)                              # ∫ s^k ds
        one = np.ones(n)
        Z = np.zeros((n, n))
        c2 = c * c
        Hd0 = 2 * T * wL * 1.5 * p.R_s * M
        Hd1 = 2 * T * wL * 1.5 * p.L_d ** 2 * M
        Hq0 = 2 * T * (c2 + wL * 1.5 * p.R_s) * M + 2 * T * c2 * np.outer(one, one)
        Hq1 = 2 * T * wL * 1.5 * p.L_q ** 2 * M
        self._H0 = np.block([[Hd0, Z], [Z, Hq0]])
        self._H1 = np.block([[Hd1, Z], [Z, Hq1]])
        # f = F @ (i_d0, K i_d0, K, i_q0, K i_q0, i_q*)
        F = np.zeros((2 * n, 6))
        F[:n, 0] = T * wL * 3 * p.R_s * m
        F[:n, 1] = T * wL * 3 * p.L_d ** 2 * m
        F[:n, 2] = T * wL * 3 * p.L_d * p.psi_pm * m
        F[n:, 3] = 2 * T * (c2 + wL * 1.5 * p.R_s) * m + 2 * T * c2 * one
        F[n:, 4] = T * wL * 3 * p.L_q ** 2 * m
        F[n:, 5] = -(2 * T * c2 * m + 2 * T * c2 * one)
        self._F = F

    def _build_constraints(self) -> None:
        n, mdl = self.n, self.model
        m = n + 1
        W = sampling_matrix(n, self.method)
        We0 = W[:, 0].copy()                  # W @ e_0: 1 (row 0), 1 - Δ or 1 (rows ≥ 1)
        Z = np.zeros((m, n))
        E = mdl.E
        # power-coefficient maps: currents (no ω), voltages Mu0 + ω_el Mu1
        Gi = {"d": np.hstack([E, Z]), "q": np.hstack([Z, E])}
        Gu0 = {"d": mdl.Mu0[:m], "q": mdl.Mu0[m:]}
        Gu1 = {"d": mdl.Mu1[:m], "q": mdl.Mu1[m:]}
        R, Ld, Lq, psi = mdl.R_s, mdl.L_d, mdl.L_q, mdl.psi_pm
        lo, hi = self.i_d_bounds
        imax = self.i_max
        Ud, Uq = self.u_limit
        # constant parts κ as vectors over v = (i_d0, i_q0, ω i_d0, ω i_q0, ω, û_d, û_q)
        kap_id = np.array([1.0, 0, 0, 0, 0, 0, 0])
        kap_iq = np.array([0, 1.0, 0, 0, 0, 0, 0])
        kap_ud = np.array([R, 0, 0, -Lq, 0, 1.0, 0])      # h_d = R i_d0 - ω L_q i_q0 + û_d
        kap_uq = np.array([0, R, Ld, 0, psi, 0, 1.0])     # h_q = R i_q0 + ω L_d i_d0 + ω ψ + û_q
        # families: (label, kind, {axis: weight}, bound, κ-vector)
        fam = [("i_d <= 0", "i", {"d": 1.0}, hi, kap_id),
               ("i_d >= i_d_min", "i", {"d": -1.0}, -lo, -kap_id)]
        if self.current_limit == "box":
            fam += [("i_q <= i_max", "i", {"q": 1.0}, imax, kap_iq),
                    ("i_q >= -i_max", "i", {"q": -1.0}, imax, -kap_iq)]
        else:
            if abs(lo) >= imax:
                raise ValueError("current_limit='trapezoid' needs |i_d_min| < i_max")
            st = (imax - math.sqrt(imax * imax - lo * lo)) / abs(lo)
            self.trapezoid_slope = st
            fam += [("i_q - s*i_d <= i_max", "i", {"q": 1.0, "d": -st}, imax, kap_iq - st * kap_id),
                    ("-i_q - s*i_d <= i_max", "i", {"q": -1.0, "d": -st}, imax,
                     -kap_iq - st * kap_id)]
        fam += [("u_d <= U_d", "u", {"d": 1.0}, Ud, kap_ud),
                ("u_d >= -U_d", "u", {"d": -1.0}, Ud, -kap_ud),
                ("u_q <= U_q", "u", {"q": 1.0}, Uq, kap_uq),
                ("u_q >= -U_q", "u", {"q": -1.0}, Uq, -kap_uq)]
        A0, A1, b0, Bv, names = [], [], [], [], []
        for label, kind, wts, bound, kap in fam:
            rows = range(1, m) if kind == "i" else range(m)
            G0 = sum(w * (Gi[a] if kind == "i" else Gu0[a]) for a, w in wts.items())
            G1 = (np.zeros_like(G0) if kind == "i"
                  else sum(w * Gu1[a] for a, w in wts.items()))
            for r in rows:
                A0.append(W[r] @ G0)
                A1.append(W[r] @ G1)
                b0.append(We0[r] * bound)
                Bv.append(-We0[r] * kap)
                where = f"t={r}T/{n}" if self.method == "interlay" else f"b{r}"
                names.append(f"{label} @ {where}")
        self._A0 = np.array(A0)
        self._A1 = np.array(A1)
        self._b0 = np.array(b0)
        self._Bv = np.array(Bv)
        self.constraint_names = tuple(names)
        self.n_constraints = len(names)

    def _build_affine_map(self) -> None:
        """Stack H, f, A, b as one affine map of the 12 features used by :meth:`qp`."""
        nx, nc = self.nx, self.n_constraints
        nH, nA = nx * nx, nc * nx
        big = np.zeros((nH + nx + nA + nc, 12))
        big[:nH, 0] = self._H0.ravel()
        big[:nH, 1] = self._H1.ravel()
        o = nH                                          # f: features 3, 5, 1, 4, 6, 7
        for j, col in zip((3, 5, 1, 4, 6, 7), self._F.T):
            big[o:o + nx, j] = col
        o += nx                                         # A: features 0, 2
        big[o:o + nA, 0] = self._A0.ravel()
        big[o:o + nA, 2] = self._A1.ravel()
        o += nA                                         # b: 0 | i_d0 i_q0 ωi_d0 ωi_q0 ω û_d û_q
        big[o:, 0] = self._b0
        for j, col in zip((3, 4, 8, 9, 2, 10, 11), self._Bv.T):
            big[o:, j] = col
        self._big = big
        self._slices = (slice(0, nH), slice(nH, nH + nx), slice(nH + nx, nH + nx + nA),
                        slice(nH + nx + nA, nH + nx + nA + nc))
        self._n_p = float(self.params.n_p)
        self._k_fe = float(self.params.k_fe)
        self._k_e_on = self.k_e if self.eddy else 0.0
        self._inv_c = 1.0 / self.c_tau

    # -- per sample -------------------------------------------------------------------------------
    def iron_factor(self, omega_m: float) -> float:
        """``K(ω)`` of the loss model (A/(V·s²)), see :func:`.losses.iron_conductance`."""
        w = self.params.n_p * abs(omega_m)
        K = self.params.k_fe * w
        if self.eddy:
            K += self.k_e * w * w
        return K

    def qp(self, i0_dq, tau_ref: float, omega_m: float, u_dist=(0.0, 0.0)):
        """``(H, f, A, b)`` for the initial current ``i0_dq`` (A; the delay-compensated current at
        the start of the horizon), torque reference ``tau_ref`` (N·m, constant over the horizon),
        mechanical speed ``omega_m`` (rad/s, constant) and voltage disturbance ``u_dist`` (V).

        One matrix-vector product of the precomputed affine map with the 12 features
        ``(1, K, ω_el, i_d0, i_q0, K i_d0, K i_q0, i_q*, ω_el i_d0, ω_el i_q0, û_d, û_q)``; the four
        results are views of one fresh buffer (the caller may modify them)."""
        i_d0, i_q0 = i0_dq[0], i0_dq[1]
        w = self._n_p * omega_m
        wa = w if w >= 0 else -w
        K = self._k_fe * wa + (self._k_e_on * wa * wa)
        out = self._big @ np.array((1.0, K, w, i_d0, i_q0, K * i_d0, K * i_q0,
                                    tau_ref * self._inv_c, w * i_d0, w * i_q0,
                                    u_dist[0], u_dist[1]), dtype=float)
        s = self._slices
        return (out[s[0]].reshape(self.nx, self.nx), out[s[1]],
                out[s[2]].reshape(self.n_constraints, self.nx), out[s[3]])

    def cost(self, x, i0_dq, tau_ref: float, omega_m: float) -> float:
        """``J`` of (5.10) ((N·m)²·s) for coefficients ``x``: ``½xᵀHx + fᵀx + J_0`` with
        ``J_0 = 2T P_Ctrl(i0) + T w_L P_Loss(i0)`` (the cost of the constant trajectory)."""
        H, f, _, _ = self.qp(i0_dq, tau_ref, omega_m)
        x = np.asarray(x, dtype=float)
        i_d0, i_q0 = float(i0_dq[0]), float(i0_dq[1])
        J0 = (2 * self.T * (self.c_tau * i_q0 - tau_ref) ** 2
              + self.T * self.w_L * loss_power(self.params, i_d0, i_q0, omega_m, self.eddy,
                                               self.k_e))
        return float(0.5 * x @ H @ x + f @ x + J0)

    def unconstrained(self, i0_dq, tau_ref: float, omega_m: float) -> np.ndarray:
        """Unconstrained minimizer ``x = -H⁻¹ f`` (5.23)."""
        H, f, _, _ = self.qp(i0_dq, tau_ref, omega_m)
        return np.linalg.solve(H, -f)

    def equilibrium(self, tau_ref: float, omega_m: float) -> np.ndarray:
        """Closed-loop steady state ``(i_d, i_q)`` (A) of the unconstrained receding-horizon
        controller on its own model with ``u[k] = u(0)``: the initial current whose optimal
        trajectory starts with ``di/dt(0) = 0`` (``α_d1 = α_q1 = 0``), so ``u(0)`` holds it.

        ``i_d`` equals (F.6) (the d-axis cost is minimized pointwise by it), but ``i_q`` is *not*
        (F.7): from ``i_q0`` = (F.7) the optimal polynomial still bends towards ``τ*/c`` for the end
        weight, so the fixed point lies further from ``τ*/c`` (rated torque, 2000 rpm: τ = 10.26 N·m
        against (F.8) 10.34 N·m and τ* = 10.5 N·m).
        """
        n, K = self.n, self.iron_factor(float(omega_m))
        Hinv_F = np.linalg.solve(self._H0 + K * self._H1, self._F)
        r_d, r_q = Hinv_F[0], Hinv_F[n]               # α_d1 = -r_d @ v, α_q1 = -r_q @ v
        iqs = float(tau_ref) / self.c_tau
        # v = (i_d0, K i_d0, K, i_q0, K i_q0, i_q*): α_d1 = 0 and α_q1 = 0, linear in (i_d0, i_q0)
        M = np.array([[r_d[0] + K * r_d[1], r_d[3] + K * r_d[4]],
                      [r_q[0] + K * r_q[1], r_q[3] + K * r_q[4]]])
        rhs = -np.array([r_d[2] * K + r_d[5] * iqs, r_q[2] * K + r_q[5] * iqs])
        return np.linalg.solve(M, rhs)

    # -- trajectories ------------------------------------------------------------------------------
    def voltage0(self, x, i0_dq, omega_m: float, u_dist=(0.0, 0.0)) -> np.ndarray:
        """``u_dq(0)`` (V) of the trajectory ``x`` (5.18)/(5.19) at t = 0 (the voltage the seed
        applies for the next period, ``u[k] = u(0)``), including ``u_dist``."""
        hd, hq = self.model.voltage_constant(i0_dq, omega_m, u_dist)
        n = self.n
        return np.array((hd + self.model.L_d / self.T * float(x[0]),
                         hq + self.model.L_q / self.T * float(x[n])))

    def voltage_mean(self, x, i0_dq, omega_m: float, dt: float | None = None,
                     u_dist=(0.0, 0.0)) -> np.ndarray:
        """Mean of ``u_dq(t)`` over ``[0, dt]`` (V), default ``dt = T_s`` (an alternative to
        :meth:`voltage0` for a held voltage)."""
        dt = self.T_s if dt is None else float(dt)
        C = self.model.voltage_coeffs(x, i0_dq, omega_m, u_dist)
        sigma = dt / self.T
        k = np.arange(self.n + 1)
        return C @ (sigma ** k / (k + 1.0))

    def trajectory(self, x, i0_dq, omega_m: float, t, u_dist=(0.0, 0.0)):
        """``(i_dq(t), u_dq(t))``, each shape (len(t), 2) (A, V), for plots and checks."""
        return (self.model.currents(x, i0_dq, t),
                self.model.voltages(x, i0_dq, omega_m, t, u_dist))

    def active_constraints(self, x, i0_dq, omega_m: float, u_dist=(0.0, 0.0),
                           tol: float = 1e-7) -> list[str]:
        """Names of the rows with ``A x ≥ b - tol·max(1, |b|)`` (active or violated); A and b do
        not depend on the torque reference."""
        _, _, A, b = self.qp(i0_dq, 0.0, omega_m, u_dist)
        r = A @ np.asarray(x, dtype=float) - b
        return [self.constraint_names[j] for j in np.flatnonzero(r >= -tol * np.maximum(1, abs(b)))]

    # -- helpers for the controller wiring --------------------------------------------------------
    def steady_state_voltage(self, i_dq, omega_m: float, u_dist=(0.0, 0.0)) -> np.ndarray:
        """Voltage (V) that holds ``i_dq`` constant in the controller's model (x = 0)."""
        return np.array(self.model.voltage_constant(i_dq, omega_m, u_dist))

    def predict(self, i_dq, u_dq, omega_m: float, dt: float | None = None,
                u_dist=(0.0, 0.0), method: str = "exact") -> tuple[float, float]:
        """Current ``(i_d, i_q)`` (A) after ``dt`` (default T_s) from ``i_dq`` with the constant
        voltage ``u_dq`` (V) in the controller's model (5.7)/(5.8), plant disturbance ``u_dist``:
        the delay compensation ``i[k+1|k]`` (2.29). ``method="exact"``: zero-order hold,
        ``i(dt) = Φ i + Γ g`` in closed form (:func:`drive_ros.core.zoh.rl_step`, kept for the last
        speed and ``dt``); ``"euler"``: one Euler-forward step ``i + dt (A i + g)``."""
        dt = self.T_s if dt is None else float(dt)
        mdl = self.model
        w = mdl.n_p * float(omega_m)
        i_d, i_q = float(i_dq[0]), float(i_dq[1])
        g_d = (float(u_dq[0]) - float(u_dist[0])) / mdl.L_d
        g_q = (float(u_dq[1]) - float(u_dist[1]) - w * mdl.psi_pm) / mdl.L_q
        if method == "euler":
            return (i_d + dt * ((-mdl.R_s * i_d + w * mdl.L_q * i_q) / mdl.L_d + g_d),
                    i_q + dt * ((-mdl.R_s * i_q - w * mdl.L_d * i_d) / mdl.L_q + g_q))
        if method != "exact":
            raise ValueError(f"method: must be 'exact' or 'euler', got {method!r}")
        if self._zoh_key != (w, dt):
            self._zoh_key, self._zoh = (w, dt), rl_step(mdl.R_s, mdl.L_d, mdl.L_q, w, dt)
        (p00, p01, p10, p11), (g00, g01, g10, g11) = self._zoh
        return (p00 * i_d + p01 * i_q + g00 * g_d + g01 * g_q,
                p10 * i_d + p11 * i_q + g10 * g_d + g11 * g_q)
