"""Benchmark: lockstep periods per second of the in-process stepper, the single-process graph and
the multi-process graph, for the demo scenario at 16 kHz (``make bench``), and with
``--controllers`` the compute time of each control law's controller step, with ``--sweeps`` the
throughput of ``drive-ros sweep`` (:func:`sweep_bench`), with ``--mechanisms`` the cost per period
of the bench-mechanism options against their base scenarios (:func:`mechanism_bench`), with
``--plants`` the compute time of one plant step (:data:`PLANT_CASES`).

Each mode runs ``--repeat`` times; the report gives medians and the ratios to the in-process
stepper, the machine, and writes ``out/benchmark/benchmark.json``. Loop rates exclude process
start-up and DDS discovery (the plant times its loop from period 0 to the end). Benchmarks, not
timed tests: these machines are shared and swing ±30 %.

Controller step (``--controllers``): each case of :data:`CONTROLLER_CASES` runs ``--periods``
periods in a fresh process (the in-process stepper, no bag), which returns the wall time of every
controller-stage call (``ControllerStage.compute_ns``: transforms, references and the law) and, for
the IM efficiency optimizer, of every ``EfficiencyOptimizer.step`` call; p50 and p99 per run,
medians over the repeats. A step during which the process was preempted (an involuntary context
switch) is flagged: the report also gives the p99 of the other steps and the preempted share.
``--baseline DIR`` runs every case also with the code of another checkout (``PYTHONPATH=DIR``,
e.g. the main branch), interleaved run by run, so that old and new meet the same load: on a
shared machine, compare the two columns of one run rather than runs of different times.

Plant step (``--plants``): the same for the plant stage's ``command`` call (the inverter stages
and one sampling period of the plant, ``PlantStage.command``) of each case of
:data:`PLANT_CASES`, one per integration path of the plants (:mod:`drive_ros.core.integrate`).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from drive_ros import paths
from drive_ros.bag.recording import WRITER_ENV

MODES = {"in-process": ["--in-process"], "single-process": ["--single-process"],
         "multi-process": []}
# Controller step per law: label -> (scenario, --set overrides)
CONTROLLER_CASES = {
    "pi": ("demo", ()),
    "deadbeat": ("fig4_10a_mixed_L_nominal", ()),
    "mpc daqp n=3": ("fig5_9d_mpc_daqp_n3", ()),
    "mpc seed_lp n=3": ("fig5_9f_mpc_seed_lp_n3", ()),
    "mpc osqp n=3": ("fig5_9d_mpc_daqp_n3", ("controller.mpc.solver=osqp",)),
    "synrm deadbeat": ("fig4_15c_synrm_mtpa_0rpm", ()),
    "im deadbeat": ("fig4_16c_im_mixed_torque_step_0rpm", ()),
    "im pi": ("fig4_17a_im_pi_1500rpm_harmonics", ()),
    "im optimizer dynamic": ("fig6_5a_im_dynamic_torque_step_1_0Nm", ()),
    "fcs": ("figE_2_fcs_runup_24A_q1_0", ()),
}
# Plant step per integration path: label -> (scenario, --set overrides)
PLANT_CASES = {
    "pmsm exact zoh + rk4 on the ramp": ("demo", ()),
    "pmsm rk4 (inertia)": ("speed_step_pi", ()),
    "pmsm exact, carrier pwm": ("fig2_8a_pi_nominal_carrier_pwm", ()),
    "saturated pmsm rk4 (fcs)": ("figE_2_fcs_runup_24A_q1_0", ()),
    "synrm rk4": ("fig4_15c_synrm_mtpa_0rpm", ()),
    "im rk4 (harmonics)": ("fig4_17a_im_pi_1500rpm_harmonics", ()),
    "im exprb32 (iron loss)": ("fig4_16a_im_conv_torque_step_0rpm_iron_loss", ()),
}

# Run in a fresh process: only APIs that older checkouts have too (the --baseline code). The
# drive_ros package is imported before numpy, as in every process of the bench. Each period also
# records whether the thread was preempted (an involuntary context switch) during the controller
# step; the counter is read outside the timed region. The plant stage's command call is timed too.
_STEP_TIMES = """
import json, resource, sys, time
from drive_ros.core import scenario, stepper
import yaml
path, periods, *sets = sys.argv[1:]
T_s = yaml.safe_load(scenario.dump(scenario.load(path, sets)))["T_s"]  # a dict or a model
sc = scenario.load(path, [*sets, f"duration={int(periods) * T_s!r}"])
bench = stepper.Bench(sc)
ctl, opt, preempted, opt_ns = bench.controller, bench.controller.optimizer, [], []
plant_ns, plant_preempted = [], []

def switches():
    return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw

def timed_stage(*a, stage=ctl.step):
    n0 = switches()
    out = stage(*a)
    preempted.append(switches() > n0)
    return out

def timed_optimizer(*a, step=opt.step if opt else None, **kw):
    t0 = time.perf_counter_ns()
    out = step(*a, **kw)
    opt_ns.append(time.perf_counter_ns() - t0)
    return out

def timed_plant(*a, stage=bench.plant.command):
    n0 = switches()
    t0 = time.perf_counter_ns()
    out = stage(*a)
    plant_ns.append(time.perf_counter_ns() - t0)
    plant_preempted.append(switches() > n0)
    return out

ctl.step = timed_stage
bench.plant.command = timed_plant
if opt is not None:
    opt.step = timed_optimizer
for _ in range(stepper.n_periods(sc)):
    bench.step()
print(json.dumps({"controller": list(ctl.compute_ns), "optimizer": opt_ns,
                  "preempted": preempted, "plant": plant_ns, "plant_preempted": plant_preempted}))
