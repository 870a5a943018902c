"""Message types and QoS of the bench topics.

Only standard message types are used (every ROS tool works with them unchanged). Loop data
is published and received as canonical CDR bytes (``drive_ros.bag.cdr``): no Python message
objects on the hot path, and the bytes on the wire are exactly the bytes in the bag.
"""
from __future__ import annotations

import struct

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from drive_ros.bag.cdr import ENCAPSULATION_LE
from drive_ros.core.topics import DATA_DEPTH

MSG_TYPES = {"vec3": Vector3Stamped, "joint": JointState, "scalar": Float64,
             "status": DiagnosticArray}
# Loop data: reliable, keep-last deep enough that a lagging recorder loses nothing.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DATA_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# External references, compatible with what `ros2 topic pub` offers (reliable, volatile); deep,
# so that a burst is taken in whole (beyond the depth the newest are kept, the others counted).
REF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Graph control (ready / end markers): late joiners still see them.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp(t_ns: int) -> Time:
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


_CLOCK = struct.Struct("<4siI")


def clock_cdr(t_ns: int) -> bytes:
    """A rosgraph_msgs/Clock of ``t_ns`` as CDR bytes, the bytes rclpy would serialize (published
    raw: no message objects per period)."""
    return _CLOCK.pack(ENCAPSULATION_LE, t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def status_msg(t_ns: int, name: str, values: dict, level: int = 0, message: str = ""):
    """A DiagnosticArray with one status ``name`` carrying ``values`` as key/value strings."""
    s = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                         values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    m = DiagnosticArray(status=[s])
    m.header.stamp = stamp(t_ns)
    return m
