"""Read rosbag2 MCAP bags: raw records, deserialized messages, numpy signal arrays, summaries.

Every read checks the whole bag as it goes (``drive_ros.bag.scan``: every length, CRCs, message
indexes, the summary; ``metadata.yaml`` and the ``rosbag2`` metadata record against the files)
and raises ``BagError`` at the first damage. A file without footer (its writer was killed) is
*incomplete*, not damaged: it is read up to its last complete record. ``bag_info`` reads a bag
without raising and says what is damaged or missing. ``metadata.yaml`` is read with the
scenario's bounded YAML loader (at most 256 KiB, 10 000 nodes). Message types come only from
``MESSAGE_PACKAGES``: a type name found in a file is looked up there, never imported.
"""
from __future__ import annotations

import importlib
import math
import posixpath
import re
from collections.abc import Iterable, Iterator
from pathlib import Path, PurePath

from drive_ros.core import scenario as _yaml  # the bounded YAML reader
from drive_ros.core.scenario import ScenarioError

from .scan import Damage, McapScan

__all__ = ["BagError", "MESSAGE_PACKAGES", "bag_info", "check_bag", "drive_namespace",
           "message_class", "read_messages", "read_raw", "read_signals"]

MESSAGE_PACKAGES = ("builtin_interfaces", "diagnostic_msgs", "geometry_msgs", "rosgraph_msgs",
                    "sensor_msgs", "std_msgs")
"""The message packages the project uses; the only ones whose types a bag may name."""
MAX_FILES = 1000  # .mcap files of one bag
_TYPE = re.compile(r"([a-z][a-z0-9_]*)/msg/([A-Z][A-Za-z0-9]*)")


class BagError(ValueError):
    """A bag that cannot be read: missing, not a bag, damaged, or nothing in it readable
    (one line that names the bag and the first problem)."""


