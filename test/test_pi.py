"""PI current loop of seed section 2.7 (symmetric optimum, two-step delay), 2DoF, speed PI, open
loop.

Plant: q axis of Table B.1 (R = 0.92 Ω, L = 7.2 mH), T_s = 62.5 µs, simulated here independently of
the analysis module with the exact zero-order-hold discretization and the timing of Fig. 2.4:
the controller computes u[k+1] from i[k]; i[k+1] = a i[k] + b u[k].
"""
import numpy as np
import pytest
from scipy.linalg import expm

from drive_ros.core.analysis.pi_loop import (characteristic_polynomial_2_37, closed_loop_poles,
                                             pi_closed_loop, stability_limit, step_response)
from drive_ros.core.kinds.openloop import OpenLoopVoltage
from drive_ros.core.control.pi import PICurrentController, PITuning
from drive_ros.core.control.speed import SpeedPI
from drive_ros.core.metrics import step_metrics
from drive_ros.core.profiles import Profile

T_S = 62.5e-6
R = 0.92
L_D, L_Q = 4.8e-3, 7.2e-3
PSI_PM = 0.334
N_P = 3
U_BIG = 1e3  # V, a voltage limit that the linear tests never reach


def simulate_q(ctrl, n, i_ref, L=L_Q):
    """Exact-ZOH RL plant on the q axis driven by ``ctrl.step``; returns i[0..n-1] and u_i,q."""
    a = np.exp(-R * T_S / L)
    b = (1.0 - a) / R
    i, u = 0.0, 0.0                     # i[0], u[0]
    i_out, x_out = np.empty(n), np.empty(n)
    for k in range(n):
        i_out[k] = i
        u_next = ctrl.step([0.0, i], [0.0, i_ref], 0.0)[1]    # u[k+1] from i[k]
        x_out[k] = ctrl.signals()["u_i_dq"][1]
        i = a * i + b * u                                     # i[k+1] from u[k]
        u = u_next
    return i_out, x_out


def pi_q(L_hat, u_max=U_BIG, **kw):
    return PICurrentController(L_D, L_hat, R, PSI_PM, T_S, u_max, **kw)


def metrics(i, height=1.0):
    return step_metrics(np.arange(len(i)) * T_S, i, 0.0, height)


def test_tuning_is_symmetric_optimum_of_section_2_7():
    tun = PITuning.symmetric_optimum(L_D, L_Q, T_S)
    assert tun.T_n == pytest.approx(8 * T_S)
    assert tun.V_R == pytest.approx((L_D / (4 * T_S), L_Q / (4 * T_S)))   # 19.2, 28.8 V/A


