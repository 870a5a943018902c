"""The engine of ``drive-ros sweep`` and ``drive-ros report``: runs on a dask.distributed cluster.

By default the cluster is embedded: a ``LocalCluster`` on 127.0.0.1 of ``jobs`` worker processes
(one thread each, no dashboard, every port chosen free), which lives as long as the
:class:`Engine`. It accepts only its own client (:func:`local_security`: mutual TLS with a key
made for it, in memory). With a scheduler address (``drive-ros --scheduler``, or
``DRIVE_ROS_SCHEDULER``) the same tasks go to an existing cluster (``dask scheduler`` / ``dask
worker``, or any dask deployment) whose workers can import this ``drive_ros``; a ``tls://``
address is reached with the certificate files of dask's configuration (``distributed.comm.tls``).

- Workers are long-lived processes: drive_ros is imported once per worker, when it joins
  (:class:`_Setup`, a worker plugin), never per task. An embedded cluster forks its workers from
  a fork server that imported drive_ros once, started before anything else
  (:func:`drive_ros.forkserver.start`; the CLI starts it before it imports this module); a
  worker that replaces a dead one is spawned and imports it itself.
- One BLAS thread per worker: importing drive_ros limits the pools (``drive_ros._threads``); an
  embedded cluster's workers inherit this process's ``OPENBLAS_NUM_THREADS`` and its kin (through
  the fork server, or the nanny for a spawned one; ``DRIVE_ROS_BLAS_THREADS`` chooses another
  count).
- A task runs one function call and returns its result. A task whose worker died (killed, out of
  memory) is submitted again, up to :data:`RETRIES` more times, and is then reported as
  :class:`Lost`; every other task goes on. An embedded cluster fails a task at its worker's
  first death (``allowed-failures`` 0), so the count is that of the deaths; an existing cluster
  first applies its own ``distributed.scheduler.allowed-failures``.
- At most one task per worker thread is in flight (:meth:`Engine.map`): a worker holds only the
  task it runs, so a worker that dies takes no other task with it, and results arrive as they
  are done.
"""
from __future__ import annotations

import logging
import os
import tempfile
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from distributed.diagnostics.plugin import WorkerPlugin

from drive_ros import forkserver

# the embedded cluster's HTTP servers answer /health only (no worker pages, logs or metrics)
HTTP_ROUTES = ["distributed.http.health"]
RETRIES = 2  # runs of a task after the first whose worker died, on an embedded cluster
CONNECT_TIMEOUT_S = 30.0  # to reach an existing scheduler
WORKER_TIMEOUT_S = 120.0  # for its first worker to join
TLS_ENV = tuple(f"DASK_DISTRIBUTED__COMM__TLS__{k}" for k in
                ("CA_FILE", "CLIENT__CERT", "CLIENT__KEY"))  # a client's TLS files


class EngineError(RuntimeError):
    """The cluster cannot be started or reached (one line, for the command line)."""


@dataclass(frozen=True)
class Lost:
    """The result of a task that did not return: its worker died ``RETRIES + 1`` times while
    running it, or the task could not run there (``reason`` says which)."""

    reason: str


class _Setup(WorkerPlugin):
    """Worker plugin: import drive_ros (and so limit its BLAS pools) and the modules the tasks
    need, once per worker process, when it joins the cluster."""

    name = "drive-ros"
    idempotent = True

    def __init__(self, modules: tuple[str, ...]):
        self.modules = modules

    def setup(self, worker) -> None:
        import importlib

        import drive_ros  # noqa: F401  (drive_ros._threads limits the pools)

        for m in self.modules:
            importlib.import_module(m)


def local_security():
    """Mutual TLS for an embedded cluster: a 2048-bit RSA key and a self-signed certificate made
    for this cluster (``Security.temporary``, in memory; needs ``cryptography``), held by its
    scheduler, its workers and this client. Each end of every connection must present that
    certificate: a process without the key cannot connect, let alone run a task."""
    from distributed.security import Security

    try:
        return Security.temporary()
    except ImportError:
        raise EngineError("the local cluster needs the cryptography package for its TLS "
                          "(requirements.txt)") from None


