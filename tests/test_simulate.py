"""Computed-torque tracking in PyBullet: exact model, mismatch, saturation, sim.csv, CLI."""

from __future__ import annotations

import numpy as np
import pytest

from armplan.sim.control import ComputedTorque, Gains, JointModel, PDGravity
from armplan.errors import InputError
from armplan.sim.config import SimConfig, Tolerances
from armplan.sim.mismatch import Mismatch
from armplan.sim.motions import fastest_quintic, quintic_trajectory
from armplan.sim.report import write_sim_csv
from armplan.sim.simulate import simulate
from armplan.io.tables import read_csv_columns
from armplan.timing.trajectory import Trajectory

Q0 = np.array([0.0, 0.0, -0.3, -0.2, 0.2, -0.5, 0.0])
Q1 = np.array([0.4, 0.2, -1.4, -0.6, 0.8, -1.6, 0.8])
CONVERGED = 1e-6      # rad: error left 1 s after a 0.05 rad offset at omega = 20 rad/s
EXACT_RMS = 1e-5      # rad: exact model, half-step velocity reference, on a 1.5 s move
EXACT_HAND_MM = 0.02  # mm
SAMPLE_RMS = 2e-4     # rad: the same with the velocity reference at t_k (integrator artefact)
HEAVY = {"right_wrist_a": 1.2, "right_hand": 1.2}
CT = ("computed_torque",)




@pytest.fixture(scope="module")
def move(robot, dyn):
    return quintic_trajectory(dyn, robot.chain("right"), Q0, Q1, 1.5)


@pytest.fixture(scope="module")
def fast(robot, dyn):
    """The fastest quintic within the velocity, acceleration and torque limits (0.69 s)."""
    return fastest_quintic(dyn, robot.chain("right"), Q0, Q1)


def _hold(chain, q, duration):
    n = int(round(duration / 1e-3)) + 1
    t = np.arange(n) * 1e-3
    Q = np.repeat(np.asarray(q, float)[None], n, axis=0)
    Z = np.zeros_like(Q)
    return Trajectory(chain=chain.name, joint_names=tuple(chain.joint_names), t=t, q=Q,
                      qd=Z, qdd=Z)


def test_error_goes_to_zero_on_the_exact_model(robot, dyn):
    """From a 0.05 rad offset on every joint, critically damped at 20 rad/s: after 1 s the
    error is (1 + 20 t) e^(-20 t) * 0.05 ~ 2e-9 rad analytically; bound CONVERGED."""
    chain = robot.chain("right")
    traj = _hold(chain, Q1, 1.0)
    rep = simulate(traj, robot, dynamics=dyn,
                   config=SimConfig(controllers=CT, initial_offset=(0.05,) * chain.n))
    r = rep.primary
    assert r.max_error >= 0.05 - 1e-12
    assert r.final_error < CONVERGED
    assert not r.diverged and r.saturated_fraction == 0.0


def test_exact_model_tracks_a_move(robot, dyn, move):
    rep = simulate(move, robot, dynamics=dyn,
                   tolerances=Tolerances(rms_joint_error=EXACT_RMS, hand_error_mm=EXACT_HAND_MM))
    ct, pd = rep.results["computed_torque"], rep.results["pd_gravity"]
    assert rep.passed and ct.rms_error < EXACT_RMS and ct.hand_error_max_mm < EXACT_HAND_MM
    assert ct.held_max_error < EXACT_RMS
    # the PD + gravity baseline, same bandwidth, no inertia or friction compensation
    assert pd.rms_error > 100 * ct.rms_error and not pd.passed
    naive = simulate(move, robot, dynamics=dyn,
                     config=SimConfig(controllers=CT, velocity_reference="sample")).primary
    assert EXACT_RMS < naive.rms_error < SAMPLE_RMS


