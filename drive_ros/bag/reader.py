"""Read rosbag2 MCAP bags: ``BagReader`` (messages, decoded messages, numpy signals, the full
check), and shorthands for one call (``read_raw``, ``read_messages``, ``read_signals``,
``bag_info``).

Reading goes through each file's summary (``drive_ros.bag.index``): only the chunks that hold
the wanted topics are read, each checked whole before any of its messages is used (bounds,
CRC, records, its chunk index entry), and ``metadata.yaml`` is checked against the summary's
statistics; damage in what is read raises ``BagError``. A file without a usable summary (its
writer was killed: no footer; or the summary is damaged) is read by the checked linear pass
(``drive_ros.bag.scan``), which checks everything, so an unfinished file is read up to its last
complete record. The full check of every byte (CRCs, message indexes, the summary against the
data, the ``rosbag2`` record) runs only where asked: ``BagReader.check`` (``bag_info``: ``drive-ros
info``) and ``recover``. ``metadata.yaml`` is read with the scenario's bounded YAML loader (at
most 256 KiB, 10 000 nodes). Messages decode with the project's own CDR decoder from the
``ros2msg`` schema the bag stores (``drive_ros.bag.ros2msg``): nothing is imported, rclpy is
not needed. ``message_class`` (the player's rclpy classes) takes types only from
``MESSAGE_PACKAGES``: a type name found in a file is looked up there, never imported.
"""
from __future__ import annotations

import importlib
import math
import posixpath
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import NamedTuple

from drive_ros.core import scenario as _yaml  # the bounded YAML reader
from drive_ros.core.scenario import ScenarioError

from . import ros2msg
from .index import IndexedFile
from .scan import Damage, McapScan

__all__ = ["BagError", "BagReader", "MESSAGE_PACKAGES", "Message", "Topic", "bag_info",
           "drive_namespace", "message_class", "read_messages", "read_raw", "read_signals"]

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


class Message(NamedTuple):
    """One recorded message (times in ns, ``data``: its CDR bytes as stored)."""

    topic: str
    type: str
    log_ns: int
    publish_ns: int
    sequence: int
    data: bytes


@dataclass(frozen=True)
class Topic:
    """A topic of a bag: its type, how many messages it holds (in the readable part of an
    unfinished bag), and its schema (``encoding`` ``ros2msg``: the definition text)."""

    name: str
    type: str
    message_count: int
    schema_encoding: str
    schema: str


def _split_index(path: Path) -> tuple[int, str]:
    match = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(match.group(1)) if match else -1, path.name)


def _file_topics(schemas: dict, channels: dict, counts) -> Iterator[Topic]:
    """The topics of one file's schemas, channels and per-channel message counts."""
    for channel in sorted(channels):
        topic, schema_id, _, _ = channels[channel]
        name, encoding, data = schemas.get(schema_id, ("", "", b""))
        yield Topic(topic, name, counts.get(channel, 0), encoding,
                    data.decode("utf-8", "replace"))


