"""Controllable PMSM losses (seed 5.1.1, (5.1)–(5.4)) and the steady-state optimum of the MPC cost
(Appendix F.1, (F.1)–(F.8)).

Peak-valued dq quantities (factor 3/2, seed 2.1), SI units: currents A, speed ω_M mechanical rad/s,
flux Vs, powers W. The controller's model neglects the reluctance torque (5.9), so the torque is
``τ = 1.5 n_p ψ_PM i_q`` throughout this module.

Loss model::

    P_Cu   = 3/2 R_s (i_d² + i_q²)                                         (5.1)
    P_Hyst = 3/2 k_Fe n_p |ω_M| ((L_d i_d + ψ_PM)² + (L_q i_q)²)          (5.2)
    P_Eddy = 3/2 k_e (n_p ω_M)² ((L_d i_d + ψ_PM)² + (L_q i_q)²)          (5.3)
    P_Loss = P_Cu + P_Hyst (+ P_Eddy if eddy)                              (5.4)

``k_Fe`` = :attr:`PMSMParams.k_fe` = 1.27 A/Vs (Table B.1, the seed's ``k_h``;
W = A/Vs · 1/s · V²s²);
``k_e`` in A/V (= W/V², W = A/V · 1/s² · V²s²) has no identified value in the seed ("negligible",
5.1.1, [USU03]), so the eddy term is off by default and ``k_e`` defaults to 0. The seed writes
``ω_M``; the loss of a rotating field does not change sign with the direction of rotation, so
``|ω_M|`` is used (for ω_M ≥ 0 this is the seed's formula).

All flux-dependent terms share the factor ``K(ω) = k_Fe n_p |ω_M| + k_e (n_p ω_M)²``
(A/(V·s²), so that ``P_Fe = 3/2 K(ω) |Ψ_dq|²`` is in W with Ψ in Vs), called the iron-loss factor
below (:func:`iron_conductance`).

Steady-state optimum (F.6) and torque offset (F.8)
--------------------------------------------------
With constant currents the cost (F.1) is ``J = 2 T P_Ctrl + T w_L P_Loss`` (F.2) (the end weight
is on the control error, ``T P_Ctrl(T)``, paper (5)), ``P_Ctrl = (1.5 n_p ψ_PM i_q - τ*)²``.
Setting
``∂J/∂i_d = 0`` and ``∂J/∂i_q = 0`` (decoupled, reluctance neglected)::

    i_d^opt = -L_d ψ_PM / (L_d² + R_s / K(ω))                     (F.6; K = n_p ω_M k_Fe)
            = -K L_d ψ_PM / (R_s + K L_d²)                         (same, finite at ω = 0: 0)
    i_q^opt = 2 τ* n_p ψ_PM / (3 n_p² ψ_PM² + w_L (K L_q² + R_s))  (F.7)
    τ^opt   = τ* / (1 + w_L (K L_q² + R_s) / (3 n_p² ψ_PM²))        (F.8)

(F.7) as extracted prints ``w_L n_p ω_M k_F`` without ``L_q²`` and (F.8)'s exact form prints
``n_p ω_M Ψ_PM L_q²`` where its own approximation (and the derivation) has ``n_p ω_M k_F L_q²``;
the formulas above are the derivation's (checked against a numerical minimization in the tests).
(F.6) does not depend on τ* or w_L: ``P_Ctrl`` does not contain ``i_d``. (5.12) is (F.6) at rated
speed. ``w_L`` has units (N·m)²/W so that ``P_Ctrl + w_L P_Loss`` is in (N·m)².

Numbers (Table B.1, 10.5 N·m → i_q = 6.986 A, 3000 rpm, i_d = 0): P_Hyst = 205.1 W (seed 200 W),
P_Cu = 67.3 W (seed 47 W dissertation, 43 W paper — not consistent with R_s = 0.92 Ω).
"""
from __future__ import annotations

import math
from typing import NamedTuple

__all__ = ["LossComponents", "iron_conductance", "loss_components", "loss_power",
           "optimal_id_steady_state", "i_d_min", "steady_state_optimum", "torque_offset",
           "loss_reduction", "W_L_DEFAULT"]

W_L_DEFAULT = 0.05
"""Loss weight w_L of (5.10) ((N·m)²/W), the seed's heuristic value."""


class LossComponents(NamedTuple):
    """Loss components (W)."""

    copper: float
    hysteresis: float
    eddy: float

    @property
    def total(self) -> float:
        return self.copper + self.hysteresis + self.eddy


def _k_e(eddy: bool, k_e: float) -> float:
    if not eddy:
        return 0.0
    k_e = float(k_e)
    if not (math.isfinite(k_e) and k_e >= 0):
        raise ValueError(f"k_e: must be a finite number >= 0 (A/V), got {k_e!r}")
    return k_e


def iron_conductance(params, omega_m: float, eddy: bool = False, k_e: float = 0.0) -> float:
    """Iron-loss factor ``K(ω) = k_Fe n_p |ω_M| + k_e (n_p ω_M)²`` (A/(V·s²)):
    ``P_Hyst + P_Eddy = 3/2 K |Ψ_dq|²`` (W, Ψ in Vs)."""
    w = params.n_p * abs(float(omega_m))
    return params.k_fe * w + _k_e(eddy, k_e) * w * w


