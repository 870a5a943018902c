"""Plots a drive engineer can read: what was changed, true vs measured, the voltage limit,
windows, decimation, IM flux, the torque reference that applies, standstill, titles, sweeps."""
from __future__ import annotations

import colorsys
import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.colors as mcolors  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

import drive_ros  # noqa: E402
from drive_ros import plot  # noqa: E402
from drive_ros.sweep import sweep_figure  # noqa: E402

from conftest import run_cli  # noqa: E402

STEP = "fig2_8a_pi_nominal"  # i_q step 0 -> 2 A at 2 ms, 0 rpm, duration 8 ms


@pytest.fixture(scope="module")
def wrong_L():
    return drive_ros.run(STEP, overrides={"controller.scale.L_q": 2})


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _lines(ax) -> dict:
    """Lines by label; a decimated measurement's "(1 sample in n)" left off."""
    return {line.get_label().split(" (1 sample in")[0]: line for line in ax.get_lines()}


def _hue(color) -> float:
    return colorsys.rgb_to_hsv(*mcolors.to_rgb(color))[0]


def test_labels_say_what_was_changed():
    assert plot.describe(["controller.scale.L_q=2"]) == ["L̂_q = 2 L_q"]
    assert plot.describe(["controller.scale.R_s=0.1", "controller.im.scale.L_sigma=1"]) == [
        "R̂_s = 0.1 R_s", "L̂_σ = L_σ"]
    assert plot.describe(["controller.params.L_q=0.0144"]) == ["L̂_q = 0.0144 H"]
    assert plot.describe(["controller.deadbeat.T_LP=null"]) == ["deadbeat.T_LP = 3 T_s (default)"]
    assert plot.describe(["duration=1e-3", "controller.deadbeat.q=1"]) == [
        "duration = 0.001 s", "deadbeat.q = 1"]
    assert plot.axis_label("controller.scale.L_q").startswith("L̂_q / L_q")
    assert plot.axis_label("controller.deadbeat.T_LP") == "controller.deadbeat.T_LP (s)"


def test_title_and_legend_name_the_change_instead_of_the_scenario_claim(wrong_L):
    fig = wrong_L.plot()
    title = fig._suptitle.get_text()
    assert "L̂_q = 2 L_q" in title and "nominal" not in title.replace(STEP, "")
    legend = fig.axes[0].get_legend()
    assert legend.get_title().get_text() == "changed: L̂_q = 2 L_q"
    nominal = plot.figure(wrong_L.signals, sc=wrong_L.scenario)  # no overrides: the claim
    assert "nominal parameters" in nominal._suptitle.get_text()


def test_true_and_measured_in_related_colours_with_markers_under_the_trace(wrong_L):
    ax = wrong_L.plot().axes[0]
    lines = _lines(ax)
    for axis in ("d", "q"):
        true, meas = lines[f"i_{axis} true"], lines[f"i_{axis} measured"]
        ref = lines[f"i_{axis}* reference"]
        assert true.get_linestyle() == "-" and true.get_marker() in ("None", "", None)
        assert meas.get_linestyle() == "None" and meas.get_marker() == "o"
        assert meas.get_markerfacecolor() == "none"  # hollow: the trace shows through
        assert meas.get_zorder() < true.get_zorder() < ref.get_zorder()
        assert abs(_hue(true.get_color()) - _hue(meas.get_markeredgecolor())) < 0.03
        assert mcolors.to_rgb(true.get_color()) != mcolors.to_rgb(meas.get_markeredgecolor())
    assert abs(_hue(lines["i_d true"].get_color()) - _hue(lines["i_q true"].get_color())) > 0.3


def test_voltage_limit_is_drawn_as_a_line():
    circle = drive_ros.run(STEP, overrides={"duration": 0.001})
    lines = _lines(circle.plot().axes[1])
    assert lines["voltage limit u_max = 220 V"].get_ydata()[0] == 220.0
    hexagon = drive_ros.run(STEP, overrides={"duration": 0.001, "inverter.limit": "hexagon",
                                             "inverter.u_dc": 560})
    line = next(v for k, v in _lines(hexagon.plot().axes[1]).items() if "u_dc/√3" in k)
    assert line.get_ydata()[0] == pytest.approx(560 / math.sqrt(3))


