"""Scenario files: reading, validation and ``--set`` overrides.

A scenario (YAML) describes one experiment: machine, inverter, sensor, load, controller, references,
duration and seed. Validation happens once, before anything starts; every error names the field by
its dotted path (``controller.scale.L_q``) and raises :class:`ScenarioError`. The validated
scenario is a typed :class:`drive_ros.core.model.Scenario` (one dataclass per section, the fields'
specs there) with every default filled in; :func:`dump` writes it back out and it reloads equal.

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
from dataclasses import fields
from pathlib import Path

import yaml

from .model import QUOTE, F, Harmonic, Scenario, ScenarioError, SeedValue, schema, to_dict

MAX_BYTES = 256 * 1024  # a scenario file, and all override values of one scenario together
MAX_NODES = 10_000  # YAML nodes (scalars, lists, mappings) of a scenario, aliases expanded
MAX_DEPTH = 32  # nesting of YAML nodes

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


# a scenario's name names its output directory (out/<name>) and its report figure: one plain
# path component, never a path
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")

SCHEMA = schema(Scenario)  # {key: F or sub-mapping}: a view of the models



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


HARMONIC_FIELDS = schema(Harmonic)


MAX_HARMONICS = 16  # flux harmonics of a machine (each adds two states to the plant's model)


def _check_harmonics(path: str, v):
    if not isinstance(v, list):
        raise ScenarioError(path, f"expected a list of harmonics, got {quote(v)}")
    if len(v) > MAX_HARMONICS:
        raise ScenarioError(path, f"at most {MAX_HARMONICS} harmonics, got {len(v)}")
    return [_validate(f"{path}[{i}]", Harmonic, h) for i, h in enumerate(v)]


SEED_VALUE_FIELDS = schema(SeedValue)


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
        out[key] = to_dict(_validate(where, SeedValue, item))
    return out


def _validate(path: str, cls, data):
    """An instance of the model ``cls`` from a raw mapping (None: all defaults)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(path, f"expected a mapping, got {type(data).__name__}")
    specs = fields(cls)
    keys = [f.metadata["key"] for f in specs]
    for key in data:
        if key not in keys:
            where = f"{path}.{_key(key)}" if path else _key(key)
            raise ScenarioError(where, f"unknown key (allowed: {', '.join(keys)})")
    out = {}
    for f, key in zip(specs, keys):
        sub = f"{path}.{key}" if path else key
        if "model" in f.metadata:
            out[f.name] = _validate(sub, f.metadata["model"], data.get(key))
            continue
        spec = f.metadata["spec"]
        if key in data:
            out[f.name] = _check_field(sub, spec, data[key])
        elif spec.default is None and not spec.optional:
            raise ScenarioError(sub, "is required")
        else:
            out[f.name] = copy.deepcopy(spec.default)
    return cls(**out)


def _check_consistency(sc: Scenario) -> None:
    t_s_ns = sc.T_s * 1e9
    if abs(t_s_ns - round(t_s_ns)) > 1e-6:
        raise ScenarioError("T_s", f"must be a whole number of nanoseconds, got {sc.T_s}")
    inv = sc.inverter
    if inv.limit == "circle" and inv.u_max is None:
        raise ScenarioError("inverter.u_max", "is required for limit: circle")
    if inv.limit == "hexagon" and inv.u_dc is None:
        raise ScenarioError("inverter.u_dc", "is required for limit: hexagon")
    if inv.dead_time > 0.0 and inv.u_dc is None:
        raise ScenarioError("inverter.u_dc", "is required with inverter.dead_time")
    if inv.modulation == "carrier":
        from .inverter import check_carrier  # numpy: not before the file is parsed

        check_carrier(sc)
    refs = sc.references
    if refs.torque is not None and refs.i_q is not None:
        raise ScenarioError("references.i_q", "give either references.torque or references.i_q")
    if sc.speed_control.enabled and sc.load.mode != "inertia":
        raise ScenarioError("speed_control.enabled", "speed control needs load.mode: inertia")
    if 0.0 < sc.sensor.lsb < 1e-9:  # i/lsb would overflow for lsb near 1e-308
        raise ScenarioError("sensor.lsb", f"must be 0 (no quantization) or >= 1e-09 A, got "
                                          f"{sc.sensor.lsb:g}")
    if not sc.sensor.conversion_time < sc.T_s:
        raise ScenarioError("sensor.conversion_time", f"must be < T_s = {sc.T_s:g} s, got "
                                                      f"{sc.sensor.conversion_time:g}")
    if not sc.sensor.filter_time_constant <= 10.0 * sc.T_s:
        # corner 1/(2π T_f) below f_s/63: not an anti-aliasing filter but a lag in the loop
        raise ScenarioError("sensor.filter_time_constant",
                            f"must be <= 10 T_s = {10.0 * sc.T_s:g} s, got "
                            f"{sc.sensor.filter_time_constant:g}")
    _check_machine(sc)


def _check_machine(sc: Scenario) -> None:
    """The checks of the scenario's kinds (:mod:`drive_ros.core.kinds`): the controller type
    its machine supports, what each kind does not model, the machine parameters and the
    controller's model of them."""
    from .kinds import controller_kind, machine_kind  # numpy: not before the file is parsed
    from .topics import check_external

    check_external(sc)
    machine, controller = machine_kind(sc), controller_kind(sc)
    controller.check(sc)
    machine.check(sc)
    for build, where in ((machine.params, machine.params_field),
                         (machine.model, machine.model_field)):
        try:
            build(sc)
        except ValueError as exc:
            field, _, text = str(exc).partition(": ")
            raise ScenarioError(f"{where}.{field}" if text else where, text or str(exc)) from None
    machine.check_model(sc, machine.model(sc))
    _check_work(sc)
    _check_stages(sc)


