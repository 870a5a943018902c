"""The README's ROS 2 section, run as a ROS 2 user types it, with the real `ros2` command line.

Every command of the README's blocks runs here verbatim (a test checks that the README lists
exactly these), in a bash that first runs the README's set-up lines, from a colcon workspace
holding a clean copy of the checkout. Runs stay in a ROS domain of their own.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from drive_ros.bag.reader import read_raw, read_signals
from drive_ros.launcher import DomainLease

from conftest import REPO, run_cli
from ros2cli import BIN, kill_daemon, launched_bag, launched_bags, stop

SETUP = [
    "source .venv/bin/activate",
    "colcon build",
    "source install/setup.bash",
    "export AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH:$VIRTUAL_ENV",
]
LAUNCH_SPEED = "ros2 launch drive_ros bench.launch.py scenario:=speed_step_pi"
SHOW_ARGS = "ros2 launch drive_ros bench.launch.py --show-args"
UNTIL_STOPPED = "ros2 launch drive_ros bench.launch.py until_stopped:=true"
PUB = 'ros2 topic pub --once --keep-alive 3 /torque_ref std_msgs/msg/Float64 "{data: 5.0}"'
PUB_BARE = PUB.replace(" --keep-alive 3", "")  # stays 0.1 s after publishing (the default)
ECHO = "ros2 topic echo --once /rotor_state sensor_msgs/msg/JointState"
NODE_LIST = "ros2 node list"
DESCRIBE = "ros2 param describe /plant command_timeout"
SET = "ros2 param set /plant command_timeout 2.0"
NAMESPACED = "ros2 launch drive_ros bench.launch.py namespace:=drive0 bag_dir:=bag"
PACED = "ros2 launch drive_ros bench.launch.py until_stopped:=true real_time_factor:=0.01"
RUN_PLANT = ("ros2 run drive_ros plant --ros-args --params-file "
             "install/drive_ros/share/drive_ros/config/bench.params.yaml  # and current_sensor, "
             "controller, recorder: every role, each in a shell")
COMMANDS = [LAUNCH_SPEED, SHOW_ARGS, UNTIL_STOPPED, PUB, ECHO, NODE_LIST, DESCRIBE, SET,
            NAMESPACED, PACED, RUN_PLANT]
ECHO_ALL = ("ros2 topic echo --qos-reliability reliable --qos-history keep_all /i_s_dq "
            "geometry_msgs/msg/Vector3Stamped")
PLAY = "drive-ros play out/demo/bag --topics /i_s_dq --wait-for-subscribers 1"


def _readme_block(marker: str) -> list[str]:
    text = (REPO / "README.md").read_text()
    block = re.search(re.escape(f"<!-- {marker} -->") + r"\s*```sh\n(.*?)```", text, re.S)
    assert block, f"README has no {marker} block"
    return [line.strip() for line in block.group(1).splitlines() if line.strip()]


def test_the_readme_lists_exactly_the_commands_tested_here():
    assert _readme_block("ros2-setup") == SETUP
    assert _readme_block("ros2-commands") == COMMANDS
    assert _readme_block("play-echo") == [ECHO_ALL, PLAY]


def test_every_ros2_line_of_the_readme_is_one_tested_as_printed():
    """Each line of a README shell block that types a `ros2` command is one that a test runs
    exactly as printed (here, or test_external_controller's launch line)."""
    from test_external_controller import LAUNCH as EXTERNAL_LAUNCH

    tested = {*COMMANDS, ECHO_ALL, EXTERNAL_LAUNCH}
    text = (REPO / "README.md").read_text()
    lines = [line.strip() for block in re.findall(r"```sh\n(.*?)```", text, re.S)
             for line in block.splitlines() if line.strip().startswith("ros2 ")]
    assert lines and set(lines) <= tested, set(lines) - tested


@pytest.fixture(scope="session")
def ws(colcon_install):
    """The workspace of the colcon install, prepared as the README's set-up lines expect."""
    root = colcon_install.parent
    venv = root / ".venv"
    if not venv.exists():
        venv.symlink_to(BIN.parent)
    return root


class Shell:
    """The README's set-up lines, then a command, in bash, in the workspace (or ``cwd``)."""

    def __init__(self, ros2_shell, ws: Path, domain: int):
        self.ros2, self.ws, self.domain = ros2_shell, ws, domain

    def script(self, command: str, cwd: Path | None) -> list[str]:
        setup = [line for line in SETUP if line != "colcon build"]  # built once (fixture)
        if self.ros2.ros2.parent != BIN:  # a ROS 2 install on PATH: no venv, no wheels' prefix
            setup = ["source install/setup.bash"]
        body = "\n".join(["set +u", f'cd "{self.ws}"', *setup,
                          f'cd "{cwd or self.ws}"', "exec " + command])
        return ["bash", "-c", body]

    def popen(self, command: str, cwd: Path | None = None) -> subprocess.Popen:
        return subprocess.Popen(self.script(command, cwd), env=self.ros2.env(self.domain),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)

    def run(self, command: str, cwd: Path | None = None, timeout: float = 180,
            retry: bool = True) -> subprocess.CompletedProcess:
        """The command, to its end. A daemon command (``ros2 node/topic ...``) that does not end
        in ``timeout`` s waits on a hung ros2 daemon: that one is killed (as a user would stop
        it) and the command typed once more, with a fresh daemon."""
        p = self.popen(command, cwd)
        try:
            out, _ = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            stop(p)
            text = p.communicate()[0][-3000:]
            if retry and command.split()[1] in ("node", "topic") and kill_daemon(self.domain):
                print(f"`{command}`: hung ros2 daemon killed, typed again", file=sys.stderr)
                return self.run(command, cwd, timeout, retry=False)
            raise AssertionError(f"`{command}` did not end in {timeout} s:\n{text}")
        return subprocess.CompletedProcess(command, p.returncode, out, "")


@pytest.fixture
def shell(ros2_shell, ws):
    lease = DomainLease()
    yield Shell(ros2_shell, ws, lease.domain)
    lease.release()


class Background:
    """A long-running command; its output lines are collected."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.lines: list[str] = []
        import threading
        threading.Thread(target=lambda: self.lines.extend(proc.stdout), daemon=True).start()

    def wait_for(self, text: str, timeout: float = 180) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in list(self.lines)):
            assert self.proc.poll() is None, self.text[-3000:]
            assert time.monotonic() < deadline, f"{text!r} not seen:\n{self.text[-3000:]}"
            time.sleep(0.05)

    def stop(self) -> int:
        code = stop(self.proc)  # SIGINT to the group, as Ctrl-C in its terminal
        time.sleep(0.2)  # let the reader thread take the last lines
        return code

    @property
    def text(self) -> str:
        return "".join(self.lines)


def test_launch_resolves_a_scenario_name_and_starts_speed_pi_when_it_has_speed_control(
        shell, tmp_path):
    proc = shell.run(LAUNCH_SPEED, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "[speed_pi-" in proc.stdout  # started, without an argument saying so
    sig = read_signals(launched_bag(tmp_path))
    assert len(sig["rotor_ref"]["t"]) > 0 and sig["rotor_ref"]["velocity"].max() > 0
    ref = run_cli("run", "speed_step_pi", "--in-process", "--out", tmp_path / "ip")
    assert ref.returncode == 0
    _assert_same_messages(launched_bag(tmp_path), tmp_path / "ip" / "bag")


def test_show_args_describes_every_argument(shell):
    out = shell.run(SHOW_ARGS).stdout
    for arg in ("scenario", "overrides", "seed", "until_stopped", "namespace", "bag_dir",
                "wait_for_publishers", "network", "references_from"):
        assert f"'{arg}':" in out, arg
    assert "no description given" not in out


def test_launch_exits_nonzero_when_a_node_cannot_start(shell, tmp_path):
    proc = shell.run("ros2 launch drive_ros bench.launch.py wait_for_publishers:=5000",
                     cwd=tmp_path)
    assert proc.returncode != 0, proc.stdout[-3000:]
    assert "wait_for_publishers" in proc.stdout
    # the others ended at once: told by the node's marker or stopped by the launch, whichever
    # came first; never by their 60 s ready timeout
    assert "graph not ready after" not in proc.stdout, proc.stdout[-3000:]


def test_launch_into_an_existing_bag_directory_fails_before_any_node_starts(shell, tmp_path):
    """An explicit bag_dir that exists and is not empty: one line naming it, exit 1, no node
    started (so no cascade of node errors), the directory untouched."""
    (tmp_path / "drive_ros_bag").mkdir()
    (tmp_path / "drive_ros_bag" / "keep").write_text("not a bag")
    proc = shell.run("ros2 launch drive_ros bench.launch.py bag_dir:=drive_ros_bag",
                     cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout[-3000:]
    errors = [line for line in proc.stdout.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "bag directory drive_ros_bag exists and is not empty" in \
        errors[0], proc.stdout[-3000:]
    assert "process started" not in proc.stdout, proc.stdout[-3000:]
    assert os.listdir(tmp_path) == ["drive_ros_bag"]
    assert (tmp_path / "drive_ros_bag" / "keep").read_text() == "not a bag"


def test_launch_twice_in_one_directory_writes_two_bags_with_the_run_files_of_drive_ros_run(
        shell, tmp_path):
    """`ros2 launch` twice in a row in the same directory: two timestamped bag directories
    (as rosbag2 names them), each with the scenario.yaml and summary.json that `drive-ros run`
    writes (the same code), which `drive-ros regress` and load_bag then find."""
    import json

    from drive_ros import load_bag

    for n in (1, 2):
        proc = shell.run("ros2 launch drive_ros bench.launch.py", cwd=tmp_path)
        assert proc.returncode == 0, proc.stdout[-3000:]
        assert "wrote drive_ros_bag_" in proc.stdout and "(exit code 0)" in proc.stdout
        assert len(launched_bags(tmp_path)) == n
    ref = run_cli("run", "demo", "--in-process", "--out", tmp_path / "ip")
    want = json.loads((tmp_path / "ip" / "summary.json").read_text())
    volatile = {"mode", "bag", "wall_time_s", "real_time_factor", "loop_periods_per_second",
                "controller_compute_time", "references", "pacing"}  # pacing: the factor reached
    for bag in launched_bags(tmp_path):
        assert (bag / "scenario.yaml").read_text() == \
            (tmp_path / "ip" / "scenario.yaml").read_text()
        got = json.loads((bag / "summary.json").read_text())
        assert got["mode"] == "launch" and got["exit_code"] == 0 and got["ended_by"] == "duration"
        assert [k for k in got if k != "references"] == list(want)  # graph runs count them
        assert {k: v for k, v in got.items() if k not in volatile} == \
            {k: v for k, v in want.items() if k not in volatile}
        assert got["pacing"]["real_time_factor"] is None is want["pacing"]["real_time_factor"]
        assert got["pacing"]["achieved_real_time_factor"] > 0
        _assert_same_messages(bag, tmp_path / "ip" / "bag")
        assert load_bag(bag).scenario == load_bag(tmp_path / "ip").scenario
        regress = run_cli("regress", bag)
        assert json.loads(regress.stdout)["identical"] is True
    assert ref.returncode == 0


def test_launch_with_references_from_a_bag_reproduces_the_recorded_run(shell, tmp_path):
    """`ros2 launch ... references_from:=BAG`: the torque_ref messages another process
    published into a graph run (one rejected, one clamped) become the launched run's profile.
    Every topic of the launched bag equals the recorded one message for message (log time,
    sequence, CDR bytes), and it has no torque_ref; its scenario.yaml is the one of `drive-ros
    run --references-from`; its bag, moved out of its directory, regresses bit for bit. A bag
    without torque_ref fails before any node starts: one line, exit 1."""
    import json
    import shutil

    from test_faults import _fuzz_run
    from test_references_from import TORQUE, _messages

    values = [2.0, "nan", -1e308, 1.5, -0.5]
    out, _, (floats, _) = _fuzz_run(tmp_path, "demo", "torque_ref", values, TORQUE)
    assert min(floats["matched"]) == 1 and out == tmp_path / "fuzz"
    sets = ";".join(TORQUE[1::2])
    proc = shell.run(f"ros2 launch drive_ros bench.launch.py overrides:='{sets}' "
                     f"references_from:=fuzz/bag", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:]
    bag = launched_bag(tmp_path)
    recorded, replayed = _messages(out / "bag"), _messages(bag)
    assert len(recorded["torque_ref"]) == len(values)
    assert set(replayed) == set(recorded) - {"torque_ref"}
    for name, messages in replayed.items():
        assert messages == recorded[name], name
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "ip", *TORQUE,
            "--references-from", out / "bag")
    assert (bag / "scenario.yaml").read_bytes() == (tmp_path / "ip" / "scenario.yaml").read_bytes()
    moved = tmp_path / "moved"
    moved.mkdir()
    for file in (bag / "metadata.yaml", *bag.glob("*.mcap"), bag / "scenario.yaml"):
        shutil.copy(file, moved / file.name)  # the rosbag2 unit and its scenario alone
    assert json.loads(run_cli("regress", moved).stdout)["identical"] is True
    proc = shell.run("ros2 launch drive_ros bench.launch.py references_from:=ip/bag",
                     cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout[-3000:]
    errors = [line for line in proc.stdout.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "references_from: bag " in errors[0] and \
        "has no torque_ref" in errors[0], proc.stdout[-3000:]
    assert "process started" not in proc.stdout and launched_bags(tmp_path) == [bag]


def test_ros2_run_of_each_node_with_the_params_file(shell, tmp_path):
    (tmp_path / "install").symlink_to(shell.ws / "install")  # the README's relative path
    procs = [shell.popen(RUN_PLANT.replace(" plant ", f" {role} "), cwd=tmp_path)
             for role in ("plant", "current_sensor", "controller", "recorder")]
    outs = [p.communicate(timeout=180)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0, 0], "\n".join(outs)[-4000:]
    ref = run_cli("run", "demo", "--in-process", "--out", tmp_path / "ip")
    assert ref.returncode == 0
    _assert_same_messages(tmp_path / "drive_ros_bag", tmp_path / "ip" / "bag")
    # the recorder's bag carries the scenario, the text drive-ros run writes
    assert (tmp_path / "drive_ros_bag" / "scenario.yaml").read_bytes() == \
        (tmp_path / "ip" / "scenario.yaml").read_bytes()


def test_ros2_run_of_a_role_the_scenario_lacks_exits_2_at_once(shell, tmp_path):
    (tmp_path / "install").symlink_to(shell.ws / "install")
    proc = shell.run(RUN_PLANT.replace(" plant ", " speed_pi "), cwd=tmp_path, timeout=60)
    assert proc.returncode == 2 and "speed_pi is not part of the graph" in proc.stdout
    assert "Traceback" not in proc.stdout
    bad = shell.run(RUN_PLANT.replace("bench.params.yaml", "missing.yaml"), cwd=tmp_path)
    assert bad.returncode == 2 and "missing.yaml" in bad.stdout and "Traceback" not in bad.stdout


ONE_SHOT = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.duration import Duration
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node("one_shot")
    pub = node.create_publisher(Float64, "/torque_ref", 10)
    while pub.get_subscription_count() < 1:
        time.sleep(0.01)
    pub.publish(Float64(data=float(sys.argv[1])))
    if sys.argv[2] == "acked":
        pub.wait_for_all_acked(Duration(seconds=30))
    node.destroy_node()
    rclpy.shutdown()
""")