"""


def _stats(ns, preempted) -> dict:
    us = np.asarray(ns) / 1e3
    quiet = us[~preempted]
    return {"p50_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "p99_unpreempted_us": float(np.percentile(quiet, 99)) if quiet.size else None,
            "preempted_fraction": float(preempted.mean())}


def step_times(code: Path, name: str, sets, periods: int, work: Path,
               parts=("controller", "optimizer")) -> dict:
    """Step statistics (µs) of one fresh run of the scenario ``name`` with the code of the
    checkout ``code``: ``{part: ...}`` for the ``parts`` among ``"controller"``, ``"optimizer"``
    (only for the IM efficiency optimizer) and ``"plant"``, each p50, p99, p99 of the steps
    without preemption and the fraction of preempted steps."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(code), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.run([sys.executable, "-c", _STEP_TIMES, str(paths.scenario(name)),
                           str(periods), *sets], capture_output=True, text=True, env=env,
                          cwd=work, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{name} ({code}) failed:\n{proc.stderr[-2000:]}")
    r = json.loads(proc.stdout)
    masks = {"controller": "preempted", "optimizer": "preempted", "plant": "plant_preempted"}
    return {part: _stats(r[part], np.asarray(r[masks[part]], dtype=bool)) for part in parts
            if r[part]}


def controller_bench(repeat: int, periods: int, baseline: Path | None, work: Path,
                     cases=CONTROLLER_CASES, parts=("controller", "optimizer")) -> dict:
    """Every case of ``cases`` (default CONTROLLER_CASES; PLANT_CASES with ``parts=("plant",)``)
    ``repeat`` times (with ``baseline``: alternating with the baseline code, case by case);
    medians of p50 and p99 over the runs and p99/p50."""
    codes = {"new": Path(__file__).resolve().parents[1]}
    if baseline is not None:
        codes["old"] = baseline.resolve()
    runs = {label: {k: [] for k in codes} for label in cases}
    for _ in range(repeat):
        for label, (name, sets) in cases.items():
            for k, code in codes.items():
                runs[label][k].append(step_times(code, name, sets, periods, work, parts))
    report = {}
    for label, (name, sets) in cases.items():
        entry = {"scenario": name, "set": list(sets)}
        for k, rs in runs[label].items():
            entry[k] = {part: {q: statistics.median(r[part][q] for r in rs) for q in rs[0][part]
                               if all(r[part][q] is not None for r in rs)} for part in rs[0]}
            for v in entry[k].values():
                v["p99_over_p50"] = v["p99_us"] / v["p50_us"]
        report[label] = entry
        for part in entry["new"]:
            line = f"{label + (' (optimizer alone)' if part == 'optimizer' else ''):38s}"
            for k in codes:
                v = entry[k][part]
                line += (f" {k}: p50 {v['p50_us']:6.1f} p99 {v['p99_us']:7.1f} µs "
                         f"(x{v['p99_over_p50']:.1f}; unpreempted p99 "
                         f"{v.get('p99_unpreempted_us', float('nan')):6.1f}, preempted "
                         f"{100 * v['preempted_fraction']:.1f} %)")
            print(line, file=sys.stderr)
    return report


# -- bag path: in-process with and without the bag, per chunk compression (issue 12, item 2) -------

# Run in a fresh process with the code of a checkout (only APIs that older checkouts have too):
# the in-process stepper alone ("off") or with its bag (DRIVE_ROS_BAG_COMPRESSION picks the
# compression where the code has it), timed from the start of the run to the closed bag.
_BAG_RUN = """
import json, sys, tempfile, time
from pathlib import Path
import yaml
from drive_ros import launcher
from drive_ros.core import scenario, stepper
path, duration, bag = sys.argv[1:]
sc = scenario.load(path, [f"duration={duration}"])
with tempfile.TemporaryDirectory() as tmp:
    t0 = time.perf_counter()
    if bag == "off":
        bench = stepper.run(sc)
    else:
        bench = launcher.run_in_process(sc, Path(tmp) / "bag")
    wall = time.perf_counter() - t0
    out = {"wall_s": wall, "periods": bench.k}
    if bag != "off":
        meta = yaml.safe_load((Path(tmp) / "bag" / "metadata.yaml").read_text())
        out["messages"] = meta["rosbag2_bagfile_information"]["message_count"]
        out["bag_bytes"] = sum(f.stat().st_size for f in (Path(tmp) / "bag").iterdir())
print(json.dumps(out))
"""
# no bag, then the chunk compressions (the bag path in a child process for runs of 0.25 s and
# more, drive_ros.bag.recording.ChildRecording), then zstd in the loop's own process
BAG_VARIANTS = ("off", "none", "zstd", "lz4", "zstd-inline")


def _code_env(code: Path, extra: dict | None = None) -> dict:
    """The environment of a process that runs the code of the checkout ``code``."""
    return {**os.environ, **(extra or {}), "PYTHONPATH": os.pathsep.join(
        [str(code), *filter(None, [os.environ.get("PYTHONPATH")])])}


