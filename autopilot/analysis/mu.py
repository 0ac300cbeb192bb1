"""Bounds on the structured singular value mu of a complex matrix, paper §4.5 and Remark R2.

    mu_Delta(M) = 1 / min { sigma_max(Delta) : Delta in the structure, det(I - M Delta) = 0 }

for block-diagonal Delta made of repeated real scalars delta I_q (the paper's parametric
uncertainty), repeated complex scalars and full complex blocks.

Upper bound (mixed D-G scaling; Fan, Tits and Doyle 1991, the bound of the paper's [22]):
mu(M) <= beta if there are D = D^H > 0 and G = G^H, both block-diagonal and commuting with Delta
(full Hermitian q x q blocks for repeated scalars, d I for full blocks; G only on real blocks),
with

    M^H D M + j (G M - M^H G) - beta^2 D  <=  0.                                   (LMI)

For fixed (D, G) the least such beta^2 is the largest generalized eigenvalue
lambda_max(M^H D M + j (G M - M^H G), D), so the best bound is a generalized-eigenvalue problem
(GEVP), quasi-convex in (D, G). ``mu_upper`` solves it by the method of centers (Boyd and
El Ghaoui 1993; the algorithm of the LMI Lab ``gevp`` that MATLAB's ``mubnd`` calls): damped
Newton steps on the log-barrier of {lambda B(x) - A(x) > 0, D > 0, trace D < n, |x_G| < gamma}
(the last two only bound the homogeneous problem), then lambda lowered towards lambda_max at
the centre. Skewed mu (paper §4.6, mu_s = 1 / min{sigma(Delta_v) : sigma(Delta_f) <= 1,
det(I - M Delta) = 0}) is the same GEVP with B = P D P on the varying channels. Whatever x it stops at is a
certificate: the
bound returned is lambda_max(A(x), B(x)) at that x. Why not a general solver: through cvxpy,
Clarabel took ~0.6 s per bisection step on the paper's 19 x 19 problem (its KKT system carries
the 741-entry PSD slack) and once returned a "bound" below a verified lower bound; SCS took a
minute.

Lower bound (a direct search, Remark R2's "smallest uncertainty which violates robustness"):
the least radius R for which some Delta of the structure with sigma_max(Delta) <= R makes
I - M Delta singular, by bisection on R between 1/mu_upper and above, each step minimizing
sigma_min(I - M Delta)^2 over the set (L-BFGS-B inside the box for real scalars, with the
analytic gradient; polar / rank-one parametrizations for complex scalars and full blocks, the
worst full block being rank one). The lower bound is 1/R with the Delta found, whose residual
sigma_min(I - M Delta) is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

#: public names only the tests use: checks of this module's results (docs/architecture.md §4)
DIAGNOSTICS = ("certificate_holds",)
KINDS = ("real", "complex", "full")


@dataclass(frozen=True)
class Block:
    """``real``: delta I_size, delta real; ``complex``: delta I_size, delta complex; ``full``: a
    complex size x size block."""

    kind: str
    size: int

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"block kind must be one of {KINDS}, got {self.kind!r}")
        if int(self.size) != self.size or self.size < 1:
            raise ValueError(f"block size must be a positive integer, got {self.size!r}")


def real_blocks(sizes) -> tuple[Block, ...]:
    return tuple(Block("real", int(q)) for q in sizes)


def _check(m: np.ndarray, blocks) -> tuple[np.ndarray, tuple[Block, ...], np.ndarray]:
    m = np.asarray(m, complex)
    blocks = tuple(blocks)
    n = sum(b.size for b in blocks)
    if m.shape != (n, n):
        raise ValueError(f"M is {m.shape}; the block structure needs {n} x {n}")
    if not np.all(np.isfinite(m)):
        raise ValueError("M has non-finite entries")
    offsets = np.cumsum([0] + [b.size for b in blocks])
    return m, blocks, offsets


# ---------------------------------------------------------------------------------------------
# upper bound


def _hermitian_basis(q: int) -> np.ndarray:
    """A real basis of the q x q Hermitian matrices (q^2 of them)."""
    out = []
    for k in range(q):
        e = np.zeros((q, q), complex)
        e[k, k] = 1.0
        out.append(e)
    for k in range(q):
        for c in range(k):
            e = np.zeros((q, q), complex)
            e[k, c] = e[c, k] = 1.0
            out.append(e)
            e = np.zeros((q, q), complex)
            e[k, c], e[c, k] = 1j, -1j
            out.append(e)
    return np.array(out)


class _Scalings:
    """The D and G of the structure as x -> (D(x), G(x)), linear: D = sum_i x_i E_i, G = sum_j x_j F_j."""

    def __init__(self, blocks, offsets):
        n = int(offsets[-1])
        self.n = n
        e_list, f_list, self.block_vars, self.g_vars = [], [], [], []
        self.local = []                     # per block: (slice, local basis of its D vars, of its G vars)
        k = 0
        for b, o in zip(blocks, offsets):
            q = b.size
            sl = slice(o, o + q)
            loc_d = np.eye(q, dtype=complex)[None] if b.kind == "full" else _hermitian_basis(q)
            loc_g = _hermitian_basis(q) if b.kind == "real" else np.zeros((0, q, q), complex)
            d_idx = np.arange(k, k + len(loc_d))
            k += len(loc_d)
            g_idx = np.arange(k, k + len(loc_g))
            k += len(loc_g)
            for e in loc_d:
                full = np.zeros((n, n), complex)
                full[sl, sl] = e
                e_list.append(full)
                f_list.append(np.zeros((n, n), complex))
            for e in loc_g:
                full = np.zeros((n, n), complex)
                full[sl, sl] = e
                e_list.append(np.zeros((n, n), complex))
                f_list.append(full)
            self.local.append((sl, d_idx, loc_d, g_idx, loc_g))
        self.m = k
        self.e = np.array(e_list)           # (m, n, n)
        self.f = np.array(f_list)
        self.d_positions = _d_positions(self.local, k)

    def start(self) -> np.ndarray:
        """D = I / 2, G = 0 (the first q basis elements of a scalar block are its e_kk)."""
        x = np.zeros(self.m)
        for _, d_idx, loc_d, _, _ in self.local:
            x[d_idx[: loc_d.shape[1]] if len(d_idx) > 1 else d_idx] = 0.5
        return x

    def d(self, x):
        return np.tensordot(x, self.e, 1)

    def g(self, x):
        return np.tensordot(x, self.f, 1)


def _logdet_chol(c: np.ndarray):
    """Cholesky factor of a Hermitian matrix, or None when it is not positive definite."""
    try:
        return np.linalg.cholesky(0.5 * (c + c.conj().T))
    except np.linalg.LinAlgError:
        return None


def _lambda_max(x, a_stack, b_stack, var_ch) -> float:
    """The least lambda with lambda B(x) - A(x) >= 0; with B = P D P singular (skewed) it is
    lambda_max(A_vv + A_vf (-A_ff)^-1 A_fv, D_v) (Schur complement), inf if -A_ff is not > 0."""
    am = np.tensordot(x, a_stack, 1)
    am = 0.5 * (am + am.conj().T)
    bm = np.tensordot(x, b_stack, 1)
    if var_ch is None:
        lb = _logdet_chol(bm)
        if lb is None:
            return math.inf
        li = np.linalg.inv(lb)
        return float(np.linalg.eigvalsh(li @ am @ li.conj().T)[-1])
    f_, v_ = ~var_ch, var_ch
    nff = _logdet_chol(-am[np.ix_(f_, f_)])
    dv = _logdet_chol(bm[np.ix_(v_, v_)])
    if nff is None or dv is None:
        return math.inf
    w = np.linalg.solve(nff, am[np.ix_(f_, v_)])
    li = np.linalg.inv(dv)
    return float(np.linalg.eigvalsh(li @ (am[np.ix_(v_, v_)] + w.conj().T @ w) @ li.conj().T)[-1])


def _d_positions(local, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the basis of D is non-zero: (rows, columns) of those entries of the n x n D and the
    coefficients ``e`` (m, entries) with E_i = sum_u e[i, u] (unit matrix at entry u); the G
    variables' rows are zero. D is block-diagonal, so there are only sum q^2 entries."""
    rows, cols, where = [], [], []
    for sl, d_idx, loc_d, _, _ in local:
        q = sl.stop - sl.start
        for a in range(q):
            for c in range(q):
                rows.append(sl.start + a)
                cols.append(sl.start + c)
                where.append((d_idx, loc_d[:, a, c]))
    e = np.zeros((m, len(rows)), complex)
    for u, (d_idx, coef) in enumerate(where):
        e[d_idx, u] = coef
    return np.array(rows), np.array(cols), e