def test_topic_pub_once_is_applied_and_recorded_every_time(shell, tmp_path):
    """Ten `ros2 topic pub --once --keep-alive 3` (the README's command), ten with the default
    keep-alive of 0.1 s, ten plain rclpy publishers that publish once, wait for the
    acknowledgment and exit, and ten that exit right after publishing, each at another moment of
    an until-stopped run. Every acknowledged one and every one that stays 3 s is applied from one
    period on (the torque reference changes exactly there) and recorded with that period as log
    time. A publisher that leaves at once or after 0.1 s can take its message along in DDS when
    the run's subscriber has not matched it yet (README): only those are lost, and each whose
    match the run's subscriber saw is counted and logged (`unheard`); one that left before the
    subscriber discovered it leaves the run no trace to count."""
    bench = Background(shell.popen(UNTIL_STOPPED, cwd=tmp_path))
    sent = {"pub --once": [], "pub --once, 0.1 s": [], "acked": [], "at once": []}
    try:
        bench.wait_for("graph armed")
        for i in range(20):
            kind = "pub --once" if i < 10 else "pub --once, 0.1 s"
            proc = shell.run((PUB if i < 10 else PUB_BARE).replace("5.0", f"{i + 1.0}"))
            assert proc.returncode == 0, proc.stdout
            sent[kind].append(i + 1.0)
        for i in range(20):  # the acknowledged ones last: all others have left when they end
            kind = "at once" if i < 10 else "acked"
            value = -(i + 1.0)
            subprocess.run([sys.executable, "-c", ONE_SHOT, str(value),
                            "acked" if kind == "acked" else "at_once"],
                           check=True, env=shell.ros2.env(shell.domain), timeout=120)
            sent[kind].append(value)
        bench.wait_for(f"torque_ref {sent['acked'][-1]} N·m applied")
    finally:
        code = bench.stop()
    assert code == 0, bench.text[-3000:]
    sig = read_signals(launched_bag(tmp_path))
    got = list(sig["torque_ref"]["data"])
    order = sent["pub --once"] + sent["pub --once, 0.1 s"] + sent["at once"] + sent["acked"]
    assert got == [v for v in order if v in got]  # in order, each once
    assert set(sent["acked"]) <= set(got)  # an acknowledged message always arrives
    assert set(sent["pub --once"]) <= set(got)  # so does `pub --once --keep-alive 3` (README)
    print(f"pub --once with the default keep-alive: "
          f"{len(set(sent['pub --once, 0.1 s']) & set(got))} of 10 arrived")
    unheard = sum(int(m) for m in re.findall(
        r"(\d+) torque_ref publisher\(s\) matched and left without any message", bench.text))
    assert unheard <= len(order) - len(got), bench.text[-3000:]  # counts only real losses
    # the reference in effect changes exactly at the recorded periods, to the last value
    # recorded there (two that arrive while one period is waited for apply together)
    last = dict(zip(sig["torque_ref"]["t"], sig["torque_ref"]["data"]))
    t_ref, tau = sig["rotor_ref"]["t"], sig["rotor_ref"]["effort"]
    first = int(np.searchsorted(t_ref, min(last)))
    in_effect = [tau[first - 1]]  # the scenario's profile until the first external reference
    for t, value in sorted(last.items()):
        k = int(np.searchsorted(t_ref, t))
        assert t_ref[k] == t and tau[k] == value and tau[k - 1] == in_effect[-1], (t, value)
        in_effect.append(value)
    assert np.count_nonzero(np.diff(tau[first - 1:])) == len(last)


