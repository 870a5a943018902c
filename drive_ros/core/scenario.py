"""Scenario files: schema, validation and ``--set`` overrides.

A scenario (YAML) describes one experiment: machine, inverter, sensor, load, controller, references,
duration and seed. Validation happens before anything starts; every error names the field by its
dotted path (``controller.scale.L_q``) and raises :class:`ScenarioError`. The validated scenario is a
plain nested dict with every default filled in, so it can be written back out and reloaded unchanged.

Units are SI except where the key says otherwise (``*_rpm``).

Hostile input is bounded before it costs anything (README, "Reliability: hostile input"): a
scenario file is read only if it is a regular file of at most :data:`MAX_BYTES` of UTF-8 text;
the file and its overrides together may hold at most :data:`MAX_NODES` YAML nodes, counted with
every alias expanded, nested at most :data:`MAX_DEPTH` deep; a key given twice in one mapping is
an error; messages quote at most :data:`QUOTE` characters of a value. Reading and parsing import
nothing beyond PyYAML, so a rejected file costs a few MB and milliseconds. Parameter combinations
that a plant cannot integrate in bounded work are rejected as well (:func:`_check_work`).
"""
from __future__ import annotations

import copy
import math
import os
import re
import reprlib
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

MAX_BYTES = 256 * 1024  # a scenario file, and all override values of one scenario together
MAX_NODES = 10_000  # YAML nodes (scalars, lists, mappings) of a scenario, aliases expanded
MAX_DEPTH = 32  # nesting of YAML nodes
QUOTE = 100  # characters of a value quoted in an error message

_repr = reprlib.Repr()
_repr.maxstring = _repr.maxother = _repr.maxlong = QUOTE
_repr.maxlist = _repr.maxdict = _repr.maxtuple = 8
_repr.maxlevel = 4


def quote(value) -> str:
    """``repr(value)`` cut to about :data:`QUOTE` characters, for error messages."""
    text = _repr.repr(value)
    return text if len(text) <= QUOTE else text[:QUOTE - 3] + "..."


def _key(key) -> str:
    """A mapping key as a path component: the key itself if short, else cut (``...``)."""
    text = key if isinstance(key, str) else quote(key)
    return text if len(text) <= QUOTE else text[:QUOTE - 3] + "..."


class _Budget:
    """What one scenario (its file and its overrides together) may still use of MAX_BYTES of
    text and MAX_NODES YAML nodes."""

    def __init__(self):
        self.bytes = MAX_BYTES
        self.nodes = MAX_NODES


class _Bounded(yaml.composer.Composer, yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
    """YAML 1.1 safe loading, bounded and strict (the events come from a parser class beside it).

    It also reads ``125e-6`` (no decimal point) as a float, as YAML 1.2 and every engineer do.
    Every node is counted against the budget as it is composed, an alias with the full size of
    the node it names (a "billion laughs" stops after MAX_NODES, before anything is expanded); an
    alias inside its own anchor (a recursive structure) and nesting deeper than MAX_DEPTH are
    errors, and so is a key given twice in one mapping (merge keys ``<<`` excepted: their keys may
    be overridden, as YAML defines). Errors are ScenarioError naming the dotted path.
    """

    def __init__(self, budget: _Budget, root: str = ""):
        yaml.composer.Composer.__init__(self)
        yaml.constructor.SafeConstructor.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self._budget = budget
        self._path = [root] if root else []
        self._sizes: dict[str, int] = {}  # anchor -> nodes of its node, aliases expanded

    def _where(self) -> str:
        out = ""
        for part in filter(None, self._path):
            out += part if part.startswith("[") or not out else f".{part}"
        return out

    def _fail(self, message: str, mark) -> None:
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ScenarioError(self._where(), message + at)

    def _spend(self, nodes: int, mark) -> None:
        self._budget.nodes -= nodes
        if self._budget.nodes < 0:
            self._fail(f"more than {MAX_NODES} YAML nodes (aliases expanded)", mark)

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(index, yaml.ScalarNode):
            self._path.append(_key(index.value))
        elif isinstance(index, int):
            self._path.append(f"[{index}]")
        else:  # a mapping key
            self._path.append("")
        try:
            if isinstance(event, yaml.AliasEvent):
                node = super().compose_node(parent, index)  # undefined alias: ComposerError
                size = self._sizes.get(event.anchor)
                if size is None:
                    self._fail(f"alias *{_key(event.anchor)} inside its own anchor (a "
                               f"recursive structure)", event.start_mark)
                self._spend(size, event.start_mark)
                return node
            if len(self._path) > MAX_DEPTH:
                self._fail(f"nested deeper than {MAX_DEPTH} levels", event.start_mark)
            left = self._budget.nodes
            self._spend(1, event.start_mark)
            node = super().compose_node(parent, index)
            if event.anchor is not None:
                self._sizes[event.anchor] = left - self._budget.nodes
            if isinstance(node, yaml.MappingNode):
                self._check_keys(node)
            return node
        finally:
            self._path.pop()

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError) as exc:  # int("1" * 5000), a date 2001-02-30, ...
            raise yaml.constructor.ConstructorError(None, None, _shorten(str(exc)),
                                                    node.start_mark) from None

    def _check_keys(self, node: yaml.MappingNode) -> None:
        seen = {}
        for key, _ in node.value:
            if not isinstance(key, yaml.ScalarNode) or key.tag == "tag:yaml.org,2002:merge":
                continue
            first = seen.setdefault((key.tag, key.value), key)
            if first is not key:
                self._path.append(_key(key.value))
                raise ScenarioError(self._where(), f"duplicate key on line "
                                    f"{key.start_mark.line + 1} (first on line "
                                    f"{first.start_mark.line + 1})")


