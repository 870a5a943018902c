"""Deterministic rosbag2-layout MCAP writer (``metadata.yaml`` + ``<dirname>_0.mcap``).

What is written follows rosbag2's MCAP storage plugin (kilted): header profile ``ros2``, one
``ros2msg`` schema per type, one ``cdr`` channel per topic with metadata ``offered_qos_profiles``
(YAML string) and ``topic_type_hash``, a ``rosbag2`` metadata record with key
``serialized_metadata``, and a version 9 ``metadata.yaml``. Chunks are stored uncompressed or
compressed with ``zstd`` or ``lz4`` (``COMPRESSIONS``), as rosbag2's MCAP storage writes them with
a storage configuration that asks for chunk compression; ``metadata.yaml`` then says
``compression_format: ''`` as rosbag2 does (that field is for rosbag2's own file or message
compression, not the storage's chunk compression). Chunk, data section and summary CRCs are all
written (rosbag2 leaves the data section CRC out), so that the checked reader (``scan``) finds a
flipped bit anywhere in the file.

The records are laid out exactly as the ``mcap`` library's ``Writer`` lays them out (schemas and
channels at the start of the first chunk, a message index per channel after each chunk, the
summary section with schemas, channels, statistics, chunk, attachment and metadata indexes and
summary offsets): with the same calls and no or ``lz4`` compression the file is byte-identical
to that writer's (tested). The message records are packed here instead of by ``mcap``, because
that library's per-message work (a record object and ten small stream writes) costs more than
the simulation of a period: a message is one ``struct`` pack into the chunk in progress
(``write_sorted``), or, for messages of a fixed layout given as columns (``write_columns``, the
in-process path), a row of a numpy array of record templates, and a chunk reaches the file with
one ``write`` when it is completed. The other records are the
``mcap`` library's own (``mcap.records``).

Determinism: the output depends only on the sequence of calls and their arguments (no wall-clock
time, no random ids, fixed library string), so equal call sequences give byte-identical files.
Messages are stored in canonical CDR (``schemas.canonical_cdr``: zeroed padding, exact length),
so equal messages give equal bytes even though Fast CDR leaves padding bytes uninitialized.

Crash tolerance: a chunk is completed and handed to the OS when it exceeds ``chunk_size`` or
when the caller says so (``end_chunk``: the recorder does it every few periods of simulated time,
``drive_ros.bag.recording``), so a killed process leaves every completed chunk on disk;
``reader.read_messages`` reads such a file (no summary, no footer, maybe no ``metadata.yaml``) up
to its last full chunk.
"""
from __future__ import annotations

import functools
import os
import struct
import zlib
from array import array
from itertools import chain
from pathlib import Path

import lz4.frame
import numpy as np
import yaml
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)

from .schemas import canonical_cdr, msg_definition, type_hash

__all__ = ["BagWriter", "LIBRARY", "CHUNK_SIZE", "COMPRESSIONS", "ZSTD_LEVEL"]

LIBRARY = "drive_ros"
"""MCAP header library string (fixed, so output is deterministic)."""
CHUNK_SIZE = 256 * 1024
"""Default uncompressed chunk size (bytes) after which a chunk is completed and flushed."""
COMPRESSIONS = ("none", "zstd", "lz4")
"""Chunk compressions: the MCAP ``compression`` strings ``''``, ``zstd`` and ``lz4`` (LZ4 frame)."""
ZSTD_LEVEL = 1
"""zstd level: the ``mcap`` C++ library's default level, which rosbag2's MCAP storage uses."""
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser where it is built
_EMPTY_START_NS = 2**63 - 1  # rosbag2's starting_time of a bag without messages (time_point max)
_MAGIC = b"\x89MCAP0\r\n"
_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log/publish time
_MESSAGE_HEAD = _MESSAGE.size - 9  # record length of a message without its data
_CHUNK_HEAD = struct.Struct("<BQQQQII")  # ..., start, end, size, crc, len(compression)
_INDEX_HEAD = struct.Struct("<BQHI")  # message index: opcode, length, channel, entries length
_SEQ_AT, _LOG_AT, _PUB_AT = 11, 15, 23  # offsets of sequence, log and publish time in a message
_STAMP_END = 2**31 * 1_000_000_000  # ns: a header stamp's int32 seconds end here