def _param(shell, command: str) -> str:
    """The output of a ``ros2 param`` command line, typed again while the CLI's own wait for the
    node's parameter services (1 s by default) runs out, or its daemon has not discovered the
    node yet (``Node not found``), as can happen on a busy machine."""
    deadline = time.monotonic() + 120
    while any(s in (out := shell.run(command).stdout)
              for s in ("Wait for service timed out", "Node not found")):
        assert time.monotonic() < deadline, out
    return out


def test_echo_node_list_and_parameters_of_a_running_bench(shell, tmp_path):
    bench = Background(shell.popen(UNTIL_STOPPED, cwd=tmp_path))
    try:
        bench.wait_for("graph armed")
        roles = {"/plant", "/current_sensor", "/controller", "/recorder"}
        deadline = time.monotonic() + 120
        while not (roles <= set(shell.run(NODE_LIST).stdout.split())  # the daemon discovers
                   and "/rotor_state" in shell.run("ros2 topic list").stdout.split()):
            assert time.monotonic() < deadline, shell.run(NODE_LIST).stdout
            time.sleep(0.5)
        echo = shell.run(ECHO)  # with its type: it need not wait for discovery of the topic
        assert echo.returncode == 0 and "name:" in echo.stdout and "- rotor" in echo.stdout
        assert "frame_id: ''" in echo.stdout  # a joint state; vectors carry their frame
        described = _param(shell, DESCRIBE)
        assert "watchdog" in described and "unit: s" in described and "Min value: 1.0" in \
            described and "Max value: 60.0" in described and "Read only" not in described
        assert "Read only: true" in _param(shell, "ros2 param describe /plant scenario_file")
        refused = _param(shell, SET)  # settable until the run is armed; now it is fixed
        assert "Setting parameter failed" in refused and "the run is armed" in refused, refused
        assert "10.0" in _param(shell, "ros2 param get /plant command_timeout")
        refused = _param(shell, "ros2 param set /plant scenario_file other.yaml")
        assert "read-only" in refused.lower() and "successful" not in refused.lower()
        vector = shell.run("ros2 topic echo --once /i_s_dq").stdout
        assert "frame_id: dq" in vector
    finally:
        code = bench.stop()
    assert code == 0, bench.text[-3000:]
    assert (launched_bag(tmp_path) / "metadata.yaml").exists()


