"""Newmark integration of structure + vehicle with moving Hertz contacts: factor once.

The structure and the vehicle are linear and time-invariant; they form one
block-diagonal system ``M a + C v + K u = f + f_contact(u)``. With Newmark
(``gamma``, ``beta``) each step solves ``K_eff u_{n+1} = r_n + f_contact``,
``K_eff = K + a0 M + a1 C`` (SPD, factorised ONCE per model and time step).

The only nonlinear, time-varying part is the m wheel-rail contacts. Contact i
has compression ``dz_i = c_i . u[dofs_i] - r_i`` and applies ``-c_i P_i`` (see
:mod:`solver.contact`). Per step (the low-rank coupling):

1. ``u* = K_eff^-1 r_n``: one triangular-solve pair (no contact forces);
2. ``dz = d0 - F P(dz)`` with ``d0 = c . u* - r`` and the m x m flexibility
   ``F_ij = c_i K_eff^-1 c_j^T``, read from precomputed columns of
   ``K_eff^-1`` at the rail and wheel DOFs; a few Newton iterations on m
   unknowns;
3. ``u_{n+1} = u* - sum_i P_i K_eff^-1 c_i^T``: a rank-m update.

The columns at rail DOFs are computed once each, in blocks of nodes, when the
train first reaches them, and kept in a ring buffer sized to the train, so
memory stays ``O(n * train length)`` for any model length.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver import kernels
from solver.contact import GAP_FLOOR_M, GAP_LOOKAHEAD_STEPS, ContactPath, GapContacts, hertz_force
from solver.coupling import (
    BLOCK_NODES,
    FLEX_CHUNK,
    GESV_RUNS,
    LINE_SEARCH_MIN,
    NEWTON_MAX_ITER,
    NEWTON_TOL_M,
    ROW_DROP_RTOL,
    ContactCoupler,
    GapCoupler,
    check_gap_resolution,
    contact_load,
    solve_contacts,
    solve_with_gaps,
)
from solver.errors import InvalidModelError
from solver.factor import Factor
from solver.recording import BatchRecorder, History, Recorder, Recording
from solver.system import (
    NEWMARK,
    RUNAWAY_M,
    LinearSystem,
    MovingForces,
    NewmarkScheme,
    check_state,
    divergence,
    initial_acceleration,
)

# The integrator's names as before the split into solver.system, .factor, .recording and
# .coupling: imported from here by the simulation, the batch and prefix runs, the benches.
__all__ = [
    "BLOCK_NODES", "CHECK_EVERY", "ENGINES", "FLEX_CHUNK", "GESV_RUNS", "LINE_SEARCH_MIN",
    "NEWMARK", "NEWTON_MAX_ITER", "NEWTON_TOL_M", "PER_COLUMN_RUNS", "ROW_DROP_RTOL",
    "RUNAWAY_M", "BatchRecorder", "Factor", "History", "LinearSystem", "MovingForces",
    "NewmarkCombos", "NewmarkScheme", "Recorder", "Recording", "RunInput", "StepBase",
    "check_state", "contact_load", "initial_acceleration", "integrate_batch", "integrate_fast",
]

CHECK_EVERY = 100  # steps between divergence checks of the whole state
# Batches of up to this many runs keep their state column-major and form the effective loads
# one column at a time: scipy's block product (csr_matvecs) is slow for few columns, and the
# column-major state needs no layout change around the solve. Default model (8352 DOFs),
# best of 10 interleaved, load product + solve (+ copy into the C-ordered state), ms:
# 2 runs 0.76-0.89 column-major vs 0.89-1.12 C-ordered; 3 runs a tie; 4 runs 1.47-1.55 vs
# 1.35-1.41. Product alone: 2 columns 0.31 one at a time vs 0.39 as a block, 4: 0.61 vs 0.44.
PER_COLUMN_RUNS = 2
ENGINES = ("auto", "compiled", "numpy")


@dataclass(frozen=True, slots=True)
class RunInput:
    """Everything a run needs besides the integrator: system, loads, start state, time grid."""

    system: LinearSystem
    dt_s: float
    n_steps: int
    u0: NDArray[np.float64]
    v0: NDArray[np.float64]
    a0: NDArray[np.float64] | None = None
    contacts: ContactPath | None = None
    forces: MovingForces | None = None
    rail_dofs: NDArray[np.int64] | None = None  # (n_nodes, 2) rail DOFs, needed with contacts
    recording: Recording = field(default_factory=Recording)
    scheme: NewmarkScheme = NEWMARK["average_acceleration"]
    first_step: int = 0  # time level of the whole passage this run starts at (a restart's
    # level 0): errors name the passage's step and time
    gaps: GapContacts | None = None  # separated interlayer pieces (touch-down), with contacts

    def start(self) -> tuple[NDArray, NDArray, NDArray, NDArray | None]:
        """u0, v0, a0 and the initial compressions (None without contacts)."""
        n = self.system.n_dof
        dz = self.contacts.compression(0, self.u0) if self.contacts is not None else None
        if self.a0 is not None:
            return self.u0.copy(), self.v0.copy(), self.a0.copy(), dz
        f = contact_load(self.contacts, 0, dz, n) if self.contacts is not None else np.zeros(n)
        if self.gaps is not None:
            gap = self.gaps
            np.add.at(f, gap.dofs, -gap.coeff * gap.force(gap.compression(self.u0),
                                                          gap.rate(self.v0))[:, None])
        if self.forces is not None:
            self.forces.add_to(0, f)
        return self.u0.copy(), self.v0.copy(), initial_acceleration(self.system, self.u0,
                                                                    self.v0, f), dz


class StepBase:
    """Newmark bookkeeping of the reference integrator, one run in u, v, a (the fast path
    keeps :class:`NewmarkCombos` instead).

    The effective load ``f + M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a)``
    is one sparse product of ``[M C]`` with a stacked work array allocated once.
    """

    def __init__(self, run: RunInput) -> None:
        self.run = run
        self.a = run.scheme.coefficients(run.dt_s)
        self.n, self.f = run.system.n_dof, run.system.f_N
        self.MC = sp.csr_array(sp.hstack([run.system.M, run.system.C], format="csr"))
        self.work = np.zeros(2 * self.n)
        self.tmp = np.zeros(self.n)
        self.tmp2 = np.zeros(self.n)

    def rhs(self, u: NDArray, v: NDArray, acc: NDArray, step: int) -> NDArray:
        """Effective load (n,), the run's moving forces included."""
        a, n, w, tmp = self.a, self.n, self.work, self.tmp
        for k, (cu, cv, ca) in enumerate(((a[0], a[2], a[3]), (a[1], a[4], a[5]))):
            part = w[k * n:(k + 1) * n]
            np.multiply(u, cu, out=part)
            part += np.multiply(v, cv, out=tmp)
            if ca != 0.0:  # a5 = 0 for average acceleration
                part += np.multiply(acc, ca, out=tmp)
        r = self.MC @ w
        r += self.f
        if self.run.forces is not None:
            self.run.forces.add_to(step, r)
        return r

    def advance(self, u_new: NDArray, u: NDArray, v: NDArray, acc: NDArray) -> None:
        """Velocity and acceleration at the new time level, written into ``v`` and ``acc``."""
        a, new, tmp = self.a, self.tmp2, self.tmp
        np.subtract(u_new, u, out=new)
        new *= a[0]
        new -= np.multiply(v, a[2], out=tmp)
        new -= np.multiply(acc, a[3], out=tmp)
        v += np.multiply(acc, a[6], out=tmp)
        v += np.multiply(new, a[7], out=tmp)
        acc[...] = new

    def update(self, u_new: NDArray, u: NDArray, v: NDArray, acc: NDArray
               ) -> tuple[NDArray, NDArray]:
        """Velocity and acceleration at the new time level (new arrays; inputs untouched)."""
        v_new, acc_new = v.copy(), acc.copy()
        self.advance(u_new, u, v_new, acc_new)
        return v_new, acc_new


