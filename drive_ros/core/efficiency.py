"""Induction-machine efficiency optimizer: steady-state and dynamic optimal rotor flux (seed ch. 6).

Conventions: rotor-flux frame (d on the rotor flux, ``ψ_rd ≥ 0``), peak-valued currents, SI units
(Vs, A, N·m, rad/s, W, J, s). ``params`` is :class:`drive_ros.core.im.IMParams` or any object with
``R_s, R_r, L_s, L_r, L_m, n_p, R_fe, psi_rated, omega_rated, i_rated`` (Table B.2; the seed's
iron-loss resistance ``R_m`` is ``R_fe``). Linear magnetics (constant ``L_m``), as in the seed.

Loss model (6.1), (6.2), (6.7), (6.8): stator and rotor copper and stator eddy-current (iron)
losses, rotor current from (C.21), ``i_rd = (ψ_rd - L_m i_sd)/L_r``, ``i_rq = -L_m i_sq/L_r``.
With the flat parametrization (6.15)/(6.16) of the currents by torque and flux it becomes (6.17)::

    P_loss = 3/2 (k1 ψ² + k2 ψ ψ' + k3 ψ'² + k4 τ²/ψ²)
    k1 = R_s/L_m² + n_p² ω² L_m²/(R_m L_r²)    k2 = 2 R_s/(η L_m²)                  (6.18), (6.19)
    k3 = R_r/(η² L_r²) + R_s/(η² L_m²)         k4 = 4/(9 n_p²) (R_s L_r²/L_m² + R_r)  (6.20), (6.21)

Re-derived from (6.8), (6.15), (6.16): the printed coefficients are right; (6.25)/(6.26) print the
factor 2/3 where 3/2 belongs, which does not change (6.27). ``k2 ψ ψ' = k2/2 d(ψ²)/dt`` is a total
derivative: it only adds the fixed boundary term ``3/4 k2 (ψ(T)² - ψ(0)²)`` to the energy.

Steady state (ψ' = 0): ``ψ_opt = (k4/k1)^(1/4) √|τ|`` (6.12), limited by (6.13) to
``[ψ_min, ψ_max(ω)]``, ψ_min = 0.2 Vs, ``ψ_max(ω) = ψ_rated min(1, ω_rated/|ω|)``. The seed only
says the rated flux "is further adapted according to a flux-weakening curve"; our choice is the
classic constant-voltage law (stator voltage ≈ n_p ω (L_m/L_r) ψ_rd, resistance and leakage
neglected) with the rated speed as base speed; above ψ_rated/ψ_min · ω_rated the voltage limit
wins over ψ_min.
Table B.2: ψ_opt(0 rpm, 1 N·m) = 0.477 Vs (seed 6.3.1: 0.47 Vs); at 2840 rpm and 10 % of the rated
7.4 N·m the controllable-loss efficiency is 63 % at 0.9 Vs and 87 % at ψ_opt = 0.33 Vs (seed
Fig. 6.1: about 60 % and 90 %).

Dynamic optimization (6.22)–(6.27): for the torque transient (6.23) ``τ = m1 + (m0 - m1) e^(-λt)``
the flux minimizing ``∫ P_loss dt`` satisfies the Euler–Lagrange condition (6.27)
``k1 ψ⁴ - k3 ψ³ ψ'' = k4 τ²`` with ``ψ(0)`` = the present flux and ``ψ(T) = ψ_sat(m1)`` of (6.13),
T "sufficiently high to have quasi steady state" (no value in the seed; default here
``10 √(k3/k1) + 10/λ``, 1.04 s at rated speed: the slowest linearized mode of (6.27) has decayed by
e^-10). :func:`solve_flux_bvp` is the exact reference (scipy ``solve_bvp``). When (6.13) clips the
end value (rated torque at rated speed: ψ_opt = 1.05 Vs > 0.9 Vs) the seed's fixed-end BVP would
overshoot the limit in mid-horizon and come back at T; the reference then treats the limit as a
state constraint: free arc up to an entry time T_e with ``ψ(T_e) = ψ_sat``, ``ψ'(T_e) = 0`` (corner
condition of a first-order state constraint), then ``ψ = ψ_sat`` (valid while the multiplier
``k4 τ²/ψ_sat³ - k1 ψ_sat`` has the sign of the clipping, true for (6.23) once τ is near m1).

Real-time approximation (6.28)–(6.33), Appendix F.4 (:func:`plan_flux`): prototype
``ψ(t) = f1 + (f0 - f1) e^(-μt)``, ``f0 = ψ(0)``; μ solves the remainder ``e(μ, t_s) = 0``
(6.29)/(F.30) at ``t_s = √(k3/k1)`` (6.30) by Newton–Raphson (6.32) from ``μ = η``, restricted to
``η ≤ μ ≤ λ`` (6.33), steps ``≤ λ/10``. (F.30) re-derives correctly (tested); e is evaluated as
(6.29) with the prototype's ψ, ψ''. **Deviation:** the seed takes ``f1 = ψ_sat(m1)``; with an
active limit of (6.13) that value is no stationary point of (6.27) and e(μ, t_s) has no zero (NR
cycles), so f1 is the unconstrained ψ_opt(m1) and (6.13) limits the applied flux (identical to the
seed whenever no limit is active). **Seed inconsistency:** the Fig. 6.2 text quotes
``√(k3/k1) = 0.103 s`` but the "strategic instant" ``t_s = 0.052 s``, half of (6.30); ``t_s`` is a
parameter, default (6.30) as printed.

Measured at rated speed, λ = 200 1/s, horizon 1.04 s, against the BVP (test/test_efficiency.py):
max flux error and loss-energy excess of the approximation with t_s of (6.30) | with ½√(k3/k1),
NR iterations in brackets, and the excess of the steady-state criterion ψ = ψ_sat(τ(t))::

    case, flux                   BVP ∫P_loss  max |ψ - ψ_BVP|   approx. excess          steady-state
    0 → 7.4 N·m, 0.2 → 0.9 Vs    399.4 J      0.098 | 0.064 Vs  3.3 J [5] | 1.6 J [5]     +166 J
    7.4 → 0.37 N·m, 0.9 → 0.235  21.9 J       0.027 | 0.028 Vs  0.07 J [7] | 0.06 J [5]   +37 J
    -3.7 → 7.4 N·m, 0.743 → 0.9  371.0 J      0.026 | 0.030 Vs  0.10 J [6] | 0.13 J [4]   +446 J

(excess 0.82 | 0.39 %, 0.30 | 0.27 %, 0.03 | 0.04 %; steady-state +42 %, +170 %, +120 %). The BVP
reaches the 0.9 Vs limit at T_e = 93 ms and 59 ms in cases 1 and 3; the largest flux error is
there (the prototype cannot end on the limit with zero slope). Recomputed every 125 µs (closed
loop, ideal flux tracking) the flux differs from the one-shot plan by at most 0.010, 0.032 and
0.001 Vs, excess over the BVP 3.5, 0.15 and 0.09 J, with ≤ 10 NR iterations per period.

Per-period use (:class:`EfficiencyOptimizer`)::

    opt = EfficiencyOptimizer(params, T_s=125e-6, mode="dynamic", lam=200.0)
    psi_ref_next, tau_ref_next, info = opt.step(psi_obs, tau_ref, omega_m)

once per sampling period: ``psi_obs`` the observed flux magnitude ψ_rd (Vs) at the trajectory's
start instant (in the bench: the flux the deadbeat flux law (4.13) is applied to, the observer's
flux predicted to the last instant the new reference cannot change, see
:meth:`drive_ros.core.control.im_control.IMFieldOrientedController.step`), ``tau_ref`` the commanded
final torque m1 (N·m), ``omega_m`` the speed (rad/s). The torque transient (6.23) starts at the
optimizer's own previous torque reference (or at ``tau_now``, e.g. the torque from observed flux and
measured current, the seed's m0), so for a constant command the recomputed and the open-loop
trajectories coincide. It returns the flux and torque references one period ahead (t = T_s) and
``info`` (μ, NR iterations, end flux, and the current references i_sd, i_sq with the saturation law
of 6.3.1, :func:`current_refs`). Modes: ``"dynamic"`` (the approximation), ``"steady_state"``
(ψ_ref = ψ_sat(τ_ref_next)) and ``"rated"`` (ψ_ref = ψ_max(ω), norm operation); the torque
trajectory is (6.23) in all modes. One ``step`` takes ≈ 10–20 µs in CPython here (dynamic, 5–10 NR
steps; ≈ 8 µs for the other modes; BENCHMARKS.md); the seed's DSP used ≈ 10 % of 125 µs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["PSI_MIN", "LAMBDA_DEFAULT", "LossSplit", "LossCoefficients", "flat_currents",
           "controllable_losses", "loss_coefficients", "psi_opt", "psi_max", "psi_sat",
           "efficiency", "torque_trajectory", "flux_prototype", "remainder", "solve_mu", "FluxPlan",
           "plan_flux", "steady_state_flux", "loss_energy", "default_horizon", "OptimalFluxBVP",
           "solve_flux_bvp", "CurrentRefs", "current_refs", "EfficiencyOptimizer"]

PSI_MIN = 0.2
"""Lower flux limit ψ_rd,Min of (6.13) (Vs)."""
LAMBDA_DEFAULT = 200.0
"""Eigenvalue λ of the torque transient (6.23) (1/s): 5 ms, the seed's Fig. 6.2 and 6.3.1."""