def test_the_echo_line_gets_every_message_that_play_sends(shell, tmp_path):
    """The README's two lines: the echo (reliable, keep-all, with the type) started first, then
    `drive-ros play ... --wait-for-subscribers 1`: the echo prints all 800 messages of the
    demo's i_s_dq, in order. Then the same play with the echo's default QoS (sensor_data:
    best effort, keep last 5): how many of the 800 that one printed is measured (`pytest -s`)."""
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "out" / "demo")
    want = [t for topic, _, t, *_ in read_raw(tmp_path / "out" / "demo" / "bag")
            if topic == "/i_s_dq"]
    got = {}
    for name, echo_line in (("reliable, keep all", ECHO_ALL),
                            ("default QoS", ECHO_ALL.replace(
                                "--qos-reliability reliable --qos-history keep_all ", ""))):
        echo = Background(shell.popen(echo_line, cwd=tmp_path))
        try:
            play = shell.run(PLAY, cwd=tmp_path)
            assert play.returncode == 0, play.stdout[-3000:]
            deadline = time.monotonic() + (60 if name == "reliable, keep all" else 3)
            while len(_stamps(echo.text)) < len(want) and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            echo.stop()
        got[name] = _stamps(echo.text)
    assert got["reliable, keep all"] == want and len(want) == 800
    print(f"ros2 topic echo with its default QoS: {len(got['default QoS'])} of {len(want)}")


