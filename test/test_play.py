"""drive-ros play republishes a bag like `ros2 bag play`: subscribers that exist before it starts
get every message, byte for byte, in recorded order (a real `ros2 topic echo` too); /clock,
--start-offset, --loop, --wait-for-subscribers as `ros2 bag play` has them; SIGINT and SIGTERM
stop it at any moment, a loop included."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from drive_ros.bag.cdr import decode
from drive_ros.bag.reader import read_raw
from drive_ros.launcher import DomainLease

from conftest import CLI, REPO, run_cli

# Subscribes (reliable, deep) to the given topics and /clock before the player exists, says
# "ready", and writes what arrived once it has `n` messages and `n_clocks` clocks (or on
# SIGINT/SIGTERM).
SUBSCRIBER = textwrap.dedent("""
    import json, signal, sys, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from rclpy.signals import SignalHandlerOptions
    from drive_ros.bag.reader import message_class
    from rosgraph_msgs.msg import Clock
    topics, n_wanted, out = json.loads(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    n_clocks = int(sys.argv[4])
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    node = rclpy.create_node("checker")
    qos = QoSProfile(depth=100000, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    got, clocks = {}, []
    for topic, type_name in topics.items():
        node.create_subscription(message_class(type_name), topic,
                                 lambda d, t=topic: got.setdefault(t, []).append(d.hex()), qos,
                                 raw=True)
    node.create_subscription(Clock, "/clock",
                             lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), qos)
    print("ready", flush=True)
    while (sum(map(len, got.values())) < n_wanted or len(clocks) < n_clocks) and not stop:
        rclpy.spin_once(node, timeout_sec=0.05)
    json.dump({"got": got, "clocks": clocks}, open(out, "w"))
""")


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    """The bag of a 2 ms run (32 periods, 12 topics)."""
    rec = tmp_path_factory.mktemp("play") / "rec"
    run_cli("run", "fig2_8a_pi_nominal", "--out", rec, "--in-process", "--set", "duration=0.002")
    return rec / "bag"


@pytest.fixture
def domain():
    lease = DomainLease()
    yield dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    lease.release()


def _types(bag) -> dict:
    return {topic: type_name for topic, type_name, *_ in read_raw(bag)}


def _subscriber(topics: dict, n: int, out, env, n_clocks: int = 0) -> subprocess.Popen:
    """A subscriber process that exists (its subscriptions made) when this returns."""
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, json.dumps(topics), str(n),
                            str(out), str(n_clocks)], env=env, stdout=subprocess.PIPE, text=True)
    assert sub.stdout.readline().strip() == "ready"
    return sub


def _result(sub: subprocess.Popen, out, log: str = "") -> dict:
    """What the subscriber got, once it has all it waits for (else: what it had, as an error)."""
    try:
        sub.wait(timeout=180)
    except subprocess.TimeoutExpired:
        sub.terminate()
        sub.wait(timeout=60)
        got = json.loads(out.read_text())
        pytest.fail(f"the subscriber still waits: it got {len(got['clocks'])} clocks and "
                    f"{ {t: len(v) for t, v in got['got'].items()} }\n{log}")
    return json.loads(out.read_text())


def _play(bag, *args, env) -> subprocess.Popen:
    return subprocess.Popen([*CLI, "play", str(bag), *map(str, args)], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


class _Lines:
    """Collects a process's output lines as they come."""

    def __init__(self, proc: subprocess.Popen):
        self.proc, self.lines = proc, []
        threading.Thread(target=lambda: self.lines.extend(proc.stdout), daemon=True).start()

    def wait_for(self, text: str, timeout: float = 180) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in list(self.lines)):
            assert self.proc.poll() is None, "".join(self.lines)[-3000:]
            assert time.monotonic() < deadline, f"{text!r} not seen:\n{''.join(self.lines)}"
            time.sleep(0.02)


def test_a_subscriber_started_before_play_gets_every_message_in_order(short_bag, domain,
                                                                      tmp_path):
    """Every message byte for byte, /clock (--clock-topics-all) before each new stamp. The
    player waits for the subscriber's twelve subscriptions (a handshake), and then for
    discovery to settle, which also matches the subscriber's /clock subscription."""
    recorded = list(read_raw(short_bag))
    stamps = sorted({log for _, _, log, _, _, _ in recorded})
    types = _types(short_bag)
    sub = _subscriber(types, len(recorded), tmp_path / "got.json", domain, len(stamps))
    played = run_cli("play", short_bag, "--rate", "0", "--clock-topics-all",
                     "--wait-for-subscribers", len(types), env=domain, timeout=180)
    assert "discovery settled" in played.stderr
    result = _result(sub, tmp_path / "got.json", played.stderr)
    expected = {}
    for topic, _, _, _, _, data in recorded:
        expected.setdefault(topic, []).append(data.hex())
    assert result["got"] == expected
    assert result["clocks"] == stamps


