"""Induction machine with saturating leakage (``IMParams.leakage``, ``LeakageSaturation``).

The reference is written here from the model's definition, not from the plant's code: each
leakage branch's current ``i(lambda) = lambda/L_inf - (1/L_inf - 1/L_0) lambda_k y/sqrt(1 + y^2)``
(collinear with its leakage flux), the magnetizing curve in its unscaled form, the magnetizing
flux as the root of ``i_s + i_r = i_mag(Psi_m)`` found by ``scipy.optimize.root`` (hybr) from the
unsaturated solution, and the voltage equations (2.12)/(2.13) integrated by ``solve_ivp``.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq, root

from drive_ros.core import scenario
from drive_ros.core.bench import controller_params, im_params
from drive_ros.core.im import (TABLE_B2_SATURATION, IMParams, IMPlant, LeakageSaturation,
                               period_substeps)
from drive_ros.core.mechanics import ImposedSpeed
from drive_ros.core.profiles import Profile
from drive_ros.core.stepper import SignalCollector, run

T_S = 62.5e-6
RPM = 2 * math.pi / 60
STRONG = LeakageSaturation(i_knee=5.0, ratio=0.3)  # strong, so that the test sees saturation
TOL = dict(method="DOP853", rtol=1e-11, atol=1e-12)


class Ref:
    """Saturated leakage and main flux, from the definitions (module docstring)."""

    def __init__(self, p: IMParams):
        self.p = p
        sat = p.saturation
        a, k = (0.0, 1.0) if sat is None else (sat.a, sat.k)
        self.L_u, self.k = p.L_m * (1 + a), k
        self.psi_x = p.psi_rated / a ** (1 / k) if a > 0 else math.inf  # i_m = psi/L_u (1 + ..)
        lk = p.leakage

        def branch(L0):
            L_inf, lam_k = lk.ratio * L0, L0 * lk.i_knee
            return lambda lam: (lam / L_inf - (1 / L_inf - 1 / L0) * lam_k * (lam / lam_k)
                                / math.sqrt(1 + (lam / lam_k) ** 2))
        self.i_ls, self.i_lr = branch(p.L_s - p.L_m), branch(p.L_r - p.L_m)

    @staticmethod
    def vec(f, v):
        n = math.hypot(*v)
        return v * (f(n) / n) if n > 0 else 0.0 * v

    def i_mag(self, psi):
        return psi / self.L_u * (1 + (abs(psi) / self.psi_x) ** self.k)

    def currents(self, psi_s, psi_r):
        p = self.p
        c = 1 / (p.L_s - p.L_m) + 1 / (p.L_r - p.L_m)
        m0 = (psi_s / (p.L_s - p.L_m) + psi_r / (p.L_r - p.L_m)) / (c + 1 / self.L_u)

        def res(m):
            return (self.vec(self.i_ls, psi_s - m) + self.vec(self.i_lr, psi_r - m)
                    - self.vec(self.i_mag, m))
        sol = root(res, m0, method="hybr", options={"xtol": 1e-15})
        m = sol.x
        assert np.max(np.abs(res(m))) < 1e-9
        return self.vec(self.i_ls, psi_s - m), self.vec(self.i_lr, psi_r - m)

    def psi_s_from(self, i_s, psi_r):
        """Stator flux for a stator current and rotor flux (bracketing root searches)."""
        p = self.p

        def lam_of(f, i):  # leakage flux of a branch current (scalar inverse by brentq)
            n = math.hypot(*i)
            return i * (brentq(lambda x: f(x) - n, 0.0, 10 * n * p.L_s, xtol=1e-300,
                               rtol=1e-15) / n) if n > 0 else 0.0 * i

        def res(m):
            return self.vec(self.i_lr, psi_r - m) + i_s - self.vec(self.i_mag, m)
        m = root(res, psi_r, method="hybr", options={"xtol": 1e-15}).x
        return lam_of(self.i_ls, i_s) + m

    def rhs(self, u, omega_el):
        p = self.p

        def f(t, x):
            i_s, i_r = self.currents(x[:2], x[2:])
            return [u[0] - p.R_s * i_s[0], u[1] - p.R_s * i_s[1],
                    -p.R_r * i_r[0] - omega_el * x[3], -p.R_r * i_r[1] + omega_el * x[2]]
        return f


def params(leakage=STRONG, saturated=True):
    return IMParams(saturation=TABLE_B2_SATURATION if saturated else None, leakage=leakage)


# --- the plant against an independent integration ------------------------------------------------

@pytest.mark.parametrize("saturated", [False, True], ids=["linear-main", "saturated-main"])
@pytest.mark.parametrize("omega_m", [0.0, 1500 * RPM], ids=["standstill", "1500rpm"])
def test_plant_matches_solve_ivp_with_leakage_saturation(saturated, omega_m):
    """Rated flux, then voltages that drive the stator current far above the knee."""
    p = params(saturated=saturated)
    ref = Ref(p)
    w = p.n_p * omega_m
    i0, pr0 = np.array([0.9 / p.L_m, 0.0]), np.array([0.9, 0.0])
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(omega_m)), i_s0=i0, psi_r0=pr0)
    x = np.concatenate([ref.psi_s_from(i0, pr0), pr0])
    assert np.max(np.abs(plant.psi_s_ab - x[:2])) < 1e-12
    rng = np.random.default_rng(5)
    err = i_max = 0.0
    for k in range(48):
        t0 = k * T_S
        c, s = math.cos(w * t0), math.sin(w * t0)
        u_dq = np.array([30.0, 200.0 if k < 24 else -200.0]) + rng.uniform(-40, 40, 2)
        u = np.array([c * u_dq[0] - s * u_dq[1], s * u_dq[0] + c * u_dq[1]])
        x = solve_ivp(ref.rhs(u, w), (t0, t0 + T_S), x, **TOL).y[:, -1]
        plant.step(u)
        i_s, _ = ref.currents(x[:2], x[2:])
        err = max(err, float(np.max(np.abs(plant.i_s_ab - i_s))))
        err = max(err, float(np.max(np.abs(plant.psi_r_ab - x[2:]))))
        i_max = max(i_max, math.hypot(*i_s))
    assert plant.last_path == "rk4"
    assert err <= 1e-8, err
    assert i_max > 3 * STRONG.i_knee  # deep in leakage saturation
    lin = IMPlant(params(None, saturated), T_S, ImposedSpeed(Profile.constant(omega_m)),
                  i_s0=i0, psi_r0=pr0)
    rng = np.random.default_rng(5)
    for k in range(48):  # the same voltages: without leakage saturation the current differs
        t0 = k * T_S
        c, s = math.cos(w * t0), math.sin(w * t0)
        u_dq = np.array([30.0, 200.0 if k < 24 else -200.0]) + rng.uniform(-40, 40, 2)
        lin.step(np.array([c * u_dq[0] - s * u_dq[1], s * u_dq[0] + c * u_dq[1]]))
    assert np.max(np.abs(lin.i_s_ab - plant.i_s_ab)) > 1.0


def test_power_balance_closes_with_the_leakage_energy():
    """e_in = e_cu_s + e_cu_r + e_mech + ΔW with W including ∫ i dλ of both leakage branches;
    the closed-form leakage energy against quadrature of the reference's i(λ)."""
    p = params()
    ref = Ref(p)
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(1000 * RPM)), i_s0=(2.0, 1.0),
                    psi_r0=(0.6, 0.1))
    rng = np.random.default_rng(3)
    worst, i_max = 0.0, 0.0
    for _ in range(160):
        a = plant.analog()
        u = np.array([[math.cos(a["theta_psi"]), -math.sin(a["theta_psi"])],
                      [math.sin(a["theta_psi"]), math.cos(a["theta_psi"])]]) @ np.array(
            [60.0, 180.0]) + rng.uniform(-60, 60, 2)
        plant.step(u)
        pb = plant.power_balance()
        scale = sum(abs(pb[k]) for k in ("e_in", "e_cu_s", "e_cu_r", "e_mech", "d_w"))
        worst = max(worst, abs(pb["residual"]) / scale)
        i_max = max(i_max, math.hypot(*plant.i_s_ab))
    assert worst <= 1e-9, worst
    assert i_max > 2 * STRONG.i_knee
    # stored energy against quadrature of the reference's curves
    i_s, i_r = ref.currents(plant.psi_s_ab, plant.psi_r_ab)
    psi_m = plant.psi_r_ab - brentq(lambda x: ref.i_lr(x) - math.hypot(*i_r), 0.0, 10.0,
                                    xtol=1e-300, rtol=1e-15) * i_r / math.hypot(*i_r)
    e = 0.0
    for f, n in ((ref.i_ls, math.hypot(*i_s)), (ref.i_lr, math.hypot(*i_r))):
        lam = brentq(lambda x: f(x) - n, 0.0, 10.0, xtol=1e-300, rtol=1e-15)
        e += quad(f, 0.0, lam, epsabs=0, epsrel=1e-13)[0]
    e += quad(ref.i_mag, 0.0, math.hypot(*psi_m), epsabs=0, epsrel=1e-13)[0]
    assert plant.stored_energy() == pytest.approx(1.5 * e, rel=1e-10)


