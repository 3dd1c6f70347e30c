"""From Cartesian waypoints of the hand(s) to a continuous joint path q(s).

Entry points: :func:`plan_path` (one chain, e.g. ``right`` (7 joints with the waist) or
``right_arm`` (5)) and :func:`plan_path_both` (both hands, 12 joints in ``robot.joint_names``
order, one shared waist). Both return a :class:`armplan.path.jointpath.JointPath` whose ``info``
holds the report (see :func:`plan_path` for its keys).

How a path is made
------------------
1. Every waypoint is checked for reach first (IK: ``armplan.ik.solve_ik`` when that module is
   present, else the differential IK of :mod:`armplan.path.diffik` iterated from seeds); an
   unreachable one raises :class:`~armplan.errors.UnreachableError` naming it and by how much.
2. Each segment (``kind`` of the waypoint it leads to) is followed:

   * ``"line"``: straight line, orientation by slerp; ``"arc"``: circular arc (centre, normal
     and angle, or a via point), orientation by slerp; ``"curve"``: a Bezier curve through
     ``ctrl`` (the corner blends of :mod:`armplan.path.blend`). Followed by the differential-IK QP
     (OSQP), each sample seeded by the previous one: no branch can change except by moving
     continuously through a singularity. Samples are placed adaptively: a step is accepted
     only if the IK converges, no joint moves more than its step bound (and no QP iteration
     had to hold a joint at its step bound and move others in its place, unless samples are
     already 64 times shorter than the longest), and the hand, with the joints interpolated
     linearly between the two samples, stays within half the tolerance of the commanded
     segment. Redundancy (the waist, the elbow swivel) is resolved in the metric
     ``PathOptions.joint_weights`` (the waist is expensive), with a null-space posture step
     towards ``PathOptions.posture`` on every sample.
   * ``"joint"``: a free joint-space move (straight line in q) to an IK solution of the
     waypoint near the current configuration.
3. The knots become a C2 cubic spline over the path parameter ``s`` (see below), which is then
   resampled finely (``PathOptions.resample`` points per knot interval); intervals where the
   spline leaves the tolerance or the joint limits get a knot inserted, up to
   ``PathOptions.max_refine`` rounds. The report is computed on that fine resampling.

Path parameter
--------------
``s`` is the cumulative length ``sum sqrt(|dp|^2 + (rho |dq|)^2)`` over the knots, with ``dp``
the hand displacement (m, summed over hands) and ``dq`` the joint displacement (rad, 2-norm),
``rho = PathOptions.joint_length_scale`` (m/rad), normalised to [0, 1]. It is the hand's
Cartesian arc length wherever the hand moves, and stays strictly increasing where it barely
does (joint-space moves, turning in place, singularity crossings).
"""

from __future__ import annotations

import importlib
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Literal, Sequence

import numpy as np

from armplan.path.diffik import ConvergeResult, DiffIK, HandTarget
from armplan.errors import InputError, PlanningError, UnreachableError
from armplan.path.geometry import (ArcSegment, BezierSegment, LineSegment, Segment, arc_about,
                              arc_through, deviation, sample_count)
from armplan.path.jointpath import JointPath
from armplan.model.kinematics import (fk_rp, jacobian, manipulability, matrix_from_quat,
                                rotation_angle)
from armplan.model.robot import Chain, Robot, rpy_matrix

log = logging.getLogger(__name__)

Kind = Literal["line", "joint", "arc", "curve"]


# --------------------------------------------------------------------------- public types

@dataclass
class Waypoint:
    """A target of the hand, in the robot base frame (x forward, y left, z up).

    position: (3,) m. rotation: the hand (tool frame) orientation, as a (3, 3) matrix, a
    quaternion (4,) (w, x, y, z), or roll-pitch-yaw (3,) rad (R = Rz(yaw) Ry(pitch) Rx(roll));
    None commands position only. tol_pos (m) and tol_rot (rad): tolerances of this waypoint
    and of the segment leading to it (None: the PathOptions values).
    kind: how the hand gets here from the previous waypoint: "line" (straight, orientation by
    slerp), "arc" (circular: ``centre`` (3,) m, ``normal`` (3,) and ``angle`` rad about it,
    or a ``via`` point (3,) m), "joint" (a free joint-space move), "curve" (a Bezier curve
    with the interior control points ``ctrl`` (K, 3) m). ``name``: what messages call it
    (default "waypoint <index>"; blended corners name their extra points).
    """

    position: Sequence[float] | np.ndarray
    rotation: Sequence[Any] | np.ndarray | None = None
    tol_pos: float | None = None
    tol_rot: float | None = None
    kind: Kind = "line"
    centre: Sequence[float] | np.ndarray | None = None
    normal: Sequence[float] | np.ndarray | None = None
    angle: float | None = None
    via: Sequence[float] | np.ndarray | None = None
    name: str | None = None
    ctrl: Sequence[Sequence[float]] | np.ndarray | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=float).ravel()
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError("waypoint position must be 3 finite numbers (m)", path="position")
        self.position = p
        if self.rotation is not None:
            self.rotation = _parse_rotation(self.rotation)
        if self.kind not in ("line", "joint", "arc", "curve"):
            raise InputError(f"waypoint kind must be 'line', 'joint', 'arc' or 'curve', got "
                             f"'{self.kind}'", path="kind")
        if self.kind == "curve" and self.ctrl is None:
            raise InputError("a curve needs its interior Bezier control points (ctrl)",
                             path="ctrl")
        for name in ("tol_pos", "tol_rot"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v}", path=name)
        if self.kind == "arc":
            by_axis = self.centre is not None and self.normal is not None and self.angle is not None
            if by_axis == (self.via is not None):
                raise InputError("an arc needs either centre, normal and angle, or a via point",
                                 path="kind")


