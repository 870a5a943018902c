"""``drive-ros``: run scenarios, inspect and plot bags.

Exit codes: 0 success, 1 run fault (timeout, lost messages, node error), 2 bad input (scenario,
override, arguments) — in that case nothing was started and nothing was written.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from drive_ros import paths
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.bench import ControllerError, compute_time_stats, n_periods

EXIT_BAD_INPUT = 2


def _fail(msg: str, code: int = EXIT_BAD_INPUT):
    print(f"drive-ros: error: {msg}", file=sys.stderr)
    raise SystemExit(code)


def _prepare_out(out: Path, force: bool) -> None:
    if out.exists() and any(out.iterdir()):
        if not force:
            _fail(f"output directory {out} exists and is not empty (use --force to replace it)")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def cmd_run(a) -> int:
    path = paths.scenario(a.scenario)
    try:
        sc = scenario_mod.load(path, a.set or [], a.seed)
    except scenario_mod.ScenarioError as exc:
        _fail(f"scenario {path}: {exc}")
    out = Path(a.out) if a.out else Path("out") / sc["name"]
    _prepare_out(out, a.force)
    resolved = out / "scenario.yaml"
    resolved.write_text(scenario_mod.dump(sc))
    mode = "in-process" if a.in_process else "single-process" if a.single_process else \
        "multi-process"
    K = n_periods(sc)
    print(f"drive-ros: {sc['name']}: {K} periods of {sc['T_s'] * 1e6:g} µs "
          f"({sc['duration'] * 1e3:g} ms simulated), {mode} graph -> {out}", file=sys.stderr)
    from drive_ros import launcher

    t0 = time.monotonic()
    nodes = {}
    if a.in_process:
        def progress(k, n):
            print(f"drive-ros: progress {k}/{n} periods", file=sys.stderr)
        t_loop = time.monotonic()
        try:
            bench = launcher.run_in_process(sc, out / "bag", progress=progress)
        except ControllerError as exc:  # a plug-in failed: the bag is closed before its period
            bench, nodes = None, {"roles": {"controller": {"fault": str(exc)}}}
        loop_s = time.monotonic() - t_loop
        # a protection trip or a failed controller is a run fault
        code = 1 if bench is None or bench.plant.fault is not None else 0
        run_faults = []
        budget = sc["T_s"] - sc["sensor"]["conversion_time"]
        compute = compute_time_stats(bench.controller.compute_ns, budget) if bench else {}
    else:
        run_faults = []  # process-level faults seen by the launcher (a node killed, ...)
        code = launcher.run_graph(sc, resolved, out, single_process=a.single_process,
                                  domain_id=a.domain_id, faults=run_faults,
                                  wait_for_publishers=a.wait_for_publishers)
        report = out / "nodes.json"
        if report.exists():
            nodes = json.loads(report.read_text())
        loop_s = float(nodes.get("roles", {}).get("plant", {}).get("loop_wall_s", "nan"))
        ctrl = nodes.get("roles", {}).get("controller", {})
        compute = {k.split("/", 1)[1]: float(v) for k, v in ctrl.items()
                   if k.startswith("compute/")}
    wall = time.monotonic() - t0
    if not (out / "bag" / "metadata.yaml").exists():
        partial = list((out / "bag").glob("*.mcap")) if (out / "bag").is_dir() else []
        what = (f"bag {out / 'bag'} not closed (readable up to its last complete chunk)"
                if partial else "no bag written")
        print(f"drive-ros: run failed (exit {code}), {what}; {'; '.join(run_faults)}",
              file=sys.stderr)
        return code or 1
    summary = make_summary(sc, out / "bag", mode, wall, loop_s, compute, nodes, code,
                           run_faults=run_faults, overrides=a.set or [])
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    if summary.get("fault") is not None or summary["faults"]:
        f = summary.get("fault")
        value = (f": {f['value']:.6g} {f['unit']} > {f['threshold']:.6g} {f['unit']}"
                 if f and f["unit"] else "")
        first = (f"{f['kind']} at t = {f['t_s']:.6g} s (period {f['period']}){value}, safe "
                 f"state {f['safe_state']}" if f else
                 "; ".join(map(str, summary["faults"].values())))
        if f and "controller" in summary["faults"]:  # the watchdog after a failed controller
            first += f"; controller: {summary['faults']['controller']}"
        print(f"drive-ros: FAULT: {first}; exit {code or 1}; bag {out / 'bag'} is complete up "
              f"to the end of the run", file=sys.stderr)
    return code


def make_summary(sc, bag_dir: Path, mode: str, wall: float, loop_s: float, compute: dict,
                 nodes: dict, code: int, run_faults: list | None = None,
                 overrides=()) -> dict:
    """summary.json: wall time includes start-up and discovery; the loop rate excludes them.

    ``fault``: the bag's ``fault`` record (kind, time, period, value, threshold, safe state) or
    None; ``faults``: the fault text of every node's end marker, and the launcher's
    (``run_faults``: nodes that died); ``overrides``: the run's ``key=value`` (the plot titles)."""
    from drive_ros.bag.reader import read_signals
    from drive_ros.core.topics import FAULT_CODES
    from drive_ros.report import build_summary

    signals = read_signals(bag_dir)
    summary = build_summary(sc, signals, mode, wall, loop_s, compute, nodes, code, bag_dir)
    if run_faults:
        summary["faults"]["launcher"] = "; ".join(run_faults)
    fault = None
    rec = signals.get("fault")
    if rec is not None and len(rec["t"]):
        kinds = {v: k for k, v in FAULT_CODES.items()}
        t_ns = int(rec["t"][0])
        kind = kinds.get(int(rec["x"][0]), "unknown")
        unit = {"overcurrent": "A", "overvoltage": "V"}.get(kind)
        fault = {"kind": kind, "t_s": t_ns * 1e-9, "period": t_ns // round(sc["T_s"] * 1e9),
                 "value": float(rec["y"][0]) if unit else None,
                 "threshold": float(rec["z"][0]) if unit else None, "unit": unit,
                 "safe_state": sc["protection"]["safe_state"]}
    summary["fault"] = fault
    summary["overrides"] = list(overrides)
    return summary


