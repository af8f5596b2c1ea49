"""Compiled step of the fixed-factor Newmark integrator (numba): everything but the solve.

:func:`solver.integrate.integrate_batch` spends a step on one triangular-solve pair
of the factor of ``K_eff`` and on work of the order of the matrix entries around it:
the effective load ``f + M w1 + C w2``, the contact compressions and their Newton
solve, the rank-m update ``u -= Z P`` and the Newmark update. Done with numpy and
scipy that work costs more than the solve (many small calls, and scipy's product
reads every entry of ``[M C]`` with its own index). Here it is one compiled call
a step, after the solve:

- :class:`LoadOperator`: ``M`` and ``C`` are symmetric and share one pattern (that
  of ``K``), so the product reads the strict lower triangle once, both values where
  M is not zero and C's alone elsewhere, and adds each entry to its mirror too:
  about half the stored values of ``[M C]``, each index read once for both. One
  pass forms the load and, in the step, Newmark's update of the state with it.
  Indices are unsigned (16-bit up to 65 535 DOFs), so no negative-index
  wraparound test sits in the inner loop.
- :func:`step_runs`: per run, the free compressions ``d0 = c . u* - r`` (with the
  same divergence tests as :func:`solver.integrate.check_state`), the quadratic
  predictor, Newton with backtracking on ``dz + F P(dz) = d0`` (m x m, Gaussian
  elimination with partial pivoting), the update with the rows of ``K_eff^-1``
  held by the contact coupler (only their non-negligible columns), the recording,
  then Newmark's update of ``w1, w2`` and the next effective load in one pass.

The arithmetic is that of the numpy path in the same order where it matters;
results agree with it to rounding (tests/solver/test_kernels.py). numba compiles
on first use and caches the machine code beside this file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the numpy path remains
    numba = None  # type: ignore[assignment]

AVAILABLE = numba is not None
# Status codes of step_runs (0: the step went through).
NONFINITE, RUNAWAY, SINGULAR, NOT_CONVERGED = 1, 2, 3, 4
# Relative asymmetry of M or C above which the symmetric product is not used.
SYMMETRY_RTOL = 1e-12
CONSTANTS = ("a0", "a1", "a2", "a3", "a4", "a5", "c1", "c2", "hertz", "newton_tol",
             "runaway", "line_search_min", "newton_max_iter")


def warm_up() -> None:
    """Compile the kernels for the types of a real run and leave them in numba's cache.

    A short coupled run of the default model (4 m). Images run it at build time, so the
    service's processes load machine code instead of compiling (a few seconds each);
    ``NUMBA_CACHE_DIR`` chooses where the cache lives.
    """
    from solver.scenario import scenario_from_dict  # here: solver.simulate imports this module
    from solver.simulate import simulate

    simulate(scenario_from_dict({"run": {"start_m": 20.0, "distance_m": 4.0},
                                 "outputs": {"time_histories": False}}))


def _jit(fn):  # type: ignore[no-untyped-def]
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


@dataclass(frozen=True, slots=True)
class LoadOperator:
    """``f + M w1 + C w2`` for symmetric M, C from the strict lower triangle of their pattern.

    The triangle is split in two CSR parts with the same rows: ``both`` where M is not
    zero (its values in ``m_both`` and ``c_both``) and ``c_only`` where only C is (the
    dashpots and the stiffness-proportional damping outside the mass pattern, such as
    the soil's x-y coupling). Indices are 16-bit when the model has at most 65 535 DOFs,
    else 32-bit. m_diag, c_diag: the diagonals; f: the constant load.
    """

    both_ptr: NDArray[np.uint32]
    both_idx: NDArray[np.unsignedinteger]
    m_both: NDArray[np.float64]
    c_both: NDArray[np.float64]
    c_only_ptr: NDArray[np.uint32]
    c_only_idx: NDArray[np.unsignedinteger]
    c_only: NDArray[np.float64]
    m_diag: NDArray[np.float64]
    c_diag: NDArray[np.float64]
    f: NDArray[np.float64]

    @classmethod
    def build(cls, M: sp.sparray, C: sp.sparray, f: NDArray[np.float64]) -> LoadOperator | None:
        """The operator, or None when M or C is not symmetric to rounding (use scipy then)."""
        M, C = sp.csr_array(M, dtype=float), sp.csr_array(C, dtype=float)
        n = M.shape[0]
        for A in (M, C):
            scale = float(abs(A).max()) if A.nnz else 0.0
            if A.nnz and float(abs(A - A.T).max()) > SYMMETRY_RTOL * scale:
                return None
        if M.nnz + C.nnz >= 2**32:  # pragma: no cover - far beyond any model here
            return None
        Ms = sp.csr_array(sp.tril((M + M.T) * 0.5, k=-1, format="csr"))
        Cs = sp.csr_array(sp.tril((C + C.T) * 0.5, k=-1, format="csr"))
        pattern = sp.csr_array(abs(Ms) + abs(Cs))
        pattern.eliminate_zeros()
        pattern.sort_indices()
        rows = np.repeat(np.arange(n), np.diff(pattern.indptr))
        cols = pattern.indices
        if cols.size:
            m_vals = np.asarray(Ms[rows, cols], dtype=float).ravel()
            c_vals = np.asarray(Cs[rows, cols], dtype=float).ravel()
        else:  # no off-diagonal entries (the fancy index would not give a flat array)
            m_vals = c_vals = np.zeros(0)
        index = np.uint16 if n <= 2**16 - 1 else np.uint32

        def part(mask: NDArray[np.bool_]) -> tuple[NDArray, NDArray]:
            ptr = np.zeros(n + 1, dtype=np.int64)
            np.add.at(ptr, rows[mask] + 1, 1)
            return np.cumsum(ptr).astype(np.uint32), cols[mask].astype(index)

        has_m = m_vals != 0.0
        both_ptr, both_idx = part(has_m)
        only_ptr, only_idx = part(~has_m)
        return cls(both_ptr, both_idx, m_vals[has_m], c_vals[has_m], only_ptr, only_idx,
                   c_vals[~has_m], np.ascontiguousarray(M.diagonal()),
                   np.ascontiguousarray(C.diagonal()), np.ascontiguousarray(f, dtype=float))

    @property
    def arrays(self) -> tuple[NDArray, ...]:
        """The fields in order, as the compiled kernels take them."""
        return (self.both_ptr, self.both_idx, self.m_both, self.c_both, self.c_only_ptr,
                self.c_only_idx, self.c_only, self.m_diag, self.c_diag, self.f)

    @property
    def entries(self) -> int:
        """Stored values: both triangles' parts and the two diagonals."""
        return int(2 * self.m_both.size + self.c_only.size + 2 * self.m_diag.size)

    def apply(self, w1: NDArray[np.float64], w2: NDArray[np.float64],
              out: NDArray[np.float64]) -> NDArray[np.float64]:
        """out (R, n) = f + M w1 + C w2 for (R, n) C-ordered w1, w2."""
        effective_load(self.arrays, w1, w2, out)
        return out


@_jit
def _load_run(op, w1, w2, out, advance, u, coef):  # type: ignore[no-untyped-def]
    """out = f + M w1 + C w2 for one run (``op``: :attr:`LoadOperator.arrays`), one pass.

    Row i takes its stored entries (i, j < i) as they are and, mirrored, adds them to the
    rows j already formed, so each row is final once passed. With ``advance`` the pass
    first moves ``w1[i], w2[i]`` to the new time level from ``u[i]`` (Newmark; ``coef`` =
    a2, a3, a4, a5, c1, c2), which only rows j <= i have needed by then.
    """
    ap, ai, am, ac, bp, bi, bc, md, cd, f = op
    a2, a3, a4, a5, c1, c2 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5]
    for i in range(w1.size):
        if advance:  # w1' = c1 u' - a2 w2 - a3 w1, w2' = c2 u' - a4 w2 - a5 w1
            old2 = w2[i]
            new2 = old2 * -a4
            if a5 != 0.0:
                new2 -= w1[i] * a5
            w2[i] = new2 + u[i] * c2
            w1[i] = w1[i] * -a3 - old2 * a2 + u[i] * c1
        x1 = w1[i]
        x2 = w2[i]
        acc = f[i] + md[i] * x1 + cd[i] * x2
        for p in range(ap[i], ap[i + 1]):
            j = ai[p]
            acc += am[p] * w1[j] + ac[p] * w2[j]
            out[j] += am[p] * x1 + ac[p] * x2
        for p in range(bp[i], bp[i + 1]):
            j = bi[p]
            acc += bc[p] * w2[j]
            out[j] += bc[p] * x2
        out[i] = acc


