"""What every bench node shares: parameters, the scenario, identities, the ready and end handshakes.

Graph protocol (all on relative topics, so a whole drive can live under a namespace; README,
"Graph protocol", is the reference for a node of your own that takes part):

* ``graph_ready`` (DiagnosticArray, reliable, transient-local): one status per message, its name
  the role. Phase ``ready``: all of the node's publishers have matched the subscribers the topic
  table expects. Phase ``armed``: the node has received ``ready`` of every role of the run, each
  from exactly one DDS participant; that is the run's *roster* (role -> participant). The plant
  publishes period 0 once every role is armed, so no message of the run is lost to discovery and
  every node knows who may send what before the first message of the run. Two participants that
  claim one role end the run before it starts (a fault naming them).
* Every loop, control and end message is accepted only from the participant that the roster has
  for its publishing role (the publisher's GID from the message info). Anything else is foreign:
  dropped, counted per topic, logged once per sender, reported in the node's end marker and in
  summary.json (``foreign_messages``); the run goes on unaffected.
* ``run_end`` (DiagnosticArray, reliable, transient-local), ``kind`` value:
  ``stop`` — a node asks the plant to end the run at the current period (it got SIGINT/SIGTERM);
  ``end`` — the plant's end marker after its last period (``periods``, ``t_end_ns``,
  ``t_last_ns``, ``ended_by``, ``fault``); every node answers once it has processed the plant's
  last period, with how many messages it published per topic; the recorder closes the bag when
  that many have arrived, then publishes its own ``end``, and the others exit;
  ``config_error`` — a node could not start (bad parameter, bag directory exists): the others end
  at once instead of waiting for the ready timeout, once the graph shows that the sender hosts
  the role's node (``_check_config_errors``); any other is foreign.
* External roles (``drive_ros.core.topics.external_roles``: the ``controller`` with
  ``controller.external``) are played by a node of the user's own, which the bench does not
  start (README, "A controller node of your own"). Such a node registers with one ``graph_ready``
  status named after the role, phase ``armed``, once its publishers have matched (the plant and
  the recorder for the command); that claim puts its participant into the roster, and the role
  counts as armed. A bench node that reads one of its topics arms only when its subscription
  has matched a publisher. The external node sends no end marker: the recorder expects its
  topics up to the stamp of the last command the plant applied (``t_command_ns`` of the plant's
  end marker). The plant logs a command with a wrong stamp (dropped) naming the node, counts it
  (``wrong_stamps/<topic>`` in its end marker, summary.json ``wrong_stamps``), and its watchdog
  names the node whose command is missing (node names from the ROS graph).
* ``recorder_progress`` (rosgraph_msgs/Clock, transient-local, depth 1): the newest stamp up to
  which the recorder has every message of every per-period topic. The plant does not run more
  than ``recording_bounds(T_s).max_lag`` periods ahead of it (back-pressure), so a slow recorder
  slows the loop instead of losing data, and a killed recorder loses little.

Parameters (``PARAMS`` below and each node's own; ``ros2 param describe`` shows description,
unit and range): those that take effect only at start are read-only. The protection settings
``command_timeout`` (plant watchdog, recorder liveness) and ``end_timeout`` (recorder) are
bounded to ``PROTECTION_RANGE`` and may be set over the parameter services only until the run
is armed; once it is, every parameter of a bench node is fixed. Every call is logged with its
caller (``param_guard``); accepted changes go into the end marker (``param/<name>``).
"""
from __future__ import annotations

import ctypes
import faulthandler
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from typing import NoReturn

import rclpy
import rclpy.experimental
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterUninitializedException)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from drive_ros import paths
from drive_ros._exit import finish, flush, now as exit_now
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.bench import period_ns
from drive_ros.core.topics import external_roles, graph_roles, topic_table
from drive_ros.launcher import PARENT_ENV, PROTECTION_RANGE, references_from

from drive_ros.bag.cdr import decode, encoder

from .messages import CONTROL_QOS, DATA_QOS, MSG_TYPES, status_msg
from .param_guard import ParameterAudit, participant_node_names, participant_nodes

