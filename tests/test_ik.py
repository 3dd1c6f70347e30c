"""Inverse kinematics: closed forms (corrected eq 2, 11-15; hand point and swivel; 7-DOF with
a free joint), the numerical fallback, the API's guarantees and the ``armplan ik`` command.

Round trips FK(IK(T)) = T run on seeded random configurations inside the joint limits, for
every chain and every closed-form branch; singular and at-limit configurations are built on
purpose; unreachable targets must come back with ``success=False`` and a reason.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armplan.errors import InputError
from armplan.ik import (IKBatchResult, IKResult, arm_frame5_ik, arm_wrist_ik, chain_pose_ik,
                        solve_ik, solve_ik_batch, solve_numeric, waist_ik)
from armplan.ik.analytic import arm_fk5, arm_frame5_all, chain_model, wrap_to_limits
from armplan.ik.pose7 import pose_branch, pose_search_scored
from armplan.ik.search import apply_branch, pose_base, pose_prep, pose_search, pose_search_feasible
from armplan.ik.numeric import chain_solver
from armplan.model.kinematics import fk, fk_rp, matrix_from_quat, rotation_angle
from armplan.model.robot import Chain, default_robot, dh_transform

SEED = 20240603
N_PAPER = 10_000     # poses for the eq 11-15 pins (the ERRATA's count)
N_TRIP = 300         # targets per chain for the batch round trips
TOL_EXACT = 1e-11    # closed-form round trip, m and rad (observed ~1e-15)
POS_TOL = 1e-6       # the API's success tolerance, m
ROT_TOL = 1e-6       # rad
CHAINS = ("waist", "right_arm", "left_arm", "right", "left")



def rand_q(chain: Chain, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(chain.lower, chain.upper, (n, chain.n))


def pose_err(chain: Chain, q: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R, p = fk_rp(chain, np.atleast_2d(q))
    T = T.reshape(-1, 4, 4)
    return np.linalg.norm(p - T[:, :3, 3], axis=1), rotation_angle(R, T[:, :3, :3])


# --------------------------------------------------------------------------- paper eq 11-15

def table2_fk(theta: np.ndarray, d3: float) -> tuple[np.ndarray, np.ndarray]:
    """Frame 5 in arm frame 0 from Table II rows through robot.dh_transform (independent of
    armplan.ik): R (N, 3, 3), p (N, 3)."""
    rows = [(0.0, 0.0, 0.0), (0.0, 90.0, 0.0), (0.0, -90.0, d3), (0.0, 90.0, 0.0),
            (0.0, -90.0, 0.0)]
    out = np.empty((theta.shape[0], 4, 4))
    for k, th in enumerate(theta):
        T = np.eye(4)
        for (a, al, d), t in zip(rows, th):
            T = T @ dh_transform(_Row(a, math.radians(al), d, t))
        out[k] = T
    return out[:, :3, :3], out[:, :3, 3]


@dataclasses.dataclass
class _Row:
    a: float
    alpha: float
    d: float
    theta: float
    joint: bool = False


def printed_eq11_15(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The arm IK exactly as printed (eq 11, 12 with the '+' root, 13, 14, 15)."""
    px, py, pz = p.T
    r = {f"r{i + 1}{j + 1}": R[:, i, j] for i in range(3) for j in range(3)}
    t1 = np.arctan2(py, px)                                    # (11)
    t2 = np.arctan2(np.sqrt(px ** 2 + py ** 2), pz)            # (12), '+'
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    t3 = np.arctan2(s1 * r["r13"] - c1 * r["r23"],             # (13)
                    -r["r13"] * c1 * c2 - s1 * c2 * r["r23"] - s2 * r["r33"])
    c3, s3 = np.cos(t3), np.sin(t3)
    t4 = np.arctan2(-((c1 * c2 * c3 - s1 * s3) * r["r13"] + (s1 * c2 * c3 + c1 * s3) * r["r23"]
                      + (s2 * c3) * r["r33"]),                 # (14)
                    -c1 * s2 * r["r13"] - s1 * s2 * r["r23"] + c2 * r["r33"])
    k1, k2, k3 = -c1 * c2 * s3 - s1 * s3, -s1 * s3 * c2 + c1 * c3, -s2 * s3
    t5 = np.arctan2(k1 * r["r13"] + k2 * r["r21"] + k3 * r["r31"],   # (15)
                    k1 * r["r12"] + k2 * r["r22"] + k3 * r["r32"])
    return np.stack([t1, t2, t3, t4, t5], -1)


