"""The bench as a ROS 2 graph: determinism, bags, external references, interruption.

Every graph here runs real rclpy nodes over Fast DDS (separate processes unless stated) in a
ROS_DOMAIN_ID of its own.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace

import numpy as np
import pytest

from drive_ros.bag.reader import read_messages, read_signals
from drive_ros.core import scenario
from drive_ros.core.bench import controller_params
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.topics import topic_table
from drive_ros.launcher import DomainLease

from conftest import CLI, REPO, SCENARIOS, run_cli

# the demo, shortened, with a noisy quantizing current sensor and a finite-resolution encoder,
# so determinism covers the seeded random streams too
SHORT = ["--set", "duration=0.004", "--set", "references.torque=[[0,0],[0.001,5.0]]",
         "--set", "sensor.noise_std=0.02", "--set", "sensor.lsb=0.01",
         "--set", "sensor.encoder_counts=4096", "--set", "sensor.speed_window=4"]


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory):
    """The demo (shortened) run four ways: multi-process twice, single-process, in-process."""
    base = tmp_path_factory.mktemp("demo")
    out = {}
    for name, extra in (("mp1", []), ("mp2", []), ("sp", ["--single-process"]),
                        ("ip", ["--in-process"])):
        run_cli("run", SCENARIOS / "demo.yaml", "--out", base / name, *SHORT, *extra)
        out[name] = base / name
    return out


def _mcap(d):
    return (d / "bag" / "bag_0.mcap").read_bytes()


def test_same_scenario_twice_gives_bit_identical_bags(demo_runs):
    assert _mcap(demo_runs["mp1"]) == _mcap(demo_runs["mp2"])
    assert (demo_runs["mp1"] / "bag" / "metadata.yaml").read_bytes() == \
        (demo_runs["mp2"] / "bag" / "metadata.yaml").read_bytes()


def test_multi_process_equals_single_process_bag(demo_runs):
    assert _mcap(demo_runs["mp1"]) == _mcap(demo_runs["sp"])


def test_graph_equals_in_process_stepper(demo_runs):
    assert _mcap(demo_runs["mp1"]) == _mcap(demo_runs["ip"])
    # and the numbers equal the core stepper's own records, without any bag in between
    sc = scenario.load(demo_runs["mp1"] / "scenario.yaml")
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    expected = collect.signals()
    got = read_signals(demo_runs["mp1"] / "bag")
    assert set(expected) <= set(got)
    for topic, cols in expected.items():
        for field, values in cols.items():
            np.testing.assert_array_equal(got[topic][field], values, err_msg=f"{topic}.{field}")


def test_independent_readers_see_exactly_what_the_bench_published(demo_runs):
    """rosbags and mcap + mcap-ros2-support decode every message of the graph's bag to the values
    the core stages produced (the stepper's records), under fully qualified topic names, with the
    frame of each space vector in header.frame_id."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    sc = scenario.load(demo_runs["mp1"] / "scenario.yaml")
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    expected = {("/" + topic, t): v for topic, rows in collect.rows.items() for t, *v in rows}
    frames = {"/" + t.name: t.frame for t in topic_table(sc) if t.kind == "vec3"}
    assert frames["/i_s_abc"] == "abc" and frames["/u_s_ab_cmd"] == "alpha_beta"
    assert frames["/i_s_dq_ref"] == "dq"

    def values(msg):
        if hasattr(msg, "vector"):
            return [msg.vector.x, msg.vector.y, msg.vector.z]
        return [msg.position[0], msg.velocity[0], msg.effort[0]]

    def stamp(msg):
        return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec

    bag = demo_runs["mp1"] / "bag"
    store = get_typestore(Stores.ROS2_KILTED)
    got_rosbags = {}
    with Reader(bag) as reader:
        for conn, t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            assert t == stamp(msg)
            if conn.topic in frames:
                assert msg.header.frame_id == frames[conn.topic], conn.topic
            got_rosbags[(conn.topic, t)] = values(msg)
    got_mcap = {}
    with open(next(bag.glob("*.mcap")), "rb") as f:
        for _, channel, message, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            got_mcap[(channel.topic, message.log_time)] = values(msg)
    assert got_rosbags == expected
    assert got_mcap == expected


def test_seed_selects_the_noise_realization(tmp_path):
    sc = scenario.load(SCENARIOS / "demo.yaml", [a for a in SHORT if a != "--set"])

    def meas(seed):
        c = SignalCollector(sc)
        run(replace(sc, seed=seed), sink=c)
        return c.signals()["i_s_abc_meas"]["x"]

    a, b, c = meas(1), meas(1), meas(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all(np.abs(np.round(a / 0.01) * 0.01 - a) < 1e-12)  # quantized to the LSB


def test_bag_holds_every_period_of_every_topic(demo_runs):
    sc = scenario.load(demo_runs["mp1"] / "scenario.yaml")
    K = round(sc.duration / sc.T_s)
    sig = read_signals(demo_runs["mp1"] / "bag")
    T = round(sc.T_s * 1e9)
    for topic in ("i_s_abc", "i_s_dq", "rotor_state", "i_s_abc_meas", "rotor_meas",
                  "i_s_dq_ref", "rotor_ref"):
        np.testing.assert_array_equal(sig[topic]["t"], np.arange(K) * T, err_msg=topic)
    for topic in ("u_s_dq_cmd", "u_s_ab_cmd"):  # u[k+1] stamped t_k+1
        np.testing.assert_array_equal(sig[topic]["t"], np.arange(1, K + 1) * T, err_msg=topic)


def test_two_step_delay_of_fig_2_4(demo_runs):
    """The command computed from the sample of t_k is applied over [t_k+1, t_k+2)."""
    sig = read_signals(demo_runs["mp1"] / "bag")
    cmd, applied = sig["u_s_ab_cmd"], sig["u_s_ab_applied"]
    # applied at t_j is the (limited) command stamped t_j; the first period holds zero voltage
    assert applied["x"][0] == 0.0 and applied["y"][0] == 0.0
    n = len(applied["t"]) - 1
    mag_cmd = np.hypot(cmd["x"][:n], cmd["y"][:n])
    ok = mag_cmd < 220.0
    np.testing.assert_array_equal(applied["x"][1:][ok], cmd["x"][:n][ok])
    np.testing.assert_array_equal(applied["t"][1:], cmd["t"][:n])


def test_reference_step_is_first_seen_two_samples_later():
    """At standstill and rest, an i_q* step at t_k0 moves the current first at t_k0+2 (Fig. 2.4)."""
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml")
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    sig = collect.signals()
    ref, i = sig["i_s_dq_ref"]["y"], sig["i_s_dq"]["y"]
    k0 = int(np.flatnonzero(ref > 0)[0])
    assert i[k0] == 0.0 and i[k0 + 1] == 0.0 and i[k0 + 2] > 0.1


def test_summary_json(demo_runs):
    s = json.loads((demo_runs["mp1"] / "summary.json").read_text())
    assert s["exit_code"] == 0 and s["periods"] == 64 and s["mode"] == "multi-process"
    assert s["controller_compute_time"]["n"] == 64
    assert s["step"]["signal"] == "i_q" and s["step"]["final"] == pytest.approx(
        5.0 / (1.5 * 3 * 0.334))
    assert s["real_time_factor"] > 0


def _publisher_script(domain: int, values: list, delay: float) -> str:
    """A separate rclpy process publishing std_msgs/Float64 as `ros2 topic pub` does, once the
    run has started (it has seen /clock) and both readers (controller, recorder) are matched."""
    return textwrap.dedent(f"""
        import os, time, rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64
        rclpy.init()
        node = rclpy.create_node("topic_pub")
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
        pub = node.create_publisher(Float64, "torque_ref", qos)
        clock = []
        node.create_subscription(Clock, "/clock", lambda m: clock.append(1), QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        t0 = time.monotonic()
        while (pub.get_subscription_count() < 1 or not clock) and time.monotonic() - t0 < 120:
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep({delay})
        for v in {values!r}:
            pub.publish(Float64(data=float(v)))
            t1 = time.monotonic()
            while time.monotonic() - t1 < 0.5:
                rclpy.spin_once(node, timeout_sec=0.05)
        pub.wait_for_all_acked()
        node.destroy_node()
        rclpy.shutdown()
    """)


def test_external_torque_ref_from_a_separate_publisher(tmp_path):
    """/torque_ref from another process (waiting for one subscriber, as `ros2 topic pub` does) is
    applied from one period on and recorded with that period as its log time; a NaN is
    rejected (recorded, logged) and the last valid value kept."""
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        pub = subprocess.Popen([sys.executable, "-c",
                                _publisher_script(lease.domain, [4.0, "nan"], 0.2)], env=env)
        out = tmp_path / "ext"
        proc = run_cli("run", SCENARIOS / "demo.yaml", "--out", out, "--set", "duration=0.3",
                       "--set", "references.torque=0", "--set", "load.speed_rpm=0",
                       "--domain-id", lease.domain, "--wait-for-publishers", 1,
                       env=env, check=False, timeout=600)
        pub.wait(timeout=60)
    finally:
        lease.release()
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "rejected" in proc.stderr  # the NaN, logged by the controller
    sig = read_signals(out / "bag")
    raw = sig["torque_ref"]["data"]
    assert raw[0] == 4.0 and math.isnan(raw[1])
    tau = sig["rotor_ref"]["effort"]
    k = int(np.flatnonzero(tau != 0.0)[0])
    assert 0 < k < len(tau) - 1
    np.testing.assert_array_equal(tau[k:], 4.0)  # applied from then on, NaN did not replace it
    # recorded with the period it applies from as its log time
    assert sig["torque_ref"]["t"][0] == sig["rotor_ref"]["t"][k]
    sc = scenario.load(out / "scenario.yaml")
    iq = controller_params(sc).i_q_for_torque(4.0)
    np.testing.assert_array_equal(sig["i_s_dq_ref"]["y"][k:], iq)
    refs = json.loads((out / "summary.json").read_text())["references"]
    assert refs == {"received": 2, "applied": 1, "rejected": 1, "dropped": 0, "not_applied": 0,
                    "unheard": 0}


def test_sigint_leaves_a_readable_bag(tmp_path):
    out = tmp_path / "int"
    proc = subprocess.Popen([*CLI, "run", str(SCENARIOS / "demo.yaml"), "--out", str(out),
                             "--set", "duration=2.0"], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:  # wait until the plant reports progress: the graph is running
        seen.append(line)
        if "progress" in line:
            break
    assert proc.poll() is None, "".join(seen)[-3000:]
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-3000:]
    msgs = list(read_messages(out / "bag"))
    assert len(msgs) > 100
    # rosbags, an independent reader, opens it too and sees the same count
    from rosbags.rosbag2 import Reader
    with Reader(out / "bag") as reader:
        assert sum(1 for _ in reader.messages()) == len(msgs)
    t = [m[2] for m in msgs]
    assert t == sorted(t)


@pytest.mark.parametrize("override, field", [
    ("controller.scale.L_q=abc", "controller.scale.L_q"),
    ("controller.typo=1", "controller.typo"),
    ("duration=.nan", "duration"),
    ("inverter.u_max=-5", "inverter.u_max"),
    ("machine.params.L_d=1e400", "machine.params.L_d"),
])
def test_bad_input_names_the_field_and_starts_nothing(tmp_path, override, field):
    out = tmp_path / "bad"
    proc = run_cli("run", SCENARIOS / "demo.yaml", "--out", out, "--set", override, check=False)
    assert proc.returncode == 2
    assert field in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_bad_scenario_file(tmp_path, scenario_file):
    p = scenario_file({"name": "x", "load": {"mode": "sped"}})
    proc = run_cli("run", p, "--out", tmp_path / "o", check=False)
    assert proc.returncode == 2 and "load.mode" in proc.stderr and not (tmp_path / "o").exists()


def test_speed_cascade_graph_with_speed_pi_node(tmp_path):
    """speed_pi as its own process: the speed follows the step, torque stays within its limit,
    and the multi-process bag equals the in-process one."""
    runs = {}
    for name, extra in (("mp", []), ("ip", ["--in-process"])):
        runs[name] = tmp_path / name
        run_cli("run", SCENARIOS / "speed_step_pi.yaml", "--out", runs[name], *extra)
    assert _mcap(runs["mp"]) == _mcap(runs["ip"])
    sig = read_signals(runs["mp"] / "bag")
    ref = sig["rotor_ref"]
    assert np.all(np.diff(ref["t"]) == 16 * 62_500)  # the speed loop runs every 16 periods
    assert np.max(np.abs(ref["effort"])) == pytest.approx(10.5)
    w = sig["rotor_state"]["velocity"]
    assert w[-1] == pytest.approx(500 * 2 * math.pi / 60, rel=0.02)
    s = json.loads((runs["mp"] / "summary.json").read_text())
    assert s["step"]["signal"] == "speed" and abs(s["step"]["steady_state_error"]) < 0.5


SHARED_CLOCK = textwrap.dedent("""
    import json, time, rclpy, rclpy.experimental
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from drive_ros.nodes.base import share_clock
    rclpy.init()
    sim = [Node(f"sim{i}", parameter_overrides=[Parameter("use_sim_time", value=True)])
           for i in range(3)]
    wall = Node("wall")  # use_sim_time false
    share_clock(sim + [wall])
    clock = sim[0].create_publisher(Clock, "/clock", QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    executor = rclpy.experimental.EventsExecutor()
    for n in sim + [wall]:
        executor.add_node(n)
    while sim[2].get_clock().now().nanoseconds != 1_234_500_000:
        clock.publish(Clock(clock=Time(sec=1, nanosec=234_500_000)))
        executor.spin_once(timeout_sec=0.05)
    subs = sorted(i.node_name for i in sim[0].get_subscriptions_info_by_topic("/clock"))
    print(json.dumps({"sim_ns": [n.get_clock().now().nanoseconds for n in sim],
                      "wall_s": wall.get_clock().now().nanoseconds * 1e-9 - time.time(),
                      "clock_subscribers": subs}))
""")


def test_the_nodes_of_one_process_share_one_clock_subscription():
    """``share_clock`` (the single-process graph): of three use_sim_time nodes in one process
    only the first subscribes to ``/clock`` (each of the others would take every /clock message
    itself: one executor event per node and period), and all three clocks read the published
    simulated time; a node without use_sim_time keeps wall time."""
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        proc = subprocess.run([sys.executable, "-c", SHARED_CLOCK], env=env, text=True,
                              capture_output=True, timeout=300)
    finally:
        lease.release()
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["sim_ns"] == [1_234_500_000] * 3
    assert got["clock_subscribers"] == ["sim0"]
    assert abs(got["wall_s"]) < 60.0  # wall time, not the simulated 1.2345 s


def test_a_recorder_without_its_plant_names_the_unmatched_progress_topic(tmp_path):
    """The recorder reports ready only once the plant reads its progress topic
    (``RecorderNode.unmatched_topics``); when the graph's ready timeout ends the run, its
    message names that topic with the roles that never came."""
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        proc = subprocess.run(
            [sys.executable, "-m", "drive_ros.nodes.recorder", "--ros-args",
             "-p", f"scenario_file:={SCENARIOS / 'demo.yaml'}", "-p", "ready_timeout:=3.0",
             "-p", f"bag_dir:={tmp_path / 'bag'}"],
            env=env, text=True, capture_output=True, timeout=300, cwd=REPO)
    finally:
        lease.release()
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, text[-3000:]
    assert "graph not ready after 3.0 s; unmatched topics: ['recorder_progress']" in text, \
        text[-3000:]
    assert "roles not ready: ['plant'" in text, text[-3000:]