EXIT_OK, EXIT_FAULT, EXIT_CONFIG = 0, 1, 2
END_LINGER = 30.0  # s (wall) a node waits for the recorder's end marker before giving up
# s (wall) a node waits, after the plant's end marker, for the inputs of the plant's last
# period (t_last_ns) while none arrive (its upstream died); then it answers anyway
END_INPUT_QUIET = 1.0
# after SIGINT/SIGTERM: the end handshake runs as after the last period, at most this long;
# a second signal stops at once
STOP_DRAIN_MAX = 60.0  # s (wall)
# SIGHUP: the parent died (the parent-death signal, end_with_parent) or the terminal closed:
# the same end, but within this bound
PARENT_DEATH_DRAIN = 1.5  # s (wall)
PR_SET_PDEATHSIG = 1  # prctl(2)
# s (wall): how often a process runs its bench nodes' housekeeping (ready handshake, end) and
# looks for signals and for its nodes' end: one steady timer per process. In between, the
# executor runs callbacks without returning to Python (measured 2026-12-25, one process:
# spin_once cost 4 µs more per event; a timer event costs about 0.2 ms of CPU).
SPIN_TICK = 0.02
# s (wall) the DDS teardown of a process may take once its work is done; then it exits anyway
# (a Python timer; if the GIL stays taken, a C library timer TEARDOWN_HARD s later)
TEARDOWN_BOUND = 1.0
TEARDOWN_HARD = 1.0
SIGEV_THREAD = 2  # timer_create(2)
CLOCK_MONOTONIC = 1
# A repeated signal within this time is the same stop (a terminal's Ctrl-C reaches every process
# of the group, and ros2 launch forwards it once more); a later one stops at once.
SIGNAL_REPEAT = 1.0  # s (wall)
RCLError = _rclpy.RCLError
CONFIG_ERROR_LINGER = 10.0  # s (wall) a node that cannot start waits, at most, to tell the others
# s (wall) a config_error marker waits, at most, for the graph to name its sender's nodes
CONFIG_ERROR_RESOLVE = 10.0
# The recorder's progress, read by the plant for back-pressure; graph control, not recorded.
PROGRESS_TOPIC = "recorder_progress"
PROFILE_ENV = "DRIVE_ROS_PROFILE_DIR"  # a directory: node_main profiles the process into it
PROGRESS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ConfigError(Exception):
    """The node's parameters or scenario are invalid (exit code 2)."""


@dataclass(frozen=True)
class Param:
    """A node parameter: default, meaning, unit, range; read-only unless it applies live."""

    name: str
    default: object
    description: str
    unit: str = ""
    range: tuple[float, float] | None = None
    read_only: bool = True

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                additional_constraints=f"unit: {self.unit}" if self.unit else "")
        if self.range is not None and isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(self.range[0]),
                                                         to_value=float(self.range[1]))]
        elif self.range is not None and isinstance(self.default, int):
            d.integer_range = [IntegerRange(from_value=int(self.range[0]),
                                            to_value=int(self.range[1]), step=1)]
        return d


STRING_ARRAY = Parameter.Type.STRING_ARRAY  # an array parameter's default is "not set"
PARAMS = (
    Param("scenario_file", "", "scenario: a YAML file, or a name in the package's "
          "config/scenarios (e.g. speed_step_pi); empty: demo"),
    Param("overrides", STRING_ARRAY, "scenario overrides key.path=value, as drive-ros run --set"),
    Param("seed", -1, "random seed; -1 keeps the scenario's", range=(-1, 2**31 - 1)),
    Param("references_from", "", "a bag whose recorded external references (torque_ref, or "
          "speed_ref) become the reference profile, as drive-ros run --references-from"),
    Param("ready_timeout", 60.0, "wall-clock time to wait for the graph to connect", "s",
          (0.1, 3600.0)),
    Param("command_timeout", 10.0, "watchdog: wall-clock time the plant waits for a period's "
          "command (may be set until the run is armed)", "s", PROTECTION_RANGE,
          read_only=False),
)


def participant(info: dict) -> bytes:
    """The sender's DDS participant: the GUID prefix (12 bytes) of the publisher's GID, shared
    by every entity of one process."""
    return bytes(info["publisher_gid"]["data"][:12])


def publish_cdr(pub) -> Callable[[bytes], None]:
    """``pub``'s call that publishes serialized CDR: rclpy's own ``publish_raw``, which
    ``Publisher.publish`` calls after its type checks (1.1 µs less per message, BENCHMARKS.md).
    Safe here: a bench node's publishers live until the executor and the node are destroyed,
    after the loop (``spin_nodes``)."""
    return pub.handle.publish_raw


def subscribe_with_info(node: Node, msg_type, topic: str, callback, qos, raw: bool = False,
                        **kwargs) -> Subscription:
    """``node.create_subscription`` whose callback gets ``(msg, info)`` (rclpy's message info:
    ``publisher_gid``, ``publication_sequence_number``, ...).

    rclpy 9.1.2's EventsExecutor fails on a two-parameter callback (checked here) but passes
    ``(msg, info)`` as one tuple to a callback registered ``WithMessageInfo``;
    SingleThreadedExecutor passes two arguments. The wrapper takes both.
    """
    def cb(*args):
        callback(*(args[0] if len(args) == 1 else args))

    return _subscribe_with_info(node, msg_type, topic, cb, qos, raw=raw, **kwargs)


def subscribe_with_sender(node: Node, msg_type, topic: str, callback, qos, raw: bool = False,
                          **kwargs) -> Subscription:
    """``node.create_subscription`` whose callback gets ``(msg, participant)``: one Python call
    between rclpy and ``callback`` (the loop topics' hot path)."""
    def cb(*args):
        msg, info = args[0] if len(args) == 1 else args
        callback(msg, bytes(info["publisher_gid"]["data"][:12]))  # participant(info)

    return _subscribe_with_info(node, msg_type, topic, cb, qos, raw=raw, **kwargs)