class _Bag:
    """One linear pass over a bag: its files in order, every check of ``scan.McapScan``, then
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
        self.lone = self.dir.suffix == ".mcap" and self.dir.is_file()  # one file, as ros2 bag
        if self.lone:  # info takes it: no metadata.yaml, nothing beside it
            self.files = [self.dir]
            return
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

    def records(self) -> Iterator[tuple[int, Message]]:
        """``(chunk, message)`` in file order; ``chunk`` numbers the chunks of the bag (recover
        keeps its boundaries)."""
        return self._read(True)

    def check(self) -> None:
        """The checks of ``records`` without handing out the messages."""
        for _ in self._read(False):
            pass

    def _read(self, wanted: bool) -> Iterator[tuple[int, Message]]:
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
                        yield chunk_base + chunk, Message(*topic, log, pub, seq, data)
            except Damage as exc:
                self._problem(f"{path.name}: {exc}")
            self.problems += [f"{path.name}: {p}" for p in scan.problems]
            if scan.more_problems:
                self.problems.append(f"{path.name}: {scan.more_problems} more problems")
            chunk_base += scan.chunk_count
        self._check_metadata()

    def topics(self) -> dict[str, dict]:
        """``{topic: {"type", "message_count", "first_ns", "last_ns"}}`` of what was read
        (after ``records``)."""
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
                    self._problem(_two_types(topic, entry["type"], type_name))
                if scan.counts[channel]:
                    first, last = scan.times[channel]
                    entry["message_count"] += scan.counts[channel]
                    entry["first_ns"] = first if entry["first_ns"] is None else \
                        min(entry["first_ns"], first)
                    entry["last_ns"] = last if entry["last_ns"] is None else \
                        max(entry["last_ns"], last)
        return out

    def incomplete(self) -> list[str]:
        """Why the bag is not complete, damage aside (after ``check`` or ``records``)."""
        out = [f"{scan.path.name} has no footer (its writer did not finish it): it ends "
               f"{scan.cut}, readable up to byte {scan.cut_at}"
               for scan in self.scans if not scan.finished and scan.cut_at is not None]
        if self.meta is None and not self.lone and \
                not any(p.startswith("metadata.yaml") for p in self.problems):
            out.append("no metadata.yaml (ros2 bag needs it)")
        return out

    def _check_metadata(self) -> None:
        """metadata.yaml (when every file is finished) and a single file's ``rosbag2`` record
        must say what the files hold."""
        topics = self.topics()
        count = sum(t["message_count"] for t in topics.values())
        firsts = [t["first_ns"] for t in topics.values() if t["message_count"]]
        lasts = [t["last_ns"] for t in topics.values() if t["message_count"]]
        held = _held(count, {n: (t["type"], t["message_count"]) for n, t in topics.items()},
                     min(firsts, default=0), max(lasts, default=0))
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
            difference = _difference(said, held)
            if difference:
                self._problem(f"{where}: {difference}")


def _two_types(topic: str, first: str, second: str) -> str:
    return f"topic {_yaml.quote(topic)} has type {first} and {second} in different files"


def _held(count: int, topics: dict, start: int, end: int) -> dict:
    """What the files hold, in the keys of ``_bag_metadata`` (times only if there are
    messages)."""
    held = {"message_count": count, "topics": topics}
    return held | {"start_ns": start, "duration_ns": end - start} if count else held


def _difference(said: dict, held: dict) -> str | None:
    """The first thing ``said`` (metadata) says otherwise than ``held`` (None: nothing)."""
    for key, value in held.items():
        if said[key] == value:
            continue
        if key != "topics":
            return f"says {key} {said[key]}, the files hold {value}"
        for name in sorted(set(said[key]) | set(value), key=str):
            if said[key].get(name) != value.get(name):
                return (f"says topic {_yaml.quote(name)} has {_describe(said[key].get(name))}, "
                        f"the files hold {_describe(value.get(name))}")
        return "topics differ"
    return None


def _describe(entry) -> str:
    return "no entry" if entry is None else f"{entry[1]} messages of {entry[0]}"


def _topic_set(topics: Iterable[str] | str | None) -> frozenset[str] | None:
    if topics is None:
        return None
    return frozenset([topics] if isinstance(topics, str) else topics)


def _namespace(names) -> str:
    names = list(names)
    if not names or not all(n.startswith("/") for n in names):
        return ""
    common = posixpath.commonpath([posixpath.dirname(n) for n in names])
    return common.rstrip("/") + "/"


class BagReader:
    """A rosbag2 bag open for reading; a context manager (``close`` releases its files).

    Parameters
    ----------
    bag_dir : str or Path
        rosbag2 directory; ``metadata.yaml`` may be missing and a ``.mcap`` file unfinished
        (read up to its last complete record). Or one ``.mcap`` file, read alone.

    Raises
    ------
    BagError
        The directory does not exist or holds no bag; every other problem is raised by the
        first method that needs the part of the bag where it is (``check`` raises none: it
        reports them).

    Notes
    -----
    ``topics``, ``message_count``, ``start_ns``, ``end_ns`` and ``warning`` come from the
    summaries (an unfinished bag: from one checked pass over it); ``messages`` reads only the
    chunks that hold the topics asked for (``chunks_read`` counts them).
    """

    def __init__(self, bag_dir: str | Path):
        self._survey = _Bag(bag_dir, strict=False)  # files and metadata.yaml, nothing read yet
        self.path = self._survey.dir
        self._files: list[IndexedFile] | None = None  # None: read by the linear pass
        self._state: tuple | None = None  # topics, start, end, incomplete

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        for file in self._files or ():
            file.close()
        self._files, self._state = None, None

    # -- what the bag holds --------------------------------------------------------------
    @property
    def topics(self) -> dict[str, Topic]:
        """``{name: Topic}`` in channel order."""
        return self._open()[0]

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def start_ns(self) -> int:
        """Log time of the first message (0 without messages)."""
        return self._open()[1]

    @property
    def end_ns(self) -> int:
        """Log time of the last message (0 without messages)."""
        return self._open()[2]

    @property
    def chunks_read(self) -> int:
        """Chunks read through the summaries so far (a file read by the linear pass: none)."""
        return sum(f.chunks_read for f in self._files or ())

    def warning(self) -> str | None:
        """None for a complete bag; for an incomplete one (a file without footer, no
        ``metadata.yaml``) one line that says what it lacks and how much of it is read.

        Raises
        ------
        BagError
            Damaged, or nothing readable.
        """
        incomplete = self._open()[3]
        if not incomplete:
            return None
        bag = _shown(self.path)
        if not self.message_count:
            raise BagError(f"bag {bag}: nothing readable ({'; '.join(incomplete)})")
        return (f"bag {bag} is incomplete: {'; '.join(incomplete)}; using its "
                f"{self.message_count} messages up to t = {self.end_ns / 1e9:.6f} s; "
                f"`drive-ros recover {bag}` writes a complete copy")

    def _open(self) -> tuple:
        """Open the files through their summaries, or (if one has none that can be used) run
        the checked pass; ``(topics, start_ns, end_ns, incomplete)``."""
        if self._state is not None:
            return self._state
        if self._survey.problems:  # metadata.yaml
            raise BagError(f"bag {_shown(self.path)} is damaged: {self._survey.problems[0]}")
        files = []
        for path in self._survey.files:
            file = IndexedFile.open(path)
            if file is None:
                for f in files:
                    f.close()
                return self._open_linear()
            files.append(file)
        self._files = files
        topics: dict[str, Topic] = {}
        for file in files:
            for topic in _file_topics(file.schemas, file.channels, file.counts):
                self._add_topic(topics, topic)
        spans = [f.span for f in files if f.message_count]
        start, end = min((s[0] for s in spans), default=0), max((s[1] for s in spans), default=0)
        count = sum(f.message_count for f in files)
        if self._survey.meta is not None:
            difference = _difference(self._survey.meta, _held(
                count, {n: (t.type, t.message_count) for n, t in topics.items()}, start, end))
            if difference:
                raise BagError(f"bag {_shown(self.path)} is damaged: metadata.yaml: {difference}")
        self._state = topics, start, end, self._survey.incomplete()
        return self._state

    def _open_linear(self) -> tuple:
        bag = _Bag(self.path, strict=True)
        bag.check()
        topics: dict[str, Topic] = {}
        for scan in bag.scans:
            for topic in _file_topics(scan.schemas, scan.channels, scan.counts):
                self._add_topic(topics, topic)
        spans = [(t["first_ns"], t["last_ns"]) for t in bag.topics().values()
                 if t["message_count"]]
        self._state = (topics, min((s[0] for s in spans), default=0),
                       max((s[1] for s in spans), default=0), bag.incomplete())
        return self._state

    def _add_topic(self, topics: dict[str, Topic], topic: Topic) -> None:
        """Add one file's entry of a topic (a topic in several files adds up)."""
        have = topics.get(topic.name)
        if have is None:
            topics[topic.name] = topic
        elif have.type != topic.type:
            raise BagError(f"bag {_shown(self.path)} is damaged: "
                           f"{_two_types(topic.name, have.type, topic.type)}")
        else:
            topics[topic.name] = Topic(have.name, have.type,
                                       have.message_count + topic.message_count,
                                       have.schema_encoding, have.schema)

    # -- reading -------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | str | None = None) -> Iterator[Message]:
        """The messages of ``topics`` (default: all) in file order, each chunk checked whole
        before its first message is handed out.

        Raises
        ------
        BagError
            Damage in what is read (also, in an unfinished bag, anywhere in it).
        """
        self._open()
        wanted = _topic_set(topics)
        if self._files is None:
            for _, message in _Bag(self.path, strict=True).records():
                if wanted is None or message.topic in wanted:
                    yield message
            return
        for file in self._files:
            names = {ch: (c[0], file.schemas.get(c[1], ("",))[0])
                     for ch, c in file.channels.items()}
            ids = None if wanted is None else {ch for ch, n in names.items() if n[0] in wanted}
            try:
                for channel, seq, log, pub, data in file.messages(ids):
                    yield Message(*names[channel], log, pub, seq, data)
            except Damage as exc:
                raise BagError(f"bag {_shown(self.path)} is damaged: {file.path.name}: {exc}"
                               ) from None

    def decoder(self, topic: str):
        """``(data, log_ns) -> message`` for a topic of the bag, decoded from the schema it
        stores (``ros2msg``; the message: a dataclass per type, see ``drive_ros.bag.ros2msg``).

        Raises
        ------
        BagError
            No such topic, a schema that does not define its type, or (by the function) a
            message that is not valid CDR of it.
        """
        bag, quoted = _shown(self.path), _yaml.quote(topic)
        info = self.topics.get(topic)
        if info is None:
            raise BagError(f"bag {bag}: no topic {quoted}")
        try:
            if info.schema_encoding != "ros2msg":
                raise ValueError(f"schema encoding {_yaml.quote(info.schema_encoding)}, not "
                                 f"ros2msg")
            decode = ros2msg.decoder(info.type, info.schema)
        except ValueError as exc:
            raise BagError(f"bag {bag}: topic {quoted}: its schema does not define "
                           f"{_yaml.quote(info.type)} ({exc})") from None

        def checked(data: bytes, log_ns: int):
            try:
                return decode(data)
            except ValueError as exc:
                raise BagError(f"bag {bag}: topic {quoted}: the message at t = "
                               f"{log_ns / 1e9:.6f} s is not a valid {info.type} "
                               f"({str(exc)[:100]})") from None
        return checked

    def decoded_messages(self, topics: Iterable[str] | str | None = None
                         ) -> Iterator[tuple[Message, object]]:
        """``(message, decoded)`` for ``messages(topics)`` (``decoder``); BagError as those."""
        decoders = {}
        for message in self.messages(topics):
            decode = decoders.get(message.topic)
            if decode is None:
                decode = decoders[message.topic] = self.decoder(message.topic)
            yield message, decode(message.data, message.log_ns)

    def signals(self, topics: Iterable[str] | str | None = None) -> dict[str, dict]:
        """The bag as numpy arrays per topic and field.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (default: all), named relative to the drive's namespace or
            fully.

        Returns
        -------
        dict
            ``{topic: {'t': int64 ns, field: float64 array, ...}}`` for each topic with
            messages, in the order of their first messages, named relative to the drive's
            namespace (``i_s_abc`` for ``/drive0/i_s_abc``: the namespace all of the bag's
            topics share). ``t`` is the header stamp for types with a ``header``, else the
            log time. Fields: Vector3Stamped ``x, y, z``; JointState ``position, velocity,
            effort`` (first joint, NaN if empty); Float64 ``data``; DiagnosticArray
            ``<status.name>/<key>`` for each value that parses as float (NaN in messages
            without it); other types (e.g. Clock) ``t`` only (log times where their schema
            cannot be decoded).

        Raises
        ------
        BagError
            Damage, or a message that is not valid CDR of its type.
        """
        import numpy as np

        ns = _namespace(self.topics)
        wanted = _topic_set(topics)
        chosen = [t for t in self.topics if wanted is None or t in wanted
                  or t.startswith(ns) and t[len(ns):] in wanted]
        times: dict[str, list[int]] = {}
        rows: dict[str, list[dict[str, float]]] = {}
        decoders = {}
        for message in self.messages(chosen):
            topic, log_ns = message.topic, message.log_ns
            decode = decoders.get(topic)
            if decode is None:
                try:
                    decode = self.decoder(topic)
                except BagError:
                    decode = None  # a schema that cannot be decoded: its log times only
                decoders[topic] = decode
            msg = decode(message.data, log_ns) if decode else None
            times.setdefault(topic, []).append(_stamp_ns(msg) if hasattr(msg, "header")
                                               else log_ns)
            extract = _FIELDS.get(message.type) if msg is not None else None
            rows.setdefault(topic, []).append(extract(msg) if extract else {})
        signals = {}
        for topic, topic_rows in rows.items():
            names = dict.fromkeys(key for row in topic_rows for key in row)
            arrays = {"t": np.array(times[topic], dtype=np.int64)}
            for key in names:
                arrays[key] = np.array([row.get(key, math.nan) for row in topic_rows],
                                       dtype=np.float64)
            signals[topic[len(ns):] if topic.startswith(ns) else topic] = arrays
        return signals

    def check(self) -> dict:
        """What the bag holds and what is wrong with it, like ``ros2 bag info`` with a check:
        every file is read in full (CRCs, indexes, summary, metadata); raises nothing for
        damage.

        Returns
        -------
        dict
            ``path``, ``files``, ``size_bytes``, ``complete`` (every file finished by its
            writer, ``metadata.yaml`` there, nothing damaged), ``problems`` (damage: file, byte
            offset, what is lost), ``incomplete`` (why it is not complete, damage aside: a file
            without footer and where it ends, no ``metadata.yaml``), ``message_count``,
            ``start_ns``, ``end_ns``, ``duration_ns`` (log times of the messages that can be
            read; 0 if none), ``chunks``, ``lost_messages`` (in damaged chunks, where known),
            ``topics`` = ``{name: {'type': str, 'message_count': int}}``, ``rates_hz`` =
            ``{name: mean rate or None}``.
        """
        bag = _Bag(self.path, strict=False)
        bag.check()
        topics = bag.topics()
        firsts = [t["first_ns"] for t in topics.values() if t["message_count"]]
        lasts = [t["last_ns"] for t in topics.values() if t["message_count"]]
        start, end = (min(firsts), max(lasts)) if firsts else (0, 0)
        incomplete = bag.incomplete()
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


