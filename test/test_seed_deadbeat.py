"""Sections 2.5, 4.1 and 4.2.1 reproduced through the bench (stepper = graph, see test_graph): the
deadbeat current controller with delay compensation, disturbance estimator and mixed feedback /
feedforward linearization, on the PMSM of Table B.1 (q axis: L = 7.2 mH, R = 0.92 Ω, T_s = 62.5 µs).

The seed's figures are bench measurements. These tests check what the bench model gives and keep
the seed's number beside ours where they differ (never tuned to hit a number):

- Fig. 4.3 b: the seed's stability limit is L̂ = 1.7L (undamped); ours lies between 1.75L and 1.8L,
  so at 1.7L the oscillation still decays, slowly.
- Fig. 4.12: the reaction to the ping is lower for q = 0.5 than for q = 1 by the ratio
  (q + α)/(1 + α) = 0.6 of the first-period reaction (seed: 15 % / 40 % = 0.375).
- Fig. 4.11 b: the slow estimator leaves a larger ripple, but only by ≈ 17 %: in our loop the
  deadbeat feedback compensates a good part of the harmonics that the fast estimator takes over.
- Fig. 4.13 a: a step to rated torque needs 806 V on q, so at the 220 V limit it takes the
  voltage-limited minimum of four periods plus the delay, not two periods.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.bench import deadbeat_limit
from drive_ros.core.model import Scenario, to_dict
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import (figure_summaries, oscillation_summary,
                                    ripple_summary, step_summary)

from conftest import SCENARIOS

T_S = 62.5e-6
L_Q = 7.2e-3
U_Q = deadbeat_limit(Scenario(), 220.0)[1]   # 215.6 V (controller.u_limit null)


@functools.lru_cache(maxsize=None)
def _simulate(name: str, overrides: tuple) -> tuple[dict, dict]:
    sc = scenario.load(SCENARIOS / f"{name}.yaml", list(overrides))
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    return sc, collect.signals()


def simulate(name: str, *overrides) -> tuple[dict, dict]:
    return _simulate(name, tuple(overrides))


def q_step(sig, ref_topic="i_s_dq_ref", field="y"):
    """Index k0 of the first sample with the new reference, and the step height."""
    ref = sig[ref_topic][field]
    k0 = int(np.flatnonzero(np.diff(ref))[0] + 1)
    return k0, float(ref[-1] - ref[k0 - 1])


def osc(name, *overrides):
    sc, sig = simulate(name, *overrides)
    return oscillation_summary(sc, sig)


def figure(name, key, *overrides):
    sc, sig = simulate(name, *overrides)
    return figure_summaries(sc, sig)[key]


# -- deadbeat response with correct parameters --------------------------------------------------

@pytest.mark.parametrize("name", ["fig4_3a_conv_L_nominal", "fig4_6a_ff_L_nominal",
                                  "fig4_10a_mixed_L_nominal"])
def test_correct_parameters_reach_the_reference_two_periods_after_the_step(name):
    """Fig. 4.3 a, 4.6 a, 4.10 a: "the reference is reached after two sampling steps, the delay of
    the control system" (within the 0.4 % gain error of the Euler model against the exact plant)."""
    _, sig = simulate(name)
    k0, h = q_step(sig)
    i_q = sig["i_s_dq"]["y"]
    assert i_q[k0 + 1] == pytest.approx(0.0, abs=1e-12)          # still the two-period delay
    np.testing.assert_allclose(i_q[k0 + 2:], h, atol=0.01 * h)   # there, and it stays


# -- Fig. 2.5: delay compensation -----------------------------------------------------------------

def test_without_delay_compensation_the_voltage_is_applied_twice_and_the_step_oscillates_fig_2_5():
    """Fig. 2.5 a: "140 V are applied, and as the feedback signal shows no change after one step,
    the voltage is still applied in the next step": correct magnitude, double duration, an
    oscillation although correctly tuned. Fig. 2.5 b: with the prediction (2.29), deadbeat."""
    _, sig = simulate("fig2_5a_deadbeat_no_delay_comp")
    k0, h = q_step(sig)
    u_q = sig["u_s_dq_cmd"]["y"]          # u_q[j] is stamped t_{j+1}: computed from sample j
    first = L_Q * h / T_S                 # 138 V for 1.2 A (seed: 140 V)
    assert (u_q[k0] == pytest.approx(first, rel=0.01)
            and u_q[k0 + 1] == pytest.approx(first, rel=0.01))
    assert sig["i_s_dq"]["y"][k0 + 3] == pytest.approx(2 * h, rel=0.01)   # double duration
    m = osc("fig2_5a_deadbeat_no_delay_comp")
    assert m["decay"] > 0.85 and m["sign_changes"] >= 8                     # (nearly) undamped

    _, sig = simulate("fig2_5b_deadbeat_delay_comp")
    k0, h = q_step(sig)
    assert sig["u_s_dq_cmd"]["y"][k0 + 1] < 0.02 * first                  # applied once only
    np.testing.assert_allclose(sig["i_s_dq"]["y"][k0 + 2:], h, atol=0.01 * h)
    m = osc("fig2_5b_deadbeat_delay_comp")
    assert m["early"] < 0.01 * h and m["sign_changes"] == 0


