"""Time parametrization: a JointPath becomes a Trajectory under joint limits.

* :func:`toppra_parametrize` - time-optimal on the fixed path (velocity, acceleration, torque);
* :func:`ruckig_point_to_point`, :func:`ruckig_waypoints` - jerk-limited state-to-state moves;
* :func:`optimize_path_timing` - CasADi, on the fixed path with jerk and torque limits;
* :func:`optimize_free` - CasADi, free joint path between two configurations or hand poses,
  minimum time or effort, with jerk and torque limits (:mod:`armplan.timing.trajopt`);
  :func:`optimize_free_moves` chains such moves through configurations;
* :func:`rnea_function` - inverse dynamics as a CasADi function (from the DH description);
* :mod:`armplan.timing.check` - the 1 kHz limit check every result passes.
"""

from armplan.timing.casadi_dynamics import rnea_function
from armplan.timing.check import LimitReport, check_trajectory
from armplan.timing.limits import KINDS, TimingLimits
from armplan.timing.optimize import optimize_path_timing
from armplan.timing.ruckig_ import ruckig_point_to_point, ruckig_waypoints
from armplan.timing.toppra_ import make_grid, toppra_parametrize
from armplan.timing.trajopt import optimize_free, optimize_free_moves

__all__ = ["KINDS", "LimitReport", "TimingLimits", "check_trajectory", "make_grid",
           "optimize_free", "optimize_free_moves", "optimize_path_timing", "rnea_function", "ruckig_point_to_point",
           "ruckig_waypoints", "toppra_parametrize"]
