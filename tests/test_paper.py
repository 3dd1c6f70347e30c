"""The paper's closed forms, checked against our FK and Jacobian; every erratum pinned.

S. Parasuraman, "Kinematics and Control System Design of Manipulators for a Humanoid Robot".
The printed formulas are written here exactly as printed, in the paper's raw DH angles
theta_i (joint offsets included). Our joint values are q_i = theta_i - offset_i, with the
offsets of ``humanoid.yaml`` (theta_w2 = q_w2 + 90 deg, theta_2 = q_2 + 90 deg, others 0).

The chains under test are built from the humanoid's own DH rows (so a change to the rows is
caught), with the link lengths replaced by random ones (so a formula that is right only for
our sizes is caught), the mount and the tool left out (the paper's frames 0 and 5).
Each wrong printed form gets a test named ``test_eqN_printed_*_is_wrong`` that shows it wrong
and the corrected form right; docs/ERRATA.md lists them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from armplan.model.kinematics import fk, fk_frames, jacobian
from armplan.model.robot import Chain, Limits, dh_transform

N = 2000          # random samples per check
TOL = 1e-12       # closed form vs our FK/Jacobian (values of order 1, lengths < 1 m)
WRONG = 1e-6      # a printed form counts as wrong at a sample when it is off by more than this
RNG_SEED = 20240601
LIMITS = Limits(-math.pi, math.pi, 1.0, 1.0, 1.0, 1.0)

c, s = np.cos, np.sin



def _chain(name: str, rows) -> Chain:
    rows = tuple(rows)
    nj = sum(r.joint for r in rows)
    return Chain(name=name, base=np.eye(4), rows=rows, tool=np.eye(4), tool_name=name,
                 joint_index=tuple(range(nj)))


def offsets(chain: Chain) -> np.ndarray:
    return np.array([r.theta for r in chain.joint_rows])


# --------------------------------------------------------------------------- Table I

def waist_rows(robot, L_w: float, L_t: float, L_s: float, w3_joint: bool = False):
    """Table I (w1, w2, s, a) from the humanoid's rows, with the given link lengths."""
    w1, w2 = robot.segment_by_name["waist"].rows
    rs, ra = robot.segment_by_name["right_shoulder"].rows
    rows = [dataclasses.replace(w1), dataclasses.replace(w2, a=L_w),
            dataclasses.replace(rs, a=L_t), dataclasses.replace(ra, a=L_s)]
    if w3_joint:  # ERRATA reading of eq 5-6: theta_w3 a revolute joint at frame s
        rows[2] = dataclasses.replace(rows[2], joint=True, limits=LIMITS)
    return rows


def random_lengths(rng):
    return rng.uniform(0.05, 0.8, 3)


def table1_printed(tw1, tw2, L_w, L_t, L_s) -> dict[str, np.ndarray]:
    """The 12 entries printed under Table I, as functions of theta_w1, theta_w2."""
    cw1, sw1, cw2, sw2 = c(tw1), s(tw1), c(tw2), s(tw2)
    return {
        "r11": cw1 * cw2, "r12": -cw1 * sw2, "r13": sw1,
        "r21": sw1 * cw2, "r22": -sw1 * sw2, "r23": -cw1,
        "r31": sw2, "r32": cw2, "r33": 0 * tw1,
        "px": -cw1 * sw2 * L_s + cw1 * cw2 * L_t + cw1 * L_w,
        "py": -sw1 * sw2 * L_s + sw1 * cw2 * L_t + sw1 * L_w,
        "pz": cw2 * L_s + sw2 * L_t,
    }


def entries(T: np.ndarray) -> dict[str, np.ndarray]:
    out = {f"r{i + 1}{j + 1}": T[:, i, j] for i in range(3) for j in range(3)}
    out.update(px=T[:, 0, 3], py=T[:, 1, 3], pz=T[:, 2, 3])
    return out