def test_printed_eq11_15_reproduce_no_pose_corrected_all_four_branches_every_pose():
    rng = np.random.default_rng(SEED)
    d3 = 0.32643
    theta = rng.uniform(-np.pi, np.pi, (N_PAPER, 5))
    R, p = arm_fk5(theta, d3)
    Rr, pr = table2_fk(theta[:200], d3)  # arm_fk5 is Table II (independent check)
    assert np.abs(Rr - R[:200]).max() < 1e-13 and np.abs(pr - p[:200]).max() < 1e-13
    # As printed: 0 of N_PAPER poses reproduced.
    Rp, pp = arm_fk5(printed_eq11_15(R, p), d3)
    bad = (np.linalg.norm(pp - p, axis=1) > 1e-6) | (rotation_angle(Rp, R) > 1e-6)
    assert bad.all()
    # Corrected: every branch reproduces every pose.
    th, _, _ = arm_frame5_all(R, p, np.zeros((N_PAPER, 5)))
    Rc, pc = arm_fk5(th, d3)
    assert np.abs(pc - p[:, None]).max() < TOL_EXACT
    assert rotation_angle(Rc, R[:, None]).max() < TOL_EXACT
    # ... and the four branches are distinct: one of them is the configuration itself.
    d = np.abs(np.angle(np.exp(1j * (th - theta[:, None])))).max(-1)
    assert (d.min(axis=1) < 1e-6).all()
    assert (np.sort(d, axis=1)[:, 1] > 1e-3).mean() > 0.999


def test_arm_frame5_branch_signs():
    rng = np.random.default_rng(SEED + 1)
    theta = rng.uniform(-np.pi, np.pi, (500, 5))
    R, p = arm_fk5(theta, 0.3)
    for b_sh in (1.0, -1.0):
        for b_el in (1.0, -1.0):
            th, _, _ = arm_frame5_ik(R, p, b_sh, b_el, np.zeros((500, 5)))
            assert np.all(np.sign(np.sin(th[:, 1])) == b_sh)
            assert np.all(np.sign(np.sin(th[:, 3])) == b_el)


def test_eq2_waist_pose_round_trip(robot):
    chain = robot.chain("waist")
    Q = rand_q(chain, 200, SEED + 2)
    T = fk(chain, Q)
    for q, t in zip(Q, T):
        sols, flags = waist_ik(chain, T=t)
        assert len(sols) == 1 and np.abs(sols[0] - q).max() < 1e-12 and flags == []


# --------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("name", CHAINS)
def test_batch_round_trip_pose_and_position(robot, name):
    chain = robot.chain(name)
    Q = rand_q(chain, N_TRIP, SEED + 3)
    T = fk(chain, Q)
    res = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3])
    assert isinstance(res, IKBatchResult) and res.q.shape == (N_TRIP, chain.n)
    assert res.success.all(), res.reason[~res.success][:3]
    pe, re = pose_err(chain, res.q, T)
    assert pe.max() < POS_TOL and re.max() < ROT_TOL and chain.within_limits(res.q).all()
    assert np.mean(res.method == "analytic") >= 0.99
    pos = solve_ik_batch(chain, T[:, :3, 3], None)
    assert pos.success.all() and pose_err(chain, pos.q, T)[0].max() < POS_TOL


@pytest.mark.parametrize("name", ("right", "left"))
def test_chain_pose_ik_every_branch_reaches_the_pose(robot, name):
    chain = robot.chain(name)
    Q = rand_q(chain, 200, SEED + 4)
    T = fk(chain, Q)
    sols, exact, inside = chain_pose_ik(chain, T, Q[:, 1])
    assert sols.shape == (200, 8, 7)
    assert exact.all()  # at the true w2 the circle meets the sphere
    pe, re = pose_err(chain, sols.reshape(-1, 7), np.repeat(T, 8, 0))
    assert pe.max() < TOL_EXACT and re.max() < TOL_EXACT
    # the true configuration is one of the eight
    d = np.abs(np.angle(np.exp(1j * (sols - Q[:, None])))).max(-1)
    assert (d.min(axis=1) < 1e-6).all()
    # the w2 returned is the free value given
    assert np.abs(sols[..., 1] - Q[:, 1:2]).max() < 1e-12


