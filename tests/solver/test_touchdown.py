"""Touch-down: separated interlayer pieces as compression-only gap contacts in the dynamics.

A rail on a soft bed hangs 1 mm above a row of stiff supports (the gap pieces); a
passing wheel pushes it down onto them, the pieces under it close and open again
behind it. The fast path (fixed factor, low-rank coupling) is held against the
reference integrator that assembles every piece's contact stiffness and re-factorises
at every Newton iteration, both engines against each other, a batch against its runs.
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

from solver.contact import GapContacts, hertz_force
from solver.integrate import Factor, integrate_batch
from solver.irregularity import SampledProfile
from solver.simulate import RunGeometry, couple, run_dynamics, run_input
from solver.vehicle import PRESETS, build_train

OPENING_M = 1.0e-3
GAP_K_N_M = 1.0e8  # per piece, at 0.3125 m: a support 16 x stiffer than the bed
X = np.arange(-30.0, 40.0, 0.3125)
FLAT = SampledProfile(np.array([-40.0, 50.0]), np.zeros(2))
GEOMETRY = RunGeometry(10.0, 1, 350 / 3.6, 1.5, 1e-4)  # front bogie over the pieces


@pytest.fixture(scope="module")
def model():
    track = beam_on_foundation(X, RAIL_EI_NM2, RAIL_MASS_KG_M, k_N_m2=2e7, c_Ns_m2=1e5)
    return couple(track, build_train(PRESETS["CRH380A"]))


GAP_C_NS_M = 5.0e3  # per piece: c/k = 5e-5 s, so a1 c = k at the 1e-4 s step (average
# acceleration, a1 = 2/dt): the dashpot doubles a closed piece's slope in the step


def _gaps(model, opening_m: float = OPENING_M, c_Ns_m: float | None = None) -> GapContacts:
    rail = model.structure.rail
    nodes = np.flatnonzero((rail.x_m >= 3.0) & (rail.x_m <= 16.0))
    q = nodes.size
    return GapContacts(rail.dofs[nodes, :1].astype(np.int64), np.ones((q, 1)),
                       np.full(q, GAP_K_N_M), rail.x_m[nodes], np.full(q, opening_m),
                       np.arange(q), c_Ns_m=None if c_Ns_m is None else np.full(q, c_Ns_m))


def _run(model, gaps, **kw):
    return run_dynamics(model, FLAT, GEOMETRY, gaps=gaps, record_gaps=True, **kw)


@pytest.fixture(scope="module")
def runs(model):
    gaps = _gaps(model)
    return gaps, {name: _run(model, gaps, **kw) for name, kw in (
        ("reference", {"integrator": "reference"}), ("compiled", {"engine": "compiled"}),
        ("numpy", {"engine": "numpy"}))}


def _closed(result) -> np.ndarray:
    return result.history.gap_compression_m > 0.0


def test_gaps_close_under_the_wheel_and_open_behind_it(runs):
    gaps, out = runs
    closed = _closed(out["reference"])
    assert closed[0].any() and closed.sum(axis=1).min() >= 2  # pieces carry the bogie
    changes = np.diff(closed.astype(int), axis=0)
    assert (changes == 1).sum() >= 3 and (changes == -1).sum() >= 3  # close ahead, open behind
    force = gaps.force(out["reference"].history.gap_compression_m)
    assert force.max() > 10e3  # N: the supports take a real share of the 61.7 kN wheel


def test_closing_gaps_through_the_fast_path_equal_the_reference(runs):
    gaps, out = runs
    ref = out["reference"]
    load = ref.static_wheel_load_N.max()
    for name in ("compiled", "numpy"):
        fast = out[name]
        assert fast.history.counters["engine"] == name
        assert np.max(np.abs(fast.wheel_rail_force_N - ref.wheel_rail_force_N)) < 1e-6 * load
        gap_error = gaps.force(fast.history.gap_compression_m) - gaps.force(
            ref.history.gap_compression_m)
        assert np.max(np.abs(gap_error)) < 1e-6 * load
        np.testing.assert_array_equal(_closed(fast)[1:], _closed(ref)[1:])
        assert fast.history.counters["gap_outside_max_m"] == 0.0
        assert fast.history.counters["factorizations"] == 1


def test_compiled_and_numpy_engines_agree(runs):
    _, out = runs
    """Equal to the Newton tolerance (1e-14 m of compression) and its effect on the state."""
    a, b = out["compiled"], out["numpy"]
    load = a.static_wheel_load_N.max()
    assert np.max(np.abs(a.wheel_rail_force_N - b.wheel_rail_force_N)) < 1e-9 * load
    np.testing.assert_allclose(a.history.gap_compression_m, b.history.gap_compression_m,
                               rtol=0, atol=1e-13)
    np.testing.assert_allclose(a.history.u_final, b.history.u_final, rtol=1e-10, atol=1e-12)
    assert a.history.counters["newton_iterations"] == b.history.counters["newton_iterations"]


def test_gap_force_is_zero_while_open_and_never_tensile(model, runs):
    """The last state is in equilibrium with the wheels' forces and k max(e, 0) of the
    pieces alone: an open piece that pulled, or a closed one that did not push, would
    leave a residual of its force."""
    gaps, out = runs
    hist = out["compiled"].history
    e = hist.gap_compression_m[-1]
    assert (e > 0).any() and (e < 0).any()
    system, u = model.system, hist.u_final
    path = run_input(model, FLAT, GEOMETRY, "average_acceleration", 0, gaps=gaps).contacts
    dz = path.compression(path.dofs.shape[0] - 1, u)
    f = system.f_N.copy()
    np.add.at(f, path.dofs[-1], -path.coeff[-1] * hertz_force(dz, path.hertz_G)[:, None])
    np.add.at(f, gaps.dofs, -gaps.coeff * gaps.force(gaps.compression(u))[:, None])
    residual = system.M @ hist.a_final + system.C @ hist.v_final + system.K @ u - f
    assert np.max(np.abs(residual)) < 1e-6 * out["compiled"].static_wheel_load_N.max()
    assert np.all(gaps.force(hist.gap_compression_m) >= 0.0)
    assert np.all(gaps.force(hist.gap_compression_m)[hist.gap_compression_m <= 0] == 0.0)


def test_touch_down_bounds_the_rail_by_its_opening(model, runs):
    """Without the pieces the rail sinks under the wheel as on the soft bed alone; with
    them it stops about where the supports take it (opening plus their compression)."""
    _, out = runs
    free = run_dynamics(model, FLAT, GEOMETRY)
    hanging = out["compiled"].rail_under_wheel_m[:2].max()
    assert free.rail_under_wheel_m[:2].max() > 1.3e-3
    assert OPENING_M < hanging < 1.15e-3


def test_a_batch_of_openings_equals_its_runs_one_at_a_time(model):
    openings = (0.8e-3, 1.2e-3)
    runs = [run_input(model, FLAT, GEOMETRY, "average_acceleration", 0,
                      gaps=_gaps(model, o), record_gaps=True) for o in openings]
    factor = Factor(model.system.effective_stiffness(runs[0].scheme, runs[0].dt_s))
    for engine in ("compiled", "numpy"):
        together = integrate_batch(runs, factor=factor, engine=engine)
        for run, h in zip(runs, together, strict=True):
            alone = integrate_batch([run], factor=factor, engine=engine)[0]
            np.testing.assert_allclose(h.contact_force_N, alone.contact_force_N, rtol=0,
                                       atol=1e-9 * np.max(h.contact_force_N))
            np.testing.assert_allclose(h.gap_compression_m, alone.gap_compression_m, rtol=0,
                                       atol=1e-13)
        assert not np.allclose(together[0].contact_force_N, together[1].contact_force_N)


def test_runs_with_different_gap_pieces_are_not_batched(model):
    a = run_input(model, FLAT, GEOMETRY, "average_acceleration", 0, gaps=_gaps(model))
    other = _gaps(model)
    b = replace(a, gaps=replace(other, k_N_m=2 * other.k_N_m))
    with pytest.raises(Exception, match="share"):
        integrate_batch([a, b])


@pytest.mark.slow
def test_hanging_track_over_a_settled_abutment_equals_the_reference():
    """The line model (two spans, coarse mesh), its abutment (pier 3) settled 20 mm, hanging
    (the pieces with their layers' dashpots): the track hangs over the girder's end and its
    pieces there, and near 31-35 m on the girder, close and open again as the front bogie
    comes (24 closings, 16 openings in these 6 m)."""
    from solver.scenario import scenario_from_dict
    from solver.simulate import prepare_run

    setup = prepare_run(scenario_from_dict({
        "line": {"bridge": {"spans": 2}, "subgrade_length_m": 30.0},
        "solver": {"soil_element_size_m": 1.0, "girder_element_length_m": 2.0,
                   "separated_springs": "removed"},
        "settlement": {"kind": "pier", "pier": 3, "amplitude_mm": 20.0}}))
    assert setup.gaps is not None and np.any(setup.gaps.damping > 0)  # the layers' dashpots
    geometry = RunGeometry(55.0, 1, setup.geometry.speed_ms, 6.0, setup.geometry.dt_s)
    out = {name: run_dynamics(setup.model, setup.profile, geometry, gaps=setup.gaps,
                              record_gaps=True, **kw)
           for name, kw in (("reference", {"integrator": "reference"}), ("fast", {}))}
    ref, fast = out["reference"], out["fast"]
    closed = _closed(ref)
    changes = np.diff(closed.astype(int), axis=0)
    assert (changes == 1).sum() >= 20 and (changes == -1).sum() >= 12
    load = ref.static_wheel_load_N.max()
    assert np.max(np.abs(fast.wheel_rail_force_N - ref.wheel_rail_force_N)) < 1e-6 * load
    g = setup.gaps
    gap_error = g.force(fast.history.gap_compression_m) - g.force(ref.history.gap_compression_m)
    assert np.max(np.abs(gap_error)) < 1e-6 * load
    assert fast.history.counters["gap_outside_max_m"] == 0.0


@pytest.fixture(scope="module")
def damped(model):
    """The same pieces with their dashpots (a closed piece: max(k e + c de/dt, 0))."""
    gaps = _gaps(model, c_Ns_m=GAP_C_NS_M)
    return gaps, {name: _run(model, gaps, **kw) for name, kw in (
        ("reference", {"integrator": "reference"}), ("compiled", {"engine": "compiled"}),
        ("numpy", {"engine": "numpy"}))}


def test_closing_damped_gaps_through_the_fast_path_equal_the_reference(damped, runs):
    gaps, out = damped
    ref = out["reference"]
    load = ref.static_wheel_load_N.max()
    assert_fast_paths_match_reference(out, GAP_K_N_M)
    a, b = out["compiled"], out["numpy"]
    assert a.history.counters["newton_iterations"] == b.history.counters["newton_iterations"]
    # the dashpots act (the smallest wheel force 57.41 against 57.34 kN undamped), a
    # hundred times above the paths' agreement
    undamped = runs[1]["reference"]
    assert np.max(np.abs(ref.wheel_rail_force_N - undamped.wheel_rail_force_N)) > 1e-4 * load
    # and the tension cut engages: at some levels a closed piece's spring pushes while its
    # whole force would pull (de/dt: Newmark's, v' = 2 (u' - u) / dt - v from rest)
    e = ref.history.gap_compression_m
    rate = np.zeros_like(e)
    for j in range(1, e.shape[0]):
        rate[j] = 2.0 * (e[j] - e[j - 1]) / GEOMETRY.dt_s - rate[j - 1]
    assert np.sum((e > 0) & (GAP_K_N_M * e + GAP_C_NS_M * rate < 0)) >= 1


def test_a_closed_piece_carries_its_dashpot_and_lets_go_when_its_whole_force_would_pull(
        model, damped):
    """The last state is in equilibrium with the wheels' forces and the pieces'
    max(k e + c de/dt, 0) where closed at the last two levels (de/dt = g v of that state),
    0 where open. Leaving out the dashpot's force leaves a residual of it."""
    gaps, out = damped
    hist = out["compiled"].history
    system, u, v = model.system, hist.u_final, hist.v_final
    e, rate = gaps.compression(u), gaps.rate(v)
    before = hist.gap_compression_m[-2]
    closed = e > 0
    assert closed.any() and (~closed).any()
    assert np.max(np.abs(GAP_C_NS_M * rate[closed])) > 1.0  # N: the dashpot force is real
    path = run_input(model, FLAT, GEOMETRY, "average_acceleration", 0, gaps=gaps).contacts
    dz = path.compression(path.dofs.shape[0] - 1, u)
    load = out["compiled"].static_wheel_load_N.max()

    def residual(gap_force):
        f = system.f_N.copy()
        np.add.at(f, path.dofs[-1], -path.coeff[-1] * hertz_force(dz, path.hertz_G)[:, None])
        np.add.at(f, gaps.dofs, -gaps.coeff * gap_force[:, None])
        return np.max(np.abs(system.M @ hist.a_final + system.C @ v + system.K @ u - f))

    assert residual(gaps.force(e, rate, before)) < 1e-6 * load
    assert residual(gaps.force(e)) > 100 * residual(gaps.force(e, rate, before))  # spring alone


def test_in_the_step_a_gap_closes_it_carries_its_spring_alone(model, damped):
    """The run stopped at a level where pieces have just closed: its last state is in
    equilibrium with those pieces' springs alone and the held pieces' springs and dashpots;
    a dashpot from the instant of closing (held wherever e > 0) leaves a residual."""
    gaps, out = damped
    e = out["reference"].history.gap_compression_m
    closing = np.flatnonzero(((e[1:] > 0) & (e[:-1] <= 0)).any(axis=1)) + 1
    assert closing.size >= 3
    step = int(closing[len(closing) // 2])
    short = RunGeometry(GEOMETRY.x_front_start_m, 1, GEOMETRY.speed_ms,
                        step * GEOMETRY.speed_ms * GEOMETRY.dt_s, GEOMETRY.dt_s)
    assert short.n_steps == step
    run = run_dynamics(model, FLAT, short, gaps=gaps, record_gaps=True, engine="compiled")
    hist = run.history
    u, v = hist.u_final, hist.v_final
    now, before = hist.gap_compression_m[-1], hist.gap_compression_m[-2]
    just = (now > 0) & (before <= 0)
    assert just.any()
    rate = gaps.rate(v)
    assert np.max(np.abs(GAP_C_NS_M * rate[just])) > 1.0  # N: what a dashpot would add
    system = model.system
    path = run_input(model, FLAT, short, "average_acceleration", 0, gaps=gaps).contacts
    dz = path.compression(step, u)
    load = run.static_wheel_load_N.max()

    def residual(gap_force):
        f = system.f_N.copy()
        np.add.at(f, path.dofs[step], -path.coeff[step] * hertz_force(dz, path.hertz_G)[:, None])
        np.add.at(f, gaps.dofs, -gaps.coeff * gap_force[:, None])
        return np.max(np.abs(system.M @ hist.a_final + system.C @ v + system.K @ u - f))

    assert residual(gaps.force(now, rate, before)) < 1e-6 * load
    assert residual(gaps.force(now, rate)) > 10 * residual(gaps.force(now, rate, before))


def test_a_batch_of_damped_openings_equals_the_reference(model):
    """Runs with different openings stepped together: each piece's dashpot offset is its
    own run's (a1 o - g w2), in both engines."""
    from solver.reference import integrate_reference

    runs = [run_input(model, FLAT, GEOMETRY, "average_acceleration", 0,
                      gaps=_gaps(model, o, c_Ns_m=GAP_C_NS_M), record_gaps=True)
            for o in (0.8e-3, 1.2e-3)]
    refs = [integrate_reference(r) for r in runs]
    factor = Factor(model.system.effective_stiffness(runs[0].scheme, runs[0].dt_s))
    for engine in ("compiled", "numpy"):
        for ref, h in zip(refs, integrate_batch(runs, factor=factor, engine=engine), strict=True):
            load = ref.contact_force_N.max()
            assert np.max(np.abs(h.contact_force_N - ref.contact_force_N)) < 1e-6 * load
            assert GAP_K_N_M * np.max(np.abs(h.gap_compression_m - ref.gap_compression_m)) \
                < 1e-6 * load


def test_the_gap_law_is_kelvin_voigt_with_the_tension_cut():
    """Spring alone in the step a gap closes (or at rest); spring and dashpot while it stays
    closed, until the whole force would pull."""
    g = GapContacts(np.zeros((5, 1), dtype=np.int64), np.ones((5, 1)), np.full(5, 2.0),
                    np.arange(5.0), np.zeros(5), np.arange(5), c_Ns_m=np.full(5, 10.0))
    e, rate = np.array([-1.0, 1.0, 1.0, 1.0, 1.0]), np.array([5.0, 0.1, -0.1, -0.3, 0.4])
    before = np.array([1.0, 1.0, 1.0, 1.0, -1.0])  # the last piece has just closed
    # held from the last level, a piece lets go when its whole force would pull, so the
    # first, just past zero but closing fast, still pushes (within its step): 2 (-1) + 10 * 5
    np.testing.assert_allclose(g.force(e, rate, before), [48.0, 3.0, 1.0, 0.0, 2.0])
    np.testing.assert_allclose(g.force(e), [0.0, 2.0, 2.0, 2.0, 2.0])  # at rest: the spring
    # in a step (a1 = 4): closed before, slope k + a1 c, offset c (a1 o - g w2); else k, 0
    law = g.step_law(4.0, np.full(5, 0.5), before, np.full(5, 1.0))
    np.testing.assert_allclose(law.slope_N_m, [42.0, 42.0, 42.0, 42.0, 2.0])
    np.testing.assert_allclose(law.offset_N, [10.0, 10.0, 10.0, 10.0, 0.0])
    np.testing.assert_array_equal(law.lin_slope_N_m, 0.0)  # a gap's dashpot: inside the max
    np.testing.assert_array_equal(law.lin_offset_N, 0.0)
    P, D = g.law(np.array([-0.5, 0.1, -0.2, 1.0, -1.0]), law)
    np.testing.assert_allclose(P, [0.0, 14.2, 1.6, 52.0, 0.0])
    np.testing.assert_allclose(D, [0.0, 42.0, 42.0, 42.0, 0.0])
    with pytest.raises(Exception, match="dashpots"):
        replace(g, c_Ns_m=np.full(5, -1.0))


def test_a_piece_closing_outside_the_live_set_is_solved_again_with_it_live(model, runs,
                                                                         monkeypatch):
    """No window and no look-ahead: no piece is live before it closes. Each closure is
    found after its step, which is solved again from the free state with the piece live,
    so the run still equals the reference (which has every piece at every iteration).
    Without the re-solve the pieces would carry nothing and the rail sink to the bed."""
    import solver.coupling as coupling
    import solver.integrate as integrate

    gaps, out = runs
    ref = out["reference"]
    load = ref.static_wheel_load_N.max()
    for module in (integrate, coupling):  # the compiled engine's and the numpy engine's
        monkeypatch.setattr(module, "GAP_LOOKAHEAD_STEPS", -1e9)
    blind = replace(gaps, window_m=-100.0)  # lo > hi at every level: an empty window
    for engine in ("compiled", "numpy"):
        fast = _run(model, blind, engine=engine)
        counters = fast.history.counters
        assert counters["gap_resolved_steps"] >= 3 and counters["gap_outside_max_m"] > 1e-7
        assert np.max(np.abs(fast.wheel_rail_force_N - ref.wheel_rail_force_N)) < 1e-6 * load
        gap_error = gaps.force(fast.history.gap_compression_m) - gaps.force(
            ref.history.gap_compression_m)
        assert np.max(np.abs(gap_error)) < 1e-6 * load


def test_the_window_alone_needs_no_second_solve(runs):
    _, out = runs
    assert out["compiled"].history.counters["gap_resolved_steps"] == 0


def test_a_step_too_long_for_the_touch_down_stops_the_run_when_such_a_piece_closes():
    """The reliability tests' coarse line (abutment settled 5 mm, friction wall, 5e-4 s
    steps): its stiffest separated piece (base plate on the fill, 2e10 N/m) is 1.8 times
    stiffer than the step resolves (k g K_eff^-1 g^T); the average-acceleration rule gains
    energy each time such a piece opens and the run diverged at t = 1.1 s (the reference
    integrator at 1.07 s). It stops when the first such piece closes (about 0.9 s), naming
    the step; with 1e-4 s it runs."""
    from solver.errors import InvalidModelError
    from solver.scenario import scenario_from_dict
    from solver.simulate import prepare_run

    line = {"speed_kmh": 300, "line": {"bridge": {"spans": 2}, "subgrade_length_m": 30},
            "settlement": {"kind": "pier", "pier": 3, "amplitude_mm": 5}}
    mesh = {"soil_element_size_m": 2.0, "girder_element_length_m": 4.0,
            "separated_springs": "removed"}
    coarse = prepare_run(scenario_from_dict({**line, "solver": {**mesh, "dt_s": 5e-4}}))
    assert coarse.gaps is not None and coarse.gaps.opening_m.max() > 2.5e-3  # m: it hangs
    for engine in ("compiled", "numpy"):
        with pytest.raises(InvalidModelError, match="solver.dt_s") as err:
            run_dynamics(coarse.model, coarse.profile, coarse.geometry, gaps=coarse.gaps,
                         engine=engine)
        assert err.value.field == "solver.dt_s" and "closed at t = 0.9" in str(err.value)
    fine = prepare_run(scenario_from_dict({**line, "solver": {**mesh, "dt_s": 1e-4},
                                           "run": {"distance_m": 0.5}}))
    result = run_dynamics(fine.model, fine.profile, fine.geometry, gaps=fine.gaps)
    assert result.history.counters["gap_contacts"] == coarse.gaps.n
