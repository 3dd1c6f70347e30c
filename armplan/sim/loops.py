"""The tracking loops: one run of a controller against the PyBullet plant, step by step
(:func:`track`; the lean loops for PD + gravity and the paper's law measured exactly), the
same in C through armplan.sim._fastsim where it applies (:func:`track_fast`, switched by
``SimConfig.fast_loop``), and the run's figures (:func:`tracking_result`). Units: rad, rad/s,
N m, s.
"""

from __future__ import annotations

import math
import operator
import struct
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from armplan.sim.config import Tolerances
from armplan.sim.mismatch import Mismatch
from armplan.sim.control import ComputedTorque, Controller, JointModel, PDGravity
from armplan.sim.controllers import CONTROLLERS, ControllerKind
from armplan.sim.report import SimArrays, TrackingResult
from armplan.sim.world import GRAVITY, PyBulletWorld


def _sensor_noise(mm: Mismatch, N: int, n: int) -> np.ndarray | None:
    """The seeded measurement noise (N, 2n) added to [q, qd] (rad, rad/s), or None."""
    if not (mm.noise_q or mm.noise_qd):
        return None
    rng = np.random.default_rng(mm.seed)
    return np.hstack([rng.normal(0.0, mm.noise_q, (N, n)), rng.normal(0.0, mm.noise_qd, (N, n))])


def controller_kind(ctrl: Controller) -> ControllerKind | None:
    """The registry entry (:data:`armplan.sim.controllers.CONTROLLERS`) of ``ctrl``, whose
    declared ``c_loop`` / ``lean_loop`` choose the stepping loop; None for a controller outside
    the registry (it runs the general Python loop)."""
    return CONTROLLERS.get(ctrl.name)


def _fastsim():
    """The C stepping loop (armplan.sim._fastsim), or None where it was not built."""
    try:  # here, not at the top: the extension is optional (built where a C compiler is)
        from armplan.sim import _fastsim
    except ImportError:
        return None
    return _fastsim


def c_loop_available(contacts: bool = False) -> bool:
    """Whether the C stepping loop was built (and, with ``contacts``, built with the contact
    world's checks: an older build steps a run with contacts in Python)."""
    fs = _fastsim()
    return fs is not None and (not contacts or bool(getattr(fs, "CONTACTS", 0)))