def _parse_rotation(r: Any) -> np.ndarray:
    R = np.asarray(r, dtype=float)
    if R.shape == (3, 3):
        out = R
    elif R.shape == (4,):
        if not np.linalg.norm(R) > 1e-9:
            raise InputError("quaternion must be non-zero", path="rotation")
        out = matrix_from_quat(R)
    elif R.shape == (3,):
        out = rpy_matrix(*R)
    else:
        raise InputError("rotation must be a 3x3 matrix, a quaternion (w, x, y, z) or "
                         "roll-pitch-yaw (rad)", path="rotation")
    if not np.all(np.isfinite(out)) or np.abs(out.T @ out - np.eye(3)).max() > 1e-6 \
            or np.linalg.det(out) < 0:
        raise InputError("rotation matrix is not a proper rotation", path="rotation")
    return out


@dataclass
class PathOptions:
    """Options of the path stage. Lengths in m, angles in rad.

    tol_pos, tol_rot: default tolerances of the hand's deviation from the commanded segments.
    max_joint_step: largest joint change (rad) between consecutive knots; each joint's bound is
        this times its velocity limit over the fastest joint's (the geometric form of the
        velocity limits; the timing stage applies the limits in rad/s).
    singularity: "cross" follows a path near a shoulder (sin th2 = 0) or elbow (sin th4 = 0)
        singularity with the damped QP; "refuse" raises PlanningError when |sin th2| or
        |sin th4| of an arm drops below ``singularity_threshold`` along the path.
    posture: (nq,) rad, the null-space posture target (None: the path's start configuration);
        posture_weights (nq,) (per-joint factors of the gain, default 1), posture_gain
        (fraction of the posture error removed per sample of ``max_sample_length``).
    joint_weights: (nq,) > 0, the joint-space metric of the QP: the cost of moving each joint,
        used by the damping, the posture and its null-space projector, so that redundancy is
        resolved by the cheap joints. None: 1 for the arm joints and ``torso_weight`` for the
        joints that carry an arm (the waist: it moves the torso and both arms, and its long
        lever would otherwise make it the cheapest joint in the Euclidean minimum-norm step;
        100 makes a waist radian cost as much as 10 arm radians).
    damping: Levenberg-Marquardt damping of the QP (rad^-2, in units of normalised error).
    limit_margin: kept from the joint position limits (rad).
    max_sample_length: longest hand travel (m) between knots of a Cartesian segment.
    resample: fine samples per knot interval for the report; max_refine: rounds of knot
        insertion after the spline check.
    joint_length_scale: rho of the path parameter (m/rad), see the module docstring.
    use_ik_module: use ``armplan.ik.solve_ik`` for waypoint IK when it is importable.
    ik_restarts: random seeds tried by the built-in waypoint IK; seed: their RNG seed.
    """

    tol_pos: float = 1e-3
    tol_rot: float = math.radians(0.5)
    max_joint_step: float = 0.05
    singularity: Literal["cross", "refuse"] = "cross"
    singularity_threshold: float = 0.05
    posture: np.ndarray | None = None
    posture_weights: np.ndarray | None = None
    joint_weights: np.ndarray | None = None
    torso_weight: float = 100.0
    posture_gain: float = 0.05
    damping: float = 1e-2
    limit_margin: float = 1e-4
    max_sample_length: float = 0.02
    min_sample_length: float = 1e-6
    resample: int = 8
    max_refine: int = 6
    joint_length_scale: float = 0.1
    use_ik_module: bool = True
    ik_restarts: int = 8
    seed: int = 0

    def __post_init__(self) -> None:
        if self.singularity not in ("cross", "refuse"):
            raise InputError(f"singularity must be 'cross' or 'refuse', got '{self.singularity}'",
                             path="singularity")
        for name in ("tol_pos", "tol_rot", "max_joint_step", "max_sample_length",
                     "min_sample_length", "joint_length_scale", "torso_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v}", path=name)
        if self.resample < 2:
            raise InputError("resample must be at least 2", path="resample")


