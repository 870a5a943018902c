"""Bag readers are bounded by the file: hostile MCAP files (a zstd bomb, chunks that lie about
their size or declare a ratio no writer makes, a sparse 1 TiB file, a million one-message
chunks) end `drive-ros info` and `drive-ros recover` in bounded time and memory, with one line
and exit 2 or a damage report that names the chunk, and recover writes no more than the valid
data.

The files are built here byte by byte (MCAP framing: https://mcap.dev/spec), in ``tmp_path``.
Each command runs in a process of its own, measured with ``os.wait4`` by a small parent (its
own peak RSS and CPU time, printed). The bounds asserted are generous (60 s of CPU, 300 MB):
speed is measured, not asserted."""
from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
import zlib

import lz4.frame
import pytest
import zstandard

from drive_ros.bag import bag_info, read_raw
from drive_ros.bag.scan import MAX_CHUNK_BYTES, MAX_RATIO, MAX_RECORD_BYTES

from conftest import CLI, REPO

HEADER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX = 1, 3, 4, 5, 6, 7
MAGIC = b"\x89MCAP0\r\n"
CPU_LIMIT_S, WALL_LIMIT_S, RSS_LIMIT_MB = 60, 600, 300
MIB = 1 << 20


def _str(s: str) -> bytes:
    return struct.pack("<I", len(s)) + s.encode()


def _rec(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _head() -> bytes:
    """Magic, header, and the schema and channel of /x (std_msgs/Float64, channel 1)."""
    schema = _rec(SCHEMA, struct.pack("<H", 1) + _str("std_msgs/msg/Float64") + _str("ros2msg")
                  + _str("float64 data"))
    channel = _rec(CHANNEL, struct.pack("<HH", 1, 1) + _str("/x") + _str("cdr")
                   + struct.pack("<I", 0))
    return MAGIC + _rec(HEADER, _str("ros2") + _str("hostile")) + schema + channel


def _message(t_ns: int, value: float = 0.0) -> bytes:
    return _rec(MESSAGE, struct.pack("<HIQQ", 1, 1, t_ns, t_ns) + b"\0\1\0\0"
                + struct.pack("<d", value))


def _chunk(records: bytes, t0: int, t1: int, compression: str = "", size: int | None = None
           ) -> bytes:
    """A chunk record of ``records``, compressed with ``compression``, its uncompressed size
    declared as ``size`` (default: the real one); CRC right."""
    stored = {"": lambda b: b, "lz4": lz4.frame.compress,
              "zstd": zstandard.ZstdCompressor(level=19).compress}[compression](records)
    return _rec(CHUNK, struct.pack("<QQQI", t0, t1, len(records) if size is None else size,
                                   zlib.crc32(records)) + _str(compression)
                + struct.pack("<Q", len(stored)) + stored)


def _good_chunk(t0: int, n: int = 10) -> bytes:
    return _chunk(b"".join(_message(t0 + k, k) for k in range(n)), t0, t0 + n - 1, "zstd")


def _bag(tmp_path, data: bytes, name: str = "bag"):
    bag = tmp_path / name
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(data)
    return bag


_MEASURE = """
import json, os, subprocess, sys
proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL)
_, status, usage = os.wait4(proc.pid, 0)
print(json.dumps([os.waitstatus_to_exitcode(status), usage.ru_utime + usage.ru_stime,
                  usage.ru_maxrss / 1024]))
"""  # a small parent: a child's peak RSS counts its parent's RSS at the fork


def _run(*args) -> tuple[int, str, dict]:
    """``drive-ros ARGS`` in a process of its own: (exit code, stderr, {wall_s, cpu_s,
    rss_mb})."""
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-c", _MEASURE, *CLI, *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO,
                            start_new_session=True)
    watchdog = threading.Timer(WALL_LIMIT_S, os.killpg, (proc.pid, signal.SIGKILL))
    watchdog.start()
    try:
        out, err = proc.communicate()
    finally:
        watchdog.cancel()
    assert proc.returncode == 0, f"killed after {WALL_LIMIT_S} s: {err[-3000:]}"
    code, cpu_s, rss_mb = json.loads(out)
    return code, err.decode(errors="replace"), {"wall_s": time.monotonic() - t0,
                                                "cpu_s": cpu_s, "rss_mb": rss_mb}


def _bounded(what: str, *args) -> tuple[int, str]:
    code, err, cost = _run(*args)
    print(f"{what}: exit {code}, {cost['wall_s']:.2f} s wall, {cost['cpu_s']:.2f} s CPU, "
          f"peak RSS {cost['rss_mb']:.0f} MB")
    assert "Traceback" not in err, err[-3000:]
    assert cost["cpu_s"] < CPU_LIMIT_S and cost["rss_mb"] < RSS_LIMIT_MB, (what, cost)
    return code, err


def _mcap_bytes(bag) -> int:
    return sum(p.stat().st_size for p in bag.glob("*.mcap"))


# -- chunks that decompress to much more than the file -----------------------------------------

