"""Controller regression on recorded data: replay a bag's measurements into a controller, open loop.

The controller stage (the same code the controller node runs) gets, period by period, the recorded
``i_s_abc_meas`` and ``rotor_meas`` (and, in speed control, the recorded ``rotor_ref``), and its
commands are compared with the recorded ones. With the same controller and parameters they are
bit-identical; after a change (code or ``--set``) the report says where and how much they differ.
External torque references of the run (``torque_ref``, recorded at the period from which the
controller applied it) are given to the stage at that period, as the controller node does.
A scenario that does not describe the recorded run (:func:`mismatch`) is not compared.
"""
from __future__ import annotations

import math

import numpy as np

from drive_ros.bag.reader import BagReader
from drive_ros.core.model import Scenario
from drive_ros.core.bench import ControllerStage
from drive_ros.core.kinds import machine_kind

COMPARED = ("u_s_dq_cmd", "u_s_ab_cmd", "i_s_dq_ref", "i_s_dq_meas")
MATCHED = ("machine.type", "T_s", "controller.type", "speed_control.enabled")


def _get(sc: Scenario, key: str):
    for part in key.split("."):
        sc = getattr(sc, part)
    return sc


def mismatch(sc: Scenario, sig: dict, recorded: dict | None = None) -> list[str]:
    """What keeps ``sc`` from describing the run of the bag (``read_signals`` layout): its T_s
    against the bag's measurement stamps, the machine (the induction machine records its rotor
    flux), and with the run's own scenario ``recorded`` the fields :data:`MATCHED`. Empty if
    they match."""
    out = []
    t = sig["i_s_abc_meas"]["t"]
    T_ns = int(round(sc.T_s * 1e9))
    if len(t) > 1 and int(t[1] - t[0]) != T_ns:
        out.append(f"T_s: the bag's periods are {int(t[1] - t[0]) / 1e3:g} µs, the scenario's "
                   f"{T_ns / 1e3:g} µs")
    flux = any(t.name == "psi_r_ab" for t in machine_kind(sc).plant_topics)
    if recorded is None and ("psi_r_ab" in sig) != flux:
        out.append(f"machine.type: {sc.machine.type}, but the bag "
                   f"{'has' if 'psi_r_ab' in sig else 'has no'} induction-machine rotor flux")
    for key in MATCHED if recorded is not None else ():
        if _get(sc, key) != _get(recorded, key):
            out.append(f"{key}: {_get(recorded, key)} in the recorded run, {_get(sc, key)} given")
    return out


def regress(sc: Scenario, bag_dir, recorded: dict | None = None) -> dict:
    """Run the scenario's controller against the bag; per-topic max error and first divergence.
    ValueError if the bag is no bench bag or ``sc`` does not describe its run (:func:`mismatch`,
    ``recorded``: the run's own scenario, if known)."""
    with BagReader(bag_dir) as bag:
        sig = bag.signals()
    for topic in ("i_s_abc_meas", "rotor_meas"):
        if topic not in sig:
            raise ValueError(f"bag {bag_dir} has no {topic}: not a drive_ros bench bag")
    problems = mismatch(sc, sig, recorded)
    if problems:
        raise ValueError(f"the scenario does not match the recorded run: {'; '.join(problems)}")
    stage = ControllerStage(sc)
    meas, rotor = sig["i_s_abc_meas"], sig["rotor_meas"]
    ref = sig.get("rotor_ref") if stage.speed_mode else None
    ref_at = {int(t): k for k, t in enumerate(ref["t"])} if ref is not None else {}
    torque = None if stage.speed_mode else sig.get("torque_ref")
    external: dict[int, list[float]] = {}  # period stamp -> torque_ref values applied from it
    for t, value in zip(*((torque["t"], torque["data"]) if torque else ((), ()))):
        external.setdefault(int(t), []).append(float(value))
    produced: dict[str, list] = {}
    for k, t in enumerate(meas["t"]):
        t = int(t)
        j = ref_at.get(t)
        if j is not None:
            stage.speed_reference(ref["velocity"][j], ref["effort"][j])
        for value in external.get(t, ()):
            stage.external_torque(value)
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
