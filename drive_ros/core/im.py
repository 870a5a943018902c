"""Induction machine (squirrel cage): section 2.3 / Appendix C.2 model, optional saturation of
the main flux and (an assumption) of the leakage.

Parameters: Table B.2 (MSF Vathauer, 2.2 kW), the defaults of :class:`IMParams`:

==============  ==========================================  ======  =======================
field           quantity                                    unit    default (Table B.2)
==============  ==========================================  ======  =======================
R_s             stator resistance                           Ω       2.66
R_r             rotor resistance                            Ω       2.27
L_s             stator inductance                           H       0.255
L_r             rotor inductance                            H       0.255
L_m             mutual inductance, secant at ``psi_rated``  H       0.245
n_p             pole pairs                                  –       1
R_fe            iron-loss resistance                        Ω       1400
tau_rated       rated torque                                N·m     7.4
i_rated         rated current (peak)                        A       7.0
omega_rated     rated speed (mechanical)                    rad/s   2840 rpm = 297.40…
u_rated         rated voltage (peak)                        V       560
psi_rated       rated rotor flux                            Vs      0.9 (sections 2.6, 6)
saturation      magnetizing curve                           –       None (linear)
harmonics       flux harmonics in the rotor-flux frame      –       () (none)
leakage         leakage saturation (not in the seeds)       –       None (linear leakage)
==============  ==========================================  ======  =======================

Table B.2 also lists the rated power 2200 W and cos φ = 0.85, which are not model parameters.

Model (stator frame αβ, peak-valued space vectors, ``J = [[0, -1], [1, 0]]``,
``omega_el = n_p omega_M``)::

    dPsi_s/dt = u_s - R_s i_s                                   (2.12)
    dPsi_r/dt = -R_r i_r + omega_el J Psi_r                     (2.13) in the stator frame
    Psi_s = L_ss i_s + Psi_m,  Psi_r = L_rs i_r + Psi_m,  i_m = i_s + i_r      (2.14), (2.15)
    i_m = i_mag(|Psi_m|) Psi_m / |Psi_m|                         (magnetizing curve)
    tau_M = 3/2 n_p (Psi_s x i_s)                                (C.35)

with the leakage inductances ``L_ss = L_s - L_m`` and ``L_rs = L_r - L_m`` (linear, unsaturated)
and ``a x b = a_α b_β - a_β b_α``. Only the main (magnetizing) flux saturates, along its own
direction (no cross-saturation beyond what the vector curve implies). With the linear curve
``i_mag = |Psi_m| / L_m`` this is exactly the state model (2.16)–(2.19) with torque (2.20).

Leakage saturation (``IMParams.leakage``, :class:`LeakageSaturation`; off by default, not in the
seeds): ``L_ss i_s`` and ``L_rs i_r`` become saturating branches ``lambda_s(i_s)``,
``lambda_r(i_r)``, each current an explicit odd function of its leakage flux, collinear with it.
The state stays the fluxes; ``Psi_m`` is then the root of the 2-D equation
``i_s(Psi_s - Psi_m) + i_r(Psi_r - Psi_m) = i_mag(Psi_m)``, solved by Newton with the symmetric
positive definite incremental inverse-inductance matrix (damped, :func:`_leak_solve`); the torque
is still ``3/2 n_p Psi_m x i_s`` and the stored energy adds each branch's ``∫ i dlambda`` in
closed form. The RK4 bound uses the saturated leakage ``ratio (L_ss + L_rs)``. The controllers
keep the linear leakage.

Note on the seed text: (C.27) as extracted reads
``dPsi_r/dt = -n_p omega_M (-Psi_rβ, Psi_rα) ...``, the opposite sign of the rotation term of
(2.18)/(2.19) and of (C.30)/(C.31); the model here follows (2.18)/(2.19) (a flux frozen in the
rotor turns with the rotor: ``dPsi_r/dt = +omega_el J Psi_r``).

Saturation (section 2.6, Fig. 2.6 right, eqs. (2.33)/(2.34)): :class:`MagnetizingCurve` gives

    i_mag(psi) = psi / L_m * (1 + a (psi / psi_rated)^k) / (1 + a),

scaled by the parameters' ``L_m`` and ``psi_rated``, so that the **secant** inductance at rated
flux is ``L^S(psi_rated) = psi_rated / i_mag(psi_rated) = L_m`` by construction (the controller's
``L_m`` is the secant inductance at rated flux, the industrial standard the seed describes), while
the **tangential** inductance there is ``L^T = L_m (1 + a) / (1 + (k + 1) a)``. Defaults
``a = 0.25, k = 3``: unsaturated inductance ``L_m (1 + a) = 306.25 mH``, ``L^T(0.9 Vs) = 0.625 L_m =
153.1 mH``. Fig. 2.6 is a sketch without numbers; these values are our choice (a typical knee at
rated flux), not identified data.

Iron loss, by default: ``R_fe`` is **not** part of the dynamics. The plant reports an
a-posteriori iron loss ``P_Fe = 3/2 |u_m|^2 / R_fe`` with the magnetizing voltage
``u_m = dPsi_m/dt`` of the model, which is outside the energy balance
(see :meth:`IMPlant.power_balance`).
In steady state ``|u_m| = omega_s |Psi_m|`` (stator frequency), whereas (6.7) approximates it by
``n_p omega_M (L_m/L_r) Psi_rd``.

Iron-loss branch (``IMParams.iron_loss``, off by default)
---------------------------------------------------------
The seed's loss model (section 6.1, (6.3) with ``k_e = 1/R_m`` and (6.7)): stator eddy-current
loss ``3/2 k_e omega_s^2 |Psi|^2``, "in the T equivalent circuit the iron loss resistance is
parallel to the mutual inductance"; hysteresis and rotor iron losses neglected. A **constant**
``R_Fe`` (Table B.2: 1400 Ω) across the magnetizing branch dissipates exactly
``3/2 |u_m|^2 / R_Fe = 3/2 omega_s^2 |Psi_m|^2 / R_Fe`` in steady state, the eddy-current law
(6.3) (losses ∝ frequency² × flux²); (6.7) is this with ``omega_s ≈ n_p omega_M`` and
``|Psi_m| ≈ (L_m/L_r) Psi_rd``. The standard model of the branch in the dynamics is E. Levi,
"Impact of iron loss on behavior of vector controlled induction machines", IEEE Trans. Ind.
Appl. 31 (6), 1995 (stator frame here)::

    i_s + i_r = i_mag(Psi_m) + i_Fe,   dPsi_m/dt = u_m = R_Fe i_Fe
    Psi_s = L_ss i_s + Psi_m,  Psi_r = L_rs i_r + Psi_m,  (2.12), (2.13) unchanged
    tau_M = -3/2 n_p Psi_r x i_r = 3/2 n_p Psi_m x (i_s - i_Fe)

so ``Psi_m`` becomes a state: ``dPsi_m/dt = R_Fe (Psi_s/L_ss + Psi_r/L_rs - Psi_m (1/L_ss +
1/L_rs) - i_mag(Psi_m))``, a stiff mode with eigenvalue ``-R_Fe (1/L_ss + 1/L_rs + di_mag/dpsi)``
≈ -2.9e5 1/s (36/T_s at 8 kHz), with main-flux saturation as above. The iron current makes no
torque (it does not link the rotor). Energy: ``3/2 u_s·i_s = 3/2 (R_s|i_s|² + R_r|i_r|² +
R_Fe|i_Fe|²) + tau_M omega_M + dW/dt`` with the same ``W``; ``e_fe`` is then the branch's
dissipation and in the balance. Not combined with leakage saturation, flux harmonics or the dq
hold (rejected). The controllers and the optimizer keep their model without the branch.

Integration (:meth:`IMPlant._fe_segment`): the exponential Rosenbrock method ``exprb32``
(M. Hochbruck, A. Ostermann, "Exponential integrators", Acta Numerica 19 (2010), section 2.4;
order 3, the linearized flow exact, so the stiff mode is integrated without a step limit) on
``(Psi_s, Psi_r, Psi_m, theta_m, omega_m, t)`` with the exact Jacobian, substeps by the RK4 rule
below; the energy terms are the integrals of the power terms' second-order Taylor forms along
each substep's linearized flow (a Gramian, :func:`_flow_gram`). Against Radau (rtol 1e-12) the
fluxes agree to ≈ 3e-11 Vs, the energy terms to ≈ 2e-6 of their size
(test/test_im_iron_loss.py).
One period costs ≈ 2.5 ms (8 substeps at 125 µs) instead of ≈ 0.1 ms.

Integration of one sampling period under a held voltage (:class:`IMPlant`):

- linear magnetics, no flux harmonics, αβ hold, speed constant on the period: the stator-frame
  model (2.16)–(2.19) is LTI with a constant input; exact step ``z(T_s) = expm(A T_s) z(0)`` with
  ``z = (i_s, Psi_r, u_s)``, cached per speed. Energy terms of the period are exact quadratic forms
  of ``z(0)`` (Van Loan's integral of ``expm(A' t) Q expm(A t)``), computed only when asked for;
- otherwise (saturation, harmonics, inertia load, speed ramps, dq hold): classical RK4
  (:func:`drive_ros.core.integrate.rk4`) on the flux state ``(Psi_s, Psi_r, theta_m, omega_m)``
  plus the energy integrals (its quadratures), split at the profile
  breakpoints, with ``n`` equal substeps such that ``lambda h <= 0.004`` for ``lambda`` = max(
  |omega_el| (bounded over the segment), rotation rates of ``Psi_s`` and ``Psi_r``, the leakage
  eigenvalue estimate ``(R_s + R_r)/(L_ss + L_rs)`` ≈ 247 1/s, divided by ``leakage.ratio`` with
  leakage saturation): 4 substeps of 62.5 µs at standstill,
  5 at 2840 rpm. Against solve_ivp (DOP853, rtol 1e-13) over 20 ms at 2840 rpm the current error is
  ≈ 2e-11 A. The magnetizing flux is found from the fluxes by a scalar Newton iteration to full
  precision (``|Psi_m|`` solves ``m (1/L_ss + 1/L_rs) + i_mag(m) = |Psi_s/L_ss + Psi_r/L_rs|``;
  the left side is convex and increasing, so Newton converges from any positive start).

Energy account (:meth:`IMPlant.power_balance`): with ``W = 3/2 (L_ss|i_s|²/2 + L_rs|i_r|²/2 +
∫_0^|Psi_m| i_mag dpsi)`` (the magnetic energy ∫ i dψ, not the co-energy), the model satisfies
exactly ``3/2 u_s·i_s = 3/2 R_s|i_s|² + 3/2 R_r|i_r|² + tau_M omega_M + dW/dt (+ P_h, below)``.

Flux harmonics (seed Fig. 4.17: 150 Hz at 25 Hz excitation, i.e. order 6 in the flux frame)
------------------------------------------------------------------------------------------------
The winding and slot harmonics of the air-gap field are set up by the fundamental field, so they
are fixed to the **stator-field frame**, not to the rotor: a
:class:`~drive_ros.core.params.FluxHarmonic` ``(order h, psi_d a, psi_q b, phase phi)`` is the
PMSM's definition with the rotor angle replaced by the rotor-flux angle ``rho = ∠Psi_r`` (at small
slip ``rho ≈ theta_el + const``, so the ripple frequency is ``h`` times the excitation frequency)::

    psi_h,dq(rho) = Σ [a cos(h rho + phi), b sin(h rho + phi)]      (rotor-flux frame)
    psi_h(Psi_r)  = rot(rho) psi_h,dq(rho)                          (stator frame)
    Psi_s = L_ss i_s + Psi_m + psi_h(Psi_r),   Psi_r = L_rs i_r + Psi_m

The amplitudes are constant (they do not scale with ``|Psi_r|``); the flux frame must exist, so the
initial rotor flux must be nonzero. The state stays ``(Psi_s, Psi_r, theta_m, omega_m)``; the
currents come from ``(Psi_s - psi_h(Psi_r), Psi_r)`` (explicit: ``psi_h`` depends on the state
only). The harmonic flux links the stator winding only, and the rotor equation (2.13) is unchanged,
so the mechanical power is still what the rotor converts, ``tau_M omega_M = -3/2 omega_el
Psi_r x i_r``: the torque is

    tau_M = 3/2 n_p Psi_m x i_s = 3/2 n_p (Psi_s - psi_h) x i_s

(C.35) with the current-dependent stator flux; ``psi_h`` adds no torque of its own (it does not
depend on ``theta_m``), its effect on the torque is through the current ripple. Its power
``P_h = 3/2 i_s · dpsi_h/dt`` (stator frame, ``dpsi_h/dt = rho' rot(rho) (dpsi_h,dq/drho +
J psi_h,dq)``, ``rho' = (Psi_r x dPsi_r/dt) / |Psi_r|²``) is neither stored nor mechanical: the
coupling is not reciprocal (the rotor sees no counterpart of ``psi_h``); it stands for what the
real machine's harmonic fields do and this model does not resolve (parasitic harmonic torques,
additional losses). It averages to almost zero in steady state. It is booked as ``e_harm`` in
:meth:`IMPlant.power_balance` (as the ``harmonic`` term of
:class:`~drive_ros.core.synrm.SynRMPlant`), and the balance closes with it. With harmonics the
model is not LTI any more: the exact path is not used (RK4 only, with ``(order + 1) rho' h <=
0.02`` for the highest order, the stator-frame rotation of the harmonic vector).
:meth:`IMParams.steady_state` is the fundamental steady state (harmonics excluded).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .integrate import rk4
from .mechanics import finite_pair, held_voltage, rk4_substeps, start_plant, step_pieces
from .params import FluxHarmonic, _finite, _require

_RK4_H = 0.004  # max lambda * h of an RK4 substep
_RK4_H_HARM = 0.02  # max (order + 1) * rho' * h (the harmonic flux is small), as in pmsm.py
_RK4 = rk4(5, 7)  # (Psi_s, Psi_r, omega_m); theta_m and the six energy integrals of a period
_EXPRB_H = 0.004  # max lambda * h of an exprb32 substep (iron-loss branch)
_CACHE_SIZE = 256
_HALF_SQRT3 = 0.5 * math.sqrt(3.0)
# Newton stops after a step |dm| <= _NEWTON_TOL m: by quadratic convergence the new iterate's
# relative error is <= C _NEWTON_TOL^2 with C = g'' m / (2 g') < k/2: below rounding for k < 200.
_NEWTON_TOL = 1e-9
_NEWTON_MAX = 60
RPM = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class MagnetizingCurve:
    """Shape of the magnetizing curve ``i_mag(|Psi_m|)``, scaled by ``L_m`` and ``psi_rated``.

    ``i_mag(psi) = psi / L_m * (1 + a (psi / psi_rated)^k) / (1 + a)``

    so that ``psi_rated / i_mag(psi_rated) = L_m`` (secant inductance at rated flux, section 2.6)
    for any shape. Unsaturated inductance ``L_m (1 + a)``; tangential inductance at rated flux
    ``L_m (1 + a) / (1 + (k + 1) a)``.

    Parameters
    ----------
    a : float
        Excess of the unsaturated over the rated secant inductance, ≥ 0 (0: linear).
    k : float
        Exponent of the saturation term, > 0.
    """

    a: float = 0.25
    k: float = 3.0

    def __post_init__(self):
        _require(_finite(self.a) and self.a >= 0, "a",
                 f"must be a finite number >= 0, got {self.a!r}")
        _require(_finite(self.k) and self.k > 0, "k",
                 f"must be a finite number > 0, got {self.k!r}")
        object.__setattr__(self, "a", float(self.a))
        object.__setattr__(self, "k", float(self.k))


TABLE_B2_SATURATION = MagnetizingCurve()
"""The default saturation shape (a = 0.25, k = 3): L^T(0.9 Vs) = 0.625 L_m."""


@dataclass(frozen=True)
class LeakageSaturation:
    """Saturating stator and rotor leakage (an assumption: the seeds give no leakage curve).

    Each leakage branch ``x`` (stator ``s``: ``L_0 = L_s - L_m``; rotor ``r``: ``L_0 = L_r - L_m``)
    has the current as an explicit function of its leakage flux ``lambda`` (Vs, magnitude; the
    current is collinear with the leakage flux), with ``lambda_k = L_0 i_knee`` and
    ``y = lambda / lambda_k``::

        i(lambda) = lambda / L_inf - (1/L_inf - 1/L_0) lambda_k y / sqrt(1 + y^2),
        L_inf = ratio * L_0.

    The incremental inductance ``d lambda / d i`` falls smoothly from ``L_0`` (small currents:
    the unsaturated plant) to ``L_inf`` far above the knee; the secant one stays between them.
    This is the two-slope characteristic of tooth-tip (zig-zag and slot-bridge) leakage
    saturation (P. D. Agarwal, P. L. Alger, "Saturation factors for leakage reactance of
    induction motors", AIEE Trans. PAS 79 (1961); I. Boldea, S. A. Nasar, "The Induction Machine
    Handbook", leakage saturation): constant leakage below a critical current, a lower
    incremental value once the tips saturate. The square-root blend between the two slopes is our
    choice (it gives the stored energy in closed form), as is the common knee of both branches
    (the rotor current is referred to the stator).

    Parameters
    ----------
    i_knee : float
        Knee current (A, peak) of the unsaturated line, ``lambda_k / L_0``, > 0.
    ratio : float
        ``L_inf / L_0``, the saturated over the unsaturated incremental leakage, in (0, 1].
    """

    i_knee: float = 14.0
    ratio: float = 0.6

    def __post_init__(self):
        _require(_finite(self.i_knee) and self.i_knee > 0, "i_knee",
                 f"must be a finite number > 0, got {self.i_knee!r}")
        _require(_finite(self.ratio) and 0 < self.ratio <= 1, "ratio",
                 f"must be a finite number in (0, 1], got {self.ratio!r}")
        object.__setattr__(self, "i_knee", float(self.i_knee))
        object.__setattr__(self, "ratio", float(self.ratio))


@dataclass(frozen=True)
class IMParams:
    """Induction machine parameters (SI, peak values); defaults are Table B.2 (module docstring).

    ``L_m`` is the secant magnetizing inductance at ``psi_rated``; with ``saturation=None`` the
    magnetics are linear with ``L_m``. The derived constants (section 2.3) use ``L_m``: they are
    the controller's linear model. ``harmonics``: stator flux harmonics in the rotor-flux frame
    (module docstring, "Flux harmonics"). ``leakage``: saturating leakage (an assumption,
    :class:`LeakageSaturation`), None: linear ``L_s - L_m``, ``L_r - L_m``.
    """

    R_s: float = 2.66
    R_r: float = 2.27
    L_s: float = 0.255
    L_r: float = 0.255
    L_m: float = 0.245
    n_p: int = 1
    R_fe: float = 1400.0
    tau_rated: float = 7.4
    i_rated: float = 7.0
    omega_rated: float = 2840.0 * RPM
    u_rated: float = 560.0
    psi_rated: float = 0.9
    saturation: MagnetizingCurve | None = None
    harmonics: tuple[FluxHarmonic, ...] = ()
    leakage: LeakageSaturation | None = None
    iron_loss: bool = False

    def __post_init__(self):
        for name in ("R_s", "R_r", "L_s", "L_r", "L_m", "R_fe", "tau_rated", "i_rated",
                     "omega_rated", "u_rated", "psi_rated"):
            v = getattr(self, name)
            _require(_finite(v) and v > 0, name, f"must be a finite number > 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        _require(self.L_m < self.L_s, "L_m",
                 f"must be < L_s (positive stator leakage), got {self.L_m!r}")
        _require(self.L_m < self.L_r, "L_m",
                 f"must be < L_r (positive rotor leakage), got {self.L_m!r}")
        _require(isinstance(self.n_p, numbers.Integral) and not isinstance(self.n_p, bool)
                 and self.n_p >= 1, "n_p", f"must be an integer >= 1, got {self.n_p!r}")
        object.__setattr__(self, "n_p", int(self.n_p))
        _require(self.saturation is None or isinstance(self.saturation, MagnetizingCurve),
                 "saturation", "must be a MagnetizingCurve or None")
        _require(self.leakage is None or isinstance(self.leakage, LeakageSaturation),
                 "leakage", "must be a LeakageSaturation or None")
        harmonics = tuple(self.harmonics)
        _require(all(isinstance(h, FluxHarmonic) for h in harmonics), "harmonics",
                 "must be a sequence of FluxHarmonic")
        object.__setattr__(self, "harmonics", harmonics)
        _require(isinstance(self.iron_loss, bool), "iron_loss",
                 f"must be a bool, got {self.iron_loss!r}")
        _require(not (self.iron_loss and (self.leakage is not None or harmonics)), "iron_loss",
                 "the iron-loss branch is not combined with leakage saturation or flux harmonics")

    # --- derived constants (section 2.3) ------------------------------------------------------

    @property
    def sigma(self) -> float:
        """Leakage coefficient ``1 - L_m^2 / (L_s L_r)``."""
        return 1.0 - self.L_m ** 2 / (self.L_s * self.L_r)

    @property
    def eta(self) -> float:
        """Inverse rotor time constant ``R_r / L_r`` (1/s)."""
        return self.R_r / self.L_r

    @property
    def beta(self) -> float:
        """Coupling factor ``L_m / (sigma L_s L_r)`` (1/H)."""
        return self.L_m / (self.sigma * self.L_s * self.L_r)

    @property
    def gamma(self) -> float:
        """Inverse stator time constant ``(R_s + L_m^2/L_r^2 R_r) / (sigma L_s)`` (1/s)."""
        return (self.R_s + self.L_m ** 2 / self.L_r ** 2 * self.R_r) / (self.sigma * self.L_s)

    @property
    def L_s_sigma(self) -> float:
        """Stator leakage inductance ``L_s - L_m`` (H)."""
        return self.L_s - self.L_m

    @property
    def L_r_sigma(self) -> float:
        """Rotor leakage inductance ``L_r - L_m`` (H)."""
        return self.L_r - self.L_m

    @property
    def linear(self) -> bool:
        """True if the magnetics are linear (no saturation, or a curve with ``a = 0``)."""
        return self.saturation is None or self.saturation.a == 0.0

    @property
    def L_m_unsaturated(self) -> float:
        """Magnetizing inductance at zero flux (H): ``L_m (1 + a)``, ``L_m`` if linear."""
        return self.L_m if self.saturation is None else self.L_m * (1.0 + self.saturation.a)

    # --- magnetizing curve ---------------------------------------------------------------------

    def i_m(self, psi_m):
        """Magnetizing current magnitude (A) for the magnetizing flux magnitude ``|psi_m|`` (Vs).

        Odd in ``psi_m``; works elementwise on numpy arrays.
        """
        if self.saturation is None:
            return psi_m / self.L_m
        a, k = self.saturation.a, self.saturation.k
        return psi_m / self.L_m * (1.0 + a * (abs(psi_m) / self.psi_rated) ** k) / (1.0 + a)

    def di_m_dpsi(self, psi_m):
        """``d i_m / d psi_m`` (1/H): the inverse tangential inductance."""
        if self.saturation is None:
            return 0.0 * psi_m + 1.0 / self.L_m
        a, k = self.saturation.a, self.saturation.k
        return (1.0 + (k + 1.0) * a * (abs(psi_m) / self.psi_rated) ** k) / (self.L_m * (1.0 + a))

    def L_secant(self, psi_m):
        """Secant (static) inductance ``psi / i_m(psi)`` (H), (2.34); ``L_m`` at ``psi_rated``."""
        if self.saturation is None:
            return 0.0 * psi_m + self.L_m
        a, k = self.saturation.a, self.saturation.k
        return self.L_m * (1.0 + a) / (1.0 + a * (abs(psi_m) / self.psi_rated) ** k)

    def L_tangential(self, psi_m):
        """Tangential (dynamic) inductance ``d psi / d i_m`` (H), (2.33)."""
        return 1.0 / self.di_m_dpsi(psi_m)

    def magnetizing_energy(self, psi_m):
        """``∫_0^|psi_m| i_m(p) dp`` (J, without the 3/2 factor: the plant's stored main-field
        energy is ``1.5 *`` this)."""
        x = abs(psi_m)
        if self.saturation is None:
            return 0.5 * x * x / self.L_m
        a, k = self.saturation.a, self.saturation.k
        return 0.5 * x * x / (self.L_m * (1.0 + a)) * (
            1.0 + 2.0 * a / (k + 2.0) * (x / self.psi_rated) ** k)

    def psi_m_for_i_m(self, i_m: float) -> float:
        """Inverse of :meth:`i_m`: the magnetizing flux magnitude (Vs) for ``|i_m|`` (A)."""
        _require(_finite(i_m), "i_m", "must be a finite number")
        return math.copysign(_solve_m(self, 0.0, abs(float(i_m))), i_m)


    # --- leakage saturation (LeakageSaturation; linear without it) -----------------------------

    def _leak_branch(self, which: str) -> tuple:
        _require(which in ("s", "r"), "which", f"must be 's' or 'r', got {which!r}")
        return _leak_const(self, self.L_s_sigma if which == "s" else self.L_r_sigma)

    def leakage_current(self, which: str, lam: float) -> float:
        """Current (A) of the stator (``which="s"``) or rotor (``"r"``) leakage branch for the
        leakage flux ``lam`` (Vs), odd in ``lam`` (:class:`LeakageSaturation`)."""
        _require(_finite(lam), "lam", "must be a finite number")
        return math.copysign(_leak_phi(*self._leak_branch(which), abs(float(lam)))[0], lam)

    def leakage_flux(self, which: str, i: float) -> float:
        """Inverse of :meth:`leakage_current`: the leakage flux (Vs) for the branch current
        ``i`` (A)."""
        _require(_finite(i), "i", "must be a finite number")
        return math.copysign(_leak_flux(self._leak_branch(which), abs(float(i))), i)

    def leakage_inductance(self, which: str, i: float) -> tuple[float, float]:
        """``(secant, incremental)`` leakage inductance (H) of a branch at the current ``i`` (A);
        both ``L_s - L_m`` (``L_r - L_m``) without leakage saturation."""
        c = self._leak_branch(which)
        lam = _leak_flux(c, abs(float(i)))
        _, sec, inc = _leak_phi(*c, lam)
        return 1.0 / sec, 1.0 / inc

    # --- space-vector relations ----------------------------------------------------------------

    def harmonic_flux(self, rho: float) -> tuple[float, float]:
        """Flux harmonics ``psi_h,dq(rho)`` (Vs) in the rotor-flux frame at the flux angle ``rho``
        (rad): ``Σ [psi_d cos(order rho + phase), psi_q sin(order rho + phase)]``."""
        h_d = h_q = 0.0
        for h in self.harmonics:
            arg = h.order * rho + h.phase
            h_d += h.psi_d * math.cos(arg)
            h_q += h.psi_q * math.sin(arg)
        return h_d, h_q

    def harmonic_flux_ab(self, psi_r_ab) -> np.ndarray:
        """Flux harmonics ``psi_h = rot(rho) psi_h,dq(rho)`` (Vs), stator frame, shape (2,), for the
        rotor flux ``psi_r_ab`` (Vs; ``rho`` its angle; nonzero if there are harmonics)."""
        p_a, p_b = finite_pair(psi_r_ab, "psi_r_ab")
        return np.array(_harmonic_ab(self, p_a, p_b))

    def magnetizing_flux(self, i_s_ab, psi_r_ab) -> np.ndarray:
        """Magnetizing flux ``Psi_m`` (Vs), shape (2,), from stator current and rotor flux."""
        i_a, i_b = finite_pair(i_s_ab, "i_s_ab")
        p_a, p_b = finite_pair(psi_r_ab, "psi_r_ab")
        return np.array(_psi_m_from_is_psir(self, i_a, i_b, p_a, p_b)[:2])

    def stator_flux(self, i_s_ab, psi_r_ab) -> np.ndarray:
        """Stator flux ``Psi_s = L_ss i_s + Psi_m + psi_h`` (Vs), shape (2,); linear without
        harmonics: (C.22)."""
        i_a, i_b = finite_pair(i_s_ab, "i_s_ab")
        p_a, p_b = finite_pair(psi_r_ab, "psi_r_ab")
        m_a, m_b, _ = _psi_m_from_is_psir(self, i_a, i_b, p_a, p_b)
        h_a, h_b = _harmonic_ab(self, p_a, p_b)
        if self.leakage is not None:
            l_a, l_b = _leak_vec(self, self.L_s_sigma, i_a, i_b)
            return np.array([l_a + m_a + h_a, l_b + m_b + h_b])
        return np.array([self.L_s_sigma * i_a + m_a + h_a, self.L_s_sigma * i_b + m_b + h_b])

    def rotor_current(self, i_s_ab, psi_r_ab) -> np.ndarray:
        """Rotor current ``i_r = (Psi_r - Psi_m) / L_rs`` (A), shape (2,); linear: (C.21)."""
        i_a, i_b = finite_pair(i_s_ab, "i_s_ab")
        p_a, p_b = finite_pair(psi_r_ab, "psi_r_ab")
        m_a, m_b, _ = _psi_m_from_is_psir(self, i_a, i_b, p_a, p_b)
        if self.leakage is not None:
            return np.array(_leak_cur_vec(self, self.L_r_sigma, p_a - m_a, p_b - m_b))
        return np.array([(p_a - m_a) / self.L_r_sigma, (p_b - m_b) / self.L_r_sigma])

    def currents_from_fluxes(self, psi_s_ab, psi_r_ab) -> tuple[np.ndarray, np.ndarray]:
        """``(i_s, i_r)`` (A) from stator and rotor flux (Vs): the currents of
        ``(Psi_s - psi_h, Psi_r)``."""
        s_a, s_b = finite_pair(psi_s_ab, "psi_s_ab")
        r_a, r_b = finite_pair(psi_r_ab, "psi_r_ab")
        h_a, h_b = _harmonic_ab(self, r_a, r_b)
        i_a, i_b, j_a, j_b, *_ = _currents(self, s_a - h_a, s_b - h_b, r_a, r_b)
        return np.array([i_a, i_b]), np.array([j_a, j_b])

    def torque(self, i_s_ab, psi_r_ab) -> float:
        """Air-gap torque (N·m) from stator current and rotor flux (any common frame).

        Linear: (2.20), ``3/2 n_p L_m/L_r (Psi_r x i_s)``. Saturated: the same with ``L_m`` replaced
        by the secant inductance at the operating point, ``3/2 n_p L^S/(L^S + L_rs) (Psi_r x i_s)``
        (exactly ``3/2 n_p Psi_m x i_s = 3/2 n_p (Psi_s - psi_h) x i_s``; the flux harmonics add
        no torque, module docstring).
        """
        i_a, i_b = finite_pair(i_s_ab, "i_s_ab")
        p_a, p_b = finite_pair(psi_r_ab, "psi_r_ab")
        m_a, m_b, _ = _psi_m_from_is_psir(self, i_a, i_b, p_a, p_b)
        return 1.5 * self.n_p * (m_a * i_b - m_b * i_a)

    def torque_from_stator_flux(self, psi_s_ab, i_s_ab) -> float:
        """``3/2 n_p (Psi_s x i_s)`` (N·m), (C.35): the air-gap torque if ``psi_s_ab`` is the
        current-dependent stator flux ``Psi_s - psi_h`` (equal to ``Psi_s`` without harmonics)."""
        s_a, s_b = finite_pair(psi_s_ab, "psi_s_ab")
        i_a, i_b = finite_pair(i_s_ab, "i_s_ab")
        return 1.5 * self.n_p * (s_a * i_b - s_b * i_a)

    def steady_state(self, psi_r: float, i_sq: float, omega_m: float) -> dict:
        """Steady state in the rotor-flux frame (d on ``Psi_r``) for flux magnitude ``psi_r`` (Vs),
        torque current ``i_sq`` (A) and speed ``omega_m`` (rad/s).

        Returns ``i_sd``, ``i_sq`` (A), ``omega_slip`` (rad/s, electrical), ``omega_s`` (flux-frame
        speed ``n_p omega_m + omega_slip``), ``u_sd``, ``u_sq`` (V), ``psi_m_dq`` (Vs, (2,)),
        ``torque`` (N·m). Linear: ``i_sd = psi_r / L_m`` (6.10),
        ``omega_slip = eta L_m i_sq / psi_r`` ((2.26)), ``torque`` (2.27). The fundamental only:
        ``harmonics`` are ignored.
        """
        for name, v in (("psi_r", psi_r), ("i_sq", i_sq), ("omega_m", omega_m)):
            _require(_finite(v), name, "must be a finite number")
        _require(psi_r > 0, "psi_r", "must be > 0")
        L_rs, R_r = self.L_r_sigma, self.R_r
        # rotor: i_rd = 0, i_rq = -w_slip psi/R_r; Psi_m = (psi, L_rs w_slip psi / R_r);
        # i_sq = (w_slip psi / R_r) (1 + L_rs / L^S(|Psi_m|))  (fixed point in w_slip, contraction)
        # with leakage saturation L_rs is the rotor branch's secant at |i_rq|
        w = 0.0
        for _ in range(200):
            if self.leakage is not None:
                L_rs = self.leakage_inductance("r", w * psi_r / R_r)[0]
            m = psi_r * math.hypot(1.0, L_rs * w / R_r)
            w_new = R_r * i_sq / (psi_r * (1.0 + L_rs / self.L_secant(m)))
            done = abs(w_new - w) <= 1e-15 * abs(w_new)
            w = w_new
            if done:
                break
        else:
            raise ArithmeticError("steady_state: the slip iteration did not converge")
        if self.leakage is not None:
            L_rs = self.leakage_inductance("r", w * psi_r / R_r)[0]
        m = psi_r * math.hypot(1.0, L_rs * w / R_r)
        psi_md, psi_mq = psi_r, L_rs * w * psi_r / R_r
        g = 1.0 / self.L_secant(m)  # i_m / psi_m
        i_rq = -w * psi_r / R_r
        i_sd = g * psi_md
        i_sq_c = g * psi_mq - i_rq
        w_s = self.n_p * omega_m + w
        L_ss = self.L_s_sigma
        if self.leakage is not None:
            L_ss = self.leakage_inductance("s", math.hypot(i_sd, i_sq_c))[0]
        psi_sd = L_ss * i_sd + psi_md
        psi_sq = L_ss * i_sq_c + psi_mq
        return {
            "i_sd": i_sd, "i_sq": i_sq_c, "omega_slip": w, "omega_s": w_s,
            "u_sd": self.R_s * i_sd - w_s * psi_sq, "u_sq": self.R_s * i_sq_c + w_s * psi_sd,
            "psi_m_dq": np.array([psi_md, psi_mq]),
            "torque": 1.5 * self.n_p * (psi_md * i_sq_c - psi_mq * i_sd),
        }


TABLE_B2 = IMParams()
"""Table B.2, linear magnetics (the controllers' model)."""

TABLE_B2_SATURATED = IMParams(saturation=TABLE_B2_SATURATION)
"""Table B.2 with the default magnetizing curve (the plant's 'true' machine)."""


# --- scalar kernels (floats only; shared by IMParams and IMPlant) ---------------------------------

def _solve_m(p: IMParams, c: float, W: float, m0: float | None = None) -> float:
    """Root ``m >= 0`` of ``c m + i_mag(m) = W`` (``c >= 0``, ``W >= 0``)."""
    if W == 0.0:
        return 0.0
    sat = p.saturation
    if sat is None or sat.a == 0.0:
        return W / (c + 1.0 / p.L_m)
    a, k = sat.a, sat.k
    L1 = p.L_m * (1.0 + a)
    inv_psi = 1.0 / p.psi_rated
    ak1 = a * (k + 1.0)
    # upper bound (i_mag(m) >= m / L1): Newton on the convex increasing g converges from above
    m = W / (c + 1.0 / L1) if m0 is None or not m0 > 0.0 else m0
    for _ in range(_NEWTON_MAX):
        r = (m * inv_psi) ** k
        g = c * m + m * (1.0 + a * r) / L1 - W
        dg = c + (1.0 + ak1 * r) / L1
        dm = g / dg
        m -= dm
        if m <= 0.0:
            m = 0.5 * (m + dm)  # stay positive (only from a poor warm start)
        if abs(dm) <= _NEWTON_TOL * m:
            return m
    raise ArithmeticError("magnetizing curve: Newton iteration did not converge")


def _psi_m_from_is_psir(p: IMParams, i_a, i_b, p_a, p_b):
    """``Psi_m`` from ``(i_s, Psi_r)``: collinear with ``Psi_r/L_rs + i_s``, magnitude from
    ``m / L_rs + i_mag(m) = |Psi_r/L_rs + i_s|``. Returns ``(m_a, m_b, m)``."""
    if p.leakage is not None:
        br = ((p_a, p_b, _leak_const(p, p.L_r_sigma)),)
        m_a, m_b, *_ = _leak_solve(p, br, i_a, i_b, *_leak_start(p, br, i_a, i_b))
        return m_a, m_b, math.hypot(m_a, m_b)
    L_rs = p.L_r_sigma
    w_a, w_b = p_a / L_rs + i_a, p_b / L_rs + i_b
    W = math.hypot(w_a, w_b)
    if W == 0.0:
        return 0.0, 0.0, 0.0
    m = _solve_m(p, 1.0 / L_rs, W)
    s = m / W
    return s * w_a, s * w_b, m


def _currents(p: IMParams, s_a, s_b, r_a, r_b):
    """Currents from fluxes: ``(i_s_a, i_s_b, i_r_a, i_r_b, m_a, m_b, m)``."""
    L_ss, L_rs = p.L_s_sigma, p.L_r_sigma
    if p.leakage is not None:
        br = ((s_a, s_b, _leak_const(p, L_ss)), (r_a, r_b, _leak_const(p, L_rs)))
        m_a, m_b, ((i_a, i_b), (j_a, j_b)), *_ = _leak_solve(p, br, 0.0, 0.0,
                                                             *_leak_start(p, br, 0.0, 0.0))
        return i_a, i_b, j_a, j_b, m_a, m_b, math.hypot(m_a, m_b)
    w_a, w_b = s_a / L_ss + r_a / L_rs, s_b / L_ss + r_b / L_rs
    W = math.hypot(w_a, w_b)
    if W == 0.0:
        m_a = m_b = m = 0.0
    else:
        m = _solve_m(p, 1.0 / L_ss + 1.0 / L_rs, W)
        s = m / W
        m_a, m_b = s * w_a, s * w_b
    return ((s_a - m_a) / L_ss, (s_b - m_b) / L_ss, (r_a - m_a) / L_rs, (r_b - m_b) / L_rs,
            m_a, m_b, m)


# --- leakage saturation kernels (LeakageSaturation) -----------------------------------------------

def _leak_const(p: IMParams, L0: float) -> tuple[float, float, float]:
    """``(1/L_0, 1/L_inf - 1/L_0, lambda_k)`` of a leakage branch with unsaturated ``L0`` (H);
    ``(1/L_0, 0, L_0)`` without leakage saturation (then linear)."""
    sat = p.leakage
    if sat is None:
        return 1.0 / L0, 0.0, L0
    return 1.0 / L0, (1.0 / sat.ratio - 1.0) / L0, L0 * sat.i_knee


def _leak_phi(g0: float, d: float, lam_k: float, x: float) -> tuple[float, float, float]:
    """Branch current magnitude (A), secant ``i/x`` and incremental ``di/dx`` inverse inductance
    (1/H) at the leakage-flux magnitude ``x >= 0`` (Vs)."""
    y = x / lam_k
    q = 1.0 / math.sqrt(1.0 + y * y)
    sec = g0 + d - d * q
    return sec * x, sec, g0 + d - d * q * q * q


def _leak_flux(c: tuple, i: float) -> float:
    """Leakage-flux magnitude (Vs) with branch current ``i >= 0`` (A): Newton on the convex
    increasing ``i(lambda)`` from ``i / g0`` (above the root: ``i(lambda) >= g0 lambda``), so the
    iterates decrease monotonically to the root."""
    x = i / c[0]
    if c[1] == 0.0 or i == 0.0:
        return x
    for _ in range(_NEWTON_MAX):
        cur, _, inc = _leak_phi(*c, x)
        dx = (cur - i) / inc
        x -= dx
        if abs(dx) <= _NEWTON_TOL * x:
            return x
    raise ArithmeticError("leakage saturation: Newton iteration did not converge")


def _leak_energy(c: tuple, i: float) -> float:
    """``∫_0^lambda i dlambda`` (J, without 3/2) of a branch carrying the current ``i >= 0`` (A):
    ``lambda^2 / (2 L_inf) - (1/L_inf - 1/L_0) lambda_k^2 (sqrt(1 + y^2) - 1)``."""
    g0, d, lam_k = c
    x = _leak_flux(c, i)
    y2 = (x / lam_k) ** 2
    return 0.5 * (g0 + d) * x * x - d * lam_k * lam_k * y2 / (math.sqrt(1.0 + y2) + 1.0)


def _leak_vec(p: IMParams, L0: float, i_a: float, i_b: float) -> tuple[float, float]:
    """Leakage flux vector (Vs) of a branch with unsaturated ``L0`` carrying ``(i_a, i_b)`` (A)."""
    x = math.hypot(i_a, i_b)
    if x == 0.0:
        return 0.0, 0.0
    s = _leak_flux(_leak_const(p, L0), x) / x
    return s * i_a, s * i_b


def _leak_cur_vec(p: IMParams, L0: float, l_a: float, l_b: float) -> tuple[float, float]:
    """Current vector (A) of a branch with unsaturated ``L0`` and leakage flux ``(l_a, l_b)``
    (Vs)."""
    _, sec, _ = _leak_phi(*_leak_const(p, L0), math.hypot(l_a, l_b))
    return sec * l_a, sec * l_b


def _mag_sec_inc(p: IMParams, x: float) -> tuple[float, float]:
    """Secant ``i_m/psi_m`` and incremental ``di_m/dpsi_m`` (1/H) of the magnetizing curve at
    ``|Psi_m| = x`` (Vs)."""
    sat = p.saturation
    if sat is None:
        return 1.0 / p.L_m, 1.0 / p.L_m
    a, k = sat.a, sat.k
    r = a * (x / p.psi_rated) ** k
    L1 = p.L_m * (1.0 + a)
    return (1.0 + r) / L1, (1.0 + (k + 1.0) * r) / L1


def _leak_solve(p: IMParams, branches: tuple, e_a: float, e_b: float, m_a: float, m_b: float):
    """Magnetizing flux ``Psi_m`` (Vs) with saturating leakage: the root of

        F(Psi_m) = e + sum_j i_j(Psi_j - Psi_m) - i_mag(Psi_m) = 0     (i_s + i_r = i_m)

    for ``branches = ((Psi_a, Psi_b, c), ...)`` (a branch's total flux and :func:`_leak_const`)
    and an imposed current ``e`` (A; the stator current when only the rotor branch is given).
    ``-dF/dPsi_m = K`` is the sum of the branches' and the magnetizing curve's incremental
    inverse-inductance matrices (symmetric positive definite): Newton ``Psi_m += K^-1 F``, from
    ``(m_a, m_b)``, halving a step that does not reduce ``|F|``. Returns ``(m_a, m_b, currents,
    K, Hs)`` with the branches' currents ``((i_a, i_b), ...)`` and matrices ``((h11, h12, h22),
    ...)`` at the root, ``K = (k11, k12, k22)``."""

    def ev(ma, mb):
        x = math.hypot(ma, mb)
        sec, inc = _mag_sec_inc(p, x)
        fa, fb = e_a - sec * ma, e_b - sec * mb
        t = (inc - sec) / (x * x) if x > 0.0 else 0.0
        k11, k12, k22 = sec + t * ma * ma, t * ma * mb, sec + t * mb * mb
        cur, hs = [], []
        for pa, pb, c in branches:
            la, lb = pa - ma, pb - mb
            y = math.hypot(la, lb)
            _, bs, bi = _leak_phi(*c, y)
            ia, ib = bs * la, bs * lb
            fa += ia
            fb += ib
            t = (bi - bs) / (y * y) if y > 0.0 else 0.0
            h = (bs + t * la * la, t * la * lb, bs + t * lb * lb)
            k11, k12, k22 = k11 + h[0], k12 + h[1], k22 + h[2]
            cur.append((ia, ib))
            hs.append(h)
        return fa, fb, (k11, k12, k22), cur, hs

    fa, fb, K, cur, hs = ev(m_a, m_b)
    for _ in range(_NEWTON_MAX):
        det = K[0] * K[2] - K[1] * K[1]
        da, db = (K[2] * fa - K[1] * fb) / det, (K[0] * fb - K[1] * fa) / det
        f2 = fa * fa + fb * fb
        step = 1.0
        while True:
            na, nb = m_a + step * da, m_b + step * db
            ga, gb, K_n, cur_n, hs_n = ev(na, nb)
            if ga * ga + gb * gb <= f2 or step < 1e-6:
                break
            step *= 0.5
        dm = step * math.hypot(da, db)
        m_a, m_b, fa, fb, K, cur, hs = na, nb, ga, gb, K_n, cur_n, hs_n
        if dm <= _NEWTON_TOL * math.hypot(m_a, m_b) or dm <= 1e-15:
            return m_a, m_b, cur, K, hs
    raise ArithmeticError("leakage saturation: Newton iteration did not converge")


def _leak_start(p: IMParams, branches: tuple, e_a: float, e_b: float) -> tuple[float, float]:
    """Starting point of :func:`_leak_solve`: the root with unsaturated leakage and the
    unsaturated magnetizing inductance."""
    w_a, w_b, c = e_a, e_b, 1.0 / p.L_m_unsaturated
    for pa, pb, (g0, _, _) in branches:
        w_a, w_b, c = w_a + g0 * pa, w_b + g0 * pb, c + g0
    return w_a / c, w_b / c


def _harmonic_ab(p: IMParams, r_a, r_b):
    """``psi_h = rot(rho) psi_h,dq(rho)`` (stator frame), ``rho = ∠Psi_r``; ``(0, 0)`` without
    harmonics."""
    if not p.harmonics:
        return 0.0, 0.0
    r = math.hypot(r_a, r_b)
    _require(r > 0.0, "psi_r_ab", "must be nonzero with harmonics (the flux frame is undefined)")
    c, s = r_a / r, r_b / r
    h_d, h_q = p.harmonic_flux(math.atan2(r_b, r_a))
    return c * h_d - s * h_q, s * h_d + c * h_q


def _stored_energy(p: IMParams, i_a, i_b, j_a, j_b, m) -> float:
    """Magnetic energy ``3/2 (L_ss |i_s|^2/2 + L_rs |i_r|^2/2 + ∫ i_m dpsi_m)`` (J); with
    leakage saturation the branches' ``∫ i dlambda`` (:func:`_leak_energy`)."""
    if p.leakage is not None:
        return 1.5 * (_leak_energy(_leak_const(p, p.L_s_sigma), math.hypot(i_a, i_b))
                      + _leak_energy(_leak_const(p, p.L_r_sigma), math.hypot(j_a, j_b))
                      + p.magnetizing_energy(m))
    return 1.5 * (0.5 * p.L_s_sigma * (i_a * i_a + i_b * i_b)
                  + 0.5 * p.L_r_sigma * (j_a * j_a + j_b * j_b) + p.magnetizing_energy(m))


def _flow_gram(At: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``expm(At h)`` and the Gramian ``∫_0^h z(t) z(t)' dt`` of ``z(t) = expm(At t) e``
    (``e`` the last unit vector): Van Loan's block exponential ``[[-At, e e'], [0, At']]``
    (C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC 23
    (1978)) over ``d = h / 2^k`` with ``||At d||_1 <= 1/2`` (its ``expm(-At d)`` block grows like
    ``e^(lambda d)`` for the stiff R_Fe eigenvalue ``-lambda``), then ``k`` doublings
    ``W(2t) = W(t) + Phi(t) W(t) Phi(t)'``, ``Phi(2t) = Phi(t)^2`` (contractions: stable)."""
    n = At.shape[0]
    norm = float(np.abs(At).sum(axis=0).max()) * h
    k = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    d = h / 2 ** k
    V = np.zeros((2 * n, 2 * n))
    V[:n, :n] = -d * At
    V[n:, n:] = d * At.T
    V[n - 1, 2 * n - 1] = d
    E = expm(V)
    phi = E[n:, n:].T
    W = phi @ E[:n, n:]
    for _ in range(k):
        W = W + phi @ W @ phi.T
        phi = phi @ phi
    return phi, W


# --- the plant ---------------------------------------------------------------------------------

def _leakage_rate(p: IMParams) -> float:
    """Estimate of the fast (leakage, short-circuit) eigenvalue (1/s), 246.5 1/s for Table B.2
    (the eigenvalue is gamma = 242.5 1/s linear, ≈ 240 1/s with the tangential L at 0.9 Vs); with
    leakage saturation the bound with the smallest incremental leakage ``ratio * L_0``."""
    if p.leakage is not None:  # the incremental leakage falls to ratio * L_0
        return (p.R_s + p.R_r) / (p.leakage.ratio * (p.L_s_sigma + p.L_r_sigma))
    return (p.R_s + p.R_r) / (p.L_s_sigma + p.L_r_sigma)


def period_substeps(params: IMParams, T_s: float, w_el: float) -> dict[str, float]:
    """RK4 sub-steps the step rule of :class:`IMPlant` needs over one period ``T_s`` (s) at the
    electrical speed ``w_el`` (rad/s), per term: ``"electrical"`` (the leakage eigenvalue
    (R_s + R_r) / (L_s - L_m + L_r - L_m), over ``leakage.ratio`` with leakage saturation),
    ``"rotation"`` (omega_el) and ``"harmonics"``
    ((highest order + 1) times omega_el, for the rotor-flux rotation rho' near omega_el). The
    rotation rates of the fluxes beyond omega_el (the slip) depend on the state."""
    harm_rate = max([0] + [h.order + 1 for h in params.harmonics])
    return {"electrical": T_s * _leakage_rate(params) / _RK4_H,
            "rotation": T_s * w_el / _RK4_H,
            "harmonics": T_s * w_el * harm_rate / _RK4_H_HARM}


class IMPlant:
    """Induction machine driven by a held voltage, one sampling period per :meth:`step`.

    Same interface as :class:`~drive_ros.core.pmsm.PMSMPlant` (constructor, ``step``, ``analog``,
    ``t_ns``, ``theta_m``, ``omega_m``), plus rotor-flux signals and an energy account.

    Parameters
    ----------
    params : IMParams
        Machine parameters (the plant's true values, optionally saturating).
    T_s : float
        Sampling period (s); must be a whole number of ns.
    mechanics : ImposedSpeed or InertiaLoad
        Load drive in speed mode, or inertia with load torque (2.21).
    hold : {"ab", "dq"}
        ``"ab"``: the stator-frame voltage is held over the period (PWM inverter). ``"dq"``: the
        voltage is held in the **true rotor-flux frame**, which turns with the flux during the
        period (``u_ab(t) = rot(rho(t)) u_dq``, ``rho`` = angle of ``Psi_r``; for analytical
        comparisons and exact steady states); needs a nonzero rotor flux; always RK4.
    i_s0 : array_like, shape (2,)
        Initial stator current, αβ (A).
    psi_r0 : array_like, shape (2,)
        Initial rotor flux, αβ (Vs); nonzero if ``params.harmonics`` (the initial stator flux is
        ``params.stator_flux(i_s0, psi_r0)``, harmonics included).
    theta_m0 : float
        Initial mechanical angle (rad).
    omega_m0 : float or None
        Initial mechanical speed (rad/s); None: the imposed speed at t = 0, or 0 for an inertia.

    Attributes
    ----------
    t_ns : int
        Time of the state (ns), ``k * T_s``.
    theta_m, omega_m : float
        Mechanical angle (rad, unwrapped) and speed (rad/s).
    i_s_ab, psi_s_ab, psi_r_ab : numpy.ndarray, shape (2,)
        Stator current (A), stator and rotor flux (Vs), stator frame (read-only copies);
        ``psi_s_ab`` is the total stator flux, harmonics included.
    """

    def __init__(self, params: IMParams, T_s: float, mechanics, hold: str = "ab",
                 i_s0=(0.0, 0.0), psi_r0=(0.0, 0.0), theta_m0: float = 0.0,
                 omega_m0: float | None = None, psi_m0=None):
        start_plant(self, params, IMParams, T_s, mechanics, theta_m0, omega_m0, hold)
        i_a, i_b = finite_pair(i_s0, "i_s0")
        r_a, r_b = finite_pair(psi_r0, "psi_r0")
        if params.harmonics and r_a == 0.0 and r_b == 0.0:
            raise ValueError("psi_r0: must be nonzero with harmonics (the flux frame is undefined)")
        if params.iron_loss and hold != "ab":
            raise ValueError("hold: the iron-loss branch (params.iron_loss) needs hold='ab'")
        if psi_m0 is not None and not params.iron_loss:
            raise ValueError("psi_m0: is a state only with the iron-loss branch (params.iron_loss)")
        self._n_p = params.n_p
        self._linear = params.linear
        if psi_m0 is None:  # no iron current: i_s + i_r = i_mag(Psi_m)
            m_a, m_b, _ = _psi_m_from_is_psir(params, i_a, i_b, r_a, r_b)
        else:
            m_a, m_b = finite_pair(psi_m0, "psi_m0")
        h_a, h_b = _harmonic_ab(params, r_a, r_b)
        self._fe = params.iron_loss
        self._pm = (m_a, m_b) if self._fe else None  # magnetizing flux: a state with R_Fe
        self._is = (i_a, i_b)
        self._pr = (r_a, r_b)
        if params.leakage is None:
            self._ps = (params.L_s_sigma * i_a + m_a + h_a, params.L_s_sigma * i_b + m_b + h_b)
        else:
            l_a, l_b = _leak_vec(params, params.L_s_sigma, i_a, i_b)
            self._ps = (l_a + m_a + h_a, l_b + m_b + h_b)
        self._leak = params.leakage is not None
        self._harm = tuple((h.order, h.psi_d, h.psi_q, h.phase) for h in params.harmonics)
        # stator-frame rotation rate of the fastest harmonic vector per unit rho' (0: none)
        self._harm_rate = max([0] + [h.order + 1 for h in params.harmonics])
        self._start = (self._is, self._pr, self._pm)  # state at the start of the last period
        self._W0 = self._W = None
        self._last = None  # how to evaluate the energy terms of the last period
        self.last_path = None  # "exact" or "rk4": how the last period was integrated
        self._cache: dict[float, tuple] = {}
        self._qcache: dict[float, np.ndarray] = {}
        self._lam_leak = _leakage_rate(params)

    # --- state access ------------------------------------------------------------------------

    @property
    def theta_el(self) -> float:
        """Electrical rotor angle ``n_p theta_m`` (rad), unwrapped."""
        return self._n_p * self.theta_m

    @property
    def i_s_ab(self) -> np.ndarray:
        return np.array(self._is)

    @property
    def psi_s_ab(self) -> np.ndarray:
        return np.array(self._ps)

    @property
    def psi_r_ab(self) -> np.ndarray:
        return np.array(self._pr)

    @property
    def psi_m_ab(self) -> np.ndarray:
        """Magnetizing flux (Vs), stator frame: the state with the iron-loss branch, else the
        function of ``(i_s, Psi_r)``."""
        if self._fe:
            return np.array(self._pm)
        return self.params.magnetizing_flux(self._is, self._pr)

    @property
    def theta_psi(self) -> float:
        """Angle of the true rotor flux ``atan2(Psi_rβ, Psi_rα)``, in (-π, π] (rad); 0 at zero
        flux."""
        r_a, r_b = self._pr
        if r_a == 0.0 and r_b == 0.0:
            return 0.0
        return math.atan2(r_b, r_a)

    @property
    def i_dq(self) -> np.ndarray:
        """Stator current in the true rotor-flux frame (A), as ``analog()["i_dq"]``."""
        return self.analog()["i_dq"]

    def _energy_of(self, i_s: tuple, psi_r: tuple, psi_m: tuple | None) -> float:
        p = self.params
        i_a, i_b = i_s
        r_a, r_b = psi_r
        if self._fe:  # Psi_m is a state
            m_a, m_b = psi_m
            m = math.hypot(m_a, m_b)
        else:
            m_a, m_b, m = _psi_m_from_is_psir(p, i_a, i_b, r_a, r_b)
        if self._leak:
            j_a, j_b = _leak_cur_vec(p, p.L_r_sigma, r_a - m_a, r_b - m_b)
        else:
            j_a, j_b = (r_a - m_a) / p.L_r_sigma, (r_b - m_b) / p.L_r_sigma
        return _stored_energy(p, i_a, i_b, j_a, j_b, m)

    def analog(self) -> dict:
        """Analog signals at ``t_ns``.

        ``i_abc`` (3,) A; ``i_dq`` (2,) A: stator current in the **true rotor-flux frame** (d
        along ``Psi_r``; the αβ current if the flux is exactly zero); ``theta_m`` rad;
        ``omega_m`` rad/s;
        ``torque`` N·m (``3/2 n_p (Psi_s - psi_h) x i_s``, ``Psi_s x i_s`` without harmonics);
        ``psi_r_ab`` (2,) Vs; ``psi_r`` Vs (magnitude);
        ``theta_psi`` rad (flux angle in (-π, π], the field-orientation angle).
        """
        i_a, i_b = self._is
        r_a, r_b = self._pr
        h_a, h_b = _harmonic_ab(self.params, r_a, r_b)
        s_a, s_b = self._ps[0] - h_a, self._ps[1] - h_b  # current-dependent stator flux
        if self._fe:  # the rotor's torque; the iron current i_Fe makes none
            m_a, m_b = self._pm
            tq = 1.5 * self._n_p * (r_a * m_b - r_b * m_a) / self.params.L_r_sigma
        else:
            tq = 1.5 * self._n_p * (s_a * i_b - s_b * i_a)
        mag = math.hypot(r_a, r_b)
        if mag > 0.0:
            c, s = r_a / mag, r_b / mag
            th = math.atan2(r_b, r_a)
        else:
            c, s, th = 1.0, 0.0, 0.0
        h_a, h_b = -0.5 * i_a, _HALF_SQRT3 * i_b
        return {
            "i_abc": np.array([i_a, h_a + h_b, h_a - h_b]),
            "i_dq": np.array([c * i_a + s * i_b, -s * i_a + c * i_b]),
            "theta_m": self.theta_m,
            "omega_m": self.omega_m,
            "torque": tq,
            "psi_r_ab": np.array([r_a, r_b]),
            "psi_r": mag,
            "theta_psi": th,
        }

    def stored_energy(self) -> float:
        """Magnetic energy stored at ``t_ns`` (J):
        ``3/2 (L_ss|i_s|²/2 + L_rs|i_r|²/2 + ∫ i_m dpsi_m)``."""
        if self._W is None:
            self._W = self._energy_of(self._is, self._pr, self._pm)
        return self._W

    def power_balance(self) -> dict:
        """Energy terms of the last period ``[t_ns - T_s, t_ns)`` (J).

        ``e_in`` = ∫ 3/2 u_s·i_s dt (electrical input), ``e_cu_s`` = ∫ 3/2 R_s |i_s|² dt,
        ``e_cu_r`` = ∫ 3/2 R_r |i_r|² dt, ``e_mech`` = ∫ tau_M omega_M dt (air-gap power to the
        shaft),
        ``d_w`` = change of the stored magnetic energy (∫ i dpsi, see :meth:`stored_energy`),
        ``e_harm`` = ∫ 3/2 i_s·dpsi_h/dt dt, the power taken by the flux harmonics (module
        docstring; 0 without harmonics),
        ``residual`` = e_in - e_cu_s - e_cu_r - e_mech - d_w - e_harm (zero up to the integration
        error), and ``e_fe`` = ∫ 3/2 |dPsi_m/dt|² / R_fe dt, the iron loss estimate, which is
        **not** in the balance (R_fe is not in the dynamics); with ``params.iron_loss`` it is the
        branch's dissipation ∫ 3/2 R_fe |i_Fe|² dt and the residual subtracts it. All zero before
        the first step.
        """
        if self._last is None:
            e = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        elif self._last[0] == "done":
            e = self._last[1]
        else:
            _, omega_m, z = self._last
            M = self._quadratic_forms(omega_m)
            zz = np.array(z)
            e = (*((M @ zz) @ zz), 0.0)  # the exact path has no harmonics
            self._last = ("done", e)  # memoize
        e_in, e_cs, e_cr, e_me, e_fe, e_h = (float(x) for x in e)
        if self._W0 is None:
            self._W0 = self._energy_of(*self._start)
        d_w = self.stored_energy() - self._W0
        res = e_in - e_cs - e_cr - e_me - d_w - e_h
        return {"e_in": e_in, "e_cu_s": e_cs, "e_cu_r": e_cr, "e_mech": e_me, "d_w": d_w,
                "e_harm": e_h, "residual": res - e_fe if self._fe else res, "e_fe": e_fe}

    # --- stepping ----------------------------------------------------------------------------

    def step(self, u) -> None:
        """Advance exactly one period ``[t_k, t_k + T_s)`` with ``u`` held.

        Parameters
        ----------
        u : array_like, shape (2,)
            Held voltage (V): αβ for ``hold="ab"``, true rotor-flux dq for ``hold="dq"``.
        """
        u0, u1 = held_voltage(u)
        if self.hold == "dq" and self._pr == (0.0, 0.0):
            raise ValueError("hold='dq': the rotor flux is zero, the flux frame is undefined")
        t0, t1 = self.t_ns, self.t_ns + self.T_s_ns
        mech = self.mechanics
        self._W0 = self._W  # stored energies are evaluated lazily (power_balance, stored_energy)
        self._W = None
        self._start = (self._is, self._pr, self._pm)
        if (self._linear and not self._leak and not self._harm and not self._fe
                and self.hold == "ab" and mech.speed_constant_on(t0, t1)):
            self._step_exact(u0, u1, mech.omega_at(t0))
            self.t_ns = t1
        else:
            acc = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            segment = self._fe_segment if self._fe else self._rk4_segment
            step_pieces(self, lambda ta, tb: segment(u0, u1, ta, tb, acc))
            self._last = ("done", tuple(acc))
            self.last_path = "exprb" if self._fe else "rk4"

    # --- exact path (linear, no harmonics, αβ hold, constant speed) ---------------------------

    def _system(self, omega_m: float) -> np.ndarray:
        """A of ``z = (i_sα, i_sβ, Psi_rα, Psi_rβ, u_α, u_β)``: (2.16)–(2.19), ``du/dt = 0``."""
        p = self.params
        w = p.n_p * omega_m
        g, b, e, sLs = p.gamma, p.beta, p.eta, p.sigma * p.L_s
        A = np.zeros((6, 6))
        A[0, 0] = A[1, 1] = -g
        A[0, 2] = A[1, 3] = b * e
        A[0, 3] = b * w
        A[1, 2] = -b * w
        A[0, 4] = A[1, 5] = 1.0 / sLs
        A[2, 2] = A[3, 3] = -e
        A[2, 3] = -w
        A[3, 2] = w
        A[2, 0] = A[3, 1] = e * p.L_m
        return A

    def _transition(self, omega_m: float) -> tuple:
        phi = self._cache.get(omega_m)
        if phi is None:
            rows = expm(self._system(omega_m) * self.T_s)[:4].tolist()
            phi = tuple(tuple(r) for r in rows)
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.pop(next(iter(self._cache)))
            self._cache[omega_m] = phi
        return phi

    def _quadratic_forms(self, omega_m: float) -> np.ndarray:
        """M_j with e_j = z0' M_j z0 for the 5 energy terms e_in, e_cu_s, e_cu_r, e_mech, e_fe
        (Van Loan, exact up to expm)."""
        M = self._qcache.get(omega_m)
        if M is not None:
            return M
        p = self.params
        A = self._system(omega_m)
        n = 6
        Ci = np.zeros((2, n))                                       # i_s
        Ci[0, 0] = Ci[1, 1] = 1.0
        Cu = np.zeros((2, n))                                       # u_s
        Cu[0, 4] = Cu[1, 5] = 1.0
        Cr = np.zeros((2, n))                                       # i_r = Psi_r/L_r - L_m/L_r i_s
        Cr[0, 2] = Cr[1, 3] = 1.0 / p.L_r
        Cr[0, 0] = Cr[1, 1] = -p.L_m / p.L_r
        Cm = p.L_m * (Ci + Cr)                                      # Psi_m = L_m (i_s + i_r)
        Cdm = Cm @ A                                                # dPsi_m/dt
        cross = np.zeros((n, n))                                    # Psi_r x i_s
        cross[2, 1], cross[3, 0] = 1.0, -1.0
        Qs = [
            1.5 * Cu.T @ Ci,
            1.5 * p.R_s * Ci.T @ Ci,
            1.5 * p.R_r * Cr.T @ Cr,
            omega_m * 1.5 * p.n_p * p.L_m / p.L_r * cross,
            1.5 / p.R_fe * Cdm.T @ Cdm,
        ]
        Ms = []
        for Q in Qs:
            Q = 0.5 * (Q + Q.T)
            H = np.zeros((2 * n, 2 * n))
            H[:n, :n] = -A.T
            H[:n, n:] = Q
            H[n:, n:] = A
            F = expm(H * self.T_s)
            Ms.append(F[n:, n:].T @ F[:n, n:])
        M = np.array(Ms)
        M = 0.5 * (M + M.transpose(0, 2, 1))
        if len(self._qcache) >= _CACHE_SIZE:
            self._qcache.pop(next(iter(self._qcache)))
        self._qcache[omega_m] = M
        return M

    def _step_exact(self, u0: float, u1: float, omega_m: float) -> None:
        p = self.params
        i_a, i_b = self._is
        r_a, r_b = self._pr
        self._last = ("exact", omega_m, (i_a, i_b, r_a, r_b, u0, u1))
        self.last_path = "exact"
        out = [row[0] * i_a + row[1] * i_b + row[2] * r_a + row[3] * r_b + row[4] * u0
               + row[5] * u1 for row in self._transition(omega_m)]
        i_a, i_b, r_a, r_b = out
        self._is = (i_a, i_b)
        self._pr = (r_a, r_b)
        sLs, kr = p.sigma * p.L_s, p.L_m / p.L_r
        self._ps = (sLs * i_a + kr * r_a, sLs * i_b + kr * r_b)
        self.theta_m += omega_m * self.T_s
        self.omega_m = omega_m

    # --- RK4 path ----------------------------------------------------------------------------

    def _rk4_segment(self, u0: float, u1: float, ta: int, tb: int, acc: list) -> None:
        p = self.params
        n_p, R_s, R_r, R_fe = p.n_p, p.R_s, p.R_r, p.R_fe
        L_ss, L_rs = p.L_s_sigma, p.L_r_sigma
        g_s, g_r = 1.0 / L_ss, 1.0 / L_rs
        c = g_s + g_r
        sat = p.saturation
        linear = self._linear
        if linear:
            kl = 1.0 / (c + 1.0 / p.L_m)  # Psi_m = kl * w
        else:
            a, k = sat.a, sat.k
            L1 = p.L_m * (1.0 + a)
            inv_psi = 1.0 / p.psi_rated
            ak1 = a * (k + 1.0)
        mech = self.mechanics
        imposed = mech.imposed
        hold_dq = self.hold == "dq"
        harm = self._harm
        v_a, slope = mech.affine(ta, tb)  # imposed: speed; inertia: load torque
        if not imposed:
            J, fr = mech.J, mech.friction
        m_prev = [0.0]
        leak = self._leak
        if leak:
            c_s, c_r = _leak_const(p, L_ss), _leak_const(p, L_rs)
            m_leak = [None]  # warm start of the 2-D Newton: the last evaluation's Psi_m

        def f(tau, sa, sb, ra, rb, om):
            if harm or hold_dq:  # unit vector of the rotor flux (the flux frame)
                rr2 = ra * ra + rb * rb
                rr = math.sqrt(rr2)
                ca, sn = ra / rr, rb / rr
            if harm:
                # psi_h,dq(rho) = (hd, hq); (gd, gq) = d psi_h,dq / d rho + J psi_h,dq
                rho = math.atan2(rb, ra)
                hd = hq = gd = gq = 0.0
                for order, h_a, h_b, phase in harm:
                    arg = order * rho + phase
                    c_h, s_h = math.cos(arg), math.sin(arg)
                    hd += h_a * c_h
                    hq += h_b * s_h
                    gd -= order * h_a * s_h
                    gq += order * h_b * c_h
                gd, gq = gd - hq, gq + hd
                sa_i, sb_i = sa - (ca * hd - sn * hq), sb - (sn * hd + ca * hq)  # Psi_s - psi_h
            else:
                sa_i, sb_i = sa, sb
            if leak:  # saturating leakage: Psi_m by the 2-D Newton of _leak_solve
                br = ((sa_i, sb_i, c_s), (ra, rb, c_r))
                m0 = m_leak[0] or _leak_start(p, br, 0.0, 0.0)
                ma, mb, ((isa, isb), (ira, irb)), K, (h_s, h_r) = _leak_solve(
                    p, br, 0.0, 0.0, *m0)
                m_leak[0] = (ma, mb)
            else:
                # magnetizing flux from the fluxes
                wa, wb = sa_i * g_s + ra * g_r, sb_i * g_s + rb * g_r
                if linear:
                    ma, mb = kl * wa, kl * wb
                    q = kl
                    sc = kl
                else:
                    W = math.sqrt(wa * wa + wb * wb)
                    if W == 0.0:
                        ma = mb = 0.0
                        sc = q = 1.0 / (c + 1.0 / L1)
                    else:
                        m = m_prev[0]
                        if not m > 0.0:
                            m = W / (c + 1.0 / L1)
                        for _ in range(_NEWTON_MAX):
                            r = (m * inv_psi) ** k
                            dg = c + (1.0 + ak1 * r) / L1
                            dm = (c * m + m * (1.0 + a * r) / L1 - W) / dg
                            m -= dm
                            if m <= 0.0:
                                m = 0.5 * (m + dm)
                            if abs(dm) <= _NEWTON_TOL * m:
                                break
                        else:
                            raise ArithmeticError("magnetizing curve: Newton did not converge")
                        m_prev[0] = m
                        sc = m / W                                # Psi_m = sc * w
                        q = 1.0 / (c + (1.0 + ak1 * r) / L1)      # dm/dW (r of the last iterate)
                        ma, mb = sc * wa, sc * wb
                isa, isb = (sa_i - ma) * g_s, (sb_i - mb) * g_s
                ira, irb = (ra - ma) * g_r, (rb - mb) * g_r
            if hold_dq:
                ua, ub = ca * u0 - sn * u1, sn * u0 + ca * u1
            else:
                ua, ub = u0, u1
            w_el = n_p * om
            dsa, dsb = ua - R_s * isa, ub - R_s * isb
            dra, drb = -R_r * ira - w_el * rb, -R_r * irb + w_el * ra
            tq = 1.5 * n_p * (sa_i * isb - sb_i * isa)
            if imposed:
                dom = slope
            else:
                dom = (tq - (v_a + slope * tau) - fr * om) / J
            if harm:  # dpsi_h/dt = rho' rot(rho) (gd, gq)
                rho_dot = (ra * drb - rb * dra) / rr2
                dha, dhb = rho_dot * (ca * gd - sn * gq), rho_dot * (sn * gd + ca * gq)
                dsa_i, dsb_i = dsa - dha, dsb - dhb
                p_h = 1.5 * (isa * dha + isb * dhb)
            else:
                dsa_i, dsb_i, p_h = dsa, dsb, 0.0
            if leak:  # K dPsi_m/dt = H_s dPsi_s/dt + H_r dPsi_r/dt (F = 0 differentiated)
                va = h_s[0] * dsa_i + h_s[1] * dsb_i + h_r[0] * dra + h_r[1] * drb
                vb = h_s[1] * dsa_i + h_s[2] * dsb_i + h_r[1] * dra + h_r[2] * drb
                det = K[0] * K[2] - K[1] * K[1]
                dma, dmb = (K[2] * va - K[1] * vb) / det, (K[0] * vb - K[1] * va) / det
            else:
                # dPsi_m/dt = q (ŵ·ẇ) ŵ + sc (ẇ - (ŵ·ẇ) ŵ)
                dwa, dwb = dsa_i * g_s + dra * g_r, dsb_i * g_s + drb * g_r
                if linear:
                    dma, dmb = kl * dwa, kl * dwb
                else:
                    if W == 0.0:
                        dma, dmb = q * dwa, q * dwb
                    else:
                        ea, eb = wa / W, wb / W
                        rad = ea * dwa + eb * dwb
                        dma = sc * dwa + (q - sc) * rad * ea
                        dmb = sc * dwb + (q - sc) * rad * eb
            return (dsa, dsb, dra, drb, dom, om,  # theta_m: a quadrature, it does not enter
                    1.5 * (ua * isa + ub * isb),
                    1.5 * R_s * (isa * isa + isb * isb),
                    1.5 * R_r * (ira * ira + irb * irb),
                    tq * om,
                    1.5 * (dma * dma + dmb * dmb) / R_fe,
                    p_h)

        T = (tb - ta) * 1e-9
        sa, sb = self._ps
        ra, rb = self._pr
        om = v_a if imposed else self.omega_m
        k1 = f(0.0, sa, sb, ra, rb, om)
        # substep count: rotation rates and the leakage eigenvalue bound
        w_el = n_p * (abs(om) + abs(k1[4]) * T)
        r2 = ra * ra + rb * rb
        rho_dot = abs(ra * k1[3] - rb * k1[2]) / r2 if r2 > 0.0 else 0.0
        s2 = sa * sa + sb * sb
        sig_dot = abs(sa * k1[1] - sb * k1[0]) / s2 if s2 > 0.0 else 0.0
        lam = max(w_el, rho_dot, sig_dot, self._lam_leak)
        n = rk4_substeps(max(T * lam / _RK4_H, T * self._harm_rate * rho_dot / _RK4_H_HARM))
        x0, x1, x2, x3, x5, x4, e0, e1, e2, e3, e4, e5 = _RK4(
            f, T / n, n, 0.0, k1, sa, sb, ra, rb, om, self.theta_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        acc[0] += e0
        acc[1] += e1
        acc[2] += e2
        acc[3] += e3
        acc[4] += e4
        acc[5] += e5
        self._ps = (x0, x1)
        self._pr = (x2, x3)
        h_a, h_b = _harmonic_ab(p, x2, x3)
        i_a, i_b, *_ = _currents(p, x0 - h_a, x1 - h_b, x2, x3)
        self._is = (i_a, i_b)
        self.theta_m = x4
        self.omega_m = x5

    # --- iron-loss path (params.iron_loss): exponential Rosenbrock, Psi_m a state -------------

    def _fe_segment(self, u0: float, u1: float, ta: int, tb: int, acc: list) -> None:
        """One breakpoint-free segment with the R_Fe branch (module docstring, "Iron-loss
        branch"): exprb32 on ``x = (Psi_s, Psi_r, Psi_m, theta_m, omega_m, tau)`` with the exact
        Jacobian; the energy terms are the integrals of the power terms' second-order Taylor
        forms along the linearized flow of each substep (Van Loan's Gramian)."""
        p = self.params
        n_p, R_s, R_r, R_fe = p.n_p, p.R_s, p.R_r, p.R_fe
        g_s, g_r = 1.0 / p.L_s_sigma, 1.0 / p.L_r_sigma
        c = g_s + g_r
        k_t = 1.5 * n_p * g_r  # tau_M = -3/2 n_p Psi_r x i_r = k_t Psi_r x Psi_m
        mech = self.mechanics
        imposed = mech.imposed
        v_a, slope = mech.affine(ta, tb)  # imposed: speed; inertia: load torque
        J_m, fr = (1.0, 0.0) if imposed else (mech.J, mech.friction)
        ua, ub = u0, u1

        def f(x, jac: bool):
            """dx/dt; with ``jac`` also the Jacobian (9, 9) and the power terms' quadratic forms
            Q (5, 10, 10) in ``z = (x' - x, 1)``: e_in, e_cu_s, e_cu_r, e_mech, e_fe."""
            sa, sb, ra, rb, ma, mb, _, om, tau = x
            isa, isb = g_s * (sa - ma), g_s * (sb - mb)
            ira, irb = g_r * (ra - ma), g_r * (rb - mb)
            mm = math.hypot(ma, mb)
            sec, inc = _mag_sec_inc(p, mm)
            fa, fb = isa + ira - sec * ma, isb + irb - sec * mb  # i_Fe = i_s + i_r - i_mag
            tq = k_t * (ra * mb - rb * ma)
            w = n_p * om
            dom = slope if imposed else (tq - (v_a + slope * tau) - fr * om) / J_m
            F = np.array((ua - R_s * isa, ub - R_s * isb, -R_r * ira - w * rb, -R_r * irb + w * ra,
                          R_fe * fa, R_fe * fb, om, dom, 1.0))
            if not jac:
                return F
            t = (inc - sec) / (mm * mm) if mm > 0.0 else 0.0
            k11, k12, k22 = c + sec + t * ma * ma, t * ma * mb, c + sec + t * mb * mb  # -di_Fe/dm
            A = np.zeros((9, 9))
            A[0, 0] = A[1, 1] = -R_s * g_s
            A[0, 4] = A[1, 5] = R_s * g_s
            A[2, 2] = A[3, 3] = -R_r * g_r
            A[2, 4] = A[3, 5] = R_r * g_r
            A[2, 3], A[3, 2], A[2, 7], A[3, 7] = -w, w, -n_p * rb, n_p * ra
            A[4, 0] = A[5, 1] = R_fe * g_s
            A[4, 2] = A[5, 3] = R_fe * g_r
            A[4, 4], A[4, 5], A[5, 4], A[5, 5] = -R_fe * k11, -R_fe * k12, -R_fe * k12, -R_fe * k22
            A[6, 7] = 1.0
            dtq = np.array((0.0, 0.0, k_t * mb, -k_t * ma, -k_t * rb, k_t * ra, 0.0, 0.0, 0.0))
            if not imposed:
                A[7] = dtq / J_m
                A[7, 7], A[7, 8] = -fr / J_m, -slope / J_m
            # currents as affine maps of z: i_s, i_r exact, i_Fe linearized
            C_s, C_r, C_f = np.zeros((3, 2, 10))
            C_s[0, 0] = C_s[1, 1] = g_s
            C_s[0, 4] = C_s[1, 5] = -g_s
            C_s[:, 9] = isa, isb
            C_r[0, 2] = C_r[1, 3] = g_r
            C_r[0, 4] = C_r[1, 5] = -g_r
            C_r[:, 9] = ira, irb
            C_f[0, 0] = C_f[1, 1] = g_s
            C_f[0, 2] = C_f[1, 3] = g_r
            C_f[:, 4:6] = ((-k11, -k12), (-k12, -k22))
            C_f[:, 9] = fa, fb
            Q = np.zeros((5, 10, 10))
            lin = 0.75 * (ua * C_s[0] + ub * C_s[1])      # p_in = 3/2 u.i_s (affine), halved
            Q[0, 9] += lin
            Q[0, :, 9] += lin
            Q[1] = 1.5 * R_s * C_s.T @ C_s
            Q[2] = 1.5 * R_r * C_r.T @ C_r
            Q[4] = 1.5 * R_fe * C_f.T @ C_f
            # p_mech = tau_M omega_M to second order: tq om + om dtq.d + tq d_om
            # + om k_t (d_r x d_m) + d_om dtq.d
            lin = 0.5 * om * np.append(dtq, 0.0)
            lin[7] += 0.5 * tq
            Q[3, 9] += lin
            Q[3, :, 9] += lin
            Q[3, 9, 9] = tq * om
            Q[3, 2, 5] = Q[3, 5, 2] = 0.5 * om * k_t
            Q[3, 3, 4] = Q[3, 4, 3] = -0.5 * om * k_t
            Q[3, 7, :9] += 0.5 * dtq
            Q[3, :9, 7] += 0.5 * dtq
            return F, A, Q

        T = (tb - ta) * 1e-9
        sa, sb = self._ps
        ra, rb = self._pr
        ma, mb = self._pm
        x = np.array((sa, sb, ra, rb, ma, mb, self.theta_m, v_a if imposed else self.omega_m,
                      0.0))
        F, A, Q = f(x, True)
        # substep count: the RK4 rule's rotation rates and leakage eigenvalue (the R_Fe
        # eigenvalue is in the exponential, exact for the linearized system)
        w_el = n_p * (abs(x[7]) + abs(F[7]) * T)
        r2 = ra * ra + rb * rb
        rho_dot = abs(ra * F[3] - rb * F[2]) / r2 if r2 > 0.0 else 0.0
        s2 = sa * sa + sb * sb
        sig_dot = abs(sa * F[1] - sb * F[0]) / s2 if s2 > 0.0 else 0.0
        n = rk4_substeps(T * max(w_el, rho_dot, sig_dot, self._lam_leak) / _EXPRB_H)
        h = T / n
        At = np.zeros((10, 10))  # the linearized flow of z = (x' - x, 1): [[A, F], [0, 0]]
        M3 = np.zeros((12, 12))  # [[hA, 2hD, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]]
        M3[9, 10] = M3[10, 11] = 1.0
        e = np.zeros(5)
        for j in range(n):
            if j:
                F, A, Q = f(x, True)
            At[:9, :9] = A
            At[:9, 9] = F
            eAt, G = _flow_gram(At, h)
            e += np.einsum("kij,ij->k", Q, G)            # ∫ z'Qz dt = <Q, Gramian>
            U = x + eAt[:9, 9]                           # x + h phi1(hA) F
            M3[:9, :9] = h * A
            M3[:9, 9] = 2.0 * h * (f(U, False) - F - A @ (U - x))
            x = U + expm(M3)[:9, 11]                     # + 2h phi3(hA) (g(U) - g(x))
        for k in range(5):
            acc[k] += float(e[k])
        sa, sb, ra, rb, ma, mb = (float(v) for v in x[:6])
        self._ps = (sa, sb)
        self._pr = (ra, rb)
        self._pm = (ma, mb)
        self._is = (g_s * (sa - ma), g_s * (sb - mb))
        self.theta_m = float(x[6])
        self.omega_m = float(x[7])
