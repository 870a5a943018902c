"""Fault tolerance: trips and the watchdog, killed and interrupted nodes, isolation of concurrent
runs, a graph over two network namespaces, and fuzzed external references.

Every graph here runs real rclpy node processes over Fast DDS in a ROS_DOMAIN_ID of its own
(README, "Faults and protection").
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from drive_ros.bag.reader import read_messages, read_raw, read_signals
from drive_ros.core import scenario
from drive_ros.core.bench import PlantStage, n_periods
from drive_ros.core.stepper import Bench
from drive_ros.core.topics import FAULT_CODES, bench_roles
from drive_ros.launcher import DomainLease, node_commands

from conftest import CLI, REPO, SCENARIOS, run_cli

T = 62_500  # ns, T_s of the demo
TAIL = PlantStage.post_fault_periods
# short wall-clock timeouts so that fault runs end quickly
# A short end drain; the watchdog at 5 s only where a test needs it (a busy 2-core machine can
# starve a node for a second or two, which a 2 s watchdog would call a fault)
ENDS = {"DRIVE_ROS_END_TIMEOUT": "2"}
FAST = {**ENDS, "DRIVE_ROS_COMMAND_TIMEOUT": "5"}
STEP = ["--set", "duration=0.004", "--set", "references.torque=[[0,0],[0.001,5.0]]"]
PLANT_TOPICS = ("i_s_abc", "i_s_dq", "rotor_state", "u_s_ab_applied", "u_s_dq_applied")


def _mcap(d: Path) -> bytes:
    return (d / "bag" / "bag_0.mcap").read_bytes()


def _rosbags_count(bag: Path) -> int:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return sum(1 for _ in reader.messages())


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


# -- protection in the core stage ------------------------------------------------------------

def _bench(overrides):
    sc = scenario.load(SCENARIOS / "demo.yaml", overrides)
    return sc, Bench(sc)


def test_stage_short_circuit_and_open_circuit():
    """The trip acts at the period that sees the value; then zero voltage (short circuit) or zero
    current (open circuit), and commands are ignored."""
    base = ["duration=0.004", "references.torque=[[0,0],[0.001,5.0]]", "protection.i_trip=3.0"]
    for safe in ("short_circuit", "open_circuit"):
        sc, b = _bench(base + [f"protection.safe_state={safe}"])
        recs = []
        while b.plant.fault is None:
            recs = b.step()
        kind, t_f, value, threshold = b.plant.fault
        out = {topic: v for topic, _, v in recs}
        assert kind == "overcurrent" and threshold == 3.0
        assert value == max(map(abs, out["i_s_abc"])) > 3.0
        assert out["fault"] == (float(FAULT_CODES["overcurrent"]), value, 3.0)
        assert out["u_s_ab_applied"][:2] == (0.0, 0.0)  # the safe state from t_f on
        currents = []
        for _ in range(TAIL):
            out = {topic: v for topic, _, v in b.step()}
            assert "fault" not in out and abs(out["u_s_ab_applied"][0]) == 0.0
            currents.append(out["i_s_dq"][:2])
        currents = np.array(currents)
        if safe == "open_circuit":
            np.testing.assert_array_equal(currents, 0.0)
        else:  # the back-EMF drives the short-circuit current: it moves, and not to zero
            assert np.all(np.abs(np.diff(currents[:, 0])) > 1e-3)
            assert np.all(np.hypot(currents[:, 0], currents[:, 1]) > 0.5)


def test_stage_no_trip_below_threshold_gives_the_normal_records():
    sc, b = _bench(["duration=0.004", "references.torque=[[0,0],[0.001,5.0]]",
                    "protection.i_trip=1000", "protection.u_trip=1000"])
    _, ref = _bench(["duration=0.004", "references.torque=[[0,0],[0.001,5.0]]"])
    for _ in range(n_periods(sc)):
        assert b.step() == ref.step()
    assert b.plant.fault is None


# -- trips through the graph -----------------------------------------------------------------

def test_overcurrent_trip_graph_equals_in_process(tmp_path):
    """Overcurrent (short circuit): exit 1, a fault record with period and value, summary.json,
    a readable bag that equals the in-process one byte for byte."""
    runs = {}
    for name, extra in (("mp", []), ("ip", ["--in-process"])):
        runs[name] = tmp_path / name
        proc = run_cli("run", SCENARIOS / "demo.yaml", "--out", runs[name], *STEP,
                       "--set", "protection.i_trip=3.0", *extra, check=False)
        assert proc.returncode == 1, proc.stderr[-3000:]
        assert "drive-ros: FAULT: overcurrent" in proc.stderr
    assert _mcap(runs["mp"]) == _mcap(runs["ip"])
    sig = read_signals(runs["mp"] / "bag")
    i_pk = np.max(np.abs(np.stack([sig["i_s_abc"][c] for c in "xyz"])), axis=0)
    k_f = int(np.flatnonzero(i_pk > 3.0)[0])  # the first sample above the threshold trips
    fault = sig["fault"]
    assert list(fault["t"]) == [k_f * T]
    assert fault["x"][0] == FAULT_CODES["overcurrent"] and fault["y"][0] == i_pk[k_f]
    assert fault["z"][0] == 3.0
    np.testing.assert_array_equal(sig["i_s_abc"]["t"], np.arange(k_f + TAIL + 1) * T)
    np.testing.assert_array_equal(sig["u_s_ab_applied"]["x"][k_f:], 0.0)
    assert np.all(sig["u_s_ab_applied"]["x"][k_f - 3:k_f] != 0.0)
    s = _summary(runs["mp"])
    assert s["exit_code"] == 1 and s["fault"]["kind"] == "overcurrent"
    assert s["fault"]["period"] == k_f and s["fault"]["value"] == i_pk[k_f]
    assert s["fault"]["safe_state"] == "short_circuit" and "overcurrent" in s["faults"]["plant"]
    assert _rosbags_count(runs["mp"] / "bag") == len(list(read_messages(runs["mp"] / "bag")))


def test_overvoltage_trip_open_circuit(tmp_path):
    """Overvoltage on the induced voltage n_p |ω_m| ψ_PM during the demo's speed ramp; open
    circuit: zero current from the next period on. Single-process graph = in-process."""
    extra = ["--set", "duration=0.02", "--set", "protection.u_trip=100",
             "--set", "protection.safe_state=open_circuit"]
    runs = {}
    for name, mode in (("sp", ["--single-process"]), ("ip", ["--in-process"])):
        runs[name] = tmp_path / name
        proc = run_cli("run", SCENARIOS / "demo.yaml", "--out", runs[name], *extra, *mode,
                       check=False)
        assert proc.returncode == 1, proc.stderr[-3000:]
    assert _mcap(runs["sp"]) == _mcap(runs["ip"])
    sig = read_signals(runs["sp"] / "bag")
    u_ind = 3 * np.abs(sig["rotor_state"]["velocity"]) * 0.334
    k_f = int(np.flatnonzero(u_ind > 100.0)[0])
    assert 0 < k_f < 320
    f = sig["fault"]
    assert f["t"][0] == k_f * T and f["x"][0] == FAULT_CODES["overvoltage"]
    assert f["y"][0] == pytest.approx(u_ind[k_f], rel=1e-12) and f["z"][0] == 100.0
    np.testing.assert_array_equal(sig["i_s_dq"]["x"][k_f + 1:], 0.0)
    np.testing.assert_array_equal(sig["i_s_dq"]["y"][k_f + 1:], 0.0)
    s = _summary(runs["sp"])
    assert s["fault"]["kind"] == "overvoltage" and s["fault"]["unit"] == "V"
    assert s["fault"]["safe_state"] == "open_circuit"


def test_normal_run_has_an_empty_fault_topic(tmp_path):
    out = tmp_path / "ok"
    run_cli("run", SCENARIOS / "demo.yaml", "--out", out, *STEP, "--in-process")
    msgs = list(read_messages(out / "bag"))
    assert msgs and not [m for m in msgs if m[0] == "/fault"]
    s = _summary(out)
    assert s["fault"] is None and s["faults"] == {} and s["exit_code"] == 0


# -- killed and interrupted nodes ------------------------------------------------------------

class Run:
    """``drive-ros run`` in the background; stderr lines collected with their wall time."""

    def __init__(self, out: Path, *args, env=None):
        self.out = out
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen([*CLI, "run", str(SCENARIOS / "demo.yaml"), "--out",
                                      str(out), *map(str, args)], cwd=REPO, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     env=dict(os.environ, **(env or {})))
        self.lines: list[tuple[float, str]] = []
        self._out = []
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=lambda: self._out.extend(self.proc.stdout), daemon=True).start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line))

    def wait_for(self, text: str, timeout: float = 120) -> float:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for t, line in list(self.lines):
                if text in line:
                    return t
            assert self.proc.poll() is None, self.stderr
            time.sleep(0.05)
        raise AssertionError(f"{text!r} not seen:\n{self.stderr}")

    def node_pid(self, role: str) -> int:
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except (OSError, IndexError):
                continue
            if ppid == self.proc.pid and f"drive_ros.nodes.{role}".encode() in cmd:
                return int(d.name)
        raise AssertionError(f"no {role} process")

    def finish(self, timeout: float = 120) -> int:
        code = self.proc.wait(timeout=timeout)
        time.sleep(0.2)
        return code

    @property
    def stderr(self) -> str:
        return "".join(line for _, line in self.lines)


def _leftover_nodes(out: Path) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and str(out).encode() in (d / "cmdline").read_bytes():
                pids.append(int(d.name))
        except OSError:
            pass
    return pids


def _contiguous_from_zero(sig: dict, topics) -> int:
    n = len(sig["i_s_abc"]["t"])
    for topic in topics:
        t = sig[topic]["t"]
        first = 1 if topic.endswith("_cmd") else 0  # commands are stamped t_k+1
        np.testing.assert_array_equal(t, np.arange(first, first + len(t)) * T, err_msg=topic)
    return n


def test_watchdog_when_the_controller_is_killed(tmp_path):
    """SIGKILL of the controller: its command never arrives, the plant's watchdog applies the
    safe state after command_timeout, records the fault, and the rest shut down by themselves."""
    out = tmp_path / "wd"
    run = Run(out, "--set", "duration=0.5", env=FAST)
    run.wait_for("progress")
    t_kill = time.monotonic()
    os.kill(run.node_pid("controller"), signal.SIGKILL)
    t_fault = run.wait_for("FAULT watchdog")
    code = run.finish()
    err = run.stderr
    assert code == 1, err[-3000:]
    assert t_fault - t_kill >= float(FAST["DRIVE_ROS_COMMAND_TIMEOUT"]) - 0.2  # as configured
    assert "node controller killed by SIGKILL" in err and "stopping" not in err
    assert not _leftover_nodes(out)
    sig = read_signals(out / "bag")
    t_f = int(sig["fault"]["t"][0])
    assert sig["fault"]["x"][0] == FAULT_CODES["watchdog"]
    assert sig["u_s_ab_cmd"]["t"][-1] <= t_f  # the command for t_f was the missing one
    n = _contiguous_from_zero(sig, PLANT_TOPICS + ("i_s_abc_meas", "rotor_meas"))
    assert n == t_f // T + TAIL + 1  # plant and sensor went on through the safe-state tail
    np.testing.assert_array_equal(sig["u_s_ab_applied"]["x"][t_f // T:], 0.0)
    s = _summary(out)
    assert s["exit_code"] == 1 and s["fault"]["kind"] == "watchdog"
    assert "controller" in s["faults"]["launcher"] and "watchdog" in s["faults"]["plant"]
    assert "controller" in s["faults"]["recorder"]  # its end marker never came
    assert _rosbags_count(out / "bag") == len(list(read_messages(out / "bag")))


def test_killed_plant_the_rest_stop_and_the_bag_is_readable(tmp_path):
    out = tmp_path / "kp"
    run = Run(out, "--set", "duration=0.5", env=ENDS)
    run.wait_for("progress")
    os.kill(run.node_pid("plant"), signal.SIGKILL)
    code = run.finish()
    err = run.stderr
    assert code == 1, err[-3000:]
    assert "node plant killed by SIGKILL" in err and "stopping" in err
    assert "bag" in err and "closed with" in err  # the recorder closed it on SIGTERM
    assert not _leftover_nodes(out)
    sig = read_signals(out / "bag")
    n = _contiguous_from_zero(sig, PLANT_TOPICS + ("i_s_abc_meas", "u_s_ab_cmd"))
    assert n > 100
    assert _rosbags_count(out / "bag") == len(list(read_messages(out / "bag")))
    assert "plant" in _summary(out)["faults"]["launcher"]


def test_killed_recorder_leaves_a_bag_readable_up_to_the_kill(tmp_path):
    out = tmp_path / "kr"
    run = Run(out, "--set", "duration=0.5", env=ENDS)
    # wait until two 256 KiB chunks are on disk (the recorder holds 2000 periods to sort them)
    mcap = out / "bag" / "bag_0.mcap"
    deadline = time.monotonic() + 120
    while not (mcap.exists() and mcap.stat().st_size > 2 * 256 * 1024):
        assert run.proc.poll() is None and time.monotonic() < deadline, run.stderr[-3000:]
        time.sleep(0.05)
    os.kill(run.node_pid("recorder"), signal.SIGKILL)
    code = run.finish()
    err = run.stderr
    assert code == 1, err[-3000:]
    assert "node recorder killed by SIGKILL" in err and "not closed" in err
    assert not _leftover_nodes(out)
    assert not (out / "bag" / "metadata.yaml").exists()
    msgs = list(read_messages(out / "bag"))  # no footer: up to the last complete chunk
    assert len(msgs) > 1000
    t = [m[2] for m in msgs]
    assert t == sorted(t)
    sig = read_signals(out / "bag")
    assert len(sig["i_s_abc"]["t"]) > 100
    np.testing.assert_array_equal(sig["i_s_abc"]["t"], np.arange(len(sig["i_s_abc"]["t"])) * T)


def test_stalled_recorder_and_controller_slow_the_loop_but_lose_nothing(tmp_path):
    """SIGSTOP of the recorder until the plant says it waits for it (back-pressure, logged),
    and of the controller for 1 s (under command_timeout, lockstep): the run completes, and the
    bag equals the in-process one. The recorder stays stopped until the log line appears, not
    for a fixed time, so a slow machine (a plant that needs long to get ahead) passes too."""
    out = tmp_path / "stall"
    args = ["--set", "duration=0.15", "--set", "references.torque=[[0,0],[0.05,5.0]]"]
    run = Run(out, *args)
    run.wait_for("progress")
    recorder = run.node_pid("recorder")
    os.kill(recorder, signal.SIGSTOP)
    try:
        run.wait_for("waiting for the recorder")
    finally:
        os.kill(recorder, signal.SIGCONT)
    controller = run.node_pid("controller")
    os.kill(controller, signal.SIGSTOP)
    time.sleep(1.0)  # a stall shorter than command_timeout: the watchdog must not trip
    os.kill(controller, signal.SIGCONT)
    code = run.finish()
    assert code == 0, run.stderr[-3000:]
    run_cli("run", SCENARIOS / "demo.yaml", "--out", tmp_path / "ip", "--in-process", *args)
    assert _mcap(out) == _mcap(tmp_path / "ip")


def test_sigterm_gives_a_clean_shutdown_and_a_complete_bag(tmp_path):
    """SIGTERM ends the run at the current period through the end handshake: every message the
    nodes published is in the bag (no loss, whatever the load), and summary.json tells the
    truth: the periods that ran, the signal that ended it, the real-time factor of what ran."""
    out = tmp_path / "term"
    run = Run(out, "--set", "duration=5.0")
    run.wait_for("graph armed")
    time.sleep(1.0)  # some moment of the run
    run.proc.send_signal(signal.SIGTERM)
    code = run.finish()
    assert code == 143, run.stderr[-3000:]
    assert not _leftover_nodes(out)
    assert (out / "bag" / "metadata.yaml").exists()  # closed: footer and metadata written
    sig = read_signals(out / "bag")
    loop = ("i_s_abc_meas", "rotor_meas", "i_s_dq_ref", "u_s_ab_cmd")
    n = _contiguous_from_zero(sig, PLANT_TOPICS + loop)
    assert 0 < n < 80_000
    assert all(len(sig[t]["t"]) == n for t in PLANT_TOPICS + loop)  # nothing lost
    nodes = json.loads((out / "nodes.json").read_text())
    for role, values in nodes["roles"].items():
        for key, count in values.items():
            if key.startswith("count/"):
                assert len(sig[key[len("count/"):]]["t"]) == int(count), (role, key)
    s = _summary(out)
    assert s["periods"] == n and s["simulated_time_s"] == pytest.approx(n * 62.5e-6)
    assert "SIGTERM" in s["ended_by"]
    assert s["real_time_factor"] == pytest.approx(n * 62.5e-6 / s["wall_time_s"])
    assert _rosbags_count(out / "bag") == len(list(read_messages(out / "bag")))


# -- isolation and several hosts -------------------------------------------------------------

def test_two_concurrent_runs_do_not_see_each_other(tmp_path):
    """Two graphs (single-process, over DDS) at the same time on this machine, each in its own
    domain: each bag equals the bag of the same scenario run alone (in-process)."""
    variants = {"a": "[[0,0],[0.001,5.0]]", "b": "[[0,0],[0.002,-3.0]]"}
    procs = {}
    for name, torque in variants.items():
        procs[name] = subprocess.Popen(
            [*CLI, "run", str(SCENARIOS / "demo.yaml"), "--out", str(tmp_path / name),
             "--set", "duration=0.004", "--set", f"references.torque={torque}",
             "--single-process"],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for name, p in procs.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-3000:]
    for name, torque in variants.items():
        run_cli("run", SCENARIOS / "demo.yaml", "--out", tmp_path / f"{name}_ip", "--in-process",
                "--set", "duration=0.004", "--set", f"references.torque={torque}")
        assert _mcap(tmp_path / name) == _mcap(tmp_path / f"{name}_ip")
    assert _mcap(tmp_path / "a") != _mcap(tmp_path / "b")


FASTDDS_PEERS_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>veth_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="drive_ros_two_hosts" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>veth_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <initialPeersList>
            <locator><udpv4><address>{a}</address></udpv4></locator>
            <locator><udpv4><address>{b}</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def test_plant_and_controller_on_two_hosts_give_the_single_host_bag(tmp_path, two_hosts):
    """Plant in one network namespace; current sensor, controller and recorder in another. DDS
    goes over the veth link (UDPv4 only, peers configured explicitly); the bag equals the
    single-host bag byte for byte."""
    single = tmp_path / "single"
    run_cli("run", SCENARIOS / "demo.yaml", "--out", single, *STEP)
    out = tmp_path / "two_hosts"
    out.mkdir()
    sc = scenario.load(single / "scenario.yaml")
    xml = out / "fastdds_peers.xml"
    xml.write_text(FASTDDS_PEERS_XML.format(a=two_hosts["addr"][0], b=two_hosts["addr"][1]))
    lease = DomainLease()
    env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
               FASTDDS_DEFAULT_PROFILES_FILE=str(xml))
    env.pop("ROS_STATIC_PEERS", None)
    before = two_hosts["link_bytes"](0)
    procs = []
    try:
        for role, cmd in zip(bench_roles(sc), node_commands(sc, single / "scenario.yaml", out,
                                                             single_process=False)):
            host = two_hosts["ns"][0 if role == "plant" else 1]
            procs.append(subprocess.Popen(["ip", "netns", "exec", host, *cmd], env=env,
                                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                          text=True))
        logs = [p.communicate(timeout=180)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        lease.release()
    assert [p.returncode for p in procs] == [0] * len(procs), "\n".join(logs)[-4000:]
    assert _mcap(out) == _mcap(single)
    # the loop went over the link: at least the payload of every plant message and command
    crossing = sum(len(data) for topic, *_, data in read_raw(out / "bag")
                   if topic[1:] in PLANT_TOPICS + ("u_s_ab_cmd",))
    assert two_hosts["link_bytes"](0) - before > crossing > 10_000


# -- fuzzed external references --------------------------------------------------------------

FUZZER = textwrap.dedent("""
    import json, sys, time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, String
    topic, kind, values = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
    spacing_ns = 64 * 62_500  # publish in simulated time: one value every 64 periods
    rclpy.init()
    node = rclpy.create_node("fuzz_" + kind)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
    pub = node.create_publisher(Float64 if kind == "float" else String, topic, qos)
    clock = [-1]
    node.create_subscription(Clock, "/clock", lambda m: clock.append(
        m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    print("ready", flush=True)
    t0 = time.monotonic()
    while (clock[-1] < 0 or (kind == "float" and pub.get_subscription_count() < 1)) \\
            and time.monotonic() - t0 < 120:
        rclpy.spin_once(node, timeout_sec=0.02)
    matched, t_next = [], clock[-1]
    for v in values:
        while clock[-1] < t_next and time.monotonic() - t0 < 120:
            rclpy.spin_once(node, timeout_sec=0.005)
        pub.publish(Float64(data=float(v)) if kind == "float" else String(data=str(v)))
        matched.append(pub.get_subscription_count())
        t_next = clock[-1] + spacing_ns
    pub.wait_for_all_acked()
    print(json.dumps({"matched": matched, "clock_seen": clock[-1] >= 0}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")


def _fuzz_run(tmp_path, scenario_name, topic, values, overrides):
    """Run a scenario while two separate processes publish on ``topic``: the fuzzed values as
    std_msgs/Float64 (one every 64 periods of simulated time), and std_msgs/String (wrong type)."""
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        fuzz = [subprocess.Popen([sys.executable, "-c", FUZZER, topic, kind, json.dumps(vals)],
                                 env=env, stdout=subprocess.PIPE, text=True)
                for kind, vals in (("float", values), ("string", ["not a number"] * 6))]
        for f in fuzz:
            assert f.stdout.readline().strip() == "ready"
        out = tmp_path / "fuzz"
        # the graph starts once the Float64 publisher has matched (the String one never does:
        # a publisher of the wrong type does not count), so it cannot miss the run
        proc = run_cli("run", SCENARIOS / f"{scenario_name}.yaml", "--out", out, *overrides,
                       "--domain-id", lease.domain, "--wait-for-publishers", 1,
                       env=env, check=False, timeout=600)
        reports = [json.loads(f.communicate(timeout=180)[0]) for f in fuzz]
    finally:
        lease.release()
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc.stderr, reports


def test_fuzzed_torque_ref_is_rejected_or_clamped_and_the_run_continues(tmp_path):
    values = ["nan", "inf", "-inf", 1e308, -1e308, 2.0]
    out, err, (floats, strings) = _fuzz_run(
        tmp_path, "demo", "torque_ref", values,
        ["--set", "duration=0.2", "--set", "references.torque=0", "--set", "load.speed_rpm=0"])
    assert min(floats["matched"]) == 1  # the controller, the one subscriber of the run
    assert strings["clock_seen"] and max(strings["matched"]) == 0  # a wrong type never matches
    for text in ("torque_ref nan rejected", "torque_ref inf rejected", "torque_ref -inf rejected",
                 "clamped to 31.5", "clamped to -31.5"):
        assert text in err, text
    sig = read_signals(out / "bag")
    raw = sig["torque_ref"]["data"]
    assert len(raw) == len(values)
    assert math.isnan(raw[0]) and list(raw[1:]) == [math.inf, -math.inf, 1e308, -1e308, 2.0]
    tau = sig["rotor_ref"]["effort"]
    assert np.all(np.isfinite(tau)) and np.max(np.abs(tau)) == 31.5
    assert np.any(tau == 31.5) and np.any(tau == -31.5) and tau[-1] == 2.0
    assert np.all(np.isfinite(sig["u_s_ab_cmd"]["x"]))
    sc = scenario.load(out / "scenario.yaml")
    np.testing.assert_array_equal(sig["i_s_abc"]["t"], np.arange(n_periods(sc)) * T)


def test_fuzzed_speed_ref_is_rejected_or_bounded_and_the_run_continues(tmp_path):
    values = ["nan", "inf", "-inf", 1e308, 50.0]
    out, err, (floats, strings) = _fuzz_run(tmp_path, "speed_step_pi", "speed_ref", values,
                                            ["--set", "duration=0.2", "--single-process"])
    assert min(floats["matched"]) == 1  # speed_pi, the one subscriber of the run
    assert strings["clock_seen"] and max(strings["matched"]) == 0
    for text in ("speed_ref nan rejected", "speed_ref inf rejected", "speed_ref -inf rejected"):
        assert text in err, text
    sig = read_signals(out / "bag")
    raw = sig["speed_ref"]["data"]
    assert len(raw) == len(values) and math.isnan(raw[0]) and raw[-1] == 50.0
    ref = sig["rotor_ref"]
    # 1e308 is finite, so it is accepted; whether the speed PI (every 16 periods) ever applies it
    # before 50.0 supersedes it depends on arrival timing, so either is fine
    assert np.all(np.isfinite(ref["velocity"])) and ref["velocity"][-1] == 50.0
    assert np.all(np.isfinite(ref["effort"])) and np.max(np.abs(ref["effort"])) <= 10.5
    assert np.any(np.abs(ref["effort"]) == 10.5)  # the speed PI's torque limit bounds it
    sc = scenario.load(out / "scenario.yaml")
    np.testing.assert_array_equal(sig["i_s_abc"]["t"], np.arange(n_periods(sc)) * T)