class _Dumper(yaml.SafeDumper):
    """SafeDumper that indents sequences inside mappings, as yaml-cpp does."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def _dump(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True)


@functools.cache
def _parse_qos(qos_yaml: str) -> str:
    """Check ``qos_yaml`` (a YAML list of profiles) once per text; returns it."""
    if not isinstance(yaml.load(qos_yaml, Loader=_Loader), list):
        raise ValueError("qos_yaml must be a YAML list of profiles")
    return qos_yaml


def _qos(qos_yaml: str) -> list:
    """The profiles of ``qos_yaml`` as fresh objects (PyYAML writes anchors for shared ones)."""
    return yaml.load(_parse_qos(qos_yaml), Loader=_Loader)


def _record(record) -> bytes:
    """Bytes of one ``mcap.records`` record."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _chunk_index(start: int, end: int, offset: int, length: int, index_offsets: dict[int, int],
                 index_length: int, compression: str, compressed: int, uncompressed: int) -> bytes:
    """Bytes of the chunk index record ``_record(mcap.records.ChunkIndex(...))`` gives (fields
    in its order), packed at once."""
    name = compression.encode()
    body = struct.pack(f"<4QI{'HQ' * len(index_offsets)}QI", start, end, offset, length,
                       10 * len(index_offsets), *chain.from_iterable(index_offsets.items()),
                       index_length, len(name)) + name + struct.pack("<2Q", compressed,
                                                                       uncompressed)
    return struct.pack("<BQ", Opcode.CHUNK_INDEX, len(body)) + body


def _compressor(compression: str):
    if compression == "none":
        return ""
    if compression == "zstd":
        return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress
    if compression == "lz4":
        return lz4.frame.compress
    raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")


class _FixedLayouts:
    """Message record templates of the channels whose messages have a fixed layout
    (``BagWriter.set_layout``), as tables indexed by channel id, for ``write_columns``.

    ``rows[c]``: the record of channel c with zero sequence, times, stamp and values, zero-padded
    to ``width`` bytes; ``size[c]`` its length (0: no layout), ``mask[c]`` its bytes in the row.
    Channels whose stamp and values lie at the same offsets form a class ``cls[c]``;
    ``fields[g]`` views a row of class g (``stamp``: sec | nanosec << 32; the values as one
    field ``v`` where they are adjacent, else ``v0``, ``v1``, ``v2``)."""

    def __init__(self, layouts: dict[int, tuple[bytes, int, tuple[int, ...]]]):
        n = max(layouts) + 1
        self.width = width = max(_MESSAGE.size + len(template) for template, _, _ in
                                 layouts.values())
        self.rows = np.zeros((n, width), np.uint8)
        self.size = np.zeros(n, np.int64)
        self.mask = np.zeros((n, width), bool)
        self.cls = np.zeros(n, np.int64)
        classes: dict[tuple, int] = {}
        for c, (template, stamp, values) in layouts.items():
            record = _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_HEAD + len(template), c, 0, 0,
                                   0) + template
            self.rows[c, :len(record)] = np.frombuffer(record, np.uint8)
            self.size[c] = len(record)
            self.mask[c, :len(record)] = True
            self.cls[c] = classes.setdefault((stamp, *values), len(classes))
        self.head = np.dtype({"names": ["seq", "log", "pub"], "formats": ["<u4", "<u8", "<u8"],
                              "offsets": [_SEQ_AT, _LOG_AT, _PUB_AT], "itemsize": width})
        at = _MESSAGE.size
        self.fields = []
        for stamp, *values in classes:
            if values == list(range(values[0], values[0] + 8 * len(values), 8)):
                names, formats, offsets = ["v"], [("<f8", (len(values),))], values[:1]
            else:
                names, formats = [f"v{i}" for i in range(len(values))], ["<f8"] * len(values)
                offsets = values
            self.fields.append(np.dtype({
                "names": ["stamp", *names], "formats": ["<u8", *formats],
                "offsets": [at + stamp, *(at + v for v in offsets)], "itemsize": width}))
        self.plans: dict[bytes, _Plan] = {}  # by the channel ids written, as bytes

    def plan(self, channel: np.ndarray) -> _Plan:
        """The plan of ``write_columns`` for this sequence of channel ids (cached: a recording
        writes the same sequence chunk after chunk)."""
        key = channel.tobytes()
        plan = self.plans.get(key)
        if plan is None:
            if len(self.plans) >= _PLANS_KEPT:
                self.plans.clear()
            plan = self.plans[key] = _Plan(self, channel)
        return plan