_Bounded.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


class _PyLoader(_Bounded, yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser):
    """The bounded loader on PyYAML's pure-Python parser (no libyaml)."""

    def __init__(self, text: str, budget: _Budget, root: str = ""):
        yaml.reader.Reader.__init__(self, text)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        _Bounded.__init__(self, budget, root)

    def fetch_flow_collection_start(self, TokenClass):
        # the scanner's cost per token grows with the open flow collections: bound them here
        if self.flow_level >= MAX_DEPTH:
            self._fail(f"nested deeper than {MAX_DEPTH} levels", self.get_mark())
        super().fetch_flow_collection_start(TokenClass)


if yaml.__with_libyaml__:
    from yaml.cyaml import CParser

    class _CLoader(_Bounded, CParser):
        """The bounded loader on libyaml's parser (the events 5x faster)."""

        def __init__(self, text: str, budget: _Budget, root: str = ""):
            CParser.__init__(self, text)
            _Bounded.__init__(self, budget, root)

    _Loader = _CLoader
else:
    _Loader = _PyLoader


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a PyYAML error: what and where."""
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        what = exc.problem or exc.context or "invalid YAML"
        if exc.problem and exc.context:
            what = f"{exc.context}: {what}"
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        return f"{_shorten(what)}{at}"
    return _shorten(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)


def _shorten(text: str, n: int = 2 * QUOTE) -> str:
    text = " ".join(text.split())
    return text if len(text) <= n else text[:n - 3] + "..."


def parse_yaml(text: str, budget: _Budget | None = None, where: str = ""):
    """Parse YAML text with the bounded loader; ScenarioError naming ``where`` otherwise.

    ``budget`` is shared by the file and the overrides of one scenario (a new one if None).
    """
    budget = _Budget() if budget is None else budget
    try:
        size = len(text.encode("utf-8"))
    except UnicodeEncodeError as exc:
        raise ScenarioError(where, f"is not UTF-8 text (character {exc.object[exc.start]!a} "
                            f"at {exc.start})") from None
    budget.bytes -= size
    if budget.bytes < 0:
        raise ScenarioError(where, f"more than {MAX_BYTES} bytes of YAML text")
    loader = _Loader(text, budget, where)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        raise ScenarioError(where, f"not valid YAML: {_yaml_problem(exc)}") from None
    finally:
        loader.dispose()


_FILE_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISSOCK, "a socket"))


def _file_kind(mode: int) -> str:
    return next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")


def read_text(path: str | Path) -> str:
    """The text of a scenario file: a regular file of at most MAX_BYTES of UTF-8.

    A FIFO, a device, a directory or a socket is refused from its ``stat`` alone, before it is
    opened (opening can block or have side effects); ScenarioError (field ``""``) otherwise. The
    messages do not repeat the path: the caller names the file.
    """
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError("", f"is {_file_kind(st.st_mode)}, not a regular file")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise ScenarioError("", f"cannot read it: {exc.strerror}") from None
    try:
        st = os.fstat(fd)  # the file opened is the file checked
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError("", f"is {_file_kind(st.st_mode)}, not a regular file")
        chunks, size = [], 0
        while size <= MAX_BYTES:  # st_size may be 0 (/proc) or grow: read at most MAX_BYTES + 1
            chunk = os.read(fd, MAX_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ScenarioError("", f"cannot read it: {exc.strerror}") from None
    finally:
        os.close(fd)
    if max(size, st.st_size) > MAX_BYTES:
        raise ScenarioError("", f"is larger than {MAX_BYTES} bytes")
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError("", f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at "
                            f"offset {exc.start})") from None


class ScenarioError(ValueError):
    """A scenario or override is invalid; ``field`` is the dotted path of the culprit (cut to
    2 QUOTE characters: a path can be made of hostile keys)."""

    def __init__(self, field: str, message: str):
        if len(field) > 2 * QUOTE:
            field = field[:2 * QUOTE - 3] + "..."
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field


@dataclass(frozen=True)
class F:
    """One scalar/list field of the schema."""

    kind: str  # "float", "int", "bool", "str", "name", "choice", "points", "floats3", "floats2",
    # "q", "harmonics", "seed_values"
    default: Any = None
    lo: float | None = None
    hi: float | None = None
    choices: tuple = ()
    lo_open: bool = False  # True: value must be > lo
    optional: bool = False  # None allowed


def _pos(default, optional=False, hi=1e6, lo=0.0):
    """A positive quantity: > 0, or >= ``lo`` (a floor) if given."""
    return F("float", default, lo=lo, lo_open=lo == 0.0, optional=optional, hi=hi)


# Floors of the physical parameters: far below any real machine (a 1 MW machine has R_s ≈ 1 mΩ
# and L ≈ 100 µH), far above where the models' float arithmetic under- or overflows (an
# inductance of 1e-300 H gives currents of 1e300 A within one period); scales of the
# controller's model error within 1e-3..1e3
OHM, HENRY, VOLTSEC, VOLT, AMP = 1e-6, 1e-7, 1e-4, 1e-3, 1e-3


def _scale(default=1.0, hi=1e3):
    return _pos(default, hi=hi, lo=1e-3)


# a scenario's name names its output directory (out/<name>) and its report figure: one plain
# path component, never a path
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")

SCHEMA: dict[str, Any] = {
    "name": F("name", "unnamed"),
    "description": F("str", ""),
    "reproduces": F("str", ""),
    "seed_reports": F("str", ""),
    "seed": F("int", 0, lo=0, hi=2**63 - 1),
    "T_s": F("float", 62.5e-6, lo=1e-6, hi=1e-2),
    # s; null: a graph run that goes on until stopped (Ctrl-C, SIGTERM)
    "duration": F("float", 0.02, lo=0.0, hi=3600.0, lo_open=True, optional=True),
    "machine": {
        # pmsm: params (Table B.1); im: machine.im (Table B.2); synrm: machine.synrm
        "type": F("choice", "pmsm", choices=("pmsm", "im", "synrm")),
        "params": {
            "R_s": _pos(0.92, lo=OHM),
            "L_d": _pos(4.8e-3, lo=HENRY),
            "L_q": _pos(7.2e-3, lo=HENRY),
            "psi_pm": _pos(0.334, hi=100.0, lo=VOLTSEC),
            "n_p": F("int", 3, lo=1, hi=100),
            "k_fe": F("float", 1.27, lo=0.0, hi=1e3),
            "i_rated": _pos(8.0, lo=AMP),
            "tau_rated": _pos(10.5),
            "speed_rated_rpm": _pos(3000.0),
            "u_rated": _pos(560.0, lo=VOLT),
        },
        "im": {  # induction machine, section 2.3; defaults Table B.2
            "params": {
                "R_s": _pos(2.66, lo=OHM),
                "R_r": _pos(2.27, lo=OHM),
                "L_s": _pos(0.255, lo=HENRY),
                "L_r": _pos(0.255, lo=HENRY),
                "L_m": _pos(0.245, lo=HENRY),  # secant magnetizing inductance at psi_rated
                "n_p": F("int", 1, lo=1, hi=100),
                "R_fe": _pos(1400.0, lo=1e-3),
                "i_rated": _pos(7.0, lo=AMP),
                "tau_rated": _pos(7.4),
                "speed_rated_rpm": _pos(2840.0),
                "u_rated": _pos(560.0, lo=VOLT),
                "psi_rated": _pos(0.9, lo=1e-3),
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
                "R_s": _pos(12.0, lo=OHM),
                "n_p": F("int", 2, lo=1, hi=100),
                "a_d0": _pos(1.43, lo=1e-3),
                "a_dd": F("float", 4.25, lo=0.0, hi=1e6),
                "S": F("float", 4.0, lo=0.0, hi=20.0),
                "a_q0": _pos(1.79, lo=1e-3),
                "a_qq": F("float", 32.2, lo=0.0, hi=1e6),
                "T": F("float", 2.0, lo=0.0, hi=20.0),
                "a_dq": F("float", 11.0, lo=0.0, hi=1e6),
                "U": F("float", 1.0, lo=0.0, hi=20.0),
                "V": F("float", 0.0, lo=0.0, hi=20.0),
                "i_rated": _pos(2.0, lo=AMP),
                "tau_rated": _pos(1.67),
                "speed_rated_rpm": _pos(1500.0),
                "u_rated": _pos(326.6, lo=VOLT),
            },
        },
        # PMSM only: q-axis saturation i_q = psi_q/L_q (1 + (|psi_q|/psi_knee)^order) (Appendix E)
        "saturation_q": {
            "enabled": F("bool", False),
            "psi_knee": _pos(0.35, hi=100.0, lo=1e-3),  # Vs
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
        "u_max": _pos(220.0, optional=True, lo=VOLT),
        "u_dc": _pos(None, optional=True, lo=VOLT),
        "hold": F("choice", "ab", choices=("ab", "dq")),
        # interlocking (dead) time of the two-level inverter (s), averaged voltage error
        # -sign(i_x) t_d/T_sw u_dc per leg (drive_ros.core.inverter.DeadTime); needs u_dc
        "dead_time": F("float", 0.0, lo=0.0, hi=1e-3),
        "dead_time_compensation": F("bool", False),  # with the previous period's current sign
        "switching_period": _pos(None, optional=True, hi=1.0),  # T_sw (s); null: T_s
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
        "J": _pos(1e-2, lo=1e-7),
        "load_torque": F("points", [[0.0, 0.0]]),
        "friction": F("float", 0.0, lo=0.0, hi=1e3),
    },
    "controller": {
        "type": F("choice", "pi", choices=("pi", "deadbeat", "mpc", "openloop", "fcs")),
        "params": {
            # absolute values of the controller's own model copy (default: the machine's)
            "R_s": _pos(None, optional=True, lo=OHM),
            "L_d": _pos(None, optional=True, lo=HENRY),
            "L_q": _pos(None, optional=True, lo=HENRY),
            "psi_pm": _pos(None, optional=True, hi=100.0, lo=VOLTSEC),
        },
        "scale": {
            # multiplicative model error: L_q: 2.0 means L̂_q = 2 L_q (Fig. 2.8 b)
            "R_s": _scale(),
            "L_d": _scale(),
            "L_q": _scale(),
            "psi_pm": _scale(hi=100.0),
        },
        "u_max": _pos(None, optional=True, lo=VOLT),
        # deadbeat's rectangular limit (3.11)/(3.12) [U_d, U_q] (V); default: the rectangle with
        # U_d = 0.2 u_max whose corners touch the controller's voltage circle
        "u_limit": F("floats2", None, lo=VOLT, optional=True),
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
            "i_max": _pos(None, optional=True, lo=AMP),  # A; default the rated current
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
                "R_s": _scale(), "R_r": _scale(), "L_m": _scale(),
                "L_sigma": _scale(),  # both leakage inductances L_s - L_m, L_r - L_m
            },
            # σL_s of the deadbeat current controller's model only (its dynamic gain B (4.11)),
            # times this factor; observer and flux controller keep the model above (Fig. 4.16)
            "sigma_Ls_scale": _scale(hi=100.0),
            # efficiency optimizer (chapter 6): flux and torque references from the torque
            # request; off, rated flux, steady-state optimal (6.12) or dynamic optimal (6.28)
            "optimizer": {
                "mode": F("choice", "off", choices=("off", "rated", "steady_state", "dynamic")),
                "lam": _pos(200.0),  # eigenvalue λ of the torque transient (6.23) (1/s)
                "psi_min": _pos(0.2, hi=10.0, lo=1e-3),  # lower flux limit (6.13) (Vs)
                # A, current saturation 6.3.1; null: rated
                "i_max": _pos(None, optional=True, lo=AMP),
            },
        },
        "fcs": {  # finite-control-set predictive control (Appendix E), two-level inverter
            "q": F("float", 1.0, lo=0.0, hi=1.0),  # mixed initial condition, 1 conventional
            "governor": F("bool", True),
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
        "T_i": _pos(None, optional=True, lo=1e-6),
        "tau_max": _pos(10.5),
    },
    # what the seed reports, machine-readable, for the reproduction report: label (by default
    # the summary.json path) -> {value, class, ...} (SEED_VALUE_FIELDS, drive_ros.report)
    "seed_values": F("seed_values", {}),
    # a variant of another scenario with one bench mechanism switched on (the report shows both)
    "variant_of": F("str", ""),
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
        "field_weakening": F("bool", False),  # transient i_d dip below its final value (MPC)
        "cruise": F("bool", False),       # torque ripple at constant speed reference (Fig. 6.9)
        # closed-form values of the seed's equations for this scenario's parameters (no run):
        # stability limits, step overshoot, rated-point losses (drive_ros.core.analysis.closed_form)
        "analysis": F("bool", False),
        "band": F("floats2", [2000.0, 16000.0], lo=0.0, hi=1e7),  # Hz, spectrum peak search
        "tail": F("float", 0.005, lo=0.0, hi=3600.0, lo_open=True),    # s, end of the record
        "window": F("float", 0.001, lo=0.0, hi=3600.0, lo_open=True),  # s, decay / ping window
    },
}


def _check_number(path: str, f: F, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(path, f"expected a number, got {type(v).__name__} {quote(v)}")
    try:
        v = float(v)
    except OverflowError:  # an integer beyond the float range
        raise ScenarioError(path, f"out of range, got {quote(v)}") from None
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
    if f.kind == "int":  # compared as an integer: no rounding through float
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(path, f"expected an integer, got {type(v).__name__} {quote(v)}")
        if f.lo is not None and v < f.lo:
            raise ScenarioError(path, f"must be >= {f.lo}, got {quote(v)}")
        if f.hi is not None and v > f.hi:
            raise ScenarioError(path, f"must be <= {f.hi}, got {quote(v)}")
        return v
    if f.kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(path, f"expected true/false, got {quote(v)}")
        return v
    if f.kind in ("str", "name"):
        if not isinstance(v, str):
            raise ScenarioError(path, f"expected a string, got {type(v).__name__}")
        if f.kind == "name" and not (NAME.fullmatch(v) and ".." not in v):
            raise ScenarioError(path, f"must be a plain name (letters, digits, _ . -; no path "
                                f"separator, no '..', at most 100 characters), got {quote(v)}")
        return v
    if f.kind == "choice":
        if v not in f.choices:
            raise ScenarioError(path, f"must be one of {list(f.choices)}, got {quote(v)}")
        return v
    if f.kind in ("floats3", "floats2"):
        n = 3 if f.kind == "floats3" else 2
        if not isinstance(v, list) or len(v) != n:
            raise ScenarioError(path, f"expected a list of {n} numbers, got {quote(v)}")
        item = F("float", lo=f.lo, hi=f.hi, lo_open=f.lo_open)
        return [_check_number(f"{path}[{i}]", item, x) for i, x in enumerate(v)]
    if f.kind == "q":  # one value, or [q_d, q_q], each in [0, 1]
        item = F("float", lo=0.0, hi=1.0)
        if isinstance(v, list):
            if len(v) != 2:
                raise ScenarioError(path, f"expected a number or [q_d, q_q], got {quote(v)}")
            return [_check_number(f"{path}[{i}]", item, x) for i, x in enumerate(v)]
        return _check_number(path, item, v)
    if f.kind == "points":
        return _check_points(path, v)
    if f.kind == "harmonics":
        return _check_harmonics(path, v)
    if f.kind == "seed_values":
        return _check_seed_values(path, v)
    raise AssertionError(f.kind)


_POINT_VALUE = F("float", lo=-1e6, hi=1e6)  # profile values (A, V, N·m, rpm, Vs)


def _check_points(path: str, v):
    """A profile: a number (constant) or a list of ``[t, value]`` with non-decreasing t >= 0."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return [[0.0, _check_number(path, _POINT_VALUE, v)]]
    if not isinstance(v, list) or not v:
        raise ScenarioError(path, "expected a number or a list of [t, value] points, got "
                                  f"{quote(v)}")
    out, t_prev = [], 0.0
    for i, p in enumerate(v):
        if not isinstance(p, list) or len(p) != 2:
            raise ScenarioError(f"{path}[{i}]", f"expected [t, value], got {quote(p)}")
        t = _check_number(f"{path}[{i}][0]", F("float", lo=0.0, hi=3600.0), p[0])
        if t < t_prev:
            raise ScenarioError(f"{path}[{i}][0]", f"times must not decrease ({t} < {t_prev})")
        t_prev = t
        out.append([t, _check_number(f"{path}[{i}][1]", _POINT_VALUE, p[1])])
    return out


