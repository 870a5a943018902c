"""Field-oriented deadbeat current and rotor-flux control of the induction machine (seed 4.2.3).

Conventions: peak-valued space vectors, SI units; ``[α, β]`` stator frame, ``[d, q]`` the rotor-flux
frame (d along the estimated rotor flux ψ̃_r, (2.22)). Parameters are params-like objects with
``R_s, R_r, L_s, L_r, L_m, n_p`` (Table B.2); the constants σ, σL_s, η, β, γ come from
:func:`drive_ros.core.control.flux_observer.im_constants`. Timing and index map (seed instant
``n = k + 1`` for our call at ``t_k``) are those of :mod:`drive_ros.core.control.deadbeat`.

Current control: :class:`IMDeadbeatCurrentController`
-----------------------------------------------------
The Euler model (4.9)–(4.11) in the flux frame, ``ω = n_p ω_M``::

    f_d(i) = (1 - T_s γ) i_sd + T_s ω i_sq + T_s η L_m i_sq² / Ψ_rd
    f_q(i) = (1 - T_s γ) i_sq - T_s ω i_sd - T_s η L_m i_sd i_sq / Ψ_rd
    B      = T_s / (σ L_s) · I

(the current-independent terms ``β η Ψ_rd`` and ``-β ω Ψ_rd`` of (2.23)/(2.24) are disturbance, left
to the estimator as the seed says). This is the PMSM model of :class:`DeadbeatController` with
``L_d = L_q = σL_s``, ``R = σL_s γ = R_s + (L_m/L_r)² R_r`` (so ``1 - T_s R/L = 1 - T_s γ`` and the
cross terms ``T_s ω i``), plus the slip terms, which make ``f`` nonlinear: together with ``T_s ω``
they are ``T_s ω_s`` with the slip-including frame speed ``ω_s = ω + η L_m i_sq / Ψ_rd`` (2.26) of
the *argument* ``i``. The class is therefore a subclass of :class:`DeadbeatController` that only
replaces its model function ``f``; everything else — estimator (3.10) with ``T_LP`` (default 3 T_s),
delay compensation (2.29)/(D.14) with the applied ``u_R``, mixed feedback value (3.40)/(3.44) with
``q`` (default 0.5, the seed's IM tuning), the two-step rectangular saturation of 3.1.3 and the
reference governor, the ``output``/``update``/``step`` split and the timing — is the base class's,
unchanged (see its module docstring, steps 1–7).

Ψ_rd in ``f`` is the value set by :meth:`IMDeadbeatCurrentController.set_flux` before the call (the
observer's prediction Ψ̂_rd[k+1|k], floored at ``psi_min``). It is used for all three evaluations
of ``f`` of a period: the control law (state at ``t_{k+1}``, exact), the prediction ``f(i[k])``
(state at ``t_k``) and the estimator's ``f(i[k-1])`` (state at ``t_{k-1}``); the base class keeps
only the previous speed, not the previous flux. The error is ``T_s η L_m i_sq² ΔΨ/Ψ²`` per period,
≈ 5e-6 A for Table B.2 at rated flux and current and the largest flux change per period a
7 A i_sd allows.

Flux control: :class:`IMDeadbeatFluxController`
-----------------------------------------------
Model (4.12) ``Ψ_rd[n+1] = a Ψ_rd[n] + b i_sd[n]`` with ``a = 1 - T_s η``, ``b = T_s η L_m``; law
(4.13) ``i_sd,R = (Ψ*_rd - a Ψ_rd) / b``; estimator (4.14) ``ê += α (i_sd,R[old] - (Ψ_rd[n] -
a Ψ_rd[n-1]) / b)`` (``α = T_s/(T_s + T_LP)``, ``T_LP`` default 3 T_s), output
``i*_sd = i_sd,R + ê``; saturation (the seed: "implemented by limiting i*_sd[k]") as in 3.1.3: ê is
clipped to the limit, then ``i_sd,R`` to ``[lo - ê, hi - ê]``, and the estimator uses the clipped
controller part (no windup). In (4.14) ``i*_sd[n-1]`` must be the controller part ``i_sd,R`` (as
``u_R`` in (3.10)): with the full ``i*_sd = i_sd,R + ê`` the estimator would integrate the
disturbance without bound.

Ψ_rd is the observer output Ψ̂_rd[k+1|k] — the seed: "the value of the flux magnitude Ψ_rd[k] is
available at the instant where the reference i*_sd[k] is computed". **Deviation (default
``delay_compensation=True``):** (4.13) treats the current loop as instantaneous
(``i_sd[n] = i*_sd[n]``), but the deadbeat current loop only reaches ``i*_sd`` one period later
(``i[n+1] = i*[n]``, our ``i[k+2] = i*[k]``). With that extra delay the literal (4.13) gives the
flux loop ``z² - a z + a`` (|z| = √a, an almost undamped period-6 oscillation, decaying with
≈ 3600 T_s = 0.22 s), and together with (4.14) a sustained oscillation; see the tests. The default
therefore predicts the flux one step further with the current expected at ``t_{k+1}`` — the current
controller's own prediction ``i_sd[k+1|k]`` (2.29) —, ``Ψ_p = a Ψ̂_rd[k+1|k] + b i_sd[k+1|k]``,
applies (4.13) to ``Ψ_p`` (so ``Ψ_rd[k+3] = Ψ*`` with an exact model: deadbeat over current and flux
delay) and compares in (4.14) the controller part issued two calls earlier (the one that produced
the current now in the flux change); the estimator starts once that value exists (third call;
literal: second call). With T_LP = 3 T_s its loop ``z² - z + α`` has the double pole z = 1/2
(tested).
``delay_compensation=False`` is the seed's literal (4.13)/(4.14) (one-call-old ``i_sd,R``).

A reference trajectory generated online (Fig. 6.4: the optimizer restarts its flux plan every
period from the observed flux and feeds the plan's next value) must start at the flux (4.13) is
applied to, :meth:`IMDeadbeatFluxController.flux_start` (Ψ_p, i.e. Ψ_rd[k+2|k]; literal:
Ψ̂_rd[k+1|k]), one period before the flux the reference sets: then ``Ψ[k+3] = G(Ψ[k+2])`` is the
plan's own first-order loop. Started at ψ̃[k|k-1], ``Ψ[k+3] = G(Ψ[k])`` has ``z³ = e^(-μT_s)``:
three interleaved loops whose period-3 mode (8 kHz/3) decays only as ``e^(-μt/3)`` (tested).
:meth:`IMFieldOrientedController.step` takes such a generator as a callable ``psi_r_ref``.

Top level: :class:`IMFieldOrientedController`
---------------------------------------------
One call at ``t_k`` (:meth:`IMFieldOrientedController.step`)::

    0. u[k] = the voltage applied over [t_k, t_{k+1}): the previous output, or what apply() set;
       its dq value (same angle it was made with) updates the current controller's state.
    1. ρ[k]   = ∠ψ̃[k|k-1] (previous observer output);  i_dq[k] = R(-ρ[k]) i_αβ[k]
    2. ψ̃[k+1|k] = observer.update(i_αβ[k], u[k], ω_M[k]);  Ψ̂_rd = |ψ̃[k+1|k]|, ρ[k+1] = ∠ψ̃[k+1|k]
    3. i*_sq from i_sq_ref, or from tau_ref by (2.27) with Ψ̂_rd;  i*_sd from the flux controller
       (flux_control=True, Ψ*_rd = psi_r_ref), else i_sd_ref, else psi_r_ref / L_m (steady state
       of (2.25))
    4. u_dq[k+1] = current controller (i_dq[k], i*, n_p ω_M) with Ψ̂_rd in f
    5. u_αβ[k+1] = R(ρ_u) u_dq[k+1],  ρ_u = ρ[k+1] + (angle_advance - 1) ω̂_s T_s,
       ω̂_s = n_p ω_M + η L_m i_sq[k+1|k] / Ψ̂_rd  (2.26)

**Angle for dq→αβ**: the voltage is held in αβ over ``[t_{k+1}, t_{k+2})`` while the flux frame
turns at ω_s; the dq model sees its average, i.e. the voltage at the mid-interval angle. The
observer already predicts the flux angle at ``t_{k+1}`` (ρ[k+1], its delay compensation), so the
default ``angle_advance = 1.5`` periods counted from ``t_k`` — the PMSM bench's ``angle_advance``
1.5 — adds half a period of the estimated frame speed (slip included) to it. The rotor angle
``theta_m`` is not used (field orientation of the IM comes from the flux observer); it is accepted
for a uniform bench interface.
"""
from __future__ import annotations

