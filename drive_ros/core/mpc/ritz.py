"""Ritz parameterization of the MPC (seed 5.2.3, (5.15)–(5.19)) and the sampled constraints of
Appendix F.3.

Currents as degree-``n`` power series in the normalized time ``s = t/T`` over the horizon
``t ∈ [0, T]`` (5.15)::

    i_d(t) = i_d0 + Σ_{k=1..n} α_dk (t/T)^k,     i_q(t) = i_q0 + Σ_{k=1..n} α_qk (t/T)^k

``α_d0 = i_d0`` and ``α_q0 = i_q0`` are the (fixed) initial conditions; the decision vector is
``x = α = (α_d1..α_dn, α_q1..α_qn)`` (2n entries, A). The voltages are not decision variables: they
follow by algebraic differentiation (5.17) and the controller's model (5.18)/(5.19), speed constant
over the horizon (5.6), reluctance torque neglected::

    u_d = R i_d + L_d di_d/dt - n_p ω_M L_q i_q               (+ û_d)
    u_q = R i_q + L_q di_q/dt + n_p ω_M L_d i_d + n_p ω_M ψ_PM (+ û_q)

``û`` is an optional constant voltage disturbance over the horizon (the estimate of a disturbance
observer, added to the model voltage so that the plant follows the planned currents; zero in the
seed's equations). Both currents and voltages are degree-``n`` polynomials in ``s`` whose power
coefficients are affine in ``α`` — this module gives those maps as matrices.

Interlay constant Δ(N) (Appendix F.3)
-------------------------------------
F.3 looks at ``P(s) = Σ_{i=0..N} c_i s^i`` on ``s ∈ [0, 1]`` with ``P(0) = c_0 ≤ 0`` (F.18) and
``P(k/N) ≤ 0``, ``k = 1..N`` (F.19), i.e. ``c_0·1 + Q c ≤ 0`` with the Vandermonde matrix
``Q_ij = (i/N)^j`` (F.20)/(F.21). Its bound is ``P(s) ≤ (-c_0) ε(s)`` with (F.23)::

    ε(s) = -1 + sᵀ Q⁻¹ (1, …, 1)ᵀ,      s = (s, s², …, s^N)ᵀ,      Δ(N) = sup_{s ∈ [0,1]} ε(s).

``ε`` is the degree-``N`` polynomial with ``ε(0) = -1`` and ``ε(k/N) = 0`` for ``k = 1..N``, i.e.
``ε(s) = -Π_{k=1..N} (1 - N s / k) = -ℓ_0(s)`` with ``ℓ_0`` the Lagrange basis polynomial of the
node 0 on the nodes ``0, 1/N, …, 1``. :func:`interlay_delta` evaluates this product (well
conditioned; ``Q`` itself has condition number ~1e17 at N = 20), brackets its maximum on a dense
grid and refines it by golden-section search. Values: Δ(2) = 0.125 (exactly 1/8), Δ(3) = 0.06415,
Δ(4) = 0.04167 (1/24), Δ(10) = 0.01182, Δ(20) = 0.00486 (seed: 0.125, 0.064, 0.041, 0.012, 0.005).

**What F.3 proves, exactly.** The step (F.20) ⇒ (F.22), ``Q c ≤ -c_0 1 ⇒ c ≤ -Q⁻¹ c_0 1``, needs
``Q⁻¹ ≥ 0`` elementwise, which is false (``Q⁻¹`` has entries of both signs for N ≥ 2). What is true:

1. ``Δ(N)`` is tight for the polynomial that is 0 at *all* the sample points: ``max P = -Δ P(0)``.
2. From the coefficient condition (F.22) itself (``c ≤ -c_0 Q⁻¹ 1`` componentwise), (F.23)/(F.24)
   follow, because ``s^j ≥ 0``.
3. From the sampled conditions (F.19) alone, ``P(s) = P(0) ℓ_0(s) + Σ_k P(k/N) ℓ_k(s)`` and the
   ``ℓ_k`` (k ≥ 1) are negative somewhere in (0, 1): a very negative sample value pushes ``P`` above
   zero between the samples, so *no* finite interlay makes (F.25)/(F.26) sufficient in general.
   Example (N = 2): ``P(0) = -1``, ``P(1/2) = -Δ``, ``P(1) = -5`` satisfies (F.26) and has
   ``P(1/4) > 0``. With two-sided bounds (a box ``lo ≤ i ≤ hi``) the sample values are bounded, and
   the overshoot between samples is bounded by the Lebesgue function of the nodes, but it can still
   exceed ``Δ`` times the initial distance (tests: random polynomials; for n = 3 about 15 % of
   random cubics with samples in the shrunk box leave the box, by up to 23 % of its width).

So the seed's sampled constraints with interlay (the default here, ``method="interlay"``) are what
the seed implements and are *approximately* sufficient for trajectories that do not swing hard
between the samples (constrained MPC optima, Table B.1: no excess at u_max = 560 V; at 220 V,
with many voltage rows active, up to 0.15 A and 2.6 V between the samples). ``method="bernstein"``
offers a sound alternative with the same number of affine rows: the Bernstein coefficients
``b_j = Σ_{i≤j} C(j,i)/C(N,i) c_i`` of ``P`` on [0, 1] bound it from above
(``P(s) = Σ_j b_j B_{j,N}(s)``, ``B_{j,N} ≥ 0``, ``Σ_j B_{j,N} = 1``), so ``b_j ≤ 0`` for all ``j``
is sufficient (``b_0 = P(0)``, ``b_N = P(1)``); it is more conservative.

Units: currents A, voltages V, inductances H, resistance Ω, flux Vs, speed ω_M mechanical rad/s,
times s.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["interlay_delta", "interlay_epsilon", "sampling_matrix", "bernstein_matrix",
           "power_basis", "RitzModel", "METHODS"]

METHODS = ("interlay", "bernstein")


def _check_degree(N) -> int:
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ValueError(f"degree: must be an integer >= 1, got {N!r}")
    return int(N)


def interlay_epsilon(s, N: int) -> np.ndarray:
    """ε(s) of (F.23), ``-1 + sᵀ Q⁻¹ 1 = -Π_{k=1..N} (1 - N s/k)``, for ``s`` array_like."""
    N = _check_degree(N)
    s = np.asarray(s, dtype=float)
    k = np.arange(1, N + 1, dtype=float)
    return -np.prod(1.0 - np.multiply.outer(s, N / k), axis=-1)


@lru_cache(maxsize=None)
def interlay_delta(N: int) -> float:
    """Interlay constant Δ(N) = sup_{s∈[0,1]} ε(s) of Appendix F.3 (dimensionless), computed
    numerically (see the module docstring for the exact statement it supports).

    ``ε`` is evaluated in its product form; its maximum is bracketed on a grid of 2000 N + 1 points
    and refined by golden-section search in the bracket (the maximum is interior for N ≥ 2 and
    ``ε`` is smooth, so the value is accurate to rounding). Δ(1) = 0 (the line through (0, -1) and
    (1, 0) has its maximum 0 at s = 1).
    """
    N = _check_degree(N)
    grid = np.linspace(0.0, 1.0, 2000 * N + 1)
    e = interlay_epsilon(grid, N)
    i = int(e.argmax())
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    g = (math.sqrt(5.0) - 1.0) / 2.0
    f = lambda s: float(interlay_epsilon(s, N))  # noqa: E731
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(200):
        if b - a < 1e-15:
            break
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return max(float(e[i]), fc, fd) + 0.0   # + 0.0: no -0.0 for N = 1


@lru_cache(maxsize=None)
def _bernstein(N: int) -> np.ndarray:
    W = np.zeros((N + 1, N + 1))
    for j in range(N + 1):
        for i in range(j + 1):
            W[j, i] = math.comb(j, i) / math.comb(N, i)
    W.setflags(write=False)
    return W


def bernstein_matrix(N: int) -> np.ndarray:
    """``W`` with ``W @ c`` = the Bernstein coefficients on [0, 1] of ``Σ c_i s^i`` (degree N)."""
    return _bernstein(_check_degree(N)).copy()


def power_basis(s, N: int, derivative: int = 0) -> np.ndarray:
    """Rows ``(d/ds)^derivative (1, s, …, s^N)`` for each ``s`` (shape ``(len(s), N+1)``)."""
    N = _check_degree(N)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    out = np.zeros((s.size, N + 1))
    for j in range(N + 1):
        if j >= derivative:
            c = math.perm(j, derivative)
            out[:, j] = c * s ** (j - derivative)
    return out


def sampling_matrix(N: int, method: str = "interlay") -> np.ndarray:
    """Matrix ``W`` ((N+1) × (N+1)): ``W @ c ≤ 0`` is the affine condition used for
    ``P(s) = Σ c_i s^i ≤ 0 on [0, 1]``.

    ``"interlay"`` (F.25)/(F.26): row 0 is ``P(0)``, row ``k`` is ``P(k/N) - Δ(N) P(0)``.
    ``"bernstein"``: row ``j`` is the Bernstein coefficient ``b_j`` (row 0 is ``P(0)`` as well).
    Row 0 can be dropped when ``P(0)`` does not depend on the decision variables.
    """
    N = _check_degree(N)
    if method == "interlay":
        W = power_basis(np.arange(N + 1) / N, N)
        W[1:, 0] -= interlay_delta(N)
        return W
    if method == "bernstein":
        return bernstein_matrix(N)
    raise ValueError(f"method: must be one of {METHODS}, got {method!r}")


class RitzModel:
    """Power-series currents and flatness-based voltages over one horizon (5.15)–(5.19).

    Parameters
    ----------
    L_d, L_q : float
        Controller model inductances (H).
    R_s : float
        Controller model stator resistance (Ω).
    psi_pm : float
        Controller model PM flux (Vs).
    n_p : int
        Pole pairs.
    T : float
        Horizon (s).
    n : int
        Polynomial degree (≥ 1).

    Coefficient layout: ``x = (α_d1..α_dn, α_q1..α_qn)``; the power coefficients in ``s = t/T`` of
    the currents are ``I_d = e_0 i_d0 + E x_d``, and of the voltages ``U = Mu0 x + ω_el Mu1 x +
    const`` (see :meth:`voltage_maps`).
    """

    def __init__(self, L_d: float, L_q: float, R_s: float, psi_pm: float, n_p: int, T: float,
                 n: int = 3):
        n = _check_degree(n)
        if not (L_d > 0 and L_q > 0 and R_s >= 0 and psi_pm >= 0 and T > 0 and n_p >= 1):
            raise ValueError("need L_d, L_q, T > 0, R_s, psi_pm >= 0, n_p >= 1")
        self.L_d, self.L_q = float(L_d), float(L_q)
        self.R_s, self.psi_pm = float(R_s), float(psi_pm)
        self.n_p = int(n_p)
        self.T = float(T)
        self.n = n
        m = n + 1
        E = np.zeros((m, n))
        E[1:, :] = np.eye(n)                      # x_k -> coefficient of s^k
        D = np.zeros((m, m))                      # d/ds on power coefficients
        for k in range(1, m):
            D[k - 1, k] = k
        self.E, self.D = E, D
        Z = np.zeros((m, n))
        # currents: (I_d; I_q) = Ei @ x + (e0 i_d0; e0 i_q0)
        self.Ei = np.block([[E, Z], [Z, E]])
        # voltages: (U_d; U_q) = (Mu0 + ω_el Mu1) @ x + const
        Ld, Lq, R, T = self.L_d, self.L_q, self.R_s, self.T
        self.Mu0 = np.block([[R * E + (Ld / T) * (D @ E), Z], [Z, R * E + (Lq / T) * (D @ E)]])
        self.Mu1 = np.block([[Z, -Lq * E], [Ld * E, Z]])

    @classmethod
    def from_params(cls, params, T: float, n: int = 3) -> "RitzModel":
        """From a :class:`~drive_ros.core.params.PMSMParams` (the controller's copy)."""
        return cls(params.L_d, params.L_q, params.R_s, params.psi_pm, params.n_p, T, n)

    # -- coefficient maps --------------------------------------------------------------------------
    def voltage_constant(self, i0, omega_m: float, u_dist=(0.0, 0.0)) -> tuple[float, float]:
        """The α-independent (and s-independent) part of (u_d, u_q) (V)."""
        w = self.n_p * float(omega_m)
        i_d0, i_q0 = float(i0[0]), float(i0[1])
        return (self.R_s * i_d0 - w * self.L_q * i_q0 + float(u_dist[0]),
                self.R_s * i_q0 + w * self.L_d * i_d0 + w * self.psi_pm + float(u_dist[1]))

    def current_coeffs(self, x, i0) -> np.ndarray:
        """Power coefficients in ``s`` of (i_d, i_q), shape (2, n+1) (A)."""
        x = np.asarray(x, dtype=float)
        C = (self.Ei @ x).reshape(2, self.n + 1)
        C[0, 0] += float(i0[0])
        C[1, 0] += float(i0[1])
        return C

    def voltage_coeffs(self, x, i0, omega_m: float, u_dist=(0.0, 0.0)) -> np.ndarray:
        """Power coefficients in ``s`` of (u_d, u_q) from (5.18)/(5.19), shape (2, n+1) (V)."""
        x = np.asarray(x, dtype=float)
        w = self.n_p * float(omega_m)
        C = ((self.Mu0 + w * self.Mu1) @ x).reshape(2, self.n + 1)
        h = self.voltage_constant(i0, omega_m, u_dist)
        C[0, 0] += h[0]
        C[1, 0] += h[1]
        return C

    # -- evaluation --------------------------------------------------------------------------------
    def basis(self, t, derivative: int = 0) -> np.ndarray:
        """Rows ``(d/dt)^derivative ((t/T)^0..(t/T)^n)`` (units 1/s^derivative)."""
        t = np.asarray(t, dtype=float)
        return power_basis(t / self.T, self.n, derivative) / self.T ** derivative

    def currents(self, x, i0, t) -> np.ndarray:
        """``i_dq(t)``, shape (len(t), 2) (A)."""
        return self.basis(t) @ self.current_coeffs(x, i0).T

    def current_derivatives(self, x, i0, t) -> np.ndarray:
        """``d/dt i_dq(t)`` (5.17), shape (len(t), 2) (A/s)."""
        return self.basis(t, 1) @ self.current_coeffs(x, i0).T

    def voltages(self, x, i0, omega_m: float, t, u_dist=(0.0, 0.0)) -> np.ndarray:
        """``u_dq(t)`` (5.18)/(5.19), shape (len(t), 2) (V)."""
        return self.basis(t) @ self.voltage_coeffs(x, i0, omega_m, u_dist).T
