"""Grids of the path parameter s for the time parametrizations (toppra and the CasADi path
timing): uniform, refined near the ends ("ends"), with the path's spline knots on the grid,
and refined where a first solve's profile changes fast ("adaptive", :func:`adaptive_grid`).
"""

from __future__ import annotations

import numpy as np

from armplan.errors import InputError
from armplan.path.jointpath import JointPath

GRID_KINDS = ("ends", "uniform")
ENDS_BLEND = 1.0
"""Share of the cosine (Chebyshev-Lobatto) spacing in the "ends" grid, the rest uniform.
Measured on seeded 6-waypoint clamped paths at 100 points: 0.0 (uniform) 3.1 % above the
converged optimum, 0.85 0.65 %, 0.95 0.3 %, 1.0 0.04-0.24 %."""

def _ends_warp(tau: np.ndarray, kind: str) -> np.ndarray:
    """Grid mapping tau in [0, 1] -> w in [0, 1] (monotone) of the grid kind."""
    if kind == "uniform":
        return tau
    if kind == "ends":
        return (1.0 - ENDS_BLEND) * tau + ENDS_BLEND * 0.5 * (1.0 - np.cos(np.pi * tau))
    raise InputError(f"unknown grid kind '{kind}' (known: {', '.join(GRID_KINDS)})",
                     path="grid_kind")


def min_grid_intervals(path: JointPath) -> int:
    """Fewest grid intervals that resolve the spline: 2 per spline interval."""
    return 2 * (len(path.s) - 1)


def make_grid(path: JointPath, n: int, kind: str = "ends", knots: bool = False) -> np.ndarray:
    """Grid of ``n`` intervals (n + 1 points) over the path's s range.

    "uniform": equal steps. "ends": ``s = s0 + S ((1 - w) tau + w (1 - cos(pi tau)) / 2)``,
    ``w = ENDS_BLEND``, tau uniform on [0, 1]: steps shrink to about (1 - w) of the mean near
    both ends (where a clamped path starts from rest and the optimum changes fastest) and
    grow to about 1 + 0.57 w in the middle (w = 1: Chebyshev-Lobatto points, end steps
    about pi^2 / (4 n) of the mean).

    ``knots`` False: the nearest grid point is snapped onto each interior spline knot where
    that keeps the grid increasing (knots closer together than the grid steps are missed).
    ``knots`` True: every spline knot is a grid point and every spline interval has at least
    2 grid intervals; where the snapped grid does not do that, the grid is the kind's grid
    with the knots (and midpoints) added (:func:`_knot_grid`), so it can have more than n
    intervals.
    """
    if n < 2:
        raise InputError(f"a time-parametrization grid needs at least 2 intervals, got {n}",
                         path="grid")
    s0, s1 = float(path.s[0]), float(path.s[-1])
    tau = np.linspace(0.0, 1.0, n + 1)
    w = _ends_warp(tau, kind)
    g = s0 + (s1 - s0) * w
    g[0], g[-1] = s0, s1
    # Snap the nearest grid point onto each interior spline knot: the third derivative of
    # q(s) jumps there, and limits between grid points only hold reliably where the path is
    # one polynomial.
    for knot in path.s[1:-1]:
        i = int(np.argmin(np.abs(g - knot)))
        if 0 < i < n and g[i - 1] < knot < g[i + 1]:
            g[i] = knot
    if knots and len(path.s) > 2:
        pos = np.searchsorted(g, path.s)
        if (n < min_grid_intervals(path) or not np.allclose(g[np.minimum(pos, n)], path.s, 0, 0)
                or np.diff(pos).min() < 2):
            return _knot_grid(path, n, kind)
    return g


