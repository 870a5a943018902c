"""Deterministic recording: messages reach the bag sorted by (log time, topic, arrival).

DDS delivers the topics of one period in any interleaving; sorting makes the file independent of
it, so the same run gives a byte-identical bag from the multi-process graph, the single-process
graph and the in-process stepper. Messages are held for ``margin_ns`` of simulated time before they
are written, which bounds memory; one that arrives later than that is still written (and counted
in ``late``), so nothing is lost, only the byte-identity of that run.
"""
from __future__ import annotations

import heapq

from drive_ros.core.topics import DATA_DEPTH

from .cdr import TYPE_NAMES
from .schemas import qos_profile_yaml
from .writer import BagWriter

# The QoS the bench publishers offer (drive_ros.nodes.messages), as the bag records it.
DATA_QOS_YAML = qos_profile_yaml("reliable", "volatile", "keep_last", DATA_DEPTH)
REF_QOS_YAML = qos_profile_yaml("reliable", "volatile", "keep_last", 10)


class SortedRecording:
    """Sorts messages by (log_time, topic rank, arrival order) before writing them."""

    def __init__(self, writer: BagWriter, topic_order: list[str], margin_ns: int = 0,
                 canonical: frozenset[str] = frozenset()):
        self.writer = writer
        self.rank = {name: i for i, name in enumerate(topic_order)}
        self.margin_ns = margin_ns
        self.heap: list = []
        self.arrival = 0
        self.written_until = -1
        self.late = 0
        self.closed = False
        self.canonical = canonical  # topics whose bytes come from drive_ros.bag.cdr.encode

    def add(self, topic: str, data: bytes, log_time_ns: int) -> None:
        if log_time_ns < self.written_until:
            self.late += 1
        heapq.heappush(self.heap, (log_time_ns, self.rank[topic], self.arrival, topic, data))
        self.arrival += 1

    def advance(self, now_ns: int) -> None:
        """Write everything stamped at or before ``now_ns - margin_ns``."""
        limit = now_ns - self.margin_ns
        heap = self.heap
        while heap and heap[0][0] <= limit:
            t, _, _, topic, data = heapq.heappop(heap)
            self.writer.write(topic, data, t, t, canonical=topic in self.canonical)
            self.written_until = t

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.heap:
            self.advance(max(item[0] for item in self.heap) + self.margin_ns)
        self.writer.close()


def open_recording(bag_dir, topics, margin_ns: int) -> SortedRecording:
    """A bag with one channel per topic of the table (``drive_ros.core.topics``), in table order."""
    writer = BagWriter(bag_dir)
    for t in topics:
        writer.add_topic(t.name, TYPE_NAMES[t.kind], DATA_QOS_YAML if t.stamped else REF_QOS_YAML)
    stamped = frozenset(t.name for t in topics if t.stamped)  # published as cdr.encode bytes
    return SortedRecording(writer, [t.name for t in topics], margin_ns, canonical=stamped)