def _subscribe_with_info(node: Node, msg_type, topic: str, cb, qos, **kwargs) -> Subscription:
    sub = node.create_subscription(msg_type, topic, cb, qos, **kwargs)
    sub._callback_type = Subscription.CallbackType.WithMessageInfo  # cb binds one argument too
    return sub


class Roster:
    """Which DDS participant plays which role of the run, from the ``ready`` markers."""

    def __init__(self, roles):
        self.roles = tuple(roles)
        self.of: dict[str, bytes] = {}
        self.locked = False  # after this node armed: no new claims

    def claim(self, role: str, participant: bytes) -> str | None:
        """Record a claim; the reason if it conflicts with an earlier one, or comes too late."""
        if role not in self.roles:
            return f"role {role!r} is not part of this run ({', '.join(self.roles)})"
        known = self.of.get(role)
        if known is None and not self.locked:
            self.of[role] = participant
            return None
        if known == participant:
            return None
        return (f"role {role!r} claimed by two participants ({known.hex() if known else '-'} and "
                f"{participant.hex()})")

    def complete(self) -> bool:
        return all(r in self.of for r in self.roles)

    def missing(self) -> list[str]:
        return [r for r in self.roles if r not in self.of]


class BenchNode(Node):
    """Base class of the bench nodes; subclasses set ``role`` and may add ``NODE_PARAMS``."""

    role = ""
    NODE_PARAMS: tuple[Param, ...] = ()
    joiner: StampJoiner | None = None  # a role that joins several inputs per period sets it

    def __init__(self, **kwargs):
        super().__init__(self.role, **kwargs)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.published = Counter()
        self.foreign = Counter()
        self._foreign_logged: set[tuple[str, bytes]] = set()
        self.done = False
        self.exit_code = EXIT_OK
        self.is_ready = False
        self.is_armed = False
        self.interrupted = False
        self.roster = Roster(())
        self.armed_roles: set[str] = set()
        self._ready_pub = self.create_publisher(MSG_TYPES["status"], "graph_ready", CONTROL_QOS)
        self._end_pub = self.create_publisher(MSG_TYPES["status"], "run_end", CONTROL_QOS)
        try:
            self.params = self._declare(PARAMS + self.NODE_PARAMS)
            self.configure()
        except ConfigError as exc:
            if self.role in getattr(self, "roles", (self.role,)):  # a role the run waits for
                self._tell_config_error(str(exc))
            raise
        subscribe_with_sender(self, MSG_TYPES["status"], "graph_ready", self._on_ready_marker,
                              CONTROL_QOS)
        subscribe_with_sender(self, MSG_TYPES["status"], "run_end", self._on_run_end,
                              CONTROL_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.audit = ParameterAudit(self)
        self.ended_roles: dict[str, dict] = {}
        self._config_errors: dict[bytes, tuple[str, str, float]] = {}  # sender: role, text, t
        self.stop_requests: dict[str, str] = {}
        self._ended_at: float | None = None  # wall time this node published its end marker
        self.done_until = -1  # stamp of the latest period whose inputs this node has processed
        self._last_input_wall = time.monotonic()
        self._end_pending: int | None = None  # t_last_ns of the plant's end marker, not answered
        self._t_start = time.monotonic()

    # -- parameters and scenario --------------------------------------------------------------
    def _declare(self, specs) -> dict:
        values = {}
        for spec in specs:
            try:
                if spec.default is STRING_ARRAY:
                    self.declare_parameter(spec.name, STRING_ARRAY, spec.descriptor())
                    try:
                        values[spec.name] = list(self.get_parameter(spec.name).value)
                    except ParameterUninitializedException:
                        values[spec.name] = []
                else:
                    values[spec.name] = self.declare_parameter(
                        spec.name, spec.default, spec.descriptor()).value
            except (InvalidParameterValueException, InvalidParameterTypeException,
                    TypeError) as exc:
                raise ConfigError(f"parameter {spec.name}: {exc}") from None
        return values

    def configure(self) -> None:
        """Load the scenario (file or name, as the CLI resolves it) and the graph it implies."""
        p = self.params
        path = paths.scenario(p["scenario_file"] or "demo")
        try:
            self.sc = scenario_mod.load(path, p["overrides"], None if p["seed"] < 0 else p["seed"])
        except scenario_mod.ScenarioError as exc:
            raise ConfigError(f"scenario {path}: {exc}") from None
        if p["references_from"]:
            try:
                self.sc = references_from(self.sc, p["references_from"])
            except ValueError as exc:  # BagError too
                raise ConfigError(f"references_from: {exc}") from None
        self.roles = graph_roles(self.sc)
        if self.role not in self.roles:
            raise ConfigError(
                f"{self.role} is not part of the graph of scenario {self.sc.name!r} "
                f"(its roles: {', '.join(self.roles)}; speed_pi runs only when "
                f"speed_control.enabled is true)")
        self.external = external_roles(self.sc)
        if self.role in self.external:
            raise ConfigError(
                f"the {self.role} of scenario {self.sc.name!r} is external "
                f"(controller.external: true): start your own node instead (README, \"A "
                f"controller node of your own\")")
        self._external_subs: dict[str, Subscription] = {}  # topics of external roles read here
        self.roster = Roster(self.roles)
        self.ready_timeout = p["ready_timeout"]
        self.command_timeout = p["command_timeout"]
        self.T_s_ns = period_ns(self.sc)
        self.topics = {t.name: t for t in topic_table(self.sc)}
        self.pubs = {}
        self._outputs = {}  # topic: (publish, canonical CDR encoder) of make_publishers

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Until the run is armed, a protection setting takes effect at once (ranges and
        read-only are checked by rclpy before); from then on every parameter is fixed."""
        if self.is_armed:
            names = ", ".join(prm.name for prm in params)
            return SetParametersResult(successful=False, reason=(
                f"{names}: the run is armed, its parameters are fixed (set them at start, "
                f"--ros-args -p name:=value)"))
        for prm in params:
            if prm.name in ("command_timeout", "end_timeout", "real_time_factor"):
                setattr(self, prm.name, float(prm.value))
        return SetParametersResult(successful=True)

    def _tell_config_error(self, text: str) -> None:
        """Publish a ``config_error`` marker so the rest of the graph ends at once; wait until
        the other roles (or, without a scenario, one node) have matched and acknowledged it, at
        most CONFIG_ERROR_LINGER s."""
        self._end_pub.publish(status_msg(0, self.role, {"kind": "config_error"}, 2, text))
        others = max(1, len(getattr(self, "roles", ())) - 1)
        deadline = time.monotonic() + CONFIG_ERROR_LINGER
        while self._end_pub.get_subscription_count() < others and time.monotonic() < deadline:
            time.sleep(0.05)
        self._end_pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))

    # -- publishing ---------------------------------------------------------------------------
    def make_publishers(self) -> None:
        """Publishers of every data topic this role publishes in this graph."""
        for t in self.topics.values():
            if t.publisher == self.role:
                pub = self.create_publisher(MSG_TYPES[t.kind], t.name, DATA_QOS)
                self.pubs[t.name] = pub
                self._outputs[t.name] = (publish_cdr(pub), encoder(t.kind, t.frame))

    def publish_records(self, recs) -> None:
        """Publish records ``(topic, t_ns, values)`` of this role's topics as canonical CDR
        (the others are skipped)."""
        outputs, published = self._outputs, self.published
        for topic, t_ns, values in recs:
            out = outputs.get(topic)
            if out is not None:
                out[0](out[1](t_ns, values))
                published[topic] += 1

    def subscribe_data(self, topic: str, callback) -> None:
        """Raw subscription to a loop topic; ``callback(topic, t_ns, values)`` for messages from
        the participant the roster has for the topic's publisher. A malformed message is logged
        and dropped; the run goes on."""
        t = self.topics[topic]
        kind, role, of = t.kind, t.publisher, self.roster.of
        monotonic = time.monotonic

        def on_data(data: bytes, sender: bytes) -> None:
            if of.get(role) != sender and not self.accept(topic, role, sender):
                return
            try:
                t_ns, values = decode(kind, data)
            except ValueError as exc:
                self.get_logger().warning(f"malformed message on {topic} rejected: {exc}")
                return
            callback(topic, t_ns, values)
            joiner = self.joiner  # StampJoiner: done once the slot is complete
            if t_ns > self.done_until and (joiner is None or t_ns not in joiner.pending):
                self.done_until = t_ns
            self._last_input_wall = monotonic()

        self.watch_external(t, subscribe_with_sender(self, MSG_TYPES[t.kind], topic, on_data,
                                                     DATA_QOS, raw=True))

    def watch_external(self, t, sub: Subscription) -> None:
        """Remember a subscription to a topic of an external role: this node arms only once it
        has matched a publisher (the external node's own check may be missing or wrong)."""
        if t.publisher in self.external:
            self._external_subs[t.name] = sub

    def external_unmatched(self) -> list[str]:
        return [n for n, sub in self._external_subs.items() if sub.get_publisher_count() == 0]

    def node_names(self, role: str) -> str:
        """The ROS node(s) of the participant the roster has for ``role``, from the graph (the
        publishers of ``graph_ready`` and of the role's topics), e.g. ``/my_pi``; with the
        participant's GUID prefix."""
        part = self.roster.of.get(role)
        if part is None:
            return "(not registered)"
        return participant_nodes(self, part, (
            "graph_ready", *(n for n, t in self.topics.items() if t.publisher == role)))

    def describe(self, role: str) -> str:
        """``role`` and who plays it, for messages: ``external controller node /my_pi (...)``."""
        return f"{'external ' if role in self.external else ''}{role} node {self.node_names(role)}"

    def accept(self, topic: str, role: str, sender: bytes) -> bool:
        """True if ``sender`` is the run's participant for ``role``; else count and log it."""
        if self.roster.of.get(role) == sender:
            return True
        self.foreign[topic] += 1
        if (topic, sender) not in self._foreign_logged:
            self._foreign_logged.add((topic, sender))
            names = ", ".join(sorted(participant_node_names(self, sender, (topic,))))
            self.get_logger().warning(
                f"foreign message on {topic} from participant {sender.hex()} (node "
                f"{names or 'not in the graph yet'}) dropped (only {role} of this run may "
                f"publish it); further ones are counted")
        return False

    def expected_readers(self, topic: str) -> int:
        t = self.topics[topic]
        readers = [r for r in t.subscribers if r in self.roles]
        return len(readers) + (1 if "recorder" in self.roles else 0)

    # -- ready handshake ----------------------------------------------------------------------
    def unmatched_topics(self) -> list[str]:
        """The topics this node publishes that not every reader of the run has matched yet."""
        return [name for name, pub in self.pubs.items()
                if pub.get_subscription_count() < self.expected_readers(name)]

    def _on_ready_marker(self, msg, sender: bytes) -> None:
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values}
            problem = self.roster.claim(s.name, sender)
            if problem is not None:
                if self.roster.locked:
                    self.accept("graph_ready", s.name, sender)
                elif not self.done:
                    self.fail_before_start(f"graph handshake: {problem}")
                continue
            if values.get("phase") == "armed":
                self.armed_roles.add(s.name)

    def housekeeping(self) -> None:
        """Ready handshake until armed; after the end marker, give up waiting for the recorder
        after ``END_LINGER`` s (it died or was killed): exit with a fault. Run by
        :func:`spin_nodes` every ``SPIN_TICK`` s."""
        if self.done:
            return
        if not self.is_armed and self._ended_at is None:
            self._check_config_errors()
            if not self.done:
                self._check_ready()
        elif self._end_pending is not None:
            self._answer_end()
        elif (self._ended_at is not None and not self.done
              and time.monotonic() - self._ended_at > END_LINGER):
            self.fail(f"no end marker from the recorder {END_LINGER} s after the run ended")

    def _check_ready(self) -> None:
        if not self.is_ready and not self.unmatched_topics():
            self.is_ready = True
            self._ready_pub.publish(status_msg(0, self.role, {"phase": "ready"}))
        if (self.is_ready and self.roster.complete() and self.inputs_ready()
                and not self.external_unmatched()):
            self.is_armed = self.roster.locked = True
            self._ready_pub.publish(status_msg(0, self.role, {"phase": "armed"}))
            self.on_armed()
        elif time.monotonic() - self._t_start > self.ready_timeout:
            missing = self.unmatched_topics()
            text = f"graph not ready after {self.ready_timeout} s"
            if missing:
                text += f"; unmatched topics: {missing}"
            if self.roster.missing():
                text += f"; roles not ready: {self.roster.missing()}"
            ext = [r for r in self.roster.missing() if r in self.external]
            if ext:
                text += (f" ({', '.join(ext)} external: start your node, README \"A controller "
                         f"node of your own\")")
            if self.external_unmatched():
                text += f"; no publisher matched on {self.external_unmatched()}"
            self.fail_before_start(text + self.inputs_missing())

    def fail_before_start(self, text: str) -> None:
        """The run cannot start: an end marker with the fault (the recorder closes its empty bag
        and ends; a recorder that fails itself reports its own marker), then exit 1."""
        values = {"kind": "end", "ended_by": "handshake", "fault": text}
        self.publish_run_end(0, values, level=2, message=text)
        self.ended_roles.setdefault(self.role, {**values, "_level": 2, "_message": text})
        self._end_pub.wait_for_all_acked(Duration(seconds=1.0))
        self.fail(text)

    def inputs_ready(self) -> bool:
        """Extra condition of a role before it arms (e.g. the plant waits for the others)."""
        return True

    def inputs_missing(self) -> str:
        return ""

    def on_armed(self) -> None:
        """Called once when this node is armed."""

    # -- end handshake ------------------------------------------------------------------------
    def publish_run_end(self, t_ns: int, extra: dict | None = None, level: int = 0,
                        message: str = "") -> None:
        values = {"kind": "end", **{f"count/{k}": v for k, v in sorted(self.published.items())},
                  **{f"foreign/{k}": v for k, v in sorted(self.foreign.items())},
                  **self.audit.end_values()}
        values.update(extra or {})
        self._end_pub.publish(status_msg(t_ns, self.role, values, level, message))

    def _on_run_end(self, msg, sender: bytes) -> None:
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values}
            kind = values.get("kind", "end")
            if kind == "config_error":
                self._on_config_error(s.name, s.message, sender)
                continue
            if not self.accept("run_end", s.name, sender):
                continue
            if kind == "stop":
                if s.name not in self.stop_requests:
                    self.stop_requests[s.name] = values.get("reason", "")
                    self.on_stop_request(s.name, fault=values.get("fault") == "1")
                continue
            if s.name in self.ended_roles:
                continue
            values["_level"] = s.level[0] if s.level else 0
            values["_message"] = s.message
            self.ended_roles[s.name] = values
            self.on_run_end(s.name)

    def _on_config_error(self, role: str, text: str, sender: bytes) -> None:
        """A ``config_error`` marker: the node of ``role`` could not start, so it never joined
        and is not in the roster. Foreign (dropped, counted) if the roster has another
        participant for the role, if the role is this node's own or not in the run, or once the
        run is armed; otherwise resolved by ``_check_config_errors``."""
        known = self.roster.of.get(role)
        if (role not in self.roles or role == self.role or self.is_armed
                or (known is not None and known != sender)):
            self.accept("run_end", role, sender)
        elif not self.done:
            self._config_errors.setdefault(sender, (role, text, time.monotonic()))

    def _check_config_errors(self) -> None:
        """A pending ``config_error`` is foreign once the graph shows that its sender hosts no
        node of that role's name (``/<namespace>/<role>``) or the roster gets another
        participant for the role. It ends the run (a handshake fault that names the sender)
        once the graph shows that node, if its sender plays the role, or when the graph still
        names none of the sender's nodes after ``CONFIG_ERROR_RESOLVE`` s. Runs before every
        arming check: nothing is pending when this node arms (its roster is then complete)."""
        for sender, (role, text, t) in list(self._config_errors.items()):
            known = self.roster.of.get(role)
            names = participant_node_names(self, sender, ("run_end",))
            own = f"{self.get_namespace().rstrip('/')}/{role}"
            if (known is not None and known != sender) or (names and own not in names):
                del self._config_errors[sender]
                self.accept("run_end", role, sender)
            elif known == sender or names or time.monotonic() - t > CONFIG_ERROR_RESOLVE:
                who = participant_nodes(self, sender, ("run_end",))
                self.fail_before_start(f"{role} could not start: {text} (config_error from "
                                       f"{who})")
                return

    def on_stop_request(self, role: str, fault: bool = False) -> None:
        """A node asked to end the run (the plant acts on it)."""

    def on_run_end(self, role: str) -> None:
        """Default: answer the plant's end marker once the inputs of the plant's last period are
        processed (after a fault the plant runs ahead of the loop), then exit when the recorder
        has closed."""
        if self.handshake_failed(role):
            return
        if role == "plant" and self.role not in self.ended_roles:
            self._end_pending = int(self.ended_roles["plant"].get("t_last_ns", "-1"))
            self._answer_end()
        if role == "recorder" or ("recorder" not in self.roles and role == "plant"):
            self.done = True

    def handshake_failed(self, role: str) -> bool:
        """A node's end marker says the handshake failed before this node armed: fail too."""
        info = self.ended_roles[role]
        if info.get("ended_by") == "handshake" and not self.is_armed:
            self.fail(f"{role}: {info.get('_message', '')}")
            return True
        return False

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

    def request_stop(self, reason: str, fault: bool = False) -> None:
        """Ask the plant to end the run at the current period (SIGINT/SIGTERM, or this node
        failed: ``fault``, then the plant goes to its safe state at once); the end handshake then
        runs as after the last period (the plant overrides this). Before the run is armed there
        is nothing to finish: the node ends at once."""
        self.interrupted = True
        if self.done:
            return
        if not self.is_armed:
            self.done = True
            self.exit_code = EXIT_FAULT
            return
        values = {"kind": "stop", "reason": reason} | ({"fault": "1"} if fault else {})
        self._end_pub.publish(status_msg(0, self.role, values))

    def shutdown(self, interrupted: bool) -> None:
        """Hook run once when the process stops (the recorder closes its bag here)."""

    def fail(self, text: str, code: int = EXIT_FAULT) -> None:
        self.get_logger().error(text)
        self.exit_code = code
        self.done = True