def test_table1_rows_are_the_paper_table(robot):
    """The humanoid's waist and right shoulder rows are Table I (a, alpha, d, fixed theta)."""
    L_w, L_t, L_s = (robot.parameters[k][0] for k in ("L_w", "L_t", "L_s"))
    rows = (robot.segment_by_name["waist"].rows + robot.segment_by_name["right_shoulder"].rows)
    table = [  # (joint, a_{i-1}, alpha_{i-1} deg, d_i, theta_i deg or None for a joint)
        ("w1", 0.0, 0.0, 0.0, None), ("w2", L_w, 90.0, 0.0, None),
        ("s", L_t, 0.0, 0.0, 90.0), ("a", L_s, 0.0, 0.0, -90.0)]
    for row, (name, a, alpha, d, theta) in zip(rows, table, strict=True):
        assert row.name.endswith(name)
        assert (row.a, row.d) == (a, d)
        assert math.isclose(math.degrees(row.alpha), alpha, abs_tol=1e-12)
        assert row.joint == (theta is None)
        if theta is not None:
            assert math.isclose(math.degrees(row.theta), theta, abs_tol=1e-12)
    # the left shoulder is the mirror image: the same rows with L_s across the other way
    left = robot.segment_by_name["left_shoulder"].rows
    assert [(r.a, r.alpha, r.d, r.theta, r.joint) for r in left] == \
        [(rows[2].a, 0.0, 0.0, rows[2].theta, False), (-L_s, 0.0, 0.0, rows[3].theta, False)]


def test_table1_closed_form_is_frame_a(robot):
    """All 12 printed entries are right for frame a (w1, w2, s, a), for any L_w, L_t, L_s."""
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(5):
        L = random_lengths(rng)
        chain = _chain("table1", waist_rows(robot, *L))
        theta = rng.uniform(-np.pi, np.pi, (N, 2))
        T = fk(chain, theta - offsets(chain))
        got, want = entries(T), table1_printed(theta[:, 0], theta[:, 1], *L)
        for k in want:
            assert np.abs(got[k] - want[k]).max() < TOL, k


def test_table1_printed_label_frame_s_is_wrong(robot):
    """Labelled ^u_s T, the entries are not frame s: 9 of the 12 differ (only r13, r23, r33,
    the w2 axis, agree); the product printed above them omits the factor of frame a."""
    rng = np.random.default_rng(RNG_SEED + 1)
    L = random_lengths(rng)
    rows = waist_rows(robot, *L)
    chain_s = _chain("to_s", rows[:3])
    theta = rng.uniform(-np.pi, np.pi, (N, 2))
    got, want = entries(fk(chain_s, theta - offsets(chain_s))), table1_printed(*theta.T, *L)
    differ = {k for k in want if np.abs(got[k] - want[k]).max() > WRONG}
    assert len(differ) == 9
    assert set(want) - differ == {"r13", "r23", "r33"}
    # Corrected: ^u_a T = ^u_w1 T ^w1_w2 T ^w2_s T ^s_a T, which is what test_table1_closed_form_
    # is_frame_a checks; frame s is that times ^s_a T^-1.
    T_a = fk(_chain("to_a", rows), theta - offsets(chain_s))
    T_s = fk(chain_s, theta - offsets(chain_s))
    assert np.abs(T_a - T_s @ dh_transform(rows[3])).max() < TOL


def test_eq2_waist_ik_is_right(robot):
    """Eq 2: theta_w2 = Atan2(r31, r32), theta_w1 = Atan2(r13, -r23): unique, all angles."""
    rng = np.random.default_rng(RNG_SEED + 2)
    chain = _chain("table1", waist_rows(robot, *random_lengths(rng)))
    theta = rng.uniform(-np.pi, np.pi, (N, 2))
    T = fk(chain, theta - offsets(chain))
    tw2 = np.arctan2(T[:, 2, 0], T[:, 2, 1])
    tw1 = np.arctan2(T[:, 0, 2], -T[:, 1, 2])
    assert np.abs(np.angle(np.exp(1j * (tw1 - theta[:, 0])))).max() < TOL
    assert np.abs(np.angle(np.exp(1j * (tw2 - theta[:, 1])))).max() < TOL


