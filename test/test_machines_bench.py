"""Induction machine and SynRM on the bench (issue 4): scenarios of Fig. 4.15, 4.16 and 4.18 through
the shared stages, the same numbers through the node graph, and the scenario checks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from drive_ros.bag.reader import read_signals
from drive_ros.core import scenario
from drive_ros.core.bench import im_params, machine_params
from drive_ros.core.scenario import ScenarioError
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import oscillation_summary, step_summary

from conftest import SCENARIOS, run_cli


def _sim(name: str, overrides=()):
    sc = scenario.load(SCENARIOS / f"{name}.yaml", list(overrides))
    col = SignalCollector(sc)
    bench = run(sc, sink=col)
    return sc, col.signals(), bench


# -- Fig. 4.16: IM torque step, conventional vs mixed deadbeat -------------------------------------

@pytest.mark.parametrize("rpm", [0, 1500])
def test_fig4_16_conventional_oscillates_mixed_does_not(rpm):
    """σ̂L_s = 2 σL_s (the imposed dynamic-gain error): q = 1 keeps an undamped i_q oscillation
    (large late error, many sign changes at 0 rpm; smaller at 1500 rpm where the voltage is
    short), q = 0.5 settles."""
    late = {}
    for kind in ("conv", "mixed"):
        sub = {("conv", 0): "a", ("conv", 1500): "b", ("mixed", 0): "c", ("mixed", 1500): "d"}
        sc, sig, _ = _sim(f"fig4_16{sub[kind, rpm]}_im_{kind}_torque_step_{rpm}rpm")
        o = oscillation_summary(sc, sig)
        late[kind] = o["late"]
        if kind == "conv" and rpm == 0:
            assert o["sign_changes"] > 100
    if rpm == 0:
        assert late["conv"] > 0.5 and late["mixed"] < 0.02, late
    else:
        assert late["conv"] > 0.2 and late["mixed"] < 0.25 * late["conv"], late


def test_fig4_16_main_flux_saturation_alone_leaves_q1_stable():
    """Our finding (README): without the imposed σL_s error the saturating plant does not
    destabilize q = 1 — the current loop's gain σL_s hardly depends on the magnetizing
    inductance. Also checks the torque reaches rated (7.4 N·m) through (2.27)."""
    sc, sig, _ = _sim("fig4_16a_im_conv_torque_step_0rpm", ["controller.im.sigma_Ls_scale=1.0"])
    assert oscillation_summary(sc, sig)["late"] < 0.01
    tau = sig["rotor_state"]["effort"]
    assert tau[-1] == pytest.approx(7.4, rel=0.02)


def test_im_premagnetized_start_is_a_steady_state():
    """initial.psi_r = 0.9 Vs starts the plant in the steady state of that flux (i_sd from
    :meth:`IMParams.steady_state` of the saturating machine). The controller starts with zero
    voltage and estimate, so i_d dips for a few periods (R_s i_sd ≈ 10 V missing) and returns;
    the flux hardly moves."""
    sc, sig, bench = _sim("fig4_16c_im_mixed_torque_step_0rpm",
                          ["references.torque=0", "duration=0.004",
                           "controller.im.sigma_Ls_scale=1.0"])
    i_d = sig["i_s_dq"]["x"]
    expected = im_params(sc).steady_state(0.9, 0.0, 0.0)["i_sd"]
    assert i_d[0] == pytest.approx(expected, rel=1e-12)
    assert i_d[-1] == pytest.approx(expected, abs=1e-3)
    assert np.ptp(sig["psi_r_ab"]["z"]) < 1e-3
    assert machine_params(sc).saturation is not None
    assert expected == pytest.approx(0.9 / 0.245, rel=1e-9)  # secant L_m at rated flux


# -- Fig. 4.18: flux control --------------------------------------------------------------------

@pytest.mark.parametrize("sub,kind,p1", [("b", "conv", 0.9), ("d", "mixed", 0.9)])
def test_fig4_18_flux_step_reaches_rated_flux(sub, kind, p1):
    sc, sig, _ = _sim(f"fig4_18{sub}_im_{kind}_flux_step_0_9Vs")
    psi = sig["psi_r_ab"]["z"]
    assert psi[-1] == pytest.approx(p1, abs=0.01)
    # the observer's estimate and the true flux agree at the end (premagnetized, known start)
    assert sig["psi_r_ab_est"]["z"][-1] == pytest.approx(psi[-1], abs=0.01)
    assert oscillation_summary(sc, sig)["end"] < 0.01


def test_flux_control_on_a_linear_plant_is_exact():
    sc, sig, _ = _sim("fig4_18a_im_conv_flux_step_0_45Vs", ["machine.im.saturation.enabled=false"])
    assert sig["psi_r_ab"]["z"][-1] == pytest.approx(0.45, abs=1e-4)


# -- Fig. 4.15: SynRM ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["fig4_15a_synrm_iq_step_0rpm_id0",
                                  "fig4_15a_synrm_iq_step_0rpm_id2",
                                  "fig4_15b_synrm_iq_step_1000rpm_id0",
                                  "fig4_15b_synrm_iq_step_1000rpm_id2"])
def test_fig4_15_small_signal_steps_settle_fast(name):
    sc, sig, _ = _sim(name)
    st = step_summary(sc, sig)
    assert st["settling_time"] < 2e-3 and abs(st["steady_state_error"]) < 1e-9
    assert oscillation_summary(sc, sig)["late"] < 1e-6


def test_fig4_15_conventional_deadbeat_is_worse_on_the_saturated_synrm():
    """With q = 1 (T_LP = 3 T_s) instead of the seed's tuning the same step at i_d = 2 A overshoots
    and settles more slowly — the linear model's inductance is far off at 2 A."""
    sc, sig, _ = _sim("fig4_15a_synrm_iq_step_0rpm_id2")
    sc1, sig1, _ = _sim("fig4_15a_synrm_iq_step_0rpm_id2",
                        ["controller.deadbeat.q=1.0", "controller.deadbeat.T_LP=null"])
    st, st1 = step_summary(sc, sig), step_summary(sc1, sig1)
    assert st1["settling_time"] > 3 * st["settling_time"]


