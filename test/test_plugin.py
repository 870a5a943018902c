"""Controller plug-ins (controller.type custom): the contract, the example PI with back-EMF
feed-forward against an independent loop, all three modes bit-identical, broken plug-ins."""
from __future__ import annotations

import json
import math
import os
import textwrap

import numpy as np
import pytest

from drive_ros.bag.reader import bag_info, read_signals
from drive_ros.core import scenario
from drive_ros.core.bench import ControllerStage
from drive_ros.core.control.contract import ControllerError
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.topics import plugin_signals, topic_table

from conftest import REPO, SCENARIOS, run_cli

EXAMPLE = REPO / "examples" / "pi_backemf.yaml"
PI_CLASS = f"{REPO / 'examples' / 'pi_backemf.py'}:PIBackEMF"
STEP = SCENARIOS / "fig2_8a_pi_nominal.yaml"  # PMSM at standstill, i_q* 0 -> 2 A at 2 ms
FAST = dict(os.environ, DRIVE_ROS_COMMAND_TIMEOUT="2", DRIVE_ROS_END_TIMEOUT="5")


def _signals(path, overrides=()) -> tuple[dict, dict]:
    sc = scenario.load(path, list(overrides))
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    return sc, collect.signals()


# -- the example plug-in against closed forms ----------------------------------------------------

def test_example_pi_equals_an_independent_loop_at_standstill():
    """At 0 rpm each axis is an R-L load: the bench with the plug-in gives exactly the loop
    i[k+1] = a i[k] + b u[k] (exact ZOH, a = exp(-R T_s/L_q)) with the two-step delay and the
    PI u[k+1] = K_p e[k] + x[k], x[k] = x[k-1] + K_i T_s e[k], K_p = α_c L, K_i = α_c R."""
    alpha = 1500.0
    sc, sig = _signals(STEP, ["controller.type=custom", f"controller.custom.class={PI_CLASS}",
                              f"controller.custom.params.alpha_c={alpha}"])
    p = sc.machine.params
    R, L, T = p.R_s, p.L_q, sc.T_s
    a = math.exp(-R * T / L)
    b = (1.0 - a) / R
    ref = sig["i_s_dq_ref"]["y"]
    K = ref.size
    i, u_held, x = np.zeros(K + 1), 0.0, 0.0
    u_cmd = np.zeros(K)
    for k in range(K):
        e = ref[k] - i[k]
        x += alpha * R * T * e
        u_cmd[k] = alpha * L * e + x
        i[k + 1] = a * i[k] + b * u_held
        u_held = u_cmd[k]
    assert ref.max() == 2.0 and np.abs(u_cmd).max() < 220.0  # a real step, never saturated
    np.testing.assert_allclose(sig["i_s_dq"]["y"], i[:K], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sig["u_s_dq_cmd"]["y"], u_cmd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sig["i_s_dq"]["x"], 0.0, atol=1e-12)


def test_back_emf_feed_forward_makes_the_step_at_1000_rpm_that_of_standstill():
    """With u_ff = ω_el (-L̂_q i_q, L̂_d i_d + ψ̂_PM) each axis is an R-L load at any speed: the
    torque step at 1000 rpm (back-EMF 105 V) rises as at standstill and settles; without the
    feed-forward the integrator has to build up the back-EMF and is far off at the end."""
    from drive_ros.core.summary import step_summary

    runs = {}
    for rpm, ff in ((0, True), (1000, True), (1000, False)):
        sc, sig = _signals(EXAMPLE, [f"load.speed_rpm={rpm}",
                                     f"controller.custom.params.feedforward={ff}"])
        runs[rpm, ff] = (step_summary(sc, sig), sig)
    still, fast, no_ff = (runs[k][0] for k in ((0, True), (1000, True), (1000, False)))
    assert fast["rise_time"] == pytest.approx(still["rise_time"], rel=0.1)
    assert abs(fast["steady_state_error"]) < 0.005 * fast["final"]
    assert abs(no_ff["steady_state_error"]) > 0.2 * no_ff["final"]
    # before the step, from 1 ms on, the feed-forward holds i ≈ 0: what is left is the first
    # periods' short-circuit transient (0.9 A before the first command applies), which the
    # internal-model PI rejects with the plant's own time constant L/R = 7.8 ms
    sig = runs[1000, True][1]
    t = sig["i_s_dq"]["t"] / 1e9
    hold = (t > 0.001) & (t < 0.005)
    assert np.abs(sig["i_s_dq"]["y"][hold]).max() < 0.05
    assert np.abs(runs[1000, False][1]["i_s_dq"]["y"][hold]).max() > 1.0


