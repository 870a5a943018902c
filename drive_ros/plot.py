"""Figures of a run that a drive engineer can read (``drive-ros plot``, ``Result.plot``).

Panels: currents d, q (true as lines, the A/D measurement as markers in a lighter shade of the
same colour, the references dashed); voltages d, q (applied period mean, command dotted, |u|)
with the voltage limit as a line; torque with the torque reference where it applies (in an
i_q-step scenario the torque of the current reference) and the speed when it changes; the
rotor flux for the induction machine (true, estimated, reference). The title and the legend
say what was changed from the scenario (``L̂_q = 2 L_q``). ``window`` zooms in, and a long
record is drawn as its mean with the min-max band per pixel column, never as a solid band of
samples. Times in ms on the axis, s in the API.
"""
from __future__ import annotations

import math
import os
import tempfile
import textwrap
import threading
from pathlib import Path

import numpy as np

from drive_ros.core.model import Scenario

__all__ = ["figure", "save", "plot_signals", "label", "axis_label", "describe", "step_window"]

RPM = 60.0 / (2.0 * math.pi)
MAX_POINTS = 2000  # samples of a line in view above which it is drawn as mean + min-max band
MAX_MARKERS = 100  # measurement markers in view at most (every n-th sample beyond)
# per axis: true (dark), measured (light), reference (darkest)
AXIS_COLORS = {"d": ("#1f5fae", "#8fb7e8", "#0b2a52"), "q": ("#c2391b", "#f0a58f", "#5e1a0b")}
# controller.scale.* / controller.im.scale.* / controller.params.* -> (estimate, true symbol)
SYMBOLS = {"R_s": ("R̂_s", "R_s"), "R_r": ("R̂_r", "R_r"), "L_d": ("L̂_d", "L_d"),
           "L_q": ("L̂_q", "L_q"), "L_m": ("L̂_m", "L_m"), "L_sigma": ("L̂_σ", "L_σ"),
           "psi_pm": ("ψ̂_PM", "ψ_PM")}


# -- what was changed, in words ------------------------------------------------------------------

def _field(key: str):
    """The schema field of a dotted key (None if it is not a leaf)."""
    from drive_ros.core.scenario import SCHEMA

    spec = SCHEMA
    for part in key.split("."):
        if not isinstance(spec, dict) or part not in spec:
            return None
        spec = spec[part]
    return None if isinstance(spec, dict) else spec


def _value_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def label(key: str, value) -> str:
    """A readable ``key = value``: ``L̂_q = 2 L_q`` (controller.scale.L_q = 2), ``L̂_q = 14 mH``
    style for controller.params, else the last two parts of the key with the unit, and what
    null means (``deadbeat.T_LP = 3 T_s (default)``)."""
    parts = key.split(".")
    name = parts[-1]
    if isinstance(value, (int, float)) and not isinstance(value, bool) and name in SYMBOLS:
        hat, sym = SYMBOLS[name]
        if parts[:2] == ["controller", "scale"] or parts[:3] == ["controller", "im", "scale"]:
            return f"{hat} = {sym}" if value == 1 else f"{hat} = {value:g} {sym}"
        if parts[:2] == ["controller", "params"]:
            return f"{hat} = {value:g} {_field(key).unit}"
    short = ".".join(parts[-2:])
    f = _field(key)
    if value is None:
        if f is not None and f.none:
            return f"{short} = {f.none}" + (" (default)" if f.default is None else "")
        return f"{short} = null"
    unit = f.unit if f is not None and f.unit not in ("", "–") and "," not in f.unit else ""
    return f"{short} = {_value_text(value)}{' ' + unit if unit else ''}"


def axis_label(key: str) -> str:
    """Axis label of a swept key: ``L̂_q / L_q`` for a model error, else the key with its unit."""
    parts = key.split(".")
    if parts[-1] in SYMBOLS and ("scale" in parts[:-1]):
        hat, sym = SYMBOLS[parts[-1]]
        return f"{hat} / {sym}  ({key})"
    f = _field(key)
    return f"{key} ({f.unit})" if f is not None and f.unit not in ("", "–") else key