def track_fast(world: PyBulletWorld, ctrl: Controller, plant: JointModel, q_d: np.ndarray,
                qd_d: np.ndarray, qdd_d: np.ndarray, x0: np.ndarray, mm: Mismatch, dt: float,
                model_urdf: str | None, contacts=None
                ) -> tuple[np.ndarray, np.ndarray, float, bool] | None:
    """:func:`track` for computed torque (the paper's law, eq 24-26, with armplan's integral
    action and disturbance observer when set; measurements delayed and noisy as ``mm`` says),
    stepped in C by armplan.sim._fastsim: the same law as :meth:`ComputedTorque.command`, the
    plant and world settings of :func:`track`, with the controller's M tau' + V + G from
    PyBullet's inverse dynamics on ``model_urdf`` (the controller's model as a compact URDF,
    in a second PyBullet world that is never stepped) instead of Pinocchio's RNEA. The two loops agree to
    ~1e-15 rad in the state and ~1e-13 N m in the torque (tested). Returns None where it
    does not apply (another controller, a world with joint-limit constraints
    (``model_urdf`` None), another joint layout, or the module not built). Unmodelled friction
    stays in Python: the C loop would step it the same way, but near zero velocity the stiff
    Coulomb term makes the closed loop amplify rounding (1e-12 rad at step 78 became 2 mrad),
    so the two loops could not be checked against each other there. ``contacts``: an
    :class:`armplan.sim.contacts.ContactWorld` whose checks the C loop makes on its own copy
    of the world (its report is replaced by the C loop's figures)."""
    fs = _fastsim()
    if contacts is not None and fs is not None and not getattr(fs, "CONTACTS", 0):
        fs = None  # a build of _fastsim.c older than the contact world: the Python loop
    if (fs is None or model_urdf is None or not getattr(controller_kind(ctrl), "c_loop", False)
            or not plant.same_friction(ctrl.model)):
        return None
    p, n, N = world.p, plant.n, q_d.shape[0]
    info = [p.getJointInfo(world.body, j, physicsClientId=world.cid) for j in world.joint_index]
    if (list(world.joint_index) != list(range(n)) or world.movable != list(range(n))
            or [i[3] for i in info] != list(range(7, 7 + n))
            or [i[4] for i in info] != list(range(6, 6 + n))):
        return None
    ctrl.reset(q_d, qd_d, qdd_d, dt)
    m, tf = ctrl.model, ctrl.observer_time_constant
    noise = _sensor_noise(mm, N, n)
    X = np.zeros((N, 2 * n))
    TAU = np.zeros((N, n))
    vec = lambda a: np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=float)  # noqa: E731
    with tempfile.TemporaryDirectory(prefix="armplan-urdf-") as tmp:
        plant_path, model_path = Path(tmp) / "plant.urdf", Path(tmp) / "model.urdf"
        plant_path.write_text(world.urdf, encoding="utf-8")
        model_path.write_text(model_urdf, encoding="utf-8")
        extra = ()
        if contacts is not None:
            counts = np.zeros(len(contacts.labels), dtype=np.intc)
            stats = np.zeros(4, dtype=np.intc)
            deepest = np.zeros(1)
            extra = (contacts.c_args(str(Path(tmp) / "contact_robot.urdf"),
                                     str(Path(tmp) / "contact_scene.urdf"))
                     + (counts, stats, deepest),)
        steps, wall, diverged = fs.track(
            p.__file__, str(plant_path), str(model_path), int(p.URDF_USE_INERTIA_FROM_FILE),
            GRAVITY, float(dt), n, N, np.arange(n, dtype=np.intc),
            np.arange(6, 6 + n, dtype=np.intc), np.ascontiguousarray(x0, dtype=float),
            np.ascontiguousarray(ctrl._c, dtype=float), vec(ctrl.gains.kp), vec(ctrl.gains.kv),
            vec(ctrl._lo), vec(ctrl._hi), vec(m.viscous), vec(m.coulomb), vec(m.smoothing),
            vec(plant.viscous), vec(plant.coulomb), vec(plant.smoothing),
            int(bool(np.any(ctrl.gains.ki))), vec(ctrl.gains.ki),
            np.ascontiguousarray(ctrl._q_d, dtype=float), int(tf is not None),
            0.0 if tf is None else ctrl._alpha, int(mm.delay_steps), int(noise is not None),
            np.zeros(1) if noise is None else np.ascontiguousarray(noise), X, TAU, *extra)
    if contacts is not None:
        contacts.take_c(steps, counts, stats, float(deepest[0]))
    if diverged or steps < N:
        X[steps:] = np.nan
    return X, TAU, wall, bool(diverged) or steps < N or not np.all(np.isfinite(X))


def track(world: PyBulletWorld, ctrl: Controller, plant: JointModel, q_d: np.ndarray,
           qd_d: np.ndarray, qdd_d: np.ndarray, x0: np.ndarray, mm: Mismatch, dt: float,
           lean: bool = True, probe=None) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Run one controller; return the state log X (N, 2n) = [q, qd], the torque log (N, n),
    the wall time (s) of the stepping loop and whether it diverged. ``lean``: step the
    paper's law measured exactly with :func:`_track_plain` (same numbers to rounding).
    ``probe(k, q)``: called at every step with the plant's q_k just read (the contact
    check, :meth:`armplan.sim.contacts.ContactWorld.check`)."""
    p = world.p
    n = plant.n
    N = q_d.shape[0]
    world.reset(x0[:n], x0[n:])
    ctrl.reset(q_d, qd_d, qdd_d, dt)
    X = np.zeros((N, 2 * n))
    TAU = np.zeros((N, n))
    d = int(mm.delay_steps)
    exact_meas = d == 0 and mm.noise_q == 0 and mm.noise_qd == 0
    share_f = exact_meas and plant.same_friction(ctrl.model)
    noise = _sensor_noise(mm, N, n)
    written = getattr(controller_kind(ctrl), "lean_loop", None) if lean else None
    if written == "computed_torque" and share_f and not np.any(ctrl.gains.ki):
        return _track_plain(world, ctrl, plant, N, probe)
    if written == "pd_gravity" and exact_meas:
        return _track_pd(world, ctrl, plant, X, TAU, probe)
    fv, fc, inv_eps = plant.viscous, plant.coulomb, 1.0 / plant.smoothing
    get, setc, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    torque_mode = p.TORQUE_CONTROL
    body, idx, cid = world.body, world.joint_index, world.cid
    zeros = [0.0] * n  # positional PyBullet calls, as in _track_plain
    pack = struct.Struct(f"{2 * n}d").pack_into  # the state straight into its row of X
    command = ctrl.command
    tanh = np.tanh
    diverged = False
    t0 = time.perf_counter()
    for k, x in enumerate(X):
        z = zip(*get(body, idx, cid))
        pack(x, 0, *next(z), *next(z))  # x = X[k] = [q, qd]
        if probe is not None:
            probe(k, x[:n])
        qd = x[n:]
        f = fv * qd + fc * tanh(qd * inv_eps)
        if share_f:
            tau = command(k, x[:n], qd, x, f)
        else:
            xm = X[max(k - d, 0)]
            if noise is not None:
                xm = xm + noise[k]
            tau = command(k, xm[:n], xm[n:], xm)
        TAU[k] = tau
        setc(body, idx, torque_mode, zeros, zeros, (tau - f).tolist(), zeros, zeros, cid)
        step(cid)
        if (k & 255) == 0 and not np.all(np.abs(x) < 1e3):
            diverged = True
            X[k:] = np.nan
            break
    return _finished(X, TAU, t0, diverged)


def _finished(X: np.ndarray, TAU: np.ndarray, t0: float, diverged: bool
              ) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """The logs, the loop's wall time (s) since ``t0`` and whether it diverged (any NaN)."""
    wall = time.perf_counter() - t0
    return X, TAU, wall, diverged or not np.all(np.isfinite(X))


