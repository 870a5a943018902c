"""A controller node of your own in the loop (README, "A controller node of your own").

`examples/external_controller.py` (plain rclpy, nothing from drive_ros) runs in a process of its
own, started with the command line the bench prints, against the multi-process graph (and the
single-process one, and `ros2 launch`). Its bag must equal the built-in PI's byte for byte on every
topic both have; a node that is too slow, stamps wrongly, or is not registered must be named,
reported or ignored."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import threading
import time
from collections import defaultdict
from pathlib import Path

import pytest
import yaml

from drive_ros.bag.reader import read_raw, read_signals
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.topics import topic_table
from drive_ros.launcher import DomainLease

from conftest import CLI, REPO, run_cli
from ros2cli import launched_bag

EXAMPLE = REPO / "examples" / "external_controller.py"
T = 62_500  # ns, T_s of the demo
HINT = re.compile(r"((?:[A-Z_]+=\S+ )+)python (\S+) (--ros-args .*)$")


def _messages(bag) -> dict[str, list]:
    """topic -> [(log time, publish time, CDR bytes)] in file order."""
    out = defaultdict(list)
    for topic, _, log, pub, _, data in read_raw(bag):
        out[topic].append((log, pub, bytes(data)))
    return out


def _assert_common_topics_equal(bag, reference, expect_topics):
    """Every topic of ``bag`` is one of ``expect_topics`` (all present) and byte-identical,
    message by message, to the same topic of ``reference``."""
    got, ref = _messages(bag), _messages(reference)
    assert sorted(got) == sorted(f"/{n}" for n in expect_topics)
    for topic, msgs in got.items():
        assert len(msgs) == len(ref[topic]), topic
        assert msgs == ref[topic], topic


def _lines(stream, into: list) -> threading.Thread:
    th = threading.Thread(target=lambda: into.extend(stream), daemon=True)
    th.start()
    return th


class Bench:
    """A bench started in the background (``drive-ros run`` or a shell command); waits for the
    external-controller command line it prints."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.lines: list[str] = []
        self.out: list[str] = []
        self.readers = [_lines(proc.stderr if proc.stderr else proc.stdout, self.lines)]
        if proc.stderr:
            self.readers.append(_lines(proc.stdout, self.out))

    @classmethod
    def run(cls, *args, env=None):
        return cls(subprocess.Popen([*CLI, "run", *map(str, args)], cwd=REPO, env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))

    def hint(self, timeout: float = 180) -> tuple[dict, str, list[str]]:
        """The printed command: (environment, script, ROS arguments)."""
        deadline = time.monotonic() + timeout
        while True:
            for line in list(self.lines):
                m = HINT.search(line.rstrip())
                if m:
                    env = dict(kv.split("=", 1) for kv in m.group(1).split())
                    return env, m.group(2), m.group(3).split()
            assert self.proc.poll() is None and time.monotonic() < deadline, self.text[-3000:]
            time.sleep(0.05)

    def start_node(self, variant: str = "", timeout: float = 180,
                   installed: Path | None = None) -> subprocess.Popen:
        """The example (or a variant of it, VARIANT) as the printed line says: at the path it
        prints, the checkout's example, or that of the colcon install prefix ``installed``."""
        env, script, args = self.hint(timeout)
        where = EXAMPLE if installed is None else \
            installed / "drive_ros" / "share" / "drive_ros" / "examples" / EXAMPLE.name
        assert Path(script) == where and where.read_bytes() == EXAMPLE.read_bytes(), script
        cmd = ([sys.executable, script] if not variant else
               [sys.executable, "-c", VARIANT, script, variant])
        return subprocess.Popen([*cmd, *args], env=dict(os.environ, **env), cwd=REPO,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def wait(self, timeout: float = 600) -> int:
        code = self.proc.wait(timeout=timeout)
        for th in self.readers:
            th.join(timeout=30)
        return code

    @property
    def text(self) -> str:
        return "".join(self.lines)


# Variants of the example for the failure cases: the example's class, changed in one place.
VARIANT = textwrap.dedent("""
    import importlib.util, sys, time, rclpy
    from geometry_msgs.msg import Vector3Stamped
    spec = importlib.util.spec_from_file_location("external_controller", sys.argv[1])
    ex = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ex)
    variant = sys.argv[2]

    def vec(t_ns, x, frame="alpha_beta"):
        m = Vector3Stamped()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 10**9)
        m.header.frame_id = frame
        m.vector.x = m.vector.y = x
        return m

    class Variant(ex.ExternalPI):
        def __init__(self):
            super().__init__()
            if variant == "stamps_t_k":
                self.T_ns = 0  # every command stamped with its measurement's t_k
            if variant == "own_topic":
                self.own = self.create_publisher(Vector3Stamped, "pi_integrator", ex.DATA)

        def step(self, t, **inputs):
            k = t // 62_500
            if variant == "slow" and k == 20:
                time.sleep(3600)  # a controller that stops answering in period 20
            if variant == "sleepy" and 100 <= k < 105:
                time.sleep(0.025)  # 25 ms in each of five periods
            if variant == "wrong_sometimes" and k % 100 == 50:
                self.cmd.publish(vec(t, 1000.0))  # stamped t_k instead of t_k+1, 1000 V
            super().step(t, **inputs)
            if variant == "own_topic":
                m = vec(t + self.T_ns, 0.0, "dq")
                m.vector.x, m.vector.y = self.x
                self.own.publish(m)

    rclpy.init()
    node = Variant()
    while rclpy.ok() and not node.done:
        rclpy.spin_once(node, timeout_sec=0.1)
    rclpy.shutdown()
""")


def _external_topics(*overrides, scenario="demo") -> list[str]:
    """The topics with messages in a bag of a run without fault (nor external references)."""
    sc = scenario_mod.load(REPO / "config" / "scenarios" / f"{scenario}.yaml",
                           ["controller.external=true", *overrides])
    return [t.name for t in topic_table(sc)
            if t.publisher != "external" and not t.relay_of and t.name != "fault"]


def test_the_example_node_gives_the_bag_of_the_built_in_pi_bit_for_bit(tmp_path):
    """drive-ros run demo --external controller; the example started as printed. The bag of the
    run (plant, sensor, references, the example's u_s_ab_cmd) equals the built-in PI's on every
    topic both have, byte for byte: 800 periods with a 2000 rpm ramp, the voltage limit and a
    torque step."""
    bench = Bench.run("demo", "--external", "controller", "--out", tmp_path / "ext")
    node = bench.start_node()
    assert bench.wait() == 0, bench.text[-3000:]
    node_out = node.communicate(timeout=120)[0]
    assert node.returncode == 0, node_out  # it left on the recorder's end marker
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "builtin")
    _assert_common_topics_equal(tmp_path / "ext" / "bag", tmp_path / "builtin" / "bag",
                                _external_topics())
    summary = json.loads((tmp_path / "ext" / "summary.json").read_text())
    assert summary["periods"] == 800 and summary["foreign_messages"] == {}
    assert summary["wrong_stamps"] == {} and summary["ended_by"] == "duration"
    assert summary["external_controller_time"]["n"] == 800  # one per command applied
    sig = read_signals(tmp_path / "ext" / "bag")
    assert abs(sig["u_s_ab_applied"]["x"]).max() > 100.0  # the loop was driven, voltage limit


