"""What every bench node shares: parameters, the scenario, publishers, the ready and end handshakes.

Graph protocol (all on relative topics, so a whole drive can live under a namespace):

* ``graph_ready`` (DiagnosticArray, transient-local): a node publishes it once every one of its
  publishers has matched the subscribers the topic table expects. The plant starts period 0 only
  when every other role of the graph is ready, so no message of the run can be lost to discovery.
* ``run_end`` (DiagnosticArray, transient-local): the plant publishes it after the last period; every
  node answers with its own, carrying how many messages it published per topic (and, for the
  controller, compute-time statistics). The recorder closes the bag when it has received that many
  on every topic, then publishes its own marker; the others exit when they see it.
* ``recorder_progress`` (rosgraph_msgs/Clock, transient-local, depth 1): every 100 periods, the
  oldest of the last stamps the recorder received on the topics published every period. The
  plant does not run more than 500 periods ahead of it (back-pressure), so a slow recorder slows
  the loop instead of losing data.

Parameters (ROS parameters, e.g. from ``config/bench.params.yaml``): ``scenario_file`` (path of a
scenario YAML), ``overrides`` (string array of ``key.path=value``), ``seed`` (int, -1 keeps the
scenario's), ``roles`` (string array; default: the scenario's graph), ``ready_timeout`` and
``command_timeout`` (wall-clock s), ``use_sim_time`` (standard); the plant also reads
``wait_for_publishers`` (int, default 0: it does not start before the external reference topics
of the graph, ``torque_ref``/``speed_ref``, have this many publishers in all).
"""
from __future__ import annotations

import signal
import sys
import time
from collections import Counter
from collections.abc import Callable

import rclpy
import rclpy.experimental
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from drive_ros import paths
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.bench import period_ns
from drive_ros.core.topics import graph_roles, topic_table

from drive_ros.bag.cdr import decode, encode

from .messages import CONTROL_QOS, DATA_QOS, MSG_TYPES, status_msg

EXIT_OK, EXIT_FAULT, EXIT_CONFIG = 0, 1, 2
END_LINGER = 30.0  # s (wall) a node waits for the recorder's end marker before giving up
# s (wall) a node waits, after the plant's end marker, for the inputs of the plant's last
# period (t_last_ns) while none arrive (its upstream died); then it answers anyway
END_INPUT_QUIET = 1.0
# after SIGINT/SIGTERM: spin on while a node drains messages in flight (the recorder), at most
DRAIN_MAX = 2.0  # s (wall); a second signal stops at once
# The recorder's progress (rosgraph_msgs/Clock: the oldest of the last stamps it received on the
# per-period topics), read by the plant for back-pressure; graph control, not recorded.
PROGRESS_TOPIC = "recorder_progress"
PROGRESS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ConfigError(Exception):
    """The node's parameters or scenario are invalid (exit code 2)."""


