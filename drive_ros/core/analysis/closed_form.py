"""Closed-form values of the seed's equations for one scenario's parameters (no simulation).

What the reproduction report puts next to the seed's analytical numbers (``metrics.analysis``):

- PI (symmetric optimum, section 2.7): step overshoot of the derived closed loop
  (:func:`~drive_ros.core.analysis.pi_loop.pi_closed_loop`) and its stability limit over L̂/L; the
  limit of the printed (2.37) as well
  (:func:`~drive_ros.core.analysis.pi_loop.stability_limit_2_37`);
- deadbeat family (Appendix D, derived from the block equations): the stability limit over L̂/L
  for the scenario's q, estimator and T_LP, and without the estimator (the seed's "Δ = 1/q");
- PMSM losses (5.1), (5.2) at the rated point with i_d = 0, and the loss reduction by the
  optimal i_d (F.6) at the scenario's final speed and torque reference;
- MPC: the interlay constant Δ(N) of Appendix F.3 for the degrees of the seed's table;
- induction machine (chapter 6, controller's linear Table B.2 model): the optimal flux (6.12) at
  the scenario's final torque reference and speed, the NR instant √(k3/k1) of (6.30) and the
  efficiencies of Fig. 6.1 (10 % rated torque, rated speed, rated and optimal flux).

One discretization: every value without suffix uses the exact zero-order hold of the plant, which
is what the bench simulates (the PI values with the scenario's measurement filter
``sensor.filter_time_constant``, reported as ``measurement_filter_s``; the deadbeat limits and
the ``*_euler``/``*_2_37`` values are without it); ``*_euler`` uses the seed's Euler plant
(2.32)/(3.45), the discretization of its own analysis. The q axis of the machine
(``machine.params``) is the plant, the controller's copy (``controller.params``/``scale``) the
model.
"""
from __future__ import annotations

import math

import numpy as np

from ..model import Scenario
from drive_ros.core.analysis import deadbeat_loop, pi_loop
from drive_ros.core.mpc.losses import loss_components, loss_reduction

__all__ = ["analysis_summary", "pi_overshoot_pct", "PLANT"]

PLANT = "exact"  # the plant discretization of the values without suffix (the bench's)
_STEP_SAMPLES = 4000


INTERLAY_N = (2, 3, 4, 10, 20)  # the degrees of the seed's Δ(N) table (Appendix F.3)


def pi_overshoot_pct(T_s: float, R: float, L: float, L_hat: float, two_dof: bool = False,
                     plant: str = PLANT, T_f: float = 0.0) -> float:
    """Overshoot (% of the step) of the PI (or 2DoF) loop's step response, final value 1 (the
    integrator leaves no steady-state error); ``T_f`` (s): measurement filter (exact plant)."""
    num, den = pi_loop.pi_closed_loop(T_s, R, L, L_hat, R, two_dof, plant, T_f)
    y = pi_loop.step_response(num, den, _STEP_SAMPLES)
    return 100.0 * max(0.0, float(np.max(y)) - 1.0)


def _deadbeat_case(sc: Scenario) -> dict | None:
    """(q, estimator, T_LP) of the analysis for the scenario's deadbeat; None if the analysis
    does not describe it (no delay compensation)."""
    db = sc.controller.deadbeat
    if not db.delay_compensation:
        return None
    q = db.q[1] if isinstance(db.q, list) else db.q
    T_LP = db.T_LP
    T_LP = 3.0 * sc.T_s if T_LP is None else (None if T_LP == 0.0 else T_LP)  # 0: α = 1
    return {"q": float(q), "estimator": bool(db.estimator),
            "T_LP": T_LP if db.estimator else None}


def _final(points) -> float | None:
    return None if points is None else float(points[-1][1])


