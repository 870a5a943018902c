"""Induction machine plant: model of section 2.3 / Appendix C.2 (+ main-flux saturation, 2.6).

The references are written here from the seed's equations, not from the plant's code:

- linear magnetics: the stator-frame state model (2.16)–(2.19) in ``(i_s, Psi_r)`` with torque
  (2.20), sigma, gamma, beta, eta computed here from Table B.2;
- saturated magnetics: the voltage equations (2.12)/(2.13) in flux states ``(Psi_s, Psi_r)``, the
  flux linkages (2.14)/(2.15) with the magnetizing curve written here in its unscaled form
  ``i_m = psi / L_u (1 + (psi / psi_x)^k)`` (``L_u``, ``psi_x`` calibrated here from ``L_m`` at
  0.9 Vs),
  the magnetizing flux found by bracketing root search (``brentq``), torque (C.35);
- flux harmonics: ``psi_h = rot(rho) Σ [a cos(h rho + phi), b sin(h rho + phi)]``, ``rho = ∠Psi_r``,
  in the stator flux ``Psi_s = L_ss i_s + Psi_m + psi_h``; torque ``3/2 n_p (Psi_s - psi_h) x i_s``,
  harmonic power ``3/2 i_s·dpsi_h/dt`` by central differences along the trajectory.
"""
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from drive_ros.core.im import (TABLE_B2, TABLE_B2_SATURATED, IMParams, IMPlant,
                               MagnetizingCurve)
from drive_ros.core.mechanics import ImposedSpeed, InertiaLoad
from drive_ros.core.pmsm import PMSMPlant
from drive_ros.core.params import TABLE_B1, FluxHarmonic
from drive_ros.core.profiles import Profile
from drive_ros.core.transforms import ab_to_abc, rot

T_S = 62.5e-6
N_PERIODS = 320  # 20 ms
RPM = 2 * math.pi / 60
RATED = 2840 * RPM
PSI_N = 0.9
TOL = dict(method="DOP853", rtol=1e-10, atol=1e-12)
PARAMS = {"linear": TABLE_B2, "saturated": TABLE_B2_SATURATED}


def cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


J2 = np.array([[0.0, -1.0], [1.0, 0.0]])


class Ref:
    """Independent reference model (see module docstring)."""

    def __init__(self, p: IMParams):
        self.p = p
        self.Lss, self.Lrs = p.L_s - p.L_m, p.L_r - p.L_m
        sat = p.saturation
        if sat is None:
            self.L_u, self.psi_x, self.k = p.L_m, math.inf, 1.0
        else:  # secant at 0.9 Vs = L_m:  L_u / (1 + (0.9/psi_x)^k) = L_m
            self.k = sat.k
            self.psi_x = PSI_N * sat.a ** (-1.0 / sat.k)
            self.L_u = p.L_m * (1.0 + (PSI_N / self.psi_x) ** self.k)
        # linear constants (section 2.3)
        self.sigma = 1 - p.L_m ** 2 / (p.L_s * p.L_r)
        self.eta = p.R_r / p.L_r
        self.beta = p.L_m / (self.sigma * p.L_s * p.L_r)
        self.gamma = (p.R_s + p.L_m ** 2 / p.L_r ** 2 * p.R_r) / (self.sigma * p.L_s)

    def i_mag(self, psi):
        return psi / self.L_u * (1.0 + (psi / self.psi_x) ** self.k)

    def _root(self, c, W):
        """m with c m + i_mag(m) = W."""
        if W == 0.0:
            return 0.0
        return brentq(lambda m: c * m + self.i_mag(m) - W, 0.0, W / c, xtol=1e-300, rtol=1e-15)

    def psi_h(self, psi_r):
        """Harmonic stator flux (stator frame) at the rotor-flux angle; zero without harmonics."""
        if not self.p.harmonics:
            return np.zeros(2)
        rho = math.atan2(psi_r[1], psi_r[0])
        args = [h.order * rho + h.phase for h in self.p.harmonics]
        h_dq = [sum(h.psi_d * math.cos(a) for h, a in zip(self.p.harmonics, args)),
                sum(h.psi_q * math.sin(a) for h, a in zip(self.p.harmonics, args))]
        return rot(rho) @ np.array(h_dq)

    def psi_m(self, psi_s, psi_r):
        """Magnetizing flux from the total stator flux (harmonics included) and the rotor flux."""
        psi_s = psi_s - self.psi_h(psi_r)
        w = psi_s / self.Lss + psi_r / self.Lrs
        W = float(np.hypot(*w))
        if W == 0.0:
            return np.zeros(2)
        return self._root(1 / self.Lss + 1 / self.Lrs, W) * w / W

    def currents(self, psi_s, psi_r):
        pm = self.psi_m(psi_s, psi_r)
        return (psi_s - self.psi_h(psi_r) - pm) / self.Lss, (psi_r - pm) / self.Lrs, pm

    def psi_s_from(self, i_s, psi_r):
        """Stator flux from (i_s, Psi_r): Psi_r = L_rs (i_m - i_s) + Psi_m."""
        v = psi_r + self.Lrs * i_s
        V = float(np.hypot(*v))
        # |Psi_m| = m solves m + L_rs i_mag(m) = V, i.e. m / L_rs + i_mag(m) = V / L_rs
        pm = self._root(1 / self.Lrs, V / self.Lrs) * v / V if V else np.zeros(2)
        return self.Lss * i_s + pm + self.psi_h(psi_r)

    def energy(self, psi_s, psi_r):
        """3/2 (L_ss|i_s|²/2 + L_rs|i_r|²/2 + ∫ i_m dpsi)."""
        i_s, i_r, pm = self.currents(psi_s, psi_r)
        m = float(np.hypot(*pm))
        return 1.5 * (0.5 * self.Lss * i_s @ i_s + 0.5 * self.Lrs * i_r @ i_r
                      + quad(self.i_mag, 0.0, m, epsabs=0.0, epsrel=1e-13)[0])

    # --- right-hand sides -----------------------------------------------------------------------

    def u_ab(self, u, hold, psi_r):
        if hold == "ab":
            return u
        return rot(math.atan2(psi_r[1], psi_r[0])) @ u

    def rhs_linear(self, u, hold, omega_of_t):
        """(2.16)–(2.19), x = (i_s, Psi_r)."""
        p, g, b, e, sLs = self.p, self.gamma, self.beta, self.eta, self.sigma * self.p.L_s

        def f(t, x):
            i, pr = x[:2], x[2:4]
            w = p.n_p * omega_of_t(t)
            ua, ub = self.u_ab(u, hold, pr)
            return [-g * i[0] + b * e * pr[0] + b * w * pr[1] + ua / sLs,
                    -g * i[1] + b * e * pr[1] - b * w * pr[0] + ub / sLs,
                    -e * pr[0] - w * pr[1] + e * p.L_m * i[0],
                    -e * pr[1] + w * pr[0] + e * p.L_m * i[1]]
        return f

    def rhs_flux(self, u, hold, omega_of_t=None, inertia=None, omega0=0.0, energies=False):
        """(2.12)/(2.13) in flux states;
        x = (Psi_s, Psi_r[, theta_m, omega_m - omega0][, energies (+ harmonic power)])."""
        p = self.p

        def f(t, x):
            ps, pr = x[:2], x[2:4]
            i_s, i_r, pm = self.currents(ps, pr)
            if inertia is None:
                om = omega_of_t(t)
            else:
                om = x[5] + omega0
            ua = self.u_ab(u, hold, pr)
            dps = ua - p.R_s * i_s
            dpr = -p.R_r * i_r + p.n_p * om * (J2 @ pr)
            tau = 1.5 * p.n_p * cross(ps - self.psi_h(pr), i_s)
            out = list(dps) + list(dpr)
            if inertia is not None:
                J, fr, tau_L = inertia
                out += [om, (tau - tau_L(t) - fr * om) / J]
            if energies:
                eps = 1e-6  # central difference of Psi_m along the trajectory
                dx = np.array(out[:4])
                dpm = (self.psi_m(ps + eps * dx[:2], pr + eps * dx[2:])
                       - self.psi_m(ps - eps * dx[:2], pr - eps * dx[2:])) / (2 * eps)
                out += [1.5 * ua @ i_s, 1.5 * p.R_s * i_s @ i_s, 1.5 * p.R_r * i_r @ i_r,
                        tau * om, 1.5 * dpm @ dpm / p.R_fe]
                if p.harmonics:  # psi_h turns up to 13 times faster than Psi_r: a smaller step
                    e_h = 1e-8
                    dph = (self.psi_h(pr + e_h * dx[2:])
                           - self.psi_h(pr - e_h * dx[2:])) / (2 * e_h)
                    out.append(1.5 * i_s @ dph)
            return out
        return f


