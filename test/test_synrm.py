"""SynRM plant tests: saturated flux model (Hinkkanen et al. 2017) and RK4 plant vs references.

The references are written here, not taken from the plant: the current model straight from the
published formula, and the plant ODE in the *stationary* frame, (2.6) ``u_ab = R_s i_ab +
dPsi_ab/dt`` with ``Psi_ab`` as the state (no rotor-frame cross terms), integrated by solve_ivp.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drive_ros.core.mechanics import ImposedSpeed, InertiaLoad
from drive_ros.core.params import FluxHarmonic, PMSMParams
from drive_ros.core.profiles import Profile
from drive_ros.core.synrm import (SEED_LINEAR_L_D, SEED_LINEAR_L_Q, SEED_SYNRM, SynRMParams,
                                  SynRMPlant)
from drive_ros.core.transforms import ab_to_abc, rot

T_S = 62.5e-6
N_PERIODS = 320  # 20 ms
RPM = 2 * math.pi / 60
HARMONICS = (FluxHarmonic(6, 0.02, 0.015, 0.3), FluxHarmonic(12, 0.008, 0.006, -1.0))
TOL = dict(method="DOP853", rtol=1e-10, atol=1e-12)
# Hinkkanen et al. (2017), 6.7-kW SynRM: odd exponents (non-polynomial model)
HINKKANEN_6K7 = SynRMParams(R_s=0.55, a_d0=17.4, a_dd=373.0, S=5, a_q0=52.1, a_qq=658.0, T=1,
                            a_dq=1120.0, U=1, V=0, i_rated=21.9, tau_rated=20.1,
                            omega_rated=3175 * RPM, u_rated=302.0)


def ref_current(p, psi_d, psi_q):
    """The published model: i_d = (a_d0 + a_dd|psi_d|^S + a_dq/(V+2)|psi_d|^U|psi_q|^(V+2)) psi_d,
    i_q = (a_q0 + a_qq|psi_q|^T + a_dq/(U+2)|psi_d|^(U+2)|psi_q|^V) psi_q."""
    ad, aq = abs(psi_d), abs(psi_q)
    i_d = (p.a_d0 + p.a_dd * ad ** p.S + p.a_dq / (p.V + 2) * ad ** p.U * aq ** (p.V + 2)) * psi_d
    i_q = (p.a_q0 + p.a_qq * aq ** p.T + p.a_dq / (p.U + 2) * ad ** (p.U + 2) * aq ** p.V) * psi_q
    return i_d, i_q


def ref_i_ab(p, psi_ab, th):
    """Stationary-frame current from the stationary-frame total flux at electrical angle th."""
    c, s = math.cos(th), math.sin(th)
    psi_d, psi_q = c * psi_ab[0] + s * psi_ab[1], -s * psi_ab[0] + c * psi_ab[1]
    for h in p.harmonics:
        psi_d -= h.psi_d * math.cos(h.order * th + h.phase)
        psi_q -= h.psi_q * math.sin(h.order * th + h.phase)
    i_d, i_q = ref_current(p, psi_d, psi_q)
    return np.array([c * i_d - s * i_q, s * i_d + c * i_q])


def ref_rhs(p, u_of_t_th, tau_L=None, J=None, fr=0.0, omega_const=0.0):
    """(2.6) in αβ with state (psi_a, psi_b, theta_m, omega_m); torque 1.5 n_p Psi x i."""
    def f(t, x):
        th_m, om = x[2], (omega_const if J is None else x[3])
        th = p.n_p * th_m
        i_ab = ref_i_ab(p, x[:2], th)
        u_ab = u_of_t_th(t, th)
        d_om = 0.0
        if J is not None:
            tau_m = 1.5 * p.n_p * (x[0] * i_ab[1] - x[1] * i_ab[0])
            d_om = (tau_m - tau_L - fr * om) / J
        return [u_ab[0] - p.R_s * i_ab[0], u_ab[1] - p.R_s * i_ab[1], om, d_om]
    return f


def plant_i_ab(plant):
    return rot(plant.theta_el) @ plant.analog()["i_dq"]


CASES = {  # (speed rpm, harmonics, hold, load, bias of the dq voltage (V))
    "standstill": (0.0, (), "ab", None, (0.0, 0.0)),
    "standstill-harmonics": (0.0, HARMONICS, "ab", None, (0.0, 0.0)),
    "1000rpm": (1000.0, (), "ab", None, (0.0, 0.0)),
    "1000rpm-harmonics": (1000.0, HARMONICS, "ab", None, (0.0, 0.0)),
    "1000rpm-dq-hold": (1000.0, (), "dq", None, (0.0, 0.0)),
    "inertia": (1000.0, (), "ab", "inertia", (0.0, 0.0)),
    "inertia-harmonics": (1000.0, HARMONICS, "ab", "inertia", (0.0, 0.0)),
    # both flux components change sign (the model is only C¹ across psi_d = 0)
    "flux-reversal-harmonics": (1000.0, HARMONICS, "ab", None, (-80.0, -60.0)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_open_loop_matches_solve_ivp(case):
    """Random held voltages around the steady state of a saturated point, 20 ms, vs (2.6)."""
    rpm, harmonics, hold, load, bias = CASES[case]
    p = SynRMParams(harmonics=harmonics)
    w_m0 = rpm * RPM
    i0 = (1.0, 1.5)  # saturated start: L_dd,inc = 0.28 H, L_qq,inc = 0.09 H
    J = fr = None
    if load:
        J, fr = 2e-3, 1e-3
        tl = Profile.from_points([(0.0, 0.5), (10.03e-3, -0.5)])  # step inside a period
        plant = SynRMPlant(p, T_S, InertiaLoad(J, tl, friction=fr), hold=hold, i_dq0=i0,
                           theta_m0=0.3, omega_m0=w_m0)
    else:
        plant = SynRMPlant(p, T_S, ImposedSpeed(Profile.constant(w_m0)), hold=hold, i_dq0=i0,
                           theta_m0=0.3)
    rng = np.random.default_rng(11)
    psi_i0 = np.array(p.flux(i0))
    th0 = p.n_p * 0.3
    h0 = np.array(p.harmonic_flux(th0))
    x = np.array([*(rot(th0) @ (psi_i0 + h0)), 0.3, w_m0])
    err, i_max, i_min, psi_min = 0.0, -math.inf, math.inf, np.full(2, math.inf)
    for k in range(N_PERIODS):
        t0, t1 = k * T_S, (k + 1) * T_S
        th, w = p.n_p * x[2], p.n_p * x[3]
        psi_dq = rot(-th) @ x[:2]
        u_dq = np.array([p.R_s * i0[0] - w * psi_dq[1], p.R_s * i0[1] + w * psi_dq[0]])
        u_dq += np.array(bias) + rng.uniform(-100.0, 100.0, 2)
        if hold == "ab":
            u = rot(th + 0.5 * w * T_S) @ u_dq
            u_fun = lambda t, th_, u=u: u  # noqa: E731
        else:
            u = u_dq
            u_fun = lambda t, th_, u=u: rot(th_) @ u  # noqa: E731
        if load:
            edges = [t0] + [b * 1e-9 for b in tl.times_ns if t0 < b * 1e-9 < t1] + [t1]
            for ta, tb in zip(edges, edges[1:]):
                f = ref_rhs(p, u_fun, tau_L=tl.value(round(ta * 1e9)), J=J, fr=fr)
                x = solve_ivp(f, (ta, tb), x, **TOL).y[:, -1]
        else:
            x = solve_ivp(ref_rhs(p, u_fun, omega_const=w_m0), (t0, t1), x, **TOL).y[:, -1]
        plant.step(u)
        i_ref = ref_i_ab(p, x[:2], p.n_p * x[2])
        err = max(err, float(np.max(np.abs(plant_i_ab(plant) - i_ref))))
        i_dq_ref = rot(-p.n_p * x[2]) @ i_ref
        i_max, i_min = max(i_max, *i_dq_ref), min(i_min, *i_dq_ref)
        psi_i = rot(-p.n_p * x[2]) @ x[:2] - np.array(p.harmonic_flux(p.n_p * x[2]))
        psi_min = np.minimum(psi_min, psi_i)
        assert plant.theta_m == pytest.approx(x[2], abs=1e-10)
        assert plant.omega_m == pytest.approx(x[3], abs=1e-9)
    assert plant.t_ns == N_PERIODS * 62_500
    assert err <= 1e-8
    if bias[0]:  # from (1, 1.5) A to deep negative saturation through psi = 0
        assert np.all(psi_min < -0.3) and i_min < -2.0
    else:  # the currents did move, in the saturated region
        assert i_max > 1.6 and i_min < 1.0
    if load:
        assert abs(plant.omega_m - w_m0) > 1.0  # the speed did vary


def test_flux_current_round_trip():
    rng = np.random.default_rng(5)
    for p in (SEED_SYNRM, HINKKANEN_6K7):
        worst_psi = worst_i = 0.0
        for _ in range(3000):  # psi -> i -> psi over the operating range and beyond
            psi = rng.uniform(-1.5, 1.5, 2) * (0.6 if p is HINKKANEN_6K7 else 1.0)
            back = p.flux(p.current(psi))
            worst_psi = max(worst_psi, float(np.max(np.abs(back - psi))))
        for _ in range(3000):  # i -> psi -> i, 1e-9 A .. 1e4 A, all quadrants
            i = rng.normal(size=2) * 10.0 ** rng.uniform(-9, 4)
            psi = p.flux(i)
            worst_i = max(worst_i, float(np.sum(np.abs(p.current(psi) - i)) / np.sum(np.abs(i))))
            assert np.array_equal(np.array(ref_current(p, *psi)), p.current(psi))
        assert worst_psi <= 1e-14
        assert worst_i <= 1e-13
    assert np.array_equal(SEED_SYNRM.flux((0.0, 0.0)), [0.0, 0.0])
    with pytest.raises(ValueError, match="i_dq"):
        SEED_SYNRM.flux((math.nan, 1.0))


def _fd_jacobian(p, psi, h=1e-8):  # small h: the odd-exponent model is only C¹ at psi = 0
    cols = [(p.current(psi + h * e) - p.current(psi - h * e)) / (2 * h) for e in np.eye(2)]
    return np.column_stack(cols)


def test_incremental_inductance_symmetric_positive_definite():
    """d i / d psi (finite differences of the model) is symmetric — a magnetic energy exists —
    and positive definite; the analytic matrices and the energy agree with it."""
    for p in (SEED_SYNRM, HINKKANEN_6K7):
        scale = p.i_rated
        for i_d in np.linspace(-2.0, 2.0, 9) * scale:
            for i_q in np.linspace(-2.0, 2.0, 9) * scale:
                psi = p.flux((i_d, i_q))
                G = _fd_jacobian(p, psi)
                assert abs(G[0, 1] - G[1, 0]) <= 1e-7 * np.max(np.abs(G))
                assert np.min(np.linalg.eigvalsh(0.5 * (G + G.T))) > 0
                assert np.allclose(p.inverse_inductance(psi), G, rtol=1e-5, atol=1e-8)
                L = p.incremental_inductance((i_d, i_q))
                assert np.array_equal(L, L.T)
                assert np.min(np.linalg.eigvalsh(L)) > 0
                assert np.allclose(L @ G, np.eye(2), atol=1e-6)
                h = 1e-6  # dW = 1.5 i·dpsi
                grad = [(p.magnetic_energy(psi + h * e) - p.magnetic_energy(psi - h * e)) / (2 * h)
                        for e in np.eye(2)]
                assert np.allclose(grad, 1.5 * p.current(psi), rtol=1e-6, atol=1e-9)
    # cross-saturation is really there: off-diagonal incremental inductance at rated MTPA
    L = SEED_SYNRM.incremental_inductance((1.0, math.sqrt(3.0)))
    assert abs(L[0, 1]) > 0.1 * L[1, 1]
    assert SEED_SYNRM.flux((1.0, math.sqrt(3.0)))[0] < 0.95 * SEED_SYNRM.flux((1.0, 0.0))[0]


def test_linear_model_is_off_by_large_factors_at_rated_current():
    """Section 4.2.2: the controller's L_d = 350 mH, L_q = 280 mH are half the unsaturated
    (small-current) values, and at rated current they are off by a factor >= 2 on an axis."""
    p = SEED_SYNRM
    lin = np.array([SEED_LINEAR_L_D, SEED_LINEAR_L_Q])
    # small signal at zero current: twice the controller model ("the inductance is then halved")
    L0 = np.diag(p.incremental_inductance((0.0, 0.0)))
    assert L0 == pytest.approx(2 * lin, rel=0.01)
    assert p.secant_inductances((0.0, 0.1))[1] == pytest.approx(2 * SEED_LINEAR_L_Q, rel=0.1)
    # rated current at the seed's 60° current angle (Fig. 4.15 c/d)
    a = math.radians(60.0)
    i_rated = (p.i_rated * math.cos(a), p.i_rated * math.sin(a))
    L_inc = np.diag(p.incremental_inductance(i_rated))
    L_sec = np.array(p.secant_inductances(i_rated))
    factors = np.maximum(L_inc / lin, lin / L_inc)
    assert np.max(factors) >= 2.0
    assert np.max(np.maximum(L_sec / lin, lin / L_sec)) >= 1.5
    # d axis saturates strongly: at i_sd = 2 A ("saturated", Fig. 4.15 a/b) a quarter of 350 mH
    assert p.incremental_inductance((2.0, 0.0))[0, 0] <= 0.5 * SEED_LINEAR_L_D
    assert p.incremental_inductance((2.0, 0.0))[0, 0] <= 0.2 * L0[0]
    # the model's MTPA angle at rated current is the seed's 60°, and tau_rated is its torque
    assert math.degrees(p.mtpa_angle(p.i_rated)) == pytest.approx(60.0, abs=1.0)
    assert p.torque(i_rated) == pytest.approx(p.tau_rated, rel=0.01)
    assert p.torque((2.0, 0.0)) == 0.0 and p.torque((0.0, 2.0)) == 0.0  # no PM torque


@pytest.mark.parametrize("harmonics", [(), HARMONICS], ids=["no_harmonics", "harmonics"])
@pytest.mark.parametrize("load", ["imposed", "inertia"])
def test_power_balance_over_saturated_transient(harmonics, load):
    """input = copper + mechanical (+ harmonic) + ΔW_magnetic to 1e-9 relative, and the
    energy integrals agree with an independent quadrature of the sampled powers."""
    p = SynRMParams(harmonics=harmonics)
    if load == "imposed":  # speed ramp 0 -> 1500 rpm over 20 ms (RK4 with varying speed)
        mech = ImposedSpeed(Profile.from_points([(0, 0.0), (0.02, 1500 * RPM)], "linear"))
    else:
        mech = InertiaLoad(2e-4, Profile.constant(0.3))  # no friction: see the check below
    plant = SynRMPlant(p, T_S, mech, i_dq0=(0.0, 0.0))
    W0 = plant.magnetic_energy()
    rng = np.random.default_rng(2)
    samples = []
    targets = [(0.75, 0.3), (0.6, 0.32), (0.78, 0.05), (0.3, -0.33)]  # deep in saturation
    for psi_ref in targets:  # a simple model-based flux regulator as the test driver
        for _ in range(80):
            a = plant.analog()
            samples.append((a["i_dq"], a["torque"] * a["omega_m"]))
            th, w = plant.theta_el, p.n_p * a["omega_m"]
            psi, i = a["psi_dq"], a["i_dq"]
            u_dq = (0.05 * (np.asarray(psi_ref) - psi) / T_S + p.R_s * i
                    + w * np.array([-psi[1], psi[0]]) + rng.uniform(-20.0, 20.0, 2))
            plant.step(rot(th + 0.5 * w * T_S) @ u_dq)
    a = plant.analog()
    samples.append((a["i_dq"], a["torque"] * a["omega_m"]))
    e = plant.energy
    dW = plant.magnetic_energy() - W0
    terms = [e["input"], e["copper"], e["mechanical"], e["harmonic"], dW]
    resid = e["input"] - e["copper"] - e["mechanical"] - e["harmonic"] - dW
    assert abs(resid) <= 1e-9 * sum(abs(t) for t in terms)
    assert (e["harmonic"] != 0.0) == bool(harmonics)
    # the transient was saturated: i_d beyond 2 A (L_dd,inc < 0.1 H) and |i_q| beyond 1.7 A
    i_all = np.array([s[0] for s in samples])
    assert np.max(i_all[:, 0]) > 2.0 and np.max(np.abs(i_all[:, 1])) > 1.7
    # independent trapezoid quadrature of the sampled powers (loose: sampling error)
    p_cu = 1.5 * p.R_s * np.sum(i_all ** 2, axis=1)
    p_me = np.array([s[1] for s in samples])
    trapz = lambda y: float(np.sum(0.5 * (y[1:] + y[:-1])) * T_S)  # noqa: E731
    assert e["copper"] == pytest.approx(trapz(p_cu), rel=2e-3)
    if load == "imposed":
        assert e["mechanical"] == pytest.approx(trapz(p_me), rel=2e-3)
        assert plant.omega_m == mech.omega_at(plant.t_ns)  # the profile's value, exactly
        assert plant.theta_m == pytest.approx(0.5 * 1500 * RPM * 0.02, rel=1e-12)
    else:  # shaft: ∫tau omega = ΔE_kin + tau_L Δtheta (constant load, no friction), exactly
        e_shaft = 0.5 * mech.J * plant.omega_m ** 2 + 0.3 * plant.theta_m
        assert e["mechanical"] == pytest.approx(e_shaft, rel=1e-9)
    assert abs(e["mechanical"]) > 0.05 * e["input"]


def test_analog_signals_torque_and_flux():
    p = SynRMParams(harmonics=HARMONICS)
    plant = SynRMPlant(p, T_S, ImposedSpeed(Profile.constant(1000 * RPM)), i_dq0=(1.0, 1.5),
                       theta_m0=0.2)
    rng = np.random.default_rng(4)
    for k in range(40):
        plant.step(rng.uniform(-100, 100, 2))
    a = plant.analog()
    assert set(a) == {"i_abc", "i_dq", "theta_m", "omega_m", "torque", "psi_dq"}
    th = plant.theta_el
    assert a["i_abc"] == pytest.approx(ab_to_abc(rot(th) @ a["i_dq"]), abs=1e-14)
    assert a["i_dq"] == pytest.approx(plant.i_dq, abs=0)
    assert a["psi_dq"] == pytest.approx(p.flux(a["i_dq"]) + np.array(p.harmonic_flux(th)),
                                        abs=1e-12)
    assert a["torque"] == pytest.approx(p.torque(a["i_dq"], th), rel=1e-11)
    assert a["theta_m"] == pytest.approx(0.2 + 40 * T_S * 1000 * RPM, abs=1e-12)
    assert a["omega_m"] == 1000 * RPM
    assert plant.t_ns == 40 * 62_500


def test_steady_state_and_determinism():
    """Standstill, constant dq voltage: i -> u / R_s; two identical plants agree bit for bit."""
    p = SEED_SYNRM
    mk = lambda: SynRMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), hold="dq")  # noqa
    a, b = mk(), mk()
    u = np.array([18.0, 12.0])  # -> (1.5, 1.0) A
    for _ in range(8000):  # 0.5 s, > 10 time constants of the saturated machine
        a.step(u)
        b.step(u)
    assert a.i_dq == pytest.approx(u / p.R_s, abs=1e-6)
    assert np.array_equal(a.psi_dq, b.psi_dq) and a.energy == b.energy


def test_params_helpers_and_validation():
    p = SEED_SYNRM
    lin = p.linear_model()
    assert isinstance(lin, PMSMParams)
    assert (lin.L_d, lin.L_q, lin.psi_pm, lin.R_s, lin.n_p) == (0.35, 0.28, 0.0, p.R_s, p.n_p)
    for tau in (1.67, 0.5, -1.0):
        i = p.current_for_torque(tau)
        assert p.torque(i) == pytest.approx(tau, rel=1e-10)
        assert math.atan2(abs(i[1]), i[0]) == pytest.approx(math.radians(60.0), abs=1e-12)
    for i in ((1.0, 0.0), (1.0, math.sqrt(3.0)), (-2.0, 0.5), (0.3, -1.2)):
        L_sec = p.secant_inductances(i)
        psi = p.flux(i)
        assert L_sec[0] * i[0] == pytest.approx(psi[0], rel=1e-12)
        if i[1]:
            assert L_sec[1] * i[1] == pytest.approx(psi[1], rel=1e-12)
    # zero current on an axis: the small-signal limit (q at (1, 0): cross-saturated)
    assert p.secant_inductances((1.0, 0.0))[1] == pytest.approx(
        p.incremental_inductance((1.0, 0.0))[1, 1], rel=1e-12)
    for bad in (dict(R_s=0.0), dict(a_d0=-1.0), dict(S=-1.0), dict(n_p=1.5),
                dict(a_dq=math.inf), dict(harmonics=(1.0,))):
        with pytest.raises(ValueError):
            SynRMParams(**bad)
    mech = ImposedSpeed(Profile.constant(10.0))
    with pytest.raises(ValueError, match="params"):
        SynRMPlant(PMSMParams(), T_S, mech)
    with pytest.raises(ValueError, match="T_s"):
        SynRMPlant(p, 62.5e-6 + 1e-13, mech)
    with pytest.raises(ValueError, match="hold"):
        SynRMPlant(p, T_S, mech, hold="abc")
    with pytest.raises(ValueError, match="i_dq0"):
        SynRMPlant(p, T_S, mech, i_dq0=(1.0,))
    with pytest.raises(ValueError, match="omega_m0"):
        SynRMPlant(p, T_S, mech, omega_m0=5.0)
    plant = SynRMPlant(p, T_S, mech)
    with pytest.raises(ValueError, match="u"):
        plant.step([1.0, math.nan])
    with pytest.raises(ValueError, match="u"):
        plant.step([1.0, 2.0, 3.0])
