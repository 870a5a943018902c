"""The per-period contract of a current controller: what a control law receives, what it returns.

Every law of the bench, the built-in ones (the controller kinds of :mod:`drive_ros.core.kinds`,
the induction machine's included) and a user's plug-in (``controller.type: custom``), is called
through this contract, once per sampling period,
in the lockstep order of Fig. 2.4: at ``t_k`` it gets the A/D sample and the encoder reading of
``t_k`` and the references of ``t_k`` (:class:`Period`), and returns the voltage command ``u[k+1]``
that the inverter applies over ``[t_k+1, t_k+2)``. A plug-in class is built once per run from a
:class:`Setup` and the keyword arguments ``controller.custom.params``; ``reset()`` is called before
period 0. The full description, with an example, is ``docs/controller_plugins.md``.

Conventions: SI units, peak-valued space vectors (amplitude-invariant Clarke transform), dq in the
controller's rotor frame ``θ_el = n_p θ_m`` of the encoder angle (x = d, y = q).
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ..model import Scenario

__all__ = ["Setup", "Period", "Signal", "Controller", "ControllerError", "FRAMES", "SIGNAL_NAME",
           "ENTRY_POINT_GROUP", "load_class", "plugins_only"]

FRAMES = ("dq", "ab")  # frame of the returned voltage: controller's dq frame, or stator αβ
SIGNAL_NAME = re.compile(r"^[a-z][a-z0-9]*(_[a-z0-9]+)*$")  # snake_case topic name
ENTRY_POINT_GROUP = "drive_ros.controllers"  # installed packages register controller names here


class ControllerError(RuntimeError):
    """A controller failed: it could not be loaded or built, or a period's call failed or returned
    something outside the contract. The message names the class and the period; the run ends as a
    fault (exit code 1) with a closed bag."""


@dataclass(frozen=True)
class Setup:
    """What a controller is built from (once per run).

    Attributes
    ----------
    T_s : float
        Sampling period (s).
    params : PMSMParams
        The controller's own model of the machine (``drive_ros.core.params.PMSMParams``: ``R_s``
        Ω, ``L_d``/``L_q`` H, ``psi_pm`` Vs, ``n_p``, rated values): the scenario's machine with
        ``controller.params`` and ``controller.scale`` applied (a deliberately wrong copy is how
        parameter mismatch is studied). SynRM: the seed's linear model, ``psi_pm = 0``.
    machine : str
        ``machine.type`` of the scenario (a plug-in: ``"pmsm"`` or ``"synrm"``).
    u_max : float
        Radius of the voltage circle the controller should keep to (V): ``controller.u_max``,
        else the inverter's linear range (``inverter.u_max``, or ``u_dc/√3`` for the hexagon).
    angle_advance : float
        ``controller.angle_advance``: a dq command is turned to αβ with
        ``θ_u = θ_el + angle_advance·ω_el·T_s`` (:attr:`Period.theta_u`).
    scenario : Scenario
        The whole validated scenario (a copy; ``drive_ros.core.model``, read as
        ``scenario.inverter.u_dc``), for anything else.
    """

    T_s: float
    params: Any
    machine: str
    u_max: float
    angle_advance: float
    scenario: Scenario


class Period(NamedTuple):
    """The inputs of one control period k, all of the sampling instant ``t_k``.

    Attributes
    ----------
    k : int
        Period index (``t_k = k T_s``).
    t : float
        ``t_k`` (s).
    t_ns : int
        ``t_k`` (ns), the stamp of the period's records in the bag.
    i_abc : ndarray, shape (3,)
        Measured phase currents a, b, c (A): the A/D sample (gain, offset, noise, quantization
        and delay of ``sensor``).
    i_ab : ndarray, shape (2,)
        The same in stator coordinates α, β (A).
    i_dq : ndarray, shape (2,)
        The same in the controller's dq frame at ``θ_el`` (A).
    theta_m, omega_m : float
        Encoder angle (rad, mechanical, unwrapped) and speed (rad/s).
    theta_el, omega_el : float
        ``n_p θ_m`` (rad) and ``n_p ω_m`` (rad/s).
    theta_u : float
        Angle (rad) with which the bench turns a dq command into αβ for the inverter.
    tau_ref : float
        Torque reference (N·m): the scenario's profile, an external ``torque_ref`` or the speed PI.
    i_dq_ref : ndarray, shape (2,)
        Current reference d, q (A): ``references.i_d``/``i_q``, or from ``tau_ref`` by the
        controller's model (PMSM ``i_q = τ*/(1.5 n_p ψ̂_PM)``; SynRM at 60°, Fig. 4.15). IM (built-in
        laws only): q is NaN unless ``references.i_q`` applies (the law converts τ* with its
        observed flux).

    The arrays are read-only (for a plug-in).
    """

    k: int
    t: float
    t_ns: int
    i_abc: np.ndarray
    i_ab: np.ndarray
    i_dq: np.ndarray
    theta_m: float
    omega_m: float
    theta_el: float
    omega_el: float
    theta_u: float
    tau_ref: float
    i_dq_ref: np.ndarray


@dataclass(frozen=True)
class Signal:
    """A signal a controller wants recorded: one ``geometry_msgs/Vector3Stamped`` topic.

    Declared in the class attribute ``signals = {"topic_name": Signal(...)}``; the topic name is
    snake_case and must not be a topic of the bench. Each period, ``step`` returns 1 to 3 numbers
    for it (x, y, z; missing components are 0; NaN is allowed).

    Attributes
    ----------
    units : str
        Units of the components, e.g. ``"V"`` or ``"A, A, –"``.
    description : str
        What the components are, e.g. ``"back-EMF feed-forward d (x), q (y)"``.
    stamp : {"t_k", "t_k+1"}
        ``t_k`` for values of the sampling instant, ``t_k+1`` for values that belong to the
        command (predictions, parts of ``u[k+1]``), as the bench's own topics do.
    """

    units: str
    description: str
    stamp: str = "t_k"

    def __post_init__(self):
        if not isinstance(self.units, str) or not isinstance(self.description, str):
            raise TypeError("Signal(units, description): both must be strings")
        if self.stamp not in ("t_k", "t_k+1"):
            raise ValueError(f"Signal.stamp must be 't_k' or 't_k+1', got {self.stamp!r}")

    @property
    def offset(self) -> int:
        """Stamp offset in periods (0 or 1)."""
        return 0 if self.stamp == "t_k" else 1


class Controller:
    """Base class of a plug-in current controller (subclassing is optional: any class with
    ``step`` works, the other members have these defaults).

    Parameters
    ----------
    setup : Setup
        T_s, the controller's machine model, the voltage limit, the scenario.
    **params
        ``controller.custom.params`` of the scenario.
    """

    frame: ClassVar[str] = "dq"  # frame of the returned voltage, one of FRAMES
    signals: ClassVar[dict[str, Signal]] = {}  # extra topics to record

    def __init__(self, setup: Setup, **params):
        if params:
            raise TypeError(f"{type(self).__name__} takes no parameters, got {sorted(params)}")
        self.setup = setup

    def reset(self) -> None:
        """Initial state; called before period 0 of every run."""

    def step(self, p: Period):
        """The voltage command ``u[k+1]`` (V, 2 finite numbers in :attr:`frame`) from the inputs
        of period k; with declared :attr:`signals`, ``(u, {name: values})``."""
        raise NotImplementedError

    # A built-in law (drive_ros.core.kinds) returns the voltage alone and has ``records(t_ns)``:
    # the extra records of the period. One whose dq frame is not the encoder's (the IM's
    # rotor-flux frame) also has ``common_records(p, u)``: the bench's common records of the
    # period (i_s_dq_meas, i_s_dq_ref, both commands, rotor_ref), which the bench then takes as
    # they are instead of computing them in the encoder's frame.


_ALLOWED: ContextVar[frozenset[str] | None] = ContextVar("drive_ros_plugins", default=None)


@contextmanager
def plugins_only(*specs: str) -> Iterator[None]:
    """Within this block :func:`load_class` loads only the plug-ins named by ``specs`` (none:
    no plug-in at all) and refuses any other without importing anything: the readers of bags
    and run directories (untrusted files) run in it, with the class the user named, if any."""
    token = _ALLOWED.set(frozenset(specs))
    try:
        yield
    finally:
        _ALLOWED.reset(token)


def load_class(spec: str) -> type:
    """The controller class named by ``controller.custom.class``.

    ``package.module:ClassName`` is imported from the import path, then from the working
    directory; ``path/to/file.py:ClassName`` is loaded from that file (a relative path from the
    working directory); a name without ``:`` is an entry point of the group
    :data:`ENTRY_POINT_GROUP` of an installed package. Inside :func:`plugins_only` a spec it
    does not name is refused before anything is imported. Raises :class:`ControllerError`.
    """
    allowed = _ALLOWED.get()
    if allowed is not None and spec not in allowed:
        raise ControllerError(f"{spec!r} not loaded: a plug-in named by a file that is read as "
                              f"data (a run directory's scenario.yaml) is never imported")
    try:
        if ":" not in spec:
            found = entry_points(group=ENTRY_POINT_GROUP, name=spec)
            if not found:
                names = sorted(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))
                raise ControllerError(f"no entry point {spec!r} in group {ENTRY_POINT_GROUP} "
                                      f"(installed: {names or 'none'})")
            cls = next(iter(found)).load()
        else:
            where, name = spec.rsplit(":", 1)
            module = _module_from_file(where) if where.endswith(".py") else _import(where)
            if not hasattr(module, name):
                raise ControllerError(f"module {module.__name__} ({module.__file__}) has no "
                                      f"attribute {name!r}")
            cls = getattr(module, name)
    except ControllerError:
        raise
    except Exception as exc:
        raise ControllerError(f"{spec!r} could not be loaded: {type(exc).__name__}: "
                              f"{exc}") from exc
    if not isinstance(cls, type) or not callable(getattr(cls, "step", None)):
        raise ControllerError(f"{spec!r} is not a class with a step() method: {cls!r}")
    return cls


def _import(module: str):
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.append(cwd)  # after everything else: like ``python -m`` finds the cwd's modules
    return importlib.import_module(module)


def _module_from_file(path: str):
    """Load a plug-in file once per process, as module ``drive_ros_plugin_<stem>_<hash>``."""
    file = Path(path).resolve()
    if not file.is_file():
        raise ControllerError(f"plug-in file {path} not found (working directory {os.getcwd()})")
    name = f"drive_ros_plugin_{file.stem}_{hashlib.sha1(str(file).encode()).hexdigest()[:8]}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before executing it, as import does (dataclasses need it)
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module