# -- Fig. 4.1 / 4.8: resistance uncertainty -------------------------------------------------------

def test_resistance_errors_are_compensated_by_the_estimate_fig_4_1_and_4_8():
    """Fig. 4.1: for R̂ = R/10 u_R is too small and ê higher, for R̂ = 10R u_R too high and ê lower;
    the errors in controller and estimator compensate (no steady-state error). Fig. 4.8 (q = 0.5,
    R̂ = 10R): identical to Fig. 4.1 (c)."""
    est = {n: figure(n, "estimate") for n in ("fig4_1a_conv_R_nominal", "fig4_1b_conv_R_tenth",
                                              "fig4_1c_conv_R_tenfold", "fig4_8_mixed_R_tenfold")}
    for n, e in est.items():
        assert abs(e["i_q_steady_state_error_A"]) < 1e-3, n
        assert e["u_R_q_V"] + e["e_hat_q_V"] == pytest.approx(0.92 * 1.0, abs=0.01), n  # u = R i
    a, b, c = (est[n]["e_hat_q_V"] for n in ("fig4_1a_conv_R_nominal", "fig4_1b_conv_R_tenth",
                                              "fig4_1c_conv_R_tenfold"))
    assert b > a > c and b > 0.5 and c < -5.0
    assert est["fig4_1b_conv_R_tenth"]["u_R_q_V"] < est["fig4_1a_conv_R_nominal"]["u_R_q_V"] \
        < est["fig4_1c_conv_R_tenfold"]["u_R_q_V"]
    assert abs(a) < 0.05                                      # nominal: "only a small reaction"
    assert est["fig4_8_mixed_R_tenfold"]["e_hat_q_V"] == pytest.approx(c, rel=0.01)


# -- Fig. 4.3 / 4.6 / 4.10: inductance uncertainty ------------------------------------------------

def test_conventional_overestimated_inductance_fast_estimator_is_at_the_stability_limit_fig_4_3b():
    """Fig. 4.3 b: L̂ = 1.7L with T_LP = 3 T_s, "the stability limit", a sustained oscillation.
    Ours: the limit lies between 1.75L and 1.8L; at 1.7L the oscillation keeps swinging through
    both windows but its envelope still decays (to ≈ 0.57 per ms); at 1.8L it no longer decays."""
    m = osc("fig4_3b_conv_L_1_7_fast_est")
    assert m["sign_changes"] >= 12 and 0.4 < m["decay"] < 1.0
    assert osc("fig4_3b_conv_L_1_7_fast_est", "controller.scale.L_q=1.75",
               "controller.scale.L_d=1.75")["decay"] > 0.8
    assert osc("fig4_3b_conv_L_1_7_fast_est", "controller.scale.L_q=1.8",
               "controller.scale.L_d=1.8")["decay"] >= 1.0


def test_conventional_overestimated_inductance_slow_estimator_is_badly_damped_fig_4_3d():
    """Fig. 4.3 d: with T_LP = 2 ms the limit moves to Δ ≈ 1: "a badly damped oscillation"."""
    fast, slow = osc("fig4_3b_conv_L_1_7_fast_est"), osc("fig4_3d_conv_L_1_7_slow_est")
    assert slow["sign_changes"] >= 5                 # it oscillates ...
    assert slow["decay"] < 0.25 * fast["decay"]      # ... and decays, unlike 4.3 b


