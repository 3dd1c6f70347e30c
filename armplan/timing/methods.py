"""The timing methods behind one signature, each with its declared capabilities.

:data:`TIMING_METHODS` maps a method's name (the problem file's ``timing.method``) to a
:class:`TimingMethod`: ``run(path, moving, dyn, limits, options, dt) -> Trajectory`` and what it
guarantees, so that the pipeline and the command line ask a method what it does instead of
testing its name. :class:`TimingOptions` is the stage's own options (the problem file's
``timing`` block, SI units). Light to import: each method imports its solver (toppra, ruckig,
CasADi, all heavy) when it runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Literal

import numpy as np

if TYPE_CHECKING:  # annotations only: reading a problem file must not load scipy
    from armplan.path.jointpath import JointPath
    from armplan.timing.trajectory import Trajectory

MethodName = Literal["toppra", "ruckig", "casadi", "optimal"]
Objective = Literal["time", "effort"]


DEFAULT_METHOD: MethodName = "casadi"
"""The method of a problem that names none: jerk-limited and on the path, so every limit the
robot declares (velocity, acceleration, jerk, torque) holds and the hand keeps the commanded
lines and arcs (and the joint path the path stage proved collision-free). Measured (issue 16):
0.2-0.8 s wall per bundled example at load 4-5; ``toppra`` (no jerk limit: 177x the robot's
jerk limit on reach) stays selectable. On the three examples made only of joint moves ruckig,
which moves between the segment ends in joint space instead of along the path stage's joint
path, was 1.30x faster on ``joint_moves`` (1.996 s against 2.593 s, the same limits), 1.14x
slower on ``over_box`` (0.772 s against 0.677 s) and on ``around_post`` cut through the post
(the hand 20.6 mm inside it, 189 steps in contact in PyBullet: exit 3) where the path stage
had planned around it; so ruckig is chosen only by name (as ``joint_moves.yaml`` does)."""


@dataclass(frozen=True)
class TimingOptions:
    """method (a name of :data:`TIMING_METHODS`); grid_points; start/end path speed ds/dt in
    1/s; objective time|effort and intervals (per move) of ``optimal``; ``named``: False when
    the problem file names no method (the method is then :data:`DEFAULT_METHOD`)."""

    method: MethodName = DEFAULT_METHOD
    grid_points: int = 100
    start_velocity: float = 0.0
    end_velocity: float = 0.0
    objective: Objective = "time"
    intervals: int = 30
    named: bool = True


def segment_end_configurations(path: JointPath) -> np.ndarray:
    """The start and the configuration at the end of every path segment (the waypoints' IK
    solutions), or every knot of a path that carries no segment information: what ruckig and
    the free-path optimization move between (rest to rest for ``optimal``).

    ruckig moves in joint space between them (jerk-limited, time-optimal per segment); on
    Cartesian segments the hand then leaves the line or arc, which
    :func:`armplan.pipeline.ruckig_deviation` measures. Passing every knot of a Cartesian
    segment instead took 7-89 s instead of 0.7-3.5 s on the example problems and still left
    the path by 24-90 mm (0.5-183 mm now): either way far beyond a path tolerance (the
    zero-acceleration states at close knots made every short ruckig segment overshoot)."""
    return path.q[segment_end_knots(path)]


def segment_end_knots(path: JointPath) -> np.ndarray:
    """Indices of the knots :func:`segment_end_configurations` returns."""
    seg = np.asarray(path.knot_segment)
    if seg.shape[0] != path.q.shape[0]:
        return np.arange(path.q.shape[0])
    ends = [0] + [int(np.flatnonzero(seg == k)[-1]) for k in np.unique(seg)]
    return np.array(sorted(set(ends)), dtype=int)


Runner = Callable[..., "Trajectory"]


@dataclass(frozen=True)
class TimingMethod:
    """A timing method and what it declares.

    follows_path: the trajectory stays on the joint path q(s) (False: it moves in joint space
      between :func:`segment_end_configurations`); leaves_cartesian_segments: on a Cartesian
      segment the hand may leave the commanded line or arc (then measured and checked against
      ``path.tolerance.position``); limits_jerk, limits_torque: the jerk and torque limits are
      constraints of the method or enforced by its retries (ruckig rescales a move until its
      torque holds); every result is checked at 1 kHz against all limits anyway;
      joint_segments_only: every segment must be ``joint`` (the joint path is free);
      keeps_clearance: ``run`` takes ``clearance=`` (a
      :class:`~armplan.collision.smooth.SmoothClearance`) and keeps the pairs' margins
      itself (a method that follows the collision-free path needs none);
      produces: the ``method`` of the Trajectory it returns (what summary.json reports).
    """

    name: str
    run: Runner
    produces: str
    follows_path: bool
    leaves_cartesian_segments: bool
    limits_jerk: bool
    limits_torque: bool
    joint_segments_only: bool = False
    keeps_clearance: bool = False
    limits_velocity: bool = True
    limits_acceleration: bool = True

    @property
    def enforces(self) -> tuple[str, ...]:
        """The limit kinds the method keeps (summary.json's ``timing.enforces``), from its
        declared capabilities: velocity, acceleration, jerk, torque."""
        return tuple(k for k, on in (("velocity", self.limits_velocity),
                                     ("acceleration", self.limits_acceleration),
                                     ("jerk", self.limits_jerk), ("torque", self.limits_torque))
                     if on)

    def progress(self, path: JointPath, options: TimingOptions) -> str:
        """What the method works on, for the progress line."""
        if self.follows_path:
            return f"on {options.grid_points} grid points"
        return f"through {len(segment_end_configurations(path))} joint configurations"


# The solvers are imported inside the runners: toppra, ruckig and CasADi are heavy. Each
# runner takes the moving joints (armplan.model.moving.MovingJoints) and hands them on.

def _toppra(path, moving, dyn, limits, o: TimingOptions, dt: float) -> Trajectory:
    from armplan.timing.toppra_ import toppra_parametrize  # heavy: toppra

    # The grid must resolve the path: at least 2 grid intervals per spline interval (a
    # 100-point grid on a 160-knot path lands far above the optimum).
    n_grid = max(o.grid_points, 2 * (len(path.s) - 1))
    return toppra_parametrize(path, moving, dyn, limits, n_grid=n_grid,
                              sd_start=o.start_velocity,
                              sd_end=o.end_velocity, dt=dt)


def _casadi(path, moving, dyn, limits, o: TimingOptions, dt: float) -> Trajectory:
    from armplan.timing.optimize import optimize_path_timing  # heavy: CasADi

    return optimize_path_timing(path, moving, dyn, limits, n_grid=o.grid_points,
                                sd_start=o.start_velocity, sd_end=o.end_velocity, dt=dt)


def _ruckig(path, moving, dyn, limits, o: TimingOptions, dt: float) -> Trajectory:
    from armplan.timing.ruckig_ import ruckig_waypoints  # heavy: ruckig

    return ruckig_waypoints(moving, dyn, segment_end_configurations(path), limits=limits,
                            dt=dt)


def _optimal(path, moving, dyn, limits, o: TimingOptions, dt: float,
             clearance=None) -> Trajectory:
    from armplan.timing.trajopt import optimize_free_moves  # heavy: CasADi

    knots = segment_end_knots(path)
    return optimize_free_moves(moving, dyn, path.q[knots], objective=o.objective,
                               n_intervals=o.intervals, limits=limits, dt=dt, path=path,
                               knots=knots, clearance=clearance)


TIMING_METHODS: dict[str, TimingMethod] = {m.name: m for m in (
    TimingMethod("toppra", _toppra, "toppra", follows_path=True,
                 leaves_cartesian_segments=False, limits_jerk=False, limits_torque=True),
    TimingMethod("casadi", _casadi, "casadi-path", follows_path=True,
                 leaves_cartesian_segments=False, limits_jerk=True, limits_torque=True),
    TimingMethod("ruckig", _ruckig, "ruckig", follows_path=False,
                 leaves_cartesian_segments=True, limits_jerk=True, limits_torque=True),
    TimingMethod("optimal", _optimal, "casadi-free", follows_path=False,
                 leaves_cartesian_segments=False, limits_jerk=True, limits_torque=True,
                 joint_segments_only=True, keeps_clearance=True),
)}


def method_of(trajectory_method: str) -> TimingMethod | None:
    """The registered method that produces trajectories named ``trajectory_method`` (the
    ``timing.method`` of summary.json), or None."""
    return next((m for m in TIMING_METHODS.values() if m.produces == trajectory_method), None)
