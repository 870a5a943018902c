"""Checked reading of MCAP files (the storage of a rosbag2 bag): one linear pass that verifies
everything it reads, in memory bounded by one chunk, and in time linear in the records.

Nothing in a file is trusted (MCAP format: https://mcap.dev/spec). Every length, count and offset
is checked against the bytes that are really there before it is used (a record that runs past
the end of the file is never read); a chunk's declared uncompressed size is at most
``MAX_CHUNK_BYTES`` and, if it is compressed, at most ``MAX_RATIO`` times its compressed size,
and it is decompressed to at most that size + 1 byte; chunk, attachment, data and summary CRCs
are verified when the writer set them. What no CRC covers is cross-checked: message indexes
against the chunk they index, the summary (statistics, chunk, metadata and attachment indexes,
summary offsets, the repeated schemas and channels) against the data section. A chunk is
checked whole before any of its messages is used; what is kept of it afterwards is an 8-byte
digest of what the summary's chunk index must say (likewise for metadata and attachments).

A file that ends with a footer and the magic is *finished* and must be correct to its last byte.
A file that ends early without footer (its writer was killed) is *unfinished*: its records up to
the cut are read, and the cut itself is not damage. Everything else that does not add up is
damage, reported with its byte offset and what is lost (``McapScan.problems``); a strict scan
raises ``Damage`` at the first.
"""
from __future__ import annotations

import functools
import hashlib
import io
import os
import stat
import struct
import threading
import zlib
from collections import ChainMap, Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Damage", "McapScan", "MAGIC", "MAX_CHUNK_BYTES", "MAX_RATIO"]

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 32 * 1024 * 1024  # uncompressed chunk (the recorder's are ~256 KiB, rosbag2's
# and mcap's default 768 KiB to 1 MiB)
MAX_RATIO = 1000  # uncompressed : compressed size of a compressed chunk (the recorder's: ~4)
MAX_RECORD_BYTES = MAX_CHUNK_BYTES + 4096  # any record outside a chunk; also the longest run of
# zero bytes at the end of an unfinished file that counts as never written (not damage)
MAX_PROBLEMS = 50  # problems listed per file; more are counted
MAX_METADATA_NAMES = 100  # metadata records whose values are kept (by name); all are checked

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
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, len(compression)
_ENTRY = struct.Struct("<QQ")  # message index entry: log time, offset in the chunk
_FOOTER_SIZE = 9 + 8 + 8 + 4
_local = threading.local()


class Damage(Exception):
    """A file is damaged at byte ``offset`` (the first problem of a strict scan)."""

    def __init__(self, offset: int, text: str):
        super().__init__(f"byte {offset}: {text}")
        self.offset = offset


class _Bad(Exception):
    """A record's content does not parse (reported with the record's offset)."""


@functools.cache
def _struct(fmt: str) -> struct.Struct:
    return struct.Struct(fmt)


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
        return self.fields(_struct(fmt))[0]

    def fields(self, fmt: struct.Struct) -> tuple:
        return fmt.unpack(self.take(fmt.size))

    def string(self) -> str:
        return self.text(self.int("<I"))

    def text(self, n: int) -> str:
        """The UTF-8 string of the next ``n`` bytes."""
        try:
            return self.take(n).decode("utf-8")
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
    """The chunk record being read, until its message indexes end (offsets in bytes from the
    start of the file; times in ns)."""

    number: int  # 0, 1, ... in the file
    offset: int
    length: int  # whole record, opcode and length included
    start_ns: int
    end_ns: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    messages: int | None = None  # None: not known (the chunk does not parse)
    damaged: bool = False
    index: dict[int, bytearray] = field(default_factory=dict)  # expected entries, packed
    index_found: dict[int, int] = field(default_factory=dict)  # channel id -> record offset
    index_end: int = 0  # byte after its last message index record
    data: bytes | None = None  # its records, checked, until its messages are yielded