def rated_flux_state(p):
    """No-load state at rated flux: Psi_r = Psi_m = (0.9, 0), i_s = i_m(0.9)."""
    ref = Ref(p)
    return np.array([ref.i_mag(PSI_N), 0.0]), np.array([PSI_N, 0.0])


def voltage(p, theta_el, omega_el, i_d, rng, spread=60.0):
    """No-load steady-state voltage (linear estimate) at angle theta_el plus a random part."""
    u_dq = np.array([p.R_s * i_d, omega_el * p.L_s * i_d])
    return rot(theta_el) @ u_dq + rng.uniform(-spread, spread, 2)


# --- open loop against solve_ivp ---------------------------------------------------------------

@pytest.mark.parametrize("omega_m", [0.0, RATED], ids=["standstill", "2840rpm"])
@pytest.mark.parametrize("magnetics", ["linear", "saturated"])
def test_open_loop_matches_solve_ivp_ab_hold(magnetics, omega_m):
    """From rated flux with more than the magnetizing current: the flux rises into saturation."""
    p = PARAMS[magnetics]
    ref = Ref(p)
    i0, pr0 = rated_flux_state(p)
    i0 = (2.5 if omega_m == 0.0 else 1.25) * i0
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(omega_m)), hold="ab", i_s0=i0,
                    psi_r0=pr0)
    w = p.n_p * omega_m
    rng = np.random.default_rng(11)
    x = np.concatenate([i0, pr0]) if magnetics == "linear" else np.concatenate(
        [ref.psi_s_from(i0, pr0), pr0])
    err_i = err_psi = i_max = psi_max = 0.0
    psi_min = math.inf
    for k in range(N_PERIODS):
        t0 = k * T_S
        u = voltage(p, w * t0, w, i0[0], rng)
        if magnetics == "linear":
            f = ref.rhs_linear(u, "ab", lambda t: omega_m)
        else:
            f = ref.rhs_flux(u, "ab", lambda t: omega_m)
        x = solve_ivp(f, (t0, t0 + T_S), x, **TOL).y[:, -1]
        i_ref = x[:2] if magnetics == "linear" else ref.currents(x[:2], x[2:])[0]
        plant.step(u)
        err_i = max(err_i, float(np.max(np.abs(plant.i_s_ab - i_ref))))
        err_psi = max(err_psi, float(np.max(np.abs(plant.psi_r_ab - x[2:4]))))
        i_max = max(i_max, float(np.hypot(*i_ref)))
        psi_min, psi_max = min(psi_min, np.hypot(*x[2:4])), max(psi_max, np.hypot(*x[2:4]))
    assert plant.t_ns == N_PERIODS * 62_500
    assert plant.theta_m == pytest.approx(omega_m * N_PERIODS * T_S, abs=1e-12)
    assert err_i <= 1e-8 and err_psi <= 1e-8, (err_i, err_psi)
    assert i_max > 6.0  # the currents did move ...
    assert psi_max > 1.0 and psi_min < PSI_N + 0.01  # ... and the flux rose into saturation


