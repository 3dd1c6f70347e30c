"""Signed distances of a collision model's checked pairs over many configurations, fast: the
one batch routine behind :meth:`armplan.collision.CollisionModel.clearance` (the 1 kHz check,
``armplan bench collision``) and :class:`armplan.path.clearance.PlanClearance` (the planners).

Per configuration one ``pinocchio.computeDistances`` (forward kinematics, the shapes'
placements, coal's distance of every checked pair) and one read of every pair's
``min_distance`` through proxies made once (reading ``geom_data.distanceResults`` anew costs
~5x more). Measured (``armplan bench collision``): the coal call is ~40 % of the time and the
read-back into Python ~60 %; neither releases the GIL, so threads do not help. Pinocchio's
``*InParallel`` functions cover collisions only (no distance variant in pin 4.1), so the
second core is used by a second process: :class:`TwoProcess` forks a helper once per model
that computes the second half of each batch into shared memory while this process computes
the first. Same numbers either way (the same calls on a copy of the same model; where a box
or cylinder is involved coal's GJK answer depends on the query before it by ~1e-16 m, so the
second half can differ from one process by that much; capsule and sphere pairs are closed
forms, bit for bit).

:func:`smallest` is the cheaper query for a minimum: ``computeDistances`` returns the index of
the pair at the smallest distance, so one value is read per configuration instead of P.
"""

from __future__ import annotations

import mmap
import os
import struct
import sys
import weakref
from operator import attrgetter

import numpy as np
import pinocchio as pin

SPLIT_MIN = 2000
"""Batches of at least this many configurations are split over two processes (where there
are two cores): below it the helper's round trip and fork do not pay (measured by
``armplan bench collision``)."""

_CHUNK = 4096
"""Configurations the helper takes per round trip (sizes its shared buffers)."""

_min_distance = attrgetter("min_distance")


def workers_default() -> int:
    """2 on Linux with two cores or more (fork is safe there, as for the plot workers of
    :mod:`armplan.io.plotpool`), else 1; ``ARMPLAN_COLLISION_WORKERS=1`` forces one process."""
    env = os.environ.get("ARMPLAN_COLLISION_WORKERS", "").strip()
    if env in ("1", "2"):
        want = int(env)
    else:
        want = 2
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    linux = sys.platform.startswith("linux") and hasattr(os, "fork")
    return 2 if want == 2 and (cores or 1) >= 2 and linux else 1