@dataclass(frozen=True)
class LossSplit:
    """Controllable losses (W): stator copper (6.1), rotor copper (6.2), iron (6.7); sum (6.8)."""

    stator_cu: np.ndarray | float
    rotor_cu: np.ndarray | float
    iron: np.ndarray | float

    @property
    def total(self):
        """P_loss of (6.8) (W)."""
        return self.stator_cu + self.rotor_cu + self.iron


def flat_currents(params, psi_rd, dpsi_rd, tau):
    """``(i_sd, i_sq)`` (A) from flux ψ_rd (Vs), dψ_rd/dt (V) and torque τ (N·m), (6.16), (6.15)."""
    eta = params.R_r / params.L_r
    i_sd = (psi_rd + dpsi_rd / eta) / params.L_m
    i_sq = tau / psi_rd * params.L_r / (1.5 * params.n_p * params.L_m)
    return i_sd, i_sq


def controllable_losses(params, i_sd, i_sq, psi_rd, omega_m) -> LossSplit:
    """Losses (6.1), (6.2), (6.7) (W) for currents (A), flux ψ_rd (Vs) and speed ω_M (rad/s).

    Rotor current from (C.21) in the flux frame; iron loss ``3/2 (n_p ω_M L_m/L_r ψ_rd)²/R_m``.
    Works elementwise on arrays.
    """
    L_m, L_r = params.L_m, params.L_r
    i_rd = (psi_rd - L_m * i_sd) / L_r
    i_rq = -L_m * i_sq / L_r
    u_m = params.n_p * omega_m * L_m / L_r * psi_rd
    return LossSplit(1.5 * params.R_s * (i_sd ** 2 + i_sq ** 2),
                     1.5 * params.R_r * (i_rd ** 2 + i_rq ** 2),
                     1.5 * u_m ** 2 / params.R_fe)


