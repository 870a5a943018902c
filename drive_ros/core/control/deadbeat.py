"""Deadbeat current controller in rotor (dq) coordinates: delay compensation, disturbance estimator,
rectangular saturation, and mixed feedback/feedforward linearization (seed chapters 2.5, 3, 4).

Conventions: peak-valued space vectors, components ``[d, q]`` in rotor coordinates, SI units
(A, V, H, Ω, s, rad/s).

Model used by the controller (4.2)–(4.4), Euler forward discretization of (2.8)/(2.9)::

    i[k+1] = f(i[k]) + B u[k]
    f_d(i) = (1 - T_s R̂/L̂_d) i_d + T_s ω_el (L̂_q/L̂_d) i_q
    f_q(i) = (1 - T_s R̂/L̂_q) i_q - T_s ω_el (L̂_d/L̂_q) i_d
    B      = T_s diag(1/L̂_d, 1/L̂_q),      B⁺ = B⁻¹ = diag(L̂_d, L̂_q) / T_s

The back-EMF ``ω_el ψ_PM`` is *not* in ``f``: as in 4.2.1 it is left to the disturbance estimator
(like flux harmonics, resistance and cross-coupling errors). Without the estimator the controller
therefore has a steady-state error at speed.

Timing and index mapping
------------------------
Our timing (Fig. 2.4, lockstep bench): at ``t_k`` the current ``i[k]`` is measured; the call
``step(i[k], i*[k], ω_el)`` returns ``u[k+1]``, which is applied over ``[t_{k+1}, t_{k+2})`` and is
first seen in ``i[k+2]``. Meanwhile ``u[k]`` (returned by the previous call) is applied over
``[t_k, t_{k+1})``.

The seed writes the same loop from the point of view of the voltage being computed: "the controller
at instant k" has the newest measurement ``i[k-1]`` and the last voltage ``u[k-1]`` and computes
``u[k]``. With seed index ``n`` and ours ``k``: ``n = k + 1``, so

==============================  ===================================================================
seed                            this module (call at ``t_k``)
==============================  ===================================================================
``i[n-1]``, ``i[n-2]``          ``i[k]`` (this call's measurement), ``i[k-1]`` (previous call's)
``u[n]``, ``u_R[n]``, ``ê[n]``  output of this call, for ``[t_{k+1}, t_{k+2})``
``u[n-1]``, ``u_R[n-1]``        output of the previous call, applied over ``[t_k, t_{k+1})``
``u_R[n-2]``                    output of the call before, applied over ``[t_{k-1}, t_k)``
``i[n|n-1]``                    ``i[k+1|k]``, prediction of the current at ``t_{k+1}``
``i*[n]``, ``i*[n-1]``          reference given to this call, (governed) reference of the previous
==============================  ===================================================================

and the deadbeat condition ``i[n+1] = i*[n]`` (3.2) reads ``i[k+2] = i*[k]``: with correct
parameters the current reaches a reference step two periods after the sample at which the step is
first seen (computational + plant delay; the seed's ``G_db(z) = z⁻¹`` counts from the reference as
seen by the voltage being computed, i.e. from ``t_{k+1}``).

One control period (call at ``t_k``)
------------------------------------
1. Disturbance estimator (3.10) / (D.16), ``α = T_s / (T_s + T_LP)``::

       ê[k+1] = ê[k] + α (u_R[k-1] - B⁺ (i[k] - f(i[k-1])))

   where ``ê[k]`` is the estimate of the previous call (part of ``u[k]``), ``u_R[k-1]`` the
   controller part of the voltage applied over ``[t_{k-1}, t_k)`` and ``f(i[k-1])`` uses the speed
   of the previous call. Then ``ê`` is saturated to the rectangle (first saturation step of 3.1.3)
   and the saturated value is stored (no estimator windup). With ``u = u_R + ê`` and the plant
   (3.7), ``ê[k+1] = ê[k] + α (e - ê[k-1])``: the characteristic polynomial of the estimator loop is
   ``z² - z + α`` (D.40), real poles for ``T_LP ≥ 3 T_s`` (3.49), and **marginally stable**
   (``|z| = 1``, period 6 T_s) for ``α = 1`` (``T_LP`` = None or 0) — as the seed says (D.42),
   the low-pass is needed even with perfect parameters. The first call has no ``i[k-1]`` and skips
   the estimator update.
2. Delay compensation (2.29) / (D.14)::

       i[k+1|k] = f(i[k]) + B u_R[k],     u_R[k] = u_applied[k] - ê[k]

   i.e. with the controller part of the voltage *actually applied* over ``[t_k, t_{k+1})`` (after
   saturation, or what :meth:`update` was given). The seed's (2.29) writes ``B u[k-1]``; it has no
   estimator. With the estimator, (3.27) and (D.14) predict with ``u_R`` because ``ê`` cancels the
   disturbance ``e`` of (3.7); predicting with the full ``u`` would add ``B ê`` (e.g. the whole
   back-EMF) to the prediction. Without the estimator ``ê ≡ 0`` and both are the same.
   ``delay_compensation=False`` uses the measurement ``i[k]`` in place of ``i[k+1|k]`` (Fig. 2.5a).
3. Mixed feedback value (3.40): ``i_FB = q i[k+1|k] + (1 - q) i*_gov[k-1]``, per axis.
4. Control law (3.44) (q = 1: (3.31), q = 0: (3.37))::

       u_R[k+1] = B⁺ (i*[k] - f(i_FB))

   (the seed's (3.42) prints ``f(i_FB[k-1])``; (3.44), (D.3)/(D.5) and the text use ``i_FB[k]``).
   ``f`` of steps 2 and 4 uses this call's ``ω_el``.
5. Saturation, second step (3.11)/(3.12), 3.1.3: ``u_R`` is clipped per axis to
   ``[-U - ê, U - ê]`` so that ``u = u_R + ê`` lies in the rectangle ``|u_d| ≤ U_d, |u_q| ≤ U_q``.
   The disturbance compensation has priority; the axes are independent.
6. Reference governor (3.37)/(3.44) text, E: if the clipping of step 5 was active on an axis, the
   reference of that axis is replaced by the one the clipped voltage reaches according to the model
   from the same initial value, ``i*_gov = f(i_FB) + B u_R,sat`` (so (3.44) with ``i*_gov`` gives
   exactly ``u_R,sat``); otherwise ``i*_gov = i*``. ``i*_gov`` is what the next period's
   feedforward part ``(1 - q) i*_gov[k-1]`` assumes was reached, so a large step is spread over
   several periods at the voltage limit instead of being one cut-off voltage peak whose missing part
   the feedforward would never supply. The governor never changes ``u`` itself, only the reference
   memory; for ``q = 1`` it has no effect on the voltage at all (``i*_gov`` is then only a signal).
   ``governor=False`` keeps ``i*_gov = i*`` (plain clipping).
7. ``u[k+1] = u_R,sat + ê[k+1]``.

:meth:`output` does steps 1–7 without changing the state; :meth:`update` takes the voltage actually
applied for ``[t_{k+1}, t_{k+2})`` and advances the state; :meth:`step` is both with the output.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["DeadbeatController"]

_ndarray = np.ndarray


class _Default:
    """Sentinel type for ``T_LP``'s default ``3 T_s``."""

    def __repr__(self) -> str:
        return "3*T_s"


