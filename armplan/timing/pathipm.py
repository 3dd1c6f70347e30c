"""A structure-exploiting interior-point solver of the fixed-path timing NLP, with nothing to build.

The NLP is the one of :func:`armplan.timing.optimize.fixed_path_nlp` (the same rows at the
same points, the same objective ``sum 2 d_i / (c_i + c_{i+1})``, the same variables: the path
speed c and acceleration a at the grid points, the speed at the midpoints and at the extra
points near the ends). Every row of a point depends on at most four variables of its own and
the neighbouring points, so with the variables ordered point by point the Newton matrix of a
primal-dual interior-point method (the Hessian of the Lagrangian plus J^T Sigma J of the
inequality rows, summed point by point) is banded: its definiteness is tested by a banded
Cholesky factorization and each step solves the KKT system [M A^T; A 0] (A: the equality rows,
continuity of b = c^2 and the midpoint speeds) by a banded LU with the multipliers interleaved
(LAPACK gbtrf/gbtrs through scipy). Every row is linear in eight features of its point's
intermediates (c, b, a, 1, c b, c a, c a'_R, c a'_L) besides the torque rows' Coulomb tanh, so
the values, Jacobians and Hessians of all the rows of all the points are a few batched
products with coefficients set once per solve (:func:`_coefficients`; checked against the
CasADi rows of :func:`armplan.timing.pathrows.point_functions` by
tests/test_timing_pathipm.py); the band leaves out the pairs of variables no row couples
(a_{i-1} and a_{i+1} of a grid point: half-bandwidth 6, where 10 with them), and the KKT order
keeps the LU's at 10 (a midpoint's and an extra point's speed multiplier after that speed,
interval i's continuity multiplier before c_{i+1}). Nothing is built per grid size: IPOPT's
build of the same NLP takes 1-25 s per grid size and process.

The algorithm is IPOPT's primal-dual barrier method (Waechter and Biegler 2006): slacks for
the two-sided rows, the bounds kept strictly by the fraction-to-the-boundary rule,
Fiacco-McCormick decrease of the barrier parameter, a filter line search with the switching
condition, and a weight on A^T A, then a diagonal shift, until the Newton matrix is positive
definite (no restoration phase, no second-order correction of the line search); each step
adds Mehrotra's corrector (the affine step's second-order complementarity terms, one more
back-solve with the same LU; 819 against 968 iterations on the bench's 16 seeded paths, its
Cartesian path and the 14 examples, solver CPU 0.92-0.94x). The accepted trial point's
evaluations are the next iteration's. It reports failure (the caller then hands the problem
to IPOPT) if it does not converge in ``MAX_ITER`` iterations. A re-solve after the 1 kHz
check (limits shrunk locally) starts from the previous primal-dual point with the barrier
parameter ``MU_WARM`` (on the bench's Cartesian path 5 iterations, IPOPT warm-started 9).
"""

from __future__ import annotations

import logging
from types import SimpleNamespace

import numpy as np
from scipy.linalg import cholesky_banded
from scipy.linalg.lapack import dgbtrf, dgbtrs


TOL = 1e-6
"""Convergence: the scaled KKT error (dual infeasibility, row infeasibility, complementarity)."""
MAX_ITER = 150
MU_INIT = 1e-2
MU_WARM = 1e-7
"""Barrier parameter of a re-solve from the previous solution (the limits changed locally)."""
KAPPA_EPS, KAPPA_MU, THETA_MU = 100.0, 0.2, 1.5
"""Barrier updates: mu goes down to max(KAPPA_MU mu, mu^THETA_MU) once the barrier problem's
error is below KAPPA_EPS mu. With IPOPT's 0.1 start and KAPPA_EPS 10 the first solves took
27-35 iterations (bench paths, examples); with these 19-30, the same durations on the 16
seeded paths, the Cartesian paths and the 14 examples."""
BOUND_PUSH = 1e-2
WARM_PUSH = 1e-3
ARMIJO = 1e-4
FREE = 1e20
START_EXCESS = 10.0
"""A start whose rows exceed their limits more than this many times is left to IPOPT."""
LS_MAX = 30

log = logging.getLogger(__name__)

_GRID_DATA = ("dq", "ddq", "dddq", "dddqL", "ta", "tb", "tc", "v", "am", "jm", "tm")
_MID_DATA = ("dq", "ddq", "dddq", "ta", "tb", "tc", "v", "am", "jm", "tm")
_SUB_DATA = ("dq", "ddq", "dddq", "v", "am", "jm")
_BLOCKS = {"grid": ("vel", "acc", "tau", "jerkL", "jerkR"),
           "end": ("vel", "acc", "tau", "jerkL", "jerkR"),
           "mid": ("vel", "acc", "tau", "jerkR"), "sub": ("vel", "acc", "jerkR")}