def test_iron_loss_estimate_matches_reference_integral():
    """e_fe = ∫ 3/2 |dPsi_m/dt|² / R_fe dt (the plant's dPsi_m/dt from K^-1 (H_s dPsi_s/dt +
    H_r dPsi_r/dt)) against the reference's Psi_m differentiated by central differences."""
    p = params()
    ref = Ref(p)

    def psi_m(x):
        i_s, _ = ref.currents(x[:2], x[2:])
        return x[:2] - np.array([p.leakage_flux("s", math.hypot(*i_s)) * c / math.hypot(*i_s)
                                 for c in i_s])

    w = 800 * RPM
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(w)), i_s0=(6.0, 8.0), psi_r0=(0.7, 0.2))
    x = np.concatenate([plant.psi_s_ab, plant.psi_r_ab, [0.0]])
    rng = np.random.default_rng(4)
    for _ in range(12):
        u = rng.uniform(-250, 250, 2)
        f = ref.rhs(u, w)

        def g(t, y):
            dx = np.array(f(t, y[:4]))
            e = 1e-6
            dm = (psi_m(y[:4] + e * dx) - psi_m(y[:4] - e * dx)) / (2 * e)
            return [*dx, 1.5 * dm @ dm / p.R_fe]
        x = solve_ivp(g, (0.0, T_S), x, method="DOP853", rtol=1e-9, atol=1e-14).y[:, -1]
        plant.step(u)
        e_fe = plant.power_balance()["e_fe"]
        assert e_fe == pytest.approx(x[4], rel=1e-5), (e_fe, x[4])
        x[4] = 0.0
    assert e_fe > 0.0