@pytest.mark.parametrize("name", ("right_arm", "right"))
def test_arm_wrist_ik_every_swivel_and_branch_reaches_the_point(robot, name):
    chain = robot.chain(name)
    Q = rand_q(chain, 20, SEED + 5)
    T = fk(chain, Q)
    sw = np.linspace(-np.pi, np.pi, 9)
    for q, t in zip(Q, T):
        sols, miss, _ = arm_wrist_ik(chain, t[:3, 3], sw, seed=q)
        assert miss == 0 and sols.shape == (9, 4, chain.n)
        R, p = fk_rp(chain, sols.reshape(-1, chain.n))
        assert np.abs(p - t[:3, 3]).max() < TOL_EXACT
        assert np.all(np.isfinite(sols))


def test_seeded_solve_stays_near_the_seed(robot):
    chain = robot.chain("right")
    Q = rand_q(chain, 100, SEED + 6)
    T = fk(chain, Q)
    res = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3], seeds=Q)
    assert res.success.all()
    assert np.abs(res.q - Q).max() < 1e-3  # the seed itself is a solution: found again
    near = np.clip(Q + 0.02, chain.lower, chain.upper)
    res = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3], seeds=near)
    assert res.success.all()
    assert np.median(np.abs(res.q - Q).max(1)) < 0.05


def test_single_call_result_fields(robot):
    chain = robot.chain("right")
    q = rand_q(chain, 1, SEED + 7)[0]
    T = fk(chain, q)
    r = solve_ik(chain, T[:3, 3], T[:3, :3], all_solutions=True)
    assert isinstance(r, IKResult) and r.success and r.method == "analytic"
    assert r.pos_err < POS_TOL and r.rot_err < ROT_TOL and r.within_limits
    assert r.reason == "" and r.given_up == "" and r.time_s > 0
    assert r.free_parameter is not None and abs(r.free_parameter - r.q[1]) < 1e-12
    assert 1 <= len(r.solutions) <= 8
    for s in r.solutions:
        pe, re = pose_err(chain, s, T)
        assert pe[0] < POS_TOL and re[0] < ROT_TOL and chain.within_limits(s)


# --------------------------------------------------------------------------- singularities

def _singular_configs(chain: Chain) -> dict[str, np.ndarray]:
    j = chain.n - 5
    home = np.zeros(chain.n)
    shoulder = home.copy()
    shoulder[j + 1] = -math.pi / 2  # theta_2 = 0: arm straight forward, elbow on joint-1 axis
    shoulder[j + 3] = -0.8
    both = shoulder.copy()
    both[j + 3] = 0.0
    return {"elbow": home, "shoulder": shoulder, "both": both}


@pytest.mark.parametrize("name", ("right_arm", "left_arm", "right", "left"))
def test_singular_configurations_solve_and_flag(robot, name):
    chain = robot.chain(name)
    for kind, q in _singular_configs(chain).items():
        T = fk(chain, q)
        for rot in (T[:3, :3], None):
            r = solve_ik(chain, T[:3, 3], rot, all_solutions=True)
            assert np.all(np.isfinite(r.q)), (kind, r)
            assert r.success, (name, kind, r.reason)
            if rot is not None:
                expect = {"elbow": ["elbow"], "shoulder": ["shoulder"],
                          "both": ["elbow", "shoulder"]}[kind]
                if chain.n == 5 or r.method == "analytic":
                    assert set(expect) <= set(r.singular), (kind, r.singular)


def test_waist_singularity_position_on_the_w1_axis(robot):
    """Waist chain, position only: a point on the w1 axis leaves w1 free (seed, flag)."""
    chain = robot.chain("waist")
    m = chain_model(chain)
    # frame a lies on the w1 axis only off the limits; the closed form must still not NaN
    sols, flags = waist_ik(chain, position=m.A[0][:3, 3] + np.array([0, 0, 0.3]),
                           seed=np.array([0.4, 0.0]))
    assert all(np.all(np.isfinite(s)) for s in sols)


def test_at_joint_limits(robot):
    chain = robot.chain("right")
    rng = np.random.default_rng(SEED + 8)
    Q = rand_q(chain, 60, SEED + 8)
    for i, q in enumerate(Q):  # put 1-3 joints exactly at a limit
        for j in rng.choice(chain.n, size=1 + i % 3, replace=False):
            q[j] = chain.lower[j] if rng.random() < 0.5 else chain.upper[j]
    T = fk(chain, Q)
    res = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3])
    assert res.success.all(), res.reason[~res.success]
    assert chain.within_limits(res.q).all()


