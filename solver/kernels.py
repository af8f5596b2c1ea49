"""Compiled step of the fixed-factor Newmark integrator (numba): everything but the solve.

:func:`solver.integrate.integrate_batch` spends a step on one triangular-solve pair
of the factor of ``K_eff`` and on work of the order of the matrix entries around it:
the effective load ``f + M w1 + C w2``, the contact compressions and their Newton
solve, the rank-m update ``u -= Z P`` and the Newmark update. Done with numpy and
scipy that work costs more than the solve (many small calls, and scipy's product
reads every entry of ``[M C]`` with its own index). Here it is one compiled call
a step, after the solve:

- :class:`LoadOperator`: ``M`` and ``C`` are symmetric, so the product reads the
  strict lower triangle once and adds each entry to its mirror too. It forms
  ``f + M w1 + (C - s K_eff) w2`` and the step adds ``s w2`` after the solve: with
  s taken from the soil's stiffness-proportional damping, the soil's damping
  matrix drops out but for a multiple of its mass, whose x and y entries share one
  value and one index. Under a third of the stored values of ``[M C]``, each index
  read once for both matrices. One pass forms the load and, in the step, Newmark's
  update of the state with it. Indices are unsigned (16-bit up to 65 535 DOFs), so
  no negative-index wraparound test sits in the inner loop.
- :func:`step_runs`: per run, the free compressions ``d0 = c . u* - r`` (with the
  same divergence tests as :func:`solver.system.check_state`), the quadratic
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


def _jit(fn):  # type: ignore[no-untyped-def]
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


@dataclass(frozen=True, slots=True)
class LoadOperator:
    """The effective load ``f + M w1 + C w2`` of symmetric M, C, as one pass over a triangle.

    Shifted: the pass forms ``g = f + M w1 + D w2`` with ``D = C - shift K_eff``, and the
    step's displacement is ``K_eff^-1 g + shift w2`` (the solve of ``shift K_eff w2`` is
    ``shift w2``), equal to the solve of the full load to rounding. ``shift`` is the ratio
    C / K_eff of the largest stiffness-proportional group (the soil's Rayleigh damping,
    where ``shift = beta / (1 + a1 beta)``): there D is ``kappa M``, so the soil's x-y
    coupling drops out and its mass pattern needs one value an entry, read with
    ``z = w1 + kappa w2``. The consistent mass of the plane elements is the same in x
    and y, so those entries come in node pairs ``(o+2a, o+2b)``, ``(o+2a+1, o+2b+1)``
    with one value and one index for both (``pair_*``, by node; ``o`` = ``offset``).
    The rest of the strict lower triangle: ``gen_*`` (M and D) and ``d_*`` (D alone).
    Each entry is added to its mirror too. Indices are 16-bit up to 65 535 DOFs, else
    32-bit. The shift is taken only when it stores fewer values (else ``shift`` = 0 and
    D = C). ``z`` is the pass's scratch row: one operator serves one pass at a time.
    """

    pair_ptr: NDArray[np.uint32]
    pair_idx: NDArray[np.unsignedinteger]
    pair_m: NDArray[np.float64]
    gen_ptr: NDArray[np.uint32]
    gen_idx: NDArray[np.unsignedinteger]
    gen_m: NDArray[np.float64]
    gen_d: NDArray[np.float64]
    d_ptr: NDArray[np.uint32]
    d_idx: NDArray[np.unsignedinteger]
    d_only: NDArray[np.float64]
    m_diag: NDArray[np.float64]
    d_diag: NDArray[np.float64]
    f: NDArray[np.float64]
    z: NDArray[np.float64]
    params: NDArray[np.float64]  # kappa, offset, shift

    @property
    def kappa(self) -> float:
        return float(self.params[0])

    @property
    def offset(self) -> int:
        return int(self.params[1])

    @property
    def shift(self) -> float:
        return float(self.params[2])

    @classmethod
    def build(cls, M: sp.sparray, C: sp.sparray, f: NDArray[np.float64],
              K_eff: sp.sparray | None = None) -> LoadOperator | None:
        """The operator, or None when M or C is not symmetric to rounding (use scipy then).

        K_eff : the effective stiffness the step solves with; without it, no shift.
        """
        M, C = sp.csr_array(M, dtype=float), sp.csr_array(C, dtype=float)
        n = M.shape[0]
        if not (_symmetric(M) and _symmetric(C)):
            return None
        if M.nnz + C.nnz >= 2**32:  # pragma: no cover - far beyond any model here
            return None
        K = sp.csr_array(K_eff, dtype=float) if K_eff is not None else sp.csr_array((n, n))
        if not _symmetric(K):  # the shift needs D = C - shift K_eff exactly: none then
            K = sp.csr_array((n, n))
        sym = [sp.csr_array((A + A.T) * 0.5) for A in (M, C, K)]
        pattern = sp.csr_array(sum(abs(sp.tril(A, k=-1, format="csr")) for A in sym))
        pattern.eliminate_zeros()
        pattern.sort_indices()
        rows = np.repeat(np.arange(n), np.diff(pattern.indptr)).astype(np.int64)
        cols = pattern.indices.astype(np.int64)
        if cols.size:
            m, c, k = (np.asarray(A[rows, cols], dtype=float).ravel() for A in sym)
        else:  # no off-diagonal entries (the fancy index would not give a flat array)
            m = c = k = np.zeros(0)
        diag = [A.diagonal() for A in sym]
        plans = [_plan(rows, cols, m, c, k, diag, 0.0, n)]
        damped = (m == 0.0) & (c != 0.0) & (k != 0.0)  # where C / K_eff shows a beta group
        shift = _mode(c[damped] / k[damped])
        if shift is not None and shift != 0.0:
            plans.append(_plan(rows, cols, m, c, k, diag, shift, n))
        plan = min(plans, key=lambda p: p["stored"])
        index = np.uint16 if n <= 2**16 - 1 else np.uint32

        def part(mask: NDArray[np.bool_], by: NDArray[np.int64], size: int,
                 idx: NDArray[np.int64]) -> tuple[NDArray, NDArray]:
            ptr = np.zeros(size + 1, dtype=np.int64)
            np.add.at(ptr, by[mask] + 1, 1)
            return np.cumsum(ptr).astype(np.uint32), idx[mask].astype(index)

        o, first = plan["offset"], plan["pair"]
        pair_ptr, pair_idx = part(first, (rows - o) // 2, max((n - o) // 2, 0), (cols - o) // 2)
        gen_ptr, gen_idx = part(plan["gen"], rows, n, cols)
        d_ptr, d_idx = part(plan["d_only"], rows, n, cols)
        d = plan["d"]
        return cls(pair_ptr, pair_idx, m[first], gen_ptr, gen_idx, m[plan["gen"]],
                   d[plan["gen"]], d_ptr, d_idx, d[plan["d_only"]],
                   np.ascontiguousarray(diag[0]), np.ascontiguousarray(plan["d_diag"]),
                   np.ascontiguousarray(f, dtype=float), np.zeros(n),
                   np.array([plan["kappa"], float(o), plan["shift"]]))

    @property
    def arrays(self) -> tuple[NDArray, ...]:
        """The fields in order, as the compiled kernels take them."""
        return (self.pair_ptr, self.pair_idx, self.pair_m, self.gen_ptr, self.gen_idx,
                self.gen_m, self.gen_d, self.d_ptr, self.d_idx, self.d_only, self.m_diag,
                self.d_diag, self.f, self.z, self.params)

    @property
    def entries(self) -> int:
        """Stored values: the triangle's parts and the two diagonals."""
        return int(self.pair_m.size + 2 * self.gen_m.size + self.d_only.size
                   + 2 * self.m_diag.size)

    def apply(self, w1: NDArray[np.float64], w2: NDArray[np.float64],
              out: NDArray[np.float64]) -> NDArray[np.float64]:
        """out (R, n) = g = f + M w1 + D w2 for (R, n) C-ordered w1, w2 (see the class)."""
        effective_load(self.arrays, w1, w2, out)
        return out

    def complete(self, u: NDArray[np.float64], w2: NDArray[np.float64]) -> NDArray[np.float64]:
        """u += shift w2: from ``K_eff^-1 g`` to the displacement (R, n), in place."""
        if self.shift:
            u += self.shift * w2
        return u


