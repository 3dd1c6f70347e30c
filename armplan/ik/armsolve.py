"""The 5-DOF arm's answers for a batch: the hand point with the swivel chosen for limits and
closeness to the seed (:func:`arm_position`), a full pose by priority (:func:`arm_pose`), and
the nearest-to-seed selection among the branches (:func:`select_nearest`). Angles rad,
lengths m, robot base frame.
"""

from __future__ import annotations

import math

import numpy as np

from armplan.ik.analytic import (ChainModel, arm_fk5, arm_frame5_all, limit_violation,
                                 wrap_to_limits)
from armplan.ik.armpoint import arm_base, nearest_hand, rotation_between, swivel_circle, swivel_q
from armplan.ik.freejoint import zoom1d


# --------------------------------------------------------------------------- arm helpers

def select_nearest(Q: np.ndarray, ok: np.ndarray, seeds: np.ndarray, m: ChainModel,
            extra_cost: np.ndarray | None = None):
    """Pick per target (axis 0) the candidate (axis 1) inside the limits nearest the seed;
    else the least violating. Q (N, K, n), ok (N, K) extra validity."""
    Qw, inside = wrap_to_limits(Q, m.lower, m.upper)
    good = inside & ok
    d = np.sum((Qw - seeds[:, None]) ** 2, -1)
    if extra_cost is not None:
        d = d + extra_cost
    viol = limit_violation(Qw, m.lower, m.upper) + np.where(ok, 0.0, 1e3)
    key = np.where(good, d, 1e9 + viol)
    i = np.argmin(key, axis=1)
    rows = np.arange(Q.shape[0])
    return Qw[rows, i], good[rows, i], i