HARMONIC_FIELDS = {
    "order": F("int", None, lo=1, hi=1000),
    "psi_d": F("float", 0.0, lo=-10.0, hi=10.0),
    "psi_q": F("float", 0.0, lo=-10.0, hi=10.0),
    "phase": F("float", 0.0, lo=-100.0, hi=100.0),
}


MAX_HARMONICS = 16  # flux harmonics of a machine (each adds two states to the plant's model)


def _check_harmonics(path: str, v):
    if not isinstance(v, list):
        raise ScenarioError(path, f"expected a list of harmonics, got {quote(v)}")
    if len(v) > MAX_HARMONICS:
        raise ScenarioError(path, f"at most {MAX_HARMONICS} harmonics, got {len(v)}")
    return [_validate(f"{path}[{i}]", HARMONIC_FIELDS, h) for i, h in enumerate(v)]


SEED_VALUE_FIELDS = {
    "value": F("float", None, lo=-1e12, hi=1e12),
    # the kind of comparison (drive_ros.report): "prediction" (nothing tuned to this figure),
    # "calibrated" (a parameter was identified from this figure or chosen to meet it; named in
    # `calibrated`), "bound" (the seed states at_least/at_most), "misprint" (the seed's number
    # does not follow from its own equations; `model` is where the summary has what they give)
    "class": F("choice", None, choices=("prediction", "calibrated", "bound", "misprint")),
    "path": F("str", None, optional=True),  # summary.json path; null: the entry's key
    "rel_tol": F("float", 0.1, lo=0.0, hi=100.0),
    "bound": F("choice", "point", choices=("point", "at_least", "at_most")),  # "more than 100 mA"
    "calibrated": F("str", ""),  # class calibrated: the parameter and what it was chosen to meet
    "model": F("str", None, optional=True),  # class misprint: summary path of its equations' value
    # the ratio to the entry of the same key in that scenario (ours and the seed's)
    "relative_to": F("str", None, optional=True),
    "order": F("str", None, optional=True),  # ordering group: the ranking within it is compared
    "ordinal": F("bool", False),  # value is only the seed's rank in its order group (no number)
    "figure": F("str", ""),  # the seed's figure/equation of this row if not the scenario's
    "note": F("str", ""),
}


