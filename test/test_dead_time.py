"""Inverter interlocking (dead) time, ``inverter.dead_time``: the averaged error against its closed
form, per leg and as a space vector, and on the bench (steady-state current of a held voltage)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.bench import PlantStage
from drive_ros.core.inverter import DeadTime
from drive_ros.core.stepper import SignalCollector, run

from conftest import SCENARIOS

T_D, T_S, U_DC = 2e-6, 62.5e-6, 560.0
K = T_D / T_S * U_DC  # 17.92 V per leg


def test_leg_error_is_minus_sign_of_the_current_times_td_over_ts_times_udc():
    dt = DeadTime(T_D, T_S, U_DC)
    np.testing.assert_allclose(dt.leg_errors([3.0, -1.0, -2.0]), [-K, K, K])
    np.testing.assert_allclose(dt.leg_errors([0.0, 1.0, -1.0]), [0.0, -K, K])  # i = 0: none


@pytest.mark.parametrize("angle_deg", [10, 50, 100, 170, 200, 290, 350])
def test_space_vector_error_has_magnitude_four_thirds_k_against_the_sector(angle_deg):
    """Away from the zero crossings |e| = (4/3) k, pointing against the current's sector centre
    (the nearest of the directions 0°, 60°, ... of the sign pattern)."""
    a = math.radians(angle_deg)
    i_abc = [math.cos(a - j * 2 * math.pi / 3) for j in range(3)]
    e = DeadTime(T_D, T_S, U_DC).error_ab(i_abc)
    assert math.hypot(*e) == pytest.approx(4.0 / 3.0 * K)
    centre = round(angle_deg / 60.0) * 60.0
    assert math.degrees(math.atan2(-e[1], -e[0])) % 360 == pytest.approx(centre % 360, abs=1e-9)


def test_compensation_removes_the_error_unless_the_sign_changed():
    dt = DeadTime(T_D, T_S, U_DC, compensated=True)
    np.testing.assert_allclose(dt.error_ab([2.0, -1.0, -1.0], [1.5, -0.2, -1.3]), 0.0,
                               atol=1e-12)
    # phase b crossed zero since the compensating sample: its leg is wrong by 2 k
    np.testing.assert_allclose(dt.leg_errors([2.0, 0.5, -2.5], [1.5, -0.2, -1.3]),
                               [0.0, -2 * K, 0.0])


@pytest.mark.parametrize("kw", [dict(t_d=-1e-6), dict(t_d=T_S), dict(T_sw=0.0),
                                dict(u_dc=float("nan"))])
def test_bad_arguments_are_rejected(kw):
    args = dict(t_d=T_D, T_sw=T_S, u_dc=U_DC) | kw
    with pytest.raises(ValueError):
        DeadTime(**args)


def _held_voltage_run(*sets):
    raw = dict(name="dt", T_s=T_S, duration=0.06, inverter={"limit": "circle", "u_max": 220.0,
                                                           "u_dc": U_DC, "hold": "ab"},
               load={"mode": "speed", "speed_rpm": 0},
               controller={"type": "openloop", "openloop": {"frame": "ab", "u_1": 40.0,
                                                            "u_2": 0.0}})
    for s in sets:
        scenario.apply_override(raw, s)
    sc = scenario.validate(raw)
    col = SignalCollector(sc)
    run(sc, sink=col)
    return sc, col.signals()


def test_a_held_voltage_drives_the_current_of_the_voltage_minus_the_dead_time_error():
    """Standstill, 40 V held on α: the current settles at (40 V − (4/3) k)/R_s along α (the d
    axis at θ = 0), and the applied voltage topic shows the error; compensated (the current
    never changes sign) the current is 40 V/R_s."""
    sc, sig = _held_voltage_run("inverter.dead_time=2e-6")
    R = sc.machine.params.R_s
    assert sig["i_s_dq"]["x"][-1] == pytest.approx((40.0 - 4.0 / 3.0 * K) / R, rel=1e-3)
    assert sig["u_s_ab_applied"]["x"][-1] == pytest.approx(40.0 - 4.0 / 3.0 * K, rel=1e-9)
    assert abs(sig["i_s_dq"]["y"][-1]) < 1e-9
    _, comp = _held_voltage_run("inverter.dead_time=2e-6", "inverter.dead_time_compensation=true")
    assert comp["i_s_dq"]["x"][-1] == pytest.approx(40.0 / R, rel=1e-3)
    _, ideal = _held_voltage_run()
    assert ideal["i_s_dq"]["x"][-1] == pytest.approx(40.0 / R, rel=1e-3)


def test_dead_time_needs_the_dc_link_voltage():
    with pytest.raises(scenario.ScenarioError, match="^inverter.u_dc: is required with"):
        scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml", ["inverter.dead_time=2e-6"])


def test_without_dead_time_the_bench_is_unchanged():
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml")
    assert PlantStage(sc).dead_time is None
