"""Speed PI node: every ``speed_control.decimation`` periods, torque reference from the speed error.

It is the one subscriber of ``speed_ref`` (std_msgs/Float64, rad/s, from any publisher;
:mod:`drive_ros.nodes.references`): applied from the speed PI's next update on.
"""
from __future__ import annotations

from drive_ros.core.bench import SpeedStage

from .base import BenchNode, node_main
from .references import WAIT_FOR_PUBLISHERS, ReferenceInput


class SpeedPINode(BenchNode):
    role = "speed_pi"
    NODE_PARAMS = (WAIT_FOR_PUBLISHERS,)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stage = SpeedStage(self.sc)
        self.make_publishers()
        self.subscribe_data("rotor_meas", self.on_rotor)
        self.refs = ReferenceInput(self, self.stage.external_speed)

    def inputs_ready(self) -> bool:
        return self.refs.ready()

    def inputs_missing(self) -> str:
        return self.refs.missing()

    def on_rotor(self, _topic: str, t_ns: int, values) -> None:
        omega = values[1]
        if self.stage.due(t_ns // self.T_s_ns):
            self.publish_records(self.refs.take(t_ns) + self.stage.step(t_ns, omega))

    def finish_run(self, t_end_ns) -> None:
        self.publish_records(self.refs.leftover(int(t_end_ns)))
        super().finish_run(t_end_ns)

    def end_values(self) -> dict:
        return self.refs.end_values()


def main(args=None) -> None:
    node_main([SpeedPINode], args)


if __name__ == "__main__":
    main()
