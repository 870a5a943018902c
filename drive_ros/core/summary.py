"""Run summary: step metrics of the scenario's signal, computed from recorded signals.

``signals`` has the layout of ``drive_ros.bag.reader.read_signals`` (``{topic: {"t": ns, ...}}``),
so the same function serves a bag of a graph run and the in-process stepper's collector.
``drive-ros run`` gets them from :class:`StreamSummary`, which keeps, while the run goes, only the
columns these functions read (:func:`summary_columns`).
"""
from __future__ import annotations

import math
from array import array

import numpy as np

from .model import Scenario
from .inverter import switching_frequency
from .metrics import iq_spectrum, rms, step_metrics
from .stepper import FIELDS
from .topics import topic_table

# metrics.signal -> (actual topic, field, reference topic, field, unit)
SIGNALS = {
    "i_d": ("i_s_dq", "x", "i_s_dq_ref", "x", "A"),
    "i_q": ("i_s_dq", "y", "i_s_dq_ref", "y", "A"),
    "torque": ("rotor_state", "effort", "rotor_ref", "effort", "N·m"),
    "speed": ("rotor_state", "velocity", "rotor_ref", "velocity", "rad/s"),
    "psi_r": ("psi_r_ab", "z", "psi_r_ref", "x", "Vs"),  # induction machine
}


def _finite_or_none(x):
    return None if x is None or not math.isfinite(x) else float(x)


def step_summary(sc: Scenario, signals: dict) -> dict:
    """Step metrics of ``metrics.signal`` against its reference (NaN → null)."""
    name = sc.metrics.signal
    topic, field, ref_topic, ref_field, unit = SIGNALS[name]
    if topic not in signals or ref_topic not in signals:
        return {"signal": name, "error": "signal not recorded"}
    t = signals[topic]["t"] / 1e9
    y = signals[topic][field]
    t_ref = signals[ref_topic]["t"] / 1e9
    ref = signals[ref_topic][ref_field]
    t_step = sc.metrics.t_step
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



# -- figure metrics (chosen by the scenario's ``metrics`` flags) -----------------------------------

def _tail(sc: Scenario, signals: dict, topic: str) -> slice:
    """The last ``metrics.tail`` seconds of ``topic``: its last round(tail / T_s) samples (so a
    tail of whole harmonic periods holds whole periods)."""
    n = max(1, int(round(sc.metrics.tail / sc.T_s)))
    return slice(max(0, signals[topic]["t"].size - n), None)


def _t_step(sc: Scenario, signals: dict, ref_topic: str, ref_field: str):
    """metrics.t_step, else the time of the first change of the reference (None: no step)."""
    if sc.metrics.t_step is not None:
        return float(sc.metrics.t_step)
    ref = signals[ref_topic][ref_field]
    change = np.flatnonzero(np.diff(ref) != 0.0)
    if change.size == 0:
        return None
    return float(signals[ref_topic]["t"][change[0] + 1]) / 1e9


def ripple_summary(sc: Scenario, signals: dict) -> dict:
    """Current ripple over the last ``metrics.tail`` seconds (Fig. 2.8 d, 4.4, 4.7, 4.11, 4.13 c).

    RMS of the true i_d and i_q about their own means and their peak-to-peak values (A), the
    means (A), the frequency of the
    largest spectral line of the i_q ripple (Hz), and for the deadbeat the RMS of the disturbance
    estimate ê_q about its mean (V: the voltage that compensates the flux harmonics)."""
    if "i_s_dq" not in signals:
        return {"error": "signal not recorded"}
    tail = _tail(sc, signals, "i_s_dq")
    d, q = signals["i_s_dq"]["x"][tail], signals["i_s_dq"]["y"][tail]
    out = {"tail_s": q.size * sc.T_s}
    if q.size < 4:
        out["error"] = "tail window holds fewer than 4 samples"
        return out
    out.update({"i_d_rms_A": rms(d - d.mean()), "i_q_rms_A": rms(q - q.mean()),
                "i_d_p2p_A": float(np.ptp(d)), "i_q_p2p_A": float(np.ptp(q)),
                "i_d_mean_A": float(d.mean()), "i_q_mean_A": float(q.mean())})
    spec = np.abs(np.fft.rfft(q - q.mean()))
    out["i_q_ripple_peak_Hz"] = float(np.fft.rfftfreq(q.size, sc.T_s)[int(np.argmax(spec))])
    if "e_s_dq_est" in signals:
        e = signals["e_s_dq_est"]["y"][_tail(sc, signals, "e_s_dq_est")]
        out["e_q_rms_V"] = rms(e - e.mean())
    return out


