"""FCS predictive torque control of seed Appendix E: inverter, controller, saturated plant, run-ups.

References are written here independently of drive_ros.core.control.fcs,
drive_ros.core.pmsm_saturated and TwoLevelInverter: the inverter vectors from the
phase voltages, the controller's model from scipy's expm, the plant ODE in the stationary frame with
the flux linkage as state, integrated by solve_ivp.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from drive_ros.core import scenario
from drive_ros.core.control.fcs import T_S, U_DC, FCSController
from drive_ros.core.inverter import TwoLevelInverter, switching_frequency
from drive_ros.core.mechanics import ImposedSpeed, InertiaLoad
from drive_ros.core.metrics import iq_spectrum
from drive_ros.core.pmsm import PMSMPlant
from drive_ros.core.pmsm_saturated import (MT4_0530, MT4_Q_SATURATION, QAxisSaturation,
                                           SaturatedPMSMPlant)
from drive_ros.core.profiles import Profile
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.transforms import abc_to_ab, ab_to_dq, rot

from conftest import SCENARIOS

RPM = 2 * math.pi / 60
K_T = 1.5 * MT4_0530.n_p * MT4_0530.psi_pm


# --- inverter -------------------------------------------------------------------------------------

def test_inverter_seven_distinct_vectors():
    inv = TwoLevelInverter(U_DC)
    v = inv.vectors
    assert v.shape == (8, 2)
    # from the leg potentials S * u_dc (the common mode drops out of the Clarke transform)
    for s, legs in enumerate(inv.SWITCHES):
        np.testing.assert_allclose(v[s], abc_to_ab(np.array(legs) * U_DC), atol=1e-12)
    distinct = {tuple(np.round(x, 9)) for x in v}
    assert len(distinct) == 7
    np.testing.assert_allclose(v[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(v[7], 0.0, atol=1e-12)
    mag = np.hypot(v[1:7, 0], v[1:7, 1])
    np.testing.assert_allclose(mag, 2.0 / 3.0 * U_DC, rtol=1e-12)
    ang = np.degrees(np.arctan2(v[1:7, 1], v[1:7, 0])) % 360.0
    np.testing.assert_allclose(ang, [0, 60, 120, 180, 240, 300], atol=1e-9)
    assert [inv.commutations(0, s) for s in range(8)] == [0, 1, 2, 1, 2, 1, 2, 3]
    # hexagon: vertices in, beyond them out; inscribed circle u_dc/sqrt(3)
    assert inv.contains(v[2]) and not inv.contains(1.001 * v[2])
    r = U_DC / math.sqrt(3)
    assert inv.contains([0.0, 0.999 * r]) and not inv.contains([0.0, 1.001 * r])


# --- controller -----------------------------------------------------------------------------------

def ref_model(p, w, T):
    """Exact one-period map (rows for i_d, i_q) of the linear PMSM with a held αβ voltage."""
    A = np.zeros((5, 5))
    A[:2, :2] = [[-p.R_s / p.L_d, w * p.L_q / p.L_d], [-w * p.L_d / p.L_q, -p.R_s / p.L_q]]
    A[0, 2], A[1, 3], A[1, 4] = 1 / p.L_d, 1 / p.L_q, -w * p.psi_pm / p.L_q
    A[2, 3], A[3, 2] = w, -w
    return expm(A * T)[:2]


def ref_predict(p, T, i_dq, th, w, u_ab):
    return ref_model(p, w, T) @ np.r_[i_dq, ab_to_dq(u_ab, th), 1.0]


def test_model_matches_expm():
    ctrl = FCSController(MT4_0530, T_S, U_DC)
    for w in (0.0, 300.0, 3000 * RPM * 3, -500.0):
        np.testing.assert_allclose(ctrl.model(w), ref_model(MT4_0530, w, T_S), rtol=0,
                                   atol=1e-13)


@pytest.mark.parametrize("q", [1.0, 0.5, 0.2])
def test_fcs_picks_cost_minimizing_vector(q):
    """Brute force over all 8 states with the reference model: the chosen state has the minimal
    cost J = (i_q - i_q*)^2 + (i_d - i_d*)^2 of i[k+2], predicted from i_FB."""
    rng = np.random.default_rng(8)
    p, inv = MT4_0530, TwoLevelInverter(U_DC)
    ctrl = FCSController(p, T_S, U_DC, q=q, governor=False)
    prev_state, ref_prev = 0, np.zeros(2)
    for _ in range(200):
        i = rng.uniform(-15, 15, 2)
        th, w = rng.uniform(-10, 10), rng.uniform(-1000, 1000)
        r = np.array([rng.uniform(-2, 2), rng.uniform(-15, 15)])
        state, u = ctrl.step(i, th, w, r[1], r[0])
        pred = ref_predict(p, T_S, i, th, w, inv.vectors[prev_state])
        fb = q * pred + (1 - q) * ref_prev
        costs = [np.sum((ref_predict(p, T_S, fb, th + w * T_S, w, v) - r) ** 2)
                 for v in inv.vectors]
        sig = ctrl.signals()
        np.testing.assert_allclose(sig["i_pred"], pred, atol=1e-10)
        np.testing.assert_allclose(sig["i_fb"], fb, atol=1e-10)
        assert costs[state] <= min(costs) + 1e-9
        assert sig["cost"] == pytest.approx(costs[state], abs=1e-9)
        np.testing.assert_array_equal(u, inv.vectors[state])
        if state in (0, 7):  # zero vector: the state with fewer commutations
            assert inv.commutations(prev_state, state) <= inv.commutations(prev_state, 7 - state)
        prev_state, ref_prev = state, r


def test_governor_keeps_reachable_reference():
    """Governor: the reference memory is what the chosen vector reaches (model) only when the
    reference is out of the hexagon's reach; otherwise it is the reference."""
    ctrl = FCSController(MT4_0530, T_S, U_DC, q=0.2)
    ctrl.step([0.0, 0.0], 0.0, 0.0, 24.0)  # 24 A in one period: far out of reach
    sig = ctrl.signals()
    np.testing.assert_allclose(sig["i_ref_gov"], sig["i_next"])
    assert 0.5 < sig["i_next"][1] < 1.0
    ctrl.step([0.0, 0.1], 0.0, 0.0, 0.2)  # reachable
    np.testing.assert_allclose(ctrl.signals()["i_ref_gov"], [0.0, 0.2])


