"""Bags written by drive_ros.bag read back identically with rosbags, mcap-ros2 and our reader."""
import array
import dataclasses
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3, Vector3Stamped
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from drive_ros.bag import (
    BagWriter, bag_info, canonical_cdr, msg_definition, qos_profile_yaml, read_messages, read_raw,
    read_signals, type_hash,
)

T0_NS = 1_000_000_000
TS_NS = 62_500  # 16 kHz sampling period
N_PERIODS = 6000
LATENCY_NS = 1_000  # log time - header stamp, so 't' from header is distinguishable

CURRENT = "/drive0/current_dq_meas"
ROTOR = "/drive0/rotor"
TORQUE_REF = "/drive0/torque_ref"
STATUS = "/drive0/controller_status"
CLOCK = "/clock"
TYPES = {
    CURRENT: "geometry_msgs/msg/Vector3Stamped",
    ROTOR: "sensor_msgs/msg/JointState",
    TORQUE_REF: "std_msgs/msg/Float64",
    STATUS: "diagnostic_msgs/msg/DiagnosticArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
}
QOS = {
    CURRENT: qos_profile_yaml(),
    ROTOR: qos_profile_yaml(reliability="best_effort", history="keep_last", depth=10),
    TORQUE_REF: qos_profile_yaml(durability="transient_local", history="keep_last", depth=1),
    STATUS: qos_profile_yaml(),
    CLOCK: qos_profile_yaml(history="unknown"),
}


def _time(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns):
    return Header(stamp=_time(ns), frame_id="dq")


def make_records():
    """Deterministic list of (topic, msg, log_time_ns, publish_time_ns) in write order."""
    rng = np.random.default_rng(7)
    records = []
    for k in range(N_PERIODS):
        t = T0_NS + k * TS_NS
        log = t + LATENCY_NS
        records.append((CLOCK, Clock(clock=_time(t)), t, t))
        i_d, i_q, z = rng.normal(size=3)
        records.append((CURRENT, Vector3Stamped(header=_header(t), vector=Vector3(
            x=float(i_d), y=float(i_q), z=float(z))), log, t))
        if k % 7 == 3:  # a joint state without values: read_signals gives NaN
            rotor = JointState(header=_header(t), name=["rotor"])
        else:
            rotor = JointState(header=_header(t), name=["rotor"], position=[k * 1e-3],
                               velocity=[float(rng.normal())], effort=[float(rng.normal())])
        records.append((ROTOR, rotor, log, t))
        if k % 10 == 0:
            records.append((TORQUE_REF, Float64(data=float(k) / 7.0), log, t))
        if k % 4 == 0:
            values = [KeyValue(key="compute_time", value=repr(float(rng.uniform(1e-5, 2e-5)))),
                      KeyValue(key="saturated", value="False"),
                      KeyValue(key="iterations", value=str(k % 5))]
            if k % 8 == 0:
                values.append(KeyValue(key="active_constraints", value=str(k % 3)))
            records.append((STATUS, DiagnosticArray(header=_header(t), status=[
                DiagnosticStatus(level=DiagnosticStatus.OK, name="deadbeat", message="ok",
                                 hardware_id="sim", values=values),
                DiagnosticStatus(level=DiagnosticStatus.WARN, name="limits", message="u_max",
                                 hardware_id="sim",
                                 values=[KeyValue(key="u_max", value="325.0")]),
            ]), log, t))
    return records


def write_bag(bag_dir, records):
    with BagWriter(bag_dir) as writer:
        for topic in TYPES:
            writer.add_topic(topic, TYPES[topic], QOS[topic])
        for topic, msg, log, pub in records:
            writer.write(topic, serialize_message(msg), log, pub)
    return Path(bag_dir)


@pytest.fixture(scope="module")
def records():
    return make_records()


@pytest.fixture(scope="module")
def bag(tmp_path_factory, records):
    return write_bag(tmp_path_factory.mktemp("w") / "bag", records)


def plain(obj):
    """rclpy / rosbags / mcap-ros2 message -> nested dicts and lists of plain values."""
    if isinstance(obj, bytes) and len(obj) == 1:  # rclpy 'byte' field; others give an int
        return obj[0]
    if isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, (list, tuple, array.array, np.ndarray)):
        return [plain(x) for x in obj]
    if hasattr(obj, "get_fields_and_field_types"):  # rclpy
        names = list(obj.get_fields_and_field_types())
    elif dataclasses.is_dataclass(obj):  # rosbags
        names = [f.name for f in dataclasses.fields(obj)]
    else:  # mcap_ros2 dynamic class
        names = list(obj.__slots__)
    # ROS 2 field names are lowercase; skip constants (uppercase) and rosbags' __msgtype__
    return {n: plain(getattr(obj, n)) for n in names if n.islower() and not n.startswith("_")}