import math

import numpy as np

from .deadbeat import DeadbeatController
from .flux_observer import RotorFluxObserver, im_constants
from .pi import PICurrentController, PITuning

__all__ = ["IMDeadbeatCurrentController", "IMDeadbeatFluxController", "IMFieldOrientedController",
           "IMPIController", "im_pi_tuning"]

_ndarray = np.ndarray


class _Default:
    """Sentinel for ``T_LP``'s default ``3 T_s``."""

    def __repr__(self) -> str:
        return "3*T_s"


_T_LP_DEFAULT = _Default()


def _t_lp(T_LP, T_s: float):
    return 3.0 * T_s if isinstance(T_LP, _Default) else T_LP


def _pair(x) -> tuple[float, float]:
    if type(x) is _ndarray and x.ndim == 1:
        x = x.tolist()
    a, b = x
    return float(a), float(b)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _rot(x: tuple[float, float], angle: float) -> tuple[float, float]:
    """``x`` rotated by ``angle`` (rad): dq→αβ with the frame angle, αβ→dq with its negative."""
    c, s = math.cos(angle), math.sin(angle)
    return c * x[0] - s * x[1], s * x[0] + c * x[1]


def _observe(observer: RotorFluxObserver, i_s_ab_meas, u_prev, omega_m: float):
    """Steps 1–2 of a call: ``i[k]`` in the flux frame of ``t_k`` (angle of the previous
    output ψ̃[k|k-1]), then ψ̃[k+1|k]. Returns ``(i_ab, i_dq, (ψ̃α, ψ̃β), |ψ̃|, ρ[k+1])``."""
    pa, pb = _pair(observer.psi_r_ab)
    rho_k = math.atan2(pb, pa) if (pa or pb) else 0.0
    i_ab = _pair(i_s_ab_meas)
    psi = observer.update(i_ab, u_prev, omega_m)
    pa, pb = float(psi[0]), float(psi[1])
    psi_rd = math.hypot(pa, pb)
    return i_ab, _rot(i_ab, -rho_k), (pa, pb), psi_rd, (math.atan2(pb, pa) if psi_rd > 0.0
                                                         else rho_k)