def bag_run(code: Path, scenario: Path, duration: float, variant: str, work: Path) -> dict:
    """One fresh in-process run of ``variant`` (``BAG_VARIANTS``) with the code of ``code``."""
    compression, _, writer = variant.partition("-")
    env = _code_env(code, ({} if variant == "off" else {"DRIVE_ROS_BAG_COMPRESSION": compression})
                    | ({"DRIVE_ROS_BAG_WRITER": writer} if writer else {}))
    proc = subprocess.run([sys.executable, "-c", _BAG_RUN, str(scenario), repr(duration),
                           variant], capture_output=True, text=True, env=env, cwd=work,
                          timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"bag run {variant} ({code}) failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout)


def bag_bench(repeat: int, duration: float, scenario: Path, baseline: Path | None,
              work: Path) -> dict:
    """In-process periods/s without and with the bag for each chunk compression, interleaved
    run by run with the ``baseline`` checkout's (a checkout without chunk compression writes
    ``none`` for every variant). Per variant: medians of periods/s, ratio to no bag, the bag's
    cost per message ((wall with bag − wall without) / messages, whole path: encoding, sorting,
    MCAP records, compression, the summary's columns, opening and closing), MB per simulated
    second."""
    codes = {"new": Path(__file__).resolve().parents[1]}
    if baseline is not None:
        codes["old"] = baseline.resolve()
    runs: dict[tuple[str, str], list[dict]] = {}
    for _ in range(repeat):
        for k, code in codes.items():
            for variant in BAG_VARIANTS:
                runs.setdefault((k, variant), []).append(
                    bag_run(code, scenario, duration, variant, work))
    report = {}
    for k in codes:
        off = statistics.median(r["wall_s"] for r in runs[(k, "off")])
        for variant in BAG_VARIANTS:
            rs = runs.get((k, variant))
            if rs is None:
                continue
            wall = statistics.median(r["wall_s"] for r in rs)
            entry = {"periods_per_second": statistics.median(r["periods"] / r["wall_s"]
                                                             for r in rs),
                     "runs_wall_s": [r["wall_s"] for r in rs], "ratio_to_no_bag": off / wall}
            if variant != "off":
                msgs = rs[0]["messages"]
                entry.update({"messages": msgs, "us_per_message": (wall - off) / msgs * 1e6,
                              "MB_per_simulated_s": rs[0]["bag_bytes"] / duration / 1e6})
            report[f"{k} {variant}"] = entry
            line = (f"in-process {k:3s} bag {variant:4s} {entry['periods_per_second']:7.0f} "
                    f"periods/s, x{entry['ratio_to_no_bag']:.2f} of no bag")
            if variant != "off":
                line += (f", {entry['us_per_message']:.2f} µs per message, "
                         f"{entry['MB_per_simulated_s']:.2f} MB per simulated s")
            print(line, file=sys.stderr)
    return report


def cli_peak_rss(code: Path, scenario: Path, duration: float, work: Path) -> dict:
    """Peak RSS (MB) and wall time (s) of one ``drive-ros run --in-process`` with the code of
    ``code`` (a fresh process: start-up, run, summary)."""
    out = work / f"rss-{len(list(work.iterdir()))}"
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "drive_ros.cli", "run", str(scenario), "--out",
                             str(out), "--set", f"duration={duration}", "--in-process"],
                            env=_code_env(code), cwd=work, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.monotonic() - t0
    stderr = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"drive-ros run ({code}) failed:\n{stderr[-2000:]}")
    return {"peak_rss_MB": usage.ru_maxrss / 1024, "wall_s": wall}


def rss_bench(repeat: int, scenario: Path, baseline: Path | None, work: Path,
              durations=(0.5, 5.0)) -> dict:
    """Peak RSS and wall time of ``drive-ros run --in-process`` for each of ``durations``
    (simulated s), medians over ``repeat`` runs, and the RSS ratio of the longest to the
    shortest (issue 12, item 3: at most 1.2)."""
    codes = {"new": Path(__file__).resolve().parents[1]}
    if baseline is not None:
        codes["old"] = baseline.resolve()
    report = {}
    for k, code in codes.items():
        entry = {}
        for d in durations:
            rs = [cli_peak_rss(code, scenario, d, work) for _ in range(repeat)]
            entry[f"{d:g} s"] = {q: statistics.median(r[q] for r in rs) for q in rs[0]}
        first, last = entry[f"{durations[0]:g} s"], entry[f"{durations[-1]:g} s"]
        entry["rss_ratio"] = last["peak_rss_MB"] / first["peak_rss_MB"]
        report[k] = entry
        print(f"drive-ros run --in-process ({k}): " + ", ".join(
            f"{d:g} s: {entry[f'{d:g} s']['peak_rss_MB']:.0f} MB, "
            f"{entry[f'{d:g} s']['wall_s']:.2f} s" for d in durations)
            + f"; RSS ratio {entry['rss_ratio']:.2f}", file=sys.stderr)
    return report


# -- the bare lockstep chain: the graph's reference (issue 12, item 5) -----------------------------

BARE_ROLES = ("plant", "current_sensor", "controller", "recorder")
BARE_READY_TIMEOUT = 120.0  # s of wall time for discovery before the chain gives up