def _check_seed_values(path: str, v):
    if not isinstance(v, dict):
        raise ScenarioError(path, "expected a mapping of summary paths to values, got "
                                  f"{quote(v)}")
    out = {}
    for key, item in v.items():
        where = f"{path}.{_key(key)}"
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
            where = f"{path}.{_key(key)}" if path else _key(key)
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
    if 0.0 < sc["sensor"]["lsb"] < 1e-9:  # i/lsb would overflow for lsb near 1e-308
        raise ScenarioError("sensor.lsb", f"must be 0 (no quantization) or >= 1e-09 A, got "
                                          f"{sc['sensor']['lsb']:g}")
    if not sc["sensor"]["conversion_time"] < sc["T_s"]:
        raise ScenarioError("sensor.conversion_time", f"must be < T_s = {sc['T_s']:g} s, got "
                                                      f"{sc['sensor']['conversion_time']:g}")
    if sc["controller"]["type"] == "mpc" and not sc["controller"]["mpc"]["horizon"] >= sc["T_s"]:
        raise ScenarioError("controller.mpc.horizon", f"must be >= T_s = {sc['T_s']:g} s, got "
                                                      f"{sc['controller']['mpc']['horizon']:g}")
    if sc["controller"]["type"] == "mpc" and sc["machine"]["params"]["k_fe"] == 0.0:
        raise ScenarioError("machine.params.k_fe", "must be > 0 for controller.type mpc (its "
                                                   "i_d bound (5.12) comes from the iron loss)")
    _check_machine(sc)


