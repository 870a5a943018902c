"""Plant tests: PMSM model (2.6)–(2.11) against independent references, transforms, voltage limit.

The references are written here from the seed's equations, not from the plant's code:
(2.8)/(2.9) (and (2.11)) in rotor coordinates, and, for flux harmonics, the stationary-frame voltage
equation (2.6) with the flux derivative taken by complex-step differentiation.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drive_ros.core.inverter import VoltageLimit
from drive_ros.core.mechanics import ImposedSpeed, InertiaLoad
from drive_ros.core.params import TABLE_B1, FluxHarmonic, PMSMParams
from drive_ros.core.pmsm import PMSMPlant
from drive_ros.core.profiles import Profile
from drive_ros.core.transforms import ab_to_abc, ab_to_dq, abc_to_ab, dq_to_ab, rot

T_S = 62.5e-6
N_PERIODS = 160  # 10 ms
RATED = 3000 * 2 * math.pi / 60  # rad/s
HARMONICS = (FluxHarmonic(6, 0.010, 0.008, 0.3), FluxHarmonic(12, 0.004, 0.003, -1.0))
TOL = dict(method="DOP853", rtol=1e-10, atol=1e-12)


def ref_dq_rhs(p, u_of_t, omega_of_t, theta_of_t):
    """(2.8)/(2.9) with speed and angle given as functions of time."""
    def f(t, i):
        w = p.n_p * omega_of_t(t)
        u_d, u_q = u_of_t(t, theta_of_t(t))
        return [-p.R_s / p.L_d * i[0] + w * p.L_q / p.L_d * i[1] + u_d / p.L_d,
                -p.R_s / p.L_q * i[1] - w * p.L_d / p.L_q * i[0] - w * p.psi_pm / p.L_q
                + u_q / p.L_q]
    return f


def psi_ab(p, i_ab, th):
    """Stationary-frame flux of (2.7) plus harmonics; works for complex ``th``."""
    c, s = np.cos(th), np.sin(th)
    i_d, i_q = c * i_ab[0] + s * i_ab[1], -s * i_ab[0] + c * i_ab[1]
    psi_d = p.L_d * i_d + p.psi_pm + sum(h.psi_d * np.cos(h.order * th + h.phase)
                                         for h in p.harmonics)
    psi_q = p.L_q * i_q + sum(h.psi_q * np.sin(h.order * th + h.phase) for h in p.harmonics)
    return np.array([c * psi_d - s * psi_q, s * psi_d + c * psi_q])


def ref_ab_rhs(p, u_ab_of_t, omega_el, theta_of_t):
    """(2.6): u_ab = R i_ab + dPsi_ab/dt, dPsi_ab/dt = L_ab(th) di_ab/dt + omega_el dPsi_ab/dth."""
    def f(t, i_ab):
        th = theta_of_t(t)
        dpsi_dth = np.imag(psi_ab(p, i_ab, th + 1e-30j)) / 1e-30
        L_ab = rot(th) @ np.diag([p.L_d, p.L_q]) @ rot(-th)
        return np.linalg.solve(L_ab, u_ab_of_t(t) - p.R_s * i_ab - omega_el * dpsi_dth)
    return f


def random_voltages(p, omega_m, hold, seed=1):
    """Held voltages around the back-EMF, αβ (``hold="ab"``) or dq, one per period."""
    rng = np.random.default_rng(seed)
    w = p.n_p * omega_m
    out = []
    for k in range(N_PERIODS):
        u_dq = np.array([0.0, w * p.psi_pm]) + rng.uniform(-60.0, 60.0, 2)
        out.append(rot(p.n_p * omega_m * k * T_S) @ u_dq if hold == "ab" else u_dq)
    return out


@pytest.mark.parametrize("harmonics", [(), HARMONICS], ids=["linear_flux", "harmonics_6_12"])
@pytest.mark.parametrize("hold", ["ab", "dq"])
@pytest.mark.parametrize("omega_m", [0.0, RATED], ids=["standstill", "3000rpm"])
def test_exact_step_matches_solve_ivp_at_constant_speed(omega_m, hold, harmonics):
    p = PMSMParams(harmonics=harmonics)
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(omega_m)), hold=hold,
                      i_dq0=(1.0, -2.0))
    w = p.n_p * omega_m
    i_ref = np.array([1.0, -2.0])
    err = i_max = 0.0
    for k, u in enumerate(random_voltages(p, omega_m, hold)):
        t0 = k * T_S
        theta = lambda t: w * t  # noqa: E731
        if harmonics:  # stationary-frame reference (2.6) with harmonics
            u_ab = (lambda t, u=u: u) if hold == "ab" else (lambda t, u=u: rot(theta(t)) @ u)
            sol = solve_ivp(ref_ab_rhs(p, u_ab, w, theta), (t0, t0 + T_S),
                            dq_to_ab(i_ref, theta(t0)), **TOL)
            i_ref = ab_to_dq(sol.y[:, -1], theta(t0 + T_S))
        else:  # rotor-frame reference (2.8)/(2.9)
            u_dq = ((lambda t, th, u=u: rot(-th) @ u) if hold == "ab"
                    else (lambda t, th, u=u: u))
            sol = solve_ivp(ref_dq_rhs(p, u_dq, lambda t: omega_m, theta), (t0, t0 + T_S),
                            i_ref, **TOL)
            i_ref = sol.y[:, -1]
        plant.step(u)
        err = max(err, float(np.max(np.abs(plant.i_dq - i_ref))))
        i_max = max(i_max, float(np.max(np.abs(i_ref))))
    assert plant.t_ns == N_PERIODS * 62_500
    assert plant.theta_m == pytest.approx(omega_m * N_PERIODS * T_S, abs=1e-12)
    assert err <= 1e-8
    assert i_max > 1.0  # the currents did move


LOADS = {  # load torque (N·m): a step, and a ramp, both with breakpoints inside a period
    "step": (Profile.from_points([(0.0, 0.0), (5.01e-3, 4.0)]),
             lambda t: 4.0 if t >= 5.01e-3 else 0.0),
    "ramp": (Profile.from_points([(0.0, 0.0), (2.0e-3, 0.0), (8.01e-3, 6.0)], "linear"),
             lambda t: min(max(t - 2.0e-3, 0.0), 6.01e-3) / 6.01e-3 * 6.0),
}


@pytest.mark.parametrize("harmonics, load_kind", [((), "step"), (HARMONICS, "ramp")],
                         ids=["linear_flux-step", "harmonics_6_12-ramp"])
def test_inertia_load_matches_solve_ivp_with_2_11(harmonics, load_kind):
    """Free shaft with a load-torque profile: RK4 path vs (2.8)–(2.11)."""
    p = PMSMParams(harmonics=harmonics)
    J, fr = 2e-3, 1e-3
    load, tau_L_of_t = LOADS[load_kind]
    plant = PMSMPlant(p, T_S, InertiaLoad(J, load, friction=fr), hold="ab", omega_m0=100.0)

    def f(t, x):  # x = (i_d, i_q, theta_m, omega_m - 100 rad/s): rtol acts on the deviation
        i_d, i_q, th_m, om = x[0], x[1], x[2], x[3] + 100.0
        th, w = p.n_p * th_m, p.n_p * om
        u_d, u_q = rot(-th) @ u_ab
        psi_d, psi_q, e_d, e_q = p.L_d * i_d + p.psi_pm, p.L_q * i_q, 0.0, 0.0
        for h in p.harmonics:  # Psi_h and omega_el dPsi_h/dth
            c, s = math.cos(h.order * th + h.phase), math.sin(h.order * th + h.phase)
            psi_d, psi_q = psi_d + h.psi_d * c, psi_q + h.psi_q * s
            e_d, e_q = e_d - w * h.order * h.psi_d * s, e_q + w * h.order * h.psi_q * c
        # u = R i + L di/dt + omega_el dPsi_h/dth + omega_el J Psi  ((2.8)/(2.9) for no harmonics)
        di_d = (u_d - p.R_s * i_d - e_d + w * psi_q) / p.L_d
        di_q = (u_q - p.R_s * i_q - e_q - w * psi_d) / p.L_q
        tau_m = 1.5 * p.n_p * (psi_d * i_q - psi_q * i_d)
        return [di_d, di_q, om, (tau_m - tau_L_of_t(t) - fr * om) / J]  # (2.11), friction

    rng = np.random.default_rng(7)
    x = np.zeros(4)
    err = 0.0
    for k in range(N_PERIODS):
        t0, t1 = k * T_S, (k + 1) * T_S
        w = p.n_p * (x[3] + 100.0)
        u_dq = np.array([-w * p.L_q * x[1], w * p.psi_pm + p.R_s * 6.0]) + rng.uniform(-30, 30, 2)
        u_ab = rot(p.n_p * x[2]) @ u_dq
        edges = [t0] + [b * 1e-9 for b in load.times_ns if t0 < b * 1e-9 < t1] + [t1]
        for ta, tb in zip(edges, edges[1:]):
            x = solve_ivp(f, (ta, tb), x, **TOL).y[:, -1]
        plant.step(u_ab)
        err = max(err, float(np.max(np.abs(plant.i_dq - x[:2]))))
        assert plant.theta_m == pytest.approx(x[2], abs=1e-10)
        assert plant.omega_m - 100.0 == pytest.approx(x[3], abs=1e-9)
    assert err <= 1e-8
    assert abs(x[3]) > 1.0  # the speed did vary


def test_imposed_speed_ramp_matches_solve_ivp():
    """Speed ramp (RK4 path, speed varying) vs (2.8)/(2.9) with the ramp's angle."""
    p = TABLE_B1
    a = 2000.0  # rad/s²
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.from_points([(0, 0), (1, a)], "linear")),
                      hold="ab")
    omega = lambda t: a * t  # noqa: E731
    theta = lambda t: p.n_p * 0.5 * a * t * t  # noqa: E731
    rng = np.random.default_rng(3)
    i_ref = np.zeros(2)
    err = 0.0
    for k in range(N_PERIODS):
        t0 = k * T_S
        u_ab = rot(theta(t0)) @ (np.array([0.0, p.n_p * omega(t0) * p.psi_pm])
                                 + rng.uniform(-60, 60, 2))
        rhs = ref_dq_rhs(p, lambda t, th: rot(-th) @ u_ab, omega, theta)
        i_ref = solve_ivp(rhs, (t0, t0 + T_S), i_ref, **TOL).y[:, -1]
        plant.step(u_ab)
        err = max(err, float(np.max(np.abs(plant.i_dq - i_ref))))
    assert plant.omega_m == pytest.approx(a * N_PERIODS * T_S, rel=1e-12)
    assert plant.theta_m == pytest.approx(0.5 * a * (N_PERIODS * T_S) ** 2, rel=1e-12)
    assert err <= 1e-8