def test_rosbags_reads_every_message(bag, records):
    typestore = get_typestore(Stores.ROS2_KILTED)
    got = {topic: [] for topic in TYPES}
    with Reader(bag) as reader:
        assert reader.message_count == len(records)
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        for conn in reader.connections:
            assert conn.digest == type_hash(conn.msgtype)
            assert conn.msgcount == sum(1 for r in records if r[0] == conn.topic)
        for conn, timestamp, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            got[conn.topic].append((timestamp, plain(msg)))
    for topic in TYPES:  # rosbags merges topics by log time; compare each topic in order
        want = [(log, plain(msg)) for t, msg, log, _ in records if t == topic]
        assert got[topic] == want, topic


def test_mcap_ros2_decodes_every_message_in_file_order(bag, records):
    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(records)
        assert summary.chunk_indexes and all(c.compression == "" for c in summary.chunk_indexes)
        got = [(ch.topic, schema.name, m.log_time, m.publish_time, plain(decoded))
               for schema, ch, m, decoded in reader.iter_decoded_messages(log_time_order=False)]
    want = [(t, TYPES[t], log, pub, plain(msg)) for t, msg, log, pub in records]
    assert got == want


def test_read_messages_returns_every_message_in_order(bag, records):
    got = [(t, ty, log, plain(msg)) for t, ty, log, msg in read_messages(bag)]
    assert got == [(t, TYPES[t], log, plain(msg)) for t, msg, log, _ in records]
    only = [t for t, *_ in read_messages(bag, topics=[TORQUE_REF, CLOCK])]
    assert only == [t for t, *_ in records if t in (TORQUE_REF, CLOCK)]


def test_read_raw_bytes_times_and_sequence_numbers(bag, records):
    raw = list(read_raw(bag))
    assert [(t, ty, log, pub, data) for t, ty, log, pub, _, data in raw] == [
        (t, TYPES[t], log, pub, canonical_cdr(TYPES[t], serialize_message(msg)))
        for t, msg, log, pub in records]
    for topic in TYPES:  # per-topic MCAP sequence numbers count from 1
        seqs = [seq for t, _, _, _, seq, _ in raw if t == topic]
        assert seqs == list(range(1, len(seqs) + 1))


def test_read_signals(bag, records):
    sig = read_signals(bag)
    # names relative to the namespace all topics share (here the root: /clock is among them)
    assert set(sig) == {t[1:] for t in TYPES}
    sig = {"/" + k: v for k, v in sig.items()}

    cur = [(m, log) for t, m, log, _ in records if t == CURRENT]
    assert sig[CURRENT]["t"].dtype == np.int64
    np.testing.assert_array_equal(sig[CURRENT]["t"], [
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m, _ in cur])
    assert sig[CURRENT]["t"][0] == T0_NS  # header stamp, not log time
    for axis in "xyz":
        np.testing.assert_array_equal(sig[CURRENT][axis], [getattr(m.vector, axis) for m, _ in cur])

    rotor = [m for t, m, _, _ in records if t == ROTOR]
    for field in ("position", "velocity", "effort"):
        want = [getattr(m, field)[0] if len(getattr(m, field)) else math.nan for m in rotor]
        np.testing.assert_array_equal(sig[ROTOR][field], want)
    assert np.isnan(sig[ROTOR]["position"][3]) and not np.isnan(sig[ROTOR]["position"][4])

    ref = [(m, log) for t, m, log, _ in records if t == TORQUE_REF]
    assert set(sig[TORQUE_REF]) == {"t", "data"}
    np.testing.assert_array_equal(sig[TORQUE_REF]["t"], [log for _, log in ref])  # log time
    np.testing.assert_array_equal(sig[TORQUE_REF]["data"], [m.data for m, _ in ref])

    status = [m for t, m, _, _ in records if t == STATUS]
    assert set(sig[STATUS]) == {"t", "deadbeat/compute_time", "deadbeat/iterations",
                                "deadbeat/active_constraints", "limits/u_max"}
    np.testing.assert_array_equal(sig[STATUS]["deadbeat/compute_time"],
                                  [float(m.status[0].values[0].value) for m in status])
    np.testing.assert_array_equal(sig[STATUS]["limits/u_max"], np.full(len(status), 325.0))
    active = sig[STATUS]["deadbeat/active_constraints"]
    assert np.isnan(active[1]) and active[2] == float(8 % 3)  # only every 2nd message has it

    assert set(sig[CLOCK]) == {"t"}
    np.testing.assert_array_equal(sig[CLOCK]["t"], [log for t, _, log, _ in records if t == CLOCK])


