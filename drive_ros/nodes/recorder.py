"""Recorder node: raw subscriptions to every topic of the graph, written to a rosbag2 MCAP bag.

Topic names in the bag are fully qualified (``/drive0/i_s_abc`` under a namespace). Log time is
the header stamp (simulated time). An external reference (``torque_ref``/``speed_ref``) is not
subscribed here: the role that applies it republishes each message on its relay topic, stamped
with the period it applies from, and the bag gets it under its own name with that log time —
so a ``ros2 topic pub --once``, which waits for one subscriber only, is recorded as applied.

Writing is incremental (README, "Crash-safe recording"): a message is written once every
per-period topic has arrived up to ``HOLD`` periods past its stamp (the watermark), in (stamp,
topic) order whatever the arrival order, and chunks are completed every ``CHUNK`` periods, so a
killed recorder leaves all but the last moments of the run readable. The bag is closed when
every node's end marker says how many messages it published and that many have arrived, or
when markers or messages are still missing after ``end_timeout`` s without any new message (a
node died; then with an error naming what is missing), or after a second signal. A role played by
a node of the user's own (``controller.external``) sends no end marker: its topics are complete
when they have arrived up to the stamp of the last command the plant applied (``t_command_ns``),
and its messages are brought into canonical CDR before they are written. Parameter
``bag_dir`` (string): output directory (must not exist or be empty); a relative one lies below
the node's namespace (``drive0/<bag_dir>`` for ``/drive0``); the bag directory gets the run's
validated scenario as ``scenario.yaml`` when it is made.
"""
from __future__ import annotations

import errno
import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock as ClockMsg

from drive_ros.bag.cdr import TYPE_NAMES, decode, encode, stamp_ns
from drive_ros.bag.recording import open_recording, recording_bounds
from drive_ros.bag.schemas import canonical_cdr
from drive_ros.core.summary import STREAM_FILE, StreamSummary

from drive_ros.launcher import PROTECTION_RANGE, write_scenario

from .base import (PROGRESS_QOS, PROGRESS_TOPIC, BenchNode, ConfigError, Param, node_main,
                   subscribe_with_sender)
from .messages import DATA_QOS, MSG_TYPES, clock_cdr

# s (wall) the recorder waits for the others to acknowledge its end marker before it exits; a
# dead node's reader stays matched (and never acknowledges) until its DDS lease expires
END_ACK_WAIT = 5.0


