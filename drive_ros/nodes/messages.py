"""Conversion between core records ``(topic, stamp_ns, values)`` and standard ROS messages, and QoS.

Only standard message types are used (DESIGN: every ROS tool works with them unchanged).
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

MSG_TYPES = {"vec3": Vector3Stamped, "joint": JointState, "scalar": Float64,
             "status": DiagnosticArray}
TYPE_NAMES = {"vec3": "geometry_msgs/msg/Vector3Stamped", "joint": "sensor_msgs/msg/JointState",
              "scalar": "std_msgs/msg/Float64", "status": "diagnostic_msgs/msg/DiagnosticArray"}
JOINT = "rotor"

# Loop data: reliable, keep-last deep enough that a lagging recorder loses nothing.
DATA_DEPTH = 1000
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DATA_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# External references, as `ros2 topic pub` offers them (reliable, volatile, depth 10).
REF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Graph control (ready / end markers): late joiners still see them.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp(t_ns: int) -> Time:
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def stamp_ns(t: Time) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def to_msg(kind: str, t_ns: int, values):
    """Build the message of a record."""
    if kind == "vec3":
        m = Vector3Stamped()
        m.header.stamp = stamp(t_ns)
        m.vector.x, m.vector.y, m.vector.z = values
        return m
    if kind == "joint":
        m = JointState()
        m.header.stamp = stamp(t_ns)
        m.name = [JOINT]
        m.position, m.velocity, m.effort = [values[0]], [values[1]], [values[2]]
        return m
    if kind == "scalar":
        return Float64(data=values[0])
    raise ValueError(kind)


def from_msg(kind: str, msg) -> tuple[int, tuple[float, ...]]:
    """(stamp_ns, values) of a stamped message; raises ValueError on a malformed one."""
    if kind == "vec3":
        v = msg.vector
        return stamp_ns(msg.header.stamp), (v.x, v.y, v.z)
    if kind == "joint":
        if len(msg.position) < 1 or len(msg.velocity) < 1:
            raise ValueError("JointState needs position and velocity of one joint")
        effort = msg.effort[0] if len(msg.effort) else 0.0
        return stamp_ns(msg.header.stamp), (msg.position[0], msg.velocity[0], effort)
    raise ValueError(kind)


def status_msg(t_ns: int, name: str, values: dict, level: int = 0, message: str = ""):
    """A DiagnosticArray with one status ``name`` carrying ``values`` as key/value strings."""
    s = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                         values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    m = DiagnosticArray(status=[s])
    m.header.stamp = stamp(t_ns)
    return m
