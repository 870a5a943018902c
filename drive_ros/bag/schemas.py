"""Message definitions, type hashes, QoS strings (as rosbag2 kilted records them), canonical CDR.

The ``ros2msg`` schema of a type is built like rosbag2's ``LocalMessageDefinitionSource``: the
``.msg`` text of the type, then every dependency (depth-first, each once, in sorted order per
file) as ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n" + text``. Dependency names are written as they
appear in the ``.msg`` files (``std_msgs/Header``, not ``std_msgs/msg/Header``), like rosbag2.

``canonical_cdr`` exists because Fast CDR (used by ``rclpy.serialization.serialize_message`` and
by Fast DDS) leaves alignment padding bytes uninitialized, and ``serialize_message`` returns
the *estimated* size, which exceeds the real one (e.g. by 4 bytes per empty float64 sequence).
Equal messages thus give different bytes, and some readers (``rosbags``) reject the extra tail.
"""
from __future__ import annotations

import functools
import json
import os
import re
import struct
import sys
from pathlib import Path

import yaml

__all__ = ["msg_definition", "type_hash", "qos_profile_yaml", "canonical_cdr"]

# Field types in .msg text ("foo_msgs/Bar" in "foo_msgs/Bar[] bar"), same regex as rosbag2.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8",
    "int16", "uint16", "int32", "uint32", "int64", "uint64", "string",
})
_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")
_DELIMITER = "=" * 80 + "\n"

# rmw's RMW_DURATION_INFINITE as rosbag2 writes it ({sec, nsec}).
_INFINITE = (9223372036, 854775807)
_QOS_CHOICES = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
}


def _split(type_name: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into (package, namespace, type)."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f"invalid message type name {type_name!r} (expected 'pkg/msg/Type')")
    pkg, namespace, name = match.groups()
    return pkg, namespace or "msg", name


def _search_dirs(pkg: str, namespace: str) -> list[Path]:
    """Interface directories to search: ``sys.prefix/share`` first, then AMENT_PREFIX_PATH."""
    ament = os.environ.get("AMENT_PREFIX_PATH", "")
    prefixes = [sys.prefix] + [p for p in ament.split(os.pathsep) if p]
    return [Path(prefix, "share", pkg, namespace) for prefix in prefixes]


@functools.cache
def _interface_file(type_name: str, suffix: str) -> Path:
    """Path of the ``.msg``/``.json`` file of a type; LookupError naming the places searched."""
    pkg, namespace, name = _split(type_name)
    dirs = _search_dirs(pkg, namespace)
    for directory in dirs:
        path = directory / f"{name}{suffix}"
        if path.is_file():
            return path
    raise LookupError(
        f"message type {type_name!r}: no {name}{suffix} in " + ", ".join(str(d) for d in dirs))


@functools.cache
def _msg_text(type_name: str) -> tuple[str, tuple[str, ...]]:
    """The ``.msg`` text of a type and its dependency names (sorted, as rosbag2's std::set)."""
    text = _interface_file(type_name, ".msg").read_text(encoding="utf-8")
    pkg = _split(type_name)[0]
    deps = set()
    for field_type in _FIELD_TYPE.findall(text):
        if field_type not in _PRIMITIVES:
            deps.add(field_type if "/" in field_type else f"{pkg}/{field_type}")
    return text, tuple(sorted(deps))


@functools.cache
def msg_definition(type_name: str) -> str:
    """Complete ``ros2msg`` definition of a message type, as rosbag2 stores it as MCAP schema.

    Parameters
    ----------
    type_name : str
        Type such as ``'geometry_msgs/msg/Vector3Stamped'``.

    Returns
    -------
    str
        The type's ``.msg`` text followed by each dependency's delimited text.

    Raises
    ------
    LookupError
        If the ``.msg`` file of the type or of a dependency is not installed.
    """
    seen: set[str] = set()

    def append(name: str) -> str:
        text, deps = _msg_text(name)
        parts = [text]
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                parts.append(f"\n{_DELIMITER}MSG: {dep}\n{append(dep)}")
        return "".join(parts)

    return append(type_name)


@functools.cache
def type_hash(type_name: str) -> str:
    """RIHS01 type description hash of a message type, from the ``.json`` next to its ``.msg``.

    Parameters
    ----------
    type_name : str
        Type such as ``'std_msgs/msg/Float64'``.

    Returns
    -------
    str
        ``'RIHS01_<64 hex digits>'``.
    """
    pkg, namespace, name = _split(type_name)
    full_name = f"{pkg}/{namespace}/{name}"
    data = json.loads(_interface_file(type_name, ".json").read_text(encoding="utf-8"))
    for entry in data["type_hashes"]:
        if entry["type_name"] == full_name:
            return entry["hash_string"]
    raise LookupError(f"message type {type_name!r}: no type hash in its .json file")


def qos_profile_yaml(reliability: str = "reliable", durability: str = "volatile",
                     history: str = "keep_all", depth: int = 0) -> str:
    """``offered_qos_profiles`` YAML string (one profile) in rosbag2's metadata version 9 form.

    Deadline, lifespan and liveliness lease duration are infinite, liveliness is automatic,
    as a default-QoS publisher offers them.

    Parameters
    ----------
    reliability : str
        ``'reliable'``, ``'best_effort'``, ... (rmw policy names).
    durability : str
        ``'volatile'``, ``'transient_local'``, ...
    history : str
        ``'keep_all'``, ``'keep_last'``, ``'unknown'``, ...
    depth : int
        History depth (messages); 0 for keep_all.

    Returns
    -------
    str
        Block-style YAML sequence without trailing newline, as yaml-cpp's ``Dump`` writes it.
    """
    for policy, value in (("history", history), ("reliability", reliability),
                          ("durability", durability)):
        if value not in _QOS_CHOICES[policy]:
            raise ValueError(f"QoS {policy} {value!r} not one of {_QOS_CHOICES[policy]}")
    if depth < 0:
        raise ValueError(f"QoS depth must be >= 0, got {depth}")

    def infinite() -> dict[str, int]:
        return {"sec": _INFINITE[0], "nsec": _INFINITE[1]}

    profile = {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": infinite(),
        "lifespan": infinite(),
        "liveliness": "automatic",
        "liveliness_lease_duration": infinite(),
        "avoid_ros_namespace_conventions": False,
    }
    return yaml.safe_dump([profile], sort_keys=False, default_flow_style=False).rstrip("\n")


# --- canonical CDR --------------------------------------------------------------------------

_PRIMITIVE_SIZES = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8,
}
_FIELD_TOKEN = re.compile(r"^([a-zA-Z0-9_/]+)(?:<=\d+)?(?:\[(<=)?(\d*)\])?$")
_SEQUENCE = -1  # element count of a (bounded or unbounded) sequence: read from the data