def _check_batch(runs: list[RunInput]) -> None:
    """Runs stepped together must share the system, time grid, scheme and contact geometry."""
    first = runs[0]
    if first.contacts is not None and first.contacts.dofs.shape[0] != first.n_steps + 1:
        raise InvalidModelError(f"the contact path has {first.contacts.dofs.shape[0]} time "
                                f"levels for {first.n_steps} steps (steps + 1 needed)")
    for run in runs[1:]:
        same = (run.system is first.system and run.dt_s == first.dt_s
                and run.n_steps == first.n_steps and run.scheme == first.scheme
                and (run.contacts is None) == (first.contacts is None))
        if same and first.contacts is not None:
            same = (np.array_equal(run.contacts.dofs, first.contacts.dofs)
                    and np.array_equal(run.contacts.coeff, first.contacts.coeff)
                    and run.contacts.hertz_G == first.contacts.hertz_G)
        if same and (run.gaps is None) != (first.gaps is None):
            same = False
        if same and first.gaps is not None:
            same = run.gaps.same_geometry(first.gaps)
        if not same:
            raise InvalidModelError("runs stepped together must share the system, dt, steps, "
                                    "scheme and contact geometry (group them first)")
    if first.gaps is not None and first.contacts is None:
        raise InvalidModelError("gap contacts need the wheel contacts (their live window)")


