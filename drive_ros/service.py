"""The run service: one function runs a validated scenario in any mode, and the summary.

:func:`run` is what ``drive-ros run``, ``drive_ros.run``, sweep points and report scenarios call:
the in-process stepper (with a bag, or without one: then only the signals are collected) or
the ROS 2 graph in one or several processes (also with a controller node of the user's own).
The run directory it writes (``scenario.yaml``, ``bag/``, ``summary.json``) is the one
``ros2 launch`` writes too (:func:`conclude`), and summary.json is assembled here only
(:func:`build_summary`, :func:`make_summary`). The bag directory carries the same
``scenario.yaml`` (``drive_ros.launcher.write_scenario``, called by the in-process run and by
the recorder node), so a bag out of its run directory still has its scenario
(:func:`carried_scenario`).

The scenario is read here only for the run's time base and its name (``T_s``,
``sensor.conversion_time``, ``protection.safe_state``, ``name``, ``reproduces``,
``seed_reports``, ``seed``).
"""
from __future__ import annotations

import json
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from drive_ros import launcher
from drive_ros.launcher import SCENARIO_FILE, write_scenario
from drive_ros.bag.reader import read_signals
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.model import Scenario
from drive_ros.core.bench import compute_time_stats
from drive_ros.core.control.contract import ControllerError
from drive_ros.core.pacing import Pacer
from drive_ros.core.stepper import SignalCollector
from drive_ros.core.stepper import run as run_stepper
from drive_ros.core.summary import (STREAM_FILE, figure_summaries, load_stream_summary,
                                    step_summary, summary_columns, voltage_summary)
from drive_ros.core.topics import FAULT_CODES

MODES = ("in-process", "single-process", "multi-process")
NODES_FILE = "nodes.json"  # the end markers of every role, written by the recorder
SUMMARY_FILE = "summary.json"


@dataclass
class RunResult:
    """What a run gave.

    Attributes
    ----------
    summary : dict or None
        summary.json (also written into ``out``); None when the run closed no bag (``error``).
    exit_code : int
        0; 1 a run fault (protection trip, watchdog, failed controller, node died); 2 bad
        configuration seen by a node; 128 + n: stopped by signal n.
    bag : Path or None
        The bag directory (None for a run without one).
    signals : dict or None
        ``{topic: {"t": int64 ns, field: float64 array}}`` collected in the process (in-process
        with ``collect`` or without a bag): equal to ``read_signals`` of the run's bag.
    controller_error : ControllerError or None
        The controller's failure (a plug-in's exception), if it failed.
    error : str or None
        Why there is no summary (the bag was not closed).
    summary_error : OSError or None
        summary.json could not be written (``summary`` holds it all the same).
    """

    summary: dict | None
    exit_code: int
    bag: Path | None = None
    signals: dict | None = None
    controller_error: ControllerError | None = None
    error: str | None = None
    faults: list[str] = field(default_factory=list)  # process-level faults (the launcher's)
    summary_error: OSError | None = None