def test_metadata_yaml(bag, records):
    text = (bag / "metadata.yaml").read_text()
    assert "&id" not in text and "*id" not in text
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    logs = [log for _, _, log, _ in records]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["starting_time"] == {"nanoseconds_since_epoch": min(logs)}
    assert info["duration"] == {"nanoseconds": max(logs) - min(logs)}
    assert info["message_count"] == len(records)
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["files"] == [{"path": "bag_0.mcap",
                              "starting_time": {"nanoseconds_since_epoch": min(logs)},
                              "duration": {"nanoseconds": max(logs) - min(logs)},
                              "message_count": len(records)}]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert "custom_data" in info
    assert info["ros_distro"] == "kilted"
    topics = info["topics_with_message_count"]
    assert [t["topic_metadata"]["name"] for t in topics] == list(TYPES)
    for entry in topics:
        meta = entry["topic_metadata"]
        assert set(meta) == {"name", "type", "serialization_format", "offered_qos_profiles",
                             "type_description_hash"}
        assert meta["type"] == TYPES[meta["name"]]
        assert meta["serialization_format"] == "cdr"
        assert meta["offered_qos_profiles"] == yaml.safe_load(QOS[meta["name"]])
        assert meta["type_description_hash"] == type_hash(meta["type"])
        assert entry["message_count"] == sum(1 for r in records if r[0] == meta["name"])


