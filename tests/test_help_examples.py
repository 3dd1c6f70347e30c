"""Every example in every ``--help`` runs and does what its text says (issue 20).

The examples are read from the parsers themselves (a new example is tested without editing
this file). Each runs in-process in a scratch folder holding copies of problems/ and the input
files the examples name (a trajectory CSV, targets, configurations, a robot file); ``&&``
sequences run in order, ``| jq PATH`` checks the JSON and the path, ``| grep PATTERN`` the
pattern, ``> FILE`` writes stdout there; paths under /tmp are moved into the scratch folder.
Exit code 0, no traceback, and for the IK examples the outcome their comment states.
Examples that plan, plot, view or benchmark run in the slow set (they take minutes in total).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shlex
import shutil
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from armplan_cli.main import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
FAST = ("robot show", "robot urdf", "fk ", "ik ", "validate ", "schema")
"""Commands whose examples run in the default test run (each well under a second)."""


def _parsers(parser: argparse.ArgumentParser, out: list) -> list:
    out.append(parser)
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for child in a.choices.values():
                if child not in out:
                    _parsers(child, out)
    return out


def _examples() -> list[tuple[str, str]]:
    """(parser prog, example line without its trailing comment), each once."""
    seen, out = set(), []
    for p in _parsers(build_parser(), []):
        lines = (p.epilog or "").splitlines()
        i = 0
        while i < len(lines):
            text = lines[i].strip()
            while text.endswith("\\") and i + 1 < len(lines):
                i += 1
                text = text[:-1].rstrip() + " " + lines[i].strip()
            i += 1
            if not text.startswith("armplan "):
                continue
            comment = text.partition("#")[2]
            text = text.split("#")[0]
            text = text.split("   ")[0].strip()  # 3+ spaces: a description follows
            if text not in seen:
                seen.add(text)
                # "exit 1" in the example's comment: it shows a failure on purpose
                code = next((c for c in ("exit 1", "exit 3") if c in comment), None)
                out.append((p.prog, text + (f"  # {code}" if code else "")))
    return out


EXAMPLES = _examples()


def _is_fast(cmd: str) -> bool:
    return all(part.strip().split(" ", 1)[1].startswith(FAST)
               for part in cmd.split("&&")) and "collision" not in cmd


def _scratch(tmp_path: Path) -> Path:
    """A folder with the files the examples name."""
    from armplan.model.robot import default_robot

    d = tmp_path / "work"
    d.mkdir()
    shutil.copytree(ROOT / "problems", d / "problems")
    (d / "docs").mkdir()
    (d / "my_robot.yaml").write_text(
        resources.files("armplan").joinpath("data/humanoid.yaml").read_text("utf-8"))
    right = default_robot().chain("right")
    Q = np.random.default_rng(0).uniform(right.lower, right.upper, (5, 7))
    (d / "configs.csv").write_text(",".join(right.joint_names) + "\n" + "\n".join(
        ",".join(f"{v:.12g}" for v in q) for q in Q) + "\n")
    (d / "targets.csv").write_text("x,y,z\n0.4,-0.25,1.05\n0.35,-0.25,1.0\n")
    return d


def _trajectory(d: Path) -> None:
    """trajectory.csv (and its copies under the other names the examples use): a quintic move
    of the right chain, as armplan plan writes it."""
    from armplan.io.export import trajectory_table
    from armplan.model.dynamics import Dynamics
    from armplan.model.robot import default_robot
    from armplan.sim.motions import quintic_trajectory

    robot = default_robot()
    traj = quintic_trajectory(Dynamics.from_robot(robot), robot.chain("right"), np.zeros(7),
                              [0.2, 0.1, -0.6, -0.3, 0.2, -1.0, 0.3], 0.6)
    text = trajectory_table(traj, {})
    for name in ("trajectory.csv", "traj.csv", "my_trajectory.csv"):
        (d / name).write_text(text)


def _run_one(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _jq(doc, path: str):
    for key in [k for k in path.strip(".").split(".") if k]:
        assert isinstance(doc, dict) and key in doc, (path, key)
        doc = doc[key]
    return doc


def _prepare_results(d: Path, argv: list[str]) -> None:
    """Plan results/<name> first where an example reads one it does not plan itself; a CSV
    the example names that is not there (a trajectory from another tool) is reach's planned
    trajectory."""
    for a in argv:
        parts = Path(a).parts
        if len(parts) >= 2 and parts[0] == "results" and not (d / "results" / parts[1]).exists() \
                and (d / "problems" / f"{parts[1]}.yaml").exists() and argv[0] != "plan":
            rc, _, err = _run_one(["plan", f"problems/{parts[1]}.yaml", "--quiet"])
            assert rc == 0, err
    for a in argv:
        if a.endswith(".csv") and not Path(a).exists() and argv[0] in ("check", "view") and \
                not a.startswith(str(d / "tmp")):
            name = "reach"
            if "--problem" in argv:
                name = Path(argv[argv.index("--problem") + 1]).stem
            _planned_reach(d, name)
            shutil.copy(d / "results" / name / "trajectory.csv", a)


def _planned_reach(d: Path, name: str = "reach") -> None:
    if not (d / "results" / name).exists():
        rc, _, err = _run_one(["plan", f"problems/{name}.yaml", "--quiet", "--no-plots"])
        assert rc == 0, err


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """The scratch folder's files, made once (each example gets a copy)."""
    d = _scratch(tmp_path_factory.mktemp("examples"))
    _trajectory(d)
    return d


