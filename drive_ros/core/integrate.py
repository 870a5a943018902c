"""The plant protocol and the fixed-step integrator the plants share.

A plant (:class:`Plant`) is a subsystem with a state, a held input per sampling period, outputs
(:meth:`Plant.analog`) and, inside its step, a derivative ``rhs(tau, *x)`` of its continuous
state. One sampling period is integrated by the plant's own rule:

- :func:`rk4`, classical fixed-step RK4, is the one general integrator: the
  :class:`~drive_ros.core.pmsm.PMSMPlant` when the speed is not constant on the period, the
  :class:`~drive_ros.core.pmsm_saturated.SaturatedPMSMPlant`, the
  :class:`~drive_ros.core.synrm.SynRMPlant` and the :class:`~drive_ros.core.im.IMPlant` without
  the iron-loss branch (every path but its exact one);
- exact or specialised integrators stay with the plant that needs them: the PMSM's exact
  zero-order-hold step at constant speed (``expm`` of the augmented system, ``pmsm.py``), the
  IM's exact step at constant speed (``im.py``) and the exponential Rosenbrock exprb32 of the IM's
  iron-loss branch (``IMPlant._fe_segment``).

The rounding of :func:`rk4` is part of the recorded bags: the order of the arithmetic below is the
one the plants have always used (``grouped=False`` is the PMSM's older form of the weighted sum).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol


class Plant(Protocol):
    """What the bench needs of a plant (the plants of ``pmsm.py``, ``pmsm_saturated.py``,
    ``synrm.py``, ``im.py``).

    Attributes: ``T_s`` (s) and ``T_s_ns`` (ns), the sampling period; ``t_ns`` (ns), the time of
    the state, ``k T_s``; ``theta_m`` (rad, unwrapped) and ``omega_m`` (rad/s), the mechanical
    states; ``mechanics``, the load (:mod:`drive_ros.core.mechanics`).
    """

    T_s: float
    T_s_ns: int
    t_ns: int
    theta_m: float
    omega_m: float

    def step(self, u) -> None:
        """Advance exactly one period ``[t_k, t_k + T_s)`` with the voltage ``u`` (V) held."""

    def analog(self) -> dict:
        """Outputs at ``t_ns``: at least ``i_abc`` (3,) A, ``i_dq`` (2,) A, ``theta_m`` rad,
        ``omega_m`` rad/s, ``torque`` N·m."""


def rk4(rhs: Callable[..., Sequence[float]], x: list[float], q: list[float], h: float, n: int,
        tau0: float = 0.0, k1: Sequence[float] | None = None,
        grouped: bool = True) -> tuple[list[float], list[float]]:
    """``n`` classical RK4 substeps of length ``h`` (s) from the state ``x`` at ``tau0`` (s).

    Parameters
    ----------
    rhs : callable
        ``rhs(tau, *x)``: the derivatives of the ``len(x)`` states, followed by the integrands of
        the ``len(q)`` quadratures (e.g. powers, W), which do not feed back.
    x, q : list of float
        States and quadratures (e.g. energies, J) at ``tau0``.
    h : float
        Substep length (s).
    n : int
        Number of substeps.
    tau0 : float
        Time of ``x`` (s), as ``rhs`` counts it.
    k1 : sequence of float, optional
        ``rhs(tau0, *x)`` if the caller has it already (it sized the substeps from it).
    grouped : bool
        Weighted sum ``k1 + 2 (k2 + k3) + k4`` (True) or ``k1 + 2 k2 + 2 k3 + k4`` (False, the
        PMSM's): equal in exact arithmetic, not in rounding.

    Returns
    -------
    (list of float, list of float)
        States and quadratures at ``tau0 + n h``.
    """
    h2, h6 = 0.5 * h, h / 6.0
    m = len(x)
    y = x + q
    for k in range(n):
        tau = tau0 + k * h
        if k or k1 is None:
            k1 = rhs(tau, *x)
        k2 = rhs(tau + h2, *[xi + h2 * ki for xi, ki in zip(x, k1)])
        k3 = rhs(tau + h2, *[xi + h2 * ki for xi, ki in zip(x, k2)])
        k4 = rhs(tau + h, *[xi + h * ki for xi, ki in zip(x, k3)])
        if grouped:
            y = [yi + h6 * (a + 2.0 * (b + c) + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
        else:
            y = [yi + h6 * (a + 2.0 * b + 2.0 * c + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
        x = y[:m]
    return x, y[m:]
