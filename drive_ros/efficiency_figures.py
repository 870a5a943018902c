"""Analysis figures of seed chapter 6 (Fig. 6.1–6.3) from :mod:`drive_ros.core.efficiency`.

Machine: Table B.2 (:data:`drive_ros.core.im.TABLE_B2`, rated 7.4 N·m, 2840 rpm, ψ_rated
0.9 Vs), all at rated speed. SI units: Vs, N·m, rad/s, W, J, s.

* Fig. 6.1 (:func:`fig6_1`): controllable losses (6.8)/(6.17) and the efficiency from them versus
  rotor flux 0.2–1.0 Vs for 10/25/50/100 % load, optimum (6.12) marked.
* Fig. 6.2 (:func:`fig6_2`, λ = 200 1/s): flux trajectories for 0 → rated, rated → 0.37 N·m and
  −half → rated torque (red: steady-state criterion ψ_sat(τ(t)) of (6.13); green: exact BVP (6.27);
  blue: approximation (6.28)–(6.33)), and the remainder e(μ, t_s) (6.29) over μ.
* Fig. 6.3 (:func:`fig6_3`): the third case with the slow transient λ = 50 1/s.

The flux starts at ψ_sat(m0), the steady-state optimum of the initial torque, and ends at
ψ_sat(m1). Loss integrals (6.22) are over the BVP horizon (≈ 1 s,
:func:`drive_ros.core.efficiency.default_horizon`) on a ≈ 10 µs grid (:data:`N_GRID` samples).
For the deviations from the seed (end value of the prototype with an active limit, t_s of (6.30))
see :mod:`drive_ros.core.efficiency`.

Command line: ``python -m drive_ros.efficiency_figures --out DIR`` (or ``drive-ros efficiency``)
writes ``fig6_1.png``, ``fig6_2.png``, ``fig6_3.png`` and ``efficiency.json`` and prints the JSON.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from drive_ros.core import efficiency as E
from drive_ros.core.im import RPM, TABLE_B2
from drive_ros.plot import pyplot

__all__ = ["LOADS", "CASES", "N_GRID", "fig6_1", "fig6_2", "fig6_3", "compute_all",
           "cmd_efficiency", "main"]

LOADS = (0.10, 0.25, 0.50, 1.00)
"""Loads of Fig. 6.1, fractions of the rated torque."""
CASES = (("0 → rated", 0.0, 7.4), ("rated → 0.37 N·m", 7.4, 0.37), ("−half → rated", -3.7, 7.4))
"""Fig. 6.2 torque transients (6.23): (name, m0, m1) in N·m."""
N_GRID = 100001
"""Samples of the common time grid over the BVP horizon (loss integrals, flux error)."""

_COLORS = {"steady": "tab:red", "bvp": "tab:green", "approx": "tab:blue"}


def _save(fig, out_png) -> Path:
    plt = pyplot()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def fig6_1(out_png, params=TABLE_B2, loads=LOADS) -> dict:
    """Fig. 6.1: steady-state controllable losses (W, (6.17) with ψ' = 0) and efficiency versus
    rotor flux 0.2–1.0 Vs at rated speed, per load (fractions of rated torque); optimum (6.12).

    Returns (Vs, efficiencies as fractions): per load ``psi_opt``, ``eta_rated_flux`` (at
    ψ_rated), ``eta_opt`` (at ψ_sat of (6.13)); the 10 % load values ``psi_opt_10pct``,
    ``eta_10pct_rated_flux``, ``eta_10pct_opt`` (seed ≈ 60 % / 90 %) and ``psi_opt_0rpm_1Nm``
    (seed 0.47 Vs).
    """
    plt = pyplot()
    w = params.omega_rated
    k = E.loss_coefficients(params, w)
    psi = np.linspace(0.2, 1.0, 401)
    iron = E.controllable_losses(params, psi / params.L_m, 0.0, psi, w).iron
    fig, (ax_l, ax_e) = plt.subplots(1, 2, figsize=(11, 4.5))
    per_load = []
    for frac in loads:
        tau = frac * params.tau_rated
        p_opt, p_sat = float(k.psi_opt(tau)), float(E.psi_sat(params, tau, w))
        lab = f"{frac:.0%} load ({tau:.2f} N·m)"
        line, = ax_l.semilogy(psi, k.power(psi, 0.0, tau), label=lab)
        ax_e.plot(psi, 100 * E.efficiency(params, psi, tau, w), color=line.get_color(), label=lab)
        if p_opt <= psi[-1]:
            ax_l.plot(p_opt, k.power(p_opt, 0.0, tau), "o", color=line.get_color())
            ax_e.plot(p_opt, 100 * E.efficiency(params, p_opt, tau, w), "o",
                      color=line.get_color())
        per_load.append({"load": frac, "tau": tau, "psi_opt": p_opt, "psi_sat": p_sat,
                         "p_loss_rated_flux": float(k.power(params.psi_rated, 0.0, tau)),
                         "p_loss_opt": float(k.power(p_sat, 0.0, tau)),
                         "eta_rated_flux": float(E.efficiency(params, params.psi_rated, tau, w)),
                         "eta_opt": float(E.efficiency(params, p_sat, tau, w))})
    ax_l.semilogy(psi, iron, "k:", label="iron losses (6.7)")
    for ax in (ax_l, ax_e):
        ax.axvline(params.psi_rated, color="0.5", lw=0.8, ls="--")
        ax.set_xlabel("rotor flux ψ_rd (Vs)")
        ax.grid(True, which="both", alpha=0.3)
    ax_l.set_ylabel("controllable losses (W)")
    ax_l.set_title("Ohmic and iron losses (6.8), ● optimum (6.12)")
    ax_e.set_ylabel("efficiency, controllable losses only (%)")
    ax_e.set_ylim(0, 100)
    ax_e.set_title(f"power efficiency at {params.omega_rated / RPM:.0f} rpm")
    ax_l.legend(fontsize=8)
    ax_e.legend(fontsize=8, loc="lower right")
    fig.suptitle("Fig. 6.1: steady-state losses and efficiency vs rotor flux, rated speed")
    _save(fig, out_png)
    ten = min(per_load, key=lambda d: abs(d["load"] - 0.1))
    return {"speed_rpm": params.omega_rated / RPM, "psi_rated": params.psi_rated,
            "loads": per_load, "psi_opt_10pct": ten["psi_opt"],
            "eta_10pct_rated_flux": ten["eta_rated_flux"], "eta_10pct_opt": ten["eta_opt"],
            "psi_opt_0rpm_1Nm": float(E.psi_opt(params, 1.0, 0.0))}


def _case(params, k, m0: float, m1: float, lam: float) -> dict:
    """BVP, approximation and steady-state criterion of one transient on the common grid."""
    w = params.omega_rated
    psi_hi = float(E.psi_max(params, w))
    psi0, psi_end = float(E.psi_sat(params, m0, w)), float(E.psi_sat(params, m1, w))
    bvp = E.solve_flux_bvp(k, psi0, psi_end, m0, m1, lam)
    t = np.linspace(0.0, bvp.T, N_GRID)
    tau, _ = E.torque_trajectory(t, m0, m1, lam)
    plan = E.plan_flux(k, psi0, m0, m1, psi_hi, lam)
    psi_b, dpsi_b, _ = bvp(t)
    psi_a, dpsi_a = plan(t)
    psi_s, dpsi_s = E.steady_state_flux(k, t, m0, m1, psi_hi, lam)
    err = np.abs(psi_a - psi_b)
    j_b, j_a, j_s = (E.loss_energy(k, t, p, d, tau)
                     for p, d in ((psi_b, dpsi_b), (psi_a, dpsi_a), (psi_s, dpsi_s)))
    return {"t": t, "bvp": psi_b, "approx": psi_a, "steady": psi_s, "plan": plan,
            "numbers": {"m0": m0, "m1": m1, "psi0": psi0, "psi_end": psi_end,
                        "mu": plan.mu, "n_iter": plan.n_iter, "f1": plan.f1,
                        "t_entry": bvp.t_entry, "horizon": bvp.T,
                        "max_flux_error": float(err.max()),
                        "t_max_flux_error": float(t[np.argmax(err)]),
                        "J_bvp": j_b, "J_approx": j_a, "J_steady_state": j_s,
                        "excess_approx": (j_a - j_b) / j_b,
                        "excess_steady_state": (j_s - j_b) / j_b}}


def fig6_2(out_png, lam: float = E.LAMBDA_DEFAULT, params=TABLE_B2, cases=CASES,
           title: str = "Fig. 6.2") -> dict:
    """Fig. 6.2: optimal flux trajectories at rated speed for the torque transients (6.23) ``cases``
    ((name, m0, m1) in N·m) with eigenvalue ``lam`` (1/s); left flux (Vs) over time (s), right the
    remainder e(μ, t_s) of (6.29) (W·V²s²) over μ (1/s), NR search range (6.33) shaded.

    Returns ``lam``, ``t_s`` (6.30) and per case (key = name): μ (1/s) and NR iterations of
    (6.32), the max flux error approximation vs BVP (Vs) and its instant, the loss integrals (6.22)
    ``J_bvp``, ``J_approx``, ``J_steady_state`` (J), their relative excess over the BVP, the BVP's
    entry time onto the 0.9 Vs limit (s, None if none) and horizon (s).
    """
    plt = pyplot()
    w = params.omega_rated
    k = E.loss_coefficients(params, w)
    n = len(cases)
    fig, axes = plt.subplots(n, 2, figsize=(11, 3.4 * n + 0.6), squeeze=False)
    out = {"lam": float(lam), "t_s": k.t_s, "eta": k.eta, "speed_rpm": w / RPM, "cases": {}}
    letters = "abcdefghijklmnop"
    for i, (name, m0, m1) in enumerate(cases):
        c = _case(params, k, m0, m1, lam)
        num, plan = c["numbers"], c["plan"]
        out["cases"][name] = num
        ax = axes[i, 0]
        t_end = min(3.0 * k.t_s + 5.0 / lam, num["horizon"])
        sel = c["t"] <= t_end
        step = max(1, int(sel.sum() // 2000))
        ts = c["t"][sel][::step]
        for key, lab in (("steady", f"steady state (6.13), {num['J_steady_state']:.1f} J"),
                         ("bvp", f"optimal, BVP (6.27), {num['J_bvp']:.1f} J"),
                         ("approx", f"approximation (6.28), μ = {plan.mu:.1f} 1/s, "
                                    f"{num['J_approx']:.1f} J")):
            ax.plot(ts, c[key][sel][::step], color=_COLORS[key], label=lab)
        ax.axvline(k.t_s, color="0.5", lw=0.8, ls=":", label="t_s = √(k3/k1) (6.30)")
        ax.set_xlim(0.0, t_end)
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("rotor flux ψ_rd (Vs)")
        ax.set_title(f"({letters[2 * i]}) {m0:g} → {m1:g} N·m ({name}), λ = {lam:g} 1/s",
                     fontsize=10)
        ax.legend(fontsize=7, loc="best")
        ax.grid(True, alpha=0.3)
        ax = axes[i, 1]
        mus = np.linspace(0.0, 1.1 * max(lam, k.eta), 400)
        e = np.array([E.remainder(k, float(mu), k.t_s, plan.f0, plan.f1, m0, m1, lam)[0]
                      for mu in mus])
        ax.plot(mus, e, color=_COLORS["approx"])
        inside = e[(mus >= k.eta) & (mus <= max(lam, k.eta))]   # y range: the search range
        lo, hi = min(inside.min(), 0.0), max(inside.max(), 0.0)
        ax.set_ylim(lo - 0.15 * (hi - lo), hi + 0.15 * (hi - lo))
        ax.axhline(0.0, color="k", lw=0.6)
        ax.axvspan(k.eta, max(lam, k.eta), color="0.9", label="search range η ≤ μ ≤ λ (6.33)")
        ax.plot(plan.mu, E.remainder(k, plan.mu, k.t_s, plan.f0, plan.f1, m0, m1, lam)[0], "o",
                color=_COLORS["approx"], label=f"NR: μ = {plan.mu:.1f} 1/s, {plan.n_iter} steps")
        ax.set_xlabel("flux eigenvalue μ (1/s)")
        ax.set_ylabel("e(μ, t_s) (W·V²s²)")
        ax.set_title(f"({letters[2 * i + 1]}) remainder (6.29) at t_s = {k.t_s * 1e3:.1f} ms",
                     fontsize=10)
        ax.legend(fontsize=7, loc="best")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{title}: flux trajectories (red steady state, green optimal, blue "
                 f"approximation), rated speed")
    _save(fig, out_png)
    return out


def fig6_3(out_png, lam: float = 50.0, params=TABLE_B2) -> dict:
    """Fig. 6.3: the third case of Fig. 6.2 (−half → rated torque) with a slow transient
    ``lam`` (1/s, seed 50 1/s), where the prototype (6.28) is less suited; as :func:`fig6_2`."""
    return fig6_2(out_png, lam, params, cases=CASES[2:], title="Fig. 6.3")


def compute_all(out_dir) -> dict:
    """Write fig6_1.png, fig6_2.png, fig6_3.png and efficiency.json to ``out_dir``; the numbers."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = {"fig6_1": fig6_1(out / "fig6_1.png"), "fig6_2": fig6_2(out / "fig6_2.png"),
           "fig6_3": fig6_3(out / "fig6_3.png")}
    (out / "efficiency.json").write_text(json.dumps(res, indent=2, ensure_ascii=False) + "\n")
    return res


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory for fig6_1.png, fig6_2.png, fig6_3.png, efficiency.json")


def cmd_efficiency(a) -> int:
    """Subcommand ``efficiency``: write the figures and the JSON to ``a.out``, print the JSON."""
    print(json.dumps(compute_all(a.out), indent=2, ensure_ascii=False))
    return 0


def main(argv=None) -> int:
    """Command line: ``--out DIR``; returns the exit code (0)."""
    ap = argparse.ArgumentParser(prog="drive-ros-efficiency", description=__doc__.splitlines()[0])
    _add_arguments(ap)
    return cmd_efficiency(ap.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