def test_dq_hold_in_true_flux_frame_matches_solve_ivp():
    """hold='dq': the voltage turns with the true rotor flux during the period (RK4 path)."""
    p = TABLE_B2_SATURATED
    ref = Ref(p)
    i0, pr0 = rated_flux_state(p)
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(RATED)), hold="dq", i_s0=i0,
                    psi_r0=pr0)
    rng = np.random.default_rng(5)
    x = np.concatenate([ref.psi_s_from(i0, pr0), pr0])
    err = 0.0
    w = p.n_p * RATED
    for k in range(N_PERIODS // 2):
        t0 = k * T_S
        u = np.array([p.R_s * i0[0], w * p.L_s * i0[0]]) + rng.uniform(-60, 60, 2)
        x = solve_ivp(ref.rhs_flux(u, "dq", lambda t: RATED), (t0, t0 + T_S), x, **TOL).y[:, -1]
        plant.step(u)
        i_ref = ref.currents(x[:2], x[2:])[0]
        err = max(err, float(np.max(np.abs(plant.i_s_ab - i_ref))),
                  float(np.max(np.abs(plant.psi_r_ab - x[2:]))))
    assert err <= 1e-8


LOADS = {  # load torque (N·m) with breakpoints inside a period
    "step": (Profile.from_points([(0.0, 0.0), (5.01e-3, 5.0)]),
             lambda t: 5.0 if t >= 5.01e-3 else 0.0),
    "ramp": (Profile.from_points([(0.0, 0.0), (2.0e-3, 0.0), (8.01e-3, 6.0)], "linear"),
             lambda t: min(max(t - 2.0e-3, 0.0), 6.01e-3) / 6.01e-3 * 6.0),
}


@pytest.mark.parametrize("magnetics, load_kind", [("linear", "step"), ("saturated", "ramp")])
def test_inertia_load_matches_solve_ivp(magnetics, load_kind):
    p = PARAMS[magnetics]
    ref = Ref(p)
    J, fr, w0 = 2e-3, 1e-3, 250.0
    load, tau_L = LOADS[load_kind]
    i0, pr0 = rated_flux_state(p)
    plant = IMPlant(p, T_S, InertiaLoad(J, load, friction=fr), i_s0=i0, psi_r0=pr0,
                    theta_m0=0.3, omega_m0=w0)
    x = np.concatenate([ref.psi_s_from(i0, pr0), pr0, [0.3, 0.0]])
    rng = np.random.default_rng(7)
    err = 0.0
    for k in range(N_PERIODS):
        t0, t1 = k * T_S, (k + 1) * T_S
        w = p.n_p * (x[5] + w0)
        # voltage leading the flux by 90° + some d part: produces torque; plus a random part
        rho = math.atan2(x[3], x[2])
        u = rot(rho) @ np.array([p.R_s * i0[0], w * p.L_s * i0[0] + 25.0]) + rng.uniform(-30, 30, 2)
        f = ref.rhs_flux(u, "ab", inertia=(J, fr, tau_L), omega0=w0)
        edges = [t0] + [b * 1e-9 for b in load.times_ns if t0 < b * 1e-9 < t1] + [t1]
        for ta, tb in zip(edges, edges[1:]):
            x = solve_ivp(f, (ta, tb), x, **TOL).y[:, -1]
        plant.step(u)
        i_ref = ref.currents(x[:2], x[2:4])[0]
        err = max(err, float(np.max(np.abs(plant.i_s_ab - i_ref))),
                  float(np.max(np.abs(plant.psi_r_ab - x[2:4]))))
        assert plant.theta_m == pytest.approx(x[4], abs=1e-10)
        # the reference's own speed error at rtol 1e-10 is a few 1e-9 rad/s (1e-10 of ~20 rad/s)
        assert plant.omega_m - w0 == pytest.approx(x[5], abs=1e-8)
    assert err <= 1e-8
    assert abs(x[5]) > 1.0  # the speed did vary


def test_imposed_speed_ramp_matches_solve_ivp():
    p = TABLE_B2_SATURATED
    ref = Ref(p)
    a = 3000.0  # rad/s²
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.from_points([(0, 100.0), (1, 100.0 + a)],
                                                             "linear")),
                    i_s0=rated_flux_state(p)[0], psi_r0=rated_flux_state(p)[1])
    omega = lambda t: 100.0 + a * t  # noqa: E731
    i0, pr0 = rated_flux_state(p)
    x = np.concatenate([ref.psi_s_from(i0, pr0), pr0])
    rng = np.random.default_rng(3)
    err = 0.0
    for k in range(N_PERIODS):
        t0 = k * T_S
        th = p.n_p * (100.0 * t0 + 0.5 * a * t0 * t0)
        u = voltage(p, th, p.n_p * omega(t0), i0[0], rng)
        x = solve_ivp(ref.rhs_flux(u, "ab", omega), (t0, t0 + T_S), x, **TOL).y[:, -1]
        plant.step(u)
        err = max(err, float(np.max(np.abs(plant.i_s_ab - ref.currents(x[:2], x[2:])[0]))))
    t = N_PERIODS * T_S
    assert plant.omega_m == pytest.approx(omega(t), rel=1e-12)
    assert plant.theta_m == pytest.approx(100.0 * t + 0.5 * a * t * t, rel=1e-12)
    assert err <= 1e-8


def test_exact_and_rk4_paths_agree_for_linear_magnetics():
    """Linear machine at constant speed: exact expm path vs the RK4 path (forced by an inertia so
    large that the speed stays constant; a curve with a = 0 is the linear model)."""
    p_a0 = IMParams(saturation=MagnetizingCurve(a=0.0, k=3.0))
    assert p_a0.linear and not TABLE_B2_SATURATED.linear
    i0, pr0 = rated_flux_state(TABLE_B2)
    exact = IMPlant(TABLE_B2, T_S, ImposedSpeed(Profile.constant(RATED)), i_s0=i0, psi_r0=pr0)
    rk4 = IMPlant(p_a0, T_S, InertiaLoad(1e30, Profile.constant(0.0)), i_s0=i0, psi_r0=pr0,
                  omega_m0=RATED)
    rng = np.random.default_rng(2)
    err = 0.0
    for k in range(N_PERIODS):
        u = voltage(TABLE_B2, RATED * k * T_S, RATED, i0[0], rng)
        exact.step(u)
        rk4.step(u)
        assert exact.last_path == "exact" and rk4.last_path == "rk4"
        err = max(err, float(np.max(np.abs(exact.i_s_ab - rk4.i_s_ab))),
                  float(np.max(np.abs(exact.psi_r_ab - rk4.psi_r_ab))))
    assert err <= 1e-9
    assert rk4.omega_m == RATED


# --- steady state against closed form ----------------------------------------------------------

