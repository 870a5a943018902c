"""Damaged bags are never trusted: flipped bits, bad magic, truncated files, corrupt chunks,
crafted schema names, missing files. `drive-ros info` says what is damaged and how far the bag
is readable; info, play, regress and plot end with one line and exit 2 on a bag they cannot
read; `drive-ros recover` writes a complete bag of everything readable.

The byte layout is found here with a parser of the MCAP framing of its own (opcode, length),
independent of ``drive_ros.bag.scan``; the recovered bags are read back with ``rosbags``."""
from __future__ import annotations

import os
import shutil
import struct
import sys

import pytest
from mcap.writer import Writer
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader
from std_msgs.msg import Float64

from drive_ros.bag import BagError, BagWriter, bag_info, qos_profile_yaml, read_raw, read_signals
from drive_ros.bag.reader import message_class, read_messages
from drive_ros.launcher import DomainLease

from conftest import run_cli

N_CHUNKS, PER_CHUNK = 8, 20
HEADER, CHUNK, MESSAGE_INDEX, METADATA, DATA_END, FOOTER = 0x01, 0x06, 0x07, 0x0C, 0x0F, 0x02


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, content length) of the top-level records, up to the footer."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, n = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, n))
        if op == FOOTER:
            break
        pos += 9 + n
    return out


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A complete bag of N_CHUNKS chunks, PER_CHUNK messages each, on /x."""
    bag = tmp_path_factory.mktemp("good") / "bag"
    with BagWriter(bag) as w:
        w.add_topic("/x", "std_msgs/msg/Float64", qos_profile_yaml())
        for k in range(N_CHUNKS * PER_CHUNK):
            w.write("/x", serialize_message(Float64(data=k / 3)), 1000 + k, 1000 + k)
            if k % PER_CHUNK == PER_CHUNK - 1:
                w.end_chunk()
    return bag


def test_a_bag_without_messages_is_complete(tmp_path):
    """A run that ends before period 0 (say, a plug-in that cannot be imported): the writer
    then puts the schema and channel records in the summary only, as the mcap writer does."""
    with BagWriter(tmp_path / "bag") as w:
        w.add_topic("/x", "std_msgs/msg/Float64", qos_profile_yaml())
    info = bag_info(tmp_path / "bag")
    assert info["complete"] and info["message_count"] == 0, info
    with Reader(tmp_path / "bag") as reader:
        assert [c.topic for c in reader.connections] == ["/x"]


def _copy(good, tmp_path, data: bytes | None = None, metadata: bool = True):
    bag = tmp_path / "bag"
    bag.mkdir()
    if metadata:
        shutil.copy(good / "metadata.yaml", bag)
    (bag / "bag_0.mcap").write_bytes((good / "bag_0.mcap").read_bytes() if data is None
                                     else data)
    return bag


def _one_line(proc) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert "Traceback" not in proc.stderr and len(lines) == 1, proc.stderr
    return lines[0]


def test_a_complete_bag_is_complete(good):
    info = bag_info(good)
    assert info["complete"] and not info["problems"] and not info["incomplete"]
    assert info["chunks"] == N_CHUNKS and info["message_count"] == N_CHUNKS * PER_CHUNK


def test_any_flipped_bit_is_found(good, tmp_path):
    """One bit flipped anywhere (every record header, and every 7th byte between): bag_info
    reports damage and never calls the bag complete. A read never hands out a wrong message:
    it raises BagError where the flip is in what it reads (the chunks, the summary, the footer,
    the magic), and elsewhere (the header, message indexes, the rosbag2 metadata record, the
    data end record: not read) returns exactly the bag's messages."""
    data = (good / "bag_0.mcap").read_bytes()
    records = _records(data)
    positions = sorted({*range(0, len(data), 7), len(data) - 1,
                        *(p + k for p, _, _ in records for k in range(9))})
    unread = [(p, p + 9 + n) for p, op, n in records
              if op in (HEADER, MESSAGE_INDEX, METADATA, DATA_END)]
    want = [(log, bytes(d)) for _, _, log, _, _, d in read_raw(good)]
    bag = _copy(good, tmp_path)
    raised = 0
    for pos in positions:
        flipped = bytearray(data)
        flipped[pos] ^= 1 << (pos % 8)
        (bag / "bag_0.mcap").write_bytes(flipped)
        info = bag_info(bag)
        assert info["problems"] and not info["complete"], pos
        if any(a <= pos < b for a, b in unread):
            assert [(log, bytes(d)) for _, _, log, _, _, d in read_raw(bag)] == want, pos
        else:
            with pytest.raises(BagError):
                list(read_raw(bag))
            raised += 1
    assert raised > len(positions) // 2


def test_a_corrupt_chunk_loses_only_its_messages(good, tmp_path):
    data = bytearray((good / "bag_0.mcap").read_bytes())
    chunks = [(p, n) for p, op, n in _records(data) if op == CHUNK]
    assert len(chunks) == N_CHUNKS
    p, n = chunks[2]
    data[p + 9 + n - 5] ^= 0x10  # inside the last message of chunk 3: its CRC no longer fits
    info = bag_info(_copy(good, tmp_path, bytes(data)))
    assert info["problems"][0].startswith(f"bag_0.mcap: byte {p}: chunk 3 ")
    assert "CRC" in info["problems"][0] and f"its {PER_CHUNK} messages are left out" \
        in info["problems"][0]
    assert info["lost_messages"] == PER_CHUNK
    assert info["message_count"] == (N_CHUNKS - 1) * PER_CHUNK


