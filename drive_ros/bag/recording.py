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
They are compressed as ``DRIVE_ROS_BAG_COMPRESSION`` says (``bag_compression``; default zstd).

A ``collector`` (``drive_ros.core.summary.StreamSummary``) gets every written message of the
topics it asks for, as values, in the bag's order: summary.json comes from it, not from reading
the bag back.
"""
from __future__ import annotations

import fcntl
import marshal
import os
import select
import signal
import struct
import threading
from bisect import bisect_left, bisect_right
from dataclasses import dataclass
from itertools import chain
from pathlib import Path
from operator import itemgetter

import numpy as np

from drive_ros.core.topics import DATA_DEPTH

from .cdr import TYPE_NAMES, decode, encode, fixed_layout
from .schemas import canonical_cdr, qos_profile_yaml
from .writer import COMPRESSIONS, BagWriter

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


# the in-process stepper's bag path in a child process (ChildRecording)
WRITER_ENV = "DRIVE_ROS_BAG_WRITER"
WRITER_MODES = ("auto", "child", "inline")  # auto: the child for runs of CHILD_MIN_PERIODS
CHILD_MIN_PERIODS = 4000  # 0.25 s at 16 kHz: the fork and the child's start cost ~5 ms
CHILD_BATCH = 64  # periods per message to the child
CHILD_PIPE_BYTES = 1 << 20  # the pipe to the child: about 35 batches of the demo
_FRAME = struct.Struct("<I")  # a batch to the child: the length of its marshal bytes
_CHILD_IGNORES = (signal.SIGINT, signal.SIGTERM)  # the child ends when the pipe closes

COMPRESSION_ENV = "DRIVE_ROS_BAG_COMPRESSION"
DEFAULT_COMPRESSION = "zstd"  # BENCHMARKS.md, "Bag path": 3.8 times smaller than none


def bag_compression(env=None) -> str:
    """The chunk compression of recorded bags: ``DRIVE_ROS_BAG_COMPRESSION`` (``none``,
    ``zstd`` or ``lz4``), else ``DEFAULT_COMPRESSION``. ValueError naming the variable for any
    other value (the CLI checks it before anything starts)."""
    value = (os.environ if env is None else env).get(COMPRESSION_ENV) or DEFAULT_COMPRESSION
    if value not in COMPRESSIONS:
        raise ValueError(f"{COMPRESSION_ENV} must be one of {', '.join(COMPRESSIONS)}, got "
                         f"{value!r}")
    return value


def bag_writer(env=None) -> str:
    """Where the in-process stepper's bag path runs: ``DRIVE_ROS_BAG_WRITER`` ``auto`` (the
    default: a child process for runs of :data:`CHILD_MIN_PERIODS` periods and more), ``child``
    (for every run) or ``inline`` (in the loop's own process). A process with more than one
    thread always writes inline (:func:`open_child_recording`). ValueError naming the variable
    for any other value (the CLI checks it before anything starts)."""
    value = (os.environ if env is None else env).get(WRITER_ENV) or "auto"
    if value not in WRITER_MODES:
        raise ValueError(f"{WRITER_ENV} must be one of {', '.join(WRITER_MODES)}, got "
                         f"{value!r}")
    return value


_KEY = itemgetter(0)
_TOPIC, _STAMP, _VALUES = itemgetter(0), itemgetter(1), itemgetter(2)  # of a record
_RANK_BITS = 12  # sort key = log time << _RANK_BITS | channel id (fewer than 4096 channels)


class SortedRecording:
    """Sorts messages by (log_time, topic rank, arrival order) before writing them.

    ``topic_order`` names the writer's channels in the order they were added (the channel id
    is the rank), ``names`` their names in the bag (default: the same). Messages of the topics in
    ``canonical`` are stored as given (``drive_ros.bag.cdr.encode`` bytes), the others in
    canonical form (``schemas.canonical_cdr``). ``kinds``: the record kind of each topic
    (``drive_ros.bag.cdr``), for the ``collector`` and ``add_records``."""

    def __init__(self, writer: BagWriter, topic_order: list[str], margin_ns: int, chunk_ns: int,
                 canonical: frozenset[str] = frozenset(), names: dict[str, str] | None = None,
                 kinds: dict[str, str] | None = None, frames: dict[str, str] | None = None,
                 collector=None):
        self.writer = writer
        names, kinds, frames = names or {}, kinds or {}, frames or {}
        info = {n: writer.channel(names.get(n, n)) for n in topic_order}
        self.channel = {n: channel for n, (channel, _) in info.items()}
        if list(self.channel.values()) != sorted(self.channel.values()) or \
                len(self.channel) >= 1 << _RANK_BITS:
            raise ValueError("topic_order must list the writer's channels in the order added")
        self.types = {n: type_name for n, (_, type_name) in info.items()}
        self.margin_ns = margin_ns
        self.chunk_ns = chunk_ns
        self.next_chunk_ns = chunk_ns
        # (sort key, log time, channel, data, values or None), sorted by key: the sort is
        # stable, so equal keys keep their arrival order
        self.pending: list[tuple] = []
        self.written_until = -1
        self.flushed_until = -1  # stamp up to which the bag is on disk in complete chunks
        self.late = 0
        self.closed = False
        self.canonical = canonical  # topics whose bytes come from drive_ros.bag.cdr.encode
        for n in topic_order:  # add_records encodes these in bulk (writer.write_columns)
            if n in kinds and n in canonical:
                writer.set_layout(self.channel[n], *fixed_layout(kinds[n], frames.get(n, "")))
        # add_records: the periods' records since the last advance, and what that one kept
        # (channel ids, stamps, values: columns in arrival order)
        self.periods: list[list] = []
        self.kept = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)))
        self.patterns: dict[tuple[str, ...], np.ndarray] = {}  # channel ids of a period's topics
        self.collector = collector
        self.collect = {self.channel[n]: (n, kinds.get(n)) for n in
                        (collector.columns if collector is not None else ()) if n in self.channel}

    def add(self, topic: str, data: bytes, log_time_ns: int, values=None) -> None:
        """Queue one message; ``values``: its record's values if the caller has them (else the
        collector decodes ``data``)."""
        if log_time_ns < self.written_until:
            self.late += 1
        if topic not in self.canonical:
            data = canonical_cdr(self.types[topic], data)
        channel = self.channel[topic]
        self.pending.append((log_time_ns << _RANK_BITS | channel, log_time_ns, channel, data,
                             values))

    def add_records(self, recs) -> None:
        """Queue one period's records ``(topic, t_ns, values)`` of topics in ``canonical`` (the
        in-process stepper's, ``drive_ros.core.bench.Record``: three values each, no stamp
        before the least of the period before) and write, whenever they start a new chunk,
        everything before them and complete the chunk: the bag is the one that ``add(topic,
        encode(...), t_ns)`` and an ``advance`` per period would give. The records are encoded
        in bulk, a chunk at a time (``writer.write_columns``)."""
        if not recs:
            return
        self.periods.append(recs)
        if recs[0][1] >= self.next_chunk_ns:  # the first stamp bounds the least from above
            lo = min(t for _, t, _ in recs)
            if lo >= self.next_chunk_ns:
                self.advance(lo - 1 + self.margin_ns)
                first = int(self.kept[1].min()) if len(self.kept[1]) else lo
                if first >= self.next_chunk_ns:  # what comes next starts a chunk
                    self._end_chunk(first)

    def advance(self, now_ns: int) -> None:
        """Write everything stamped at or before ``now_ns - margin_ns``."""
        if self.periods or len(self.kept[0]):
            if self.pending:
                raise ValueError("a recording takes messages (add) or records (add_records), "
                                 "not both")
            self._advance_records(now_ns)
            return
        pending = self.pending
        if not pending:
            return
        pending.sort(key=_KEY)
        n = bisect_right(pending, (now_ns - self.margin_ns) << _RANK_BITS | 0xFFF, key=_KEY)
        if n == 0:
            return
        ready = pending[:n]
        del pending[:n]
        i = 0
        while i < n:
            t = ready[i][1]
            if t >= self.next_chunk_ns:
                self._end_chunk(t)
            j = bisect_left(ready, self.next_chunk_ns << _RANK_BITS, lo=i, key=_KEY)
            part = ready[i:j] if i or j < n else ready
            self.writer.write_sorted(part)
            if self.collect:
                self._collect(part)
            self.written_until = ready[j - 1][1]
            i = j

    def _end_chunk(self, t: int) -> None:
        """Complete the chunk in progress before a message stamped ``t`` of a later one."""
        self.writer.end_chunk()
        self.flushed_until = self.written_until
        self.next_chunk_ns = (t // self.chunk_ns + 1) * self.chunk_ns

    def _advance_records(self, now_ns: int) -> None:
        """``advance`` for the records of ``add_records``: sorted and written as columns."""
        channel, t, values = self._columns()
        key = t << _RANK_BITS | channel
        order = np.argsort(key, kind="stable")
        n = int(np.searchsorted(key[order], (now_ns - self.margin_ns) << _RANK_BITS | 0xFFF,
                                side="right"))
        rest = order[n:]
        self.kept = (channel[rest], t[rest], values[rest])
        if n == 0:
            return
        ready = order[:n]
        channel, t, values, key = channel[ready], t[ready], values[ready], key[ready]
        i = 0
        while i < n:
            if int(t[i]) >= self.next_chunk_ns:
                self._end_chunk(int(t[i]))
            j = i + int(np.searchsorted(key[i:], self.next_chunk_ns << _RANK_BITS))
            part = slice(i, j)
            order, spans = self.writer.write_columns(channel[part], t[part], values[part])
            if self.collect:
                self._collect_columns(t[part], values[part], order, spans)
            self.written_until = int(t[j - 1])
            i = j

    def _columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The kept records and those of ``periods`` (then emptied) as columns: channel ids,
        stamps, values; counts the records stamped before what was written (``late``)."""
        periods, self.periods = self.periods, []
        if not periods:
            return self.kept
        flat = list(chain.from_iterable(periods))
        n = len(flat)
        t = np.fromiter(map(_STAMP, flat), np.int64, n)
        values = np.frombuffer(struct.pack(f"<{3 * n}d", *chain.from_iterable(
            map(_VALUES, flat))), np.float64).reshape(n, 3)
        topics = list(map(_TOPIC, flat))
        pattern = topics[:len(periods[0])]
        if n == len(pattern) * len(periods) and topics == pattern * len(periods):
            key = tuple(pattern)  # every period has the same topics, the common case
            ids = self.patterns.get(key)
            if ids is None:
                ids = self.patterns[key] = np.array([self.channel[x] for x in key], np.int64)
            channel = np.tile(ids, len(periods))
        else:
            channel = np.fromiter(map(self.channel.__getitem__, topics), np.int64, n)
        self.late += int(np.count_nonzero(t < self.written_until))
        kept_channel, kept_t, kept_values = self.kept
        return (np.concatenate((kept_channel, channel)), np.concatenate((kept_t, t)),
                np.concatenate((kept_values, values)))

    def _collect(self, messages) -> None:
        collect, add = self.collect, self.collector.add
        for _, t, channel, data, values in messages:
            if channel in collect:
                topic, kind = collect[channel]
                add(topic, t, values if values is not None else decode(kind, data)[1])

    def _collect_columns(self, t, values, order, spans) -> None:
        """The collector's columns of messages written by ``writer.write_columns``."""
        for channel, (topic, _) in self.collect.items():
            if channel in spans:
                a, b = spans[channel]
                rows = order[a:b]
                self.collector.extend(topic, t[rows], values[rows])

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.pending:
            self.advance(max(item[1] for item in self.pending) + self.margin_ns)
        if self.periods or len(self.kept[0]):
            self.advance(max([t for recs in self.periods for _, t, _ in recs]
                             + self.kept[1].tolist()) + self.margin_ns)
        self.writer.close()

    def abandon(self) -> None:
        """Stop without finishing the file (it cannot be written)."""
        self.closed = True
        self.writer.abandon()


