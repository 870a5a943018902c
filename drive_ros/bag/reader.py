"""Read rosbag2 MCAP bags: raw records, deserialized messages, numpy signal arrays, summaries.

Files are read linearly (record by record, in file order), which needs neither the MCAP summary
nor ``metadata.yaml``. A file without footer (the writer was killed) is read up to its last
complete chunk and then ends without error; a file *with* footer that ends early is an error.
"""
from __future__ import annotations

import functools
import importlib
import math
import posixpath
import re
from collections.abc import Iterable, Iterator
from pathlib import Path, PurePath

import numpy as np
import yaml
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rclpy.serialization import deserialize_message

__all__ = ["read_raw", "read_messages", "read_signals", "bag_info"]

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LENGTH = 8 + 8 + 4  # summary_start, summary_offset_start, summary_crc


def _metadata(bag_dir: Path) -> dict | None:
    """The ``rosbag2_bagfile_information`` mapping, or None if ``metadata.yaml`` is missing."""
    path = bag_dir / "metadata.yaml"
    if not path.is_file():
        return None
    return yaml.safe_load(path.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]


def _split_index(path: Path) -> tuple[int, str]:
    match = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(match.group(1)) if match else -1, path.name)


def _mcap_files(bag_dir: Path, metadata: dict | None) -> list[Path]:
    """The bag's MCAP files in order: from ``metadata.yaml``, else ``*.mcap`` by split index."""
    if metadata is not None:
        return [bag_dir / PurePath(p).name for p in metadata["relative_file_paths"]]
    files = sorted(bag_dir.glob("*.mcap"), key=_split_index)
    if not files:
        raise FileNotFoundError(f"no metadata.yaml and no .mcap file in {str(bag_dir)!r}")
    return files


def _is_complete(path: Path) -> bool:
    """True if the MCAP file ends with a footer record and the magic (the writer finished it)."""
    tail_size = 1 + 8 + _FOOTER_LENGTH + len(_MCAP_MAGIC)
    with open(path, "rb") as f:
        if f.seek(0, 2) < len(_MCAP_MAGIC) + tail_size:
            return False
        f.seek(-tail_size, 2)
        tail = f.read()
    return (tail[0] == Opcode.FOOTER and int.from_bytes(tail[1:9], "little") == _FOOTER_LENGTH
            and tail[-len(_MCAP_MAGIC):] == _MCAP_MAGIC)


class _McapScan:
    """One linear pass over an MCAP file; ``channels`` fills in as records are read."""

    def __init__(self, path: Path):
        self.path = path
        self.complete = _is_complete(path)
        self.channels: dict[int, tuple[str, str]] = {}  # id -> (topic, type name)

    def messages(self, topics: frozenset[str] | None) -> Iterator[tuple[str, str, Message]]:
        """Yield (topic, type name, Message record) in file order."""
        schemas: dict[int, str] = {}
        with open(self.path, "rb") as f:
            try:
                for record in StreamReader(f).records:
                    if isinstance(record, Message):
                        topic, type_name = self.channels[record.channel_id]
                        if topics is None or topic in topics:
                            yield topic, type_name, record
                    elif isinstance(record, Channel):
                        self.channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                    elif isinstance(record, Schema):
                        schemas[record.id] = record.name
            except EndOfFile:
                if self.complete:
                    raise


def _topic_set(topics: Iterable[str] | str | None) -> frozenset[str] | None:
    if topics is None:
        return None
    return frozenset([topics] if isinstance(topics, str) else topics)


def read_raw(bag_dir: str | Path, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, int, int, bytes]]:
    """Serialized messages of a bag in file order.

    Parameters
    ----------
    bag_dir : str or Path
        rosbag2 directory; ``metadata.yaml`` may be missing and the ``.mcap`` truncated.
    topics : iterable of str, optional
        Only these topics (default: all).

    Yields
    ------
    tuple
        ``(topic, type_name, log_time_ns, publish_time_ns, sequence, data)``.
    """
    bag_dir = Path(bag_dir)
    wanted = _topic_set(topics)
    for path in _mcap_files(bag_dir, _metadata(bag_dir)):
        for topic, type_name, msg in _McapScan(path).messages(wanted):
            yield topic, type_name, msg.log_time, msg.publish_time, msg.sequence, msg.data


@functools.cache
def _message_class(type_name: str) -> type:
    """Python message class of ``pkg/msg/Type`` (what rosidl_runtime_py's get_message does)."""
    pkg, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{namespace}"), name)


def read_messages(bag_dir: str | Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, object]]:
    """Deserialized messages of a bag in file order.

    Parameters
    ----------
    bag_dir : str or Path
        rosbag2 directory; ``metadata.yaml`` may be missing and the ``.mcap`` truncated
        (then messages up to the last complete chunk are returned).
    topics : iterable of str, optional
        Only these topics (default: all).

    Yields
    ------
    tuple
        ``(topic, type_name, log_time_ns, msg)`` with ``msg`` an rclpy message object.
    """
    for topic, type_name, log_time, _, _, data in read_raw(bag_dir, topics):
        yield topic, type_name, log_time, deserialize_message(data, _message_class(type_name))


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _first(values) -> float:
    return float(values[0]) if len(values) else math.nan