def test_conventional_underestimated_inductance_repeats_its_action_fig_4_3c():
    """Fig. 4.3 c: L̂ = 0.5L, "the control voltage is too low, after two sampling steps the
    controller repeats the action, resulting in a series of peaks on u_q. The slow overshoot is
    caused by the disturbance estimator, such an overshoot does not appear for a slow estimator"."""
    _, sig = simulate("fig4_3c_conv_L_half")
    k0, h = q_step(sig)
    u = sig["u_s_dq_cmd"]["y"][k0:k0 + 7]
    assert u[0] > u[1] < u[2] > u[3] < u[4] > u[5]    # peaks every second period
    assert sig["i_s_dq"]["y"][k0 + 2] == pytest.approx(0.5 * h, rel=0.02)
    sc, sig = simulate("fig4_3c_conv_L_half")
    fast = step_summary(sc, sig)
    sc, sig = simulate("fig4_3c_conv_L_half", "controller.deadbeat.T_LP=0.002")
    slow = step_summary(sc, sig)
    assert fast["overshoot"] > 10 and slow["overshoot"] < 0.3 * fast["overshoot"]


def test_feedforward_overestimated_inductance_overshoots_70_percent_without_oscillation_fig_4_6b():
    """Fig. 4.6 b (q = 0): "an overshoot which is corrected by the disturbance estimator ... the
    three negative steps on ê compensate the excessive initial voltage ... no oscillation ... the
    overshoot of +70 % cannot be reduced due to the system delay of two steps"."""
    sc, sig = simulate("fig4_6b_ff_L_1_7_fast_est")
    assert step_summary(sc, sig)["overshoot"] == pytest.approx(70.0, abs=1.5)   # 0.7 = Δ
    assert osc("fig4_6b_ff_L_1_7_fast_est")["sign_changes"] <= 1
    e = sig["e_s_dq_est"]["y"]
    assert np.count_nonzero(e < 0.5 * e.min()) == 3 and e.min() < -20.0
    # the slow estimator (Fig. 4.6 d) "slows the response down too much"
    slow = step_summary(*simulate("fig4_6d_ff_L_1_7_slow_est"))
    assert slow["settling_time"] > 10 * step_summary(sc, sig)["settling_time"]
    # underestimated (Fig. 4.6 c): too slow (seed: no overshoot; ours: 4 % late overshoot)
    half = step_summary(*simulate("fig4_6c_ff_L_half"))
    nominal = step_summary(*simulate("fig4_6a_ff_L_nominal"))
    assert half["rise_time"] > 3 * nominal["rise_time"] and half["overshoot"] < 10


def test_mixed_overestimated_inductance_is_much_better_damped_than_conventional_fig_4_10b():
    """Fig. 4.10 b (q = 0.5, L̂ = 1.7L): the overshoot remains two sampling steps and is then
    controlled to its reference; "in contrast to the conventional controller, there is nearly no
    oscillation"; (d) with the slow estimator "the overshoot error almost completely vanishes"."""
    conv, mixed = osc("fig4_3b_conv_L_1_7_fast_est"), osc("fig4_10b_mixed_L_1_7_fast_est")
    assert mixed["decay"] < 0.25 * conv["decay"]
    assert mixed["sign_changes"] < 0.6 * conv["sign_changes"]
    slow = osc("fig4_10d_mixed_L_1_7_slow_est")
    assert slow["sign_changes"] <= 1 and slow["late"] < 0.05


# -- high speed: ripple with the calibrated flux harmonics ----------------------------------------

def test_ripple_ranking_at_2000_rpm():
    """4.1.4: conventional deadbeat ≈ 50 mA RMS, mixed similar, feedforward > 100 mA, PI
    (Fig. 2.8 d) ≈ 140 mA. Ours (q axis): conventional 66 mA, mixed 85 mA, feedforward 116 mA,
    PI 141 mA."""
    r = {n: figure(n, "ripple")["i_q_rms_A"] for n in (
        "fig4_4_conv_2000rpm_harmonics", "fig4_11a_mixed_2000rpm_fast_est",
        "fig4_7_ff_2000rpm_harmonics")}
    sc, sig = simulate("fig2_8d_pi_2000rpm_harmonics", "metrics.ripple=true", "metrics.tail=0.01")
    pi = ripple_summary(sc, sig)["i_q_rms_A"]
    conv, mixed, ff = (r[n] for n in ("fig4_4_conv_2000rpm_harmonics",
                                     "fig4_11a_mixed_2000rpm_fast_est",
                                     "fig4_7_ff_2000rpm_harmonics"))
    assert conv < 0.08 and mixed < 1.5 * conv            # "a similar performance"
    assert ff > 0.1 and ff > 1.3 * mixed
    assert pi > ff and pi > 2 * conv


