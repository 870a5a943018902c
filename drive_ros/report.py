"""Reproduction report: every scenario run, its figure, and its numbers next to the seed's.

``drive-ros report`` is the front end. Each scenario runs in the in-process stepper (the graph gives
the same numbers bit for bit, see the README) in a pool of spawned processes; each worker writes
its scenario's PNG and returns the summary, which has the layout of summary.json
(:func:`build_summary`, shared with ``drive-ros run``). The comparison table looks every
``seed_values`` entry of a scenario up in that summary by its dotted path: nothing in the report
is typed in, every number on the "ours" side comes from the run.

Marks: ✔ when ``|ours − seed| <= rel_tol·|seed|`` (for a seed value of 0: ``|ours| <= rel_tol``;
for ``bound: at_least`` / ``at_most`` when ours is on the stated side of the seed's bound),
else ✘; a metric that is null (the data did not determine it), missing from the summary or not a
number is a ✘ as well, and the "ours" column says which.
"""
from __future__ import annotations

import fnmatch
import json
import math
import multiprocessing
import os
import re
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from drive_ros import paths
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.bench import compute_time_stats, n_periods

PASS, FAIL = "✔", "✘"


# -- the summary (summary.json layout) --------------------------------------------------------------

def build_summary(sc: dict, signals: dict, mode: str, wall: float, loop_s: float, compute: dict,
                  nodes: dict, code: int, bag) -> dict:
    """summary.json of a run from its signals (``read_signals`` layout, or a SignalCollector's).

    Wall time includes start-up and discovery; the loop rate excludes them. The period count is
    what was recorded (the plant's ``i_s_abc``), not what the scenario planned."""
    from drive_ros.core.summary import figure_summaries, step_summary, voltage_summary

    periods = len(signals.get("i_s_abc", {}).get("t", ()))
    sim = periods * sc["T_s"]
    faults = {r: v.get("fault") for r, v in nodes.get("roles", {}).items() if v.get("fault")}
    return {
        "scenario": sc["name"], "reproduces": sc["reproduces"], "seed_reports": sc["seed_reports"],
        "seed": sc["seed"], "mode": mode, "exit_code": code, "faults": faults,
        "periods": periods, "T_s": sc["T_s"], "simulated_time_s": sim,
        "wall_time_s": wall, "real_time_factor": sim / wall if wall > 0 else None,
        "loop_periods_per_second": periods / loop_s if loop_s > 0 else None,
        "controller_compute_time": compute,
        "step": step_summary(sc, signals),
        "voltage": voltage_summary(signals),
        **figure_summaries(sc, signals),
        "bag": None if bag is None else str(bag),
    }


def run_scenario(sc: dict):
    """Run a validated scenario in the stepper: ``(summary, signals)`` (no bag is written)."""
    from drive_ros.core.stepper import SignalCollector, run

    collect = SignalCollector(sc)
    t0 = time.monotonic()
    bench = run(sc, sink=collect)
    loop_s = time.monotonic() - t0
    compute = compute_time_stats(bench.controller.compute_ns,
                                 sc["T_s"] - sc["sensor"]["conversion_time"])
    signals = collect.signals()
    summary = build_summary(sc, signals, "in-process", time.monotonic() - t0, loop_s, compute,
                            {}, 0, None)
    return summary, signals


def _worker(task: tuple[str, dict, str]) -> dict:
    """Pool worker: run one scenario, write its PNG, return its summary (or the error)."""
    path, sc, out = task
    t0 = time.monotonic()
    try:
        from drive_ros.plot import plot_signals

        summary, signals = run_scenario(sc)
        png = f"{sc['name']}.png"
        plot_signals(signals, Path(out) / png, title=f"{sc['name']}: {sc['reproduces']}")
        return {"name": sc["name"], "path": path, "figure": png, "summary": summary,
                "error": None, "seconds": time.monotonic() - t0}
    except Exception:  # a failing scenario is reported, the others still run
        return {"name": sc["name"], "path": path, "figure": None, "summary": None,
                "error": traceback.format_exc(), "seconds": time.monotonic() - t0}


