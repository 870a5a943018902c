"""Current sensor node: A/D model of the phase currents and the encoder (Fig. 2.4)."""
from __future__ import annotations

from drive_ros.core.bench import SensorStage
from drive_ros.core.stepper import sensor_rng

from .base import BenchNode, StampJoiner, node_main


class CurrentSensorNode(BenchNode):
    role = "current_sensor"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stage = SensorStage(self.sc, sensor_rng(self.sc.seed))
        self.make_publishers()
        topics = ("i_s_abc", "rotor_state")
        inputs = frozenset(topics)
        self.joiner = StampJoiner(lambda t: inputs, self.on_period)
        for topic in topics:
            self.subscribe_data(topic, self.joiner.add)

    def on_period(self, t_ns: int, inputs: dict) -> None:
        rotor = inputs["rotor_state"]
        self.publish_records(self.stage.measure(t_ns, inputs["i_s_abc"], rotor[0], rotor[1]))


def main(args=None) -> None:
    node_main([CurrentSensorNode], args)


if __name__ == "__main__":
    main()
