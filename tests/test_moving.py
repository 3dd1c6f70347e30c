"""MovingJoints: the one type for the joints that move, one hand's chain or both hands."""

import numpy as np
import pytest

from armplan.errors import InputError
from armplan.model.moving import BOTH, MovingJoints


def test_one_chain_and_both_hands(robot):
    right = MovingJoints(robot, "right")
    assert not right.both and right.chain is robot.chain("right")
    assert right.joint_names == tuple(robot.chain("right").joint_names) and right.n == 7
    assert right.tool_names == [robot.chain("right").tool_name]
    both = MovingJoints(robot, BOTH)
    assert both.both and both.chain is None and both.n == robot.nq
    assert both.joint_names == tuple(robot.joint_names)
    assert [c.name for c in both.chains] == ["right", "left"] == [c.name for c in both.hand_chains]
    rows = {r.name: r.limits for r in robot.joint_rows}
    np.testing.assert_array_equal(both.lower, [rows[j].lower for j in robot.joint_names])
    np.testing.assert_array_equal(right.upper, robot.chain("right").upper)
    with pytest.raises(InputError):
        both.parse_q(np.zeros(7))
    assert both.parse_q(np.zeros(robot.nq)).shape == (robot.nq,)


def test_an_arm_chains_hand_is_placed_through_the_waist(robot):
    arm = MovingJoints(robot, "right_arm")
    assert arm.n == 5 and [c.name for c in arm.hand_chains] == ["right"]


def test_an_unknown_chain_is_the_robots_own_error(robot):
    with pytest.raises(InputError) as exc:
        MovingJoints(robot, "tail")
    with pytest.raises(InputError) as ref:
        robot.chain("tail")
    assert str(exc.value) == str(ref.value)