def _i_sq_ref(c, tau_ref, i_sq_ref, psi_rd: float) -> float:
    """i*_sq from ``tau_ref`` by (2.27) with Ψ_rd, or ``i_sq_ref``; neither: 0."""
    if tau_ref is not None and i_sq_ref is not None:
        raise ValueError("give tau_ref or i_sq_ref, not both")
    return (c.i_sq_for_torque(tau_ref, psi_rd) if tau_ref is not None
            else float(i_sq_ref) if i_sq_ref is not None else 0.0)


def _i_sd_ref(c, psi_r_ref, i_sd_ref) -> float:
    """i*_sd = ``i_sd_ref``, else Ψ*_rd / L_m (steady state of (2.25))."""
    if i_sd_ref is not None:
        return float(i_sd_ref)
    if psi_r_ref is not None:
        return float(psi_r_ref) / c.L_m
    raise ValueError("need i_sd_ref or psi_r_ref (Vs)")


def im_pi_tuning(params, T_s: float) -> PITuning:
    """Symmetric-optimum PI tuning of the IM current loop (text near Fig. 4.17, section 2.7).

    ``V_R = σ L_s / (4 T_s)`` on both axes, ``T_n = 8 T_s``: :meth:`PITuning.symmetric_optimum` with
    the transient inductance σL_s, the current loop's inductance in (2.23)/(2.24).
    """
    c = im_constants(params)
    return PITuning.symmetric_optimum(c.sigma_Ls, c.sigma_Ls, T_s)