# --------------------------------------------------------------------------- internals

@dataclass
class _Hand:
    """One hand of the problem: its chain, the chain's columns in the full q, its waypoints."""

    label: str
    chain: Chain
    cols: np.ndarray
    waypoints: list[Waypoint]
    th2: int | None  # column in the full q of arm joint 2 (shoulder_b), if any
    th4: int | None  # column of arm joint 4 (elbow_b)
    off2: float = 0.0
    off4: float = 0.0


@dataclass
class _Knot:
    seg: int  # index into the segment list
    u: float
    q: np.ndarray


@dataclass
class _SegPlan:
    """What the segment leading to waypoint ``index`` commands, per hand (None: joint move)."""

    index: int  # waypoint index it leads to
    kind: str
    start_label: str
    geo: list[Segment | None]
    tol_pos: list[float]
    tol_rot: list[float]


@dataclass
class _Problem:
    name: str
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    hands: list[_Hand]
    options: PathOptions
    ik_method: list[str] = field(default_factory=list)

    @property
    def nq(self) -> int:
        return self.lower.shape[0]


def _arm_joint(chain: Chain, suffix: str) -> tuple[int | None, float]:
    for i, row in enumerate(chain.joint_rows):
        if row.name.endswith(suffix):
            return i, row.theta
    return None, 0.0


def _make_hand(label: str, chain: Chain, cols: np.ndarray, wps: Sequence[Waypoint]) -> _Hand:
    i2, o2 = _arm_joint(chain, "shoulder_b")
    i4, o4 = _arm_joint(chain, "elbow_b")
    for k, w in enumerate(wps):
        if not isinstance(w, Waypoint):
            raise InputError(f"expected a Waypoint, got {type(w).__name__}",
                             path=f"waypoints[{k}]")
    return _Hand(label=label, chain=chain, cols=np.asarray(cols, dtype=int), waypoints=list(wps),
                 th2=None if i2 is None else int(cols[i2]),
                 th4=None if i4 is None else int(cols[i4]), off2=o2, off4=o4)


def _side(chain: Chain) -> str:
    """'right' or 'left' for an arm chain (the label of its hand), else the chain's name."""
    for side in ("right", "left"):
        if chain.name.startswith(side):
            return side
    return chain.name


def _fmt(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in p) + ")"


