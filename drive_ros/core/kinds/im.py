"""Kind ``im``: the induction machine (Table B.2; optional main-flux and leakage saturation,
iron loss, flux harmonics), with its field-oriented PI and deadbeat controllers
(:mod:`.im_control`)."""
from __future__ import annotations

import math
from dataclasses import replace

from ..im import IMParams, IMPlant, LeakageSaturation, MagnetizingCurve, period_substeps
from ..model import MachineIm, Scenario, ScenarioError
from ..topics import IM_PLANT_TOPICS
from . import im_control
from .base import MachineKind, Record, harmonics, no_open_circuit, only_for, rated


def params(sc: Scenario) -> IMParams:
    """The true induction machine of a scenario (Table B.2, optional main-flux and leakage
    saturation)."""
    m = sc.machine.im
    sat, leak = m.saturation, m.leakage_saturation
    curve = MagnetizingCurve(a=sat.a, k=sat.k) if sat.enabled else None
    leakage = LeakageSaturation(leak.i_knee, leak.ratio) if leak.enabled else None
    return IMParams(saturation=curve, harmonics=harmonics(sc), leakage=leakage,
                    iron_loss=m.iron_loss.enabled, **rated(m.params))


def model(sc: Scenario) -> IMParams:
    """The controller's copy: Table B.2 with the secant L_m and linear magnetics (section 2.6:
    the controller's L_m is the secant inductance at rated flux), then ``controller.im.scale``
    (``L_sigma`` scales both leakage inductances)."""
    p, f = params(sc), sc.controller.im.scale
    L_m = p.L_m * f.L_m
    return replace(p, saturation=None, harmonics=(), leakage=None, iron_loss=False,
                   R_s=p.R_s * f.R_s, R_r=p.R_r * f.R_r, L_m=L_m,
                   L_s=L_m + p.L_s_sigma * f.L_sigma, L_r=L_m + p.L_r_sigma * f.L_sigma)


def im_initial_state(params: IMParams, init, omega_m: float):
    """(i_s0, psi_r0) αβ of the IM at t = 0: demagnetized with ``initial.psi_r = 0`` (then
    ``initial.i_d``/``i_q`` along α/β), else the steady state of that flux along α at
    ``initial.i_q`` (flux frame) and the initial speed (:meth:`IMParams.steady_state`)."""
    if init.psi_r == 0.0:
        return (init.i_d, init.i_q), (0.0, 0.0)
    ss = params.steady_state(init.psi_r, init.i_q, omega_m)
    return (ss["i_sd"], ss["i_sq"]), (init.psi_r, 0.0)


def plant(sc: Scenario, p: IMParams, mech) -> IMPlant:
    init = sc.machine.initial
    i_s0, psi_r0 = im_initial_state(p, init, mech.omega_at(0) if mech.imposed else 0.0)
    return IMPlant(p, sc.T_s, mech, hold=sc.inverter.hold, i_s0=i_s0, psi_r0=psi_r0,
                   theta_m0=init.theta_m)


class EnergyAccount:
    """The energy account over [0, t_k) (J): e_in, e_cu_s, e_cu_r, e_mech, e_fe."""

    def __init__(self):
        self.energy = [0.0] * 5

    def update(self, plant: IMPlant) -> None:
        """Add the period just integrated."""
        b = plant.power_balance()
        for j, key in enumerate(("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe")):
            self.energy[j] += b[key]

    def records(self, t: int, a: dict, plant: IMPlant) -> list[Record]:
        """True rotor flux and the account: ``energy_in`` = (electrical input ∫3/2 u·i, air-gap
        power to the shaft ∫τω, stored magnetic energy at t_k), ``energy_loss`` = (stator
        copper, rotor copper, iron loss: the estimate with R_Fe, or with
        ``machine.im.iron_loss`` the R_Fe branch's dissipation)."""
        e = self.energy
        return [("psi_r_ab", t, (float(a["psi_r_ab"][0]), float(a["psi_r_ab"][1]),
                                 float(a["psi_r"]))),
                ("energy_in", t, (e[0], e[3], float(plant.stored_energy()))),
                ("energy_loss", t, (e[1], e[2], e[4]))]


def exact(sc: Scenario) -> bool:
    m = sc.machine
    return not (m.harmonics or m.im.saturation.enabled or m.im.leakage_saturation.enabled
                or m.im.iron_loss.enabled) and sc.inverter.hold == "ab"


def substeps(sc: Scenario, p: IMParams, w_el: float, u: float) -> tuple[dict, str, str]:
    """RK4 sub-steps of :class:`IMPlant`'s step rule, the field and the time constant."""
    where = "machine.im.params"
    tau_el = ("the leakage time constant (L_s + L_r - 2 L_m)/(R_s + R_r) = "
              f"{(p.L_s_sigma + p.L_r_sigma) / (p.R_s + p.R_r):.3g} s")
    if p.leakage is not None:
        where = "machine.im.leakage_saturation.ratio"
        tau_el = ("the saturated leakage time constant ratio (L_s + L_r - 2 L_m)/(R_s + R_r) "
                  f"= {p.leakage.ratio * (p.L_s_sigma + p.L_r_sigma) / (p.R_s + p.R_r):.3g} s")
    return period_substeps(p, sc.T_s, w_el), where, tau_el


def check(sc: Scenario) -> None:
    """No open circuit; the iron loss alone; an αβ hold; harmonics need a magnetized start."""
    no_open_circuit(sc, "open_circuit is only modelled for the PMSM (machine.type im)")
    only_for(sc, "im")
    m = sc.machine
    if m.im.iron_loss.enabled and (m.harmonics or m.im.leakage_saturation.enabled):
        raise ScenarioError("machine.im.iron_loss.enabled", "is not modelled together with "
                            "machine.harmonics or machine.im.leakage_saturation")
    if sc.inverter.hold != "ab":
        raise ScenarioError("inverter.hold", "the induction machine needs hold: ab")
    if m.harmonics and m.initial.psi_r == 0.0:
        raise ScenarioError("machine.initial.psi_r", "must be > 0 with machine.harmonics "
                            "(the IM's harmonic flux is fixed to the rotor-flux angle)")


KIND = MachineKind(
    "im", "im", MachineIm, params, "machine.im.params", model, "controller.im.scale", plant,
    {"pi": im_control.PI, "deadbeat": im_control.DEADBEAT},
    frame_angle=lambda p, a: float(a["theta_psi"]),
    frame_speed=lambda p, a: 0.0,  # the flux frame's speed is not a plant state
    induced_flux=lambda p, a: float(a["psi_r"]),
    current_for_torque=lambda p, tau, i_d: (i_d, math.nan),  # i_sq from τ* in the controller
    stator_flux=lambda plant: plant.psi_s_ab, exact=exact, substeps=substeps, check=check,
    account=EnergyAccount, plant_topics=tuple(IM_PLANT_TOPICS),
    external_controller=False)  # its dq frame is the controller's own flux observer's
