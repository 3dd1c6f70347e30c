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
 * Contacts (optional): every `every` steps the plant's q_k is set in a third DIRECT world, the
 * contact world of armplan.sim.contacts (the robot with its collision geometry, the obstacles,
 * link pairs filtered to the checked ones), Bullet's collision detection runs, and points with
 * a negative distance are counted per checked pair (steps in contact, the first step and pair,
 * the deepest distance), as ContactWorld.check does for the Python loops.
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

/* Steps between checks for a pending signal (Ctrl-C), which need the GIL: 1000 steps are
 * ~0.1 s of CPU with contacts checked, ~0.03 s without. */
#define SIGNAL_EVERY 1000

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
    H (*filter_init)(H);
    void (*filter_pair)(H, int, int, int, int, int);
    H (*detect_init)(H);
    H (*contact_init)(H);
    void (*contact_body_a)(H, int);
    void (*contact_get)(H, void *);
} B;

/* PyBullet's b3ContactPointData and b3ContactInformation (SharedMemoryPublic.h, 3.x) */
struct contact_point {
    int flags, body_a, body_b, link_a, link_b;
    double pos_a[3], pos_b[3], normal_b[3], distance, normal_force, friction1, friction2,
        friction_dir1[3], friction_dir2[3];
};
struct contact_info {
    int count;
    struct contact_point *points;
};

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
    SYM(filter_init, "b3CollisionFilterCommandInit");
    SYM(filter_pair, "b3SetCollisionFilterPair");
    SYM(detect_init, "b3InitPerformCollisionDetectionCommand");
    SYM(contact_init, "b3InitRequestContactPointInformation");
    SYM(contact_body_a, "b3SetContactFilterBodyA");
    SYM(contact_get, "b3GetContactPointInformation");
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

/* The contact world of armplan.sim.contacts.ContactWorld: the robot with its geometry and the
 * obstacles' body, every link pair filtered on (checked) or off; the joints the simulation
 * does not move at their start values. The tables map a link pair to a checked pair's index
 * (or -1): self_table[(a + 1) L + b + 1] for robot links a, b (-1 = base), scene_table[(a + 1)
 * S + s] for robot link a and obstacle link s. */
typedef struct {
    int on, body, scene, L, S, P, every;
    const int *sim, *self_table, *scene_table;
    int *counts, *stats, *stamp; /* stats: steps checked, steps in contact, first step, pair */
    double *deepest;
    H cl;
} contacts_t;

static int contacts_open(contacts_t *c, const char *robot, const char *scene, int flags,
                         const int *fix, const double *fixq, int nfix) {
    c->cl = B.connect_direct();
    if (!c->cl) return -1;
    H cmd = B.load_urdf(c->cl, robot);
    B.urdf_fixed_base(cmd, 1);
    B.urdf_flags(cmd, flags);
    c->body = B.status_body(B.submit(c->cl, cmd));
    if (c->body < 0) return -1;
    c->scene = -1;
    if (scene[0]) {
        cmd = B.load_urdf(c->cl, scene);
        B.urdf_fixed_base(cmd, 1);
        c->scene = B.status_body(B.submit(c->cl, cmd));
        if (c->scene < 0) return -1;
    }
    for (int a = -1; a < c->L - 1; a++) {
        for (int b = a + 1; b < c->L - 1; b++) {
            cmd = B.filter_init(c->cl);
            B.filter_pair(cmd, c->body, c->body, a, b,
                          c->self_table[(a + 1) * c->L + b + 1] >= 0);
            B.submit(c->cl, cmd);
        }
        if (c->scene < 0) continue;
        for (int s = -1; s < c->S; s++) {
            cmd = B.filter_init(c->cl);
            B.filter_pair(cmd, c->body, c->scene, a, s,
                          s >= 0 && c->scene_table[(a + 1) * c->S + s] >= 0);
            B.submit(c->cl, cmd);
        }
    }
    if (nfix) {
        cmd = B.pose_init(c->cl, c->body);
        for (int i = 0; i < nfix; i++) B.pose_q(c->cl, cmd, fix[i], fixq[i]);
        B.submit(c->cl, cmd);
    }
    return 0;
}

