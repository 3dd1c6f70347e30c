"""The joints that move: one hand's chain, or both hands (every robot joint).

:class:`MovingJoints` is what the pipeline hands to the timing and simulation stages (and
what ``armplan simulate``/``check`` build from a trajectory's ``chain`` column): the chains
that carry the planned hands, the joints in the order of the trajectory's columns, their tool
frames and limits. ``name`` is the label the path, trajectory and outputs carry: a chain's
name, or :data:`BOTH` for the two-hand case (12 joints in ``robot.joint_names`` order, one
shared waist).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from armplan.errors import InputError
from armplan.model.robot import Chain, Robot

BOTH = "both"
"""The ``chain`` label of a two-hand path or trajectory (every robot joint)."""

HANDS = ("right", "left")
"""The chains of the two hands, in the order both-hand figures list them."""


@dataclass(frozen=True, eq=False)
class MovingJoints:
    """The moving joints of ``robot``: chain ``name``, or both hands (``name == BOTH``)."""

    robot: Robot
    name: str

    @classmethod
    def of(cls, robot: Robot, chain: Chain | str | None) -> "MovingJoints":
        """The moving joints of ``chain`` (a Chain of ``robot`` or its name), or of both hands
        (None or :data:`BOTH`: every robot joint)."""
        if chain is None:
            return cls(robot, BOTH)
        return cls(robot, chain if isinstance(chain, str) else chain.name)

    def __post_init__(self) -> None:
        if self.name != BOTH:
            self.robot.chain(self.name)  # the robot's own error for an unknown chain

    @property
    def both(self) -> bool:
        """Both hands: every robot joint moves."""
        return self.name == BOTH

    @property
    def chain(self) -> Chain | None:
        """The one moving chain; None for both hands (what the timing solvers take as "all
        robot joints")."""
        return None if self.both else self.robot.chain(self.name)

    @cached_property
    def chains(self) -> tuple[Chain, ...]:
        """The chains whose tool frames are planned: the one chain, or right and left."""
        if self.both:
            return tuple(self.robot.chain(s) for s in HANDS if s in self.robot.chain_names)
        return (self.robot.chain(self.name),)

    @cached_property
    def hand_chains(self) -> tuple[Chain, ...]:
        """For each moving hand, the robot chain that reaches its tool with the most joints
        (an arm-only chain's hand is placed through the waist too)."""
        if self.both:
            return self.chains
        chain = self.chains[0]
        best = chain
        for name in self.robot.chain_names:
            c = self.robot.chain(name)
            if c.tool_name == chain.tool_name and set(chain.joint_names) <= set(c.joint_names) \
                    and c.n > best.n:
                best = c
        return (best,)

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        """The moving joints, in the order of the trajectory's columns."""
        if self.both:
            return tuple(self.robot.joint_names)
        return tuple(self.chains[0].joint_names)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def tool_names(self) -> list[str]:
        """The tool frames of the moving hands."""
        return [c.tool_name for c in self.chains]

    def _limit(self, key: str) -> np.ndarray:
        rows = {r.name: r.limits for r in self.robot.joint_rows}
        return np.array([getattr(rows[j], key) for j in self.joint_names], dtype=float)

    @property
    def lower(self) -> np.ndarray:
        """(n,) rad."""
        return self._limit("lower")

    @property
    def upper(self) -> np.ndarray:
        """(n,) rad."""
        return self._limit("upper")

    @property
    def velocity(self) -> np.ndarray:
        """(n,) rad/s."""
        return self._limit("velocity")

    def parse_q(self, values, what: str = "q") -> np.ndarray:
        """(n,) finite values as an array, else an InputError naming ``what``."""
        if not self.both:
            return self.chains[0].parse_q(values, what)
        q = np.asarray(values, dtype=float).ravel()
        if q.shape != (self.n,):
            raise InputError(f"both hands move the robot's {self.n} joints "
                             f"({', '.join(self.joint_names)}), got {q.shape[0]} values",
                             path=what)
        if not np.all(np.isfinite(q)):
            raise InputError("values must be finite numbers", path=what)
        return q