# Relative size, against the terms it is formed from, under which an entry of D - kappa M
# (or of D) counts as zero: the rounding of forming D is 1e-16 of them; a shifted soil
# entry's residual is that (the default model has none between 1e-15 and 1e-12).
CANCEL_RTOL = 1e-13


def _symmetric(A: sp.csr_array) -> bool:
    scale = float(abs(A).max()) if A.nnz else 0.0
    return not A.nnz or float(abs(A - A.T).max()) <= SYMMETRY_RTOL * scale


def _mode(q: NDArray[np.float64]) -> float | None:
    """Median of the largest group of values equal to within 1e-9 relative, or None."""
    if not q.size:
        return None
    q = np.sort(q)
    breaks = np.flatnonzero(np.abs(np.diff(q)) > 1e-9 * np.abs(q[1:])) + 1
    groups = np.split(q, breaks)
    return float(np.median(max(groups, key=len)))


def _plan(rows: NDArray[np.int64], cols: NDArray[np.int64], m: NDArray[np.float64],
          c: NDArray[np.float64], k: NDArray[np.float64], diag: list[NDArray[np.float64]],
          shift: float, n: int) -> dict:
    """Classify the triangle's entries for one shift: pairs, general, D alone, zero."""
    d = c - shift * k
    size = np.abs(c) + np.abs(shift * k)
    has_m = m != 0.0
    kappa = _mode(d[has_m] / m[has_m]) if has_m.any() else None
    kappa = 0.0 if kappa is None else kappa
    prop = has_m & (np.abs(d - kappa * m) <= CANCEL_RTOL * (size + np.abs(kappa * m)))
    zero = ~has_m & (np.abs(d) <= CANCEL_RTOL * size)
    found = [_pairs(rows, cols, m, prop, zero, o, n) for o in (0, 1)]
    o = int(np.argmax([f.sum() for f, _ in found]))  # the parity with more node pairs
    first, twin = found[o]
    gen = has_m & ~first & ~twin
    d_only = ~has_m & ~zero
    stored = int(first.sum() + 2 * gen.sum() + d_only.sum())
    return {"shift": shift, "kappa": kappa, "d": d, "d_diag": diag[1] - shift * diag[2],
            "pair": first, "gen": gen, "d_only": d_only, "stored": stored, "offset": o}


