"""Induction-machine flux observer and field-oriented deadbeat control (seed 4.2.3) against a small
independent IM plant written here.

Plant: the linear IM model (2.16)–(2.19) in the stator frame, state ``[i_α, i_β, ψ_α, ψ_β]``, at a
constant speed, solved exactly per period by the matrix exponential of the augmented system with the
αβ voltage held over the period. Parameters: Table B.2 (L_m = 245 mH, L_s = L_r = 255 mH,
R_s = 2.66 Ω, R_r = 2.27 Ω, n_p = 1), T_s = 62.5 µs (T_LP = 3 T_s = 0.1875 ms, Fig. 4.16).

Loop timing (Fig. 2.4, lockstep): at ``t_k`` the controller gets ``i[k]`` and returns ``u[k+1]``;
the plant applies ``u[k]`` (the previous output) over ``[t_k, t_{k+1})``. Currents in the tests are
evaluated in the *true* flux frame of the plant, not the controller's estimate.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import expm

from drive_ros.core.control.deadbeat import DeadbeatController
from drive_ros.core.control.flux_observer import RotorFluxObserver, im_constants
from drive_ros.core.control.im_control import (IMDeadbeatCurrentController,
                                               IMDeadbeatFluxController,
                                               IMFieldOrientedController, im_pi_tuning)

T_S = 62.5e-6
TABLE_B2 = SimpleNamespace(R_s=2.66, R_r=2.27, L_s=0.255, L_r=0.255, L_m=0.245, n_p=1)
PSI_RATED = 0.9                      # Vs (Table B.2 text / Fig. 4.18)
RPM = math.pi / 30.0                 # rad/s per rpm
W_RATED = 2840.0 * RPM               # rated speed, rad/s
TAU_RATED = 7.4                      # N·m
U_MAX = 560.0 / math.sqrt(3.0)       # V, a voltage circle for the rectangle below
# as the bench's deadbeat_limit
U_LIMIT = (0.2 * U_MAX, math.sqrt(U_MAX ** 2 - (0.2 * U_MAX) ** 2))
U_BIG = (1e6, 1e6)


# -- independent plant -----------------------------------------------------------------------------

def leakage_scaled(p, s: float) -> SimpleNamespace:
    """Plant parameters with both leakage inductances scaled by ``s`` (L_m unchanged)."""
    return SimpleNamespace(R_s=p.R_s, R_r=p.R_r, L_m=p.L_m, n_p=p.n_p,
                           L_s=p.L_m + s * (p.L_s - p.L_m), L_r=p.L_m + s * (p.L_r - p.L_m))


def sigma_Ls(p) -> float:
    return p.L_s - p.L_m ** 2 / p.L_r


class Plant:
    """Exact discretization of (2.16)–(2.19) with held αβ voltage:
    ``x[k+1] = Ad x[k] + Bd u[k]``."""

    def __init__(self, p, omega_m: float, x0=(0.0, 0.0, 0.0, 0.0)):
        sLs = sigma_Ls(p)
        eta = p.R_r / p.L_r
        beta = p.L_m / (sLs * p.L_r)
        gamma = (p.R_s + (p.L_m / p.L_r) ** 2 * p.R_r) / sLs
        w = p.n_p * omega_m
        A = np.array([[-gamma, 0.0, beta * eta, beta * w],
                      [0.0, -gamma, -beta * w, beta * eta],
                      [eta * p.L_m, 0.0, -eta, -w],
                      [0.0, eta * p.L_m, w, -eta]])
        M = np.zeros((6, 6))
        M[:4, :4] = A
        M[0, 4] = M[1, 5] = 1.0 / sLs
        E = expm(M * T_S)
        self.Ad, self.Bd = E[:4, :4], E[:4, 4:]
        self.p = p
        self.x = np.array(x0, dtype=float)

    def step(self, u_ab) -> None:
        self.x = self.Ad @ self.x + self.Bd @ np.asarray(u_ab, dtype=float)

    @property
    def i_ab(self) -> np.ndarray:
        return self.x[:2].copy()

    @property
    def psi_ab(self) -> np.ndarray:
        return self.x[2:].copy()

    def i_dq(self) -> np.ndarray:
        """Stator current in the true rotor-flux frame."""
        rho = math.atan2(self.x[3], self.x[2])
        c, s = math.cos(rho), math.sin(rho)
        return np.array([c * self.x[0] + s * self.x[1], -s * self.x[0] + c * self.x[1]])

    def torque(self) -> float:
        p = self.p
        return 1.5 * p.n_p * p.L_m / p.L_r * (self.x[2] * self.x[1] - self.x[3] * self.x[0])


def magnetized(p, psi=PSI_RATED) -> tuple:
    """Steady state at standstill-or-any-speed with i_sq = 0: flux ``psi`` along α,
    i_sd = psi/L_m."""
    return (psi / p.L_m, 0.0, psi, 0.0)


def run(ctrl: IMFieldOrientedController, plant: Plant, omega_m: float, n: int, refs) -> dict:
    """Closed loop for ``n`` periods; ``refs(k)`` gives the step() keyword references of call k.

    Returns arrays (index k = sample t_k): true i_dq, true flux magnitude, controller signals.
    """
    u_applied = np.zeros(2)                 # over [t_0, t_1)
    out = {"i_dq": [], "psi": [], "u_dq": [], "e_hat": [], "i_ref": [], "psi_est": [], "tau": []}
    for k in range(n):
        out["i_dq"].append(plant.i_dq())
        out["psi"].append(float(np.hypot(*plant.psi_ab)))
        out["tau"].append(plant.torque())
        u_next = ctrl.step(plant.i_ab, 0.0, omega_m, **refs(k))
        s = ctrl.signals()
        out["u_dq"].append(s["u_s_dq"])
        out["e_hat"].append(s["e_hat"])
        out["i_ref"].append(s["i_s_dq_ref"])
        out["psi_est"].append(s["psi_rd_est"])
        plant.step(u_applied)
        u_applied = u_next
    return {k: np.array(v) for k, v in out.items()}


def osc_amplitude(x: np.ndarray) -> float:
    """Size of the fast (few-period) oscillation of ``x``: the largest second difference
    ``|x[k] - 2 x[k-1] + x[k-2]|``. Steps count once; slow drifts and ramps (flux, observer modes,
    ~10–100 ms) hardly contribute."""
    return float(np.abs(np.diff(x, 2)).max())


def decay_metric(x: np.ndarray, w1: slice, w2: slice) -> float:
    """Oscillation amplitude of the later window over the earlier one (≥ 1: undamped)."""
    return osc_amplitude(x[w2]) / osc_amplitude(x[w1])


# -- constants and tuning --------------------------------------------------------------------------

def test_constants_table_b2():
    c = im_constants(TABLE_B2)
    assert c.sigma == pytest.approx(1 - 0.245 ** 2 / 0.255 ** 2)
    assert c.sigma_Ls == pytest.approx(19.608e-3, rel=1e-4)
    assert c.eta == pytest.approx(8.902, rel=1e-3)
    assert c.beta == pytest.approx(49.0, rel=1e-4)
    assert c.gamma == pytest.approx(242.53, rel=1e-4)
    # rated torque at rated flux needs about 5.7 A, with i_sd = 3.67 A: |i| ≈ 6.8 A (rated 7 A peak)
    i_q = c.i_sq_for_torque(TAU_RATED, PSI_RATED)
    assert i_q == pytest.approx(5.705, rel=1e-3)
    assert math.hypot(i_q, PSI_RATED / c.L_m) == pytest.approx(6.79, abs=0.02)


def test_pi_baseline_tuning():
    t = im_pi_tuning(TABLE_B2, T_S)
    sLs = sigma_Ls(TABLE_B2)
    assert t.V_R == pytest.approx((sLs / (4 * T_S), sLs / (4 * T_S)))
    assert t.V_R[0] == pytest.approx(78.43, rel=1e-3)       # V/A
    assert t.T_n == pytest.approx(8 * T_S)


# -- observer --------------------------------------------------------------------------------------

@pytest.mark.parametrize("rpm", [0.0, 2840.0])
def test_observer_eigenvalues_xi0(rpm):
    obs = RotorFluxObserver(TABLE_B2, T_S, xi=0.0)
    c = obs.c
    w = c.n_p * rpm * RPM
    ev = obs.eigenvalues(rpm * RPM)
    flux = sorted(ev, key=lambda z: -z.real)[:2]             # the two slowest
    assert sorted([z.imag for z in flux]) == pytest.approx([-w, w], abs=1e-9)
    assert [z.real for z in flux] == pytest.approx([-c.eta, -c.eta], abs=1e-9)
    assert sorted(z.real for z in ev)[:2] == pytest.approx([-c.gamma, -c.gamma], abs=1e-9)
    # discrete: exactly 1 + T_s λ, i.e. exp(λ T_s) to first order
    z = obs.eigenvalues(rpm * RPM, discrete=True)
    lam = obs.eigenvalues(rpm * RPM)
    for zi in z:
        lt = lam[np.argmin(np.abs(1 + T_S * lam - zi))]
        assert abs(zi - (1 + T_S * lt)) < 1e-12
        err = abs(zi - np.exp(lt * T_S))
        assert err <= 0.51 * abs(lt * T_S) ** 2 + 1e-15
        assert err < 0.02 * abs(lt * T_S)


def test_observer_eigenvalues_xi4_speed_dependence():
    """Printed sign of (4.5)–(4.8): ξ = 4 slows the observer at standstill (positive loop βηξ), the
    stability limit is ξ = γ/(1 + β); at rated speed it is faster than ξ = 0."""
    obs = RotorFluxObserver(TABLE_B2, T_S, xi=4.0)
    c = obs.c
    slow0 = obs.eigenvalues(0.0)[-1].real
    slow_r = obs.eigenvalues(W_RATED)[-1].real
    assert slow0 == pytest.approx(-1.54, abs=0.01)
    assert slow_r == pytest.approx(-28.8, abs=0.1)
    assert slow_r < -3 * c.eta < slow0 < 0
    xi_crit = c.gamma / (1 + c.beta)
    assert xi_crit == pytest.approx(4.85, abs=0.01)
    assert obs.eigenvalues(0.0, xi=0.99 * xi_crit)[-1].real < 0 < obs.eigenvalues(
        0.0, xi=1.01 * xi_crit)[-1].real
    # the opposite sign (ξ = -4) is faster at standstill but unstable at rated speed
    assert obs.eigenvalues(0.0, xi=-4.0)[-1].real < -c.eta
    assert obs.eigenvalues(W_RATED, xi=-4.0)[-1].real > 0
    # all eigenvalues of the discrete observer inside the unit circle for ξ = 4 over the speed range
    for rpm in (0, 500, 1000, 1500, 2000, 2840, 3500):
        assert abs(obs.eigenvalues(rpm * RPM, discrete=True)[-1]) < 1


def _observer_run(rpm: float, xi: float, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Two observers on the exact plant in a rated-flux steady state (i_sq = 3 A, rotating αβ
    voltage held per period), one started at zero flux, one at the true flux.

    Returns ``(err, diff)`` per call k: ``err = |ψ̃[k+1|k] - ψ(t_{k+1})|`` of the zero-started
    observer (Vs) and ``diff`` the distance between the two estimates, which evolves exactly by the
    observer's error dynamics (the discretization bias, common to both, cancels).
    """
    p = TABLE_B2
    c = im_constants(p)
    w = rpm * RPM
    i_d, i_q = PSI_RATED / p.L_m, 3.0
    w_s = c.n_p * w + c.eta * p.L_m * i_q / PSI_RATED
    # synchronous-frame steady-state voltage of (2.23)/(2.24) (d/dt = 0)
    u_d = c.sigma_Ls * (c.gamma * i_d - c.beta * c.eta * PSI_RATED - w_s * i_q)
    u_q = c.sigma_Ls * (c.gamma * i_q + c.beta * c.n_p * w * PSI_RATED + w_s * i_d)
    plant = Plant(p, w, (i_d, i_q, PSI_RATED, 0.0))
    obs = RotorFluxObserver(p, T_S, xi=xi, psi_r_ab0=(0.0, 0.0))
    ref = RotorFluxObserver(p, T_S, xi=xi, psi_r_ab0=(PSI_RATED, 0.0))
    n = int(round(seconds / T_S))
    err, diff = np.empty(n), np.empty(n)
    for k in range(n):
        th = w_s * (k + 0.5) * T_S
        u = (u_d * math.cos(th) - u_q * math.sin(th), u_d * math.sin(th) + u_q * math.cos(th))
        est = obs.update(plant.i_ab, u, w)
        est_ref = ref.update(plant.i_ab, u, w)
        plant.step(u)
        err[k] = np.hypot(*(est - plant.psi_ab))
        diff[k] = np.hypot(*(est - est_ref))
    return err, diff


