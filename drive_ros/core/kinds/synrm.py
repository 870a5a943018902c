"""Kind ``synrm``: the synchronous reluctance machine (``machine.synrm``, Fig. 4.15), with the
PI, deadbeat, open-loop and plug-in current controllers."""
from __future__ import annotations

import math

from ..model import MachineSynrm, Scenario, ScenarioError
from ..synrm import SynRMParams, SynRMPlant, period_substeps
from . import custom, deadbeat, openloop, pi
from .base import (MachineKind, harmonics, no_open_circuit, only_for, overridden, rated,
                   rotor_angle, rotor_speed, synchronous_plant)


def params(sc: Scenario) -> SynRMParams:
    """The true SynRM of ``machine.synrm.params`` with ``machine.harmonics``."""
    return SynRMParams(harmonics=harmonics(sc), **rated(sc.machine.synrm.params))


def model(sc: Scenario):
    """The controller's copy: the seed's linear model (L_d = 350 mH, L_q = 280 mH, ψ_PM = 0,
    :meth:`SynRMParams.linear_model`), then ``controller.params`` and ``controller.scale``."""
    return overridden(sc, params(sc).linear_model())


def synrm_current_for_torque(p, tau: float,
                             angle: float = math.radians(60.0)) -> tuple[float, float]:
    """(i_d, i_q) (A) for torque ``tau`` (N·m) at the current angle ``angle`` from the d axis
    (seed: 60°, Fig. 4.15) with the controller's linear reluctance model
    ``τ = 1.5 n_p (L_d - L_q) i_d i_q`` (ψ_PM = 0)."""
    k = 1.5 * p.n_p * (p.L_d - p.L_q) * math.cos(angle) * math.sin(angle)
    if not k > 0:
        raise ValueError("controller L_d must exceed L_q for SynRM torque control")
    i = math.sqrt(abs(tau) / k)
    return i * math.cos(angle), math.copysign(i * math.sin(angle), tau)


def current_for_torque(p, tau: float, i_d: float) -> tuple[float, float]:
    """(i_d, i_q) (A) at 60°, with ``references.i_d`` as a floor (premagnetization, Fig. 4.15
    c, d)."""
    i_d_mtpa, i_q = synrm_current_for_torque(p, tau)
    return max(i_d, i_d_mtpa), i_q


def substeps(sc: Scenario, p: SynRMParams, w_el: float, u: float) -> tuple[dict, str, str]:
    """RK4 sub-steps of :class:`SynRMPlant`'s step rule at a voltage ``u`` (V)."""
    try:
        need = period_substeps(p, sc.T_s, w_el, u)
    except ValueError as exc:
        raise ScenarioError("machine.synrm.params", f"no flux for rated current: {exc}") from None
    return need, "machine.synrm.params", ("R_s times the inverse inductance di/dpsi (up to "
                                          "rated current)")


def check(sc: Scenario) -> None:
    no_open_circuit(sc, "open_circuit is only modelled for the PMSM (machine.type synrm)")
    only_for(sc, "synrm")


def check_model(sc: Scenario, c) -> None:
    """The controller's model has reluctance torque."""
    if not c.L_d > c.L_q:
        raise ScenarioError("controller.params.L_d", f"the SynRM controller model needs "
                            f"L_d > L_q (reluctance torque), got {c.L_d} <= {c.L_q}")


KIND = MachineKind(
    "synrm", "synrm", MachineSynrm, params, "machine.synrm.params", model, "controller.params",
    synchronous_plant(SynRMPlant),
    {k.name: k for k in (pi.KIND, deadbeat.KIND, openloop.KIND, custom.KIND)},
    rotor_angle, rotor_speed, induced_flux=lambda p, a: math.hypot(*a["psi_dq"]),
    current_for_torque=current_for_torque, stator_flux=lambda plant: plant.psi_dq,
    exact=lambda sc: False, substeps=substeps, check=check, check_model=check_model)
