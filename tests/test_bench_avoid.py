"""``armplan bench avoid``: its figures are there and mean what they say (a few scenes; the
lead runs the full 100 and ``--quick``)."""

from __future__ import annotations

import io
import math

import pytest

pytest.importorskip("ompl")


def test_bench_avoid_prints_every_row_and_armplans_paths_are_proved(monkeypatch):
    from armplan_cli import bench_avoid, bench_avoid_trajopt

    monkeypatch.setattr(bench_avoid, "QUICK_SCENES", 3)
    # the trajectory optimization's row (bench_avoid_trajopt: three NLP solves) is left out
    monkeypatch.setattr(bench_avoid_trajopt, "run", lambda quick, out: {})
    out = io.StringIO()
    fig = bench_avoid.run(quick=True, seed=0, out=out)
    text = out.getvalue()
    assert fig["scenes"] == 3
    for key in ("armplan", "ompl_raw", "ompl_simplify"):
        s = fig[key]
        assert s["scenes"] == 3 and 0.0 <= s["success"] <= 1.0
        for k in ("median_s", "p95_s", "median_cpu_s", "median_length_rad"):
            assert math.isfinite(s[k]) and s[k] > 0, (key, k)
    # feasible scenes, a 2 s budget: armplan solves them (every point proved, so no
    # "proved" share is printed for it); the peers' paths are checked by the proof
    assert fig["armplan"]["success"] == 1.0 and not fig["armplan"]["failures"]
    assert 0.0 <= fig["ompl_raw"]["proved_margin"] <= fig["ompl_raw"]["proved_contact_free"]
    assert fig["armplan"]["median_length_rad"] < fig["ompl_raw"]["median_length_rad"]
    assert "median CPU" in text and "p95 wall" in text and "load average" in text
    assert ("roboplan RRT-Connect" in text) == ("roboplan" in fig)
    assert fig["qp"]["ratio_per_knot"] > 0 and "ms/knot" in text
