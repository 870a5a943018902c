"""Benchmark: lockstep periods per second of the in-process stepper, the single-process graph and
the multi-process graph, for the demo scenario at 16 kHz (``make bench``), and with
``--controllers`` the compute time of each control law's controller step, with ``--sweeps`` the
throughput of ``drive-ros sweep`` (:func:`sweep_bench`).

Each mode runs ``--repeat`` times; the report gives medians and the ratios to the in-process
stepper, the machine, and writes ``out/bench/bench.json``. Loop rates exclude process start-up and
DDS discovery (the plant times its loop from period 0 to the end). Benchmarks, not timed tests:
these machines are shared and swing ±30 %.

Controller step (``--controllers``): each case of :data:`CONTROLLER_CASES` runs ``--periods``
periods in a fresh process (the in-process stepper, no bag), which returns the wall time of every
controller-stage call (``ControllerStage.compute_ns``: transforms, references and the law) and, for
the IM efficiency optimizer, of every ``EfficiencyOptimizer.step`` call; p50 and p99 per run,
medians over the repeats. A step during which the process was preempted (an involuntary context
switch) is flagged: the report also gives the p99 of the other steps and the preempted share.
``--baseline DIR`` runs every case also with the code of another checkout (``PYTHONPATH=DIR``,
e.g. the main branch), interleaved run by run, so that old and new meet the same load: on a
shared machine, compare the two columns of one run rather than runs of different times.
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

# Run in a fresh process: only APIs that older checkouts have too (the --baseline code). The
# drive_ros package is imported before numpy, as in every process of the bench. Each period also
# records whether the thread was preempted (an involuntary context switch) during the controller
# step; the counter is read outside the timed region.
_STEP_TIMES = """
import json, resource, sys, time
from drive_ros.core import scenario, stepper
path, periods, *sets = sys.argv[1:]
sc = scenario.load(path, sets)
sc = scenario.load(path, [*sets, f"duration={int(periods) * sc['T_s']!r}"])
bench = stepper.Bench(sc)
ctl, opt, preempted, opt_ns = bench.controller, bench.controller.optimizer, [], []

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

ctl.step = timed_stage
if opt is not None:
    opt.step = timed_optimizer
for _ in range(stepper.n_periods(sc)):
    bench.step()
print(json.dumps({"controller": list(ctl.compute_ns), "optimizer": opt_ns,
                  "preempted": preempted}))
"""


def _stats(ns, preempted) -> dict:
    us = np.asarray(ns) / 1e3
    quiet = us[~preempted]
    return {"p50_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "p99_unpreempted_us": float(np.percentile(quiet, 99)) if quiet.size else None,
            "preempted_fraction": float(preempted.mean())}


def step_times(code: Path, name: str, sets, periods: int, work: Path) -> dict:
    """Controller-step statistics (µs) of one fresh run of the scenario ``name`` with the code of
    the checkout ``code``: ``{"controller": ..., "optimizer": ...}`` (the optimizer only for the
    IM efficiency optimizer), each p50, p99, p99 of the steps without preemption and the fraction
    of preempted steps."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(code), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.run([sys.executable, "-c", _STEP_TIMES, str(paths.scenario(name)),
                           str(periods), *sets], capture_output=True, text=True, env=env,
                          cwd=work, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{name} ({code}) failed:\n{proc.stderr[-2000:]}")
    r = json.loads(proc.stdout)
    preempted = np.asarray(r["preempted"], dtype=bool)
    return {part: _stats(r[part], preempted) for part in ("controller", "optimizer") if r[part]}


