"""The current-control laws of the bench (PMSM and SynRM), by ``controller.type``.

Each entry of :data:`LAWS` is a class built from the scenario and a :class:`~.contract.Setup`
that turns the per-period inputs (:class:`~.contract.Period`) into ``u[k+1]`` in its ``frame`` and
lists the extra records of the period (its internal signals). The built-in entries adapt the laws
of this package to that contract; ``custom`` is a user's class (``controller.custom.class``), with
every call checked. ``drive_ros.core.bench.ControllerStage`` does the rest (references, frame
transforms, the common records), the same for all of them.

The induction machine's field-oriented controllers (flux observer, flux loop, efficiency
optimizer) have a different interface and are built by the stage itself.
"""
from __future__ import annotations

import math
import traceback

import numpy as np

from ..model import Scenario
from ..profiles import Profile
from ..topics import plugin_signals
from .contract import FRAMES, ControllerError, Period, Setup, load_class
from .deadbeat import DeadbeatController
from .fcs import FCSController
from .mpc import MPCController
from .openloop import OpenLoopVoltage
from .pi import PICurrentController

__all__ = ["LAWS", "build_law", "deadbeat_limit", "DEADBEAT_SIGNALS", "MPC_SIGNALS"]

Record = tuple[str, int, tuple[float, ...]]

# DeadbeatController.signals() key -> (topic, stamp offset in periods)
DEADBEAT_SIGNALS = {"u_r": ("u_r_dq_cmd", 1), "e_hat": ("e_s_dq_est", 1),
                    "i_pred": ("i_s_dq_pred", 1), "i_fb": ("i_s_dq_fb", 1),
                    "i_ref_gov": ("i_s_dq_ref_gov", 0)}
# MPCController.signals() key -> (topic, stamp offset in periods)
MPC_SIGNALS = {"i_pred": ("i_s_dq_pred", 1), "e_hat": ("e_s_dq_est", 1),
               "i_plan_end": ("i_s_dq_plan_end", 1), "solver": ("mpc_solver", 1)}


def deadbeat_limit(sc: Scenario, u_max: float) -> tuple[float, float]:
    """(U_d, U_q) of the deadbeat's rectangle: configured, or U_d = 0.2 u_max with the corners on
    the controller's voltage circle (so the rectangle never asks the inverter for more)."""
    if sc.controller.u_limit is not None:
        return tuple(sc.controller.u_limit)
    U_d = 0.2 * u_max
    return U_d, math.sqrt(u_max * u_max - U_d * U_d)


def _signal_records(signals: dict, topics: dict, t_ns: int, T_s_ns: int) -> list[Record]:
    """Records of a law's ``signals()`` by a key -> (topic, stamp offset) map."""
    out = []
    for key, v in signals.items():
        topic, offset = topics[key]
        z = float(v[2]) if len(v) > 2 else 0.0
        out.append((topic, t_ns + offset * T_s_ns, (float(v[0]), float(v[1]), z)))
    return out


class PILaw:
    """``pi``: dq PI, symmetric optimum (section 2.7), optional decoupling and 2DoF (Fig. 2.9)."""

    frame = "dq"

    def __init__(self, sc: Scenario, setup: Setup):
        p, c = setup.params, sc.controller.pi
        self.law = PICurrentController(p.L_d, p.L_q, p.R_s, p.psi_pm, setup.T_s, setup.u_max,
                                       decoupling=c.decoupling, two_dof=c.two_dof)

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.i_dq, p.i_dq_ref, p.omega_el)

    def records(self, t_ns: int) -> list[Record]:
        return []


