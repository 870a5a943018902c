"""Achieved play rate without a subscriber: recorded span SPAN (s) / wall from 'discovery
settled' to 'played', and play's own line, for the trees in DRIVE_ROS_TREES (colon-separated,
default this checkout). BENCHMARKS.md, Play.

Usage: python tools/bench/play_rate_alone.py BAG SPAN [play options]"""

import os
import subprocess
import sys

from _play import TREES, play_wall, tree_env

bag, span = sys.argv[1], float(sys.argv[2])
rest = sys.argv[3:]
for wt in TREES:
    out = subprocess.run(
        [sys.executable, "-m", "drive_ros.cli", "play", bag, *rest],
        cwd=wt,
        env=tree_env(wt, "93"),
        capture_output=True,
        text=True,
    ).stderr
    wall, line = play_wall(out)
    print(line[:70] if line else "-")
    print(
        f"{wt.split('/')[-1]:10s} load {os.getloadavg()[0]:.1f} {' '.join(rest) or 'all'}: "
        f"wall {wall:.2f} s -> {span / wall:.3f}x"
    )