@_jit
def effective_load(op, w1, w2, out):  # type: ignore[no-untyped-def]
    """out[r] = f + M w1[r] + C w2[r] for every run r (arrays (R, n), C order)."""
    no_u, no_coef = np.zeros(0), np.zeros(6)  # not read without ``advance``
    for r in range(w1.shape[0]):
        _load_run(op, w1[r], w2[r], out[r], False, no_u, no_coef)


@_jit
def element_support(rows, count, rtol, idx, cnt):  # type: ignore[no-untyped-def]
    """Columns where a rail element's four rows of K_eff^-1 exceed ``rtol`` of their largest.

    rows (k, n): a block's rows, ``count`` of them filled, two a node, so element e
    (from node e) has rows 2e .. 2e + 3; its columns go to ``idx[e, :cnt[e]]``.
    """
    n = rows.shape[1]
    thr = np.empty(count)
    for r in range(count):
        big = 0.0
        for c in range(n):
            big = max(big, abs(rows[r, c]))
        thr[r] = rtol * big
    cnt[:] = 0
    for e in range(0, (count - 2) // 2):
        k = 0
        b = 2 * e
        for c in range(n):
            if (abs(rows[b, c]) > thr[b] or abs(rows[b + 1, c]) > thr[b + 1]
                    or abs(rows[b + 2, c]) > thr[b + 2] or abs(rows[b + 3, c]) > thr[b + 3]):
                idx[e, k] = c
                k += 1
        cnt[e] = k


@_jit
def _hertz(dz, gm):  # type: ignore[no-untyped-def]
    d = max(dz, 0.0)
    return d * np.sqrt(d) * gm


@_jit
def _residual(dz, F, gm, d0, g):  # type: ignore[no-untyped-def]
    """g = dz + F P(dz) - d0; returns max |g|."""
    m = dz.size
    norm = 0.0
    for j in range(m):
        s = 0.0
        for i in range(m):
            s += _hertz(dz[i], gm) * F[j, i]
        g[j] = s + dz[j] - d0[j]
        norm = max(norm, abs(g[j]))
    return norm


@_jit
def _gauss_solve(J, b, x):  # type: ignore[no-untyped-def]
    """x = J^-1 b by elimination with partial pivoting (J, b overwritten); False if singular."""
    m = b.size
    for k in range(m):
        p = k
        big = abs(J[k, k])
        for i in range(k + 1, m):
            if abs(J[i, k]) > big:
                p, big = i, abs(J[i, k])
        if big == 0.0:
            return False
        if p != k:
            for c in range(m):
                J[k, c], J[p, c] = J[p, c], J[k, c]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, m):
            factor = J[i, k] / J[k, k]
            if factor != 0.0:
                for c in range(k + 1, m):
                    J[i, c] -= factor * J[k, c]
                b[i] -= factor * b[k]
    for k in range(m - 1, -1, -1):
        s = b[k]
        for c in range(k + 1, m):
            s -= J[k, c] * x[c]
        x[k] = s / J[k, k]
    return True


