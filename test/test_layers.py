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
