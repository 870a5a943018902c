"""The IM efficiency optimizer on the bench (issue 6): Fig. 6.5/6.6 torque steps at standstill in
the three flux modes, the plant's energy account, the optimizer's outputs on the topics."""
from __future__ import annotations

import math

import numpy as np
import pytest

from drive_ros.bag.reader import read_signals
from drive_ros.core import efficiency as ef
from drive_ros.core import scenario
from drive_ros.core.bench import controller_params
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import energy_summary

from conftest import SCENARIOS, run_cli

MODES = (("a", "dynamic"), ("b", "steady_state"), ("c", "rated"))


def _energy(fig: str, tau: str, sub: str, mode: str, overrides=()):
    sc = scenario.load(SCENARIOS / f"fig{fig}{sub}_im_{mode}_torque_step_{tau}Nm.yaml",
                       list(overrides))
    col = SignalCollector(sc)
    run(sc, sink=col)
    sig = col.signals()
    return sc, sig, energy_summary(sc, sig)


def test_fig6_5_small_step_dynamic_beats_steady_state_beats_rated_flux():
    """0 -> 1 N·m at standstill: the seed's ordering 9 < 12 < 17 J (ours within 0.3 s)."""
    loss = {mode: _energy("6_5", "1_0", sub, mode)[2]["controllable_losses_J"]
            for sub, mode in MODES}
    assert loss["dynamic"] < loss["steady_state"] < loss["rated"], loss
    assert loss["rated"] == pytest.approx(17.0, rel=0.1)  # steady rated-flux loss x 0.3 s


def test_fig6_6_large_step_rated_flux_is_best():
    """0 -> 3.7 N·m: the optimum is the rated flux, so norm operation loses least, and the
    dynamic criterion still beats the steady-state one (seed: 27.5 < 37 < 39 J)."""
    loss = {mode: _energy("6_6", "3_7", sub, mode)[2]["controllable_losses_J"]
            for sub, mode in MODES}
    assert loss["rated"] < loss["dynamic"] < loss["steady_state"], loss


def _chatter_V(sig, t0=0.07, t1=0.15) -> float:
    """RMS of the period-to-period change of the commanded dq voltage |u[k+1] - u[k]| (V) over
    [t0, t1) s."""
    u = sig["u_s_dq_cmd"]
    t = u["t"] * 1e-9
    m = (t >= t0) & (t < t1)
    du = np.diff(np.c_[u["x"][m], u["y"][m]], axis=0)
    return float(np.sqrt(np.mean(np.sum(du ** 2, axis=1))))


@pytest.mark.parametrize("fig,tau", [("6_5", "1_0"), ("6_6", "3_7")])
def test_dynamic_flux_transient_has_no_voltage_chatter(fig, tau):
    """The dynamic flux plan restarted every period must not excite the flux loop: after the
    torque step (70-150 ms) the voltage changes from period to period as little as a smooth
    trajectory needs. The plan's i_sd changes by ≈ 1 mA per period, i.e. u_d by
    ≈ (σL_s/T_s + R_s) mA ≈ 0.2 V at most; bound 1 V. (Started at ψ̃[k|k-1], three periods
    before the flux its reference sets, the plan split the loop into three interleaved
    undamped ones: a 2.67 kHz chatter of 174 / 183 V RMS.) The rated-flux run is the
    reference: its loop sees a constant flux reference."""
    dyn = _chatter_V(_energy(fig, tau, "a", "dynamic")[1])
    rated = _chatter_V(_energy(fig, tau, "c", "rated")[1])
    assert rated < 0.1, rated
    assert dyn < 1.0, (dyn, rated)


def test_energy_account_closes_and_torque_follows_6_23():
    sc, sig, e = _energy("6_5", "1_0", "a", "dynamic")
    # input = copper + shaft + Δ magnetic (iron loss is an estimate outside the dynamics)
    assert abs(e["residual_J"]) < 1e-6 * e["input_J"]
    assert e["shaft_J"] == pytest.approx(0.0, abs=1e-9)  # standstill: no mechanical work
    # the torque reference is the transient (6.23), λ = 200 1/s, from the step at 50 ms
    t = sig["rotor_ref"]["t"] * 1e-9
    tau = sig["rotor_ref"]["effort"]
    k0 = int(np.flatnonzero(tau > 0)[0])
    expected = 1.0 * (1.0 - np.exp(-200.0 * (t[k0:] - t[k0] + sc.T_s)))
    np.testing.assert_allclose(tau[k0:], expected, rtol=1e-9, atol=1e-12)
    assert t[k0] == pytest.approx(0.05, abs=1e-9)
    # the true torque follows it (observer error from saturation: seed "slightly larger")
    assert sig["rotor_state"]["effort"][-1] == pytest.approx(1.0, rel=0.1)


