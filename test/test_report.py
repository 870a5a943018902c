"""``drive-ros report``: every number on "our" side comes from a run, the marks follow from the
tolerances, the figures exist, and bad arguments are rejected before anything runs."""
from __future__ import annotations

import json
import math

import pytest

from drive_ros import report
from drive_ros.core import scenario
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.summary import figure_summaries, step_summary, voltage_summary

from conftest import SCENARIOS, run_cli

# a deviation (PI overshoot 31 % vs the bench's 40.4 %), an agreement (+70 % vs 69 %), the pings
SUBSET = "fig2_8a_pi_nominal,fig4_6b_ff_L_1_7_fast_est,fig4_12?_*"
NAMES = ["fig2_8a_pi_nominal", "fig4_6b_ff_L_1_7_fast_est", "fig4_12a_conv_ping",
         "fig4_12b_mixed_ping"]  # natural order of the file names


@pytest.fixture(scope="module")
def subset(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "rep"
    proc = run_cli("report", "--only", SUBSET, "--jobs", "2", "--out", out, timeout=120)
    return out, proc


def _independent_summary(name: str) -> dict:
    """The figure numbers of a scenario, recomputed here from its own stepper run."""
    sc = scenario.load(SCENARIOS / f"{name}.yaml")
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    sig = collect.signals()
    return {"step": step_summary(sc, sig), "voltage": voltage_summary(sig),
            **figure_summaries(sc, sig)}


def _table(md: str, header_start: str) -> list[list[str]]:
    """The rows (cells) of the Markdown table whose header starts with ``header_start``."""
    lines = md.splitlines()
    i = next(j for j, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split(" | ")])
    return rows


def test_report_runs_the_subset_with_progress_and_figures(subset):
    out, proc = subset
    assert proc.returncode == 0
    for name in NAMES:
        assert f"{name} done" in proc.stderr
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert "progress 4/4 scenarios" in proc.stderr
    rep = json.loads((out / "report.json").read_text())
    assert [s["name"] for s in rep["scenarios"]] == NAMES and rep["failed"] == []
    md = (out / "report.md").read_text()
    index = _table(md, "| scenario | reproduces | seed reports | our key metrics |")
    assert [r[0] for r in index] == [f"[{n}](#{n})" for n in NAMES]
    for name in NAMES:
        assert f"![{name}]({name}.png)" in md


def test_each_ours_is_the_number_of_an_independent_run(subset):
    out, _ = subset
    rep = json.loads((out / "report.json").read_text())
    md = (out / "report.md").read_text()
    rows = _table(md, "| scenario | figure ref | quantity | seed value | ours |")
    expected = [(s["name"], q, e) for s in rep["scenarios"] for q, e in s["seed_values"].items()]
    assert len(expected) >= 4 and len(rows) == len(expected) == len(rep["comparisons"])
    for (name, quantity, entry), row, cmp in zip(expected, rows, rep["comparisons"]):
        sc = scenario.load(SCENARIOS / f"{name}.yaml")
        assert entry == sc["seed_values"][quantity]
        v = _independent_summary(name)
        for part in quantity.split("."):
            v = v[part]
        assert isinstance(v, float) and math.isfinite(v)
        assert cmp["ours"] == v, (name, quantity)           # bit for bit
        assert row[0] == name and row[1] == sc["reproduces"] and row[2] == f"`{quantity}`"
        assert row[3] == report.fmt(entry["value"]) and row[4] == report.fmt(v)
        dev = (v - entry["value"]) / abs(entry["value"]) * 100
        assert row[5] == f"{dev:+.1f} %"
        within = abs(v - entry["value"]) <= entry["rel_tol"] * abs(entry["value"])
        assert row[7] == ("✔" if within else "✘") and cmp["within"] is within


def test_marks_of_a_deviation_and_an_agreement(subset):
    out, _ = subset
    rows = {(r[0], r[2]): r for r in
            _table((out / "report.md").read_text(), "| scenario | figure ref | quantity |")}
    pi = rows[("fig2_8a_pi_nominal", "`step.overshoot`")]
    assert pi[3] == "40.4" and pi[7] == "✘" and pi[5].startswith("-2")     # 31 % vs 40.4 %
    ff = rows[("fig4_6b_ff_L_1_7_fast_est", "`step.overshoot`")]
    assert ff[3] == "70" and ff[7] == "✔"                                  # 69 % vs 70 %


def test_compare_handles_null_lists_missing_and_zero():
    entry = {"value": 2.0, "rel_tol": 0.1, "note": "n"}
    summary = {"a": {"x": 2.1, "none": None, "list": [1.0, 3.0], "s": "text", "flag": True}}
    row = report.compare("s", "Fig. 1", "a.x", entry, summary)
    assert row["mark"] == "✔" and math.isclose(row["deviation_pct"], 5.0)
    assert report.compare("s", "Fig. 1", "a.x", {**entry, "rel_tol": 0.01}, summary)["mark"] == "✘"
    assert report.compare("s", "Fig. 1", "a.list.1", entry, summary)["ours"] == 3.0
    for path, text in (("a.none", "null"), ("a.list", "a list of 2"), ("a.nope", "missing"),
                       ("a.list.5", "missing"), ("a.s", "not a number"), ("a.flag", "not a number"),
                       ("a.x.y", "missing")):
        row = report.compare("s", "Fig. 1", path, entry, summary)
        assert row["mark"] == "✘" and row["ours_text"].startswith(text), path
        assert row["deviation_pct"] is None and row["within"] is False
    assert report.compare("s", "F", "a.x", entry, None)["ours_text"] == "run failed"
    zero = {"value": 0.0, "rel_tol": 0.1, "note": ""}
    assert report.compare("s", "F", "z", zero, {"z": 0.05})["mark"] == "✔"
    assert report.compare("s", "F", "z", zero, {"z": 0.5})["mark"] == "✘"


def test_a_failed_run_is_reported_not_hidden():
    sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml")
    results = {sc["name"]: {"name": sc["name"], "figure": None, "summary": None,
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
        for quantity in sc["seed_values"]:
            section = quantity.split(".")[0]
            assert section in ("step", "voltage") or sc["metrics"].get(section) is True, \
                (p.stem, quantity)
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
    from drive_ros.report import compare
    summary = {"ripple": {"i_q_rms_A": 0.116}}
    at_least = {"value": 0.1, "rel_tol": 0.1, "bound": "at_least", "note": ""}
    at_most = dict(at_least, bound="at_most")
    assert compare("s", "Fig", "ripple.i_q_rms_A", at_least, summary)["within"]
    assert not compare("s", "Fig", "ripple.i_q_rms_A", at_most, summary)["within"]