def cmd_info(a) -> int:
    from drive_ros.bag.reader import bag_info

    print(json.dumps(bag_info(a.bag), indent=2, default=str))
    return 0


def cmd_plot(a) -> int:
    """PNG of a bag; the scenario and the overrides come from its run directory."""
    from drive_ros.api import load_bag

    window = a.window
    if window not in (None, "step"):
        try:
            window = tuple(float(x) for x in window.split(","))
        except ValueError:
            window = ()
        if len(window) != 2 or not window[0] < window[1]:
            _fail(f"--window: expected t0,t1 in s with t0 < t1, or 'step', got {a.window!r}")
    if not Path(a.bag).is_dir():
        _fail(f"bag {a.bag} does not exist")
    try:
        res = load_bag(a.bag)
    except scenario_mod.ScenarioError as exc:
        _fail(f"scenario.yaml beside {a.bag}: {exc}")
    out = res.plot(Path(a.out), window=window, title=a.title)
    print(f"drive-ros: wrote {out}", file=sys.stderr)
    return 0


def cmd_list(_a) -> int:
    bad = 0
    for p in sorted((paths.config_dir() / "scenarios").glob("*.yaml")):
        try:
            print(f"{p.stem:32s} {scenario_mod.load(p)['reproduces']}")
        except scenario_mod.ScenarioError as exc:
            bad += 1
            print(f"{p.stem:32s} INVALID: {exc}")
    return EXIT_BAD_INPUT if bad else 0


