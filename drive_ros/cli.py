"""``drive-ros``: run scenarios, inspect and plot bags.

Exit codes: 0 success, 1 run fault (timeout, lost messages, node error), 2 bad input (scenario,
override, arguments, environment) — in that case nothing was started and nothing was written.
Every option is checked by its argparse type, and the scenario is read and checked before numpy
or scipy are imported, so bad input costs milliseconds (README, "Reliability: hostile input").
"""
from __future__ import annotations

import argparse
import errno
import fcntl
import importlib.util
import json
import math
import os
import re
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import NoReturn

from drive_ros import paths
from drive_ros._exit import finish
from drive_ros.core import scenario as scenario_mod
from drive_ros.paths import OUTPUT_MARKER, output_holder
from drive_ros.core.model import HENRY

EXIT_BAD_INPUT = 2
MARKER_TEXT = "made by drive-ros; drive-ros --force may replace it\n"
_HELD: list[int] = []  # descriptors of the locked OUTPUT_MARKERs of this process (its outputs)
MAX_JOBS = 64  # parallel processes of report and sweep
MAX_VARIANTS = 1000  # grid points of one sweep
MAX_POINTS = 100_000  # points of one sweep (grid points × samples)
SCHEDULER_ENV = "DRIVE_ROS_SCHEDULER"  # the cluster of sweep and report (default: local)
MAX_WAIT = 1000  # publishers/subscribers to wait for
SCENARIO_HELP = ("the scenario of the recorded run: a file, or a name in config/scenarios (as "
                 "run takes it); default: the one the bag carries, its run directory's "
                 "scenario.yaml, else the bag directory's")


def _fail(msg: str, code: int = EXIT_BAD_INPUT):
    print(f"drive-ros: error: {msg}", file=sys.stderr)
    raise SystemExit(code)


def _scenario_fail(path, exc: scenario_mod.ScenarioError):
    _fail(f"scenario {scenario_mod.quote(str(path))[1:-1]}: {exc}")


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2) that quotes at most ~100 characters of a value."""

    def error(self, message):
        # "argument --jobs: must be ..." -> "--jobs must be ...": the option leads the line
        message = re.sub(r"^argument ([^:]+): (must )", r"\1 \2", message)
        message = re.sub(r"'([^']{%d})[^']+'" % scenario_mod.QUOTE, r"'\1...'", message)
        command = self.prog.removeprefix("drive-ros").strip()
        _fail(f"{command + ': ' if command else ''}{' '.join(message.split())[:300]}")


def _number(kind, lo=None, hi=None, lo_open=False, special=()):
    """An argparse type: a finite int or float within [lo, hi] (``(lo`` if ``lo_open``), or one
    of the words ``special`` (kept as text, and so is a valid number then)."""
    def parse(text: str):
        if text in special:
            return text
        try:
            value = kind(text)
        except (ValueError, OverflowError):
            words = f" or one of {', '.join(special)}" if special else ""
            raise argparse.ArgumentTypeError(f"invalid {kind.__name__} value{words}: "
                                             f"{scenario_mod.quote(text)}") from None
        below = lo is not None and (value <= lo if lo_open else value < lo)
        if not math.isfinite(value) or below or (hi is not None and value > hi):
            bounds = ["finite"] if lo is None and hi is None else []
            bounds += [f"{'>' if lo_open else '>='} {lo}"] if lo is not None else []
            bounds += [f"<= {hi}"] if hi is not None else []
            raise argparse.ArgumentTypeError(f"must be {' and '.join(bounds)}, got "
                                             f"{scenario_mod.quote(text)}")
        return text if special else value
    return parse


_TOPIC = re.compile(r"~?/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def _topic(text: str) -> str:
    """An argparse type: a ROS topic name (letters, digits, _ and /)."""
    if len(text) > 255 or not _TOPIC.fullmatch(text):
        raise argparse.ArgumentTypeError(f"not a ROS topic name: {scenario_mod.quote(text)}")
    return text


def _remap(text: str) -> str:
    """An argparse type: ``FROM:=TO``, two ROS topic names."""
    old, sep, new = text.partition(":=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected FROM:=TO, got {scenario_mod.quote(text)}")
    _topic(old), _topic(new)
    return text


def _plugin(text: str) -> str:
    """An argparse type: a plug-in class, as ``controller.custom.class`` names one."""
    try:
        return scenario_mod.check_plugin("--controller", text)
    except scenario_mod.ScenarioError as exc:
        raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[-1]) from None


def _assignment(text: str) -> str:
    """An argparse type: ``key.path=value`` (the value is checked with the scenario)."""
    if "=" not in text or not text.split("=", 1)[0].strip():
        raise argparse.ArgumentTypeError(f"expected key.path=value, got "
                                         f"{scenario_mod.quote(text)}")
    return text


def _grid_axis(text: str) -> str:
    """An argparse type: ``key.path=v1,v2,...`` with at least one value."""
    key, _, values = text.partition("=")
    if not key.strip() or not any(v.strip() for v in values.split(",")):
        raise argparse.ArgumentTypeError(f"expected key.path=v1,v2,..., got "
                                         f"{scenario_mod.quote(text)}")
    return text


def _patterns(text: str) -> str:
    """An argparse type: comma-separated name patterns, at least one."""
    if not any(p.strip() for p in text.split(",")):
        raise argparse.ArgumentTypeError(f"expected comma-separated patterns, got "
                                         f"{scenario_mod.quote(text)}")
    return text


_ADDRESS = re.compile(r"((tcp|tls|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):[0-9]{1,5}")


def _address(text: str) -> str:
    """An argparse type: a dask scheduler address, ``[tcp://]host:port``."""
    if len(text) > 300 or not _ADDRESS.fullmatch(text.strip()):
        raise argparse.ArgumentTypeError(f"expected a scheduler address such as "
                                         f"tcp://127.0.0.1:8786, got {scenario_mod.quote(text)}")
    return text.strip()


def _bag(text: str) -> str:
    """An argparse type: a bag, an existing directory or one ``.mcap`` file (read alone)."""
    if not (os.path.isdir(text) or text.endswith(".mcap") and os.path.isfile(text)):
        raise argparse.ArgumentTypeError(f"not a directory nor a .mcap file: "
                                         f"{scenario_mod.quote(text)}")
    return text


def _dir_out(text: str) -> str:
    """An argparse type: a directory to write into: an existing directory (not a symbolic link),
    or a path whose nearest existing ancestor is a writable directory (nothing is created)."""
    path, shown = Path(text), scenario_mod.quote(text)
    existing = next((p for p in (path, *path.parents) if os.path.lexists(p)), Path("."))
    if text and existing == path and (path.is_symlink() or not path.is_dir()):
        what = "a symbolic link" if path.is_symlink() else "not a directory"
        raise argparse.ArgumentTypeError(f"{shown} exists and is {what}")
    if not text or not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{shown} cannot be written: "
                                         f"{scenario_mod.quote(str(existing))} is not a "
                                         f"writable directory")
    return text


def _file_out(text: str) -> str:
    """An argparse type: a file to write: not an existing directory nor a symbolic link (it is
    not followed), in a directory that exists or can be made (:func:`_dir_out`)."""
    if not text or os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"is a directory, not a file: "
                                         f"{scenario_mod.quote(text)}")
    if os.path.islink(text):
        raise argparse.ArgumentTypeError(f"is a symbolic link (not followed, not replaced): "
                                         f"{scenario_mod.quote(text)}")
    _dir_out(os.path.dirname(text) or ".")
    return text