# -- looking up and comparing ------------------------------------------------------------------------

_MISSING = object()


def lookup(summary: dict, path: str):
    """The value at dotted ``path`` (``ripple.i_q_rms_A``; list items by index, ``a.0``), else
    the ``_MISSING`` sentinel."""
    v = summary
    for part in path.split("."):
        if isinstance(v, dict) and part in v:
            v = v[part]
        elif isinstance(v, list) and part.lstrip("-").isdigit() and -len(v) <= int(part) < len(v):
            v = v[int(part)]
        else:
            return _MISSING
    return v


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def compare(name: str, reproduces: str, quantity: str, entry: dict, summary: dict | None) -> dict:
    """One comparison row: the seed's value against ours (looked up in ``summary``)."""
    seed, tol = float(entry["value"]), float(entry["rel_tol"])
    row = {"scenario": name, "reproduces": reproduces, "quantity": quantity, "seed": seed,
           "rel_tol": tol, "note": entry["note"], "ours": None, "ours_text": None,
           "deviation_pct": None, "within": False, "mark": FAIL}
    ours = _MISSING if summary is None else lookup(summary, quantity)
    if ours is _MISSING:
        row["ours_text"] = "run failed" if summary is None else "missing from the summary"
    elif ours is None:
        row["ours_text"] = "null (not determined by the data)"
    elif isinstance(ours, list):
        row["ours"] = ours
        row["ours_text"] = f"a list of {len(ours)}: give an index ({quantity}.0)"
    elif not _is_number(ours):
        row["ours"] = ours
        row["ours_text"] = f"not a number: {ours!r}"
    else:
        ours = float(ours)
        row["ours"] = ours
        bound = entry.get("bound", "point")
        if seed != 0.0:
            row["deviation_pct"] = (ours - seed) / abs(seed) * 100.0
        if bound == "at_least":  # the seed states a bound ("more than 100 mA")
            row["within"] = ours >= seed
        elif bound == "at_most":  # ("less than 100 mA")
            row["within"] = ours <= seed
        elif seed != 0.0:
            row["within"] = abs(ours - seed) <= tol * abs(seed)
        else:
            row["within"] = abs(ours) <= tol
        row["mark"] = PASS if row["within"] else FAIL
    return row


def comparisons(scenarios: list[dict], results: dict[str, dict]) -> list[dict]:
    """Every ``seed_values`` entry of every scenario, in scenario order."""
    rows = []
    for sc in scenarios:
        res = results.get(sc["name"], {})
        for quantity, entry in sc["seed_values"].items():
            rows.append(compare(sc["name"], sc["reproduces"], quantity, entry,
                                res.get("summary")))
    return rows


# -- Markdown ------------------------------------------------------------------------------------

