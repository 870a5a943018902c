"""Scenario files: schema, validation and ``--set`` overrides.

A scenario (YAML) describes one experiment: machine, inverter, sensor, load, controller, references,
duration and seed. Validation happens before anything starts; every error names the field by its
dotted path (``controller.scale.L_q``) and raises :class:`ScenarioError`. The validated scenario is a
plain nested dict with every default filled in, so it can be written back out and reloaded unchanged.

Units are SI except where the key says otherwise (``*_rpm``).
"""
from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


class _Loader(yaml.SafeLoader):
    """YAML 1.1 safe loader that also reads ``125e-6`` (no decimal point) as a float, as YAML 1.2
    and every engineer do."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _yaml(text: str):
    return yaml.load(text, Loader=_Loader)


class ScenarioError(ValueError):
    """A scenario or override is invalid; ``field`` is the dotted path of the culprit."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field


@dataclass(frozen=True)
class F:
    """One scalar/list field of the schema."""

    kind: str  # "float", "int", "bool", "str", "choice", "points", "floats3", "floats2", "harmonics"
    default: Any = None
    lo: float | None = None
    hi: float | None = None
    choices: tuple = ()
    lo_open: bool = False  # True: value must be > lo
    optional: bool = False  # None allowed


def _pos(default, optional=False, hi=1e6):
    return F("float", default, lo=0.0, lo_open=True, optional=optional, hi=hi)