def bare_chain(roles: list[str], scenario: Path, periods: int) -> dict | None:
    """Run ``roles`` of the bare lockstep chain in this process; the plant's loop rate.

    The chain has the graph's data topics (names, types, the canonical CDR sizes of
    ``drive_ros.bag.cdr.encode``, QoS ``DATA_QOS``), ``/clock`` published by the plant each
    period, ``use_sim_time`` on every node (rclpy's four ``/clock`` subscriptions), the
    recorder's raw subscriptions to every data topic and its progress topic (back-pressure as
    the plant has it), the same executor (one ``EventsExecutor`` per process, ``spin_once``):
    what rclpy and DDS cost. It has nothing else: no physics, no control law, no bag, no
    participant checks, no timers, no parameters. The plant publishes period k with stamp t_k
    and waits for the command stamped t_k+1; the current sensor answers once both of its
    inputs of a stamp arrived, the controller likewise. Returns ``{"periods_per_second": ...}``
    from the process with the plant (None in the others), timed from period 0 to the last
    command, as the plant node times its loop.
    """
    import rclpy
    import rclpy.experimental
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_msgs.msg import String

    from drive_ros.bag.cdr import encode, stamp_ns
    from drive_ros.bag.recording import recording_bounds
    from drive_ros.core import scenario as scenario_mod
    from drive_ros.core.bench import period_ns
    from drive_ros.core.topics import graph_roles
    from drive_ros.core.topics import topic_table as table
    from drive_ros.nodes.base import PROGRESS_QOS, PROGRESS_TOPIC
    from drive_ros.nodes.messages import CONTROL_QOS, DATA_QOS, MSG_TYPES, REF_QOS, stamp

    sc = scenario_mod.load(scenario, [])
    all_roles = graph_roles(sc)
    if set(all_roles) != set(BARE_ROLES):
        raise ValueError(f"the bare chain has the roles {BARE_ROLES}, the scenario {all_roles}")
    T = period_ns(sc)
    topics = [t for t in table(sc) if t.publisher != "external"]
    loop = [t for t in topics if t.rate == "T_s"]
    command = next(t.name for t in loop if "plant" in t.subscribers)
    bounds = recording_bounds(T)
    subscribers = {t.name: sum(r in t.subscribers for r in all_roles) + 1 for t in topics}

    class BareNode(Node):
        def __init__(self, role: str):
            super().__init__(f"bare_{role}", parameter_overrides=[
                Parameter("use_sim_time", value=True)])
            self.role, self.done, self.ready_sent = role, False, False
            self.outputs = {t.name: (self.create_publisher(MSG_TYPES[t.kind], t.name, DATA_QOS),
                                     t) for t in loop if t.publisher == role}
            self.quiet = [self.create_publisher(MSG_TYPES[t.kind], t.name, DATA_QOS)
                          for t in topics if t.publisher == role and t not in loop]  # fault
            self.expected = {name: subscribers[name] for name in self.outputs}
            self.inputs = [t.name for t in loop if role in t.subscribers]
            self.seen = dict.fromkeys(self.inputs, -1)
            self.answered = -1
            for t in topics if role == "recorder" else [t for t in loop if t.name in self.inputs]:
                self.create_subscription(MSG_TYPES[t.kind], t.name,
                                         lambda data, n=t.name: self.on_data(n, data), DATA_QOS,
                                         raw=True)
            if role == "controller":  # the external reference, as the controller has it
                self.create_subscription(MSG_TYPES["scalar"], "torque_ref", lambda _m: None,
                                         REF_QOS, raw=True)
            self.control = self.create_publisher(String, "bare_control", CONTROL_QOS)
            self.create_subscription(String, "bare_control", self.on_control, CONTROL_QOS)
            self.ready: set[str] = set()
            if role == "plant":
                self.clock = self.create_publisher(ClockMsg, "/clock", DATA_QOS)
                self.expected["/clock"] = len(all_roles)
                self.create_subscription(ClockMsg, PROGRESS_TOPIC, self.on_progress,
                                         PROGRESS_QOS)
                self.k, self.t, self.recorded, self.waiting = 0, 0, -1, False
                self.t0 = self.t1 = None
            if role == "recorder":
                self.progress = self.create_publisher(ClockMsg, PROGRESS_TOPIC, PROGRESS_QOS)
                self.expected[PROGRESS_TOPIC] = 1
                self.count, self.per_period = 0, len(loop)

        def matched(self) -> bool:
            pubs = {n: p for n, (p, _) in self.outputs.items()}
            if self.role == "plant":
                pubs["/clock"] = self.clock
            if self.role == "recorder":
                pubs[PROGRESS_TOPIC] = self.progress
            return all(pubs[n].get_subscription_count() >= c for n, c in self.expected.items())

        def poll(self) -> None:
            """Before the run: say ready once matched; the plant starts when all are."""
            if self.ready_sent or not self.matched():
                return
            if self.role != "plant":
                self.ready_sent = True
                self.control.publish(String(data=f"ready {self.role}"))
            elif self.ready >= set(all_roles) - {"plant"}:
                self.ready_sent = True
                self.t0 = time.monotonic()
                self.publish_period()

        def on_control(self, msg) -> None:
            word, role = msg.data.split()
            if word == "ready":
                self.ready.add(role)
            elif word == "end" and self.role != "plant":
                self.done = True

        def publish(self, t_ns: int) -> None:
            for pub, t in self.outputs.values():
                stamp_t = t_ns + T if t.name == command else t_ns
                pub.publish(encode(t.kind, stamp_t, (0.0, 0.0, 0.0), t.frame))

        def publish_period(self) -> None:
            self.clock.publish(ClockMsg(clock=stamp(self.t)))
            self.publish(self.t)

        def on_data(self, name: str, data: bytes) -> None:
            if self.role == "recorder":
                self.count += 1
                if self.count % (self.per_period * bounds.progress_every) == 0:
                    self.progress.publish(ClockMsg(clock=stamp(stamp_ns(data))))
                return
            t = stamp_ns(data)
            if self.role == "plant":
                if t == self.t + T:
                    self.on_command()
                return
            self.seen[name] = t
            if t > self.answered and all(v == t for v in self.seen.values()):
                self.answered = t
                self.publish(t)

        def on_command(self) -> None:
            self.k += 1
            self.t += T
            if self.k >= periods:
                self.t1 = time.monotonic()
                self.control.publish(String(data="end plant"))
                self.done = True
            elif self.t - self.recorded > bounds.max_lag * T:
                self.waiting = True
            else:
                self.publish_period()

        def on_progress(self, msg) -> None:
            self.recorded = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
            if self.waiting and self.t - self.recorded <= bounds.max_lag * T:
                self.waiting = False
                self.publish_period()

    rclpy.init(args=[])
    try:
        nodes = [BareNode(r) for r in roles]
        executor = rclpy.experimental.EventsExecutor()
        for n in nodes:
            executor.add_node(n)
        t_start = time.monotonic()
        while not all(n.done for n in nodes):
            for n in nodes:
                n.poll()
            if time.monotonic() - t_start > BARE_READY_TIMEOUT and \
                    not all(n.ready_sent for n in nodes):
                raise RuntimeError(f"bare chain {roles}: not matched after "
                                   f"{BARE_READY_TIMEOUT} s")
            executor.spin_once(timeout_sec=0.05)
        plant = next((n for n in nodes if n.role == "plant"), None)
        if plant is not None:  # the other processes leave on the end message: let it go out
            end = time.monotonic() + 5.0
            while time.monotonic() < end and \
                    plant.control.get_subscription_count() > len(nodes):
                executor.spin_once(timeout_sec=0.05)
        for n in nodes:
            n.destroy_node()
    finally:
        rclpy.try_shutdown()
    if plant is None:
        return None
    return {"periods_per_second": periods / (plant.t1 - plant.t0)}


