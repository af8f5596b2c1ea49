"""Damping of the assembled line: the ratio in girders and soil over 1-500 Hz.

The modal damping of the default model, not of the formula: the undamped modes of the
assembled K, M near shifts spread over 1-500 Hz, each with its ratio
phi^T C phi / (2 w phi^T M phi) of the material damping (every dashpot and the Rayleigh
terms, without the dashpots of the absorbing boundary and of the extensions' beds, which
stand for radiation into the ground the model cuts off: docs/model.md "Damping"), and,
near a few shifts, the complex eigenvalues of the damped system.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver.assembly import build_line_model, natural_frequencies_hz
from solver.materials import DAMPING_BOUNDS, rayleigh_ratio
from solver.scenario import LineSpec, SolverSpec

# the soil's modes fill the band densely (about 13 a hertz at 250 Hz); the standard girders'
# (alike, one a girder) sit at 5.19, 18.3 and 32.6 Hz on the line, and above ~100 Hz none
# keeps 80 % of its kinetic energy in the girders near the girder's own frequencies
SHIFTS_HZ = (1.0, 5.4, 12.0, 18.9, 25.0, 33.2, 42.0, 47.5, 71.1, 150.0, 250.0, 350.0, 450.0,
             500.0)
MODES_PER_SHIFT = 10
# the soil's absorbing boundary and the beds of the track's extensions beyond the model
# (a 1D column's radiation, rho c_p per m: docs/model.md "Extensions")
RADIATION = ("boundary", "plate_bed")
DOMINANT = 0.8  # a mode is the girders' (the soil's) with this share of its kinetic energy


def material_damping(model):
    """(K, M, C) of the assembled line, C without the dashpots that stand for radiation."""
    s = model.structure()
    boundary = model.pieces.of_kind(*RADIATION)
    G = model.pieces.G[np.flatnonzero(boundary)]
    C_b = G.T @ sp.diags_array(model.pieces.c_Ns_m[boundary]) @ G
    return s.K, s.M, sp.csr_array(s.C - C_b)


def part_masks(model) -> tuple[np.ndarray, np.ndarray]:
    """(girder, soil) DOF masks."""
    n = model.n_dof
    girder = np.zeros(n, dtype=bool)
    girder[model.meshes.girder.dofs.ravel()] = True
    soil = np.zeros(n, dtype=bool)
    soil[model.meshes.soil.first_dof:model.meshes.soil.first_dof + model.meshes.soil.n_dof] = True
    return girder, soil


def shares(model, M: sp.sparray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(girder, soil) shares of each mode's kinetic energy (columns of V, real or complex)."""
    kinetic = np.real(V.conj() * (M @ V))
    total = kinetic.sum(axis=0)
    return tuple(kinetic[mask].sum(axis=0) / total for mask in part_masks(model))


def modal_table(model, shifts_hz=SHIFTS_HZ, per_shift=MODES_PER_SHIFT):
    """Undamped modes in 1-500 Hz near ``shifts_hz``: rows f, ratio, girder and soil shares."""
    K, M, C = material_damping(model)
    rows = []
    for f0 in shifts_hz:
        f, V = natural_frequencies_hz(K, M, per_shift, sigma_hz=f0)
        zeta = np.einsum("ij,ij->j", V, C @ V) / (
            2 * 2 * np.pi * f * np.einsum("ij,ij->j", V, M @ V))
        rows += list(zip(f, zeta, *shares(model, M, V), strict=True))
    table = np.array(sorted(set((round(r[0], 6),) + tuple(r[1:]) for r in rows)))
    return table[(table[:, 0] >= 1.0) & (table[:, 0] <= 500.0)]


def complex_modes(K, M, C, f0_hz: float, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f Hz, ratio, displacements) of the ``k`` eigenvalues of (lam^2 M + lam C + K) x = 0
    nearest i 2 pi f0 (those with Im lam > 0).

    Shift-invert of the first-order form A = [[0, I], [-K, -C]], B = diag(I, M): one
    complex LU of K + s C + s^2 M gives (A - s B)^-1 B; lam = s + 1 / mu.
    """
    n = K.shape[0]
    s = 2j * np.pi * f0_hz
    lu = spla.splu(sp.csc_array(K + s * C + s * s * M, dtype=complex))

    def matvec(y):
        y1, y2 = y[:n], y[n:]
        x1 = lu.solve(-(M @ y2) - (C @ y1) - s * (M @ y1))
        return np.concatenate([x1, y1 + s * x1])

    op = spla.LinearOperator((2 * n, 2 * n), matvec=matvec, dtype=complex)
    mu, X = spla.eigs(op, k=k, which="LM", v0=np.ones(2 * n, dtype=complex))
    lam = s + 1.0 / mu
    keep = lam.imag > 0
    lam = lam[keep]
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam), X[:n, keep]


# modes j, k mix under damping when the coupling w c_jk (c = phi^T C phi, mass-normalised) is
# at least half the detuning w_j^2 - w_k^2 ~ 2 w (w_j - w_k): |w_j - w_k| <= |c_jk|
COUPLED = 1.0


def local_modal_damping(K, M, C, f_hz: float, k: int = 6):
    """(f Hz, w, phi^T C phi) of the ``k`` undamped modes nearest ``f_hz``, mass-normalised."""
    f, V = natural_frequencies_hz(K, M, k, sigma_hz=f_hz)
    V = V / np.sqrt(np.einsum("ij,ij->j", V, M @ V))
    return f, 2 * np.pi * f, V.T @ (C @ V)


@pytest.fixture(scope="module")
def model():
    return build_line_model(LineSpec(), SolverSpec())


@pytest.fixture(scope="module")
def table(model):
    return modal_table(model)


def test_band_ends_and_the_dip_between(model):
    """Each part's Rayleigh terms give its ratio at both band ends and stay in the bounds."""
    for part, (alpha, beta) in (("girder", model.rayleigh_girder), ("soil", model.rayleigh_soil)):
        f1, f2 = (float(v) for v in model.info[f"{part}_damping_band_Hz"].split("-"))
        zeta = getattr(model.track, f"{part}_damping_ratio")
        assert rayleigh_ratio(alpha, beta, [f1, f2]) == pytest.approx([zeta, zeta], rel=1e-3)
        band = rayleigh_ratio(alpha, beta, np.geomspace(f1, f2, 400))
        assert band.min() == pytest.approx(model.info[f"{part}_damping_min"], rel=1e-3)
        assert DAMPING_BOUNDS[0] <= band.min() and band.max() <= DAMPING_BOUNDS[1] + 1e-12
    # the standard girder's first mode
    assert model.info["girder_damping_band_Hz"].startswith("5.481")