def test_exact_model_prediction_error_is_zero():
    """Linear plant = controller model, constant speed, q = 1: i[k+1|k] equals the next sample."""
    speed = 2000 * RPM
    plant = PMSMPlant(MT4_0530, T_S, ImposedSpeed(Profile.constant(speed)))
    ctrl = FCSController(MT4_0530, T_S, U_DC, q=1.0)
    u_now, pred, err = np.zeros(2), None, []
    for k in range(400):
        a = plant.analog()
        if pred is not None:
            err.append(np.abs(a["i_dq"] - pred).max())
        _, u_next = ctrl.step(a["i_dq"], MT4_0530.n_p * a["theta_m"], MT4_0530.n_p * speed,
                              8.0 if k > 20 else 0.0)
        pred = ctrl.signals()["i_pred"]
        plant.step(u_now)
        u_now = u_next
    assert max(err) < 1e-9
    assert abs(plant.i_dq[1] - 8.0) < 1.0  # and it tracks


# --- saturated plant ------------------------------------------------------------------------------

def test_saturation_curve():
    s, L0 = MT4_Q_SATURATION, MT4_0530.L_q
    for i in (-24.0, -3.0, 0.0, 1e-3, 5.3, 10.0, 24.0, 60.0):
        psi = s.flux(i, L0)
        assert psi / L0 * (1 + (abs(psi) / 0.35) ** 4) == pytest.approx(i, abs=1e-12)
    h = 1e-5
    for i in (5.3, 10.0, 24.0):
        num = (s.flux(i + h, L0) - s.flux(i - h, L0)) / (2 * h)
        assert s.incremental_inductance(i, L0) == pytest.approx(num, rel=1e-7)
    assert s.incremental_inductance(5.3, L0) > 0.98 * L0
    assert s.incremental_inductance(10.0, L0) > 0.85 * L0
    assert s.incremental_inductance(24.0, L0) < 0.45 * L0
    with pytest.raises(ValueError):
        QAxisSaturation(psi_knee=0.0, order=4.0)


