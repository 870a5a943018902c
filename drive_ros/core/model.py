"""The typed scenario: one dataclass per scenario section, each field with its spec.

A field's spec (:class:`F`: kind, default, range, unit, meaning) is the single source of the
validation (``drive_ros.core.scenario``), the defaults, ``scenario.dump``'s key order and the
generated reference (docs/scenario_reference.md). A validated :class:`Scenario` is a tree of
these objects (``sc.controller.deadbeat.q``); only the free mappings ``controller.custom.params``
and the report's ``seed_values`` table (label -> entry of :class:`SeedValue`) stay mappings.

Why stdlib dataclasses, not pydantic v2 or msgspec (CPU time on this machine, min of 5 fresh
processes): building these 34 models costs about 28 ms at import (``import`` of
``drive_ros.core.scenario`` 70 ms, was 54 ms with the plain schema mapping), ``import pydantic``
alone 107 ms, ``import msgspec`` 43 ms; validating the 116 shipped scenarios into models takes
about 30 ms (15-22 ms into dicts before), against about 1 s for their cross-checks. Either
library would be a new dependency of every node process and still not replace the project's own
rules: the error messages that name the dotted field, the bounds with their floors, profiles,
the YAML budget. ``slots`` keep attribute access a plain slot read.
"""
import copy
import keyword
from dataclasses import MISSING, dataclass, field, fields
from typing import Any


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


QUOTE = 100  # characters of a value quoted in an error message


class ScenarioError(ValueError):
    """A scenario or override is invalid; ``field`` is the dotted path of the culprit (cut to
    2 QUOTE characters: a path can be made of hostile keys)."""

    def __init__(self, field: str, message: str):
        if len(field) > 2 * QUOTE:
            field = field[:2 * QUOTE - 3] + "..."
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field


# Floors of the physical parameters: far below any real machine (a 1 MW machine has R_s ≈ 1 mΩ
# and L ≈ 100 µH), far above where the models' float arithmetic under- or overflows (an
# inductance of 1e-300 H gives currents of 1e300 A within one period); scales of the
# controller's model error within 1e-3..1e3
OHM, HENRY, VOLTSEC, VOLT, AMP = 1e-6, 1e-7, 1e-4, 1e-3, 1e-3


def section():
    """A field holding a sub-section (its model is the field's annotation)."""
    return MISSING


def model(cls):
    """Make ``cls`` a scenario model: every ``F`` attribute becomes a dataclass field with its
    spec in ``metadata["spec"]`` (its YAML key in ``metadata["key"]``: ``class_`` is ``class``),
    every :func:`section` attribute a sub-model built with its defaults."""
    for name, annotation in cls.__annotations__.items():
        value = cls.__dict__.get(name, MISSING)
        key = name[:-1] if name.endswith("_") and keyword.iskeyword(name[:-1]) else name
        if isinstance(value, F):
            default = value.default
            if isinstance(default, (list, dict)):
                setattr(cls, name, field(default_factory=lambda d=default: copy.deepcopy(d),
                                         metadata={"spec": value, "key": key}))
            else:
                setattr(cls, name, field(default=default, metadata={"spec": value, "key": key}))
        else:
            setattr(cls, name, field(default_factory=annotation,
                                     metadata={"model": annotation, "key": key}))
    return dataclass(cls, slots=True)


def schema(cls) -> dict[str, Any]:
    """The nested mapping ``{key: F or sub-mapping}`` of a model (the reference, ``--set``)."""
    return {f.metadata["key"]: schema(f.metadata["model"]) if "model" in f.metadata
            else f.metadata["spec"] for f in fields(cls)}