class IMDeadbeatCurrentController(DeadbeatController):
    """Deadbeat current controller in the rotor-flux frame, model (4.9)–(4.11).

    A :class:`DeadbeatController` (estimator, delay compensation, mixed q, saturation 3.1.3,
    governor, timing: all inherited) whose model function ``f`` is (4.10) with the slip terms; see
    the module docstring. Call :meth:`set_flux` with Ψ̂_rd before each :meth:`output`/:meth:`step`;
    ``omega_el`` of the base class methods is ``n_p ω_M`` (rad/s).

    Parameters
    ----------
    params : params-like
        The controller's model parameters (``R_s, R_r, L_s, L_r, L_m, n_p``).
    T_s : float
        Sampling period (s).
    u_limit : float or tuple of float
        Half-widths ``(U_d, U_q)`` of the dq voltage rectangle (V).
    q, T_LP, estimator, delay_compensation, governor
        As :class:`DeadbeatController`; here ``q`` defaults to 0.5 and ``T_LP`` to ``3 T_s``.
    psi_min : float
        Floor for Ψ_rd in the slip terms (Vs), against the singularity at zero flux.
    """

    def __init__(self, params, T_s: float, u_limit, q=0.5, T_LP=_T_LP_DEFAULT,
                 estimator: bool = True, delay_compensation: bool = True, governor: bool = True,
                 psi_min: float = 0.05):
        c = im_constants(params)
        if isinstance(u_limit, (int, float)) and not isinstance(u_limit, bool):
            u_limit = (float(u_limit), float(u_limit))
        super().__init__(c.sigma_Ls, c.sigma_Ls, c.R_sigma, T_s, u_limit, q=q,
                         T_LP=_t_lp(T_LP, T_s), estimator=estimator,
                         delay_compensation=delay_compensation, governor=governor)
        if not (psi_min > 0 and math.isfinite(psi_min)):
            raise ValueError(f"psi_min: need a finite flux > 0 (Vs), got {psi_min!r}")
        self.consts = c
        self.psi_min = float(psi_min)
        self._ag = 1.0 - self.T_s * c.gamma           # 1 - T_s γ
        self._slip_TetaLm = self.T_s * c.eta * c.L_m  # T_s η L_m
        self.set_flux(1.0)

    def set_flux(self, psi_rd: float) -> None:
        """Flux magnitude Ψ_rd (Vs) for ``f`` of the next period (floored at ``psi_min``)."""
        self.psi_rd = max(float(psi_rd), self.psi_min)
        self._s = self._slip_TetaLm / self.psi_rd

    def _f(self, i_d: float, i_q: float, w: float) -> tuple[float, float]:
        # (4.10); w = n_p ω_M
        ag, T, s = self._ag, self.T_s, self._s
        return (ag * i_d + T * w * i_q + s * i_q * i_q,
                ag * i_q - T * w * i_d - s * i_d * i_q)

    def frame_speed(self, i_sq: float, omega_m: float) -> float:
        """Flux-frame speed ``ω_s = n_p ω_M + η L_m i_sq / Ψ_rd`` (2.26) (rad/s) with the set
        Ψ_rd."""
        c = self.consts
        return c.n_p * float(omega_m) + c.eta * c.L_m * float(i_sq) / self.psi_rd


