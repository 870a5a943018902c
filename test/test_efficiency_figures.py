"""Seed Fig. 6.1–6.3 (chapter 6, Table B.2 at rated speed) from drive_ros.efficiency_figures.

Seed values beside ours (recomputed): ψ_opt(0 rpm, 1 N·m) 0.47 | 0.477 Vs; 10 % load efficiency at
0.9 Vs and at the optimum about 60 | 63 % and 90 | 87 %. Fig. 6.2/6.3: the approximation costs
less than the steady-state criterion in every case and stays near the exact BVP for λ = 200 1/s.
"""
from __future__ import annotations

import contextlib
import io
import json

import pytest

from drive_ros import efficiency_figures as F

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGS = ("fig6_1", "fig6_2", "fig6_3")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("efficiency")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = F.main(["--out", str(out)])
    return code, out, buf.getvalue()


def test_main_writes_valid_pngs_and_json(run):
    code, out, printed = run
    assert code == 0
    for name in FIGS:
        png = out / f"{name}.png"
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 10_000, name
    numbers = json.loads((out / "efficiency.json").read_text())
    assert json.loads(printed) == numbers                    # the printed JSON is the file's
    assert set(numbers) == set(FIGS)


def test_fig_6_1_optimal_flux_and_10_percent_efficiency(run):
    f = json.loads((run[1] / "efficiency.json").read_text())["fig6_1"]
    assert f["psi_opt_0rpm_1Nm"] == pytest.approx(0.477, abs=2e-3)     # seed 6.3.1: 0.47 Vs
    assert f["psi_opt_10pct"] == pytest.approx(0.33, abs=5e-3)
    assert f["eta_10pct_rated_flux"] == pytest.approx(0.63, abs=0.05)  # seed: about 60 %
    assert f["eta_10pct_opt"] == pytest.approx(0.87, abs=0.05)         # seed: about 90 %
    loads = {d["load"]: d for d in f["loads"]}
    assert set(loads) == set(F.LOADS)
    # half load: optimum 0.74 Vs (seed: "reducing the flux to 0.75 Vs"); rated: clipped to 0.9 Vs
    assert loads[0.5]["psi_opt"] == pytest.approx(0.75, abs=0.01)
    assert loads[1.0]["psi_opt"] > 0.9 and loads[1.0]["psi_sat"] == 0.9
    for d in f["loads"]:                             # the optimum never loses against rated flux
        assert d["eta_opt"] >= d["eta_rated_flux"] - 1e-12
        assert d["p_loss_opt"] <= d["p_loss_rated_flux"] + 1e-9


@pytest.mark.parametrize("fig", ["fig6_2", "fig6_3"])
def test_fig_6_2_6_3_approximation_vs_bvp_and_steady_state(run, fig):
    f = json.loads((run[1] / "efficiency.json").read_text())[fig]
    assert f["lam"] == (200.0 if fig == "fig6_2" else 50.0)
    names = [c[0] for c in F.CASES] if fig == "fig6_2" else [F.CASES[2][0]]
    assert list(f["cases"]) == names
    for name, c in f["cases"].items():
        assert c["J_approx"] <= c["J_steady_state"], name
        assert c["J_bvp"] <= c["J_approx"], name                  # the BVP is the optimum
        assert f["eta"] <= c["mu"] <= f["lam"] and c["n_iter"] <= 10, name   # (6.33)
        if fig == "fig6_2":
            assert c["max_flux_error"] < 0.1, name


def test_cli_registers_efficiency_subcommand(tmp_path, monkeypatch):
    from drive_ros import cli

    ap = cli.build_parser()
    assert "analysis figures of chapter 6 (Fig. 6.1-6.3)" in ap.format_help()
    a = ap.parse_args(["efficiency", "--out", str(tmp_path)])
    assert a.func is cli.cmd_efficiency and a.out == str(tmp_path)
    with pytest.raises(SystemExit):
        with contextlib.redirect_stderr(io.StringIO()):
            ap.parse_args(["efficiency"])                          # --out is required
    calls = []
    monkeypatch.setattr(F, "compute_all", lambda out: calls.append(out) or {"ok": 1})
    with contextlib.redirect_stdout(io.StringIO()):
        assert a.func(a) == 0
    assert calls == [str(tmp_path)]
