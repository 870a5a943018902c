"""Full-order rotor-flux observer of the induction machine in the stator frame (seed 4.2.3,
(4.5)–(4.8)).

Conventions: peak-valued space vectors, components ``[α, β]`` in the stator frame, SI units (A, V,
Vs, H, Ω, s, rad/s). Parameters are "params-like": any object with the attributes ``R_s, R_r, L_s,
L_r, L_m, n_p`` (Table B.2: 2.66 Ω, 2.27 Ω, 255 mH, 255 mH, 245 mH, 1).

Model (2.16)–(2.19), with the constants of 2.3 (:func:`im_constants`)::

    η = R_r / L_r,   σ = 1 - L_m² / (L_s L_r),   β = L_m / (σ L_s L_r),
    γ = (R_s + (L_m/L_r)² R_r) / (σ L_s)

    d/dt i_s = -γ i_s + β (η I - ω J) ψ_r + u_s / (σ L_s)         (stator model, (2.16)/(2.17))
    d/dt ψ_r = (-η I + ω J) ψ_r + η L_m i_s                       (rotor model,  (2.18)/(2.19))

with ``ω = n_p ω_M`` and ``J = [[0, -1], [1, 0]]`` (rotation by +90°).

Observer (4.5)–(4.8), Euler forward, ``ĩ`` the observer's own current estimate, ``i`` the
measurement::

    ψ̃[n] = ((1 - T_s η) I + T_s ω J) ψ̃[n-1] + T_s η L_m i[n-1]
           + T_s ξ (ĩ[n-1] - i[n-1])
    ĩ[n] = (1 - T_s γ) ĩ[n-1] + T_s β (η I - ω J) ψ̃[n-1] + (T_s/(σL_s)) u[n-1]
           + T_s ξ (ĩ[n-1] - i[n-1])

implemented exactly as printed, with one correction: (4.7)/(4.8) print the input term as
``u/(σ L_s)`` without ``T_s``; it must be ``T_s u/(σ L_s)`` (Euler of (2.16), and dimensionally).
ξ is the seed's scalar feedback parameter (default 4, "for the machine of appendix B"), used with
the same value (and the printed sign) in the flux and the current equations. Any real ξ is accepted;
``ξ < 0`` is the opposite sign of the correction, ``-|ξ| (ĩ - i)``.

Error dynamics and eigenvalues
------------------------------
With ``e_ψ = ψ̃ - ψ`` and ``e_i = ĩ - i`` and an exact (Euler) plant, the error obeys
``e[n] = (I + T_s A_e) e[n-1]`` with the continuous error matrix
(:meth:`RotorFluxObserver.error_matrix`)::

    A_e = [[ -η I + ω J ,   ξ I        ],
           [ β(η I - ω J),  (ξ - γ) I  ]]

independent of the input and of the plant trajectory. For ``ξ = 0`` it is block triangular: the
flux eigenvalues are ``-η ± j ω`` as the seed says (the open-loop rotor model, convergence with the
rotor time constant ``1/η`` = 112 ms), plus the double current eigenvalue ``-γ``. The discrete
eigenvalues are ``1 + T_s λ``, i.e. ``exp(λ T_s)`` to first order.

For ``ξ ≠ 0`` the stator model feeds the current error back into the flux. With Table B.2 and the
printed sign the result depends strongly on speed (slowest eigenvalue, real part, 1/s)::

    rpm        0      500    1000   1500   2840
    ξ = 0    -8.90  -8.90  -8.90  -8.90  -8.90
    ξ = 4    -1.54  -3.08  -7.43  -13.7  -28.8

At standstill the loop ``e_ψ → βη e_ψ → e_i → ξ e_i → e_ψ`` is a positive feedback (its gain
``ξ β η > 0``), and ξ slows the observer down, down to the stability limit ``ξ = γ/(1 + β)`` = 4.85
at ``ω = 0`` (ξ = 4 is just below it); at speed the term ``-ω J`` turns the loop and ξ speeds it up
(faster than ξ = 0 above ≈ 1130 rpm). The opposite sign (ξ < 0 here) is faster at standstill but
unstable at high speed (ξ = -4: eigenvalues +77.7 ± 377j at 2840 rpm). So the seed's "for positive
values of ξ ... the observer will converge faster" holds with the printed sign only at speed; a
scalar real ξ cannot do both, which is the usual reason for speed-dependent (complex) observer
gains.

Timing and what is predicted
----------------------------
The seed: "the input signals i[k-1] and u[k-1] are all available at instant k" — the observer at
seed instant n uses the sample ``i[n-1]`` and the voltage ``u[n-1]`` applied after it. In the
lockstep bench (see :mod:`drive_ros.core.control.deadbeat` for the index map ``n = k + 1``), the
call at ``t_k`` has the sample ``i[k]`` and knows the voltage ``u[k]`` applied over
``[t_k, t_{k+1})`` (the controller's previous output), so::

    update(i[k], u[k], ω_M[k])  ->  ψ̃[k+1|k]   (and ĩ[k+1|k])

**The returned flux is the prediction for the next sampling instant t_{k+1}**, the instant at which
the voltage computed in this call starts to be applied. The Euler rotor model thus is the flux's
delay compensation (the seed: "the rotor model in the flux observer acts as delay compensation (or
prediction) algorithm for the rotor flux signal"), exactly like ``i[k+1|k]`` (2.29) is for the
current: a controller that needs the flux at ``t_{k+1}`` (field angle of the new voltage, ``Ψ_rd``
of (4.10), the deadbeat flux law (4.13)) uses the output directly, without a further predictor (as
long as ξ is small enough for the Euler rotor model to dominate). The estimate of the flux at
``t_k`` itself is the previous call's output (:attr:`RotorFluxObserver.psi_r_ab_prev`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["IMConstants", "im_constants", "RotorFluxObserver"]

_ndarray = np.ndarray


def _pair(x) -> tuple[float, float]:
    """The two components of a 2-vector (array_like) as floats."""
    if type(x) is _ndarray and x.ndim == 1:
        x = x.tolist()
    a, b = x
    return float(a), float(b)


@dataclass(frozen=True)
class IMConstants:
    """Induction-machine model constants of seed 2.3, from ``R_s, R_r, L_s, L_r, L_m, n_p``.

    Attributes
    ----------
    R_s, R_r, L_s, L_r, L_m : float
        The machine parameters (Ω, H).
    n_p : int
        Pole pairs.
    sigma : float
        Leakage coefficient ``σ = 1 - L_m²/(L_s L_r)``.
    sigma_Ls : float
        Transient (leakage) inductance ``σ L_s`` (H), the current loop's inductance (4.11).
    eta : float
        Inverse rotor time constant ``η = R_r/L_r`` (1/s).
    beta : float
        Coupling factor ``β = L_m/(σ L_s L_r)`` (1/H).
    gamma : float
        Inverse stator time constant ``γ = (R_s + (L_m/L_r)² R_r)/(σ L_s)`` (1/s).
    R_sigma : float
        The current loop's equivalent resistance ``σ L_s γ = R_s + (L_m/L_r)² R_r`` (Ω).
    """

    R_s: float
    R_r: float
    L_s: float
    L_r: float
    L_m: float
    n_p: int
    sigma: float
    sigma_Ls: float
    eta: float
    beta: float
    gamma: float
    R_sigma: float

    def torque(self, psi_r_ab, i_s_ab) -> float:
        """Air-gap torque (2.20) (N·m) from rotor flux and stator current (stator frame)."""
        pa, pb = _pair(psi_r_ab)
        ia, ib = _pair(i_s_ab)
        return 1.5 * self.n_p * self.L_m / self.L_r * (pa * ib - pb * ia)

    def i_sq_for_torque(self, tau: float, psi_rd: float) -> float:
        """``i_sq`` giving the torque ``tau`` (N·m) at the flux magnitude ``psi_rd`` (Vs),
        (2.27)."""
        return float(tau) / (1.5 * self.n_p * self.L_m / self.L_r * float(psi_rd))


def im_constants(params) -> IMConstants:
    """The constants σ, σL_s, η, β, γ of seed 2.3 from a params-like object (see module
    docstring)."""
    R_s, R_r = float(params.R_s), float(params.R_r)
    L_s, L_r, L_m = float(params.L_s), float(params.L_r), float(params.L_m)
    n_p = int(params.n_p)
    if not (all(math.isfinite(v) for v in (R_s, R_r, L_s, L_r, L_m))
            and R_s >= 0 and R_r > 0 and L_m > 0 and L_s > 0 and L_r > 0 and n_p >= 1):
        raise ValueError("need finite R_s >= 0, R_r > 0, L_s, L_r, L_m > 0 and n_p >= 1")
    sigma = 1.0 - L_m * L_m / (L_s * L_r)
    if not sigma > 0:
        raise ValueError(f"need L_m² < L_s L_r (σ > 0), got σ = {sigma}")
    sLs = sigma * L_s
    R_sig = R_s + (L_m / L_r) ** 2 * R_r
    return IMConstants(R_s, R_r, L_s, L_r, L_m, n_p, sigma, sLs, R_r / L_r,
                       L_m / (sLs * L_r), R_sig / sLs, R_sig)


class RotorFluxObserver:
    """Full-order rotor-flux observer (4.5)–(4.8) in the stator frame; see the module docstring.

    Parameters
    ----------
    params : params-like
        The observer's model parameters ``R_s, R_r, L_s, L_r, L_m, n_p`` (may differ from the
        plant's).
    T_s : float
        Sampling period (s).
    xi : float
        Feedback parameter ξ of (4.5)–(4.8) (printed sign; 0 = open-loop rotor model), seed: 4.
    psi_r_ab0 : array_like, shape (2,)
        Initial flux estimate (Vs), the estimate for the instant of the first call.
    """

    def __init__(self, params, T_s: float, xi: float = 4.0, psi_r_ab0=(0.0, 0.0)):
        self.c = im_constants(params)
        if not (T_s > 0 and math.isfinite(T_s)):
            raise ValueError(f"T_s: need a finite period > 0 (s), got {T_s!r}")
        if not math.isfinite(xi):
            raise ValueError(f"xi: must be finite, got {xi!r}")
        self.T_s = float(T_s)
        self.xi = float(xi)
        self.reset(psi_r_ab0)

    def reset(self, psi_r_ab0=(0.0, 0.0), i_s_ab0=None) -> None:
        """Restart from the flux estimate ``psi_r_ab0`` (Vs) for the instant of the next call; the
        current estimate ĩ starts at ``i_s_ab0`` (A), or at the first measurement if None."""
        self._psi = _pair(psi_r_ab0)
        self._psi_prev = self._psi
        self._i_est = None if i_s_ab0 is None else _pair(i_s_ab0)

    @property
    def psi_r_ab(self) -> np.ndarray:
        """The latest estimate ψ̃ (Vs): after :meth:`update` at ``t_k``, the prediction
        ψ̃[k+1|k]."""
        return np.array(self._psi)

    @property
    def psi_r_ab_prev(self) -> np.ndarray:
        """The estimate for the instant of the last call, ψ̃[k|k-1] (Vs)."""
        return np.array(self._psi_prev)

    @property
    def i_s_ab_est(self) -> np.ndarray:
        """The observer's current estimate ĩ (A): after :meth:`update` at ``t_k``, ĩ[k+1|k]."""
        return np.array((0.0, 0.0) if self._i_est is None else self._i_est)

    def update(self, i_s_ab_meas, u_s_ab_applied_prev, omega_m: float) -> np.ndarray:
        """One observer step (4.5)–(4.8) at ``t_k``; returns ψ̃[k+1|k] (Vs, αβ).

        Parameters
        ----------
        i_s_ab_meas : array_like, shape (2,)
            Measured stator current ``i[k]`` sampled at ``t_k`` (A, αβ).
        u_s_ab_applied_prev : array_like, shape (2,)
            Stator voltage ``u[k]`` applied over ``[t_k, t_{k+1})`` (V, αβ): the controller's output
            of the previous call (or what the inverter actually applied).
        omega_m : float
            Mechanical speed ω_M at ``t_k`` (rad/s).
        """
        c, T, xi = self.c, self.T_s, self.xi
        ia, ib = _pair(i_s_ab_meas)
        ua, ub = _pair(u_s_ab_applied_prev)
        w = c.n_p * float(omega_m)
        pa, pb = self._psi
        ja, jb = (ia, ib) if self._i_est is None else self._i_est
        fa, fb = T * xi * (ja - ia), T * xi * (jb - ib)          # T_s ξ (ĩ - i)
        ae = 1.0 - T * c.eta
        psi_a = ae * pa - T * w * pb + T * c.eta * c.L_m * ia + fa                       # (4.5)
        psi_b = ae * pb + T * w * pa + T * c.eta * c.L_m * ib + fb                       # (4.6)
        ag, bT, bu = 1.0 - T * c.gamma, T * c.beta, T / c.sigma_Ls
        i_a = ag * ja + bT * (c.eta * pa + w * pb) + bu * ua + fa                        # (4.7)
        i_b = ag * jb + bT * (c.eta * pb - w * pa) + bu * ub + fb                        # (4.8)
        self._psi_prev = self._psi
        self._psi = (psi_a, psi_b)
        self._i_est = (i_a, i_b)
        return np.array(self._psi)

    # -- analysis ----------------------------------------------------------------------------------
    def error_matrix(self, omega_m: float, xi: float | None = None,
                     discrete: bool = False) -> np.ndarray:
        """Error-dynamics matrix (4×4, state ``[e_ψα, e_ψβ, e_iα, e_iβ]``) at speed ``omega_m``.

        Continuous ``A_e`` of the module docstring, or with ``discrete=True`` the exact transition
        matrix of (4.5)–(4.8), ``I + T_s A_e``. ``xi`` defaults to this observer's ξ.
        """
        c = self.c
        xi = self.xi if xi is None else float(xi)
        w = c.n_p * float(omega_m)
        I2 = np.eye(2)
        J = np.array([[0.0, -1.0], [1.0, 0.0]])
        A = np.block([[-c.eta * I2 + w * J, xi * I2],
                      [c.beta * (c.eta * I2 - w * J), (xi - c.gamma) * I2]])
        return np.eye(4) + self.T_s * A if discrete else A

    def eigenvalues(self, omega_m: float, xi: float | None = None,
                    discrete: bool = False) -> np.ndarray:
        """Eigenvalues of :meth:`error_matrix` (1/s, or z with ``discrete=True``), sorted by real
        part, slowest (largest real part / magnitude) last."""
        ev = np.linalg.eigvals(self.error_matrix(omega_m, xi, discrete))
        key = np.abs(ev) if discrete else ev.real
        return ev[np.argsort(key, kind="stable")]
