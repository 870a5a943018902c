"""Reference generator node: the current controller's references when the controller is a node of
the user's own (``controller.external``; README, "A controller node of your own").

Each period it takes the encoder reading of t_k (``rotor_meas``, the period's clock; in speed
control also the speed PI's ``rotor_ref``) and publishes the current reference ``i_s_dq_ref``
stamped t_k, as the built-in controller computes it (:class:`drive_ros.core.bench.ReferenceStage`),
and in torque control the applied torque ``rotor_ref``. In torque control it is the one subscriber
of ``torque_ref``, which it applies from its next period on, exactly as the built-in controller.
"""
from __future__ import annotations

from drive_ros.core.bench import ReferenceStage

from .base import node_main
from .controller import ControllerNode


class ReferenceGeneratorNode(ControllerNode):
    role = "reference_generator"
    MEASURED = ("rotor_meas",)

    def make_stage(self):
        return ReferenceStage(self.sc)

    def compute(self, t_ns: int, inputs: dict) -> list:
        return self.stage.step(t_ns)

    def end_values(self) -> dict:
        return self.refs.end_values() if self.refs is not None else {}


def main(args=None) -> None:
    node_main([ReferenceGeneratorNode], args)


if __name__ == "__main__":
    main()
