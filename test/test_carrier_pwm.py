"""Carrier PWM within a period, ``inverter.modulation: carrier``: the switching pattern against
its definition (volt-seconds, switching vectors, symmetry), the plant through the switching
intervals against a closed form and solve_ivp, the boundary current against the averaged model
within a derived bound, and the option on the bench (determinism, graph = in-process, errors)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drive_ros.core import scenario
from drive_ros.core.bench import PlantStage
from drive_ros.core.inverter import CarrierPWM
from drive_ros.core.mechanics import ImposedSpeed
from drive_ros.core.params import FluxHarmonic, PMSMParams
from drive_ros.core.pmsm import PMSMPlant
from drive_ros.core.profiles import Profile
from drive_ros.core.stepper import SignalCollector, run
from drive_ros.core.transforms import ab_to_dq, dq_to_ab, rot

from conftest import SCENARIOS, run_cli
from test_plant import TOL, ref_ab_rhs

T_S, U_DC = 62.5e-6, 560.0
HARM = (FluxHarmonic(6, 0.0, 0.00133, 0.0), FluxHarmonic(12, 0.0, 0.0001, 0.0))
W2000 = 2000 * 2 * math.pi / 60  # rad/s
VARIANT = SCENARIOS / "fig4_4_conv_2000rpm_harmonics_carrier_pwm.yaml"


def hexagon_points(n=60, seed=3):
    """Random αβ vectors (V) inside the hexagon of U_DC, some on its boundary."""
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(n):
        a = rng.uniform(0, 2 * math.pi)
        r_hex = U_DC / math.sqrt(3) / math.cos(a % (math.pi / 3) - math.pi / 6)
        pts.append(r_hex * min(1.0, rng.uniform(0, 1.2)) * np.array([math.cos(a), math.sin(a)]))
    return pts


@pytest.mark.parametrize("n", [1, 2, 4])
def test_volt_seconds_equal_the_command_with_switching_vectors_only(n):
    """Σ Δt_j u_j = T_s u for every vector of the hexagon (its boundary included); each
    interval's voltage is the zero vector or a hexagon vertex (2/3 u_dc at k·60°); at most 7
    intervals per carrier period, the pattern symmetric about each carrier period's centre."""
    pwm = CarrierPWM(U_DC, T_S / n, T_S)
    for u in hexagon_points():
        times, volts = pwm.intervals(u)
        dt = np.diff(times)
        assert times[0] == 0.0 and times[-1] == T_S and np.all(dt > 0)
        np.testing.assert_allclose(dt @ np.array(volts) / T_S, u, atol=1e-9 * U_DC)
        for v in volts:
            r, a = math.hypot(*v), math.degrees(math.atan2(v[1], v[0]))
            assert r < 1e-9 or (r == pytest.approx(2 / 3 * U_DC)
                                and a / 60 == pytest.approx(round(a / 60), abs=1e-9))
        assert len(volts) <= 6 * n + 1  # 7 per carrier period, the 000 of neighbours merged
        mids = 0.5 * (np.array(times[1:]) + np.array(times[:-1]))
        for j in range(n):  # symmetric: u(c - τ) = u(c + τ) about each centre c
            c = (j + 0.5) * T_S / n
            for tau in np.linspace(0.01, 0.49, 25) * T_S / n:
                ia, ib = np.searchsorted(times, c - tau) - 1, np.searchsorted(times, c + tau) - 1
                assert volts[ia] == pytest.approx(volts[ib], abs=1e-9), (u, tau)
        assert len(mids) == len(volts)


def test_double_update_periods_mirror_each_other_about_the_sample():
    """T_sw = 2 T_s: each period is one carrier slope with the command's volt-seconds; period
    k+1 is period k mirrored about t_k+1 (falling, then rising slope), at most 4 intervals, and
    each sample t_k sits inside a zero vector (000 at a peak, 111 at a valley)."""
    pwm = CarrierPWM(U_DC, 2 * T_S, T_S)
    for u in hexagon_points(30):
        u = 0.95 * u  # strictly inside: every zero vector has a duration
        (t0, v0), (t1, v1) = pwm.intervals(u, 0), pwm.intervals(u, 1)
        for t, v in ((t0, v0), (t1, v1)):
            np.testing.assert_allclose(np.diff(t) @ np.array(v) / T_S, u, atol=1e-9 * U_DC)
            assert len(v) <= 4 and max(abs(x) for x in v[0] + v[-1]) < 1e-9
        np.testing.assert_allclose(T_S - np.array(t0[::-1]), t1, atol=1e-18)
        assert v1 == v0[::-1]
        assert pwm.intervals(u, 2) == (t0, v0)


