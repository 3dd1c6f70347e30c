"""Worker processes that draw the plots while the caller goes on (``armplan plan``).

Drawing the seven figures of an output folder takes ~4 s of CPU in matplotlib, one figure at
a time, and importing matplotlib another ~0.3 s. :func:`plot_pool` forks ``workers``
processes at once, while the caller is still small (before the solvers are imported or any
thread runs); they import matplotlib and warm its caches while the caller plans, and then draw
the figures side by side, on as many cores as there are. A worker ends as soon as its parent
is gone (also when the parent is killed). Other than on Linux (no ``fork`` on Windows, an
unsafe one on macOS) there is no pool and the plots are drawn in the calling process: the
same files either way.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import threading
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Iterator

PARENT_POLL_S = 0.2
"""How often a worker checks that its parent still lives, s."""


def _exit_with_parent() -> None:
    """End this worker once its parent is gone (also when the parent was killed): an orphaned
    worker would wait for work forever, holding the parent's stdout and stderr open."""
    ppid = os.getppid()
    while os.getppid() == ppid:
        time.sleep(PARENT_POLL_S)
    os._exit(0)


def _warm() -> None:
    """Worker start: watch the parent; load matplotlib's backend, fonts and caches with a
    tiny figure."""
    import io

    threading.Thread(target=_exit_with_parent, daemon=True).start()

    from armplan.io.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, 1])
    ax.set_title("warm")
    fig.savefig(io.BytesIO(), format="png")
    plt.close(fig)


def _ready() -> bool:
    return True


@contextlib.contextmanager
def plot_pool(workers: int | None = None) -> Iterator[Executor | None]:
    """A process pool for :func:`armplan.io.plotset.make_plots` (None other than on Linux,
    or when ``workers`` is 0); its workers are forked at once and warm up in the
    background. ``workers``: default min(2, CPU count). Call it early, before threads start."""
    n = min(2, os.cpu_count() or 1) if workers is None else workers
    if n < 1 or not sys.platform.startswith("linux"):  # fork is safe there, not on macOS
        yield None
        return
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork"),
                               initializer=_warm)
    pool.submit(_ready)  # forks all n workers now (fork: all at the first submit)
    try:
        yield pool
    except BaseException:  # bad input, a planning error, an interrupt: no plots are due
        _terminate(pool)
        raise
    pool.shutdown(wait=True, cancel_futures=True)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the workers now, whatever they are doing (warming up takes up to a second: an
    error must not wait for it)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(timeout=5)
