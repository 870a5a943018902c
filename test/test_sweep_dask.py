"""Issue 14: sweeps and Monte-Carlo studies on the dask.distributed engine.

Every point is the run ``drive-ros run --in-process`` makes of it (bags byte for byte); failing
points are rows with their reason while the others run; a lost worker's task is run again; the
stream of rows resumes; a real ``dask scheduler`` with two ``dask worker`` processes on this host
gives the local cluster's table; the distributions are checked against closed forms and the
summaries against independent computations from the table."""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from conftest import CLI, REPO, SCENARIOS, run_cli
from drive_ros import sweep
from drive_ros.core.scenario import ScenarioError

# 2 grid points x 4 samples; sensor noise, so the run seed of each sample matters
STUDY = ["fig2_8a_pi_nominal", "--grid", "controller.scale.L_d=1,1.3",
         "--sample", "controller.scale.L_q=uniform(0.6,1.6)",
         "--sample", "controller.scale.R_s=normal(1,0.2)", "--samples", "4", "--seed", "11",
         "--set", "duration=0.004", "--set", "sensor.noise_std=0.02"]
KEYS = ["controller.scale.L_d", "controller.scale.L_q", "controller.scale.R_s"]
BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
             "DRIVE_ROS_BLAS_THREADS")


def _table(d: Path) -> list[dict]:
    with open(d / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The study on the embedded local cluster, every bag kept."""
    out = tmp_path_factory.mktemp("local") / "study"
    proc = run_cli("sweep", *STUDY, "--bags", "all", "--jobs", "2", "--out", out)
    return out, proc


# -- the points are the runs of drive-ros run --in-process --------------------------------------

def test_points_are_the_in_process_runs_bag_for_bag(local, tmp_path):
    out, proc = local
    rows = _table(out)
    assert [r["status"] for r in rows] == ["ok"] * 8 and "progress 8/8 points" in proc.stderr
    assert len({r["seed"] for r in rows}) == 4  # a run seed per sample, the same per grid point
    for i in (0, 3, 6):
        r = rows[i]
        sets = [a for k in KEYS for a in ("--set", f"{k}={r[k]}")]
        run_cli("run", "fig2_8a_pi_nominal", "--in-process", "--set", "duration=0.004", "--set",
                "sensor.noise_std=0.02", *sets, "--seed", r["seed"], "--out", tmp_path / f"p{i}")
        point = out / "runs" / f"p{i:05d}"
        for f in ("bag/metadata.yaml", "bag/bag_0.mcap", "bag/scenario.yaml", "scenario.yaml"):
            assert (point / f).read_bytes() == (tmp_path / f"p{i}" / f).read_bytes(), (i, f)
        summary = json.loads((tmp_path / f"p{i}" / "summary.json").read_text())
        for m in ("overshoot", "rise_time", "settling_time", "steady_state_error", "ripple_rms"):
            want = summary["step"][m]
            assert (r[m] == "" if want is None else float(r[m]) == want), (i, m)
        assert float(r["u_applied_max_V"]) == summary["voltage"]["u_applied_max_V"]
    # the noise is drawn from the run seed: two samples of one grid point differ
    a, b = ((out / "runs" / f"p{i:05d}" / "bag" / "bag_0.mcap").read_bytes() for i in (0, 1))
    assert a != b


def test_the_parquet_stream_holds_every_row_of_the_table(local):
    import pyarrow.parquet as pq

    out, _ = local
    stream = sorted(pq.read_table(out / "points.parquet").to_pylist(), key=lambda r: r["point"])
    rows = _table(out)
    assert [r["point"] for r in stream] == list(range(8))
    for s, r in zip(stream, rows):
        for k in [*KEYS, "overshoot", "growth", "ripple_rms"]:
            assert s[k] == float(r[k]), k
        assert s["seed"] == int(r["seed"]) and s["sample"] == int(r["sample"])
        assert s["status"] == r["status"] and s["bag"] == f"runs/p{s['point']:05d}/bag"
        assert s["seconds"] > 0


@pytest.mark.parametrize("n", [1, 2, 3, 10, 64, 1001])
def test_ranks_are_scipys_average_ranks_exactly(n):
    """sweep.ranks against scipy.stats.rankdata (method 'average'), with and without ties,
    ties of 0/1 values (``stable``) included."""
    from scipy.stats import rankdata

    rng = np.random.default_rng(n)
    for x in (rng.standard_normal(n), rng.integers(0, max(2, n // 5), n).astype(float),
              rng.integers(0, 2, n).astype(float), np.zeros(n)):
        got = sweep.ranks(x)
        assert got.dtype == np.float64 and got.tolist() == rankdata(x).tolist()


def test_the_summary_follows_from_the_table(local):
    """Shares, percentiles and rank correlations recomputed from sweep.csv."""
    from scipy.stats import spearmanr

    out, _ = local
    rec = json.loads((out / "study.json").read_text())
    rows = _table(out)
    assert rec["state"] == "complete" and rec["counts"]["ok"] == 8
    for g, group in zip(rec["groups"], (rows[:4], rows[4:])):
        assert g["grid"] == {"controller.scale.L_d": float(group[0]["controller.scale.L_d"])}
        stable = [r["stable"] == "True" for r in group]
        assert g["stable"]["share"] == sum(stable) / 4
        lo, hi = g["stable"]["ci95"]
        assert lo <= g["stable"]["share"] <= hi
        over = [float(r["overshoot"]) for r in group]
        assert g["overshoot"]["p50"] == pytest.approx(float(np.median(over)), rel=1e-12)
        assert g["overshoot"]["p95"] == pytest.approx(float(np.percentile(over, 95)), rel=1e-12)
        for key in ("controller.scale.L_q", "controller.scale.R_s"):
            want = spearmanr([float(r[key]) for r in group], over).statistic
            assert g["sensitivity"][key]["spearman"]["overshoot"] == pytest.approx(want)
    md = (out / "sweep.md").read_text()
    assert "## Outcome distribution" in md and "`controller.scale.L_q`" in md
    assert (out / "sweep.png").stat().st_size > 20_000


def test_a_model_error_in_L_drives_the_overshoot_of_the_PI_loop(tmp_path):
    """Fig. 2.8: the PI's overshoot grows with L̂/L; R̂/R barely matters for the step."""
    out = tmp_path / "mc"
    run_cli("sweep", "fig2_8a_pi_nominal", "--sample", "controller.scale.L_q=uniform(0.5,2)",
            "--sample", "controller.scale.R_s=uniform(0.9,1.1)", "--samples", "10",
            "--set", "duration=0.004", "--jobs", "2", "--out", out, "--format", "csv")
    g = json.loads((out / "study.json").read_text())["groups"][0]["sensitivity"]
    assert g["controller.scale.L_q"]["spearman"]["overshoot"] > 0.9
    assert abs(g["controller.scale.R_s"]["spearman"]["overshoot"]) < 0.9


# -- failures are rows; a lost worker's task runs again ------------------------------------------

FLAKY = """
import os, signal, sys
sys.path.insert(0, {examples!r})
from pi_backemf import PIBackEMF


class Flaky(PIBackEMF):
    def __init__(self, setup, mode="ok", marker="", **kw):
        super().__init__(setup, **kw)
        self.mode, self.marker = mode, marker + "." + mode

    def step(self, p):
        if p.k == 5 and self.mode != "ok":
            if self.mode == "raise":
                raise RuntimeError("flaky by request")
            if self.mode == "die" or not os.path.exists(self.marker):
                with open(self.marker, "a") as f:  # one line per death
                    f.write("died\\n")
                os.kill(os.getpid(), signal.SIGKILL)
        return super().step(p)
"""


def test_failing_points_are_rows_with_their_reason_and_the_others_run(tmp_path):
    plugin = tmp_path / "flaky.py"
    plugin.write_text(FLAKY.format(examples=str(REPO / "examples")))
    marker = tmp_path / "marker"
    out = tmp_path / "sweep"
    proc = run_cli("sweep", REPO / "examples" / "pi_backemf.yaml",
                   "--grid", "controller.custom.params.mode=ok,raise,die_once,die",
                   "--set", f"controller.custom.class={plugin}:Flaky",
                   "--set", f"controller.custom.params.marker={marker}",
                   "--set", "duration=0.007", "--jobs", "2", "--out", out, check=False)
    assert proc.returncode == 1, proc.stderr  # a lost point: the study is incomplete
    rows = {r["controller.custom.params.mode"]: r for r in _table(out)}
    assert rows["ok"]["status"] == "ok"
    assert rows["raise"]["status"] == "fault"
    assert "Flaky" in rows["raise"]["reason"] and "flaky by request" in rows["raise"]["reason"]
    # died once, ran again on a restarted worker: the same run as the point that never died
    assert rows["die_once"]["status"] == "ok"
    assert Path(f"{marker}.die_once").read_text() == "died\n"
    for m in sweep.METRICS:
        assert rows["die_once"][m] == rows["ok"][m], m
    # died every time: reported, after the retries
    from drive_ros.engine import RETRIES

    assert rows["die"]["status"] == "lost" and "worker lost" in rows["die"]["reason"]
    assert Path(f"{marker}.die").read_text().count("died") == RETRIES + 1
    assert "flaky by request" in (out / "sweep.md").read_text()


MC_TRIP = ["--sample", "controller.scale.L_q=normal(1,0.8)",
           "--sample", "protection.i_trip=uniform(1.2,2.4)"]


def _invalid_seed(n: int) -> int:
    """A study seed whose n draws of MC_TRIP include an L̂_q/L_q below the field's minimum
    (1e-3) and valid ones, found from the sampler alone."""
    for seed in range(100):
        st = sweep.Study(SCENARIOS / "fig2_8a_pi_nominal.yaml", [], [],
                         [sweep.parse_sample(MC_TRIP[1]), sweep.parse_sample(MC_TRIP[3])], n,
                         seed)
        values = [st.sample(s)[0][0] for s in range(n)]
        if sum(v < 1e-3 for v in values) == 1:
            return seed
    raise AssertionError("no such seed")


def test_a_drawn_value_out_of_range_is_an_invalid_row_and_a_protection_trip_keeps_its_bag(
        tmp_path):
    from drive_ros.core import scenario
    from drive_ros.core.stepper import SignalCollector, run

    seed = _invalid_seed(6)
    out = tmp_path / "mc"
    proc = run_cli("sweep", "fig2_8a_pi_nominal", *MC_TRIP, "--samples", "6", "--seed", seed,
                   "--set", "duration=0.004", "--bags", "failed", "--jobs", "2", "--out", out,
                   check=False)
    assert proc.returncode == 1  # an invalid point: incomplete
    rows = _table(out)
    statuses = []
    for i, r in enumerate(rows):
        L_q, i_trip = float(r["controller.scale.L_q"]), float(r["protection.i_trip"])
        statuses.append(r["status"])
        if L_q < 1e-3:
            assert r["status"] == "invalid" and r["reason"].startswith("controller.scale.L_q")
            continue
        # the same run without protection, here: its peak phase current decides the trip
        sc = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml",
                           ["duration=0.004", f"controller.scale.L_q={L_q!r}"], int(r["seed"]))
        collect = SignalCollector(sc)
        run(sc, sink=collect)
        abc = collect.signals()["i_s_abc"]
        peak = max(np.max(np.abs(abc[f])) for f in "xyz")
        run_dir = out / "runs" / f"p{i:05d}"
        if peak > i_trip:
            assert r["status"] == "fault" and r["reason"].startswith("overcurrent at t = ")
            summary = json.loads((run_dir / "summary.json").read_text())
            assert summary["fault"]["kind"] == "overcurrent"
            assert summary["fault"]["threshold"] == i_trip
            assert (run_dir / "bag" / "bag_0.mcap").exists()
        else:
            assert r["status"] == "ok" and not run_dir.exists()
    assert sorted(set(statuses)) == ["fault", "invalid", "ok"], statuses


