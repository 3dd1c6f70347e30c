"""Axis targets: one axis of the hand frame pointing along a direction, the rotation about it
free (a 5-D target: position 3 + direction 2).

The hand frame (the tool frame at the fingertips) of both hands, at home (arms hanging, q = 0):
x forward (the thumb side), y to the robot's right, z down along the forearm to the
fingertips. Named axes, defined by where they point at home (:func:`hand_axis`):

* ``fingers`` = +z: from the wrist to the fingertips, on the forearm roll axis z5;
* ``thumb`` = +x: forward at home;
* ``palm`` = the palm normal (out of the palm), facing the body at home: -y for the right
  hand (y points away from the body), +y for the left hand.

Which chain meets which target, and how (angles rad, lengths m, base frame x forward, y left,
z up):

* ``fingers`` on a 5-DOF arm: the fingertips lie on the forearm roll axis, so the position p
  and the direction d fix the elbow ``e = p - L d`` (L = 0.44577 m, elbow to fingertips). The
  arm meets it only where ``|e - s| = d3`` (s the shoulder, d3 = 0.32643 m the upper arm), a
  set of measure zero: such targets are refused with the nearest reachable direction at that
  position (:class:`AxisReach`), unless the elbow happens to be at d3 (then closed form, the
  forearm roll free).
* ``fingers`` on a 7-DOF chain: the waist moves the shoulder. For each waist_w2 value of a
  grid, ``|S(w1, w2) - e| = d3`` is ``a cos(th_w1) + b sin(th_w1) = k`` (up to two w1), then
  the arm's four branches put the elbow at e and the forearm along d; the forearm roll is
  free (kept at the seed's value, inside its limits).
* ``palm`` / ``thumb`` (any axis across the forearm) on a 5-DOF arm: the position leaves the
  elbow on its swivel circle, ``e(phi) = c + r (cos phi u + sin phi v)``, and the forearm
  direction ``z(phi) = (h - e(phi)) / L``. The axis can point along d iff ``d . z(phi) = 0``:
  ``A cos phi + B sin phi = K`` (up to two swivels); at each, the forearm roll turns the axis
  onto d in closed form (``theta_5 = atan2(b_y, b_x) - atan2(a_y, a_x)``, b = d seen in frame
  5 at theta_5 = 0). Out of reach when ``|K| > sqrt(A^2 + B^2)``: the nearest reachable
  direction is d projected on the plane normal to the forearm at the best swivel.
* ``palm`` / ``thumb`` on a 7-DOF chain: the same at each waist of a grid (w1, w2), the seed's
  waist first; the solution inside the limits nearest the seed wins.

Every candidate is checked by forward kinematics (position and axis residuals) before it is
returned. Chains without the closed-form structure (or targets whose closed-form candidates
are all outside the limits) go to a CasADi/IPOPT least-squares fallback
``min w_p^2 |p(q) - p*|^2 + w_a^2 |R(q) a - d|^2 + w_s^2 |q - seed|^2`` within the limits.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from armplan.errors import InputError
from armplan.ik import analytic as an, armpoint as ap
from armplan.ik.request import IKFailure, IKResult
from armplan.model.kinematics import fk, fk_casadi, fk_rp
from armplan.model.robot import Chain

AXIS_NAMES = ("fingers", "palm", "thumb")
"""Named axes of the hand frame (see the module docstring)."""

W2_GRID = 61
"""waist_w2 values of the 7-DOF fingers search (plus the seed's), over its range."""

WAIST_GRID = (25, 9)
"""(waist_w1, waist_w2) values of the 7-DOF palm/thumb search (plus the seed's waist)."""

TANGENT_TOL = 1e-12
"""m: slack on |K| <= sqrt(A^2 + B^2) of the palm/thumb swivel equation, so that a direction
at the edge of the reachable set (where the two roots meet, as the nearest reachable direction
is) keeps its root despite rounding; FK checks the result."""

NUMERIC_WALL_S = 0.05
"""s: wall-time bound of one IPOPT solve of the fallback (at most 2 per start)."""


# --------------------------------------------------------------------------- the hand frame

@lru_cache(maxsize=64)
def _home_pose(chain: Chain) -> tuple[np.ndarray, np.ndarray]:
    T = fk(chain, np.zeros(chain.n))
    return T[:3, :3].copy(), T[:3, 3].copy()


def hand_axis(chain: Chain, name: str) -> np.ndarray:
    """The unit vector (3,) in the tool frame of ``chain`` of the named hand axis.

    ``fingers``: the axis that points down at home (the forearm axis, to the fingertips);
    ``thumb``: forward at home; ``palm``: toward the body's mid-plane at home (the palm of a
    hanging arm, thumb forward, faces the thigh). Raises InputError for another name.
    """
    R0, p0 = _home_pose(chain)
    if name == "fingers":
        world = np.array([0.0, 0.0, -1.0])
    elif name == "thumb":
        world = np.array([1.0, 0.0, 0.0])
    elif name == "palm":
        side = 1.0 if p0[1] < 0 else -1.0   # right hand (y < 0) faces +y, the left -y
        world = np.array([0.0, side, 0.0])
    else:
        raise InputError(f"hand axis must be one of {', '.join(AXIS_NAMES)}, got '{name}'",
                         path="axis")
    a = R0.T @ world
    a[np.abs(a) < 1e-12] = 0.0
    return a / np.linalg.norm(a)


def rotation_from_axes(chain: Chain, **directions) -> np.ndarray:
    """The hand rotation (3, 3) (tool frame in the base frame) with two named axes along the
    given base-frame directions, e.g. ``rotation_from_axes(ch, fingers=[1, 0, 0],
    palm=[0, 0, -1])`` ("fingers forward, palm down"). The directions must be perpendicular
    (to 1e-6 after normalizing); raises InputError otherwise."""
    if len(directions) != 2:
        raise InputError("give exactly two hand axes", path="axes")
    (n1, d1), (n2, d2) = directions.items()
    a1, a2 = hand_axis(chain, n1), hand_axis(chain, n2)
    d1 = np.asarray(d1, float) / np.linalg.norm(d1)
    d2 = np.asarray(d2, float) / np.linalg.norm(d2)
    if abs(float(d1 @ d2)) > 1e-6 or abs(float(a1 @ a2)) > 1e-12:
        raise InputError(f"the {n1} and {n2} directions must be perpendicular", path="axes")
    # R maps the hand basis (a1, a2, a1 x a2) onto (d1, d2, d1 x d2).
    Hb = np.column_stack([a1, a2, np.cross(a1, a2)])
    Wb = np.column_stack([d1, d2, np.cross(d1, d2)])
    return Wb @ Hb.T


def axis_kind(chain: Chain, axis: np.ndarray) -> str:
    """``"along"`` if ``axis`` (tool frame) is the forearm roll axis (fingers), ``"across"``
    if perpendicular to it (palm, thumb), else ``"oblique"`` (numerical only)."""
    try:
        m = an.chain_model(chain)
    except an.NotApplicable:
        return "oblique"
    if m.kind == "waist":
        return "oblique"
    z = m.R_tool.T @ np.array([0.0, 0.0, 1.0])   # z5 in the tool frame
    c = float(np.dot(axis, z))
    if abs(abs(c) - 1.0) < 1e-12:
        return "along"
    if abs(c) < 1e-12:
        return "across"
    return "oblique"


@dataclass(frozen=True)
class AxisReach:
    """Why an axis target is out of reach, and the nearest reachable direction.

    reachable: False if no configuration meets it (whatever the joint limits); direction (3,)
    the nearest reachable direction of the axis (base frame, unit) at the given position,
    angle (rad) between it and the requested one; position_miss (m): how far the hand point is
    outside the arm's reach (0 if inside); note: one line in the user's terms.
    """

    reachable: bool
    direction: np.ndarray
    angle: float
    position_miss: float
    note: str


# --------------------------------------------------------------------------- closed forms

def _wrapd(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _arm_q(m: an.ChainModel, e: np.ndarray, z5: np.ndarray, seed_q: np.ndarray) -> np.ndarray:
    """Arm q (..., 4, 5) (not wrapped) with the elbow at e and the forearm along z5 (..., 3),
    arm frame 0; q5 = the seed's."""
    j = m.arm_start
    th = ap.arm_point_theta(m, e, z5, seed_q[j:j + 5] + m.offset[j:j + 5])
    return th - m.offset[j:j + 5]


def _roll_to(chain: Chain, Q: np.ndarray, axis: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Forearm roll (last joint) of each q (M, n) that turns the tool-frame ``axis`` (across
    the forearm) onto the base-frame direction ``d``: returns Q with its last column set."""
    Q = Q.copy()
    Q[:, -1] = 0.0
    R, _ = fk_rp(chain, Q)
    b = np.einsum("mji,j->mi", R, d)                     # d in the tool frame at roll 0
    Q[:, -1] = np.arctan2(b[:, 1], b[:, 0]) - math.atan2(axis[1], axis[0])
    return Q


def _across_swivels(m: an.ChainModel, H: np.ndarray, DD: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For hand points H (W, 3) and directions DD (W, 3) in arm frame 0: the elbows e
    (W, 2, 3) and forearm axes z (W, 2, 3) at the (up to two) swivels where the forearm is
    perpendicular to DD, and which of them exist (W, 2) (hand point reachable and
    ``|K| <= sqrt(A^2 + B^2)``)."""
    c, r, u, v, miss = ap.swivel_circle(m, H)
    A = -r * np.sum(u * DD, 1)
    B = -r * np.sum(v * DD, 1)
    K = -np.sum((H - c) * DD, 1)
    rho = np.hypot(A, B)
    deg = rho < 1e-12                                   # the forearm does not move with phi
    ok = (miss == 0) & np.where(deg, np.abs(K) < 1e-12, np.abs(K) <= rho + TANGENT_TOL)
    base = np.where(deg, 0.0, np.arctan2(B, A))
    dl = np.where(deg, 0.0, np.arccos(np.clip(K / np.maximum(rho, 1e-300), -1.0, 1.0)))
    phi = np.stack([base + dl, base - dl], 1)           # (W, 2)
    e = c[:, None] + r[:, None, None] * (np.cos(phi)[..., None] * u[:, None]
                                         + np.sin(phi)[..., None] * v[:, None])
    z = (H[:, None] - e) / m.L
    return e, z, np.broadcast_to(ok[:, None], (H.shape[0], 2))


def _nearest_across(m: an.ChainModel, h: np.ndarray, dd: np.ndarray) -> np.ndarray:
    """The forearm axis (arm frame 0) on the swivel circle most nearly perpendicular to dd."""
    c, r, u, v, miss = ap.swivel_circle(m, h[None])
    c, r, u, v = c[0], float(r[0]), u[0], v[0]
    hh = h if miss[0] == 0 else ap.nearest_hand(m, h[None], c[None])[0]
    k0 = float((hh - c) @ dd)
    A, B = -r * float(u @ dd), -r * float(v @ dd)
    # d . z(phi) L = k0 + A cos phi + B sin phi: smallest |.| at phi0 = atan2(B, A) or + pi.
    phi0 = math.atan2(B, A)
    cand = [phi0, phi0 + math.pi]
    vals = [abs(k0 + A * math.cos(p) + B * math.sin(p)) for p in cand]
    phi = cand[int(np.argmin(vals))]
    e = c + r * (math.cos(phi) * u + math.sin(phi) * v)
    z = hh - e
    return z / np.linalg.norm(z)


def _nearest_fingers(m: an.ChainModel, h: np.ndarray, dd: np.ndarray) -> np.ndarray:
    """The reachable forearm direction (arm frame 0) nearest dd for hand point h: on the
    swivel circle, z(phi) = (h - e(phi)) / L, the largest z . dd."""
    c, r, u, v, miss = ap.swivel_circle(m, h[None])
    c, r, u, v = c[0], float(r[0]), u[0], v[0]
    hh = h if miss[0] == 0 else ap.nearest_hand(m, h[None], c[None])[0]
    phi = math.atan2(-float(v @ dd), -float(u @ dd))
    e = c + r * (math.cos(phi) * u + math.sin(phi) * v)
    z = hh - e
    return z / np.linalg.norm(z)


def _waist_roots_fingers(m: an.ChainModel, E: np.ndarray, w2: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Waist q (M, 2) putting the shoulder at d3 from the elbow point E (3,) base frame, for
    the waist_w2 values ``w2`` (G,) rad: ``a cos th1 + b sin th1 = k`` per w2."""
    A = m.A
    th2 = w2 + m.offset[1]
    R1, t1 = A[1][:3, :3], A[1][:3, 3]
    t2 = A[2][:3, 3]
    t = t1[None] + (R1 @ (an.rz3(th2) @ t2).T).T              # (G, 3), shoulder before Rz(th1)
    Ep = A[0][:3, :3].T @ (E - A[0][:3, 3])
    a = Ep[0] * t[:, 0] + Ep[1] * t[:, 1]
    b = Ep[1] * t[:, 0] - Ep[0] * t[:, 1]
    k = 0.5 * (np.sum(t * t, 1) + Ep @ Ep - m.d3 ** 2) - Ep[2] * t[:, 2]
    rho = np.hypot(a, b)
    ok = (rho > 1e-12) & (np.abs(k) <= rho)
    base = np.arctan2(b, a)
    dl = np.arccos(np.clip(k / np.maximum(rho, 1e-300), -1, 1))
    th1 = np.concatenate([base + dl, base - dl])[np.concatenate([ok, ok])]
    w2s = np.concatenate([w2, w2])[np.concatenate([ok, ok])]
    wq = np.stack([th1 - m.offset[0], w2s], -1)
    return wq, np.concatenate([ok, ok])


def _waists(m: an.ChainModel, p: np.ndarray, d: np.ndarray, kind: str, seed: np.ndarray,
            grid: bool) -> np.ndarray | None:
    """Waist configurations (W, 2) rad to try (None for an arm chain): the seed's (clipped)
    alone, or with ``grid`` a grid over the waist's range (fingers: the w1 roots of each w2)."""
    if m.kind == "arm":
        return None
    lo, hi = m.lower[:2], m.upper[:2]
    if kind == "along":
        w2 = np.clip(seed[1:2], lo[1], hi[1])
        if grid:
            w2 = np.concatenate([w2, np.linspace(lo[1], hi[1], W2_GRID)])
        wq, _ = _waist_roots_fingers(m, p - m.L * d, w2)
        return wq
    wq = np.clip(seed[:2], lo, hi)[None]
    if grid:
        g1, g2 = WAIST_GRID
        w = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], g1), np.linspace(lo[1], hi[1], g2),
                                 indexing="ij"), -1).reshape(-1, 2)
        wq = np.concatenate([wq, w])
    return wq


