"""Player node: republishes a recorded bag, like ``ros2 bag play``.

Messages go out as recorded (the raw CDR bytes, in file order, i.e. by simulated time) on their
topics with their types, reliable and volatile, keeping the last ``DATA_DEPTH`` per topic for
retransmission. Parameters, as ``ros2 bag play`` has them: ``rate`` (2.0 = twice as fast; 0 =
as fast as possible), ``topics`` (string array, empty = all), ``loop``, ``start_offset`` (s into
the bag), ``delay`` (s of wall time before each loop), ``clock`` (Hz: publish the playback time
on ``/clock`` at this wall-clock rate; 0 = no ``/clock``), ``clock_topics_all`` (``/clock`` with
the log time before each message that has a new one), ``remap`` (string array of ``FROM:=TO``:
the bag's topic FROM, or ``/clock``, is published as TO, like ``ros2 bag play --remap``). At a
loop's wrap ``/clock`` jumps back to the start (and stands there during ``delay``), as in rosbag2.
``clock_from_drive``: no pacing by wall time; a message is published once the ``/clock`` of a
running drive (subscribed) has reached its log time (``rate`` does not apply; at once if the
drive is past it; no ``loop``), and discovery has settled once the subscriptions seen are
matched (no ``SETTLE_MIN``/``SETTLE_QUIET``: the drive's time runs meanwhile).

At the end of each loop the player says which share of the recorded rate it reached (log-time
span over wall time): a player that cannot keep up is never silent (a warning below ``SLOW``
of ``rate`` and ``LAG`` behind).

Before playing, the player waits until discovery has settled: at least ``SETTLE_MIN`` after its
publishers exist, the ROS graph it sees unchanged for ``SETTLE_QUIET``, and every subscription of
a played topic (and of ``/clock`` if it publishes it) with a compatible QoS matched; so a
subscriber that exists before the player gets every message. ``wait_for_subscribers`` N also waits
for N matched subscriptions on the played topics together (a subscriber of three of them counts
three), up to ``ready_timeout``. At the end it waits up to ``ACK_TIMEOUT`` for every subscriber to
acknowledge every message. All of it runs in short timer steps, so SIGINT/SIGTERM stop it within a
step (``spin_nodes``).
"""
from __future__ import annotations

import functools
import time

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (QoSCompatibility, QoSProfile, ReliabilityPolicy,
                       qos_check_compatible)
from rosgraph_msgs.msg import Clock as ClockMsg

from drive_ros.bag.reader import BagError, BagReader, message_class
from drive_ros.core.scenario import QUOTE, quote

from .base import EXIT_CONFIG, EXIT_FAULT, ConfigError, node_main
from .messages import DATA_QOS, stamp

SETTLE_MIN = 2.0  # s (wall) after the publishers exist before playing
SETTLE_QUIET = 1.0  # s (wall) without a change of the ROS graph before playing
STEP = 0.02  # s (wall) one timer callback may publish for
TICK = 0.002  # s (wall) timer period while playing
CHECK = 0.05  # s (wall) timer period while waiting (discovery, delay, acknowledgments)
ACK_TIMEOUT = 10.0  # s (wall) to wait at the end for every acknowledgment
MAX_NAMED = 20  # topics named in an error
PRELOAD_BYTES = 256 * 2**20  # message data kept in memory to play (else read while playing)
BATCH = 64  # messages published between two readings of the wall clock
SLOW, LAG = 0.95, 0.25  # below this share of the asked rate and this many s (wall) behind
# the recorded timing at the end of a loop, the rate reached is a warning


