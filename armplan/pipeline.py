"""The planning pipeline: problem -> robot -> IK -> path -> timing -> simulation -> export.

Only this module knows the order of the stages. :func:`plan_problem` runs them and returns a
:class:`PlanResult`; :func:`write_outputs` writes the output folder atomically (built in a
temporary folder, renamed at the end). Library code: it reports progress through a callback,
never prints.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from armplan.collision.check import ClearanceReport
from armplan.collision.validate import (check_planned, collision_model, contact_spec,
                                        problem_urdf, refuse_colliding_waypoints)
from armplan.errors import InputError, PlanningError
from armplan.failures import Failure, limit_failures, messages
from armplan.io import viewer
from armplan.io.export import (atomic_dir, dumps, file_sha256, trajectory_table, versions,
                               write_text_atomic)
from armplan.io.plotset import (MAX_FRAMES, SIM_JOBS, TRAJECTORY_JOBS, PendingPlots,
                                PlotFolder, make_plots)
from armplan.model.dynamics import Dynamics
from armplan.model.kinematics import fk_rp, quat_from_matrix
from armplan.model.moving import MovingJoints
from armplan.path.blend import blend_hands
from armplan.path.figures import BlendFigures
from armplan.path.follow import plan_path
from armplan.path.jointpath import JointPath, PathReport
from armplan.problem.types import Problem
from armplan.sim.config import SimConfig, Tolerances
from armplan.sim.control import Gains
from armplan.sim.controllers import CONTROLLERS
from armplan.sim.report import SimulationReport, sim_table, write_sim_csv
from armplan.sim.simulate import simulate
from armplan.timing import TimingLimits, check_trajectory
from armplan.timing.check import LimitReport
from armplan.timing.methods import TIMING_METHODS
from armplan.timing.trajectory import Trajectory

log = logging.getLogger(__name__)

Progress = Callable[[str], None]


@dataclass(eq=False)
class PlanResult:
    """Everything a planning run produced.

    ``path`` carries the path stage's :class:`~armplan.path.jointpath.PathReport`, ``traj``
    the timing method's :class:`~armplan.timing.trajectory.TimingReport`. ``limit_ratios``:
    the largest |x| / limit of each kind at 1 kHz; ``limit_report``: the full check
    (:class:`armplan.timing.check.LimitReport`: per joint, and the worst joint and time of
    each kind; summary.json's ``limit_report`` is its ``as_dict()``). ``hands`` maps each
    moving tool frame to (positions (N, 3) m, quaternions (N, 4) w, x, y, z) along the
    trajectory, in the robot base frame. ``sim``: the tracking in PyBullet (None when ``simulation.enabled`` is
    false); ``clearance``: the 1 kHz clearance check. ``stage_s``: wall time per stage, s.
    ``failures``: the pass/fail tolerances that were not met (empty: passed). ``summary``:
    summary.json's content, built from the fields above.
    """

    problem: Problem
    path: JointPath
    traj: Trajectory
    limit_ratios: dict[str, float]
    limit_report: LimitReport
    hands: dict[str, tuple[np.ndarray, np.ndarray]]
    sim: SimulationReport | None
    stage_s: dict[str, float] = field(default_factory=dict)
    clearance: ClearanceReport | None = None
    failures: list[Failure] = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return not self.failures


def _noop(_: str) -> None:
    pass


# ----------------------------------------------------------------------------- stages


def moving_joints(problem: Problem) -> MovingJoints:
    """The joints that move: the problem's chain, or both hands (``chains``: the chains whose
    tool frames are planned, one or right and left)."""
    return problem.moving


def run_path(problem: Problem, collision=None) -> JointPath:
    """The joint path through the problem's waypoints (raises PlanningError subclasses);
    ``collision`` (an armplan.collision.CollisionModel) is avoided when given."""
    try:
        return _run_path(problem, collision)
    except PlanningError as exc:
        # the path stage speaks of segments and waypoints by index: say which file
        src = str(problem.source or "")
        if src and not str(exc).startswith(src):
            raise type(exc)(f"{src}: {exc}") from None
        raise


def _run_path(problem: Problem, collision) -> JointPath:
    opts = problem.path
    moving = problem.moving
    hands = [list(t.waypoints) for t in problem.targets]  # in moving.chains order
    dist = [opts.blend if w.blend is None else w.blend for w in hands[0]]
    blends = []
    if any(d > 0 for d in dist):
        hands, per_hand = blend_hands(hands, dist)
        labels = [t.chain if len(hands) > 1 else None for t in problem.targets]
        blends = [BlendFigures.of(b, h) for h, bs in zip(labels, per_hand) for b in bs]
    q_full = np.array([problem.start.get(n, 0.0) for n in problem.robot.joint_names])
    q0 = np.array([problem.start.get(n, 0.0) for n in moving.joint_names], dtype=float)
    path = plan_path(moving, hands, q_start=q0, options=opts, collision=collision,
                     q_full=q_full)
    return replace(path, report=replace(path.report, blends=tuple(blends)))


def timing_limits(problem: Problem, joint_names: tuple[str, ...]):
    """TimingLimits of the moving joints after the problem's scale factors and overrides."""
    vals: dict[str, dict[str, float]] = {}
    for chain in moving_joints(problem).chains:
        cl = problem.chain_limits(chain)
        for i, n in enumerate(cl.joint_names):
            vals.setdefault(n, {k: float(getattr(cl, k)[i]) for k in
                                ("lower", "upper", "velocity", "acceleration", "jerk",
                                 "effort")})
    get = lambda k: np.array([vals[n][k] for n in joint_names])  # noqa: E731
    return TimingLimits(tuple(joint_names), get("velocity"), get("acceleration"), get("jerk"),
                        get("effort")), {n: vals[n] for n in joint_names}