def describe(overrides) -> list[str]:
    """Readable labels of ``key=value`` overrides (values as YAML)."""
    import yaml

    out = []
    for item in overrides:
        key, _, text = str(item).partition("=")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text
        if isinstance(value, str):
            try:
                value = float(value)  # "1e-3" (YAML 1.1 reads it as text)
            except ValueError:
                pass
        out.append(label(key.strip(), value))
    return out


# -- windows and decimation ----------------------------------------------------------------------

def step_window(signals: dict, sc: Scenario | None) -> tuple[float, float]:
    """(t0, t1) in s around the reference step of ``metrics.signal``: from shortly before the
    step (15 % of the window, at most 20 periods) to three settling times after it (at least 40
    periods), within the record."""
    from drive_ros.core.summary import step_summary

    t_end = max(float(s["t"][-1]) for s in signals.values() if len(s["t"])) / 1e9
    if sc is None:
        return 0.0, t_end
    step = step_summary(sc, signals)
    T_s = sc.T_s
    if "t_step" not in step:  # no step: the whole record
        return 0.0, t_end
    t_step = step["t_step"]
    settle = step.get("settling_time") or step.get("rise_time")
    w = max(40 * T_s, 3.0 * settle) if settle else max(40 * T_s, 0.25 * (t_end - t_step))
    return max(0.0, t_step - min(0.15 * w, 20 * T_s)), min(t_end, t_step + w)


def _in(t: np.ndarray, window) -> slice:
    if window is None:
        return slice(None)
    lo, hi = np.searchsorted(t, [window[0] * 1e9, window[1] * 1e9])
    return slice(max(0, lo - 1), hi + 1)  # one sample beyond each edge: lines reach the frame


def _line(ax, t, y, color, window, style="-", lw=1.2, label=None, steps=False, z=2):
    """A trace in the window: as it is, or as bucket mean with the min-max band."""
    sel = _in(t, window)
    t, y = t[sel] / 1e6, y[sel]
    if t.size > MAX_POINTS:
        n = int(math.ceil(t.size / (MAX_POINTS // 2)))
        m = t.size // n * n
        tb, yb = t[:m].reshape(-1, n), y[:m].reshape(-1, n)
        tm = tb.mean(axis=1)
        ax.fill_between(tm, yb.min(axis=1), yb.max(axis=1), color=color, alpha=0.25, lw=0,
                        zorder=z - 0.5)
        ax.plot(tm, yb.mean(axis=1), style, color=color, lw=lw, label=label, zorder=z)
    else:
        ax.plot(t, y, style, color=color, lw=lw, label=label, zorder=z,
                drawstyle="steps-post" if steps else "default")


def _markers(ax, t, y, color, window, label):
    sel = _in(t, window)
    t, y = t[sel] / 1e6, y[sel]
    every = max(1, int(math.ceil(t.size / MAX_MARKERS)))
    ax.plot(t[::every], y[::every], "o", ms=3.2, mfc="none", mec=color, mew=0.8, alpha=0.9,
            label=label + (f" (1 sample in {every})" if every > 1 else ""), zorder=1)


# -- the figure ----------------------------------------------------------------------------------

def _voltage_limit(sc: Scenario) -> tuple[float, str]:
    inv = sc.inverter
    if inv.limit == "circle":
        return inv.u_max, f"voltage limit u_max = {inv.u_max:g} V"
    u = inv.u_dc / math.sqrt(3.0)
    return u, f"linear limit u_dc/√3 = {u:.4g} V"


def _torque_of_current_ref(sc: Scenario, ref: dict) -> np.ndarray | None:
    """τ (N·m) that the current reference makes in the machine ((2.10), SynRM: its flux model);
    None for the IM."""
    from dataclasses import replace

    from drive_ros.core.kinds import machine_kind

    kind = machine_kind(sc)
    if not kind.external_controller:  # the IM: its dq frame is the controller's flux estimate
        return None
    p = replace(kind.params(sc), harmonics=())  # the mean torque, not its ripple
    cache: dict = {}
    out = np.empty(ref["x"].size)
    for j, key in enumerate(zip(ref["x"].tolist(), ref["y"].tolist())):
        if key not in cache:
            cache[key] = float(p.torque(key))
        out[j] = cache[key]
    return out


def _min_span(ax, floor: float, frac: float = 0.05) -> None:
    """Keep the y axis at least ``max(floor, frac·max|y|)`` high, so that a constant or nearly
    constant trace (standstill, zero current) reads as flat instead of as magnified noise."""
    lo, hi = ax.get_ylim()
    need = max(floor, frac * max(abs(lo), abs(hi)))
    if hi - lo < need:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * need, mid + 0.5 * need)


def _legend(ax, title=None):
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title=title,
                  title_fontsize=8, frameon=False)


def figure(signals: dict, sc: Scenario | None = None, overrides=(), window=None,
           title: str | None = None):
    """The run's figure (matplotlib Figure).

    Parameters
    ----------
    signals : dict
        ``read_signals`` layout.
    sc : dict, optional
        The validated scenario (voltage limit, which torque reference applies, title).
    overrides : iterable of str
        ``key=value`` changes of the run, shown in the title and the current legend.
    window : (t0, t1) in s, or "step", optional
        Zoom window; "step": :func:`step_window`.
    title : str, optional
        Replaces the generated title.
    """
    plt = pyplot()
    if window == "step":
        window = step_window(signals, sc)
    changes = describe(overrides)
    im = "psi_r_ab" in signals or "psi_r_ab_est" in signals
    n_panels = 4 if im else 3
    fig, axes = plt.subplots(n_panels, 1, figsize=(11, 2.9 * n_panels + 0.6), sharex=True,
                             layout="constrained")
    if title is None:
        name = sc.name if sc else "run"
        title = (f"{name} with {', '.join(changes)}" if changes else
                 f"{name}: {sc.reproduces}" if sc and sc.reproduces else name)
    fig.suptitle(textwrap.fill(title, 110), fontsize=11)
    _current_panel(axes[0], signals, window, ", ".join(changes) or None)
    _voltage_panel(axes[1], signals, sc, window)
    _torque_panel(axes[2], signals, sc, window)
    if im:
        _flux_panel(axes[3], signals, window)
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.5)
        ax.ticklabel_format(axis="y", useOffset=False)
    axes[-1].set_xlabel("time (ms)")
    if window is not None:
        axes[-1].set_xlim(window[0] * 1e3, window[1] * 1e3)
    return fig


