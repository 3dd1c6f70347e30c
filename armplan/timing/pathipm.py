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
(scipy). Values, Jacobians and Hessians of the rows are closed forms in numpy, vectorized over
the points (:func:`_rows`, checked against the CasADi rows of
:func:`armplan.timing.pathrows.point_functions` by tests/test_timing_pathipm.py). Nothing is
built per grid size: IPOPT's build of the same NLP takes 1-25 s per grid size and process.

The algorithm is IPOPT's primal-dual barrier method in its plain form (Waechter and Biegler
2006): slacks for the two-sided rows, the bounds kept strictly by the fraction-to-the-
boundary rule, Fiacco-McCormick decrease of the barrier parameter, a filter line search with
the switching condition, and a weight on A^T A, then a diagonal shift, until the Newton
matrix is positive definite (no restoration phase, no second-order correction). It reports
failure (the caller then hands the problem to IPOPT) if it does not converge in ``MAX_ITER``
iterations. A re-solve after the 1 kHz check (limits shrunk locally) starts from the previous
primal-dual point with the barrier parameter ``MU_WARM`` (on the bench's Cartesian path
IPOPT warm-started needs 9 iterations there, this 4; from the cold start both 21).
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.linalg import cholesky_banded, solve_banded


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


def _rows(kind: str, z: np.ndarray, D: dict, lam: np.ndarray | None, jac: bool = True):
    """The limit rows of K points of one kind (the rows of
    :func:`armplan.timing.pathrows.point_functions`) in the point's intermediates z (K, 5) =
    (sd c, b, path acceleration a, right slope a', left slope a'), each independent. Returns
    rows (K, nr), their Jacobian in z (K, nr, 5; None if not ``jac``) and, if lam (K, nr) is
    given, the Hessian of lam . rows in z (K, 5, 5)."""
    K = z.shape[0]
    c, B, A, SR, SL = (z[:, i:i + 1] for i in range(5))
    dq, ddq = D["dq"], D["ddq"]
    n = dq.shape[1]
    blocks = _BLOCKS[kind]
    V = np.empty((K, len(blocks) * n))
    Jz = np.zeros((K, len(blocks) * n, 5)) if jac else None
    H = np.zeros((K, 5, 5)) if lam is not None else None
    for j, name in enumerate(blocks):
        r = slice(j * n, (j + 1) * n)
        lb = lam[:, r] if lam is not None else None
        if name == "vel":
            V[:, r] = dq * c / D["v"]
            if jac:
                Jz[:, r, 0] = dq / D["v"]
        elif name == "acc":
            am = D["am"]
            V[:, r] = (ddq * B + dq * A) / am
            if jac:
                Jz[:, r, 1] = ddq / am
                Jz[:, r, 2] = dq / am
        elif name == "tau":
            tm, eps, fv, fc = D["tm"], D["eps"], D["fv"], D["fc"]
            th = np.tanh(dq * c / eps)
            V[:, r] = (D["ta"] * A + D["tb"] * B + D["tc"] + fv * dq * c + fc * th) / tm
            if jac:
                sech2 = 1.0 - th ** 2
                Jz[:, r, 0] = (fv * dq + fc * (dq / eps) * sech2) / tm
                Jz[:, r, 1] = D["tb"] / tm
                Jz[:, r, 2] = D["ta"] / tm
                if lb is not None:
                    H[:, 0, 0] += np.sum(lb * fc * (dq / eps) ** 2 * (-2.0 * th * sech2) / tm,
                                         axis=1)
        else:
            jm = D["jm"]
            d3, S, si = (D["dddqL"], SL, 4) if name == "jerkL" else (D["dddq"], SR, 3)
            L = d3 * B + 3 * ddq * A + dq * S
            V[:, r] = c * L / jm
            if jac:
                Jz[:, r, 0] = L / jm
                Jz[:, r, 1] = c * d3 / jm
                Jz[:, r, 2] = 3 * c * ddq / jm
                Jz[:, r, si] = c * dq / jm
                if lb is not None:
                    for zi, coef in ((1, d3), (2, 3 * ddq), (si, dq)):
                        hv = np.sum(lb * coef / jm, axis=1)
                        H[:, 0, zi] += hv
                        H[:, zi, 0] += hv
    return V, Jz, H