class ChildRecording:
    """The in-process stepper's recording on the other core: a forked child process owns the
    :class:`SortedRecording` (and its collector) and makes every ``add_records`` call the parent
    would have made, in the same order, so the bag is byte for byte the one written in place.
    The parent only marshals its periods' records, :data:`CHILD_BATCH` at a time, into a
    pipe (about 2 µs a period, against 3–4 µs with ``pickle`` and 13–20 µs for the whole bag
    path, BENCHMARKS.md). Parent and child are one interpreter, so ``marshal``'s format is
    theirs. A record is ``(str, int, tuple of float)`` exactly (every stage makes Python
    floats, a plug-in's values included: ``kinds.custom``); ``marshal`` would turn a numpy
    scalar into its bytes, which the child's writer refuses (an OSError at the next batch).

    - ``close`` sends what is left and waits for the child: it closes the bag, saves the
      collector to ``stream_file`` and exits. An error of the child (disk full, say) is raised
      in the parent as OSError with the child's message, at the next batch or at ``close``.
    - The child ignores SIGINT and SIGTERM (Ctrl-C reaches the whole process group): it ends
      when the parent closes the pipe, also when the parent dies, and always closes the bag
      with everything that reached it, so an interrupted or killed run leaves a complete bag.
    - Made by :func:`open_child_recording` only where forking is safe: one thread in this
      process, and a run long enough to repay the fork."""

    def __init__(self, recording: SortedRecording, stream_file: Path):
        recording.writer.flush()  # nothing buffered that both processes would write
        data_r, data_w = os.pipe()
        err_r, err_w = os.pipe()
        # Ctrl-C held until the child ignores it and the parent has its own again
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _CHILD_IGNORES)
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(data_w)
            os.close(err_r)
            _child_main(recording, stream_file, data_r, err_w, held)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
        os.close(data_r)
        os.close(err_w)
        try:  # room for a few batches, so that the loop waits for the child only if it lags
            fcntl.fcntl(data_w, fcntl.F_SETPIPE_SZ, CHILD_PIPE_BYTES)
        except OSError:  # above /proc/sys/fs/pipe-max-size: the default 64 kB
            pass
        self.pid, self._w, self._err = pid, data_w, err_r
        self._batch: list = []
        self.closed = False

    def add_records(self, recs) -> None:
        """As :meth:`SortedRecording.add_records`, in the child."""
        self._batch.append(recs)
        if len(self._batch) >= CHILD_BATCH:
            self._send()

    def _send(self) -> None:
        batch, self._batch = self._batch, []
        data = marshal.dumps(batch)
        data = memoryview(_FRAME.pack(len(data)) + data)
        try:
            while data:  # a signal can cut a write short
                data = data[os.write(self._w, data):]
        except BrokenPipeError:  # the child stopped: its reason is on the error pipe
            self._raise_child_error()
        if select.select([self._err], [], [], 0)[0]:
            self._raise_child_error()

    def _raise_child_error(self) -> None:
        """The child stopped early: raise its error (an OSError with its errno)."""
        text = os.read(self._err, 65536).decode(errors="replace")
        code = self._reap()
        os.close(self._err)
        raise _child_error(text, code)

    def _reap(self) -> int:
        if self.closed:
            return 0
        self.closed = True
        os.close(self._w)
        _, status = os.waitpid(self.pid, 0)
        return os.waitstatus_to_exitcode(status)

    def close(self) -> None:
        """Send the last records, let the child close the bag and save the collector, wait."""
        if self.closed:
            return
        try:
            if self._batch:
                self._send()  # an error of the child is raised here, the child reaped
        finally:
            if not self.closed:
                code = self._reap()
                text = os.read(self._err, 65536).decode(errors="replace")
                os.close(self._err)
                if code != 0:
                    raise _child_error(text, code)