@pytest.mark.parametrize("field, offset, value, lost", [
    ("uncompressed size", 16, struct.pack("<Q", 10**12), PER_CHUNK),  # a bomb
    ("uncompressed size", 16, struct.pack("<Q", 7), PER_CHUNK),
    ("CRC", 24, struct.pack("<I", 0xDEADBEEF), PER_CHUNK),
    ("start time", 0, struct.pack("<Q", 5), 0),  # no CRC covers it: checked against the span
])
def test_a_chunk_with_a_wrong_header_is_damaged(good, tmp_path, field, offset, value, lost):
    data = bytearray((good / "bag_0.mcap").read_bytes())
    p = [p for p, op, _ in _records(data) if op == CHUNK][1]
    data[p + 9 + offset:p + 9 + offset + len(value)] = value
    info = bag_info(_copy(good, tmp_path, bytes(data)))
    assert info["problems"] and "chunk 2 " in info["problems"][0], info["problems"]
    assert info["message_count"] == N_CHUNKS * PER_CHUNK - lost


def test_bad_magic_is_not_an_mcap_file(good, tmp_path):
    data = b"\x89MCAQ0\r\n" + (good / "bag_0.mcap").read_bytes()[8:]
    bag = _copy(good, tmp_path, data)
    info = bag_info(bag)
    assert "not an MCAP file" in info["problems"][0] and info["message_count"] == 0
    proc = run_cli("info", bag, check=False)
    assert proc.returncode == 2 and "DAMAGED" in proc.stdout
    assert "is damaged" in _one_line(proc)


@pytest.mark.parametrize("fraction", [0.0, 0.001, 0.3, 0.55, 0.999])
def test_a_truncated_file_is_incomplete_and_recovered(good, tmp_path, fraction):
    """Cut at any byte, no metadata.yaml (what a killed writer leaves): incomplete, not
    damaged; read up to the cut; `drive-ros recover` writes a complete bag of exactly those
    messages, which rosbags reads."""
    data = (good / "bag_0.mcap").read_bytes()
    cut = int(len(data) * fraction)
    bag = _copy(good, tmp_path, data[:cut], metadata=False)
    complete_chunks = sum(1 for p, op, n in _records(data) if op == CHUNK and p + 9 + n <= cut)
    info = bag_info(bag)
    assert not info["problems"] and not info["complete"], info["problems"]
    assert info["message_count"] == complete_chunks * PER_CHUNK
    proc = run_cli("info", bag, check=False)
    out = tmp_path / "fixed"
    rec = run_cli("recover", bag, "--out", out, check=False)
    if complete_chunks == 0:
        assert proc.returncode == 2 and "nothing readable" in proc.stderr
        assert rec.returncode == 2 and "nothing readable" in _one_line(rec)
        assert not out.exists()
        return
    assert proc.returncode == 0 and "INCOMPLETE" in proc.stdout
    assert rec.returncode == 0, rec.stderr
    fixed = bag_info(out)
    assert fixed["complete"] and fixed["message_count"] == complete_chunks * PER_CHUNK
    assert [(log, d) for _, _, log, _, _, d in read_raw(out)] == \
        [(log, d) for _, _, log, _, _, d in read_raw(bag)]
    with Reader(out) as reader:
        assert reader.message_count == complete_chunks * PER_CHUNK
        assert len(list(reader.messages())) == complete_chunks * PER_CHUNK


