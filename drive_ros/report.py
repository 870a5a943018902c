"""Reproduction report: every scenario run, its figure, and its numbers next to the seed's.

``drive-ros report`` is the front end. Each scenario runs in the in-process stepper (the graph gives
the same numbers bit for bit, see the README) as a task of :mod:`drive_ros.engine` (a local or a
dask cluster); each task plots its scenario and returns the PNG and the summary, which has the
layout of summary.json
(:func:`drive_ros.service.run`, as ``drive-ros run``). The comparison tables look every
``seed_values`` entry of a scenario up in that summary by its dotted path: nothing in the report
is typed in, every number on the "ours" side comes from the run (``analysis.*``: closed forms of
the seed's equations for the scenario's parameters).

Each entry has a class (:data:`CLASSES`), and the report counts them apart, by what the row
tests: ``prediction`` (an emulation result, nothing tuned to this figure or inherited from a fit
on another), ``closed_form`` (the seed's own equations evaluated, no emulation), ``bound`` (the
seed states a side only), ``misprint`` (the seed's number does not follow from its own
equations; ``model`` is the summary path of what they give, also shown beside a prediction),
``calibrated`` (a parameter identified from this or another figure, or chosen to meet it, never
counted as reproduced) and ``identity`` (true by construction for any correct implementation:
shown, never counted). The check follows from the entry:

- point: ✔ when ``|ours − seed| <= rel_tol·|seed|`` (seed 0: ``|ours| <= rel_tol``);
- ``bound: at_least`` / ``at_most``: ✔ when ours is on the stated side of the seed's bound;
- ``relative_to: OTHER``: the ratio ours/ours(OTHER) against the seed's value/value(OTHER), as a
  point check or a bound (where only a ratio is comparable; the seed's value is the ratio itself
  where OTHER has no row of the key: "settling time doubled", "much stronger overshoot");
- ``order: GROUP``: one row per group, ✔ when ours ranks the members as the seed's values (or
  ranks, ``ordinal``) do. A group of variants (all its members variants) is shown beside the
  group of their bases.
- ``over: A, B``: the row is evaluated in this scenario and in A, B (which move a parameter
  the seed does not give); "ours" is the range, ✔ only when every one passes. A ratio row names
  pairs, ``over: A/A_OTHER, B/B_OTHER``; in an ordering group every member names its own runs,
  as many as the others, and the k-th runs of all members are ranked together.

A metric that is null (the data did not determine it), missing from the summary or not a number
is a ✘, and the "ours" column says which.
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import re
import sys
import tempfile
import time
import traceback
from contextlib import nullcontext
from pathlib import Path

import yaml

from drive_ros import paths, service
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.bench import n_periods
from drive_ros.core.model import Scenario
from drive_ros.plot import plot_signals

PASS, FAIL = "✔", "✘"


def run_scenario(sc: Scenario):
    """Run a validated scenario in the stepper: ``(summary, signals)`` (no bag is written)."""
    res = service.run(sc)
    if res.controller_error is not None:
        raise res.controller_error
    return res.summary, res.signals


def _worker(task: tuple[str, dict]) -> dict:
    """Engine task: run one scenario and plot it; its summary and PNG (bytes), or the error."""
    path, sc = task
    t0 = time.monotonic()
    try:
        summary, signals = run_scenario(sc)
        png = f"{sc.name}.png"
        with tempfile.TemporaryDirectory(prefix="drive-ros-report-") as tmp:
            plot_signals(signals, Path(tmp) / png, title=f"{sc.name}: {sc.reproduces}")
            image = (Path(tmp) / png).read_bytes()
        return {"name": sc.name, "path": path, "figure": png, "png": image,
                "summary": summary, "error": None, "seconds": time.monotonic() - t0}
    except Exception:  # a failing scenario is reported, the others still run
        return {"name": sc.name, "path": path, "figure": None, "summary": None,
                "error": traceback.format_exc(), "seconds": time.monotonic() - t0}


# -- looking up and comparing ----------------------------------------------------------------------

_MISSING = object()
CLASSES = ("prediction", "closed_form", "bound", "misprint", "calibrated", "identity")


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


def entry_path(key: str, entry: dict) -> str:
    """The summary path of a ``seed_values`` entry: its ``path``, else its key."""
    return entry.get("path") or key


def _number(summary: dict | None, path: str) -> tuple[float | None, str | None]:
    """``(value, None)`` for a finite number at ``path``, else ``(None, why not)``."""
    v = _MISSING if summary is None else lookup(summary, path)
    if v is _MISSING:
        return None, "run failed" if summary is None else "missing from the summary"
    if v is None:
        return None, "null (not determined by the data)"
    if isinstance(v, list):
        return None, f"a list of {len(v)}: give an index ({path}.0)"
    if not _is_number(v):
        return None, f"not a number: {v!r}"
    return float(v), None


def within(ours: float, ref: float, tol: float, bound: str = "point") -> bool:
    """The mark's rule: ``at_least``/``at_most`` ``ref`` (the seed's bound), else
    ``|ours − ref| <= tol·|ref|`` (for ``ref = 0``: ``|ours| <= tol``)."""
    if bound == "at_least":
        return ours >= ref
    if bound == "at_most":
        return ours <= ref
    return abs(ours - ref) <= (tol * abs(ref) if ref != 0.0 else tol)


def _row(name, reproduces, key: str, entry: dict, check: str) -> dict:
    return {"scenario": name, "reproduces": entry.get("figure") or reproduces, "key": key,
            "quantity": entry_path(key, entry), "class": entry["class"], "check": check,
            "bound": entry.get("bound", "point"),
            "seed": float(entry["value"]), "rel_tol": float(entry["rel_tol"]),
            "note": entry["note"], "calibrated": entry.get("calibrated", ""),
            "ours": None, "ours_text": None, "deviation_pct": None,
            "model": None, "model_path": entry.get("model"), "model_text": None,
            "model_within": None, "seed_vs_model_pct": None, "within": False, "mark": FAIL,
            "over": over_items(entry), "range": None}


def over_items(entry: dict) -> list[str]:
    """The entry's ``over`` items as written (scenario names; ``A/A_OTHER`` pairs of a ratio)."""
    return [n.strip() for n in entry.get("over", "").split(",") if n.strip()]


