"""The README's seed table and key metrics are generated from a full report: a fresh full report
regenerates them and the README must not differ; the generator replaces only its blocks and
rejects bad input."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from drive_ros import report

from conftest import REPO, run_cli

README = REPO / "README.md"


def _block(text: str, begin: str = report.README_BEGIN, end: str = report.README_END) -> str:
    i, j = text.index(begin), text.index(end)
    return text[i:j + len(end)]


def _report(rows: list[dict]) -> dict:
    return {"scenario_count": 2, "comparisons": rows, "counts": report.headline(rows)}


def _row(cls: str, ours: float, within: bool) -> dict:
    return {"scenario": "s", "reproduces": "Fig. 1", "key": "k", "quantity": "step.overshoot",
            "class": cls, "check": "point", "bound": "point", "seed": 1.0, "rel_tol": 0.1,
            "ours": ours, "ours_text": None, "within": within, "mark": "✔" if within else "✘",
            "variant_of": "", "model": None, "model_within": None, "range": None, "over": []}


def test_the_block_is_replaced_and_nothing_else():
    text = f"head\n{report.README_BEGIN}\nold 137 mA\n{report.README_END}\ntail\n"
    block = report.readme_block(_report([_row("prediction", 1.05, True),
                                          _row("identity", 0.7, True)]))
    new = report.readme_with(text, block)
    assert new.startswith("head\n") and new.endswith("\ntail\n") and "137 mA" not in new
    assert "**Emulation predictions reproduced: 1 of 1**" in new
    assert "| Fig. 1 | s | `step.overshoot` | identity | 1 | 0.7 | ✔ |" in new
    assert report.readme_with(new, block) == new
    with pytest.raises(ValueError, match="no block"):
        report.readme_with("no markers here", block)


def test_the_key_metrics_block_is_every_scenario_of_the_report():
    summary = {"reproduces": "Fig. 1", "seed_reports": "fast", "step": {"error": "no step"},
               "voltage": {"u_applied_max_V": 138.2}}
    rep = {"scenarios": [{"name": "s", "summary": summary}, {"name": "t", "summary": None}]}
    block = report.metrics_block(rep)
    assert "| s | Fig. 1 | fast | step: no step; \\|u\\| max 138.2 V |" in block
    assert "| t | – | – | run failed |" in block
    text = f"a\n{report.METRICS_BEGIN}\nold 0.52 ms\n{report.METRICS_END}\nb\n"
    new = report.readme_with(text, block, report.METRICS_BEGIN, report.METRICS_END)
    assert new == f"a\n{block}\nb\n"


@pytest.mark.parametrize("content, message", [
    ("{not json", "report.json"), ('{"comparisons": []}', "report.json")])
def test_bad_report_json_exits_2_naming_the_file_and_leaves_the_readme(tmp_path, content,
                                                                       message):
    bad, readme = tmp_path / "report.json", tmp_path / "README.md"
    bad.write_text(content)
    readme.write_text(f"x\n{report.README_BEGIN}\n{report.README_END}\n")
    before = readme.read_bytes()
    proc = subprocess.run([sys.executable, "-m", "drive_ros.report", str(bad), str(readme)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and message in proc.stdout + proc.stderr
    assert len((proc.stdout + proc.stderr).strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr and readme.read_bytes() == before


def test_the_readme_table_is_that_of_a_fresh_full_report(tmp_path):
    """Runs every scenario (the full report: minutes of CPU), regenerates the block and
    compares: a number of the README that the runs do not give fails here."""
    out = tmp_path / "rep"
    proc = run_cli("report", "--jobs", "2", "--out", out, timeout=7200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    assert rep["failed"] == []
    assert _block(README.read_text()) == report.readme_block(rep), (
        "README.md's seed table is stale: python -m drive_ros.report DIR/report.json README.md")
    assert _block(README.read_text(), report.METRICS_BEGIN, report.METRICS_END) == \
        report.metrics_block(rep), "README.md's key metrics are stale: the same command"