def test_a_slow_external_controller_is_measured_and_named_in_a_warning(tmp_path):
    """The example sleeps 25 ms in periods 100-104: the run completes (exit 0, the built-in PI's
    bytes), summary.json external_controller_time counts at least those five periods as slow
    (beyond the 20 ms bound; more on a loaded machine) with a maximum of at least 25 ms, and the
    plant warns once, naming the node and the first slow command, and once more at the end."""
    bench = Bench.run("demo", "--external", "controller", "--out", tmp_path / "ext")
    node = bench.start_node("sleepy")
    assert bench.wait() == 0, bench.text[-3000:]
    assert node.wait(timeout=120) == 0
    summary = json.loads((tmp_path / "ext" / "summary.json").read_text())
    t = summary["external_controller_time"]
    assert t["n"] == 800 and t["budget_us"] == 20_000.0, t
    assert t["slow_periods"] >= 5 and t["max_us"] >= 25_000.0, t
    first = re.findall(r"slow external controller: the command stamped (\d+) ns came \S+ ms "
                       r"after its period started \(more than 20 ms\) from external controller "
                       r"node /external_pi \(participant [0-9a-f]{24}\)", bench.text)
    assert len(first) == 1 and int(first[0]) <= 105 * T, bench.text[-3000:]
    assert re.search(rf"\[WARN\] \[plant\]: external controller: {int(t['slow_periods'])} of "
                     r"800 periods took more than 20 ms \(median", bench.text), bench.text[-3000:]
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "builtin")
    _assert_common_topics_equal(tmp_path / "ext" / "bag", tmp_path / "builtin" / "bag",
                                _external_topics())