class NewmarkCombos:
    """Newmark state of R runs as ``u`` and the two combinations the next load needs.

    With ``w1 = a0 u + a2 v + a3 a`` and ``w2 = a1 u + a4 v + a5 a`` the effective
    load is ``f + M w1 + C w2`` (one sparse product of ``[M C f]`` with the stacked
    ``[w1; w2; 1]``), and Newmark's own updates give, with the new displacement u',

        a' = a0 u' - w1,   v' = a1 u' - w2,
        w1' = (a0 + a2 a1 + a3 a0) u' - a2 w2 - a3 w1,
        w2' = (a1 + a4 a1 + a5 a0) u' - a4 w2 - a5 w1,

    so a step updates two arrays in place instead of rebuilding w from u, v and a
    and then updating v and a (same equations, fewer passes over memory).

    Layout (``order``): batches of more than PER_COLUMN_RUNS runs keep (n, R) arrays
    C-ordered, so one sparse product runs over the runs of each row at once; smaller
    batches keep them column-major, the layout the factor's solve returns, and form
    the load one column at a time into a block allocated once.
    """

    def __init__(self, run: RunInput, n_runs: int) -> None:
        self.a = run.scheme.coefficients(run.dt_s)
        a, n, sys = self.a, run.system.n_dof, run.system
        self.n, self.n_runs = n, n_runs
        self.order: Literal["C", "F"] = "F" if n_runs <= PER_COLUMN_RUNS else "C"
        self.MCf = sp.csr_array(sp.hstack([sys.M, sys.C, sp.csr_array(sys.f_N[:, None])],
                                          format="csr"))
        self.w = np.zeros((2 * n + 1, n_runs), order=self.order)  # [w1; w2; 1]
        self.w[2 * n] = 1.0
        self.w1, self.w2 = self.w[:n], self.w[n:2 * n]
        self.c1, self.c2 = self.update_coefficients(a)
        self.tmp = np.zeros((n, n_runs), order=self.order)
        self.tmp2 = np.zeros((n, n_runs), order=self.order)
        self.r = np.zeros((n, n_runs), order="F") if n_runs > 1 and self.order == "F" else None

    @staticmethod
    def update_coefficients(a: NDArray[np.float64]) -> tuple[float, float]:
        """c1, c2 of ``w1' = c1 u' - a2 w2 - a3 w1`` and ``w2' = c2 u' - a4 w2 - a5 w1``."""
        return float(a[0] + a[2] * a[1] + a[3] * a[0]), float(a[1] + a[4] * a[1] + a[5] * a[0])

    @staticmethod
    def combinations(a: NDArray[np.float64], u: NDArray, v: NDArray,
                     acc: NDArray) -> tuple[NDArray, NDArray]:
        """w1 = a0 u + a2 v + a3 a and w2 = a1 u + a4 v + a5 a."""
        return a[0] * u + a[2] * v + a[3] * acc, a[1] * u + a[4] * v + a[5] * acc

    def load(self, u: NDArray, v: NDArray, acc: NDArray) -> None:
        """Start from displacement, velocity and acceleration (n, R)."""
        self.w1[...], self.w2[...] = self.combinations(self.a, u, v, acc)

    def rhs(self) -> NDArray:
        """Effective load ``f + M w1 + C w2``, (n, R) in ``order``.

        A C-ordered block (or one column) is a new array; column-major loads are
        written into one block reused every step.
        """
        if self.r is None:
            return self.MCf @ self.w
        for j in range(self.n_runs):
            self.r[:, j] = self.MCf @ self.w[:, j]
        return self.r

    def acceleration(self, u_new: NDArray, dofs: NDArray) -> NDArray:
        """a' at ``dofs`` for the new displacement, (k, R)."""
        return self.a[0] * u_new[dofs] - self.w1[dofs]

    def velocity(self, u_new: NDArray) -> NDArray:
        """v' everywhere for the new displacement, (n, R)."""
        return self.a[1] * u_new - self.w2

    def advance(self, u_new: NDArray) -> None:
        """w1, w2 of the new time level, in place."""
        a, tmp, tmp2, w1, w2 = self.a, self.tmp, self.tmp2, self.w1, self.w2
        np.multiply(w2, a[2], out=tmp)  # a2 w2 (old w2, needed by w1')
        w2 *= -a[4]
        if a[5] != 0.0:  # a5 = 0 for average acceleration
            w2 -= np.multiply(w1, a[5], out=tmp2)
        w2 += np.multiply(u_new, self.c2, out=tmp2)
        w1 *= -a[3]
        w1 -= tmp
        np.multiply(u_new, self.c1, out=tmp)
        w1 += tmp