def _child_error(text: str, code: int) -> OSError:
    """The OSError of the child's report ``errno\ntext`` (or of its exit code, without one)."""
    number, _, message = text.partition("\n")
    if not message:
        return OSError(f"the bag writer process ended with exit code {code}")
    return OSError(int(number), message) if int(number) else OSError(message)


def _child_main(recording: SortedRecording, stream_file: Path, data_r: int, err_w: int,
                held) -> None:
    """The child of :class:`ChildRecording`: replay the parent's batches, close, exit."""
    for sig in _CHILD_IGNORES:
        signal.signal(sig, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_SETMASK, held)
    code = 0
    try:
        with os.fdopen(data_r, "rb") as f:
            while True:
                head = f.read(_FRAME.size)
                if len(head) < _FRAME.size:  # closed
                    break
                (n,) = _FRAME.unpack(head)
                data = f.read(n)
                if len(data) < n:  # cut short: the parent was killed while it wrote
                    break
                for recs in marshal.loads(data):
                    recording.add_records(recs)
        recording.close()
        if recording.collector is not None:
            recording.collector.save(stream_file)
    except BaseException as exc:  # noqa: BLE001 (told to the parent, then this process ends)
        code = 1
        try:
            recording.abandon()
            text = (exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
                    ) or type(exc).__name__
            os.write(err_w, f"{getattr(exc, 'errno', None) or 0}\n{text}".encode()[:65000])
        except BaseException:  # noqa: BLE001
            pass
    os._exit(code)


