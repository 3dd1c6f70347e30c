"""The plots keep their content (issue 17 item 3: drawn faster, not emptier).

Every figure of an output folder is captured as it is saved and its artists are counted:
a panel per joint with its series and both limits, the hand path and speed, a bone frame per
column and view, the clearance series and margin, the tracking series. A planted limit
violation in a long 1 kHz series (one sample above the limit among 20,000) stays in the
drawn line (the min/max envelope keeps every peak) and in the panel's title. The figures
drawn by the plot workers (the way ``armplan plan`` draws them) have the same pixels as those
drawn in one process (``armplan plot``).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from armplan.io import plots
from armplan.io.plotset import make_plots

ROOT = Path(__file__).resolve().parents[1]
REACH = ROOT / "problems" / "reach.yaml"
FRAMES = 4


def _figure_record(fig) -> dict:
    """What a figure shows: per visible axes its lines (x, y data), titles and labels."""
    axes = []
    for ax in fig.axes:
        if not ax.get_visible() or (not ax.axison and ax.name != "3d"):  # a spare panel
            continue
        axes.append({"name": ax.name, "title": ax.get_title(),
                     "xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(),
                     "ylim": ax.get_ylim(),
                     "lines": [(np.asarray(ln.get_xdata(), float),
                                np.asarray(ln.get_ydata(), float), ln.get_linestyle())
                               for ln in ax.lines],
                     "legend": [t.get_text() for t in ax.get_legend().get_texts()]
                     if ax.get_legend() else []})
    return {"suptitle": fig._suptitle.get_text() if fig._suptitle else "", "axes": axes}


@pytest.fixture
def captured(monkeypatch) -> dict[str, dict]:
    """Figure records by PNG name, taken as each PNG is saved."""
    seen: dict[str, dict] = {}
    save = plots.save_figure

    def record(fig, path, **kw):
        seen[Path(path).name] = _figure_record(fig)
        save(fig, path, **kw)

    monkeypatch.setattr(plots, "save_figure", record)
    return seen


@pytest.fixture(scope="module")
def planned_sim(tmp_path_factory) -> Path:
    """reach planned with its simulation, without plots or viewer."""
    import contextlib
    import io

    from armplan_cli.main import main

    d = tmp_path_factory.mktemp("plotted") / "out"
    with contextlib.redirect_stderr(io.StringIO()):
        rc = main(["plan", str(REACH), "-o", str(d), "--quiet", "--no-plots", "--no-viewer"])
    assert rc == 0
    return d


def test_every_figure_of_a_folder_keeps_its_series(planned_sim, tmp_path, captured):
    import json

    d = tmp_path / "out"
    shutil.copytree(planned_sim, d)
    made = make_plots(d, frames=FRAMES)
    summary = json.loads((d / "summary.json").read_text())
    joints = summary["joints"]
    assert [p.name for p in made] == ["q.png", "qd.png", "qdd.png", "tau.png", "hand_path.png",
                                      "bones.png", "clearance.png", "tracking.png"]
    n_samples = summary["samples"]
    for qty in ("q", "qd", "qdd", "tau"):
        rec = captured[f"{qty}.png"]
        assert rec["suptitle"].startswith(f"{qty} against time")
        assert len(rec["axes"]) == len(joints), qty  # one panel per joint, the spare one off
        for ax, j in zip(rec["axes"], joints):
            assert ax["title"].startswith(j) and ax["ylabel"].startswith(f"{qty} [")
            (t, v, ls), lo, hi = ax["lines"][0], ax["lines"][1], ax["lines"][2]
            assert ls == "-" and lo[2] == "--" and hi[2] == "--"
            assert t.shape[0] == n_samples  # 806 samples: drawn as they are
            assert lo[1][0] < hi[1][0]
            if qty != "q":  # the symmetric limit fixes the range
                assert ax["ylim"] == pytest.approx((1.15 * lo[1][0], 1.15 * hi[1][0]))
        assert sum(a["xlabel"] == "t [s]" for a in rec["axes"]) == 2  # the bottom of each column
    hp = captured["hand_path.png"]
    assert [a["name"] for a in hp["axes"]] == ["3d", "rectilinear"]
    assert hp["axes"][0]["legend"] == ["right_hand"] and hp["axes"][1]["legend"] == ["right_hand"]
    assert "max deviation" in hp["axes"][0]["title"]
    bones = captured["bones.png"]
    assert len(bones["axes"]) == 2 * FRAMES
    assert all(len(a["lines"]) == 3 for a in bones["axes"])  # hand path, outlines, bones
    cl = captured["clearance.png"]["axes"][0]
    assert cl["legend"][0] == "self" and cl["legend"][-1].startswith("margin")
    assert len(cl["lines"]) == 3 and cl["lines"][0][0].shape[0] == n_samples
    tr = captured["tracking.png"]["axes"]
    assert [len(a["lines"]) for a in tr] == [len(joints), 1, len(joints) + 2]
    assert tr[2]["ylim"] == pytest.approx((-1.15, 1.15))


def test_a_planted_limit_violation_stays_visible(tmp_path, captured):
    """20,000 samples (20 s at 1 kHz) enveloped to at most PLOT_POINTS: one sample at 1.3x
    the limit, and a dip to -1.2x, stay in the line and in the title's peak."""
    rng = np.random.default_rng(3)
    t = np.arange(20_000) * 1e-3
    v = 0.5 * np.sin(np.outer(t, [0.7, 1.1])) + 0.01 * rng.standard_normal((t.size, 2))
    v[12_345, 0] = 1.3
    v[4_321, 1] = -1.2
    hi = np.array([1.0, 1.0])
    plots.plot_joint_quantity(tmp_path / "qd.png", t, v, ["a", "b"], "qd", "rad/s", -hi, hi)
    rec = captured["qd.png"]
    line_a = rec["axes"][0]["lines"][0]
    line_b = rec["axes"][1]["lines"][0]
    assert line_a[0].shape[0] <= plots.PLOT_POINTS + 2  # enveloped
    assert line_a[1].max() == 1.3 and line_b[1].min() == -1.2  # the peaks are drawn
    assert np.all(np.diff(line_a[0]) >= 0)  # in time order
    assert line_a[0][np.argmax(line_a[1])] == t[12_345]  # at their time
    assert "peak 130 % of limit" in rec["axes"][0]["title"]
    assert "peak 120 % of limit" in rec["axes"][1]["title"]
    assert rec["axes"][0]["ylim"][1] == pytest.approx(1.15)  # the violation inside the view