@dataclass(frozen=True)
class LossCoefficients:
    """Coefficients k1..k4 of (6.17) at one speed, (6.18)–(6.21), and η = R_r/L_r (1/s).

    Units: k1 Ω/H², k2 Ω·s/H², k3 Ω·s²/H², k4 Ω (so that 3/2 k ψ² etc. are W).
    """

    k1: float
    k2: float
    k3: float
    k4: float
    eta: float

    def power(self, psi_rd, dpsi_rd, tau):
        """P_loss of (6.17) (W) from ψ_rd (Vs), dψ_rd/dt (V), τ (N·m); elementwise."""
        return 1.5 * (self.k1 * psi_rd ** 2 + self.k2 * psi_rd * dpsi_rd
                      + self.k3 * dpsi_rd ** 2 + self.k4 * tau ** 2 / psi_rd ** 2)

    def psi_opt(self, tau):
        """Unconstrained steady-state optimal flux (6.12) (Vs): ``(k4/k1)^(1/4) √|τ|``."""
        return (self.k4 / self.k1) ** 0.25 * abs(tau) ** 0.5

    @property
    def t_s(self) -> float:
        """``√(k3/k1)`` (s), the NR instant t_s of (6.30)."""
        return math.sqrt(self.k3 / self.k1)


def loss_coefficients(params, omega_m: float) -> LossCoefficients:
    """k1..k4 of (6.18)–(6.21) at the mechanical speed ``omega_m`` (rad/s)."""
    R_s, R_r, L_m, L_r, n_p = params.R_s, params.R_r, params.L_m, params.L_r, params.n_p
    eta = R_r / L_r
    k1 = R_s / L_m ** 2 + (n_p * omega_m * L_m / L_r) ** 2 / params.R_fe
    k2 = 2.0 * R_s / (eta * L_m ** 2)
    k3 = (R_r / L_r ** 2 + R_s / L_m ** 2) / eta ** 2
    k4 = 4.0 / (9.0 * n_p ** 2) * (R_s * L_r ** 2 / L_m ** 2 + R_r)
    return LossCoefficients(k1, k2, k3, k4, eta)


