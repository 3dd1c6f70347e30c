"""Reachable targets are reached (issue 20, "a false unreachable"): FK poses of seeded random
configurations inside the joint limits (with a margin) are all solved by the closed form.

The cause of the issue's false "unreachable": the target's feasible set of the free joint
waist_w2 was an interval 5.3e-4 rad wide (elbow nearly straight, right_elbow_b = -0.00086
rad), narrower than a cell of the 480-cell grid (2.2e-3 rad), on a branch whose violation has a
sharp dip there while the zoom started from the least violating w2 of another branch. The
search now zooms into each branch's lowest local minima of the grid's violation as well
(armplan.ik.freejoint._zoom_branch_minima): 37 of 200,000 such targets were unsolved before,
none after (seed 7, margin 1 deg).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from armplan.ik import solve_ik, solve_ik_batch
from armplan.model.kinematics import fk, fk_rp, rotation_angle
from armplan.model.robot import default_robot

ROBOT = default_robot()
MARGIN = math.radians(1.0)  # rad inside every joint limit
POS_TOL, ROT_TOL = 1e-6, 1e-6  # m, rad: what "reached" means (armplan bench ik's rule)
ISSUE_Q = np.array([-0.1108, -0.4256, -0.5674, 0.5923, -0.6084, -0.00086, -1.8021])


def _unsolved(chain, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    Q = rng.uniform(chain.lower + MARGIN, chain.upper - MARGIN, (n, chain.n))
    T = fk(chain, Q)
    res = solve_ik_batch(chain, T[:, :3, 3], T[:, :3, :3], numeric_fallback=False)
    R, p = fk_rp(chain, res.q)
    ok = (np.linalg.norm(p - T[:, :3, 3], axis=1) < POS_TOL) & \
        (rotation_angle(R, T[:, :3, :3]) < ROT_TOL) & chain.within_limits(res.q) & res.success
    return Q[~ok]


def test_the_issue_target_is_reached():
    chain = ROBOT.chain("right")
    T = fk(chain, ISSUE_Q)
    res = solve_ik(chain, T[:3, 3], T[:3, :3], numeric_fallback=False)
    assert res.success and res.method == "analytic", res.reason
    assert res.pos_err < POS_TOL and res.rot_err < ROT_TOL and res.within_limits


def test_seeded_fk_targets_are_all_reached():
    bad = _unsolved(ROBOT.chain("right"), 20_000, seed=7)
    assert bad.shape[0] == 0, bad[:5]


@pytest.mark.slow
@pytest.mark.parametrize("name,seed", [("right", 7), ("right", 8), ("left", 9)])
def test_seeded_fk_targets_are_all_reached_200k(name, seed):
    bad = _unsolved(ROBOT.chain(name), 200_000, seed=seed)
    assert bad.shape[0] == 0, bad[:5]


def test_position_only_batches_are_chunked_without_changing_results(monkeypatch):
    """Chunks (of 64 here; 4096 in use) give the same answers as one piece."""
    from armplan.ik import api

    chain = ROBOT.chain("right")
    rng = np.random.default_rng(3)
    P = fk(chain, rng.uniform(chain.lower, chain.upper, (300, chain.n)))[:, :3, 3]
    whole = solve_ik_batch(chain, P, numeric_fallback=False)
    monkeypatch.setattr(api, "POSITION_CHUNK", 64)
    parts = solve_ik_batch(chain, P, numeric_fallback=False)
    np.testing.assert_array_equal(parts.q, whole.q)
    np.testing.assert_array_equal(parts.success, whole.success)
    np.testing.assert_array_equal(parts.free_parameter, whole.free_parameter)


@pytest.mark.slow
def test_position_only_batch_memory_is_bounded():
    """20,000 position-only targets in a child limited to 1 GiB of address space (peak RSS
    0.94 GB in one piece before the chunks, 0.28 GB after)."""
    import resource
    import subprocess
    import sys

    code = ("import numpy as np\n"
            "from armplan.model.robot import default_robot\n"
            "from armplan.model.kinematics import fk\n"
            "from armplan.ik import solve_ik_batch\n"
            "c = default_robot().chain('right')\n"
            "Q = np.random.default_rng(1).uniform(c.lower, c.upper, (20000, 7))\n"
            "r = solve_ik_batch(c, fk(c, Q)[:, :3, 3], numeric_fallback=False)\n"
            "print(r.success.mean())\n")

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))

    r = subprocess.run([sys.executable, "-c", code], preexec_fn=limit, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-500:]
    assert float(r.stdout) > 0.99
