"""The graph's hot path (issue 25 item 2): what replaced per-period Python work must behave as
what it replaced. The bags themselves: test_graph.py (graph = in-process, byte for byte)."""
import os
import pstats
import signal
import subprocess
import sys
import textwrap

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from drive_ros.launcher import graph_env
from drive_ros.nodes import base
from drive_ros.nodes.messages import clock_cdr, stamp

from conftest import REPO


@pytest.mark.parametrize("t_ns", [0, 62_500, 999_999_999, 1_000_000_000, 3 * 10**12 + 7])
def test_clock_bytes_are_what_rclpy_serializes(t_ns):
    assert clock_cdr(t_ns) == serialize_message(Clock(clock=stamp(t_ns)))


# A node that keeps its executor busy for ever (it answers each of its own messages) and ends
# on a signal: spin_nodes must see the signal although the executor never runs out of work.
BUSY_NODE = textwrap.dedent("""
    import sys
    from rclpy.node import Node
    from std_msgs.msg import Float64
    from drive_ros.nodes.base import spin_nodes
    from drive_ros.nodes.messages import DATA_QOS

    class Busy(Node):
        def __init__(self):
            super().__init__("busy")
            self.done, self.exit_code, self.n, self.kicked = False, 0, 0, False
            self.pub = self.create_publisher(Float64, "busy", DATA_QOS)
            self.create_subscription(Float64, "busy", self.on_message, DATA_QOS, raw=True)
            self.create_timer(0.05, self.kick)

        def kick(self):
            if not self.kicked and self.pub.get_subscription_count():
                self.kicked = True
                self.pub.publish(Float64(data=0.0))

        def on_message(self, data):
            self.n += 1
            if self.n == 2000:
                print("busy", flush=True)
            self.pub.publish(data)

        def request_stop(self, reason, fault=False):
            self.done = True

        def shutdown(self, interrupted):
            print("stopped after", self.n, flush=True)

    sys.exit(spin_nodes([Busy], ["busy"]))
""")


def test_a_signal_ends_a_process_whose_executor_is_always_busy():
    env, lease = graph_env()
    try:
        proc = subprocess.Popen([sys.executable, "-c", BUSY_NODE], cwd=REPO, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == "busy", proc.stderr.read()
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        if lease is not None:
            lease.release()
    assert proc.returncode == 128 + signal.SIGINT, err
    assert out.startswith("stopped after ") and int(out.split()[-1]) >= 2000


def test_profiled_dumps_a_profile_only_when_asked(tmp_path, monkeypatch):
    def work(n):
        return sum(range(n))

    monkeypatch.delenv(base.PROFILE_ENV, raising=False)
    assert base.profiled("plant", work, 10) == 45
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setenv(base.PROFILE_ENV, str(tmp_path))
    assert base.profiled("plant+recorder", work, 10) == 45
    (dump,) = tmp_path.iterdir()
    assert dump.name == f"plant+recorder-{os.getpid()}.prof"
    names = {name for _, _, name in pstats.Stats(str(dump)).stats}
    assert "work" in names


def test_graph_profile_counts_messages_per_period_from_two_runs(tmp_path):
    """benchmark.graph_profile's arithmetic: (long run - short run) / periods between them."""
    import cProfile

    from builtin_interfaces.msg import Time

    from drive_ros import benchmark

    def period():
        return [Time(sec=1), Time(sec=2), Time(sec=3)]  # three messages per "period"

    dumps = []
    for periods in (10, 30):
        prof = cProfile.Profile()
        prof.runcall(lambda n=periods: [period() for _ in range(n)])
        prof.dump_stats(tmp_path / f"{periods}.prof")
        dumps.append(benchmark._profile_counts(tmp_path / f"{periods}.prof"))
    assert dumps[1]["messages"] - dumps[0]["messages"] == 60
    r = benchmark._per_period(dumps[1], dumps[0], 20)
    assert r["messages_constructed"] == 3 and r["publish_calls"] == 0
    assert r["calls_of"][f"test_graph_loop.py:{period.__code__.co_firstlineno}(period)"] == 1
    assert r["executor_events"] == 0  # nothing ran under an executor's spin
