"""The IM plant's iron-loss branch (machine.im.iron_loss, IMParams.iron_loss): R_Fe in parallel to
the magnetizing branch of the T circuit (drive_ros.core.im, "Iron-loss branch").

Attacks: the exponential-Rosenbrock step against scipy's Radau on the same equations (written
here independently), the R_Fe -> ∞ limit (today's plant), the steady state against the T
circuit's phasor solution, the power balance with the branch's dissipation, determinism, graph
= in-process, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drive_ros.core import scenario
from drive_ros.core.bench import controller_params, im_params
from drive_ros.core.im import TABLE_B2_SATURATION, IMParams, IMPlant
from drive_ros.core.mechanics import ImposedSpeed, InertiaLoad
from drive_ros.core.profiles import Profile
from drive_ros.core.stepper import SignalCollector, run

from conftest import SCENARIOS, run_cli

RPM = 2.0 * math.pi / 60.0
KEY = "machine.im.iron_loss"
BASE = SCENARIOS / "fig6_5a_im_dynamic_torque_step_1_0Nm.yaml"
SAT = IMParams(saturation=TABLE_B2_SATURATION, iron_loss=True)


def reference_rhs(p: IMParams, u, J=None, friction=0.0, tau_load=0.0):
    """The T circuit with R_Fe across the magnetizing branch, state
    (Psi_s, Psi_r, Psi_m, theta, omega, e_in, e_cu_s, e_cu_r, e_mech, e_fe), stator frame:
    i_s + i_r = i_mag(Psi_m) + i_Fe, dPsi_m/dt = R_Fe i_Fe, torque -3/2 n_p Psi_r x i_r."""
    L_ss, L_rs = p.L_s - p.L_m, p.L_r - p.L_m

    def rhs(_t, y):
        s, r, m, om = y[0:2], y[2:4], y[4:6], y[7]
        i_s, i_r = (s - m) / L_ss, (r - m) / L_rs
        mm = math.hypot(*m)
        i_fe = i_s + i_r - p.i_m(mm) / mm * m
        tq = -1.5 * p.n_p * (r[0] * i_r[1] - r[1] * i_r[0])
        w = p.n_p * om
        dom = 0.0 if J is None else (tq - tau_load - friction * om) / J
        return np.r_[u - p.R_s * i_s, -p.R_r * i_r + w * np.array([-r[1], r[0]]), p.R_fe * i_fe,
                     om, dom, 1.5 * u @ i_s, 1.5 * p.R_s * i_s @ i_s, 1.5 * p.R_r * i_r @ i_r,
                     tq * om, 1.5 * p.R_fe * i_fe @ i_fe]
    return rhs


def _state(pl: IMPlant) -> np.ndarray:
    return np.r_[pl.psi_s_ab, pl.psi_r_ab, pl.psi_m_ab, pl.theta_m, pl.omega_m]


def _voltage(k: int) -> np.ndarray:
    """A rotating 300 V vector that jumps 0.2 rad per period (excites the R_Fe transient)."""
    return np.array([300.0 * math.cos(0.2 * k), 300.0 * math.sin(0.2 * k)])


@pytest.mark.parametrize("load", ["speed", "inertia"])
def test_plant_matches_radau_with_the_iron_loss_branch(load):
    """40 periods of 125 µs at 2000 rpm (imposed) or on a light inertia with load torque,
    saturated: fluxes within 1e-9 Vs (exprb32 with the exact Jacobian: measured ≈ 3e-11), energy
    terms within 1e-5 of their size (the energies integrate the power terms' second-order Taylor
    forms along each substep's linearized flow, relative error ≈ (lambda h)^2 / 10 with
    lambda h <= 0.004). The R_Fe eigenvalue ≈ 2.9e5 1/s is 36 times 1/T_s."""
    T_s, w0 = 125e-6, 2000 * RPM
    if load == "speed":
        mech, ref = ImposedSpeed(Profile.from_points([[0.0, w0]])), {}
    else:
        mech = InertiaLoad(0.002, Profile.from_points([[0.0, 1.5]]), friction=0.001)
        ref = {"J": 0.002, "friction": 0.001, "tau_load": 1.5}
    pl = IMPlant(SAT, T_s, mech, i_s0=(3.0, 1.0), psi_r0=(0.9, 0.0), omega_m0=w0)
    y = np.r_[_state(pl), np.zeros(5)]
    e = np.zeros(5)
    for k in range(40):
        u = _voltage(k)
        pl.step(u)
        y = solve_ivp(reference_rhs(SAT, u, **ref), (0.0, T_s), y, method="Radau", rtol=1e-12,
                      atol=1e-15).y[:, -1]
        b = pl.power_balance()
        e += [b[k] for k in ("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe")]
        assert pl.last_path == "exprb"
    np.testing.assert_allclose(_state(pl)[:6], y[:6], rtol=0, atol=1e-9)
    assert abs(pl.omega_m - y[7]) <= 1e-9 * w0
    np.testing.assert_allclose(e, y[8:], rtol=1e-5)
    assert y[12] > 0.1  # the branch dissipates (≈ 0.17 J): a missing R_Fe term would show


def test_large_r_fe_tends_to_the_plant_without_the_branch():
    """R_Fe -> ∞: i_Fe = u_m / R_Fe -> 0 and the plant tends to today's (RK4, saturated). With
    R_Fe = 1e9 Ω the currents differ by O(u_m / R_Fe) ≈ 3e-7 A; with 1400 Ω by ≈ 0.1 A."""
    mech = ImposedSpeed(Profile.from_points([[0.0, 2000 * RPM]]))
    args = dict(T_s=125e-6, mechanics=mech, i_s0=(3.0, 1.0), psi_r0=(0.9, 0.0))
    plants = {R: IMPlant(IMParams(saturation=TABLE_B2_SATURATION, R_fe=R, iron_loss=True),
                         **args) for R in (1e9, 1400.0)}
    today = IMPlant(IMParams(saturation=TABLE_B2_SATURATION), **args)
    for k in range(80):
        for pl in (*plants.values(), today):
            pl.step(_voltage(k))
    assert today.last_path == "rk4"
    d_big = np.abs(plants[1e9].i_s_ab - today.i_s_ab).max()
    d_fe = np.abs(plants[1400.0].i_s_ab - today.i_s_ab).max()
    assert d_big <= 1e-5, d_big
    assert d_fe >= 1e-2, d_fe
    # the dissipation u_m^2 / R_Fe scales with 1/R_Fe (u_m nearly the same: the 1400 Ω branch
    # loads the machine by a few %)
    r = plants[1e9].power_balance()["e_fe"] * 1e9 / (plants[1400.0].power_balance()["e_fe"] * 1400)
    assert 0.8 <= r <= 1.25, r


def _phasors(p: IMParams, U: complex, w_s: float, w_el: float) -> dict:
    """Steady state of the T circuit (stator-frame phasors, peak): Z_m = R_Fe || jw L_m,
    Z_r = R_r w/(w - w_el) + jw L_rs, I_s = U / (R_s + jw L_ss + Z_m || Z_r)."""
    L_ss, L_rs = p.L_s - p.L_m, p.L_r - p.L_m
    Z_m = 1.0 / (1.0 / p.R_fe + 1.0 / (1j * w_s * p.L_m))
    Z_r = p.R_r * w_s / (w_s - w_el) + 1j * w_s * L_rs
    I_s = U / (p.R_s + 1j * w_s * L_ss + 1.0 / (1.0 / Z_m + 1.0 / Z_r))
    E = U - (p.R_s + 1j * w_s * L_ss) * I_s  # air-gap voltage jw Psi_m
    I_r = -E / Z_r
    Psi_m = E / (1j * w_s)
    Psi_r = L_rs * I_r + Psi_m
    return {"I_s": I_s, "Psi_r": Psi_r, "Psi_m": Psi_m, "P_fe": 1.5 * abs(E) ** 2 / p.R_fe,
            "torque": -1.5 * p.n_p * (Psi_r.conjugate() * I_r).imag}


def test_steady_state_matches_the_t_circuit_phasors():
    """Linear magnetics, 50 Hz, 300 V, 2900 rpm (slip 3.3 %), started in the phasor steady state:
    over two cycles the sampled currents stay on the phasor, the mean iron loss and the torque
    are the circuit's. The zero-order hold is compensated (samples at mid-period divided by
    sinc(w T/2): the held vector's fundamental is the phasor); its harmonics at w + 2 pi m/T
    move the sampled current by about the sum of their currents, ≈ 3e-4 A at T = 20 µs (below).
    Without R_Fe the current differs by ≈ 0.2 A."""
    p = IMParams(iron_loss=True)
    T, w_s, w_el, U = 20e-6, 2 * math.pi * 50.0, 2900 * RPM, 300.0
    ss = _phasors(p, U, w_s, w_el)
    c = lambda z: (z.real, z.imag)  # noqa: E731
    pl = IMPlant(p, T, ImposedSpeed(Profile.from_points([[0.0, w_el]])), i_s0=c(ss["I_s"]),
                 psi_r0=c(ss["Psi_r"]), psi_m0=c(ss["Psi_m"]))
    x = w_s * T / 2
    n = round(2 * 2 * math.pi / w_s / T)  # two cycles
    err = e_fe = 0.0
    tq = []
    for k in range(n):
        u = U * np.exp(1j * w_s * (k + 0.5) * T) * x / math.sin(x)
        pl.step(c(u))
        i = ss["I_s"] * np.exp(1j * w_s * (k + 1) * T)
        err = max(err, abs(complex(*pl.i_s_ab) - i))
        e_fe += pl.power_balance()["e_fe"]
        tq.append(pl.analog()["torque"])
    # the held vector's lines at w_m = w + 2 pi m / T have |U_m| = U |x / (x + pi m)|; at the
    # sampling instants their currents add up to at most sum |U_m / Z(w_m)| (the T circuit);
    # the start holds the fundamental only, so the free response to the lines' missing initial
    # state (of the same size, decaying with the rotor time constant) comes on top: 3 x the sum
    bound = sum(abs(_phasors(p, U * x / (x + math.pi * m), w_s + 2 * math.pi * m / T,
                             w_el)["I_s"]) for m in range(-3000, 3001) if m)
    assert 1e-5 <= bound <= 1e-3 and err <= 3.0 * bound, (err, bound)
    assert abs(e_fe / (n * T) - ss["P_fe"]) <= 1e-3 * ss["P_fe"]
    assert abs(np.mean(tq) - ss["torque"]) <= 1e-3 * abs(ss["torque"])
    no_fe = _phasors(IMParams(R_fe=1e12), U, w_s, w_el)
    assert abs(no_fe["I_s"] - ss["I_s"]) >= 100 * 3.0 * bound
    # the torque is the rotor's, -3/2 n_p Psi_r x i_r; 3/2 n_p Psi_m x i_s (the torque without
    # the branch) is off by 3/2 n_p Psi_m x i_Fe, ten times the tolerance above
    i_fe = (ss["I_s"] + (ss["Psi_r"] - ss["Psi_m"]) / (p.L_r - p.L_m)) - ss["Psi_m"] / p.L_m
    assert abs(1.5 * (ss["Psi_m"].conjugate() * i_fe).imag) >= 1e-2 * abs(ss["torque"])


def test_power_balance_closes_with_the_branch_dissipation():
    """Saturated plant on an inertia, 400 periods of a jumping voltage: input = copper + iron +
    mechanical + dW (W = ∫ i dpsi of the leakages and the magnetizing curve) within 1e-6 of the
    energy throughput (the energy quadrature's error, see above, ≈ 1e-8 measured); the iron
    loss is 1e-2 of it, so a balance without it fails."""
    mech = InertiaLoad(0.01, Profile.from_points([[0.0, 0.5]]), friction=0.001)
    pl = IMPlant(SAT, 125e-6, mech, i_s0=(3.0, 0.0), psi_r0=(0.6, 0.0))
    tot = {k: 0.0 for k in ("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe", "d_w", "residual")}
    for k in range(400):
        pl.step(0.5 * _voltage(k))
        b = pl.power_balance()
        for key in tot:
            tot[key] += b[key]
    through = sum(abs(tot[k]) for k in ("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe", "d_w"))
    assert abs(tot["residual"]) <= 1e-6 * through, tot
    assert tot["e_fe"] >= 1e-3 * through, tot


def signals(sc):
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    return collect.signals()


def test_option_off_is_bit_identical_and_on_is_deterministic():
    """``enabled: false`` gives the scenario without the key bit for bit; enabled, two in-process
    runs are bit-identical, the run differs, the controller's model has no branch."""
    over = ["duration=0.06"]
    a = scenario.load(BASE, over)
    b = scenario.load(BASE, over + [f"{KEY}.enabled=false"])
    assert not im_params(b).iron_loss
    sa, sb = signals(a), signals(b)
    for topic in sa:
        for field in sa[topic]:
            assert np.array_equal(sa[topic][field], sb[topic][field]), (topic, field)
    c = scenario.load(BASE, over + [f"{KEY}.enabled=true"])
    assert im_params(c).iron_loss and not controller_params(c).iron_loss
    s1, s2 = signals(c), signals(c)
    for topic in s1:
        for field in s1[topic]:
            assert np.array_equal(s1[topic][field], s2[topic][field]), (topic, field)
    assert not np.array_equal(sa["i_s_abc"]["x"], s1["i_s_abc"]["x"])
    assert s1["energy_loss"]["z"][-1] > 0.0


def test_graph_run_gives_the_in_process_bag(tmp_path):
    """The plant stage with the branch in the node graph records the in-process bag byte for
    byte."""
    out = {}
    for name, extra in (("graph", []), ("ip", ["--in-process"])):
        out[name] = tmp_path / name
        run_cli("run", BASE, "--out", out[name], "--set", "duration=0.02", "--set",
                f"{KEY}.enabled=true", *extra)
    assert ((out["graph"] / "bag" / "bag_0.mcap").read_bytes()
            == (out["ip"] / "bag" / "bag_0.mcap").read_bytes())


@pytest.mark.parametrize("sets,field", [
    ([f"{KEY}.enabled=maybe"], rf"{KEY}\.enabled"),
    ([f"{KEY}.enabled=true", "machine.im.leakage_saturation.enabled=true"], rf"{KEY}\.enabled"),
])
def test_bad_iron_loss_names_the_field(sets, field):
    with pytest.raises(scenario.ScenarioError, match=field):
        scenario.load(BASE, sets)


def test_iron_loss_is_only_for_the_im():
    with pytest.raises(scenario.ScenarioError, match=rf"{KEY}\.enabled: only for machine.type im"):
        scenario.load(SCENARIOS / "demo.yaml", [f"{KEY}.enabled=true"])


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path):
    proc = run_cli("run", BASE, "--out", tmp_path / "x", "--set", f"{KEY}.enabled=3",
                   check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{KEY}.enabled" in lines[0], proc.stderr
    assert not (tmp_path / "x").exists()


def test_params_and_plant_reject_unsupported_combinations():
    with pytest.raises(ValueError, match="iron_loss"):
        IMParams(iron_loss=1)
    from drive_ros.core.im import LeakageSaturation
    with pytest.raises(ValueError, match="iron_loss"):
        IMParams(iron_loss=True, leakage=LeakageSaturation())
    mech = ImposedSpeed(Profile.from_points([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="hold"):
        IMPlant(SAT, 125e-6, mech, hold="dq", psi_r0=(0.5, 0.0))
    with pytest.raises(ValueError, match="psi_m0"):
        IMPlant(IMParams(), 125e-6, mech, psi_m0=(0.1, 0.0))
