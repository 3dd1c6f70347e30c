/* armplan.sim._fastsim: the computed-torque stepping loop of armplan.sim.simulate, in C.
 *
 * The Python loop (armplan.sim.simulate._track_plain) spends ~18 us per 1 ms step in numpy and
 * Pinocchio calls on top of PyBullet's ~17 us, which caps it near 28x real time; this loop
 * makes the same calls from C. It uses PyBullet's own C API: the b3* functions inside the
 * pybullet extension module, looked up with dlsym at run time (nothing links against
 * PyBullet at build time, and the Python loop remains the fallback where this module was
 * not built). Two DIRECT worlds: the plant, stepped, and the controller's model, never
 * stepped, whose inverse dynamics give M(q) tau' + V + G of eq 24-26 (PyBullet's RNEA on
 * the same URDF agrees with Pinocchio to ~1e-14, tested).
 *
 * Per step k: read q, qd of the plant; tau' = c_k - Kp q - Kv qd (c_k = qdd_d + Kv qd_d +
 * Kp q_d, prepared by the caller) [+ Ki ie]; tau = clip(ID_model(q, qd, tau') + F_model(qd)
 * [+ d_hat], lo, hi) is logged; the plant is given tau - F_plant(qd) (friction acts as a
 * torque, as in the Python loop); step. F(qd) = fv qd + fc tanh(qd / eps). Optional, as
 * armplan.sim.control.ComputedTorque: integral action (ie += dt (q_d - q) while the joint is not
 * clipped) and a disturbance observer (d = tau_{k-1} - F_model(qd_{k-1}) - ID_model(q_{k-1},
 * qd_{k-1}, (qd_k - qd_{k-1}) / dt), d_hat += alpha (d - d_hat)). The controller measures
 * the state `delay` steps old plus the caller's sensor noise (the plant's friction acts on
 * the true velocity). Units: rad, rad/s, N m, s.
 *
 * Layout required (checked by the caller): every joint of the URDF movable, in the order of
 * the state vectors, fixed base (PyBullet's state then has 7 base coordinates and 6 base
 * velocities before the joints).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <dlfcn.h>
#include <math.h>
#include <string.h>
#include <time.h>

typedef void *H; /* b3PhysicsClientHandle, b3SharedMemoryCommandHandle, b3SharedMemoryStatusHandle */

static struct {
    int ready;
    H (*connect_direct)(void);
    void (*disconnect)(H);
    H (*submit)(H, H);
    int (*status_type)(H);
    H (*load_urdf)(H, const char *);
    int (*urdf_fixed_base)(H, int);
    int (*urdf_flags)(H, int);
    int (*status_body)(H);
    H (*param_init)(H);
    int (*param_gravity)(H, double, double, double);
    int (*param_timestep)(H, double);
    H (*dyn_init)(H);
    int (*dyn_lin_damping)(H, int, double);
    int (*dyn_ang_damping)(H, int, double);
    H (*ctrl_init)(H, int, int);
    int (*ctrl_velocity)(H, int, double);
    int (*ctrl_max_force)(H, int, double);
    int (*ctrl_torque)(H, int, double);
    H (*pose_init)(H, int);
    int (*pose_q)(H, H, int, double);
    int (*pose_qd)(H, H, int, double);
    H (*state_init)(H, int);
    int (*state_get)(H, int *, int *, int *, const double **, const double **,
                     const double **, const double **);
    H (*id_init)(H, int, const double *, int, const double *, const double *, int);
    int (*id_get)(H, int *, int *, double *);
    H (*step_init)(H);
} B;

static int load_api(const char *path) {
    if (B.ready) return 0;
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        PyErr_Format(PyExc_ImportError, "armplan.sim._fastsim: cannot open %s: %s", path, dlerror());
        return -1;
    }