def over_names(entry: dict) -> list[str]:
    """Every scenario the entry's ``over`` names."""
    return [n.strip() for item in over_items(entry) for n in item.split("/")]


def compare(name: str, reproduces: str, key: str, entry: dict, summary: dict | None,
            over: dict | None = None) -> dict:
    """One row of a single scenario: the seed's value (or bound) against ours at the entry's path.

    With ``model``: also what the seed's own equations give (the summary at ``model``) and
    whether ours agrees with that (``model_within``, same tolerance). ``over``: the summaries of
    the entry's ``over`` scenarios; ✔ only if the check passes in each, ``range`` = (min, max)."""
    bound = entry.get("bound", "point")
    row = _row(name, reproduces, key, entry, bound)
    ours, why = _number(summary, row["quantity"])
    if ours is None:
        row["ours_text"] = why
        return row
    values = [ours]
    for other in row["over"]:
        v, why = _number((over or {}).get(other), row["quantity"])
        if v is None:
            row["ours_text"] = f"{other}: {why}"
            return row
        values.append(v)
    row["ours"] = ours
    if row["seed"] != 0.0:
        row["deviation_pct"] = (ours - row["seed"]) / abs(row["seed"]) * 100.0
    row["within"] = all(within(v, row["seed"], row["rel_tol"], bound) for v in values)
    row["mark"] = PASS if row["within"] else FAIL
    if row["over"]:
        row["range"] = (min(values), max(values))
    if row["model_path"]:
        model, why = _number(summary, row["model_path"])
        row["model"], row["model_text"] = model, why
        if model is not None:
            row["model_within"] = within(ours, model, row["rel_tol"])
            if model != 0.0:
                row["seed_vs_model_pct"] = (row["seed"] - model) / abs(model) * 100.0
    return row


def ratio_other(entry: dict, key: str, other: dict) -> dict:
    """The entry of ``key`` in the scenario ``other`` a ratio row divides by; where ``other``
    has no such row, the seed's value is the ratio itself (other's value 1, same path)."""
    return other.seed_values.get(key) or {"value": 1.0, "order": None, "relative_to": None,
                                           "path": entry_path(key, entry)}


def _ratio(num: dict | None, den: dict | None, path: str, den_path: str,
           den_name: str) -> tuple[float | None, str | None]:
    """``(num/den at their paths, None)``, else ``(None, why not)``."""
    a, why_a = _number(num, path)
    b, why_b = _number(den, den_path)
    if a is None or b is None:
        return None, why_a if a is None else f"{den_name}: {why_b}"
    if b == 0.0:
        return None, f"{den_name}: 0, no ratio"
    return a / b, None


def compare_ratio(name: str, reproduces: str, key: str, entry: dict, summary: dict | None,
                  other: str, other_entry: dict, other_summary: dict | None,
                  over: dict | None = None) -> dict:
    """Ours(this)/ours(other) against the seed's value/value of ``other``'s entry of the same key
    (``relative_to``: e.g. Fig. 4.12 (b)/(a), whose ping amplitude the seed does not give), as a
    point or a bound. ``over``: ``{"A/A_OTHER": (summary of A, summary of A_OTHER)}`` of the
    entry's pairs; ✔ only if every ratio passes, ``range`` = (min, max)."""
    row = _row(name, reproduces, key, entry, "ratio")
    row["relative_to"] = other
    row["seed"] = float(entry["value"]) / float(other_entry["value"])
    den_path = entry_path(key, other_entry)
    ours, why = _ratio(summary, other_summary, row["quantity"], den_path, other)
    if ours is None:
        row["ours_text"] = why
        return row
    values = [ours]
    for item in row["over"]:
        num, den = (over or {}).get(item, (None, None))
        v, why = _ratio(num, den, row["quantity"], den_path, item.split("/")[-1].strip())
        if v is None:
            row["ours_text"] = f"{item}: {why}"
            return row
        values.append(v)
    row["ours"] = ours
    row["deviation_pct"] = (ours - row["seed"]) / abs(row["seed"]) * 100.0
    row["within"] = all(within(v, row["seed"], row["rel_tol"], row["bound"]) for v in values)
    row["mark"] = PASS if row["within"] else FAIL
    if row["over"]:
        row["range"] = (min(values), max(values))
    return row


