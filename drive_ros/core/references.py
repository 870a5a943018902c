"""A run's external references as the scenario's own profile (``run --references-from BAG``).

A recorded ``torque_ref`` (torque control) or ``speed_ref`` (speed control) message has as log
time the period stamp from which the consuming node applied it. :func:`with_references` turns
them into ``references.torque`` or ``references.speed_rpm`` points that give, at every period
(speed: every update), exactly the value the recorded run applied: rejected values are skipped,
torques clamped as the node clamps them (:meth:`ReferenceStage.external_torque`), the last valid
value of a period wins, and before the first one the scenario's own profile holds.
"""
from __future__ import annotations

import math

from .bench import RPM, ReferenceStage
from .model import Scenario, to_dict
from .profiles import Profile, seconds_to_ns
from .scenario import validate


def _rpm(omega: float) -> float:
    """The rpm value x with ``x * RPM == omega`` exactly (the speed profile's conversion)."""
    x = omega / RPM
    for candidate in (x, math.nextafter(x, math.inf), math.nextafter(x, -math.inf)):
        if candidate * RPM == omega:
            return candidate
    raise ValueError(f"speed_ref {omega!r} rad/s has no exact rpm value")


def with_references(sc: Scenario, messages) -> Scenario:
    """``sc`` with the profile of the external reference it reads (speed control:
    ``speed_rpm`` from ``speed_ref`` in rad/s, else ``torque`` from ``torque_ref`` in N·m)
    replaced by ``messages`` ``[(period stamp ns, value), ...]`` in recorded order.

    ValueError (naming the field) if the result would not be exact: no valid message, a stamp
    that is no period (speed: update) of ``sc``, or a profile the messages cannot replace.
    """
    refs, speed = sc.references, sc.speed_control.enabled
    topic, key = ("speed_ref", "speed_rpm") if speed else ("torque_ref", "torque")
    if speed and refs.positioning.revolutions is not None:
        raise ValueError("references.positioning: replaces speed_rpm, so speed_ref cannot")
    if not speed and refs.i_q is not None:
        raise ValueError("references.i_q: is set, so the run did not follow a torque profile")
    T_ns = seconds_to_ns(sc.T_s)
    step_ns = T_ns * (sc.speed_control.decimation if speed else 1)
    stage = None if speed else ReferenceStage(sc)
    applied: dict[int, float] = {}  # period stamp -> value applied from it
    for t_ns, value in messages:
        value = float(value)
        if t_ns % step_ns:
            what = "speed PI update" if speed else "period"
            raise ValueError(f"{topic} at {t_ns} ns: not a {what} of the scenario (T_s)")
        if stage is not None:
            value = stage.external_torque(value)[0]
        if value is not None and math.isfinite(value):
            applied[int(t_ns)] = value if stage is not None else _rpm(value)
    if not applied:
        raise ValueError(f"no valid {topic} message to take the references from")
    first = min(applied)
    own = getattr(refs, key) if getattr(refs, key) is not None else [[0.0, 0.0]]
    profile = Profile.from_points(own, refs.interp)
    linear = refs.interp == "linear"
    if linear and first and not profile.is_constant_on(0, first):
        raise ValueError(f"references.{key}: varies before the first {topic} "
                         f"({first / 1e9:g} s) and references.interp is linear")
    before = profile.value(0)
    points = [[0.0, before]] if first else []  # held: the points up to the first message
    points += [[t, v] for t, v in own if 0 < seconds_to_ns(t) < first and not linear]
    for t_ns in sorted(applied):
        if linear and points and seconds_to_ns(points[-1][0]) < t_ns - T_ns:
            points.append([(t_ns - T_ns) / 1e9, before])  # hold up to the period before
        before = applied[t_ns]
        points.append([t_ns / 1e9, before])
    raw = to_dict(sc)
    raw["references"][key] = points
    return validate(raw)
