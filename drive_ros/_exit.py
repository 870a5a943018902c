"""Ending a process whose work is done, without the interpreter's teardown.

After its last atexit handler the interpreter frees every module and object one by one. For a
``drive-ros sweep`` that imported dask, matplotlib and numpy this took 0.3–0.5 s, a quarter of
a one-point sweep's start-up cost (BENCHMARKS.md, Sweeps); for a node process the Fast DDS
destructors that follow took 1–3 s on a loaded machine. :func:`finish` does what the
interpreter does before that teardown (join the non-daemon threads, run the atexit handlers),
flushes stdout and stderr and exits.
"""
from __future__ import annotations

import atexit
import os
import sys
import threading
from typing import NoReturn


def flush() -> None:
    """Flush stdout and stderr (a closed or broken one is skipped)."""
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):
            pass


def now(code: int) -> NoReturn:
    """Exit with ``code`` at once, stdout and stderr flushed."""
    flush()
    os._exit(code)


def finish(code: int, join_threads: bool = True) -> NoReturn:
    """Exit with ``code`` as the interpreter would, less its teardown: the non-daemon threads
    joined (``threading._shutdown``, which the interpreter calls at exit; a node process, whose
    threads are the middleware's, skips it), the atexit handlers run (a plug-in's, say), stdout
    and stderr flushed."""
    if join_threads:
        threading._shutdown()
    atexit._run_exitfuncs()
    now(code)
