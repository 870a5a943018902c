"""PNG plot of a run: currents with references, voltages, speed and torque."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def plot_signals(signals: dict, out: Path, title: str = "") -> Path:
    """Write a 3-panel figure (i_dq with refs and measurement, u_dq, speed/torque) to ``out``."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ms = lambda topic: signals[topic]["t"] / 1e6  # noqa: E731  (ns -> ms)
    ax = axes[0]
    for topic, style, label in (("i_s_dq", "-", "true"), ("i_s_dq_meas", ".", "measured"),
                                ("i_s_dq_ref", "--", "reference")):
        if topic in signals:
            s = signals[topic]
            ax.plot(ms(topic), s["x"], style, ms=2, label=f"i_d {label}")
            ax.plot(ms(topic), s["y"], style, ms=2, label=f"i_q {label}")
    ax.set_ylabel("current (A)")
    ax.legend(ncol=3, fontsize=8)
    ax = axes[1]
    for topic, style, label in (("u_s_dq_applied", "-", "applied (period mean)"),
                                ("u_s_dq_cmd", ":", "command")):
        if topic in signals:
            s = signals[topic]
            ax.step(ms(topic), s["x"], style, where="post", label=f"u_d {label}")
            ax.step(ms(topic), s["y"], style, where="post", label=f"u_q {label}")
    ax.set_ylabel("voltage (V)")
    ax.legend(ncol=2, fontsize=8)
    ax = axes[2]
    if "rotor_state" in signals:
        s = signals["rotor_state"]
        ax.plot(ms("rotor_state"), s["effort"], label="torque τ_M (N·m)")
        ax2 = ax.twinx()
        ax2.plot(ms("rotor_state"), s["velocity"] * 60 / (2 * 3.141592653589793), "k--",
                 label="speed (rpm)")
        ax2.set_ylabel("speed (rpm)")
        ax2.legend(loc="lower right", fontsize=8)
    if "rotor_ref" in signals:
        s = signals["rotor_ref"]
        ax.step(ms("rotor_ref"), s["effort"], ":", where="post", label="torque reference")
    ax.set_ylabel("torque (N·m)")
    ax.set_xlabel("time (ms)")
    ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