def test_locked_hold_matches_controlled(robot, dyn, move):
    a = simulate(move, robot, dynamics=dyn, config=SimConfig(controllers=CT)).primary
    b = simulate(move, robot, dynamics=dyn,
                 config=SimConfig(controllers=CT, hold="locked")).primary
    assert abs(a.rms_error - b.rms_error) < EXACT_RMS
    assert b.held_max_error == 0.0


def test_large_mismatch_degrades_and_the_report_says_so(robot, dyn, fast):
    rep = simulate(fast, robot, dynamics=dyn, mismatch=Mismatch(payload=1.0),
                   tolerances=Tolerances(hand_error_mm=5.0),
                   config=SimConfig(controllers=CT, compare_exact=True))
    r = rep.primary
    assert not rep.passed and rep.exact is not None
    assert r.hand_error_max_mm > 50.0 and rep.degradation() > 1000
    text = "\n".join(rep.summary_lines())
    assert "payload 1 kg in the hand" in text
    assert "model mismatch degrades tracking" in text
    assert "verdict: FAIL: max hand error" in text


def test_disturbance_observer_recovers_a_heavier_forearm(robot, dyn, fast):
    """Forearm and hand 20 % heavier than the model: the paper's law leaves > 5 mm, the
    disturbance observer (T_f = 2 ms) < 1 mm; integral action helps less."""
    mm = Mismatch(mass_scale=HEAVY)
    tol = Tolerances(hand_error_mm=5.0)
    plain = simulate(fast, robot, dynamics=dyn, mismatch=mm, tolerances=tol,
                     config=SimConfig(controllers=CT)).primary
    obs = simulate(fast, robot, dynamics=dyn, mismatch=mm, tolerances=tol,
                   config=SimConfig(controllers=CT, observer_time_constant=0.002)).primary
    integ = simulate(fast, robot, dynamics=dyn, mismatch=mm, tolerances=tol,
                     gains=Gains.from_values(robot.nq, 400, 40, 8000),
                     config=SimConfig(controllers=CT)).primary
    assert plain.hand_error_max_mm > 5.0 and not plain.passed
    assert obs.hand_error_max_mm < 1.0 and obs.passed
    assert obs.hand_error_max_mm < integ.hand_error_max_mm < plain.hand_error_max_mm


def test_saturation_is_detected_and_reported(robot, dyn):
    chain = robot.chain("right")
    traj = fastest_quintic(dyn, chain, Q0, Q1, torque_ratio=1.5, limit_scale=10.0)
    assert traj.report.extras["binding"] == "torque" and traj.report.extras["torque_ratio"] > 1.4
    rep = simulate(traj, robot, dynamics=dyn, tolerances=Tolerances(saturation_fraction=0.0),
                   config=SimConfig(controllers=CT))
    r = rep.primary
    assert r.saturated_fraction > 0.01 and np.max(r.peak_torque_ratio) == pytest.approx(1.0)
    assert np.all(np.abs(r.arrays.tau) <= chain.effort * (1 + 1e-12))
    worst = chain.joint_names[int(np.argmax(r.saturated_fraction_per_joint))]
    text = "\n".join(rep.summary_lines())
    assert "torque saturated" in text and worst in text and not rep.passed
    assert np.max(rep.feedforward_ratio) > 1.4 and "saturation is unavoidable" in text


def test_noise_and_delay_are_seeded_and_degrade(robot, dyn, move):
    cfg = SimConfig(controllers=CT, hold="locked")
    base = simulate(move, robot, dynamics=dyn, config=cfg).primary
    noisy = Mismatch(noise_q=1e-4, noise_qd=1e-2, seed=7)
    a = simulate(move, robot, dynamics=dyn, mismatch=noisy, config=cfg).primary
    b = simulate(move, robot, dynamics=dyn, mismatch=noisy, config=cfg).primary
    assert a.rms_error == b.rms_error and a.rms_error > 3 * base.rms_error
    late = simulate(move, robot, dynamics=dyn, mismatch=Mismatch(delay_steps=3),
                    config=cfg).primary
    assert late.rms_error > 3 * base.rms_error and not late.diverged


