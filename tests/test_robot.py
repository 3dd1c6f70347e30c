"""The robot description: the bundled humanoid, its home pose and sizing, bad robot files, and
the command line over it (``robot show``, ``robot urdf``, ``fk``)."""

from __future__ import annotations

import csv
import io
import json
import math
import re
from importlib import resources

import numpy as np
import pinocchio as pin
import pytest

from armplan.model.dynamics import Dynamics
from armplan.errors import InputError, RobotModelError
from armplan.model.kinematics import fk, quat_from_matrix
from armplan.model.robot import dh_transform, load_robot
from armplan_cli.main import main

TOL = 1e-12
MIRROR = np.diag([1.0, -1.0, 1.0])  # the sagittal plane y = 0
# Joints that turn the other way on the left for the mirrored motion (humanoid.yaml)
MIRRORED_SIGNS = {"right_arm": [-1, 1, -1, 1, -1], "right": [-1, -1, -1, 1, -1, 1, -1]}
PAYLOAD_KG = 2.0



def P(robot, name: str) -> float:
    return robot.parameters[name][0]


# --------------------------------------------------------------------------- the humanoid

def test_chains_joints_and_order(robot):
    assert robot.nq == 12
    expect = {"waist": 2, "right_arm": 5, "left_arm": 5, "right": 7, "left": 7}
    assert {n: robot.chain(n).n for n in robot.chain_names} == expect
    right = robot.chain("right")
    assert right.joint_names == ["waist_w1", "waist_w2", "right_shoulder_a", "right_shoulder_b",
                                 "right_elbow_a", "right_elbow_b", "right_wrist_a"]
    assert [robot.joint_names[i] for i in right.joint_index] == right.joint_names
    assert right.tool_name == "right_hand" and robot.chain("left").tool_name == "left_hand"
    for attr in ("lower", "upper", "velocity", "acceleration", "jerk", "effort"):
        assert getattr(right, attr).shape == (7,)
    assert np.all(right.lower < 0) and np.all(right.upper >= 0)  # home lies inside the limits
    with pytest.raises(InputError, match="did you mean 'right'"):
        robot.chain("rigth")


def test_home_torso_upright_arms_hanging_at_fingertip_height(robot):
    """q = 0: shoulders level, straight above the waist joints; hands straight below the
    shoulders, fingertips (tool z) pointing down, at shoulder height - arm length."""
    z_shoulder = P(robot, "z_waist") + P(robot, "L_t")
    L_s = P(robot, "L_s")
    arm = P(robot, "d3") + P(robot, "L_f") + P(robot, "L_h")
    waist = fk(robot.chain("waist"), np.zeros(2))
    assert np.allclose(waist[:3, 3], [0.0, -L_s, z_shoulder], atol=TOL)
    for side, y in (("right", -L_s), ("left", L_s)):
        T = fk(robot.chain(side), np.zeros(7))
        assert np.allclose(T[:3, 3], [0.0, y, z_shoulder - arm], atol=TOL)
        assert np.allclose(T[:3, 2], [0, 0, -1], atol=TOL)  # fingertips point down
        # the arm alone sees the waist at zero: same pose
        assert np.abs(fk(robot.chain(f"{side}_arm"), np.zeros(5)) - T).max() < TOL
    # anthropometry: fingertip height (0.818 - 0.186 - 0.146 - 0.108) H = 0.378 H
    assert math.isclose(z_shoulder - arm, 0.378 * P(robot, "H"), abs_tol=1e-9)
    # elbows straight below the shoulders as well
    from armplan.model.kinematics import fk_frames
    _, p = fk_frames(robot.chain("right_arm"), np.zeros((1, 5)))
    assert np.allclose(p[0, 2], [0.0, -L_s, z_shoulder - P(robot, "d3")], atol=TOL)