def loss_components(params, i_d: float, i_q: float, omega_m: float, eddy: bool = False,
                    k_e: float = 0.0) -> LossComponents:
    """Copper (5.1), hysteresis (5.2) and eddy-current (5.3) losses (W) at currents ``i_d``, ``i_q``
    (A, peak) and mechanical speed ``omega_m`` (rad/s); ``eddy=False`` gives ``eddy = 0``."""
    i_d, i_q = float(i_d), float(i_q)
    w = params.n_p * abs(float(omega_m))
    psi2 = (params.L_d * i_d + params.psi_pm) ** 2 + (params.L_q * i_q) ** 2
    cu = 1.5 * params.R_s * (i_d * i_d + i_q * i_q)
    hy = 1.5 * params.k_fe * w * psi2
    ed = 1.5 * _k_e(eddy, k_e) * w * w * psi2
    return LossComponents(cu, hy, ed)


def loss_power(params, i_d: float, i_q: float, omega_m: float, eddy: bool = False,
               k_e: float = 0.0) -> float:
    """Controllable losses ``P_Loss`` (5.4) (W); with ``eddy=True`` plus (5.3) with ``k_e``
    (A/V)."""
    return loss_components(params, i_d, i_q, omega_m, eddy, k_e).total


def optimal_id_steady_state(params, omega_m: float, tau: float | None = None, eddy: bool = False,
                            k_e: float = 0.0) -> float:
    """Loss-optimal steady-state d current (F.6) (A) at mechanical speed ``omega_m`` (rad/s).

    ``tau`` (N·m) is accepted for the call signature of the steady-state analysis but does not
    enter:
    with the reluctance torque neglected the optimum is independent of the torque (and of w_L).
    0 at standstill.
    """
    if tau is not None and not math.isfinite(float(tau)):
        raise ValueError(f"tau: must be finite, got {tau!r}")
    K = iron_conductance(params, omega_m, eddy, k_e)
    return -K * params.L_d * params.psi_pm / (params.R_s + K * params.L_d ** 2)


def i_d_min(params, factor: float = 2.0, omega_m: float | None = None) -> float:
    """Lower d-current bound (A): ``factor`` × (5.12), the (F.6) optimum at rated speed
    (``omega_m`` = :attr:`PMSMParams.omega_rated` by default); the seed doubles it (factor 2)."""
    w = params.omega_rated if omega_m is None else omega_m
    return factor * optimal_id_steady_state(params, w)


def steady_state_optimum(params, omega_m: float, tau_ref: float, w_L: float = W_L_DEFAULT,
                         eddy: bool = False, k_e: float = 0.0) -> tuple[float, float, float]:
    """Stationary optimum of the cost (F.2): ``(i_d, i_q, τ)`` of (F.6), (F.7), (F.8)
    (A, A, N·m)."""
    K = iron_conductance(params, omega_m, eddy, k_e)
    i_d = optimal_id_steady_state(params, omega_m, eddy=eddy, k_e=k_e)
    npsi = params.n_p * params.psi_pm
    i_q = 2.0 * tau_ref * npsi / (3.0 * npsi ** 2 + w_L * (K * params.L_q ** 2 + params.R_s))
    return i_d, i_q, 1.5 * npsi * i_q


def torque_offset(params, omega_m: float, tau_ref: float, w_L: float = W_L_DEFAULT,
                  eddy: bool = False, k_e: float = 0.0, approx: bool = False) -> float:
    """Steady-state torque offset ``τ^opt - τ*`` (N·m) of the cost (F.1) by (F.8) (≤ 0 for τ* > 0):
    the q current is traded against its own copper and iron losses.

    ``approx=True``: the first-order form of (F.8), ``-τ* w_L (K L_q² + R_s) / (3 n_p² ψ_PM²)``.
    At rated speed and torque: -0.17 N·m (-1.6 %).
    """
    K = iron_conductance(params, omega_m, eddy, k_e)
    x = w_L * (K * params.L_q ** 2 + params.R_s) / (3.0 * (params.n_p * params.psi_pm) ** 2)
    if approx:
        return -tau_ref * x
    return tau_ref / (1.0 + x) - tau_ref


def loss_reduction(params, omega_m: float, tau: float, eddy: bool = False,
                   k_e: float = 0.0) -> float:
    """Relative loss reduction ``1 - P_Loss(i_d^opt) / P_Loss(0)`` (–) at torque ``tau`` (N·m,
    i_q = τ / (1.5 n_p ψ_PM)) and speed ``omega_m`` (rad/s); 0 if there are no losses."""
    i_q = params.i_q_for_torque(tau)
    p0 = loss_power(params, 0.0, i_q, omega_m, eddy, k_e)
    p1 = loss_power(params, optimal_id_steady_state(params, omega_m, eddy=eddy, k_e=k_e), i_q,
                    omega_m, eddy, k_e)
    return 0.0 if p0 == 0 else 1.0 - p1 / p0
