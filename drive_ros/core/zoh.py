"""Exact zero-order-hold discretization of the PMSM's linear dq current model at constant speed,
in closed form: what the controllers' predictions need every period, without a matrix
exponential.

Model (2.8)/(2.9) in rotor coordinates (the MPC's (5.7)/(5.8)), electrical speed ω (rad/s)
constant over the step::

    di/dt = A i + g,    A = [[a, b], [c, d]] = [[-R/L_d, ω L_q/L_d], [-ω L_d/L_q, -R/L_q]],
    g = ((u_d - û_d)/L_d, (u_q - û_q - ω ψ_PM)/L_q)          (held voltage, constant back-EMF)

so that ``i(h) = Φ i(0) + Γ g`` with ``Φ = e^(Ah)`` and ``Γ = ∫_0^h e^(Aσ) dσ`` (:func:`rl_step`).
With ``m = (a+d)/2``, ``N = A - m I`` and ``N² = q I`` (``q = ((a-d)/2)² + bc``, Cayley–Hamilton)::

    Φ = e^(mh) (C I + S N),   C = cosh(√q h), S = sinh(√q h)/√q   (q < 0: cos, sin; q = 0: 1, h)
    Γ = A⁻¹ (Φ - I),          det A = R²/(L_d L_q) + ω² > 0 for R > 0 or ω ≠ 0

``Φ - I`` is formed from ``expm1`` and ``C - 1 = ±2 sinh²/sin²(√|q| h/2)``, so no digits are lost
when ``‖A‖h`` is small. For a voltage held in the stationary frame (the FCS controller) the dq
image of the held vector rotates, ``dw/dt = W w``, ``W = [[0, ω], [-ω, 0]]``, and its input map
``X = ∫_0^h e^(A(h-σ)) B e^(Wσ) dσ``, ``B = diag(1/L_d, 1/L_q)`` (:func:`rotating_input`), solves
the Sylvester equation ``A X - X W = Φ B - B e^(Wh)``; its columns ``x_1 + j x_2 = z`` satisfy
``(A - jω I) z = r_1 + j r_2``, a 2 × 2 complex system with determinant
``R²/(L_d L_q) + jωR(1/L_d + 1/L_q)``, nonzero for R > 0.

Matrices are row-major 4-tuples ``(m00, m01, m10, m11)`` of floats. Agreement with
``scipy.linalg.expm`` of the augmented system: test/test_perf_core.py.
"""
from __future__ import annotations

import math

__all__ = ["rl_step", "rotating_input"]


def _system(R: float, L_d: float, L_q: float, w: float) -> tuple[float, float, float, float]:
    return -R / L_d, w * L_q / L_d, -w * L_d / L_q, -R / L_q


def _phi(a: float, b: float, c: float, d: float, h: float):
    """``(Φ, Φ - I)`` of ``A = (a, b, c, d)`` over ``h`` (module docstring)."""
    m, dl = 0.5 * (a + d), 0.5 * (a - d)
    q = dl * dl + b * c
    if q > 0.0 and math.sqrt(q) * h >= 1.0:
        # stiff (‖A‖h large): cosh, sinh and e^(mh) over- and underflow apart, so form
        # e^(mh) C and e^(mh) S from the eigenvalues m ± √q, both ≤ 0 for R ≥ 0
        r = math.sqrt(q)
        ep, em = math.expm1((m + r) * h), math.expm1((m - r) * h)
        diag, eS = 0.5 * (ep + em), 0.5 * (ep - em) / r
        dm = (diag + eS * dl, eS * b, eS * c, diag - eS * dl)
        return (dm[0] + 1.0, dm[1], dm[2], dm[3] + 1.0), dm
    if q > 0.0:
        r = math.sqrt(q)
        x = r * h
        C, S, Cm1 = math.cosh(x), math.sinh(x) / r, 2.0 * math.sinh(0.5 * x) ** 2
    elif q < 0.0:
        r = math.sqrt(-q)
        x = r * h
        C, S, Cm1 = math.cos(x), math.sin(x) / r, -2.0 * math.sin(0.5 * x) ** 2
    else:
        C, S, Cm1 = 1.0, h, 0.0
    e = math.exp(m * h)
    diag = math.expm1(m * h) * C + Cm1         # e^(mh) C - 1
    eS = e * S
    dm = (diag + eS * dl, eS * b, eS * c, diag - eS * dl)
    return (dm[0] + 1.0, dm[1], dm[2], dm[3] + 1.0), dm


def _gamma(a: float, b: float, c: float, d: float, h: float, dm):
    """``Γ = A⁻¹ (Φ - I)`` from ``dm = Φ - I``."""
    if max(abs(a), abs(b), abs(c), abs(d)) * h < 1e-10:
        # ‖A h‖ < 1e-10 (R and ω ≈ 0, det A may underflow): Γ = h (I + A h/2), exact to rounding
        hh = 0.5 * h * h
        return h + a * hh, b * hh, c * hh, h + d * hh
    det = a * d - b * c                          # R²/(L_d L_q) + ω²: a sum of two squares
    return ((d * dm[0] - b * dm[2]) / det, (d * dm[1] - b * dm[3]) / det,
            (a * dm[2] - c * dm[0]) / det, (a * dm[3] - c * dm[1]) / det)


def rl_step(R: float, L_d: float, L_q: float, w: float, h: float):
    """``(Φ, Γ)`` of the dq current model over ``h`` (s) at the electrical speed ``w`` (rad/s),
    resistance ``R`` (Ω, >= 0) and inductances ``L_d, L_q`` (H): ``i(h) = Φ i(0) + Γ g`` (module
    docstring; Γ in s)."""
    a, b, c, d = _system(R, L_d, L_q, w)
    phi, dm = _phi(a, b, c, d, h)
    return phi, _gamma(a, b, c, d, h, dm)


def rotating_input(R: float, L_d: float, L_q: float, w: float, h: float):
    """``(Φ, X, Γ)``: :func:`rl_step` and the map ``X`` (s/H) of the dq image ``w_dq(0)`` (V) of a
    voltage held fixed in the stationary frame to ``i(h)`` (module docstring). Needs ``R > 0``."""
    if not R > 0:
        raise ValueError(f"R: must be > 0 for a held stationary-frame voltage, got {R!r}")
    a, b, c, d = _system(R, L_d, L_q, w)
    phi, (p00, p01, p10, p11) = _phi(a, b, c, d, h)
    g_d, g_q = 1.0 / L_d, 1.0 / L_q
    co_m1, si = -2.0 * math.sin(0.5 * w * h) ** 2, math.sin(w * h)  # e^(Wh) - I, accurately
    # r = (Φ - I) B - B (e^(Wh) - I) = Φ B - B e^(Wh); columns r_1, r_2 -> z = r_1 + j r_2
    z0 = complex(p00 * g_d - g_d * co_m1, p01 * g_q - g_d * si)
    z1 = complex(p10 * g_d + g_q * si, p11 * g_q - g_q * co_m1)
    aj, dj = a - 1j * w, d - 1j * w
    det = aj * dj - b * c                        # R²/(L_d L_q) + jωR(1/L_d + 1/L_q)
    x0, x1 = (dj * z0 - b * z1) / det, (aj * z1 - c * z0) / det
    gamma = _gamma(a, b, c, d, h, (p00, p01, p10, p11))
    return phi, (x0.real, x0.imag, x1.real, x1.imag), gamma