def to_dict(obj):
    """A model as plain YAML data (keys in field order), recursively; other values as they are."""
    if hasattr(obj, "__dataclass_fields__"):
        return {f.metadata["key"]: to_dict(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, list):
        return [to_dict(x) for x in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj
@model
class Harmonic:
    """One flux harmonic of ``machine.harmonics``: ψ_h = [psi_d cos(order θ_el + phase),
    psi_q sin(order θ_el + phase)] in the rotor frame."""

    order: int = F("int", None, lo=1, hi=1000, unit="–",
                   doc="multiple of θ_el in the dq frame (6: the 5th/7th of the stator frame)")
    psi_d: float = F("float", 0.0, lo=-10.0, hi=10.0, unit="Vs", doc="amplitude on the d axis")
    psi_q: float = F("float", 0.0, lo=-10.0, hi=10.0, unit="Vs", doc="amplitude on the q axis")
    phase: float = F("float", 0.0, lo=-100.0, hi=100.0, unit="rad", doc="phase")


@model
class SeedValue:
    """One entry of ``seed_values``: what the seed reports for a summary path (the report
    stores it as a mapping)."""

    value: float = F("float", None, lo=-1e12, hi=1e12, unit="that of the summary entry",
                     doc="the number the seed reports")
    class_: str = F(
        "choice", None, choices=("prediction", "closed_form", "bound", "misprint",
                                 "calibrated", "identity"),
        doc="prediction: an emulation result, nothing tuned to this figure; closed_form: "
            "the seed's own equations evaluated (no emulation); bound: the seed states "
            "at_least / at_most of an emulation result; misprint: the seed's number does "
            "not follow from its equations (model: where the summary has what they give); "
            "calibrated: a parameter was identified from this or another figure (named in "
            "calibrated); identity: true by construction for any correct implementation "
            "(shown, never counted)")
    path: str | None = F(
        "str", None, optional=True, doc="summary.json path", none="the entry's key")
    rel_tol: float = F("float", 0.1, lo=0.0, hi=100.0, unit="–",
                       doc="relative tolerance of the comparison (absolute for a seed value of 0)")
    bound: str = F("choice", "point", choices=("point", "at_least", "at_most"),
                   doc="a value, or a bound the seed states (\"more than 100 mA\": at_least)")
    calibrated: str = F("str", "", doc="class calibrated: the parameter and what it was chosen to "
                                       "meet")
    model: str | None = F(
        "str", None, optional=True, doc="class misprint or prediction: summary path of "
                                        "the value the seed's equations give, shown "
                                        "beside ours", none="none")
    relative_to: str | None = F(
        "str", None, optional=True,
        doc="compare the ratio to the entry of the same key in that scenario",
        none="an absolute comparison")
    order: str | None = F(
        "str", None, optional=True, doc="ordering group: the ranking within it is "
                                        "compared", none="no ordering")
    ordinal: bool = F("bool", False, doc="value is only the seed's rank in its order group")
    figure: str = F("str", "", doc="the seed's figure/equation of this row if not the scenario's")
    over: str = F(
        "str", "", doc="comma-separated scenarios that move an assumed parameter of this "
                       "one: the row is evaluated in each, shows the range and passes only "
                       "if every one passes (a ratio row: pairs A/A_OTHER; an ordering: "
                       "each member its own runs, ranked together)")
    note: str = F("str", "", doc="remark shown in the report")

Profile = list[list[float]]  # [[t, value], ...], t in s, non-decreasing
Floats = list[float]
Q = float | list[float]  # one value or [q_d, q_q]
Names = list[str]
SeedValues = dict[str, dict]  # label -> the fields of SeedValue, as a mapping
Harmonics = list[Harmonic]
@model
class MachineParams:
    """The section ``machine.params``."""

    R_s: float = _pos(0.92, "Ω", "stator resistance (Table B.1)", lo=OHM)
    L_d: float = _pos(4.8e-3, "H", "d-axis inductance", lo=HENRY)
    L_q: float = _pos(7.2e-3, "H", "q-axis inductance", lo=HENRY)
    psi_pm: float = F("float", 0.334, lo=VOLTSEC, hi=100.0, unit="Vs",
                      doc="permanent-magnet flux linkage (peak)")
    n_p: int = F("int", 3, lo=1, hi=100, unit="–", doc="pole pairs")
    k_fe: float = F("float", 1.27, lo=0.0, hi=1e3, unit="A/Vs",
                    doc="hysteresis (iron) loss constant (MPC loss model)")
    i_rated: float = _pos(8.0, "A", "rated current (peak)", lo=AMP)
    tau_rated: float = _pos(10.5, "N·m", "rated torque (external torque_ref clamp ±3 τ_rated)")
    speed_rated_rpm: float = _pos(3000.0, "rpm", "rated speed")
    u_rated: float = _pos(560.0, "V", "rated voltage (peak)", lo=VOLT)


@model
class MachineImParams:
    """The section ``machine.im.params``."""

    R_s: float = _pos(2.66, "Ω", "stator resistance (Table B.2)", lo=OHM)
    R_r: float = _pos(2.27, "Ω", "rotor resistance (referred to the stator)", lo=OHM)
    L_s: float = _pos(0.255, "H", "stator self-inductance", lo=HENRY)
    L_r: float = _pos(0.255, "H", "rotor self-inductance", lo=HENRY)
    L_m: float = _pos(0.245, "H", "magnetizing inductance (secant at psi_rated)", lo=HENRY)
    n_p: int = F("int", 1, lo=1, hi=100, unit="–", doc="pole pairs")
    R_fe: float = _pos(1400.0, "Ω", "iron-loss resistance (optimizer, energy account, "
                       "machine.im.iron_loss)", lo=1e-3)
    i_rated: float = _pos(7.0, "A", "rated current (peak)", lo=AMP)
    tau_rated: float = _pos(7.4, "N·m", "rated torque")
    speed_rated_rpm: float = _pos(2840.0, "rpm", "rated speed")
    u_rated: float = _pos(560.0, "V", "rated voltage (peak)", lo=VOLT)
    psi_rated: float = _pos(0.9, "Vs", "rated rotor flux", lo=1e-3)


@model
class MachineImSaturation:
    """The section ``machine.im.saturation``."""

    enabled: bool = F("bool", True, doc="main-flux saturation (2.33)/(2.34): i_mag = "
                      "ψ/L_m (1 + a (ψ/ψ_rated)^k)/(1 + a)")
    a: float = _pos(0.25, "–", "saturation coefficient a of (2.34)", hi=100.0)
    k: float = _pos(3.0, "–", "saturation exponent k of (2.34)", hi=20.0)


@model
class MachineImLeakageSaturation:
    """The section ``machine.im.leakage_saturation``."""

    enabled: bool = F("bool", False, doc="saturating stator and rotor leakage (an "
                      "assumption, drive_ros.core.im.LeakageSaturation): i(λ) = λ/L_∞ - "
                      "(1/L_∞ - 1/L_σ0) λ_k y/√(1 + y²), y = λ/λ_k, λ_k = L_σ0 i_knee, "
                      "L_∞ = ratio L_σ0")
    i_knee: float = _pos(14.0, "A", "knee current (peak) of the unsaturated leakage line, "
                         "both branches", lo=AMP, hi=1e4)
    ratio: float = F("float", 0.6, lo=0.05, hi=1.0, unit="–",
                     doc="saturated over unsaturated incremental leakage inductance")


@model
class MachineImIronLoss:
    """The section ``machine.im.iron_loss``."""

    enabled: bool = F("bool", False, doc="iron-loss resistance machine.im.params.R_fe in "
                      "parallel to the magnetizing branch of the plant (T circuit; "
                      "drive_ros.core.im, 'Iron-loss branch'); the controllers keep their "
                      "model without it")


@model
class MachineIm:
    """The section ``machine.im``: induction machine, section 2.3; defaults Table B.2."""

    params: MachineImParams = section()
    saturation: MachineImSaturation = section()
    leakage_saturation: MachineImLeakageSaturation = section()
    iron_loss: MachineImIronLoss = section()


@model
class MachineSynrmParams:
    """The section ``machine.synrm.params``."""

    R_s: float = _pos(12.0, "Ω", "stator resistance (assumed, drive_ros.core.synrm)", lo=OHM)
    n_p: int = F("int", 2, lo=1, hi=100, unit="–", doc="pole pairs")
    a_d0: float = _pos(1.43, "A/Vs", "unsaturated inverse d inductance 1/L_d0", lo=1e-3)
    a_dd: float = F("float", 4.25, lo=0.0, hi=1e6, unit="A/Vs^(S+1)",
                    doc="d-axis self-saturation coefficient")
    S: float = F("float", 4.0, lo=0.0, hi=20.0, unit="–", doc="d-axis saturation exponent")
    a_q0: float = _pos(1.79, "A/Vs", "unsaturated inverse q inductance 1/L_q0", lo=1e-3)
    a_qq: float = F("float", 32.2, lo=0.0, hi=1e6, unit="A/Vs^(T+1)",
                    doc="q-axis self-saturation coefficient")
    T: float = F("float", 2.0, lo=0.0, hi=20.0, unit="–", doc="q-axis saturation exponent")
    a_dq: float = F("float", 11.0, lo=0.0, hi=1e6, unit="A/Vs^(U+V+3)",
                    doc="cross-saturation coefficient")
    U: float = F("float", 1.0, lo=0.0, hi=20.0, unit="–",
                 doc="cross-saturation exponent of ψ_d")
    V: float = F("float", 0.0, lo=0.0, hi=20.0, unit="–",
                 doc="cross-saturation exponent of ψ_q")
    i_rated: float = _pos(2.0, "A", "rated current (peak)", lo=AMP)
    tau_rated: float = _pos(1.67, "N·m", "rated torque")
    speed_rated_rpm: float = _pos(1500.0, "rpm", "rated speed")
    u_rated: float = _pos(326.6, "V", "rated voltage (peak)", lo=VOLT)


@model
class MachineSynrm:
    """The section ``machine.synrm``: drive_ros.core.synrm (assumed values)."""

    params: MachineSynrmParams = section()


@model
class MachineSaturationQ:
    """The section ``machine.saturation_q``."""

    enabled: bool = F("bool", False, doc="PMSM only: q-axis saturation i_q = ψ_q/L_q "
                      "(1 + (|ψ_q|/psi_knee)^order) (Appendix E)")
    psi_knee: float = _pos(0.35, "Vs", "knee flux of the q-axis saturation", hi=100.0, lo=1e-3)
    order: float = _pos(4.0, "–", "exponent of the q-axis saturation", hi=20.0)


@model
class MachineInitial:
    """The section ``machine.initial``."""

    i_d: float = F("float", 0.0, lo=-1e4, hi=1e4, unit="A", doc="stator current d at t = 0")
    i_q: float = F("float", 0.0, lo=-1e4, hi=1e4, unit="A", doc="stator current q at t = 0")
    theta_m: float = F("float", 0.0, lo=-1e6, hi=1e6, unit="rad",
                       doc="mechanical rotor angle at t = 0")
    psi_r: float = F("float", 0.0, lo=0.0, hi=100.0, unit="Vs",
                     doc="IM: rotor flux at t = 0 (along α); > 0: the steady state of that flux "
                         "at initial.i_q; 0: demagnetized, initial.i_d/i_q along α/β")


@model
class Machine:
    """The section ``machine``."""

    type: str = F("choice", "pmsm", choices=("pmsm", "im", "synrm"),
                  doc="machine: PMSM (machine.params, Table B.1), induction machine "
                      "(machine.im, Table B.2) or synchronous reluctance machine (machine.synrm)")
    params: MachineParams = section()
    im: MachineIm = section()
    synrm: MachineSynrm = section()
    saturation_q: MachineSaturationQ = section()
    harmonics: Harmonics = F("harmonics", [], unit="–",
                             doc="flux harmonics in the rotor frame: list of {order, psi_d, psi_q, "
                                 "phase} (see machine.harmonics[i] below)")
    initial: MachineInitial = section()


@model
class Inverter:
    """The section ``inverter``."""

    limit: str = F("choice", "circle", choices=("circle", "hexagon"),
                   doc="voltage limit: circle of radius u_max, or the two-level hexagon of u_dc")
    u_max: float | None = _pos(
        220.0, "V", "radius of the voltage circle (limit circle)", optional=True,
        none="no value (needed for limit: circle)", lo=VOLT)
    u_dc: float | None = _pos(None, "V", "DC-link voltage (limit hexagon, FCS)", optional=True,
                              none="no value (needed for limit: hexagon)", lo=VOLT)
    hold: str = F("choice", "ab", choices=("ab", "dq"),
                  doc="frame in which the inverter holds the voltage over a period: αβ (PWM) "
                      "or dq (for comparisons with analytical results)")
    dead_time: float = F("float", 0.0, lo=0.0, hi=1e-3, unit="s",
                         doc="interlocking (dead) time of the two-level inverter: averaged voltage "
                             "error -sign(i_x) t_d/T_sw u_dc per leg (inverter.DeadTime); "
                             "needs u_dc")
    dead_time_compensation: bool = F("bool", False,
                                     doc="compensate the dead time with the previous period's "
                                         "current sign")
    switching_period: float | None = _pos(None, "s", "PWM switching (carrier) period T_sw of the "
                                          "dead-time model and of modulation carrier (there T_s a "
                                          "whole multiple of it, or it 2 T_s: double update)",
                                          optional=True, hi=1.0, none="T_s")
    modulation: str = F("choice", "averaged", choices=("averaged", "carrier"),
                        doc="averaged: the period-mean voltage is held; carrier: the switching "
                            "states of regular-sampled symmetric PWM with min/max zero "
                            "sequence within each period (inverter.CarrierPWM, ripple within a "
                            "period); PMSM, needs u_dc")


@model
class Sensor:
    """The section ``sensor``."""

    conversion_time: float = F("float", 0.0, lo=0.0, hi=1e-2, unit="s",
                               doc="A/D conversion time: shortens the compute budget, "
                                   "not the sample")
    extra_delay: int = F("int", 0, lo=0, hi=1000, unit="T_s",
                         doc="extra whole-sample delay of the current measurement")
    gain: Floats = F("floats3", [1.0, 1.0, 1.0], unit="–", doc="per-phase gain a, b, c")
    offset: Floats = F("floats3", [0.0, 0.0, 0.0], unit="A", doc="per-phase offset a, b, c")
    noise_std: float = F("float", 0.0, lo=0.0, hi=1e3, unit="A",
                         doc="standard deviation of white Gaussian noise per phase")
    lsb: float = F("float", 0.0, lo=0.0, hi=1e3, unit="A", doc="quantization step; 0: none")
    ping: Floats = F("floats3", [0.0, 0.0, 0.0], lo=-1e3, hi=1e3, unit="A",
                     doc="periodic interference on the measurement lines (Fig. 4.12), per phase")
    ping_period: float = F("float", 0.0, lo=0.0, hi=3600.0, unit="s",
                           doc="period of the ping; 0: no ping")
    ping_start: float = F("float", 0.0, lo=0.0, hi=3600.0, unit="s", doc="first ping")
    filter_time_constant: float = F("float", 0.0, lo=0.0, hi=1e-2, unit="s",
                                    doc="analog first-order anti-aliasing filter T_f per phase "
                                        "before the A/D converter (sensor.FirstOrderHoldFilter); "
                                        "0: none; at most 10 T_s")
    encoder_counts: int = F("int", 0, lo=0, hi=2**31, unit="1/rev",
                            doc="encoder resolution; 0: ideal angle")
    speed_window: int = F("int", 1, lo=1, hi=100000, unit="T_s",
                          doc="speed = angle difference over this many periods")


@model
class Load:
    """The section ``load``."""

    mode: str = F("choice", "speed", choices=("speed", "inertia"),
                  doc="load drive: imposes the speed profile, or a free shaft with inertia J")
    speed_rpm: Profile = F("points", [[0.0, 0.0]], unit="s, rpm", doc="imposed speed (mode speed)")
    interp: str = _interp("speed_rpm and load_torque")
    J: float = _pos(1e-2, "kg·m²", "inertia of the shaft (mode inertia)", lo=1e-7)
    load_torque: Profile = F(
        "points", [[0.0, 0.0]], unit="s, N·m", doc="load torque (mode inertia)")
    friction: float = F("float", 0.0, lo=0.0, hi=1e3, unit="N·m·s/rad",
                        doc="viscous friction (mode inertia)")


@model
class ControllerParams:
    """The section ``controller.params``: absolute values of the controller's own model copy
    (default: the machine's)."""

    R_s: float | None = _pos(None, "Ω", "the controller's model R̂_s", optional=True,
                             none="the machine's", lo=OHM)
    L_d: float | None = _pos(None, "H", "the controller's model L̂_d", optional=True,
                             none="the machine's", lo=HENRY)
    L_q: float | None = _pos(None, "H", "the controller's model L̂_q", optional=True,
                             none="the machine's", lo=HENRY)
    psi_pm: float | None = F("float", None, lo=VOLTSEC, hi=100.0, optional=True, unit="Vs",
                             doc="the controller's model ψ̂_PM", none="the machine's")


@model
class ControllerScale:
    """The section ``controller.scale``: multiplicative model error; L_q: 2.0 means L̂_q = 2 L_q
    (Fig. 2.8 b)."""

    R_s: float = _pos(1.0, "–", "model error R̂_s / R_s (after controller.params)",
                      lo=1e-3, hi=1e3)
    L_d: float = _pos(1.0, "–", "model error L̂_d / L_d", lo=1e-3, hi=1e3)
    L_q: float = _pos(1.0, "–", "model error L̂_q / L_q (2: Fig. 2.8 b)", lo=1e-3, hi=1e3)
    psi_pm: float = F("float", 1.0, lo=1e-3, hi=100.0, unit="–",
                      doc="model error ψ̂_PM / ψ_PM")


@model
class ControllerPi:
    """The section ``controller.pi``."""

    decoupling: bool = F("bool", False, doc="cross-coupling and back-EMF feed-forward")
    two_dof: bool = F("bool", False, doc="two-degree-of-freedom structure (Fig. 2.9)")


@model
class ControllerDeadbeat:
    """The section ``controller.deadbeat``."""

    q: Q = F("q", 0.5, unit="–", doc="initial-condition weight: 1 conventional (3.31), "
             "0 feedforward (3.37), else mixed (3.44); one value or [q_d, q_q]")
    estimator: bool = F("bool", True, doc="disturbance estimator (3.10)")
    T_LP: float | None = F("float", None, lo=0.0, hi=1.0, optional=True, unit="s",
                           doc="estimator low-pass time constant; 0: α = 1", none="3 T_s")
    delay_compensation: bool = F("bool", True, doc="predict i[k+1|k] (2.29)")
    governor: bool = F("bool", True, doc="reference governor (chapter 3)")


@model
class ControllerMpc:
    """The section ``controller.mpc``: flatness-based long-horizon MPC, chapter 5 (PMSM torque
    control)."""

    horizon: float = F("float", 2e-3, lo=0.0, hi=1.0, lo_open=True, unit="s",
                       doc="prediction horizon T")
    n: int = F("int", 3, lo=1, hi=12, unit="–", doc="polynomial degree of the trajectory")
    w_L: float = F("float", 0.05, lo=0.0, hi=1e6, unit="(N·m)²/W", doc="loss weight in (5.10)")
    solver: str = F("choice", "daqp", choices=("daqp", "seed_lp", "osqp", "unconstrained"),
                    doc="QP solver; unconstrained: constraints ignored (Fig. 5.9 a/b)")
    i_max: float | None = _pos(None, "A", "current limit of the i_q box", optional=True,
                               none="the rated current", lo=AMP)
    constraints: str = F("choice", "interlay", choices=("interlay", "bernstein"),
                         doc="constraint sampling: the seed's interlay Δ, "
                             "or Bernstein (sound)")
    q: float = F("float", 1.0, lo=0.0, hi=1.0, unit="–",
                 doc="mixed initial condition (5.2.4); 1: delay-compensated measurement")
    estimator: bool = F("bool", True, doc="disturbance observer")
    T_LP: float | None = F("float", None, lo=0.0, hi=1.0, optional=True, unit="s",
                           doc="observer low-pass time constant; 0: α = 1", none="3 T_s")


@model
class ControllerImScale:
    """The section ``controller.im.scale``: multiplicative model error of the controller's IM
    model."""

    R_s: float = _pos(1.0, "–", "model error R̂_s / R_s", lo=1e-3, hi=1e3)
    R_r: float = _pos(1.0, "–", "model error R̂_r / R_r", lo=1e-3, hi=1e3)
    L_m: float = _pos(1.0, "–", "model error L̂_m / L_m", lo=1e-3, hi=1e3)
    L_sigma: float = _pos(1.0, "–", "model error of both leakage inductances L_s - L_m, "
                          "L_r - L_m", lo=1e-3, hi=1e3)


@model
class ControllerImOptimizer:
    """The section ``controller.im.optimizer``: efficiency optimizer (chapter 6)."""

    mode: str = F("choice", "off", choices=("off", "rated", "steady_state", "dynamic"),
                  doc="flux and torque references from the torque request: off, rated "
                      "flux, steady-state optimal (6.12), dynamic optimal (6.28)")
    lam: float = _pos(200.0, "1/s", "eigenvalue λ of the torque transient (6.23)")
    psi_min: float = _pos(0.2, "Vs", "lower flux limit (6.13)", hi=10.0, lo=1e-3)
    i_max: float | None = _pos(None, "A", "current saturation (6.3.1)", optional=True,
                               none="the rated current", lo=AMP)


@model
class ControllerIm:
    """The section ``controller.im``: induction machine field-oriented control (seed 4.2.3)."""

    xi: float = F("float", 4.0, lo=0.0, hi=1e6, unit="–",
                  doc="observer feedback ξ of (4.5)-(4.8) (the seed's value for Appendix B)")
    flux_control: bool = F("bool", True, doc="deadbeat flux control (4.12)-(4.14); deadbeat "
                           "only, else i_sd from references.i_d")
    i_sd_limit: Floats = F("floats2", [0.0, 7.0], lo=-1e4, hi=1e4, unit="A",
                           doc="[min, max] of i_sd from the flux controller")
    i_sq_limit: float | None = _pos(
        None, "A", "|i_sq| limit after the torque conversion (deadbeat; "
        "the seed's bench limits both axes, Fig. 6.9)", optional=True,
        none="unlimited", lo=AMP, hi=1e4)
    flux_delay_compensation: bool = F("bool", True, doc="false: literal (4.13)/(4.14)")
    observer_psi_r0: float | None = F("float", None, lo=0.0, hi=100.0, optional=True, unit="Vs",
                                      doc="observer's rotor flux at t = 0, along α",
                                      none="the machine's initial flux (premagnetized, known)")
    scale: ControllerImScale = section()
    sigma_Ls_scale: float = _pos(1.0, "–", "σL_s of the deadbeat current controller only "
                                 "(its gain B (4.11)) times this (Fig. 4.16)", hi=100.0, lo=1e-3)
    optimizer: ControllerImOptimizer = section()


@model
class ControllerFcs:
    """The section ``controller.fcs``: finite-control-set predictive control (Appendix E),
    two-level inverter."""

    q: float = F("float", 1.0, lo=0.0, hi=1.0, unit="–",
                 doc="mixed initial condition; 1 conventional")
    governor: bool = F("bool", True, doc="reference governor")


@model
class ControllerCustom:
    """The section ``controller.custom``: your own controller class
    (docs/controller_plugins.md)."""

    class_: str | None = F("plugin", None, optional=True,
                           doc="'package.module:ClassName', 'path/to/file.py:ClassName' (relative "
                               "to the working directory) or an entry-point name of group "
                               "drive_ros.controllers", none="none (required for type custom)")
    params: dict = F("mapping", {}, doc="keyword arguments of the class (any YAML values)")


@model
class ControllerOpenloop:
    """The section ``controller.openloop``."""

    frame: str = F("choice", "dq", choices=("dq", "ab"), doc="frame of u_1, u_2")
    u_1: Profile = F("points", [[0.0, 0.0]], unit="s, V", doc="first voltage component (d or α)")
    u_2: Profile = F("points", [[0.0, 0.0]], unit="s, V", doc="second voltage component (q or β)")
    interp: str = _interp("u_1 and u_2")


@model
class Controller:
    """The section ``controller``."""

    type: str = F("choice", "pi", choices=("pi", "deadbeat", "mpc", "openloop", "fcs", "custom"),
                  doc="current control law; custom: your own class (controller.custom)")
    external: bool = F("bool", False, doc="true: a ROS 2 node of your own is the controller "
                       "(README, \"A controller node of your own\"); the bench makes the current "
                       "reference (i_s_dq_ref) and ignores controller.type; graph modes only")
    external_topics: Names = F("names", [], unit="–",
                               doc="topics the external controller publishes besides the command "
                                   "u_s_<inverter.hold>_cmd: i_s_dq_meas, the other command "
                                   "frame, or Vector3Stamped topics of its own (snake_case)")
    params: ControllerParams = section()
    scale: ControllerScale = section()
    u_max: float | None = _pos(None, "V", "voltage circle the controller keeps to", optional=True,
                               none="the inverter's linear range", lo=VOLT)
    u_limit: Floats | None = F("floats2", None, lo=VOLT, optional=True, unit="V",
                               doc="deadbeat's rectangular limit [U_d, U_q] (3.11)/(3.12)",
                               none="U_d = 0.2 u_max, corners on the controller's voltage circle")
    angle_advance: float = F("float", 1.5, lo=-10.0, hi=10.0, unit="T_s",
                             doc="dq → αβ of the command at θ_el + angle_advance·ω_el·T_s "
                                 "(1.5: middle of the application interval)")
    pi: ControllerPi = section()
    deadbeat: ControllerDeadbeat = section()
    mpc: ControllerMpc = section()
    im: ControllerIm = section()
    fcs: ControllerFcs = section()
    custom: ControllerCustom = section()
    openloop: ControllerOpenloop = section()


@model
class ReferencesPositioning:
    """The section ``references.positioning``: point-to-point move (Fig. 6.9), replaces
    speed_rpm."""

    revolutions: float | None = _pos(None, "–", "revolutions of a point-to-point move (Fig. 6.9), "
                                     "replacing speed_rpm", optional=True, none="no move")
    time: float = _pos(2.5, "s", "duration of the move", hi=3600.0)
    t0: float = F("float", 0.0, lo=0.0, hi=3600.0, unit="s", doc="start of the move")
    d: float = F("float", 0.5, lo=0.0, hi=0.99, unit="–",
                 doc="share of the move at constant speed")


@model
class References:
    """The section ``references``."""

    torque: Profile | None = F("points", None, optional=True, unit="s, N·m", doc="torque reference",
                               none="0 (with references.i_q: no torque reference)")
    i_d: Profile = F("points", [[0.0, 0.0]], unit="s, A", doc="d current reference (SynRM: floor "
                     "of the MTPA i_d)")
    i_q: Profile | None = F("points", None, optional=True, unit="s, A",
                            doc="q current reference instead of the torque", none="from the torque")
    speed_rpm: Profile = F("points", [[0.0, 0.0]], unit="s, rpm",
                           doc="speed reference (speed_control)")
    psi_r: Profile = F("points", [[0.0, 0.9]], unit="s, Vs", doc="IM rotor-flux reference")
    positioning: ReferencesPositioning = section()
    interp: str = _interp("the reference profiles")


@model
class SpeedControl:
    """The section ``speed_control``."""

    enabled: bool = F("bool", False, doc="speed PI (cascade, Fig. 5.8); needs load.mode inertia")
    decimation: int = F("int", 16, lo=1, hi=100000, unit="T_s", doc="speed PI period")
    K_p: float | None = _pos(None, "N·m·s/rad", "speed PI gain", optional=True,
                             none="symmetric optimum")
    T_i: float | None = _pos(None, "s", "speed PI integral time", optional=True,
                             none="symmetric optimum", lo=1e-6)
    tau_max: float = _pos(10.5, "N·m", "torque limit of the speed PI")


@model
class Protection:
    """The section ``protection``: trips end the run with the inverter in its safe state."""

    i_trip: float | None = _pos(None, "A", "overcurrent trip, peak phase current", optional=True,
                                none="off")
    u_trip: float | None = _pos(None, "V", "overvoltage trip, induced (back-EMF) voltage magnitude",
                                optional=True, none="off")
    safe_state: str = F("choice", "short_circuit", choices=("short_circuit", "open_circuit"),
                        doc="inverter state after a trip or the watchdog")


@model
class Metrics:
    """The section ``metrics``."""

    signal: str = F("choice", "i_q", choices=("i_d", "i_q", "torque", "speed", "psi_r"),
                    doc="signal of the step metrics in the summary")
    t_step: float | None = F("float", None, lo=0.0, hi=3600.0, optional=True, unit="s",
                             doc="time of the step", none="the first change of the reference")
    ripple: bool = F("bool", False, doc="RMS of i_d, i_q about their means over the tail")
    oscillation: bool = F("bool", False, doc="decay of the tracking error after the step")
    ping: bool = F("bool", False, doc="voltage reaction to sensor.ping / available voltage")
    estimate: bool = F("bool", False, doc="steady-state ê and u_R (deadbeat) over the tail")
    energy: bool = F("bool", False, doc="IM energy account (input, losses, mechanical)")
    spectrum: bool = F("bool", False, doc="i_q spectrum at the current limit, switching freq.")
    field_weakening: bool = F("bool", False,
                              doc="transient i_d dip below its final value (MPC)")
    cruise: bool = F("bool", False,
                     doc="torque ripple at constant speed reference (Fig. 6.9)")
    analysis: bool = F("bool", False,
                       doc="closed-form values of the seed's equations for this scenario's "
                           "parameters: stability limits, step overshoot, rated-point losses "
                           "(drive_ros.core.analysis.closed_form)")
    band: Floats = F("floats2", [2000.0, 16000.0], lo=0.0, hi=1e7, unit="Hz",
                     doc="spectrum peak search band")
    tail: float = F("float", 0.005, lo=0.0, hi=3600.0, lo_open=True, unit="s",
                    doc="end of the record used by the tail metrics")
    window: float = F("float", 0.001, lo=0.0, hi=3600.0, lo_open=True, unit="s",
                      doc="decay / ping window")


@model
class Scenario:
    """A scenario: one experiment."""

    name: str = F("name", "unnamed", doc="name of the run (output directory, report rows)")
    description: str = F("str", "", doc="what the scenario does")
    reproduces: str = F("str", "", doc="the seed's figure or section it reproduces")
    seed_reports: str = F("str", "", doc="what the seed reports for it, in words")
    seed: int = F("int", 0, lo=0, hi=2**63 - 1, unit="–",
                  doc="random seed (current-sensor noise); same seed, same bag")
    T_s: float = F("float", 62.5e-6, lo=1e-6, hi=1e-2, unit="s",
                   doc="sampling period of the current control, one lockstep period (whole ns)")
    duration: float | None = F(
        "float", 0.02, lo=0.0, hi=3600.0, lo_open=True, unit="s", optional=True,
        doc="simulated time of the run",
        none="a graph run that goes on until stopped (Ctrl-C, SIGTERM)")
    machine: Machine = section()
    inverter: Inverter = section()
    sensor: Sensor = section()
    load: Load = section()
    controller: Controller = section()
    references: References = section()
    speed_control: SpeedControl = section()
    seed_values: SeedValues = F(
        "seed_values", {}, doc="what the seed reports, machine-readable, for the "
        "report: label -> {value, class, ...} (SEED_VALUE_FIELDS, drive_ros.report)")
    no_seed_number: str = F("str", "", doc="why the seed prints no number for this figure (what "
                                           "it shows): the report lists it instead of a row")
    variant_of: str = F("str", "", doc="a variant of another scenario with one bench mechanism "
                                       "switched on (the report shows both)")
    protection: Protection = section()
    metrics: Metrics = section()
