"""Finite-control-set predictive torque control (PTC) with mixed feedback, seed Appendix E.

Conventions: peak-valued (amplitude-invariant) space vectors, ``[d, q]`` in rotor coordinates,
``[α, β]`` in the stationary frame, SI units (A, V, H, Ω, Vs, s, rad/s).

Seed experiment (Appendix E): Merkes MT4 0530 PMSM, speed PI cascade, run-up 0 → 3000 rpm with the
current reference limited to 10 A (Fig. E.1) and 24 A (Fig. E.2); one-step PTC at 32.5 kHz with
cost ``J = (i_q[k+1] - i_q*[k])² + i_d²[k+1]``; the prediction's initial condition ``i[k|k-1]`` is
replaced by ``i_FB[k] = q i[k|k-1] + (1 - q) i*[k-1]`` with a reference governor; q = 1, 0.5, 0.2.
At 24 A the saturated L_q is overestimated by the controller and the i_q spectrum shows a ripple
peak at 6–7 kHz that disappears at q = 0.2; the step response is unchanged.

The machine (:data:`~drive_ros.core.pmsm_saturated.MT4_0530`) and its q-axis saturation are in
:mod:`drive_ros.core.pmsm_saturated`, the inverter
(:class:`~drive_ros.core.inverter.TwoLevelInverter`) in :mod:`drive_ros.core.inverter`. DC link
``u_dc = 560 V`` (:data:`U_DC`; the 325 V SVM limit of Appendix B is ``u_dc/√3``).

Results of the bench's run-up scenarios ``figE_1_fcs_runup_10A_q*`` and ``figE_2_fcs_runup_24A_q*``
run for 75 ms (10 A) and 35 ms (24 A) (i_q spectrum over the samples at the current limit, from
3 ms after the step; "HF peak": largest bin 2–16 kHz; test/test_fcs.py prints them):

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

import numpy as np

from ..inverter import TwoLevelInverter
from ..params import PMSMParams
from ..zoh import rotating_input

U_DC = 560.0
T_S = 30769e-9  # 1/32.5 kHz rounded to whole ns (the plants need whole ns): 32.5003 kHz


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