def run(sc: Scenario, mode: str = "in-process", out: Path | None = None, overrides=(),
        collect: bool = False, progress=None, handle_signals: bool = False,
        before=None, real_time_factor: float | None = None, **graph) -> RunResult:
    """Run the validated scenario ``sc`` and write its run directory ``out``.

    Parameters
    ----------
    mode : str
        ``in-process`` (the core stepper), ``single-process`` or ``multi-process`` (the ROS 2
        graph; ``graph`` are :func:`drive_ros.launcher.run_graph`'s keywords: ``domain_id``,
        ``wait_for_publishers``, ``namespace``, ``network``, ``lease``).
    out : Path, optional
        An existing, empty run directory: ``scenario.yaml``, ``bag/``, ``summary.json``. Without
        it (in-process only) no file is written and the signals are collected.
    overrides : sequence of str
        The run's ``key=value`` (summary.json ``overrides``).
    collect : bool
        In-process: also collect the signals in memory (``RunResult.signals``).
    progress : callable, optional
        In-process: ``progress(k, n)`` every tenth of the periods.
    handle_signals : bool
        In-process: SIGINT and SIGTERM end the run between two bag writes (the bag is closed,
        the summary says ``ended_by: signal ...``, exit 128 + n).
    before : callable, optional
        Called once ``scenario.yaml`` is written, before the run starts.
    real_time_factor : float, optional
        Simulated time advances at most this many times wall time
        (``drive_ros.core.pacing.check_real_time_factor`` checked); None or 0: as fast as possible.

    Raises
    ------
    OSError
        Writing ``out`` failed (in-process: the bag is closed up to there).
    ArithmeticError
        In-process: a state the plant cannot integrate (the bag is closed up to that period).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if out is None and mode != "in-process":
        raise ValueError(f"a {mode} run needs a run directory (out)")
    if out is not None:
        out = Path(out)
        scenario_file = write_scenario(out, sc)
    if before is not None:
        before()
    t0 = time.monotonic()
    if mode != "in-process":
        return _graph(sc, mode, out, scenario_file, t0, list(overrides),
                      dict(graph, real_time_factor=real_time_factor))
    collector = SignalCollector(sc) if collect or out is None else None
    stopped = _interrupt_between_writes() if handle_signals else {}
    bench, failed, nodes = None, None, {}
    try:
        if out is None:
            bench = run_stepper(sc, sink=collector, progress=progress,
                                real_time_factor=real_time_factor)
        else:
            bench = launcher.run_in_process(sc, out / "bag", progress=progress,
                                            sink=collector, real_time_factor=real_time_factor)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the bag was closed on the way out
        if not handle_signals:
            raise
    except ControllerError as exc:  # a plug-in failed: the bag is closed before its period
        failed, nodes = exc, {"roles": {"controller": {"fault": str(exc)}}}
    finally:
        if handle_signals:
            _restore_signals()
    signum = stopped.get("signal")  # also a signal that came as the run was ending
    loop_s = time.monotonic() - t0
    code = 128 + signum if signum else 1 if bench is None or bench.plant.fault is not None \
        else 0
    budget = sc.T_s - sc.sensor.conversion_time
    compute = compute_time_stats(bench.controller.compute_ns, budget) if bench else {}
    ended_by = f"signal {signal.Signals(signum).name}" if signum else \
        "fault" if code else "duration"
    signals = collector.signals() if collector is not None else None
    bag = None if out is None else out / "bag"
    if bag is not None and not (bag / "metadata.yaml").exists():  # stopped before the bag
        return RunResult(None, code, bag, signals, failed, "the bag was not closed")
    summary, unwritten = conclude(sc, out, bag, mode, time.monotonic() - t0, loop_s, compute,
                                  nodes, code, ended_by=ended_by, overrides=overrides,
                                  signals=signals if out is None else None,
                                  pacing=(bench.pacer if bench else Pacer(real_time_factor))
                                  .summary())
    return RunResult(summary, code, bag, signals, failed, summary_error=unwritten)


def _graph(sc: Scenario, mode: str, out: Path, scenario_file: Path, t0: float,
           overrides: list, graph: dict) -> RunResult:
    """The graph part of :func:`run`: the node processes, then the summary from their end
    markers (``nodes.json``)."""
    run_faults: list[str] = []  # process-level faults seen by the launcher (a node killed...)
    code = launcher.run_graph(sc, scenario_file, out, single_process=mode == "single-process",
                              faults=run_faults, **graph)
    bag = out / "bag"
    nodes = read_nodes(out)
    failed = nodes.get("roles", {}).get("controller", {}).get("fault")
    failed = ControllerError(failed) if failed else None
    if not (bag / "metadata.yaml").exists():
        return RunResult(None, code, bag, controller_error=failed, error="bag not closed",
                         faults=run_faults)
    summary, unwritten = conclude(sc, out, bag, mode, time.monotonic() - t0,
                                  *graph_outcome(nodes), nodes, code, run_faults=run_faults,
                                  overrides=overrides)
    return RunResult(summary, code, bag, controller_error=failed, faults=run_faults,
                     summary_error=unwritten)


def read_nodes(directory: Path) -> dict:
    """``nodes.json`` of a graph run in ``directory``; ``{}`` if the recorder wrote none (it
    died, or the disk is full)."""
    try:
        return json.loads((Path(directory) / NODES_FILE).read_text())
    except (OSError, ValueError):
        return {}


def graph_outcome(nodes: dict) -> tuple[float, dict]:
    """``(loop_s, compute)`` of a graph run from its end markers: the plant's loop wall time (s)
    and the controller's compute time statistics."""
    roles = nodes.get("roles", {})
    loop_s = float(roles.get("plant", {}).get("loop_wall_s", "nan"))
    compute = {k.split("/", 1)[1]: float(v) for k, v in roles.get("controller", {}).items()
               if k.startswith("compute/")}
    return loop_s, compute


