"""Run summary: step metrics of the scenario's signal, computed from recorded signals.

``signals`` has the layout of ``drive_ros.bag.reader.read_signals`` (``{topic: {"t": ns, ...}}``),
so the same function serves a bag of a graph run and the in-process stepper's collector.
"""
from __future__ import annotations

import math

import numpy as np

from .metrics import rms, step_metrics

# metrics.signal -> (actual topic, field, reference topic, field, unit)
SIGNALS = {
    "i_d": ("i_s_dq", "x", "i_s_dq_ref", "x", "A"),
    "i_q": ("i_s_dq", "y", "i_s_dq_ref", "y", "A"),
    "torque": ("rotor_state", "effort", "rotor_ref", "effort", "N·m"),
    "speed": ("rotor_state", "velocity", "rotor_ref", "velocity", "rad/s"),
}


def _finite_or_none(x):
    return None if x is None or not math.isfinite(x) else float(x)


def step_summary(sc: dict, signals: dict) -> dict:
    """Step metrics of ``metrics.signal`` against its reference (NaN → null)."""
    name = sc["metrics"]["signal"]
    topic, field, ref_topic, ref_field, unit = SIGNALS[name]
    if topic not in signals or ref_topic not in signals:
        return {"signal": name, "error": "signal not recorded"}
    t = signals[topic]["t"] / 1e9
    y = signals[topic][field]
    t_ref = signals[ref_topic]["t"] / 1e9
    ref = signals[ref_topic][ref_field]
    t_step = sc["metrics"]["t_step"]
    if t_step is None:
        change = np.flatnonzero(np.diff(ref) != 0.0)
        if change.size == 0:
            return {"signal": name, "unit": unit, "error": "reference has no step"}
        t_step = float(t_ref[change[0] + 1])
    before = ref[t_ref < t_step]
    y0 = float(before[-1]) if before.size else float(ref[0])
    y1 = float(ref[-1])
    out = {"signal": name, "unit": unit, "t_step": t_step, "initial": y0, "final": y1}
    if y1 == y0:
        out["error"] = "reference ends where it started"
        return out
    m = step_metrics(t, y, t_step, y_final=y1, y_initial=y0)
    out.update({k: _finite_or_none(v) for k, v in m.items()})
    return out


def voltage_summary(signals: dict) -> dict:
    if "u_s_ab_applied" not in signals:
        return {}
    u = signals["u_s_ab_applied"]
    mag = np.hypot(u["x"], u["y"])
    return {"u_applied_max_V": float(mag.max()), "u_applied_rms_V": rms(mag)}
