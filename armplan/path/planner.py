"""Following the segments (:class:`Planner`): reach checks of every waypoint by IK, then each
segment by the differential-IK QP with adaptive steps (line, arc, curve) or as a joint-space
move to an IK solution near the current configuration (joint). Angles rad, lengths m.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from armplan.errors import ArgumentError, ArmplanError, InputError, PlanningError, UnreachableError
from armplan.ik.api import solve_ik
from armplan.ik.axis import axis_reach, hand_axis, solve_axis_ik
from armplan.model.kinematics import quat_from_matrix
from armplan.model.urdf import matrix_to_rpy as rpy_from_matrix
from armplan.path.diffik import ConvergeResult, DiffIK, HandTarget
from armplan.path.geometry import (AxisTrack, BezierSegment, LineSegment, Segment, arc_about,
                                   arc_through, deviation_parts, sample_count, with_axis,
                                   with_roll_axis)
from armplan.path.hands import (Hand, Knot, PathProblem, SegPlan, arm_sines, fmt_point,
                                hand_poses, joint_metric, ready_posture, side_of)
from armplan.path.avoid import move_name

log = logging.getLogger(__name__)


class Planner:
    def __init__(self, prob: PathProblem):
        self.p = prob
        o = prob.options
        self.o = o
        vel_ratio = prob.velocity / np.max(prob.velocity)
        self.step = o.max_joint_step * vel_ratio
        self.metric = joint_metric(prob)
        self.avoid = prob.avoid
        rows = self.avoid.qp_constraints() if self.avoid is not None else None
        self.tracker = DiffIK(prob.lower, prob.upper, self.step, damping=o.damping,
                              joint_weights=self.metric, posture_weights=o.posture_weights,
                              posture_gain=o.posture_gain, limit_margin=o.limit_margin,
                              clearances=rows)
        # Waypoint IK: bigger steps; posture only to move solutions away from the limits.
        self.solver = DiffIK(prob.lower, prob.upper, 0.25 * vel_ratio, damping=o.damping,
                             joint_weights=self.metric, posture_gain=1.0,
                             limit_margin=o.limit_margin, clearances=rows)
        self.rng = np.random.default_rng(o.seed)
        self.q_ref: np.ndarray | None = None

    # ---------------------------------------------------------------- waypoint IK
    def _targets(self, k: int, only: list[int] | None = None) -> list[HandTarget]:
        out = []
        for i, h in enumerate(self.p.hands):
            if only is not None and i not in only:
                continue
            w = h.waypoints[k]
            out.append(HandTarget(h.chain, h.cols, w.position, w.rotation,
                                  w.tol_pos or self.o.tol_pos, w.tol_rot or self.o.tol_rot,
                                  **self._orientation_terms(h, w)))
        return out

    def _orientation_terms(self, h, w) -> dict:
        """HandTarget's axis keywords for waypoint ``w`` of hand ``h``: an axis target's tool
        axis and direction, or a rotation's fingers axis and roll tolerance."""
        if w.axis is not None:
            return {"axis": hand_axis(h.chain, w.axis), "direction": w.direction}
        roll = w.tol_roll if w.tol_roll is not None else self.o.tol_roll
        if w.rotation is not None and roll is not None:
            return {"axis": hand_axis(h.chain, "fingers"), "tol_roll": roll}
        return {}

    def _own_ik(self, targets: list[HandTarget], seed: np.ndarray) -> ConvergeResult:
        seeds = [seed, ready_posture(self.p)]
        best: ConvergeResult | None = None
        for i in range(2 + self.o.ik_restarts):
            if i < len(seeds):
                s = seeds[i]
            else:
                s = self.rng.uniform(self.p.lower, self.p.upper)
            r = self.solver.converge(s, targets, None, accuracy=0.02, max_iter=150,
                                     posture_iters=0)
            if best is None or r.ratio < best.ratio:
                best = r
            if r.converged:
                break
        return best  # type: ignore[return-value]  # the loop runs at least twice

    def _module_ik(self, k: int, seed: np.ndarray) -> tuple[np.ndarray | None, str]:
        """Try ``armplan.ik.solve_ik`` (single-chain problems only)."""
        if not self.o.use_ik_module or len(self.p.hands) != 1:
            return None, ""
        h = self.p.hands[0]
        w = h.waypoints[k]
        try:
            if w.axis is not None:
                r = solve_axis_ik(h.chain, w.position, w.axis, w.direction, seed=seed[h.cols])
            else:
                r = solve_ik(h.chain, w.position, rotation=w.rotation, seed=seed[h.cols],
                             all_solutions=True)
        except ArmplanError as exc:  # e.g. a chain without a closed form: the QP IK follows
            log.warning("armplan.ik.solve_ik failed on waypoint %d (%s); using diffik", k, exc)
            return None, f"diffik (solve_ik raised {type(exc).__name__})"
        cands = [np.asarray(s, dtype=float) for s in r.solutions]
        if r.success:
            cands.append(np.asarray(r.q, dtype=float))
        cands = [c for c in cands if c.shape == (h.chain.n,) and np.all(np.isfinite(c))
                 and bool(h.chain.within_limits(c, 1e-9))]
        if not cands:
            return None, f"diffik (solve_ik: {r.reason})"
        q = seed.copy()
        if self.avoid is not None:
            # keeps the margin, then the most clearance (capped), then the nearest to the seed
            full = [seed.copy() for _ in cands]
            for f, c in zip(full, cands):
                f[h.cols] = c
            return self.avoid.choose(full, seed), "armplan.ik.solve_ik"
        best = min(cands, key=lambda c: float(np.max(np.abs(c - seed[h.cols]))))
        q[h.cols] = best
        return q, "armplan.ik.solve_axis_ik" if w.axis is not None else "armplan.ik.solve_ik"

    def waypoint_ik(self, k: int, seed: np.ndarray) -> tuple[np.ndarray, str]:
        """An IK solution of waypoint ``k`` (all hands) near ``seed``; UnreachableError if none.
        With a collision model, one keeping the margin if the first does not (restarts)."""
        q, method = self._waypoint_ik(k, seed)
        if self.avoid is None:
            return q, method
        return self.avoid.clear_ik(self.solver, self._targets(k), q, seed, self.p.lower,
                                   self.p.upper, self.rng, method)

    def _waypoint_ik(self, k: int, seed: np.ndarray) -> tuple[np.ndarray, str]:
        targets = self._targets(k)
        q, method = self._module_ik(k, seed)
        if q is not None:
            # Polish (and check) with the QP from the analytic solution.
            r = self.solver.converge(q, targets, None, accuracy=0.02, max_iter=20,
                                     posture_iters=0)
            if r.converged:
                return self.solver.away_from_limits(r.q, targets), method
        r = self._own_ik(targets, seed)
        if r.converged:
            q = self.solver.away_from_limits(r.q, targets)
            return q, method or "diffik (QP iterated from seed)"
        raise self._unreachable(k, r)

    def _unreachable(self, k: int, r: ConvergeResult) -> UnreachableError:
        """The error explaining why waypoint ``k`` is out of reach (``r``: the best attempt)."""
        hands = self.p.hands
        if len(hands) > 1:
            alone = []
            for i, h in enumerate(hands):
                ri = self._own_ik(self._targets(k, [i]), r.q)
                if not ri.converged:
                    alone.append((h, ri))
            if not alone:
                return UnreachableError(
                    f"each hand's target is reachable alone but not both with one waist pose "
                    f"(residual {r.pos_err:.3f} m, {math.degrees(r.rot_err):.1f} deg); move the "
                    "targets closer together or plan the arms separately", **self.loc(k))
            h, r = alone[0]
        else:
            h = hands[0]
        w = h.waypoints[k]
        tol_pos = w.tol_pos or self.o.tol_pos
        msg = f"{self.what(k, h)} at {fmt_point(w.position)}"
        R, p = hand_poses(h, r.q[None, :])
        what = "orientation" if w.axis is None else f"{w.axis} direction"
        if r.pos_err > tol_pos:
            msg += f" is out of reach by {r.pos_err:.3f} m"
            if w.rotation is not None or w.axis is not None:
                msg += f" (and {math.degrees(r.rot_err):.1f} deg in {what})"
        else:
            msg += (f" is reachable in position but its {what} is out of reach by "
                    f"{math.degrees(r.rot_err):.1f} deg")
        msg += (f" for chain '{h.chain.name}' within its joint limits (closest hand position "
                f"{fmt_point(p[0])})")
        msg += self._nearest_orientation(h, w, R[0], p[0])
        if w.rotation is not None and h.chain.n < 6:
            msg += (f"; a {h.chain.n}-joint chain cannot reach arbitrary 6-D poses: remove "
                    f"`{self.key(k, h)}.orientation` (position only) or use the 7-joint chain "
                    f"(`chain: {side_of(h.chain)}`)")
        return UnreachableError(msg, **self.loc(k, h))

    def _nearest_orientation(self, h, w, R: np.ndarray, p: np.ndarray) -> str:
        """The nearest reachable orientation, in the terms the waypoint used: for an axis
        target the direction (closed form at the waypoint's position, joint limits aside;
        which chain meets it), for a quaternion or rpy the hand's closest orientation found."""
        if w.axis is not None:
            reach = axis_reach(h.chain, w.position, hand_axis(h.chain, w.axis), w.direction)
            if reach.reachable:
                return ""
            d = ", ".join(f"{x:.3f}" for x in reach.direction)
            out = (f"; the nearest {w.axis} direction the arm can reach at this position is "
                   f"[{d}], {math.degrees(reach.angle):.1f} deg away (joint limits aside)")
            if w.axis == "fingers" and h.chain.n < 6:
                out += ("; a 5-joint arm points its fingers along a direction only where the "
                        "elbow, at the forearm's length behind the hand, is the upper arm's "
                        "length from the shoulder: use the 7-joint chain (the waist moves the "
                        "shoulder) or a 'palm' / 'thumb' target")
            return out
        if w.rotation is None:
            return ""
        q = quat_from_matrix(R)
        q = q if q[0] >= 0 else -q
        rpy = rpy_from_matrix(R)
        return ("; nearest orientation found there: quat [" + ", ".join(f"{x:.4f}" for x in q)
                + "] = rpy_deg [" + ", ".join(f"{math.degrees(x):.1f}" for x in rpy) + "]")

    def wn(self, k: int) -> str:
        """What reports call waypoint k: its name, else "waypoint k"."""
        return self.p.hands[0].waypoints[k].name or f"waypoint {k}"

    # ---------------------------------------------------------------- messages
    # Every message a user can see names the problem file's keys (``waypoints[2].segment``,
    # ``path.tolerance.position``), never this module's parameters, and says where: the file,
    # line and key path of the waypoint it concerns (tests/test_path_messages.py).

    def key(self, k: int, h: Hand | None = None) -> str:
        """The problem-file key path of waypoint ``k`` of hand ``h`` (default the first)."""
        h = h or self.p.hands[0]
        return h.waypoints[k].key(k, h.label if len(self.p.hands) > 1 else None)

    def loc(self, k: int, h: Hand | None = None) -> dict:
        """Where waypoint ``k`` is in the problem file: keyword arguments of an ArmplanError."""
        h = h or self.p.hands[0]
        w = h.waypoints[k]
        return {"source": w.source or None, "line": w.line, "path": self.key(k, h)}

    def what(self, k: int, h: Hand | None = None) -> str:
        """What the message's subject is: the waypoint, or one end of its corner blend."""
        h = h or self.p.hands[0]
        name = h.waypoints[k].name or ""
        who = f"the {h.label} hand's " if len(self.p.hands) > 1 else "the "
        if name.endswith("(blend start)"):
            return who + "corner blend start (`blend`)"
        if name.endswith("(blend end)"):
            return who + "corner blend end (`blend`)"
        return who + "waypoint"

    def segment_keys(self, k: int) -> str:
        """```waypoints[k].segment: joint``` for every hand."""
        return " and ".join(f"`{self.key(k, h)}.segment: joint`" for h in self.p.hands)

    def from_key(self, sp: SegPlan) -> str:
        """Where segment ``sp`` starts, in the problem file's words."""
        return "the start (`start`)" if sp.index == 0 else f"`{self.key(sp.index - 1)}`"

    # ---------------------------------------------------------------- segments
    def build_segment(self, k: int, q_from: np.ndarray, start_label: str,
                      from_wp: int | None) -> SegPlan:
        """The segment leading to waypoint ``k`` from configuration ``q_from``."""
        kind = self.p.hands[0].waypoints[k].kind
        for h in self.p.hands[1:]:
            if h.waypoints[k].kind != kind:
                raise InputError(f"`{self.key(k)}.segment` is {kind} but "
                                 f"`{self.key(k, h)}.segment` is {h.waypoints[k].kind}: both "
                                 "hands move in lockstep, on the same type of segment",
                                 **self.loc(k))
        geos: list[Segment | None] = []
        tp, tr, tl = [], [], []
        for h in self.p.hands:
            w = h.waypoints[k]
            tp.append(w.tol_pos or self.o.tol_pos)
            tr.append(w.tol_rot or self.o.tol_rot)
            terms = self._orientation_terms(h, w)
            tl.append(terms.get("tol_roll"))
            if kind == "joint":
                geos.append(None)
                continue
            Ra, pa = hand_poses(h, q_from[None, :])
            if from_wp is not None:
                wa = h.waypoints[from_wp]
                p0 = wa.position
                R0 = wa.rotation if wa.rotation is not None else Ra[0]
            else:
                p0, R0 = pa[0], Ra[0]
            R1 = w.rotation
            if kind == "line":
                geo: Segment = LineSegment(p0, w.position, R0 if R1 is not None else None, R1)
            elif kind == "curve":
                geo = BezierSegment(np.vstack([p0, np.asarray(w.ctrl, float), w.position]),
                                    R0 if R1 is not None else None, R1)
            else:
                if w.via is not None:
                    geo = arc_through(p0, w.via, w.position, R0 if R1 is not None else None, R1)
                else:
                    geo = arc_about(p0, w.centre, w.normal, float(w.angle),
                                    R0 if R1 is not None else None, R1)
                    off = float(np.linalg.norm(geo.end - w.position))
                    if off > tp[-1]:
                        raise InputError(
                            f"the arc (`center`, `normal`, `angle_deg`) ends at "
                            f"{fmt_point(geo.end)}, {off:.4f} m from this waypoint's `position` "
                            f"{fmt_point(w.position)}", **self.loc(k, h))
            if w.axis is not None:
                a = terms["axis"]
                wa = h.waypoints[from_wp] if from_wp is not None else None
                if wa is not None and wa.axis == w.axis:
                    d0 = wa.direction
                else:  # from a rotation, or the hand as it is: that axis' direction there
                    d0 = (wa.rotation if wa is not None and wa.rotation is not None
                          else Ra[0]) @ a
                geo = with_axis(geo, AxisTrack(a, np.asarray(d0, float), w.direction, w.axis))
            elif "tol_roll" in terms:
                geo = with_roll_axis(geo, terms["axis"])
            geos.append(geo)
        return SegPlan(index=k, kind=kind, start_label=start_label, geo=geos, tol_pos=tp,
                        tol_rot=tr, tol_roll=tl)

    def seg_targets(self, sp: SegPlan, u: float) -> list[HandTarget]:
        out = []
        for h, g, tp, tr in zip(self.p.hands, sp.geo, sp.tol_pos, sp.tol_rot):
            if g is None:
                raise ArgumentError("seg_targets called on a joint-space move")
            p, R = g.pose(u)
            if g.axis_track is not None:
                d = g.axis_track.directions(np.array([u]))[0]
                out.append(HandTarget(h.chain, h.cols, p, None, tp, tr, axis=g.axis_track.axis,
                                      direction=d))
            elif g.roll_axis is not None and R is not None:
                out.append(HandTarget(h.chain, h.cols, p, R, tp, tr, axis=g.roll_axis,
                                      tol_roll=sp.roll_tol(len(out))))
            else:
                out.append(HandTarget(h.chain, h.cols, p, R, tp, tr))
        return out

    def interp_ratio(self, sp: SegPlan, qa: np.ndarray, qb: np.ndarray, ua: float,
                     ub: float) -> float:
        """Worst deviation (in tolerances) of the hand(s) with q linear between qa and qb."""
        t = np.array([0.25, 0.5, 0.75])
        Q = qa[None, :] + t[:, None] * (qb - qa)[None, :]
        u = ua + t * (ub - ua)
        worst = 0.0
        for i, (h, g, tp, tr) in enumerate(zip(self.p.hands, sp.geo, sp.tol_pos, sp.tol_rot)):
            R, p = hand_poses(h, Q)
            dp, dr, dt = deviation_parts(g, p, R, u)
            tl = sp.roll_tol(i)
            worst = max(worst, float(np.max(dp)) / tp, float(np.max(dr)) / tr,
                        float(np.max(dt)) / tl if tl else 0.0)
        return worst

    def follow(self, si: int, sp: SegPlan, q: np.ndarray) -> list[Knot]:
        """Knots (excluding the start) following Cartesian segment ``sp`` from ``q``."""
        o = self.o
        lengths = [g.length for g in sp.geo if g is not None]
        rots = [g.rotation_change for g in sp.geo if g is not None]
        L = max(max(lengths), 0.1 * max(rots), 1e-9)  # 0.1 m/rad: turning in place
        n0 = max(sample_count(g, tp, tr, o.max_sample_length)
                 for g, tp, tr in zip(sp.geo, sp.tol_pos, sp.tol_rot) if g is not None)
        du_max = 1.0 / n0
        du_min = o.min_sample_length / L
        du_sat = du_max / 64.0
        du = du_max
        u = 0.0
        knots: list[Knot] = []
        last: ConvergeResult | None = None
        while u < 1.0 - 1e-12:
            ub = min(1.0, u + du)
            r = self.tracker.converge(q, self.seg_targets(sp, ub), self.q_ref, accuracy=0.02,
                                      max_iter=12, posture_scale=(ub - u) / du_max)
            ok = r.converged
            step_ok = bool(np.all(np.abs(r.q - q) <= self.step + 1e-12))
            if step_ok and du > du_sat and r.at_step_bound is not None \
                    and r.at_step_bound.any():
                # A joint hit its step bound, so the QP moved others (the waist) in its
                # place: take a shorter sample instead, unless samples are already short.
                step_ok = False
            if ok and step_ok:
                ok = self.interp_ratio(sp, q, r.q, u, ub) <= 0.5
            else:
                ok = False
            if ok:
                self._check_singularity(si, sp, ub, r.q)
                knots.append(Knot(si, ub, r.q))
                q, u = r.q, ub
                du = min(du * 1.5, du_max)
                continue
            last = r
            du *= 0.5
            if du < du_min:
                # The waypoint itself may be reachable only with a joint on its limit: the
                # damped limit constraint keeps the tracker limit_margin away from it, so it
                # cannot get to `accuracy` of the tolerance. Within half of it, end there.
                r1 = self.tracker.converge(q, self.seg_targets(sp, 1.0), None, accuracy=0.02,
                                           max_iter=12, posture_iters=0)
                if not self._pinned_within_tolerance(sp, q, r1, u, 1.0):
                    self._stuck(sp, u, q, last)
                self._check_singularity(si, sp, 1.0, r1.q)
                knots.append(Knot(si, 1.0, r1.q))
                break
        return knots

    def _pinned_within_tolerance(self, sp: SegPlan, q: np.ndarray, r: ConvergeResult,
                                 u: float, ub: float) -> bool:
        """True when the failed step ``r`` to ``ub`` stopped against a position limit but
        still within half the tolerance, with steps in bound and the interpolation inside."""
        if not r.at_position_limit.any() or r.ratio > 0.5:
            return False
        if not np.all((r.q >= self.p.lower) & (r.q <= self.p.upper)):
            return False
        if not np.all(np.abs(r.q - q) <= self.step + 1e-12):
            return False
        return self.interp_ratio(sp, q, r.q, u, ub) <= 0.5

    def where(self, sp: SegPlan, u: float) -> str:
        """The segment and the point on it a message is about (the location says which
        waypoint the segment leads to)."""
        what = "" if self.what(sp.index).endswith("the waypoint") else \
            f" (to {self.what(sp.index)})"
        return f"the {sp.kind} segment from {self.from_key(sp)}{what} (at fraction {u:.3f})"

    def options_hint(self, k: int) -> str:
        """What the user can change in the problem file, named by its keys."""
        keys = [self.key(k, h) for h in self.p.hands
                if h.waypoints[k].rotation is not None or h.waypoints[k].axis is not None]
        relax = ("relax the orientation (remove " + " / ".join(f"`{x}.orientation`" for x in keys)
                 + " or raise " + " / ".join(f"`{x}.tolerance.orientation_deg`" for x in keys)
                 + "), " if keys else "")
        return (f"Options: {relax}make it a joint-space move ({self.segment_keys(k)}), or "
                "change `path.tolerance.position`, `path.tolerance.orientation_deg` or "
                "`path.max_joint_step_deg`")

    def _stuck(self, sp: SegPlan, u: float, q: np.ndarray, r: ConvergeResult | None) -> None:
        names = self.p.joint_names
        cause = []
        if r is not None:
            for j in np.flatnonzero(r.at_position_limit):
                lim = ("lower" if abs(r.q[j] - self.p.lower[j]) < abs(r.q[j] - self.p.upper[j])
                       else "upper")
                val = self.p.lower[j] if lim == "lower" else self.p.upper[j]
                cause.append(f"joint {names[j]} is at its {lim} limit "
                             f"({math.degrees(val):.1f} deg)")
        for h in self.p.hands:
            s2, s4 = arm_sines(h, q[None, :])
            if s2 is not None and abs(s2[0]) < self.o.singularity_threshold:
                cause.append(f"the {h.label} arm is at its shoulder singularity "
                             f"(|sin th2| = {abs(s2[0]):.3f}, joint {names[h.th2]})")
            if s4 is not None and abs(s4[0]) < self.o.singularity_threshold:
                cause.append(f"the {h.label} arm is at its elbow singularity "
                             f"(|sin th4| = {abs(s4[0]):.3f}, joint {names[h.th4]})")
        blocked = ""
        if r is not None and r.blocked_by >= 0 and self.avoid is not None:
            blocked = self.avoid.pair_name(r.blocked_by)
            cause.append(f"the clearance of {blocked} would fall below its margin "
                         f"{1e3 * self.avoid.pair_margin(r.blocked_by):.0f} mm: the commanded "
                         "hand path passes too "
                         "close to an obstacle or the body")
        if r is not None and not cause:
            big = int(np.argmax(np.abs(r.q - q) / self.step))
            if r.converged:
                cause.append(f"joint {names[big]} would need steps larger than its bound "
                             f"{self.step[big]:.4f} rad (`path.max_joint_step_deg` scaled by its "
                             "velocity limit) or leave the tolerance between samples")
            else:
                cause.append(f"the hand cannot follow (residual {r.pos_err * 1e3:.2f} mm, "
                             f"{math.degrees(r.rot_err):.2f} deg; joint {names[big]} moves most)")
        hp = []
        for h, g in zip(self.p.hands, sp.geo):
            if g is not None:
                hp.append(fmt_point(g.pose(u)[0]))
        if blocked:
            raise PlanningError(
                f"{self.where(sp, u)}: the hand's path (hand at {', '.join(hp)}) cannot be "
                f"followed keeping the margin: {'; '.join(cause)}. Options: a joint-space move "
                f"there ({self.segment_keys(sp.index)}, planned around obstacles), or another "
                "waypoint that leads the hand around it", **self.loc(sp.index))
        raise PlanningError(
            f"{self.where(sp, u)} cannot be followed without a discontinuity (hand at "
            f"{', '.join(hp)}): {'; '.join(cause) or 'no progress'}. "
            f"{self.options_hint(sp.index)}", **self.loc(sp.index))

    def _check_singularity(self, si: int, sp: SegPlan, u: float, q: np.ndarray) -> None:
        if self.o.singularity != "refuse":
            return
        thr = self.o.singularity_threshold
        for h in self.p.hands:
            s2, s4 = arm_sines(h, q[None, :])
            for what, s, col in (("shoulder", s2, h.th2), ("elbow", s4, h.th4)):
                if s is not None and abs(s[0]) < thr:
                    name = self.p.joint_names[col]
                    th = "th2" if what == "shoulder" else "th4"
                    raise PlanningError(
                        f"{self.where(sp, u)} passes the {h.label} arm's {what} singularity "
                        f"(|sin {th}| = {abs(s[0]):.3f} < {thr}, joint {name} = "
                        f"{math.degrees(q[col]):.1f} deg) and `path.singularity` is refuse. "
                        "Options: `path.singularity: cross` to follow it with the damped QP, "
                        "move the path away from it, or make it a joint-space move "
                        f"({self.segment_keys(sp.index)})", **self.loc(sp.index))

    def joint_move(self, si: int, sp: SegPlan, q: np.ndarray) -> tuple[list[Knot], str]:
        qb, method = self.waypoint_ik(sp.index, q)
        if self.avoid is not None:
            try:
                mv = self.avoid.joint_move(q, qb, self.p.lower, self.p.upper, self.step,
                                           move_name(sp.index, sp.start_label,
                                                     self.wn(sp.index)))
            except PlanningError as exc:   # the move's own words, at its waypoint's line
                if exc.source or exc.path:
                    raise
                msg = exc.message.replace("give the move more time", "give the move more "
                                          "time (`path.joint_move_budget_s`)")
                raise PlanningError(msg, **self.loc(sp.index)) from None
            Q = mv.q
            d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
            u = d / max(d[-1], 1e-300)
            knots = [Knot(si, float(u[i]), Q[i]) for i in range(1, Q.shape[0])]
            knots[-1].u = 1.0
            return knots, method + ("" if mv.straight else f", move planned by {mv.planner}")
        n = max(1, math.ceil(float(np.max(np.abs(qb - q) / self.step)) - 1e-9))
        knots = [Knot(si, (i + 1) / n, q + (i + 1) / n * (qb - q)) for i in range(n)]
        return knots, method