def graph_ended_by(nodes: dict, code: int) -> str:
    """What ended a graph run: the plant's end marker, else the signal of the exit code."""
    return nodes.get("roles", {}).get("plant", {}).get("ended_by") or (
        f"signal {signal.Signals(code - 128).name}" if code > 128 else "unknown")


def conclude(sc: Scenario, out: Path, bag: Path | None, mode: str, wall: float, loop_s: float,
             compute: dict, nodes: dict, code: int, run_faults=(), ended_by: str | None = None,
             overrides=(), signals=None, stream: Path | None = None,
             pacing: dict | None = None) -> tuple[dict, OSError | None]:
    """The run's summary (:func:`make_summary`), written to ``out/summary.json`` when there is
    an ``out``: ``(summary, None)``, or ``(summary, the OSError)`` when it could not be written
    (a half-written one is removed). ``ended_by`` defaults to what the graph's end markers say
    (:func:`graph_ended_by`); the summary's columns come from ``signals``, else ``stream``
    (default ``out/summary_signals.npz``), else the bag."""
    if ended_by is None:
        ended_by = graph_ended_by(nodes, code)
    if stream is None and out is not None:
        stream = Path(out) / STREAM_FILE
    summary = make_summary(sc, bag, mode, wall, loop_s, compute, nodes, code,
                           run_faults=list(run_faults), ended_by=ended_by, overrides=overrides,
                           signals=signals, stream=stream, pacing=pacing)
    if out is not None:
        path = Path(out) / SUMMARY_FILE
        try:
            path.write_text(json.dumps(summary, indent=2))
        except OSError as exc:
            path.unlink(missing_ok=True)
            return summary, exc
    return summary, None


def build_summary(sc: Scenario, signals: dict, mode: str, wall: float, loop_s: float, compute: dict,
                  nodes: dict, code: int, bag) -> dict:
    """summary.json's metrics of a run from its signals (``read_signals`` layout, or a
    SignalCollector's).

    Wall time includes start-up and discovery; the loop rate excludes them. The period count is
    what was recorded (the plant's ``i_s_abc``), not what the scenario planned."""
    periods = len(signals.get("i_s_abc", {}).get("t", ()))
    sim = periods * sc.T_s
    faults = {r: v.get("fault") for r, v in nodes.get("roles", {}).items() if v.get("fault")}
    return {
        "scenario": sc.name, "reproduces": sc.reproduces, "seed_reports": sc.seed_reports,
        "seed": sc.seed, "mode": mode, "exit_code": code, "faults": faults,
        "periods": periods, "T_s": sc.T_s, "simulated_time_s": sim,
        "wall_time_s": wall, "real_time_factor": sim / wall if wall > 0 else None,
        "loop_periods_per_second": periods / loop_s if loop_s > 0 else None,
        "controller_compute_time": compute,
        "step": step_summary(sc, signals),
        "voltage": voltage_summary(signals),
        **figure_summaries(sc, signals),
        "bag": None if bag is None else str(bag),
    }


