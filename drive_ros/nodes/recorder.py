"""Recorder node: raw subscriptions to every topic of the graph, written to a rosbag2 MCAP bag.

Log time of a stamped message is its header stamp (simulated time); of an unstamped one
(``torque_ref``/``speed_ref`` from outside) the latest simulated time seen on ``i_s_abc``.
The bag is closed when every node's end marker says how many messages it published and that many
have arrived, or when markers or messages are still missing after ``end_timeout`` s without any
new message (a node died; then with an error naming the missing roles), or on SIGINT/SIGTERM: in
every case it is a complete, readable bag of what was recorded. Parameter ``bag_dir`` (string):
output directory (must not exist or be empty).
"""
from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path

from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from drive_ros.bag.cdr import TYPE_NAMES, stamp_ns
from drive_ros.bag.recording import open_recording

from .base import PROGRESS_QOS, PROGRESS_TOPIC, BenchNode, spin_nodes
from drive_ros.core.topics import DATA_DEPTH

from .messages import DATA_QOS, MSG_TYPES, REF_QOS, stamp

# Hold messages this many periods of simulated time before writing, so that the interleaving
# of topics on arrival never changes the file (see drive_ros.bag.recording).
SORT_MARGIN_PERIODS = 2000
# Progress report for the plant's back-pressure (drive_ros.nodes.plant.MAX_RECORDER_LAG) on
# PROGRESS_TOPIC, every PROGRESS_EVERY periods: the oldest of the last stamps received on the
# topics published every period.
PROGRESS_EVERY = 100


class RecorderNode(BenchNode):
    role = "recorder"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.bag_dir = self._param("bag_dir", Parameter.Type.STRING, "bag")
        self.end_timeout = self._param("end_timeout", Parameter.Type.DOUBLE, 10.0)
        self.report_file = self._param("report_file", Parameter.Type.STRING, "")
        topics = list(self.topics.values())
        self.recording = open_recording(self.bag_dir, topics, SORT_MARGIN_PERIODS * self.T_s_ns)
        self.received = Counter()
        self.now_ns = 0
        self.end_wait_start = None  # wall time of the last progress while waiting for the end
        self._progress = 0
        for t in topics:
            qos = DATA_QOS if t.stamped else REF_QOS
            self.create_subscription(MSG_TYPES[t.kind], t.name,
                                     lambda data, t=t: self.on_message(t, data), qos, raw=True)
        self.progress_pub = self.create_publisher(ClockMsg, PROGRESS_TOPIC, PROGRESS_QOS)
        self._progress_step = PROGRESS_EVERY * self.T_s_ns
        self._next_progress = 0
        self._progress_sent = -1
        # last stamp received per topic published every period: the progress is their minimum
        self.last_stamp = {t.name: -1 for t in topics
                           if t.stamped and t.rate == "T_s" and t.publisher != "external"}
        self.create_timer(0.05, self.check_complete, clock=self.steady)

    def on_message(self, topic, data: bytes) -> None:
        if self.recording.closed:
            return
        if topic.stamped:
            try:
                t_ns = stamp_ns(data)
            except ValueError as exc:
                self.get_logger().warning(f"malformed message on {topic.name} not recorded: {exc}")
                return
        else:
            t_ns = self.now_ns
        self.recording.add(topic.name, data, t_ns)
        self.received[topic.name] += 1
        if topic.name in self.last_stamp:
            self.last_stamp[topic.name] = t_ns
        if topic.name == "i_s_abc":
            self.now_ns = t_ns
            self.recording.advance(t_ns)
            if t_ns >= self._next_progress:
                self._next_progress = t_ns + self._progress_step
                self.publish_progress()

    def publish_progress(self) -> None:
        """The oldest last stamp of the per-period topics, if it moved (back-pressure)."""
        progress = max(0, min(self.last_stamp.values()))
        if progress != self._progress_sent:
            self._progress_sent = progress
            self.progress_pub.publish(ClockMsg(clock=stamp(progress)))

    def on_run_end(self, role: str) -> None:
        if self.end_wait_start is None:
            self.end_wait_start = time.monotonic()
        self.check_complete()

    def expected(self) -> Counter | None:
        roles = [r for r in self.roles if r != self.role]
        if not all(r in self.ended_roles for r in roles):
            return None
        want = Counter()
        for r in roles:
            for key, value in self.ended_roles[r].items():
                if key.startswith("count/"):
                    want[key[len("count/"):]] += int(value)
        return want

    def check_complete(self) -> None:
        if not self.recording.closed:
            self.publish_progress()  # also when the plant waits and no i_s_abc comes
        if self.recording.closed or self.end_wait_start is None:
            return
        want = self.expected()
        if want is not None and all(self.received[k] >= n for k, n in want.items()):
            self.close_and_end(fault="")
            return
        progress = sum(self.received.values()) + len(self.ended_roles)
        if progress != self._progress:  # still arriving: restart the quiet timer
            self._progress, self.end_wait_start = progress, time.monotonic()
        elif time.monotonic() - self.end_wait_start > self.end_timeout:
            if want is None:
                roles = [r for r in self.roles if r != self.role and r not in self.ended_roles]
                missing = f"end markers of {roles}"
            else:
                missing = {k: n - self.received[k] for k, n in want.items()
                           if self.received[k] < n}
            self.close_and_end(fault=f"{missing} missing after {self.end_timeout} s without "
                                     f"progress; bag closed with what arrived")

    def close_and_end(self, fault: str) -> None:
        self.recording.close()
        if fault:
            self.get_logger().error(fault)
            self.exit_code = 1
        if self.recording.late:
            self.get_logger().warning(f"{self.recording.late} messages arrived later than the "
                                      f"sort margin; bag order not deterministic")
        self.published.update(self.received)
        self.publish_run_end(self.now_ns, {"late": self.recording.late, "fault": fault},
                             level=2 if fault else 0, message=fault)
        self.ended_roles.setdefault(self.role, {"late": str(self.recording.late), "fault": fault,
                                                "_level": 2 if fault else 0, "_message": fault})
        self._end_pub.wait_for_all_acked(Duration(seconds=2.0))
        self.write_report()
        self.done = True

    def write_report(self) -> None:
        """End markers of all roles (counts, faults, compute-time statistics) as JSON."""
        if self.report_file:
            report = {"roles": self.ended_roles, "received": dict(self.received),
                      "late": self.recording.late}
            Path(self.report_file).write_text(json.dumps(report, indent=1, sort_keys=True))

    def draining(self) -> bool:
        """After SIGINT/SIGTERM: True until no message has arrived for 0.3 s."""
        now, total = time.monotonic(), sum(self.received.values())
        if total != getattr(self, "_drain_total", None):
            self._drain_total, self._drain_since = total, now
        return not self.recording.closed and now - self._drain_since < 0.3

    def shutdown(self, interrupted: bool) -> None:
        if not self.recording.closed:
            self.recording.close()
            self.write_report()
            self.get_logger().warning(f"interrupted: bag {self.bag_dir} closed with "
                                      f"{sum(self.received.values())} messages")


def main(args=None) -> None:
    raise SystemExit(spin_nodes([RecorderNode], args))


if __name__ == "__main__":
    main()
