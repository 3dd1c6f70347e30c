"""Joint-space controllers: the paper's computed-torque law (eq 24-26) and a PD baseline.

The paper's partitioned control (S. Parasuraman, eq 22-26)::

    tau   = alpha tau' + beta,      alpha = M(q),   beta = V(q, qd) + G(q) + F(q, qd)
    tau'  = qdd_d + Kv e' + Kp e,   e = q_d - q

``alpha`` and ``beta`` come from the controller's *model* (:class:`JointModel`), which may
differ from the simulated plant. ``alpha tau' + beta`` is evaluated with one recursive
Newton-Euler pass, ``rnea(q, qd, tau') = M(q) tau' + V(q, qd) + G(q)``, plus ``F(qd)``; this
is the same number as forming M and multiplying (tested), at a third of the cost.

Optional integral action (``Ki``, 0 by default = exactly the paper's law) adds ``Ki * int e dt``
to ``tau'``; it removes the steady part of a model error (an unmodelled payload, a heavier
link). With Ki the error dynamics are ``s^3 + Kv s^2 + Kp s + Ki`` per joint, stable for
``0 <= Ki < Kp Kv`` (Routh-Hurwitz), which :class:`Gains` enforces.

Every controller saturates its output at the joint effort limits (N m) and counts saturated
steps per joint. q in rad, qd in rad/s, torques in N m; all vectors are in the order of the
model's ``joint_names`` (Pinocchio's joint order).
"""

from __future__ import annotations

import abc
import logging
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from armplan.errors import InputError
from armplan.model.dynamics import Dynamics

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

_rnea = pin.rnea

DEFAULT_OMEGA = 20.0
"""Default closed-loop natural frequency, rad/s (Kp = 400 1/s^2, Kv = 40 1/s at zeta = 1)."""


# --------------------------------------------------------------------------- model