def psi_opt(params, tau, omega_m):
    """Unconstrained steady-state optimal flux (6.12) (Vs) at torque τ (N·m), speed ω_M (rad/s)."""
    return loss_coefficients(params, omega_m).psi_opt(tau)


def psi_max(params, omega_m):
    """Upper flux limit (Vs): ψ_rated, weakened to ``ψ_rated ω_rated/|ω|`` above rated speed."""
    return params.psi_rated * params.omega_rated / np.maximum(np.abs(omega_m), params.omega_rated)


def psi_sat(params, tau, omega_m, psi_min: float = PSI_MIN):
    """Limited optimal flux (6.13) (Vs): ψ_opt clipped to ``[psi_min, ψ_max(ω)]`` (ψ_max wins)."""
    return np.minimum(np.maximum(psi_opt(params, tau, omega_m), psi_min), psi_max(params, omega_m))


def efficiency(params, psi_rd, tau, omega_m):
    """Steady-state efficiency from the controllable losses (ψ' = 0, Fig. 6.1 right).

    Motoring (τ ω ≥ 0): ``P_mech/(P_mech + P_loss)``; generating: ``(|P_mech| - P_loss)/|P_mech|``.
    """
    p_mech = np.abs(tau * omega_m)
    p_loss = loss_coefficients(params, omega_m).power(psi_rd, 0.0, tau)
    return np.where(tau * omega_m >= 0, p_mech / (p_mech + p_loss), (p_mech - p_loss) / p_mech)


def torque_trajectory(t, m0: float, m1: float, lam: float = LAMBDA_DEFAULT):
    """Torque transient (6.23) (N·m) and its derivative (N·m/s) at t (s)."""
    x = np.exp(-lam * np.asarray(t, dtype=float))
    return m1 + (m0 - m1) * x, -lam * (m0 - m1) * x


def flux_prototype(t, f0: float, f1: float, mu: float):
    """Prototype (6.28): ``(ψ, ψ', ψ'')`` (Vs, V, V/s) at t (s) for eigenvalue μ (1/s)."""
    d = (f0 - f1) * np.exp(-mu * np.asarray(t, dtype=float))
    return f1 + d, -mu * d, mu * mu * d


def remainder(k: LossCoefficients, mu: float, t: float, f0: float, f1: float, m0: float,
              m1: float, lam: float = LAMBDA_DEFAULT) -> tuple[float, float]:
    """Remainder ``e(μ, t)`` (6.29)/(F.30) of (6.27) for the prototype (W·V²s²), and ∂e/∂μ."""
    tau = m1 + (m0 - m1) * math.exp(-lam * t)
    return _remainder(mu, t, f0 - f1, f1, k.k1, k.k3, k.k4 * tau * tau)


def _remainder(mu: float, t: float, f01: float, f1: float, k1: float, k3: float,
               k4_tau2: float) -> tuple[float, float]:
    """:func:`remainder` from the parts that do not depend on μ (the NR loop's function):
    ``f01 = f0 - f1`` and ``k4_tau2 = k4 τ(t)²`` with the torque (6.23) at ``t``."""
    d = f01 * math.exp(-mu * t)
    psi, ddpsi = f1 + d, mu * mu * d
    psi3 = psi ** 3
    e = k1 * psi3 * psi - k3 * psi3 * ddpsi - k4_tau2
    dpsi_dmu, dddpsi_dmu = -t * d, (2.0 * mu - mu * mu * t) * d
    de = (4.0 * k1 * psi3 * dpsi_dmu
          - k3 * (3.0 * psi * psi * dpsi_dmu * ddpsi + psi3 * dddpsi_dmu))
    return e, de