def test_speed_control_and_the_single_process_graph_with_the_example(tmp_path):
    """The cascade: the speed PI's torque (rotor_ref, every 16 periods) becomes the current
    reference in the reference_generator; the example follows it. Same bytes as the built-in
    PI (without decoupling, which the example does not implement)."""
    args = ["--set", "controller.pi.decoupling=false", "--set", "duration=0.02"]
    bench = Bench.run("speed_step_pi", *args, "--set", "controller.external=true",
                      "--single-process", "--out", tmp_path / "ext")
    node = bench.start_node()
    assert bench.wait() == 0, bench.text[-3000:]
    assert node.wait(timeout=120) == 0
    run_cli("run", "speed_step_pi", *args, "--in-process", "--out", tmp_path / "builtin")
    _assert_common_topics_equal(tmp_path / "ext" / "bag", tmp_path / "builtin" / "bag",
                                _external_topics("controller.pi.decoupling=false",
                                                 scenario="speed_step_pi"))
    sig = read_signals(tmp_path / "ext" / "bag")
    assert sig["rotor_state"]["velocity"].max() > 10.0  # the speed step was followed


def _faulted_run(out, variant: str) -> tuple[Bench, dict]:
    """demo with a variant of the example that makes the watchdog trip (command_timeout 2 s):
    exit 1; the bench and its summary."""
    env = dict(os.environ, DRIVE_ROS_COMMAND_TIMEOUT="2")
    bench = Bench.run("demo", "--external", "controller", "--out", out, env=env)
    node = bench.start_node(variant)
    try:
        assert bench.wait() == 1, bench.text[-3000:]
    finally:
        node.kill()
        node.wait()
    return bench, json.loads((out / "summary.json").read_text())


def test_a_too_slow_external_controller_trips_the_watchdog_naming_the_node(tmp_path):
    """The node stops answering in period 20: after command_timeout the plant's watchdog
    trips, naming the node from the ROS graph; the bag holds the 20 commands it sent."""
    bench, summary = _faulted_run(tmp_path / "ext", "slow")
    assert re.search(r"command for t=1312500 ns missing after 2(\.0)? s \(watchdog\) from "
                     r"external controller node /external_pi \(participant [0-9a-f]{24}\)",
                     bench.text), bench.text[-3000:]
    assert summary["fault"]["kind"] == "watchdog" and summary["fault"]["period"] == 21
    assert "/external_pi" in summary["faults"]["plant"]
    cmd = read_signals(tmp_path / "ext" / "bag")["u_s_ab_cmd"]
    assert list(cmd["t"]) == [T * (k + 1) for k in range(20)]