#define SYM(field, name)                                                                   \
    do {                                                                                   \
        *(void **)(&B.field) = dlsym(lib, name);                                           \
        if (!B.field) {                                                                    \
            PyErr_Format(PyExc_ImportError, "armplan.sim._fastsim: %s not in %s", name, path);  \
            return -1;                                                                     \
        }                                                                                  \
    } while (0)
    SYM(connect_direct, "b3ConnectPhysicsDirect");
    SYM(disconnect, "b3DisconnectSharedMemory");
    SYM(submit, "b3SubmitClientCommandAndWaitStatus");
    SYM(status_type, "b3GetStatusType");
    SYM(load_urdf, "b3LoadUrdfCommandInit");
    SYM(urdf_fixed_base, "b3LoadUrdfCommandSetUseFixedBase");
    SYM(urdf_flags, "b3LoadUrdfCommandSetFlags");
    SYM(status_body, "b3GetStatusBodyIndex");
    SYM(param_init, "b3InitPhysicsParamCommand");
    SYM(param_gravity, "b3PhysicsParamSetGravity");
    SYM(param_timestep, "b3PhysicsParamSetTimeStep");
    SYM(dyn_init, "b3InitChangeDynamicsInfo");
    SYM(dyn_lin_damping, "b3ChangeDynamicsInfoSetLinearDamping");
    SYM(dyn_ang_damping, "b3ChangeDynamicsInfoSetAngularDamping");
    SYM(ctrl_init, "b3JointControlCommandInit2");
    SYM(ctrl_velocity, "b3JointControlSetDesiredVelocity");
    SYM(ctrl_max_force, "b3JointControlSetMaximumForce");
    SYM(ctrl_torque, "b3JointControlSetDesiredForceTorque");
    SYM(pose_init, "b3CreatePoseCommandInit");
    SYM(pose_q, "b3CreatePoseCommandSetJointPosition");
    SYM(pose_qd, "b3CreatePoseCommandSetJointVelocity");
    SYM(state_init, "b3RequestActualStateCommandInit");
    SYM(state_get, "b3GetStatusActualState");
    SYM(id_init, "b3CalculateInverseDynamicsCommandInit2");
    SYM(id_get, "b3GetStatusInverseDynamicsJointForces");
    SYM(step_init, "b3InitStepSimulationCommand");
#undef SYM
    B.ready = 1;
    return 0;
}

/* a world with one fixed-base body from a URDF file; returns the body id or -1 */
static int world(H cl, const char *urdf, int flags, double gravity, double dt) {
    H cmd = B.param_init(cl);
    B.param_gravity(cmd, 0.0, 0.0, -gravity);
    B.param_timestep(cmd, dt);
    B.submit(cl, cmd);
    cmd = B.load_urdf(cl, urdf);
    B.urdf_fixed_base(cmd, 1);
    B.urdf_flags(cmd, flags);
    int body = B.status_body(B.submit(cl, cmd));
    if (body < 0) return -1;
    cmd = B.dyn_init(cl);
    B.dyn_lin_damping(cmd, body, 0.0);
    B.dyn_ang_damping(cmd, body, 0.0);
    B.submit(cl, cmd);
    return body;
}


