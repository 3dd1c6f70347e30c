"""Clearance of a sampled trajectory: every checked pair at every sample, and a bound on what
can happen between two samples.

Why nothing passes between samples. For a point p fixed to a body moved by joints j, its
velocity is ``|dp/dt| <= sum_j |qd_j| R_j`` with ``R_j`` an upper bound of the distance of
any point of the body's shapes from joint j's origin (the sum of the joint offsets from j to
the body plus the shape's offset and bounding radius: :func:`reach_bounds`). Any time t in
``[t_k, t_k+1]`` is within dt/2 of a sample, and on the interval ``|qd_j| <= V_jk = max(|qd_j|
at both samples) + A_j dt / 2``, with ``A_j`` twice the larger of the sampled peak ``|qdd_j|``
and the joint's acceleration limit. So the two shapes of a pair move by at most
``delta_k = dt/2 sum_j V_jk (R_j,a + R_j,b)`` from the nearer sample, and the pair's distance
on the interval is at least ``min(d_k, d_k+1) - delta_k`` (distance is 1-Lipschitz in each
shape's displacement). The check reports that lower bound (``guaranteed_min_m``) and fails
when it is negative (a contact could hide between samples) as well as when any sample is
below the margin; at 1 kHz the bound is a few millimetres, below the default 1 cm margin.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from armplan.collision.model import CollisionModel


def reach_bounds(cm: CollisionModel) -> np.ndarray:
    """(nq, S) upper bound R[j, s] (m) of the distance of any point of shape s from the axis
    of robot joint j (0 where j does not move s). Shapes of infinite extent (half-spaces)
    never move (they are fixed) and get 0."""
    model = cm.model
    robot_index = {int(q): i for i, q in enumerate(cm.q_index)}
    R = np.zeros((cm.robot.nq, len(cm.shapes)))
    for si, s in enumerate(cm.shapes):
        jid = cm._joint[s.name]
        if jid == 0:
            continue
        go = cm.geom_model.geometryObjects[si]
        extent = float(np.linalg.norm(go.placement.translation)) + s.bounding_radius
        # walk up the tree: distance from each ancestor joint origin to the shape is at most
        # the offsets between the joints plus the shape's own extent
        acc = extent
        j = jid
        while j > 0:
            R[robot_index[model.joints[j].idx_q], si] = acc
            acc += float(np.linalg.norm(model.jointPlacements[j].translation))
            j = model.parents[j]
    return R


@dataclass
class ClearanceReport:
    """The clearance of a trajectory: every checked pair at every sample.

    ``distances`` (N, P) m at the samples ``t`` (N,) s; ``min_per_pair`` (P,); the overall
    minimum ``min_clearance`` of pair ``min_pair`` at ``min_time``; ``bound`` (N-1,) the largest
    displacement between samples (m, see the module docstring) and ``guaranteed_min_m`` the
    smallest clearance any time between samples can have; ``below`` per pair that went under
    its margin: (pair, first time, time of the deepest, smallest distance)."""

    pairs: list[str]
    kinds: list[str]
    margins: np.ndarray
    t: np.ndarray
    distances: np.ndarray
    bound: np.ndarray
    below: list[dict] = field(default_factory=list)
    scene: dict = field(default_factory=dict)
    """Extra JSON for the summary's collision section (the pipeline adds the PyBullet
    contacts of the simulated motion here)."""

    @property
    def samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def min_per_pair(self) -> np.ndarray:
        if self.distances.size == 0:
            return np.full(len(self.pairs), np.inf)
        return self.distances.min(axis=0)

    @property
    def _argmin(self) -> tuple[int, int]:
        if self.distances.size == 0:
            return 0, -1
        i, k = np.unravel_index(int(np.argmin(self.distances)), self.distances.shape)
        return int(i), int(k)

    @property
    def min_clearance(self) -> float:
        return float(self.distances.min()) if self.distances.size else float("inf")

    @property
    def min_pair(self) -> str:
        k = self._argmin[1]
        return self.pairs[k] if k >= 0 else ""

    @property
    def min_time(self) -> float:
        return float(self.t[self._argmin[0]]) if self.distances.size else 0.0

    @property
    def margin_m(self) -> float | None:
        """The smallest margin of the checked pairs (m), None without pairs."""
        return float(self.margins.min()) if self.margins.size else None

    @property
    def max_motion_between_samples_m(self) -> float:
        """The largest displacement bound between consecutive samples (m)."""
        return float(self.bound.max()) if self.bound.size else 0.0

    @property
    def guaranteed_min_m(self) -> float:
        """Smallest clearance possible between samples (m): min over intervals and pairs of
        ``min(d_k, d_k+1) - bound_k``."""
        D = self.distances
        if D.shape[0] < 2 or D.size == 0:
            return self.min_clearance
        lo = np.minimum(D[:-1], D[1:]) - self.bound[:, None]
        return float(lo.min())

    def series(self, kind: str) -> np.ndarray:
        """(N,) smallest clearance at each sample over the pairs of ``kind`` ('self', or
        'environment' which includes the held object's pairs); inf when there are none."""
        sel = [k for k, x in enumerate(self.kinds) if (x == kind) or
               (kind == "environment" and x == "held")]
        if not sel:
            return np.full(self.samples, np.inf)
        return self.distances[:, sel].min(axis=1)

    @property
    def passed(self) -> bool:
        return not self.below and self.guaranteed_min_m >= 0.0

    def as_dict(self) -> dict:
        mp = self.min_per_pair
        return {
            "margin_m": self.margin_m,
            "min_clearance_m": self.min_clearance if self.distances.size else None,
            "min_pair": self.min_pair, "min_time_s": self.min_time,
            "min_per_pair_m": {p: float(v) for p, v in zip(self.pairs, mp)},
            "margin_per_pair_m": {p: float(m) for p, m in zip(self.pairs, self.margins)
                                  if m != self.margins.min()},
            "samples_checked": self.samples, "pairs_checked": len(self.pairs),
            "max_motion_between_samples_m": self.max_motion_between_samples_m,
            "guaranteed_min_between_samples_m": self.guaranteed_min_m
            if self.distances.size else None,
            "below_margin": self.below,
            **self.scene,
        }


def check_clearance(cm: CollisionModel, t: np.ndarray, Q: np.ndarray, qd: np.ndarray,
                    qdd: np.ndarray) -> ClearanceReport:
    """Clearance of the full-robot samples ``Q`` (N, nq) at times ``t`` (N,) s, with their
    velocities ``qd`` and accelerations ``qdd`` (N, nq) (zero for joints held still)."""
    t = np.asarray(t, dtype=float)
    Q = np.asarray(Q, dtype=float)
    D = cm.clearance(Q) if len(cm.pairs) else np.zeros((Q.shape[0], 0))
    R = reach_bounds(cm)
    index = {s.name: i for i, s in enumerate(cm.shapes)}
    dt = np.diff(t) if t.shape[0] > 1 else np.zeros(0)
    A = 2.0 * np.maximum(np.abs(qdd).max(axis=0) if qdd.size else 0.0,
                         np.array([r.limits.acceleration for r in cm.robot.joint_rows]))
    aqd = np.abs(qd)
    V = np.maximum(aqd[:-1], aqd[1:]) + A * (dt / 2)[:, None]           # (N-1, nq)
    if cm.pairs:
        Rp = np.stack([R[:, index[p.a]] + R[:, index[p.b]] for p in cm.pairs], axis=1)
        bound_pairs = (dt / 2)[:, None] * (V @ Rp)                       # (N-1, P)
        bound = bound_pairs.max(axis=1)
    else:
        bound = np.zeros(max(t.shape[0] - 1, 0))
    below = []
    for k, p in enumerate(cm.pairs):
        under = np.flatnonzero(D[:, k] < p.margin)
        if under.size:
            i = int(under[np.argmin(D[under, k])])
            below.append({"pair": p.name, "kind": p.kind, "margin_m": p.margin,
                          "first_time_s": float(t[under[0]]), "last_time_s": float(t[under[-1]]),
                          "time_s": float(t[i]), "sample": i, "distance_m": float(D[i, k])})
    below.sort(key=lambda b: b["distance_m"])
    return ClearanceReport(pairs=cm.pair_names, kinds=[p.kind for p in cm.pairs],
                           margins=cm.margins.copy(), t=t, distances=D, bound=bound, below=below)
