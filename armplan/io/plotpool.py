"""Worker processes that draw the plots while the caller goes on (``armplan plan``).

Drawing the eight figures of an output folder takes ~3 s of CPU in matplotlib, and importing
matplotlib and warming its caches (backend, fonts, PNG writer) another ~0.5 s in each process
that draws. :func:`plot_pool` forks one worker at once, while the caller is still small (before
the solvers are imported or any thread runs); it imports matplotlib and warms up while the
caller plans, then forks the other workers from itself, so they start warm and share what it
loaded (the warm-up is paid once, not per worker). A setup job (:meth:`WarmPool.prepare`,
e.g. the figures built before their data) runs in the first worker before that fork, so every
worker has what it made. The workers then draw the figures side by
side, on as many cores as there are. A worker ends as soon as its parent is gone (also when the
parent is killed). Other than on Linux (no ``fork`` on Windows, an unsafe one on macOS) there
is no pool and the plots are drawn in the calling process: the same files either way.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import Executor, Future
from typing import Any, Callable, Iterator

from armplan.errors import InternalError

PARENT_POLL_S = 0.2
"""How often a worker checks that its parent still lives, s."""


def _exit_with_parent(ppid: int) -> None:
    """End this worker once its parent ``ppid`` is gone (also when the parent was killed, and
    when that happened before this watch began): an orphaned worker would wait for work
    forever, holding the parent's stdout and stderr open."""
    while os.getppid() == ppid:
        time.sleep(PARENT_POLL_S)
    os._exit(0)


def _die_with_parent(ppid: int) -> None:
    """Ask Linux to kill this process when its parent ends (prctl PR_SET_PDEATHSIG), so that
    even a worker busy warming up does not outlive it; the watch thread stays the fallback."""
    try:
        import ctypes  # optional: Linux's prctl, in the worker only

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != ppid:  # the parent ended before the request
        os._exit(0)


def _warm() -> None:
    """Load matplotlib's backend, fonts and caches with a tiny figure, and the modules the
    figures need (the collision package for the outlines and clearances)."""
    # worker: imported in the plot worker as it warms up, never in the planning process
    import io

    import numpy as np  # worker

    import armplan.io.plotset  # noqa: F401 - worker: reads the output folder's files
    from armplan.collision.outline import silhouette  # worker: outlines (coal, scipy.spatial)
    from armplan.io.plots import pyplot  # worker: matplotlib

    silhouette(np.eye(3), (0, 1))  # loads scipy.spatial's ConvexHull

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, 1])
    ax.set_title("warm")
    fig.savefig(io.BytesIO(), format="png")
    plt.close(fig)


SETUP = "setup"
"""The id of a job that prepares the workers (:meth:`WarmPool.prepare`): no answer."""


def _serve(jobs, results, item=None) -> None:
    """Announce this worker ("pid", pid), then run jobs (id, function, arguments) from
    ``jobs`` (``item`` first, when given) until a None, each answer (id, ok, value or
    exception) into ``results``; a :data:`SETUP` job has no answer."""
    results.put(("pid", os.getpid(), None))
    while True:
        if item is None:
            item = jobs.get()
        if item is None:
            return
        (i, fn, args), item = item, None
        if i == SETUP:
            _setup(fn, args)
            continue
        try:
            answer = (i, True, fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's result()
            answer = (i, False, exc)
        try:
            results.put(answer)
        except Exception as exc:  # noqa: BLE001 - an answer that does not pickle
            results.put((i, False, RuntimeError(f"plot worker: {answer[2]!r} ({exc})")))


def _worker(jobs, results, n: int, parent: int) -> None:
    """The first worker: warm up, fork the other n - 1 workers from this warm process, then
    all of them serve jobs (the forked ones end with os._exit, as a forked child must).
    ``parent``: the caller's process id, taken before the fork (a parent that ended before
    this worker ran is seen here, not mistaken for init)."""
    first = os.getpid()
    # Ctrl-C reaches the whole process group: the caller handles it and stops the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    try:
        _warm()
    except Exception:  # noqa: BLE001 - the jobs will report what is missing
        pass
    item = None
    if n > 1:  # wait for the first job: a setup job runs before the fork (all inherit it)
        item = jobs.get()
        if item is None:  # shut down before any job
            return
        if item[0] == SETUP:
            _setup(*item[1:])
            item = None
    children = []
    for _ in range(n - 1):
        pid = os.fork()
        if pid == 0:
            children, parent, item = [], first, None  # the first job stays with the first
            _die_with_parent(first)
            break
        children.append(pid)
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
    _serve(jobs, results, item)
    if os.getpid() != first:
        os._exit(0)
    for pid in children:  # reaped here, so that their CPU time counts in the caller's tree
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)