def cmd_sweep(a) -> int:
    from drive_ros import sweep

    path = paths.scenario(a.scenario)
    try:
        grid = sweep.parse_grid(a.grid)
        n = len(sweep.variants(path, grid, a.set or [], a.seed))
    except scenario_mod.ScenarioError as exc:
        _fail(f"scenario {path}: {exc}")
    out = Path(a.out) if a.out else Path("out") / f"sweep_{Path(path).stem}"
    _prepare_out(out, a.force)
    print(f"drive-ros: sweep of {path.stem}: {n} variants, {a.jobs} processes -> {out}",
          file=sys.stderr)
    rows = sweep.run_sweep(path, grid, out, a.set or [], a.seed, a.jobs, progress=lambda k, n:
                           print(f"drive-ros: progress {k}/{n} variants", file=sys.stderr))
    print((out / "sweep.md").read_text(), end="")
    return 0 if rows else 1


def cmd_report(a) -> int:
    """Run every scenario (in parallel processes) and write report.md, report.json and PNGs."""
    from drive_ros import report

    if a.jobs is not None and a.jobs < 1:
        _fail("--jobs must be >= 1")
    jobs = a.jobs or report.default_jobs()
    directory = report.scenario_dir()
    files = report.select(directory, a.only)
    if not files:
        _fail(f"--only {a.only!r} matches no scenario in {directory}")
    try:
        report.load_all(files)
    except scenario_mod.ScenarioError as exc:
        _fail(str(exc))
    out = Path(a.out) if a.out else Path("out") / "report"
    _prepare_out(out, a.force)
    print(f"drive-ros: report of {len(files)} scenarios, {jobs} processes -> {out}",
          file=sys.stderr)

    def progress(k, n, res, elapsed):
        state = "FAILED" if res["error"] else "done"
        print(f"drive-ros: progress {k}/{n} scenarios: {res['name']} {state} in "
              f"{res['seconds']:.1f} s ({elapsed:.1f} s elapsed)", file=sys.stderr)

    rep = report.run_report(files, out, jobs, progress=progress)
    rows = rep["comparisons"]
    print(f"drive-ros: wrote {out / 'report.md'}: {sum(r['within'] for r in rows)} of "
          f"{len(rows)} seed values within tolerance, {len(rep['failed'])} failed runs, "
          f"{rep['wall_time_s']:.1f} s", file=sys.stderr)
    for s in rep["scenarios"]:
        if s["error"]:
            print(f"drive-ros: {s['name']} failed:\n{s['error']}", file=sys.stderr)
    return 1 if rep["failed"] else 0


def cmd_play(a) -> int:
    """Republish a bag with /clock in this process (ROS_DOMAIN_ID as set by the user)."""
    import os

    if not (Path(a.bag) / "metadata.yaml").exists() and not list(Path(a.bag).glob("*.mcap")):
        _fail(f"{a.bag} is not a bag directory")
    if a.rate < 0:
        _fail("--rate must be >= 0")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from drive_ros.nodes.base import spin_nodes
    from drive_ros.nodes.player import PlayerNode

    args = ["drive-ros-play", "--ros-args", "-p", f"bag_dir:={a.bag}", "-p", f"rate:={a.rate}",
            "-p", f"loop:={str(a.loop).lower()}", "-p",
            f"wait_for_subscribers:={a.wait_for_subscribers}"]
    if a.topics:
        args += ["-p", f"topics:={json.dumps(a.topics)}"]
    return spin_nodes([PlayerNode], args)