def test_left_is_the_mirror_image_of_right(robot):
    rng = np.random.default_rng(1)
    for right, left in (("right_arm", "left_arm"), ("right", "left")):
        cr, cl = robot.chain(right), robot.chain(left)
        Q = rng.uniform(-np.pi, np.pi, (300, cr.n))
        Q[0] = 0.0
        S = np.array(MIRRORED_SIGNS[right])
        Tr, Tl = fk(cr, Q), fk(cl, Q * S)
        assert np.abs(Tl[:, :3, 3] - Tr[:, :3, 3] @ MIRROR).max() < TOL
        assert np.abs(Tl[:, :3, :3] - MIRROR @ Tr[:, :3, :3] @ MIRROR).max() < TOL
        # and the limits are mirrored with the joints
        lo = np.where(S < 0, -cr.upper, cr.lower)
        hi = np.where(S < 0, -cr.lower, cr.upper)
        assert np.allclose(cl.lower, lo) and np.allclose(cl.upper, hi)


def test_chain_base_is_the_waist_at_zero(robot):
    """A chain that leaves out the waist sees it at zero; its base is mount * waist(0)."""
    arm, full = robot.chain("right_arm"), robot.chain("right")
    base = robot.mount.copy()
    for seg in ("waist", "right_shoulder"):
        for row in robot.segment_by_name[seg].rows:
            base = base @ dh_transform(row, 0.0)
    assert np.abs(arm.base - base).max() < TOL
    assert np.abs(fk(robot.chain("waist"), np.zeros(2)) - base).max() < TOL
    rng = np.random.default_rng(2)
    Q = rng.uniform(-np.pi, np.pi, (100, 5))
    T_full = fk(full, np.column_stack([np.zeros((100, 2)), Q]))
    assert np.abs(fk(arm, Q) - T_full).max() < TOL


def test_sizing_follows_the_anthropometric_sources(robot):
    H, M = P(robot, "H"), P(robot, "M")
    assert (H, M) == (1.755, 85.0)
    for name, frac in (("d3", 0.186), ("L_f", 0.146), ("L_h", 0.108), ("L_s", 0.259 / 2),
                       ("L_t", 0.818 - 0.530), ("z_waist", 0.530)):
        assert math.isclose(P(robot, name), frac * H, abs_tol=5e-7), name
    right = {r.name: r for r in robot.chain("right").rows}
    seg = robot.segment_by_name["right_arm"]
    d3, L_f, L_h = P(robot, "d3"), P(robot, "L_f"), P(robot, "L_h")
    upper, fore, hand = right["right_elbow_a"].link, right["right_wrist_a"].link, seg.tool_link
    # (link, mass fraction, CoM from the proximal joint, gyration, length, CoM in link frame)
    for link, mf, cf, gf, L, com_z in (
            (upper, 0.028, 0.436, 0.322, d3, -(1 - 0.436) * d3),  # frame 3 sits at the elbow
            (fore, 0.016, 0.430, 0.303, L_f, 0.430 * L_f),         # frame 5 at the elbow
            (hand, 0.006, 0.506, 0.297, L_h, -(1 - 0.506) * L_h)):  # tool at the fingertips
        assert math.isclose(link.mass, mf * M, rel_tol=1e-9)
        assert math.isclose(link.com[2], com_z, abs_tol=1e-6)
        I = link.inertia_matrix
        assert math.isclose(I[0, 0], link.mass * (gf * L) ** 2, rel_tol=1e-3)
    assert math.isclose(seg.tool[2, 3], L_f + L_h, abs_tol=1e-9)


def test_housings_keep_the_mass_matrix_regular_where_axes_align(robot):
    """Arm joints 1 and 3 line up at sin theta2 = 0 (q2 = -90 deg); joints 3 and 5 at the
    straight elbow. With housings on the coincident joints M(q) stays well conditioned."""
    dyn = Dynamics.from_robot(robot)
    chain = robot.chain("right")
    for q in (np.zeros(7), np.array([0, 0, 0, -np.pi / 2, 0, 0, 0])):
        ev = np.linalg.eigvalsh(dyn.mass_matrix(chain, q))
        assert ev.min() > 1e-4, ev
    for row in robot.joint_rows:
        assert row.link is not None and row.link.mass > 0, row.name


