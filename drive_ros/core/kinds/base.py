"""The two shapes of a registered kind: :class:`MachineKind` and :class:`ControllerKind`.

A kind is a frozen record of functions, looked up once when a stage is built (never per
period). Its scenario section stays a dataclass of :mod:`drive_ros.core.model` (the typed tree
the YAML loader, ``--set``, ``scenario.dump`` and the generated reference read); the kind names it
in ``config``.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from ..model import Scenario, ScenarioError, to_dict

RPM = 2.0 * math.pi / 60.0
Record = tuple[str, int, tuple[float, ...]]


def _nothing(sc: Scenario) -> None:
    """No checks of its own."""


def _no_topics(sc: Scenario) -> list:
    return []


def _no_delay(sc: Scenario) -> float:
    return 0.0


def voltage_circle(sc: Scenario, u_max: float) -> tuple[float, float]:
    """(U_d, U_q) a law may command: the voltage circle's radius u_max (V) on both axes."""
    return u_max, u_max


@dataclass(frozen=True)
class ControllerKind:
    """A current controller: ``controller.type`` ``name`` (on the machines whose ``controllers``
    map that type to it).

    ``law(sc, setup)`` builds the law, an object of the
    :class:`~drive_ros.core.control.contract.Controller` contract (``frame``, ``step(Period)``,
    ``records(t_ns)``); ``topics(sc)`` lists the topics its ``records`` add (recording order);
    ``check(sc)`` raises :class:`ScenarioError` for what it does not support;
    ``voltage(sc, u_max)`` is the (U_d, U_q) box (V) it may command (the summary's ping
    reaction); ``speed_delay(sc)`` is what it adds to the speed loop's equivalent delay T_σ (s);
    ``switches``: it applies inverter switching states itself (no carrier PWM); ``plugin``: it
    is the user's class (``controller.custom``); ``cost``: the rough cost of its period relative
    to the others' (the report starts long runs first).
    """

    name: str
    config: type | None
    law: Callable[[Scenario, Any], Any]
    topics: Callable[[Scenario], list] = _no_topics
    check: Callable[[Scenario], None] = _nothing
    voltage: Callable[[Scenario, float], tuple[float, float]] = voltage_circle
    speed_delay: Callable[[Scenario], float] = _no_delay
    switches: bool = False
    plugin: bool = False
    cost: float = 1.0


@dataclass(frozen=True)
class MachineKind:
    """A machine: the true plant and the controller's model of it.

    ``type`` is the ``machine.type`` that selects it (the saturated PMSM: ``pmsm`` with
    ``machine.saturation_q.enabled``). ``params(sc)`` is the true machine, ``model(sc)`` the
    controller's own copy (``ValueError("field: text")`` for a bad value of ``params_field`` /
    ``model_field``); ``plant(sc, params, mech)`` builds the plant with its initial state;
    ``controllers`` maps each ``controller.type`` it supports to its kind; ``check(sc)`` raises
    :class:`ScenarioError` for what it does not model; ``check_model(sc, model)`` checks the
    controller's model. Per period, by the :class:`~drive_ros.core.bench.PlantStage`:
    ``frame_angle(params, a)`` / ``frame_speed(params, a)`` (rad, rad/s) of the dq frame of the
    true signals ``a``, ``induced_flux(params, a)`` (Vs) behind the overvoltage trip,
    ``account()`` a fresh energy account (``update(plant)`` per period, ``records(t, a, plant)``
    of ``plant_topics``) or None. ``current_for_torque(model, tau, i_d)`` is the current
    reference (A) for a torque (N·m) (q NaN: the controller converts). ``stator_flux(plant)`` is
    the initial stator flux (Vs) the validator bounds; ``exact(sc)`` says the plant integrates a
    period of constant speed without RK4; ``substeps(sc, params, w_el, u)`` is
    ``(need per term, field, time constant text)`` of its step rule (bounded work).
    ``carrier``: the carrier PWM is modelled for it; ``external_controller``: a controller node
    of the user's own (``controller.external``) can drive it.
    """

    name: str
    type: str
    config: type | None
    params: Callable[[Scenario], Any]
    params_field: str
    model: Callable[[Scenario], Any]
    model_field: str
    plant: Callable[[Scenario, Any, Any], Any]
    controllers: Mapping[str, ControllerKind]
    frame_angle: Callable[[Any, dict], float]
    frame_speed: Callable[[Any, dict], float]
    induced_flux: Callable[[Any, dict], float]
    current_for_torque: Callable[[Any, float, float], tuple[float, float]]
    stator_flux: Callable[[Any], Any]
    exact: Callable[[Scenario], bool]
    substeps: Callable[[Scenario, Any, float, float], tuple[dict, str, str]]
    check: Callable[[Scenario], None] = _nothing
    check_model: Callable[[Scenario, Any], None] = lambda sc, model: None
    account: Callable[[], Any] | None = None
    plant_topics: tuple = ()
    carrier: bool = False
    external_controller: bool = True


# Shared by the kind modules -------------------------------------------------------------------

def harmonics(sc: Scenario) -> tuple:
    """The flux harmonics of ``machine.harmonics``."""
    from ..params import FluxHarmonic

    return tuple(FluxHarmonic(**to_dict(h)) for h in sc.machine.harmonics)


def rated(section) -> dict:
    """A parameter section as keyword arguments, ``speed_rated_rpm`` as ``omega_rated`` (rad/s)."""
    p = to_dict(section)
    p["omega_rated"] = p.pop("speed_rated_rpm") * RPM
    return p


def rotor_angle(params, a: dict) -> float:
    """Electrical rotor angle n_p θ_m (rad): the dq frame of the synchronous machines."""
    return params.n_p * a["theta_m"]


def rotor_speed(params, a: dict) -> float:
    """Electrical rotor speed n_p ω_m (rad/s)."""
    return params.n_p * a["omega_m"]


def overridden(sc: Scenario, p):
    """A synchronous machine's controller model ``p`` with ``controller.params`` (absolute
    overrides) and then ``controller.scale`` applied."""
    c = sc.controller
    p = replace(p, **{k: v for k, v in to_dict(c.params).items() if v is not None})
    return replace(p, **{k: getattr(p, k) * f for k, f in to_dict(c.scale).items()})


def synchronous_plant(cls):
    """A plant builder for a synchronous machine class ``cls`` (held command, dq start)."""
    def build(sc: Scenario, params, mech):
        init = sc.machine.initial
        return cls(params, sc.T_s, mech, hold=sc.inverter.hold, i_dq0=(init.i_d, init.i_q),
                   theta_m0=init.theta_m)
    return build


def only_for(sc: Scenario, machine: str) -> None:
    """Options of one machine kind on another: ``machine.saturation_q`` (PMSM) and
    ``machine.im.iron_loss`` (IM) are rejected for the machines that do not model them."""
    if machine != "pmsm" and sc.machine.saturation_q.enabled:
        raise ScenarioError("machine.saturation_q.enabled", "only for machine.type pmsm")
    if machine != "im" and sc.machine.im.iron_loss.enabled:
        raise ScenarioError("machine.im.iron_loss.enabled", "only for machine.type im")


def no_open_circuit(sc: Scenario, why: str) -> None:
    """The open-circuit safe state is only modelled for the (unsaturated) PMSM."""
    if sc.protection.safe_state == "open_circuit":
        raise ScenarioError("protection.safe_state", why)