def test_window_zooms_and_step_window_brackets_the_step(wrong_L):
    fig = wrong_L.plot(window=(0.002, 0.003))
    ax = fig.axes[0]
    assert ax.get_xlim() == pytest.approx((2.0, 3.0))
    t = _lines(ax)["i_q true"].get_xdata()
    assert t[0] >= 2.0 - 0.0625 and t[-1] <= 3.0 + 0.0625 and len(t) <= 18
    t0, t1 = plot.step_window(wrong_L.signals, wrong_L.scenario)
    settle = wrong_L.summary["step"]["settling_time"]
    assert t0 < 0.002 < t0 + 0.001 and t1 == pytest.approx(0.002 + 3 * settle)
    assert wrong_L.plot(window="step").axes[0].get_xlim() == pytest.approx((t0 * 1e3, t1 * 1e3))


def test_long_records_are_mean_and_band_not_a_solid_band_of_samples():
    """10 s at 16 kHz with a 2 kHz ripple of ±1 A on a 0.5 Hz sine: the drawn line has at most
    MAX_POINTS points and follows the slow sine; the band spans the ripple."""
    n = 160_000
    t = np.arange(n, dtype=np.int64) * 62_500
    ts = t / 1e9
    slow = 3 * np.sin(2 * np.pi * 0.5 * ts)
    y = slow + np.sin(2 * np.pi * 2000 * ts + 0.3)
    vec = {"t": t, "x": np.zeros(n), "y": y, "z": np.zeros(n)}
    sig = {"i_s_dq": vec, "i_s_dq_meas": vec}
    ax = plot.figure(sig).axes[0]
    line = _lines(ax)["i_q true"]
    assert len(line.get_xdata()) <= plot.MAX_POINTS
    np.testing.assert_allclose(line.get_ydata(), np.interp(line.get_xdata() / 1e3, ts, slow),
                               atol=0.05)
    band = max(ax.collections, key=lambda c: np.ptp(c.get_paths()[0].vertices[:, 1]))
    v = band.get_paths()[0].vertices[:, 1]
    assert v.max() == pytest.approx(y.max(), abs=1e-3) and v.min() == pytest.approx(y.min(),
                                                                                abs=1e-3)
    assert y.max() > 3.9  # the band is the ripple's, ±1 A about the slow ±3 A
    markers = _lines(ax)["i_q measured"]
    assert len(markers.get_xdata()) <= plot.MAX_MARKERS


def test_im_runs_show_true_estimated_and_reference_flux():
    res = drive_ros.run("fig4_18a_im_conv_flux_step_0_45Vs", overrides={"duration": 0.02})
    fig = res.plot()
    ax = next(a for a in fig.axes if a.get_ylabel() == "rotor flux (Vs)")
    lines = _lines(ax)
    np.testing.assert_array_equal(lines["|ψ_r| true"].get_ydata(), res.signals["psi_r_ab"]["z"])
    np.testing.assert_array_equal(lines["|ψ̃_r| observer estimate"].get_ydata(),
                                  res.signals["psi_r_ab_est"]["z"])
    np.testing.assert_array_equal(lines["ψ_r* reference"].get_ydata(),
                                  res.signals["psi_r_ref"]["x"])


def test_torque_reference_where_it_applies(wrong_L):
    """An i_q step: the torque of the current reference (2.10), 1.5 n_p ψ_PM i_q* = 3.006 N·m;
    the recorded torque reference of that scenario (0) is not drawn as if it applied."""
    lines = _lines(wrong_L.plot().axes[2])
    tau = lines["τ of the current reference i* (machine model)"].get_ydata()
    assert tau[0] == 0.0 and tau[-1] == pytest.approx(1.5 * 3 * 0.334 * 2.0)
    assert not any(k.startswith("torque reference") for k in lines)
    torque_mode = drive_ros.run("demo", overrides={"duration": 0.042})
    lines = _lines(torque_mode.plot().axes[2])
    assert lines["torque reference τ*"].get_ydata()[-1] == 5.0


