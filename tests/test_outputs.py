"""Output destinations and output folders (issue 20, "Output paths and files" and "plot DIR").

Every command that writes (plan -o, robot urdf -o, ik --targets -o, simulate --out, plot DIR)
checks its destination before the work: an existing folder where a file goes, a parent that
is a file, a folder that cannot be written are one-line errors with exit code 2 and nothing
written. Files get the normal mode (0666 less the umask); a symbolic link is followed (the
file it points to is replaced, the link stays). ``plot`` draws plots/ aside and renames it, and
refuses a folder it did not write (corrupted, truncated, from another problem) with one line
naming the file.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import stat
from pathlib import Path

import pytest

from armplan_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
REACH = ROOT / "problems" / "reach.yaml"
PNGS = ["bones.png", "clearance.png", "hand_path.png", "q.png", "qd.png", "qdd.png",
        "tau.png"]


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _one_line_error(rc: int, err: str, command: str, *needles: str) -> None:
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"armplan {command}: error: "), err
    for n in needles:
        assert n in lines[0], err


def _quick_problem(tmp_path: Path, robot: str | None = None) -> Path:
    """reach without simulation (a planned folder in about a second)."""
    text = REACH.read_text(encoding="utf-8") + "simulation:\n  enabled: false\n"
    if robot:
        text += f"robot: {robot}\n"
    p = tmp_path / "reach_quick.yaml"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    """An output folder of reach (no plots, no simulation): trajectory.csv + summary.json."""
    d = tmp_path_factory.mktemp("planned")
    rc, _, err = _run(["plan", str(_quick_problem(d)), "-o", str(d / "out"), "--quiet",
                       "--no-plots", "--no-viewer"])
    assert rc == 0, err
    return d / "out"


@pytest.fixture(scope="module")
def trajectory_csv(planned) -> Path:
    return planned / "trajectory.csv"


# --------------------------------------------------------------------------- destinations


def _writers(tmp_path: Path, traj: Path, dest: Path) -> list[tuple[str, list[str]]]:
    targets = tmp_path / "targets.csv"
    targets.write_text("x,y,z\n0.4,-0.25,1.05\n", encoding="utf-8")
    return [("robot", ["robot", "urdf", "-o", str(dest)]),
            ("ik", ["ik", "--chain", "right", "--targets", str(targets), "-o", str(dest)]),
            ("simulate", ["simulate", str(traj), "--out", str(dest), "--settle", "0"]),
            ("plan", ["plan", str(REACH), "-o", str(dest), "--quiet"])]


def test_destination_is_an_existing_folder(tmp_path, trajectory_csv):
    folder = tmp_path / "existing"
    folder.mkdir()
    for cmd, argv in _writers(tmp_path, trajectory_csv, folder)[:3]:
        rc, out, err = _run(argv)
        _one_line_error(rc, err, cmd, "is an existing folder, expected a file name")
        assert list(folder.iterdir()) == []


def test_destination_whose_parent_is_a_file(tmp_path, trajectory_csv):
    afile = tmp_path / "afile"
    afile.write_text("keep\n")
    for cmd, argv in _writers(tmp_path, trajectory_csv, afile / "sub" / "x"):
        rc, out, err = _run(argv)
        _one_line_error(rc, err, cmd, f"'{afile}' is a file")
        assert afile.read_text() == "keep\n"
    rc, out, err = _run(["plan", str(REACH), "-o", str(afile), "--quiet"])
    _one_line_error(rc, err, "plan", "is an existing file, expected a folder")


def _unwritable(tmp_path: Path) -> Path:
    """A folder this process cannot write in: a read-only folder, or /sys for root (root
    ignores permission bits; sysfs refuses new files even to root)."""
    if os.geteuid() != 0:
        ro = tmp_path / "readonly"
        ro.mkdir()
        ro.chmod(0o555)
        return ro
    if Path("/sys").is_dir():
        try:
            (Path("/sys") / "armplan-probe").touch()
        except OSError:
            return Path("/sys")
    pytest.skip("no folder that refuses writes to this user")


def test_destination_that_cannot_be_written(tmp_path, trajectory_csv):
    ro = _unwritable(tmp_path)
    for cmd, argv in _writers(tmp_path, trajectory_csv, ro / "out.x"):
        rc, out, err = _run(argv)
        _one_line_error(rc, err, cmd, f"cannot write in folder '{ro}'")
        assert "tracking" not in out  # simulate refused before simulating


def test_files_get_the_normal_mode(tmp_path, trajectory_csv):
    mask = os.umask(0o022)
    try:
        outs = {"robot": tmp_path / "r.urdf", "ik": tmp_path / "j.csv",
                "simulate": tmp_path / "sim.csv"}
        for cmd, argv in _writers(tmp_path, trajectory_csv, tmp_path / "x")[:3]:
            argv = [outs[cmd] if a == str(tmp_path / "x") else a for a in argv]
            rc, _, err = _run([str(a) for a in argv])
            assert rc == 0, err
            assert stat.S_IMODE(outs[cmd].stat().st_mode) == 0o644, cmd
        outs["robot"].chmod(0o640)  # a replaced file keeps its mode
        rc, _, err = _run(["robot", "urdf", "-o", str(outs["robot"])])
        assert rc == 0 and stat.S_IMODE(outs["robot"].stat().st_mode) == 0o640
    finally:
        os.umask(mask)


def test_plan_folder_and_its_files_get_the_normal_mode(planned):
    assert stat.S_IMODE(planned.stat().st_mode) == 0o777 & ~_current_umask()
    for f in planned.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~_current_umask(), f


def _current_umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m


def test_a_symlink_destination_is_followed(tmp_path):
    """Decision (README "Outputs"): -o LINK writes the file LINK points to, as the shell's '>'
    does; the link itself stays."""
    target = tmp_path / "real" / "robot.urdf"
    target.parent.mkdir()
    target.write_text("old\n")
    link = tmp_path / "link.urdf"
    link.symlink_to(target)
    rc, _, err = _run(["robot", "urdf", "-o", str(link)])
    assert rc == 0, err
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text().startswith("<?xml")
    assert sorted(p.name for p in target.parent.iterdir()) == ["robot.urdf"]  # no temp left


def test_a_special_file_is_written_not_replaced(tmp_path):
    if not Path("/dev/null").exists():
        pytest.skip("no /dev/null")
    rc, _, err = _run(["robot", "urdf", "-o", "/dev/null"])
    assert rc == 0, err
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


# --------------------------------------------------------------------------- plot DIR


def _corrupt(planned: Path, tmp_path: Path, name: str, edit) -> Path:
    d = tmp_path / name
    shutil.copytree(planned, d)
    edit(d)
    return d


def _summary_edit(fn):
    def edit(d: Path) -> None:
        s = json.loads((d / "summary.json").read_text())
        (d / "summary.json").write_text(json.dumps(fn(s)))
    return edit


def _drop(key):
    def fn(s):
        del s[key]
        return s
    return fn


CORRUPTIONS = {
    "invalid_json": (lambda d: (d / "summary.json").write_text("{bad"),
                     "summary.json:1: not valid JSON"),
    "empty_json": (lambda d: (d / "summary.json").write_text(""), "summary.json: empty file"),
    "binary_json": (lambda d: (d / "summary.json").write_bytes(bytes(range(128, 256)) * 4),
                    "summary.json:1: not valid UTF-8 text"),
    "list_json": (lambda d: (d / "summary.json").write_text("[1, 2]"),
                  "summary.json: expected a JSON object"),
    "no_joints": (_summary_edit(_drop("joints")), "summary.json: missing key 'joints'"),
    "no_limits": (_summary_edit(_drop("limits")), "summary.json: missing key 'limits'"),
    "no_hands": (_summary_edit(_drop("hands")), "summary.json: missing key 'hands'"),
    "joint_limit_missing": (_summary_edit(lambda s: {**s, "limits": {}}),
                            "summary.json: limits.waist_w1: missing"),
    "limit_not_number": (_summary_edit(lambda s: {**s, "limits": {
        **s["limits"], "waist_w1": {**s["limits"]["waist_w1"], "upper": "high"}}}),
        "summary.json: limits.waist_w1.upper: expected a number"),
    "joints_not_names": (_summary_edit(lambda s: {**s, "joints": 7}),
                         "summary.json: joints: expected a list of names"),
    "foreign_joint": (_summary_edit(lambda s: {**s, "joints": s["joints"] + ["elbow_z"],
                                               "limits": {**s["limits"], "elbow_z": {
                                                   k: 1.0 for k in ("lower", "upper",
                                                                    "velocity",
                                                                    "acceleration",
                                                                    "effort")}}}),
                      "trajectory.csv:1: missing column(s) elbow_z.q"),
    "empty_csv": (lambda d: (d / "trajectory.csv").write_text(""),
                  "trajectory.csv: empty CSV"),
    "binary_csv": (lambda d: (d / "trajectory.csv").write_bytes(b"\xff\xfe\x00" * 100),
                   "trajectory.csv:1: not valid UTF-8 text"),
    "header_only_csv": (lambda d: (d / "trajectory.csv").write_text(
        (d / "trajectory.csv").read_text().splitlines()[0] + "\n"),
        "trajectory.csv: no data rows"),
    "bad_sim_csv": (lambda d: (d / "sim.csv").write_text("t [s],x\n0,1\n"),
                    "sim.csv:1: missing column(s) waist_w1.e"),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_plot_of_a_corrupted_folder_is_one_line(name, planned, tmp_path):
    edit, needle = CORRUPTIONS[name]
    d = _corrupt(planned, tmp_path, name, edit)
    rc, out, err = _run(["plot", str(d)])
    _one_line_error(rc, err, "plot", needle)
    assert str(d) in err
    assert not (d / "plots").exists()
    assert [p for p in d.iterdir() if p.name.startswith(".")] == []


def test_plot_of_a_summary_from_another_problem(planned, tmp_path):
    """both_arms' summary (12 joints, two hands) beside reach's trajectory."""
    d = _corrupt(planned, tmp_path, "other", lambda d: None)
    s = json.loads((d / "summary.json").read_text())
    left = {j.replace("right", "left"): v for j, v in s["limits"].items() if "right" in j}
    s.update(joints=s["joints"] + sorted(left), limits={**s["limits"], **left},
             hands=["right_hand", "left_hand"])
    (d / "summary.json").write_text(json.dumps(s))
    rc, out, err = _run(["plot", str(d)])
    _one_line_error(rc, err, "plot", "trajectory.csv:1: missing column(s)",
                    "that summary.json names (a summary of another plan?)")


def test_plot_frames_are_bounded(planned):
    for bad in ("-5", "0", "1", "25", "200", "x"):
        rc, out, err = _run(["plot", str(planned), "--frames", bad])
        _one_line_error(rc, err, "plot", "--frames")


def test_plot_replaces_plots_whole_or_not_at_all(planned, tmp_path, monkeypatch):
    """An interrupt while drawing leaves the old plots/ untouched and nothing beside it."""
    from armplan.io import plots

    d = _corrupt(planned, tmp_path, "interrupted", lambda d: None)
    (d / "plots").mkdir()
    (d / "plots" / "old.png").write_bytes(b"old")
    calls = {"n": 0}

    def interrupted(path, *a, **k):  # two PNGs drawn, then Ctrl-C
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return _fake_png(path)

    monkeypatch.setattr(plots, "plot_joint_quantities",
                        lambda figures: [interrupted(f[0]) for f in figures])
    rc, out, err = _run(["plot", str(d)])
    assert rc == 130
    assert sorted(p.name for p in (d / "plots").iterdir()) == ["old.png"]
    assert sorted(p.name for p in d.iterdir()) == ["plots", "robot.urdf", "summary.json",
                                                    "trajectory.csv"]


def _fake_png(path, *a, **k) -> Path:
    """Stands in for a matplotlib figure where only the files matter (drawing them is
    tested by tests/test_pipeline.py)."""
    Path(path).write_bytes(b"\x89PNG fake")
    return Path(path)


def test_plot_of_a_custom_robot_folder_from_another_directory(tmp_path, monkeypatch):
    """robot_file is resolved against the output folder, not the current directory (the
    robot is loaded and its bones computed for real; the drawing is stubbed)."""
    from importlib import resources

    from armplan.io import plots

    for name in ("plot_joint_quantity", "plot_hand_path", "plot_bone_frames", "plot_tracking",
                 "plot_clearance"):
        monkeypatch.setattr(plots, name, _fake_png)
    monkeypatch.setattr(plots, "plot_joint_quantities",
                        lambda figures: [_fake_png(f[0]) for f in figures])
    proj = tmp_path / "project"
    (proj / "robots").mkdir(parents=True)
    (proj / "robots" / "mine.yaml").write_text(
        resources.files("armplan").joinpath("data/humanoid.yaml").read_text("utf-8"))
    prob = _quick_problem(proj, robot="robots/mine.yaml")
    monkeypatch.chdir(proj)
    rc, _, err = _run(["plan", prob.name, "-o", "out", "--quiet", "--no-plots"])
    assert rc == 0, err
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    rc, out, err = _run(["plot", str(proj / "out"), "--frames", "2"])
    assert rc == 0, err
    assert sorted(p.name for p in (proj / "out" / "plots").iterdir()) == PNGS
    assert out.splitlines() == [str(proj / "out" / "plots" / p) for p in
                                ["q.png", "qd.png", "qdd.png", "tau.png", "hand_path.png",
                                 "bones.png", "clearance.png"]]


def test_joint_figures_drawn_on_one_figure_match_one_by_one(tmp_path):
    """plot_joint_quantities updates one matplotlib figure from quantity to quantity: the
    PNGs must have the same pixels as figures drawn one at a time (plot_joint_quantity)."""
    import numpy as np
    from PIL import Image

    from armplan.io import plots

    rng = np.random.default_rng(17)
    t = np.linspace(0.0, 1.3, 1301)
    names = [f"joint_{i}" for i in range(3)]
    figs = []
    for k, (qty, unit) in enumerate((("q", "rad"), ("tau", "N m"))):  # built, then updated
        vals = np.sin(np.outer(t, rng.uniform(1, 9, 3)) + k) * rng.uniform(0.1, 3, 3)
        hi = rng.uniform(0.5, 4.0, 3)
        figs.append((qty, unit, vals, -hi, hi))
    one = plots.plot_joint_quantities([(tmp_path / f"a_{q}.png", t, v, names, q, u, lo, hi)
                                       for q, u, v, lo, hi in figs])
    assert [p.name for p in one] == [f"a_{q[0]}.png" for q in figs]
    for q, u, v, lo, hi in figs:
        plots.plot_joint_quantity(tmp_path / f"b_{q}.png", t, v, names, q, u, lo, hi)
        a = np.asarray(Image.open(tmp_path / f"a_{q}.png"))
        b = np.asarray(Image.open(tmp_path / f"b_{q}.png"))
        assert a.shape == b.shape and np.array_equal(a, b), q


def test_joint_figures_kept_background_matches_full_draws(tmp_path):
    """Four joint figures of 7 joints over a long motion (enveloped to PLOT_POINTS), the
    last over a shorter time (its time axes differ: the kept background of the panels is
    drawn again): the PNGs of one figure updated and partly redrawn have the pixels of full
    draws one at a time."""
    import numpy as np
    from PIL import Image

    from armplan.io import plots

    rng = np.random.default_rng(5)
    t = np.arange(7001) * 1e-3
    names = [f"joint_{i}" for i in range(7)]
    figs = []
    for k, (qty, unit) in enumerate((("q", "rad"), ("qd", "rad/s"), ("qdd", "rad/s^2"),
                                     ("tau", "N m"))):
        vals = np.sin(np.outer(t, rng.uniform(1, 9, 7)) + k) * rng.uniform(0.1, 3, 7)
        vals += 0.01 * rng.standard_normal(vals.shape)
        hi = rng.uniform(0.5, 4.0, 7)
        n = 5001 if qty == "tau" else t.size
        figs.append((qty, unit, t[:n], vals[:n], -hi, hi))
    plots.plot_joint_quantities([(tmp_path / f"a_{q}.png", tt, v, names, q, u, lo, hi)
                                 for q, u, tt, v, lo, hi in figs])
    for q, u, tt, v, lo, hi in figs:
        plots.plot_joint_quantity(tmp_path / f"b_{q}.png", tt, v, names, q, u, lo, hi)
        a = np.asarray(Image.open(tmp_path / f"a_{q}.png"))
        b = np.asarray(Image.open(tmp_path / f"b_{q}.png"))
        assert a.shape == b.shape and np.array_equal(a, b), q
