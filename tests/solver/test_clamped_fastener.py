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
    # both engines report the largest lift-off of the run (after the start), the reference's
    e = out["reference"].history.gap_compression_m[1:]
    for name in ("compiled", "numpy"):
        assert out[name].history.counters["pad_lift_max_m"] == pytest.approx(e.max(), rel=1e-6)
    assert all(out[name].history.counters["factorizations"] == 1 for name in ("compiled", "numpy"))


def test_a_lifting_pad_carries_the_pad_in_compression_only_less_the_linear_pad():
    """The lift-off contact's force P makes the fastener's pad the physical one: the linear
    pad (in the structure) less P is the pad in compression only, P_lin - P = P_pad, with
    compression d = -e of the pad and its rate d' = -de/dt. Seated at the last level the pad
    is Kelvin-Voigt with the tension cut, max(k d + c d', 0); lifted there, its spring alone
    where it reseats, k max(d, 0) (no dashpot across the jump, as a closing gap). A step's
    law (rate a1 (e + o) - g w2) gives the same force as the law in the rate."""
    k, c = 2.0e6, 1.0e3
    g = GapContacts(np.zeros((1, 1), dtype=np.int64), np.ones((1, 1)), np.array([-k]),
                    np.zeros(1), np.array([1e-5]), np.zeros(1, dtype=np.int64),
                    c_Ns_m=np.array([-c]))
    rng = np.random.default_rng(7)
    for _ in range(200):
        e, rate, before = rng.normal(0, 2e-5), rng.normal(0, 0.02), rng.normal(0, 2e-5)
        d, dd = -e, -rate
        pad = max(k * d + c * dd, 0.0) if before <= 0.0 else k * max(d, 0.0)
        linear = k * d + c * dd
        force = float(g.force(np.array([e]), np.array([rate]), np.array([before]))[0])
        assert force == pytest.approx(linear - pad, rel=1e-12, abs=1e-9)
        assert pad >= 0.0 and (before <= 0.0 or d > 0.0 or pad == 0.0)
        # the step's law at this e, with the rate a1 (e + o) - g w2 (a1 = 2e4, o = 1e-5)
        a1, o = 2.0e4, 1e-5
        g_w2 = a1 * (e + o) - rate
        law = g.step_law(a1, np.array([o]), np.array([before]), np.array([g_w2]))
        p_law, slope = g.law(np.array([e]), law)
        assert float(p_law[0]) == pytest.approx(force, rel=1e-9, abs=1e-6)
        # its slope is the force's derivative in e along the step (finite difference)
        h = 1e-9
        p_h = float(g.law(np.array([e + h]), law)[0][0])
        assert (p_h - float(p_law[0])) / h == pytest.approx(float(slope[0]), rel=1e-4, abs=1.0)
    assert g.force(np.array([-1e-5])) == 0.0  # at rest, seated: nothing taken off
    with pytest.raises(InvalidModelError):  # a dashpot of the other sign
        GapContacts(g.dofs, g.coeff, g.k_N_m, g.x_m, g.opening_m, g.piece,
                    c_Ns_m=np.array([1.0e3]))


def test_clamped_runs_of_one_active_set_step_together_on_the_union_of_their_pads():
    """At 2 and 3 mm (kept) no pad lifts in the mapping, so the runs' active sets are equal,
    but the pads the settlement disturbs differ (55 and 57 alone): stepped together, each
    run carries the union of them, open by its own pads' settled compressions."""
    from solver.batch import plan_groups
    from solver.simulate import prepare_run

    def scenario(mm: float):
        return scenario_from_dict({"settlement": {"kind": "pier", "pier": 6, "amplitude_mm": mm},
                                   "solver": {"fastener_law": "clamped"}})

    alone = [prepare_run(scenario(mm)).gaps for mm in (2.0, 3.0)]
    assert [g.n for g in alone] == [55, 57]
    (group,) = plan_groups([scenario(2.0), scenario(3.0)])
    a, b = group.setups
    assert a.gaps.same_geometry(b.gaps) and np.all(a.gaps.k_N_m < 0)
    union = np.union1d(alone[0].piece, alone[1].piece)
    np.testing.assert_array_equal(np.sort(a.gaps.piece), union)
    for s in (a, b):
        np.testing.assert_allclose(s.gaps.opening_m, s.mapping.pad_compression_m[s.gaps.piece])
    # the disturbed zone: every pad whose force the settlement changes by more than 1 N
    assert 120.0 < a.gaps.x_m.min() < 135.0 and 185.0 < a.gaps.x_m.max() < 195.0