MAX_FLUX = 100.0  # Vs, the largest initial stator flux linkage (the bound of psi_pm)


def _first_period(sc: Scenario) -> None:
    """The plant's initial stator flux is at most MAX_FLUX (L_d = 5 H with i_d = -2300 A gives
    1e4 Vs: the first torque then overflows within one RK4 step), and the plant integrates one
    period from its initial state at zero voltage (a state that needs unbounded work from t = 0,
    say a large initial current on a small inertia, fails here)."""
    from .bench import PlantStage
    from .kinds import machine_kind

    plant = PlantStage(sc).plant
    psi = machine_kind(sc).stator_flux(plant)
    if not max(abs(float(x)) for x in psi) <= MAX_FLUX:
        raise ValueError(f"the stator flux {quote(tuple(float(x) for x in psi))} Vs is beyond "
                         f"{MAX_FLUX:g} Vs")
    plant.step((0.0, 0.0))


def _check_stages(sc: Scenario) -> None:
    """The bench's stages can be built (plant with its initial state, sensor, controller, speed
    PI), and the plant integrates its first period: what they reject is an error of that
    scenario section (the plant's: of its initial state, the parameters are checked before)."""
    from .bench import ControllerStage, SensorStage, SpeedStage
    from .stepper import sensor_rng

    for section, build in (("machine.initial", _first_period),
                           ("sensor", lambda s: SensorStage(s, sensor_rng(s.seed))),
                           ("controller", ControllerStage), ("speed_control", SpeedStage)):
        if section == "speed_control" and not sc.speed_control.enabled:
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


def _check_work(sc: Scenario) -> None:
    """Bounded work: reject parameters for which the plant's RK4 step rule needs more than
    MAX_SUBSTEPS sub-steps in some period (the state-independent part of the rule, each plant's
    ``period_substeps``; a state that needs more stops the run,
    :func:`drive_ros.core.mechanics.rk4_substeps`). The speed is the imposed profile's bound (for
    a plant with an exact path for constant speed, over the periods where the speed changes), or
    for an inertia the speed change over one period at rated plus the largest load torque."""
    from .kinds import machine_kind
    from .kinds.base import RPM
    from .mechanics import MAX_SUBSTEPS

    T_s, kind, load, inv, m = sc.T_s, machine_kind(sc), sc.load, sc.inverter, sc.machine
    p = kind.params(sc)
    exact = kind.exact(sc)  # the plant integrates a period of constant speed without RK4
    if load.mode == "speed":
        w_el = p.n_p * RPM * _speed_bound(load.speed_rpm, load.interp, T_s, exact)
        rotation = ("load.speed_rpm", f"the imposed speed (electrical {w_el:.3g} rad/s)")
    else:
        tau = p.tau_rated + max(abs(v) for _, v in load.load_torque)
        w_el = p.n_p * tau * T_s / load.J
        rotation = ("load.J", f"the speed change in one period at rated plus load torque "
                              f"(electrical {w_el:.3g} rad/s)")
    u_field = "inverter.u_max" if inv.limit == "circle" else "inverter.u_dc"
    u = inv.u_max if inv.limit == "circle" else 2.0 / 3.0 * inv.u_dc
    if exact and load.mode == "speed" and w_el == 0.0:
        need, where, tau_el = {}, "", ""  # the speed is constant on every period: no RK4
    else:
        need, where, tau_el = kind.substeps(sc, p, w_el, u)
    term, n = max(need.items(), key=lambda item: item[1], default=(None, 0.0))
    if not n > MAX_SUBSTEPS:
        return
    orders = [h.order for h in m.harmonics]
    field, what = {
        "electrical": (where, tau_el),
        "rotation": rotation,
        "harmonics": ("machine.harmonics", f"harmonic order {max(orders, default=1)} at "
                                           f"{w_el:.3g} rad/s electrical"),
        "flux": (u_field, f"a voltage of {u:.3g} V"),
    }[term]
    raise ScenarioError(field, f"{what} needs {n:.3g} RK4 sub-steps per period T_s = {T_s:g} s "
                               f"(at most {MAX_SUBSTEPS})")


def validate(raw) -> Scenario:
    """Validate a raw scenario mapping; return the typed scenario, every default filled in."""
    sc = _validate("", Scenario, raw)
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


def load(path: str | Path, overrides: list[str] = (), seed: int | None = None) -> Scenario:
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


def dump(sc: Scenario) -> str:
    """YAML text of a validated scenario (reloads to an equal scenario)."""
    return yaml.safe_dump(to_dict(sc), sort_keys=False)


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
    """docs/scenario_reference.md: every key of the models with its meaning, default, values
    and unit (generated here, so it cannot drift from the code; ``python -m
    drive_ros.core.scenario`` prints it)."""
    lines = [
        "# Scenario reference", "",
        "Every key of a scenario file, generated from the typed models in "
        "`drive_ros/core/model.py` (one dataclass per section, each field with its spec; "
        "`python -m drive_ros.core.scenario > docs/scenario_reference.md`; a test regenerates "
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