def oscillation_summary(sc: Scenario, signals: dict) -> dict:
    """Decay of the tracking error of ``metrics.signal`` after its reference step (Fig. 2.5, 4.3,
    4.6, 4.10).

    With the two-period delay the error is the whole step until ``t_0 = t_step + 2 T_s``. From
    ``t_0`` on, ``early`` is max |y − y*| over ``[t_0, t_0 + W)`` and ``late`` over
    ``[t_0 + W, t_0 + 2W)``, ``W = metrics.window``. ``decay = late / early``: ≈ 1 an undamped
    oscillation (or a permanent offset), > 1 growing, < 1 decaying (the smaller, the better damped).
    ``sign_changes`` counts the sign changes of y − y* over ``[t_0, t_0 + 2W)``, ignoring samples
    within 5 % of the step height (0 or 1: no oscillation). ``end`` is max |y − y*| over the last
    window of the record (units of the signal).
    """
    name = sc.metrics.signal
    topic, field, ref_topic, ref_field, unit = SIGNALS[name]
    if topic not in signals or ref_topic not in signals:
        return {"signal": name, "error": "signal not recorded"}
    t_step = _t_step(sc, signals, ref_topic, ref_field)
    if t_step is None:
        return {"signal": name, "unit": unit, "error": "reference has no step"}
    W, T = sc.metrics.window, sc.T_s
    t = signals[topic]["t"] / 1e9
    t_ref = signals[ref_topic]["t"] / 1e9
    ref = np.interp(t, t_ref, signals[ref_topic][ref_field])   # same stamps: ref itself
    before = signals[ref_topic][ref_field][t_ref < t_step]
    height = abs(float(ref[-1]) - (float(before[-1]) if before.size else 0.0))
    e = signals[topic][field] - ref
    out = {"signal": name, "unit": unit, "t_step": t_step, "window_s": W}
    eps = 1e-3 * T
    t0 = t_step + 2.0 * T
    early_m = (t >= t0 - eps) & (t < t0 + W - eps)
    late_m = (t >= t0 + W - eps) & (t < t0 + 2 * W - eps)
    if not early_m.any() or not late_m.any() or t[-1] < t0 + 2 * W - T - eps:
        out["error"] = "record shorter than t_step + 2 T_s + 2 windows"
        return out
    early, late = float(np.abs(e[early_m]).max()), float(np.abs(e[late_m]).max())
    signs = np.sign(e[(early_m | late_m) & (np.abs(e) > 0.05 * height)])
    out.update({"early": early, "late": late,
                "decay": late / early if early > 0 else (0.0 if late == 0 else None),
                "sign_changes": int(np.count_nonzero(np.diff(signs) != 0)),
                "end": float(np.abs(e[t > t[-1] - W + eps]).max())})
    return out


def _available_voltage(sc: Scenario) -> tuple[float, float]:
    """(U_d, U_q) the current controller may command: the deadbeat's rectangle, else the circle."""
    from .bench import voltage_limit
    from .kinds import controller_kind

    c = sc.controller
    u_max = c.u_max if c.u_max is not None else voltage_limit(sc).inscribed_radius
    return controller_kind(sc).voltage(sc, u_max)


