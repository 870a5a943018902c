"""A/B rounds of the in-process bag path: no bag, then two checkouts of drive_ros, interleaved.

Usage: python tools/bench/bag_ab.py NEWTREE OLDTREE ROUNDS [DURATION_S] [--parts]

Each round runs the demo for DURATION_S simulated (default 2.0), each run in a fresh process:
the stepper without a bag (NEWTREE's code), then ``launcher.run_in_process`` with NEWTREE's code
and with OLDTREE's (each as ``PYTHONPATH=TREE``). ``--parts`` adds two runs of NEWTREE's code
that split the bag path's cost: ``marshal`` of the records in batches without a child, and a
``ChildRecording`` whose child discards what it reads. Prints every run (wall and the loop
process's CPU time) and the medians: with / without bag (of the per-round ratios) and the
loop's CPU time per period over the no-bag run's.
"""
from __future__ import annotations

import json
import statistics
import subprocess
import sys
from pathlib import Path

RUN = """
import json, marshal, sys, tempfile, time, types
from pathlib import Path
from drive_ros import launcher, paths
from drive_ros.core import scenario, stepper
what, duration = sys.argv[1], sys.argv[2]
sc = scenario.load(paths.scenario("demo"), [f"duration={duration}"])


class Discard:
    collector = None
    writer = types.SimpleNamespace(flush=lambda: None)

    def add_records(self, recs):
        pass

    def close(self):
        pass

    def abandon(self):
        pass


with tempfile.TemporaryDirectory() as tmp:
    t, c = time.perf_counter(), time.process_time()
    if what == "off":
        bench = stepper.run(sc)
    elif what == "marshal":
        batch = []

        def sink(recs):
            batch.append(recs)
            if len(batch) >= 64:
                marshal.dumps(batch)
                batch.clear()
        bench = stepper.run(sc, sink=sink)
    elif what == "discard":
        from drive_ros.bag.recording import ChildRecording
        rec = ChildRecording(Discard(), Path(tmp) / "stream.npz")
        bench = stepper.run(sc, sink=rec.add_records)
        rec.close()
    else:
        bench = launcher.run_in_process(sc, Path(tmp) / "bag")
    print(json.dumps({"wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c,
                      "periods": bench.k}))
"""


def run(tree: Path, what: str, duration: float) -> dict:
    out = subprocess.run([sys.executable, "-c", RUN, what, repr(duration)], check=True,
                         capture_output=True, text=True, cwd=tree,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tree)})
    return json.loads(out.stdout)


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--parts"]
    new, old, rounds = Path(args[0]).resolve(), Path(args[1]).resolve(), int(args[2])
    duration = float(args[3]) if len(args) > 3 else 2.0
    plan = [("off", new, "off"), ("new", new, "bag"), ("old", old, "bag")]
    if "--parts" in sys.argv:
        plan += [("marshal", new, "marshal"), ("discard", new, "discard")]
    runs: dict[str, list[dict]] = {name: [] for name, _, _ in plan}
    for r in range(rounds):
        for name, tree, what in plan:
            res = run(tree, what, duration)
            runs[name].append(res)
            print(f"round {r + 1} {name:8s} wall {res['wall_s']:.3f} s cpu {res['cpu_s']:.3f} s",
                  flush=True)
    off = runs["off"]
    periods = off[0]["periods"]
    for name, rs in runs.items():
        ratio = statistics.median(o["wall_s"] / x["wall_s"] for o, x in zip(off, rs))
        extra = statistics.median((x["cpu_s"] - o["cpu_s"]) / periods * 1e6
                                  for o, x in zip(off, rs))
        print(f"{name:8s} wall median {statistics.median(x['wall_s'] for x in rs):.3f} s, "
              f"with / without bag {ratio:.3f}, loop CPU over no bag {extra:.2f} us per period")


if __name__ == "__main__":
    main()
