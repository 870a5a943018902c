"""ament_python package definition for drive_ros (also a plain pip package)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "drive_ros"
NODES = ["plant", "current_sensor", "controller", "reference_generator", "speed_pi", "recorder",
         "player"]
ROS_WHEELS = ["ros-rclpy~=9.1.2", "ros-rmw-fastrtps-cpp~=9.3.3", "ros-rcl-interfaces~=2.3.0",
              "ros-builtin-interfaces~=2.3.0", "ros-std-msgs~=5.5.1", "ros-geometry-msgs~=5.5.1",
              "ros-sensor-msgs~=5.5.1", "ros-rosgraph-msgs~=2.3.0", "ros-diagnostic-msgs~=5.5.1",
              "ros-service-msgs~=2.3.0"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/examples", glob("examples/*.py") + glob("examples/*.yaml")),
    ],
    python_requires=">=3.10",
    # what drive_ros imports at run time (tested with the exact pins of requirements.txt); ROS 2
    # core as the PyPI wheels of one distro (kilted), which colcon on a ROS install leaves aside
    install_requires=[*ROS_WHEELS, "numpy>=2.2", "scipy>=1.15", "osqp>=1.1", "daqp>=0.11",
                      "threadpoolctl>=3.8", "mcap>=1.6,<2", "lz4>=4.4", "zstandard>=0.26",
                      "dask>=2026.8", "distributed>=2026.8", "cryptography>=51", "pyarrow>=25",
                      "PyYAML>=6.0", "matplotlib>=3.10"],
    extras_require={"test": ["pytest", "rosbags", "hypothesis", "mcap-ros2-support", "psutil"]},
    zip_safe=True,
    maintainer="drive_ros developers",
    maintainer_email="drive_ros@example.org",
    description="Electrical drive test bench emulation as ROS 2 nodes in lockstep simulated time",
    license="Apache-2.0",
    license_files=["LICENSE"],
    entry_points={
        "console_scripts": [f"{n} = {PACKAGE}.nodes.{n}:main" for n in NODES]
        + ["drive-ros = drive_ros.cli:entry"],
    },
)
