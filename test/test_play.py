"""drive-ros play republishes a bag like `ros2 bag play --clock`: a separate subscriber process
receives every message, byte for byte, in recorded order, with /clock following the stamps."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

from drive_ros.bag.reader import read_raw
from drive_ros.launcher import DomainLease

from conftest import run_cli

SUBSCRIBER = textwrap.dedent("""
    import json, sys, time, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from drive_ros.bag.reader import bag_info, _message_class
    from rosgraph_msgs.msg import Clock
    bag, n_expected, n_clocks, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    rclpy.init()
    node = rclpy.create_node("checker")
    qos = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    got = {}
    clocks = []
    for topic, meta in bag_info(bag)["topics"].items():
        node.create_subscription(_message_class(meta["type"]), topic,
                                 lambda d, t=topic: got.setdefault(t, []).append(d.hex()), qos,
                                 raw=True)
    node.create_subscription(Clock, "/clock",
                             lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), qos)
    t0 = time.monotonic()
    while (sum(map(len, got.values())) < n_expected or len(clocks) < n_clocks) \
            and time.monotonic() - t0 < 120:
        rclpy.spin_once(node, timeout_sec=0.05)
    json.dump({"got": got, "clocks": clocks}, open(out, "w"))
""")


def test_play_republishes_every_message_in_order_with_clock(tmp_path):
    rec = tmp_path / "rec"
    run_cli("run", "fig2_8a_pi_nominal", "--out", rec, "--in-process", "--set", "duration=0.002")
    bag = rec / "bag"
    recorded = list(read_raw(bag))
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        n_clocks = len({log for _, _, log, _, _, _ in recorded})
        sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(bag), str(len(recorded)),
                                str(n_clocks), str(tmp_path / "got.json")], env=env)
        run_cli("play", bag, "--rate", "0", "--wait-for-subscribers", "1", env=env, timeout=180)
        sub.wait(timeout=180)
    finally:
        lease.release()
    result = json.loads((tmp_path / "got.json").read_text())
    expected = {}
    for topic, _, _, _, _, data in recorded:
        expected.setdefault(topic, []).append(data.hex())
    assert result["got"] == expected
    stamps = sorted({log for _, _, log, _, _, _ in recorded})
    assert result["clocks"] == stamps
