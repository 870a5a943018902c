"""Where the package's data lives (source tree, pip install, or a colcon/ROS install), and
which output directory a live drive-ros process holds (:func:`output_holder`)."""
from __future__ import annotations

import fcntl
import os
import re
import sys
from pathlib import Path

from drive_ros.core.scenario import NAME

PACKAGE = "drive_ros"
OUTPUT_MARKER = ".drive-ros-output"  # in every output directory drive-ros made (see --force)


def config_dir() -> Path:
    """The ``config/`` directory: the source checkout's, else ``<prefix>/share/drive_ros/config``
    of the first install prefix (``AMENT_PREFIX_PATH`` entries, then this Python's prefix)."""
    return data_dir("config")


def example(name: str) -> Path:
    """An example of ``examples/`` (``external_controller.py``), found as :func:`config_dir`:
    the source checkout's, else the installed ``share/drive_ros/examples`` (colcon build)."""
    return data_dir("examples") / name


def data_dir(sub: str) -> Path:
    """The package's data directory ``sub`` (``config``, ``examples``): see :func:`config_dir`."""
    root = Path(__file__).resolve().parents[1]
    if (root / "package.xml").is_file() and (root / sub).is_dir():
        return root / sub
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) + [sys.prefix]
    for prefix in filter(None, prefixes):
        candidate = Path(prefix) / "share" / PACKAGE / sub
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"drive_ros {sub} directory not found")


def scenario(name_or_path: str) -> Path:
    """A scenario by path, or by name in ``config/scenarios`` (``demo`` -> ``demo.yaml``).

    Only a plain name (:data:`drive_ros.core.scenario.NAME`: no path separator, no ``..``) that
    is not a file here is looked up by name; anything else is a path as given."""
    p = Path(name_or_path)
    if (p.suffix in (".yaml", ".yml") or os.path.lexists(name_or_path)
            or not NAME.fullmatch(name_or_path) or ".." in name_or_path):
        return p
    return config_dir() / "scenarios" / f"{name_or_path}.yaml"


def output_holder(out: Path) -> str | None:
    """Who holds ``out`` (a live process that writes there has its OUTPUT_MARKER locked):
    ``pid N``, or None if no one does."""
    try:
        fd = os.open(out / OUTPUT_MARKER, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return None
    except BlockingIOError:
        found = re.search(r"\bpid (\d+)", os.read(fd, 4096).decode(errors="replace"))
        return f"pid {found.group(1)}" if found else "another process"
    finally:
        os.close(fd)
