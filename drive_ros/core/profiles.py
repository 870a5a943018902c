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


def positioning_points(revolutions: float, time: float, d: float, t0: float = 0.0):
    """Speed reference ``[[t_s, rpm], ...]`` (linear interpolation) of a fixed-distance,
    fixed-time point-to-point move (seed Fig. 6.9): ``revolutions`` in ``time`` (s) starting at
    ``t0``, trapezoidal speed with constant acceleration over ``t_a = (1 - d) time / 2`` at each
    end. The duty cycle ``d`` in [0, 1) is the share of the cycle at constant speed: ``d = 0``
    is the triangle (continuous low torque; 41.6 revolutions in 2.5 s peak at 2000 rpm), a high
    ``d`` a high torque at the beginning and the end and almost none in the middle. The seed
    gives no formula for its ``d``; this is our reading of its text."""
    if not (0.0 <= d < 1.0 and time > 0.0 and revolutions > 0.0):
        raise ValueError("need 0 <= d < 1, time > 0 and revolutions > 0")
    t_a = 0.5 * (1.0 - d) * time
    rpm = 60.0 * revolutions / (time - t_a)
    return [[t0, 0.0], [t0 + t_a, rpm], [t0 + time - t_a, rpm], [t0 + time, 0.0]]
