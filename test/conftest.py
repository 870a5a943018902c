"""Shared helpers: run the CLI as a user would, in an isolated DDS domain."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "config" / "scenarios"
CLI = [sys.executable, "-m", "drive_ros.cli"]

# A suite started under `nohup`, or as a background job of a script (`cmd &` without job
# control), hands an ignored SIGHUP / SIGINT to every process it starts: a bench node with
# SIGHUP ignored is meant to outlive its parent (nodes/base.end_with_parent), and a Python
# process that starts with SIGINT ignored never turns Ctrl-C into KeyboardInterrupt, so the
# parent-death and Ctrl-C tests would test the runner, not the code. Python-level handlers are
# reset by exec, ignored signals are not: with these, the processes the tests start get both
# signals at their default, and pytest itself stays as immune as it was started.
if signal.getsignal(signal.SIGHUP) == signal.SIG_IGN:
    signal.signal(signal.SIGHUP, lambda signum, frame: None)
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, lambda signum, frame: None)


def run_cli(*args, timeout=300, env=None, check=True) -> subprocess.CompletedProcess:
    """Run ``drive-ros ARGS`` in a subprocess; returns the completed process (text output)."""
    proc = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env or dict(os.environ), cwd=REPO)
    if check and proc.returncode != 0:
        raise AssertionError(f"drive-ros {' '.join(map(str, args))} exited {proc.returncode}\n"
                             f"stdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}")
    return proc


@pytest.fixture
def scenario_file(tmp_path):
    """Write a scenario dict to a YAML file and return its path."""
    import yaml

    def make(data: dict, name: str = "scenario.yaml") -> Path:
        p = tmp_path / name
        p.write_text(yaml.safe_dump(data, sort_keys=False))
        return p

    return make


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory):
    """The package built by `colcon build` in a workspace holding a clean copy of the checkout."""
    from ros2cli import BIN, colcon_build

    if shutil.which("colcon", path=str(BIN)) is None:
        pytest.fail("colcon is not installed in the test venv (requirements-test.txt)")
    return colcon_build(tmp_path_factory.mktemp("ws"))


@pytest.fixture(scope="session")
def ros2_shell(colcon_install):
    """The real `ros2` command line over the colcon install (skipped, with the reason, when
    neither a ROS 2 install nor the venv's ros2cli wheels provide `ros2`)."""
    from ros2cli import Ros2Shell, find_ros2

    ros2 = find_ros2()
    if ros2 is None:
        pytest.skip("no `ros2` command: neither on PATH (a ROS 2 install) nor in this venv "
                    "(make test installs it from tools/ros2cli when that folder exists)")
    shell = Ros2Shell(ros2, colcon_install)
    yield shell
    shell.stop_daemons()


def _netns_unavailable() -> str | None:
    if shutil.which("ip") is None:
        return "no `ip` command (apt-get install -y iproute2)"
    if os.geteuid() != 0:
        return "creating network namespaces needs root"
    return None


@pytest.fixture
def two_hosts():
    """Two network namespaces joined by a veth pair (10.200.0.1/24 <-> 10.200.0.2/24)."""
    reason = _netns_unavailable()
    if reason:
        pytest.skip(reason)
    tag = f"{os.getpid() % 100000}"
    ns = (f"drA{tag}", f"drB{tag}")
    dev = (f"vdrA{tag}", f"vdrB{tag}")
    addr = ("10.200.0.1", "10.200.0.2")

    def ip(*args, check=True):
        return subprocess.run(["ip", *args], check=check, capture_output=True, text=True)

    try:
        try:
            ip("netns", "add", ns[0])
        except subprocess.CalledProcessError as exc:
            pytest.skip(f"cannot create a network namespace: {exc.stderr.strip()}")
        ip("netns", "add", ns[1])
        ip("link", "add", dev[0], "type", "veth", "peer", "name", dev[1])
        for n, d, a in zip(ns, dev, addr):
            ip("link", "set", d, "netns", n)
            ip("-n", n, "addr", "add", f"{a}/24", "dev", d)
            ip("-n", n, "link", "set", "lo", "up")
            ip("-n", n, "link", "set", d, "up")

        def link_bytes(i: int) -> int:
            text = (ip("-n", ns[i], "-j", "-s", "link", "show", dev[i]).stdout)
            stats = json.loads(text)[0]["stats64"]
            return stats["rx"]["bytes"] + stats["tx"]["bytes"]

        yield {"ns": ns, "addr": addr, "link_bytes": link_bytes}
    finally:
        for n in ns:
            ip("netns", "del", n, check=False)  # deletes the veth pair with it
