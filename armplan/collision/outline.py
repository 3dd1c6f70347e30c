"""Outlines of the collision shapes for drawings: each convex shape's silhouette in a view
plane (the convex hull of its projected surface), and shapes rebuilt from their JSON form
(the summary's ``collision.obstacles``)."""

from __future__ import annotations

import numpy as np

from armplan.errors import ArgumentError
from armplan.collision.model import CollisionModel
from armplan.model.shapes import Shape

_RING = 24
"""Points per circle when a round shape's surface is sampled."""


def surface_points(shape: Shape, T: np.ndarray) -> np.ndarray:
    """(M, 3) points on the surface of ``shape`` placed at pose ``T`` (4, 4), enough for its
    silhouette in any direction (exact for boxes; round parts sampled every 15 deg)."""
    u = np.linspace(0, 2 * np.pi, _RING, endpoint=False)
    if shape.kind == "box":
        h = np.array(shape.size) / 2
        pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    elif shape.kind in ("sphere", "capsule"):
        r = shape.radius
        L = shape.length if shape.kind == "capsule" else 0.0
        v = np.linspace(0, np.pi, _RING // 2 + 1)
        uu, vv = np.meshgrid(u, v)
        sph = np.column_stack([(np.sin(vv) * np.cos(uu)).ravel(), (np.sin(vv) * np.sin(uu)).ravel(),
                               np.cos(vv).ravel()]) * r
        pts = np.vstack([sph + [0, 0, L / 2], sph - [0, 0, L / 2]])
    elif shape.kind == "cylinder":
        r, L = shape.radius, shape.length
        ring = np.column_stack([r * np.cos(u), r * np.sin(u), np.zeros_like(u)])
        pts = np.vstack([ring + [0, 0, L / 2], ring - [0, 0, L / 2]])
    else:
        raise ArgumentError("a half-space has no outline")
    return pts @ T[:3, :3].T + T[:3, 3]


def silhouette(points: np.ndarray, axes: tuple[int, int]) -> np.ndarray:
    """Closed polygon (K + 1, 2) of the convex hull of ``points`` projected on ``axes``."""
    from scipy.spatial import ConvexHull  # heavy: scipy.spatial, for the outlines only

    p = points[:, list(axes)]
    try:
        hull = ConvexHull(p)
    except Exception:  # degenerate (a flat box seen edge-on): its extent as a segment
        lo, hi = p.min(axis=0), p.max(axis=0)
        return np.array([lo, hi, lo])
    v = p[hull.vertices]
    return np.vstack([v, v[:1]])


def outlines(shapes_at: list[tuple[Shape, np.ndarray]], axes: tuple[int, int]) -> list[np.ndarray]:
    """Silhouettes of the (shape, pose) pairs (half-spaces skipped) in the plane ``axes``."""
    return [silhouette(surface_points(s, T), axes) for s, T in shapes_at if s.kind != "halfspace"]


def shape_from_dict(d: dict) -> Shape:
    """A Shape from :meth:`Shape.as_dict` (as the summary stores obstacles and held objects)."""
    return Shape(name=str(d["name"]), kind=str(d["type"]), link=str(d["link"]),
                 size=tuple(float(x) for x in d["size"]),
                 placement=np.array(d["placement"], dtype=float), margin=d.get("margin"),
                 source=str(d.get("source", "")))


def summary_model(summary: dict, robot):
    """The CollisionModel a summary.json describes (its obstacles, held objects and margin),
    or None when the summary has no collision section or the robot no shapes."""
    col = summary.get("collision")
    if not isinstance(col, dict) or not robot.geometry.shapes:
        return None
    obstacles = [shape_from_dict(d) for d in summary.get("obstacles", [])]
    held = [shape_from_dict(d) for d in summary.get("held", [])]
    return CollisionModel(robot, obstacles=obstacles, held=held,
                          margin=float(col.get("margin_m") or 0.01))


VIEWS = {"front": (1, 2), "side": (0, 2)}
"""Plane axes of the bone figure's views: front (y-z), side (x-z)."""


def frame_outlines(cm, Q: np.ndarray) -> list[dict]:
    """Per configuration (F, nq): silhouettes of the robot's shapes (and held objects) and of
    the obstacles in each view, as :func:`armplan.io.plots.plot_bone_frames` draws them."""
    out = []
    obst = [(o, o.placement) for o in cm.obstacles]
    fixed = {v: outlines(obst, ax) for v, ax in VIEWS.items()}
    for q in Q:
        poses = cm.shape_poses(q)
        body = [(s, poses[s.name]) for s in cm.robot_shapes + cm.held]
        d = {}
        for v, ax in VIEWS.items():
            d[v] = outlines(body, ax)
            d[f"{v}_obstacles"] = fixed[v]
        out.append(d)
    return out


def clearance_series(cm, Q: np.ndarray) -> dict[str, np.ndarray]:
    """(N,) smallest clearance (m) per sample of the self pairs and of the environment
    (obstacle and held-object) pairs."""
    D = cm.clearance(Q) if cm.pairs else np.zeros((Q.shape[0], 0))
    out = {}
    for label, kinds in (("self", ("self",)), ("environment", ("environment", "held"))):
        sel = [k for k, p in enumerate(cm.pairs) if p.kind in kinds]
        if sel:
            out[label] = D[:, sel].min(axis=1)
    return out
