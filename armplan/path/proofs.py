"""Proofs that joint motions keep a clearance margin at every point: conservative
advancement along straight moves and cubic pieces, all motions of a batch at once.

The environment enters through two things only, so that this module knows no geometry:

* ``clearance(Q)``: Q (M, n) rad -> (M,) m, the smallest signed distance over every checked
  pair of shapes at each configuration (negative = penetration), e.g. from
  :class:`armplan.collision` (coal through Pinocchio); or (M, P), every pair's (then it may
  also offer ``subset(Q, pairs)`` and ``stepper(pairs)``, see :func:`_advance`; values may be
  lower bounds of the clearance: a proof needs no more);
* ``lipschitz`` (n,) m/rad: a bound on how fast that clearance can change with each joint,
  ``|c(q + dq) - c(q)| <= sum_i lipschitz_i |dq_i|`` (or (P, n), one bound per pair). Twice
  the largest distance from joint i's axis to any point of a shape it moves bounds it (both
  shapes of a pair may move; :func:`armplan.path.jointplan.lipschitz_from_reach`);
  :class:`armplan.path.clearance.PlanClearance` gives tighter ones per pair.

**Why nothing passes between checks** (conservative advancement). Along a straight move
``q(t) = qa + t (qb - qa)``, pair k's distance changes at most ``D_k = sum_i lipschitz_ki
|qb_i - qa_i|`` metres per unit t. At a checked t where pair k is ``e_k`` above its margin it
stays above it on ``[t - e_k / D_k, t + e_k / D_k]``; the next check is placed at the end of
the smallest of these reaches. A move is clear when the checks reach its end; it is refused
when a check falls below ``margin + min_gap`` (the steps would shrink to nothing). The same
holds along a cubic piece of a spline with ``D_k`` from the largest |dq_i/ds| on the piece
(exact: the extremes of a quadratic). A pair whose reaches from a motion's ends and probe
points already cover the motion is proved on it and not evaluated again. So every accepted
motion keeps the margin everywhere, not only at the checks, and the number of checks adapts
to the clearance (few in open space).
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from armplan.errors import ArmplanError

ClearanceFn = Callable[[np.ndarray], np.ndarray]
"""Q (M, n) rad -> (M,) m: the smallest signed distance over the checked pairs."""


class OutOfTime(ArmplanError):
    """The move's time budget ran out (raised between clearance evaluations; the joint-move
    planner turns it into a PlanningError that says where)."""

    exit_code = 1


class CountedClearance:
    """Counts clearance evaluations and enforces the time budget's deadline: an evaluation
    asked for after ``deadline`` (``time.perf_counter()`` s) raises :class:`OutOfTime`, so
    that the proofs, too, stop within the budget (plus at most one batch's evaluation)."""

    def __init__(self, clearance: ClearanceFn, deadline: float, subset=None):
        self.f = clearance
        self.calls = 0
        self.deadline = deadline
        self.min_seen = math.inf
        self.stage = "while the straight move was proved"   # what the error says ran out of time
        self._subset = subset if subset is not None else getattr(clearance, "subset", None)
        if self._subset is None:
            self.subset = None
        self._stepper = getattr(clearance, "stepper", None)
        if self._stepper is None:
            self.stepper = None

    def stepper(self, pairs: np.ndarray) -> Callable[[np.ndarray], list]:
        """The clearance's ``stepper`` (see :func:`_advance`), counted and held to the
        deadline."""
        f = self._stepper(pairs)
        deadline = self.deadline

        def g(q: np.ndarray) -> list:
            if time.perf_counter() > deadline:
                raise OutOfTime
            self.calls += 1
            return f(q)
        return g

    def subset(self, Q: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """(M, len(pairs)) the clearance of the pairs ``pairs`` only."""
        if time.perf_counter() > self.deadline:
            raise OutOfTime
        self.calls += int(Q.shape[0])
        return self._subset(Q, pairs)

    def __call__(self, Q: np.ndarray) -> np.ndarray:
        if time.perf_counter() > self.deadline:
            raise OutOfTime
        self.calls += int(Q.shape[0])
        c = np.asarray(self.f(Q), dtype=float)
        if c.size:
            self.min_seen = min(self.min_seen, float(c.min()))
        return c


def _excess_and_bound(clearance: ClearanceFn, Q: np.ndarray, margin: float
                      ) -> np.ndarray:
    """(M, P) clearance above the margin at Q (M, n): P = 1 for a clearance that returns the
    minimum over the pairs (M,), P pairs for one that returns every pair (M, P)."""
    c = np.asarray(clearance(Q), dtype=float)
    return (c.reshape(-1, 1) if c.ndim == 1 else c) - margin


def lip_matrix(lipschitz: np.ndarray) -> np.ndarray:
    """(P, n): one row per pair (or a single row for a bound of the minimum)."""
    L = np.asarray(lipschitz, dtype=float)
    return L[None, :] if L.ndim == 1 else L


def _advance(point: Callable[[np.ndarray, np.ndarray], np.ndarray], D: np.ndarray,
             h: np.ndarray, clearance: ClearanceFn, margin: float, min_gap: float,
             max_checks: int, probe: int, ahead: int,
             point1: Callable[[int, float], np.ndarray] | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Conservative advancement of M motions at once: ``point(idx, u)`` the configurations
    (len(idx), n) of motions ``idx`` at parameters u in [0, h[idx]], D (M, P) their speed bounds
    per pair (m per unit u). Returns (clear (M,), smallest checked clearance (M,) m).

    First every pair is evaluated at both ends and ``probe`` evenly spaced interior points of
    every motion, in one call: a motion that collides fails at once, and a pair whose
    checked points' reaches (clearance above the margin over its speed bound, both ways)
    cover the whole motion is proved clear on it. Only the other pairs are advanced, and
    evaluated (``clearance.subset(Q, pairs)`` -> (M, len(pairs)), where the clearance has it;
    else every pair). Where the clearance has ``stepper(pairs)`` (-> ``f(q)``: the clearance
    of those pairs at one configuration q (n,), a list) and ``point1(i, u)`` gives motion i's
    configuration at u, each motion is then advanced alone, one check per step, in plain
    Python (a step costs a few microseconds beside coal's; numpy's per-call cost is what
    small batches pay).

    Speculation: each round checks ``ahead`` points per motion, spaced by its last step (its
    own clearance's reach); the points are accepted in order while each lies within the reach
    proved by the one before it (a point beyond it, and those after, are dropped), so a round
    advances several steps in open space for one batched clearance call."""
    M = D.shape[0]
    ok = np.ones(M, dtype=bool)
    cmin = np.full(M, np.inf)
    if M == 0:
        return ok, cmin
    J = max(int(probe), 0) + 2
    up = (np.arange(J) / (J - 1))[None, :] * h[:, None]                  # (M, J)
    ii = np.repeat(np.arange(M), J)
    ep = _excess_and_bound(clearance, point(ii, up.ravel()), margin)
    P = ep.shape[1]
    ep = ep.reshape(M, J, P)
    emin = ep.min(axis=(1, 2))
    cmin = emin + margin
    ok &= emin >= min_gap
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(D[:, None, :] > 0, np.maximum(ep, 0.0) / D[:, None, :], np.inf)
    gaps = np.diff(up, axis=1)[:, :, None]                               # (M, J-1, 1)
    need = ~np.all(rho[:, :-1] + rho[:, 1:] >= gaps, axis=1)              # (M, P)
    # the advancement starts from the first point's reach over the pairs still to prove
    u = np.minimum(np.where(need, rho[:, 0], np.inf).min(axis=1), h)
    last = u.copy()           # last step taken
    active = ok & need.any(axis=1) & (u < h)
    stepper = getattr(clearance, "stepper", None)
    if stepper is not None and point1 is not None and P > 1:
        for i in np.flatnonzero(active).tolist():
            cols = np.flatnonzero(need[i])
            f = stepper(cols)
            d = D[i, cols].tolist()       # all > 0: a pair that cannot move is proved above
            ui, hi, seen, n_chk = float(u[i]), float(h[i]), float(cmin[i]), 0
            while ui < hi:
                vals = f(point1(i, ui))
                n_chk += 1
                e = min(vals) - margin
                seen = min(seen, e + margin)
                if e < min_gap or n_chk > max_checks:
                    ok[i] = False
                    break
                ui += min((v - margin) / dk for v, dk in zip(vals, d))
            cmin[i] = seen
        return ok, cmin
    subset = getattr(clearance, "subset", None)
    count = np.zeros(M, dtype=int)
    key = None
    while active.any():
        idx = np.flatnonzero(active)
        if key is None or key.shape != idx.shape or not np.array_equal(key, idx):
            # what the round needs of the motions still going (kept while they are the same)
            key = idx
            cols = np.flatnonzero(need[idx].any(axis=0))
            needc = need[idx][:, cols][:, None, :]                        # (m, 1, c)
            Dc = D[idx][:, cols][:, None, :]
            with np.errstate(divide="ignore"):
                invD = np.where(needc & (Dc > 0), 1.0 / Dc, 0.0)          # 0: no step bound
            rows = np.arange(len(idx))
            sub = subset is not None and P > 1 and cols.size < P
        k = np.where(last[idx] > 0, ahead, 1)
        K = int(k.max())
        j = np.arange(K)[None, :]
        U = np.minimum(u[idx, None] + j * last[idx, None], h[idx, None])   # (m, K)
        use = j < k[:, None]
        Qk = point(np.repeat(idx, K), U.ravel())
        if sub:
            e = np.asarray(subset(Qk, cols), dtype=float) - margin
        else:
            e = _excess_and_bound(clearance, Qk, margin)[:, cols]
        e = e.reshape(len(idx), K, cols.size)
        emin = np.where(needc, e, np.inf).min(axis=2)                     # (m, K)
        with np.errstate(invalid="ignore"):
            sc = e * invD
        step = np.where(invD > 0, sc, np.inf).min(axis=2)
        reach = U + step                                                  # (m, K)
        # point j is usable if every point before it is, it is within the reach proved by
        # point j-1, and it keeps the gap
        within = np.ones_like(use)
        within[:, 1:] = U[:, 1:] <= reach[:, :-1]
        good = np.cumprod(use & within & (emin >= min_gap), axis=1).astype(bool)
        n_good = good.sum(axis=1)
        # a point that was in reach but fails the gap refuses the motion
        first_bad = np.where(n_good < K, n_good, K - 1)
        failed = (n_good < k) & use[rows, first_bad] & within[rows, first_bad] & \
            (emin[rows, first_bad] < min_gap) | (n_good == 0)
        last_good = np.maximum(n_good - 1, 0)
        seen = np.where(good, emin, np.inf).min(axis=1)
        cmin[idx] = np.minimum(cmin[idx], seen + margin)
        count[idx] += np.maximum(n_good, 1)
        new_u = reach[rows, last_good]
        last[idx] = np.where(n_good > 0, step[rows, last_good], last[idx])
        ok[idx[failed]] = False
        end = new_u >= h[idx]
        over = (count[idx] >= max_checks) & ~end & ~failed
        ok[idx[over]] = False
        u[idx] = np.minimum(new_u, h[idx])
        active[idx[failed | end | over]] = False
    return ok, cmin


def segments_clear(QA: np.ndarray, QB: np.ndarray, clearance: ClearanceFn,
                   lipschitz: np.ndarray, margin: float, *, min_gap: float = 1e-4,
                   max_checks: int = 20000, probe: int = 6,
                   ahead: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Prove straight joint moves QA[j] -> QB[j] (M, n) rad clear of ``margin`` (m) everywhere
    by conservative advancement (module docstring), all moves at once (batched clearance
    calls). ``clearance`` gives the minimum over the pairs (M,) with ``lipschitz`` (n,), or
    every pair (M, P) with per-pair bounds (P, n): then each step is the smallest over the
    pairs of (clearance above the margin) / (that pair's speed bound), longer than the global
    bound allows wherever the pairs that can move fast are far. Returns (clear (M,) bool,
    smallest checked clearance (M,) m). A move whose proof would need more than
    ``max_checks`` checks is reported not clear. ``probe`` evenly spaced points of every move
    are checked first, in one call: a move that collides is then refused without its proof
    creeping up to the obstacle; ``ahead``: points checked per round (see :func:`_advance`)."""
    QA = np.atleast_2d(np.asarray(QA, dtype=float))
    QB = np.atleast_2d(np.asarray(QB, dtype=float))
    dQ = QB - QA
    D = np.abs(dQ) @ lip_matrix(lipschitz).T  # (M, P) m per unit t

    def point(i: np.ndarray, t: np.ndarray) -> np.ndarray:
        return QA[i] + t[:, None] * dQ[i]

    def point1(i: int, t: float) -> np.ndarray:
        return QA[i] + t * dQ[i]

    return _advance(point, D, np.ones(QA.shape[0]), clearance, margin, min_gap, max_checks,
                    probe, ahead, point1)


def ppoly_clear(breaks: np.ndarray, coeffs: np.ndarray, clearance: ClearanceFn,
                lipschitz: np.ndarray, margin: float, *, min_gap: float = 1e-4,
                max_checks: int = 20000, probe: int = 4,
                ahead: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Prove every piece of a cubic piecewise polynomial q(x) clear of ``margin`` (m)
    (``clearance`` and ``lipschitz`` as in :func:`segments_clear`).

    breaks (P+1,), coeffs (4, P, n) in scipy's PPoly layout (``q = sum_k c[k] (x - x_i)^(3-k)``
    on piece i). On each piece the speed bound is ``D = sum_j lipschitz_j max |dq_j/dx|`` (the
    extremes of a quadratic: its ends and its vertex), and checks advance by
    ``(c - margin) / D``. Returns (clear (P,) bool, smallest checked clearance (P,) m)."""
    x = np.asarray(breaks, dtype=float)
    c = np.asarray(coeffs, dtype=float)
    h = np.diff(x)
    a3, a2, a1 = c[0], c[1], c[2]  # (P, n): derivative 3 a3 u^2 + 2 a2 u + a1, u in [0, h]
    d0 = np.abs(a1)
    d1 = np.abs(3 * a3 * h[:, None] ** 2 + 2 * a2 * h[:, None] + a1)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.where(a3 != 0, -a2 / (3 * a3), -1.0)
    inside = (uv > 0) & (uv < h[:, None])
    dv = np.where(inside, np.abs(3 * a3 * uv ** 2 + 2 * a2 * uv + a1), 0.0)
    V = np.maximum(np.maximum(d0, d1), dv)  # (pieces, n) rad per unit x
    D = V @ lip_matrix(lipschitz).T          # (pieces, pairs) m per unit x

    def point(i: np.ndarray, u: np.ndarray) -> np.ndarray:
        uu = u[:, None]
        return ((c[0, i] * uu + c[1, i]) * uu + c[2, i]) * uu + c[3, i]

    ct = np.ascontiguousarray(np.moveaxis(c, 1, 0))     # (P, 4, n)

    def point1(i: int, u: float) -> np.ndarray:
        k = ct[i]
        return ((k[0] * u + k[1]) * u + k[2]) * u + k[3]

    return _advance(point, D, h, clearance, margin, min_gap, max_checks, probe, ahead, point1)


__all__ = ["ClearanceFn", "CountedClearance", "OutOfTime", "lip_matrix", "segments_clear",
           "ppoly_clear"]