class DeadbeatLaw:
    """``deadbeat``: conventional (3.31), feedforward (3.37) or mixed (3.44) deadbeat with the
    disturbance estimator (3.10) and the reference governor (chapter 3)."""

    frame = "dq"

    def __init__(self, sc: Scenario, setup: Setup):
        p, db, T_s = setup.params, sc.controller.deadbeat, setup.T_s
        self.T_s_ns = int(round(T_s * 1e9))
        self.law = DeadbeatController(
            p.L_d, p.L_q, p.R_s, T_s, deadbeat_limit(sc, setup.u_max),
            q=tuple(db.q) if isinstance(db.q, list) else db.q,
            T_LP=3.0 * T_s if db.T_LP is None else db.T_LP, estimator=db.estimator,
            delay_compensation=db.delay_compensation, governor=db.governor)

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.i_dq, p.i_dq_ref, p.omega_el)

    def records(self, t_ns: int) -> list[Record]:
        return _signal_records(self.law.signals(), DEADBEAT_SIGNALS, t_ns, self.T_s_ns)


class MPCLaw:
    """``mpc``: flatness-based long-horizon MPC of the torque (chapter 5)."""

    frame = "dq"

    def __init__(self, sc: Scenario, setup: Setup):
        m = sc.controller.mpc
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.law = MPCController(setup.params, setup.T_s, setup.u_max, horizon=m.horizon,
                                 n=m.n, w_L=m.w_L, solver=m.solver, q=m.q,
                                 estimator=m.estimator, T_LP=m.T_LP,
                                 method=m.constraints, i_max=m.i_max)

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.i_dq, p.tau_ref, p.omega_m)

    def records(self, t_ns: int) -> list[Record]:
        return _signal_records(self.law.signals(), MPC_SIGNALS, t_ns, self.T_s_ns)


class FCSLaw:
    """``fcs``: finite-control-set predictive control of the two-level inverter (Appendix E)."""

    frame = "ab"

    def __init__(self, sc: Scenario, setup: Setup):
        c = sc.controller.fcs
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.law = FCSController(setup.params, setup.T_s, sc.inverter.u_dc, q=c.q,
                                 governor=c.governor)

    def step(self, p: Period) -> np.ndarray:
        i_d_ref, i_q_ref = p.i_dq_ref.tolist()
        _state, u_ab = self.law.step(p.i_dq, p.theta_el, p.omega_el, i_q_ref, i_d_ref)
        return u_ab

    def records(self, t_ns: int) -> list[Record]:
        sig, t_next = self.law.signals(), t_ns + self.T_s_ns
        pair = lambda v: (float(v[0]), float(v[1]), 0.0)  # noqa: E731
        return [("switch_state", t_next, (float(sig["state"]), float(sig["cost"]), 0.0)),
                ("i_s_dq_pred", t_next, pair(sig["i_pred"])),
                ("i_s_dq_fb", t_next, pair(sig["i_fb"])),
                ("i_s_dq_ref_gov", t_ns, pair(sig["i_ref_gov"]))]


class OpenLoopLaw:
    """``openloop``: scripted voltage profiles in dq or αβ (identification, plant validation)."""

    def __init__(self, sc: Scenario, setup: Setup):
        ol = sc.controller.openloop
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.law = OpenLoopVoltage(ol.frame, Profile.from_points(ol.u_1, ol.interp),
                                   Profile.from_points(ol.u_2, ol.interp))
        self.frame = self.law.frame

    def step(self, p: Period) -> np.ndarray:
        return self.law.step(p.t_ns + self.T_s_ns)  # the profile's value over [t_k+1, t_k+2)

    def records(self, t_ns: int) -> list[Record]:
        return []