def _check(prog: str, cmd: str, template: Path | None, tmp_path: Path, monkeypatch) -> None:
    """Run one example in tmp_path/work (a fresh copy of ``template``; None: the folder as the
    previous example of the same --help left it)."""
    d = tmp_path / "work"
    if template is not None:
        shutil.copytree(template, d)
    monkeypatch.chdir(d)
    cmd, _, note = cmd.partition("  # ")
    expect = {"exit 1": 1, "exit 3": 3}.get(note, 0)
    for part in cmd.replace("/tmp/", f"{d}/tmp/").split("&&"):
        pipe = part.split("|")
        words = shlex.split(pipe[0])
        out_file = None
        if ">" in words:
            k = words.index(">")
            out_file, words = words[k + 1], words[:k]
        argv = words[1:]
        _prepare_results(d, argv)
        for a in argv:  # parents of output paths the example assumes
            if a.startswith(f"{d}/tmp/"):
                Path(a).parent.mkdir(parents=True, exist_ok=True)
        rc, out, err = _run_one(argv)
        assert "Traceback" not in err, (cmd, err)
        assert rc == expect, (cmd, rc, err[-2000:])
        if out_file:
            Path(out_file).write_text(out)
            assert Path(out_file).stat().st_size > 0
        if len(pipe) > 1:
            tool, _, arg = pipe[1].strip().partition(" ")
            if tool == "jq":
                assert _jq(json.loads(out), arg.strip()) is not None
            elif tool == "grep":
                assert shlex.split(arg)[0] in out, (cmd, out[:500])
        _what_it_says(argv, out, expect)


def _what_it_says(argv: list[str], out: str, expect: int) -> None:
    """The outcomes the IK examples' text promises."""
    if argv[0] != "ik" or "--targets" in argv:
        return
    if expect == 1:
        assert "NOT reached" in out.splitlines()[0]
        return
    first = out.splitlines()[0]
    if "--priority" in argv:
        assert "partly reached" in first and "reached:" not in first.replace(
            "partly reached:", ""), first
        assert "orientation kept" in first and "position by" in first, first
    else:
        assert "target reached" in first or " reached (" in first, first
    if "--all" in argv:
        n = int(out.split(" closed-form solution(s)")[0].splitlines()[-1])
        assert n >= 1, out


@pytest.mark.parametrize("prog,cmd", [e for e in EXAMPLES if _is_fast(e[1])],
                         ids=[e[1] for e in EXAMPLES if _is_fast(e[1])])
def test_help_example(prog, cmd, template, tmp_path, monkeypatch):
    _check(prog, cmd, template, tmp_path, monkeypatch)


SLOW_PROGS = sorted({p for p, c in EXAMPLES if not _is_fast(c)})


@pytest.mark.slow
@pytest.mark.parametrize("prog", SLOW_PROGS)
def test_help_examples_slow(prog, template, tmp_path, monkeypatch):
    """One --help's examples in order, in one folder (a later example may read what an
    earlier one wrote, as a reader following them would)."""
    cmds = [c for p, c in EXAMPLES if p == prog and not _is_fast(c)]
    if any(c.startswith("armplan simulate") or " simulate " in c for c in cmds):
        # simulate's examples track a planned trajectory (the quintic is faster than plans)
        d = tmp_path / "planned"
        shutil.copytree(template, d)
        monkeypatch.chdir(d)
        _planned_reach(d)
        for name in ("trajectory.csv", "traj.csv", "my_trajectory.csv"):
            shutil.copy(d / "results" / "reach" / "trajectory.csv", d / name)
        template = d
    work = tmp_path / "run"
    for k, cmd in enumerate(cmds):
        _check(prog, cmd, template if k == 0 else None, work, monkeypatch)


def test_the_examples_are_found():
    cmds = {c for _, c in EXAMPLES}
    assert len(EXAMPLES) >= 30
    for needle in ("armplan robot show", "armplan plan problems/reach.yaml",
                   "armplan bench ik"):
        assert needle in cmds
    assert sum(_is_fast(c) for c in cmds) >= 15
