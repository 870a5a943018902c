"""The shared RK4 (drive_ros.core.integrate) and the plant protocol.

The reference loops are written here as the plants wrote them before the integrator was shared;
the bags depend on every rounding, so the integrator must equal them bit for bit.
"""
import math

import numpy as np
import pytest

from drive_ros.core.im import TABLE_B2, IMPlant
from drive_ros.core.integrate import Plant, rk4
from drive_ros.core.mechanics import ImposedSpeed, InertiaLoad
from drive_ros.core.params import TABLE_B1
from drive_ros.core.pmsm import PMSMPlant
from drive_ros.core.pmsm_saturated import MT4_0530, SaturatedPMSMPlant
from drive_ros.core.profiles import Profile
from drive_ros.core.synrm import SynRMParams, SynRMPlant


def rhs(tau, a, b, c):
    """A nonlinear, time-varying system of three states and two quadratures."""
    return (b, -math.sin(a) + 0.3 * math.cos(7.0 * tau) - 0.1 * b * c, a * b - c,
            b * b, a * c + tau)


def reference(x, q, h, n, tau0, grouped):
    """The loop the SynRM, saturated PMSM and IM (grouped) and the PMSM (not grouped) wrote."""
    h2, h6 = 0.5 * h, h / 6.0
    y = [*x, *q]
    for k in range(n):
        tau = tau0 + k * h
        k1 = rhs(tau, *y[:3])
        k2 = rhs(tau + h2, *[xi + h2 * ki for xi, ki in zip(y[:3], k1)])
        k3 = rhs(tau + h2, *[xi + h2 * ki for xi, ki in zip(y[:3], k2)])
        k4 = rhs(tau + h, *[xi + h * ki for xi, ki in zip(y[:3], k3)])
        if grouped:
            y = [yi + h6 * (a + 2.0 * (b + c) + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
        else:
            y = [yi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                 for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
    return tuple(y)


CASES = [(1e-2, 100, 0.0), (1e-2, 100, 0.125), (3e-3, 300, 0.1)]  # (h s, n, tau0 s)
X0, Q0 = [0.7, -0.2, 0.1], [1.5, -0.25]


@pytest.mark.parametrize("grouped", [True, False])
@pytest.mark.parametrize("h, n, tau0", CASES)
def test_rk4_equals_the_plants_loops_bit_for_bit(grouped, h, n, tau0):
    got = rk4(3, 2, grouped)(rhs, h, n, tau0, None, *X0, *Q0)
    assert got == reference(X0, Q0, h, n, tau0, grouped)
    # the caller's first slope is used as given
    assert rk4(3, 2, grouped)(rhs, h, n, tau0, rhs(tau0, *X0), *X0, *Q0) == got


@pytest.mark.parametrize("h, n, tau0", CASES)
def test_the_two_weighted_sums_round_differently(h, n, tau0):
    """The flag is not cosmetic, and the cases above tell the two sums apart: they differ in the
    last bits (the bags record every bit), not in accuracy."""
    a = reference(X0, Q0, h, n, tau0, True)
    b = reference(X0, Q0, h, n, tau0, False)
    assert a != b
    assert rk4(3, 2, True)(rhs, h, n, tau0, None, *X0, *Q0) != b
    np.testing.assert_allclose(a, b, rtol=1e-12)


@pytest.mark.parametrize("grouped", [True, False])
def test_rk4_is_fourth_order(grouped):
    """Harmonic oscillator with the energy-like quadrature int x0^2 dt: the global error falls by
    ~2^4 per halved step."""
    def osc(tau, p, v):
        return v, -p, p * p

    exact = (math.cos(1.0), -math.sin(1.0), 0.5 + math.sin(2.0) / 4.0)
    errs = []
    for n in (10, 20, 40):
        y = rk4(2, 1, grouped)(osc, 1.0 / n, n, 0.0, None, 1.0, 0.0, 0.0)
        errs.append(max(abs(a - b) for a, b in zip(y, exact)))
    for e0, e1 in zip(errs, errs[1:]):
        assert 12.0 < e0 / e1 < 20.0, errs


def test_rk4_shape_is_checked():
    with pytest.raises(ValueError, match="rk4: needs m >= 1"):
        rk4(0)
    with pytest.raises(ValueError, match="rk4: needs m >= 1"):
        rk4(2, -1)


def test_every_plant_is_a_plant():
    load = InertiaLoad(2e-3, Profile.constant(0.0))
    plants = [PMSMPlant(TABLE_B1, 62.5e-6, load),
              PMSMPlant(TABLE_B1, 62.5e-6, ImposedSpeed(Profile.constant(100.0))),
              SaturatedPMSMPlant(MT4_0530, 30769e-9, load),
              SynRMPlant(SynRMParams(), 62.5e-6, load),
              IMPlant(TABLE_B2, 62.5e-6, load)]
    for plant in plants:
        assert isinstance(plant, Plant), type(plant).__name__
        t0 = plant.t_ns
        plant.step((10.0, 0.0))
        assert plant.t_ns == t0 + plant.T_s_ns
        assert set(plant.analog()) >= {"i_abc", "i_dq", "theta_m", "omega_m", "torque"}
    assert not isinstance(object(), Plant)
