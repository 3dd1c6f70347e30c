"""``armplan fk``: forward kinematics of a chain, one configuration or a CSV batch."""

from __future__ import annotations

import argparse
import csv
import io
import re
import sys

import numpy as np

from armplan_cli.common import add_robot_arg, parse_floats, print_json


def add_parser(sub) -> None:
    p = sub.add_parser(
        "fk", help="tool pose of a chain for given joint values",
        description="Forward kinematics: the tool pose (robot base frame, m) of a chain. "
                    "Joint values outside the limits are computed anyway, with a warning on "
                    "stderr (and within_limits false in --json).",
        epilog="examples:\n"
               "  armplan fk --chain right_arm --q 0,-1.2,0,-1.0,0\n"
               "  armplan fk --chain right --q 0,0,0,-1.2,0,-1.0,0 --json\n"
               "  armplan fk --chain right --q-file configs.csv   # header: joint names\n",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    # Let "--q -0.5,0,..." through: argparse only takes a lone negative number ("-0.5") as a
    # value, so a list starting with one was refused as "expected one argument".
    if hasattr(p, "_negative_number_matcher"):
        p._negative_number_matcher = re.compile(r"^-\.?\d")
    add_robot_arg(p)
    p.add_argument("--chain", required=True, help="waist, right_arm, left_arm, right, left")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--q", help="joint values in rad, comma separated, chain order")
    g.add_argument("--q-file", metavar="CSV", help="CSV: a header of joint names, one "
                   "configuration per row")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def pose_json(T: np.ndarray) -> dict:
    from armplan.model.kinematics import quat_from_matrix

    return {"T": T, "position": T[:3, 3], "quaternion_wxyz": quat_from_matrix(T[:3, :3])}


def _limit_warning(chain, Q: np.ndarray, rows: bool) -> str | None:
    """One line naming the first joint outside its limits (and how many rows are), or None."""
    out = (Q < chain.lower) | (Q > chain.upper)
    if not out.any():
        return None
    k, j = np.argwhere(out)[0]
    what = (f"{chain.joint_names[j]} = {Q[k, j]:.6g} rad is outside its limits "
            f"[{chain.lower[j]:.4g}, {chain.upper[j]:.4g}] rad")
    if rows:
        n = int(out.any(axis=1).sum())
        what = f"{n} of {Q.shape[0]} configurations have joints outside their limits " \
               f"(first: data row {k + 1}, {what})"
    return f"armplan fk: warning: {what}; the pose is computed anyway"


FK_CHUNK = 20_000
"""Configurations whose poses are computed and written at a time by ``--q-file``: memory stays
bounded by the chunk (FK holds each joint's transform per row), not the file's length."""

JSON_CHUNK = 5000
"""Configurations formatted at a time by the streaming ``--q-file --json`` writer."""


def _json_rows(T: np.ndarray, quat: np.ndarray, inside: np.ndarray) -> list[str]:
    """One ``--q-file --json`` object per configuration (shortest round-trip floats, as
    json.dumps writes them)."""
    lines = []
    for t, q, ok in zip(T.tolist(), quat.tolist(), inside.tolist()):
        rows = ", ".join("[" + ", ".join(map(repr, r)) + "]" for r in t)
        lines.append(f'{{"T": [{rows}], "position": [{t[0][3]!r}, {t[1][3]!r}, '
                     f'{t[2][3]!r}], "quaternion_wxyz": [{", ".join(map(repr, q))}], '
                     f'"within_limits": {"true" if ok else "false"}}}')
    return lines


def _stream_poses(chain, Q: np.ndarray, as_json: bool, out) -> None:
    """The poses of the configurations ``Q`` (m, n) rad, FK_CHUNK rows at a time: a CSV of
    x, y, z (m) and qw, qx, qy, qz, or (``as_json``) a JSON list, one object per line. 200,000
    rows take a few seconds and little memory, where one document built in memory took 51 s
    and 145 MB."""
    from armplan.model.kinematics import fk, quat_from_matrix

    out.write("[" if as_json else "x,y,z,qw,qx,qy,qz\n")
    first = True
    for a in range(0, Q.shape[0], FK_CHUNK):
        Qc = Q[a:a + FK_CHUNK]
        T = fk(chain, Qc)
        qw = quat_from_matrix(T[:, :3, :3])
        if as_json:
            inside = chain.within_limits(Qc)
            for c in range(0, T.shape[0], JSON_CHUNK):
                lines = _json_rows(T[c:c + JSON_CHUNK], qw[c:c + JSON_CHUNK],
                                   inside[c:c + JSON_CHUNK])
                out.write(("\n" if first else ",\n") + ",\n".join(lines))
                first = False
        else:
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            for t, qq in zip(T, qw):
                w.writerow([f"{v:.12g}" for v in (*t[:3, 3], *qq)])
            out.write(buf.getvalue())
    if as_json:
        out.write("\n]\n")


def run(args) -> int:
    from armplan.model.kinematics import fk, quat_from_matrix
    from armplan.model.robot import load_robot
    from armplan.io.tables import read_joint_csv

    robot = load_robot(args.robot)
    chain = robot.chain(args.chain)
    if args.q is not None:
        q = chain.parse_q(parse_floats(args.q, "--q"), "--q")
        warning = _limit_warning(chain, q[None, :], rows=False)
        if warning:
            print(warning, file=sys.stderr)
        T = fk(chain, q)
        if args.json:
            print_json({"chain": chain.name, "q": q, **pose_json(T),
                        "within_limits": warning is None})
        else:
            qw = quat_from_matrix(T[:3, :3])
            print(f"chain {chain.name}, tool frame {chain.tool_name} in the robot base frame")
            for row in T:
                print("  [" + "  ".join(f"{v:10.6f}" for v in row) + "]")
            print(f"position [m]     : {T[0, 3]:.6f}, {T[1, 3]:.6f}, {T[2, 3]:.6f}")
            print(f"quaternion w,x,y,z: {qw[0]:.6f}, {qw[1]:.6f}, {qw[2]:.6f}, {qw[3]:.6f}")
        return 0
    Q = read_joint_csv(args.q_file, chain.joint_names)
    warning = _limit_warning(chain, Q, rows=True)
    if warning:
        print(warning, file=sys.stderr)
    _stream_poses(chain, Q, args.json, sys.stdout)
    return 0
