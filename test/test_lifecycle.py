"""Every run ends by itself, however it was started (README, "Run integrity": No orphans, Every
run ends). Each test attacks: a node frozen after the end, a SIGKILLed `ros2 launch`, Ctrl-C
on a launch before and after the graph armed, a lease directory of another user or one that
others may write."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import pytest

from drive_ros import launcher
from drive_ros.launcher import DomainLease, LeaseError, lease_dir, supervise

from conftest import CLI, REPO
from test_integrity import _alive, _node_pids
from ros2cli import launched_bag
from test_ros2cli import UNTIL_STOPPED, Background, shell, ws  # noqa: F401 (fixtures)

SIGHUP_BIT = 1 << (signal.SIGHUP - 1)


def _children(pid: int) -> list[int]:
    """The bench node processes whose parent is ``pid`` (drive-ros run or ros2 launch)."""
    return _node_pids(pid, b"drive_ros")


def _handles_sighup(pid: int) -> bool:
    """The node has installed its signal handlers (spin_nodes catches SIGHUP; Python does not)."""
    try:
        status = (Path("/proc") / str(pid) / "status").read_text()
    except OSError:
        return False
    caught = next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt"))
    return bool(int(caught, 16) & SIGHUP_BIT)


def _wait_gone(pids, timeout: float = 120) -> float:
    """Seconds until every pid is gone; kills what is left after ``timeout`` and fails."""
    t0 = time.monotonic()
    while any(_alive(p) for p in pids):
        if time.monotonic() - t0 > timeout:
            left = [p for p in pids if _alive(p)]
            for p in left:
                os.kill(p, signal.SIGKILL)
            raise AssertionError(f"node processes {left} still alive {timeout} s later")
        time.sleep(0.01)
    return time.monotonic() - t0


def test_supervise_kills_a_node_still_alive_after_the_recorder_closed_the_bag(tmp_path):
    """The recorder writes its report and exits 0, another node never exits: it is killed
    EXIT_GRACE s later and named; supervise returns (it used to wait forever). A node that
    exits 0 before the recorder is done (a stop before the run started) starts no deadline."""
    report = tmp_path / "nodes.json"
    procs = [subprocess.Popen([sys.executable, "-c", "pass"]),
             subprocess.Popen([sys.executable, "-c", "import pathlib, time; time.sleep(3); "
                               f"pathlib.Path({str(report)!r}).write_text('{{}}')"]),
             subprocess.Popen(["sleep", "600"])]
    faults, result = [], {}
    log = open(os.devnull, "w")
    t = threading.Thread(target=lambda: result.setdefault("codes", supervise(
        procs, ["controller", "recorder", "current_sensor"], {"signal": None},
        launcher.DEFAULT_TIMEOUTS, log, faults, report)), daemon=True)
    t0 = time.monotonic()
    t.start()
    t.join(timeout=120)
    took = time.monotonic() - t0
    if t.is_alive():
        procs[2].kill()
        t.join()
    log.close()
    # SIGUSR1 (a bench node prints its stack) ends a process without that handler; else SIGKILL
    assert result["codes"][:2] == [0, 0] and took < 120, result
    assert result["codes"][2] in (-signal.SIGUSR1, -signal.SIGKILL), result
    assert faults == ["node current_sensor did not exit; killed"]
    assert took > 3 + launcher.EXIT_GRACE - 1  # counted from the report, not the first exit
    print(f"killed {took:.2f} s after the start (report at 3 s, EXIT_GRACE "
          f"{launcher.EXIT_GRACE} s)")


def test_a_node_frozen_after_the_end_is_killed_and_named(tmp_path):
    """SIGSTOP of the plant right after it ended the run (its end marker is out): the recorder
    closes the bag, the others exit; drive-ros run kills the frozen plant, names it in the log and
    in summary.json, and exits 1 with the summary."""
    out = tmp_path / "frozen"
    env = dict(os.environ, DRIVE_ROS_END_TIMEOUT="3")
    run = subprocess.Popen([*CLI, "run", "demo", "--out", str(out), "--set", "duration=0.02"],
                           cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    lines, nodes = [], []
    try:
        for line in run.stderr:
            lines.append(line)
            nodes = nodes or (_children(run.pid) if "graph armed" in line else [])
            if "[plant]: run ended" in line:
                plant = next(p for p in _children(run.pid)
                             if b"drive_ros.nodes.plant" in Path(f"/proc/{p}/cmdline").read_bytes())
                os.kill(plant, signal.SIGSTOP)
                break
        stdout, rest = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        _wait_gone(nodes, timeout=30)
    text = "".join(lines) + rest
    assert run.returncode == 1, text[-3000:]
    assert "drive-ros: node plant did not exit; killed" in text, text[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert "node plant did not exit; killed" in summary["faults"]["launcher"]
    assert json.loads(stdout) == summary and (out / "bag" / "metadata.yaml").exists()


def test_killing_ros2_launch_ends_its_nodes_and_a_new_launch_works(shell, tmp_path):  # noqa: F811
    """SIGKILL of `ros2 launch ... until_stopped:=true` (the launch process only): every node
    gets the parent-death signal, closes its part of the run and ends; a second launch in the
    same domain then runs to completion (no role claimed twice)."""
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
    first = Background(shell.popen(UNTIL_STOPPED, cwd=tmp_path / "a"))
    try:
        first.wait_for("graph armed", timeout=300)
        nodes = _children(first.proc.pid)
        assert len(nodes) == 4, nodes
        first.proc.kill()  # not the group: the nodes are left to themselves
        first.proc.wait()
        took = _wait_gone(nodes)
    finally:
        if first.proc.poll() is None:
            first.proc.kill()
    print(f"nodes gone {took:.2f} s after the SIGKILL of ros2 launch")
    assert (launched_bag(tmp_path / "a") / "metadata.yaml").exists()  # SIGHUP: bag closed
    second = shell.run("ros2 launch drive_ros bench.launch.py overrides:=duration=0.01",
                       cwd=tmp_path / "b", timeout=300)
    assert second.returncode == 0, second.stdout[-3000:]
    assert "claimed by two participants" not in second.stdout


@pytest.mark.parametrize("phase", ["armed", "before arming"])
def test_ctrl_c_on_ros2_launch_exits_0_quietly_and_leaves_no_node(shell, tmp_path,  # noqa: F811
                                                                  phase):
    """Ctrl-C (SIGINT to the group) on `ros2 launch ... until_stopped:=true`, once the graph is
    armed, and before (wait_for_publishers:=1 with no publisher holds it): launch exits 0, no
    `[ERROR]` line, every node gone when launch ends. The times are printed (README: within 2 s
    on a quiet machine), and bounded here only generously."""
    cmd = UNTIL_STOPPED + ("" if phase == "armed" else " wait_for_publishers:=1")
    bench = Background(shell.popen(cmd, cwd=tmp_path))
    try:
        if phase == "armed":
            bench.wait_for("graph armed", timeout=300)
        else:
            t0 = time.monotonic()
            while len(nodes := _children(bench.proc.pid)) < 4 or not all(
                    _handles_sighup(p) for p in nodes):
                assert bench.proc.poll() is None and time.monotonic() - t0 < 300, bench.text
                time.sleep(0.05)
            time.sleep(1.0)  # the nodes discover each other; the run cannot arm
        nodes = _children(bench.proc.pid)
        assert len(nodes) == 4, bench.text[-3000:]
        t = time.monotonic()
        code = bench.stop()
        took = time.monotonic() - t
    finally:
        if bench.proc.poll() is None:
            os.killpg(bench.proc.pid, signal.SIGKILL)
    gone = [p for p in nodes if _alive(p)]
    print(f"Ctrl-C {phase}: launch exited {code} after {took:.2f} s")
    assert code == 0 and not gone, bench.text[-3000:]
    assert ("graph armed" in bench.text) == (phase == "armed"), bench.text[-3000:]
    assert "[ERROR]" not in bench.text, bench.text[-3000:]
    assert bench.text.count("process has finished cleanly") == 4, bench.text[-3000:]
    assert took < 60
    bag = launched_bag(tmp_path)
    assert (bag / "metadata.yaml").exists()
    # the launch wrote the run files after its nodes exited, Ctrl-C or not
    assert json.loads((bag / "summary.json").read_text())["mode"] == "launch"
    assert (bag / "scenario.yaml").is_file()


def test_the_lease_directory_is_private_and_a_foreign_or_open_one_is_refused(tmp_path,
                                                                             monkeypatch):
    """The leases live in a 0700 directory of this user; one that others may write, a symbolic
    link, or one owned by another user is refused with a line naming it (drive-ros run: exit
    2), so nobody else can hold this user's leases."""
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    leases = lease_dir()
    assert leases == tmp_path / "drive_ros_domains"
    assert leases.stat().st_mode & 0o777 == 0o700
    lease = DomainLease()
    assert (leases / f"{lease.domain}.lock").stat().st_mode & 0o077 == 0
    lease.release()
    leases.chmod(0o777)
    with pytest.raises(LeaseError, match=f"lease directory {leases} has mode 777: others may"):
        DomainLease()
    shutil.rmtree(leases)
    leases.symlink_to(tmp_path / "elsewhere")
    (tmp_path / "elsewhere").mkdir(mode=0o700)
    with pytest.raises(LeaseError, match="is not a directory"):
        lease_dir()
    leases.unlink()
    out = tmp_path / "out"
    if os.geteuid() == 0:  # root can make a directory of another user
        leases.mkdir(mode=0o700)
        os.chown(leases, 12345, 12345)
        with pytest.raises(LeaseError, match="owned by uid 12345, not by this user"):
            lease_dir()
        env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
        env["XDG_RUNTIME_DIR"] = str(tmp_path)
        proc = subprocess.run([*CLI, "run", "demo", "--out", str(out), "--set",
                               "duration=0.001"], cwd=REPO, env=env, capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr[-3000:]
        errors = [line for line in proc.stderr.splitlines() if "error" in line]
        assert errors == [f"drive-ros: error: run: lease directory {leases} is owned by uid "
                          f"12345, not by this user (uid 0): remove it, or set ROS_DOMAIN_ID; "
                          f"nothing written"]
        assert "Traceback" not in proc.stderr
        assert not out.exists()
    open_runtime = tmp_path / "open"
    open_runtime.mkdir()
    open_runtime.chmod(0o777)  # an XDG_RUNTIME_DIR others may write is not used
    for runtime in (open_runtime, tmp_path / "nonexistent"):
        monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
        assert lease_dir() == Path(tempfile.gettempdir()) / f"drive_ros_domains-{os.getuid()}"


def test_a_teardown_that_does_not_return_ends_the_process_with_its_code():
    """A DDS teardown that spins forever (seen: destroy_participant): the process exits with the
    node's code once the bound has passed, with what it printed before flushed."""
    code = textwrap.dedent("""
        import time
        from drive_ros.nodes.base import bounded_teardown
        print("bag closed")  # block-buffered: a pipe
        with bounded_teardown(3, bound=0.5):
            time.sleep(600)
    """)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=REPO)
    print(f"exited {time.monotonic() - t0:.2f} s after the start (bound 0.5 s)")
    assert proc.returncode == 3 and proc.stdout == "bag closed\n", proc.stderr[-3000:]
    assert proc.stderr.strip().endswith("drive_ros: DDS teardown did not return in 0.5 s; exiting")


