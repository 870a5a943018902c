"""Fig. 6.9 flywheel cycle: the speed loop is tuned on its whole lag and cruises steadily.

The optimizer's torque transient (6.23) puts a first-order lag 1/λ = 5 ms between the speed PI's
τ* and the air-gap torque. A symmetric optimum on the current loop alone (T_σ = 1.5 ms) has no
phase margin left with it and limit-cycles at about 40 Hz between the ±12 N·m limits; with T_σ
including 1/λ the cruise torque is the bearing friction with a small ripple.
"""
from __future__ import annotations

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.bench import SpeedStage
from drive_ros.core.control.speed import SpeedPI
from drive_ros.core.model import Metrics, Scenario
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import cruise_summary

from conftest import SCENARIOS

FLYWHEELS = ["fig6_9a_flywheel_dynamic", "fig6_9b_flywheel_steady_state", "fig6_9c_flywheel_rated"]
CRUISE = "duration=1.3"  # to the middle of the d = 0.3 cruise (1.075 s ... 1.725 s)


@pytest.mark.parametrize("name", FLYWHEELS)
def test_speed_gains_are_the_symmetric_optimum_on_the_whole_lag(name):
    sc = scenario.load(SCENARIOS / f"{name}.yaml")
    c = sc.speed_control
    T_speed = c.decimation * sc.T_s
    lag = 1.0 / sc.controller.im.optimizer.lam                # (6.23)
    T_sigma = T_speed + 4.0 * sc.T_s + lag   # speed sampling + current loop + torque transient
    so = SpeedPI.symmetric_optimum(sc.load.J, T_sigma, T_speed, c.tau_max)
    assert c.K_p == pytest.approx(so.K_p, rel=1e-12)
    assert c.T_i == pytest.approx(so.T_i, rel=1e-12)
    # the bench's default rule (gains left out) includes the lag too
    auto = SpeedStage(scenario.load(SCENARIOS / f"{name}.yaml",
                                    ["speed_control.K_p=null", "speed_control.T_i=null"])).pi
    assert (auto.K_p, auto.T_i) == pytest.approx((so.K_p, so.T_i), rel=1e-12)


def _cruise(name: str, *sets: str) -> dict:
    sc = scenario.load(SCENARIOS / f"{name}.yaml", [CRUISE, *sets])
    col = SignalCollector(sc)
    run(sc, sink=col)
    return cruise_summary(sc, col.signals())


def test_cruise_is_steady_and_the_old_tuning_limit_cycles():
    good = _cruise("fig6_9c_flywheel_rated")
    assert good["window_s"][0] == pytest.approx(1.075, abs=1e-3)
    # the bearing friction b ω at 1536 rpm: 0.0037 · 160.8 = 0.60 N·m
    assert good["torque_mean_Nm"] == pytest.approx(0.0037 * 160.85, rel=0.05)
    assert good["ripple_to_mean"] < 0.1
    assert good["torque_ref_max_Nm"] < 0.2 * 12.0
    sc = scenario.load(SCENARIOS / "fig6_9c_flywheel_rated.yaml")
    c = sc.speed_control
    T_speed = c.decimation * sc.T_s
    so = SpeedPI.symmetric_optimum(sc.load.J, T_speed + 4.0 * sc.T_s, T_speed,
                                   c.tau_max)              # the old tuning: 1/λ left out
    old = _cruise("fig6_9c_flywheel_rated", f"speed_control.K_p={so.K_p!r}",
                  f"speed_control.T_i={so.T_i!r}")
    assert old["ripple_to_mean"] > 3.0                        # ±5 N·m around 0.6 N·m
    assert old["torque_ref_max_Nm"] == pytest.approx(12.0)    # τ* hits its limit
    assert 30.0 < old["ripple_peak_Hz"] < 50.0


def _signals(t, w_ref, tau, T_s):
    t_ns = np.round(np.asarray(t) * 1e9).astype(np.int64)
    return {"rotor_ref": {"t": t_ns, "velocity": np.asarray(w_ref, float),
                          "effort": np.asarray(tau, float)},
            "rotor_state": {"t": t_ns, "effort": np.asarray(tau, float)}}


def test_cruise_summary_against_a_closed_form():
    """A plateau of the speed reference with torque 2 + 0.5 sin(2π 50 t): mean 2, RMS 0.5/√2,
    peak-to-peak 1, peak at 50 Hz; the ramps before and after are left out."""
    T_s = 1e-4
    t = np.arange(0, 1.0, T_s)
    w_ref = np.interp(t, [0, 0.2, 0.8, 1.0], [0, 100, 100, 0])
    tau = np.where((t >= 0.2) & (t <= 0.8), 2.0 + 0.5 * np.sin(2 * np.pi * 50 * t), 9.0)
    sc = Scenario(T_s=T_s, metrics=Metrics(window=0.1))
    c = cruise_summary(sc, _signals(t, w_ref, tau, T_s))
    assert c["window_s"] == pytest.approx([0.3, 0.8], abs=T_s)
    assert c["torque_mean_Nm"] == pytest.approx(2.0, abs=1e-3)
    assert c["torque_rms_Nm"] == pytest.approx(0.5 / np.sqrt(2), rel=1e-2)
    assert c["torque_p2p_Nm"] == pytest.approx(1.0, rel=1e-3)
    assert c["ripple_peak_Hz"] == pytest.approx(50.0, abs=2.0)
    assert c["torque_ref_max_Nm"] == pytest.approx(2.5, abs=1e-3)
    flat = cruise_summary(sc, _signals(t, np.zeros_like(t), tau, T_s))
    assert "error" in flat