def test_static_gravity_torque_with_payload_within_effort(robot):
    """Robot sizing: holding 2 kg in the hand against gravity needs less than the effort limit
    of every joint anywhere in the joint limits (sampled, plus the horizontal straight arm,
    the worst case of the shoulder and elbow)."""
    dyn = Dynamics.from_robot(robot, payload={"right_hand": PAYLOAD_KG})
    chain = robot.chain("right")
    rng = np.random.default_rng(3)
    Q = rng.uniform(chain.lower, chain.upper, (2000, 7))
    Q[0] = [0, 0, 0, -np.pi / 2, 0, 0, 0]     # arm straight forward, horizontal
    G = np.abs(np.array([dyn.gravity(chain, q) for q in Q]))
    assert np.all(G.max(axis=0) < chain.effort), G.max(axis=0)
    # the horizontal arm's shoulder torque by hand: sum of m g x over the arm's parts
    seg = robot.segment_by_name["right_arm"]
    rows = {r.name.removeprefix("right_"): r for r in seg.rows}
    d3 = P(robot, "d3")
    tool = seg.tool[2, 3]
    moment = (rows["elbow_a"].link.mass
              * (d3 + rows["elbow_a"].link.com[2]) + rows["elbow_b"].link.mass * d3
              + rows["wrist_a"].link.mass * (d3 + rows["wrist_a"].link.com[2])
              + seg.tool_link.mass * (d3 + tool + seg.tool_link.com[2])
              + PAYLOAD_KG * (d3 + tool))
    assert math.isclose(G[0, 3], 9.81 * moment, rel_tol=1e-9)
    assert G[:, 3].max() <= G[0, 3] * (1 + 1e-9)


# --------------------------------------------------------------------------- bad robot files

def bundled_text() -> str:
    return resources.files("armplan").joinpath("data/humanoid.yaml").read_text("utf-8")


def test_bundled_file_loads_by_path_like_by_name(tmp_path, robot):
    f = tmp_path / "copy.yaml"
    f.write_text(bundled_text(), "utf-8")
    r2 = load_robot(f)
    assert r2.joint_names == robot.joint_names
    q = np.random.default_rng(4).uniform(-1, 1, 7)
    assert np.abs(fk(r2.chain("right"), q) - fk(robot.chain("right"), q)).max() == 0.0


# (case, (old, new) replacement or regex, exception, key path, text on the reported line,
#  message fragment)
BAD = [
    ("missing key", ("        alpha_deg: -90.0\n        d: d3\n", "        alpha_deg: -90.0\n"),
     "segments[3].rows[2].d", "name: elbow_a", "missing required key"),
    ("not a number", ("upper_deg: 100.0, velocity: 3.5, acceleration: 20.0, jerk: 200.0, "
                      "effort: 20.0}", "upper_deg: 100.0, velocity: 3.5, acceleration: 20.0, "
                      "jerk: 200.0, effort: [20]}"),
     "segments[3].rows[2].limits.effort", "limits:", "expected a number"),
    ("boolean", ("  M:    {value: 85.0,", "  M:    {value: true,"),
     "parameters.M.value", "M:", "expected a number"),
    ("unknown parameter", ("name: right_s, a: L_t,", "name: right_s, a: L_tt,"), "segments[1].rows[0].a", "name: right_s",
     "unknown parameter 'L_tt' (did you mean 'L_t'?)"),
    ("unknown key", ("        d: d3\n", "        d: d3\n        dd: 0.1\n"),
     "segments[3].rows[2].dd", "dd: 0.1", "unknown key"),
    ("missing parent", ("parent: right_shoulder", "parent: right_shouldr"),
     "segments[3].parent", "parent: right_shouldr", "parent segment 'right_shouldr'"),
    ("massless link", (r"mass: 0\.5(, com: \[0\.0, 0\.0, 0\.0\], inertia: \[0\.0005, 0\.0005, "
                       r"0\.0005, 0\.0, 0\.0, 0\.0\],\n\s+source: \"shoulder housing between "
                       r"coincident joints 1 and 2)", r"mass: 0.0\1"),
     "segments[3].rows[0].link", "link: {mass: 0.0", "without mass"),
    ("lower >= upper", ("lower_deg: -100.0, upper_deg: 100.0", "lower_deg: 100.0, upper_deg: "
                        "100.0"), "segments[3].rows[2].limits", "limits:", "must be below"),
    ("chain not connected", ("right:     [waist, right_shoulder, right_arm]",
                             "right:     [waist, right_arm]"),
     "chains.right[1]", "right:", "not a child of 'waist'"),
    ("chain unknown segment", ("left_arm:  [left_arm]", "left_arm:  [left_armm]"),
     "chains.left_arm[0]", "left_arm:", "unknown segment 'left_armm'"),
    ("bad joint type", ("joint: revolute\n        limits: {lower_deg: -145.0",
                        "joint: prismatic\n        limits: {lower_deg: -145.0"),
     "segments[3].rows[3].joint", "joint: prismatic", "expected 'revolute' or 'fixed'"),
    ("negative velocity limit", ("velocity: 4.0,", "velocity: -4.0,"),
     "segments[3].rows[4].limits.velocity", "limits:", "positive"),
    ("duplicate segment", ("  - name: left_shoulder\n", "  - name: right_shoulder\n"),
     "segments[2].name", "name: right_shoulder", "duplicate segment name"),
    ("parent not a name", ("parent: right_shoulder", "parent: [right_shoulder]"),
     "segments[3].parent", "parent: [right_shoulder]", "expected a segment name"),
    ("chain item not a name", ("left_arm:  [left_arm]", "left_arm:  [{x: 1}]"),
     "chains.left_arm[0]", "left_arm:", "expected a segment name, got dict"),
    ("mirror unknown row", ("mirror_limits: [shoulder_a, elbow_a, wrist_a]",
                            "mirror_limits: [shoulder_a, elbow_aa, wrist_a]"),
     "segments[4].mirror_limits[1]", "mirror_limits:", "no row named 'elbow_aa'"),
    ("invalid inertia", ("inertia: [0.0081976, 0.0081976, 0.000833,",
                         "inertia: [0.0081976, 0.0081976, 0.5,"),
     "segments[3].rows[4].link.inertia", "inertia", "not physically valid"),
]