def _track_pd(world: PyBulletWorld, ctrl: PDGravity, plant: JointModel, X: np.ndarray,
              TAU: np.ndarray, probe=None) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """:func:`track` for the PD + gravity baseline measured exactly, with
    :meth:`PDGravity.command` written out in the loop: the same operations in the same order,
    so the same numbers bit for bit (tested; the baseline's wrist can oscillate from step to
    step, which amplifies any rounding difference), without the method call and with one clip
    ufunc (the same values as minimum(maximum())). The plant's friction is applied as in
    :func:`track`."""
    p = world.p
    n = plant.n
    m = ctrl.model
    fv, fc, inv_eps = plant.viscous, plant.coulomb, 1.0 / plant.smoothing
    get, setc, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    torque_mode = p.TORQUE_CONTROL
    body, idx, cid = world.body, world.joint_index, world.cid
    zeros = [0.0] * n
    pack = struct.Struct(f"{2 * n}d").pack_into
    grav, pm, pdat, K, lo, hi = pin.computeGeneralizedGravity, m.model, m.data, ctrl._K, \
        ctrl._lo, ctrl._hi
    tanh, clip = np.tanh, _clip_ufunc()
    diverged = False
    t0 = time.perf_counter()
    for k, (x, ck) in enumerate(zip(X, ctrl._c)):
        z = zip(*get(body, idx, cid))
        pack(x, 0, *next(z), *next(z))  # x = X[k] = [q, qd]
        if probe is not None:
            probe(k, x[:n])
        qd = x[n:]
        f = fv * qd + fc * tanh(qd * inv_eps)
        tau = clip(ck - K @ x + grav(pm, pdat, x[:n]), lo, hi)
        TAU[k] = tau
        setc(body, idx, torque_mode, zeros, zeros, (tau - f).tolist(), zeros, zeros, cid)
        step(cid)
        if (k & 255) == 0 and not np.all(np.abs(x) < 1e3):
            diverged = True
            X[k:] = np.nan
            break
    return _finished(X, TAU, t0, diverged)


def _clip_ufunc():
    """clip(x, lo, hi[, out]) = minimum(maximum(x, lo), hi) as one ufunc call (numpy's own)."""
    f = getattr(getattr(np, "_core", None), "umath", None)
    f = getattr(f, "clip", None)
    if isinstance(f, np.ufunc):
        return f
    return lambda x, lo, hi, out=None: np.minimum(np.maximum(x, lo), hi, out=out)