def _stamps(echo_text: str) -> list[int]:
    """The header stamps (ns) of the messages a `ros2 topic echo` printed, in order."""
    return [int(s) * 10**9 + int(ns) for s, ns in
            re.findall(r"stamp:\n\s+sec: (\d+)\n\s+nanosec: (\d+)\n", echo_text)]


def test_the_paced_launch_line_holds_the_drive_to_its_real_time_factor(shell, tmp_path):
    """`ros2 launch ... until_stopped:=true real_time_factor:=0.01` as printed: the plant has the
    parameter, and after a few seconds and Ctrl-C the bag holds at most 0.01 times the wall time
    the launch ran, in simulated time (unpaced, the graph runs at 0.02-0.05)."""
    t0 = time.monotonic()
    bench = Background(shell.popen(PACED, cwd=tmp_path))
    try:
        bench.wait_for("graph armed")
        assert "Double value is: 0.01" in _param(shell, "ros2 param get /plant real_time_factor")
        time.sleep(2.0)  # the bound below holds for any duration
    finally:
        code = bench.stop()
    wall = time.monotonic() - t0
    assert code == 0, bench.text[-3000:]
    sig = read_signals(launched_bag(tmp_path))
    simulated = len(sig["i_s_abc"]["t"]) * 62.5e-6
    assert 0 < simulated <= 0.01 * wall, (simulated, wall)