def test_steady_state_equals_closed_form():
    """Constant dq voltage, constant speed: (2.8)/(2.9) with d/dt = 0."""
    p = TABLE_B1
    omega_m = 2000 * 2 * math.pi / 60
    w = p.n_p * omega_m
    u = np.array([-60.0, 250.0])
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(omega_m)), hold="dq")
    for _ in range(3200):  # 0.2 s = 25 L_q/R_s
        plant.step(u)
    A = np.array([[p.R_s, -w * p.L_q], [w * p.L_d, p.R_s]])
    i_ss = np.linalg.solve(A, u - np.array([0.0, w * p.psi_pm]))
    assert np.max(np.abs(plant.i_dq - i_ss)) < 1e-9
    assert np.max(np.abs(i_ss)) > 1.0


def test_sixth_harmonic_gives_ripple_at_six_times_f_el():
    p = PMSMParams(harmonics=(FluxHarmonic(6, 0.01, 0.01, 0.0),))
    omega_m = 1000 * 2 * math.pi / 60  # f_el = 50 Hz
    f_el = p.n_p * omega_m / (2 * math.pi)
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(omega_m)), hold="dq")
    u = np.array([-20.0, p.n_p * omega_m * p.psi_pm + 5.0])
    for _ in range(3200):  # settle
        plant.step(u)
    n = 1600  # 0.1 s, an integer number of 6 f_el periods
    i_q = np.empty(n)
    for k in range(n):
        plant.step(u)
        i_q[k] = plant.i_dq[1]
    spec = np.abs(np.fft.rfft(i_q - i_q.mean()))
    freqs = np.fft.rfftfreq(n, T_S)
    assert freqs[np.argmax(spec)] == pytest.approx(6 * f_el)
    assert np.ptp(i_q) > 1e-2  # a real ripple, not rounding noise