def _located(exc: BaseException) -> str:
    """``Type: message (file:line)`` of an exception, at its innermost frame."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" ({frames[-1].filename}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


class PluginLaw:
    """``custom``: the user's class of ``controller.custom.class``, built with
    ``controller.custom.params`` (docs/controller_plugins.md).

    Every call is checked: a class that cannot be loaded or built, an exception in ``step``, a
    voltage that is not two finite numbers, undeclared or missing signals all raise
    :class:`ControllerError` naming the class and the period. A failure to load or build is kept
    and raised at period 0, so that every mode of a run (in-process, graph) starts, fails in the
    controller and ends with a closed bag in the same way.
    """

    def __init__(self, sc: Scenario, setup: Setup):
        c = sc.controller.custom
        self.spec = c.class_
        self.name = self.spec.rsplit(":", 1)[-1]
        self.T_s_ns = int(round(setup.T_s * 1e9))
        self.frame = "dq"
        self.signals: dict = {}
        self.values: dict = {}
        self.error: ControllerError | None = None
        try:
            cls = load_class(self.spec)
            self.name = f"{cls.__qualname__} ({self.spec})"
            self.signals = plugin_signals(sc)
            self.obj = cls(setup, **c.params)
            self.frame = getattr(self.obj, "frame", "dq")
            if self.frame not in FRAMES:
                raise ControllerError(f"frame must be one of {FRAMES}, got {self.frame!r}")
            reset = getattr(self.obj, "reset", None)
            if reset is not None:
                reset()
        except ControllerError as exc:
            self.error = ControllerError(f"controller {self.name}: could not be built "
                                         f"(before period 0): {exc}")
        except Exception as exc:
            self.error = ControllerError(f"controller {self.name}: could not be built "
                                         f"(before period 0): {_located(exc)}")

    def _fail(self, p: Period, text: str) -> ControllerError:
        return ControllerError(f"controller {self.name} failed in period {p.k} "
                               f"(t = {p.t * 1e3:.6g} ms): {text}")

    def step(self, p: Period) -> np.ndarray:
        if self.error is not None:
            raise self.error
        for a in (p.i_abc, p.i_ab, p.i_dq, p.i_dq_ref):
            a.flags.writeable = False
        try:
            out = self.obj.step(p)
        except Exception as exc:
            raise self._fail(p, f"step() raised {_located(exc)}") from exc
        values: dict = {}
        if isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], dict):
            out, values = out
        try:
            u = np.array(out, dtype=float)
        except (TypeError, ValueError):
            raise self._fail(p, f"step() must return the voltage as 2 numbers, got "
                                f"{out!r}") from None
        if u.shape != (2,):
            raise self._fail(p, f"step() must return the voltage as 2 numbers ({self.frame}), "
                                f"got shape {u.shape}: {out!r}")
        if not (math.isfinite(u[0]) and math.isfinite(u[1])):
            raise self._fail(p, f"step() returned a non-finite voltage {u.tolist()} V")
        self.values = self._checked(p, values)
        return u

    def _checked(self, p: Period, values: dict) -> dict[str, tuple[float, float, float]]:
        """The period's signal values as (x, y, z), exactly the declared names."""
        if set(values) != set(self.signals):
            missing = sorted(set(self.signals) - set(values))
            extra = sorted(set(values) - set(self.signals))
            raise self._fail(p, "step() must return a value for every declared signal and no "
                                f"other (missing {missing}, undeclared {extra}); return "
                                "(u, {name: values}) with names from the class's `signals`")
        out = {}
        for name, v in values.items():
            try:
                a = np.array(v, dtype=float).ravel()
            except (TypeError, ValueError):
                a = np.zeros(0)
            if not 1 <= a.size <= 3:
                raise self._fail(p, f"signal {name!r} must be 1 to 3 numbers, got {v!r}")
            a = a.tolist() + [0.0] * (3 - a.size)
            out[name] = (a[0], a[1], a[2])
        return out

    def records(self, t_ns: int) -> list[Record]:
        return [(name, t_ns + self.signals[name].offset * self.T_s_ns, v)
                for name, v in self.values.items()]


# controller.type -> law (PMSM, SynRM); scenario.py lists the same names in its schema
LAWS = {"pi": PILaw, "deadbeat": DeadbeatLaw, "mpc": MPCLaw, "fcs": FCSLaw,
        "openloop": OpenLoopLaw, "custom": PluginLaw}


def build_law(sc: Scenario, setup: Setup):
    """The law of ``controller.type`` for a PMSM or SynRM scenario."""
    return LAWS[sc.controller.type](sc, setup)
