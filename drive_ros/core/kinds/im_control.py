"""Kinds ``im_pi`` and ``im_deadbeat``: the induction machine's field-oriented current
controllers (``controller.type`` ``pi`` / ``deadbeat`` with ``machine.type: im``), the flux
observer (4.5)-(4.8), the deadbeat flux loop (4.13)/(4.14) and the efficiency optimizer of
chapter 6 (``controller.im.optimizer``), on the plug-in contract.

Their dq frame is the observer's rotor-flux frame, not the encoder's: the law gives the
bench's common records itself (``common_records``, :mod:`drive_ros.core.control.contract`).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..control.contract import Period, Setup
from ..control.im_control import IMFieldOrientedController, IMPIController
from ..efficiency import EfficiencyOptimizer
from ..model import ControllerIm, Scenario, ScenarioError
from ..profiles import Profile
from ..topics import DEADBEAT_TOPICS, IM_CONTROLLER_TOPICS, IM_OPTIMIZER_TOPICS
from .base import ControllerKind, Record
from .deadbeat import deadbeat_limit

# IMFieldOrientedController.signals() key -> (topic, stamp offset in periods)
IM_DEADBEAT_SIGNALS = {"u_r": ("u_r_dq_cmd", 1), "e_hat": ("e_s_dq_est", 1),
                       "i_pred": ("i_s_dq_pred", 1), "i_fb": ("i_s_dq_fb", 1),
                       "i_s_dq_ref_gov": ("i_s_dq_ref_gov", 0)}


def im_controller(sc: Scenario, p, u_max: float):
    """The IM's field-oriented controller: deadbeat (4.9)-(4.14) or the PI baseline, with the
    controller's model ``p`` and voltage circle ``u_max`` (V)."""
    c = sc.controller
    im = c.im
    psi0 = im.observer_psi_r0
    psi0 = sc.machine.initial.psi_r if psi0 is None else psi0
    common = {"xi": im.xi, "angle_advance": c.angle_advance, "psi_r_ab0": (psi0, 0.0)}
    if c.type == "pi":
        return IMPIController(p, sc.T_s, u_max, **common)
    db = c.deadbeat
    f = im.sigma_Ls_scale  # σ'L_s' = f σL_s with L_m, L_r kept: L_s' = L_s + (f - 1) σL_s
    current = replace(p, L_s=p.L_s + (f - 1.0) * p.sigma * p.L_s) if f != 1.0 else None
    return IMFieldOrientedController(
        p, sc.T_s, deadbeat_limit(sc, u_max),
        q=tuple(db.q) if isinstance(db.q, list) else db.q,
        T_LP=3.0 * sc.T_s if db.T_LP is None else db.T_LP,
        flux_control=im.flux_control, i_sd_limit=tuple(im.i_sd_limit),
        flux_delay_compensation=im.flux_delay_compensation, estimator=db.estimator,
        delay_compensation=db.delay_compensation, governor=db.governor,
        current_params=current, i_sq_limit=im.i_sq_limit, **common)


def _v3(v, z=0.0) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(z))


