"""Inputs made to exhaust time or memory are refused in bounded time and memory, with one line
and exit code 2, by every command that reads them (issue 17 item 5, issue 20 "YAML").

Classes: YAML whose aliases expand exponentially, very deep nesting (flow and block), an alias
that contains itself, endless files (``/dev/zero``), over-long files. One representative of
each class runs in a child process under ``resource.setrlimit`` (1 GiB of address space, 10 s
of CPU time; the wall time is checked too where the machine is not saturated); every command that reads a YAML file is run in-process on each class.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from armplan_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
MEMORY_LIMIT = 1 << 30  # bytes of address space for the child process (issue 17: 1 GiB)
TIME_LIMIT_S = 10.0  # wall time per refused input (issue 17)
IN_PROCESS_S = 5.0  # a refusal in-process must take well under the child's limit


def _laughs(levels: int = 6, width: int = 9) -> str:
    """The "billion laughs": each level a list of ``width`` aliases of the level below
    (6 levels of 9: 531,441 strings once expanded)."""
    lines = ["a0: &a0 [" + ", ".join(['"lol"'] * width) + "]"]
    for k in range(1, levels + 1):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


CLASSES = {
    "aliases": _laughs(),
    "deep_flow": "name: deep\nwaypoints: " + "[" * 60 + "]" * 60 + "\n",
    "deep_block": "name: deep\nstart:\n" + "".join(" " * (i + 1) + f"k{i}:\n"
                                                  for i in range(200)),
    "self_alias": "name: loop\nwaypoints: &w [*w]\nstart: &s {a: *s}\n",
    "too_long": "name: long\n" + "# padding\n" * 20_000,
}
MESSAGES = {
    "aliases": "expands to more than 100000 nodes",
    "deep_flow": "nested deeper than 50 levels",
    "deep_block": "nested deeper than 50 levels",
    "self_alias": "",  # refused as a wrong type or as nesting; either is one line, exit 2
    "too_long": "file too large",
}


def _yaml_commands(f: str) -> list[list[str]]:
    """Every command that reads a YAML file, given ``f`` as that file."""
    traj = str(ROOT / "tests" / "corpus" / "traj_ok.csv")
    return [["validate", f], ["validate", f, "--json"], ["plan", f, "-o", f + ".out"],
            ["robot", "show", "--robot", f], ["robot", "urdf", "--robot", f],
            ["fk", "--robot", f, "--chain", "right", "--q", "0,0,0,0,0,0,0"],
            ["ik", "--robot", f, "--chain", "right", "--position", "0.4,-0.25,1.05"],
            ["simulate", traj, "--problem", f], ["simulate", traj, "--robot", f]]


def _run(argv: list[str]) -> tuple[int, str, str, float]:
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue(), time.perf_counter() - t0


@pytest.mark.parametrize("kind", sorted(CLASSES))
def test_every_yaml_command_refuses_in_one_line(kind, tmp_path):
    f = tmp_path / f"{kind}.yaml"
    f.write_text(CLASSES[kind], encoding="utf-8")
    commands = _yaml_commands(str(f))
    if kind in ("deep_block", "too_long"):  # the same reader as deep_flow / /dev/zero
        commands = commands[:2]
    for argv in commands:
        rc, out, err, dt = _run(argv)
        assert rc == 2, (argv, err)
        lines = err.splitlines()
        assert len(lines) == 1 and "Traceback" not in err, (argv, err)
        assert lines[0].startswith(f"armplan {argv[0]}: error: {f}"), (argv, err)
        assert MESSAGES[kind] in lines[0], (argv, err)
        assert dt < IN_PROCESS_S, (argv, dt)
        if "--json" in argv:  # validate --json still prints its JSON error
            assert '"ok": false' in out
        else:
            assert out == ""
    assert not (tmp_path / f"{kind}.yaml.out").exists()


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def _limited_cpu() -> None:
    """1 GiB and TIME_LIMIT_S of CPU time: the kernel stops the child past either (a bound
    that holds at any load; the wall time is checked where the machine is not saturated)."""
    _limited()
    cpu = int(TIME_LIMIT_S)
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu))


def _child(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "armplan_cli.main", *argv], cwd=cwd,
                          preexec_fn=_limited_cpu, capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONHASHSEED": "0"})


@pytest.mark.parametrize("kind", ["aliases", "deep_flow", "dev_zero"])
def test_refused_under_memory_and_time_limit(kind, tmp_path):
    if kind == "dev_zero":
        if not Path("/dev/zero").exists():
            pytest.skip("no /dev/zero on this system")
        f = "/dev/zero"
    else:
        f = str(tmp_path / f"{kind}.yaml")
        text = CLASSES[kind] if kind != "deep_flow" else \
            "name: deep\nwaypoints: " + "[" * 5000 + "]" * 5000 + "\n"
        Path(f).write_text(text, encoding="utf-8")
    t0 = time.perf_counter()
    r = _child(["validate", f], tmp_path)
    if os.getloadavg()[0] < 2.0:  # (on a saturated machine the CPU limit above holds it)
        assert time.perf_counter() - t0 < TIME_LIMIT_S
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""
    assert len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith(f"armplan validate: error: {f}")


def test_dev_zero_in_every_command(tmp_path):
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero on this system")
    for argv in _yaml_commands("/dev/zero"):
        if argv[0] == "plan":
            argv = ["plan", "/dev/zero", "-o", str(tmp_path / "out")]
        rc, out, err, dt = _run(argv)
        assert rc == 2 and len(err.splitlines()) == 1, (argv, err)
        assert "file too large (more than 131072 bytes)" in err, (argv, err)
        assert dt < IN_PROCESS_S


def test_byte_order_mark_is_accepted(tmp_path):
    f = tmp_path / "bom.yaml"
    f.write_bytes(b"\xef\xbb\xbf" + (ROOT / "problems" / "reach.yaml").read_bytes())
    rc, out, err, _ = _run(["validate", str(f)])
    assert rc == 0, err
    assert "ok: problem 'reach'" in out


# --------------------------------------------------------------------------- huge arrays

REACH = (ROOT / "problems" / "reach.yaml").read_text(encoding="utf-8")


def _reach_with(tmp_path: Path, extra: str, name: str) -> Path:
    """problems/reach.yaml with its timing/output keys replaced by ``extra``, no simulation."""
    keep = [ln for ln in REACH.splitlines()
            if not ln.startswith(("timing:", "output:", "  method:", "  frames:"))]
    f = tmp_path / f"{name}.yaml"
    f.write_text("\n".join(keep) + "\n" + extra + "\nsimulation: {enabled: false}\n",
                 encoding="utf-8")
    return f


@pytest.mark.parametrize("method,needle", [
    ("toppra", "100000 grid points x 7 joints is more than toppra solves"),
    ("casadi", "100000 grid points x 7 joints is more than casadi solves"),
])
def test_grid_points_times_joints_are_bounded(tmp_path, method, needle):
    f = _reach_with(tmp_path, f"timing: {{method: {method}, grid_points: 100000}}", method)
    r = _child(["validate", str(f)], tmp_path)  # under 1 GiB and 10 s of CPU
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.splitlines()) == 1 and "timing.grid_points: " + needle in r.stderr


def test_a_tiny_sample_period_over_the_motion_is_bounded(tmp_path):
    """output.sample_period 1e-7 s over reach's 0.8 s: 8 million samples (1.5 GB and over
    90 s before), refused after the timing with the count, under 1 GiB; the 10 s bound is
    checked when the machine is not saturated by other work (2-core load under 2)."""
    f = _reach_with(tmp_path, "output: {sample_period: 1.0e-7}", "tiny")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "armplan_cli.main", "plan", str(f), "-o",
                        str(tmp_path / "out"), "--quiet", "--no-plots"], cwd=tmp_path,
                       preexec_fn=_limited, capture_output=True, text=True, timeout=120)
    wall = time.perf_counter() - t0
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.splitlines()) == 1, r.stderr
    assert "output.sample_period: the motion lasts" in r.stderr
    assert "more than the 200000 armplan samples and checks" in r.stderr
    assert not (tmp_path / "out").exists()
    if os.getloadavg()[0] < 2.0:
        assert wall < TIME_LIMIT_S, wall
