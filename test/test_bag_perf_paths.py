"""The fast bag path and the summary from the stream (issue 12, items 2 and 3) keep the content:

- the MCAP writer gives the bytes of the ``mcap`` library's writer for the same calls (no or lz4
  compression) and the same records (zstd), and its bulk path the bytes of its one-by-one path;
- the in-process run's batched recording equals a message-by-message recording of its records;
- every chunk compression is read by the independent readers (rosbags, mcap + mcap-ros2);
- summary.json's metrics, from the columns collected while the run goes, equal those of the
  whole bag read back, in-process and from the recorder node of a graph.
"""
from __future__ import annotations

import json
import os
import zlib
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
import yaml
import zstandard
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from mcap.reader import make_reader
from mcap.records import (Chunk, ChunkIndex, DataEnd, Footer, MessageIndex, MetadataIndex,
                          Statistics, SummaryOffset)
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from drive_ros.bag import BagWriter, qos_profile_yaml
from drive_ros.bag.cdr import TYPE_NAMES, encode, fixed_layout
from drive_ros.bag.reader import read_raw, read_signals
from drive_ros.bag.recording import COMPRESSION_ENV, open_recording
from drive_ros.bag.schemas import canonical_cdr, msg_definition, type_hash
from drive_ros.bag.writer import _dump
from drive_ros.core import scenario, stepper
from drive_ros.core.bench import period_ns
from drive_ros.core.summary import (STREAM_FILE, StreamSummary, load_stream_summary,
                                    summary_columns)
from drive_ros.core.topics import topic_table
from drive_ros.launcher import run_in_process
from drive_ros.service import build_summary, make_summary

from conftest import SCENARIOS, run_cli

TYPES = {"/v": "geometry_msgs/msg/Vector3Stamped", "/j": "sensor_msgs/msg/JointState",
         "/f": "std_msgs/msg/Float64", "/d": "diagnostic_msgs/msg/DiagnosticArray"}
QOS = {"/v": qos_profile_yaml(), "/j": qos_profile_yaml(), "/f": qos_profile_yaml(depth=10),
       "/d": qos_profile_yaml("best_effort")}