def ref_rhs(p, sat, J=None):
    """Stationary frame, flux state: d psi_ab/dt = u_ab - R i_ab; d theta/dt = omega;
    J d omega/dt = 1.5 n_p (psi_a i_b - psi_b i_a) (no load)."""
    def rhs(t, x, u_ab, omega):
        psi_ab, th_m = x[:2], x[2]
        w_m = x[3] if J else omega
        th = p.n_p * th_m
        psi_d, psi_q = rot(-th) @ psi_ab
        i_dq = [(psi_d - p.psi_pm) / p.L_d, psi_q / p.L_q * (1 + (abs(psi_q) / sat.psi_knee)
                                                              ** sat.order)]
        i_ab = rot(th) @ i_dq
        d = [*(u_ab - p.R_s * i_ab), w_m]
        if J:
            d.append(1.5 * p.n_p * (psi_ab[0] * i_ab[1] - psi_ab[1] * i_ab[0]) / J)
        return d
    return rhs


def fcs_states(plant, n, i_q_ref):
    """A switching sequence from the FCS controller in closed loop on ``plant``."""
    ctrl = FCSController(MT4_0530, T_S, U_DC)
    states, u_now = [], np.zeros(2)
    for _ in range(n):
        a = plant.analog()
        s, u_next = ctrl.step(a["i_dq"], MT4_0530.n_p * a["theta_m"],
                              MT4_0530.n_p * a["omega_m"], i_q_ref)
        plant.step(u_now)
        states.append(s)
        u_now = u_next
    return [0] + states[:-1]


@pytest.mark.parametrize("inertia", [False, True])
def test_saturated_plant_vs_solve_ivp(inertia):
    """Open loop, 10 ms (325 periods) of a saturating switching sequence (i_q ≈ 20 A)."""
    p, sat, n = MT4_0530, MT4_Q_SATURATION, 325
    J = 2e-3 if inertia else None

    def mech():
        return (InertiaLoad(J, Profile.constant(0.0)) if inertia
                else ImposedSpeed(Profile.constant(1500 * RPM)))
    kw = dict(i_dq0=(0.5, 20.0), theta_m0=0.3, omega_m0=1500 * RPM)
    states = fcs_states(SaturatedPMSMPlant(p, T_S, mech(), sat, **kw), n, 20.0)
    plant = SaturatedPMSMPlant(p, T_S, mech(), sat, **kw)
    inv = TwoLevelInverter(U_DC)
    th0 = p.n_p * 0.3
    x = [*(rot(th0) @ [p.L_d * 0.5 + p.psi_pm, sat.flux(20.0, p.L_q)]), 0.3]
    if inertia:
        x.append(1500 * RPM)
    rhs = ref_rhs(p, sat, J)
    err, i_q_max = 0.0, 0.0
    for s in states:
        plant.step(inv.vectors[s])
        sol = solve_ivp(rhs, (0, T_S), x, method="DOP853", rtol=1e-12, atol=1e-13,
                        args=(inv.vectors[s], 1500 * RPM))
        x = sol.y[:, -1]
        th = p.n_p * x[2]
        psi_d, psi_q = rot(-th) @ x[:2]
        i_ref = np.array([(psi_d - p.psi_pm) / p.L_d, sat.current(psi_q, p.L_q)])
        err = max(err, np.abs(plant.analog()["i_dq"] - i_ref).max())
        i_q_max = max(i_q_max, i_ref[1])
    assert err < 1e-8, err
    assert i_q_max > 18.0
    assert plant.theta_m == pytest.approx(x[2], abs=1e-10)
    if inertia:
        assert plant.omega_m == pytest.approx(x[3], abs=1e-8)


# --- run-ups (Fig. E.1-E.3) -----------------------------------------------------------------------

