"""Controller node: current control law chosen by the scenario (``controller.type``).

Subscribes the measurement of t_k (and, in speed control, the speed PI's ``rotor_ref``), publishes
u[k+1] stamped t_k+1. In torque control it is the one subscriber of ``torque_ref``
(std_msgs/Float64, N·m, from any publisher; :mod:`drive_ros.nodes.references`): applied from the
next period on; non-finite values are rejected and logged, the last valid value is kept.

A controller that fails (``ControllerError``: a plug-in that cannot be built, raises or returns
garbage) is logged with its class and period and publishes nothing more; it asks the plant to
stop with a fault, so the plant puts the inverter into its safe state at once (as its watchdog
would) and ends the run, and this node's end marker carries the error (``fault``): the run exits
1 with a closed bag.
"""
from __future__ import annotations

from drive_ros.core.bench import ControllerError, ControllerStage, compute_time_stats

from .base import EXIT_FAULT, BenchNode, StampJoiner, node_main
from .references import WAIT_FOR_PUBLISHERS, ReferenceInput


class ControllerNode(BenchNode):
    role = "controller"
    NODE_PARAMS = (WAIT_FOR_PUBLISHERS,)
    MEASURED = ("i_s_abc_meas", "rotor_meas")  # the inputs of every period

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stage = self.make_stage()
        self.error = ""  # the ControllerError that stopped this controller
        self.make_publishers()
        inputs = list(self.MEASURED)
        measured = frozenset(self.MEASURED)
        if self.stage.speed_mode:
            inputs.append("rotor_ref")
            dec_ns = self.sc.speed_control.decimation * self.T_s_ns
            with_ref = measured | {"rotor_ref"}
            required = lambda t: with_ref if t % dec_ns == 0 else measured  # noqa: E731
        else:
            required = lambda t: measured  # noqa: E731
        self.joiner = StampJoiner(required, self.on_period)
        for topic in inputs:
            self.subscribe_data(topic, self.joiner.add)
        self.refs = (None if self.stage.speed_mode
                     else ReferenceInput(self, self.stage.external_torque))

    def make_stage(self):
        return ControllerStage(self.sc)

    def compute(self, t_ns: int, inputs: dict) -> list:
        """The records of the period of ``t_ns`` from its inputs."""
        i_meas, rotor = inputs["i_s_abc_meas"], inputs["rotor_meas"]
        return self.stage.step(t_ns, i_meas, rotor[0], rotor[1])

    def inputs_ready(self) -> bool:
        return self.refs is None or self.refs.ready()

    def inputs_missing(self) -> str:
        return "" if self.refs is None else self.refs.missing()

    def on_period(self, t_ns: int, inputs: dict) -> None:
        if self.error:
            return
        if "rotor_ref" in inputs:
            _, w_ref, tau_ref = inputs["rotor_ref"]
            self.stage.speed_reference(w_ref, tau_ref)
        relays = self.refs.take(t_ns) if self.refs is not None else []
        try:
            recs = self.compute(t_ns, inputs)
        except ControllerError as exc:
            self.error, self.exit_code = str(exc), EXIT_FAULT
            self.get_logger().error(self.error)
            self.request_stop(f"controller failed: {self.error}", fault=True)
            return
        self.publish_records(relays + recs)

    def finish_run(self, t_end_ns) -> None:
        if self.refs is not None:
            self.publish_records(self.refs.leftover(int(t_end_ns)))
        super().finish_run(t_end_ns)

    def end_values(self) -> dict:
        budget = self.sc.T_s - self.sc.sensor.conversion_time
        stats = compute_time_stats(self.stage.compute_ns, budget)
        values = {f"compute/{k}": v for k, v in stats.items()}
        if self.error:
            values["fault"] = self.error
        return values | (self.refs.end_values() if self.refs is not None else {})


def main(args=None) -> None:
    node_main([ControllerNode], args)


if __name__ == "__main__":
    main()
