"""The preview fidelity: the same model on the documented coarser grid (solver.fidelity).

Whether its indices meet 2 % on the seed's examples is bench/bench_preview.py's to show
(minutes a case); here: that the grid is what the docstring says, that nothing else of the
model changes, and that a preview run is the full solver on that grid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.assembly import build_line_model, girder_on_bearings, natural_frequencies_hz
from solver.errors import InvalidModelError
from solver.fidelity import PREVIEW, discretisation
from solver.materials import SOIL_LAYERS, track_parameters
from solver.scenario import LineSpec, SolverSpec, scenario_from_dict, threshold_search_from_dict
from solver.simulate import simulate
from solver.threshold import plan_units

# a short run on a coarse line: the wheels cross the abutment settled 10 mm
SMALL = {"line": {"bridge": {"spans": 2}, "subgrade_length_m": 40.0},
         "settlement": {"pier": 3, "amplitude_mm": 10.0},
         "run": {"start_m": 40.0, "distance_m": 60.0},
         "solver": {"soil_element_size_m": 1.0, "girder_element_length_m": 2.0, "dt_s": 2e-4},
         "outputs": {"time_histories": False}}


def test_full_is_the_request_and_preview_coarsens_it_by_the_stated_factors():
    spec = SolverSpec(dt_s=2e-4, soil_element_size_m=0.4, girder_element_length_m=1.5)
    full = discretisation(spec)
    assert (full.fidelity, full.dt_s, full.soil_element_size_m, full.soil_element_height_m,
            full.girder_element_length_m) == ("full", 2e-4, 0.4, 0.4, 1.5)
    p = discretisation(SolverSpec(dt_s=2e-4, soil_element_size_m=0.4,
                                  girder_element_length_m=1.5, fidelity="preview"))
    assert p.fidelity == "preview"
    assert p.dt_s == pytest.approx(2e-4 * PREVIEW.dt_factor)
    assert p.soil_element_size_m == 0.4  # along the track: kept
    assert p.soil_element_height_m == pytest.approx(0.4 * PREVIEW.soil_height_factor)
    assert p.girder_element_length_m == pytest.approx(1.5 * PREVIEW.girder_factor)
    assert p.rail_elements_per_bay == full.rail_elements_per_bay


def test_a_preview_of_a_hanging_track_or_an_unknown_fidelity_is_refused_naming_the_field():
    with pytest.raises(InvalidModelError, match="full time step") as err:
        discretisation(SolverSpec(fidelity="preview", separated_springs="removed"))
    assert err.value.field == "solver.fidelity"
    with pytest.raises(InvalidModelError) as err:
        discretisation(SolverSpec(fidelity="draft"))  # type: ignore[arg-type]
    assert err.value.field == "solver.fidelity"


def test_the_preview_model_is_the_same_model_on_the_coarser_grid():
    line = LineSpec()
    full = build_line_model(line, SolverSpec())
    prev = build_line_model(line, SolverSpec(fidelity="preview"))
    fs, ps = full.meshes.soil, prev.meshes.soil
    np.testing.assert_array_equal(fs.x_nodes_m, ps.x_nodes_m)
    assert np.diff(fs.z_nodes_m).max() <= 0.5 + 1e-9 < np.diff(ps.z_nodes_m).max() <= 1.0 + 1e-9
    rows = [sum(math.ceil(la.thickness_m / h - 1e-9) for la in SOIL_LAYERS) for h in (0.5, 1.0)]
    assert (fs.shape[0], ps.shape[0]) == tuple(rows)
    assert ps.z_nodes_m[-1] == pytest.approx(fs.z_nodes_m[-1])  # same depth, same layers
    tops = np.cumsum([la.thickness_m for la in SOIL_LAYERS])
    for z in (fs.z_nodes_m, ps.z_nodes_m):  # every layer interface is a row of nodes
        assert np.min(np.abs(z[None, :] - tops[:, None]), axis=1).max() < 1e-9
    # rail, slabs and base plates untouched; the girders in half as many elements
    np.testing.assert_array_equal(full.meshes.rail.x_m, prev.meshes.rail.x_m)
    np.testing.assert_array_equal(full.meshes.slab.x_m, prev.meshes.slab.x_m)
    assert full.meshes.girder.lengths_m.max() == pytest.approx(1.0, rel=0.05)
    assert prev.meshes.girder.lengths_m.max() == pytest.approx(2.0, rel=0.05)
    assert prev.n_dof < 0.8 * full.n_dof
    # the same mass moves with a rigid vertical translation (to the fill wedge's sloped
    # face, which elements take by their centroid: 0.01 % here)
    assert _vertical_mass(prev) == pytest.approx(_vertical_mass(full), rel=1e-3)


def _vertical_mass(model) -> float:
    """r^T M r, r = 1 on every vertical translation DOF (beams' w, soil's u_z), kg."""
    m = model.meshes
    r = np.zeros(model.n_dof)
    for beam in (m.rail, m.slab, m.base_plate, m.girder):
        r[beam.dofs[:, 0]] = 1.0
    r[m.soil.first_dof + 1:m.soil.first_dof + m.soil.n_dof:2] = 1.0
    return float(r @ (model.M @ r))


def test_two_metre_girder_elements_keep_the_girders_first_two_modes():
    """The docstring's claim: 2 m cubic elements give the first two modes to < 0.1 %."""
    track = track_parameters({})
    f1, _ = natural_frequencies_hz(*girder_on_bearings(32.6, track, 1.0), n_modes=2)
    f2, _ = natural_frequencies_hz(*girder_on_bearings(32.6, track, 2.0), n_modes=2)
    np.testing.assert_allclose(f2, f1, rtol=1e-3)