def test_conventional_at_2000_rpm_compensates_the_600_hz_harmonic_in_e_hat_fig_4_4():
    """Fig. 4.4: a 600 Hz component in ê (the compensated flux harmonics) and "during the
    quadrature current transient, the direct current is well maintained at 0 A"."""
    sc, sig = simulate("fig4_4_conv_2000rpm_harmonics")
    e = sig["e_s_dq_est"]["y"][-160:]
    spec = np.abs(np.fft.rfft(e - e.mean()))
    assert np.fft.rfftfreq(e.size, T_S)[np.argmax(spec)] == pytest.approx(600.0)
    assert figure("fig4_4_conv_2000rpm_harmonics", "ripple")["i_q_ripple_peak_Hz"] == 600.0
    t = sig["i_s_dq"]["t"] / 1e9
    assert np.abs(sig["i_s_dq"]["x"][(t >= 0.005) & (t < 0.01)]).max() < 0.05


def test_slow_estimator_leaves_more_ripple_at_2000_rpm_fig_4_11b():
    """Fig. 4.11 b: with T_LP = 2 ms "the bandwidth of the estimator is not sufficient to
    compensate the flux harmonics, resulting in a current ripple". Ours: the slow estimator's ê
    carries a seventh of the harmonic voltage and the ripple grows by ≈ 17 %."""
    fast, slow = figure("fig4_11a_mixed_2000rpm_fast_est", "ripple"), \
        figure("fig4_11b_mixed_2000rpm_slow_est", "ripple")
    assert slow["i_q_rms_A"] > 1.1 * fast["i_q_rms_A"]
    assert slow["e_q_rms_V"] < 0.25 * fast["e_q_rms_V"]


# -- Fig. 4.12: measurement noise ------------------------------------------------------------------

def test_mixed_linearization_reacts_less_to_the_measurement_ping_fig_4_12():
    """Fig. 4.12: "while the deadbeat controller reacts with about 40 % of available voltage to
    this ping, the mixed approach only reacts with about 15 % and does not influence the real
    current signal that much". Ours: 38 % and 23 %; the ratio is that of the first-period
    reaction (q B⁺ + α B⁺) / (B⁺ + α B⁺) with α = 1/4, independent of the ping amplitude."""
    conv, mixed = figure("fig4_12a_conv_ping", "ping"), figure("fig4_12b_mixed_ping", "ping")
    assert conv["pings"] == mixed["pings"] >= 5
    ratio = mixed["u_q_reaction_fraction"] / conv["u_q_reaction_fraction"]
    alpha = 0.25
    assert ratio == pytest.approx((0.5 + alpha) / (1 + alpha), abs=0.03)    # seed: 15/40 = 0.375
    assert mixed["i_q_reaction_A"] < 0.7 * conv["i_q_reaction_A"]
    assert conv["u_d_reaction_V"] == mixed["u_d_reaction_V"] == 0.0        # ping on β = q only


# -- Fig. 4.13: PMSM, zero to rated torque --------------------------------------------------------

def test_rated_torque_at_zero_speed_in_the_voltage_limited_minimum_time_fig_4_13a():
    """Fig. 4.13 a: "the sum of the control voltage u_Rq and the estimated disturbance ê_q is at
    the maximum voltage during the transient". Rated torque (i_q* = 6.99 A) needs L_q Δi / T_s =
    806 V, so at U_q = 215.6 V it takes ceil(3.74) = 4 periods after the one-period computational
    delay: reached at k0 + 5, not k0 + 2 as for a small step."""
    sc, sig = simulate("fig4_13a_pmsm_rated_torque_0rpm")
    k0, h = q_step(sig)
    n = math.ceil(L_Q * h / (U_Q * T_S))
    assert n == 4
    u_q = sig["u_s_dq_cmd"]["y"]
    np.testing.assert_allclose(u_q[k0:k0 + n - 1], U_Q, rtol=1e-9)      # at the limit
    i_q = sig["i_s_dq"]["y"]
    assert i_q[k0 + n] < 0.98 * h <= i_q[k0 + n + 1]
    np.testing.assert_allclose(i_q[k0 + n + 1:], h, atol=0.01 * h)
    tau = sig["rotor_state"]["effort"]
    assert tau[k0 + n + 1] >= 10.5   # 10.8 N·m: the controller's i_q* omits the reluctance torque
    # the simultaneous i_d step does not touch the q axis (independent rectangular saturation):
    # the q response is that of the seed's (a), which has no i_d step
    _, sig0 = simulate("fig4_13a_pmsm_rated_torque_0rpm", "references.i_d=0")
    np.testing.assert_allclose(sig0["i_s_dq"]["y"], i_q, atol=1e-9)


