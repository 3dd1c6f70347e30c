"""``viewer.html``: a single-file, offline 3-D view of an output folder's motion.

The page carries its 3-D library (three.js, bundled from the npm package by
``tools/three-bundle`` and shipped as package data with its MIT licence), its own code
(``viewer_assets/viewer.js``) and the scene as compact arrays: the joint angles, velocities
and torques at a display rate (at most :data:`DISPLAY_RATE_HZ`) as base64 float32, the chains
folded into constant 4x4 matrices (``armplan.model.kinematics.folded_constants``) so the page
does the forward kinematics itself, the links' shapes in their joint frames, the planned and
simulated hand paths, the waypoints, obstacles and held objects. No server, no network.

Everything is read from the folder's files (``trajectory.csv``, ``sim.csv``, ``summary.json``,
any of them but one of the CSVs), so ``armplan plan`` and ``armplan view DIR`` write the same
page. Lengths in m, angles in rad, the robot base frame (x forward, y left, z up).
"""

from __future__ import annotations

import base64
import csv
import json
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from armplan import __version__
from armplan.errors import ArgumentError, InputError
from armplan.io.export import write_text_atomic
from armplan.io.plotset import read_summary, robot_of_summary
from armplan.io.tables import read_csv_columns
from armplan.model.bones import bone_names, bone_segments
from armplan.model.kinematics import fk_frames, folded_constants
from armplan.model.robot import dh_transform, load_robot
from armplan.model.urdf import link_name

DISPLAY_RATE_HZ = 100.0
"""Samples per second of the joint data in the page (it interpolates between them: cubic
Hermite in q through q and qd, linear in qd and tau)."""
MAX_DISPLAY_SAMPLES = 6000
"""Cap on the page's samples (60 s at 100 Hz); a longer motion gets a lower rate."""
PATH_RATE_HZ = 200.0
"""Points per second of the drawn hand paths."""

BONE_RADIUS_M = {"waist_post": 0.06, "torso": 0.11, "shoulders": 0.05,
                 "upper_arm": 0.045, "forearm": 0.035}
"""Radii of the cylinders drawn along the bones (armplan.model.bones) when the robot file has
no collision shapes: sized by eye from the arm's 45/35 mm inertia cylinders (humanoid.yaml)."""

FILE_NAME = "viewer.html"
DRAWN_CHAINS = ("right", "left")
"""The chains the page draws (whichever the robot has): the whole body, whatever moves."""


@dataclass
class Motion:
    """Joint motion of the moving joints: t (F,) s; q (F, n) rad; qd (F, n) rad/s; tau (F, n)
    N m or None."""

    joints: list[str]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray | None


@dataclass
class ViewerInput:
    """What a viewer shows, gathered from an output folder."""

    title: str
    subtitle: str
    motion: Motion
    commanded: dict[str, np.ndarray] = field(default_factory=dict)  # hand -> (M, 3) m
    simulated: dict[str, np.ndarray] = field(default_factory=dict)  # hand -> (M, 3) m
    waypoints: dict[str, list[list[float]]] = field(default_factory=dict)
    fixed: dict[str, float] = field(default_factory=dict)  # joint -> rad, the others at 0
    obstacles: list[dict] = field(default_factory=list)   # shape dicts (see _shape)
    held: list[dict] = field(default_factory=list)        # shape dicts on a tool frame


# ------------------------------------------------------------------ reading a folder

def _header(path: Path) -> list[str]:
    with open(path, encoding="utf-8", newline="") as f:
        for row in csv.reader(f):
            if row and not row[0].lstrip().startswith("#"):
                return [h.split("[")[0].strip() for h in row]
    raise InputError("empty CSV: expected a header row", source=str(path))


def _read(path: Path) -> dict[str, np.ndarray]:
    return read_csv_columns(path, _header(path))