def eq6_printed(tw1, tw2, L_w, L_t, L_s) -> np.ndarray:
    """The printed 3x3 matrix of eq 6, (N, 3, 3), columns theta_w1, theta_w2, theta_w3 dot."""
    cw1, sw1, cw2, sw2 = c(tw1), s(tw1), c(tw2), s(tw2)
    k = -L_t * cw2 - L_w + L_s * sw2
    z = 0 * tw1
    return np.stack([
        np.stack([sw1 * k, -cw1 * (cw2 * L_s + sw2 * L_t), -cw1 * cw2 * L_s], -1),
        np.stack([-cw1 * k, -sw1 * (cw2 * L_s + sw2 * L_t), -sw1 * cw2 * L_s], -1),
        np.stack([z, -sw2 * L_s + cw2 * L_t, -sw2 * L_s], -1)], -2)


def test_eq5_eq6_waist_velocity_with_theta_w3_a_joint(robot):
    """Eq 5-6 are the linear Jacobian of frame a when theta_w3 is read as a third revolute
    joint at frame s (theta_s = 90 deg + theta_w3), taken at theta_w3 = 0 (Table I's value).
    With Table I as printed (s fixed) the first two columns are the Jacobian: drop the third."""
    rng = np.random.default_rng(RNG_SEED + 3)
    L = random_lengths(rng)
    chain3 = _chain("w3", waist_rows(robot, *L, w3_joint=True))
    chain2 = _chain("table1", waist_rows(robot, *L))
    theta = rng.uniform(-np.pi, np.pi, (N, 2))
    # theta_w3 = 0 is Table I's fixed 90 deg at frame s, i.e. our q_w3 = theta_s - 90 deg = 0
    q3 = np.column_stack([theta - offsets(chain3)[:2], np.zeros(N)])
    J3 = jacobian(chain3, q3)[:, :3]
    J2 = jacobian(chain2, theta - offsets(chain2))[:, :3]
    P = eq6_printed(*theta.T, *L)
    assert np.abs(J3 - P).max() < TOL
    assert np.abs(J2 - P[:, :, :2]).max() < TOL
    # eq 5 is eq 6 times the rates; its intermediate form ^0v_4 = ^0R_4 ^4v_4 as well
    td = rng.normal(size=(N, 3))
    v5 = np.einsum("nij,nj->ni", P, td)
    cw2, sw2 = c(theta[:, 1]), s(theta[:, 1])
    v4_local = np.stack([-L[2] * (td[:, 1] + td[:, 2]), L[1] * td[:, 1],
                         (-L[1] * cw2 - L[0] + L[2] * sw2) * td[:, 0]], -1)
    R04 = fk(chain2, theta - offsets(chain2))[:, :3, :3]
    assert np.abs(np.einsum("nij,nj->ni", R04, v4_local) - v5).max() < TOL
    # the third column is a real joint's: away from theta_w3 = 0 the Jacobian changes, so the
    # printed matrix (no theta_w3 in it) holds only at Table I's value
    q3b = q3.copy()
    q3b[:, 2] = 0.5
    assert np.abs(jacobian(chain3, q3b)[:, :3] - P).max() > WRONG


# --------------------------------------------------------------------------- Table II

def arm_chain(robot, d3: float) -> Chain:
    rows = robot.segment_by_name["right_arm"].rows
    return _chain("table2", [dataclasses.replace(r, d=d3 if r.d else 0.0) for r in rows])


def table2_printed(t, d3) -> tuple[np.ndarray, np.ndarray]:
    """R (N, 3, 3) and p (N, 3) printed under Table II and in eq 8-10."""
    c1, c2, c3, c4, c5 = (c(t[:, i]) for i in range(5))
    s1, s2, s3, s4, s5 = (s(t[:, i]) for i in range(5))
    r11 = ((c1 * c2 * c3 - s1 * s3) * c4 - c1 * s2 * s4) * c5 - (c1 * c2 * s3 + s1 * c3) * s5
    r12 = -((c1 * c2 * c3 - s1 * s3) * c4 - c1 * s2 * s4) * s5 - (c1 * c2 * s3 + s1 * c3) * c5
    r13 = -(c1 * c2 * c3 - s1 * s3) * s4 - c1 * s2 * c4
    r21 = ((s1 * c2 * c3 + c1 * s3) * c4 - s1 * s2 * s4) * c5 - (s1 * c2 * s3 - c1 * c3) * s5
    r22 = -((s1 * c2 * c3 + c1 * s3) * c4 - s1 * s2 * s4) * s5 - (s1 * c2 * s3 - c1 * c3) * c5
    r23 = -(s1 * c2 * c3 + c1 * s3) * s4 - s1 * s2 * c4
    r31 = (s2 * c3 * c4 + c2 * s4) * c5 - s2 * s3 * s5
    r32 = -(s2 * c3 * c4 + c2 * s4) * s5 - s2 * s3 * c5
    r33 = -s2 * c3 * s4 + c2 * c4
    R = np.stack([np.stack([r11, r12, r13], -1), np.stack([r21, r22, r23], -1),
                  np.stack([r31, r32, r33], -1)], -2)
    p = np.stack([-c1 * s2 * d3, -s1 * s2 * d3, c2 * d3], -1)  # eq 8, 9, 10
    return R, p


