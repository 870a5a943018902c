"""Recover a bag: a complete rosbag2 bag (footer, summary, ``metadata.yaml``) from what can be
read of an unfinished one (its writer was killed) or a damaged one.

The new bag holds every message that ``bag_info`` counts as readable, with its topics, log and
publish times and bytes, in the original order and chunks; damaged chunks and what follows a
cut are left out (and listed). It is written with ``BagWriter``, so ``ros2 bag`` and rosbags can
open it; a complete, undamaged bag gives a byte-identical copy. Sequence numbers are renumbered
per topic from 1 (as the bench writes them), and message definitions and type hashes come from
this installation's ``.msg`` files, as in every bag the bench writes.
"""
from __future__ import annotations

from pathlib import Path

from drive_ros.core import scenario as _yaml
from drive_ros.core.scenario import ScenarioError

from .reader import BagError, _Bag, _bag_metadata, _shown
from .scan import MAX_CHUNK_BYTES
from .schemas import qos_profile_yaml
from .writer import BagWriter

__all__ = ["recover"]


def _qos(metadata: dict) -> tuple[str, str | None]:
    """A channel's offered QoS profiles (YAML text), or the default and what is wrong with
    them (no ``offered_qos_profiles`` metadata; not a bounded YAML list of profiles)."""
    text = metadata.get("offered_qos_profiles")
    if text is None:
        return qos_profile_yaml(), "its channel has no offered_qos_profiles metadata"
    try:
        profiles = _yaml.parse_yaml(text)
    except ScenarioError:
        profiles = None
    if isinstance(profiles, list) and all(isinstance(p, dict) for p in profiles):
        return text, None
    return qos_profile_yaml(), "its offered QoS is not a YAML list of profiles"


def recover(bag_dir: str | Path, out_dir: str | Path) -> dict:
    """Write the readable part of ``bag_dir`` as a complete bag in ``out_dir``.

    Parameters
    ----------
    bag_dir : str or Path
        A bag, finished or not, damaged or not (it is only read).
    out_dir : str or Path
        A new bag directory (must not exist, or be empty).

    Returns
    -------
    dict
        ``message_count``, ``start_ns``, ``end_ns`` of what was written, ``topics`` (names),
        ``problems``: the damage found (``bag_info``; damaged chunks are not copied, indexes,
        summary and metadata are written anew), ``left_out``: what else is not in the copy
        (the cut part of an unfinished file, a topic whose type cannot be recorded, malformed
        messages; a channel's QoS that is missing or not a list of profiles is replaced by the
        default).

    Raises
    ------
    BagError
        No bag there, or nothing readable in it (then nothing is written).
    """
    survey = _Bag(bag_dir, strict=False)
    survey.check()
    left_out = [f"{s.path.name}: everything from byte {s.cut_at} on (the file ends {s.cut})"
                for s in survey.scans if s.cut_at is not None]
    readable = sum(t["message_count"] for t in survey.topics().values())
    if not readable and (survey.problems or left_out):
        raise BagError(f"bag {_shown(survey.dir)}: nothing readable to recover "
                       f"({(survey.problems + left_out)[0]})")
    channels: dict[str, tuple] = {}  # topic -> (type, QoS, what is wrong with it), in order
    for scan in survey.scans:
        for channel in sorted(scan.channels):
            topic, type_name = scan.topic(channel)
            channels.setdefault(topic, (type_name, *_qos(scan.channels[channel][3])))
    custom = survey.meta["custom_data"] if survey.meta is not None else {}
    if survey.meta is None and len(survey.scans) == 1:
        try:
            text = survey.scans[0].metadata.get("rosbag2", {}).get("serialized_metadata", "")
            custom = _bag_metadata(text, top=False)["custom_data"] if text else {}
        except ValueError:
            custom = {}
    writer = BagWriter(out_dir, custom_data=custom, chunk_size=MAX_CHUNK_BYTES)
    written, malformed = set(), {}
    try:
        for topic, (type_name, qos, wrong) in channels.items():
            if wrong:
                left_out.append(f"topic {_yaml.quote(topic)}: {wrong}; recorded with the "
                                f"default")
            try:
                writer.add_topic(topic, type_name, qos)
                written.add(topic)
            except (LookupError, ValueError) as exc:
                left_out.append(f"topic {_yaml.quote(topic)}: {exc}")
        chunk, count, start, end = None, 0, None, 0
        for k, message in _Bag(bag_dir, strict=False).records():
            topic, log = message.topic, message.log_ns
            if topic not in written:
                continue
            if k != chunk and chunk is not None:
                writer.end_chunk()
            chunk = k
            try:
                writer.write(topic, message.data, log, message.publish_ns)
            except ValueError:
                malformed[topic] = malformed.get(topic, 0) + 1
                continue
            count += 1
            start = log if start is None else min(start, log)
            end = max(end, log)
    finally:
        writer.close()
    left_out += [f"topic {_yaml.quote(t)}: {n} messages that are not valid CDR of its type"
                 for t, n in malformed.items()]
    return {"message_count": count, "start_ns": start or 0, "end_ns": end,
            "topics": sorted(written), "problems": survey.problems, "left_out": left_out}
