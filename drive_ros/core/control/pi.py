"""PI current controller in rotor (dq) coordinates, tuned by the symmetric optimum (seed
section 2.7).

Conventions: peak-valued space vectors, components ``[d, q]`` in rotor coordinates, SI units.
Timing (Fig. 2.4, lockstep): at ``t_k`` the current ``i[k]`` is measured,
:meth:`PICurrentController.step` computes ``u[k+1]`` from it, and ``u[k+1]`` is applied over
``[t_{k+1}, t_{k+2})``; ``i[k+2]`` is the first sample that sees it (computational + plant
delay = two steps).

Discretization of the PI (2.36), ``R(s) = V_R (1 + s T_n) / (s T_n)``: the integrator is replaced by
backward Euler, ``1/s -> T_s z / (z - 1)``, i.e. the integral includes the current error::

    x[k]   = x[k-1] + (V_R T_s / T_n) e[k]
    u[k+1] = V_R e[k] + x[k]

so ``C(z) = V_R ((1 + T_s/T_n) z - 1) / (z - 1)``, which with ``T_n = 8 T_s`` is
``V_R (9z - 8) / (8(z - 1))``. With the two-step delay and the Euler plant (2.32) this closed loop
has exactly the characteristic polynomial printed in (2.37),
``32z³ - 64z² + (32 + 9 L̂/L) z - 8 L̂/L`` (resistance terms aside); see
:mod:`drive_ros.core.analysis.pi_loop`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PITuning", "PICurrentController"]

# Relative size of the difference between computed and applied voltage below which the output is
# taken as unsaturated (guards the anti-windup against rounding in an externally applied value).
_SAT_TOL = 1e-9


_ndarray = np.ndarray


def _pair(x) -> tuple[float, float]:
    """The two components of a 2-vector (array_like) as floats."""
    if type(x) is _ndarray and x.ndim == 1:
        x = x.tolist()
    return float(x[0]), float(x[1])


def _clip_circle(u_d: float, u_q: float, u_max: float) -> tuple[float, float]:
    """Scale the vector ``(u_d, u_q)`` (V) back onto the circle of radius ``u_max`` (V) if it lies
    outside."""
    norm = math.hypot(u_d, u_q)
    if norm <= u_max:
        return u_d, u_q
    f = u_max / norm
    return u_d * f, u_q * f


@dataclass(frozen=True)
class PITuning:
    """Gains of the dq PI current controller (2.36).

    Attributes
    ----------
    V_R : tuple of float
        Proportional gains ``(V_R,d, V_R,q)`` (V/A).
    T_n : float
        Integral (reset) time (s), common to both axes.
    """

    V_R: tuple[float, float]
    T_n: float

    def __post_init__(self):
        if not (self.T_n > 0 and all(v > 0 for v in self.V_R)) or len(self.V_R) != 2:
            raise ValueError("PITuning needs two positive gains V_R (V/A) and T_n > 0 (s)")

    @classmethod
    def symmetric_optimum(cls, L_d: float, L_q: float, T_s: float) -> "PITuning":
        """Symmetric-optimum tuning of section 2.7: ``T_n = 8 T_s``, ``V_R = L / (4 T_s)`` per axis.

        This is the symmetric optimum ``T_n = 4 T_σ``, ``V_R = L / (2 T_σ)`` of the plant (2.35)
        with the two-step delay approximated as a lag ``T_σ = 2 T_s`` and the resistance neglected.

        Parameters
        ----------
        L_d, L_q : float
            Inductances assumed for tuning (H).
        T_s : float
            Sampling period of the current loop (s).
        """
        return cls((L_d / (4.0 * T_s), L_q / (4.0 * T_s)), 8.0 * T_s)


class PICurrentController:
    """Discrete dq PI current controller with anti-windup, optional decoupling and 2DoF feedforward.

    Parameters
    ----------
    L_d, L_q : float
        The controller's model inductances L̂_d, L̂_q (H); may differ from the plant's.
    R_s : float
        The controller's model stator resistance R̂ (Ω); used by the 2DoF feedforward only.
    psi_pm : float
        The controller's model PM flux linkage ψ̂_PM (Vs); used by the decoupling only.
    T_s : float
        Sampling period (s).
    u_max : float
        Radius of the circular voltage limit the controller clips its output to (V).
    tuning : PITuning, optional
        Gains; default :meth:`PITuning.symmetric_optimum` from ``L_d, L_q, T_s``.
    decoupling : bool
        Add the cross-coupling/back-EMF feedforward from the model and the measured current,
        ``u_d += -ω_el L̂_q i_q[k]``, ``u_q += ω_el (L̂_d i_d[k] + ψ̂_PM)``.
    two_dof : bool
        Two-degree-of-freedom structure (Fig. 2.9 text). A model feedforward makes the current
        follow the reference delayed by two steps, ``i_traj[k+2] = i*[k]``: inverting the Euler
        model (2.32) ``i[k+2] = (1 - T_s R̂/L̂) i[k+1] + (T_s/L̂) u[k+1]`` along that trajectory
        gives::

            u_ff[k+1] = (L̂/T_s) (i*[k] - i*[k-1]) + R̂ i*[k-1]

        and the PI acts on the deviation from the trajectory, ``e[k] = i*[k-2] - i[k]`` (the
        reference is delayed by two steps for the PI only; the feedforward uses ``i*[k]`` and
        ``i*[k-1]``). At nominal parameters ``e ≡ 0`` (up to the Euler/ZOH difference,
        O((R T_s/L)²)), so the step response is the two-step deadbeat response ``i[k] = i*[k-2]``
        and the PI has almost nothing to do.

    Notes
    -----
    Anti-windup is *conditional integration* on the voltage circle: :meth:`output` computes the
    unsaturated voltage and clips it to ``u_max`` without changing the state; :meth:`update`
    advances the integrator from the voltage actually applied (motulator-style split). If the
    applied voltage differs from the computed one, the component of the integrator increment along
    the excess ``u_unsat - u_applied`` (the direction that deepens saturation) is dropped; the
    tangential part and any part that leads out of saturation are integrated.
    :meth:`step` = :meth:`output` followed by :meth:`update` with the clipped output.
    """

    def __init__(self, L_d: float, L_q: float, R_s: float, psi_pm: float, T_s: float, u_max: float,
                 tuning: PITuning | None = None, decoupling: bool = False, two_dof: bool = False):
        if not (L_d > 0 and L_q > 0 and T_s > 0 and u_max > 0 and R_s >= 0):
            raise ValueError("need L_d, L_q, T_s, u_max > 0 and R_s >= 0")
        self.L = np.array([L_d, L_q], dtype=float)
        self.R_s = float(R_s)
        self.psi_pm = float(psi_pm)
        self.T_s = float(T_s)
        self.u_max = float(u_max)
        self.tuning = tuning if tuning is not None else PITuning.symmetric_optimum(L_d, L_q, T_s)
        self.decoupling = bool(decoupling)
        self.two_dof = bool(two_dof)
        self._V_R = np.array(self.tuning.V_R, dtype=float)
        self._K_iT = self._V_R * self.T_s / self.tuning.T_n  # integrator gain per sample (V/A)
        # the same constants as floats for the per-period arithmetic (done on floats, not arrays)
        self._Lf = tuple(self.L.tolist())
        self._L_Ts = tuple((self.L / self.T_s).tolist())
        self._V_Rf = tuple(self._V_R.tolist())
        self._K_iTf = tuple(self._K_iT.tolist())
        self.reset()

    def reset(self) -> None:
        """Zero the integrator, the reference history and the recorded signals."""
        # internal 2-vectors are (d, q) tuples of floats
        self._x = (0.0, 0.0)             # integrator state x[k-1] (V)
        self._ref_1 = (0.0, 0.0)         # i*[k-1] (A)
        self._ref_2 = (0.0, 0.0)         # i*[k-2] (A)
        self._pending = None             # (ref, dx, u_unsat) between output() and update()
        self._sig = {name: (0.0, 0.0) for name in
                     ("e_dq", "u_i_dq", "u_ff_dq", "u_dq_unsat", "u_dq_cmd")}

    def output(self, i_dq_meas, i_dq_ref, omega_el: float) -> np.ndarray:
        """Voltage ``u[k+1]`` (V, dq) from ``i[k]`` and ``i*[k]`` (A), clipped to ``u_max``; no
        state change.

        Parameters
        ----------
        i_dq_meas : array_like, shape (2,)
            Measured current ``i[k]`` (A).
        i_dq_ref : array_like, shape (2,)
            Reference ``i*[k]`` (A).
        omega_el : float
            Electrical angular speed (rad/s), used by the decoupling.
        """
        return np.array(self._output(i_dq_meas, i_dq_ref, omega_el))

    def _output(self, i_dq_meas, i_dq_ref, omega_el: float) -> tuple[float, float]:
        i_d, i_q = _pair(i_dq_meas)
        ref = r_d, r_q = _pair(i_dq_ref)
        ff_d = ff_q = 0.0
        if self.two_dof:
            e_d, e_q = self._ref_2[0] - i_d, self._ref_2[1] - i_q
            r1_d, r1_q = self._ref_1
            R = self.R_s
            ff_d += self._L_Ts[0] * (r_d - r1_d) + R * r1_d
            ff_q += self._L_Ts[1] * (r_q - r1_q) + R * r1_q
        else:
            e_d, e_q = r_d - i_d, r_q - i_q
        if self.decoupling:
            L_d, L_q = self._Lf
            ff_d += omega_el * (-L_q * i_q)
            ff_q += omega_el * (L_d * i_d + self.psi_pm)
        K_d, K_q = self._K_iTf
        V_d, V_q = self._V_Rf
        dx = dx_d, dx_q = K_d * e_d, K_q * e_q
        u_unsat = (V_d * e_d + self._x[0] + dx_d + ff_d, V_q * e_q + self._x[1] + dx_q + ff_q)
        u = _clip_circle(u_unsat[0], u_unsat[1], self.u_max)
        self._pending = (ref, dx, u_unsat)
        sig = self._sig
        sig["e_dq"] = (e_d, e_q)
        sig["u_ff_dq"] = (ff_d, ff_q)
        sig["u_dq_unsat"] = u_unsat
        return u

    def update(self, u_dq_applied) -> None:
        """Advance the state with the voltage actually applied for ``u[k+1]`` (V, dq); see Notes."""
        self._update(*_pair(u_dq_applied))

    def _update(self, a_d: float, a_q: float) -> None:
        if self._pending is None:
            raise RuntimeError("update() must follow output()")
        ref, (dx_d, dx_q), (un_d, un_q) = self._pending
        ex_d, ex_q = un_d - a_d, un_q - a_q
        norm = math.hypot(ex_d, ex_q)
        if norm > _SAT_TOL * max(1.0, math.hypot(un_d, un_q)):
            n_d, n_q = ex_d / norm, ex_q / norm
            p = max(0.0, dx_d * n_d + dx_q * n_q)
            dx_d, dx_q = dx_d - p * n_d, dx_q - p * n_q
        x = self._x = (self._x[0] + dx_d, self._x[1] + dx_q)
        self._ref_2, self._ref_1 = self._ref_1, ref
        self._pending = None
        sig = self._sig
        sig["u_i_dq"] = x
        sig["u_dq_cmd"] = (a_d, a_q)

    def step(self, i_dq_meas, i_dq_ref, omega_el: float) -> np.ndarray:
        """One control period: ``u[k+1]`` (V, dq) from ``i[k]``, ``i*[k]`` (A) and ``ω_el``
        (rad/s)."""
        u = self._output(i_dq_meas, i_dq_ref, omega_el)
        self._update(*u)
        return np.array(u)

    def signals(self) -> dict[str, np.ndarray]:
        """Internal signals of the last period (copies), for recording.

        ``e_dq`` PI error (A; ``i*[k-2] - i[k]`` with 2DoF), ``u_i_dq`` integrator state after the
        update (V), ``u_ff_dq`` feedforward part (2DoF + decoupling, V), ``u_dq_unsat`` output
        before the voltage limit (V), ``u_dq_cmd`` applied output (V).
        """
        return {k: np.array(v) for k, v in self._sig.items()}
