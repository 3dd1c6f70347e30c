"""Corner blending of Cartesian waypoints: a smooth curve in place of a sharp corner.

A path that follows straight lines exactly has a corner at every waypoint between two lines,
and any timing that keeps to it must nearly stop there. With a blend distance ``d`` (m) the
hand leaves the incoming line ``d`` before the corner C (point A) and rejoins the outgoing
line ``d`` after it (point B) along a quintic Bezier curve with control points
``A, (A + P2) / 2, P2 = C - e u1, P3 = C + e u2, (B + P3) / 2, B`` (u1, u2 the unit
directions of the lines, ``e = CONTROL_SHARE d``): its tangent and its curvature (zero) match
the lines at A and B, so the path is curvature-continuous (G2) where a circular arc would make
the curvature jump. The curve passes the corner at the distance reported as ``corner_cut``.

Measured on the timing benchmark's Cartesian path (6 waypoints, 4 corners): d = 4 cm cut the
corners by up to 14.6 mm and gave toppra 1.065 s and the jerk-limited CasADi timing (50
rad/s^3) 2.579 s; tangent circular arcs with the same d cut them by 20.3 mm for 1.063 s and
2.797 s (exact corners: 1.531 s and 3.541 s).

Only corners between two ``line`` segments are blended, and not where the lines are nearly
collinear (nothing to blend) or nearly reversing (the hand must stop there anyway). ``d`` is
at most BLEND_SHARE of each adjacent line, so neighbouring blends never overlap. Where the
corner and both neighbours have orientations, A and B take the orientations the lines have
there (the hand turns as before, the curve slerps between them); otherwise the corner's own
orientation (if any) is held from A to B. The corner's tolerances apply to A and B.
Positions in m in the robot base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from armplan.errors import ArgumentError
from armplan.path.options import Waypoint
from armplan.path.geometry import BezierSegment, slerp

BLEND_SHARE = 0.45
"""Largest blend distance as a share of each adjacent line's length."""
MIN_TURN = math.radians(1.0)
"""Corners turning less than this (rad) are left alone: the lines are nearly collinear."""
MAX_TURN = math.radians(175.0)
"""Corners turning more than this (rad) are left alone: the hand reverses and must stop."""


CONTROL_SHARE = 0.3
"""Inner control points at this share of d from the corner (0: the curve hugs the corner
closest, 3.5 instead of 7.3 mm at d = 2 cm on the bench path, but toppra took 1.244 s
instead of 1.170 s and the jerk-limited timing 2.945 s instead of 2.859 s)."""


@dataclass(frozen=True)
class Blend:
    """One blended corner: ``waypoint`` (index in the input list), the blend distance used
    (m, after the BLEND_SHARE cap), the curve's smallest radius of curvature (m), how close
    it passes the corner (m) and the turn angle at the corner (rad)."""

    waypoint: int
    distance: float
    radius: float
    corner_cut: float
    turn: float


def _corner(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, d: float):
    """(A, B, interior control points (4, 3), d, min radius, corner cut, turn) of the corner
    p1 between lines p0 -> p1 -> p2, or None if it is not blended."""
    u1, u2 = p1 - p0, p2 - p1
    l1, l2 = float(np.linalg.norm(u1)), float(np.linalg.norm(u2))
    if d <= 0.0 or l1 <= 0.0 or l2 <= 0.0:
        return None
    u1, u2 = u1 / l1, u2 / l2
    turn = math.acos(float(np.clip(np.dot(u1, u2), -1.0, 1.0)))
    if not MIN_TURN <= turn <= MAX_TURN:
        return None
    d = min(d, BLEND_SHARE * l1, BLEND_SHARE * l2)
    a, b = p1 - d * u1, p1 + d * u2
    e = CONTROL_SHARE * d
    c2, c3 = p1 - e * u1, p1 + e * u2
    ctrl = np.vstack([0.5 * (a + c2), c2, c3, 0.5 * (b + c3)])
    curve = BezierSegment(np.vstack([a, ctrl, b]))
    pts = curve.positions(np.linspace(0.0, 1.0, 2001))
    cut = float(np.min(np.linalg.norm(pts - p1, axis=1)))
    return a, b, ctrl, d, _min_radius(curve), cut, turn


def _min_radius(curve: BezierSegment) -> float:
    """Smallest radius of curvature (m) of the curve, from its dense samples."""
    u = np.linspace(0.0, 1.0, 2001)
    p = curve.positions(u)
    d1 = np.gradient(p, u, axis=0)
    d2 = np.gradient(d1, u, axis=0)
    speed = np.maximum(np.linalg.norm(d1, axis=1), 1e-12)
    k = np.linalg.norm(np.cross(d1, d2), axis=1) / speed ** 3
    return float(1.0 / max(float(k.max()), 1e-12))


