"""PMSM parameters: flux linkage (2.7) and torque (2.10), defaults from Table B.1.

Table B.1 of the seed (Merkes MT5 1050), the defaults of :class:`PMSMParams`:

============  ===========================  =========  ===================
field         quantity                     unit       default (Table B.1)
============  ===========================  =========  ===================
R_s           stator resistance            Ω          0.92
L_d           d-axis inductance            H          4.8e-3
L_q           q-axis inductance            H          7.2e-3
psi_pm        PM flux linkage (peak)       Vs         0.334
n_p           pole pairs                   –          3
k_fe          hysteresis loss constant     A/Vs       1.27
i_rated       rated current (peak)         A          8.0
tau_rated     rated torque                 N·m        10.5
omega_rated   rated speed (mechanical)     rad/s      3000 rpm = 314.159…
u_rated       rated voltage (peak)         V          560
harmonics     dq flux harmonics            –          () (none)
============  ===========================  =========  ===================

Table B.1 also lists the rated power 2760 W, which is not a model parameter.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np


def _require(cond: bool, field: str, msg: str) -> None:
    if not cond:
        raise ValueError(f"{field}: {msg}")


def _finite(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)


@dataclass(frozen=True)
class FluxHarmonic:
    """A flux-linkage harmonic seen in the rotor (dq) frame, added to (2.7).

    ``psi_h = [psi_d * cos(order * theta_el + phase), psi_q * sin(order * theta_el + phase)]``.

    Parameters
    ----------
    order : int
        Multiple of ``theta_el`` in the dq frame (e.g. 6 or 12 for the 5th/7th and 11th/13th
        stator-frame harmonics of a three-phase machine), ≥ 1.
    psi_d, psi_q : float
        Amplitudes on the d and q axes (Vs).
    phase : float
        Phase (rad).
    """

    order: int
    psi_d: float
    psi_q: float
    phase: float = 0.0

    def __post_init__(self):
        _require(isinstance(self.order, numbers.Integral) and not isinstance(self.order, bool)
                 and self.order >= 1, "order", "must be an integer >= 1")
        object.__setattr__(self, "order", int(self.order))
        for name in ("psi_d", "psi_q", "phase"):
            _require(_finite(getattr(self, name)), name, "must be a finite number")


@dataclass(frozen=True)
class PMSMParams:
    """PMSM model parameters (SI, peak values); defaults are Table B.1 (see module docstring)."""

    R_s: float = 0.92
    L_d: float = 4.8e-3
    L_q: float = 7.2e-3
    psi_pm: float = 0.334
    n_p: int = 3
    k_fe: float = 1.27
    i_rated: float = 8.0
    tau_rated: float = 10.5
    omega_rated: float = 3000.0 * 2.0 * math.pi / 60.0
    u_rated: float = 560.0
    harmonics: tuple[FluxHarmonic, ...] = ()

    def __post_init__(self):
        for name in ("R_s", "L_d", "L_q", "i_rated", "tau_rated", "omega_rated", "u_rated"):
            v = getattr(self, name)
            _require(_finite(v) and v > 0, name, f"must be a finite number > 0, got {v!r}")
        for name in ("psi_pm", "k_fe"):
            v = getattr(self, name)
            _require(_finite(v) and v >= 0, name, f"must be a finite number >= 0, got {v!r}")
        _require(isinstance(self.n_p, numbers.Integral) and not isinstance(self.n_p, bool)
                 and self.n_p >= 1, "n_p", f"must be an integer >= 1, got {self.n_p!r}")
        object.__setattr__(self, "n_p", int(self.n_p))
        harmonics = tuple(self.harmonics)
        _require(all(isinstance(h, FluxHarmonic) for h in harmonics), "harmonics",
                 "must be a sequence of FluxHarmonic")
        object.__setattr__(self, "harmonics", harmonics)

    def flux(self, i_dq, theta_el: float) -> np.ndarray:
        """Stator flux linkage ``Psi_dq`` (Vs), shape (2,): (2.7) plus the flux harmonics.

        Parameters
        ----------
        i_dq : array_like, shape (2,)
            Stator current in rotor coordinates (A).
        theta_el : float
            Electrical rotor angle (rad); only the harmonics depend on it.
        """
        return np.array(self._flux(float(i_dq[0]), float(i_dq[1]), theta_el))

    def _flux(self, i_d: float, i_q: float, theta_el: float) -> tuple[float, float]:
        psi_d = self.L_d * i_d + self.psi_pm
        psi_q = self.L_q * i_q
        for h in self.harmonics:
            arg = h.order * theta_el + h.phase
            psi_d += h.psi_d * math.cos(arg)
            psi_q += h.psi_q * math.sin(arg)
        return psi_d, psi_q

    def torque(self, i_dq, theta_el: float = 0.0) -> float:
        """Air-gap torque ``1.5 n_p (psi_d i_q - psi_q i_d)`` (N·m).

        Without harmonics this is (2.10),
        ``1.5 n_p psi_pm i_q + 1.5 n_p (L_d - L_q) i_d i_q``.
        """
        i_d, i_q = float(i_dq[0]), float(i_dq[1])
        psi_d, psi_q = self._flux(i_d, i_q, theta_el)
        return 1.5 * self.n_p * (psi_d * i_q - psi_q * i_d)

    def i_q_for_torque(self, tau: float) -> float:
        """q current (A) for torque ``tau`` (N·m), ``tau / (1.5 n_p psi_pm)``, reluctance torque
        neglected (the controllers' conversion)."""
        if not self.psi_pm > 0:
            raise ValueError("psi_pm: must be > 0 to convert torque to i_q")
        return tau / (1.5 * self.n_p * self.psi_pm)


TABLE_B1 = PMSMParams()