static int link_ok(int link, int count) { return link >= -1 && link < count - 1; }

/* step k, the plant's q (n): count the checked pairs in contact (negative distance) */
static void contacts_check(contacts_t *c, int k, const double *q, int n) {
    H cmd = B.pose_init(c->cl, c->body);
    for (int j = 0; j < n; j++) B.pose_q(c->cl, cmd, c->sim[j], q[j]);
    B.submit(c->cl, cmd);
    B.submit(c->cl, B.detect_init(c->cl));
    cmd = B.contact_init(c->cl);
    B.contact_body_a(cmd, c->body);
    B.submit(c->cl, cmd);
    struct contact_info info = {0, NULL};
    B.contact_get(c->cl, &info);
    int any = 0;
    for (int i = 0; i < info.count; i++) {
        const struct contact_point *p = info.points + i;
        if (!(p->distance < 0.0)) continue;
        int id = -1;
        if (p->body_a == c->body && p->body_b == c->body) {
            if (link_ok(p->link_a, c->L) && link_ok(p->link_b, c->L))
                id = c->self_table[(p->link_a + 1) * c->L + p->link_b + 1];
        } else if (c->scene >= 0 && (p->body_a == c->body || p->body_b == c->body)) {
            int a = p->body_a == c->body ? p->link_a : p->link_b;
            int s = p->body_a == c->body ? p->link_b : p->link_a;
            if (link_ok(a, c->L) && s >= 0 && s < c->S) id = c->scene_table[(a + 1) * c->S + s];
        }
        if (id < 0 || id >= c->P) continue;
        if (c->stamp[id] != k + 1) {
            c->stamp[id] = k + 1;
            c->counts[id]++;
        }
        any = 1;
        if (p->distance < c->deepest[0]) c->deepest[0] = p->distance;
        if (c->stats[2] < 0) {
            c->stats[2] = k;
            c->stats[3] = id;
        }
    }
    c->stats[0]++;
    if (any) c->stats[1]++;
}

