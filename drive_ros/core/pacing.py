"""Real-time factor: simulated time advances at most R times wall time (README, "Timing").

One :class:`Pacer` per run, held by the owner of simulated time (the plant node, or the
in-process stepper), is called wherever the lockstep clock advances. The schedule is absolute:
the clock reaches ``t`` (s simulated) no earlier than ``t0 + t / R`` (s wall, ``t0`` the start
of period 0), so lateness is never carried forward as drift; a run that falls behind (the
machine is slower than R) runs as fast as it can until it is on schedule again.
"""
from __future__ import annotations

import math
import time

# s (wall): the longest one period may last when paced. The watchdog and the recorder's
# liveness check (at least 3 s with the smallest command_timeout, 1 s) must never see a paced
# period as a stall.
MAX_PACED_PERIOD_S = 1.0


def check_real_time_factor(value, T_s: float) -> float | None:
    """The factor as a float, or None for 0 or None (as fast as possible).

    ValueError (one line, naming ``real_time_factor``) unless it is a finite number >= 0 whose
    period ``T_s / R`` (s wall) is at most :data:`MAX_PACED_PERIOD_S`."""
    try:
        r = float(value) if value is not None else 0.0
    except (TypeError, ValueError):
        r = math.nan
    if not (math.isfinite(r) and r >= 0.0):
        raise ValueError(f"real_time_factor must be a number >= 0 (0: as fast as possible), "
                         f"got {value!r}")
    if r == 0.0:
        return None
    if T_s / r > MAX_PACED_PERIOD_S:
        raise ValueError(f"real_time_factor {r:g} makes one period (T_s = {T_s:g} s) last "
                         f"{T_s / r:.3g} s of wall time; at most {MAX_PACED_PERIOD_S:g} s "
                         f"(real_time_factor >= {T_s / MAX_PACED_PERIOD_S:g})")
    return r


class Pacer:
    """Holds simulated time to ``real_time_factor`` (None: no waiting) and measures the factor
    the run reached."""

    def __init__(self, real_time_factor: float | None = None):
        self.factor = real_time_factor
        self.t0: float | None = None  # wall (time.monotonic) at period 0
        self.t_ns = 0  # the latest simulated time paced (ns)
        self.wall_s = 0.0  # wall s from period 0 to that time

    def wait(self, t_ns: int) -> None:
        """Return no earlier than ``t0 + t_ns / R``; the first call (period 0) sets ``t0``."""
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        if self.factor is not None:
            due = self.t0 + t_ns * 1e-9 / self.factor
            while now < due:
                time.sleep(due - now)
                now = time.monotonic()
        self.t_ns, self.wall_s = t_ns, now - self.t0

    def summary(self) -> dict:
        """summary.json ``pacing``: the factor requested (None: as fast as possible) and the one
        reached, simulated over wall time from period 0 to the last paced instant (None before
        that)."""
        achieved = self.t_ns * 1e-9 / self.wall_s if self.wall_s > 0 else None
        return {"real_time_factor": self.factor, "achieved_real_time_factor": achieved}