def _track_plain(world: PyBulletWorld, ctrl: ComputedTorque, plant: JointModel, N: int,
                 probe=None) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """:func:`track` for the paper's law (eq 24-26) measured exactly, plant friction = model
    friction: the same numbers with the fewest Python operations per step.

    Everything that does not depend on the state is prepared before the loop. Per step, one
    list ``y = [q, qd, tanh(qd / smoothing), c_k, 1]`` (c_k = qdd_d + Kv qd_d + Kp q_d) goes
    through one matrix product ``W y = [tau', lo - F(qd), hi - F(qd)]``; one Pinocchio call
    gives ``r = rnea(q, qd, tau') = M tau' + V + G``; the plant receives
    ``clip(r, lo - F, hi - F) = clip(r + F, lo, hi) - F`` (the commanded torque minus the
    plant's friction). The commanded torque ``clip(r + F, lo, hi)`` is logged after the loop.
    With the disturbance observer (``observer_time_constant``), ``d = u_{k-1} -
    rnea(q_{k-1}, qd_{k-1}, (qd_k - qd_{k-1}) / dt)`` (u the torque applied to the plant, which
    is the commanded torque minus the friction) is filtered into ``d_hat`` and added to r.
    Only the summation order differs from :meth:`ComputedTorque.command` (rounding, ~1e-16).
    """
    p = world.p
    n = plant.n
    m = ctrl.model
    g = ctrl.gains
    # W acts on y = [q (n), qd (n), th (n), c_k (n), 1]
    W = np.zeros((3 * n, 4 * n + 1))
    eye = np.eye(n)
    W[:n, :n] = -np.diag(g.kp)
    W[:n, n:2 * n] = -np.diag(g.kv)
    W[:n, 3 * n:4 * n] = eye
    for blk, bound in ((1, ctrl._lo), (2, ctrl._hi)):
        rows = slice(blk * n, (blk + 1) * n)
        W[rows, n:2 * n] = -np.diag(m.viscous)
        W[rows, 2 * n:3 * n] = -np.diag(m.coulomb)
        W[rows, 4 * n] = bound
    inv_eps = (1.0 / m.smoothing).tolist()
    C = [tuple(row) + (1.0,) for row in ctrl._c.tolist()]
    n2 = 2 * n
    get, setc, step = p.getJointStates, p.setJointMotorControlArray, p.stepSimulation
    torque_mode = p.TORQUE_CONTROL
    body, idx, cid = world.body, world.joint_index, world.cid
    rnea, pm, pdat = pin.rnea, m.model, m.data
    tanh, mul, dot = math.tanh, operator.mul, W.dot
    clip = _clip_ufunc()
    # PyBullet's calls with positional arguments only (keyword parsing costs ~1 us a step);
    # target positions, velocities and gains are ignored in TORQUE_CONTROL (tested)
    zeros = [0.0] * n
    Y: list[tuple[float, ...]] = []
    R: list[np.ndarray] = []
    diverged = False
    # preallocated u = [y, c_k, 1], b = W u, the applied torque, and fixed views of them:
    # per step one struct pack fills u, W.dot writes b, the clip writes the torque
    u, b, app = np.empty(4 * n + 1), np.empty(3 * n), np.empty(n)
    uq, uv, btau, blo, bhi = u[:n], u[n:n2], b[:n], b[n:n2], b[n2:]
    pack = struct.Struct(f"{4 * n + 1}d").pack_into
    app_list = app.tolist
    if ctrl.observer_time_constant is not None:
        dt = ctrl.dt
        alpha = dt / (float(ctrl.observer_time_constant) + dt)
        dhat = np.zeros(n)
        # u alternates between two buffers: the previous step's q, qd stay in the other one;
        # app holds the previous step's applied torque until the clip overwrites it
        u2 = np.empty(4 * n + 1)
        cur, prev = (u, uq, uv), (u2, u2[:n], u2[n:n2])
        t0 = time.perf_counter()
        for k, ck in enumerate(C):
            z = zip(*get(body, idx, cid))
            v = next(z)
            w = next(z)
            if probe is not None:
                probe(k, v)
            y = v + w + tuple(map(tanh, map(mul, w, inv_eps)))
            Y.append(y)
            cur, prev = prev, cur
            uk, q, qd = cur
            pack(uk, 0, *y, *ck)
            dot(uk, b)
            r = rnea(pm, pdat, q, qd, btau)
            if k:
                _, q0, qd0 = prev
                dhat += alpha * (app - rnea(pm, pdat, q0, qd0, (qd - qd0) / dt) - dhat)
            r += dhat
            R.append(r)
            clip(r, blo, bhi, app)
            setc(body, idx, torque_mode, zeros, zeros, app_list(), zeros, zeros, cid)
            step(cid)
            if (k & 255) == 0 and not all(abs(a) < 1e3 for a in y[:n2]):
                diverged = True
                break
        return _plain_logs(Y, R, N, n, m, ctrl, diverged, time.perf_counter() - t0)
    t0 = time.perf_counter()
    for k, ck in enumerate(C):
        z = zip(*get(body, idx, cid))
        v = next(z)  # q; then qd, tanh(qd / smoothing)
        w = next(z)
        if probe is not None:
            probe(k, v)
        y = v + w + tuple(map(tanh, map(mul, w, inv_eps)))
        Y.append(y)
        pack(u, 0, *y, *ck)
        dot(u, b)
        r = rnea(pm, pdat, uq, uv, btau)
        R.append(r)
        clip(r, blo, bhi, app)
        setc(body, idx, torque_mode, zeros, zeros, app_list(), zeros, zeros, cid)
        step(cid)
        if (k & 255) == 0 and not all(abs(a) < 1e3 for a in y[:n2]):
            diverged = True
            break
    return _plain_logs(Y, R, N, n, m, ctrl, diverged, time.perf_counter() - t0)


