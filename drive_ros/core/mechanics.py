"""Mechanical side of the test bench: imposed speed (load drive in speed mode) or inertia (2.11).

Both classes give the plant the same small interface:

- ``imposed`` (bool): True if the speed is a prescribed function of time;
- ``speed_constant_on(t0_ns, t1_ns)``: True if the speed is constant on ``[t0_ns, t1_ns)``
  independently of the electrical state (then the electrical model is linear and solved exactly);
- ``breakpoints(t0_ns, t1_ns)``: the profile's breakpoints strictly inside the interval, where the
  plant splits its integration;
- ``affine(t0_ns, t1_ns)``: ``(value at t0, slope per s)`` of the driving profile on a segment
  without inner breakpoints (the profile is affine there).

Times are integer ns, as in :mod:`drive_ros.core.profiles`.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from .params import _finite
from .profiles import Profile


def _check_profile(profile, field: str) -> None:
    if not isinstance(profile, Profile):
        raise ValueError(f"{field}: must be a Profile, got {type(profile).__name__}")


def _real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _breakpoints(profile: Profile, t0_ns: int, t1_ns: int) -> tuple[int, ...]:
    return tuple(sorted({t for t in profile.times_ns if t0_ns < t < t1_ns}))


def _affine(profile: Profile, t0_ns: int, t1_ns: int) -> tuple[float, float]:
    v0 = profile.value(t0_ns)
    if profile.interp == "step":
        return v0, 0.0
    return v0, (profile.value(t1_ns) - v0) / ((t1_ns - t0_ns) * 1e-9)


class ImposedSpeed:
    """Speed imposed by the load drive (speed mode), the seed's test-bench setting.

    Parameters
    ----------
    profile : Profile
        Mechanical speed ``omega_M(t)`` (rad/s).
    """

    imposed = True

    def __init__(self, profile: Profile):
        _check_profile(profile, "profile")
        self.profile = profile

    def omega_at(self, t_ns: int) -> float:
        """Imposed mechanical speed (rad/s) at ``t_ns`` (ns)."""
        return self.profile.value(t_ns)

    def speed_constant_on(self, t0_ns: int, t1_ns: int) -> bool:
        """True if the imposed speed is constant on ``[t0_ns, t1_ns)``."""
        return self.profile.is_constant_on(t0_ns, t1_ns)

    def breakpoints(self, t0_ns: int, t1_ns: int) -> tuple[int, ...]:
        """Speed-profile breakpoints strictly inside ``(t0_ns, t1_ns)`` (ns)."""
        return _breakpoints(self.profile, t0_ns, t1_ns)

    def affine(self, t0_ns: int, t1_ns: int) -> tuple[float, float]:
        """``(omega_M(t0) in rad/s, d omega_M/dt in rad/s²)`` on a breakpoint-free segment."""
        return _affine(self.profile, t0_ns, t1_ns)


class InertiaLoad:
    """Free shaft with inertia, load torque and viscous friction, (2.11) extended:

    ``J d omega_M/dt = tau_M - tau_L(t) - friction * omega_M``.

    Parameters
    ----------
    J : float
        Moment of inertia Θ (kg·m²), > 0.
    load_torque : Profile
        Load torque ``tau_L(t)`` (N·m), positive opposing positive motor torque.
    friction : float
        Viscous friction coefficient (N·m·s/rad), ≥ 0.
    """

    imposed = False

    def __init__(self, J: float, load_torque: Profile, friction: float = 0.0):
        if not (_real(J) and math.isfinite(J) and J > 0):
            raise ValueError(f"J: must be a finite number > 0, got {J!r}")
        if not (_real(friction) and math.isfinite(friction) and friction >= 0):
            raise ValueError(f"friction: must be a finite number >= 0, got {friction!r}")
        _check_profile(load_torque, "load_torque")
        self.J = float(J)
        self.load_torque = load_torque
        self.friction = float(friction)

    def speed_constant_on(self, t0_ns: int, t1_ns: int) -> bool:
        """Always False: the speed depends on the electrical torque."""
        return False

    def breakpoints(self, t0_ns: int, t1_ns: int) -> tuple[int, ...]:
        """Load-torque breakpoints strictly inside ``(t0_ns, t1_ns)`` (ns)."""
        return _breakpoints(self.load_torque, t0_ns, t1_ns)

    def affine(self, t0_ns: int, t1_ns: int) -> tuple[float, float]:
        """``(tau_L(t0) in N·m, d tau_L/dt in N·m/s)`` on a breakpoint-free segment."""
        return _affine(self.load_torque, t0_ns, t1_ns)

    def omega_dot(self, tau_m: float, tau_l: float, omega_m: float) -> float:
        """Mechanical acceleration (rad/s²) from (2.11) with viscous friction."""
        return (tau_m - tau_l - self.friction * omega_m) / self.J


# -- argument checks shared by the plants (drive_ros.core.pmsm, im, synrm, fcs) ----------------

_F8 = np.dtype(np.float64)

MAX_SUBSTEPS = 10_000
"""Most RK4 sub-steps a plant takes for one segment of a period (bounded work per period).

