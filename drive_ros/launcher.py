"""Starting a bench graph: node processes, DDS isolation, and the in-process alternative.

Every graph started here keeps DDS discovery on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE``
= ``LOCALHOST``) and runs in a ``ROS_DOMAIN_ID`` of its own, taken with a lock file in this
user's lease directory (:func:`lease_dir`) so that concurrent runs (parallel tests, sweeps) never
see each other. Both are left alone when the user has set them.

The launcher also supervises the node processes (README, "Faults and protection"): a node that
dies (SIGKILL, crash) is reported as a run fault (exit code 1). If the plant or the recorder died,
nothing can complete the run and the others are stopped at once (SIGTERM: the recorder closes its
bag); otherwise the plant's watchdog and the end handshake get ``command_timeout + end_timeout``
+ 10 s before the others are stopped. A node still alive 5 s after the recorder closed the bag
is killed (``EXIT_GRACE``). Wall-clock timeouts of the nodes can be set with
``DRIVE_ROS_COMMAND_TIMEOUT`` (plant watchdog, default 10 s) and ``DRIVE_ROS_END_TIMEOUT``
(recorder, default 10 s without progress).

A role a node of the user's own plays (``controller.external``) is not started; the launcher
prints what to start, in which domain, with the controller's parameters (:func:`external_hint`).
"""
from __future__ import annotations

import fcntl
import math
import os
import shlex
import signal
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from drive_ros.core.model import Scenario
from drive_ros import paths
from drive_ros.bag.reader import BagReader
from drive_ros.bag.recording import open_child_recording, open_recording
from drive_ros.core.bench import controller_params, n_periods, period_ns, voltage_limit
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.references import with_references
from drive_ros.core.scenario import quote
from drive_ros.core.stepper import run as run_stepper
from drive_ros.core.summary import STREAM_FILE, StreamSummary
from drive_ros.core.topics import bench_roles, external_roles, topic_table

DOMAIN_RANGE = range(1, 101)
TIMEOUT_ENV = {"command_timeout": "DRIVE_ROS_COMMAND_TIMEOUT",
               "end_timeout": "DRIVE_ROS_END_TIMEOUT"}
DEFAULT_TIMEOUTS = {"command_timeout": 10.0, "end_timeout": 10.0}
# s (wall): the bounds of the protection settings (watchdog, end drain), for the environment
# and the nodes' parameters alike. Below 1 s a loaded 2-core machine trips a healthy run; above
# 60 s a stalled drive goes unnoticed too long.
PROTECTION_RANGE = (1.0, 60.0)
STOP_GRACE = 10.0  # s after SIGTERM before a node that does not stop is killed
STOP_REPEAT = 3.0  # s after the launcher's own SIGTERM before the second one (stop at once)
# set for a node process: the pid of the process it must not outlive (its parent)
PARENT_ENV = "DRIVE_ROS_PARENT_PID"
EXIT_GRACE = 5.0  # s after the run ended (bag closed) before a node still alive is killed
SCENARIO_FILE = "scenario.yaml"  # the validated scenario, in the run and in the bag directory


def write_scenario(directory: Path, sc: Scenario) -> Path:
    """``directory/scenario.yaml``: the validated scenario, every default filled in (the one
    writer of the run directory's and of the bag directory's copy)."""
    path = Path(directory) / SCENARIO_FILE
    path.write_text(scenario_mod.dump(sc))
    return path


def references_from(sc: Scenario, bag_dir) -> Scenario:
    """``sc`` with the external references recorded in ``bag_dir`` (``torque_ref``, or
    ``speed_ref`` in speed control) as its profile (:func:`references.with_references`).
    ValueError (``BagError``) naming the bag if it has none or cannot be read."""
    topic = "speed_ref" if sc.speed_control.enabled else "torque_ref"
    with BagReader(bag_dir) as bag:
        sig = bag.signals(topic).get(topic)
    if sig is None:
        raise ValueError(f"bag {bag_dir} has no {topic} (the references a run received from "
                         f"outside): nothing to take references from")
    try:
        return with_references(sc, zip(sig["t"].tolist(), sig["data"].tolist()))
    except ValueError as exc:
        raise ValueError(f"references from {bag_dir}: {exc}") from None


class LeaseError(RuntimeError):
    """The lease directory cannot be trusted (another owner, or others may write it)."""


