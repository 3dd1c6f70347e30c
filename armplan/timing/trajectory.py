"""A timed joint trajectory: what the timing stage hands to simulation and export."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from armplan.errors import InputError

if TYPE_CHECKING:  # annotations only: check imports this module
    from armplan.timing.check import LimitReport
    from armplan.timing.limits import LimitScaling

MAX_SAMPLES = 200_000
"""Most samples of a trajectory armplan samples, checks or writes (200 s at the default 1 ms;
trajectory.csv is about 300 bytes a row): a tiny output.sample_period over a long motion made
1.5 GB and ran over 90 s before."""


def sample_steps(T: float, dt: float, what: str = "output.sample_period") -> int:
    """Steps of ``dt`` s covering ``T`` s (at least 1); a one-line InputError naming ``what``
    when that makes more than :data:`MAX_SAMPLES` samples."""
    steps = max(1, int(math.ceil(T / dt - 1e-9))) if math.isfinite(T / dt) else -1
    if steps < 0 or steps + 1 > MAX_SAMPLES:
        n = f"{T / dt + 1:.3g}" if math.isfinite(T / dt) else "too many"
        raise InputError(f"the motion lasts {T:.6g} s: sampled every {dt:g} s that is {n} "
                         f"samples, more than the {MAX_SAMPLES} armplan samples and checks "
                         "(a longer sample period, or faster limits)", path=what)
    return steps


@dataclass(frozen=True)
class TimingReport:
    """What a timing method reports about the trajectory it produced.

    The figures every stage reads are fields: ``solve_time`` (s, wall clock of the method),
    ``limit_ratios`` (the 1 kHz check's :class:`armplan.timing.check.LimitReport`: the
    ratio to each limit per joint and kind, the worst joint and time), ``scaling`` (the limit
    scale factors the method applied, :class:`armplan.timing.limits.LimitScaling`),
    ``segment_ends_s`` (s; the end time of each move of a method that moves
    between segment ends, e.g. ruckig). Everything particular to one method (grid, solver,
    iterations, gains, ...) is in ``extras``, keyed as summary.json's ``timing`` block names
    it. A field the method did not report is None and left out of :meth:`as_dict`.
    """

    solve_time: float | None = None
    limit_ratios: LimitReport | None = None
    scaling: LimitScaling | None = None
    segment_ends_s: tuple[float, ...] | None = None
    extras: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    order: tuple[str, ...] = field(default=(), repr=False, compare=False)
    """The keys of :meth:`as_dict` in the order the method gave them (summary.json keeps it)."""

    @classmethod
    def of(cls, **figures: Any) -> "TimingReport":
        """The report of ``figures`` (a method's named results, in its order): the typed
        figures go to their fields, the others to ``extras``."""
        typed = {k: figures[k] for k in _TYPED if k in figures}
        if typed.get("segment_ends_s") is not None:
            typed["segment_ends_s"] = tuple(float(x) for x in typed["segment_ends_s"])
        extras = {k: v for k, v in figures.items() if k not in _TYPED}
        return cls(**typed, extras=MappingProxyType(extras), order=tuple(figures))

    def updated(self, **figures: Any) -> "TimingReport":
        """A copy with ``figures`` added or replaced (new keys after the existing ones)."""
        keys = self.order or (*_TYPED, *self.extras)
        mine = {k: getattr(self, k) if k in _TYPED else self.extras.get(k) for k in keys
                if k not in _TYPED or getattr(self, k) is not None or k in self.order}
        return TimingReport.of(**{**mine, **figures})

    def as_dict(self) -> dict[str, Any]:
        """Every figure by its summary.json name, in the method's order (records through
        their ``as_dict``)."""
        out: dict[str, Any] = {}
        keys = self.order or (*_TYPED, *self.extras)
        for k in keys:
            v = getattr(self, k) if k in _TYPED else self.extras.get(k)
            if k in _TYPED and v is None and k not in self.order:
                continue
            out[k] = list(v) if isinstance(v, tuple) else v.as_dict() if hasattr(
                v, "as_dict") else v
        return out


_TYPED = ("solve_time", "limit_ratios", "scaling", "segment_ends_s")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Uniformly sampled joint trajectory.

    t: (N,) s, starting at 0, step ``dt``; q, qd, qdd: (N, n) in rad, rad/s, rad/s^2;
    tau: (N, n) N m from the model's inverse dynamics (with friction), or None;
    s: (N,) path parameter at each sample when the trajectory follows a JointPath, else None.
    ``method`` names what produced it ("toppra", "ruckig", "casadi", ...); ``report`` is the
    method's :class:`TimingReport` (solve time, limit ratios, scaling, its own extras).
    """

    chain: str
    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray | None = None
    s: np.ndarray | None = None
    method: str = ""
    report: TimingReport = field(default_factory=TimingReport)

    @property
    def duration(self) -> float:
        """Duration in s."""
        return float(self.t[-1] - self.t[0])

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.shape[0] > 1 else 0.0

    @property
    def n(self) -> int:
        return self.q.shape[1]