def test_duties_reach_the_hexagon_and_reject_beyond():
    pwm = CarrierPWM(U_DC, T_S, T_S)
    # on the inscribed circle (u_dc/sqrt(3)) along a hexagon edge normal: two legs at 0 and 1
    d = pwm.duties([U_DC / math.sqrt(3) * math.cos(math.pi / 6),
                    U_DC / math.sqrt(3) * math.sin(math.pi / 6)])
    assert min(d) == pytest.approx(0.0, abs=1e-12) and max(d) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="u_ab"):
        pwm.duties([0.7 * U_DC, 0.0])  # beyond the vertex 2/3 u_dc
    for T_sw in (0.4 * T_S, 1.5 * T_S, 3 * T_S):
        with pytest.raises(ValueError, match="T_sw"):
            CarrierPWM(U_DC, T_sw, T_S)


def test_standstill_current_rises_by_u_delta_t_over_l_in_each_interval():
    """Closed form: at standstill with L_d = L_q = L and R_s -> 0 the stationary-frame current
    changes by u_j Δt_j / L in interval j (no back-EMF at zero speed)."""
    L = 6e-3
    p = PMSMParams(R_s=1e-9, L_d=L, L_q=L)
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(0.0)), i_dq0=(0.5, -1.0))
    pwm = CarrierPWM(U_DC, T_S, T_S)
    u = np.array([120.0, -45.0])
    times, volts = pwm.intervals(u)
    path = [np.array([0.5, -1.0])]
    for dt, v in zip(np.diff(times), volts):
        path.append(path[-1] + np.array(v) * dt / L)
    pp = plant.step_switched(times, volts)
    np.testing.assert_allclose(plant.i_dq, path[-1], atol=1e-9)
    np.testing.assert_allclose(plant.i_dq, [0.5, -1.0] + u * T_S / L, atol=1e-9)  # volt-seconds
    q = [x[1] for x in path]
    assert pp[1] == pytest.approx(max(q) - min(q), abs=1e-9)
    assert pp[1] > 0.3  # hundreds of V over µs into 6 mH: a ripple of tenths of an A


def _reference_path(p, omega_m, times, volts, i0, th0=0.0):
    """solve_ivp of (2.6) with harmonics through the piecewise αβ voltage: dq current at the
    interval ends."""
    w = p.n_p * omega_m
    theta = lambda t: th0 + w * t  # noqa: E731
    i_ab, out = dq_to_ab(np.array(i0), th0), []
    for ta, tb, v in zip(times, times[1:], volts):
        sol = solve_ivp(ref_ab_rhs(p, lambda t, v=v: np.array(v), w, theta), (ta, tb), i_ab, **TOL)
        i_ab = sol.y[:, -1]
        out.append(ab_to_dq(i_ab, theta(tb)))
    return out


@pytest.mark.parametrize("omega_m", [0.0, W2000], ids=["standstill", "2000rpm"])
def test_exact_switched_step_matches_solve_ivp_through_the_intervals(omega_m):
    p = PMSMParams(harmonics=HARM)
    plant = PMSMPlant(p, T_S, ImposedSpeed(Profile.constant(omega_m)), i_dq0=(0.2, 1.5))
    pwm = CarrierPWM(U_DC, T_S, T_S)
    u = rot(0.4) @ np.array([30.0, p.n_p * omega_m * p.psi_pm + 15.0])
    times, volts = pwm.intervals(u)
    ref = _reference_path(p, omega_m, times, volts, (0.2, 1.5))
    pp = plant.step_switched(times, volts)
    np.testing.assert_allclose(plant.i_dq, ref[-1], atol=1e-9)
    q = [0.2] + [x[1] for x in ref]
    assert pp[1] == pytest.approx(max(q[1:] + [1.5]) - min(q[1:] + [1.5]), abs=1e-8)
    assert plant.theta_m == pytest.approx(omega_m * T_S, abs=1e-15)