class PlayerNode(Node):
    role = "player"

    def __init__(self, **kwargs):
        super().__init__("player", **kwargs)
        self.bag_dir = self._param("bag_dir", Parameter.Type.STRING, "")
        self.rate = self._param("rate", Parameter.Type.DOUBLE, 1.0)
        wanted = list(self._param("topics", Parameter.Type.STRING_ARRAY, []))
        self.loop = self._param("loop", Parameter.Type.BOOL, False)
        self.wait_subs = self._param("wait_for_subscribers", Parameter.Type.INTEGER, 0)
        self.ready_timeout = self._param("ready_timeout", Parameter.Type.DOUBLE, 60.0)
        self.start_offset = self._param("start_offset", Parameter.Type.DOUBLE, 0.0)
        self.delay = self._param("delay", Parameter.Type.DOUBLE, 0.0)
        self.clock_hz = self._param("clock", Parameter.Type.DOUBLE, 0.0)
        self.clock_all = self._param("clock_topics_all", Parameter.Type.BOOL, False)
        remap = self._remap(self._param("remap", Parameter.Type.STRING_ARRAY, []))
        self.follow = self._param("clock_from_drive", Parameter.Type.BOOL, False)
        if self.follow and (self.clock_hz or self.clock_all):
            raise ConfigError("player: clock_from_drive follows the drive's /clock; it cannot "
                              "also publish /clock (clock, clock_topics_all)")
        if self.follow and self.loop:
            raise ConfigError("player: clock_from_drive cannot loop (the drive's time does not "
                              "go back)")
        for name, value in (("rate", self.rate), ("start_offset", self.start_offset),
                            ("delay", self.delay), ("clock", self.clock_hz),
                            ("ready_timeout", self.ready_timeout)):
            if not 0.0 <= value < float("inf"):
                raise ConfigError(f"player: {name} must be finite and >= 0, got {value}")
        try:
            self.bag = BagReader(self.bag_dir)
            warning, topics = self.bag.warning(), self.bag.topics
        except BagError as exc:
            raise ConfigError(str(exc)) from None
        if warning:
            self.get_logger().warning(warning)
        missing = [t for t in wanted if t not in topics]
        if missing:
            raise ConfigError(f"player: topics not in the bag: {', '.join(missing[:MAX_NAMED])}")
        self.topics = [t for t in topics if not wanted or t in wanted]
        unknown = [t for t in remap if t not in (*self.topics, "/clock")]
        if unknown:
            raise ConfigError(f"player: remap {quote(unknown[0])}: not a played topic (nor "
                              f"/clock)")
        self.t0_bag = self.bag.start_ns + round(self.start_offset * 1e9)
        if not any(topics[t].message_count for t in self.topics):
            raise ConfigError(f"player: nothing to play: no messages on {self._named()}")
        if self.t0_bag > self.bag.end_ns:
            raise ConfigError(f"player: start_offset {self.start_offset} s is past the end of "
                              f"the bag ({(self.bag.end_ns - self.bag.start_ns) / 1e9:.6f} s)")
        try:  # every chunk it will play, checked before anything is published
            self._loaded = self._load()
        except BagError as exc:
            raise ConfigError(str(exc)) from None
        self.pubs = {}
        for t in self.topics:
            try:
                cls = message_class(topics[t].type)
            except LookupError as exc:
                raise ConfigError(f"player: topic {quote(t)}: {exc}; choose other topics") \
                    from None
            try:
                self.pubs[t] = self.create_publisher(cls, remap.get(t, t), DATA_QOS)
            except InvalidTopicNameException:
                raise ConfigError(f"player: the bag's topic {quote(t)} is not a valid ROS topic "
                                  f"name; choose other topics (--topics) or --remap it") from None
        self.clock_pub = self.create_publisher(ClockMsg, remap.get("/clock", "/clock"),
                                               DATA_QOS) \
            if self.clock_hz or self.clock_all else None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(CHECK, self.step, clock=steady)
        self._fast = self.create_timer(TICK, self.step, clock=steady)  # while playing
        self._fast.cancel()
        if self.clock_hz:
            self.create_timer(1.0 / self.clock_hz, self.publish_clock, clock=steady)
        self._drive_ns = -1  # the drive's /clock (ns), clock_from_drive
        if self.follow:
            self.create_subscription(ClockMsg, "/clock", self.on_drive_clock, QoSProfile(
                depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))  # as rclpy's time source
        self.done = False
        self.exit_code = 0
        self.published = 0
        self._published0 = 0  # self.published when the loop in progress began
        self.loops = 0
        self.state = "discovery"
        self.t_created = time.monotonic()
        self._graph_seen = None
        self._graph_changed = self.t_created
        self._until = 0.0  # end of the delay (wall), or of the acknowledgment wait
        self._messages = None  # (topic, log ns, CDR bytes) of the loop in progress
        self._next = None  # the message waiting for its time
        self._t0_wall = 0.0
        self._t_play = None  # playback time (bag ns) once playing
        self._last_clock = None  # the last log time published on /clock (clock_topics_all)
        wait = f" and {self.wait_subs} subscription(s)" if self.wait_subs else ""
        self.get_logger().info(f"waiting for discovery to settle{wait} on {self._named()}")

    def _load(self) -> list[tuple[str, int, bytes]] | None:
        """Read every message to play once (each chunk checked): ``(topic, log ns, CDR
        bytes)`` from ``start_offset`` on, kept for playing if their data take at most
        ``PRELOAD_BYTES`` (else None: each loop reads the file again as it plays)."""
        kept, size = [], 0
        for m in self.bag.messages(self.topics):
            if m.log_ns < self.t0_bag or kept is None:
                continue
            size += len(m.data)
            if size > PRELOAD_BYTES:
                kept = None
            else:
                kept.append((m.topic, m.log_ns, m.data))
        return kept

    @staticmethod
    def _remap(rules) -> dict[str, str]:
        """``["FROM:=TO", ...]`` -> ``{FROM: TO}``, FROM made absolute as the bag's names are."""
        out = {}
        for rule in rules:
            old, sep, new = rule.partition(":=")
            if not (sep and old and new):
                raise ConfigError(f"player: remap {quote(rule)}: expected FROM:=TO")
            out["/" + old.lstrip("/")] = new
        return out

    def _param(self, name, ptype, default):
        self.declare_parameter(name, ptype)
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return default

    def _named(self) -> str:
        more = len(self.topics) - MAX_NAMED
        return ", ".join(t if len(t) <= QUOTE else quote(t) for t in self.topics[:MAX_NAMED]) + (
            f" and {more} more" if more > 0 else "")

    # -- one step of the state machine (a timer callback: short, so signals are handled) ------
    def step(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        try:
            if self.state == "discovery":
                self._discover(now)
            elif self.state == "delay" and now >= self._until:
                self._start_loop(now)
            elif self.state == "playing":
                self._play(now)
            elif self.state == "acks":
                self._acks(now)
        except BagError as exc:  # the file changed since it was read
            self.fail(str(exc), EXIT_CONFIG)

    def _discover(self, now: float) -> None:
        compatible, graph = {}, [tuple(sorted(self.get_node_names_and_namespaces()))]
        pubs = self.pubs | ({"/clock": self.clock_pub} if self.clock_pub is not None else {})
        for t, pub in pubs.items():
            subs = [s for s in self.get_subscriptions_info_by_topic(pub.topic_name)
                    if qos_check_compatible(DATA_QOS, s.qos_profile)[0]
                    != QoSCompatibility.ERROR]
            compatible[t] = len(subs)
            graph.append((t, len(subs), pub.get_subscription_count()))
        if graph != self._graph_seen:
            self._graph_seen, self._graph_changed = graph, now
        matched = sum(pub.get_subscription_count() for pub in self.pubs.values())
        quiet = self.follow or (now - self.t_created >= SETTLE_MIN and
                                now - self._graph_changed >= SETTLE_QUIET)  # a drive's time runs on
        settled = quiet and all(pubs[t].get_subscription_count() >= n
                                for t, n in compatible.items())
        if settled and matched >= self.wait_subs:
            self.get_logger().info(f"discovery settled: {matched} subscription(s) on the played "
                                   f"topics; playing {self.bag_dir}")
            self._enter_delay(now)
        elif now - self.t_created > max(self.ready_timeout, SETTLE_MIN + SETTLE_QUIET):
            have = ", ".join(f"{t} {p.get_subscription_count()}" for t, p in self.pubs.items()
                             if p.get_subscription_count()) or "none"
            what = (f"{self.wait_subs} subscription(s) on the played topics ({self._named()}) "
                    f"did not appear within {self.ready_timeout:g} s; matched: {have}"
                    if settled else f"discovery did not settle within {self.ready_timeout:g} s "
                                    f"on {self._named()}")
            self.fail(f"{what}; not playing")

    def _enter_delay(self, now: float) -> None:
        self.state, self._until, self._t_play = "delay", now + self.delay, self.t0_bag

    def _start_loop(self, now: float) -> None:
        self.state, self._t0_wall, self._t_play = "playing", now, self.t0_bag
        self._published0 = self.published
        self._fast.reset()
        self._messages = iter(self._loaded) if self._loaded is not None else (
            (m.topic, m.log_ns, m.data) for m in self.bag.messages(self.topics)
            if m.log_ns >= self.t0_bag)
        self._next = None
        self._last_clock = None
        self._play(now)

    def _due(self, now: float) -> float:
        """The latest log time (bag ns) due at wall time ``now``: the drive's ``/clock``
        (clock_from_drive), the wall time since the loop began times ``rate``, or no limit."""
        if self.follow:
            return self._drive_ns
        if self.rate > 0:
            return self.t0_bag + round((now - self._t0_wall) * self.rate * 1e9)
        return float("inf")

    def _play(self, now: float) -> None:
        """Publish the messages due (for at most ``STEP`` of wall time): their raw CDR bytes,
        compared by log time as integers, the wall clock read every ``BATCH`` messages."""
        deadline, due, n = now + STEP, self._due(now), 0
        pubs, clock_all = self.pubs, self.clock_all
        try:
            while True:
                message = self._next or next(self._messages, None)
                if message is None:
                    self.published, n = self.published + n, 0
                    return self._end_loop()
                log_ns = message[1]
                if log_ns > due:
                    self._next = message
                    self._t_play = max(self._t_play, due)
                    return
                if clock_all and log_ns != self._last_clock:
                    self.clock_pub.publish(ClockMsg(clock=stamp(log_ns)))
                    self._last_clock = log_ns
                pubs[message[0]].publish(message[2])
                n += 1
                self._t_play, self._next = log_ns, None
                if n % BATCH == 0:
                    now = time.monotonic()
                    if now > deadline:
                        return
                    due = self._due(now)
        finally:
            self.published += n

    def on_drive_clock(self, msg: ClockMsg) -> None:
        """clock_from_drive: the drive's simulated time; what it has reached is published."""
        self._drive_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if self.state == "playing" and not self.done:
            self.step()

    def _reached(self) -> None:
        """Log the share of the recorded rate this loop reached (a warning below ``SLOW``)."""
        wall = time.monotonic() - self._t0_wall
        span = (self._t_play - self.t0_bag) / 1e9
        if self.follow or self.rate == 0 or wall <= 0 or span <= 0:
            return
        reached = span / wall
        line = (f"play: {reached:.2f}x of the recorded rate reached (asked {self.rate:g}); "
                f"{self.published - self._published0} messages in {wall:.3g} s of wall time")
        if reached < SLOW * self.rate and wall - span / self.rate > LAG:
            self.get_logger().warning(f"{line}: this player cannot publish faster here; "
                                      f"play fewer topics (--topics) to keep the rate")
        else:
            self.get_logger().info(line)

    def _end_loop(self) -> None:
        now = time.monotonic()
        self._reached()
        self.loops += 1
        self._fast.cancel()
        if self.loop:
            if self.clock_pub is not None:
                self.get_logger().info(f"loop {self.loops} done: /clock jumps back to "
                                       f"{self.t0_bag / 1e9:.6f} s")
            self._enter_delay(now)
        else:
            self.state, self._until = "acks", now + ACK_TIMEOUT

    def _acks(self, now: float) -> None:
        pending = [t for t, pub in self.pubs.items()
                   if not pub.wait_for_all_acked(Duration(nanoseconds=1_000_000))]
        if not pending:
            self.get_logger().info(f"played {self.published} messages from {self.bag_dir}")
            self.done = True
        elif now >= self._until:
            self.get_logger().warning(
                f"played {self.published} messages; after {ACK_TIMEOUT:g} s not every "
                f"subscriber had acknowledged every message of {', '.join(pending[:MAX_NAMED])} "
                f"(a subscriber too slow, or gone)")
            self.done = True

    def publish_clock(self) -> None:
        """``clock`` Hz: the playback time (bag ns), once the first loop has begun."""
        if not self.done and self._t_play is not None:
            if self.state == "playing" and self.rate > 0:
                self._t_play = max(self._t_play, self.t0_bag + round(
                    (time.monotonic() - self._t0_wall) * self.rate * 1e9))
            self.clock_pub.publish(ClockMsg(clock=stamp(self._t_play)))

    def fail(self, text: str, code: int = EXIT_FAULT) -> None:
        self.get_logger().error(text)
        self.exit_code, self.done = code, True

    def request_stop(self, reason: str) -> None:
        """SIGINT/SIGTERM: stop at once (spin_nodes calls this on every node), saying the rate
        reached so far."""
        if self.state == "playing" and not self.done:
            self._reached()
        self.done = True

    def shutdown(self, interrupted: bool) -> None:
        """Nothing to close (spin_nodes calls this on every node)."""


def player(parameters: dict) -> functools.partial:
    """A PlayerNode factory for ``spin_nodes`` with these parameter values (no ROS argument
    parsing: a bag path is never read as YAML)."""
    return functools.partial(PlayerNode, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])


def main(args=None) -> None:
    node_main([PlayerNode], args)


if __name__ == "__main__":
    main()