def lease_dir() -> Path:
    """The directory of this user's domain leases: ``$XDG_RUNTIME_DIR/drive_ros_domains`` when
    that is a private directory of ours, else ``<tmp>/drive_ros_domains-<uid>``; created with
    mode 0700. LeaseError naming it if it is not a real directory owned by us, or group or
    others may write it (then anyone could hold every lease)."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime and _private(runtime):
        path = Path(runtime) / "drive_ros_domains"
    else:
        path = Path(tempfile.gettempdir()) / f"drive_ros_domains-{os.getuid()}"
    try:
        path.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise LeaseError(f"lease directory {path}: cannot create it: {exc.strerror}") from None
    st = os.lstat(path)
    if not stat.S_ISDIR(st.st_mode):
        raise LeaseError(f"lease directory {path} is not a directory (a link or a file): "
                         f"remove it, or set ROS_DOMAIN_ID")
    if st.st_uid != os.getuid():
        raise LeaseError(f"lease directory {path} is owned by uid {st.st_uid}, not by this user "
                         f"(uid {os.getuid()}): remove it, or set ROS_DOMAIN_ID")
    if st.st_mode & 0o022:
        raise LeaseError(f"lease directory {path} has mode {stat.S_IMODE(st.st_mode):o}: others "
                         f"may write it (chmod 700 it, or set ROS_DOMAIN_ID)")
    return path


def _private(path: str) -> bool:
    """A directory of this user that nobody else may write."""
    try:
        st = os.stat(path)
    except OSError:
        return False
    return stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o022


class DomainLease:
    """An exclusive ROS_DOMAIN_ID among this user's runs on this machine, held while its lock
    file descriptor is open (in this process or in the node processes that inherit it)."""

    def __init__(self):
        self.fd = None
        self.domain = None
        lock_dir = lease_dir()
        start = os.getpid() % len(DOMAIN_RANGE)
        ids = list(DOMAIN_RANGE)
        for d in ids[start:] + ids[:start]:
            fd = os.open(lock_dir / f"{d}.lock", os.O_CREAT | os.O_RDWR | os.O_NOFOLLOW, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.fd, self.domain = fd, d
            return
        raise RuntimeError(f"no free ROS_DOMAIN_ID in 1..100 (all leased in {lock_dir})")

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


NETWORKS = ("host", "any")
HOST_PROFILE = "fastdds_host.xml"


def graph_env(domain_id: int | None = None, network: str = "host",
              lease: DomainLease | None = None) -> tuple[dict, DomainLease | None]:
    """Environment for the node processes and the lease that keeps its domain id (``lease``:
    one the caller took already, e.g. before it wrote anything).

    ``network`` ``host`` (default): DDS stays on this host — the Fast DDS profile
    ``config/fastdds_host.xml`` (shared memory and loopback UDP only) with discovery on the
    subnet, which then is the loopback interface. ``any``: the ROS 2 defaults (or what the
    environment says), for a graph spread over hosts. A ``FASTDDS_DEFAULT_PROFILES_FILE`` set by
    the user is respected in both cases.
    """
    env = dict(os.environ)
    if network == "host" and "FASTDDS_DEFAULT_PROFILES_FILE" not in env:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(paths.config_dir() / HOST_PROFILE)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST" if network == "host" else "SUBNET")
    env.setdefault("RCUTILS_CONSOLE_OUTPUT_FORMAT", "[{severity}] [{name}]: {message}")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    elif "ROS_DOMAIN_ID" not in env:
        lease = lease or DomainLease()
        env["ROS_DOMAIN_ID"] = str(lease.domain)
    return env, lease


def connect_hint(env: dict, network: str) -> str:
    """What a user exports to talk to the run (``ros2 topic pub``, ``ros2 topic echo``)."""
    reach = "this host only" if network == "host" else "as configured"
    return (f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (DDS: {reach}); to talk to the run: "
            f"export ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
def timeouts(env=None) -> dict[str, float]:
    """The nodes' wall-clock timeouts (s): defaults, or the DRIVE_ROS_*_TIMEOUT environment.

    ValueError naming the variable unless its value is a number in :data:`PROTECTION_RANGE`
    (the CLI checks this before it writes anything; the nodes refuse others too)."""
    env = os.environ if env is None else env
    out = dict(DEFAULT_TIMEOUTS)
    for key, var in TIMEOUT_ENV.items():
        text = env.get(var)
        if text:
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            low, high = PROTECTION_RANGE
            if not low <= value <= high:
                raise ValueError(f"{var} must be a number of seconds in [{low:g}, {high:g}], "
                                 f"got {quote(text)}")
            out[key] = value
    return out


def ros_args(scenario_file: Path, out_dir: Path, wait_for_publishers: int = 0,
             namespace: str | None = None, real_time_factor: float | None = None) -> list[str]:
    args = ["--ros-args", "-p", f"scenario_file:={scenario_file}", "-p", "use_sim_time:=true",
            "-p", f"bag_dir:={out_dir.resolve() / 'bag'}",
            "-p", f"report_file:={out_dir.resolve() / 'nodes.json'}",
            "-p", f"wait_for_publishers:={wait_for_publishers}"]
    if namespace:
        args += ["-r", f"__ns:=/{namespace.strip('/')}"]
    if real_time_factor:  # the plant paces the run
        args += ["-p", f"real_time_factor:={float(real_time_factor)!r}"]
    for key, var in TIMEOUT_ENV.items():
        if os.environ.get(var):
            args += ["-p", f"{key}:={timeouts()[key]}"]
    return args


def external_parameters(sc: Scenario) -> dict:
    """What an external controller needs to know, as ROS parameters: ``T_s`` (s), the
    controller's machine model (``n_p``, ``R_s`` Ω, ``L_d``/``L_q`` H, ``psi_pm`` Vs, with
    ``controller.params``/``scale``), ``u_max`` (V, the voltage circle the built-in controllers
    keep to), ``angle_advance`` (T_s) and the inverter's ``hold`` frame (``ab``/``dq``)."""
    c, p = sc.controller, controller_params(sc)
    u_max = c.u_max if c.u_max is not None else voltage_limit(sc).inscribed_radius
    return {"T_s": float(sc.T_s), "n_p": int(p.n_p), "R_s": float(p.R_s),
            "L_d": float(p.L_d), "L_q": float(p.L_q), "psi_pm": float(p.psi_pm),
            "u_max": float(u_max), "angle_advance": float(c.angle_advance),
            "hold": sc.inverter.hold}