def test_unmodelled_friction_degrades(robot, dyn, move):
    cfg = SimConfig(controllers=CT, hold="locked")
    base = simulate(move, robot, dynamics=dyn, config=cfg).primary
    rough = simulate(move, robot, dynamics=dyn, config=cfg,
                     mismatch=Mismatch(friction_scale=2.0, extra_coulomb=0.2)).primary
    assert rough.rms_error > 10 * base.rms_error


def test_controllers_saturate_and_have_the_requested_gains(robot, dyn):
    jm = JointModel.from_dynamics(dyn)
    g = Gains.from_frequency(jm.n, omega=20.0, zeta=1.0)
    assert np.allclose(g.kp, 400) and np.allclose(g.kv, 40) and np.allclose(g.zeta, 1)
    with pytest.raises(InputError):
        Gains.from_values(jm.n, 400, 40, 16000)  # Ki >= Kp Kv: unstable
    Z = np.zeros((3, jm.n))
    for C in (ComputedTorque, PDGravity):
        c = C(jm, g)
        c.reset(Z + 1e3, Z, Z, 1e-3)   # far away on every joint: saturates
        tau = c.command(0, np.zeros(jm.n), np.zeros(jm.n))
        assert np.allclose(np.abs(tau), jm.effort)


def test_sim_csv_round_trips(robot, dyn, move, tmp_path):
    rep = simulate(move, robot, dynamics=dyn, config=SimConfig(controllers=CT))
    path = tmp_path / "sim.csv"
    write_sim_csv(path, rep.primary)
    j = move.joint_names[3]
    cols = read_csv_columns(path, ["t", f"{j}.q", f"{j}.q_d", f"{j}.e", f"{j}.tau",
                                   "hand.x", "hand_d.z"])
    assert cols["t"].shape[0] == rep.primary.steps
    assert np.allclose(cols[f"{j}.e"], cols[f"{j}.q_d"] - cols[f"{j}.q"], atol=1e-11)


def test_bad_trajectories_are_refused(robot, dyn, move):
    bad_t = move.t.copy()
    bad_t[10] = bad_t[9]
    with pytest.raises(InputError, match="increase"):
        simulate(Trajectory(chain="right", joint_names=move.joint_names, t=bad_t, q=move.q,
                            qd=move.qd, qdd=move.qdd), robot, dynamics=dyn)
    with pytest.raises(InputError, match="not the joints"):
        simulate(Trajectory(chain="right_arm", joint_names=move.joint_names, t=move.t,
                            q=move.q, qd=move.qd, qdd=move.qdd), robot, dynamics=dyn)
    with pytest.raises(InputError, match="mass_scale"):
        simulate(move, robot, dynamics=dyn, mismatch=Mismatch(mass_scale={"forearm": 1.2}))


# --------------------------------------------------------------------------- CLI

def _write_traj_csv(path, traj, drop=None):
    hdr, cols = ["t [s]"], [traj.t]
    for i, j in enumerate(traj.joint_names):
        for k, unit, a in (("q", "rad", traj.q), ("qd", "rad/s", traj.qd),
                           ("qdd", "rad/s^2", traj.qdd), ("tau", "N m", traj.tau)):
            if f"{j}.{k}" != drop:
                hdr.append(f"{j}.{k} [{unit}]")
                cols.append(a[:, i])
    with open(path, "w") as f:
        f.write(",".join(hdr) + "\n")
        np.savetxt(f, np.column_stack(cols), delimiter=",", fmt="%.17g")


@pytest.fixture(scope="module")
def short(robot, dyn):
    return quintic_trajectory(dyn, robot.chain("right"), Q0, Q1, 0.8)