SCHEMA: dict[str, Any] = {
    "name": F("str", "unnamed"),
    "description": F("str", ""),
    "reproduces": F("str", ""),
    "seed_reports": F("str", ""),
    "seed": F("int", 0, lo=0, hi=2**63 - 1),
    "T_s": F("float", 62.5e-6, lo=1e-6, hi=1e-2),
    "duration": F("float", 0.02, lo=0.0, hi=3600.0, lo_open=True),
    "machine": {
        # pmsm: params (Table B.1); im: machine.im (Table B.2); synrm: machine.synrm
        "type": F("choice", "pmsm", choices=("pmsm", "im", "synrm")),
        "params": {
            "R_s": _pos(0.92),
            "L_d": _pos(4.8e-3),
            "L_q": _pos(7.2e-3),
            "psi_pm": F("float", 0.334, lo=0.0, hi=100.0, lo_open=True),
            "n_p": F("int", 3, lo=1, hi=100),
            "k_fe": F("float", 1.27, lo=0.0, hi=1e3),
            "i_rated": _pos(8.0),
            "tau_rated": _pos(10.5),
            "speed_rated_rpm": _pos(3000.0),
            "u_rated": _pos(560.0),
        },
        "im": {  # induction machine, section 2.3; defaults Table B.2
            "params": {
                "R_s": _pos(2.66),
                "R_r": _pos(2.27),
                "L_s": _pos(0.255),
                "L_r": _pos(0.255),
                "L_m": _pos(0.245),  # secant magnetizing inductance at psi_rated
                "n_p": F("int", 1, lo=1, hi=100),
                "R_fe": _pos(1400.0),
                "i_rated": _pos(7.0),
                "tau_rated": _pos(7.4),
                "speed_rated_rpm": _pos(2840.0),
                "u_rated": _pos(560.0),
                "psi_rated": _pos(0.9),
            },
            # main-flux saturation (2.33)/(2.34): i_mag = psi/L_m (1 + a (psi/psi_rated)^k)/(1 + a)
            "saturation": {
                "enabled": F("bool", True),
                "a": _pos(0.25, hi=100.0),
                "k": _pos(3.0, hi=20.0),
            },
        },
        "synrm": {  # synchronous reluctance machine, drive_ros.core.synrm (assumed values)
            "params": {
                "R_s": _pos(12.0),
                "n_p": F("int", 2, lo=1, hi=100),
                "a_d0": _pos(1.43),
                "a_dd": F("float", 4.25, lo=0.0, hi=1e6),
                "S": F("float", 4.0, lo=0.0, hi=20.0),
                "a_q0": _pos(1.79),
                "a_qq": F("float", 32.2, lo=0.0, hi=1e6),
                "T": F("float", 2.0, lo=0.0, hi=20.0),
                "a_dq": F("float", 11.0, lo=0.0, hi=1e6),
                "U": F("float", 1.0, lo=0.0, hi=20.0),
                "V": F("float", 0.0, lo=0.0, hi=20.0),
                "i_rated": _pos(2.0),
                "tau_rated": _pos(1.67),
                "speed_rated_rpm": _pos(1500.0),
                "u_rated": _pos(326.6),
            },
        },
        # PMSM only: q-axis saturation i_q = psi_q/L_q (1 + (|psi_q|/psi_knee)^order) (Appendix E)
        "saturation_q": {
            "enabled": F("bool", False),
            "psi_knee": _pos(0.35, hi=100.0),  # Vs
            "order": _pos(4.0, hi=20.0),
        },
        "harmonics": F("harmonics", []),
        "initial": {
            "i_d": F("float", 0.0, lo=-1e4, hi=1e4),
            "i_q": F("float", 0.0, lo=-1e4, hi=1e4),
            "theta_m": F("float", 0.0, lo=-1e6, hi=1e6),
            # IM: rotor flux magnitude at t = 0 (Vs, along α); with i_d, i_q the machine starts
            # in the steady state of that flux (i_d, i_q ignored then); 0: demagnetized, i = 0
            "psi_r": F("float", 0.0, lo=0.0, hi=100.0),
        },
    },
    "inverter": {
        "limit": F("choice", "circle", choices=("circle", "hexagon")),
        "u_max": _pos(220.0, optional=True),
        "u_dc": _pos(None, optional=True),
        "hold": F("choice", "ab", choices=("ab", "dq")),
    },
    "sensor": {
        "conversion_time": F("float", 0.0, lo=0.0, hi=1e-2),
        "extra_delay": F("int", 0, lo=0, hi=1000),
        "gain": F("floats3", [1.0, 1.0, 1.0]),
        "offset": F("floats3", [0.0, 0.0, 0.0]),
        "noise_std": F("float", 0.0, lo=0.0, hi=1e3),
        "lsb": F("float", 0.0, lo=0.0, hi=1e3),
        # periodic interference on the measurement lines (Fig. 4.12): per-phase amplitude (A)
        "ping": F("floats3", [0.0, 0.0, 0.0], lo=-1e3, hi=1e3),
        "ping_period": F("float", 0.0, lo=0.0, hi=3600.0),  # s; 0 = no ping
        "ping_start": F("float", 0.0, lo=0.0, hi=3600.0),   # s
        "encoder_counts": F("int", 0, lo=0, hi=2**31),
        "speed_window": F("int", 1, lo=1, hi=100000),
    },
    "load": {
        "mode": F("choice", "speed", choices=("speed", "inertia")),
        "speed_rpm": F("points", [[0.0, 0.0]]),
        "interp": F("choice", "step", choices=("step", "linear")),
        "J": _pos(1e-2),
        "load_torque": F("points", [[0.0, 0.0]]),
        "friction": F("float", 0.0, lo=0.0, hi=1e3),
    },
    "controller": {
        "type": F("choice", "pi", choices=("pi", "deadbeat", "mpc", "openloop", "fcs", "custom")),
        "params": {
            # absolute values of the controller's own model copy (default: the machine's)
            "R_s": _pos(None, optional=True),
            "L_d": _pos(None, optional=True),
            "L_q": _pos(None, optional=True),
            "psi_pm": F("float", None, lo=0.0, hi=100.0, lo_open=True, optional=True),
        },
        "scale": {
            # multiplicative model error: L_q: 2.0 means L̂_q = 2 L_q (Fig. 2.8 b)
            "R_s": _pos(1.0),
            "L_d": _pos(1.0),
            "L_q": _pos(1.0),
            "psi_pm": F("float", 1.0, lo=0.0, hi=100.0, lo_open=True),
        },
        "u_max": _pos(None, optional=True),
        # deadbeat's rectangular limit (3.11)/(3.12) [U_d, U_q] (V); default: the rectangle with
        # U_d = 0.2 u_max whose corners touch the controller's voltage circle
        "u_limit": F("floats2", None, lo=0.0, lo_open=True, optional=True),
        "angle_advance": F("float", 1.5, lo=-10.0, hi=10.0),
        "pi": {
            "decoupling": F("bool", False),
            "two_dof": F("bool", False),
        },
        "deadbeat": {
            "q": F("q", 0.5),  # 1 conventional (3.31), 0 feedforward (3.37), else mixed (3.44)
            "estimator": F("bool", True),
            "T_LP": F("float", None, lo=0.0, hi=1.0, optional=True),  # null: 3 T_s; 0: α = 1
            "delay_compensation": F("bool", True),
            "governor": F("bool", True),
        },
        "mpc": {  # chapter 5: flatness-based long-horizon MPC (PMSM torque control)
            "horizon": F("float", 2e-3, lo=0.0, hi=1.0, lo_open=True),  # T (s)
            "n": F("int", 3, lo=1, hi=12),  # polynomial degree
            "w_L": F("float", 0.05, lo=0.0, hi=1e6),  # loss weight in (5.10)
            "solver": F("choice", "daqp", choices=("daqp", "seed_lp", "osqp", "unconstrained")),
            "i_max": _pos(None, optional=True),  # A; default the rated current
            "constraints": F("choice", "interlay", choices=("interlay", "bernstein")),
            "q": F("float", 1.0, lo=0.0, hi=1.0),  # mixed initial condition (5.2.4)
            "estimator": F("bool", True),
            "T_LP": F("float", None, lo=0.0, hi=1.0, optional=True),  # null: 3 T_s; 0: α = 1
        },
        "im": {  # induction machine field-oriented control (seed 4.2.3)
            "xi": F("float", 4.0, lo=0.0, hi=1e6),  # observer feedback ξ of (4.5)-(4.8)
            "flux_control": F("bool", True),  # deadbeat flux control (4.12)-(4.14); deadbeat only
            "i_sd_limit": F("floats2", [0.0, 7.0], lo=-1e4, hi=1e4),  # A, flux controller
            "flux_delay_compensation": F("bool", True),  # False: literal (4.13)/(4.14)
            "observer_psi_r0": F("float", None, lo=0.0, hi=100.0, optional=True),  # Vs, along α;
            # null: the machine's initial flux (premagnetized machine, known flux)
            "scale": {  # multiplicative model error of the controller's IM model
                "R_s": _pos(1.0), "R_r": _pos(1.0), "L_m": _pos(1.0),
                "L_sigma": _pos(1.0),  # both leakage inductances L_s - L_m, L_r - L_m
            },
            # σL_s of the deadbeat current controller's model only (its dynamic gain B (4.11)),
            # times this factor; observer and flux controller keep the model above (Fig. 4.16)
            "sigma_Ls_scale": _pos(1.0, hi=100.0),
            # efficiency optimizer (chapter 6): flux and torque references from the torque
            # request; off, rated flux, steady-state optimal (6.12) or dynamic optimal (6.28)
            "optimizer": {
                "mode": F("choice", "off", choices=("off", "rated", "steady_state", "dynamic")),
                "lam": _pos(200.0),  # eigenvalue λ of the torque transient (6.23) (1/s)
                "psi_min": _pos(0.2, hi=10.0),  # lower flux limit (6.13) (Vs)
                "i_max": _pos(None, optional=True),  # A, current saturation 6.3.1; null: rated
            },
        },
        "fcs": {  # finite-control-set predictive control (Appendix E), two-level inverter
            "q": F("float", 1.0, lo=0.0, hi=1.0),  # mixed initial condition, 1 conventional
            "governor": F("bool", True),
        },
        "custom": {  # your own controller class (docs/controller_plugins.md)
            "class": F("plugin", None, optional=True),
            "params": F("mapping", {}),
        },
        "openloop": {
            "frame": F("choice", "dq", choices=("dq", "ab")),
            "u_1": F("points", [[0.0, 0.0]]),
            "u_2": F("points", [[0.0, 0.0]]),
            "interp": F("choice", "step", choices=("step", "linear")),
        },
    },
    "references": {
        "torque": F("points", None, optional=True),
        "i_d": F("points", [[0.0, 0.0]]),
        "i_q": F("points", None, optional=True),
        "speed_rpm": F("points", [[0.0, 0.0]]),
        "psi_r": F("points", [[0.0, 0.9]]),  # IM rotor-flux reference (Vs)
        # point-to-point move (Fig. 6.9) replacing speed_rpm: revolutions in time (s) from t0,
        # duty cycle d = share at constant speed (drive_ros.core.profiles.positioning_points)
        "positioning": {
            "revolutions": _pos(None, optional=True),
            "time": _pos(2.5, hi=3600.0),
            "t0": F("float", 0.0, lo=0.0, hi=3600.0),
            "d": F("float", 0.5, lo=0.0, hi=0.99),
        },
        "interp": F("choice", "step", choices=("step", "linear")),
    },
    "speed_control": {
        "enabled": F("bool", False),
        "decimation": F("int", 16, lo=1, hi=100000),
        "K_p": _pos(None, optional=True),
        "T_i": _pos(None, optional=True),
        "tau_max": _pos(10.5),
    },
    # what the seed reports, machine-readable, for the reproduction report: summary.json path ->
    # number, or {value, rel_tol (default 0.1), note}; e.g. "step.overshoot": 40.4
    "seed_values": F("seed_values", {}),
    # bench protection: trips end the run with the inverter in its safe state (issue 7)
    "protection": {
        "i_trip": _pos(None, optional=True),  # peak phase current (A)
        "u_trip": _pos(None, optional=True),  # induced (back-EMF) voltage magnitude (V)
        "safe_state": F("choice", "short_circuit", choices=("short_circuit", "open_circuit")),
    },
    "metrics": {
        "signal": F("choice", "i_q", choices=("i_d", "i_q", "torque", "speed", "psi_r")),
        "t_step": F("float", None, lo=0.0, hi=3600.0, optional=True),
        # figure metrics added to the summary (drive_ros.core.summary.figure_summaries)
        "ripple": F("bool", False),       # RMS of i_d, i_q about their means over the tail
        "oscillation": F("bool", False),  # decay of the tracking error after the step
        "ping": F("bool", False),         # voltage reaction to sensor.ping / available voltage
        "estimate": F("bool", False),     # steady-state ê and u_R (deadbeat) over the tail
        "energy": F("bool", False),       # IM energy account (input, losses, mechanical)
        "spectrum": F("bool", False),     # i_q spectrum at the current limit, switching freq.
        "band": F("floats2", [2000.0, 16000.0], lo=0.0, hi=1e7),  # Hz, spectrum peak search
        "tail": F("float", 0.005, lo=0.0, hi=3600.0, lo_open=True),    # s, end of the record
        "window": F("float", 0.001, lo=0.0, hi=3600.0, lo_open=True),  # s, decay / ping window
    },
}