def test_commands_with_wrong_stamps_are_dropped_counted_and_reported(tmp_path):
    """In every 100th period the node first sends 1000 V stamped t_k (not t_k+1), then the
    right command. The plant drops the wrong ones (the applied voltage is the built-in PI's),
    logs the first naming the node, and summary.json counts all 8."""
    bench = Bench.run("demo", "--external", "controller", "--out", tmp_path / "ext")
    node = bench.start_node("wrong_sometimes")
    assert bench.wait() == 0, bench.text[-3000:]
    assert node.wait(timeout=120) == 0
    assert (f"u_s_ab_cmd stamped {50 * T} ns ignored (expected t_k+1 = {51 * T} ns) from "
            f"external controller node /external_pi") in bench.text, bench.text[-3000:]
    summary = json.loads((tmp_path / "ext" / "summary.json").read_text())
    assert summary["wrong_stamps"] == {"u_s_ab_cmd": 8}
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "builtin")
    ext, ref = _messages(tmp_path / "ext" / "bag"), _messages(tmp_path / "builtin" / "bag")
    assert ext["/u_s_ab_applied"] == ref["/u_s_ab_applied"]
    assert len(ext["/u_s_ab_cmd"]) == 808  # recorded as sent


def test_a_node_that_always_stamps_t_k_is_named_by_the_watchdog(tmp_path):
    """Stamped t_k, never t_k+1: nothing is applied, the watchdog names the node and says it
    sent wrong stamps."""
    bench, summary = _faulted_run(tmp_path / "ext", "stamps_t_k")
    assert ("from external controller node /external_pi (participant" in bench.text
            and "which sent 1 command with wrong stamps (the last 0 ns)" in bench.text), \
        bench.text[-3000:]
    assert summary["wrong_stamps"] == {"u_s_ab_cmd": 1}
    assert summary["fault"]["kind"] == "watchdog" and summary["fault"]["period"] == 1


IMPOSTOR = textwrap.dedent("""
    import json, time, rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    rclpy.init()
    node = rclpy.create_node("impostor")
    cmd = node.create_publisher(Vector3Stamped, "u_s_ab_cmd", QoSProfile(depth=100))
    ready = node.create_publisher(DiagnosticArray, "graph_ready", QoSProfile(
        depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    clock = [-1]
    node.create_subscription(Clock, "/clock", lambda m: clock.append(
        m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    t0 = time.monotonic()  # the plant and the recorder have discovered the commands (or 60 s)
    while cmd.get_subscription_count() < 2 and time.monotonic() - t0 < 60:
        rclpy.spin_once(node, timeout_sec=0.01)
    print("matched", flush=True)
    while clock[-1] < 0:  # the run is armed: claim the controller's role, then command
        rclpy.spin_once(node, timeout_sec=0.01)
    ready.publish(DiagnosticArray(status=[DiagnosticStatus(
        name="controller", values=[KeyValue(key="phase", value="armed")])]))
    sent = 0
    for i in range(200):
        rclpy.spin_once(node, timeout_sec=0.002)
        m = Vector3Stamped()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(clock[-1] + 62_500, 10**9)
        m.header.frame_id = "alpha_beta"
        m.vector.x = 300.0
        cmd.publish(m)
        sent += 1
    print(json.dumps({"sent": sent}), flush=True)
""")


def test_an_unregistered_commander_stays_foreign_and_declared_topics_are_recorded(
        tmp_path, scenario_file):
    """Scenario field controller.external with a topic of the node's own (pi_integrator). A
    second process claims the controller's role once the run is armed and sends commands
    stamped as the plant expects: all dropped and counted as foreign, the bag equals the
    built-in PI's; pi_integrator is recorded once per period, stamped t_k+1."""
    demo = yaml.safe_load((REPO / "config" / "scenarios" / "demo.yaml").read_text())
    demo["controller"].update(external=True, external_topics=["pi_integrator"])
    sc = scenario_file(demo)
    bench = Bench.run(sc, "--out", tmp_path / "ext")
    env, _, _ = bench.hint()
    impostor = subprocess.Popen([sys.executable, "-c", IMPOSTOR], env=dict(os.environ, **env),
                                stdout=subprocess.PIPE, text=True)
    assert impostor.stdout.readline() == "matched\n"  # before the run can start (a short run
    node = bench.start_node("own_topic")  # could otherwise end before the impostor is seen)
    assert bench.wait() == 0, bench.text[-3000:]
    assert node.wait(timeout=120) == 0
    assert json.loads(impostor.communicate(timeout=120)[0])["sent"] == 200
    summary = json.loads((tmp_path / "ext" / "summary.json").read_text())
    assert summary["foreign_messages"].get("u_s_ab_cmd", 0) > 0, summary["foreign_messages"]
    assert summary["foreign_messages"].get("graph_ready", 0) > 0
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "builtin")
    ext = _messages(tmp_path / "ext" / "bag")
    own = ext.pop("/pi_integrator")
    assert [log for log, _, _ in own] == [T * (k + 1) for k in range(800)]
    ref = _messages(tmp_path / "builtin" / "bag")
    assert sorted(ext) == sorted(f"/{n}" for n in _external_topics())
    assert all(ext[t] == ref[t] for t in ext)
    x_q = read_signals(tmp_path / "ext" / "bag")["pi_integrator"]["y"]
    u_q = read_signals(tmp_path / "builtin" / "bag")["u_s_dq_cmd"]["y"]
    assert abs(x_q[-1] - u_q[-1]) < 0.05 * abs(u_q[-1])  # steady state: u ≈ integrator