def test_cli_simulate(short, tmp_path, capsys):
    from armplan_cli.main import main

    traj = tmp_path / "trajectory.csv"
    _write_traj_csv(traj, short)
    out = tmp_path / "sim.csv"
    assert main(["simulate", str(traj), "--tol-hand-mm", "0.1", "--out", str(out),
                 "--hold", "locked"]) == 0
    text = capsys.readouterr().out
    assert "computed_torque" in text and "pd_gravity" in text and "verdict: PASS" in text
    assert out.exists()
    # a heavier forearm and hand fails 0.1 mm: exit 3, the summary says why
    assert main(["simulate", str(traj), "--mass-scale", "right_wrist_a=1.2,right_hand=1.2",
                 "--tol-hand-mm", "0.1", "--controllers", "computed_torque",
                 "--hold", "locked"]) == 3
    cap = capsys.readouterr()
    assert "verdict: FAIL: max hand error" in cap.out and "tolerances" in cap.err


def test_cli_refuses_bad_csv(short, tmp_path, capsys):
    from armplan_cli.main import main

    missing = tmp_path / "missing.csv"
    _write_traj_csv(missing, short, drop="right_elbow_a.qdd")
    assert main(["simulate", str(missing), "--chain", "right"]) == 2
    assert "right_elbow_a.qdd" in capsys.readouterr().err
    back = tmp_path / "back.csv"
    t = short.t.copy()
    t[5] = t[3]
    _write_traj_csv(back, Trajectory(chain="right", joint_names=short.joint_names, t=t,
                                     q=short.q, qd=short.qd, qdd=short.qdd, tau=short.tau))
    assert main(["simulate", str(back)]) == 2
    assert "strictly increase" in capsys.readouterr().err


def _locked_setup(robot, dyn, traj, mm=None):
    from armplan.sim.simulate import build_models, resample

    chain = robot.chain("right")
    locked = {j: 0.0 for j in robot.joint_names if j not in chain.joint_names}
    model, plant, _ = build_models(robot, chain, mm or Mismatch(), locked, 0.0, dyn)
    _, q, qd, qdd = resample(traj, 1e-3)
    return model, plant, q, qd, qdd


def test_lean_loop_matches_the_controller_and_limits_do_not_act(robot, dyn, fast):
    """The lean loop gives ComputedTorque.command's numbers to rounding (the paper's law, and
    with the disturbance observer on a plant with a 20 % heavier forearm), saturated steps
    included (0.3 rad start offset); inside the joint limits a body without limit
    constraints gives the same run bit for bit."""
    from armplan.sim.loops import track
    from armplan.sim.world import compact_urdf, pybullet_world

    for tf, mm in ((None, Mismatch()), (0.002, Mismatch(mass_scale=HEAVY))):
        model, plant, q, qd, qdd = _locked_setup(robot, dyn, fast, mm)
        assert (plant is model) == (mm == Mismatch())
        x0 = np.concatenate([q[0] + 0.3, qd[0]])
        runs = {}
        for limits in (True, False):
            with pybullet_world(compact_urdf(plant, robot, limits=limits),
                                model.joint_names) as w:
                for lean in (True, False):
                    ctrl = ComputedTorque(model, Gains.from_frequency(model.n),
                                          observer_time_constant=tf)
                    X, TAU, _, div = track(w, ctrl, plant, q, qd, qdd, x0, mm, 1e-3,
                                            lean=lean)
                    assert not div
                    runs[limits, lean] = (X, TAU, ctrl.saturation_counts(TAU))
        X, TAU, sat = runs[True, False]
        assert np.all((X[:, :model.n] > model.lower) & (X[:, :model.n] < model.upper))
        assert sat.sum() > 0
        Xl, TAUl, satl = runs[True, True]
        assert np.max(np.abs(Xl - X)) < 1e-12 and np.max(np.abs(TAUl - TAU)) < 1e-9
        assert np.array_equal(satl, sat)
        for lean in (True, False):
            assert np.array_equal(runs[True, lean][0], runs[False, lean][0])
            assert np.array_equal(runs[True, lean][1], runs[False, lean][1])