def _pairs(rows: NDArray[np.int64], cols: NDArray[np.int64], m: NDArray[np.float64],
           prop: NDArray[np.bool_], zero: NDArray[np.bool_], o: int, n: int
           ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Entries (o+2a, o+2b) that open a node pair with (o+2a+1, o+2b+1), and the twins.

    Both entries have D = kappa M and the same M, and the cross entries (o+2a, o+2b+1),
    (o+2a+1, o+2b) are absent or zero: the pair is ``M_ab`` times the 2 x 2 identity.
    """
    key = rows * n + cols  # ascending: the pattern is in CSR order with sorted columns
    first, twin = np.zeros(rows.size, dtype=bool), np.zeros(rows.size, dtype=bool)
    r, q = rows - o, cols - o
    i = np.flatnonzero(prop & (q >= 0) & (r % 2 == 0) & (q % 2 == 0) & (rows + 1 < n))
    if not i.size or not key.size:
        return first, twin

    def find(dr: int, dc: int) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        want = (rows[i] + dr) * n + cols[i] + dc
        pos = np.minimum(np.searchsorted(key, want), key.size - 1)
        return pos, key[pos] == want

    t, ok = find(1, 1)
    ok &= prop[t] & (np.abs(m[t] - m[i]) <= CANCEL_RTOL * np.abs(m[i]))
    for dr, dc in ((0, 1), (1, 0)):
        pos, hit = find(dr, dc)
        ok &= ~hit | zero[pos]
    first[i[ok]] = True
    twin[t[ok]] = True
    return first, twin


@_jit
def _load_run(op, w1, w2, out, advance, u, coef):  # type: ignore[no-untyped-def]
    """out = g = f + M w1 + D w2 for one run (``op``: :attr:`LoadOperator.arrays`), one pass.

    Row i takes its stored entries (i, j < i) as they are and, mirrored, adds them to the
    rows j already formed, so each row is final once passed (a node pair's rows once its
    second row is). With ``advance`` the pass first moves ``w1[i], w2[i]`` to the new time
    level from ``u[i]`` (Newmark; ``coef`` = a2, a3, a4, a5, c1, c2), which only rows
    j <= i have needed by then.
    """
    pp, pi, pm, gp, gi, gm, gd, dp, di, dv, md, dd, f, z, par = op
    kappa, o = par[0], int(par[1])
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
        zi = x1 + kappa * x2
        z[i] = zi
        acc = f[i] + md[i] * x1 + dd[i] * x2
        for p in range(gp[i], gp[i + 1]):
            j = gi[p]
            acc += gm[p] * w1[j] + gd[p] * w2[j]
            out[j] += gm[p] * x1 + gd[p] * x2
        for p in range(dp[i], dp[i + 1]):
            j = di[p]
            acc += dv[p] * w2[j]
            out[j] += dv[p] * x2
        out[i] = acc
        if i > o and (i - o) & 1:  # the second row of node a: its pairs with nodes b < a
            a = (i - o) >> 1
            z0 = z[i - 1]
            s0 = 0.0
            s1 = 0.0
            for p in range(pp[a], pp[a + 1]):
                b = o + 2 * pi[p]
                v = pm[p]
                s0 += v * z[b]
                s1 += v * z[b + 1]
                out[b] += v * z0
                out[b + 1] += v * zi
            out[i - 1] += s0
            out[i] += s1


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
def row_support(rows, rtol, idx, cnt):  # type: ignore[no-untyped-def]
    """Columns where each row (q, n) exceeds ``rtol`` of its largest: ``idx[j, :cnt[j]]``."""
    q, n = rows.shape
    for j in range(q):
        big = 0.0
        for c in range(n):
            big = max(big, abs(rows[j, c]))
        k = 0
        for c in range(n):
            if abs(rows[j, c]) > rtol * big:
                idx[j, k] = c
                k += 1
        cnt[j] = k


@_jit
def _hertz(dz, gm):  # type: ignore[no-untyped-def]
    d = max(dz, 0.0)
    return d * np.sqrt(d) * gm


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
def _gap_force(x, k, b, c, d):  # type: ignore[no-untyped-def]
    """A piece's max(k x + b, 0) + c x + d (solver.contact.StepLaw: k, b its slope and
    offset in the step, b = 0 and k its spring unless its dashpot acts; min(k x + b, 0) for
    a lifting pad's negative slope; c, d a lifted pad's dashpot, 0 otherwise)."""
    f = k * x + b
    return (f if f * k > 0.0 else 0.0) + c * x + d


@_jit
def _mixed_residual(x, F, gm, kl, bl, cl, dl, m, d0, g, P):  # type: ignore[no-untyped-def]
    """g = x + F P(x) - d0 (m Hertz contacts, then gap pieces of slope kl and offset bl,
    and linear parts cl, dl: _gap_force); max |g|."""
    M = x.size
    for i in range(M):
        P[i] = _hertz(x[i], gm) if i < m else _gap_force(x[i], kl[i - m], bl[i - m],
                                                          cl[i - m], dl[i - m])
    norm = 0.0
    for j in range(M):
        s = 0.0
        for i in range(M):
            if P[i] != 0.0:
                s += F[j, i] * P[i]
        g[j] = x[j] + s - d0[j]
        norm = max(norm, abs(g[j]))
    return norm


@_jit
def _newton_mixed(d0, F, gm, kfac, kl, bl, cl, dl, m, x, tol, max_iter, lam_min
                  ):  # type: ignore[no-untyped-def]
    """Solve x + F P(x) = d0 (wheels then gap pieces) from the guess in ``x``, in place.

    An unknown whose force has zero slope (open gap, wheel off the rail) has a unit
    column in the Jacobian: each iteration eliminates only the others' block and gives
    its step from theirs. Iterations, or -1 (singular) / -2 (no convergence).
    """
    M = x.size
    g, gt, trial, delta, P, D = (np.empty(M), np.empty(M), np.empty(M), np.empty(M),
                                 np.empty(M), np.empty(M))
    on = np.empty(M, dtype=np.int64)
    norm = _mixed_residual(x, F, gm, kl, bl, cl, dl, m, d0, g, P)
    for it in range(max_iter + 1):
        if norm <= tol:
            return it
        k = 0
        for i in range(M):
            if i < m:
                D[i] = np.sqrt(max(x[i], 0.0)) * kfac
            else:
                f = kl[i - m] * x[i] + bl[i - m]
                D[i] = (kl[i - m] if f * kl[i - m] > 0.0 else 0.0) + cl[i - m]
            if D[i] != 0.0:
                on[k] = i
                k += 1
        J = np.empty((k, k))
        rhs = np.empty(k)
        step = np.empty(k)
        for a in range(k):
            for b in range(k):
                J[a, b] = F[on[a], on[b]] * D[on[b]]
            J[a, a] += 1.0
            rhs[a] = -g[on[a]]
        if k and not _gauss_solve(J, rhs, step):
            return -1
        for j in range(M):
            s = 0.0
            for b in range(k):
                s += F[j, on[b]] * D[on[b]] * step[b]
            delta[j] = -g[j] - s
        for a in range(k):
            delta[on[a]] = step[a]
        lam = 1.0
        while True:
            for i in range(M):
                trial[i] = x[i] + lam * delta[i]
            norm_trial = _mixed_residual(trial, F, gm, kl, bl, cl, dl, m, d0, gt, P)
            if norm_trial < norm or lam < lam_min:
                break
            lam *= 0.5
        for i in range(M):
            x[i] = trial[i]
            g[i] = gt[i]
        norm = norm_trial
    return -2


@_jit
def _newton(d0, F, gm, kfac, dz, tol, max_iter, lam_min):  # type: ignore[no-untyped-def]
    """Solve dz + F P(dz) = d0 (wheels alone) from the guess in ``dz`` (in place);
    iterations, or -1 (singular Jacobian) / -2 (no convergence in ``max_iter``)."""
    none = np.empty(0)
    return _newton_mixed(d0, F, gm, kfac, none, none, none, none, dz.size, dz, tol, max_iter,
                         lam_min)


@_jit
def _gap_live(step, gaps, live):  # type: ignore[no-untyped-def]
    """Live gap pieces of this level into ``live``; their count (see GapContacts)."""
    glo, ghi, ehist, par = gaps[4], gaps[5], gaps[10], gaps[13]
    look, floor = par[0], par[1]
    R, q = ehist.shape[1], ehist.shape[2]
    nl = 0
    for j in range(q):
        on = glo[step] <= j < ghi[step]
        r = 0
        while not on and r < R:
            e0, e1, e2 = ehist[0, r, j], ehist[1, r, j], ehist[2, r, j]
            on = e0 > 0.0 or 3.0 * (e0 - e1) + e2 + look * abs(e0 - e1) + floor > 0.0
            r += 1
        if on:
            live[nl] = j
            nl += 1
    return nl


@_jit
def _gap_after(step, u, gaps, live, nl):  # type: ignore[no-untyped-def]
    """Every piece's compression of the new state: history, recording, counters."""
    gdofs, gcoef, gk, gopen, ehist, rec, stat = gaps[0], gaps[1], gaps[2], gaps[3], gaps[10], \
        gaps[11], gaps[12]
    R, q = ehist.shape[1], ehist.shape[2]
    is_live = np.zeros(q, dtype=np.bool_)
    for a in range(nl):
        is_live[live[a]] = True
    for r in range(R):
        ur = u[r]
        closed = 0
        for j in range(q):
            s = 0.0
            for k in range(gdofs.shape[1]):
                s += gcoef[j, k] * ur[gdofs[j, k]]
            e = s - gopen[r, j]
            ehist[2, r, j] = ehist[1, r, j]
            ehist[1, r, j] = ehist[0, r, j]
            ehist[0, r, j] = e
            if rec.shape[0]:
                rec[step, r, j] = e
            if gk[j] < 0.0 and e > stat[r, 4]:  # a pad lifted off (its elongation past it)
                stat[r, 4] = e
            if is_live[j]:
                closed += e > 0.0
            elif e > stat[r, 0]:
                stat[r, 0] = e
        stat[r, 1] = max(stat[r, 1], closed)
        stat[r, 2] = max(stat[r, 2], nl)


