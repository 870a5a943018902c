"""Closed-loop transfer functions of the PI current loop with the two-step delay (seed section 2.7).

Polynomials are in ``z``, numpy descending powers; a transfer function is a pair ``(num, den)`` with
a monic ``den``. The loop is assembled from its blocks by polynomial algebra (no typed-in
coefficients):

- controller PI (2.36), backward-Euler integrator ``T_s z/(z-1)``, gains from
  :meth:`PITuning.symmetric_optimum` with the assumed inductance L̂:
  ``C(z) = V_R (1 + (T_s/T_n) z/(z-1))``;
- computational delay ``z⁻¹`` (``u[k+1]`` is computed from ``i[k]``, Fig. 2.4);
- plant ``P(z) = b/(z - a)`` (one-step plant delay): Euler (2.32) ``a = 1 - T_s R/L``,
  ``b = T_s/L``, or exact zero-order hold ``a = e^{-R T_s/L}``, ``b = (1 - a)/R``;
- 2DoF: feedforward ``F(z) = (1 - â z⁻¹)/b̂`` (Euler model with L̂, R̂) on ``i*``, PI on
  ``z⁻² i* - i``;
- optionally a first-order measurement filter ``T_f`` (not in the seed's analysis): the exact
  plant then becomes the ZOH discretization of ``1/((L s + R)(T_f s + 1))``.

PI loop: ``I/I* = G C/(1 + G C)`` with ``G = z⁻¹ P``; 2DoF: ``I/I* = G (F + z⁻² C)/(1 + G C)``, so
the 2DoF loop has the same closed-loop poles as the PI loop plus poles at ``z = 0`` (the reference
delay).

With ``R = 0`` the PI loop gives ``I/I* = r(9z - 8)/(32z³ - 64z² + (32 + 9r)z - 8r)``, ``r = L̂/L``:
the denominator of the seed's (2.37). The seed prints ``z(9rz - 8r)`` as numerator (one step less
delay than Fig. 2.4) and ``T_s R/L̂`` where the derivation gives ``T_s R/L``; see
:func:`characteristic_polynomial_2_37`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete, lfilter

from drive_ros.core.control.pi import PITuning

__all__ = ["pi_closed_loop", "step_response", "closed_loop_poles", "stability_limit",
           "characteristic_polynomial_2_37", "stability_limit_2_37", "PLANTS"]

PLANTS = ("euler", "exact")


@dataclass(frozen=True)
class _Rational:
    """Rational function ``num(z)/den(z)`` (descending coefficients)."""

    num: np.ndarray
    den: np.ndarray

    @classmethod
    def of(cls, num, den=(1.0,)) -> "_Rational":
        return cls(np.atleast_1d(np.asarray(num, dtype=float)),
                   np.atleast_1d(np.asarray(den, dtype=float)))

    def __add__(self, other: "_Rational") -> "_Rational":
        return _Rational(np.polyadd(np.polymul(self.num, other.den),
                                    np.polymul(other.num, self.den)),
                         np.polymul(self.den, other.den))

    def __mul__(self, other: "_Rational") -> "_Rational":
        return _Rational(np.polymul(self.num, other.num), np.polymul(self.den, other.den))

    def over_one_plus(self, loop: "_Rational") -> "_Rational":
        """``self / (1 + loop)``."""
        return _Rational(np.polymul(self.num, loop.den),
                         np.polymul(self.den, np.polyadd(loop.den, loop.num)))


def _plant_coefficients(T_s: float, R: float, L: float, plant: str) -> tuple[float, float]:
    """``(a, b)`` of ``i[k+1] = a i[k] + b u[k]``: Euler (2.32) or exact ZOH of
    ``L di/dt = u - R i``."""
    if plant == "euler":
        return 1.0 - T_s * R / L, T_s / L
    if plant == "exact":
        if R == 0.0:
            return 1.0, T_s / L
        a = float(np.exp(-R * T_s / L))
        return a, (1.0 - a) / R
    raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")


def _plant(T_s: float, R: float, L: float, plant: str, T_f: float = 0.0) -> _Rational:
    """``P(z)`` from the held voltage to the sampled current: ``b/(z - a)``
    (:func:`_plant_coefficients`), or with a first-order measurement filter ``T_f`` (s) the exact
    zero-order-hold discretization of ``1/((L s + R)(T_f s + 1))`` (``plant="exact"`` only)."""
    if T_f == 0.0:
        a, b = _plant_coefficients(T_s, R, L, plant)
        return _Rational.of(b, [1.0, -a])
    if not (T_f > 0.0 and np.isfinite(T_f)) or plant != "exact":
        raise ValueError(f"T_f: a filter needs T_f > 0 and plant 'exact', got {T_f!r}, {plant!r}")
    num, den, _ = cont2discrete(([1.0], np.polymul([L, R], [T_f, 1.0])), T_s, method="zoh")
    return _Rational.of(np.trim_zeros(np.ravel(num), "f"), den)


def _normalize(tf: _Rational, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Minimal form: cancel common factors, make ``den`` monic.

    Factors ``z`` (exact zero trailing coefficients) are cancelled exactly; other common roots (the
    2DoF algebra repeats the plant and integrator denominators) when they agree within ``tol``.
    """
    num, den = np.trim_zeros(tf.num, "f"), np.trim_zeros(tf.den, "f")
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
    zeros, poles = list(np.roots(num)), list(np.roots(den))
    common = 0
    for z in list(zeros):
        dist = [abs(z - p) for p in poles]
        if dist and min(dist) < tol * max(1.0, abs(z)):
            poles.pop(int(np.argmin(dist)))
            zeros.remove(z)
            common += 1
    if common:  # real polynomials: roots cancel in conjugate pairs, so the rebuilt ones are real
        num = num[0] * np.poly(zeros).real if zeros else num[:1]
        den = den[0] * np.poly(poles).real if poles else den[:1]
    return num / den[0], den / den[0]


