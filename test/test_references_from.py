"""`drive-ros run --references-from BAG`: the external references a run received, recorded in its
bag, become the scenario's profile, and the new run reproduces the recorded one."""
from __future__ import annotations

import json
import math

import pytest

import drive_ros
from drive_ros import paths
from drive_ros.bag.reader import read_raw
from drive_ros.core import scenario
from drive_ros.core.bench import ReferenceStage
from drive_ros.core.references import with_references

from conftest import run_cli
from test_faults import _fuzz_run

EXTERNAL = {"torque_ref", "speed_ref"}  # in the bag only because they came from outside


def _messages(bag) -> dict[str, list]:
    """Per topic (relative name), every message as (log time, sequence, type, CDR bytes)."""
    out: dict[str, list] = {}
    for m in read_raw(bag):
        out.setdefault(m.topic.rsplit("/", 1)[-1], []).append(
            (m.log_ns, m.sequence, m.type, m.data))
    return out


TORQUE = ["--set", "duration=0.06", "--set", "references.torque=0", "--set", "load.speed_rpm=0"]


@pytest.mark.parametrize("scenario_name, topic, values, overrides", [
    ("demo", "torque_ref", [2.0, "nan", -1e308, 1.5, -0.5], TORQUE),
    ("speed_step_pi", "speed_ref", [20.0, "nan", -300.0, 1.5, -0.5],
     ["--set", "duration=0.06", "--single-process"]),
])
def test_a_run_with_references_from_its_bag_reproduces_it(tmp_path, scenario_name, topic,
                                                           values, overrides):
    """References published from another process during a graph run (one rejected, -1e308 N·m
    clamped); a run of the same scenario with --references-from that bag (in-process) records
    every topic byte for byte as the graph run did, except the external reference itself."""
    out, _, (floats, _) = _fuzz_run(tmp_path, scenario_name, topic, values, overrides)
    assert min(floats["matched"]) == 1
    sets = [o for o in overrides if o != "--single-process"]
    again = tmp_path / "again"
    run_cli("run", scenario_name, "--in-process", "--out", again, *sets,
            "--references-from", out / "bag")
    recorded, replayed = _messages(out / "bag"), _messages(again / "bag")
    assert len(recorded[topic]) == len(values)
    assert set(recorded) - set(replayed) == {topic}
    assert set(replayed) == set(recorded) - EXTERNAL
    for name, messages in replayed.items():
        assert messages == recorded[name], name
    # the profile differs from the scenario's: without it, the run is another one
    plain = tmp_path / "plain"
    run_cli("run", scenario_name, "--in-process", "--out", plain, *sets)
    assert _messages(plain / "bag")["u_s_ab_cmd"] != recorded["u_s_ab_cmd"]
    summary = json.loads((again / "summary.json").read_text())
    assert summary["overrides"] == sets[1::2]


def test_the_api_takes_references_from_a_bag_and_a_bag_without_them_is_refused(tmp_path):
    """``drive_ros.run(..., references_from=BAG)``; a bag without torque_ref: one line, exit 2,
    nothing written."""
    base = drive_ros.run("demo", {"duration": 0.002}, out=tmp_path / "base")
    with pytest.raises(ValueError, match="has no torque_ref"):
        drive_ros.run("demo", {"duration": 0.002}, references_from=base.bag)
    proc = run_cli("run", "demo", "--in-process", "--out", tmp_path / "x", "--references-from",
                   base.bag, check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "has no torque_ref" in proc.stderr, proc.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("interp, torque", [
    ("step", "[[0, 0.5], [0.001, 1.0], [0.02, 3.0]]"),  # varies before the first message
    ("linear", "[[0, 0.5], [0.003, 0.5], [0.02, 3.0]]"),  # constant before it, then a ramp
])
def test_the_profile_gives_at_every_period_the_value_the_run_applied(interp, torque):
    """Core: the stage of the converted scenario gives, period by period, the references the
    stage of the recorded run gave with the messages applied as the controller applies them
    (two in one period: the last wins; NaN rejected; 1e308 clamped)."""
    sc = scenario.load(paths.scenario("demo"), [f"references.interp={interp}",
                                                f"references.torque={torque}"])
    T = round(sc.T_s * 1e9)
    messages = [(40 * T, 2.0), (40 * T, -1.0), (100 * T, math.nan), (101 * T, 1e308),
                (160 * T, 0.25)]
    new = ReferenceStage(with_references(sc, messages))
    old = ReferenceStage(sc)
    for k in range(400):
        for t, value in messages:
            if t == k * T:
                old.external_torque(value)
        assert new.values(k * T) == old.values(k * T), k
    assert old.values(399 * T)[0] == 0.25


def test_what_cannot_be_reproduced_exactly_is_refused():
    T = round(scenario.load(paths.scenario("speed_step_pi")).T_s * 1e9)
    speed = scenario.load(paths.scenario("speed_step_pi"))
    with pytest.raises(ValueError, match="speed_ref -1e\\+308 rad/s has no exact rpm"):
        with_references(speed, [(0, -1e308)])
    with pytest.raises(ValueError, match="not a speed PI update"):
        with_references(speed, [(T, 1.0)])  # the speed PI updates every decimation periods
    ramp = scenario.load(paths.scenario("demo"), ["references.interp=linear",
                                                  "references.torque=[[0, 0], [0.01, 1]]"])
    with pytest.raises(ValueError, match="references.torque: varies before"):
        with_references(ramp, [(40 * T, 1.0)])
    with pytest.raises(ValueError, match="no valid torque_ref"):
        with_references(ramp, [(0, math.nan)])