@_jit
def _gap_block(step, Fs, coeff, cdofs, gk, grows, Fgg, live, nl):  # type: ignore[no-untyped-def]
    """The (m + nl)^2 flexibility of the wheels and the live pieces, and their springs."""
    m = Fs.shape[0]
    M = m + nl
    Fm = np.empty((M, M))
    kl = np.empty(nl)
    for j in range(m):
        for i in range(m):
            Fm[j, i] = Fs[j, i]
    for a in range(nl):
        jg = live[a]
        kl[a] = gk[jg]
        for w in range(m):  # c_w K_eff^-1 g_j^T: the piece's column at the wheel's rail DOFs
            h = 0.0
            for k in range(4):
                h += coeff[step, w, k] * grows[jg, cdofs[step, w, k]]
            Fm[w, m + a] = h
            Fm[m + a, w] = h
        for b in range(nl):
            Fm[m + a, m + b] = Fgg[jg, live[b]]
    return Fm, kl


@_jit
def _late_closures(ur, gaps, live, nl, is_live, r):  # type: ignore[no-untyped-def]
    """Pieces outside the live set that closed in run r's state ``ur``: appended to
    ``live`` (and marked in ``is_live``); their count. The largest such compression and
    the run's re-solved steps go to the counters (stat[r, 0], stat[r, 3])."""
    gdofs, gcoef, gopen, stat = gaps[0], gaps[1], gaps[3], gaps[12]
    q = gopen.shape[1]
    added = 0
    for j in range(q):
        if is_live[j]:
            continue
        s = 0.0
        for k in range(gdofs.shape[1]):
            s += gcoef[j, k] * ur[gdofs[j, k]]
        e = s - gopen[r, j]
        if e > 0.0:
            stat[r, 0] = max(stat[r, 0], e)
            live[nl + added] = j
            is_live[j] = True
            added += 1
    if added:
        stat[r, 3] += 1.0
    return added



