"""Only the run's participants can end or block it (README, "Run integrity"): a foreign process
publishes a transient-local ``config_error`` marker in the plant's name ("plant could not
start: forged by visitor") before the run starts and after it is armed."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from drive_ros.bag.reader import read_raw
from drive_ros.launcher import DomainLease

from conftest import run_cli
from test_faults import Run

VISITOR = textwrap.dedent("""
    import os, sys, rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Empty, Float64
    name, moment = sys.argv[1:3]
    rclpy.init()
    node = rclpy.create_node(name)
    probe = f"visitor_probe_{os.getpid()}"  # to learn this process's DDS participant
    node.create_publisher(Empty, probe, 1)
    me = bytes(node.get_publishers_info_by_topic(probe)[0].endpoint_gid[:12]).hex()
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(DiagnosticArray, "run_end", qos)
    if moment == "after":  # the run is armed once the plant publishes its first period
        clock = []
        node.create_subscription(Clock, "/clock", clock.append,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        while not clock or pub.get_subscription_count() < 4:
            rclpy.spin_once(node, timeout_sec=0.1)
    pub.publish(DiagnosticArray(status=[DiagnosticStatus(
        level=bytes([2]), name="plant", message="forged by visitor",
        values=[KeyValue(key="kind", value="config_error")])]))
    print(me, flush=True)
    while pub.get_subscription_count() < 4:  # plant, current_sensor, controller, recorder
        rclpy.spin_once(node, timeout_sec=0.1)
    pub.wait_for_all_acked(Duration(seconds=60))
    if moment == "before":  # the run, started with --wait-for-publishers 1, may now arm
        node.create_publisher(Float64, "/torque_ref", 10)
    print("acked", flush=True)
    sys.stdin.read()  # stay (transient local) until the test ends
""")
ARGS = ["--set", "duration=0.05", "--set", "references.torque=[[0,0],[0.01,5.0]]"]


def _messages(bag) -> list:
    return [(t, log, bytes(data)) for t, _, log, _, _, data in read_raw(bag)]


def _visitor(env, name: str, moment: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", VISITOR, name, moment], env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


@pytest.mark.parametrize("moment", ["before", "after"])
def test_a_forged_config_error_is_dropped_before_and_after_arming(tmp_path, moment):
    """The visitor (node /visitor) publishes the marker before the run starts, or once it is
    armed (a run until stopped, then SIGINT). Either way the marker is dropped and counted as
    foreign, the run goes on, and summary.json records no fault; the run that started with the
    marker waiting has the bag of the in-process run. (Before the guard every node logged
    "plant could not start" and the run ended, with no fault in summary.json.)"""
    lease = DomainLease()
    out = tmp_path / "mp"
    env = {"ROS_DOMAIN_ID": str(lease.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    try:
        visitor = None
        if moment == "before":
            visitor = _visitor(dict(os.environ, **env), "visitor", moment)
            visitor.stdout.readline()  # published, and it stays
            # the run arms once every node has the marker (the visitor then offers torque_ref)
            run = Run(out, *ARGS, "--wait-for-publishers", "1", "--domain-id", lease.domain,
                      env=env)
        else:
            run = Run(out, "--until-stopped", "--domain-id", lease.domain, env=env)
            run.wait_for("graph armed")
            visitor = _visitor(dict(os.environ, **env), "visitor", moment)
            visitor.stdout.readline()
            assert visitor.stdout.readline().strip() == "acked"  # every node has the marker
            run.proc.send_signal(signal.SIGINT)
        code = run.finish()
        visitor.communicate(input="", timeout=60)
    finally:
        lease.release()
    assert code == (0 if moment == "before" else 130), run.stderr[-3000:]
    assert "could not start" not in run.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fault"] is None and not summary["faults"], summary["faults"]
    assert summary["foreign_messages"].get("run_end", 0) >= 3, summary["foreign_messages"]
    assert "foreign message on run_end from participant" in run.stderr
    if moment == "before":
        # the sender's node name, when the graph has it already: a transient-local marker can
        # arrive with the match, before the visitor's node names (ros_discovery_info) do
        assert "(node /visitor)" in run.stderr or "(node not in the graph yet)" in run.stderr
        run_cli("run", "demo", "--out", tmp_path / "ip", *ARGS, "--in-process")
        assert _messages(out / "bag") == _messages(tmp_path / "ip" / "bag")


def test_a_forged_config_error_that_ends_the_run_names_the_foreign_participant(tmp_path):
    """A visitor whose node is named like the bench node (/plant) sends the marker before the
    run starts. If the run trusts it (the graph shows a node /plant behind it before the real
    plant has claimed its role), the run ends with a handshake fault in summary.json that names
    the visitor's participant, exit 1; otherwise it is dropped as foreign and the run ends
    normally. It never ends the run in the real plant's name."""
    lease = DomainLease()
    out = tmp_path / "mp"
    env = {"ROS_DOMAIN_ID": str(lease.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    try:
        visitor = _visitor(dict(os.environ, **env), "plant", "before")
        me = visitor.stdout.readline().strip()
        # the run arms only once every node has the marker (the visitor then offers torque_ref)
        run = Run(out, *ARGS, "--wait-for-publishers", "1", "--domain-id", lease.domain,
                  env=env)
        code = run.finish()
    finally:
        lease.release()
        visitor.kill()  # it may still wait for four readers of a run that has ended
        visitor.communicate(timeout=60)
    summary = json.loads((out / "summary.json").read_text())
    if code == 0:
        assert summary["fault"] is None and summary["foreign_messages"].get("run_end", 0) > 0
        return
    assert code == 1, run.stderr[-3000:]
    fault = summary["fault"]
    assert fault["kind"] == "handshake", fault
    assert fault["message"] == (f"plant could not start: forged by visitor (config_error from "
                                f"/plant (participant {me}))"), fault
