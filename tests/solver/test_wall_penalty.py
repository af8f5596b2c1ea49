"""The rigid wall's penalty (``line.track.wall_penalty_factor``): its closed form, that the
default step resolves a touch-down at it, and that the answer does not hang on it."""

from __future__ import annotations

import numpy as np
import pytest

from solver.assembly import build_line_model
from solver.boundary import wall_penalty_stiffness
from solver.coupling import GAP_RESOLUTION_MAX, GapCoupler
from solver.errors import InvalidModelError
from solver.factor import Factor
from solver.materials import TrackParameters, track_parameters
from solver.scenario import LineSpec, SolverSpec, scenario_from_dict
from solver.simulate import plan_run, prepare_run, run_input, simulate
from solver.vehicle import build_train, resolve_vehicle

# the seed's strong spring per m2 as a multiple of E/h in the fill rows (3e8 Pa; the former
# wall was 1e11 per m2 at every node, so this is 1.33 and 0.6 of it in the gravel and
# protection rows)
SEED_FACTOR = 1.0e11 * 0.5 / 3.0e8


def test_the_penalty_is_the_factor_times_e_over_h_on_each_nodes_tributary_area():
    model = build_line_model(LineSpec(), SolverSpec())
    soil, track = model.meshes.soil, model.track
    k = wall_penalty_stiffness(soil, track)
    h_x = soil.x_nodes_m[1] - soil.x_nodes_m[0]
    z = soil.z_nodes_m
    E = np.array([soil.materials[m].E_Pa for m in soil.material[:, 0]])
    # an interior node of the fill (rows 3 and 4 both graded gravel, 3e8 Pa)
    assert E[3] == E[4] == 3.0e8
    trib = 0.5 * (z[5] - z[3])
    assert k[4] == pytest.approx(10.0 * 3.0e8 / h_x * trib * soil.thickness_m, rel=1e-12)
    # the top node takes half of the gravel layer's element only
    assert k[0] == pytest.approx(10.0 * E[0] / h_x * 0.5 * (z[1] - z[0]) * soil.thickness_m)
    # the whole face: the factor times the sum of E h_z / h_x
    assert k.sum() == pytest.approx(10.0 * (E * np.diff(z)).sum() / h_x * soil.thickness_m)
    # the factor scales it, and the assembled wall ties are these
    other = wall_penalty_stiffness(soil, TrackParameters(wall_penalty_factor=2.5))
    np.testing.assert_allclose(other, 0.25 * k, rtol=1e-12)
    ties = model.pieces.k_N_m[model.pieces.of_kind("abutment_wall")]
    np.testing.assert_allclose(np.sort(ties), np.sort(np.concatenate([k, k])), rtol=1e-12)


def test_the_factor_is_checked():
    with pytest.raises(InvalidModelError, match="wall_penalty_factor: must be positive"):
        track_parameters({"wall_penalty_factor": 0.0})
    with pytest.raises(InvalidModelError, match="wall_penalty_factor: at most 1000"):
        track_parameters({"wall_penalty_factor": 1.0e4})


def _wall_ratios(factor: float) -> np.ndarray:
    """Touch-down ratio k g K_eff^-1 g^T of the unsettled default line's open wall nodes."""
    sc = scenario_from_dict({"speed_kmh": 350, "solver": {"separated_springs": "removed"},
                             "line": {"track": {"wall_penalty_factor": factor}}})
    setup = prepare_run(sc)
    _, extension = plan_run(sc, build_train(resolve_vehicle(sc.vehicle), sc.train.cars))
    pieces = build_line_model(sc.line, sc.solver, extension_m=extension).pieces
    wall = pieces.of_kind("abutment_wall")[setup.gaps.piece]
    assert wall.sum() >= 2  # the top wall nodes hang off the wall under the track's weight
    run = run_input(setup.model, setup.profile, setup.geometry, "average_acceleration", 0,
                    gaps=setup.gaps)
    factor_ = Factor(run.system.effective_stiffness(run.scheme, run.dt_s), "auto")
    return GapCoupler(factor_, run.system.n_dof, setup.gaps, run.contacts).ratio[wall]


@pytest.mark.parametrize("factor, resolved", [(10.0, True), (SEED_FACTOR, False)])
def test_the_default_step_resolves_a_wall_touch_down_at_the_default_penalty(factor, resolved):
    ratio = _wall_ratios(factor)
    assert bool(ratio.max() <= GAP_RESOLUTION_MAX) is resolved
    if resolved:  # with a margin of 4 (measured 0.11)
        assert ratio.max() < 0.25 * GAP_RESOLUTION_MAX
    else:  # 1.82 at the top node (the former uniform wall: 1.36, and 1.34 at the node closed)
        assert ratio.max() > 2.0 * GAP_RESOLUTION_MAX


SUMMARY = ("wheel_load_reduction_rate_max", "wheel_rail_force_min_kN",
           "wheel_rail_force_max_kN", "carbody_acc_max_ms2", "rail_displacement_max_mm")


def _summary(factor: float, separated: str, amplitude_mm: float) -> dict:
    request = {"speed_kmh": 350, "solver": {"separated_springs": separated},
               "line": {"track": {"wall_penalty_factor": factor}}}
    if amplitude_mm:
        request["settlement"] = {"kind": "pier", "pier": 6, "amplitude_mm": amplitude_mm}
    return simulate(scenario_from_dict(request))["summary"]


def test_the_hanging_track_runs_the_unsettled_line_as_the_kept_one():
    """The anchor of every threshold search under ``"removed"``: the seed's penalty stopped it
    at the open wall node's touch-down (x = 163.5 m, t = 1.79 s); at the default it runs, and
    with every opening a fraction of a micrometre it equals the kept line."""
    with pytest.raises(InvalidModelError, match="solver.dt_s: too long for the touch-down"):
        _summary(SEED_FACTOR, "removed", 0.0)
    hanging, kept = _summary(10.0, "removed", 0.0), _summary(10.0, "kept", 0.0)
    for key in SUMMARY:
        assert hanging[key] == pytest.approx(kept[key], rel=1e-3), key


@pytest.mark.slow
def test_the_answer_does_not_hang_on_the_penalty():
    """Pier 6 settled 20 mm, kept: the default penalty against the seed's strong spring (16.7
    times stiffer): every index within 1 % (measured 0.3 % on the wheel-load reduction rate,
    0.9 % on the smallest wheel force, 15.5 against 15.4 kN)."""
    default, seed = _summary(10.0, "kept", 20.0), _summary(SEED_FACTOR, "kept", 20.0)
    for key in SUMMARY:
        assert default[key] == pytest.approx(seed[key], rel=0.01), key
    assert default["wheel_load_reduction_rate_max"] != seed["wheel_load_reduction_rate_max"]