def _time_to(err: np.ndarray, factor: float) -> float:
    """First time (s) after which ``err`` stays below ``err[0] / factor``."""
    above = np.nonzero(err > err[0] / factor)[0]
    return (above[-1] + 1) * T_S


def _predicted_time(obs: RotorFluxObserver, rpm: float, factor: float) -> float:
    """ln(factor) / rate of the slowest discrete observer mode, rate = -ln|z| / T_s (1/s)."""
    z = obs.eigenvalues(rpm * RPM, discrete=True)[-1]
    return math.log(factor) / (-math.log(abs(z)) / T_S)


@pytest.mark.parametrize("rpm", [0.0, 2840.0])
def test_observer_converges_from_wrong_flux_xi0(rpm):
    """ξ = 0 (open-loop rotor model): a wrong initial flux decays as the discrete eigenvalues
    predict: ×100 in ln(100)/η = 0.52 s at standstill; at 2840 rpm the Euler rotation
    |1 + T_s(-η + jω)| > e^{-η T_s} slows it to 0.75 s (rate η - ω² T_s/2 = 6.1 1/s)."""
    obs = RotorFluxObserver(TABLE_B2, T_S, xi=0.0)
    _, diff = _observer_run(rpm, 0.0, 0.9)
    t100 = _time_to(diff, 100.0)
    assert t100 == pytest.approx(_predicted_time(obs, rpm, 100.0), rel=0.02)
    assert t100 == pytest.approx(0.517 if rpm == 0 else 0.750, rel=0.02)