def _diagnostic_fields(msg) -> dict[str, float]:
    fields = {}
    for status in msg.status:
        for kv in status.values:
            try:
                fields[f"{status.name}/{kv.key}"] = float(kv.value)
            except ValueError:
                continue
    return fields


_FIELDS = {
    "geometry_msgs/msg/Vector3Stamped":
        lambda m: {"x": m.vector.x, "y": m.vector.y, "z": m.vector.z},
    "sensor_msgs/msg/JointState":
        lambda m: {"position": _first(m.position), "velocity": _first(m.velocity),
                   "effort": _first(m.effort)},
    "std_msgs/msg/Float64": lambda m: {"data": m.data},
    "diagnostic_msgs/msg/DiagnosticArray": _diagnostic_fields,
}


def read_signals(bag_dir: str | Path, topics: Iterable[str] | None = None
                 ) -> dict[str, dict[str, np.ndarray]]:
    """Bag contents as numpy arrays per topic and field.

    Parameters
    ----------
    bag_dir : str or Path
        rosbag2 directory (truncated bags are read up to the last complete chunk).
    topics : iterable of str, optional
        Only these topics (default: all).

    Returns
    -------
    dict
        ``{topic: {'t': int64 ns, field: float64 array, ...}}``, topics named relative to the
        drive's namespace (``i_s_abc`` for ``/drive0/i_s_abc``: the namespace all of the bag's
        topics share; ``topics`` may be given either way). ``t`` is the header stamp for
        types with a ``std_msgs/Header``, else the log time. Fields: Vector3Stamped ``x, y, z``;
        JointState ``position, velocity, effort`` (first joint, NaN if empty); Float64 ``data``;
        DiagnosticArray ``<status.name>/<key>`` for each value that parses as float (NaN in
        messages without it); other types (e.g. Clock) ``t`` only.
    """
    times: dict[str, list[int]] = {}
    rows: dict[str, list[dict[str, float]]] = {}
    ns = drive_namespace(bag_dir)
    wanted = None if topics is None else [t if t.startswith("/") else ns + t
                                          for t in _topic_set(topics)]
    for topic, type_name, log_time, msg in read_messages(bag_dir, wanted):
        topic = topic[len(ns):] if topic.startswith(ns) else topic
        times.setdefault(topic, []).append(_stamp_ns(msg) if hasattr(msg, "header") else log_time)
        extract = _FIELDS.get(type_name)
        rows.setdefault(topic, []).append(extract(msg) if extract else {})
    signals = {}
    for topic, topic_rows in rows.items():
        names = dict.fromkeys(name for row in topic_rows for name in row)
        arrays = {"t": np.array(times[topic], dtype=np.int64)}
        for name in names:
            arrays[name] = np.array([row.get(name, math.nan) for row in topic_rows],
                                    dtype=np.float64)
        signals[topic] = arrays
    return signals


def drive_namespace(bag_dir: str | Path) -> str:
    """The namespace (with a trailing ``/``) that every topic of the bag lies in: ``/drive0/``
    for a drive under ``/drive0``, ``/`` for the root; ``''`` for relative names."""
    names = [t for t in bag_info(bag_dir)["topics"]]
    if not names or not all(n.startswith("/") for n in names):
        return ""
    common = posixpath.commonpath([posixpath.dirname(n) for n in names])
    return common.rstrip("/") + "/"


def bag_info(bag_dir: str | Path) -> dict:
    """Summary of a bag, like ``ros2 bag info``.

    From ``metadata.yaml`` when present and every ``.mcap`` file is complete; otherwise by
    reading the files (what a crashed recording left).

    Returns
    -------
    dict
        ``path``, ``files``, ``complete`` (bool: finished by the writer), ``message_count``,
        ``start_ns``, ``end_ns``, ``duration_ns`` (log times; 0 for an empty bag),
        ``topics`` = ``{name: {'type': str, 'message_count': int}}``.
    """
    bag_dir = Path(bag_dir)
    metadata = _metadata(bag_dir)
    files = _mcap_files(bag_dir, metadata)
    complete = metadata is not None and all(_is_complete(p) for p in files)
    topics: dict[str, dict] = {}
    if complete:
        count = metadata["message_count"]
        start = metadata["starting_time"]["nanoseconds_since_epoch"] if count else 0
        end = start + metadata["duration"]["nanoseconds"] if count else 0
        for entry in metadata["topics_with_message_count"]:
            topics[entry["topic_metadata"]["name"]] = {
                "type": entry["topic_metadata"]["type"], "message_count": entry["message_count"]}
    else:
        count, start, end = 0, None, 0
        for path in files:
            scan = _McapScan(path)
            for topic, type_name, msg in scan.messages(None):
                topics.setdefault(topic, {"type": type_name, "message_count": 0})
                topics[topic]["message_count"] += 1
                count += 1
                start = msg.log_time if start is None else min(start, msg.log_time)
                end = max(end, msg.log_time)
            for topic, type_name in scan.channels.values():
                topics.setdefault(topic, {"type": type_name, "message_count": 0})
        start = 0 if start is None else start
    return {
        "path": str(bag_dir),
        "files": [p.name for p in files],
        "complete": complete,
        "message_count": count,
        "start_ns": start,
        "end_ns": end,
        "duration_ns": end - start,
        "topics": topics,
    }
