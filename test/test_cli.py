"""The drive-ros CLI as a user calls it: info, plot, list, and the open-loop controller."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drive_ros.core import scenario
from drive_ros.core.stepper import SignalCollector, run

from conftest import SCENARIOS, run_cli


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    run_cli("run", "fig2_8a_pi_nominal", "--out", out, "--in-process")
    return out


def test_info_reports_topics_and_counts(short_run):
    info = json.loads(run_cli("info", short_run / "bag", "--json").stdout)
    assert info["topics"]["/i_s_dq"]["message_count"] == 128  # fully qualified, as ROS 2 names
    assert info["topics"]["/i_s_dq"]["type"] == "geometry_msgs/msg/Vector3Stamped"
    assert info["duration_ns"] == 128 * 62_500
    assert info["complete"] and not info["problems"] and not info["incomplete"]
    assert info["rates_hz"]["/i_s_dq"] == pytest.approx(16_000)  # 127 intervals of 62.5 µs


def test_info_prints_a_table_in_seconds_and_hertz(short_run):
    lines = run_cli("info", short_run / "bag").stdout.splitlines()
    assert lines[1].startswith("state      complete")
    assert "duration   0.008000 s" in lines
    header = next(line for line in lines if line.startswith("topic"))
    assert header.split() == ["topic", "type", "messages", "rate", "(Hz)"]
    row = next(line for line in lines if line.startswith("/i_s_dq "))
    assert row.split() == ["/i_s_dq", "geometry_msgs/msg/Vector3Stamped", "128", "16000"]


def test_plot_writes_a_png(short_run, tmp_path):
    png = tmp_path / "step.png"
    run_cli("plot", short_run / "bag", "--out", png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_list_names_every_scenario_with_its_figure():
    out = run_cli("list").stdout
    for p in SCENARIOS.glob("*.yaml"):
        assert p.stem in out
    assert "Fig. 2.8 (b)" in out


def test_existing_output_directory_is_not_overwritten_without_force(short_run):
    proc = run_cli("run", "fig2_8a_pi_nominal", "--out", short_run, "--in-process", check=False)
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert (short_run / "bag" / "metadata.yaml").exists()


def test_openloop_voltage_step_gives_the_rl_step_response():
    """Open-loop dq voltage step at standstill (identification experiment): i_q follows the
    closed-form RL response (2.31) exactly, starting at the scheduled instant (no delay)."""
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml", [
        "controller.type=openloop", "controller.openloop.u_2=[[0,0],[0.001,10.0]]",
        "duration=0.004"])
    c = SignalCollector(sc)
    run(sc, sink=c)
    sig = c.signals()
    t = sig["i_s_dq"]["t"] / 1e9
    R, L = 0.92, 7.2e-3
    expected = np.where(t > 0.001, 10.0 / R * (1 - np.exp(-(t - 0.001) * R / L)), 0.0)
    np.testing.assert_allclose(sig["i_s_dq"]["y"], expected, atol=1e-9)
    np.testing.assert_allclose(sig["i_s_dq"]["x"], 0.0, atol=1e-12)
    assert math.isclose(sig["u_s_dq_applied"]["y"][-1], 10.0)


@pytest.mark.parametrize("name", ["fig2_8a_pi_nominal", "speed_step_pi"])
def test_regress_reproduces_the_recorded_commands_bit_for_bit(name, tmp_path):
    out = tmp_path / "rec"
    run_cli("run", name, "--out", out, "--in-process", "--set", "duration=0.01",
            "--set", "sensor.noise_std=0.01")
    report = json.loads(run_cli("regress", out / "bag").stdout)
    assert report["identical"] and report["max_abs_error"] == 0.0
    assert report["topics"]["u_s_ab_cmd"]["samples"] == 160


def test_regress_reports_where_a_changed_controller_diverges(short_run):
    proc = run_cli("regress", short_run / "bag", "--set", "controller.scale.L_q=1.1", check=False)
    assert proc.returncode == 1
    report = json.loads(proc.stdout)
    cmd = report["topics"]["u_s_dq_cmd"]
    # the step at 2 ms is the first period where the gain matters (stamp t_k+1)
    assert cmd["first_divergence_s"] == pytest.approx(0.002 + 62.5e-6)
    # at least the first step's difference: 10 % of (9/8) V_R Δi* (backward-Euler PI)
    assert 0.1 * 2.0 * 7.2e-3 / (4 * 62.5e-6) * 9 / 8 <= cmd["max_abs_error"] < 20.0