def _ranked_as(seed: list[float], ours: list[float]) -> bool:
    """Ours ranks as the seed's values do (a tie is no ranking)."""
    def rank(v):
        return sorted(range(len(v)), key=lambda j: v[j])
    return rank(seed) == rank(ours) and len(set(ours)) == len(ours)


def compare_order(group: str, members: list[tuple[str, str, str, dict, dict | None]],
                  over: list[tuple[list[str], list[dict | None]]] = ()) -> dict:
    """One row for an ordering group: ✔ if ours ranks the members as the seed's values do.

    ``members``: ``(scenario, reproduces, key, entry, summary)``; the seed's ``value`` is its
    number, or only its rank (``ordinal``). ``over``: per moved assumption, the members' runs
    ``(names, summaries)`` in the order of ``members``; ✔ only if every ranking agrees
    (``over_ours``: their values)."""
    _, _, key, entry, _ = members[0]
    row = _row([m[0] for m in members], [m[1] for m in members], key, entry, "order")
    row["group"] = group
    row["note"] = "; ".join(dict.fromkeys(m[3]["note"] for m in members if m[3]["note"]))
    row["seed"] = [float(m[3]["value"]) for m in members]
    row["ordinal"] = [bool(m[3]["ordinal"]) for m in members]
    row["over"] = [", ".join(names) for names, _ in over]
    row["over_scenarios"] = [list(names) for names, _ in over]
    runs = [([m[0] for m in members], [m[4] for m in members]), *over]
    values = []
    for names, summaries in runs:
        vs = []
        for n, m, s in zip(names, members, summaries):
            v, why = _number(s, entry_path(m[2], m[3]))
            if v is None:
                row["ours_text"] = f"{n}: {why}"
                return row
            vs.append(v)
        values.append(vs)
    row["ours"], row["over_ours"] = values[0], values[1:]
    row["within"] = all(_ranked_as(row["seed"], vs) for vs in values)
    row["mark"] = PASS if row["within"] else FAIL
    return row


def _entries(scenarios: list[Scenario]):
    for sc in scenarios:
        for key, entry in sc.seed_values.items():
            yield sc, key, entry


def check_seed_values(scenarios: list[Scenario]) -> None:
    """What the schema cannot check alone: each class has what it needs, references name
    scenarios of the selection and groups hold two members or more (ScenarioError otherwise)."""
    by_name = {sc.name: sc for sc in scenarios}
    groups: dict[str, list] = {}
    for sc, key, e in _entries(scenarios):
        where = f"scenario {sc.name}: seed_values.{key}"

        def bad(field, text):
            raise scenario_mod.ScenarioError(f"{where}.{field}", text)

        cls, bound = e["class"], e["bound"]
        if (cls == "bound") != (bound != "point") and \
                cls not in ("calibrated", "closed_form", "identity"):
            bad("class", "class bound goes with bound at_least/at_most (and only it, "
                         f"calibrated, closed_form or identity), got class {cls} with bound "
                         f"{bound}")
        if (cls == "calibrated") != bool(e["calibrated"]):
            bad("calibrated", "class calibrated must name the calibrated parameter here (and "
                              "only it)")
        if e["model"] is not None and cls not in ("misprint", "prediction"):
            bad("model", "only for class misprint or prediction")
        for item in over_items(e):
            names = [n.strip() for n in item.split("/")]
            if len(names) != (2 if e["relative_to"] is not None else 1):
                bad("over", f"{item!r}: a ratio row names pairs A/A_OTHER, any other row "
                            "scenario names")
            for other in names:
                if other not in by_name or other in (sc.name, e["relative_to"]):
                    bad("over", f"no other scenario named {other!r}")
        if e["ordinal"] and e["order"] is None:
            bad("ordinal", "a rank needs an order group")
        if sc.variant_of and e["relative_to"] is not None:
            base = by_name[sc.variant_of].seed_values.get(key) if sc.variant_of in by_name else None
            other = by_name.get(e["relative_to"])
            if (base or {}).get("relative_to") is None or (
                    other is None or other.variant_of != base["relative_to"]):
                bad("relative_to", "a variant's ratio is to a variant of the scenario its "
                                   "base's ratio is to")
        if e["relative_to"] is not None:
            other = by_name.get(e["relative_to"])
            if other is None:
                bad("relative_to", f"no scenario named {e['relative_to']!r}")
            oe = ratio_other(e, key, other)
            if oe["order"] is not None or oe["relative_to"] is not None:
                bad("relative_to", f"{e['relative_to']} needs a plain seed_values.{key}")
            if e["order"] is not None or oe["value"] == 0.0:
                bad("relative_to", "a ratio needs no order and a non-zero other value")
        if e["order"] is not None:
            if bound != "point":
                bad("order", "an ordering compares point values")
            groups.setdefault(e["order"], []).append((sc, key, e))
    for group, members in groups.items():
        where = f"seed_values order group {group!r}"
        if len(members) < 2:
            raise scenario_mod.ScenarioError(where, f"has only {members[0][0].name}")
        if len({m[2]["class"] for m in members}) != 1 or len({m[1] for m in members}) != 1:
            raise scenario_mod.ScenarioError(where, "members need the same key and class")
        if len({m[2]["value"] for m in members}) != len(members):
            raise scenario_mod.ScenarioError(where, "the seed's values (ranks) must differ")
        if len({bool(m[0].variant_of) for m in members}) != 1:
            raise scenario_mod.ScenarioError(where, "members are all variants or none")
        if len({len(over_items(m[2])) for m in members}) != 1:
            raise scenario_mod.ScenarioError(where, "members name as many over runs each")


