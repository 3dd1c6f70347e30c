"""From knots to the joint path (:func:`assemble_path`): the path parameter s, the C2 spline over
it, the fine resampling with knots inserted where the spline leaves the tolerance or the
limits, and the report computed on that resampling. Angles rad, lengths m.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from armplan.errors import InputError, PlanningError
from armplan.model.kinematics import jacobian, manipulability, rotation_angle
from armplan.path.figures import (AvoidanceFigures, BranchChange, HandFigures, PathPoint,
                                  SegmentFigures)
from armplan.path.geometry import axis_angles, deviation_parts
from armplan.path.hands import Knot, PathProblem, SegPlan, arm_sines, hand_poses, ready_posture
from armplan.path.jointpath import JointPath, PathReport
from armplan.path.planner import Planner

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- assembly

def _s_of(prob: PathProblem, Q: np.ndarray) -> np.ndarray:
    """Path parameter at knots Q (K, nq), normalised to [0, 1] (see the module docstring)."""
    d2 = (prob.options.joint_length_scale ** 2) * np.sum(np.diff(Q, axis=0) ** 2, axis=1)
    for h in prob.hands:
        _, p = hand_poses(h, Q)
        d2 = d2 + np.sum(np.diff(p, axis=0) ** 2, axis=1)
    ds = np.sqrt(d2)
    ds = np.maximum(ds, 1e-12)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    return s / s[-1]


@dataclass
class _Fine:
    s: np.ndarray  # (M,)
    Q: np.ndarray  # (M, nq)
    interval: np.ndarray  # (M,) knot interval index of each sample
    ratio: np.ndarray  # (M,) worst deviation in tolerances (0 on joint moves)
    dp: np.ndarray  # (M, hands) m
    dr: np.ndarray  # (M, hands) rad (for an axis target, that axis' angle)
    dt: np.ndarray | None = None  # (M, hands) rad: rotation about the fingers, where split


def _evaluate(prob: PathProblem, segs: list[SegPlan], knots: list[Knot], path: JointPath) -> _Fine:
    m = prob.options.resample
    K = len(knots)
    t = np.arange(m) / m
    s_k = path.s
    s = (s_k[:-1, None] + t[None, :] * np.diff(s_k)[:, None]).ravel()
    s = np.concatenate([s, [s_k[-1]]])
    interval = np.concatenate([np.repeat(np.arange(K - 1), m), [K - 2]])
    Q = path(s)
    H = len(prob.hands)
    dp = np.zeros((s.shape[0], H))
    dr = np.zeros((s.shape[0], H))
    dt = np.zeros((s.shape[0], H))
    ratio = np.zeros(s.shape[0])
    seg_of = np.array([knots[i + 1].seg for i in range(K - 1)])[interval]
    u_a = np.array([knots[i].u if knots[i].seg == knots[i + 1].seg else 0.0
                    for i in range(K - 1)])
    u_b = np.array([knots[i + 1].u for i in range(K - 1)])
    frac = (s - s_k[interval]) / np.diff(s_k)[interval]  # s_k strictly increasing
    u_lin = u_a[interval] + frac * (u_b - u_a)[interval]
    for j in np.unique(seg_of):
        sel = np.flatnonzero(seg_of == j)
        sp = segs[j]
        for i, h in enumerate(prob.hands):
            g = sp.geo[i]
            if g is None:
                continue
            R, p = hand_poses(h, Q[sel])
            a, b, c = deviation_parts(g, p, R, u_lin[sel])
            dp[sel, i], dr[sel, i], dt[sel, i] = a, b, c
            ratio[sel] = np.maximum(ratio[sel], np.maximum(a / sp.tol_pos[i], b / sp.tol_rot[i]))
            tl = sp.roll_tol(i)
            if tl:
                ratio[sel] = np.maximum(ratio[sel], c / tl)
    return _Fine(s=s, Q=Q, interval=interval, ratio=ratio, dp=dp, dr=dr, dt=dt)


def assemble_path(prob: PathProblem, q_start: np.ndarray | None) -> JointPath:
    t0 = time.perf_counter()
    o = prob.options
    pl = Planner(prob)
    nwp = len(prob.hands[0].waypoints)
    if nwp == 0:
        raise InputError("at least one waypoint is needed", path="waypoints")
    # 1. Reach check of every waypoint, each seeded by the previous solution.
    seed = q_start if q_start is not None else ready_posture(prob)
    ik_method: list[str] = []
    q_wp: list[np.ndarray] = []
    for k in range(nwp):
        qk, method = pl.waypoint_ik(k, seed)
        q_wp.append(qk)
        ik_method.append(method)
        seed = qk
    # 2. Start configuration and the segment list.
    segs: list[SegPlan] = []
    if q_start is None:
        q0 = q_wp[0]
        first, start_label = 1, pl.wn(0)
        ik_method[0] = ik_method[0] + " (start)"
    else:
        q0 = q_start
        first = 0
        at_wp0 = True
        for h, tgt in zip(prob.hands, pl._targets(0)):
            R, p = hand_poses(h, q0[None, :])
            if np.linalg.norm(p[0] - tgt.position) > tgt.tol_pos or (
                    tgt.rotation is not None and rotation_angle(R[0], tgt.rotation) > tgt.tol_rot
            ) or (tgt.direction is not None and
                  axis_angles(R, tgt.axis, tgt.direction)[0] > tgt.tol_rot):
                at_wp0 = False
        start_label = "q_start"
        if at_wp0:
            first = 1
            ik_method[0] = "q_start (already there)"
            start_label = pl.wn(0)
    pl.q_ref = np.asarray(o.posture, dtype=float) if o.posture is not None else q0.copy()
    if pl.q_ref.shape != (prob.nq,):
        raise InputError(f"posture must have {prob.nq} values", path="posture")
    knots = [Knot(0, 0.0, q0.copy())]
    q = q0.copy()
    for k in range(first, nwp):
        from_wp = None if (k == 0) else k - 1
        sp = pl.build_segment(k, q, start_label if k == first else pl.wn(k - 1), from_wp)
        si = len(segs)
        segs.append(sp)
        if sp.kind == "joint":
            new, method = pl.joint_move(si, sp, q)
            ik_method[k] = method + " (joint move target)"
        else:
            new = pl.follow(si, sp, q)
            ik_method[k] = "diffik QP (followed); reach checked by " + ik_method[k]
        if not new:
            continue
        knots.extend(new)
        q = new[-1].q
        start_label = pl.wn(k)
    if len(knots) < 2:
        # A path of one point: hold still (1e-9 rad towards the middle of each joint's
        # range, so that a joint on its limit stays within it).
        inward = np.where(q0 > 0.5 * (prob.lower + prob.upper), -1.0, 1.0)
        knots.append(Knot(0, 1.0, q0 + 1e-9 * inward))
        if not segs:
            segs.append(SegPlan(0, "joint", "q_start", [None] * len(prob.hands),
                                 [o.tol_pos] * len(prob.hands), [o.tol_rot] * len(prob.hands)))
    knots[0].seg = knots[1].seg
    # 3. Spline, fine check, refinement.
    refinements = 0
    while True:
        Qk = np.array([kn.q for kn in knots])
        path = JointPath(chain=prob.name, joint_names=prob.joint_names, s=_s_of(prob, Qk), q=Qk)
        fine = _evaluate(prob, segs, knots, path)
        lim_viol = np.any((fine.Q < prob.lower - 1e-9) | (fine.Q > prob.upper + 1e-9), axis=1)
        bad_iv = np.unique(fine.interval[(fine.ratio > 0.9) | lim_viol])
        unclear = (np.zeros(0, dtype=int) if prob.avoid is None else
                   prob.avoid.unproved_pieces(path.spline.x, path.spline.c))
        bad_iv = np.union1d(bad_iv, unclear).astype(int)
        if bad_iv.size == 0:
            break
        if refinements >= o.max_refine and unclear.size and not lim_viol.any() \
                and float(fine.ratio.max()) <= 0.9:
            iv = int(unclear[0])
            sp = segs[knots[iv + 1].seg]
            pair, d = prob.avoid.closest(path(0.5 * (path.s[iv] + path.s[iv + 1])))
            raise PlanningError(
                f"{pl.where(sp, knots[iv + 1].u)}: the joint spline could not be proved to keep "
                f"the margin {1e3 * prob.avoid.margin:.0f} mm between knots after {refinements} "
                f"rounds of knot insertion (closest pair {pair} at {1e3 * d:.1f} mm). "
                f"{pl.options_hint(sp.index)}", **pl.loc(sp.index))
        if refinements >= o.max_refine:
            over = np.maximum(fine.Q - prob.upper, prob.lower - fine.Q)
            if lim_viol.any():
                i, j = np.unravel_index(int(np.argmax(over)), over.shape)
                what = (f"joint {prob.joint_names[j]} leaves its limits by {over[i, j]:.2e} rad "
                        "between knots")
            else:
                i = int(np.argmax(fine.ratio))
                what = f"the hand leaves the tolerance ({fine.ratio[i]:.2f} x) between knots"
            iv = fine.interval[i]
            sp = segs[knots[iv + 1].seg]
            raise PlanningError(
                f"{pl.where(sp, knots[iv + 1].u)}: {what} of the joint spline after "
                f"{refinements} rounds of knot insertion. {pl.options_hint(sp.index)}",
                **pl.loc(sp.index))
        refinements += 1
        new_knots: list[Knot] = []
        bad = set(int(b) for b in bad_iv)
        for i in range(len(knots) - 1):
            new_knots.append(knots[i])
            if i not in bad:
                continue
            ka, kb = knots[i], knots[i + 1]
            sp = segs[kb.seg]
            ua = ka.u if ka.seg == kb.seg else 0.0
            um = 0.5 * (ua + kb.u)
            if sp.kind == "joint":
                qm = 0.5 * (ka.q + kb.q)
            else:
                s_mid = 0.5 * (path.s[i] + path.s[i + 1])
                r = pl.tracker.converge(path(s_mid), pl.seg_targets(sp, um), None,
                                        accuracy=0.02, max_iter=12, posture_iters=0)
                qm = r.q if r.converged else 0.5 * (ka.q + kb.q)
            new_knots.append(Knot(kb.seg, um, qm))
        new_knots.append(knots[-1])
        knots = new_knots
    report = replace(_report(prob, segs, knots, path, fine, pl, ik_method, refinements),
                     solve_time_s=time.perf_counter() - t0)
    log.info("path %s: %d knots, max deviation %.3g mm / %.3g deg, %.3f s", prob.name,
             len(knots), report.max_position_deviation_m * 1e3,
             math.degrees(report.max_orientation_deviation_rad), report.solve_time_s)
    return JointPath(chain=path.chain, joint_names=path.joint_names, s=path.s, q=path.q,
                     bc_type=path.bc_type, knot_segment=tuple(segs[k.seg].index for k in knots),
                     knot_u=tuple(k.u for k in knots), report=report)


def _report(prob: PathProblem, segs: list[SegPlan], knots: list[Knot], path: JointPath,
            fine: _Fine, pl: Planner, ik_method: list[str], refinements: int) -> PathReport:
    o = prob.options
    names = prob.joint_names
    Q = fine.Q
    steps = np.abs(np.diff(Q, axis=0))
    kstep = np.abs(np.diff(path.q, axis=0))
    dlim = np.minimum(Q - prob.lower, prob.upper - Q)
    i_lim = np.unravel_index(int(np.argmin(dlim)), dlim.shape)
    seg_of = np.array([knots[i + 1].seg for i in range(len(knots) - 1)])[fine.interval]

    def where(i: int) -> PathPoint:
        iv = int(fine.interval[i])
        sp = segs[seg_of[i]]
        ka, kb = knots[iv], knots[iv + 1]
        ua = ka.u if ka.seg == kb.seg else 0.0
        span = path.s[iv + 1] - path.s[iv]
        f = (fine.s[i] - path.s[iv]) / span if span > 0 else 0.0
        return PathPoint(s=float(fine.s[i]), segment=sp.index, kind=sp.kind,
                         fraction=float(ua + f * (kb.u - ua)))

    per_seg = []
    knots_per_seg = np.bincount([k.seg for k in knots[1:]], minlength=len(segs))  # O(K)
    for j, sp in enumerate(segs):
        sel = seg_of == j
        roll = None
        if sp.tol_roll is not None and any(t is not None for t in sp.tol_roll):
            roll = float(fine.dt[sel].max()) if sel.any() else 0.0
        per_seg.append(SegmentFigures(
            waypoint=sp.index, kind=sp.kind, start=sp.start_label,
            max_position_deviation_m=float(fine.dp[sel].max()) if sel.any() else 0.0,
            max_orientation_deviation_rad=float(fine.dr[sel].max()) if sel.any() else 0.0,
            orientation=_orientation_kind(sp), knots=int(knots_per_seg[j]),
            max_roll_deviation_rad=roll))
    hands: dict[str, HandFigures] = {}
    branch_changes = []
    Qk = path.q
    for h in prob.hands:
        J = jacobian(h.chain, Q[:, h.cols])
        w_pos = manipulability(J[:, :3, :])
        w_full = manipulability(J) if h.chain.n >= 6 else np.zeros(Q.shape[0])
        s2, s4 = arm_sines(h, Q)
        sing: dict[str, Any] = {}
        branch = {}
        for key, s, col in (("shoulder", s2, h.th2), ("elbow", s4, h.th4)):
            if s is None:
                continue
            sing[f"min_abs_sin_th{'2' if key == 'shoulder' else '4'}"] = float(np.abs(s).min())
            sing[f"at_min_{key}"] = where(int(np.argmin(np.abs(s))))
            branch[key] = "+" if s[0] >= 0 else "-"
            sk = np.sign(np.sin(Qk[:, col] + (h.off2 if key == "shoulder" else h.off4)))
            for i in np.flatnonzero(sk[1:] * sk[:-1] < 0):
                kb = knots[i + 1]
                branch_changes.append(BranchChange(
                    hand=h.label, joint=names[col], singularity=key,
                    segment=segs[kb.seg].index, fraction=kb.u, s=float(path.s[i + 1])))
        s_dist = [sing.get("min_abs_sin_th2", 1.0), sing.get("min_abs_sin_th4", 1.0)]
        hands[h.label] = HandFigures(
            chain=h.chain.name, min_manipulability_position=float(w_pos.min()),
            min_manipulability_full=float(w_full.min()),
            at_min_manipulability=where(int(np.argmin(w_pos))), branch_at_start=branch,
            min_singularity_distance=float(min(s_dist)), **sing)
    avoidance = None
    if prob.avoid is not None:
        av = prob.avoid
        c = av.clearance(fine.Q)
        i = int(np.argmin(c))
        pair, _ = av.closest(fine.Q[i])
        avoidance = AvoidanceFigures(
            margin_m=av.margin, pairs_checked=len(av.clearance.pairs),
            min_clearance_m=float(c[i]), at_min_clearance=where(i), pair=pair,
            proof="every cubic piece of q(s) proved to keep the margin (conservative "
                  "advancement with per-pair Lipschitz bounds)",
            joint_moves=tuple(av.moves))
    roll = float(fine.dt.max()) if any(e.max_roll_deviation_rad is not None
                                       for e in per_seg) else None
    return PathReport(
        parameter=("s: cumulative sqrt(|dp_hand|^2 + (rho |dq|)^2) over the knots, rho = "
                   f"{o.joint_length_scale} m/rad, normalised to [0, 1]"),
        chain=prob.name,
        knots=len(knots),
        fine_samples=int(fine.s.shape[0]),
        refinements=refinements,
        max_position_deviation_m=float(fine.dp.max()),
        max_orientation_deviation_rad=float(fine.dr.max()),
        at_max_deviation=where(int(np.argmax(fine.ratio))),
        max_deviation_ratio=float(fine.ratio.max()),
        max_joint_step_rad=float(steps.max()) if steps.size else 0.0,
        max_joint_step_joint=names[int(np.argmax(steps.max(axis=0)))] if steps.size else "",
        max_knot_step_rad=float(kstep.max()) if kstep.size else 0.0,
        joint_step_bound_rad=float(o.max_joint_step),
        min_limit_distance_rad=float(dlim.min()),
        min_limit_distance_joint=names[int(i_lim[1])],
        singularity_option=o.singularity,
        hands=hands,
        branch_changes=tuple(branch_changes),
        ik_method=tuple(ik_method),
        segments=tuple(per_seg),
        qp_solves=pl.tracker.solves + pl.solver.solves,
        orientation_targets=tuple(sorted({e.orientation for e in per_seg} - {""})),
        avoidance=avoidance,
        max_roll_deviation_rad=roll,
    )


def _orientation_kind(sp: SegPlan) -> str:
    """What a segment's orientation deviation measures: "" (none commanded), "rotation" (the
    rotation angle), "rotation, roll apart" (the fingers' direction, the roll about them
    reported apart) or "<axis> axis" (an axis target: that axis' direction)."""
    kinds = set()
    for i, g in enumerate(sp.geo):
        if g is None:
            continue
        if g.axis_track is not None:
            kinds.add(f"{g.axis_track.name} axis")
        elif g.R1 is not None:
            kinds.add("rotation, roll apart" if sp.roll_tol(i) else "rotation")
    return ", ".join(sorted(kinds))