def closed_form_steady_state(p, psi, i_sq, omega_m):
    """Rotor-flux frame steady state written from the dq model: linear by (2.23)–(2.27) with
    d/dt = 0; saturated by the rotor equation 0 = R_r i_r + omega_slip J Psi_r and the curve."""
    ref = Ref(p)
    if p.saturation is None:
        i_sd = psi / p.L_m  # (2.25)
        w_slip = ref.eta * p.L_m * i_sq / psi  # (2.26)
        w_s = p.n_p * omega_m + w_slip
        sLs = ref.sigma * p.L_s
        # (2.23)/(2.24) with d/dt = 0 solved for u
        u_sd = sLs * (ref.gamma * i_sd - ref.beta * ref.eta * psi - p.n_p * omega_m * i_sq
                      - ref.eta * p.L_m * i_sq ** 2 / psi)
        u_sq = sLs * (ref.gamma * i_sq + ref.beta * p.n_p * omega_m * psi
                      + p.n_p * omega_m * i_sd + ref.eta * p.L_m * i_sd * i_sq / psi)
        tau = 1.5 * p.n_p * p.L_m / p.L_r * psi * i_sq  # (2.27)
        return dict(i_sd=i_sd, i_sq=i_sq, omega_slip=w_slip, omega_s=w_s, u_sd=u_sd, u_sq=u_sq,
                    torque=tau)

    def state(w_slip):
        i_r = np.array([0.0, -w_slip * psi / p.R_r])
        pm = np.array([psi, 0.0]) - ref.Lrs * i_r
        m = np.hypot(*pm)
        i_s = ref.i_mag(m) * pm / m - i_r
        return i_s, pm

    w_slip = brentq(lambda w: state(w)[0][1] - i_sq, -500.0, 500.0, xtol=1e-14, rtol=1e-15)
    i_s, pm = state(w_slip)
    w_s = p.n_p * omega_m + w_slip
    ps = ref.Lss * i_s + pm
    u = p.R_s * i_s + w_s * (J2 @ ps)
    return dict(i_sd=i_s[0], i_sq=i_s[1], omega_slip=w_slip, omega_s=w_s, u_sd=u[0], u_sq=u[1],
                torque=1.5 * p.n_p * cross(ps, i_s))


@pytest.mark.parametrize("magnetics", ["linear", "saturated"])
def test_no_load_rated_flux_is_an_equilibrium_under_ab_hold(magnetics):
    """Standstill, DC voltage R_s i_sd: Psi_r = L_m i_sd with i_sd = 0.9 Vs / L_m, both linear and
    saturated (L_m is the secant inductance at 0.9 Vs); the plant stays there."""
    p = PARAMS[magnetics]
    i_sd = PSI_N / p.L_m
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), i_s0=(i_sd, 0.0),
                    psi_r0=(p.L_m * i_sd, 0.0))
    for _ in range(800):
        plant.step(np.array([p.R_s * i_sd, 0.0]))
    a = plant.analog()
    assert a["psi_r"] == pytest.approx(PSI_N, abs=1e-12)
    assert np.max(np.abs(a["i_dq"] - [i_sd, 0.0])) <= 1e-10
    assert abs(a["torque"]) <= 1e-12
    assert plant.power_balance()["e_cu_r"] <= 1e-20


def test_linear_magnetization_converges_to_psi_r_equals_L_m_i_sd():
    """From zero, a DC voltage magnetizes the linear machine to Psi_r = L_m u/R_s (exact path)."""
    p = TABLE_B2
    T = 1e-3
    plant = IMPlant(p, T, ImposedSpeed(Profile.constant(0.0)))
    i_sd = 3.0
    for _ in range(6000):  # 6 s; slowest mode ~ 4.8 1/s
        plant.step((p.R_s * i_sd, 0.0))
    a = plant.analog()
    assert a["psi_r"] == pytest.approx(p.L_m * i_sd, rel=1e-9)
    assert a["i_dq"] == pytest.approx([i_sd, 0.0], abs=1e-8)


@pytest.mark.parametrize("magnetics", ["linear", "saturated"])
def test_rated_torque_steady_state_in_flux_frame(magnetics):
    """dq hold in the true flux frame at rated flux, rated torque, 2840 rpm: the closed-form
    steady state (slip relation (2.26), torque (2.27)) is an equilibrium; the flux turns at
    omega_s = n_p omega_M + omega_slip."""
    p = PARAMS[magnetics]
    i_sq = 7.4 / (1.5 * p.n_p * p.L_m / p.L_r * PSI_N)  # rated torque in the linear model
    ss = closed_form_steady_state(p, PSI_N, i_sq, RATED)
    mine = p.steady_state(PSI_N, i_sq, RATED)
    for key in ("i_sd", "i_sq", "omega_slip", "omega_s", "u_sd", "u_sq", "torque"):
        assert mine[key] == pytest.approx(ss[key], rel=1e-11, abs=1e-12), key
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(RATED)), hold="dq",
                    i_s0=(ss["i_sd"], ss["i_sq"]), psi_r0=(PSI_N, 0.0))
    for _ in range(N_PERIODS):
        plant.step((ss["u_sd"], ss["u_sq"]))
    a = plant.analog()
    t = N_PERIODS * T_S
    assert np.max(np.abs(a["i_dq"] - [ss["i_sd"], ss["i_sq"]])) <= 1e-9
    assert a["psi_r"] == pytest.approx(PSI_N, abs=1e-11)
    d = (a["theta_psi"] - ss["omega_s"] * t + math.pi) % (2 * math.pi) - math.pi
    assert abs(d) <= 1e-10
    assert a["torque"] == pytest.approx(ss["torque"], rel=1e-10)
    if magnetics == "linear":
        assert ss["torque"] == pytest.approx(7.4, rel=1e-12)
        assert ss["omega_slip"] == pytest.approx(p.R_r / p.L_r * p.L_m * i_sq / PSI_N, rel=1e-12)
        assert ss["i_sd"] == pytest.approx(PSI_N / p.L_m, rel=1e-14)
    else:  # |Psi_m| > |Psi_r| under load: a bit deeper in saturation than at no load
        assert 7.3 < ss["torque"] < 7.4 - 1e-4
        assert ss["i_sd"] > PSI_N / p.L_m + 1e-3
    # rotor losses in steady state equal slip power: P_cu,r = tau omega_slip / n_p
    pb = plant.power_balance()
    assert pb["e_cu_r"] / T_S == pytest.approx(ss["torque"] * ss["omega_slip"] / p.n_p, rel=1e-9)