def _mutate(text: str, change) -> str:
    old, new = change
    if old in text:
        assert text.count(old) == 1, old
        return text.replace(old, new)
    out, n = re.subn(old, new, text)
    assert n == 1, old
    return out


@pytest.mark.parametrize("case,change,path,line_text,message", BAD, ids=[b[0] for b in BAD])
def test_bad_robot_file_names_file_line_and_key(tmp_path, capsys, case, change, path,
                                                line_text, message):
    f = tmp_path / "bad.yaml"
    f.write_text(_mutate(bundled_text(), change), "utf-8")
    with pytest.raises(RobotModelError) as ei:
        load_robot(f)
    err = ei.value
    assert err.source == str(f)
    assert err.path == path
    assert message in err.message
    assert err.line is not None
    assert line_text in f.read_text("utf-8").splitlines()[err.line - 1], (err.line, str(err))
    assert str(err).startswith(f"{f}:{err.line} {path}: ")
    # the command line: exit 2, one line on stderr, no traceback
    capsys.readouterr()
    assert main(["robot", "show", "--robot", str(f)]) == 2
    out, errtxt = capsys.readouterr()
    assert out == ""
    assert errtxt.count("\n") == 1 and "Traceback" not in errtxt
    assert errtxt.startswith("armplan robot: error: ") and path in errtxt and str(f) in errtxt


def test_non_utf8_and_syntax_errors_and_missing_file(tmp_path, capsys):
    f = tmp_path / "latin1.yaml"
    f.write_bytes(bundled_text().replace("Sizing: adult UK male", "Sizing: adult UK m\xe4le")
                  .encode("latin-1"))
    with pytest.raises(InputError, match="not valid UTF-8") as ei:
        load_robot(f)
    bad_line = 1 + next(i for i, s in enumerate(bundled_text().splitlines()) if "Sizing:" in s)
    assert ei.value.source == str(f) and ei.value.line == bad_line
    g = tmp_path / "syntax.yaml"
    g.write_text(bundled_text().replace("name: humanoid\n", "name: [humanoid\n"), "utf-8")
    with pytest.raises(InputError, match="YAML syntax error") as ei:
        load_robot(g)
    assert ei.value.line is not None
    h = tmp_path / "list.yaml"
    h.write_text("- 1\n- 2\n", "utf-8")
    with pytest.raises(RobotModelError, match="must be a mapping"):
        load_robot(h)
    d = tmp_path / "dup.yaml"
    d.write_text(bundled_text().replace("name: humanoid\n", "name: humanoid\nname: other\n"),
                 "utf-8")
    with pytest.raises(InputError):
        load_robot(d)
    with pytest.raises(InputError, match="unknown robot"):
        load_robot(tmp_path / "nope.yaml")
    for bad in (f, g, h, d, tmp_path / "nope.yaml"):
        capsys.readouterr()
        assert main(["robot", "show", "--robot", str(bad)]) == 2
        _, e = capsys.readouterr()
        assert e.count("\n") == 1 and "Traceback" not in e, e


