"""The deadbeat family through the bench: analysis (Appendix D) vs simulation, sweeps, CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.analysis import deadbeat_loop as dl
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.sweep import evaluate, parse_grid, run_sweep

from conftest import run_cli

T_S, R, L = 62.5e-6, 0.92, 7.2e-3
BASE = {
    "name": "deadbeat_rl", "T_s": T_S, "duration": 0.01,
    "inverter": {"limit": "circle", "u_max": 220.0, "hold": "ab"},
    "load": {"mode": "speed", "speed_rpm": 0.0},  # standstill: the RL-equivalent case
    "controller": {"type": "deadbeat", "deadbeat": {"q": 1.0, "estimator": False}},
    "references": {"i_q": [[0.0, 0.0], [0.002, 0.05]]},  # small: the linear range
}


@pytest.fixture
def base(scenario_file):
    return scenario_file(BASE, "deadbeat_rl.yaml")


def q_response(sc):
    c = SignalCollector(sc)
    run(sc, sink=c)
    sig = c.signals()
    ref = sig["i_s_dq_ref"]["y"]
    k0 = int(np.flatnonzero(np.diff(ref))[0] + 1)
    return sig, sig["i_s_dq"]["y"], k0, float(ref[-1])


@pytest.mark.parametrize("q, estimator, T_LP, ratio, r_ratio", [
    (1.0, False, None, 1.0, 1.0), (1.0, False, None, 1.7, 1.0), (0.5, False, None, 2.5, 1.0),
    (1.0, True, 3 * T_S, 1.5, 1.0), (0.5, True, 3 * T_S, 0.5, 10.0), (0.0, True, 3 * T_S, 1.7, 0.1),
    (0.5, True, 2e-3, 1.7, 1.0)])
def test_bench_step_equals_the_analytical_closed_loop(base, q, estimator, T_LP, ratio, r_ratio):
    """Appendix D transfer functions (derived from the block equations) against the bench (PMSM at
    standstill, lockstep graph timing): with the exact ZOH plant row to 1e-6 of the step; with the
    seed's Euler plant row (3.45) to 3 % (the O(T_s R/L) difference, amplified by model error)."""
    sc = scenario.load(base, [f"controller.deadbeat.q={q}",
                              f"controller.deadbeat.estimator={str(estimator).lower()}",
                              f"controller.deadbeat.T_LP={T_LP if T_LP else 'null'}",
                              f"controller.scale.L_q={ratio}", f"controller.scale.R_s={r_ratio}"])
    _, y, k0, h = q_response(sc)
    for plant, tol in (("exact", 1e-6), ("euler", 0.03)):
        num, den = dl.deadbeat_tf(T_S, R, L, r_ratio * R, ratio * L, q, estimator, T_LP, plant)
        # the TF counts from the voltage that first sees the reference (t_k0+1), see deadbeat.py
        y_tf = h * dl.step_response(num, den, len(y) - k0 - 1)
        assert np.max(np.abs(y[k0 + 1:] - y_tf)) < tol * h, plant


def test_with_correct_parameters_the_reference_is_reached_two_periods_later(base):
    sc = scenario.load(base)
    _, y, k0, h = q_response(sc)
    # within T_s R/(2L) = 0.4 %: the controller's Euler model (4.2) vs the exact plant
    assert y[k0 + 1] == 0.0 and y[k0 + 2] == pytest.approx(h, rel=5e-3)


@pytest.mark.parametrize("q, estimator, T_LP", [(1.0, False, None), (1.0, True, 3 * T_S),
                                                (0.5, False, None)])
def test_stability_limit_by_simulation_matches_the_analysis(base, q, estimator, T_LP):
    limit = dl.stability_limit("L_hat_over_L", T_S, R, L, R, L, q, estimator, T_LP)
    over = [f"controller.deadbeat.q={q}", f"controller.deadbeat.estimator={str(estimator).lower()}",
            f"controller.deadbeat.T_LP={T_LP if T_LP else 'null'}", "duration=0.006"]
    below = evaluate(scenario.load(base, [*over, f"controller.scale.L_q={limit - 0.1}"]))
    above = evaluate(scenario.load(base, [*over, f"controller.scale.L_q={limit + 0.1}"]))
    assert below["growth"] < 1.0 < above["growth"], (limit, below["growth"], above["growth"])


def test_sweep_writes_table_and_plot_and_finds_the_conventional_limit(base, tmp_path):
    grid = parse_grid(["controller.scale.L_q=1.9,2.1", "controller.deadbeat.q=1,0.5"])
    rows = run_sweep(base, grid, tmp_path / "sw", ["duration=0.006"], jobs=2)
    stable = {(r["controller.scale.L_q"], r["controller.deadbeat.q"]): r["stable"] for r in rows}
    assert stable == {(1.9, 1): True, (2.1, 1): False, (1.9, 0.5): True, (2.1, 0.5): True}
    assert (tmp_path / "sw" / "sweep.png").stat().st_size > 10_000
    assert (tmp_path / "sw" / "sweep.csv").read_text().count("\n") == 5
    assert "| controller.scale.L_q |" in (tmp_path / "sw" / "sweep.md").read_text()


def test_sweep_cli_rejects_a_bad_axis(base, tmp_path):
    proc = run_cli("sweep", base, "--grid", "controller.scale.L_x=1,2", "--out", tmp_path / "o",
                   check=False)
    assert proc.returncode == 2 and "controller.scale.L_x" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_analyze_cli_reports_limit_and_draws_the_seed_pole_map(tmp_path):
    png = tmp_path / "fig4_9.png"
    out = json.loads(run_cli("analyze", "deadbeat", "--q", "0.5", "--no-estimator",
                             "--pole-map", png, "--figure", "4.9").stdout)
    assert out["stability_limit_L_hat_over_L"] == pytest.approx(3.0, abs=0.03)  # Δ = 1/q
    assert out["step_response"][:3] == pytest.approx([0.0, 1.0, 1.0], abs=1e-2)
    assert png.stat().st_size > 20_000
    pi = json.loads(run_cli("analyze", "pi").stdout)
    assert pi["stability_limit_L_hat_over_L"] == pytest.approx(3.52, abs=0.01)