def solve_mu(k: LossCoefficients, f0: float, f1: float, m0: float, m1: float,
             lam: float = LAMBDA_DEFAULT, t_s: float | None = None, max_iter: int = 10,
             tol: float = 1e-6) -> tuple[float, int]:
    """Flux eigenvalue μ (1/s) with ``e(μ, t_s) = 0`` by Newton–Raphson (6.32), and the steps used.

    Starts at μ = η, keeps ``η ≤ μ ≤ λ`` (6.33), limits each step to λ/10, stops after a step below
    ``tol`` (1/s), when a bound blocks the step or derivative is zero, or after ``max_iter`` steps
    (seed: ≈ 10). ``t_s`` defaults to (6.30). For ``f0 = f1`` every μ fits: returns (η, 0).
    """
    t_s = k.t_s if t_s is None else t_s
    lo, hi, step_max = k.eta, max(lam, k.eta), 0.1 * lam
    mu = lo
    if f0 == f1:
        return mu, 0
    tau = m1 + (m0 - m1) * math.exp(-lam * t_s)
    f01, k1, k3, k4_tau2 = f0 - f1, k.k1, k.k3, k.k4 * tau * tau
    for n in range(1, max_iter + 1):
        e, de = _remainder(mu, t_s, f01, f1, k1, k3, k4_tau2)
        if de == 0.0:
            return mu, n
        # μ - clip(e/de, ±λ/10), then clipped to [lo, hi] (as min/max, NaN included, but faster)
        dmu = e / de
        dmu = dmu if dmu < step_max else step_max
        dmu = dmu if dmu > -step_max else -step_max
        mu_new = mu - dmu
        mu_new = mu_new if mu_new > lo else lo
        mu_new = mu_new if mu_new < hi else hi
        step, mu = abs(mu_new - mu), mu_new
        if step <= tol:
            return mu, n
    return mu, max_iter


class FluxPlan(NamedTuple):
    """Approximate optimal flux trajectory (:func:`plan_flux`): prototype (6.28) toward
    ``f1`` = ψ_opt(m1) (6.12) with eigenvalue ``mu`` (1/s), applied flux limited to
    ``[psi_lo, psi_hi]`` (6.13) (Vs); ``n_iter`` Newton–Raphson steps. (A NamedTuple: one is
    made every period.)"""

    f0: float
    f1: float
    mu: float
    n_iter: int
    psi_lo: float
    psi_hi: float

    def __call__(self, t):
        """``(ψ, ψ')`` (Vs, V) at t (s), elementwise; ψ' = 0 where the limit is active."""
        psi, dpsi, _ = flux_prototype(t, self.f0, self.f1, self.mu)
        inside = (psi > self.psi_lo) & (psi < self.psi_hi)
        return np.clip(psi, self.psi_lo, self.psi_hi), np.where(inside, dpsi, 0.0)

    @property
    def psi_end(self) -> float:
        """The limited end value ψ_sat(m1) of (6.13) (Vs)."""
        return min(max(self.f1, self.psi_lo), self.psi_hi)


def plan_flux(k: LossCoefficients, psi0: float, m0: float, m1: float, psi_hi: float,
              lam: float = LAMBDA_DEFAULT, psi_lo: float = PSI_MIN, t_s: float | None = None,
              max_iter: int = 10) -> FluxPlan:
    """The seed's real-time approximation (6.28)–(6.33) from the present flux ``psi0`` (Vs) for the
    torque transient m0 → m1 (N·m), limits ``psi_lo ≤ ψ ≤ psi_hi`` (Vs, e.g. PSI_MIN and ψ_max(ω)).

    **Deviation:** the seed sets ``f1 = ψ_sat(m1)`` (limited by (6.13)); with an active limit that
    end value is no stationary point of (6.27) and ``e(μ, t_s)`` has no zero (Table B.2, rated
    torque at rated speed: ψ_opt = 1.05 Vs > 0.9 Vs, e < 0 for all μ, NR cycles). Here μ and the
    prototype use the unconstrained ψ_opt(m1) of (6.12) and (6.13) limits the applied flux (the
    seed's method whenever no limit is active).
    """
    f1 = k.psi_opt(m1)
    mu, n = solve_mu(k, psi0, f1, m0, m1, lam, t_s, max_iter)
    return FluxPlan(float(psi0), float(f1), mu, n, float(psi_lo), float(psi_hi))