# --- saturation curve, torque ------------------------------------------------------------------

def test_secant_inductance_at_rated_flux_is_L_m_and_tangential_is_lower():
    p = TABLE_B2_SATURATED
    assert p.L_secant(0.9) == pytest.approx(0.245, rel=1e-15)
    assert 0.9 / p.i_m(0.9) == pytest.approx(0.245, rel=1e-15)
    L_t = p.L_tangential(0.9)
    h = 1e-6
    assert L_t == pytest.approx(2 * h / (p.i_m(0.9 + h) - p.i_m(0.9 - h)), rel=1e-8)
    assert L_t < p.L_secant(0.9)
    assert 0.55 * 0.245 < L_t < 0.75 * 0.245
    assert L_t == pytest.approx(0.625 * 0.245, rel=1e-14)
    # unsaturated at low flux, monotone curve, decreasing secant inductance
    assert p.L_secant(1e-4) == pytest.approx(p.L_m_unsaturated, rel=1e-9)
    assert p.L_m_unsaturated == pytest.approx(1.25 * 0.245, rel=1e-15)
    psi = np.linspace(0.0, 1.5, 301)
    assert np.all(np.diff(p.i_m(psi)) > 0)
    assert np.all(np.diff(p.L_secant(psi)) <= 0)
    # the independent reference curve agrees
    ref = Ref(p)
    assert np.allclose(p.i_m(psi), ref.i_mag(psi), rtol=1e-14, atol=0)
    # inverse and energy
    assert p.psi_m_for_i_m(p.i_m(1.1)) == pytest.approx(1.1, rel=1e-14)
    assert p.magnetizing_energy(1.1) == pytest.approx(quad(ref.i_mag, 0, 1.1, epsrel=1e-14)[0],
                                                      rel=1e-13)
    # the linear model: secant = tangential = L_m
    assert TABLE_B2.L_secant(0.9) == TABLE_B2.L_tangential(0.9) == 0.245
    assert TABLE_B2.magnetizing_energy(0.9) == pytest.approx(0.5 * 0.9 ** 2 / 0.245, rel=1e-15)


def test_derived_constants_2_16_to_2_19():
    p = TABLE_B2
    s = 1 - 0.245 ** 2 / 0.255 ** 2
    assert p.sigma == pytest.approx(s, rel=1e-15)
    assert p.eta == pytest.approx(2.27 / 0.255, rel=1e-15)
    assert p.beta == pytest.approx(0.245 / (s * 0.255 * 0.255), rel=1e-14)
    assert p.gamma == pytest.approx((2.66 + 0.245 ** 2 / 0.255 ** 2 * 2.27) / (s * 0.255),
                                    rel=1e-14)
    assert (p.n_p, p.R_fe, p.tau_rated, p.i_rated, p.psi_rated) == (1, 1400.0, 7.4, 7.0, 0.9)
    assert p.omega_rated == pytest.approx(2840 * RPM)


@pytest.mark.parametrize("magnetics", ["linear", "saturated"])
def test_torque_2_20_equals_flux_cross_current(magnetics):
    p = PARAMS[magnetics]
    ref = Ref(p)
    rng = np.random.default_rng(4)
    for _ in range(20):
        i_s = rng.uniform(-8, 8, 2)
        pr = rot(rng.uniform(-math.pi, math.pi)) @ np.array([rng.uniform(0.2, 1.2), 0.0])
        ps = ref.psi_s_from(i_s, pr)
        tau_ref = 1.5 * p.n_p * cross(ps, i_s)  # (C.35)
        assert p.torque(i_s, pr) == pytest.approx(tau_ref, rel=1e-12, abs=1e-12)
        assert p.torque_from_stator_flux(p.stator_flux(i_s, pr), i_s) == pytest.approx(
            tau_ref, rel=1e-12, abs=1e-12)
        if magnetics == "linear":  # (2.20)
            assert tau_ref == pytest.approx(1.5 * p.n_p * p.L_m / p.L_r * cross(pr, i_s),
                                            rel=1e-12, abs=1e-12)
        i_s2, i_r2 = p.currents_from_fluxes(ps, pr)
        assert np.allclose(i_s2, i_s, rtol=0, atol=1e-12)
        assert np.allclose(i_r2, ref.currents(ps, pr)[1], rtol=0, atol=1e-12)
        plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), i_s0=i_s, psi_r0=pr)
        assert plant.analog()["torque"] == pytest.approx(tau_ref, rel=1e-12, abs=1e-12)
    if magnetics == "saturated":  # the linear formula (2.20) with L_m is not exact any more
        i_s, pr = np.array([3.0, 6.0]), np.array([1.0, 0.0])
        assert p.torque(i_s, pr) != pytest.approx(1.5 * p.L_m / p.L_r * cross(pr, i_s), rel=1e-3)


# --- energy ------------------------------------------------------------------------------------

