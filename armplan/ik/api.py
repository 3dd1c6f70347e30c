"""One IK entry point for every chain: closed form first, numerical fallback second.

``solve_ik`` solves one target, ``solve_ik_batch`` N targets (vectorized over the targets in
the closed-form path). Targets are tool poses in the robot base frame: position (3,) m and,
optionally, rotation (3, 3) (position only when absent). Results carry their own residuals
(FK of the returned q against the target), so a result can always be checked.

What the closed form does per chain (see :mod:`armplan.ik.analytic`):

* ``waist`` (2): eq 2 for a pose (the position follows); for a position the height fixes w2.
* ``right_arm``/``left_arm`` (5): a pose is reachable only on the set |p - L z5 - s| = d3, so
  a full pose imposes 5 of 6 components: ``priority="position"`` keeps the hand point and
  turns the hand by the smallest angle (``given_up`` says how much), ``"orientation"`` keeps
  the orientation and moves the hand point. A position leaves the swivel free: it is chosen
  for limits and closeness to the seed.
* ``right``/``left`` (7): a pose has one free joint, waist_w2, each value solved in closed
  form (2 waist_w1 roots x 4 arm branches). Search order: the seed's w2 and both limits, then
  grids of 6, 24, 96 and 480 cell centres (nearest the seed's w2 first), each only for the
  targets still unsolved, then a zoom that finds isolated feasible points (joints at their
  limits). The grid stages compute the waist roots for every (w2, target) and the arm only
  for the roots that are exact and inside the waist limits (and whose shoulder joints fit one
  sign); the 480-cell stage also scores the least violating exact root of each target it
  does not solve, where the zoom starts (the dense search, which ranks inexact roots too,
  only for targets without any exact root). The first w2 in this order with
  a solution inside the limits wins, and at it the solution nearest the seed. With a seed,
  w2 is then moved toward it on that branch: Newton steps on the chordal seed distance along
  the self-motion (finite-difference derivative of the closed form), and where they do not
  converge within _NEWTON_NEAR of the seed (or stop on an edge of the feasible set) a zoom
  of w2 over the branch instead. A single unseeded or seeded call runs the same rule on
  Python floats (fast), the batch on numpy. A position keeps the waist at the seed's and uses the arm's swivel, then tries other
  waist postures (those that put the hand point within the arm's reach first).

Success means: residuals within ``pos_tol`` (m) and ``rot_tol`` (rad) and q inside the joint
limits. For a 5-DOF full pose, success is judged on the component kept (``given_up`` reports
the other). Unreachable targets end with the closest pose found, ``success=False`` and a
``reason`` such as ``"unreachable by 0.123 m / 4.5 deg"``; nothing here raises for a
well-formed target.
"""

from __future__ import annotations

import time

import numpy as np

from armplan.errors import InputError
from armplan.ik.dispatch import closed_form_solutions, solution_flags, solve_batch
from armplan.ik.request import (GivenUp, IKBatchResult, IKResult, PRIORITIES, check_positions,
                                check_rotations, check_seeds, ik_failure)
from armplan.ik.single import fast_pose7
from armplan.model.robot import Chain


# --------------------------------------------------------------------------- public API

def solve_ik(chain: Chain, position, rotation=None, seed=None, *, all_solutions: bool = False,
             priority: str = "position", pos_tol: float = 1e-6, rot_tol: float = 1e-6,
             numeric_fallback: bool = True, weights=None) -> IKResult:
    """Inverse kinematics of ``chain`` for one tool target.

    position (3,) m and rotation (3, 3) (or None: position only) of the tool frame in the
    robot base frame; seed (n,) rad, the configuration to stay near (default: home, q = 0,
    clipped into the limits). ``priority`` ("position" or "orientation") decides what a 5-DOF
    arm keeps of a full pose. ``pos_tol`` m, ``rot_tol`` rad: success tolerances.
    ``numeric_fallback``: try the numerical solver when the closed form has no solution
    inside the limits. ``weights``: ``{"position": 1/m, "orientation": 1, "posture": 1/rad}``
    (or 2-3 numbers): solve the weighted least squares numerically instead of the closed form.
    Never raises for a well-formed target (InputError for malformed input).
    """
    t0 = time.perf_counter()
    if rotation is not None and weights is None and priority in PRIORITIES:
        fast = fast_pose7(chain, position, rotation, seed, all_solutions, pos_tol, rot_tol,
                           t0)
        if fast is not None:
            return fast
    if priority not in PRIORITIES:
        raise InputError(f"priority must be one of {', '.join(PRIORITIES)}, got '{priority}'",
                         path="priority")
    P = check_positions(np.asarray(position, dtype=float).reshape(1, -1)
                         if np.size(position) == 3 else position, "position")
    R = None if rotation is None else check_rotations(np.asarray(rotation, dtype=float)
                                                        .reshape(1, 3, 3)
                                                        if np.size(rotation) == 9 else rotation,
                                                        1, "rotation")
    seeded = seed is not None
    seeds = check_seeds(chain, seed if seeded else np.clip(np.zeros(chain.n), chain.lower,
                                                             chain.upper), 1, "seed")
    out = solve_batch(chain, P, R, seeds, seeded, priority, pos_tol, rot_tol, numeric_fallback,
                 weights)
    q = out["q"][0]
    m, res = out["model"], out["res"]
    sols: list[np.ndarray] = []
    free = None
    flags_extra: list[str] = []
    given = None
    rw = None
    if res:
        f = res["free"][0]
        free = None if not np.isfinite(f) or out["method"][0] != "analytic" else float(f)
        if res.get("r_waist") is not None:
            rw = float(res["r_waist"][0])
        if res.get("waist_flags"):
            flags_extra = res["waist_flags"][0]
        if all_solutions:
            sols = closed_form_solutions(chain, m, res, P, R, seeds, q)
    if m is not None and m.kind == "arm" and R is not None and weights is None:
        # What a 5-DOF full-pose solve gave up: the residual of the component not kept.
        pe, re = float(out["pe"][0]), float(out["re"][0])
        if priority == "position" and re > rot_tol:
            given = GivenUp("orientation", re)
        elif priority == "orientation" and pe > pos_tol:
            given = GivenUp("position", pe)
    flags = solution_flags(m, q, rw, flags_extra) if m is not None else []
    return IKResult(q=q, success=bool(out["ok"][0]), method=str(out["method"][0]),
                    pos_err=float(out["pe"][0]), rot_err=float(out["re"][0]),
                    within_limits=bool(out["inside"][0]), iterations=int(out["iters"][0]),
                    time_s=time.perf_counter() - t0, failure=ik_failure(out["failure"][0], out["short_m"][0],
                                               out["short_rad"][0]),
                    solutions=sols, singular=flags, gave_up=given, free_parameter=free)