def test_a_preview_run_is_the_solver_on_the_preview_grid_and_says_so():
    body = {**SMALL, "solver": {**SMALL["solver"], "fidelity": "preview"}}
    prev = simulate(scenario_from_dict(body))
    full = simulate(scenario_from_dict(SMALL))
    grid = prev["meta"]["discretisation"]
    assert grid["fidelity"] == "preview" and full["meta"]["discretisation"]["fidelity"] == "full"
    assert grid["dt_s"] == pytest.approx(2e-4 * PREVIEW.dt_factor)
    assert prev["scenario"]["solver"]["fidelity"] == "preview"
    assert prev["scenario"]["solver"]["dt_s"] == 2e-4  # the request, as sent
    assert prev["meta"]["steps"] == pytest.approx(full["meta"]["steps"] / PREVIEW.dt_factor,
                                                  abs=1)
    assert prev["meta"]["dofs"] < full["meta"]["dofs"]
    assert [w["code"] for w in prev["warnings"]] == [w["code"] for w in full["warnings"]] + [
        "preview_fidelity"]
    assert not any(w["code"] == "preview_fidelity" for w in full["warnings"])
    # the same physics: the wheel-load indices agree closely even on this coarse line
    for key in ("wheel_rail_force_max_kN", "wheel_rail_force_min_kN", "carbody_acc_max_ms2"):
        assert prev["summary"][key] == pytest.approx(full["summary"][key], rel=0.05), key
    assert prev["summary"]["wheel_load_reduction_rate_max"] == pytest.approx(
        full["summary"]["wheel_load_reduction_rate_max"], abs=0.02)


def test_a_preview_s_transform_or_threshold_search_is_refused_naming_the_field():
    body = {**SMALL, "solver": {**SMALL["solver"], "fidelity": "preview"},
            "outputs": {"time_histories": False, "s_transform": True}}
    with pytest.raises(InvalidModelError) as err:
        simulate(scenario_from_dict(body))
    assert err.value.field == "outputs.s_transform"
    search = {"base": {"solver": {"fidelity": "preview"}}, "speeds_kmh": [350],
              "settlements": [{"kind": "pier", "pier": 6}], "transition_lengths_m": [20]}
    with pytest.raises(InvalidModelError) as err:
        plan_units(threshold_search_from_dict(search))
    assert err.value.field == "base.solver.fidelity"
