"""Plane-strain quad4: rigid modes, patch test, mass, and the layered soil column."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse.linalg as spla

from solver.assembly import soil_matrices
from solver.boundary import tributary_lengths
from solver.elements.quad4 import quad4_mass, quad4_stiffness
from solver.errors import InvalidModelError
from solver.line import SoilMesh, subdivide
from solver.materials import SOIL_LAYERS, plane_strain_D

SQUARE = np.array([[[0.0, 0.0], [1.0, 0.0], [1.2, 0.9], [0.1, 1.1]]])  # a distorted quad


def test_single_element_has_three_rigid_body_modes():
    K = quad4_stiffness(SQUARE, plane_strain_D([110e6], [0.25]), 1.4)[0]
    lam = scipy.linalg.eigvalsh(K)
    assert np.all(np.abs(lam[:3]) < 1e-9 * lam[-1]) and lam[3] > 1e-3 * lam[-1]


def test_consistent_mass_sums_to_element_mass():
    M = quad4_mass(SQUARE, [1800.0], 1.4)[0]
    x, z = SQUARE[0, :, 0], SQUARE[0, :, 1]
    area = 0.5 * abs(np.dot(x, np.roll(z, -1)) - np.dot(z, np.roll(x, -1)))
    ux = np.tile([1.0, 0.0], 4)
    assert ux @ M @ ux == pytest.approx(1800.0 * 1.4 * area, rel=1e-12)


def test_inverted_element_is_rejected():
    with pytest.raises(InvalidModelError):
        quad4_stiffness(SQUARE[:, ::-1], plane_strain_D([1e8], [0.25]), 1.0)


def _column(element_size_m):
    x = np.linspace(0.0, 2.0, 5)
    tops = np.concatenate([[0.0], np.cumsum([layer.thickness_m for layer in SOIL_LAYERS])])
    z = np.unique(np.concatenate([subdivide(a, b, element_size_m) for a, b in
                                  zip(tops[:-1], tops[1:], strict=True)]))
    zc = 0.5 * (z[1:] + z[:-1])
    material = np.repeat((np.searchsorted(tops, zc, side="right") - 1)[:, None], 4, axis=1)
    return SoilMesh(x, z, material, SOIL_LAYERS, 1.4, 0)


def test_patch_linear_displacement_is_reproduced_inside():
    layered = _column(0.5)  # one material: a linear field is an equilibrium state
    soil = SoilMesh(layered.x_nodes_m, layered.z_nodes_m, np.zeros_like(layered.material),
                    SOIL_LAYERS[:1], 1.4, 0)
    K, _ = soil_matrices(soil, soil.n_dof)
    X, Z = np.meshgrid(soil.x_nodes_m, soil.z_nodes_m)
    exact = np.stack([1e-3 * X.ravel() + 2e-4 * Z.ravel(), -5e-4 * X.ravel() + 3e-3 * Z.ravel()],
                     axis=1).ravel()
    nz, nx = soil.shape
    inner = np.zeros((nz + 1, nx + 1), dtype=bool)
    inner[1:-1, 1:-1] = True
    free = np.flatnonzero(np.repeat(inner.ravel(), 2))
    fixed = np.setdiff1d(np.arange(soil.n_dof), free)
    Kc = K.tocsr()
    u = spla.spsolve(Kc[free][:, free].tocsc(), -Kc[free][:, fixed] @ exact[fixed])
    assert np.max(np.abs(u - exact[free])) < 1e-12


def test_layered_column_under_uniform_pressure_matches_constrained_modulus():
    soil = _column(0.25)
    K, _ = soil_matrices(soil, soil.n_dof)
    p = 50e3  # Pa on the surface
    nz, nx = soil.shape
    ids = np.arange(soil.n_dof // 2).reshape(nz + 1, nx + 1)
    fixed = np.concatenate([2 * ids[:, [0, -1]].ravel(), 2 * ids[-1] + 1])  # rollers, fixed base
    free = np.setdiff1d(np.arange(soil.n_dof), fixed)
    F = np.zeros(soil.n_dof)
    F[soil.surface_dofs] = p * soil.thickness_m * tributary_lengths(soil.x_nodes_m)
    u = np.zeros(soil.n_dof)
    u[free] = spla.spsolve(K.tocsr()[free][:, free].tocsc(), F[free])
    closed = p * sum(layer.thickness_m / layer.constrained_modulus_Pa for layer in SOIL_LAYERS)
    assert u[soil.surface_dofs] == pytest.approx(np.full(5, closed), rel=1e-2)
    assert np.max(np.abs(u[soil.surface_dofs] / closed - 1.0)) < 1e-9  # quad4 is exact here
