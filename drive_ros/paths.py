"""Where the package's data lives (source tree, pip install, or a colcon/ROS install)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from drive_ros.core.scenario import NAME

PACKAGE = "drive_ros"


def config_dir() -> Path:
    """The ``config/`` directory: the source checkout's, else ``<prefix>/share/drive_ros/config``
    of the first install prefix (``AMENT_PREFIX_PATH`` entries, then this Python's prefix)."""
    root = Path(__file__).resolve().parents[1]
    if (root / "package.xml").is_file() and (root / "config").is_dir():
        return root / "config"
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) + [sys.prefix]
    for prefix in filter(None, prefixes):
        candidate = Path(prefix) / "share" / PACKAGE / "config"
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError("drive_ros config directory not found")


def scenario(name_or_path: str) -> Path:
    """A scenario by path, or by name in ``config/scenarios`` (``demo`` -> ``demo.yaml``).

    Only a plain name (:data:`drive_ros.core.scenario.NAME`: no path separator, no ``..``) that
    is not a file here is looked up by name; anything else is a path as given."""
    p = Path(name_or_path)
    if (p.suffix in (".yaml", ".yml") or os.path.lexists(name_or_path)
            or not NAME.fullmatch(name_or_path) or ".." in name_or_path):
        return p
    return config_dir() / "scenarios" / f"{name_or_path}.yaml"