def _shown(path) -> str:
    return _yaml.quote(str(path))[1:-1]


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type`` for a package of ``MESSAGE_PACKAGES``.

    Raises
    ------
    LookupError
        For any other name (nothing is imported for it).
    """
    match = _TYPE.fullmatch(type_name)
    if match is None or match[1] not in MESSAGE_PACKAGES:
        raise LookupError(f"type {_yaml.quote(type_name)} is not a message of "
                          f"{', '.join(MESSAGE_PACKAGES)}")
    module = importlib.import_module(f"{MESSAGE_PACKAGES[MESSAGE_PACKAGES.index(match[1])]}.msg")
    cls = getattr(module, match[2], None)
    if not isinstance(cls, type) or type(cls).__name__ != f"Metaclass_{match[2]}":
        raise LookupError(f"type {_yaml.quote(type_name)}: {match[1]} has no message "
                          f"{match[2]}")
    return cls


# -- metadata.yaml -----------------------------------------------------------------------------

def _field(data, path: str, kind: type):
    """``data[a][b]...`` for ``path`` 'a.b', checked to be of ``kind`` (int: a count >= 0);
    ValueError naming the field."""
    value = data
    for key in path.split("."):
        if not isinstance(value, dict) or key not in value:
            raise ValueError(f"{path}: missing")
        value = value[key]
    if not isinstance(value, kind) or isinstance(value, bool) or kind is int and value < 0:
        raise ValueError(f"{path}: expected {'a count' if kind is int else kind.__name__}, got "
                         f"{_yaml.quote(value)}")
    return value


def _bag_metadata(text: str, top: bool) -> dict:
    """The checked bag information of a metadata text (``top``: under the key
    ``rosbag2_bagfile_information``, as in ``metadata.yaml``): ``message_count``, ``start_ns``,
    ``duration_ns``, ``files`` (names), ``topics`` {name: (type, count)}, ``custom_data``.
    ValueError naming the field."""
    try:
        info = _yaml.parse_yaml(text)
    except ScenarioError as exc:
        raise ValueError(str(exc)) from None
    if top:
        info = _field({"rosbag2_bagfile_information": info}, "rosbag2_bagfile_information", dict)
        info = _field(info, "rosbag2_bagfile_information", dict)
    elif not isinstance(info, dict):
        raise ValueError(f"expected a mapping, got {_yaml.quote(info)}")
    topics = {}
    for k, entry in enumerate(_field(info, "topics_with_message_count", list)):
        try:
            name = _field(entry, "topic_metadata.name", str)
            topics[name] = (_field(entry, "topic_metadata.type", str),
                            _field(entry, "message_count", int))
        except ValueError as exc:
            raise ValueError(f"topics_with_message_count[{k}].{exc}") from None
    files = _field(info, "relative_file_paths", list)
    if len(files) > MAX_FILES or not all(isinstance(p, str) and p for p in files):
        raise ValueError(f"relative_file_paths: expected at most {MAX_FILES} file names")
    custom = info.get("custom_data") or {}
    if not isinstance(custom, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                               for k, v in custom.items()):
        raise ValueError("custom_data: expected a mapping of strings")
    return {"message_count": _field(info, "message_count", int),
            "start_ns": _field(info, "starting_time.nanoseconds_since_epoch", int),
            "duration_ns": _field(info, "duration.nanoseconds", int),
            "files": [PurePath(p).name for p in files], "topics": topics,
            "custom_data": custom}


def _split_index(path: Path) -> tuple[int, str]:
    match = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(match.group(1)) if match else -1, path.name)


class _Bag:
    """One pass over a bag: its files in order, every check of ``scan.McapScan``, then
    ``metadata.yaml`` and each file's ``rosbag2`` record against what the files hold.

    ``strict``: raise BagError at the first problem; otherwise collect them in ``problems``.
    """

    def __init__(self, bag_dir, strict: bool):
        self.dir = Path(bag_dir)
        self.strict = strict
        self.problems: list[str] = []
        self.scans: list[McapScan] = []
        self.meta = None
        self._topics = None
        if not self.dir.is_dir():
            raise BagError(f"bag {_shown(self.dir)} does not exist (not a directory)")
        path = self.dir / "metadata.yaml"
        if path.exists() or path.is_symlink():
            try:
                self.meta = _bag_metadata(_yaml.read_text(path), top=True)
            except (ScenarioError, ValueError) as exc:
                self._problem(f"metadata.yaml: {exc}")
        if self.meta is not None and self.meta["files"]:
            self.files = [self.dir / name for name in dict.fromkeys(self.meta["files"])]
        else:
            self.files = sorted(self.dir.glob("*.mcap"), key=_split_index)[:MAX_FILES]
        if not self.files:
            raise BagError(f"bag {_shown(self.dir)}: no metadata.yaml and no .mcap file in it: "
                           f"not a bag")

    def _problem(self, text: str) -> None:
        if self.strict:
            raise BagError(f"bag {_shown(self.dir)} is damaged: {text}")
        self.problems.append(text)

    def messages(self) -> Iterator[tuple[str, str, int, int, int, bytes, int]]:
        """``(topic, type, log_ns, publish_ns, sequence, data, chunk)`` in file order; ``chunk``
        numbers the chunks of the bag (recover keeps its boundaries)."""
        return self._read(True)

    def check(self) -> None:
        """The checks of ``messages`` without handing out the messages."""
        for _ in self._read(False):
            pass

    def _read(self, wanted: bool) -> Iterator[tuple]:
        chunk_base = 0
        for path in self.files:
            if not path.exists():
                self._problem(f"{path.name}: missing (metadata.yaml lists it)")
                continue
            scan = McapScan(path, self.strict)
            self.scans.append(scan)
            names: dict[int, tuple[str, str]] = {}
            try:
                if not wanted:
                    scan.check()
                else:
                    for chunk, channel, seq, log, pub, data in scan.messages():
                        topic = names.get(channel)
                        if topic is None:
                            topic = names[channel] = scan.topic(channel)
                        yield topic[0], topic[1], log, pub, seq, data, chunk_base + chunk
            except Damage as exc:
                self._problem(f"{path.name}: {exc}")
            self.problems += [f"{path.name}: {p}" for p in scan.problems]
            if scan.more_problems:
                self.problems.append(f"{path.name}: {scan.more_problems} more problems")
            chunk_base += scan.chunk_count
        self._check_metadata()

    def topics(self) -> dict[str, dict]:
        """``{topic: {"type", "message_count", "first_ns", "last_ns"}}`` of what was read
        (after ``messages``)."""
        if self._topics is not None:
            return self._topics
        out: dict[str, dict] = {}
        self._topics = out
        for scan in self.scans:
            for channel in scan.channels:
                topic, type_name = scan.topic(channel)
                entry = out.setdefault(topic, {"type": type_name, "message_count": 0,
                                               "first_ns": None, "last_ns": None})
                if entry["type"] != type_name:
                    self._problem(f"topic {_yaml.quote(topic)} has type {entry['type']} and "
                                  f"{type_name} in different files")
                if scan.counts[channel]:
                    first, last = scan.times[channel]
                    entry["message_count"] += scan.counts[channel]
                    entry["first_ns"] = first if entry["first_ns"] is None else \
                        min(entry["first_ns"], first)
                    entry["last_ns"] = last if entry["last_ns"] is None else \
                        max(entry["last_ns"], last)
        return out

    def _check_metadata(self) -> None:
        """metadata.yaml (when every file is finished) and a single file's ``rosbag2`` record
        must say what the files hold."""
        topics = self.topics()
        count = sum(t["message_count"] for t in topics.values())
        firsts = [t["first_ns"] for t in topics.values() if t["message_count"]]
        lasts = [t["last_ns"] for t in topics.values() if t["message_count"]]
        held = {"message_count": count, "topics": {n: (t["type"], t["message_count"])
                                                   for n, t in topics.items()}}
        if count:
            held |= {"start_ns": min(firsts), "duration_ns": max(lasts) - min(firsts)}
        unfinished = [s.path.name for s in self.scans if not s.finished]
        damaged = len(self.scans) < len(self.files) or any(s.problems or s.more_problems
                                                            for s in self.scans)
        sources = []
        if self.meta is not None:
            if unfinished:
                self._problem(f"metadata.yaml describes a finished bag of "
                              f"{self.meta['message_count']} messages, but "
                              f"{', '.join(unfinished)} has no footer (cut short)")
            else:
                sources.append(("metadata.yaml", self.meta))
        if len(self.scans) == 1 and "rosbag2" in self.scans[0].metadata:
            text = self.scans[0].metadata["rosbag2"].get("serialized_metadata", "")
            where = f"{self.scans[0].path.name}: the rosbag2 metadata record"
            try:
                sources.append((where, _bag_metadata(text, top=False)))
            except ValueError as exc:
                self._problem(f"{where}: {exc}")
        if damaged:
            return  # the files' damage is reported; what they hold is not what was written
        for where, said in sources:
            for key, value in held.items():
                if said[key] != value:
                    self._problem(f"{where}: {_difference(key, said[key], value)}")
                    break


def _difference(key: str, said, held) -> str:
    if key != "topics":
        return f"says {key} {said}, the files hold {held}"
    for name in sorted(set(said) | set(held), key=str):
        if said.get(name) != held.get(name):
            return (f"says topic {_yaml.quote(name)} has "
                    f"{_describe(said.get(name))}, the files hold {_describe(held.get(name))}")
    return "topics differ"


def _describe(entry) -> str:
    return "no entry" if entry is None else f"{entry[1]} messages of {entry[0]}"


def _topic_set(topics: Iterable[str] | str | None) -> frozenset[str] | None:
    if topics is None:
        return None
    return frozenset([topics] if isinstance(topics, str) else topics)


def read_raw(bag_dir: str | Path, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, int, int, bytes]]:
    """Serialized messages of a bag in file order, checked as they are read.

    Parameters
    ----------
    bag_dir : str or Path
        rosbag2 directory; ``metadata.yaml`` may be missing and a ``.mcap`` file unfinished
        (read up to its last complete record).
    topics : iterable of str, optional
        Only these topics (default: all).

    Yields
    ------
    tuple
        ``(topic, type_name, log_time_ns, publish_time_ns, sequence, data)``.

    Raises
    ------
    BagError
        At the first damage (also after the last message: metadata that does not match).
    """
    wanted = _topic_set(topics)
    for topic, type_name, log, pub, seq, data, _ in _Bag(bag_dir, strict=True).messages():
        if wanted is None or topic in wanted:
            yield topic, type_name, log, pub, seq, data


def _deserializer(bag_dir, topic: str, type_name: str):
    """``data -> message`` for a topic's type (BagError if the type or a message is bad)."""
    from rclpy.serialization import deserialize_message

    try:
        cls = message_class(type_name)
    except LookupError as exc:
        raise BagError(f"bag {_shown(bag_dir)}: topic {_yaml.quote(topic)}: {exc}") from None

    def decode(data: bytes, log_ns: int):
        try:
            return deserialize_message(data, cls)
        except Exception as exc:  # rclpy raises RMWError (not exported) for malformed CDR
            raise BagError(f"bag {_shown(bag_dir)}: topic {_yaml.quote(topic)}: the message "
                           f"at t = {log_ns / 1e9:.6f} s is not a valid {type_name} "
                           f"({str(exc).splitlines()[0][:100]})") from None
    return decode