def run_timing(problem: Problem, path: JointPath, moving: MovingJoints, dyn: Dynamics,
               limits, collision=None) -> Trajectory:
    """Time the path with the problem's method (:data:`armplan.timing.methods.TIMING_METHODS`);
    a method that leaves the path keeps the clearance of ``collision`` (a CollisionModel)."""
    method = TIMING_METHODS[problem.timing.method]
    kw = {}
    if method.keeps_clearance and collision is not None and not moving.both:
        from armplan.collision.smooth import SmoothClearance  # heavy: CasADi

        q_full = np.array([problem.start.get(n, 0.0) for n in problem.robot.joint_names])
        kw["clearance"] = SmoothClearance(collision, moving.joint_names, q_full)
    return method.run(path, moving, dyn, limits, problem.timing, problem.output.sample_period,
                      **kw)


def ruckig_deviation(problem: Problem, path: JointPath, traj: Trajectory) -> float:
    """Upper bound (m) of the hand's deviation from the commanded lines and arcs for a ruckig
    trajectory through :func:`segment_end_configurations`: the path's own deviation plus, on every
    Cartesian segment, the distance of each hand sample of the matching ruckig move from the
    spline's hand curve over that segment (sampled finely). Joint-space segments command no
    hand path and are not measured. Without segment information every sample is measured
    against the whole curve."""
    names = list(path.joint_names)
    tnames = list(traj.joint_names)
    windows = _ruckig_windows(path, traj)
    worst = 0.0
    for (s0, s1), (t0, t1) in windows:
        s = np.linspace(s0, s1, max(20 * path.s.shape[0], 5000))
        qs = path(s)
        sel = (traj.t >= t0 - 1e-9) & (traj.t <= t1 + 1e-9)
        for chain in moving_joints(problem).chains:
            curve = fk_rp(chain, qs[:, [names.index(j) for j in chain.joint_names]])[1]
            hand = fk_rp(chain, traj.q[sel][:, [tnames.index(j) for j in chain.joint_names]])[1]
            d, _ = cKDTree(curve).query(hand)
            step = float(np.max(np.linalg.norm(np.diff(curve, axis=0), axis=1)))
            worst = max(worst, float(np.max(d)) + 0.5 * step)
    return float(path.report.max_position_deviation_m) + worst


def _ruckig_windows(path: JointPath, traj: Trajectory) -> list[tuple[tuple[float, float],
                                                                    tuple[float, float]]]:
    """((s0, s1), (t0, t1)) of every Cartesian segment: its s range on the path and the time
    window of the ruckig move that replaces it (one move per segment, see
    :func:`segment_end_configurations`)."""
    seg = np.asarray(path.knot_segment)
    ends_t = traj.report.segment_ends_s
    whole = [((float(path.s[0]), float(path.s[-1])), (0.0, traj.duration))]
    if seg.shape[0] != path.q.shape[0] or ends_t is None:
        return whole
    ids = list(np.unique(seg))
    if len(ends_t) != len(ids):
        return whole
    kind = {sg.waypoint: sg.kind for sg in path.report.segments}
    out, prev_k, prev_t = [], 0, 0.0
    for w, te in zip(ids, ends_t):
        k = int(np.flatnonzero(seg == w)[-1])
        if kind.get(int(w)) != "joint":
            out.append(((float(path.s[prev_k]), float(path.s[k])), (prev_t, float(te))))
        prev_k, prev_t = k, float(te)
    return out