def _display_rows(t: np.ndarray, rate_hz: float = DISPLAY_RATE_HZ,
                  cap: int = MAX_DISPLAY_SAMPLES) -> np.ndarray:
    """Indices of the rows of ``t`` (s, increasing) kept for the page: about ``rate_hz``, at
    most ``cap``, always the first and the last."""
    T = float(t[-1] - t[0])
    # (the 1e-6 biases keep the choice the same for t read back from a CSV's 10 digits)
    n = int(min(cap, max(2, math.ceil(T * rate_hz - 1e-6) + 1)))
    want = np.linspace(t[0], t[-1], n)
    frac = np.interp(want, t, np.arange(len(t), dtype=float))  # fractional row index
    idx = np.floor(frac + 0.5 + 1e-6).astype(int).clip(0, len(t) - 1)
    idx[0], idx[-1] = 0, len(t) - 1
    return np.unique(idx)


def _xyz(tab: dict[str, np.ndarray], prefix: str) -> np.ndarray | None:
    if all(f"{prefix}.{a}" in tab for a in "xyz"):
        return np.column_stack([tab[f"{prefix}.{a}"] for a in "xyz"])
    return None


def _load_summary(path: Path) -> dict:
    """A plan's summary.json, checked as ``armplan plot`` checks it; {} when there is none."""
    return read_summary(path) if path.exists() else {}


def read_output(out_dir: str | Path, robot=None, problem=None) -> tuple[ViewerInput, object]:
    """Gather what the viewer shows from an output folder (or one CSV); returns (input, robot).

    A folder needs ``trajectory.csv`` (planned motion, as ``armplan plan`` writes it) or
    ``sim.csv`` (a tracking log, as ``armplan simulate --out`` writes it); its
    ``summary.json`` adds the limits' context, the waypoints, the fixed joints, obstacles and
    the held object. A CSV file is read as a trajectory (any file with armplan's columns, such
    as one given to ``armplan check``), or as a tracking log when it has ``<joint>.q_d``
    columns. ``problem`` (an :class:`armplan.problem.Problem`) gives the robot, waypoints,
    start, obstacles and held object where there is no summary saying them.
    """
    out = Path(out_dir)
    if robot is None and problem is not None:
        robot = problem.robot
    if out.is_file() and out.suffix.lower() == ".csv":
        cols = _read(out)
        is_log = any(c.endswith(".q_d") for c in cols)
        robot = robot or load_robot()
        return viewer_input(None if is_log else cols, cols if is_log else None,
                            _from_problem({}, problem), robot, str(out), out.stem), robot
    if not out.is_dir():
        raise InputError("not a folder or a CSV file (give the output folder of armplan plan "
                         "or simulate, or a trajectory CSV)", source=str(out))
    traj_p, sim_p = out / "trajectory.csv", out / "sim.csv"
    if not traj_p.exists() and not sim_p.exists():
        raise InputError("nothing to view: the folder has neither trajectory.csv nor sim.csv",
                         source=str(out))
    summary = _load_summary(out / "summary.json")
    if robot is None:
        robot = robot_of_summary(summary, out) if summary else load_robot()
    traj = _read(traj_p) if traj_p.exists() else None
    sim = _read(sim_p) if sim_p.exists() else None
    return viewer_input(traj, sim, _from_problem(summary, problem), robot,
                        str(traj_p if traj else sim_p), out.name), robot


def _from_problem(summary: dict, problem) -> dict:
    """``summary`` completed from a problem: its name, waypoints per hand, start configuration
    (the joints that do not move), obstacles and held object, where the summary is silent."""
    if problem is None:
        return summary
    robot = problem.robot
    extra = {
        "problem": problem.name,
        "waypoints": {robot.chain(t.chain).tool_name: [np.asarray(w.position).tolist()
                                                       for w in t.waypoints]
                      for t in problem.targets},
        "fixed_joints": {j: float(v) for j, v in problem.start.items()},
        "obstacles": [s.as_dict() for s in problem.collision.obstacles],
        "held": [s.as_dict() for s in problem.collision.held],
    }
    return {**extra, **summary}


