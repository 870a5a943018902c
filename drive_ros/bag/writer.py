"""Deterministic rosbag2-layout MCAP writer (``metadata.yaml`` + ``<dirname>_0.mcap``).

What is written follows rosbag2's MCAP storage plugin (kilted): header profile ``ros2``, no chunk
compression, one ``ros2msg`` schema per type, one ``cdr`` channel per topic with metadata
``offered_qos_profiles`` (YAML string) and ``topic_type_hash``, a ``rosbag2`` metadata record
with key ``serialized_metadata``, and a version 9 ``metadata.yaml``. Chunk, data section and
summary CRCs are all written (rosbag2 leaves the data section CRC out), so that the checked
reader (``scan``) finds a flipped bit anywhere in the file.

Determinism: the output depends only on the sequence of calls and their arguments (no wall-clock
time, no random ids, fixed library string), so equal call sequences give byte-identical files.
Messages are stored in canonical CDR (``schemas.canonical_cdr``: zeroed padding, exact length),
so equal messages give equal bytes even though Fast CDR leaves padding bytes uninitialized.

Crash tolerance: a chunk is completed and handed to the OS when it exceeds ``chunk_size`` or
when the caller says so (``end_chunk``: the recorder does it every few periods of simulated time,
``drive_ros.bag.recording``), so a killed process leaves every completed chunk on disk;
``reader.read_messages`` reads such a file (no summary, no footer, maybe no ``metadata.yaml``) up
to its last full chunk.
"""
from __future__ import annotations

import os
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer

from .schemas import canonical_cdr, msg_definition, type_hash

__all__ = ["BagWriter", "LIBRARY", "CHUNK_SIZE"]

LIBRARY = "drive_ros"
"""MCAP header library string (fixed, so output is deterministic)."""
CHUNK_SIZE = 256 * 1024
"""Default uncompressed chunk size (bytes) after which a chunk is completed and flushed."""
_EMPTY_START_NS = 2**63 - 1  # rosbag2's starting_time of a bag without messages (time_point max)


class _Dumper(yaml.SafeDumper):
    """SafeDumper that indents sequences inside mappings, as yaml-cpp does."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def _dump(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True)


class BagWriter:
    """Write a rosbag2 directory with one MCAP file of serialized (CDR) messages.

    Parameters
    ----------
    bag_dir : str or Path
        Bag directory to create; it may exist only if it is empty.
    custom_data : dict of str to str, optional
        rosbag2 ``custom_data`` entries for ``metadata.yaml`` (e.g. scenario name and seed).
    chunk_size : int
        Uncompressed chunk size (bytes) after which a chunk is completed.

    Notes
    -----
    MCAP ``sequence`` numbers count per topic from 1 (rosbag2 and the MCAP spec treat 0 as
    "not set"; rosbag2 kilted itself still writes 0 everywhere).
    """

    def __init__(self, bag_dir: str | Path, *, custom_data: dict[str, str] | None = None,
                 chunk_size: int = CHUNK_SIZE):
        self.path = Path(bag_dir)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise FileExistsError(f"bag directory {str(self.path)!r} exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.path.resolve().name}_0.mcap"
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._file = open(self.path / self.file_name, "wb")
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.NONE,
                            enable_crcs=True, enable_data_crcs=True)
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._file.flush()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, dict] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._count = 0
        self._closed = False

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def add_topic(self, name: str, type_name: str, qos_yaml: str) -> None:
        """Register a topic (one MCAP channel; its type's schema once per type).

        Parameters
        ----------
        name : str
            Topic name, e.g. ``'/drive0/current_dq_meas'``.
        type_name : str
            Message type, e.g. ``'geometry_msgs/msg/Vector3Stamped'``.
        qos_yaml : str
            Offered QoS profiles, as from ``schemas.qos_profile_yaml``.
        """
        self._check_open()
        if name in self._topics:
            raise ValueError(f"topic {name!r} already added")
        if not isinstance(yaml.safe_load(qos_yaml), list):
            raise ValueError(f"topic {name!r}: qos_yaml must be a YAML list of profiles")
        digest = type_hash(type_name)
        if type_name not in self._schemas:
            self._schemas[type_name] = self._mcap.register_schema(
                name=type_name, encoding="ros2msg",
                data=msg_definition(type_name).encode("utf-8"))
        channel_id = self._mcap.register_channel(
            topic=name, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": digest})
        self._topics[name] = {"channel_id": channel_id, "type": type_name, "qos_yaml": qos_yaml,
                              "hash": digest, "count": 0}

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
              canonical: bool = False) -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            A topic registered with ``add_topic``; KeyError otherwise.
        data : bytes
            CDR bytes of the topic's type, e.g. from ``rclpy.serialization.serialize_message``
            or a raw subscription; stored in canonical form (ValueError if malformed).
        log_time_ns : int
            Receive time (ns), MCAP ``log_time``.
        publish_time_ns : int
            Send time (ns), MCAP ``publish_time``.
        canonical : bool
            The caller guarantees ``data`` is already canonical (``drive_ros.bag.cdr.encode``):
            skip the re-encoding (about 10 µs per message).
        """
        self._check_open()
        try:
            info = self._topics[topic]
        except KeyError:
            raise KeyError(f"topic {topic!r} was not added to the bag") from None
        if log_time_ns < 0 or publish_time_ns < 0:
            raise ValueError(f"topic {topic!r}: negative time ({log_time_ns}, {publish_time_ns})")
        if not canonical:
            data = canonical_cdr(info["type"], data)
        info["count"] += 1
        self._mcap.add_message(channel_id=info["channel_id"], log_time=int(log_time_ns),
                               data=data, publish_time=int(publish_time_ns),
                               sequence=info["count"] & 0xFFFFFFFF)
        self._count += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)

    def end_chunk(self) -> None:
        """Complete the chunk in progress (if any) and hand the file to the OS (a killed
        process keeps it)."""
        self._check_open()
        self._mcap.flush()

    def metadata(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping for what was written so far."""
        start = _EMPTY_START_NS if self._start_ns is None else self._start_ns
        duration = 0 if self._start_ns is None else self._end_ns - self._start_ns
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": name,
                        "type": info["type"],
                        "serialization_format": "cdr",
                        "offered_qos_profiles": yaml.safe_load(info["qos_yaml"]),
                        "type_description_hash": info["hash"],
                    },
                    "message_count": info["count"],
                }
                for name, info in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{
                "path": self.file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": self._count,
            }],
            "custom_data": dict(self._custom_data) or None,
            "ros_distro": "kilted",
        }

    def close(self) -> None:
        """Finish the MCAP (metadata record, summary, footer) and write ``metadata.yaml``.

        Idempotent. ``metadata.yaml`` is written atomically (temporary file + rename).
        """
        if self._closed:
            return
        self._closed = True
        info = self.metadata()
        self._mcap.flush()
        # rosbag2 stores the bag metadata mapping itself (without the top-level key) here.
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _dump(info)})
        self._mcap.finish()
        self._file.close()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(_dump({"rosbag2_bagfile_information": info}), encoding="utf-8")
        os.replace(tmp, self.path / "metadata.yaml")

    def abandon(self) -> None:
        """Stop writing without finishing the file (it could not be written: disk full); what
        was flushed stays readable up to its last complete chunk."""
        self._closed = True
        try:
            self._file.close()
        except OSError:
            pass

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"bag {str(self.path)!r} is closed")
