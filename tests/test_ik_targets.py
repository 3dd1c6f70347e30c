"""``armplan ik --targets``: the fast path (the C reader, the vectorized CSV text) gives the
bytes of the line-by-line path (csv.reader and float() row by row in, csv.writer row by row
out) and of the previous one (numpy's loadtxt in, one ``%`` out): the output CSV, stdout,
``--json``, and for bad rows the exit code and the one-line message (file, line, column).
"""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

import armplan.io.tables as tables
import armplan_cli.cmd_ik as cmd_ik
from armplan.model.kinematics import fk, quat_from_matrix
from armplan_cli.main import main

SEED = 20261218


def _row_by_row_csv(joint_names, res) -> str:
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(list(joint_names) + ["method", "success", "pos_err", "rot_err"])
    for i in range(len(res)):
        wr.writerow([f"{v:.12g}" for v in res.q[i]] + [str(res.method[i]), int(res.success[i]),
                                                        f"{res.pos_err[i]:.3g}",
                                                        f"{res.rot_err[i]:.3g}"])
    return buf.getvalue()


PATHS = ("fast", "previous", "line")


def _use(path: str, monkeypatch) -> None:
    if path == "previous":
        monkeypatch.setattr(tables, "parse_table", lambda text, ncols: None)
        monkeypatch.setattr(cmd_ik, "batch_csv", cmd_ik.batch_csv_percent)
    elif path == "line":
        monkeypatch.setattr(tables, "fast_columns", lambda *a: None)
        monkeypatch.setattr(cmd_ik, "batch_csv", _row_by_row_csv)


def _run(path, argv, monkeypatch, capsys, out_file=None):
    with monkeypatch.context() as m:
        _use(path, m)
        rc = main(argv)
    cap = capsys.readouterr()
    text = out_file.read_bytes() if out_file is not None and out_file.exists() else None
    if out_file is not None and out_file.exists():
        out_file.unlink()
    # the batch's own solve time is printed (to stderr with -o, in --json): not compared
    err = cap.err.split(" targets reached (")[0]
    return rc, cap.out if "--json" not in argv else _drop_times(cap.out), err, text


def _drop_times(text: str) -> str:
    return "\n".join(ln for ln in text.splitlines() if '"time_s"' not in ln)


@pytest.fixture(scope="module")
def targets_text(robot):
    """Targets in many number forms (17 and 6 significant digits, exponents, signs, leading
    dots, integers, tiny components), some moved out of reach."""
    chain = robot.chain("right")
    rng = np.random.default_rng(SEED)
    Q = rng.uniform(chain.lower, chain.upper, (25, chain.n))
    T = fk(chain, Q)
    rows = np.column_stack([T[:, :3, 3], [quat_from_matrix(t[:3, :3]) for t in T]])
    rows[::7, 0] += 0.8  # out of reach
    rows[3, 4] = 1e-17
    forms = [lambda v: f"{v:.17g}", lambda v: f"{v:.6g}", lambda v: f"{v:.10e}",
             lambda v: f"{v:+.12E}", lambda v: repr(float(v)).replace("0.", ".", 1)]
    lines = ["x,y,z,qw,qx,qy,qz"]
    for i, r in enumerate(rows):
        lines.append(",".join(forms[(i + j) % len(forms)](v) for j, v in enumerate(r)))
    lines.append("0,-0.25,1,1,0,0,0")
    return "\n".join(lines) + "\n"


def test_fast_path_output_is_the_line_by_line_output(tmp_path, monkeypatch, capsys,
                                                     targets_text):
    src = tmp_path / "targets.csv"
    src.write_text(targets_text)
    dst = tmp_path / "q.csv"
    for argv, out in ((["-o", str(dst)], dst), ([], None), (["--json"], None),
                      (["--json", "-o", str(dst)], dst)):
        full = ["ik", "--chain", "right", "--targets", str(src), *argv]
        runs = {p: _run(p, full, monkeypatch, capsys, out) for p in PATHS}
        assert runs["fast"][0] == 1  # some targets are out of reach
        assert runs["fast"] == runs["previous"] == runs["line"], argv


BAD_ROWS = [
    ("1,2", "fields"), ("0.3,-0.2,1.0,1,0,0", "fields"), ("0.3,-0.2,1.0,1,0,0,0,5", "fields"),
    ("0.3,-0.2,abc,1,0,0,0", "number"), ("0.3,-0.2,nan,1,0,0,0", "finite"),
    ("0.3,inf,1.0,1,0,0,0", "finite"), ("0.3,,1.0,1,0,0,0", "number"),
    ("0.3,-0.2,1e999,1,0,0,0", "finite"), ("1e300,-0.2,1.0,1,0,0,0", "range"),
    ("0.3,-0.2,1.0,0,0,0,0", "quaternion"), ("0.3,-0.2,1.0,1e7,0,0,0", "large"),
    ("0.3 ,-0.2,1.0,1,0,0,0", None), ("0.3,-0.2,1_0,1,0,0,0", None),
    ("\"0.3\",-0.2,1.0,1,0,0,0", None), ("# a comment", None), ("", None),
    ("0.3,-0.2,1.0,1,0,0,0\r", None), ("0.3,-0.2,1.0,1,0,0,\u0663", None)]


@pytest.mark.parametrize("bad,what", BAD_ROWS)
def test_bad_rows_get_the_same_message_on_every_path(tmp_path, monkeypatch, capsys,
                                                     targets_text, bad, what):
    """One bad (or unusual) row among good ones, third from the end: the same exit code,
    message (file, line, column) and output on every path."""
    lines = targets_text.splitlines()
    lines.insert(len(lines) - 2, bad)
    src = tmp_path / "targets.csv"
    src.write_text("\n".join(lines) + "\n")
    dst = tmp_path / "q.csv"
    full = ["ik", "--chain", "right", "--targets", str(src), "-o", str(dst)]
    runs = {p: _run(p, full, monkeypatch, capsys, dst) for p in PATHS}
    assert runs["fast"] == runs["previous"] == runs["line"]
    rc, _, err, _ = runs["fast"]
    if what is not None:
        assert rc == 2 and what in err and err.count("\n") == 1 and "Traceback" not in err


def test_keep_heap_for_batches_stops_the_page_faults():
    """The batch's malloc setting (glibc's M_TOP_PAD): numpy arrays freed and made again no
    longer come back as fresh pages from the kernel (page faults counted in a child)."""
    import platform
    import subprocess
    import sys

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt(M_TOP_PAD) is glibc's; elsewhere the setting is a no-op")
    child = (
        "import resource, numpy as np\n"
        "from armplan.ik import solve_ik_batch\n"
        "from armplan.model.kinematics import fk\n"
        "from armplan.model.robot import default_robot\n"
        "from armplan_cli.common import keep_heap_for_batches\n"
        "ch = default_robot().chain('right')\n"
        "T = fk(ch, np.random.default_rng(3).uniform(ch.lower, ch.upper, (3000, 7)))\n"
        "def faults():\n"
        "    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "    solve_ik_batch(ch, T[:, :3, 3], T[:, :3, :3])\n"
        "    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0\n"
        "faults()\n"
        "before = faults()\n"
        "assert keep_heap_for_batches()\n"
        "faults()\n"
        "print(before, faults())\n")
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True,
                         check=True).stdout.split()
    before, after = int(out[0]), int(out[1])
    assert before > 200 and after < before / 4, (before, after)