class IMDeadbeatFluxController:
    """Deadbeat rotor-flux controller (4.12)–(4.14) giving the reference i*_sd; see module
    docstring.

    Parameters
    ----------
    params : params-like
        Model parameters (η = R_r/L_r and L_m are used).
    T_s : float
        Sampling period (s).
    i_sd_limit : float or tuple of float
        Limit of i*_sd (A): ``I`` for ``[-I, I]`` or ``(lo, hi)``.
    T_LP : float or None
        Low-pass time constant of (4.14) (s), default ``3 T_s``; None or 0: α = 1.
    estimator : bool
        Use the estimator (4.14); False: ``ê ≡ 0``.
    delay_compensation : bool
        True (default): account for the current loop's delay (prediction with ``i_sd[k+1|k]``,
        two-calls-old controller part in (4.14)); False: the seed's literal (4.13)/(4.14).
    """

    SIGNALS = ("i_sd_ref", "i_sd_r", "e_hat", "psi_pred")

    def __init__(self, params, T_s: float, i_sd_limit, T_LP=_T_LP_DEFAULT,
                 estimator: bool = True, delay_compensation: bool = True):
        c = im_constants(params)
        if not (T_s > 0 and math.isfinite(T_s)):
            raise ValueError(f"T_s: need a finite period > 0 (s), got {T_s!r}")
        if isinstance(i_sd_limit, (int, float)) and not isinstance(i_sd_limit, bool):
            lo, hi = -float(i_sd_limit), float(i_sd_limit)
        else:
            lo, hi = _pair(i_sd_limit)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"i_sd_limit: need I > 0 or finite lo < hi (A), got {i_sd_limit!r}")
        T_LP = _t_lp(T_LP, T_s)
        T_LP = 0.0 if T_LP is None else float(T_LP)
        if not (math.isfinite(T_LP) and T_LP >= 0):
            raise ValueError(f"T_LP: must be None or a finite time >= 0 (s), got {T_LP!r}")
        self.T_s = float(T_s)
        self.i_sd_limit = (lo, hi)
        self.T_LP = T_LP
        self.estimator = bool(estimator)
        self.delay_compensation = bool(delay_compensation)
        self.alpha = self.T_s / (self.T_s + T_LP) if self.estimator else 0.0
        self.a = 1.0 - self.T_s * c.eta          # (4.12)
        self.b = self.T_s * c.eta * c.L_m
        self.reset()

    def reset(self) -> None:
        self._e = 0.0
        self._psi1 = None            # Ψ_rd of the previous call
        self._iR = [0.0, 0.0]        # controller parts of the last two calls, newest last
        self._calls = 0              # calls since reset (the estimator needs the compared i_sd,R)
        self._sig = {k: 0.0 for k in self.SIGNALS}

    def flux_start(self, psi_rd: float, i_sd_next: float | None = None) -> float:
        """The flux (Vs) the law (4.13) of :meth:`step` is applied to: the last one the new i*_sd
        cannot change, so the reference Ψ*_rd is reached one period after it. Delay
        compensation: ``Ψ_p = a Ψ̂_rd[k+1|k] + b i_sd[k+1|k]`` (Ψ_rd[k+2]); literal:
        Ψ̂_rd[k+1|k]."""
        if not self.delay_compensation:
            return float(psi_rd)
        if i_sd_next is None:
            raise ValueError("delay_compensation=True needs i_sd_next (A)")
        return self.a * float(psi_rd) + self.b * float(i_sd_next)

    def step(self, psi_rd: float, psi_rd_ref: float, i_sd_next: float | None = None) -> float:
        """i*_sd[k] (A) from Ψ̂_rd[k+1|k] (Vs, the observer's prediction) and Ψ*_rd (Vs).

        ``i_sd_next`` is the d current expected at ``t_{k+1}`` (A), e.g. the current controller's
        prediction ``i[k+1|k]``; required with ``delay_compensation=True``, ignored otherwise.
        """
        a, b = self.a, self.b
        lo, hi = self.i_sd_limit
        psi = float(psi_rd)
        psi_p = self.flux_start(psi, i_sd_next)
        if self.delay_compensation:
            old, lag = self._iR[0], 2  # issued two calls ago: its current is in Ψ[k+1] - aΨ[k]
        else:
            old, lag = self._iR[1], 1  # (4.14) as printed: the previous call's
        e = self._e
        if self.estimator and self._calls >= lag:
            e += self.alpha * (old - (psi - a * self._psi1) / b)                     # (4.14)
        e = _clip(e, lo, hi)
        i_r = (float(psi_rd_ref) - a * psi_p) / b                                     # (4.13)
        i_r = _clip(i_r, lo - e, hi - e)
        i_ref = i_r + e
        self._e = e
        self._psi1 = psi
        self._iR = [self._iR[1], i_r]
        self._calls += 1
        self._sig.update(i_sd_ref=i_ref, i_sd_r=i_r, e_hat=e, psi_pred=psi_p)
        return i_ref

    def signals(self) -> dict[str, float]:
        """``i_sd_ref`` i*_sd, ``i_sd_r`` its controller part, ``e_hat`` ê of (4.14) (A),
        ``psi_pred`` the flux (4.13) was applied to (Vs)."""
        return dict(self._sig)


