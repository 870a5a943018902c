"""Deterministic, incremental recording: messages reach the bag sorted by (log time, topic,
arrival), in chunks completed every few periods of simulated time.

DDS delivers the topics of one period in any interleaving; sorting makes the file independent of
it, so the same run gives a byte-identical bag from the multi-process graph, the single-process
graph and the in-process stepper. A message is written once the caller has ``advance``d past its
stamp plus ``margin_ns`` (the recorder advances to its watermark: the stamp up to which every
per-period topic is complete). One that arrives later than that is still written (and counted in
``late``), so nothing is lost, only the byte-identity of that run.

Chunks are completed at fixed multiples of ``chunk_ns`` of simulated time (so chunk boundaries,
too, depend only on the data), which bounds what a killed recorder can lose (``recording_bounds``).
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

from drive_ros.core.topics import DATA_DEPTH

from .cdr import TYPE_NAMES
from .schemas import qos_profile_yaml
from .writer import BagWriter

# The QoS the bench publishers offer (drive_ros.nodes.messages), as the bag records it.
DATA_QOS_YAML = qos_profile_yaml("reliable", "volatile", "keep_last", DATA_DEPTH)
REF_QOS_YAML = qos_profile_yaml("reliable", "volatile", "keep_last", 10)
LOSS_BOUND_S = 0.05  # s of simulated time a killed recorder may lose at most (or 1000 periods)
LOSS_BOUND_PERIODS = 1000
CHUNK_BYTES_MAX = 64 * 1024 * 1024  # size limit of a chunk; normally chunks end by time


@dataclass(frozen=True)
class RecordingBounds:
    """How far the loop, the recorder and the disk may be apart, in periods (README, "Crash-safe
    recording"): the plant runs at most ``max_lag`` ahead of the recorder's progress, which is
    published every ``progress_every``; messages are held ``hold`` past the watermark, chunks
    end every ``chunk``. Their sum stays below ``loss_bound`` = min(1000, 0.05 s / T_s)."""

    loss_bound: int
    max_lag: int
    progress_every: int
    hold: int
    chunk: int


def recording_bounds(T_s_ns: int) -> RecordingBounds:
    bound = max(4, min(LOSS_BOUND_PERIODS, int(LOSS_BOUND_S * 1e9) // T_s_ns))
    step = max(1, bound // 16)
    return RecordingBounds(loss_bound=bound, max_lag=bound // 2, progress_every=step, hold=step,
                           chunk=step)


class SortedRecording:
    """Sorts messages by (log_time, topic rank, arrival order) before writing them."""

    def __init__(self, writer: BagWriter, topic_order: list[str], margin_ns: int, chunk_ns: int,
                 canonical: frozenset[str] = frozenset(), names: dict[str, str] | None = None):
        self.writer = writer
        self.rank = {name: i for i, name in enumerate(topic_order)}
        self.names = names or {}
        self.margin_ns = margin_ns
        self.chunk_ns = chunk_ns
        self.next_chunk_ns = chunk_ns
        self.heap: list = []
        self.arrival = 0
        self.written_until = -1
        self.flushed_until = -1  # stamp up to which the bag is on disk in complete chunks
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
            if t >= self.next_chunk_ns:
                self.writer.end_chunk()
                self.flushed_until = self.written_until
                self.next_chunk_ns = (t // self.chunk_ns + 1) * self.chunk_ns
            self.writer.write(self.names.get(topic, topic), data, t, t,
                              canonical=topic in self.canonical)
            self.written_until = t

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.heap:
            self.advance(max(item[0] for item in self.heap) + self.margin_ns)
        self.writer.close()

    def abandon(self) -> None:
        """Stop without finishing the file (it cannot be written)."""
        self.closed = True
        self.writer.abandon()


RECORD_OVERHEAD = 31 + 16  # bytes per message beside its data: MCAP record and message index


def estimated_bag_bytes(topics, periods: int) -> int:
    """About how large the bag of ``periods`` periods gets: every per-period topic's message
    (``drive_ros.bag.cdr.encode`` sizes) with its MCAP overhead, once per period."""
    from .cdr import encode

    per_period = sum(len(encode(t.kind, 0, (0.0, 0.0, 0.0), t.frame)) + RECORD_OVERHEAD
                     for t in topics if t.rate == "T_s" and t.publisher != "external")
    return per_period * periods


def open_recording(bag_dir, topics, margin_ns: int, T_s_ns: int,
                   names: dict[str, str] | None = None) -> SortedRecording:
    """A bag with one channel per topic of the table (``drive_ros.core.topics``), in table order,
    chunked as ``recording_bounds(T_s_ns)`` says. ``names``: fully qualified name per topic
    (default ``/<name>``)."""
    names = names or {t.name: f"/{t.name}" for t in topics}
    writer = BagWriter(bag_dir, chunk_size=CHUNK_BYTES_MAX)
    for t in topics:
        writer.add_topic(names[t.name], TYPE_NAMES[t.kind],
                         DATA_QOS_YAML if t.stamped else REF_QOS_YAML)
    stamped = frozenset(t.name for t in topics if t.stamped)  # published as cdr.encode bytes
    chunk_ns = recording_bounds(T_s_ns).chunk * T_s_ns
    return SortedRecording(writer, [t.name for t in topics], margin_ns, chunk_ns,
                           canonical=stamped, names=names)