def test_wrap_to_limits():
    lo, hi = np.array([-1.0, 0.0]), np.array([1.0, 3.0])
    q, ins = wrap_to_limits(np.array([2 * np.pi + 0.5, -2 * np.pi + 2.0]), lo, hi)
    assert ins and np.allclose(q, [0.5, 2.0])
    q, ins = wrap_to_limits(np.array([2.0, 0.0]), lo, hi)
    assert not ins and np.allclose(q, [2.0, 0.0])


# --------------------------------------------------------------------------- unreachable

@pytest.mark.parametrize("name", ("right", "right_arm"))
def test_unreachable_returns_closest_with_reason(robot, name):
    chain = robot.chain(name)
    r = solve_ik(chain, [2.0, -0.3, 1.2], np.eye(3))
    assert not r.success and r.failure.code == "unreachable"
    assert r.failure.position_m == pytest.approx(r.pos_err) and r.pos_err > 0.5
    assert r.failure.rotation_rad == pytest.approx(r.rot_err)
    assert r.reason == r.failure.message and r.reason.startswith("unreachable by")
    assert np.all(np.isfinite(r.q)) and r.within_limits and r.pos_err > 0.5
    b = solve_ik_batch(chain, [[2.0, -0.3, 1.2], [0.0, 0.0, 3.0]], None,
                       numeric_fallback=False)
    assert not b.success.any() and all(s.startswith("unreachable by") for s in b.reason)


def test_five_dof_full_pose_priorities(robot):
    chain = robot.chain("right_arm")
    rng = np.random.default_rng(SEED + 9)
    Q = rand_q(chain, 40, SEED + 9)
    T = fk(chain, Q)
    for t in T:
        bump = matrix_from_quat(np.array([1.0, *rng.normal(0, 0.05, 3)]))
        Rt = t[:3, :3] @ bump  # generally not reachable by a 5-DOF arm
        rp = solve_ik(chain, t[:3, 3], Rt, priority="position")
        assert rp.success and rp.pos_err < POS_TOL and np.isfinite(rp.rot_err)
        if rp.rot_err > ROT_TOL:
            assert rp.gave_up.component == "orientation" and rp.gave_up.amount == rp.rot_err
            assert rp.given_up == rp.gave_up.message
        ro = solve_ik(chain, t[:3, 3], Rt, priority="orientation")
        assert np.isfinite(ro.pos_err)
        if ro.success:
            assert ro.rot_err < ROT_TOL
            if ro.pos_err > POS_TOL:
                assert ro.gave_up.component == "position" and ro.gave_up.amount == ro.pos_err
    # an exactly reachable pose gives nothing up
    r = solve_ik(chain, T[0, :3, 3], T[0, :3, :3])
    assert r.success and r.gave_up is None and r.given_up == "" and r.rot_err < ROT_TOL


# --------------------------------------------------------------------------- numeric

def test_numeric_fallback_and_solver_cache(robot):
    chain = robot.chain("right")
    assert chain_solver(chain) is chain_solver(chain)
    Q = rand_q(chain, 8, SEED + 10)
    T = fk(chain, Q)
    ok = 0
    for t in T:
        r = solve_numeric(chain, t[:3, 3], t[:3, :3])
        ok += r.pos_err < POS_TOL and r.rot_err < ROT_TOL and chain.within_limits(r.q)
    assert ok >= 7
    r = solve_ik(chain, T[0, :3, 3], T[0, :3, :3], weights={"position": 1.0,
                                                            "orientation": 0.5})
    assert r.method == "numeric" and np.all(np.isfinite(r.q))


# --------------------------------------------------------------------------- input errors

def test_input_errors(robot):
    chain = robot.chain("right")
    with pytest.raises(InputError):
        solve_ik(chain, [0.3, 0.0], None)
    with pytest.raises(InputError):
        solve_ik(chain, [0.3, 0.0, np.nan], None)
    with pytest.raises(InputError):
        solve_ik(chain, [0.3, 0.0, 1.0], np.ones((3, 3)))
    with pytest.raises(InputError):
        solve_ik(chain, [0.3, 0.0, 1.0], None, seed=[0.0, 1.0])
    with pytest.raises(InputError):
        solve_ik(chain, [0.3, 0.0, 1.0], None, priority="both")
    with pytest.raises(InputError):
        solve_ik(chain, [0.3, 0.0, 1.0], None, weights={"pos": 1.0})


# --------------------------------------------------------------------------- property

_quat = st.tuples(*(st.floats(-1, 1, allow_nan=False) for _ in range(4))).filter(
    lambda v: sum(x * x for x in v) > 1e-3)
_pos = st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-0.5, 2.5))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pos=_pos, quat=st.one_of(st.none(), _quat),
       name=st.sampled_from(("right", "right_arm", "left", "waist")),
       priority=st.sampled_from(("position", "orientation")))