@pytest.mark.parametrize("case", ["saturated-inertia", "saturated-2840rpm", "linear-exact"])
def test_power_balance(case):
    """e_in = e_cu_s + e_cu_r + e_mech + ΔW (W = ∫ i dψ), per period and over a transient."""
    p = TABLE_B2 if case == "linear-exact" else TABLE_B2_SATURATED
    if case == "saturated-inertia":
        mech = InertiaLoad(3e-3, Profile.from_points([(0.0, 0.0), (4.02e-3, 6.0)]), friction=1e-3)
        w0 = 150.0
    else:
        mech = ImposedSpeed(Profile.constant(RATED))
        w0 = RATED
    ref = Ref(p)
    i0, pr0 = np.array([1.0, 0.5]), np.array([0.6, 0.1])  # under-magnetized: magnetizing transient
    plant = IMPlant(p, T_S, mech, i_s0=i0, psi_r0=pr0, omega_m0=w0)
    assert plant.power_balance()["e_in"] == 0.0
    w_start = plant.stored_energy()
    assert w_start == pytest.approx(ref.energy(ref.psi_s_from(i0, pr0), pr0), rel=1e-12)
    rng = np.random.default_rng(9)
    tot = dict.fromkeys(("e_in", "e_cu_s", "e_cu_r", "e_mech", "d_w", "residual", "e_fe"), 0.0)
    worst = 0.0
    psi_max = 0.0
    for k in range(N_PERIODS):
        a = plant.analog()
        w = p.n_p * a["omega_m"]
        u = rot(a["theta_psi"]) @ np.array([40.0, w * 0.255 * 4.5 + 30.0]) + rng.uniform(-40, 40, 2)
        plant.step(u)
        pb = plant.power_balance()
        scale = sum(abs(pb[k]) for k in ("e_in", "e_cu_s", "e_cu_r", "e_mech", "d_w"))
        worst = max(worst, abs(pb["residual"]) / scale)
        for key in tot:
            tot[key] += pb[key]
        psi_max = max(psi_max, plant.analog()["psi_r"])
    assert worst <= 1e-9
    assert abs(tot["residual"]) <= 1e-9 * abs(tot["e_in"])
    assert tot["d_w"] == pytest.approx(plant.stored_energy() - w_start, rel=1e-12)
    assert tot["d_w"] > 1.0 and tot["e_in"] > 10.0  # a real transient: stored energy changed
    assert tot["e_mech"] != 0 and tot["e_cu_r"] > 0 and tot["e_fe"] > 0
    if case != "linear-exact":
        assert psi_max > 0.95  # into saturation
    # stored energy against the reference's ∫ i dψ
    assert plant.stored_energy() == pytest.approx(
        ref.energy(plant.psi_s_ab, plant.psi_r_ab), rel=1e-12)


def test_energy_terms_match_reference_integrals():
    """Each energy term (and the iron-loss estimate) against solve_ivp-integrated powers."""
    p = TABLE_B2_SATURATED
    ref = Ref(p)
    i0, pr0 = rated_flux_state(p)
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(RATED)), i_s0=i0, psi_r0=pr0)
    x = np.concatenate([ref.psi_s_from(i0, pr0), pr0, np.zeros(5)])
    rng = np.random.default_rng(13)
    tot = np.zeros(5)
    w = p.n_p * RATED
    for k in range(64):
        t0 = k * T_S
        u = voltage(p, w * t0, w, i0[0], rng, spread=80.0)
        x = solve_ivp(ref.rhs_flux(u, "ab", lambda t: RATED, energies=True), (t0, t0 + T_S), x,
                      **TOL).y[:, -1]
        plant.step(u)
        pb = plant.power_balance()
        tot += [pb["e_in"], pb["e_cu_s"], pb["e_cu_r"], pb["e_mech"], pb["e_fe"]]
    for j, name in enumerate(("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe")):
        assert tot[j] == pytest.approx(x[4 + j], rel=1e-7), name
    # linear exact path (Van Loan quadratic forms) against the same reference
    p = TABLE_B2
    ref = Ref(p)
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(RATED)), i_s0=i0, psi_r0=pr0)
    x = np.concatenate([ref.psi_s_from(i0, pr0), pr0, np.zeros(5)])
    tot = np.zeros(5)
    for k in range(64):
        t0 = k * T_S
        u = voltage(p, w * t0, w, i0[0], rng, spread=80.0)
        x = solve_ivp(ref.rhs_flux(u, "ab", lambda t: RATED, energies=True), (t0, t0 + T_S), x,
                      **TOL).y[:, -1]
        plant.step(u)
        pb = plant.power_balance()
        tot += [pb["e_in"], pb["e_cu_s"], pb["e_cu_r"], pb["e_mech"], pb["e_fe"]]
    assert plant.last_path == "exact"  # energies of the exact path: Van Loan quadratic forms
    for j, name in enumerate(("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe")):
        assert tot[j] == pytest.approx(x[4 + j], rel=1e-7), name


# --- interface ---------------------------------------------------------------------------------

def test_analog_has_the_pmsm_keys_plus_flux_signals():
    pm = PMSMPlant(TABLE_B1, T_S, ImposedSpeed(Profile.constant(0.0))).analog()
    p = TABLE_B2_SATURATED
    i_s, pr = np.array([2.0, 5.0]), rot(2.5) @ np.array([0.8, 0.0])
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(100.0)), i_s0=i_s, psi_r0=pr,
                    theta_m0=1.0)
    a = plant.analog()
    assert set(pm) <= set(a)
    assert set(a) - set(pm) == {"psi_r_ab", "psi_r", "theta_psi"}
    assert np.allclose(a["i_abc"], ab_to_abc(i_s), rtol=0, atol=1e-14)
    assert np.allclose(a["i_dq"], rot(-2.5) @ i_s, rtol=0, atol=1e-14)
    assert a["theta_psi"] == pytest.approx(2.5, abs=1e-14)
    assert a["psi_r"] == pytest.approx(0.8, rel=1e-15)
    assert np.array_equal(a["psi_r_ab"], pr)
    assert (a["theta_m"], a["omega_m"]) == (1.0, 100.0)
    assert np.array_equal(plant.i_dq, a["i_dq"])
    zero = IMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0))).analog()
    assert zero["theta_psi"] == 0.0 and zero["psi_r"] == 0.0


def test_deterministic_and_integer_time():
    p = TABLE_B2_SATURATED
    runs = []
    for _ in range(2):
        plant = IMPlant(p, T_S, InertiaLoad(2e-3, Profile.constant(1.0)),
                        i_s0=rated_flux_state(p)[0], psi_r0=rated_flux_state(p)[1])
        rng = np.random.default_rng(0)
        for _ in range(50):
            plant.step(rng.uniform(-100, 100, 2))
        runs.append((plant.t_ns, plant.i_s_ab.tobytes(), plant.psi_r_ab.tobytes(),
                     plant.theta_m, plant.omega_m))
    assert runs[0] == runs[1]
    assert runs[0][0] == 50 * 62_500


