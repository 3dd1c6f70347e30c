"""Cartesian segments of the hand's path: straight lines, circular arcs and Bezier curves (corner
blends), with orientation.

Every segment maps a parameter ``u`` in [0, 1] to a commanded hand pose in the robot base
frame (x forward, y left, z up): a position (m) and, when the segment commands one, a
rotation matrix (3, 3). Orientation is interpolated by slerp between the end rotations
(constant angular velocity in ``u``), positions along the segment at constant speed in ``u``.

:meth:`Segment.project` maps a hand position back to the parameter of the closest point of
the segment; :func:`deviation` uses it to measure how far a sampled hand path strays from the
commanded one (position distance to the curve, orientation error against the rotation
commanded at that closest point).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from armplan.errors import InputError
from armplan.model.kinematics import matrix_from_quat, quat_from_matrix, rotation_angle

_EPS_LEN = 1e-9
"""Lengths (m) below this count as zero (a segment that only rotates the hand)."""


# ----------------------------------------------------------------------- rotations

def slerp(R0: np.ndarray, R1: np.ndarray, u: np.ndarray | float) -> np.ndarray:
    """Spherical linear interpolation of rotations: (3, 3) for scalar ``u``, (M, 3, 3) for (M,).

    Takes the short way (angle <= pi); ``u`` = 0 gives R0, 1 gives R1.
    """
    u_arr = np.atleast_1d(np.asarray(u, dtype=float))
    q0 = quat_from_matrix(R0)
    q1 = quat_from_matrix(R1)
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    d = min(d, 1.0)
    theta = math.acos(d)
    if theta < 1e-9:
        out = np.broadcast_to(R0, (u_arr.shape[0], 3, 3)).copy()
    else:
        s = math.sin(theta)
        w0 = np.sin((1.0 - u_arr) * theta) / s
        w1 = np.sin(u_arr * theta) / s
        out = matrix_from_quat(w0[:, None] * q0 + w1[:, None] * q1)
    return out[0] if np.ndim(u) == 0 else out


def _as_rotation(R, what: str) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError("expected a finite 3x3 rotation matrix", path=what)
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise InputError("matrix is not a rotation (R^T R != I or det < 0)", path=what)
    return R


def _as_point(p, what: str) -> np.ndarray:
    p = np.asarray(p, dtype=float).ravel()
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError("expected 3 finite numbers (m)", path=what)
    return p


def slerp_directions(d0: np.ndarray, d1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Unit vectors (M, 3) from d0 to d1 (3,) along the great circle, at constant angular
    speed in ``u`` (M,); opposite vectors turn about an axis across d0 (any)."""
    u = np.atleast_1d(np.asarray(u, dtype=float))
    c = float(np.clip(d0 @ d1, -1.0, 1.0))
    ang = math.acos(c)
    if ang < 1e-12:
        return np.broadcast_to(d0, (u.shape[0], 3)).copy()
    w = d1 - c * d0
    nw = float(np.linalg.norm(w))
    if nw < 1e-12:  # opposite: any axis across d0
        t = np.array([1.0, 0.0, 0.0]) if abs(d0[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        w = np.cross(d0, t)
        nw = float(np.linalg.norm(w))
    w = w / nw
    a = u * ang
    return np.cos(a)[:, None] * d0 + np.sin(a)[:, None] * w


@dataclass(frozen=True, eq=False)
class AxisTrack:
    """One hand axis commanded along a moving direction, the rotation about it free.

    ``axis`` (3,): unit vector in the tool frame; ``d0``, ``d1`` (3,): its commanded
    base-frame directions at u = 0 and 1 (unit), interpolated along the great circle;
    ``name``: what reports call the axis (``palm``, ...)."""

    axis: np.ndarray
    d0: np.ndarray
    d1: np.ndarray
    name: str = ""

    def directions(self, u: np.ndarray) -> np.ndarray:
        """Commanded directions (M, 3) at parameters u (M,)."""
        return slerp_directions(self.d0, self.d1, u)

    @property
    def change(self) -> float:
        """Angle (rad) the commanded direction turns over the segment."""
        return float(math.acos(float(np.clip(self.d0 @ self.d1, -1.0, 1.0))))


def axis_angles(R: np.ndarray, axis: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Angles (M,) rad between the tool-frame ``axis`` of rotations R (M, 3, 3) and the
    base-frame directions d (M, 3) or (3,)."""
    a = np.asarray(R) @ axis
    d = np.broadcast_to(d, a.shape)
    return np.arctan2(np.linalg.norm(np.cross(a, d), axis=-1), np.sum(a * d, -1))


def swing_twist_angles(Rc: np.ndarray, R: np.ndarray, axis: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Orientation error of R against the commanded Rc (M, 3, 3), split per axis: the swing
    (M,) rad, the angle between the tool-frame ``axis`` at R and at Rc, and the twist (M,)
    rad, the rotation about that axis left once it is aligned."""
    a = np.asarray(R) @ axis
    ac = np.asarray(Rc) @ axis
    swing = axis_angles(R, axis, ac)
    # Rotation about the axis that remains: compare a perpendicular tool axis after aligning
    # a onto ac by the smallest rotation (Rodrigues, vectorized).
    t = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    b = np.cross(axis, t)
    b /= np.linalg.norm(b)
    bw, bc = np.asarray(R) @ b, np.asarray(Rc) @ b
    k = np.cross(a, ac)
    sk = np.linalg.norm(k, axis=-1)
    ck = np.sum(a * ac, -1)
    kk = np.where(sk[:, None] > 1e-15, k / np.maximum(sk, 1e-300)[:, None], 0.0)
    bw = (bw * ck[:, None] + np.cross(kk, bw) * sk[:, None]
          + kk * np.sum(kk * bw, -1)[:, None] * (1 - ck)[:, None])
    twist = np.arctan2(np.sum(np.cross(bw, bc) * ac, -1), np.sum(bw * bc, -1))
    return swing, np.abs(twist)


# ----------------------------------------------------------------------- segments

class Segment(ABC):
    """A commanded hand motion u in [0, 1] -> pose, in the robot base frame.

    ``R0``/``R1`` are the end rotations; if ``R1`` is None the segment commands position only.
    ``axis_track`` (set by :func:`with_axis`): a position-only segment that also commands one
    hand axis' direction (its deviation is that axis' angle). ``roll_axis`` (tool frame, set
    by :func:`with_roll_axis`): a segment with rotations whose deviation is split into the
    swing of that axis and the twist about it (:func:`deviation_parts`).
    """

    R0: np.ndarray | None
    R1: np.ndarray | None
    axis_track: AxisTrack | None = None
    roll_axis: np.ndarray | None = None

    @property
    @abstractmethod
    def length(self) -> float:
        """Length of the position curve (m)."""

    @abstractmethod
    def positions(self, u: np.ndarray) -> np.ndarray:
        """Commanded positions (M, 3) m for parameters u (M,)."""

    @abstractmethod
    def project(self, p: np.ndarray) -> np.ndarray:
        """Parameters (M,) in [0, 1] of the closest points of the curve to positions p (M, 3)."""

    @property
    def has_rotation(self) -> bool:
        return self.R1 is not None

    @property
    def rotation_change(self) -> float:
        """Angle (rad) between the end rotations (for an axis track, the angle its direction
        turns; 0 for position-only segments)."""
        if self.axis_track is not None:
            return self.axis_track.change
        if self.R0 is None or self.R1 is None:
            return 0.0
        return float(rotation_angle(self.R0, self.R1))

    def rotations(self, u: np.ndarray) -> np.ndarray | None:
        """Commanded rotations (M, 3, 3) by slerp, or None for a position-only segment."""
        if self.R1 is None:
            return None
        R0 = self.R1 if self.R0 is None else self.R0
        return slerp(R0, self.R1, np.atleast_1d(np.asarray(u, dtype=float)))

    def pose(self, u: float) -> tuple[np.ndarray, np.ndarray | None]:
        """Commanded position (3,) m and rotation (3, 3) or None at one parameter ``u``."""
        p = self.positions(np.array([u]))[0]
        R = self.rotations(np.array([u]))
        return p, (None if R is None else R[0])


@dataclass(eq=False)
class LineSegment(Segment):
    """Straight line from ``p0`` to ``p1`` (m, base frame); orientation slerped R0 -> R1."""

    p0: np.ndarray
    p1: np.ndarray
    R0: np.ndarray | None = None
    R1: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.p0 = _as_point(self.p0, "line.p0")
        self.p1 = _as_point(self.p1, "line.p1")

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0))

    def positions(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return self.p0[None, :] + u[:, None] * (self.p1 - self.p0)[None, :]

    def project(self, p: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(p)
        d = self.p1 - self.p0
        L2 = float(d @ d)
        if L2 < _EPS_LEN ** 2:
            return np.zeros(p.shape[0])
        return np.clip((p - self.p0) @ d / L2, 0.0, 1.0)


@dataclass(eq=False)
class ArcSegment(Segment):
    """Circular arc about ``centre`` (m), turning by ``angle`` (rad, right-handed about the unit
    ``normal``) from the start point ``p0``. Orientation slerped R0 -> R1.

    ``p0`` must lie in the plane through ``centre`` normal to ``normal`` (checked to 1e-6 m).
    """

    centre: np.ndarray
    normal: np.ndarray
    angle: float
    p0: np.ndarray
    R0: np.ndarray | None = None
    R1: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.centre = _as_point(self.centre, "arc.centre")
        n = _as_point(self.normal, "arc.normal")
        nn = float(np.linalg.norm(n))
        if nn < 1e-12:
            raise InputError("arc normal must be a non-zero vector", path="arc.normal")
        self.normal = n / nn
        self.p0 = _as_point(self.p0, "arc.p0")
        self.angle = float(self.angle)
        if not math.isfinite(self.angle) or self.angle == 0.0 or abs(self.angle) > 2 * math.pi:
            raise InputError(f"arc angle must be non-zero and at most 2 pi rad, got {self.angle}",
                             path="arc.angle")
        r = self.p0 - self.centre
        off = float(r @ self.normal)
        if abs(off) > 1e-6:
            raise InputError(f"arc start is {off:.3g} m out of the arc's plane (centre, normal)",
                             path="arc")
        self.radius = float(np.linalg.norm(r))
        if self.radius < 1e-6:
            raise InputError("arc start coincides with its centre (radius 0)", path="arc")
        self._e1 = r / self.radius
        self._e2 = np.cross(self.normal, self._e1)

    @property
    def length(self) -> float:
        return abs(self.angle) * self.radius

    @property
    def end(self) -> np.ndarray:
        """End point of the arc (3,) m."""
        return self.positions(np.array([1.0]))[0]

    def positions(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        phi = u * self.angle
        return (self.centre[None, :] + self.radius * (np.cos(phi)[:, None] * self._e1
                                                     + np.sin(phi)[:, None] * self._e2))

    def project(self, p: np.ndarray) -> np.ndarray:
        r = np.atleast_2d(p) - self.centre
        phi = np.arctan2(r @ self._e2, r @ self._e1)  # (-pi, pi]
        sgn = 1.0 if self.angle > 0 else -1.0
        phi = np.mod(sgn * phi, 2 * math.pi)  # in the arc's turning sense, [0, 2 pi)
        a = abs(self.angle)
        # Outside the arc: pick the nearer end (by angle; the gap is 2 pi - a).
        beyond = phi > a
        to_end = phi - a
        to_start = 2 * math.pi - phi
        phi = np.where(beyond, np.where(to_end < to_start, a, 0.0), phi)
        return phi / a


@dataclass(eq=False)
class BezierSegment(Segment):
    """Bezier curve through the control points ``ctrl`` (K, 3) m, base frame, from ctrl[0]
    to ctrl[-1], parameter u in [0, 1] (not arc length); orientation slerped R0 -> R1.

    Used for curvature-continuous corner blends (:mod:`armplan.path.blend`): with the first three
    and the last three control points each on one line, equally spaced, the curvature is zero
    at both ends, so the curve meets the lines with continuous curvature (G2)."""

    ctrl: np.ndarray
    R0: np.ndarray | None = None
    R1: np.ndarray | None = None

    def __post_init__(self) -> None:
        c = np.asarray(self.ctrl, dtype=float)
        if c.ndim != 2 or c.shape[1] != 3 or c.shape[0] < 2 or not np.all(np.isfinite(c)):
            raise InputError("Bezier control points must be (K >= 2, 3) finite numbers (m)",
                             path="curve.ctrl")
        self.ctrl = c
        k = c.shape[0] - 1
        self._binom = np.array([math.comb(k, i) for i in range(k + 1)], dtype=float)
        self._u = np.linspace(0.0, 1.0, 2049)
        self._pts = self.positions(self._u)
        self._length = float(np.sum(np.linalg.norm(np.diff(self._pts, axis=0), axis=1)))

    @property
    def length(self) -> float:
        return self._length

    def positions(self, u: np.ndarray) -> np.ndarray:
        u = np.clip(np.atleast_1d(np.asarray(u, dtype=float)), 0.0, 1.0)
        k = self.ctrl.shape[0] - 1
        i = np.arange(k + 1)
        B = self._binom * u[:, None] ** i * (1.0 - u[:, None]) ** (k - i)  # (M, K+1)
        return B @ self.ctrl

    def project(self, p: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(p)
        # nearest of the dense samples, then the closest point on the chord to each side
        d2 = ((p[:, None, :] - self._pts[None, :, :]) ** 2).sum(axis=2)
        j = np.argmin(d2, axis=1)
        best = self._u[j]
        bestd = d2[np.arange(len(j)), j]
        for side in (-1, 1):
            jn = np.clip(j + side, 0, len(self._u) - 1)
            a, b = self._pts[j], self._pts[jn]
            ab = b - a
            L2 = np.maximum((ab ** 2).sum(axis=1), 1e-30)
            f = np.clip(((p - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
            uu = self._u[j] + f * (self._u[jn] - self._u[j])
            dd = ((self.positions(uu) - p) ** 2).sum(axis=1)
            better = dd < bestd
            best = np.where(better, uu, best)
            bestd = np.where(better, dd, bestd)
        return best


def arc_through(p0, via, p1, R0: np.ndarray | None = None,
                R1: np.ndarray | None = None) -> ArcSegment:
    """The circular arc from ``p0`` through ``via`` to ``p1`` (m, base frame).

    Raises InputError if the three points are (nearly) collinear.
    """
    a, b, c = (_as_point(x, w) for x, w in ((p0, "arc.start"), (via, "arc.via"), (p1, "arc.end")))
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    nn2 = float(n @ n)
    if nn2 < 1e-14 * max(float(ab @ ab) * float(ac @ ac), 1e-30) or nn2 < 1e-16:
        raise InputError("arc start, via and end points are collinear: no circle through them",
                         path="arc.via")
    # Circumcentre of the triangle a, b, c.
    centre = a + (np.cross(n, ab) * float(ac @ ac) + np.cross(ac, n) * float(ab @ ab)) / (2 * nn2)
    normal = n / math.sqrt(nn2)
    e1 = a - centre
    ang_c = math.atan2(float(np.cross(e1, c - centre) @ normal), float(e1 @ (c - centre)))
    if ang_c <= 0:
        ang_c += 2 * math.pi  # the via point lies between start and end in the normal's sense
    return ArcSegment(centre=centre, normal=normal, angle=ang_c, p0=a, R0=R0, R1=R1)


def arc_about(p0, centre, normal, angle: float, R0: np.ndarray | None = None,
              R1: np.ndarray | None = None) -> ArcSegment:
    """The arc from ``p0`` turning ``angle`` rad about the axis through ``centre`` along
    ``normal``. ``p0`` is projected onto the plane of the circle if it is off by < 1e-6 m."""
    return ArcSegment(centre=centre, normal=normal, angle=angle, p0=p0, R0=R0, R1=R1)


def with_axis(segment: Segment, track: AxisTrack) -> Segment:
    """``segment`` (position only) commanding also the axis direction ``track``."""
    if segment.R1 is not None:
        raise InputError("an axis target replaces the rotation: give one or the other",
                         path="orientation")
    segment.axis_track = track
    return segment


def with_roll_axis(segment: Segment, axis: np.ndarray) -> Segment:
    """``segment`` (with rotations) whose orientation deviation is split about the tool-frame
    ``axis`` (unit) into swing and twist."""
    segment.roll_axis = np.asarray(axis, dtype=float)
    return segment


# ----------------------------------------------------------------------- deviation

def deviation_parts(segment: Segment, p: np.ndarray, R: np.ndarray | None = None,
                    u_hint: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Deviation of hand poses from the commanded segment, per part.

    p: (M, 3) hand positions (m), R: (M, 3, 3) hand rotations or None. Returns the position
    deviation (M,) m (distance to the closest point of the curve), the orientation deviation
    (M,) rad and the twist (M,) rad, against what is commanded at that closest point:
    for a segment with rotations, the rotation angle (twist 0), or with a ``roll_axis`` the
    swing of that axis and the twist about it; for an axis track the angle of that axis
    (twist 0: free); zeros for position-only segments. For a segment that does not move the
    hand (length 0) the parameters ``u_hint`` (M,) say which commanded orientation each pose
    is compared with.
    """
    p = np.atleast_2d(p)
    if segment.length < _EPS_LEN and u_hint is not None:
        u = np.clip(np.asarray(u_hint, dtype=float), 0.0, 1.0)
    else:
        u = segment.project(p)
    dp = np.linalg.norm(p - segment.positions(u), axis=1)
    zero = np.zeros_like(dp)
    if R is None:
        return dp, zero, zero
    R = np.asarray(R)
    if segment.axis_track is not None:
        tr = segment.axis_track
        return dp, axis_angles(R, tr.axis, tr.directions(u)), zero
    Rc = segment.rotations(u)
    if Rc is None:
        return dp, zero, zero
    if segment.roll_axis is not None:
        sw, tw = swing_twist_angles(Rc, R, segment.roll_axis)
        return dp, sw, tw
    return dp, rotation_angle(Rc, R), zero


def deviation(segment: Segment, p: np.ndarray, R: np.ndarray | None = None,
              u_hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Position deviation (M,) m and orientation deviation (M,) rad of hand poses from the
    commanded segment (:func:`deviation_parts` without the twist)."""
    dp, dr, _ = deviation_parts(segment, p, R, u_hint)
    return dp, dr


def sample_count(segment: Segment, tol_pos: float, tol_rot: float, max_len: float) -> int:
    """A first guess of how many intervals to cut ``segment`` into: at most ``max_len`` m of
    hand travel and ``10 tol_rot`` rad of hand rotation per interval, and enough that a chord
    of an arc stays within ``tol_pos`` m of it. The planner refines from there."""
    n = max(1, math.ceil(segment.length / max_len))
    if isinstance(segment, ArcSegment):
        # Sagitta r (1 - cos(phi / 2)) <= tol_pos.
        x = max(1.0 - tol_pos / segment.radius, -1.0)
        dphi = 2 * math.acos(x) if x < 1.0 else 1e-3
        n = max(n, math.ceil(abs(segment.angle) / max(dphi, 1e-6)))
    if segment.has_rotation or segment.axis_track is not None:
        n = max(n, math.ceil(segment.rotation_change / (10 * tol_rot)))
    return n
