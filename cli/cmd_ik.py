"""``armplan ik``: inverse kinematics of a chain, one target or a CSV batch."""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import math
import sys

import numpy as np

from armplan.errors import InputError
from armplan_cli.common import add_robot_arg, keep_heap_for_batches, parse_floats, print_json


def add_parser(sub) -> None:
    p = sub.add_parser(
        "ik", help="joint values that put a chain's tool at a target pose",
        description="Inverse kinematics: closed form first (the paper's eq 2, 11-15, "
                    "corrected), numerical fallback second. Targets are the tool frame in the "
                    "robot base frame (x forward, y left, z up; m). Exit code 1 if a target "
                    "is not reached.",
        epilog="examples:\n"
               "  armplan ik --chain right --position 0.35,-0.25,1.0\n"
               "  armplan ik --chain right --position 0.3,-0.25,1.2 --rpy 90,0,90 --all   "
               "# fingers forward, palm down: 3 solutions\n"
               "  armplan ik --chain right_arm --position 0.2,-0.2,0.9 --rpy 90,0,90 "
               "--priority orientation   # 5 joints: the orientation kept, the position not\n"
               "  armplan ik --chain right --targets targets.csv -o joints.csv\n"
               "  armplan ik --chain right_arm --position 0.45,-0.25,1.2 --palm 0,0,-1\n"
               "  armplan ik --chain left --position 0.4,0.2,1.0 --fingers 1,0,0   # out of reach"
               " (exit 1): the nearest reachable direction is printed\n"
               "CSV columns: x,y,z [m] and optionally qw,qx,qy,qz (position only without).",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_robot_arg(p)
    p.add_argument("--chain", required=True, help="waist, right_arm, left_arm, right, left")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--position", metavar="X,Y,Z", help="tool position [m], robot base frame")
    g.add_argument("--targets", metavar="CSV", help="CSV of targets: x,y,z[,qw,qx,qy,qz]")
    o = p.add_mutually_exclusive_group()
    o.add_argument("--quat", metavar="W,X,Y,Z", help="tool orientation as a unit quaternion")
    o.add_argument("--rpy", metavar="R,P,Y", help="tool orientation, roll, pitch, yaw [deg] "
                   "(R = Rz(yaw) Ry(pitch) Rx(roll))")
    for name, what in (("fingers", "the fingers (hand z, along the forearm)"),
                       ("palm", "the palm normal (out of the palm)"),
                       ("thumb", "the thumb side (hand x)")):
        o.add_argument(f"--{name}", metavar="DX,DY,DZ",
                       help=f"axis target: {what} along this base-frame direction, the "
                       "rotation about it free (see 'armplan robot hand')")
    p.add_argument("--seed", metavar="Q1,...", help="joint values [rad] to stay near")
    p.add_argument("--priority", choices=("position", "orientation"), default="position",
                   help="what a 5-DOF arm keeps of a full pose (default: position)")
    p.add_argument("--all", action="store_true", help="list every closed-form solution")
    p.add_argument("--no-fallback", action="store_true", help="closed form only")
    p.add_argument("-o", "--output", metavar="CSV", help="batch: write the joint values here")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def _rotation(args) -> np.ndarray | None:
    from armplan.model.kinematics import matrix_from_quat
    from armplan.model.robot import rpy_matrix

    if args.quat is not None:
        qv = parse_floats(args.quat, "--quat", 4)
        nrm = float(np.linalg.norm(qv / max(float(np.max(np.abs(qv))), 1e-300)))
        if float(np.max(np.abs(qv))) < 1e-9:
            raise InputError("the quaternion must not be zero", source="<command line>",
                             path="--quat")
        if float(np.max(np.abs(qv))) > MAX_QUAT:
            raise InputError(f"components up to {float(np.max(np.abs(qv))):.6g} are too large "
                             f"for a rotation (give a unit quaternion; at most {MAX_QUAT:g})",
                             source="<command line>", path="--quat")
        return matrix_from_quat(qv / float(np.max(np.abs(qv))) / nrm)
    if args.rpy is not None:
        rpy = _bounded(parse_floats(args.rpy, "--rpy", 3), MAX_RPY_DEG, "--rpy", "deg")
        r, p_, y = np.radians(rpy)
        return rpy_matrix(r, p_, y)
    return None


MAX_COORD = 1e3
"""m: the largest target coordinate accepted (the arms reach about 1 m; a larger value is a
typo or an overflow: 1e300 made numpy and CasADi print 17 lines of warnings)."""

MAX_QUAT = 1e6
"""The largest quaternion component accepted (its norm must not overflow)."""

MAX_RPY_DEG = 3600.0
"""deg: the largest roll, pitch or yaw accepted."""


def _bounded(v: np.ndarray, bound: float, what: str, unit: str) -> np.ndarray:
    """``v`` if every |value| <= bound, else a one-line InputError naming the option."""
    big = np.flatnonzero(np.abs(v) > bound)
    if big.size:
        raise InputError(f"{v[big[0]]:.6g} {unit} is out of range (at most {bound:g} {unit} in "
                         "magnitude)", source="<command line>", path=what)
    return v


def _result_json(chain, res) -> dict:
    return {"chain": chain.name, "joints": chain.joint_names, "q": res.q,
            "success": res.success, "method": res.method, "pos_err": res.pos_err,
            "rot_err": res.rot_err, "within_limits": res.within_limits,
            "iterations": res.iterations, "time_s": res.time_s, "reason": res.reason,
            "singular": res.singular, "given_up": res.given_up,
            "free_parameter": res.free_parameter, "solutions": res.solutions}


def run(args) -> int:
    from armplan.ik import solve_ik
    from armplan.model.robot import load_robot

    robot = load_robot(args.robot)
    chain = robot.chain(args.chain)
    seed = None
    if args.seed is not None:
        seed = chain.parse_q(parse_floats(args.seed, "--seed"), "--seed")
    if args.targets is not None:
        if args.quat or args.rpy or args.all or args.fingers or args.palm or args.thumb:
            raise InputError("--quat, --rpy and --all apply to a single --position target; a "
                             "CSV gives orientations in columns qw,qx,qy,qz",
                             source="<command line>")
        return _run_batch(args, chain, seed)
    if args.output:
        raise InputError("-o/--output applies to --targets", source="<command line>")
    pos = _bounded(parse_floats(args.position, "--position", 3), MAX_COORD, "--position", "m")
    axis = next((n for n in ("fingers", "palm", "thumb") if getattr(args, n) is not None), None)
    if axis is not None:
        return _run_axis(args, chain, pos, axis, seed)
    R = _rotation(args)
    res = solve_ik(chain, pos, R, seed, all_solutions=True, priority=args.priority,
                   numeric_fallback=not args.no_fallback)
    res, clear = _by_clearance(robot, chain, res, seed, pos, R)
    if args.json:
        print_json({**_result_json(chain, res), "clearance": clear})
        return 0 if res.success else 1
    if res.success and res.given_up:  # a 5-DOF arm keeps one part of a full pose, never "reached"
        gave, _, kept = res.given_up.partition(" (")
        status = f"target partly reached: {kept.rstrip(')')}, {gave} given up"
    else:
        status = "target reached" if res.success else "target NOT reached"
    print(f"chain {chain.name}: {status} ({res.method}, {res.time_s * 1e3:.3g} ms)")
    w = max(len(n) for n in chain.joint_names)
    for name, v in zip(chain.joint_names, res.q):
        v = v if abs(v) >= 5e-7 else 0.0  # no "-0.000000"
        print(f"  {name:{w}s} {v:10.6f} rad  {math.degrees(v):9.3f} deg")
    err = f"position error {res.pos_err:.3g} m"
    if R is not None:
        err += f", orientation error {res.rot_err:.3g} rad ({math.degrees(res.rot_err):.3g} deg)"
    print(err + ("" if res.within_limits else ", OUTSIDE the joint limits"))
    if res.free_parameter is not None:
        what = "waist_w2 (free joint)" if chain.n == 7 and R is not None else "elbow swivel"
        print(f"{what}: {res.free_parameter:.6f} rad")
    if res.singular:
        print("singular: " + ", ".join(res.singular))
    if res.given_up:
        print("given up: " + res.given_up)
    if res.reason:
        print("reason: " + res.reason)
    if clear is not None:
        if clear["collision_free"]:
            print(f"clearance {1e3 * clear['clearance_m']:.1f} mm (closest pair "
                  f"{clear['closest_pair']}; margin {1e3 * clear['margin_m']:.0f} mm, robot's own "
                  f"body and the floor; {clear['candidates']} solution(s) compared)")
        else:
            print(f"no collision-free solution: of {clear['candidates']} solution(s) the best "
                  f"keeps {1e3 * clear['clearance_m']:.1f} mm ({clear['closest_pair']}), below "
                  f"the margin {1e3 * clear['margin_m']:.0f} mm")
    if args.all:
        print(f"{len(res.solutions)} closed-form solution(s) inside the limits:")
        for s in res.solutions:
            print("  " + ", ".join(f"{v:.6f}" for v in s))
    return 0 if res.success else 1


def _by_clearance(robot, chain, res, seed, pos, R):
    """The IK result re-chosen by clearance against the robot's own body and the floor (the
    other joints at home): solutions keeping the margin first, then the most clearance
    (capped, armplan.path.clearance.CLEARANCE_PREFERENCE_CAP), then the nearest to the seed
    (or to the solver's own choice). Returns (result, clearance report or None)."""
    import dataclasses

    from armplan.collision import CollisionModel
    from armplan.model.kinematics import fk_rp, rotation_angle
    from armplan.path.clearance import PlanClearance, rank_solutions

    if not res.success or robot.geometry is None or not robot.geometry.shapes:
        return res, None
    cands = [np.asarray(res.q, dtype=float)] + [np.asarray(s, dtype=float)
                                                 for s in res.solutions]
    cands = [c for c in cands if c.shape == (chain.n,) and bool(chain.within_limits(c, 1e-9))]
    if not cands:
        return res, None
    cm = CollisionModel(robot)
    pc = PlanClearance(cm, chain.joint_names, np.zeros(robot.nq))
    Q = np.array(cands)
    c = pc(Q)
    i = int(rank_solutions(Q, c, res.q if seed is None else seed, cm.margin)[0])
    pair, _ = pc.closest(Q[i])
    report = {"clearance_m": float(c[i]), "closest_pair": pair, "margin_m": cm.margin,
              "collision_free": bool(c[i] >= cm.margin), "candidates": len(cands)}
    if i == 0:
        return res, report
    Rq, p = fk_rp(chain, Q[i][None])
    pe = float(np.linalg.norm(p[0] - pos))
    re = float(rotation_angle(Rq[0], R)) if R is not None else res.rot_err
    return dataclasses.replace(res, q=Q[i], pos_err=pe, rot_err=re), report


def _run_axis(args, chain, pos, axis: str, seed) -> int:
    """One axis target (5-D): the named hand axis along a direction, the rotation about it
    free."""
    from armplan.ik.axis import axis_reach, hand_axis, solve_axis_ik

    if args.all or args.priority != "position":
        raise InputError(f"--all and --priority apply to --quat/--rpy targets, not --{axis}",
                         source="<command line>")
    d = parse_floats(getattr(args, axis), f"--{axis}", 3)
    if float(np.linalg.norm(d)) < 1e-9:
        raise InputError(f"the --{axis} direction must not be zero", source="<command line>",
                         path=f"--{axis}")
    d = d / np.linalg.norm(d)
    res = solve_axis_ik(chain, pos, axis, d, seed, numeric_fallback=not args.no_fallback)
    reach = None if res.success else axis_reach(chain, pos, hand_axis(chain, axis), d, seed)
    if args.json:
        out = _result_json(chain, res)
        out["axis"] = {"name": axis, "direction": d, "angle_err": res.rot_err}
        if reach is not None and not reach.reachable:
            out["axis"]["nearest_reachable_direction"] = reach.direction
            out["axis"]["nearest_angle"] = reach.angle
        print_json(out)
        return 0 if res.success else 1
    status = "reached" if res.success else "NOT reached"
    print(f"chain {chain.name}: {axis} along ({', '.join(f'{x:.4g}' for x in d)}) at "
          f"({', '.join(f'{x:.4g}' for x in pos)}) m {status} ({res.method}, "
          f"{res.time_s * 1e3:.3g} ms; the rotation about the {axis} axis is free)")
    w = max(len(n) for n in chain.joint_names)
    for name, v in zip(chain.joint_names, res.q):
        v = v if abs(v) >= 5e-7 else 0.0
        print(f"  {name:{w}s} {v:10.6f} rad  {math.degrees(v):9.3f} deg")
    print(f"position error {res.pos_err:.3g} m, {axis} direction error {res.rot_err:.3g} rad "
          f"({math.degrees(res.rot_err):.3g} deg)"
          + ("" if res.within_limits else ", OUTSIDE the joint limits"))
    if res.reason:
        print("reason: " + res.reason)
    if reach is not None and not reach.reachable:
        print(f"nearest reachable {axis} direction at this position: "
              f"[{', '.join(f'{x:.4f}' for x in reach.direction)}] "
              f"({math.degrees(reach.angle):.1f} deg away; joint limits not considered)")
    return 0 if res.success else 1


def batch_csv(joint_names: list[str], res) -> str:
    """The batch result as CSV text: a header (the joints, method, success, pos_err,
    rot_err), then per target q [rad] to 12 significant digits, the method, 1/0 and the errors
    [m, rad] to 3. The numbers are formatted by numpy over whole columns
    (:mod:`armplan.io.numtext`: the same bytes as ``%`` formatting; 5,000 rows in ~6 ms
    against ~12 ms for one ``%`` over all rows, 60 ms for a row-by-row ``csv.writer``)."""
    from armplan.io.numtext import g_fields, join_rows, text_fields

    meth = np.asarray(res.method)
    kinds = set(meth.tolist())
    quoted = any(c in m for m in kinds for c in ',"\r\n')
    mf = None if quoted else text_fields(meth)
    if mf is None or len(meth) == 0:  # csv quoting, a method name not plain ASCII, no rows
        return batch_csv_percent(joint_names, res)
    q = np.asarray(res.q, dtype=float)
    N, n = q.shape
    qf = g_fields(q.ravel(), 12).reshape(N, n, -1)
    ok = np.where(np.asarray(res.success, dtype=bool), ord("1"), ord("0")).astype(np.uint8)
    cols = [qf[:, j] for j in range(n)] + [mf, ok[:, None],
                                            g_fields(np.asarray(res.pos_err, dtype=float), 3),
                                            g_fields(np.asarray(res.rot_err, dtype=float), 3)]
    return _batch_header(joint_names) + join_rows(cols)


def _batch_header(joint_names: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(list(joint_names) + ["method", "success",
                                                                       "pos_err", "rot_err"])
    return buf.getvalue()


def batch_csv_percent(joint_names: list[str], res) -> str:
    """:func:`batch_csv` by Python's formatting: one ``%`` over all rows (row by row with
    ``csv.writer`` where a method name needs quoting). The reference the vectorized text is
    tested and benchmarked against."""
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    buf.write(_batch_header(joint_names))
    meth = [str(m) for m in res.method]
    if any(c in m for m in set(meth) for c in ',"\r\n'):  # needs csv quoting: row by row
        for i in range(len(res)):
            wr.writerow([f"{v:.12g}" for v in res.q[i]] + [meth[i], int(res.success[i]),
                                                            f"{res.pos_err[i]:.3g}",
                                                            f"{res.rot_err[i]:.3g}"])
        return buf.getvalue()
    cols = [*np.asarray(res.q, dtype=float).T.tolist(), meth,
            np.asarray(res.success, dtype=int).tolist(),
            np.asarray(res.pos_err, dtype=float).tolist(),
            np.asarray(res.rot_err, dtype=float).tolist()]
    line = ",".join(["%.12g"] * len(joint_names) + ["%s", "%d", "%.3g", "%.3g"]) + "\n"
    return buf.getvalue() + (line * len(res)) % tuple(itertools.chain.from_iterable(zip(*cols)))


def _run_batch(args, chain, seed) -> int:
    from armplan.io.export import check_destination, write_text_atomic
    from armplan.ik import solve_ik_batch
    from armplan.model.kinematics import matrix_from_quat
    from armplan.io.tables import read_csv_columns

    keep_heap_for_batches()  # the solve's numpy temporaries reuse the heap's pages
    if args.output:
        check_destination(args.output)

    cols = read_csv_columns(args.targets, ["x", "y", "z"], ["qw", "qx", "qy", "qz"])
    P = np.column_stack([cols["x"], cols["y"], cols["z"]])
    big = np.flatnonzero(np.any(np.abs(P) > MAX_COORD, axis=1))
    if big.size:
        raise InputError(f"data row {big[0] + 1}: a coordinate is out of range (at most "
                         f"{MAX_COORD:g} m in magnitude)", source=args.targets)
    qcols = [c for c in ("qw", "qx", "qy", "qz") if c in cols]
    R = None
    if qcols:
        if len(qcols) != 4:
            raise InputError(f"orientation needs all of qw,qx,qy,qz; found {', '.join(qcols)}",
                             source=args.targets)
        quat = np.column_stack([cols[c] for c in ("qw", "qx", "qy", "qz")])
        big = np.flatnonzero(np.max(np.abs(quat), axis=1) > MAX_QUAT)
        if big.size:
            raise InputError(f"data row {big[0] + 1}: quaternion components too large for a "
                             f"rotation (at most {MAX_QUAT:g})", source=args.targets)
        nrm = np.linalg.norm(quat, axis=1)
        if np.any(nrm < 1e-9):
            row = int(np.argmax(nrm < 1e-9))
            raise InputError(f"zero quaternion in data row {row + 1}", source=args.targets)
        R = matrix_from_quat(quat / nrm[:, None])
    res = solve_ik_batch(chain, P, R, seed, priority=args.priority,
                         numeric_fallback=not args.no_fallback)
    text = batch_csv(chain.joint_names, res) if args.output or not args.json else ""
    n_ok = int(np.sum(res.success))
    if args.json:
        reason = res.reason  # built once from the failure codes and shortfalls
        doc = {"chain": chain.name, "joints": chain.joint_names, "n": len(res),
               "succeeded": n_ok, "time_s": res.time_s,
               "results": [{"q": res.q[i], "method": res.method[i],
                            "success": res.success[i], "pos_err": res.pos_err[i],
                            "rot_err": res.rot_err[i], "reason": reason[i]}
                           for i in range(len(res))]}
        if args.output:
            write_text_atomic(args.output, text)
        print_json(doc)
    elif args.output:
        write_text_atomic(args.output, text)
        print(f"{n_ok} of {len(res)} targets reached ({res.time_s * 1e3:.3g} ms); "
              f"wrote {args.output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0 if n_ok == len(res) else 1