def test_rk4_switched_step_matches_solve_ivp_on_a_speed_ramp():
    """Speed ramp inside the period (RK4 path, split at the switching instants and at the
    ramp's breakpoint): the current after 8 periods against solve_ivp of (2.8)/(2.9)."""
    p = PMSMParams()
    prof = Profile.from_points([(0.0, 100.0), (2.0e-4, 100.0), (4.0e-4, 180.0)], "linear")
    plant = PMSMPlant(p, T_S, ImposedSpeed(prof))
    pwm = CarrierPWM(U_DC, T_S / 2, T_S)
    omega = lambda t: 100.0 + 80.0 * min(max(t - 2e-4, 0.0), 2e-4) / 2e-4  # noqa: E731
    theta = lambda t: p.n_p * (100.0 * t + 80.0 * (min(max(t - 2e-4, 0.0), 2e-4) ** 2 / 4e-4  # noqa: E731
                                                   + max(t - 4e-4, 0.0)))

    def f(t, i, v):
        w = p.n_p * omega(t)
        u_d, u_q = rot(-theta(t)) @ v
        return [(u_d - p.R_s * i[0] + w * p.L_q * i[1]) / p.L_d,
                (u_q - p.R_s * i[1] - w * (p.L_d * i[0] + p.psi_pm)) / p.L_q]

    i = np.zeros(2)
    for k in range(8):
        t0 = k * T_S
        u = rot(theta(t0) + 0.3) @ np.array([20.0, p.n_p * omega(t0) * p.psi_pm])
        times, volts = pwm.intervals(u)
        cuts = sorted({t0 + t for t in times} | ({2e-4, 4e-4} & {t for t in (2e-4, 4e-4)
                                                               if t0 < t < t0 + T_S}))
        for ta, tb in zip(cuts, cuts[1:]):
            j = np.searchsorted(times, 0.5 * (ta + tb) - t0) - 1
            i = solve_ivp(f, (ta, tb), i, args=(np.array(volts[j]),), **TOL).y[:, -1]
        pp = plant.step_switched(times, volts)
        assert math.isfinite(pp[1]) and pp[1] > 0
    np.testing.assert_allclose(plant.i_dq, i, atol=1e-7)
    assert np.max(np.abs(i)) > 0.1


@pytest.mark.parametrize("omega_m", [0.0, W2000], ids=["standstill", "2000rpm"])
def test_boundary_current_equals_the_averaged_model_within_the_second_order_bound(omega_m):
    """From the same state, one period switched vs averaged (same volt-seconds): the current
    difference is δi(T) = ∫ K(τ) δu(τ) dτ with K(τ) = e^{M(T-τ)} L⁻¹ rot(-θ(τ)) and δu the
    switching minus the mean voltage. δu has zero mean and is even about T/2, so the zeroth and
    first-order terms of K about T/2 drop out and |δi| <= ½ max|K''| ∫(τ - T/2)² |δu| dτ with
    |K''| <= e^{|M|T} (|M| + ω_el)² / min(L_d, L_q). The bound holds, and is not vacuous: the
    first-order term alone (what an asymmetric pattern gives) would be far larger."""
    p = PMSMParams(harmonics=HARM)
    w = p.n_p * omega_m
    M = np.array([[-p.R_s / p.L_d, w * p.L_q / p.L_d], [-w * p.L_d / p.L_q, -p.R_s / p.L_q]])
    m = np.linalg.norm(M, 2)
    pwm = CarrierPWM(U_DC, T_S, T_S)
    worst = 0.0
    for u_dq in ([10.0, w * p.psi_pm + 20.0], [-80.0, 40.0 + w * p.psi_pm]):
        mech = ImposedSpeed(Profile.constant(omega_m))
        a = PMSMPlant(p, T_S, mech, i_dq0=(0.3, 2.0), theta_m0=0.1)
        b = PMSMPlant(p, T_S, mech, i_dq0=(0.3, 2.0), theta_m0=0.1)
        u = rot(p.n_p * 0.1) @ np.array(u_dq)
        times, volts = pwm.intervals(u)
        a.step(u)
        b.step_switched(times, volts)
        d = np.array(volts) - u
        moment = sum(np.linalg.norm(dv) * ((tb - T_S / 2) ** 3 - (ta - T_S / 2) ** 3) / 3
                     for ta, tb, dv in zip(times, times[1:], d))
        bound = 0.5 * math.exp(m * T_S) * (m + w) ** 2 / min(p.L_d, p.L_q) * moment
        first = (m + w) / min(p.L_d, p.L_q) * sum(
            np.linalg.norm(dv) * abs((tb - T_S / 2) ** 2 - (ta - T_S / 2) ** 2) / 2
            for ta, tb, dv in zip(times, times[1:], d))
        diff = float(np.max(np.abs(a.i_dq - b.i_dq)))
        assert diff <= bound
        assert bound < 0.2 * first
        worst = max(worst, diff)
    assert bound < 2e-3  # 2000 rpm: well below the ripple of tens of mA


def _load(*sets, path=VARIANT):
    return scenario.load(path, ["duration=0.004", *sets])


