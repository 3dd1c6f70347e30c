"""The plot workers of armplan plan (armplan.io.plotpool): the first is forked at once and warms
matplotlib, the second is forked from it; answers, errors, a dead worker, a dead parent."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from armplan.io.plotpool import plot_pool

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the pool forks on Linux only (elsewhere: no pool)")


def _busy(seconds: float) -> int:
    t = time.process_time()
    while time.process_time() - t < seconds:
        pass
    return os.getpid()


def _fails(x):
    raise ValueError(f"bad {x}")


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def test_two_workers_answer_raise_and_a_dead_one_is_reported():
    with plot_pool(2) as pool:
        futures = [pool.submit(_busy, 0.3) for _ in range(2)]
        pids = {f.result() for f in futures}
        assert len(pids) == 2 and os.getpid() not in pids  # side by side, not here
        with pytest.raises(ValueError, match="bad 3"):
            pool.submit(_fails, 3).result()
        slow = [pool.submit(_busy, 30.0) for _ in range(2)]
        time.sleep(0.5)
        os.kill(sorted(pids)[-1], signal.SIGKILL)
        t0 = time.perf_counter()
        with pytest.raises(RuntimeError, match="ended before answering"):
            for f in slow:
                f.result()
        assert time.perf_counter() - t0 < 10.0
        pool.terminate()


_MADE: list[int] = []


def _make(x: int) -> None:
    _MADE.append(x)


def _made(seconds: float) -> tuple[int, list[int]]:
    _busy(seconds)
    return os.getpid(), list(_MADE)


def test_a_setup_job_runs_before_the_fork_so_every_worker_has_it():
    with plot_pool(2) as pool:
        pool.prepare(_make, 7)
        answers = [f.result() for f in [pool.submit(_made, 0.3) for _ in range(2)]]
        assert len({pid for pid, _ in answers}) == 2  # two workers, both with the setup's work
        assert [made for _, made in answers] == [[7], [7]]
        with pytest.raises(RuntimeError, match="before any job"):
            pool.prepare(_make, 8)
    assert _MADE == []  # in the workers, not here


def test_workers_end_with_their_parent():
    """A parent killed while its first worker still warms up: the worker ends too."""
    code = ("import time\nfrom armplan.io.plotpool import plot_pool\n"
            "with plot_pool(2) as p:\n    print(p._proc.pid, flush=True)\n    time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    first = int(parent.stdout.readline())
    parent.kill()
    parent.wait()
    t0 = time.perf_counter()
    while _state(first) not in ("gone", "Z", "X") and time.perf_counter() - t0 < 10.0:
        time.sleep(0.1)
    assert _state(first) in ("gone", "Z", "X")
