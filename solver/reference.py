"""Reference integrator: assemble the fully coupled matrix and re-factorise every iteration.

The straightforward method the seed's time-varying coupling matrices suggest
(seed eq. 12-18): at every Newton iteration of every step, the Hertz contacts
are linearised at the current state, their stiffness ``k_H c^T c`` is placed
into the global effective matrix through the Hermite weights of the rail
element under each wheel, and the whole system is factorised and solved.

It solves exactly the same discrete equations as
:func:`solver.integrate.integrate_fast` and exists only to prove the fast
path right and to measure its speed-up. Do not use it for production runs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from solver.contact import ContactPath, GapContacts, hertz_force, hertz_stiffness
from solver.errors import ConvergenceError, SingularSystemError
from solver.integrate import (
    NEWTON_MAX_ITER,
    NEWTON_TOL_M,
    History,
    Recorder,
    RunInput,
    StepBase,
    check_state,
)


def _outer(d: NDArray[np.int64], c: NDArray[np.float64], k: NDArray[np.float64],
           n: int) -> sp.coo_array:
    """sum_i k_i c_i^T c_i of rows c (q, w) at DOFs d (q, w), (n, n)."""
    w = d.shape[1]
    rows = np.repeat(d, w, axis=1).ravel()
    cols = np.tile(d, (1, w)).ravel()
    vals = (k[:, None, None] * c[:, :, None] * c[:, None, :]).ravel()
    return sp.coo_array((vals, (rows, cols)), shape=(n, n))


def _coupled_matrix(K_eff: sp.csr_array, path: ContactPath, step: int,
                    k_hertz: NDArray[np.float64], gaps: GapContacts | None = None,
                    k_gap: NDArray[np.float64] | None = None) -> sp.csc_matrix:
    """K_eff + sum_i k_H,i c_i^T c_i at the contact DOFs of this time level, plus the
    closed gap pieces' k_j g_j^T g_j."""
    n = K_eff.shape[0]
    A = K_eff + _outer(path.dofs[step], path.coeff[step], k_hertz, n)
    if gaps is not None and k_gap is not None:
        A = A + _outer(gaps.dofs, gaps.coeff, k_gap, n)
    return sp.csc_matrix(A)


def _factor_solve(A: sp.csc_matrix, b: NDArray[np.float64]) -> NDArray[np.float64]:
    try:
        return spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True}).solve(b)
    except RuntimeError as err:
        raise SingularSystemError(f"coupled matrix not factorisable: {err}") from err


def _newton_step(K_eff: sp.csr_array, r: NDArray, u: NDArray, path: ContactPath, step: int,
                 t: float, gaps: GapContacts | None = None, w2: NDArray | None = None,
                 a1: float = 0.0) -> tuple[NDArray, NDArray, int]:
    """Solve K_eff u + c^T P(c u - r_irr) + g^T P_gap(u) = r by Newton, re-factorising each
    iteration; every gap piece takes part at every level (no window). u is the last
    level's state; a piece closed there carries max(k e + c de/dt, 0) with Newmark's rate
    of the new level, de/dt = g (a1 u' - w2) (w2 = a1 u + a4 v + a5 a of the last level),
    one open there its spring alone; a lifting pad the other way round
    (GapContacts.step_law)."""
    if gaps is not None:
        g_w2 = gaps.rate(w2) if w2 is not None else np.zeros(gaps.n)
        law = gaps.step_law(a1, gaps.opening_m, gaps.compression(u), g_w2)
    for it in range(1, NEWTON_MAX_ITER + 1):
        dz = path.compression(step, u)
        check_state(dz, t, step)
        force = hertz_force(dz, path.hertz_G)
        residual = K_eff @ u - r
        np.add.at(residual, path.dofs[step], path.coeff[step] * force[:, None])
        k_gap = None
        if gaps is not None:
            p_gap, k_gap = gaps.law(gaps.compression(u), law)
            np.add.at(residual, gaps.dofs, gaps.coeff * p_gap[:, None])
        J = _coupled_matrix(K_eff, path, step, hertz_stiffness(dz, path.hertz_G), gaps, k_gap)
        du = _factor_solve(J, -residual)
        u = u + du
        change = np.einsum("ij,ij->i", path.coeff[step], du[path.dofs[step]])
        if gaps is not None:
            change = np.concatenate([change, np.einsum("ij,ij->i", gaps.coeff, du[gaps.dofs])])
        if np.max(np.abs(change)) <= NEWTON_TOL_M:
            return u, path.compression(step, u), it
    raise ConvergenceError(f"coupled Newton did not converge at t = {t:.6f} s (step {step})")


def integrate_reference(run: RunInput, progress: Callable[[float], None] | None = None) -> History:
    """Newmark on the fully coupled system, re-assembled and re-factorised every iteration."""
    stepper = StepBase(run)
    K_eff = run.system.effective_stiffness(run.scheme, run.dt_s)
    path = run.contacts
    rec = Recorder(run.n_steps, run.dt_s, path, run.recording, progress,
                   run.gaps.n if run.gaps is not None else 0)
    u, v, acc, dz = run.start()
    rec.store(0, u, acc, dz)
    if run.gaps is not None:
        rec.store_gaps(0, run.gaps.compression(u)[None, :])
    newton = factorizations = 0
    for step in range(1, run.n_steps + 1):
        t = step * run.dt_s
        r = stepper.rhs(u, v, acc, step)
        if path is None:
            u_new, it = _factor_solve(sp.csc_matrix(K_eff), r), 1
        else:
            w2 = None
            if run.gaps is not None:
                a = stepper.a
                w2 = a[1] * u + a[4] * v + a[5] * acc
            u_new, dz, it = _newton_step(K_eff, r, u, path, step, t, run.gaps, w2,
                                         float(stepper.a[1]))
        newton += it
        factorizations += it
        check_state(u_new, t, step)
        v, acc = stepper.update(u_new, u, v, acc)
        u = u_new
        rec.store(step, u, acc, dz)
        if run.gaps is not None:
            rec.store_gaps(step, run.gaps.compression(u)[None, :])
    counters = {"steps": run.n_steps, "newton_iterations": newton, "solves": factorizations,
                "factorizations": factorizations, "column_solves": 0, "dofs": run.system.n_dof}
    return rec.history(u, v, acc, counters)
