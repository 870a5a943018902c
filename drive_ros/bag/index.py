"""Read a finished MCAP file through its summary: the chunks that hold the wanted channels, and
nothing else.

``IndexedFile.open`` reads the footer and the summary section (schemas, channels, statistics,
chunk index) and uses them only if the summary CRC is set and matches, every record parses, the
chunks it indexes lie in the data section in order without overlap, each at most as long as
the pass reads a record (``scan.MAX_RECORD_BYTES``), and every channel they name is defined;
otherwise it answers None and the caller reads the file with the linear pass
(``scan.McapScan``), which says what is wrong. The summary is read whole, so it is used only up
to ``MAX_SUMMARY_BYTES`` (a longer one is read by the pass, in bounded memory). A chunk is read
at the offset the index gives and checked whole before any of its messages is used, exactly as
the pass checks it (``McapScan.read_chunk``: the bounds of ``scan``, its CRC, its records), and
against its index entry (header fields, channels).

Not read, so not checked, by this path: message index records, the data end record and its
CRC, chunks of other channels, metadata and attachment records (``drive-ros info`` checks all).
Messages outside chunks are not in the summary's index and not read (as the ``mcap`` library's
indexed reader); no ros2 writer writes them.
"""
from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

from .scan import (CHANNEL, CHUNK, CHUNK_INDEX, DATA_END, FOOTER, MAGIC, MAX_RECORD_BYTES,
                   SCHEMA, STATISTICS, Damage, McapScan, _Bad, _Fields, _open_regular)

__all__ = ["IndexedFile", "MAX_SUMMARY_BYTES"]

MAX_SUMMARY_BYTES = 8 * 1024 * 1024  # ~90 000 chunk index records (a 23 GB bag of the
# recorder's 256 KiB chunks), ~40 MB as Python objects
_TAIL = struct.Struct("<BQQQI8s")  # footer (opcode, length, summary start, offsets, CRC), magic
_DATA_ONLY = {1, 5, 6, 7, 9, 12, DATA_END}  # header, message, chunk, message index, attachment,
# metadata: not in a summary


class IndexedFile:
    """One finished ``.mcap`` file with a usable summary, open for reading chunks.

    Attributes: ``schemas`` {id: (name, encoding, data)}, ``channels`` {id: (topic, schema id,
    message encoding, metadata)}, ``counts`` {channel id: messages} and ``span`` (first, last
    log time in ns; (0, 0) without messages) from the statistics, ``chunks`` (the chunk index
    in file order), ``chunks_read`` (chunks read so far).
    """

    def __init__(self, path: Path, f, schemas: dict, channels: dict, statistics: tuple,
                 chunks: list[tuple]):
        self.path, self._f = path, f
        self.schemas, self.channels, self.chunks = schemas, channels, chunks
        self.message_count = statistics[0]
        self.span = statistics[6], statistics[7]
        self.counts = statistics[8]
        self.chunks_read = 0
        self._scan = McapScan(path, strict=True)  # checks each chunk as the pass does
        self._scan.schemas, self._scan.channels = dict(schemas), dict(channels)

    @classmethod
    def open(cls, path: Path) -> IndexedFile | None:
        """The file read through its summary, or None if that cannot be used."""
        try:
            f = _open_regular(path)
        except OSError:
            return None
        try:
            found = cls._read_summary(f)
        except (_Bad, struct.error, OSError):
            found = None
        if found is None:
            f.close()
            return None
        return cls(Path(path), f, *found)

    @staticmethod
    def _read_summary(f) -> tuple | None:
        size = os.fstat(f.fileno()).st_size
        if size < 2 * len(MAGIC) + _TAIL.size - len(MAGIC) or f.read(len(MAGIC)) != MAGIC:
            return None
        footer_at = size - _TAIL.size
        f.seek(footer_at)
        op, length, start, _, crc, magic = _TAIL.unpack(f.read(_TAIL.size))
        if (op != FOOTER or length != 20 or magic != MAGIC or not crc
                or not len(MAGIC) < start < footer_at or footer_at - start > MAX_SUMMARY_BYTES):
            return None
        f.seek(start)
        data = f.read(footer_at - start + 9 + 16)  # the summary, the footer up to its CRC
        if zlib.crc32(data) != crc:
            return None
        schemas, channels, statistics, chunks = {}, {}, None, []
        pos, end = 0, len(data) - 25
        while pos < end:
            op, length = struct.unpack_from("<BQ", data, pos)
            body = pos + 9
            if (length > min(end - body, MAX_RECORD_BYTES) or op in _DATA_ONLY or op == 0
                    or 0x10 <= op < 0x80):
                return None
            r = _Fields(data, body, body + length)
            if op in (SCHEMA, CHANNEL):
                table, key, value = McapScan._definition(op, r, schemas, channels)
                table[key] = value
            elif op == STATISTICS:
                if statistics is not None:
                    return None
                statistics = (r.int("<Q"), r.int("<H"), r.int("<I"), r.int("<I"), r.int("<I"),
                              r.int("<I"), r.int("<Q"), r.int("<Q"), r.ids())
            elif op == CHUNK_INDEX:
                chunks.append((r.int("<Q"), r.int("<Q"), r.int("<Q"), r.int("<Q"), r.ids(),
                               r.int("<Q"), r.string(), r.int("<Q"), r.int("<Q")))
            pos = body + length
        if statistics is None or not set(statistics[8]) <= set(channels):
            return None
        data_end = len(MAGIC)
        for _, _, offset, length, ids, *_ in chunks:
            if (offset < data_end or offset + length > start or length > 9 + MAX_RECORD_BYTES
                    or not set(ids) <= set(channels)):
                return None
            data_end = offset + length
        return schemas, channels, statistics, chunks

    def close(self) -> None:
        self._f.close()

    def messages(self, channels: set[int] | None = None) -> Iterator[tuple]:
        """``(channel id, sequence, log_time_ns, publish_time_ns, data)`` of the chunks that
        hold ``channels`` (all if None; a chunk indexed without message indexes is read in any
        case), in file order; Damage at the first problem of a chunk read."""
        for number, entry in enumerate(self.chunks):
            ids = entry[4]
            if channels is not None and ids and not channels & ids.keys():
                continue
            info = self._read_chunk(number, entry)
            for message in self._scan.chunk_messages(info):
                if channels is None or message[1] in channels:
                    yield message[1:]

    def _read_chunk(self, number: int, entry: tuple):
        start, end, offset, length, ids, _, compression, compressed, uncompressed = entry
        self.chunks_read += 1
        self._f.seek(offset)
        head = self._f.read(9)
        op, size = struct.unpack("<BQ", head) if len(head) == 9 else (0, 0)
        if op != CHUNK or 9 + size != length:
            raise Damage(offset, f"chunk {number + 1}: the summary's chunk index puts a chunk "
                                 f"of {length} bytes here, the file has none")
        try:
            info = self._scan.read_chunk(number, self._f.read(size), offset, length)
        except _Bad as exc:
            raise Damage(offset, f"chunk record: {exc}") from None
        said = (start, end, compression, compressed, uncompressed)
        if said != (info.start_ns, info.end_ns, info.compression, info.compressed_size,
                    info.uncompressed_size) or ids and set(ids) != set(info.index):
            raise Damage(offset, f"chunk {number + 1}: the summary's chunk index does not match "
                                 f"the chunk")
        return info