# --- the inverse maps -----------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["s", "r"])
def test_leakage_current_and_flux_round_trip(which):
    p = params()
    ref = Ref(p)
    f = ref.i_ls if which == "s" else ref.i_lr
    for i in np.concatenate([[0.0], np.geomspace(1e-6, 1e4, 60)]):
        lam = p.leakage_flux(which, i)
        assert p.leakage_current(which, lam) == pytest.approx(i, rel=1e-13, abs=1e-300)
        assert f(lam) == pytest.approx(i, rel=1e-13, abs=1e-300)  # the reference's curve
        assert p.leakage_flux(which, -i) == -lam  # odd
    sec, inc = p.leakage_inductance(which, 1e4)  # far above the knee: L_inf
    assert inc == pytest.approx(STRONG.ratio * (p.L_s - p.L_m), rel=1e-6)
    assert inc < sec < p.L_s - p.L_m


def test_currents_from_fluxes_round_trips_through_stator_flux():
    p = params()
    ref = Ref(p)
    rng = np.random.default_rng(8)
    for _ in range(40):
        i_s = rng.uniform(-40, 40, 2)
        psi_r = rng.uniform(-1.3, 1.3, 2)
        psi_s = p.stator_flux(i_s, psi_r)
        np.testing.assert_allclose(psi_s, ref.psi_s_from(i_s, psi_r), rtol=0, atol=1e-12)
        i_s2, i_r2 = p.currents_from_fluxes(psi_s, psi_r)
        np.testing.assert_allclose(i_s2, i_s, rtol=0, atol=1e-10)
        np.testing.assert_allclose(i_r2, p.rotor_current(i_s, psi_r), rtol=0, atol=1e-10)
        np.testing.assert_allclose(i_r2, ref.currents(psi_s, psi_r)[1], rtol=0, atol=1e-9)


def test_small_currents_give_the_unsaturated_plant():
    """Currents far below the knee: the leakage inductances are L_0 to (i/i_knee)^2."""
    p = params(LeakageSaturation(i_knee=14.0, ratio=0.6), saturated=False)
    q = params(None, saturated=False)
    assert p.leakage_inductance("s", 1e-3)[1] == pytest.approx(p.L_s - p.L_m, rel=1e-8)
    mech = ImposedSpeed(Profile.constant(0.0))
    a = IMPlant(p, T_S, mech, i_s0=(1e-3, 0.0), psi_r0=(1e-4, 0.0))
    b = IMPlant(q, T_S, mech, i_s0=(1e-3, 0.0), psi_r0=(1e-4, 0.0))
    rng = np.random.default_rng(2)
    for _ in range(40):
        u = rng.uniform(-0.05, 0.05, 2)
        a.step(u)
        b.step(u)
    assert b.last_path == "exact" and a.last_path == "rk4"
    scale = np.max(np.abs(b.i_s_ab))
    assert scale > 1e-4
    assert np.max(np.abs(a.i_s_ab - b.i_s_ab)) <= 1e-7 * scale
    ss_a, ss_b = p.steady_state(0.01, 0.01, 10.0), q.steady_state(0.01, 0.01, 10.0)
    for key in ("i_sd", "omega_slip", "u_sd", "u_sq"):
        assert ss_a[key] == pytest.approx(ss_b[key], rel=1e-5)  # (i/i_knee)^2 ~ 1e-5
    assert ss_a["u_sq"] != ss_b["u_sq"]  # ... but the leakage is not exactly L_0


