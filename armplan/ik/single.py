"""One 7-DOF pose on Python floats (:func:`fast_pose7`): the batch's search rule written out
scalar, since numpy's per-call cost would dominate a single target (then the same Newton
steps, or zoom, of waist_w2 toward the seed). Angles rad, lengths m, robot base frame.
"""

from __future__ import annotations

import math
import time
from functools import lru_cache

import numpy as np

from armplan.ik.analytic import NotApplicable, SINGULAR_FLAG, chain_model
from armplan.ik.dispatch import closed_form_solutions
from armplan.ik.freejoint import W2_STAGES, ZOOM_K, zoom_centres
from armplan.ik.newton import newton_w2_scalar
from armplan.ik.request import IKResult
from armplan.ik.scalar import cs_to_q_scalar, fk_scalar, pose_scalar
from armplan.model.robot import Chain


@lru_cache(maxsize=64)
def _fast_setup(chain: Chain):
    """Per-chain constants of the scalar 7-DOF path: the model (or None), the home seed and
    the w2 stages (seed's w2 and the limits, then cell centres nearest the seed first)."""
    try:
        m = chain_model(chain)
    except NotApplicable:
        return None
    if m.kind != "waist_arm":
        return None
    seed = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
    lo, hi = float(m.lower[1]), float(m.upper[1])
    stages = [[float(seed[1]), lo, hi]]
    for G in W2_STAGES[:2]:
        cen = zoom_centres(lo, hi, int(G))
        stages.append(cen[np.argsort(np.abs(cen - seed[1]))].tolist())
    th = seed + m.offset
    j = m.arm_start
    return m, seed, seed.tolist(), stages, (np.cos(th).tolist(), np.sin(th).tolist()), j