class StampJoiner:
    """Collects the inputs of one period (by stamp) from several topics, then calls back.
    ``required(t_ns)``: the set of topics the period of ``t_ns`` needs."""

    def __init__(self, required: Callable[[int], frozenset[str]],
                 callback: Callable[[int, dict], None]):
        self.required = required
        self.callback = callback
        self.pending: dict[int, dict] = {}

    def add(self, topic: str, t_ns: int, values) -> None:
        slot = self.pending.get(t_ns)
        if slot is None:
            slot = self.pending[t_ns] = {}
        slot[topic] = values
        if slot.keys() >= self.required(t_ns):
            del self.pending[t_ns]
            self.callback(t_ns, slot)


def clock_remap(args: list[str]) -> list[str]:
    """ROS arguments with ``/clock`` remapped into the drive's namespace.

    A drive started under a namespace (``-r __ns:=/drive0``) keeps its simulated time on
    ``/drive0/clock``, so drives sharing a ROS domain do not see each other's time: rclpy's time
    source subscribes to the absolute ``/clock``. An explicit ``/clock`` remap is left alone.
    """
    ns = None
    for i, a in enumerate(args[:-1]):
        if a in ("-r", "--remap") and args[i + 1].startswith("__ns:="):
            ns = args[i + 1][len("__ns:="):]
        if a in ("-r", "--remap") and args[i + 1].startswith("/clock:="):
            return args
    if not ns or ns == "/":
        return args
    return [*args, "--ros-args", "-r", f"/clock:=/{ns.strip('/')}/clock"]


