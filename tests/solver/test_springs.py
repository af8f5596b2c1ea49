"""Spring pieces and consistent layer coupling vs closed forms (REFERENCE §9)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from solver.assembly import beam_matrices
from solver.elements.springs import assemble_pieces, distributed_layer, point_springs
from solver.line import SoilMesh, beam_mesh
from solver.materials import SOIL_LAYERS

EI_RAIL = 210e9 * 3.217e-5  # seed App. III, CHN60
K_BED = 3.7e8 / 0.63  # seed fastener stiffness smeared over the 0.63 m spacing, N/m per m


def _rail_on_winkler(x_nodes, k=K_BED, gap=None):
    """A rail on a Winkler bed to the ground; returns (beam, K, pieces)."""
    rail = beam_mesh([x_nodes], [EI_RAIL], [60.64], 0)
    n = 2 * x_nodes.size
    pieces = assemble_pieces([distributed_layer(rail, None, k, 0.0, "plate_bed", True)], n)
    return rail, beam_matrices(rail, n)[0] + pieces.matrices()[0], pieces


def test_point_load_on_winkler_beam_matches_closed_form():
    x = np.linspace(-40.0, 40.0, 321)
    rail, K, _ = _rail_on_winkler(x)
    P = 61.7e3
    F = np.zeros(K.shape[0])
    F[rail.dofs[160, 0]] = P
    w = spla.spsolve(K.tocsc(), F)[rail.dofs[:, 0]]
    beta = (K_BED / (4 * EI_RAIL)) ** 0.25
    closed = P * beta / (2 * K_BED) * np.exp(-beta * np.abs(x)) * (np.cos(beta * x)
                                                                   + np.sin(beta * np.abs(x)))
    assert w.max() == pytest.approx(closed.max(), rel=1e-2)
    assert np.max(np.abs(w - closed)) < 1e-2 * closed.max()


def test_step_settlement_under_winkler_rail_matches_closed_form():
    x = np.linspace(-40.0, 40.0, 321)
    rail, K, pieces = _rail_on_winkler(x)
    delta = 5e-3
    gap = np.where(pieces.x_m > 0.0, delta, 0.0)
    w = spla.spsolve(K.tocsc(), pieces.G.T @ (pieces.k_N_m * gap))[rail.dofs[:, 0]]
    b = (K_BED / (4 * EI_RAIL)) ** 0.25
    closed = np.where(x >= 0, delta * (1 - 0.5 * np.exp(-b * x) * np.cos(b * x)),
                      0.5 * delta * np.exp(b * x) * np.cos(b * x))
    assert np.max(np.abs(w - closed)) < 1e-2 * delta


def test_harmonic_base_under_winkler_rail_gives_amplitude_ratio():
    wavelength, a = 4.0, 1e-3
    x = np.linspace(-60.0, 60.0, 961)
    rail, K, pieces = _rail_on_winkler(x)
    gap = a * np.cos(2 * np.pi * pieces.x_m / wavelength)
    w = spla.spsolve(K.tocsc(), pieces.G.T @ (pieces.k_N_m * gap))[rail.dofs[:, 0]]
    ratio = 1.0 / (1.0 + EI_RAIL * (2 * np.pi / wavelength) ** 4 / K_BED)
    mid = np.abs(x) < 10.0
    assert np.max(np.abs(w[mid])) == pytest.approx(a * ratio, rel=1e-2)


def _non_matching_pair():
    upper = beam_mesh([np.arange(0.0, 12.6, 0.63)], [5e7], [600.0], 0)
    lower = beam_mesh([np.linspace(-1.0, 14.0, 31)], [1e9], [1e4], 2 * upper.x_m.size)
    return upper, lower, 2 * (upper.x_m.size + lower.x_m.size)


def _soil_strip(first_dof):
    x = np.linspace(-0.7, 13.3, 29)
    return SoilMesh(x, np.array([0.0, 0.5]), np.zeros((1, 28), dtype=np.int64), SOIL_LAYERS[:1],
                    1.4, first_dof)


@pytest.mark.parametrize("lower_kind", ["beam", "soil"])
def test_uniform_gap_transfers_exactly_the_total_load(lower_kind):
    upper, lower, n = _non_matching_pair()
    if lower_kind == "soil":
        lower = _soil_strip(2 * upper.x_m.size)
        n = lower.first_dof + lower.n_dof
    k = 4.5e8
    pieces = assemble_pieces([distributed_layer(upper, lower, k, 0.0, "ca_mortar", True)], n)
    u = np.zeros(n)
    u[upper.dofs[:, 0]] = 1e-3  # upper translated down by 1 mm, lower at rest
    overlap = upper.x_m[-1] - upper.x_m[0]
    total = k * 1e-3 * overlap
    nodal = pieces.G.T @ pieces.forces_N(u)
    lower_dofs = lower.dofs[:, 0] if lower_kind == "beam" else lower.surface_dofs
    assert pieces.forces_N(u).sum() == pytest.approx(total, rel=1e-10)
    assert nodal[upper.dofs[:, 0]].sum() == pytest.approx(total, rel=1e-10)
    assert -nodal[lower_dofs].sum() == pytest.approx(total, rel=1e-10)


def test_patch_linear_fields_are_transferred_exactly():
    upper, lower, n = _non_matching_pair()
    pieces = assemble_pieces([distributed_layer(upper, lower, 1.0, 0.0, "ca_mortar", True)], n)
    a, b = 2e-3, -3e-4
    u = np.zeros(n)
    for mesh in (upper, lower):  # the same rigid motion on both sides: no compression anywhere
        u[mesh.dofs[:, 0]] = a + b * mesh.x_m
        u[mesh.dofs[:, 1]] = b
    assert np.max(np.abs(pieces.G @ u)) < 1e-15
    u[lower.dofs] = 0.0  # the linear field on the upper side alone: exact force and moment
    f = pieces.forces_N(u)
    x0, x1 = upper.x_m[0], upper.x_m[-1]
    assert f.sum() == pytest.approx(a * (x1 - x0) + b * (x1**2 - x0**2) / 2, rel=1e-12)
    assert (f * pieces.x_m).sum() == pytest.approx(
        a * (x1**2 - x0**2) / 2 + b * (x1**3 - x0**3) / 3, rel=1e-12)


def test_layer_matrix_is_the_exact_integral_of_shape_products():
    upper, lower, n = _non_matching_pair()
    K4 = assemble_pieces([distributed_layer(upper, lower, 1.0, 0.0, "ca_mortar", True)],
                         n).matrices()[0]
    K8 = assemble_pieces([distributed_layer(upper, lower, 1.0, 0.0, "ca_mortar", True,
                                            n_gauss=8)], n).matrices()[0]
    assert abs(K4 - K8).max() < 1e-12 * abs(K8).max()  # 4 points are exact (degree 6)


def test_point_springs_between_beams_are_symmetric_and_local():
    upper, lower, n = _non_matching_pair()
    x = upper.x_m[1:-1]
    pieces = assemble_pieces([point_springs(upper, lower, x, 3.7e8, 5e4, "fastener")], n)
    K, C = pieces.matrices()
    assert abs(K - K.T).max() < 1e-14 * abs(K).max() and abs(C - C.T).max() < 1e-14 * abs(C).max()
    u = np.zeros(n)
    u[upper.dofs[3, 0]] = 1e-3
    f = pieces.forces_N(u)
    assert f[2] == pytest.approx(3.7e8 * 1e-3) and np.count_nonzero(np.abs(f) > 1e-9) == 1