def fast_pose7(chain: Chain, position, rotation, seed_in, all_solutions: bool,
                pos_tol: float, rot_tol: float, t0: float) -> IKResult | None:
    """A single 7-DOF pose on Python floats (:func:`armplan.ik.scalar.pose_scalar`), with
    the batch's search rule (seeded: then the batch's Newton steps, or zoom, of waist_w2
    toward the seed on the branch found). None when the general path must decide (malformed input, no
    closed-form solution in the first stages, a miss of the tolerances)."""
    setup = _fast_setup(chain)
    if setup is None:
        return None
    m, seed, seed_l, stages, seed_cs, j = setup
    if seed_in is not None:
        try:
            sq = np.asarray(seed_in, dtype=float)
        except (TypeError, ValueError):
            return None
        if sq.shape != (chain.n,) or not np.isfinite(sq).all():
            return None
        seed = sq
        seed_l = sq.tolist()
        th = sq + m.offset
        seed_cs = (np.cos(th).tolist(), np.sin(th).tolist())
        lo, hi = float(m.lower[1]), float(m.upper[1])
        w2s = min(max(seed_l[1], lo), hi)
        stages = [[w2s, lo, hi]]  # the grids after it only when needed (below)
    try:
        p = np.asarray(position, dtype=float)
        R = np.asarray(rotation, dtype=float)
    except (TypeError, ValueError):
        return None
    if p.shape != (3,) or R.shape != (3, 3):
        return None
    Rl = R.ravel().tolist()
    pl = p.tolist()
    if not all(map(math.isfinite, Rl + pl)):
        return None
    a0, a1, a2, b0, b1, b2, c0, c1, c2 = Rl
    # Orthonormal with det +1 (else the general path checks, snaps or refuses it).
    if max(abs(a0 * a0 + b0 * b0 + c0 * c0 - 1), abs(a1 * a1 + b1 * b1 + c1 * c1 - 1),
           abs(a2 * a2 + b2 * b2 + c2 * c2 - 1), abs(a0 * a1 + b0 * b1 + c0 * c1),
           abs(a0 * a2 + b0 * b2 + c0 * c2), abs(a1 * a2 + b1 * b2 + c1 * c2)) > 1e-13 or \
            a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0) + a2 * (b0 * c1 - b1 * c0) < 0:
        return None
    found = pose_scalar(m, Rl, pl, seed_l, stages, seed_cs)
    if found is None and len(stages) == 1:
        w2s = stages[0][0]
        lo, hi = float(m.lower[1]), float(m.upper[1])
        for G in W2_STAGES[:2]:
            cen = zoom_centres(lo, hi, int(G))
            stages.append(cen[np.argsort(np.abs(cen - w2s))].tolist())
        found = pose_scalar(m, Rl, pl, seed_l, stages[1:], seed_cs)
        if found is not None:
            found = (*found[:4], found[4] + 3 * 8, found[5])
    if found is None:
        return None
    cs, w2, branch, r_waist, evals, cost = found
    done = False
    if seed_in is not None:
        stage = next(i for i, st_ in enumerate(stages) if w2 in st_)
        half = 0.5 * (m.upper[1] - m.lower[1]) if stage == 0 else \
            (m.upper[1] - m.lower[1]) / float(W2_STAGES[stage - 1])
        nt = newton_w2_scalar(m, Rl, pl, seed_l, seed_cs, branch, cs, w2, r_waist, cost,
                               float(m.lower[1]), float(m.upper[1]), half)
        evals += nt[5]
        if nt[4]:  # converged near the seed: the zoom is not needed
            cs, w2, r_waist, cost = nt[:4]
            done = True
    if seed_in is not None and not done:
        half = 0.5 * (m.upper[1] - m.lower[1]) if stage == 0 else \
            (m.upper[1] - m.lower[1]) / float(W2_STAGES[stage - 1])
        lo, hi = float(m.lower[1]), float(m.upper[1])

        def f(x):
            r = pose_scalar(m, Rl, pl, seed_l, [[x]], seed_cs, branch)
            return (math.inf, None) if r is None else (r[5], r)

        # The batch's zoom (see zoom1d), point for point.
        u = np.linspace(-1.0, 1.0, ZOOM_K).tolist()
        zc, zh = w2, half
        best_r = None
        for _ in range(3):
            xs = [min(max(zc + zh * t, lo), hi) for t in u]
            keys = [f(x) for x in xs]
            ib = min(range(len(xs)), key=lambda k: keys[k][0])
            zc, zh = xs[ib], zh * (2.0 / (ZOOM_K - 1))
            best_r = keys[ib]
        evals += 3 * ZOOM_K * 8
        if best_r is not None and best_r[1] is not None and best_r[0] < cost:
            cs, w2, _, r_waist, _, cost = best_r[1]
    q, inside = cs_to_q_scalar(m, cs)
    Rq, pq = fk_scalar(chain, q)
    pe = math.sqrt((pq[0] - p[0]) ** 2 + (pq[1] - p[1]) ** 2 + (pq[2] - p[2]) ** 2)
    # Angle of Rq^T R.
    g0, g1, g2, g3, g4, g5, g6, g7, g8 = Rq
    d00 = g0 * a0 + g3 * b0 + g6 * c0
    d11 = g1 * a1 + g4 * b1 + g7 * c1
    d22 = g2 * a2 + g5 * b2 + g8 * c2
    d01 = g0 * a1 + g3 * b1 + g6 * c1
    d10 = g1 * a0 + g4 * b0 + g7 * c0
    d02 = g0 * a2 + g3 * b2 + g6 * c2
    d20 = g2 * a0 + g5 * b0 + g8 * c0
    d12 = g1 * a2 + g4 * b2 + g7 * c2
    d21 = g2 * a1 + g5 * b1 + g8 * c1
    vee = math.sqrt((d21 - d12) ** 2 + (d02 - d20) ** 2 + (d10 - d01) ** 2)
    re = math.atan2(0.5 * vee, 0.5 * (d00 + d11 + d22 - 1.0))
    if not (inside and pe <= pos_tol and re <= rot_tol):
        return None
    qa = np.array(q)
    sols = []
    if all_solutions:
        sols = closed_form_solutions(chain, m, {"free": np.array([w2])}, p[None], R[None],
                              seed[None], qa)
    flags = []
    if r_waist < 1e-9:
        flags.append("waist")
    # |sin theta_2|, |sin theta_4| of the arm (the pairs in cs are unit).
    if abs(cs[j + 3][1]) < SINGULAR_FLAG:
        flags.append("elbow")
    if abs(cs[j + 1][1]) < SINGULAR_FLAG:
        flags.append("shoulder")
    return IKResult(q=qa, success=True, method="analytic", pos_err=pe, rot_err=re,
                    within_limits=True, iterations=evals, time_s=time.perf_counter() - t0,
                    solutions=sols, singular=sorted(flags), free_parameter=w2)
