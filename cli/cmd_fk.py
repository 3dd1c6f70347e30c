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


JSON_CHUNK = 5000
"""Configurations formatted at a time by the streaming ``--q-file --json`` writer."""


def _stream_json(T: np.ndarray, quat: np.ndarray, inside: np.ndarray, out) -> None:
    """The ``--q-file --json`` list, one object per line, written chunk by chunk (shortest
    round-trip floats, as json.dumps writes them): 200,000 rows in a few seconds and little
    memory, instead of one document built in memory (51 s, 145 MB)."""
    out.write("[")
    for a in range(0, T.shape[0], JSON_CHUNK):
        b = min(a + JSON_CHUNK, T.shape[0])
        lines = []
        for t, q, ok in zip(T[a:b].tolist(), quat[a:b].tolist(), inside[a:b].tolist()):
            rows = ", ".join("[" + ", ".join(map(repr, r)) + "]" for r in t)
            lines.append(f'{{"T": [{rows}], "position": [{t[0][3]!r}, {t[1][3]!r}, '
                         f'{t[2][3]!r}], "quaternion_wxyz": [{", ".join(map(repr, q))}], '
                         f'"within_limits": {"true" if ok else "false"}}}')
        out.write(("\n" if a == 0 else ",\n") + ",\n".join(lines))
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
    T = fk(chain, Q)
    qw = quat_from_matrix(T[:, :3, :3])
    if args.json:
        _stream_json(T, qw, chain.within_limits(Q), sys.stdout)
        return 0
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["x", "y", "z", "qw", "qx", "qy", "qz"])
    for t, qq in zip(T, qw):
        w.writerow([f"{v:.12g}" for v in (*t[:3, 3], *qq)])
    sys.stdout.write(buf.getvalue())
    return 0