def default_destination(out_dir: str | Path) -> Path:
    """Where :func:`write_viewer` writes: ``DIR/viewer.html``, or ``FILE.html`` beside a CSV."""
    p = Path(out_dir)
    return p.with_suffix(".html") if p.is_file() else p / FILE_NAME


def trajectory_columns(traj, hands: dict[str, tuple[np.ndarray, np.ndarray]]
                       ) -> dict[str, np.ndarray]:
    """The columns of ``trajectory.csv`` (``armplan.io.export.trajectory_table``) from memory:
    ``t``, ``<joint>.q|qd|tau``, ``<hand>.x|y|z``."""
    cols = {"t": traj.t}
    for j, name in enumerate(traj.joint_names):
        cols[f"{name}.q"], cols[f"{name}.qd"] = traj.q[:, j], traj.qd[:, j]
        if traj.tau is not None:
            cols[f"{name}.tau"] = traj.tau[:, j]
    for hand, (xyz, _) in hands.items():
        for k, a in enumerate("xyz"):
            cols[f"{hand}.{a}"] = xyz[:, k]
    return cols


def table_columns(header: list[str], data: np.ndarray) -> dict[str, np.ndarray]:
    """Columns of a (header with units, rows) table such as ``sim_table``'s, by bare name."""
    return {h.split("[")[0].strip(): data[:, i] for i, h in enumerate(header)}


def viewer_input(traj: dict[str, np.ndarray] | None, sim: dict[str, np.ndarray] | None,
                 summary: dict, robot, source: str = "trajectory.csv",
                 name: str = "motion") -> ViewerInput:
    """What the viewer shows, from the columns of a trajectory table and/or a tracking log
    (names as in trajectory.csv and sim.csv, without units) and a summary (may be empty)."""
    main = traj if traj is not None else sim
    if main is None:
        raise InputError("nothing to view: neither a trajectory nor a tracking log")
    joints = [j for j in summary.get("joints", []) if f"{j}.q" in main] or \
        [c[:-2] for c in main if c.endswith(".q") and c[:-2] in robot.joint_names]
    if not joints:
        raise InputError("no joint columns '<joint>.q' of robot "
                         f"'{robot.name}' in the header", source=source)
    t = main["t"]
    if t.shape[0] < 2 or np.any(np.diff(t) <= 0):
        raise InputError("expected at least 2 samples with t strictly increasing",
                         source=source, path="t")
    q = np.column_stack([main[f"{j}.q"] for j in joints])
    if all(f"{j}.qd" in main for j in joints):
        qd = np.column_stack([main[f"{j}.qd"] for j in joints])
    else:
        qd = np.gradient(q, t, axis=0)
    tau = np.column_stack([main[f"{j}.tau"] for j in joints]) \
        if all(f"{j}.tau" in main for j in joints) else None
    rows = _display_rows(t)
    motion = Motion(joints, t[rows], q[rows], qd[rows], None if tau is None else tau[rows])

    # the moving hands: the summary's, else the tools of the chains whose last joint moves
    hands = summary.get("hands") or [robot.chain(c).tool_name for c in DRAWN_CHAINS
                                     if c in robot.chain_names
                                     and robot.chain(c).joint_names[-1] in joints]
    commanded, simulated = {}, {}
    for tab, dest, suffix in ((traj, commanded, ""), (sim, simulated, ""),
                              (sim if traj is None else None, commanded, "_d")):
        if tab is None:
            continue
        prow = _display_rows(tab["t"], PATH_RATE_HZ, 20000)
        for h in hands:
            xyz = _xyz(tab, h + suffix)
            if xyz is None and tab is sim and len(hands) == 1:
                xyz = _xyz(tab, "hand" + suffix)  # sim.csv of a single chain
            if xyz is not None:
                dest[h] = xyz[prow]
    name = summary.get("problem") or name
    sub = (_subtitle(summary) if summary else []) or \
        [f"{Path(source).name}: {len(joints)} joints, {t[-1] - t[0]:.3f} s"]
    inp = ViewerInput(
        title=str(name), subtitle="\n".join(sub), motion=motion, commanded=commanded,
        simulated=simulated,
        waypoints={h: [list(map(float, p)) for p in w]
                   for h, w in (summary.get("waypoints") or {}).items()},
        fixed={k: float(v) for k, v in (summary.get("fixed_joints") or {}).items()
               if k not in joints},
        obstacles=_shapes(summary, "obstacles"), held=_shapes(summary, "held"))
    return inp