def _signals(sc):
    col = SignalCollector(sc)
    run(sc, sink=col)
    return col.signals()


def test_option_on_bench_changes_the_run_and_is_deterministic():
    sc = _load()
    a, b = _signals(sc), _signals(sc)
    for topic in a:
        for field in a[topic]:
            assert np.array_equal(a[topic][field], b[topic][field]), (topic, field)
    base = _signals(_load(path=SCENARIOS / "fig4_4_conv_2000rpm_harmonics.yaml"))
    assert "i_s_dq_ripple" in a and "i_s_dq_ripple" not in base
    assert not np.array_equal(a["i_s_dq"]["y"], base["i_s_dq"]["y"])
    # the applied (period-mean) voltage is the held command: volt-seconds on the bench
    np.testing.assert_array_equal(a["u_s_ab_applied"]["x"][1:], a["u_s_ab_cmd"]["x"][:-1])
    rip = a["i_s_dq_ripple"]
    assert rip["y"][0] == 0.0 and np.all(rip["y"][1:] > 0.01)  # tens of mA p-p within a period


def test_averaged_with_the_new_fields_is_bit_identical_to_the_base():
    base = SCENARIOS / "fig4_4_conv_2000rpm_harmonics.yaml"
    a = _signals(_load(path=base))
    b = _signals(_load("inverter.u_dc=560", "inverter.modulation=averaged",
                       "inverter.switching_period=3.125e-5", path=base))
    assert PlantStage(_load(path=base)).pwm is None
    assert a.keys() == b.keys()
    for topic in a:
        for field in a[topic]:
            assert np.array_equal(a[topic][field], b[topic][field]), (topic, field)


def test_graph_run_equals_in_process_with_carrier_pwm(tmp_path):
    for name, extra in (("mp", []), ("ip", ["--in-process"])):
        run_cli("run", VARIANT, "--out", tmp_path / name, "--set", "duration=0.003", *extra)
    assert (tmp_path / "mp" / "bag" / "bag_0.mcap").read_bytes() == \
        (tmp_path / "ip" / "bag" / "bag_0.mcap").read_bytes()


@pytest.mark.parametrize("sets, field", [
    (["inverter.u_dc=null"], "inverter.u_dc"),
    (["inverter.u_max=330"], "inverter.u_max"),
    (["inverter.switching_period=2.5e-5"], "inverter.switching_period"),
    (["inverter.switching_period=1.875e-4"], "inverter.switching_period"),
    (["inverter.dead_time=2e-6"], "inverter.dead_time"),
    (["inverter.hold=dq"], "inverter.hold"),
    (["inverter.modulation=sinus"], "inverter.modulation"),
    (["machine.type=synrm"], "inverter.modulation"),
])
def test_bad_carrier_input_names_the_field(sets, field):
    with pytest.raises(scenario.ScenarioError, match=rf"^{field.replace('.', '[.]')}:"):
        _load(*sets)


def test_fcs_rejects_carrier_and_cli_exits_2(tmp_path):
    with pytest.raises(scenario.ScenarioError, match=r"^inverter\.modulation: carrier does not "
                                                     r"apply to controller\.type fcs"):
        scenario.load(SCENARIOS / "figE_2_fcs_runup_24A_q0_2.yaml", ["inverter.modulation=carrier"])
    proc = run_cli("run", VARIANT, "--out", tmp_path / "o", "--set", "inverter.u_dc=300",
                   check=False)
    assert proc.returncode == 2 and "inverter.u_max" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()


def test_safe_state_with_carrier_pwm_applies_the_zero_vector():
    """An overcurrent trip: from the fault on the inverter applies the zero vector (short
    circuit) for whole periods; the current decays as under the averaged model's zero voltage."""
    sigs = [_signals(_load("protection.i_trip=1.0", *extra)) for extra in
            ([], ["inverter.modulation=averaged"])]
    for s in sigs:
        assert len(s["fault"]["x"]) == 1
    t_f = sigs[0]["fault"]["t"][0]
    a, b = (s["i_s_dq"] for s in sigs)
    after = a["t"] > t_f
    assert np.all(sigs[0]["u_s_ab_applied"]["x"][a["t"] >= t_f] == 0.0)
    # zero-vector periods: the boundary currents follow the averaged model's (same start state
    # up to the sub-mA switching difference)
    np.testing.assert_allclose(a["y"][after][-1], b["y"][b["t"] > t_f][-1], atol=5e-3)
    assert np.all(np.isfinite(sigs[0]["i_s_dq_ripple"]["y"]))