def test_bad_inputs_fail_naming_the_field():
    mech = ImposedSpeed(Profile.constant(0.0))
    with pytest.raises(ValueError, match="L_m"):
        IMParams(L_m=0.26)
    with pytest.raises(ValueError, match="R_r"):
        IMParams(R_r=-1.0)
    with pytest.raises(ValueError, match="n_p"):
        IMParams(n_p=0)
    with pytest.raises(ValueError, match="saturation"):
        IMParams(saturation=0.3)
    with pytest.raises(ValueError, match="k"):
        MagnetizingCurve(k=0.0)
    with pytest.raises(ValueError, match="params"):
        IMPlant(TABLE_B1, T_S, mech)
    with pytest.raises(ValueError, match="T_s"):
        IMPlant(TABLE_B2, 1e-10 / 3, mech)
    with pytest.raises(ValueError, match="hold"):
        IMPlant(TABLE_B2, T_S, mech, hold="xy")
    with pytest.raises(ValueError, match="psi_r0"):
        IMPlant(TABLE_B2, T_S, mech, psi_r0=(1.0,))
    with pytest.raises(ValueError, match="omega_m0"):
        IMPlant(TABLE_B2, T_S, mech, omega_m0=5.0)
    plant = IMPlant(TABLE_B2, T_S, mech, hold="dq")
    with pytest.raises(ValueError, match="rotor flux is zero"):
        plant.step((1.0, 0.0))
    with pytest.raises(ValueError, match="u"):
        IMPlant(TABLE_B2, T_S, mech).step((float("nan"), 0.0))


# --- flux harmonics (seed Fig. 4.17: 150 Hz at 25 Hz excitation, 1500 rpm) --------------------

W_1500 = 1500 * RPM
HARMONICS = (FluxHarmonic(6, 0.004, 0.006, 0.3), FluxHarmonic(12, 0.0015, -0.001, -1.2))