static PyObject *track(PyObject *self, PyObject *args) {
    (void)self;
    const char *lib, *plant_urdf, *model_urdf;
    int flags, n, N;
    double gravity, dt, alpha;
    int use_i, use_d, delay, use_noise;
    Py_buffer jb, ub, x0b, cb, kpb, kvb, lob, hib, fvmb, fcmb, epmb, fvpb, fcpb, eppb, kib, qdb,
        nzb, Xb, Tb;
    PyObject *contact_args = Py_None;
    if (!PyArg_ParseTuple(args, "sssiddiiy*y*y*y*y*y*y*y*y*y*y*y*y*y*iy*y*idiiy*w*w*|O", &lib,
                          &plant_urdf, &model_urdf, &flags, &gravity, &dt, &n, &N, &jb, &ub,
                          &x0b, &cb, &kpb, &kvb, &lob, &hib, &fvmb, &fcmb, &epmb, &fvpb, &fcpb,
                          &eppb, &use_i, &kib, &qdb, &use_d, &alpha, &delay, &use_noise, &nzb,
                          &Xb, &Tb, &contact_args))
        return NULL;
    Py_buffer *all[] = {&jb, &ub, &x0b, &cb, &kpb, &kvb, &lob, &hib, &fvmb, &fcmb, &epmb,
                        &fvpb, &fcpb, &eppb, &kib, &qdb, &nzb, &Xb, &Tb};
    PyObject *ret = NULL;
    H plant = NULL, model = NULL;
    double *buf = NULL;
    contacts_t con;
    memset(&con, 0, sizeof(con));
    const char *c_robot = "", *c_scene = "";
    int c_flags = 0;
    Py_buffer simb, fixb, fqb, stb, scb, cntb, sttb, dpb;
    int have_c = 0;
    if (contact_args != Py_None) {
        if (!PyArg_ParseTuple(contact_args, "ssiiy*y*y*y*y*iiiw*w*w*", &c_robot, &c_scene,
                              &c_flags, &con.every, &simb, &fixb, &fqb, &stb, &scb, &con.L,
                              &con.S, &con.P, &cntb, &sttb, &dpb)) {
            for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
            return NULL;
        }
        have_c = 1;
        con.on = 1;
    }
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
    if (have_c) {
        if (con.every < 1 || con.L < 1 || con.S < 0 || con.P < 0 ||
            need(&simb, n, sizeof(int), "contact joint_index") ||
            fixb.len % sizeof(int) || fqb.len != (fixb.len / (Py_ssize_t)sizeof(int)) * 8 ||
            need(&stb, (Py_ssize_t)con.L * con.L, sizeof(int), "self_table") ||
            (con.S && need(&scb, (Py_ssize_t)con.L * con.S, sizeof(int), "scene_table")) ||
            need(&cntb, con.P, sizeof(int), "counts") || need(&sttb, 4, sizeof(int), "stats") ||
            need(&dpb, 1, 8, "deepest")) {
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_ValueError, "armplan.sim._fastsim: bad contact arrays");
            goto done;
        }
        con.sim = simb.buf;
        con.self_table = stb.buf;
        con.scene_table = scb.buf;
        con.counts = cntb.buf;
        con.stats = sttb.buf;
        con.deepest = dpb.buf;
        memset(con.counts, 0, sizeof(int) * (size_t)con.P);
        con.stats[0] = con.stats[1] = 0;
        con.stats[2] = con.stats[3] = -1;
        con.deepest[0] = 0.0;
        con.stamp = calloc((size_t)con.P + 1, sizeof(int));
        if (!con.stamp) {
            PyErr_NoMemory();
            goto done;
        }
    }
    if (load_api(lib)) goto done;
    if (have_c && contacts_open(&con, c_robot, c_scene, c_flags, fixb.buf, fqb.buf,
                                (int)(fixb.len / (Py_ssize_t)sizeof(int)))) {
        PyErr_SetString(PyExc_RuntimeError,
                        "armplan.sim._fastsim: PyBullet could not load the contact world");
        goto done;
    }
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
    int k = 0, diverged = 0, failed = 0, have_prev = 0, interrupted = 0;
    double t0 = now();
    Py_BEGIN_ALLOW_THREADS
    for (k = 0; k < N; k++) {
        int bid, nq, nu, dof;
        if (k % SIGNAL_EVERY == 0 && k > 0) { /* Ctrl-C: a KeyboardInterrupt within ~0.1 s */
            Py_BLOCK_THREADS
            interrupted = PyErr_CheckSignals() < 0;
            Py_UNBLOCK_THREADS
            if (interrupted) break;
        }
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
        if (con.on && k % con.every == 0) contacts_check(&con, k, q, n);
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
    if (interrupted) goto done; /* the exception (KeyboardInterrupt) is set */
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
    if (con.cl) B.disconnect(con.cl);
    free(con.stamp);
    for (size_t i = 0; i < sizeof(all) / sizeof(all[0]); i++) PyBuffer_Release(all[i]);
    if (have_c) {
        Py_buffer *more[] = {&simb, &fixb, &fqb, &stb, &scb, &cntb, &sttb, &dpb};
        for (size_t i = 0; i < sizeof(more) / sizeof(more[0]); i++) PyBuffer_Release(more[i]);
    }
    return ret;
}

static PyMethodDef methods[] = {
    {"track", track, METH_VARARGS,
     "track(pybullet_so, plant_urdf, model_urdf, urdf_flags, gravity, dt, n, N, joint_index, "
     "u_index, x0, c, kp, kv, lo, hi, fv_m, fc_m, eps_m, fv_p, fc_p, eps_p, use_i, ki, q_d, "
     "use_d, alpha, delay, use_noise, noise, X, TAU[, contacts]) -> "
     "(steps, wall_s, diverged); contacts: (robot_urdf, scene_urdf, flags, every, joint_index, "
     "fixed_index, fixed_q, self_table, scene_table, L, S, P, counts, stats, deepest), see "
     "armplan.sim.contacts.ContactWorld.c_args"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moddef = {PyModuleDef_HEAD_INIT, "_fastsim",
                                    "The computed-torque stepping loop in C (see _fastsim.c).",
                                    -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__fastsim(void) {
    PyObject *m = PyModule_Create(&moddef);
    /* track() takes the contact world (armplan.sim.contacts): a build without it is stale */
    if (m && PyModule_AddIntConstant(m, "CONTACTS", 1) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