@_jit
def step_runs(step, u, w1, w2, out, const, coeff, cdofs, irr, rows, buf, nz_idx, nz_cnt,
              wheel_rows, wheel_index, wheel_col, lo, dz_rec, wheel_u_rec, newton, probes, pu,
              pa, peak_dofs, peak, field_dofs, fu, field_every, check_every, v_out,
              load, gaps):  # type: ignore[no-untyped-def]
    """One time level of R runs after the solve; returns a status code (0: it went through).

    u (R, n): on entry ``K_eff^-1 g`` of every run (g: the shifted load of
    :class:`LoadOperator`), on exit the new displacement.
    w1, w2 (R, n): Newmark's combinations, advanced in place; out (R, n): the next load.
    const: the values named by CONSTANTS, in that order. coeff, cdofs (n_t, m, 5) and
    irr (R, n_t, m): the contact forms. The coupler's rows of K_eff^-1 for contact i at
    this level: rail rows ``buf[b + k]`` (k < 4, ``b = rows[step, i]``, even) on the
    columns ``nz_idx[b // 2, :nz_cnt[b // 2]]``, and the wheels' block
    ``wheel_rows[wheel_index[step, i]]`` on the columns from ``lo`` on (``wheel_col``
    within it). dz_rec, wheel_u_rec (n_t, R, m), pu, pa (n_t, R, n_probe), peak (R, k),
    fu (n_field, R, k'): the recording, written at ``step`` (dz_rec's earlier levels give
    the predictor). v_out (R, n) gets the velocity unless it has no rows. ``load``:
    :attr:`LoadOperator.arrays`. ``gaps``: the gap contacts (GAP_FIELDS of
    :func:`solver.integrate.integrate_batch`, q = 0 without), solved with the wheels.
    After a non-zero status the arrays are partly updated: the caller raises.
    """
    a0, a1, coef = const[0], const[1], const[2:8].copy()  # coef: a2, a3, a4, a5, c1, c2
    gm, tol, runaway, lam_min, max_iter = const[8], const[9], const[10], const[11], \
        int(const[12])
    kfac = 1.5 * gm
    R, n = u.shape
    m = coeff.shape[1]
    shift = load[14][2]
    if shift != 0.0:  # K_eff^-1 g + shift w2: the solve of the full load (LoadOperator)
        for r in range(R):
            ur, w2r = u[r], w2[r]
            for k in range(n):
                ur[k] += shift * w2r[k]
    d0 = np.empty((R, m))
    dz = np.empty(m)
    scale = np.empty((m, 4))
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
    gdofs, gcoef, gk, gopen, grows, gnz_idx, gnz_cnt, Fgg, ehist, gc = (
        gaps[0], gaps[1], gaps[2], gaps[3], gaps[6], gaps[7], gaps[8], gaps[9], gaps[10],
        gaps[14])
    live = np.empty(gk.size, dtype=np.int64)
    nl = _gap_live(step, gaps, live) if gk.size and m else 0
    Fm, kl = _gap_block(step, Fs, coeff, cdofs, gk, grows, Fgg, live, nl)
    kr = np.empty(gk.size)  # each live piece's slope and offset in run r's step
    bl = np.empty(gk.size)
    cr = np.empty(gk.size)  # and a lifted pad's dashpot beside them (StepLaw)
    dl = np.empty(gk.size)
    xm = np.empty(m + gk.size)
    dm = np.empty(m + gk.size)
    gforce = np.empty(gk.size)
    is_live = np.zeros(gk.size, dtype=np.bool_)
    for a in range(nl):
        is_live[live[a]] = True
    u_free = np.empty(n if gk.size and m else 0)
    for r in range(R):
        ur, w2r = u[r], w2[r]
        for k in range(u_free.size):
            u_free[k] = ur[k]
        while True:  # again from the free state, with the late pieces live, after a late closure
            M = m + nl
            if m:
                for i in range(m):  # quadratic predictor in time
                    dz[i] = (3.0 * (dz_rec[max(step - 1, 0), r, i]
                                    - dz_rec[max(step - 2, 0), r, i])
                             + dz_rec[max(step - 3, 0), r, i])
                if nl:
                    for i in range(m):
                        xm[i] = dz[i]
                        dm[i] = d0[r, i]
                    for a in range(nl):
                        jg = live[a]
                        s = 0.0
                        h = 0.0
                        for k in range(gdofs.shape[1]):
                            s += gcoef[jg, k] * ur[gdofs[jg, k]]
                            h += gcoef[jg, k] * w2r[gdofs[jg, k]]
                        dm[m + a] = s - gopen[r, jg]
                        kr[a], bl[a], cr[a], dl[a] = kl[a], 0.0, 0.0, 0.0
                        held = ehist[0, r, jg] > 0.0  # closed (a pad: lifted) at the last level
                        # its dashpot, de/dt = a1 (e + o) - g w2 of the new level
                        # (gap_step_law): inside the max for a closed gap or a seated pad,
                        # beside it for a lifted pad
                        if held != (kl[a] < 0.0):
                            kr[a] += a1 * gc[jg]
                            bl[a] = gc[jg] * (a1 * gopen[r, jg] - h)
                        elif held:
                            cr[a] = a1 * gc[jg]
                            dl[a] = gc[jg] * (a1 * gopen[r, jg] - h)
                        xm[m + a] = (3.0 * (ehist[0, r, jg] - ehist[1, r, jg])
                                     + ehist[2, r, jg])
                    its = _newton_mixed(dm[:M], Fm, gm, kfac, kr[:nl], bl[:nl], cr[:nl], dl[:nl],
                                        m, xm[:M], tol,
                                        max_iter, lam_min)
                    for i in range(m):
                        dz[i] = xm[i]
                    for a in range(nl):
                        gforce[a] = _gap_force(xm[m + a], kr[a], bl[a], cr[a], dl[a])
                else:
                    its = _newton(d0[r], Fs, gm, kfac, dz, tol, max_iter, lam_min)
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
            for a in range(nl):  # the closed pieces: their columns of K_eff^-1
                p = gforce[a]
                if p != 0.0:
                    jg = live[a]
                    row, cols = grows[jg], gnz_idx[jg]
                    for q in range(gnz_cnt[jg]):
                        c = cols[q]
                        ur[c] -= p * row[c]
            if not u_free.size:
                break
            added = _late_closures(ur, gaps, live, nl, is_live, r)
            if not added:
                break
            nl += added
            Fm, kl = _gap_block(step, Fs, coeff, cdofs, gk, grows, Fgg, live, nl)
            for k in range(n):
                ur[k] = u_free[k]
        if check_every > 0 and step % check_every == 0:
            for k in range(n):
                if not abs(ur[k]) <= runaway:
                    bad = NONFINITE if (bad == NONFINITE or not np.isfinite(ur[k])) else RUNAWAY
    if bad:
        return bad
    if gk.size:
        _gap_after(step, u, gaps, live, nl)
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
