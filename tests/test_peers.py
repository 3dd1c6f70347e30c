"""The benchmarks' peers (``.[peers]``: roboticstoolbox-python, drake) run whenever installed,
so their code paths cannot rot; skipped, with the reason, when the package is absent."""

from __future__ import annotations

import io

import numpy as np
import pytest

from armplan.model.kinematics import fk
from armplan.model.robot import default_robot


@pytest.fixture(scope="module")
def chain():
    return default_robot().chain("right")


def test_rtb_ik_peer_solves_by_armplans_rule(chain):
    pytest.importorskip("roboticstoolbox", reason="roboticstoolbox-python not installed "
                        "(optional extra .[peers])")
    from armplan_cli.bench_ik import peer_row, rtb_ik

    rng = np.random.default_rng(3)
    T = fk(chain, rng.uniform(chain.lower, chain.upper, (8, chain.n)))
    r = rtb_ik(chain, T)
    assert r["targets"] == 8
    assert r["success"] == 1.0  # seen 200/200 at RTB_TOL
    assert r["claimed_but_failed"] == 0
    assert r["successful_per_s"] > 0 and r["median_s"] > 0
    out = io.StringIO()
    fig = {"batch_successful_per_s": 1e4, "single_median_s": 1e-4}
    r2 = peer_row(chain, T[:2], fig, out)
    assert r2 is not None and r2["batch_speedup"] > 0
    assert "peer ik_LM" in out.getvalue() and "armplan / rtb" in out.getvalue()


def test_drake_toppra_peer_matches_armplan(chain):
    pytest.importorskip("pydrake", reason="drake not installed (optional extra .[peers])")
    from armplan.model.dynamics import Dynamics
    from armplan.timing.limits import TimingLimits
    from armplan_cli.bench_timing import bench_path
    from armplan_cli.peer_drake import compare, report

    dyn = Dynamics.from_robot(default_robot())
    _, jp = bench_path(chain, 0)
    lim = TimingLimits.from_chain(chain)
    rows = compare(jp, chain, dyn, lim, reps=1, grids=(60,))
    assert [r["limits"][:2] for r in rows] == ["ve", "+ "]
    for r in rows:
        # the same TOPP-RA problem: the same optimum (seen 6e-9 relative)
        assert r["drake_duration"] is not None
        assert r["rel_diff"] < 1e-6
        assert r["drake_time"] > 0 and r["armplan_time"] > 0
        # Drake's profile, resampled at 1 kHz: held at the grid points, up to a few % between
        assert max(r["drake_ratios"].values()) < 1.05
    # the torque row binds: slower than velocity + acceleration alone
    assert rows[1]["drake_duration"] > rows[0]["drake_duration"] * 1.01
    assert rows[1]["drake_ratios"]["effort"] > 0.99
    out = io.StringIO()
    report(jp, chain, dyn, lim, 1, out)
    assert "Drake's Toppra" in out.getvalue() and "failed" not in out.getvalue()


def test_roboplan_peer_sees_armplans_collisions_and_plans_a_bench_scene():
    pytest.importorskip("roboplan.rrt", reason="roboplan not installed (optional extra .[peers])")
    from armplan.collision import CollisionModel
    from armplan.path.jointplan import segments_clear
    from armplan_cli import bench_avoid
    from armplan_cli.peer_roboplan import RoboplanPeer

    robot = default_robot()
    peer = RoboplanPeer(robot, "right", margin=0.0)
    cm = CollisionModel(robot)
    rng = np.random.default_rng(4)
    lo = np.array([r.limits.lower for r in robot.joint_rows])
    hi = np.array([r.limits.upper for r in robot.joint_rows])
    Q = rng.uniform(lo, hi, (300, robot.nq))
    contact = cm.clearance(Q).min(axis=1) < 0
    assert 0 < contact.sum() < len(Q)
    # the same self-collision verdicts as armplan's pairs (seen 3000 of 3000)
    assert [peer.collides(q) for q in Q] == list(contact)
    obs, qa, qb, pc = bench_avoid.scenes(robot, 1, 0)[0]
    peer = RoboplanPeer(robot, "right", margin=bench_avoid.MARGIN)
    peer.set_obstacles(obs)
    P = peer.plan(qa, qb, 5.0, seed=0)
    assert P is not None and np.allclose(P[0], qa) and np.allclose(P[-1], qb)
    # contact-free at every point by armplan's proof (its own checks are discrete)
    assert segments_clear(P[:-1], P[1:], pc.proof_clearance, pc.pair_lipschitz, 0.0)[0].all()