def test_the_solver_refuses_a_preview_of_clamped_fasteners():
    from solver.fidelity import discretisation
    from solver.scenario import SolverSpec

    with pytest.raises(InvalidModelError) as err:
        discretisation(SolverSpec(fidelity="preview", fastener_law="clamped"))
    assert err.value.field == "solver.fidelity"
    assert discretisation(SolverSpec(fidelity="preview")).fidelity == "preview"


def test_a_clamped_run_s_lift_off_contacts_are_its_pads_on_their_elongation():
    """The run's lift-off contacts: each a pad's row negated (its elongation), open by the
    pad's settled compression, the pad's spring and dashpot negative; at a low clamp force
    (0.5 kN) every pad pressed by less than LIFT_MARGIN_N is one, settled or not."""
    from solver.simulate import LIFT_MARGIN_N, prepare_run

    setup = prepare_run(scenario_from_dict({
        "settlement": {"kind": "pier", "pier": 6, "amplitude_mm": 2.0},
        "solver": {"fastener_law": "clamped"}}))
    gaps, mapping = setup.gaps, setup.mapping
    assert gaps is not None and np.all(gaps.k_N_m < 0) and np.all(gaps.damping < 0)
    pads = np.flatnonzero(np.isfinite(mapping.pad_compression_m))
    assert np.all(np.isin(gaps.piece, pads))
    np.testing.assert_allclose(gaps.opening_m, mapping.pad_compression_m[gaps.piece], rtol=1e-12)
    assert np.all(gaps.compression(np.zeros(setup.model.structure.K.shape[0])) < 0)  # seated
    # the row: rail up less slab up (a pad's compression row is rail down less slab down)
    rail = setup.model.structure.rail.dofs[:, 0]
    j = int(np.argmin(np.abs(gaps.x_m - 163.1)))
    on_rail = np.isin(gaps.dofs[j], rail) & (gaps.coeff[j] != 0)
    assert on_rail.sum() == 1 and gaps.coeff[j][on_rail][0] == pytest.approx(-1.0)
    low = prepare_run(scenario_from_dict({"solver": {"fastener_law": "clamped"},
                                          "line": {"track": {"fastener_clamp_force_N": 500.0}}}))
    pressed = low.mapping.pad_compression_m[pads] * -low.gaps.k_N_m.max()
    assert low.gaps.n >= np.sum(pressed < LIFT_MARGIN_N) > 400


def test_gap_contacts_too_many_for_their_memory_stop_the_run_before_it_allocates(monkeypatch):
    """A low clamp force makes every pad a lift-off contact: their dense columns of K_eff^-1
    are priced before they are allocated, and a run over GAP_ROWS_MAX_BYTES stops naming
    the option (a resource limit, not an exhausted host)."""
    import solver.coupling as coupling
    from solver.errors import ResourceLimitError

    track = beam_on_foundation(X, RAIL_EI_NM2, RAIL_MASS_KG_M, k_N_m2=BED_K_N_M2,
                               c_Ns_m2=BED_C_NS_M2)
    model = couple(track, build_train(PRESETS["CRH380A"]))
    rail = model.structure.rail
    q = rail.x_m.size
    gaps = GapContacts(rail.dofs[:, :1].astype(np.int64), -np.ones((q, 1)), np.full(q, -1e6),
                       rail.x_m, np.full(q, PRESSED_M), np.arange(q))
    n = model.structure.K.shape[0]  # the structure's DOFs; the run's add the train's
    monkeypatch.setattr(coupling, "GAP_ROWS_MAX_BYTES", 8 * q * (n + q) - 1)
    with pytest.raises(ResourceLimitError) as err:
        run_dynamics(model, FLAT, GEOMETRY, gaps=gaps)
    assert err.value.field == "solver.fastener_law" and "MiB of influence" in str(err.value)
