"""Issue 21, item 6: the embedded dask cluster of sweep and report accepts only its own client.

Another process on this host, over plain TCP or over TLS with a certificate of its own, can run
no task on the embedded cluster's scheduler, workers or nannies (test/dask_attack.py tries each);
with the cluster's own key the same attempts run (so the attacks are real). A cluster of
``dask scheduler`` / ``dask worker`` secured with the README's certificate gives the local table
through ``--scheduler tls://``; a tls:// address without the client's files is one line, exit 2."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import psutil
import pytest

from conftest import run_cli
from drive_ros.engine import TLS_ENV, Engine
from test_sweep_dask import BLAS_VARS, _table, hand_started_cluster

ATTACK = Path(__file__).with_name("dask_attack.py")
STUDY = ["fig2_8a_pi_nominal", "--grid", "controller.scale.L_q=1,1.5",
         "--set", "duration=0.004", "--format", "csv"]


def _attack(tmp_path: Path, name: str, pems: dict | None, addresses: list[str]):
    """Run the attacker in its own process: its attempts (JSON lines), the runs it achieved."""
    marker, pem_file = tmp_path / f"{name}.ran", ""
    if pems is not None:
        pem_file = tmp_path / f"{name}.pems.json"
        pem_file.write_text(json.dumps(pems))
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    proc = subprocess.run([sys.executable, ATTACK, marker, pem_file, *addresses], env=env,
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    tries = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(tries) == 2 * len(addresses), proc.stdout
    return tries, marker.read_text().count("ran") if marker.exists() else 0


def _pems(security) -> dict:
    return {"ca": security.tls_ca_file, "cert": security.tls_client_cert,
            "key": security.tls_client_key}


def _listening(pids) -> set[int]:
    ports = set()
    for pid in pids:
        for c in psutil.Process(pid).net_connections(kind="tcp"):
            if c.status == psutil.CONN_LISTEN:
                ports.add(c.laddr.port)
    return ports


def test_the_embedded_cluster_runs_no_task_of_another_process(tmp_path):
    with Engine(2, None, ("drive_ros.sweep",)) as engine:
        scheduler = engine.cluster.scheduler_address
        workers = engine.client.scheduler_info()["workers"]
        servers = [a for w, d in workers.items() for a in (w, d["nanny"])]
        http = [engine.cluster.scheduler.http_server.port,
                *(d["services"]["dashboard"] for d in workers.values())]
        # every port the worker processes listen on is one attacked here; the fork server
        # they come from (Engine.start) listens on none
        pids = sorted(set(engine.client.run(os.getpid).values()))
        forkserver = {psutil.Process(pid).ppid() for pid in pids}
        assert len(pids) == 2 and scheduler.startswith("tls://127.0.0.1:")
        assert len(forkserver) == 1 and forkserver != {os.getpid()}
        ports = {int(a.rsplit(":", 1)[1]) for a in servers} | set(http)
        assert _listening(pids) <= ports and not _listening(forkserver)

        tries, ran = _attack(tmp_path, "foreign", None, [scheduler, *servers])
        assert ran == 0, tries
        for t in tries:
            assert t["error"] is not None and t["result"] == "None", t

        # the same attempts with the cluster's own key run: the attacks are real
        tries, ran = _attack(tmp_path, "own", _pems(engine.cluster.security),
                             [scheduler, *servers])
        assert ran == 1 + len(servers), tries
        assert all(t["error"] for t in tries[0::2])  # plain TCP never reaches a TLS server

        # the HTTP servers (plain HTTP) answer /health and nothing else
        for port in http:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=30) as r:
                assert r.read() == b"ok"
            for path in ("/info/main/workers.html", "/metrics", "/json/identity.json"):
                with pytest.raises(urllib.error.HTTPError) as err:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=30)
                assert err.value.code == 404, (port, path)

        # the key is on no command line, in no environment and in no file of the cluster
        key = engine.cluster.security.tls_client_key.splitlines()[1]
        for pid in [*pids, *forkserver]:
            p = psutil.Process(pid)
            assert key not in " ".join(p.cmdline())
            assert not any(key in v for v in p.environ().values())
        for f in Path(engine._scratch.name).rglob("*"):
            assert not f.is_file() or key.encode() not in f.read_bytes(), f
        # and its own client still runs tasks
        assert sorted(engine.map(abs, [-1, -2, 3])) == [(0, 1), (1, 2), (2, 3)]


def test_an_open_cluster_runs_the_attackers_code(tmp_path):
    """The control: a cluster without TLS (the embedded cluster before issue 21) runs it."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, processes=False, protocol="tcp://", host="127.0.0.1",
                      scheduler_port=0, dashboard_address=None) as cluster:
        worker = next(iter(cluster.scheduler.workers))
        tries, ran = _attack(tmp_path, "open", None, [cluster.scheduler_address, worker])
    assert ran == 2 and [t["error"] is None for t in tries] == [True, False, True, False], tries


