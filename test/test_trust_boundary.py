"""Bags and run directories are untrusted input: reading one never imports a plug-in it names,
`regress` compares only a scenario that describes the recorded run (and replays its external
references), and the commands end with one line where they used to end with a traceback
(README, "Reliability: hostile input")."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from drive_ros.launcher import DomainLease

from conftest import CLI, REPO, run_cli
from test_faults import _fuzz_run

PLUGIN = "examples/pi_backemf.py:PIBackEMF"
IM = REPO / "config" / "scenarios" / "fig4_16a_im_conv_torque_step_0rpm.yaml"


def _one_line(proc) -> str:
    """The single stderr line of a refused command (no traceback)."""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return lines[0]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    rec = tmp_path_factory.mktemp("trust") / "rec"
    run_cli("run", "fig2_8a_pi_nominal", "--out", rec, "--in-process", "--set", "duration=0.003")
    return rec


def _crafted(recorded: Path, tmp_path: Path, spec_of, where: str = "run directory"
             ) -> tuple[Path, Path]:
    """A copy of the run directory whose scenario.yaml names a plug-in that, if imported,
    writes a marker file and raises; returns (run directory, marker). ``where``: the run
    directory's scenario.yaml, or the bag directory's of a bag copied out of its run
    directory (the bag alone in ``work/bag``)."""
    import shutil

    work, marker = tmp_path / "crafted", tmp_path / "IMPORTED"
    shutil.copytree(recorded if where == "run directory" else recorded / "bag",
                    work if where == "run directory" else work / "bag")
    evil = tmp_path / "evil.py"
    evil.write_text(f"import pathlib\npathlib.Path({str(marker)!r}).write_text('imported')\n"
                    f"raise RuntimeError('the crafted plug-in ran')\n")
    file = work / "scenario.yaml" if where == "run directory" else work / "bag" / "scenario.yaml"
    sc = yaml.safe_load(file.read_text())
    sc["controller"]["type"] = "custom"
    sc["controller"]["custom"]["class"] = spec_of(evil)
    file.write_text(yaml.safe_dump(sc))
    return work, marker


SPECS = {"absolute path": lambda f: f"{f}:Evil",
         "relative path": lambda f: f"{os.path.relpath(f, REPO)}:Evil"}  # the CLI runs in REPO


@pytest.mark.parametrize("where", ["run directory", "bag directory"])
@pytest.mark.parametrize("spec", sorted(SPECS))
@pytest.mark.parametrize("verb", ["info", "plot", "play", "recover", "regress", "load_bag"])
def test_reading_a_crafted_run_directory_never_imports_its_plug_in(recorded, tmp_path, verb,
                                                                   spec, where):
    work, marker = _crafted(recorded, tmp_path, SPECS[spec], where)
    args = {"info": ["info", work / "bag"], "plot": ["plot", work, "--out", tmp_path / "p.png"],
            "play": ["play", work / "bag", "--rate", "0"],
            "recover": ["recover", work / "bag", "--out", tmp_path / "copy"],
            "regress": ["regress", work / "bag"]}.get(verb)
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain))
        if args is None:  # the Python API
            proc = subprocess.run([sys.executable, "-c", "import sys, drive_ros; r = drive_ros."
                                   "load_bag(sys.argv[1]); print(r.scenario.controller)",
                                   str(work)], capture_output=True, text=True, timeout=120,
                                  env=env, cwd=REPO)
        else:
            proc = run_cli(*args, env=env, check=False, timeout=180)
    finally:
        lease.release()
    assert not marker.exists(), f"{verb} imported the plug-in the {where} names"
    if args is None:  # it is the crafted scenario that was read
        assert "type='custom'" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]
    if verb == "regress":  # the class must be named by the user
        assert proc.returncode == 2
        line = _one_line(proc)
        assert "--controller" in line and "plug-in" in line, line
    else:
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "Traceback" not in proc.stderr


def test_regress_of_a_plug_in_run_takes_the_class_from_the_command_line(tmp_path):
    out = tmp_path / "plug"
    run_cli("run", REPO / "examples" / "pi_backemf.yaml", "--out", out, "--in-process",
            "--set", "duration=0.004")
    proc = run_cli("regress", out / "bag", check=False)
    assert proc.returncode == 2 and "--controller" in _one_line(proc)
    report = json.loads(run_cli("regress", out / "bag", "--controller", PLUGIN).stdout)
    assert report["identical"] and report["topics"]["u_s_dq_cmd"]["samples"] == 64
    # --controller names a plug-in: a run of a built-in law has none to replace
    proc = run_cli("regress", out / "bag", "--controller", PLUGIN, "--set",
                   "controller.type=pi", check=False)
    assert proc.returncode == 2 and "controller.type" in _one_line(proc)


@pytest.mark.parametrize("change, words", [
    (["--set", "T_s=1e-4"], ["T_s", "62.5 µs", "100 µs"]),
    (["--scenario", IM], ["machine.type", "im"]),
    (["--scenario", REPO / "config" / "scenarios" / "fig4_3a_conv_L_nominal.yaml"],
     ["controller.type", "deadbeat"]),
])
def test_regress_with_a_scenario_of_another_run_is_refused(recorded, change, words):
    proc = run_cli("regress", recorded / "bag", *change, check=False)
    assert proc.returncode == 2
    line = _one_line(proc)
    assert "does not match the recorded run" in line, line
    for w in words:
        assert w in line, line


def test_regress_without_the_runs_scenario_checks_the_bag_itself(recorded, tmp_path):
    import shutil

    shutil.copytree(recorded / "bag", tmp_path / "bag")  # no scenario.yaml beside it
    proc = run_cli("regress", tmp_path / "bag", "--scenario",
                   IM, check=False)
    assert proc.returncode == 2 and "machine.type" in _one_line(proc)


def test_regress_takes_the_scenario_by_name_as_run_does(recorded, tmp_path):
    """A bag without its run directory, regressed with ``--scenario NAME`` (config/scenarios):
    the recorded commands come back bit for bit; a name that is no scenario exits 2."""
    import shutil

    shutil.copytree(recorded / "bag", tmp_path / "bag")
    report = json.loads(run_cli("regress", tmp_path / "bag", "--scenario",
                                "fig2_8a_pi_nominal").stdout)
    assert report["identical"] and report["topics"]["u_s_dq_cmd"]["max_abs_error"] == 0.0
    proc = run_cli("regress", tmp_path / "bag", "--scenario", "no_such_scenario", check=False)
    assert proc.returncode == 2 and "no_such_scenario" in _one_line(proc)


@pytest.mark.parametrize("scenario_name, topic, overrides", [
    ("demo", "torque_ref", ["--set", "duration=0.2", "--set", "references.torque=0",
                            "--set", "load.speed_rpm=0"]),
    ("speed_step_pi", "speed_ref", ["--set", "duration=0.2", "--single-process"]),
])
def test_regress_reproduces_a_run_with_external_references(tmp_path, scenario_name, topic,
                                                          overrides):
    """References published from another process during a graph run (one clamped, one
    rejected) are replayed from the bag: the commands are bit-identical. 0.2 s (3200 periods):
    the fuzzer, paced by the drive's /clock, publishes its 5 values within the first 257 periods
    even when it is starved (at 0.06 s the run once ended before its last value)."""
    values = [2.0, "nan", -1e308, 1.5, -0.5]
    out, _, (floats, _) = _fuzz_run(tmp_path, scenario_name, topic, values, overrides)
    assert min(floats["matched"]) == 1
    proc = run_cli("regress", out / "bag", check=False)
    assert proc.returncode == 0, proc.stdout[-3000:]
    report = json.loads(proc.stdout)
    assert report["identical"] and report["max_abs_error"] == 0.0
    assert report["topics"]["u_s_dq_cmd"]["samples"] == 3200


def test_a_closed_stdout_ends_a_command_silently(recorded):
    """`drive-ros info BAG | head`: the reader is gone before the output is written."""
    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([*CLI, "info", str(recorded / "bag")], stdout=w,
                              stderr=subprocess.PIPE, text=True, timeout=120, cwd=REPO)
    finally:
        os.close(w)
    assert proc.stderr == "" and proc.returncode == 141  # 128 + SIGPIPE, as coreutils


@pytest.mark.parametrize("dangling", [False, True])
def test_plot_refuses_an_output_that_is_a_symbolic_link(recorded, tmp_path, dangling):
    target, link = tmp_path / "target.png", tmp_path / "link.png"
    if not dangling:
        target.write_text("precious")
    link.symlink_to(target)
    proc = run_cli("plot", recorded, "--out", link, check=False)
    assert proc.returncode == 2 and "symbolic link" in _one_line(proc)
    assert (target.read_text() == "precious") if not dangling else not target.exists()
    assert link.is_symlink()


def test_plot_writes_a_new_file_whole(recorded, tmp_path):
    out = tmp_path / "p.png"
    run_cli("plot", recorded, "--out", out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.png"]  # no temporary file left


def test_play_refuses_a_bag_topic_that_is_no_ros_name(tmp_path):
    """A crafted bag with a 70 000-character topic name: one line, the name cut, exit 2."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    from drive_ros.bag.schemas import qos_profile_yaml
    from drive_ros.bag.writer import BagWriter

    bag, name = tmp_path / "bag", "/" + "x" * 70_000 + "//"
    with BagWriter(bag) as w:
        w.add_topic(name, "std_msgs/msg/Float64", qos_profile_yaml())
        w.write(name, serialize_message(Float64(data=1.0)), 0, 0)
    lease = DomainLease()
    try:
        proc = run_cli("play", bag, "--rate", "0", env=dict(os.environ, ROS_DOMAIN_ID=str(
            lease.domain)), check=False, timeout=120)
    finally:
        lease.release()
    assert proc.returncode == 2
    line = _one_line(proc)
    assert "not a valid ROS topic name" in line and len(line) < 400, line[:500]