def _subtitle(summary: dict) -> list[str]:
    """Lines under the title from a plan's summary; a figure of the wrong type is left out."""
    lines = []

    def line(make):
        try:
            lines.append(make())
        except (TypeError, ValueError, AttributeError, KeyError, StopIteration):
            pass

    line(lambda: f"chain {summary['chain']}, {float(summary['duration_s']):.3f} s, "
                 f"{summary['timing']['method']}")
    line(lambda: "max ratio to limits: " + ", ".join(
        f"{k} {float(v):.3f}" for k, v in summary["max_limit_ratio"].items()))
    line(lambda: "tracking ({}): hand within {:.3f} mm".format(
        *next((c, float(r["hand_error_max_mm"]))
              for c, r in summary["simulation"]["results"].items())))
    line(lambda: "min clearance {:.1f} mm ({} at {:.3f} s)".format(
        1e3 * float(summary["collision"]["min_clearance_m"]), summary["collision"]["min_pair"],
        float(summary["collision"]["min_time_s"])))
    if "passed" in summary:
        lines.append("verdict: " + ("PASS" if summary["passed"] else "FAIL"))
    return lines


SHAPE_SIZES = {"box": 3, "sphere": 1, "capsule": 2, "cylinder": 2, "halfspace": 0}
"""Numbers in a shape's ``size`` by type (armplan.model.shapes: m)."""


def _shapes(summary: dict, key: str) -> list[dict]:
    """The summary's ``obstacles`` or ``held`` shapes (``Shape.as_dict()`` form), checked: a
    malformed one is an InputError naming its key path."""
    items = summary.get(key) or []
    if not isinstance(items, list):
        raise InputError(f"expected a list of shapes, got {type(items).__name__}",
                         source="summary.json", path=key)
    out = []
    for i, sh in enumerate(items):
        path = f"{key}[{i}]"
        try:
            kind = sh["type"]
            size = [float(x) for x in sh.get("size", ())]
            pose = np.asarray(sh.get("placement", np.eye(4)), dtype=float).reshape(4, 4)
            ok = (kind in SHAPE_SIZES and len(size) == SHAPE_SIZES[kind]
                  and all(math.isfinite(x) and x >= 0 for x in size)
                  and np.all(np.isfinite(pose)) and isinstance(sh.get("link", "world"), str))
        except (TypeError, ValueError, KeyError, AttributeError):
            ok = False
        if not ok:
            raise InputError("expected a shape {name, type (" + ", ".join(SHAPE_SIZES) +
                             "), link, size, placement (4x4)}", source="summary.json",
                             path=path)
        out.append({"name": str(sh.get("name", f"{key}_{i}")), "type": kind, "size": size,
                    "link": sh.get("link", "world"), "placement": pose})
    return out


# ------------------------------------------------------------------ the robot's links

