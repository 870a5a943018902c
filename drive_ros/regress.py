"""Controller regression on recorded data: replay a bag's measurements into a controller, open loop.

The controller stage (the same code the controller node runs) gets, period by period, the recorded
``i_s_abc_meas`` and ``rotor_meas`` (and, in speed control, the recorded ``rotor_ref``), and its
commands are compared with the recorded ones. With the same controller and parameters they are
bit-identical; after a change (code or ``--set``) the report says where and how much they differ.
External torque references of the run are replayed through the recorded applied reference.
"""
from __future__ import annotations

import math

import numpy as np

from drive_ros.bag.reader import read_signals
from drive_ros.core.bench import ControllerStage

COMPARED = ("u_s_dq_cmd", "u_s_ab_cmd", "i_s_dq_ref", "i_s_dq_meas")


def regress(sc: dict, bag_dir) -> dict:
    """Run the scenario's controller against the bag; per-topic max error and first divergence."""
    sig = read_signals(bag_dir)
    for topic in ("i_s_abc_meas", "rotor_meas"):
        if topic not in sig:
            raise ValueError(f"bag {bag_dir} has no {topic}: not a drive_ros bench bag")
    stage = ControllerStage(sc)
    meas, rotor = sig["i_s_abc_meas"], sig["rotor_meas"]
    ref = sig.get("rotor_ref")
    ref_at = {int(t): k for k, t in enumerate(ref["t"])} if ref is not None else {}
    replay_torque = "torque_ref" in sig and not stage.speed_mode
    produced: dict[str, list] = {}
    for k, t in enumerate(meas["t"]):
        t = int(t)
        j = ref_at.get(t)
        if j is not None and stage.speed_mode:
            stage.speed_reference(ref["velocity"][j], ref["effort"][j])
        elif j is not None and replay_torque:
            stage.external = float(ref["effort"][j])
        for topic, stamp, values in stage.step(t, (meas["x"][k], meas["y"][k], meas["z"][k]),
                                               rotor["position"][k], rotor["velocity"][k]):
            produced.setdefault(topic, []).append((stamp, values))
    report = {"identical": True, "topics": {}}
    for topic in COMPARED:
        if topic not in sig or topic not in produced:
            continue
        rec = sig[topic]
        t_new = np.array([s for s, _ in produced[topic]], dtype=np.int64)
        new = np.array([v[:2] for _, v in produced[topic]])
        old = np.column_stack([rec["x"], rec["y"]])
        n = min(len(t_new), len(rec["t"]))
        same_t = np.array_equal(t_new[:n], rec["t"][:n]) and len(t_new) == len(rec["t"])
        diff = np.abs(new[:n] - old[:n]).max(axis=1)
        bad = np.flatnonzero(~(new[:n] == old[:n]).all(axis=1))
        entry = {"max_abs_error": float(diff.max()) if n else 0.0, "samples": int(n),
                 "differing_samples": int(bad.size), "stamps_match": bool(same_t),
                 "first_divergence_s": float(t_new[bad[0]] / 1e9) if bad.size else None}
        report["topics"][topic] = entry
        if bad.size or not same_t:
            report["identical"] = False
    worst = max((e["max_abs_error"] for e in report["topics"].values()), default=math.nan)
    report["max_abs_error"] = worst
    return report