PROBE = textwrap.dedent("""
    import sys, time, rclpy
    rclpy.init()
    node = rclpy.create_node("probe")
    while node.count_subscribers(sys.argv[1]) < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
""")


def test_ros2_topic_echo_started_before_play_gets_every_message_in_order(
        ros2_shell, short_bag, domain, tmp_path):
    """A real `ros2 topic echo` (reliable, keep-all: what a subscriber needs, README), started
    and discovered before `drive-ros play` starts, prints every message of its topic in order.
    The player waits for its subscription (--wait-for-subscribers 1): a handshake, where the
    default settling is a judgment of time that a loaded machine can outlast (README)."""
    lease = int(domain["ROS_DOMAIN_ID"])
    echo = ros2_shell.popen("ros2 topic echo --csv --qos-reliability reliable --qos-history "
                            "keep_all /i_s_dq geometry_msgs/msg/Vector3Stamped", lease, tmp_path)
    lines = _Lines(echo)
    try:
        subprocess.run([sys.executable, "-c", PROBE, "/i_s_dq"], env=ros2_shell.env(lease),
                       check=True, timeout=180)  # the echo's subscription exists
        played = run_cli("play", short_bag, "--topics", "/i_s_dq", "--wait-for-subscribers",
                         "1", env=ros2_shell.env(lease), timeout=180)
        want = [decode("vec3", data) for t, *_, data in read_raw(short_bag) if t == "/i_s_dq"]
        deadline = time.monotonic() + 60
        while len([x for x in lines.lines if x.count(",") == 5]) < len(want):
            assert time.monotonic() < deadline, "".join(lines.lines)[-3000:] + played.stderr
            time.sleep(0.05)
    finally:
        from ros2cli import stop
        stop(echo)
    rows = [line.strip().split(",") for line in lines.lines if line.count(",") == 5]
    got = [(int(s) * 10**9 + int(ns), (float(x), float(y), float(z)))
           for s, ns, _frame, x, y, z in rows]
    assert got == want and len(want) == 32


def test_wait_for_subscribers_counts_any_played_topic(short_bag, domain, tmp_path):
    """One subscriber of one of the twelve topics is the one subscriber wanted."""
    n = sum(1 for t, *_ in read_raw(short_bag) if t == "/rotor_ref")
    sub = _subscriber({"/rotor_ref": "sensor_msgs/msg/JointState"}, n, tmp_path / "got.json",
                      domain)
    run_cli("play", short_bag, "--wait-for-subscribers", "1", "--rate", "0", env=domain,
            timeout=180)
    got = _result(sub, tmp_path / "got.json")["got"]
    assert len(got["/rotor_ref"]) == n