DURATION = {10.0: 0.075, 24.0: 0.035}  # full run-ups to 3000 rpm with J = 2e-3 kg m^2
HF = (2e3, 16.25e3)  # "high-frequency" band of the i_q spectrum (Hz)


def bench_runup(q, i_max, duration, overrides=()):
    """The Fig. E.1/E.2 run-up scenario on the bench's loop (in-process stepper), per period k:
    ``t`` (s), the true ``i_dq`` (A) and ``omega_m`` (rad/s) at t_k, ``i_q_ref`` (A) given at
    t_k, ``state`` (the switching state applied over [t_k, t_k+1))."""
    name = f"fig{'E_1' if i_max == 10 else 'E_2'}_fcs_runup_{i_max:.0f}A_q{q:.1f}".replace(".", "_")
    sc = scenario.load(SCENARIOS / f"{name}.yaml", [f"duration={duration!r}", *overrides])
    col = SignalCollector(sc)
    run(sc, sink=col)
    sig = col.signals()
    i_dq = np.column_stack([sig["i_s_dq"]["x"], sig["i_s_dq"]["y"]])
    n = len(i_dq)
    return {"t": sig["i_s_dq"]["t"] * 1e-9, "i_dq": i_dq, "i_q_ref": sig["i_s_dq_ref"]["y"][:n],
            "omega_m": sig["rotor_state"]["velocity"][:n],
            "state": np.concatenate([[0], sig["switch_state"]["x"][:n - 1].astype(int)])}


@pytest.fixture(scope="module")
def runups():
    return {(i_max, q): bench_runup(q, i_max, DURATION[i_max])
            for i_max in DURATION for q in (1.0, 0.5, 0.2)}


def at_limit(r, i_max):
    """Samples where the speed loop demands the current limit, from 3 ms after the step."""
    lim = np.nonzero(r["i_q_ref"] >= 0.999 * i_max)[0]
    return slice(lim[0] + 100, lim[-1])


def hf_peak(r, i_max):
    f, m = iq_spectrum(r["i_dq"][at_limit(r, i_max), 1], T_S)
    sel = (f >= HF[0]) & (f <= HF[1])
    j = np.argmax(m[sel])
    return m[sel][j], f[sel][j]


def band_level(r, i_max, lo=4e3, hi=9e3):
    """Root sum of squares of the i_q spectrum in [lo, hi] Hz (A), a less noisy peak measure."""
    f, m = iq_spectrum(r["i_dq"][at_limit(r, i_max), 1], T_S)
    return float(np.sqrt(np.sum(m[(f >= lo) & (f <= hi)] ** 2)))


def rise_time(r, i_max):
    """Time (s) from the reference step to i_q >= 0.9 i_max."""
    return r["t"][np.argmax(r["i_dq"][:, 1] >= 0.9 * i_max)] - r["t"][np.argmax(r["i_q_ref"] > 0)]


def report(runups):
    lines = []
    for (i_max, q), r in runups.items():
        pk, fk = hf_peak(r, i_max)
        sl = at_limit(r, i_max)
        lines.append(f"{i_max:4.0f} A q={q}: HF peak {pk:.3f} A at {fk:.0f} Hz, "
                     f"4-9 kHz level {band_level(r, i_max):.3f} A, "
                     f"f_sw {switching_frequency(r['state'][sl], T_S):.0f} Hz, "
                     f"rise {rise_time(r, i_max) * 1e3:.3f} ms, "
                     f"max {r['i_dq'][:200, 1].max():.2f} A, "
                     f"mean i_q {r['i_dq'][sl, 1].mean():.2f} A")
    return "\n".join(lines)


def test_runup_reaches_rated_speed(runups):
    for (i_max, q), r in runups.items():
        assert r["omega_m"][-1] == pytest.approx(3000 * RPM, rel=0.01), (i_max, q)
        assert r["i_q_ref"].max() == pytest.approx(i_max)