def steady_state_flux(k: LossCoefficients, t, m0: float, m1: float, psi_hi: float,
                      lam: float = LAMBDA_DEFAULT, psi_lo: float = PSI_MIN):
    """Steady-state criterion along (6.23): ``ψ = ψ_sat(τ(t))`` of (6.13) (Vs), and ψ' (V)."""
    tau, dtau = torque_trajectory(t, m0, m1, lam)
    psi = k.psi_opt(tau)
    inside = (psi > psi_lo) & (psi < psi_hi)
    dpsi = np.where(inside, 0.5 * psi * dtau / np.where(inside, tau, 1.0), 0.0)
    return np.clip(psi, psi_lo, psi_hi), dpsi


def loss_energy(k: LossCoefficients, t, psi_rd, dpsi_rd, tau) -> float:
    """Cost (6.22): ``∫ P_loss dt`` (J) of (6.17) over the samples ``t`` (s), trapezoidal rule."""
    return float(np.trapezoid(k.power(psi_rd, dpsi_rd, tau), t))


def default_horizon(k: LossCoefficients, lam: float = LAMBDA_DEFAULT) -> float:
    """Horizon T of the BVP (s): ``10 √(k3/k1) + 10/λ`` (our choice, see the module docstring)."""
    return 10.0 * k.t_s + 10.0 / lam


@dataclass(frozen=True)
class OptimalFluxBVP:
    """Exact optimal flux trajectory (6.27) on ``[0, T]`` (see :func:`solve_flux_bvp`).

    ``t_entry`` is the entry time onto the limited end value (None: fixed end ψ(T) = psi_end); the
    free arc ``[0, t_free]`` is ``sol`` (the ``solve_bvp`` result, time normalized by ``t_free``).
    """

    T: float
    t_free: float
    t_entry: float | None
    psi_end: float
    sol: object

    def __call__(self, t):
        """``(ψ, ψ', ψ'')`` (Vs, V, V/s) at t (s); ψ'' from the spline (not the ODE), for checks."""
        t = np.asarray(t, dtype=float)
        s = np.clip(t / self.t_free, 0.0, 1.0)
        y, dy = self.sol.sol(s), self.sol.sol(s, 1)
        free = t <= self.t_free
        return (np.where(free, y[0], self.psi_end), np.where(free, y[1] / self.t_free, 0.0),
                np.where(free, dy[1] / self.t_free ** 2, 0.0))