def test_table2_rows_are_the_paper_table(robot):
    d3 = robot.parameters["d3"][0]
    table = [(0.0, 0.0, 0.0), (0.0, 90.0, 0.0), (0.0, -90.0, d3), (0.0, 90.0, 0.0),
             (0.0, -90.0, 0.0)]
    for side in ("right_arm", "left_arm"):
        rows = robot.segment_by_name[side].rows
        assert len(rows) == 5 and all(r.joint for r in rows)
        for row, (a, alpha, d) in zip(rows, table, strict=True):
            assert (row.a, row.d) == (a, d)
            assert math.isclose(math.degrees(row.alpha), alpha, abs_tol=1e-12)
    # offsets: theta_2 = q_2 + 90 deg (arm hangs down at q = 0), all others 0
    assert np.allclose(np.degrees(offsets(robot.chain("right_arm"))), [0, 90, 0, 0, 0])


def test_table2_and_eq8_10_closed_form_is_right(robot):
    """Table II's R and eq 8-10's p are right; p is the elbow point (frames 3, 4, 5 share
    their origin), the same for every d3."""
    rng = np.random.default_rng(RNG_SEED + 4)
    for d3 in rng.uniform(0.1, 0.8, 3):
        chain = arm_chain(robot, d3)
        theta = rng.uniform(-np.pi, np.pi, (N, 5))
        q = theta - offsets(chain)
        T = fk(chain, q)
        R, p = table2_printed(theta, d3)
        assert np.abs(T[:, :3, :3] - R).max() < TOL
        assert np.abs(T[:, :3, 3] - p).max() < TOL
        _, P = fk_frames(chain, q)  # origins of frames 1..5 and the (identity) tool
        assert np.abs(P[:, 2] - P[:, 3]).max() < TOL and np.abs(P[:, 3] - P[:, 4]).max() < TOL
        assert np.abs(np.linalg.norm(P[:, 2], axis=1) - d3).max() < TOL
        assert np.abs(P[:, 0]).max() < TOL and np.abs(P[:, 1]).max() < TOL  # shoulder


def test_text_before_eq11_printed_px_over_py_is_wrong(robot):
    """Printed: p_x / p_y = tan theta_1. Corrected: p_y / p_x = tan theta_1."""
    rng = np.random.default_rng(RNG_SEED + 5)
    theta = rng.uniform(-np.pi, np.pi, (N, 5))
    _, p = table2_printed(theta, 0.3)
    ok = np.abs(np.sin(theta[:, 1])) > 1e-3  # p_x = p_y = 0 on the joint-1 axis
    t1 = np.tan(theta[ok, 0])
    printed = p[ok, 0] / p[ok, 1]
    corrected = p[ok, 1] / p[ok, 0]
    assert np.mean(np.abs(printed - t1) > WRONG * (1 + np.abs(t1))) > 0.99
    assert np.allclose(corrected, t1, rtol=1e-9, atol=1e-9)