def open_child_recording(recording: SortedRecording, stream_file: Path,
                         periods: int) -> ChildRecording | None:
    """``recording`` moved into a :class:`ChildRecording`, as :func:`bag_writer` says for a run
    of ``periods``, if this process has one thread (forking one with more could copy a lock
    another thread holds); else None: the caller writes inline and saves the collector."""
    mode = bag_writer()
    if mode == "inline" or threading.active_count() > 1 or \
            (mode == "auto" and periods < CHILD_MIN_PERIODS):
        return None
    return ChildRecording(recording, stream_file)


RECORD_OVERHEAD = 31 + 16  # bytes per message beside its data: MCAP record and message index


def estimated_bag_bytes(topics, periods: int) -> int:
    """About how large the bag of ``periods`` periods gets: every per-period topic's message
    (``drive_ros.bag.cdr.encode`` sizes) with its MCAP overhead, once per period."""
    per_period = sum(len(encode(t.kind, 0, (0.0, 0.0, 0.0), t.frame)) + RECORD_OVERHEAD
                     for t in topics if t.rate == "T_s" and t.publisher != "external")
    return per_period * periods


def open_recording(bag_dir, topics, margin_ns: int, T_s_ns: int,
                   names: dict[str, str] | None = None, collector=None,
                   compression: str | None = None) -> SortedRecording:
    """A bag with one channel per topic of the table (``drive_ros.core.topics``), in table order,
    chunked as ``recording_bounds(T_s_ns)`` says and compressed as ``compression`` (default
    ``bag_compression()``). ``names``: fully qualified name per topic (default ``/<name>``);
    ``collector``: gets the written values of the topics in its ``columns``."""
    names = names or {t.name: f"/{t.name}" for t in topics}
    writer = BagWriter(bag_dir, chunk_size=CHUNK_BYTES_MAX,
                       compression=compression or bag_compression())
    for t in topics:
        writer.add_topic(names[t.name], TYPE_NAMES[t.kind],
                         DATA_QOS_YAML if t.stamped else REF_QOS_YAML)
    stamped = frozenset(t.name for t in topics if t.stamped)  # published as cdr.encode bytes
    chunk_ns = recording_bounds(T_s_ns).chunk * T_s_ns
    return SortedRecording(writer, [t.name for t in topics], margin_ns, chunk_ns,
                           canonical=stamped, names=names, kinds={t.name: t.kind for t in topics},
                           frames={t.name: t.frame for t in topics}, collector=collector)
