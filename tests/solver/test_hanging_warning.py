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