class BenchNode(Node):
    """Base class of the bench nodes; subclasses set ``role``."""

    role = ""

    def __init__(self, **kwargs):
        super().__init__(self.role, **kwargs)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        p = self._param
        path = p("scenario_file", Parameter.Type.STRING, "") or str(paths.scenario("demo"))
        overrides = list(p("overrides", Parameter.Type.STRING_ARRAY, []))
        seed = p("seed", Parameter.Type.INTEGER, -1)
        try:
            self.sc = scenario_mod.load(path, overrides, None if seed < 0 else seed)
        except scenario_mod.ScenarioError as exc:
            raise ConfigError(str(exc)) from None
        self.roles = tuple(p("roles", Parameter.Type.STRING_ARRAY, [])) or graph_roles(self.sc)
        self.ready_timeout = p("ready_timeout", Parameter.Type.DOUBLE, 60.0)
        self.command_timeout = p("command_timeout", Parameter.Type.DOUBLE, 10.0)
        self.T_s_ns = period_ns(self.sc)
        self.topics = {t.name: t for t in topic_table(self.sc)}
        self.pubs = {}
        self.published = Counter()
        self.done = False
        self.exit_code = EXIT_OK
        self.is_ready = False
        self._ready_pub = self.create_publisher(MSG_TYPES["status"], "graph_ready", CONTROL_QOS)
        self._end_pub = self.create_publisher(MSG_TYPES["status"], "run_end", CONTROL_QOS)
        self.create_subscription(MSG_TYPES["status"], "run_end", self._on_run_end, CONTROL_QOS)
        self.ended_roles: dict[str, dict] = {}
        self._ended_at: float | None = None  # wall time this node published its end marker
        self.done_until = -1  # stamp of the latest period whose inputs this node has processed
        self._last_input_wall = time.monotonic()
        self._end_pending: int | None = None  # t_last_ns of the plant's end marker, not answered
        self.interrupted = False
        self.create_timer(0.02, self._housekeeping, clock=self.steady)
        self._t_start = time.monotonic()

    # -- parameters ---------------------------------------------------------------------------
    def _param(self, name: str, ptype: Parameter.Type, default):
        self.declare_parameter(name, ptype)
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return default

    # -- publishing ---------------------------------------------------------------------------
    def make_publishers(self) -> None:
        """Publishers of every data topic this role publishes in this graph."""
        for t in self.topics.values():
            if t.publisher == self.role:
                self.pubs[t.name] = self.create_publisher(MSG_TYPES[t.kind], t.name, DATA_QOS)

    def publish_records(self, recs) -> None:
        for topic, t_ns, values in recs:
            pub = self.pubs.get(topic)
            if pub is not None:
                pub.publish(encode(self.topics[topic].kind, t_ns, values))
                self.published[topic] += 1

    def subscribe_data(self, topic: str, callback) -> None:
        """Raw subscription to a loop topic; ``callback(topic, t_ns, values)``.

        A malformed message is logged and dropped; the run goes on.
        """
        kind = self.topics[topic].kind

        def on_data(data: bytes) -> None:
            try:
                t_ns, values = decode(kind, data)
            except ValueError as exc:
                self.get_logger().warning(f"malformed message on {topic} rejected: {exc}")
                return
            callback(topic, t_ns, values)
            joiner = getattr(self, "joiner", None)  # StampJoiner: done once the slot is complete
            if t_ns > self.done_until and (joiner is None or t_ns not in joiner.pending):
                self.done_until = t_ns
            self._last_input_wall = time.monotonic()

        self.create_subscription(MSG_TYPES[kind], topic, on_data, DATA_QOS, raw=True)

    def expected_readers(self, topic: str) -> int:
        t = self.topics[topic]
        readers = [r for r in t.subscribers if r in self.roles]
        return len(readers) + (1 if "recorder" in self.roles else 0)

    # -- ready handshake ----------------------------------------------------------------------
    def publishers_matched(self) -> bool:
        return all(pub.get_subscription_count() >= self.expected_readers(name)
                   for name, pub in self.pubs.items())

    def _housekeeping(self) -> None:
        """Ready handshake until ready; after the end marker, give up waiting for the recorder
        after ``END_LINGER`` s (it died or was killed): exit with a fault."""
        if self.done:
            return
        if not self.is_ready:
            self._check_ready()
        elif self._end_pending is not None:
            self._answer_end()
        elif (self._ended_at is not None and not self.done
              and time.monotonic() - self._ended_at > END_LINGER):
            self.fail(f"no end marker from the recorder {END_LINGER} s after the run ended")

    def _check_ready(self) -> None:
        if self.publishers_matched() and self.inputs_ready():
            self.is_ready = True
            self._ready_pub.publish(status_msg(0, self.role, {"ready": "true"}))
            self.on_ready()
        elif time.monotonic() - self._t_start > self.ready_timeout:
            missing = [n for n, pub in self.pubs.items()
                       if pub.get_subscription_count() < self.expected_readers(n)]
            text = (f"graph not ready after {self.ready_timeout} s; unmatched topics: {missing}"
                    f"{self.inputs_missing()}")
            # an end marker with the fault, so that the recorder closes its (empty) bag and ends
            self.publish_run_end(0, level=2, message=text)
            self._end_pub.wait_for_all_acked(Duration(seconds=1.0))
            self.fail(text)

    def inputs_ready(self) -> bool:
        """Extra readiness condition of a role (the plant waits for the others)."""
        return True

    def inputs_missing(self) -> str:
        return ""

    def on_ready(self) -> None:
        """Called once when this node is ready."""

    # -- end handshake ------------------------------------------------------------------------
    def publish_run_end(self, t_ns: int, extra: dict | None = None, level: int = 0,
                        message: str = "") -> None:
        values = {f"count/{k}": v for k, v in sorted(self.published.items())}
        values.update(extra or {})
        self._end_pub.publish(status_msg(t_ns, self.role, values, level, message))

    def _on_run_end(self, msg) -> None:
        for s in msg.status:
            if s.name in self.ended_roles:
                continue
            self.ended_roles[s.name] = {kv.key: kv.value for kv in s.values}
            self.ended_roles[s.name]["_level"] = s.level[0] if s.level else 0
            self.ended_roles[s.name]["_message"] = s.message
            self.on_run_end(s.name)

    def on_run_end(self, role: str) -> None:
        """Default: answer the plant's end marker once the inputs of the plant's last period are
        processed (after a fault the plant runs ahead of the loop), then exit when the recorder
        has closed."""
        if role == "plant" and self.role not in self.ended_roles:
            self._end_pending = int(self.ended_roles["plant"].get("t_last_ns", "-1"))
            self._answer_end()
        if role == "recorder" or ("recorder" not in self.roles and role == "plant"):
            self.done = True

    def _answer_end(self) -> None:
        if (self.done_until >= self._end_pending
                or time.monotonic() - self._last_input_wall > END_INPUT_QUIET):
            self._end_pending = None
            self.finish_run(self.ended_roles["plant"].get("t_end_ns", "0"))

    def finish_run(self, t_end_ns) -> None:
        self.publish_run_end(int(t_end_ns), self.end_values())
        self.mark_ended()

    def mark_ended(self) -> None:
        self.ended_roles.setdefault(self.role, {})
        self._ended_at = time.monotonic()

    def end_values(self) -> dict:
        return {}

    def interrupt(self) -> None:
        """SIGINT/SIGTERM arrived: stop producing new periods (the plant); the executor goes on
        spinning while any node is ``draining()``, then ``shutdown`` runs."""
        self.interrupted = True

    def draining(self) -> bool:
        """After ``interrupt``: True while this node still takes in messages in flight."""
        return False

    def shutdown(self, interrupted: bool) -> None:
        """Hook run once when the process stops (the recorder closes its bag here)."""

    def fail(self, text: str, code: int = EXIT_FAULT) -> None:
        self.get_logger().error(text)
        self.exit_code = code
        self.done = True


