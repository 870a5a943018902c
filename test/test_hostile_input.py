"""Hostile input: scenario files, overrides, CLI options and environment variables that try to
hang, exhaust, escape or crash drive-ros (README, "Reliability: hostile input").

Each attack is fed as a user would (a file, ``--set``, an option, a variable, a ROS parameter) and
must end in exit code 2 with one line naming the culprit, with nothing written. The CLI runs under
RLIMIT_AS = 200 MB and a 20 s timeout: an unbounded read, expansion or parse fails the test by
MemoryError or timeout instead of eating the machine. The time and memory actually used are
measured in the README, not asserted here.
"""
from __future__ import annotations

import math
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_ros import launcher, paths
from drive_ros.cli import OUTPUT_MARKER
from drive_ros.core import im, mechanics, pmsm, pmsm_saturated, scenario, synrm
from drive_ros.core.bench import PlantStage
from drive_ros.core.profiles import Profile
from drive_ros.core.scenario import MAX_BYTES, MAX_DEPTH, MAX_NODES, QUOTE, ScenarioError
from drive_ros.core.stepper import Bench

from conftest import CLI, REPO, SCENARIOS, run_cli

LIMIT_AS = 200 * 1024 * 1024


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT_AS, LIMIT_AS))


def _cli(*args, env=None, cwd=REPO, limited=True):
    """``drive-ros ARGS`` with a 20 s timeout, under RLIMIT_AS 200 MB if ``limited`` (input that
    is refused before numpy and scipy are loaded; their import alone maps more than that)."""
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True,
                          timeout=20 if limited else 120, env={**os.environ, **(env or {})},
                          cwd=cwd, preexec_fn=_limited if limited else None)


