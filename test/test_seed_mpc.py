"""Chapter 5 / EPE paper through the bench: the MPC torque controller in closed loop.

Numbers the seed reports that the model does not reproduce are shown beside ours in the README.
"""
from __future__ import annotations

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.bench import controller_params
from drive_ros.core.mpc import MPCProblem
from drive_ros.core.mpc.losses import optimal_id_steady_state, torque_offset
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import step_summary

from conftest import SCENARIOS

MPC_SCENARIOS = sorted(p.stem for p in SCENARIOS.glob("*.yaml")
                       if scenario.load(p).controller.type == "mpc")


def simulate(name, *overrides):
    sc = scenario.load(SCENARIOS / f"{name}.yaml", list(overrides))
    c = SignalCollector(sc)
    run(sc, sink=c)
    return sc, c.signals()


@pytest.mark.parametrize("name", MPC_SCENARIOS)
def test_voltage_within_the_inverter_limit_and_currents_in_their_box(name):
    sc, sig = simulate(name)
    u = sig["u_s_ab_applied"]
    assert np.hypot(u["x"], u["y"]).max() <= sc.inverter.u_max * (1 + 1e-12)
    p = controller_params(sc)
    i_max = sc.controller.mpc.i_max or p.i_rated
    P = MPCProblem(p, sc.T_s, u_max=sc.inverter.u_max, i_max=i_max)
    i = sig["i_s_dq"]
    # the seed's interlay sampling is not sound between samples (drive_ros.core.mpc.ritz), and the
    # plant holds u(0) over the period while the plan's voltage varies: allow 0.2 A. The seed's
    # LP, at 2400 rpm with many active constraints, overshoots the (soft, 2 x (5.12)) i_d bound
    # further: measured 0.59 A (README).
    d_tol = 0.7 if sc.controller.mpc.solver == "seed_lp" else 0.2
    assert i["x"].max() <= 0.2 and i["x"].min() >= P.i_d_bounds[0] - d_tol
    assert np.abs(i["y"]).max() <= i_max + 0.2
    assert sig["mpc_solver"]["z"].sum() == 0  # never fell back


def test_fig5_9_degree_5_is_faster_than_3_and_lp_closed_loop_equals_qp():
    rise = {n: step_summary(*simulate(n))["rise_time"] for n in
            ("fig5_9a_mpc_unconstrained_n5", "fig5_9b_mpc_unconstrained_n3",
             "fig5_9d_mpc_daqp_n3", "fig5_9f_mpc_seed_lp_n3")}
    assert rise["fig5_9a_mpc_unconstrained_n5"] < 0.5 * rise["fig5_9b_mpc_unconstrained_n3"]
    assert rise["fig5_9d_mpc_daqp_n3"] >= rise["fig5_9b_mpc_unconstrained_n3"]  # QP slower
    _, qp = simulate("fig5_9d_mpc_daqp_n3")
    _, lp = simulate("fig5_9f_mpc_seed_lp_n3")
    # "virtually no difference in the closed-loop response"
    assert np.abs(qp["rotor_state"]["effort"] - lp["rotor_state"]["effort"]).max() < 0.05 * 10.0
    # ... "a considerable difference in the predicted open-loop trajectories" at the horizon end
    assert np.abs(qp["i_s_dq_plan_end"]["y"] - lp["i_s_dq_plan_end"]["y"]).max() > 1e-3


def test_steady_state_i_d_is_the_loss_optimum_F6():
    for name, rpm in (("fig5_11c_mpc_torque_step_2000rpm", 2000),
                      ("fig5_11d_mpc_torque_step_2400rpm", 2400)):
        sc, sig = simulate(name)
        w = rpm * 2 * np.pi / 60
        assert sig["i_s_dq"]["x"][-1] == pytest.approx(
            optimal_id_steady_state(controller_params(sc), w), abs=0.01)


def test_torque_offset_is_the_receding_horizon_equilibrium_not_quite_F8():
    """The cost trades control error against losses, so torque settles below the reference. The
    closed loop settles where MPCProblem.equilibrium() says; (F.8), the stationary optimum, gives
    a smaller offset (README, seed numbers)."""
    sc, sig = simulate("fig5_11c_mpc_torque_step_2000rpm")
    p = controller_params(sc)
    w = 2000 * 2 * np.pi / 60
    P = MPCProblem(p, sc.T_s, u_max=sc.inverter.u_max)
    tau_eq = 1.5 * p.n_p * p.psi_pm * P.equilibrium(10.0, w)[1]
    tau = sig["rotor_state"]["effort"][-1]
    # the plant keeps the reluctance torque the controller neglects: compare the model torque
    i_q = sig["i_s_dq"]["y"][-1]
    assert 1.5 * p.n_p * p.psi_pm * i_q == pytest.approx(tau_eq, abs=0.02)
    assert abs(torque_offset(p, w, 10.0)) < abs(tau_eq - 10.0)
    assert tau < 10.0


def test_fig5_11d_transient_field_weakening_only_at_high_speed():
    dips = {}
    for name in ("fig5_11b_mpc_torque_step_0rpm", "fig5_11c_mpc_torque_step_2000rpm",
                 "fig5_11d_mpc_torque_step_2400rpm"):
        _, sig = simulate(name)
        i_d = sig["i_s_dq"]["x"]
        dips[name] = i_d[-1] - i_d.min()  # how far i_d goes below its steady value
    assert dips["fig5_11b_mpc_torque_step_0rpm"] < 1e-6
    assert dips["fig5_11d_mpc_torque_step_2400rpm"] > 1.0
    assert dips["fig5_11d_mpc_torque_step_2400rpm"] > 5 * dips["fig5_11c_mpc_torque_step_2000rpm"]


def test_fig5_11a_speed_cascade_reaches_both_speed_steps():
    sc, sig = simulate("fig5_11a_mpc_speed_steps")
    t, w = sig["rotor_state"]["t"] / 1e9, sig["rotor_state"]["velocity"]
    rpm = w * 60 / (2 * np.pi)
    assert rpm[np.searchsorted(t, 0.145)] == pytest.approx(1000, rel=0.02)
    assert rpm[-1] == pytest.approx(2000, rel=0.02)
    assert np.abs(sig["rotor_ref"]["effort"]).max() == pytest.approx(10.5)


def _field_weakening(name):
    """(depth A, duration s) of the transient i_d excursion below its final value − 0.1 A."""
    sc, sig = simulate(name)
    i_d = sig["i_s_dq"]["x"]
    below = i_d < i_d[-1] - 0.1
    return float(i_d[-1] - i_d.min()), float(below.sum() * sc.T_s)


def test_paper_fig8_qp_and_lp_agree_at_2000_rpm_and_differ_at_2400():
    qa, la = _field_weakening("paper_fig8a_daqp_2000rpm"), _field_weakening(
        "paper_fig8a_seed_lp_2000rpm")
    assert qa == pytest.approx(la, abs=0.05)  # "(a) no real difference"
    qb, lb = _field_weakening("paper_fig8b_daqp_2400rpm"), _field_weakening(
        "paper_fig8b_seed_lp_2400rpm")
    assert qb != pytest.approx(lb, abs=0.05)  # "(b) more constraints active": they differ
    print(f"\n2400 rpm field weakening (depth A, duration s): QP {qb}, LP {lb}")