def read_messages(bag_dir: str | Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, object]]:
    """Deserialized messages of a bag in file order.

    Parameters
    ----------
    bag_dir : str or Path
        rosbag2 directory; ``metadata.yaml`` may be missing and the ``.mcap`` unfinished
        (then messages up to the last complete chunk are returned).
    topics : iterable of str, optional
        Only these topics (default: all).

    Yields
    ------
    tuple
        ``(topic, type_name, log_time_ns, msg)`` with ``msg`` an rclpy message object.

    Raises
    ------
    BagError
        Damage, a type outside ``MESSAGE_PACKAGES``, or a message that does not deserialize.
    """
    decoders = {}
    for topic, type_name, log_time, _, _, data in read_raw(bag_dir, topics):
        decode = decoders.get(topic)
        if decode is None:
            decode = decoders[topic] = _deserializer(bag_dir, topic, type_name)
        yield topic, type_name, log_time, decode(data, log_time)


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


def read_signals(bag_dir: str | Path, topics: Iterable[str] | None = None) -> dict[str, dict]:
    """Bag contents as numpy arrays per topic and field.

    Parameters
    ----------
    bag_dir : str or Path
        rosbag2 directory (an unfinished file is read up to its last complete chunk).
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
        messages without it); other types (e.g. Clock, or a type outside
        ``MESSAGE_PACKAGES``, which is not deserialized) ``t`` only.

    Raises
    ------
    BagError
        Damage, or a message that does not deserialize.
    """
    import numpy as np

    wanted = _topic_set(topics)
    times: dict[str, list[int]] = {}
    rows: dict[str, list[dict[str, float]]] = {}
    decoders = {}
    bag = _Bag(bag_dir, strict=True)
    for topic, type_name, log_time, _, _, data, _ in bag.messages():
        if wanted is not None and not any(topic == w or topic.endswith("/" + w.lstrip("/"))
                                          for w in wanted):
            continue  # which names are relative is known at the end: keep every candidate
        decode = decoders.get(topic)
        if decode is None:
            try:
                decode = _deserializer(bag_dir, topic, type_name)
            except BagError:
                decode = False  # outside MESSAGE_PACKAGES: its log times only
            decoders[topic] = decode
        msg = decode(data, log_time) if decode else None
        times.setdefault(topic, []).append(_stamp_ns(msg) if hasattr(msg, "header")
                                           else log_time)
        extract = _FIELDS.get(type_name) if msg is not None else None
        rows.setdefault(topic, []).append(extract(msg) if extract else {})
    ns = _namespace(bag.topics())
    signals = {}
    for topic, topic_rows in rows.items():
        name = topic[len(ns):] if topic.startswith(ns) else topic
        if wanted is not None and name not in wanted and topic not in wanted:
            continue
        names = dict.fromkeys(key for row in topic_rows for key in row)
        arrays = {"t": np.array(times[topic], dtype=np.int64)}
        for key in names:
            arrays[key] = np.array([row.get(key, math.nan) for row in topic_rows],
                                   dtype=np.float64)
        signals[name] = arrays
    return signals