# -- shorthands for one call ---------------------------------------------------------------

def read_raw(bag_dir: str | Path, topics: Iterable[str] | None = None) -> Iterator[Message]:
    """``BagReader(bag_dir).messages(topics)``, the bag closed at the end."""
    with BagReader(bag_dir) as bag:
        yield from bag.messages(topics)


def read_messages(bag_dir: str | Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, object]]:
    """``(topic, type_name, log_time_ns, decoded)`` of ``BagReader.decoded_messages``."""
    with BagReader(bag_dir) as bag:
        for message, decoded in bag.decoded_messages(topics):
            yield message.topic, message.type, message.log_ns, decoded


def read_signals(bag_dir: str | Path, topics: Iterable[str] | None = None) -> dict[str, dict]:
    """``BagReader(bag_dir).signals(topics)``."""
    with BagReader(bag_dir) as bag:
        return bag.signals(topics)


def bag_info(bag_dir: str | Path) -> dict:
    """``BagReader(bag_dir).check()``: the full check (BagError only for no bag there)."""
    return BagReader(bag_dir).check()


def drive_namespace(bag_dir: str | Path) -> str:
    """The namespace (with a trailing ``/``) that every topic of the bag lies in: ``/drive0/``
    for a drive under ``/drive0``, ``/`` for the root; ``''`` for relative names."""
    with BagReader(bag_dir) as bag:
        return _namespace(bag.topics)
