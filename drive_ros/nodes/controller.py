"""Controller node: current control law chosen by the scenario (``controller.type``).

Subscribes the measurement of t_k (and, in speed control, the speed PI's ``rotor_ref``), publishes
u[k+1] stamped t_k+1. ``torque_ref`` (std_msgs/Float64, N·m) from any publisher is applied from the
next period on; non-finite values are rejected and logged, the last valid value is kept.

A controller that fails (``ControllerError``: a plug-in that cannot be built, raises or returns
garbage) is logged with its class and period and publishes nothing more; the plant's watchdog then
puts the inverter into its safe state and ends the run, and this node's end marker carries the
error (``fault``), so the run exits 1 with a closed bag.
"""
from __future__ import annotations

from drive_ros.core.bench import ControllerError, ControllerStage, compute_time_stats

from .base import EXIT_FAULT, BenchNode, StampJoiner, spin_nodes
from .messages import MSG_TYPES, REF_QOS


class ControllerNode(BenchNode):
    role = "controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stage = ControllerStage(self.sc)
        self.error = ""  # the ControllerError that stopped this controller
        self.make_publishers()
        inputs = ["i_s_abc_meas", "rotor_meas"]
        if self.stage.speed_mode:
            inputs.append("rotor_ref")
            dec_ns = self.sc["speed_control"]["decimation"] * self.T_s_ns
            with_ref = ("i_s_abc_meas", "rotor_meas", "rotor_ref")
            required = lambda t: with_ref if t % dec_ns == 0 else with_ref[:2]  # noqa: E731
        else:
            required = lambda t: ("i_s_abc_meas", "rotor_meas")  # noqa: E731
        self.joiner = StampJoiner(required, self.on_period)
        for topic in inputs:
            self.subscribe_data(topic, self.joiner.add)
        self.create_subscription(MSG_TYPES["scalar"], "torque_ref", self.on_torque_ref, REF_QOS)

    def on_torque_ref(self, msg) -> None:
        problem = self.stage.external_torque(msg.data)
        if problem:
            self.get_logger().warning(problem)
        else:
            self.get_logger().info(f"torque_ref {msg.data} N·m applied from the next period on")

    def on_period(self, t_ns: int, inputs: dict) -> None:
        if self.error:
            return
        if "rotor_ref" in inputs:
            _, w_ref, tau_ref = inputs["rotor_ref"]
            self.stage.speed_reference(w_ref, tau_ref)
        i_meas, rotor = inputs["i_s_abc_meas"], inputs["rotor_meas"]
        try:
            recs = self.stage.step(t_ns, i_meas, rotor[0], rotor[1])
        except ControllerError as exc:
            self.error, self.exit_code = str(exc), EXIT_FAULT
            self.get_logger().error(self.error)
            return
        self.publish_records(recs)

    def end_values(self) -> dict:
        budget = self.sc["T_s"] - self.sc["sensor"]["conversion_time"]
        stats = compute_time_stats(self.stage.compute_ns, budget)
        return {f"compute/{k}": v for k, v in stats.items()} | (
            {"fault": self.error} if self.error else {})


def main(args=None) -> None:
    raise SystemExit(spin_nodes([ControllerNode], args))


if __name__ == "__main__":
    main()