POSITION_CHUNK = 4096
"""Targets solved at once in a position-only batch (the elbow-swivel search holds about 43 kB
per target: 200,000 targets took 8.5 GB in one piece; in chunks of 4096 the process peaks at
0.28 GB for 20,000 targets and 0.32 GB for 60,000, against 0.94 and 2.66 GB before)."""


def solve_ik_batch(chain: Chain, positions, rotations=None, seeds=None, *,
                   priority: str = "position", pos_tol: float = 1e-6, rot_tol: float = 1e-6,
                   numeric_fallback: bool = True, weights=None,
                   all_solutions: bool = False) -> IKBatchResult:
    """Inverse kinematics of ``chain`` for N tool targets at once (vectorized over targets).

    positions (N, 3) m, rotations (N, 3, 3) or None (position only), seeds (N, n) or (n,)
    rad or None (home); other arguments as :func:`solve_ik` (``all_solutions`` is accepted
    for a common signature and ignored: ask :func:`solve_ik` for the solution sets).
    """
    t0 = time.perf_counter()
    if priority not in PRIORITIES:
        raise InputError(f"priority must be one of {', '.join(PRIORITIES)}, got '{priority}'",
                         path="priority")
    P = check_positions(positions, "positions")
    N = P.shape[0]
    R = None if rotations is None else check_rotations(rotations, N, "rotations")
    seeded = seeds is not None
    S = check_seeds(chain, seeds if seeded else np.clip(np.zeros(chain.n), chain.lower,
                                                          chain.upper), N, "seeds")
    if N == 0:
        z = np.zeros(0)
        return IKBatchResult(q=np.zeros((0, chain.n)), success=z.astype(bool),
                             method=z.astype(object), pos_err=z, rot_err=z,
                             within_limits=z.astype(bool), failure=z.astype(np.int8),
                             shortfall_m=z, shortfall_rad=z, free_parameter=z,
                             iterations=z.astype(int), time_s=0.0)
    if R is None and N > POSITION_CHUNK:  # position-only: ~43 kB per target in flight
        parts = [solve_batch(chain, P[a:a + POSITION_CHUNK], None, S[a:a + POSITION_CHUNK],
                             seeded, priority, pos_tol, rot_tol, numeric_fallback, weights)
                 for a in range(0, N, POSITION_CHUNK)]
        out = {k: np.concatenate([o[k] for o in parts])
               for k in ("q", "ok", "pe", "re", "inside", "iters", "method", "failure", "short_m",
                         "short_rad")}
        out["res"] = {"free": np.concatenate([o["res"]["free"] if o["res"] else
                                              np.full(o["q"].shape[0], np.nan)
                                              for o in parts])}
    else:
        out = solve_batch(chain, P, R, S, seeded, priority, pos_tol, rot_tol,
                          numeric_fallback, weights)
    res = out["res"]
    free = res["free"] if res else np.full(N, np.nan)
    meth = out["method"]
    # str arrays (object -> str conversion is slow: build them directly when uniform).
    num = meth == "numeric"
    method = np.where(num, "numeric", "analytic") if num.any() else np.full(N, "analytic")
    return IKBatchResult(q=out["q"], success=out["ok"], method=method,
                         pos_err=out["pe"], rot_err=out["re"], within_limits=out["inside"],
                         failure=out["failure"], shortfall_m=out["short_m"],
                         shortfall_rad=out["short_rad"], free_parameter=np.asarray(free),
                         iterations=np.asarray(out["iters"]),
                         time_s=time.perf_counter() - t0)
