"""A real-time factor (README, "Timing: the lockstep protocol"): simulated time advances at most
R times wall time, on an absolute schedule, and the bag stays the unpaced run's, byte for byte.

Only lower bounds on wall time are asserted (a slow machine cannot break them); the factor a
mode sustains is measured in BENCHMARKS.md, not here."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import drive_ros
from drive_ros.core import pacing
from drive_ros.core.pacing import Pacer, check_real_time_factor
from drive_ros.launcher import DomainLease

from conftest import REPO, run_cli
from test_faults import Run
from test_param_guard import PARAM_CLIENT


def test_the_factor_is_checked_against_the_period():
    assert check_real_time_factor(None, 62.5e-6) is None
    assert check_real_time_factor(0, 62.5e-6) is None
    assert check_real_time_factor("0.5", 62.5e-6) == 0.5
    assert check_real_time_factor(6.25e-5, 62.5e-6) == 6.25e-5  # one period = 1 s of wall time
    for bad in (-1.0, float("nan"), float("inf"), "fast", [1]):
        with pytest.raises(ValueError, match=r"^real_time_factor must be a number >= 0"):
            check_real_time_factor(bad, 62.5e-6)
    with pytest.raises(ValueError, match=r"last 62.5 s of wall time; at most 1 s "
                                         r"\(real_time_factor >= 6.25e-05\)"):
        check_real_time_factor(1e-6, 62.5e-6)


class FakeTime:
    """time.monotonic and time.sleep of a clock that moves only by sleeping (or ``lag``)."""

    def __init__(self):
        self.now, self.sleeps = 100.0, []

    def monotonic(self):
        return self.now

    def sleep(self, s):
        self.sleeps.append(s)
        self.now += s


def test_the_schedule_is_absolute_so_lateness_does_not_accumulate(monkeypatch):
    """R = 0.5, periods of 10 ms simulated: the clock reaches t_k at t0 + 2 t_k. Before period
    4 the machine loses 30 ms: period 4 starts 10 ms late, without waiting, and period 5 is on
    the original schedule again (a relative sleep of 20 ms per period would stay 10 ms late for
    every period after that)."""
    fake = FakeTime()
    monkeypatch.setattr(pacing, "time", fake)
    pacer = Pacer(0.5)
    reached = []
    for k in range(8):
        if k == 4:
            fake.now += 0.030  # period 3 took 30 ms more than its 20 ms of wall time
        pacer.wait(k * 10_000_000)
        reached.append(round(fake.now - 100.0, 9))
    assert reached == [0.0, 0.02, 0.04, 0.06, 0.09, 0.10, 0.12, 0.14]
    assert pacer.summary() == {"real_time_factor": 0.5,
                               "achieved_real_time_factor": pytest.approx(0.5)}
    unpaced = Pacer()
    unpaced.wait(0)
    fake.now += 0.5
    unpaced.wait(1_000_000_000)
    assert unpaced.summary() == {"real_time_factor": None,
                                 "achieved_real_time_factor": pytest.approx(2.0)}


def test_a_paced_in_process_run_takes_at_least_t_over_r_and_records_the_same_bag(tmp_path):
    """drive_ros.run(..., real_time_factor=0.04): 20 ms simulated take at least 0.5 s of wall
    time; the bag equals the unpaced run's byte for byte; summary.json reports both factors."""
    fast = drive_ros.run("demo", overrides={"duration": 0.02}, out=tmp_path / "fast")
    t0 = time.monotonic()
    slow = drive_ros.run("demo", overrides={"duration": 0.02}, out=tmp_path / "slow",
                         real_time_factor=0.04)
    assert time.monotonic() - t0 >= 0.02 / 0.04
    assert (slow.bag / "bag_0.mcap").read_bytes() == (fast.bag / "bag_0.mcap").read_bytes()
    assert (slow.bag / "metadata.yaml").read_bytes() == (fast.bag / "metadata.yaml").read_bytes()
    assert slow.summary["pacing"]["real_time_factor"] == 0.04
    assert slow.summary["pacing"]["achieved_real_time_factor"] <= 0.04 * (1 + 1e-9)
    assert fast.summary["pacing"]["real_time_factor"] is None
    assert fast.summary["pacing"]["achieved_real_time_factor"] > 0
    with pytest.raises(ValueError, match="real_time_factor must be a number"):
        drive_ros.run("demo", out=tmp_path / "bad", real_time_factor=-1)
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("mode", ["multi-process", "single-process"])
def test_a_paced_graph_run_takes_at_least_t_over_r_and_records_the_same_bag(tmp_path, mode):
    """`drive-ros run demo --real-time-factor 0.005` (and --single-process): 10 ms simulated
    last at least 2 s from period 0 to the end (the plant's loop time, summary.json), and the
    bag equals the unpaced in-process run's byte for byte."""
    single = ["--single-process"] if mode == "single-process" else []
    proc = run_cli("run", "demo", "--set", "duration=0.01", "--real-time-factor", "0.005",
                   *single, "--out", tmp_path / "paced")
    summary = json.loads(proc.stdout)
    loop_s = summary["periods"] / summary["loop_periods_per_second"]
    assert loop_s >= 0.01 / 0.005 and summary["wall_time_s"] >= 0.01 / 0.005
    assert summary["pacing"]["real_time_factor"] == 0.005
    assert summary["pacing"]["achieved_real_time_factor"] <= 0.005 * (1 + 1e-9)
    run_cli("run", "demo", "--set", "duration=0.01", "--in-process", "--out", tmp_path / "ref")
    for f in ("bag_0.mcap", "metadata.yaml"):
        assert (tmp_path / "paced" / "bag" / f).read_bytes() == \
            (tmp_path / "ref" / "bag" / f).read_bytes(), f