def fmt(v) -> str:
    """A number as the report prints it (4 significant digits); None/other as text."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _cell(text) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def key_metrics(summary: dict | None) -> str:
    """The few numbers each figure is about, from the summary (the figure summaries it has)."""
    if summary is None:
        return "run failed"
    parts = []
    step = summary.get("step", {})
    if "error" in step:
        if not any(k in summary for k in ("energy", "spectrum")):  # those figures have no step
            parts.append(f"step: {step['error']}")
    else:
        unit = step.get("unit", "")
        parts.append(f"{step['signal']} overshoot {fmt(step.get('overshoot'))} %")
        for key, label in (("rise_time", "rise"), ("settling_time", "settling")):
            v = step.get(key)
            parts.append(f"{label} {fmt(v * 1e3) if v is not None else '–'} ms")
        parts.append(f"steady-state error {fmt(step.get('steady_state_error'))} {unit}")
        if step.get("ripple_rms"):
            parts.append(f"ripple {fmt(step['ripple_rms'])} {unit} RMS (last 20 %)")
    if "ripple" in summary:
        r = summary["ripple"]
        parts.append(r["error"] if "error" in r else
                     f"ripple i_q {fmt(r['i_q_rms_A'] * 1e3)} mA, i_d {fmt(r['i_d_rms_A'] * 1e3)} "
                     f"mA RMS at {fmt(r['i_q_ripple_peak_Hz'])} Hz")
    if "oscillation" in summary:
        o = summary["oscillation"]
        parts.append(o["error"] if "error" in o else
                     f"decay {fmt(o['decay'])}, {o['sign_changes']} sign changes")
    if "ping" in summary:
        p = summary["ping"]
        parts.append(p["error"] if "error" in p else
                     f"ping: u_q {fmt(p['u_q_reaction_fraction'] * 100)} % of U_q")
    if "estimate" in summary:
        e = summary["estimate"]
        parts.append(e["error"] if "error" in e else
                     f"ê_q {fmt(e['e_hat_q_V'])} V, u_Rq {fmt(e['u_R_q_V'])} V")
    if "energy" in summary:
        e = summary["energy"]
        parts.append(e["error"] if "error" in e else
                     f"energy: input {fmt(e['input_J'])} J, controllable losses "
                     f"{fmt(e['controllable_losses_J'])} J")
    if "spectrum" in summary:
        sp = summary["spectrum"]
        parts.append(sp["error"] if "error" in sp else
                     f"i_q ripple peak {fmt(sp['peak_A'])} A at {fmt(sp['peak_Hz'] / 1e3)} kHz, "
                     f"f_sw {fmt(sp.get('switching_frequency_Hz', float('nan')) / 1e3)} kHz, "
                     f"rise {fmt(sp['rise_90_s'] * 1e3)} ms")
    u = summary.get("voltage", {}).get("u_applied_max_V")
    if u is not None:
        parts.append(f"|u| max {fmt(u)} V")
    return "; ".join(parts)


def _signed_pct(v) -> str:
    return "–" if v is None else f"{v:+.1f} %"


def markdown(scenarios: list[dict], results: dict[str, dict], rows: list[dict],
             meta: dict) -> str:
    n_pass = sum(r["within"] for r in rows)
    lines = [
        "# drive_ros reproduction report", "",
        f"{len(scenarios)} scenarios of `config/scenarios/`, each run in the in-process stepper "
        f"(bit-identical to the ROS graph), {meta['jobs']} parallel processes, "
        f"{meta['wall_time_s']:.1f} s. Every number in the \"ours\" columns is read from that run's "
        "summary (`report.json` holds them all, in the layout of `summary.json`).", "",
        "## Scenarios", "",
        "| scenario | reproduces | seed reports | our key metrics |", "|---|---|---|---|",
    ]
    for sc in scenarios:
        res = results.get(sc["name"], {})
        lines.append(f"| [{sc['name']}](#{sc['name']}) | {_cell(sc['reproduces'])} | "
                     f"{_cell(sc['seed_reports'])} | {_cell(key_metrics(res.get('summary')))} |")
    lines += [
        "", "## Seed values side by side", "",
        f"Each scenario's `seed_values`: the value the seed reports, ours from the run's summary at "
        f"that path, deviation = (ours − seed) / |seed|. {PASS}: within the entry's relative "
        f"tolerance, {FAIL}: deviation. {n_pass} of {len(rows)} within tolerance.", "",
        "| scenario | figure ref | quantity | seed value | ours | deviation % | tol % | mark | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ours = fmt(r["ours"]) if r["ours_text"] is None else r["ours_text"]
        lines.append(f"| {r['scenario']} | {_cell(r['reproduces'])} | `{r['quantity']}` | "
                     f"{fmt(r['seed'])} | {_cell(ours)} | {_signed_pct(r['deviation_pct'])} | "
                     f"{r['rel_tol'] * 100:g} | {r['mark']} | {_cell(r['note'])} |")
    if not rows:
        lines.append("| – | – | – | – | – | – | – | – | no seed_values in these scenarios |")
    lines += ["", "## Figures", ""]
    for sc in scenarios:
        res = results.get(sc["name"], {})
        lines += [f"### {sc['name']}", "", f"{_cell(sc['reproduces'])}. Seed: "
                  f"{_cell(sc['seed_reports'])}", ""]
        if res.get("error"):
            lines += ["Run failed:", "", "```", res["error"].rstrip(), "```", ""]
        else:
            lines += [f"Ours: {_cell(key_metrics(res.get('summary')))}.", "",
                      f"![{sc['name']}]({res['figure']})", ""]
    return "\n".join(lines)


# -- the whole report ----------------------------------------------------------------------------

def scenario_dir() -> Path:
    return paths.config_dir() / "scenarios"


def select(directory: Path, only: str | None = None) -> list[Path]:
    """The scenario files of ``directory`` in natural order (fig4_3 before fig4_11), filtered by
    ``only``: comma-separated patterns, each a glob on the file stem (``fig4_1?_*``) or a
    substring of it."""
    files = sorted(directory.glob("*.yaml"), key=lambda f: [
        (0, int(x), "") if x.isdigit() else (1, 0, x) for x in re.split(r"(\d+)", f.stem)])
    if not only:
        return files
    pats = [p.strip() for p in only.split(",") if p.strip()]
    return [f for f in files if any(fnmatch.fnmatchcase(f.stem, p) or p in f.stem for p in pats)]


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def load_all(files: list[Path]) -> list[dict]:
    """Validate every scenario first (a ScenarioError names the file); nothing is run yet.
    Names must be unique: they name the PNGs and the report's rows."""
    out, seen = [], {}
    for f in files:
        try:
            sc = scenario_mod.load(f)
        except scenario_mod.ScenarioError as exc:
            raise scenario_mod.ScenarioError("", f"scenario {f}: {exc}") from None
        if sc["name"] in seen:
            raise scenario_mod.ScenarioError("name", f"{f} and {seen[sc['name']]} are both named "
                                                     f"{sc['name']!r}")
        seen[sc["name"]] = f
        out.append(sc)
    return out


