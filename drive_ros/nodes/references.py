"""External references (``torque_ref``/``speed_ref`` from a user's ``ros2 topic pub``): taken by
the one role that applies them, applied from one well-defined period on, and recorded.

The consuming role (the controller in torque control, the speed PI in speed control) is the only
subscriber of the topic in the run, so a publisher that waits for one matched subscription
(``ros2 topic pub --once``) waits for this one. Its message arrives if this node, in turn, has
discovered the publisher before the publisher exits (``--keep-alive``, 0.1 s by default); a
publisher that leaves earlier loses it in DDS (README, "References from outside"). Every message
received is queued; at its next
period (the speed PI: its next update) the node applies the queue in order (the last valid value
wins) and republishes each message on the topic's relay, stamped with that period, for the
recorder — which records it under the topic's own name with that log time. Gaps in a
publisher's sequence numbers (a burst beyond the queue depth) are counted as dropped and logged.
"""
from __future__ import annotations

import math
from collections.abc import Callable

from rclpy.event_handler import SubscriptionEventCallbacks

from .base import BenchNode, Param, participant, subscribe_with_info
from .messages import MSG_TYPES, REF_QOS

WAIT_FOR_PUBLISHERS = Param(
    "wait_for_publishers", 0, "arm only after this many publishers of the external reference "
    "(torque_ref or speed_ref, matching type) have matched, e.g. a `ros2 topic pub` started "
    "first", range=(0, 1000))


class ReferenceInput:
    """The external reference input of a consuming node (``node.topics`` has it)."""

    def __init__(self, node: BenchNode,
                 apply: Callable[[float], tuple[float | None, str | None]]):
        self.node = node
        self.apply = apply
        self.topic = next(t for t in node.topics.values()
                          if t.publisher == "external" and node.role in t.subscribers)
        self.queue: list[float] = []
        self.last_seq: dict[bytes, int] = {}
        self.stats = {"received": 0, "applied": 0, "rejected": 0, "dropped": 0, "not_applied": 0,
                      "unheard": 0}
        self.matched_total = 0  # publishers that ever matched (a `pub --once` may be gone)
        events = SubscriptionEventCallbacks(matched=self._on_matched)
        subscribe_with_info(node, MSG_TYPES["scalar"], self.topic.name, self._on_message,
                            REF_QOS, event_callbacks=events)

    def _on_matched(self, status) -> None:
        self.matched_total = max(self.matched_total, status.total_count)
        if status.current_count == 0:  # all publishers gone: did each deliver something?
            unheard = self.matched_total - len(self.last_seq)
            if unheard > self.stats["unheard"]:
                self.node.get_logger().warning(
                    f"{unheard - self.stats['unheard']} {self.topic.name} publisher(s) matched "
                    f"and left without any message reaching the run: a message published right "
                    f"before a publisher exits can be lost in DDS (wait for its acknowledgment, "
                    f"e.g. publisher.wait_for_all_acked(), before exiting)")
                self.stats["unheard"] = unheard

    def _on_message(self, msg, info: dict) -> None:
        gid = bytes(info["publisher_gid"]["data"])
        seq = info.get("publication_sequence_number") or 0
        last = self.last_seq.get(gid)
        if last is not None and seq > last + 1:
            self.stats["dropped"] += seq - last - 1
            self.node.get_logger().warning(
                f"{seq - last - 1} {self.topic.name} messages of publisher "
                f"{participant(info).hex()} dropped (a burst beyond the queue depth "
                f"{REF_QOS.depth}); the newest are kept")
        self.last_seq[gid] = max(seq, last or 0)
        self.stats["received"] += 1
        self.queue.append(msg.data)

    def take(self, t_ns: int) -> list:
        """Apply the queued messages from the period of ``t_ns`` on; their relay records."""
        recs = []
        for value in self.queue:
            applied, note = self.apply(value)
            if applied is None:
                self.stats["rejected"] += 1
                self.node.get_logger().warning(note)
            else:
                self.stats["applied"] += 1
                self.node.get_logger().info(
                    f"{self.topic.name} {value} {self.topic.units} applied from "
                    f"t = {t_ns * 1e-9:.6g} s (period {t_ns // self.node.T_s_ns})"
                    + (f"; {note}" if note else ""))
            recs.append((self.topic.relay, t_ns,
                         (float(value), math.nan if applied is None else float(applied), 0.0)))
        self.queue.clear()
        return recs

    def leftover(self, t_end_ns: int) -> list:
        """Messages that arrived after the last period: recorded (stamped t_end, NaN applied),
        not applied."""
        recs = [(self.topic.relay, t_end_ns, (float(v), math.nan, 0.0)) for v in self.queue]
        self.stats["not_applied"] += len(self.queue)
        self.queue.clear()
        return recs

    def ready(self) -> bool:
        return self.matched_total >= self.node.params["wait_for_publishers"]

    def missing(self) -> str:
        want = self.node.params["wait_for_publishers"]
        if self.matched_total < want:
            return f"; {self.matched_total} of {want} {self.topic.name} publishers matched"
        return ""

    def end_values(self) -> dict:
        return {f"refs/{k}": v for k, v in self.stats.items()}