def test_eq11_12_printed_branch_pairing_is_wrong(robot):
    """Printed: theta_1 = Atan2(p_y, p_x) with theta_2 = Atan2(+-sqrt(px^2 + py^2), p_z).
    Atan2(p_y, p_x) is theta_1 + pi when sin theta_2 > 0, so the '+' root lands the elbow at the
    mirror image (0 of N right). Corrected pairs: (Atan2(-p_y, -p_x), +root) and
    (Atan2(p_y, p_x), -root)."""
    rng = np.random.default_rng(RNG_SEED + 6)
    d3 = 0.3
    theta = rng.uniform(-np.pi, np.pi, (N, 5))
    _, p = table2_printed(theta, d3)
    px, py, pz = p.T
    rho = np.hypot(px, py)

    def elbow(t1, t2):
        t = np.zeros((N, 5))
        t[:, 0], t[:, 1] = t1, t2
        return table2_printed(t, d3)[1]

    printed = elbow(np.arctan2(py, px), np.arctan2(rho, pz))
    assert np.mean(np.linalg.norm(printed - p, axis=1) > WRONG) == 1.0
    for t1, t2 in ((np.arctan2(-py, -px), np.arctan2(rho, pz)),
                   (np.arctan2(py, px), np.arctan2(-rho, pz))):
        assert np.abs(elbow(t1, t2) - p).max() < TOL


def _arm_R(theta):
    return table2_printed(theta, 0.3)[0]


def test_eq13_theta3_right_only_for_sin_theta4_positive():
    rng = np.random.default_rng(RNG_SEED + 7)
    theta = rng.uniform(-np.pi, np.pi, (N, 5))
    R = _arm_R(theta)
    c1, s1, c2, s2 = c(theta[:, 0]), s(theta[:, 0]), c(theta[:, 1]), s(theta[:, 1])
    r13, r23, r33 = R[:, 0, 2], R[:, 1, 2], R[:, 2, 2]
    y = s1 * r13 - c1 * r23                      # = s3 s4
    x = -r13 * c1 * c2 - s1 * c2 * r23 - s2 * r33  # = c3 s4
    err = np.abs(np.angle(np.exp(1j * (np.arctan2(y, x) - theta[:, 2]))))
    pos = np.sin(theta[:, 3]) > 1e-6
    assert err[pos].max() < 1e-9
    assert np.all(err[~pos & (np.sin(theta[:, 3]) < -1e-6)] > 1.0)  # off by pi: missing branch
    sg = np.sign(np.sin(theta[:, 3]))  # corrected: Atan2(sg y, sg x), sg = sign(sin theta_4)
    ok = np.abs(np.sin(theta[:, 3])) > 1e-6
    err2 = np.abs(np.angle(np.exp(1j * (np.arctan2(sg * y, sg * x) - theta[:, 2]))))
    assert err2[ok].max() < 1e-9


def test_eq14_theta4_is_right():
    rng = np.random.default_rng(RNG_SEED + 8)
    theta = rng.uniform(-np.pi, np.pi, (N, 5))
    R = _arm_R(theta)
    c1, s1, c2, s2, c3, s3 = (f(theta[:, i]) for i in range(3) for f in (c, s))
    r13, r23, r33 = R[:, 0, 2], R[:, 1, 2], R[:, 2, 2]
    t4 = np.arctan2(-((c1 * c2 * c3 - s1 * s3) * r13 + (s1 * c2 * c3 + c1 * s3) * r23
                      + (s2 * c3) * r33),
                    -c1 * s2 * r13 - s1 * s2 * r23 + c2 * r33)
    assert np.abs(np.angle(np.exp(1j * (t4 - theta[:, 3])))).max() < 1e-9


def test_eq15_printed_theta5_is_wrong():
    """Printed: coefficient (-c1 c2 s3 - s1 s3) twice (should be -c1 c2 s3 - s1 c3, the y axis
    of frame 3) and r13 in the first argument (should be r11): theta_5 = Atan2(y3 . x5, y3 . y5).
    """
    rng = np.random.default_rng(RNG_SEED + 9)
    theta = rng.uniform(-np.pi, np.pi, (N, 5))
    R = _arm_R(theta)
    c1, s1, c2, s2, c3, s3 = (f(theta[:, i]) for i in range(3) for f in (c, s))
    r = {f"r{i + 1}{j + 1}": R[:, i, j] for i in range(3) for j in range(3)}
    k2, k3 = -s1 * s3 * c2 + c1 * c3, -s2 * s3
    k1_printed, k1 = -c1 * c2 * s3 - s1 * s3, -c1 * c2 * s3 - s1 * c3
    printed = np.arctan2(k1_printed * r["r13"] + k2 * r["r21"] + k3 * r["r31"],
                         k1_printed * r["r12"] + k2 * r["r22"] + k3 * r["r32"])
    corrected = np.arctan2(k1 * r["r11"] + k2 * r["r21"] + k3 * r["r31"],
                           k1 * r["r12"] + k2 * r["r22"] + k3 * r["r32"])

    def err(t):
        return np.abs(np.angle(np.exp(1j * (t - theta[:, 4]))))

    assert np.mean(err(printed) > WRONG) > 0.999
    assert err(corrected).max() < 1e-9


