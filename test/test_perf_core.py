"""Issue 12 (performance): one BLAS thread in every process of the bench, and the closed-form
discretizations that replaced the per-period matrix exponentials, against scipy's expm."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import expm

from conftest import REPO, SCENARIOS, run_cli
from drive_ros.core.efficiency import EfficiencyOptimizer
from drive_ros.core.control.fcs import T_S as T_FCS, U_DC, FCSController
from drive_ros.core.im import TABLE_B2
from drive_ros.core.mpc import MPCProblem
from drive_ros.core.params import PMSMParams
from drive_ros.core.pmsm_saturated import MT4_0530
from drive_ros.core.zoh import rl_step, rotating_input

# A sitecustomize (imported by every Python process before its main module) that writes, at exit,
# the thread pools the process had: so the real node processes, the CLI and the sweep workers
# report themselves, without any hook in the code under test. threadpoolctl does not import numpy.
# A sweep worker is forked from the engine's fork server and ends with os._exit (no atexit): it
# reports right after its fork, with the pools it inherited from the server and keeps.
SITECUSTOMIZE = """
import atexit, json, os, sys

def _report():
    import threadpoolctl
    path = os.path.join({out!r}, "%d.json" % os.getpid())
    with open(path, "w") as f:
        json.dump({{"argv": sys.orig_argv, "numpy": "numpy" in sys.modules,
                   "pools": threadpoolctl.threadpool_info()}}, f)

