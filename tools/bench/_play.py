"""What the play-rate scripts share: the trees to time, their environment, and the wall time
(s) from play's 'discovery settled' to 'played' with play's own rate line."""

import os
import re

HERE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TREES = os.environ.get("DRIVE_ROS_TREES", HERE).split(":")


def tree_env(wt: str, domain: str) -> dict:
    """The environment of a run of tree ``wt`` (its code first on the path, a local domain)."""
    return dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", domain),
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONPATH=wt)


def play_wall(stderr: str) -> tuple[float, str | None]:
    """(wall s from 'discovery settled' to 'played', play's own 'play: …' line or None)."""
    ts = {k: float(re.search(r"\[(\d+\.\d+)\] \[player\]: " + k, stderr).group(1))
          for k in ("discovery settled", "played")}
    m = re.search(r"play: .*", stderr)
    return ts["played"] - ts["discovery settled"], m.group(0) if m else None