def _d_terms(cd: np.ndarray, pos) -> tuple[np.ndarray, np.ndarray]:
    """The gradient and Hessian of -log det D(x) from C = D^-1: g_i = -tr(C E_i) and
    H_ij = tr(C E_i C E_j), summed over the entries where the E_i are non-zero (:func:`_d_positions`)."""
    rows, cols, e = pos
    g = -np.real(e @ cd[cols, rows])
    k = cd[cols[None, :], rows[:, None]] * cd[cols[:, None], rows[None, :]]
    h = np.real(e @ k @ e.T)
    return g, 0.5 * (h + h.T)


def _stack_terms(c: np.ndarray, flat: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The gradient and Hessian of -log det S(x) (S = sum x_i S_i, the stack ``flat`` = the S_i one
    under the other, (m n, n)) from C = S^-1: with Z_i = S_i C, g_i = -tr Z_i and
    H_ij = tr(Z_i Z_j), one product for all the Z_i and one (real) for H."""
    n = c.shape[0]
    z = (flat @ c).reshape(m, n, n)
    g = -np.real(np.trace(z, axis1=1, axis2=2))
    zv = z.reshape(m, -1)
    zt = z.transpose(0, 2, 1).reshape(m, -1)
    h = zv.real @ zt.real.T - zv.imag @ zt.imag.T
    return g, 0.5 * (h + h.T)


def _inverse_from_cholesky(lf: np.ndarray) -> np.ndarray:
    li = np.linalg.inv(lf)
    return li.conj().T @ li


def _centre(x, f, fac, lam, barrier, tr, is_g, stacks, center_tol):
    """The centring of the method of centers: damped Newton steps on the log-barrier at the
    level ``lam`` (at most 30), from ``x`` with barrier value ``f`` and factors ``fac``. The
    barrier's terms: -log det (lam B(x) - A(x)) (a dense stack, :func:`_stack_terms`), -log det
    D(x) (its few entries, :func:`_d_terms`) and the two scalar barriers."""
    b_stack, a_stack, d_pos = stacks
    m = len(x)
    flat = (lam * b_stack - a_stack).reshape(-1, b_stack.shape[2])     # lam is fixed while centring
    for _it in range(30):
        (lf_main, lf_d), s1, s2 = fac
        g = tr / s1
        h = np.outer(tr, tr) / s1 ** 2
        xg = np.where(is_g, x, 0.0)
        g += 2.0 * xg / s2
        h += np.diag(2.0 * is_g / s2) + 4.0 * np.outer(xg, xg) / s2 ** 2
        for gk, hk in (_stack_terms(_inverse_from_cholesky(lf_main), flat, m),
                       _d_terms(_inverse_from_cholesky(lf_d), d_pos)):
            g += gk
            h += hk
        try:
            dx = -np.linalg.solve(h, g)
        except np.linalg.LinAlgError:
            dx = -np.linalg.lstsq(h, g, rcond=None)[0]
        dec = float(-g @ dx)
        if dec < center_tol:
            break
        t = 1.0 if dec < 0.25 else 1.0 / (1.0 + math.sqrt(dec))
        while True:
            f_new, fac_new = barrier(x + t * dx, lam)
            if f_new <= f + 0.25 * t * float(g @ dx) or t < 1e-12:
                break
            t *= 0.5
        if not np.isfinite(f_new):
            break
        x, f, fac = x + t * dx, f_new, fac_new
    return x, f, fac


def _gevp_centers(a_stack, b_stack, sc: _Scalings, x0, lam0, gamma: float, tol: float, theta: float = 0.3,
                  max_outer: int = 400, var_ch: np.ndarray | None = None, center_tol: float = 1e-2,
                  stop_below: float | None = None):
    """Method of centers (Boyd & El Ghaoui 1993) for min lambda s.t. lambda B(x) - A(x) > 0,
    D(x) > 0, I - D(x) > 0, gamma I -+ G(x) > 0, with A(x) = sum x_i A_i and B(x) = sum x_i B_i.
    Each step centres x (damped Newton on the log-barrier), then lowers lambda to
    lambda_max(A(x), B(x)) + theta (lambda - lambda_max). Returns (lambda_max at the last x, x).

    The four bound constraints are block-diagonal n x n matrices, handled with the main one as
    stacks: constraint k is C_k(x) = C_k0 + sum_i x_i S_ki."""
    n, m = sc.n, sc.m
    # the set is bounded by two scalar barriers: trace D < n and |x_G|^2 < gamma^2
    tr = np.real(np.trace(sc.e, axis1=1, axis2=2))
    is_g = np.zeros(m, bool)
    for _, _, _, g_idx, _ in sc.local:
        is_g[g_idx] = True

    def lam_max(x):
        return _lambda_max(x, a_stack, b_stack, var_ch)

    def barrier(x, lam):
        s1 = n - float(tr @ x)
        s2 = gamma * gamma - float(np.sum(x[is_g] ** 2))
        if s1 <= 0.0 or s2 <= 0.0:
            return np.inf, None
        v = -math.log(s1) - math.log(s2)
        facs = []
        for mt in (lam * np.tensordot(x, b_stack, 1) - np.tensordot(x, a_stack, 1), np.tensordot(x, sc.e, 1)):
            lf = _logdet_chol(mt)
            if lf is None:
                return np.inf, None
            v -= 2.0 * float(np.sum(np.log(np.diag(lf).real)))
            facs.append(lf)
        return v, (facs, s1, s2)

    x = np.array(x0, float)
    lam = float(lam0)
    f, fac = barrier(x, lam)
    if not np.isfinite(f):
        raise ValueError("the starting point is not strictly feasible")
    lmx = lam_max(x)
    hist = []
    stacks = (b_stack, a_stack, sc.d_positions)
    for _ in range(max_outer):
        x, f, fac = _centre(x, f, fac, lam, barrier, tr, is_g, stacks, center_tol)
        new = lam_max(x)
        hist.append(lmx - new)
        lmx = new
        if stop_below is not None and lmx < stop_below:
            break
        # the gaps shrink geometrically: stop when what remains, by the last ratio, is below tol
        if len(hist) >= 3 and hist[-2] > 0:
            rho = min(max(hist[-1] / hist[-2], 0.0), 0.999)
            if hist[-1] * rho / (1.0 - rho) <= tol * abs(lmx) or hist[-1] <= 1e-15 * abs(lmx):
                break
        lam_new = lmx + theta * (lam - lmx)
        f_new, fac_new = barrier(x, lam_new)
        if not np.isfinite(f_new) or lam_new >= lam:
            break
        lam, f, fac = lam_new, f_new, fac_new
    return lmx, x


@dataclass(frozen=True)
class UpperBound:
    value: float            #: the bound beta (>= mu)
    d: np.ndarray           #: the D scaling that certifies it
    g: np.ndarray           #: the G scaling
    x: np.ndarray           #: the solver's variables (a warm start for a nearby M)


def _balance(m, blocks, offsets) -> np.ndarray:
    """Diagonal scalings s per block (Osborne-like balancing of |M|): T = diag(e^s) commutes with Delta."""
    am = np.abs(m)
    s = np.zeros(len(blocks))
    sizes = [b.size for b in blocks]
    for _ in range(30):
        sc = np.repeat(np.exp(s), sizes)
        bal = sc[:, None] * am / sc[None, :]
        for i, o in enumerate(offsets[:-1]):
            sl = slice(o, offsets[i + 1])
            r = np.linalg.norm(bal[sl, :]) + 1e-300
            c = np.linalg.norm(bal[:, sl]) + 1e-300
            s[i] += 0.5 * math.log(c / r)
    return np.repeat(np.exp(s), sizes)


def _stacks(m, sc: _Scalings, varying: np.ndarray | None):
    """A_i, B_i of the D-G LMI: A(x) = M^H D M + j(G M - M^H G) - (I-P) D (I-P), B(x) = P D P,
    P the projection on the channels of the varying blocks (all of them for plain mu)."""
    mh = m.conj().T
    a = mh @ sc.e @ m + 1j * (sc.f @ m - mh @ sc.f)
    if varying is None:
        return a, sc.e.copy()
    p = np.diag(varying.astype(float))
    q = np.diag((~varying).astype(float))
    return a - q @ sc.e @ q, p @ sc.e @ p


class MuProblem:
    """Repeated D-G upper bounds for one block structure (a frequency sweep, a search over k):
    each M is balanced afresh (T diagonal per block, commuting with Delta), and a previous
    solution's (D, G), kept in the unbalanced coordinates, warm-starts the next one."""

    def __init__(self, blocks, gamma: float = 1e4, tol: float = 1e-3):
        self.blocks = tuple(blocks)
        self.offsets = np.cumsum([0] + [b.size for b in self.blocks])
        self.sc = _Scalings(self.blocks, self.offsets)
        self.gamma, self.tol = gamma, tol

    def _start(self, a, b, x0, var_ch):
        """(x, lambda0) strictly feasible from a previous x, or None."""
        if x0 is None:
            return None
        sc = self.sc
        x = np.array(x0, float)
        tr = float(np.real(np.trace(sc.d(x))))
        if not tr > 0:
            return None
        x *= 0.5 * sc.n / tr                              # trace D = n/2 (the problem is homogeneous in x)
        ng = float(np.sqrt(sum(np.sum(x[g] ** 2) for _, _, _, g, _ in sc.local)))
        if ng >= 0.7 * self.gamma or _logdet_chol(sc.d(x)) is None:
            return None
        lm = _lambda_max(x, a, b, var_ch)
        if not np.isfinite(lm):
            return None
        return x, lm + 0.02 * abs(lm) + 1e-12

    def _warm_x(self, warm, t, s):
        """x of a previous (D, G) (unbalanced) in the coordinates of T and the scale s."""
        if warm is None:
            return None
        d, g = warm
        tt = t[:, None] * t[None, :]
        return _project(self.sc, d / tt, g / tt / s)

    def upper(self, m, warm: "UpperBound | None" = None) -> "UpperBound":
        m, _, _ = _check(m, self.blocks)
        t = _balance(m, self.blocks, self.offsets)
        mb = t[:, None] * m / t[None, :]
        s = max(float(np.linalg.norm(mb, 2)), 1e-300)
        mb = mb / s
        sc = self.sc
        a, b = _stacks(mb, sc, None)
        st = (sc.start(), 1.01 * float(np.linalg.eigvalsh(mb.conj().T @ mb)[-1]) + 1e-12)
        ws = self._start(a, b, self._warm_x(None if warm is None else (warm.d, warm.g), t, s), None)
        if ws is not None and ws[1] < st[1]:        # the warm start only where it is better
            st = ws
        lam, x = _gevp_centers(a, b, sc, st[0], st[1], self.gamma, self.tol)
        with np.errstate(over="ignore", invalid="ignore"):    # mu ~ 0: the balancing may be extreme
            d = t[:, None] * sc.d(x) * t[None, :]
            g = t[:, None] * sc.g(x) * t[None, :] * s
        return UpperBound(s * math.sqrt(max(lam, 0.0)) * (1.0 + 1e-9), d, g, x)

    def skewed(self, m, varying, plain: "UpperBound", warm=None,
               k_check: float | None = None) -> tuple[float, tuple[np.ndarray, np.ndarray]]:
        """(k, (D, G)): the skewed bound's k (``skewed_upper``), started from ``warm`` (a previous
        (D, G)) or from the plain bound of the same M (which certifies k = 1 when its value is
        below 1). With k_check, stop as soon as some k > k_check is certified."""
        m, _, _ = _check(m, self.blocks)
        var_ch = np.repeat(np.asarray(varying, bool), [b.size for b in self.blocks])
        t = _balance(m, self.blocks, self.offsets)
        mb = t[:, None] * m / t[None, :]
        sc = self.sc
        a, b = _stacks(mb, sc, var_ch)
        if not plain.value < 1.0:
            raise ValueError(f"the plain bound ({plain.value:.4g}) must certify the unit box (< 1) to start the "
                             f"skewed one")
        st = self._start(a, b, self._warm_x((plain.d, plain.g), t, 1.0), var_ch)
        if st is None:
            raise ValueError("no strictly feasible start for the skewed bound")
        ws = self._start(a, b, self._warm_x(warm, t, 1.0), var_ch)
        if ws is not None and ws[1] < st[1]:
            st = ws
        stop = None if k_check is None else 1.0 / k_check ** 2
        lam, x = _gevp_centers(a, b, sc, st[0], st[1], self.gamma, self.tol, var_ch=var_ch, stop_below=stop)
        d = t[:, None] * sc.d(x) * t[None, :]
        g = t[:, None] * sc.g(x) * t[None, :]
        return (1.0 / math.sqrt(lam) if lam > 0.0 else math.inf), (d, g)


def mu_upper(m, blocks, tol: float = 1e-4, gamma: float = 1e4) -> UpperBound:
    """The D-G upper bound on mu(M) (module docstring), by the method of centers."""
    return MuProblem(blocks, gamma, tol).upper(m)


def skewed_upper(m, blocks, varying, tol: float = 1e-4, gamma: float = 1e4) -> float:
    """The largest k for which the D-G bound certifies det(I - M Delta) != 0 over
    |delta_f| <= 1 (blocks not ``varying``) and |delta_v| < k (``varying``): 1 / (the skewed-mu
    upper bound). From M^H D M + j(GM - M^H G) <= diag(D_f, D_v / k^2) (the plain bound of
    M diag(I, k I), moved by a congruence), minimizing c = 1/k^2 as a generalized eigenvalue
    with B = P D P, started from the plain bound's (D, G) (certified at k = 1 when mu < 1)."""
    pr = MuProblem(blocks, gamma, tol)
    up = pr.upper(m)
    return pr.skewed(m, varying, up)[0]


def _project(sc: _Scalings, d: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The x with D(x) = d, G(x) = g (their block-diagonal parts, in the real basis)."""
    x = np.zeros(sc.m)
    for sl, d_idx, loc_d, g_idx, loc_g in sc.local:
        for idx, basis, mat in ((d_idx, loc_d, d[sl, sl]), (g_idx, loc_g, g[sl, sl])):
            if len(idx) == 0:
                continue
            bv = basis.reshape(len(idx), -1)
            lhs = np.concatenate([bv.real.T, bv.imag.T])
            rhs = np.concatenate([mat.real.ravel(), mat.imag.ravel()])
            x[idx] = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    return x


def certificate_holds(m, d, g, beta: float, tol: float = 1e-9) -> bool:
    """Check the LMI at (D, G, beta): lambda_max(M^H D M + j(GM - M^H G) - beta^2 D) <= tol |.|."""
    m = np.asarray(m, complex)
    h = m.conj().T @ d @ m + 1j * (g @ m - m.conj().T @ g) - beta ** 2 * d
    h = 0.5 * (h + h.conj().T)
    lam = np.linalg.eigvalsh(h)
    return bool(lam[-1] <= tol * max(1.0, float(np.abs(h).max())))


# ---------------------------------------------------------------------------------------------
# lower bound


@dataclass(frozen=True)
class LowerBound:
    value: float                 #: 1 / sigma_max(Delta) (0.0 when no singular Delta was found)
    delta: np.ndarray | None     #: the Delta (n x n) with det(I - M Delta) ~ 0
    residual: float              #: sigma_min(I - M Delta)


def _delta_from(y: np.ndarray, blocks, offsets, radius) -> np.ndarray:
    n = offsets[-1]
    dlt = np.zeros((n, n), complex)
    k = 0
    radii = np.broadcast_to(np.asarray(radius, float), (len(blocks),))
    for b, o, radius in zip(blocks, offsets, radii):
        q = b.size
        sl = slice(o, o + q)
        if b.kind == "real":
            dlt[sl, sl] = radius * y[k] * np.eye(q)
            k += 1
        elif b.kind == "complex":
            dlt[sl, sl] = radius * math.sin(y[k]) * complex(math.cos(y[k + 1]), math.sin(y[k + 1])) * np.eye(q)
            k += 2
        else:
            u = y[k + 1:k + 1 + q] + 1j * y[k + 1 + q:k + 1 + 2 * q]
            v = y[k + 1 + 2 * q:k + 1 + 3 * q] + 1j * y[k + 1 + 3 * q:k + 1 + 4 * q]
            nu, nv = np.linalg.norm(u), np.linalg.norm(v)
            if nu > 0 and nv > 0:
                dlt[sl, sl] = radius * math.sin(y[k]) * np.outer(u / nu, (v / nv).conj())
            k += 1 + 4 * q
    return dlt


def _lb_vars(blocks) -> int:
    return sum(1 if b.kind == "real" else 2 if b.kind == "complex" else 1 + 4 * b.size for b in blocks)


def _min_sigma(m, blocks, offsets, radius, starts):
    """min over the set of radius R of sigma_min(I - M Delta)^2, from several starts."""
    n = offsets[-1]
    eye = np.eye(n)
    all_real = all(b.kind == "real" for b in blocks)
    sel = [np.arange(o, o + b.size) for b, o in zip(blocks, offsets)]
    radii = np.broadcast_to(np.asarray(radius, float), (len(blocks),))

    def fun(y):
        dlt = _delta_from(y, blocks, offsets, radius)
        u, s, vh = np.linalg.svd(eye - m @ dlt)
        smin = s[-1]
        if not all_real:
            return smin * smin
        uu, vv = u[:, -1], vh[-1].conj()
        w = (uu.conj() @ m)
        # d sigma_min / d y_i = -Re(u^H M E_i v) R, E_i the block's identity
        g = -radii * np.array([np.real(np.sum(w[ix] * vv[ix])) for ix in sel])
        return smin * smin, 2.0 * smin * g

    best = (np.inf, None)
    bounds = [(-1.0, 1.0)] * len(blocks) if all_real else None
    for y0 in starts:
        opts = {"maxiter": 500, "ftol": 1e-30, "gtol": 1e-16} if all_real else {"maxiter": 500, "gtol": 1e-14}
        r = minimize(fun, y0, jac=all_real, method="L-BFGS-B" if all_real else "BFGS", bounds=bounds, options=opts)
        if r.fun < best[0]:
            best = (float(r.fun), r.x)
    return math.sqrt(max(best[0], 0.0)), best[1]


def mu_lower(m, blocks, rng: np.random.Generator, upper: float | None = None, n_starts: int = 6,
             tol: float = 1e-7, max_ratio: float = 20.0, varying=None, seed_delta=None) -> LowerBound:
    """A lower bound on mu(M) from a singularizing Delta found by direct search (module
    docstring). With ``varying`` (one flag per block) it is the skewed problem: the other blocks
    stay within radius 1 and only the varying ones grow (``upper`` is then the skewed upper
    bound's 1/k); ``value`` is 1 / (the radius of the varying blocks). ``seed_delta``: a
    previous Delta (e.g. at the neighbouring frequency of a sweep) whose direction starts the
    search as well (real scalar structures)."""
    m, blocks, offsets = _check(m, blocks)
    var = np.ones(len(blocks), bool) if varying is None else np.asarray(varying, bool)
    if upper is None:
        upper = mu_upper(m, blocks).value if varying is None else 1.0 / skewed_upper(m, blocks, var)
    if not upper > 0.0:
        return LowerBound(0.0, None, math.inf)

    def radii(r):
        return np.where(var, r, 1.0)
    nv = _lb_vars(blocks)
    scale = 1.0 + float(np.linalg.norm(m, 2)) / upper
    real = all(b.kind == "real" for b in blocks)
    starts = [rng.uniform(-1.0, 1.0, nv) if real else rng.normal(size=nv) for _ in range(n_starts)]
    if seed_delta is not None and real:
        sd = np.array([float(np.real(seed_delta[o, o])) for o in offsets[:-1]])
        if np.max(np.abs(sd)) > 0:
            starts = [sd / np.max(np.abs(sd))] + starts
    r_lo = 1.0 / upper                     # no singular Delta below (upper bound)
    r = r_lo * 1.02
    found = None
    while r <= max_ratio * r_lo:
        smin, y = _min_sigma(m, blocks, offsets, radii(r), starts)
        if smin <= tol * scale:
            found = (r, y, smin)
            break
        starts = [y] + starts[1:]
        r_lo, r = r, r * 1.25
    if found is None:
        return LowerBound(0.0, None, math.inf)
    r_hi, y_hi, _ = found
    for _ in range(30):
        if r_hi - r_lo <= 1e-6 * r_hi:
            break
        mid = 0.5 * (r_lo + r_hi)
        # warm-started from the last singular Delta; real structures (whose minima are many and
        # cheap to search, the analytic gradient) also from two of the random starts
        smin, y = _min_sigma(m, blocks, offsets, radii(mid), [y_hi] + (starts[1:3] if real else []))
        if smin <= tol * scale:
            r_hi, y_hi = mid, y
        else:
            r_lo = mid
    dlt = _polish(m, blocks, offsets, _delta_from(y_hi, blocks, offsets, radii(r_hi)), movable=var)
    res = float(np.linalg.svd(np.eye(offsets[-1]) - m @ dlt, compute_uv=False)[-1])
    sizes = []
    for b, o, v in zip(blocks, offsets, var):
        if v:
            sizes.append(float(np.linalg.norm(dlt[o:o + b.size, o:o + b.size], 2)))
    return LowerBound(1.0 / max(sizes), dlt, res)


def _polish(m, blocks, offsets, dlt: np.ndarray, iters: int = 20, movable=None) -> np.ndarray:
    """Make a nearly singularizing Delta exactly so: with complex blocks only, Delta / lambda for
    the eigenvalue lambda of M Delta nearest 1; with real scalars only, minimum-norm Newton steps
    on the deltas for lambda(delta) = 1 (d lambda / d delta_i = y^H M E_i x / y^H x)."""
    lam, vec = np.linalg.eig(m @ dlt)
    k = int(np.argmin(np.abs(lam - 1.0)))
    if all(b.kind != "real" for b in blocks):
        return dlt / lam[k]
    if not all(b.kind == "real" for b in blocks):
        return dlt
    sel = [np.arange(o, o + b.size) for b, o in zip(blocks, offsets)]
    delta = np.array([dlt[ix[0], ix[0]].real for ix in sel])
    best = dlt
    for _ in range(iters):
        dm = np.diag(np.repeat(delta, [b.size for b in blocks])).astype(complex)
        lam, right = np.linalg.eig(m @ dm)
        k = int(np.argmin(np.abs(lam - 1.0)))
        r = 1.0 - lam[k]
        best = dm
        if abs(r) < 1e-14:
            break
        lam_l, left = np.linalg.eig((m @ dm).conj().T)
        kl = int(np.argmin(np.abs(lam_l - lam[k].conj())))
        x, y = right[:, k], left[:, kl]
        ym = (y.conj() @ m) / (y.conj() @ x)
        grad = np.array([np.sum(ym[ix] * x[ix]) for ix in sel])
        jac = np.vstack([grad.real, grad.imag])
        if movable is not None:
            jac = jac * np.asarray(movable, float)[None, :]
        delta = delta + np.linalg.lstsq(jac, np.array([r.real, r.imag]), rcond=None)[0]
    return best