def test_girder_and_soil_modes_hold_the_bounds_over_1_to_500_hz(table):
    f, zeta, share_g, share_s = table.T
    girder, soil = share_g >= DOMINANT, share_s >= DOMINANT
    # the sample reaches both ends of the band in both parts
    # girder-dominated modes of the standard girder (32.6 m on 31.5 m) sampled at 5.2-32.6 Hz;
    # above, the girders' modes share their energy with the track, and the Rayleigh curve's
    # band check (test_band_ends_and_the_dip_between) covers the rest of the band
    assert f[girder].min() < 6.0 and f[girder].max() > 30.0
    assert f[soil].min() < 4.0 and f[soil].max() > 450.0
    held = zeta[girder | soil]
    # a mode keeps a share s of its kinetic energy in its part and the rest in the track, whose
    # layers carry no mass-proportional term: the part's bound holds on its share, s x 1 % at
    # the low end (a soil mode at 42.0 Hz, s = 0.83, has 0.99 % with the wall's penalty at 10
    # E/h; 1.02 % with the seed's strong spring, which changes the mode's shape a little)
    share = np.where(girder, share_g, share_s)[girder | soil]
    assert (held >= DAMPING_BOUNDS[0] * share).all() and held.max() <= DAMPING_BOUNDS[1], (
        f"ratios {held.min():.4f}-{held.max():.4f}")
    assert held.min() >= 0.95 * DAMPING_BOUNDS[0]
    # at 250-500 Hz, the seed's settlement band, well under the 23-49 % of a fit at 5-50 Hz
    high = (f >= 250.0) & (girder | soil)
    assert high.sum() >= 10 and zeta[high].max() < 0.09


@pytest.mark.parametrize("f0_hz", [5.4, 42.0, pytest.param(250.0, marks=pytest.mark.slow),
                                   pytest.param(450.0, marks=pytest.mark.slow)])
def test_complex_eigenvalues_of_the_damped_line(model, f0_hz):
    """The damped system's own eigenvalues near ``f0_hz``: in the bounds for the girders' and
    the soil's modes, and equal to the projection where modes stand apart (below 100 Hz;
    above it, about 13 modes a hertz, the dashpots mix neighbours and the two differ by up
    to ~15 %). The slow shifts take minutes (ARPACK among dense, damped modes)."""
    K, M, C = material_damping(model)
    fc, zc, X = complex_modes(K, M, C, f0_hz, 8)
    share_g, share_s = shares(model, M, X)
    dominant = (share_g >= DOMINANT) | (share_s >= DOMINANT)
    assert dominant.sum() >= 5
    assert np.all((zc[dominant] >= DAMPING_BOUNDS[0]) & (zc[dominant] <= DAMPING_BOUNDS[1]))
    if f0_hz < 100.0:
        checked = 0
        for i in np.flatnonzero(dominant):
            fu, w, Cm = local_modal_damping(K, M, C, fc[i])
            j = np.argmin(np.abs(fu - fc[i]))
            # modes closer than their damping coupling mix (e.g. two soil modes 1.7 mHz apart
            # at 42 Hz): the pair's eigenvalues keep only the trace, sum 2 zeta w = sum C_jj
            cluster = np.flatnonzero(np.abs(w - w[j]) <= COUPLED * np.abs(Cm[j]))
            if cluster.size == 1:  # each damped mode that stands apart is one undamped mode
                assert abs(fu[j] - fc[i]) < 1e-3 * fc[i]
                assert zc[i] == pytest.approx(Cm[j, j] / (2 * w[j]), rel=0.02)
                checked += 1
            else:
                near = np.argsort(np.abs(fc - fu[cluster].mean()))[:cluster.size]
                assert np.all(np.abs(fc[near] - fu[j]) < 1e-3 * fu[j])
                got = sum(2 * zc[k] * 2 * np.pi * fc[k] for k in near)
                assert got == pytest.approx(np.trace(Cm[np.ix_(cluster, cluster)]), rel=0.02)
        assert checked >= 4
