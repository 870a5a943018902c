"""``drive-ros report``: every number on "our" side comes from a run, the marks follow from the
tolerances, the figures exist, and bad arguments are rejected before anything runs."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from drive_ros import report
from drive_ros.core import scenario
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import figure_summaries, step_summary, voltage_summary

from conftest import SCENARIOS, run_cli

# a seed number its own equations do not give (PI overshoot 40.4 % vs 31 %) and its variants
# (carrier PWM, dead time, measurement filter), an agreement (+70 % vs 69 %), the pings (a
# calibrated, b a ratio to a, over the ping amplitude) and their variants with the filter
# (b's ratio to the filtered a)
SUBSET = "fig2_8a_pi_nominal,fig4_6b_ff_L_1_7_fast_est,fig4_12?_*"
NAMES = ["fig2_8a_pi_nominal", "fig2_8a_pi_nominal_carrier_pwm", "fig2_8a_pi_nominal_dead_time",
         "fig2_8a_pi_nominal_meas_filter", "fig4_6b_ff_L_1_7_fast_est", "fig4_12a_conv_ping",
         "fig4_12a_conv_ping_0_25A", "fig4_12a_conv_ping_1_0A", "fig4_12a_conv_ping_meas_filter",
         "fig4_12b_mixed_ping", "fig4_12b_mixed_ping_0_25A", "fig4_12b_mixed_ping_1_0A",
         "fig4_12b_mixed_ping_meas_filter"]  # natural order of the names


@pytest.fixture(scope="module")
def subset(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "rep"
    proc = run_cli("report", "--only", SUBSET, "--jobs", "2", "--out", out, timeout=1200)
    return out, proc


def _independent_summary(name: str) -> dict:
    """The figure numbers of a scenario, recomputed here from its own stepper run."""
    sc = scenario.load(SCENARIOS / f"{name}.yaml")
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    sig = collect.signals()
    return {"step": step_summary(sc, sig), "voltage": voltage_summary(sig),
            **figure_summaries(sc, sig)}


def _table(md: str, header_start: str, after: str = "") -> list[list[str]]:
    """The rows (cells) of the Markdown table whose header starts with ``header_start`` (the
    first such table after the line ``after``)."""
    lines = md.splitlines()
    i0 = lines.index(after) if after else 0
    i = next(j for j, line in enumerate(lines) if j >= i0 and line.startswith(header_start))
    rows = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split(" | ")])
    return rows


def _entry(**kw) -> dict:
    """A validated seed_values entry (schema defaults filled in)."""
    return scenario._check_seed_values("seed_values", {"k": kw})["k"]


def test_report_runs_the_subset_with_progress_and_figures(subset):
    out, proc = subset
    assert proc.returncode == 0
    for name in NAMES:
        assert f"{name} done" in proc.stderr
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert f"progress {len(NAMES)}/{len(NAMES)} scenarios" in proc.stderr
    rep = json.loads((out / "report.json").read_text())
    assert [s["name"] for s in rep["scenarios"]] == NAMES and rep["failed"] == []
    assert rep["headline"] in proc.stderr
    md = (out / "report.md").read_text()
    index = _table(md, "| scenario | reproduces | seed reports | our key metrics |")
    assert [r[0] for r in index] == [f"[{n}](#{n})" for n in NAMES]
    for name in NAMES:
        assert f"![{name}]({name}.png)" in md


def _independent(name: str, path: str) -> float:
    v = _independent_summary(name)
    for part in path.split("."):
        v = v[part]
    assert isinstance(v, float) and math.isfinite(v)
    return v


def test_each_ours_is_the_number_of_an_independent_run(subset):
    out, _ = subset
    rep = json.loads((out / "report.json").read_text())
    expected = [(s["name"], k, e) for s in rep["scenarios"] for k, e in s["seed_values"].items()]
    assert len(expected) >= 5 and len(rep["comparisons"]) == len(expected)
    checks = set()
    for (name, key, entry), cmp in zip(expected, rep["comparisons"]):
        sc = scenario.load(SCENARIOS / f"{name}.yaml")
        assert entry == sc.seed_values[key] and cmp["key"] == key
        path = report.entry_path(key, entry)
        v = _independent(name, path)
        checks.add(cmp["check"])
        if cmp["check"] == "ratio":                          # ours(this) / ours(other)
            assert cmp["ours"] == v / _independent(entry["relative_to"], path)
            other = scenario.load(SCENARIOS / f"{entry['relative_to']}.yaml")
            assert cmp["seed"] == entry["value"] / other.seed_values[key]["value"]
        else:
            assert cmp["ours"] == v, (name, key)            # bit for bit
            assert cmp["seed"] == entry["value"]
        if cmp["model_path"]:
            assert cmp["model"] == _independent(name, cmp["model_path"])
        ref = cmp["seed"]
        within = abs(cmp["ours"] - ref) <= entry["rel_tol"] * abs(ref)
        assert cmp["mark"] == ("✔" if within else "✘") and cmp["within"] is within
    assert checks == {"point", "ratio"}


def test_rows_sit_in_the_table_of_their_class(subset):
    out, _ = subset
    md = (out / "report.md").read_text()
    mis = _table(md, "| scenario | figure ref | quantity | seed value | its equations |",
                 "### The seed's numbers that do not follow from its own equations")
    assert mis == [["–"] * 11]    # no misprint in the subset: 40.4 % is a bench measurement
    pred = _table(md, "| scenario | figure ref | quantity |", "### Emulation predictions")
    rows = {(r[0], r[2]): r for r in pred}
    pi = rows[("fig2_8a_pi_nominal", "`step.overshoot`")]     # a prediction that fails, with
    assert pi[3] == "40.4" and pi[4].startswith("31.") and "(its equations: 31." in pi[4]
    assert pi[7] == "✘"                                       # the seed's (2.37) beside it
    ident = _table(md, "| scenario | figure ref | quantity |", "### Identities (shown, never "
                                                               "counted)")
    ff = {(r[0], r[2]): r for r in ident}[("fig4_6b_ff_L_1_7_fast_est", "`step.overshoot`")]
    assert ff[3] == "70" and ff[7] == "✔"            # 69 % vs Δ = 70 %, true by construction
    assert ("fig4_6b_ff_L_1_7_fast_est", "`step.overshoot`") not in rows
    ping = rows[("fig4_12b_mixed_ping", "`ping.u_q_reaction_fraction`")]
    assert ping[3] == "0.375 (ratio to fig4_12a_conv_ping)" and ping[7] == "✘"
    cal = _table(md, "| scenario | figure ref | quantity |",
                 "### Calibrated (not counted as reproduced)")
    assert [r[0] for r in cal] == ["fig4_12a_conv_ping"] and "sensor.ping" in cal[0][8]
    var = _table(md, "| base scenario | variant |", "### With and without bench mechanisms")
    assert [r[:3] for r in var] == [
        ["fig2_8a_pi_nominal", f"fig2_8a_pi_nominal_{v}", "`step.overshoot`"]
        for v in ("carrier_pwm", "dead_time", "meas_filter")] + [
        ["fig4_12a_conv_ping", "fig4_12a_conv_ping_meas_filter", "`ping.u_q_reaction_fraction`"],
        ["fig4_12b_mixed_ping", "fig4_12b_mixed_ping_meas_filter",
         "`ping.u_q_reaction_fraction`"]]
    assert var[4][3] == "0.375 (ratio to fig4_12a_conv_ping_meas_filter)"
    assert not any(r[0].startswith("fig2_8a_pi_nominal_") for r in mis + pred + cal + ident)
    assert not any(r[0] == "fig4_12a_conv_ping" for r in pred + mis)
    rep = json.loads((out / "report.json").read_text())
    counted = [r for r in rep["comparisons"] if not r["variant_of"]]  # variants are not
    n = {c: sum(r["class"] == c for r in counted) for c in report.CLASSES}
    ok = sum(r["within"] for r in counted if r["class"] == "prediction")
    assert f"**Emulation predictions reproduced: {ok} of {n['prediction']}**" in md
    assert f"Calibrated: {n['calibrated']} rows" in md
    assert f"Identities (true by construction): {n['identity']}," in md
    assert rep["headline"].startswith(f"emulation predictions reproduced {ok} of ")


def test_compare_handles_null_lists_missing_and_zero():
    entry = _entry(value=2.0, rel_tol=0.1, note="n", **{"class": "prediction"})
    summary = {"a": {"x": 2.1, "none": None, "list": [1.0, 3.0], "s": "text", "flag": True}}
    row = report.compare("s", "Fig. 1", "a.x", entry, summary)
    assert row["mark"] == "✔" and math.isclose(row["deviation_pct"], 5.0)
    assert report.compare("s", "Fig. 1", "a.x", {**entry, "rel_tol": 0.01}, summary)["mark"] == "✘"
    assert report.compare("s", "Fig. 1", "a.list.1", entry, summary)["ours"] == 3.0
    assert report.compare("s", "Fig. 1", "label", {**entry, "path": "a.x"}, summary)["ours"] == 2.1
    for path, text in (("a.none", "null"), ("a.list", "a list of 2"), ("a.nope", "missing"),
                       ("a.list.5", "missing"), ("a.s", "not a number"), ("a.flag", "not a number"),
                       ("a.x.y", "missing")):
        row = report.compare("s", "Fig. 1", path, entry, summary)
        assert row["mark"] == "✘" and row["ours_text"].startswith(text), path
        assert row["deviation_pct"] is None and row["within"] is False
    assert report.compare("s", "F", "a.x", entry, None)["ours_text"] == "run failed"
    zero = {**entry, "value": 0.0}
    assert report.compare("s", "F", "z", zero, {"z": 0.05})["mark"] == "✔"
    assert report.compare("s", "F", "z", zero, {"z": 0.5})["mark"] == "✘"


def test_a_failed_run_is_reported_not_hidden():
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml")
    results = {sc.name: {"name": sc.name, "figure": None, "summary": None,
                            "error": "Traceback: boom\n", "seconds": 0.1}}
    rows = report.comparisons([sc], results)
    assert [(r["ours_text"], r["mark"]) for r in rows] == [("run failed", "✘")]
    md = report.markdown([sc], results, rows, {"jobs": 1, "wall_time_s": 0.1})
    assert "Run failed:" in md and "Traceback: boom" in md and "| run failed |" in md


def test_scenario_names_must_be_unique(tmp_path):
    for stem in ("a", "b"):
        (tmp_path / f"{stem}.yaml").write_text((SCENARIOS / "fig2_8a_pi_nominal.yaml").read_text())
    with pytest.raises(scenario.ScenarioError, match="both named"):
        report.load_all(report.select(tmp_path))


def test_every_seed_value_names_a_summary_the_scenario_produces():
    """A path's section must be one the scenario's ``metrics`` flags switch on."""
    n = 0
    for p in sorted(SCENARIOS.glob("*.yaml")):
        sc = scenario.load(p)
        for key, entry in sc.seed_values.items():
            for path in filter(None, (report.entry_path(key, entry), entry["model"])):
                section = path.split(".")[0]
                assert section in ("step", "voltage") or \
                    getattr(sc.metrics, section, None) is True, (p.stem, key, path)
            n += 1
    assert n >= 10


@pytest.mark.parametrize("args, message", [
    (["--jobs", "0"], "--jobs must be >= 1"),
    (["--only", "no_such_scenario_xyz"], "matches no scenario"),
    (["--jobs", "two"], "invalid int value"),
    (["--bogus"], "unrecognized arguments"),
])
def test_bad_arguments_exit_2_and_write_nothing(args, message, tmp_path):
    out = tmp_path / "rep"
    proc = run_cli("report", *args, "--out", out, check=False)
    assert proc.returncode == 2 and message in proc.stderr
    assert not out.exists()


def test_a_non_empty_output_directory_needs_force(tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    proc = run_cli("report", "--only", "fig2_8a_pi_nominal", "--out", tmp_path, check=False)
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_bounds_are_marked_by_their_side():
    summary = {"ripple": {"i_q_rms_A": 0.116}}
    at_least = _entry(value=0.1, bound="at_least", **{"class": "bound"})
    at_most = {**at_least, "bound": "at_most"}
    row = report.compare("s", "Fig", "ripple.i_q_rms_A", at_least, summary)
    assert row["within"] and report._seed(row) == "≥ 0.1"
    assert not report.compare("s", "Fig", "ripple.i_q_rms_A", at_most, summary)["within"]


def test_a_variant_is_shown_beside_its_base_and_not_counted():
    base = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml")
    var = scenario.load(SCENARIOS / "fig2_8a_pi_nominal_dead_time.yaml")
    assert var.variant_of == base.name and var.inverter.dead_time > 0
    results = {sc.name: {"name": sc.name, "figure": "x.png", "error": None, "seconds": 0,
                            "summary": {"step": {"signal": "i_q", "overshoot": v},
                                        "analysis": {"pi_overshoot_euler_pct": 31.0}}}
               for sc, v in ((base, 31.0), (var, 40.0))}
    rows = report.comparisons([base, var], results)
    md = report.markdown([base, var], results, rows, {"jobs": 1, "wall_time_s": 0.1})
    table = _table(md, "| base scenario | variant |", "### With and without bench mechanisms")
    assert len(table) == 1
    b, v, q, seed, ours_b, mark_b, ours_v, mark_v, mech = table[0]
    assert (b, v, q, seed, ours_b, ours_v) == (base.name, var.name, "`step.overshoot`",
                                               "40.4", "31 (its equations: 31)",
                                               "40 (its equations: 31)")
    assert (mark_b, mark_v) == ("✘", "✔") and "interlocking time" in mech
    assert report.headline(rows)["prediction"]["total"] == 1  # the variant's row is not counted


def test_a_variant_ordering_group_is_shown_beside_its_bases_group():
    """The three Fig. 6.6 iron-loss variants form their own ordering group; the report shows it
    beside the bases' group (not counted), and a group that mixes variants and bases is
    rejected."""
    names = ["fig6_6a_im_dynamic_torque_step_3_7Nm", "fig6_6b_im_steady_state_torque_step_3_7Nm",
             "fig6_6c_im_rated_torque_step_3_7Nm"]
    bases = [scenario.load(SCENARIOS / f"{n}.yaml") for n in names]
    variants = [scenario.load(SCENARIOS / f"{n}_iron_loss.yaml") for n in names]
    # ours: bases rated < steady < dynamic (✘), variants in the seed's order rated < dyn < steady
    losses = dict(zip(names, (67.6, 49.1, 30.2)))
    losses.update({f"{n}_iron_loss": v for n, v in zip(names, (38.0, 40.0, 27.0))})
    results = {n: {"name": n, "figure": "x.png", "error": None, "seconds": 0,
                   "summary": {"step": {"error": "x"},
                               "energy": {"input_J": v, "controllable_losses_J": v}}}
               for n, v in losses.items()}
    scs = bases + variants
    report.check_seed_values(scs)
    rows = report.comparisons(scs, results)
    md = report.markdown(scs, results, rows, {"jobs": 1, "wall_time_s": 0.1})
    table = _table(md, "| base scenario | variant |", "### With and without bench mechanisms")
    group = [r for r in table if "," in r[0]]
    assert len(group) == 1
    b, v, q, seed, ours_b, mark_b, ours_v, mark_v, mech = group[0]
    assert b.split(", ") == [names[2], names[0], names[1]]  # in the seed's order 27.5 < 37 < 39
    assert v.split(", ") == [f"{n}_iron_loss" for n in (names[2], names[0], names[1])]
    assert (mark_b, mark_v) == ("✘", "✔") and "iron-loss branch" in mech
    assert ours_b.index(names[2]) < ours_b.index(names[1]) < ours_b.index(names[0])
    order_rows = [r for r in rows if r["check"] == "order"]
    assert len(order_rows) == 2 and sum(bool(r["variant_of"]) for r in order_rows) == 1
    assert report.headline(rows)["calibrated"]["total"] == 4  # 3 bases' losses_J + 1 ordering
    assert report.headline(rows)["prediction"]["total"] == 0  # the window is fitted on 6.5 (c)
    entry = bases[2].seed_values["energy.controllable_losses_J"]
    mixed = [bases[0], bases[1],
             replace(variants[2], seed_values={"energy.controllable_losses_J": entry})]
    with pytest.raises(scenario.ScenarioError, match="all variants or none"):
        report.check_seed_values(mixed)
