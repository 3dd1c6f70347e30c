"""The allowed-pair list: which pairs of the robot's own shapes are not checked, and why.

The rule (as MoveIt's setup assistant builds its allowed-collision matrix):

* ``adjacent``: both shapes on the same body, or on two bodies joined by a joint (bodies
  without shapes in between, such as the shoulder and elbow housings, are skipped);
* ``always``: in contact (signed distance <= 0) in every sampled configuration;
* ``never``: farther apart than :data:`NEVER_DISTANCE_M` in every sampled configuration
  (uniform over the joint limits, seeded), so that a sampling gap cannot hide a near
  approach below the margin; ``tests/test_collision.py`` refines the closest samples with a
  local minimization to check that no ``never`` pair comes within the margin anywhere.

:func:`allowed_pairs` computes it; ``armplan robot collision-pairs`` prints it as the YAML
block the robot file commits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armplan.collision.model import CollisionModel
from armplan.model.robot import Robot
from armplan.model.shapes import AllowedPair

NEVER_DISTANCE_M = 0.05
"""A pair whose smallest sampled distance exceeds this (m) is 'never within reach'."""


@dataclass(frozen=True)
class PairStudy:
    """Result of :func:`allowed_pairs`: the allowed pairs, the checked ones with their sampled
    minimum distance (m), and how it was made."""

    allowed: tuple[AllowedPair, ...]
    checked: tuple[tuple[str, str, float], ...]
    samples: int
    seed: int
    command: str


def body_parents(cm) -> dict[int, int]:
    """For each Pinocchio joint, the nearest ancestor joint that carries a shape (0 = the
    fixed base)."""
    model = cm.model
    with_shapes = {cm._joint[s.name] for s in cm.robot_shapes} | {0}
    out = {}
    for j in range(model.njoints):
        p = model.parents[j] if j > 0 else 0
        while p not in with_shapes:
            p = model.parents[p]
        out[j] = p
    return out


def sample_configurations(robot: Robot, n: int, seed: int) -> np.ndarray:
    """(n, nq) configurations uniform within the position limits (robot.joint_names order)."""
    lo = np.array([r.limits.lower for r in robot.joint_rows])
    hi = np.array([r.limits.upper for r in robot.joint_rows])
    return np.random.default_rng(seed).uniform(lo, hi, (n, robot.nq))


def allowed_pairs(robot: Robot, samples: int = 20000, seed: int = 0) -> PairStudy:
    """Classify every pair of the robot's shapes (see the module docstring)."""
    cm = CollisionModel(robot, include_allowed=True)
    parents = body_parents(cm)
    joint = cm._joint
    allowed: list[AllowedPair] = []
    rs = cm.robot_shapes
    for i, a in enumerate(rs):
        for b in rs[i + 1:]:
            ja, jb = joint[a.name], joint[b.name]
            if ja == jb or parents[ja] == jb or parents[jb] == ja:
                allowed.append(AllowedPair(a.name, b.name, "adjacent"))
    adjacent = {frozenset((p.a, p.b)) for p in allowed}
    Q = sample_configurations(robot, samples, seed)
    D = cm.clearance(Q)
    checked = []
    for k, p in enumerate(cm.pairs):
        if frozenset((p.a, p.b)) in adjacent:
            continue
        dmin = float(D[:, k].min())
        if np.all(D[:, k] <= 0.0):
            allowed.append(AllowedPair(p.a, p.b, "always"))
        elif dmin > NEVER_DISTANCE_M:
            allowed.append(AllowedPair(p.a, p.b, "never"))
        else:
            checked.append((p.a, p.b, dmin))
    cmd = f"armplan robot collision-pairs --samples {samples} --seed {seed}"
    return PairStudy(tuple(allowed), tuple(checked), samples, seed, cmd)


def allowed_yaml(study: PairStudy) -> str:
    """The ``allowed_pairs`` block of the robot file for ``study`` (indented for ``collision``)."""
    lines = ["  allowed_pairs:",
             f'    generated_by: "{study.command}: adjacent bodies; in contact in all '
             f'{study.samples} uniform samples of the joint limits (always); farther than '
             f'{NEVER_DISTANCE_M:g} m in all of them (never)"',
             "    pairs:"]
    for p in study.allowed:
        lines.append(f"      - [{p.a}, {p.b}, {p.reason}]")
    return "\n".join(lines) + "\n"
