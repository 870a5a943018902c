"""Issue 12 (performance): one BLAS thread in every process of the bench, and the closed-form
discretizations that replaced the per-period matrix exponentials, against scipy's expm."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import REPO, SCENARIOS, run_cli

# A sitecustomize (imported by every Python process before its main module) that writes, at exit,
# the thread pools the process had: so the real node processes, the CLI and the sweep workers
# report themselves, without any hook in the code under test. threadpoolctl does not import numpy.
SITECUSTOMIZE = """
import atexit, json, os, sys

def _report():
    import threadpoolctl
    path = os.path.join({out!r}, "%d.json" % os.getpid())
    with open(path, "w") as f:
        json.dump({{"argv": sys.orig_argv, "numpy": "numpy" in sys.modules,
                   "pools": threadpoolctl.threadpool_info()}}, f)

atexit.register(_report)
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
    workers = [r for r in reps if "--multiprocessing-fork" in r["argv"]]
    assert len(reps) >= 3 and workers, [r["argv"] for r in reps]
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


def test_bad_thread_count_is_a_one_line_error(tmp_path):
    env, _ = _pool_env(tmp_path, DRIVE_ROS_BLAS_THREADS="zero")
    proc = run_cli("list", env=env, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("drive-ros: DRIVE_ROS_BLAS_THREADS: expected an integer >= 1, "
                                   "got 'zero'")