class _Digests:
    """8-byte digests of a sequence of records' fields: two long sequences (the chunks and the
    summary's chunk index, say) compared in 8 bytes per record."""

    __slots__ = ("data",)

    def __init__(self):
        self.data = bytearray()

    def add(self, fields: tuple) -> None:
        self.data += hashlib.blake2b(repr(fields).encode(), digest_size=8).digest()

    def __len__(self) -> int:
        return len(self.data) // 8

    def first_difference(self, other: _Digests) -> int | None:
        """The first position where the sequences differ (None if they are equal)."""
        if self.data == other.data:
            return None
        return next((k for k in range(min(len(self), len(other)))
                     if self.data[8 * k:8 * k + 8] != other.data[8 * k:8 * k + 8]),
                    min(len(self), len(other)))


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

    After ``messages()`` is exhausted (or ``check()`` has run): ``finished`` (footer and magic at
    the end, everything checked), ``cut_at``/``cut`` (an unfinished file: the byte where the
    readable part ends and why), ``problems`` (damage), ``schemas``, ``channels``, ``counts``
    and ``times`` (per channel id: messages read and (first, last) log time), ``chunk_count``,
    ``metadata`` (metadata records by name, the first ``MAX_METADATA_NAMES`` names),
    ``profile``.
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
        self.chunk_count = 0
        self.metadata: dict[str, dict[str, str]] = {}
        self.lost_messages = 0  # in damaged chunks (where their count is known)
        self._damaged_chunks = 0
        # what the summary indexes, as found in the data section and as the summary says it:
        self._found = {op: _Digests() for op in (CHUNK_INDEX, METADATA_INDEX, ATTACHMENT_INDEX)}
        self._said = {op: _Digests() for op in (CHUNK_INDEX, METADATA_INDEX, ATTACHMENT_INDEX)}
        self._attachment_count = self._metadata_count = 0
        self._groups: dict[int, list] = {}  # summary opcode -> [first offset, end, contiguous]
        self._statistics: tuple[int, tuple] | None = None  # offset, parsed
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

    def read_chunk(self, number: int, content: bytes, at: int, length: int) -> ChunkInfo:
        """A chunk record read out of the pass (through the summary's chunk index: ``number``
        is its place among the file's chunks; ``channels`` and ``schemas`` are set from the
        summary), checked whole as the pass checks it; its messages: ``chunk_messages``."""
        self.chunk_count = number
        return self._chunk(content, at, length)

    # -- the pass --------------------------------------------------------------------------
    def messages(self) -> Iterator[tuple[int, int, int, int, int, bytes]]:
        """``(chunk number, channel id, sequence, log_time_ns, publish_time_ns, data)`` of every
        message that can be read, in file order (chunk number -1: outside any chunk)."""
        return self._pass(True)

    def check(self) -> None:
        """The pass without handing out messages (what ``info`` and ``recover`` need first)."""
        for _ in self._pass(False):
            pass

    def _pass(self, wanted: bool) -> Iterator[tuple]:
        try:
            f = _open_regular(self.path)
        except OSError as exc:
            self._problem(0, f"cannot be read: {exc.strerror or exc}")
            return
        with f:
            self.size = os.fstat(f.fileno()).st_size
            yield from self._records(f, wanted)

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

    def _records(self, f, wanted: bool) -> Iterator[tuple]:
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
                if not self._claims_finished and self._zeros_to_end(f, pos):
                    self._end_early(pos, "in zeros (never written)")
                else:
                    self._problem(pos, f"not an MCAP record (opcode 0x{op:02x}): the rest of "
                                       f"the file ({self.size - pos} bytes) cannot be read")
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
                        self._group(at, op, 9 + length)
                    table[key] = value
                elif op == MESSAGE:
                    msg = self._message(content, at)
                    if wanted:
                        yield (-1, *msg)
                elif op == CHUNK:
                    pending = self._chunk(content, at, 9 + length)
                    if wanted and not pending.damaged:
                        yield from self.chunk_messages(pending)
                    pending.data = None
                elif op == MESSAGE_INDEX:
                    self._message_index(content, at, pending, 9 + length)
                elif op == ATTACHMENT:
                    self._attachment(content, at, 9 + length)
                elif op == METADATA:
                    r = _Fields(content)
                    meta_name, values = r.string(), r.strings()
                    self._found[METADATA_INDEX].add((at, 9 + length, meta_name))
                    self._metadata_count += 1
                    if meta_name in self.metadata or len(self.metadata) < MAX_METADATA_NAMES:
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
                    self._summary_record(op, content, at, 9 + length)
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

    def _zeros_to_end(self, f, pos: int) -> bool:
        """Zero bytes from ``pos`` to the end, at most ``MAX_RECORD_BYTES`` of them (what a
        writer killed in a record may leave; a longer run is no record and is not read)."""
        if self.size - pos > MAX_RECORD_BYTES:
            return False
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
        self._count(channel, 1, log, log)
        return channel, seq, log, pub, content[_MSG.size:]

    def _count(self, channel: int, n: int, first: int, last: int) -> None:
        self.counts[channel] += n
        t = self.times.get(channel)
        if t is None:
            self.times[channel] = [first, last]
        else:
            t[0], t[1] = min(t[0], first), max(t[1], last)

    def _chunk(self, content: bytes, at: int, length: int) -> ChunkInfo:
        r = _Fields(content)
        start, end, size, crc, n = r.fields(_CHUNK_HEAD)
        compression = r.text(n)
        records = r.blob("<Q")
        info = ChunkInfo(self.chunk_count, at, length, start, end, compression, len(records),
                         size)
        self.chunk_count += 1
        try:
            data = self._decompress(records, compression, size)
        except _Bad as exc:
            return self._damaged(info, f"{exc}")
        computed = zlib.crc32(data)
        bad_crc = f"CRC 0x{crc:08x} stored, 0x{computed:08x} computed" \
            if crc and crc != computed else ""
        try:
            schemas, channels = self._chunk_records(data, info)
        except _Bad as exc:
            return self._damaged(info, bad_crc or str(exc))
        if bad_crc:
            return self._damaged(info, bad_crc, f", {info.messages} messages")
        self.schemas.update(schemas)
        self.channels.update(channels)
        span = None
        for channel, entries in info.index.items():
            logs = memoryview(entries).cast("Q")[::2]  # native = little endian (x86_64 only)
            first, last = min(logs), max(logs)
            self._count(channel, len(logs), first, last)
            span = (first, last) if span is None else (min(span[0], first), max(span[1], last))
        info.data = data
        if span is not None and span != (start, end):
            self._problem(at, f"{self._where(info)}: its messages span t = {_seconds(span[0])}.."
                              f"{_seconds(span[1])} s, its header says otherwise")
        return info

    @staticmethod
    def _where(info: ChunkInfo) -> str:
        span = f"{_seconds(info.start_ns)}..{_seconds(info.end_ns)}"
        return f"chunk {info.number + 1} (t = {span} s)"

    def _damaged(self, info: ChunkInfo, text: str, messages: str = "") -> ChunkInfo:
        info.damaged = True
        self._damaged_chunks += 1
        if info.messages is not None:
            self.lost_messages += info.messages
        lost = f"its {info.messages} messages are" if info.messages is not None else \
            "its messages are"
        self._problem(info.offset, f"{self._where(info)}{messages}: {text}: {lost} left out")
        return info

    @staticmethod
    def _decompress(records: bytes, compression: str, size: int) -> bytes:
        """The chunk's records, uncompressed to at most ``size`` + 1 bytes (a declared size that
        is wrong is found without unpacking more), ``size`` checked first against
        ``MAX_CHUNK_BYTES`` and ``MAX_RATIO`` times the compressed size."""
        if size > MAX_CHUNK_BYTES:
            raise _Bad(f"{size} bytes uncompressed declared (at most {MAX_CHUNK_BYTES})")
        if compression and size > MAX_RATIO * len(records):
            raise _Bad(f"{size} bytes uncompressed declared for {len(records)} compressed "
                       f"(a ratio above {MAX_RATIO}:1)")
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
                reader = _zstd().stream_reader(io.BytesIO(records))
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

    def _chunk_records(self, data: bytes, info: ChunkInfo) -> tuple[dict, dict]:
        """Check the records of a chunk (schema, channel, message) before any is used: sets
        ``info.messages`` and ``info.index`` (the message index entries they call for); returns
        the schemas and channels the chunk defines."""
        pos, n, count = 0, len(data), 0
        schemas = channels = None  # those defined in the chunk, over those before (if any)
        index = info.index
        unpack_head, unpack_msg, entry = _OPLEN.unpack_from, _MSG.unpack_from, _ENTRY.pack
        while pos < n:
            if n - pos < 9:
                raise _Bad(f"a record header is cut at byte {pos} of the chunk")
            op, length = unpack_head(data, pos)
            body = pos + 9
            if length > n - body:
                raise _Bad(f"a record at byte {pos} of the chunk runs past its end")
            if op == MESSAGE:
                if length < _MSG.size:
                    raise _Bad(f"a message at byte {pos} of the chunk is shorter than its header")
                channel, _, log, _ = unpack_msg(data, body)
                entries = index.get(channel)
                if entries is None:
                    if channel not in (self.channels if channels is None else channels):
                        raise _Bad(f"a message at byte {pos} of the chunk is for channel "
                                   f"{channel}, which is not defined before")
                    entries = index[channel] = bytearray()
                entries += entry(log, pos)
                count += 1
            elif op in (SCHEMA, CHANNEL):
                if schemas is None:
                    schemas, channels = ChainMap({}, self.schemas), ChainMap({}, self.channels)
                table, key, value = self._definition(op, _Fields(data, body, body + length),
                                                     schemas, channels)
                table[key] = value
            elif op < 0x80:
                raise _Bad(f"a {_NAMES.get(op, f'0x{op:02x}')} record inside a chunk")
            pos = body + length
        info.messages = count
        return ({}, {}) if schemas is None else (schemas.maps[0], channels.maps[0])

    def chunk_messages(self, info: ChunkInfo) -> Iterator[tuple]:
        """The messages of a checked chunk, in order."""
        data, pos, n = info.data, 0, len(info.data)
        unpack_head, unpack_msg = _OPLEN.unpack_from, _MSG.unpack_from
        while pos < n:
            op, length = unpack_head(data, pos)
            if op == MESSAGE:
                channel, seq, log, pub = unpack_msg(data, pos + 9)
                yield info.number, channel, seq, log, pub, data[pos + 9 + _MSG.size:
                                                                pos + 9 + length]
            pos += 9 + length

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
        expected = chunk.index.get(channel, b"")
        if raw != expected:
            raise _Bad(f"the index of channel {channel} ({len(raw) // 16} entries) does not "
                       f"match the chunk at byte {chunk.offset} ({len(expected) // 16} messages)")

    def _close_chunk(self, chunk: ChunkInfo) -> None:
        """After a chunk's message indexes: every channel with messages has one (if any); what
        the summary's chunk index must say of it is kept (as a digest)."""
        if chunk.index_found and not chunk.damaged:
            missing = sorted(set(chunk.index) - set(chunk.index_found))
            if missing:
                self._problem(chunk.offset, f"chunk {chunk.number + 1}: no message index for "
                                            f"channel(s) {missing}")
        self._found[CHUNK_INDEX].add((
            chunk.start_ns, chunk.end_ns, chunk.offset, chunk.length,
            tuple(sorted(chunk.index_found.items())),
            max(0, chunk.index_end - chunk.offset - chunk.length) if chunk.index_found else 0,
            chunk.compression, chunk.compressed_size, chunk.uncompressed_size))

    def _attachment(self, content: bytes, at: int, length: int) -> None:
        r = _Fields(content)
        log, create = r.int("<Q"), r.int("<Q")
        name, media = r.string(), r.string()
        data = r.blob("<Q")
        fields_end = r.pos
        crc = r.int("<I")
        if crc and crc != zlib.crc32(content[:fields_end]):
            raise _Bad(f"attachment {name[:40]!r}: CRC mismatch")
        self._found[ATTACHMENT_INDEX].add((at, length, log, create, len(data), name, media))
        self._attachment_count += 1

    # -- summary section -------------------------------------------------------------------
    def _group(self, at: int, op: int, length: int) -> None:
        """Note a summary record of ``op`` (for the summary offsets: where each kind's records
        begin and end, and whether they follow each other)."""
        group = self._groups.get(op)
        if group is None:
            self._groups[op] = [at, at + length, True]
        else:
            group[2] = group[2] and group[1] == at
            group[1] = at + length

    def _summary_record(self, op: int, content: bytes, at: int, length: int) -> None:
        """Parse a summary record and check it as far as it can be before the footer."""
        r = _Fields(content)
        if op == CHUNK_INDEX:
            parsed = (r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<Q"),
                      tuple(sorted(r.ids().items())), r.int("<Q"), r.string(), r.int("<Q"),
                      r.int("<Q"))
        elif op == STATISTICS:
            parsed = (r.int("<Q"), r.int("<H"), r.int("<I"), r.int("<I"), r.int("<I"),
                      r.int("<I"), r.int("<Q"), r.int("<Q"), r.ids())
        elif op == METADATA_INDEX:
            parsed = r.int("<Q"), r.int("<Q"), r.string()
        elif op == ATTACHMENT_INDEX:
            parsed = (r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<Q"),
                      r.string(), r.string())
        else:  # summary offset
            parsed = r.int("<B"), r.int("<Q"), r.int("<Q")
        self._group(at, op, length)
        if op in self._said:
            self._said[op].add(parsed)
        elif op == STATISTICS:
            if self._statistics is not None:
                self._problem(at, "summary: a second statistics record")
            else:
                self._statistics = at, parsed
        else:  # the records it points to come before it
            group_op, start, size = parsed
            group = self._groups.get(group_op)
            if size and not (group and group[0] == start and group[2]
                             and group[1] - group[0] == size):
                self._problem(at, f"summary offset of the {_NAMES.get(group_op, 'private')} "
                                  f"records ({start}, {size} bytes) does not match them")

    def _footer(self, content: bytes, at: int, summary_start: int | None, crc: int) -> None:
        """Check the footer: where it says the summary and its offsets begin, and the summary
        CRC (``crc``: of the summary section and the footer's opcode and length)."""
        r = _Fields(content)
        start, offset_start, stored = r.int("<Q"), r.int("<Q"), r.int("<I")
        expected_start = summary_start if summary_start is not None and summary_start < at else 0
        if start != expected_start:
            raise _Bad(f"summary start {start}, the summary begins at {expected_start}")
        first_offset = self._groups.get(SUMMARY_OFFSET, [0])[0]
        if offset_start != first_offset:
            raise _Bad(f"summary offset start {offset_start}, the first summary offset record "
                       f"is at {first_offset}")
        if stored:
            computed = zlib.crc32(content[:16], crc)
            if computed != stored:
                raise _Bad(f"summary CRC 0x{stored:08x} stored, 0x{computed:08x} computed")

    def _check_summary(self, footer_at) -> None:
        if footer_at is None:
            return
        said, found = self._said[CHUNK_INDEX], self._found[CHUNK_INDEX]
        k = said.first_difference(found)
        if CHUNK_INDEX in self._groups and k is not None:
            self._problem(footer_at, f"summary: the chunk index does not match the chunks "
                                     f"(from chunk {k + 1}; {len(said)} indexed, "
                                     f"{len(found)} found)")
        for op, what in ((METADATA_INDEX, "metadata index does not match the metadata "
                                          "records"),
                         (ATTACHMENT_INDEX, "attachment index does not match the attachments")):
            if op in self._groups and self._said[op].first_difference(self._found[op]) is not None:
                self._problem(footer_at, f"summary: the {what}")
        if self._statistics is not None:
            self._check_statistics(*self._statistics)

    def _check_statistics(self, at: int, s: tuple) -> None:
        (count, n_schemas, n_channels, n_attach, n_meta, n_chunks, t0, t1, per_channel) = s
        have = {"schemas": (n_schemas, len(self.schemas)),
                "channels": (n_channels, len(self.channels)),
                "attachments": (n_attach, self._attachment_count),
                "metadata records": (n_meta, self._metadata_count),
                "chunks": (n_chunks, self.chunk_count)}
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


def _zstd():
    """This thread's zstd decompressor, for all its chunks (making one costs ~25 µs, more than
    reading a small chunk; one is not safe to share between threads)."""
    import zstandard

    if not hasattr(_local, "zstd"):
        _local.zstd = zstandard.ZstdDecompressor()
    return _local.zstd