def test_steady_state_is_an_equilibrium_with_leakage_saturation():
    """steady_state at twice rated current, held in the flux frame: the plant stays there."""
    p = params()
    ss = p.steady_state(0.9, 14.0, 500 * RPM)
    i_s0 = np.array([ss["i_sd"], ss["i_sq"]])
    plant = IMPlant(p, T_S, ImposedSpeed(Profile.constant(500 * RPM)), hold="dq", i_s0=i_s0,
                    psi_r0=(0.9, 0.0))
    for _ in range(80):
        plant.step((ss["u_sd"], ss["u_sq"]))
    assert plant.analog()["psi_r"] == pytest.approx(0.9, rel=1e-9)
    np.testing.assert_allclose(plant.i_dq, i_s0, rtol=0, atol=1e-8)
    assert plant.analog()["torque"] == pytest.approx(ss["torque"], rel=1e-9)


def test_substep_rule_bounds_the_saturated_leakage_eigenvalue():
    p, q = params(), params(None)
    n_p, n_q = (period_substeps(x, T_S, 0.0)["electrical"] for x in (p, q))
    assert n_p == pytest.approx(n_q / STRONG.ratio, rel=1e-12)


# --- scenario wiring ------------------------------------------------------------------------------

BASE = "config/scenarios/fig4_16a_im_conv_torque_step_0rpm.yaml"
KEY = "machine.im.leakage_saturation"


def signals(sc):
    collect = SignalCollector(sc)
    run(sc, sink=collect)
    return collect.signals()


@pytest.mark.parametrize("extra", [[], ["machine.im.saturation.enabled=false"]],
                         ids=["saturated-rk4", "linear-exact"])
def test_option_off_is_bit_identical(extra):
    """The disabled option (with other knee values) gives the same run bit for bit as the
    scenario without the key; enabled, it changes the run."""
    over = extra + ["duration=0.01"]
    a = scenario.load(BASE, over)
    b = scenario.load(BASE, over + [f"{KEY}.enabled=false", f"{KEY}.i_knee=2.0",
                                    f"{KEY}.ratio=0.2"])
    assert im_params(b).leakage is None
    sa, sb = signals(a), signals(b)
    assert sa.keys() == sb.keys()
    for topic in sa:
        for field in sa[topic]:
            assert np.array_equal(sa[topic][field], sb[topic][field]), (topic, field)
    c = scenario.load(BASE, over + [f"{KEY}.enabled=true", f"{KEY}.i_knee=5.0",
                                    f"{KEY}.ratio=0.3"])
    assert im_params(c).leakage == STRONG
    assert controller_params(c).leakage is None  # the controller's model stays linear
    sc_ = signals(c)
    assert not np.array_equal(sa["i_s_abc"]["x"], sc_["i_s_abc"]["x"])


@pytest.mark.parametrize("field,value", [("ratio", 0.0), ("ratio", 1.5), ("i_knee", 0.0),
                                         ("i_knee", -1.0), ("enabled", "maybe")])
def test_bad_leakage_saturation_names_the_field(field, value):
    with pytest.raises(scenario.ScenarioError, match=rf"machine\.im\.leakage_saturation\.{field}"):
        scenario.load(BASE, [f"{KEY}.{field}={value}"])


def test_params_reject_bad_leakage():
    with pytest.raises(ValueError, match="ratio"):
        LeakageSaturation(i_knee=1.0, ratio=0.0)
    with pytest.raises(ValueError, match="i_knee"):
        LeakageSaturation(i_knee=math.nan)
    with pytest.raises(ValueError, match="leakage"):
        IMParams(leakage=0.5)


def test_work_bound_names_the_leakage_ratio():
    """The saturated leakage's eigenvalue (1/ratio faster) enters the sub-step bound."""
    over = ["T_s=0.01", "duration=0.1", f"{KEY}.enabled=true"]
    scenario.load(BASE, over + [f"{KEY}.ratio=1.0"])  # the unsaturated leakage fits
    with pytest.raises(scenario.ScenarioError, match=rf"{KEY}\.ratio: .*sub-steps"):
        scenario.load(BASE, over + [f"{KEY}.ratio=0.05"])