# --------------------------------------------------------------------------- velocities

def propagate(chain: Chain, q: np.ndarray, qd: np.ndarray, printed_eq3: bool = False):
    """Craig's outward iteration, eq 3 and 4, for one configuration: (^n w_n, ^n v_n) of the
    last frame. ``printed_eq3`` adds theta_{i+1} (the angle, as printed) instead of its rate."""
    w, v = np.zeros(3), np.zeros(3)
    qi = iter(range(chain.n))
    for row in chain.rows:
        j = next(qi) if row.joint else None
        A = dh_transform(row, q[j] if row.joint else 0.0)  # ^i_{i+1} T
        R, p = A[:3, :3], A[:3, 3]
        v = R.T @ (v + np.cross(w, p))                                    # eq 4
        theta = row.theta + q[j] if row.joint else 0.0
        rate = (theta if printed_eq3 else qd[j]) if row.joint else 0.0
        w = R.T @ w + rate * np.array([0.0, 0.0, 1.0])                    # eq 3
    return w, v


def test_eq3_printed_angle_for_rate_is_wrong_eq4_right(robot):
    """Eq 3 adds theta_{i+1} where the rate theta_dot_{i+1} belongs; eq 4 is right."""
    rng = np.random.default_rng(RNG_SEED + 10)
    chain = arm_chain(robot, 0.33)
    bad = 0
    for _ in range(200):
        q, qd = rng.uniform(-np.pi, np.pi, 5), rng.normal(size=5)
        T, J = fk(chain, q), jacobian(chain, q)
        w, v = propagate(chain, q, qd)
        assert np.abs(T[:3, :3] @ w - J[3:] @ qd).max() < TOL
        assert np.abs(T[:3, :3] @ v - J[:3] @ qd).max() < TOL
        wp, _ = propagate(chain, q, qd, printed_eq3=True)
        bad += np.abs(T[:3, :3] @ wp - J[3:] @ qd).max() > WRONG
    assert bad == 200


def v5_printed(t, td, d3, corrected=False) -> np.ndarray:
    """^5v_5 of eq 17 (the elbow velocity in frame 5). ``corrected`` flips the sign of every
    term with cos theta_3, the erratum."""
    c2, c3, c4, c5 = (c(t[:, i]) for i in (1, 2, 3, 4))
    s2, s3, s4, s5 = (s(t[:, i]) for i in (1, 2, 3, 4))
    k = -1.0 if corrected else 1.0  # sign of the terms with c3
    td1, td2 = td[:, 0], td[:, 1]
    return np.stack([
        (k * d3 * c3 * s2 * s5 - d3 * c4 * c5 * s2 * s3) * td1
        + (k * c3 * c4 * c5 * d3 + s3 * s5 * d3) * td2,
        (k * d3 * c3 * c5 * s2 + d3 * c4 * s2 * s3 * s5) * td1
        + (c5 * s3 * d3 - k * s5 * c3 * c4 * d3) * td2,
        d3 * s2 * s3 * s4 * td1 - k * s4 * c3 * d3 * td2], -1)


def w5_printed(t, td, corrected=False) -> np.ndarray:
    """The vector of eq 21 (^5w_5). ``corrected`` flips s2 s3 td1 and c3 td2 in rows 1-2."""
    c2, c3, c4, c5 = (c(t[:, i]) for i in (1, 2, 3, 4))
    s2, s3, s4, s5 = (s(t[:, i]) for i in (1, 2, 3, 4))
    td1, td2, td3, td4, td5 = td.T
    k = -1.0 if corrected else 1.0
    return np.stack([
        c3 * c4 * c5 * s2 * td1 - s3 * c4 * c5 * td2 + c2 * c5 * s4 * td1 + c5 * s4 * td3
        + k * s2 * s3 * s5 * td1 + k * c3 * s5 * td2 - s5 * td4,
        -c3 * c4 * s2 * s5 * td1 + s3 * s5 * c4 * td2 - c2 * s4 * s5 * td1 - s4 * s5 * td3
        + k * c5 * s2 * s3 * td1 + k * c3 * c5 * td2 - c5 * td4,
        -s4 * c3 * s2 * td1 + s3 * s4 * td2 + c2 * c4 * td1 + c4 * td3 + td5], -1)