def comparisons(scenarios: list[Scenario], results: dict[str, dict]) -> list[dict]:
    """Every ``seed_values`` row of every scenario, in scenario order (an ordering group at its
    first member; its members in the order of the seed's values)."""
    by_name = {sc.name: sc for sc in scenarios}

    def summary(name):
        return results.get(name, {}).get("summary")

    rows, done = [], set()
    for sc, key, entry in _entries(scenarios):
        name = sc.name
        if entry["order"] is not None:
            if entry["order"] in done:
                continue
            done.add(entry["order"])
            members = sorted(((s.name, s.reproduces, k, e, summary(s.name))
                              for s, k, e in _entries(scenarios) if e["order"] == entry["order"]),
                             key=lambda m: m[3]["value"])
            over = [(names, [summary(n) for n in names])
                    for names in zip(*(over_items(m[3]) for m in members))]
            row = compare_order(entry["order"], members, over)
        elif entry["relative_to"] is not None:
            other = by_name[entry["relative_to"]]
            over = {item: tuple(summary(n.strip()) for n in item.split("/"))
                    for item in over_items(entry)}
            row = compare_ratio(name, sc.reproduces, key, entry, summary(name), other.name,
                                ratio_other(entry, key, other), summary(other.name), over)
        else:
            over = {n: summary(n) for n in over_items(entry)}
            row = compare(name, sc.reproduces, key, entry, summary(name), over)
        row["variant_of"] = sc.variant_of
        rows.append(row)
    return rows


def headline(rows: list[dict]) -> dict:
    """Counts per class over the rows of the scenarios that are not variants."""
    base = [r for r in rows if not r["variant_of"]]
    out = {}
    for cls in CLASSES:
        rs = [r for r in base if r["class"] == cls]
        out[cls] = {"total": len(rs), "within": sum(r["within"] for r in rs)}
    mis = [r for r in base if r["class"] == "misprint" and r["model_within"] is not None]
    out["misprint"]["with_model"] = len(mis)
    out["misprint"]["ours_as_model"] = sum(r["model_within"] for r in mis)
    return out


def headline_text(h: dict) -> str:
    """One line of the counts (the CLI prints it): emulation predictions first, every other
    class apart."""
    p, f, b, m, c, i = (h[k] for k in CLASSES)
    return (f"emulation predictions reproduced {p['within']} of {p['total']}; closed-form checks "
            f"agree {f['within']} of {f['total']}; bounds met {b['within']} of {b['total']}; "
            f"seed numbers that do not follow from its own equations {m['total']} (ours agrees "
            f"with the equations in {m['ours_as_model']} of {m['with_model']}); calibrated "
            f"{c['total']} (not counted); identities {i['total']} (true by construction, not "
            "counted)")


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
    if "cruise" in summary:
        c = summary["cruise"]
        parts.append(c["error"] if "error" in c else
                     f"cruise torque {fmt(c['torque_mean_Nm'])} N·m, ripple "
                     f"{fmt(c['ripple_to_mean'] * 100)} % RMS, "
                     f"|τ*| ≤ {fmt(c['torque_ref_max_Nm'])} N·m")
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


def _index_line(name: str, reproduces: str, seed_reports: str, summary: dict | None) -> str:
    """A scenario's line of the index: what it reproduces, what the seed reports, our metrics."""
    return (f"| {name} | {_cell(reproduces)} | {_cell(seed_reports)} | "
            f"{_cell(key_metrics(summary))} |")


def _signed_pct(v) -> str:
    return "–" if v is None else f"{v:+.1f} %"


def _names(r: dict) -> str:
    return ", ".join(r["scenario"]) if isinstance(r["scenario"], list) else r["scenario"]


def _figures(r: dict) -> str:
    refs = r["reproduces"] if isinstance(r["reproduces"], list) else [r["reproduces"]]
    return "; ".join(dict.fromkeys(refs))


def _ours(r: dict) -> str:
    if r["ours_text"] is not None:
        return r["ours_text"]
    if r.get("range"):
        lo, hi = r["range"]
        return f"{fmt(r['ours'])} ({fmt(lo)}–{fmt(hi)} over {', '.join(r['over'])})"
    beside = r.get("model")
    if r["class"] == "prediction" and beside is not None:
        return f"{fmt(r['ours'])} (its equations: {fmt(beside)})"
    return fmt(r["ours"])