def _env_domain_id() -> None:
    """ROS_DOMAIN_ID, if set, is an integer 0..232 (the graph and play use it as it is)."""
    text = os.environ.get("ROS_DOMAIN_ID")
    if text is not None and not (text.strip().isdigit() and int(text) <= 232):
        _fail(f"ROS_DOMAIN_ID must be an integer 0..232, got {scenario_mod.quote(text)}")


def _check_out(out: Path, force: bool) -> None:
    """Refuse an output directory that may not be written or replaced; nothing is touched.

    A directory in use (a live run, sweep or report writes there: :func:`_lock_out`) is
    refused, ``--force`` or not. ``--force`` replaces only a directory that drive-ros made (it
    holds OUTPUT_MARKER), never a symbolic link, and never the current directory or one that
    contains it."""
    shown = scenario_mod.quote(str(out))[1:-1]
    try:
        if out.is_symlink() or (out.exists() and not out.is_dir()):
            _fail(f"output {shown} exists and is not a directory (or is a symbolic link)")
        holder = output_holder(out) if out.is_dir() else None
        if holder:
            _fail(f"output directory {shown} is in use by a live drive-ros process ({holder}): "
                  f"not touched, --force or not")
        if not (out.is_dir() and any(out.iterdir())):
            return
    except OSError as exc:
        _fail(f"output directory {shown}: {exc.strerror}")
    if not force:
        _fail(f"output directory {shown} exists and is not empty (use --force to replace it)")
    if not (out / OUTPUT_MARKER).is_file():
        _fail(f"output directory {shown} was not made by drive-ros (no {OUTPUT_MARKER} in it): "
              f"--force replaces only drive-ros output directories")
    cwd = Path.cwd().resolve()
    if out.resolve() in (cwd, *cwd.parents):
        _fail(f"output directory {shown} contains the current directory: not replaced")


