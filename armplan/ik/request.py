"""IK requests and answers: :class:`IKResult` (one target), :class:`IKBatchResult` (N targets)
and the checks of the caller's positions (m), rotations (3x3), seeds (rad) and weights, which
raise :class:`~armplan.errors.InputError` for malformed input.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal

import numpy as np

from armplan.errors import InputError
from armplan.model.robot import Chain


PRIORITIES = ("position", "orientation")


@dataclass(frozen=True)
class IKFailure:
    """Why an IK request failed, as data; :attr:`message` is built from the fields.

    code: ``"unreachable"`` (the closest pose found misses the target by ``position_m`` m and
    ``rotation_rad`` rad; rotation_rad None for a position-only target), ``"outside_limits"``
    (the closest pose found breaks a joint limit; the misses are its residuals), or
    ``"axis_unreachable"`` (an axis target: at this position the axis comes at best
    ``rotation_rad`` rad from the commanded direction).
    """

    code: Literal["unreachable", "outside_limits", "axis_unreachable"]
    position_m: float
    rotation_rad: float | None = None

    @property
    def message(self) -> str:
        if self.code == "outside_limits":
            return "closest pose found is outside the joint limits"
        if self.code == "axis_unreachable":
            return (f"unreachable: at this position the axis comes at best "
                    f"{math.degrees(self.rotation_rad or 0.0):.3g} deg from the direction")
        return f"unreachable by {self.position_m:.3g} m" + (
            "" if self.rotation_rad is None else f" / {math.degrees(self.rotation_rad):.3g} deg")

    def __str__(self) -> str:
        return self.message


class IKCode(IntEnum):
    """The outcome of one target of a batch (:attr:`IKBatchResult.failure`): solved, or the
    :attr:`IKFailure.code` of its failure."""

    SOLVED = 0
    UNREACHABLE = 1
    OUTSIDE_LIMITS = 2
    AXIS_UNREACHABLE = 3

    @property
    def failure_code(self) -> str:
        """The :attr:`IKFailure.code` ("unreachable", ...); "" for SOLVED."""
        return "" if self is IKCode.SOLVED else self.name.lower()


def ik_failure(code: int, position_m: float, rotation_rad: float) -> IKFailure | None:
    """The :class:`IKFailure` of an :class:`IKCode` and its shortfalls (rotation_rad NaN: a
    position-only target); None for SOLVED."""
    c = IKCode(int(code))
    if c is IKCode.SOLVED:
        return None
    rot = float(rotation_rad)
    return IKFailure(c.failure_code, float(position_m), None if math.isnan(rot) else rot)


@dataclass(frozen=True)
class GivenUp:
    """What a 5-DOF full-pose solve sacrificed to keep the other part of the pose:
    ``component`` ``"orientation"`` (missed by ``amount`` rad, position kept) or
    ``"position"`` (missed by ``amount`` m, orientation kept); :attr:`message` from the fields."""

    component: Literal["orientation", "position"]
    amount: float

    @property
    def message(self) -> str:
        if self.component == "orientation":
            return f"orientation by {math.degrees(self.amount):.3g} deg (position kept)"
        return f"position by {self.amount:.3g} m (orientation kept)"

    def __str__(self) -> str:
        return self.message


@dataclass
class IKResult:
    """The answer to one IK request.

    q (n,) rad, chain joint order; success (bool, see the module docstring); method
    ``"analytic"`` or ``"numeric"``; pos_err (m) and rot_err (rad): FK(q) against the target
    (rot_err 0 for a position-only target); within_limits; iterations (numerical iterations,
    or closed-form candidates evaluated); time_s (s); failure: why it failed
    (:class:`IKFailure`, None on success; :attr:`reason` is its message); solutions: all
    closed-form solutions inside the limits when asked (``all_solutions=True``; for a 7-DOF
    chain those at the chosen free value); singular: flags among "waist", "shoulder",
    "elbow"; gave_up: what a 5-DOF full-pose solve sacrificed and by how much
    (:class:`GivenUp`, None if nothing; :attr:`given_up` is its message); free_parameter: the
    free value used (waist_w2 q in rad for a 7-DOF pose, the swivel angle in rad for an arm
    position target), else None.
    """

    q: np.ndarray
    success: bool
    method: Literal["analytic", "numeric"]
    pos_err: float
    rot_err: float
    within_limits: bool
    iterations: int
    time_s: float
    failure: IKFailure | None = None
    solutions: list[np.ndarray] = field(default_factory=list)
    singular: list[str] = field(default_factory=list)
    gave_up: GivenUp | None = None
    free_parameter: float | None = None

    @property
    def reason(self) -> str:
        """Why it failed, in words ("" on success)."""
        return "" if self.failure is None else self.failure.message

    @property
    def given_up(self) -> str:
        """What a 5-DOF full-pose solve gave up, in words ("" if nothing)."""
        return "" if self.gave_up is None else self.gave_up.message


@dataclass
class IKBatchResult:
    """Answers to N IK requests: q (N, n) rad, success (N,), method (N,) str ("analytic" /
    "numeric"), pos_err (N,) m, rot_err (N,) rad, within_limits (N,), free_parameter (N,)
    (NaN where none), iterations (N,), time_s (s, whole batch).

    The outcomes as data: ``failure`` (N,) int8 :class:`IKCode` values (SOLVED where solved),
    ``shortfall_m`` (N,) m and ``shortfall_rad`` (N,) rad, by how much the closest pose found
    misses a failed target (0 where solved; ``shortfall_rad`` NaN for a position-only target).
    :meth:`failure_at` gives target i's :class:`IKFailure`, :attr:`reason` the messages.
    """

    q: np.ndarray
    success: np.ndarray
    method: np.ndarray
    pos_err: np.ndarray
    rot_err: np.ndarray
    within_limits: np.ndarray
    failure: np.ndarray
    shortfall_m: np.ndarray
    shortfall_rad: np.ndarray
    free_parameter: np.ndarray
    iterations: np.ndarray
    time_s: float

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def failure_at(self, i: int) -> IKFailure | None:
        """Why target ``i`` failed (None where it was solved)."""
        return ik_failure(self.failure[i], self.shortfall_m[i], self.shortfall_rad[i])

    @property
    def reason(self) -> np.ndarray:
        """(N,) str: each failed target's :attr:`IKFailure.message`, "" where solved."""
        bad = np.flatnonzero(self.failure != IKCode.SOLVED)
        if not bad.size:
            return np.full(len(self), "")
        out = np.full(len(self), "", dtype=object)
        for i in bad:
            out[i] = self.failure_at(int(i)).message
        return out.astype(str)