def _current_panel(ax, signals, window, changed):
    for axis, field in (("d", "x"), ("q", "y")):
        true_c, meas_c, ref_c = AXIS_COLORS[axis]
        if "i_s_dq" in signals:
            s = signals["i_s_dq"]
            _line(ax, s["t"], s[field], true_c, window, label=f"i_{axis} true")
        if "i_s_dq_meas" in signals:
            s = signals["i_s_dq_meas"]
            _markers(ax, s["t"], s[field], meas_c, window, f"i_{axis} measured")
        if "i_s_dq_ref" in signals:
            s = signals["i_s_dq_ref"]
            _line(ax, s["t"], s[field], ref_c, window, "--", 1.0, f"i_{axis}* reference",
                  steps=True, z=3)
        if "i_s_dq_ref_gov" in signals:
            s = signals["i_s_dq_ref_gov"]
            _line(ax, s["t"], s[field], ref_c, window, ":", 1.0, f"i_{axis}* after governor",
                  steps=True, z=3)
    ax.set_ylabel("current (A)")
    _min_span(ax, 0.1)
    _legend(ax, textwrap.fill(f"changed: {changed}", 42) if changed else None)


def _voltage_panel(ax, signals, sc, window):
    for axis, field in (("d", "x"), ("q", "y")):
        true_c, meas_c, _ = AXIS_COLORS[axis]
        if "u_s_dq_applied" in signals:
            s = signals["u_s_dq_applied"]
            _line(ax, s["t"], s[field], true_c, window, label=f"u_{axis} applied (period mean)",
                  steps=True)
        if "u_s_dq_cmd" in signals:
            s = signals["u_s_dq_cmd"]
            _line(ax, s["t"], s[field], meas_c, window, ":", 1.2, f"u_{axis} command",
                  steps=True, z=3)
    if "u_s_ab_applied" in signals:
        s = signals["u_s_ab_applied"]
        _line(ax, s["t"], np.hypot(s["x"], s["y"]), "0.45", window, "-", 0.9, "|u| applied",
              steps=True, z=1.5)
    if sc is not None:
        u_lim, text = _voltage_limit(sc)
        ax.axhline(u_lim, color="k", ls="--", lw=0.9, label=text)
        ax.axhline(-u_lim, color="k", ls="--", lw=0.9)
    ax.set_ylabel("voltage (V)")
    _min_span(ax, 1.0)
    _legend(ax)


