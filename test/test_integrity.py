"""Run integrity and containment (README, "Run integrity"): nothing outside a run can drive, end
or corrupt it; a dead launcher takes its nodes with it; a killed recorder or a full disk loses
at most a moment of data. Each test attacks the way an adversary or an accident would."""
from __future__ import annotations

import fcntl
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from drive_ros.bag.reader import bag_info, read_raw, read_signals
from drive_ros.bag.recording import recording_bounds
from drive_ros.launcher import DomainLease, clean_shared_memory, lease_dir

from conftest import CLI, REPO, run_cli

T = 62_500  # ns, T_s of the demo


def _messages(bag) -> list:
    return [(t, log, bytes(data)) for t, _, log, _, _, data in read_raw(bag)]


INTRUDER = textwrap.dedent("""
    import json, sys, time, rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    T = 62_500
    rclpy.init()
    node = rclpy.create_node("intruder")
    data = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    control = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    cmd = node.create_publisher(Vector3Stamped, "u_s_ab_cmd", data)
    meas = node.create_publisher(Vector3Stamped, "i_s_abc_meas", data)
    end = node.create_publisher(DiagnosticArray, "run_end", control)
    clock = [-1]
    node.create_subscription(Clock, "/clock", lambda m: clock.append(
        m.clock.sec * 10**9 + m.clock.nanosec), QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    t0 = time.monotonic()
    while clock[-1] < 0 and time.monotonic() - t0 < 120:
        rclpy.spin_once(node, timeout_sec=0.01)
    # the run's readers of both topics (plant or controller, and the recorder) have matched
    # these writers, so every forged message reaches them (on a busy machine matching can
    # come later than the first /clock)
    while (cmd.get_subscription_count() < 2 or meas.get_subscription_count() < 2) and \
            time.monotonic() - t0 < 120:
        rclpy.spin_once(node, timeout_sec=0.01)

    def vec(t_ns, x):
        m = Vector3Stamped()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 10**9)
        m.vector.x = m.vector.y = m.vector.z = x
        return m

    def marker(role, kind, **values):
        s = DiagnosticStatus(name=role, values=[KeyValue(key="kind", value=kind)] + [
            KeyValue(key=k, value=str(v)) for k, v in values.items()])
        return DiagnosticArray(status=[s])

    sent = 0
    for i in range(200):
        rclpy.spin_once(node, timeout_sec=0.002)
        t = clock[-1]
        cmd.publish(vec(t + T, 300.0))          # the command the plant waits for, forged
        meas.publish(vec(t, 50.0))              # a measurement of the current period, forged
        sent += 2
        if i in (50, 100):
            end.publish(marker("plant", "end", t_end_ns=t, t_last_ns=t - T, periods=t // T))
            end.publish(marker("controller", "stop", reason="forged"))
            sent += 2
    print(json.dumps({"sent": sent}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")


def test_forged_commands_measurements_and_end_markers_change_nothing(tmp_path):
    """A process in the run's domain publishes voltage commands stamped as the plant expects,
    measurements of the current period, a forged end marker of the plant and a stop request in
    the controller's name. All are dropped and counted; the run goes to its end and its bag is
    byte-identical to the in-process bag of the same scenario."""
    args = ["--set", "duration=0.3", "--set", "references.torque=[[0,0],[0.01,5.0]]"]
    lease = DomainLease()
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        intruder = subprocess.Popen([sys.executable, "-c", INTRUDER], env=env,
                                    stdout=subprocess.PIPE, text=True)
        proc = run_cli("run", "demo", "--out", tmp_path / "mp", *args, "--domain-id",
                       lease.domain, env=env, check=False, timeout=600)
        report = json.loads(intruder.communicate(timeout=120)[0])
    finally:
        lease.release()
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert report["sent"] > 0
    run_cli("run", "demo", "--out", tmp_path / "ip", *args, "--in-process")
    assert _messages(tmp_path / "mp" / "bag") == _messages(tmp_path / "ip" / "bag")
    summary = json.loads((tmp_path / "mp" / "summary.json").read_text())
    foreign = summary["foreign_messages"]
    assert foreign.get("u_s_ab_cmd", 0) > 0 and foreign.get("i_s_abc_meas", 0) > 0, foreign
    assert foreign.get("run_end", 0) > 0 and summary["ended_by"] == "duration"
    assert "foreign message on u_s_ab_cmd from participant" in proc.stderr


CLAIMANT = textwrap.dedent("""
    import sys, time, rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    rclpy.init()
    node = rclpy.create_node("claimant")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(DiagnosticArray, "graph_ready", qos)
    pub.publish(DiagnosticArray(status=[DiagnosticStatus(
        name="controller", values=[KeyValue(key="phase", value="ready")])]))
    print("claimed", flush=True)
    sys.stdin.read()  # stay (transient local) until the test ends
""")


def test_a_second_participant_claiming_a_role_never_takes_part(tmp_path):
    """A process that claims the controller's role in the handshake: either the run sees two
    claims before it arms and ends with a handshake fault naming the role (exit 1), or it arms
    first and the late claim is dropped as foreign — it is never the controller."""
    lease = DomainLease()
    out = tmp_path / "mp"
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        claimant = subprocess.Popen([sys.executable, "-c", CLAIMANT], env=env,
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert claimant.stdout.readline().strip() == "claimed"
        run = subprocess.Popen([*CLI, "run", "demo", "--out", str(out), "--until-stopped",
                                "--domain-id", str(lease.domain)], cwd=REPO, env=env,
                               stderr=subprocess.PIPE, text=True)
        lines = []
        for line in run.stderr:  # until the claim is seen: a handshake fault, or foreign
            lines.append(line)
            if "foreign message on graph_ready" in line:
                run.send_signal(signal.SIGINT)
        lines += run.stderr.readlines()
        code = run.wait(timeout=120)
        claimant.communicate(input="", timeout=60)
    finally:
        lease.release()
    text = "".join(lines)
    summary = json.loads((out / "summary.json").read_text())
    if summary["fault"] is not None:  # (the SIGINT may have come meanwhile)
        assert code in (1, 130) and summary["fault"]["kind"] == "handshake", text[-3000:]
        assert "role 'controller' claimed by two participants" in summary["fault"]["message"]
    else:
        assert code == 130, text[-3000:]
        assert summary["foreign_messages"].get("graph_ready", 0) > 0
        assert summary["ended_by"].startswith("SIGINT")


PEER = textwrap.dedent("""
    import json, sys, time, rclpy
    rclpy.init()
    node = rclpy.create_node("outside_peer")
    seen, t0 = set(), time.monotonic()
    while time.monotonic() - t0 < float(sys.argv[1]) and "/i_s_abc" not in seen:
        rclpy.spin_once(node, timeout_sec=0.1)
        seen |= {name for name, _ in node.get_topic_names_and_types()}
    print(json.dumps(sorted(seen)), flush=True)
""")


@pytest.mark.parametrize("network", ["host", "any"])
def test_a_peer_in_another_network_namespace_sees_the_run_only_with_network_any(
        tmp_path, two_hosts, network):
    """The run in one network namespace, a peer in another that lists the run's host as its
    static peer. By default (network host) the peer discovers nothing of the run in 20 s;
    with --network any it discovers the run's topics."""
    lease = DomainLease()
    env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain))
    for var in ("FASTDDS_DEFAULT_PROFILES_FILE", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        env.pop(var, None)
    a, b = two_hosts["ns"]
    try:
        run = subprocess.Popen(["ip", "netns", "exec", a, *CLI, "run", "demo", "--out",
                                str(tmp_path / "run"), "--until-stopped", "--network", network],
                               env=env, cwd=REPO, stderr=subprocess.PIPE, text=True)
        for line in run.stderr:
            if "graph armed" in line:
                break
        threading.Thread(target=run.stderr.read, daemon=True).start()  # keep draining it
        peer_env = dict(env, ROS_STATIC_PEERS=two_hosts["addr"][0],
                        ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
        peer = subprocess.run(["ip", "netns", "exec", b, sys.executable, "-c", PEER, "20"],
                              env=peer_env, capture_output=True, text=True, timeout=120)
        run.send_signal(signal.SIGINT)
        run.communicate(timeout=120)
    finally:
        lease.release()
    seen = json.loads(peer.stdout)
    if network == "host":
        assert not [t for t in seen if t.startswith("/i_s") or t.startswith("/u_s")], seen
    else:
        assert "/i_s_abc" in seen, seen


def _node_pids(parent: int, marker: bytes = b"drive_ros.nodes") -> list[int]:
    """The processes whose parent is ``parent`` and whose command line holds ``marker`` (the
    bench nodes that drive-ros run starts; ``b"drive_ros"`` also finds those of ros2 launch)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                cmd = (d / "cmdline").read_bytes()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == parent and marker in cmd:
                pids.append(int(d.name))
    return pids


def _role_pid(cli: subprocess.Popen, role: str) -> int:
    """The pid of the node process of ``role`` that ``drive-ros run`` started."""
    return next(p for p in _node_pids(cli.pid)
                if f"drive_ros.nodes.{role}".encode() in (Path("/proc") / str(p) / "cmdline")
                .read_bytes())


def _alive(pid: int) -> bool:
    """Not gone: a zombie leader whose other threads still exit holds the process's descriptors
    (and so the lease) until the last of them is gone."""
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
        return state != "Z" or len(os.listdir(f"/proc/{pid}/task")) > 1
    except OSError:
        return False


def _flock_holders(path: Path) -> set[int]:
    """PIDs that /proc/locks names for flocks on ``path`` (the process that took the lock, even
    when it is gone and an inherited descriptor keeps the lock)."""
    inode = os.stat(path).st_ino
    return {int(f[4])
            for f in (line.split() for line in Path("/proc/locks").read_text().splitlines())
            if len(f) > 5 and f[1] == "FLOCK" and f[5].rsplit(":", 1)[-1] == str(inode)}


def test_killing_the_launcher_ends_its_nodes_and_keeps_the_domain_until_they_are_gone(tmp_path):
    out = tmp_path / "orphan"
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    cli = subprocess.Popen([*CLI, "run", "demo", "--out", str(out), "--until-stopped"],
                           cwd=REPO, env=env, stderr=subprocess.PIPE, text=True)
    domain = None
    for line in cli.stderr:
        m = re.search(r"ROS_DOMAIN_ID=(\d+)", line)
        domain = int(m.group(1)) if m else domain
        if "graph armed" in line:
            break
    nodes = _node_pids(cli.pid)
    assert len(nodes) == 4 and domain is not None
    lock = lease_dir() / f"{domain}.lock"
    cli.kill()
    cli.wait()
    t_kill = time.monotonic()
    fd = os.open(lock, os.O_RDWR)
    try:
        freed_while_alive = []
        while any(_alive(p) for p in nodes):
            assert time.monotonic() - t_kill < 60, "nodes still running 60 s after the kill"
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                freed_while_alive.append([p for p in nodes if _alive(p)])
                fcntl.flock(fd, fcntl.LOCK_UN)
            except BlockingIOError:
                pass
            time.sleep(0.02)
        assert not [p for p in freed_while_alive if p], freed_while_alive
        try:  # free once the last node is gone
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # or already taken by a run that started in the meantime
            assert cli.pid not in _flock_holders(lock), "the domain lease outlived its nodes"
    finally:
        os.close(fd)
    assert (out / "bag" / "metadata.yaml").exists()  # SIGHUP: the run ended, the bag closed


def test_stale_fast_dds_shared_memory_is_removed_and_live_one_kept(tmp_path):
    shm = tmp_path / "shm"
    shm.mkdir()
    for name in ("fastdds_dead", "fastdds_live", "fastdds_young"):
        (shm / name).write_bytes(b"segment")
        (shm / f"{name}_el").write_bytes(b"")
    old = time.time() - 60
    for name in ("fastdds_dead", "fastdds_live"):
        os.utime(shm / f"{name}_el", (old, old))
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import fcntl, os, sys
        fd = os.open({str(shm / 'fastdds_live_el')!r}, os.O_RDWR)
        fcntl.flock(fd, fcntl.LOCK_EX)  # as a live participant holds its lock
        print("held", flush=True)
        sys.stdin.read()
    """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    removed = clean_shared_memory(shm=shm)
    holder.communicate(input="", timeout=30)
    assert sorted(removed) == ["fastdds_dead", "fastdds_dead_el"]
    assert sorted(p.name for p in shm.iterdir()) == [
        "fastdds_live", "fastdds_live_el", "fastdds_young", "fastdds_young_el"]


def test_a_killed_recorder_loses_at_most_the_bound(tmp_path):
    """SIGKILL of the recorder at some moment of a run: its bag, read without footer, holds the
    in-process run's messages in order up to at most recording_bounds().loss_bound periods
    (min(1000, 0.05 s / T_s)) before the last period the plant ran; `drive-ros recover` makes
    a complete bag of exactly those messages."""
    args = ["--set", "duration=2.0"]
    out = tmp_path / "kill"
    run = subprocess.Popen([*CLI, "run", "demo", "--out", str(out), *args], cwd=REPO,
                           stderr=subprocess.PIPE, text=True)
    lines = []
    for line in run.stderr:
        lines.append(line)
        if "progress" in line:
            break
    time.sleep(0.3)  # some moment of the run
    os.kill(_role_pid(run, "recorder"), signal.SIGKILL)
    lines += run.stderr.readlines()
    assert run.wait(timeout=120) == 1
    text = "".join(lines)
    assert "node recorder killed by SIGKILL" in text
    last = int(re.search(r"run ended \(.*?\) after (\d+) periods", text).group(1))
    run_cli("run", "demo", "--out", tmp_path / "ip", *args, "--in-process")
    got, want = _messages(out / "bag"), _messages(tmp_path / "ip" / "bag")
    assert got == want[:len(got)]  # a prefix of the run, in order
    have = len(read_signals(out / "bag")["i_s_abc"]["t"])
    assert last - have <= recording_bounds(T).loss_bound, (last, have)
    assert "INCOMPLETE" in run_cli("info", out / "bag").stdout  # exit 0: readable
    run_cli("recover", out / "bag", "--out", tmp_path / "fixed")  # a complete bag of it all
    assert bag_info(tmp_path / "fixed")["complete"]
    assert _messages(tmp_path / "fixed") == got


@pytest.fixture
def small_disk(tmp_path):
    """A 400 kB tmpfs (root only; skipped otherwise)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(mnt)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {proc.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.mark.parametrize("mode", ["graph", "in-process"])
def test_a_full_disk_ends_the_run_with_exit_1_and_says_how_far_the_bag_is_readable(
        small_disk, mode):
    out = small_disk / "run"
    extra = ["--in-process"] if mode == "in-process" else []
    proc = run_cli("run", "demo", "--out", out, "--set", "duration=0.5", *extra, check=False,
                   timeout=600)
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "warning:" in proc.stderr and "the bag needs about" in proc.stderr  # said up front
    assert "disk full" in proc.stderr and "Traceback" not in proc.stderr
    assert "readable up to" in proc.stderr
    sig = read_signals(out / "bag")  # what is on disk is readable, a prefix of the run
    t = sig["i_s_abc"]["t"]
    np.testing.assert_array_equal(t, np.arange(len(t)) * T)


def test_a_plant_that_stops_making_progress_is_a_fault(tmp_path):
    """The plant stopped (SIGSTOP: as stuck as a plant computing without end, its own watchdog
    cannot run): the recorder's wall-clock liveness check ends the run with a fault naming it,
    exit 1, and a closed bag of what arrived."""
    out = tmp_path / "stuck"
    env = dict(os.environ, DRIVE_ROS_COMMAND_TIMEOUT="1", DRIVE_ROS_END_TIMEOUT="2")
    run = subprocess.Popen([*CLI, "run", "demo", "--out", str(out), "--until-stopped"],
                           cwd=REPO, env=env, stderr=subprocess.PIPE, text=True)
    lines = []
    for line in run.stderr:
        lines.append(line)
        if "graph armed" in line:
            break
    os.kill(_role_pid(run, "plant"), signal.SIGSTOP)
    lines += run.stderr.readlines()
    assert run.wait(timeout=180) == 1
    text = "".join(lines)
    assert "plant made no progress" in text, text[-3000:]
    assert (out / "bag" / "metadata.yaml").exists()
    # the stop may come before the plant's first period on a busy machine: then nothing arrived
    sig = read_signals(out / "bag")
    t = sig["i_s_abc"]["t"] if "i_s_abc" in sig else np.empty(0, dtype=np.int64)
    np.testing.assert_array_equal(t, np.arange(len(t)) * T)