def _knot_grid(path: JointPath, n: int, kind: str) -> np.ndarray:
    """make_grid(..., knots=True): the kind's grid of n intervals (which keeps its fine
    steps at the clamped ends: a near-uniform grid there lands far above the optimum or
    does not converge) with every spline knot added, grid points closer than a quarter of
    their step to a knot dropped, and the midpoint added to every spline interval left
    with fewer than 2 grid intervals."""
    ks = np.asarray(path.s, dtype=float)
    s0, S = float(ks[0]), float(ks[-1] - ks[0])
    g = s0 + S * _ends_warp(np.linspace(0.0, 1.0, n + 1), kind)
    h = np.gradient(g)
    near = np.abs(ks[np.clip(np.searchsorted(ks, g), 1, len(ks) - 1)] - g)
    near = np.minimum(near, np.abs(ks[np.clip(np.searchsorted(ks, g) - 1, 0, len(ks) - 1)] - g))
    g = np.union1d(g[near >= 0.25 * h], ks)
    cnt = np.diff(np.searchsorted(g, ks))
    return np.union1d(g, 0.5 * (ks[:-1] + ks[1:])[cnt < 2])




ADAPTIVE_FACTOR = 2
"""The "adaptive" grid has this many times the intervals of the first solve's grid."""
ADAPTIVE_FLOOR = 0.1
"""Share of the adaptive grid's density that is uniform in s (the rest follows the monitor)."""


def adaptive_grid(path: JointPath, s: np.ndarray, x: np.ndarray, n: int,
                  floor: float = ADAPTIVE_FLOOR) -> np.ndarray:
    """A grid of about ``n`` intervals placed where a first solve's profile needs them.

    s (N+1,), x = sd^2 (N+1,) 1/s^2: the first solve (any grid). The density is
    ``floor / S + (1 - floor) rho / int(rho)`` with the monitor ``rho = sqrt(|du/ds|) / sd``
    per interval (u = sdd, constant per interval of the first solve; sd floored at 1e-3 of
    its peak): the local error of the piecewise-constant-u discretization grows with the
    step times |du/ds| and costs time in proportion to 1 / sd, so points go where the path
    acceleration turns fast and the path is slow (corners, blends, near-singular stretches,
    the clamped ends), not only where spline knots are. Every spline knot is added (q'''
    jumps there); the result has ``n`` intervals plus at most the knots.

    Measured on the bench's Cartesian path (67 knots, converged optimum about 1.3065 s by
    extrapolation): the grid solve at 300 intervals lands 2.1-2.3 % above it (the "ends"
    knot grid: 1000 points 1.9 %, 159 points 18.9 %); with the monitor taken from the
    4000-point solution itself (the best this monitor can do) 1.42 %. The rest is the
    first-order error of the discretization, spread along the whole path.
    """
    s = np.asarray(s, dtype=float)
    x = np.maximum(np.asarray(x, dtype=float), 0.0)
    d = np.diff(s)
    S = float(s[-1] - s[0])
    sd = np.sqrt(x)
    u = np.diff(x) / (2.0 * d)
    sm = 0.5 * (s[:-1] + s[1:])
    du = np.abs(np.gradient(u, sm)) if len(u) > 1 else np.zeros_like(u)
    sdm = 0.5 * (sd[:-1] + sd[1:])
    rho = np.sqrt(du + 1e-12) / np.maximum(sdm, 1e-3 * max(float(sdm.max()), 1e-12))
    rho = floor / S + (1.0 - floor) * rho / float(np.sum(rho * d))
    F = np.concatenate([[0.0], np.cumsum(rho * d)])
    F /= F[-1]
    nk = max(0, len(path.s) - 2)
    g = np.interp(np.linspace(0.0, 1.0, max(2, n - nk) + 1), F, s)
    g = np.union1d(g, path.s)
    # drop points closer than 1e-9 S to a neighbour (a knot landing on a grid point)
    keep = np.concatenate([[True], np.diff(g) > 1e-9 * S])
    g = g[keep]
    g[-1] = s[-1]
    return g


def split_grid(g: np.ndarray, m: int) -> np.ndarray:
    """The grid ``g`` (N+1,) with every interval split into ``m`` equal parts (N m + 1,)."""
    w = np.arange(m) / m
    return np.append((g[:-1, None] + w[None, :] * np.diff(g)[:, None]).ravel(), g[-1])
