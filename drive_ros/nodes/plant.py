"""Plant node: machine, inverter and load drive; publishes ``/clock`` and owns simulated time.

Period k: publish ``/clock`` = t_k and the analog signals of t_k, wait for the command stamped
t_k+1, integrate [t_k, t_k+1) under the held voltage, hold the new command (after the inverter
limit). A command that does not arrive within ``command_timeout`` (wall s) is a fault: the run
ends with exit code 1 and the fault in the end marker.
"""
from __future__ import annotations

import time

from rosgraph_msgs.msg import Clock as ClockMsg

from drive_ros.core.bench import PlantStage, n_periods

from .base import BenchNode, spin_nodes
from .messages import CONTROL_QOS, DATA_QOS, MSG_TYPES, stamp


class PlantNode(BenchNode):
    role = "plant"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stage = PlantStage(self.sc)
        self.K = n_periods(self.sc)
        self.k = 0
        self.make_publishers()
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", DATA_QOS)
        self.subscribe_data(self.stage.command_topic, self.on_command)
        self.create_subscription(MSG_TYPES["status"], "graph_ready", self.on_ready_marker,
                                 CONTROL_QOS)
        self.ready_roles: set[str] = set()
        self.running = False
        self.last_period_wall = time.monotonic()
        self.progress_every = max(1, self.K // 10)
        self.create_timer(0.1, self.watchdog, clock=self.steady)

    def on_ready_marker(self, msg) -> None:
        self.ready_roles.update(s.name for s in msg.status)

    def inputs_ready(self) -> bool:
        return all(r in self.ready_roles for r in self.roles if r != self.role)

    def inputs_missing(self) -> str:
        missing = [r for r in self.roles if r != self.role and r not in self.ready_roles]
        return f"; roles not ready: {missing}" if missing else ""

    def on_ready(self) -> None:
        self.running = True
        self.t_first_period = time.monotonic()
        self.get_logger().info(f"graph ready ({', '.join(self.roles)}); running {self.K} periods")
        self.publish_period()

    def publish_period(self) -> None:
        t = self.stage.t_ns
        self.clock_pub.publish(ClockMsg(clock=stamp(t)))
        self.publish_records(self.stage.outputs())
        self.last_period_wall = time.monotonic()

    def on_command(self, _topic: str, t_ns: int, values) -> None:
        if not self.running:
            return
        expected = self.stage.t_ns + self.T_s_ns
        if t_ns != expected:
            self.get_logger().warning(f"command stamped {t_ns} ns ignored (expected {expected})")
            return
        self.stage.command(values)
        self.k += 1
        if self.k % self.progress_every == 0:
            self.get_logger().info(f"progress {self.k}/{self.K} periods "
                                   f"({100 * self.k // self.K} %)")
        if self.k >= self.K:
            self.running = False
            self.end(t_ns)
        else:
            self.publish_period()

    def end(self, t_ns: int, fault: str = "") -> None:
        loop_s = time.monotonic() - self.t_first_period
        self.publish_run_end(t_ns, {"t_end_ns": t_ns, "periods": self.k, "fault": fault,
                                    "loop_wall_s": loop_s},
                             level=2 if fault else 0, message=fault)
        self.mark_ended()
        if "recorder" not in self.roles:
            self.done = True

    def watchdog(self) -> None:
        if self.running and time.monotonic() - self.last_period_wall > self.command_timeout:
            self.running = False
            fault = (f"command for t={self.stage.t_ns + self.T_s_ns} ns missing after "
                     f"{self.command_timeout} s")
            self.get_logger().error(fault)
            self.exit_code = 1
            self.end(self.stage.t_ns, fault)

    def on_run_end(self, role: str) -> None:
        if role == "recorder":
            self.done = True


def main(args=None) -> None:
    raise SystemExit(spin_nodes([PlantNode], args))


if __name__ == "__main__":
    main()