def _recorders(runs: list[RunInput], progress: Callable[[float], None] | None
               ) -> list[BatchRecorder]:
    """One recorder per set of runs with the same :class:`Recording` (usually one)."""
    def key(r: Recording) -> tuple:
        return (r.probe_dofs.tobytes(), r.field_dofs.tobytes(), r.field_every,
                r.peak_dofs.tobytes(), r.gaps)
    sets: dict[tuple, list[int]] = {}
    for j, run in enumerate(runs):
        sets.setdefault(key(run.recording), []).append(j)
    first = runs[0]
    out = []
    for k, cols in enumerate(sets.values()):
        columns = None if len(sets) == 1 else np.array(cols)
        own = None if first.contacts is None else [runs[j].contacts.irregularity_m for j in cols]
        out.append(BatchRecorder(first.n_steps, first.dt_s, first.contacts,
                                 runs[cols[0]].recording, progress if k == 0 else None,
                                 len(cols), columns, own,
                                 first.gaps.n if first.gaps is not None else 0))
    return out

def integrate_batch(runs: list[RunInput], progress: Callable[[float], None] | None = None,
                    factor: Factor | None = None, method: str = "auto",
                    engine: str = "auto") -> list[History]:
    """Fixed-factor Newmark of R runs stepped together with one factor of K_eff.

    Parameters
    ----------
    runs : R runs sharing one :class:`LinearSystem` object, ``dt_s``, ``n_steps``,
        scheme and contact geometry (contact DOFs and shape-function weights: the same
        vehicle, speed and start). Start states, irregularities (``contacts.irregularity_m``),
        moving forces and recordings may differ per run.
    progress : fraction done, reported through the first run's recorder.
    factor : a factor of K_eff to reuse; ``method`` chooses one otherwise.
    engine : ``compiled`` does all of a step but the solve in one numba call
        (:mod:`solver.kernels`); ``numpy`` with numpy and scipy calls; ``auto`` takes the
        compiled one when numba is installed, M and C are symmetric and the runs share
        one recording (counters["engine"] says which ran).

    Returns
    -------
    One :class:`History` per run, in order. Per step: the block of effective loads,
    one solve with the (n, R) block, each run's own contact Newton with the shared
    flexibility F (m, m), and the rank-m update ``U -= Z P^T`` with Z (n, m) the
    influence columns. The numpy engine forms the loads with :class:`NewmarkCombos`
    (one sparse product, or one a column for batches of up to PER_COLUMN_RUNS runs) and
    vectorises the contact work over wheels and runs.
    """
    if engine not in ENGINES:
        raise InvalidModelError(f"unknown engine {engine!r}; one of {', '.join(ENGINES)}")
    if not runs:
        return []
    _check_batch(runs)
    first = runs[0]
    K_eff = first.system.effective_stiffness(first.scheme, first.dt_s)
    if factor is None:
        factor = Factor(K_eff, method)
    recs = _recorders(runs, progress)
    coupler = None
    if first.contacts is not None:
        if first.rail_dofs is None:
            raise InvalidModelError("rail_dofs are needed to couple contacts")
        coupler = ContactCoupler(factor, first.system.n_dof, first.rail_dofs, first.contacts)
    gapc = None
    if first.gaps is not None and first.contacts is not None:
        gapc = GapCoupler(factor, first.system.n_dof, first.gaps, first.contacts)
    op = None
    if engine != "numpy" and kernels.AVAILABLE and len(recs) == 1 and (
            coupler is None or isinstance(coupler.support, slice)):
        op = kernels.LoadOperator.build(first.system.M, first.system.C, first.system.f_N, K_eff)
    if engine == "compiled" and op is None:
        raise InvalidModelError("the compiled engine needs numba, symmetric M and C, one "
                                "recording for all runs and the vehicle's DOFs in one block")
    if op is not None:
        if coupler is not None:
            coupler.track_support()
        if gapc is not None:
            gapc.track_support()
        return _integrate_compiled(runs, factor, recs[0], coupler, op, gapc)
    return _integrate_numpy(runs, factor, recs, coupler, gapc)