def test_a_run_that_reaches_a_joint_limit_is_stepped_with_limits(robot, dyn):
    """Starting 0.2 rad beyond right_elbow_b's upper limit: simulate() reports the run of the
    body with PyBullet's limit constraints, which differs from the one without."""
    from armplan.sim.loops import track
    from armplan.sim.world import compact_urdf, pybullet_world

    chain = robot.chain("right")
    qh = np.array(Q0)
    k = chain.joint_names.index("right_elbow_b")
    qh[k] = chain.upper[k] - 0.05
    traj = _hold(chain, qh, 0.3)
    off = np.zeros(chain.n)
    off[k] = 0.25
    rep = simulate(traj, robot, dynamics=dyn,
                   config=SimConfig(controllers=CT, hold="locked", initial_offset=tuple(off)))
    model, plant, q, qd, qdd = _locked_setup(robot, dyn, traj)
    x0 = np.concatenate([q[0] + off, qd[0]])
    got = {}
    for limits in (True, False):
        with pybullet_world(compact_urdf(plant, robot, limits=limits), model.joint_names) as w:
            X, _, _, _ = track(w, ComputedTorque(model, Gains.from_frequency(model.n)), plant,
                                q, qd - 0.5e-3 * qdd, qdd, x0, Mismatch(), 1e-3)
            got[limits] = X[:, :model.n]
    assert np.max(np.abs(got[True] - got[False])) > 1e-3
    assert np.array_equal(rep.primary.arrays.q, got[True])


def test_locked_hold_takes_gains_for_every_joint(robot, dyn, move):
    g = Gains.from_values(robot.nq, 400.0, 40.0)
    a = simulate(move, robot, dynamics=dyn, gains=g,
                 config=SimConfig(controllers=CT, hold="locked"))
    assert a.gains.kp.shape == (7,) and a.primary.held_max_error == 0.0
    assert "other joints locked" in a.summary_lines()[0]


def test_positional_pybullet_calls_match_keyword_calls(robot, dyn):
    """The stepping loops call PyBullet with positional arguments only (zero target
    positions, velocities and gains, which TORQUE_CONTROL ignores; the client id last): the
    same states bit for bit as keyword calls, on the client asked for and no other."""
    from armplan.sim.world import compact_urdf, pybullet_world

    jm = JointModel.from_dynamics(dyn, {})
    n = jm.n
    urdf = compact_urdf(jm, robot, limits=False)
    rng = np.random.default_rng(5)
    taus = rng.normal(0.0, 0.3, (300, n)).tolist()
    zeros = [0.0] * n
    with pybullet_world(urdf, jm.joint_names) as other, \
            pybullet_world(urdf, jm.joint_names) as w:
        p = w.p
        assert w.cid != 0 and other.cid != w.cid
        logs = []
        for positional in (False, True):
            w.reset(np.full(n, 0.1), np.zeros(n))
            log = []
            for tau in taus:
                if positional:
                    st = p.getJointStates(w.body, w.joint_index, w.cid)
                    p.setJointMotorControlArray(w.body, w.joint_index, p.TORQUE_CONTROL, zeros,
                                                zeros, tau, zeros, zeros, w.cid)
                    p.stepSimulation(w.cid)
                else:
                    st = p.getJointStates(w.body, w.joint_index, physicsClientId=w.cid)
                    p.setJointMotorControlArray(w.body, w.joint_index, p.TORQUE_CONTROL,
                                                forces=tau, physicsClientId=w.cid)
                    p.stepSimulation(physicsClientId=w.cid)
                log.append([s[0] for s in st] + [s[1] for s in st])
            logs.append(np.array(log))
        assert np.array_equal(logs[0], logs[1])
        assert 1e-3 < np.max(np.abs(logs[0][:, n:])) < 90.0  # it moved, below the 100 rad/s cap
        q_other, qd_other = other.state()
        assert not np.any(q_other) and not np.any(qd_other)


