"""Scenario files: schema, validation and ``--set`` overrides.

A scenario (YAML) describes one experiment: machine, inverter, sensor, load, controller, references,
duration and seed. Validation happens before anything starts; every error names the field by its
dotted path (``controller.scale.L_q``) and raises :class:`ScenarioError`. The validated scenario is
a plain nested dict with every default filled in, so it can be written back out and reloaded
unchanged.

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
    """One scalar/list field of the schema: its kind, default, range, unit and meaning."""

    kind: str  # "float", "int", "bool", "str", "name", "choice", "points", "floats3", "floats2",
    # "q", "harmonics", "seed_values", "plugin", "mapping", "names"
    default: Any = None
    lo: float | None = None
    hi: float | None = None
    choices: tuple = ()
    lo_open: bool = False  # True: value must be > lo
    optional: bool = False  # None allowed
    unit: str = ""  # SI unit ("–": dimensionless; points: "s, <unit of the value>")
    doc: str = ""  # what the field means (docs/scenario_reference.md)
    none: str = ""  # what null means, for an optional field


def _pos(default, unit="", doc="", optional=False, hi=1e6, none="", lo=0.0):
    """A positive quantity: > 0, or >= ``lo`` (a floor) if given."""
    return F("float", default, lo=lo, lo_open=lo == 0.0, optional=optional, hi=hi, unit=unit,
             doc=doc, none=none)


def _interp(what: str) -> F:
    return F("choice", "step", choices=("step", "linear"),
             doc=f"interpolation between the points of {what}: held (step) or linear")


# Floors of the physical parameters: far below any real machine (a 1 MW machine has R_s ≈ 1 mΩ
# and L ≈ 100 µH), far above where the models' float arithmetic under- or overflows (an
# inductance of 1e-300 H gives currents of 1e300 A within one period); scales of the
# controller's model error within 1e-3..1e3
OHM, HENRY, VOLTSEC, VOLT, AMP = 1e-6, 1e-7, 1e-4, 1e-3, 1e-3


# a scenario's name names its output directory (out/<name>) and its report figure: one plain
# path component, never a path
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")

SCHEMA: dict[str, Any] = {
    "name": F("name", "unnamed", doc="name of the run (output directory, report rows)"),
    "description": F("str", "", doc="what the scenario does"),
    "reproduces": F("str", "", doc="the seed's figure or section it reproduces"),
    "seed_reports": F("str", "", doc="what the seed reports for it, in words"),
    "seed": F("int", 0, lo=0, hi=2**63 - 1, unit="–",
              doc="random seed (current-sensor noise); same seed, same bag"),
    "T_s": F("float", 62.5e-6, lo=1e-6, hi=1e-2, unit="s",
             doc="sampling period of the current control, one lockstep period (whole ns)"),
    "duration": F("float", 0.02, lo=0.0, hi=3600.0, lo_open=True, unit="s", optional=True,
                  doc="simulated time of the run",
                  none="a graph run that goes on until stopped (Ctrl-C, SIGTERM)"),
    "machine": {
        "type": F("choice", "pmsm", choices=("pmsm", "im", "synrm"),
                  doc="machine: PMSM (machine.params, Table B.1), induction machine "
                      "(machine.im, Table B.2) or synchronous reluctance machine (machine.synrm)"),
        "params": {
            "R_s": _pos(0.92, "Ω", "stator resistance (Table B.1)", lo=OHM),
            "L_d": _pos(4.8e-3, "H", "d-axis inductance", lo=HENRY),
            "L_q": _pos(7.2e-3, "H", "q-axis inductance", lo=HENRY),
            "psi_pm": F("float", 0.334, lo=VOLTSEC, hi=100.0, unit="Vs",
                        doc="permanent-magnet flux linkage (peak)"),
            "n_p": F("int", 3, lo=1, hi=100, unit="–", doc="pole pairs"),
            "k_fe": F("float", 1.27, lo=0.0, hi=1e3, unit="A/Vs",
                      doc="hysteresis (iron) loss constant (MPC loss model)"),
            "i_rated": _pos(8.0, "A", "rated current (peak)", lo=AMP),
            "tau_rated": _pos(10.5, "N·m", "rated torque (external torque_ref clamp ±3 τ_rated)"),
            "speed_rated_rpm": _pos(3000.0, "rpm", "rated speed"),
            "u_rated": _pos(560.0, "V", "rated voltage (peak)", lo=VOLT),
        },
        "im": {  # induction machine, section 2.3; defaults Table B.2
            "params": {
                "R_s": _pos(2.66, "Ω", "stator resistance (Table B.2)", lo=OHM),
                "R_r": _pos(2.27, "Ω", "rotor resistance (referred to the stator)", lo=OHM),
                "L_s": _pos(0.255, "H", "stator self-inductance", lo=HENRY),
                "L_r": _pos(0.255, "H", "rotor self-inductance", lo=HENRY),
                "L_m": _pos(0.245, "H", "magnetizing inductance (secant at psi_rated)", lo=HENRY),
                "n_p": F("int", 1, lo=1, hi=100, unit="–", doc="pole pairs"),
                "R_fe": _pos(1400.0, "Ω", "iron-loss resistance (optimizer, energy account, "
                             "machine.im.iron_loss)", lo=1e-3),
                "i_rated": _pos(7.0, "A", "rated current (peak)", lo=AMP),
                "tau_rated": _pos(7.4, "N·m", "rated torque"),
                "speed_rated_rpm": _pos(2840.0, "rpm", "rated speed"),
                "u_rated": _pos(560.0, "V", "rated voltage (peak)", lo=VOLT),
                "psi_rated": _pos(0.9, "Vs", "rated rotor flux", lo=1e-3),
            },
            "saturation": {
                "enabled": F("bool", True, doc="main-flux saturation (2.33)/(2.34): i_mag = "
                             "ψ/L_m (1 + a (ψ/ψ_rated)^k)/(1 + a)"),
                "a": _pos(0.25, "–", "saturation coefficient a of (2.34)", hi=100.0),
                "k": _pos(3.0, "–", "saturation exponent k of (2.34)", hi=20.0),
            },
            "leakage_saturation": {
                "enabled": F("bool", False, doc="saturating stator and rotor leakage (an "
                             "assumption, drive_ros.core.im.LeakageSaturation): i(λ) = λ/L_∞ - "
                             "(1/L_∞ - 1/L_σ0) λ_k y/√(1 + y²), y = λ/λ_k, λ_k = L_σ0 i_knee, "
                             "L_∞ = ratio L_σ0"),
                "i_knee": _pos(14.0, "A", "knee current (peak) of the unsaturated leakage line, "
                               "both branches", lo=AMP, hi=1e4),
                "ratio": F("float", 0.6, lo=0.05, hi=1.0, unit="–",
                           doc="saturated over unsaturated incremental leakage inductance"),
            },
            "iron_loss": {
                "enabled": F("bool", False, doc="iron-loss resistance machine.im.params.R_fe in "
                             "parallel to the magnetizing branch of the plant (T circuit; "
                             "drive_ros.core.im, 'Iron-loss branch'); the controllers keep their "
                             "model without it"),
            },
        },
        "synrm": {  # synchronous reluctance machine, drive_ros.core.synrm (assumed values)
            "params": {
                "R_s": _pos(12.0, "Ω", "stator resistance (assumed, drive_ros.core.synrm)", lo=OHM),
                "n_p": F("int", 2, lo=1, hi=100, unit="–", doc="pole pairs"),
                "a_d0": _pos(1.43, "A/Vs", "unsaturated inverse d inductance 1/L_d0", lo=1e-3),
                "a_dd": F("float", 4.25, lo=0.0, hi=1e6, unit="A/Vs^(S+1)",
                          doc="d-axis self-saturation coefficient"),
                "S": F("float", 4.0, lo=0.0, hi=20.0, unit="–", doc="d-axis saturation exponent"),
                "a_q0": _pos(1.79, "A/Vs", "unsaturated inverse q inductance 1/L_q0", lo=1e-3),
                "a_qq": F("float", 32.2, lo=0.0, hi=1e6, unit="A/Vs^(T+1)",
                          doc="q-axis self-saturation coefficient"),
                "T": F("float", 2.0, lo=0.0, hi=20.0, unit="–", doc="q-axis saturation exponent"),
                "a_dq": F("float", 11.0, lo=0.0, hi=1e6, unit="A/Vs^(U+V+3)",
                          doc="cross-saturation coefficient"),
                "U": F("float", 1.0, lo=0.0, hi=20.0, unit="–",
                       doc="cross-saturation exponent of ψ_d"),
                "V": F("float", 0.0, lo=0.0, hi=20.0, unit="–",
                       doc="cross-saturation exponent of ψ_q"),
                "i_rated": _pos(2.0, "A", "rated current (peak)", lo=AMP),
                "tau_rated": _pos(1.67, "N·m", "rated torque"),
                "speed_rated_rpm": _pos(1500.0, "rpm", "rated speed"),
                "u_rated": _pos(326.6, "V", "rated voltage (peak)", lo=VOLT),
            },
        },
        "saturation_q": {
            "enabled": F("bool", False, doc="PMSM only: q-axis saturation i_q = ψ_q/L_q "
                         "(1 + (|ψ_q|/psi_knee)^order) (Appendix E)"),
            "psi_knee": _pos(0.35, "Vs", "knee flux of the q-axis saturation", hi=100.0, lo=1e-3),
            "order": _pos(4.0, "–", "exponent of the q-axis saturation", hi=20.0),
        },
        "harmonics": F("harmonics", [], unit="–",
                       doc="flux harmonics in the rotor frame: list of {order, psi_d, psi_q, "
                           "phase} (see machine.harmonics[i] below)"),
        "initial": {
            "i_d": F("float", 0.0, lo=-1e4, hi=1e4, unit="A", doc="stator current d at t = 0"),
            "i_q": F("float", 0.0, lo=-1e4, hi=1e4, unit="A", doc="stator current q at t = 0"),
            "theta_m": F("float", 0.0, lo=-1e6, hi=1e6, unit="rad",
                         doc="mechanical rotor angle at t = 0"),
            "psi_r": F("float", 0.0, lo=0.0, hi=100.0, unit="Vs",
                       doc="IM: rotor flux at t = 0 (along α); > 0: the steady state of that flux "
                           "at initial.i_q; 0: demagnetized, initial.i_d/i_q along α/β"),
        },
    },
    "inverter": {
        "limit": F("choice", "circle", choices=("circle", "hexagon"),
                   doc="voltage limit: circle of radius u_max, or the two-level hexagon of u_dc"),
        "u_max": _pos(220.0, "V", "radius of the voltage circle (limit circle)", optional=True,
                      none="no value (needed for limit: circle)", lo=VOLT),
        "u_dc": _pos(None, "V", "DC-link voltage (limit hexagon, FCS)", optional=True,
                     none="no value (needed for limit: hexagon)", lo=VOLT),
        "hold": F("choice", "ab", choices=("ab", "dq"),
                  doc="frame in which the inverter holds the voltage over a period: αβ (PWM) "
                      "or dq (for comparisons with analytical results)"),
        "dead_time": F("float", 0.0, lo=0.0, hi=1e-3, unit="s",
                       doc="interlocking (dead) time of the two-level inverter: averaged voltage "
                           "error -sign(i_x) t_d/T_sw u_dc per leg (inverter.DeadTime); "
                           "needs u_dc"),
        "dead_time_compensation": F("bool", False,
                                    doc="compensate the dead time with the previous period's "
                                        "current sign"),
        "switching_period": _pos(None, "s", "PWM switching (carrier) period T_sw of the "
                                 "dead-time model and of modulation carrier (there T_s a "
                                 "whole multiple of it, or it 2 T_s: double update)",
                                 optional=True, hi=1.0, none="T_s"),
        "modulation": F("choice", "averaged", choices=("averaged", "carrier"),
                        doc="averaged: the period-mean voltage is held; carrier: the switching "
                            "states of regular-sampled symmetric PWM with min/max zero "
                            "sequence within each period (inverter.CarrierPWM, ripple within a "
                            "period); PMSM, needs u_dc"),
    },
    "sensor": {
        "conversion_time": F("float", 0.0, lo=0.0, hi=1e-2, unit="s",
                             doc="A/D conversion time: shortens the compute budget, "
                                 "not the sample"),
        "extra_delay": F("int", 0, lo=0, hi=1000, unit="T_s",
                         doc="extra whole-sample delay of the current measurement"),
        "gain": F("floats3", [1.0, 1.0, 1.0], unit="–", doc="per-phase gain a, b, c"),
        "offset": F("floats3", [0.0, 0.0, 0.0], unit="A", doc="per-phase offset a, b, c"),
        "noise_std": F("float", 0.0, lo=0.0, hi=1e3, unit="A",
                       doc="standard deviation of white Gaussian noise per phase"),
        "lsb": F("float", 0.0, lo=0.0, hi=1e3, unit="A", doc="quantization step; 0: none"),
        "ping": F("floats3", [0.0, 0.0, 0.0], lo=-1e3, hi=1e3, unit="A",
                  doc="periodic interference on the measurement lines (Fig. 4.12), per phase"),
        "ping_period": F("float", 0.0, lo=0.0, hi=3600.0, unit="s",
                         doc="period of the ping; 0: no ping"),
        "ping_start": F("float", 0.0, lo=0.0, hi=3600.0, unit="s", doc="first ping"),
        "filter_time_constant": F("float", 0.0, lo=0.0, hi=1e-2, unit="s",
                                  doc="analog first-order anti-aliasing filter T_f per phase "
                                      "before the A/D converter (sensor.FirstOrderHoldFilter); "
                                      "0: none; at most 10 T_s"),
        "encoder_counts": F("int", 0, lo=0, hi=2**31, unit="1/rev",
                            doc="encoder resolution; 0: ideal angle"),
        "speed_window": F("int", 1, lo=1, hi=100000, unit="T_s",
                          doc="speed = angle difference over this many periods"),
    },
    "load": {
        "mode": F("choice", "speed", choices=("speed", "inertia"),
                  doc="load drive: imposes the speed profile, or a free shaft with inertia J"),
        "speed_rpm": F("points", [[0.0, 0.0]], unit="s, rpm", doc="imposed speed (mode speed)"),
        "interp": _interp("speed_rpm and load_torque"),
        "J": _pos(1e-2, "kg·m²", "inertia of the shaft (mode inertia)", lo=1e-7),
        "load_torque": F("points", [[0.0, 0.0]], unit="s, N·m", doc="load torque (mode inertia)"),
        "friction": F("float", 0.0, lo=0.0, hi=1e3, unit="N·m·s/rad",
                      doc="viscous friction (mode inertia)"),
    },
    "controller": {
        "type": F("choice", "pi", choices=("pi", "deadbeat", "mpc", "openloop", "fcs", "custom"),
                  doc="current control law; custom: your own class (controller.custom)"),
        "external": F("bool", False, doc="true: a ROS 2 node of your own is the controller "
                      "(README, \"A controller node of your own\"); the bench makes the current "
                      "reference (i_s_dq_ref) and ignores controller.type; graph modes only"),
        "external_topics": F("names", [], unit="–",
                             doc="topics the external controller publishes besides the command "
                                 "u_s_<inverter.hold>_cmd: i_s_dq_meas, the other command "
                                 "frame, or Vector3Stamped topics of its own (snake_case)"),
        "params": {  # absolute values of the controller's own model copy (default: the machine's)
            "R_s": _pos(None, "Ω", "the controller's model R̂_s", optional=True,
                        none="the machine's", lo=OHM),
            "L_d": _pos(None, "H", "the controller's model L̂_d", optional=True,
                        none="the machine's", lo=HENRY),
            "L_q": _pos(None, "H", "the controller's model L̂_q", optional=True,
                        none="the machine's", lo=HENRY),
            "psi_pm": F("float", None, lo=VOLTSEC, hi=100.0, optional=True, unit="Vs",
                        doc="the controller's model ψ̂_PM", none="the machine's"),
        },
        "scale": {  # multiplicative model error: L_q: 2.0 means L̂_q = 2 L_q (Fig. 2.8 b)
            "R_s": _pos(1.0, "–", "model error R̂_s / R_s (after controller.params)",
                        lo=1e-3, hi=1e3),
            "L_d": _pos(1.0, "–", "model error L̂_d / L_d", lo=1e-3, hi=1e3),
            "L_q": _pos(1.0, "–", "model error L̂_q / L_q (2: Fig. 2.8 b)", lo=1e-3, hi=1e3),
            "psi_pm": F("float", 1.0, lo=1e-3, hi=100.0, unit="–",
                        doc="model error ψ̂_PM / ψ_PM"),
        },
        "u_max": _pos(None, "V", "voltage circle the controller keeps to", optional=True,
                      none="the inverter's linear range", lo=VOLT),
        "u_limit": F("floats2", None, lo=VOLT, optional=True, unit="V",
                     doc="deadbeat's rectangular limit [U_d, U_q] (3.11)/(3.12)",
                     none="U_d = 0.2 u_max, corners on the controller's voltage circle"),
        "angle_advance": F("float", 1.5, lo=-10.0, hi=10.0, unit="T_s",
                           doc="dq → αβ of the command at θ_el + angle_advance·ω_el·T_s "
                               "(1.5: middle of the application interval)"),
        "pi": {
            "decoupling": F("bool", False, doc="cross-coupling and back-EMF feed-forward"),
            "two_dof": F("bool", False, doc="two-degree-of-freedom structure (Fig. 2.9)"),
        },
        "deadbeat": {
            "q": F("q", 0.5, unit="–", doc="initial-condition weight: 1 conventional (3.31), "
                   "0 feedforward (3.37), else mixed (3.44); one value or [q_d, q_q]"),
            "estimator": F("bool", True, doc="disturbance estimator (3.10)"),
            "T_LP": F("float", None, lo=0.0, hi=1.0, optional=True, unit="s",
                      doc="estimator low-pass time constant; 0: α = 1", none="3 T_s"),
            "delay_compensation": F("bool", True, doc="predict i[k+1|k] (2.29)"),
            "governor": F("bool", True, doc="reference governor (chapter 3)"),
        },
        "mpc": {  # chapter 5: flatness-based long-horizon MPC (PMSM torque control)
            "horizon": F("float", 2e-3, lo=0.0, hi=1.0, lo_open=True, unit="s",
                         doc="prediction horizon T"),
            "n": F("int", 3, lo=1, hi=12, unit="–", doc="polynomial degree of the trajectory"),
            "w_L": F("float", 0.05, lo=0.0, hi=1e6, unit="(N·m)²/W", doc="loss weight in (5.10)"),
            "solver": F("choice", "daqp", choices=("daqp", "seed_lp", "osqp", "unconstrained"),
                        doc="QP solver; unconstrained: constraints ignored (Fig. 5.9 a/b)"),
            "i_max": _pos(None, "A", "current limit of the i_q box", optional=True,
                          none="the rated current", lo=AMP),
            "constraints": F("choice", "interlay", choices=("interlay", "bernstein"),
                             doc="constraint sampling: the seed's interlay Δ, "
                                 "or Bernstein (sound)"),
            "q": F("float", 1.0, lo=0.0, hi=1.0, unit="–",
                   doc="mixed initial condition (5.2.4); 1: delay-compensated measurement"),
            "estimator": F("bool", True, doc="disturbance observer"),
            "T_LP": F("float", None, lo=0.0, hi=1.0, optional=True, unit="s",
                      doc="observer low-pass time constant; 0: α = 1", none="3 T_s"),
        },
        "im": {  # induction machine field-oriented control (seed 4.2.3)
            "xi": F("float", 4.0, lo=0.0, hi=1e6, unit="–",
                    doc="observer feedback ξ of (4.5)-(4.8) (the seed's value for Appendix B)"),
            "flux_control": F("bool", True, doc="deadbeat flux control (4.12)-(4.14); deadbeat "
                              "only, else i_sd from references.i_d"),
            "i_sd_limit": F("floats2", [0.0, 7.0], lo=-1e4, hi=1e4, unit="A",
                            doc="[min, max] of i_sd from the flux controller"),
            "i_sq_limit": _pos(None, "A", "|i_sq| limit after the torque conversion (deadbeat; "
                               "the seed's bench limits both axes, Fig. 6.9)", optional=True,
                               none="unlimited", lo=AMP, hi=1e4),
            "flux_delay_compensation": F("bool", True, doc="false: literal (4.13)/(4.14)"),
            "observer_psi_r0": F("float", None, lo=0.0, hi=100.0, optional=True, unit="Vs",
                                 doc="observer's rotor flux at t = 0, along α",
                                 none="the machine's initial flux (premagnetized, known)"),
            "scale": {  # multiplicative model error of the controller's IM model
                "R_s": _pos(1.0, "–", "model error R̂_s / R_s", lo=1e-3, hi=1e3),
                "R_r": _pos(1.0, "–", "model error R̂_r / R_r", lo=1e-3, hi=1e3),
                "L_m": _pos(1.0, "–", "model error L̂_m / L_m", lo=1e-3, hi=1e3),
                "L_sigma": _pos(1.0, "–", "model error of both leakage inductances L_s - L_m, "
                                "L_r - L_m", lo=1e-3, hi=1e3),
            },
            "sigma_Ls_scale": _pos(1.0, "–", "σL_s of the deadbeat current controller only "
                                   "(its gain B (4.11)) times this (Fig. 4.16)", hi=100.0, lo=1e-3),
            "optimizer": {  # efficiency optimizer (chapter 6)
                "mode": F("choice", "off", choices=("off", "rated", "steady_state", "dynamic"),
                          doc="flux and torque references from the torque request: off, rated "
                              "flux, steady-state optimal (6.12), dynamic optimal (6.28)"),
                "lam": _pos(200.0, "1/s", "eigenvalue λ of the torque transient (6.23)"),
                "psi_min": _pos(0.2, "Vs", "lower flux limit (6.13)", hi=10.0, lo=1e-3),
                "i_max": _pos(None, "A", "current saturation (6.3.1)", optional=True,
                              none="the rated current", lo=AMP),
            },
        },
        "fcs": {  # finite-control-set predictive control (Appendix E), two-level inverter
            "q": F("float", 1.0, lo=0.0, hi=1.0, unit="–",
                   doc="mixed initial condition; 1 conventional"),
            "governor": F("bool", True, doc="reference governor"),
        },
        "custom": {  # your own controller class (docs/controller_plugins.md)
            "class": F("plugin", None, optional=True,
                       doc="'package.module:ClassName', 'path/to/file.py:ClassName' (relative "
                           "to the working directory) or an entry-point name of group "
                           "drive_ros.controllers", none="none (required for type custom)"),
            "params": F("mapping", {}, doc="keyword arguments of the class (any YAML values)"),
        },
        "openloop": {
            "frame": F("choice", "dq", choices=("dq", "ab"), doc="frame of u_1, u_2"),
            "u_1": F("points", [[0.0, 0.0]], unit="s, V", doc="first voltage component (d or α)"),
            "u_2": F("points", [[0.0, 0.0]], unit="s, V", doc="second voltage component (q or β)"),
            "interp": _interp("u_1 and u_2"),
        },
    },
    "references": {
        "torque": F("points", None, optional=True, unit="s, N·m", doc="torque reference",
                    none="0 (with references.i_q: no torque reference)"),
        "i_d": F("points", [[0.0, 0.0]], unit="s, A", doc="d current reference (SynRM: floor "
                 "of the MTPA i_d)"),
        "i_q": F("points", None, optional=True, unit="s, A",
                 doc="q current reference instead of the torque", none="from the torque"),
        "speed_rpm": F("points", [[0.0, 0.0]], unit="s, rpm",
                       doc="speed reference (speed_control)"),
        "psi_r": F("points", [[0.0, 0.9]], unit="s, Vs", doc="IM rotor-flux reference"),
        "positioning": {  # point-to-point move (Fig. 6.9), replaces speed_rpm
            "revolutions": _pos(None, "–", "revolutions of a point-to-point move (Fig. 6.9), "
                                "replacing speed_rpm", optional=True, none="no move"),
            "time": _pos(2.5, "s", "duration of the move", hi=3600.0),
            "t0": F("float", 0.0, lo=0.0, hi=3600.0, unit="s", doc="start of the move"),
            "d": F("float", 0.5, lo=0.0, hi=0.99, unit="–",
                   doc="share of the move at constant speed"),
        },
        "interp": _interp("the reference profiles"),
    },
    "speed_control": {
        "enabled": F("bool", False, doc="speed PI (cascade, Fig. 5.8); needs load.mode inertia"),
        "decimation": F("int", 16, lo=1, hi=100000, unit="T_s", doc="speed PI period"),
        "K_p": _pos(None, "N·m·s/rad", "speed PI gain", optional=True,
                    none="symmetric optimum"),
        "T_i": _pos(None, "s", "speed PI integral time", optional=True,
                    none="symmetric optimum", lo=1e-6),
        "tau_max": _pos(10.5, "N·m", "torque limit of the speed PI"),
    },
    "seed_values": F("seed_values", {}, doc="what the seed reports, machine-readable, for the "
                     "report: label -> {value, class, ...} (SEED_VALUE_FIELDS, drive_ros.report)"),
    "no_seed_number": F("str", "", doc="why the seed prints no number for this figure (what "
                                       "it shows): the report lists it instead of a row"),
    "variant_of": F("str", "", doc="a variant of another scenario with one bench mechanism "
                                   "switched on (the report shows both)"),
    "protection": {  # bench protection: trips end the run with the inverter in its safe state
        "i_trip": _pos(None, "A", "overcurrent trip, peak phase current", optional=True,
                       none="off"),
        "u_trip": _pos(None, "V", "overvoltage trip, induced (back-EMF) voltage magnitude",
                       optional=True, none="off"),
        "safe_state": F("choice", "short_circuit", choices=("short_circuit", "open_circuit"),
                        doc="inverter state after a trip or the watchdog"),
    },
    "metrics": {
        "signal": F("choice", "i_q", choices=("i_d", "i_q", "torque", "speed", "psi_r"),
                    doc="signal of the step metrics in the summary"),
        "t_step": F("float", None, lo=0.0, hi=3600.0, optional=True, unit="s",
                    doc="time of the step", none="the first change of the reference"),
        "ripple": F("bool", False, doc="RMS of i_d, i_q about their means over the tail"),
        "oscillation": F("bool", False, doc="decay of the tracking error after the step"),
        "ping": F("bool", False, doc="voltage reaction to sensor.ping / available voltage"),
        "estimate": F("bool", False, doc="steady-state ê and u_R (deadbeat) over the tail"),
        "energy": F("bool", False, doc="IM energy account (input, losses, mechanical)"),
        "spectrum": F("bool", False, doc="i_q spectrum at the current limit, switching freq."),
        "field_weakening": F("bool", False,
                             doc="transient i_d dip below its final value (MPC)"),
        "cruise": F("bool", False,
                    doc="torque ripple at constant speed reference (Fig. 6.9)"),
        "analysis": F("bool", False,
                      doc="closed-form values of the seed's equations for this scenario's "
                          "parameters: stability limits, step overshoot, rated-point losses "
                          "(drive_ros.core.analysis.closed_form)"),
        "band": F("floats2", [2000.0, 16000.0], lo=0.0, hi=1e7, unit="Hz",
                  doc="spectrum peak search band"),
        "tail": F("float", 0.005, lo=0.0, hi=3600.0, lo_open=True, unit="s",
                  doc="end of the record used by the tail metrics"),
        "window": F("float", 0.001, lo=0.0, hi=3600.0, lo_open=True, unit="s",
                    doc="decay / ping window"),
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
    if f.kind == "plugin":
        return check_plugin(path, v)
    if f.kind == "mapping":
        return _check_mapping(path, v)
    if f.kind == "names":
        return _check_names(path, v)
    raise AssertionError(f.kind)


MAX_NAMES = 100  # entries of a list of names
_SNAKE = re.compile(r"[a-z][a-z0-9]*(_[a-z0-9]+)*")  # = control.contract.SIGNAL_NAME


def _check_names(path: str, v):
    """A list of distinct snake_case names (topic names), at most MAX_NAMES."""
    if not isinstance(v, list) or len(v) > MAX_NAMES:
        raise ScenarioError(path, f"expected a list of at most {MAX_NAMES} names, got {quote(v)}")
    for i, name in enumerate(v):
        if not isinstance(name, str) or len(name) > QUOTE or not _SNAKE.fullmatch(name):
            raise ScenarioError(f"{path}[{i}]", f"expected a snake_case name (lowercase "
                                f"letters, digits, single underscores), got {quote(name)}")
        if name in v[:i]:
            raise ScenarioError(f"{path}[{i}]", f"{quote(name)} is listed twice")
    return list(v)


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


# controller.custom.class: "package.module:Class", "path/file.py:Class" or an entry-point name
_PLUGIN_SPEC = re.compile(r"^(?:[A-Za-z_][\w.]*|[^:]+\.py):[A-Za-z_]\w*$|^[A-Za-z_][\w.-]*$")


def check_plugin(path: str, v):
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


HARMONIC_FIELDS = {  # one flux harmonic, psi_h = [psi_d cos(order θ_el + phase), psi_q sin(...)]
    "order": F("int", None, lo=1, hi=1000, unit="–",
               doc="multiple of θ_el in the dq frame (6: the 5th/7th of the stator frame)"),
    "psi_d": F("float", 0.0, lo=-10.0, hi=10.0, unit="Vs", doc="amplitude on the d axis"),
    "psi_q": F("float", 0.0, lo=-10.0, hi=10.0, unit="Vs", doc="amplitude on the q axis"),
    "phase": F("float", 0.0, lo=-100.0, hi=100.0, unit="rad", doc="phase"),
}


MAX_HARMONICS = 16  # flux harmonics of a machine (each adds two states to the plant's model)


def _check_harmonics(path: str, v):
    if not isinstance(v, list):
        raise ScenarioError(path, f"expected a list of harmonics, got {quote(v)}")
    if len(v) > MAX_HARMONICS:
        raise ScenarioError(path, f"at most {MAX_HARMONICS} harmonics, got {len(v)}")
    return [_validate(f"{path}[{i}]", HARMONIC_FIELDS, h) for i, h in enumerate(v)]


SEED_VALUE_FIELDS = {
    "value": F("float", None, lo=-1e12, hi=1e12, unit="that of the summary entry",
               doc="the number the seed reports"),
    "class": F("choice", None, choices=("prediction", "closed_form", "bound", "misprint",
                                        "calibrated", "identity"),
               doc="prediction: an emulation result, nothing tuned to this figure; closed_form: "
                   "the seed's own equations evaluated (no emulation); bound: the seed states "
                   "at_least / at_most of an emulation result; misprint: the seed's number does "
                   "not follow from its equations (model: where the summary has what they give); "
                   "calibrated: a parameter was identified from this or another figure (named in "
                   "calibrated); identity: true by construction for any correct implementation "
                   "(shown, never counted)"),
    "path": F("str", None, optional=True, doc="summary.json path", none="the entry's key"),
    "rel_tol": F("float", 0.1, lo=0.0, hi=100.0, unit="–",
                 doc="relative tolerance of the comparison (absolute for a seed value of 0)"),
    "bound": F("choice", "point", choices=("point", "at_least", "at_most"),
               doc="a value, or a bound the seed states (\"more than 100 mA\": at_least)"),
    "calibrated": F("str", "", doc="class calibrated: the parameter and what it was chosen to "
                                   "meet"),
    "model": F("str", None, optional=True, doc="class misprint or prediction: summary path of "
                                               "the value the seed's equations give, shown "
                                               "beside ours", none="none"),
    "relative_to": F("str", None, optional=True,
                     doc="compare the ratio to the entry of the same key in that scenario",
                     none="an absolute comparison"),
    "order": F("str", None, optional=True, doc="ordering group: the ranking within it is "
                                               "compared", none="no ordering"),
    "ordinal": F("bool", False, doc="value is only the seed's rank in its order group"),
    "figure": F("str", "", doc="the seed's figure/equation of this row if not the scenario's"),
    "over": F("str", "", doc="comma-separated scenarios that move an assumed parameter of this "
                             "one: the row is evaluated in each, shows the range and passes only "
                             "if every one passes (a ratio row: pairs A/A_OTHER; an ordering: "
                             "each member its own runs, ranked together)"),
    "note": F("str", "", doc="remark shown in the report"),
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
    if inv["dead_time"] > 0.0 and inv["u_dc"] is None:
        raise ScenarioError("inverter.u_dc", "is required with inverter.dead_time")
    if inv["modulation"] == "carrier":
        _check_carrier(sc)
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
    if not sc["sensor"]["filter_time_constant"] <= 10.0 * sc["T_s"]:
        # corner 1/(2π T_f) below f_s/63: not an anti-aliasing filter but a lag in the loop
        raise ScenarioError("sensor.filter_time_constant",
                            f"must be <= 10 T_s = {10.0 * sc['T_s']:g} s, got "
                            f"{sc['sensor']['filter_time_constant']:g}")
    if sc["controller"]["type"] == "mpc" and not sc["controller"]["mpc"]["horizon"] >= sc["T_s"]:
        raise ScenarioError("controller.mpc.horizon", f"must be >= T_s = {sc['T_s']:g} s, got "
                                                      f"{sc['controller']['mpc']['horizon']:g}")
    if sc["controller"]["type"] == "mpc" and sc["machine"]["params"]["k_fe"] == 0.0:
        raise ScenarioError("machine.params.k_fe", "must be > 0 for controller.type mpc (its "
                                                   "i_d bound (5.12) comes from the iron loss)")
    _check_machine(sc)


def _check_carrier(sc: dict) -> None:
    """What ``inverter.modulation: carrier`` needs and supports."""
    from .inverter import carrier_multiple_ok, double_update_ok

    inv = sc["inverter"]
    if inv["u_dc"] is None:
        raise ScenarioError("inverter.u_dc", "is required with inverter.modulation carrier")
    if inv["limit"] == "circle" and inv["u_max"] > inv["u_dc"] / math.sqrt(3.0) * (1 + 1e-12):
        raise ScenarioError("inverter.u_max", f"must be <= u_dc/sqrt(3) = "
                            f"{inv['u_dc'] / math.sqrt(3.0):.6g} V with inverter.modulation "
                            f"carrier (the linear range of the PWM), got {inv['u_max']:g}")
    T_sw = inv["switching_period"]
    if T_sw is not None and not (carrier_multiple_ok(sc["T_s"], T_sw)
                                 or double_update_ok(sc["T_s"], T_sw)):
        raise ScenarioError("inverter.switching_period", f"with inverter.modulation carrier T_s "
                            f"= {sc['T_s']:g} s must be a whole multiple of it, or it 2 T_s, got "
                            f"{T_sw:g}")
    if inv["dead_time"] > 0.0:
        raise ScenarioError("inverter.dead_time", "is not modelled with inverter.modulation "
                            "carrier (use the averaged dead-time model)")
    if inv["hold"] != "ab":
        raise ScenarioError("inverter.hold", "inverter.modulation carrier needs hold: ab")
    if sc["controller"]["type"] == "fcs":
        raise ScenarioError("inverter.modulation", "carrier does not apply to controller.type "
                            "fcs (it applies switching states itself)")
    if sc["machine"]["type"] != "pmsm" or sc["machine"]["saturation_q"]["enabled"]:
        raise ScenarioError("inverter.modulation", "carrier is only modelled for machine.type "
                            "pmsm without machine.saturation_q")


def _check_machine(sc: dict) -> None:
    """Combinations the machine types support, and the machine parameters themselves."""
    from .bench import controller_params, machine_params  # the builders own the validation

    kind = sc["machine"]["type"]
    _check_external(sc)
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
    if kind != "im" and sc["machine"]["im"]["iron_loss"]["enabled"]:
        raise ScenarioError("machine.im.iron_loss.enabled", "only for machine.type im")
    if kind == "im":
        m = sc["machine"]
        if m["im"]["iron_loss"]["enabled"] and (m["harmonics"]
                                                or m["im"]["leakage_saturation"]["enabled"]):
            raise ScenarioError("machine.im.iron_loss.enabled", "is not modelled together with "
                                "machine.harmonics or machine.im.leakage_saturation")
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


def _check_external(sc: dict) -> None:
    """An external controller: PMSM or SynRM (the induction machine's dq frame comes from the
    controller's own flux observer), and topics of its own that are no bench topics."""
    from .topics import EXTERNAL_CONTROLLER_TOPICS, reserved_names

    c = sc["controller"]
    if c["external_topics"] and not c["external"]:
        raise ScenarioError("controller.external_topics", "needs controller.external: true")
    if not c["external"]:
        return
    if sc["machine"]["type"] == "im":
        raise ScenarioError("controller.external", "not offered for machine.type im (its "
                            "references come from the controller's own flux observer)")
    taken = reserved_names(sc)
    for i, name in enumerate(c["external_topics"]):
        if name in taken and name not in EXTERNAL_CONTROLLER_TOPICS:
            raise ScenarioError(f"controller.external_topics[{i}]", f"{name!r} is a topic of "
                                f"the bench; an external controller may add "
                                f"{', '.join(EXTERNAL_CONTROLLER_TOPICS)} or names of its own")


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
    from . import im, pmsm, pmsm_saturated, synrm
    from .bench import RPM, machine_params
    from .mechanics import MAX_SUBSTEPS

    T_s, kind, load, inv = sc["T_s"], sc["machine"]["type"], sc["load"], sc["inverter"]
    p = machine_params(sc)
    m = sc["machine"]  # exact: the plant integrates a period of constant speed without RK4
    if kind == "im":
        exact = not (m["harmonics"] or m["im"]["saturation"]["enabled"]
                     or m["im"]["leakage_saturation"]["enabled"]
                     or m["im"]["iron_loss"]["enabled"]) and inv["hold"] == "ab"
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
        if p.leakage is not None:
            where = "machine.im.leakage_saturation.ratio"
            tau_el = ("the saturated leakage time constant ratio (L_s + L_r - 2 L_m)/(R_s + R_r) "
                      f"= {p.leakage.ratio * (p.L_s_sigma + p.L_r_sigma) / (p.R_s + p.R_r):.3g} s")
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
            need = pmsm_saturated.period_substeps(
                p, pmsm_saturated.QAxisSaturation(sat["psi_knee"], sat["order"]), T_s, w_el, u)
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
        if isinstance(spec, F) and spec.kind == "mapping":
            pass  # free keys inside a mapping field (controller.custom.params.K_p)
        elif not isinstance(spec, dict) or part not in spec:
            raise ScenarioError(where, "unknown key")
        else:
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


# -- the scenario reference (docs/scenario_reference.md) ----------------------------------------

REFERENCE_FILE = "docs/scenario_reference.md"


def _num(x) -> str:
    return f"{x:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _range(f: F) -> str:
    """The values a field accepts, in words."""
    bounds = []
    if f.lo is not None:
        bounds.append(f"{'>' if f.lo_open else '≥'} {_num(f.lo)}")
    if f.hi is not None:
        bounds.append(f"≤ {_num(f.hi)}")
    b = ", ".join(bounds)
    text = {
        "float": f"number {b}", "int": f"integer {b}", "bool": "true / false", "str": "text",
        "name": "plain name: letters, digits, `_`, `.`, `-` (at most 100, no `..`)",
        "choice": "one of " + ", ".join(f"`{c}`" for c in f.choices),
        "floats2": f"[2 numbers{', each ' + b if b else ''}]",
        "floats3": f"[3 numbers{', each ' + b if b else ''}]",
        "q": "number in [0, 1], or [q_d, q_q]",
        "points": "profile: a number, or [[t, value], ...] with t ≥ 0 non-decreasing, "
                  "|value| ≤ 1e6",
        "harmonics": "list of harmonics (table below)",
        "seed_values": "mapping (table below)",
        "plugin": "class name (see meaning)",
        "mapping": "mapping of names to values",
        "names": f"list of distinct snake_case names (at most {MAX_NAMES})",
    }[f.kind]
    return text + (" or null" if f.optional else "")


def _default(f: F) -> str:
    if f.default is None:
        return f"null: {f.none}" if f.none else "required"
    if isinstance(f.default, bool):
        return "true" if f.default else "false"
    if isinstance(f.default, str):
        return f'"{f.default}"'
    if isinstance(f.default, (list, dict)):
        return yaml.safe_dump(f.default, default_flow_style=True).strip()
    return _num(f.default)


def leaves(schema: dict, prefix: str = ""):
    """``(dotted path, F)`` of every field of a schema (mapping), depth first."""
    for key, spec in schema.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(spec, dict):
            yield from leaves(spec, path)
        else:
            yield path, spec


def _table(rows) -> list[str]:
    cell = lambda s: str(s).replace("|", "\\|")  # noqa: E731
    return ["| key | meaning | default | values | unit |", "|---|---|---|---|---|"] + [
        f"| `{path}` | {cell(f.doc)} | {cell(_default(f))} | {cell(_range(f))} | "
        f"{cell(f.unit) or ''} |" for path, f in rows]


def reference_markdown() -> str:
    """docs/scenario_reference.md: every key of the schema with its meaning, default, values
    and unit (generated here, so it cannot drift from the code; ``python -m
    drive_ros.core.scenario`` prints it)."""
    lines = [
        "# Scenario reference", "",
        "Every key of a scenario file, generated from the schema in `drive_ros/core/scenario.py` "
        "(`python -m drive_ros.core.scenario > docs/scenario_reference.md`; a test regenerates "
        "it and compares). Any key can be set on the command line with `--set key=value` (YAML "
        "value) or in the Python API with `overrides={key: value}`.", "",
        "Units are SI; rpm only in keys ending in `_rpm`; `–` is dimensionless; `T_s` as a unit "
        "counts sampling periods. A profile (`s, <unit>`) is a number (constant) or a list of "
        "`[t, value]` points, t in s, held or interpolated by the section's `interp`. A key "
        "that is left out takes its default; `null` keeps an optional key unset.", ""]
    general = [(p, f) for p, f in leaves(SCHEMA) if "." not in p]
    lines += ["## General", ""] + _table(general) + [""]
    for key, spec in SCHEMA.items():
        if isinstance(spec, dict):
            lines += [f"## {key}", ""] + _table(leaves(spec, key)) + [""]
    lines += ["## machine.harmonics[i]", "", "One entry of `machine.harmonics`: "
              "ψ_h = [psi_d cos(order θ_el + phase), psi_q sin(order θ_el + phase)], added to the "
              "flux linkage in the rotor frame.", ""] + _table(
        leaves(HARMONIC_FIELDS, "machine.harmonics[i]")) + [""]
    lines += ["## seed_values.\\<path\\>", "", "One entry of `seed_values`, keyed by a dotted path "
              "of `summary.json` (e.g. `step.overshoot`); a plain number is its `value`.", ""] + \
        _table(leaves(SEED_VALUE_FIELDS, "seed_values.<path>")) + [""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(reference_markdown(), end="")