def solve_flux_bvp(k: LossCoefficients, psi0: float, psi_end: float, m0: float, m1: float,
                   lam: float = LAMBDA_DEFAULT, T: float | None = None,
                   tol: float = 1e-8) -> OptimalFluxBVP:
    """Exact solution of the Euler–Lagrange BVP (6.27) with ``ψ(0) = psi0``, ``ψ(T) = psi_end``.

    ``psi_end`` is ψ_sat(m1) of (6.13). If it is not the unconstrained optimum of m1 (a limit is
    active) the limit is a state constraint: the free arc ends at the unknown entry time ``T_e``
    with ``ψ(T_e) = psi_end``, ``ψ'(T_e) = 0`` (module docstring). ``T`` defaults to
    :func:`default_horizon` and is extended to T_e if that is later. Raises RuntimeError if
    solve_bvp fails.
    """
    from scipy.integrate import solve_bvp  # here: scipy.integrate (with scipy.optimize) costs
    # 0.3 s of every process's start (node, sweep worker) and only this reference needs it

    T = default_horizon(k, lam) if T is None else T
    clipped = not math.isclose(psi_end, k.psi_opt(m1), rel_tol=1e-9)

    def rhs(s, y, t_free):
        # normalized time s = t/t_free: y = (ψ, dψ/ds), d²ψ/ds² = t_free² ψ'' with ψ'' from (6.27)
        tau = m1 + (m0 - m1) * np.exp(-lam * t_free * s)
        return np.vstack((y[1], t_free ** 2 * (k.k1 * y[0] - k.k4 * tau ** 2 / y[0] ** 3) / k.k3))

    s = np.linspace(0.0, 1.0, 400)
    mu = 1.5 * math.sqrt(k.k1 / k.k3)            # middle of (F.32): initial guess only
    if clipped:
        t_e0 = 4.0 / mu
        y0 = np.vstack((psi_end + (psi0 - psi_end) * (1.0 - s) ** 2,
                        -2.0 * (psi0 - psi_end) * (1.0 - s)))
        res = solve_bvp(lambda s_, y, p: rhs(s_, y, p[0]),
                        lambda ya, yb, p: np.array([ya[0] - psi0, yb[0] - psi_end, yb[1]]),
                        s, y0, p=[t_e0], tol=tol, max_nodes=100000)
        t_free = float(res.p[0])
    else:
        psi, dpsi, _ = flux_prototype(s * T, psi0, psi_end, mu)
        res = solve_bvp(lambda s_, y: rhs(s_, y, T),
                        lambda ya, yb: np.array([ya[0] - psi0, yb[0] - psi_end]),
                        s, np.vstack((psi, dpsi * T)), tol=tol, max_nodes=100000)
        t_free = T
    if not (res.success and t_free > 0):
        raise RuntimeError(f"solve_bvp failed: {res.message}")
    return OptimalFluxBVP(max(T, t_free), t_free, t_free if clipped else None, psi_end, res)


class CurrentRefs(NamedTuple):
    """Current references of one period (A), the flux they give (Vs) and the limit flags."""

    i_sd: float
    i_sq: float
    psi_rd_next: float
    d_limited: bool
    q_limited: bool


def current_refs(params, psi_rd: float, psi_rd_ref_next: float, tau_ref_next: float,
                 T_s: float, i_max: float) -> CurrentRefs:
    """Currents for one period, saturation law of 6.3.1 (box limit ``|i_sd|, |i_sq| ≤ i_max``, A).

    ``i_sd`` held over ``T_s`` moves the flux exactly as ``ψ_next = a ψ + (1 - a) L_m i_sd``,
    ``a = e^(-η T_s)`` (rotor model, discrete (6.16)), so the reference ``i_sd = (ψ*_next - a ψ) /
    ((1 - a) L_m)``; it is clipped, and ``i_sq`` (6.15) uses the flux the clipped i_sd really gives:
    when i_sd is at its limit the flux lags its reference and i_sq rises so that the torque
    trajectory is still tracked (until i_sq reaches its own limit).
    """
    a = math.exp(-T_s * params.R_r / params.L_r)
    i_sd_ref = (psi_rd_ref_next - a * psi_rd) / ((1.0 - a) * params.L_m)
    i_sd = min(max(i_sd_ref, -i_max), i_max)
    psi_next = a * psi_rd + (1.0 - a) * params.L_m * i_sd
    i_sq_ref = tau_ref_next * params.L_r / (1.5 * params.n_p * params.L_m * psi_next)
    i_sq = min(max(i_sq_ref, -i_max), i_max)
    return CurrentRefs(i_sd, i_sq, psi_next, i_sd != i_sd_ref, i_sq != i_sq_ref)