def test_lean_pd_loop_matches_the_controller_bit_for_bit(robot, dyn, fast):
    """The PD + gravity baseline measured exactly is stepped with PDGravity.command written
    out (:func:`_track_pd`): the same numbers bit for bit, saturated steps (0.3 rad start
    offset) and a plant with other friction included."""
    from armplan.sim.loops import track
    from armplan.sim.world import compact_urdf, pybullet_world

    mm = Mismatch(friction_scale=1.5, extra_viscous=0.1)
    model, plant, q, qd, qdd = _locked_setup(robot, dyn, fast, mm)
    assert not plant.same_friction(model)
    x0 = np.concatenate([q[0] + 0.3, qd[0]])
    runs = {}
    with pybullet_world(compact_urdf(plant, robot, limits=False), model.joint_names) as w:
        for lean in (True, False):
            ctrl = PDGravity(model, Gains.from_frequency(model.n))
            X, TAU, _, div = track(w, ctrl, plant, q, qd, qdd, x0, mm, 1e-3, lean=lean)
            assert not div
            runs[lean] = (X, TAU, ctrl.saturation_counts(TAU))
    assert runs[False][2].sum() > 0
    for a, b in zip(runs[True], runs[False]):
        assert np.array_equal(a, b)


FAST_X_TOL = 1e-12    # rad, rad/s: C loop vs Python loop (PyBullet's RNEA vs Pinocchio's: ~1e-15)
FAST_TAU_TOL = 1e-10  # N m


@pytest.mark.parametrize("hold, mismatch, extra", [
    ("controlled", {}, {}), ("locked", {}, {}),
    ("controlled", {"mass_scale": HEAVY}, {}), ("locked", {"payload": 0.5}, {}),
    ("controlled", {"mass_scale": HEAVY}, {"ki": 8000.0}),
    ("locked", {"mass_scale": HEAVY}, {"observer": 0.002}),
    ("locked", {"payload": 0.5}, {"ki": 8000.0, "observer": 0.002}),
    ("locked", {"noise_q": 1e-5, "noise_qd": 1e-3, "seed": 4}, {}),
    ("controlled", {"delay_steps": 2, "mass_scale": HEAVY}, {"observer": 0.002})])
def test_c_loop_matches_the_python_loop(robot, dyn, fast, hold, mismatch, extra):
    """armplan.sim._fastsim steps computed torque in C; the Python loop is the reference. On the
    exact model and with a plant heavier than the model (the C loop's model world then
    differs from its plant world), with integral action and the disturbance observer."""
    pytest.importorskip("armplan.sim._fastsim")
    cfg = dict(controllers=CT, hold=hold, observer_time_constant=extra.get("observer"))
    n = robot.nq if hold == "controlled" else robot.chain("right").n
    gains = Gains.from_values(n, 400.0, 40.0, extra.get("ki", 0.0))
    mm = Mismatch(**mismatch)
    runs = {}
    for flag in (True, False):
        runs[flag] = simulate(fast, robot, dynamics=dyn, config=SimConfig(**cfg, fast_loop=flag),
                              mismatch=mm, gains=gains).primary
    c, py = runs[True], runs[False]
    assert c.stepper == "c" and py.stepper == "python"
    np.testing.assert_allclose(c.arrays.q, py.arrays.q, rtol=0, atol=FAST_X_TOL)
    np.testing.assert_allclose(c.arrays.tau, py.arrays.tau, rtol=0, atol=FAST_TAU_TOL)
    assert c.hand_error_max_mm == pytest.approx(py.hand_error_max_mm, rel=1e-9, abs=1e-9)
    assert c.saturated_fraction == py.saturated_fraction


def test_c_loop_not_for_pd_or_unmodelled_friction(robot, dyn, move):
    """Unmodelled friction and PD run in Python."""
    pytest.importorskip("armplan.sim._fastsim")
    cases = [(SimConfig(controllers=("pd_gravity",)), Mismatch()),
             (SimConfig(controllers=CT), Mismatch(friction_scale=1.5))]
    for cfg, mm in cases:
        r = simulate(move, robot, dynamics=dyn, config=cfg, mismatch=mm).primary
        assert r.stepper == "python", (cfg, mm)