def test_flux_and_torque_with_harmonics():
    p = PMSMParams(harmonics=HARMONICS)
    i_d, i_q, th = -2.0, 6.0, 0.7
    psi_d = (p.L_d * i_d + p.psi_pm + 0.010 * math.cos(6 * th + 0.3)
             + 0.004 * math.cos(12 * th - 1.0))
    psi_q = p.L_q * i_q + 0.008 * math.sin(6 * th + 0.3) + 0.003 * math.sin(12 * th - 1.0)
    assert np.allclose(p.flux([i_d, i_q], th), [psi_d, psi_q], rtol=1e-15)
    assert p.torque([i_d, i_q], th) == pytest.approx(1.5 * 3 * (psi_d * i_q - psi_q * i_d),
                                                     rel=1e-14)
    assert p.torque([i_d, i_q], th) != pytest.approx(TABLE_B1.torque([i_d, i_q]), rel=1e-3)


def test_reluctance_torque_2_10():
    p = TABLE_B1
    for i_dq in ([0.0, 5.0], [-3.0, 5.0], [2.0, -4.0]):
        i_d, i_q = i_dq
        expected = 1.5 * p.n_p * p.psi_pm * i_q + 1.5 * p.n_p * (p.L_d - p.L_q) * i_d * i_q
        assert p.torque(i_dq) == pytest.approx(expected, rel=1e-14, abs=1e-14)
    assert p.L_d < p.L_q
    assert p.torque([-3.0, 5.0]) > p.torque([0.0, 5.0])  # i_d < 0 adds reluctance torque
    assert p.torque([-3.0, 5.0]) - p.torque([0.0, 5.0]) == pytest.approx(
        1.5 * 3 * (4.8e-3 - 7.2e-3) * -3.0 * 5.0)
    assert p.i_q_for_torque(10.5) == pytest.approx(10.5 / (1.5 * 3 * 0.334))
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), i_dq0=(-3.0, 5.0))
    assert plant.analog()["torque"] == p.torque([-3.0, 5.0])


