"""rosbag2-layout MCAP bags: deterministic writing, reading (also of truncated bags)."""
from .reader import bag_info, read_messages, read_raw, read_signals
from .schemas import canonical_cdr, msg_definition, qos_profile_yaml, type_hash
from .writer import BagWriter

__all__ = [
    "BagWriter",
    "bag_info",
    "canonical_cdr",
    "msg_definition",
    "qos_profile_yaml",
    "read_messages",
    "read_raw",
    "read_signals",
    "type_hash",
]