# --------------------------------------------------------------------------- robot show / urdf

def run_cli(capsys, argv) -> tuple[int, str, str]:
    capsys.readouterr()
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_robot_show_tables(capsys):
    rc, out, err = run_cli(capsys, ["robot", "show"])
    assert rc == 0 and err == ""
    for text in ("waist_w2", "q+90", "90 fixed", "-90 fixed", "right_hand", "effort",
                 "chains: waist (2), right_arm (5), left_arm (5), right (7), left (7)"):
        assert text in out, text


def test_robot_show_json_schema(capsys, robot):
    rc, out, _ = run_cli(capsys, ["robot", "show", "--json"])
    assert rc == 0
    doc = json.loads(out)
    assert set(doc["chains"]) == {"waist", "right_arm", "left_arm", "right", "left"}
    for name, cj in doc["chains"].items():
        chain = robot.chain(name)
        assert cj["joints"] == chain.joint_names
        assert np.abs(np.array(cj["base"]) - chain.base).max() < 1e-15
        assert np.array(cj["tool"]).shape == (4, 4)
        assert np.abs(np.array(cj["tool"]) - chain.tool).max() < 1e-15
        assert [r["name"] for r in cj["rows"]] == [r.name for r in chain.rows]
        for rj, row in zip(cj["rows"], chain.rows):
            assert set(rj) >= {"name", "a", "alpha", "d", "theta", "joint"}
            assert (rj["a"], rj["alpha"], rj["d"], rj["theta"], rj["joint"]) == \
                (row.a, row.alpha, row.d, row.theta, row.joint)  # radians and metres
        assert list(cj["limits"]) == chain.joint_names
        for jn, lim in cj["limits"].items():
            assert set(lim) == {"lower", "upper", "velocity", "acceleration", "jerk", "effort"}
            assert lim["lower"] < lim["upper"]
    # the JSON alone is enough to redo the FK: base * rows(q) * tool
    cj = doc["chains"]["right"]
    q = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7])
    T = np.array(cj["base"])
    it = iter(q)
    for rj in cj["rows"]:
        th = rj["theta"] + (next(it) if rj["joint"] else 0.0)
        ca, sa, ct, st = math.cos(rj["alpha"]), math.sin(rj["alpha"]), math.cos(th), math.sin(th)
        T = T @ np.array([[ct, -st, 0, rj["a"]], [st * ca, ct * ca, -sa, -sa * rj["d"]],
                          [st * sa, ct * sa, ca, ca * rj["d"]], [0, 0, 0, 1]])
    T = T @ np.array(cj["tool"])
    assert np.abs(T - fk(robot.chain("right"), q)).max() < TOL


def test_robot_urdf_file_and_stdout(tmp_path, capsys, robot):
    f = tmp_path / "h.urdf"
    rc, out, _ = run_cli(capsys, ["robot", "urdf", "-o", str(f)])
    assert rc == 0 and out == ""
    text = f.read_text("utf-8")
    rc, out, _ = run_cli(capsys, ["robot", "urdf"])
    assert rc == 0 and out == text
    model = pin.buildModelFromXML(text)
    assert model.nq == 12
    # Pinocchio orders joints its own way (depth first, children sorted); Dynamics.q_index maps
    assert sorted(model.names[i] for i in range(1, model.njoints)) == sorted(robot.joint_names)
    # every link has an explicit inertial block (PyBullet gives a missing one 1 kg)
    assert text.count("<link ") == text.count("<inertial>")
    # the numbers carry 17 significant digits
    assert "0.32643" in text and re.search(r"1\.5707963267948966", text)
    rc, _, err = run_cli(capsys, ["robot", "urdf", "--robot", str(tmp_path / "none.yaml")])
    assert rc == 2 and "unknown robot" in err


# --------------------------------------------------------------------------- fk