def _seed(r: dict) -> str:
    """The seed's side as the report prints it: a value, a bound, a ratio or an ordering."""
    side = {"at_least": "≥ ", "at_most": "≤ "}.get(r["bound"], "")
    if r["check"] == "ratio":
        return f"{side}{fmt(r['seed'])} (ratio to {r['relative_to']})"
    if side:
        return f"{side}{fmt(r['seed'])}"
    if r["check"] == "order":
        return " < ".join(f"{n} (rank {j + 1})" if o else f"{n} {fmt(v)}"
                          for j, (n, v, o) in enumerate(zip(r["scenario"], r["seed"],
                                                            r["ordinal"])))
    return fmt(r["seed"])


def _ours_side(r: dict) -> str:
    if r["check"] != "order" or r["ours_text"] is not None:
        return _ours(r)

    def ranking(values, names):
        return " < ".join(f"{n} {fmt(v)}" for v, n in sorted(zip(values, names)))
    return "; ".join([ranking(r["ours"], r["scenario"])] + [
        f"over {ranking(vs, names)}" for vs, names in zip(r["over_ours"], r["over_scenarios"])])


def _tol(r: dict) -> str:
    if r["bound"] != "point":
        return "bound"
    if r["check"] == "order":
        return "ranking"
    return f"±{r['rel_tol'] * 100:g} %"


TABLES = {
    "prediction": (
        "Emulation predictions", "Results of the emulation that nothing was tuned to, neither "
        "on this figure nor on another. Point values within ±tolerance of the seed's (10 % "
        "unless the figure's question needs less), ratios between two scenarios where only the "
        "ratio is comparable, and orderings where the figure is about an ordering (the ranking "
        "must agree). Where the seed's equations give another value, it is shown beside ours."),
    "closed_form": (
        "Closed-form checks (the seed's own equations, no emulation)", "The seed's equations "
        "evaluated for the scenario's parameters: they check the seed's arithmetic and our "
        "reading of it, not the emulation."),
    "bound": (
        "Bounds", "The seed states only a side (\"more than\", \"less than\", \"stable\", "
        "\"undamped\"): ✔ when ours is on that side of the bound shown. A deviation in per cent "
        "means nothing here. Stability bounds (\"no sustained oscillation\") are met by any "
        "stable loop; they show stability, not accuracy."),
    "misprint": (
        "The seed's numbers that do not follow from its own equations", "The seed's value, "
        "what its own equations give (computed here, column \"its equations\"), and ours. "
        "The first mark compares ours with the seed's number (so ✘ is expected), the second ours "
        "with its equations, within the same tolerance."),
    "calibrated": (
        "Calibrated (not counted as reproduced)", "A parameter was identified from this figure, "
        "or from another figure and inherited here, or chosen to meet it (named in the column "
        "\"calibrated\"), so agreement here confirms the calibration only."),
    "identity": (
        "Identities (shown, never counted)", "True by construction for any correct "
        "implementation, whatever the bench does: they check the implementation, not the "
        "seed's claim."),
}


