"""Shared helpers: run the CLI as a user would, in an isolated DDS domain."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "config" / "scenarios"
CLI = [sys.executable, "-m", "drive_ros.cli"]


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