def test_observer_converges_xi4_faster_at_rated_speed():
    """ξ = 4 at 2840 rpm: slowest pair -28.8 ± 21.5j 1/s → ×100 in ≈ 0.15 s, 5× faster than
    ξ = 0."""
    obs = RotorFluxObserver(TABLE_B2, T_S, xi=4.0)
    _, d4 = _observer_run(2840.0, 4.0, 0.3)
    t4 = _time_to(d4, 100.0)
    assert t4 == pytest.approx(_predicted_time(obs, 2840.0, 100.0), rel=0.15)
    assert t4 < 0.16
    assert t4 < _predicted_time(RotorFluxObserver(TABLE_B2, T_S, xi=0.0), 2840.0, 100.0) / 4


def test_observer_converges_xi4_standstill_slower():
    """ξ = 4 at standstill (printed sign): stable, but the slowest mode is -1.54 1/s, slower than
    ξ = 0."""
    _, d4 = _observer_run(0.0, 4.0, 0.6)
    _, d0 = _observer_run(0.0, 0.0, 0.6)
    assert d4[-1] < d4[0] and d4[-1] > 5 * d0[-1]
    k = len(d4) // 2
    rate = math.log(d4[-1] / d4[k]) / ((len(d4) - 1 - k) * T_S)
    assert rate == pytest.approx(-1.54, abs=0.05)