def _cylinder_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose (4, 4) of a cylinder centred between points a and b (m) with its z axis along b - a."""
    z = (b - a) / np.linalg.norm(b - a)
    x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = (a + b) / 2
    return T


def _frames(robot, chains: list[str], q_full: np.ndarray) -> list[np.ndarray]:
    """Per chain the frames (F, n + 1, 4, 4) for configurations q_full (F, nq)."""
    out = []
    for c in chains:
        ch = robot.chain(c)
        R, p = fk_frames(ch, q_full[:, list(ch.joint_index)])
        T = np.zeros(R.shape[:2] + (4, 4))
        T[..., :3, :3], T[..., :3, 3], T[..., 3, 3] = R, p, 1.0
        out.append(T)
    return out


def bone_links(robot, chains: list[str], rng_seed: int = 0) -> list[dict]:
    """Cylinders along the bones (:func:`armplan.model.bones.bone_segments`), each attached to
    the most distal frame in which it is rigid (found on three configurations: home and two
    seeded random ones within the limits; a bone rigid in no frame is refused)."""
    rng = np.random.default_rng(rng_seed)
    qs = np.zeros((3, robot.nq))
    for c in chains:
        ch = robot.chain(c)
        for k in (1, 2):
            qs[k, list(ch.joint_index)] = rng.uniform(ch.lower, ch.upper)
    segs = bone_segments(robot, qs)          # (3, S, 2, 3)
    frames = _frames(robot, chains, qs)      # per chain (3, n + 1, 4, 4)
    links = []
    for s, name in enumerate(bone_names(robot)):
        a, b = segs[0, s]
        if np.linalg.norm(b - a) < 1e-6:
            continue
        size = [BONE_RADIUS_M.get(name.split("_", 1)[-1], BONE_RADIUS_M.get(name, 0.04)),
                float(np.linalg.norm(b - a))]
        ends = segs[:, s]                     # (3, 2, 3): the bone's ends, 3 configurations
        best = None
        if np.allclose(ends, ends[0], atol=1e-9):
            best = (-1, -1, _cylinder_between(a, b))
        else:
            for ci in range(len(chains)):
                for f in range(frames[ci].shape[1] - 1, -1, -1):
                    T = frames[ci][:, f]           # (3, 4, 4)
                    loc = np.einsum("kji,kej->kei", T[:, :3, :3], ends - T[:, None, :3, 3])
                    if np.allclose(loc, loc[0], atol=1e-9):
                        if best is None or f > best[1]:
                            best = (ci, f, _cylinder_between(*loc[0]))
                        break
        if best is None:
            raise ArgumentError(f"bone {name} is rigid in no frame of chains {chains}")
        links.append({"name": name, "type": "cylinder", "size": size, "chain": best[0],
                      "frame": best[1], "pose": best[2]})
    return links


WORLD_LINKS = ("world", "base_link")
"""Link names of shapes fixed in the robot base frame."""


def _link_frame(robot, chains: list[str], link: str) -> tuple[int, int, np.ndarray]:
    """Where a shape's link sits: (chain index, frame index, constant 4x4 from that frame to
    the link's frame); chain -1 for the robot base frame. Frame i < n is joint i's frame
    (as ``fk_frames``), frame n the tool; a fixed DH row's link is placed from the last joint
    frame before it."""
    if link in WORLD_LINKS:
        return -1, -1, np.eye(4)
    for ci, c in enumerate(chains):
        ch = robot.chain(c)
        if link == ch.tool_name:
            return ci, ch.n, np.eye(4)
        k, C = -1, ch.base.copy()
        for row in ch.rows:
            if row.joint:
                k, C = k + 1, np.eye(4)
            else:
                C = C @ dh_transform(row)
            if link == link_name(row):
                return (ci, k, C) if k >= 0 else (-1, -1, C)
    raise InputError(f"shape on link '{link}', which no chain of robot '{robot.name}' has")


def shape_links(robot, chains: list[str], shapes: list[dict]) -> list[dict]:
    """Shapes (``armplan.model.shapes.Shape.as_dict()`` form: name, type, link, size,
    placement 4x4) as the page's links: attached to a chain's frame with a local pose."""
    out = []
    for sh in shapes:
        ci, f, C = _link_frame(robot, chains, str(sh.get("link", "world")))
        pose = C @ np.asarray(sh.get("placement", np.eye(4)), dtype=float).reshape(4, 4)
        out.append({"name": str(sh["name"]), "type": str(sh["type"]),
                    "size": [float(x) for x in sh.get("size", ())], "chain": ci, "frame": f,
                    "pose": pose})
    return out


def colour_joints(robot, chains: list[str], links: list[dict], moving: list[str]) -> None:
    """Give each link the moving joints its colour follows: the joints of its chain up to its
    frame that no link on an earlier frame already follows (the upper arm: the three shoulder
    joints; the forearm: the elbow and the wrist)."""
    def names_up_to(L):
        return robot.chain(chains[L["chain"]]).joint_names[:L["frame"] + 1]

    own = {}
    for i, L in enumerate(links):
        if L["chain"] < 0:
            own[i] = []
            continue
        earlier = {n for M in links if 0 <= M["chain"] and M["frame"] < L["frame"]
                   for n in names_up_to(M)}
        own[i] = [n for n in names_up_to(L) if n not in earlier]
    for i, L in enumerate(links):
        names = own[i]
        if not names and L["chain"] >= 0:  # carried by the link before it (a hand: the forearm)
            before = [j for j, M in enumerate(links) if M["chain"] == L["chain"]
                      and M["frame"] < L["frame"] and own[j]]
            if before:
                names = own[max(before, key=lambda j: links[j]["frame"])]
        L["joints"] = [moving.index(n) for n in names if n in moving]


def _bounding_radius(kind: str, size: list[float]) -> float:
    """Radius (m) of a sphere about a shape's origin that holds it (a half-space: 0)."""
    if kind == "box":
        return 0.5 * math.sqrt(sum(x * x for x in size))
    if kind in ("capsule",):
        return size[0] + 0.5 * size[1]
    if kind == "cylinder":
        return math.hypot(size[0], 0.5 * size[1])
    return size[0] if kind == "sphere" else 0.0


