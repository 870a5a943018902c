"""Space-vector transforms (amplitude-invariant Clarke, Park).

Conventions (seed section 2.1/2.2): peak-valued space vectors, so a balanced three-phase set of
amplitude ``I`` maps to an αβ vector of length ``I``; the zero-sequence component is dropped.
The dq frame is the rotor frame with the d axis on the PM flux; ``theta_el = n_p * theta_m`` (rad)
is the angle from the α axis to the d axis.
"""
from __future__ import annotations

import math

import numpy as np

_SQRT3 = math.sqrt(3.0)
_HALF_SQRT3 = 0.5 * _SQRT3
_ndarray = np.ndarray
_empty = np.empty

# The transforms take any indexable input; a 1-D numpy array (the common case) is read through
# ``tolist()``, which is several times cheaper than indexing it element by element. The arithmetic
# is the same in both cases.


def rot(theta: float) -> np.ndarray:
    """Rotation matrix ``[[cos, -sin], [sin, cos]]`` by ``theta`` (rad), shape (2, 2)."""
    c, s = math.cos(theta), math.sin(theta)
    m = _empty((2, 2))  # filled element by element: cheaper than np.array of nested lists
    m[0, 0] = c
    m[0, 1] = -s
    m[1, 0] = s
    m[1, 1] = c
    return m


def abc_to_ab(x_abc) -> np.ndarray:
    """Amplitude-invariant Clarke transform, shape (3,) -> (2,); zero sequence dropped."""
    if type(x_abc) is _ndarray and x_abc.ndim == 1:
        x_abc = x_abc.tolist()
    a, b, c = x_abc
    a, b, c = float(a), float(b), float(c)
    return np.array([(2.0 * a - b - c) / 3.0, (b - c) / _SQRT3])


def ab_to_abc(x_ab) -> np.ndarray:
    """Inverse amplitude-invariant Clarke transform (zero sequence 0), shape (2,) -> (3,)."""
    if type(x_ab) is _ndarray and x_ab.ndim == 1:
        x_ab = x_ab.tolist()
    al, be = float(x_ab[0]), float(x_ab[1])
    return np.array([al, -0.5 * al + _HALF_SQRT3 * be, -0.5 * al - _HALF_SQRT3 * be])


def ab_to_dq(x_ab, theta_el: float) -> np.ndarray:
    """Stationary αβ -> rotor dq: ``rot(-theta_el) @ x_ab``, shape (2,)."""
    c, s = math.cos(theta_el), math.sin(theta_el)
    if type(x_ab) is _ndarray and x_ab.ndim == 1:
        x_ab = x_ab.tolist()
    al, be = float(x_ab[0]), float(x_ab[1])
    return np.array([c * al + s * be, -s * al + c * be])


def dq_to_abc(d: float, q: float, theta_el: float) -> np.ndarray:
    """Rotor dq -> phases abc (zero sequence 0), shape (3,): ``ab_to_abc(dq_to_ab(...))`` in one
    step, the same arithmetic (the plants' analog currents)."""
    c, s = math.cos(theta_el), math.sin(theta_el)
    al, be = c * d - s * q, s * d + c * q
    h_a, h_b = -0.5 * al, _HALF_SQRT3 * be
    return np.array([al, h_a + h_b, h_a - h_b])


def dq_to_ab(x_dq, theta_el: float) -> np.ndarray:
    """Rotor dq -> stationary αβ: ``rot(theta_el) @ x_dq``, shape (2,)."""
    c, s = math.cos(theta_el), math.sin(theta_el)
    if type(x_dq) is _ndarray and x_dq.ndim == 1:
        x_dq = x_dq.tolist()
    d, q = float(x_dq[0]), float(x_dq[1])
    return np.array([c * d - s * q, s * d + c * q])
