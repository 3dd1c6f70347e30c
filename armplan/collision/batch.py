"""Signed distances of a collision model's checked pairs over many configurations, fast: the
one batch routine behind :meth:`armplan.collision.CollisionModel.clearance` (the 1 kHz check,
``armplan bench collision``) and :class:`armplan.path.clearance.PlanClearance` (the planners).

Per configuration one ``pinocchio.computeDistances`` (forward kinematics, the shapes'
placements, coal's distance of every checked pair) and one numpy copy of every pair's
``min_distance`` straight from coal's result vector (:func:`results_view`, proved against the
Python attributes when it is made; reading the P attributes one by one instead costs ~60 % of
the time, ~0.15 us each). Pinocchio's ``*InParallel`` functions cover collisions only (no
distance variant in pin 4.1) and ``computeDistances`` holds the GIL, so threads do not help:
the second core is used by a second process where asked (:func:`workers_default`):
:class:`TwoProcess` forks a helper once per model that computes the second half of each batch
into shared memory while this process computes the first. Same numbers either way (the same
calls on a copy of the same model; where a box or cylinder is involved coal's GJK answer
depends on the query before it by ~1e-16 m, so the second half can differ from one process
by that much; capsule and sphere pairs are closed forms, bit for bit).

:func:`smallest` is the cheaper query for a minimum: ``computeDistances`` returns the index of
the pair at the smallest distance, so one value is read per configuration instead of P.
"""

from __future__ import annotations

import ctypes
import mmap
import os
import struct
import sys
import time
import weakref
from operator import attrgetter

import numpy as np
import pinocchio as pin

SPLIT_MIN = 2000
"""Batches of at least this many configurations are split over two processes (where there
are two cores): below it the helper's round trip and fork do not pay (measured by
``armplan bench collision``)."""

CHUNK = 4096
"""Configurations (rows of q) the helper takes per round trip; sizes its shared buffers
(8 * CHUNK * (nq + pairs) bytes); a batch is split in blocks of 2 * CHUNK."""

_min_distance = attrgetter("min_distance")


def workers_default() -> int:
    """1 unless ``ARMPLAN_COLLISION_WORKERS=2`` asks for the second process (and there are
    two cores, on Linux, where fork is safe, as for :mod:`armplan.io.plotpool`). With the
    results read through :func:`results_view`, one process takes ~6 us per configuration for
    47 pairs; the helper halves that on an idle machine, but a fork per model costs 4-40 ms
    and a loaded machine gains nothing (``armplan bench collision`` measures both)."""
    if os.environ.get("ARMPLAN_COLLISION_WORKERS", "").strip() != "2":
        return 1
    return 2 if two_cores() else 1


def two_cores() -> bool:
    """Two cores or more for this process, on Linux with fork."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (cores or 1) >= 2 and sys.platform.startswith("linux") and hasattr(os, "fork")


def results_view(cm) -> np.ndarray | None:
    """A read-only numpy view (P,) of every checked pair's ``min_distance`` where coal keeps it
    (the ``std::vector<DistanceResult>`` of ``cm.geom_data``), or None where that cannot be
    found and proved: eigenpy hands out each result's ``normal`` as a view of the C++ memory,
    the results are evenly spaced (one vector) and ``min_distance`` is the double before
    ``normal`` (coal 3's DistanceResult). The view is accepted only if it equals the values
    read through the Python attributes, every pair, at three configurations; else None and the
    attributes are read. Valid as long as ``cm`` lives (its GeometryData holds the memory)."""
    res = cm._results
    P = len(res)
    if P == 0:
        return None
    try:
        normals = [r.normal for r in res]
        if any(n.flags.owndata or n.dtype != np.float64 or n.shape != (3,) for n in normals):
            return None
        addr = [int(n.__array_interface__["data"][0]) for n in normals]
        stride = addr[1] - addr[0] if P > 1 else 8
        if stride < 32 or stride % 8 or any(b - a != stride for a, b in zip(addr, addr[1:])):
            return None
        size = stride * (P - 1) + 8
        buf = (ctypes.c_char * size).from_address(addr[0] - 8)
        base = np.frombuffer(buf, dtype=np.float64, count=size // 8)
        view = np.lib.stride_tricks.as_strided(base, shape=(P,), strides=(stride,),
                                               writeable=False)
    except (AttributeError, TypeError, ValueError, IndexError):
        return None
    rng = np.random.default_rng(0)
    lo = np.array([r.limits.lower for r in cm.robot.joint_rows], dtype=float)
    hi = np.array([r.limits.upper for r in cm.robot.joint_rows], dtype=float)
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    probe = np.vstack([np.zeros(cm.robot.nq), rng.uniform(lo, hi, (2, cm.robot.nq))])
    for q in cm.pin_configurations(probe):
        pin.computeDistances(cm.model, cm.data, cm.geom_model, cm.geom_data, q)
        if not np.array_equal(view, np.array([r.min_distance for r in res])):
            return None
    return view


def _view(cm) -> np.ndarray | None:
    if cm._view is False:
        cm._view = results_view(cm)
    return cm._view


def serial(cm, QP: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Fill ``out`` (N, P) m with every checked pair's signed distance at the Pinocchio
    configurations ``QP`` (N, model.nq) (see :meth:`CollisionModel.pin_configurations`):
    one ``computeDistances`` and one copy of :func:`results_view` per configuration, or the
    attributes read one by one where there is no view."""
    m, d, gm, gd = cm.model, cm.data, cm.geom_model, cm.geom_data
    P = out.shape[1]
    if P == 0:
        return out
    cd = pin.computeDistances
    view = _view(cm)
    if view is not None:
        for k, q in enumerate(QP):
            cd(m, d, gm, gd, q)
            out[k] = view
        return out
    res = cm._results
    flat = out.reshape(-1)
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
        self.shm = mmap.mmap(-1, 8 * CHUNK * (self.nq + self.P))
        self.Qbuf = np.frombuffer(self.shm, dtype=float, count=CHUNK * self.nq
                                  ).reshape(CHUNK, self.nq)
        self.Dbuf = np.frombuffer(self.shm, dtype=float, count=CHUNK * self.P,
                                  offset=8 * CHUNK * self.nq).reshape(CHUNK, self.P)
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
        self.cpu_s = 0.0
        """The helper's CPU seconds at its last answer (it measures them itself)."""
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
            stop = min(N, start + 2 * CHUNK)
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
                    msg = b""
                    while len(msg) < 9:
                        part = os.read(self.r, 9 - len(msg))
                        if not part:
                            break
                        msg += part
                    ok = len(msg) == 9 and msg[:1] == b"1"
                    if ok:
                        self.cpu_s = struct.unpack("d", msg[1:])[0]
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
    """The helper's loop: read a count, compute that many rows, answer b'1' and its CPU
    seconds so far (a double); end on EOF."""
    while True:
        msg = b""
        while len(msg) < 8:
            part = os.read(r, 8 - len(msg))
            if not part:
                return
            msg += part
        (n,) = struct.unpack("q", msg)
        serial(cm, Qbuf[:n], Dbuf[:n])
        os.write(w, b"1" + struct.pack("d", time.process_time()))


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


__all__ = ["serial", "smallest", "results_view", "TwoProcess", "SPLIT_MIN", "workers_default",
           "two_cores"]