# -- resume ---------------------------------------------------------------------------------------

def _outcomes(d: Path) -> list[dict]:
    return [{k: v for k, v in r.items()} for r in _table(d)]


def test_resume_runs_only_the_points_not_stored(local, tmp_path):
    out = tmp_path / "study"
    run_cli("sweep", *STUDY, "--jobs", "2", "--out", out, "--format", "csv")
    assert _outcomes(out) == _outcomes(local[0])  # no bags: the same numbers
    # a kill after three rows, the fourth cut short
    lines = (out / "points.csv").read_text().splitlines(keepends=True)
    (out / "points.csv").write_text("".join(lines[:4]) + lines[4][:25])
    (out / "sweep.csv").unlink()
    proc = run_cli("sweep", *STUDY, "--jobs", "2", "--out", out, "--format", "csv", "--resume")
    rec = json.loads((out / "study.json").read_text())
    assert rec["resumed_points"] == 3 and rec["points_run"] == 5, proc.stderr
    assert "resuming, 3 points done" in proc.stderr
    assert _outcomes(out) == _outcomes(local[0])
    assert len((out / "points.csv").read_text().splitlines()) == 1 + 8


def test_an_interrupted_sweep_keeps_its_rows_and_resumes(local, tmp_path):
    for attempt in range(3):  # a loaded machine can read the handshake after the last point
        out = tmp_path / f"study{attempt}"
        args = [*CLI, "sweep", *STUDY, "--jobs", "1", "--out", str(out)]
        proc = subprocess.Popen(args, cwd=REPO, stderr=subprocess.PIPE, text=True)
        try:
            for line in proc.stderr:  # the handshake: three points done
                if "progress 3/8" in line:
                    proc.send_signal(signal.SIGINT)
                    break
            rest = proc.stderr.read()
            code = proc.wait(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        if code == 0 and "8 ok" in rest:
            continue  # the study ended before the signal came: nothing to resume, try again
        break
    assert code == 130, rest
    assert "--resume" in rest
    rec = json.loads((out / "study.json").read_text())
    assert rec["state"] == "interrupted" and rec["points_run"] >= 3
    stored = sweep.Store(out, sweep.Study(SCENARIOS / "x.yaml"), "parquet").read()
    assert len(stored) == rec["points_run"]
    run_cli("sweep", *STUDY, "--jobs", "2", "--out", out, "--resume")
    rec = json.loads((out / "study.json").read_text())
    assert rec["resumed_points"] == len(stored) and rec["points_run"] == 8 - len(stored)
    assert _outcomes(out) == _outcomes(local[0])


def test_resume_refuses_another_study_and_a_second_run_needs_resume(local, tmp_path):
    out = tmp_path / "study"
    shutil.copytree(local[0], out)
    before = sorted(p.name for p in out.iterdir())
    changed = [a if a != "11" else "12" for a in STUDY]  # another seed
    proc = run_cli("sweep", *changed, "--out", out, "--resume", check=False)
    assert proc.returncode == 2 and "seed differs" in proc.stderr, proc.stderr
    proc = run_cli("sweep", *STUDY, "--out", out, check=False)
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == before
    # nothing left to run: the tables are written again from the stream
    proc = run_cli("sweep", *STUDY, "--out", out, "--resume")
    assert json.loads((out / "study.json").read_text())["points_run"] == 0
    assert _outcomes(out) == _outcomes(local[0])


# -- a real cluster: dask scheduler and two dask workers on this host -----------------------------

def _wait(what, ready, procs, logs, timeout=180.0):
    """Wait (bounded) until ``ready()``; fail with the logs when a process ended first."""
    deadline = time.monotonic() + timeout
    while not ready():
        dead = [p for p in procs if p.poll() is not None]
        if dead or time.monotonic() > deadline:
            text = "\n".join(f"--- {log}\n{Path(log).read_text()[-2000:]}" for log in logs)
            raise AssertionError(f"{what}: {'a process ended' if dead else 'timed out'}\n{text}")
        time.sleep(0.1)


@contextmanager
def hand_started_cluster(tmp_path, env, tls=(), security=None):
    """``dask scheduler`` and two ``dask worker`` (one with a nanny, one without) on 127.0.0.1,
    with the options ``tls`` (and ``--protocol tls`` then); yields the scheduler's address and
    its workers' info once both are there; always stopped, process group by process group."""
    procs, logs = [], []

    def start(name, *args):
        log = tmp_path / f"{name}.log"
        logs.append(log)
        with open(log, "w") as f:
            procs.append(subprocess.Popen([sys.executable, "-m", "dask", *args], env=env,
                                          cwd=REPO, stdout=f, stderr=subprocess.STDOUT,
                                          start_new_session=True))

    info = tmp_path / "scheduler.json"
    protocol = ["--protocol", "tls"] if tls else []
    try:
        start("scheduler", "scheduler", *protocol, "--host", "127.0.0.1", "--port", "0",
              "--no-dashboard", "--scheduler-file", str(info), *tls)

        def address():
            try:
                return json.loads(info.read_text())["address"]
            except (OSError, ValueError, KeyError):
                return None

        _wait("scheduler", address, procs, logs)
        for name, extra in (("worker-nanny", []), ("worker-plain", ["--no-nanny"])):
            start(name, "worker", address(), "--host", "127.0.0.1", "--nthreads", "1",
                  "--no-dashboard", "--local-directory", str(tmp_path / name), *tls, *extra)
        from distributed import Client

        with Client(address(), security=security, timeout=120, set_as_default=False) as client:
            _wait("two workers", lambda: len(client.nthreads()) == 2, procs, logs)
            workers = client.scheduler_info()["workers"]
        yield address(), workers
    finally:
        _stop_group(procs)


@pytest.fixture
def cluster(tmp_path):
    """A hand-started cluster (:func:`hand_started_cluster`) without any BLAS variable."""
    env = {k: v for k, v in os.environ.items() if k not in BLAS_VARS}
    with hand_started_cluster(tmp_path, env) as (address, _):
        yield address


def _stop_group(procs) -> None:
    """SIGTERM to each process group still running, SIGKILL to one still there 30 s later."""
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _worker_state():
    import sys as _sys

    import threadpoolctl

    return {"blas": sorted({p["num_threads"] for p in threadpoolctl.threadpool_info()
                            if p["user_api"] == "blas"}),
            "drive_ros_imported": "drive_ros.sweep" in _sys.modules, "pid": os.getpid()}


def test_a_real_cluster_gives_the_local_table_with_one_blas_thread_per_worker(local, cluster,
                                                                             tmp_path):
    from distributed import Client

    out = tmp_path / "study"
    proc = run_cli("sweep", *STUDY, "--scheduler", cluster, "--out", out, timeout=600)
    assert f"scheduler {cluster} of 2 workers" in proc.stderr
    assert _outcomes(out) == _outcomes(local[0])
    import cloudpickle

    module = sys.modules[__name__]  # the workers cannot import this test module: send the probe
    cloudpickle.register_pickle_by_value(module)
    try:
        with Client(cluster, timeout=60, set_as_default=False) as client:
            states = client.run(_worker_state)
    finally:
        cloudpickle.unregister_pickle_by_value(module)
    assert len(states) == 2
    for s in states.values():  # drive_ros stays imported; its BLAS pools have one thread
        assert s["blas"] == [1] and s["drive_ros_imported"], states
    # the same address from the environment
    env = {**os.environ, "DRIVE_ROS_SCHEDULER": cluster}
    out2 = tmp_path / "again"
    run_cli("sweep", *STUDY, "--out", out2, "--format", "csv", env=env, timeout=600)
    assert _outcomes(out2) == _outcomes(local[0])


def _worker_origin():
    with open(f"/proc/{os.getppid()}/cmdline", "rb") as f:
        parent = f.read().replace(b"\0", b" ").decode()
    return {**_worker_state(), "parent": parent, "hashseed": os.environ.get("PYTHONHASHSEED")}


def test_embedded_workers_are_forked_from_a_server_that_imported_drive_ros():
    """The embedded cluster's workers come from this process's fork server (``Engine.start``),
    not spawned from it, with the environment a spawned worker gets (dask's PYTHONHASHSEED)
    and drive_ros's one BLAS thread."""
    from drive_ros.engine import Engine

    import cloudpickle

    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)
    try:
        with Engine(2, None, ("drive_ros.sweep",)) as eng:
            states = eng.client.run(_worker_origin)
    finally:
        cloudpickle.unregister_pickle_by_value(module)
    assert len(states) == 2
    for s in states.values():
        assert "multiprocessing.forkserver" in s["parent"], states
        assert s["pid"] != os.getpid() and s["hashseed"] == "6640", states
        assert s["blas"] == [1] and s["drive_ros_imported"], states