@pytest.fixture(scope="module")
def bomb(tmp_path_factory):
    """Four zstd chunks that really decompress to 128 MiB of valid messages each (declared so,
    CRCs right), then one good chunk of 10 messages: some kB on disk."""
    one = _message(1000)
    records = one * (128 * MIB // len(one))
    bomb = _chunk(records, 1000, 1000, "zstd")
    data = _head() + bomb * 4 + _good_chunk(2000)
    return _bag(tmp_path_factory.mktemp("bomb"), data)


def test_a_zstd_bomb_is_refused_from_its_declared_size(bomb, tmp_path):
    assert (bomb / "bag_0.mcap").stat().st_size < 200_000
    code, err = _bounded("info of a zstd bomb", "info", bomb)
    assert code == 2 and "is damaged: 4 problem(s)" in err, err
    problems = bag_info(bomb)["problems"]
    assert len(problems) == 4, problems
    for k, text in enumerate(problems):
        assert f"chunk {k + 1} " in text and f"(at most {MAX_CHUNK_BYTES})" in text, text
    code, err = _bounded("recover of a zstd bomb", "recover", bomb, "--out", tmp_path / "out")
    assert code == 0 and "wrote" in err and ": 10 messages" in err, err
    assert _mcap_bytes(tmp_path / "out") < 10_000  # the good chunk only
    assert len(list(read_raw(tmp_path / "out"))) == 10


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_a_chunk_is_decompressed_no_further_than_its_declared_size(tmp_path, compression):
    """A chunk that declares 64 KiB and holds 16 MiB: read to 64 KiB + 1 byte, then refused."""
    one = _message(1000)
    records = one * (16 * MIB // len(one))
    bag = _bag(tmp_path, _head() + _chunk(records, 1000, 1000, compression, size=64 * 1024))
    code, err = _bounded(f"info of a {compression} chunk larger than declared", "info", bag)
    assert code == 2, err
    (problem,) = bag_info(bag)["problems"]
    assert "chunk 1 " in problem and "more bytes uncompressed, 65536 declared" in problem


def test_a_declared_size_beyond_the_ratio_is_refused_unread(tmp_path):
    """16 MiB of valid messages (within the absolute cap) in a few kB of zstd: no writer
    compresses a bag that well, so the chunk is refused before it is decompressed."""
    one = _message(1000)
    records = one * (16 * MIB // len(one))
    chunk = _chunk(records, 1000, 1000, "zstd")
    assert len(chunk) * MAX_RATIO < len(records) <= MAX_CHUNK_BYTES
    bag = _bag(tmp_path, _head() + chunk + _good_chunk(2000))
    code, err = _bounded("info of a chunk beyond the ratio", "info", bag)
    assert code == 2, err
    (problem,) = bag_info(bag)["problems"]
    assert "chunk 1 " in problem and f"a ratio above {MAX_RATIO}:1" in problem, problem
    code, err = _bounded("recover of a chunk beyond the ratio", "recover", bag,
                         "--out", tmp_path / "out")
    assert code == 0 and ": 10 messages" in err, err


# -- a sparse file ----------------------------------------------------------------------------

@pytest.mark.parametrize("tail", ["zeros", "long record"])
def test_a_sparse_terabyte_file_ends_at_its_first_invalid_record(tmp_path, tail):
    """177 bytes on disk, 1 TiB long: after the valid records come zeros (no valid opcode), or
    a record whose length reaches 512 GiB into them; neither is read."""
    data = _head() + _message(5)
    if tail == "long record":
        data += struct.pack("<BQ", CHUNK, 512 << 30)
    bag = _bag(tmp_path, data)
    subprocess.run(["truncate", "-s", "1T", bag / "bag_0.mcap"], check=True)
    assert (bag / "bag_0.mcap").stat().st_blocks * 512 < MIB  # really sparse
    code, err = _bounded(f"info of a sparse 1 TiB file ({tail})", "info", bag)
    assert code == 2 and "is damaged: 1 problem(s)" in err, err
    (problem,) = bag_info(bag)["problems"]
    at = len(_head()) + len(_message(5))
    expected = "not an MCAP record (opcode 0x00)" if tail == "zeros" else \
        f"chunk record of {512 << 30} bytes (at most {MAX_RECORD_BYTES})"
    assert problem.startswith(f"bag_0.mcap: byte {at}: {expected}"), problem
    code, err = _bounded(f"recover of a sparse 1 TiB file ({tail})", "recover", bag,
                         "--out", tmp_path / "out")
    assert code == 0 and ": 1 messages" in err, err
    assert _mcap_bytes(tmp_path / "out") < 10_000


def test_a_short_run_of_zeros_at_the_end_of_an_unfinished_file_is_a_cut(tmp_path):
    """What a killed writer can leave (zeros up to one record long) is where the file ends, not
    damage; a longer run is damage."""
    bag = _bag(tmp_path, _head() + _good_chunk(1000) + bytes(MAX_RECORD_BYTES))
    info = bag_info(bag)
    assert not info["problems"] and info["message_count"] == 10, info
    assert "it ends in zeros (never written)" in info["incomplete"][0], info["incomplete"]
    with open(bag / "bag_0.mcap", "ab") as f:
        f.write(b"\0")
    assert "not an MCAP record (opcode 0x00)" in bag_info(bag)["problems"][0]


# -- many small chunks ------------------------------------------------------------------------

def test_a_million_one_message_chunks_are_read_in_bounded_memory(tmp_path):
    """1,000,000 chunks of one message each, with their message indexes (123 MB): info reads
    them all in memory that does not grow with their number (8 bytes a chunk)."""
    n = 1_000_000
    bag = tmp_path / "bag"
    bag.mkdir()
    with open(bag / "bag_0.mcap", "wb") as f:
        f.write(_head())
        for k in range(n):
            f.write(_chunk(_message(k), k, k) + _rec(MESSAGE_INDEX, struct.pack("<HI", 1, 16)
                                                     + struct.pack("<QQ", k, 0)))
    code, err = _bounded("info of a million one-message chunks", "info", bag)
    assert code == 0, err
    info = bag_info(bag)
    assert info["chunks"] == n and info["message_count"] == n and not info["problems"], info