def _check_machine(sc: dict) -> None:
    """Combinations the machine types support, and the machine parameters themselves."""
    from .bench import controller_params, machine_params  # the builders own the validation

    kind = sc["machine"]["type"]
    if kind != "pmsm":
        allowed = ("pi", "deadbeat") if kind == "im" else ("pi", "deadbeat", "openloop")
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
    _check_work(sc)
    _check_stages(sc)


MAX_FLUX = 100.0  # Vs, the largest initial stator flux linkage (the bound of psi_pm)


def _first_period(sc: dict) -> None:
    """The plant's initial stator flux is at most MAX_FLUX (L_d = 5 H with i_d = -2300 A gives
    1e4 Vs: the first torque then overflows within one RK4 step), and the plant integrates one
    period from its initial state at zero voltage (a state that needs unbounded work from t = 0,
    say a large initial current on a small inertia, fails here)."""
    from .bench import PlantStage
    from .im import IMPlant
    from .pmsm import PMSMPlant

    plant = PlantStage(sc).plant
    if isinstance(plant, IMPlant):
        psi = plant.psi_s_ab
    elif isinstance(plant, PMSMPlant):
        psi = plant.params.flux(plant.i_dq, plant.theta_el)
    else:  # SynRM, saturated PMSM: the flux is their state
        psi = plant.psi_dq
    if not max(abs(float(x)) for x in psi) <= MAX_FLUX:
        raise ValueError(f"the stator flux {quote(tuple(float(x) for x in psi))} Vs is beyond "
                         f"{MAX_FLUX:g} Vs")
    plant.step((0.0, 0.0))