_PLANS_KEPT = 16  # plans a writer keeps


class _Plan:
    """What ``write_columns`` does with one sequence of channel ids (``_FixedLayouts``): the
    rows grouped by class, then channel (``order``: stable, so each channel's in the order
    given), each channel's ``spans`` in it, the sequence numbers' increments (``rank``), the
    rows' templates, ``classes`` (field view, first and end row), ``where`` each message's row
    is, its record's bytes (``mask``) and offset in the written block."""

    def __init__(self, tab: _FixedLayouts, channel: np.ndarray):
        n = len(channel)
        if channel.min() < 1 or channel.max() >= len(tab.size) or not tab.size[channel].all():
            raise ValueError("write_columns: a channel without a layout (set_layout)")
        self.order = order = np.argsort(tab.cls[channel] << 16 | channel, kind="stable")
        self.by_channel = by_channel = channel[order]
        counts = np.bincount(by_channel, minlength=len(tab.size))
        present = np.flatnonzero(counts)
        blocks = present[np.argsort(tab.cls[present] << 16 | present)]  # as in order
        first = np.zeros_like(counts)
        first[blocks] = np.cumsum(counts[blocks]) - counts[blocks]
        self.rank = np.arange(1, n + 1) - first[by_channel]
        self.rows = tab.rows[by_channel]
        per_class = np.bincount(tab.cls[by_channel], minlength=len(tab.fields)).tolist()
        ends = np.cumsum(per_class).tolist()
        self.classes = [(dtype, end - k, end) for dtype, k, end in
                        zip(tab.fields, per_class, ends) if k]
        self.where = np.empty(n, np.int64)
        self.where[order] = np.arange(n)
        self.mask = tab.mask[channel]
        size = tab.size[channel]
        start = np.cumsum(size) - size
        self.total = int(start[-1] + size[-1])
        self.offsets = start[order]
        firsts = sorted((int(order[first[c]]), c) for c in present.tolist())  # in time order
        self.spans = {c: (int(first[c]), int(first[c] + counts[c])) for _, c in firsts}