def test_observer_euler_bias_at_speed():
    """The Euler rotor model's steady error against the exact plant: small at standstill, large at
    rated speed for ξ = 0 (the rotation's (ω_s T_s)²/2 per period against the decay η T_s), reduced
    by the stator-model feedback ξ = 4 (the seed's "precise flux estimation" argument)."""
    bias = {(rpm, xi): _observer_run(rpm, xi, 2.5 if rpm == 0 and xi else 0.8)[0][-1] / PSI_RATED
            for rpm in (0.0, 2840.0) for xi in (0.0, 4.0)}
    assert bias[0.0, 0.0] < 0.005
    assert bias[0.0, 4.0] < 0.25                  # still converging (−1.54 1/s) after 2.5 s
    assert 0.2 < bias[2840.0, 0.0] < 0.4
    assert bias[2840.0, 4.0] < 0.02
    assert bias[2840.0, 4.0] < bias[2840.0, 0.0] / 10


# -- current control -------------------------------------------------------------------------------

def _fo(q=0.5, u_limit=U_LIMIT, **kw) -> IMFieldOrientedController:
    return IMFieldOrientedController(TABLE_B2, T_S, u_limit, q=q, flux_control=False,
                                     psi_r_ab0=(PSI_RATED, 0.0), **kw)


@pytest.mark.parametrize("rpm", [0.0, 1500.0])
def test_current_step_two_periods_correct_parameters(rpm):
    """i_sq step 0 → 0.5 A at rated flux, correct parameters: i_sq reaches the reference at the
    second sample after the call that first sees it, without overshoot; i_sd stays put."""
    w = rpm * RPM
    p = TABLE_B2
    plant = Plant(p, w, magnetized(p))
    ctrl = _fo(q=0.5)
    k0, step = 400, 0.5
    res = run(ctrl, plant, w, k0 + 60,
              lambda k: dict(psi_r_ref=PSI_RATED, i_sq_ref=step if k >= k0 else 0.0))
    iq, idd = res["i_dq"][:, 1], res["i_dq"][:, 0]
    # offset before the step: the flux observer's angle error at speed (ξ = 4, Euler), ≈ 1 mrad
    off = iq[k0]
    assert abs(off) < (0.001 if rpm == 0 else 0.01)
    assert abs(iq[k0 + 1] - off) < 0.01 * step              # nothing before the delay
    # reached at k0 + 2 up to the Euler/ZOH gain T_s γ/2 = 0.76 % (then the estimator)
    assert iq[k0 + 2] - off == pytest.approx(step, abs=0.012 * step)
    assert np.abs(iq[k0 + 2:] - off - step).max() < 0.012 * step
    assert np.abs(idd[k0:] - PSI_RATED / p.L_m).max() < 0.02


def test_q1_correct_parameters_also_two_periods():
    plant = Plant(TABLE_B2, 0.0, magnetized(TABLE_B2))
    ctrl = _fo(q=1.0)
    k0 = 400
    res = run(ctrl, plant, 0.0, k0 + 40,
              lambda k: dict(psi_r_ref=PSI_RATED, i_sq_ref=0.5 if k >= k0 else 0.0))
    assert abs(res["i_dq"][k0 + 1, 1]) < 0.005
    assert res["i_dq"][k0 + 2, 1] == pytest.approx(0.5, abs=0.006)


def test_slip_terms_in_f():
    """f of (4.10): the slip terms with Ψ_rd, i.e. the PMSM f at the frame speed
    ω + ηL_m i_sq/Ψ_rd."""
    cc = IMDeadbeatCurrentController(TABLE_B2, T_S, U_LIMIT)
    c = cc.consts
    cc.set_flux(0.6)
    i = (2.0, 4.0)
    w = 300.0
    f = cc.f(i, w)
    s = T_S * c.eta * c.L_m / 0.6
    assert f[0] == pytest.approx((1 - T_S * c.gamma) * 2.0 + T_S * w * 4.0 + s * 16.0, rel=1e-12)
    assert f[1] == pytest.approx((1 - T_S * c.gamma) * 4.0 - T_S * w * 2.0 - s * 8.0, rel=1e-12)
    w_s = w + c.eta * c.L_m * 4.0 / 0.6
    ref = DeadbeatController(c.sigma_Ls, c.sigma_Ls, c.R_sigma, T_S, U_LIMIT).f(i, w_s)
    assert f == pytest.approx(ref, rel=1e-12)
    assert cc.frame_speed(4.0, w) == pytest.approx(w_s)
    cc.set_flux(0.0)
    assert cc.psi_rd == cc.psi_min


