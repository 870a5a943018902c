"""rosbag2-layout MCAP bags: deterministic writing, checked reading (also of unfinished bags),
recovery."""
from .reader import (BagError, bag_info, check_bag, message_class, read_messages, read_raw,
                     read_signals)
from .schemas import canonical_cdr, msg_definition, qos_profile_yaml, type_hash
from .writer import BagWriter

__all__ = [
    "BagError",
    "BagWriter",
    "bag_info",
    "canonical_cdr",
    "check_bag",
    "message_class",
    "msg_definition",
    "qos_profile_yaml",
    "read_messages",
    "read_raw",
    "read_signals",
    "type_hash",
]