class BagWriter:
    """Write a rosbag2 directory with one MCAP file of serialized (CDR) messages.

    Parameters
    ----------
    bag_dir : str or Path
        Bag directory to create; it may exist only if it is empty.
    custom_data : dict of str to str, optional
        rosbag2 ``custom_data`` entries for ``metadata.yaml`` (the run writes the parameter
        changes it accepted, ``parameter/<role>/<name>``).
    chunk_size : int
        Uncompressed chunk size (bytes) after which a chunk is completed.
    compression : str
        Chunk compression, one of ``COMPRESSIONS``.

    Notes
    -----
    MCAP ``sequence`` numbers count per topic from 1 (rosbag2 and the MCAP spec treat 0 as
    "not set"; rosbag2 kilted itself still writes 0 everywhere).
    """

    def __init__(self, bag_dir: str | Path, *, custom_data: dict[str, str] | None = None,
                 chunk_size: int = CHUNK_SIZE, compression: str = "none"):
        self._compress = _compressor(compression)
        self.compression = "" if compression == "none" else compression
        self.path = Path(bag_dir)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise FileExistsError(f"bag directory {str(self.path)!r} exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.path.resolve().name}_0.mcap"
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._chunk_size = chunk_size
        self._file = open(self.path / self.file_name, "wb")
        self._pos = 0  # bytes handed to the file so far
        self._data_crc = 0  # their CRC-32: the data section's, up to the data end record
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[str, Channel] = {}
        self._topics: dict[str, dict] = {}
        self._seq = [0]  # messages so far per channel id (index 0 unused)
        self._layouts: dict[int, tuple[bytes, int, tuple[int, ...]]] = {}  # set_layout
        self._tables: _FixedLayouts | None = None  # built from them when first needed
        self._counts: dict[int, int] = {}  # per channel, in the order of first messages
        self._chunk_indexes: list[bytes] = []  # records (~130 bytes a chunk, not ~1 kB objects)
        self._metadata_indexes: list[MetadataIndex] = []
        self._parts: list[bytes] = []  # records of the chunk in progress
        self._offset = 0  # its uncompressed length
        self._index: dict[int, array] = {}  # its message index: channel -> [t, offset, ...]
        self._chunk_start = self._chunk_end = 0
        self._chunk_messages = 0
        self._start_ns: int | None = None
        self._end_ns = 0
        self._count = 0
        self._closed = False
        self._emit([_MAGIC, _record(Header("ros2", LIBRARY))])
        self._file.flush()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def add_topic(self, name: str, type_name: str, qos_yaml: str) -> int:
        """Register a topic (one MCAP channel; its type's schema once per type).

        Parameters
        ----------
        name : str
            Topic name, e.g. ``'/drive0/current_dq_meas'``.
        type_name : str
            Message type, e.g. ``'geometry_msgs/msg/Vector3Stamped'``.
        qos_yaml : str
            Offered QoS profiles, as from ``schemas.qos_profile_yaml``.

        Returns
        -------
        int
            The MCAP channel id (1, 2, ... in the order of the calls), for ``write_sorted``.
        """
        self._check_open()
        if name in self._topics:
            raise ValueError(f"topic {name!r} already added")
        try:
            _parse_qos(qos_yaml)
        except (ValueError, yaml.YAMLError) as exc:
            raise ValueError(f"topic {name!r}: {exc}") from None
        digest = type_hash(type_name)
        if type_name not in self._schemas:
            schema = Schema(id=len(self._schemas) + 1, name=type_name, encoding="ros2msg",
                            data=msg_definition(type_name).encode("utf-8"))
            self._schemas[type_name] = schema
            self._add_to_chunk(_record(schema))
        channel = Channel(id=len(self._channels) + 1, topic=name, message_encoding="cdr",
                          schema_id=self._schemas[type_name].id,
                          metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": digest})
        self._channels[name] = channel
        self._seq.append(0)
        self._add_to_chunk(_record(channel))
        self._topics[name] = {"channel_id": channel.id, "type": type_name, "qos_yaml": qos_yaml,
                              "hash": digest}
        return channel.id

    def flush(self) -> None:
        """Hand every byte written so far to the operating system (none is left buffered in
        this process: ``ChildRecording`` forks with the file open)."""
        self._file.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        """Add a ``custom_data`` entry; it is written at ``close``."""
        self._check_open()
        self._custom_data[str(key)] = str(value)

    def channel(self, name: str) -> tuple[int, str]:
        """``(channel id, type name)`` of a topic registered with ``add_topic``."""
        info = self._topics[name]
        return info["channel_id"], info["type"]

    def set_layout(self, channel: int, template: bytes, stamp: int,
                   values: tuple[int, ...]) -> None:
        """Declare that every message of ``channel`` is ``template`` with the header stamp (int32
        sec, uint32 nanosec) at byte offset ``stamp`` and float64 values at the offsets
        ``values`` (``drive_ros.bag.cdr.fixed_layout``), for ``write_columns``."""
        self._check_open()
        if not 0 < channel < len(self._seq):
            raise ValueError(f"no channel {channel}")
        self._layouts[channel] = (bytes(template), stamp, tuple(values))
        self._tables = None  # the tables and plans are built again when next needed

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
              canonical: bool = False) -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            A topic registered with ``add_topic``; KeyError otherwise.
        data : bytes
            CDR bytes of the topic's type, e.g. from ``rclpy.serialization.serialize_message``
            or a raw subscription; stored in canonical form (ValueError if malformed).
        log_time_ns : int
            Receive time (ns), MCAP ``log_time``.
        publish_time_ns : int
            Send time (ns), MCAP ``publish_time``.
        canonical : bool
            The caller guarantees ``data`` is already canonical (``drive_ros.bag.cdr.encode``):
            skip the re-encoding (about 10 µs per message).
        """
        self._check_open()
        try:
            info = self._topics[topic]
        except KeyError:
            raise KeyError(f"topic {topic!r} was not added to the bag") from None
        if log_time_ns < 0 or publish_time_ns < 0:
            raise ValueError(f"topic {topic!r}: negative time ({log_time_ns}, {publish_time_ns})")
        if not canonical:
            data = canonical_cdr(info["type"], data)
        self._append(info["channel_id"], int(log_time_ns), int(publish_time_ns), data)
        if self._offset > self._chunk_size:
            self._finish_chunk()

    def write_sorted(self, messages: list[tuple]) -> None:
        """Append canonical messages (``drive_ros.bag.cdr.encode`` bytes) in bulk: a list of
        ``(_, t_ns, channel_id, data, _)`` (the entries of ``recording.SortedRecording``; the
        first and last items are not used) sorted by ``t_ns`` ≥ 0, with log time = publish time
        = ``t_ns`` and a channel id from ``add_topic`` (the caller's duty: nothing is checked
        here). Equal to ``write(topic, data, t_ns, t_ns, canonical=True)`` for each, except that
        a chunk that grows past ``chunk_size`` is completed only at the end of the call."""
        self._check_open()
        if not messages:
            return
        pack, seq, index = _MESSAGE.pack, self._seq, self._index
        parts, offset = self._parts, self._offset
        for _, t, channel, data, _ in messages:
            seq[channel] += 1
            size = len(data)
            if channel in index:
                index[channel].extend((t, offset))
            else:
                index[channel] = array("Q", (t, offset))
            parts += (pack(5, _MESSAGE_HEAD + size, channel, seq[channel] & 0xFFFFFFFF, t, t),
                      data)
            offset += 31 + size
        self._offset = offset
        self._note_times(messages[0][1], messages[-1][1], len(messages))
        if offset > self._chunk_size:
            self._finish_chunk()

    def write_columns(self, channel: np.ndarray, t: np.ndarray, values: np.ndarray):
        """Append messages of channels with a fixed layout (``set_layout``) in bulk, given as
        columns: channel ids and stamps (int64, ns; log time = publish time = header stamp),
        sorted by stamp, and ``values`` (float64, one row of the layout's values per message).
        Equal to ``write_sorted`` of their ``drive_ros.bag.cdr.encode`` bytes.

        Returns ``(order, spans)``: ``order`` lists the messages channel by channel, each in the
        order written; ``spans[c]`` is the slice of ``order`` that holds channel c's."""
        self._check_open()
        n = len(t)
        if n == 0:
            return np.zeros(0, np.int64), {}
        if t[0] < 0 or t[-1] >= _STAMP_END:
            raise ValueError(f"write_columns: a stamp outside [0, {_STAMP_END}) ns")
        if self._tables is None:
            self._tables = _FixedLayouts(self._layouts)
        plan = self._tables.plan(channel)
        rows = plan.rows.copy()
        head = rows.view(self._tables.head)[:, 0]
        head["seq"] = (np.asarray(self._seq)[plan.by_channel] + plan.rank) & 0xFFFFFFFF
        t_by = t[plan.order]
        head["log"] = t_by
        head["pub"] = t_by
        sec, nsec = np.divmod(t_by, 1_000_000_000)
        stamp = nsec << 32 | sec
        v_by = values[plan.order]
        for dtype, lo, hi in plan.classes:
            f = rows[lo:hi].view(dtype)[:, 0]
            f["stamp"] = stamp[lo:hi]
            if "v" in dtype.names:
                f["v"] = v_by[lo:hi]
            else:
                f["v0"], f["v1"], f["v2"] = v_by[lo:hi, 0], v_by[lo:hi, 1], v_by[lo:hi, 2]
        self._parts.append(rows[plan.where][plan.mask].tobytes())
        entries = np.empty((n, 2), "<u8")
        entries[:, 0] = t_by
        entries[:, 1] = plan.offsets + self._offset
        entries = memoryview(entries.tobytes())
        for c, (a, b) in plan.spans.items():
            self._seq[c] += b - a
            index = self._index.get(c)
            if index is None:
                index = self._index[c] = array("Q")
            index.frombytes(entries[16 * a:16 * b])
        self._offset += plan.total
        self._note_times(int(t[0]), int(t[-1]), n)
        if self._offset > self._chunk_size:
            self._finish_chunk()
        return plan.order, plan.spans

    def end_chunk(self) -> None:
        """Complete the chunk in progress (if any) and hand the file to the OS (a killed
        process keeps it)."""
        self._check_open()
        self._finish_chunk()
        self._file.flush()

    def metadata(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping for what was written so far."""
        start = _EMPTY_START_NS if self._start_ns is None else self._start_ns
        duration = 0 if self._start_ns is None else self._end_ns - self._start_ns
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": name,
                        "type": info["type"],
                        "serialization_format": "cdr",
                        "offered_qos_profiles": _qos(info["qos_yaml"]),
                        "type_description_hash": info["hash"],
                    },
                    "message_count": self._seq[info["channel_id"]],
                }
                for name, info in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{
                "path": self.file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": self._count,
            }],
            "custom_data": dict(self._custom_data) or None,
            "ros_distro": "kilted",
        }

    def close(self) -> None:
        """Finish the MCAP (metadata record, summary, footer) and write ``metadata.yaml``.

        Idempotent. ``metadata.yaml`` is written atomically (temporary file + rename; the
        temporary file is removed if that fails).
        """
        if self._closed:
            return
        self._closed = True
        info = self.metadata()
        self._finish_chunk()
        # rosbag2 stores the bag metadata mapping itself (without the top-level key) here.
        record = _record(Metadata("rosbag2", {"serialized_metadata": _dump(info)}))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(record),
                                                    name="rosbag2"))
        self._emit([record])
        self._finish_file()
        self._file.close()
        tmp = self.path / "metadata.yaml.tmp"
        try:
            tmp.write_text(_dump({"rosbag2_bagfile_information": info}), encoding="utf-8")
            os.replace(tmp, self.path / "metadata.yaml")
        except BaseException:  # disk full, say: no half-written file is left behind
            tmp.unlink(missing_ok=True)
            raise

    def abandon(self) -> None:
        """Stop writing without finishing the file (it could not be written: disk full); what
        was flushed stays readable up to its last complete chunk."""
        self._closed = True
        try:
            self._file.close()
        except OSError:
            pass

    # -- records ----------------------------------------------------------------------------------

    def _emit(self, parts: list[bytes]) -> None:
        data = b"".join(parts)
        self._file.write(data)
        self._pos += len(data)
        self._data_crc = zlib.crc32(data, self._data_crc)

    def _add_to_chunk(self, record: bytes) -> None:
        self._parts.append(record)
        self._offset += len(record)

    def _append(self, channel: int, log_time: int, publish_time: int, data: bytes) -> None:
        self._seq[channel] += 1
        self._index.setdefault(channel, array("Q")).extend((log_time, self._offset))
        self._parts += (_MESSAGE.pack(5, _MESSAGE_HEAD + len(data), channel,
                                      self._seq[channel] & 0xFFFFFFFF, log_time, publish_time),
                        data)
        self._offset += 31 + len(data)
        self._note_times(log_time, log_time, 1)

    def _note_times(self, lo: int, hi: int, n: int) -> None:
        """Account for ``n`` messages of log times in [lo, hi] in the chunk and the file."""
        if self._chunk_messages == 0:
            self._chunk_start, self._chunk_end = lo, hi
        else:
            self._chunk_start = min(self._chunk_start, lo)
            self._chunk_end = max(self._chunk_end, hi)
        self._chunk_messages += n
        self._start_ns = lo if self._start_ns is None else min(self._start_ns, lo)
        self._end_ns = max(self._end_ns, hi)
        self._count += n

    def _finish_chunk(self) -> None:
        """Write the chunk in progress and its message indexes (one ``write``), as the ``mcap``
        writer does: nothing if it holds no message."""
        if not self._index:
            return
        data = b"".join(self._parts)
        crc = zlib.crc32(data)
        stored = self._compress(data) if self._compress else data
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, 3 * 8 + 4 + 4 + len(self.compression) + 8
                                + len(stored), self._chunk_start, self._chunk_end, len(data),
                                crc, len(self.compression))
        chunk = [head, self.compression.encode(), struct.pack("<Q", len(stored)), stored]
        chunk_length = sum(map(len, chunk))
        at = self._pos + chunk_length
        offsets = {}
        for channel, entries in self._index.items():
            offsets[channel] = at
            self._counts[channel] = self._counts.get(channel, 0) + len(entries) // 2
            chunk += (_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + 8 * len(entries), channel,
                                       8 * len(entries)),
                      entries.tobytes())  # native = little endian (x86_64 only)
            at += 15 + 8 * len(entries)
        self._chunk_indexes.append(_chunk_index(
            self._chunk_start, self._chunk_end, self._pos, chunk_length, offsets,
            at - self._pos - chunk_length, self.compression, len(stored), len(data)))
        self._emit(chunk)
        self._parts, self._offset, self._index, self._chunk_messages = [], 0, {}, 0

    def _finish_file(self) -> None:
        """Data end, summary section, footer and closing magic (``mcap`` ``Writer.finish``)."""
        self._emit([_record(DataEnd(self._data_crc))])
        start = self._pos
        groups = [(Opcode.SCHEMA, map(_record, self._schemas.values())),
                  (Opcode.CHANNEL, map(_record, self._channels.values())),
                  (Opcode.STATISTICS, [_record(Statistics(
                      message_count=self._count, schema_count=len(self._schemas),
                      channel_count=len(self._channels), attachment_count=0,
                      metadata_count=len(self._metadata_indexes),
                      chunk_count=len(self._chunk_indexes),
                      message_start_time=self._start_ns or 0, message_end_time=self._end_ns,
                      channel_message_counts=dict(self._counts)))]),
                  (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, []),
                  (Opcode.METADATA_INDEX, map(_record, self._metadata_indexes))]
        crc, offsets = 0, []  # of the summary section, written record by record (not joined)
        for opcode, pieces in groups:
            group_start = self._pos
            for piece in pieces:
                self._emit([piece])
                crc = zlib.crc32(piece, crc)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=group_start,
                                         group_length=self._pos - group_start))
        offset_start = self._pos
        piece = b"".join(_record(o) for o in offsets)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, start, offset_start),
                         zlib.crc32(piece, crc))
        self._emit([piece, _record(Footer(summary_start=start, summary_offset_start=offset_start,
                                          summary_crc=crc)), _MAGIC])

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"bag {str(self.path)!r} is closed")
