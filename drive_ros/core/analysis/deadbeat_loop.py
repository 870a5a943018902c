"""Closed loops of the deadbeat family with the two-step delay (seed section 3.3, Appendix D).

Scalar (one-axis) RL plant, Euler model (3.45)/(D.1): ``i[k+1] = (1-a) i[k] + b u[k] - b e[k]`` with
``a = T_s R/L``, ``b = T_s/L`` (3.46)/(D.2); the controller uses ``â = T_s R̂/L̂``, ``b̂ = T_s/L̂``.
Indexing is the seed's: ``u[k]`` is computed during interval ``k-1`` from ``i[k-1]`` (computational
delay) and acts on ``i[k+1]`` (plant delay), so the loop from measurement to effect has two steps.
The reference ``i*[k]`` is the one used for ``u[k]``; at nominal parameters, ``q = 1``,
``I/I* = z⁻¹``.

The transfer functions are derived here from the block equations (no typed-in coefficient lists).
Each block equation is one row of a linear system in the signals ``X = (I, I_pred, I_FB, U_R, Ê)``
with inputs ``W = (I*, E)``; entries are polynomials in the delay ``d = z⁻¹``:

====================  ==================================================================
(D.1)/(D.17)/(D.30)   ``i[k] - (1-a) i[k-1] - b u_R[k-1] - b ê[k-1] = -b e[k-1]``
(D.4)/(D.14)/(D.27)   ``i[k|k-1] - (1-â) i[k-1] - b̂ u_R[k-1] = 0``  (prediction uses ``u_R``)
(D.3)/(D.13)/(D.26)   ``i_FB[k] - q i[k|k-1] = (1-q) i*[k-1]``
(D.5)/(D.15)/(D.28)   ``b̂ u_R[k] + (1-â) i_FB[k] = i*[k]``
(D.16)/(D.29), (3.10) ``ê[k] - ê[k-1] - α(u_R[k-2] - i[k-1]/b̂ + (1-â) i[k-2]/b̂) = 0``
                      (no estimator: ``ê = 0``), ``α = T_s/(T_s + T_LP)``; ``T_LP = None``:
                      ``α = 1``
====================  ==================================================================

Cramer's rule with polynomial determinants gives ``I = (Δ_I*/Δ) I* + (Δ_E/Δ) E``. Multiplying every
row by ``z`` to its largest delay turns ``Δ`` into the characteristic polynomial of the loop in
``z`` (order 2 without, 4 with the estimator); its roots are what :func:`poles` returns, including
the poles at ``z = 0`` the seed counts in Fig. 4.2 ("one zero and two poles at the origin").
Transfer functions are returned unreduced over that polynomial (monic), exact with respect to
simulation.

Derived results (``P = 1-â``, ``A = 1-a``):

- ``G_db = b(z - P(1-q)) / (b̂(z-A)(z+Pq) + bP²q)``;
- with estimator, ``D(z) = b̂ z(z-1)(z-A)(z+Pq) + bP²q(z²-z+α) + bα(z-P)(z+Pq)``, which always has
  ``D(0) = 0``: ``D = z D'(z)``; ``G_i*i = b(z²-z+α)(z-P(1-q))/D(z)``,
  ``G_ei = -b b̂ z(z-1)(z+Pq)/D(z)``.

Where the printed Appendix D lists (:func:`printed_tf`) disagree with this derivation:

- (D.6)–(D.11), ``G_db``: ``a_0``, ``a_1`` and the second term of ``a_2`` carry ``1/b̂`` where the
  derivation has ``1/b`` (numerator normalized by ``1/b̂``): the printed loop has no plant gain and
  so hardly depends on L̂/L; the printed ``G_db`` equals the derived one only for ``b̂ = b``.
- (D.18)–(D.25), ``G_i*i``: the denominator (D.19)–(D.22) is exactly ``D'(z) = D(z)/z`` (correct);
  the numerator is the derived cubic divided by ``z`` with its constant term ``-bα(1-â)(1-q)``
  dropped, right only for ``q = 1``; for ``q < 1`` the printed ``G_i*i(1) = 1/(â + q - âq) ≠ 1``.
- (D.31)–(D.38), ``G_ei``: denominator ``-D'(z)`` (correct); numerator has the opposite overall sign
  (the printed first sample is ``+b``, the plant gives ``-b``), and (D.37), (D.38) read ``b̂b̂``
  where the derivation has ``b̂b``; at ``z = 1`` the printed numerator is ``b̂(b̂-b)``, the derived
  one 0.
- (D.47)/(D.48), steady state: substituting (D.45), (D.46) into (D.44) gives
  ``ī(â + q - âq) = ī*(â + q - âq)``, i.e. ``ī*/ī = 1`` for all parameters: the estimator has
  integral action. The printed left side ``ī(â + q)`` drops the ``-âq`` of ``(1-â)q``. See
  :func:`steady_state_ratio` and :func:`steady_state_ratio_printed_D48`.
- (D.42)/(D.43): the poles are complex for ``α > 1/4``; the printed "complex for α ≥ 1/4" and "the
  condition α ≥ 1/4 means T_LP ≥ 3T_s" have the inequality reversed (section 3.3 states
  ``α ≤ 1/4``).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numpy.polynomial import polynomial as npp

from drive_ros.core.analysis import pi_loop
from drive_ros.core.analysis.pi_loop import step_response

__all__ = ["deadbeat_tf", "disturbance_tf", "poles", "characteristic_polynomial", "stability_limit",
           "steady_state_ratio", "steady_state_ratio_printed_D48", "estimator_alpha",
           "estimator_poles", "estimator_poles_real", "critical_T_LP", "lowpass_condition",
           "printed_tf", "pole_map_png", "step_response", "T_S_B1", "R_Q_B1", "L_Q_B1",
           "FAST_T_LP", "SLOW_T_LP"]

#: Table B.1, q axis, 16 kHz.
T_S_B1, R_Q_B1, L_Q_B1 = 62.5e-6, 0.92, 7.2e-3
#: "Fast" estimator of chapter 4 (Fig. 4.2 b: "fast disturbance estimator T_LP = 3T_s") and slow
#: one.
FAST_T_LP = 3.0 * T_S_B1
SLOW_T_LP = 2e-3

_SIGNALS = ("I", "I_pred", "I_FB", "U_R", "E_hat")
_INPUTS = ("I_ref", "E")


# --------------------------------------------------------------------------- estimator (3.10), D.3
def estimator_alpha(T_s: float, T_LP: float | None) -> float:
    """``α = T_s/(T_s + T_LP)`` of (3.10); ``T_LP = None`` or 0: no low-pass, ``α = 1``."""
    if T_LP is None:
        return 1.0
    if T_LP < 0:
        raise ValueError("T_LP must be >= 0")
    return T_s / (T_s + T_LP)


def estimator_poles(T_s: float, T_LP: float | None) -> np.ndarray:
    """Poles (D.42) ``z = (1 ± √(1-4α))/2``: roots of ``z² - z + α`` (ideal parameters,
    ``a = â = 0``).

    (D.39) factors as ``-(z² - z + α)(z - (1-q))``: these two poles plus the pole ``z = 1-q`` of the
    q-mix, for every ``q`` ((D.40): ``q = 1``, (D.41): ``q = 0``).
    """
    return np.roots([1.0, -1.0, estimator_alpha(T_s, T_LP)])


def estimator_poles_real(T_s: float, T_LP: float | None) -> bool:
    """Whether the poles (D.42) are real: ``1 - 4α ≥ 0``."""
    return 1.0 - 4.0 * estimator_alpha(T_s, T_LP) >= 0.0


def critical_T_LP(T_s: float) -> float:
    """The ``T_LP`` where the discriminant ``1 - 4α`` of (D.42) vanishes:
    ``α = 1/4 ⇔ T_LP = 3 T_s``."""
    return T_s * (1.0 / 0.25 - 1.0)


def lowpass_condition(T_s: float, T_LP_values: Sequence[float | None]) -> list[dict]:
    """Condition (3.49)/(D.43) shown: per ``T_LP``, ``α``, the poles (D.42), their magnitude and
    realness.

    Real iff ``T_LP ≥ 3T_s`` (``α ≤ 1/4``); complex with magnitude ``√α`` otherwise; without
    low-pass (``None``/0, ``α = 1``) at ``½ ± j√3/2`` on the unit circle.
    """
    rows = []
    for T_LP in T_LP_values:
        p = estimator_poles(T_s, T_LP)
        rows.append(dict(T_LP=T_LP, alpha=estimator_alpha(T_s, T_LP), poles=p,
                         magnitude=float(np.max(np.abs(p))), real=estimator_poles_real(T_s, T_LP),
                         T_LP_ge_3Ts=(T_LP or 0.0) >= critical_T_LP(T_s) * (1 - 1e-12)))
    return rows


# --------------------------------------------------------------------------- polynomial algebra
def _trim(p: np.ndarray) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p != 0.0)
    return p[: nz[-1] + 1] if nz.size else np.zeros(1)


def _det(M: list[list[np.ndarray]]) -> np.ndarray:
    """Determinant of a square matrix of polynomials in ``d`` (ascending coefficients), Laplace."""
    n = len(M)
    if n == 1:
        return M[0][0]
    total = np.zeros(1)
    for j in range(n):
        if not np.any(M[0][j]):
            continue
        minor = [row[:j] + row[j + 1:] for row in M[1:]]
        term = npp.polymul(M[0][j], _det(minor))
        total = npp.polyadd(total, term) if j % 2 == 0 else npp.polysub(total, term)
    return _trim(total)


def _block_equations(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, plant="euler"):
    """Rows ``(M, N)`` of the block equations: ``M X = N W``, entries ascending in ``d = z⁻¹``.

    ``plant``: the plant row (D.1) Euler-discretized as (3.45) (the seed's analysis), or ``"exact"``
    ZOH (what the bench simulates); the controller's model is always Euler, (4.2)–(4.4)."""
    if not 0.0 <= q <= 1.0:
        raise ValueError("q must be in [0, 1]")
    if T_LP is not None and not estimator:
        raise ValueError("T_LP given but estimator=False")
    A, b = pi_loop._plant_coefficients(T_s, R, L, plant)  # (D.2): A = 1 - a for "euler"
    a_h, b_h = T_s * R_hat / L_hat, T_s / L_hat
    P = 1.0 - a_h
    c = lambda *coef: np.array(coef, dtype=float)     # noqa: E731  polynomial c0 + c1 d + ...
    z0 = c(0.0)
    #            I                  I_pred    I_FB    U_R              E_hat          | I*         E
    M = [[c(1.0, -A),            z0,      z0,     c(0.0, -b),      c(0.0, -b)],     # (D.1)
         [c(0.0, -P),            c(1.0),  z0,     c(0.0, -b_h),    z0],             # (D.4)
         [z0,                    c(-q),   c(1.0), z0,              z0],             # (D.3)
         [z0,                    z0,      c(P),   c(b_h),          z0]]             # (D.5)
    N = [[z0, c(0.0, -b)], [z0, z0], [c(0.0, 1.0 - q), z0], [c(1.0), z0]]
    if estimator:                                                                   # (D.16)
        alpha = estimator_alpha(T_s, T_LP)
        M.append([c(0.0, alpha / b_h, -alpha * P / b_h), z0, z0, c(0.0, 0.0, -alpha), c(1.0, -1.0)])
    else:
        M.append([z0, z0, z0, z0, c(1.0)])
    N.append([z0, z0])
    return M, N


def _solve(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, inp: str, plant: str = "euler"):
    """``(num, den)`` in ``z`` (descending) of ``I/W_inp``; ``den`` = characteristic polynomial,
    monic."""
    M, N = _block_equations(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, plant)
    delta = _det(M)
    j = _INPUTS.index(inp)
    MI = [[N[r][j]] + M[r][1:] for r in range(len(M))]   # column of I replaced by the input column
    num = _det(MI)
    # row r multiplied by z^(largest delay of the unknowns in row r): Δ(1/z) z^n is the
    # char. polynomial
    n = sum(max(len(_trim(e)) - 1 for e in row) for row in M)
    if len(_trim(delta)) - 1 > n:
        raise AssertionError("determinant degree exceeds the row degrees")
    n = max(n, len(_trim(num)) - 1)   # an input delayed more than the loop: extra z⁻¹
    den_z = np.zeros(n + 1)
    den_z[: len(_trim(delta))] = _trim(delta)
    num_z = np.zeros(n + 1)
    num_z[: len(_trim(num))] = _trim(num)
    if den_z[0] == 0.0:
        raise ValueError("improper loop (leading coefficient 0)")
    num_z, den_z = num_z / den_z[0], den_z / den_z[0]
    first = np.flatnonzero(num_z)                     # drop leading zeros of the numerator only
    return (num_z[first[0]:] if first.size else np.zeros(1)), den_z


# ------------------------------------------------------------------------ public transfer functions
def deadbeat_tf(T_s: float, R: float, L: float, R_hat: float, L_hat: float, q: float = 1.0,
                estimator: bool = False, T_LP: float | None = None,
                plant: str = "euler") -> tuple[np.ndarray, np.ndarray]:
    """``I(z)/I*(z)``: ``G_db`` (3.47)/(D.6) with ``estimator=False``, ``G_i*i`` (3.48)/(D.18) with
    it.

    Parameters
    ----------
    T_s : float
        Sampling period (s).
    R, L : float
        Plant resistance (Ω) and inductance (H).
    R_hat, L_hat : float
        Resistance and inductance the controller (and estimator) assume.
    q : float
        Feedback/feedforward mix (3.40), ``1``: conventional deadbeat, ``0``: feedforward
        linearization.
    estimator : bool
        Disturbance estimator (3.10)/(D.16) in the loop.
    T_LP : float, optional
        Estimator low-pass time constant; ``None`` (with ``estimator``): no low-pass, ``α = 1``.
    plant : str
        ``"euler"`` (3.45), as the seed's Appendix D, or ``"exact"`` ZOH, as the bench simulates.

    Returns
    -------
    num, den : ndarray
        Descending powers of ``z``; ``den`` is the monic characteristic polynomial of the loop
        (order 2 without, 4 with estimator), not reduced against ``num``.

    Derived: ``G_db = b(z-(1-â)(1-q))/(b̂(z-(1-a))(z+(1-â)q) + b(1-â)²q)``. Printed (D.7)–(D.9) put
    ``1/b̂`` where this has ``1/b`` (no plant gain); printed (D.23)–(D.25) drop the constant
    ``-bα(1-â)(1-q)`` of the numerator and the denominator's root ``z = 0`` (correct only for
    q = 1).
    """
    return _solve(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, "I_ref", plant)


def disturbance_tf(T_s: float, R: float, L: float, R_hat: float, L_hat: float, q: float = 1.0,
                   estimator: bool = True, T_LP: float | None = None,
                   plant: str = "euler") -> tuple[np.ndarray, np.ndarray]:
    """``G_ei = I(z)/E(z)`` (3.48)/(D.31), ``i* = 0``, disturbance entering the plant as
    ``-b e[k]``.

    Same arguments and conventions as :func:`deadbeat_tf` (``estimator`` defaults to True here, as
    in (D.31); ``False`` gives the deadbeat loop's disturbance response without estimator).

    Derived with estimator: ``G_ei = -b b̂ z(z-1)(z+(1-â)q)/D(z)``, ``G_ei(1) = 0`` for any
    parameter error. Printed (D.32)–(D.38): denominator ``-D(z)/z`` (correct), but the numerator has
    the opposite overall sign and (D.37)/(D.38) read ``b̂b̂`` where the derivation has ``b̂b``.
    """
    return _solve(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, "E", plant)


def characteristic_polynomial(T_s: float, R: float, L: float, R_hat: float, L_hat: float,
                              q: float = 1.0, estimator: bool = False,
                              T_LP: float | None = None, plant: str = "euler") -> np.ndarray:
    """Monic characteristic polynomial (descending ``z``) shared by ``G_db``/``G_i*i`` and
    ``G_ei``."""
    return _solve(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, "I_ref", plant)[1]


def poles(T_s: float, R: float, L: float, R_hat: float, L_hat: float, q: float = 1.0,
          estimator: bool = False, T_LP: float | None = None, plant: str = "euler") -> np.ndarray:
    """Closed-loop poles: roots of :func:`characteristic_polynomial` (same for reference and
    disturbance).

    Without estimator (``R = 0``) the polynomial is ``z² - (1-q)z + q(L̂/L - 1)``: for ``q = 1``,
    ``|z|² = L̂/L - 1``, unstable from ``L̂ = 2L``; for ``0 < q < 1`` from ``L̂/L = 1 + 1/q``
    (section 4.1.3, "Δ = 1/q"); for ``q = 0`` the poles ``0, 1-a`` do not depend on L̂.
    """
    return np.roots(characteristic_polynomial(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, plant))


def _radius(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, plant="euler") -> float:
    return float(np.max(np.abs(poles(T_s, R, L, R_hat, L_hat, q, estimator, T_LP, plant))))


def stability_limit(param: str = "L_hat_over_L", T_s: float = T_S_B1, R: float = R_Q_B1,
                    L: float = L_Q_B1, R_hat: float | None = None, L_hat: float | None = None,
                    q: float = 1.0, estimator: bool = False, T_LP: float | None = None,
                    direction: str = "up", start: float = 1.0, hi: float = 20.0,
                    step: float = 0.01, tol: float = 1e-9, plant: str = "euler") -> float:
    """Ratio ``L̂/L`` (or ``R̂/R``) where the largest pole magnitude first crosses 1.

    Starting at the ratio ``start`` (default: nominal, 1; the other ratio at its nominal
    ``R̂ = R`` / ``L̂ = L`` unless given), the ratio is stepped by ``step`` up to ``hi``
    (``direction="up"``) or down towards 0 (``"down"``) until the largest pole magnitude reaches 1,
    then bisected to ``tol``.

    ``plant``: the plant row Euler (3.45), as the seed's Appendix D, or ``"exact"`` ZOH, as the
    bench simulates (the limits differ by up to 0.4 %).

    Returns ``math.inf`` (up) or ``0.0`` (down) if no crossing is found. Raises ``ValueError`` if
    the loop at ``start`` is not strictly stable: e.g. the estimator without low-pass (``α = 1``),
    whose nominal poles (D.42) lie on the unit circle; it is stable only for ``L̂ < L``, so with
    ``start=0.5`` its limit comes out at ``L̂/L = 1``.
    """
    if param not in ("L_hat_over_L", "R_hat_over_R"):
        raise ValueError("param must be 'L_hat_over_L' or 'R_hat_over_R'")
    R_hat = R if R_hat is None else R_hat
    L_hat = L if L_hat is None else L_hat

    def radius(r: float) -> float:
        if param == "L_hat_over_L":
            return _radius(T_s, R, L, R_hat, r * L, q, estimator, T_LP, plant)
        return _radius(T_s, R, L, r * R, L_hat, q, estimator, T_LP, plant)

    if radius(start) >= 1.0 - 1e-12:
        raise ValueError(f"the loop is not strictly stable at ratio {start}; "
                         "no stability limit to find")
    sign = 1.0 if direction == "up" else -1.0
    if direction not in ("up", "down"):
        raise ValueError("direction must be 'up' or 'down'")
    lo = float(start)
    while True:
        nxt = lo + sign * step
        if (direction == "up" and nxt > hi) or (direction == "down" and nxt <= 0.0):
            return math.inf if direction == "up" else 0.0
        if radius(nxt) >= 1.0:
            break
        lo = nxt
    hi_ = nxt
    while abs(hi_ - lo) > tol:
        mid = 0.5 * (lo + hi_)
        if radius(mid) < 1.0:
            lo = mid
        else:
            hi_ = mid
    return 0.5 * (lo + hi_)


# --------------------------------------------------------------------------- steady state, D.4
def steady_state_ratio(T_s: float, R: float, L: float, R_hat: float, L_hat: float, q: float = 1.0,
                       estimator: bool = True, T_LP: float | None = None) -> float:
    """``ī*/ī`` of (3.50)/(D.48), from the derived transfer function: ``1/G(1)`` (final-value
    theorem).

    This is the steady state of a step response only when the loop is stable (check :func:`poles`).
    With the estimator, ``G_i*i(1) = 1`` for every parameter error (the estimator integrates until
    ``b̂ ū_R = â ī``, (D.46)), so the ratio is exactly 1, not the printed (D.48)
    ``(â+q)/(â+q-âq)``: the printed (D.47) drops ``-âq`` from ``(1-â)q`` on its left side.
    Without the estimator the ratio differs from 1 under parameter error.
    """
    num, den = deadbeat_tf(T_s, R, L, R_hat, L_hat, q, estimator, T_LP)
    return float(np.polyval(den, 1.0) / np.polyval(num, 1.0))


def steady_state_ratio_printed_D48(a_hat: float, q: float) -> float:
    """(D.48) exactly as printed: ``(â + q)/(â + q - âq)`` — for comparison only (see module
    doc)."""
    return (a_hat + q) / (a_hat + q - a_hat * q)


# ----------------------------------------------------------------------- printed lists (comparison)
def printed_tf(which: str, T_s: float, R: float, L: float, R_hat: float, L_hat: float,
               q: float = 1.0, T_LP: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Transfer function with the coefficients exactly as printed in the seed — for comparison only.

    ``which``: ``"D6"`` (G_db, (D.6)–(D.11)), ``"D18"`` (G_i*i, (D.18)–(D.25)) or ``"D31"``
    (G_ei, (D.31)–(D.38)). Returned unnormalized, descending ``z``. Not used by the analysis.
    """
    a, b = T_s * R / L, T_s / L
    ah, bh = T_s * R_hat / L_hat, T_s / L_hat
    al = estimator_alpha(T_s, T_LP)
    A, P = 1.0 - a, 1.0 - ah
    if which == "D6":
        den = [1 / bh, -(1 / bh) * A + q * (1 / bh) * P,
               q * (1 / bh) * P ** 2 - q * (1 / bh) * A * P]
        num = [1 / bh, -(1 - q) * (1 / bh) * P]
    elif which == "D18":
        den = [bh, -bh - bh * A + bh * q * P,
               b * P ** 2 * q - bh * A * q * P + bh * A + b * al - bh * q * P,
               bh * A * q * P - b * P ** 2 * q + b * al * q * P - b * al * P]
        num = [b, b * (-1 - (1 - q) * P), b * (al + (1 - q) * P)]
    elif which == "D31":
        den = [-bh, -bh * P * q + bh + A * bh,
               bh * P * q + A * bh * P * q - A * bh - b * q * P ** 2 - b * al,
               -b * al * P * q + b * al * P - A * bh * P * q + b * q * P ** 2]
        num = [-bh * b, bh * bh * (1 - q * P), bh * bh * P * q]
    else:
        raise ValueError("which must be 'D6', 'D18' or 'D31'")
    return np.array(num, dtype=float), np.array(den, dtype=float)


# --------------------------------------------------------------------------- pole maps
def _case_tf(case: dict, T_s, R, L, ratio: float):
    """``(num, den)`` of one pole-map case at ``L̂/L = ratio``."""
    kind = case.get("kind", "deadbeat")
    R_hat = case.get("R_hat_over_R", 1.0) * R
    if kind == "pi":
        num, den = pi_loop.pi_closed_loop(T_s, R, L, ratio * L, R_hat, case.get("two_dof", False),
                                          case.get("plant", "euler"))
        return num, den
    if kind != "deadbeat":
        raise ValueError(f"unknown case kind {kind!r}")
    args = (T_s, R, L, R_hat, ratio * L, case.get("q", 1.0), case.get("estimator", False),
            case.get("T_LP"))
    plant = case.get("plant", "euler")
    if case.get("response", "reference") == "disturbance":
        return disturbance_tf(*args, plant=plant)
    return deadbeat_tf(*args, plant=plant)


def pole_map_png(path, cases: list[dict], title: str, *, T_s: float = T_S_B1, R: float = R_Q_B1,
                 L: float = L_Q_B1, ratios: Sequence[float] | None = None) -> dict:
    """Pole maps like Fig. 2.7 / 4.2 / 4.5 / 4.9: one panel per case, poles over a sweep of
    ``L̂/L``.

    Each case is a dict: ``kind`` (``"deadbeat"``, default, or ``"pi"`` — symmetric-optimum PI of
    :mod:`~drive_ros.core.analysis.pi_loop`), for deadbeat ``q``, ``estimator``, ``T_LP``,
    ``response`` (``"reference"`` or ``"disturbance"``), optional ``R_hat_over_R``, ``ratios``,
    ``label`` and ``plant`` (``"euler"``, default, as the seed's figures, or ``"exact"``). Poles are
    colored by ``L̂/L``; the nominal poles (``L̂ = L``) are marked ``×``, the nominal zeros ``○``.
    The unit circle is drawn.

    Returns ``{"path", "panels": [{"label", "ratios", "max_radius"}]}``.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    default = np.linspace(0.2, 2.5, 47) if ratios is None else np.asarray(ratios, dtype=float)
    n = len(cases)
    cols = min(n, 2)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.8 * rows), squeeze=False,
                             layout="constrained")
    all_r = np.concatenate([np.asarray(c.get("ratios", default), dtype=float) for c in cases])
    norm = Normalize(vmin=float(all_r.min()), vmax=float(all_r.max()))
    cmap = plt.get_cmap("viridis")
    info = []
    theta = np.linspace(0.0, 2 * np.pi, 361)
    for ax, case in zip(axes.flat, cases):
        rs = np.asarray(case.get("ratios", default), dtype=float)
        ax.plot(np.cos(theta), np.sin(theta), "k-", lw=0.8)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.axvline(0.0, color="0.7", lw=0.5)
        pts, col = [], []
        for r in rs:
            p = np.roots(_case_tf(case, T_s, R, L, r)[1])
            pts.extend(p)
            col.extend([r] * len(p))
        pts = np.asarray(pts)
        ax.scatter(pts.real, pts.imag, c=col, cmap=cmap, norm=norm, s=10)
        num, den = _case_tf(case, T_s, R, L, 1.0)
        p0 = np.roots(den)
        z0 = np.roots(num) if len(np.trim_zeros(num, "f")) > 1 else np.array([])
        ax.plot(p0.real, p0.imag, "kx", ms=9, mew=1.8, label="poles, L̂ = L")
        if z0.size:
            ax.plot(z0.real, z0.imag, "o", mfc="none", mec="r", ms=9, label="zeros, L̂ = L")
        ax.set_aspect("equal")
        lim = max(1.15, float(np.max(np.abs(pts))) * 1.05) if pts.size else 1.15
        lim = min(lim, 2.5)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        label = case.get("label") or _default_label(case)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        ax.legend(fontsize=7, loc="lower left")
        info.append(dict(label=label, ratios=rs, max_radius=float(np.max(np.abs(pts)))))
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=axes.ravel().tolist(), label="L̂/L")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return dict(path=str(path), panels=info)


def _default_label(case: dict) -> str:
    if case.get("kind", "deadbeat") == "pi":
        return "PI, symmetric optimum" + (" (2DoF)" if case.get("two_dof") else "")
    resp = "G_ei" if case.get("response", "reference") == "disturbance" else (
        "G_i*i" if case.get("estimator") else "G_db")
    est = ""
    if case.get("estimator"):
        T_LP = case.get("T_LP")
        est = ", no low-pass" if T_LP is None else f", T_LP = {T_LP * 1e3:.4g} ms"
    return f"{resp}, q = {case.get('q', 1.0):g}{est}"