@_jit
def _newton(d0, F, gm, kfac, dz, tol, max_iter, lam_min, work):  # type: ignore[no-untyped-def]
    """Solve dz + F P(dz) = d0 from the guess in ``dz`` (in place); iterations, or -1 / -2.

    -1: singular Jacobian; -2: no convergence in ``max_iter`` iterations.
    """
    m = dz.size
    g, gt, trial, delta, rhs = work[0], work[1], work[2], work[3], work[4]
    J = np.empty((m, m))
    norm = _residual(dz, F, gm, d0, g)
    for it in range(max_iter + 1):
        if norm <= tol:
            return it
        for j in range(m):
            for i in range(m):
                J[j, i] = F[j, i] * (np.sqrt(max(dz[i], 0.0)) * kfac)
            J[j, j] += 1.0
            rhs[j] = -g[j]
        if not _gauss_solve(J, rhs, delta):
            return -1
        lam = 1.0
        while True:
            for i in range(m):
                trial[i] = dz[i] + lam * delta[i]
            norm_trial = _residual(trial, F, gm, d0, gt)
            if norm_trial < norm or lam < lam_min:
                break
            lam *= 0.5
        for i in range(m):
            dz[i] = trial[i]
            g[i] = gt[i]
        norm = norm_trial
    return -2