def _gap_arrays(runs: list[RunInput], gapc: GapCoupler | None, u: NDArray, n_t: int,
                rec: BatchRecorder) -> tuple[NDArray, ...]:
    """The gap contacts as :func:`solver.kernels.step_runs` takes them (q = 0 without):
    rows (dofs, coeff), stiffness, openings (R, q), window levels lo, hi (n_t,), columns of
    K_eff^-1 (q, n) with their support, Fgg, the last three levels' compressions (3, R, q),
    the recording (n_rec, R, q), the counters (R, 5), (lookahead, floor) and the dashpots
    (q,)."""
    R = len(runs)
    par = np.array([GAP_LOOKAHEAD_STEPS, GAP_FLOOR_M])
    stat = np.zeros((R, 5))
    if gapc is None:
        index = np.zeros((0, 1), dtype=np.uint16 if u.shape[0] < 2**16 else np.int64)
        return (np.zeros((0, 1), dtype=np.int64), np.zeros((0, 1)), np.zeros(0),
                np.zeros((R, 0)), np.zeros(n_t, dtype=np.int64), np.zeros(n_t, dtype=np.int64),
                np.zeros((0, 1)), index, np.zeros(0, dtype=np.int64), np.zeros((0, 0)),
                np.zeros((3, R, 0)), np.zeros((0, R, 0)), stat, par, np.zeros(0))
    g = gapc.gaps
    opening = np.ascontiguousarray(np.stack([r.gaps.opening_m for r in runs]))
    e = gapc.compressions(u, opening)
    rec.store_gaps(0, e)
    return (g.dofs, g.coeff, g.k_N_m, opening, gapc.lo, gapc.hi, gapc.rows, gapc.nz_idx,
            gapc.nz_cnt, np.ascontiguousarray(gapc.Fgg), np.ascontiguousarray(np.stack([e] * 3)),
            rec.gap, stat, par, np.ascontiguousarray(g.damping))