def _cost(sc: dict) -> float:
    """Rough run time, to start the long runs first (the MPC costs ~10x a period of the others)."""
    return n_periods(sc) * (10.0 if sc["controller"]["type"] == "mpc" else 1.0)


def run_report(files: list[Path], out: Path, jobs: int, progress=None) -> dict:
    """Run ``files`` in ``jobs`` processes; write the PNGs, report.md and report.json to ``out``.

    Returns the report dict (that of report.json)."""
    t0 = time.monotonic()
    scenarios = load_all(files)
    out.mkdir(parents=True, exist_ok=True)
    by_name = {sc["name"]: (str(f), sc) for f, sc in zip(files, scenarios)}
    tasks = sorted(((str(f), sc, str(out)) for f, sc in zip(files, scenarios)),
                   key=lambda t: -_cost(t[1]))
    results: dict[str, dict] = {}
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, min(jobs, len(tasks) or 1)),
                             mp_context=ctx) as pool:
        futures = [pool.submit(_worker, t) for t in tasks]
        for k, fut in enumerate(as_completed(futures), 1):
            res = fut.result()
            results[res["name"]] = res
            if progress is not None:
                progress(k, len(tasks), res, time.monotonic() - t0)
    rows = comparisons(scenarios, results)
    wall = time.monotonic() - t0
    meta = {"jobs": jobs, "wall_time_s": wall}
    report = {
        **meta, "scenario_count": len(scenarios),
        "failed": sorted(n for n, r in results.items() if r["error"]),
        "scenarios": [{"name": sc["name"], "path": by_name[sc["name"]][0],
                       "figure": results[sc["name"]]["figure"],
                       "run_seconds": results[sc["name"]]["seconds"],
                       "error": results[sc["name"]]["error"],
                       "seed_values": sc["seed_values"],
                       "summary": results[sc["name"]]["summary"]} for sc in scenarios],
        "comparisons": rows,
    }
    (out / "report.md").write_text(markdown(scenarios, results, rows, meta))
    (out / "report.json").write_text(json.dumps(report, indent=2, ensure_ascii=False))
    return report