def _finite(out: dict) -> dict:
    """Non-finite numbers as None (a limit not found within the search range)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in out.items()}


def _im_summary(sc: Scenario) -> dict:
    from drive_ros.core.bench import RPM, controller_params
    from drive_ros.core import efficiency as eff

    c = controller_params(sc)
    w_n, tau_10 = c.omega_rated, 0.1 * c.tau_rated
    psi_10 = eff.psi_opt(c, tau_10, w_n)
    out = {"im_t_s_rated_s": eff.loss_coefficients(c, w_n).t_s,
           "im_psi_opt_10pct_rated_Vs": float(psi_10),
           "im_efficiency_10pct_rated_flux_pct": 100.0 * float(eff.efficiency(c, c.psi_rated,
                                                                             tau_10, w_n)),
           "im_efficiency_10pct_opt_flux_pct": 100.0 * float(eff.efficiency(c, psi_10, tau_10,
                                                                            w_n))}
    tau = _final(sc.references.torque)
    if sc.load.mode == "speed" and tau:
        out["im_psi_opt_Vs"] = float(eff.psi_opt(c, tau, _final(sc.load.speed_rpm) * RPM))
    return _finite(out)


def analysis_summary(sc: Scenario) -> dict:
    """The closed forms above for scenario ``sc`` (linear PMSM and IM; others get an
    ``error``)."""
    from drive_ros.core.bench import RPM, controller_params, machine_params
    from drive_ros.core.kinds import controller_kind, deadbeat, im, machine_kind, mpc, pi, pmsm

    machine = machine_kind(sc)
    if machine is im.KIND:
        return _im_summary(sc)
    if machine is not pmsm.KIND:
        return {"error": "closed forms for the linear PMSM and the IM only"}
    p, c, T_s = machine_params(sc), controller_params(sc), sc.T_s
    R, L = p.R_s, p.L_q
    out = {"plant": f"{PLANT} (zero-order hold, as the bench); *_euler: the seed's Euler"}
    T_f = sc.sensor.filter_time_constant
    if T_f > 0.0:
        out["measurement_filter_s"] = T_f  # in the PI values without suffix only
    kind = controller_kind(sc)
    if kind is pi.KIND:
        two_dof = sc.controller.pi.two_dof
        out["pi_overshoot_pct"] = pi_overshoot_pct(T_s, R, L, c.L_q, two_dof, T_f=T_f)
        out["pi_overshoot_euler_pct"] = pi_overshoot_pct(T_s, R, L, c.L_q, two_dof, "euler")
        out["pi_stability_limit"] = pi_loop.stability_limit(T_s, R, L, plant=PLANT, T_f=T_f)
        out["pi_stability_limit_euler"] = pi_loop.stability_limit(T_s, R, L, plant="euler")
        out["pi_stability_limit_2_37"] = pi_loop.stability_limit_2_37(T_s, R, L)
    elif kind is deadbeat.KIND:
        case = _deadbeat_case(sc)
        if case is not None:
            args = dict(T_s=T_s, R=R, L=L, R_hat=c.R_s, q=case["q"])
            for suffix, plant in (("", PLANT), ("_euler", "euler")):
                out[f"deadbeat_stability_limit{suffix}"] = deadbeat_loop.stability_limit(
                    "L_hat_over_L", estimator=case["estimator"], T_LP=case["T_LP"], plant=plant,
                    **args)
            out["deadbeat_stability_limit_no_estimator"] = deadbeat_loop.stability_limit(
                "L_hat_over_L", estimator=False, plant=PLANT, **args)
    elif kind is mpc.KIND:  # the seed's interlay table (Appendix F.3) for the degrees it prints
        from drive_ros.core.mpc.ritz import interlay_delta

        out.update({f"mpc_interlay_delta_N{N}": interlay_delta(N) for N in INTERLAY_N})
    lc = loss_components(p, 0.0, p.i_q_for_torque(p.tau_rated), p.omega_rated)
    out["rated_copper_loss_W"] = lc.copper
    out["rated_hysteresis_loss_W"] = lc.hysteresis
    tau = _final(sc.references.torque)
    if sc.load.mode == "speed" and tau:
        w = _final(sc.load.speed_rpm) * RPM
        out["loss_reduction_pct"] = 100.0 * loss_reduction(p, w, tau)
        out["loss_reduction_speed_rpm"], out["loss_reduction_torque_Nm"] = w / RPM, tau
    return _finite(out)