def pi_closed_loop(T_s: float, R: float, L: float, L_hat: float, R_hat: float | None = None,
                   two_dof: bool = False, plant: str = "euler",
                   T_f: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``I(z)/I*(z)`` of the symmetric-optimum PI loop (or 2DoF loop) with the two-step delay.

    Parameters
    ----------
    T_s : float
        Sampling period (s).
    R, L : float
        Plant resistance (Ω) and inductance (H).
    L_hat : float
        Inductance assumed by the controller (H): PI gains and 2DoF feedforward.
    R_hat : float, optional
        Resistance assumed by the 2DoF feedforward (Ω); default ``R``. Unused by the plain PI.
    two_dof : bool
        2DoF structure of :class:`~drive_ros.core.control.pi.PICurrentController`.
    plant : {"euler", "exact"}
        Plant discretization: Euler (2.32) or exact zero-order hold.
    T_f : float
        Time constant (s) of a first-order filter in the current measurement (an analog
        anti-aliasing filter; the seed's analysis has none, 0). With ``T_f > 0`` (exact plant
        only) the loop's output, and so this transfer function, is the *measured* current.

    Returns
    -------
    num, den : ndarray
        Descending powers of ``z``, ``den`` monic.
    """
    R_hat = R if R_hat is None else R_hat
    tuning = PITuning.symmetric_optimum(L_hat, L_hat, T_s)
    V_R, T_n = tuning.V_R[0], tuning.T_n
    one = _Rational.of(1.0)
    delay = _Rational.of(1.0, [1.0, 0.0])                        # z⁻¹
    integrator = _Rational.of([T_s, 0.0], [1.0, -1.0])           # backward Euler, T_s z/(z-1)
    C = _Rational.of(V_R) * (one + _Rational.of(1.0 / T_n) * integrator)
    G = delay * _plant(T_s, R, L, plant, T_f)
    if not two_dof:
        return _normalize((G * C).over_one_plus(G * C))
    a_hat, b_hat = _plant_coefficients(T_s, R_hat, L_hat, "euler")
    F = _Rational.of([1.0, -a_hat], [b_hat, 0.0])                # (1 - â z⁻¹)/b̂
    return _normalize((G * (F + delay * delay * C)).over_one_plus(G * C))


def step_response(num, den, n: int) -> np.ndarray:
    """Samples ``y[0..n-1]`` of the response of ``num/den`` to a unit step applied at ``k = 0``."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if num.size > den.size:
        raise ValueError("transfer function must be proper")
    b = np.concatenate([np.zeros(den.size - num.size), num])    # same length: coefficients of z^-j
    return lfilter(b, den, np.ones(n))


def closed_loop_poles(T_s: float, R: float, L: float, L_hat: float, R_hat: float | None = None,
                      two_dof: bool = False, plant: str = "euler", T_f: float = 0.0) -> np.ndarray:
    """Poles of :func:`pi_closed_loop` (same arguments)."""
    return np.roots(pi_closed_loop(T_s, R, L, L_hat, R_hat, two_dof, plant, T_f)[1])


def stability_limit(T_s: float, R: float, L: float, lo: float = 0.1, hi: float = 10.0,
                    plant: str = "euler", tol: float = 1e-9, T_f: float = 0.0) -> float:
    """Ratio ``L̂/L`` where the largest closed-loop pole magnitude crosses 1 (bisection on
    ``[lo, hi]``).

    Valid for the PI and the 2DoF loop alike (same poles apart from ``z = 0``). Raises
    ``ValueError`` if ``lo`` is not stable or ``hi`` not unstable.
    """
    return _bisect_limit(
        lambda r: float(np.max(np.abs(closed_loop_poles(T_s, R, L, r * L, plant=plant,
                                                         T_f=T_f)))),
        lo, hi, tol)


def _bisect_limit(radius, lo: float, hi: float, tol: float) -> float:
    """The ratio in ``[lo, hi]`` where ``radius(ratio)`` (largest pole magnitude) crosses 1."""
    if not (radius(lo) < 1.0 <= radius(hi)):
        raise ValueError("the stability limit is not bracketed by [lo, hi]")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def characteristic_polynomial_2_37(L_hat_over_L: float, T_s: float = 62.5e-6, R: float = 0.0,
                                   L_hat: float = 7.2e-3) -> np.ndarray:
    """Denominator ``[a_3, a_2, a_1, a_0]`` of (2.37) exactly as printed in the seed (not
    normalized).

    ``a_3 = 32``, ``a_2 = -64 + 32 T_s R/L̂``, ``a_1 = -32 T_s R/L̂ + 9 L̂/L + 32``,
    ``a_0 = -8 L̂/L``. Defaults: T_s of the seed, resistance aside (``R = 0``), L̂ = L_q of
    Table B.1 (only enters with R).
    """
    r, g = L_hat_over_L, T_s * R / L_hat
    return np.array([32.0, -64.0 + 32.0 * g, -32.0 * g + 9.0 * r + 32.0, -8.0 * r])


def stability_limit_2_37(T_s: float, R: float, L: float, lo: float = 0.1, hi: float = 10.0,
                         tol: float = 1e-9) -> float:
    """``L̂/L`` where the largest root of the printed (2.37) denominator
    (:func:`characteristic_polynomial_2_37`, with ``L̂ = (L̂/L)·L``) crosses 1: what the seed's own
    equation gives for its stability limit (exactly 7/2 for ``R = 0``; the seed states Δ = 1.7)."""
    return _bisect_limit(
        lambda r: float(np.max(np.abs(np.roots(characteristic_polynomial_2_37(r, T_s, R, r * L))))),
        lo, hi, tol)