# --------------------------------------------------------------------------- input checks

def check_positions(P, what: str) -> np.ndarray:
    try:
        P = np.asarray(P, dtype=float)
    except (TypeError, ValueError):
        raise InputError("expected numbers", path=what) from None
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputError(f"expected shape (N, 3) m, got {P.shape}", path=what)
    if not np.all(np.isfinite(P)):
        raise InputError("values must be finite numbers", path=what)
    return P


def check_rotations(R, N: int, what: str) -> np.ndarray:
    try:
        R = np.asarray(R, dtype=float)
    except (TypeError, ValueError):
        raise InputError("expected numbers", path=what) from None
    if R.shape != (N, 3, 3):
        raise InputError(f"expected shape ({N}, 3, 3), got {R.shape}", path=what)
    if not np.all(np.isfinite(R)):
        raise InputError("values must be finite numbers", path=what)
    # |R^T R - I| (max entry) and det R, written out on the nine entries (batched 3x3
    # matmul, einsum and np.linalg.det are slow for small matrices).
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = np.ascontiguousarray(R.reshape(N, 9).T)
    err = np.abs(r0 * r0 + r3 * r3 + r6 * r6 - 1.0)
    for e in (r1 * r1 + r4 * r4 + r7 * r7 - 1.0, r2 * r2 + r5 * r5 + r8 * r8 - 1.0,
              r0 * r1 + r3 * r4 + r6 * r7, r0 * r2 + r3 * r5 + r6 * r8,
              r1 * r2 + r4 * r5 + r7 * r8):
        np.maximum(err, np.abs(e), out=err)
    det = r0 * (r4 * r8 - r5 * r7) - r1 * (r3 * r8 - r5 * r6) + r2 * (r3 * r7 - r4 * r6)
    bad = (err > 1e-6) | (det < 0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputError(f"not a rotation matrix (|R^T R - I| = {err[i]:.2g}, det = "
                         f"{det[i]:.3g}) at target {i}", path=what)
    # Snap to the nearest rotation (SVD) so tiny input noise is not counted as error.
    noisy = err > 1e-13
    if np.any(noisy):
        R = R.copy()
        U, _, Vt = np.linalg.svd(R[noisy])
        R[noisy] = U @ Vt
    return R


def check_seeds(chain: Chain, S, N: int, what: str) -> np.ndarray:
    try:
        S = np.asarray(S, dtype=float)
    except (TypeError, ValueError):
        raise InputError("expected numbers", path=what) from None
    if S.ndim == 1:
        S = np.broadcast_to(S, (N, S.shape[0]))
    if S.shape != (N, chain.n):
        raise InputError(f"chain '{chain.name}' has {chain.n} joints "
                         f"({', '.join(chain.joint_names)}); seeds have shape {S.shape}",
                         path=what)
    if not np.all(np.isfinite(S)):
        raise InputError("values must be finite numbers", path=what)
    return np.array(S)


def parse_weights(weights) -> tuple[float, float, float] | None:
    if weights is None:
        return None
    if isinstance(weights, Mapping):
        unknown = set(weights) - {"position", "orientation", "posture"}
        if unknown:
            raise InputError(f"unknown weight(s) {', '.join(sorted(unknown))}; expected "
                             "position, orientation, posture", path="weights")
        w = (weights.get("position", 1.0), weights.get("orientation", 1.0),
             weights.get("posture", 1e-4))
    elif isinstance(weights, Sequence) and len(weights) in (2, 3):
        w = tuple(weights) + ((1e-4,) if len(weights) == 2 else ())
    else:
        raise InputError("expected a mapping {position, orientation, posture} or 2-3 numbers",
                         path="weights")
    try:
        w = tuple(float(x) for x in w)
    except (TypeError, ValueError):
        raise InputError("weights must be numbers", path="weights") from None
    if not all(math.isfinite(x) and x >= 0 for x in w) or w[0] + w[1] == 0:
        raise InputError("weights must be finite, non-negative, position + orientation > 0",
                         path="weights")
    return w  # type: ignore[return-value]
