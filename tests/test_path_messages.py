"""Every error of the path stage a user can see speaks the problem file's language: it says
where (file, line, key path of the waypoint), names the keys to change as the file spells them
(``waypoints[0].segment: joint``, ``path.tolerance.position``, ``path.max_joint_step_deg``) and
never a Python parameter of the library (``tol_pos``, ``kind='joint'``, ``max_joint_step``).

Two walks: every ``raise`` of an armplan error in ``armplan/path`` (static: the message text
and whether it passes the waypoint's location), and the errors a problem file provokes (planned
through the path stage only: the reach of a joint limit, a singularity refused, a line that
runs into the joint limits, a full pose through the elbow singularity).
"""

from __future__ import annotations

import ast
import json
import math
import re
import typing
from pathlib import Path

import numpy as np
import pytest

from armplan.errors import ArmplanError, PlanningError, UnreachableError
from armplan.model.kinematics import fk, quat_from_matrix
from armplan.model.robot import default_robot
from armplan.pipeline import run_path
from armplan.problem import load_problem
from armplan.problem.schema import ProblemFile, is_model, unwrap_annotation

ROOT = Path(__file__).resolve().parents[1]
PATH_STAGE = ROOT / "armplan" / "path"
ERRORS = {"ArmplanError", "InputError", "PlanningError", "UnreachableError", "InfeasibleError"}

# Names of the library's own parameters that a problem file does not have.
INTERNAL = [r"\btol_pos\b", r"\btol_rot\b", r"\bmax_joint_step\b(?!_deg)",
            r"\bsingularity_threshold\b", r"\bkind\b", r"rotation=None", r"\bq_start\b",
            r"\bcentre\b", r"\bjoint_weights\b", r"\buse_ik_module\b", r"\bPathOptions\b",
            r"\bsegment \d", r"\bwaypoint \d"]

# Checks of the Python API's arguments (a problem file is validated by armplan.problem before
# any of these run, so a user of the command line never sees them): they name the argument.
API_ARGUMENT_CHECKS = {  # (file, function): None (every message) or the messages' prefixes
    ("options.py", "__post_init__"): None, ("options.py", "_parse_rotation"): None,
    ("geometry.py", "_as_rotation"): None, ("geometry.py", "_as_point"): None,
    ("geometry.py", "__post_init__"): None, ("geometry.py", "arc_through"): None,
    ("geometry.py", "with_axis"): None, ("hands.py", "make_hand"): None,
    ("hands.py", "joint_metric"): None, ("follow.py", "plan_path"): None,
    ("assemble.py", "assemble_path"): ("at least one waypoint is needed", "posture must have"),
}
# Raised where the problem file has no key for the cause yet (the collision-free joint moves
# of issue 15 name their own margin and time budget until the file has keys for them).
NO_FILE_KEY_YET = {"jointplan.py"}
def _raise_sites():
    """(file name, function, message text, passes a location) of every armplan error raised
    in armplan/path."""
    out = []
    for f in sorted(PATH_STAGE.glob("*.py")):
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if not (isinstance(node, ast.Call) and
                        getattr(node.func, "id", getattr(node.func, "attr", None)) in ERRORS):
                    continue
                text = " ".join(c.value for a in node.args for c in ast.walk(a)
                                if isinstance(c, ast.Constant) and isinstance(c.value, str))
                located = any(k.arg is None or k.arg in ("path", "source") for k in node.keywords)
                out.append((f.name, fn.name, text, located))
    return out


SITES = _raise_sites()


def _is_api_check(name: str, fn: str, text: str) -> bool:
    if (name, fn) not in API_ARGUMENT_CHECKS:
        return False
    prefixes = API_ARGUMENT_CHECKS[(name, fn)]
    return prefixes is None or text.startswith(prefixes)


def test_the_walk_finds_the_raise_sites():
    names = {(n, fn) for n, fn, _, _ in SITES}
    assert {("planner.py", "_stuck"), ("planner.py", "_check_singularity"),
            ("planner.py", "_unreachable"), ("assemble.py", "assemble_path")} <= names
    assert len(SITES) >= 30


@pytest.mark.parametrize("site", [s for s in SITES if not _is_api_check(*s[:3])],
                         ids=lambda s: f"{s[0]}:{s[1]}")
def test_user_facing_raise_names_no_internal_parameter(site):
    name, fn, text, located = site
    bad = [p for p in INTERNAL if re.search(p, text)]
    assert bad == [], f"{name}:{fn} says {bad}: {text!r}"
    if name not in NO_FILE_KEY_YET:
        assert located, f"{name}:{fn} does not say where (file, line, key path): {text!r}"


def test_the_internal_name_check_can_fail():
    text = "use a joint-space move (kind='joint' on waypoint 1), or change tol_pos"
    assert [p for p in INTERNAL if re.search(p, text)] == [
        r"\btol_pos\b", r"\bkind\b", r"\bwaypoint \d"]
    assert not any(re.search(p, "`path.max_joint_step_deg`") for p in INTERNAL)


# --------------------------------------------------------------------------- problem files