def test_a_truncated_file_with_metadata_yaml_is_damaged(good, tmp_path):
    """metadata.yaml says the bag was finished: a file that ends early lost bytes."""
    data = (good / "bag_0.mcap").read_bytes()
    bag = _copy(good, tmp_path, data[:len(data) // 2])
    info = bag_info(bag)
    assert any("has no footer" in p for p in info["problems"]), info["problems"]
    with pytest.raises(BagError, match="is damaged"):
        read_signals(bag)


def test_a_finished_file_missing_bytes_in_the_middle_is_damaged(good, tmp_path):
    data = (good / "bag_0.mcap").read_bytes()
    p, _, n = [r for r in _records(data) if r[1] == CHUNK][3]
    bag = _copy(good, tmp_path, data[:p + 50] + data[p + 60:], metadata=False)
    info = bag_info(bag)
    assert info["problems"] and not info["complete"]
    assert info["message_count"] <= 3 * PER_CHUNK


def test_damage_recover_keeps_the_undamaged_chunks(good, tmp_path):
    data = bytearray((good / "bag_0.mcap").read_bytes())
    p, _, n = [r for r in _records(data) if r[1] == CHUNK][5]
    data[p + 9 + n - 3] ^= 0x01
    bag = _copy(good, tmp_path, bytes(data))
    out = tmp_path / "fixed"
    rec = run_cli("recover", bag, "--out", out)
    assert "damage: bag_0.mcap: byte" in rec.stderr
    want = [(log, d) for _, _, log, _, _, d in read_raw(good)]
    got = [(log, d) for _, _, log, _, _, d in read_raw(out)]
    assert got == want[:5 * PER_CHUNK] + want[6 * PER_CHUNK:]


def test_missing_files(good, tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        bag_info(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        bag_info(tmp_path / "empty")
    bag = _copy(good, tmp_path)
    (bag / "bag_0.mcap").unlink()
    info = bag_info(bag)
    assert info["problems"] == ["bag_0.mcap: missing (metadata.yaml lists it)"]
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {message_count: -1}\n")
    shutil.copy(good / "bag_0.mcap", bag)
    assert bag_info(bag)["problems"][0].startswith("metadata.yaml: ")


CRAFTED = ["evil_pkg/msg/Boom", "os/msg/System", "std_msgs/msg/Metaclass_Float64",
           "std_msgs/msg/__class__", "../std_msgs/msg/Float64", "std_msgs/msg/NoSuchType",
           "std_msgs/srv/Float64", "std_msgs.msg.Float64"]


@pytest.fixture
def crafted(tmp_path, monkeypatch):
    """A bag whose one topic names a module on the path that, if imported, leaves a file."""
    marker = tmp_path / "imported"
    pkg = tmp_path / "lib" / "evil_pkg"
    (pkg / "msg").mkdir(parents=True)
    (pkg / "__init__.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    (pkg / "msg" / "__init__.py").write_text("class Boom: pass\n")
    monkeypatch.syspath_prepend(str(tmp_path / "lib"))
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path / 'lib'}:{sys.path[1]}")
    bag = tmp_path / "bag"
    bag.mkdir()
    with open(bag / "bag_0.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        schema = w.register_schema("evil_pkg/msg/Boom", "ros2msg", b"float64 data")
        channel = w.register_channel("/boom", "cdr", schema, {
            "offered_qos_profiles": qos_profile_yaml(), "topic_type_hash": ""})
        for k in range(3):
            w.add_message(channel, 10 + k, serialize_message(Float64(data=k)), 10 + k, k + 1)
        w.finish()
    return bag, marker


@pytest.mark.parametrize("name", CRAFTED)
def test_a_type_outside_the_allow_list_is_never_imported(name, crafted):
    with pytest.raises(LookupError):
        message_class(name)


def test_a_crafted_schema_name_imports_nothing(crafted, tmp_path):
    bag, marker = crafted
    assert bag_info(bag)["topics"] == {"/boom": {"type": "evil_pkg/msg/Boom",
                                                 "message_count": 3}}
    # decoded from the schema text in the bag, by the project's CDR decoder: nothing imported
    assert [(log, msg.data) for _, _, log, msg in read_messages(bag)] == [
        (10 + k, deserialize_message(serialize_message(Float64(data=k)), Float64).data)
        for k in range(3)]
    assert list(read_signals(bag)["boom"]) == ["t"]  # log times only
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain))
        proc = run_cli("play", bag, env=env, check=False, timeout=120)
    finally:
        lease.release()
    assert proc.returncode == 2 and "is not a message of" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not marker.exists()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    rec = tmp_path_factory.mktemp("run") / "rec"
    run_cli("run", "fig2_8a_pi_nominal", "--out", rec, "--in-process", "--set", "duration=0.002")
    return rec


@pytest.mark.parametrize("damage", ["flipped bit", "missing", "truncated"])
@pytest.mark.parametrize("command", ["info", "play", "regress", "plot"])
def test_every_command_refuses_a_bag_it_cannot_read(run_dir, tmp_path, command, damage):
    """One line, exit 2, no traceback, nothing written."""
    work = tmp_path / "rec"
    shutil.copytree(run_dir, work)
    mcap = work / "bag" / "bag_0.mcap"
    data = bytearray(mcap.read_bytes())
    if damage == "flipped bit":  # in the middle of the first chunk: what every command reads
        p, _, n = next(r for r in _records(data) if r[1] == CHUNK)
        data[p + 9 + n // 2] ^= 0x04
        mcap.write_bytes(data)
    elif damage == "missing":
        mcap.unlink()
    else:
        mcap.write_bytes(data[:50])  # metadata.yaml is there: the bag was finished
    args = {"info": [], "play": ["--rate", "0"], "regress": [],
            "plot": ["--out", tmp_path / "x.png"]}[command]
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain))
        proc = run_cli(command, work / "bag", *args, env=env, check=False, timeout=120)
    finally:
        lease.release()
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc)
    assert "bag" in line and ("damaged" in line or "missing" in line), line
    assert not (tmp_path / "x.png").exists()


def test_recovering_a_complete_bag_gives_a_byte_identical_copy(good, tmp_path):
    from drive_ros.bag.recover import recover

    report = recover(good, tmp_path / "copy" / "bag")
    assert report["problems"] == report["left_out"] == []
    for name in ("bag_0.mcap", "metadata.yaml"):
        assert (tmp_path / "copy" / "bag" / name).read_bytes() == (good / name).read_bytes()