def ping_summary(sc: Scenario, signals: dict) -> dict:
    """Reaction to the measurement ping of ``sensor.ping`` (Fig. 4.12).

    A ping in sample n (``sensor.ping_start + j·ping_period``, seen ``sensor.extra_delay`` samples
    later) acts on the commands computed from that sample on. The reaction is the largest
    |u_cmd − u_cmd,before| of the commands stamped t_{n+1} … t_{n+w}, where u_cmd,before (stamped
    t_n) was computed from the clean sample n − 1 and w is ``metrics.window`` (at most one ping
    period). ``u_q_reaction_fraction`` is the largest q reaction over all pings divided by the
    available voltage U_q (the deadbeat's rectangle, else the voltage circle); likewise d.
    ``i_q_reaction_A`` is the largest deviation of the *true* i_q from its value at sample n.
    """
    s, T = sc.sensor, sc.T_s
    period = int(round(s.ping_period / T))
    if period == 0 or not any(s.ping):
        return {"error": "no ping configured (sensor.ping, sensor.ping_period)"}
    if "u_s_dq_cmd" not in signals or "i_s_dq" not in signals:
        return {"error": "signal not recorded"}
    T_ns = int(round(T * 1e9))
    w = max(1, min(period, int(round(sc.metrics.window / T))))
    u, i = signals["u_s_dq_cmd"], signals["i_s_dq"]
    u_at = {int(k): j for j, k in enumerate(u["t"] // T_ns)}
    i_at = {int(k): j for j, k in enumerate(i["t"] // T_ns)}
    react = {"u_d": 0.0, "u_q": 0.0, "i_d": 0.0, "i_q": 0.0}
    pings = 0
    last = int(i["t"][-1] // T_ns)
    for n in range(int(round(s.ping_start / T)) + s.extra_delay, last + 1, period):
        if not all(k in u_at for k in (n, n + w)) or not all(k in i_at for k in (n, n + w)):
            continue
        for key, sig, j in (("u_d", u["x"], u_at[n]), ("u_q", u["y"], u_at[n]),
                            ("i_d", i["x"], i_at[n]), ("i_q", i["y"], i_at[n])):
            react[key] = max(react[key], float(np.max(np.abs(sig[j + 1:j + 1 + w] - sig[j]))))
        pings += 1
    if pings == 0:
        return {"error": "no complete ping window in the record"}
    U_d, U_q = _available_voltage(sc)
    return {"pings": pings, "window_s": w * T, "U_d_V": U_d, "U_q_V": U_q,
            "u_d_reaction_V": react["u_d"], "u_q_reaction_V": react["u_q"],
            "u_d_reaction_fraction": react["u_d"] / U_d,
            "u_q_reaction_fraction": react["u_q"] / U_q,
            "i_d_reaction_A": react["i_d"], "i_q_reaction_A": react["i_q"]}


def estimate_summary(sc: Scenario, signals: dict) -> dict:
    """Steady state of the deadbeat's voltage split u = u_R + ê over the last ``metrics.tail``
    seconds (Fig. 4.1, 4.8): means of ê and u_R per axis (V), and the steady-state error of both
    current components, reference minus mean true current (A)."""
    need = ("e_s_dq_est", "u_r_dq_cmd", "i_s_dq", "i_s_dq_ref")
    if not all(k in signals for k in need[:2]):
        return {"error": "no disturbance estimate recorded (controller.type: deadbeat)"}
    if not all(k in signals for k in need[2:]):
        return {"error": "signal not recorded"}
    out = {"tail_s": float(len(signals["i_s_dq"]["t"][_tail(sc, signals, "i_s_dq")]) * sc.T_s)}
    for topic, key in (("e_s_dq_est", "e_hat"), ("u_r_dq_cmd", "u_R")):
        tail = _tail(sc, signals, topic)
        out[f"{key}_d_V"] = float(signals[topic]["x"][tail].mean())
        out[f"{key}_q_V"] = float(signals[topic]["y"][tail].mean())
    ti, tr = _tail(sc, signals, "i_s_dq"), _tail(sc, signals, "i_s_dq_ref")
    for axis, f in (("d", "x"), ("q", "y")):
        out[f"i_{axis}_steady_state_error_A"] = float(signals["i_s_dq_ref"][f][tr].mean()
                                                      - signals["i_s_dq"][f][ti].mean())
    return out


def energy_summary(sc: Scenario, signals: dict) -> dict:
    """Energy account of an induction-machine run (J) over the whole record (chapter 6):
    electrical input, shaft (air-gap) energy, stator/rotor copper and iron losses, the
    controllable losses (their sum, the quantity of (6.8)), the change of stored magnetic energy,
    the kinetic energy at the end (½Jω², inertia load) and the balance residual
    input − losses(copper) − shaft − Δ magnetic (iron loss is an estimate outside the
    dynamics; with ``machine.im.iron_loss`` it is the R_Fe branch's dissipation and in the
    balance)."""
    if "energy_in" not in signals:
        return {"error": "no energy account recorded (machine.type: im)"}
    e_in, e_loss = signals["energy_in"], signals["energy_loss"]
    cu_s, cu_r, fe = (float(e_loss[f][-1]) for f in ("x", "y", "z"))
    inp, shaft = float(e_in["x"][-1]), float(e_in["y"][-1])
    d_mag = float(e_in["z"][-1] - e_in["z"][0])
    out = {"input_J": inp, "shaft_J": shaft, "copper_stator_J": cu_s, "copper_rotor_J": cu_r,
           "iron_J": fe, "controllable_losses_J": cu_s + cu_r + fe, "magnetic_change_J": d_mag,
           "residual_J": inp - cu_s - cu_r - shaft - d_mag
           - (fe if sc.machine.im.iron_loss.enabled else 0.0)}
    if sc.load.mode == "inertia" and "rotor_state" in signals:
        w = signals["rotor_state"]["velocity"]
        out["kinetic_end_J"] = 0.5 * sc.load.J * float(w[-1]) ** 2
    return out


def spectrum_summary(sc: Scenario, signals: dict) -> dict:
    """i_q ripple spectrum while the q reference is at its limit (Appendix E, Fig. E.1–E.3).

    The samples are the first run of periods with ``|i_q*| ≥ 0.999 max |i_q*|``, without its first
    ``metrics.window`` seconds (the rise); ``peak_A``/``peak_Hz``: the largest line of the
    :func:`~drive_ros.core.metrics.iq_spectrum` of the true i_q within ``metrics.band`` (Hz);
    ``band_sum_A`` the sum of the lines in the band; ``switching_frequency_Hz`` over the whole
    run (from ``switch_state``, FCS only); ``rise_90_s`` the time from the first period at the
    limit until i_q reaches 90 % of it."""
    if "i_s_dq" not in signals or "i_s_dq_ref" not in signals:
        return {"error": "signal not recorded"}
    T = sc.T_s
    ref, i_q = signals["i_s_dq_ref"]["y"], signals["i_s_dq"]["y"]
    lim = float(np.max(np.abs(ref)))
    at = np.flatnonzero(np.abs(ref) >= 0.999 * lim) if lim > 0 else np.array([], dtype=int)
    if at.size == 0:
        return {"error": "reference is zero"}
    start = int(at[0])
    gaps = np.flatnonzero(np.diff(at) > 1)
    end = int(at[gaps[0]]) + 1 if gaps.size else int(at[-1]) + 1
    first = start + int(round(sc.metrics.window / T))
    out = {"limit_A": lim, "window_s": [first * T, end * T]}
    reach = np.flatnonzero(np.abs(i_q[start:end]) >= 0.9 * lim)
    out["rise_90_s"] = float(reach[0] * T) if reach.size else None
    if end - first < 64:
        out["error"] = "fewer than 64 samples at the limit after metrics.window"
        return out
    f, mag = iq_spectrum(i_q[first:end], T)
    lo, hi = sc.metrics.band
    band = (f >= lo) & (f <= hi)
    j = int(np.argmax(np.where(band, mag, -1.0)))
    out.update({"peak_A": float(mag[j]), "peak_Hz": float(f[j]),
                "band_sum_A": float(mag[band].sum()),
                "i_q_mean_A": float(i_q[first:end].mean())})
    if "switch_state" in signals:
        out["switching_frequency_Hz"] = switching_frequency(
            signals["switch_state"]["x"].astype(int), T)
    return out


FW_THRESHOLD_A = 0.1  # i_d counts as field-weakened this far below its final value (A)


def field_weakening_summary(sc: Scenario, signals: dict) -> dict:
    """Transient field weakening after the reference step (Fig. 5.11 d, EPE paper Fig. 8): how
    far the true i_d goes below its final (last-sample) value, ``depth_A``, and for how long it
    stays more than ``FW_THRESHOLD_A`` below it, ``duration_s`` (sum of those periods)."""
    if "i_s_dq" not in signals:
        return {"error": "signal not recorded"}
    i_d = signals["i_s_dq"]["x"]
    final = float(i_d[-1])
    return {"i_d_final_A": final, "depth_A": final - float(i_d.min()),
            "duration_s": float(np.count_nonzero(i_d < final - FW_THRESHOLD_A)) * sc.T_s}


def cruise_summary(sc: Scenario, signals: dict) -> dict:
    """Air-gap torque while the speed reference is constant and nonzero (Fig. 6.9 cruise): the
    longest such stretch of ``rotor_ref``, without its first ``metrics.window`` seconds. Mean,
    RMS about the mean and peak-to-peak (N·m), their ratio ``ripple_to_mean`` (RMS/|mean|), the
    largest |τ*| of the speed controller there (N·m) and the frequency of the largest line of
    the torque ripple (Hz)."""
    if "rotor_ref" not in signals or "rotor_state" not in signals:
        return {"error": "signal not recorded"}
    ref = signals["rotor_ref"]
    w = ref["velocity"]
    flat = np.concatenate([[False], (np.diff(w) == 0.0) & (w[1:] != 0.0), [False]])
    edges = np.flatnonzero(np.diff(flat.astype(int)))
    if edges.size < 2:
        return {"error": "no stretch of constant nonzero speed reference"}
    j = int(np.argmax(edges[1::2] - edges[::2]))
    t_ref = ref["t"] / 1e9
    t0 = float(t_ref[edges[2 * j]]) + sc.metrics.window  # the stretch's first sample
    t1 = float(t_ref[edges[2 * j + 1]])                          # and its last
    t = signals["rotor_state"]["t"] / 1e9
    m = (t >= t0) & (t <= t1)
    if np.count_nonzero(m) < 16:
        return {"error": "constant-speed stretch shorter than metrics.window + 16 periods"}
    tau = signals["rotor_state"]["effort"][m]
    mean = float(tau.mean())
    ripple = rms(tau - mean)
    spec = np.abs(np.fft.rfft(tau - mean))
    mr = (t_ref >= t0) & (t_ref <= t1)
    return {"window_s": [t0, t1], "torque_mean_Nm": mean, "torque_rms_Nm": ripple,
            "torque_p2p_Nm": float(np.ptp(tau)),
            "ripple_to_mean": ripple / abs(mean) if mean != 0.0 else None,
            "torque_ref_max_Nm": float(np.abs(ref["effort"][mr]).max()),
            "ripple_peak_Hz": float(np.fft.rfftfreq(tau.size, sc.T_s)[int(np.argmax(spec))])}


def analysis_summary(sc: Scenario, signals: dict) -> dict:
    """Closed forms of the seed's equations for the scenario (no signal is used):
    :func:`drive_ros.core.analysis.closed_form.analysis_summary`."""
    from .analysis.closed_form import analysis_summary as closed_form

    return closed_form(sc)


FIGURE_SUMMARIES = {"ripple": ripple_summary, "oscillation": oscillation_summary,
                    "ping": ping_summary, "estimate": estimate_summary, "energy": energy_summary,
                    "spectrum": spectrum_summary, "field_weakening": field_weakening_summary,
                    "cruise": cruise_summary, "analysis": analysis_summary}


def figure_summaries(sc: Scenario, signals: dict) -> dict:
    """The summaries that the scenario's ``metrics`` flags ask for, ``{flag: summary}``
    (non-finite numbers → null)."""
    out = {}
    for key, fn in FIGURE_SUMMARIES.items():
        if getattr(sc.metrics, key):
            out[key] = {k: _finite_or_none(v) if isinstance(v, float) else v
                        for k, v in fn(sc, signals).items()}
    return out


# -- from the stream: the columns the summaries read, collected while the run goes ---------------

STREAM_FILE = "summary_signals.npz"
"""Where a run saves its :class:`StreamSummary` (in the run directory, beside ``nodes.json``)."""


def summary_columns(sc: Scenario) -> dict[str, tuple[str, ...]]:
    """The topics and fields that summary.json reads for this scenario (its ``metrics`` flags):
    ``{topic: fields}``; every topic also has its stamps ``t``. ``i_s_abc`` (stamps only) gives
    the period count, ``fault`` the fault record."""
    name = sc.metrics.signal
    topic, field, ref_topic, ref_field, _ = SIGNALS[name]
    need: dict[str, set[str]] = {"i_s_abc": set(), "fault": {"x", "y", "z"},
                                 "u_s_ab_applied": {"x", "y"}}  # voltage_summary

    def use(*pairs):
        for t, fields in pairs:
            need.setdefault(t, set()).update(fields)

    use((topic, {field}), (ref_topic, {ref_field}))  # step_summary
    m = sc.metrics
    if m.ripple:
        use(("i_s_dq", "xy"), ("e_s_dq_est", "y"))
    if m.oscillation:
        use((topic, {field}), (ref_topic, {ref_field}))
    if m.ping:
        use(("u_s_dq_cmd", "xy"), ("i_s_dq", "xy"))
    if m.estimate:
        use(("e_s_dq_est", "xy"), ("u_r_dq_cmd", "xy"), ("i_s_dq", "xy"), ("i_s_dq_ref", "xy"))
    if m.energy:
        use(("energy_in", "xyz"), ("energy_loss", "xyz"), ("rotor_state", {"velocity"}))
    if m.spectrum:
        use(("i_s_dq_ref", "y"), ("i_s_dq", "y"), ("switch_state", "x"))
    if m.field_weakening:
        use(("i_s_dq", "x"),)
    if m.cruise:
        use(("rotor_ref", {"velocity", "effort"}), ("rotor_state", {"effort"}))
    return {t: tuple(sorted(fields)) for t, fields in need.items()}


class StreamSummary:
    """The columns of ``summary_columns(sc)``, collected message by message while the run goes
    (8 bytes per value: stamps int64, values float64), in the layout of
    ``drive_ros.bag.reader.read_signals`` restricted to them, so the summary functions give the
    same numbers as from the whole bag read back. The recorder (and the in-process run) feed it
    what they write to the bag (``drive_ros.bag.recording``)."""

    def __init__(self, sc: Scenario):
        kinds = {t.name: t.kind for t in topic_table(sc)}
        self.columns = {t: f for t, f in summary_columns(sc).items() if t in kinds}
        self._t = {t: array("q") for t in self.columns}
        self._v = {t: [(FIELDS[kinds[t]].index(f), f, array("d")) for f in fields]
                   for t, fields in self.columns.items()}

    def add(self, topic: str, t_ns: int, values) -> None:
        """One message of a topic of ``columns``: stamp (ns) and its values (fields in
        ``drive_ros.core.stepper.FIELDS`` order)."""
        self._t[topic].append(t_ns)
        for i, _, col in self._v[topic]:
            col.append(values[i])

    def extend(self, topic: str, t_ns: np.ndarray, values: np.ndarray) -> None:
        """``add`` for many messages of a topic: stamps (int64 ns) and one row of values each."""
        self._t[topic].frombytes(t_ns.astype(np.int64).tobytes())
        for i, _, col in self._v[topic]:
            col.frombytes(values[:, i].astype(np.float64).tobytes())

    def signals(self) -> dict[str, dict[str, np.ndarray]]:
        """``{topic: {"t": int64 ns, field: float64}}`` of the topics that had messages."""
        return {topic: {"t": np.frombuffer(t, dtype=np.int64),
                        **{f: np.frombuffer(col, dtype=np.float64) for _, f, col in self._v[topic]}}
                for topic, t in self._t.items() if len(t)}

    def save(self, path) -> None:
        """Write the columns as ``.npz`` (arrays named ``<topic>/<field>``)."""
        np.savez(path, **{f"{topic}/{f}": a for topic, cols in self.signals().items()
                          for f, a in cols.items()})


def load_stream_summary(path) -> dict[str, dict[str, np.ndarray]]:
    """The signals a :class:`StreamSummary` saved (``save``)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    with np.load(path) as data:
        for key in data.files:
            topic, f = key.rsplit("/", 1)
            out.setdefault(topic, {})[f] = data[key]
    return out