def _mismatch_plant(rpm: float, ratio: float = 1.8) -> Plant:
    """Plant whose dynamic transient inductance σL_s is the controller's / ``ratio``.

    The mechanism of the seed (text after (4.11)): the controller's inductance is the fundamental
    (secant) value ψ/i from the identification, the plant's dynamic gain the tangential dψ/di,
    smaller under saturation: L̂ > L. For ψ = Ψ tanh(i/i0) at i = i0 the ratio is sinh(2)/2 = 1.81,
    beyond the conventional deadbeat's stability limit (≈ 1.7 L with T_LP = 3 T_s, Fig. 4.2/4.3);
    the 1.8 used here. In the plant the stator leakage inductance is reduced; the rotor model
    (L_m, L_r, R_r), and so the observer's rotor model, stay exact. σL_s of (2.16)/(2.17) is set by
    the leakages; L_m hardly enters it (a 1.8× smaller L_m with the same leakages changes σL_s by
    2 %, checked here)."""
    p0 = TABLE_B2
    target = sigma_Ls(p0) / ratio
    p = SimpleNamespace(R_s=p0.R_s, R_r=p0.R_r, L_m=p0.L_m, n_p=p0.n_p, L_r=p0.L_r,
                        L_s=p0.L_m ** 2 / p0.L_r + target)
    assert sigma_Ls(p) == pytest.approx(target, rel=1e-9) and p.L_s > p.L_m
    lm = leakage_scaled(SimpleNamespace(R_s=0, R_r=1, n_p=1, L_m=p0.L_m / 1.8,
                                        L_s=p0.L_m / 1.8 + p0.L_s - p0.L_m,
                                        L_r=p0.L_m / 1.8 + p0.L_r - p0.L_m), 1.0)
    assert abs(sigma_Ls(lm) / sigma_Ls(p0) - 1) < 0.03
    return Plant(p, rpm * RPM, magnetized(p))


@pytest.mark.parametrize("rpm", [0.0, 1500.0])
def test_q1_unstable_q05_stable_small_signal(rpm):
    """σL̂_s = 1.8 σL_s, far from the voltage limit (0.2 A step at rated flux): the conventional
    deadbeat (q = 1) is beyond its stability limit (≈ 1.7 L̂/L with T_LP = 3 T_s) and the
    oscillation grows; q = 0.5 (limit ≈ 2.1) decays."""
    w = rpm * RPM
    k0, n = 400, 400 + 480
    refs = lambda k: dict(psi_r_ref=PSI_RATED, i_sq_ref=0.2 if k >= k0 else 0.0)  # noqa: E731
    w1, w2 = slice(k0, k0 + 160), slice(n - 160, n)          # the step's response, 20 ms later
    iq = {q: run(_fo(q=q, u_limit=U_BIG), _mismatch_plant(rpm), w, n, refs)["i_dq"][:, 1]
          for q in (1.0, 0.5)}
    # at 1500 rpm q = 1 is already oscillating from the start-up transient before the step
    assert decay_metric(iq[1.0], w1, w2) > 3.0
    assert decay_metric(iq[0.5], w1, w2) < 1e-3
    assert osc_amplitude(iq[0.5][w2]) < 1e-4                  # A


@pytest.mark.parametrize("rpm", [0.0, 1500.0])
def test_q1_undamped_q05_damped_rated_torque_step(rpm):
    """Fig. 4.16: torque step zero → rated at rated flux and the voltage limit, σL̂_s = 1.8 σL_s.
    q = 1: the growing oscillation runs into the voltage limit and stays, undamped (decay metric
    ≈ 1 over 25 ms), the disturbance estimate oscillates with it; q = 0.5: decays."""
    w = rpm * RPM
    k0, n = 400, 400 + 640                            # 40 ms after the step
    refs = lambda k: dict(psi_r_ref=PSI_RATED, tau_ref=TAU_RATED if k >= k0 else 0.0)  # noqa: E731
    w1, w2 = slice(k0 + 40, k0 + 200), slice(n - 160, n)
    res = {q: run(_fo(q=q), _mismatch_plant(rpm), w, n, refs) for q in (1.0, 0.5)}
    iq1, iq05 = res[1.0]["i_dq"][:, 1], res[0.5]["i_dq"][:, 1]
    assert decay_metric(iq1, w1, w2) > 0.9
    assert osc_amplitude(iq1[w2]) > (1.0 if rpm == 0 else 0.5)          # A per period
    assert osc_amplitude(res[1.0]["e_hat"][w2, 1]) > 20.0               # V
    assert np.abs(res[1.0]["u_dq"][w2, 1]).max() == pytest.approx(U_LIMIT[1])
    assert decay_metric(iq05, w1, w2) < 0.1
    assert osc_amplitude(iq05[w2]) < 0.005
    assert osc_amplitude(res[0.5]["e_hat"][w2, 1]) < 0.5
    # torque at the reference within 4 %: the rest is the flux observer's error, whose stator
    # model (ξ = 4) has the same σL_s error (with ξ = 0 it is exact at standstill)
    assert res[0.5]["tau"][-1] == pytest.approx(TAU_RATED, rel=0.04)


