"""Plant node: machine, inverter and load drive; publishes ``/clock`` and owns simulated time.

Period k: publish ``/clock`` = t_k and the analog signals of t_k, wait for the command stamped
t_k+1, integrate [t_k, t_k+1) under the held voltage, hold the new command (after the inverter
limit).

Faults (README, "Faults and protection"): a command that does not arrive within
``command_timeout`` (wall s) trips the watchdog; the core stage trips on overcurrent/overvoltage
(``protection`` in the scenario). Either way the inverter goes to the scenario's safe state, the
``fault`` topic gets one record, the plant simulates ``PlantStage.post_fault_periods`` more periods
in the safe state without waiting for commands, and the run ends with the fault in the end marker
and exit code 1. The watchdog's message names the node whose command is missing (an external
controller's from the ROS graph).

A command with another stamp than t_k+1 is dropped, logged once with the node that sent it, and
counted (``wrong_stamps/<topic>`` in the end marker); the plant goes on waiting for the right one.

``real_time_factor`` R (parameter, 0: as fast as possible) paces the run: the plant publishes
``/clock`` = t no earlier than t / R of wall time after period 0 (``drive_ros.core.pacing``). With
an external controller the plant measures, every period, the wall time from publishing t_k to
the command stamped t_k+1 (``external/*`` in its end marker) and warns when one takes longer
than ``SLOW_COMMAND_S``.
"""
from __future__ import annotations

import time
from array import array
from collections import Counter

from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock as ClockMsg

from drive_ros.bag.recording import recording_bounds
from drive_ros.core.bench import PlantStage, compute_time_stats, n_periods
from drive_ros.core.pacing import Pacer, check_real_time_factor

from .base import (EXIT_FAULT, PROGRESS_QOS, PROGRESS_TOPIC, BenchNode, ConfigError, Param,
                   node_main, publish_cdr, subscribe_with_sender)
from .messages import DATA_QOS, clock_cdr

# s (wall) from the plant's period start to an external controller's command, beyond which the
# period is slow (logged once, counted). The bench's own multi-process graph closes a period in
# 2.6 ms idle (BENCHMARKS.md); with the example node the plant waited 6.2 ms (median), 16 ms
# (p99) at load average 9 on 2 cores. Beyond 20 ms (50 periods/s: a simulated second at 16 kHz
# takes more than 5 min) the node, not the machine, is what limits the run.
SLOW_COMMAND_S = 0.020


def fault_text(fault: tuple, safe_state: str, T_s_ns: int, reason: str = "command missing") -> str:
    """One readable line for a PlantStage fault (kind, t_ns, value, threshold)."""
    kind, t_ns, value, threshold = fault
    where = f"t = {t_ns / 1e6:.6g} ms (period {t_ns // T_s_ns})"
    if kind == "overcurrent":
        what = f"|i_phase| = {value:.6g} A > i_trip = {threshold:.6g} A"
    elif kind == "overvoltage":
        what = f"induced voltage = {value:.6g} V > u_trip = {threshold:.6g} V"
    else:
        what = reason
    return f"{kind} at {where}: {what}; safe state {safe_state}"


