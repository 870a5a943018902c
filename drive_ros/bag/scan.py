"""Checked reading of MCAP files (the storage of a rosbag2 bag): one linear pass that verifies
everything it reads.

Nothing in a file is trusted (MCAP format: https://mcap.dev/spec). Every length, count and offset
is checked against the bytes that are really there before it is used; a chunk is decompressed to
at most its declared size, and that is at most ``MAX_CHUNK_BYTES``; chunk, attachment, data and
summary CRCs are verified when the writer set them. What no CRC covers is cross-checked: message
indexes against the chunk they index, the summary (statistics, chunk, metadata and attachment
indexes, summary offsets, the repeated schemas and channels) against the data section.

A file that ends with a footer and the magic is *finished* and must be correct to its last byte.
A file that ends early without footer (its writer was killed) is *unfinished*: its records up to
the cut are read, and the cut itself is not damage. Everything else that does not add up is
damage, reported with its byte offset and what is lost (``McapScan.problems``); a strict scan
raises ``Damage`` at the first.
"""
from __future__ import annotations

import io
import os
import stat
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Damage", "McapScan", "MAGIC", "MAX_CHUNK_BYTES"]

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 128 * 1024 * 1024  # uncompressed chunk (the recorder's chunks are ~100 kB)
MAX_RECORD_BYTES = MAX_CHUNK_BYTES + 4096  # any record outside a chunk
MAX_PROBLEMS = 50  # problems listed per file; more are counted

(HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT,
 ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END) = range(1, 16)
_NAMES = {HEADER: "header", FOOTER: "footer", SCHEMA: "schema", CHANNEL: "channel",
          MESSAGE: "message", CHUNK: "chunk", MESSAGE_INDEX: "message index",
          CHUNK_INDEX: "chunk index", ATTACHMENT: "attachment",
          ATTACHMENT_INDEX: "attachment index", STATISTICS: "statistics", METADATA: "metadata",
          METADATA_INDEX: "metadata index", SUMMARY_OFFSET: "summary offset",
          DATA_END: "data end"}
_SUMMARY_ONLY = {CHUNK_INDEX, ATTACHMENT_INDEX, STATISTICS, METADATA_INDEX, SUMMARY_OFFSET}
_DATA_ONLY = {HEADER, MESSAGE, CHUNK, MESSAGE_INDEX, ATTACHMENT, METADATA, DATA_END}
_OPLEN = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_FOOTER_SIZE = 9 + 8 + 8 + 4


class Damage(Exception):
    """A file is damaged at byte ``offset`` (the first problem of a strict scan)."""

    def __init__(self, offset: int, text: str):
        super().__init__(f"byte {offset}: {text}")
        self.offset = offset


class _Bad(Exception):
    """A record's content does not parse (reported with the record's offset)."""


class _Fields:
    """The fields of one record's content, each checked against what is left of it."""

    __slots__ = ("data", "pos", "end")

    def __init__(self, data: bytes, pos: int = 0, end: int | None = None):
        self.data, self.pos, self.end = data, pos, len(data) if end is None else end

    def take(self, n: int) -> bytes:
        if n > self.end - self.pos:
            raise _Bad(f"a field of {n} bytes runs past the end of the record")
        self.pos += n
        return self.data[self.pos - n:self.pos]

    def int(self, fmt: str) -> int:
        size = struct.calcsize(fmt)
        return struct.unpack(fmt, self.take(size))[0]

    def string(self) -> str:
        try:
            return self.take(self.int("<I")).decode("utf-8")
        except UnicodeDecodeError:
            raise _Bad("a string is not UTF-8") from None

    def blob(self, fmt: str = "<I") -> bytes:
        return self.take(self.int(fmt))

    def strings(self) -> dict[str, str]:
        """A ``map<string, string>``: byte length, then key/value pairs that fill it exactly."""
        inner = _Fields(self.take(self.int("<I")))
        out = {}
        while inner.pos < inner.end:
            key = inner.string()
            if key in out:
                raise _Bad(f"key {key[:40]!r} given twice")
            out[key] = inner.string()
        return out

    def ids(self) -> dict[int, int]:
        """A ``map<uint16, uint64>``."""
        raw = self.take(self.int("<I"))
        if len(raw) % 10:
            raise _Bad(f"a map of uint16 to uint64 has {len(raw)} bytes, not a multiple of 10")
        out = {}
        for k, v in struct.iter_unpack("<HQ", raw):
            if k in out:
                raise _Bad(f"id {k} given twice")
            out[k] = v
        return out


