"""All bench nodes of a scenario in one process, one executor (the single-process graph).

Messages still go through DDS, exactly as between processes; only the process boundary is gone.
Takes the same ROS arguments as the individual nodes.
"""
from __future__ import annotations

import sys

from rclpy.utilities import remove_ros_args

from .base import node_main
from .controller import ControllerNode
from .current_sensor import CurrentSensorNode
from .plant import PlantNode
from .recorder import RecorderNode
from .reference_generator import ReferenceGeneratorNode
from .speed_pi import SpeedPINode

NODE_CLASSES = {"plant": PlantNode, "current_sensor": CurrentSensorNode,
                "reference_generator": ReferenceGeneratorNode, "controller": ControllerNode,
                "speed_pi": SpeedPINode, "recorder": RecorderNode}


def main(args=None) -> None:
    """``python -m drive_ros.nodes.graph ROLE [ROLE ...] --ros-args ...``"""
    args = sys.argv if args is None else args
    roles = remove_ros_args(args)[1:]
    unknown = [r for r in roles if r not in NODE_CLASSES]
    if not roles or unknown:
        print(f"usage: graph ROLE... (roles: {', '.join(NODE_CLASSES)}); unknown: {unknown}",
              file=sys.stderr)
        raise SystemExit(2)
    node_main([NODE_CLASSES[r] for r in roles], args)


if __name__ == "__main__":
    main()