class PlantNode(BenchNode):
    role = "plant"
    NODE_PARAMS = (
        Param("real_time_factor", 0.0, "simulated time advances at most this many times wall "
              "time (1: real time); 0: as fast as possible (may be set until the run is armed)",
              range=(0.0, 1000.0), read_only=False),
    )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stage = PlantStage(self.sc)
        self.K = n_periods(self.sc)  # None: until stopped
        self.k = 0
        self.make_publishers()
        self.publish_clock = publish_cdr(self.create_publisher(ClockMsg, "/clock", DATA_QOS))
        self.subscribe_data(self.stage.command_topic, self.on_command)
        self.commander = self.topics[self.stage.command_topic].publisher  # the controller
        self.last_command_ns = -1  # stamp of the last command applied
        self.wrong_stamps = Counter()
        self.last_wrong = -1  # the last wrong stamp (ns)
        self.running = False
        self.started = False
        self.last_period_wall = time.monotonic()
        self.progress_every = max(1, (self.K or 160_000) // 10)
        # back-pressure: the plant does not start period k while the recorder's progress is more
        # than this many periods behind (pacing only: the records stay the same), so a lagging
        # recorder loses nothing to the keep-last history of the data topics and a killed one
        # little (drive_ros.bag.recording.recording_bounds)
        self.max_lag = recording_bounds(self.T_s_ns).max_lag
        self.recorded_ns = -1  # the recorder's progress: it has everything up to this stamp
        self.waiting_since: float | None = None  # wall time the plant began to wait for it
        self.watchdog_reason = "command missing"
        if "recorder" in self.roles:
            subscribe_with_sender(self, ClockMsg, PROGRESS_TOPIC, self.on_recorder_progress,
                                  PROGRESS_QOS)
        self.create_timer(0.1, self.watchdog, clock=self.steady)
        self.pacer = Pacer()
        self.command_ns = array("q")  # external controller: wall ns per period to its command
        self.slow_commands = 0

    def configure(self) -> None:
        super().configure()
        self.real_time_factor = self.params["real_time_factor"]
        problem = self._check_pace(self.real_time_factor)
        if problem:
            raise ConfigError(f"parameter {problem}")

    def _check_pace(self, value) -> str | None:
        try:
            check_real_time_factor(value, self.sc.T_s)
        except ValueError as exc:
            return str(exc)
        return None

    def _on_set_parameters(self, params):
        """``real_time_factor`` is checked against T_s first (``check_real_time_factor``)."""
        for prm in params:
            problem = self._check_pace(prm.value) if prm.name == "real_time_factor" else None
            if problem and not self.is_armed:
                return SetParametersResult(successful=False, reason=problem)
        return super()._on_set_parameters(params)

    def inputs_ready(self) -> bool:
        """The plant arms (and starts period 0) once every other role is armed."""
        return all(r in self.armed_roles for r in self.roles if r != self.role)

    def inputs_missing(self) -> str:
        missing = [r for r in self.roles if r != self.role and r not in self.armed_roles]
        return f"; roles not armed: {missing}" if missing else ""

    def on_armed(self) -> None:
        if self._ended_at is not None:  # stopped during the handshake
            return
        self.running = self.started = True
        self.t_first_period = time.monotonic()
        self.pacer = Pacer(check_real_time_factor(self.real_time_factor, self.sc.T_s))
        todo = f"{self.K} periods" if self.K is not None else "until stopped"
        self.get_logger().info(f"graph armed ({', '.join(self.roles)}); running {todo}")
        for role in self.external:
            self.get_logger().info(f"{role}: {self.describe(role)}")
        self.publish_period()

    def publish_period(self) -> None:
        t = self.stage.t_ns
        self.pacer.wait(t)
        self.publish_clock(clock_cdr(t))
        self.publish_records(self.stage.outputs())
        self.last_period_wall = time.monotonic()
        if self.stage.fault is not None and self.running:
            self.safe_state_tail()

    def next_period(self) -> None:
        """Publish the next period, unless the recorder lags too far behind: then wait for its
        progress (``on_recorder_progress``)."""
        lag = self.stage.t_ns - self.recorded_ns
        if "recorder" in self.roles and lag > self.max_lag * self.T_s_ns:
            if self.waiting_since is None:
                self.waiting_since = time.monotonic()
                self._wait_logged = False
            return
        self.waiting_since = None
        self.publish_period()

    def on_recorder_progress(self, msg, sender: bytes) -> None:
        if not self.accept(PROGRESS_TOPIC, "recorder", sender):
            return
        self.recorded_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if self.waiting_since is not None and self.running:
            self.next_period()

    def on_command(self, topic: str, t_ns: int, values) -> None:
        if not self.running:
            return
        expected = self.stage.t_ns + self.T_s_ns
        if t_ns != expected:
            self.wrong_stamps[topic] += 1
            if self.wrong_stamps[topic] == 1:
                self.get_logger().warning(
                    f"{topic} stamped {t_ns} ns ignored (expected t_k+1 = {expected} ns) from "
                    f"{self.describe(self.commander)}; further ones are counted")
            self.last_wrong = t_ns
            return
        if "controller" in self.external:
            self.external_command_time(t_ns, time.monotonic() - self.last_period_wall)
        self.stage.command(values)
        self.last_command_ns = t_ns
        self.k += 1
        if self.k % self.progress_every == 0:
            done = f"{self.k}/{self.K} periods ({100 * self.k // self.K} %)" if self.K else \
                f"{self.k} periods ({self.stage.t_ns * 1e-9:.6g} s simulated)"
            self.get_logger().info(f"progress {done}")
        if self.stop_requests or self.interrupted:
            self.running = False
            self.end(t_ns, ended_by=self._stop_reason())
        elif self.K is not None and self.k >= self.K:
            self.running = False
            self.end(t_ns, ended_by="duration")
        else:
            self.next_period()

    def external_command_time(self, t_ns: int, wall_s: float) -> None:
        """Note how long the external controller took for the period before ``t_ns``."""
        self.command_ns.append(round(wall_s * 1e9))
        if wall_s > SLOW_COMMAND_S:
            self.slow_commands += 1
            if self.slow_commands == 1:
                self.get_logger().warning(
                    f"slow external controller: the command stamped {t_ns} ns came "
                    f"{wall_s * 1e3:.3g} ms after its period started (more than "
                    f"{SLOW_COMMAND_S * 1e3:g} ms) from {self.describe(self.commander)}; "
                    f"further slow periods are counted")

    def _stop_reason(self) -> str:
        return "; ".join(f"{reason or 'stop'} ({role})"
                         for role, reason in sorted(self.stop_requests.items())) or "stop"

    def on_stop_request(self, role: str, fault: bool = False) -> None:
        """End the run at the current period: now if the plant waits for nothing, else when the
        command of the period in progress arrives (``on_command``). A node that failed (``fault``:
        the controller, whose command will not come) makes the plant go to its safe state at
        once, as its watchdog would."""
        self.get_logger().info(f"stop requested by {role} ({self.stop_requests[role]})")
        if self._ended_at is not None:
            return
        if fault and self.running and self.waiting_since is None:
            self.command_missing(self.stop_requests[role])
            return
        if not self.started or (self.running and self.waiting_since is not None):
            self.running = False
            self.end(self.stage.t_ns, ended_by=self._stop_reason())

    def request_stop(self, reason: str, fault: bool = False) -> None:
        self.interrupted = True
        self.stop_requests.setdefault(self.role, reason)
        self.on_stop_request(self.role, fault)

    def safe_state_tail(self) -> None:
        """After a fault: log it, simulate the safe state for a few periods (commands ignored, no
        waiting: the controller may be gone), then end the run with the fault."""
        self.running = False
        fault = fault_text(self.stage.fault, self.stage.safe_state, self.T_s_ns,
                           self.watchdog_reason)
        self.get_logger().error(f"FAULT {fault}")
        for _ in range(self.stage.post_fault_periods):
            self.stage.command(None)
            self.k += 1
            self.publish_period()
        self.exit_code = EXIT_FAULT
        self.end(self.stage.t_ns, "fault", fault)

    def end(self, t_ns: int, ended_by: str, fault: str = "") -> None:
        """The plant's end marker: the periods that ran and what ended the run, the pacing
        (``pace/*``) and an external controller's time per period (``external/*``)."""
        if self.started:
            self.pacer.wait(t_ns)
        loop_s = time.monotonic() - self.t_first_period if self.started else 0.0
        # t_last_ns: the last period the plant published; the other nodes answer the end marker
        # once they have processed it (base.BenchNode.on_run_end)
        t_last = self.stage.t_ns if fault else t_ns - self.T_s_ns
        values = {"t_end_ns": t_ns, "t_last_ns": t_last if self.started else -1,
                  "t_command_ns": self.last_command_ns, "periods": self.k, "ended_by": ended_by,
                  "fault": fault, "loop_wall_s": loop_s,
                  **{f"wrong_stamps/{k}": n for k, n in sorted(self.wrong_stamps.items())},
                  **{f"pace/{k}": v for k, v in self.pacer.summary().items()}}
        if "controller" in self.external and self.command_ns:
            stats = compute_time_stats(self.command_ns, SLOW_COMMAND_S)
            values.update({f"external/{k}": v for k, v in stats.items()})
            values["external/slow_periods"] = self.slow_commands
            log = self.get_logger().warning if self.slow_commands else self.get_logger().info
            log(f"external controller: {self.slow_commands} of {stats['n']} periods took more "
                f"than {SLOW_COMMAND_S * 1e3:g} ms (median {stats['median_us'] / 1e3:.3g} ms, "
                f"p99 {stats['p99_us'] / 1e3:.3g} ms, max {stats['max_us'] / 1e3:.3g} ms from "
                f"the period's start to its command)")
        if self.stage.fault is not None:
            kind, t_f, value, threshold = self.stage.fault
            values.update({"fault_kind": kind, "fault_t_ns": t_f, "fault_value": repr(value),
                           "fault_threshold": repr(threshold),
                           "safe_state": self.stage.safe_state})
        self.publish_run_end(t_ns, values, level=2 if fault else 0, message=fault)
        self.get_logger().info(f"run ended ({ended_by}) after {self.k} periods, "
                               f"t = {t_ns * 1e-9:.6g} s simulated")
        self.mark_ended()
        if "recorder" not in self.roles:
            self.done = True

    def watchdog(self) -> None:
        if self.running and self.waiting_since is not None:
            waited = time.monotonic() - self.waiting_since
            if waited > 1.0 and not self._wait_logged:
                self._wait_logged = True
                self.get_logger().warning(
                    f"waiting for the recorder: more than {self.max_lag} periods behind "
                    f"for {waited:.1f} s (back-pressure)")
            if waited > self.command_timeout:
                self.get_logger().error(
                    f"recorder more than {self.max_lag} periods behind for "
                    f"{self.command_timeout} s (watchdog)")
                self.waiting_since = None
                self.watchdog_reason = f"recorder more than {self.max_lag} periods behind"
                self.stage.trip("watchdog")
                self.publish_period()
            return
        if self.running and time.monotonic() - self.last_period_wall > self.command_timeout:
            who = self.describe(self.commander)
            wrong = sum(self.wrong_stamps.values())
            if wrong:
                who += (f", which sent {wrong} command{'s' * (wrong != 1)} with wrong stamps "
                        f"(the last {self.last_wrong} ns)")
            self.get_logger().error(f"command for t={self.stage.t_ns + self.T_s_ns} ns missing "
                                    f"after {self.command_timeout} s (watchdog) from {who}")
            self.command_missing(f"command missing from {who}")

    def command_missing(self, reason: str) -> None:
        """The command of the period in progress will not come: the inverter held u[k] over
        [t_k, t_k+1), the safe state starts at t_k+1 (a watchdog fault)."""
        self.watchdog_reason = reason
        self.stage.command(None)
        self.k += 1
        self.stage.trip("watchdog")
        self.publish_period()

    def on_run_end(self, role: str) -> None:
        if role == "recorder":
            self.done = True
        else:
            self.handshake_failed(role)


def main(args=None) -> None:
    node_main([PlantNode], args)


if __name__ == "__main__":
    main()