ROBOT = default_robot()
ARM, FULL = ROBOT.chain("right_arm"), ROBOT.chain("right")
UPPER_ARM, FOREARM = 0.32643, 0.44577  # m


def _pos(chain, q) -> list[float]:
    return [float(x) for x in fk(chain, np.asarray(q, dtype=float))[:3, 3]]


SHOULDER = np.array(_pos(ARM, [0, -math.pi / 2, 0, 0, 0])) - [UPPER_ARM + FOREARM, 0, 0]


def _elbow_limit_target(closer: float = 0.0) -> list[float]:
    """In front of the shoulder as close as the elbow's lower limit allows (see
    tests/test_edge_cases.py); ``closer`` m nearer is out of reach within the limits."""
    q4 = float(ARM.lower[3])
    d = math.sqrt(UPPER_ARM ** 2 + FOREARM ** 2 + 2 * UPPER_ARM * FOREARM * math.cos(q4))
    return [float(x) for x in SHOULDER + (d - closer) * np.array([1.0, 0.0, 0.0])]


def _full_pose_at_elbow_singularity():
    q = [0.0, 0.0, 0.0, -math.pi / 2, 0.0, -1.0, 0.0]
    T = fk(FULL, np.array(q))
    return {"position": _pos(FULL, q),
            "orientation": {"quat": [float(x) for x in quat_from_matrix(T[:3, :3])]}}


# name: (waypoints, chain, extra keys, error class, keys the message must name)
CASES = {
    "past_a_joint_limit": ([{"position": _elbow_limit_target(0.005)}], "right_arm", {},
                           UnreachableError, []),
    "singularity_refused": ([{"position": _pos(ARM, [0.0, -math.pi / 2, 0.0, 0.0, 0.0])}],
                            "right_arm", {"path": {"singularity": "refuse"}}, PlanningError,
                            ["path.singularity", "path.singularity: cross",
                             "waypoints[0].segment: joint"]),
    "line_into_the_limits": ([{"position": _elbow_limit_target()}], "right_arm", {},
                             PlanningError,
                             ["waypoints[0].segment: joint", "path.tolerance.position",
                              "path.tolerance.orientation_deg", "path.max_joint_step_deg"]),
    "pose_through_the_elbow_singularity": (
        [_full_pose_at_elbow_singularity()], "right", {}, PlanningError,
        ["waypoints[0].orientation", "waypoints[0].tolerance.orientation_deg",
         "waypoints[0].segment: joint", "path.tolerance.position", "path.max_joint_step_deg"]),
}


def _file_key(token: str) -> str:
    """The key path of a backticked token (``waypoints[0].segment: joint`` -> its key)."""
    return token.split(":")[0].strip()


def _resolves(key: str) -> bool:
    """True when ``key`` (``waypoints[0].tolerance.orientation_deg``) names a key of the
    problem file's schema."""
    models: list[typing.Any] = [ProblemFile]
    for part in re.findall(r"[A-Za-z_]+|\[\d+\]", key):
        nxt = []
        for m in models:
            if part.startswith("["):
                for a in unwrap_annotation(m) if not is_model(m) else []:
                    if typing.get_origin(a) is list:
                        nxt.extend(unwrap_annotation(typing.get_args(a)[0]))
                continue
            if not is_model(m) or part not in m.model_fields:
                continue
            ann = m.model_fields[part].annotation
            nxt.append(ann)
            nxt.extend(unwrap_annotation(ann))
        models = nxt
        if not models:
            return False
    return True


def test_the_key_resolver_can_fail():
    assert _resolves("waypoints[0].tolerance.orientation_deg")
    assert _resolves("path.max_joint_step_deg") and _resolves("waypoints.left[1].segment")
    assert not _resolves("path.max_joint_step") and not _resolves("waypoints[0].kind")


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_problem_files_path_error_names_its_keys(case, tmp_path):
    waypoints, chain, extra, cls, keys = CASES[case]
    f = tmp_path / f"{case}.yaml"
    doc = {"name": case, "chain": chain, "waypoints": waypoints,
           "simulation": {"enabled": False}, **extra}
    f.write_text(json.dumps(doc, indent=1), encoding="utf-8")  # JSON is YAML
    problem = load_problem(f)
    with pytest.raises(ArmplanError) as exc:
        run_path(problem)
    err = exc.value
    msg = str(err)
    assert type(err) is cls, msg
    # where: the file, the waypoint's line and its key path, as the problem's own errors say
    wp = problem.waypoints[0]
    assert msg.startswith(f"{f}:{wp.line} waypoints[0]: "), msg
    assert (err.source, err.line, err.path) == (str(f), wp.line, "waypoints[0]")
    # what to change: every backticked key is a key of the problem file
    tokens = re.findall(r"`([^`]+)`", msg)
    for k in keys:
        assert k in tokens, (k, msg)
    assert all(_resolves(_file_key(t)) for t in tokens), (tokens, msg)
    bad = [p for p in INTERNAL if re.search(p, msg)]
    assert bad == [], msg
