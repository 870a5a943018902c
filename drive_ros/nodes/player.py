"""Player node: republishes a recorded bag with ``/clock``, like ``ros2 bag play --clock``.

Messages go out as recorded (the raw CDR bytes, in file order, i.e. by simulated time), on their
topics with their types; ``/clock`` follows the log time of every message. ``rate`` scales the
pace against wall time (2.0 = twice as fast, 0 = as fast as possible). Parameters: ``bag_dir``,
``rate``, ``topics`` (string array, empty = all), ``loop``, ``wait_for_subscribers`` (each
publisher waits for that many subscribers first, up to ``ready_timeout`` s).
"""
from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from drive_ros.bag.reader import _message_class, bag_info, read_raw

from .base import spin_nodes
from .messages import DATA_QOS, REF_QOS, stamp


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
        info = bag_info(self.bag_dir)
        self.topics = [t for t in info["topics"] if not wanted or t in wanted]
        self.pubs = {t: self.create_publisher(_message_class(info["topics"][t]["type"]), t,
                                              DATA_QOS if info["topics"][t]["type"].endswith(
                                                  "Stamped") or "JointState" in
                                              info["topics"][t]["type"] else REF_QOS)
                     for t in self.topics}
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", DATA_QOS)
        self.done = False
        self.exit_code = 0
        self.published = 0
        self.create_timer(0.02, self.start, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.started = False
        self.t_created = time.monotonic()

    def _param(self, name, ptype, default):
        self.declare_parameter(name, ptype)
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return default

    def start(self) -> None:
        if self.started:
            return
        if any(p.get_subscription_count() < self.wait_subs for p in self.pubs.values()):
            if time.monotonic() - self.t_created > self.ready_timeout:
                self.get_logger().error("subscribers did not appear; not playing")
                self.exit_code, self.done = 1, True
            return
        self.started = True
        while True:
            self.play_once()
            if not self.loop:
                break
        self.get_logger().info(f"played {self.published} messages from {self.bag_dir}")
        self.done = True

    def play_once(self) -> None:
        t0_bag, t0_wall, last_clock = None, time.monotonic(), None
        for topic, _type, log_ns, _pub_ns, _seq, data in read_raw(self.bag_dir, self.topics):
            if t0_bag is None:
                t0_bag = log_ns
            if self.rate > 0:
                delay = t0_wall + (log_ns - t0_bag) / 1e9 / self.rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if log_ns != last_clock:
                self.clock_pub.publish(ClockMsg(clock=stamp(log_ns)))
                last_clock = log_ns
            self.pubs[topic].publish(data)
            self.published += 1

    def request_stop(self, reason: str) -> None:
        """SIGINT/SIGTERM: stop playing (spin_nodes calls this on every node)."""
        self.done = True

    def shutdown(self, interrupted: bool) -> None:
        """Nothing to close (spin_nodes calls this on every node)."""


def main(args=None) -> None:
    raise SystemExit(spin_nodes([PlayerNode], args))


if __name__ == "__main__":
    main()
