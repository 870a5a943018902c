"""FCS predictive control on the bench (issue 8): the Fig. E.1/E.2 run-ups through the shared
stages and the node graph."""
from __future__ import annotations

import numpy as np
import pytest

from drive_ros.bag.reader import read_signals
from drive_ros.core import scenario
from drive_ros.core.scenario import ScenarioError
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import spectrum_summary

from conftest import SCENARIOS, run_cli


def _spectrum(i_max: int, q: str, overrides=()):
    fig = "E_1" if i_max == 10 else "E_2"
    sc = scenario.load(SCENARIOS / f"fig{fig}_fcs_runup_{i_max}A_q{q}.yaml", list(overrides))
    col = SignalCollector(sc)
    run(sc, sink=col)
    return sc, col.signals(), spectrum_summary(sc, col.signals())


def test_24A_ripple_peak_at_6_to_7_kHz_shrinks_at_q02_with_the_same_rise():
    s = {q: _spectrum(24, q)[2] for q in ("1_0", "0_5", "0_2")}
    assert 6000 <= s["1_0"]["peak_Hz"] <= 7500 and s["1_0"]["peak_A"] > 0.3
    assert s["0_2"]["peak_A"] < 0.7 * s["1_0"]["peak_A"]
    assert s["0_5"]["peak_A"] < s["1_0"]["peak_A"]
    rises = [v["rise_90_s"] for v in s.values()]
    assert max(rises) - min(rises) <= 2 * 30.769e-6
    # fewer switchings with smaller q
    assert s["0_2"]["switching_frequency_Hz"] < s["1_0"]["switching_frequency_Hz"]


def test_24A_peak_comes_from_the_saturated_inductance():
    _, _, lin = _spectrum(24, "1_0", ["machine.saturation_q.enabled=false"])
    _, _, sat = _spectrum(24, "1_0")
    assert lin["peak_A"] < 0.3 * sat["peak_A"]


def test_10A_the_three_q_behave_alike():
    s = {q: _spectrum(10, q)[2] for q in ("1_0", "0_5", "0_2")}
    peaks = [v["peak_A"] for v in s.values()]
    assert max(peaks) < 0.1 and max(peaks) < 1.5 * min(peaks)
    assert len({round(v["rise_90_s"], 6) for v in s.values()}) == 1


def test_graph_run_equals_in_process_run(tmp_path):
    name = SCENARIOS / "figE_2_fcs_runup_24A_q0_5.yaml"
    args = ["--set", "duration=0.005"]
    run_cli("run", name, "--out", tmp_path / "g", *args, "--single-process")
    run_cli("run", name, "--out", tmp_path / "p", *args, "--in-process")
    a, b = read_signals(tmp_path / "g" / "bag"), read_signals(tmp_path / "p" / "bag")
    assert "switch_state" in a and a.keys() == b.keys()
    for topic in a:
        for field in a[topic]:
            np.testing.assert_array_equal(a[topic][field], b[topic][field])


@pytest.mark.parametrize("override,field", [
    ("inverter.limit=circle", "controller.type"),
    ("machine.type=synrm", "machine.type"),
    ("machine.saturation_q.psi_knee=-1", "machine.saturation_q.psi_knee"),
    ("machine.harmonics=[{order: 6, psi_d: 0.001}]", "machine.harmonics"),
])
def test_fcs_scenario_errors_name_the_field(override, field):
    overrides = [override] + (["inverter.u_max=300"] if "circle" in override else [])
    with pytest.raises(ScenarioError) as err:
        scenario.load(SCENARIOS / "figE_1_fcs_runup_10A_q1_0.yaml", overrides)
    assert err.value.field == field, str(err.value)
