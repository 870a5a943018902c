"""Speed PI controller of the cascade (outer loop over a torque-controlled drive), SI units.

The speed loop runs every N current-loop periods; its own period ``T_s = N T_s,i`` is the one given
here. Discretization as in :mod:`drive_ros.core.control.pi`: backward-Euler integrator (the integral
includes the current error), ``x[k] = x[k-1] + K_p (T_s/T_i) e[k]``, ``τ*[k] = K_p e[k] + x[k]``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["SpeedPI"]


class SpeedPI:
    """Speed PI ``τ* = K_p (e + (1/T_i) ∫ e dt)`` with torque clamp and conditional integration.

    Parameters
    ----------
    K_p : float
        Proportional gain (N·m·s/rad).
    T_i : float
        Integral time (s).
    T_s : float
        Period of the speed loop (s), ``N`` times the current-loop period.
    tau_max : float
        Torque reference limit (N·m); the output is clamped to ``[-tau_max, tau_max]``.

    Notes
    -----
    Anti-windup: while the output is clamped, an integrator increment with the sign of the excess
    (which would deepen the saturation) is dropped; increments that lead out of saturation are kept.
    """

    def __init__(self, K_p: float, T_i: float, T_s: float, tau_max: float):
        if not (K_p > 0 and T_i > 0 and T_s > 0 and tau_max > 0):
            raise ValueError("need K_p, T_i, T_s, tau_max > 0")
        self.K_p = float(K_p)
        self.T_i = float(T_i)
        self.T_s = float(T_s)
        self.tau_max = float(tau_max)
        self.reset()

    @classmethod
    def symmetric_optimum(cls, J: float, T_sigma: float, T_s: float, tau_max: float,
                          a: float = 2.0) -> "SpeedPI":
        """Symmetric-optimum tuning ``K_p = J / (a T_σ)``, ``T_i = a² T_σ`` for the plant
        ``J dω/dt = τ``.

        Parameters
        ----------
        J : float
            Total inertia (kg·m²).
        T_sigma : float
            Equivalent small time constant (s) of everything between ``τ*`` and the speed the loop
            sees: the equivalent lag of the closed current loop (≈ 2 current periods for a two-step
            deadbeat-like response, more for the SO-tuned PI) plus the speed loop's own sampling and
            computation delay (≈ 1.5 ``T_s`` when ``τ*`` is computed from the sample at ``t_k`` and
            held over the next speed period).
        T_s : float
            Period of the speed loop (s).
        tau_max : float
            Torque limit (N·m).
        a : float
            Symmetric-optimum parameter (a = 2: phase margin ≈ 37°, crossover ``1/(a T_σ)``).
        """
        if not (a > 1 and T_sigma > 0 and J > 0):
            raise ValueError("need J > 0, T_sigma > 0 and a > 1")
        return cls(J / (a * T_sigma), a * a * T_sigma, T_s, tau_max)

    def reset(self) -> None:
        """Zero the integrator and the recorded signals."""
        self._x = 0.0
        self._e = 0.0
        self._tau_unsat = 0.0

    def step(self, omega_ref: float, omega_meas: float) -> float:
        """Torque reference τ* (N·m) from the speed reference and measurement (rad/s,
        mechanical)."""
        e = float(omega_ref) - float(omega_meas)
        dx = self.K_p * self.T_s / self.T_i * e
        tau_unsat = self.K_p * e + self._x + dx
        tau = float(np.clip(tau_unsat, -self.tau_max, self.tau_max))
        if (tau_unsat - tau) * dx <= 0.0:
            self._x += dx
        self._e, self._tau_unsat = e, tau_unsat
        return tau

    def signals(self) -> dict[str, float]:
        """Last speed error ``e`` (rad/s), integrator state ``tau_i`` and unclamped output
        ``tau_unsat`` (N·m)."""
        return {"e": self._e, "tau_i": self._x, "tau_unsat": self._tau_unsat}