_BLOCKS = {"grid": ("vel", "acc", "tau", "jerkL", "jerkR"),
           "end": ("vel", "acc", "tau", "jerkL", "jerkR"),
           "mid": ("vel", "acc", "tau", "jerkR"), "sub": ("vel", "acc", "jerkR")}


class _Kind:
    """K points (or rows) that share a local form: their variable indices G (K, nu; -1 =
    fixed, its value in ufix), and the scatter pattern of their local blocks into the band of
    the Newton matrix (upper storage, half-bandwidth w)."""

    def __init__(self, G: np.ndarray, ufix: np.ndarray | None = None, **kw):
        self.G = G
        self.K, self.nu = G.shape
        self.ufix = np.zeros(G.shape) if ufix is None else ufix
        self.__dict__.update(kw)

    def pattern(self, nx: int, w: int) -> None:
        G = self.G
        gi = np.repeat(G[:, :, None], self.nu, axis=2)
        gj = np.repeat(G[:, None, :], self.nu, axis=1)
        self.bmask = ((gi >= 0) & (gj >= 0) & (gi <= gj)).ravel()
        self.bflat = ((w + gi - gj) * nx + gj).ravel()[self.bmask]
        self.vmask = (G >= 0).ravel()
        self.vflat = G.ravel()[self.vmask]
        self.Gx = np.where(G >= 0, G, nx)  # gathers from the extended vector (last entry 0)

    def width(self) -> int:
        ok = self.G >= 0
        hi = np.where(ok, self.G, -1).max(axis=1)
        lo = np.where(ok, self.G, np.iinfo(int).max).min(axis=1)
        has = ok.any(axis=1)
        return int((hi - lo)[has].max()) if has.any() else 0

    def structure(self):
        return (self.bmask, self.bflat, self.vmask, self.vflat, self.Gx)

    def set_structure(self, st) -> None:
        self.bmask, self.bflat, self.vmask, self.vflat, self.Gx = st

    def u(self, xe: np.ndarray) -> np.ndarray:
        return xe[self.Gx] + self.ufix


