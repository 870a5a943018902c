"""Canonical CDR of the bench messages: what the nodes publish is what rclpy, rosbags and the
bag writer's general canonicalizer produce (so the bag can store it unchanged)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from drive_ros.bag.cdr import TYPE_NAMES, decode, encode, stamp_ns
from drive_ros.bag.schemas import canonical_cdr

MSGS = {"vec3": Vector3Stamped, "joint": JointState, "scalar": Float64}
rng = np.random.default_rng(3)
CASES = [(kind, int(t), tuple(float(v) for v in rng.normal(size=3)[: 1 if kind == "scalar" else 3]))
         for kind in ("vec3", "joint", "scalar") for t in (0, 62_500, 1_999_999_999_937_500)]


@pytest.mark.parametrize("kind, t_ns, values", CASES)
def test_encode_is_canonical_and_rclpy_reads_it(kind, t_ns, values):
    data = encode(kind, t_ns, values)
    assert canonical_cdr(TYPE_NAMES[kind], data) == data
    msg = deserialize_message(data, MSGS[kind])
    if kind == "vec3":
        assert (msg.vector.x, msg.vector.y, msg.vector.z) == values
    elif kind == "joint":
        assert (msg.position[0], msg.velocity[0], msg.effort[0]) == values
        assert list(msg.name) == ["rotor"]
    else:
        assert msg.data == values[0]
    if kind != "scalar":
        assert stamp_ns(data) == t_ns
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t_ns
    assert decode(kind, data) == ((0 if kind == "scalar" else t_ns), values)


def test_decode_rejects_malformed_data():
    good = encode("vec3", 5, (1.0, 2.0, 3.0))
    for bad in (b"", good[:10], b"\x07\x07" + good[2:], good[:4] + b"\xff" * 12):
        with pytest.raises(ValueError):
            decode("vec3", bad)


def test_nan_and_inf_survive():
    t, v = decode("scalar", encode("scalar", 0, (math.nan,)))
    assert math.isnan(v[0])
    assert decode("vec3", encode("vec3", 1, (math.inf, -math.inf, 0.0)))[1][:2] == (math.inf,
                                                                                     -math.inf)


@pytest.mark.parametrize("kind", ["vec3", "joint"])
def test_fast_layout_equals_the_general_encoder_and_other_frames_decode(kind):
    values = (1.5, -2.25, 3.0)
    fast = encode(kind, 123_456_789_012, values)
    general = encode(kind, 123_456_789_012, values, frame_id="x")  # general path
    assert decode(kind, general) == decode(kind, fast) == (123_456_789_012, values)
    assert canonical_cdr(TYPE_NAMES[kind], general) == general