@functools.cache
def _layout(type_name: str) -> tuple[tuple[object, int | None], ...]:
    """CDR layout of a type: ``(element, count)`` per field, nested structs flattened.

    ``element`` is a primitive size (bytes), ``"string"`` or a layout tuple (for arrays and
    sequences of messages); ``count`` is None (scalar), an int (fixed array) or ``_SEQUENCE``.
    """
    text, _ = _msg_text(type_name)
    pkg = _split(type_name)[0]
    fields: list[tuple[object, int | None]] = []
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2 or "=" in tokens[1] or (len(tokens) > 2 and tokens[2].startswith("=")):
            continue  # blank, comment or constant
        match = _FIELD_TOKEN.match(tokens[0])
        if match is None:
            raise ValueError(f"{type_name}: cannot parse field type {tokens[0]!r}")
        base, bounded, size = match.groups()
        is_array = "[" in tokens[0]
        count = None if not is_array else (_SEQUENCE if bounded or not size else int(size))
        if base == "wstring":
            raise ValueError(f"{type_name}: wstring fields are not supported")
        if base in _PRIMITIVE_SIZES:
            fields.append((_PRIMITIVE_SIZES[base], count))
        elif base == "string":
            fields.append(("string", count))
        else:
            nested = _layout(base if "/" in base else f"{pkg}/{base}")
            if count is None:
                fields.extend(nested)
            else:
                fields.append((nested, count))
    return tuple(fields)


def _walk(layout, buf: bytearray, pos: int, u32) -> int:
    """Zero the alignment padding of one struct in ``buf``; body offset (after the 4-byte
    encapsulation header) where the struct ends."""
    for element, count in layout:
        if count == _SEQUENCE:
            pos = _align(buf, pos, 4)
            (count,) = u32(buf, 4 + pos)
            pos += 4
        if isinstance(element, int):
            n = 1 if count is None else count
            if n:
                pos = _align(buf, pos, element) + element * n
        elif element == "string":
            for _ in range(1 if count is None else count):
                pos = _align(buf, pos, 4)
                (length,) = u32(buf, 4 + pos)
                pos += 4 + length
                _check(buf, pos)
        else:
            for _ in range(count):
                pos = _walk(element, buf, pos, u32)
        _check(buf, pos)
    return pos


def _check(buf: bytearray, pos: int) -> None:
    if 4 + pos > len(buf):
        raise ValueError("CDR data ends before the message does")


def _align(buf: bytearray, pos: int, size: int) -> int:
    """Offset ``pos`` aligned to ``size`` bytes; the skipped padding bytes are zeroed."""
    aligned = (pos + size - 1) & -size
    if aligned != pos:
        _check(buf, aligned)
        buf[4 + pos:4 + aligned] = bytes(aligned - pos)
    return aligned


def canonical_cdr(type_name: str, data: bytes) -> bytes:
    """Canonical form of a CDR-serialized message: zeroed padding, exact length.

    Parameters
    ----------
    type_name : str
        Message type, e.g. ``'sensor_msgs/msg/JointState'``.
    data : bytes
        Plain CDR (XCDR1, little or big endian) with the 4-byte encapsulation header.

    Returns
    -------
    bytes
        The same message with alignment padding and encapsulation options zeroed and any bytes
        after the message's end removed; decodes to the same values as ``data``.

    Raises
    ------
    ValueError
        If ``data`` is not plain CDR or shorter than a message of this type needs.
    """
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f"{type_name}: not plain CDR (encapsulation {bytes(data[:2]).hex()})")
    buf = bytearray(data)
    u32 = struct.Struct("<I" if buf[1] else ">I").unpack_from
    try:
        end = 4 + _walk(_layout(type_name), buf, 0, u32)
    except struct.error:
        raise ValueError(f"{type_name}: CDR data ends before the message does") from None
    buf[2:4] = b"\0\0"
    return bytes(buf[:end])
