"""Synchronous reluctance machine (SynRM) plant with saturation and cross-saturation.

Seed context (dissertation, section 4.2.2): the SynRM of the test bench has "very strong saturation
effects, and additionally, magnetic cross-coupling effects" (Fig. 4.14) and "quite strong flux
harmonics, as the stator is originally from a norm induction motor". The deadbeat controller uses
the linear PMSM model (2.7)–(2.9) with ``psi_pm = 0``: L_q was identified at ``i_sd = 0`` from a
step of ``i_sq`` from 0 to 0.1 A (the unsaturated, small-signal inductance), "then halved to somehow
account for the saturation": ``L_d = 350 mH``, ``L_q = 280 mH`` (:data:`SEED_LINEAR_L_D`,
:data:`SEED_LINEAR_L_Q`; :meth:`SynRMParams.linear_model`). The seed gives no rating, pole-pair
number or resistance of this machine (it is not in Appendix B), so this module models a *plausible*
machine that reproduces what the text says, and every number below that is not a quote is an
assumption.

Flux model
----------
Current as an explicit function of the flux linkage, the algebraic power-function model of
M. Hinkkanen, P. Pescetto, E. Mölsä, S. E. Saarakkala, G. Pellegrino, R. Bojoi, "Sensorless
self-commissioning of synchronous reluctance motors at standstill without rotor locking", IEEE
Trans. Ind. Appl. 53(3), 2017 (peak-valued, rotor frame)::

    i_d = (a_d0 + a_dd |psi_d|^S + a_dq/(V+2) |psi_d|^U |psi_q|^(V+2)) psi_d
    i_q = (a_q0 + a_qq |psi_q|^T + a_dq/(U+2) |psi_d|^(U+2) |psi_q|^V) psi_q

It is the gradient ``i = grad W~(psi)`` of ::

    W~(psi) = a_d0 psi_d^2/2 + a_dd |psi_d|^(S+2)/(S+2) + a_q0 psi_q^2/2 + a_qq |psi_q|^(T+2)/(T+2)
              + a_dq/((U+2)(V+2)) |psi_d|^(U+2) |psi_q|^(V+2),

so the magnetic energy is ``W = 1.5 W~`` (amplitude-invariant transform), the incremental inverse
inductance ``d i/d psi`` is the (symmetric) Hessian of ``W~`` — cross-saturation is reciprocal by
construction — and the flux-state ODE needs no inversion. ``a_d0 = 1/L_d0``, ``a_q0 = 1/L_q0`` are
the unsaturated inverse inductances.

Default machine (:data:`SEED_SYNRM`) — assumptions, chosen to reproduce the seed's statements:

- unsaturated inductances twice the controller model (the seed halved the identified values):
  ``a_d0 = 1.43 A/Vs`` (L_d0 = 699 mH), ``a_q0 = 1.79 A/Vs`` (L_q0 = 559 mH);
- d axis (main-path iron, knee near 0.6 Vs): ``a_dd = 4.25 A/Vs^5``, ``S = 4``;
- q axis (rib bridges saturate early: the high inductance exists only around zero current, which is
  what the 0 -> 0.1 A identification step saw): ``a_qq = 32.2 A/Vs^3``, ``T = 2``;
- cross-saturation ``a_dq = 11.0 A/Vs^4``, ``U = 1``, ``V = 0`` (Hinkkanen et al.'s exponents; at
  ``(1, sqrt(3)) A`` the d flux is 8 % below its value at ``i_q = 0`` and the incremental
  off-diagonal inductance is -0.023 H, 27 % of the q-axis one);
- ``S = 2U + 2`` and ``T = 2V + 2`` match the degrees of the Hessian's terms, so it is positive
  definite for *all* ``psi`` when ``a_dq^2 < 22.5 a_dd a_qq`` (here ``H_dq^2 <= 0.06 H_dd H_qq``):
  ``current`` is a bijection and :meth:`SynRMParams.flux` (damped Newton on the convex potential
  ``W~(psi) - i·psi``) converges from any start. The model is a polynomial in ``psi`` except
  ``|psi_d| psi_d`` (U = 1): C¹, not C², across ``psi_d = 0`` (RK4 stays accurate, see the tests);
- calibrated against the seed's closed-loop results: with the project's
  :class:`~drive_ros.core.control.deadbeat.DeadbeatController` on a linear plant whose inductance is
  ``1/r`` of the model's, the seed's tuning ``q = 0.25`` (d) / ``0.125`` (q), ``T_LP = 6 T_s``
  stays stable up to ``r ≈ 3.2`` (d) / ``4.2`` (q), the PMSM tuning ``q = 0.5, T_LP = 3 T_s`` up to
  ``r ≈ 2.1``, conventional deadbeat (``q = 1``) up to ``r ≈ 1.8``. The seed runs the SynRM
  "reliable ... over the complete current range" only with its tuning, so the incremental
  inductances stay above 0.35/3.2 H and 0.28/4.2 H up to rated current while ``r`` exceeds 2.1
  somewhere: here ``r = 2.7`` on d at ``i_d = 2 A`` and ``r = 3.3`` on q at rated MTPA (with this
  plant the seed tuning settles at (1, sqrt(3)) A and at ``i_d = 2 A``, q = 0.5 and q = 1 end in
  voltage-limited oscillation there);
- ``n_p = 2`` (four-pole induction-motor stator), ``R_s = 12 Ω``, rated speed 1500 rpm (50 Hz),
  ``u_rated = 326.6 V`` (400 V line-to-line rms, phase peak);
- rated current 2 A (peak): the seed premagnetizes to ``i_sd = 1 A`` and then raises the torque to
  rated "by adjusting an optimal current angle of 60°" (Fig. 4.15 c/d), i.e. ``i_q = sqrt(3) A`` at
  ``|i| = 2 A``. With these coefficients the MTPA angle at 2 A is 59.6° (53.7° at 1 A, 62.9° at
  3 A), and the torque at ``(1, sqrt(3)) A`` is 1.67 N·m = ``tau_rated``.

Resulting inductances (H; incremental = ``(d i/d psi)^-1``, secant = ``psi_x / i_x``, on an axis
without current its limit; controller model L_d = 0.35, L_q = 0.28):

=====================  ==================  ===============  =========================
``(i_d, i_q)`` (A)     ``psi`` (Vs)        secant d, q      incremental dd, qq (dq)
=====================  ==================  ===============  =========================
(0.1, 0)               (0.070, 0)          0.699, 0.558     0.699, 0.558
(0, 0.1)               (0, 0.053)          0.699, 0.532     0.699, 0.485
(1, 0) premagnetized   (0.550, 0)          0.550, 0.417     0.296, 0.417
(2, 0) "saturated"     (0.740, 0)          0.370, 0.305     0.128, 0.305
(2, 0.5)               (0.733, 0.132)      0.367, 0.264     0.132, 0.207 (-0.021)
(0, 1.732)             (0, 0.329)          0.699, 0.190     0.699, 0.082
(1, 1.732) rated MTPA  (0.504, 0.316)      0.504, 0.183     0.304, 0.086 (-0.023)
=====================  ==================  ===============  =========================

So at rated current the linear model is off by a factor 3.3 in the q-axis incremental inductance
(the controller's dynamic gain) and 1.5 in the q-axis secant inductance; in the saturated test point
of Fig. 4.15 a/b (``i_sd = 2 A``) the d-axis incremental inductance is 0.128 H, 0.37 of 350 mH and
0.18 of its unsaturated value.

Flux harmonics
--------------
A :class:`~drive_ros.core.params.FluxHarmonic` adds the rotor-position-dependent flux
``psi_h(theta_el) = [a cos(h theta_el + phi), b sin(h theta_el + phi)]`` to the linked flux, as in
the PMSM: ``psi = psi_i + psi_h(theta_el)`` with ``i = current(psi_i)``. The torque is
``1.5 n_p (psi_d i_q - psi_q i_d)`` with the total flux, exactly as in
:meth:`PMSMParams.torque <drive_ros.core.params.PMSMParams.torque>`; like there, the power
``1.5 i·d psi_h/dt`` taken by the harmonic flux is not part of that torque (it is booked separately
in :attr:`SynRMPlant.energy`).

Plant
-----
State: total stator flux linkage in rotor coordinates ``psi_dq`` (and ``theta_m``, ``omega_m``)::

    d psi_dq/dt = u_dq - R_s i_dq - omega_el J psi_dq,     i_dq = current(psi_dq - psi_h(theta_el)),

which is (2.6) ``u_ab = R_s i_ab + d psi_ab/dt`` rotated into the rotor frame. Classical RK4
(:func:`drive_ros.core.integrate.rk4`, the four energy integrals as its quadratures), split
at the mechanical profile's breakpoints, ``n`` equal substeps with ``omega_el h <= 0.005``,
``R_s lambda_max(d i/d psi) h <= 0.005``, ``order omega_el h <= 0.04`` and a flux change per substep
``|d psi/dt| h <= 4 mVs`` (bounds from the state at the segment start, with margin 1.25). Against
solve_ivp (DOP853, rtol 1e-10) the current error is a few 1e-11 A over 320 periods
(test/test_synrm.py).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .integrate import rk4
from .mechanics import finite_pair, held_voltage, rk4_substeps, start_plant, step_pieces
from .params import FluxHarmonic, PMSMParams, _finite, _require
from .transforms import dq_to_abc

SEED_LINEAR_L_D = 0.350  # H, the seed's controller model of the SynRM (section 4.2.2)
SEED_LINEAR_L_Q = 0.280  # H
RPM = 2.0 * math.pi / 60.0

_RK4_H_FUND = 0.005  # max omega_el * h and R_s * lambda_max(di/dpsi) * h of an RK4 substep
_RK4_H_HARM = 0.04  # max order * omega_el * h (harmonic terms are small)
_RK4_DPSI = 4e-3  # max flux change (Vs) per substep: keeps the polynomial i(psi) resolved
_MARGIN = 1.25  # on the start-of-segment bounds (the state moves during the segment)
_RK4 = rk4(4, 4)  # (psi_d, psi_q, theta_m, omega_m) and the four energies of SynRMPlant.energy


@dataclass(frozen=True)
class SynRMParams:
    """SynRM parameters (SI, peak values); the defaults are the assumed seed machine (see module
    docstring: nothing here is given in the seed except the behaviour it describes).

    ============  ==============================================  ===========  =========
    field         quantity                                        unit         default
    ============  ==============================================  ===========  =========
    R_s           stator resistance                               Ω            12.0
    n_p           pole pairs                                      –            2
    a_d0          unsaturated inverse d inductance 1/L_d0         A/Vs         1.43
    a_dd, S       d-axis self-saturation                          A/Vs^(S+1)   4.25, 4
    a_q0          unsaturated inverse q inductance 1/L_q0         A/Vs         1.79
    a_qq, T       q-axis self-saturation                          A/Vs^(T+1)   32.2, 2
    a_dq, U, V    cross-saturation                                A/Vs^(U+V+3) 11.0, 1, 0
    i_rated       rated current (peak)                            A            2.0
    tau_rated     rated torque (MTPA at i_rated)                  N·m          1.67
    omega_rated   rated speed (mechanical)                        rad/s        1500 rpm
    u_rated       rated voltage (phase peak)                      V            326.6
    harmonics     dq flux harmonics                               –            ()
    ============  ==============================================  ===========  =========
    """

    R_s: float = 12.0
    n_p: int = 2
    a_d0: float = 1.43
    a_dd: float = 4.25
    S: float = 4.0
    a_q0: float = 1.79
    a_qq: float = 32.2
    T: float = 2.0
    a_dq: float = 11.0
    U: float = 1.0
    V: float = 0.0
    i_rated: float = 2.0
    tau_rated: float = 1.67
    omega_rated: float = 1500.0 * RPM
    u_rated: float = 326.6
    harmonics: tuple[FluxHarmonic, ...] = ()

    def __post_init__(self):
        for name in ("R_s", "a_d0", "a_q0", "i_rated", "tau_rated", "omega_rated", "u_rated"):
            v = getattr(self, name)
            _require(_finite(v) and v > 0, name, f"must be a finite number > 0, got {v!r}")
        for name in ("a_dd", "a_qq", "a_dq", "S", "T", "U", "V"):
            v = getattr(self, name)
            _require(_finite(v) and v >= 0, name, f"must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        _require(isinstance(self.n_p, numbers.Integral) and not isinstance(self.n_p, bool)
                 and self.n_p >= 1, "n_p", f"must be an integer >= 1, got {self.n_p!r}")
        object.__setattr__(self, "n_p", int(self.n_p))
        harmonics = tuple(self.harmonics)
        _require(all(isinstance(h, FluxHarmonic) for h in harmonics), "harmonics",
                 "must be a sequence of FluxHarmonic")
        object.__setattr__(self, "harmonics", harmonics)

    # --- magnetic model (all in terms of the current-dependent flux psi_i) -------------------

    def _current(self, x: float, y: float) -> tuple[float, float]:
        ax, ay = abs(x), abs(y)
        g_d = self.a_d0 + self.a_dd * ax ** self.S \
            + self.a_dq / (self.V + 2.0) * ax ** self.U * ay ** (self.V + 2.0)
        g_q = self.a_q0 + self.a_qq * ay ** self.T \
            + self.a_dq / (self.U + 2.0) * ax ** (self.U + 2.0) * ay ** self.V
        return g_d * x, g_q * y

    def _jacobian(self, x: float, y: float) -> tuple[float, float, float]:
        """``(di_d/dpsi_d, di_d/dpsi_q = di_q/dpsi_d, di_q/dpsi_q)`` (A/Vs)."""
        S, T, U, V = self.S, self.T, self.U, self.V
        ax, ay = abs(x), abs(y)
        g_dd = self.a_d0 + self.a_dd * (S + 1.0) * ax ** S \
            + self.a_dq * (U + 1.0) / (V + 2.0) * ax ** U * ay ** (V + 2.0)
        g_qq = self.a_q0 + self.a_qq * (T + 1.0) * ay ** T \
            + self.a_dq * (V + 1.0) / (U + 2.0) * ax ** (U + 2.0) * ay ** V
        g_dq = self.a_dq * ax ** U * x * ay ** V * y
        return g_dd, g_dq, g_qq

    def _energy(self, x: float, y: float) -> float:
        """``W~(psi)`` (the magnetic energy divided by 1.5)."""
        S, T, U, V = self.S, self.T, self.U, self.V
        ax, ay = abs(x), abs(y)
        return (0.5 * self.a_d0 * x * x + self.a_dd * ax ** (S + 2.0) / (S + 2.0)
                + 0.5 * self.a_q0 * y * y + self.a_qq * ay ** (T + 2.0) / (T + 2.0)
                + self.a_dq / ((U + 2.0) * (V + 2.0)) * ax ** (U + 2.0) * ay ** (V + 2.0))

    def current(self, psi_dq) -> np.ndarray:
        """Stator current ``i_dq`` (A) from the current-dependent flux linkage ``psi_dq`` (Vs)
        (the Hinkkanen et al. model; harmonics excluded), shape (2,)."""
        return np.array(self._current(float(psi_dq[0]), float(psi_dq[1])))

    def inverse_inductance(self, psi_dq) -> np.ndarray:
        """Incremental inverse inductance ``d i_dq / d psi_dq`` (1/H) at ``psi_dq``, (2, 2),
        symmetric (it is the Hessian of the energy function)."""
        g_dd, g_dq, g_qq = self._jacobian(float(psi_dq[0]), float(psi_dq[1]))
        return np.array([[g_dd, g_dq], [g_dq, g_qq]])

    def flux(self, i_dq, max_iter: int = 100) -> np.ndarray:
        """Current-dependent flux linkage ``psi_dq`` (Vs) with ``current(psi_dq) = i_dq``
        (to rounding: residual ``|r_d| + |r_q| <= 1e-13 (|i_d| + |i_q|)``, then two more
        Newton steps).

        Damped Newton on the strictly convex potential ``W~(psi) - i·psi`` (gradient:
        ``current(psi) - i``; Hessian: :meth:`inverse_inductance`), started from the per-axis
        self-saturation solution; Armijo backtracking far from the solution, full steps near it.
        Converges from any start when the Hessian is positive definite.

        Raises
        ------
        ValueError
            Non-finite input, or no convergence (Hessian not positive definite on the path).
        """
        i_d, i_q = float(i_dq[0]), float(i_dq[1])
        if not (math.isfinite(i_d) and math.isfinite(i_q)):
            raise ValueError("i_dq: must be two finite numbers (A)")
        x = _axis_flux(i_d, self.a_d0, self.a_dd, self.S)
        y = _axis_flux(i_q, self.a_q0, self.a_qq, self.T)
        scale = abs(i_d) + abs(i_q)
        polish = 0
        for _ in range(max_iter):
            c_d, c_q = self._current(x, y)
            r_d, r_q = c_d - i_d, c_q - i_q
            res = abs(r_d) + abs(r_q)
            if res <= 1e-13 * scale:
                polish += 1  # converged: two more full steps settle each axis to rounding
                if polish > 2 or res == 0.0:
                    return np.array([x, y])
            g_dd, g_dq, g_qq = self._jacobian(x, y)
            det = g_dd * g_qq - g_dq * g_dq
            if not (det > 0 and g_dd > 0):
                raise ValueError("flux: incremental inverse inductance not positive definite")
            s_d = -(g_qq * r_d - g_dq * r_q) / det
            s_q = -(g_dd * r_q - g_dq * r_d) / det
            t = 1.0
            if res > 1e-6 * scale:  # far: backtrack on the potential
                slope = r_d * s_d + r_q * s_q  # < 0: descent direction
                phi = self._energy(x, y) - i_d * x - i_q * y
                while t > 1e-12:
                    xn, yn = x + t * s_d, y + t * s_q
                    if self._energy(xn, yn) - i_d * xn - i_q * yn <= phi + 1e-4 * t * slope:
                        break
                    t *= 0.5
            x, y = x + t * s_d, y + t * s_q
        raise ValueError(f"flux: Newton did not converge for i_dq = ({i_d!r}, {i_q!r})")

    def magnetic_energy(self, psi_dq) -> float:
        """Magnetic field energy (J) stored at the current-dependent flux ``psi_dq`` (Vs):
        ``1.5 W~(psi)``, with ``W(0) = 0`` and ``dW = 1.5 i·d psi``."""
        return 1.5 * self._energy(float(psi_dq[0]), float(psi_dq[1]))

    def incremental_inductance(self, i_dq) -> np.ndarray:
        """Incremental (tangential, (2.33)) inductance matrix ``d psi_dq / d i_dq`` (H) at the
        current ``i_dq``, (2, 2), symmetric positive definite; off-diagonal: cross-saturation."""
        g_dd, g_dq, g_qq = self._jacobian(*self.flux(i_dq).tolist())
        det = g_dd * g_qq - g_dq * g_dq
        return np.array([[g_qq / det, -g_dq / det], [-g_dq / det, g_dd / det]])

    def secant_inductances(self, i_dq) -> tuple[float, float]:
        """Secant (static, (2.34)) inductances ``(psi_d / i_d, psi_q / i_q)`` (H) at ``i_dq``;
        on an axis with zero current, the limit (the model's inverse-inductance function)."""
        x, y = self.flux(i_dq).tolist()
        ax, ay = abs(x), abs(y)
        g_d = self.a_d0 + self.a_dd * ax ** self.S \
            + self.a_dq / (self.V + 2.0) * ax ** self.U * ay ** (self.V + 2.0)
        g_q = self.a_q0 + self.a_qq * ay ** self.T \
            + self.a_dq / (self.U + 2.0) * ax ** (self.U + 2.0) * ay ** self.V
        return 1.0 / g_d, 1.0 / g_q

    def harmonic_flux(self, theta_el: float) -> tuple[float, float]:
        """Rotor-position-dependent flux ``psi_h(theta_el)`` (Vs) of the harmonics."""
        h_d = h_q = 0.0
        for h in self.harmonics:
            arg = h.order * theta_el + h.phase
            h_d += h.psi_d * math.cos(arg)
            h_q += h.psi_q * math.sin(arg)
        return h_d, h_q

    def torque(self, i_dq, theta_el: float = 0.0) -> float:
        """Air-gap torque ``1.5 n_p (psi_d i_q - psi_q i_d)`` (N·m), psi the total flux
        (:meth:`flux` plus the harmonics at ``theta_el``), as :meth:`PMSMParams.torque`."""
        i_d, i_q = float(i_dq[0]), float(i_dq[1])
        x, y = self.flux((i_d, i_q)).tolist()
        h_d, h_q = self.harmonic_flux(theta_el)
        return 1.5 * self.n_p * ((x + h_d) * i_q - (y + h_q) * i_d)

    def mtpa_angle(self, i_abs: float) -> float:
        """Current angle from the d axis (rad) of maximum torque at current magnitude ``i_abs``
        (A, > 0), harmonics excluded (59.6° at 2 A for the defaults; the seed uses 60°)."""
        from scipy.optimize import minimize_scalar
        _require(_finite(i_abs) and i_abs > 0, "i_abs", "must be a finite number > 0")
        p = self if not self.harmonics else _no_harmonics(self)
        res = minimize_scalar(lambda a: -p.torque((i_abs * math.cos(a), i_abs * math.sin(a))),
                              bounds=(1e-3, 0.5 * math.pi - 1e-3), method="bounded",
                              options={"xatol": 1e-10})
        return float(res.x)

    def current_for_torque(self, tau: float, angle: float = math.radians(60.0)) -> np.ndarray:
        """Current ``i_dq`` (A) on the ray at ``angle`` (rad from the d axis, default the seed's
        60°) giving torque ``tau`` (N·m, harmonics excluded); negative ``tau``: ``i_q < 0``."""
        from scipy.optimize import brentq
        _require(_finite(tau), "tau", "must be a finite number")
        _require(_finite(angle) and 0 < angle < 0.5 * math.pi, "angle", "must be in (0, pi/2)")
        if tau == 0.0:
            return np.zeros(2)
        p = self if not self.harmonics else _no_harmonics(self)
        c, s = math.cos(angle), math.sin(angle)
        f = lambda m: p.torque((m * c, m * s)) - abs(tau)  # noqa: E731 (increasing in m)
        hi = self.i_rated
        while f(hi) < 0.0:
            hi *= 2.0
            if hi > 1e6:
                raise ValueError(f"tau: {tau!r} N·m not reachable at this angle")
        m = brentq(f, 0.0, hi, xtol=1e-14, rtol=1e-14)
        return np.array([m * c, math.copysign(m * s, tau)])

    def linear_model(self, L_d: float = SEED_LINEAR_L_D,
                     L_q: float = SEED_LINEAR_L_Q) -> PMSMParams:
        """The controller's linear model of this machine as :class:`PMSMParams` (``psi_pm = 0``,
        no harmonics, no iron loss); default the seed's ``L_d = 350 mH``, ``L_q = 280 mH``."""
        return PMSMParams(R_s=self.R_s, L_d=L_d, L_q=L_q, psi_pm=0.0, n_p=self.n_p, k_fe=0.0,
                          i_rated=self.i_rated, tau_rated=self.tau_rated,
                          omega_rated=self.omega_rated, u_rated=self.u_rated, harmonics=())


def _no_harmonics(p: SynRMParams) -> SynRMParams:
    from dataclasses import replace
    return replace(p, harmonics=())


def _axis_flux(i: float, a0: float, a: float, e: float) -> float:
    """Root of ``(a0 + a |psi|^e) psi = i`` (scalar Newton from above: monotone convergence)."""
    if i == 0.0:
        return 0.0
    m = abs(i)
    psi = m / a0
    if a > 0.0:
        psi = min(psi, (m / a) ** (1.0 / (e + 1.0)))
        for _ in range(200):
            f = (a0 + a * psi ** e) * psi - m
            if f <= 0.0:  # from above, f >= 0 until rounding
                break
            step = f / (a0 + a * (e + 1.0) * psi ** e)
            psi -= step
            if step <= 1e-15 * psi:
                break
    return math.copysign(psi, i)


SEED_SYNRM = SynRMParams()


def _lambda_max(g_dd: float, g_dq: float, g_qq: float) -> float:
    """Largest eigenvalue of the symmetric 2x2 matrix [[g_dd, g_dq], [g_dq, g_qq]]."""
    return 0.5 * (g_dd + g_qq) + math.hypot(0.5 * (g_dd - g_qq), g_dq)


def period_substeps(params: SynRMParams, T_s: float, w_el: float,
                    u_max: float) -> dict[str, float]:
    """RK4 sub-steps the step rule of :class:`SynRMPlant` needs over one period ``T_s`` (s) at the
    electrical speed ``w_el`` (rad/s) and a voltage of ``u_max`` (V), per term:
    ``"electrical"`` (R_s lambda_max(di/dpsi), the largest at zero flux and at rated current 0°,
    45°, 60° and 90° from the d axis), ``"rotation"`` (omega_el), ``"harmonics"`` (highest order
    times omega_el) and ``"flux"`` (|dpsi/dt| = u_max at zero current and flux).

    Raises ValueError if the flux of rated current cannot be found (:meth:`SynRMParams.flux`)."""
    lam = max(params.a_d0, params.a_q0)  # at zero flux
    for angle in (0.0, 0.25 * math.pi, math.pi / 3.0, 0.5 * math.pi):
        i = params.i_rated
        x, y = params.flux((i * math.cos(angle), i * math.sin(angle))).tolist()
        lam = max(lam, _lambda_max(*params._jacobian(x, y)))
    max_order = max([1] + [h.order for h in params.harmonics])
    k = _MARGIN * T_s
    return {"electrical": k * params.R_s * lam / _RK4_H_FUND,
            "rotation": k * w_el / _RK4_H_FUND,
            "harmonics": k * w_el * max_order / _RK4_H_HARM,
            "flux": k * u_max / _RK4_DPSI}


class SynRMPlant:
    """SynRM driven by a held voltage, one sampling period per :meth:`step` (the interface of
    :class:`~drive_ros.core.pmsm.PMSMPlant`).

    Parameters
    ----------
    params : SynRMParams
        Machine parameters (the plant's true magnetic model).
    T_s : float
        Sampling period (s); must be a whole number of ns.
    mechanics : ImposedSpeed or InertiaLoad
        Load drive in speed mode, or inertia with load torque (2.11).
    hold : {"ab", "dq"}
        ``"ab"``: the stationary-frame voltage is held over the period (PWM inverter);
        ``"dq"``: the rotor-frame voltage is held.
    i_dq0 : array_like, shape (2,)
        Initial current (A); the initial flux is ``params.flux(i_dq0)`` plus the harmonics.
    theta_m0 : float
        Initial mechanical angle (rad).
    omega_m0 : float or None
        Initial mechanical speed (rad/s); None: the imposed speed at t = 0, or 0 for an inertia.

    Attributes
    ----------
    t_ns : int
        Time of the state (ns), ``k * T_s``.
    psi_dq : numpy.ndarray, shape (2,)
        Total stator flux linkage in rotor coordinates (Vs), the integrator state.
    i_dq : numpy.ndarray, shape (2,)
        Stator current in rotor coordinates (A) (read-only, from the flux).
    theta_m, omega_m : float
        Mechanical angle (rad, unwrapped) and speed (rad/s).
    energy : dict
        Energies (J) since t = 0, integrated with the state: ``input`` ``∫1.5 u·i``, ``copper``
        ``∫1.5 R_s |i|^2``, ``mechanical`` ``∫tau omega_m``, ``harmonic`` ``∫1.5 i·dpsi_h/dt``;
        ``input = copper + mechanical + harmonic + ΔW`` with ``W`` :meth:`magnetic_energy`.
    """

    def __init__(self, params: SynRMParams, T_s: float, mechanics, hold: str = "ab",
                 i_dq0=(0.0, 0.0), theta_m0: float = 0.0, omega_m0: float | None = None):
        start_plant(self, params, SynRMParams, T_s, mechanics, theta_m0, omega_m0, hold)
        i0 = np.array(finite_pair(i_dq0, "i_dq0", "A"))
        self._n_p = params.n_p
        self._harm = tuple((h.order, h.psi_d, h.psi_q, h.phase) for h in params.harmonics)
        self._max_order = max([1] + [h[0] for h in self._harm])
        x, y = params.flux(i0).tolist()
        h_d, h_q = params.harmonic_flux(self._n_p * self.theta_m)
        self.psi_dq = np.array([x + h_d, y + h_q])
        self.energy = {"input": 0.0, "copper": 0.0, "mechanical": 0.0, "harmonic": 0.0}

    @property
    def theta_el(self) -> float:
        """Electrical angle ``n_p theta_m`` (rad), unwrapped."""
        return self._n_p * self.theta_m

    def _psi_i(self) -> tuple[float, float]:
        """Current-dependent flux ``psi_dq - psi_h(theta_el)`` (Vs)."""
        x, y = self.psi_dq.tolist()
        if self._harm:
            h_d, h_q = self.params.harmonic_flux(self._n_p * self.theta_m)
            x, y = x - h_d, y - h_q
        return x, y

    @property
    def i_dq(self) -> np.ndarray:
        """Stator current in rotor coordinates (A)."""
        return np.array(self.params._current(*self._psi_i()))

    def magnetic_energy(self) -> float:
        """Stored magnetic energy (J) of the present state, ``params.magnetic_energy`` of the
        current-dependent flux."""
        return self.params.magnetic_energy(self._psi_i())

    def step(self, u) -> None:
        """Advance exactly one period ``[t_k, t_k + T_s)`` with ``u`` held.

        Parameters
        ----------
        u : array_like, shape (2,)
            Held voltage (V): αβ for ``hold="ab"``, dq for ``hold="dq"``.
        """
        u = held_voltage(u)
        step_pieces(self, lambda ta, tb: self._rk4_segment(u, ta, tb))

    def analog(self) -> dict:
        """Analog signals at ``t_ns``: ``i_abc`` (3,) A, ``i_dq`` (2,) A, ``theta_m`` rad,
        ``omega_m`` rad/s, ``torque`` N·m (air-gap torque ``1.5 n_p psi x i``), ``psi_dq`` (2,) Vs
        (total stator flux linkage, rotor frame)."""
        th = self._n_p * self.theta_m
        p_d, p_q = self.psi_dq.tolist()
        i_d, i_q = self.params._current(*self._psi_i())
        return {
            "i_abc": dq_to_abc(i_d, i_q, th),
            "i_dq": np.array([i_d, i_q]),
            "theta_m": self.theta_m,
            "omega_m": self.omega_m,
            "torque": 1.5 * self._n_p * (p_d * i_q - p_q * i_d),
            "psi_dq": np.array([p_d, p_q]),
        }

    # --- RK4 ----------------------------------------------------------------------------------

    def _rk4_segment(self, u: tuple[float, float], ta: int, tb: int) -> None:
        p = self.params
        n_p, R = p.n_p, p.R_s
        a_d0, a_dd, S, a_q0, a_qq, T = p.a_d0, p.a_dd, p.S, p.a_q0, p.a_qq, p.T
        U, V, U2, V2 = p.U, p.V, p.U + 2.0, p.V + 2.0
        c_d, c_q = p.a_dq / V2, p.a_dq / U2
        harm = self._harm
        mech = self.mechanics
        imposed = mech.imposed
        u0, u1 = float(u[0]), float(u[1])
        hold_ab = self.hold == "ab"
        v_a, slope = mech.affine(ta, tb)  # imposed: speed; inertia: load torque
        if not imposed:
            J, fr = mech.J, mech.friction
        cos, sin = math.cos, math.sin

        def f(tau, p_d, p_q, th_m, om_m):
            """Derivatives of (psi_d, psi_q, theta_m, omega_m) and the four powers."""
            th = n_p * th_m
            w = n_p * om_m
            if hold_ab:
                c, s = cos(th), sin(th)
                u_d, u_q = c * u0 + s * u1, -s * u0 + c * u1
            else:
                u_d, u_q = u0, u1
            x, y = p_d, p_q
            if harm:
                dh_d = dh_q = 0.0
                for h, a, b, ph in harm:
                    ca, sa = cos(h * th + ph), sin(h * th + ph)
                    x -= a * ca
                    y -= b * sa
                    dh_d -= h * a * sa  # d psi_h / d theta_el
                    dh_q += h * b * ca
            ax, ay = abs(x), abs(y)
            i_d = (a_d0 + a_dd * ax ** S + c_d * ax ** U * ay ** V2) * x
            i_q = (a_q0 + a_qq * ay ** T + c_q * ax ** U2 * ay ** V) * y
            tq = 1.5 * n_p * (p_d * i_q - p_q * i_d)
            if imposed:
                dom = slope
            else:
                dom = (tq - (v_a + slope * tau) - fr * om_m) / J
            return (u_d - R * i_d + w * p_q, u_q - R * i_q - w * p_d, om_m, dom,
                    1.5 * (u_d * i_d + u_q * i_q), 1.5 * R * (i_d * i_d + i_q * i_q),
                    tq * om_m, 1.5 * w * (i_d * dh_d + i_q * dh_q) if harm else 0.0)

        T_seg = (tb - ta) * 1e-9
        e = self.energy
        p_d, p_q = self.psi_dq.tolist()
        th_m, om_m = self.theta_m, (v_a if imposed else self.omega_m)
        k1 = f(0.0, p_d, p_q, th_m, om_m)
        # substep bounds from the segment start, with margin
        w_el = n_p * (abs(om_m) + abs(k1[3]) * T_seg)
        g_dd, g_dq, g_qq = p._jacobian(*self._psi_i())
        lam = _lambda_max(g_dd, g_dq, g_qq)  # lambda_max(di/dpsi)
        dpsi = math.hypot(k1[0], k1[1]) + w_el * sum(h * (abs(a) + abs(b)) for h, a, b, _ in harm)
        n = rk4_substeps(_MARGIN * T_seg * max(w_el / _RK4_H_FUND,
                                               w_el * self._max_order / _RK4_H_HARM,
                                               R * lam / _RK4_H_FUND, dpsi / _RK4_DPSI))
        p_d, p_q, th_m, om_m, e_in, e_cu, e_me, e_h = _RK4(
            f, T_seg / n, n, 0.0, k1, p_d, p_q, th_m, om_m,
            e["input"], e["copper"], e["mechanical"], e["harmonic"])
        self.psi_dq = np.array([p_d, p_q])
        self.theta_m = th_m
        self.omega_m = om_m
        e["input"], e["copper"], e["mechanical"], e["harmonic"] = e_in, e_cu, e_me, e_h
