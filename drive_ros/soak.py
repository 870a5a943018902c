"""Soak benchmark: the multi-process graph at 16 kHz for minutes, watched from outside.

``python -m drive_ros.soak [--minutes 10] [--scenario demo] [--out out/soak] [--sample 5]``

The demo (T_s = 62.5 µs) runs with a duration far beyond the wall time, one process per node, in
its own ROS_DOMAIN_ID. Every ``--sample`` s the RSS of each node process is read from
``/proc/<pid>/status``; after ``--minutes`` the graph is stopped with SIGINT (the recorder closes
its bag) and the bag is read back. Printed and written to ``<out>/soak.json``:

* ``rss_mb``: per role, RSS at the first sample, after the warm-up (from the graph's first
  period, min(60 s, a quarter of the run) more), at the end, the growth after the warm-up and its
  slope (least squares, MB/min);
* ``missed_periods``: per loop topic, how many periods from 0 to the last complete period have no
  message (and duplicates); plus warnings about ignored commands or late messages in the logs;
* ``bag``: bytes, messages, simulated seconds, bytes per simulated second;
* ``loop``: periods, wall seconds from the first period, periods per second, real-time factor.

A benchmark, not a test: these machines are shared and swing ±30 %.
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

from drive_ros.core.model import Scenario
from drive_ros import paths
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.bench import DEADBEAT_SIGNALS, MPC_SIGNALS, period_ns
from drive_ros.core.topics import graph_roles, topic_table
from drive_ros.launcher import graph_env, node_commands

SOAK_DURATION = 3600.0  # s simulated: never reached, the soak stops the graph itself


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _slope_per_min(ts: list[float], ys: list[float]) -> float | None:
    if len(ts) < 2:
        return None
    n = len(ts)
    mt, my = sum(ts) / n, sum(ys) / n
    den = sum((t - mt) ** 2 for t in ts)
    return None if den == 0 else 60.0 * sum((t - mt) * (y - my) for t, y in zip(ts, ys)) / den


def rss_report(samples: dict[str, list[tuple[float, float]]], t_warm: float) -> dict:
    out = {}
    for role, rows in samples.items():
        if not rows:
            continue
        warm = [r for r in rows if r[0] >= t_warm] or rows[-1:]
        out[role] = {"start": round(rows[0][1], 2), "after_warmup": round(warm[0][1], 2),
                     "end": round(rows[-1][1], 2), "max": round(max(r[1] for r in rows), 2),
                     "growth_after_warmup": round(rows[-1][1] - warm[0][1], 2),
                     "slope_mb_per_min": _round(_slope_per_min([r[0] for r in warm],
                                                               [r[1] for r in warm]), 3)}
    return out


def _round(v, n):
    return None if v is None else round(v, n)


def missed_periods(bag_dir: Path, sc: Scenario) -> dict:
    """Per loop topic: periods without a message between 0 and the last complete period, the
    last period that every loop topic that has messages reached. A loop topic without any
    message misses all of them (``last_complete_period`` + 1)."""
    from drive_ros.bag.reader import read_raw

    T = period_ns(sc)
    stamps: dict[str, Counter] = {}
    n_msgs = 0
    for topic, _, log_time, _, _, _ in read_raw(bag_dir):
        n_msgs += 1  # the bag's names are fully qualified (/ns/i_s_abc); the table's are not
        stamps.setdefault(topic.rsplit("/", 1)[-1], Counter())[log_time] += 1
    loop = [t for t in topic_table(sc)
            if t.stamped and t.rate == "T_s" and t.publisher != "external"]
    # stamp offset in periods: commands and the controller's predictions are stamped t_k+1
    shifted = {topic: off for topic, off in [*DEADBEAT_SIGNALS.values(), *MPC_SIGNALS.values()]}
    offsets = {t.name: 1 if t.name.endswith("_cmd") else shifted.get(t.name, 0) for t in loop}
    # the last period every loop topic reached (messages in flight at the stop do not count)
    last = min((max(stamps[t.name]) // T - offsets[t.name] for t in loop if t.name in stamps),
               default=-1)
    report = {}
    for t in loop:
        c = stamps.get(t.name, Counter())
        first = offsets[t.name]
        want = range(first, last + first + 1)
        report[t.name] = {"missing": sum(1 for k in want if c.get(k * T, 0) == 0),
                          "duplicates": sum(v - 1 for v in c.values() if v > 1)}
    return {"last_complete_period": last, "messages": n_msgs, "per_topic": report,
            "total_missing": sum(r["missing"] for r in report.values())}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="wall-clock minutes (default 10)")
    ap.add_argument("--scenario", default="demo", help="scenario name or file (default demo)")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", default=[])
    ap.add_argument("--out", default="out/soak")
    ap.add_argument("--sample", type=float, default=5.0, help="RSS sampling interval (s)")
    a = ap.parse_args(argv)
    sc = scenario_mod.load(paths.scenario(a.scenario), [f"duration={SOAK_DURATION}", *a.set])
    out = Path(a.out)
    if out.exists():
        subprocess.run(["rm", "-rf", str(out)], check=True)
    out.mkdir(parents=True)
    scenario_file = out / "scenario.yaml"
    scenario_file.write_text(scenario_mod.dump(sc))
    env, lease = graph_env()
    roles = list(graph_roles(sc))
    logs = {r: open(out / f"{r}.log", "w") for r in roles}
    procs = {}
    samples: dict[str, list[tuple[float, float]]] = {r: [] for r in roles}
    print(f"drive_ros.soak: {sc.name} at {1 / sc.T_s:.0f} Hz for {a.minutes:g} min, "
          f"{len(roles)} node processes -> {out}", file=sys.stderr)
    try:
        for role, cmd in zip(roles, node_commands(sc, scenario_file, out, single_process=False)):
            procs[role] = subprocess.Popen(cmd, env=env, stdout=logs[role],
                                           stderr=subprocess.STDOUT, start_new_session=True)
        t_start = time.monotonic()
        t_ready = None
        end = t_start + 60.0 * a.minutes
        next_sample = t_start
        while time.monotonic() < end:
            dead = {r: p.poll() for r, p in procs.items() if p.poll() is not None}
            if dead:
                raise RuntimeError(f"node processes ended early: {dead} (logs in {out})")
            now = time.monotonic()
            if t_ready is None and "graph ready" in (out / "plant.log").read_text():
                t_ready = now
            if now >= next_sample:
                for role, p in procs.items():
                    v = rss_mb(p.pid)
                    if v is not None:
                        samples[role].append((now - t_start, v))
                next_sample += a.sample
            time.sleep(0.2)
        t_stop = time.monotonic()
        t0_loop = t_ready if t_ready is not None else t_start
        t_warm = t0_loop - t_start + min(60.0, 0.25 * (t_stop - t0_loop))
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        codes = {r: p.wait(timeout=120) for r, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        for f in logs.values():
            f.close()
        if lease is not None:
            lease.release()
    bag = out / "bag"
    miss = missed_periods(bag, sc)
    periods = miss["last_complete_period"] + 1
    sim_s = periods * sc.T_s
    size = sum(f.stat().st_size for f in bag.iterdir())
    text = "".join((out / f"{r}.log").read_text() for r in roles)
    loop_s = t_stop - (t_ready if t_ready is not None else t_start)
    report = {
        "scenario": sc.name, "rate_hz": 1 / sc.T_s, "minutes": a.minutes,
        "roles": roles, "exit_codes_after_sigint": codes,
        "bag_closed": (bag / "metadata.yaml").exists(),
        "loop": {"periods": periods, "wall_s": round(loop_s, 1),
                 "periods_per_second": round(periods / loop_s, 1) if loop_s > 0 else None,
                 "real_time_factor": round(sim_s / loop_s, 4) if loop_s > 0 else None},
        "warmup_ends_s": round(t_warm, 1),
        "rss_mb": rss_report(samples, t_warm),
        "missed_periods": {"total": miss["total_missing"],
                           "per_topic": {k: v["missing"] for k, v in miss["per_topic"].items()},
                           "duplicates": sum(v["duplicates"] for v in miss["per_topic"].values()),
                           "ignored_commands_logged": text.count("ignored (expected"),
                           "late_messages_logged": text.count("later than the sort margin")},
        "bag": {"bytes": size, "messages": miss["messages"], "simulated_s": round(sim_s, 4),
                "bytes_per_simulated_s": round(size / sim_s) if sim_s > 0 else None},
        "rss_samples": {r: [[round(t, 1), round(v, 2)] for t, v in rows]
                        for r, rows in samples.items()},
    }
    (out / "soak.json").write_text(json.dumps(report, indent=2))
    print(json.dumps({k: v for k, v in report.items() if k != "rss_samples"}, indent=2))


if __name__ == "__main__":
    main()