@pytest.mark.parametrize("magnetics", ["linear", "saturated"])
def test_open_loop_with_harmonics_matches_solve_ivp(magnetics):
    """1500 rpm, 10 ms, αβ hold: currents, fluxes and the energy terms (incl. the harmonic power)
    against the reference; the harmonics matter, and the linear machine is not on the exact path."""
    p = replace(PARAMS[magnetics], harmonics=HARMONICS)
    ref = Ref(p)
    i0, pr0 = rated_flux_state(p)
    i0 = 1.25 * i0
    mech = ImposedSpeed(Profile.constant(W_1500))
    plant = IMPlant(p, T_S, mech, i_s0=i0, psi_r0=pr0)
    plain = IMPlant(PARAMS[magnetics], T_S, mech, i_s0=i0, psi_r0=pr0)
    assert np.allclose(plant.psi_s_ab, ref.psi_s_from(i0, pr0), rtol=0, atol=1e-14)
    x = np.concatenate([ref.psi_s_from(i0, pr0), pr0, np.zeros(6)])
    w = p.n_p * W_1500
    rng = np.random.default_rng(17)
    err = diff = 0.0
    tot = np.zeros(6)
    for k in range(N_PERIODS // 2):
        t0 = k * T_S
        u = voltage(p, w * t0, w, i0[0], rng)
        x = solve_ivp(ref.rhs_flux(u, "ab", lambda t: W_1500, energies=True), (t0, t0 + T_S), x,
                      **TOL).y[:, -1]
        plant.step(u)
        plain.step(u)
        assert plant.last_path == "rk4"
        i_ref = ref.currents(x[:2], x[2:4])[0]
        err = max(err, float(np.max(np.abs(plant.i_s_ab - i_ref))),
                  float(np.max(np.abs(plant.psi_r_ab - x[2:4]))))
        diff = max(diff, float(np.max(np.abs(plant.i_s_ab - plain.i_s_ab))))
        pb = plant.power_balance()
        tot += [pb[k] for k in ("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe", "e_harm")]
    assert err <= 1e-8, err
    assert diff > 0.1  # the harmonic currents (≈ psi_h / sigma L_s) are there
    for j, name in enumerate(("e_in", "e_cu_s", "e_cu_r", "e_mech", "e_fe", "e_harm")):
        assert tot[j] == pytest.approx(x[4 + j], rel=1e-7), name
    # torque: the current-dependent stator flux; the harmonic flux adds none of its own
    i_s, ps, pr = plant.i_s_ab, plant.psi_s_ab, plant.psi_r_ab
    tau = 1.5 * p.n_p * cross(ps - ref.psi_h(pr), i_s)
    assert plant.analog()["torque"] == pytest.approx(tau, rel=1e-12)
    assert p.torque(i_s, pr) == pytest.approx(tau, rel=1e-10)
    assert abs(tau - 1.5 * p.n_p * cross(ps, i_s)) > 1e-3
    # the parameter-level flux relations include psi_h
    assert np.allclose(p.harmonic_flux_ab(pr), ref.psi_h(pr), rtol=0, atol=1e-16)
    assert np.allclose(p.stator_flux(i_s, pr), ps, rtol=0, atol=1e-12)
    assert np.allclose(p.currents_from_fluxes(ps, pr)[0], i_s, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", ["saturated-inertia", "linear-1500rpm"])
def test_power_balance_with_harmonics(case):
    """e_in = e_cu_s + e_cu_r + e_mech + ΔW + e_harm per period and over a transient; without the
    harmonic term it would not close."""
    if case == "saturated-inertia":
        p = replace(TABLE_B2_SATURATED, harmonics=HARMONICS)
        mech = InertiaLoad(3e-3, Profile.from_points([(0.0, 0.0), (4.02e-3, 6.0)]), friction=1e-3)
    else:
        p = replace(TABLE_B2, harmonics=HARMONICS)
        mech = ImposedSpeed(Profile.constant(W_1500))
    plant = IMPlant(p, T_S, mech, i_s0=(1.0, 0.5), psi_r0=(0.6, 0.1), omega_m0=W_1500)
    w_start = plant.stored_energy()
    rng = np.random.default_rng(19)
    keys = ("e_in", "e_cu_s", "e_cu_r", "e_mech", "d_w", "e_harm", "residual")
    tot = dict.fromkeys(keys, 0.0)
    worst = 0.0
    for _ in range(N_PERIODS):
        a = plant.analog()
        w = p.n_p * a["omega_m"]
        u = rot(a["theta_psi"]) @ np.array([40.0, w * 0.255 * 4.5 + 30.0]) + rng.uniform(-40, 40, 2)
        plant.step(u)
        assert plant.last_path == "rk4"
        pb = plant.power_balance()
        scale = sum(abs(pb[k]) for k in keys[:-1])
        worst = max(worst, abs(pb["residual"]) / scale)
        for key in tot:
            tot[key] += pb[key]
    assert worst <= 1e-9
    assert abs(tot["residual"]) <= 1e-9 * abs(tot["e_in"])
    assert abs(tot["e_harm"]) > 1e4 * abs(tot["residual"])
    assert tot["d_w"] == pytest.approx(plant.stored_energy() - w_start, rel=1e-12)
    assert tot["d_w"] > 1.0 and tot["e_mech"] != 0.0


def no_harmonic_trajectory(params=None) -> np.ndarray:
    """Float64 state, torque, stored energy and energy terms over four short runs (exact path,
    saturated RK4, dq hold, inertia with a load step) without harmonics."""
    lin = IMParams() if params is None else params
    sat = IMParams(saturation=MagnetizingCurve()) if params is None else \
        IMParams(saturation=MagnetizingCurve(), harmonics=params.harmonics)
    runs = [
        (lin, ImposedSpeed(Profile.constant(W_1500)), "ab", {}),
        (sat, ImposedSpeed(Profile.constant(W_1500)), "ab", {}),
        (sat, ImposedSpeed(Profile.constant(W_1500)), "dq", {}),
        (lin, InertiaLoad(2e-3, Profile.from_points([(0.0, 0.0), (1.01e-3, 5.0)]), friction=1e-3),
         "ab", {"omega_m0": 100.0}),
    ]
    rows = []
    for p, mech, hold, kw in runs:
        plant = IMPlant(p, T_S, mech, hold=hold, i_s0=(3.7, 1.0), psi_r0=(0.9, 0.05), **kw)
        rng = np.random.default_rng(21)
        for _ in range(40):
            plant.step(rng.uniform(-150.0, 150.0, 2))
            a = plant.analog()
            pb = plant.power_balance()
            vals = [*plant.i_s_ab, *plant.psi_s_ab, *plant.psi_r_ab, plant.theta_m, plant.omega_m,
                    a["torque"], plant.stored_energy()]
            vals += [pb[k] for k in ("e_in", "e_cu_s", "e_cu_r", "e_mech", "d_w", "residual",
                                     "e_fe")]
            rows.append(vals)
    return np.array(rows, dtype=np.float64)


def test_without_harmonics_the_harmonic_free_path_is_taken():
    """No harmonics, given any way, is bit-identical to the default plant in this process (the
    trajectories themselves are checked against solve_ivp above: open loop αβ/dq hold, saturated,
    inertia load). No digest: the last bits depend on the host's BLAS and libm."""
    ref = no_harmonic_trajectory()
    assert np.isfinite(ref).all()
    np.testing.assert_array_equal(no_harmonic_trajectory(IMParams(harmonics=())), ref)
    np.testing.assert_array_equal(no_harmonic_trajectory(IMParams(harmonics=[])), ref)
    assert IMParams(harmonics=[]).harmonics == ()
    with_h = IMParams(harmonics=(FluxHarmonic(order=6, psi_d=0.0, psi_q=0.01),))
    assert not np.array_equal(no_harmonic_trajectory(with_h), ref)  # the comparison can fail
    assert set(IMPlant(TABLE_B2, T_S, ImposedSpeed(Profile.constant(0.0))).power_balance()) == {
        "e_in", "e_cu_s", "e_cu_r", "e_mech", "d_w", "e_harm", "residual", "e_fe"}


@pytest.mark.parametrize("magnetics", ["linear", "saturated"])
def test_sixth_harmonic_gives_150_hz_line_in_flux_frame_current(magnetics):
    """No load, 1500 rpm (25 Hz), the fundamental's steady-state voltage held in αβ (no voltage
    ripple): i_sq in the true flux frame shows one line at 150 Hz of amplitude ≈ psi_q / sigma L_s
    (the harmonic flux is not opposed by any voltage, only the leakage inductance limits it), i_sd
    one of ≈ psi_d / sigma L_s; nothing of it without harmonics."""
    psi_d, psi_q = 0.002, 0.004
    lines = {}
    for harmonics in ((FluxHarmonic(6, psi_d, psi_q, 0.5),), ()):
        p = replace(PARAMS[magnetics], harmonics=harmonics)
        ss = p.steady_state(PSI_N, 0.0, W_1500)
        assert ss["omega_s"] == W_1500
        plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(W_1500)),
                        i_s0=(ss["i_sd"], ss["i_sq"]), psi_r0=(PSI_N, 0.0))
        u_dq = np.array([ss["u_sd"], ss["u_sq"]])
        i_dq = []
        for k in range(2560):  # 160 ms; the last 40 ms: one 25 Hz and six 150 Hz periods
            plant.step(rot(ss["omega_s"] * (k + 0.5) * T_S) @ u_dq)
            i_dq.append(plant.analog()["i_dq"])
        spectrum = np.abs(np.fft.rfft(np.array(i_dq[-640:]), axis=0)) / 320  # amplitudes (A)
        assert np.fft.rfftfreq(640, T_S)[6] == pytest.approx(150.0)
        lines[bool(harmonics)] = spectrum
    sLs = TABLE_B2.sigma * TABLE_B2.L_s
    s = lines[True]
    assert s[6, 1] == pytest.approx(psi_q / sLs, rel=0.1)
    assert s[6, 0] == pytest.approx(psi_d / sLs, rel=0.1)
    others = np.delete(s[1:], 5, axis=0)  # all lines but DC and 150 Hz
    assert np.max(others) < 0.01 * s[6, 1]
    assert np.max(lines[False][6]) < 1e-6


def test_harmonics_bad_inputs():
    with pytest.raises(ValueError, match="harmonics"):
        IMParams(harmonics=((6, 0.01, 0.01, 0.0),))
    p = IMParams(harmonics=HARMONICS)
    with pytest.raises(ValueError, match="psi_r0"):
        IMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), i_s0=(1.0, 0.0))
    with pytest.raises(ValueError, match="psi_r_ab"):
        p.stator_flux((1.0, 0.0), (0.0, 0.0))