def test_property_never_nan_never_raises(pos, quat, name, priority):
    chain = default_robot().chain(name)
    R = None if quat is None else matrix_from_quat(np.array(quat))
    r = solve_ik(chain, np.array(pos), R, priority=priority, numeric_fallback=False)
    assert np.all(np.isfinite(r.q)) and math.isfinite(r.pos_err) and math.isfinite(r.rot_err)
    assert r.success == (r.reason == "")
    pe, re = pose_err(chain, r.q, _T(pos, R))
    assert abs(pe[0] - r.pos_err) < 1e-9


def _T(pos, R) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = pos
    if R is not None:
        T[:3, :3] = R
    return T


# --------------------------------------------------------------------------- CLI

def test_cli_single_and_batch(tmp_path, capsys, robot):
    from armplan_cli.main import main

    chain = robot.chain("right")
    q = rand_q(chain, 3, SEED + 11)
    T = fk(chain, q)
    from armplan.model.kinematics import quat_from_matrix
    qw = quat_from_matrix(T[0, :3, :3])
    pos = ",".join(f"{v:.12f}" for v in T[0, :3, 3])
    quat = ",".join(f"{v:.12f}" for v in qw)
    assert main(["ik", "--chain", "right", "--position", pos, "--quat", quat]) == 0
    assert "target reached" in capsys.readouterr().out
    assert main(["ik", "--chain", "right", "--position", "3,0,1", "--json"]) == 1
    assert '"success": false' in capsys.readouterr().out
    csv = tmp_path / "t.csv"
    lines = ["x,y,z,qw,qx,qy,qz"]
    for t in T:
        lines.append(",".join(f"{v:.15g}" for v in (*t[:3, 3], *quat_from_matrix(t[:3, :3]))))
    csv.write_text("\n".join(lines) + "\n")
    out = tmp_path / "q.csv"
    assert main(["ik", "--chain", "right", "--targets", str(csv), "-o", str(out)]) == 0
    rows = out.read_text().strip().splitlines()
    assert rows[0].split(",")[:7] == chain.joint_names and len(rows) == 4
    assert all(r.split(",")[8] == "1" for r in rows[1:])
    # errors: exit 2, one line, no traceback
    assert main(["ik", "--chain", "right", "--position", "1,x,1"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--position" in err
    csv.write_text("x,y\n1,2\n")
    assert main(["ik", "--chain", "right", "--targets", str(csv)]) == 2


def test_batch_csv_text_is_the_row_by_row_csv(robot):
    """``armplan ik --targets`` formats all rows in one operation: the same text as
    csv.writer row by row, also for failed rows (inf errors) and negative zeros."""
    import csv as csvmod
    import io
    from types import SimpleNamespace

    from armplan_cli.cmd_ik import batch_csv

    chain = robot.chain("right")
    rng = np.random.default_rng(SEED + 13)
    q = rng.uniform(-3, 3, (6, chain.n))
    q[1] = 0.0
    q[2, 0] = -0.0
    q[3, 1] = 1e-17
    res = SimpleNamespace(q=q, method=np.array(["analytic", "numeric", "analytic", "failed",
                                                "analytic", "numeric"]),
                          success=np.array([True, False, True, False, True, True]),
                          pos_err=np.array([1e-13, np.inf, 0.0, 2.5e-4, 1.23456e-9, 7e-16]),
                          rot_err=np.array([3e-12, np.inf, 0.0, 1.0, 0.5, 1e-300]))
    rows = [chain.joint_names + ["method", "success", "pos_err", "rot_err"]]
    for i in range(6):
        rows.append([f"{v:.12g}" for v in q[i]] + [res.method[i], int(res.success[i]),
                                                    f"{res.pos_err[i]:.3g}",
                                                    f"{res.rot_err[i]:.3g}"])
    buf = io.StringIO()
    csvmod.writer(buf, lineterminator="\n").writerows(rows)

    class R(SimpleNamespace):
        def __len__(self):
            return 6

    assert batch_csv(chain.joint_names, R(**vars(res))) == buf.getvalue()


def test_single_scalar_path_agrees_with_batch(robot):
    """solve_ik (Python floats, unseeded 7-DOF pose) and solve_ik_batch (numpy) follow the same
    rule: the first waist_w2 in the search order with a solution, the one nearest the seed."""
    chain = robot.chain("right")
    Q = rand_q(chain, 100, SEED + 12)
    T = fk(chain, Q)
    b = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3])
    same = 0
    for i in range(100):
        r = solve_ik(chain, T[i, :3, 3], T[i, :3, :3])
        assert r.success
        same += np.abs(r.q - b.q[i]).max() < 1e-9
    assert same >= 95  # (targets left to the finer stages may differ in the zoom)


