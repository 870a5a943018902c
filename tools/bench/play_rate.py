"""Achieved play rate (recorded span / wall from 'discovery settled' to 'played') of the trees
in DRIVE_ROS_TREES (colon-separated, default this checkout), interleaved, with a raw reliable
subscriber process on the played topics (what a user watches). BENCHMARKS.md, Play.

Usage: python tools/bench/play_rate.py BAG ROUNDS [TOPIC ...]"""

import json, os, re, subprocess, sys, textwrap

from _play import TREES, play_wall, tree_env

SUB = textwrap.dedent("""
    import sys, json, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from drive_ros.bag.reader import message_class
    topics = json.loads(sys.argv[1]); rclpy.init(); node = rclpy.create_node("watch")
    got = [0]
    def cb(d): got[0] += 1
    for t, ty in topics.items():
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(message_class(ty), t, cb, qos, raw=True)
    print("ready", flush=True)
    import time
    last = [got[0], time.monotonic()]
    while got[0] < int(sys.argv[2]) and (got[0] == 0 or time.monotonic() - last[1] < 10):
        rclpy.spin_once(node, timeout_sec=0.1)
        if got[0] != last[0]:
            last[:] = [got[0], time.monotonic()]
    print(got[0], flush=True)  # all, or what came before 10 s without a message
""")
from drive_ros.bag.reader import BagReader

bag, rounds, topics = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
b = BagReader(bag)
span = (b.end_ns - b.start_ns) / 1e9
sel = {t: m.type for t, m in b.topics.items() if (not topics or t in topics) and m.message_count}
n = sum(b.topics[t].message_count for t in sel)
for r in range(rounds):
    for wt in TREES:
        env = tree_env(wt, "94")
        sub = subprocess.Popen(
            [sys.executable, "-c", SUB, json.dumps(sel), str(n)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert sub.stdout.readline().strip() == "ready"
        extra = ["--topics", *topics] if topics else []
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "drive_ros.cli",
                "play",
                bag,
                *extra,
                "--wait-for-subscribers",
                str(len(sel)),
            ],
            cwd=wt,
            env=env,
            capture_output=True,
            text=True,
        ).stderr
        got = sub.communicate(timeout=300)[0].strip()
        wall, line = play_wall(out)
        m = re.search(r"play: (\S+) of the recorded", line or "")
        print(
            f"{wt.split('/')[-1]:10s} load {os.getloadavg()[0]:4.1f} {len(sel)} topics: "
            f"wall {wall:5.2f} s -> {span / wall:.3f}x"
            f" (own line: {m.group(1) if m else '-'}; subscriber got {got} of {n})",
            flush=True,
        )
