"""Where a one-point sweep's time goes: each step of an embedded TLS cluster's start, the
first tasks and the teardown, timed in order (BENCHMARKS.md, Sweep start-up).

Usage: python tools/bench/sweep_breakdown.py [JOBS]"""

import sys, time

T0 = time.monotonic()


def lap(what, t=[T0]):
    now = time.monotonic()
    print(f"{what:40s} {now - t[0]:7.3f} s  (total {now - T0:6.3f})")
    t[0] = now


def main():
    import drive_ros.sweep as sweep

    lap("import drive_ros.sweep")
    import distributed, dask

    lap("import distributed")
    from drive_ros import engine as E, paths

    lap("import engine")
    sec = E.local_security()
    lap("Security.temporary()")
    study = sweep.Study(
        paths.scenario("demo"), ["duration=0.05"], [("controller.scale.L_q", [1.0])]
    )
    study.check()
    lap("study.check")
    import logging, tempfile
    from distributed import Client, LocalCluster

    tmp = tempfile.mkdtemp()
    jobs = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    with dask.config.set(
        {
            "distributed.scheduler.allowed-failures": 0,
            "distributed.worker.daemon": True,
            "distributed.scheduler.http.routes": E.HTTP_ROUTES,
            "distributed.worker.http.routes": E.HTTP_ROUTES,
        }
    ):
        cl = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address=None,
            protocol="tls://",
            security=sec,
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
            local_directory=tmp,
            silence_logs=logging.CRITICAL,
        )
    lap("LocalCluster (scheduler + nannies + workers)")
    c = Client(cl, set_as_default=False)
    lap("Client")
    c.register_plugin(E._Setup(("drive_ros.sweep",)))
    lap("plugin: worker imports drive_ros.sweep")
    raw = sweep.scenario_mod.parse_yaml(sweep.scenario_mod.read_text(study.path))
    _, sets, seed = study.point(0)
    task = {"raw": raw, "overrides": sets, "seed": seed, "bags": "none"}
    f = c.submit(sweep.run_point, task, pure=False)
    r = f.result()
    lap(f"first task (in worker {r['seconds']:.3f} s)")
    f = c.submit(sweep.run_point, task, pure=False)
    r = f.result()
    lap(f"second task (in worker {r['seconds']:.3f} s)")
    t = time.monotonic()
    sweep.run_point(task)
    lap("same point in this process")
    c.close()
    lap("client.close")
    cl.close()
    lap("cluster.close")


if __name__ == "__main__":
    main()