@pytest.mark.parametrize("value, text", [
    ("-1", "--real-time-factor must be a number >= 0"),
    ("nan", "--real-time-factor must be a number >= 0"),
    ("1e-6", "--real-time-factor 1e-06 makes one period (T_s = 6.25e-05 s) last 62.5 s"),
    ("fast", "argument --real-time-factor: invalid float value: 'fast'"),
])
def test_a_bad_factor_is_one_line_exit_2_and_nothing_written(tmp_path, value, text):
    for mode in ([], ["--in-process"]):
        proc = run_cli("run", "demo", f"--real-time-factor={value}", *mode, "--out",
                       tmp_path / "out", check=False)
        assert proc.returncode == 2 and text in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
        assert not (tmp_path / "out").exists()


def test_the_plant_refuses_a_bad_factor_at_start_with_exit_2(tmp_path):
    lease = DomainLease()
    try:
        proc = subprocess.run([sys.executable, "-m", "drive_ros.nodes.plant", "--ros-args", "-p",
                               "real_time_factor:=1e-06"], capture_output=True, text=True,
                              timeout=120, cwd=REPO, env=dict(os.environ,
                                                              ROS_DOMAIN_ID=str(lease.domain)))
    finally:
        lease.release()
    assert proc.returncode == 2, proc.stderr
    assert "parameter real_time_factor 1e-06 makes one period" in proc.stderr
    assert "Traceback" not in proc.stderr


SETTER = PARAM_CLIENT + textwrap.dedent("""
    # the run waits for a torque_ref publisher (--wait-for-publishers 1): not armed yet
    before = [set_param("/plant", "real_time_factor", v) for v in (1e-6, 0.002)]
    ref = arm()
    armed = set_param("/plant", "real_time_factor", 0.0)
    print(json.dumps({"before": before, "armed": armed}), flush=True)
    sys.stdin.read()
""")


def test_the_factor_can_be_set_until_the_run_is_armed_and_not_after(tmp_path):
    """Over the plant's parameter service, before the run arms: 1e-6 refused (one period
    would last 62.5 s), 0.002 accepted; once armed, 0 (as fast as possible) is refused. The
    run is paced at 0.002: its simulated time stays below 0.002 times its loop's wall time."""
    lease = DomainLease()
    out = tmp_path / "run"
    try:
        env = {"ROS_DOMAIN_ID": str(lease.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        run = Run(out, "--until-stopped", "--wait-for-publishers", "1", "--domain-id",
                  lease.domain, env=env)
        setter = subprocess.Popen([sys.executable, "-c", SETTER], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, env=dict(os.environ, **env))
        report = json.loads(setter.stdout.readline())
        run.wait_for("graph armed")
        time.sleep(1.0)  # let it run a moment (the bound below holds for any duration)
        run.proc.send_signal(signal.SIGINT)
        code = run.finish()
        setter.communicate(input="", timeout=60)
    finally:
        lease.release()
    (tiny, ok), armed = report["before"], report["armed"]
    assert not tiny["ok"] and "makes one period" in tiny["reason"], tiny
    assert ok["ok"], ok
    assert not armed["ok"] and "the run is armed" in armed["reason"], armed
    assert code == 128 + signal.SIGINT, run.stderr[-3000:]  # Ctrl-C ended it, bag closed
    summary = json.loads((out / "summary.json").read_text())
    loop_s = summary["periods"] / summary["loop_periods_per_second"]
    assert summary["pacing"]["real_time_factor"] == 0.002
    assert summary["simulated_time_s"] <= 0.002 * loop_s + summary["T_s"]

