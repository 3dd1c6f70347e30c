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

# Imported on first use (PEP 562): toppra, ruckig and CasADi are heavy, and importing
# armplan.timing.trajectory (the Trajectory type) must not pay for them.
_LAZY = {
    "KINDS": "armplan.timing.limits",
    "LimitReport": "armplan.timing.check",
    "TimingLimits": "armplan.timing.limits",
    "check_trajectory": "armplan.timing.check",
    "make_grid": "armplan.timing.toppra_",
    "optimize_free": "armplan.timing.trajopt",
    "optimize_free_moves": "armplan.timing.trajopt",
    "optimize_path_timing": "armplan.timing.optimize",
    "rnea_function": "armplan.timing.casadi_dynamics",
    "ruckig_point_to_point": "armplan.timing.ruckig_",
    "ruckig_waypoints": "armplan.timing.ruckig_",
    "toppra_parametrize": "armplan.timing.toppra_",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib  # heavy: loads the solver modules on first use

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["KINDS", "LimitReport", "TimingLimits", "check_trajectory", "make_grid",
           "optimize_free", "optimize_free_moves", "optimize_path_timing", "rnea_function", "ruckig_point_to_point",
           "ruckig_waypoints", "toppra_parametrize"]
