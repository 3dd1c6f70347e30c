"""Collision avoidance in the path stage (:class:`Avoidance`): what the planner asks of the
collision model, in the planned joints' terms.

* **IK choice**: among an IK's candidate solutions, the ones keeping the margin first, then
  the most clearance (capped, :data:`armplan.path.clearance.CLEARANCE_PREFERENCE_CAP`), then
  the nearest to the seed (:meth:`Avoidance.choose`).
* **Cartesian segments**: the differential-IK QP's collision rows
  (:meth:`Avoidance.qp_constraints`, velocity dampers, :mod:`armplan.path.diffik`).
* **Joint segments**: the straight joint move if it keeps the margin, else a planned one
  (:func:`armplan.path.jointplan.plan_joint_move`: OMPL, shortcuts, smoothing, proofs).
* **The final spline**: every cubic piece of q(s) proved clear of the margin by conservative
  advancement (:meth:`Avoidance.unproved_pieces`), the pieces that are not get knots.

All of it works on :class:`armplan.path.clearance.PlanClearance`, built once per path.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from armplan.errors import PlanningError
from armplan.path.clearance import PlanClearance, rank_solutions
from armplan.path.diffik import Clearances
from armplan.path.figures import JointMoveFigures
from armplan.path.jointplan import JointMove, MoveOptions, plan_joint_move, ppoly_clear

INFLUENCE_M = 0.05
"""Pairs closer than this above their margin get a row in the QP (m)."""
DAMPER_GAIN = 0.3
"""Fraction of the remaining clearance above the margin one QP step may close."""
QP_BUFFER_M = 0.002
"""The QP keeps each pair this much above its margin (m): the knots' spline between the QP's
samples then keeps the margin itself, with room for its proof."""
MOVE_BUDGET_S = 5.0
"""Time budget of one planned joint move (s): planning, proofs, shortcuts and smoothing."""
IK_RESTARTS = 8
"""Random collision-free seeds tried when a waypoint's IK solution does not keep the margin."""


