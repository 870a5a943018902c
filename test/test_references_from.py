"""`drive-ros run --references-from BAG`: the external references a run received, recorded in its
bag, become the scenario's profile, and the new run reproduces the recorded one."""
from __future__ import annotations

import json

import pytest

import drive_ros
from drive_ros.bag.reader import read_raw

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


@pytest.mark.parametrize("scenario_name, topic, overrides", [
    ("demo", "torque_ref", ["--set", "duration=0.06", "--set", "references.torque=0",
                            "--set", "load.speed_rpm=0"]),
    ("speed_step_pi", "speed_ref", ["--set", "duration=0.06", "--single-process"]),
])
def test_a_run_with_references_from_its_bag_reproduces_it(tmp_path, scenario_name, topic,
                                                           overrides):
    """References published from another process during a graph run (one clamped, one
    rejected); a run of the same scenario with --references-from that bag (in-process) records
    every topic byte for byte as the graph run did, except the external reference itself."""
    values = [2.0, "nan", -1e308, 1.5, -0.5]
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