POSITION_TOL = 1e-6
"""Joint position limits hold to this (rad) on every sample of the trajectory."""


def position_limit_excess(traj: Trajectory, limit_table: dict) -> Failure | None:
    """The worst excursion of any joint beyond its position limits (the path keeps to them;
    ruckig's moves between waypoints can overshoot), as a ``position_limit`` failure, or
    None."""
    lo = np.array([limit_table[n]["lower"] for n in traj.joint_names])
    hi = np.array([limit_table[n]["upper"] for n in traj.joint_names])
    ex = np.maximum(traj.q - hi, lo - traj.q)
    i, j = np.unravel_index(int(np.argmax(ex)), ex.shape)
    if ex[i, j] <= POSITION_TOL:
        return None
    return Failure("position_limit", traj.joint_names[j], float(ex[i, j]),
                   time_s=float(traj.t[i]))


def hand_poses(problem: Problem, traj: Trajectory) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Tool-frame positions and quaternions of every moving hand along ``traj``."""
    out = {}
    names = list(traj.joint_names)
    for chain in moving_joints(problem).chains:
        cols = [traj.q[:, names.index(j)] if j in names else
                np.full(traj.q.shape[0], problem.start.get(j, 0.0)) for j in chain.joint_names]
        R, p = fk_rp(chain, np.column_stack(cols))
        out[chain.tool_name] = (p, quat_from_matrix(R))
    return out


def run_simulation(problem: Problem, traj: Trajectory, dyn: Dynamics, contacts=None):
    """Track ``traj`` in PyBullet with the problem's controller and mismatch; ``contacts``
    (an armplan.sim.contacts.ContactSpec): count contacts during the simulation."""
    so = problem.simulation
    c = problem.controller
    kind = CONTROLLERS[c.kind]
    robot = problem.robot
    cfg = SimConfig(dt=so.dt, settle=so.duration_pad, controllers=(c.kind, kind.baseline),
                    hold_q={n: v for n, v in problem.start.items()
                            if n not in traj.joint_names},
                    compare_exact=True,
                    # how the problem file's kp/kv read (pd_gravity: joint gains, N m/rad)
                    pd_gains=kind.problem_gains)
    tol = Tolerances(rms_joint_error=problem.tolerances.rms_joint_error,
                     hand_error_mm=problem.tolerances.max_hand_error * 1e3)
    gains = Gains.from_values(robot.nq, c.kp, c.kv, c.integral)
    payload = float(max(problem.payload.values(), default=0.0))  # kg in each planned hand
    return simulate(traj, robot, gains=gains, mismatch=so.mismatch, tolerances=tol, config=cfg,
                    payload=payload, dynamics=dyn, contacts=contacts)


# ----------------------------------------------------------------------------- the pipeline


def plan_problem(problem: Problem, progress: Progress | None = None,
                 on_trajectory: Callable[[PlanResult], None] | None = None) -> PlanResult:
    """Run every stage on ``problem``.

    Raises UnreachableError / PlanningError / InfeasibleError (exit code 1) when the problem
    cannot be planned; tolerance failures are returned in ``PlanResult.failures``.
    ``on_trajectory``: called once the trajectory and its checks are done, before the
    simulation, with a PlanResult without the simulation (e.g. :meth:`Outputs.trajectory`,
    whose plots then draw while the simulation runs).
    """
    say = progress or _noop
    stage: dict[str, float] = {}
    robot = problem.robot

    t0 = time.perf_counter()
    dyn = Dynamics.from_robot(robot, payload=problem.payload or None)

    cm = collision_model(problem)
    refuse_colliding_waypoints(problem, cm)
    stage["model"] = time.perf_counter() - t0

    say(f"path: IK and Cartesian following of {sum(len(t.waypoints) for t in problem.targets)}"
        " waypoint(s)")
    t0 = time.perf_counter()
    path = run_path(problem, cm)  # avoids the body, the obstacles and the held object
    stage["ik_and_path"] = time.perf_counter() - t0
    pr = path.report
    say(f"path: {pr.knots} knots, max deviation "
        f"{1e3 * pr.max_position_deviation_m:.3f} mm / "
        f"{math.degrees(pr.max_orientation_deviation_rad):.3f} deg "
        f"({stage['ik_and_path']:.2f} s)")

    moving = MovingJoints(robot, path.chain)
    limits, limit_table = timing_limits(problem, path.joint_names)
    method = TIMING_METHODS[problem.timing.method]
    say(f"timing: {method.name} {method.progress(path, problem.timing)}")
    t0 = time.perf_counter()
    try:
        traj = run_timing(problem, path, moving, dyn, limits, cm)
    except InputError as exc:  # a bound on the samples: say which file it comes from
        if exc.source:
            raise
        raise InputError(exc.message, source=problem.source, path=exc.path) from None
    stage["timing"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    report = check_trajectory(traj, dyn, moving, limits)
    stage["limit_check"] = time.perf_counter() - t0
    ratios = {k: float(report.max(k)) for k in ("velocity", "acceleration", "jerk", "effort")}
    say(f"timing: duration {traj.duration:.3f} s, max ratio to limits " + ", ".join(
        f"{k} {v:.3f}" for k, v in ratios.items()) + f" ({stage['timing']:.2f} s)")

    hands = hand_poses(problem, traj)
    sim = None
    failures: list[Failure] = []
    if method.leaves_cartesian_segments:
        dev = ruckig_deviation(problem, path, traj)
        path = replace(path, report=replace(
            path.report, max_position_deviation_m=dev,
            deviation_measured_on="the ruckig trajectory (bound, see ruckig_deviation)"))
        if dev > problem.path.tol_pos:
            failures.append(Failure("path_deviation", method.name, dev, problem.path.tol_pos))
    over = position_limit_excess(traj, limit_table)
    if over is not None:
        failures.append(over)

    t0 = time.perf_counter()
    clearance, collision_failures = check_planned(problem, path, traj, cm)
    stage["clearance_check"] = time.perf_counter() - t0
    failures.extend(collision_failures)
    say(f"clearance: min {1e3 * clearance.min_clearance:.1f} mm ({clearance.min_pair}, "
        f"t = {clearance.min_time:.3f} s), {clearance.samples} samples x "
        f"{len(clearance.pairs)} pairs ({stage['clearance_check']:.2f} s)")
    limit_tol = problem.tolerances.max_limit_ratio
    checked = ("velocity", "acceleration", "effort") + (
        ("jerk",) if method.limits_jerk else ())
    if on_trajectory is not None:
        early = PlanResult(problem=problem, path=path, traj=traj, limit_ratios=ratios,
                           limit_report=report, hands=hands, sim=None, stage_s=dict(stage),
                           failures=failures + limit_failures(ratios, checked, limit_tol),
                           clearance=clearance)
        early.summary = build_summary(early, limit_table)
        on_trajectory(early)
    if problem.simulation.enabled:
        say("simulation: computed torque and PD + gravity in PyBullet")
        t0 = time.perf_counter()

        sim = run_simulation(problem, traj, dyn, contacts=contact_spec(problem, cm))
        stage["simulation"] = time.perf_counter() - t0
        p = sim.primary
        say(f"simulation: rms joint error {p.rms_error:.3e} rad, max hand error "
            f"{p.hand_error_max_mm:.3f} mm ({stage['simulation']:.2f} s, "
            f"{p.real_time_factor:.0f}x real time)")
        contacts = p.contacts
        touched = set(contacts.failures)  # a PyBullet contact is one of the run's failures
        failures.extend(Failure("contact", "pybullet", detail={"text": f}) if f in touched
                        else Failure("tracking", p.controller, detail={"text": f})
                        for f in p.failures)
        clearance.scene["pybullet_contacts"] = contacts.as_dict()
        say(f"simulation: {contacts.contact_samples} of {contacts.samples} steps in contact "
            f"in PyBullet (checked every {contacts.every} step(s) during the simulation)")
    failures.extend(limit_failures(ratios, checked, limit_tol))
    result = PlanResult(problem=problem, path=path, traj=traj, limit_ratios=ratios,
                        limit_report=report, hands=hands, sim=sim, stage_s=stage, failures=failures,
                        clearance=clearance)
    result.summary = build_summary(result, limit_table)
    return result


# ----------------------------------------------------------------------------- outputs


def _path_summary(report: PathReport, problem: Problem) -> dict:
    keep = ("max_position_deviation_m", "max_orientation_deviation_rad", "at_max_deviation",
            "max_joint_step_rad", "max_knot_step_rad", "joint_step_bound_rad",
            "min_limit_distance_rad", "min_limit_distance_joint", "knots", "ik_method", "hands",
            "solve_time_s", "parameter", "branch_changes", "blends",
            "max_roll_deviation_rad", "orientation_targets", "avoidance")
    info = report.as_dict()
    out = {k: info[k] for k in keep if k in info}
    out["tolerance_position_m"] = problem.path.tol_pos
    out["tolerance_orientation_rad"] = problem.path.tol_rot
    if problem.path.tol_roll is not None:
        out["tolerance_roll_rad"] = problem.path.tol_roll
    return out


def _enforced(problem: Problem) -> dict:
    """What the timing method keeps (its declared capabilities in the registry) and whether the
    problem file named it (``default``: :data:`armplan.timing.methods.DEFAULT_METHOD`)."""
    m = TIMING_METHODS[problem.timing.method]
    return {"enforces": list(m.enforces),
            "chosen_by": "problem file" if problem.timing.named else "default"}


def build_summary(result: PlanResult, limit_table: dict) -> dict:
    """The JSON summary: every figure of the run, with versions, problem hash and seed."""
    pb = result.problem
    tr = result.traj
    src = Path(pb.source)
    summary = {
        "problem": pb.name,
        "problem_file": str(pb.source),
        "problem_sha256": file_sha256(src) if src.exists() else None,
        "seed": pb.seed,
        "robot": pb.robot.name,
        "robot_file": None if pb.robot_spec in ("humanoid", None) else str(pb.robot.source),
        "chain": result.path.chain,
        "joints": list(tr.joint_names),
        "hands": list(result.hands),
        "fixed_joints": {n: pb.start.get(n, 0.0) for n in pb.robot.joint_names
                         if n not in tr.joint_names},
        "waypoints": {pb.robot.chain(t.chain).tool_name: [w.position for w in t.waypoints]
                      for t in pb.targets},
        "limits": limit_table,
        # the shapes as data (armplan.model.shapes.Shape.as_dict), for the viewer
        "obstacles": [s.as_dict() for s in pb.collision.obstacles],
        "held": [s.as_dict() for s in pb.collision.held],
        "duration_s": tr.duration,
        "samples": int(tr.t.shape[0]),
        "sample_period_s": tr.dt,
        "max_limit_ratio": result.limit_ratios,
        "limit_report": result.limit_report.as_dict(),
        "path": _path_summary(result.path.report, pb),
        "timing": {"method": tr.method, **_enforced(pb),
                   **{k: v for k, v in tr.report.as_dict().items()
                      if not isinstance(v, np.ndarray) or v.size <= 16}},
        "stage_seconds": result.stage_s,
        "passed": result.passed,
        "failures": messages(result.failures),
        "versions": versions(),
    }
    if result.sim is not None:
        summary["simulation"] = result.sim.as_dict()
    if result.clearance is not None:
        summary["collision"] = result.clearance.as_dict()
    return summary


def write_outputs(result: PlanResult, out_dir: str | Path, progress: Progress | None = None,
                  plot_executor=None) -> Path:
    """Write the output folder atomically: trajectory.csv, sim.csv, summary.json, robot.urdf,
    viewer.html, plots/. An interrupted or failed write leaves no folder (and an old one untouched).
    ``plot_executor``: draw the plots on its workers (:func:`armplan.io.plotpool.plot_pool`)."""
    with Outputs.open(out_dir, progress, plot_executor) as outputs:
        outputs.finish(result)
    return Path(out_dir)


class Outputs:
    """An output folder being written, in a temporary folder beside it (renamed into place
    when :meth:`open`'s block ends without an error; removed otherwise).

    :meth:`trajectory` writes what the trajectory alone gives (trajectory.csv, robot.urdf, a
    first summary.json) and hands the figures drawn from them to the plot workers, so that
    they draw while the simulation runs; :meth:`finish` writes the rest (sim.csv, the final
    summary.json, viewer.html) and waits for the plots. Both read the same files as
    ``armplan plot DIR`` (:class:`armplan.io.plotset.PlotFolder`): the same figures."""

    def __init__(self, out: Path, tmp: Path, progress: Progress | None, plot_executor) -> None:
        self.out, self.tmp = out, tmp
        self.say = progress or _noop
        self.executor = plot_executor
        self.export_s = 0.0  # s spent writing (not waiting for the simulation in between)
        self.plots: PendingPlots | None = None
        self.outputs: list[str] = []

    @classmethod
    @contextlib.contextmanager
    def open(cls, out_dir: str | Path, progress: Progress | None = None, plot_executor=None):
        out = Path(out_dir)
        with atomic_dir(out) as tmp:
            try:
                yield cls(out, tmp, progress, plot_executor)
            except BaseException:  # the workers stop before the folder they draw into goes
                stop = getattr(plot_executor, "terminate", None)
                if stop is not None:
                    stop()
                raise

    def _relative_robot_file(self, summary: dict) -> None:
        if summary.get("robot_file"):  # relative to the folder, so plot works from anywhere
            summary["robot_file"] = os.path.relpath(Path(summary["robot_file"]).resolve(),
                                                    self.out.resolve())

    def _frames(self, problem: Problem) -> int:
        return min(max(problem.output.frames, 2), MAX_FRAMES)

    def trajectory(self, result: PlanResult) -> None:
        """trajectory.csv, robot.urdf and a first summary.json of ``result`` (its simulation
        may be missing yet); with a plot executor, the figures drawn from them start."""
        tmp = self.tmp
        t0 = time.perf_counter()
        self._relative_robot_file(result.summary)
        (tmp / "trajectory.csv").write_text(trajectory_table(result.traj, result.hands),
                                            encoding="utf-8")
        (tmp / "robot.urdf").write_text(problem_urdf(result.problem), encoding="utf-8")
        self.outputs = ["trajectory.csv", "robot.urdf", "summary.json"]
        # plotset reads summary.json: write a first one, the final one (with the export
        # time) last of all, so its presence marks a finished folder.
        write_text_atomic(tmp / "summary.json", dumps(result.summary))  # workers read it
        if result.problem.output.plots and self.executor is not None:
            self.say("plots: joint profiles, hand path, tracking, bone frames")
            (tmp / "plots").mkdir()
            self.plots = PendingPlots().submit(
                PlotFolder(tmp, self._frames(result.problem)), tmp / "plots", TRAJECTORY_JOBS,
                self.executor)
        self.export_s += time.perf_counter() - t0

    def finish(self, result: PlanResult) -> None:
        """The rest of the folder for the complete ``result``: sim.csv, viewer.html, the plots
        (waited for), and the final summary.json."""
        tmp = self.tmp
        if not self.outputs:
            self.trajectory(result)
        else:
            self._relative_robot_file(result.summary)
        t0 = time.perf_counter()
        outputs = self.outputs
        if result.sim is not None:
            write_sim_csv(tmp / "sim.csv", result.sim.primary)
            outputs.append("sim.csv")
        write_text_atomic(tmp / "summary.json", dumps(result.summary))  # workers read it
        if self.plots is not None:  # the tracking figure draws while the viewer is written
            self.plots.submit(PlotFolder(tmp, self._frames(result.problem)), tmp / "plots",
                              SIM_JOBS, self.executor)
        if result.problem.output.viewer:
            self.say("viewer: the 3-D page of the motion")
            sim_cols = None
            if result.sim is not None:
                sim_cols = viewer.table_columns(*sim_table(result.sim.primary))
            inp = viewer.viewer_input(viewer.trajectory_columns(result.traj, result.hands),
                                      sim_cols, result.summary, result.problem.robot,
                                      name=result.problem.name)
            viewer.write_viewer_of(tmp / viewer.FILE_NAME, inp, result.problem.robot)
            outputs.append(viewer.FILE_NAME)
        if result.problem.output.plots:
            if self.plots is None:
                self.say("plots: joint profiles, hand path, tracking, bone frames")
                make_plots(tmp, frames=self._frames(result.problem), executor=self.executor)
            else:  # drawing since trajectory()
                self.plots.wait()
            outputs.append("plots/")
        result.stage_s["export"] = self.export_s + time.perf_counter() - t0
        result.summary["stage_seconds"] = dict(result.stage_s)
        result.summary["outputs"] = sorted(outputs)
        write_text_atomic(tmp / "summary.json", dumps(result.summary))  # workers read it
