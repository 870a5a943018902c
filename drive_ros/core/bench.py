"""The four stages of the test bench, shared by the in-process stepper and the rclpy nodes.

Each stage turns its inputs of one sampling period into *records* ``(topic, stamp_ns, values)``
(topics and value layout: :mod:`drive_ros.core.topics`). The nodes call exactly these methods on the
values they receive, and the stepper calls them in the lockstep order of Fig. 2.4, so a graph run
and an in-process run compute bit-identical numbers by construction.

Lockstep order of period k (t_k = k T_s):

1. ``PlantStage.outputs()``: analog signals at t_k and the voltage held over [t_k, t_k+1).
2. ``SensorStage.measure()``: A/D sample and encoder reading of t_k.
3. ``SpeedStage.step()`` (every N periods): torque reference from the speed PI.
4. ``ControllerStage.step()``: u[k+1] from the sample of t_k, stamped t_k+1.
5. ``PlantStage.command(u[k+1])``: integrate [t_k, t_k+1) under u[k], then hold u[k+1].

So a measurement of t_k acts on the plant from t_k+1 on and is first seen in the sample of t_k+2:
the computational plus plant delay of two periods (section 2.5).
"""
from __future__ import annotations

import copy
import math
import time
from array import array

import numpy as np

from .control.contract import ControllerError, Period, Setup  # noqa: F401  (ControllerError: nodes)
from .control.speed import SpeedPI
from .inverter import CarrierPWM, DeadTime, VoltageLimit
from .kinds import controller_kind, machine_kind
from .kinds.base import RPM, Record
from .kinds.deadbeat import DEADBEAT_SIGNALS, deadbeat_limit  # noqa: F401  (soak, tests)
from .kinds.im import params as im_params  # noqa: F401  (tests)
from .kinds.mpc import MPC_SIGNALS  # noqa: F401  (soak)
from .mechanics import ImposedSpeed, InertiaLoad
from .model import Protection, Scenario
from .profiles import Profile, positioning_points
from .sensor import CurrentSensor, Encoder
from .transforms import ab_to_dq, abc_to_ab, dq_to_ab, rot


def period_ns(sc: Scenario) -> int:
    """Sampling period T_s of a scenario in integer ns."""
    return int(round(sc.T_s * 1e9))


def n_periods(sc: Scenario) -> int | None:
    """Number of lockstep periods of a run (duration / T_s, rounded); None: until stopped."""
    if sc.duration is None:
        return None
    return max(1, int(round(sc.duration / sc.T_s)))


def machine_params(sc: Scenario):
    """The true machine (plant) parameters of a scenario (its machine kind's ``params``)."""
    return machine_kind(sc).params(sc)


def controller_params(sc: Scenario):
    """The controller's own model copy of the machine (its machine kind's ``model``: the
    machine's values with ``controller.params``/``scale``, or ``controller.im.scale``)."""
    return machine_kind(sc).model(sc)


def voltage_limit(sc: Scenario) -> VoltageLimit:
    inv = sc.inverter
    if inv.limit == "circle":
        return VoltageLimit("circle", u_max=inv.u_max)
    return VoltageLimit("hexagon", u_dc=inv.u_dc)


def _profile(sc_points, interp: str, scale: float = 1.0) -> Profile:
    return Profile.from_points(sc_points, interp=interp, scale=scale)


def _dead_time(sc: Scenario) -> DeadTime | None:
    """The inverter's interlocking-time model (``inverter.dead_time`` > 0), else None."""
    inv = sc.inverter
    if inv.dead_time == 0.0:
        return None
    if inv.u_dc is None:
        raise ValueError("inverter.u_dc: is required with inverter.dead_time")
    T_sw = sc.T_s if inv.switching_period is None else inv.switching_period
    return DeadTime(inv.dead_time, T_sw, inv.u_dc, inv.dead_time_compensation)