def _blend_rotations(w0: Waypoint, w1: Waypoint, w2: Waypoint, d: float):
    """Orientations at A and B: where the corner and both neighbours have one, those the
    lines would have there (slerp by distance along each line), so the turn of the hand is
    spread as before; otherwise the corner's own (held through the curve)."""
    r1 = w1.rotation
    if r1 is None or w0.rotation is None or w2.rotation is None:
        return r1, r1
    p0, p1, p2 = (np.asarray(w.position, float) for w in (w0, w1, w2))
    l1, l2 = float(np.linalg.norm(p1 - p0)), float(np.linalg.norm(p2 - p1))
    return slerp(w0.rotation, r1, 1.0 - d / l1), slerp(r1, w2.rotation, d / l2)


def blendable(waypoints: Sequence[Waypoint], k: int) -> bool:
    """True if waypoint k is a corner between two line segments."""
    return (0 < k < len(waypoints) - 1 and waypoints[k].kind == "line"
            and waypoints[k + 1].kind == "line")


def blend_corners(waypoints: Sequence[Waypoint], distances: Sequence[float],
                  only: Sequence[bool] | None = None) -> tuple[list[Waypoint], list[Blend]]:
    """The waypoint list with every blendable corner k replaced by A (line) and B (the
    blending curve, kind "curve"); ``distances`` (m) per waypoint (0: keep the corner);
    ``only`` (per waypoint) restricts which corners may be blended. Returns (waypoints,
    blends)."""
    if len(distances) != len(waypoints):
        raise ArgumentError("one blend distance per waypoint")
    out: list[Waypoint] = []
    blends: list[Blend] = []
    for k, w in enumerate(waypoints):
        name = w.name or f"waypoint {k}"  # messages keep the input's numbering
        c = None
        if blendable(waypoints, k) and (only is None or only[k]):
            c = _corner(np.asarray(waypoints[k - 1].position, float),
                        np.asarray(w.position, float),
                        np.asarray(waypoints[k + 1].position, float), float(distances[k]))
        if c is None:
            out.append(replace(w, name=name))
            continue
        a, b, ctrl, d, radius, cut, turn = c
        ra, rb = _blend_rotations(waypoints[k - 1], w, waypoints[k + 1], d)
        out.append(replace(w, position=a, rotation=ra, name=f"{name} (blend start)"))
        out.append(replace(w, position=b, rotation=rb, kind="curve", ctrl=ctrl, via=None,
                           centre=None, normal=None, angle=None, name=f"{name} (blend end)"))
        blends.append(Blend(k, d, radius, cut, turn))
    return out, blends


def blend_hands(hands: Sequence[Sequence[Waypoint]], distances: Sequence[float]
                ) -> tuple[list[list[Waypoint]], list[list[Blend]]]:
    """The corners of every moving hand's waypoint list blended (one list per hand, as
    :func:`armplan.path.follow.plan_path` takes them): one hand as :func:`blend_corners`, two
    in lockstep as :func:`blend_corners_both`. Returns (lists, blends per hand)."""
    if len(hands) == 1:
        wps, bs = blend_corners(hands[0], distances)
        return [wps], [bs]
    if len(hands) != 2:
        raise ArgumentError("one or two hands")
    r, lft, br, bl = blend_corners_both(hands[0], hands[1], distances)
    return [r, lft], [br, bl]


def blend_corners_both(right: Sequence[Waypoint], left: Sequence[Waypoint],
                       distances: Sequence[float]
                       ) -> tuple[list[Waypoint], list[Waypoint], list[Blend], list[Blend]]:
    """Both hands in lockstep: a corner is blended only where it can be for both hands (so
    the two lists keep equal length); each hand's curve is its own."""
    if len(right) != len(left):
        raise ArgumentError("both hands need waypoint lists of equal length")
    ok = []
    for k in range(len(right)):
        ok.append(all(blendable(ws, k) and float(distances[k]) > 0.0 and _corner(
            np.asarray(ws[k - 1].position, float), np.asarray(ws[k].position, float),
            np.asarray(ws[k + 1].position, float), float(distances[k])) is not None
            for ws in (right, left)))
    r, br = blend_corners(right, distances, ok)
    lft, bl = blend_corners(left, distances, ok)
    return r, lft, br, bl