class IMFieldOrientedController:
    """Field-oriented IM controller: flux observer, deadbeat current control, optional deadbeat flux
    control (seed 4.2.3). See the module docstring for one call and the angle convention.

    Parameters
    ----------
    params : params-like
        The controller's model parameters (``R_s, R_r, L_s, L_r, L_m, n_p``).
    T_s : float
        Sampling period (s).
    u_limit : float or tuple of float
        dq voltage rectangle ``(U_d, U_q)`` (V) of the deadbeat saturation 3.1.3.
    q : float or tuple of float
        Mixed feedback weight (3.40), default 0.5 (seed's IM tuning); 1 = conventional deadbeat.
    T_LP : float or None
        Current estimator low-pass (s), default ``3 T_s``.
    xi : float
        Observer feedback ξ of (4.5)–(4.8), default 4.
    flux_control : bool
        True: i*_sd from :class:`IMDeadbeatFluxController` (``psi_r_ref`` needed at every call);
        False: i*_sd from ``i_sd_ref`` or ``psi_r_ref / L_m``.
    i_sd_limit : float or tuple of float
        i*_sd limit of the flux controller (A), ``I`` for ``[-I, I]`` or ``(lo, hi)``; default
        ``(0, 7)``, the rated peak current of Table B.2 (flux decreases then with the rotor time
        constant).
    i_sq_limit : float or None
        |i*_sq| limit (A) after the torque conversion (2.27), as the seed's bench limits both
        current axes (Fig. 6.9); None: unlimited.
    flux_T_LP, flux_estimator, flux_delay_compensation
        :class:`IMDeadbeatFluxController` options.
    estimator, delay_compensation, governor
        :class:`DeadbeatController` options.
    angle_advance : float
        Angle of the dq→αβ transform, in periods from ``t_k`` (1.5: middle of the application
        interval; the observer's prediction covers the first period).
    psi_min : float
        Flux floor (Vs) for the slip terms and the torque→current conversion.
    psi_r_ab0 : array_like
        Initial observer flux (Vs).
    current_params : params-like or None
        Model of the current controller only (default ``params``), e.g. with an overestimated
        σL_s: the dynamic-gain error the seed attributes to saturation (Fig. 4.16).
    """

    SIGNALS = ("psi_r_ab_est", "psi_rd_est", "theta_psi", "theta_u", "omega_s", "i_s_dq",
               "i_s_dq_ref", "i_s_dq_ref_gov", "i_pred", "i_fb", "u_r", "e_hat", "u_s_dq",
               "u_s_ab", "i_s_ab_est", "tau_est", "e_flux_hat", "psi_flux_pred")

    def __init__(self, params, T_s: float, u_limit, q=0.5, T_LP=_T_LP_DEFAULT, xi: float = 4.0,
                 flux_control: bool = True, i_sd_limit=None, flux_T_LP=_T_LP_DEFAULT,
                 flux_estimator: bool = True, flux_delay_compensation: bool = True,
                 estimator: bool = True, delay_compensation: bool = True, governor: bool = True,
                 angle_advance: float = 1.5, psi_min: float = 0.05, psi_r_ab0=(0.0, 0.0),
                 current_params=None, i_sq_limit=None):
        self.consts = im_constants(params)
        if i_sq_limit is not None and not (math.isfinite(i_sq_limit) and i_sq_limit > 0.0):
            raise ValueError(f"i_sq_limit: need a finite I > 0 (A) or None, got {i_sq_limit!r}")
        self.i_sq_limit = None if i_sq_limit is None else float(i_sq_limit)
        self.T_s = float(T_s)
        self.observer = RotorFluxObserver(params, T_s, xi=xi, psi_r_ab0=psi_r_ab0)
        self.current = IMDeadbeatCurrentController(current_params or params, T_s, u_limit, q=q,
                                                   T_LP=T_LP,
                                                   estimator=estimator,
                                                   delay_compensation=delay_compensation,
                                                   governor=governor, psi_min=psi_min)
        self.flux_control = bool(flux_control)
        if i_sd_limit is None:
            i_sd_limit = (0.0, 7.0)
        self.flux = (IMDeadbeatFluxController(params, T_s, i_sd_limit, T_LP=flux_T_LP,
                                              estimator=flux_estimator,
                                              delay_compensation=flux_delay_compensation)
                     if self.flux_control else None)
        if not math.isfinite(angle_advance):
            raise ValueError(f"angle_advance: must be finite, got {angle_advance!r}")
        self.angle_advance = float(angle_advance)
        self._psi_r_ab0 = _pair(psi_r_ab0)
        self.reset()

    def reset(self) -> None:
        """Back to rest (observer at ``psi_r_ab0``, zero voltage before the first call)."""
        self.observer.reset(self._psi_r_ab0)
        self.current.reset()
        if self.flux is not None:
            self.flux.reset()
        self._u_ab = (0.0, 0.0)      # u[k]: applied over [t_k, t_{k+1}) at the next call
        self._theta_u = 0.0          # the angle u[k] was made with
        self._cc_pending = False
        self._sig = {k: (0.0, 0.0) for k in self.SIGNALS}

    def apply(self, u_s_ab_applied) -> None:
        """The voltage actually applied over ``[t_{k+1}, t_{k+2})`` (V, αβ), if it differs from the
        last :meth:`step` output (inverter limit); used by the observer and the current
        controller's state at the next call. Without this call the output is taken as applied."""
        self._u_ab = _pair(u_s_ab_applied)

    def step(self, i_s_ab_meas, theta_m: float, omega_m: float, psi_r_ref: float | None = None,
             tau_ref: float | None = None, i_sq_ref: float | None = None,
             i_sd_ref: float | None = None) -> np.ndarray:
        """One period at ``t_k``: ``u[k+1]`` (V, αβ) for ``[t_{k+1}, t_{k+2})``.

        Parameters
        ----------
        i_s_ab_meas : array_like
            Stator current ``i[k]`` sampled at ``t_k`` (A, αβ).
        theta_m : float
            Mechanical angle (rad); not used (see module docstring).
        omega_m : float
            Mechanical speed ω_M at ``t_k`` (rad/s).
        psi_r_ref : float or callable, optional
            Rotor-flux reference Ψ*_rd (Vs); required with ``flux_control=True``. A callable
            ``psi_r_ref(ψ_start) -> Ψ*_rd`` (flux control only) is called once with
            :meth:`IMDeadbeatFluxController.flux_start`, the flux one period before the one
            Ψ*_rd sets: a trajectory generator (Fig. 6.4) starts there and returns its value one
            period ahead, so that the flux loop's delay does not split the closed loop into
            interleaved ones (see the module docstring).
        tau_ref, i_sq_ref : float, optional
            Torque (N·m, by (2.27) with Ψ̂_rd) or q current (A) reference; at most one; neither: 0.
        i_sd_ref : float, optional
            d current reference (A), only with ``flux_control=False`` (else ``psi_r_ref / L_m``).
        """
        c, T = self.consts, self.T_s
        cc = self.current
        w_m = float(omega_m)
        w_el = c.n_p * w_m
        # 0. the voltage applied over [t_k, t_{k+1}) updates the current controller's state
        u_prev = self._u_ab
        if self._cc_pending:
            cc.update(_rot(u_prev, -self._theta_u))
        # 1.–2. measured current in the flux frame of t_k; observer ψ̃[k+1|k]
        i_ab, i_dq, (pa, pb), psi_rd, rho_1 = _observe(self.observer, i_s_ab_meas, u_prev, w_m)
        cc.set_flux(psi_rd)
        # 3. references (Ψ_rd floored in the torque conversion)
        r_q = _i_sq_ref(c, tau_ref, i_sq_ref, cc.psi_rd)
        if self.i_sq_limit is not None:
            r_q = _clip(r_q, -self.i_sq_limit, self.i_sq_limit)
        cc.output(i_dq, (0.0, r_q), w_el)       # state-free; for i[k+1|k] (2.29), step 2 of it
        i_pred = cc.signals()["i_pred"]
        if self.flux_control:
            if psi_r_ref is None:
                raise ValueError("flux_control=True needs psi_r_ref (Vs)")
            if i_sd_ref is not None:
                raise ValueError("i_sd_ref is not used with flux_control=True")
            if callable(psi_r_ref):  # a trajectory started at the flux (4.13) is applied to
                psi_r_ref = float(psi_r_ref(self.flux.flux_start(psi_rd, float(i_pred[0]))))
            r_d = self.flux.step(psi_rd, psi_r_ref, float(i_pred[0]))
        else:
            r_d = _i_sd_ref(c, psi_r_ref, i_sd_ref)
        # 4. current control in the flux frame
        u_dq = cc.output(i_dq, (r_d, r_q), w_el)
        self._cc_pending = True
        # 5. dq -> αβ at the mid-interval flux angle
        w_s = cc.frame_speed(float(i_pred[1]), w_m)
        theta_u = rho_1 + (self.angle_advance - 1.0) * w_s * T
        u_ab = _rot(_pair(u_dq), theta_u)
        self._u_ab, self._theta_u = u_ab, theta_u
        # signals
        s = cc.signals()
        sig = self._sig
        sig.update(psi_r_ab_est=(pa, pb), psi_rd_est=psi_rd, theta_psi=rho_1, theta_u=theta_u,
                   omega_s=w_s, i_s_dq=i_dq, i_s_dq_ref=(r_d, r_q),
                   i_s_dq_ref_gov=tuple(s["i_ref_gov"]), i_pred=tuple(s["i_pred"]),
                   i_fb=tuple(s["i_fb"]), u_r=tuple(s["u_r"]), e_hat=tuple(s["e_hat"]),
                   u_s_dq=_pair(u_dq), u_s_ab=u_ab,
                   i_s_ab_est=tuple(self.observer.i_s_ab_est.tolist()),
                   tau_est=c.torque(self.observer.psi_r_ab_prev, i_ab))
        if self.flux is not None:
            fs = self.flux.signals()
            sig.update(e_flux_hat=fs["e_hat"], psi_flux_pred=fs["psi_pred"])
        return np.array(u_ab)

    def signals(self) -> dict[str, np.ndarray | float]:
        """Signals of the last :meth:`step` (arrays are copies):

        ``psi_r_ab_est`` ψ̃[k+1|k] (Vs, αβ), ``psi_rd_est`` its magnitude, ``theta_psi`` its angle
        ρ[k+1] (rad), ``theta_u`` the dq→αβ angle of the output, ``omega_s`` the frame speed used
        for it (rad/s), ``i_s_dq`` the measured i[k] in the flux frame of t_k, ``i_s_dq_ref``
        (i*_sd, i*_sq) given to the current controller,
        ``i_s_dq_ref_gov``/``i_pred``/``i_fb``/``u_r``/``e_hat`` the :class:`DeadbeatController`
        signals (dq), ``u_s_dq``/``u_s_ab`` the output, ``i_s_ab_est`` the observer's ĩ[k+1|k],
        ``tau_est`` (2.20) from ψ̃[k|k-1] and i[k] (N·m), ``e_flux_hat`` ê of (4.14) (A),
        ``psi_flux_pred`` the flux (4.13) was applied to (Vs).
        """
        return {k: (np.array(v) if isinstance(v, tuple) else float(v))
                for k, v in self._sig.items()}