def _table(rows: list[dict], cls: str) -> list[str]:
    title, text = TABLES[cls]
    rs = [r for r in rows if r["class"] == cls and not r["variant_of"]]
    lines = [f"### {title}", "", text, ""]
    if cls == "misprint":
        lines += ["| scenario | figure ref | quantity | seed value | its equations | ours | "
                  "deviation % | tol | ours vs seed | ours vs its equations | note |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
    elif cls == "calibrated":
        lines += ["| scenario | figure ref | quantity | seed value | ours | deviation % | tol | "
                  "mark | calibrated | note |", "|---|---|---|---|---|---|---|---|---|---|"]
    else:
        lines += ["| scenario | figure ref | quantity | seed value | ours | deviation % | tol | "
                  "mark | note |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rs:
        head = f"| {_names(r)} | {_cell(_figures(r))} | `{r['quantity']}` | {_cell(_seed(r))} | "
        dev = "–" if r["bound"] != "point" else _signed_pct(r["deviation_pct"])
        if cls == "misprint":
            model = "ours is its equation" if r["model_path"] is None else (
                fmt(r["model"]) if r["model_text"] is None else r["model_text"])
            m2 = "–" if r["model_within"] is None else (PASS if r["model_within"] else FAIL)
            lines.append(head + f"{_cell(model)} | {_cell(_ours_side(r))} | "
                         f"{_signed_pct(r['deviation_pct'])} | {_tol(r)} | {r['mark']} | {m2} | "
                         f"{_cell(r['note'])} |")
        elif cls == "calibrated":
            lines.append(head + f"{_cell(_ours_side(r))} | {dev} | "
                         f"{_tol(r)} | {r['mark']} | {_cell(r['calibrated'])} | "
                         f"{_cell(r['note'])} |")
        else:
            lines.append(head + f"{_cell(_ours_side(r))} | {dev} | {_tol(r)} | {r['mark']} | "
                         f"{_cell(r['note'])} |")
    if not rs:
        lines.append("| – |" + " – |" * {"misprint": 10, "calibrated": 9}.get(cls, 8))
    return lines + [""]


def _variant_table(scenarios: list[Scenario], rows: list[dict]) -> list[str]:
    """Each variant's rows next to the same rows of its base scenario."""
    variants = [sc for sc in scenarios if sc.variant_of]
    if not variants:
        return []
    base_rows = {(r["scenario"] if isinstance(r["scenario"], str) else tuple(sorted(r["scenario"])),
                  r["key"]): r for r in rows}
    by_name = {sc.name: sc for sc in scenarios}
    lines = ["### With and without bench mechanisms", "",
             "Variants switch on one mechanism the seed's bench had and the emulation leaves out "
             "by default, or leave out one calibration (the variant's description names it, "
             "before \"Base:\"). Their rows are not counted above.",
             "", "| base scenario | variant | quantity | seed value | ours, base | mark | "
             "ours, variant | mark | mechanism |", "|---|---|---|---|---|---|---|---|---|"]
    for sc in variants:
        for r in rows:
            if r["variant_of"] != sc.variant_of or r["scenario"] != sc.name:
                continue
            b = base_rows.get((sc.variant_of, r["key"]))
            lines.append(f"| {sc.variant_of} | {sc.name} | `{r['quantity']}` | "
                         f"{_cell(_seed(r))} | {_cell(_ours(b)) if b else 'no such row'} | "
                         f"{b['mark'] if b else '–'} | {_cell(_ours(r))} | {r['mark']} | "
                         f"{_cell(sc.description.split(' Base: ')[0])} |")
    for r in rows:  # variant ordering groups beside their bases' group
        if not r["variant_of"] or isinstance(r["scenario"], str):
            continue
        bases = [by_name[n].variant_of if n in by_name else n for n in r["scenario"]]
        b = base_rows.get((tuple(sorted(bases)), r["key"]))
        mech = by_name[r["scenario"][0]].description.split(" Base: ")[0]
        lines.append(f"| {', '.join(bases)} | {', '.join(r['scenario'])} | `{r['quantity']}` | "
                     f"{_cell(_seed(r))} | {_cell(_ours_side(b)) if b else 'no such row'} | "
                     f"{b['mark'] if b else '–'} | {_cell(_ours_side(r))} | {r['mark']} | "
                     f"{_cell(mech)} |")
    return lines + [""]


def headline_lines(h: dict) -> list[str]:
    """The counts as a Markdown list: emulation predictions first, each other class apart."""
    p, f, b, m, c, i = (h[k] for k in CLASSES)
    return [
        f"- **Emulation predictions reproduced: {p['within']} of {p['total']}** (results of the "
        "emulation, nothing tuned to the figure or inherited from a fit on another).",
        f"- Closed-form checks (the seed's own equations, no emulation): {f['within']} of "
        f"{f['total']} agree.",
        f"- Bounds met: {b['within']} of {b['total']} (the seed states only a side).",
        f"- Seed numbers that do not follow from its own equations: {m['total']}; ours agrees with "
        f"what the equations give in {m['ours_as_model']} of {m['with_model']}.",
        f"- Calibrated: {c['total']} rows, {c['within']} within tolerance; not counted as "
        "reproduced.",
        f"- Identities (true by construction): {i['total']}, {i['within']} hold; not counted."]


def no_number_lines(scenarios: list[Scenario]) -> list[str]:
    """The scenarios that have no row: why (``no_seed_number``), or that nobody said why."""
    lines = []
    for sc in scenarios:
        if sc.seed_values or sc.variant_of:
            continue
        why = sc.no_seed_number or "**no row, and no reason given**"
        lines.append(f"- {sc.name} ({_cell(sc.reproduces)}): {_cell(why)}")
    if not lines:
        return []
    return ["### Figures without a seed number", "",
            "Scenarios without a row, and why the seed prints no number for them.", "",
            *lines, ""]


def seed_figures() -> dict[str, str]:
    """``config/seed_figures.yaml``: the seed's figures with numbers but no scenario -> why
    there is no row (ScenarioError if it is not a mapping of non-empty texts)."""
    f = paths.config_dir() / "seed_figures.yaml"
    try:
        data = yaml.safe_load(f.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise scenario_mod.ScenarioError(str(f), f"unreadable: {exc}") from None
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str) and
                                             v.strip() for k, v in data.items()):
        raise scenario_mod.ScenarioError(str(f), "expected a mapping of figure -> reason")
    return data


def no_scenario_lines(figures: dict[str, str]) -> list[str]:
    """The seed's figures without a scenario, and why they have no row."""
    if not figures:
        return []
    return ["### Seed numbers without a scenario", "",
            "Figures, tables and equations of the seeds that have no scenario, and why.", "",
            *(f"- {_cell(k)}: {_cell(v)}" for k, v in figures.items()), ""]


def markdown(scenarios: list[Scenario], results: dict[str, dict], rows: list[dict],
             meta: dict) -> str:
    lines = [
        "# drive_ros reproduction report", "",
        f"{len(scenarios)} scenarios of `config/scenarios/`, each run in the in-process stepper "
        f"(bit-identical to the ROS graph), {meta['jobs']} parallel processes, "
        f"{meta['wall_time_s']:.1f} s. Every number in the \"ours\" columns is read from "
        "that run's "
        "summary (`report.json` holds them all, in the layout of `summary.json`); the `analysis.*` "
        "numbers there are closed forms of the seed's equations for the scenario's parameters "
        "(exact zero-order-hold plant, as the bench simulates; `*_euler`: the seed's Euler "
        "discretization), not simulations.", "",
        *headline_lines(headline(rows)), "",
        "## Scenarios", "",
        "| scenario | reproduces | seed reports | our key metrics |", "|---|---|---|---|",
    ]
    for sc in scenarios:
        lines.append(_index_line(f"[{sc.name}](#{sc.name})", sc.reproduces,
                                 sc.seed_reports, results.get(sc.name, {}).get("summary")))
    lines += ["", "## Seed values side by side", "",
              "Each scenario's `seed_values`, by class. Deviation = (ours − seed) / |seed|.", ""]
    for cls in CLASSES:
        lines += _table(rows, cls)
    lines += _variant_table(scenarios, rows)
    lines += no_number_lines(scenarios)
    lines += no_scenario_lines(seed_figures())
    lines += ["## Figures", ""]
    for sc in scenarios:
        res = results.get(sc.name, {})
        lines += [f"### {sc.name}", "", f"{_cell(sc.reproduces)}. Seed: "
                  f"{_cell(sc.seed_reports)}", ""]
        if res.get("error"):
            lines += ["Run failed:", "", "```", res["error"].rstrip(), "```", ""]
        else:
            lines += [f"Ours: {_cell(key_metrics(res.get('summary')))}.", "",
                      f"![{sc.name}]({res['figure']})", ""]
    return "\n".join(lines)


# -- the README's generated block ---------------------------------------------------------------

README_BEGIN = "<!-- generated by drive_ros.report from a full report: begin -->"
README_END = "<!-- generated by drive_ros.report: end -->"
METRICS_BEGIN = "<!-- generated by drive_ros.report from a full report, key metrics: begin -->"
METRICS_END = "<!-- generated by drive_ros.report, key metrics: end -->"


def readme_block(report: dict) -> str:
    """The README's seed table: the headline and every row of the scenarios that are not
    variants, from a full report's ``report.json`` (so no number in it is typed in)."""
    rows = [r for r in report["comparisons"] if not r["variant_of"]]
    lines = [README_BEGIN, "", f"Full report of {report['scenario_count']} scenarios:", "",
             *headline_lines(report["counts"]), "",
             "| figure | scenario | quantity | class | seed | ours | mark |",
             "|---|---|---|---|---|---|---|"]
    for cls in CLASSES:
        for r in (r for r in rows if r["class"] == cls):
            figure = r["group"] if r["check"] == "order" else _figures(r)
            lines.append(f"| {_cell(figure)} | {_names(r)} | `{r['quantity']}` | "
                         f"{cls.replace('_', ' ')} | {_cell(_seed(r))} | "
                         f"{_cell(_ours_side(r))} | {r['mark']} |")
    return "\n".join(lines + ["", README_END])


def metrics_block(report: dict) -> str:
    """The README's table of every scenario's key metrics (those of report.md's index), from a
    full report's ``report.json``: the numbers the README's typed tables discuss."""
    lines = [METRICS_BEGIN, "", "| scenario | figure | seed reports | ours (key metrics) |",
             "|---|---|---|---|"]
    for s in report["scenarios"]:
        summary = s["summary"] or {}
        lines.append(_index_line(s["name"], summary.get("reproduces", "–"),
                                 summary.get("seed_reports", "–"), s["summary"]))
    return "\n".join(lines + ["", METRICS_END])


def readme_with(text: str, block: str, begin: str = README_BEGIN, end: str = README_END) -> str:
    """``text`` (a README) with its generated block ``begin`` ... ``end`` replaced by ``block``."""
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"the README has no block {begin} ... {end}")
    return text[:i] + block + text[j + len(end):]