def test_two_namespaced_drives_in_one_domain_do_not_see_each_other(shell, tmp_path):
    """`namespace:=drive0` and a second drive at the same time, in the same domain, with
    different torque steps: each bag (fully qualified names, below its namespace) has the
    messages of a single in-process run of its own scenario, and each drive has its own clock.
    The second drive starts once the first is armed and runs while the first does (0.3 s
    simulated, several seconds of wall time each)."""
    steps = {"drive0": "[[0,0],[0.002,5.0]]", "drive1": "[[0,0],[0.002,-3.0]]"}
    procs = {}
    for ns, torque in steps.items():
        cmd = (NAMESPACED.replace("drive0", ns)
               + f" overrides:='references.torque={torque};duration=0.3'")
        procs[ns] = Background(shell.popen(cmd, cwd=tmp_path))
        procs[ns].wait_for("graph armed", timeout=300)
    for ns, bench in procs.items():
        assert bench.proc.wait(timeout=300) == 0, bench.text[-3000:]
    for ns, torque in steps.items():
        bag = tmp_path / ns / "bag"
        topics = {t for t, *_ in read_raw(bag)}
        assert topics and all(t.startswith(f"/{ns}/") for t in topics)
        ref = tmp_path / f"ip_{ns}"
        run_cli("run", "demo", "--in-process", "--out", ref, "--set",
                f"references.torque={torque}", "--set", "duration=0.3")
        _assert_same_messages(bag, ref / "bag")


def _assert_same_messages(bag, reference) -> None:
    """The same messages per topic (relative to each bag's namespace), bytes and log times."""
    def messages(b):
        from drive_ros.bag.reader import drive_namespace
        ns = drive_namespace(b)
        out = {}
        for topic, _, log, _, _, data in read_raw(b):
            out.setdefault(topic[len(ns):], []).append((log, bytes(data)))
        return out

    got, want = messages(bag), messages(reference)
    assert set(got) == set(want)
    for topic in want:
        assert got[topic] == want[topic], topic

