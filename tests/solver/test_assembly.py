"""The assembled line model: symmetry, rigid-body modes, frequencies, limits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver.assembly import (
    beam_matrices,
    build_line_model,
    extension_bed,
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
    assert model.rail_x_extent_m == (s.rail.x_min_m, s.rail.x_max_m)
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
    track = dataclasses.replace(track_parameters({}), bearing_stiffness_N_m=1e16,
                                bearing_inset_m=0.0)
    L = 32.0
    f, _ = natural_frequencies_hz(*girder_on_bearings(L, track, 1.0), n_modes=2)
    EI, mu = 0.5 * track.girder_E_Pa * track.girder_I_m4, 0.5 * track.girder_mass_kg_m
    f_closed = np.pi / (2 * L**2) * np.sqrt(EI / mu)
    assert f[0] == pytest.approx(f_closed, rel=5e-3)
    assert f[1] == pytest.approx(4 * f_closed, rel=5e-3)


def test_default_girder_frequency_in_expected_band(model):
    assert 5.1 <= model.girder_frequencies_hz[0] <= 5.9  # REFERENCE §2


def test_full_line_has_its_first_girder_mode_in_the_band(model):
    """With the track's mass on it the first girder-dominated mode stays in 5.1-5.9 Hz."""
    s = model.structure()
    f, modes = natural_frequencies_hz(s.K, s.M, 12, sigma_hz=4.0)
    girder = np.zeros(s.n_dof, dtype=bool)
    girder[model.meshes.girder.dofs.ravel()] = True
    energy = modes * (s.M @ modes)
    fraction = energy[girder].sum(axis=0) / energy.sum(axis=0)
    first = f[np.argmax(fraction > 0.8)]
    assert np.any(fraction > 0.8) and 5.1 <= first <= 5.9  # measured 5.41 Hz
    assert first < model.girder_frequencies_hz[0]  # the track's mass lowers it


def test_rayleigh_damping_gives_target_ratio_at_both_band_ends(model):
    """The girders' ratio at their first mode and at the band's top (500 Hz)."""
    alpha, beta = model.rayleigh_girder
    for f in (model.girder_frequencies_hz[0], model.track.girder_damping_f2_Hz):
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


WHEELBASE_OFFSETS_M = np.array([0.0, 2.5, 17.5, 20.0])  # CRH380A: 2 lt = 2.5 m, 2 lc = 17.5 m


def _rail_under_wheels(model, x_wheels):
    F = np.zeros(model.n_dof)
    dofs, w = model.rail.interpolation(x_wheels)
    np.add.at(F, dofs.ravel(), (61.7e3 * w).ravel())  # static wheel load, REFERENCE §1
    u = spla.spsolve(model.stiffness().tocsc(), F)
    return np.sum(w * u[dofs], axis=1)


@pytest.mark.parametrize("front_m, sign, extension", [  # first and last positions of a 256 m run
    (-10.0, 1, (40.0, 10.0)), (246.0, 1, (40.0, 10.0)),  # bridge to subgrade, from 10 m before
    (260.0, -1, (10.0, 40.0)), (4.0, -1, (10.0, 40.0)),  # subgrade to bridge
])
def test_track_ends_are_far_enough_from_the_train(front_m, sign, extension):
    short = build_line_model(LineSpec(), SolverSpec(), extension_m=extension)
    long = build_line_model(LineSpec(), SolverSpec(), extension_m=(160.0, 160.0))
    wheels = front_m - sign * WHEELBASE_OFFSETS_M
    w_short, w_long = _rail_under_wheels(short, wheels), _rail_under_wheels(long, wheels)
    assert np.all(w_long > 1e-4)
    assert w_short == pytest.approx(w_long, rel=1e-4)  # measured: < 1e-6


def test_static_rail_deflection_under_a_car(model):
    """Magnitudes (SPEC §2.1): girder-dominated on the bridge, soil-dominated on the subgrade."""
    car = 8.75 + np.array([1.25, -1.25, -16.25, -18.75])
    mid_span_3 = _rail_under_wheels(model, model.geometry.girder_x_m[2].mean() + car)
    subgrade = _rail_under_wheels(model, 220.0 + car)
    assert 0.4e-3 < mid_span_3.max() < 1.0e-3
    # subgrade: 0.62 mm with the slice fitted to the 3D receptance (7.3e-9 m/N per wheel,
    # tests/solver/test_receptance.py); 0.8-2.0 mm held with the former 1.4 m slice
    assert 0.5e-3 < subgrade.max() < 2.0e-3


def test_which_springs_are_compression_only(model):
    p = model.pieces
    unilateral = p.of_kind("ca_mortar", "plate_girder", "plate_soil", "plate_bed")
    assert np.array_equal(p.compression_only, unilateral)
    assert p.of_kind("fastener").sum() == model.layout.fastener_x_m.size
    assert p.of_kind("bearing").sum() == 2 * model.geometry.n_spans


def test_track_gravity_is_the_track_weight(model):
    """Self-weight of rail, slab and base plate only (docs/model.md), per rail."""
    g, t, m = 9.81, model.track, model.meshes
    w_dofs = np.concatenate([b.dofs[:, 0] for b in (m.rail, m.slab, m.base_plate)])
    total = sum((b.mass_kg_m * b.lengths_m).sum() for b in (m.rail, m.slab, m.base_plate)) * g
    assert model.track_gravity_N[w_dofs].sum() == pytest.approx(total, rel=1e-12)
    assert np.all(model.track_gravity_N[m.girder.dofs.ravel()] == 0.0)
    slab_per_m = 0.5 * t.slab_density_kg_m3 * t.slab_width_m * t.slab_thickness_m
    assert m.slab.mass_kg_m[0] == pytest.approx(slab_per_m)  # half the slab per rail


def test_soil_elements_longer_than_the_extension_bed_band_still_size_it():
    """A 10 m soil element (the largest accepted) has no node within the band of one slab
    length: the band widens to hold one, and the bed stays finite and of the same order."""
    beds = []
    for size in (10.0, 2.0):
        model = build_line_model(LineSpec(), SolverSpec(soil_element_size_m=size))
        soil = model.meshes.soil
        K = model.stiffness()
        beds.append(extension_bed(soil, K, 5.6)[0])
    assert np.all(np.isfinite(beds)) and min(beds) > 0
    assert 0.2 < beds[0] / beds[1] < 5.0