def _client_security(scheduler: str):
    """The client's TLS for ``scheduler``: dask's configuration (``distributed.comm.tls.*``,
    e.g. ``DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT``); a ``tls://`` address without it, or
    with files that cannot be read, is an :class:`EngineError`."""
    from distributed.security import Security

    security = Security()
    if not scheduler.startswith("tls://"):
        return security
    files = (security.tls_ca_file, security.tls_client_cert, security.tls_client_key)
    if not (files[0] and files[1]):
        raise EngineError(f"--scheduler {scheduler}: a tls:// scheduler needs the client's "
                          f"certificate files: set {', '.join(TLS_ENV)} (README, Studies)")
    for var, path in zip(TLS_ENV, files):
        if path and "\n" not in path and not os.path.isfile(path):  # a path, not PEM text
            raise EngineError(f"{var}: no such file: {path}")
    try:
        security.get_connection_args("client")
    except (OSError, ValueError) as exc:  # ssl.SSLError is an OSError
        raise EngineError(f"--scheduler {scheduler}: the TLS files of dask's configuration "
                          f"cannot be used ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:200]})") from None
    return security


class Engine:
    """A dask.distributed client, on an embedded LocalCluster of ``jobs`` processes or on the
    cluster at ``scheduler``; a context manager (the embedded cluster ends with it).

    ``modules``: imported on every worker when it joins (:class:`_Setup`)."""

    def __init__(self, jobs: int = 1, scheduler: str | None = None,
                 modules: tuple[str, ...] = ()):
        self.jobs, self.scheduler, self.modules = max(1, int(jobs)), scheduler, modules
        self.client = self.cluster = None
        self._scratch = None
        self._thread = self._error = self._closing = None
        self.start_s = None  # s to start the cluster (or reach it) and set its workers up

    def __enter__(self) -> Engine:
        return self.start().ready()

    def start(self) -> Engine:
        """Start the cluster (or reach it) in a thread, so the caller checks its input and
        prepares its output meanwhile (the workers import drive_ros on the other cores);
        :meth:`ready` waits for it. An embedded cluster's fork server starts first, unless it
        runs (:func:`drive_ros.forkserver.start`)."""
        if self.scheduler is None:
            forkserver.start(self.modules)
        self._thread = threading.Thread(target=self._start_timed, name="drive-ros-engine",
                                        daemon=True)
        self._thread.start()
        return self

    def _start_timed(self) -> None:
        t0 = time.monotonic()
        try:
            self._start()
            self.start_s = time.monotonic() - t0
        except BaseException as exc:  # raised by ready(), in the caller's thread
            self._error = exc

    def ready(self) -> Engine:
        """The started engine (:meth:`start` first); what its start raised is raised here,
        the engine closed."""
        self._thread.join()
        if self._error is not None:
            error, self._error = self._error, None
            self.close()
            raise error
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self) -> None:
        import dask
        from distributed import Client, LocalCluster

        if self.scheduler is None:
            import distributed.utils

            # the fork server has its modules (forkserver.start): dask's own preload, which
            # would import pandas and the like into this process, is skipped
            distributed.utils._forkserver_preload_set = True
            security = local_security()
            self._scratch = tempfile.TemporaryDirectory(prefix="drive-ros-dask-")
            # a worker's death fails its task at once; map() runs it again (RETRIES)
            with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                                  "distributed.worker.daemon": True,
                                  "distributed.worker.multiprocessing-method": "forkserver",
                                  "distributed.scheduler.http.routes": HTTP_ROUTES,
                                  "distributed.worker.http.routes": HTTP_ROUTES}):
                self.cluster = LocalCluster(
                    n_workers=self.jobs, threads_per_worker=1, processes=True,
                    host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                    protocol="tls://", security=security,
                    # no dashboard; the scheduler's HTTP server (health) on a free port, not
                    # 8787, which a second study would find taken
                    scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                    local_directory=self._scratch.name, silence_logs=logging.CRITICAL)
            self.client = Client(self.cluster, set_as_default=False)
        else:
            security = _client_security(self.scheduler)
            try:
                self.client = Client(self.scheduler, timeout=CONNECT_TIMEOUT_S,
                                     security=security, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise EngineError(f"--scheduler {self.scheduler}: cannot connect within "
                                  f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: "
                                  f"{' '.join(str(exc).split())[:200]})") from None
            try:
                self.client.wait_for_workers(1, timeout=WORKER_TIMEOUT_S)
            except (OSError, TimeoutError):
                raise EngineError(f"--scheduler {self.scheduler}: no worker joined within "
                                  f"{WORKER_TIMEOUT_S:g} s (start one with `dask worker "
                                  f"{self.scheduler}`)") from None
        try:
            self.client.register_plugin(_Setup(self.modules))
        except Exception as exc:
            raise EngineError(f"{self.where()}: a worker cannot import drive_ros "
                              f"({type(exc).__name__}: {exc})") from None

    def close_in_background(self) -> None:
        """Begin :meth:`close` in a thread: the cluster's teardown (0.2-0.5 s) then overlaps
        what the caller writes after its last task; :meth:`close` waits for it."""
        if self._closing is None:
            self._closing = threading.Thread(target=self._close, name="drive-ros-engine-close",
                                             daemon=True)
            self._closing.start()

    def close(self) -> None:
        """End the embedded cluster (after its start, if that is under way) and the client;
        wait for a :meth:`close_in_background` under way."""
        if self._closing is not None and self._closing is not threading.current_thread():
            self._closing.join()
        self._close()

    def _close(self) -> None:
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        for thing in (self.client, self.cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # closing a broken cluster: nothing is left to do
                    pass
        self.client = self.cluster = None
        if self._scratch is not None:
            self._scratch.cleanup()
            self._scratch = None

    def where(self) -> str:
        """What runs the tasks, for messages: the scheduler, or the embedded cluster."""
        return f"scheduler {self.scheduler}" if self.scheduler else "local cluster"

    def threads(self) -> int:
        """Worker threads in the cluster now (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def map(self, fn: Callable, tasks: Iterable, *args, name: str = "task"
            ) -> Iterator[tuple[int, object]]:
        """``(i, fn(task_i, *args))`` for every task, in the order they complete; a task that
        did not return gives ``(i, Lost(reason))``.

        Tasks are submitted as threads free up, at most one in flight per worker thread (so
        ``tasks`` may be a long generator, and a worker holds only the task it runs), the next
        one once the finished task's result is fetched (submitted earlier, a task that kills
        its worker took the result of the task before with it: seen in CI, BENCHMARKS.md). A
        task whose worker died is submitted again, before the others, up to :data:`RETRIES`
        times."""
        from distributed import KilledWorker, as_completed
        from distributed.client import FutureCancelledError

        todo = iter(enumerate(tasks))
        again: deque[tuple[int, object]] = deque()
        tries: dict[int, int] = {}
        token = uuid.uuid4().hex[:8]
        index: dict[str, tuple[int, object]] = {}
        done = as_completed(loop=self.client.loop)

        def top_up():
            while len(index) < self.threads():
                nxt = again.popleft() if again else next(todo, None)
                if nxt is None:
                    return
                i, task = nxt
                tries[i] = tries.get(i, 0) + 1
                f = self.client.submit(fn, task, *args, pure=False,
                                       key=f"drive-ros-{name}-{token}-{i}-{tries[i]}")
                index[f.key] = (i, task)
                done.add(f)

        top_up()
        for f in done:
            i, task = index.pop(f.key)
            if f.status == "finished":
                result = f.result()  # first: its worker holds it until it is fetched
                top_up()
            else:
                try:
                    exc = f.exception()
                except FutureCancelledError as e:
                    exc = e
                if isinstance(exc, KilledWorker) and tries[i] <= RETRIES:
                    again.append((i, task))
                    f.release()
                    top_up()
                    continue
                result = Lost(f"worker lost: its worker died (killed, or out of memory) each of "
                              f"the {tries[i]} times it ran it" if isinstance(exc, KilledWorker)
                              else f"not run: {type(exc).__name__}: "
                                   f"{' '.join(str(exc).split())[:300]}")
                top_up()
            f.release()
            tries.pop(i, None)
            yield i, result