@dataclass
class Avoidance:
    """Collision avoidance of one path: ``clearance`` over the path's joints, the margin (m),
    the seed of the joint-move planner and its time budget (s). ``moves`` collects the
    planned joint moves' figures for the report."""

    clearance: PlanClearance
    seed: int = 0
    budget_s: float = MOVE_BUDGET_S
    influence: float = INFLUENCE_M
    gain: float = DAMPER_GAIN
    buffer: float = QP_BUFFER_M
    moves: list[JointMoveFigures] = field(default_factory=list)

    @classmethod
    def build(cls, model, joint_names, q_full, *, seed: int = 0,
              budget_s: float = MOVE_BUDGET_S) -> "Avoidance":
        """From an :class:`armplan.collision.CollisionModel` (robot order q_full (nq,) rad for
        the joints the path does not move)."""
        return cls(PlanClearance(model, joint_names, q_full), seed=seed, budget_s=budget_s)

    @property
    def margin(self) -> float:
        return self.clearance.margin

    # ------------------------------------------------------------------ the stages

    def qp_constraints(self) -> Clearances:
        """The differential-IK QP's collision rows."""
        pc = self.clearance
        b = self.buffer

        def rows(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            e, G = pc.rows(q, self.influence + b)
            return e - b, G

        return Clearances(rows=rows, count=len(pc.pairs), influence=self.influence,
                          gain=self.gain, names=pc.names)

    def choose(self, candidates: list[np.ndarray], seed: np.ndarray | None) -> np.ndarray:
        """The preferred of candidate configurations (each (n,) rad; see the module doc)."""
        Q = np.array(candidates, dtype=float)
        order = rank_solutions(Q, self.clearance(Q), seed, self.margin)
        return Q[int(order[0])]

    def clear_ik(self, solver, targets, q: np.ndarray, seed: np.ndarray, lower: np.ndarray,
                 upper: np.ndarray, rng: np.random.Generator, method: str,
                 restarts: int = IK_RESTARTS) -> tuple[np.ndarray, str]:
        """``q`` if it keeps the margin, else the preferred of it and the IK solutions the QP
        ``solver`` (with its collision rows) converges to from up to ``restarts`` random
        collision-free seeds (the first clear one ends the search)."""
        need = self.margin
        if float(self.clearance(q[None])[0]) >= need:
            return q, method
        cands = [q]
        S = rng.uniform(lower, upper, (8 * restarts, q.shape[0]))
        S = S[self.clearance(S) >= need][:restarts]
        for s in S:
            r = solver.converge(s, targets, None, accuracy=0.02, max_iter=150, posture_iters=0)
            if r.converged:
                cands.append(r.q)
                if float(self.clearance(r.q[None])[0]) >= need:
                    break
        best = self.choose(cands, seed)
        return best, method if best is q else "diffik QP restarted for clearance"

    def joint_move(self, qa: np.ndarray, qb: np.ndarray, lower: np.ndarray,
                   upper: np.ndarray, step: np.ndarray, name: str) -> JointMove:
        """A joint move qa -> qb keeping the margin (PlanningError naming ``name`` if none is
        found in the budget); knots at most ``step`` (n,) rad apart."""
        pc = self.clearance
        o = MoveOptions(margin=self.margin, seed=self.seed + len(self.moves),
                        time_budget=self.budget_s, max_step=np.asarray(step, dtype=float))
        mv = plan_joint_move(qa, qb, lower, upper, pc.proof_clearance, pc.pair_lipschitz, o,
                             name=name, describe=pc.describe, is_clear=pc.is_clear,
                             exact=pc.pairwise)
        self.moves.append(JointMoveFigures(
            move=name, straight=mv.straight, planner=None if mv.straight else mv.planner,
            planning_s=mv.total_s, clearance_checks=mv.checks,
            raw_states=int(mv.raw.shape[0]), vertices=int(mv.vertices.shape[0]),
            length_rad=mv.length_rad, raw_length_rad=mv.raw_length_rad,
            min_clearance_m=mv.min_clearance, smoothed=bool(mv.info.get("smoothed"))))
        return mv

    def unproved_pieces(self, breaks: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
        """Indices of the pieces of a cubic spline q(s) (scipy PPoly layout) that could not be
        proved to keep the margin everywhere."""
        pc = self.clearance
        ok, _ = ppoly_clear(breaks, coeffs, pc.proof_clearance, pc.pair_lipschitz, self.margin)
        return np.flatnonzero(~ok)

    def closest(self, q: np.ndarray) -> tuple[str, float]:
        return self.clearance.closest(q)

    def pair_margin(self, k: int) -> float:
        """The margin (m) pair k must keep (an obstacle's own, or the problem's)."""
        pm = self.clearance.pair_margins
        return float(pm[k]) if 0 <= k < len(pm) else self.margin

    def pair_name(self, k: int) -> str:
        return self.clearance.names[k] if 0 <= k < len(self.clearance.names) else ""


def hands_apart(right: list, left: list, margin: float) -> None:
    """Refuse waypoints where the two hands are commanded closer together than the margin
    (m): their tool frames are the fingertips, on the hand shapes' surfaces, so two targets
    closer than that cannot both be reached with the hands clear of each other. ``right`` and
    ``left`` are the hands' waypoint lists (``.position`` (3,) m, ``.name``)."""
    for k, (wr, wl) in enumerate(zip(right, left)):
        d = float(np.linalg.norm(np.asarray(wr.position) - np.asarray(wl.position)))
        if d < margin:
            raise PlanningError(
                f"the right hand's target ({_fmt(wr.position)}) and the left hand's target "
                f"({_fmt(wl.position)}) are {1e3 * d:.1f} mm apart, closer than the margin "
                f"{1e3 * margin:.0f} mm (`collision.margin`): both hands cannot be there without "
                "touching; move one of them", source=wr.source or None, line=wr.line,
                path=wr.key(k, "right"))


def _fmt(p) -> str:
    return ", ".join(f"{v:.3f}" for v in np.asarray(p, dtype=float))


def move_name(index: int, frm: str, wn: str) -> str:
    """How errors call the joint move to waypoint ``index``."""
    return f"{wn} (joint move from {frm})"


__all__ = ["Avoidance", "hands_apart", "INFLUENCE_M", "DAMPER_GAIN", "MOVE_BUDGET_S",
           "QP_BUFFER_M",
           "move_name"]
