"""An output directory in use is locked, a run creates nothing before it has a domain, and the
endings of an in-process run (a signal, a full disk) leave what they say they leave."""
from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import threading
import time

import pytest

import drive_ros
from drive_ros.bag.reader import bag_info
from drive_ros.launcher import DOMAIN_RANGE

from conftest import CLI, REPO, run_cli


def _one_line(proc) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return lines[0]


def _start(args, until: str, **kwargs) -> tuple[subprocess.Popen, list[str]]:
    """Start ``drive-ros ARGS``; return once a stderr line contains ``until`` (the rest of its
    stderr is drained into the returned list; :func:`_finish` waits for it)."""
    proc = subprocess.Popen([*CLI, *map(str, args)], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if until in line:
            break
    else:
        raise AssertionError(f"drive-ros {args} ended before {until!r}: {''.join(lines)[-3000:]}")
    proc.drain = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    proc.drain.start()
    return proc, lines


def _live_messages(bag) -> int:
    """Messages in the complete chunks of a bag being written (0 before its file exists)."""
    try:
        return bag_info(bag)["message_count"]
    except (OSError, ValueError):
        return 0


def _finish(proc) -> str:
    """Wait for a process of :func:`_start`; its stdout (small: the summary)."""
    proc.wait(timeout=300)
    proc.drain.join(timeout=60)
    return proc.stdout.read()


def test_a_second_run_refuses_the_output_directory_of_a_live_run(tmp_path):
    out = tmp_path / "X"
    holder, log = _start(["run", "demo", "--out", out, "--until-stopped"], f"-> {out}",
                         start_new_session=True)
    try:
        for args in (["run", "demo", "--out", out, "--force", "--in-process"],
                     ["run", "demo", "--out", out],
                     ["sweep", "demo", "--grid", "controller.scale.L_q=1", "--out", out,
                      "--force", "--format", "csv"]):
            proc = run_cli(*args, check=False)
            assert proc.returncode == 2, proc.stderr[-2000:]
            line = _one_line(proc)
            assert f"in use by a live drive-ros process (pid {holder.pid})" in line, line
        with pytest.raises(FileExistsError, match=f"in use .*pid {holder.pid}"):
            drive_ros.run("fig2_8a_pi_nominal", out=out, overwrite=True)
        # the holder has recorded a chunk (its live bag is readable up to its last one) before
        # it is stopped: the refused commands can end before its graph has started
        deadline = time.monotonic() + 180
        while _live_messages(out / "bag") == 0 and holder.poll() is None:
            assert time.monotonic() < deadline, "".join(log)[-3000:]
            time.sleep(0.05)
    finally:
        os.killpg(holder.pid, signal.SIGINT)
        stdout = _finish(holder)
    assert holder.returncode == 130, "".join(log)[-3000:]
    info = bag_info(out / "bag")  # the holder's bag, untouched by the refused runs
    assert not info["incomplete"] and not info["problems"] and info["message_count"] > 0
    summary = json.loads((out / "summary.json").read_text())
    assert "SIGINT" in summary["ended_by"] and json.loads(stdout) == summary
    # once the holder is gone the directory can be replaced again
    run_cli("run", "fig2_8a_pi_nominal", "--out", out, "--force", "--in-process",
            "--set", "duration=0.001")


def test_no_free_domain_is_one_line_and_nothing_is_made(tmp_path):
    """Every ROS_DOMAIN_ID taken (lock files of a private TMPDIR, so that other runs on this
    machine are not starved): exit 2 before the output directory exists."""
    locks = tmp_path / "tmp" / f"drive_ros_domains-{os.getuid()}"  # launcher.lease_dir()
    locks.mkdir(parents=True, mode=0o700)
    held = []
    for d in DOMAIN_RANGE:
        fd = os.open(locks / f"{d}.lock", os.O_CREAT | os.O_RDWR, 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.append(fd)
    try:
        env = {k: v for k, v in os.environ.items()
               if k not in ("ROS_DOMAIN_ID", "XDG_RUNTIME_DIR")}
        proc = run_cli("run", "demo", "--out", tmp_path / "X", env=dict(env, TMPDIR=str(
            tmp_path / "tmp")), check=False)
    finally:
        for fd in held:
            os.close(fd)
    assert proc.returncode == 2
    assert "no free ROS_DOMAIN_ID" in _one_line(proc)
    assert not (tmp_path / "X").exists()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_an_in_process_run_with_a_closed_bag(tmp_path, sig):
    out = tmp_path / "run"
    proc, log = _start(["run", "demo", "--in-process", "--out", out, "--set", "duration=3"],
                       "progress")
    proc.send_signal(sig)
    stdout = _finish(proc)
    err = "".join(log)
    assert proc.returncode == 128 + sig, err[-3000:]
    assert "Traceback" not in err and f"interrupted ({sig.name})" in err
    assert f"bag {out / 'bag'} is closed and complete" in err
    info = bag_info(out / "bag")
    assert not info["incomplete"] and not info["problems"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended_by"] == f"signal {sig.name}" and json.loads(stdout) == summary
    assert 0 < summary["periods"] < 48_000


def test_a_full_disk_is_reported_as_it_left_the_run(tmp_path):
    """tmpfs sizes that cut the run's writing at each of its files: the line says what is on
    disk (the bag closed or not, what was not written), and no half file is left."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    seen = set()
    for kib in range(44, 88, 4):  # the bag directory carries scenario.yaml too
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={kib}k", "tmpfs", str(mnt)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs: {proc.stderr.strip()}")
        try:
            out = mnt / "run"
            proc = run_cli("run", "fig2_8a_pi_nominal", "--out", out, "--in-process",
                           "--set", "duration=0.002", check=False)
            err = proc.stderr
            assert "Traceback" not in err
            closed = (out / "bag" / "metadata.yaml").exists()
            if proc.returncode == 0:
                seen.add("complete")
                continue
            assert proc.returncode == 1, err[-2000:]
            assert ("is closed and complete" in err) == closed, err[-2000:]
            if closed:
                bag_info(out / "bag")  # complete: reads without a problem
            else:
                assert "not closed" in err and "readable up to t =" in err, err[-2000:]
            if "summary_signals.npz and summary.json" in err:
                seen.add("npz")
                assert closed and not (out / "summary_signals.npz").exists()
            elif "summary.json not written" in err:
                seen.add("summary")
                assert closed and not (out / "summary.json").exists()
            else:
                seen.add("bag")
        finally:
            subprocess.run(["umount", "-l", str(mnt)], check=False)
    assert seen == {"bag", "npz", "summary", "complete"}, seen
