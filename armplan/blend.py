"""Corner blending of Cartesian waypoints: a circular arc in place of a sharp corner.

A path that follows straight lines exactly has a corner at every waypoint between two lines,
and any timing that keeps to it must nearly stop there. With a blend distance ``d`` (m) the
hand leaves the incoming line ``d`` before the corner (point A), follows the circular arc
tangent to both lines, and rejoins the outgoing line ``d`` after it (point B): the lines
``P_{k-1} -> A``, the arc ``A -> B`` and ``B -> P_{k+1}``. The arc's radius is
``d tan(alpha / 2)`` (alpha the interior angle at the corner) and it passes the corner at
``d (1 - sin(alpha / 2)) / cos(alpha / 2)``: the corner is cut by that much, which is reported.

Only corners between two ``line`` segments are blended, and not where the lines are nearly
collinear (nothing to blend) or nearly reversing (the hand must stop there anyway). ``d`` is
at most BLEND_SHARE of each adjacent line, so neighbouring blends never overlap. Where the
corner and both neighbours have orientations, A and B take the orientations the lines have
there (the hand turns as before, the arc slerps between them); otherwise the corner's own
orientation (if any) is held from A to B. The corner's tolerances apply to A and B.
Positions in m in the robot base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from armplan.path import Waypoint

BLEND_SHARE = 0.45
"""Largest blend distance as a share of each adjacent line's length."""
MIN_TURN = math.radians(1.0)
"""Corners turning less than this (rad) are left alone: the lines are nearly collinear."""
MAX_TURN = math.radians(175.0)
"""Corners turning more than this (rad) are left alone: the hand reverses and must stop."""


@dataclass(frozen=True)
class Blend:
    """One blended corner: ``waypoint`` (index in the input list), the blend distance used
    (m, after the BLEND_SHARE cap), the arc radius (m), how far the arc passes from the
    corner (m) and the turn angle (rad)."""

    waypoint: int
    distance: float
    radius: float
    corner_cut: float
    turn: float


def _corner(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, d: float):
    """(A, B, via, Blend fields) of the corner p1 between lines p0 -> p1 -> p2, or None."""
    u1, u2 = p1 - p0, p2 - p1
    l1, l2 = float(np.linalg.norm(u1)), float(np.linalg.norm(u2))
    if d <= 0.0 or l1 <= 0.0 or l2 <= 0.0:
        return None
    u1, u2 = u1 / l1, u2 / l2
    turn = math.acos(float(np.clip(np.dot(u1, u2), -1.0, 1.0)))
    if not MIN_TURN <= turn <= MAX_TURN:
        return None
    d = min(d, BLEND_SHARE * l1, BLEND_SHARE * l2)
    half = 0.5 * (math.pi - turn)  # half the interior angle
    bis = u2 - u1
    bis /= np.linalg.norm(bis)  # from the corner towards the arc's centre
    radius = d * math.tan(half)
    centre = p1 + (d / math.cos(half)) * bis
    via = centre - radius * bis  # the arc's midpoint, nearest the corner
    return p1 - d * u1, p1 + d * u2, via, d, radius, float(np.linalg.norm(via - p1)), turn


def _blend_rotations(w0: Waypoint, w1: Waypoint, w2: Waypoint, d: float):
    """Orientations at A and B: where the corner and both neighbours have one, those the
    lines would have there (slerp by distance along each line), so the turn of the hand is
    spread as before; otherwise the corner's own (held through the arc)."""
    r1 = w1.rotation
    if r1 is None or w0.rotation is None or w2.rotation is None:
        return r1, r1
    from scipy.spatial.transform import Rotation, Slerp

    p0, p1, p2 = (np.asarray(w.position, float) for w in (w0, w1, w2))
    l1, l2 = float(np.linalg.norm(p1 - p0)), float(np.linalg.norm(p2 - p1))
    ra = Slerp([0.0, 1.0], Rotation.from_matrix([w0.rotation, r1]))(1.0 - d / l1)
    rb = Slerp([0.0, 1.0], Rotation.from_matrix([r1, w2.rotation]))(d / l2)
    return ra.as_matrix(), rb.as_matrix()


def blendable(waypoints: Sequence[Waypoint], k: int) -> bool:
    """True if waypoint k is a corner between two line segments."""
    return (0 < k < len(waypoints) - 1 and waypoints[k].kind == "line"
            and waypoints[k + 1].kind == "line")


def blend_corners(waypoints: Sequence[Waypoint], distances: Sequence[float],
                  only: Sequence[bool] | None = None) -> tuple[list[Waypoint], list[Blend]]:
    """The waypoint list with every blendable corner k replaced by A (line), B (arc via the
    arc's midpoint); ``distances`` (m) per waypoint (0: keep the corner); ``only`` (per
    waypoint) restricts which corners may be blended. Returns (waypoints, blends)."""
    if len(distances) != len(waypoints):
        raise ValueError("one blend distance per waypoint")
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
        a, b, via, d, radius, cut, turn = c
        ra, rb = _blend_rotations(waypoints[k - 1], w, waypoints[k + 1], d)
        out.append(replace(w, position=a, rotation=ra, name=f"{name} (blend start)"))
        out.append(replace(w, position=b, rotation=rb, kind="arc", via=via, centre=None,
                           normal=None, angle=None, name=f"{name} (blend end)"))
        blends.append(Blend(k, d, radius, cut, turn))
    return out, blends


def blend_corners_both(right: Sequence[Waypoint], left: Sequence[Waypoint],
                       distances: Sequence[float]
                       ) -> tuple[list[Waypoint], list[Waypoint], list[Blend], list[Blend]]:
    """Both hands in lockstep: a corner is blended only where it can be for both hands (so
    the two lists keep equal length); each hand's arc is its own."""
    if len(right) != len(left):
        raise ValueError("both hands need waypoint lists of equal length")
    ok = []
    for k in range(len(right)):
        ok.append(all(blendable(ws, k) and float(distances[k]) > 0.0 and _corner(
            np.asarray(ws[k - 1].position, float), np.asarray(ws[k].position, float),
            np.asarray(ws[k + 1].position, float), float(distances[k])) is not None
            for ws in (right, left)))
    r, br = blend_corners(right, distances, ok)
    lft, bl = blend_corners(left, distances, ok)
    return r, lft, br, bl