def _integrate_compiled(runs: list[RunInput], factor: Factor, rec: BatchRecorder,
                        coupler: ContactCoupler | None, op: kernels.LoadOperator,
                        gapc: GapCoupler | None = None) -> list[History]:
    """:func:`integrate_batch` with one compiled call a step besides the solve."""
    first, R = runs[0], len(runs)
    n, path, steps, s0 = first.system.n_dof, first.contacts, first.n_steps, first.first_step
    a = first.scheme.coefficients(first.dt_s)
    starts = [r.start() for r in runs]
    u, v, acc = (np.stack([s[k] for s in starts], axis=1) for k in range(3))
    dz = np.stack([s[3] for s in starts]) if path is not None else None
    rec.store(0, u, acc[rec.rec.probe_dofs], dz)
    gaps = _gap_arrays(runs, gapc, u, steps + 1, rec)
    w1, w2 = (np.ascontiguousarray(w.T) for w in NewmarkCombos.combinations(a, u, v, acc))
    r = op.apply(w1, w2, np.zeros((R, n)))  # state and loads (R, n): one run a row
    u, v_final = np.ascontiguousarray(u.T), np.ascontiguousarray(v.T)  # v' at the last step
    G = path.hertz_G if path is not None else 1.0
    c1, c2 = NewmarkCombos.update_coefficients(a)
    named = {"a0": a[0], "a1": a[1], "a2": a[2], "a3": a[3], "a4": a[4], "a5": a[5],
             "c1": c1, "c2": c2, "hertz": G**-1.5, "newton_tol": NEWTON_TOL_M,
             "runaway": RUNAWAY_M, "line_search_min": LINE_SEARCH_MIN,
             "newton_max_iter": NEWTON_MAX_ITER}
    const = np.array([named[k] for k in kernels.CONSTANTS], dtype=float)
    n_t = steps + 1
    if path is not None and coupler is not None:
        coeff, cdofs = path.coeff, path.dofs
        irregularity = np.stack([run.contacts.irregularity_m for run in runs])  # (R, n_t, m)
        rows, buf, wheel_rows = coupler.row0, coupler.buf, coupler.wheel_rows
        wheel_index, wheel_col = coupler.wheel_index, coupler.wheel_col
        nz_idx, nz_cnt = coupler.nz_idx, coupler.nz_cnt
        lo = int(coupler.support.start)  # type: ignore[attr-defined]  # a slice here
    else:
        coeff, cdofs = np.zeros((n_t, 0, 5)), np.zeros((n_t, 0, 5), dtype=np.int64)
        irregularity = np.zeros((R, n_t, 0))
        rows = wheel_index = wheel_col = np.zeros((n_t, 0), dtype=np.int64)
        buf, wheel_rows, lo = np.zeros((1, 1)), np.zeros((1, 0)), 0
        nz_idx, nz_cnt = np.zeros((1, 1), dtype=np.uint16), np.zeros(1, dtype=np.int64)
    load = op.arrays
    spec = rec.rec
    newton = np.zeros(R, dtype=np.int64)
    no_v = np.zeros((0, n))
    forces = [run.forces for run in runs]
    moving = any(f is not None for f in forces)
    clock, solve_s, solve, step_runs = time.perf_counter, 0.0, factor.solve, kernels.step_runs
    fixed = (const, coeff, cdofs, irregularity, rows, buf, nz_idx, nz_cnt, wheel_rows, wheel_index,
             wheel_col, lo, rec.dz, rec.wheel_u, newton, spec.probe_dofs, rec.pu, rec.pa,
             spec.peak_dofs, rec.peak, spec.field_dofs, rec.fu, rec.every_field, CHECK_EVERY)
    ready = 0 if coupler is not None else steps + 1  # rail rows resident below this level
    for step in range(1, steps + 1):
        if moving:
            for j, f in enumerate(forces):
                if f is not None:
                    f.add_to(step, r[j])
        t0 = clock()
        u = solve(r[0])[None, :] if R == 1 else solve(r.T).T  # (R, n) C order
        solve_s += clock() - t0
        if step >= ready and coupler is not None:  # the rail rows the next levels need
            ready = coupler.resident(step)
        status = step_runs(step, u, w1, w2, r, *fixed, v_final if step == steps else no_v, load,
                           gaps)
        if status:
            raise divergence(int(status), (s0 + step) * first.dt_s, s0 + step)
        if gapc is not None and gapc.unresolved.size:
            check_gap_resolution(gapc, gaps[10][0], (s0 + step) * first.dt_s, s0 + step)
        if rec.progress is not None and (step % rec.every == 0 or step == steps):
            rec.progress(step / steps)
    check_state(u, (s0 + steps) * first.dt_s, s0 + steps)
    counters = {"steps": steps, "solves": steps, "factorizations": 1,
                "column_solves": (coupler.column_solves if coupler else 0)
                + (gapc.column_solves if gapc else 0), "dofs": n,
                "factorization": factor.method, "solve_s": solve_s, "batch": R,
                "engine": "compiled"}
    # a' = a0 u' - w1 before the last update, here from the updated combinations
    # w1 = a0 u' + a2 v' + a3 a' (a3 = 1/(2 beta) - 1, non-zero for beta < 1/2) or w2
    a_final = ((w1 - a[0] * u - a[2] * v_final) / a[3] if a[3] != 0.0
               else (w2 - a[1] * u - a[4] * v_final) / a[5])
    return [rec.history(j, u[j].copy(), v_final[j].copy(), a_final[j].copy(),
                        {**counters, "newton_iterations": int(newton[j]),
                         **_gap_counters(gapc, gaps[12][j])}) for j in range(R)]