def _check_stages(sc: dict) -> None:
    """The bench's stages can be built (plant with its initial state, sensor, controller, speed
    PI), and the plant integrates its first period: what they reject is an error of that
    scenario section (the plant's: of its initial state, the parameters are checked before)."""
    from .bench import ControllerStage, SensorStage, SpeedStage
    from .stepper import sensor_rng

    for section, build in (("machine.initial", _first_period),
                           ("sensor", lambda s: SensorStage(s, sensor_rng(s["seed"]))),
                           ("controller", ControllerStage), ("speed_control", SpeedStage)):
        if section == "speed_control" and not sc["speed_control"]["enabled"]:
            continue
        try:
            build(sc)
        except (ValueError, ArithmeticError) as exc:  # ZeroDivision-, OverflowError included
            raise ScenarioError(section, _shorten(str(exc) or type(exc).__name__)) from None


def _speed_bound(points: list, interp: str, T_s: float, varying_only: bool = False) -> float:
    """Largest |omega_M(t_a)| + |d omega_M/dt| T_seg (rpm) at the start of an RK4 segment (of at
    most T_s) of an imposed speed profile: the speed bound the plants' step rules take.
    ``varying_only``: over the periods in which the speed changes only (a plant that integrates
    a period of constant speed exactly)."""
    T_ns = round(T_s * 1e9)
    bound = 0.0 if varying_only else max(abs(v) for _, v in points)
    for (t0, v0), (t1, v1) in zip(points, points[1:]):
        if v1 == v0:
            continue
        if interp == "linear" and t1 > t0:
            bound = max(bound, max(abs(v0), abs(v1)) + abs(v1 - v0) * min(1.0, T_s / (t1 - t0)))
        elif round(t1 * 1e9) % T_ns:  # a step inside a period
            bound = max(bound, abs(v0), abs(v1))
    return bound


