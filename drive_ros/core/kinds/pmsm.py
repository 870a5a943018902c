"""Kind ``pmsm``: the permanent-magnet synchronous machine (Table B.1, optional flux
harmonics), every current controller."""
from __future__ import annotations

from dataclasses import replace

from ..model import MachineParams, Scenario
from ..params import PMSMParams
from ..pmsm import PMSMPlant, period_substeps
from . import custom, deadbeat, fcs, mpc, openloop, pi
from .base import (MachineKind, harmonics, only_for, overridden, rated, rotor_angle, rotor_speed,
                   synchronous_plant)

# controller.type -> kind, in the order of the schema's choices
CONTROLLERS = {k.name: k for k in (pi.KIND, deadbeat.KIND, mpc.KIND, openloop.KIND, fcs.KIND,
                                   custom.KIND)}


def params(sc: Scenario) -> PMSMParams:
    """The true PMSM of ``machine.params`` with ``machine.harmonics``."""
    return PMSMParams(harmonics=harmonics(sc), **rated(sc.machine.params))


def model(sc: Scenario) -> PMSMParams:
    """The controller's copy: the machine without harmonics, then ``controller.params`` and
    ``controller.scale``."""
    return overridden(sc, replace(params(sc), harmonics=()))


def current_for_torque(p: PMSMParams, tau: float, i_d: float) -> tuple[float, float]:
    """(i_d, i_q) (A) for τ* (N·m): (2.27) without reluctance torque."""
    return i_d, p.i_q_for_torque(tau)


def substeps(sc: Scenario, p: PMSMParams, w_el: float, u: float) -> tuple[dict, str, str]:
    """RK4 sub-steps of :class:`PMSMPlant`'s step rule, the field and the time constant."""
    where = "machine.params" + (".L_d" if p.L_d <= p.L_q else ".L_q")
    return (period_substeps(p, sc.T_s, w_el), where,
            f"the electrical time constant min(L_d, L_q)/R_s = {min(p.L_d, p.L_q) / p.R_s:.3g} s")


KIND = MachineKind(
    "pmsm", "pmsm", MachineParams, params, "machine.params", model, "controller.params",
    synchronous_plant(PMSMPlant), CONTROLLERS, rotor_angle, rotor_speed,
    induced_flux=lambda p, a: p.psi_pm, current_for_torque=current_for_torque,
    stator_flux=lambda plant: plant.params.flux(plant.i_dq, plant.theta_el),
    exact=lambda sc: True, substeps=substeps, check=lambda sc: only_for(sc, "pmsm"),
    carrier=True)
