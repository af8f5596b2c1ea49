"""A kept run names the gap its settlement opens (``track_hangs``): the verdict of a kept
run does not see the hanging track, so the result says where it hangs and by how much."""

from __future__ import annotations

from dataclasses import replace

import pytest

from solver.assembly import build_line_model
from solver.mapping import solve_mapping
from solver.scenario import SettlementSpec, scenario_from_dict
from solver.simulate import HANGING_WARN_M, hanging_track_warning


@pytest.fixture(scope="module")
def line():
    sc = scenario_from_dict({})
    return sc, build_line_model(sc.line, sc.solver)


@pytest.mark.parametrize("amplitude_mm, hangs", [(0.0, False), (1.4, False), (2.0, True),
                                                  (10.0, True)])
def test_a_kept_run_warns_where_the_settlement_opens_a_layer(line, amplitude_mm, hangs):
    sc, model = line
    settlement = SettlementSpec(kind="pier", pier=6, amplitude_mm=amplitude_mm)
    mapping = solve_mapping(model, settlement)
    kept = replace(sc, settlement=settlement)
    warning = hanging_track_warning(kept, mapping)
    assert (warning is not None) is hangs
    summary = mapping.summary()
    assert summary["layer_opening_max_mm"] == pytest.approx(1e3 * mapping.layer_opening_max_m)
    if not hangs:  # the undisturbed line's sub-micrometre openings at the soil's ends
        assert mapping.layer_opening_max_m < 0.1 * HANGING_WARN_M
        return
    assert warning["code"] == "track_hangs"
    # the slab over the girder's end, held up at the abutment by the rail
    assert summary["layer_opening_x_m"] == pytest.approx(163.40, abs=0.05)
    assert f"{1e3 * mapping.layer_opening_max_m:.3g} mm" in warning["message"]
    if amplitude_mm == 2.0:
        assert mapping.layer_opening_max_m == pytest.approx(0.268e-3, rel=0.02)
    # a hanging run models the gap itself: no warning
    removed = replace(kept, solver=replace(kept.solver, separated_springs="removed"))
    assert hanging_track_warning(removed, mapping) is None


def test_a_gap_the_line_has_without_settlement_is_not_the_settlements():
    """A smooth wall leaves the slab's end 0.09 mm off its mortar under the track's weight
    alone: that gap is the line's, the same with or without a settlement, so it warns of
    nothing; 1.4 mm at pier 6 opens it 0.65 mm more, which does."""
    sc = scenario_from_dict({"line": {"abutment_interface": "free"}})
    model = build_line_model(sc.line, sc.solver)
    for amplitude_mm, hangs in ((0.0, False), (1.4, True)):
        settlement = SettlementSpec(kind="pier", pier=6, amplitude_mm=amplitude_mm)
        mapping = solve_mapping(model, settlement)
        assert mapping.opening_m.max() > 0.05e-3  # the line's own gap is there either way
        warning = hanging_track_warning(replace(sc, settlement=settlement), mapping)
        assert (warning is not None) is hangs
        if hangs:
            assert mapping.layer_opening_max_m == pytest.approx(0.6485e-3, rel=0.02)


@pytest.mark.parametrize("amplitude_mm, clamp_kN, warns", [
    (2.0, 18.0, False), (10.0, 18.0, True), (10.0, 25.0, False), (20.0, 18.0, True)])
def test_a_run_says_when_its_settlement_pulls_a_fastener_beyond_its_clamp(
        line, amplitude_mm, clamp_kN, warns):
    """Pier 6: the fasteners at the hanging slab's end take 12.0 kN more tension at 2 mm and
    19.0 kN at 10 mm (docs/model.md), against a WJ-8's 18 kN clamping force."""
    import numpy as np

    from solver.simulate import fastener_clamp_warning

    sc, model = line
    settlement = SettlementSpec(kind="pier", pier=6, amplitude_mm=amplitude_mm)
    mapping = solve_mapping(model, settlement)
    scenario = replace(sc, settlement=settlement,
                       line=replace(sc.line, track={"fastener_clamp_force_N": 1e3 * clamp_kN}))
    warning = fastener_clamp_warning(scenario, mapping)
    tension = -np.nanmin(mapping.fastener_force_N)
    assert (warning is not None) is warns is bool(tension > 1e3 * clamp_kN)
    if warns:
        assert warning["code"] == "fastener_beyond_clamp"
        assert f"{tension / 1e3:.3g} kN in tension" in warning["message"]
        # over the hanging slab's end, or the first fastener on the next slab
        assert "x = 163.1 m" in warning["message"] or "x = 164.5 m" in warning["message"]


def test_clamped_fasteners_follow_the_lift_off_instead_of_warning(line):
    """At 10 mm the linear fastener at the slab's end is pulled 19.0 kN and warns; clamped,
    its pad lifts off (by 12 um), the pull stays at the clamp force's 17.7 kN and the run
    does not warn, and the track still hangs (the interlayer gap is no fastener's)."""
    import numpy as np

    from solver.simulate import fastener_clamp_warning

    sc, _ = line
    clamped = replace(sc, settlement=SettlementSpec(kind="pier", pier=6, amplitude_mm=10.0),
                      solver=replace(sc.solver, fastener_law="clamped"))
    model = build_line_model(clamped.line, clamped.solver)
    mapping = solve_mapping(model, clamped.settlement)
    assert fastener_clamp_warning(clamped, mapping) is None
    assert 17.5e3 < -np.nanmin(mapping.fastener_force_N) < 18.0e3
    assert 5e-6 < mapping.fastener_lift_max_m < 30e-6
    assert mapping.fastener_lift_x_m == pytest.approx(164.5, abs=0.1)
    assert hanging_track_warning(clamped, mapping) is not None
    assert mapping.layer_opening_max_m == pytest.approx(7.67e-3, rel=0.01)