@pytest.mark.parametrize("name", ["fig4_15c_synrm_mtpa_0rpm", "fig4_15d_synrm_mtpa_1000rpm"])
def test_fig4_15_mtpa_reaches_rated_torque(name):
    sc, sig, _ = _sim(name)
    i = sig["i_s_dq"]
    assert i["x"][-1] == pytest.approx(1.0, abs=1e-6)
    assert i["y"][-1] == pytest.approx(math.sqrt(3.0), abs=1e-6)
    # rated torque of the model at (1, √3) A (the true saturating plant's torque)
    assert sig["rotor_state"]["effort"][-1] == pytest.approx(1.67, abs=0.01)


def test_synrm_torque_reference_uses_mtpa_60_degrees_and_premagnetization():
    sc, sig, _ = _sim("fig4_15c_synrm_mtpa_0rpm",
                      ["references.i_q=null", "references.torque=[[0,0],[0.03,0.5]]"])
    ref = sig["i_s_dq_ref"]
    k = 1.5 * 2 * (0.35 - 0.28) * math.cos(math.pi / 3) * math.sin(math.pi / 3)
    i = math.sqrt(0.5 / k)
    assert ref["y"][-1] == pytest.approx(i * math.sin(math.pi / 3), rel=1e-12)
    assert ref["x"][-1] == pytest.approx(max(1.0, i * 0.5), rel=1e-12)  # premagnetization floor


# -- through the graph ----------------------------------------------------------------------------

