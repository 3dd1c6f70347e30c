"""Bad input to the light commands (issue 20): ambiguous CSVs, names that would break the URDF,
stdout that cannot be written, bad numbers on the command line. Each is one line, exit 2."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from armplan.errors import InputError
from armplan.io.tables import read_csv_columns, read_joint_csv
from armplan.model.robot import default_robot, load_robot
from armplan.model.urdf import robot_urdf
from armplan_cli.main import main

ROBOT = default_robot()
RIGHT = ROBOT.chain("right")


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _one_line_error(rc, err, command, *needles):
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"armplan {command}: error: "), err
    for n in needles:
        assert n in lines[0], err


# --------------------------------------------------------------------------- CSV ambiguity


def test_duplicate_columns_are_refused(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("x,y,z,x [m]\n0.4,-0.25,1.05,9\n")
    with pytest.raises(InputError, match=r"column 'x' appears twice \(columns 1 and 4\)"):
        read_csv_columns(f, ["x", "y", "z"])
    rc, _, err = _run(["ik", "--chain", "right", "--targets", str(f)])
    _one_line_error(rc, err, "ik", "t.csv:1: column 'x' appears twice")


def test_unit_suffixes_are_honoured(tmp_path):
    """x [mm] is millimetres, waist_w1 [deg] degrees; the same targets as in SI."""
    si, mm = tmp_path / "si.csv", tmp_path / "mm.csv"
    si.write_text("x,y,z\n0.4,-0.25,1.05\n")
    mm.write_text("x [mm],y [cm],z [m]\n400,-25,1.05\n")
    a, b = read_csv_columns(si, ["x", "y", "z"]), read_csv_columns(mm, ["x", "y", "z"])
    for k in "xyz":
        assert b[k] == pytest.approx(a[k], rel=1e-15)
    q = tmp_path / "q.csv"
    q.write_text(",".join(f"{j} [deg]" for j in RIGHT.joint_names) + "\n" +
                 ",".join(["90"] + ["0"] * 6) + "\n")
    assert read_joint_csv(q, RIGHT.joint_names)[0, 0] == pytest.approx(math.pi / 2, abs=1e-15)
    rc_si, out_si, _ = _run(["ik", "--chain", "right", "--targets", str(si)])
    rc_mm, out_mm, _ = _run(["ik", "--chain", "right", "--targets", str(mm)])
    assert rc_si == rc_mm == 0 and out_si == out_mm


def test_unknown_unit_suffixes_are_refused(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("x [in],y,z\n16,-0.25,1.05\n")
    rc, _, err = _run(["ik", "--chain", "right", "--targets", str(f)])
    _one_line_error(rc, err, "ik", "column 'x [in]': unit 'in'", "[mm]")
    q = tmp_path / "q.csv"
    q.write_text(",".join(f"{j} [grad]" for j in RIGHT.joint_names) + "\n" +
                 ",".join(["0"] * 7) + "\n")
    rc, _, err = _run(["fk", "--chain", "right", "--q-file", str(q)])
    _one_line_error(rc, err, "fk", "unit 'grad'", "[deg]")


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    f = tmp_path / "bom.csv"
    f.write_bytes(b"\xef\xbb\xbf" + ",".join(RIGHT.joint_names).encode() + b"\n" +
                  b"0,0,0,0,0,0,0\n")
    np.testing.assert_array_equal(read_joint_csv(f, RIGHT.joint_names), np.zeros((1, 7)))
    rc, out, err = _run(["fk", "--chain", "right", "--q-file", str(f)])
    assert rc == 0, err


# --------------------------------------------------------------------------- URDF names


def _robot_file(tmp_path: Path, old: str, new: str) -> Path:
    text = resources.files("armplan").joinpath("data/humanoid.yaml").read_text("utf-8")
    assert old in text
    f = tmp_path / "robot.yaml"
    f.write_text(text.replace(old, new, 1), encoding="utf-8")
    return f


@pytest.mark.parametrize("bad", ['hu<man', 'a&b', 'say "hi"', "it's", "x y", "1st"])
def test_names_that_break_xml_or_csv_are_refused_in_the_robot_file(tmp_path, bad):
    quoted = bad.replace('"', '\\"')
    f = _robot_file(tmp_path, "name: waist_w1", f'name: "{quoted}"')
    rc, out, err = _run(["robot", "urdf", "--robot", str(f)])
    _one_line_error(rc, err, "robot", "robot.yaml:", ".name: expected a name of letters")
    assert out == ""


def test_unicode_names_are_allowed_and_written_as_valid_xml(tmp_path):
    f = _robot_file(tmp_path, "name: humanoid", "name: humanoïde")
    rc, out, err = _run(["robot", "urdf", "--robot", str(f)])
    assert rc == 0, err
    assert ET.fromstring(out.encode()).get("name") == "humanoïde"


def test_urdf_escapes_names_of_a_robot_built_in_code():
    odd = 'a<b>&"c\''
    r = dataclasses.replace(ROBOT, name=odd)
    seg = r.segments[-1]
    r = dataclasses.replace(r, segments=tuple(
        s if s is not seg else dataclasses.replace(s, tool_name=odd + "_tool")
        for s in r.segments))
    root = ET.fromstring(robot_urdf(r))
    assert root.get("name") == odd
    assert odd + "_tool" in {link.get("name") for link in root.iter("link")}


# --------------------------------------------------------------------------- stdout, numbers


def test_a_full_disk_on_stdout_is_one_line():
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    for argv in (["schema"], ["robot", "show"]):
        with open("/dev/full", "w") as full:
            r = subprocess.run([sys.executable, "-m", "armplan_cli.main", *argv], stdout=full,
                               stderr=subprocess.PIPE, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        assert r.stderr.splitlines() == [f"armplan {argv[0]}: error: cannot write the output: "
                                         "No space left on device"]


@pytest.mark.parametrize("argv,needle", [
    (["bench", "fk", "--quick", "--seed", "-1"], "argument --seed: expected a seed from 0"),
    (["bench", "fk", "--seed", "x"], "argument --seed: 'x' is not a whole number"),
    (["simulate", "t.csv", "--omega", "nan"], "argument --omega: 'nan' is not a finite number"),
    (["simulate", "t.csv", "--dt", "inf"], "argument --dt: 'inf' is not a finite number"),
    (["simulate", "t.csv", "--seed", "-3"], "argument --seed: expected a seed from 0"),
    (["plot", "d", "--frames", "-5"], "argument --frames: expected a whole number of frames"),
])
def test_bad_numbers_on_the_command_line(argv, needle):
    rc, out, err = _run(argv)
    _one_line_error(rc, err, " ".join(argv[:1]), needle)


# --------------------------------------------------------------------------- IK and FK


@pytest.mark.parametrize("argv,needle", [
    (["--position", "1e300,0,1"], "--position: 1e+300 m is out of range"),
    (["--position", "0.4,-0.2,1", "--quat", "1e300,1e300,0,0"],
     "--quat: components up to 1e+300 are too large for a rotation"),
    (["--position", "0.4,-0.2,1", "--rpy", "1e300,0,0"], "--rpy: 1e+300 deg is out of range"),
])
def test_overflowing_ik_inputs_are_refused_naming_the_option(argv, needle):
    rc, out, err = _run(["ik", "--chain", "right", *argv])
    _one_line_error(rc, err, "ik", needle)
    assert out == ""


def test_overflowing_ik_targets_in_a_csv_are_refused(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("x,y,z,qw,qx,qy,qz\n0.4,-0.25,1.05,1,0,0,0\n0.4,-0.25,1.05,1e300,1e300,0,0\n")
    rc, _, err = _run(["ik", "--chain", "right", "--targets", str(f)])
    _one_line_error(rc, err, "ik", "data row 2: quaternion components too large")


def test_fk_warns_about_values_outside_the_limits(tmp_path):
    rc, out, err = _run(["fk", "--chain", "right", "--q", "1e300,0,0,0,0,0,0", "--json"])
    assert rc == 0
    assert err.splitlines() == ["armplan fk: warning: waist_w1 = 1e+300 rad is outside its "
                                "limits [-1.571, 1.571] rad; the pose is computed anyway"]
    assert json.loads(out)["within_limits"] is False
    rc, out, err = _run(["fk", "--chain", "right", "--q", "0,0,0,0,0,0,0"])
    assert rc == 0 and err == ""


def test_fk_q_file_json_is_streamed_and_exact(tmp_path):
    from armplan.model.kinematics import fk, quat_from_matrix
    from armplan_cli import cmd_fk

    Q = np.random.default_rng(2).uniform(RIGHT.lower, RIGHT.upper, (2 * cmd_fk.JSON_CHUNK + 7, 7))
    Q[3, 1] = 1.0  # waist_w2 past its 30 deg
    f = tmp_path / "q.csv"
    f.write_text(",".join(RIGHT.joint_names) + "\n" + "\n".join(
        ",".join(repr(float(v)) for v in q) for q in Q) + "\n")
    rc, out, err = _run(["fk", "--chain", "right", "--q-file", str(f), "--json"])
    assert rc == 0
    assert "1 of 10007 configurations have joints outside their limits (first: data row 4" in err
    doc = json.loads(out)
    T = fk(RIGHT, Q)
    assert len(doc) == Q.shape[0]
    np.testing.assert_array_equal(np.array([d["T"] for d in doc]), T)  # exact round trip
    np.testing.assert_array_equal(np.array([d["quaternion_wxyz"] for d in doc]),
                                  quat_from_matrix(T[:, :3, :3]))
    assert [d["within_limits"] for d in doc].count(False) == 1