def _gap_counters(gapc: GapCoupler | None, stats: NDArray[np.float64]) -> dict[str, float]:
    """Counters of the gap contacts of one run (stats: outside max, closed max, live max,
    steps solved again, a seated pad's largest lift-off)."""
    if gapc is None:
        return {}
    out = {"gap_contacts": gapc.gaps.n, "gap_outside_max_m": float(stats[0]),
           "gap_closed_max": int(stats[1]), "gap_rank_max": int(stats[2]),
           "gap_resolved_steps": int(stats[3])}
    if np.any(gapc.gaps.k_N_m < 0.0):  # solver.fastener_law "clamped"
        out["pad_lift_max_m"] = float(stats[4])
    return out


def _integrate_numpy(runs: list[RunInput], factor: Factor, recs: list[BatchRecorder],
                     coupler: ContactCoupler | None,
                     gapc: GapCoupler | None = None) -> list[History]:
    """:func:`integrate_batch` with numpy and scipy calls (any recordings, any M and C)."""
    first, R = runs[0], len(runs)
    n, path, steps, s0 = first.system.n_dof, first.contacts, first.n_steps, first.first_step
    combos = NewmarkCombos(first, R)
    probes = np.unique(np.concatenate([r.recording.probe_dofs for r in runs]))
    starts = [r.start() for r in runs]
    u, v, acc = (np.stack([s[k] for s in starts], axis=1) for k in range(3))
    combos.load(u, v, acc)
    dz = np.stack([s[3] for s in starts]) if path is not None else None
    rows = [np.searchsorted(probes, rec.rec.probe_dofs) for rec in recs]
    for rec in recs:
        rec.store(0, u, acc[rec.rec.probe_dofs], dz)
    newton, clock, solve_s = np.zeros(R, dtype=np.int64), time.perf_counter, 0.0
    if coupler is not None and path is not None:
        irregularity = np.stack([r.contacts.irregularity_m for r in runs])  # (R, n_t, m)
        dz_1 = dz_2 = dz  # compressions one and two steps back
        Z = np.zeros((n, path.n_contacts), order="F")
    stats = np.zeros((R, 5))  # gap contacts: largest compression outside the live set,
    # most closed at once, most live at once, steps solved again for a late closure
    if gapc is not None:
        opening = np.stack([r.gaps.opening_m for r in runs])  # (R, q)
        e = gapc.compressions(u, opening)
        e_1 = e_2 = e
        lifting = gapc.gaps.k_N_m < 0.0  # the pads (a lift-off: their elongation past it)
        for rec in recs:
            rec.store_gaps(0, e)
    forces = [r.forces for r in runs]
    moving = any(f is not None for f in forces)
    u_rows = np.zeros((n, R)) if combos.order == "C" and R > 1 else None
    v_final, a_final = v, acc
    for step in range(1, steps + 1):
        t = (s0 + step) * first.dt_s
        rhs = combos.rhs()
        if moving:
            for j, f in enumerate(forces):
                if f is not None:
                    f.add_to(step, rhs[:, j])
        t0 = clock()
        u = factor.solve(rhs).reshape(n, R)  # column-major
        if u_rows is not None:  # the block layout: into the C-ordered state array
            np.copyto(u_rows, u)
            u = u_rows
        solve_s += clock() - t0
        if coupler is not None and path is not None:
            d0 = np.einsum("ik,ikr->ri", path.coeff[step], u[path.dofs[step]])
            d0 -= irregularity[:, step]
            check_state(d0, t, s0 + step)
            guess = 3.0 * (dz - dz_1) + dz_2  # quadratic predictor in time
            dz_2, dz_1 = dz_1, dz
            live = gapc.live(step, e, e_1, e_2) if gapc is not None else np.zeros(0, np.int64)
            u_free = np.copy(u, order="K") if gapc is not None else u
            while True:
                if live.size:
                    dz, p_gap, its = solve_with_gaps(
                        gapc, path, step, coupler.flexibility(step), u, d0, guess,
                        3.0 * (e - e_1) + e_2, opening, live, t, s0 + step, e, combos.w2,
                        float(combos.a[1]))
                else:
                    dz, its = solve_contacts(d0, coupler.flexibility(step), path.hertz_G,
                                             guess, t, s0 + step)
                newton += its
                force = hertz_force(dz, path.hertz_G)  # (R, m)
                coupler.subtract(step, force, u, Z)
                if live.size:
                    u -= gapc.rows[live].T @ p_gap.T
                if gapc is None:
                    break
                e_new = gapc.compressions(u, opening)
                outside = np.delete(e_new, live, axis=1)
                np.maximum(stats[:, 0], outside.max(axis=1, initial=0.0), out=stats[:, 0])
                late = np.setdiff1d(np.flatnonzero((e_new > 0.0).any(axis=0)), live)
                if not late.size:  # no piece outside the live set closed: the full solution
                    break
                stats[:, 3] += (outside > 0.0).any(axis=1)  # a late closure: the step again,
                # those pieces live
                live = np.union1d(live, late)
                u = np.copy(u_free, order="K")
            if gapc is not None:
                check_gap_resolution(gapc, e_new, t, s0 + step)
                e_2, e_1, e = e_1, e, e_new
                np.maximum(stats[:, 1], (e[:, live] > 0).sum(axis=1), out=stats[:, 1])
                np.maximum(stats[:, 2], live.size, out=stats[:, 2])
                np.maximum(stats[:, 4], e[:, lifting].max(axis=1, initial=0.0), out=stats[:, 4])
                for rec in recs:
                    rec.store_gaps(step, e)
        if step % CHECK_EVERY == 0:
            check_state(u, t, s0 + step)
        a_probe = combos.acceleration(u, probes)
        if step == steps:
            v_final = combos.velocity(u)
            a_final = combos.a[0] * u - combos.w1
        combos.advance(u)
        for rec, r in zip(recs, rows, strict=True):
            rec.store(step, u, a_probe[r], dz)
    check_state(u, (s0 + steps) * first.dt_s, s0 + steps)
    counters = {"steps": steps, "solves": steps, "factorizations": 1,
                "column_solves": (coupler.column_solves if coupler else 0)
                + (gapc.column_solves if gapc else 0), "dofs": n,
                "factorization": factor.method, "solve_s": solve_s, "batch": R,
                "engine": "numpy"}
    out: list[History | None] = [None] * R
    for rec in recs:
        cols = range(R) if rec.columns is None else rec.columns
        for k, j in enumerate(cols):
            out[j] = rec.history(k, u[:, j].copy(), v_final[:, j].copy(), a_final[:, j].copy(),
                                 {**counters, "newton_iterations": int(newton[j]),
                                  **_gap_counters(gapc, stats[j])})
    return [h for h in out if h is not None]


def integrate_fast(run: RunInput, progress: Callable[[float], None] | None = None,
                   factor: Factor | None = None, method: str = "auto",
                   engine: str = "auto") -> History:
    """Fixed-factor Newmark with low-rank Newton coupling of the wheel-rail contacts.

    ``factor`` may be passed in to reuse one factorisation of K_eff over runs
    that share the model and the time step; a batch of one of :func:`integrate_batch`.
    """
    return integrate_batch([run], progress, factor, method, engine)[0]
