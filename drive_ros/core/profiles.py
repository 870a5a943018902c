"""Scripted signal profiles (references, imposed speed, load torque, open-loop voltages).

Times are held as integer nanoseconds so that a profile evaluated at the sampling instants
``t_k = k * T_s`` (also integer ns) switches at exactly the same period in every run and in every
process: no floating-point rounding decides on which side of a step a sample falls.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

INTERPOLATIONS = ("step", "linear")
_bisect_left, _bisect_right = bisect.bisect_left, bisect.bisect_right


def seconds_to_ns(t: float) -> int:
    """Convert a time in s to integer ns (rounded to the nearest ns)."""
    return int(round(t * 1e9))


@dataclass(frozen=True)
class Profile:
    """A piecewise signal given by breakpoints ``(t_ns, value)``.

    ``interp="step"``: the value of the last breakpoint with ``t_i <= t`` (zero-order hold).
    ``interp="linear"``: linear interpolation between breakpoints.
    Before the first breakpoint the first value holds, after the last the last value holds.
    Units are those of the signal (A, V, N·m, rad/s).
    """

    times_ns: tuple[int, ...]
    values: tuple[float, ...]
    interp: str = "step"

    def __post_init__(self):
        if not self.times_ns or len(self.times_ns) != len(self.values):
            raise ValueError("a profile needs at least one (t, value) point")
        if any(b < a for a, b in zip(self.times_ns, self.times_ns[1:])):
            raise ValueError("profile times must not decrease")
        if self.interp not in INTERPOLATIONS:
            raise ValueError(f"interp must be one of {INTERPOLATIONS}")
        if not all(math.isfinite(v) for v in self.values):
            raise ValueError("profile values must be finite")

    @classmethod
    def constant(cls, value: float) -> "Profile":
        return cls((0,), (float(value),))

    @classmethod
    def from_points(cls, points, interp: str = "step", scale: float = 1.0) -> "Profile":
        """Build from ``[(t_s, value), ...]`` (t in s); ``scale`` converts units (e.g. rpm)."""
        pts = [(seconds_to_ns(float(t)), float(v) * scale) for t, v in points]
        return cls(tuple(p[0] for p in pts), tuple(p[1] for p in pts), interp)

    def value(self, t_ns: int) -> float:
        """Value at ``t_ns`` (ns)."""
        times = self.times_ns
        i = _bisect_right(times, t_ns) - 1
        if i < 0:
            return self.values[0]
        if self.interp == "step" or i == len(times) - 1:
            return self.values[i]
        t0, t1 = times[i], times[i + 1]
        v0, v1 = self.values[i], self.values[i + 1]
        return v0 + (v1 - v0) * (t_ns - t0) / (t1 - t0)

    def is_constant_on(self, t0_ns: int, t1_ns: int) -> bool:
        """True if the value does not change on ``[t0_ns, t1_ns)``."""
        times = self.times_ns
        if len(times) == 1:  # a constant
            return True
        v0 = self.value(t0_ns)
        # breakpoints t0_ns < t < t1_ns (times are sorted)
        inside = times[_bisect_right(times, t0_ns):_bisect_left(times, t1_ns)]
        if self.interp != "step" and self.value(t1_ns) != v0:
            return False
        return not inside or all(self.value(t) == v0 for t in inside)
