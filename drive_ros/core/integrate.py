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

The rounding of :func:`rk4` is part of the recorded bags: its arithmetic, in its order, is the one
of the loops the plants had each written (``grouped=False``: the PMSM's form of the weighted sum).
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Protocol, runtime_checkable


@runtime_checkable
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
    mechanics: object

    def step(self, u) -> None:
        """Advance exactly one period ``[t_k, t_k + T_s)`` with the voltage ``u`` (V) held."""

    def analog(self) -> dict:
        """Outputs at ``t_ns``: at least ``i_abc`` (3,) A, ``i_dq`` (2,) A, ``theta_m`` rad,
        ``omega_m`` rad/s, ``torque`` N·m."""


@functools.cache
def rk4(m: int, n_q: int = 0, grouped: bool = True) -> Callable[..., tuple[float, ...]]:
    """The classical fixed-step RK4 integrator for ``m`` states and ``n_q`` quadratures.

    Returns ``run(rhs, h, n, tau0, k1, *y)``: ``n`` RK4 substeps of length ``h`` (s) from
    ``y = (x_1 .. x_m, q_1 .. q_n_q)`` at ``tau0`` (s), returning ``y`` at ``tau0 + n h`` as a
    tuple. ``rhs(tau, *x)`` gives the derivatives of the ``m`` states, followed by the integrands
    of the ``n_q`` quadratures (e.g. powers, W, integrated into energies, J), which do not feed
    back; ``k1`` is ``rhs(tau0, *x)`` if the caller has it already (it sized the substeps from
    it), else None. ``grouped``: weighted sum ``k1 + 2 (k2 + k3) + k4`` (True) or
    ``k1 + 2 k2 + 2 k3 + k4`` (False, the PMSM's), equal in exact arithmetic, not in rounding.

    ``run`` is straight-line Python generated once per shape: per substep it does exactly the
    arithmetic below, in this order, without the lists and loops over the components a generic
    loop pays for (the plants' hand-written loops cost the same)."""
    if not (m >= 1 and n_q >= 0):
        raise ValueError(f"rk4: needs m >= 1 states and n_q >= 0 quadratures, got {m}, {n_q}")
    x = [f"x{i}" for i in range(m)]
    y = x + [f"q{j}" for j in range(n_q)]

    def slopes(k: str) -> str:  # the components of the slope k (a = k1, b = k2, c = k3, d = k4)
        return ", ".join(f"{k}{i}" for i in range(len(y)))

    def stage(k: str, step: str) -> str:
        return ", ".join(f"{xi} + {step} * {k}{i}" for i, xi in enumerate(x))

    def weighted(i: int) -> str:
        if grouped:
            return f"a{i} + 2.0 * (b{i} + c{i}) + d{i}"
        return f"a{i} + 2.0 * b{i} + 2.0 * c{i} + d{i}"

    lines = [f"def run(rhs, h, n, tau0, k1, {', '.join(y)}):",
             "    h2, h6 = 0.5 * h, h / 6.0",
             "    for k in range(n):",
             "        tau = tau0 + k * h",
             "        if k or k1 is None:",
             f"            k1 = rhs(tau, {', '.join(x)})",
             f"        {slopes('a')}, = k1",
             f"        {slopes('b')}, = rhs(tau + h2, {stage('a', 'h2')})",
             f"        {slopes('c')}, = rhs(tau + h2, {stage('b', 'h2')})",
             f"        {slopes('d')}, = rhs(tau + h, {stage('c', 'h')})",
             *(f"        {yi} += h6 * ({weighted(i)})" for i, yi in enumerate(y)),
             f"    return ({', '.join(y)},)"]
    scope: dict = {}
    exec("\n".join(lines), scope)  # noqa: S102 (source built above from integers only)
    return scope["run"]