def test_governed_rated_step_without_model_error():
    """Torque step zero → rated at the voltage limit with correct parameters (q = 0.5): spread over
    several periods by the governor, no overshoot beyond 2 %, settled within 2 ms."""
    plant = Plant(TABLE_B2, 0.0, magnetized(TABLE_B2))
    k0 = 400
    i_q_ref = im_constants(TABLE_B2).i_sq_for_torque(TAU_RATED, PSI_RATED)
    res = run(_fo(q=0.5), plant, 0.0, k0 + 200,
              lambda k: dict(psi_r_ref=PSI_RATED, tau_ref=TAU_RATED if k >= k0 else 0.0))
    iq = res["i_dq"][:, 1]
    assert iq[k0 + 2] < 0.5 * i_q_ref                    # voltage-limited: not in two periods
    assert iq[k0:].max() < 1.02 * i_q_ref
    assert np.abs(iq[k0 + 32:] - i_q_ref).max() < 0.01 * i_q_ref
    assert np.abs(res["u_dq"][:, 0]).max() <= U_LIMIT[0] + 1e-9
    assert np.abs(res["u_dq"][:, 1]).max() <= U_LIMIT[1] + 1e-9


# -- flux control ----------------------------------------------------------------------------------

def _flux_run(q=1.0, i_sd_max=5.0, rpm=0.0, n=4000, ref=0.45, **kw):
    w = rpm * RPM
    plant = Plant(TABLE_B2, w)
    ctrl = IMFieldOrientedController(TABLE_B2, T_S, U_LIMIT, q=q, flux_control=True,
                                     i_sd_limit=(0.0, i_sd_max), **kw)
    return run(ctrl, plant, w, n, lambda k: dict(psi_r_ref=ref, i_sq_ref=0.0))


@pytest.mark.parametrize("rpm", [0.0, 1500.0])
def test_flux_step_045_stable_q1(rpm):
    """Deadbeat flux control (q = 1 current loop), step 0 → 0.45 Vs with i*_sd ≤ 5 A: rises at the
    limit, settles without overshoot, no oscillation, i*_sd limit respected."""
    res = _flux_run(q=1.0, rpm=rpm, n=6400)
    psi, i_ref = res["psi"], res["i_ref"][:, 0]
    assert i_ref.max() <= 5.0 + 1e-12 and i_ref.min() >= -1e-12
    assert np.count_nonzero(i_ref == 5.0) > 100            # the limit was active
    assert res["i_dq"][:, 0].max() < 5.0 * 1.02
    assert psi.max() < 0.45 * 1.005
    assert np.abs(psi[-1600:] - 0.45).max() < 0.45 * 0.005
    assert np.ptp(res["i_dq"][-1600:, 0]) < 0.01
    assert np.ptp(res["i_ref"][-1600:, 0]) < 0.01
    assert res["i_dq"][-1, 0] == pytest.approx(0.45 / TABLE_B2.L_m, rel=0.01)


def test_flux_controller_limit_and_law():
    """(4.13) and the i_sd limit directly; the estimator with a constant current offset."""
    c = im_constants(TABLE_B2)
    fc = IMDeadbeatFluxController(TABLE_B2, T_S, (0.0, 4.0), estimator=False,
                                  delay_compensation=False)
    a, b = 1 - T_S * c.eta, T_S * c.eta * c.L_m
    psi = 0.45
    i = fc.step(psi, 0.45 + 0.5 * b)
    assert i == pytest.approx((0.45 + 0.5 * b - a * psi) / b)
    assert fc.step(psi, 0.9) == 4.0
    assert fc.step(psi, 0.0) == 0.0
    # estimator: the plant's current lags the reference by 0.3 A; ê learns it, no windup at the
    # limit
    fc = IMDeadbeatFluxController(TABLE_B2, T_S, (0.0, 4.0), delay_compensation=False)
    psi, psi_ref = 0.2, 0.45
    for _ in range(20000):
        i = fc.step(psi, psi_ref)
        assert 0.0 <= i <= 4.0
        psi = a * psi + b * (i - 0.3)
    assert psi == pytest.approx(psi_ref, rel=1e-3)
    assert fc.signals()["e_hat"] == pytest.approx(0.3, rel=1e-2)