atexit.register(_report)
os.register_at_fork(after_in_child=_report)
"""


def _pool_env(tmp_path, **extra):
    hook, out = tmp_path / "hook", tmp_path / "pools"
    hook.mkdir()
    out.mkdir()
    (hook / "sitecustomize.py").write_text(SITECUSTOMIZE.format(out=str(out)))
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                        "DRIVE_ROS_BLAS_THREADS")}
    env["PYTHONPATH"] = os.pathsep.join([str(hook), str(REPO), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env, out


def _reports(out):
    return [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]


def _blas_threads(report):
    return sorted({p["num_threads"] for p in report["pools"] if p["user_api"] == "blas"})


def _numpy_reports(out):
    """Reports of the processes that loaded numpy (and so a BLAS); each must have a pool."""
    reps = [r for r in _reports(out) if r["numpy"]]
    for r in reps:
        assert any(p["user_api"] == "blas" for p in r["pools"]), r["argv"]
    return reps


def test_graph_nodes_have_one_blas_thread(tmp_path):
    env, out = _pool_env(tmp_path)
    run_cli("run", SCENARIOS / "demo.yaml", "--out", tmp_path / "run", "--set", "duration=0.001",
            env=env)
    reps = _numpy_reports(out)
    nodes = [r for r in reps if any("drive_ros.nodes." in a or "drive_ros/nodes/" in a
                                    for a in r["argv"])]
    # plant, current sensor, controller, recorder (demo: no speed PI)
    assert len(nodes) >= 4, [r["argv"] for r in reps]
    assert all(_blas_threads(r) == [1] for r in reps), [(r["argv"], r["pools"]) for r in reps]


def test_in_process_run_and_sweep_workers_have_one_blas_thread(tmp_path):
    env, out = _pool_env(tmp_path)
    run_cli("run", SCENARIOS / "demo.yaml", "--out", tmp_path / "run", "--set", "duration=0.001",
            "--in-process", env=env)
    run_cli("sweep", SCENARIOS / "demo.yaml", "--grid", "controller.scale.L_q=1,2", "--set",
            "duration=0.001", "--jobs", "2", "--out", tmp_path / "sweep", env=env)
    reps = _numpy_reports(out)
    workers = [r for r in reps if "multiprocessing.forkserver" in " ".join(r["argv"])]
    assert len(reps) >= 3 and len(workers) >= 2, [r["argv"] for r in reps]
    assert all(_blas_threads(r) == [1] for r in reps), [(r["argv"], r["pools"]) for r in reps]


def _api_pools(env, code):
    proc = subprocess.run([sys.executable, "-c", code + "\nimport threadpoolctl, json\n"
                           "print(json.dumps(threadpoolctl.threadpool_info()))"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return sorted({p["num_threads"] for p in json.loads(proc.stdout) if p["user_api"] == "blas"})


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="OpenBLAS uses at most one thread per core")
def test_numpy_imported_first_is_limited_and_the_users_choice_is_kept(tmp_path):
    env, _ = _pool_env(tmp_path)
    plain = "import numpy, scipy.linalg"
    assert _api_pools(env, plain) != [1]            # what the limit is for (default: all cores)
    assert _api_pools(env, plain + "\nimport drive_ros") == [1]          # threadpoolctl path
    assert _api_pools(env, "import drive_ros\n" + plain) == [1]          # environment path
    for var in ("OPENBLAS_NUM_THREADS", "DRIVE_ROS_BLAS_THREADS"):
        user = {**env, var: "2"}
        assert _api_pools(user, plain + "\nimport drive_ros") == [2]
        assert _api_pools(user, "import drive_ros\n" + plain) == [2]


def test_without_threadpoolctl_numpy_first_warns_and_keeps_the_pool(tmp_path):
    env, _ = _pool_env(tmp_path)
    code = ("import sys; sys.modules['threadpoolctl'] = None  # not installed\n"
            "import numpy, warnings\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    import drive_ros\n"
            "print(len(w), w[0].message if w else '')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("1 drive_ros: numpy was imported before drive_ros"), proc.stdout


def test_bad_thread_count_is_a_one_line_error(tmp_path):
    env, _ = _pool_env(tmp_path, DRIVE_ROS_BLAS_THREADS="zero")
    proc = run_cli("list", env=env, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("drive-ros: DRIVE_ROS_BLAS_THREADS: expected an integer >= 1, "
                                   "got 'zero'")


# --- closed-form discretizations (drive_ros.core.zoh) against scipy's expm -----------------------

# (R, L_d, L_q): Table B.1, the FCS machine (L_d < L_q), a SynRM-like one (L_d > L_q, slow),
# R = 0 with equal and unequal inductances
MACHINES = [(0.92, 7.2e-3, 7.2e-3), (2.2, 10e-3, 14e-3), (0.5, 0.35, 0.28), (0.0, 7e-3, 7e-3),
            (0.0, 7e-3, 9e-3)]
# electrical speeds: 0 (Table B.1: N² = 0 exactly), below and above |R(1/L_q - 1/L_d)/2| (the FCS
# machine: 31.4 rad/s, where N² changes sign), both directions, beyond rated
SPEEDS = [0.0, 1e-9, 3.0, 31.4, 31.5, 300.0, -942.0, 2000.0, -5000.0]
PERIODS = [30.769e-6, 62.5e-6, 125e-6, 2e-3]


def _system(R, L_d, L_q, w):
    return np.array([[-R / L_d, w * L_q / L_d], [-w * L_d / L_q, -R / L_q]])


def _expm_step(R, L_d, L_q, w, h, i0, g):
    """i(h) from expm of the augmented system [[A, g], [0, 0]] (the former MPC prediction)."""
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = _system(R, L_d, L_q, w), g
    E = expm(M * h)
    return E[:2, :2] @ i0 + E[:2, 2]


def test_rl_step_predicts_the_current_of_the_exact_zoh():
    rng = np.random.default_rng(12)
    worst = 0.0
    for R, L_d, L_q in MACHINES:
        for w in SPEEDS:
            for h in PERIODS:
                phi, gam = rl_step(R, L_d, L_q, w, h)
                for _ in range(5):
                    i0 = rng.uniform(-10, 10, 2)
                    g = rng.uniform(-400, 400, 2) / np.array([L_d, L_q])    # (u - û - e)/L
                    ref = _expm_step(R, L_d, L_q, w, h, i0, g)
                    got = np.reshape(phi, (2, 2)) @ i0 + np.reshape(gam, (2, 2)) @ g
                    worst = max(worst, np.linalg.norm(got - ref) / np.linalg.norm(ref))
    print(f"rl_step: largest relative current error {worst:.1e}")
    assert worst <= 1e-9


def test_rl_step_small_argument_branch_and_symmetry():
    # R = ω = 0: Γ = h I exactly; a tiny ‖A h‖ (1e-12) takes the series branch, just above it the
    # division by det A: both agree with expm
    assert rl_step(0.0, 7e-3, 7e-3, 0.0, 1e-4) == ((1.0, 0.0, 0.0, 1.0), (1e-4, 0.0, 0.0, 1e-4))
    for w in (1e-8, 1e-6, 1e-3):
        phi, gam = rl_step(0.0, 7e-3, 9e-3, w, 1e-4)
        M = np.zeros((4, 4))
        M[:2, :2], M[:2, 2:] = _system(0.0, 7e-3, 9e-3, w), np.eye(2)
        ref = expm(M * 1e-4)[:2, 2:]
        np.testing.assert_allclose(np.reshape(gam, (2, 2)), ref, rtol=0, atol=1e-13 * 1e-4)
    # reversing the speed transposes the rotation: Φ(-ω) = Φ(ω) with the off-diagonals swapped
    # for L_d = L_q
    a, _ = rl_step(0.92, 7.2e-3, 7.2e-3, 800.0, 62.5e-6)
    b, _ = rl_step(0.92, 7.2e-3, 7.2e-3, -800.0, 62.5e-6)
    assert a[0] == b[0] and a[1] == -b[1] and a[2] == -b[2]


@pytest.mark.parametrize("R", [40.0, 1e3, 1e6])
def test_stiff_discretization_neither_overflows_nor_cancels(R):
    """‖A‖h from about 1 to 1e8 (a controller model with R_s = 1e6 Ω, say): cosh and sinh alone
    overflow there and e^(mh) C - 1 cancels; Φ, Γ and the held-vector map X still equal expm."""
    L_d, L_q, h = 4.8e-3, 7.2e-3, 30.769e-6
    for w in (0.0, 100.0, 3e4):
        A = np.zeros((6, 6))
        A[:2, :2], A[:2, 2:4], A[:2, 4:] = _system(R, L_d, L_q, w), np.eye(2), np.diag(
            [1 / L_d, 1 / L_q])
        A[4, 5], A[5, 4] = w, -w
        E = expm(A * h)
        phi, gam = rl_step(R, L_d, L_q, w, h)
        _, X, _ = rotating_input(R, L_d, L_q, w, h)
        for got, ref in ((phi, E[:2, :2]), (gam, E[:2, 2:4]), (X, E[:2, 4:])):
            np.testing.assert_allclose(np.reshape(got, (2, 2)), ref, rtol=0,
                                       atol=1e-12 * np.abs(ref).max())


def test_mpc_prediction_is_the_exact_discretization_of_its_model():
    """MPCProblem.predict (2.29) in closed form vs expm of the controller model (5.7)/(5.8)."""
    rng = np.random.default_rng(5)
    for p in (PMSMParams(), PMSMParams(L_q=14.4e-3, R_s=2.0)):      # nominal, and a wrong copy
        pr = MPCProblem(p, 125e-6, u_max=560.0)
        for k in range(300):
            # speed and period change from call to call, or repeat: the one-entry cache of
            # (Φ, Γ) must never serve another speed or period
            w_m = 0.0 if k % 5 == 0 else rng.uniform(-3500, 3500) * 2 * math.pi / 60
            h = (125e-6, 62.5e-6)[k % 3 == 0]
            for w_m in (w_m, w_m, w_m + 1.0):
                i0, u = rng.uniform(-8, 8, 2), rng.uniform(-300, 300, 2)
                ud = rng.uniform(-30, 30, 2)
                w = p.n_p * w_m
                g = (u - ud - (0.0, w * p.psi_pm)) / (p.L_d, p.L_q)
                ref = _expm_step(p.R_s, p.L_d, p.L_q, w, h, i0, g)
                got = np.array(pr.predict(i0, u, w_m, dt=h, u_dist=ud))
                assert np.linalg.norm(got - ref) <= 1e-9 * np.linalg.norm(ref)


def test_fcs_model_is_the_exact_discretization_with_a_rotating_held_vector():
    """FCSController's one-period map (rotating_input) vs expm of the 5-state augmented system
    (i_dq, dq image of the held αβ vector, constant back-EMF)."""
    rng = np.random.default_rng(7)
    for p in (MT4_0530, PMSMParams()):
        ctrl = FCSController(p, T_FCS, U_DC)
        for w in [*SPEEDS, *rng.uniform(-3000, 3000, 20)]:
            A = np.zeros((5, 5))
            A[:2, :2] = _system(p.R_s, p.L_d, p.L_q, w)
            A[0, 2], A[1, 3], A[1, 4] = 1 / p.L_d, 1 / p.L_q, -w * p.psi_pm / p.L_q
            A[2, 3], A[3, 2] = w, -w
            ref = expm(A * T_FCS)[:2]
            got = ctrl.model(w)
            for _ in range(5):
                z = np.r_[rng.uniform(-20, 20, 2), rng.uniform(-370, 370, 2), 1.0]
                assert np.linalg.norm(got @ z - ref @ z) <= 1e-9 * np.linalg.norm(ref @ z)
    with pytest.raises(ValueError, match="R"):
        rotating_input(0.0, 1e-2, 1e-2, 100.0, 1e-4)


def test_optimizer_speed_cache_gives_the_fresh_optimizers_numbers():
    """EfficiencyOptimizer keeps k1..k4, ψ_max and t_s for the last speed: stepping through
    changing and repeated speeds gives exactly what a fresh optimizer gives for each step."""
    rng = np.random.default_rng(3)
    kept = EfficiencyOptimizer(TABLE_B2, mode="dynamic")
    speeds = [0.0, 150.0, 150.0, 0.0, 300.0, 297.0, 0.0]
    for _ in range(5):
        for w in speeds:
            args = (rng.uniform(0.2, 0.9), rng.uniform(-7.4, 7.4), w)
            m0 = rng.uniform(-7.4, 7.4)
            a = kept.step(*args, tau_now=m0)
            b = EfficiencyOptimizer(TABLE_B2, mode="dynamic").step(*args, tau_now=m0)
            assert a[:2] == b[:2] and a[2] == b[2]