@pytest.mark.parametrize("r", [0.25, 0.5, 1.0, 2.0, 2.7, 3.5])
def test_derived_characteristic_polynomial_is_2_37_without_resistance(r):
    num, den = pi_closed_loop(T_S, 0.0, L_Q, r * L_Q, plant="euler")
    expected = np.array([32.0, -64.0, 32.0 + 9.0 * r, -8.0 * r])
    np.testing.assert_allclose(den, expected / 32.0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(den, characteristic_polynomial_2_37(r) / 32.0,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(num, np.array([9.0 * r, -8.0 * r]) / 32.0, rtol=1e-12)


@pytest.mark.parametrize("r", [1.0, 2.0, 0.5])
def test_simulated_pi_loop_matches_derived_transfer_function(r):
    n = 400
    i, _ = simulate_q(pi_q(r * L_Q), n, 1.0)
    y = step_response(*pi_closed_loop(T_S, R, L_Q, r * L_Q, plant="exact"), n)
    assert np.max(np.abs(i - y)) < 0.01


def test_pi_overshoot_31_percent_oscillates_at_2L_slower_at_half_L():
    m = {r: metrics(simulate_q(pi_q(r * L_Q), 600, 1.0)[0]) for r in (1.0, 2.0, 0.5)}
    # (2.37) gives 31.1 % at nominal L; the seed's 40.4 % (Fig. 2.8a) is a measurement.
    assert 30.0 < m[1.0]["overshoot"] < 32.5
    assert m[2.0]["overshoot"] > m[1.0]["overshoot"] + 15.0                 # 58 %
    assert m[0.5]["rise_time"] > 1.5 * m[1.0]["rise_time"]
    assert m[0.5]["settling_time"] > 1.5 * m[1.0]["settling_time"]
    assert np.max(np.abs(closed_loop_poles(T_S, R, L_Q, 2 * L_Q, plant="exact").imag)) > 0.1


def test_stability_limit_is_3_5_not_the_seeds_2_7():
    assert stability_limit(T_S, 0.0, L_Q) == pytest.approx(3.5, abs=1e-6)    # Jury, R = 0
    limit = stability_limit(T_S, R, L_Q, plant="exact")                       # 3.52 with R
    assert 3.4 < limit < 3.7
    # the controller itself, in the independent loop: decays just below, grows just above
    for r, grows in ((0.97 * limit, False), (1.03 * limit, True)):
        i, _ = simulate_q(pi_q(r * L_Q), 6000, 1.0)
        e = np.abs(i - 1.0)
        assert (e[-500:].max() > e[500:1000].max()) == grows


def test_anti_windup_keeps_integrator_bounded_and_recovery_without_overshoot():
    """10 A step with u_max = 12 V (steady state needs 9.2 V): long saturation."""
    u_max, n = 12.0, 4000

    class WindingUpPI:
        """Same backward-Euler PI, output clipped, integrator always integrating."""

        def __init__(self):
            self.V_R, self.K = L_Q / (4 * T_S), L_Q / (4 * T_S) / 8.0
            self.x = 0.0

        def step(self, i, ref, omega_el):
            e = ref[1] - i[1]
            self.x += self.K * e
            return np.array([0.0, np.clip(self.V_R * e + self.x, -u_max, u_max)])

        def signals(self):
            return {"u_i_dq": np.array([0.0, self.x])}

    i_aw, x_aw = simulate_q(pi_q(L_Q, u_max=u_max), n, 10.0)
    i_wu, x_wu = simulate_q(WindingUpPI(), n, 10.0)
    assert np.max(np.abs(x_wu)) > 100 * u_max   # the scenario does wind up a plain integrator
    assert np.max(np.abs(x_aw)) <= u_max
    m_aw, m_wu = metrics(i_aw, 10.0), metrics(i_wu, 10.0)
    assert m_wu["overshoot"] > 20.0
    assert m_aw["overshoot"] < 1.0
    assert abs(m_aw["steady_state_error"]) < 1e-6


def test_anti_windup_drops_only_the_increment_that_deepens_saturation():
    """Back-EMF feedforward of 50 V keeps u_q above u_max = 5 V; the sign of the error decides."""
    c = pi_q(L_Q, u_max=5.0, decoupling=True)
    omega_el, dx = 50.0 / PSI_PM, L_Q / (4 * T_S) / 8.0                # dx = 3.6 V per A of error
    c.step([0.0, 0.0], [0.0, 1.0], omega_el)          # 50 + 32.4 V: increment outward, dropped
    assert c.signals()["u_i_dq"][1] == 0.0
    c.step([0.0, 2.0], [0.0, 1.0], omega_el)          # 50 - 32.4 V, still saturated: inward, kept
    assert c.signals()["u_dq_unsat"][1] > 5.0
    assert c.signals()["u_i_dq"][1] == pytest.approx(-dx)
    c.output([0.0, 0.0], [0.0, 1.0], omega_el)
    c.update([0.0, 5.0])
    with pytest.raises(RuntimeError):
        c.update([0.0, 5.0])                          # update() without a new output()


def test_2dof_is_two_step_deadbeat_at_nominal_and_oscillates_at_2L():
    n = 400
    i_pi, _ = simulate_q(pi_q(L_Q), n, 1.0)
    i_2, x_2 = simulate_q(pi_q(L_Q, two_dof=True), n, 1.0)
    m_pi, m_2 = metrics(i_pi), metrics(i_2)
    assert m_2["overshoot"] < 5.0                               # 0.13 %
    assert m_2["rise_time"] < 0.5 * m_pi["rise_time"]
    assert m_2["settling_time"] < 0.25 * m_pi["settling_time"]
    assert abs(i_2[2] - 1.0) < 0.01                             # i[2] = i*[0]
    assert np.max(np.abs(x_2)) < 0.1                            # PI: < 0.1 V of 115 V feedforward
    np.testing.assert_allclose(
        i_2, step_response(*pi_closed_loop(T_S, R, L_Q, L_Q, two_dof=True, plant="exact"), n),
        atol=0.01)

    i_osc, _ = simulate_q(pi_q(2 * L_Q, two_dof=True), n, 1.0)
    np.testing.assert_allclose(
        i_osc, step_response(*pi_closed_loop(T_S, R, L_Q, 2 * L_Q, two_dof=True, plant="exact"), n),
        atol=0.01)
    assert metrics(i_osc)["overshoot"] > 50.0
    sign_changes = np.count_nonzero(np.diff(np.sign(i_osc[3:] - 1.0)))
    assert sign_changes >= 3


def test_2dof_has_the_pi_poles_plus_reference_delay():
    p_pi = np.sort_complex(closed_loop_poles(T_S, R, L_Q, 2 * L_Q, plant="exact"))
    p_2 = closed_loop_poles(T_S, R, L_Q, 2 * L_Q, two_dof=True, plant="exact")
    np.testing.assert_allclose(np.sort_complex(p_2[np.abs(p_2) > 1e-9]), p_pi, atol=1e-6)


def test_decoupling_reduces_d_transient_on_q_step_at_2000_rpm():
    omega_el = N_P * 2000 * 2 * np.pi / 60                          # 628 rad/s
    A = np.array([[-R / L_D, omega_el * L_Q / L_D], [-omega_el * L_D / L_Q, -R / L_Q]])
    B = np.diag([1 / L_D, 1 / L_Q])
    M = expm(np.block([[A, B], [np.zeros((2, 4))]]) * T_S)           # exact ZOH
    Ad, Bd = M[:2, :2], M[:2, 2:]
    e_pm = np.array([0.0, omega_el * PSI_PM])                         # back-EMF, 210 V

    def peak_id(decoupling):
        ctrl = PICurrentController(L_D, L_Q, R, PSI_PM, T_S, U_BIG, decoupling=decoupling)
        i, u = np.zeros(2), np.zeros(2)
        k_step, n = 800, 1200                                         # settle at 0 A for 50 ms
        i_d = np.empty(n)
        for k in range(n):
            i_d[k] = i[0]
            ref = [0.0, 5.0 if k >= k_step else 0.0]
            u_next = ctrl.step(i, ref, omega_el)
            i = Ad @ i + Bd @ (u - e_pm)
            u = u_next
        assert abs(i_d[k_step]) < 1e-3                                # settled before the step
        return np.max(np.abs(i_d[k_step:]))

    plain, decoupled = peak_id(False), peak_id(True)
    assert decoupled < 0.5 * plain


def test_speed_pi_symmetric_optimum_tuning():
    pi = SpeedPI.symmetric_optimum(J=0.01, T_sigma=1e-3, T_s=0.5e-3, tau_max=10.0)
    assert pi.K_p == pytest.approx(0.01 / 2e-3)
    assert pi.T_i == pytest.approx(4e-3)


def simulate_speed(ctrl, n, omega_ref, tau_load, J, T_s):
    """J dω/dt = τ - τ_L; τ*[k] computed from ω[k] is applied over the next speed period."""
    omega, tau_applied = 0.0, 0.0
    omega_out, tau_out = np.empty(n), np.empty(n)
    for k in range(n):
        omega_out[k] = omega
        tau_out[k] = ctrl.step(omega_ref, omega)
        omega += T_s / J * (tau_applied - tau_load)
        tau_applied = tau_out[k]
    return omega_out, tau_out


def test_speed_pi_clamp_anti_windup_and_zero_steady_state_error():
    J, T_s, tau_max, tau_load = 0.01, 0.5e-3, 10.0, 3.0
    omega_ref = 2000 * 2 * np.pi / 60

    class WindingUpSpeedPI(SpeedPI):
        def step(self, omega_ref, omega_meas):
            e = omega_ref - omega_meas
            self._x += self.K_p * T_s / self.T_i * e
            return float(np.clip(self.K_p * e + self._x, -tau_max, tau_max))

    args = (J, 1.5 * T_s, T_s, tau_max)
    n = 4000
    omega, tau = simulate_speed(SpeedPI.symmetric_optimum(*args), n, omega_ref, tau_load, J, T_s)
    omega_wu, _ = simulate_speed(WindingUpSpeedPI.symmetric_optimum(*args), n, omega_ref,
                                 tau_load, J, T_s)
    assert np.max(np.abs(tau)) == pytest.approx(tau_max)            # saturates, never beyond
    t = np.arange(n) * T_s
    m, m_wu = step_metrics(t, omega, 0.0, omega_ref), step_metrics(t, omega_wu, 0.0, omega_ref)
    assert m_wu["overshoot"] > 20.0
    assert m["overshoot"] < 0.5 * m_wu["overshoot"]
    assert abs(m["steady_state_error"]) < 1e-6 * omega_ref           # integral action against τ_L
    assert tau[-1] == pytest.approx(tau_load, rel=1e-6)


def test_open_loop_voltage_follows_its_profiles_per_period():
    src = OpenLoopVoltage("ab", Profile.from_points([(0.0, 0.0), (1e-3, 50.0)]),
                          Profile.constant(-20.0))
    np.testing.assert_array_equal(src.step(999_999), [0.0, -20.0])
    np.testing.assert_array_equal(src.step(1_000_000), [50.0, -20.0])
    assert src.frame == "ab"
    with pytest.raises(ValueError):
        OpenLoopVoltage("abc", Profile.constant(0.0), Profile.constant(0.0))