def main(argv=None) -> int:
    """``python -m drive_ros.report REPORT_JSON README``: write the generated blocks."""
    ap = argparse.ArgumentParser(prog="python -m drive_ros.report",
                                 description="write a full report's seed table and key "
                                             "metrics into the README")
    ap.add_argument("report_json", type=Path)
    ap.add_argument("readme", type=Path)
    a = ap.parse_args(argv)
    try:
        rep = json.loads(a.report_json.read_text())
        block, metrics = readme_block(rep), metrics_block(rep)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        print(f"drive_ros.report: {a.report_json}: not a full report's report.json "
              f"({type(exc).__name__}: {exc})", file=sys.stderr)
        return 2
    try:
        text = readme_with(readme_with(a.readme.read_text(), block), metrics, METRICS_BEGIN,
                           METRICS_END)
    except (OSError, ValueError) as exc:
        print(f"drive_ros.report: {a.readme}: {exc}", file=sys.stderr)
        return 2
    a.readme.write_text(text)
    return 0


# -- the whole report ----------------------------------------------------------------------------

def scenario_dir() -> Path:
    return paths.config_dir() / "scenarios"


def _natural(files) -> list[Path]:
    return sorted(files, key=lambda f: [
        (0, int(x), "") if x.isdigit() else (1, 0, x) for x in re.split(r"(\d+)", f.stem)])


