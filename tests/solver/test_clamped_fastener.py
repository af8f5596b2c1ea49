"""The fasteners' clamping limit (solver.fastener_law "clamped").

A fastener is its rail pad, in compression only, beside its clips; the clamping force F
presses the pad and pulls the clips, so while the pad is pressed the pair is the linear
fastener, and pulled past F the rail lifts off its pad and the clips alone hold it. In
the static mapping the pad is one more compression-only piece of the active-set
iteration; in the dynamic run a pad the settlement disturbs is a gap contact with its
spring and dashpot negative: pulled past its compression at rest it takes the pad off
the fastener. Both are held against closed forms and the reference integrator.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from beam_models import (
    RAIL_EI_NM2,
    RAIL_MASS_KG_M,
    assert_fast_paths_match_reference,
    beam_on_foundation,
)

from solver.assembly import build_line_model
from solver.contact import GapContacts
from solver.errors import InvalidModelError
from solver.irregularity import SampledProfile
from solver.mapping import solve_mapping
from solver.scenario import SettlementSpec, scenario_from_dict
from solver.simulate import RunGeometry, couple, run_dynamics
from solver.vehicle import PRESETS, build_train


def _pier6(mm: float) -> SettlementSpec:
    return SettlementSpec(kind="pier", pier=6, amplitude_mm=mm)


@pytest.fixture(scope="module")
def models():
    sc = scenario_from_dict({})
    return {law: build_line_model(sc.line, replace(sc.solver, fastener_law=law))
            for law in ("linear", "clamped")}


def test_pressed_pads_make_the_clamped_fastener_the_linear_one(models):
    """Unsettled, and at 2 mm (the largest pull 12.0 kN, under the 18 kN clamp force): the
    same rail, slab and fastener forces as the linear fasteners, to round-off."""
    for mm in (0.0, 2.0):
        lin, cl = (solve_mapping(models[law], _pier6(mm)) for law in ("linear", "clamped"))
        assert cl.fastener_lift_max_m == 0.0 and cl.fastener_lift_x_m is None
        np.testing.assert_allclose(cl.rail_m, lin.rail_m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(cl.slab_m, lin.slab_m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(cl.fastener_force_N, lin.fastener_force_N, rtol=0, atol=1e-3)
    assert -np.nanmin(lin.fastener_force_N) > 11e3  # the 2 mm case pulls hard, short of F


def test_a_lifted_pad_leaves_the_clips_alone_holding_the_rail(models):
    """Pier 6 at 20 mm pulls a linear fastener 29.0 kN. Clamped, the pads there lift off and
    each such fastener's pull is the clips': F (1 + k_clip/k_pad) to open the pad (less its
    load W it carried at rest), then k_clip per metre of lift."""
    model = models["clamped"]
    p, t = model.pieces, model.track
    lin = solve_mapping(models["linear"], _pier6(20.0))
    res = solve_mapping(model, _pier6(20.0))
    assert -np.nanmin(lin.fastener_force_N) > 28e3
    pads = model.pads
    lifted = pads & ~res.active
    assert 1 <= lifted.sum() <= 5 and res.separated_by_kind["fastener"] == lifted.sum()
    k_pad, k_clip, force = t.fastener_stiffness_N_m - t.fastener_clip_stiffness_N_m, \
        t.fastener_clip_stiffness_N_m, t.fastener_clamp_force_N
    assert np.allclose(p.k_N_m[pads], k_pad) and np.allclose(p.k_N_m[p.of_kind("fastener_clip")],
                                                            k_clip)
    lift = res.opening_m[lifted]
    assert np.all(lift > 0) and res.fastener_lift_max_m == pytest.approx(lift.max(), rel=1e-12)
    assert 0.05e-3 < res.fastener_lift_max_m < 0.2e-3  # 0.106 mm: the clips are soft
    np.testing.assert_allclose(res.pad_compression_m[lifted], -lift, rtol=1e-12)
    # what each lifted fastener carried at rest: k_f times its compression then (the rail's
    # weight, 375 N, where the slab lies flat; by a slab's end the track's weight can pull)
    weight = t.fastener_stiffness_N_m * (res.pad_rest_m[lifted] - force / k_pad)
    assert np.all(np.abs(weight) < 3e3)
    expected = force * (1.0 + k_clip / k_pad) + weight + k_clip * lift  # tension change
    at = np.searchsorted(res.rail_x_m, p.x_m[lifted])
    np.testing.assert_allclose(-res.fastener_force_N[at], expected, rtol=1e-6)
    # and no fastener pulls harder than a lifted one: the clamp caps the pull at ~17.8 kN
    assert -np.nanmin(res.fastener_force_N) == pytest.approx(expected.max(), rel=1e-9)
    assert expected.max() < 18.0e3
    # the lift-off changes the rail's settled shape by about the lift (the girder leads it)
    assert 0.2 * lift.max() < np.max(np.abs(res.rail_m - lin.rail_m)) < lift.max()
    summary = res.summary()
    assert summary["fastener_lift_max_mm"] == pytest.approx(1e3 * lift.max())
    assert "fastener_lift_max_mm" not in lin.summary()


def test_lifted_pads_through_the_low_rank_statics_equal_the_direct_path(models):
    model = models["clamped"]
    fast = solve_mapping(model, _pier6(20.0))
    direct = solve_mapping(model, _pier6(20.0), low_rank=False)
    np.testing.assert_array_equal(fast.active, direct.active)
    np.testing.assert_allclose(fast.rail_m, direct.rail_m, rtol=0, atol=1e-12)


def test_clips_stiffer_than_the_fastener_are_refused():
    sc = scenario_from_dict({})
    line = replace(sc.line, track={"fastener_clip_stiffness_N_m": 4e8})
    with pytest.raises(InvalidModelError) as err:
        build_line_model(line, replace(sc.solver, fastener_law="clamped"))
    assert err.value.field == "line.track.fastener_clip_stiffness_N_m"


# --- the dynamic run: a pad lifting off under the rail's own uplift ahead of a bogie ---

X = np.arange(-30.0, 40.0, 0.3125)
FLAT = SampledProfile(np.array([-40.0, 50.0]), np.zeros(2))
GEOMETRY = RunGeometry(10.0, 1, 350 / 3.6, 1.5, 1e-4)
BED_K_N_M2, BED_C_NS_M2 = 2e7, 1e5
# each node's "pad": 90 % of the bed's spring and half its dashpot at the node (0.3125 m),
# pressed by 10 um at rest: the rail lifts ~60 um ahead of a bogie on this bed
PAD_SHARE, PAD_DAMPING_SHARE, PRESSED_M = 0.9, 0.5, 1.0e-5


@pytest.fixture(scope="module")
def lifting():
    return _lifting()


def _lifting():
    track = beam_on_foundation(X, RAIL_EI_NM2, RAIL_MASS_KG_M, k_N_m2=BED_K_N_M2,
                               c_Ns_m2=BED_C_NS_M2)
    model = couple(track, build_train(PRESETS["CRH380A"]))
    rail = model.structure.rail
    nodes = np.flatnonzero((rail.x_m >= 3.0) & (rail.x_m <= 16.0))
    q = nodes.size
    h = 0.3125
    # row: the rail's lift (upward, -w): the pad is pulled open as the rail rises
    gaps = GapContacts(rail.dofs[nodes, :1].astype(np.int64), -np.ones((q, 1)),
                       np.full(q, -PAD_SHARE * BED_K_N_M2 * h), rail.x_m[nodes],
                       np.full(q, PRESSED_M), np.arange(q),
                       c_Ns_m=np.full(q, -PAD_DAMPING_SHARE * BED_C_NS_M2 * h))
    out = {name: run_dynamics(model, FLAT, GEOMETRY, gaps=gaps, record_gaps=True, **kw)
           for name, kw in (("reference", {"integrator": "reference"}),
                            ("compiled", {"engine": "compiled"}), ("numpy", {"engine": "numpy"}))}
    plain = run_dynamics(model, FLAT, GEOMETRY)
    return gaps, out, plain


def test_pads_lift_ahead_of_the_bogie_and_reseat_under_it(lifting):
    gaps, out, plain = lifting
    e = out["reference"].history.gap_compression_m
    lifted = e > 0.0
    # lifted from the static start on both sides of the bogie (19 of 42), and as it rolls
    # 1.5 m pads ahead of it lift off and pads behind it reseat (2 and 3)
    assert lifted[0].sum() >= 10 and lifted.any(axis=0).sum() > lifted[0].sum()
    changes = np.diff(lifted.astype(int), axis=0)
    assert (changes == 1).sum() >= 2 and (changes == -1).sum() >= 2
    force = gaps.force(e)
    assert force.max() <= 0.0 and force.min() < -50.0  # only ever takes the pad away, N
    # a lifted rail is held by less: the wheel loads differ from the linear bed's
    load = plain.static_wheel_load_N.max()
    assert np.max(np.abs(out["reference"].wheel_rail_force_N - plain.wheel_rail_force_N)) \
        > 1e-5 * load


def test_lifting_pads_through_the_fast_path_equal_the_reference(lifting):
    gaps, out, _ = lifting
    assert_fast_paths_match_reference(out, float(np.abs(gaps.k_N_m[0])))
    assert all(out[name].history.counters["factorizations"] == 1 for name in ("compiled", "numpy"))


def test_a_lifting_pad_law_takes_off_spring_and_dashpot_never_adds():
    g = GapContacts(np.zeros((1, 1), dtype=np.int64), np.ones((1, 1)), np.array([-2.0e6]),
                    np.zeros(1), np.array([1e-5]), np.zeros(1, dtype=np.int64),
                    c_Ns_m=np.array([-1.0e3]))
    e, rate = np.array([2e-5]), np.array([0.01])
    assert g.force(e, rate) == pytest.approx(-(2e6 * 2e-5 + 1e3 * 0.01))
    assert g.force(e, np.array([-0.1])) == 0.0  # spring and dashpot would press: the pad holds
    assert g.force(np.array([-1e-5])) == 0.0
    with pytest.raises(InvalidModelError):  # a dashpot of the other sign
        GapContacts(g.dofs, g.coeff, g.k_N_m, g.x_m, g.opening_m, g.piece,
                    c_Ns_m=np.array([1.0e3]))


def test_clamped_runs_are_batched_only_with_runs_of_the_same_lifting_pads():
    """At 2 and 3 mm (kept) no pad lifts in the mapping, so the runs' active sets are equal,
    but the pads the settlement disturbs, which may lift under the train, differ (55, 57):
    the two runs are stepped apart on one structure; two runs at 2 mm together."""
    from solver.batch import plan_groups

    def scenario(mm: float):
        return scenario_from_dict({"settlement": {"kind": "pier", "pier": 6, "amplitude_mm": mm},
                                   "solver": {"fastener_law": "clamped"}})

    groups = plan_groups([scenario(2.0), scenario(3.0), scenario(2.0)])
    assert sorted(g.indices for g in groups) == [(0, 2), (1,)]
    by = {g.indices: g for g in groups}
    a, b = by[(0, 2)].setups[0], by[(1,)].setups[0]
    assert a.model is b.model  # one factorised structure for the active set
    assert a.gaps is not None and b.gaps is not None and not a.gaps.same_geometry(b.gaps)
    assert (a.gaps.n, b.gaps.n) == (55, 57) and np.all(a.gaps.k_N_m < 0)
    # the disturbed zone: every pad whose force the settlement changes by more than 1 N
    x = a.gaps.x_m
    assert 120.0 < x.min() < 135.0 and 185.0 < x.max() < 195.0


def test_the_solver_refuses_a_preview_of_clamped_fasteners():
    from solver.fidelity import discretisation
    from solver.scenario import SolverSpec

    with pytest.raises(InvalidModelError) as err:
        discretisation(SolverSpec(fidelity="preview", fastener_law="clamped"))
    assert err.value.field == "solver.fidelity"
    assert discretisation(SolverSpec(fidelity="preview")).fidelity == "preview"