def cmd_regress(a) -> int:
    """Exit 0: the controller reproduces the recorded commands bit for bit; 1: it differs."""
    from drive_ros.regress import regress

    bag = Path(a.bag)
    path = Path(a.scenario) if a.scenario else bag.parent / "scenario.yaml"
    try:
        sc = scenario_mod.load(path, a.set or [])
    except scenario_mod.ScenarioError as exc:
        _fail(f"scenario {path}: {exc}")
    if not bag.is_dir():
        _fail(f"bag {bag} does not exist")
    report = regress(sc, bag)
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
    """Closed-loop analysis of one axis (RL plant, two-step delay): poles, limits, pole maps."""
    import numpy as np

    from drive_ros.core.analysis import deadbeat_loop as dl
    from drive_ros.core.analysis import pi_loop

    T_s, R, L = a.T_s, a.R, a.L
    T_LP = None if a.T_LP in ("none", "0") else 3 * T_s if a.T_LP == "fast" else float(a.T_LP)
    L_hat, R_hat = a.L_ratio * L, a.R_ratio * R
    if a.controller == "pi":
        num, den = pi_loop.pi_closed_loop(T_s, R, L, L_hat, R_hat, a.two_dof, plant="exact")
        limit = pi_loop.stability_limit(T_s, R, L, plant="exact")
        report = {"controller": "pi (symmetric optimum)", "two_dof": a.two_dof}
    else:
        est = not a.no_estimator
        T_LP = T_LP if est else None
        args = (T_s, R, L, R_hat, L_hat, a.q, est, T_LP)
        num, den = dl.deadbeat_tf(*args)
        limit = dl.stability_limit("L_hat_over_L", T_s, R, L, R_hat, L, a.q, est, T_LP)
        report = {"controller": "deadbeat", "q": a.q, "estimator": est, "T_LP_s": T_LP,
                  "steady_state_ratio": dl.steady_state_ratio(*args)}
        if est:
            report["estimator_poles"] = [str(p) for p in dl.estimator_poles(T_s, T_LP)]
            report["estimator_poles_real"] = bool(dl.estimator_poles_real(T_s, T_LP))
    p = np.roots(den)
    report.update({"T_s": T_s, "R": R, "L": L, "L_hat_over_L": a.L_ratio,
                   "R_hat_over_R": a.R_ratio, "poles": [str(complex(z)) for z in p],
                   "max_pole_radius": float(np.max(np.abs(p))),
                   "stability_limit_L_hat_over_L": limit,
                   "step_response": pi_loop.step_response(num, den, a.samples).tolist()})
    if a.pole_map:
        fig = a.figure or ("2.7" if a.controller == "pi" else None)
        cases = [dict(c, T_LP=3 * T_s if c.get("T_LP") == "fast" else c.get("T_LP"))
                 for c in FIGURES[fig]] if fig else [
            {"q": a.q, "estimator": not a.no_estimator, "T_LP": T_LP}]
        dl.pole_map_png(a.pole_map, cases, f"Fig. {fig}" if fig else "pole map", T_s=T_s, R=R,
                        L=L, ratios=np.linspace(0.2, a.max_ratio, 60))
        report["pole_map"] = a.pole_map
    print(json.dumps(report, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="drive-ros", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scenario, record a bag, print the summary")
    r.add_argument("scenario", help="scenario file, or a name in config/scenarios")
    r.add_argument("--out", help="output directory (default out/<scenario name>)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario field, e.g. controller.scale.L_q=2")
    r.add_argument("--seed", type=int, help="random seed (overrides the scenario's)")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--single-process", action="store_true",
                   help="all nodes in one process (one executor)")
    g.add_argument("--in-process", action="store_true",
                   help="no ROS graph: the core stepper, same numbers and bag")
    r.add_argument("--domain-id", type=int, choices=range(0, 233), metavar="0..232",
                   help="ROS_DOMAIN_ID (default: a free one)")
    r.add_argument("--wait-for-publishers", type=int, default=0, metavar="N",
                   help="start when torque_ref/speed_ref (those the graph reads) have N "
                        "publishers, e.g. a `ros2 topic pub` started first")
    r.add_argument("--force", action="store_true", help="replace a non-empty output directory")
    r.set_defaults(func=cmd_run)
    i = sub.add_parser("info", help="topics, counts and duration of a bag")
    i.add_argument("bag")
    i.set_defaults(func=cmd_info)
    p = sub.add_parser("plot", help="plot a bag to PNG")
    p.add_argument("bag")
    p.add_argument("--out", required=True)
    p.add_argument("--title", help="replaces the title (default: scenario and what was changed)")
    p.add_argument("--window", metavar="T0,T1",
                   help="zoom to t0..t1 (s), or 'step': around the reference step")
    p.set_defaults(func=cmd_plot)
    w = sub.add_parser("sweep", help="run scenario variants over a grid, in parallel processes")
    w.add_argument("scenario")
    w.add_argument("--grid", action="append", required=True, metavar="KEY=V1,V2,...",
                   help="one axis of the grid, e.g. controller.scale.L_q=1,1.5,2")
    w.add_argument("--set", action="append", metavar="KEY=VALUE")
    w.add_argument("--seed", type=int)
    w.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    w.add_argument("--out", help="output directory (default out/sweep_<scenario>)")
    w.add_argument("--force", action="store_true")
    w.set_defaults(func=cmd_sweep)
    rp = sub.add_parser("report", help="run every scenario and write a Markdown report with "
                                       "figures and the seed's numbers beside ours")
    rp.add_argument("--out", help="output directory (default out/report)")
    rp.add_argument("--jobs", type=int, help="parallel processes (default: the usable CPUs)")
    rp.add_argument("--only", metavar="PATTERN",
                    help="only these scenarios: comma-separated globs or substrings of the name")
    rp.add_argument("--force", action="store_true", help="replace a non-empty output directory")
    rp.set_defaults(func=cmd_report)
    from drive_ros import efficiency_figures

    efficiency_figures.add_parser(sub)
    pl = sub.add_parser("play", help="republish a bag with /clock (like ros2 bag play --clock)")
    pl.add_argument("bag")
    pl.add_argument("--rate", type=float, default=1.0, help="pace vs wall time; 0 = max speed")
    pl.add_argument("--topics", nargs="+", help="only these topics")
    pl.add_argument("--loop", action="store_true")
    pl.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                    help="start when every topic has N subscribers")
    pl.set_defaults(func=cmd_play)
    g2 = sub.add_parser("regress", help="replay a bag's measurements into a controller, open "
                                         "loop, and compare its commands with the recorded ones")
    g2.add_argument("bag")
    g2.add_argument("--scenario", help="default: scenario.yaml beside the bag")
    g2.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="change the controller, e.g. controller.scale.L_q=1.1")
    g2.set_defaults(func=cmd_regress)
    an = sub.add_parser("analyze", help="closed-loop transfer functions, poles, stability limit")
    an.add_argument("controller", choices=("pi", "deadbeat"))
    an.add_argument("--q", type=float, default=0.5)
    an.add_argument("--no-estimator", action="store_true")
    an.add_argument("--T-LP", dest="T_LP", default="fast",
                    help="estimator low-pass (s), 'fast' = 3 T_s (default), 'none' = α = 1")
    an.add_argument("--L-ratio", type=float, default=1.0, help="L̂/L")
    an.add_argument("--R-ratio", type=float, default=1.0, help="R̂/R")
    an.add_argument("--two-dof", action="store_true")
    an.add_argument("--T-s", dest="T_s", type=float, default=62.5e-6)
    an.add_argument("--R", type=float, default=0.92, help="plant resistance (Ω), Table B.1")
    an.add_argument("--L", type=float, default=7.2e-3, help="plant inductance (H), q axis")
    an.add_argument("--samples", type=int, default=20, help="step response samples to print")
    an.add_argument("--pole-map", metavar="PNG", help="write a pole map over L̂/L")
    an.add_argument("--figure", choices=sorted(FIGURES), help="panels of a seed figure")
    an.add_argument("--max-ratio", type=float, default=2.5, help="largest L̂/L in the pole map")
    an.set_defaults(func=cmd_analyze)
    s = sub.add_parser("list", help="list the scenarios in config/scenarios")
    s.set_defaults(func=cmd_list)
    return ap


def main(argv=None) -> None:
    a = build_parser().parse_args(argv)
    raise SystemExit(a.func(a))


if __name__ == "__main__":
    main()