def run_bare_chain(single_process: bool, scenario: Path, periods: int) -> float:
    """Loop rate (periods/s) of the bare chain: its four roles in one process or in four, in a
    DDS domain of its own on this host (``drive_ros.launcher.graph_env``), as a graph runs."""
    from drive_ros.launcher import graph_env

    env, lease = graph_env()
    groups = [list(BARE_ROLES)] if single_process else [[r] for r in BARE_ROLES]
    keep = (lease.fd,) if lease is not None else ()
    try:
        procs = [subprocess.Popen([sys.executable, "-m", "drive_ros.benchmark", "--bare-chain",
                                   ",".join(g), "--periods", str(periods), "--scenario",
                                   str(scenario)], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, pass_fds=keep)
                 for g in groups]
        outs = [p.communicate(timeout=3600) for p in procs]
    finally:
        if lease is not None:
            lease.release()
    for p, (out, err) in zip(procs, outs):
        if p.returncode != 0:
            raise RuntimeError(f"bare chain failed ({p.args}):\n{err[-2000:]}")
    return next(json.loads(out)["periods_per_second"] for out, _ in outs if out.strip())


SPIN_CALLS = ("spin_once", "spin_until_future_complete")  # what runs callbacks, in pstats


def _profile_counts(prof: Path) -> dict:
    """Totals of one cProfile dump of a graph or bare-chain process: Python function calls,
    callbacks run by the executor (the bench's, and rclpy's ``/clock`` callback), messages
    constructed (``msg/_*.py`` ``__init__``), publish calls, own time per function (s)."""
    import pstats

    stats = pstats.Stats(str(prof)).stats
    out = {"calls": 0, "events": {}, "messages": 0, "publish": 0, "own_s": {}, "ncalls": {}}
    for (file, line, name), (_, calls, own, _, callers) in stats.items():
        out["calls"] += calls
        where = f"{Path(file).name}:{line}({name})" if line else name
        out["own_s"][where] = own
        out["ncalls"][where] = calls
        from_executor = sum(c[1] for (_, _, caller), c in callers.items()
                            if any(s in caller for s in SPIN_CALLS))
        if from_executor and ("drive_ros" in file or name == "clock_callback"):
            out["events"][where] = from_executor  # a callback (not rclpy's own helpers)
        if name == "__init__" and "/msg/_" in file:
            out["messages"] += calls
        if name.startswith("<built-in method rclpy._rclpy_pybind11.publish"):
            out["publish"] += calls  # publish and publish_raw
    return out


def _per_period(long: dict, short: dict, periods: int) -> dict:
    """Per-period figures of a process: (long run - short run) / the periods between them."""
    def diff(a, b):
        return {k: (a.get(k, 0) - b.get(k, 0)) / periods for k in a}
    own = diff(long["own_s"], short["own_s"])
    return {"python_calls": (long["calls"] - short["calls"]) / periods,
            "executor_events": round(sum(diff(long["events"], short["events"]).values()), 2),
            "events": {k: round(v, 2) for k, v in diff(long["events"], short["events"]).items()
                       if abs(v) >= 0.01},
            "messages_constructed": (long["messages"] - short["messages"]) / periods,
            "publish_calls": (long["publish"] - short["publish"]) / periods,
            "own_us": {k: round(v * 1e6, 2) for k, v in
                       sorted(own.items(), key=lambda kv: -kv[1])[:12]},
            "calls_of": {k: round(v, 2) for k, v in
                         sorted(diff(long["ncalls"], short["ncalls"]).items(),
                                key=lambda kv: -kv[1])[:25]}}


def graph_profile(scenario: Path, durations: tuple[float, float], work: Path) -> dict:
    """cProfile of every process of the single- and the multi-process graph and of the bare
    chain (``DRIVE_ROS_PROFILE_DIR``), each at two durations; per period and process the
    difference of the two: Python calls, executor events by callback, messages constructed,
    publish calls, own µs of the top functions (inflated by cProfile: read the shares)."""
    from drive_ros.core import scenario as scenario_mod
    from drive_ros.core.bench import n_periods
    from drive_ros.nodes.base import PROFILE_ENV

    periods = [n_periods(scenario_mod.load(scenario, [f"duration={d}"])) for d in durations]
    report = {}
    for mode in ("single-process", "multi-process", "bare single-process",
                 "bare multi-process"):
        dumps = []
        for d, k in zip(durations, periods):
            target = work / f"prof-{mode.replace(' ', '-')}-{k}"
            target.mkdir(parents=True)
            os.environ[PROFILE_ENV] = str(target)
            try:
                if mode.startswith("bare"):
                    run_bare_chain(mode.endswith("single-process"), scenario, k)
                else:
                    run_once(mode, scenario, d, work)
            finally:
                del os.environ[PROFILE_ENV]
            dumps.append({f.name.split("-")[0]: _profile_counts(f)
                          for f in sorted(target.glob("*.prof"))})
        short, long = dumps
        report[mode] = {proc: _per_period(long[proc], short[proc], periods[1] - periods[0])
                        for proc in long}
        for proc, r in report[mode].items():
            print(f"{mode} {proc}: {r['python_calls']:.0f} Python calls, "
                  f"{r['executor_events']:.1f} executor events ({r['events']}), "
                  f"{r['messages_constructed']:.1f} messages constructed, "
                  f"{r['publish_calls']:.1f} publish calls per period", file=sys.stderr)
    return report


SWEEP_POINTS = 16  # points of the sweep benchmark (a grid over L̂_q/L_q)


# (variant, base, simulated s): the bench-mechanism options of README "What is not reproduced"
MECHANISM_CASES = (
    ("fig4_4_conv_2000rpm_harmonics_carrier_pwm", "fig4_4_conv_2000rpm_harmonics", 0.02),
    ("fig4_4_conv_2000rpm_harmonics_dead_time", "fig4_4_conv_2000rpm_harmonics", 0.02),
    ("fig2_8a_pi_nominal_meas_filter", "fig2_8a_pi_nominal", 0.02),
    ("fig4_16a_im_conv_torque_step_0rpm_leakage_sat", "fig4_16a_im_conv_torque_step_0rpm", 0.02),
    ("fig6_5a_im_dynamic_torque_step_1_0Nm_iron_loss", "fig6_5a_im_dynamic_torque_step_1_0Nm",
     0.06),
)