def _one_line_error(proc, *words):
    """Exit 2, stderr one line ``drive-ros: error: ...`` naming ``words``, no long quote."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("drive-ros: error: "), proc.stderr[-2000:]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert len(lines[0]) < 500, lines[0]
    return lines[0]


def _laughs(levels=9, width=9) -> str:
    lines = ["references:", f"  a0: &a0 [{', '.join(['[0, 1]'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"  a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    lines.append(f"  torque: *a{levels - 1}")
    return "\n".join(lines) + "\n"


def _laughs_flow(levels=9, width=9) -> str:
    """The same bomb in one flow sequence (for ``--set``)."""
    items = [f"&a0 [{', '.join(['[0, 1]'] * width)}]"]
    items += [f"&a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels)]
    return "[" + ", ".join(items) + "]"


HOSTILE_FILES = {  # name -> (write the file into a directory, words the error must contain)
    "billion_laughs": (lambda d: _text(d, _laughs()), [f"more than {MAX_NODES} YAML nodes"]),
    "merge_key_laughs": (lambda d: _text(d, "".join(
        ["m0: &m0 {a: 1}\n"] + [f"m{i}: &m{i} {{<<: [{', '.join([f'*m{i - 1}'] * 9)}]}}\n"
                                   for i in range(1, 9)])), ["YAML nodes"]),
    "recursive_alias": (lambda d: _text(d, "references:\n  torque: &a [[0, 1], *a]\n"),
                        ["references.torque[1]", "recursive"]),
    "100_MB": (lambda d: _sparse(d, 100 * 1024 * 1024), [f"larger than {MAX_BYTES} bytes"]),
    "deep_flow_nesting": (lambda d: _text(d, "name: " + "[" * 10000 + "]" * 10000 + "\n"),
                          ["nest"]),
    "deep_mapping_nesting": (lambda d: _text(d, "name: " + "{a: " * 10000 + "\n"),
                             [f"nested deeper than {MAX_DEPTH} levels"]),
    "deep_block_nesting": (lambda d: _text(d, "".join("  " * i + "-\n" for i in range(100))),
                           [f"nested deeper than {MAX_DEPTH} levels"]),
    "invalid_utf8": (lambda d: _bytes(d, b"name: caf\xe9\n"), ["not UTF-8", "0xe9"]),
    "nul_byte": (lambda d: _bytes(d, b"name: a\x00b\n"), ["not valid YAML"]),
    "fifo": (lambda d: _fifo(d), ["is a FIFO"]),
    "dev_zero": (lambda d: Path("/dev/zero"), ["is a character device"]),
    "directory": (lambda d: d, ["is a directory"]),
    "duplicate_duration": (lambda d: _text(d, "duration: 0.01\nseed: 1\nduration: 0.5\n"),
                           ["duration: duplicate key on line 3 (first on line 1)"]),
    "duplicate_i_trip": (lambda d: _text(d, "protection:\n  i_trip: 20\n  i_trip: 2000\n"),
                         ["protection.i_trip: duplicate key"]),
    "5000_digit_integer": (lambda d: _text(d, "seed: " + "7" * 5000 + "\n"),
                           ["not valid YAML", "(line 1, column 7)"]),
    "huge_integer_as_float": (lambda d: _text(d, "duration: " + "9" * 400 + "\n"),
                              ["duration: out of range"]),
    "invalid_date": (lambda d: _text(d, "name: x\ndescription: 2001-02-30\n"),
                     ["not valid YAML", "day is out of range", "line 2"]),
    "python_tag": (lambda d: _text(d, "name: !!python/object/apply:os.system [id]\n"),
                   ["not valid YAML"]),
    "name_with_dotdot": (lambda d: _text(d, "name: ../../../escaped\n"),
                         ["name: must be a plain name"]),
    "name_with_slash": (lambda d: _text(d, "name: a/b\n"), ["name: must be a plain name"]),
    "long_key": (lambda d: _text(d, "x" * 1000 + ": 1\n"), ["unknown key"]),
    "longer_key": (lambda d: _text(d, "x" * 100_000 + ": 1\n"), ["not valid YAML"]),
    "long_value": (lambda d: _text(d, "inverter:\n  limit: " + "y" * 100_000 + "\n"),
                   ["inverter.limit: must be one of"]),
}


def _text(d: Path, text: str) -> Path:
    (d / "s.yaml").write_text(text)
    return d / "s.yaml"


def _bytes(d: Path, data: bytes) -> Path:
    (d / "s.yaml").write_bytes(data)
    return d / "s.yaml"


def _sparse(d: Path, size: int) -> Path:
    p = d / "s.yaml"
    with open(p, "wb") as f:
        f.write(b"name: big\n")
        f.truncate(size)
    return p


def _fifo(d: Path) -> Path:
    os.mkfifo(d / "s.yaml")
    return d / "s.yaml"


@pytest.mark.parametrize("attack", sorted(HOSTILE_FILES))
def test_hostile_scenario_file_is_refused_in_one_line_within_200_MB(attack, tmp_path):
    make, words = HOSTILE_FILES[attack]
    (tmp_path / "in").mkdir()
    path = make(tmp_path / "in")
    out = tmp_path / "out"
    line = _one_line_error(_cli("run", path, "--in-process", "--out", out), *words)
    assert line.count("y" * (QUOTE + 10)) == 0 and line.count("x" * (QUOTE + 10)) == 0
    assert not out.exists()


def test_escaping_name_never_becomes_a_path(tmp_path):
    """Without --out the output is out/<name>: a name with .. is refused before anything is made,
    and no directory appears outside the working directory."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "s.yaml").write_text("name: ../outside\nduration: 0.001\n")
    _one_line_error(_cli("run", "s.yaml", "--in-process", "--force", cwd=work), "name")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]
    assert sorted(p.name for p in work.iterdir()) == ["s.yaml"]


# -- overrides: --set and the nodes' ROS parameter ---------------------------------------------