def test_table_b1_defaults_and_validation():
    p = TABLE_B1
    assert (p.R_s, p.L_d, p.L_q, p.psi_pm, p.n_p, p.k_fe) == (0.92, 4.8e-3, 7.2e-3, 0.334, 3, 1.27)
    assert (p.i_rated, p.tau_rated, p.u_rated) == (8.0, 10.5, 560.0)
    assert p.omega_rated == pytest.approx(314.159265, rel=1e-8)
    for field, bad in [("R_s", 0.0), ("L_d", -1e-3), ("L_q", 0.0), ("psi_pm", -0.1),
                       ("n_p", 0), ("n_p", 2.5)]:
        with pytest.raises(ValueError, match=field):
            PMSMParams(**{field: bad})
    with pytest.raises(ValueError, match="order"):
        FluxHarmonic(0, 0.01, 0.01, 0.0)


def test_plant_analog_signals_and_validation():
    p = TABLE_B1
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(100.0)), i_dq0=(1.0, 2.0),
                      theta_m0=0.4)
    a = plant.analog()
    assert np.allclose(ab_to_dq(abc_to_ab(a["i_abc"]), p.n_p * 0.4), [1.0, 2.0], atol=1e-14)
    assert a["i_abc"].sum() == pytest.approx(0.0, abs=1e-14)
    assert (a["theta_m"], a["omega_m"]) == (0.4, 100.0)
    with pytest.raises(ValueError, match="T_s"):
        PMSMPlant(p, 62.5e-6 + 1e-12, ImposedSpeed(Profile.constant(0.0)))
    with pytest.raises(ValueError, match="hold"):
        PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), hold="abc")
    with pytest.raises(ValueError, match="omega_m0"):
        PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), omega_m0=5.0)


def test_exact_step_is_deterministic_and_cache_free():
    """A plant that reuses its cached expm gives bit-identical results to fresh plants."""
    p = PMSMParams(harmonics=HARMONICS)
    mech = ImposedSpeed(Profile.constant(RATED))
    us = random_voltages(p, RATED, "ab", seed=5)[:40]
    plant = PMSMPlant(p, T_S, mech)
    i, th = np.zeros(2), 0.0
    for u in us:
        plant.step(u)
        fresh = PMSMPlant(p, T_S, mech, i_dq0=i, theta_m0=th)
        fresh.step(u)
        i, th = fresh.i_dq, fresh.theta_m
        assert np.array_equal(plant.i_dq, i)