@_jit
def step_runs(step, u, w1, w2, out, const, coeff, cdofs, irr, rows, buf, nz_idx, nz_cnt,
              wheel_rows, wheel_index, wheel_col, lo, dz_rec, wheel_u_rec, newton, probes, pu,
              pa, peak_dofs, peak, field_dofs, fu, field_every, check_every, v_out,
              load):  # type: ignore[no-untyped-def]
    """One time level of R runs after the solve; returns a status code (0: it went through).

    u (R, n): on entry ``K_eff^-1 r`` of every run, on exit the new displacement.
    w1, w2 (R, n): Newmark's combinations, advanced in place; out (R, n): the next load.
    const: the values named by CONSTANTS, in that order. coeff, cdofs (n_t, m, 5) and
    irr (R, n_t, m): the contact forms. The coupler's rows of K_eff^-1 for contact i at
    this level: rail rows ``buf[b + k]`` (k < 4, ``b = rows[step, i]``, even) on the
    columns ``nz_idx[b // 2, :nz_cnt[b // 2]]``, and the wheels' block
    ``wheel_rows[wheel_index[step, i]]`` on the columns from ``lo`` on (``wheel_col``
    within it). dz_rec, wheel_u_rec (n_t, R, m), pu, pa (n_t, R, n_probe), peak (R, k),
    fu (n_field, R, k'): the recording, written at ``step`` (dz_rec's earlier levels give
    the predictor). v_out (R, n) gets the velocity unless it has no rows. ``load``:
    :attr:`LoadOperator.arrays`.
    After a non-zero status the arrays are partly updated: the caller raises.
    """
    a0, a1, coef = const[0], const[1], const[2:8].copy()  # coef: a2, a3, a4, a5, c1, c2
    gm, tol, runaway, lam_min, max_iter = const[8], const[9], const[10], const[11], \
        int(const[12])
    kfac = 1.5 * gm
    R, n = u.shape
    m = coeff.shape[1]
    d0 = np.empty((R, m))
    dz = np.empty(m)
    scale = np.empty((m, 4))
    work = np.empty((5, m))
    force = np.empty(m)
    bad = 0
    for r in range(R):  # free compressions; divergence over every run as in check_state
        ur = u[r]
        for i in range(m):
            s = 0.0
            for k in range(5):
                s += coeff[step, i, k] * ur[cdofs[step, i, k]]
            v = s - irr[r, step, i]
            d0[r, i] = v
            if not abs(v) <= runaway:
                bad = NONFINITE if (bad == NONFINITE or not np.isfinite(v)) else RUNAWAY
    if bad:
        return bad
    Fs = np.empty((m, m))  # F_ji = c_j K_eff^-1 c_i^T (the rail-wheel blocks vanish)
    for j in range(m):
        for i in range(m):
            acc = 0.0
            for k in range(4):
                row = buf[rows[step, j] + k]
                h = 0.0
                for q in range(4):
                    h += row[cdofs[step, i, q]] * coeff[step, i, q]
                acc += coeff[step, j, k] * h
            Fs[j, i] = acc + wheel_rows[wheel_index[step, j], wheel_col[step, i]]
    for r in range(R):
        ur = u[r]
        if m:
            for i in range(m):  # quadratic predictor in time
                dz[i] = (3.0 * (dz_rec[max(step - 1, 0), r, i] - dz_rec[max(step - 2, 0), r, i])
                         + dz_rec[max(step - 3, 0), r, i])
            its = _newton(d0[r], Fs, gm, kfac, dz, tol, max_iter, lam_min, work)
            if its < 0:
                return SINGULAR if its == -1 else NOT_CONVERGED
            newton[r] += its
        for i in range(m):
            dz_rec[step, r, i] = dz[i]
            force[i] = _hertz(dz[i], gm)
            for k in range(4):
                scale[i, k] = force[i] * coeff[step, i, k]
        for i in range(m):  # u -= sum_i P_i K_eff^-1 c_i^T: a contact's four rail rows on
            b = rows[step, i]  # their non-negligible columns, then the wheels' block
            r0, r1, r2, r3, cols = buf[b], buf[b + 1], buf[b + 2], buf[b + 3], nz_idx[b // 2]
            s0, s1, s2, s3 = scale[i, 0], scale[i, 1], scale[i, 2], scale[i, 3]
            for q in range(nz_cnt[b // 2]):
                c = cols[q]
                ur[c] -= s0 * r0[c] + s1 * r1[c] + s2 * r2[c] + s3 * r3[c]
        if m:
            for k in range(wheel_rows.shape[1]):
                acc = 0.0
                for i in range(m):
                    acc += force[i] * wheel_rows[wheel_index[step, i], k]
                ur[lo + k] -= acc
        if check_every > 0 and step % check_every == 0:
            for k in range(n):
                if not abs(ur[k]) <= runaway:
                    bad = NONFINITE if (bad == NONFINITE or not np.isfinite(ur[k])) else RUNAWAY
    if bad:
        return bad
    for r in range(R):
        ur, w1r, w2r = u[r], w1[r], w2[r]
        for q in range(probes.size):
            d = probes[q]
            pu[step, r, q] = ur[d]
            pa[step, r, q] = a0 * ur[d] - w1r[d]
        for i in range(m):
            wheel_u_rec[step, r, i] = ur[cdofs[step, i, 4]]
        for q in range(peak_dofs.size):
            peak[r, q] = max(peak[r, q], abs(ur[peak_dofs[q]]))
        if fu.shape[0] and step % field_every == 0:
            for q in range(field_dofs.size):
                fu[step // field_every, r, q] = ur[field_dofs[q]]
        if v_out.shape[0]:
            vr = v_out[r]
            for k in range(n):
                vr[k] = a1 * ur[k] - w2r[k]
        _load_run(load, w1r, w2r, out[r], True, ur, coef)  # Newmark's update, next load
    return 0
