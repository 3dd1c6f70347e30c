"""Problem files: schema, SI conversion, semantic checks, the malformed-input corpus, the
example problems, ``armplan validate`` / ``armplan schema``, and property tests.

The corpus (tests/corpus/cases.yaml) pins the exact one-line error of every case.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ruamel.yaml import YAML

from armplan.errors import ArmplanError, InputError, UnreachableError
from armplan.model.kinematics import fk
from armplan.problem.build import load_problem, parse_problem
from armplan.problem.messages import key_path
from armplan.problem.reference import reference_markdown
from armplan.problem.schema import ProblemFile, problem_json_schema
from armplan.model.robot import default_robot
from armplan.io.tables import read_csv_columns
from armplan.io.trajcsv import check_trajectory_csv, trajectory_columns
from armplan.io.yamlio import load_yaml_text
from armplan_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "corpus"
PROBLEMS = ROOT / "problems"
CSV_JOINTS = ["right_elbow_a", "right_elbow_b"]
HUGE_BYTES = 5_000_066
"""Size of the generated over-limit file (the limit is 131 072 bytes)."""
ANGLE_TOL = 1e-12  # rad: deg -> rad conversion is exact up to rounding
GEOM_TOL = 1e-9  # m: arc geometry


def _cases() -> list[dict]:
    doc, _ = load_yaml_text((CORPUS / "cases.yaml").read_text(encoding="utf-8"), "cases.yaml")
    return doc["cases"]


CASES = _cases()


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _tree(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def _problem(text: str, tmp_path: Path, name: str = "p.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# --------------------------------------------------------------------------- corpus


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory) -> Path:
    """A copy of the corpus (so a stray write could never touch the repository), plus the
    generated huge file."""
    d = tmp_path_factory.mktemp("corpus")
    for f in CORPUS.iterdir():
        shutil.copy(f, d / f.name)
    head = b"name: huge\nwaypoints:\n  - position: [0.40, -0.25, 1.05]\n"
    (d / "huge.yaml").write_bytes(head + b"#" * (HUGE_BYTES - len(head) - 1) + b"\n")
    return d


def test_corpus_size():
    assert len(CASES) >= 30
    problems = [c for c in CASES if c["kind"] == "problem"]
    csvs = [c for c in CASES if c["kind"] == "trajectory_csv"]
    assert len(problems) >= 30 and len(csvs) >= 5
    print(f"corpus: {len(CASES)} cases ({len(problems)} problem files, {len(csvs)} CSVs)")


@pytest.mark.parametrize("case", [c for c in CASES if c["kind"] == "problem"],
                         ids=lambda c: c["file"])
def test_corpus_problem(case, corpus_dir, monkeypatch, capsys):
    monkeypatch.chdir(corpus_dir)
    before = _tree(corpus_dir)
    rc = main(["validate", case["file"]])
    out, err = capsys.readouterr()
    assert rc == case["exit"], err
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0] == f"armplan validate: error: {case['error']}"
    assert _tree(corpus_dir) == before  # no output folder, nothing written


@pytest.mark.parametrize("case", [c for c in CASES if c["kind"] == "trajectory_csv"],
                         ids=lambda c: c["file"])
def test_corpus_trajectory_csv(case, corpus_dir, monkeypatch):
    monkeypatch.chdir(corpus_dir)
    with pytest.raises(InputError) as info:
        check_trajectory_csv(case["file"], CSV_JOINTS)
    assert info.value.exit_code == case["exit"]
    assert str(info.value) == case["error"]
    assert "\n" not in str(info.value)


def test_corpus_messages_name_file_and_line():
    for c in CASES:
        if c["file"] in ("missing_file.yaml", "huge.yaml", "traj_empty.csv",
                         "traj_header_only.csv", "traj_single_row.csv"):
            continue  # no line to name: the file is missing, too big or has no data
        assert c["error"].split(" ")[0].split(":")[1].isdigit(), c["error"]


def test_validate_json_on_error(corpus_dir, monkeypatch):
    monkeypatch.chdir(corpus_dir)
    rc, out, err = _run(["validate", "position_two_numbers.yaml", "--json"])
    assert rc == 2
    info = json.loads(out)
    assert info["ok"] is False and info["line"] == 5
    assert info["path"] == "waypoints[1].position"
    assert len(err.splitlines()) == 1


# --------------------------------------------------------------------------- examples


EXAMPLES = sorted(p.name for p in PROBLEMS.glob("*.yaml"))


def test_examples_present():
    want = {"reach", "wave", "circle", "pick_place", "heavy_payload", "both_arms",
            "fail_unreachable", "fail_torque"}
    assert want <= {Path(n).stem for n in EXAMPLES}


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_validates(name):
    rc, out, err = _run(["validate", str(PROBLEMS / name)])
    if name == "fail_unreachable.yaml":
        assert rc == 1
        assert "waypoints[1].position" in err and "out of reach" in err
        assert len(err.splitlines()) == 1
    elif name == "fail_collision.yaml":  # a waypoint inside an obstacle
        assert rc == 1
        assert "fail_collision.yaml:11 waypoints[1]" in err and "obstacle 'box'" in err
        assert len(err.splitlines()) == 1
    else:
        assert rc == 0, err
        assert "ok" in out and err == ""


def test_validate_json_summary():
    rc, out, _ = _run(["validate", str(PROBLEMS / "both_arms.yaml"), "--json"])
    info = json.loads(out)
    assert rc == 0 and info["ok"] and info["chain"] == "both"
    assert info["waypoints"] == {"right": 2, "left": 2}
    assert len(info["joints"]) == 12


def test_examples_use_sensible_geometry():
    p = load_problem(PROBLEMS / "circle.yaml")
    arc = p.waypoints[1].arc
    assert arc is not None and arc.angle == pytest.approx(2 * math.pi)
    assert arc.radius == pytest.approx(0.10, abs=GEOM_TOL)
    assert np.allclose(p.waypoints[1].position, p.waypoints[0].position, atol=GEOM_TOL)
    pp = load_problem(PROBLEMS / "pick_place.yaml")
    assert pp.chain == "right" and all(w.rotation is not None for w in pp.waypoints)
    hp = load_problem(PROBLEMS / "heavy_payload.yaml")
    assert hp.payload == {"right_hand": 2.0} and hp.limits.torque_scale == 0.7


def test_names_of_any_script_still_path_safe(tmp_path):
    body = "waypoints:\n  - position: [0.4, -0.25, 1.05]\n"
    for name in ("reach_über", "手の動き", "café.v2", "ü" * 64):
        assert load_problem(_problem(f'name: "{name}"\n' + body, tmp_path)).name == name
    for bad in ("../x", "a/b", "a\\\\b", ".hidden", "_x", "a b", "ü" * 65, "a:b"):
        with pytest.raises(InputError, match="expected a name of letters"):
            load_problem(_problem(f'name: "{bad}"\n' + body, tmp_path))
    # 64 letters of 4 bytes each: a folder name too long for ext4 (255 bytes)
    with pytest.raises(InputError, match="at most 255 bytes"):
        load_problem(_problem(f'name: "{chr(0x1D400) * 64}"\n' + body, tmp_path))
    # the default name, from the file name, keeps its letters
    assert load_problem(_problem(body, tmp_path, "Bewegung über.yaml")).name == "Bewegung_über"


# --------------------------------------------------------------------------- conversion


def test_defaults_and_si_units(tmp_path):
    p = load_problem(_problem("waypoints:\n  - position: [0.4, -0.25, 1.05]\n", tmp_path,
                              "minimal.yaml"))
    assert p.name == "minimal" and p.chain == "right" and p.robot.name == "humanoid"
    assert p.joint_names == tuple(default_robot().chain("right").joint_names)
    assert p.start == {n: 0.0 for n in p.joint_names}
    w = p.waypoints[0]
    assert w.segment == "line" and w.rotation is None and w.arc is None
    assert w.tolerance.position == 0.001
    assert w.tolerance.orientation == pytest.approx(math.radians(0.5), abs=ANGLE_TOL)
    assert w.line == 2 and w.path == "waypoints[0]" and w.where.endswith("minimal.yaml:2 "
                                                                         "waypoints[0]")
    assert p.timing.method == "casadi" and not p.timing.named and p.output.sample_period == 0.001
    assert p.tolerances.max_hand_error == pytest.approx(0.010)
    assert p.path.max_joint_step == pytest.approx(math.radians(2.0), abs=ANGLE_TOL)
    assert p.controller.kp == 400.0 and p.controller.kv == 40.0
    assert p.simulation.enabled and p.simulation.mismatch.payload == 0.0
    assert p.seed == 0


def test_start_in_degrees_becomes_radians(tmp_path):
    p = load_problem(_problem("start: {right_elbow_b: -30, waist_w1: 10}\n"
                              "waypoints:\n  - position: [0.4, -0.25, 1.05]\n", tmp_path))
    assert p.start["right_elbow_b"] == pytest.approx(math.radians(-30), abs=ANGLE_TOL)
    q = p.start_q("right")
    assert q.shape == (7,) and q[0] == pytest.approx(math.radians(10), abs=ANGLE_TOL)


def test_orientations_become_rotation_matrices(tmp_path):
    text = ("chain: right\nwaypoints:\n"
            "  - position: [0.4, -0.25, 1.05]\n    orientation: {rpy_deg: [10, 20, 30]}\n"
            "  - position: [0.4, -0.20, 1.05]\n"
            "    orientation: {quat: [0.7071068, 0, 0.7071068, 0]}\n")
    p = load_problem(_problem(text, tmp_path))
    r, pi, y = np.radians([10, 20, 30])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    Ry = np.array([[math.cos(pi), 0, math.sin(pi)], [0, 1, 0], [-math.sin(pi), 0, math.cos(pi)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    assert np.allclose(p.waypoints[0].rotation, Rz @ Ry @ Rx, atol=1e-12)
    R = p.waypoints[1].rotation  # 90 deg about y: x -> -z
    assert np.allclose(R @ [1, 0, 0], [0, 0, -1], atol=1e-6)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_via_arc_becomes_center_normal_angle(tmp_path):
    text = ("waypoints:\n  - position: [0.40, -0.15, 1.25]\n"
            "  - segment: arc\n    via: [0.40, -0.25, 1.15]\n    position: [0.40, -0.15, 1.05]\n")
    p = load_problem(_problem(text, tmp_path))
    arc = p.waypoints[1].arc
    assert np.allclose(arc.center, [0.40, -0.15, 1.15], atol=GEOM_TOL)
    assert arc.radius == pytest.approx(0.10, abs=GEOM_TOL)
    assert arc.angle == pytest.approx(math.pi, abs=1e-9)
    assert np.allclose(arc.point(0.5), [0.40, -0.25, 1.15], atol=GEOM_TOL)
    assert np.allclose(arc.point(1.0), [0.40, -0.15, 1.05], atol=GEOM_TOL)


def test_center_arc_end_is_computed(tmp_path):
    text = ("waypoints:\n  - position: [0.40, -0.15, 1.25]\n"
            "  - {segment: arc, center: [0.40, -0.15, 1.15], normal: [1, 0, 0], angle_deg: 90}\n")
    p = load_problem(_problem(text, tmp_path))
    assert np.allclose(p.waypoints[1].position, [0.40, -0.25, 1.15], atol=GEOM_TOL)


def test_limits_scales_and_overrides(tmp_path):
    text = ("waypoints:\n  - position: [0.4, -0.25, 1.05]\n"
            "limits:\n  velocity_scale: 0.5\n  torque_scale: 0.2\n"
            "  joints:\n    right_elbow_a: {velocity: 1.0, lower: -1.0}\n")
    p = load_problem(_problem(text, tmp_path))
    chain = default_robot().chain("right")
    L = p.chain_limits("right")
    i = chain.joint_names.index("right_elbow_a")
    assert L.velocity[i] == 1.0 and L.lower[i] == -1.0  # overrides are absolute
    j = chain.joint_names.index("right_elbow_b")
    assert L.velocity[j] == pytest.approx(0.5 * chain.velocity[j])
    assert np.allclose(L.effort, 0.2 * chain.effort)


def test_both_hands(tmp_path):
    p = load_problem(PROBLEMS / "both_arms.yaml")
    assert p.both_hands and [t.chain for t in p.targets] == ["right", "left"]
    assert len(p.joint_names) == 12
    assert p.targets[1].waypoints[0].path == "waypoints.left[0]"
    with pytest.raises(ValueError):
        _ = p.waypoints


def test_both_hands_one_hand_may_hold_still(tmp_path):
    text = ("hands: both\nwaypoints:\n  right:\n    - position: [0.35, -0.25, 1.05]\n"
            "    - position: [0.38, -0.10, 1.20]\n  left:\n    - position: [0.35, 0.25, 1.05]\n"
            "    - position: [0.35, 0.25, 1.05]\n")
    p = load_problem(_problem(text, tmp_path))
    assert len(p.targets[1].waypoints) == 2


def test_controller_gains_from_natural_frequency(tmp_path):
    text = ("waypoints:\n  - position: [0.4, -0.25, 1.05]\n"
            "controller: {natural_frequency: 10, damping_ratio: 0.7}\n")
    c = load_problem(_problem(text, tmp_path)).controller
    assert c.kp == pytest.approx(100.0) and c.kv == pytest.approx(14.0)


def test_robot_file_relative_to_problem(tmp_path):
    shutil.copy(ROOT / "armplan" / "data" / "humanoid.yaml", tmp_path / "my_robot.yaml")
    sub = tmp_path / "probs"
    sub.mkdir()
    p = load_problem(_problem("robot: ../my_robot.yaml\nwaypoints:\n"
                              "  - position: [0.4, -0.25, 1.05]\n", sub))
    assert p.robot.name == "humanoid" and p.robot_spec == "../my_robot.yaml"


def test_reach_bound_never_refuses_a_reachable_point():
    """FK points of random configurations (inside the limits) always pass the reach check."""
    rng = np.random.default_rng(7)
    robot = default_robot()
    for name in ("right", "right_arm", "left", "left_arm", "waist"):
        chain = robot.chain(name)
        Q = rng.uniform(chain.lower, chain.upper, size=(60, chain.n))
        for q in Q:
            x = fk(chain, q)[:3, 3]
            parse_problem({"chain": name, "waypoints": [{"position": x.tolist()}]}, None, "<t>")


def test_name_is_checked_as_the_published_pattern():
    """The model checks NAME_CHARS and at most NAME_MAX_CHARS characters; the JSON Schema
    publishes NAME_PATTERN: the same names, Rust's regex semantics (marks, Unicode letters and
    digits, no trailing newline)."""
    from pydantic_core import SchemaValidator, ValidationError, core_schema

    from armplan.problem.schema import NAME_PATTERN

    published = SchemaValidator(core_schema.str_schema(pattern=NAME_PATTERN))
    names = ["reach", "reach_\u00fcber", "u\u0308ber", "\u0308x", "\u0663abc", "\u2167x",
             "x\u203fy", "a" * 63, "a" * 64, "a" * 65, "\u00e9" * 64, "\u00e9" * 65, "_x",
             "-x", ".x", "../x", "a/b", "reach\n", "a b", "", "x\u200dy", "\u4f8b\u984c"]
    for n in names:
        try:
            published.validate_python(n)
            want = None
        except ValidationError:
            want = "expected a name of letters"
        doc = {"name": n, "waypoints": [{"position": [0.4, -0.25, 1.05]}]}
        if want is None:
            assert parse_problem(doc, None, "p.yaml").name == n
        else:
            with pytest.raises(InputError, match=want):
                parse_problem(doc, None, "p.yaml")


def test_reach_coarse_grid_decides_as_the_full_grid(monkeypatch):
    """The reach check's coarse grid passes only points the full grid passes: random points
    around both chains' reach get the same verdict and message with the coarse grid as with the
    full grid alone (REACH_SLACK_M = inf turns the coarse pass off)."""
    import armplan.problem.build as build

    rng = np.random.default_rng(17)
    pts = rng.uniform([-0.6, -1.3, -0.2], [1.3, 1.3, 2.4], size=(150, 3))
    tols = rng.choice([1e-3, 0.05], size=len(pts))

    def verdicts() -> list[str]:
        out = []
        for name in ("right", "left"):
            for p, tol in zip(pts, tols):
                try:
                    parse_problem({"chain": name, "waypoints": [
                        {"position": p.tolist(), "tolerance": {"position": float(tol)}}]},
                        None, "<t>")
                    out.append("ok")
                except UnreachableError as exc:
                    out.append(str(exc))
        return out

    coarse = verdicts()
    monkeypatch.setattr(build, "REACH_SLACK_M", float("inf"))
    assert verdicts() == coarse
    assert 50 < coarse.count("ok") < 250  # both verdicts well represented


def test_reach_error_names_the_distance():
    with pytest.raises(UnreachableError) as info:
        parse_problem({"chain": "right_arm", "waypoints": [{"position": [0.0, -0.227, 0.5]}]},
                      None, "p.yaml")
    assert info.value.exit_code == 1
    # 1.436 - 0.5 = 0.936 m below the shoulder, reach 0.772 m
    assert "by 0.163 m" in str(info.value) and str(info.value).startswith("p.yaml:1 ")


def test_default_name_is_a_safe_folder_name(tmp_path):
    p = load_problem(_problem("waypoints:\n  - position: [0.4, -0.25, 1.05]\n", tmp_path,
                              "my first problem.yaml"))
    assert p.name == "my_first_problem"


def test_key_path():
    assert key_path(("waypoints", 2, "position")) == "waypoints[2].position"
    assert key_path(("limits", "joints", "a", "velocity")) == "limits.joints.a.velocity"
    assert key_path(()) == ""


def test_several_errors_reports_first_by_line(tmp_path):
    text = ("waypoints:\n  - position: [0.4, -0.25]\n  - position: [0.4, .nan, 1.0]\n"
            "seed: -1\n")
    with pytest.raises(InputError) as info:
        load_problem(_problem(text, tmp_path))
    assert info.value.line == 2 and "(and 2 more errors)" in info.value.message


# --------------------------------------------------------------------------- schema


def test_json_schema_documents_every_key():
    schema = problem_json_schema()
    json.dumps(schema)
    assert schema["$schema"].startswith("https://json-schema.org/")
    assert schema["additionalProperties"] is False
    for name, prop in schema["properties"].items():
        assert prop.get("description"), name
    wp = schema["$defs"]["WaypointSpec"]["properties"]["position"]
    assert "Unit: m." in wp["description"]


def test_reference_markdown_lists_every_field():
    md = reference_markdown()
    assert md.startswith("| Key | Type | Unit | Default | Description |")

    for key in ProblemFile.model_fields:
        assert f"| `{key}` |" in md, key
    for key in ("waypoints[].position", "limits.joints.<name>.velocity",
                "simulation.mismatch.payload_kg", "tolerances.max_hand_error_mm"):
        assert f"| `{key}` |" in md, key
    assert "| `output.sample_period` | number | s | `0.001` |" in md


def test_schema_command():
    rc, out, _ = _run(["schema"])
    assert rc == 0 and json.loads(out)["title"] == "armplan problem file"
    assert json.loads(out) == problem_json_schema()
    rc, out, _ = _run(["schema", "--markdown"])
    assert rc == 0 and out == reference_markdown()


def test_shipped_schema_texts_match_the_models():
    """armplan schema prints the shipped texts (armplan.problem.cached): they must be what the
    live pydantic models generate, byte for byte (regenerate: python -m armplan.problem.cached)."""
    from armplan.problem import cached

    fix = "stale: regenerate with 'python -m armplan.problem.cached'"
    assert cached.KEY_FILE.read_text(encoding="utf-8").strip() == cached.cache_key(), fix
    assert cached.SCHEMA_FILE.read_text(encoding="utf-8") == cached.live_schema_text(), fix
    assert cached.REFERENCE_FILE.read_text(encoding="utf-8") == cached.live_reference_text(), fix


# --------------------------------------------------------------------------- trajectory CSV


def test_trajectory_csv_round_trip(tmp_path):
    cols = trajectory_columns(CSV_JOINTS)
    units = {"q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "tau": "N m"}
    header = ["t [s]"] + [f"{c} [{units[c.split('.')[1]]}]" for c in cols[1:]]
    t = np.arange(5) * 0.001
    rows = [",".join(header)] + [",".join([f"{x:.3f}"] + ["0.5"] * (len(cols) - 1)) for x in t]
    p = tmp_path / "trajectory.csv"
    p.write_text("\n".join(rows) + "\n", encoding="utf-8")
    data = check_trajectory_csv(p, CSV_JOINTS)
    assert np.allclose(data["t"], t) and data["tau"].shape == (5, 2)
    assert set(read_csv_columns(p, ["t"])) == {"t"}


# --------------------------------------------------------------------------- properties

JOINTS = default_robot().joint_names
_junk = st.one_of(st.none(), st.booleans(), st.integers(-10**9, 10**9),
                  st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
                  st.lists(st.integers(-3, 3), max_size=3),
                  st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
_num = st.one_of(st.floats(-1.5, 2.0), st.floats(allow_nan=True, allow_infinity=True),
                 st.integers(-400, 400))
_vec = st.one_of(st.lists(st.floats(-1.0, 1.8), min_size=3, max_size=3),
                 st.lists(_num, min_size=0, max_size=5), _junk)
_orientation = st.one_of(st.fixed_dictionaries({}, optional={"quat": _vec, "rpy_deg": _vec,
                                                             "quaternion": _junk}), _junk)
_tol = st.one_of(st.fixed_dictionaries({}, optional={"position": _num,
                                                     "orientation_deg": _num}), _junk)
_waypoint = st.one_of(st.fixed_dictionaries({}, optional={
    "position": _vec, "orientation": _orientation,
    "segment": st.one_of(st.sampled_from(["line", "joint", "arc", "spline"]), _junk),
    "center": _vec, "normal": _vec, "angle_deg": st.one_of(_num, _junk), "via": _vec,
    "tolerance": _tol, "positon": _junk}), _junk)
_wlist = st.lists(_waypoint, max_size=4)
_SECTION_KEYS = ["velocity_scale", "torque_scale", "method", "grid_points", "kind", "kp", "kv",
                 "natural_frequency", "damping_ratio", "enabled", "dt", "mismatch",
                 "payload_kg", "mass_scale", "sensor_noise_rad", "delay_steps",
                 "rms_joint_error_rad", "max_hand_error_mm", "sample_period", "frames",
                 "singularity", "tolerance", "joints", "max_joint_step_deg", "start_velocity",
                 "bogus"]
_override = st.fixed_dictionaries({}, optional={"velocity": _num, "lower": _num,
                                                "effort": _num})
_by_name = st.dictionaries(st.sampled_from(JOINTS + ["right_hand", "nope"]),
                           st.one_of(_num, _override), max_size=3)
_value = st.one_of(_num, _junk, st.sampled_from(["toppra", "ruckig", "pd_gravity", "cross"]),
                   _by_name)
_section = st.one_of(st.dictionaries(st.sampled_from(_SECTION_KEYS), _value, max_size=4), _junk)
_RANDOM_DICTS = st.fixed_dictionaries({}, optional={
    "name": st.one_of(st.text(max_size=8), _junk),
    "robot": st.sampled_from(["humanoid", "no_such_robot", "missing.yaml", ""]),
    "chain": st.one_of(st.sampled_from(["right", "left", "right_arm", "left_arm", "waist",
                                        "rigth"]), _junk),
    "hands": st.one_of(st.just("both"), _junk),
    "start": st.one_of(st.dictionaries(st.sampled_from(JOINTS + ["bogus"]), _num, max_size=3),
                       _junk),
    "waypoints": st.one_of(_wlist, st.fixed_dictionaries({"right": _wlist, "left": _wlist}),
                           _junk),
    "payload_kg": _num, "limits": _section, "timing": _section, "path": _section,
    "controller": _section, "simulation": _section, "tolerances": _section,
    "output": _section, "seed": st.one_of(st.integers(-5, 2**64), _junk), "waypiont": _junk,
})


def _maybe(good):
    """Mostly ``good``, one time in twelve a junk value (wrong type, NaN, ...)."""
    return st.integers(0, 11).flatmap(lambda k: _junk if k == 0 else good)


_f = st.floats
_pos = st.tuples(_f(0.0, 0.7), _f(-0.7, 0.7), _f(0.6, 1.8)).map(list)
_good_wp = st.fixed_dictionaries(
    {"position": _maybe(_pos)},
    optional={"segment": _maybe(st.sampled_from(["line", "joint", "arc"])),
              "orientation": _maybe(st.one_of(
                  st.fixed_dictionaries({"rpy_deg": st.lists(_f(-180, 180), min_size=3,
                                                              max_size=3)}),
                  st.fixed_dictionaries({"quat": st.lists(_f(-1, 1), min_size=4,
                                                           max_size=4)}))),
              "center": _maybe(_pos), "normal": _maybe(st.lists(_f(-1, 1), min_size=3,
                                                                 max_size=3)),
              "angle_deg": _maybe(_f(-400, 400)), "via": _maybe(_pos),
              "tolerance": _maybe(st.fixed_dictionaries({}, optional={
                  "position": _f(0, 0.2), "orientation_deg": _f(0, 200)}))})
_good_list = st.lists(_good_wp, min_size=0, max_size=4)
_good_limits = st.fixed_dictionaries({}, optional={
    "velocity_scale": _maybe(_f(0, 1.2)), "torque_scale": _maybe(_f(0, 1.2)),
    "joints": _maybe(st.dictionaries(st.sampled_from(JOINTS + ["nope"]), _override,
                                     max_size=2))})
_good_sim = st.fixed_dictionaries({}, optional={
    "enabled": st.booleans(), "dt": _maybe(_f(0, 0.1)),
    "mismatch": _maybe(st.fixed_dictionaries({}, optional={
        "payload_kg": _f(-1, 120), "mass_scale": _by_name,
        "sensor_noise_rad": _f(0, 3), "delay_steps": st.integers(-2, 2000)}))})
_good_ctrl = st.fixed_dictionaries({}, optional={
    "kind": st.sampled_from(["computed_torque", "pd_gravity"]), "kp": _f(-1, 1000),
    "kv": _f(-1, 100), "natural_frequency": _f(0, 50), "damping_ratio": _f(0, 2)})
_PLAUSIBLE_DICTS = st.fixed_dictionaries(
    {"waypoints": st.one_of(_good_list, st.fixed_dictionaries({"right": _good_list,
                                                                "left": _good_list}))},
    optional={"name": st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True),
              "chain": _maybe(st.sampled_from(["right", "left", "right_arm", "left_arm"])),
              "hands": st.just("both"),
              "start": _maybe(st.dictionaries(st.sampled_from(JOINTS), _f(-200, 200),
                                              max_size=3)),
              "payload_kg": _maybe(_f(0, 10)), "limits": _maybe(_good_limits),
              "controller": _maybe(_good_ctrl), "simulation": _maybe(_good_sim),
              "timing": _maybe(st.fixed_dictionaries({}, optional={
                  "method": st.sampled_from(["toppra", "ruckig", "casadi"]),
                  "grid_points": st.integers(0, 200_000)})),
              "seed": st.integers(0, 2**40)})
PROBLEM_DICTS = st.one_of(_RANDOM_DICTS, _PLAUSIBLE_DICTS, _PLAUSIBLE_DICTS)
"""Random problem documents: a third junk anywhere, two thirds plausible with rare junk."""

PROPERTY_EXAMPLES = 200
"""Examples per property test (the three together take about 12 s on one core)."""
COUNTS: dict[str, int] = {}


def _count(name: str) -> None:
    COUNTS[name] = COUNTS.get(name, 0) + 1


@settings(max_examples=PROPERTY_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(PROBLEM_DICTS)
def test_property_random_problem_dicts(doc):
    _count("dicts")
    try:
        p = parse_problem(doc, None, "<random>")
    except ArmplanError as exc:
        assert "\n" not in str(exc)
    else:
        assert p.targets and all(np.all(np.isfinite(w.position)) for t in p.targets
                                 for w in t.waypoints)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("prop")


@settings(max_examples=PROPERTY_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(doc=PROBLEM_DICTS, mangle=st.sampled_from(["none", "truncate", "indent", "bytes"]),
       cut=st.integers(0, 400))
def test_property_validate_random_yaml_files(scratch, doc, mangle, cut):
    """Random problem dicts dumped to YAML (and then truncated, mis-indented or corrupted):
    ``armplan validate`` returns 0, 1 or 2 with at most one line on stderr, never raises."""
    _count("validate")
    buf = io.StringIO()
    y = YAML()
    y.dump(doc, buf)
    text = buf.getvalue()
    data = text.encode("utf-8")
    if mangle == "truncate":
        data = data[:cut]
    elif mangle == "indent":
        data = text.replace("\n", "\n ", 1 + cut % 5).encode("utf-8")
    elif mangle == "bytes":
        k = cut % max(1, len(data))
        data = data[:k] + bytes([0xff, 0xfe, cut % 256]) + data[k:]
    f = scratch / "random.yaml"
    f.write_bytes(data)
    rc, out, err = _run(["validate", str(f)])
    assert rc in (0, 1, 2)
    assert len(err.splitlines()) == (0 if rc == 0 else 1), err
    assert "Traceback" not in err


_cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(
    -5, 5).map(str), st.text(alphabet="0123456789.-e abc\"", max_size=6))
CSV_TEXTS = st.one_of(
    st.text(max_size=200),
    st.builds(lambda header, rows: "\n".join([",".join(header)] + [",".join(r) for r in rows]),
              st.lists(st.sampled_from(["t [s]"] + trajectory_columns(CSV_JOINTS)[1:] + ["x"]),
                       min_size=0, max_size=10),
              st.lists(st.lists(_cell, min_size=0, max_size=10), max_size=6)),
)


@settings(max_examples=PROPERTY_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(text=CSV_TEXTS)
def test_property_random_trajectory_csv(scratch, text):
    _count("csv")
    f = scratch / "random.csv"
    f.write_bytes(text.encode("utf-8", errors="replace"))
    try:
        data = check_trajectory_csv(f, CSV_JOINTS)
    except ArmplanError as exc:
        assert "\n" not in str(exc)
    else:
        assert np.all(np.diff(data["t"]) > 0)


def test_read_csv_columns_bare_carriage_return(tmp_path):
    f = tmp_path / "cr.csv"
    f.write_bytes(b"\r0")
    with pytest.raises(InputError):
        read_csv_columns(f, ["t"])


def test_read_csv_columns_fast_path_reads_what_the_exact_reader_reads(tmp_path):
    """A plain table goes through numpy's parser; a comment line after the header sends the
    same numbers through the exact reader: both give the same arrays."""
    rng = np.random.default_rng(3)
    data = rng.normal(size=(500, 4)) * 10.0 ** rng.integers(-8, 8, (500, 4))
    body = "\n".join(",".join(repr(float(v)) for v in row) for row in data)
    plain, commented = tmp_path / "plain.csv", tmp_path / "commented.csv"
    plain.write_text("# made by a test\nt [s], a.q [rad],b,c\n" + body + "\n", encoding="utf-8")
    commented.write_text("t [s], a.q [rad],b,c\n# a comment\n" + body + "\n", encoding="utf-8")
    a = read_csv_columns(plain, ["t", "a.q"], ["c", "missing"])
    b = read_csv_columns(commented, ["t", "a.q"], ["c", "missing"])
    assert set(a) == set(b) == {"t", "a.q", "c"}
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(a["c"], data[:, 3])


def test_read_csv_columns_message_is_one_line(tmp_path):
    f = tmp_path / "q.csv"
    f.write_text('\n",0.0\n0.0', encoding="utf-8")
    with pytest.raises(InputError) as info:
        read_csv_columns(f, ["t"])
    assert "\n" not in str(info.value)


def test_property_counts_report():
    """Runs after the property tests (file order): prints how many examples ran."""
    total = sum(COUNTS.values())
    print(f"hypothesis examples run: {COUNTS} total {total}")
    if COUNTS:
        assert total >= 1


def test_load_is_fast():
    t0 = time.perf_counter()
    for name in ("reach", "circle", "pick_place", "both_arms"):
        load_problem(PROBLEMS / f"{name}.yaml")
    assert time.perf_counter() - t0 < 5.0