def arm_position(m: ChainModel, P: np.ndarray, seeds: np.ndarray, seeded: bool,
                  waist_q: np.ndarray | None):
    """Hand-point targets P (N, 3) on the arm (waist fixed at waist_q (N, 2) for 7-DOF).
    Returns (q (N, n), feasible (N,), swivel (N,), miss (N,))."""
    N = P.shape[0]
    RF, pF = arm_base(m, waist_q)
    RF = np.broadcast_to(RF, (N, 3, 3))
    pF = np.broadcast_to(pF, (N, 3))
    h = np.einsum("nji,nj->ni", RF, P - pF)
    G = 36
    phi = np.broadcast_to(np.linspace(-math.pi, math.pi, G, endpoint=False), (N, G)).copy()
    if seeded:
        phi = np.column_stack([_seed_swivel(m, seeds, waist_q, h), phi])
    Q, miss = swivel_q(m, h, phi, seeds, waist_q)  # (N, G, 4, n)
    K = phi.shape[1] * 4
    q, good, i = select_nearest(Q.reshape(N, K, -1), np.ones((N, K), bool), seeds, m)
    sw = phi[np.arange(N), i // 4]
    if seeded:
        idx = np.flatnonzero(good)
        if idx.size:
            bi = i[idx] % 4
            spacing = 2 * math.pi / G

            def cost(x, rows=None):
                sub = idx if rows is None else idx[rows]
                bb = bi if rows is None else bi[rows]
                Qx, _ = swivel_q(m, h[sub], x, seeds[sub],
                                     None if waist_q is None else waist_q[sub])
                Qx = Qx[np.arange(sub.size)[:, None], np.arange(x.shape[1]), bb[:, None]]
                Qw, ins = wrap_to_limits(Qx, m.lower, m.upper)
                return np.where(ins, np.sum((Qw - seeds[sub][:, None]) ** 2, -1), 1e6)

            x = zoom1d(cost, sw[idx], np.full(idx.size, spacing))
            kx, k0 = cost(x[:, None])[:, 0], cost(sw[idx][:, None])[:, 0]
            better = kx < k0
            if np.any(better):
                t = idx[better]
                Qx, _ = swivel_q(m, h[t], x[better][:, None], seeds[t],
                                     None if waist_q is None else waist_q[t])
                q[t] = wrap_to_limits(Qx[np.arange(t.size), 0, bi[better]], m.lower,
                                         m.upper)[0]
                sw[t] = x[better]
    return q, good, sw, miss


def _seed_swivel(m: ChainModel, seeds: np.ndarray, waist_q, h: np.ndarray) -> np.ndarray:
    """The swivel angle of the seed's elbow on each target's circle (rad)."""
    j = m.arm_start
    th = seeds[:, j:j + 5] + m.offset[j:j + 5]
    _, e = arm_fk5(th, m.d3)
    c, r, u, v, _ = swivel_circle(m, h)
    d = e - c
    return np.arctan2(np.sum(d * v, -1), np.sum(d * u, -1))


def arm_pose(m: ChainModel, R: np.ndarray, P: np.ndarray, seeds: np.ndarray,
              priority: str):
    """5-DOF arm, full hand pose. Returns (q (N, 5), feasible (N,), solutions (N, 4, 5),
    sol_ok (N, 4), swivel (N,)); what was given up is read from the residuals."""
    N = P.shape[0]
    F = m.A[0]
    R5 = np.einsum("ji,njk->nik", F[:3, :3], R) @ m.R_tool.T
    hF = (P - F[:3, 3]) @ F[:3, :3]
    z5 = R5[:, :, 2]
    e = hF - m.L * z5
    ne = np.linalg.norm(e, axis=1)
    st = seeds + m.offset
    swivel = np.full(N, np.nan)
    if priority == "orientation":
        _, e_seed = arm_fk5(st, m.d3)
        dirn = np.where((ne > 1e-12)[:, None], e / np.maximum(ne, 1e-300)[:, None],
                        e_seed / m.d3)
        e_t = m.d3 * dirn
        th, _, _ = arm_frame5_all(R5, e_t, st)
        Q = th - m.offset
        ok = np.ones((N, 4), bool)
        q, good, _ = select_nearest(Q, ok, seeds, m)
    else:
        # Elbow on the swivel circle of the hand point; the closest hand rotation whose z axis
        # is the forearm's: R5 = Rot(z5* -> z5(phi)) R5*, angle = angle(z5*, z5(phi)).
        c, r, u, v, miss = swivel_circle(m, hF)
        G = 72
        phi0 = np.arctan2(-np.sum(v * z5, -1), -np.sum(u * z5, -1))  # max z5 . z5*
        phi = np.column_stack([phi0, phi0[:, None] + np.linspace(-math.pi, math.pi, G,
                                                                  endpoint=False)[1:]])
        cp, sp = np.cos(phi)[..., None], np.sin(phi)[..., None]
        el = c[:, None] + r[:, None, None] * (cp * u[:, None] + sp * v[:, None])
        hh = hF if np.all(miss == 0) else nearest_hand(m, hF, c)
        zz = hh[:, None] - el
        zz /= np.maximum(np.linalg.norm(zz, axis=-1, keepdims=True), 1e-300)
        Rm = rotation_between(np.broadcast_to(z5[:, None], zz.shape), zz)
        R5c = Rm @ R5[:, None]
        ang = np.arctan2(np.linalg.norm(np.cross(zz, z5[:, None]), axis=-1),
                         np.sum(zz * z5[:, None], -1))
        th, _, _ = arm_frame5_all(R5c, el, np.broadcast_to(st[:, None], el.shape[:2] + (5,)))
        Q = (th - m.offset).reshape(N, -1, 5)
        ok = np.ones(Q.shape[:2], bool)
        angK = np.repeat(ang, 4, axis=1)
        # Orientation error first, then the seed distance: among the candidates inside the
        # limits, keep those within 1e-12 rad of the smallest error.
        _, ins = wrap_to_limits(Q, m.lower, m.upper)
        best = np.min(np.where(ins, angK, np.inf), axis=1, keepdims=True)
        extra = np.where(angK <= best + 1e-12, 0.0, 1e6 * (1.0 + angK))
        q, good, i = select_nearest(Q, ok, seeds, m, extra_cost=extra)
        swivel = phi[np.arange(N), i // 4]
        th = th[:, 0]
    sols = wrap_to_limits(th - m.offset, m.lower, m.upper)
    return q, good, sols[0], sols[1], swivel
