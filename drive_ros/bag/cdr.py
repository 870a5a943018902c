"""Canonical CDR (little endian, XCDR1 as ROS 2 uses it) for the bench's recorded message types.

Why: ``rclpy.serialization.serialize_message`` leaves the alignment padding bytes uninitialized,
so the same message can serialize to different bytes in different processes. Bags must be
byte-identical for the same run (README, determinism), so every stamped bench message is written
in this canonical form: the same field values, zero padding. Readers see no difference.

Layouts (offsets relative to the body after the 4-byte encapsulation header):
``geometry_msgs/Vector3Stamped``: Header (int32 sec, uint32 nanosec, string frame_id), 3 float64.
``sensor_msgs/JointState`` with one joint: Header, string[] name, float64[] position, velocity,
effort. ``std_msgs/Float64``: one float64.
"""
from __future__ import annotations

import functools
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


# Precompiled layouts of the bench's own messages (one joint "rotor"); the general encoder below
# gives the same bytes (tested) and serves other joint names.
_JOINT = struct.Struct("<4siII4sII6s2xI4xdI4xdI4xd")
_SCALAR = struct.Struct("<4sd")
_NUL4 = b"\x00\x00\x00\x00"


@functools.cache
def _vec3_layout(frame_id: str) -> tuple[struct.Struct, bytes]:
    """Vector3Stamped with this frame id: Header (sec, nanosec, string), pad to 8, 3 float64."""
    raw = frame_id.encode() + b"\x00"
    pad = -(12 + len(raw)) % 8
    return struct.Struct(f"<4siII{len(raw)}s{pad}x3d"), raw


@functools.cache
def encoder(kind: str, frame_id: str = "", joint: str = "rotor"):
    """``encode`` for one kind and frame: a function ``(t_ns, values) -> bytes`` (the layout is
    looked up once; one ``struct`` pack per message)."""
    if kind == "vec3":
        pack, raw = _vec3_layout(frame_id)
        pack, n = pack.pack, len(raw)

        def vec3(t_ns: int, values) -> bytes:
            return pack(ENCAPSULATION_LE, t_ns // 1_000_000_000, t_ns % 1_000_000_000, n, raw,
                        *values)
        return vec3
    if not frame_id and joint == "rotor" and kind == "joint":
        pack = _JOINT.pack

        def rotor(t_ns: int, values) -> bytes:
            return pack(ENCAPSULATION_LE, t_ns // 1_000_000_000, t_ns % 1_000_000_000, 1, _NUL4,
                        1, 6, b"rotor\x00", 1, values[0], 1, values[1], 1, values[2])
        return rotor
    if kind == "scalar":
        pack = _SCALAR.pack
        return lambda t_ns, values: pack(ENCAPSULATION_LE, values[0])
    if kind != "joint":
        raise ValueError(f"no canonical CDR for kind {kind!r}")

    def general(t_ns: int, values) -> bytes:
        o = _Out()
        o.header(t_ns, frame_id)
        o.pack("<I", 1)
        o.string(joint)
        for v in values:
            o.doubles([v])
        return o.bytes()
    return general


def fixed_layout(kind: str, frame_id: str = "") -> tuple[bytes, int, tuple[int, int, int]]:
    """The fixed layout of the bench's stamped messages of one kind and frame (``vec3``, or
    ``joint`` with the one joint "rotor"), for bulk encoding: ``(template, stamp, values)``, the
    bytes of ``encode(kind, 0, (0.0, 0.0, 0.0), frame_id)``, the offset of the header's (int32
    sec, uint32 nanosec) and the offsets of the three float64 values. ValueError for others."""
    if kind == "vec3":
        template = encode(kind, 0, (0.0, 0.0, 0.0), frame_id)
        return template, 4, tuple(len(template) - 24 + 8 * i for i in range(3))
    if kind == "joint" and not frame_id:
        return encode(kind, 0, (0.0, 0.0, 0.0)), 4, (44, 60, 76)  # _JOINT's three "d"
    raise ValueError(f"no fixed layout for kind {kind!r} (frame {frame_id!r})")


