"""Kind ``custom`` (PMSM, SynRM): the user's controller class of ``controller.custom.class``
(docs/controller_plugins.md), every call checked."""
from __future__ import annotations

import math
import traceback

import numpy as np

from ..control.contract import FRAMES, ControllerError, Period, Setup, load_class
from ..model import ControllerCustom, Scenario, ScenarioError
from ..topics import Topic, plugin_signals
from .base import ControllerKind, Record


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


def check(sc: Scenario) -> None:
    """The class is named."""
    if sc.controller.custom.class_ is None:
        raise ScenarioError("controller.custom.class", "is required for controller.type custom")


def topics(sc: Scenario) -> list[Topic]:
    """The signals the class declares (none if it cannot be loaded: it fails at period 0)."""
    try:
        signals = plugin_signals(sc)
    except ControllerError:
        signals = {}
    spec = sc.controller.custom.class_
    return [Topic(name, "vec3", "controller", (), "T_s", s.units,
                  f"{s.description} (plug-in {spec}), stamped {s.stamp}")
            for name, s in signals.items()]


KIND = ControllerKind("custom", ControllerCustom, PluginLaw, topics=topics, check=check,
                      plugin=True)
