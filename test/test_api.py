"""The Python API (import drive_ros): run, load_bag, Result; the README example; the generated
scenario reference."""
from __future__ import annotations

import gc
import json
import re
import subprocess
import sys

import numpy as np
import pytest

import drive_ros
from drive_ros.core import scenario
from drive_ros.core.stepper import SignalCollector, run as run_stepper

from conftest import REPO, SCENARIOS, run_cli

STEP = "fig2_8a_pi_nominal"
SHORT = {"duration": 0.004}


def _same_signals(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for topic, cols in a.items():
        assert set(cols) == set(b[topic]), topic
        for field, values in cols.items():
            np.testing.assert_array_equal(values, b[topic][field], err_msg=f"{topic}.{field}")


def test_readme_example_runs_and_says_what_it_claims(tmp_path):
    """The 10-line example of README "Python API and your own controller", run as a user would."""
    readme = (REPO / "README.md").read_text()
    section = readme.split("## Python API and your own controller", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len([line for line in code.splitlines() if line.strip()]) <= 10
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    nominal, wrong = (float(m) for m in re.findall(r"overshoot ([\d.]+) %", proc.stdout))
    assert nominal == pytest.approx(31, abs=1) and wrong > nominal + 10  # L̂ = 2L: less damped
    assert (tmp_path / "L_q_double.png").stat().st_size > 10_000


def test_run_gives_the_stepper_signals_and_the_cli_summary(tmp_path):
    res = drive_ros.run(STEP, overrides={"controller.scale.L_q": 2, **SHORT}, seed=3,
                        out=tmp_path / "api")
    sc = scenario.load(SCENARIOS / f"{STEP}.yaml", ["controller.scale.L_q=2", "duration=0.004"],
                       seed=3)
    assert res.scenario == sc and res.exit_code == 0
    collect = SignalCollector(sc)
    run_stepper(sc, sink=collect)
    _same_signals(res.signals, collect.signals())
    run_cli("run", STEP, "--in-process", "--out", tmp_path / "cli", "--seed", "3",
            "--set", "controller.scale.L_q=2", "--set", "duration=0.004")
    cli = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert res.summary["step"] == cli["step"] and res.summary["voltage"] == cli["voltage"]
    assert res.summary["overrides"] == ["controller.scale.L_q=2", "duration=0.004"]
    assert cli["overrides"] == ["controller.scale.L_q=2", "duration=0.004"]
    assert (res.bag / "bag_0.mcap").read_bytes() == (tmp_path / "cli" / "bag" / "bag_0.mcap"
                                                      ).read_bytes()
    # a recorded run reads back to the same Result
    back = drive_ros.load_bag(res.bag)
    assert back.scenario == sc and back.overrides == res.overrides and back.exit_code == 0
    _same_signals(back.signals, res.signals)


@pytest.mark.parametrize("name", ["demo", "speed_step_pi", "fig4_16a_im_conv_torque_step_0rpm",
                                  "figE_1_fcs_runup_10A_q1_0"])
def test_in_process_signals_are_the_collected_ones_and_equal_the_bag_exactly(
        name, tmp_path, monkeypatch):
    """In-process, run() returns what it collected while it ran (the bag is not read back), and
    that is exactly what load_bag reads from the run's bag: topics, fields, dtypes, values."""
    import drive_ros.api
    import drive_ros.bag.reader

    def no_reading(*args, **kwargs):
        raise AssertionError("run() read the bag back")

    with monkeypatch.context() as m:
        m.setattr(drive_ros.bag.reader, "read_signals", no_reading)
        m.setattr(drive_ros.api, "read_signals", no_reading, raising=False)
        res = drive_ros.run(name, overrides={"duration": 0.01}, out=tmp_path / "run")
    back = drive_ros.load_bag(tmp_path / "run").signals
    assert set(res.signals) == set(back) and len(back) >= 8
    for topic, cols in back.items():
        assert set(res.signals[topic]) == set(cols), topic
        for field, values in cols.items():
            ours = res.signals[topic][field]
            assert ours.dtype == values.dtype and np.array_equal(ours, values), (topic, field)


def test_overrides_as_list_or_dict_and_a_scenario_mapping_are_the_same_run():
    import yaml

    raw = yaml.safe_load((SCENARIOS / f"{STEP}.yaml").read_text())
    a = drive_ros.run(STEP, overrides=["controller.type=deadbeat", "duration=0.002"])
    b = drive_ros.run(raw, overrides={"controller.type": "deadbeat", "duration": 0.002})
    _same_signals(a.signals, b.signals)
    assert "e_s_dq_est" in a.signals  # the deadbeat's own topics
    assert raw["controller"] == {"type": "pi"}  # the caller's mapping is not changed


def test_graph_mode_gives_the_in_process_bag(tmp_path):
    ip = drive_ros.run(STEP, overrides=SHORT, out=tmp_path / "ip")
    graph = drive_ros.run(STEP, overrides=SHORT, mode="graph", out=tmp_path / "graph")
    assert (ip.bag / "bag_0.mcap").read_bytes() == (graph.bag / "bag_0.mcap").read_bytes()
    assert graph.summary["mode"] == "multi-process" and graph.exit_code == 0
    assert graph.summary["controller_compute_time"]["n"] == 64
    _same_signals(ip.signals, graph.signals)


def test_bad_input_raises_before_anything_is_written(tmp_path):
    with pytest.raises(drive_ros.ScenarioError, match="controller.scale.L_q: expected a number"):
        drive_ros.run(STEP, overrides={"controller.scale.L_q": "abc"}, out=tmp_path / "x")
    with pytest.raises(drive_ros.ScenarioError, match="nokey: unknown key"):
        drive_ros.run(STEP, overrides=["nokey=1"], out=tmp_path / "x")
    with pytest.raises(ValueError, match="mode must be one of"):
        drive_ros.run(STEP, mode="fast", out=tmp_path / "x")
    assert not (tmp_path / "x").exists()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError):
        drive_ros.run(STEP, overrides=SHORT, out=tmp_path / "full")
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"


def test_a_broken_controller_raises_controller_error_with_a_closed_bag(tmp_path):
    from drive_ros.bag.reader import bag_info

    (tmp_path / "bad.py").write_text("class Bad:\n    def __init__(self, setup):\n        pass\n"
                                     "    def step(self, p):\n"
                                     "        return [p.k / (p.k - 7), 0]\n")
    bad = {"controller.type": "custom", "controller.custom.class": f"{tmp_path / 'bad.py'}:Bad"}
    with pytest.raises(drive_ros.ControllerError, match=r"Bad .* failed in period 7 .*"
                                                        r"ZeroDivisionError"):
        drive_ros.run(STEP, out=tmp_path / "run", overrides=bad)
    assert bag_info(tmp_path / "run" / "bag")["complete"]
    with pytest.raises(drive_ros.ControllerError) as err:  # a temporary run directory
        drive_ros.run(STEP, overrides=bad)
    assert drive_ros.load_bag(err.value.bag).signals["u_s_dq_cmd"]["t"].size == 7


def test_a_temporary_run_directory_lives_as_long_as_the_result():
    res = drive_ros.run(STEP, overrides=SHORT)
    out = res.out
    assert (out / "bag" / "metadata.yaml").exists() and (out / "summary.json").exists()
    del res
    gc.collect()
    assert not out.exists()


def test_import_drive_ros_is_cheap_and_names_its_surface():
    code = ("import sys, drive_ros\n"
            "heavy = [m for m in ('numpy', 'scipy', 'matplotlib', 'rclpy', 'yaml', "
            "'drive_ros.core.bench') if m in sys.modules]\n"
            "print(heavy)\nsys.exit(1 if heavy else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for name in drive_ros.__all__:
        assert getattr(drive_ros, name) is not None and name in dir(drive_ros)
    with pytest.raises(AttributeError):
        drive_ros.no_such_name  # noqa: B018


# -- the scenario reference --------------------------------------------------------------------

ALL_FIELDS = [*scenario.leaves(scenario.SCHEMA),
              *scenario.leaves(scenario.HARMONIC_FIELDS, "harmonics[i]"),
              *scenario.leaves(scenario.SEED_VALUE_FIELDS, "seed_values.<path>")]


def test_scenario_reference_is_generated_from_the_schema():
    doc = (REPO / scenario.REFERENCE_FILE).read_text()
    assert doc == scenario.reference_markdown(), (
        "docs/scenario_reference.md is stale: python -m drive_ros.core.scenario > "
        "docs/scenario_reference.md")
    for path, _ in scenario.leaves(scenario.SCHEMA):
        assert f"| `{path}` |" in doc, path


def test_every_key_has_a_meaning_and_numbers_have_a_unit():
    missing = []
    for path, f in ALL_FIELDS:
        if not f.doc:
            missing.append(f"{path}: no meaning")
        if f.kind in ("float", "int", "points", "floats2", "floats3", "q") and not f.unit:
            missing.append(f"{path}: no unit")
        if f.optional and not f.none:
            missing.append(f"{path}: no meaning of null")
        if f.kind == "points" and not f.unit.startswith("s, "):
            missing.append(f"{path}: a profile's unit is 's, <unit of the value>'")
    assert missing == []
    assert len(ALL_FIELDS) > 150