def encode(kind: str, t_ns: int, values, frame_id: str = "", joint: str = "rotor") -> bytes:
    """CDR bytes of a record ``(t_ns, values)`` of kind ``vec3``, ``joint`` or ``scalar``."""
    return encoder(kind, frame_id, joint)(t_ns, values)


class _In:
    def __init__(self, data: bytes):
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError("not a plain CDR message (bad encapsulation header)")
        self.e = "<" if data[1] == 1 else ">"
        self.data = memoryview(data)[4:]
        self.pos = 0

    def unpack(self, code: str, size: int):
        self.pos += -self.pos % size
        v = struct.unpack_from(self.e + code, self.data, self.pos)[0]
        self.pos += size
        return v

    def string(self) -> str:
        n = self.unpack("I", 4)
        if n == 0 or self.pos + n > len(self.data):
            raise ValueError("bad string length")
        s = bytes(self.data[self.pos:self.pos + n - 1]).decode()
        self.pos += n
        return s

    def doubles(self) -> list[float]:
        n = self.unpack("I", 4)
        if n > (len(self.data) - self.pos) // 8 + 1:
            raise ValueError("bad sequence length")
        return [self.unpack("d", 8) for _ in range(n)]

    def header_ns(self) -> int:
        sec = self.unpack("i", 4)
        nsec = self.unpack("I", 4)
        self.string()
        return sec * 1_000_000_000 + nsec


def decode(kind: str, data: bytes) -> tuple[int, tuple[float, ...]]:
    """``(stamp_ns, values)`` of a CDR message of kind ``vec3``, ``joint`` (first joint; effort 0
    when absent) or ``scalar`` (stamp 0). Raises ValueError on malformed data."""
    if data[:4] == ENCAPSULATION_LE:  # fast path: the bench's own layouts
        if kind == "vec3" and len(data) >= 44:
            sec, nsec, n = _HEAD.unpack_from(data, 4)
            end = 16 + n + (-(12 + n) % 8)
            if len(data) == end + 24 and data[15 + n] == 0:
                return sec * 1_000_000_000 + nsec, _XYZ.unpack_from(data, end)
        if kind == "joint" and len(data) == _JOINT.size and data[12:16] == b"\x01\x00\x00\x00":
            f = _JOINT.unpack(data)
            if f[5] == 1 and f[8] == f[10] == f[12] == 1:
                return f[1] * 1_000_000_000 + f[2], (f[9], f[11], f[13])
    try:
        r = _In(data)
        if kind == "vec3":
            t = r.header_ns()
            return t, (r.unpack("d", 8), r.unpack("d", 8), r.unpack("d", 8))
        if kind == "joint":
            t = r.header_ns()
            for _ in range(r.unpack("I", 4)):
                r.string()
            pos, vel, eff = r.doubles(), r.doubles(), r.doubles()
            if not pos or not vel:
                raise ValueError("JointState needs position and velocity of one joint")
            return t, (pos[0], vel[0], eff[0] if eff else 0.0)
        if kind == "scalar":
            return 0, (r.unpack("d", 8),)
    except struct.error as exc:
        raise ValueError(f"truncated {kind} message: {exc}") from None
    raise ValueError(f"no canonical CDR for kind {kind!r}")


_HEAD = struct.Struct("<iII")
_XYZ = struct.Struct("<3d")


def stamp_ns(data: bytes) -> int:
    """Header stamp (ns) of a little-endian CDR message that starts with std_msgs/Header."""
    if len(data) < 16 or data[:4] != ENCAPSULATION_LE:
        raise ValueError("not a little-endian CDR message with a header")
    sec, nsec, _ = _HEAD.unpack_from(data, 4)
    if nsec >= 1_000_000_000:
        raise ValueError(f"bad header stamp: nanosec {nsec}")
    return sec * 1_000_000_000 + nsec


TYPE_NAMES = {"vec3": "geometry_msgs/msg/Vector3Stamped", "joint": "sensor_msgs/msg/JointState",
              "scalar": "std_msgs/msg/Float64", "status": "diagnostic_msgs/msg/DiagnosticArray"}