_T_LP_DEFAULT = _Default()


def _pair(x) -> tuple[float, float]:
    """The two components of a 2-vector (array_like) as floats."""
    if type(x) is _ndarray and x.ndim == 1:
        x = x.tolist()
    return float(x[0]), float(x[1])


def _per_axis(x, name: str) -> tuple[float, float]:
    """A scalar for both axes, or a ``(d, q)`` pair, as two floats."""
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return float(x), float(x)
    try:
        d, q = x
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number or a (d, q) pair, got {x!r}") from None
    return float(d), float(q)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class DeadbeatController:
    """Deadbeat dq current controller with delay compensation, disturbance estimator and governor.

    See the module docstring for the equations and the exact timing.

    Parameters
    ----------
    L_d, L_q : float
        The controller's model inductances L̂_d, L̂_q (H); may differ from the plant's.
    R_s : float
        The controller's model stator resistance R̂ (Ω).
    T_s : float
        Sampling period (s).
    u_limit : tuple of float
        Half-widths ``(U_d, U_q)`` of the rectangular voltage limit (3.11)/(3.12) (V):
        ``|u_d| ≤ U_d``, ``|u_q| ≤ U_q``.
    q : float or tuple of float
        Feedback weight of (3.40), ``0 ≤ q ≤ 1``, one value or ``(q_d, q_q)``: 1 = conventional
        deadbeat with feedback linearization (3.31), 0 = feedforward linearization (3.37), between =
        mixed (3.44) (the seed's PMSM tuning is 0.5).
    T_LP : float or None
        Time constant of the estimator's low-pass (s), ``α = T_s / (T_s + T_LP)`` in (3.10); default
        ``3 T_s`` (4.2.1, the limit (3.49) for real estimator poles). None or 0: no low-pass,
        ``α = 1`` (marginally stable, see the module docstring).
    estimator : bool
        Use the disturbance estimator (3.10); False: ``ê ≡ 0``.
    delay_compensation : bool
        Use the prediction (2.29) as feedback; False: the old measurement ``i[k]`` (Fig. 2.5a).
    governor : bool
        Reference governor for the feedforward part (see the module docstring, step 6).

    Attributes
    ----------
    alpha : float
        Estimator gain α (0 with ``estimator=False``).
    """

    SIGNALS = ("u_r", "e_hat", "i_fb", "i_pred", "i_ref_gov")

    def __init__(self, L_d: float, L_q: float, R_s: float, T_s: float,
                 u_limit: tuple[float, float], q: float | tuple[float, float] = 1.0,
                 T_LP: float | None | _Default = _T_LP_DEFAULT, estimator: bool = True,
                 delay_compensation: bool = True, governor: bool = True):
        if not (L_d > 0 and L_q > 0 and T_s > 0 and R_s >= 0
                and all(math.isfinite(v) for v in (L_d, L_q, R_s, T_s))):
            raise ValueError("need finite L_d, L_q, T_s > 0 and R_s >= 0")
        U = _per_axis(u_limit, "u_limit")
        if not all(math.isfinite(v) and v > 0 for v in U):
            raise ValueError(f"u_limit: need two finite limits > 0 (V), got {u_limit!r}")
        qq = _per_axis(q, "q")
        if not all(0.0 <= v <= 1.0 for v in qq):
            raise ValueError(f"q: must be in [0, 1], got {q!r}")
        if isinstance(T_LP, _Default):
            T_LP = 3.0 * T_s
        if T_LP is None:
            T_LP = 0.0
        T_LP = float(T_LP)
        if not (math.isfinite(T_LP) and T_LP >= 0):
            raise ValueError(f"T_LP: must be None or a finite time >= 0 (s), got {T_LP!r}")

        self.L = (float(L_d), float(L_q))
        self.R_s = float(R_s)
        self.T_s = float(T_s)
        self.u_limit = U
        self.q = qq
        self.T_LP = T_LP
        self.estimator = bool(estimator)
        self.delay_compensation = bool(delay_compensation)
        self.governor = bool(governor)
        self.alpha = self.T_s / (self.T_s + T_LP) if self.estimator else 0.0

        T = self.T_s
        Ld, Lq = self.L
        # f(i) = (a_d i_d + ω c_d i_q, a_q i_q - ω c_q i_d)      (4.3)
        self._a = (1.0 - T * self.R_s / Ld, 1.0 - T * self.R_s / Lq)
        self._c = (T * Lq / Ld, T * Ld / Lq)
        self._B = (T / Ld, T / Lq)              # (4.4), A/(V)
        self._Bp = (Ld / T, Lq / T)             # B⁺, V/A
        self.reset()

    # -- model -------------------------------------------------------------------------------------
    def f(self, i_dq, omega_el: float) -> np.ndarray:
        """The controller's current dynamic vector ``f(i)`` (4.3) (A) at speed ``omega_el``
        (rad/s)."""
        return np.array(self._f(*_pair(i_dq), float(omega_el)))

    def _f(self, i_d: float, i_q: float, w: float) -> tuple[float, float]:
        a, c = self._a, self._c
        return a[0] * i_d + w * c[0] * i_q, a[1] * i_q - w * c[1] * i_d

    # -- state -------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to rest: zero estimate and history; the voltage before the first call is taken as
        0."""
        self._e = (0.0, 0.0)          # ê of the previous call (part of u[k]) (V)
        self._uR1 = (0.0, 0.0)        # u_R[k]   applied over [t_k, t_{k+1}) (V)
        self._uR2 = (0.0, 0.0)        # u_R[k-1] applied over [t_{k-1}, t_k) (V)
        self._i1 = None               # i[k-1] (A), None before the first call
        self._w1 = 0.0                # ω_el of the previous call (rad/s)
        self._ref1 = (0.0, 0.0)       # i*_gov[k-1] (A)
        self._pending = None
        self._sig = {name: (0.0, 0.0) for name in self.SIGNALS}

    # -- one period --------------------------------------------------------------------------------
    def output(self, i_dq_meas, i_dq_ref, omega_el: float) -> np.ndarray:
        """Voltage ``u[k+1]`` (V, dq) for ``[t_{k+1}, t_{k+2})``; no state change.

        Parameters
        ----------
        i_dq_meas : array_like, shape (2,)
            Measured current ``i[k]`` at ``t_k`` (A).
        i_dq_ref : array_like, shape (2,)
            Reference ``i*[k]`` (A); reached at ``t_{k+2}`` with correct parameters.
        omega_el : float
            Electrical angular speed ``n_p ω_M`` (rad/s) for the cross-coupling terms of (4.3).
        """
        return np.array(self._output(i_dq_meas, i_dq_ref, omega_el))

    def _output(self, i_dq_meas, i_dq_ref, omega_el: float) -> tuple[float, float]:
        i_d, i_q = _pair(i_dq_meas)
        r_d, r_q = _pair(i_dq_ref)
        w = float(omega_el)
        Ud, Uq = self.u_limit
        B, Bp = self._B, self._Bp

        # 1. disturbance estimator (3.10), then its saturation (first step of 3.1.3)
        e_d, e_q = self._e
        if self.estimator and self._i1 is not None:
            f1_d, f1_q = self._f(self._i1[0], self._i1[1], self._w1)
            al = self.alpha
            e_d += al * (self._uR2[0] - Bp[0] * (i_d - f1_d))
            e_q += al * (self._uR2[1] - Bp[1] * (i_q - f1_q))
        e_d, e_q = _clip(e_d, -Ud, Ud), _clip(e_q, -Uq, Uq)

        # 2. delay compensation (2.29)/(D.14) with the applied u_R[k]
        f_d, f_q = self._f(i_d, i_q, w)
        p_d, p_q = f_d + B[0] * self._uR1[0], f_q + B[1] * self._uR1[1]
        fb_d, fb_q = (p_d, p_q) if self.delay_compensation else (i_d, i_q)

        # 3. mixed feedback value (3.40)
        qd, qq = self.q
        s_d = qd * fb_d + (1.0 - qd) * self._ref1[0]
        s_q = qq * fb_q + (1.0 - qq) * self._ref1[1]

        # 4. control law (3.44)
        g_d, g_q = self._f(s_d, s_q, w)
        uR_d, uR_q = Bp[0] * (r_d - g_d), Bp[1] * (r_q - g_q)

        # 5. u_R clipped so that u = u_R + ê stays in the rectangle (3.11)/(3.12)
        us_d = _clip(uR_d, -Ud - e_d, Ud - e_d)
        us_q = _clip(uR_q, -Uq - e_q, Uq - e_q)

        # 6. reference governor: the reference the clipped voltage reaches from i_FB per the model
        rg_d = g_d + B[0] * us_d if (self.governor and us_d != uR_d) else r_d
        rg_q = g_q + B[1] * us_q if (self.governor and us_q != uR_q) else r_q

        # 7. output
        u = (us_d + e_d, us_q + e_q)
        self._pending = ((i_d, i_q), w, (e_d, e_q), (rg_d, rg_q))
        sig = self._sig
        sig["u_r"] = (us_d, us_q)
        sig["e_hat"] = (e_d, e_q)
        sig["i_fb"] = (s_d, s_q)
        sig["i_pred"] = (p_d, p_q)
        sig["i_ref_gov"] = (rg_d, rg_q)
        return u

    def update(self, u_dq_applied) -> None:
        """Advance the state with the voltage actually applied over ``[t_{k+1}, t_{k+2})`` (V, dq).

        Its controller part ``u_R = u_applied - ê`` is what the next delay compensation (2.29) and
        the estimator (3.10) one period later use. Pass the controller's own output unless a later
        stage (inverter limit) changed it.
        """
        self._update(*_pair(u_dq_applied))

    def _update(self, a_d: float, a_q: float) -> None:
        if self._pending is None:
            raise RuntimeError("update() must follow output()")
        i, w, e, rg = self._pending
        uR = (a_d - e[0], a_q - e[1])
        self._uR2, self._uR1 = self._uR1, uR
        self._i1, self._w1 = i, w
        self._e = e
        self._ref1 = rg
        self._pending = None
        self._sig["u_r"] = uR

    def step(self, i_dq_meas, i_dq_ref, omega_el: float) -> np.ndarray:
        """One control period: ``u[k+1]`` (V, dq) from ``i[k]``, ``i*[k]`` (A) and ``ω_el``
        (rad/s)."""
        u = self._output(i_dq_meas, i_dq_ref, omega_el)
        self._update(*u)
        return np.array(u)

    def signals(self) -> dict[str, np.ndarray]:
        """Internal signals of the last period (copies, shape (2,), dq), for recording.

        ``u_r``       controller part ``u_R[k+1]`` of the voltage after saturation (V; after
                      :meth:`update`, the applied voltage minus ``ê``),
        ``e_hat``     disturbance estimate ``ê[k+1]`` after its saturation (V),
        ``i_fb``      mixed feedback value ``i_FB`` of (3.40) (A),
        ``i_pred``    delay-compensated prediction ``i[k+1|k]`` (2.29) (A; computed also with
                      ``delay_compensation=False``, when it is not used),
        ``i_ref_gov`` governed reference ``i*_gov[k]`` (A; equals ``i*[k]`` unless the governor
        acted).
        """
        return {k: np.array(v) for k, v in self._sig.items()}