class IMPIController:
    """PI baseline in the observed rotor-flux frame (Fig. 4.17 a): the observer and timing of
    :class:`IMFieldOrientedController`, with :class:`PICurrentController` tuned by
    :func:`im_pi_tuning` (``V_R = σL_s/(4T_s)``, ``T_n = 8T_s``, plant ``σL_s``, ``R = σL_s γ``, no
    decoupling) in place of the deadbeat; ``i*_sd = psi_r_ref / L_m`` (steady state of (2.25)) or
    ``i_sd_ref``, ``i*_sq`` from ``tau_ref`` by (2.27) with Ψ̂_rd or ``i_sq_ref``. Same ``step``
    and :meth:`signals` keys as the deadbeat's where they exist (``psi_r_ab_est``, ``psi_rd_est``,
    ``theta_psi``, ``theta_u``, ``i_s_dq``, ``i_s_dq_ref``, ``u_s_dq``, ``u_s_ab``).
    """

    def __init__(self, params, T_s: float, u_max: float, xi: float = 4.0,
                 angle_advance: float = 1.5, psi_min: float = 0.05, psi_r_ab0=(0.0, 0.0)):
        self.consts = c = im_constants(params)
        self.T_s = float(T_s)
        self.observer = RotorFluxObserver(params, T_s, xi=xi, psi_r_ab0=psi_r_ab0)
        self.pi = PICurrentController(c.sigma_Ls, c.sigma_Ls, c.sigma_Ls * c.gamma, 0.0, T_s,
                                      u_max, tuning=im_pi_tuning(params, T_s))
        self.angle_advance = float(angle_advance)
        self.psi_min = float(psi_min)
        self._u_ab = (0.0, 0.0)
        self._sig: dict = {}

    def step(self, i_s_ab_meas, theta_m: float, omega_m: float, psi_r_ref: float | None = None,
             tau_ref: float | None = None, i_sq_ref: float | None = None,
             i_sd_ref: float | None = None) -> np.ndarray:
        """One period at ``t_k``: ``u[k+1]`` (V, αβ); arguments as
        :meth:`IMFieldOrientedController.step` (no flux control)."""
        c, T = self.consts, self.T_s
        w_m = float(omega_m)
        i_ab, i_dq, (pa, pb), psi_rd, rho_1 = _observe(self.observer, i_s_ab_meas, self._u_ab,
                                                       w_m)
        psi_f = max(psi_rd, self.psi_min)
        r_q = _i_sq_ref(c, tau_ref, i_sq_ref, psi_f)
        r_d = _i_sd_ref(c, psi_r_ref, i_sd_ref)
        u_dq = tuple(self.pi.step(i_dq, (r_d, r_q), c.n_p * w_m).tolist())
        w_s = c.n_p * w_m + c.eta * c.L_m * r_q / psi_f  # (2.26) with the reference i_sq
        theta_u = rho_1 + (self.angle_advance - 1.0) * w_s * T
        u_ab = _rot(u_dq, theta_u)
        self._u_ab = u_ab
        self._sig = {"psi_r_ab_est": (pa, pb), "psi_rd_est": psi_rd, "theta_psi": rho_1,
                     "theta_u": theta_u, "i_s_dq": i_dq, "i_s_dq_ref": (r_d, r_q),
                     "u_s_dq": u_dq, "u_s_ab": u_ab}
        return np.array(u_ab)

    def signals(self) -> dict[str, np.ndarray | float]:
        """Signals of the last :meth:`step` (see the class docstring)."""
        return {k: (np.array(v) if isinstance(v, tuple) else float(v))
                for k, v in self._sig.items()}
