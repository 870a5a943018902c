"""Kind ``openloop`` (PMSM, SynRM): a scripted voltage source in dq or αβ, for identification
experiments and plant validation.

The whole kind is this module: the source, its law on the plug-in contract and its
registration (configuration: :class:`~drive_ros.core.model.ControllerOpenloop`, the section
``controller.openloop``; no topics of its own, no checks beyond the section's fields).
"""
from __future__ import annotations

import numpy as np

from ..control.contract import FRAMES, Period, Setup
from ..model import ControllerOpenloop, Scenario
from ..profiles import Profile
from .base import ControllerKind

__all__ = ["OpenLoopVoltage", "OpenLoopLaw", "KIND"]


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


class OpenLoopLaw:
    """The scripted source on the plug-in contract: ``u[k+1]`` is the profiles' value at
    ``t_k+1``."""

    def __init__(self, sc: Scenario, setup: Setup):
        ol = sc.controller.openloop
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.law = OpenLoopVoltage(ol.frame, Profile.from_points(ol.u_1, ol.interp),
                                   Profile.from_points(ol.u_2, ol.interp))
        self.frame = self.law.frame

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.t_ns + self.T_s_ns)  # the profile's value over [t_k+1, t_k+2)

    def records(self, t_ns: int) -> list:
        return []


KIND = ControllerKind("openloop", ControllerOpenloop, OpenLoopLaw)