def _carrier(sc: Scenario, T_s: float) -> CarrierPWM | None:
    """The inverter's carrier PWM (``inverter.modulation: carrier``) for the plant's period
    ``T_s`` (s), else None."""
    inv = sc.inverter
    if inv.modulation != "carrier":
        return None
    T_sw = T_s if inv.switching_period is None else inv.switching_period
    return CarrierPWM(inv.u_dc, T_sw, T_s)


class PlantStage:
    """Machine + inverter + load drive: the owner of physical time."""

    def __init__(self, sc: Scenario):
        kind = machine_kind(sc)
        self.params = kind.params(sc)
        self.T_s = sc.T_s
        load = sc.load
        if load.mode == "speed":
            mech = ImposedSpeed(_profile(load.speed_rpm, load.interp, RPM))
        else:
            mech = InertiaLoad(load.J, _profile(load.load_torque, load.interp),
                               friction=load.friction)
        self.hold = sc.inverter.hold
        self.plant = kind.plant(sc, self.params, mech)
        self._angle, self._speed = kind.frame_angle, kind.frame_speed
        self._induced_flux = kind.induced_flux
        self.account = kind.account() if kind.account is not None else None  # IM: energy
        self.limit = voltage_limit(sc)
        self.dead_time = _dead_time(sc)
        self.pwm = _carrier(sc, self.plant.T_s)
        self.ripple = (0.0, 0.0, 0.0)  # carrier: peak-to-peak of i_d, i_q, phase over [t_k-1, t_k)
        self._i_abc_prev = None  # phase currents at t_k-1 (A): what a dead-time compensation knew
        self.command_topic = "u_s_ab_cmd" if self.hold == "ab" else "u_s_dq_cmd"
        self.u_held = np.zeros(2)  # voltage held over the current period, in the hold frame (V)
        self.set_protection(sc.protection)

    @property
    def t_ns(self) -> int:
        return self.plant.t_ns

    def analog(self) -> dict:
        return self.plant.analog()

    # Protection (README "Faults and protection"), from the scenario; ``fault`` is
    # (kind, t_ns, value, threshold) once the safe state is on.
    fault: tuple | None = None
    trips: tuple | None = None  # (i_trip A or None, u_trip V or None)
    safe_state = "short_circuit"
    post_fault_periods = 16  # periods simulated in the safe state after a fault, then the run ends

    def set_protection(self, protection: Protection) -> None:
        """Trip thresholds and safe state from a scenario's ``protection`` section."""
        self.safe_state = protection.safe_state
        i_trip, u_trip = protection.i_trip, protection.u_trip
        self.trips = None if i_trip is None and u_trip is None else (i_trip, u_trip)

    def trip_check(self, a: dict) -> tuple[str, float, float] | None:
        """(kind, value, threshold) if the true analog signals ``a`` of t_k trip the protection.

        Overcurrent: the largest instantaneous phase current max(|i_a|, |i_b|, |i_c|) at t_k
        above ``i_trip`` (A). Overvoltage: the induced voltage, the amplitude of the PM back-EMF
        space vector n_p |ω_m| ψ_PM (peak phase value, V; flux harmonics excluded), above
        ``u_trip``.
        """
        i_trip, u_trip = self.trips
        if i_trip is not None:
            i_abc = a["i_abc"]
            i_pk = max(abs(float(i_abc[0])), abs(float(i_abc[1])), abs(float(i_abc[2])))
            if i_pk > i_trip:
                return "overcurrent", i_pk, float(i_trip)
        if u_trip is not None:
            u_ind = self.params.n_p * abs(float(a["omega_m"])) * self._induced_flux(self.params,
                                                                                    a)
            if u_ind > u_trip:
                return "overvoltage", u_ind, float(u_trip)
        return None

    def frame_angle(self, a: dict) -> float:
        """Angle of the machine's dq frame (rad): the true rotor-flux angle for the IM, else
        the electrical rotor angle."""
        return self._angle(self.params, a)

    def trip(self, kind: str, value: float = 0.0, threshold: float = 0.0) -> None:
        """Enter the safe state from the current instant t on (zero inverter voltage; open
        circuit also forces the currents to zero from the end of this period on)."""
        if self.fault is None:
            self.fault = (kind, self.plant.t_ns, float(value), float(threshold))
            self.u_held = np.zeros(2)

    def outputs(self) -> list[Record]:
        """Analog signals at t_k and the voltage applied over [t_k, t_k+1)."""
        a = self.plant.analog()
        t = self.plant.t_ns
        if self.trips is not None and self.fault is None:
            hit = self.trip_check(a)
            if hit is not None:
                self.trip(*hit)
        theta_el = self.frame_angle(a)
        # IM: the flux frame's speed is not a plant state; the dq voltage is that at t_k
        w_el = self._speed(self.params, a)
        if self.hold == "ab":
            u_ab = self._applied(a)
            x = 0.5 * w_el * self.T_s  # mean of rot(-θ(t)) over the period: rot(-θ_mid)·sin(x)/x
            u_dq = (rot(-(theta_el + x)) @ u_ab) * (math.sin(x) / x if x != 0.0 else 1.0)
        else:
            u_dq = self._applied(a)
            u_ab = dq_to_ab(u_dq, theta_el)
        # the arrays are float64: tolist() gives the same floats as float() of each element
        i_d, i_q = a["i_dq"].tolist()
        u_a, u_b = u_ab.tolist()
        u_d, u_q = u_dq.tolist()
        out = [
            ("i_s_abc", t, tuple(a["i_abc"].tolist())),
            ("i_s_dq", t, (i_d, i_q, 0.0)),
            ("rotor_state", t, (float(a["theta_m"]), float(a["omega_m"]), float(a["torque"]))),
            ("u_s_ab_applied", t, (u_a, u_b, 0.0)),
            ("u_s_dq_applied", t, (u_d, u_q, 0.0)),
        ]
        if self.account is not None:
            out += self.account.records(t, a, self.plant)
        if self.pwm is not None:
            out.append(("i_s_dq_ripple", t, self.ripple))
        if self.fault is not None and self.fault[1] == t:
            out += self._fault_record()
        return out

    def _applied(self, a: dict) -> np.ndarray:
        """The voltage the inverter applies over [t_k, t_k+1) in the hold frame (V): the held
        command, plus the dead-time error for the phase currents ``a`` of t_k (none in the safe
        state, where no leg switches)."""
        if self.dead_time is None or self.fault is not None:
            return self.u_held
        e_ab = self.dead_time.error_ab(a["i_abc"], self._i_abc_prev)
        if self.hold == "ab":
            return self.u_held + e_ab
        return self.u_held + rot(-self.frame_angle(a)) @ e_ab

    def _fault_record(self) -> list[Record]:
        from .topics import FAULT_CODES

        kind, t, value, threshold = self.fault
        return [("fault", t, (float(FAULT_CODES[kind]), value, threshold))]

    def command(self, u_cmd) -> None:
        """Receive u[k+1] (in the hold frame): integrate [t_k, t_k+1) under u[k], then hold u[k+1].

        ``None``: no new command, the held voltage stays. In the safe state every command is
        ignored: the period is integrated under zero voltage (open circuit: then i = 0).
        """
        if self.pwm is not None:  # the safe state: the zero vector over the period
            self.ripple = self.plant.step_switched(
                *(self.pwm.intervals(self.u_held, self.plant.t_ns // self.plant.T_s_ns)
                  if self.fault is None else
                  ((0.0, self.plant.T_s), ((0.0, 0.0),))))
        elif self.dead_time is None:
            self.plant.step(self.u_held)
        else:
            a = self.plant.analog()
            self.plant.step(self._applied(a))
            self._i_abc_prev = a["i_abc"]
        if self.account is not None:
            self.account.update(self.plant)
        if self.fault is not None:
            if self.safe_state == "open_circuit":
                self.plant.i_dq = np.zeros(2)
            return
        if u_cmd is None:
            return
        u = np.array([float(u_cmd[0]), float(u_cmd[1])])
        if self.hold == "ab":
            self.u_held = self.limit.limit_ab(u)
        else:
            self.u_held = self.limit.limit_dq(u, self.frame_angle(self.plant.analog()))


class SensorStage:
    """Current A/D converter and encoder (Fig. 2.4: sampled at the interrupt instant t_k)."""

    def __init__(self, sc: Scenario, rng: np.random.Generator):
        s = sc.sensor
        self.current = CurrentSensor(sc.T_s, conversion_time=s.conversion_time,
                                     extra_delay=s.extra_delay, gain=tuple(s.gain),
                                     offset=tuple(s.offset), noise_std=s.noise_std,
                                     lsb=s.lsb, rng=rng, ping=tuple(s.ping),
                                     ping_period=int(round(s.ping_period / sc.T_s)),
                                     ping_start=int(round(s.ping_start / sc.T_s)),
                                     filter_time_constant=s.filter_time_constant)
        self.encoder = Encoder(counts_per_rev=s.encoder_counts, speed_window=s.speed_window,
                               T_s=sc.T_s)

    def measure(self, t_ns: int, i_abc, theta_m: float, omega_m: float) -> list[Record]:
        i = self.current.sample(np.asarray(i_abc, dtype=float))
        th, w = self.encoder.sample(theta_m, omega_m)
        return [
            ("i_s_abc_meas", t_ns, (float(i[0]), float(i[1]), float(i[2]))),
            ("rotor_meas", t_ns, (float(th), float(w), 0.0)),
        ]


def _finite(value) -> bool:
    return isinstance(value, float) and math.isfinite(value)


class SpeedStage:
    """Speed PI, run every ``decimation`` periods (Fig. 5.8 cascade)."""

    def __init__(self, sc: Scenario):
        c = sc.speed_control
        self.decimation = c.decimation
        T_s_speed = self.decimation * sc.T_s
        if c.K_p is None or c.T_i is None:
            T_sigma = self.equivalent_delay(sc)
            so = SpeedPI.symmetric_optimum(sc.load.J, T_sigma, T_s_speed, c.tau_max)
            K_p = c.K_p if c.K_p is not None else so.K_p
            T_i = c.T_i if c.T_i is not None else so.T_i
        else:
            K_p, T_i = c.K_p, c.T_i
        self.pi = SpeedPI(K_p, T_i, T_s_speed, c.tau_max)
        refs = sc.references
        pos = refs.positioning
        self.profile = (_profile(refs.speed_rpm, refs.interp, RPM)
                        if pos.revolutions is None else
                        Profile.from_points(positioning_points(pos.revolutions, pos.time,
                                                               pos.d, pos.t0),
                                            "linear", RPM))
        self.external: float | None = None
        self.pending: float | None = None
        self.k = 0

    @staticmethod
    def equivalent_delay(sc: Scenario) -> float:
        """T_σ (s) of the symmetric optimum: speed sampling (``decimation`` T_s), the closed
        current loop (~4 T_s), and with the IM efficiency optimizer the first-order torque
        transient (6.23) of time constant 1/λ between τ* and the air-gap torque."""
        T_sigma = sc.speed_control.decimation * sc.T_s + 4.0 * sc.T_s
        return T_sigma + controller_kind(sc).speed_delay(sc)

    def external_speed(self, value) -> tuple[float | None, str | None]:
        """Queue an external speed reference (rad/s) for the next update: ``(value in effect or
        None if rejected, a note for the log or None)``."""
        if not _finite(value):
            return None, f"speed_ref {value!r} rejected: not a finite number"
        self.pending = value
        return value, None

    def due(self, k: int) -> bool:
        return k % self.decimation == 0

    def step(self, t_ns: int, omega_meas: float) -> list[Record]:
        if self.pending is not None:
            self.external, self.pending = self.pending, None
        w_ref = self.external if self.external is not None else self.profile.value(t_ns)
        tau = self.pi.step(w_ref, omega_meas)
        return [("rotor_ref", t_ns, (0.0, float(w_ref), float(tau)))]


class ReferenceStage:
    """The current controller's references of a period: τ*, i_d*, i_q* (A) from the scenario's
    profiles, an external ``torque_ref`` or the speed PI's torque, converted with the
    controller's model (PMSM: (2.27) without reluctance torque; SynRM: the 60° current angle,
    Fig. 4.15). Part of :class:`ControllerStage`; alone, it is the ``reference_generator`` of a
    graph whose controller is a node of the user's own (``controller.external``).
    """

    def __init__(self, sc: Scenario, params=None):
        self.params = machine_kind(sc).model(sc) if params is None else params
        refs = sc.references
        self._current_for_torque = machine_kind(sc).current_for_torque
        self.speed_mode = sc.speed_control.enabled
        self.i_d_ref = _profile(refs.i_d, refs.interp)
        self.i_q_ref = None if refs.i_q is None else _profile(refs.i_q, refs.interp)
        self.torque_ref = _profile(refs.torque if refs.torque is not None else [[0.0, 0.0]],
                                   refs.interp)
        self.tau_limit = 3.0 * self.params.tau_rated
        self.external: float | None = None
        self.pending: float | None = None
        self.tau_from_speed = 0.0

    def external_torque(self, value) -> tuple[float | None, str | None]:
        """Queue an external torque reference (N·m) for the next period: ``(value in effect or
        None if rejected, a note for the log or None)``.

        Non-finite values are rejected; values beyond ±3 τ_rated are clamped (and reported).
        """
        if not _finite(value):
            return None, f"torque_ref {value!r} rejected: not a finite number"
        clamped = min(max(value, -self.tau_limit), self.tau_limit)
        self.pending = clamped
        if clamped != value:
            return clamped, f"clamped to {clamped} (limit ±3 τ_rated)"
        return clamped, None

    def speed_reference(self, omega_ref: float, tau_ref: float) -> None:
        """Torque reference from the speed PI (rotor_ref), held until its next update."""
        self.tau_from_speed = tau_ref

    def values(self, t_ns: int) -> tuple[float, float, float | None]:
        """(τ*, i_d*, i_q*) for the period of t_ns (IM: i_q* NaN unless ``references.i_q``
        applies: from τ* in the controller)."""
        if self.pending is not None:
            self.external, self.pending = self.pending, None
        if self.speed_mode:
            tau = self.tau_from_speed
        elif self.external is not None:
            tau = self.external
        else:
            tau = self.torque_ref.value(t_ns)
        i_d = self.i_d_ref.value(t_ns)
        if self.i_q_ref is not None and self.external is None and not self.speed_mode:
            i_q = self.i_q_ref.value(t_ns)
        else:  # the machine kind's conversion (SynRM: i_d as a floor, Fig. 4.15 c, d)
            i_d, i_q = self._current_for_torque(self.params, tau, i_d)
        return tau, i_d, i_q

    def records(self, t_ns: int, tau: float, i_d: float, i_q: float) -> list[Record]:
        """``i_s_dq_ref`` and (torque control) the applied torque ``rotor_ref``, stamped t_k."""
        out = [("i_s_dq_ref", t_ns, (float(i_d), float(i_q), 0.0))]
        if not self.speed_mode:
            out.append(("rotor_ref", t_ns, (0.0, 0.0, float(tau))))
        return out

    def step(self, t_ns: int) -> list[Record]:
        """The reference records of the period of t_ns (PMSM, SynRM)."""
        return self.records(t_ns, *self.values(t_ns))


class ControllerStage:
    """Current controller with reference handling and the controller's frame transforms.

    The law of the scenario's controller kind (:func:`drive_ros.core.kinds.controller_kind`, a
    user's plug-in among them) gets the period's inputs as a
    :class:`~drive_ros.core.control.contract.Period` and returns ``u[k+1]`` in its frame; the
    stage turns it into the other frame and adds the common records (a law whose dq frame is
    not the encoder's, the IM's flux frame, gives those itself: ``common_records``). The
    references come from a :class:`ReferenceStage`.
    """

    def __init__(self, sc: Scenario):
        self.params = machine_kind(sc).model(sc)
        c = sc.controller
        self.T_s = sc.T_s
        self.T_s_ns = period_ns(sc)
        self.type = c.type
        self.advance = c.angle_advance
        u_max = c.u_max if c.u_max is not None else voltage_limit(sc).inscribed_radius
        p = self.params
        self.law = controller_kind(sc).law(sc, Setup(
            T_s=self.T_s, params=p, machine=sc.machine.type, u_max=u_max,
            angle_advance=self.advance, scenario=copy.deepcopy(sc)))
        self.optimizer = getattr(self.law, "optimizer", None)  # IM: the efficiency optimizer
        self._common = getattr(self.law, "common_records", self._common_records)
        self.refs = ReferenceStage(sc, p)
        self.speed_mode = self.refs.speed_mode
        self.external_torque = self.refs.external_torque
        self.speed_reference = self.refs.speed_reference
        self.compute_ns = array("q")

    def step(self, t_ns: int, i_abc_meas, theta_m: float, omega_m: float) -> list[Record]:
        """u[k+1] from the sample of t_k; records stamped t_k, commands stamped t_k+1.

        Raises :class:`ControllerError` if a plug-in (``controller.type: custom``) fails."""
        start = time.perf_counter_ns()
        n_p = self.params.n_p
        theta_el, w_el = n_p * theta_m, n_p * omega_m
        i_abc = np.asarray(i_abc_meas, dtype=float)
        i_ab = abc_to_ab(i_abc)
        i_dq = ab_to_dq(i_ab, theta_el)
        tau, i_d_ref, i_q_ref = self.refs.values(t_ns)
        theta_u = theta_el + self.advance * w_el * self.T_s
        law = self.law
        p = Period(t_ns // self.T_s_ns, t_ns / 1e9, t_ns, i_abc, i_ab, i_dq, theta_m, omega_m,
                   theta_el, w_el, theta_u, tau, np.array([i_d_ref, i_q_ref]))
        u = law.step(p)
        out = self._common(p, u)
        self.compute_ns.append(time.perf_counter_ns() - start)
        return out + law.records(t_ns)

    def _common_records(self, p: Period, u) -> list[Record]:
        """The measured current in the encoder's dq frame, the command in both frames
        (stamped t_k+1) and the references."""
        if self.law.frame == "ab":
            u_ab, u_dq = u, ab_to_dq(u, p.theta_u)
        else:
            u_dq, u_ab = u, dq_to_ab(u, p.theta_u)
        t_next = p.t_ns + self.T_s_ns
        i_d, i_q = p.i_dq.tolist()  # float64 arrays: the floats float() of each element gives
        u_d, u_q = u_dq.tolist()
        u_a, u_b = u_ab.tolist()
        tau, (i_d_ref, i_q_ref) = p.tau_ref, p.i_dq_ref.tolist()
        return [
            ("i_s_dq_meas", p.t_ns, (i_d, i_q, 0.0)),
            ("u_s_dq_cmd", t_next, (u_d, u_q, 0.0)),
            ("u_s_ab_cmd", t_next, (u_a, u_b, 0.0)),
        ] + self.refs.records(p.t_ns, tau, i_d_ref, i_q_ref)


def compute_time_stats(samples_ns, budget_s: float) -> dict:
    """Median/p99/max controller compute time (µs) and the median's share of the budget."""
    if len(samples_ns) == 0:
        return {}
    a = np.frombuffer(samples_ns, dtype=np.int64) if isinstance(samples_ns, array) else \
        np.asarray(samples_ns, dtype=np.int64)
    us = a / 1e3
    med = float(np.median(us))
    return {"n": int(a.size), "median_us": med, "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "budget_us": budget_s * 1e6,
            "median_budget_fraction": med / (budget_s * 1e6)}