def _openssl_certificate(d: Path) -> tuple[Path, Path]:
    """The README's command: one self-signed certificate (its own CA) and its key."""
    cert, key = d / "cert.pem", d / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "365",
                    "-subj", "/CN=drive-ros-dask", "-keyout", key, "-out", cert],
                   check=True, capture_output=True, timeout=120)
    return cert, key


@pytest.fixture
def tls_cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` on 127.0.0.1 with the README's TLS options;
    their address and the certificate files; always stopped, group by group."""
    cert, key = _openssl_certificate(tmp_path)
    tls = ["--tls-ca-file", str(cert), "--tls-cert", str(cert), "--tls-key", str(key)]
    env = {k: v for k, v in os.environ.items() if k not in BLAS_VARS and k not in TLS_ENV}
    from distributed.security import Security

    security = Security(tls_ca_file=str(cert), tls_client_cert=str(cert),
                        tls_client_key=str(key), require_encryption=True)
    with hand_started_cluster(tmp_path, env, tls, security) as (address, workers):
        yield address, cert, key, [a for w, d in workers.items() for a in (w, d.get("nanny"))
                                   if a]


def test_a_tls_cluster_with_the_readme_certificate_gives_the_local_table(tls_cluster, tmp_path):
    address, cert, key, servers = tls_cluster
    assert address.startswith("tls://")
    local = tmp_path / "local"
    run_cli("sweep", *STUDY, "--jobs", "2", "--out", local)
    env = {**os.environ, **dict(zip(TLS_ENV, (str(cert), str(cert), str(key))))}
    out = tmp_path / "tls"
    proc = run_cli("sweep", *STUDY, "--scheduler", address, "--out", out, env=env, timeout=600)
    assert f"scheduler {address} of 2 workers" in proc.stderr
    assert _table(out) == _table(local)
    # without the client's files: one line, exit 2, nothing written
    bare = {k: v for k, v in os.environ.items() if k not in TLS_ENV}
    proc = run_cli("sweep", *STUDY, "--scheduler", address, "--out", tmp_path / "no", env=bare,
                   check=False)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert TLS_ENV[0] in proc.stderr and not (tmp_path / "no").exists()
    # another process without the certificate runs nothing there
    tries, ran = _attack(tmp_path, "foreign", None, [address, *servers])
    assert ran == 0 and all(t["error"] for t in tries), tries


@pytest.mark.parametrize("env, words", [
    ({}, "a tls:// scheduler needs the client's certificate files"),
    ({TLS_ENV[0]: "/nonexistent/ca.pem", TLS_ENV[1]: "/nonexistent/cert.pem"},
     f"{TLS_ENV[0]}: no such file: /nonexistent/ca.pem"),
])
def test_a_tls_scheduler_without_usable_files_is_one_line_exit_2(env, words, tmp_path):
    clean = {k: v for k, v in os.environ.items() if k not in TLS_ENV}
    proc = run_cli("sweep", *STUDY, "--scheduler", "tls://127.0.0.1:1", "--out", tmp_path / "o",
                   env={**clean, **env}, check=False)
    assert proc.returncode == 2 and words in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