class RecorderNode(BenchNode):
    role = "recorder"
    NODE_PARAMS = (
        Param("bag_dir", "bag", "bag directory to create (must not exist or be empty); a "
              "relative path lies below the namespace"),
        Param("end_timeout", 10.0, "wall-clock time without progress after which the recorder "
              "closes the bag with what arrived (may be set until the run is armed)", "s",
              PROTECTION_RANGE, read_only=False),
        Param("report_file", "", "JSON file for the end markers of all roles (empty: none)"),
    )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.end_timeout = self.params["end_timeout"]
        self.report_file = self.params["report_file"]
        ns = self.get_namespace().strip("/")
        bag = Path(self.params["bag_dir"])
        self.bag_dir = bag if bag.is_absolute() or not ns else Path(ns) / bag
        self.bounds = recording_bounds(self.T_s_ns)
        topics = [t for t in self.topics.values() if not t.relay_of]
        self.fq = {t.name: self.resolve_topic_name(t.name) for t in self.topics.values()}
        try:
            self.summary = StreamSummary(self.sc)  # summary.json's columns, as written
            self.recording = open_recording(self.bag_dir, topics, self.bounds.hold * self.T_s_ns,
                                            self.T_s_ns, names=self.fq, collector=self.summary)
            write_scenario(self.bag_dir, self.sc)  # the bag carries its validated scenario
        except OSError as exc:  # the bag directory exists, or cannot be written
            self._tell_config_error(str(exc))
            raise ConfigError(str(exc)) from None
        self.received = Counter()
        self.disk_error = ""
        self.end_wait_start = None  # wall time of the last progress while waiting for the end
        self._progress = 0
        self.progress_pub = self.create_publisher(ClockMsg, PROGRESS_TOPIC, PROGRESS_QOS)
        self._progress_sent = -1
        # per-period topics: (their next stamp - 1 after the last one received) is how far
        # they are complete; the watermark is the least of them
        self.complete_to = {t.name: -1 for t in self.topics.values()
                            if t.publisher != "external" and t.rate == "T_s"}
        self.watermark = -1
        self._last_data_wall = time.monotonic()
        for t in self.topics.values():
            if t.publisher != "external":
                self.watch_external(t, subscribe_with_sender(
                    self, MSG_TYPES[t.kind], t.name, self.receiver(t), DATA_QOS, raw=True))
        self.create_timer(0.05, self.check_complete, clock=self.steady)

    def receiver(self, topic) -> Callable[[bytes, bytes], None]:
        """The raw callback of ``topic``: the message, if from the run's publisher of the topic,
        goes into the recording as it came (the bench's own canonical CDR) or as ``converted``;
        the watermark advances."""
        recording, add, received, complete_to = (self.recording, self.recording.add,
                                                 self.received, self.complete_to)
        of, role, topic_name = self.roster.of, topic.publisher, topic.name
        as_is = not topic.relay_of and role not in self.external
        step = self.bounds.progress_every * self.T_s_ns
        monotonic = time.monotonic

        def on_message(data: bytes, sender: bytes) -> None:
            if recording.closed or (of.get(role) != sender
                                    and not self.accept(topic_name, role, sender)):
                return
            try:
                name, t_ns, data = ((topic_name, stamp_ns(data), data) if as_is
                                    else self.converted(topic, data))
            except ValueError as exc:
                self.get_logger().warning(f"malformed message on {topic_name} not recorded: "
                                          f"{exc}")
                return
            received[topic_name] += 1
            self._last_data_wall = monotonic()
            try:
                add(name, data, t_ns)
                if t_ns > complete_to.get(topic_name, t_ns):
                    complete_to[topic_name] = t_ns
                    mark = min(complete_to.values())
                    if mark >= self.watermark + step:
                        self.watermark = mark
                        recording.advance(mark)
                        self.publish_progress()
            except OSError as exc:
                self.on_disk_error(exc)
        return on_message

    def converted(self, topic, data: bytes) -> tuple[str, int, bytes]:
        """(name in the bag, stamp, canonical CDR) of a message that is not recorded as it came:
        an external reference as applied is recorded under its own name; an external role's
        message, serialized by another library, in canonical form. ValueError if malformed."""
        if topic.relay_of:
            t_ns, (value, _, _) = decode("vec3", data)
            return topic.relay_of, t_ns, encode("scalar", 0, (value,))
        return topic.name, stamp_ns(data), canonical_cdr(TYPE_NAMES[topic.kind], data)

    def check_liveness(self) -> None:
        """A wall-clock check outside the plant's own loop: while the run goes on, no period for
        longer than the plant's watchdog could take (2 command_timeout + 1 s) means the plant
        stopped making progress (stuck, stopped, or computing without end): a fault."""
        limit = 2.0 * self.command_timeout + 1.0
        idle = time.monotonic() - self._last_data_wall
        if self.is_armed and self.end_wait_start is None and idle > limit:
            text = (f"plant made no progress for {idle:.3g} s (last period t = "
                    f"{max(0, self.watermark) * 1e-9:.6g} s): liveness fault; bag closed with "
                    f"what arrived")
            self.request_stop("plant made no progress")
            self.close_and_end(text)

    def on_disk_error(self, exc: OSError) -> None:
        """The bag cannot be written (disk full, I/O error): stop the run, report how far the
        bag is readable, exit 1."""
        cause = "disk full" if exc.errno == errno.ENOSPC else f"cannot write the bag: {exc}"
        upto = self.recording.flushed_until
        self.disk_error = (f"{cause}; bag {self.bag_dir} readable up to t = {upto * 1e-9:.6g} s "
                           f"(its last complete chunk)")
        self.get_logger().error(self.disk_error)
        self.recording.abandon()
        self.request_stop("disk full" if exc.errno == errno.ENOSPC else "bag write error")
        self.close_and_end(self.disk_error)

    def unmatched_topics(self) -> list[str]:
        """The progress topic too, until the plant's back-pressure reads it: a plant that saw
        no progress would wait for the recorder from its first periods on (seen once under
        load: that one endpoint matched more than 10 s after the others, a watchdog fault)."""
        late = ("plant" in self.roles and self.progress_pub.get_subscription_count() < 1)
        return super().unmatched_topics() + ([PROGRESS_TOPIC] if late else [])

    def publish_progress(self) -> None:
        """The watermark, if it moved (back-pressure for the plant)."""
        if self.watermark != self._progress_sent:
            self._progress_sent = self.watermark
            self.progress_pub.publish(clock_cdr(max(0, self.watermark)))

    def on_run_end(self, role: str) -> None:
        info = self.ended_roles[role]
        if info.get("ended_by") == "handshake":  # the run cannot start: close the empty bag
            self.close_and_end(f"{role}: {info.get('_message', '')}")
            return
        if self.end_wait_start is None:
            self.end_wait_start = time.monotonic()
        self.check_complete()

    def expected(self) -> Counter | None:
        """Messages to wait for per topic, from the end markers (None: some still missing).
        An external role's topics: the periods missing up to the plant's last command."""
        roles = [r for r in self.roles if r != self.role and r not in self.external]
        if not all(r in self.ended_roles for r in roles):
            return None
        want = Counter()
        for r in roles:
            for key, value in self.ended_roles[r].items():
                if key.startswith("count/"):
                    want[key[len("count/"):]] += int(value)
        t_command = int(self.ended_roles["plant"].get("t_command_ns", "-1"))
        for t in self.topics.values():
            if t.publisher in self.external:
                behind = max(0, (t_command - self.complete_to[t.name]) // self.T_s_ns)
                want[t.name] = self.received[t.name] + behind
        return want

    def on_armed(self) -> None:
        self._last_data_wall = time.monotonic()

    def check_complete(self) -> None:
        if not self.recording.closed:
            self.publish_progress()
            self.check_liveness()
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

    def record_parameter_changes(self) -> None:
        """The accepted parameter changes of every role (``param/<name>`` of the end markers) go
        into the bag's ``custom_data`` as ``parameter/<role>/<name>``: value and caller. Without
        changes the bag is unchanged."""
        if self.recording.closed:  # abandoned (disk error)
            return
        roles = {**self.ended_roles, self.role: self.audit.end_values()}
        for role, values in sorted(roles.items()):
            for key, text in sorted(values.items()):
                if key.startswith("param/"):
                    self.recording.writer.set_custom_data(f"parameter/{role}/{key[6:]}", text)

    def close_and_end(self, fault: str) -> None:
        try:
            self.record_parameter_changes()
            self.recording.close()
        except OSError as exc:
            fault = fault or f"cannot close the bag: {exc}"
        if fault:
            self.get_logger().error(fault)
            self.exit_code = 1
        if self.recording.late:
            self.get_logger().warning(f"{self.recording.late} messages arrived later than the "
                                      f"sort margin; bag order not deterministic")
        self.published.update(self.received)
        values = {"late": self.recording.late, "fault": fault}
        self.publish_run_end(self.watermark, values, level=2 if fault else 0, message=fault)
        self.ended_roles.setdefault(self.role, {**{k: str(v) for k, v in values.items()},
                                                "_level": 2 if fault else 0, "_message": fault})
        # the others end on this marker: it must reach them before this process exits (at
        # once, node_main); on a quiet machine it is acknowledged within milliseconds
        self._end_pub.wait_for_all_acked(Duration(seconds=END_ACK_WAIT))
        self.write_report()
        self.done = True

    def write_report(self) -> None:
        """End markers of all roles (counts, faults, compute-time statistics) as JSON, and beside
        it the columns of summary.json (``drive_ros.core.summary.StreamSummary``)."""
        if self.report_file:
            report = {"roles": self.ended_roles, "received": dict(self.received),
                      "late": self.recording.late, "foreign": dict(self.foreign)}
            try:
                Path(self.report_file).write_text(json.dumps(report, indent=1, sort_keys=True))
                self.summary.save(Path(self.report_file).with_name(STREAM_FILE))
            except OSError as exc:
                self.get_logger().error(f"cannot write {self.report_file}: {exc}")

    def request_stop(self, reason: str, fault: bool = False) -> None:
        super().request_stop(reason, fault)
        if self.end_wait_start is None:
            self.end_wait_start = time.monotonic()  # the quiet timer runs from the signal on

    def shutdown(self, interrupted: bool) -> None:
        if not self.recording.closed:
            try:
                self.record_parameter_changes()
                self.recording.close()
            except OSError as exc:
                self.get_logger().error(f"cannot close the bag: {exc}")
            self.write_report()
            self.get_logger().warning(f"stopped: bag {self.bag_dir} closed with "
                                      f"{sum(self.received.values())} messages")


def main(args=None) -> None:
    node_main([RecorderNode], args)


if __name__ == "__main__":
    main()
