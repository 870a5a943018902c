"""Starting a bench graph: node processes, DDS isolation, and the in-process alternative.

Every graph started here keeps DDS discovery on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE``
= ``LOCALHOST``) and runs in a ``ROS_DOMAIN_ID`` of its own, taken with a lock file so that
concurrent runs (parallel tests, sweeps) never see each other. Both are left alone when the user
has set them.
"""
from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from drive_ros.core.stepper import run as run_stepper
from drive_ros.core.topics import graph_roles, topic_table

DOMAIN_RANGE = range(1, 101)


class DomainLease:
    """An exclusive ROS_DOMAIN_ID on this machine, held while the object lives."""

    def __init__(self):
        self.fd = None
        self.domain = None
        lock_dir = Path(tempfile.gettempdir()) / "drive_ros_domains"
        lock_dir.mkdir(exist_ok=True)
        start = os.getpid() % len(DOMAIN_RANGE)
        ids = list(DOMAIN_RANGE)
        for d in ids[start:] + ids[:start]:
            fd = os.open(lock_dir / f"{d}.lock", os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.fd, self.domain = fd, d
            return
        raise RuntimeError("no free ROS_DOMAIN_ID in 1..100")

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def graph_env(domain_id: int | None = None) -> tuple[dict, DomainLease | None]:
    """Environment for the node processes and the lease that keeps its domain id."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RCUTILS_CONSOLE_OUTPUT_FORMAT", "[{severity}] [{name}]: {message}")
    lease = None
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    elif "ROS_DOMAIN_ID" not in env:
        lease = DomainLease()
        env["ROS_DOMAIN_ID"] = str(lease.domain)
    return env, lease


def ros_args(scenario_file: Path, out_dir: Path) -> list[str]:
    return ["--ros-args", "-p", f"scenario_file:={scenario_file}", "-p", "use_sim_time:=true",
            "-p", f"bag_dir:={out_dir / 'bag'}", "-p", f"report_file:={out_dir / 'nodes.json'}"]


def node_commands(sc: dict, scenario_file: Path, out_dir: Path, single_process: bool):
    """Command lines of the graph's processes (same interpreter as this one)."""
    args = ros_args(scenario_file, out_dir)
    roles = list(graph_roles(sc))
    if single_process:
        return [[sys.executable, "-m", "drive_ros.nodes.graph", *roles, *args]]
    return [[sys.executable, "-m", f"drive_ros.nodes.{role}", *args] for role in roles]


def run_graph(sc: dict, scenario_file: Path, out_dir: Path, single_process: bool = False,
              domain_id: int | None = None, log=sys.stderr) -> int:
    """Run the node processes to completion; forwards SIGINT/SIGTERM; returns the worst exit code."""
    env, lease = graph_env(domain_id)
    procs = []
    received = {"signal": None}

    def forward(signum, _frame):
        received["signal"] = signum
        for p in procs:
            if p.poll() is None:
                p.send_signal(signum)

    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for cmd in node_commands(sc, scenario_file, out_dir, single_process):
            procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=log,
                                          start_new_session=True))
        codes = []
        for p in procs:
            while True:
                try:
                    codes.append(p.wait(timeout=0.2))
                    break
                except subprocess.TimeoutExpired:
                    if any(q.poll() not in (None, 0) for q in procs) and received["signal"] is None:
                        # a node died: give the others time to notice (watchdog), then stop them
                        _stop_after(procs, grace=15.0)
        if received["signal"] is not None:
            return 128 + received["signal"]
        return max(abs(c) for c in codes)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if lease is not None:
            lease.release()


def _stop_after(procs, grace: float) -> None:
    deadline = time.monotonic() + grace
    while time.monotonic() < deadline and any(p.poll() is None for p in procs):
        time.sleep(0.1)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)


def run_in_process(sc: dict, bag_dir: Path, progress=None):
    """Run the in-process stepper and write its records to a bag exactly as the recorder would."""
    from drive_ros.bag.cdr import encode
    from drive_ros.bag.recording import open_recording

    topics = topic_table(sc)
    kinds = {t.name: t.kind for t in topics}
    recording = open_recording(bag_dir, topics, margin_ns=0)

    def sink(recs):
        for topic, t_ns, values in recs:
            recording.add(topic, encode(kinds[topic], t_ns, values), t_ns)
        recording.advance(min(t for _, t, _ in recs))

    try:
        bench = run_stepper(sc, sink=sink, progress=progress)
    finally:
        recording.close()
    return bench
