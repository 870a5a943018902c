"""Canonical CDR (little endian, XCDR1 as ROS 2 uses it) for the bench's recorded message types.

Why: ``rclpy.serialization.serialize_message`` leaves the alignment padding bytes uninitialized,
so the same message can serialize to different bytes in different processes. Bags must be
byte-identical for the same run (DESIGN, determinism), so every stamped bench message is written
in this canonical form: the same field values, zero padding. Readers see no difference.

Layouts (offsets relative to the body after the 4-byte encapsulation header):
``geometry_msgs/Vector3Stamped``: Header (int32 sec, uint32 nanosec, string frame_id), 3 float64.
``sensor_msgs/JointState`` with one joint: Header, string[] name, float64[] position, velocity,
effort. ``std_msgs/Float64``: one float64.
"""
from __future__ import annotations

import struct

ENCAPSULATION_LE = b"\x00\x01\x00\x00"


class _Out:
    def __init__(self):
        self.body = bytearray()

    def align(self, n: int) -> None:
        self.body += b"\x00" * (-len(self.body) % n)

    def pack(self, fmt: str, *values) -> None:
        self.align(struct.calcsize(fmt[1]) if len(fmt) > 1 else 1)
        self.body += struct.pack(fmt, *values)

    def string(self, s: str) -> None:
        raw = s.encode() + b"\x00"
        self.pack("<I", len(raw))
        self.body += raw

    def header(self, t_ns: int, frame_id: str) -> None:
        self.pack("<i", t_ns // 1_000_000_000)
        self.pack("<I", t_ns % 1_000_000_000)
        self.string(frame_id)

    def doubles(self, values) -> None:
        self.pack("<I", len(values))
        if values:
            self.align(8)
            self.body += struct.pack(f"<{len(values)}d", *values)

    def bytes(self) -> bytes:
        return ENCAPSULATION_LE + bytes(self.body)


def encode(kind: str, t_ns: int, values, frame_id: str = "", joint: str = "rotor") -> bytes:
    """CDR bytes of a record ``(t_ns, values)`` of kind ``vec3``, ``joint`` or ``scalar``."""
    o = _Out()
    if kind == "vec3":
        o.header(t_ns, frame_id)
        o.align(8)
        o.body += struct.pack("<3d", *values)
    elif kind == "joint":
        o.header(t_ns, frame_id)
        o.pack("<I", 1)
        o.string(joint)
        for v in values:
            o.doubles([v])
    elif kind == "scalar":
        o.body += struct.pack("<d", values[0])
    else:
        raise ValueError(f"no canonical CDR for kind {kind!r}")
    return o.bytes()