@dataclass
class ChunkInfo:
    """A chunk record as found (offsets in bytes from the start of the file; times in ns)."""

    offset: int
    length: int  # whole record, opcode and length included
    start_ns: int
    end_ns: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    messages: int | None = None  # None: not known (the chunk does not parse)
    damaged: bool = False
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)  # expected
    index_found: dict[int, int] = field(default_factory=dict)  # channel id -> record offset
    index_end: int = 0  # byte after its last message index record
    records: list | None = None  # its schema, channel and message records, checked


def _open_regular(path: Path):
    """A regular file opened for reading, refused from its ``stat`` if it is anything else (a
    FIFO or device could block or have side effects)."""
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise OSError(f"{path.name} is not a regular file")
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OSError(f"{path.name} is not a regular file")
    return os.fdopen(fd, "rb")


def _seconds(ns: int) -> str:
    return f"{ns / 1e9:.6f}"


class McapScan:
    """One linear pass over an MCAP file that checks what it reads.

    Parameters
    ----------
    path : Path
        The ``.mcap`` file.
    strict : bool
        Raise ``Damage`` at the first problem; otherwise record it in ``problems`` and go on
        where the file's framing allows (a damaged chunk is left out, the rest is read).

    After ``messages()`` is exhausted: ``finished`` (footer and magic at the end, everything
    checked), ``cut_at``/``cut`` (an unfinished file: the byte where the readable part ends and
    why), ``problems`` (damage), ``schemas``, ``channels``, ``counts`` and ``times`` (per
    channel id: messages read and (first, last) log time), ``chunks``, ``metadata`` (metadata
    records by name), ``profile``.
    """

    def __init__(self, path: Path, strict: bool = True):
        self.path = Path(path)
        self.strict = strict
        self.size = 0
        self.finished = False
        self.cut_at: int | None = None
        self.cut = ""
        self.problems: list[str] = []
        self.more_problems = 0
        self.profile = self.library = None
        self.schemas: dict[int, tuple[str, str, bytes]] = {}  # id -> (name, encoding, data)
        self.channels: dict[int, tuple[str, int, str, dict]] = {}  # id -> (topic, schema id,
        # message encoding, metadata)
        self.counts: Counter = Counter()
        self.times: dict[int, list[int]] = {}
        self.chunks: list[ChunkInfo] = []
        self.metadata: dict[str, dict[str, str]] = {}
        self.lost_messages = 0  # in damaged chunks (where their count is known)
        self._damaged_chunks = 0
        self._metadata_records: list[tuple[int, int, str]] = []  # offset, length, name
        self._attachments: list[tuple[int, int, int, int, int, str, str]] = []
        self._summary: list[tuple[int, int, int, object]] = []  # offset, opcode, length, parsed
        self._unchunked_messages = 0
        self._claims_finished = False  # the last bytes are a footer and the magic

    # -- reporting -------------------------------------------------------------------------
    def _problem(self, offset: int, text: str) -> None:
        if self.strict:
            raise Damage(offset, text)
        if len(self.problems) < MAX_PROBLEMS:
            self.problems.append(f"byte {offset}: {text}")
        else:
            self.more_problems += 1

    def topic(self, channel_id: int) -> tuple[str, str]:
        """(topic, schema name) of a channel ('' if it has no schema)."""
        topic, schema_id, _, _ = self.channels[channel_id]
        return topic, self.schemas[schema_id][0] if schema_id in self.schemas else ""

    # -- the pass --------------------------------------------------------------------------
    def messages(self) -> Iterator[tuple[int, int, int, int, int, bytes]]:
        """``(chunk number, channel id, sequence, log_time_ns, publish_time_ns, data)`` of every
        message that can be read, in file order (chunk number -1: outside any chunk)."""
        try:
            f = _open_regular(self.path)
        except OSError as exc:
            self._problem(0, f"cannot be read: {exc.strerror or exc}")
            return
        with f:
            self.size = os.fstat(f.fileno()).st_size
            yield from self._records(f)

    def _tail_claims_finished(self, f) -> bool:
        """The file ends with a footer record and the magic (its writer finished it)."""
        if self.size < len(MAGIC) * 2 + _FOOTER_SIZE:
            return False
        f.seek(self.size - len(MAGIC) - _FOOTER_SIZE)
        tail = f.read(len(MAGIC) + _FOOTER_SIZE)
        op, length = _OPLEN.unpack_from(tail)
        return op == FOOTER and length == _FOOTER_SIZE - 9 and tail[-len(MAGIC):] == MAGIC

    def _end_early(self, offset: int, cut: str, damage: str | None = None) -> None:
        """The records stop at ``offset``: where an unfinished file ends (``cut``: how), or, in
        a file that ends with a footer, damage."""
        if self._claims_finished:
            self._problem(offset, f"{damage or 'the file ends ' + cut}, but the file ends with "
                                  f"a footer: a length is damaged or bytes are missing; the "
                                  f"rest of the file cannot be read")
        else:
            self.cut_at, self.cut = offset, cut

    def _records(self, f) -> Iterator[tuple]:
        self._claims_finished = self._tail_claims_finished(f)
        f.seek(0)
        head = f.read(len(MAGIC))
        if head != MAGIC:
            if not self._claims_finished and MAGIC.startswith(head):
                self._end_early(0, "inside the magic")
            else:
                self._problem(0, f"not an MCAP file (magic {head[:8].hex()})")
            return
        crc = zlib.crc32(head)  # of the data section, as far as read
        pos, section, first = len(MAGIC), "data", True
        summary_start = footer_at = None
        summary_crc = 0
        pending: ChunkInfo | None = None  # the chunk whose message indexes may follow
        while True:
            if pos == self.size:
                self._end_early(pos, "after a complete record")
                return
            if self.size - pos < 9:
                self._end_early(pos, "inside a record header")
                return
            raw_head = f.read(9)
            op, length = _OPLEN.unpack(raw_head)
            if op == 0 or 0x10 <= op < 0x80:
                if not self._claims_finished and self._zeros_from(f, pos):
                    self._end_early(pos, "in zeros (never written)")
                else:
                    self._problem(pos, f"not an MCAP record (opcode 0x{op:02x}): the rest of "
                                       f"the file cannot be read")
                return
            if length > self.size - pos - 9:
                what = _NAMES.get(op, "private")
                self._end_early(pos, f"inside a {what} record",
                                f"a {what} record of {length} bytes runs past the end of the "
                                f"file ({self.size - pos - 9} bytes left)")
                return
            if length > MAX_RECORD_BYTES:
                self._problem(pos, f"{_NAMES.get(op, 'private')} record of {length} bytes "
                                   f"(at most {MAX_RECORD_BYTES}): the rest of the file is "
                                   f"not read")
                return
            content = f.read(length)
            at, pos = pos, pos + 9 + length
            name = _NAMES.get(op, "private")
            if first and op != HEADER:
                self._problem(at, f"the first record is a {name}, not a header")
            if section == "summary":
                summary_crc = zlib.crc32(raw_head, summary_crc)
            if op != MESSAGE_INDEX and pending is not None:
                self._close_chunk(pending)
                pending = None
            try:
                if section == "summary" and op in _DATA_ONLY:
                    raise _Bad("in the summary section (after the data end record)")
                if section == "data" and op in _SUMMARY_ONLY:
                    raise _Bad("in the data section (before the data end record)")
                if op == HEADER:
                    if not first:
                        raise _Bad("a second header")
                    r = _Fields(content)
                    self.profile, self.library = r.string(), r.string()
                elif op in (SCHEMA, CHANNEL):
                    table, key, value = self._definition(op, _Fields(content), self.schemas,
                                                         self.channels)
                    if section == "summary":  # a repetition, or (a file without messages, as
                        # the mcap writer makes it) the only definition: both are valid
                        self._summary.append((at, op, 9 + length, None))
                    table[key] = value
                elif op == MESSAGE:
                    msg = self._message(content, at)
                    if msg is not None:
                        self._unchunked_messages += 1
                        yield (-1, *msg)
                elif op == CHUNK:
                    pending = self._chunk(content, at, 9 + length)
                    if pending is not None and not pending.damaged:
                        yield from self._chunk_messages(pending)
                elif op == MESSAGE_INDEX:
                    self._message_index(content, at, pending, 9 + length)
                elif op == ATTACHMENT:
                    self._attachment(content, at, 9 + length)
                elif op == METADATA:
                    r = _Fields(content)
                    meta_name, values = r.string(), r.strings()
                    self._metadata_records.append((at, 9 + length, meta_name))
                    self.metadata.setdefault(meta_name, values)
                elif op == DATA_END:
                    stored = _Fields(content).int("<I")
                    if stored and stored != crc:
                        where = "the damaged chunks, or bytes outside them" \
                            if self._damaged_chunks else "bytes outside chunks"
                        self._problem(at, f"data section CRC 0x{stored:08x} stored, 0x{crc:08x} "
                                          f"computed: {where} are damaged")
                    section, summary_start = "summary", pos
                elif op in _SUMMARY_ONLY:
                    self._summary.append((at, op, 9 + length, self._summary_record(op, content)))
                elif op == FOOTER:
                    footer_at = at
                    self._footer(content, at, summary_start, summary_crc)
            except _Bad as exc:
                self._problem(at, f"{name} record: {exc}")
            if op == FOOTER:
                tail = f.read(len(MAGIC) + 1)
                self.finished = tail[:len(MAGIC)] == MAGIC
                if tail != MAGIC:
                    self._problem(pos, "bytes after the magic" if self.finished else
                                  "the footer is not followed by the magic")
                break
            first = False
            if section == "data" and op != DATA_END:
                crc = zlib.crc32(content, zlib.crc32(raw_head, crc))
            elif section == "summary" and op not in (DATA_END, FOOTER):
                summary_crc = zlib.crc32(content, summary_crc)
        if pending is not None:
            self._close_chunk(pending)
        if footer_at is not None and summary_start is None:
            self._problem(footer_at, "no data end record before the footer")
        self._check_summary(footer_at)

    def _zeros_from(self, f, pos: int) -> bool:
        f.seek(pos)
        while block := f.read(1 << 20):
            if block.count(0) != len(block):
                return False
        return True

    # -- data section ----------------------------------------------------------------------
    @staticmethod
    def _definition(op: int, r: _Fields, schemas: dict, channels: dict) -> tuple:
        """A schema or channel record checked against the definitions so far: (the table it
        belongs in, its id, its value)."""
        if op == SCHEMA:
            key, value = r.int("<H"), (r.string(), r.string(), r.blob())
            if key == 0:
                raise _Bad("schema id 0 (reserved for 'no schema')")
            table, what = schemas, "schema"
        else:
            key, schema = r.int("<H"), r.int("<H")
            value = (r.string(), schema, r.string(), r.strings())  # topic, schema, encoding, meta
            if schema and schema not in schemas:
                raise _Bad(f"channel {key} names schema {schema}, which is not defined before")
            table, what = channels, "channel"
        if key in table and table[key] != value:
            raise _Bad(f"{what} {key} defined twice, differently")
        return table, key, value

    def _message(self, content: bytes, at: int):
        if len(content) < _MSG.size:
            raise _Bad(f"{len(content)} bytes, less than a message header")
        channel, seq, log, pub = _MSG.unpack_from(content)
        if channel not in self.channels:
            raise _Bad(f"for channel {channel}, which is not defined before")
        self._count(channel, log)
        return channel, seq, log, pub, content[_MSG.size:]

    def _count(self, channel: int, log: int) -> None:
        self.counts[channel] += 1
        t = self.times.get(channel)
        if t is None:
            self.times[channel] = [log, log]
        else:
            t[0], t[1] = min(t[0], log), max(t[1], log)

    def _chunk(self, content: bytes, at: int, length: int) -> ChunkInfo:
        r = _Fields(content)
        start, end, size, crc = r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<I")
        compression = r.string()
        records = r.blob("<Q")
        info = ChunkInfo(at, length, start, end, compression, len(records), size)
        self.chunks.append(info)
        where = f"chunk {len(self.chunks)} (t = {_seconds(start)}..{_seconds(end)} s)"
        try:
            data = self._decompress(records, compression, size)
        except _Bad as exc:
            return self._damaged(info, at, f"{where}: {exc}")
        computed = zlib.crc32(data)
        bad_crc = f"CRC 0x{crc:08x} stored, 0x{computed:08x} computed" \
            if crc and crc != computed else ""
        try:
            parsed, span = self._chunk_records(data)
        except _Bad as exc:
            return self._damaged(info, at, f"{where}: {bad_crc or exc}")
        info.messages = sum(1 for p in parsed if p[0] == MESSAGE)
        if bad_crc:
            return self._damaged(info, at, f"{where}, {info.messages} messages: {bad_crc}")
        info.records = parsed
        if span is not None and span != (start, end):
            self._problem(at, f"{where}: its messages span t = {_seconds(span[0])}.."
                              f"{_seconds(span[1])} s, its header says otherwise")
        return info

    def _damaged(self, info: ChunkInfo, at: int, text: str) -> ChunkInfo:
        info.damaged = True
        self._damaged_chunks += 1
        if info.messages is not None:
            self.lost_messages += info.messages
        lost = f"its {info.messages} messages are" if info.messages is not None else \
            "its messages are"
        self._problem(at, f"{text}: {lost} left out")
        return info

    @staticmethod
    def _decompress(records: bytes, compression: str, size: int) -> bytes:
        """The chunk's records, uncompressed to at most ``size`` + 1 bytes (a declared size that
        is wrong is found without unpacking more)."""
        if size > MAX_CHUNK_BYTES:
            raise _Bad(f"{size} bytes uncompressed declared (at most {MAX_CHUNK_BYTES})")
        if compression == "":
            data = records
        elif compression == "lz4":
            import lz4.frame

            try:
                data = lz4.frame.LZ4FrameDecompressor().decompress(records, max_length=size + 1)
            except RuntimeError as exc:
                raise _Bad(f"lz4 data does not decompress ({exc})") from None
        elif compression == "zstd":
            import zstandard

            parts, got = [], 0
            try:
                reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(records))
                while got <= size and (part := reader.read(size + 1 - got)):
                    parts.append(part)
                    got += len(part)
            except zstandard.ZstdError as exc:
                raise _Bad(f"zstd data does not decompress ({exc})") from None
            data = b"".join(parts)
        else:
            raise _Bad(f"compression {compression[:20]!r} is not supported")
        if len(data) != size:
            raise _Bad(f"{len(data) if len(data) <= size else 'more'} bytes uncompressed, "
                       f"{size} declared")
        return data

    def _chunk_records(self, data: bytes) -> tuple[list[tuple], tuple[int, int] | None]:
        """The records of a chunk (schema, channel, message), all checked before any is used,
        and the span of the messages' log times."""
        out, pos, n = [], 0, len(data)
        schemas, channels = dict(self.schemas), dict(self.channels)
        t_min = t_max = None
        while pos < n:
            if n - pos < 9:
                raise _Bad(f"a record header is cut at byte {pos} of the chunk")
            op, length = _OPLEN.unpack_from(data, pos)
            body = pos + 9
            if length > n - body:
                raise _Bad(f"a record at byte {pos} of the chunk runs past its end")
            if op == MESSAGE:
                if length < _MSG.size:
                    raise _Bad(f"a message at byte {pos} of the chunk is shorter than its header")
                channel, seq, log, pub = _MSG.unpack_from(data, body)
                if channel not in channels:
                    raise _Bad(f"a message at byte {pos} of the chunk is for channel {channel}, "
                               f"which is not defined before")
                t_min = log if t_min is None or log < t_min else t_min
                t_max = log if t_max is None or log > t_max else t_max
                out.append((MESSAGE, pos, channel, seq, log, pub,
                            data[body + _MSG.size:body + length]))
            elif op in (SCHEMA, CHANNEL):
                table, key, value = self._definition(op, _Fields(data, body, body + length),
                                                     schemas, channels)
                table[key] = value
                out.append((op, pos, key, value))
            elif op < 0x80:
                raise _Bad(f"a {_NAMES.get(op, f'0x{op:02x}')} record inside a chunk")
            pos = body + length
        return out, None if t_min is None else (t_min, t_max)

    def _chunk_messages(self, info: ChunkInfo) -> Iterator[tuple]:
        number = len(self.chunks) - 1
        for rec in info.records:
            if rec[0] == MESSAGE:
                _, offset, channel, seq, log, pub, data = rec
                info.index.setdefault(channel, []).append((log, offset))
                self._count(channel, log)
                yield number, channel, seq, log, pub, data
            else:
                (self.schemas if rec[0] == SCHEMA else self.channels)[rec[2]] = rec[3]
        info.records = None

    def _message_index(self, content: bytes, at: int, chunk: ChunkInfo | None,
                       length: int) -> None:
        if chunk is None:
            raise _Bad("not after a chunk")
        chunk.index_end = at + length
        r = _Fields(content)
        channel, raw = r.int("<H"), r.blob()
        if len(raw) % 16:
            raise _Bad(f"{len(raw)} bytes of entries, not a multiple of 16")
        if channel in chunk.index_found:
            raise _Bad(f"a second index of channel {channel} for one chunk")
        chunk.index_found[channel] = at
        if chunk.damaged:
            return
        entries = list(struct.iter_unpack("<QQ", raw))
        if entries != chunk.index.get(channel, []):
            raise _Bad(f"the index of channel {channel} ({len(entries)} entries) does not match "
                       f"the chunk at byte {chunk.offset} "
                       f"({len(chunk.index.get(channel, []))} messages)")

    def _close_chunk(self, chunk: ChunkInfo) -> None:
        """After a chunk's message indexes: every channel with messages has one (if any)."""
        if chunk.index_found and not chunk.damaged:
            missing = sorted(set(chunk.index) - set(chunk.index_found))
            if missing:
                self._problem(chunk.offset, f"chunk {self.chunks.index(chunk) + 1}: no message "
                                            f"index for channel(s) {missing}")

    def _attachment(self, content: bytes, at: int, length: int) -> None:
        r = _Fields(content)
        log, create = r.int("<Q"), r.int("<Q")
        name, media = r.string(), r.string()
        data = r.blob("<Q")
        fields_end = r.pos
        crc = r.int("<I")
        if crc and crc != zlib.crc32(content[:fields_end]):
            raise _Bad(f"attachment {name[:40]!r}: CRC mismatch")
        self._attachments.append((at, length, log, create, len(data), name, media))

    # -- summary section -------------------------------------------------------------------
    @staticmethod
    def _summary_record(op: int, content: bytes):
        r = _Fields(content)
        if op == CHUNK_INDEX:
            return (r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<Q"), r.ids(), r.int("<Q"),
                    r.string(), r.int("<Q"), r.int("<Q"))
        if op == STATISTICS:
            return (r.int("<Q"), r.int("<H"), r.int("<I"), r.int("<I"), r.int("<I"),
                    r.int("<I"), r.int("<Q"), r.int("<Q"), r.ids())
        if op == METADATA_INDEX:
            return r.int("<Q"), r.int("<Q"), r.string()
        if op == ATTACHMENT_INDEX:
            return (r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<Q"),
                    r.string(), r.string())
        return r.int("<B"), r.int("<Q"), r.int("<Q")  # summary offset

    def _footer(self, content: bytes, at: int, summary_start: int | None, crc: int) -> None:
        """Check the footer: where it says the summary and its offsets begin, and the summary
        CRC (``crc``: of the summary section and the footer's opcode and length)."""
        r = _Fields(content)
        start, offset_start, stored = r.int("<Q"), r.int("<Q"), r.int("<I")
        expected_start = summary_start if summary_start is not None and summary_start < at else 0
        if start != expected_start:
            raise _Bad(f"summary start {start}, the summary begins at {expected_start}")
        offsets = [s[0] for s in self._summary if s[1] == SUMMARY_OFFSET]
        if offset_start != (offsets[0] if offsets else 0):
            raise _Bad(f"summary offset start {offset_start}, the first summary offset record "
                       f"is at {offsets[0] if offsets else 0}")
        if stored:
            computed = zlib.crc32(content[:16], crc)
            if computed != stored:
                raise _Bad(f"summary CRC 0x{stored:08x} stored, 0x{computed:08x} computed")

    def _check_summary(self, footer_at) -> None:
        if footer_at is None:
            return
        by_op: dict[int, list] = {}
        for at, op, length, parsed in self._summary:
            by_op.setdefault(op, []).append((at, length, parsed))
        found = [(c.start_ns, c.end_ns, c.offset, c.length, dict(c.index_found),
                  max(0, c.index_end - c.offset - c.length) if c.index_found else 0,
                  c.compression, c.compressed_size, c.uncompressed_size) for c in self.chunks]
        indexes = [p for _, _, p in by_op.get(CHUNK_INDEX, [])]
        if CHUNK_INDEX in by_op and indexes != found:
            k = next((i for i, (a, b) in enumerate(zip(indexes, found)) if a != b),
                     min(len(indexes), len(found)))
            self._problem(footer_at, f"summary: the chunk index does not match the chunks "
                                     f"(from chunk {k + 1}; {len(indexes)} indexed, "
                                     f"{len(found)} found)")
        meta = [p for _, _, p in by_op.get(METADATA_INDEX, [])]
        if METADATA_INDEX in by_op and meta != self._metadata_records:
            self._problem(footer_at, "summary: the metadata index does not match the metadata "
                                     "records")
        att = [p for _, _, p in by_op.get(ATTACHMENT_INDEX, [])]
        if ATTACHMENT_INDEX in by_op and att != [(a[0], a[1], a[2], a[3], a[4], a[5], a[6])
                                                 for a in self._attachments]:
            self._problem(footer_at, "summary: the attachment index does not match the "
                                     "attachments")
        stats = by_op.get(STATISTICS, [])
        if len(stats) > 1:
            self._problem(stats[1][0], "summary: a second statistics record")
        if stats:
            self._check_statistics(stats[0][0], stats[0][2])
        for at, _, (group_op, start, length) in by_op.get(SUMMARY_OFFSET, []):
            group = [(a, n) for a, op, n, _ in self._summary if op == group_op]
            contiguous = all(a + n == b for (a, n), (b, _) in zip(group, group[1:]))
            if length and not (group and group[0][0] == start and contiguous
                               and sum(n for _, n in group) == length):
                self._problem(at, f"summary offset of the {_NAMES.get(group_op, 'private')} "
                                  f"records ({start}, {length} bytes) does not match them")

    def _check_statistics(self, at: int, s: tuple) -> None:
        (count, n_schemas, n_channels, n_attach, n_meta, n_chunks, t0, t1, per_channel) = s
        have = {"schemas": (n_schemas, len(self.schemas)),
                "channels": (n_channels, len(self.channels)),
                "attachments": (n_attach, len(self._attachments)),
                "metadata records": (n_meta, len(self._metadata_records)),
                "chunks": (n_chunks, len(self.chunks))}
        if not self._damaged_chunks:
            total = sum(self.counts.values())
            starts = [t[0] for t in self.times.values()]
            ends = [t[1] for t in self.times.values()]
            have["messages"] = (count, total)
            if total:
                have["start time"] = (t0, min(starts))
                have["end time"] = (t1, max(ends))
            counted = {k: v for k, v in per_channel.items() if v}
            if counted != {k: v for k, v in self.counts.items() if v}:
                have["messages per channel"] = ("other", "counted")
        for what, (said, found) in have.items():
            if said != found:
                self._problem(at, f"summary: the statistics say {said} {what}, the file has "
                                  f"{found}")