def _view(robot, chains: list[str], links: list[dict], q_full: np.ndarray,
          extra: list[np.ndarray]) -> dict:
    """The camera's target (the centre of the box around every link over the motion and the
    points ``extra``) and distance (the box's half diagonal seen in the 35 deg field)."""
    frames = _frames(robot, chains, q_full)
    pts = [p for p in extra if p.size]
    for L in links:
        T = np.broadcast_to(np.eye(4), (len(q_full), 4, 4)) if L["chain"] < 0 \
            else frames[L["chain"]][:, L["frame"]]
        c = (T @ np.asarray(L["pose"]))[:, :3, 3]
        r = _bounding_radius(L["type"], L["size"])
        pts += [c - r, c + r]
    pts = np.vstack(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    radius = max(0.3, 0.5 * float(np.linalg.norm(hi - lo)))
    return {"target": ((lo + hi) / 2).tolist(),
            "distance": radius / math.sin(math.radians(17.5))}


# ------------------------------------------------------------------ the page

def _b64(a: np.ndarray, dtype: str = "<f4") -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _asset(name: str) -> str:
    return resources.files("armplan.io").joinpath(f"viewer_assets/{name}").read_text("utf-8")


def _three_version(lib: str) -> str:
    head = lib[:200]
    return head.split("three.js ", 1)[1].split(" ", 1)[0] if "three.js " in head else "?"


def scene_data(inp: ViewerInput, robot) -> dict:
    """The page's data: plain JSON types, arrays as base64 (float32, t as float64)."""
    chains = [c for c in DRAWN_CHAINS if c in robot.chain_names]
    m = inp.motion
    geo = getattr(robot, "geometry", None)  # the robot file's collision shapes, if any
    # (the floor, a half-space, is the grid)
    robot_shapes = [s.as_dict() for s in getattr(geo, "shapes", ()) if s.kind != "halfspace"]
    links = shape_links(robot, chains, robot_shapes) if robot_shapes else \
        bone_links(robot, chains)
    colour_joints(robot, chains, links, m.joints)
    obstacles = shape_links(robot, chains, inp.obstacles)
    held = shape_links(robot, chains, inp.held)
    lim = {k: [0.0] * robot.nq for k in ("lower", "upper", "velocity", "effort")}
    for c in robot.chain_names:
        ch = robot.chain(c)
        for k, row in lim.items():
            for j, v in zip(ch.joint_index, getattr(ch, k)):
                row[j] = float(v)
    q_fixed = np.zeros(robot.nq)
    for j, v in inp.fixed.items():
        if j in robot.joint_names:
            q_fixed[robot.joint_names.index(j)] = v
    q_full = np.repeat(q_fixed[None], len(m.t), axis=0)
    q_full[:, [robot.joint_names.index(j) for j in m.joints]] = m.q
    # the camera frames the robot, its held object and the obstacles of human size
    framed = links + held + [o for o in obstacles
                             if 0 < _bounding_radius(o["type"], o["size"]) < 1.0]
    view = _view(robot, chains, framed, q_full[::max(1, len(m.t) // 50)],
                 [np.asarray(w, dtype=float).reshape(-1, 3) for w in inp.waypoints.values()])
    return {
        "title": inp.title,
        "subtitle": inp.subtitle,
        "motion": {"joints": list(m.joints), "t": _b64(m.t, "<f8"), "q": _b64(m.q),
                   "qd": _b64(m.qd), "tau": None if m.tau is None else _b64(m.tau)},
        "robot": {"name": robot.name, "joint_names": list(robot.joint_names),
                  "q_fixed": q_fixed.tolist(), "limits": lim,
                  "chains": [{"name": c, "tool": robot.chain(c).tool_name,
                              "joint_index": list(map(int, robot.chain(c).joint_index)),
                              "A": [a.ravel().tolist() for a in _folded(robot.chain(c))]}
                             for c in chains]},
        "links": [_page_shape(L) for L in links],
        "obstacles": [_page_shape(L) for L in obstacles],
        "held": [_page_shape(L) for L in held],
        "paths": {"commanded": {h: _b64(p) for h, p in inp.commanded.items()},
                  "simulated": {h: _b64(p) for h, p in inp.simulated.items()}},
        "waypoints": inp.waypoints,
        "view": view,
    }


def _page_shape(L: dict) -> dict:
    return {**L, "pose": np.asarray(L["pose"], dtype=float).ravel().tolist()}


def _folded(chain) -> np.ndarray:
    return folded_constants(chain)


def viewer_html(data: dict) -> str:
    """The self-contained page for ``data`` (from :func:`scene_data`)."""
    lib = _asset("three-viewer.min.js")
    js = _asset("viewer.js")
    # JSON inside <script>: "</" would end the element early; "<\/" is the same JSON string
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    parts = {"__VERSION__": __version__, "__THREE_VERSION__": _three_version(lib),
             "__DATA__": payload, "__THREE__": lib, "__VIEWER__": js}
    # one pass over the template (the inserted text is never searched again)
    return re.sub(r"__(?:VERSION|THREE_VERSION|DATA|THREE|VIEWER)__", lambda m: parts[m.group(0)],
                  _asset("viewer.html"))


def write_viewer(out_dir: str | Path, robot=None, dest: str | Path | None = None,
                 problem=None) -> Path:
    """Write (or refresh) the page of an output folder (``DIR/viewer.html``) or of a CSV
    (``FILE.html`` beside it) from its files, or to ``dest``; returns its path."""
    inp, robot = read_output(out_dir, robot, problem)
    path = Path(dest) if dest is not None else default_destination(out_dir)
    write_text_atomic(path, viewer_html(scene_data(inp, robot)))
    return path


def write_viewer_of(dest: str | Path, inp: ViewerInput, robot) -> Path:
    """Write the page of ``inp`` (e.g. :func:`viewer_input` of the planner's arrays, which
    spares reading the CSVs back) to ``dest``."""
    write_text_atomic(dest, viewer_html(scene_data(inp, robot)))
    return Path(dest)