def test_transforms_round_trip_and_amplitude_invariance():
    rng = np.random.default_rng(0)
    x_ab = rng.normal(size=2)
    th = 2.3
    assert np.allclose(dq_to_ab(ab_to_dq(x_ab, th), th), x_ab, atol=1e-15)
    assert np.allclose(abc_to_ab(ab_to_abc(x_ab)), x_ab, atol=1e-15)
    x_abc = rng.normal(size=3)
    x_abc -= x_abc.mean()
    assert np.allclose(ab_to_abc(abc_to_ab(x_abc)), x_abc, atol=1e-15)
    amp, phi = 7.0, 0.7  # balanced set of amplitude 7 -> vector of length 7 at angle phi
    bal = amp * np.cos(phi - np.array([0.0, 2 * math.pi / 3, 4 * math.pi / 3]))
    assert np.allclose(abc_to_ab(bal), [amp * math.cos(phi), amp * math.sin(phi)], atol=1e-14)
    assert np.allclose(ab_to_dq(abc_to_ab(bal), phi), [amp, 0.0], atol=1e-14)
    assert np.allclose(rot(th) @ rot(-th), np.eye(2), atol=1e-15)
    assert np.allclose(ab_to_dq([0.0, 1.0], math.pi / 2), [1.0, 0.0], atol=1e-15)


def test_voltage_limit_hexagon_and_circle():
    hexa = VoltageLimit("hexagon", u_dc=560.0)
    r_in = 560.0 / math.sqrt(3)
    assert hexa.inscribed_radius == pytest.approx(r_in)
    assert np.allclose(hexa.limit_ab([1000.0, 0.0]), [2 / 3 * 560.0, 0.0])  # vertex
    for k in range(6):  # all vertices and edge midpoints
        a = k * math.pi / 3
        v = hexa.limit_ab([2000 * math.cos(a), 2000 * math.sin(a)])
        assert np.hypot(*v) == pytest.approx(2 / 3 * 560.0)
        m = hexa.limit_ab([2000 * math.cos(a + math.pi / 6), 2000 * math.sin(a + math.pi / 6)])
        assert np.hypot(*m) == pytest.approx(r_in)
    inside = [0.6 * 560.0, 0.0]  # beyond the inscribed circle but inside near the vertex
    assert not hexa.saturated(inside)
    assert np.array_equal(hexa.limit_ab(inside), inside)
    out = 0.6 * 560.0 * np.array([math.cos(math.pi / 6), math.sin(math.pi / 6)])
    assert hexa.saturated(out)
    lim = hexa.limit_ab(out)
    assert np.hypot(*lim) == pytest.approx(r_in)
    assert np.allclose(lim / np.hypot(*lim), out / np.hypot(*out))  # direction kept
    assert not hexa.saturated(lim)
    th = 0.4  # dq limit = αβ limit seen in rotor coordinates
    u_dq = np.array([100.0, 400.0])
    assert np.allclose(hexa.limit_dq(u_dq, th), ab_to_dq(hexa.limit_ab(dq_to_ab(u_dq, th)), th))
    assert hexa.saturated(u_dq, theta_el=th)

    circ = VoltageLimit("circle", u_max=220.0)
    assert np.allclose(circ.limit_ab([300.0, 400.0]), [132.0, 176.0])
    assert np.allclose(circ.limit_dq([0.0, 300.0], 1.0), [0.0, 220.0])
    assert np.array_equal(circ.limit_ab([100.0, 50.0]), [100.0, 50.0])
    assert circ.inscribed_radius == 220.0
    for kwargs, field in [(dict(kind="square", u_max=1.0), "kind"),
                          (dict(kind="circle"), "u_max"),
                          (dict(kind="circle", u_max=-1.0), "u_max"),
                          (dict(kind="hexagon", u_dc=0.0), "u_dc"),
                          (dict(kind="circle", u_max=1.0, u_dc=1.0), "u_dc")]:
        with pytest.raises(ValueError, match=field):
            VoltageLimit(**kwargs)