def serial(cm, QP: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Fill ``out`` (N, P) m with every checked pair's signed distance at the Pinocchio
    configurations ``QP`` (N, model.nq) (see :meth:`CollisionModel.pin_configurations`)."""
    m, d, gm, gd = cm.model, cm.data, cm.geom_model, cm.geom_data
    res = cm._results
    cd = pin.computeDistances
    flat = out.reshape(-1)
    P = out.shape[1]
    if P == 0:
        return out
    vals: list[float] = []
    ext = vals.extend
    step = 1024  # flush the Python list into the array every so often (bounded memory)
    start = 0
    for k, q in enumerate(QP):
        cd(m, d, gm, gd, q)
        ext(map(_min_distance, res))
        if (k + 1) % step == 0:
            flat[start:start + len(vals)] = vals
            start += len(vals)
            vals.clear()
    if vals:
        flat[start:start + len(vals)] = vals
    return out


def smallest(cm, QP: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index (N,) of the pair at the smallest distance, that distance (N,) m) at the Pinocchio
    configurations ``QP`` (N, model.nq): one value read per configuration."""
    m, d, gm, gd = cm.model, cm.data, cm.geom_model, cm.geom_data
    res = cm._results
    cd = pin.computeDistances
    idx = np.empty(QP.shape[0], dtype=int)
    val = np.empty(QP.shape[0])
    for k, q in enumerate(QP):
        i = cd(m, d, gm, gd, q)
        idx[k] = i
        val[k] = res[i].min_distance
    return idx, val


class TwoProcess:
    """A forked helper process holding a copy of collision model ``cm`` (as it is at the
    fork) that computes the distances of the configurations put in shared memory.

    Its life: forked at construction (file descriptors other than its pipes closed, standard
    streams on /dev/null), it waits on its pipe and exits when the pipe closes (this object
    collected, :meth:`close`, or this process ending). Any failure of the helper (it died, a
    short read) turns it off and the batch is computed here."""

    def __init__(self, cm) -> None:
        self.nq = int(cm.model.nq)
        self.P = len(cm.pairs)
        self.shm = mmap.mmap(-1, 8 * _CHUNK * (self.nq + self.P))
        self.Qbuf = np.frombuffer(self.shm, dtype=float, count=_CHUNK * self.nq
                                  ).reshape(_CHUNK, self.nq)
        self.Dbuf = np.frombuffer(self.shm, dtype=float, count=_CHUNK * self.P,
                                  offset=8 * _CHUNK * self.nq).reshape(_CHUNK, self.P)
        self.alive = False
        try:
            to_r, to_w = os.pipe()
            back_r, back_w = os.pipe()
            pid = os.fork()
        except OSError:
            return
        if pid == 0:  # the helper
            code = 0
            try:
                os.close(to_w)
                os.close(back_r)
                null = os.open(os.devnull, os.O_RDWR)
                for fd in (0, 1, 2):
                    os.dup2(null, fd)
                keep = {0, 1, 2, to_r, back_w}
                for fd in _open_fds():
                    if fd not in keep:
                        try:
                            os.close(fd)
                        except OSError:
                            pass
                _serve(cm, self.Qbuf, self.Dbuf, to_r, back_w)
            except BaseException:  # noqa: BLE001 - the helper never returns into the caller
                code = 1
            finally:
                os._exit(code)
        os.close(to_r)
        os.close(back_w)
        self.pid, self.w, self.r = pid, to_w, back_r
        self.alive = True
        self._fin = weakref.finalize(self, _stop, pid, to_w, back_r)

    def close(self) -> None:
        self.alive = False
        self._fin()

    def compute(self, cm, QP: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out`` (N, P) for ``QP`` (N, nq): in blocks, the helper takes the second half of
        each while this process computes the first (:func:`serial`)."""
        N = QP.shape[0]
        start = 0
        while start < N:
            stop = min(N, start + 2 * _CHUNK)
            half = start + (stop - start + 1) // 2
            theirs = stop - half
            sent = False
            if self.alive and theirs > 0:
                self.Qbuf[:theirs] = QP[half:stop]
                try:
                    os.write(self.w, struct.pack("q", theirs))
                    sent = True
                except OSError:
                    self.close()
            serial(cm, QP[start:half] if sent else QP[start:stop],
                   out[start:half] if sent else out[start:stop])
            if sent:
                ok = False
                try:
                    ok = os.read(self.r, 1) == b"1"
                except OSError:
                    pass
                if ok:
                    out[half:stop] = self.Dbuf[:theirs]
                else:
                    self.close()
                    serial(cm, QP[half:stop], out[half:stop])
            start = stop
        return out


def _open_fds() -> list[int]:
    try:
        return [int(x) for x in os.listdir("/proc/self/fd")]
    except OSError:
        try:
            top = min(os.sysconf("SC_OPEN_MAX"), 65536)
        except (ValueError, OSError):
            top = 1024
        return list(range(3, top))


def _serve(cm, Qbuf: np.ndarray, Dbuf: np.ndarray, r: int, w: int) -> None:
    """The helper's loop: read a count, compute that many rows, answer b'1'; end on EOF."""
    while True:
        msg = b""
        while len(msg) < 8:
            part = os.read(r, 8 - len(msg))
            if not part:
                return
            msg += part
        (n,) = struct.unpack("q", msg)
        serial(cm, Qbuf[:n], Dbuf[:n])
        os.write(w, b"1")


def _stop(pid: int, w: int, r: int) -> None:
    for fd in (w, r):
        try:
            os.close(fd)
        except OSError:
            pass
    try:
        os.waitpid(pid, 0)
    except (ChildProcessError, OSError):
        pass


__all__ = ["serial", "smallest", "TwoProcess", "SPLIT_MIN", "workers_default"]
