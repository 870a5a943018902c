"""PMSM with a saturating q axis (seed 2.6, Appendix E): flux state, RK4, and the Merkes MT4 0530.

Conventions: peak-valued (amplitude-invariant) space vectors, ``[d, q]`` in rotor coordinates,
SI units (A, V, H, Ω, Vs, s, rad/s). The controller of Appendix E is
:class:`drive_ros.core.control.fcs.FCSController`.

Machine :data:`MT4_0530` (seed values: 3000 rpm, n_p = 3, 5.3 A peak, L_d = 10 mH, L_q = 14 mH,
R = 2.2 Ω). Not in the seed, chosen here:

- ``psi_pm = 1/4.5 = 0.2222 Vs``: Merkes names its servo motors by stall torque (the MT5 1050 of
  Table B.1 is the 10.5 N·m motor; the Merkes MT1–MT8 manual lists MT4-0530 with M0 = 5.3 N·m),
  so the torque constant is 5.3 N·m / 5.3 A = 1 N·m/A = 1.5 n_p psi_pm. Back-EMF at 3000 rpm:
  209 V peak phase (256 V line-to-line rms, 85 V/krpm), inside the 323 V linear range of 560 V;
- ``tau_rated = 5.3 N·m``, ``u_rated = 560 V`` (as Table B.1), ``k_fe = 0`` (unknown, unused).

Saturation (seed 2.6: inductances identified at zero current, so the controller overestimates the
saturated one). :data:`MT4_Q_SATURATION`, q axis only, explicit current of the flux::

    i_q = psi_q / L_q0 · (1 + (|psi_q| / psi_knee)^S),     psi_knee = 0.35 Vs, S = 4,

``L_q0 = 14 mH`` (the controller's value), d axis linear, no cross-saturation. Inductances
(incremental ``dpsi_q/di_q`` / secant ``psi_q/i_q``, mH): 5.3 A: 13.9 / 14.0, 10 A: 12.5 / 13.7,
16 A: 9.0 / 12.6, 24 A: 5.6 / 10.8. So at 10 A the model is nearly right (ratio 1.1) and at 24 A the
controller's dynamic gain is 2.5 times too high (the deadbeat analogue is unstable above 2 for
q = 1, above 1 + 1/q in general).

Integration: classical RK4 (:func:`drive_ros.core.integrate.rk4`), see :class:`SaturatedPMSMPlant`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .integrate import rk4
from .mechanics import finite_pair, held_voltage, rk4_substeps, start_plant, step_pieces
from .params import PMSMParams
from .transforms import dq_to_abc

RPM = 2.0 * math.pi / 60.0

MT4_0530 = PMSMParams(R_s=2.2, L_d=10e-3, L_q=14e-3, psi_pm=1.0 / 4.5, n_p=3, k_fe=0.0,
                      i_rated=5.3, tau_rated=5.3, omega_rated=3000.0 * RPM, u_rated=560.0)
"""Merkes MT4 0530 (seed Appendix E; ``psi_pm``, ``tau_rated``, ``u_rated``, ``k_fe`` chosen, see
the module docstring)."""



@dataclass(frozen=True)
class QAxisSaturation:
    """q-axis flux curve ``i_q = psi_q / L_q0 · (1 + (|psi_q| / psi_knee)^order)``.

    ``L_q0`` (H) is the unsaturated inductance (``PMSMParams.L_q``). Incremental inductance
    ``dpsi_q/di_q = L_q0 / (1 + (order + 1) x)``, secant ``L_q0 / (1 + x)``,
    ``x = (|psi_q| / psi_knee)^order``.

    Parameters
    ----------
    psi_knee : float
        Flux (Vs) at which the secant inductance is halved, > 0.
    order : float
        Exponent, > 0 (larger: sharper knee).
    """

    psi_knee: float
    order: float

    def __post_init__(self):
        for name in ("psi_knee", "order"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")

    def current(self, psi_q: float, L_q0: float) -> float:
        """``i_q`` (A) of the flux ``psi_q`` (Vs)."""
        return psi_q / L_q0 * (1.0 + (abs(psi_q) / self.psi_knee) ** self.order)

    def flux(self, i_q: float, L_q0: float) -> float:
        """``psi_q`` (Vs) with ``current(psi_q) = i_q`` (Newton from ``L_q0 i_q``; monotone, since
        the curve is convex on each side of 0)."""
        sign, i = (1.0, i_q) if i_q >= 0 else (-1.0, -i_q)
        psi = L_q0 * i
        for _ in range(100):
            x = (psi / self.psi_knee) ** self.order
            step = (psi * (1.0 + x) - L_q0 * i) / (1.0 + (self.order + 1.0) * x)
            psi -= step
            if abs(step) <= 1e-16 * psi:
                break
        return sign * psi

    def incremental_inductance(self, i_q: float, L_q0: float) -> float:
        """Tangential inductance ``dpsi_q/di_q`` (H) at ``i_q`` (A), (2.33)."""
        x = (abs(self.flux(i_q, L_q0)) / self.psi_knee) ** self.order
        return L_q0 / (1.0 + (self.order + 1.0) * x)

    def secant_inductance(self, i_q: float, L_q0: float) -> float:
        """Secant inductance ``psi_q/i_q`` (H) at ``i_q`` (A), (2.34)."""
        x = (abs(self.flux(i_q, L_q0)) / self.psi_knee) ** self.order
        return L_q0 / (1.0 + x)


MT4_Q_SATURATION = QAxisSaturation(psi_knee=0.35, order=4.0)
"""Assumed q-axis saturation of the MT4 0530 (module docstring)."""

_RK4_H = 0.005  # max ω_el h and R_s (di/dpsi) h of a substep
_RK4_DPSI = 4e-3  # max flux change (Vs) per substep
_MARGIN = 1.25
_RK4 = rk4(4)  # (psi_d, psi_q, theta_m, omega_m)


def period_substeps(params: PMSMParams, saturation: QAxisSaturation, T_s: float, w_el: float,
                    u_max: float) -> dict[str, float]:
    """RK4 sub-steps the step rule of :class:`SaturatedPMSMPlant` needs over one period ``T_s``
    (s) at the electrical speed ``w_el`` (rad/s) and a voltage of ``u_max`` (V), per term:
    ``"electrical"`` (R_s max(di/dpsi) at the q flux of rated current), ``"rotation"``
    (omega_el) and ``"flux"`` (|dpsi/dt| = u_max at zero current)."""
    k = _MARGIN * T_s
    psi_q = abs(saturation.flux(params.i_rated, params.L_q))
    return {"electrical": k * params.R_s * _g_max(params, saturation, psi_q) / _RK4_H,
            "rotation": k * w_el / _RK4_H,
            "flux": k * u_max / _RK4_DPSI}


def _g_max(params: PMSMParams, saturation: QAxisSaturation, psi_q: float) -> float:
    """Largest incremental inverse inductance di/dpsi (1/H) at the q flux ``|psi_q|`` (Vs)."""
    x = (psi_q * (1.0 / saturation.psi_knee)) ** saturation.order  # as in the step
    return max(1.0 / params.L_d, (1.0 + (saturation.order + 1.0) * x) / params.L_q)


class SaturatedPMSMPlant:
    """PMSM with a saturating q axis, flux state, αβ voltage held per :meth:`step`.

    ``d psi_dq/dt = u_dq - R_s i_dq - ω_el J psi_dq`` ((2.6) in rotor coordinates), with
    ``i_d = (psi_d - psi_pm) / L_d`` and ``i_q`` from :class:`QAxisSaturation`; torque
    ``1.5 n_p (psi_d i_q - psi_q i_d)``; mechanics (2.11). Classical RK4 split at the mechanical
    profile's breakpoints, ``n`` equal substeps with ``ω_el h ≤ 0.005``,
    ``R_s max(di/dpsi) h ≤ 0.005`` and ``|dpsi/dt| h ≤ 4 mVs`` (bounds at the segment start, margin
    1.25), like :class:`~drive_ros.core.synrm.SynRMPlant`.

    Parameters
    ----------
    params : PMSMParams
        Machine (``L_q`` is the unsaturated ``L_q0``); flux harmonics are not supported.
    T_s : float
        Sampling period (s), a whole number of ns.
    mechanics : ImposedSpeed or InertiaLoad
        Load drive.
    saturation : QAxisSaturation
        q-axis flux curve.
    i_dq0 : array_like, shape (2,)
        Initial current (A).
    theta_m0, omega_m0 : float
        Initial mechanical angle (rad) and speed (rad/s; None: imposed speed at 0, or 0).

    Attributes
    ----------
    t_ns : int
        Time of the state (ns).
    psi_dq : numpy.ndarray, shape (2,)
        Stator flux linkage, rotor frame (Vs).
    theta_m, omega_m : float
        Mechanical angle (rad, unwrapped) and speed (rad/s).
    """

    def __init__(self, params: PMSMParams, T_s: float, mechanics,
                 saturation: QAxisSaturation = MT4_Q_SATURATION, i_dq0=(0.0, 0.0),
                 theta_m0: float = 0.0, omega_m0: float | None = None):
        start_plant(self, params, PMSMParams, T_s, mechanics, theta_m0, omega_m0)
        if params.harmonics:
            raise ValueError("params: flux harmonics are not supported by this plant")
        if not isinstance(saturation, QAxisSaturation):
            raise ValueError("saturation: must be a QAxisSaturation")
        self.saturation = saturation
        i_d, i_q = finite_pair(i_dq0, "i_dq0", "A")
        self.psi_dq = np.array([params.L_d * i_d + params.psi_pm,
                                saturation.flux(i_q, params.L_q)])

    @property
    def theta_el(self) -> float:
        """Electrical angle ``n_p theta_m`` (rad), unwrapped."""
        return self.params.n_p * self.theta_m

    def _current(self, psi_d: float, psi_q: float) -> tuple[float, float]:
        p = self.params
        return (psi_d - p.psi_pm) / p.L_d, self.saturation.current(psi_q, p.L_q)

    @property
    def i_dq(self) -> np.ndarray:
        """Stator current, rotor frame (A)."""
        return np.array(self._current(*self.psi_dq.tolist()))

    def step(self, u_ab) -> None:
        """Advance one period ``[t_k, t_k + T_s)`` with the αβ voltage ``u_ab`` (V) held."""
        u = held_voltage(u_ab, "u_ab")
        step_pieces(self, lambda ta, tb: self._rk4_segment(u, ta, tb))

    def analog(self) -> dict:
        """Analog signals at ``t_ns``: ``i_abc`` (3,) A, ``i_dq`` (2,) A, ``theta_m`` rad,
        ``omega_m`` rad/s, ``torque`` N·m, ``psi_dq`` (2,) Vs."""
        n_p = self.params.n_p
        th = n_p * self.theta_m
        p_d, p_q = self.psi_dq.tolist()
        i_d, i_q = self._current(p_d, p_q)
        return {
            "i_abc": dq_to_abc(i_d, i_q, th),
            "i_dq": np.array([i_d, i_q]),
            "theta_m": self.theta_m,
            "omega_m": self.omega_m,
            "torque": 1.5 * n_p * (p_d * i_q - p_q * i_d),
            "psi_dq": np.array([p_d, p_q]),
        }

    def _rk4_segment(self, u: tuple[float, float], ta: int, tb: int) -> None:
        p, sat = self.params, self.saturation
        n_p, R, L_d, L_q0, psi_pm = p.n_p, p.R_s, p.L_d, p.L_q, p.psi_pm
        k_sat, order = 1.0 / sat.psi_knee, sat.order
        mech = self.mechanics
        imposed = mech.imposed
        u0, u1 = u
        v_a, slope = mech.affine(ta, tb)  # imposed: speed; inertia: load torque
        if not imposed:
            J, fr = mech.J, mech.friction
        cos, sin = math.cos, math.sin

        def f(tau, p_d, p_q, th_m, om_m):
            th = n_p * th_m
            w = n_p * om_m
            c, s = cos(th), sin(th)
            i_d = (p_d - psi_pm) / L_d
            i_q = p_q / L_q0 * (1.0 + (abs(p_q) * k_sat) ** order)
            if imposed:
                dom = slope
            else:
                tq = 1.5 * n_p * (p_d * i_q - p_q * i_d)
                dom = (tq - (v_a + slope * tau) - fr * om_m) / J
            return (c * u0 + s * u1 - R * i_d + w * p_q, -s * u0 + c * u1 - R * i_q - w * p_d,
                    om_m, dom)

        T = (tb - ta) * 1e-9
        p_d, p_q = self.psi_dq.tolist()
        th_m, om_m = self.theta_m, (v_a if imposed else self.omega_m)
        k1 = f(0.0, p_d, p_q, th_m, om_m)
        w_el = n_p * (abs(om_m) + abs(k1[3]) * T)
        g_max = _g_max(p, sat, abs(p_q))
        dpsi = math.hypot(k1[0], k1[1])
        n = rk4_substeps(_MARGIN * T * max(w_el / _RK4_H, R * g_max / _RK4_H, dpsi / _RK4_DPSI))
        p_d, p_q, th_m, om_m = _RK4(f, T / n, n, 0.0, k1, p_d, p_q, th_m, om_m)
        self.psi_dq = np.array([p_d, p_q])
        self.theta_m = th_m
        self.omega_m = om_m

