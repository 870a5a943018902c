"""The bag reader object (``drive_ros.bag.BagReader``): messages decoded by the project's own
CDR decoder equal rclpy's, field by field, on every topic of real bench bags; ``load_bag`` and
``plot`` work where rclpy cannot be imported; a topic subset reads only the chunks that hold it;
what it reads agrees with the independent ``mcap`` reader; the decoder's bounds; and two small
fixes (recover's word for a channel without metadata, the writer's temporary file)."""
from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64, String

from drive_ros.bag import BagError, BagReader, BagWriter, qos_profile_yaml, read_signals
from drive_ros.bag import scan as scan_mod
from drive_ros.bag.reader import message_class
from drive_ros.bag.ros2msg import decoder
from drive_ros.bag.schemas import msg_definition

from conftest import REPO, run_cli
from test_bag import plain

RUNS = {  # one bag per machine type, and the demo
    "demo": ("demo", "0.003"),
    "im": ("fig4_16a_im_conv_torque_step_0rpm", "0.003"),
    "synrm": ("fig4_15a_synrm_iq_step_0rpm_id0", "0.003"),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("reader")
    for key, (scenario, duration) in RUNS.items():
        run_cli("run", scenario, "--out", root / key, "--in-process", "--set",
                f"duration={duration}")
    return root


@pytest.mark.parametrize("key", sorted(RUNS))
def test_decoded_messages_equal_rclpy_on_every_topic(runs, key):
    bag = runs / key / "bag"
    seen = set()
    with BagReader(bag) as reader:
        assert reader.topics and reader.message_count
        for message, ours in reader.decoded_messages():
            cls = message_class(message.type)
            assert plain(ours) == plain(deserialize_message(message.data, cls)), message
            assert type(ours).__msgtype__ == message.type
            seen.add(message.topic)
        assert seen == {t for t, info in reader.topics.items() if info.message_count}


def test_standard_types_decode_as_rclpy_in_either_byte_order():
    """Clock, String, DiagnosticArray (and so Header, Time, KeyValue) from their definitions;
    big-endian CDR too."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock

    msgs = [Clock(), String(data="drive ✓"), DiagnosticArray(status=[DiagnosticStatus(
        level=b"\x02", name="limits", values=[KeyValue(key="u_max", value="325.0")] * 3)])]
    for msg in msgs:
        name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
        decode = decoder(name, msg_definition(name))
        assert plain(decode(serialize_message(msg))) == plain(msg)
    big = b"\x00\x00\x00\x00" + (7).to_bytes(4, "big") + b"drive!\x00"
    assert decoder("std_msgs/msg/String", msg_definition("std_msgs/msg/String"))(big).data == \
        "drive!"


def test_malformed_messages_and_schemas_are_refused():
    decode = decoder("std_msgs/msg/String", msg_definition("std_msgs/msg/String"))
    head = b"\x00\x01\x00\x00"  # little-endian CDR
    for data in [b"", head + b"\xff\xff\xff\xff", head + b"\x03\x00\x00\x00ab",
                 head + b"\x03\x00\x00\x00abc", head + b"\x02\x00\x00\x00\xff\x00",
                 b"\x01\x01\x00\x00\x01\x00\x00\x00\x00"]:
        with pytest.raises(ValueError):
            decode(data)
    seq = decoder("pkg/msg/Many", "float64[] values\n")
    with pytest.raises(ValueError, match="runs past the end"):
        seq(b"\x00\x01\x00\x00\xff\xff\xff\x7f")  # 2**31 values announced, none there
    empty = decoder("pkg/msg/Big", "pkg/Holder[1000000000] h\n" + "=" * 80 +
                    "\nMSG: pkg/Holder\nuint8[0] x\n")  # elements of no bytes: not 10**9 loops
    with pytest.raises(ValueError, match="runs past the end"):
        empty(head + bytes(10))
    for name, text in [("pkg/msg/Loop", "pkg/Loop next\n" + "=" * 80 + "\nMSG: pkg/Loop\n"
                        "pkg/Loop next\n"), ("pkg/msg/Gone", "pkg/Missing m\n"),
                       ("pkg/msg/Wide", "wstring w\n"), ("not a type", "int8 x\n"),
                       ("pkg/msg/Long", "int8 x\n" * 40000)]:
        with pytest.raises(ValueError):
            decoder(name, text)


def test_load_bag_and_plot_work_where_rclpy_cannot_be_imported(runs, tmp_path):
    """No rclpy and no ROS message package: the signals equal those read here (with them)."""
    blocked = ["rclpy", "rosidl_runtime_py", "builtin_interfaces", "diagnostic_msgs",
               "geometry_msgs", "rosgraph_msgs", "sensor_msgs", "std_msgs"]
    png = tmp_path / "demo.png"
    script = (f"import sys\nfor name in {blocked!r}:\n    sys.modules[name] = None\n"
              "import drive_ros\n"
              "res = drive_ros.load_bag(sys.argv[1])\n"
              "res.plot(sys.argv[2])\n"
              "import pickle\nsys.stdout.buffer.write(pickle.dumps(res.signals))\n"
              "assert not [m for m in sys.modules if m.split('.')[0] in "
              f"{blocked!r} and sys.modules[m] is not None]\n")
    proc = subprocess.run([sys.executable, "-c", script, str(runs / "demo"), str(png)],
                          capture_output=True, cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stderr.decode()[-3000:]
    import pickle

    import numpy as np

    got, want = pickle.loads(proc.stdout), read_signals(runs / "demo" / "bag")
    assert list(got) == list(want)
    for topic, fields in want.items():
        assert list(got[topic]) == list(fields)
        for name, values in fields.items():
            np.testing.assert_array_equal(got[topic][name], values)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def striped(tmp_path):
    """40 chunks, each of one of four topics in turn (10 messages a chunk), zstd."""
    bag = tmp_path / "striped"
    with BagWriter(bag, compression="zstd") as w:
        for topic in ("/a", "/b", "/c", "/d"):
            w.add_topic(topic, "std_msgs/msg/Float64", qos_profile_yaml())
        for k in range(40):
            for j in range(10):
                t = 1000 * k + j
                w.write(f"/{'abcd'[k % 4]}", serialize_message(Float64(data=t / 7)), t, t)
            w.end_chunk()
    return bag


def test_two_topics_of_a_many_chunk_bag_read_only_their_chunks(striped, monkeypatch):
    decompressed = []
    original = scan_mod.McapScan._decompress

    def counting(records, compression, size):
        decompressed.append(size)
        return original(records, compression, size)

    monkeypatch.setattr(scan_mod.McapScan, "_decompress", staticmethod(counting))
    with BagReader(striped) as reader:
        got = [(m.topic, m.log_ns, bytes(m.data)) for m in reader.messages(["/a", "/c"])]
        assert reader.chunks_read == 20
    assert len(decompressed) == 20  # the other 20 chunks were not even decompressed
    assert [t for t, *_ in got] == [f"/{'abcd'[k % 4]}" for k in range(40) if k % 2 == 0
                                    for _ in range(10)]
    with open(striped / "striped_0.mcap", "rb") as f:  # the independent reader agrees
        want = [(c.topic, m.log_time, m.data) for _, c, m in
                make_reader(f).iter_messages(topics=["/a", "/c"], log_time_order=False)]
    assert got == want
    sig = read_signals(striped, topics=["b"])
    assert list(sig) == ["b"] and len(sig["b"]["t"]) == 100


def test_metadata_yaml_is_checked_against_the_summary(striped):
    meta = striped / "metadata.yaml"
    meta.write_text(meta.read_text().replace("message_count: 100", "message_count: 99", 1))
    with pytest.raises(BagError, match="is damaged: metadata.yaml: says topic .* has 99 "
                                       "messages of std_msgs/msg/Float64, the files hold 100"):
        list(BagReader(striped).messages(["/a"]))


def test_recover_names_a_channel_without_metadata(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    with open(bag / "bag_0.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        schema = w.register_schema("std_msgs/msg/Float64", "ros2msg",
                                   msg_definition("std_msgs/msg/Float64").encode())
        channel = w.register_channel("/bare", "cdr", schema, {})
        for k in range(3):
            w.add_message(channel, 10 + k, serialize_message(Float64(data=k / 2)), 10 + k, k + 1)
        w.finish()
    proc = run_cli("recover", bag, "--out", tmp_path / "copy")
    assert "has no offered_qos_profiles metadata; recorded with the default" in proc.stderr
    assert "not a YAML list" not in proc.stderr
    assert list(read_signals(tmp_path / "copy")["bare"]["data"]) == [0.0, 0.5, 1.0]


def test_a_failing_metadata_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    """The disk fills while metadata.yaml is written: no metadata.yaml.tmp is left; the .mcap
    (finished before) reads as a bag without metadata.yaml."""
    real = Path.write_text

    def full(self, data, *args, **kwargs):
        if self.name != "metadata.yaml.tmp":
            return real(self, data, *args, **kwargs)
        real(self, data[:len(data) // 2], *args, **kwargs)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))

    w = BagWriter(tmp_path / "bag")
    w.add_topic("/x", "std_msgs/msg/Float64", qos_profile_yaml())
    w.write("/x", serialize_message(Float64(data=1.0)), 5, 5)
    monkeypatch.setattr(Path, "write_text", full)
    with pytest.raises(OSError, match="No space left"):
        w.close()
    monkeypatch.undo()
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["bag_0.mcap"]
    with BagReader(tmp_path / "bag") as reader:
        assert reader.message_count == 1 and "no metadata.yaml" in reader.warning()