def _check_work(sc: dict) -> None:
    """Bounded work: reject parameters for which the plant's RK4 step rule needs more than
    MAX_SUBSTEPS sub-steps in some period (the state-independent part of the rule, each plant's
    ``period_substeps``; a state that needs more stops the run,
    :func:`drive_ros.core.mechanics.rk4_substeps`). The speed is the imposed profile's bound (for
    a plant with an exact path for constant speed, over the periods where the speed changes), or
    for an inertia the speed change over one period at rated plus the largest load torque."""
    from . import fcs, im, pmsm, synrm
    from .bench import RPM, machine_params
    from .fcs import QAxisSaturation
    from .mechanics import MAX_SUBSTEPS

    T_s, kind, load, inv = sc["T_s"], sc["machine"]["type"], sc["load"], sc["inverter"]
    p = machine_params(sc)
    m = sc["machine"]  # exact: the plant integrates a period of constant speed without RK4
    if kind == "im":
        exact = not (m["harmonics"] or m["im"]["saturation"]["enabled"]) and inv["hold"] == "ab"
    else:
        exact = kind == "pmsm" and not m["saturation_q"]["enabled"]
    if load["mode"] == "speed":
        w_el = p.n_p * RPM * _speed_bound(load["speed_rpm"], load["interp"], T_s, exact)
        rotation = ("load.speed_rpm", f"the imposed speed (electrical {w_el:.3g} rad/s)")
    else:
        tau = p.tau_rated + max(abs(v) for _, v in load["load_torque"])
        w_el = p.n_p * tau * T_s / load["J"]
        rotation = ("load.J", f"the speed change in one period at rated plus load torque "
                              f"(electrical {w_el:.3g} rad/s)")
    u_field = "inverter.u_max" if inv["limit"] == "circle" else "inverter.u_dc"
    u = inv["u_max"] if inv["limit"] == "circle" else 2.0 / 3.0 * inv["u_dc"]
    where = "machine.params"
    if exact and load["mode"] == "speed" and w_el == 0.0:
        need = {}  # the speed is constant on every period: no period needs RK4
    elif kind == "im":
        need = im.period_substeps(p, T_s, w_el)
        where = "machine.im.params"
        tau_el = ("the leakage time constant (L_s + L_r - 2 L_m)/(R_s + R_r) = "
                  f"{(p.L_s_sigma + p.L_r_sigma) / (p.R_s + p.R_r):.3g} s")
    elif kind == "synrm":
        try:
            need = synrm.period_substeps(p, T_s, w_el, u)
        except ValueError as exc:
            raise ScenarioError("machine.synrm.params",
                                f"no flux for rated current: {exc}") from None
        where = "machine.synrm.params"
        tau_el = "R_s times the inverse inductance di/dpsi (up to rated current)"
    else:
        need = pmsm.period_substeps(p, T_s, w_el)
        where += ".L_d" if p.L_d <= p.L_q else ".L_q"
        tau_el = ("the electrical time constant min(L_d, L_q)/R_s = "
                  f"{min(p.L_d, p.L_q) / p.R_s:.3g} s")
        sat = m["saturation_q"]
        if sat["enabled"]:
            need = fcs.period_substeps(p, QAxisSaturation(sat["psi_knee"], sat["order"]), T_s,
                                       w_el, u)
            where, tau_el = "machine.saturation_q", ("R_s times the inverse inductance di/dpsi "
                                                     "(at rated current)")
    term, n = max(need.items(), key=lambda item: item[1], default=(None, 0.0))
    if not n > MAX_SUBSTEPS:
        return
    orders = [h["order"] for h in m["harmonics"]]
    field, what = {
        "electrical": (where, tau_el),
        "rotation": rotation,
        "harmonics": ("machine.harmonics", f"harmonic order {max(orders, default=1)} at "
                                           f"{w_el:.3g} rad/s electrical"),
        "flux": (u_field, f"a voltage of {u:.3g} V"),
    }[term]
    raise ScenarioError(field, f"{what} needs {n:.3g} RK4 sub-steps per period T_s = {T_s:g} s "
                               f"(at most {MAX_SUBSTEPS})")


