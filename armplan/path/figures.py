"""The nested entries of the path stage's report (:class:`armplan.path.jointpath.PathReport`),
as small frozen records: where on the path a figure occurs (:class:`PathPoint`), each hand's
manipulability and singularity figures (:class:`HandFigures`), a singularity crossed
(:class:`BranchChange`), each segment's deviations (:class:`SegmentFigures`), the collision
avoidance (:class:`AvoidanceFigures`, :class:`JointMoveFigures`) and a blended corner
(:class:`BlendFigures`). Each ``as_dict()`` gives the entry as summary.json's ``path`` block
reads it (the same keys in the same order). Units: m, rad (``turn_deg`` in degrees), s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, Mapping

from armplan.path.options import Kind

Singularity = Literal["shoulder", "elbow"]
"""The arm's singularities: shoulder (sin th2 = 0) and elbow (sin th4 = 0)."""


@dataclass(frozen=True)
class PathPoint:
    """Where on the path: ``s`` (path parameter), ``segment`` (the index of the waypoint the
    segment leads to), its ``kind`` and the ``fraction`` along it."""

    s: float
    segment: int
    kind: Kind
    fraction: float

    def as_dict(self) -> dict[str, Any]:
        return {"s": self.s, "segment": self.segment, "kind": self.kind,
                "fraction": self.fraction}


@dataclass(frozen=True)
class HandFigures:
    """One hand along the path (fine samples): the ``chain`` that places it, its smallest
    manipulabilities (position rows; full, 0 for a chain of fewer than 6 joints) and where,
    the smallest |sin th2| / |sin th4| (distance to the shoulder / elbow singularity, None
    for a chain without that joint) and where, the signs of sin th2, sin th4 at the start
    (``branch_at_start``: singularity -> "+" or "-") and the smaller of the two sines."""

    chain: str
    min_manipulability_position: float
    min_manipulability_full: float
    at_min_manipulability: PathPoint
    branch_at_start: Mapping[Singularity, Literal["+", "-"]]
    min_singularity_distance: float
    min_abs_sin_th2: float | None = None
    at_min_shoulder: PathPoint | None = None
    min_abs_sin_th4: float | None = None
    at_min_elbow: PathPoint | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "chain": self.chain,
            "min_manipulability_position": self.min_manipulability_position,
            "min_manipulability_full": self.min_manipulability_full,
            "at_min_manipulability": self.at_min_manipulability.as_dict()}
        if self.min_abs_sin_th2 is not None:
            out["min_abs_sin_th2"] = self.min_abs_sin_th2
            out["at_min_shoulder"] = self.at_min_shoulder.as_dict()
        if self.min_abs_sin_th4 is not None:
            out["min_abs_sin_th4"] = self.min_abs_sin_th4
            out["at_min_elbow"] = self.at_min_elbow.as_dict()
        out["branch_at_start"] = dict(self.branch_at_start)
        out["min_singularity_distance"] = self.min_singularity_distance
        return out


@dataclass(frozen=True)
class BranchChange:
    """A singularity crossed: the ``hand``, the ``joint`` whose sine changed sign, which
    ``singularity``, and where (``segment``, ``fraction``, ``s`` at the knot after it)."""

    hand: str
    joint: str
    singularity: Singularity
    segment: int
    fraction: float
    s: float

    def as_dict(self) -> dict[str, Any]:
        return {"hand": self.hand, "joint": self.joint, "singularity": self.singularity,
                "segment": self.segment, "fraction": self.fraction, "s": self.s}


@dataclass(frozen=True)
class SegmentFigures:
    """One segment (the one leading to waypoint ``waypoint``): its ``kind``, where it starts
    (``start``, summary.json's ``from``), its largest deviations (m, rad), what its
    orientation deviation measures (``orientation``: "", "rotation", "rotation, roll apart"
    or "<axis> axis"), its knots, and the roll about the fingers when a tolerance names it."""

    waypoint: int
    kind: Kind
    start: str
    max_position_deviation_m: float
    max_orientation_deviation_rad: float
    orientation: str
    knots: int
    max_roll_deviation_rad: float | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "waypoint": self.waypoint, "kind": self.kind, "from": self.start,
            "max_position_deviation_m": self.max_position_deviation_m,
            "max_orientation_deviation_rad": self.max_orientation_deviation_rad,
            "orientation": self.orientation, "knots": self.knots}
        if self.max_roll_deviation_rad is not None:
            out["max_roll_deviation_rad"] = self.max_roll_deviation_rad
        return out


@dataclass(frozen=True)
class JointMoveFigures:
    """A joint move the collision avoidance planned (:func:`armplan.path.jointplan.
    plan_joint_move`): its name, whether the straight move was clear (then ``planner`` is
    None), the planning time (s), the clearance checks made, the sampling planner's states and
    the shortcut polyline's vertices, the lengths (rad) of the final and the raw path, the
    smallest clearance at its knots (m) and whether it was smoothed."""

    move: str
    straight: bool
    planner: str | None
    planning_s: float
    clearance_checks: int
    raw_states: int
    vertices: int
    length_rad: float
    raw_length_rad: float
    min_clearance_m: float
    smoothed: bool

    def as_dict(self) -> dict[str, Any]:
        return {"move": self.move, "straight": self.straight, "planner": self.planner,
                "planning_s": self.planning_s, "clearance_checks": self.clearance_checks,
                "raw_states": self.raw_states, "vertices": self.vertices,
                "length_rad": self.length_rad, "raw_length_rad": self.raw_length_rad,
                "min_clearance_m": self.min_clearance_m, "smoothed": self.smoothed}


@dataclass(frozen=True)
class AvoidanceFigures:
    """The collision avoidance of a path: the margin (m), the pairs checked, the smallest
    clearance on the fine samples (m), where and for which ``pair``, how the spline was
    proved to keep the margin (``proof``) and the joint moves planned."""

    margin_m: float
    pairs_checked: int
    min_clearance_m: float
    at_min_clearance: PathPoint
    pair: str
    proof: str
    joint_moves: tuple[JointMoveFigures, ...]

    def as_dict(self) -> dict[str, Any]:
        return {"margin_m": self.margin_m, "pairs_checked": self.pairs_checked,
                "min_clearance_m": self.min_clearance_m,
                "at_min_clearance": {**self.at_min_clearance.as_dict(), "pair": self.pair},
                "proof": self.proof, "joint_moves": [m.as_dict() for m in self.joint_moves]}


@dataclass(frozen=True)
class BlendFigures:
    """A corner blended before the path was planned (:class:`armplan.path.blend.Blend`): its
    ``waypoint``, the blend distance (m), the curve's smallest radius (m), how close it passes
    the corner (m), the turn at the corner (deg) and, with both hands, which ``hand``."""

    waypoint: int
    distance_m: float
    radius_m: float
    corner_cut_m: float
    turn_deg: float
    hand: str | None = None

    @classmethod
    def of(cls, blend, hand: str | None = None) -> "BlendFigures":
        """From an :class:`armplan.path.blend.Blend` (m, rad)."""
        return cls(blend.waypoint, blend.distance, blend.radius, blend.corner_cut,
                   math.degrees(blend.turn), hand)

    def as_dict(self) -> dict[str, Any]:
        e = {"waypoint": self.waypoint, "distance_m": self.distance_m,
             "radius_m": self.radius_m, "corner_cut_m": self.corner_cut_m,
             "turn_deg": self.turn_deg}
        return e if self.hand is None else {"hand": self.hand, **e}