def end_with_parent() -> bool:
    """Arm this process's parent-death signal (SIGHUP: the run ends as on a terminal's hang-up,
    within ``PARENT_DEATH_DRAIN``), so a node never outlives what started it (drive-ros run, ros2
    launch, ros2 run, a shell), even when that is SIGKILLed. The parent is the pid in
    ``PARENT_ENV`` if set (drive-ros run and bench.launch.py set it; a live one that is not the
    parent: a launch prefix in between, whose death counts), else the parent at start. False if
    that parent is gone already (it died before the signal was armed). With SIGHUP ignored
    (``nohup``) nothing is armed: the node is meant to outlive its parent."""
    if signal.getsignal(signal.SIGHUP) == signal.SIG_IGN:
        return True
    text = os.environ.get(PARENT_ENV, "")
    parent = int(text) if text.isdigit() else os.getppid()
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGHUP)
    if os.getppid() == parent:
        return True
    try:
        os.kill(parent, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


class _SigEvent(ctypes.Structure):
    """``struct sigevent`` of Linux (64 bytes) for ``SIGEV_THREAD``: ``function(value)``."""
    _fields_ = [("value", ctypes.c_void_p), ("signo", ctypes.c_int), ("notify", ctypes.c_int),
                ("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p),
                ("pad", ctypes.c_int * 8)]


def _exit_timer(code: int, after: float):
    """A C library timer (``timer_create``, ``SIGEV_THREAD``) that calls ``_exit(code)`` after
    ``after`` s from a thread of its own, without the GIL; None where there is none. Returns
    its ``timer_delete`` (a callable)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        create, settime, delete = libc.timer_create, libc.timer_settime, libc.timer_delete
    except (OSError, AttributeError):
        return None
    create.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    settime.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    delete.argtypes = [ctypes.c_void_p]
    event = _SigEvent(value=code, notify=SIGEV_THREAD,
                      function=ctypes.cast(libc._exit, ctypes.c_void_p).value)
    timer = ctypes.c_void_p()
    if create(CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        return None
    whole = int(after)
    spec = (ctypes.c_long * 4)(0, 0, whole, int((after - whole) * 1e9))  # struct itimerspec
    if settime(timer, 0, spec, None) != 0:
        delete(timer)
        return None
    return lambda: delete(timer)


@contextmanager
def bounded_teardown(code: int, bound: float = TEARDOWN_BOUND):
    """Run the DDS teardown (node destruction, ``rclpy.shutdown``) for at most ``bound`` s, then
    exit the process with ``code``: the node's work is done by then (bag closed, end marker
    acknowledged), and a Fast DDS participant can spin forever in ``destroy_participant``
    (seen: ``DomainParticipant::set_listener`` waiting for a discovery thread that is blocked,
    while the other participants of the run go away). That spin holds the GIL, so a Python
    timer cannot end it: ``TEARDOWN_HARD`` s later a C library timer does (``_exit_timer``,
    stdout and stderr flushed before the teardown starts)."""
    def give_up():
        print(f"drive_ros: DDS teardown did not return in {bound:g} s; exiting",
              file=sys.stderr)
        exit_now(code)

    flush()
    timer = threading.Timer(bound, give_up)
    timer.daemon = True
    timer.start()
    hard = _exit_timer(code, bound + TEARDOWN_HARD)
    try:
        yield
    finally:
        timer.cancel()
        if hard is not None:
            hard()


def _before_start(node) -> bool:
    """The run has not started as far as this bench node knows: some role is not armed yet (the
    plant starts the run when it arms, after all the others)."""
    roles = getattr(node, "roles", None)  # None: not a bench node (the player)
    if not roles or node.done:
        return False
    armed = node.armed_roles | ({node.role} if node.is_armed else set())
    return not set(roles) <= armed


def share_clock(nodes) -> None:
    """One ``/clock`` subscription per process: every node's ROS clock follows the first node's
    time source. Each node of a process would otherwise take each ``/clock`` message itself,
    one executor event and one deserialized message per node and period (4 of the 21 events
    of the single-process graph's period). A node whose ``use_sim_time`` is false keeps its own
    clock."""
    source = nodes[0]._time_source
    if not source.ros_time_is_active:
        return
    for n in nodes[1:]:
        if n._time_source.ros_time_is_active:
            n._time_source.detach_node()  # destroys its /clock subscription
            source.attach_clock(n.get_clock())


def spin_nodes(node_classes, args=None, clean_stop_exits_0: bool = False) -> int:
    """Create the nodes (one process), spin until all are done; exit code.

    The first SIGINT/SIGTERM ends the run at the current period through the end handshake (so
    the bag gets every message that was published), at most ``STOP_DRAIN_MAX`` s (SIGHUP:
    ``PARENT_DEATH_DRAIN``); a second one, ``SIGNAL_REPEAT`` s later or more, stops at once.
    Before the run has started (some role not armed) a signal ends the process at once. After a
    signal the exit code is 128 + signal, or with ``clean_stop_exits_0`` (:func:`node_main`) the
    nodes' own code (0 for a clean stop) unless the handshake was cut. The process ends when its
    parent dies (:func:`end_with_parent`), prints a Python stack on a crash and on SIGUSR1
    (faulthandler; the launcher sends it to a node that does not exit), and does not wait more
    than ``TEARDOWN_BOUND`` s for DDS at the end (:func:`bounded_teardown`).
    Every ``SPIN_TICK`` s (one steady timer) it runs each bench node's ``housekeeping`` and
    looks at signals and at the nodes' ``done``.
    """
    faulthandler.enable()
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # the launcher's "did not exit"
    stop = {"signal": None, "count": 0, "at": 0.0}

    def on_signal(signum, _frame):
        now = time.monotonic()
        if stop["signal"] is None or now - stop["at"] > SIGNAL_REPEAT:
            stop["count"] += 1
        if stop["signal"] is None:
            stop["signal"], stop["at"] = signum, now

    hup = () if signal.getsignal(signal.SIGHUP) == signal.SIG_IGN else (signal.SIGHUP,)  # nohup
    for sig in (signal.SIGINT, signal.SIGTERM, *hup):
        signal.signal(sig, on_signal)
    if not end_with_parent():
        print("drive_ros: the parent process is gone; not starting", file=sys.stderr)
        return EXIT_FAULT
    args = clock_remap(list(sys.argv if args is None else args))
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:  # e.g. a --params-file that does not exist or does not parse
        print(f"drive_ros: bad ROS arguments: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return EXIT_CONFIG
    nodes = []
    executor = None
    code = EXIT_FAULT  # unless the nodes end normally
    try:
        try:
            nodes = [cls() for cls in node_classes]
        except ConfigError as exc:
            print(f"drive_ros: {exc}", file=sys.stderr)
            code = EXIT_CONFIG
            return code
        share_clock(nodes)
        executor = rclpy.experimental.EventsExecutor()
        for n in nodes:
            executor.add_node(n)
        tick = {"future": None}  # completed every SPIN_TICK: the loop below then looks around

        def on_tick() -> None:
            for n in nodes:
                if isinstance(n, BenchNode):
                    n.housekeeping()
            if tick["future"] is not None and not tick["future"].done():
                tick["future"].set_result(None)

        nodes[0].create_timer(SPIN_TICK, on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        deadline = None
        cut = False  # the end handshake did not complete (a second signal, or too long)
        while not all(n.done for n in nodes):
            if stop["count"] >= 2:
                cut = True
                break
            if stop["signal"] is not None and deadline is None:
                name = signal.Signals(stop["signal"]).name
                for n in nodes:
                    if _before_start(n):  # nothing to finish: the process ends at once
                        n.done = True
                    else:
                        n.request_stop(name)
                drain = PARENT_DEATH_DRAIN if stop["signal"] == signal.SIGHUP else STOP_DRAIN_MAX
                deadline = time.monotonic() + drain
            if deadline is not None and time.monotonic() > deadline:
                print(f"drive_ros: end handshake not complete {drain} s after {name}; "
                      f"stopping", file=sys.stderr)
                cut = True
                break
            tick["future"] = executor.create_future()
            executor.spin_until_future_complete(tick["future"], timeout_sec=5 * SPIN_TICK)
        for n in nodes:
            n.shutdown(interrupted=stop["signal"] is not None)
        code = max(n.exit_code for n in nodes)
        if stop["signal"] is not None and (cut or not clean_stop_exits_0):
            code = 128 + stop["signal"]
        return code
    finally:
        with bounded_teardown(code):
            if executor is not None:
                executor.shutdown()  # it holds the node handles: they go when it does
                executor = None
            for n in nodes:
                n.destroy_node()
            rclpy.try_shutdown()


def node_main(node_classes, args=None) -> NoReturn:
    """Entry point of a bench node process: :func:`spin_nodes` (a clean stop exits 0, as ROS 2
    launch expects), then the process runs its ``atexit`` handlers (a plug-in's, say) and exits
    at once with that code (stdout and stderr flushed): its work is done, and the interpreter's
    and Fast DDS's exit-time destructors that would follow took 1–3 s on a loaded machine.
    With ``DRIVE_ROS_PROFILE_DIR`` set, the process runs under cProfile (:func:`profiled`)."""
    code = profiled("+".join(cls.role for cls in node_classes), spin_nodes, node_classes, args,
                    clean_stop_exits_0=True)
    finish(code, join_threads=False)


def profiled(label: str, fn, *args, **kwargs):
    """``fn(*args, **kwargs)``; with ``DRIVE_ROS_PROFILE_DIR`` set, under cProfile, dumped to
    ``<that directory>/<label>-<pid>.prof`` (``python -m drive_ros.benchmark --graph-profile``)."""
    target = os.environ.get(PROFILE_ENV)
    if not target:
        return fn(*args, **kwargs)
    import cProfile
    profile = cProfile.Profile()
    try:
        return profile.runcall(fn, *args, **kwargs)
    finally:
        profile.dump_stats(os.path.join(target, f"{label}-{os.getpid()}.prof"))