class IMLaw:
    """Field orientation from the flux observer, in αβ.

    Inputs from the :class:`Period`: the αβ sample, the encoder's ω_m and θ_m, τ* (``tau_ref``)
    and, when ``references.i_q`` applies, i_sq* (``i_dq_ref[1]``; NaN: from τ* by (2.27) with the
    observed flux). The rotor-flux reference is the law's own: ``references.psi_r``, or with the
    efficiency optimizer (chapter 6, Fig. 6.4) its (near-)optimal trajectory, and then the torque
    request τ* becomes the transient (6.23). The trajectory starts at the observer's flux
    predicted to the instant the new reference cannot change any more (the flux the deadbeat flux
    law (4.13) is applied to, Ψ_rd[k+2|k]; starting at ψ̃[k|k-1] instead, three periods before the
    flux the reference sets, the loop splits into three undamped interleaved ones: a period-3
    i_sd chatter); both go to the deadbeat flux and current controllers (the torque → i_sq
    conversion (2.27) with the observed flux raises i_sq while the flux lags, the saturation law
    of 6.3.1).
    """

    frame = "ab"

    def __init__(self, sc: Scenario, setup: Setup):
        p = setup.params
        self.law = im_controller(sc, p, setup.u_max)
        opt = sc.controller.im.optimizer
        self.optimizer = None if opt.mode == "off" else EfficiencyOptimizer(
            p, setup.T_s, opt.mode, lam=opt.lam, psi_min=opt.psi_min, i_max=opt.i_max)
        refs = sc.references
        self.psi_r_ref = Profile.from_points(refs.psi_r, refs.interp)
        self.speed_mode = sc.speed_control.enabled
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.signals = IM_DEADBEAT_SIGNALS if sc.controller.type == "deadbeat" else {}
        self.flux_loop = getattr(self.law, "flux", None) is not None  # deadbeat flux control
        self._period = None  # (sig, psi_ref, tau, optimizer record) of the last step

    def step(self, p: Period) -> np.ndarray:
        tau, i_q_ref = p.tau_ref, p.i_dq_ref.tolist()[1]
        if self.optimizer is not None:
            opt, plan = self.optimizer, []
            tau_opt = opt.torque_next(tau)

            def psi_ref(psi_start: float) -> float:
                plan.append(opt.step(psi_start, tau, p.omega_m))
                return plan[0][0]

            refs = {"tau_ref": tau_opt} if math.isnan(i_q_ref) else {"i_sq_ref": i_q_ref}
            u_ab = self.law.step(p.i_ab, p.theta_m, p.omega_m, psi_r_ref=psi_ref, **refs)
            psi_ref, tau, info = plan[0]
            opt_rec = [("psi_r_opt", p.t_ns, (info["mu"], float(info["n_iter"]),
                                               info["psi_end"]))]
        else:
            psi_ref, opt_rec = self.psi_r_ref.value(p.t_ns), []
            refs = {"tau_ref": tau} if math.isnan(i_q_ref) else {"i_sq_ref": i_q_ref}
            u_ab = self.law.step(p.i_ab, p.theta_m, p.omega_m, psi_r_ref=psi_ref, **refs)
        self._period = (self.law.signals(), psi_ref, tau, opt_rec)
        return u_ab

    def common_records(self, p: Period, u_ab) -> list[Record]:
        """The bench's common records in the flux frame: measured current, reference and
        command (stamped t_k+1), and with torque control the torque applied."""
        sig, _psi_ref, tau, _opt = self._period
        t1 = p.t_ns + self.T_s_ns
        out = [("i_s_dq_meas", p.t_ns, _v3(sig["i_s_dq"])),
               ("i_s_dq_ref", p.t_ns, _v3(sig["i_s_dq_ref"])),
               ("u_s_dq_cmd", t1, _v3(sig["u_s_dq"])),
               ("u_s_ab_cmd", t1, (float(u_ab[0]), float(u_ab[1]), 0.0))]
        if not self.speed_mode:
            out.append(("rotor_ref", p.t_ns, (0.0, 0.0, float(tau))))
        return out

    def records(self, t_ns: int) -> list[Record]:
        """Observed flux, flux reference, the deadbeat's signals, the optimizer's record."""
        sig, psi_ref, _tau, opt_rec = self._period
        e_flux = float(sig["e_flux_hat"]) if self.flux_loop else 0.0
        out = [("psi_r_ab_est", t_ns + self.T_s_ns, _v3(sig["psi_r_ab_est"], sig["psi_rd_est"])),
               ("psi_r_ref", t_ns, (float(psi_ref), e_flux, 0.0))]
        for key, (topic, offset) in self.signals.items():
            out.append((topic, t_ns + offset * self.T_s_ns, _v3(sig[key])))
        return out + opt_rec


def _topics(sc: Scenario, own: list) -> list:
    opt = IM_OPTIMIZER_TOPICS if sc.controller.im.optimizer.mode != "off" else []
    return [*IM_CONTROLLER_TOPICS, *opt, *own]


def _speed_delay(sc: Scenario) -> float:
    """The optimizer's first-order torque transient (6.23), time constant 1/λ (s)."""
    opt = sc.controller.im.optimizer
    return 0.0 if opt.mode == "off" else 1.0 / opt.lam


def _check(sc: Scenario) -> None:
    im = sc.controller.im
    if im.optimizer.mode != "off" and not (sc.controller.type == "deadbeat" and im.flux_control):
        raise ScenarioError("controller.im.optimizer.mode", "the efficiency optimizer needs "
                            "controller.type deadbeat with controller.im.flux_control")


PI = ControllerKind("im_pi", ControllerIm, IMLaw, topics=lambda sc: _topics(sc, []),
                    check=_check, speed_delay=_speed_delay)
DEADBEAT = ControllerKind("im_deadbeat", ControllerIm, IMLaw,
                          topics=lambda sc: _topics(sc, DEADBEAT_TOPICS), check=_check,
                          voltage=deadbeat_limit, speed_delay=_speed_delay)
