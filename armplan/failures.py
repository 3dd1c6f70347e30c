"""Why a planned motion fails its checks, as data.

A :class:`Failure` is one tolerance a planned (or checked) trajectory did not meet: a code, what
it concerns, the measured value against its limit with their unit, and when. Its
:attr:`~Failure.message` is built from those fields (the words summary.json's ``failures`` and
the console print), so tests and callers read the fields instead of parsing text. The
pipeline's :attr:`armplan.pipeline.PlanResult.failures` and ``armplan check`` hold these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

FailureCode = Literal["path_deviation", "position_limit", "limit", "collision",
                      "collision_more", "collision_between_samples", "tracking", "contact"]


@dataclass(frozen=True)
class Failure:
    """One check a motion failed.

    code: what kind of check (see :data:`FailureCode`):
      ``path_deviation``: the hand left the commanded path by ``value`` m (tolerance ``limit``
      m; ``subject``: the timing method that left it);
      ``position_limit``: joint ``subject`` leaves its position limits by ``value`` rad at
      ``time_s``;
      ``limit``: the 1 kHz check found |x| / limit of kind ``subject`` (velocity, acceleration,
      jerk, effort) at ``value`` against the tolerance ``limit`` (a ratio);
      ``collision``: pair ``subject`` at ``value`` m of clearance (negative: that deep) at
      ``time_s``, below its margin ``limit`` m (``detail``: first_time_s, last_time_s,
      nearest waypoint);
      ``collision_more``: ``value`` more pairs below their margin;
      ``collision_between_samples``: the shapes can move ``value`` m between two samples,
      more than the clearance left;
      ``tracking``, ``contact``: the simulation's verdicts (``detail["text"]``: the
      simulation's own sentence; ``subject``: the controller or "pybullet").
    """

    code: FailureCode
    subject: str = ""
    value: float | None = None
    limit: float | None = None
    time_s: float | None = None
    detail: dict[str, Any] = field(default_factory=dict)

    @property
    def unit(self) -> str:
        """The unit of ``value`` and ``limit``: "m", "rad", "ratio" or "" (a count or text)."""
        return {"path_deviation": "m", "position_limit": "rad", "limit": "ratio",
                "collision": "m", "collision_between_samples": "m"}.get(self.code, "")

    @property
    def message(self) -> str:
        """The failure in words (as summary.json and the console say it)."""
        c, v = self.code, self.value
        if c == "path_deviation":
            return (f"{self.subject} leaves the commanded path by up to {1e3 * v:.3f} mm "
                    f"(tolerance {1e3 * self.limit:g} mm); use timing.method toppra or casadi "
                    "to keep the path")
        if c == "position_limit":
            return (f"{self.subject} leaves its position limits by {v:.4g} rad at "
                    f"t = {self.time_s:.3f} s")
        if c == "limit":
            return f"{self.subject} reaches {v:.4f} x its limit (tolerance {self.limit})"
        if c == "collision":
            d = self.detail
            depth = f"{1e3 * -v:.1f} mm deep" if v < 0 else f"clearance {1e3 * v:.1f} mm"
            near = d.get("nearest_waypoint", "")
            return (f"collision: {self.subject} {depth} at t = {self.time_s:.3f} s (below the "
                    f"{1e3 * self.limit:g} mm margin from {d['first_time_s']:.3f} to "
                    f"{d['last_time_s']:.3f} s)" + (f", nearest waypoint {near}" if near else ""))
        if c == "collision_more":
            return f"collision: {int(v)} more pair(s) below the margin"
        if c == "collision_between_samples":
            return (f"collision: the shapes can move {1e3 * v:.1f} mm between two samples, "
                    "more than the clearance left: a contact could hide between samples "
                    "(raise the margin or sample finer)")
        return str(self.detail.get("text", c))

    def __str__(self) -> str:
        return self.message


def limit_failures(ratios: dict[str, float], kinds, tolerance: float) -> list[Failure]:
    """A ``limit`` failure for every kind of ``kinds`` whose ratio in ``ratios`` exceeds
    ``tolerance``."""
    return [Failure("limit", k, float(ratios[k]), tolerance) for k in kinds
            if ratios[k] > tolerance]


def messages(failures) -> list[str]:
    """The failures' messages, in order (summary.json's ``failures``)."""
    return [f.message for f in failures]