def test_24A_ripple_peak_shrinks_at_q02(runups):
    """Saturated L_q at 24 A: a ripple peak of several kHz at q = 1 (seed: 6–7 kHz), little change
    at q = 0.5, markedly smaller at q = 0.2 (seed: disappears); rise unchanged."""
    print("\n" + report(runups))
    pk1, f1 = hf_peak(runups[24.0, 1.0], 24.0)
    pk05, _ = hf_peak(runups[24.0, 0.5], 24.0)
    pk02, _ = hf_peak(runups[24.0, 0.2], 24.0)
    pk10, _ = hf_peak(runups[10.0, 1.0], 10.0)
    assert 4e3 < f1 < 9e3
    assert pk1 > 5 * pk10  # the saturation ripple, absent at 10 A
    assert pk02 < 0.7 * pk1
    assert pk02 < pk05 <= pk1
    assert band_level(runups[24.0, 0.2], 24.0) < 0.75 * band_level(runups[24.0, 1.0], 24.0)
    t1 = rise_time(runups[24.0, 1.0], 24.0)
    for q in (0.5, 0.2):
        r = runups[24.0, q]
        assert abs(rise_time(r, 24.0) - t1) <= 2 * T_S
        assert r["i_dq"][:200, 1].max() < 1.25 * 24.0


def test_24A_ripple_needs_saturation():
    """The same run-up on the linear plant shows no such peak: it comes from the L_q error."""
    r = bench_runup(1.0, 24.0, 0.01, ["machine.saturation_q.enabled=false"])
    sl = slice(100, None)
    f, m = iq_spectrum(r["i_dq"][sl, 1], T_S)
    r_sat = bench_runup(1.0, 24.0, 0.01)
    f, m_sat = iq_spectrum(r_sat["i_dq"][sl, 1], T_S)
    band = (f > 4e3) & (f < 9e3)
    assert m_sat[band].max() > 3 * m[band].max()


def test_10A_q_values_alike(runups):
    """10 A (model nearly right): HF spectrum, switching frequency and rise alike for all q.

    Not alike (reported, not in the seed): at q = 0.2 the quantized choice has a dead band ~1/q
    times wider, a slow sawtooth below 2 kHz and a mean i_q deficit (~0.8 A) during the run-up."""
    r1 = runups[10.0, 1.0]
    pk1, _ = hf_peak(r1, 10.0)
    f1 = switching_frequency(r1["state"][at_limit(r1, 10.0)], T_S)
    for q in (0.5, 0.2):
        r = runups[10.0, q]
        pk, _ = hf_peak(r, 10.0)
        assert pk1 / 1.5 < pk < 1.5 * pk1
        assert switching_frequency(r["state"][at_limit(r, 10.0)], T_S) == pytest.approx(f1,
                                                                                         rel=0.2)
        assert abs(rise_time(r, 10.0) - rise_time(r1, 10.0)) <= T_S
        assert r["i_dq"][:200, 1].max() < 1.1 * 10.0
    mean = {q: runups[10.0, q]["i_dq"][at_limit(runups[10.0, q], 10.0), 1].mean()
            for q in (1.0, 0.2)}
    assert abs(mean[1.0] - 10.0) < 0.1
    assert 0.3 < 10.0 - mean[0.2] < 1.5


def test_iq_spectrum_and_switching_frequency():
    n = 3250
    t = np.arange(n) * T_S
    f0 = 650 / (n * T_S)  # on a bin, ≈ 6.5 kHz
    f, m = iq_spectrum(5.0 + 0.4 * np.sin(2 * np.pi * f0 * t), T_S)
    assert f[np.argmax(m)] == pytest.approx(f0)
    assert m.max() == pytest.approx(0.4, rel=1e-3)
    assert m[0] < 1e-6  # mean removed
    # 0 -> 1 -> 2 -> 7 -> 0 ...: 1 + 1 + 1 + 3 = 6 commutations per 4 periods
    states = np.tile([0, 1, 2, 7], 100)
    n_comm = 6 * 100 - 3  # the last 7 -> 0 is not in the sequence
    assert switching_frequency(states, T_S) == pytest.approx(n_comm / (6 * 400 * T_S))