def test_standstill_has_no_speed_axis_of_a_flat_line(wrong_L):
    fig = wrong_L.plot()
    assert len(fig.axes) == 3  # no twin axis
    texts = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    assert "speed n = 0 rpm (constant)" in texts
    lo, hi = fig.axes[1].get_ylim()
    assert hi - lo >= 1.0
    ramp = drive_ros.run("demo", overrides={"duration": 0.01})
    assert len(ramp.plot().axes) == 4 and ramp.plot().axes[3].get_ylabel() == "speed (rpm)"
    quiet = plot.figure({"i_s_dq": {"t": np.arange(10), "x": np.full(10, 1e-13),
                                    "y": np.zeros(10), "z": np.zeros(10)}})
    lo, hi = quiet.axes[0].get_ylim()
    assert hi - lo >= 0.1  # a zero current reads as flat, not as magnified rounding


def test_titles_and_legends_are_never_cut_off(wrong_L, tmp_path):
    many = [f"controller.scale.{k}={v}" for k, v in (("L_q", 2), ("L_d", 0.5), ("R_s", 10),
                                                      ("psi_pm", 0.9))]
    many += ["controller.deadbeat.T_LP=0.002", "sensor.noise_std=0.05", "duration=0.008"]
    fig = plot.figure(wrong_L.signals, sc=wrong_L.scenario, overrides=many)
    fig.savefig(tmp_path / "t.png", dpi=60)
    box = fig.bbox
    title = fig._suptitle.get_window_extent()
    assert title.x0 >= 0 and title.x1 <= box.x1 and title.y1 <= box.y1
    assert "\n" in fig._suptitle.get_text()  # wrapped
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            e = legend.get_window_extent()
            assert e.x0 >= 0 and e.x1 <= box.x1 + 1 and e.y0 >= -1 and e.y1 <= box.y1 + 1


def test_cli_plot_window_and_bad_window(tmp_path):
    out = tmp_path / "run"
    run_cli("run", STEP, "--in-process", "--out", out, "--set", "controller.scale.L_q=2")
    run_cli("plot", out / "bag", "--out", tmp_path / "w.png", "--window", "0.0019,0.004")
    run_cli("plot", out / "bag", "--out", tmp_path / "s.png", "--window", "step")
    assert (tmp_path / "w.png").stat().st_size > 10_000 and (tmp_path / "s.png").exists()
    assert "L̂_q = 2 L_q" in drive_ros.load_bag(out / "bag").plot()._suptitle.get_text()
    proc = run_cli("plot", out / "bag", "--out", tmp_path / "x.png", "--window", "4,2",
                   check=False)
    assert proc.returncode == 2 and "--window" in proc.stderr and not (tmp_path / "x.png").exists()


def test_sweep_plot_keeps_zero_growth_and_labels_defaults():
    rows = [{"controller.scale.L_q": x, "controller.deadbeat.T_LP": tlp, "growth": g,
             "overshoot": 10.0 * x}
            for x, tlp, g in ((1.0, None, 0.0), (1.5, None, 0.0), (2.1, None, 0.99),
                              (1.0, 0.002, 0.01), (1.5, 0.002, 0.011), (2.1, 0.002, 0.98))]
    fig = sweep_figure(rows, ["controller.scale.L_q", "controller.deadbeat.T_LP"], "fig4_3a")
    ax = fig.axes[0]
    assert ax.get_yscale() == "symlog"
    lines = _lines(ax)
    default = lines["deadbeat.T_LP = 3 T_s (default)"]
    np.testing.assert_array_equal(default.get_ydata(), [0.0, 0.0, 0.99])  # zeros drawn
    assert ax.get_ylim()[0] <= 0.0
    assert "deadbeat.T_LP = 0.002 s" in lines
    assert fig.axes[1].get_xlabel().startswith("L̂_q / L_q")
    # a null on the swept axis: categorical, labelled by what it means
    cat = sweep_figure(rows, ["controller.deadbeat.T_LP", "controller.scale.L_q"], "fig4_3a")
    labels = [t.get_text() for t in cat.axes[1].get_xticklabels()]
    assert labels == ["3 T_s (default)", "0.002 s"]

