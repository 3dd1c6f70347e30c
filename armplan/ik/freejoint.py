"""The search over the 7-DOF chains' free joint waist_w2 for a batch of poses
(:func:`pose7_batch`): the seed's w2 and both limits, grids of 6, 24, 96 and 480 cell centres,
then a zoom (:func:`zoom1d`) that finds isolated feasible points; with a seed, Newton steps
toward it (:mod:`armplan.ik.newton`). Angles rad, lengths m, robot base frame.
"""

from __future__ import annotations

import math

import numpy as np

from armplan.ik.analytic import ChainModel
from armplan.ik.newton import newton_w2_batch
from armplan.ik.pose7 import cs_to_q, pose_branch, pose_search_scored
from armplan.ik.search import BRANCH_SIGNS, pose_prep, pose_search_feasible, prep_take


# --------------------------------------------------------------------------- 7-DOF pose

ZOOM_K = 15
"""Points per level of the zoom search over the free joint."""

_ZOOM_LEVELS_VIOLATION = 13
"""Zoom levels when looking for a feasible w2: each divides the step by 7, so 13 levels
resolve an isolated feasible point (joints at their limits) to ~1e-12 rad."""


def zoom1d(f, center: np.ndarray, half: np.ndarray, lo: float = -math.inf,
            hi: float = math.inf, levels: int = 3, group: int = 0) -> np.ndarray:
    """Vectorized 1-D zoom search over M rows: ``f(x (A, K), rows (A,)) -> key (A, K)``
    evaluates the active rows; a grid of ZOOM_K points over [center - half, center + half]
    (clipped to [lo, hi]), then again around the best point with the grid step as the new
    half-width. With ``group`` > 0, rows come in groups of that size (one target's branches)
    and a group stops as soon as one of its rows reaches key 0. Returns the best x (M,)."""
    M = center.shape[0]
    u = np.linspace(-1.0, 1.0, ZOOM_K)
    c, h = center.copy(), half.copy()
    act = np.arange(M)
    for _ in range(levels):
        x = np.clip(c[act, None] + h[act, None] * u, lo, hi)
        key = f(x, act)
        i = np.argmin(key, axis=1)
        r = np.arange(act.size)
        c[act] = x[r, i]
        h[act] *= 2.0 / (ZOOM_K - 1)
        if group:
            hit = np.zeros(M // group, bool)
            hit[act[key[r, i] <= 0.0] // group] = True
            act = act[~hit[act // group]]
            if act.size == 0:
                break
    return c


def _zoom(m: ChainModel, R, P, S, B, center, half, lo: float, hi: float, what: str,
          levels: int = 3, group: int = 0, prep=None):
    """Zoom search of waist_w2 on branch B (M, 3) per row: ``what`` = "violation" (reach the
    feasible set; rows in groups of ``group`` per target stop together) or "cost" (seed
    distance among feasible points). Returns (w2, cs, feasible, cost, violation, r_waist)
    at the best point of each row. ``prep``: :func:`armplan.ik.search.pose_prep` of the
    rows (then R, P, S are not used)."""
    K = ZOOM_K
    if prep is None:
        prep = pose_prep(m, R, P, S)

    M = center.shape[0]
    # The evaluation at each row's latest best point (zoom1d's argmin of the same keys), kept
    # so that the result needs no second evaluation (pose_branch is row-wise: same bits).
    keep = [np.empty((M, 7, 2)), np.zeros(M, bool), np.empty(M), np.empty(M), np.empty(M)]

    def key(x, rows):
        rr = np.repeat(rows, K)
        out = pose_branch(m, None, None, None, x.ravel(), B[rr], prep[:, rr])
        f, k, v = out[1], out[2], out[3]
        kk = (np.where(f, k, 1e6 + v) if what == "cost" else v).reshape(x.shape)
        sel = np.arange(rows.size) * K + np.argmin(kk, axis=1)
        for buf, val in zip(keep, out):
            buf[rows] = val[sel]
        return kk

    c = zoom1d(key, center, half, lo, hi, levels, group if what == "violation" else 0)
    return (c, *keep)


W2_STAGES = (6, 24, 96, 480, "zoom")
"""After the seed's w2 and the two limits: grids of cell centres over waist_w2 (each for the
targets still unsolved), then the zoom for isolated feasible points."""


_W2_GRID_SCORED = 480
"""The grid whose least violating w2 starts the zoom."""


def zoom_centres(lo: float, hi: float, G: int) -> np.ndarray:
    """The centres of G equal cells of [lo, hi] (never the ends, rarely the seed's 0)."""
    return lo + (np.arange(G) + 0.5) * (hi - lo) / G


_MINIMA = 3
"""Local minima of each branch's violation over the 480-cell grid zoomed into, per target the
least violating first (for the targets the zoom from the overall best w2 left unsolved)."""

_MINIMA_CHUNK = 32
"""Targets per chunk of that search (each holds 8 x 480 evaluations of 24 inputs: 2.9 MB)."""


def _zoom_branch_minima(m: ChainModel, prep, B8: np.ndarray, lo: float, hi: float):
    """For each target (columns of ``prep``): the violation of all 8 branches on the 480-cell
    grid of waist_w2, then a zoom (13 levels, down to ~1e-12 rad) into each branch's
    :data:`_MINIMA` lowest local minima, one cell either side. Returns, per target, the best
    (w2, cs, feasible, violation, r_waist, branch) found."""
    N = prep.shape[1]
    G = _W2_GRID_SCORED
    cen = zoom_centres(lo, hi, G)
    half = (hi - lo) / G
    K = _MINIMA
    out_x, out_cs = np.empty(N), np.empty((N, 7, 2))
    out_f, out_v, out_r = np.zeros(N, bool), np.full(N, np.inf), np.empty(N)
    out_b = np.empty((N, 3))
    for a in range(0, N, _MINIMA_CHUNK):
        idx = np.arange(a, min(a + _MINIMA_CHUNK, N))
        M = idx.size
        v = np.moveaxis(pose_search_scored(m, np.tile(cen, (M, 1)), prep[:, idx],
                                           full=True)[1], 2, 0)  # (M, 8, G)
        pad = np.full((M, 8, 1), np.inf)
        is_min = (v <= np.concatenate([pad, v[..., :-1]], -1)) & \
            (v <= np.concatenate([v[..., 1:], pad], -1))
        order = np.argsort(np.where(is_min, v, np.inf), axis=-1)[..., :K]  # (M, 8, K)
        starts = cen[order].reshape(-1)
        bz = np.repeat(np.tile(np.arange(8), M), K)
        tz = np.repeat(idx, 8 * K)
        x, c2, f2, _, s2v, r2 = _zoom(m, None, None, None, B8[bz], starts,
                                      np.full(starts.size, half), lo, hi, "violation",
                                      levels=_ZOOM_LEVELS_VIOLATION, group=8 * K,
                                      prep=prep[:, tz])
        key = np.where(f2, -1.0, s2v).reshape(M, 8 * K)
        j = np.argmin(key, axis=1)
        sel = np.arange(M) * 8 * K + j
        out_x[idx], out_cs[idx], out_f[idx] = x[sel], c2[sel], f2[sel]
        out_v[idx], out_r[idx], out_b[idx] = s2v[sel], r2[sel], B8[bz[sel]]
    return out_x, out_cs, out_f, out_v, out_r, out_b


def pose7_batch(m: ChainModel, R: np.ndarray, P: np.ndarray, seeds: np.ndarray, seeded: bool):
    """7-DOF pose search; returns (q (N, 7), feasible (N,), w2 (N,), r_waist (N,), evals)."""
    N = P.shape[0]
    lo, hi = m.lower[1], m.upper[1]
    w2s = np.clip(seeds[:, 1], lo, hi)
    # The seed's w2 and the limits first: the limits of a range this narrow (60 deg) are
    # often inside the feasible set, and a target reached with w2 at a limit may have no other
    # w2 (measure zero for a grid of cell centres).
    gridA = np.column_stack([w2s, np.full(N, lo), np.full(N, hi)])
    # Unseeded calls (or one seed for all): the same seed cos/sin and the same grids for all.
    same = not seeded or bool(np.all(seeds == seeds[:1]))
    prep = pose_prep(m, R, P, seeds, same_seed=same)
    ps = pose_search_feasible(m, R, P, seeds, gridA, prep, same_grid=same,
                                 same_seed=same)
    cs, feas, w2, score, rw = ps.cs, ps.feasible.copy(), ps.w2, ps.score, ps.r_waist
    branch = ps.branch
    spacing = np.full(N, 0.5 * (hi - lo))
    evals = np.full(N, gridA.shape[1] * 8)
    B8 = np.array([(sg, bs, be) for sg in (1.0, -1.0) for bs, be in BRANCH_SIGNS])
    # Coarse to fine: grids over w2, then (for narrow feasible sets) a zoom around the least
    # violating w2 on every branch; each stage only for the targets still unsolved.
    scored = False
    for stage in W2_STAGES:
        todo = np.flatnonzero(~feas)
        if todo.size == 0:
            break
        if stage != "zoom":
            G = int(stage)
            cen = zoom_centres(lo, hi, G)
            grid = cen[np.argsort(np.abs(cen[None, :] - w2s[todo, None]), axis=1)]
            if G == _W2_GRID_SCORED:
                # The compacted search that also measures, for the targets it does not solve,
                # the violation of the least violating exact waist root (the zoom's start);
                # where no root of any column is exact, the dense search (which ranks the
                # inexact roots too) for those targets.
                # Most targets that reach this grid have a feasible w2 on it: the cheaper
                # unscored search first (the same winner, bit for bit), the scored one only
                # for the targets it leaves (for 5,000 random poses, 22 reach this grid and 5
                # are left: 11 -> 5 ms).
                s2 = pose_search_feasible(m, R, P, seeds, grid, prep_take(prep, todo),
                                          same_grid=same, same_seed=same)
                rest = np.flatnonzero(~s2.feasible)
                if rest.size:
                    s4 = pose_search_feasible(m, R, P, seeds, grid[rest],
                                              prep_take(prep, todo[rest]), same_grid=same,
                                              same_seed=same, score=True)
                    for name in ("cs", "feasible", "cost", "score", "w2", "branch", "r_waist"):
                        getattr(s2, name)[rest] = getattr(s4, name)
                lost = np.flatnonzero(~s2.feasible & ~np.isfinite(s2.score))
                if lost.size:
                    s3 = pose_search_scored(m, grid[lost], prep_take(prep, todo[lost]))
                    for name in ("cs", "score", "w2", "branch", "r_waist"):
                        getattr(s2, name)[lost] = getattr(s3, name)
                sc_ = ~s2.feasible
                u = todo[sc_]
                cs[u], w2[u], score[u] = s2.cs[sc_], s2.w2[sc_], s2.score[sc_]
                rw[u], branch[u] = s2.r_waist[sc_], s2.branch[sc_]
                spacing[u] = (hi - lo) / G
                scored = True
            else:
                s2 = pose_search_feasible(m, R, P, seeds, grid, prep_take(prep, todo),
                                             same_grid=same, same_seed=same)
            better = s2.feasible
            t = todo[better]
            cs[t], feas[t], w2[t], score[t] = s2.cs[better], s2.feasible[better], \
                s2.w2[better], s2.score[better]
            rw[t], branch[t] = s2.r_waist[better], s2.branch[better]
            spacing[t] = (hi - lo) / G
            evals[todo] += G * 8
            continue
        # The zoom starts at the least violating w2 of the 480-cell grid (the grid stages
        # above only look for feasible points: the violation is measured here, for the few
        # targets left).
        if not scored:
            cen = zoom_centres(lo, hi, _W2_GRID_SCORED)
            grid = cen[np.argsort(np.abs(cen[None, :] - w2s[todo, None]), axis=1)]
            s2 = pose_search_scored(m, grid, prep_take(prep, todo))
            cs[todo], w2[todo], score[todo] = s2.cs, s2.w2, s2.score
            rw[todo], branch[todo] = s2.r_waist, s2.branch
            spacing[todo] = (hi - lo) / _W2_GRID_SCORED
        M = todo.size
        rep = np.repeat(todo, 8)
        x, c2, f2, k2, s2v, r2 = _zoom(m, None, None, None, np.tile(B8, (M, 1)),
                                       w2[rep], 2.0 * spacing[rep], lo, hi, "violation",
                                       levels=_ZOOM_LEVELS_VIOLATION, group=8,
                                       prep=prep_take(prep, rep))
        key = np.where(f2, k2, 1e6 + s2v).reshape(M, 8)
        j = np.argmin(key, axis=1)
        sel = np.arange(M) * 8 + j
        better = f2[sel] | (s2v[sel] < score[todo])
        t = todo[better]
        sb = sel[better]
        cs[t], feas[t], w2[t], score[t], rw[t] = c2[sb], f2[sb], x[sb], s2v[sb], r2[sb]
        branch[t] = np.tile(B8, (M, 1))[sb]
        evals[todo] += 3 * ZOOM_K * 8
        left = todo[~feas[todo]]
        if left.size:
            # A feasible interval narrower than a cell of the 480 grid, away from the least
            # violating w2 (e.g. 5.3e-4 rad wide near the straight elbow): zoom into every
            # branch's best local minima of the grid's violation.
            x, c2, f2, s2v, r2, b2 = _zoom_branch_minima(m, prep_take(prep, left), B8, lo, hi)
            t = left[f2]
            cs[t], feas[t], w2[t], score[t], rw[t] = c2[f2], True, x[f2], s2v[f2], r2[f2]
            branch[t] = b2[f2]
            evals[left] += _W2_GRID_SCORED * 8 + _MINIMA * 8 * _ZOOM_LEVELS_VIOLATION * ZOOM_K
    if seeded:
        # Refine w2 toward the seed on the chosen branch: Newton steps, and where they do
        # not converge near the seed, the zoom.
        idx = np.flatnonzero(feas)
        if idx.size:
            pi_ = prep_take(prep, idx)
            k_old = pose_branch(m, None, None, None, w2[idx], branch[idx], pi_)[2]
            c_n, w_n, r_n, k_n, ok_n, ev = newton_w2_batch(
                m, R[idx], P[idx], seeds[idx], branch[idx], cs[idx], w2[idx], rw[idx],
                k_old, spacing[idx], lo, hi, prep=pi_)
            evals[idx] += ev
            t = idx[ok_n]
            cs[t], w2[t], rw[t] = c_n[ok_n], w_n[ok_n], r_n[ok_n]
            z = ~ok_n
            idx, k_old = idx[z], k_old[z]
        if idx.size:
            x, c2, f2, k2, _, r2 = _zoom(m, None, None, None, branch[idx], w2[idx],
                                         spacing[idx], lo, hi, "cost",
                                         prep=prep_take(prep, idx))
            better = f2 & (k2 < k_old)
            t = idx[better]
            cs[t], w2[t], rw[t] = c2[better], x[better], r2[better]
            evals[idx] += 3 * ZOOM_K * 8
    q, inside = cs_to_q(m, cs)
    return q, feas & inside, w2, rw, evals
