"""The topic table of a test bench graph: one place for names, kinds, publishers, subscribers,
units.

Kinds (mapped to ROS message types in ``drive_ros.nodes.messages``):
``vec3`` geometry_msgs/Vector3Stamped (x, y, z; the frame is in the topic name: x=d, y=q or
x=α, y=β or x=a, y=b, z=c), ``joint`` sensor_msgs/JointState with one joint ``rotor`` (position rad,
velocity rad/s, effort N·m), ``scalar`` std_msgs/Float64, ``status``
diagnostic_msgs/DiagnosticArray.

Stamps follow the lockstep protocol (Fig. 2.4): everything measured or computed from the sample at
``t_k`` is stamped ``t_k``; a voltage command computed from it is stamped ``t_{k+1}``, the instant
the inverter starts to apply it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .model import Scenario, ScenarioError
from .control.contract import SIGNAL_NAME, ControllerError, Signal, load_class

# Queue depth of the loop topics (reliable, keep-last): a lagging recorder loses nothing.
DATA_DEPTH = 10000
# Codes of the ``fault`` topic (x); y is the value that tripped, z the threshold (README, Faults).
FAULT_CODES = {"watchdog": 1, "overcurrent": 2, "overvoltage": 3}
ROLES = ("plant", "current_sensor", "reference_generator", "controller", "speed_pi", "recorder")
# The controller topics an external controller (``controller.external``) may publish besides the
# command the plant applies (``u_s_<inverter.hold>_cmd``), if ``controller.external_topics``
# lists them; a name of its own there is a Vector3Stamped topic of its own.
EXTERNAL_CONTROLLER_TOPICS = ("i_s_dq_meas", "u_s_dq_cmd", "u_s_ab_cmd")


# header.frame_id of a space vector, from the frame token of its topic name
FRAMES = {"abc": "abc", "ab": "alpha_beta", "dq": "dq"}


@dataclass(frozen=True)
class Topic:
    """One topic of the graph. ``publisher`` is a role or ``external`` (anyone: a user's
    ``ros2 topic pub``); an external topic is recorded through its ``relay`` topic, on which the
    role that consumes it republishes each message stamped with the period it applies from."""

    name: str
    kind: str
    publisher: str  # role, or "external"
    subscribers: tuple[str, ...]  # roles that consume it in the loop (besides the recorder)
    rate: str
    units: str
    description: str
    stamped: bool = True
    relay_of: str = ""  # this topic carries the external topic of that name to the recorder
    frame: str = field(init=False, default="")  # header.frame_id: dq, alpha_beta, abc or ''

    def __post_init__(self):
        if self.kind == "vec3":
            token = next((t for t in self.name.split("_")[2:3] if t in FRAMES), "")
            object.__setattr__(self, "frame", FRAMES.get(token, ""))

    @property
    def relay(self) -> str:
        """Name of the relay topic of an external topic."""
        return f"_relay/{self.name}"


# Internal signals of the deadbeat controller (Fig. 3.1–3.4), all in dq (x = d, y = q).
DEADBEAT_TOPICS = [
    Topic("u_r_dq_cmd", "vec3", "controller", (), "T_s", "V",
          "deadbeat part u_R of the command (u = u_R + ê), stamped t_k+1"),
    Topic("e_s_dq_est", "vec3", "controller", (), "T_s", "V",
          "disturbance estimate ê (3.10), part of the command stamped t_k+1"),
    Topic("i_s_dq_pred", "vec3", "controller", (), "T_s", "A",
          "delay-compensated prediction i[k+1|k] (2.29), stamped t_k+1"),
    Topic("i_s_dq_fb", "vec3", "controller", (), "T_s", "A",
          "mixed feedback value i_FB (3.40), stamped t_k+1"),
    Topic("i_s_dq_ref_gov", "vec3", "controller", (), "T_s", "A",
          "reference after the governor, stamped t_k like i_s_dq_ref"),
]


# Internal signals of the MPC (the data behind Fig. 5.9/5.10), all stamped t_k+1.
MPC_TOPICS = [
    Topic("i_s_dq_pred", "vec3", "controller", (), "T_s", "A",
          "delay-compensated prediction i[k+1|k] (2.29), stamped t_k+1"),
    Topic("e_s_dq_est", "vec3", "controller", (), "T_s", "V",
          "disturbance observer estimate û (3.10) on the MPC model, stamped t_k+1"),
    Topic("i_s_dq_plan_end", "vec3", "controller", (), "T_s", "A",
          "planned current at the end of the horizon, i(T), of the trajectory from t_k+1"),
    Topic("mpc_solver", "vec3", "controller", (), "T_s", "–",
          "x = solver iterations, y = active constraints, z = 1 if the fallback was used"),
]


# Induction machine only: true and observed rotor flux, flux reference.
IM_PLANT_TOPICS = [
    Topic("psi_r_ab", "vec3", "plant", (), "T_s", "Vs",
          "true rotor flux α, β and magnitude (z) at t_k"),
    Topic("energy_in", "vec3", "plant", (), "T_s", "J",
          "energy since t = 0: electrical input (x), to the shaft (y), stored magnetic at t_k (z)"),
    Topic("energy_loss", "vec3", "plant", (), "T_s", "J",
          "losses since t = 0: stator copper (x), rotor copper (y), iron with R_Fe (z)"),
]
# inverter.modulation carrier only: the switching ripple of the true current.
CARRIER_RIPPLE_TOPIC = Topic(
    "i_s_dq_ripple", "vec3", "plant", (), "T_s", "A",
    "peak-to-peak of the true i_d (x), i_q (y) and of the largest phase current (z) within "
    "[t_k-1, t_k), at the switching instants; 0 at t = 0")
IM_OPTIMIZER_TOPICS = [
    Topic("psi_r_opt", "vec3", "controller", (), "T_s", "1/s, –, Vs",
          "efficiency optimizer: flux eigenvalue μ (x, NaN unless dynamic), Newton–Raphson "
          "iterations (y), end flux ψ_sat(τ*) (z), at t_k"),
]
IM_CONTROLLER_TOPICS = [
    Topic("psi_r_ab_est", "vec3", "controller", (), "T_s", "Vs",
          "observer's rotor flux ψ̃[k+1|k] (4.5)-(4.8) α, β and magnitude (z), stamped t_k+1"),
    Topic("psi_r_ref", "vec3", "controller", (), "T_s", "Vs, A",
          "rotor-flux reference Ψ*_rd (x) and the flux estimator's ê (4.14) (y, A) at t_k"),
]


# Finite-control-set predictive control (Appendix E).
FCS_TOPICS = [
    Topic("switch_state", "vec3", "controller", (), "T_s", "–, A²",
          "two-level inverter switching state 0..7 (x) and its cost J (y), stamped t_k+1"),
    DEADBEAT_TOPICS[2], DEADBEAT_TOPICS[3], DEADBEAT_TOPICS[4],
]


# Names of the graph's control topics and of ROS's own (never data topics of a plug-in).
CONTROL_TOPICS = ("clock", "graph_ready", "run_end", "recorder_progress", "rosout",
                  "parameter_events")


def topic_table(sc: Scenario) -> list[Topic]:
    """Data topics of the graph described by a validated scenario, in recording order.

    With ``controller.type: custom`` the plug-in's declared signals follow the controller's
    topics; a plug-in that cannot be loaded has none (its controller fails at period 0). With
    ``controller.external`` the controller role publishes exactly the command the plant applies
    and the topics ``controller.external_topics`` lists (README, "A controller node of your
    own")."""
    topics = _bench_topics(sc, controller=True)
    c = sc.controller
    if c.external:
        own = [n for n in c.external_topics if n not in EXTERNAL_CONTROLLER_TOPICS]
        at = next(i for i, t in enumerate(topics) if t.publisher == "external")
        topics[at:at] = [Topic(name, "vec3", "controller", (), "T_s", "as the node defines",
                               "a topic of the external controller (controller.external_topics)")
                         for name in own]
    return topics


def plugin_signals(sc: Scenario) -> dict[str, Signal]:
    """The signals the plug-in class of ``controller.custom.class`` declares (its ``signals``
    attribute), checked: snake_case names, no topic of the bench, :class:`Signal` values.
    Raises :class:`ControllerError`."""
    spec = sc.controller.custom.class_
    declared = getattr(load_class(spec), "signals", {})
    if not isinstance(declared, dict):
        raise ControllerError(f"{spec}: `signals` must be a dict of name -> Signal, got "
                              f"{type(declared).__name__}")
    taken = reserved_names(sc)
    for name, s in declared.items():
        if not isinstance(name, str) or not SIGNAL_NAME.match(name):
            raise ControllerError(f"{spec}: signal name {name!r} is not a snake_case topic name "
                                  f"(lowercase letters, digits, single underscores)")
        if name in taken:
            raise ControllerError(f"{spec}: signal name {name!r} is a topic of the bench; "
                                  f"choose another name")
        if not isinstance(s, Signal):
            raise ControllerError(f"{spec}: signal {name!r} must be declared as "
                                  f"Signal(units, description), got {s!r}")
    return dict(declared)


def reserved_names(sc: Scenario) -> set[str]:
    """Names a signal of a plug-in or of an external controller cannot have: the bench's topics
    (of any controller type) and the graph's control topics."""
    return {t.name for t in _bench_topics(sc, controller=False)} | set(CONTROL_TOPICS) | set(
        EXTERNAL_CONTROLLER_TOPICS) | {
        t.name for t in (*DEADBEAT_TOPICS, *MPC_TOPICS, *IM_PLANT_TOPICS, CARRIER_RIPPLE_TOPIC,
                         *IM_OPTIMIZER_TOPICS,
                         *IM_CONTROLLER_TOPICS, *FCS_TOPICS)}


def _bench_topics(sc: Scenario, controller: bool) -> list[Topic]:
    """The bench's data topics of a scenario; ``controller``: with those of its machine's and
    controller's kinds (:mod:`drive_ros.core.kinds`, a plug-in's declared signals among them)."""
    from .kinds import controller_kind, machine_kind  # the kinds name their topics from here

    speed = sc.speed_control.enabled
    cmd_hold = sc.inverter.hold
    ext = sc.controller.external
    refs = "reference_generator" if ext else "controller"  # the role that makes i_s_dq_ref
    ref_pub = "speed_pi" if speed else refs
    ref_subs = (refs,) if speed else ()
    dec = f"every {sc.speed_control.decimation} T_s" if speed else "T_s"
    kinds = (machine_kind(sc), None if ext or not controller else controller_kind(sc))
    # of the controller's common topics, an external controller publishes the held command and
    # those controller.external_topics lists
    published = ((f"u_s_{cmd_hold}_cmd", *sc.controller.external_topics) if ext
                 else EXTERNAL_CONTROLLER_TOPICS)
    topics = [
        Topic("i_s_abc", "vec3", "plant", ("current_sensor",), "T_s", "A",
              "true phase currents a, b, c at t_k"),
        Topic("i_s_dq", "vec3", "plant", (), "T_s", "A",
              "true stator current d, q at t_k (IM: in the true rotor-flux frame)"),
        Topic("rotor_state", "joint", "plant", ("current_sensor",), "T_s", "rad, rad/s, N·m",
              "true rotor angle (mechanical, unwrapped), speed, air-gap torque at t_k"),
        Topic("u_s_ab_applied", "vec3", "plant", (), "T_s", "V",
              "inverter output α, β held over [t_k, t_k+1) (after the voltage limit)"),
        Topic("u_s_dq_applied", "vec3", "plant", (), "T_s", "V",
              "period mean of the applied voltage in dq"),
        *kinds[0].plant_topics,
        *([CARRIER_RIPPLE_TOPIC] if sc.inverter.modulation == "carrier" else []),
        Topic("fault", "vec3", "plant", (), "once, at a fault", "–, A or V",
              "x = fault code (1 watchdog, 2 overcurrent, 3 overvoltage), y = value, "
              "z = threshold, stamped at the period the safe state starts; none in a normal run"),
        Topic("i_s_abc_meas", "vec3", "current_sensor", ("controller",), "T_s", "A",
              "sampled phase currents (A/D model) of t_k"),
        Topic("rotor_meas", "joint", "current_sensor",
              ("controller", *(("reference_generator",) if ext else ()),
               *(("speed_pi",) if speed else ())), "T_s", "rad, rad/s",
              "encoder angle and speed of t_k"),
        Topic("rotor_ref", "joint", ref_pub, ref_subs, dec, "rad/s, N·m",
              "applied mechanical references: speed (velocity), torque (effort)"),
        Topic("i_s_dq_meas", "vec3", "controller", (), "T_s", "A",
              "measured current in the controller's dq frame, t_k"),
        Topic("i_s_dq_ref", "vec3", refs, ("controller",) if ext else (), "T_s", "A",
              "current reference d, q at t_k"),
        Topic("u_s_dq_cmd", "vec3", "controller", ("plant",) if cmd_hold == "dq" else (),
              "T_s", "V", "voltage command d, q, stamped t_k+1"),
        Topic("u_s_ab_cmd", "vec3", "controller", ("plant",) if cmd_hold == "ab" else (),
              "T_s", "V", "voltage command α, β (angle at application + advance), stamped t_k+1"),
        *(kinds[1].topics(sc) if kinds[1] is not None else []),
        *external_topics(speed, refs),
    ]
    return [t for t in topics if t.name not in EXTERNAL_CONTROLLER_TOPICS or t.name in published]


def external_topics(speed: bool, consumer: str = "controller") -> list[Topic]:
    """The reference the graph reads from outside (speed control: ``speed_ref``, else
    ``torque_ref``, read by ``consumer``), and its relay from the consuming role to the
    recorder."""
    if speed:
        ext = Topic("speed_ref", "scalar", "external", ("speed_pi",), "on arrival", "rad/s",
                    "external speed reference, applied from the speed PI's next update on",
                    stamped=False)
    else:
        ext = Topic("torque_ref", "scalar", "external", (consumer,), "on arrival", "N·m",
                    "external torque reference, applied from the next period on", stamped=False)
    relay = Topic(ext.relay, "vec3", ext.subscribers[0], (), "on arrival", ext.units,
                  f"each {ext.name} message as received (x), stamped with the period it applies "
                  f"from; recorded as {ext.name} (not a bag topic itself)", relay_of=ext.name)
    return [ext, relay]


def graph_roles(sc: Scenario) -> tuple[str, ...]:
    """Roles of the graph of a scenario (its roster): the bench's nodes and the external ones.

    ``speed_pi`` with speed control; with ``controller.external`` the ``reference_generator``
    makes the controller's references and the ``controller`` is a node of the user's own."""
    speed, ext = sc.speed_control.enabled, sc.controller.external
    return tuple(r for r in ROLES if (r != "speed_pi" or speed)
                 and (r != "reference_generator" or ext))


def external_roles(sc: Scenario) -> tuple[str, ...]:
    """Roles of the graph that the bench does not start: a user's node plays them."""
    return ("controller",) if sc.controller.external else ()


def bench_roles(sc: Scenario) -> tuple[str, ...]:
    """Roles of the graph whose nodes the bench starts."""
    return tuple(r for r in graph_roles(sc) if r not in external_roles(sc))


def check_external(sc: Scenario) -> None:
    """An external controller: PMSM or SynRM (the induction machine's dq frame comes from the
    controller's own flux observer), and topics of its own that are no bench topics."""
    c = sc.controller
    if c.external_topics and not c.external:
        raise ScenarioError("controller.external_topics", "needs controller.external: true")
    if not c.external:
        return
    from .kinds import machine_kind

    if not machine_kind(sc).external_controller:
        raise ScenarioError("controller.external", f"not offered for machine.type "
                            f"{sc.machine.type} (its references come from the controller's own "
                            f"flux observer)")
    taken = reserved_names(sc)
    for i, name in enumerate(c.external_topics):
        if name in taken and name not in EXTERNAL_CONTROLLER_TOPICS:
            raise ScenarioError(f"controller.external_topics[{i}]", f"{name!r} is a topic of "
                                f"the bench; an external controller may add "
                                f"{', '.join(EXTERNAL_CONTROLLER_TOPICS)} or names of its own")