def external_hint(sc: Scenario, env: dict, network: str = "host",
                  namespace: str | None = None) -> list[str]:
    """Lines that tell the user which node to start for each external role, and how."""
    if not external_roles(sc):
        return []
    table = topic_table(sc)
    reads = [t.name for t in table if "controller" in t.subscribers]
    writes = [t.name for t in table if t.publisher == "controller"]
    env_text = f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}" + (
        " ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" if network == "host" else "")
    script = shlex.quote(str(paths.example("external_controller.py")))
    args = " ".join(f"-p {k}:={v}" for k, v in external_parameters(sc).items())
    if namespace:
        args += f" -r __ns:=/{namespace.strip('/')}"
    return ["the controller is external: start your node in the run's domain within the "
            "ready timeout (60 s by default), e.g.",
            f"  {env_text} python {script} --ros-args {args}",
            f"  it subscribes {', '.join(reads)} and publishes {', '.join(writes)} (command "
            "stamped t_k+1), then registers on graph_ready (README, \"A controller node of "
            "your own\")"]


def node_commands(sc: Scenario, scenario_file: Path, out_dir: Path, single_process: bool,
                  wait_for_publishers: int = 0, namespace: str | None = None,
                  real_time_factor: float | None = None):
    """Command lines of the graph's processes (same interpreter as this one); the roles of
    the user's own nodes are not started."""
    args = ros_args(scenario_file, out_dir, wait_for_publishers, namespace, real_time_factor)
    roles = list(bench_roles(sc))
    if single_process:
        return [[sys.executable, "-m", "drive_ros.nodes.graph", *roles, *args]]
    return [[sys.executable, "-m", f"drive_ros.nodes.{role}", *args] for role in roles]


