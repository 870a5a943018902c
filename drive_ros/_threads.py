"""One BLAS/OpenMP thread per process, unless the user asks otherwise.

numpy and scipy link a multi-threaded OpenBLAS. On the bench's per-period work (a 6 × 6 QP, 2 × 2
products) its worker threads only spin and wait for a core: on a loaded 2-core machine a
controller step that takes 0.2 ms with one thread took 1–12 ms at the 99th percentile with the
default pool (BENCHMARKS.md). Every process of the bench imports the ``drive_ros`` package first
(the nodes, the CLI with its in-process runs, the sweep and report workers, the benchmark), and
``drive_ros/__init__.py`` imports this module first, so the limit is set in this one place:

- numpy not imported yet: ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` and ``MKL_NUM_THREADS``
  are set with ``setdefault``; the libraries read them when they load, and child processes
  inherit them;
- numpy already imported (an API user who imported it before ``drive_ros``, a dask worker): the
  loaded pools are limited with threadpoolctl (a warning, and no limit, if it is not installed),
  and the variables are set too, for a BLAS loaded later (scipy's own OpenBLAS).

The thread count is 1, or ``DRIVE_ROS_BLAS_THREADS`` (an integer >= 1). A variable the user set
is kept: an ``OPENBLAS_NUM_THREADS`` (or ``MKL_NUM_THREADS``) of the user's leaves the BLAS pools
alone, an ``OMP_NUM_THREADS`` the OpenMP pools.
"""
from __future__ import annotations

import os
import sys
import warnings

ENV = "DRIVE_ROS_BLAS_THREADS"
POOL_VARS = {"blas": ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "openmp": ("OMP_NUM_THREADS",)}


def thread_count(env=os.environ) -> int:
    """The pool size: ``DRIVE_ROS_BLAS_THREADS`` or 1; ValueError naming the variable if bad."""
    raw = env.get(ENV, "").strip()
    if not raw:
        return 1
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{ENV}: expected an integer >= 1, got {raw!r}")
    return n


def limit_threads() -> None:
    """Apply the limit to this process (module docstring)."""
    n = thread_count()
    users = {api: any(name in os.environ for name in names) for api, names in POOL_VARS.items()}
    for names in POOL_VARS.values():
        for name in names:
            os.environ.setdefault(name, str(n))  # read by each library when it loads
    if "numpy" not in sys.modules:
        return
    try:
        import threadpoolctl
    except ImportError:  # requirements.txt has it; a ROS distro install may not
        warnings.warn("drive_ros: numpy was imported before drive_ros and threadpoolctl is not "
                      "installed; the BLAS/OpenMP pools keep their thread count", stacklevel=3)
        return
    for api, user in users.items():
        if not user:
            threadpoolctl.threadpool_limits(n, user_api=api)


try:
    limit_threads()
except ValueError as exc:  # a user error: one line and exit code 2, like a bad scenario field
    print(f"drive-ros: {exc}", file=sys.stderr)
    raise SystemExit(2) from None