@dataclass(eq=False)
class JointModel:
    """A rigid-body model over a set of actuated joints, as a controller (or plant) sees it.

    ``model`` is a Pinocchio model whose configuration is exactly these joints (robot joints
    listed in ``locked`` are welded at the given angle, rad, with their links' inertia merged
    into the parent). Per-joint arrays (n,) in ``joint_names`` order: friction ``viscous``
    (N m s/rad), ``coulomb`` (N m), ``smoothing`` (rad/s), ``effort`` (N m), ``lower``/``upper``
    (rad).
    """

    model: pin.Model
    joint_names: tuple[str, ...]
    viscous: np.ndarray
    coulomb: np.ndarray
    smoothing: np.ndarray
    effort: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    locked: dict[str, float] = field(default_factory=dict)
    data: pin.Data = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.data = self.model.createData()

    @classmethod
    def from_dynamics(cls, dyn: Dynamics, locked: dict[str, float] | None = None
                      ) -> "JointModel":
        """The model of ``dyn`` (its mass variant included) with ``locked`` joints welded."""
        locked = dict(locked or {})
        model = dyn.model
        unknown = [j for j in locked if j not in dyn.robot.joint_names]
        if unknown:
            raise InputError(f"unknown joint(s) to lock: {', '.join(unknown)}")
        if locked:
            qref = pin.neutral(model)
            ids = []
            for name, val in locked.items():
                jid = model.getJointId(name)
                ids.append(jid)
                qref[model.joints[jid].idx_q] = val
            model = pin.buildReducedModel(model, sorted(ids), qref)
            model.gravity.linear = np.array(dyn.model.gravity.linear)
        names = tuple(model.names[i] for i in range(1, model.njoints))
        rows = {r.name: r for r in dyn.robot.joint_rows}
        for i in range(1, model.njoints):
            if model.joints[i].nq != 1 or model.joints[i].nv != 1:
                raise InputError(f"joint '{model.names[i]}' is not a 1-DOF joint")
        def arr(f):
            return np.array([f(rows[n]) for n in names], dtype=float)
        return cls(model=model, joint_names=names,
                   viscous=arr(lambda r: r.friction.viscous),
                   coulomb=arr(lambda r: r.friction.coulomb),
                   smoothing=arr(lambda r: r.friction.smoothing),
                   effort=arr(lambda r: r.limits.effort),
                   lower=arr(lambda r: r.limits.lower), upper=arr(lambda r: r.limits.upper),
                   locked=locked)

    def with_friction(self, *, scale: float = 1.0, extra_viscous: float = 0.0,
                      extra_coulomb: float = 0.0) -> "JointModel":
        """A copy whose friction is ``scale`` times this one plus extra viscous (N m s/rad)
        and Coulomb (N m) friction on every joint (a plant with unmodelled friction)."""
        return replace(self, viscous=scale * self.viscous + extra_viscous,
                       coulomb=scale * self.coulomb + extra_coulomb)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def index(self, names) -> np.ndarray:
        """Positions of the named joints in this model's order."""
        pos = {n: i for i, n in enumerate(self.joint_names)}
        missing = [n for n in names if n not in pos]
        if missing:
            raise InputError(f"joint(s) {', '.join(missing)} not in the model "
                             f"({', '.join(self.joint_names)})")
        return np.array([pos[n] for n in names], dtype=int)

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """F(qd) = viscous qd + coulomb tanh(qd / smoothing), N m."""
        return self.viscous * qd + self.coulomb * np.tanh(qd / self.smoothing)

    def same_friction(self, other: "JointModel") -> bool:
        return (np.array_equal(self.viscous, other.viscous)
                and np.array_equal(self.coulomb, other.coulomb)
                and np.array_equal(self.smoothing, other.smoothing))

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """M(q) qdd + V(q, qd) + G(q), N m (no friction)."""
        return pin.rnea(self.model, self.data, q, qd, qdd).copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (n, n), kg m^2."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """V(q, qd) + G(q), N m."""
        return pin.nonLinearEffects(self.model, self.data, q, qd).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), N m."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()


# --------------------------------------------------------------------------- gains

def _per_joint(x, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise InputError(f"{what}: expected a number or {n} finite numbers, got {a.shape}",
                         path=what)
    return a


@dataclass(frozen=True)
class Gains:
    """Servo gains of tau' = qdd_d + Kv e' + Kp e + Ki int(e) dt, per joint (n,).

    kp in 1/s^2, kv in 1/s, ki in 1/s^3 (0: the paper's law, eq 26).
    """

    kp: np.ndarray
    kv: np.ndarray
    ki: np.ndarray

    @classmethod
    def from_values(cls, n: int, kp, kv, ki=0.0) -> "Gains":
        """Gains given directly, each a scalar or (n,)."""
        g = cls(_per_joint(kp, n, "kp"), _per_joint(kv, n, "kv"), _per_joint(ki, n, "ki"))
        g.check()
        return g

    @classmethod
    def from_frequency(cls, n: int, omega=DEFAULT_OMEGA, zeta=1.0, ki=0.0) -> "Gains":
        """Kp = omega^2, Kv = 2 zeta omega (omega in rad/s; zeta = 1: critically damped)."""
        w = _per_joint(omega, n, "omega")
        z = _per_joint(zeta, n, "zeta")
        return cls.from_values(n, w * w, 2.0 * z * w, ki)

    def check(self) -> None:
        if np.any(self.kp <= 0) or np.any(self.kv <= 0):
            raise InputError("gains Kp and Kv must be positive", path="gains")
        if np.any(self.ki < 0) or np.any(self.ki >= self.kp * self.kv):
            raise InputError(f"integral gain Ki must satisfy 0 <= Ki < Kp Kv (stability); "
                             f"Kp Kv = {np.min(self.kp * self.kv):.6g}", path="gains.ki")

    @property
    def omega(self) -> np.ndarray:
        """Natural frequency sqrt(Kp), rad/s."""
        return np.sqrt(self.kp)

    @property
    def zeta(self) -> np.ndarray:
        """Damping ratio Kv / (2 sqrt(Kp))."""
        return self.kv / (2.0 * np.sqrt(self.kp))


# --------------------------------------------------------------------------- controllers

class Controller(abc.ABC):
    """A joint torque controller over the joints of its :class:`JointModel`.

    ``reset(q_d, qd_d, qdd_d, dt)`` loads the desired samples (N, n) in rad, rad/s, rad/s^2
    at step ``dt`` (s); ``command(k, q, qd)`` returns the saturated torque (n,) N m for step k
    from the measured state; :meth:`saturation_counts` counts the clipped steps of a log.
    """

    name: str = "controller"

    def __init__(self, model: JointModel) -> None:
        self.model = model
        self._hi = model.effort.copy()
        self._lo = -model.effort

    def reset(self, q_d: np.ndarray, qd_d: np.ndarray, qdd_d: np.ndarray, dt: float) -> None:
        n = self.model.n
        for a, what in ((q_d, "q_d"), (qd_d, "qd_d"), (qdd_d, "qdd_d")):
            if a.ndim != 2 or a.shape[1] != n:
                raise InputError(f"{what}: expected (N, {n}) samples, got {a.shape}")
        self.dt = float(dt)
        self._prepare(np.ascontiguousarray(q_d, dtype=float),
                      np.ascontiguousarray(qd_d, dtype=float),
                      np.ascontiguousarray(qdd_d, dtype=float))

    @abc.abstractmethod
    def _prepare(self, q_d: np.ndarray, qd_d: np.ndarray, qdd_d: np.ndarray) -> None: ...

    @abc.abstractmethod
    def command(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray: ...

    def _saturate(self, tau: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(tau, self._lo), self._hi)

    def saturation_counts(self, tau_log: np.ndarray) -> np.ndarray:
        """Saturated steps per joint from a log of commanded torques (N, n)."""
        return np.sum(np.abs(tau_log) >= self._hi * (1.0 - 1e-12), axis=0)


class ComputedTorque(Controller):
    """The paper's computed-torque law (eq 24-26), with two optional additions.

    ``tau = rnea_model(q, qd, tau') + F_model(qd) [+ d_hat]``, ``tau' = qdd_d + Kv e' + Kp e
    [+ Ki int e]``, then clipped to +-effort.

    * Integral action (``gains.ki`` > 0): the integral only runs on joints that were not
      saturated in the previous step (conditional integration, no wind-up).
    * A disturbance observer (``observer_time_constant`` T_f in s, None = off): the torque the
      model cannot explain, ``d = tau_{k-1} - F(qd_{k-1}) - rnea(q_{k-1}, qd_{k-1}, a)`` with
      ``a = (qd_k - qd_{k-1}) / dt`` the measured acceleration over the last step, low-pass
      filtered (first order, T_f), is added to the command. It absorbs payload, mass and
      friction errors: the lumped ``(M_p - M) qdd + (h_p - h) + (F_p - F)``.

    Without both it is exactly eq 24-26. ``f`` in :meth:`command` may pass F_model(qd) already
    evaluated (shared with the simulated plant when both have the same friction).
    """

    name = "computed_torque"

    def __init__(self, model: JointModel, gains: Gains, *,
                 observer_time_constant: float | None = None) -> None:
        super().__init__(model)
        if gains.kp.shape != (model.n,):
            raise InputError(f"gains for {gains.kp.shape[0]} joints, model has {model.n}")
        if observer_time_constant is not None and not observer_time_constant >= 0:
            raise InputError("observer time constant must be >= 0 s",
                             path="observer_time_constant")
        self.gains = gains
        self.observer_time_constant = observer_time_constant
        self._use_i = bool(np.any(gains.ki > 0))
        self._use_d = observer_time_constant is not None
        self._pm, self._pd = model.model, model.data

    def _prepare(self, q_d, qd_d, qdd_d) -> None:
        g = self.gains
        n = self.model.n
        # tau' = (qdd_d + Kv qd_d + Kp q_d) - (Kv qd + Kp q): the first part is precomputed.
        self._c = qdd_d + g.kv * qd_d + g.kp * q_d
        self._K = np.hstack([np.diag(g.kp), np.diag(g.kv)])  # (n, 2n) acting on [q, qd]
        self._q_d = q_d
        self._ie = np.zeros(n)
        self._dhat = np.zeros(n)
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if self._use_d:
            tf = float(self.observer_time_constant)
            self._alpha = self.dt / (tf + self.dt)

    @property
    def disturbance(self) -> np.ndarray:
        """The observer's current disturbance estimate (n,), N m (zeros when off)."""
        return self._dhat.copy()

    def command(self, k: int, q: np.ndarray, qd: np.ndarray, x: np.ndarray | None = None,
                f: np.ndarray | None = None) -> np.ndarray:
        """Torque (n,) N m at step k from measured q (rad), qd (rad/s).

        ``x`` may pass ``[q, qd]`` as one (2n,) array (saves a copy); ``f`` the friction
        F_model(qd) already evaluated.
        """
        if x is None:
            x = np.concatenate([q, qd])
        a = self._c[k] - self._K @ x
        if self._use_i:
            a += self.gains.ki * self._ie
        if f is None:
            f = self.model.friction(qd)
        tau = _rnea(self._pm, self._pd, q, qd, a) + f
        if self._use_d:
            if self._prev is not None:
                q0, qd0, tau0, f0 = self._prev
                acc = (qd - qd0) / self.dt
                d = tau0 - f0 - _rnea(self._pm, self._pd, q0, qd0, acc)
                self._dhat += self._alpha * (d - self._dhat)
            tau += self._dhat
        out = np.minimum(np.maximum(tau, self._lo), self._hi)
        if self._use_i:
            self._free = (out == tau).astype(float)
            self._ie += self.dt * self._free * (self._q_d[k] - q)
        if self._use_d:
            self._prev = (q.copy(), qd.copy(), out, f)
        return out


class PDGravity(Controller):
    """Baseline: ``tau = Kp' e + Kv' e' + G_model(q)``, clipped to +-effort.

    By default the joint gains (N m/rad, N m s/rad) are the servo gains scaled by the diagonal
    of the model's M at the first desired sample (``Kp' = Kp M_ii(q_d[0])``), so both
    controllers have the same nominal bandwidth per joint; with ``joint_space=True`` the
    gains are used as given, in N m/rad and N m s/rad. Friction and inertial coupling are not
    compensated; ``gains.ki`` is not used.
    """

    name = "pd_gravity"

    def __init__(self, model: JointModel, gains: Gains, *, joint_space: bool = False) -> None:
        super().__init__(model)
        self.gains = gains
        self.joint_space = joint_space

    def _prepare(self, q_d, qd_d, qdd_d) -> None:
        mdiag = (np.ones(self.model.n) if self.joint_space
                 else np.diag(self.model.mass_matrix(q_d[0])))
        self.kp_joint = self.gains.kp * mdiag
        self.kv_joint = self.gains.kv * mdiag
        self._c = self.kp_joint * q_d + self.kv_joint * qd_d
        self._K = np.hstack([np.diag(self.kp_joint), np.diag(self.kv_joint)])

    def command(self, k: int, q: np.ndarray, qd: np.ndarray, x: np.ndarray | None = None,
                f: np.ndarray | None = None) -> np.ndarray:
        if x is None:
            x = np.concatenate([q, qd])
        m = self.model
        tau = self._c[k] - self._K @ x + pin.computeGeneralizedGravity(m.model, m.data, q)
        return self._saturate(tau)