"""The row blocks (n rows each) of each kind of point, in the order of the NLP's rows."""
_ALL = _BLOCKS["grid"]
FC, FB, FA, F1, FCB, FCA, FCSR, FCSL = range(8)
"""The features of a point's intermediates z = (c, b, a, a'_right, a'_left) that every row
is linear in (besides the Coulomb friction of the torque rows): c, b, a, 1, c b, c a,
c a'_right, c a'_left."""


def _coefficients(kind: str, D: dict, n: int):
    """The rows of K points of one kind as coefficients of the features: C (K, 8, 5 n; the
    five blocks of ``_ALL``, zero where the kind has no such block), and the Coulomb term
    ``ft tanh(c fe)`` of the torque block (ft, fe: (K, n)). The rows are those of
    :func:`armplan.timing.pathrows.point_functions`: velocity q' c / v, acceleration
    (q'' b + q' a) / a_max, torque (ta a + tb b + tc + fv q' c + fc tanh(q' c / eps)) / tau_max,
    jerk c (q''' b + 3 q'' a + q' a') / j_max (q''' and a' left or right of the point)."""
    K = D["dq"].shape[0]
    C = np.zeros((K, 8, 5 * n))
    ft, fe = np.zeros((K, n)), np.zeros((K, n))
    dq, ddq = D["dq"], D["ddq"]
    for name in _BLOCKS[kind]:
        j = _ALL.index(name)
        r = slice(j * n, (j + 1) * n)
        if name == "vel":
            C[:, FC, r] = dq / D["v"]
        elif name == "acc":
            C[:, FB, r] = ddq / D["am"]
            C[:, FA, r] = dq / D["am"]
        elif name == "tau":
            tm = D["tm"]
            C[:, FA, r] = D["ta"] / tm
            C[:, FB, r] = D["tb"] / tm
            C[:, F1, r] = D["tc"] / tm
            C[:, FC, r] = D["fv"] * dq / tm
            ft[:] = D["fc"] / tm
            fe[:] = dq / D["eps"]
        else:
            jm = D["jm"]
            C[:, FCB, r] = (D["dddqL"] if name == "jerkL" else D["dddq"]) / jm
            C[:, FCA, r] = 3 * ddq / jm
            C[:, FCSL if name == "jerkL" else FCSR, r] = dq / jm
    return C, ft, fe


class _Kind:
    """K points (or rows) that share a local form: their variable indices G (K, nu; -1 =
    fixed, its value in ufix), and the scatter pattern of their local blocks into the band of
    the Newton matrix (upper storage, half-bandwidth w). ``zero`` (K, nu, nu) bool: the pairs
    of local variables whose block entry is structurally zero, left out of the band."""

    def __init__(self, G: np.ndarray, ufix: np.ndarray | None = None,
                 zero: np.ndarray | None = None, **kw):
        self.G = G
        self.K, self.nu = G.shape
        self.ufix = np.zeros(G.shape) if ufix is None else ufix
        self.zero = np.zeros((self.K, self.nu, self.nu), dtype=bool) if zero is None else zero
        self.__dict__.update(kw)

    def pattern(self, nx: int, w: int) -> None:
        G = self.G
        gi = np.repeat(G[:, :, None], self.nu, axis=2)
        gj = np.repeat(G[:, None, :], self.nu, axis=1)
        self.bmask = ((gi >= 0) & (gj >= 0) & (gi <= gj) & ~self.zero).ravel()
        self.bflat = ((w + gi - gj) * nx + gj).ravel()[self.bmask]
        self.vmask = (G >= 0).ravel()
        self.vflat = G.ravel()[self.vmask]
        self.Gx = np.where(G >= 0, G, nx)  # gathers from the extended vector (last entry 0)

    def width(self) -> int:
        """The largest index distance of two coupled variables of one point."""
        G = self.G
        ok = (G[:, :, None] >= 0) & (G[:, None, :] >= 0) & ~self.zero
        dist = np.abs(G[:, :, None] - G[:, None, :])
        return int(dist[ok].max()) if ok.any() else 0

    def structure(self):
        return (self.bmask, self.bflat, self.vmask, self.vflat, self.Gx)

    def set_structure(self, st) -> None:
        self.bmask, self.bflat, self.vmask, self.vflat, self.Gx = st

    def u(self, xe: np.ndarray) -> np.ndarray:
        return xe[self.Gx] + self.ufix


def _ftb(v: np.ndarray, dv: np.ndarray, tau: float) -> float:
    """Largest step in (0, 1] keeping v + alpha dv >= (1 - tau) v (v > 0)."""
    worst = float(np.max(-dv / v, initial=0.0))  # the fastest relative decrease
    return 1.0 if worst <= tau else tau / worst


