"""The package builds with colcon (ament_python) and its installed executables run a graph,
as `ros2 run drive_ros <node>` would start them on a ROS 2 install."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from drive_ros.bag.reader import read_signals
from drive_ros.launcher import DomainLease

def test_colcon_installs_one_executable_per_node_and_the_data(colcon_install):
    lib = colcon_install / "drive_ros" / "lib" / "drive_ros"
    for exe in ("plant", "current_sensor", "controller", "speed_pi", "recorder", "drive-ros"):
        assert os.access(lib / exe, os.X_OK), exe
    share = colcon_install / "drive_ros" / "share" / "drive_ros"
    assert (share / "package.xml").exists()
    assert (share / "config" / "scenarios" / "demo.yaml").exists()
    assert (share / "launch" / "bench.launch.py").exists()
    assert (share / "examples" / "external_controller.py").exists()  # the start line names it
    assert (colcon_install / "drive_ros" / "share" / "ament_index" / "resource_index" /
            "packages" / "drive_ros").exists()
    # with the workspace sourced, the installed package (not the source tree) is used
    code = "import drive_ros.paths as p; print(p.__file__); print(p.config_dir())"
    proc = subprocess.run(["bash", "-c", f'source "{colcon_install / "setup.bash"}" && '
                                         f'"{sys.executable}" -c "{code}"'],
                          capture_output=True, text=True, timeout=60, cwd="/")
    module, config = proc.stdout.split()
    assert module.startswith(str(colcon_install)) and config == str(share / "config")


def test_installed_node_executables_run_the_demo_graph(colcon_install, tmp_path):
    """Each node started from install/drive_ros/lib/drive_ros (what `ros2 run` execs), with the
    package's own demo scenario found through the ament index, records a bag."""
    lib = colcon_install / "drive_ros" / "lib" / "drive_ros"
    lease = DomainLease()
    bag = tmp_path / "bag"
    args = ["--ros-args", "-p", 'overrides:=["duration=0.002"]', "-p", "use_sim_time:=true",
            "-p", f"bag_dir:={bag}"]
    setup = colcon_install / "setup.bash"
    try:
        procs = [subprocess.Popen(
            ["bash", "-c", f'source "{setup}" && exec "{lib / role}" "$@"', role, *args],
            env=dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
                     ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for role in ("plant", "current_sensor", "controller", "recorder")]
        outs = [p.communicate(timeout=120)[0] for p in procs]
    finally:
        lease.release()
    assert [p.returncode for p in procs] == [0, 0, 0, 0], "\n".join(outs)[-4000:]
    sig = read_signals(bag)
    np.testing.assert_array_equal(sig["i_s_abc"]["t"], np.arange(32) * 62_500)


def test_installed_node_rejects_a_bad_scenario_with_exit_2(colcon_install, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("inverter: {limit: square}\n")
    lib = colcon_install / "drive_ros" / "lib" / "drive_ros"
    proc = subprocess.run(
        ["bash", "-c", f'source "{colcon_install / "setup.bash"}" && exec "{lib / "plant"}" "$@"',
         "plant", "--ros-args", "-p", f"scenario_file:={bad}"],
        capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "inverter.limit" in proc.stderr
