"""The assembled line model: symmetry, rigid-body modes, frequencies, limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from solver.assembly import (
    beam_matrices,
    build_line_model,
    girder_on_bearings,
    natural_frequencies_hz,
)
from solver.errors import InvalidModelError, ResourceLimitError
from solver.line import beam_mesh
from solver.materials import track_parameters
from solver.scenario import LineSpec, SolverSpec


@pytest.fixture(scope="module")
def model():
    return build_line_model(LineSpec(), SolverSpec())


def _asym(A: sp.sparray) -> float:
    return abs(A - A.T).max() / abs(A).max()


def test_matrices_are_symmetric(model):
    s = model.structure()
    assert _asym(s.K) < 1e-12 and _asym(s.M) < 1e-12 and _asym(s.C) < 1e-12


def test_default_size_and_structure_outputs(model):
    s = model.structure()
    assert 8_000 <= s.n_dof <= 20_000
    assert s.girder_midspan_dofs.size == 5
    assert s.rail.x_min_m <= -29.0 and s.rail.x_max_m >= 279.0
    assert s.soil_surface_dofs.size == s.soil_surface_x_m.size


def test_deactivating_pieces_softens_only_their_rows(model):
    active = np.ones(model.pieces.n, dtype=bool)
    plate_soil = np.flatnonzero(model.pieces.of_kind("plate_soil"))
    active[plate_soil[:10]] = False
    dK = model.structure().K - model.structure(active).K
    G = model.pieces.G[plate_soil[:10]]
    expected = G.T @ sp.diags_array(model.pieces.k_N_m[plate_soil[:10]]) @ G
    assert abs(dK - expected).max() / abs(expected).max() < 1e-12


def test_free_beam_has_exactly_two_rigid_body_modes():
    beam = beam_mesh([np.linspace(0.0, 20.0, 21)], [6.76e6], [60.64], 0)
    K, M = beam_matrices(beam, 42)
    lam = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    assert np.all(np.abs(lam[:2]) < 1e-6 * lam[2])
    assert lam[2] > 1.0


def test_simply_supported_girder_frequency_matches_closed_form():
    track = dataclasses.replace(track_parameters({}), bearing_stiffness_N_m=1e16)
    L = 32.0
    f, _ = natural_frequencies_hz(*girder_on_bearings(L, track, 1.0), n_modes=2)
    EI, mu = 0.5 * track.girder_E_Pa * track.girder_I_m4, 0.5 * track.girder_mass_kg_m
    f_closed = np.pi / (2 * L**2) * np.sqrt(EI / mu)
    assert f[0] == pytest.approx(f_closed, rel=5e-3)
    assert f[1] == pytest.approx(4 * f_closed, rel=5e-3)


def test_default_girder_frequency_in_expected_band(model):
    assert 5.1 <= model.girder_frequencies_hz[0] <= 5.9  # REFERENCE §2


def test_rayleigh_damping_gives_target_ratio_at_both_modes(model):
    alpha, beta = model.rayleigh_girder
    for f in model.girder_frequencies_hz:
        w = 2 * np.pi * f
        assert 0.5 * (alpha / w + beta * w) == pytest.approx(0.05, rel=1e-9)


def test_dof_limit_raises():
    with pytest.raises(ResourceLimitError):
        build_line_model(LineSpec(), SolverSpec(max_dofs=1000))


@pytest.mark.parametrize("mesh, name", [
    (SolverSpec(rail_elements_per_bay=0), "solver.rail_elements_per_bay"),
    (SolverSpec(soil_element_size_m=-1.0), "solver.soil_element_size_m"),
])
def test_bad_mesh_options_name_the_field(mesh, name):
    with pytest.raises(InvalidModelError) as err:
        build_line_model(LineSpec(), mesh)
    assert err.value.field == name