def test_rated_torque_at_2000_rpm_within_the_voltage_limit_fig_4_13b():
    """Fig. 4.13 b–d: at 2000 rpm the back-EMF leaves less voltage, "the transient is slower";
    the remaining current ripple is "less than about 100 mA". The commanded voltage never leaves
    the inverter's circle, so the inverter applies exactly the command."""
    sc, sig = simulate("fig4_13b_pmsm_rated_torque_2000rpm")
    cmd, app = sig["u_s_ab_cmd"], sig["u_s_ab_applied"]
    assert np.hypot(cmd["x"], cmd["y"]).max() <= 220.0 + 1e-9
    k = np.searchsorted(app["t"], cmd["t"][:-1])
    np.testing.assert_allclose(app["x"][k], cmd["x"][:-1], atol=1e-9)
    np.testing.assert_allclose(app["y"][k], cmd["y"][:-1], atol=1e-9)
    step = step_summary(sc, sig)
    zero = step_summary(*simulate("fig4_13a_pmsm_rated_torque_0rpm"))
    assert step["rise_time"] > 5 * zero["rise_time"]
    t = sig["rotor_state"]["t"] / 1e9
    assert sig["rotor_state"]["effort"][t >= 0.016].min() > 0.98 * 10.5   # reached and held
    assert figure("fig4_13b_pmsm_rated_torque_2000rpm", "ripple")["i_q_rms_A"] < 0.1


# -- every scenario runs and its summary carries its figure's metric ------------------------------

METRIC = {"fig2_5": ("oscillation", "decay"), "fig4_1": ("estimate", "e_hat_q_V"),
          "fig4_3": ("oscillation", "decay"), "fig4_4": ("ripple", "i_q_rms_A"),
          "fig4_6": ("oscillation", "decay"), "fig4_7": ("ripple", "i_q_rms_A"),
          "fig4_8": ("estimate", "e_hat_q_V"), "fig4_10": ("oscillation", "decay"),
          "fig4_11": ("ripple", "i_q_rms_A"), "fig4_12": ("ping", "u_q_reaction_fraction"),
          "fig4_13": ("step", "rise_time"), "fig4_15": ("oscillation", "late"),
          "fig4_16": ("oscillation", "late"), "fig4_17": ("ripple", "i_q_p2p_A"),
          "fig4_18": ("oscillation", "end")}
DEADBEAT_FILES = sorted(p.stem for p in SCENARIOS.glob("fig*.yaml")
                        if p.stem.startswith(("fig2_5", "fig4_")))


def _prefix(name: str) -> str:
    return "_".join(name.split("_")[:2]).rstrip("abcd")


def test_all_deadbeat_figures_have_a_scenario():
    assert {_prefix(n) for n in DEADBEAT_FILES} == set(METRIC)
    bases = [n for n in DEADBEAT_FILES if not scenario.load(SCENARIOS / f"{n}.yaml").variant_of]
    assert len(bases) == 42   # and variants with one bench mechanism on (report, README)


@pytest.mark.parametrize("name", DEADBEAT_FILES)
def test_scenario_runs_and_its_summary_carries_its_figure_metric(name):
    sc, sig = simulate(name)
    assert sc.name == name
    assert sc.controller.type == ("pi" if "_pi_" in name else "deadbeat")
    fig = _prefix(name)[3:].replace("_", ".")
    assert sc.reproduces.startswith(f"Fig. {fig} ") and sc.seed_reports and sc.description
    key, field = METRIC[_prefix(name)]
    summary = {"step": step_summary(sc, sig), **figure_summaries(sc, sig)}
    assert "error" not in summary[key], summary[key]
    assert isinstance(summary[key][field], float) and math.isfinite(summary[key][field])
    if sc.load.speed_rpm[0][1] == 2000:   # the calibrated harmonics of Fig. 2.8 d
        assert [to_dict(h) for h in sc.machine.harmonics] == [
            {"order": 6, "psi_d": 0.0, "psi_q": 0.00133, "phase": 0.0},
            {"order": 12, "psi_d": 0.0, "psi_q": 0.0001, "phase": 0.0}]


def test_cli_summary_includes_the_figure_metrics(tmp_path):
    """drive-ros run writes these summaries into summary.json (make_summary takes the columns the
    run collected; here the stepper's signals, which equal a bag's bit for bit)."""
    from drive_ros.service import make_summary

    sc, sig = simulate("fig4_12b_mixed_ping")
    out = make_summary(sc, tmp_path / "bag", "in-process", 1.0, 1.0, {}, {}, 0, signals=sig)
    assert out["ping"] == figure("fig4_12b_mixed_ping", "ping")
    assert out["step"]["signal"] == "i_q" and "ripple" not in out