def _ftb(v: np.ndarray, dv: np.ndarray, tau: float) -> float:
    """Largest step in (0, 1] keeping v + alpha dv >= (1 - tau) v (v > 0)."""
    neg = dv < 0
    if not neg.any():
        return 1.0
    return float(min(1.0, np.min(-tau * v[neg] / dv[neg])))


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

        gpt, mpt = np.arange(0, M, 2), np.arange(1, M, 2)
        inner, ends, iv = np.arange(1, N), np.array([0, N]), np.arange(N)
        dL, dR = np.r_[1.0, d], np.r_[d, 1.0]  # 1 where there is no interval (slope unused)
        kinds = []
        # interior grid point: u = (c_i, a_{i-1}, a_i, a_{i+1}); b = c_i^2
        K = N - 1
        T = np.zeros((K, 5, 4))
        T[:, 0, 0] = 1
        T[:, 2, 2] = 1
        T[:, 3, 2], T[:, 3, 3] = -1 / dR[inner], 1 / dR[inner]
        T[:, 4, 1], T[:, 4, 2] = -1 / dL[inner], 1 / dL[inner]
        kinds.append(_Kind(np.c_[ic[inner], ia[inner - 1], ia[inner], ia[inner + 1]],
                           name="grid", T=T, z0=np.zeros((K, 5)), cq=0,
                           D=data(gpt[inner], _GRID_DATA, mats), nr=5 * n))
        # end grid points (c fixed): u = (a_{i-1}, a_i, a_{i+1}), a_{-1} = a_0, a_{N+1} = a_N
        T = np.zeros((2, 5, 3))
        T[:, 2, 1] = 1
        T[:, 3, 1], T[:, 3, 2] = -1 / dR[ends], 1 / dR[ends]
        T[:, 4, 0], T[:, 4, 1] = -1 / dL[ends], 1 / dL[ends]
        z0 = np.zeros((2, 5))
        z0[:, 0] = [sd0, sd1]
        z0[:, 1] = [sd0 ** 2, sd1 ** 2]
        kinds.append(_Kind(np.c_[ia[[0, N - 1]], ia[[0, N]], ia[[1, N]]], name="end", T=T,
                           z0=z0, cq=-1, D=data(gpt[ends], _GRID_DATA, mats), nr=5 * n))
        # midpoints: u = (c_i, a_i, a_{i+1}, cm_i); b = c_i^2 + (3 a_i + a_{i+1}) d / 4
        T = np.zeros((N, 5, 4))
        T[:, 0, 3] = 1
        T[:, 1, 1], T[:, 1, 2] = 0.75 * d, 0.25 * d
        T[:, 2, 1] = T[:, 2, 2] = 0.5
        T[:, 3, 1], T[:, 3, 2] = -1 / d, 1 / d
        Gm = np.c_[ic[iv], ia[iv], ia[iv + 1], icm]
        fixm = np.zeros((N, 4))
        fixm[:, 0] = cfix(iv)
        kinds.append(_Kind(Gm, fixm, name="mid", T=T, z0=np.zeros((N, 5)), cq=0,
                           D=data(mpt, _MID_DATA, mats), nr=4 * n))
        # extra points near the ends: u = (c_i, a_i, a_{i+1}, cs_j)
        si = np.array([i for i, _ in subs], dtype=int)
        sf = np.array([f for _, f in subs])
        ds = d[si]
        sg = sf * ds
        al1, al2 = 2 * sg - sg ** 2 / ds, sg ** 2 / ds
        T = np.zeros((S, 5, 4))
        T[:, 0, 3] = 1
        T[:, 1, 1], T[:, 1, 2] = al1, al2
        T[:, 2, 1], T[:, 2, 2] = 1 - sf, sf
        T[:, 3, 1], T[:, 3, 2] = -1 / ds, 1 / ds
        Gs = np.c_[ic[si], ia[si], ia[si + 1], ics]
        fixs = np.zeros((S, 4))
        fixs[:, 0] = cfix(si)
        kinds.append(_Kind(Gs, fixs, name="sub", T=T, z0=np.zeros((S, 5)), cq=0,
                           D={k: smat[k] for k in _SUB_DATA}, nr=3 * n))
        self.kinds = kinds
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
        self.pos = np.r_[ic[inner], icm, ics]
        # objective terms 2 d_i / (c_i + c_{i+1})
        self.obj = _Kind(np.c_[ic[iv], ic[iv + 1]], np.c_[cfix(iv), cfix(iv + 1)])
        # row bounds
        lo, off = [], 0
        for k in kinds:
            lk = -np.ones((k.K, k.nr))
            if k.name == "end":  # no interval left of the first point nor right of the last
                lk[0, 3 * n:4 * n] = -np.inf
                lk[1, 4 * n:] = -np.inf
            lo.append(lk.ravel())
            k.rows = slice(off, off + k.K * k.nr)
            off += k.K * k.nr
        self.l = np.concatenate(lo)
        self.u = -self.l
        # no bound (the jerk beyond the ends): a bound too far to act, as IPOPT's 1e19
        self.l[~np.isfinite(self.l)] = -FREE
        self.u[~np.isfinite(self.u)] = FREE
        allk = kinds + [self.eq, self.obj]
        if self._struct is not None:  # the index patterns depend on (N, n, subs) only
            pats, self.w, self.kpos, self.kb_src, self.kb_dst, self.ka, self.kl = self._struct
            for k, st in zip(allk, pats):
                k.set_structure(st)
            return
        w = max(k.width() for k in allk)
        self.w = w
        for k in allk:
            k.pattern(nx, w)
        # KKT order: each equality multiplier right after the last variable of its row
        ne = self.eq.K
        key = np.r_[np.arange(nx, dtype=float), np.max(Ge, axis=1) + 0.5]
        order = np.argsort(key, kind="stable")
        kpos = np.empty(nx + ne, dtype=int)
        kpos[order] = np.arange(nx + ne)
        self.kpos = kpos
        bi, bj = np.nonzero(np.ones((w + 1, nx), dtype=bool))
        rr = bj - (w - bi)
        okb = rr >= 0
        self.kb_src = (bi[okb], bj[okb])
        self.kb_dst = (kpos[rr[okb]], kpos[bj[okb]])
        er = np.repeat(np.arange(ne), 4).reshape(ne, 4)
        em = Ge >= 0
        self.ka = (kpos[nx + er[em]], kpos[Ge[em]], em)
        self.kl = int(max(np.abs(self.kb_dst[0] - self.kb_dst[1]).max(),
                          np.abs(self.ka[0] - self.ka[1]).max()))
        self._struct = ([k.structure() for k in allk], w, kpos, self.kb_src, self.kb_dst,
                        self.ka, self.kl)

    # ------------------------------------------------------------------ evaluations
    def _z(self, k: _Kind, u: np.ndarray):
        """Intermediates z (K, 5) and dz/du (K, 5, nu) of a kind of limit rows."""
        z = (k.T @ u[:, :, None])[:, :, 0] + k.z0
        Phi = k.T.copy()
        if k.cq >= 0:
            z[:, 1] += u[:, k.cq] ** 2
            Phi[:, 1, k.cq] += 2 * u[:, k.cq]
        return z, Phi

    def rows(self, x: np.ndarray) -> np.ndarray:
        xe = np.r_[x, 0.0]
        return np.concatenate([_rows(k.name, self._z(k, k.u(xe))[0], k.D, None, False)[0].ravel()
                               for k in self.kinds])

    def derivs(self, x: np.ndarray, lam: np.ndarray):
        """Per kind: rows (K nr,), Jacobian in u (K, nr, nu), Hessian of lam . rows in u."""
        xe = np.r_[x, 0.0]
        out = []
        for k in self.kinds:
            u = k.u(xe)
            z, Phi = self._z(k, u)
            lk = lam[k.rows].reshape(k.K, k.nr)
            r, Jz, Hz = _rows(k.name, z, k.D, lk)
            J = Jz @ Phi
            H = Phi.transpose(0, 2, 1) @ Hz @ Phi
            if k.cq >= 0:  # the curvature of b = c_i^2 + ...
                H[:, k.cq, k.cq] += 2 * np.sum(lk * Jz[:, :, 1], axis=1)
            out.append((r.ravel(), J, H))
        return out

    def eqs(self, x: np.ndarray):
        """h (ne,), its local Jacobian (ne, 4) and the diagonal of its local Hessians."""
        e = self.eq
        u = e.u(np.r_[x, 0.0])
        return (np.sum(e.q * u ** 2 + e.lc * u, axis=1), 2 * e.q * u + e.lc, 2 * e.q)

    def objective_value(self, x: np.ndarray) -> float:
        u = self.obj.u(np.r_[x, 0.0])
        return float(np.sum(2 * self.d / (u[:, 0] + u[:, 1] + 1e-9)))

    def objective(self, x: np.ndarray):
        """f, its gradient (nx) and its local 2x2 Hessian blocks over (c_i, c_{i+1})."""
        u = self.obj.u(np.r_[x, 0.0])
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

    def _jvec(self, k: _Kind, J: np.ndarray, xe: np.ndarray) -> np.ndarray:
        return (J @ xe[k.Gx][:, :, None]).ravel()

    def _jtvec(self, k: _Kind, J: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self._scatter(k, (v.reshape(k.K, 1, k.nr) @ J)[:, 0, :])

    def _kkt_solve(self, ab: np.ndarray, Je: np.ndarray, r1: np.ndarray, r2: np.ndarray):
        """Solve [M A^T; A 0] [dx; dy] = [r1; r2] (M in band storage, A from the local
        equality Jacobians Je) by a banded LU in the KKT order."""
        nx, kl = self.nx, self.kl
        nK = nx + self.eq.K
        if self._kkt_idx is None:  # flat positions in the LU's band storage, once
            pr, pc = self.kb_dst
            off = pr != pc
            ar, ac, em = self.ka
            src = self.kb_src[0] * nx + self.kb_src[1]
            self._kkt_idx = (src, (kl + pr - pc) * nK + pc, off,
                             (kl + pc[off] - pr[off]) * nK + pr[off],
                             (kl + ar - ac) * nK + ac, (kl + ac - ar) * nK + ar, em)
        src, up, off, lo, aup, alo, em = self._kkt_idx
        KB = np.zeros((2 * kl + 1) * nK)
        vals = ab.ravel()[src]
        KB[up] = vals
        KB[lo] = vals[off]
        av = Je[em]
        KB[aup] = av
        KB[alo] = av
        KB = KB.reshape(2 * kl + 1, nK)
        rhs = np.empty(nK)
        rhs[self.kpos[:nx]] = r1
        rhs[self.kpos[nx:]] = r2
        sol = solve_banded((kl, kl), KB, rhs, overwrite_ab=True, check_finite=False)
        return sol[self.kpos[:nx]], sol[self.kpos[nx:]]

    def _barrier(self, f, s, vp, mu) -> float:
        with np.errstate(invalid="ignore", divide="ignore"):
            bar = (np.sum(np.log(s - self.l)) + np.sum(np.log(self.u - s))
                   + np.sum(np.log(vp)))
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
        status = "maximum iterations"
        it = 0
        for it in range(MAX_ITER + 1):
            lam = zu - zl
            ders = self.derivs(x, lam)
            g = np.concatenate([r for r, _, _ in ders])
            f, gf, Bf = self.objective(x)
            h, Je, Hd = self.eqs(x)
            vp = x[pos]
            ATy = self._scatter(e, Je * y[:, None])
            JtL = sum(self._jtvec(k, J, lam[k.rows]) for k, (_, J, _) in zip(self.kinds, ders))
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

            log.debug("pathipm %3d f %.6f prim %.1e dual %.1e compl %.1e mu %.1e", it, f,
                      prim, dual, compl(0.0), mu)
            if max(prim, dual, compl(0.0)) <= TOL:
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
            rhs_g = -Ss * rg + mu / sl - mu / su
            r1 = -gf - ATy
            r1[pos] += mu / vp
            for k, (_, J, H) in zip(self.kinds, ders):
                Sk = Ss[k.rows].reshape(k.K, k.nr)
                self._band_add(ab, k, H + (J.transpose(0, 2, 1) * Sk[:, None, :]) @ J)
                r1 += self._jtvec(k, J, rhs_g[k.rows])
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
            r1a = r1 + rho * self._scatter(e, Je * (-h)[:, None])
            dx, dy = self._kkt_solve(abs_, Je, r1a, -h)
            if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dy))):
                return None, {"success": False, "iter_count": it,
                              "return_status": "non-finite Newton step"}, None
            dxe = np.r_[dx, 0.0]
            ds = np.concatenate([self._jvec(k, J, dxe)
                                 for k, (_, J, _) in zip(self.kinds, ders)]) + rg
            dzl = mu / sl - zl - Sl * ds
            dzu = mu / su - zu + Su * ds
            Ldx = dx[pos]
            dzp = mu / vp - zp - (zp / vp) * Ldx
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
            phi = self._barrier(f, s, vp, mu)
            if filt is None or mu != filt_mu:
                filt, filt_mu = [(1e4 * max(1.0, theta), -np.inf)], mu
                theta_min = 1e-4 * max(1.0, theta)
            alpha, accepted, how = ap, False, ""
            for _ in range(LS_MAX):
                xt, st = x + alpha * dx, s + alpha * ds
                tht = (np.abs(self.eqs(xt)[0]).sum() + np.abs(self.rows(xt) - st).sum())
                pht = self._barrier(self.objective_value(xt), st, xt[pos], mu)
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