def test_declared_signal_is_recorded_with_its_stamp_and_value():
    """u_s_dq_ff (declared with stamp t_k+1) is the feed-forward of the measured current and
    speed."""
    sc, sig = _signals(EXAMPLE, [f"controller.custom.class={PI_CLASS}"])
    topic = next(t for t in topic_table(sc) if t.name == "u_s_dq_ff")
    assert (topic.publisher, topic.units) == ("controller", "V") and "t_k+1" in topic.description
    ff, meas, rotor = sig["u_s_dq_ff"], sig["i_s_dq_meas"], sig["rotor_meas"]
    np.testing.assert_array_equal(ff["t"], meas["t"] + round(sc.T_s * 1e9))
    p = sc.machine.params
    w = p.n_p * rotor["velocity"]
    np.testing.assert_allclose(ff["x"], -w * p.L_q * meas["y"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ff["y"], w * (p.L_d * meas["x"] + p.psi_pm), rtol=1e-12)
    assert w[0] == pytest.approx(3 * 1000 * math.pi / 30)


def test_plugin_gets_the_controller_model_and_reset_before_period_0(tmp_path):
    mod = tmp_path / "probe.py"
    mod.write_text(textwrap.dedent("""
        from drive_ros import Controller

        class Probe(Controller):
            def __init__(self, setup, gain=1.0):
                self.resets = 0  # per instance (validation builds one too)
                super().__init__(setup)
                self.gain, self.seen = gain, []

            def reset(self):
                self.resets += 1

            def step(self, p):
                self.seen.append(p)
                return [0.0, 0.0]
    """))
    sc = scenario.load(STEP, ["controller.type=custom", f"controller.custom.class={mod}:Probe",
                              "controller.custom.params.gain=3", "controller.scale.L_q=2",
                              "load.speed_rpm=600"])
    stage = ControllerStage(sc)
    obj = stage.law.obj
    assert obj.resets == 1 and obj.gain == 3
    assert obj.setup.params.L_q == 2 * 7.2e-3 and obj.setup.u_max == 220.0  # L̂_q = 2 L_q
    stage.step(62500, (1.0, -0.5, -0.5), 0.125, 60.0)  # i along α; n_p = 3
    p = obj.seen[0]
    assert (p.k, p.t, p.t_ns, p.omega_el, p.theta_el) == (1, 62.5e-6, 62500, 180.0, 0.375)
    np.testing.assert_allclose(p.i_abc, [1.0, -0.5, -0.5])
    np.testing.assert_allclose(p.i_ab, [1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(p.i_dq, [math.cos(0.375), -math.sin(0.375)], atol=1e-15)
    assert p.theta_u == pytest.approx(0.375 + 1.5 * 180.0 * 62.5e-6)
    assert p.tau_ref == 0.0 and p.i_dq_ref.tolist() == [0.0, 0.0]  # i_q* steps at 2 ms


# -- modes, regress, entry points --------------------------------------------------------------

def test_plugin_bags_are_bit_identical_in_all_three_modes(tmp_path):
    bags = {}
    for mode in ("--in-process", "--single-process", None):
        out = tmp_path / (mode or "multi").strip("-")
        run_cli("run", EXAMPLE, "--out", out, "--set", "duration=0.004",
                *([mode] if mode else []))
        bags[mode] = (out / "bag" / "bag_0.mcap").read_bytes()
    assert bags["--in-process"] == bags["--single-process"] == bags[None]
    sig = read_signals(tmp_path / "multi" / "bag")
    assert len(sig["u_s_dq_ff"]["t"]) == 64
    # and the controller regression, given the class, reproduces the plug-in's commands bit for bit
    report = json.loads(run_cli("regress", tmp_path / "multi" / "bag", "--controller",
                                "examples/pi_backemf.py:PIBackEMF").stdout)
    assert report["identical"] and report["topics"]["u_s_dq_cmd"]["samples"] == 64


def test_entry_point_name_selects_an_installed_controller(tmp_path, monkeypatch):
    pkg = tmp_path / "site"
    (pkg / "my_ctl-1.0.dist-info").mkdir(parents=True)
    (pkg / "my_ctl-1.0.dist-info" / "METADATA").write_text("Name: my-ctl\nVersion: 1.0\n")
    (pkg / "my_ctl-1.0.dist-info" / "entry_points.txt").write_text(
        "[drive_ros.controllers]\nconst_q = my_ctl:ConstQ\n")
    (pkg / "my_ctl.py").write_text("class ConstQ:\n    frame = 'dq'\n"
                                   "    def __init__(self, setup, u_q=1.0):\n"
                                   "        self.u_q = u_q\n"
                                   "    def step(self, p):\n        return (0.0, self.u_q)\n")
    monkeypatch.syspath_prepend(str(pkg))
    sc, sig = _signals(STEP, ["controller.type=custom", "controller.custom.class=const_q",
                              "controller.custom.params.u_q=5", "duration=0.001"])
    np.testing.assert_array_equal(sig["u_s_dq_cmd"]["y"], 5.0)  # a duck-typed class works too
    sc = scenario.load(STEP, ["controller.type=custom", "controller.custom.class=no_such"])
    with pytest.raises(ControllerError, match=r"no entry point 'no_such' .*const_q"):
        run(sc)


# -- bad input and broken plug-ins -----------------------------------------------------------------

BROKEN = textwrap.dedent("""
    import math

    from drive_ros import Controller, Signal


    class Zero(Controller):
        def step(self, p):
            return (0.0, 0.0)


    class RaisesAt5(Zero):
        def step(self, p):
            if p.k == 5:
                raise RuntimeError("boom")
            return (0.0, 0.0)


    class WrongShape(Zero):
        def step(self, p):
            return (0.0, 0.0, 0.0)


    class NaNAt3(Zero):
        def step(self, p):
            return (math.nan if p.k == 3 else 0.0, 0.0)


    class NotNumbers(Zero):
        def step(self, p):
            return "volts"


    class BadInit(Zero):
        def __init__(self, setup):
            raise ValueError("no model")


    class WritesInput(Zero):
        def step(self, p):
            p.i_dq[0] = 0.0
            return (0.0, 0.0)


    class MissingSignal(Zero):
        signals = {"my_signal": Signal("A", "a current")}


    class TooLongSignal(Zero):
        signals = {"my_signal": Signal("A", "a current")}

        def step(self, p):
            return (0.0, 0.0), {"my_signal": [1, 2, 3, 4]}


    class ClashingSignal(Zero):
        signals = {"i_s_dq": Signal("A", "the bench's own topic")}


    class CamelSignal(Zero):
        signals = {"mySignal": Signal("A", "not snake_case")}


    class BadFrame(Zero):
        frame = "xy"
""")


@pytest.fixture
def broken(tmp_path):
    (tmp_path / "broken.py").write_text(BROKEN)
    (tmp_path / "import_fails.py").write_text("import no_such_module_xyz\n")
    return tmp_path


@pytest.mark.parametrize("cls, params, message", [
    ("broken.py:RaisesAt5", {}, r"RaisesAt5 .* failed in period 5 \(t = 0.3125 ms\): step\(\) "
                                r"raised RuntimeError: boom \(.*broken.py:\d+\)"),
    ("broken.py:WrongShape", {}, r"WrongShape .* period 0 .*2 numbers .*shape \(3,\)"),
    ("broken.py:NaNAt3", {}, r"NaNAt3 .* period 3 .*non-finite voltage \[nan, 0.0\]"),
    ("broken.py:NotNumbers", {}, r"NotNumbers .* period 0 .*2 numbers, got 'volts'"),
    ("broken.py:WritesInput", {}, r"WritesInput .* period 0 .*read-only"),
    ("broken.py:MissingSignal", {}, r"MissingSignal .* period 0 .*missing \['my_signal'\]"),
    ("broken.py:TooLongSignal", {}, r"period 0 .*signal 'my_signal' must be 1 to 3 numbers"),
    ("broken.py:BadInit", {}, r"BadInit .*before period 0.*ValueError: no model"),
    ("broken.py:Zero", {"gain": 2}, r"Zero .*before period 0.*takes no parameters.*gain"),
    ("broken.py:ClashingSignal", {}, r"before period 0.*'i_s_dq' is a topic of the bench"),
    ("broken.py:CamelSignal", {}, r"before period 0.*'mySignal' is not a snake_case"),
    ("broken.py:BadFrame", {}, r"BadFrame .*before period 0.*frame must be one of"),
    ("broken.py:Missing", {}, r"before period 0.*has no attribute 'Missing'"),
    ("import_fails.py:X", {}, r"before period 0.*ModuleNotFoundError: No module named "
                              r"'no_such_module_xyz'"),
    ("nowhere.py:X", {}, r"before period 0.*nowhere.py not found"),
    ("no_such_package.mod:X", {}, r"before period 0.*No module named 'no_such_package'"),
])
def test_a_broken_plugin_is_a_controller_error_naming_class_and_period(broken, cls, params,
                                                                       message):
    spec = cls if cls.startswith("no_such_package") else f"{broken / cls}"
    sc = scenario.load(STEP, ["controller.type=custom", f"controller.custom.class={spec}",
                              f"controller.custom.params={json.dumps(params)}"])
    with pytest.raises(ControllerError, match=message):
        run(sc)


@pytest.mark.parametrize("cls, period", [("broken.py:RaisesAt5", "period 5"),
                                         ("import_fails.py:X", "before period 0")])
def test_broken_plugin_in_process_exits_1_with_a_closed_bag(broken, tmp_path, cls, period):
    out = tmp_path / "run"
    proc = run_cli("run", STEP, "--in-process", "--out", out, "--set", "controller.type=custom",
                   "--set", f"controller.custom.class={broken / cls}", check=False)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and period in proc.stderr
    assert cls.split(":")[1] in proc.stderr.splitlines()[-1]  # the last line says what failed
    assert bag_info(out / "bag")["complete"]
    n = 5 if period == "period 5" else 0
    assert len(read_signals(out / "bag").get("i_s_abc", {"t": []})["t"]) == n
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == 1 and period in summary["faults"]["controller"]


@pytest.mark.parametrize("mode, cls", [(None, "broken.py:RaisesAt5"),
                                       ("--single-process", "import_fails.py:X")])
def test_broken_plugin_in_the_graph_faults_the_run_with_a_closed_bag(broken, tmp_path, mode, cls):
    """The controller node logs the error and commands nothing more; the plant's watchdog puts
    the inverter into the safe state; exit 1, the bag is closed, and up to the failing period it
    holds what the in-process run holds."""
    spec = ["--set", "controller.type=custom", "--set", f"controller.custom.class={broken / cls}"]
    out, ref = tmp_path / "graph", tmp_path / "ip"
    proc = run_cli("run", STEP, "--out", out, *spec, *([mode] if mode else []), env=FAST,
                   check=False)
    assert proc.returncode == 1, proc.stderr[-3000:]
    k = 5 if "RaisesAt5" in cls else 0
    where = f"period {k}" if k else "before period 0"
    assert f"[ERROR] [controller]: controller {cls.split(':')[1]}" in proc.stderr
    assert where in proc.stderr and "Traceback" not in proc.stderr
    assert bag_info(out / "bag")["complete"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fault"]["kind"] == "watchdog" and where in summary["faults"]["controller"]
    run_cli("run", STEP, "--out", ref, "--in-process", *spec, check=False)
    got, want = read_signals(out / "bag"), read_signals(ref / "bag")
    for topic, cols in want.items():
        for field, values in cols.items():
            np.testing.assert_array_equal(got[topic][field][:values.size], values)
    assert len(got.get("u_s_ab_cmd", {"t": []})["t"]) == k  # none from the failing period on
    assert got["fault"]["t"][0] == (k + 1) * 62500  # so the watchdog trips at t_k+1


def test_bad_custom_section_is_bad_input(tmp_path):
    cases = {("controller.type=custom",): "controller.custom.class: is required",
             ("controller.type=custom", "controller.custom.class=not a spec"):
                 "controller.custom.class: expected 'package.module:ClassName'",
             ("controller.custom.params={1x: 1}",): "controller.custom.params.1x: parameter names",
             ("controller.custom.params.gain=.nan",):
                 "controller.custom.params.gain: must be finite",
             ("controller.custom.params.k=[1, .inf]",): r"controller.custom.params.k\[1\]: must"}
    for overrides, message in cases.items():
        with pytest.raises(scenario.ScenarioError, match=message):
            scenario.load(STEP, list(overrides))
    with pytest.raises(scenario.ScenarioError, match="machine.type: im supports controller.type"):
        scenario.load(SCENARIOS / "fig4_16a_im_conv_torque_step_0rpm.yaml",
                      ["controller.type=custom", f"controller.custom.class={PI_CLASS}"])
    proc = run_cli("run", STEP, "--out", tmp_path / "x", "--set", "controller.type=custom",
                   check=False)
    assert proc.returncode == 2 and "controller.custom.class" in proc.stderr
    assert not (tmp_path / "x").exists()


def test_plugin_signal_declarations_are_checked_against_the_topic_table(broken):
    sc = scenario.load(STEP, ["controller.type=custom",
                              f"controller.custom.class={broken / 'broken.py'}:ClashingSignal"])
    with pytest.raises(ControllerError, match="is a topic of the bench"):
        plugin_signals(sc)
    names = [t.name for t in topic_table(sc)]  # the table itself stays usable for every node
    assert names.count("i_s_dq") == 1 and "mySignal" not in names


def test_synrm_runs_the_example_plugin_with_its_linear_model():
    """The SynRM controller model has ψ̂_PM = 0 (seed's linear model L_d = 350, L_q = 280 mH);
    the plug-in tracks the i_q step of Fig. 4.15 a with it."""
    sc, sig = _signals(SCENARIOS / "fig4_15a_synrm_iq_step_0rpm_id0.yaml",
                       ["controller.type=custom", f"controller.custom.class={PI_CLASS}",
                        "controller.custom.params.alpha_c=300"])
    assert ControllerStage(sc).law.obj.psi_pm == 0.0
    ref, i = sig["i_s_dq_ref"]["y"], sig["i_s_dq"]["y"]
    assert ref[-1] > 0 and abs(i[-1] - ref[-1]) < 0.02 * ref[-1]