def _namespace(names) -> str:
    names = list(names)
    if not names or not all(n.startswith("/") for n in names):
        return ""
    common = posixpath.commonpath([posixpath.dirname(n) for n in names])
    return common.rstrip("/") + "/"


def drive_namespace(bag_dir: str | Path) -> str:
    """The namespace (with a trailing ``/``) that every topic of the bag lies in: ``/drive0/``
    for a drive under ``/drive0``, ``/`` for the root; ``''`` for relative names."""
    return _namespace(bag_info(bag_dir)["topics"])


def bag_info(bag_dir: str | Path) -> dict:
    """What a bag holds and what is wrong with it, like ``ros2 bag info`` with a check: every
    file is read in full (CRCs, indexes, summary, metadata).

    Returns
    -------
    dict
        ``path``, ``files``, ``size_bytes``, ``complete`` (every file finished by its writer,
        ``metadata.yaml`` there, nothing damaged), ``problems`` (damage: file, byte offset,
        what is lost), ``incomplete`` (why it is not complete, damage aside: a file without
        footer and where it ends, no ``metadata.yaml``), ``message_count``, ``start_ns``,
        ``end_ns``, ``duration_ns`` (log times of the messages that can be read; 0 if none),
        ``chunks``, ``lost_messages`` (in damaged chunks, where known), ``topics`` =
        ``{name: {'type': str, 'message_count': int}}``, ``rates_hz`` = ``{name: mean rate or
        None}``.

    Raises
    ------
    BagError
        The directory does not exist or holds no bag.
    """
    bag = _Bag(bag_dir, strict=False)
    bag.check()
    topics = bag.topics()
    firsts = [t["first_ns"] for t in topics.values() if t["message_count"]]
    lasts = [t["last_ns"] for t in topics.values() if t["message_count"]]
    start, end = (min(firsts), max(lasts)) if firsts else (0, 0)
    incomplete = []
    for scan in bag.scans:
        if not scan.finished and scan.cut_at is not None:
            incomplete.append(f"{scan.path.name} has no footer (its writer did not finish it): "
                              f"it ends {scan.cut}, readable up to byte {scan.cut_at}")
    if bag.meta is None and not any(p.startswith("metadata.yaml") for p in bag.problems):
        incomplete.append("no metadata.yaml (ros2 bag needs it)")
    return {
        "path": str(bag.dir),
        "files": [p.name for p in bag.files],
        "size_bytes": sum(s.size for s in bag.scans),
        "complete": not bag.problems and not incomplete,
        "problems": bag.problems,
        "incomplete": incomplete,
        "message_count": sum(t["message_count"] for t in topics.values()),
        "start_ns": start,
        "end_ns": end,
        "duration_ns": end - start,
        "chunks": sum(s.chunk_count for s in bag.scans),
        "lost_messages": sum(s.lost_messages for s in bag.scans),
        "topics": {n: {"type": t["type"], "message_count": t["message_count"]}
                   for n, t in topics.items()},
        "rates_hz": {n: (t["message_count"] - 1) / ((t["last_ns"] - t["first_ns"]) / 1e9)
                     if t["message_count"] > 1 and t["last_ns"] > t["first_ns"] else None
                     for n, t in topics.items()},
    }


def check_bag(bag_dir: str | Path) -> tuple[dict, str | None]:
    """A bag that play, plot and regress can use: ``(bag_info, warning)``; the warning (one
    line) says what an incomplete bag lacks and how much of it is read.

    Raises
    ------
    BagError
        Missing, damaged (the first problem), or nothing readable (one line).
    """
    info = bag_info(bag_dir)
    bag = _shown(info["path"])
    if info["problems"]:
        more = len(info["problems"]) - 1
        raise BagError(f"bag {bag} is damaged: {info['problems'][0]}"
                       + (f" (and {more} more problems; drive-ros info lists them)" if more
                          else ""))
    if not info["message_count"] and info["incomplete"]:
        raise BagError(f"bag {bag}: nothing readable ({'; '.join(info['incomplete'])})")
    warning = None
    if info["incomplete"]:
        warning = (f"bag {bag} is incomplete: {'; '.join(info['incomplete'])}; using its "
                   f"{info['message_count']} messages up to t = {info['end_ns'] / 1e9:.6f} s; "
                   f"`drive-ros recover {bag}` writes a complete copy")
    return info, warning
