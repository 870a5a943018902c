"""Issue 22, item 6: packaging hygiene.

The dependencies are declared where pip reads them (every third-party import of the package,
and nothing it does not need), requirements.txt pins exactly those, package.xml names them by
their rosdep keys, the Apache-2.0 LICENSE is there, no text cites a document outside the
repository, and ``pip install .`` in a fresh venv gives a ``drive-ros`` that runs the demo."""
from __future__ import annotations

import ast
import hashlib
import importlib.metadata as md
import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from conftest import REPO, run_cli
from drive_ros.bag.reader import bag_info
from ros2cli import copy_checkout

# declared without a direct import: rclpy loads the middleware, dask's TLS needs cryptography
NOT_IMPORTED = {"ros-rmw-fastrtps-cpp", "cryptography"}
TEST_ONLY = {"pytest", "rosbags", "hypothesis", "mcap-ros2-support", "psutil"}
# the SHA-256 of the Apache License 2.0 text as the Apache Software Foundation publishes it
APACHE_2_SHA256 = "cfc7749b96f63bd31c3c42b5c471bf756814053e847c10f3eb003417bc523d30"


def _declared() -> dict[str, Requirement]:
    reqs = [Requirement(r) for r in md.requires("drive_ros") or []]
    return {canonicalize_name(r.name): r for r in reqs if not r.marker}


def _imports() -> set[str]:
    """Top-level names of the absolute imports in drive_ros/ that are not the standard library."""
    names = set()
    for path in (REPO / "drive_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"drive_ros", "__future__"}


def test_every_import_is_declared_and_every_declaration_is_needed():
    providers = {n: {canonicalize_name(d) for d in ds}
                 for n, ds in md.packages_distributions().items()}
    declared = set(_declared())
    missing = {n for n in _imports() if not providers[n] & declared}
    assert missing == set(), "imported, not in setup.py install_requires"
    imported = set().union(*(providers[n] for n in _imports()))
    assert declared - imported - NOT_IMPORTED == set(), "declared, never imported"
    assert NOT_IMPORTED <= declared


def _pins(name: str) -> dict[str, list[str]]:
    pins: dict[str, list[str]] = {}
    for line in (REPO / name).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line and not line.startswith("-r"):
            r = Requirement(line)
            pins.setdefault(canonicalize_name(r.name), []).append(str(r.specifier))
    return pins


def test_requirements_pin_exactly_what_setup_declares():
    declared, pins = _declared(), _pins("requirements.txt")
    assert set(pins) == set(declared)
    for name, specs in pins.items():
        for spec in specs:
            assert spec.startswith("=="), (name, spec)
            assert declared[name].specifier.contains(spec[2:]), (name, spec, declared[name])
    extras = {canonicalize_name(Requirement(r).name) for r in md.requires("drive_ros")
              if "extra ==" in r}
    assert extras == TEST_ONLY and TEST_ONLY <= set(_pins("requirements-test.txt"))


def test_package_xml_names_every_dependency_and_what_the_package_is():
    root = ET.parse(REPO / "package.xml").getroot()
    keys = {e.text for e in root.findall("exec_depend")}
    for name in _declared():
        if name.startswith("ros-"):
            key = name[4:].replace("-", "_")
            assert key in keys, name
        else:
            key = "python3-" + {"pyyaml": "yaml"}.get(name, name)
            assert key in keys or f"{key}-pip" in keys, name
    test_keys = {e.text for e in root.findall("test_depend")}
    assert "python3-mcap-ros2-support-pip" in test_keys and "python3-psutil" in test_keys
    text = " ".join(root.findtext("description").split())
    for what in ("PMSM", "induction machine", "SynRM", "deadbeat", "MPC", "finite-control-set",
                 "efficiency", "speed PI", "rosbag2"):
        assert what in text, what
    assert root.findtext("license") == md.metadata("drive_ros")["License"] == "Apache-2.0"


def test_the_license_is_the_apache_2_text():
    assert hashlib.sha256((REPO / "LICENSE").read_bytes()).hexdigest() == APACHE_2_SHA256


def test_no_text_cites_a_document_outside_the_repository():
    cited = re.compile("|".join((r"\bDESIGN\b", "ROS_" + "NOTES", "SEED_" + "NOTES",
                                 r"\.\./" + "shared")))
    files = [REPO / "README.md", *(p for d in ("drive_ros", "docs", "test")
                                   for p in (REPO / d).rglob("*") if p.suffix in (".py", ".md"))]
    hits = [f"{p.relative_to(REPO)}:{i}" for p in files
            for i, line in enumerate(p.read_text().splitlines(), 1) if cited.search(line)]
    assert hits == []


def _clean_env(**extra) -> dict:
    """No trace of the test's venv (the ROS wheels' bootstrap variables, paths)."""
    keep = {k: os.environ[k] for k in ("HOME", "LANG", "TMPDIR") if k in os.environ}
    return {**keep, "PATH": "/usr/local/bin:/usr/bin:/bin", **extra}


def test_pip_install_in_a_fresh_venv_gives_a_working_drive_ros(tmp_path):
    """A copy of the checkout, ``pip install .`` into a venv without system site packages (pip
    may use its cache), then ``drive-ros run demo --in-process`` and ``drive-ros info``, run
    away from the checkout: a complete bag with the topics and counts of this venv's run (not
    the bytes: pip takes the newest versions the ranges allow, not requirements.txt's)."""
    src, venv, work = tmp_path / "src", tmp_path / "venv", tmp_path / "work"
    copy_checkout(src)
    work.mkdir()
    subprocess.run([sys.executable, "-m", "venv", venv], check=True, env=_clean_env(),
                   timeout=300)
    assert "include-system-site-packages = false" in (venv / "pyvenv.cfg").read_text()
    pip = subprocess.run([venv / "bin" / "python", "-m", "pip", "install", "-q", src],
                         capture_output=True, text=True, env=_clean_env(), timeout=1800)
    assert pip.returncode == 0, pip.stdout[-3000:] + pip.stderr[-3000:]
    drive_ros = venv / "bin" / "drive-ros"
    run = subprocess.run([drive_ros, "run", "demo", "--in-process", "--out", work / "demo"],
                         capture_output=True, text=True, env=_clean_env(), cwd=work,
                         timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    info = subprocess.run([drive_ros, "info", "--json", work / "demo" / "bag"],
                          capture_output=True, text=True, env=_clean_env(), cwd=work,
                          timeout=300)
    assert info.returncode == 0, info.stderr
    where = subprocess.run([venv / "bin" / "python", "-c", "import drive_ros; "
                            "print(drive_ros.__file__)"], capture_output=True, text=True,
                           env=_clean_env(), cwd=work, timeout=300, check=True)
    assert where.stdout.startswith(str(venv))
    run_cli("run", "demo", "--in-process", "--out", tmp_path / "here")
    fresh, here = json.loads(info.stdout), bag_info(tmp_path / "here" / "bag")
    assert fresh["complete"] and not fresh["problems"]
    assert fresh["topics"] == here["topics"] and fresh["message_count"] > 0