class StampJoiner:
    """Collects the inputs of one period (by stamp) from several topics, then calls back."""

    def __init__(self, required: Callable[[int], tuple[str, ...]],
                 callback: Callable[[int, dict], None]):
        self.required = required
        self.callback = callback
        self.pending: dict[int, dict] = {}

    def add(self, topic: str, t_ns: int, values) -> None:
        slot = self.pending.setdefault(t_ns, {})
        slot[topic] = values
        if all(r in slot for r in self.required(t_ns)):
            del self.pending[t_ns]
            self.callback(t_ns, slot)


def spin_nodes(node_classes, args=None) -> int:
    """Create the nodes (one process), spin until all are done or a signal arrives; exit code."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = {"signal": None, "count": 0}

    def on_signal(signum, _frame):
        stop["signal"] = signum
        stop["count"] += 1

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    nodes = []
    try:
        try:
            nodes = [cls() for cls in node_classes]
        except ConfigError as exc:
            print(f"drive_ros: {exc}", file=sys.stderr)
            return EXIT_CONFIG
        executor = rclpy.experimental.EventsExecutor()
        for n in nodes:
            executor.add_node(n)
        while not all(n.done for n in nodes) and stop["signal"] is None:
            executor.spin_once(timeout_sec=0.05)
        if stop["signal"] is not None:  # take in what is in flight, so the bag is complete
            for n in nodes:
                n.interrupt()
            deadline = time.monotonic() + DRAIN_MAX
            while (any(n.draining() for n in nodes) and stop["count"] == 1
                   and time.monotonic() < deadline):
                executor.spin_once(timeout_sec=0.02)
        for n in nodes:
            n.shutdown(interrupted=stop["signal"] is not None)
        if stop["signal"] is not None:
            return 128 + stop["signal"]
        return max(n.exit_code for n in nodes)
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()

