"""The real ROS 2 command line for the tests, and the package built with colcon.

A ``ros2`` on PATH (a sourced ROS 2 install) is used first; otherwise the upstream ros2cli,
launch and launch_ros wheels that ``make test`` installs into this venv from the workplace's
``tools/ros2cli`` (see the Makefile). When neither exists the tests that need them are skipped,
with that reason. Commands run as a user types them, in a shell that sources the colcon install.
"""
from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def find_ros2() -> Path | None:
    """The ``ros2`` executable: PATH first (a ROS 2 install), then this venv's."""
    on_path = shutil.which("ros2")
    if on_path:
        return Path(on_path)
    venv = BIN / "ros2"
    return venv if venv.exists() else None


def copy_checkout(dst: Path) -> None:
    """A clean copy of the checkout's tracked files in ``dst``."""
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    for f in files:
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / f, dst / f)


def colcon_build(ws: Path) -> Path:
    """``colcon build`` of a clean copy of the tracked files in ``ws``; the install prefix."""
    copy_checkout(ws)
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}")
    proc = subprocess.run(["colcon", "build"], cwd=ws, env=env, capture_output=True, text=True,
                          timeout=600)
    if proc.returncode != 0:
        raise AssertionError(proc.stdout[-3000:] + proc.stderr[-3000:])
    return ws / "install"


class Ros2Shell:
    """Runs command lines as a ROS 2 user does: in bash, with the colcon install sourced and,
    without a ROS 2 install, the wheels' prefix on ``AMENT_PREFIX_PATH`` (README)."""

    def __init__(self, ros2: Path, install: Path):
        self.ros2 = ros2
        self.install = install
        self.domains: set[int] = set()

    def env(self, domain: int, **extra) -> dict:
        env = dict(os.environ)
        env.update({"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                    "PATH": f"{self.ros2.parent}{os.pathsep}{env['PATH']}"})
        env.update({k: str(v) for k, v in extra.items()})
        self.domains.add(domain)
        return env

    def script(self, command: str) -> list[str]:
        """bash -c: source the install (as the README says), then the command as typed."""
        prefix = "" if shutil.which("ros2") else f'export AMENT_PREFIX_PATH="{BIN.parent}"\n'
        setup = f'set +u\n{prefix}source "{self.install / "setup.bash"}"\n'
        return ["bash", "-c", setup + "exec " + command]

    def popen(self, command: str, domain: int, cwd: Path, **extra) -> subprocess.Popen:
        return subprocess.Popen(self.script(command), cwd=cwd, env=self.env(domain, **extra),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)

    def run(self, command: str, domain: int, cwd: Path, timeout: float = 120,
            **extra) -> subprocess.CompletedProcess:
        p = self.popen(command, domain, cwd, **extra)
        try:
            out, _ = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            stop(p)
            out, _ = p.communicate()
            raise AssertionError(f"`{command}` did not finish in {timeout} s:\n{out[-3000:]}")
        return subprocess.CompletedProcess(shlex.split(command), p.returncode, out, "")

    def stop_daemons(self) -> None:
        """`ros2 node list` and friends start a per-domain daemon; stop each one (kill it if it
        does not answer)."""
        for d in sorted(self.domains):
            try:
                subprocess.run(self.script(f"{self.ros2} daemon stop"), env=self.env(d),
                               capture_output=True, timeout=60)
            except subprocess.TimeoutExpired:
                kill_daemon(d)


def kill_daemon(domain: int) -> int:
    """SIGKILL the ros2 daemon of ``domain`` (a hung daemon, spinning and not answering, was seen
    on a loaded machine: then `ros2 node list` waits for it forever); how many were killed."""
    n = 0
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"ros2-daemon" in args and b"--ros-domain-id" in args[:-1] and \
                args[args.index(b"--ros-domain-id") + 1] == str(domain).encode():
            try:
                os.kill(int(pid), signal.SIGKILL)
                n += 1
            except ProcessLookupError:
                pass
    return n


def stop(p: subprocess.Popen, sig=signal.SIGINT, timeout: float = 30) -> int:
    """Send ``sig`` to the process group of ``p`` (as Ctrl-C does), then wait; kill if stuck."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass
    try:
        return p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        return p.wait()


def launched_bags(directory: Path) -> list[Path]:
    """The bag directories ``ros2 launch`` made in ``directory`` by default
    (``drive_ros_bag_YYYY_MM_DD-HH_MM_SS``, as rosbag2 names bags), oldest first."""
    import re

    return sorted(p for p in directory.iterdir() if re.fullmatch(
        r"drive_ros_bag_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d(_\d+)?", p.name))


def launched_bag(directory: Path) -> Path:
    """The one bag directory ``ros2 launch`` made in ``directory`` by default."""
    bags = launched_bags(directory)
    assert len(bags) == 1, sorted(p.name for p in directory.iterdir())
    return bags[0]