def _closed_form(chain: Chain, m: an.ChainModel, p: np.ndarray, a: np.ndarray, d: np.ndarray,
                 kind: str, seed: np.ndarray, grid: bool) -> np.ndarray:
    """Closed-form candidates q (M, n) rad (not yet checked or wrapped) for the axis target;
    the forearm roll of a fingers target is the seed's (clipped into its limits)."""
    wq = _waists(m, p, d, kind, seed, grid)
    if wq is not None and wq.shape[0] == 0:
        return np.zeros((0, chain.n))
    RF, pF = ap.arm_base(m, wq)                            # (W, 3, 3), (W, 3)
    H = np.einsum("wji,wj->wi", RF, p - pF)
    DD = np.einsum("wji,j->wi", RF, d)
    if kind == "along":
        E = H - m.L * DD
        ok = np.abs(np.linalg.norm(E, axis=1) - m.d3) <= 1e-9
        Qa = _arm_q(m, E[:, None], DD[:, None], seed)[:, 0]  # (W, 4, 5)
        ok = np.broadcast_to(ok[:, None], Qa.shape[:2])
    else:
        e, z, ok = _across_swivels(m, H, DD)
        Qa = _arm_q(m, e, z, seed)                          # (W, 2, 4, 5)
        ok = np.broadcast_to(ok[..., None], Qa.shape[:3])
    if wq is not None:
        W = np.broadcast_to(wq.reshape((wq.shape[0],) + (1,) * (Qa.ndim - 2) + (2,)),
                            Qa.shape[:-1] + (2,))
        Qa = np.concatenate([W, Qa], -1)
    Q = Qa[ok].reshape(-1, chain.n)
    if kind == "across":
        Q = _roll_to(chain, Q, a, d)
    else:
        Q[:, -1] = np.clip(seed[-1], m.lower[-1], m.upper[-1])
    return Q