def _plain_logs(Y, R, N: int, n: int, m: JointModel, ctrl: ComputedTorque, diverged: bool,
                wall: float) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """State and commanded-torque logs of :func:`_track_plain` from its per-step rows."""
    n2, n3 = 2 * n, 3 * n
    X = np.full((N, 2 * n), np.nan)
    TAU = np.zeros((N, n))
    if Y:
        Ya = np.array(Y)
        K = len(Y) if not diverged else len(Y) - 1
        X[:K] = Ya[:K, :n2]
        F = m.viscous * Ya[:, n:n2] + m.coulomb * Ya[:, n2:n3]
        TAU[:len(R)] = np.minimum(np.maximum(np.array(R) + F, ctrl._lo), ctrl._hi)
    if not np.all(np.isfinite(X)):
        diverged = True
    return X, TAU, wall, diverged


def tracking_result(name: str, ctrl: Controller, X: np.ndarray, TAU: np.ndarray, wall: float,
            diverged: bool, t: np.ndarray, q_d_full: np.ndarray, sel: np.ndarray,
            held: np.ndarray, hand: np.ndarray, hand_d: np.ndarray, tol: Tolerances,
            joint_names: tuple[str, ...]) -> TrackingResult:
    n = q_d_full.shape[1]
    q = X[:, :n]
    E = q_d_full - q
    e = E[:, sel]
    with np.errstate(invalid="ignore"):
        abs_e = np.abs(e)
        rms_j = np.sqrt(np.mean(e * e, axis=0))
        max_j = np.max(abs_e, axis=0)
        rms = float(np.sqrt(np.mean(e * e)))
        mx = float(np.max(abs_e))
        held_max = float(np.max(np.abs(E[:, held]))) if held.size else 0.0
        # per hand distance (hands side by side, 3 columns each), the worst hand
        d = (hand - hand_d).reshape(hand.shape[0], -1, 3)
        dh = np.max(np.linalg.norm(d, axis=2), axis=1) * 1e3
        hmax = float(np.max(dh))
        hrms = float(np.sqrt(np.mean(dh * dh)))
    effort = ctrl.model.effort
    peak = np.max(np.abs(TAU), axis=0)
    sat = np.abs(TAU) >= effort * (1.0 - 1e-12)
    sat_any = float(np.mean(np.any(sat, axis=1)))
    failures = []
    if diverged or not math.isfinite(mx):
        failures.append("the simulation diverged")
    if tol.rms_joint_error is not None and not rms <= tol.rms_joint_error:
        failures.append(f"rms joint error {rms:.3e} rad > {tol.rms_joint_error:.3e} rad")
    if tol.max_joint_error is not None and not mx <= tol.max_joint_error:
        failures.append(f"max joint error {mx:.3e} rad > {tol.max_joint_error:.3e} rad")
    if tol.hand_error_mm is not None and not hmax <= tol.hand_error_mm:
        failures.append(f"max hand error {hmax:.3f} mm > {tol.hand_error_mm:.3f} mm")
    if tol.saturation_fraction is not None and not sat_any <= tol.saturation_fraction:
        failures.append(f"torque saturated {100 * sat_any:.2f}% of the time > "
                        f"{100 * tol.saturation_fraction:.2f}%")
    steps = q.shape[0]
    arrays = SimArrays(joint_names=joint_names, t=t, q=q[:, sel].copy(),
                       q_d=q_d_full[:, sel].copy(), tau=TAU[:, sel].copy(), hand=hand,
                       hand_d=hand_d)
    return TrackingResult(
        controller=name, joint_names=joint_names, steps=steps, rms_error=rms, max_error=mx,
        rms_error_per_joint=rms_j, max_error_per_joint=max_j,
        final_error=float(np.max(abs_e[-1])), held_max_error=held_max,
        hand_error_max_mm=hmax, hand_error_rms_mm=hrms, peak_torque=peak[sel],
        peak_torque_ratio=(peak / effort)[sel], saturated_fraction=sat_any,
        saturated_fraction_per_joint=np.mean(sat, axis=0)[sel], wall_time=wall,
        real_time_factor=steps * (t[1] - t[0]) / wall if wall > 0 else math.inf,
        diverged=diverged, passed=not failures, failures=failures, arrays=arrays)