def band_mv(ab: np.ndarray, x: np.ndarray, w: int) -> np.ndarray:
    """(symmetric band matrix in upper storage) @ x: ``ab`` (w + 1, n) holds the diagonal in
    row w and superdiagonal k in row w - k from column k (LAPACK's upper band layout, as
    cholesky_banded(lower=False) takes it); ``x`` (n,); units those of the matrix times x."""
    y = ab[w] * x
    for k in range(1, w + 1):
        dk = ab[w - k, k:]
        y[:-k] += dk * x[k:]
        y[k:] += dk * x[:-k]
    return y


RHO = 1e2
"""Weight of A^T A added to the Newton matrix for its definiteness test (the step does not
depend on it; raised x100 before any diagonal shift)."""


class PathIPM:
    """The solver for N intervals, n joints and the extra points ``subs`` ((interval,
    fraction) pairs, :func:`armplan.timing.pathrows.end_subpoints`). Variables, point by
    point: (c_p, a_p) at grid point p (c_0 = sd_start and c_N = sd_end fixed), then the sd
    of the midpoint and of the extra points of interval p."""

    def __init__(self, N: int, n: int, subs: list[tuple[int, float]]):
        self.N, self.n, self.subs = N, n, subs
        S = len(subs)
        ic = np.full(N + 1, -1, dtype=int)
        ia = np.empty(N + 1, dtype=int)
        icm = np.empty(N, dtype=int)
        ics = np.empty(S, dtype=int)
        per: dict[int, list[int]] = {}
        for j, (i, _) in enumerate(subs):
            per.setdefault(i, []).append(j)
        k = 0
        for p in range(N + 1):
            if 0 < p < N:
                ic[p] = k
                k += 1
            ia[p] = k
            k += 1
            if p < N:
                icm[p] = k
                k += 1
                for j in per.get(p, []):
                    ics[j] = k
                    k += 1
        self.nx = k
        self.ic, self.ia, self.icm, self.ics = ic, ia, icm, ics
        self._struct = None
        self._kkt_idx = None

    # ------------------------------------------------------------------ problem data
    def _setup(self, P: np.ndarray) -> None:
        N, n, subs, nx = self.N, self.n, self.subs, self.nx
        M, S = 2 * N + 1, len(subs)
        at = [0]

        def take(size, rows=0):
            x = P[at[0]:at[0] + size]
            at[0] += size
            return x.reshape(n, rows).T if rows else x  # (rows, n)

        d = np.array(take(N))
        mats = {k: take(M * n, M) for k in _GRID_DATA}
        fv, fc, eps = (take(n) for _ in range(3))
        sd0, sd1 = take(1)[0], take(1)[0]
        smat = {k: take(S * n, S) for k in _SUB_DATA}
        self.d, self.sd = d, (sd0, sd1)
        ic, ia, icm, ics = self.ic, self.ia, self.icm, self.ics
        fr = {"fv": fv, "fc": fc, "eps": eps}

        def data(rows, names, src):
            out = {k: src[k][rows] for k in names}
            out.update({k: np.broadcast_to(v, (len(rows), n)) for k, v in fr.items()})
            return out

        def cfix(idx):  # fixed values of c at the given grid points (0 where c is a variable)
            return np.where(idx == 0, sd0, np.where(idx == N, sd1, 0.0))

        # The points, each with its local variables u (4) and the map z = T u (+ u_0^2 in b)
        # to its intermediates z = (c, b, a, a'_right, a'_left): the interior grid points,
        # the two ends, the midpoints, the extra points near the ends (the order of the NLP's
        # rows).
        iv = np.arange(N)
        dL, dR = np.r_[1.0, d], np.r_[d, 1.0]  # 1 where there is no interval (slope unused)
        # grid point p: u = (c_p, a_{p-1}, a_p, a_{p+1}) with c fixed at the ends (a_{-1} = a_0,
        # a_{N+1} = a_N there); b = c_p^2
        pg = np.r_[np.arange(1, N), 0, N]
        Gg = np.c_[ic[pg], ia[np.maximum(pg - 1, 0)], ia[pg], ia[np.minimum(pg + 1, N)]]
        fixg = np.zeros((N + 1, 4))
        fixg[:, 0] = cfix(pg)
        Tg = np.zeros((N + 1, 5, 4))
        Tg[:, 0, 0] = 1
        Tg[:, 2, 2] = 1
        Tg[:, 3, 2], Tg[:, 3, 3] = -1 / dR[pg], 1 / dR[pg]
        Tg[:, 4, 1], Tg[:, 4, 2] = -1 / dL[pg], 1 / dL[pg]
        zg = np.zeros((N + 1, 4, 4), dtype=bool)  # a_{p-1} and a_{p+1} share no row
        zg[:, 1, 3] = zg[:, 3, 1] = True
        Dg = data(2 * pg, _GRID_DATA, mats)
        Dg_in = {k: v[:N - 1] for k, v in Dg.items()}
        Dg_end = {k: v[N - 1:] for k, v in Dg.items()}
        # midpoints: u = (c_i, a_i, a_{i+1}, cm_i); b = c_i^2 + (3 a_i + a_{i+1}) d / 4
        Tm = np.zeros((N, 5, 4))
        Tm[:, 0, 3] = 1
        Tm[:, 1, 1], Tm[:, 1, 2] = 0.75 * d, 0.25 * d
        Tm[:, 2, 1] = Tm[:, 2, 2] = 0.5
        Tm[:, 3, 1], Tm[:, 3, 2] = -1 / d, 1 / d
        Gm = np.c_[ic[iv], ia[iv], ia[iv + 1], icm]
        fixm = np.zeros((N, 4))
        fixm[:, 0] = cfix(iv)
        # extra points near the ends: u = (c_i, a_i, a_{i+1}, cs_j)
        si = np.array([i for i, _ in subs], dtype=int)
        sf = np.array([f for _, f in subs])
        ds = d[si]
        sg = sf * ds
        al1, al2 = 2 * sg - sg ** 2 / ds, sg ** 2 / ds
        Ts = np.zeros((S, 5, 4))
        Ts[:, 0, 3] = 1
        Ts[:, 1, 1], Ts[:, 1, 2] = al1, al2
        Ts[:, 2, 1], Ts[:, 2, 2] = 1 - sf, sf
        Ts[:, 3, 1], Ts[:, 3, 2] = -1 / ds, 1 / ds
        Gs = np.c_[ic[si], ia[si], ia[si + 1], ics]
        fixs = np.zeros((S, 4))
        fixs[:, 0] = cfix(si)
        parts = [_coefficients("grid", Dg_in, n), _coefficients("end", Dg_end, n),
                 _coefficients("mid", data(np.arange(1, M, 2), _MID_DATA, mats), n),
                 _coefficients("sub", {k: smat[k] for k in _SUB_DATA}, n)]
        C = np.concatenate([p[0] for p in parts])
        self.pts = _Kind(np.vstack([Gg, Gm, Gs]), np.vstack([fixg, fixm, fixs]),
                         np.concatenate([zg, np.zeros((N + S, 4, 4), dtype=bool)]),
                         T=np.concatenate([Tg, Tm, Ts]), C=C,
                         CT=np.ascontiguousarray(C.transpose(0, 2, 1)),
                         ft=np.concatenate([p[1] for p in parts]),
                         fe=np.concatenate([p[2] for p in parts]))
        # the rows of each kind of point (its blocks among the five) and their bounds
        lo, off, keep = [], 0, []
        self.kinds = []
        for name, K in (("grid", N - 1), ("end", 2), ("mid", N), ("sub", S)):
            blocks = _BLOCKS[name]
            nr = len(blocks) * n
            lk = -np.ones((K, nr))
            if name == "end":  # no interval left of the first point nor right of the last
                lk[0, 3 * n:4 * n] = -np.inf
                lk[1, 4 * n:] = -np.inf
            lo.append(lk.ravel())
            keep.append(np.tile(np.repeat([b in blocks for b in _ALL], n), K))
            self.kinds.append(SimpleNamespace(name=name, K=K, nr=nr,
                                              rows=slice(off, off + K * nr)))
            off += K * nr
        self.rflat = np.flatnonzero(np.concatenate(keep))
        self.l = np.concatenate(lo)
        self.u = -self.l
        # no bound (the jerk beyond the ends): a bound too far to act, as IPOPT's 1e19
        self.l[~np.isfinite(self.l)] = -FREE
        self.u[~np.isfinite(self.u)] = FREE
        # equality rows h = sum q u^2 + sum l u: continuity of b, cm^2 = b_mid, cs^2 = b_sub
        one, zero = np.ones(N), np.zeros(N)
        Ge = np.vstack([np.c_[ic[iv], ic[iv + 1], ia[iv], ia[iv + 1]], Gm, Gs])
        fixe = np.vstack([np.c_[cfix(iv), cfix(iv + 1), zero, zero], fixm, fixs])
        q = np.vstack([np.c_[-one, one, zero, zero], np.c_[-one, zero, zero, one],
                       np.c_[-np.ones(S), np.zeros((S, 2)), np.ones(S)]])
        lc = np.vstack([np.c_[zero, zero, -d, -d], np.c_[zero, -0.75 * d, -0.25 * d, zero],
                        np.c_[np.zeros(S), -al1, -al2, np.zeros(S)]])
        self.eq = _Kind(Ge, fixe, q=q, lc=lc)
        # positivity (bounds): c at the interior grid points, cm, cs
        self.pos = np.r_[ic[1:N], icm, ics]
        # objective terms 2 d_i / (c_i + c_{i+1})
        self.obj = _Kind(np.c_[ic[iv], ic[iv + 1]], np.c_[cfix(iv), cfix(iv + 1)])
        allk = [self.pts, self.eq, self.obj]
        if self._struct is not None:  # the index patterns depend on (N, n, subs) only
            pats, self.w, self.kpos, self.kb_src, self.kb_dst, self.ka, self.kl = self._struct
            for k, st in zip(allk, pats):
                k.set_structure(st)
            return
        w = max(k.width() for k in allk)
        self.w = w
        for k in allk:
            k.pattern(nx, w)
        # KKT order: the multiplier of a midpoint's or an extra point's speed right after that
        # speed, the one of interval i's continuity right before c_{i+1} (a_N in the last):
        # the LU's half-bandwidth 10, where after the last variable of each row made it 14
        ne = self.eq.K
        cont = np.where(ic[iv + 1] >= 0, ic[iv + 1], ia[iv + 1]) - 0.5
        key = np.r_[np.arange(nx, dtype=float), cont, Ge[N:, 3] + 0.5]
        order = np.argsort(key, kind="stable")
        kpos = np.empty(nx + ne, dtype=int)
        kpos[order] = np.arange(nx + ne)
        self.kpos = kpos
        # the band entries of the Newton matrix that can be non-zero, and the equality rows
        ab = np.zeros((w + 1, nx))
        for k in (self.pts, self.obj, self.eq):
            ab.ravel()[k.bflat] = 1.0
        ab[w] = 1.0
        bi, bj = np.nonzero(ab)
        rr = bj - (w - bi)
        self.kb_src = (bi, bj)
        self.kb_dst = (kpos[rr], kpos[bj])
        er = np.repeat(np.arange(ne), 4).reshape(ne, 4)
        em = Ge >= 0
        self.ka = (kpos[nx + er[em]], kpos[Ge[em]], em)
        self.kl = int(max(np.abs(self.kb_dst[0] - self.kb_dst[1]).max(),
                          np.abs(self.ka[0] - self.ka[1]).max()))
        self._struct = ([k.structure() for k in allk], w, kpos, self.kb_src, self.kb_dst,
                        self.ka, self.kl)

    # ------------------------------------------------------------------ evaluations
    def _values(self, u: np.ndarray):
        """Intermediates z (K, 5), feature values F (K, 8), all five row blocks V (K, 5 n) and
        the Coulomb tanh (K, n) of every point at its local variables u (K, 4)."""
        k, n = self.pts, self.n
        z = (k.T @ u[:, :, None])[:, :, 0]
        z[:, 1] += u[:, 0] ** 2
        c = z[:, 0]
        F = np.empty((k.K, 8))
        F[:, FC], F[:, FB], F[:, FA], F[:, F1] = c, z[:, 1], z[:, 2], 1.0
        F[:, FCB:] = c[:, None] * z[:, 1:5]
        V = (F[:, None, :] @ k.C)[:, 0, :]
        th = np.tanh(c[:, None] * k.fe)
        V[:, 2 * n:3 * n] += k.ft * th
        return z, V, th

    def _pad(self, v: np.ndarray) -> np.ndarray:
        """Row values (nrows,) into the points' five blocks (K, 5 n), 0 where a point has no
        such row."""
        out = np.zeros(self.pts.K * 5 * self.n)
        out[self.rflat] = v
        return out.reshape(self.pts.K, 5 * self.n)

    def _at(self, x: np.ndarray):
        """(u, z, V, tanh) of every point at x (:meth:`_values`)."""
        u = self.pts.u(np.append(x, 0.0))
        return (u, *self._values(u))

    def rows(self, x: np.ndarray) -> np.ndarray:
        return self._at(x)[2].ravel()[self.rflat]

    def derivs(self, x: np.ndarray, lam: np.ndarray, at: tuple | None = None):
        """Rows (nrows,), their Jacobian in each point's u (K, 5 n, 4; zero rows where a point
        has no such row) and the Hessian of lam . rows in u (K, 4, 4); ``at``: the
        :meth:`_at` of x if known."""
        k, n = self.pts, self.n
        u, z, V, th = self._at(x) if at is None else at
        c = z[:, 0]
        Phi = k.T.copy()  # dz/du
        Phi[:, 1, 0] += 2 * u[:, 0]
        dF = np.zeros((k.K, 8, 4))  # dF/du
        dF[:, FC], dF[:, FB], dF[:, FA] = Phi[:, 0], Phi[:, 1], Phi[:, 2]
        dF[:, FCB:] = z[:, 1:5, None] * Phi[:, None, 0, :] + c[:, None, None] * Phi[:, 1:5, :]
        J = k.CT @ dF
        sech2 = 1.0 - th ** 2
        J[:, 2 * n:3 * n, :] += (k.ft * k.fe * sech2)[:, :, None] * Phi[:, None, 0, :]
        lp = self._pad(lam)
        g = (k.C @ lp[:, :, None])[:, :, 0]  # lam . (coefficients of each feature)
        Hz = np.zeros((k.K, 5, 5))
        Hz[:, 0, 1:] = Hz[:, 1:, 0] = g[:, FCB:]
        Hz[:, 0, 0] = np.sum(lp[:, 2 * n:3 * n] * k.ft * k.fe ** 2 * (-2.0 * th * sech2), axis=1)
        H = Phi.transpose(0, 2, 1) @ Hz @ Phi
        H[:, 0, 0] += 2 * (g[:, FB] + c * g[:, FCB])  # the curvature of b = c^2 + ...
        return V.ravel()[self.rflat], J, H

    def eqs(self, x: np.ndarray):
        """h (ne,), its local Jacobian (ne, 4) and the diagonal of its local Hessians."""
        e = self.eq
        u = e.u(np.append(x, 0.0))
        return (np.sum(e.q * u ** 2 + e.lc * u, axis=1), 2 * e.q * u + e.lc, 2 * e.q)

    def objective_value(self, x: np.ndarray) -> float:
        u = self.obj.u(np.append(x, 0.0))
        return float(np.sum(2 * self.d / (u[:, 0] + u[:, 1] + 1e-9)))

    def objective(self, x: np.ndarray):
        """f, its gradient (nx) and its local 2x2 Hessian blocks over (c_i, c_{i+1})."""
        u = self.obj.u(np.append(x, 0.0))
        S = u[:, 0] + u[:, 1] + 1e-9
        f = float(np.sum(2 * self.d / S))
        g = -2 * self.d / S ** 2
        h = 4 * self.d / S ** 3
        return f, self._scatter(self.obj, np.c_[g, g]), h[:, None, None] * np.ones((1, 2, 2))

    # ------------------------------------------------------------------ linear algebra
    def _band_add(self, ab: np.ndarray, k: _Kind, B: np.ndarray) -> None:
        ab += np.bincount(k.bflat, weights=B.ravel()[k.bmask],
                          minlength=ab.size).reshape(ab.shape)

    def _scatter(self, k: _Kind, V: np.ndarray) -> np.ndarray:
        return np.bincount(k.vflat, weights=V.ravel()[k.vmask], minlength=self.nx)

    def _jvec(self, J: np.ndarray, xe: np.ndarray) -> np.ndarray:
        """(Jacobian of the rows) @ x, from the points' local Jacobians J."""
        return (J @ xe[self.pts.Gx][:, :, None]).ravel()[self.rflat]

    def _jtvec(self, J: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(Jacobian of the rows)^T @ v (v: one value per row)."""
        return self._scatter(self.pts, (self._pad(v)[:, None, :] @ J)[:, 0, :])

    def _kkt_factor(self, ab: np.ndarray, Je: np.ndarray):
        """The banded LU (LAPACK gbtrf) of [M A^T; A 0] in the KKT order (M in band storage,
        A from the local equality Jacobians Je), for :meth:`_kkt_back`."""
        nx, kl = self.nx, self.kl
        nK = nx + self.eq.K
        if self._kkt_idx is None:  # flat positions in gbtrf's band storage, once
            pr, pc = self.kb_dst
            off = pr != pc
            ar, ac, em = self.ka
            src = self.kb_src[0] * nx + self.kb_src[1]
            b0 = 2 * kl  # the diagonal's row (kl rows above the band for the LU's fill)
            self._kkt_idx = (src, (b0 + pr - pc) * nK + pc, off,
                             (b0 + pc[off] - pr[off]) * nK + pr[off],
                             (b0 + ar - ac) * nK + ac, (b0 + ac - ar) * nK + ar, em)
        src, up, off, lo, aup, alo, em = self._kkt_idx
        KB = np.zeros((3 * kl + 1) * nK)
        vals = ab.ravel()[src]
        KB[up] = vals
        KB[lo] = vals[off]
        av = Je[em]
        KB[aup] = av
        KB[alo] = av
        return dgbtrf(KB.reshape(3 * kl + 1, nK), kl, kl, overwrite_ab=True)

    def _kkt_back(self, fac, r1: np.ndarray, r2: np.ndarray):
        """Solve [M A^T; A 0] [dx; dy] = [r1; r2] with the factors of :meth:`_kkt_factor`
        (NaN if a pivot was exactly zero)."""
        nx, kl = self.nx, self.kl
        lu, piv, info = fac
        if info != 0:
            return np.full(nx, np.nan), np.full(self.eq.K, np.nan)
        rhs = np.empty(nx + self.eq.K)
        rhs[self.kpos[:nx]] = r1
        rhs[self.kpos[nx:]] = r2
        sol, _ = dgbtrs(lu, kl, kl, rhs, piv, overwrite_b=True)
        return sol[self.kpos[:nx]], sol[self.kpos[nx:]]

    def _barrier(self, f, s, vp, mu) -> float:
        with np.errstate(invalid="ignore", divide="ignore"):
            bar = np.sum(np.log((s - self.l) * (self.u - s))) + np.sum(np.log(vp))
        return f - mu * bar if np.isfinite(bar) else np.inf

    # ------------------------------------------------------------------ the solve
    def solve(self, w0: np.ndarray, P: np.ndarray, warm: dict | None = None):
        """Solve from the (c, cm, a, cs) point w0 of the NLP of
        :func:`armplan.timing.optimize.fixed_path_nlp` with its parameter vector P.
        Returns (w in that layout or None, stats, warm state for a re-solve)."""
        self._setup(P)
        N, nx, w, e = self.N, self.nx, self.w, self.eq
        l, u, pos = self.l, self.u, self.pos
        if warm is None:
            x = np.empty(nx)
            x[self.ic[1:N]] = w0[1:N]
            x[self.ia] = w0[2 * N + 1:3 * N + 2]
            x[self.icm] = w0[N + 1:2 * N + 1]
            x[self.ics] = w0[3 * N + 2:]
            x[pos] = np.maximum(x[pos], 1e-8)
            mu, push = MU_INIT, BOUND_PUSH
        else:
            x = warm["x"].copy()
            mu, push = MU_WARM, WARM_PUSH
        s = self.rows(x)
        s = np.minimum(np.maximum(s, l + push), u - push)
        if warm is None:
            zl, zu = mu / (s - l), mu / (u - s)
            zp = mu / x[pos]
            y = np.zeros(e.K)
        else:
            zl, zu, zp, y = (warm[k].copy() for k in ("zl", "zu", "zp", "y"))
        filt, filt_mu, theta_min = None, None, 0.0
        rho_last, stalled = RHO, 0
        at, phi_at = None, None  # the last trial point's evaluations (the next iterate's)
        status = "maximum iterations"
        it = 0
        for it in range(MAX_ITER + 1):
            lam = zu - zl
            g, J, H = self.derivs(x, lam, at)
            f, gf, Bf = self.objective(x)
            h, Je, Hd = self.eqs(x)
            vp = x[pos]
            ATy = self._scatter(e, Je * y[:, None])
            JtL = self._jtvec(J, lam)
            rx = gf + ATy + JtL
            rx[pos] -= zp
            sl, su = s - l, u - s
            rg = g - s
            zsum = np.abs(zl).sum() + np.abs(zu).sum() + np.abs(zp).sum() + np.abs(y).sum()
            sd_ = max(100.0, zsum / (len(s) + len(zp) + nx + e.K)) / 100.0
            prim = max(np.abs(h).max(initial=0.0), np.abs(rg).max(initial=0.0))
            dual = np.abs(rx).max() / sd_

            def compl(m):
                return max(np.abs(sl * zl - m).max(), np.abs(su * zu - m).max(),
                           np.abs(vp * zp - m).max()) / sd_

            c0 = compl(0.0)
            log.debug("pathipm %3d f %.6f prim %.1e dual %.1e compl %.1e mu %.1e", it, f,
                      prim, dual, c0, mu)
            if max(prim, dual, c0) <= TOL:
                status = "converged"
                break
            if it == MAX_ITER:
                break
            if it == 0 and np.abs(rg).max(initial=0.0) > START_EXCESS:
                # without a restoration phase this method does not recover from a start far
                # outside the limits (toppra's profile is not slowed down to the jerk limit
                # when the path starts or ends moving): left to the next solver
                status = (f"start point {np.abs(rg).max():.0f}x outside the limits "
                          "(non-zero boundary velocity)")
                break
            if stalled >= 3:
                status = "line search stalled"
                break
            while mu > TOL / 10 and max(prim, dual, compl(mu)) <= KAPPA_EPS * mu:
                mu = max(TOL / 10, min(KAPPA_MU * mu, mu ** THETA_MU))
            # the Newton matrix (band, upper storage) and the right-hand side
            Sl, Su = zl / sl, zu / su
            Ss = Sl + Su
            ab = np.zeros((w + 1, nx))
            Sp = self._pad(Ss)
            self._band_add(ab, self.pts, H + (J.transpose(0, 2, 1) * Sp[:, None, :]) @ J)
            ab[w, pos] += zp / vp
            self._band_add(ab, self.obj, Bf)
            eye = np.eye(4)
            self._band_add(ab, e, (y[:, None] * Hd)[:, :, None] * eye)
            AtA = Je[:, :, None] * Je[:, None, :]
            rho, shift, definite = rho_last, 0.0, False
            while not definite and shift <= 1e20:
                abs_ = ab.copy()
                self._band_add(abs_, e, rho * AtA)
                abs_[w] += shift
                try:
                    cholesky_banded(abs_, lower=False, check_finite=False)
                    definite = True
                except np.linalg.LinAlgError:
                    if rho < RHO * 1e4:
                        rho *= 100
                    else:
                        shift = 1e-8 if shift == 0 else shift * 10
            if not definite:
                return None, {"success": False, "iter_count": it, "return_status":
                              "Newton matrix not positive definite"}, None
            rho_last = rho
            fac = self._kkt_factor(abs_, Je)
            # Mehrotra's corrector: the affine step (the Newton step for mu = 0) gives the
            # second-order terms of the complementarity (ds dz), which the barrier step then
            # corrects for: the targets mu become mu_l, mu_u, mu_p per bound (same factors,
            # one more back-solve). 819 against 968 iterations on the 32 captured solve chains
            r0 = -gf - ATy + self._jtvec(J, -Ss * rg) + rho * self._scatter(e, Je * (-h)[:, None])
            dxa, _ = self._kkt_back(fac, r0, -h)
            dsa = self._jvec(J, np.append(dxa, 0.0)) + rg
            pa = dxa[pos]
            mul = muu = mup = mu
            if np.all(np.isfinite(dsa)):
                mul = mu + dsa * (zl + Sl * dsa)
                muu = mu + dsa * (Su * dsa - zu)
                mup = mu + pa * (zp + (zp / vp) * pa)
            r1a = r0 + self._jtvec(J, mul / sl - muu / su)
            r1a[pos] += mup / vp
            dx, dy = self._kkt_back(fac, r1a, -h)
            if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dy))):
                return None, {"success": False, "iter_count": it,
                              "return_status": "non-finite Newton step"}, None
            dxe = np.append(dx, 0.0)
            ds = self._jvec(J, dxe) + rg
            dzl = mul / sl - zl - Sl * ds
            dzu = muu / su - zu + Su * ds
            Ldx = dx[pos]
            dzp = mup / vp - zp - (zp / vp) * Ldx
            tau = max(0.99, 1 - mu)
            ap = min(1.0, _ftb(sl, ds, tau), _ftb(su, -ds, tau),
                     _ftb(vp, Ldx, tau))
            ad = min(1.0, _ftb(zl, dzl, tau), _ftb(zu, dzu, tau),
                     _ftb(zp, dzp, tau))
            # filter line search (Wachter and Biegler 2006): a trial point is taken if it
            # is not dominated by the filter and reduces the infeasibility theta or the
            # barrier objective phi enough; Armijo on phi where the step is mainly an
            # objective step (the switching condition)
            theta = np.abs(h).sum() + np.abs(rg).sum()
            dphi = gf @ dx - mu * (np.sum(ds / sl) - np.sum(ds / su) + np.sum(Ldx / vp))
            # the barrier objective at x: the accepted trial's if mu has not changed since
            phi = phi_at[0] if phi_at is not None and phi_at[1] == mu else self._barrier(
                f, s, vp, mu)
            if filt is None or mu != filt_mu:
                filt, filt_mu = [(1e4 * max(1.0, theta), -np.inf)], mu
                theta_min = 1e-4 * max(1.0, theta)
            alpha, accepted, how = ap, False, ""
            for _ in range(LS_MAX):
                xt, st = x + alpha * dx, s + alpha * ds
                at = self._at(xt)
                tht = (np.abs(self.eqs(xt)[0]).sum()
                       + np.abs(at[2].ravel()[self.rflat] - st).sum())
                pht = self._barrier(self.objective_value(xt), st, xt[pos], mu)
                phi_at = (pht, mu)
                if np.isfinite(pht) and all(tht < tj or pht < pj for tj, pj in filt):
                    switch = dphi < 0 and alpha * (-dphi) ** 2.3 > theta ** 1.1
                    if switch and theta <= theta_min:
                        if pht <= phi + ARMIJO * alpha * dphi:
                            accepted, how = True, "f"
                    elif tht <= (1 - 1e-5) * theta or pht <= phi - 1e-8 * theta:
                        accepted, how = True, "h"
                if accepted:
                    break
                alpha *= 0.5
            if how != "f":
                filt.append(((1 - 1e-5) * theta, phi - 1e-8 * theta))
            log.debug("   shift %.1e rho %.0e ap %.2e ad %.2e alpha %.2e %s", shift, rho, ap,
                      ad, alpha, how or "-")
            stalled = stalled + 1 if alpha * np.abs(dx).max() < 1e-12 else 0
            x, s = xt, st
            y = y + alpha * dy
            zl, zu, zp = zl + ad * dzl, zu + ad * dzu, zp + ad * dzp
            # the bound multipliers within a factor 1e10 of mu / slack (IPOPT's kappa_sigma)
            sl, su = s - l, u - s
            vp = x[pos]
            zl = np.clip(zl, mu / (1e10 * sl), 1e10 * mu / sl)
            zu = np.clip(zu, mu / (1e10 * su), 1e10 * mu / su)
            zp = np.clip(zp, mu / (1e10 * vp), 1e10 * mu / vp)
        c = np.empty(N + 1)
        c[0], c[N] = self.sd
        c[1:N] = x[self.ic[1:N]]
        wout = np.concatenate([c, x[self.icm], x[self.ia], x[self.ics]])
        stats = {"success": status == "converged", "iter_count": it, "return_status": status}
        return wout, stats, {"x": x, "zl": zl, "zu": zu, "zp": zp, "y": y}
