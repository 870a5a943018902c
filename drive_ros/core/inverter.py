"""Inverter voltage limit (seed section 2.4; appendix B: 220 V on the test bench, 325 V with SVM).

Two shapes of the set of applicable (peak, amplitude-invariant) phase-voltage vectors:

- ``"circle"`` of radius ``u_max`` (V);
- ``"hexagon"`` of a two-level inverter with DC-link voltage ``u_dc`` (V): vertices at
  ``2/3 u_dc`` on the directions of the active switching vectors (0°, 60°, …, from the α axis),
  inscribed circle ``u_dc / sqrt(3)`` (the limit of linear space-vector modulation).

A vector outside is scaled back along its own direction onto the boundary (direction-preserving
limit). Vectors within a relative 1e-12 of the boundary count as on it.

:class:`DeadTime` is the averaged voltage error of the interlocking (dead) time of a two-level
inverter, optional on the bench (``inverter.dead_time``, default 0: the ideal inverter the seed's
models assume, chapter 2: "without switching nonlinearities").

:class:`CarrierPWM` is the two-level inverter's switching within a period, optional on the bench
(``inverter.modulation: carrier``; default ``averaged``: the period-mean voltage of section 2.5).

:class:`TwoLevelInverter` is the inverter at switching-state level that the finite-control-set
controller (:mod:`drive_ros.core.control.fcs`, Appendix E) switches directly;
:func:`switching_frequency` the device switching frequency of a sequence of its states.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .model import Scenario, ScenarioError
from .transforms import ab_to_abc, abc_to_ab, dq_to_ab

KINDS = ("circle", "hexagon")
_TOL = 1e-12
_SQRT3 = math.sqrt(3.0)
_HALF_SQRT3 = 0.5 * _SQRT3
# unit normals of the hexagon's edges (30°, 90°, 150°; the other three are their negatives)
_NORMALS = np.array([[math.cos(a), math.sin(a)] for a in (math.pi / 6, math.pi / 2,
                                                            5 * math.pi / 6)])
_N = tuple(tuple(n) for n in _NORMALS.tolist())  # the same normals as float pairs
_F8 = np.dtype(np.float64)


def _positive(x) -> bool:
    return (isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)
            and x > 0)


class VoltageLimit:
    """Voltage limit of the inverter.

    Parameters
    ----------
    kind : {"circle", "hexagon"}
        Shape of the limit.
    u_max : float, optional
        Circle radius (V, peak phase-voltage vector); required for ``"circle"`` only.
    u_dc : float, optional
        DC-link voltage (V); required for ``"hexagon"`` only.
    """

    def __init__(self, kind: str, u_max: float | None = None, u_dc: float | None = None):
        if kind not in KINDS:
            raise ValueError(f"kind: must be one of {KINDS}, got {kind!r}")
        if kind == "circle":
            if not _positive(u_max):
                raise ValueError(f"u_max: must be a finite number > 0 for a circle, got {u_max!r}")
            if u_dc is not None:
                raise ValueError("u_dc: only used with kind='hexagon'")
        else:
            if not _positive(u_dc):
                raise ValueError(f"u_dc: must be a finite number > 0 for a hexagon, got {u_dc!r}")
            if u_max is not None:
                raise ValueError("u_max: only used with kind='circle'")
        self.kind = kind
        self.u_max = None if u_max is None else float(u_max)
        self.u_dc = None if u_dc is None else float(u_dc)
        self._circle = kind == "circle"
        self._r_in = self.inscribed_radius

    @property
    def inscribed_radius(self) -> float:
        """Radius (V) of the largest circle inside the limit: ``u_max`` or ``u_dc / sqrt(3)``."""
        return self.u_max if self.kind == "circle" else self.u_dc / math.sqrt(3.0)

    def _ratio(self, u_ab) -> float:
        """How far ``u_ab`` reaches relative to the boundary along its direction (1 = on it)."""
        return self._ratio_f(float(u_ab[0]), float(u_ab[1]))

    def _ratio_f(self, a: float, b: float) -> float:
        if self._circle:
            m = math.hypot(a, b)
        else:
            (n0a, n0b), (n1a, n1b), (n2a, n2b) = _N
            m = max(abs(n0a * a + n0b * b), abs(n1a * a + n1b * b), abs(n2a * a + n2b * b))
        return m / self._r_in

    def _limit_f(self, a: float, b: float) -> tuple[float, float]:
        r = self._ratio_f(a, b)
        return (a / r, b / r) if r > 1.0 + _TOL else (a, b)

    def limit_ab(self, u_ab) -> np.ndarray:
        """Limited stationary-frame voltage (V), shape (2,), same direction as ``u_ab``."""
        if not (type(u_ab) is np.ndarray and u_ab.dtype is _F8 and u_ab.shape == (2,)):
            u_ab = np.array(u_ab, dtype=float)
            if u_ab.shape != (2,):  # not a 2-vector: the generic array path
                r = self._ratio(u_ab)
                return u_ab / r if r > 1.0 + _TOL else u_ab
        return np.array(self._limit_f(*u_ab.tolist()))

    def limit_dq(self, u_dq, theta_el: float) -> np.ndarray:
        """Limited rotor-frame voltage (V), shape (2,); ``theta_el`` (rad) places the hexagon."""
        c, s = math.cos(theta_el), math.sin(theta_el)
        if type(u_dq) is np.ndarray and u_dq.ndim == 1:
            u_dq = u_dq.tolist()
        d, q = float(u_dq[0]), float(u_dq[1])
        a, b = self._limit_f(c * d - s * q, s * d + c * q)  # dq_to_ab, limit, ab_to_dq
        return np.array([c * a + s * b, -s * a + c * b])

    def saturated(self, u, theta_el: float | None = None) -> bool:
        """True if ``u`` lies outside the limit; ``u`` is αβ, or dq when ``theta_el`` is given."""
        u = np.array(u, dtype=float) if theta_el is None else dq_to_ab(u, theta_el)
        return self._ratio(u) > 1.0 + _TOL


class DeadTime:
    """Averaged output-voltage error of the interlocking (dead) time of a two-level inverter.

    During the interlocking time ``t_d`` after each turn-off both switches of a leg are off and
    the phase current flows through a free-wheeling diode, so the leg's output follows the
    current's sign instead of the command: per switching period ``T_sw`` each leg loses
    ``(t_d / T_sw) u_dc`` against the current, ``δ_x = -sign(i_x) (t_d/T_sw) u_dc`` (V, leg
    voltage against the DC midpoint, x = a, b, c; a zero current gives no error). In the
    amplitude-invariant space vector this is ``(2/3)(δ_a + δ_b e^{j2π/3} + δ_c e^{j4π/3})``,
    of magnitude ``(4/3)(t_d/T_sw) u_dc`` with the direction of the current's sector (the zero
    sequence drops out).

    ``compensated``: the modulator adds ``+sign(i_x) (t_d/T_sw) u_dc`` with the current it knew
    when it computed the command, one period earlier (the standard compensation the seed
    assumes, end of section 4.1.4); what remains is the error of the periods after a current
    zero crossing (the "zero-current" effect).

    Parameters
    ----------
    t_d : float
        Interlocking time (s), ``0 <= t_d < T_sw``.
    T_sw : float
        Switching (carrier) period (s).
    u_dc : float
        DC-link voltage (V).
    compensated : bool
        Dead-time compensation with the previous period's current sign.
    """

    def __init__(self, t_d: float, T_sw: float, u_dc: float, compensated: bool = False):
        if not (_positive(T_sw) and _positive(u_dc)):
            raise ValueError(f"T_sw, u_dc: need finite numbers > 0, got {T_sw!r}, {u_dc!r}")
        if not (isinstance(t_d, numbers.Real) and 0.0 <= t_d < T_sw):
            raise ValueError(f"t_d: need 0 <= t_d < T_sw = {T_sw}, got {t_d!r}")
        self.t_d, self.T_sw, self.u_dc = float(t_d), float(T_sw), float(u_dc)
        self.compensated = bool(compensated)
        self.k = self.t_d / self.T_sw * self.u_dc  # V lost per leg at a nonzero current

    def leg_errors(self, i_abc, i_abc_comp=None) -> np.ndarray:
        """Mean leg-voltage errors (V), shape (3,), for phase currents ``i_abc`` (A) during the
        period; with compensation ``i_abc_comp`` is the current the modulator compensated for
        (default: ``i_abc`` itself, a perfect compensation)."""
        err = -self.k * np.sign(np.asarray(i_abc, dtype=float))
        if self.compensated:
            comp = i_abc if i_abc_comp is None else i_abc_comp
            err += self.k * np.sign(np.asarray(comp, dtype=float))
        return err

    def error_ab(self, i_abc, i_abc_comp=None) -> np.ndarray:
        """The stationary-frame voltage error (V), shape (2,): Clarke of :meth:`leg_errors`."""
        return abc_to_ab(self.leg_errors(i_abc, i_abc_comp))


class CarrierPWM:
    """Regular-sampled symmetric (center-aligned) carrier PWM of a two-level inverter.

    The held αβ command ``u`` (V) of a sampling period gives the phase references
    ``u_x`` (inverse Clarke); the min/max zero sequence ``v_0 = -(max u_x + min u_x)/2`` makes the
    leg references ``v_x = u_x + v_0``, equivalent to space-vector modulation: every vector of
    the hexagon (vertices ``2/3 u_dc``, inscribed circle ``u_dc/sqrt(3)``) is realized without
    clipping. Duty ``d_x = 1/2 + v_x/u_dc``. The triangular carrier has a peak at t = 0 and a peak
    or valley at every sampling instant t_k (Fig. 2.4: the A/D sample in the middle of a zero
    vector); leg x is on (``+u_dc/2`` against the DC midpoint, else ``-u_dc/2``) while ``d_x``
    exceeds the carrier (0 at the valley, 1 at the peak), i.e. on
    ``[(1-d_x) T_sw/2, (1+d_x) T_sw/2]`` of each carrier period: 000, one, two legs on, 111, and
    back, up to 7 intervals with the voltages of the switching vectors (zero or a hexagon vertex).
    The mean of the leg voltages is ``v_x``, the mean space vector (Clarke, zero sequence
    dropped) is ``u``, in every sampling period.

    Parameters
    ----------
    u_dc : float
        DC-link voltage (V).
    T_sw : float
        Carrier (switching) period (s).
    T_s : float
        Sampling period (s): ``T_s = n T_sw`` (the reference is sampled once per T_s and held over
        its n carrier periods) or ``T_sw = 2 T_s`` (double update: one carrier slope per period,
        sampled at peak and valley; the seed's bench, section 5.1.2: 8 kHz sampling, 4 kHz
        switching).
    """

    def __init__(self, u_dc: float, T_sw: float, T_s: float):
        if not (_positive(u_dc) and _positive(T_sw) and _positive(T_s)):
            raise ValueError(f"u_dc, T_sw, T_s: need finite numbers > 0, got {u_dc!r}, {T_sw!r}, "
                             f"{T_s!r}")
        self.u_dc, self.T_s = float(u_dc), float(T_s)
        if not double_update_ok(T_s, T_sw) and not carrier_multiple_ok(T_s, T_sw):
            raise ValueError(f"T_sw: need T_s = {T_s} s a whole multiple of it or T_sw = 2 T_s, "
                             f"got {T_sw!r}")
        self.n = 0 if double_update_ok(T_s, T_sw) else round(T_s / T_sw)  # 0: double update
        self.T_sw = 2.0 * self.T_s if self.n == 0 else self.T_s / self.n

    def duties(self, u_ab) -> tuple[float, float, float]:
        """Duty cycles (on-time over T_sw) of legs a, b, c for the αβ command ``u_ab`` (V);
        ValueError if ``u_ab`` lies outside the hexagon (a duty outside [0, 1])."""
        u_x = ab_to_abc(u_ab).tolist()
        v_0 = -0.5 * (max(u_x) + min(u_x))
        d = tuple(0.5 + (x + v_0) / self.u_dc for x in u_x)
        if not all(-_TOL <= x <= 1.0 + _TOL for x in d):
            raise ValueError(f"u_ab: {list(u_ab)} V is outside the hexagon of u_dc = {self.u_dc} V")
        return tuple(min(max(x, 0.0), 1.0) for x in d)

    def intervals(self, u_ab, k: int = 0
                  ) -> tuple[tuple[float, ...], tuple[tuple[float, float], ...]]:
        """The switching of sampling period ``k`` (its index: with double update even periods
        start at the carrier's peak, odd ones at its valley): ``(times, voltages)``, ``times``
        the interval boundaries (s from t_k, ``0 = times[0] < ... < times[-1] = T_s`` exactly),
        ``voltages`` the αβ vector (V) of each interval (a switching vector; neighbours
        differ)."""
        d = self.duties(u_ab)
        if self.n:
            span, reps, half = self.T_sw, self.n, 0.5 * self.T_sw
            on = [((1.0 - x) * half, (1.0 + x) * half) for x in d]
        else:  # falling slope (peak -> valley) in even periods, rising in odd ones
            span, reps = self.T_s, 1
            on = [((1.0 - x) * span, span) if k % 2 == 0 else (0.0, x * span) for x in d]
        cuts = sorted({0.0, span, *(t for pair in on for t in pair)})
        times, volts = [], []
        for j in range(reps):
            t0 = j * span
            for a, b in zip(cuts, cuts[1:]):
                if b <= a:
                    continue
                mid = 0.5 * (a + b)
                legs = [0.5 * self.u_dc if lo < mid < hi else -0.5 * self.u_dc for lo, hi in on]
                v = tuple(abc_to_ab(legs).tolist())
                if volts and v == volts[-1]:
                    continue  # the same switching vector goes on (a leg at duty 0 or 1)
                times.append(t0 + a)
                volts.append(v)
        times.append(self.T_s)
        return tuple(times), tuple(volts)


def carrier_multiple_ok(T_s: float, T_sw: float) -> bool:
    """True if ``T_s`` (s) is a whole multiple (>= 1) of the carrier period ``T_sw`` (s)."""
    n = round(T_s / T_sw)
    return n >= 1 and abs(T_s / T_sw - n) <= 1e-9


def double_update_ok(T_s: float, T_sw: float) -> bool:
    """True if the carrier period ``T_sw`` (s) is two sampling periods ``T_s`` (s)."""
    return abs(T_sw / (2.0 * T_s) - 1.0) <= 1e-9


class TwoLevelInverter:
    """Two-level three-phase inverter at switching-state level.

    State ``s`` in 0..7 is the leg pattern ``SWITCHES[s] = (S_a, S_b, S_c)`` (1: phase on the
    positive rail). Its voltage vector is the amplitude-invariant Clarke transform of the leg
    potentials, ``u_ab = 2/3 u_dc (S_a + a S_b + a² S_c)``, ``a = exp(j 2π/3)``: states 1..6 are the
    active vectors of length ``2/3 u_dc`` at 0°, 60°, …, 300°; 0 and 7 are both the zero vector,
    so there are 7 distinct vectors (:attr:`DISTINCT`).

    Parameters
    ----------
    u_dc : float
        DC-link voltage (V).
    """

    SWITCHES = ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1), (1, 0, 1),
                (1, 1, 1))
    DISTINCT = (0, 1, 2, 3, 4, 5, 6)
    """One state per distinct vector (0 stands for both zero states)."""

    def __init__(self, u_dc: float):
        if not (math.isfinite(u_dc) and u_dc > 0):
            raise ValueError(f"u_dc: must be a finite number > 0 (V), got {u_dc!r}")
        self.u_dc = float(u_dc)
        a = np.exp(2j * math.pi / 3.0)
        z = [2.0 / 3.0 * self.u_dc * (sa + a * sb + a * a * sc) for sa, sb, sc in self.SWITCHES]
        self.vectors = np.array([[v.real, v.imag] for v in z])
        """(8, 2) αβ voltage vectors (V) of the states."""
        self._v = tuple(tuple(v) for v in self.vectors.tolist())

    def vector(self, state: int) -> np.ndarray:
        """αβ voltage vector (V) of switching state ``state``, shape (2,)."""
        return self.vectors[state].copy()

    @classmethod
    def commutations(cls, state_from: int, state_to: int) -> int:
        """Number of legs that switch between two states (0..3)."""
        return sum(a != b for a, b in zip(cls.SWITCHES[state_from], cls.SWITCHES[state_to]))

    def contains(self, u_ab) -> bool:
        """True if ``u_ab`` (V) lies in the hexagon spanned by the vectors, i.e. can be produced as
        a period average (``|u · n| ≤ u_dc/√3`` for the edge normals at 30°, 90°, 150°)."""
        u_a, u_b = float(u_ab[0]), float(u_ab[1])
        r = self.u_dc / _SQRT3 * (1.0 + 1e-12)
        return (abs(u_b) <= r and abs(_HALF_SQRT3 * u_a + 0.5 * u_b) <= r
                and abs(-_HALF_SQRT3 * u_a + 0.5 * u_b) <= r)


def switching_frequency(states, T_s: float) -> float:
    """Average device switching frequency (Hz) of a sequence of switching states (one per
    period): each leg commutation turns one device on and one off, so a device's switching
    frequency is half its leg's commutation rate; averaged over the three legs,
    ``f_sw = commutations / (2 · 3 · N T_s)``."""
    s = np.asarray(states, dtype=int)
    legs = np.array(TwoLevelInverter.SWITCHES)[s]
    n_comm = int(np.abs(np.diff(legs, axis=0)).sum())
    return n_comm / (6.0 * s.size * T_s)


def check_carrier(sc: Scenario) -> None:
    """What ``inverter.modulation: carrier`` needs and supports (ScenarioError naming the
    field otherwise)."""
    inv = sc.inverter
    if inv.u_dc is None:
        raise ScenarioError("inverter.u_dc", "is required with inverter.modulation carrier")
    if inv.limit == "circle" and inv.u_max > inv.u_dc / math.sqrt(3.0) * (1 + 1e-12):
        raise ScenarioError("inverter.u_max", f"must be <= u_dc/sqrt(3) = "
                            f"{inv.u_dc / math.sqrt(3.0):.6g} V with inverter.modulation "
                            f"carrier (the linear range of the PWM), got {inv.u_max:g}")
    T_sw = inv.switching_period
    if T_sw is not None and not (carrier_multiple_ok(sc.T_s, T_sw)
                                 or double_update_ok(sc.T_s, T_sw)):
        raise ScenarioError("inverter.switching_period", f"with inverter.modulation carrier T_s "
                            f"= {sc.T_s:g} s must be a whole multiple of it, or it 2 T_s, got "
                            f"{T_sw:g}")
    if inv.dead_time > 0.0:
        raise ScenarioError("inverter.dead_time", "is not modelled with inverter.modulation "
                            "carrier (use the averaged dead-time model)")
    if inv.hold != "ab":
        raise ScenarioError("inverter.hold", "inverter.modulation carrier needs hold: ab")
    from .kinds import controller_kind, machine_kind  # the kinds say what they model

    if controller_kind(sc).switches:
        raise ScenarioError("inverter.modulation", f"carrier does not apply to controller.type "
                            f"{sc.controller.type} (it applies switching states itself)")
    if not machine_kind(sc).carrier:
        raise ScenarioError("inverter.modulation", "carrier is only modelled for machine.type "
                            "pmsm without machine.saturation_q")