@pytest.mark.parametrize("args, text", [
    (["demo", "--external", "controller", "--in-process"],
     "an external controller (--external, controller.external) needs a ROS graph"),
    (["demo", "--external", "plant"], "--external: invalid choice: 'plant'"),
    (["fig4_16a_im_conv_torque_step_0rpm", "--external", "controller"],
     "controller.external: not offered for machine.type im"),
    (["demo", "--external", "controller", "--set", "controller.external_topics=[i_s_abc]"],
     "controller.external_topics[0]: 'i_s_abc' is a topic of the bench"),
    (["demo", "--set", "controller.external_topics=[pi_x]"],
     "controller.external_topics: needs controller.external: true"),
])
def test_bad_external_options_are_one_line_errors(tmp_path, args, text):
    proc = run_cli("run", *args, "--out", tmp_path / "out", check=False, timeout=60)
    assert proc.returncode == 2 and text in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()


def test_the_bench_controller_node_refuses_a_scenario_whose_controller_is_external():
    lease = DomainLease()
    try:
        proc = subprocess.run([sys.executable, "-m", "drive_ros.nodes.controller", "--ros-args",
                               "-p", "scenario_file:=demo", "-p",
                               "overrides:=[controller.external=true]"],
                              capture_output=True, text=True, timeout=60, cwd=REPO,
                              env=dict(os.environ, ROS_DOMAIN_ID=str(lease.domain)))
    finally:
        lease.release()
    assert proc.returncode == 2, proc.stderr
    assert "the controller of scenario 'demo' is external" in proc.stderr
    assert "Traceback" not in proc.stderr


LAUNCH = "ros2 launch drive_ros bench.launch.py external:=controller"


def test_the_readme_shows_the_commands_tested_here():
    text = (REPO / "README.md").read_text()
    block = re.search(r"<!-- external-commands -->\s*```sh\n(.*?)```", text, re.S)
    assert block, "README has no external-commands block"
    lines = [line for line in block.group(1).splitlines() if line.strip()]
    assert lines == ["drive-ros run demo --external controller", LAUNCH]


def test_ros2_launch_with_an_external_controller(ros2_shell, colcon_install, tmp_path):
    """`ros2 launch drive_ros bench.launch.py external:=controller` logs the command line; the
    example started as it says closes the loop: the built-in PI's bytes."""
    lease = DomainLease()
    try:
        bench = Bench(ros2_shell.popen(LAUNCH, lease.domain, tmp_path))
        node = bench.start_node(installed=colcon_install)  # share/drive_ros/examples
        assert bench.wait() == 0, bench.text[-3000:]
        assert node.wait(timeout=120) == 0
    finally:
        lease.release()
    assert "[reference_generator-" in bench.text and "[controller-" not in bench.text
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "builtin")
    _assert_common_topics_equal(launched_bag(tmp_path), tmp_path / "builtin" / "bag",
                                _external_topics())
