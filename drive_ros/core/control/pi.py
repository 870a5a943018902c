"""PI current controller in rotor (dq) coordinates, tuned by the symmetric optimum (seed section 2.7).

Conventions: peak-valued space vectors, components ``[d, q]`` in rotor coordinates, SI units.
Timing (Fig. 2.4, lockstep): at ``t_k`` the current ``i[k]`` is measured, :meth:`PICurrentController.step`
computes ``u[k+1]`` from it, and ``u[k+1]`` is applied over ``[t_{k+1}, t_{k+2})``; ``i[k+2]`` is the
first sample that sees it (computational + plant delay = two steps).

Discretization of the PI (2.36), ``R(s) = V_R (1 + s T_n) / (s T_n)``: the integrator is replaced by
backward Euler, ``1/s -> T_s z / (z - 1)``, i.e. the integral includes the current error::

    x[k]   = x[k-1] + (V_R T_s / T_n) e[k]
    u[k+1] = V_R e[k] + x[k]

so ``C(z) = V_R ((1 + T_s/T_n) z - 1) / (z - 1)``, which with ``T_n = 8 T_s`` is ``V_R (9z - 8) / (8(z - 1))``.
With the two-step delay and the Euler plant (2.32) this closed loop has exactly the characteristic
polynomial printed in (2.37), ``32z³ - 64z² + (32 + 9 L̂/L) z - 8 L̂/L`` (resistance terms aside);
see :mod:`drive_ros.core.analysis.pi_loop`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PITuning", "PICurrentController"]

# Relative size of the difference between computed and applied voltage below which the output is
# taken as unsaturated (guards the anti-windup against rounding in an externally applied value).
_SAT_TOL = 1e-9


def _clip_circle(u: np.ndarray, u_max: float) -> np.ndarray:
    """Scale the vector ``u`` (V) back onto the circle of radius ``u_max`` (V) if it lies outside."""
    norm = float(np.hypot(u[0], u[1]))
    if norm <= u_max:
        return u.copy()
    return u * (u_max / norm)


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

        This is the symmetric optimum ``T_n = 4 T_σ``, ``V_R = L / (2 T_σ)`` of the plant (2.35) with the
        two-step delay approximated as a lag ``T_σ = 2 T_s`` and the resistance neglected.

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
        Two-degree-of-freedom structure (Fig. 2.9 text). A model feedforward makes the current follow
        the reference delayed by two steps, ``i_traj[k+2] = i*[k]``: inverting the Euler model (2.32)
        ``i[k+2] = (1 - T_s R̂/L̂) i[k+1] + (T_s/L̂) u[k+1]`` along that trajectory gives::

            u_ff[k+1] = (L̂/T_s) (i*[k] - i*[k-1]) + R̂ i*[k-1]

        and the PI acts on the deviation from the trajectory, ``e[k] = i*[k-2] - i[k]`` (the reference
        is delayed by two steps for the PI only; the feedforward uses ``i*[k]`` and ``i*[k-1]``). At
        nominal parameters ``e ≡ 0`` (up to the Euler/ZOH difference, O((R T_s/L)²)), so the step
        response is the two-step deadbeat response ``i[k] = i*[k-2]`` and the PI has almost nothing to do.

    Notes
    -----
    Anti-windup is *conditional integration* on the voltage circle: :meth:`output` computes the
    unsaturated voltage and clips it to ``u_max`` without changing the state; :meth:`update` advances
    the integrator from the voltage actually applied (motulator-style split). If the applied voltage
    differs from the computed one, the component of the integrator increment along the excess
    ``u_unsat - u_applied`` (the direction that deepens saturation) is dropped; the tangential part
    and any part that leads out of saturation are integrated. :meth:`step` = :meth:`output` followed by
    :meth:`update` with the clipped output.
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
        self.reset()

    def reset(self) -> None:
        """Zero the integrator, the reference history and the recorded signals."""
        self._x = np.zeros(2)            # integrator state x[k-1] (V)
        self._ref_1 = np.zeros(2)        # i*[k-1] (A)
        self._ref_2 = np.zeros(2)        # i*[k-2] (A)
        self._pending = None             # (ref, dx, u_unsat) between output() and update()
        self._sig = {name: np.zeros(2) for name in
                     ("e_dq", "u_i_dq", "u_ff_dq", "u_dq_unsat", "u_dq_cmd")}

    def output(self, i_dq_meas, i_dq_ref, omega_el: float) -> np.ndarray:
        """Voltage ``u[k+1]`` (V, dq) from ``i[k]`` and ``i*[k]`` (A), clipped to ``u_max``; no state change.

        Parameters
        ----------
        i_dq_meas : array_like, shape (2,)
            Measured current ``i[k]`` (A).
        i_dq_ref : array_like, shape (2,)
            Reference ``i*[k]`` (A).
        omega_el : float
            Electrical angular speed (rad/s), used by the decoupling.
        """
        i = np.asarray(i_dq_meas, dtype=float)
        ref = np.asarray(i_dq_ref, dtype=float)
        u_ff = np.zeros(2)
        if self.two_dof:
            e = self._ref_2 - i
            u_ff += self.L / self.T_s * (ref - self._ref_1) + self.R_s * self._ref_1
        else:
            e = ref - i
        if self.decoupling:
            u_ff += omega_el * np.array([-self.L[1] * i[1], self.L[0] * i[0] + self.psi_pm])
        dx = self._K_iT * e
        u_unsat = self._V_R * e + self._x + dx + u_ff
        u = _clip_circle(u_unsat, self.u_max)
        self._pending = (ref, dx, u_unsat)
        self._sig.update(e_dq=e, u_ff_dq=u_ff, u_dq_unsat=u_unsat)
        return u

    def update(self, u_dq_applied) -> None:
        """Advance the state with the voltage actually applied for ``u[k+1]`` (V, dq); see Notes."""
        if self._pending is None:
            raise RuntimeError("update() must follow output()")
        ref, dx, u_unsat = self._pending
        u_applied = np.asarray(u_dq_applied, dtype=float)
        excess = u_unsat - u_applied
        norm = float(np.hypot(excess[0], excess[1]))
        if norm > _SAT_TOL * max(1.0, float(np.hypot(u_unsat[0], u_unsat[1]))):
            n = excess / norm
            dx = dx - max(0.0, float(dx @ n)) * n
        self._x = self._x + dx
        self._ref_2, self._ref_1 = self._ref_1, ref
        self._pending = None
        self._sig.update(u_i_dq=self._x.copy(), u_dq_cmd=u_applied.copy())

    def step(self, i_dq_meas, i_dq_ref, omega_el: float) -> np.ndarray:
        """One control period: ``u[k+1]`` (V, dq) from ``i[k]``, ``i*[k]`` (A) and ``ω_el`` (rad/s)."""
        u = self.output(i_dq_meas, i_dq_ref, omega_el)
        self.update(u)
        return u

    def signals(self) -> dict[str, np.ndarray]:
        """Internal signals of the last period (copies), for recording.

        ``e_dq`` PI error (A; ``i*[k-2] - i[k]`` with 2DoF), ``u_i_dq`` integrator state after the update
        (V), ``u_ff_dq`` feedforward part (2DoF + decoupling, V), ``u_dq_unsat`` output before the
        voltage limit (V), ``u_dq_cmd`` applied output (V).
        """
        return {k: v.copy() for k, v in self._sig.items()}