def mechanism_bench(repeat: int) -> dict:
    """µs per period (in-process stepper, no bag, medians of ``repeat`` runs in this process) of
    each variant of :data:`MECHANISM_CASES` and its base, and their ratio."""
    from drive_ros.core import scenario as scenario_mod
    from drive_ros.core.bench import n_periods
    from drive_ros.core.stepper import run

    def cost(name: str, duration: float) -> float:
        sc = scenario_mod.load(paths.scenario(name), [f"duration={duration}"])
        walls = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            run(sc)
            walls.append(time.perf_counter() - t0)
        return statistics.median(walls) / n_periods(sc) * 1e6

    out = {}
    for variant, base, duration in MECHANISM_CASES:
        v, b = cost(variant, duration), cost(base, duration)
        out[variant] = {"base": base, "us_per_period": v, "base_us_per_period": b,
                        "ratio_to_base": v / b}
        print(f"{variant:50s} {v:8.1f} µs/period, base {b:7.1f}: x{v / b:.2f}", file=sys.stderr)
    return out


def sweep_bench(repeat: int, duration: float, jobs: tuple[int, ...], work: Path) -> dict:
    """Sweep throughput: :data:`SWEEP_POINTS` points of the demo scenario (``duration`` s
    each, no bags, CSV stream) on an embedded local cluster of each of ``jobs`` workers,
    ``repeat`` times each, interleaved. Points/s from the first task submitted to the last row
    stored (cluster start-up apart, reported as ``start_s``), and the median time of a point
    in its worker (it grows when the workers meet other load); medians, and each rate over that
    of the first ``jobs``."""
    from drive_ros import sweep

    values = [0.5 + 0.1 * k for k in range(SWEEP_POINTS)]
    study = sweep.Study(paths.scenario("demo"), [f"duration={duration!r}"],
                        [("controller.scale.L_q", values)])
    runs = {j: [] for j in jobs}
    for r in range(repeat):
        for j in jobs:
            rec = sweep.run_study(study, work / f"sweep-j{j}-{r}", jobs=j, fmt="csv")
            assert rec["counts"]["ok"] == SWEEP_POINTS, rec["counts"]
            runs[j].append({"points_per_second": rec["timing"]["points_per_second"],
                            "run_s": rec["timing"]["run_s"],
                            "start_s": rec["engine"]["start_s"],
                            "point_s_median": statistics.median(r["seconds"]
                                                                for r in rec["rows"])})
    report = {"points": SWEEP_POINTS, "simulated_s_per_point": duration, "jobs": {}}
    for j, rs in runs.items():
        rate = statistics.median(x["points_per_second"] for x in rs)
        report["jobs"][str(j)] = {"median_points_per_second": rate, "runs": rs,
                                  "median_start_s": statistics.median(x["start_s"] for x in rs),
                                  "median_point_s": statistics.median(x["point_s_median"]
                                                                      for x in rs)}
    first = report["jobs"][str(jobs[0])]["median_points_per_second"]
    for j, v in report["jobs"].items():
        v["speedup"] = v["median_points_per_second"] / first
        rates = ", ".join(f"{x['points_per_second']:.2f}" for x in v["runs"])
        print(f"sweep --jobs {j:2s} {v['median_points_per_second']:6.2f} points/s (runs: "
              f"{rates}), "
              f"x{v['speedup']:.2f}; a point takes {v['median_point_s']:.3f} s in its worker; "
              f"cluster start {v['median_start_s']:.1f} s", file=sys.stderr)
    return report


def machine() -> dict:
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "rclpy": metadata.version("ros-rclpy"), "numpy": metadata.version("numpy"),
            "platform": platform.platform()}