def run_graph(sc: Scenario, scenario_file: Path, out_dir: Path, single_process: bool = False,
              domain_id: int | None = None, log=sys.stderr, faults: list | None = None,
              wait_for_publishers: int = 0, namespace: str | None = None,
              network: str = "host", lease: DomainLease | None = None,
              real_time_factor: float | None = None) -> int:
    """Run the node processes to completion; forwards SIGINT/SIGTERM; returns the exit code.

    0: every node finished cleanly; 128 + n: interrupted by signal n; 2: a node rejected its
    configuration, or the domain lease directory is not safe (``lease_dir``); otherwise 1 (a
    node reported a fault, died, or had to be stopped). Process level faults (a node killed,
    stopped) are logged and appended to ``faults``. With ``wait_for_publishers`` N the run
    starts once N publishers of the external reference it reads (``torque_ref``, or
    ``speed_ref`` in speed control) have matched; ``real_time_factor``: the plant's pacing
    (``drive_ros.core.pacing``).

    The nodes hold the domain lease themselves (the lock file descriptor is inherited), so the
    domain stays taken until the last of them is gone, and they end when the launcher dies
    (``PARENT_ENV``: ``drive_ros.nodes.base.end_with_parent``).
    Afterwards the Fast DDS shared-memory files that no live process holds are removed.
    """
    try:
        env, lease = graph_env(domain_id, network, lease)
    except LeaseError as exc:
        print(f"drive-ros: error: {exc}", file=log, flush=True)
        return 2
    print(f"drive-ros: {connect_hint(env, network)}", file=log, flush=True)
    for line in external_hint(sc, env, network, namespace):
        print(f"drive-ros: {line}", file=log, flush=True)
    procs = []
    received = {"signal": None}

    def forward(signum, _frame):
        received["signal"] = signum
        for p in procs:
            if p.poll() is None:
                p.send_signal(signum)

    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        cmds = node_commands(sc, scenario_file, out_dir, single_process, wait_for_publishers,
                             namespace, real_time_factor)
        names = ["graph"] if single_process else list(bench_roles(sc))
        keep = (lease.fd,) if lease is not None else ()
        env[PARENT_ENV] = str(os.getpid())  # the nodes end when this process dies
        for cmd in cmds:
            procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=log,
                                          start_new_session=True, pass_fds=keep))
        if lease is not None:
            lease.release()  # the nodes hold it now
        codes = supervise(procs, names, received, timeouts(env), log,
                          faults if faults is not None else [], out_dir / "nodes.json")
        if received["signal"] is not None:
            return 128 + received["signal"]
        return max(_run_code(c) for c in codes)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if lease is not None:
            lease.release()
        clean_shared_memory()