def _messages(n: int = 1500):
    """(topic, rclpy CDR bytes, log time, publish time) of every type, some out of order."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(n):
        t = 1_000_000_000 * 3 + k * 62_500
        v = Vector3Stamped()
        v.header.stamp.sec, v.header.stamp.nanosec = divmod(t, 1_000_000_000)
        v.header.frame_id = "dq" if k % 3 else "alpha_beta"
        v.vector.x, v.vector.y, v.vector.z = (float(x) for x in rng.normal(size=3))
        out.append(("/v", serialize_message(v), t, t))
        j = JointState(name=["rotor"], position=[k * 1e-3], velocity=[float(rng.normal())],
                       effort=[1.5])
        out.append(("/j", serialize_message(j), t + 7, t))
        if k % 5 == 0:
            out.append(("/f", serialize_message(Float64(data=k / 7.0)), t - 3, t - 9))
        if k % 40 == 0:
            s = DiagnosticStatus(name="deadbeat", message="ok", values=[
                KeyValue(key="iterations", value=str(k % 5))])
            out.append(("/d", serialize_message(DiagnosticArray(status=[s])), t, t))
    return out


def _write_new(path: Path, messages, compression: str, chunk_size: int, every: int):
    with BagWriter(path, chunk_size=chunk_size, compression=compression) as w:
        for topic in TYPES:
            w.add_topic(topic, TYPES[topic], QOS[topic])
        for i, (topic, data, log, pub) in enumerate(messages):
            w.write(topic, data, log, pub)
            if i % every == every - 1:
                w.end_chunk()
        info = w.metadata()
    return path / f"{path.name}_0.mcap", info


def _write_reference(path: Path, messages, compression, chunk_size: int, every: int, info):
    """The mcap library's Writer with every CRC on (what the writer did before, at c8492c7,
    plus the data section CRC)."""
    with open(path, "wb") as f:
        m = Writer(f, chunk_size=chunk_size, compression=compression, enable_data_crcs=True)
        m.start(profile="ros2", library="drive_ros")
        schemas, channels, seq = {}, {}, {}
        for topic, type_name in TYPES.items():
            if type_name not in schemas:
                schemas[type_name] = m.register_schema(
                    name=type_name, encoding="ros2msg", data=msg_definition(type_name).encode())
            channels[topic] = m.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schemas[type_name],
                metadata={"offered_qos_profiles": QOS[topic],
                          "topic_type_hash": type_hash(type_name)})
        for i, (topic, data, log, pub) in enumerate(messages):
            seq[topic] = seq.get(topic, 0) + 1
            m.add_message(channel_id=channels[topic], log_time=log, publish_time=pub,
                          data=canonical_cdr(TYPES[topic], data), sequence=seq[topic])
            if i % every == every - 1:
                m.flush()
        m.flush()
        m.add_metadata("rosbag2", {"serialized_metadata": _dump(info)})
        m.finish()
    return path


@pytest.mark.parametrize("compression, kind", [("none", CompressionType.NONE),
                                               ("lz4", CompressionType.LZ4)])
@pytest.mark.parametrize("chunk_size, every", [(256 * 1024, 211), (20_000, 10**9)])
def test_the_writer_gives_the_bytes_of_the_mcap_library_writer(tmp_path, compression, kind,
                                                               chunk_size, every):
    msgs = _messages()
    new, info = _write_new(tmp_path / "new", msgs, compression, chunk_size, every)
    ref = _write_reference(tmp_path / "ref.mcap", msgs, kind, chunk_size, every, info)
    assert new.read_bytes() == ref.read_bytes()


def _content(path: Path):
    """Everything an MCAP reader sees, with each chunk's records uncompressed and without the
    file offsets (they move with the compressed sizes)."""
    records = []
    with open(path, "rb") as f:
        for r in StreamReader(f, skip_magic=False).records:
            if isinstance(r, Chunk):
                data = {"": lambda d: d, "zstd": zstandard.decompress,
                        "lz4": lz4.frame.decompress}[r.compression](r.data)
                assert len(data) == r.uncompressed_size and zlib.crc32(data) == r.uncompressed_crc
                records.append(("chunk", r.message_start_time, r.message_end_time, data))
            elif isinstance(r, ChunkIndex):
                records.append(("chunk index", r.message_start_time, r.message_end_time,
                                list(r.message_index_offsets), r.uncompressed_size))
            elif isinstance(r, MetadataIndex):
                records.append(("metadata index", r.name, r.length))
            elif isinstance(r, DataEnd):  # its CRC covers the stored (compressed) bytes
                records.append(("data end", r.data_section_crc != 0))
            elif not isinstance(r, (MessageIndex, SummaryOffset, Footer, Statistics)):
                records.append(r)  # header, schemas, channels, messages, metadata
    with open(path, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        messages = [(c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                    for _, c, m in reader.iter_messages()]
    return records, messages, (stats.message_count, dict(stats.channel_message_counts),
                               stats.chunk_count, stats.message_start_time,
                               stats.message_end_time)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_bags_hold_the_records_of_the_uncompressed_reference(tmp_path, compression):
    """zstd at the level rosbag2's MCAP storage uses is not the mcap library's level: the
    compressed bytes differ, the records in them do not."""
    msgs = _messages()
    new, info = _write_new(tmp_path / "new", msgs, compression, 256 * 1024, 300)
    ref = _write_reference(tmp_path / "ref.mcap", msgs, CompressionType.NONE, 256 * 1024, 300,
                           info)
    got, want = _content(new), _content(ref)
    assert got == want
    assert len(got[1]) == len(msgs) and got[2][2] > 3  # every message, several chunks
    with open(new, "rb") as f:
        indexes = make_reader(f).get_summary().chunk_indexes
    assert {i.compression for i in indexes} == {compression}
    assert sum(i.compressed_size for i in indexes) < 0.6 * sum(i.uncompressed_size
                                                               for i in indexes)


def test_bulk_writing_equals_writing_one_message_at_a_time(tmp_path):
    """``write_sorted`` (the recorder's path) and ``write`` give the same file."""
    recs = [(t, ch, encode("vec3", t, (k * 0.5, -1.0, 2.0), "dq"))
            for k in range(3000) for t, ch in ((k * 62_500, 1), (k * 62_500, 2),
                                               ((k + 1) * 62_500, 3))]
    recs.sort(key=lambda r: (r[0], r[1]))
    files = []
    for name in ("one", "bulk"):
        with BagWriter(tmp_path / name / "bag", compression="zstd") as w:
            for topic in ("/a", "/b", "/c"):
                w.add_topic(topic, TYPES["/v"], QOS["/v"])
            for start in range(0, len(recs), 700):
                part = recs[start:start + 700]
                if name == "one":
                    for t, ch, data in part:
                        w.write(("/a", "/b", "/c")[ch - 1], data, t, t, canonical=True)
                else:
                    w.write_sorted([(0, t, ch, data, None) for t, ch, data in part])
                w.end_chunk()
        files.append((tmp_path / name / "bag" / "bag_0.mcap").read_bytes())
    assert files[0] == files[1]


# Every fixed layout of the bench's records (cdr.fixed_layout): vec3 with each frame and the
# rotor's JointState; the message records are 75, 75, 75, 83 and 115 bytes long.
LAYOUTS = {"/e": ("vec3", ""), "/dq": ("vec3", "dq"), "/abc": ("vec3", "abc"),
           "/ab": ("vec3", "alpha_beta"), "/rotor": ("joint", "")}


def _columns_bag(path: Path, compression: str, columns: bool, seed: int = 5):
    """A bag of random messages of every layout, each chunk written in three pieces (the first
    two with ``write_columns`` if ``columns``, else with ``write_sorted``; the last always with
    ``write_sorted``, so both paths meet in one chunk); some stamps repeat."""
    rng = np.random.default_rng(seed)
    n = 4000
    channel = rng.integers(1, len(LAYOUTS) + 1, n)
    t = np.sort(rng.integers(0, 3 * 10**9, n))
    t[100:140] = t[100]
    values = rng.normal(size=(n, 3))
    values[7] = (np.nan, -0.0, np.inf)
    kinds = list(LAYOUTS.values())
    with BagWriter(path, compression=compression) as w:
        for topic, (kind, frame) in LAYOUTS.items():
            w.set_layout(w.add_topic(topic, TYPE_NAMES[kind], QOS["/v"]),
                         *fixed_layout(kind, frame))
        for a in range(0, n, 1000):
            for lo, hi, bulk in ((a, a + 300, columns), (a + 300, a + 600, columns),
                                 (a + 600, a + 1000, False)):
                if bulk:
                    w.write_columns(channel[lo:hi], t[lo:hi], values[lo:hi])
                else:
                    w.write_sorted([(0, int(t[i]), int(channel[i]),
                                     encode(kinds[channel[i] - 1][0], int(t[i]), values[i],
                                            kinds[channel[i] - 1][1]), None)
                                    for i in range(lo, hi)])
            w.end_chunk()
    return (path / f"{path.name}_0.mcap").read_bytes()


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_writing_columns_equals_writing_the_encoded_messages(tmp_path, compression):
    """``write_columns`` (the in-process path: records laid out in bulk from their fixed
    layouts) gives the bytes of ``write_sorted`` of the ``cdr.encode`` bytes, sequence numbers,
    message indexes and chunk index included."""
    got = _columns_bag(tmp_path / "columns" / "bag", compression, True)
    want = _columns_bag(tmp_path / "sorted" / "bag", compression, False)
    assert got == want
    with open(tmp_path / "columns" / "bag" / "bag_0.mcap", "rb") as f:
        reader = make_reader(f)
        assert len(reader.get_summary().chunk_indexes) == 4
        assert [m.sequence for _, c, m in reader.iter_messages() if c.topic == "/ab"][:3] == \
            [1, 2, 3]


def test_write_columns_refuses_a_channel_without_layout_and_bad_stamps(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        a = w.add_topic("/a", TYPES["/v"], QOS["/v"])
        b = w.add_topic("/b", TYPES["/v"], QOS["/v"])
        w.set_layout(a, *fixed_layout("vec3", "dq"))
        values = np.zeros((2, 3))
        with pytest.raises(ValueError, match="without a layout"):
            w.write_columns(np.array([a, b]), np.array([0, 1]), values)
        with pytest.raises(ValueError, match="stamp outside"):
            w.write_columns(np.array([a, a]), np.array([-1, 1]), values)
        with pytest.raises(ValueError, match="no channel"):
            w.set_layout(7, *fixed_layout("vec3", "dq"))
    with pytest.raises(ValueError, match="no fixed layout"):
        fixed_layout("scalar")


def test_a_recording_takes_messages_or_records_not_both(tmp_path):
    sc = _demo()
    topics = [t for t in topic_table(sc) if not t.relay_of]
    rec = open_recording(tmp_path / "bag", topics, 0, period_ns(sc))
    rec.add("i_s_dq", encode("vec3", 0, (1.0, 2.0, 0.0), "dq"), 0)
    rec.add_records([("i_s_dq", 62_500, (1.0, 2.0, 0.0))])
    with pytest.raises(ValueError, match="not both"):
        rec.advance(10**9)


def _demo(*sets):
    return scenario.load(SCENARIOS / "demo.yaml", ["duration=0.06", *sets])


@pytest.mark.parametrize("name, sets", [("demo", ("sensor.noise_std=0.02",)),
                                        ("speed_step_pi", ())])
def test_in_process_bag_equals_the_recording_of_its_records_one_by_one(tmp_path, name, sets):
    """``add_records`` (encoded in bulk, written once per chunk) gives the bag of ``add`` and
    ``advance`` per period, the path of the recorder node with the stepper's records; with the
    speed PI the periods of a chunk differ in their topics."""
    sc = scenario.load(SCENARIOS / f"{name}.yaml", ["duration=0.06", *sets])
    run_in_process(sc, tmp_path / "ip" / "bag")
    topics = [t for t in topic_table(sc) if not t.relay_of]
    kinds = {t.name: t for t in topics}
    rec = open_recording(tmp_path / "one" / "bag", topics, 0, period_ns(sc))

    def sink(recs):
        for topic, t_ns, values in recs:
            t = kinds[topic]
            rec.add(topic, encode(t.kind, t_ns, values, t.frame), t_ns)
        rec.advance(min(t for _, t, _ in recs))

    stepper.run(sc, sink=sink)
    rec.close()
    a, b = ((tmp_path / d / "bag" / "bag_0.mcap").read_bytes() for d in ("ip", "one"))
    assert a == b
    with open(tmp_path / "ip" / "bag" / "bag_0.mcap", "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) >= 15  # 960 periods, 50 a chunk


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_every_chunk_compression_is_read_by_rosbags_and_mcap(tmp_path, monkeypatch,
                                                             compression):
    """The stepper's records, as rosbags and mcap + mcap-ros2 decode them from the bag."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    monkeypatch.setenv(COMPRESSION_ENV, compression)
    sc = _demo()
    records = []
    bag = tmp_path / "bag"
    run_in_process(sc, bag)
    stepper.run(sc, sink=records.extend)
    records.sort(key=lambda r: r[1])
    want = {}
    for topic, t_ns, values in records:
        want.setdefault(f"/{topic}", []).append((t_ns, tuple(values)))
    store = get_typestore(Stores.ROS2_KILTED)
    got = {}
    with Reader(bag) as reader:
        for conn, log, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            got.setdefault(conn.topic, []).append((log, _values(msg)))
    assert got == want
    decoded = {}
    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((message.log_time, _values(msg)))
        assert {i.compression for i in reader.get_summary().chunk_indexes} == {
            "" if compression == "none" else compression}
    assert decoded == want


def _values(msg) -> tuple:
    if hasattr(msg, "vector"):
        return (msg.vector.x, msg.vector.y, msg.vector.z)
    return (msg.position[0], msg.velocity[0], msg.effort[0])


def test_a_bad_bag_compression_is_refused_before_anything_starts(tmp_path):
    out = tmp_path / "run"
    proc = run_cli("run", "demo", "--out", out, "--in-process", check=False,
                   env={**os.environ, COMPRESSION_ENV: "gzip"})
    assert proc.returncode == 2 and COMPRESSION_ENV in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()


# -- summary.json from the stream ---------------------------------------------------------------

METRICS = ("periods", "simulated_time_s", "step", "voltage", "ripple", "oscillation", "ping",
           "estimate", "energy", "spectrum", "field_weakening", "cruise", "analysis")
# one scenario for each summary and each metrics.signal (duration: override or the scenario's)
CASES = {"demo": (), "fig4_4_conv_2000rpm_harmonics": (), "fig4_12b_mixed_ping": (),
         "fig4_1a_conv_R_nominal": (), "fig4_3b_conv_L_1_7_fast_est": (),
         "fig6_5b_im_steady_state_torque_step_1_0Nm": ("duration=0.1",),
         "fig6_9a_flywheel_dynamic": ("duration=0.32", "metrics.window=0.01",
                                      "references.positioning={revolutions: 5, time: 0.3, "
                                      "t0: 0.01, d: 0.3}"),
         "figE_2_fcs_runup_24A_q0_5": (), "paper_fig8b_daqp_2400rpm": (),
         "speed_step_pi": (),
         "fig4_18a_im_conv_flux_step_0_45Vs": ("duration=0.1", "metrics.window=0.04"),
         "demo overcurrent": ("duration=0.004", "references.torque=[[0,0],[0.001,5.0]]",
                              "protection.i_trip=3.0")}


def _metrics(summary: dict) -> str:
    return json.dumps({k: summary[k] for k in METRICS if k in summary}, sort_keys=True)


@pytest.mark.parametrize("case", CASES)
def test_summary_from_the_stream_equals_the_summary_of_the_bag_read_back(tmp_path, case):
    sc = scenario.load(SCENARIOS / f"{case.split()[0]}.yaml", list(CASES[case]))
    bag = tmp_path / "bag"
    bench = run_in_process(sc, bag)
    stream = load_stream_summary(tmp_path / STREAM_FILE)
    assert set(stream) <= set(summary_columns(sc))
    args = (sc, "in-process", 1.0, 1.0, {}, {}, 0, bag)
    ours = build_summary(sc, stream, *args[1:])
    back = build_summary(sc, read_signals(bag), *args[1:])  # the whole bag, read back
    assert _metrics(ours) == _metrics(back)
    assert ours["periods"] == sum(1 for _ in read_raw(bag, ["/i_s_abc"])) > 0
    for key in METRICS[4:]:  # every summary the scenario asks for had its columns
        if getattr(sc.metrics, key):
            assert "error" not in ours[key], (key, ours[key])
    if "overcurrent" in case:
        assert bench.plant.fault is not None
        s = make_summary(sc, bag, "in-process", 1.0, 1.0, {}, {}, 1)
        assert s["fault"]["kind"] == "overcurrent" and s["fault"]["value"] > 3.0
        assert s == make_summary(sc, bag, "in-process", 1.0, 1.0, {}, {}, 1,
                                 signals=read_signals(bag))


def test_stream_summary_keeps_only_what_the_summaries_read():
    """The demo's summary (i_q step, voltage) needs the stamps of 4 per-period topics and 4 value
    columns of them: 64 bytes per period (a 5 s run: 5 MB), not the bag's 12 topics."""
    sc = _demo()
    s = StreamSummary(sc)
    assert s.columns == {"i_s_abc": (), "fault": ("x", "y", "z"), "u_s_ab_applied": ("x", "y"),
                         "i_s_dq": ("y",), "i_s_dq_ref": ("y",)}
    recs = []
    stepper.run(sc, sink=recs.extend)
    for topic, t, values in recs:
        if topic in s.columns:
            s.add(topic, t, values)
    full = stepper.SignalCollector(sc)
    full(recs)
    sig, want = s.signals(), full.signals()
    for topic, cols in sig.items():
        for field, a in cols.items():
            np.testing.assert_array_equal(a, want[topic][field])


def test_graph_summary_json_comes_from_the_recorder_and_equals_the_bag_read_back(tmp_path):
    """The recorder node decodes what it writes into the columns; summary.json equals the
    read-back summary and the in-process run's."""
    sets = ["--set", "duration=0.01", "--set", "references.torque=[[0,0],[0.002,5.0]]"]
    outs = {}
    for name, extra in (("sp", ["--single-process"]), ("ip", ["--in-process"])):
        outs[name] = tmp_path / name
        run_cli("run", "demo", "--out", outs[name], *sets, *extra)
        assert (outs[name] / STREAM_FILE).is_file()
    sc = scenario.load(outs["sp"] / "scenario.yaml", [])
    got = json.loads((outs["sp"] / "summary.json").read_text())
    back = build_summary(sc, read_signals(outs["sp"] / "bag"), "x", 1.0, 1.0, {}, {}, 0, None)
    assert _metrics(got) == _metrics(back)
    assert _metrics(got) == _metrics(json.loads((outs["ip"] / "summary.json").read_text()))
    assert got["periods"] == 160 and "error" not in got["step"]


def test_without_the_stream_file_the_summary_reads_its_columns_from_the_bag(tmp_path):
    sc = _demo("references.torque=[[0,0],[0.01,5.0]]")
    run_in_process(sc, tmp_path / "bag")
    with_stream = make_summary(sc, tmp_path / "bag", "in-process", 1.0, 1.0, {}, {}, 0)
    (tmp_path / STREAM_FILE).unlink()
    assert make_summary(sc, tmp_path / "bag", "in-process", 1.0, 1.0, {}, {}, 0) == with_stream
    assert with_stream["step"]["rise_time"] > 0
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["compression_format"] == ""