class EfficiencyOptimizer:
    """Per-period flux and torque reference generator (module docstring, "Per-period use").

    Parameters
    ----------
    params : params-like
        Model parameters (module docstring), e.g. ``drive_ros.core.im.TABLE_B2``.
    T_s : float
        Call period (s), default 125 µs (the seed's 8 kHz).
    mode : {"dynamic", "steady_state", "rated"}
        Flux criterion (module docstring).
    lam : float
        Eigenvalue λ of the torque transient (6.23) (1/s).
    psi_min : float
        Lower flux limit of (6.13) (Vs).
    i_max : float or None
        Current limit of the saturation law (A), default ``params.i_rated``.
    t_s : float or None
        NR instant (s), default (6.30) at the present speed.
    tau0 : float
        Start value of the torque trajectory (N·m).
    """

    MODES = ("dynamic", "steady_state", "rated")

    def __init__(self, params, T_s: float = 125e-6, mode: str = "dynamic",
                 lam: float = LAMBDA_DEFAULT, psi_min: float = PSI_MIN, i_max: float | None = None,
                 t_s: float | None = None, tau0: float = 0.0):
        if mode not in self.MODES:
            raise ValueError(f"mode: must be one of {self.MODES}, got {mode!r}")
        if not (math.isfinite(T_s) and T_s > 0 and math.isfinite(lam) and lam > 0):
            raise ValueError(f"T_s, lam: need finite values > 0, got {T_s!r}, {lam!r}")
        self.params, self.T_s, self.mode, self.lam = params, float(T_s), mode, float(lam)
        self.psi_min = float(psi_min)
        self.i_max = float(params.i_rated if i_max is None else i_max)
        self.t_s = t_s
        self._x_lam = math.exp(-self.lam * self.T_s)
        self._omega = None  # speed of _at_speed: (k1..k4, ψ_max, t_s)
        self.reset(tau0)

    def reset(self, tau0: float = 0.0) -> None:
        """Restart the torque trajectory at ``tau0`` (N·m)."""
        self._tau = float(tau0)

    def torque_next(self, tau_ref: float, tau_now: float | None = None) -> float:
        """The torque reference (6.23) one period ahead (N·m) that :meth:`step` with the same
        arguments returns, without a state change (``tau_now`` as in :meth:`step`)."""
        m0 = self._tau if tau_now is None else float(tau_now)
        m1 = float(tau_ref)
        return m1 + (m0 - m1) * self._x_lam

    def step(self, psi_obs: float, tau_ref: float, omega_m: float,
             tau_now: float | None = None) -> tuple[float, float, dict]:
        """One period: ``(psi_ref_next, tau_ref_next, info)`` (Vs, N·m, dict) for t = T_s ahead.

        ``psi_obs`` observed flux magnitude (Vs) at the trajectory start, ``tau_ref`` commanded
        final torque m1 (N·m), ``omega_m`` speed (rad/s), ``tau_now`` the start torque m0 (N·m;
        default: the previous ``tau_ref_next``). ``info``: ``mu`` (1/s, NaN unless dynamic),
        ``n_iter``, ``psi_end`` (ψ_sat(m1), Vs), ``psi_max`` (Vs) and the :class:`CurrentRefs`
        fields.
        """
        p, T_s = self.params, self.T_s
        m1 = float(tau_ref)
        if omega_m != self._omega:  # k1..k4, ψ_max(ω) and t_s (6.30) depend on the speed only
            self._omega, k = omega_m, loss_coefficients(p, omega_m)
            t_s = k.t_s if self.t_s is None else self.t_s
            self._at_speed = (k, float(psi_max(p, omega_m)), t_s)
        k, psi_hi, t_s = self._at_speed
        m0 = self._tau if tau_now is None else float(tau_now)
        tau_next = self.torque_next(m1, tau_now)
        mu, n_iter = math.nan, 0
        if self.mode == "dynamic":
            plan = plan_flux(k, float(psi_obs), m0, m1, psi_hi, self.lam, self.psi_min, t_s)
            mu, n_iter, psi_end = plan.mu, plan.n_iter, plan.psi_end
            psi_next = min(max(plan.f1 + (plan.f0 - plan.f1) * math.exp(-mu * T_s), self.psi_min),
                           psi_hi)                                   # plan(T_s), scalar
        else:
            psi_end = min(max(k.psi_opt(m1), self.psi_min), psi_hi)
            psi_next = (min(max(k.psi_opt(tau_next), self.psi_min), psi_hi)
                        if self.mode == "steady_state" else psi_hi)
        cur = current_refs(p, float(psi_obs), psi_next, tau_next, T_s, self.i_max)
        self._tau = tau_next
        info = {"mu": mu, "n_iter": n_iter, "psi_end": psi_end, "psi_max": psi_hi,
                "i_sd": cur.i_sd, "i_sq": cur.i_sq, "psi_rd_next": cur.psi_rd_next,
                "d_limited": cur.d_limited, "q_limited": cur.q_limited}
        return psi_next, tau_next, info
