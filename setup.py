"""ament_python package definition for drive_ros (also a plain pip package)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "drive_ros"
NODES = ["plant", "current_sensor", "controller", "reference_generator", "speed_pi", "recorder",
         "player"]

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
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest", "rosbags", "hypothesis"]},
    zip_safe=True,
    maintainer="drive_ros developers",
    maintainer_email="drive_ros@example.org",
    description="Electrical drive test bench emulation as ROS 2 nodes in lockstep simulated time",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{n} = {PACKAGE}.nodes.{n}:main" for n in NODES]
        + ["drive-ros = drive_ros.cli:main"],
    },
)
