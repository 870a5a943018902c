"""Speed PI node: every ``speed_control.decimation`` periods, torque reference from the speed error.

``speed_ref`` (std_msgs/Float64, rad/s) from any publisher is applied from its next update on.
"""
from __future__ import annotations

from drive_ros.core.bench import SpeedStage

from .base import BenchNode, spin_nodes
from .messages import MSG_TYPES, REF_QOS


class SpeedPINode(BenchNode):
    role = "speed_pi"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stage = SpeedStage(self.sc)
        self.make_publishers()
        self.subscribe_data("rotor_meas", self.on_rotor)
        self.create_subscription(MSG_TYPES["scalar"], "speed_ref", self.on_speed_ref, REF_QOS)

    def on_speed_ref(self, msg) -> None:
        problem = self.stage.external_speed(msg.data)
        if problem:
            self.get_logger().warning(problem)

    def on_rotor(self, _topic: str, t_ns: int, values) -> None:
        omega = values[1]
        if self.stage.due(t_ns // self.T_s_ns):
            self.publish_records(self.stage.step(t_ns, omega))


def main(args=None) -> None:
    raise SystemExit(spin_nodes([SpeedPINode], args))


if __name__ == "__main__":
    main()
