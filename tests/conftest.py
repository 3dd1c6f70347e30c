"""Fixtures shared by the test modules: the bundled robot and its Pinocchio model, built once
per session."""

from __future__ import annotations

import pytest

from armplan.model.dynamics import Dynamics
from armplan.model.robot import default_robot


@pytest.fixture(scope="session")
def robot():
    return default_robot()


@pytest.fixture(scope="session")
def dyn(robot):
    return Dynamics.from_robot(robot)
