"""Finite-control-set predictive torque control (PTC) with mixed feedback, seed Appendix E.

Conventions: peak-valued (amplitude-invariant) space vectors, ``[d, q]`` in rotor coordinates,
``[α, β]`` in the stationary frame, SI units (A, V, H, Ω, Vs, s, rad/s).

Seed experiment (Appendix E): Merkes MT4 0530 PMSM, speed PI cascade, run-up 0 → 3000 rpm with the
current reference limited to 10 A (Fig. E.1) and 24 A (Fig. E.2); one-step PTC at 32.5 kHz with
cost ``J = (i_q[k+1] - i_q*[k])² + i_d²[k+1]``; the prediction's initial condition ``i[k|k-1]`` is
replaced by ``i_FB[k] = q i[k|k-1] + (1 - q) i*[k-1]`` with a reference governor; q = 1, 0.5, 0.2.
At 24 A the saturated L_q is overestimated by the controller and the i_q spectrum shows a ripple
peak at 6–7 kHz that disappears at q = 0.2; the step response is unchanged.

Machine :data:`MT4_0530` (seed values: 3000 rpm, n_p = 3, 5.3 A peak, L_d = 10 mH, L_q = 14 mH,
R = 2.2 Ω). Not in the seed, chosen here:

- ``psi_pm = 1/4.5 = 0.2222 Vs``: Merkes names its servo motors by stall torque (the MT5 1050 of
  Table B.1 is the 10.5 N·m motor; the Merkes MT1–MT8 manual lists MT4-0530 with M0 = 5.3 N·m),
  so the torque constant is 5.3 N·m / 5.3 A = 1 N·m/A = 1.5 n_p psi_pm. Back-EMF at 3000 rpm:
  209 V peak phase (256 V line-to-line rms, 85 V/krpm), inside the 323 V linear range of 560 V;
- ``tau_rated = 5.3 N·m``, ``u_rated = 560 V`` (as Table B.1), ``k_fe = 0`` (unknown, unused);
- DC link ``u_dc = 560 V`` (:data:`U_DC`; the 325 V SVM limit of Appendix B is ``u_dc/√3``).

Saturation (seed 2.6: inductances identified at zero current, so the controller overestimates the
saturated one). :data:`MT4_Q_SATURATION`, q axis only, explicit current of the flux::

    i_q = psi_q / L_q0 · (1 + (|psi_q| / psi_knee)^S),     psi_knee = 0.35 Vs, S = 4,

``L_q0 = 14 mH`` (the controller's value), d axis linear, no cross-saturation. Inductances
(incremental ``dpsi_q/di_q`` / secant ``psi_q/i_q``, mH): 5.3 A: 13.9 / 14.0, 10 A: 12.5 / 13.7,
16 A: 9.0 / 12.6, 24 A: 5.6 / 10.8. So at 10 A the model is nearly right (ratio 1.1) and at 24 A the
controller's dynamic gain is 2.5 times too high (the deadbeat analogue is unstable above 2 for
q = 1, above 1 + 1/q in general).

Results of :func:`simulate_runup` (defaults; i_q spectrum over the samples at the current limit,
from 3 ms after the step; "HF peak": largest bin 2–16 kHz; test/test_fcs.py prints them):

=====  ====  =======================  ========  ==========  ================
i_max  q     HF peak                  f_sw      rise 90 %   i_q max, mean
=====  ====  =======================  ========  ==========  ================
10 A   1     0.043 A at 10.4 kHz      4.61 kHz  0.431 ms    10.6 A, 10.01 A
10 A   0.5   0.046 A at 8.6 kHz       4.37 kHz  0.431 ms    10.2 A, 9.84 A
10 A   0.2   0.039 A at 15.5 kHz      3.92 kHz  0.431 ms    9.8 A, 9.18 A
24 A   1     0.381 A at 6.8 kHz       5.16 kHz  0.862 ms    26.1 A, 23.71 A
24 A   0.5   0.300 A at 6.3 kHz       4.13 kHz  0.862 ms    27.0 A, 24.02 A
24 A   0.2   0.220 A at 6.6 kHz       3.57 kHz  0.862 ms    28.7 A, 23.99 A
=====  ====  =======================  ========  ==========  ================

As in the seed: at 24 A a ripple peak at 6–7 kHz that the linear plant does not show, little change
at q = 0.5, smaller at q = 0.2, the same rise time for all q; at 10 A small, alike HF spectra.
Unlike the seed: at q = 0.2 the 24 A peak shrinks by about 40 % (0.53–0.71 of q = 1 for
J = 1e-3…4e-3 kg·m²) but does not disappear, and the step overshoots more (28.7 A). With q < 1 the
quantized choice sees only ``q`` times the current error, so an active vector (a jump of ≈ 0.7 A in
i_q and up to 1.2 A in i_d) wins only for errors ≈ 1/q times larger: at q = 0.2 this dead band
gives a slow sawtooth (< 2 kHz) and, at 10 A, a mean i_q deficit of 0.8 A during the run-up (99 %
speed after 68 instead of 62 ms); the seed reports "not much difference" at 10 A and a "slight
drift" at 24 A.

Timing (Fig. 2.4, as :mod:`drive_ros.core.control.deadbeat`): the call at ``t_k`` gets ``i[k]`` and
chooses the vector for ``[t_{k+1}, t_{k+2})``; the vector chosen at the previous call acts over
``[t_k, t_{k+1})``. The seed's ``i[k|k-1]``, ``i[k+1]``, ``i*[k-1]`` are here ``i[k+1|k]``,
``i[k+2]`` and the governed reference of the previous call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .control.speed import SpeedPI
from .mechanics import (InertiaLoad, finite_pair, held_voltage, initial_speed, plant_period_ns,
                        rk4_substeps)
from .params import PMSMParams
from .pmsm import PMSMPlant
from .profiles import Profile
from .zoh import rotating_input

__all__ = ["TwoLevelInverter", "FCSController", "QAxisSaturation", "SaturatedPMSMPlant",
           "MT4_0530", "MT4_Q_SATURATION", "U_DC", "T_S", "J_RUNUP", "simulate_runup",
           "iq_spectrum", "switching_frequency"]

RPM = 2.0 * math.pi / 60.0
U_DC = 560.0
T_S = 30769e-9  # 1/32.5 kHz rounded to whole ns (the plants need whole ns): 32.5003 kHz
J_RUNUP = 2e-3  # kg·m², see simulate_runup

MT4_0530 = PMSMParams(R_s=2.2, L_d=10e-3, L_q=14e-3, psi_pm=1.0 / 4.5, n_p=3, k_fe=0.0,
                      i_rated=5.3, tau_rated=5.3, omega_rated=3000.0 * RPM, u_rated=560.0)
"""Merkes MT4 0530 (seed Appendix E; ``psi_pm``, ``tau_rated``, ``u_rated``, ``k_fe`` chosen, see
the module docstring)."""

_SQRT3 = math.sqrt(3.0)
_HALF_SQRT3 = 0.5 * _SQRT3


# --- inverter -------------------------------------------------------------------------------------

class TwoLevelInverter:
    """Two-level three-phase inverter at switching-state level.

    State ``s`` in 0..7 is the leg pattern ``SWITCHES[s] = (S_a, S_b, S_c)`` (1: phase on the
    positive rail). Its voltage vector is the amplitude-invariant Clarke transform of the leg
    potentials, ``u_ab = 2/3 u_dc (S_a + a S_b + a² S_c)``, ``a = exp(j 2π/3)``: states 1..6 are the
    active vectors of length ``2/3 u_dc`` at 0°, 60°, …, 300°; 0 and 7 are both the zero vector,
    so there are 7 distinct vectors (:attr:`DISTINCT`).

    Parameters
    ----------
    u_dc : float
        DC-link voltage (V).
    """

    SWITCHES = ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1), (1, 0, 1),
                (1, 1, 1))
    DISTINCT = (0, 1, 2, 3, 4, 5, 6)
    """One state per distinct vector (0 stands for both zero states)."""

    def __init__(self, u_dc: float):
        if not (math.isfinite(u_dc) and u_dc > 0):
            raise ValueError(f"u_dc: must be a finite number > 0 (V), got {u_dc!r}")
        self.u_dc = float(u_dc)
        a = np.exp(2j * math.pi / 3.0)
        z = [2.0 / 3.0 * self.u_dc * (sa + a * sb + a * a * sc) for sa, sb, sc in self.SWITCHES]
        self.vectors = np.array([[v.real, v.imag] for v in z])
        """(8, 2) αβ voltage vectors (V) of the states."""
        self._v = tuple(tuple(v) for v in self.vectors.tolist())

    def vector(self, state: int) -> np.ndarray:
        """αβ voltage vector (V) of switching state ``state``, shape (2,)."""
        return self.vectors[state].copy()

    @classmethod
    def commutations(cls, state_from: int, state_to: int) -> int:
        """Number of legs that switch between two states (0..3)."""
        return sum(a != b for a, b in zip(cls.SWITCHES[state_from], cls.SWITCHES[state_to]))

    def contains(self, u_ab) -> bool:
        """True if ``u_ab`` (V) lies in the hexagon spanned by the vectors, i.e. can be produced as
        a period average (``|u · n| ≤ u_dc/√3`` for the edge normals at 30°, 90°, 150°)."""
        u_a, u_b = float(u_ab[0]), float(u_ab[1])
        r = self.u_dc / _SQRT3 * (1.0 + 1e-12)
        return (abs(u_b) <= r and abs(_HALF_SQRT3 * u_a + 0.5 * u_b) <= r
                and abs(-_HALF_SQRT3 * u_a + 0.5 * u_b) <= r)


# --- controller -----------------------------------------------------------------------------------

class FCSController:
    """One-step finite-control-set predictive current (torque) controller, seed Appendix E.

    Model: the linear PMSM (2.8)/(2.9) with the controller's parameters, discretized exactly for an
    αβ voltage held over a period at constant speed (the augmented system of
    :class:`~drive_ros.core.pmsm.PMSMPlant`: ``i_dq``, the dq image of the held vector, a constant
    for the back-EMF ``ω_el ψ_PM``), in closed form (:func:`drive_ros.core.zoh.rotating_input`,
    recomputed when the speed changes)::

        i[k+1] = Φ_i(ω_el) i[k] + Φ_u(ω_el) rot(-θ_el[k]) u_ab[k] + φ_e(ω_el)

    (with correct parameters and constant speed the prediction is exact; the seed's Euler model
    differs by O((ω_el T_s)²)). One call at ``t_k``:

    1. delay compensation (2.29): ``i[k+1|k]`` from ``i[k]`` and the vector chosen at the previous
       call (it acts over ``[t_k, t_{k+1})``);
    2. mixed initial condition (Appendix E, (3.40)): ``i_FB = q i[k+1|k] + (1 - q) i*_gov[k-1]``;
    3. enumeration of the 7 distinct vectors ``v``: ``i[k+2|v] = Φ_i i_FB + Φ_u rot(-θ_el[k+1]) v
       + φ_e``, ``θ_el[k+1] = θ_el[k] + ω_el T_s``; cost
       ``J = (i_q[k+2|v] - i_q*)² + (i_d[k+2|v] - i_d*)²`` (Appendix E with ``i_d* = 0``); the
       minimum is chosen, the zero vector as state 0 or 7, whichever needs fewer commutations from
       the previous state (0 on a tie);
    4. reference governor: if the voltage that would reach ``i*`` exactly,
       ``u_req = (Φ_u rot(-θ_el[k+1]))⁻¹ (i* - Φ_i i_FB - φ_e)``, lies outside the inverter's
       hexagon, ``i*_gov[k] = i[k+2|v_chosen]`` (what the model says the chosen vector reaches from
       ``i_FB``), else ``i*_gov[k] = i*``. It slows the feedforward memory of step 2 down to what
       the voltage limit allows; for q = 1 it changes nothing.

    Parameters
    ----------
    params : PMSMParams
        The controller's model (``R_s, L_d, L_q, psi_pm``); may differ from the plant's.
    T_s : float
        Sampling period (s).
    u_dc : float
        DC-link voltage (V) of the :class:`TwoLevelInverter`.
    q : float
        Feedback weight, ``0 ≤ q ≤ 1``: 1 = conventional PTC, 0 = feedforward.
    governor : bool
        Use the reference governor (step 4); False: ``i*_gov = i*``.
    """

    SIGNALS = ("i_pred", "i_fb", "i_next", "i_ref_gov", "cost", "state")

    def __init__(self, params: PMSMParams, T_s: float, u_dc: float, q: float = 1.0,
                 governor: bool = True):
        if not isinstance(params, PMSMParams):
            raise ValueError("params: must be a PMSMParams")
        if not (math.isfinite(T_s) and T_s > 0):
            raise ValueError(f"T_s: must be a finite number > 0 (s), got {T_s!r}")
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"q: must be in [0, 1], got {q!r}")
        self.params = params
        self.T_s = float(T_s)
        self.inverter = TwoLevelInverter(u_dc)
        self.q = float(q)
        self.governor = bool(governor)
        self._model_w = None
        self.reset()

    def reset(self) -> None:
        """Back to rest: zero vector applied before the first call, zero reference memory."""
        self._state = 0
        self._ref1 = (0.0, 0.0)
        self._sig = {"i_pred": (0.0, 0.0), "i_fb": (0.0, 0.0), "i_next": (0.0, 0.0),
                     "i_ref_gov": (0.0, 0.0), "cost": 0.0, "state": 0}

    def model(self, omega_el: float) -> np.ndarray:
        """Rows ``[Φ_i | Φ_u | φ_e]`` (2, 5) of the one-period transition at ``omega_el`` (rad/s):
        ``i[k+1] = M @ [i_d, i_q, w_d, w_q, 1]`` with ``w`` the dq image of the held αβ vector at
        the period start."""
        return np.array(self._model(float(omega_el)))

    def _model(self, w: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        if w != self._model_w:  # closed form of the augmented exponential, drive_ros.core.zoh
            p = self.params
            phi, X, gam = rotating_input(p.R_s, p.L_d, p.L_q, w, self.T_s)
            e_q = -w * p.psi_pm / p.L_q  # back-EMF, the input of the constant fifth state
            self._model_w = w
            self._rows = ((phi[0], phi[1], X[0], X[1], gam[1] * e_q),
                          (phi[2], phi[3], X[2], X[3], gam[3] * e_q))
        return self._rows

    def step(self, i_dq_meas, theta_el: float, omega_el: float, i_q_ref: float,
             i_d_ref: float = 0.0) -> tuple[int, np.ndarray]:
        """Choose the switching state for ``[t_{k+1}, t_{k+2})``.

        Parameters
        ----------
        i_dq_meas : array_like, shape (2,)
            Measured current ``i[k]`` (A).
        theta_el, omega_el : float
            Electrical rotor angle (rad) and speed (rad/s) at ``t_k``.
        i_q_ref, i_d_ref : float
            References ``i_q*[k]``, ``i_d*[k]`` (A).

        Returns
        -------
        state : int
            Switching state 0..7.
        u_ab : numpy.ndarray, shape (2,)
            Its αβ voltage vector (V).
        """
        i_d, i_q = float(i_dq_meas[0]), float(i_dq_meas[1])
        w, th = float(omega_el), float(theta_el)
        r_d, r_q = float(i_d_ref), float(i_q_ref)
        inv = self.inverter
        (a0, a1, a2, a3, a4), (b0, b1, b2, b3, b4) = self._model(w)

        # 1. delay compensation with the vector acting over [t_k, t_{k+1})
        u_a, u_b = inv._v[self._state]
        c, s = math.cos(th), math.sin(th)
        w_d, w_q = c * u_a + s * u_b, -s * u_a + c * u_b
        p_d = a0 * i_d + a1 * i_q + a2 * w_d + a3 * w_q + a4
        p_q = b0 * i_d + b1 * i_q + b2 * w_d + b3 * w_q + b4

        # 2. mixed initial condition
        q = self.q
        f_d = q * p_d + (1.0 - q) * self._ref1[0]
        f_q = q * p_q + (1.0 - q) * self._ref1[1]

        # 3. enumerate the 7 distinct vectors: i[k+2|v] = base + M v
        c, s = math.cos(th + w * self.T_s), math.sin(th + w * self.T_s)
        m00, m01, m10, m11 = a2 * c - a3 * s, a2 * s + a3 * c, b2 * c - b3 * s, b2 * s + b3 * c
        base_d = a0 * f_d + a1 * f_q + a4
        base_q = b0 * f_d + b1 * f_q + b4
        best = None
        for st in inv.DISTINCT:
            v_a, v_b = inv._v[st]
            n_d = base_d + m00 * v_a + m01 * v_b
            n_q = base_q + m10 * v_a + m11 * v_b
            cost = (n_q - r_q) ** 2 + (n_d - r_d) ** 2
            if best is None or cost < best[0]:
                best = (cost, st, n_d, n_q)
        cost, state, n_d, n_q = best
        if state == 0 and inv.commutations(self._state, 7) < inv.commutations(self._state, 0):
            state = 7

        # 4. reference governor
        ref = (r_d, r_q)
        if self.governor:
            e_d, e_q = r_d - base_d, r_q - base_q
            det = m00 * m11 - m01 * m10
            u_req = ((m11 * e_d - m01 * e_q) / det, (m00 * e_q - m10 * e_d) / det)
            if not inv.contains(u_req):
                ref = (n_d, n_q)

        self._state, self._ref1 = state, ref
        self._sig = {"i_pred": (p_d, p_q), "i_fb": (f_d, f_q), "i_next": (n_d, n_q),
                     "i_ref_gov": ref, "cost": cost, "state": state}
        return state, inv.vector(state)

    def signals(self) -> dict:
        """Signals of the last call: ``i_pred`` = ``i[k+1|k]`` (2.29), ``i_fb`` = ``i_FB``,
        ``i_next`` = ``i[k+2|v_chosen]`` predicted from ``i_FB``, ``i_ref_gov`` = ``i*_gov[k]``
        (dq, A, arrays (2,)); ``cost`` = J of the chosen vector (A²); ``state`` (int)."""
        sig = dict(self._sig)
        for k in ("i_pred", "i_fb", "i_next", "i_ref_gov"):
            sig[k] = np.array(sig[k])
        return sig


# --- saturated plant ------------------------------------------------------------------------------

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
        if not isinstance(params, PMSMParams):
            raise ValueError("params: must be a PMSMParams")
        if params.harmonics:
            raise ValueError("params: flux harmonics are not supported by this plant")
        if not isinstance(saturation, QAxisSaturation):
            raise ValueError("saturation: must be a QAxisSaturation")
        T_s_ns = plant_period_ns(T_s)
        w0 = initial_speed(mechanics, omega_m0)
        self.params = params
        self.saturation = saturation
        self.mechanics = mechanics
        self.T_s_ns = int(T_s_ns)
        self.T_s = self.T_s_ns * 1e-9
        self.t_ns = 0
        self.theta_m = float(theta_m0)
        self.omega_m = w0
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
        t0, t1 = self.t_ns, self.t_ns + self.T_s_ns
        mech = self.mechanics
        edges = (t0, *mech.breakpoints(t0, t1), t1)
        for ta, tb in zip(edges, edges[1:]):
            self._rk4_segment(u, ta, tb)
        if mech.imposed:
            self.omega_m = mech.omega_at(t1)
        self.t_ns = t1

    def analog(self) -> dict:
        """Analog signals at ``t_ns``: ``i_abc`` (3,) A, ``i_dq`` (2,) A, ``theta_m`` rad,
        ``omega_m`` rad/s, ``torque`` N·m, ``psi_dq`` (2,) Vs."""
        n_p = self.params.n_p
        th = n_p * self.theta_m
        p_d, p_q = self.psi_dq.tolist()
        i_d, i_q = self._current(p_d, p_q)
        c, s = math.cos(th), math.sin(th)
        i_a, i_b = c * i_d - s * i_q, s * i_d + c * i_q
        h_a, h_b = -0.5 * i_a, _HALF_SQRT3 * i_b
        return {
            "i_abc": np.array([i_a, h_a + h_b, h_a - h_b]),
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
        h = T / n
        h2, h6 = 0.5 * h, h / 6.0
        for k in range(n):
            tau = k * h
            if k:
                k1 = f(tau, p_d, p_q, th_m, om_m)
            k2 = f(tau + h2, p_d + h2 * k1[0], p_q + h2 * k1[1], th_m + h2 * k1[2],
                   om_m + h2 * k1[3])
            k3 = f(tau + h2, p_d + h2 * k2[0], p_q + h2 * k2[1], th_m + h2 * k2[2],
                   om_m + h2 * k2[3])
            k4 = f(tau + h, p_d + h * k3[0], p_q + h * k3[1], th_m + h * k3[2], om_m + h * k3[3])
            p_d += h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
            p_q += h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
            th_m += h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
            om_m += h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
        self.psi_dq = np.array([p_d, p_q])
        self.theta_m = th_m
        self.omega_m = om_m


# --- closed-loop run-up and analysis --------------------------------------------------------------

def simulate_runup(q: float, i_max: float, duration: float, *, saturated: bool = True,
                   governor: bool = True, speed_ref: float = 3000.0 * RPM, J: float = J_RUNUP,
                   speed_divider: int = 10, T_s: float = T_S, u_dc: float = U_DC,
                   params: PMSMParams = MT4_0530,
                   saturation: QAxisSaturation = MT4_Q_SATURATION) -> dict:
    """Closed-loop speed run-up 0 → ``speed_ref`` with FCS current control (Fig. E.1/E.2).

    Plant: :class:`SaturatedPMSMPlant` (``saturated=True``) or the linear
    :class:`~drive_ros.core.pmsm.PMSMPlant`, on an :class:`InertiaLoad` of ``J`` without load
    torque; ideal current and speed sampling at ``t_k``. The speed reference steps at ``t = 0``.
    Speed loop: :class:`SpeedPI` every ``speed_divider`` periods, symmetric optimum (a = 2) with
    ``T_σ = 2 T_s + 1.5 speed_divider T_s`` (current-loop lag + speed sampling), torque limit
    ``1.5 n_p psi_pm i_max``, ``i_q* = τ* / (1.5 n_p psi_pm)``, ``i_d* = 0``. The controller uses
    ``params`` (unsaturated). The vector chosen at ``t_k`` is applied over ``[t_{k+1}, t_{k+2})``.

    ``J = 2e-3 kg·m²`` (default; the seed gives none): MT4 rotor plus a coupled load machine, a
    run-up of ≈ 63 ms at 10 A and ≈ 26 ms at 24 A.

    Parameters
    ----------
    q : float
        Feedback weight of :class:`FCSController`.
    i_max : float
        Current (torque) limit of the speed loop (A).
    duration : float
        Simulated time (s).

    Returns
    -------
    dict of numpy.ndarray, one entry per period ``k``
        ``t`` (s), ``i_dq`` (N, 2) A at ``t_k``, ``i_q_ref`` (A, given at ``t_k``), ``omega_m``
        (rad/s at ``t_k``), ``state`` (switching state applied over ``[t_k, t_{k+1})``),
        ``i_pred`` (N, 2) A (``i[k+1|k]`` computed at ``t_k``).
    """
    mech = InertiaLoad(J, Profile.constant(0.0))
    if saturated:
        plant = SaturatedPMSMPlant(params, T_s, mech, saturation)
    else:
        plant = PMSMPlant(params, T_s, mech)
    ctrl = FCSController(params, plant.T_s, u_dc, q=q, governor=governor)
    k_t = 1.5 * params.n_p * params.psi_pm
    T_w = speed_divider * plant.T_s
    speed = SpeedPI.symmetric_optimum(J, 2.0 * plant.T_s + 1.5 * T_w, T_w, k_t * i_max)
    n = int(round(duration / plant.T_s))
    out = {"t": np.arange(n) * plant.T_s, "i_dq": np.empty((n, 2)), "i_q_ref": np.empty(n),
           "omega_m": np.empty(n), "state": np.empty(n, dtype=int), "i_pred": np.empty((n, 2))}
    u_now = ctrl.inverter.vector(0)
    state_now = 0
    i_q_ref = 0.0
    for k in range(n):
        a = plant.analog()
        w_m = a["omega_m"]
        if k % speed_divider == 0:
            i_q_ref = speed.step(speed_ref, w_m) / k_t
        state_next, u_next = ctrl.step(a["i_dq"], params.n_p * a["theta_m"], params.n_p * w_m,
                                       i_q_ref)
        out["i_dq"][k] = a["i_dq"]
        out["i_q_ref"][k] = i_q_ref
        out["omega_m"][k] = w_m
        out["state"][k] = state_now
        out["i_pred"][k] = ctrl.signals()["i_pred"]
        plant.step(u_now)
        u_now, state_now = u_next, state_next
    return out


def iq_spectrum(signal, T_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided magnitude spectrum of a sampled signal (e.g. ``i_q``).

    The mean is removed and a Hann window applied; the magnitude is scaled so that a sinusoid of
    amplitude ``A`` (between bins: up to 15 % less) shows a peak of ``A``.

    Returns
    -------
    f : numpy.ndarray
        Frequencies (Hz), 0 … 1/(2 T_s).
    mag : numpy.ndarray
        Amplitude (units of ``signal``, peak).
    """
    x = np.asarray(signal, dtype=float)
    x = x - x.mean()
    w = np.hanning(x.size)
    mag = 2.0 * np.abs(np.fft.rfft(x * w)) / w.sum()
    return np.fft.rfftfreq(x.size, T_s), mag


def switching_frequency(states, T_s: float) -> float:
    """Average device switching frequency (Hz) of a sequence of switching states (one per
    period): each leg commutation turns one device on and one off, so a device's switching
    frequency is half its leg's commutation rate; averaged over the three legs,
    ``f_sw = commutations / (2 · 3 · N T_s)``."""
    s = np.asarray(states, dtype=int)
    legs = np.array(TwoLevelInverter.SWITCHES)[s]
    n_comm = int(np.abs(np.diff(legs, axis=0)).sum())
    return n_comm / (6.0 * s.size * T_s)