def clean_shared_memory(min_age: float = 10.0, shm: Path = Path("/dev/shm")) -> list[str]:
    """Remove Fast DDS shared-memory segments whose owner is gone (its ``_el`` lock file is
    not locked by any process), as ``fastdds shm clean`` does; only entries older than
    ``min_age`` s, so a participant that is just starting is never touched. Returns the names."""
    removed = []
    now = time.time()
    for lock in sorted(shm.glob("fastdds_*_el")):
        try:
            if now - lock.stat().st_mtime < min_age:
                continue
            fd = os.open(lock, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # held: a live participant
        finally:
            os.close(fd)
        segment = lock.with_name(lock.name[:-len("_el")])
        for f in (segment, lock):
            try:
                f.unlink()
                removed.append(f.name)
            except FileNotFoundError:
                pass
    return removed


def _run_code(code: int) -> int:
    """Exit code of the run for one node's: killed (< 0) or stopped (>= 128) is a fault (1)."""
    return 1 if code < 0 or code >= 128 else code


def _describe(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with {code}"


def supervise(procs, names, received: dict, limits: dict, log, faults: list,
              report_file: Path | None = None) -> list[int]:
    """Wait for the node processes; handle a node that dies before the end of the run, and one
    that does not exit after it.

    A dead plant or recorder: the others are stopped at once (after 1 s for messages in flight).
    Another dead node: the plant's watchdog ends the run; the others get ``command_timeout +
    end_timeout + 10 s`` to finish by themselves. Stopping is SIGTERM (the nodes end the run
    through the end handshake), a second SIGTERM ``STOP_REPEAT`` s later when the handshake
    cannot complete (a node that waits for a dead recorder then stops at once), and SIGKILL
    after ``STOP_GRACE``. Once the recorder has closed the bag (it wrote ``report_file``, or
    exited 0), a node still alive ``EXIT_GRACE`` s later is killed and named in ``faults``
    (``node plant did not exit; killed``). Returns the exit codes in the order of ``procs``.
    """
    deadline = None
    terminated_at = None
    ended_at = None
    repeated = False
    reported, killed = set(), set()
    started = time.time()
    while any(p.poll() is None for p in procs):
        time.sleep(0.1)
        now = time.monotonic()
        if ended_at is None and (_written_since(report_file, started) or any(
                p.poll() == 0 for p, name in zip(procs, names) if name in ("recorder", "graph"))):
            ended_at = now
        if received["signal"] is not None:  # the user's signal was forwarded; wait, then force
            deadline = None
            if terminated_at is None:
                terminated_at, repeated = now, True  # a user's second Ctrl-C forces the stop
        for i, p in enumerate(procs):
            code = p.poll()
            if code is None or code == 0 or i in reported or i in killed:
                continue
            reported.add(i)
            if received["signal"] is not None or terminated_at is not None:
                continue  # stopped by us or by the user's signal
            if code < 0 or code >= 128:
                text = f"node {names[i]} {_describe(code)} during the run"
                faults.append(text)
                print(f"drive-ros: {text}", file=log, flush=True)
            if deadline is None and any(q.poll() is None for q in procs):
                if code < 0 and names[i] in ("plant", "recorder", "graph"):
                    grace = 1.0
                else:
                    grace = limits["command_timeout"] + limits["end_timeout"] + 10.0
                deadline = now + grace
        if deadline is not None and now > deadline and terminated_at is None:
            alive = [names[i] for i, p in enumerate(procs) if p.poll() is None]
            print(f"drive-ros: stopping {alive} (the run cannot complete)", file=log, flush=True)
            _signal_alive(procs, signal.SIGTERM)
            terminated_at = now
        if terminated_at is not None and not repeated and now - terminated_at > STOP_REPEAT:
            _signal_alive(procs, signal.SIGTERM)
            repeated = True
        killing = terminated_at is not None and now - terminated_at > STOP_GRACE
        if killing or (ended_at is not None and now - ended_at > EXIT_GRACE):
            verb = "stop" if killing else "exit"
            for i, p in enumerate(procs):
                if p.poll() is None and i not in killed:
                    killed.add(i)
                    text = f"node {names[i]} did not {verb}; killed"
                    faults.append(text)
                    print(f"drive-ros: {text} (its Python stack follows)", file=log, flush=True)
                    _dump_stack_and_kill(p)
    return [p.wait() for p in procs]


def _dump_stack_and_kill(p, wait: float = 0.5) -> None:
    """SIGUSR1 (a bench node's faulthandler prints every thread's Python stack, with or without
    the GIL), ``wait`` s for it to be written, then SIGKILL."""
    try:
        p.send_signal(signal.SIGUSR1)
        p.wait(timeout=wait)
    except subprocess.TimeoutExpired:
        pass
    p.kill()


def _written_since(path: Path | None, t0: float) -> bool:
    """``path`` exists and was written at or after the wall time ``t0``."""
    try:
        return path is not None and path.stat().st_mtime >= t0 - 1.0
    except OSError:
        return False


def _signal_alive(procs, sig) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)


def run_in_process(sc: Scenario, bag_dir: Path, progress=None, sink=None,
                   real_time_factor: float | None = None):
    """Run the in-process stepper and write its records to a bag exactly as the recorder would;
    the columns of summary.json (``drive_ros.core.summary.StreamSummary``) go beside the bag
    (``STREAM_FILE``), as the recorder writes them beside ``nodes.json``. ``sink``, if given,
    gets every period's records too, after the bag (``drive_ros.core.stepper.SignalCollector``).
    A run long enough writes its bag in a child process on the other core
    (``drive_ros.bag.recording.ChildRecording``: the same bytes).

    A protection trip ends the run as in the graph (``drive_ros.core.stepper.run``, which also
    paces it to ``real_time_factor``). A scenario with an external controller or without an
    end (``duration: null``) needs the graph (ValueError, before anything is written).
    """
    if external_roles(sc):
        raise ValueError("controller.external: a node of your own needs a ROS graph (not "
                         "in-process)")
    periods = n_periods(sc)
    if periods is None:
        raise ValueError("duration: null (until stopped) needs a graph run")
    topics = [t for t in topic_table(sc) if not t.relay_of]
    collector = StreamSummary(sc)
    stream_file = Path(bag_dir).parent / STREAM_FILE
    recording = open_recording(bag_dir, topics, 0, period_ns(sc), collector=collector)
    rec, child = recording, None
    try:
        write_scenario(bag_dir, sc)  # the bag carries its scenario, as the recorder's does
        child = open_child_recording(recording, stream_file, periods)
        rec = child or recording  # a child process writes the bag and saves the columns

        def both(recs):
            rec.add_records(recs)
            sink(recs)

        bench = run_stepper(sc, sink=rec.add_records if sink is None else both,
                            progress=progress, real_time_factor=real_time_factor)
    finally:
        rec.close()
        if child is None:
            collector.save(stream_file)
    return bench