def test_dynamic_mode_publishes_its_plan_and_ends_at_the_optimal_flux():
    sc, sig, _ = _energy("6_5", "1_0", "a", "dynamic")
    opt = sig["psi_r_opt"]
    psi_opt = ef.psi_opt(controller_params(sc), 1.0, 0.0)
    assert opt["z"][-1] == pytest.approx(psi_opt, rel=1e-12)  # ψ_sat(τ*) (6.12)/(6.13)
    assert psi_opt == pytest.approx(0.477, abs=0.002)  # seed: 0.47 Vs
    k = controller_params(sc)
    mu = opt["x"][opt["x"] == opt["x"]]  # not NaN
    eta = k.R_r / k.L_r
    assert mu.size and np.all((mu >= eta - 1e-12) & (mu <= 200.0 + 1e-12))  # (6.33)
    assert np.max(opt["y"]) <= 10
    # flux rises slowly from 0.2 Vs toward the optimum, with little i_sd (seed Fig. 6.5 a)
    psi = sig["psi_r_ab"]["z"]
    assert psi[0] == pytest.approx(0.2, abs=1e-9) and 0.3 < psi[-1] < 0.52
    assert np.max(sig["i_s_dq"]["x"]) < 3.0


def test_steady_state_mode_hits_the_current_limit():
    """Seed Fig. 6.5 b: the flux follows the torque with 5 ms, so i_sd runs into its limit."""
    _, sig, _ = _energy("6_5", "1_0", "b", "steady_state")
    assert np.max(sig["i_s_dq"]["x"]) > 6.9


def test_graph_run_records_the_energy_account(tmp_path):
    name = SCENARIOS / "fig6_5a_im_dynamic_torque_step_1_0Nm.yaml"
    args = ["--set", "duration=0.06"]
    run_cli("run", name, "--out", tmp_path / "g", *args, "--single-process")
    run_cli("run", name, "--out", tmp_path / "p", *args, "--in-process")
    a, b = read_signals(tmp_path / "g" / "bag"), read_signals(tmp_path / "p" / "bag")
    assert {"energy_in", "energy_loss", "psi_r_opt"} <= a.keys() and a.keys() == b.keys()
    for topic in a:
        for field in a[topic]:
            np.testing.assert_array_equal(a[topic][field], b[topic][field])
    import json
    summary = json.loads((tmp_path / "g" / "summary.json").read_text())
    assert math.isfinite(summary["energy"]["controllable_losses_J"])


def test_fig6_9_flywheel_cycle_positions_and_balances_its_energy():
    """41.6 revolutions in 2.5 s (the scenarios' d = 0.3): the move ends at rest, short of the
    target by exactly the distance the torque limit cost. With i_sq limited to ±7 A as on the
    seed's bench the low-flux plans cannot deliver the ramp's torque, τ* runs into the speed PI's
    12 N·m clamp (250 ms in both runs), whose anti-windup drops the integrator increments there;
    the speed loop has no position feedback, so that distance, ∫(ω* − ω) dt over the clamped
    speed periods, is never made up: 0.061 rev (dynamic) and 0.042 rev (steady-state), the
    0.08 rev tolerance (measured: within 0.0001 rev of the shortfall; i_sq unlimited the clamp
    is never reached and the move ends at 41.600). The shaft energy is the bearing friction
    ∫bω²dt and the energy account balances. (The ranking of the input energies is a row of the
    reproduction report: "dynamic <= steady-state < rated" is not reproduced, README.)"""
    for sub, mode in (("a", "dynamic"), ("b", "steady_state")):
        sc = scenario.load(SCENARIOS / f"fig6_9{sub}_flywheel_{mode}.yaml")
        col = SignalCollector(sc)
        run(sc, sink=col)
        sig = col.signals()
        e = energy_summary(sc, sig)
        rs, ref = sig["rotor_state"], sig["rotor_ref"]   # ref: the speed PI's ω*, τ*
        clamped = np.abs(ref["effort"]) >= sc.speed_control.tau_max
        T_speed = sc.speed_control.decimation * sc.T_s
        lag = ref["velocity"] - np.interp(ref["t"], rs["t"], rs["velocity"])
        lost = float(np.sum(lag[clamped])) * T_speed / (2 * math.pi)  # revolutions
        assert clamped.sum() * T_speed > 0.1 and 0.0 < lost < 0.08
        assert rs["position"][-1] / (2 * math.pi) == pytest.approx(41.6 - lost, abs=0.002)
        assert abs(rs["velocity"][-1]) < 2.0
        friction = sc.load.friction * np.trapezoid(rs["velocity"] ** 2, rs["t"] * 1e-9)
        kinetic = 0.5 * sc.load.J * rs["velocity"][-1] ** 2
        assert e["shaft_J"] == pytest.approx(friction + kinetic, rel=0.01)
        assert abs(e["residual_J"]) < 1e-6 * e["input_J"]