def test_missing_subscribers_end_with_an_error_naming_the_topics(short_bag, domain):
    proc = subprocess.run([sys.executable, "-m", "drive_ros.nodes.player", "--ros-args", "-p",
                           f"bag_dir:={short_bag}", "-p", "wait_for_subscribers:=2", "-p",
                           "ready_timeout:=2.0", "-p", "topics:=[/i_s_dq, /rotor_ref]"],
                          env=domain, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "2 subscription(s) on the played topics (/i_s_dq, /rotor_ref) did not appear " \
           "within 2 s" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_start_offset_and_clock_at_the_loop_wrap(short_bag, domain, tmp_path):
    """--start-offset skips the first millisecond in every loop; with --clock-topics-all
    /clock follows the stamps and jumps back to the offset at each wrap."""
    records = [(log, data.hex()) for t, _, log, *_, data in read_raw(short_bag)
               if t == "/i_s_dq"]
    t0 = min(log for _, _, log, *_ in read_raw(short_bag)) + 1_000_000
    part = [r for r in records if r[0] >= t0]
    assert 0 < len(part) < len(records)
    sub = _subscriber({"/i_s_dq": "geometry_msgs/msg/Vector3Stamped"}, 3 * len(part),
                      tmp_path / "got.json", domain)
    play = _play(short_bag, "--topics", "/i_s_dq", "--loop", "--start-offset", "0.001",
                 "--clock-topics-all", "--rate", "0.5", env=domain)
    try:
        got = _result(sub, tmp_path / "got.json")
    finally:
        os.kill(play.pid, signal.SIGINT)
        code = play.wait(timeout=60)
    assert code == 128 + signal.SIGINT
    assert got["got"]["/i_s_dq"][:3 * len(part)] == [d for _, d in part] * 3
    clocks = got["clocks"]
    wraps = [k for k in range(1, len(clocks)) if clocks[k] < clocks[k - 1]]
    assert len(wraps) >= 2 and all(clocks[k] == t0 for k in wraps)
    assert clocks[:wraps[0]] == [log for log, _ in part]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("phase", ["waiting for subscribers", "delay", "loop"])
def test_a_signal_stops_play_at_any_time(short_bag, domain, sig, phase):
    """Ctrl-C or SIGTERM while the player waits for subscribers, sleeps its --delay or plays a
    loop: it ends with 128 + signal (it used to take only SIGKILL). The time it takes is
    printed (README: within 1 s), not asserted."""
    args = {"waiting for subscribers": ["--wait-for-subscribers", "5"],
            "delay": ["--delay", "600"],
            "loop": ["--loop", "--rate", "0"]}[phase]
    play = _play(short_bag, *args, env=domain)
    lines = _Lines(play)
    lines.wait_for("discovery settled" if phase != "waiting for subscribers" else "waiting for")
    time.sleep(0.5)
    t = time.monotonic()
    play.send_signal(sig)
    code = play.wait(timeout=60)
    print(f"{signal.Signals(sig).name} during {phase}: ended after "
          f"{time.monotonic() - t:.3f} s")
    assert code == 128 + sig, "".join(lines.lines)[-3000:]


def test_clock_at_a_rate_stands_at_the_start_during_the_delay(short_bag, domain, tmp_path):
    """--clock 50 publishes the playback time at 50 Hz from the first loop on; during --delay
    it is the start of the bag (as after a loop's wrap)."""
    start = min(log for _, _, log, *_ in read_raw(short_bag))
    sub = _subscriber({"/i_s_dq": "geometry_msgs/msg/Vector3Stamped"}, 0, tmp_path / "got.json",
                      domain, n_clocks=10)
    played = run_cli("play", short_bag, "--topics", "/i_s_dq", "--clock", "50", "--delay", "5",
                     "--wait-for-subscribers", "1", env=domain, timeout=180)
    clocks = _result(sub, tmp_path / "got.json", played.stderr)["clocks"]
    assert clocks[:10] == [start] * 10


def test_remap_plays_a_namespaced_bag_into_another_namespace(domain, tmp_path):
    """`--remap FROM:=TO` (repeatable, /clock too): a /t1 bag feeds /d5; what is not remapped
    keeps its name, and nothing is published under a remapped topic's old name."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    from drive_ros.bag.schemas import qos_profile_yaml
    from drive_ros.bag.writer import BagWriter

    bag, T = tmp_path / "bag", 62_500
    with BagWriter(bag) as w:
        for name in ("/t1/torque_ref", "/t1/speed_ref"):
            w.add_topic(name, "std_msgs/msg/Float64", qos_profile_yaml())
        for k in range(5):
            w.write("/t1/torque_ref", serialize_message(Float64(data=k + 0.5)), k * T, k * T)
            w.write("/t1/speed_ref", serialize_message(Float64(data=-k)), k * T, k * T)
    recorded = list(read_raw(bag))
    topics = {"/d5/torque_ref": "std_msgs/msg/Float64", "/t1/speed_ref": "std_msgs/msg/Float64",
              "/t1/torque_ref": "std_msgs/msg/Float64", "/d5/clock": "rosgraph_msgs/msg/Clock"}
    sub = _subscriber(topics, len(recorded) + 5, tmp_path / "got.json", domain)
    played = run_cli("play", bag, "--rate", "0", "--clock-topics-all", "--wait-for-subscribers",
                     2, "--remap", "/t1/torque_ref:=/d5/torque_ref", "-m", "/clock:=/d5/clock",
                     env=domain, timeout=180)
    got = _result(sub, tmp_path / "got.json", played.stderr)["got"]
    expected = {}
    for m in recorded:
        expected.setdefault(m.topic.replace("/t1/torque", "/d5/torque"), []).append(m.data.hex())
    assert {t: got[t] for t in expected} == expected
    assert len(got["/d5/clock"]) == 5 and "/t1/torque_ref" not in got
    for rule, text in (("/t1/nothing:=/d5/x", "remap '/t1/nothing': not a played topic"),
                       ("/t1/torque_ref", "expected FROM:=TO")):
        proc = run_cli("play", bag, "--remap", rule, env=domain, check=False, timeout=180)
        assert proc.returncode == 2 and text in proc.stderr, proc.stderr