def axis_residuals(chain: Chain, Q: np.ndarray, p: np.ndarray, a: np.ndarray, d: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Position error (M,) m and axis angle error (M,) rad of configurations Q (M, n)."""
    R, P = fk_rp(chain, Q)
    ax = R @ a
    pe = np.linalg.norm(P - p, axis=1)
    ae = np.arctan2(np.linalg.norm(np.cross(ax, d), axis=1), ax @ d)
    return pe, ae


def _pick(chain: Chain, Q: np.ndarray, seed: np.ndarray, pe: np.ndarray, ae: np.ndarray,
          pos_tol: float, rot_tol: float) -> tuple[int, bool]:
    """Index of the best candidate: exact and inside the limits first, then nearest the seed
    (sum of squared angle differences); and whether it is inside."""
    Qw, inside = an.wrap_to_limits(Q, chain.lower, chain.upper)
    Q[:] = Qw
    exact = (pe <= pos_tol) & (ae <= rot_tol)
    dist = np.sum(_wrapd(Qw - seed) ** 2, axis=1)
    viol = an.limit_violation(Qw, chain.lower, chain.upper)
    key = np.where(exact & inside, dist, np.where(exact, 1e6 + viol, 1e12 + pe + ae))
    i = int(np.argmin(key))
    return i, bool(inside[i])


# --------------------------------------------------------------------------- reach (messages)

def axis_reach(chain: Chain, position, axis: np.ndarray, direction, seed=None) -> AxisReach:
    """Whether any configuration of ``chain`` (joint limits aside) meets the axis target, and
    the nearest reachable direction of ``axis`` (tool frame) at ``position`` (3,) m (base
    frame). For a 7-DOF chain the waist is taken at the seed's (default home) value for the
    nearest direction. Closed-form chains only; others return reachable=True (unknown)."""
    p = np.asarray(position, float)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    try:
        m = an.chain_model(chain)
    except an.NotApplicable:
        return AxisReach(True, d, 0.0, 0.0, "")
    kind = axis_kind(chain, axis)
    if m.kind == "waist" or kind == "oblique":
        return AxisReach(True, d, 0.0, 0.0, "")
    seed = np.zeros(chain.n) if seed is None else np.asarray(seed, float)
    Q = _closed_form(chain, m, p, axis, d, kind, seed, True)
    if Q.shape[0]:
        pe, ae = axis_residuals(chain, Q, p, axis, d)
        if np.any((pe <= 1e-6) & (ae <= 1e-6)):
            return AxisReach(True, d, 0.0, 0.0, "")
    wq = None if m.kind == "arm" else seed[:2][None]
    RF, pF = ap.arm_base(m, wq)
    h = RF[0].T @ (p - pF[0])
    dd = RF[0].T @ d
    _, _, _, _, pmiss = ap.swivel_circle(m, h[None])
    if kind == "along":
        z = RF[0] @ _nearest_fingers(m, h, dd)
        near = z
    else:
        z = RF[0] @ _nearest_across(m, h, dd)
        near = d - (d @ z) * z
        near = near / max(np.linalg.norm(near), 1e-300)
    ang = math.atan2(np.linalg.norm(np.cross(near, d)), float(near @ d))
    return AxisReach(False, near, ang, float(pmiss[0]), "")


def refused_axis_target(chain: Chain, position, axis_name: str, direction) -> str:
    """Why ``chain`` can never meet this axis target, or "" if it may. Decided only where the
    closed form is complete (the 5-DOF arm: every swivel root and branch is a candidate), so
    joint limits aside, "" never hides a target that is out of reach geometrically there, and
    a 7-DOF chain is never refused here (its waist search is left to the planner). The text
    gives the nearest reachable direction and, for ``fingers``, what to use instead."""
    try:
        m = an.chain_model(chain)
    except an.NotApplicable:
        return ""
    if m.kind != "arm":
        return ""
    d = np.asarray(direction, float)
    reach = axis_reach(chain, position, hand_axis(chain, axis_name), d)
    if reach.reachable:
        return ""
    if reach.position_miss > 0:
        return ""            # the position itself is out of reach: the reach check says so
    near = ", ".join(f"{x:.3f}" for x in reach.direction)
    text = (f"chain '{chain.name}' cannot point the {axis_name} along "
            f"[{', '.join(f'{x:.3f}' for x in d / np.linalg.norm(d))}] at this position; the "
            f"nearest reachable {axis_name} direction there is [{near}], "
            f"{math.degrees(reach.angle):.1f} deg away")
    if axis_name == "fingers":
        text += ("; a 5-joint arm points its fingers along a direction only where the elbow, "
                 f"{m.L:.3f} m behind the hand, is the upper arm's {m.d3:.3f} m from the "
                 "shoulder: use the 7-joint chain (the waist moves the shoulder) or a 'palm' / "
                 "'thumb' target")
    else:
        text += ("; the forearm cannot lie across that direction here (use the 7-joint chain, "
                 "whose waist moves the shoulder, or another position)")
    return text


# --------------------------------------------------------------------------- numeric fallback

@lru_cache(maxsize=32)
def _nlp(chain: Chain):
    """(Once per chain.) IPOPT on the axis least squares; parameters p* (3), a (3), d (3),
    seed (n), weights (w_p, w_a, w_s)."""
    import casadi as ca  # heavy: CasADi, only for the numeric fallback

    n = chain.n
    q = ca.SX.sym("q", n)
    P = ca.SX.sym("P", 9 + n + 3)
    T = fk_casadi(chain, q)
    p, R = T[:3, 3], T[:3, :3]
    pt, a, d, seed = P[0:3], P[3:6], P[6:9], P[9:9 + n]
    wp, wa, ws = P[9 + n], P[10 + n], P[11 + n]
    ep, ea = p - pt, R @ a - d
    f = wp ** 2 * ca.dot(ep, ep) + wa ** 2 * ca.dot(ea, ea) + ws ** 2 * ca.dot(q - seed, q - seed)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": 200, "ipopt.tol": 1e-16, "ipopt.acceptable_tol": 1e-14,
            "ipopt.bound_relax_factor": 0.0, "ipopt.honor_original_bounds": "yes",
            "ipopt.max_wall_time": NUMERIC_WALL_S, "error_on_fail": False}
    return ca.nlpsol(f"axis_ik_{chain.name}", "ipopt", {"x": q, "p": P, "f": f}, opts)


def numeric_candidates(chain: Chain, p, a, d, seed, starts: int = 6) -> np.ndarray:
    """Numerical candidates (S, n): IPOPT from the seed and deterministic restarts, the
    posture weight 1e-4 / rad first, then 0 from the best point (exact where reachable)."""
    solve = _nlp(chain)
    lo, hi = chain.lower, chain.upper
    rng = np.random.default_rng(0)
    X0 = [np.clip(seed, lo, hi)] + list(rng.uniform(lo, hi, (starts - 1, chain.n)))
    out = []
    for x0 in X0:
        par = np.concatenate([p, a, d, seed, [1.0, 1.0, 1e-4]])
        r = solve(x0=x0, p=par, lbx=lo, ubx=hi)
        par[-1] = 0.0
        r = solve(x0=np.asarray(r["x"]).ravel(), p=par, lbx=lo, ubx=hi)
        x = np.asarray(r["x"]).ravel()
        out.append(x)
        pe, ae = axis_residuals(chain, x[None], p, a, d)
        if pe[0] < 1e-10 and ae[0] < 1e-10:
            break
    return np.array(out)


# --------------------------------------------------------------------------- public API

def solve_axis_ik(chain: Chain, position, axis, direction, seed=None, *, pos_tol: float = 1e-6,
                  rot_tol: float = 1e-6, numeric_fallback: bool = True) -> IKResult:
    """IK of ``chain`` for a hand point and one hand axis pointing along a direction.

    position (3,) m in the robot base frame; axis: a name of :data:`AXIS_NAMES` or a unit
    vector (3,) in the tool frame; direction (3,) in the base frame (normalized here); seed
    (n,) rad (default home, clipped into the limits). The rotation about the axis is free: for
    ``fingers`` the forearm roll keeps the seed's value. Returns an :class:`IKResult` whose
    ``rot_err`` is the angle (rad) between the hand axis and the direction; ``reason`` says
    why an unreachable target is (with the nearest reachable direction). Never raises for a
    well-formed target.
    """
    t0 = time.perf_counter()
    a = hand_axis(chain, axis) if isinstance(axis, str) else np.asarray(axis, float)
    p = np.asarray(position, float).reshape(3)
    d = np.asarray(direction, float).reshape(3)
    nd = float(np.linalg.norm(d))
    if not np.all(np.isfinite(d)) or nd < 1e-9:
        raise InputError("the axis direction must be a non-zero vector", path="direction")
    d = d / nd
    seed = (np.clip(np.zeros(chain.n), chain.lower, chain.upper) if seed is None
            else np.asarray(seed, float).reshape(chain.n))
    kind = axis_kind(chain, a)
    try:
        m = an.chain_model(chain)
    except an.NotApplicable:
        m = None
    closed = m is not None and m.kind != "waist" and kind != "oblique"
    best: tuple | None = None            # (q, pos_err, axis_err, inside, method)

    def consider(Q: np.ndarray, method: str) -> bool:
        nonlocal best
        if not Q.shape[0]:
            return False
        pe, ae = axis_residuals(chain, Q, p, a, d)
        i, inside = _pick(chain, Q, seed, pe, ae, pos_tol, rot_tol)
        ok = inside and pe[i] <= pos_tol and ae[i] <= rot_tol
        exact = pe[i] <= pos_tol and ae[i] <= rot_tol
        if best is None or ok or (exact and not (best[1] <= pos_tol and best[2] <= rot_tol)) \
                or (not exact and pe[i] + ae[i] < best[1] + best[2]):
            best = (Q[i].copy(), float(pe[i]), float(ae[i]), bool(inside), method)
        return ok

    ok = False
    if closed:
        # The seed's waist first (nearest the seed), then the waist grid (7-DOF).
        for grid in ((False, True) if m.kind == "waist_arm" else (False,)):
            ok = consider(_closed_form(chain, m, p, a, d, kind, seed, grid), "analytic")
            if ok:
                break
    reach = None
    if not ok and closed and m.kind == "arm":
        # The 5-DOF arm's candidates are complete (every swivel root and branch): no search
        # can do better. If none is exact, solve the nearest reachable direction instead.
        if best is None or best[1] > pos_tol or best[2] > rot_tol:
            reach = axis_reach(chain, p, a, d, seed)
            if not reach.reachable:
                Qn = _closed_form(chain, m, p, a, reach.direction, kind, seed, False)
                if Qn.shape[0]:
                    pe, ae = axis_residuals(chain, Qn, p, a, reach.direction)
                    i, inside = _pick(chain, Qn, seed, pe, ae, pos_tol, rot_tol)
                    pe2, ae2 = axis_residuals(chain, Qn[i:i + 1], p, a, d)
                    best = (Qn[i].copy(), float(pe2[0]), float(ae2[0]), bool(inside),
                            "analytic")
    elif not ok and numeric_fallback:
        consider(numeric_candidates(chain, p, a, d, seed), "numeric")
    if best is None:
        consider(seed[None].copy(), "none")
    q, pe, ae, inside, method = best
    success = bool(inside and pe <= pos_tol and ae <= rot_tol)
    failure = None
    if not success:
        if pe <= pos_tol and ae <= rot_tol:
            failure = IKFailure("outside_limits", pe, ae)
        elif reach is not None and not reach.reachable:
            failure = IKFailure("axis_unreachable", pe, float(reach.angle))
        else:
            failure = IKFailure("unreachable", pe, ae)
    return IKResult(q=q, success=success, method=method, pos_err=pe, rot_err=ae,
                    within_limits=inside, iterations=0, time_s=time.perf_counter() - t0,
                    failure=failure)
