"""Benchmark: lockstep periods per second of the in-process stepper, the single-process graph and
the multi-process graph, for the demo scenario at 16 kHz (``make bench``).

Each mode runs ``--repeat`` times; the report gives medians and the ratios to the in-process
stepper, the machine, and writes ``out/bench/bench.json``. Loop rates exclude process start-up and
DDS discovery (the plant times its loop from period 0 to the end). Benchmarks, not timed tests:
these machines are shared and swing ±30 %.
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
from importlib import metadata
from pathlib import Path

from drive_ros import paths

MODES = {"in-process": ["--in-process"], "single-process": ["--single-process"],
         "multi-process": []}
# Controller compute time per machine and law (in-process runs, short durations): scenario names
CONTROLLER_CASES = ("demo", "fig4_10a_mixed_L_nominal", "fig5_9d_mpc_daqp_n3",
                    "fig5_9f_mpc_seed_lp_n3", "fig4_15c_synrm_mtpa_0rpm",
                    "fig4_16c_im_mixed_torque_step_0rpm", "fig4_17a_im_pi_1500rpm_harmonics",
                    "fig6_5a_im_dynamic_torque_step_1_0Nm", "figE_2_fcs_runup_24A_q1_0")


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
                    help="also: controller compute time of each machine/law (in-process, "
                         "CONTROLLER_CASES, 0.05 s simulated each)")
    a = ap.parse_args(argv)
    results = {}
    controllers = {}
    with tempfile.TemporaryDirectory() as tmp:
        if a.controllers:
            for name in CONTROLLER_CASES:
                runs = [run_once("in-process", paths.scenario(name), 0.05, Path(tmp))
                        for _ in range(a.repeat)]
                controllers[name] = {
                    "median_controller_us": statistics.median(r["controller_median_us"]
                                                              for r in runs),
                    "median_periods_per_second": statistics.median(
                        r["loop_periods_per_second"] for r in runs)}
                print(f"{name:40s} controller median "
                      f"{controllers[name]['median_controller_us']:8.1f} µs, "
                      f"{controllers[name]['median_periods_per_second']:7.0f} periods/s",
                      file=sys.stderr)
        for mode in MODES:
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
    base = results["in-process"]["median_periods_per_second"]
    for r in results.values():
        r["ratio_to_in_process"] = r["median_periods_per_second"] / base
    T_s = 62.5e-6
    report = {"scenario": a.scenario, "simulated_s_per_run": a.duration, "repeat": a.repeat,
              "T_s": T_s, "machine": machine(), "results": results,
              "real_time_factor_median": {m: r["median_periods_per_second"] * T_s
                                          for m, r in results.items()},
              "controllers_in_process": controllers}
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "bench.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
