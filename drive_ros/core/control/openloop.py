"""Scripted open-loop voltage source, for identification experiments and plant validation."""
from __future__ import annotations

import numpy as np

from drive_ros.core.profiles import Profile

__all__ = ["OpenLoopVoltage", "FRAMES"]

FRAMES = ("dq", "ab")


class OpenLoopVoltage:
    """Voltage command from two scripted profiles, in rotor (``"dq"``) or stator (``"ab"``)
    coordinates.

    Parameters
    ----------
    frame : {"dq", "ab"}
        Frame of the two components: ``(u_d, u_q)`` or ``(u_α, u_β)`` (peak-valued, V).
    u_1, u_2 : Profile
        First and second component over time (V).
    """

    def __init__(self, frame: str, u_1: Profile, u_2: Profile):
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        self.frame = frame
        self.u_1 = u_1
        self.u_2 = u_2

    def step(self, t_ns: int) -> np.ndarray:
        """Voltage (V, shape (2,)) for the period that starts at ``t_ns`` (ns), in :attr:`frame`.

        In the lockstep loop the command computed at ``t_k`` is ``u[k+1]``, so pass ``t_{k+1}``; the
        value at the period start is held over the period (zero-order hold, also for linear
        profiles).
        """
        return np.array([self.u_1.value(t_ns), self.u_2.value(t_ns)])
