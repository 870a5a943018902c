"""The registry of component kinds: every machine and every current controller of the bench is
one module of this package that registers, in one :class:`MachineKind` / :class:`ControllerKind`
record, its configuration model, its builders, its topics and recorded signals, and its checks.

The bench's stages (:mod:`drive_ros.core.bench`), the topic table, the summary and the validator
look a scenario's kinds up here once (:func:`machine_kind`, :func:`controller_kind`) and call
them; no code outside this package branches on ``machine.type`` or ``controller.type``.
Adding a kind: README, "Adding a machine or a controller".
"""
from __future__ import annotations

from ..model import Scenario, ScenarioError
from . import custom, deadbeat, fcs, im, im_control, mpc, openloop, pi, pmsm, pmsm_saturated, synrm
from .base import ControllerKind, MachineKind

__all__ = ["MACHINES", "CONTROLLERS", "MachineKind", "ControllerKind", "machine_kind",
           "controller_kind"]

MACHINES: dict[str, MachineKind] = {k.name: k for k in (
    pmsm.KIND, im.KIND, synrm.KIND, pmsm_saturated.KIND)}
CONTROLLERS: dict[str, ControllerKind] = {k.name: k for k in (
    pi.KIND, deadbeat.KIND, mpc.KIND, fcs.KIND, openloop.KIND, custom.KIND, im_control.PI,
    im_control.DEADBEAT)}


def machine_kind(sc: Scenario) -> MachineKind:
    """The kind of the scenario's machine: by ``machine.type``; the PMSM with
    ``machine.saturation_q.enabled`` is the saturated PMSM."""
    if sc.machine.saturation_q.enabled and sc.machine.type == pmsm_saturated.KIND.type:
        return pmsm_saturated.KIND
    return MACHINES[sc.machine.type]


def controller_kind(sc: Scenario) -> ControllerKind:
    """The kind of the scenario's current controller: ``controller.type`` on its machine.
    Raises :class:`ScenarioError` (``machine.type``) for a type the machine does not support."""
    laws = machine_kind(sc).controllers
    if sc.controller.type not in laws:
        raise ScenarioError("machine.type", f"{sc.machine.type} supports controller.type "
                            f"{' or '.join(laws)}, got {sc.controller.type!r}")
    return laws[sc.controller.type]