def test_fk_single_text_and_json(capsys, robot):
    q = [-0.5, 0.1, -0.3, -0.6, 0.2, -1.0, 0.4]  # leading minus: must not look like an option
    T = fk(robot.chain("right"), np.array(q))
    arg = ",".join(map(str, q))
    rc, out, err = run_cli(capsys, ["fk", "--chain", "right", "--q", arg, "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["chain"] == "right" and np.allclose(doc["q"], q)
    assert np.abs(np.array(doc["T"]) - T).max() < 1e-15
    assert np.abs(np.array(doc["position"]) - T[:3, 3]).max() < 1e-15
    assert np.abs(np.array(doc["quaternion_wxyz"]) - quat_from_matrix(T[:3, :3])).max() < 1e-15
    rc, out, _ = run_cli(capsys, ["fk", "--chain", "right", "--q", arg])
    assert rc == 0
    assert f"{T[0, 3]:.6f}, {T[1, 3]:.6f}, {T[2, 3]:.6f}" in out
    rc, out, _ = run_cli(capsys, ["fk", "--chain", "right_arm", "--q=0,0,0,0,0"])
    assert rc == 0 and "right_hand" in out


def _write_csv(path, header, rows):
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def test_fk_q_file_csv_and_json(tmp_path, capsys, robot):
    chain = robot.chain("left")
    Q = np.random.default_rng(5).uniform(chain.lower, chain.upper, (6, 7))
    f = tmp_path / "q.csv"
    # columns in another order than the chain's: matched by name
    header = chain.joint_names[::-1]
    _write_csv(f, header, Q[:, ::-1].tolist())
    T = fk(chain, Q)
    rc, out, err = run_cli(capsys, ["fk", "--chain", "left", "--q-file", str(f)])
    assert rc == 0, err
    rows = list(csv.reader(io.StringIO(out)))
    assert rows[0] == ["x", "y", "z", "qw", "qx", "qy", "qz"]
    got = np.array(rows[1:], dtype=float)
    assert got.shape == (6, 7)
    assert np.abs(got[:, :3] - T[:, :3, 3]).max() < 1e-11
    assert np.abs(got[:, 3:] - quat_from_matrix(T[:, :3, :3])).max() < 1e-11
    rc, out, _ = run_cli(capsys, ["fk", "--chain", "left", "--q-file", str(f), "--json"])
    assert rc == 0
    doc = json.loads(out)
    assert isinstance(doc, list) and len(doc) == 6
    for d, t in zip(doc, T):  # input order
        assert np.abs(np.array(d["T"]) - t).max() < 1e-15
        assert set(d) >= {"T", "position", "quaternion_wxyz"}


@pytest.mark.parametrize("argv,fragment", [
    (["fk", "--chain", "right", "--q", "0,0,0"], "has 7 joints"),
    (["fk", "--chain", "right", "--q", "0,0,0,0,0,0,0,0"], "got 8 values"),
    (["fk", "--chain", "right", "--q", "0,0,x,0,0,0,0"], "'x' is not a number"),
    (["fk", "--chain", "right", "--q", "0,0,nan,0,0,0,0"], "not a finite number"),
    (["fk", "--chain", "rigth", "--q", "0,0,0,0,0,0,0"], "did you mean 'right'"),
    (["fk", "--chain", "right"], "one of the arguments"),
])
def test_fk_rejects_bad_q(capsys, argv, fragment):
    rc, out, err = run_cli(capsys, argv)
    assert rc == 2
    assert fragment in err and "Traceback" not in err
    assert out == ""


def test_fk_q_file_errors(tmp_path, capsys, robot):
    names = robot.chain("right").joint_names
    cases = {
        "missing_column.csv": (names[:-1], [[0.0] * 6], "missing column(s) right_wrist_a"),
        "non_number.csv": (names, [[0.0] * 7, [0, 0, 0, "abc", 0, 0, 0]], "'abc' is not a number"),
        "short_row.csv": (names, [[0.0] * 6], "expected 7 fields, got 6"),
        "empty.csv": (names, [], "no data rows"),
    }
    for fname, (header, rows, fragment) in cases.items():
        f = tmp_path / fname
        _write_csv(f, header, rows)
        rc, out, err = run_cli(capsys, ["fk", "--chain", "right", "--q-file", str(f)])
        assert rc == 2, fname
        assert fragment in err and str(f) in err and err.count("\n") == 1, err
    rc, _, err = run_cli(capsys, ["fk", "--chain", "right", "--q-file", str(tmp_path / "x.csv")])
    assert rc == 2 and "file not found" in err


def test_nonzero_waist_offset_and_other_sizes_agree_with_pinocchio(tmp_path):
    """humanoid.yaml promises L_w != 0 works: a resized robot file still gives numpy, CasADi
    and Pinocchio FK that agree (URDF origins from rows with alpha, theta = +-90 deg)."""
    from armplan.model.kinematics import fk_casadi_function

    text = (bundled_text().replace("L_w:  {value: 0.0,", "L_w:  {value: 0.07,")
            .replace("d3:   {value: 0.32643,", "d3:   {value: 0.41,"))
    f = tmp_path / "resized.yaml"
    f.write_text(text, "utf-8")
    robot = load_robot(f)
    assert robot.parameters["L_w"][0] == 0.07
    dyn = Dynamics.from_robot(robot)
    rng = np.random.default_rng(6)
    for name in robot.chain_names:
        chain = robot.chain(name)
        Q = rng.uniform(-np.pi, np.pi, (100, chain.n))
        T = fk(chain, Q)
        f_ca = fk_casadi_function(chain)
        for q, t in zip(Q, T):
            assert np.abs(dyn.frame_pose(chain, q) - t).max() < TOL
            assert np.abs(np.array(f_ca(q)) - t).max() < TOL
    # the waist offset moves the torso sideways (x of frame 0 is the robot's left)
    shoulder = fk(robot.chain("waist"), np.zeros(2))[:3, 3]
    assert np.allclose(shoulder, [0.0, 0.07 - P(robot, "L_s"), 0.93015 + 0.50544], atol=TOL)


def test_urdf_rpy_round_trip_including_gimbal_lock():
    from armplan.model.robot import rpy_matrix
    from armplan.model.urdf import matrix_to_rpy

    rng = np.random.default_rng(7)
    angles = list(rng.uniform(-np.pi, np.pi, (200, 3)))
    angles += [(r, s * np.pi / 2, y) for r, y in rng.uniform(-np.pi, np.pi, (20, 2))
               for s in (-1, 1)]
    for rpy in angles:
        R = rpy_matrix(*rpy)
        assert np.abs(rpy_matrix(*matrix_to_rpy(R)) - R).max() < 1e-15


def test_bundled_robot_yaml_cache(tmp_path, monkeypatch):
    """The bundled robot's parse is cached by content under $XDG_CACHE_HOME/armplan: the second
    load reads the entry and gives the same robot; a changed text is a miss, a corrupt or
    unwritable entry is ignored."""
    from armplan.io import doccache
    from armplan.io.yamlio import load_yaml_text
    from armplan.model.robot import load_robot

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    r1 = load_robot()
    entries = list((tmp_path / "armplan").glob("yaml-*.json"))
    assert len(entries) == 1
    parsed = []
    monkeypatch.setattr(doccache, "load_yaml_text",
                        lambda *a: parsed.append(1) or load_yaml_text(*a))
    r2 = load_robot()
    assert not parsed  # read from the entry
    assert r2.joint_names == r1.joint_names
    from importlib import resources
    text = resources.files("armplan").joinpath("data/humanoid.yaml").read_text("utf-8")
    d1, l1 = load_yaml_text(text, "<bundled humanoid>")
    d2, l2 = doccache.load_yaml_cached(text, "<bundled humanoid>")
    assert d2 == d1 and l2.lines == l1.lines  # the entry is the parse, exactly
    doc, lines = doccache.load_yaml_cached("a: 1\nb: [2, 3]\n", "<t>")
    assert doc == {"a": 1, "b": [2, 3]} and lines.line("b[1]") == 2
    assert doccache.load_yaml_cached("a: 1\nb: [2, 3]\n", "<t>") == (doc, lines)
    entries[0].write_text("{not json", encoding="utf-8")  # corrupt: parsed again
    assert load_robot().joint_names == r1.joint_names and parsed
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "file"))
    (tmp_path / "file").write_text("x")  # cache folder cannot be made: still loads
    assert load_robot().joint_names == r1.joint_names