def test_a_teardown_stuck_with_the_gil_taken_ends_the_process_with_its_code():
    """The teardown seen in CI: Fast DDS spins in ``destroy_participant`` inside a C++ call that
    keeps the GIL, so no Python timer can run. Here a C call that holds the GIL for 600 s (a
    ``PyDLL`` call); the C library timer exits with the node's code once bound + TEARDOWN_HARD
    have passed, with what was printed before the teardown flushed."""
    code = textwrap.dedent("""
        import ctypes
        from drive_ros.nodes.base import bounded_teardown
        print("bag closed")  # block-buffered: a pipe
        with bounded_teardown(3, bound=0.5):
            ctypes.PyDLL(None).sleep(600)  # libc sleep(3) with the GIL held
    """)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=REPO)
    print(f"exited {time.monotonic() - t0:.2f} s after the start (bound 0.5 + 1 s)")
    assert proc.returncode == 3 and proc.stdout == "bag closed\n", proc.stderr[-3000:]


def test_a_node_whose_parent_is_gone_before_it_armed_the_signal_does_not_start(tmp_path):
    """The parent (DRIVE_ROS_PARENT_PID, as drive-ros run and bench.launch.py pass it) died
    before the node armed its parent-death signal: the node exits 1 at once instead of running
    as an orphan."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    env = dict(os.environ, **{launcher.PARENT_ENV: str(dead.pid)})
    proc = subprocess.run([sys.executable, "-m", "drive_ros.nodes.plant"], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert proc.stderr.strip() == "drive_ros: the parent process is gone; not starting"