def test_nonzero_waist_offset_L_w():
    """The closed forms read the structure from the DH rows: L_w != 0 works unchanged."""
    from importlib import resources

    from armplan.model.robot import parse_robot
    from armplan.io.yamlio import load_yaml_text

    text = resources.files("armplan").joinpath("data/humanoid.yaml").read_text("utf-8")
    text = text.replace("L_w:  {value: 0.0,", "L_w:  {value: 0.07,")
    doc, lines = load_yaml_text(text, "<L_w = 0.07>")
    rob = parse_robot(doc, lines, "lw")
    assert rob.parameters["L_w"][0] == 0.07
    for name in ("right", "waist"):
        chain = rob.chain(name)
        Q = rand_q(chain, 100, SEED + 13)
        T = fk(chain, Q)
        res = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3])
        assert res.success.all() and (res.method == "analytic").all()


# --------------------------------------------------------------------------- speed paths

def test_compacted_grid_search_is_the_dense_one_bit_for_bit(robot):
    """pose_search_feasible (arm stages only for exact waist roots inside the waist limits)
    gives pose_search's answer (ordered, feasibility only) exactly."""
    chain = robot.chain("right")
    m = chain_model(chain)
    rng = np.random.default_rng(SEED + 14)
    Q = rand_q(chain, 300, SEED + 14)
    T = fk(chain, Q)
    S = np.clip(Q + rng.normal(0.0, 0.3, Q.shape), chain.lower, chain.upper)
    for G in (3, 6):
        grid = np.sort(rng.uniform(m.lower[1], m.upper[1], (300, G)), axis=1)
        grid[:, 0] = m.lower[1]
        a = pose_search(m, T[:, :3, :3], T[:, :3, 3], S, grid, want_score=False)
        b = pose_search_feasible(m, T[:, :3, :3], T[:, :3, 3], S, grid)
        f = a.feasible
        assert np.array_equal(f, b.feasible) and 0 < f.sum() < 300
        for name in ("cs", "cost", "w2", "branch", "r_waist"):
            assert np.array_equal(getattr(a, name)[f], getattr(b, name)[f]), name
        assert np.isfinite(b.cs).all()


def test_seeded_single_and_batch_agree_and_refine_toward_the_seed(robot):
    """Seeded 7-DOF poses: solve_ik (Python floats) and solve_ik_batch (numpy) take the same
    Newton steps (or zoom) of waist_w2, and the result is at least as near the seed as the
    closed form at the seed's own w2."""
    chain = robot.chain("right")
    m = chain_model(chain)
    rng = np.random.default_rng(SEED + 15)
    Q = rand_q(chain, 60, SEED + 15)
    T = fk(chain, Q)
    near = np.clip(Q + rng.normal(0.0, 0.05, Q.shape), chain.lower, chain.upper)
    b = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3], near)
    assert b.success.all()
    same = 0
    for i in range(60):
        r = solve_ik(chain, T[i, :3, 3], T[i, :3, :3], near[i])
        assert r.success and r.method == "analytic"
        same += np.abs(r.q - b.q[i]).max() < 1e-9
        start = chain_pose_ik(chain, T[i], np.clip(near[i, 1], m.lower[1], m.upper[1]),
                                 near[i])
        ok = start[1] & start[2]
        if ok.any():
            c0 = np.min(np.sum(1 - np.cos(start[0][ok] - near[i]), 1))
            assert np.sum(1 - np.cos(r.q - near[i])) <= c0 + 1e-12
    assert same >= 58


def test_casadi_lm_stage_from_mid_range_and_near_the_solution(robot):
    """The CasADi LM stage alone (no IPOPT): most targets from mid-range, every target from
    near its configuration, within the tolerances and the limits."""
    from armplan.ik.numeric import casadi_lm, restarts

    chain = robot.chain("right")
    Q = rand_q(chain, 10, SEED + 16)
    T = fk(chain, Q)
    mid = 0.5 * (chain.lower + chain.upper)
    starts = np.vstack([mid, restarts(chain)[1:]])
    ok = 0
    for q, t in zip(Q, T):
        x, pe, re, steps, tried, conv = casadi_lm(chain, t[:3, 3], t[:3, :3], starts, mid,
                                                  calls=10_000)
        e_p, e_r = pose_err(chain, x, t)
        ok += conv and e_p[0] < POS_TOL and e_r[0] < ROT_TOL and chain.within_limits(x)
        near = np.clip(q + 0.02, chain.lower, chain.upper)
        x, pe, re, steps, tried, conv = casadi_lm(chain, t[:3, 3], t[:3, :3], near[None],
                                                  near, calls=10_000)
        assert conv and tried == 1 and chain.within_limits(x)
        e_p, e_r = pose_err(chain, x, t)
        assert e_p[0] < POS_TOL and e_r[0] < ROT_TOL
    assert ok >= 9