def _hand_poses(hand: _Hand, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand rotations (M, 3, 3) and positions (M, 3) for full configurations Q (M, nq)."""
    return fk_rp(hand.chain, np.atleast_2d(Q)[:, hand.cols])


def _sing(hand: _Hand, Q: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """sin th2 and sin th4 (M,) of the hand's arm for Q (M, nq) (None if the chain lacks them)."""
    Q = np.atleast_2d(Q)
    s2 = None if hand.th2 is None else np.sin(Q[:, hand.th2] + hand.off2)
    s4 = None if hand.th4 is None else np.sin(Q[:, hand.th4] + hand.off4)
    return s2, s4


def _torso_columns(prob: _Problem) -> np.ndarray:
    """Columns (in the full q) of the joints that carry an arm rather than belong to it: the
    joints of each hand's chain before its shoulder (``*shoulder_a``, else the joint before
    ``*shoulder_b``), i.e. the waist. Empty for a chain without an arm."""
    cols: set[int] = set()
    for h in prob.hands:
        names = [r.name for r in h.chain.joint_rows]
        first = next((i for i, nm in enumerate(names) if nm.endswith("shoulder_a")), None)
        if first is None:
            i2, _ = _arm_joint(h.chain, "shoulder_b")
            first = None if i2 is None else max(i2 - 1, 0)
        if first is not None:
            cols.update(int(c) for c in h.cols[:first])
    return np.array(sorted(cols), dtype=int)


def _joint_metric(prob: _Problem) -> np.ndarray:
    """The joint-space metric of the QP (nq,): ``options.joint_weights`` if given, else 1 for
    every joint and ``options.torso_weight`` for the torso joints (see :func:`_torso_columns`)."""
    o = prob.options
    if o.joint_weights is not None:
        m = np.asarray(o.joint_weights, dtype=float).ravel()
        if m.shape != (prob.nq,) or not np.all(np.isfinite(m) & (m > 0)):
            raise InputError(f"joint_weights must be {prob.nq} positive numbers",
                             path="joint_weights")
        return m
    m = np.ones(prob.nq)
    m[_torso_columns(prob)] = o.torso_weight
    return m


def _ready_posture(prob: _Problem) -> np.ndarray:
    """A seed away from the home singularities: upper arm forward, elbow bent (rad)."""
    q = np.zeros(prob.nq)
    for h in prob.hands:
        if h.th2 is not None:
            q[h.th2] = -0.6
        if h.th4 is not None:
            q[h.th4] = -1.4
    return np.clip(q, prob.lower + 1e-3, prob.upper - 1e-3)


class _Planner:
    def __init__(self, prob: _Problem):
        self.p = prob
        o = prob.options
        self.o = o
        vel_ratio = prob.velocity / np.max(prob.velocity)
        self.step = o.max_joint_step * vel_ratio
        self.metric = _joint_metric(prob)
        self.tracker = DiffIK(prob.lower, prob.upper, self.step, damping=o.damping,
                              joint_weights=self.metric, posture_weights=o.posture_weights,
                              posture_gain=o.posture_gain, limit_margin=o.limit_margin)
        # Waypoint IK: bigger steps; posture only to move solutions away from the limits.
        self.solver = DiffIK(prob.lower, prob.upper, 0.25 * vel_ratio, damping=o.damping,
                             joint_weights=self.metric, posture_gain=1.0,
                             limit_margin=o.limit_margin)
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
                                  w.tol_pos or self.o.tol_pos, w.tol_rot or self.o.tol_rot))
        return out

    def _own_ik(self, targets: list[HandTarget], seed: np.ndarray) -> ConvergeResult:
        seeds = [seed, _ready_posture(self.p)]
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
        try:
            solve_ik = importlib.import_module("armplan.ik").solve_ik
        except (ImportError, AttributeError):
            return None, ""
        h = self.p.hands[0]
        w = h.waypoints[k]
        try:
            r = solve_ik(h.chain, w.position, rotation=w.rotation, seed=seed[h.cols],
                         all_solutions=True)
        except Exception as exc:  # the other module's failure must not hide ours
            log.warning("armplan.ik.solve_ik failed on waypoint %d (%s); using diffik", k, exc)
            return None, f"diffik (solve_ik raised {type(exc).__name__})"
        cands = []
        for s in (getattr(r, "solutions", None) or []):
            cands.append(np.asarray(getattr(s, "q", s), dtype=float))
        if getattr(r, "success", False) and getattr(r, "q", None) is not None:
            cands.append(np.asarray(r.q, dtype=float))
        cands = [c for c in cands if c.shape == (h.chain.n,) and np.all(np.isfinite(c))
                 and bool(h.chain.within_limits(c, 1e-9))]
        if not cands:
            return None, f"diffik (solve_ik: {getattr(r, 'reason', 'no solution')})"
        q = seed.copy()
        best = min(cands, key=lambda c: float(np.max(np.abs(c - seed[h.cols]))))
        q[h.cols] = best
        return q, "armplan.ik.solve_ik"

    def waypoint_ik(self, k: int, seed: np.ndarray) -> tuple[np.ndarray, str]:
        """An IK solution of waypoint ``k`` (all hands) near ``seed``; UnreachableError if none."""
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
                    f"{self.wn(k)}: each hand's target is reachable alone but not both with one "
                    f"waist pose (residual {r.pos_err:.3f} m, {math.degrees(r.rot_err):.1f} deg); "
                    "move the targets closer together or plan the arms separately")
            h, r = alone[0]
        else:
            h = hands[0]
        w = h.waypoints[k]
        tol_pos = w.tol_pos or self.o.tol_pos
        msg = f"{self.wn(k)} at {_fmt(w.position)}"
        if len(hands) > 1:
            msg = f"{h.label} hand " + msg
        R, p = _hand_poses(h, r.q[None, :])
        if r.pos_err > tol_pos:
            msg += f" is out of reach by {r.pos_err:.3f} m"
            if w.rotation is not None:
                msg += f" (and {math.degrees(r.rot_err):.1f} deg in orientation)"
        else:
            msg += (f" is reachable in position but its orientation is out of reach by "
                    f"{math.degrees(r.rot_err):.1f} deg")
        msg += (f" for chain '{h.chain.name}' within its joint limits (closest hand position "
                f"{_fmt(p[0])})")
        if w.rotation is not None and h.chain.n < 6:
            msg += (f"; a {h.chain.n}-DOF chain cannot reach arbitrary 6-D poses: give a position"
                    " only (rotation=None) or use the 7-DOF chain")
        return UnreachableError(msg)

    def wn(self, k: int) -> str:
        """What messages call waypoint k: its name, else "waypoint k"."""
        return self.p.hands[0].waypoints[k].name or f"waypoint {k}"

    # ---------------------------------------------------------------- segments
    def build_segment(self, k: int, q_from: np.ndarray, start_label: str,
                      from_wp: int | None) -> _SegPlan:
        """The segment leading to waypoint ``k`` from configuration ``q_from``."""
        kind = self.p.hands[0].waypoints[k].kind
        for h in self.p.hands[1:]:
            if h.waypoints[k].kind != kind:
                raise InputError(f"{self.wn(k)}: both hands must use the same kind of segment "
                                 f"(got '{kind}' and '{h.waypoints[k].kind}')",
                                 path=f"waypoints[{k}]")
        geos: list[Segment | None] = []
        tp, tr = [], []
        for h in self.p.hands:
            w = h.waypoints[k]
            tp.append(w.tol_pos or self.o.tol_pos)
            tr.append(w.tol_rot or self.o.tol_rot)
            if kind == "joint":
                geos.append(None)
                continue
            Ra, pa = _hand_poses(h, q_from[None, :])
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
                            f"the arc to {self.wn(k)} ends at {_fmt(geo.end)}, {off:.4f} m from "
                            f"the waypoint's position {_fmt(w.position)}", path=f"waypoints[{k}]")
            geos.append(geo)
        return _SegPlan(index=k, kind=kind, start_label=start_label, geo=geos, tol_pos=tp,
                        tol_rot=tr)

    def seg_targets(self, sp: _SegPlan, u: float) -> list[HandTarget]:
        out = []
        for h, g, tp, tr in zip(self.p.hands, sp.geo, sp.tol_pos, sp.tol_rot):
            if g is None:
                raise TypeError("seg_targets called on a joint-space move")
            p, R = g.pose(u)
            out.append(HandTarget(h.chain, h.cols, p, R, tp, tr))
        return out

    def interp_ratio(self, sp: _SegPlan, qa: np.ndarray, qb: np.ndarray, ua: float,
                     ub: float) -> float:
        """Worst deviation (in tolerances) of the hand(s) with q linear between qa and qb."""
        t = np.array([0.25, 0.5, 0.75])
        Q = qa[None, :] + t[:, None] * (qb - qa)[None, :]
        u = ua + t * (ub - ua)
        worst = 0.0
        for h, g, tp, tr in zip(self.p.hands, sp.geo, sp.tol_pos, sp.tol_rot):
            R, p = _hand_poses(h, Q)
            dp, dr = deviation(g, p, R, u)
            worst = max(worst, float(np.max(dp)) / tp, float(np.max(dr)) / tr)
        return worst

    def follow(self, si: int, sp: _SegPlan, q: np.ndarray) -> list[_Knot]:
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
        knots: list[_Knot] = []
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
                knots.append(_Knot(si, ub, r.q))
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
                knots.append(_Knot(si, 1.0, r1.q))
                break
        return knots

    def _pinned_within_tolerance(self, sp: _SegPlan, q: np.ndarray, r: ConvergeResult,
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

    def _where(self, sp: _SegPlan, u: float) -> str:
        frm = sp.start_label
        return f"segment {sp.index} ({sp.kind}, {frm} -> {self.wn(sp.index)}) at fraction {u:.3f}"

    def _options_hint(self, k: int) -> str:
        relax = (f"relax the orientation (rotation=None or a larger tol_rot on {self.wn(k)}), "
                 if any(h.waypoints[k].rotation is not None for h in self.p.hands) else "")
        return (f"Options: {relax}use a joint-space move there (kind='joint' on {self.wn(k)}), "
                "or change a tolerance (tol_pos, tol_rot, max_joint_step)")

    def _stuck(self, sp: _SegPlan, u: float, q: np.ndarray, r: ConvergeResult | None) -> None:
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
            s2, s4 = _sing(h, q[None, :])
            if s2 is not None and abs(s2[0]) < self.o.singularity_threshold:
                cause.append(f"the {h.label} arm is at its shoulder singularity "
                             f"(|sin th2| = {abs(s2[0]):.3f}, joint {names[h.th2]})")
            if s4 is not None and abs(s4[0]) < self.o.singularity_threshold:
                cause.append(f"the {h.label} arm is at its elbow singularity "
                             f"(|sin th4| = {abs(s4[0]):.3f}, joint {names[h.th4]})")
        if r is not None and not cause:
            big = int(np.argmax(np.abs(r.q - q) / self.step))
            if r.converged:
                cause.append(f"joint {names[big]} would need steps larger than its bound "
                             f"{self.step[big]:.4f} rad or leave the tolerance between samples")
            else:
                cause.append(f"the hand cannot follow (residual {r.pos_err * 1e3:.2f} mm, "
                             f"{math.degrees(r.rot_err):.2f} deg; joint {names[big]} moves most)")
        hp = []
        for h, g in zip(self.p.hands, sp.geo):
            if g is not None:
                hp.append(_fmt(g.pose(u)[0]))
        raise PlanningError(
            f"{self._where(sp, u)} cannot be followed without a discontinuity (hand at "
            f"{', '.join(hp)}): {'; '.join(cause) or 'no progress'}. "
            f"{self._options_hint(sp.index)}")

    def _check_singularity(self, si: int, sp: _SegPlan, u: float, q: np.ndarray) -> None:
        if self.o.singularity != "refuse":
            return
        thr = self.o.singularity_threshold
        for h in self.p.hands:
            s2, s4 = _sing(h, q[None, :])
            for what, s, col in (("shoulder", s2, h.th2), ("elbow", s4, h.th4)):
                if s is not None and abs(s[0]) < thr:
                    name = self.p.joint_names[col]
                    th = "th2" if what == "shoulder" else "th4"
                    raise PlanningError(
                        f"{self._where(sp, u)} passes the {h.label} arm's {what} singularity "
                        f"(|sin {th}| = {abs(s[0]):.3f} < singularity_threshold {thr}, "
                        f"joint {name} "
                        f"= {math.degrees(q[col]):.1f} deg) and singularity='refuse'. Options: "
                        "singularity='cross' to follow it with the damped QP, move the path away "
                        f"from it, use a joint-space move (kind='joint' on {self.wn(sp.index)}), "
                        "or lower singularity_threshold")

    def joint_move(self, si: int, sp: _SegPlan, q: np.ndarray) -> tuple[list[_Knot], str]:
        qb, method = self.waypoint_ik(sp.index, q)
        n = max(1, math.ceil(float(np.max(np.abs(qb - q) / self.step)) - 1e-9))
        knots = [_Knot(si, (i + 1) / n, q + (i + 1) / n * (qb - q)) for i in range(n)]
        return knots, method


# --------------------------------------------------------------------------- assembly

def _s_of(prob: _Problem, Q: np.ndarray) -> np.ndarray:
    """Path parameter at knots Q (K, nq), normalised to [0, 1] (see the module docstring)."""
    d2 = (prob.options.joint_length_scale ** 2) * np.sum(np.diff(Q, axis=0) ** 2, axis=1)
    for h in prob.hands:
        _, p = _hand_poses(h, Q)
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
    dr: np.ndarray  # (M, hands) rad


def _evaluate(prob: _Problem, segs: list[_SegPlan], knots: list[_Knot], path: JointPath) -> _Fine:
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
            R, p = _hand_poses(h, Q[sel])
            a, b = deviation(g, p, R, u_lin[sel])
            dp[sel, i], dr[sel, i] = a, b
            ratio[sel] = np.maximum(ratio[sel], np.maximum(a / sp.tol_pos[i], b / sp.tol_rot[i]))
    return _Fine(s=s, Q=Q, interval=interval, ratio=ratio, dp=dp, dr=dr)


def _plan(prob: _Problem, q_start: np.ndarray | None) -> JointPath:
    t0 = time.perf_counter()
    o = prob.options
    pl = _Planner(prob)
    nwp = len(prob.hands[0].waypoints)
    if nwp == 0:
        raise InputError("at least one waypoint is needed", path="waypoints")
    # 1. Reach check of every waypoint, each seeded by the previous solution.
    seed = q_start if q_start is not None else _ready_posture(prob)
    ik_method: list[str] = []
    q_wp: list[np.ndarray] = []
    for k in range(nwp):
        qk, method = pl.waypoint_ik(k, seed)
        q_wp.append(qk)
        ik_method.append(method)
        seed = qk
    # 2. Start configuration and the segment list.
    segs: list[_SegPlan] = []
    if q_start is None:
        q0 = q_wp[0]
        first, start_label = 1, pl.wn(0)
        ik_method[0] = ik_method[0] + " (start)"
    else:
        q0 = q_start
        first = 0
        at_wp0 = True
        for h, tgt in zip(prob.hands, pl._targets(0)):
            R, p = _hand_poses(h, q0[None, :])
            if np.linalg.norm(p[0] - tgt.position) > tgt.tol_pos or (
                    tgt.rotation is not None and rotation_angle(R[0], tgt.rotation) > tgt.tol_rot):
                at_wp0 = False
        start_label = "q_start"
        if at_wp0:
            first = 1
            ik_method[0] = "q_start (already there)"
            start_label = pl.wn(0)
    pl.q_ref = np.asarray(o.posture, dtype=float) if o.posture is not None else q0.copy()
    if pl.q_ref.shape != (prob.nq,):
        raise InputError(f"posture must have {prob.nq} values", path="posture")
    knots = [_Knot(0, 0.0, q0.copy())]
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
        knots.append(_Knot(0, 1.0, q0 + 1e-9 * inward))
        if not segs:
            segs.append(_SegPlan(0, "joint", "q_start", [None] * len(prob.hands),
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
        if bad_iv.size == 0:
            break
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
                f"{pl._where(sp, knots[iv + 1].u)}: {what} of the joint spline after "
                f"{refinements} rounds of knot insertion. {pl._options_hint(sp.index)}")
        refinements += 1
        new_knots: list[_Knot] = []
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
            new_knots.append(_Knot(kb.seg, um, qm))
        new_knots.append(knots[-1])
        knots = new_knots
    info = _report(prob, segs, knots, path, fine, pl, ik_method, refinements)
    info["solve_time_s"] = time.perf_counter() - t0
    log.info("path %s: %d knots, max deviation %.3g mm / %.3g deg, %.3f s", prob.name,
             len(knots), info["max_position_deviation_m"] * 1e3,
             math.degrees(info["max_orientation_deviation_rad"]), info["solve_time_s"])
    return JointPath(chain=path.chain, joint_names=path.joint_names, s=path.s, q=path.q,
                     bc_type=path.bc_type, info=info)


def _report(prob: _Problem, segs: list[_SegPlan], knots: list[_Knot], path: JointPath,
            fine: _Fine, pl: _Planner, ik_method: list[str], refinements: int) -> dict:
    o = prob.options
    names = prob.joint_names
    Q = fine.Q
    steps = np.abs(np.diff(Q, axis=0))
    kstep = np.abs(np.diff(path.q, axis=0))
    dlim = np.minimum(Q - prob.lower, prob.upper - Q)
    i_lim = np.unravel_index(int(np.argmin(dlim)), dlim.shape)
    seg_of = np.array([knots[i + 1].seg for i in range(len(knots) - 1)])[fine.interval]

    def where(i: int) -> dict:
        iv = int(fine.interval[i])
        sp = segs[seg_of[i]]
        ka, kb = knots[iv], knots[iv + 1]
        ua = ka.u if ka.seg == kb.seg else 0.0
        span = path.s[iv + 1] - path.s[iv]
        f = (fine.s[i] - path.s[iv]) / span if span > 0 else 0.0
        return {"s": float(fine.s[i]), "segment": sp.index, "kind": sp.kind,
                "fraction": float(ua + f * (kb.u - ua))}

    per_seg = []
    knots_per_seg = np.bincount([k.seg for k in knots[1:]], minlength=len(segs))  # O(K)
    for j, sp in enumerate(segs):
        sel = seg_of == j
        per_seg.append({
            "waypoint": sp.index, "kind": sp.kind, "from": sp.start_label,
            "max_position_deviation_m": float(fine.dp[sel].max()) if sel.any() else 0.0,
            "max_orientation_deviation_rad": float(fine.dr[sel].max()) if sel.any() else 0.0,
            "knots": int(knots_per_seg[j]),
        })
    hands = {}
    branch_changes = []
    Qk = path.q
    for h in prob.hands:
        J = jacobian(h.chain, Q[:, h.cols])
        w_pos = manipulability(J[:, :3, :])
        w_full = manipulability(J) if h.chain.n >= 6 else np.zeros(Q.shape[0])
        s2, s4 = _sing(h, Q)
        entry: dict[str, Any] = {
            "chain": h.chain.name,
            "min_manipulability_position": float(w_pos.min()),
            "min_manipulability_full": float(w_full.min()),
            "at_min_manipulability": where(int(np.argmin(w_pos))),
        }
        branch = {}
        for key, s, col in (("shoulder", s2, h.th2), ("elbow", s4, h.th4)):
            if s is None:
                continue
            entry[f"min_abs_sin_th{'2' if key == 'shoulder' else '4'}"] = float(np.abs(s).min())
            entry[f"at_min_{key}"] = where(int(np.argmin(np.abs(s))))
            branch[key] = "+" if s[0] >= 0 else "-"
            sk = np.sign(np.sin(Qk[:, col] + (h.off2 if key == "shoulder" else h.off4)))
            for i in np.flatnonzero(sk[1:] * sk[:-1] < 0):
                kb = knots[i + 1]
                branch_changes.append({"hand": h.label, "joint": names[col], "singularity": key,
                                       "segment": segs[kb.seg].index, "fraction": kb.u,
                                       "s": float(path.s[i + 1])})
        entry["branch_at_start"] = branch
        s_dist = [entry.get("min_abs_sin_th2", 1.0), entry.get("min_abs_sin_th4", 1.0)]
        entry["min_singularity_distance"] = float(min(s_dist))
        hands[h.label] = entry
    info = {
        "parameter": ("s: cumulative sqrt(|dp_hand|^2 + (rho |dq|)^2) over the knots, rho = "
                      f"{o.joint_length_scale} m/rad, normalised to [0, 1]"),
        "chain": prob.name,
        "knots": len(knots),
        "fine_samples": int(fine.s.shape[0]),
        "refinements": refinements,
        "max_position_deviation_m": float(fine.dp.max()),
        "max_orientation_deviation_rad": float(fine.dr.max()),
        "at_max_deviation": where(int(np.argmax(fine.ratio))),
        "max_deviation_ratio": float(fine.ratio.max()),
        "max_joint_step_rad": float(steps.max()) if steps.size else 0.0,
        "max_joint_step_joint": names[int(np.argmax(steps.max(axis=0)))] if steps.size else "",
        "max_knot_step_rad": float(kstep.max()) if kstep.size else 0.0,
        "joint_step_bound_rad": float(o.max_joint_step),
        "min_limit_distance_rad": float(dlim.min()),
        "min_limit_distance_joint": names[int(i_lim[1])],
        "singularity_option": o.singularity,
        "hands": hands,
        "branch_changes": branch_changes,
        "ik_method": ik_method,
        "segments": per_seg,
        "qp_solves": pl.tracker.solves + pl.solver.solves,
        "knot_segment": [segs[k.seg].index for k in knots],
        "knot_u": [k.u for k in knots],
    }
    return info


# --------------------------------------------------------------------------- entry points

def plan_path(chain: Chain, waypoints: Sequence[Waypoint], q_start: np.ndarray | None = None,
              options: PathOptions | None = None) -> JointPath:
    """Plan a continuous joint path of ``chain`` through Cartesian ``waypoints`` of its tool.

    q_start: (n,) rad, the configuration the path starts from (then ``waypoints[0].kind`` says
    how to get from its hand pose to waypoint 0); None starts at an IK solution of waypoint 0.
    Returns a JointPath over ``chain.joint_names``; its ``info`` holds the report, computed on
    the fine resampling of the final spline: ``max_position_deviation_m``,
    ``max_orientation_deviation_rad`` (from the commanded segments; joint moves excluded),
    ``at_max_deviation`` (segment, fraction), ``max_joint_step_rad`` (between fine samples),
    ``max_knot_step_rad`` (between knots, bounded by ``joint_step_bound_rad``),
    ``min_limit_distance_rad`` (and joint), per hand ``min_manipulability_position`` /
    ``_full``, ``min_abs_sin_th2`` / ``_th4`` (distance to the shoulder and elbow
    singularities), ``branch_at_start`` (signs of sin th2, sin th4), ``branch_changes``
    (singularities crossed), ``ik_method`` per waypoint, ``segments`` (per segment figures),
    ``solve_time_s``, ``parameter`` (what s is).

    Raises UnreachableError (a waypoint out of reach: which, by how much), PlanningError (a
    segment that cannot be followed without a discontinuity: where, why, and the options),
    InputError (malformed waypoints or options).
    """
    o = options or PathOptions()
    qs = None if q_start is None else chain.parse_q(q_start, "q_start")
    prob = _Problem(name=chain.name, joint_names=tuple(chain.joint_names), lower=chain.lower,
                    upper=chain.upper, velocity=chain.velocity,
                    hands=[_make_hand(_side(chain), chain, np.arange(chain.n), waypoints)],
                    options=o)
    return _plan(prob, qs)


def plan_path_both(robot: Robot, right_waypoints: Sequence[Waypoint],
                   left_waypoints: Sequence[Waypoint], q_start: np.ndarray | None = None,
                   options: PathOptions | None = None) -> JointPath:
    """Plan both hands at once: 12 joints in ``robot.joint_names`` order, one shared waist.

    The two lists must have the same length and the same ``kind`` at each index; segment k
    of both hands is followed with one common parameter (they start and end together).
    q_start: (12,) rad or None. The JointPath's chain is "both"; the report's ``hands`` has
    an entry per hand ("right", "left"). Errors as :func:`plan_path`.
    """
    o = options or PathOptions()
    if len(right_waypoints) != len(left_waypoints):
        raise InputError(f"right and left hands need the same number of waypoints (got "
                         f"{len(right_waypoints)} and {len(left_waypoints)})", path="waypoints")
    rows = robot.joint_rows
    lower = np.array([r.limits.lower for r in rows])
    upper = np.array([r.limits.upper for r in rows])
    vel = np.array([r.limits.velocity for r in rows])
    qs = None
    if q_start is not None:
        qs = np.asarray(q_start, dtype=float).ravel()
        if qs.shape != (robot.nq,) or not np.all(np.isfinite(qs)):
            raise InputError(f"q_start must have {robot.nq} finite values "
                             f"({', '.join(robot.joint_names)})", path="q_start")
    hands = []
    for side, wps in (("right", right_waypoints), ("left", left_waypoints)):
        ch = robot.chain(side)
        hands.append(_make_hand(side, ch, np.array(ch.joint_index), wps))
    prob = _Problem(name="both", joint_names=tuple(robot.joint_names), lower=lower, upper=upper,
                    velocity=vel, hands=hands, options=o)
    return _plan(prob, qs)


__all__ = ["Waypoint", "PathOptions", "plan_path", "plan_path_both", "ArcSegment",
           "LineSegment"]