Scenario validation rejects parameters whose step rule needs more in some period (each plant's
``period_substeps``); :func:`rk4_substeps` stops a state that needs more at run time."""


def rk4_substeps(x: float) -> int:
    """Sub-step count ``max(1, ceil(x))`` of an RK4 segment, ``x`` the segment length over the
    step length the plant's rule allows; ArithmeticError if ``x`` exceeds MAX_SUBSTEPS (or is
    not a number): the state moves too fast to integrate in bounded work."""
    if not x <= MAX_SUBSTEPS:
        raise ArithmeticError(f"the plant state needs {x:.3g} RK4 sub-steps in one period (at "
                              f"most {MAX_SUBSTEPS}): it moves too fast to integrate")
    return max(1, math.ceil(x))


def plant_period_ns(T_s) -> int:
    """The sampling period ``T_s`` (s) as a whole number of ns; ValueError naming ``T_s``."""
    if not (isinstance(T_s, (int, float)) and math.isfinite(T_s) and T_s > 0):
        raise ValueError(f"T_s: must be a finite number > 0, got {T_s!r}")
    T_s_ns = round(T_s * 1e9)
    if T_s_ns < 1 or abs(T_s * 1e9 - T_s_ns) > 1e-5:
        raise ValueError(f"T_s: must be a whole number of ns, got {T_s!r} s")
    return int(T_s_ns)


def initial_speed(mechanics, omega_m0) -> float:
    """Initial mechanical speed (rad/s) of a plant on ``mechanics``: the imposed speed at t = 0
    (``omega_m0`` must be None or equal), else ``omega_m0`` or 0; ValueError naming the field."""
    if not isinstance(mechanics, (ImposedSpeed, InertiaLoad)):
        raise ValueError("mechanics: must be an ImposedSpeed or an InertiaLoad")
    if mechanics.imposed:
        w0 = mechanics.omega_at(0)
        if omega_m0 is not None and float(omega_m0) != w0:
            raise ValueError(f"omega_m0: the speed is imposed ({w0} rad/s at t = 0)")
        return w0
    w0 = 0.0 if omega_m0 is None else float(omega_m0)
    if not math.isfinite(w0):
        raise ValueError("omega_m0: must be finite")
    return w0


def finite_pair(x, field: str, unit: str = "") -> tuple[float, float]:
    """Two finite floats from ``x`` (a float64 array of shape (2,) takes the fast path);
    ValueError ``"<field>: must be two finite numbers (<unit>)"`` otherwise."""
    if not (type(x) is np.ndarray and x.dtype is _F8 and x.shape == (2,)):
        x = np.array(x, dtype=float)
        if x.shape != (2,):
            raise ValueError(f"{field}: must be two finite numbers{f' ({unit})' if unit else ''}")
    a, b = x.tolist()
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{field}: must be two finite numbers{f' ({unit})' if unit else ''}")
    return a, b


HOLDS = ("ab", "dq")  # the frame a plant's held voltage is given in


def start_plant(plant, params, kind: type, T_s, mechanics, theta_m0, omega_m0,
                hold: str | None = None) -> None:
    """What every plant checks and sets first: ``params`` (of class ``kind``), ``T_s_ns`` and
    ``T_s`` (:func:`plant_period_ns`), ``omega_m`` (rad/s, :func:`initial_speed`), ``hold`` (one
    of :data:`HOLDS`, if the plant has one), ``theta_m`` (rad, finite), ``mechanics`` and
    ``t_ns = 0``; ValueError naming the field."""
    if not isinstance(params, kind):
        article = "an" if kind.__name__[0] in "AEIOU" else "a"
        raise ValueError(f"params: must be {article} {kind.__name__}")
    plant.T_s_ns = plant_period_ns(T_s)
    plant.T_s = plant.T_s_ns * 1e-9
    plant.omega_m = initial_speed(mechanics, omega_m0)
    if hold is not None:
        if hold not in HOLDS:
            raise ValueError(f"hold: must be one of {HOLDS}, got {hold!r}")
        plant.hold = hold
    if not _finite(theta_m0):
        raise ValueError("theta_m0: must be finite")
    plant.theta_m = float(theta_m0)
    plant.params, plant.mechanics, plant.t_ns = params, mechanics, 0


def step_pieces(plant, segment) -> None:
    """One period ``[t_k, t_k + T_s)`` of ``plant`` (its ``t_ns``, ``T_s_ns``, ``mechanics``):
    ``segment(ta, tb)`` on each piece (ns) between the load's speed breakpoints, then the imposed
    speed at ``t_k + T_s`` into ``plant.omega_m``, and ``plant.t_ns`` advanced."""
    t0, t1 = plant.t_ns, plant.t_ns + plant.T_s_ns
    mech = plant.mechanics
    edges = (t0, *mech.breakpoints(t0, t1), t1)
    for ta, tb in zip(edges, edges[1:]):
        segment(ta, tb)
    if mech.imposed:
        plant.omega_m = mech.omega_at(t1)
    plant.t_ns = t1


def held_voltage(u, name: str = "u") -> tuple[float, float]:
    """A plant's held voltage as two finite floats (V); ValueError naming ``name``."""
    return finite_pair(u, name, "V")