_EARLY_SERVER = """
import sys
from multiprocessing import forkserver
from drive_ros import cli
seen = []
ensure = forkserver.ensure_running
forkserver.ensure_running = lambda: (seen.append("distributed" in sys.modules), ensure())[1]
engine = cli._start_engine(1, None, ("drive_ros.sweep",)).ready()
print(seen[0], forkserver._forkserver._forkserver_pid is not None)
engine.close()
"""


def test_the_command_starts_the_fork_server_before_it_imports_dask():
    """The server's imports overlap the command's own import of dask (BENCHMARKS.md, Sweeps):
    when it starts, dask is not in the command's process yet."""
    out = subprocess.run([sys.executable, "-c", _EARLY_SERVER], cwd=REPO, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[0] == "False True", out.stdout


# -- the sampler ----------------------------------------------------------------------------------

def _draws(dist: str, n: int, seed: int = 3) -> list:
    st = sweep.Study(SCENARIOS / "demo.yaml", [], [], [sweep.parse_sample(f"k={dist}")], n, seed)
    return [st.sample(s)[0][0] for s in range(n)]


def _ks(values, cdf) -> float:
    """The Kolmogorov-Smirnov distance of the samples to ``cdf``."""
    x = np.sort(values)
    f = np.array([cdf(v) for v in x])
    n = len(x)
    return float(max(np.max(np.arange(1, n + 1) / n - f), np.max(f - np.arange(n) / n)))


def test_distributions_follow_their_closed_forms():
    n = 4000
    bound = 1.95 / math.sqrt(n)  # the KS distance at significance 0.001
    u = _draws("uniform(0.8,1.2)", n)
    assert all(0.8 < v < 1.2 for v in u)
    assert _ks(u, lambda v: (v - 0.8) / 0.4) < bound
    g = _draws("normal(1,0.1)", n)
    assert _ks(g, statistics.NormalDist(1.0, 0.1).cdf) < bound
    assert statistics.fmean(g) == pytest.approx(1.0, abs=4 * 0.1 / math.sqrt(n))
    c = _draws("choice(a, null, 3)", 3000)
    counts = [c.count(v) for v in ("a", None, 3)]
    assert sum(counts) == 3000
    chi2 = sum((k - 1000) ** 2 / 1000 for k in counts)
    assert chi2 < 13.8  # chi-square, 2 degrees of freedom, significance 0.001
    assert _draws("normal(2,0)", 5) == [2.0] * 5


def test_a_sample_depends_only_on_the_seed_and_its_index():
    a = _draws("uniform(0,1)", 10, seed=5)
    assert _draws("uniform(0,1)", 25, seed=5)[:10] == a
    assert _draws("uniform(0,1)", 10, seed=6) != a
    st = sweep.Study(SCENARIOS / "demo.yaml", ["duration=0.01"], sweep.parse_grid(["a=1,2,3"]),
                     [sweep.parse_sample("b=uniform(0,1)")], 4, 5)
    for i in range(12):
        row, sets, seed = st.point(i)
        assert row["a"] == [1, 2, 3][i // 4] and row["sample"] == i % 4
        assert row["b"] == a[i % 4] and seed == row["seed"] == st.sample(i % 4)[1]
        assert sets == ["duration=0.01", f"a={row['a']}", f"b={json.dumps(row['b'])}"]
    assert 0 <= seed < 2**63


@pytest.mark.parametrize("text, words", [
    ("k=uniform(2,1)", "a < b"), ("k=uniform(1)", "two finite numbers"),
    ("k=normal(1,-1)", "sigma >= 0"), ("k=normal(1,.inf)", "two finite numbers"),
    ("k=choice()", "1 to 1000 values"), ("k=lognormal(1,2)", "uniform(a,b)"),
    ("k=uniform(1,[)", "not valid YAML"),
])
def test_a_bad_distribution_names_its_key(text, words):
    with pytest.raises(ScenarioError, match=r"^k: .*" + words.replace("(", r"\(")
                       .replace(")", r"\)").replace("[", r"\[")):
        sweep.parse_sample(text)


# -- bad arguments: one line, exit 2, nothing written ---------------------------------------------

@pytest.mark.parametrize("args, words", [
    (["--sample", "controller.scale.L_q=uniform(1,2)"], "--samples N go together"),
    (["--samples", "3", "--grid", "controller.scale.L_q=1,2"], "--samples N go together"),
    (["--sample", "controller.scale.L_x=uniform(1,2)", "--samples", "3"],
     "controller.scale.L_x: unknown key"),
    (["--sample", "controller.scale.L_q=uniform(-1,2)", "--samples", "3"],
     "controller.scale.L_q"),
    (["--sample", "controller.scale.L_q=gamma(1,2)", "--samples", "3"], "uniform(a,b)"),
    (["--grid", "controller.scale.L_q=1,2", "--scheduler", "tcp://127.0.0.1:1", "--jobs", "2"],
     "--jobs sizes the local cluster"),
    (["--grid", "controller.scale.L_q=1,2", "--scheduler", "not an address"], "--scheduler"),
    (["--grid", "controller.scale.L_q=1,2", "--resume", "--force"], "--resume"),
    (["--grid", "controller.scale.L_q=1,2", "--bags", "some"], "--bags"),
    (["--sample", "controller.scale.L_q=uniform(1,2)", "--samples", "0"], "--samples must be"),
    (["--sample", "controller.scale.L_q=uniform(1,2)", "--samples", "200000"],
     "--samples must be"),
    ([], "--grid"),
])
def test_bad_sweep_arguments_exit_2_and_write_nothing(args, words, tmp_path):
    out = tmp_path / "out"
    proc = run_cli("sweep", "fig2_8a_pi_nominal", *args, "--out", out, check=False)
    assert proc.returncode == 2, proc.stderr
    assert words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not out.exists()


def test_a_bad_scheduler_variable_is_named(tmp_path):
    env = {**os.environ, "DRIVE_ROS_SCHEDULER": "nowhere"}
    proc = run_cli("sweep", "fig2_8a_pi_nominal", "--grid", "controller.scale.L_q=1,2", "--out",
                   tmp_path / "o", env=env, check=False)
    assert proc.returncode == 2 and "DRIVE_ROS_SCHEDULER" in proc.stderr
    assert not (tmp_path / "o").exists()