static int need(Py_buffer *b, Py_ssize_t count, Py_ssize_t itemsize, const char *what) {
    if (b->len != count * itemsize) {
        PyErr_Format(PyExc_ValueError, "armplan.sim._fastsim: %s has %zd bytes, expected %zd", what,
                     b->len, count * itemsize);
        return -1;
    }
    return 0;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static PyObject *track(PyObject *self, PyObject *args) {
    (void)self;
    const char *lib, *plant_urdf, *model_urdf;
    int flags, n, N;
    double gravity, dt, alpha;
    int use_i, use_d, delay, use_noise;
    Py_buffer jb, ub, x0b, cb, kpb, kvb, lob, hib, fvmb, fcmb, epmb, fvpb, fcpb, eppb, kib, qdb,
        nzb, Xb, Tb;
    if (!PyArg_ParseTuple(args, "sssiddiiy*y*y*y*y*y*y*y*y*y*y*y*y*y*iy*y*idiiy*w*w*", &lib,
                          &plant_urdf, &model_urdf, &flags, &gravity, &dt, &n, &N, &jb, &ub,
                          &x0b, &cb, &kpb, &kvb, &lob, &hib, &fvmb, &fcmb, &epmb, &fvpb, &fcpb,
                          &eppb, &use_i, &kib, &qdb, &use_d, &alpha, &delay, &use_noise, &nzb,
                          &Xb, &Tb))
        return NULL;
    Py_buffer *all[] = {&jb, &ub, &x0b, &cb, &kpb, &kvb, &lob, &hib, &fvmb, &fcmb, &epmb,
                        &fvpb, &fcpb, &eppb, &kib, &qdb, &nzb, &Xb, &Tb};
    PyObject *ret = NULL;
    H plant = NULL, model = NULL;
    double *buf = NULL;
    if (n < 1 || n > 64 || N < 1 || delay < 0) {
        PyErr_SetString(PyExc_ValueError, "armplan.sim._fastsim: bad sizes");
        goto done;
    }
    if (need(&jb, n, sizeof(int), "joint_index") || need(&ub, n, sizeof(int), "u_index") ||
        need(&x0b, 2 * n, 8, "x0") || need(&cb, (Py_ssize_t)N * n, 8, "c") ||
        need(&kpb, n, 8, "kp") || need(&kvb, n, 8, "kv") || need(&lob, n, 8, "lo") ||
        need(&hib, n, 8, "hi") || need(&fvmb, n, 8, "fv_model") ||
        need(&fcmb, n, 8, "fc_model") || need(&epmb, n, 8, "eps_model") ||
        need(&fvpb, n, 8, "fv_plant") || need(&fcpb, n, 8, "fc_plant") ||
        need(&eppb, n, 8, "eps_plant") || need(&kib, n, 8, "ki") ||
        need(&qdb, (Py_ssize_t)N * n, 8, "q_d") ||
        (use_noise && need(&nzb, (Py_ssize_t)N * 2 * n, 8, "noise")) ||
        need(&Xb, (Py_ssize_t)N * 2 * n, 8, "X") ||
        need(&Tb, (Py_ssize_t)N * n, 8, "TAU"))
        goto done;
    if (load_api(lib)) goto done;
    const int *jidx = jb.buf, *uidx = ub.buf;
    const double *x0 = x0b.buf, *C = cb.buf, *kp = kpb.buf, *kv = kvb.buf, *lo = lob.buf,
                 *hi = hib.buf, *fvm = fvmb.buf, *fcm = fcmb.buf, *epm = epmb.buf,
                 *fvp = fvpb.buf, *fcp = fcpb.buf, *epp = eppb.buf, *ki = kib.buf,
                 *Qd = qdb.buf, *noise = nzb.buf;
    double *X = Xb.buf, *TAU = Tb.buf;
    plant = B.connect_direct();
    model = B.connect_direct();
    if (!plant || !model) {
        PyErr_SetString(PyExc_RuntimeError, "armplan.sim._fastsim: PyBullet did not connect");
        goto done;
    }
    int pb = world(plant, plant_urdf, flags, gravity, dt);
    int mb = world(model, model_urdf, flags, gravity, dt);
    if (pb < 0 || mb < 0) {
        PyErr_SetString(PyExc_RuntimeError, "armplan.sim._fastsim: PyBullet could not load a URDF");
        goto done;
    }
    /* default velocity motors off (they brake otherwise), then the start state */
    H cmd = B.ctrl_init(plant, pb, 0 /* CONTROL_MODE_VELOCITY */);
    for (int j = 0; j < n; j++) {
        B.ctrl_velocity(cmd, uidx[j], 0.0);
        B.ctrl_max_force(cmd, uidx[j], 0.0);
    }
    B.submit(plant, cmd);
    cmd = B.pose_init(plant, pb);
    for (int j = 0; j < n; j++) {
        B.pose_q(plant, cmd, jidx[j], x0[j]);
        B.pose_qd(plant, cmd, jidx[j], x0[n + j]);
    }
    B.submit(plant, cmd);
    buf = calloc(14 * (size_t)n, sizeof(double));
    if (!buf) {
        PyErr_NoMemory();
        goto done;
    }
    double *q = buf, *qd = buf + n, *a = buf + 2 * n, *f = buf + 3 * n, *ie = buf + 4 * n,
           *dhat = buf + 5 * n, *q0 = buf + 6 * n, *qd0 = buf + 7 * n, *tau0 = buf + 8 * n,
           *f0 = buf + 9 * n, *acc = buf + 10 * n, *r0 = buf + 11 * n, *qm = buf + 12 * n,
           *qdm = buf + 13 * n;
    int k = 0, diverged = 0, failed = 0, have_prev = 0;
    double t0 = now();
    Py_BEGIN_ALLOW_THREADS
    for (k = 0; k < N; k++) {
        int bid, nq, nu, dof;
        const double *root, *Q, *QD, *rf;
        H st = B.submit(plant, B.state_init(plant, pb));
        if (!B.state_get(st, &bid, &nq, &nu, &root, &Q, &QD, &rf)) { failed = 1; break; }
        double *x = X + (size_t)k * 2 * n;
        const double *c = C + (size_t)k * n;
        for (int j = 0; j < n; j++) {
            q[j] = Q[7 + j];   /* fixed base: 7 base coordinates, then the joints */
            qd[j] = QD[6 + j]; /* 6 base velocities, then the joints */
            x[j] = q[j];
            x[n + j] = qd[j];
            if (!(fabs(q[j]) < 1e3 && fabs(qd[j]) < 1e3)) diverged = 1;
        }
        if (diverged) break;
        /* what the controller measures: the state `delay` steps ago, plus sensor noise */
        const double *xm = X + (size_t)(k >= delay ? k - delay : 0) * 2 * n;
        const double *nz = use_noise ? noise + (size_t)k * 2 * n : NULL;
        for (int j = 0; j < n; j++) {
            qm[j] = nz ? xm[j] + nz[j] : xm[j];
            qdm[j] = nz ? xm[n + j] + nz[n + j] : xm[n + j];
            a[j] = c[j] - kp[j] * qm[j] - kv[j] * qdm[j];
            if (use_i) a[j] += ki[j] * ie[j];
        }
        st = B.submit(model, B.id_init(model, mb, qm, n, qdm, a, n));
        if (!B.id_get(st, &bid, &dof, f) || dof != n) { failed = 2; break; }
        if (use_d && have_prev) { /* the observer's model of the last step */
            for (int j = 0; j < n; j++) acc[j] = (qdm[j] - qd0[j]) / dt;
            st = B.submit(model, B.id_init(model, mb, q0, n, qd0, acc, n));
            if (!B.id_get(st, &bid, &dof, r0) || dof != n) { failed = 2; break; }
        }
        double *tau = TAU + (size_t)k * n;
        const double *qdk = Qd + (size_t)k * n;
        cmd = B.ctrl_init(plant, pb, 1 /* CONTROL_MODE_TORQUE */);
        for (int j = 0; j < n; j++) {
            double fm = fvm[j] * qdm[j] + fcm[j] * tanh(qdm[j] / epm[j]);
            double u = f[j] + fm;
            if (use_d && have_prev) {
                dhat[j] += alpha * ((tau0[j] - f0[j] - r0[j]) - dhat[j]);
                u += dhat[j];
            }
            double t = u < lo[j] ? lo[j] : (u > hi[j] ? hi[j] : u);
            tau[j] = t;
            if (use_i && t == u) ie[j] += dt * (qdk[j] - qm[j]); /* no windup while clipped */
            if (use_d) {
                q0[j] = qm[j];
                qd0[j] = qdm[j];
                tau0[j] = t;
                f0[j] = fm;
            }
            B.ctrl_torque(cmd, uidx[j], t - fvp[j] * qd[j] - fcp[j] * tanh(qd[j] / epp[j]));
        }
        have_prev = 1;
        B.submit(plant, cmd);
        B.submit(plant, B.step_init(plant));
    }
    Py_END_ALLOW_THREADS
    double wall = now() - t0;
    if (failed) {
        PyErr_Format(PyExc_RuntimeError, "armplan.sim._fastsim: PyBullet %s failed at step %d",
                     failed == 1 ? "state request" : "inverse dynamics", k);
        goto done;
    }
    ret = Py_BuildValue("idi", k, wall, diverged);
done:
    free(buf);
    if (plant) B.disconnect(plant);
    if (model) B.disconnect(model);
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
    return ret;
}

static PyMethodDef methods[] = {
    {"track", track, METH_VARARGS,
     "track(pybullet_so, plant_urdf, model_urdf, urdf_flags, gravity, dt, n, N, joint_index, "
     "u_index, x0, c, kp, kv, lo, hi, fv_m, fc_m, eps_m, fv_p, fc_p, eps_p, use_i, ki, q_d, "
     "use_d, alpha, delay, use_noise, noise, X, TAU) -> "
     "(steps, wall_s, diverged)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moddef = {PyModuleDef_HEAD_INIT, "_fastsim",
                                    "The computed-torque stepping loop in C (see _fastsim.c).",
                                    -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__fastsim(void) { return PyModule_Create(&moddef); }