def validate(raw) -> dict:
    """Validate a raw scenario mapping; return it with every default filled in."""
    sc = _validate("", SCHEMA, raw)
    _check_consistency(sc)
    return sc


def apply_override(raw: dict, assignment: str, budget: _Budget | None = None) -> None:
    """Apply one ``--set key.path=value`` (value parsed as YAML) to a raw scenario mapping."""
    if not isinstance(assignment, str) or "=" not in assignment:
        raise ScenarioError(_key(assignment), "an override must look like key.path=value")
    key, text = assignment.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ScenarioError(_key(key), "empty key in override")
    node, spec = raw, SCHEMA
    for i, part in enumerate(parts):
        where = ".".join(map(_key, parts[: i + 1]))
        if not isinstance(spec, dict) or part not in spec:
            raise ScenarioError(where, "unknown key")
        spec = spec[part]
        if i == len(parts) - 1:
            node[part] = parse_yaml(text, budget, where)
        else:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ScenarioError(where, "is not a mapping")
            node = child


def load(path: str | Path, overrides: list[str] = (), seed: int | None = None) -> dict:
    """Read, override and validate a scenario file (bounded: see the module docstring)."""
    budget = _Budget()
    text = read_text(path)
    raw = parse_yaml(text, budget)
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError("", f"a scenario must be a mapping, got {type(raw).__name__}")
    for assignment in overrides:
        apply_override(raw, assignment, budget)
    if seed is not None:
        raw["seed"] = seed
    return validate(raw)


def dump(sc: dict) -> str:
    """YAML text of a validated scenario (reloads to the same dict)."""
    return yaml.safe_dump(sc, sort_keys=False)
