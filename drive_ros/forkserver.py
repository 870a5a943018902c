"""The process an embedded cluster's workers are forked from (``drive-ros sweep`` and ``report``).

Imports only the standard library, so a command starts it before its own imports of dask and
the rest (0.3–0.5 s); the two then import on both cores at once (BENCHMARKS.md, Sweeps).
"""
from __future__ import annotations

import os

# what a nanny sets before it spawns a worker (distributed.yaml, nanny.pre-spawn-environ, and
# nanny.py's PYTHONHASHSEED): a forked worker gets it from the fork server
SPAWN_ENV = {"MALLOC_TRIM_THRESHOLD_": "65536", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
             "OPENBLAS_NUM_THREADS": "1", "PYTHONHASHSEED": "6640"}


def start(modules: tuple[str, ...]) -> None:
    """Start this process's multiprocessing fork server, which an embedded cluster's nannies
    fork their workers from: it imports drive_ros, ``distributed`` and ``modules`` once, on
    another core, while this process goes on with its own imports, so a worker is ready when
    forked (a spawned one imports them itself: about 1 s of CPU per worker, BENCHMARKS.md).
    A server already running is kept.

    The server starts with the environment a spawned worker gets from its nanny (dask's
    ``distributed.nanny.pre-spawn-environ`` defaults and its fixed ``PYTHONHASHSEED``), since a
    forked worker inherits the server's, not the nanny's. Once running it serves every later
    cluster of this process. It listens on a Unix socket in a directory only this user can
    enter (``multiprocessing``'s temporary directory, mode 0700)."""
    from multiprocessing import forkserver

    forkserver.set_forkserver_preload(["drive_ros", "distributed", "distributed.nanny",
                                       *modules])
    saved = dict(os.environ)
    for k, v in SPAWN_ENV.items():  # as the nanny does: a variable already set is kept
        os.environ.setdefault(k, v)
    if os.environ["PYTHONHASHSEED"] == "0":
        os.environ["PYTHONHASHSEED"] = SPAWN_ENV["PYTHONHASHSEED"]
    try:
        forkserver.ensure_running()
    finally:
        os.environ.clear()
        os.environ.update(saved)