def make_summary(sc, bag_dir: Path | None, mode: str, wall: float, loop_s: float,
                 compute: dict, nodes: dict, code: int, run_faults: list | None = None,
                 ended_by: str = "duration", overrides=(), signals=None,
                 stream: Path | None = None, pacing: dict | None = None) -> dict:
    """summary.json: wall time includes start-up and discovery; the loop rate excludes them.

    The metrics come from ``signals`` (``read_signals`` layout), by default the columns the run
    collected while it went (``drive_ros.core.summary.StreamSummary``, saved as ``stream``,
    default ``summary_signals.npz`` beside the bag, by the recorder or the in-process run), not
    from reading the bag back; only if that file is missing (its writer died after closing the
    bag) are those columns read from the bag.
    ``periods``, ``simulated_time_s`` and the rates come from what was recorded; ``ended_by``
    says what ended the run (``duration``, ``fault``, a signal or stop request, ``handshake``).
    ``fault``: the bag's ``fault`` record (kind, time, period, value, threshold, safe state), a
    failed handshake (kind ``handshake``), or None; ``faults``: the fault text of every node's
    end marker, and the launcher's (``run_faults``: nodes that died). ``foreign_messages``:
    messages from outside the run, dropped, per topic; ``wrong_stamps``: commands of the run's
    controller with another stamp than the plant expected, dropped, per topic; ``references``: the
    external references received, applied, rejected, dropped (``drive_ros.nodes.references``);
    ``overrides``: the run's ``key=value`` (the plot titles). ``pacing``: the real-time factor
    requested and reached (``drive_ros.core.pacing.Pacer.summary``; by default from the plant's
    end marker); ``external_controller_time``: with an external controller, the plant's wall
    time per period from publishing t_k to its command (µs, like ``controller_compute_time``;
    ``budget_us`` is the slow bound, ``slow_periods`` how many exceeded it)."""
    if signals is None:
        stream = Path(bag_dir).parent / STREAM_FILE if stream is None else Path(stream)
        if stream.is_file():
            signals = load_stream_summary(stream)
        else:
            signals = read_signals(bag_dir, topics=summary_columns(sc))
    summary = build_summary(sc, signals, mode, wall, loop_s, compute, nodes, code, bag_dir)
    roles = nodes.get("roles", {})
    summary["ended_by"] = ended_by
    if run_faults:
        summary["faults"]["launcher"] = "; ".join(run_faults)
    foreign: dict[str, int] = {}
    wrong: dict[str, int] = {}  # commands with wrong stamps (the plant's end marker)
    for values in roles.values():
        for key, n in values.items():
            for prefix, counts in (("foreign/", foreign), ("wrong_stamps/", wrong)):
                if key.startswith(prefix):
                    counts[key[len(prefix):]] = counts.get(key[len(prefix):], 0) + int(n)
    summary["foreign_messages"] = foreign
    summary["wrong_stamps"] = wrong
    refs = next(({k[len("refs/"):]: int(v) for k, v in r.items() if k.startswith("refs/")}
                 for r in roles.values() if any(k.startswith("refs/") for k in r)), None)
    if refs is not None:
        summary["references"] = refs
    fault = None
    rec = signals.get("fault")
    if rec is not None and len(rec["t"]):
        kinds = {v: k for k, v in FAULT_CODES.items()}
        t_ns = int(rec["t"][0])
        kind = kinds.get(int(rec["x"][0]), "unknown")
        unit = {"overcurrent": "A", "overvoltage": "V"}.get(kind)
        fault = {"kind": kind, "t_s": t_ns * 1e-9, "period": t_ns // round(sc.T_s * 1e9),
                 "value": float(rec["y"][0]) if unit else None,
                 "threshold": float(rec["z"][0]) if unit else None, "unit": unit,
                 "safe_state": sc.protection.safe_state}
    else:
        failed = [(r, v) for r, v in roles.items() if v.get("ended_by") == "handshake"]
        if failed:
            role, v = failed[0]
            fault = {"kind": "handshake", "role": role, "message": v.get("fault", "")}
            summary["ended_by"] = "handshake"
    summary["fault"] = fault
    summary["overrides"] = list(overrides)
    plant = roles.get("plant", {})
    if pacing is None and "pace/real_time_factor" in plant:
        pacing = {k: None if plant.get(f"pace/{k}", "None") == "None" else float(plant[f"pace/{k}"])
                  for k in ("real_time_factor", "achieved_real_time_factor")}
    summary["pacing"] = pacing
    external = {k[len("external/"):]: float(v) for k, v in plant.items()
                if k.startswith("external/")}
    if external:
        summary["external_controller_time"] = external
    return summary


BAG_PREFIX = "drive_ros_bag_"  # + the local time, as rosbag2 names its bags


def launch_bag_dir(bag_dir: str, namespace: str = "") -> Path:
    """The bag directory of a ``ros2 launch`` run (relative ones below the namespace, as the
    recorder places them), before anything starts.

    ``bag_dir`` empty: a new ``drive_ros_bag_YYYY_MM_DD-HH_MM_SS`` (local time; ``_2``, ``_3``
    ... appended when that one is taken), made here, empty, so that no other run takes it.
    Given: it must not exist or be an empty directory (FileExistsError with one line saying
    so); it is left to the recorder to make."""
    ns = namespace.strip("/")
    under = Path(ns) if ns else Path()
    if bag_dir:
        bag = Path(bag_dir) if Path(bag_dir).is_absolute() else under / bag_dir
        if bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
            raise FileExistsError(f"bag directory {bag} exists and is not empty: give another "
                                  f"bag_dir, or none for a new timestamped one")
        return bag
    stamp = BAG_PREFIX + time.strftime("%Y_%m_%d-%H_%M_%S")
    under.mkdir(parents=True, exist_ok=True)
    for n in range(1, 1000):
        bag = under / (stamp if n == 1 else f"{stamp}_{n}")
        try:
            bag.mkdir()
            return bag
        except FileExistsError:
            continue
    raise FileExistsError(f"bag directories {under / stamp}_2 .. _999 all exist")