def _references(raw: dict) -> tuple[set[str], set[str]]:
    """(scenario names, order groups) a raw scenario mapping's seed rows need besides itself."""
    names, groups = set(), set()
    if isinstance(raw.get("variant_of"), str) and raw["variant_of"]:
        names.add(raw["variant_of"])
    values = raw.get("seed_values")
    for e in (values.values() if isinstance(values, dict) else ()):
        if isinstance(e, dict):
            if isinstance(e.get("relative_to"), str):
                names.add(e["relative_to"])
            if isinstance(e.get("order"), str):
                groups.add(e["order"])
            if isinstance(e.get("over"), str):
                names |= set(over_names(e))
    return names, groups


def select(directory: Path, only: str | None = None) -> list[Path]:
    """The scenario files of ``directory`` in natural order (fig4_3 before fig4_11), filtered by
    ``only``: comma-separated patterns, each a glob on the file stem (``fig4_1?_*``) or a
    substring of it. A selection also gets the scenarios its seed rows need: the other side of a
    ratio, the other members of an ordering group, the base of a variant."""
    files = _natural(directory.glob("*.yaml"))
    if not only:
        return files
    pats = [p.strip() for p in only.split(",") if p.strip()]
    chosen = {f for f in files if any(fnmatch.fnmatchcase(f.stem, p) or p in f.stem for p in pats)}
    if not chosen:
        return []
    raw = {}
    for f in files:  # unreadable files are left to load_all, if they are selected
        try:
            r = yaml.safe_load(f.read_text())
        except (OSError, ValueError, yaml.YAMLError):
            continue
        if isinstance(r, dict):
            raw[f] = r
    by_name = {r.get("name"): f for f, r in raw.items()}
    todo = list(chosen)
    while todo:
        names, groups = _references(raw.get(todo.pop(), {}))
        need = {by_name[n] for n in names if n in by_name}
        need |= {f for f, r in raw.items() if _references(r)[1] & groups}
        todo += list(need - chosen)
        chosen |= need
    return _natural(chosen)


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
        if sc.name in seen:
            raise scenario_mod.ScenarioError("name", f"{f} and {seen[sc.name]} are both named "
                                                     f"{sc.name!r}")
        seen[sc.name] = f
        out.append(sc)
    check_seed_values(out)
    return out


def _cost(sc: Scenario) -> float:
    """Rough run time, to start the long runs first (the MPC costs ~10x a period of the others)."""
    from drive_ros.core.kinds import controller_kind

    return n_periods(sc) * controller_kind(sc).cost


def run_report(files: list[Path], out: Path, jobs: int, progress=None, scheduler=None,
               engine=None) -> dict:
    """Run ``files`` on ``engine`` (default: an :class:`~drive_ros.engine.Engine` of ``jobs``
    processes, or on ``scheduler``); write the PNGs, report.md and report.json to ``out``.
    A scenario whose worker died each time it ran it is reported as failed.

    Returns the report dict (that of report.json)."""
    from drive_ros.engine import Engine, Lost  # dask: loaded when a report runs

    t0 = time.monotonic()
    scenarios = load_all(files)
    out.mkdir(parents=True, exist_ok=True)
    by_name = {sc.name: (str(f), sc) for f, sc in zip(files, scenarios)}
    tasks = sorted(((str(f), sc) for f, sc in zip(files, scenarios)), key=lambda t: -_cost(t[1]))
    results: dict[str, dict] = {}
    with nullcontext(engine) if engine is not None else \
            Engine(min(jobs, len(tasks) or 1), scheduler, modules=("drive_ros.report",)) as eng:
        for k, (i, res) in enumerate(eng.map(_worker, tasks, name="scenario"), 1):
            if isinstance(res, Lost):
                path, sc = tasks[i]
                res = {"name": sc.name, "path": path, "figure": None, "summary": None,
                       "error": res.reason, "seconds": None}
            image = res.pop("png", None)
            if image is not None:
                (out / res["figure"]).write_bytes(image)
            results[res["name"]] = res
            if progress is not None:
                progress(k, len(tasks), res, time.monotonic() - t0)
    rows = comparisons(scenarios, results)
    wall = time.monotonic() - t0
    meta = {"jobs": jobs, "wall_time_s": wall}
    report = {
        **meta, "scenario_count": len(scenarios),
        "failed": sorted(n for n, r in results.items() if r["error"]),
        "scenarios": [{"name": sc.name, "path": by_name[sc.name][0],
                       "figure": results[sc.name]["figure"],
                       "run_seconds": results[sc.name]["seconds"],
                       "error": results[sc.name]["error"],
                       "seed_values": sc.seed_values,
                       "summary": results[sc.name]["summary"]} for sc in scenarios],
        "headline": headline_text(headline(rows)), "counts": headline(rows),
        "comparisons": rows,
    }
    (out / "report.md").write_text(markdown(scenarios, results, rows, meta))
    (out / "report.json").write_text(json.dumps(report, indent=2, ensure_ascii=False))
    return report


if __name__ == "__main__":
    raise SystemExit(main())
