"""Achieved play rate without a subscriber: recorded span SPAN (s) / wall from 'discovery
settled' to 'played', and play's own line, for the trees in DRIVE_ROS_TREES (colon-separated,
default this checkout). BENCHMARKS.md, Play.

Usage: python tools/bench/play_rate_alone.py BAG SPAN [play options]"""

import os, re, subprocess, sys

HERE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TREES = os.environ.get("DRIVE_ROS_TREES", HERE).split(":")
bag, span = sys.argv[1], float(sys.argv[2])
rest = sys.argv[3:]
for wt in TREES:
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "93"),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONPATH=wt,
    )
    out = subprocess.run(
        [sys.executable, "-m", "drive_ros.cli", "play", bag, *rest],
        cwd=wt,
        env=env,
        capture_output=True,
        text=True,
    ).stderr
    ts = {
        k: float(re.search(r"\[(\d+\.\d+)\] \[player\]: " + k, out).group(1))
        for k in ("discovery settled", "played")
    }
    wall = ts["played"] - ts["discovery settled"]
    m = re.search(r"play: .*", out)
    print(m.group(0)[:70] if m else "-")
    print(
        f"{wt.split('/')[-1]:10s} load {os.getloadavg()[0]:.1f} {' '.join(rest) or 'all'}: "
        f"wall {wall:.2f} s -> {span / wall:.3f}x"
    )