def test_mcap_records_match_rosbag2(bag):
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos_in_yaml = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
                   for t in info["topics_with_message_count"]}
    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "cdr"
            assert schema.encoding == "ros2msg" and schema.name == TYPES[channel.topic]
            assert schema.data.decode() == msg_definition(schema.name)
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert channel.metadata["offered_qos_profiles"] == QOS[channel.topic]
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == \
                qos_in_yaml[channel.topic]
            assert channel.metadata["topic_type_hash"] == type_hash(schema.name)
        assert len(summary.schemas) == len(set(TYPES.values()))
        (record,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert yaml.safe_load(record.metadata["serialized_metadata"]) == info


def test_msg_definition_and_hash():
    text = msg_definition("geometry_msgs/msg/Vector3Stamped")
    parts = text.split("\n" + "=" * 80 + "\n")
    assert "std_msgs/Header header" in parts[0] and "Vector3 vector" in parts[0]
    assert [p.splitlines()[0] for p in parts[1:]] == [
        "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert "float64 x" in parts[1] and "uint32 nanosec" in parts[3]
    assert msg_definition("std_msgs/msg/Float64").count("MSG:") == 0
    assert type_hash("std_msgs/msg/Float64").startswith("RIHS01_")
    assert len(type_hash("std_msgs/msg/Float64")) == len("RIHS01_") + 64
    with pytest.raises(LookupError, match="NoSuchType"):
        msg_definition("std_msgs/msg/NoSuchType")
    with pytest.raises(ValueError):
        qos_profile_yaml(reliability="sometimes")


def test_canonical_cdr_matches_an_independent_serializer(records):
    """Canonical bytes = what rosbags serializes (zero padding, exact length) for every message,
    while serialize_message may add uninitialized padding and an over-estimated tail."""
    typestore = get_typestore(Stores.ROS2_KILTED)
    for topic, msg, _, _ in records[:4000]:
        raw = serialize_message(msg)
        canon = canonical_cdr(TYPES[topic], raw)
        assert len(canon) <= len(raw)
        assert canon == typestore.serialize_cdr(
            typestore.deserialize_cdr(canon, TYPES[topic]), TYPES[topic])
    with pytest.raises(ValueError):
        canonical_cdr(TYPES[ROTOR], serialize_message(records[2][1])[:30])


def test_byte_identical_output(tmp_path, records):
    part = records[:3000]
    a = write_bag(tmp_path / "a" / "bag", part)
    b = write_bag(tmp_path / "b" / "bag", part)
    assert (a / "bag_0.mcap").read_bytes() == (b / "bag_0.mcap").read_bytes()
    assert (a / "metadata.yaml").read_bytes() == (b / "metadata.yaml").read_bytes()
    c = write_bag(tmp_path / "c" / "bag", part[:-1])
    assert (a / "bag_0.mcap").read_bytes() != (c / "bag_0.mcap").read_bytes()


def _messages_in_complete_chunks(mcap_path, cut):
    """Number of messages in the chunks that lie wholly before byte offset ``cut``."""
    count = 0
    with open(mcap_path, "rb") as f:
        for index in make_reader(f).get_summary().chunk_indexes:
            if index.chunk_start_offset + index.chunk_length <= cut:
                f.seek(index.chunk_start_offset + 1 + 8)
                chunk = Chunk.read(ReadDataStream(f))
                count += sum(isinstance(r, Message) for r in breakup_chunk(chunk))
    return count


def test_truncated_bag_reads_up_to_last_complete_chunk(tmp_path, bag, records):
    data = (bag / "bag_0.mcap").read_bytes()
    cut = int(len(data) * 0.6)
    trunc = tmp_path / "bag"
    trunc.mkdir()
    (trunc / "bag_0.mcap").write_bytes(data[:cut])  # and no metadata.yaml
    expected = _messages_in_complete_chunks(bag / "bag_0.mcap", cut)
    assert 0 < expected < len(records)
    got = [(t, log, plain(msg)) for t, _, log, msg in read_messages(trunc)]
    assert len(got) == expected
    assert got == [(t, log, plain(msg)) for t, msg, log, _ in records[:expected]]
    info = bag_info(trunc)
    assert not info["complete"] and info["message_count"] == expected
    assert len(read_signals(trunc)[CURRENT[1:]]["t"]) == sum(1 for r in records[:expected]
                                                         if r[0] == CURRENT)
    (trunc / "bag_0.mcap").write_bytes(data[:100])  # cut inside the first chunk
    assert list(read_messages(trunc)) == []


def test_killed_writer_leaves_readable_bag(tmp_path, records):
    """A process that dies without close() leaves its completed chunks on disk."""
    script = textwrap.dedent(f"""
        import os
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Float64
        from drive_ros.bag import BagWriter, qos_profile_yaml
        w = BagWriter({str(tmp_path / "bag")!r})
        w.add_topic("/x", "std_msgs/msg/Float64", qos_profile_yaml())
        for k in range(50000):
            w.write("/x", serialize_message(Float64(data=k * 0.5)), 1000 + k, 1000 + k)
        os._exit(0)
    """)
    subprocess.run([sys.executable, "-c", script], check=True, env=os.environ.copy())
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    got = [(log, msg.data) for _, _, log, msg in read_messages(tmp_path / "bag")]
    assert 0 < len(got) < 50000
    assert len(got) > 50000 * 0.8  # all but the last (unfinished) chunk
    assert got == [(1000 + k, k * 0.5) for k in range(len(got))]


def test_bag_info(bag, records):
    info = bag_info(bag)
    logs = [log for _, _, log, _ in records]
    assert info["complete"] and info["files"] == ["bag_0.mcap"]
    assert info["message_count"] == len(records)
    assert (info["start_ns"], info["end_ns"]) == (min(logs), max(logs))
    assert info["duration_ns"] == max(logs) - min(logs)
    assert info["topics"] == {t: {"type": TYPES[t], "message_count": sum(
        1 for r in records if r[0] == t)} for t in TYPES}


def test_writer_guards(tmp_path):
    writer = BagWriter(tmp_path / "bag")
    writer.add_topic("/a", "std_msgs/msg/Float64", qos_profile_yaml())
    with pytest.raises(KeyError, match="/not_added"):
        writer.write("/not_added", serialize_message(Float64()), 0, 0)
    with pytest.raises(ValueError, match="/a"):
        writer.add_topic("/a", "std_msgs/msg/Float64", qos_profile_yaml())
    with pytest.raises(LookupError):
        writer.add_topic("/b", "std_msgs/msg/NoSuchType", qos_profile_yaml())
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(ValueError):
        writer.write("/a", serialize_message(Float64()), 0, 0)
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "bag")
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["message_count"] == 0
    with Reader(tmp_path / "bag") as reader:  # an empty bag is still a valid bag
        assert reader.message_count == 0 and [c.topic for c in reader.connections] == ["/a"]


def test_read_signals_names_topics_relative_to_the_drive_namespace(tmp_path):
    """A namespaced drive's bag (/drive0/...) gives the same keys as a drive in the root."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    from drive_ros.bag.reader import drive_namespace

    for ns in ("/drive0/", "/"):
        bag = tmp_path / ns.strip("/") / "bag" if ns != "/" else tmp_path / "root"
        with BagWriter(bag) as w:
            for name in ("torque_ref", "speed_ref"):
                w.add_topic(ns + name, "std_msgs/msg/Float64", qos_profile_yaml())
                w.write(ns + name, serialize_message(Float64(data=1.5)), 10, 10)
        assert drive_namespace(bag) == ns
        sig = read_signals(bag)
        assert set(sig) == {"torque_ref", "speed_ref"} and sig["torque_ref"]["data"][0] == 1.5
        assert set(read_signals(bag, topics=["torque_ref"])) == {"torque_ref"}
        assert set(read_signals(bag, topics=[ns + "speed_ref"])) == {"speed_ref"}
