"""A/B rounds of a graph mode: two checkouts of drive_ros and the bare chain, interleaved.

Usage: python tools/bench/graph_ab.py NEWTREE OLDTREE ROUNDS [single-process|multi-process]

Each round runs the demo for 0.1 s simulated with NEWTREE's code, then OLDTREE's (each as
``PYTHONPATH=TREE``, through ``benchmark.run_once``), then the bare chain of the same mode
(``benchmark.run_bare_chain``, NEWTREE's code). Prints every round and the medians: periods/s,
each tree over the bare chain and new over old (medians of the per-round ratios).
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

RUN = """
import json, sys
from pathlib import Path
from drive_ros import benchmark, paths
what, mode, work = sys.argv[1:4]
demo = paths.scenario("demo")
rate = (benchmark.run_bare_chain(mode == "single-process", demo, 1600) if what == "bare" else
        benchmark.run_once(mode, demo, 0.1, Path(work))["loop_periods_per_second"])
print(json.dumps(rate))
"""


def one(tree: str, what: str, mode: str, work: Path) -> float:
    work.mkdir()
    proc = subprocess.run([sys.executable, "-c", RUN, what, mode, str(work)], cwd=tree,
                          env=dict(os.environ, PYTHONPATH=tree), capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"{what} ({tree}) failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    new, old, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
    mode = sys.argv[4] if len(sys.argv) > 4 else "single-process"
    work = Path(tempfile.mkdtemp(prefix="graph-ab-"))
    runs = {"new": [], "old": [], "bare": []}
    for r in range(rounds):
        for what, tree in (("new", new), ("old", old), ("bare", new)):
            runs[what].append(one(tree, "bare" if what == "bare" else "graph", mode,
                                  work / f"{what}-{r}"))
        print(r, {k: round(v[-1]) for k, v in runs.items()},
              f"load {os.getloadavg()[0]:.2f}", flush=True)
    for what, v in runs.items():
        print(f"{what}: median {statistics.median(v):.0f} periods/s ({', '.join(f'{x:.0f}' for x in v)})")
    for a, b in (("new", "bare"), ("old", "bare"), ("new", "old")):
        ratio = statistics.median(x / y for x, y in zip(runs[a], runs[b]))
        print(f"{a} / {b}: {ratio:.3f}")


if __name__ == "__main__":
    main()