def run_once(mode: str, scenario: Path, duration: float | None, work: Path,
             real_time_factor: float = 0.0) -> dict:
    out = work / f"{mode}-{len(list(work.iterdir()))}"
    cmd = [sys.executable, "-m", "drive_ros.cli", "run", str(scenario), "--out", str(out),
           *(["--set", f"duration={duration}"] if duration else []), *MODES[mode],
           "--real-time-factor", repr(real_time_factor)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{mode} run failed:\n{proc.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    return {"loop_periods_per_second": s["loop_periods_per_second"],
            "wall_time_s": s["wall_time_s"],
            "controller_median_us": s["controller_compute_time"].get("median_us"),
            "achieved_real_time_factor": s["pacing"]["achieved_real_time_factor"]}


SUSTAINED = 0.98  # a factor R is sustained when the run reaches at least this share of it
CANDIDATES = (1.0, 0.9, 0.8, 0.7, 0.5)  # R tried, as shares of the unpaced run's factor


def pacing_bench(repeat: int, scenario: Path, duration: float, work: Path) -> dict:
    """The largest real-time factor each mode sustains: the unpaced runs' factor (median of
    ``repeat``), then R = that times each of ``CANDIDATES`` (3 significant digits), largest
    first, ``repeat`` paced runs each, until the median reached is ``SUSTAINED`` of R."""
    out = {}
    for mode in MODES:
        free = [run_once(mode, scenario, duration, work)["achieved_real_time_factor"]
                for _ in range(repeat)]
        tried = {}
        for share in CANDIDATES:
            r = float(f"{statistics.median(free) * share:.3g}")
            got = [run_once(mode, scenario, duration, work, r)["achieved_real_time_factor"]
                   for _ in range(repeat)]
            tried[repr(r)] = got
            if statistics.median(got) >= SUSTAINED * r:
                break
        sustained = [float(r) for r, got in tried.items()
                     if statistics.median(got) >= SUSTAINED * float(r)]
        out[mode] = {"unpaced": free, "paced": tried,
                     "largest_sustained": max(sustained, default=None)}
        print(f"{mode:15s} unpaced {statistics.median(free):.4g}; largest sustained R "
              f"{out[mode]['largest_sustained']} (tried {tried})", file=sys.stderr)
    return out


# Stage by stage breakdown of one in-process period with its bag (``--profile``): the wrapped
# methods and the label of their inclusive time; a label "a/b" is a part of "a".
PROFILE_PARTS = (
    ("plant.outputs", "plant", "outputs"), ("plant.outputs/analog", "plant.plant", "analog"),
    ("sensor.measure", "sensor", "measure"), ("speed.step", "speed", "step"),
    ("controller.step", "controller", "step"),
    ("controller.step/references", "controller.refs", "values"),
    ("controller.step/law", "controller.law", "step"),
    ("controller.step/law records", "controller.law", "records"),
    ("plant.command", "plant", "command"),
    ("recording.add_records", "recording", "add_records"),
    ("recording.add_records/advance", "recording", "advance"),
    ("recording.add_records/advance/columns", "recording", "_columns"),
    ("recording.add_records/advance/writer", "recording.writer", "write_columns"),
    ("recording.add_records/advance/summary", "recording", "_collect_columns"),
    ("recording.add_records/advance/chunk", "recording.writer", "end_chunk"),
)


def profile_breakdown(scenario: Path, duration: float, work: Path) -> dict:
    """µs per period of each part of ``PROFILE_PARTS`` in one in-process run with its bag (as
    ``drive-ros run --in-process`` writes it), timed with ``time.perf_counter_ns`` around each
    call (about 0.1 µs of timing per wrapped call is included). "bench.step, rest" is the
    stepper's own work (dicts of the records, list concatenation)."""
    from drive_ros import launcher
    from drive_ros.core import scenario as scenario_mod, stepper

    sc = scenario_mod.load(scenario, [f"duration={duration}"])
    totals = {label: 0 for label, _, _ in PROFILE_PARTS} | {"bench.step": 0}
    perf = time.perf_counter_ns

    def wrap(obj, name, label):
        fn = getattr(obj, name)

        def timed(*a, **kw):
            t0 = perf()
            out = fn(*a, **kw)
            totals[label] += perf() - t0
            return out
        setattr(obj, name, timed)

    def instrument(root: str, obj) -> None:
        for label, path, name in PROFILE_PARTS:
            head, *parts = path.split(".")
            if head == root:
                target = obj
                for part in parts:
                    target = getattr(target, part, None)
                if target is not None:
                    wrap(target, name, label)

    bench_init, open_rec = stepper.Bench.__init__, launcher.open_recording

    def init(self, *a, **kw):
        bench_init(self, *a, **kw)
        for root in ("plant", "sensor", "controller", "speed"):
            instrument(root, getattr(self, root))
        step = self.step

        def timed_step():
            t0 = perf()
            out = step()
            totals["bench.step"] += perf() - t0
            return out
        self.step = timed_step

    def opening(*a, **kw):
        recording = open_rec(*a, **kw)
        instrument("recording", recording)
        return recording

    stepper.Bench.__init__, launcher.open_recording = init, opening
    try:
        t0 = perf()
        bench = launcher.run_in_process(sc, work / "profile" / "bag")
        wall = perf() - t0
    finally:
        stepper.Bench.__init__, launcher.open_recording = bench_init, open_rec
    k = bench.k
    stages = ("plant.outputs", "sensor.measure", "speed.step", "controller.step", "plant.command")
    totals["bench.step, rest"] = totals["bench.step"] - sum(totals[s] for s in stages)
    totals["run, rest (loop, open, close, summary columns saved)"] = (
        wall - totals["bench.step"] - totals["recording.add_records"])
    rows = {label: {"us_per_period": ns / k / 1e3, "share": ns / wall}
            for label, ns in totals.items()}
    print(f"profile: {k} periods, {wall / k / 1e3:.1f} µs per period "
          f"({k / (wall / 1e9):.0f} periods/s)", file=sys.stderr)
    print("| part | µs per period | share of the run |\n|---|---|---|", file=sys.stderr)
    for label, r in rows.items():
        print(f"| {label} | {r['us_per_period']:.2f} | {100 * r['share']:.1f} % |",
              file=sys.stderr)
    return {"periods": k, "wall_s": wall / 1e9, "parts": rows}


def profile_cprofile(scenario: Path, duration: float, work: Path, top: int = 25) -> str:
    """cProfile of one in-process run with its bag: the ``top`` functions by own time."""
    import cProfile
    import io
    import pstats

    from drive_ros import launcher
    from drive_ros.core import scenario as scenario_mod

    sc = scenario_mod.load(scenario, [f"duration={duration}"])
    prof = cProfile.Profile()
    prof.runcall(launcher.run_in_process, sc, work / "cprofile" / "bag")
    text = io.StringIO()
    pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(top)
    print(text.getvalue(), file=sys.stderr)
    return text.getvalue()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(paths.scenario("demo")))
    ap.add_argument("--duration", type=float, default=0.1, help="simulated s per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="out/benchmark")
    ap.add_argument("--controllers", action="store_true",
                    help="also: controller step time of each law (CONTROLLER_CASES, in-process "
                         "stepper, --periods periods each)")
    ap.add_argument("--plants", action="store_true",
                    help="also: plant step time of each integration path (PLANT_CASES, "
                         "in-process stepper, --periods periods each)")
    ap.add_argument("--periods", type=int, default=2000,
                    help="periods per controller or plant run (default 2000)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="with --controllers or --plants: also time the code of this checkout, "
                         "interleaved")
    ap.add_argument("--skip-modes", action="store_true",
                    help="no loop-rate runs (only the other parts asked for)")
    ap.add_argument("--bag-duration", type=float, default=1.0,
                    help="simulated s per in-process run with and without the bag (default 1)")
    ap.add_argument("--skip-bag", action="store_true",
                    help="no bag-path runs (in-process with/without bag, peak RSS)")
    ap.add_argument("--sweeps", action="store_true",
                    help=f"also: sweep throughput with --jobs 1 and 2 ({SWEEP_POINTS} points of "
                         "--sweep-duration s)")
    ap.add_argument("--sweep-duration", type=float, default=0.05,
                    help="simulated s per sweep point (default 0.05)")
    ap.add_argument("--mechanisms", action="store_true",
                    help="also: cost per period of the bench-mechanism options (MECHANISM_CASES)")
    ap.add_argument("--real-time", action="store_true",
                    help="also: the largest --real-time-factor each mode sustains "
                         "(pacing_bench, --duration s per run)")
    ap.add_argument("--profile", action="store_true",
                    help="only: the µs per period of each stage of one in-process run with its "
                         "bag (PROFILE_PARTS, --bag-duration s), then cProfile of another")
    ap.add_argument("--graph-profile", action="store_true",
                    help="only: cProfile of each process of the graphs and of the bare chain, "
                         "per period (graph_profile: runs of --duration and twice that)")
    ap.add_argument("--bare-chain", default=None, help=argparse.SUPPRESS)  # ROLE,ROLE,...
    a = ap.parse_args(argv)
    if a.bare_chain is not None:  # one process of the bare chain (run_bare_chain starts it)
        from drive_ros.nodes.base import profiled

        roles = a.bare_chain.split(",")
        out = profiled("+".join(roles), bare_chain, roles, Path(a.scenario), a.periods)
        if out is not None:
            print(json.dumps(out))
        return
    if a.graph_profile:
        with tempfile.TemporaryDirectory() as tmp:
            out = {"date": time.strftime("%Y-%m-%d %H:%M"), "load_average": os.getloadavg(),
                   "per_period": graph_profile(Path(a.scenario), (a.duration, 2 * a.duration),
                                               Path(tmp))}
        Path(a.out).mkdir(parents=True, exist_ok=True)
        (Path(a.out) / "graph_profile.json").write_text(json.dumps(out, indent=2))
        return
    if a.profile:
        os.environ[WRITER_ENV] = "inline"  # the bag path is timed in the loop's own process
        with tempfile.TemporaryDirectory() as tmp:
            out = {"date": time.strftime("%Y-%m-%d %H:%M"), "load_average": os.getloadavg(),
                   "breakdown": profile_breakdown(Path(a.scenario), a.bag_duration, Path(tmp)),
                   "cprofile": profile_cprofile(Path(a.scenario), a.bag_duration, Path(tmp))}
        Path(a.out).mkdir(parents=True, exist_ok=True)
        (Path(a.out) / "profile.json").write_text(json.dumps(out, indent=2))
        return
    results, controllers, plants, bag, rss, sweeps, mechanisms = {}, {}, {}, {}, {}, {}, {}
    pacing = {}
    load = {"start": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        if a.controllers:
            controllers = controller_bench(a.repeat, a.periods, a.baseline, Path(tmp))
        if a.plants:
            plants = controller_bench(a.repeat, a.periods, a.baseline, Path(tmp), PLANT_CASES,
                                      ("plant",))
        if a.mechanisms:
            mechanisms = mechanism_bench(a.repeat)
        if a.sweeps:
            sweeps = sweep_bench(a.repeat, a.sweep_duration, (1, 2), Path(tmp))
        if a.real_time:
            pacing = pacing_bench(a.repeat, Path(a.scenario), a.duration, Path(tmp))
        if not a.skip_bag:
            bag = bag_bench(a.repeat, a.bag_duration, Path(a.scenario), a.baseline, Path(tmp))
            rss = rss_bench(a.repeat, Path(a.scenario), a.baseline, Path(tmp))
        from drive_ros.core import scenario as scenario_mod
        from drive_ros.core.bench import n_periods

        periods = n_periods(scenario_mod.load(a.scenario, [f"duration={a.duration}"]))
        for mode in () if a.skip_modes else MODES:
            runs, bare = [], []
            for _ in range(a.repeat):  # the graph and its bare chain alternate
                runs.append(run_once(mode, Path(a.scenario), a.duration, Path(tmp)))
                if mode != "in-process":
                    bare.append(run_bare_chain(mode == "single-process", Path(a.scenario),
                                               periods))
            rates = [r["loop_periods_per_second"] for r in runs]
            results[mode] = {"median_periods_per_second": statistics.median(rates),
                             "runs_periods_per_second": rates,
                             "median_controller_us": statistics.median(
                                 r["controller_median_us"] for r in runs)}
            line = (f"{mode:15s} {results[mode]['median_periods_per_second']:9.0f} periods/s "
                    f"(runs: {', '.join(f'{r:.0f}' for r in rates)}), controller median "
                    f"{results[mode]['median_controller_us']:.1f} µs")
            if bare:
                results[mode]["bare_chain_periods_per_second"] = statistics.median(bare)
                results[mode]["bare_chain_runs"] = bare
                results[mode]["ratio_to_bare_chain"] = statistics.median(
                    r / b for r, b in zip(rates, bare))
                line += (f"; bare chain {statistics.median(bare):.0f} periods/s (runs: "
                         f"{', '.join(f'{b:.0f}' for b in bare)}): graph x"
                         f"{results[mode]['ratio_to_bare_chain']:.2f} of it")
            print(line, file=sys.stderr)
    load["end"] = os.getloadavg()
    base = results["in-process"]["median_periods_per_second"] if results else 1.0
    for r in results.values():
        r["ratio_to_in_process"] = r["median_periods_per_second"] / base
    T_s = 62.5e-6
    report = {"date": time.strftime("%Y-%m-%d %H:%M"), "scenario": a.scenario,
              "simulated_s_per_run": a.duration, "repeat": a.repeat, "T_s": T_s,
              "machine": machine(), "load_average_1_5_15min": load, "results": results,
              "real_time_factor_median": {m: r["median_periods_per_second"] * T_s
                                          for m, r in results.items()},
              "controllers_in_process": controllers, "plants_in_process": plants,
              "bag_in_process": bag, "bag_simulated_s_per_run": a.bag_duration,
              "cli_in_process_peak_rss": rss,
              "controller_periods_per_run": a.periods if a.controllers or a.plants else None,
              "baseline": str(a.baseline) if a.baseline else None, "sweeps": sweeps,
              "mechanisms_in_process": mechanisms, "real_time_factor_sustained": pacing}
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "benchmark.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