def test_flux_estimator_ideal_loop_double_pole():
    """The delay-compensated flux controller on the ideal loop (Euler flux (4.12), deadbeat current
    loop i[k+2] = i*[k]) with a constant current shortfall of 0.3 A from call 20: the estimator
    (4.14), comparing the controller part of two calls earlier, has ê[k] = ê[k-1] + α (e - ê[k-2]),
    a double pole at z = 1/2 for T_LP = 3 T_s, so the flux error is exactly -b·0.3·(n+1)/2ⁿ."""
    c = im_constants(TABLE_B2)
    a, b = 1 - T_S * c.eta, T_S * c.eta * c.L_m
    fc = IMDeadbeatFluxController(TABLE_B2, T_S, (-50.0, 50.0))
    psi_ref = 0.45
    psi, i = [psi_ref], [psi_ref / c.L_m] * 2               # ψ[k], i[k]
    err = []
    for k in range(80):
        psi.append(a * psi[k] + b * i[k])                    # ψ[k+1], the observer's prediction
        i_ref = fc.step(psi[k + 1], psi_ref, i[k + 1])
        i.append(i_ref - (0.3 if k >= 20 else 0.0))          # i[k+2]
        err.append(psi[k + 1] - psi_ref)
    err = np.array(err)
    assert np.abs(err[:22]).max() < 1e-15
    n = np.arange(30)
    assert err[22:52] == pytest.approx(-b * 0.3 * (n + 1) / 2.0 ** n, abs=1e-13)
    assert fc.signals()["e_hat"] == pytest.approx(0.3, abs=1e-9)


def _planned_flux_loop(start: str, mu: float = 14.0, n: int = 400):
    """The ideal delay-compensated flux loop of the test above, its reference from a first-order
    trajectory generator (the dynamic optimizer's prototype, Fig. 6.4) restarted every call:
    Ψ* = f1 + (ψ_start - f1) e^(-μ T_s), one period ahead of ``ψ_start``, with ``start`` "obs" the
    flux at t_k (the optimizer's old start ψ̃[k|k-1]) or "flux_start" (Ψ_rd[k+2|k]). A 0.3 A
    current shortfall in call 20 excites the loop. Returns (i*_sd, ψ)."""
    c = im_constants(TABLE_B2)
    a, b = 1 - T_S * c.eta, T_S * c.eta * c.L_m
    fc = IMDeadbeatFluxController(TABLE_B2, T_S, (-50.0, 50.0), estimator=False)
    f1, x = 0.45, math.exp(-mu * T_S)
    psi, i, i_ref = [0.2], [0.2 / c.L_m] * 2, []
    for k in range(n):
        psi.append(a * psi[k] + b * i[k])
        s = psi[k] if start == "obs" else fc.flux_start(psi[k + 1], i[k + 1])
        i_ref.append(fc.step(psi[k + 1], f1 + (s - f1) * x, i[k + 1]))
        i.append(i_ref[-1] - (0.3 if k == 20 else 0.0))
    return np.array(i_ref), np.array(psi)


def test_flux_trajectory_started_at_flux_start_has_no_period3_mode():
    """Why the optimizer starts its flux plan at :meth:`flux_start`: the flux law sets
    Ψ[k+3] = Ψ*, so a plan restarted at ψ[k] gives Ψ[k+3] = G(ψ[k]), z³ = e^(-μT_s): three
    interleaved loops, a period-3 mode (8 kHz / 3 in the bench) decaying only as e^(-μt/3).
    Started at Ψ[k+2|k], Ψ[k+3] = G(Ψ[k+2]): z = e^(-μT_s) and two poles at 0, no oscillation."""
    mu = 14.0
    for start in ("obs", "flux_start"):
        i_ref, psi = _planned_flux_loop(start, mu)
        d = np.diff(i_ref[30:])                       # after the disturbance's deadbeat steps
        p3 = d[:-2] + d[1:-1] + d[2:]                 # a period-3 mode cancels in 3-sums
        if start == "obs":
            # the disturbance stays in the d sequence as a period-3 mode of ≈ 0.3 A, decaying
            # with e^(-μ T_s / 3) per call (closed form of z³ = e^(-μ T_s))
            amp = np.abs(d[: d.size - d.size % 3]).reshape(-1, 3).max(axis=1)
            assert amp[0] > 0.05
            ratio = amp[60] / amp[0]
            assert ratio == pytest.approx(math.exp(-mu * T_S * 180 / 3), rel=1e-3)
            assert np.abs(p3).max() < 1e-3 * np.abs(d).max()
        else:
            # the first-order plan itself: the changes of i*_sd shrink by e^(-μ T_s) per call
            assert np.abs(d).max() < 1e-3
            np.testing.assert_allclose(d[1:] / d[:-1], math.exp(-mu * T_S), rtol=2e-5)