def _arm_velocity_samples(robot, seed):
    rng = np.random.default_rng(seed)
    d3 = rng.uniform(0.1, 0.8)
    chain = arm_chain(robot, d3)
    theta = rng.uniform(-np.pi, np.pi, (N, 5))
    td = rng.normal(size=(N, 5))
    q = theta - offsets(chain)
    T, J = fk(chain, q), jacobian(chain, q)  # tool = frame 5: its origin is the elbow
    v0 = np.einsum("nij,nj->ni", J[:, :3], td)
    w0 = np.einsum("nij,nj->ni", J[:, 3:], td)
    return d3, theta, td, T[:, :3, :3], v0, w0


def _frac_wrong(a, b):
    return np.mean(np.abs(a - b).max(axis=1) > WRONG)


def test_eq17_printed_elbow_velocity_signs_are_wrong(robot):
    d3, theta, td, R, v0, _ = _arm_velocity_samples(robot, RNG_SEED + 11)
    v5 = np.einsum("nji,nj->ni", R, v0)  # ^5v_5 = ^0R_5^T ^0v_5
    assert _frac_wrong(v5_printed(theta, td, d3), v5) > 0.999
    assert np.abs(v5_printed(theta, td, d3, corrected=True) - v5).max() < TOL


def test_eq20_printed_elbow_velocity_in_base_is_wrong(robot):
    """Eq 20 = ^0R_5 times eq 17's vector: wrong with it, right with the corrected one."""
    d3, theta, td, R, v0, _ = _arm_velocity_samples(robot, RNG_SEED + 12)
    R_printed = table2_printed(theta, d3)[0]  # eq 19/20 repeat Table II's (right) R
    assert np.abs(R_printed - R).max() < TOL
    printed = np.einsum("nij,nj->ni", R_printed, v5_printed(theta, td, d3))
    corrected = np.einsum("nij,nj->ni", R_printed, v5_printed(theta, td, d3, corrected=True))
    assert _frac_wrong(printed, v0) > 0.999
    assert np.abs(corrected - v0).max() < TOL


def test_eq21_printed_angular_velocity_rows_1_2_wrong_row_3_right(robot):
    _, theta, td, R, _, w0 = _arm_velocity_samples(robot, RNG_SEED + 13)
    w5 = np.einsum("nji,nj->ni", R, w0)
    printed = w5_printed(theta, td)
    assert np.abs(printed[:, 2] - w5[:, 2]).max() < TOL                    # row 3 right
    assert np.mean(np.abs(printed[:, 0] - w5[:, 0]) > WRONG) > 0.999      # row 1 wrong
    assert np.mean(np.abs(printed[:, 1] - w5[:, 1]) > WRONG) > 0.999      # row 2 wrong
    assert _frac_wrong(np.einsum("nij,nj->ni", R, printed), w0) > 0.999    # so is ^0w_5
    corrected = w5_printed(theta, td, corrected=True)
    assert np.abs(corrected - w5).max() < TOL
    assert np.abs(np.einsum("nij,nj->ni", R, corrected) - w0).max() < TOL


def test_arm_orientation_depends_on_theta_w2_plus_theta1_only(robot):
    """ERRATA structural fact: the w2 axis is parallel to arm joint 1, so the hand orientation
    depends on theta_w2 and theta_1 only through their sum (the shoulder point does not)."""
    chain = robot.chain("right")
    rng = np.random.default_rng(RNG_SEED + 14)
    q = rng.uniform(-np.pi, np.pi, (200, 7))
    shift = rng.uniform(-1, 1, 200)
    q2 = q.copy()
    q2[:, 1] += shift
    q2[:, 2] -= shift
    T1, T2 = fk(chain, q), fk(chain, q2)
    assert np.abs(T1[:, :3, :3] - T2[:, :3, :3]).max() < TOL
    assert np.abs(T1[:, :3, 3] - T2[:, :3, 3]).max() > 1e-3