def _torque_panel(ax, signals, sc, window):
    if "rotor_state" in signals:
        s = signals["rotor_state"]
        _line(ax, s["t"], s["effort"], "#2a7d2e", window, label="torque τ_M (air gap)")
    ref = signals.get("rotor_ref")
    speed_mode = sc.speed_control.enabled if sc else (
        ref is not None and np.any(ref["velocity"] != 0))
    i_q_mode = sc is not None and sc.references.i_q is not None and not speed_mode
    if i_q_mode and "i_s_dq_ref" in signals:
        tau = _torque_of_current_ref(sc, signals["i_s_dq_ref"])
        if tau is not None:
            _line(ax, signals["i_s_dq_ref"]["t"], tau, "#0f3d12", window, "--", 1.0,
                  "τ of the current reference i* (machine model)", steps=True, z=3)
    elif ref is not None and (sc is not None or np.any(ref["effort"] != 0)):
        _line(ax, ref["t"], ref["effort"], "#0f3d12", window, "--", 1.0,
              "torque reference τ*" + (" (speed PI)" if speed_mode else ""), steps=True, z=3)
    ax.set_ylabel("torque (N·m)")
    _min_span(ax, 0.1)
    if "rotor_state" in signals:
        s = signals["rotor_state"]
        n = s["velocity"][_in(s["t"], window)] * RPM
        if n.size and np.ptp(n) > 1.0:
            ax2 = ax.twinx()
            _line(ax2, s["t"], s["velocity"] * RPM, "0.2", window, "-", 0.9, "speed n")
            if speed_mode and ref is not None:
                _line(ax2, ref["t"], ref["velocity"] * RPM, "0.2", window, "--", 0.9,
                      "speed reference n*", steps=True)
            ax2.set_ylabel("speed (rpm)")
            ax2.ticklabel_format(axis="y", useOffset=False)
            h2, l2 = ax2.get_legend_handles_labels()
            h1, l1 = ax.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, loc="upper left", bbox_to_anchor=(1.07, 1.0),
                      fontsize=8, frameon=False)
            return
        if n.size:  # constant speed: said in the legend, no axis of a flat line
            ax.plot([], [], " ", label=f"speed n = {np.mean(n):.5g} rpm (constant)")
    _legend(ax)


def _flux_panel(ax, signals, window):
    if "psi_r_ab" in signals:
        s = signals["psi_r_ab"]
        _line(ax, s["t"], s["z"], "#6a3d9a", window, label="|ψ_r| true")
    if "psi_r_ab_est" in signals:
        s = signals["psi_r_ab_est"]
        _line(ax, s["t"], s["z"], "#b9a2d6", window, "-.", 1.2, "|ψ̃_r| observer estimate")
    if "psi_r_ref" in signals:
        s = signals["psi_r_ref"]
        _line(ax, s["t"], s["x"], "#2f1a45", window, "--", 1.0, "ψ_r* reference", steps=True,
              z=3)
    ax.set_ylabel("rotor flux (Vs)")
    _min_span(ax, 0.01)
    _legend(ax)


def pyplot():
    """matplotlib.pyplot with the Agg backend, imported on first use (0.4 s: the commands that
    draw nothing start without it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def import_pyplot_meanwhile() -> None:
    """Begin :func:`pyplot`'s import in a thread, for a command that draws once other
    processes are done (``sweep`` while its cluster starts and runs the points: the wait
    leaves this process's core idle); the drawing thread waits for the import if it is not
    done."""
    threading.Thread(target=pyplot, name="drive-ros-pyplot", daemon=True).start()


def save(fig, out) -> Path:
    """Write ``fig`` as PNG to ``out`` (parent directories made) and close it. The PNG is
    written beside ``out`` and renamed onto it: a symbolic link at ``out`` is replaced, its
    target never written, and a failed write leaves no half file."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, dpi=110, format="png")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def plot_signals(signals: dict, out: Path, title: str | None = None, sc: Scenario | None = None,
                 overrides=(), window=None) -> Path:
    """Write the figure of a run (:func:`figure`) to the PNG ``out``."""
    return save(figure(signals, sc, overrides, window, title or None), out)