def test_workers_draw_the_same_pixels(planned_sim, tmp_path):
    """Figures drawn by the plot workers (as armplan plan draws them: the workers read the
    folder's files themselves) and in this process (as armplan plot does): the same PNGs,
    pixel for pixel (two of the joint figures and the tracking figure, to keep it short)."""
    from PIL import Image

    from armplan.io.plotpool import plot_pool
    from armplan.io.plotset import PendingPlots, PlotFolder, draw_joints, draw_tracking

    jobs = [(draw_joints, (("qdd", "tau"),)), (draw_tracking, ())]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with plot_pool(2) as pool:
        if pool is None:
            pytest.skip("no plot workers on this platform (fork)")
        via_pool = PendingPlots().submit(PlotFolder(planned_sim, FRAMES), tmp_path / "a", jobs,
                                         pool).wait()
    here = PendingPlots().submit(PlotFolder(planned_sim, FRAMES), tmp_path / "b", jobs).wait()
    assert [p.name for p in via_pool] == [p.name for p in here] == ["qdd.png", "tau.png",
                                                                   "tracking.png"]
    for p, q in zip(via_pool, here):
        x, y = np.asarray(Image.open(p)), np.asarray(Image.open(q))
        assert x.shape == y.shape and np.array_equal(x, y), p.name


def _stock(seconds: float) -> tuple[int, list[tuple]]:
    """(pid, the keys of the worker's skeletons), after ``seconds`` of sleep (so that both
    workers take one)."""
    import os
    import time

    time.sleep(seconds)
    return os.getpid(), sorted(plots.STOCK.keys())


def test_figures_built_ahead_have_the_same_pixels(planned_sim, tmp_path):
    """armplan plan has every figure's skeleton built while it plans (prepare_figures): each
    worker has them (built before the second is forked), the worker that draws a figure takes
    its skeleton, and the figures drawn into them have the pixels of figures built when drawn
    (as armplan plot does)."""
    import json

    from PIL import Image

    from armplan.io.plotpool import plot_pool
    from armplan.io.plotset import (SIM_JOBS, TRAJECTORY_JOBS, PendingPlots, PlotFolder,
                                    prepare_figures)

    joints = json.loads((planned_sim / "summary.json").read_text())["joints"]
    jobs = TRAJECTORY_JOBS + SIM_JOBS
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with plot_pool(2) as pool:
        if pool is None:
            pytest.skip("no plot workers on this platform (fork)")
        prepare_figures(pool, len(joints), FRAMES)
        stocks = [f.result() for f in [pool.submit(_stock, 0.5) for _ in range(2)]]
        via_pool = PendingPlots().submit(PlotFolder(planned_sim, FRAMES), tmp_path / "a", jobs,
                                         pool).wait()
        after = [f.result() for f in [pool.submit(_stock, 0.5) for _ in range(2)]]
    assert len({pid for pid, _ in stocks}) == 2
    want = sorted([plots.joint_key(len(joints), True), plots.bones_key(FRAMES),
                   plots.HAND_PATH_KEY, plots.CLEARANCE_KEY, plots.TRACKING_KEY])
    assert [keys for _, keys in stocks] == [want, want]
    for key in want:  # the worker that drew a figure took its skeleton
        assert sum(key not in keys for _, keys in after) == 1, key
    assert plots.STOCK.keys() == []  # none here: these are built when drawn
    here = PendingPlots().submit(PlotFolder(planned_sim, FRAMES), tmp_path / "b", jobs).wait()
    assert [p.name for p in via_pool] == [p.name for p in here] == [
        "q.png", "qd.png", "qdd.png", "tau.png", "hand_path.png", "bones.png", "clearance.png",
        "tracking.png"]
    for p, q in zip(via_pool, here):
        x, y = np.asarray(Image.open(p)), np.asarray(Image.open(q))
        assert x.shape == y.shape and np.array_equal(x, y), p.name