def test_callable_flux_reference_gets_flux_start_and_matches_a_float():
    """``psi_r_ref`` as a trajectory generator: called once with the flux (4.13) is applied to,
    and the step is bit-identical to the one with the returned float."""
    ref = []

    def plan(s):
        ref.append(s)
        return 0.2 + 0.5 * (s - 0.2)

    ctl = [IMFieldOrientedController(TABLE_B2, T_S, U_LIMIT, psi_r_ab0=(0.3, 0.0))
           for _ in range(2)]
    rng = np.random.default_rng(3)
    for _ in range(50):
        i_ab = rng.normal(0.0, 1.0, 2)
        u0 = ctl[0].step(i_ab, 0.0, 10.0, psi_r_ref=plan, tau_ref=0.5)
        u1 = ctl[1].step(i_ab, 0.0, 10.0, psi_r_ref=0.2 + 0.5 * (ref[-1] - 0.2), tau_ref=0.5)
        np.testing.assert_array_equal(u0, u1)
        assert ref[-1] == ctl[0].signals()["psi_flux_pred"]
    assert len(ref) == 50


def test_flux_literal_seed_law_oscillates():
    """Seed deviation check: the literal (4.13)/(4.14) ignores the current loop's one-period delay;
    on the same loop (0 → 0.45 Vs, i*_sd ≤ 5 A) it ends in a sustained slow oscillation, i*_sd
    switching between its limits; the default (delay-compensated) law settles."""
    lit = _flux_run(q=1.0, n=6400, flux_delay_compensation=False)
    dc = _flux_run(q=1.0, n=6400)
    late = slice(-1600, None)                             # the last 100 ms
    assert np.ptp(lit["psi"][late]) > 1e-3                # Vs
    assert np.ptp(lit["i_ref"][late, 0]) == pytest.approx(5.0)
    assert np.ptp(dc["psi"][late]) < 2e-5
    assert np.ptp(dc["i_ref"][late, 0]) < 1e-3


# -- interface -------------------------------------------------------------------------------------

def test_interface_and_signals():
    ctrl = IMFieldOrientedController(TABLE_B2, T_S, U_LIMIT)
    with pytest.raises(ValueError):
        ctrl.step((0.0, 0.0), 0.0, 0.0)                   # flux control needs psi_r_ref
    with pytest.raises(ValueError):
        ctrl.step((0.0, 0.0), 0.0, 0.0, psi_r_ref=0.9, tau_ref=1.0, i_sq_ref=1.0)
    ctrl.reset()
    u = ctrl.step((1.0, 0.0), 0.0, 10.0, psi_r_ref=0.9, tau_ref=0.0)
    assert u.shape == (2,)
    s = ctrl.signals()
    for key in ("psi_r_ab_est", "psi_rd_est", "theta_psi", "theta_u", "i_s_dq", "i_s_dq_ref",
                "u_r", "e_hat", "i_pred", "u_s_ab", "e_flux_hat"):
        assert key in s
    assert s["u_s_ab"] == pytest.approx(u)
    # apply(): the voltage given there (not the output) is what the observer integrates next
    ctrl2 = IMFieldOrientedController(TABLE_B2, T_S, U_LIMIT, xi=4.0)
    obs = RotorFluxObserver(TABLE_B2, T_S, xi=4.0)
    for k in range(5):
        i = (1.0 + 0.1 * k, -0.2 * k)
        ctrl2.step(i, 0.0, 50.0, psi_r_ref=0.9)
        ctrl2.apply((10.0 * k, -5.0))
        obs.update(i, (10.0 * (k - 1), -5.0) if k else (0.0, 0.0), 50.0)
    assert ctrl2.observer.psi_r_ab == pytest.approx(obs.psi_r_ab, abs=1e-15)
    assert ctrl2.observer.i_s_ab_est == pytest.approx(obs.i_s_ab_est, abs=1e-15)
    assert ctrl2.signals()["psi_r_ab_est"] == pytest.approx(obs.psi_r_ab, abs=1e-15)


def test_i_sq_limit_clips_the_torque_conversion_only_when_set():
    """controller.im.i_sq_limit (Fig. 6.9, the seed's bench limits both axes): i*_sq from τ* by
    (2.27) is clipped to ±limit; unset, the same τ* gives the unclipped i*_sq."""
    refs = {}
    for limit in (None, 3.0):
        ctrl = IMFieldOrientedController(TABLE_B2, T_S, U_LIMIT, psi_r_ab0=(PSI_RATED, 0.0),
                                         i_sq_limit=limit)
        for tau in (20.0, -20.0):
            ctrl.reset()
            ctrl.step((0.0, 0.0), 0.0, 0.0, psi_r_ref=PSI_RATED, tau_ref=tau)
            refs[limit, tau] = ctrl.signals()["i_s_dq_ref"][1]
    assert abs(refs[None, 20.0]) > 3.0 and refs[None, -20.0] == -refs[None, 20.0]
    assert (refs[3.0, 20.0], refs[3.0, -20.0]) == (3.0, -3.0)
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="i_sq_limit"):
            IMFieldOrientedController(TABLE_B2, T_S, U_LIMIT, i_sq_limit=bad)