def conclude_launch(sc: Scenario, bag: Path, codes: list[int], wall: float, overrides=(),
                    stopped=()) -> str:
    """What ``ros2 launch`` writes when its nodes have exited: ``summary.json`` (mode
    ``launch``) into the bag directory, beside the recorder's ``scenario.yaml``, ``nodes.json``
    and ``summary_signals.npz``, by the code of ``drive-ros run``. ``codes``: the
    nodes' exit codes (those in ``stopped``, a clean stop, count as 0). Returns the line to log."""
    code = max((0 if c in stopped else 1 if c < 0 or c >= 128 else c) for c in codes)
    if not (bag / "metadata.yaml").exists():
        return f"bag {bag} was not closed: no summary.json written"
    nodes = read_nodes(bag)
    _, unwritten = conclude(sc, bag, bag, "launch", wall, *graph_outcome(nodes), nodes, code,
                            overrides=overrides)
    if unwritten is not None:
        return f"summary.json not written: {unwritten.strerror}"
    return f"wrote {bag / SUMMARY_FILE} beside {bag / SCENARIO_FILE} (exit code {code})"


def _present(path: Path) -> bool:
    return path.exists() or path.is_symlink()


def run_files(bag: Path) -> Path:
    """The run directory of a bag (its ``summary.json``, ``scenario.yaml``): the bag directory
    itself when the run's files are in it (``ros2 launch``: ``summary.json``, ``nodes.json``),
    the directory around it when it is the ``bag/`` of a ``drive-ros run`` (``scenario.yaml``
    or ``summary.json`` beside it), else the bag directory (a bag out of its run directory)."""
    bag = Path(bag)
    if any(_present(bag / name) for name in (SUMMARY_FILE, NODES_FILE)):
        return bag
    if bag.name == "bag" and any(_present(bag.parent / name)
                                 for name in (SCENARIO_FILE, SUMMARY_FILE)):
        return bag.parent
    return bag


def carried_scenario(bag: Path) -> Path | None:
    """The ``scenario.yaml`` a bag carries: its run directory's (:func:`run_files`), else the
    bag directory's; None if there is neither (or ``bag`` is one ``.mcap`` file)."""
    bag = Path(bag)
    for directory in dict.fromkeys((run_files(bag), bag)):
        if directory.is_dir() and _present(directory / SCENARIO_FILE):
            return directory / SCENARIO_FILE
    return None


def no_scenario(bag: Path, option: str = "--scenario NAME|FILE") -> str:
    """The one line for a bag that carries no scenario: what is missing, how to give it."""
    shown = scenario_mod.quote(str(bag))[1:-1]
    if Path(bag).is_file():
        return (f"{shown} is a .mcap file alone: it does not carry its scenario (its bag "
                f"directory does: metadata.yaml, the .mcap, scenario.yaml); give the bag "
                f"directory, or the scenario of its run with {option}")
    return (f"bag {shown} carries no scenario.yaml (neither in the bag directory nor in its "
            f"run directory): give the scenario of its run with {option}")


_WRITERS = (str(Path(__file__).parent / "bag"), str(Path(__file__).parent / "core" / "summary"))


def _interrupt_between_writes() -> dict:
    """SIGINT and SIGTERM raise KeyboardInterrupt in an in-process run, never inside the bag or
    summary writers (from there it is tried again every millisecond), so the run's ``finally``
    closes a whole bag; signals after the first are ignored. The returned dict gets the
    ``signal``; :func:`_restore_signals` ends it."""
    got: dict = {}

    def handler(signum, frame):
        if "raised" in got:
            return
        got.setdefault("signal", signum)
        while frame is not None:
            if frame.f_code.co_filename.startswith(_WRITERS):
                signal.setitimer(signal.ITIMER_REAL, 0.001)
                return
            frame = frame.f_back
        got["raised"] = True
        raise KeyboardInterrupt
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM):
        signal.signal(sig, handler)
    return got


def _restore_signals() -> None:
    signal.setitimer(signal.ITIMER_REAL, 0)
    for sig in (signal.SIGTERM, signal.SIGALRM):
        signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
