"""Corner blending (armplan.path.blend): the curve's geometry, the caps, lockstep for both hands,
and a blended problem planned end to end."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.path.blend import BLEND_SHARE, blend_corners, blend_corners_both
from armplan.path.options import Waypoint

GEOM_TOL = 1e-12  # m: the construction is exact up to rounding


@pytest.mark.parametrize("seed", range(5))
def test_blend_curve_is_g2_with_both_lines(seed):
    """The blend starts d before the corner and ends d after it on the two lines, with the
    lines' tangents and zero curvature at both ends (G2), and passes the corner at the
    reported distance."""
    from armplan.path.geometry import BezierSegment
    rng = np.random.default_rng(seed)
    P = rng.uniform(-0.3, 0.3, (3, 3))
    d = 0.05
    out, bl = blend_corners([Waypoint(p) for p in P], [d] * 3)
    if not bl:  # a nearly straight or reversing corner is left alone
        assert len(out) == 3
        return
    assert [w.kind for w in out] == ["line", "line", "curve", "line"]
    a, b = out[1].position, out[2].position
    u1 = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
    u2 = (P[2] - P[1]) / np.linalg.norm(P[2] - P[1])
    dd = bl[0].distance
    assert dd <= d + GEOM_TOL
    np.testing.assert_allclose(a, P[1] - dd * u1, atol=GEOM_TOL)
    np.testing.assert_allclose(b, P[1] + dd * u2, atol=GEOM_TOL)
    curve = BezierSegment(np.vstack([a, out[2].ctrl, b]))
    h = 1e-4
    for u, direction in ((0.0, u1), (1.0, u2)):
        s = 1.0 if u == 0.0 else -1.0
        p0, p1, p2 = curve.positions(np.array([u, u + s * h, u + 2 * s * h]))
        d1, d2 = s * (p1 - p0) / h, (p2 - 2 * p1 + p0) / h ** 2
        np.testing.assert_allclose(d1 / np.linalg.norm(d1), direction, atol=1e-3)
        kappa = np.linalg.norm(np.cross(d1, d2)) / np.linalg.norm(d1) ** 3
        # zero at the ends (what is left is the finite difference); inside the curve the
        # radius of curvature goes down to bl.radius (about a centimetre here)
        assert kappa < 0.05 / bl[0].radius, (kappa, 1 / bl[0].radius)
    pts = curve.positions(np.linspace(0, 1, 2001))
    assert abs(np.min(np.linalg.norm(pts - P[1], axis=1)) - bl[0].corner_cut) < GEOM_TOL
    assert 0 < bl[0].corner_cut < np.linalg.norm(a - P[1])
    assert bl[0].radius > 0


def test_blend_caps_straight_reversal_and_names():
    P = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 1.0, 0], [0.1, 2.0, 0], [0.1, 1.5, 0]], float)
    wps = [Waypoint(p) for p in P]
    out, bl = blend_corners(wps, [0.2] * 5)
    # waypoint 1: a right angle, capped to 45 % of the 0.1 m line; 2: straight; 3: reversal
    assert [b.waypoint for b in bl] == [1]
    assert bl[0].distance == pytest.approx(BLEND_SHARE * 0.1)
    assert [w.name for w in out] == ["waypoint 0", "waypoint 1 (blend start)",
                                     "waypoint 1 (blend end)", "waypoint 2", "waypoint 3",
                                     "waypoint 4"]
    same, none = blend_corners(wps, [0.0] * 5)
    assert none == [] and [w.position.tolist() for w in same] == P.tolist()


def test_blend_only_between_lines_and_keeps_orientation():
    R = np.eye(3)
    wps = [Waypoint([0, 0, 0]), Waypoint([0.2, 0, 0], rotation=R, tol_pos=0.002),
           Waypoint([0.2, 0.2, 0]), Waypoint([0.4, 0.2, 0], kind="joint"),
           Waypoint([0.4, 0.4, 0])]
    out, bl = blend_corners(wps, [0.05] * 5)
    assert [b.waypoint for b in bl] == [1]  # waypoint 2 leads into a joint move
    for w in out[1:3]:
        np.testing.assert_allclose(w.rotation, R)
        assert w.tol_pos == 0.002


def test_blend_both_hands_lockstep():
    right = [Waypoint([0, 0, 0]), Waypoint([0.2, 0, 0]), Waypoint([0.2, 0.2, 0]),
             Waypoint([0.2, 0.4, 0])]
    left = [Waypoint([0, 0, 0]), Waypoint([0.2, 0, 0]), Waypoint([0.2, 0.2, 0]),
            Waypoint([0.4, 0.2, 0])]
    r, lft, br, bl = blend_corners_both(right, left, [0.05] * 4)
    # corner 1 turns for both hands; corner 2 only for the left one: not blended
    assert [b.waypoint for b in br] == [1] and [b.waypoint for b in bl] == [1]
    assert len(r) == len(lft) == 5


BLENDED = """
name: blended
chain: right
waypoints:
  - position: [0.40, -0.25, 1.05]
    segment: joint
  - position: [0.45, -0.15, 1.15]
  - position: [0.35, -0.10, 1.25]
  - position: [0.30, -0.25, 1.20]
    blend: 0.0
  - position: [0.40, -0.35, 1.10]
path:
  blend: 0.02
simulation:
  enabled: false
start: {right_shoulder_a: -15}   # deg: from home the elbow enters the chest (1.712 s blended, 1.895 s exact)
seed: 1
"""


def test_blended_problem_end_to_end():
    """A blended problem plans and passes, reports each blend, keeps the corner where the
    waypoint says blend 0, passes each blended corner within its reported cut (plus the path
    tolerance), and is faster than the same problem with exact corners."""
    from armplan.io.yamlio import load_yaml_text
    from armplan.pipeline import plan_problem
    from armplan.problem.build import parse_problem

    doc, _ = load_yaml_text(BLENDED, "<blended>")
    res = plan_problem(parse_problem(doc))
    exact = plan_problem(parse_problem({**doc, "path": {"blend": 0.0}}))
    assert res.passed and exact.passed, (res.failures, exact.failures)
    blends = res.path.report.blends
    assert [b.waypoint for b in blends] == [1, 2]
    assert exact.path.report.blends == ()
    hand = next(iter(res.hands.values()))[0]
    tol = res.problem.path.tolerance.position
    wps = doc["waypoints"]
    for b in blends:
        dist = np.min(np.linalg.norm(hand - wps[b.waypoint]["position"], axis=1))
        assert abs(dist - b.corner_cut_m) <= tol + 1e-3  # 1 mm: the 1 kHz samples' spacing
    # the unblended corner (waypoint 3) is passed exactly
    assert np.min(np.linalg.norm(hand - wps[3]["position"], axis=1)) <= tol + 1e-3
    # toppra's adaptive grid: 1.695 s blended against 1.795 s exact (0.944x); with the knot
    # grid the exact corners cost 17 % more than their optimum and the ratio looked larger.
    # Pinned with 2.5 % of room above the measured 0.944x.
    assert res.traj.duration < 0.97 * exact.traj.duration
