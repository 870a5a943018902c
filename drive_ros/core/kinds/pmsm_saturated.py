"""Kind ``pmsm_saturated``: the FCS bench's PMSM with q-axis saturation (``machine.type: pmsm``
with ``machine.saturation_q.enabled``, Appendix E), every current controller."""
from __future__ import annotations

from ..model import MachineSaturationQ, Scenario, ScenarioError
from ..params import PMSMParams
from ..pmsm_saturated import QAxisSaturation, SaturatedPMSMPlant, period_substeps
from . import pmsm
from .base import MachineKind, no_open_circuit, only_for


def saturation(sc: Scenario) -> QAxisSaturation:
    sat = sc.machine.saturation_q
    return QAxisSaturation(sat.psi_knee, sat.order)


def plant(sc: Scenario, params: PMSMParams, mech) -> SaturatedPMSMPlant:
    init = sc.machine.initial
    return SaturatedPMSMPlant(params, sc.T_s, mech, saturation(sc), i_dq0=(init.i_d, init.i_q),
                              theta_m0=init.theta_m)


def substeps(sc: Scenario, p: PMSMParams, w_el: float, u: float) -> tuple[dict, str, str]:
    """RK4 sub-steps of :class:`SaturatedPMSMPlant`'s step rule at a voltage ``u`` (V)."""
    return (period_substeps(p, saturation(sc), sc.T_s, w_el, u), "machine.saturation_q",
            "R_s times the inverse inductance di/dpsi (at rated current)")


def check(sc: Scenario) -> None:
    """No harmonics, an αβ hold, no open circuit (not modelled with the saturation)."""
    if sc.machine.harmonics:
        raise ScenarioError("machine.harmonics", "not modelled with machine.saturation_q")
    if sc.inverter.hold != "ab":
        raise ScenarioError("inverter.hold", "machine.saturation_q needs hold: ab")
    no_open_circuit(sc, "open_circuit is not modelled with machine.saturation_q")
    only_for(sc, "pmsm")


KIND = MachineKind(
    "pmsm_saturated", "pmsm", MachineSaturationQ, pmsm.params, "machine.params", pmsm.model,
    "controller.params", plant, pmsm.CONTROLLERS, pmsm.KIND.frame_angle, pmsm.KIND.frame_speed,
    induced_flux=pmsm.KIND.induced_flux, current_for_torque=pmsm.current_for_torque,
    stator_flux=lambda plant: plant.psi_dq, exact=lambda sc: False, substeps=substeps,
    check=check)
