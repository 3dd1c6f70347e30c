"""The path stage's working state: one hand (its chain, columns in the full q and waypoints), the
problem over all hands (:class:`PathProblem`), knots and segment plans, and the helpers on
them (hand poses by FK, the arm's singularity sines, the joint metric, the ready posture).
Angles rad, lengths m, robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from armplan.errors import InputError
from armplan.model.kinematics import fk_rp
from armplan.model.robot import Chain
from armplan.path.geometry import Segment
from armplan.path.options import Kind, PathOptions, Waypoint


# --------------------------------------------------------------------------- internals

@dataclass
class Hand:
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
class Knot:
    seg: int  # index into the segment list
    u: float
    q: np.ndarray


@dataclass
class SegPlan:
    """What the segment leading to waypoint ``index`` commands, per hand (None: joint move)."""

    index: int  # waypoint index it leads to
    kind: Kind
    start_label: str
    geo: list[Segment | None]
    tol_pos: list[float]
    tol_rot: list[float]
    tol_roll: list[float | None] | None = None  # per hand: rad about the fingers, or None

    def roll_tol(self, i: int) -> float | None:
        """Hand i's tolerance on the rotation about the fingers (None: not split)."""
        return None if self.tol_roll is None else self.tol_roll[i]


@dataclass
class PathProblem:
    name: str
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    hands: list[Hand]
    options: PathOptions
    ik_method: list[str] = field(default_factory=list)
    avoid: object | None = None  # armplan.path.avoid.Avoidance, or None: no collision model

    @property
    def nq(self) -> int:
        return self.lower.shape[0]


def _arm_joint(chain: Chain, suffix: str) -> tuple[int | None, float]:
    for i, row in enumerate(chain.joint_rows):
        if row.name.endswith(suffix):
            return i, row.theta
    return None, 0.0


def make_hand(label: str, chain: Chain, cols: np.ndarray, wps: Sequence[Waypoint]) -> Hand:
    i2, o2 = _arm_joint(chain, "shoulder_b")
    i4, o4 = _arm_joint(chain, "elbow_b")
    for k, w in enumerate(wps):
        if not isinstance(w, Waypoint):
            raise InputError(f"expected a Waypoint, got {type(w).__name__}",
                             path=f"waypoints[{k}]")
    return Hand(label=label, chain=chain, cols=np.asarray(cols, dtype=int), waypoints=list(wps),
                 th2=None if i2 is None else int(cols[i2]),
                 th4=None if i4 is None else int(cols[i4]), off2=o2, off4=o4)


def side_of(chain: Chain) -> str:
    """'right' or 'left' for an arm chain (the label of its hand), else the chain's name."""
    for side in ("right", "left"):
        if chain.name.startswith(side):
            return side
    return chain.name


def fmt_point(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in p) + ")"


def hand_poses(hand: Hand, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hand rotations (M, 3, 3) and positions (M, 3) for full configurations Q (M, nq)."""
    return fk_rp(hand.chain, np.atleast_2d(Q)[:, hand.cols])


def arm_sines(hand: Hand, Q: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """sin th2 and sin th4 (M,) of the hand's arm for Q (M, nq) (None if the chain lacks them)."""
    Q = np.atleast_2d(Q)
    s2 = None if hand.th2 is None else np.sin(Q[:, hand.th2] + hand.off2)
    s4 = None if hand.th4 is None else np.sin(Q[:, hand.th4] + hand.off4)
    return s2, s4


def _torso_columns(prob: PathProblem) -> np.ndarray:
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


def joint_metric(prob: PathProblem) -> np.ndarray:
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


def ready_posture(prob: PathProblem) -> np.ndarray:
    """A seed away from the home singularities: upper arm forward, elbow bent (rad)."""
    q = np.zeros(prob.nq)
    for h in prob.hands:
        if h.th2 is not None:
            q[h.th2] = -0.6
        if h.th4 is not None:
            q[h.th4] = -1.4
    return np.clip(q, prob.lower + 1e-3, prob.upper - 1e-3)
