"""Parameter sweeps: many variants of one scenario, in parallel processes, as a table and a plot.

Each variant runs in the in-process stepper (the graph gives the same numbers bit for bit, see the
README), so concurrent variants never share a DDS domain. ``drive-ros sweep`` is the front end.
"""
from __future__ import annotations

import csv
import itertools
import json
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from drive_ros.core import scenario as scenario_mod
from drive_ros.core.metrics import error_growth
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import SIGNALS, step_summary, voltage_summary
from drive_ros.report import fmt

METRICS = ("overshoot", "rise_time", "settling_time", "steady_state_error", "ripple_rms",
           "growth", "stable", "u_applied_max_V")


def parse_grid(items: list[str]) -> list[tuple[str, list]]:
    """``["a.b=1,2,3", ...]`` -> ``[("a.b", [1, 2, 3]), ...]`` (values parsed as YAML)."""
    grid = []
    for item in items:
        if "=" not in item:
            raise scenario_mod.ScenarioError(item, "a grid axis must look like key.path=v1,v2,...")
        key, text = item.split("=", 1)
        values = [scenario_mod.parse_yaml(v, where=key.strip()) for v in text.split(",")
                  if v.strip()]
        if not values:
            raise scenario_mod.ScenarioError(key, "a grid axis needs at least one value")
        grid.append((key.strip(), values))
    return grid


def variants(path, grid, overrides=(), seed=None) -> list[tuple[dict, dict]]:
    """All grid points as ``(point, validated scenario)``; any invalid point fails first."""
    keys = [k for k, _ in grid]
    out = []
    for combo in itertools.product(*(v for _, v in grid)):
        point = dict(zip(keys, combo))
        extra = [f"{k}={json.dumps(v)}" for k, v in point.items()]
        out.append((point, scenario_mod.load(path, [*overrides, *extra], seed)))
    return out


def evaluate(sc: dict) -> dict:
    """Run one variant in the stepper; its step metrics, error growth and peak voltage."""
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    sig = collect.signals()
    step = step_summary(sc, sig)
    row = {k: step.get(k) for k in METRICS[:5]}
    topic, field, ref_topic, ref_field, _ = SIGNALS[sc["metrics"]["signal"]]
    growth = float("nan")
    if "t_step" in step and topic in sig and ref_topic in sig:
        growth = error_growth(sig[topic]["t"] / 1e9, sig[topic][field], sig[ref_topic][ref_field],
                              step["t_step"])
    row["growth"] = growth
    # decaying: the error envelope at least halves from the second to the last quarter (a limit
    # cycle at the voltage limit has growth ≈ 1; grow the window to judge slow decays)
    row["stable"] = bool(growth < 0.5) if math.isfinite(growth) else None
    row["u_applied_max_V"] = voltage_summary(sig).get("u_applied_max_V")
    return row


def run_sweep(path, grid, out: Path, overrides=(), seed=None, jobs: int = 2,
              progress=None) -> list[dict]:
    """Evaluate every grid point; write sweep.csv, sweep.md and sweep.png into ``out``."""
    points = variants(path, grid, overrides, seed)
    rows = []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=ctx) as pool:
        for i, ((point, _), result) in enumerate(zip(points, pool.map(
                evaluate, [sc for _, sc in points]))):
            rows.append({**point, **result})
            if progress is not None:
                progress(i + 1, len(points))
    out.mkdir(parents=True, exist_ok=True)
    keys = [k for k, _ in grid]
    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[*keys, *METRICS])
        w.writeheader()
        w.writerows(rows)
    (out / "sweep.md").write_text(markdown_table(rows, keys))
    from drive_ros.plot import save

    save(sweep_figure(rows, keys, Path(path).stem, overrides), out / "sweep.png")
    return rows


def markdown_table(rows: list[dict], keys: list[str]) -> str:
    cols = [*keys, *METRICS]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def sweep_figure(rows: list[dict], keys: list[str], title: str, overrides=()):
    """Error growth and overshoot over the first grid axis, one line per other combination.

    Growth is drawn on a symmetric-log axis, so a point with zero growth (no error left) stays
    on the plot; null grid values (a default) are labelled with what they mean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drive_ros.plot import axis_label, describe, label

    x_key, rest = keys[0], keys[1:]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in rest), []).append(r)
    xs = list(dict.fromkeys(r[x_key] for r in rows))
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    position = (lambda x: x) if numeric else xs.index  # noqa: E731  (categorical: by order)

    def value(v):
        return np.nan if v is None or not math.isfinite(v) else float(v)

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, layout="constrained")
    for g, rs in groups.items():
        name = ", ".join(label(k, v) for k, v in zip(rest, g)) or None
        x = [position(r[x_key]) for r in rs]
        ax1.plot(x, [value(r["growth"]) for r in rs], "o-", label=name)
        ax2.plot(x, [value(r["overshoot"]) for r in rs], "o-", label=name)
    positive = [r["growth"] for r in rows if r["growth"] is not None and r["growth"] > 0]
    floor = 10.0 ** math.floor(math.log10(min(positive))) if positive else 1.0
    ax1.set_yscale("symlog", linthresh=min(floor, 0.1), linscale=0.5)
    ax1.axhline(1.0, color="k", lw=0.8, label="growth 1: undamped")
    ax1.axhline(0.5, color="k", lw=0.8, ls=":", label="growth 0.5: stable below")
    ax1.set_ylabel("error growth (late / early)")
    ax2.set_ylabel("overshoot (%)")
    ax2.set_xlabel(axis_label(x_key))
    if not numeric:
        ax2.set_xticks(range(len(xs)), [label(x_key, x).split(" = ", 1)[1] for x in xs])
    for ax in (ax1, ax2):
        ax.grid(True, lw=0.4, alpha=0.5)
    ax1.legend(fontsize=8)
    changed = describe(overrides)
    fig.suptitle(f"sweep of {title}" + (f" with {', '.join(changed)}" if changed else ""))
    return fig