def controller_bench(repeat: int, periods: int, baseline: Path | None, work: Path) -> dict:
    """Every case of CONTROLLER_CASES ``repeat`` times (with ``baseline``: alternating with the
    baseline code, case by case); medians of p50 and p99 over the runs and p99/p50."""
    codes = {"new": Path(__file__).resolve().parents[1]}
    if baseline is not None:
        codes["old"] = baseline.resolve()
    runs = {label: {k: [] for k in codes} for label in CONTROLLER_CASES}
    for _ in range(repeat):
        for label, (name, sets) in CONTROLLER_CASES.items():
            for k, code in codes.items():
                runs[label][k].append(step_times(code, name, sets, periods, work))
    report = {}
    for label, (name, sets) in CONTROLLER_CASES.items():
        entry = {"scenario": name, "set": list(sets)}
        for k, rs in runs[label].items():
            entry[k] = {part: {q: statistics.median(r[part][q] for r in rs) for q in rs[0][part]
                               if all(r[part][q] is not None for r in rs)} for part in rs[0]}
            for v in entry[k].values():
                v["p99_over_p50"] = v["p99_us"] / v["p50_us"]
        report[label] = entry
        for part in entry["new"]:
            line = f"{label + ('' if part == 'controller' else ' (optimizer alone)'):38s}"
            for k in codes:
                v = entry[k][part]
                line += (f" {k}: p50 {v['p50_us']:6.1f} p99 {v['p99_us']:7.1f} µs "
                         f"(x{v['p99_over_p50']:.1f}; unpreempted p99 "
                         f"{v.get('p99_unpreempted_us', float('nan')):6.1f}, preempted "
                         f"{100 * v['preempted_fraction']:.1f} %)")
            print(line, file=sys.stderr)
    return report


SWEEP_POINTS = 16  # points of the sweep benchmark (a grid over L̂_q/L_q)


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


def run_once(mode: str, scenario: Path, duration: float | None, work: Path) -> dict:
    out = work / f"{mode}-{len(list(work.iterdir()))}"
    cmd = [sys.executable, "-m", "drive_ros.cli", "run", str(scenario), "--out", str(out),
           *(["--set", f"duration={duration}"] if duration else []), *MODES[mode]]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"{mode} run failed:\n{proc.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    return {"loop_periods_per_second": s["loop_periods_per_second"],
            "wall_time_s": s["wall_time_s"],
            "controller_median_us": s["controller_compute_time"].get("median_us")}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(paths.scenario("demo")))
    ap.add_argument("--duration", type=float, default=0.1, help="simulated s per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--controllers", action="store_true",
                    help="also: controller step time of each law (CONTROLLER_CASES, in-process "
                         "stepper, --periods periods each)")
    ap.add_argument("--periods", type=int, default=2000,
                    help="periods per controller run (default 2000)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="with --controllers: also time the code of this checkout, interleaved")
    ap.add_argument("--skip-modes", action="store_true",
                    help="only the controller step (no loop-rate runs)")
    ap.add_argument("--sweeps", action="store_true",
                    help=f"also: sweep throughput with --jobs 1 and 2 ({SWEEP_POINTS} points of "
                         "--sweep-duration s)")
    ap.add_argument("--sweep-duration", type=float, default=0.05,
                    help="simulated s per sweep point (default 0.05)")
    a = ap.parse_args(argv)
    results = {}
    controllers, sweeps = {}, {}
    load = {"start": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        if a.controllers:
            controllers = controller_bench(a.repeat, a.periods, a.baseline, Path(tmp))
        if a.sweeps:
            sweeps = sweep_bench(a.repeat, a.sweep_duration, (1, 2), Path(tmp))
        for mode in () if a.skip_modes else MODES:
            runs = [run_once(mode, Path(a.scenario), a.duration, Path(tmp))
                    for _ in range(a.repeat)]
            rates = [r["loop_periods_per_second"] for r in runs]
            results[mode] = {"median_periods_per_second": statistics.median(rates),
                             "runs_periods_per_second": rates,
                             "median_controller_us": statistics.median(
                                 r["controller_median_us"] for r in runs)}
            print(f"{mode:15s} {results[mode]['median_periods_per_second']:9.0f} periods/s "
                  f"(runs: {', '.join(f'{r:.0f}' for r in rates)}), controller median "
                  f"{results[mode]['median_controller_us']:.1f} µs", file=sys.stderr)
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
              "controllers_in_process": controllers,
              "controller_periods_per_run": a.periods if a.controllers else None,
              "baseline": str(a.baseline) if a.baseline else None, "sweeps": sweeps}
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "bench.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
