"""rosbag2-layout MCAP bags: deterministic writing, reading through the summary with the
project's own CDR (also of unfinished bags), the full check, recovery."""
from .reader import (BagError, BagReader, Message, Topic, bag_info, message_class, read_messages,
                     read_raw, read_signals)
from .schemas import canonical_cdr, msg_definition, qos_profile_yaml, type_hash
from .writer import BagWriter

__all__ = [
    "BagError",
    "BagReader",
    "BagWriter",
    "Message",
    "Topic",
    "bag_info",
    "canonical_cdr",
    "message_class",
    "msg_definition",
    "qos_profile_yaml",
    "read_messages",
    "read_raw",
    "read_signals",
    "type_hash",
]
