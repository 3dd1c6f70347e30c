"""The limit rows of the fixed-path timing NLP at one point of the s grid, shared by its
solvers (:mod:`armplan.timing.optimize`: IPOPT and fatrop on the whole NLP;
:mod:`armplan.timing.pathipm`: the banded interior-point solver, point by point)."""

from __future__ import annotations

import casadi as ca

END_INTERVALS = 4
"""Intervals at each end of the grid that get extra rows at END_FRACTIONS (below)."""
END_FRACTIONS = (0.25, 0.75)
"""Near the clamped ends (q' -> 0, sd ~ sqrt(s)) jerk and acceleration peak between the grid
point and the midpoint: without rows there the first solve overshot the jerk limit by 1-2 %
at 1 kHz and needed re-solves."""


def end_subpoints(N: int) -> list[tuple[int, float]]:
    """(interval, fraction) of the extra rows near both ends."""
    k = min(END_INTERVALS, N // 2)
    return [(i, f) for i in sorted(set(range(k)) | set(range(N - k, N))) for f in END_FRACTIONS]


def point_functions(n: int) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The limit rows of one point, as SX functions of (sd c, b = sd^2 or its quadratic
    interpolant, path acceleration a, path-acceleration slope(s) a', path data, limits):
    at a grid point (velocity, acceleration, torque, jerk left and right of it), at an
    interval midpoint (velocity, acceleration, torque, jerk) and at an extra end point
    (velocity, acceleration, jerk). Every row is value / limit, bounded by [-1, 1]."""
    ck, bk, ak, slL, slR = (ca.SX.sym(k) for k in ("c", "b", "a", "slL", "slR"))
    dq, ddq, dddq, dddqL, ta, tb, tc, v, am, jm, tm, fv, fc, eps = (
        ca.SX.sym(k, n) for k in ("dq", "ddq", "dddq", "dddqL", "ta", "tb", "tc", "v", "am",
                                   "jm", "tm", "fv", "fc", "eps"))
    qd = dq * ck
    vel = qd / v
    acc = (ddq * bk + dq * ak) / am
    tau = (ta * ak + tb * bk + tc + fv * qd + fc * ca.tanh(qd / eps)) / tm
    jerk_r = ck * (dddq * bk + 3 * ddq * ak + dq * slR) / jm
    jerk_l = ck * (dddqL * bk + 3 * ddq * ak + dq * slL) / jm
    grid = ca.Function("grid_point", [ck, bk, ak, slL, slR, dq, ddq, dddq, dddqL, ta, tb, tc,
                                      v, am, jm, tm, fv, fc, eps],
                       [ca.vertcat(vel, acc, tau, jerk_l, jerk_r)])
    mid = ca.Function("mid_point", [ck, bk, ak, slR, dq, ddq, dddq, ta, tb, tc, v, am, jm, tm,
                                    fv, fc, eps], [ca.vertcat(vel, acc, tau, jerk_r)])
    sub = ca.Function("end_point", [ck, bk, ak, slR, dq, ddq, dddq, v, am, jm],
                      [ca.vertcat(vel, acc, jerk_r)])
    return grid, mid, sub