def _setup(fn: Callable[..., object], args: tuple) -> None:
    """Run a setup job; a failure only loses what it prepares (the jobs work without it)."""
    try:
        fn(*args)
    except Exception:  # noqa: BLE001 - e.g. a figure not prepared is built when drawn
        pass


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not reaped, does not)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return False


ANSWER_POLL_S = 0.5
"""How often the caller, waiting for an answer, checks that the workers still live, s."""


class WarmPool(Executor):
    """An Executor over ``n`` worker processes forked as :mod:`armplan.io.plotpool` says (the
    first at once, the others from it once it is warm). ``submit`` hands the job to whichever
    worker is free; a future's ``result()`` waits for its answer, and raises RuntimeError if a
    worker died before answering."""

    def __init__(self, n: int) -> None:
        ctx = multiprocessing.get_context("fork")
        self._jobs = ctx.SimpleQueue()
        self._results = ctx.SimpleQueue()
        self._n = n
        self._next = 0
        self._futures: dict[int, Future] = {}
        self._pids: list[int] = []
        self._proc = ctx.Process(target=_worker, args=(self._jobs, self._results, n,
                                                       os.getpid()), daemon=True)
        self._proc.start()
        self._closed = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        if kwargs or self._closed:
            raise InternalError("WarmPool.submit: positional arguments, before shutdown")
        i = self._next
        self._next += 1
        fut = _Answer(self)
        self._futures[i] = fut
        self._jobs.put((i, fn, args))
        return fut

    def prepare(self, fn: Callable[..., object], /, *args: Any) -> None:
        """Run ``fn(*args)`` in the first worker once it is warm, before it forks the others
        (so that every worker has what it made, e.g. figures built ahead of their data); call
        it before any :meth:`submit`. No answer: a failure there only loses what it makes."""
        if self._closed or self._next:
            raise InternalError("WarmPool.prepare: before any job is submitted")
        self._jobs.put((SETUP, fn, args))

    def _collect_until(self, fut: Future) -> None:
        """Read answers until ``fut`` has its own (the others are kept for their futures)."""
        reader = self._results._reader  # the queue's Connection: poll with a timeout
        while not fut.done():
            if not reader.poll(ANSWER_POLL_S):
                pids = self._pids if len(self._pids) == self._n else [self._proc.pid]
                if not all(_alive(p) for p in pids):
                    raise InternalError("a plot worker ended before answering")
                continue
            i, ok, value = self._results.get()
            if i == "pid":
                self._pids.append(ok)
                continue
            f = self._futures.pop(i)
            if ok:
                f.set_result(value)
            else:
                f.set_exception(value)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._closed:
            return
        self._closed = True
        for _ in range(self._n):
            self._jobs.put(None)
        if wait:
            self._proc.join(timeout=30)

    def terminate(self) -> None:
        """Stop the workers now, whatever they are doing (warming up takes up to a second: an
        error must not wait for it): every worker is killed and waited for (a folder they draw
        into can then be removed without one of them writing into it again)."""
        self._closed = True
        self._proc.terminate()
        self._proc.join(timeout=5)
        reader = self._results._reader
        with contextlib.suppress(Exception):  # noqa: BLE001 - an answer that does not unpickle
            while reader.poll(0):  # the workers' announcements not read yet
                item = self._results.get()
                if item[0] == "pid":
                    self._pids.append(item[1])
        for pid in self._pids:  # the forked ones too, so none writes a file after this
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 2.0
        while any(_alive(p) for p in self._pids) and time.monotonic() < deadline:
            time.sleep(0.01)


class _Answer(Future):
    """A future whose result() reads the pool's answers (no thread in the caller)."""

    def __init__(self, pool: WarmPool) -> None:
        super().__init__()
        self._pool = pool

    def result(self, timeout: float | None = None):
        if not self.done():
            self._pool._collect_until(self)
        return super().result(timeout)


@contextlib.contextmanager
def plot_pool(workers: int | None = None) -> Iterator[Executor | None]:
    """A :class:`WarmPool` for :func:`armplan.io.plotset.make_plots` (None other than on
    Linux, or when ``workers`` is 0); its first worker is forked at once and warms up in the
    background. ``workers``: default min(2, CPU count). Call it early, before threads start."""
    n = min(2, os.cpu_count() or 1) if workers is None else workers
    if n < 1 or not sys.platform.startswith("linux"):  # fork is safe there, not on macOS
        yield None
        return
    pool = WarmPool(n)
    try:
        yield pool
    except BaseException:  # bad input, a planning error, an interrupt: no plots are due
        pool.terminate()
        raise
    pool.shutdown(wait=True)
