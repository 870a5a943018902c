"""`drive-ros play --clock-from-drive` into a running drive: each recorded reference is published
once the drive's /clock reaches its log time, so the drive receives it at or after its recorded
period, never before, in order and byte for byte; how late is measured (printed with -s) and
bounded generously (a loaded machine delays the player's reaction, never makes it early)."""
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

from conftest import CLI, REPO, run_cli
from test_faults import T, Run

AT_S = [0.05, 0.1, 0.15, 0.2, 0.25]  # s (simulated): when the source run gets its references
VALUES = [2.0, 1.5, -0.5, 1.0, 3.0]  # N·m
SETS = ["--set", "references.torque=0", "--set", "load.speed_rpm=0"]
LATE_MAX = 0.5  # s (simulated): the bound on how late a reference may land (generous)

# Publishes VALUES on /torque_ref when the run's /clock reaches AT_S (after its subscriber has
# matched): the source run, whose bag records them at those simulated times.
SENDER = textwrap.dedent("""
    import json, sys, time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    at_ns, values = [round(t * 1e9) for t in json.loads(sys.argv[1])], json.loads(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("sender")
    pub = node.create_publisher(Float64, "/torque_ref", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE))
    clock = [-1]
    node.create_subscription(Clock, "/clock", lambda m: clock.append(
        m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    print("ready", flush=True)
    t0 = time.monotonic()
    for t, v in zip(at_ns, values):
        while (clock[-1] < t or pub.get_subscription_count() < 1) and time.monotonic() - t0 < 300:
            rclpy.spin_once(node, timeout_sec=0.005)
        pub.publish(Float64(data=v))
    pub.wait_for_all_acked()
    node.destroy_node()
    rclpy.shutdown()
""")


def _torque_refs(bag) -> list[tuple[int, bytes]]:
    return [(m.log_ns, m.data) for m in read_raw(bag) if m.topic.endswith("/torque_ref")]


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """The bag of a graph run that got VALUES at AT_S from another process."""
    out = tmp_path_factory.mktemp("source") / "run"
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        sender = subprocess.Popen([sys.executable, "-c", SENDER, json.dumps(AT_S),
                                   json.dumps(VALUES)], env=env, stdout=subprocess.PIPE, text=True)
        assert sender.stdout.readline().strip() == "ready"
        run_cli("run", "demo", "--out", out, "--set", "duration=0.3", *SETS, "--domain-id",
                lease.domain, "--wait-for-publishers", 1, env=env, timeout=600)
        assert sender.wait(timeout=120) == 0
    finally:
        lease.release()
    refs = _torque_refs(out / "bag")
    assert len(refs) == len(VALUES)
    return out / "bag", refs


@pytest.mark.parametrize("factor", ["1", None], ids=["real-time", "full-speed"])
def test_references_land_once_the_drive_reaches_their_log_time(source, tmp_path, factor):
    """The player starts first and waits for the drive's subscription; the drive (until
    stopped) waits for the player's publisher. Each reference lands at or after its recorded
    period, never before, within LATE_MAX."""
    bag, recorded = source
    lease = DomainLease()
    out = tmp_path / "target"
    try:
        env = {"ROS_DOMAIN_ID": str(lease.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        player = subprocess.Popen([*CLI, "play", str(bag), "--topics", "/torque_ref",
                                   "--clock-from-drive", "--wait-for-subscribers", "1"],
                                  cwd=REPO, env=dict(os.environ, **env), text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        run = Run(out, "--until-stopped", "--wait-for-publishers", "1", "--domain-id",
                  lease.domain, *SETS, *(["--real-time-factor", factor] if factor else []),
                  env=env)
        log = player.communicate(timeout=300)[0]  # the handshake: every reference published
        assert player.returncode == 0, log
        assert f"played {len(VALUES)} messages" in log, log
        run.proc.send_signal(signal.SIGINT)
        assert run.finish() == 128 + signal.SIGINT, run.stderr[-3000:]
    finally:
        lease.release()
    landed = _torque_refs(out / "bag")
    assert [d for _, d in landed] == [d for _, d in recorded]  # each once, in order
    late = [(t1 - t0) / T for (t0, _), (t1, _) in zip(recorded, landed)]
    print(f"\n--real-time-factor {factor or 'none'}: late by {late} periods")
    assert min(late) >= 0, late  # never before the drive's time reached its log time
    assert max(late) <= LATE_MAX * 1e9 / T, late


@pytest.mark.parametrize("option, word", [(["--clock"], "/clock"),
                                          (["--clock-topics-all"], "/clock"),
                                          (["--loop"], "loop")])
def test_clock_from_drive_refuses_a_clock_of_its_own_and_a_loop(tmp_path, option, word):
    """Following the drive's /clock and publishing one, or looping: exit 2, one line."""
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "r", "--set", "duration=0.002")
    proc = run_cli("play", tmp_path / "r" / "bag", "--clock-from-drive", *option, check=False,
                   timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "clock_from_drive" in lines[0] and word in lines[0], lines
