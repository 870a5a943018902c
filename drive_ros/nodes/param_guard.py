"""Who sets a bench node's parameters, from the parameter services' introspection events.

rclpy does not tell a parameter callback who called; the service's introspection events do:
each ``<node>/set_parameters[_atomically]/_service_event`` message carries the client's GID
(its first 12 bytes are the caller's DDS participant), the request and the response. The node
names of that participant come from the ROS graph (the publishers it has on ``/rosout`` and
``/parameter_events``; a caller that has neither is ``(name not in the graph)``).
"""
from __future__ import annotations

import time

from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.service_introspection import ServiceIntrospectionState
from service_msgs.msg import ServiceEventInfo

EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE)
NODE_TOPICS = ("/rosout", "/parameter_events")  # every rclpy node publishes on these
UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"  # the graph's name of an endpoint before its node is known


def participant_node_names(node: Node, part: bytes, topics=NODE_TOPICS) -> set[str]:
    """The ROS nodes of DDS participant ``part`` (GUID prefix) that publish on ``topics`` and
    whose names the graph knows already, e.g. ``{"/my_pi"}``."""
    return {f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            for topic in topics for info in node.get_publishers_info_by_topic(topic)
            if bytes(info.endpoint_gid[:12]) == part and info.node_name != UNKNOWN_NAME}


def participant_nodes(node: Node, part: bytes, topics=NODE_TOPICS) -> str:
    """``participant_node_names`` with the participant, for messages:
    ``/my_pi (participant 010f…)``."""
    names = ", ".join(sorted(participant_node_names(node, part, topics)))
    return f"{names or '(name not in the graph)'} (participant {part.hex()})"


class ParameterAudit:
    """Logs every ``set_parameters`` call on ``node`` with its caller and result, once the graph
    names the caller's node (at most ``NAME_WAIT`` s later; at the end of the run at most
    ``END_NAME_WAIT`` s); ``changes``: the accepted ones, ``{name: "value (set by caller)"}``.
    The caller's participant is always given; its node name is what the graph knows by then
    (discovery on a loaded machine can take seconds)."""

    NAME_WAIT = 30.0  # s (wall)
    END_NAME_WAIT = 2.0  # s (wall)

    def __init__(self, node: Node):
        self.node = node
        self.changes: dict[str, str] = {}
        self.refused = 0
        self._requests: dict[tuple, list] = {}  # (client GID, sequence) -> [(name, value)]
        self._answered: list[tuple] = []  # (participant, wall time, [(name, value, result)])
        self._refusals_logged: set[bytes] = set()
        fq = node.get_fully_qualified_name()
        for srv_type, name in ((SetParameters, "set_parameters"),
                               (SetParametersAtomically, "set_parameters_atomically")):
            srv = next(s for s in node.services
                       if s.service_name.strip("/") == f"{fq}/{name}".strip("/"))
            srv.configure_introspection(node.get_clock(), EVENT_QOS,
                                        ServiceIntrospectionState.CONTENTS)
            node.create_subscription(srv_type.Event, f"{fq}/{name}/_service_event",
                                     self._on_event, EVENT_QOS)
        node.create_timer(0.2, self._report, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_event(self, msg) -> None:
        key = (bytes(msg.info.client_gid), msg.info.sequence_number)
        if msg.info.event_type == ServiceEventInfo.REQUEST_RECEIVED and msg.request:
            self._requests[key] = [(p.name, parameter_value_to_python(p.value))
                                   for p in msg.request[0].parameters]
            return
        params = self._requests.pop(key, None)
        if msg.info.event_type != ServiceEventInfo.RESPONSE_SENT or not msg.response or \
                params is None:
            return
        resp = msg.response[0]
        results = resp.results if hasattr(resp, "results") else [resp.result] * len(params)
        self._answered.append((key[0][:12], time.monotonic(),
                               [(n, v, r) for (n, v), r in zip(params, results)]))
        self._report()

    def _report(self, now: bool = False) -> None:
        """Log the answered calls whose caller the graph names (all of them if ``now``)."""
        log = self.node.get_logger()
        for item in list(self._answered):
            part, t, calls = item
            if not (now or participant_node_names(self.node, part)
                    or time.monotonic() - t > self.NAME_WAIT):
                continue
            self._answered.remove(item)
            who = participant_nodes(self.node, part)
            for name, value, result in calls:
                if result.successful:
                    self.changes[name] = f"{value} (set by {who})"
                    log.warning(f"parameter {name} set to {value} by {who}")
                    continue
                self.refused += 1
                if part not in self._refusals_logged:
                    self._refusals_logged.add(part)
                    log.warning(f"parameter {name} = {value} from {who} refused: "
                                f"{result.reason}; further refusals of this caller are counted")

    def end_values(self) -> dict:
        """For the node's end marker: ``param/<name>`` per accepted change, refusals. Waits up
        to ``END_NAME_WAIT`` s for the graph to name callers it does not name yet."""
        deadline = time.monotonic() + self.END_NAME_WAIT
        while time.monotonic() < deadline and any(
                not participant_node_names(self.node, part) for part, _, _ in self._answered):
            time.sleep(0.05)  # the graph cache is filled by the middleware's own threads
        self._report(now=True)
        values = {f"param/{name}": text for name, text in sorted(self.changes.items())}
        return values | ({"param_refused": self.refused} if self.refused else {})