@pytest.mark.parametrize("assignment, words", [
    ("references.torque=" + _laughs_flow(), [f"more than {MAX_NODES} YAML nodes"]),
    ("references.torque=&a [[0, 1], *a]", ["recursive"]),
    ("name=" + "[" * 5000 + "]" * 5000, ["nest"]),
    ("protection={i_trip: 1, u_trip: 2, i_trip: 3}", ["protection.i_trip: duplicate key"]),
    ("duration=" + "1" * 400, ["duration: out of range"]),
    ("inverter.limit=" + "z" * 50_000, ["inverter.limit: must be one of"]),
    ("z" * 50_000 + "=1", ["unknown key"]),
    ("nothing", ["--set", "key.path=value"]),
])
def test_hostile_override_is_refused_in_one_line(assignment, words, tmp_path):
    out = tmp_path / "out"
    line = _one_line_error(_cli("run", "demo", "--in-process", "--out", out, "--set", assignment),
                           *words)
    assert "z" * (QUOTE + 10) not in line
    assert not out.exists()


def test_overrides_share_one_budget():
    """Many small overrides cannot add up to more than one file may hold."""
    each = "references.torque=[" + ", ".join(["[0, 1]"] * 300) + "]"
    with pytest.raises(ScenarioError, match=f"more than {MAX_NODES} YAML nodes"):
        scenario.load(SCENARIOS / "demo.yaml", [each] * 20)
    big = "description=" + "d" * (MAX_BYTES // 4)
    with pytest.raises(ScenarioError, match=f"more than {MAX_BYTES} bytes"):
        scenario.load(SCENARIOS / "demo.yaml", [big] * 5)


def test_node_refuses_hostile_ros_parameter_overrides(tmp_path):
    """The plant node reads ``overrides`` as a ROS parameter (drive_ros.nodes.base): a duplicate
    key there ends the node with exit code 2 and one line, before it joins any graph."""
    proc = subprocess.run(
        [sys.executable, "-m", "drive_ros.nodes.plant", "--ros-args", "-p",
         f"scenario_file:={SCENARIOS / 'demo.yaml'}", "-p",
         'overrides:=["protection={i_trip: 1, i_trip: 2}"]'],
        capture_output=True, text=True, timeout=120,
        env={**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, cwd=REPO)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "protection.i_trip: duplicate key" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("override", ["ready_timeout:=20", "seed:=abc", "command_timeout:=true"])
def test_node_refuses_a_ros_parameter_of_the_wrong_type_in_one_line(override):
    """A ROS parameter of the wrong type (an integer for a double, a string for an integer)
    ends the node with exit code 2 and one line naming the parameter, no traceback."""
    proc = subprocess.run(
        [sys.executable, "-m", "drive_ros.nodes.plant", "--ros-args", "-p",
         f"scenario_file:={SCENARIOS / 'demo.yaml'}", "-p", override],
        capture_output=True, text=True, timeout=120,
        env={**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, cwd=REPO)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"parameter {override.split(':=')[0]}:" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_error_messages_quote_at_most_about_100_characters_of_a_value():
    long = "q" * 10_000
    for override in (f"T_s={long}", f"machine.type={long}", f"references.torque={long}",
                     f"references.torque=[[0, {long}]]", f"seed_values={{{long}: 1}}",
                     f"machine.harmonics=[{{order: 1, {long}: 2}}]", f"sensor.gain=[{long}]"):
        with pytest.raises(ScenarioError) as err:
            scenario.load(SCENARIOS / "demo.yaml", [override])
        assert len(str(err.value)) < 400 and "q" * (QUOTE + 1) not in str(err.value), override


def test_duplicate_keys_after_a_merge_key_are_allowed():
    """``<<`` merges may be overridden by an explicit key (YAML's merge rule): not a duplicate."""
    text = "base: &b {u_max: 100.0}\n"
    raw = scenario.parse_yaml(text + "inverter: {<<: *b, u_max: 200.0}\n")
    assert raw["inverter"] == {"u_max": 200.0}


@pytest.mark.parametrize("loader", ["_PyLoader", "_Loader"])
def test_both_parsers_bound_nesting_nodes_and_keys(loader, monkeypatch):
    """The pure-Python parser (no libyaml) keeps the same bounds as the libyaml one."""
    monkeypatch.setattr(scenario, "_Loader", getattr(scenario, loader))
    for text, match in (("a: " + "[" * 5000 + "]" * 5000, "nest"),
                        (_laughs(), "YAML nodes"),
                        ("a: 1\nb: 2\na: 3\n", "a: duplicate key on line 3"),
                        ("x: &a [*a]\n", "recursive")):
        with pytest.raises(ScenarioError, match=match):
            scenario.parse_yaml(text)
    assert scenario.parse_yaml("T_s: 125e-6\nn: [1, {a: b}]\n") == {"T_s": 125e-6,
                                                                     "n": [1, {"a": "b"}]}


# -- options and environment -----------------------------------------------------------------

BAD_OPTIONS = [
    (["run", "demo", "--wait-for-publishers", "-1"], "--wait-for-publishers must be >= 0"),
    (["run", "demo", "--wait-for-publishers", "1e9"], "--wait-for-publishers"),
    (["run", "demo", "--domain-id", "233"], "--domain-id must be >= 0 and <= 232"),
    (["run", "demo", "--seed", "-1"], "--seed must be >= 0"),
    (["run", "demo", "--in-process", "--domain-id", "5"], "--domain-id"),
    (["run", "demo", "--in-process", "--wait-for-publishers", "1"], "--wait-for-publishers"),
    (["run", "demo", "--set", "noequals"], "--set"),
    (["play", "{bag}", "--rate", "nan"], "--rate must be >= 0.0"),
    (["play", "{bag}", "--rate", "-1"], "--rate must be >= 0.0"),
    (["play", "{bag}", "--rate", "inf"], "--rate"),
    (["play", "{bag}", "--wait-for-subscribers", "-1"], "--wait-for-subscribers must be >= 0"),
    (["play", "{bag}", "--topics", "not a topic"], "--topics"),
    (["play", "{file}"], "bag"),
    (["play", "{bag}", "--remap", "/a"], "--remap: expected FROM:=TO"),
    (["play", "{bag}", "--remap", "/a:=not a topic"], "--remap"),
    (["run", "demo", "--references-from", "{file}"], "--references-from"),
    (["run", "demo", "--references-from", "{bag}"], "--references-from"),
    (["info", "{file}"], "bag"),
    (["plot", "{bag}", "--out", "{dir}"], "--out"),
    (["sweep", "demo", "--grid", "controller.scale.L_q"], "--grid"),
    (["sweep", "demo", "--grid", "controller.scale.L_q=,"], "--grid"),
    (["sweep", "demo", "--grid", "controller.scale.L_q=1,2", "--jobs", "0"], "--jobs must be"),
    (["sweep", "demo", "--grid", "controller.scale.L_q=" + ",".join(["1"] * 40),
      "--grid", "controller.scale.L_d=" + ",".join(["1"] * 40)], "more than 1000 variants"),
    (["sweep", "demo", "--grid", "controller.scale.L_q=" + "[" * 3000], "nest"),
    (["report", "--only", ", ,"], "--only"),
    (["report", "--jobs", "1000"], "--jobs must be >= 1 and <= 64"),
    (["analyze", "pi", "--q", "2"], "--q must be"),
    (["analyze", "deadbeat", "--T-LP", "abc"], "--T-LP"),
    (["analyze", "deadbeat", "--T-LP", "-1"], "--T-LP must be >= 0.0"),
    (["analyze", "pi", "--L-ratio", "0"], "--L-ratio must be > 0.0"),
    (["analyze", "pi", "--R-ratio", "nan"], "--R-ratio"),
    (["analyze", "pi", "--T-s", "0"], "--T-s must be >= 1e-06"),
    (["analyze", "pi", "--L", "-1"], "--L must be"),
    (["analyze", "pi", "--R", "inf"], "--R"),
    (["analyze", "pi", "--samples", "0"], "--samples must be >= 1"),
    (["analyze", "pi", "--max-ratio", "0.1"], "--max-ratio must be > 0.2"),
    (["analyze", "pi", "--pole-map", "{dir}"], "--pole-map"),
    (["efficiency", "--out", "{file}"], "--out"),
    (["run", "demo", "--out", "{file}"], "--out"),
    (["run", "demo", "--out", "{file}/sub"], "--out"),
    (["report", "--out", "{file}"], "--out"),
    (["run", "demo", "--jobs", "2"], "unrecognized arguments"),
    (["nosuchcommand"], "invalid choice"),
]


@pytest.fixture(scope="module")
def places(tmp_path_factory):
    d = tmp_path_factory.mktemp("places")
    bag = d / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (d / "file").write_text("x")
    (d / "dir").mkdir()
    return {"bag": bag, "file": d / "file", "dir": d / "dir"}


@pytest.mark.parametrize("args, words", BAD_OPTIONS, ids=lambda v: " ".join(v)[:60]
                         if isinstance(v, list) else None)
def test_bad_option_exits_2_in_one_line_naming_it_and_writes_nothing(args, words, places,
                                                                     tmp_path):
    args = [a.format(**places) for a in args]
    before = sorted(p.name for p in places["dir"].iterdir())
    proc = _cli(*args, *(["--out", tmp_path / "out"] if "--out" not in args
                         and args[0] in ("run", "sweep", "report") else []), limited=False)
    _one_line_error(proc, words)
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in places["dir"].iterdir()) == before
    assert places["file"].read_text() == "x"


@pytest.mark.parametrize("var, value", [
    ("DRIVE_ROS_COMMAND_TIMEOUT", "abc"), ("DRIVE_ROS_COMMAND_TIMEOUT", "-1"),
    ("DRIVE_ROS_COMMAND_TIMEOUT", "nan"), ("DRIVE_ROS_COMMAND_TIMEOUT", "inf"),
    ("DRIVE_ROS_END_TIMEOUT", "0"), ("DRIVE_ROS_END_TIMEOUT", "1e9"),
    ("ROS_DOMAIN_ID", "abc"), ("ROS_DOMAIN_ID", "999"),
])
def test_bad_environment_exits_2_before_anything_is_written(var, value, tmp_path):
    out = tmp_path / "out"
    _one_line_error(_cli("run", "demo", "--out", out, env={var: value}, limited=False), var)
    assert not out.exists()


def test_timeouts_take_only_sane_numbers():
    assert launcher.timeouts({"DRIVE_ROS_COMMAND_TIMEOUT": "2.5"})["command_timeout"] == 2.5
    assert launcher.timeouts({}) == launcher.DEFAULT_TIMEOUTS
    low, high = launcher.PROTECTION_RANGE
    assert launcher.timeouts({"DRIVE_ROS_END_TIMEOUT": str(high)})["end_timeout"] == high
    for text in ("x", "0", "-3", "nan", "inf", str(low / 2), str(high * 2), "3600", " "):
        with pytest.raises(ValueError, match="DRIVE_ROS_END_TIMEOUT"):
            launcher.timeouts({"DRIVE_ROS_END_TIMEOUT": text})


def test_scenario_lookup_by_name_never_leaves_config():
    assert paths.scenario("demo") == paths.config_dir() / "scenarios" / "demo.yaml"
    for arg in ("../../etc/passwd", "a/b", "x" * 5000, "..", "demo.yaml"):
        assert paths.scenario(arg) == Path(arg)


# -- --force and the output directory --------------------------------------------------------

def test_force_never_replaces_a_directory_drive_ros_did_not_make(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    _one_line_error(_cli("run", "demo", "--in-process", "--force", "--out", mine,
                         limited=False), OUTPUT_MARKER, "not made by drive-ros")
    assert [p.name for p in mine.iterdir()] == ["thesis.tex"]
    link = tmp_path / "link"
    link.symlink_to(mine)
    _one_line_error(_cli("run", "demo", "--in-process", "--force", "--out", link, limited=False),
                    "symbolic")
    assert [p.name for p in mine.iterdir()] == ["thesis.tex"]


def test_force_replaces_its_own_output_but_not_the_current_directory(tmp_path):
    out = tmp_path / "run"
    args = ("run", "demo", "--in-process", "--set", "duration=0.0005", "--out", out)
    run_cli(*args)
    assert (out / OUTPUT_MARKER).is_file() and (out / "bag" / "metadata.yaml").is_file()
    (out / "stale.txt").write_text("old")
    _one_line_error(_cli(*args, limited=False), "--force")
    run_cli(*args, "--force")
    assert not (out / "stale.txt").exists() and (out / "summary.json").is_file()
    _one_line_error(_cli("run", "demo", "--in-process", "--force", "--out", ".", cwd=out,
                         limited=False), "contains the current directory")
    assert (out / "summary.json").is_file()


# -- bounded work ---------------------------------------------------------------------------

def _load(name, overrides):
    return scenario.load(SCENARIOS / f"{name}.yaml", overrides)


# per plant: a scenario, overrides its step rule cannot integrate in bounded work, and the field
UNBOUNDED = [
    ("demo", ["machine.params.L_d=1e-7"], "machine.params.L_d", "electrical time constant"),
    ("demo", ["machine.params.R_s=1e6"], "machine.params.L_d", "electrical time constant"),
    ("demo", ["machine.harmonics=[{order: 1000, psi_q: 0.001}]", "load.interp=linear",
              "load.speed_rpm=[[0, 0], [0.01, 1e5]]"], "machine.harmonics", "harmonic order 1000"),
    ("speed_step_pi", ["load.J=1e-7", "load.load_torque=-1e6"], "load.J", "speed change"),
    ("fig4_16a_im_conv_torque_step_0rpm", ["machine.im.params.R_r=1e6"], "machine.im.params",
     "leakage time constant"),
    ("fig4_15a_synrm_iq_step_0rpm_id0", ["machine.synrm.params.a_q0=1e5"],
     "machine.synrm.params", "inverse inductance"),
    ("figE_2_fcs_runup_24A_q1_0", ["machine.saturation_q.psi_knee=0.001",
                                   "machine.saturation_q.order=20", "machine.params.R_s=20",
                                   "machine.initial.i_q=5.3"],  # starts at rated current
     "machine.saturation_q", "at rated current"),
    ("figE_2_fcs_runup_24A_q1_0", ["T_s=0.001", "inverter.u_dc=1e5", "duration=0.1"],
     "inverter.u_dc", "a voltage of"),
]


@pytest.mark.parametrize("name, overrides, field, words", UNBOUNDED)
def test_parameters_needing_unbounded_work_are_refused_with_the_reason(name, overrides, field,
                                                                      words):
    with pytest.raises(ScenarioError) as err:
        _load(name, overrides)
    assert err.value.field == field and words in str(err.value)
    assert f"(at most {mechanics.MAX_SUBSTEPS})" in str(err.value)


@pytest.mark.parametrize("name, overrides, field, words", UNBOUNDED)
def test_the_refused_plant_would_really_need_that_work(name, overrides, field, words,
                                                       monkeypatch):
    """Without the check (validation skipped), the plant's own step rule asks for more than
    MAX_SUBSTEPS within the first periods (under the full voltage, from the state the bound
    assumes) and stops (ArithmeticError) instead of running for hours: the rejection is not
    spurious, and the guard bounds what validation cannot see."""
    monkeypatch.setattr(scenario, "_check_work", lambda sc: None)
    monkeypatch.setattr(scenario, "_first_period", lambda sc: None)
    sc = _load(name, overrides)
    asked = []
    real = mechanics.rk4_substeps

    def spy(x):
        asked.append(x)
        return real(x)

    for module in (pmsm, im, synrm, pmsm_saturated):
        monkeypatch.setattr(module, "rk4_substeps", spy)
    inv = sc.inverter
    u = inv.u_max if inv.limit == "circle" else inv.u_dc / math.sqrt(3.0)
    plant = PlantStage(sc).plant
    with pytest.raises(ArithmeticError, match="RK4 sub-steps"):
        for _ in range(round(0.05 / sc.T_s)):
            plant.step((0.0, u))  # the full voltage, along q at standstill
    assert max(asked) > mechanics.MAX_SUBSTEPS


@pytest.mark.parametrize("plant", ["pmsm", "im", "synrm", "fcs"])
def test_a_state_beyond_bounded_work_stops_the_plant_instead_of_hanging(plant):
    """A speed of 1e9 rad/s on a free inertia (reachable only by a runaway): the first period
    would need ~1e10 RK4 sub-steps; the plant raises at once."""
    from drive_ros.core.im import TABLE_B2, IMPlant
    from drive_ros.core.params import TABLE_B1
    from drive_ros.core.synrm import SynRMParams, SynRMPlant

    load = mechanics.InertiaLoad(1e-2, Profile.from_points([[0.0, 0.0]]))
    make = {"pmsm": lambda: pmsm.PMSMPlant(TABLE_B1, 62.5e-6, load, omega_m0=1e9),
            "im": lambda: IMPlant(TABLE_B2, 62.5e-6, load, omega_m0=1e9),
            "synrm": lambda: SynRMPlant(SynRMParams(), 62.5e-6, load, omega_m0=1e9),
            "fcs": lambda: pmsm_saturated.SaturatedPMSMPlant(TABLE_B1, 62.5e-6, load,
                                                              omega_m0=1e9)}
    with pytest.raises(ArithmeticError, match=r"needs .* RK4 sub-steps in one period"):
        make[plant]().step((0.0, 0.0))


def test_seed_scenarios_stay_far_inside_the_bound(monkeypatch):
    """Every scenario in config/scenarios needs less than 1/100 of MAX_SUBSTEPS by the static
    rule, and so does the plant's own rule in the first period (integrated at validation)."""
    needs, asked = {}, []
    for module in (pmsm, im, synrm, pmsm_saturated):
        real = module.period_substeps
        monkeypatch.setattr(module, "period_substeps",
                            lambda *a, _r=real: needs.setdefault("last", _r(*a)))
        monkeypatch.setattr(module, "rk4_substeps",
                            lambda x: asked.append(x) or mechanics.rk4_substeps(x))
    for p in sorted(SCENARIOS.glob("*.yaml")):
        needs.clear()
        asked.clear()
        scenario.load(p)  # a period of constant speed on an exact path needs no RK4
        assert max(needs.get("last", {"exact": 0}).values()) < mechanics.MAX_SUBSTEPS / 100, \
            p.stem
        assert max(asked, default=0) < mechanics.MAX_SUBSTEPS / 100, p.stem


# extreme values and combinations: each is refused naming its field, or the bench runs

def _leaves(schema=scenario.SCHEMA, prefix=""):
    for key, spec in schema.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(spec, dict):
            yield from _leaves(spec, path)
        elif spec.kind in ("float", "int") and path not in ("duration", "seed"):
            yield path, spec


LEAVES = dict(_leaves())
BASES = ["demo", "speed_step_pi", "fig4_16a_im_conv_torque_step_0rpm",
         "fig4_15b_synrm_iq_step_1000rpm_id2", "figE_2_fcs_runup_24A_q1_0",
         "fig5_9e_mpc_seed_lp_n5", "fig6_5a_im_dynamic_torque_step_1_0Nm",
         "fig4_13b_pmsm_rated_torque_2000rpm"]


@st.composite
def extreme(draw):
    path = draw(st.sampled_from(sorted(LEAVES)))
    f = LEAVES[path]
    lo = f.lo if f.lo is not None else -1e6
    hi = f.hi if f.hi is not None else 1e6
    if f.kind == "int":
        return path, draw(st.sampled_from([int(lo) + (1 if f.lo_open else 0), int(hi)]))
    ends = [lo * (1 + 1e-12) + (1e-300 if f.lo_open else 0.0) if lo else
            (5e-324 if f.lo_open else 0.0), hi]
    return path, draw(st.one_of(st.sampled_from(ends), st.floats(lo, hi)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(BASES), st.lists(extreme(), min_size=1, max_size=3))
def test_extreme_values_are_refused_by_field_or_run(base, assignments):
    overrides = [f"{p}={v!r}" for p, v in assignments] + ["duration=0.002"]
    try:
        sc = _load(base, overrides)
    except ScenarioError as exc:
        assert exc.field, (overrides, str(exc))
        return
    bench = Bench(sc)  # built at validation too: it cannot fail here
    for _ in range(8):
        for _topic, _t, values in bench.step():
            assert all(math.isfinite(v) for v in values), (overrides, _topic, values)