@pytest.mark.parametrize("name,mode", [("fig4_16c_im_mixed_torque_step_0rpm", []),
                                       ("fig4_15c_synrm_mtpa_0rpm", ["--single-process"])])
def test_graph_run_equals_in_process_run(tmp_path, name, mode):
    """The machine type is a parameter of the same plant node: a graph run of an IM / SynRM
    scenario records the same bag as the in-process stepper, with the IM's flux topics."""
    args = ["--set", "duration=0.01"]
    run_cli("run", SCENARIOS / f"{name}.yaml", "--out", tmp_path / "g", *args, *mode)
    run_cli("run", SCENARIOS / f"{name}.yaml", "--out", tmp_path / "p", *args, "--in-process")
    a = read_signals(tmp_path / "g" / "bag")
    b = read_signals(tmp_path / "p" / "bag")
    assert a.keys() == b.keys()
    for topic in a:
        for field in a[topic]:
            np.testing.assert_array_equal(a[topic][field], b[topic][field])
    if "im" in name:
        assert {"psi_r_ab", "psi_r_ab_est", "psi_r_ref"} <= a.keys()
        assert len(a["psi_r_ab"]["t"]) == 160


# -- scenario checks ------------------------------------------------------------------------------

@pytest.mark.parametrize("override,field", [
    ("controller.type=mpc", "machine.type"),
    ("inverter.hold=dq", "inverter.hold"),
    ("protection.safe_state=open_circuit", "protection.safe_state"),
    ("machine.im.params.L_m=0.3", "machine.im.params.L_m"),
])
def test_im_scenario_errors_name_the_field(override, field):
    with pytest.raises(ScenarioError) as err:
        scenario.load(SCENARIOS / "fig4_16a_im_conv_torque_step_0rpm.yaml", [override])
    assert err.value.field == field, str(err.value)


def test_im_harmonics_need_an_initial_flux():
    with pytest.raises(ScenarioError) as err:
        scenario.load(SCENARIOS / "fig4_17a_im_pi_1500rpm_harmonics.yaml",
                      ["machine.initial.psi_r=0"])
    assert err.value.field == "machine.initial.psi_r"


def test_cli_rejects_a_bad_machine_combination_before_starting(tmp_path):
    proc = run_cli("run", SCENARIOS / "fig4_15c_synrm_mtpa_0rpm.yaml", "--out", tmp_path / "x",
                   "--set", "controller.type=mpc", check=False)
    assert proc.returncode == 2 and "machine.type" in proc.stderr
    assert not (tmp_path / "x" / "bag").exists()


# -- Fig. 4.17: flux harmonics at 1500 rpm, PI vs deadbeat -----------------------------------------

def test_fig4_17_deadbeat_halves_the_harmonic_ripple_of_the_pi():
    """The 6th harmonic (150 Hz at 25 Hz) calibrated to the seed's 0.2 A with the PI; the
    deadbeat's ripple is then below the seed's 0.1 A."""
    from drive_ros.core.summary import ripple_summary

    r = {}
    for sub, kind in (("a", "pi"), ("b", "deadbeat")):
        sc, sig, _ = _sim(f"fig4_17{sub}_im_{kind}_1500rpm_harmonics")
        r[kind] = ripple_summary(sc, sig)
    assert 0.15 < r["pi"]["i_q_p2p_A"] < 0.3
    assert r["deadbeat"]["i_q_p2p_A"] < 0.1
    assert r["deadbeat"]["i_q_p2p_A"] < 0.5 * r["pi"]["i_q_p2p_A"]
    assert r["pi"]["i_q_ripple_peak_Hz"] == pytest.approx(150.0, abs=1.0)


def test_synrm_controller_model_needs_L_d_above_L_q():
    with pytest.raises(ScenarioError) as err:
        scenario.load(SCENARIOS / "fig4_15c_synrm_mtpa_0rpm.yaml", ["controller.params.L_q=0.4"])
    assert err.value.field == "controller.params.L_d"
