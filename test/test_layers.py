"""Layering (README): drive_ros.core never imports rclpy, neither directly nor through others."""
from __future__ import annotations

import pkgutil
import re
import subprocess
import sys

from conftest import REPO

import drive_ros.core


def test_core_sources_do_not_import_rclpy():
    offenders = [str(p.relative_to(REPO)) for p in (REPO / "drive_ros" / "core").rglob("*.py")
                 if re.search(r"^\s*(import|from)\s+(rclpy|rosidl|std_msgs|geometry_msgs)",
                              p.read_text(), re.M)]
    assert offenders == []


def test_importing_all_of_core_loads_no_ros_module():
    mods = [m.name for m in pkgutil.walk_packages(drive_ros.core.__path__, "drive_ros.core.")]
    code = (f"import sys\nfor m in {mods!r}: __import__(m)\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'std_msgs', 'geometry_msgs', 'sensor_msgs', 'rosidl_parser')]\n"
            "print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert len(mods) >= 10


def test_readme_topic_table_lists_every_topic():
    """The README's topic table stays true to drive_ros.core.topics."""
    from drive_ros.core import scenario
    from drive_ros.core.topics import topic_table

    readme = (REPO / "README.md").read_text()
    for name, extra in (("speed_step_pi", []), ("fig2_8a_pi_nominal", ["controller.type=deadbeat"]),
                        ("fig2_8a_pi_nominal", ["controller.type=mpc"]),
                        ("fig4_16a_im_conv_torque_step_0rpm", []),
                        ("fig6_5a_im_dynamic_torque_step_1_0Nm", []),
                        ("figE_1_fcs_runup_10A_q1_0", [])):
        sc = scenario.load(REPO / "config" / "scenarios" / f"{name}.yaml", extra)
        for t in topic_table(sc):
            assert f"| `{t.name}` |" in readme, t.name


# The README's layer order ("Imports go one way"): a module imports only modules of earlier
# layers, and of its own package (core, bag, nodes).
LAYERS = (("_threads", "_exit", "forkserver"), ("core", "drive_ros"),
          ("bag", "paths", "plot", "engine"), ("launcher",), ("nodes",), ("service",),
          ("api", "report", "regress", "soak", "efficiency_figures"), ("sweep",),
          ("cli", "benchmark"))


def _unit(module: str) -> str:
    """The layer unit of a module: ``drive_ros.core.x`` -> ``core``, ``drive_ros`` itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _imports(path, module: str):
    """Every drive_ros module ``path`` imports, at module level or in a function: (line, name)."""
    import ast

    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            # "from drive_ros import api" imports drive_ros.api
            names = [f"{base}.{a.name}" for a in node.names] if base == "drive_ros" else [base]
        else:
            continue
        for name in names:
            if name.split(".")[0] == "drive_ros":
                yield node.lineno, name


def _modules():
    root = REPO / "drive_ros"
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(REPO).with_suffix("").parts
        yield path, ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_every_import_follows_the_readme_layer_order():
    rank = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}
    unplaced = sorted({_unit(m) for _, m in _modules()} - set(rank))
    assert unplaced == [], f"modules without a layer in the README: {unplaced}"
    wrong = []
    for path, module in _modules():
        me = _unit(module)
        for line, name in _imports(path, module):
            other = _unit(name)
            if other != me and rank[other] >= rank[me]:
                wrong.append(f"{path.relative_to(REPO)}:{line} ({me}, layer {rank[me] + 1}) "
                             f"imports {name} ({other}, layer {rank[other] + 1})")
    assert wrong == []


def test_the_layer_check_reads_function_local_and_relative_imports(tmp_path):
    """The checker sees an import inside a function, and a relative one, as it must."""
    p = tmp_path / "x.py"
    p.write_text("from .bench import y\n\ndef f():\n    from drive_ros import cli\n")
    assert list(_imports(p, "drive_ros.core.x")) == [(1, "drive_ros.core.bench"),
                                                      (4, "drive_ros.cli")]


def test_the_readme_states_this_layer_order():
    readme = " ".join((REPO / "README.md").read_text().split())
    listed = "; ".join(f"{i}. " + ", ".join(f"`{u}`" for u in layer)
                       for i, layer in enumerate(LAYERS, 1))
    assert f"Imports go one way, in these layers: {listed}." in readme