def _check_number(path: str, f: F, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(path, f"expected a number, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ScenarioError(path, f"must be finite, got {v}")
    if f.lo is not None and (v < f.lo or (f.lo_open and v == f.lo)):
        raise ScenarioError(path, f"must be {'>' if f.lo_open else '>='} {f.lo}, got {v}")
    if f.hi is not None and v > f.hi:
        raise ScenarioError(path, f"must be <= {f.hi}, got {v}")
    return v


def _check_field(path: str, f: F, v):
    if v is None:
        if f.optional:
            return None
        raise ScenarioError(path, "must not be null")
    if f.kind == "float":
        return _check_number(path, f, v)
    if f.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(path, f"expected an integer, got {type(v).__name__} {v!r}")
        return int(_check_number(path, f, v))
    if f.kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(path, f"expected true/false, got {v!r}")
        return v
    if f.kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, f"expected a string, got {type(v).__name__}")
        return v
    if f.kind == "choice":
        if v not in f.choices:
            raise ScenarioError(path, f"must be one of {list(f.choices)}, got {v!r}")
        return v
    if f.kind in ("floats3", "floats2"):
        n = 3 if f.kind == "floats3" else 2
        if not isinstance(v, list) or len(v) != n:
            raise ScenarioError(path, f"expected a list of {n} numbers, got {v!r}")
        item = F("float", lo=f.lo, hi=f.hi, lo_open=f.lo_open)
        return [_check_number(f"{path}[{i}]", item, x) for i, x in enumerate(v)]
    if f.kind == "q":  # one value, or [q_d, q_q], each in [0, 1]
        item = F("float", lo=0.0, hi=1.0)
        if isinstance(v, list):
            if len(v) != 2:
                raise ScenarioError(path, f"expected a number or [q_d, q_q], got {v!r}")
            return [_check_number(f"{path}[{i}]", item, x) for i, x in enumerate(v)]
        return _check_number(path, item, v)
    if f.kind == "points":
        return _check_points(path, v)
    if f.kind == "harmonics":
        return _check_harmonics(path, v)
    if f.kind == "seed_values":
        return _check_seed_values(path, v)
    if f.kind == "plugin":
        return _check_plugin(path, v)
    if f.kind == "mapping":
        return _check_mapping(path, v)
    raise AssertionError(f.kind)


_POINT_VALUE = F("float", lo=-1e6, hi=1e6)  # profile values (A, V, N·m, rpm, Vs)


def _check_points(path: str, v):
    """A profile: a number (constant) or a list of ``[t, value]`` with non-decreasing t >= 0."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return [[0.0, _check_number(path, _POINT_VALUE, v)]]
    if not isinstance(v, list) or not v:
        raise ScenarioError(path, f"expected a number or a list of [t, value] points, got {v!r}")
    out, t_prev = [], 0.0
    for i, p in enumerate(v):
        if not isinstance(p, list) or len(p) != 2:
            raise ScenarioError(f"{path}[{i}]", f"expected [t, value], got {p!r}")
        t = _check_number(f"{path}[{i}][0]", F("float", lo=0.0, hi=3600.0), p[0])
        if t < t_prev:
            raise ScenarioError(f"{path}[{i}][0]", f"times must not decrease ({t} < {t_prev})")
        t_prev = t
        out.append([t, _check_number(f"{path}[{i}][1]", _POINT_VALUE, p[1])])
    return out


# controller.custom.class: "package.module:Class", "path/file.py:Class" or an entry-point name
_PLUGIN_SPEC = re.compile(r"^(?:[A-Za-z_][\w.]*|[^:]+\.py):[A-Za-z_]\w*$|^[A-Za-z_][\w.-]*$")


def _check_plugin(path: str, v):
    if not isinstance(v, str) or not _PLUGIN_SPEC.match(v):
        raise ScenarioError(path, "expected 'package.module:ClassName', 'path/to/file.py:"
                            f"ClassName' or an entry-point name (group drive_ros.controllers), "
                            f"got {v!r}")
    return v


def _check_mapping(path: str, v):
    """Keyword arguments: identifiers -> YAML values whose numbers are finite."""
    if not isinstance(v, dict):
        raise ScenarioError(path, f"expected a mapping of parameter names to values, got {v!r}")

    def finite(where, x):
        if isinstance(x, float) and not math.isfinite(x):
            raise ScenarioError(where, f"must be finite, got {x}")
        for i, item in (x.items() if isinstance(x, dict) else
                        enumerate(x) if isinstance(x, list) else ()):
            finite(f"{where}.{i}" if isinstance(x, dict) else f"{where}[{i}]", item)

    for key, item in v.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise ScenarioError(f"{path}.{key}", "parameter names must be Python identifiers")
        finite(f"{path}.{key}", item)
    return copy.deepcopy(v)


HARMONIC_FIELDS = {
    "order": F("int", None, lo=1, hi=1000),
    "psi_d": F("float", 0.0, lo=-10.0, hi=10.0),
    "psi_q": F("float", 0.0, lo=-10.0, hi=10.0),
    "phase": F("float", 0.0, lo=-100.0, hi=100.0),
}


def _check_harmonics(path: str, v):
    if not isinstance(v, list):
        raise ScenarioError(path, f"expected a list of harmonics, got {v!r}")
    return [_validate(f"{path}[{i}]", HARMONIC_FIELDS, h) for i, h in enumerate(v)]


SEED_VALUE_FIELDS = {
    "value": F("float", None, lo=-1e12, hi=1e12),
    "rel_tol": F("float", 0.1, lo=0.0, hi=100.0),
    "bound": F("choice", "point", choices=("point", "at_least", "at_most")),  # "more than 100 mA"
    "note": F("str", ""),
}


def _check_seed_values(path: str, v):
    if not isinstance(v, dict):
        raise ScenarioError(path, f"expected a mapping of summary paths to values, got {v!r}")
    out = {}
    for key, item in v.items():
        where = f"{path}.{key}"
        if not isinstance(key, str) or not key:
            raise ScenarioError(where, "keys must be summary.json paths like step.overshoot")
        if not isinstance(item, dict):
            item = {"value": item}
        out[key] = _validate(where, SEED_VALUE_FIELDS, item)
    return out


def _validate(path: str, schema: dict, data) -> dict:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(path, f"expected a mapping, got {type(data).__name__}")
    for key in data:
        if key not in schema:
            where = f"{path}.{key}" if path else str(key)
            raise ScenarioError(where, f"unknown key (allowed: {', '.join(schema)})")
    out = {}
    for key, spec in schema.items():
        sub = f"{path}.{key}" if path else key
        if isinstance(spec, dict):
            out[key] = _validate(sub, spec, data.get(key))
        elif key in data:
            out[key] = _check_field(sub, spec, data[key])
        elif spec.default is None and not spec.optional:
            raise ScenarioError(sub, "is required")
        else:
            out[key] = copy.deepcopy(spec.default)
    return out


def _check_consistency(sc: dict) -> None:
    t_s_ns = sc["T_s"] * 1e9
    if abs(t_s_ns - round(t_s_ns)) > 1e-6:
        raise ScenarioError("T_s", f"must be a whole number of nanoseconds, got {sc['T_s']}")
    inv = sc["inverter"]
    if inv["limit"] == "circle" and inv["u_max"] is None:
        raise ScenarioError("inverter.u_max", "is required for limit: circle")
    if inv["limit"] == "hexagon" and inv["u_dc"] is None:
        raise ScenarioError("inverter.u_dc", "is required for limit: hexagon")
    refs = sc["references"]
    if refs["torque"] is not None and refs["i_q"] is not None:
        raise ScenarioError("references.i_q", "give either references.torque or references.i_q")
    if sc["speed_control"]["enabled"] and sc["load"]["mode"] != "inertia":
        raise ScenarioError("speed_control.enabled", "speed control needs load.mode: inertia")
    _check_machine(sc)


def _check_machine(sc: dict) -> None:
    """Combinations the machine types support, and the machine parameters themselves."""
    from .bench import controller_params, machine_params  # the builders own the validation

    kind = sc["machine"]["type"]
    if sc["controller"]["type"] == "custom" and sc["controller"]["custom"]["class"] is None:
        raise ScenarioError("controller.custom.class", "is required for controller.type custom")
    if kind != "pmsm":
        allowed = ("pi", "deadbeat") if kind == "im" else ("pi", "deadbeat", "openloop", "custom")
        if sc["controller"]["type"] not in allowed:
            raise ScenarioError("machine.type", f"{kind} supports controller.type "
                                f"{' or '.join(allowed)}, got {sc['controller']['type']!r}")
        if sc["protection"]["safe_state"] == "open_circuit":
            raise ScenarioError("protection.safe_state", f"open_circuit is only modelled for "
                                f"the PMSM (machine.type {kind})")
    if sc["controller"]["type"] == "fcs":
        if sc["inverter"]["limit"] != "hexagon" or sc["inverter"]["hold"] != "ab":
            raise ScenarioError("controller.type", "fcs switches a two-level inverter: needs "
                                "inverter.limit hexagon (u_dc) and hold ab")
    if sc["machine"]["saturation_q"]["enabled"]:
        if kind != "pmsm":
            raise ScenarioError("machine.saturation_q.enabled", "only for machine.type pmsm")
        if sc["machine"]["harmonics"]:
            raise ScenarioError("machine.harmonics", "not modelled with machine.saturation_q")
        if sc["inverter"]["hold"] != "ab":
            raise ScenarioError("inverter.hold", "machine.saturation_q needs hold: ab")
        if sc["protection"]["safe_state"] == "open_circuit":
            raise ScenarioError("protection.safe_state", "open_circuit is not modelled with "
                                "machine.saturation_q")
    if kind == "im":
        im = sc["controller"]["im"]
        if im["optimizer"]["mode"] != "off" and not (sc["controller"]["type"] == "deadbeat"
                                                     and im["flux_control"]):
            raise ScenarioError("controller.im.optimizer.mode", "the efficiency optimizer needs "
                                "controller.type deadbeat with controller.im.flux_control")
        if sc["inverter"]["hold"] != "ab":
            raise ScenarioError("inverter.hold", "the induction machine needs hold: ab")
        if sc["machine"]["harmonics"] and sc["machine"]["initial"]["psi_r"] == 0.0:
            raise ScenarioError("machine.initial.psi_r", "must be > 0 with machine.harmonics "
                                "(the IM's harmonic flux is fixed to the rotor-flux angle)")
    for build, where in ((machine_params, "machine.params" if kind == "pmsm"
                          else f"machine.{kind}.params"),
                         (controller_params, "controller.im.scale" if kind == "im"
                          else "controller.params")):
        try:
            build(sc)
        except ValueError as exc:
            field, _, text = str(exc).partition(": ")
            raise ScenarioError(f"{where}.{field}" if text else where, text or str(exc)) from None
    if kind == "synrm":
        c = controller_params(sc)
        if not c.L_d > c.L_q:
            raise ScenarioError("controller.params.L_d", f"the SynRM controller model needs "
                                f"L_d > L_q (reluctance torque), got {c.L_d} <= {c.L_q}")


def validate(raw) -> dict:
    """Validate a raw scenario mapping; return it with every default filled in."""
    sc = _validate("", SCHEMA, raw)
    _check_consistency(sc)
    return sc


def apply_override(raw: dict, assignment: str) -> None:
    """Apply one ``--set key.path=value`` (value parsed as YAML) to a raw scenario mapping."""
    if "=" not in assignment:
        raise ScenarioError(assignment, "an override must look like key.path=value")
    key, text = assignment.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ScenarioError(key, "empty key in override")
    try:
        value = _yaml(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(key, f"value is not valid YAML: {exc}") from None
    node, spec = raw, SCHEMA
    for i, part in enumerate(parts):
        where = ".".join(parts[: i + 1])
        if isinstance(spec, F) and spec.kind == "mapping":
            pass  # free keys inside a mapping field (controller.custom.params.K_p)
        elif not isinstance(spec, dict) or part not in spec:
            raise ScenarioError(where, "unknown key")
        else:
            spec = spec[part]
        if i == len(parts) - 1:
            node[part] = value
        else:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ScenarioError(where, "is not a mapping")
            node = child


def load(path: str | Path, overrides: list[str] = (), seed: int | None = None) -> dict:
    """Read, override and validate a scenario file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError("", f"cannot read scenario {path}: {exc.strerror}") from None
    try:
        raw = _yaml(text)
    except yaml.YAMLError as exc:
        raise ScenarioError("", f"{path} is not valid YAML: {exc}") from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError("", f"{path}: a scenario must be a mapping")
    for assignment in overrides:
        apply_override(raw, assignment)
    if seed is not None:
        raw["seed"] = seed
    return validate(raw)


def dump(sc: dict) -> str:
    """YAML text of a validated scenario (reloads to the same dict)."""
    return yaml.safe_dump(sc, sort_keys=False)