def test_scored_and_branch_kernels_are_pose_search_bit_for_bit(robot):
    """pose_search_scored (stacked arm joints) is pose_search (ordered, scored) exactly;
    pose_branch gives pose_base's values for the branch asked; the compacted search with
    ``score=True`` solves the same targets identically and scores the rest with an exact
    waist root (the violation pose_branch measures there, never below the dense minimum)."""
    chain = robot.chain("right")
    m = chain_model(chain)
    rng = np.random.default_rng(SEED + 17)
    Q = rand_q(chain, 200, SEED + 17)
    T = fk(chain, Q)
    R, P = T[:, :3, :3], T[:, :3, 3]
    S = np.clip(Q + rng.normal(0.0, 0.3, Q.shape), chain.lower, chain.upper)
    for G in (3, 8):
        grid = np.sort(rng.uniform(m.lower[1], m.upper[1], (200, G)), axis=1)
        prep = pose_prep(m, R, P, S)
        a = pose_search(m, R, P, S, grid)
        b = pose_search_scored(m, grid, prep)
        for name in ("cs", "feasible", "cost", "score", "w2", "branch", "r_waist"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        f = pose_search_feasible(m, R, P, S, grid)
        c = pose_search_feasible(m, R, P, S, grid, prep, score=True)
        assert np.array_equal(f.feasible, c.feasible) and 0 < f.feasible.sum() < 200
        ok = f.feasible
        for name in ("cs", "cost", "w2", "branch", "r_waist"):
            assert np.array_equal(getattr(f, name)[ok], getattr(c, name)[ok]), name
        u = ~ok & np.isfinite(c.score)
        assert u.any()
        _, _, _, v, _ = pose_branch(m, R[u], P[u], S[u], c.w2[u], c.branch[u])
        assert np.allclose(v, c.score[u], rtol=0, atol=1e-12)
        assert np.all(c.score[u] >= a.score[u] - 1e-12)
    # pose_branch against the four-branch evaluation of pose_base.
    w2 = rng.uniform(m.lower[1], m.upper[1], 200)
    br = np.column_stack([rng.choice([1.0, -1.0], 200), rng.choice([1.0, -1.0], (200, 2))])
    tw2 = w2 + m.offset[1]
    pairs, viol, cost, r = pose_base(m, R, P, S, np.cos(tw2), np.sin(tw2), br[:, 0])
    bi = np.where(br[:, 1] > 0, 0, 2) + np.where(br[:, 2] > 0, 0, 1)
    rows = np.arange(200)
    cs = np.stack([np.stack([np.broadcast_to(c, (200,)), np.broadcast_to(s, (200,))], -1)
                   for c, s in pairs], 1)
    cs = apply_branch(cs, br[:, 1], br[:, 2])
    cs_b, f_b, k_b, v_b, r_b = pose_branch(m, R, P, S, w2, br)
    assert np.array_equal(cs_b, cs) and np.array_equal(v_b, viol[bi, rows])
    assert np.array_equal(f_b, viol[bi, rows] <= 0) and np.array_equal(r_b, r)
    assert np.array_equal(k_b, np.where(f_b, cost[bi, rows], np.inf))


def test_fast_residuals_agree_with_fk(robot):
    """The batch's residual check (a column-wise DH fold) agrees with fk_rp to rounding."""
    from armplan.ik.residuals import fast_residuals, fk_residuals

    for name in CHAINS:
        chain = robot.chain(name)
        Q = rand_q(chain, 200, SEED + 18)
        T = fk(chain, Q)
        Qn = Q + np.random.default_rng(SEED + 18).normal(0.0, 1e-3, Q.shape)
        pe, re, _, _ = fk_residuals(chain, Qn, T[:, :3, 3], T[:, :3, :3])
        pe2, re2 = fast_residuals(chain, Qn, T[:, :3, 3], T[:, :3, :3])
        assert np.abs(pe - pe2).max() < 1e-14 and np.abs(re - re2).max() < 1e-14
        assert pe.min() > 1e-6  # the perturbation is seen


def test_numeric_fallback_answer_does_not_depend_on_the_clock(robot, monkeypatch):
    """The numerical fallback's budgets count work (LM calls, IPOPT iterations), not wall time:
    with a clock that jumps 20 ms at every reading (a heavily loaded machine) the answers are
    bit-for-bit those of the normal clock, for a reachable target from a far seed and for an
    unreachable one (which spends both budgets)."""
    import time as _time

    from armplan.ik import numeric
    from armplan.model.robot import rpy_matrix

    chain = robot.chain("right")
    q_true = rand_q(chain, 1, SEED + 31)[0]
    t = fk(chain, q_true[None])[0]
    cases = [(t[:3, 3], t[:3, :3], chain.lower + 0.1 * (chain.upper - chain.lower)),
             (np.array([0.9, -0.2, 1.0]), rpy_matrix(0.3, 0.2, 0.1), None)]
    normal = [numeric.solve_numeric(chain, p, R, s) for p, R, s in cases]
    clock = [_time.perf_counter()]

    def slow_clock():
        clock[0] += 0.02
        return clock[0]

    monkeypatch.setattr(numeric.time, "perf_counter", slow_clock)
    loaded = [numeric.solve_numeric(chain, p, R, s) for p, R, s in cases]
    for a, b in zip(normal, loaded):
        assert np.array_equal(a.q, b.q) and a.pos_err == b.pos_err and a.rot_err == b.rot_err
        assert a.iterations == b.iterations and a.starts == b.starts
    assert normal[1].pos_err > 0.1  # the second target is out of reach: both budgets spent


def test_scored_search_splits_into_unscored_then_scored(robot):
    """pose7_batch's 480-cell stage runs the unscored search first and the scored one only
    for the targets it leaves: the composition must equal one scored search, field for field
    (the targets: poses with a joint at a limit, where feasible w2 sets are narrow)."""
    from armplan.ik.freejoint import zoom_centres

    chain = robot.chain("right")
    m = chain_model(chain)
    rng = np.random.default_rng(SEED + 31)
    Q = rand_q(chain, 400, SEED + 31)
    k = rng.integers(0, chain.n, Q.shape[0])
    Q[np.arange(Q.shape[0]), k] = np.where(rng.random(Q.shape[0]) < 0.5, chain.lower[k],
                                           chain.upper[k])
    T = fk(chain, Q)
    P, R = T[:, :3, 3].copy(), T[:, :3, :3].copy()
    T2 = fk(chain, rand_q(chain, 100, SEED + 32))  # and unreachable ones (moved 5 cm)
    P = np.vstack([P, T2[:, :3, 3] + rng.normal(0.0, 0.05, (100, 3))])
    R = np.concatenate([R, T2[:, :3, :3]])
    S = np.zeros((P.shape[0], 7))
    prep = pose_prep(m, R, P, S, same_seed=True)
    grid = np.tile(zoom_centres(m.lower[1], m.upper[1], 480), (P.shape[0], 1))
    one = pose_search_feasible(m, R, P, S, grid, prep, same_grid=True, same_seed=True,
                               score=True)
    two = pose_search_feasible(m, R, P, S, grid, prep, same_grid=True, same_seed=True)
    rest = np.flatnonzero(~two.feasible)
    assert 0 < rest.size < P.shape[0]
    s4 = pose_search_feasible(m, R, P, S, grid[rest], prep[:, rest], same_grid=True,
                              same_seed=True, score=True)
    for name in ("cs", "feasible", "cost", "score", "w2", "branch", "r_waist"):
        a, b = getattr(one, name), getattr(two, name).copy()
        b[rest] = getattr(s4, name)
        f = one.feasible if name == "cs" else slice(None)  # cs of infeasible: arbitrary
        assert np.array_equal(a[f], b[f]), name
    assert np.array_equal(one.cs[rest], s4.cs)


def test_ik_command_rate_figure(robot):
    """armplan bench ik's command row: both runs exit 0 (every target reached) and the
    figures are positive rates."""
    import io

    from armplan_cli.bench_ik import command_rate

    buf = io.StringIO()
    fig = command_rate(robot.chain("right"), 0, buf, repeats=1)
    assert fig["marginal_per_s_cpu"] > 0 and fig["marginal_per_s_wall"] > 0
    assert "targets/s marginal" in buf.getvalue()