def _lock_out(out: Path) -> None:
    """Lock ``out`` for the life of this process: an exclusive ``flock`` on its OUTPUT_MARKER
    (made if missing), which then names this process; exit 2 if another process holds it."""
    fd = os.open(out / OUTPUT_MARKER, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        _fail(f"output directory {scenario_mod.quote(str(out))[1:-1]} is in use by a live "
              f"drive-ros process ({output_holder(out) or 'another process'}): not touched")
    os.ftruncate(fd, 0)
    os.write(fd, f"{MARKER_TEXT}locked by pid {os.getpid()} while it writes here\n".encode())
    _HELD.append(fd)


def _prepare_out(out: Path, force: bool) -> None:
    """An empty output directory with OUTPUT_MARKER, locked by this process (:func:`_lock_out`);
    with ``force`` a drive-ros output directory is emptied (checked by :func:`_check_out`), its
    marker and lock kept throughout."""
    _check_out(out, force)
    try:
        out.mkdir(parents=True, exist_ok=True)
        _lock_out(out)
        for entry in out.iterdir():
            if entry.name == OUTPUT_MARKER:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    except OSError as exc:
        _fail(f"output directory {scenario_mod.quote(str(out))[1:-1]}: {exc.strerror}")


def cmd_run(a) -> int:
    if a.in_process and (a.domain_id is not None or a.wait_for_publishers):
        _fail("run: --domain-id and --wait-for-publishers need a ROS graph (not --in-process)")
    path = paths.scenario(a.scenario)
    overrides = (a.set or []) + (["duration=null"] if a.until_stopped else []) + (
        ["controller.external=true"] if a.external else [])
    try:
        sc = scenario_mod.load(path, overrides, a.seed)
    except scenario_mod.ScenarioError as exc:
        _scenario_fail(path, exc)
    if a.references_from:
        from drive_ros.launcher import references_from
        try:
            sc = references_from(sc, a.references_from)
        except ValueError as exc:
            _fail(f"run: --references-from: {exc}")
    if a.in_process and sc.duration is None:
        _fail("run: duration null (--until-stopped) needs a ROS graph (not --in-process)")
    if a.in_process and sc.controller.external:
        _fail("run: an external controller (--external, controller.external) needs a ROS graph "
              "(not --in-process)")
    from drive_ros import launcher, service
    from drive_ros.bag.recording import bag_compression, bag_writer
    from drive_ros.core.bench import n_periods
    from drive_ros.core.pacing import check_real_time_factor

    try:
        launcher.timeouts()
        bag_compression()
        bag_writer()
        pace = check_real_time_factor(a.real_time_factor, sc.T_s)
    except ValueError as exc:
        _fail(str(exc).replace("real_time_factor", "--real-time-factor"))
    lease = None
    if not a.in_process and a.domain_id is None:
        _env_domain_id()
        if "ROS_DOMAIN_ID" not in os.environ:  # the domain, taken before anything is written
            try:
                lease = launcher.DomainLease()
            except launcher.LeaseError as exc:
                _fail(f"run: {exc}; nothing written")
            except RuntimeError as exc:
                _fail(f"run: {exc}: every domain is taken by a live run; nothing written")
    out = Path(a.out) if a.out else Path("out") / sc.name  # the name is one path component
    _prepare_out(out, a.force)
    mode = "in-process" if a.in_process else "single-process" if a.single_process else \
        "multi-process"

    announced = []  # set once scenario.yaml is written and the run starts

    def announce():
        announced.append(True)
        K = n_periods(sc)
        length = (f"{K} periods of {sc.T_s * 1e6:g} µs ({sc.duration * 1e3:g} ms "
                  f"simulated)" if K is not None else
                  f"periods of {sc.T_s * 1e6:g} µs until stopped (Ctrl-C)")
        print(f"drive-ros: {sc.name}: {length}, {mode} graph -> {out}", file=sys.stderr)
        _warn_disk_space(sc, out)

    def progress(k, n):
        print(f"drive-ros: progress {k}/{n} periods", file=sys.stderr)

    graph = {} if a.in_process else {
        "domain_id": a.domain_id, "wait_for_publishers": a.wait_for_publishers,
        "namespace": a.namespace, "network": a.network, "lease": lease}
    try:
        res = service.run(sc, mode, out, overrides=a.set or [], progress=progress,
                          real_time_factor=pace,
                          handle_signals=True, before=announce, **graph)
    except OSError as exc:
        if not announced:  # scenario.yaml could not be written: nothing ran
            (out / service.SCENARIO_FILE).unlink(missing_ok=True)
            print(f"drive-ros: run not started (exit 1): cannot write "
                  f"{out / service.SCENARIO_FILE}: {exc.strerror}", file=sys.stderr)
            return 1
        cause = "disk full" if exc.errno == errno.ENOSPC else f"cannot write: {exc}"
        lost = "summary.json"
        if (out / "bag" / "metadata.yaml").exists():  # then saving STREAM_FILE failed
            (out / service.STREAM_FILE).unlink(missing_ok=True)
            lost = f"{service.STREAM_FILE} and summary.json"
        print(f"drive-ros: run failed (exit 1): {cause}; {_bag_state(out / 'bag')}; "
              f"not written: {lost}", file=sys.stderr)
        return 1
    except ArithmeticError as exc:  # a state the plant cannot integrate (rk4_substeps)
        print(f"drive-ros: run failed (exit 1): {exc}; bag {out / 'bag'} is complete up to "
              f"the failed period", file=sys.stderr)
        return 1
    code = res.exit_code
    if a.in_process and code > 128:
        print(f"drive-ros: interrupted ({signal.Signals(code - 128).name}); "
              f"{_bag_state(out / 'bag')}", file=sys.stderr)
        if res.summary is None:
            return code
    if res.summary is None:
        print(f"drive-ros: run failed (exit {code}), {_bag_state(out / 'bag')}; "
              f"{'; '.join(res.faults)}", file=sys.stderr)
        return code or 1
    summary = res.summary
    if res.summary_error is not None:
        print(f"drive-ros: summary.json not written ({res.summary_error.strerror}; the summary "
              f"is on stdout); {_bag_state(out / 'bag')}", file=sys.stderr)
        code = code or 1
    print(json.dumps(summary, indent=2))
    if summary.get("fault") is not None or summary["faults"]:
        f = summary.get("fault")
        if f and f.get("unit"):
            first = (f"{f['kind']} at t = {f['t_s']:.6g} s (period {f['period']}): "
                     f"{f['value']:.6g} {f['unit']} > {f['threshold']:.6g} {f['unit']}, safe "
                     f"state {f['safe_state']}")
        elif f and f["kind"] != "handshake":
            first = f"{f['kind']} at t = {f['t_s']:.6g} s (period {f['period']}), safe state " \
                    f"{f['safe_state']}"
        else:
            first = "; ".join(map(str, summary["faults"].values()))
        if f and "controller" in summary["faults"]:  # the watchdog after a failed controller
            first += f"; controller: {summary['faults']['controller']}"
        print(f"drive-ros: FAULT: {first}; exit {code or 1}; bag {out / 'bag'} is complete up "
              f"to the end of the run", file=sys.stderr)
    return code


def _bag_state(bag: Path) -> str:
    """What a run left of its bag, read from the files: complete (closed), or not closed and
    readable up to a time, or nothing."""
    if (bag / "metadata.yaml").is_file():
        return f"bag {bag} is closed and complete"
    if not (bag.is_dir() and any(bag.glob("*.mcap"))):
        return "no bag written"
    from drive_ros.bag.reader import BagError, bag_info

    try:
        info = bag_info(bag)
    except BagError:
        return f"bag {bag} not closed, nothing in it readable"
    if not info["message_count"]:
        return f"bag {bag} not closed, no message in it readable"
    return (f"bag {bag} not closed: readable up to t = {info['end_ns'] / 1e9:.6g} s "
            f"(drive-ros recover writes a complete copy)")


def _warn_disk_space(sc, out: Path) -> None:
    """Say so up front when the bag will not fit on the disk of ``out``."""
    from drive_ros.bag.recording import estimated_bag_bytes
    from drive_ros.core.bench import n_periods
    from drive_ros.core.topics import topic_table

    free = shutil.disk_usage(out).free
    K = n_periods(sc)
    per_s = estimated_bag_bytes(topic_table(sc), round(1.0 / sc.T_s))
    need = per_s * K * sc.T_s if K is not None else None
    if need is not None and need > free:
        print(f"drive-ros: warning: {free / 1e6:.3g} MB free at {out}, the bag needs about "
              f"{need / 1e6:.3g} MB: the run will stop with a full disk", file=sys.stderr)
    elif need is None and free < 60 * per_s:
        print(f"drive-ros: warning: {free / 1e6:.3g} MB free at {out}: a bag of "
              f"{per_s / 1e6:.3g} MB per simulated second fills it in "
              f"{free / per_s:.3g} s", file=sys.stderr)


def _bag_or_fail(path) -> None:
    """A bag that play, plot, regress can use (``BagReader.warning``): a warning for an
    incomplete one; exit 2 with one line for a missing, damaged or unreadable one."""
    from drive_ros.bag.reader import BagError, BagReader

    try:
        with BagReader(path) as bag:
            warning = bag.warning()
    except BagError as exc:
        _fail(str(exc))
    if warning:
        print(f"drive-ros: warning: {warning}", file=sys.stderr)


def _text(value) -> str:
    """Text from a file, printable as it is or quoted (no control character reaches the
    terminal), at most about 100 characters."""
    text = str(value)
    return text if text.isprintable() and len(text) <= scenario_mod.QUOTE else \
        scenario_mod.quote(text)


def _carried(bag: Path) -> dict:
    """``info``'s scenario: the file the bag carries, its name and seed, read as regress and
    plot read it (bounded, nothing imported), or why there is none (``error``)."""
    from drive_ros.core.control.contract import plugins_only
    from drive_ros.service import carried_scenario, no_scenario

    file = carried_scenario(bag)
    if file is None:
        return {"file": None, "error": no_scenario(bag)}
    try:
        with plugins_only():
            sc = scenario_mod.load(file)
    except (scenario_mod.ScenarioError, RecursionError) as exc:
        return {"file": str(file), "error": str(exc) or "nested too deeply"}
    return {"file": str(file), "name": sc.name, "seed": sc.seed}


def _info_table(info: dict) -> str:
    """``drive-ros info``: the bag's state, time span and topics (durations in s, rates in Hz),
    then its problems."""
    files = len(info["files"])
    lines = [f"bag        {_text(info['path'])} ({files} file{'s' * (files != 1)}, "
             f"{info['size_bytes'] / 1e6:.3g} MB, {info['chunks']} chunks)"]
    if info["problems"]:
        lost = f"; {info['lost_messages']} messages in damaged chunks left out" \
            if info["lost_messages"] else ""
        lines.append(f"state      DAMAGED: {len(info['problems'])} problem(s), listed below{lost}")
    elif info["incomplete"]:
        lines.append("state      INCOMPLETE: " + "; ".join(info["incomplete"]))
        lines.append(f"           drive-ros recover {_text(info['path'])} writes a complete copy")
    else:
        lines.append("state      complete: every CRC, index and count checked, and the metadata")
    lines += [f"messages   {info['message_count']}",
              f"start      {info['start_ns'] / 1e9:.6f} s",
              f"end        {info['end_ns'] / 1e9:.6f} s",
              f"duration   {info['duration_ns'] / 1e9:.6f} s"]
    sc = info["scenario"]
    error = sc.get("error", "")
    lines += [f"scenario   {_text(sc['name'])} (seed {sc['seed']}), {_text(sc['file'])}"
              if "name" in sc else f"scenario   invalid: {_text(sc['file'])}: "
              f"{error if error.isprintable() else _text(error)}" if sc["file"] else
              "scenario   none carried (regress and plot need --scenario NAME|FILE)", ""]
    rows = [(_text(t), _text(v["type"]), str(v["message_count"]),
             "-" if info["rates_hz"][t] is None else f"{info['rates_hz'][t]:.6g}")
            for t, v in info["topics"].items()]
    head = ("topic", "type", "messages", "rate (Hz)")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    for r in [head, *rows]:
        lines.append(f"{r[0]:<{widths[0]}}  {r[1]:<{widths[1]}}  {r[2]:>{widths[2]}}  "
                     f"{r[3]:>{widths[3]}}")
    if info["problems"]:
        lines += ["", "problems:"] + [f"  {p if p.isprintable() else _text(p)}"
                                      for p in info["problems"]]
    return "\n".join(lines)


def cmd_info(a) -> int:
    """Exit 0: the bag is complete, or incomplete and readable; 2: missing, damaged, or
    nothing in it readable."""
    from drive_ros.bag.reader import BagError, BagReader

    try:
        info = BagReader(a.bag).check()
    except BagError as exc:
        _fail(str(exc))
    info["scenario"] = _carried(Path(a.bag))
    print(json.dumps(info, indent=2) if a.json else _info_table(info))
    if info["problems"]:
        _fail(f"bag {_text(a.bag)} is damaged: {len(info['problems'])} problem(s)")
    if info["incomplete"] and not info["message_count"]:
        _fail(f"bag {_text(a.bag)}: nothing readable")
    return 0


def cmd_plot(a) -> int:
    """PNG of a bag; its scenario is ``--scenario`` or the one the bag carries, the overrides
    come from its run directory's summary.json."""
    from drive_ros.api import load_bag
    from drive_ros.bag.reader import BagError
    from drive_ros.service import carried_scenario, no_scenario

    window = a.window
    if window not in (None, "step"):
        try:
            window = tuple(float(x) for x in window.split(","))
        except ValueError:
            window = ()
        if len(window) != 2 or not window[0] < window[1]:
            _fail(f"--window: expected t0,t1 in s with t0 < t1, or 'step', got {a.window!r}")
    path = Path(a.bag)
    bag = path / "bag" if (path / "bag").is_dir() else path
    _bag_or_fail(bag)
    if a.scenario is None and carried_scenario(bag) is None:
        _fail(f"plot: {no_scenario(bag)}")
    try:
        res = load_bag(path, a.scenario)
    except scenario_mod.ScenarioError as exc:
        _fail(str(exc))
    except BagError as exc:
        _fail(str(exc))
    out = res.plot(Path(a.out), window=window, title=a.title)
    print(f"drive-ros: wrote {out}", file=sys.stderr)
    return 0


def cmd_recover(a) -> int:
    """A complete bag (footer, summary, metadata.yaml) from what can be read of an unfinished
    or damaged one; the bag itself is not touched."""
    from drive_ros.bag.reader import BagError
    from drive_ros.bag.recover import recover
    from drive_ros.service import SCENARIO_FILE, carried_scenario

    bag = Path(a.bag).resolve()
    out = Path(a.out) if a.out else bag.with_name(bag.name + "_recovered")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        _fail(f"recover: output {_text(out)} exists and is not an empty directory")
    try:
        report = recover(a.bag, out)
    except BagError as exc:
        _fail(str(exc))
    carried = carried_scenario(Path(a.bag))  # the copy carries the bag's scenario too
    if carried is not None:
        try:
            (out / SCENARIO_FILE).write_text(scenario_mod.read_text(carried))
        except (scenario_mod.ScenarioError, OSError) as exc:
            print(f"drive-ros: warning: {_text(carried)} not copied: {exc}", file=sys.stderr)
    for kind in ("problems", "left_out"):
        for text in report[kind]:
            print(f"drive-ros: {'damage' if kind == 'problems' else 'left out'}: "
                  f"{text if text.isprintable() else _text(text)}", file=sys.stderr)
    whole = not report["problems"] and not report["left_out"]
    print(f"drive-ros: wrote {_text(out)}: {report['message_count']} messages on "
          f"{len(report['topics'])} topics, t = {report['start_ns'] / 1e9:.6f} .. "
          f"{report['end_ns'] / 1e9:.6f} s{' (all of the bag)' if whole else ''}",
          file=sys.stderr)
    return 0


def cmd_list(_a) -> int:
    bad = 0
    for p in sorted((paths.config_dir() / "scenarios").glob("*.yaml")):
        try:
            print(f"{p.stem:32s} {scenario_mod.load(p).reproduces}")
        except scenario_mod.ScenarioError as exc:
            bad += 1
            print(f"{p.stem:32s} INVALID: {exc}")
    return EXIT_BAD_INPUT if bad else 0


def _scheduler(given: str | None) -> str | None:
    """The cluster to use: ``--scheduler``, else ``DRIVE_ROS_SCHEDULER`` (checked like the
    option), else None (an embedded local cluster)."""
    if given is not None:
        return given
    text = os.environ.get(SCHEDULER_ENV, "")
    if not text.strip():
        return None
    try:
        return _address(text)
    except argparse.ArgumentTypeError as exc:
        _fail(f"{SCHEDULER_ENV}: {exc}")


def _start_engine(jobs: int | None, scheduler: str | None, modules: tuple[str, ...]):
    """A :class:`drive_ros.engine.Engine` starting in a thread (the caller closes it, and
    checks its input meanwhile); :func:`_engine_ready` waits for it. An embedded cluster's fork
    server starts before dask is imported here (0.3–0.5 s), so both import at once."""
    from drive_ros import forkserver

    if scheduler is None:
        forkserver.start(modules)
    from drive_ros.engine import Engine

    return Engine(jobs or 1, scheduler, modules).start()


def _engine_ready(engine):
    """The started engine; a cluster that cannot be started or reached is a one-line error,
    exit 2, before anything is written."""
    from drive_ros.engine import EngineError

    try:
        return engine.ready()
    except EngineError as exc:
        _fail(str(exc))


def _interruptible() -> None:
    """SIGTERM ends a sweep or report like Ctrl-C (the rows so far are kept)."""
    def stop(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, stop)


def cmd_sweep(a) -> int:
    """Run a study (grid and/or samples) on the engine; stream the rows, write the tables.
    The engine starts first, in a thread, while the study is checked and its output
    prepared."""
    path = paths.scenario(a.scenario)
    if not a.grid and not a.sample:
        _fail("sweep: give --grid KEY=V1,V2,... and/or --sample KEY=DIST")
    if bool(a.sample) != (a.samples is not None):
        _fail("sweep: --sample KEY=DIST and --samples N go together")
    scheduler = _scheduler(a.scheduler)
    if scheduler and a.jobs is not None:
        _fail("sweep: --jobs sizes the local cluster; with --scheduler the cluster's workers "
              "run the points")
    if a.resume and a.force:
        _fail("sweep: --resume keeps the output directory, --force replaces it: give one")
    if a.format == "parquet" and importlib.util.find_spec("pyarrow") is None:
        _fail("sweep: --format parquet needs pyarrow (requirements.txt); or give --format csv")
    engine = _start_engine(None if scheduler else (a.jobs or 2), scheduler, ("drive_ros.sweep",))
    try:
        return _sweep(a, path, scheduler, engine)
    finally:
        engine.close()


def _sweep(a, path: Path, scheduler: str | None, engine) -> int:
    from drive_ros import plot, sweep

    out = Path(a.out) if a.out else Path("out") / f"sweep_{Path(path).stem}"
    try:
        grid = sweep.parse_grid(a.grid or [])
        if math.prod(len(values) for _, values in grid) > MAX_VARIANTS:
            _fail(f"sweep: --grid: more than {MAX_VARIANTS} variants")
        study = sweep.Study(path, a.set or [], grid, [sweep.parse_sample(s) for s in a.sample
                                                      or []], a.samples or 0, a.seed)
        if study.n_points > MAX_POINTS:
            _fail(f"sweep: {study.n_points} points (grid × --samples): at most {MAX_POINTS}")
        study.check()
    except scenario_mod.ScenarioError as exc:
        _scenario_fail(path, exc)
    resume = a.resume and out.is_dir() and any(out.iterdir())
    if resume:
        _check_out(out, True)  # a drive-ros output directory, kept as it is
        _lock_out(out)
        try:
            done = len(sweep.resume_state(study, out, a.format))
        except scenario_mod.ScenarioError as exc:
            _fail(str(exc))
    else:
        _check_out(out, a.force)
    plot.import_pyplot_meanwhile()  # for sweep.png, while this process waits for the cluster
    _engine_ready(engine)
    try:
        if not resume:
            _prepare_out(out, a.force)
        grid_text = (f" ({study.grid_points} grid points × {study.n_samples} samples)"
                     if study.samples else "")
        print(f"drive-ros: sweep of {path.stem}: {study.n_points} points{grid_text}, "
              f"{engine.where()} of {engine.threads()} workers -> {out}"
              + (f"; resuming, {done} points done" if resume else ""), file=sys.stderr)
        _interruptible()
        last = [0.0]

        def progress(k, n, failed, eta):
            now = time.monotonic()
            if n <= 200 or k == n or now - last[0] >= 2.0:
                last[0] = now
                print(f"drive-ros: progress {k}/{n} points ({failed} failed), ETA {eta:.0f} s",
                      file=sys.stderr)

        try:
            rec = sweep.run_study(study, out, engine=engine, bags=a.bags, fmt=a.format,
                                  resume=resume, progress=progress)
        except KeyboardInterrupt:
            print(f"drive-ros: sweep interrupted; the points done are in {out}: continue with "
                  f"the same command and --resume", file=sys.stderr)
            return 130
    finally:
        engine.close()
    print((out / "sweep.md").read_text(), end="")
    c, t = rec["counts"], rec["timing"]
    rate = f", {t['points_per_second']:.2f} points/s" if t["points_per_second"] else ""
    print(f"drive-ros: wrote {out / 'sweep.csv'}: {', '.join(f'{c[s]} {s}' for s in c if c[s])}"
          f"; {rec['points_run']} points run in {t['run_s']:.1f} s{rate}", file=sys.stderr)
    return 0 if all(c[s] == 0 for s in sweep.STATUSES if s not in sweep.COMPLETE) else 1


def cmd_report(a) -> int:
    """Run every scenario (on the engine) and write report.md, report.json and PNGs."""
    from drive_ros import report

    scheduler = _scheduler(a.scheduler)
    if scheduler and a.jobs is not None:
        _fail("report: --jobs sizes the local cluster; with --scheduler the cluster's workers "
              "run the scenarios")
    directory = report.scenario_dir()
    files = report.select(directory, a.only)
    if not files:
        _fail(f"--only {a.only!r} matches no scenario in {directory}")
    try:
        report.load_all(files)
    except scenario_mod.ScenarioError as exc:
        _fail(str(exc))
    out = Path(a.out) if a.out else Path("out") / "report"
    _check_out(out, a.force)
    jobs = None if scheduler else min(a.jobs or report.default_jobs(), MAX_JOBS, len(files))
    engine = _engine_ready(_start_engine(jobs, scheduler, ("drive_ros.report",)))
    try:
        _prepare_out(out, a.force)
        print(f"drive-ros: report of {len(files)} scenarios, {engine.where()} of "
              f"{engine.threads()} workers -> {out}", file=sys.stderr)

        def progress(k, n, res, elapsed):
            state = "FAILED" if res["error"] else "done"
            took = "" if res["seconds"] is None else f" in {res['seconds']:.1f} s"
            print(f"drive-ros: progress {k}/{n} scenarios: {res['name']} {state}{took} "
                  f"({elapsed:.1f} s elapsed)", file=sys.stderr)

        rep = report.run_report(files, out, engine.threads(), progress=progress, engine=engine)
    finally:
        engine.close()
    rows = rep["comparisons"]
    print(f"drive-ros: wrote {out / 'report.md'}: {rep['headline']}; {len(rows)} rows, "
          f"{len(rep['failed'])} failed runs, {rep['wall_time_s']:.1f} s", file=sys.stderr)
    for s in rep["scenarios"]:
        if s["error"]:
            print(f"drive-ros: {s['name']} failed:\n{s['error']}", file=sys.stderr)
    return 1 if rep["failed"] else 0


def cmd_play(a) -> int:
    """Republish a bag in this process (ROS_DOMAIN_ID as set by the user); the player node
    checks the bag first (exit 2 with one line if it cannot be read)."""
    _env_domain_id()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from drive_ros.nodes.base import spin_nodes
    from drive_ros.nodes.player import player

    params = {"bag_dir": a.bag, "rate": a.rate, "loop": a.loop,
              "wait_for_subscribers": a.wait_for_subscribers, "start_offset": a.start_offset,
              "delay": a.delay, "clock": a.clock, "clock_topics_all": a.clock_topics_all,
              "clock_from_drive": a.clock_from_drive}
    if a.topics:
        params["topics"] = a.topics
    if a.remap:
        params["remap"] = a.remap
    return spin_nodes([player(params)], ["drive-ros-play"])


def cmd_regress(a) -> int:
    """Exit 0: the controller reproduces the recorded commands bit for bit; 1: it differs;
    2: the bag or the scenario cannot be read, or does not match the recorded run.

    The bag's run directory is data: a plug-in it names is never imported; the class is the
    one of ``--controller`` (:func:`drive_ros.core.control.contract.plugins_only`)."""
    from drive_ros.bag.reader import BagError
    from drive_ros.core.control.contract import plugins_only
    from drive_ros.regress import regress
    from drive_ros.service import carried_scenario, no_scenario

    bag = Path(a.bag)
    carried = carried_scenario(bag)
    if not (a.scenario or carried):
        _fail(f"regress: {no_scenario(bag)}")
    path = paths.scenario(a.scenario) if a.scenario else carried
    given = [f"controller.custom.class={json.dumps(a.controller)}"] if a.controller else []
    with plugins_only(*([a.controller] if a.controller else [])):
        try:
            sc = scenario_mod.load(path, (a.set or []) + given)
        except scenario_mod.ScenarioError as exc:
            _scenario_fail(path, exc)
        recorded = None
        if a.scenario and carried:
            try:
                recorded = scenario_mod.load(carried)
            except scenario_mod.ScenarioError:
                pass  # then only the bag's own facts are checked
        from drive_ros.core.kinds import controller_kind

        plugin = controller_kind(sc).plugin
        if a.controller and not plugin:
            _fail(f"regress: --controller names a plug-in class, but the run's controller is "
                  f"{sc.controller.type} (controller.type)")
        if plugin and not a.controller:
            _fail(f"regress: the run's controller is a plug-in "
                  f"({_text(sc.controller.custom.class_)}); a class named by a file "
                  f"read is never imported: name it with --controller FILE.py:Class or "
                  f"module:Class")
        _bag_or_fail(bag)
        try:
            report = regress(sc, bag, recorded)
        except (BagError, ValueError) as exc:
            _fail(f"regress: {exc}")
    print(json.dumps(report, indent=2))
    return 0 if report["identical"] else 1


FIGURES = {  # pole-map panels of the seed's figures (drive_ros.core.analysis.deadbeat_loop)
    "2.7": [{"kind": "pi", "plant": "exact"}],
    "4.2": [{"q": 1.0}, {"q": 1.0, "estimator": True, "T_LP": "fast"},
            {"q": 1.0, "estimator": True, "T_LP": "fast", "response": "disturbance"},
            {"q": 1.0, "estimator": True, "T_LP": 2e-3}],
    "4.5": [{"q": 0.0, "estimator": True, "T_LP": "fast"},
            {"q": 0.0, "estimator": True, "T_LP": "fast", "response": "disturbance"}],
    "4.9": [{"q": 0.5}, {"q": 0.5, "estimator": True, "T_LP": "fast"},
            {"q": 0.5, "estimator": True, "T_LP": "fast", "response": "disturbance"},
            {"q": 0.5, "estimator": True, "T_LP": 2e-3}],
}


def cmd_analyze(a) -> int:
    """Closed-loop analysis of one axis (RL plant, two-step delay): poles, limits, pole maps.

    One discretization for both laws: the plant is the exact zero-order hold (what the bench
    simulates); the limit with the seed's Euler plant is given beside it."""
    import numpy as np

    from drive_ros.core.analysis import deadbeat_loop as dl
    from drive_ros.core.analysis import pi_loop
    from drive_ros.core.analysis.closed_form import PLANT

    T_s, R, L = a.T_s, a.R, a.L
    T_LP = None if a.T_LP in ("none", "0") else 3 * T_s if a.T_LP == "fast" else float(a.T_LP)
    L_hat, R_hat = a.L_ratio * L, a.R_ratio * R
    if a.T_f != 0.0 and (a.controller != "pi" or not a.T_f > 0.0):
        _fail(f"--T-f: a measurement filter > 0 s, for pi only, got {a.T_f} ({a.controller})")
    if a.controller == "pi":
        num, den = pi_loop.pi_closed_loop(T_s, R, L, L_hat, R_hat, a.two_dof, plant=PLANT,
                                          T_f=a.T_f)
        limit = pi_loop.stability_limit(T_s, R, L, plant=PLANT, T_f=a.T_f)
        limit_euler = pi_loop.stability_limit(T_s, R, L, plant="euler")
        overshoot = 100.0 * (float(np.max(pi_loop.step_response(num, den, 4000))) - 1.0)
        report = {"controller": "pi (symmetric optimum)", "two_dof": a.two_dof,
                  "measurement_filter_s": a.T_f, "step_overshoot_pct": max(0.0, overshoot)}
    else:
        est = not a.no_estimator
        T_LP = T_LP if est else None
        args = (T_s, R, L, R_hat, L_hat, a.q, est, T_LP)
        num, den = dl.deadbeat_tf(*args, plant=PLANT)
        limit, limit_euler = (dl.stability_limit("L_hat_over_L", T_s, R, L, R_hat, L, a.q, est,
                                                 T_LP, plant=p) for p in (PLANT, "euler"))
        report = {"controller": "deadbeat", "q": a.q, "estimator": est, "T_LP_s": T_LP,
                  "steady_state_ratio": dl.steady_state_ratio(*args)}
        if est:
            report["estimator_poles"] = [str(p) for p in dl.estimator_poles(T_s, T_LP)]
            report["estimator_poles_real"] = bool(dl.estimator_poles_real(T_s, T_LP))
    p = np.roots(den)
    report.update({"T_s": T_s, "R": R, "L": L, "L_hat_over_L": a.L_ratio,
                   "R_hat_over_R": a.R_ratio,
                   "plant_discretization": f"{PLANT} zero-order hold (as the bench simulates) "
                                           "for poles, limit and step response; "
                                           "stability_limit_euler: the seed's Euler plant "
                                           "(no filter)",
                   "poles": [str(complex(z)) for z in p],
                   "max_pole_radius": float(np.max(np.abs(p))),
                   "stability_limit_L_hat_over_L": limit,
                   "stability_limit_euler": limit_euler,
                   "step_response": pi_loop.step_response(num, den, a.samples).tolist()})
    if a.pole_map:
        fig = a.figure or ("2.7" if a.controller == "pi" else None)
        cases = [dict(c, T_LP=3 * T_s if c.get("T_LP") == "fast" else c.get("T_LP"), plant=PLANT)
                 for c in FIGURES[fig]] if fig else [
            {"q": a.q, "estimator": not a.no_estimator, "T_LP": T_LP, "plant": PLANT}]
        dl.pole_map_png(a.pole_map, cases, f"Fig. {fig}" if fig else "pole map", T_s=T_s, R=R,
                        L=L, ratios=np.linspace(0.2, a.max_ratio, 60))
        report["pole_map"] = a.pole_map
    print(json.dumps(report, indent=2))
    return 0


def cmd_efficiency(a) -> int:
    """Fig. 6.1-6.3 (drive_ros.efficiency_figures, imported here: it loads numpy and scipy)."""
    from drive_ros import efficiency_figures

    return efficiency_figures.cmd_efficiency(a)


def build_parser() -> argparse.ArgumentParser:
    """The command line; every option is checked by its type (exit 2, one line, nothing
    written)."""
    seed = _number(int, 0, 2**63 - 1)
    jobs = _number(int, 1, MAX_JOBS)
    wait = _number(int, 0, MAX_WAIT)
    sweep_bags = ("none", "failed", "all")
    ap = _Parser(prog="drive-ros", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scenario, record a bag, print the summary")
    r.add_argument("scenario", help="scenario file, or a name in config/scenarios")
    r.add_argument("--out", type=_dir_out, help="output directory (default out/<scenario name>)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", type=_assignment,
                   help="override a scenario field, e.g. controller.scale.L_q=2")
    r.add_argument("--seed", type=seed, help="random seed (overrides the scenario's)")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--single-process", action="store_true",
                   help="all nodes in one process (one executor)")
    g.add_argument("--in-process", action="store_true",
                   help="no ROS graph: the core stepper, same numbers and bag")
    r.add_argument("--domain-id", type=_number(int, 0, 232), metavar="0..232",
                   help="ROS_DOMAIN_ID (default: a free one)")
    r.add_argument("--wait-for-publishers", type=wait, default=0, metavar="N",
                   help="start when N publishers of the reference the graph reads (torque_ref, "
                        "or speed_ref in speed control) have matched, e.g. a `ros2 topic pub` "
                        "started first")
    r.add_argument("--real-time-factor", type=float, default=0.0, metavar="R",
                   help="simulated time advances at most R times wall time (1: real time); "
                        "default 0: as fast as possible")
    r.add_argument("--references-from", type=_bag, metavar="BAG",
                   help="the torque_ref (speed control: speed_ref) messages recorded in BAG "
                        "as the scenario's reference profile, at the periods they were applied")
    r.add_argument("--until-stopped", action="store_true",
                   help="run until Ctrl-C/SIGTERM (duration: null); send references with "
                        "`ros2 topic pub` meanwhile")
    r.add_argument("--namespace", metavar="NS",
                   help="run the drive under this ROS namespace (topics, /clock as NS/clock)")
    r.add_argument("--network", choices=("host", "any"), default="host",
                   help="host (default): DDS stays on this host (shared memory and loopback "
                        "only); any: the ROS 2 defaults, for a graph spread over hosts")
    r.add_argument("--external", choices=("controller",),
                   help="a node of your own plays this role (controller.external=true); the "
                        "CLI prints what to start, in which ROS_DOMAIN_ID")
    r.add_argument("--force", action="store_true",
                   help="replace a non-empty output directory that drive-ros made")
    r.set_defaults(func=cmd_run)
    i = sub.add_parser("info", help="check a bag: its state (complete, incomplete, damaged: "
                                    "where), topics, counts, rates and duration")
    i.add_argument("bag", type=_bag)
    i.add_argument("--json", action="store_true", help="print JSON instead of the table")
    i.set_defaults(func=cmd_info)
    p = sub.add_parser("plot", help="plot a bag to PNG")
    p.add_argument("bag", type=_bag)
    p.add_argument("--out", required=True, type=_file_out)
    p.add_argument("--scenario", help=SCENARIO_HELP)
    p.add_argument("--title", help="replaces the title (default: scenario and what was changed)")
    p.add_argument("--window", metavar="T0,T1",
                   help="zoom to t0..t1 (s), or 'step': around the reference step")
    p.set_defaults(func=cmd_plot)
    w = sub.add_parser("sweep", help="run scenario variants over a grid and/or Monte-Carlo "
                                     "samples, on a local or dask cluster")
    w.add_argument("scenario")
    w.add_argument("--grid", action="append", metavar="KEY=V1,V2,...", type=_grid_axis,
                   help="one axis of the grid, e.g. controller.scale.L_q=1,1.5,2")
    w.add_argument("--sample", action="append", metavar="KEY=DIST", type=_assignment,
                   help="a sampled key: uniform(a,b), normal(mu,sigma) or choice(v1,v2,...), "
                        "e.g. controller.scale.L_q=normal(1,0.05)")
    w.add_argument("--samples", type=_number(int, 1, MAX_POINTS), metavar="N",
                   help="samples drawn (per grid point) with --sample")
    w.add_argument("--set", action="append", metavar="KEY=VALUE", type=_assignment)
    w.add_argument("--seed", type=seed, help="grid: the run seed of every point; with "
                                             "--sample: the study seed (default 0)")
    w.add_argument("--jobs", type=jobs, help="worker processes of the local cluster (default 2)")
    w.add_argument("--scheduler", type=_address, metavar="ADDRESS",
                   help=f"run on this dask cluster (default: ${SCHEDULER_ENV}, else a local "
                        "cluster of --jobs processes)")
    w.add_argument("--bags", choices=sweep_bags, default="none",
                   help="bags to keep: none (default), failed (points that did not end ok), all")
    w.add_argument("--format", choices=("parquet", "csv"), default="parquet",
                   help="the stream of rows: points.parquet/ (default) or points.csv")
    w.add_argument("--resume", action="store_true",
                   help="continue an interrupted sweep in --out (its finished points are kept)")
    w.add_argument("--out", type=_dir_out, help="output directory (default out/sweep_<scenario>)")
    w.add_argument("--force", action="store_true",
                   help="replace a non-empty output directory that drive-ros made")
    w.set_defaults(func=cmd_sweep)
    rp = sub.add_parser("report", help="run every scenario and write a Markdown report with "
                                       "figures and the seed's numbers beside ours")
    rp.add_argument("--out", type=_dir_out, help="output directory (default out/report)")
    rp.add_argument("--jobs", type=jobs, help="worker processes of the local cluster (default: "
                                              "the usable CPUs)")
    rp.add_argument("--scheduler", type=_address, metavar="ADDRESS",
                    help=f"run on this dask cluster (default: ${SCHEDULER_ENV}, else local)")
    rp.add_argument("--only", metavar="PATTERN", type=_patterns,
                    help="only these scenarios: comma-separated globs or substrings of the name")
    rp.add_argument("--force", action="store_true",
                    help="replace a non-empty output directory that drive-ros made")
    rp.set_defaults(func=cmd_report)
    e = sub.add_parser("efficiency", help="analysis figures of chapter 6 (Fig. 6.1-6.3): "
                                          "losses vs flux, optimal flux trajectories")
    e.add_argument("--out", required=True, metavar="DIR", type=_dir_out,
                   help="output directory for fig6_1.png, fig6_2.png, fig6_3.png, efficiency.json")
    e.set_defaults(func=cmd_efficiency)
    pl = sub.add_parser("play", help="republish a bag, like ros2 bag play")
    pl.add_argument("bag", type=_bag)
    pl.add_argument("--rate", type=_number(float, 0.0), default=1.0,
                    help="pace vs wall time; 0 = max speed")
    pl.add_argument("--topics", nargs="+", type=_topic, help="only these topics")
    pl.add_argument("-m", "--remap", action="append", type=_remap, metavar="FROM:=TO",
                    help="publish the bag's topic FROM (or /clock) as TO, e.g. "
                         "/t1/torque_ref:=/d5/torque_ref (repeatable)")
    pl.add_argument("--loop", action="store_true",
                    help="play again from the start at the end, until stopped")
    pl.add_argument("--wait-for-subscribers", type=wait, default=0, metavar="N",
                    help="also wait for N matched subscriptions on the played topics together")
    pl.add_argument("--start-offset", type=_number(float, 0.0), default=0.0, metavar="S",
                    help="start this many seconds into the bag")
    pl.add_argument("-d", "--delay", type=_number(float, 0.0), default=0.0, metavar="S",
                    help="sleep this many seconds before playing (each loop)")
    pl.add_argument("--clock", type=_number(float, 0.0, 1e6, lo_open=True), nargs="?",
                    const=40.0, default=0.0, metavar="HZ",
                    help="publish the playback time on /clock at HZ (default 40)")
    pl.add_argument("--clock-topics-all", action="store_true",
                    help="publish /clock (the log time) before each message with a new one")
    pl.add_argument("--clock-from-drive", action="store_true",
                    help="into a running drive: publish each message once the drive's /clock "
                         "reaches its log time (not paced by wall time; README, play)")
    pl.set_defaults(func=cmd_play)
    rc = sub.add_parser("recover", help="write a complete bag (footer, summary, "
                                        "metadata.yaml) from what can be read of an "
                                        "unfinished or damaged one")
    rc.add_argument("bag", type=_bag)
    rc.add_argument("--out", type=_dir_out, help="new bag directory (default BAG_recovered)")
    rc.set_defaults(func=cmd_recover)
    g2 = sub.add_parser("regress", help="replay a bag's measurements into a controller, open "
                                         "loop, and compare its commands with the recorded ones")
    g2.add_argument("bag", type=_bag)
    g2.add_argument("--scenario", help=SCENARIO_HELP)
    g2.add_argument("--set", action="append", metavar="KEY=VALUE", type=_assignment,
                    help="change the controller, e.g. controller.scale.L_q=1.1")
    g2.add_argument("--controller", metavar="FILE.py:Class", type=_plugin,
                    help="the plug-in class of a controller.type custom run (never taken from "
                         "the bag's scenario.yaml): FILE.py:Class, module:Class or an entry "
                         "point")
    g2.set_defaults(func=cmd_regress)
    an = sub.add_parser("analyze", help="closed-loop transfer functions, poles, stability limit")
    ratio = _number(float, 0.0, 1e3, lo_open=True)
    an.add_argument("controller", choices=("pi", "deadbeat"))
    an.add_argument("--q", type=_number(float, 0.0, 1.0), default=0.5)
    an.add_argument("--no-estimator", action="store_true")
    an.add_argument("--T-LP", dest="T_LP", default="fast",
                    type=_number(float, 0.0, 1.0, special=("fast", "none")),
                    help="estimator low-pass (s), 'fast' = 3 T_s (default), 'none' = α = 1")
    an.add_argument("--L-ratio", type=ratio, default=1.0, help="L̂/L")
    an.add_argument("--R-ratio", type=ratio, default=1.0, help="R̂/R")
    an.add_argument("--two-dof", action="store_true")
    an.add_argument("--T-f", dest="T_f", type=_number(float, 0.0, 1.0), default=0.0,
                    help="pi: first-order current-measurement filter (s); "
                         "output = measured current")
    an.add_argument("--T-s", dest="T_s", type=_number(float, 1e-6, 1e-2), default=62.5e-6)
    an.add_argument("--R", type=_number(float, 0.0, 1e6), default=0.92,
                    help="plant resistance (Ω), Table B.1")
    an.add_argument("--L", type=_number(float, HENRY, 1e6), default=7.2e-3,
                    help="plant inductance (H), q axis")
    an.add_argument("--samples", type=_number(int, 1, 100_000), default=20,
                    help="step response samples to print")
    an.add_argument("--pole-map", metavar="PNG", type=_file_out,
                    help="write a pole map over L̂/L")
    an.add_argument("--figure", choices=sorted(FIGURES), help="panels of a seed figure")
    an.add_argument("--max-ratio", type=_number(float, 0.2, 1e3, lo_open=True), default=2.5,
                    help="largest L̂/L in the pole map")
    an.set_defaults(func=cmd_analyze)
    s = sub.add_parser("list", help="list the scenarios in config/scenarios")
    s.set_defaults(func=cmd_list)
    return ap


def main(argv=None) -> None:
    """Run a command. Ctrl-C outside a run's own handling is one line, exit 130; a closed
    stdout (``drive-ros info BAG | head``) ends the command silently, as coreutils do."""
    try:
        a = build_parser().parse_args(argv)
        code = a.func(a)
        sys.stdout.flush()
    except KeyboardInterrupt:
        print("drive-ros: interrupted", file=sys.stderr)
        code = 128 + signal.SIGINT
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at exit
        code = 128 + signal.SIGPIPE
    raise SystemExit(code)


def entry() -> NoReturn:
    """The ``drive-ros`` command (and ``python -m drive_ros.cli``): :func:`main`, then the exit
    without the interpreter's teardown (``drive_ros._exit.finish``: 0.3–0.5 s after a sweep).
    An exception that escapes :func:`main` is reported and exits 1, as Python does."""
    try:
        main()
    except SystemExit as stop:
        code = stop.code
    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    finish(code)


if __name__ == "__main__":
    entry()
