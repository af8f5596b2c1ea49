"""A run that stops short of the settled zone or the transition says so in its result."""

from __future__ import annotations

import pytest

from solver.coverage import coverage_warnings, covered_m, settled_zone_m
from solver.scenario import LineSpec, SettlementSpec, scenario_from_dict
from solver.simulate import simulate
from solver.threshold import combine

LINE = LineSpec()  # 5 x 32.7 m spans: abutment (pier 6) at 163.5 m, 20 m transition
TRAIN_M = 17.5  # wheel 4 behind wheel 1


def codes(warnings: list[dict]) -> list[str]:
    return [w["code"] for w in warnings]


@pytest.mark.parametrize(("settlement", "zone"), [
    (SettlementSpec(kind="pier", pier=3, amplitude_mm=5.0), (32.7, 98.1)),
    (SettlementSpec(kind="pier", pier=1, amplitude_mm=5.0), (0.0, 32.7)),
    (SettlementSpec(kind="pier", pier=6, amplitude_mm=5.0), (130.8, 163.5)),
    (SettlementSpec(kind="bending", amplitude_mm=5.0), (163.5, 183.5)),
    (SettlementSpec(kind="profile", piers_mm=[0, 0, 0, 2, 0, 0]), (65.4, 130.8)),
    # the abutment and the soil settle together by 3 mm: the rail bends on the last span only
    (SettlementSpec(kind="profile", piers_mm=[0, 0, 0, 0, 0, 3],
                    soil_points=[[163.5, 3.0], [253.5, 3.0]]), (130.8, 163.5)),
    (SettlementSpec(kind="profile", piers_mm=[0] * 6, soil_points=[[170.0, 0.0], [200.0, 4.0]]),
     (170.0, 200.0)),
    (SettlementSpec(kind="pier", pier=4, amplitude_mm=0.0), None),
    (SettlementSpec(kind="none"), None),
])
def test_settled_zone_is_where_the_supports_change_level(settlement, zone):
    got = settled_zone_m(settlement, LINE)
    assert got == (None if zone is None else pytest.approx(zone, abs=1e-5))


def test_every_wheel_covers_from_the_front_start_to_the_last_end():
    assert covered_m(-10.0, 1, 40.0, TRAIN_M) == pytest.approx((-10.0, 12.5))
    assert covered_m(263.5, -1, 100.0, TRAIN_M) == pytest.approx((181.0, 263.5))


def test_a_40_m_run_short_of_the_settled_pier_warns_with_the_gap():
    w = coverage_warnings(SettlementSpec(kind="pier", pier=6, amplitude_mm=10.0), LINE,
                          -10.0, 1, 40.0, TRAIN_M)
    assert codes(w) == ["run_misses_settled_zone", "run_misses_transition"]
    assert "130.8..163.5 m" in w[0]["message"] and "12.5 m" in w[0]["message"]
    # the full default run (256 m from -10 m) covers both
    assert coverage_warnings(SettlementSpec(kind="pier", pier=6, amplitude_mm=10.0), LINE,
                             -10.0, 1, 256.0, TRAIN_M) == []
    # one that ends with its last wheel 1 m before the transition's end
    short = 183.5 - 1.0 + TRAIN_M + 10.0
    w = coverage_warnings(SettlementSpec(kind="bending", amplitude_mm=10.0), LINE,
                          -10.0, 1, short, TRAIN_M)
    assert codes(w) == ["run_misses_settled_zone", "run_misses_transition"]
    assert "ends 1.0 m short of its end" in w[1]["message"]


def test_simulation_result_carries_the_warnings():
    result = simulate(scenario_from_dict({
        "settlement": {"kind": "pier", "pier": 6, "amplitude_mm": 5.0},
        "run": {"start_m": 20.0, "distance_m": 6.0}, "outputs": {"time_histories": False}}))
    # and the kept springs bridge the gap 5 mm at pier 6 opens under the slab at the abutment
    assert codes(result["warnings"]) == ["run_misses_settled_zone", "run_misses_transition",
                                         "track_hangs"]
    assert result["summary"]["safe"] in (True, False)  # the verdict is still given


def test_threshold_rows_and_result_carry_the_warnings():
    spec = {"base": {"run": {"distance_m": 40.0}}, "speeds_kmh": [350.0],
            "transition_lengths_m": [20.0], "settlements": [{"kind": "pier", "pier": 6}]}
    out = combine(spec, [])  # no run done yet: the rows exist, with what they will cover
    row = out["rows"][0]
    assert row["warnings"][0].startswith("the run does not cover the settled zone 130.8..163.5")
    assert out["warnings"][0].startswith("pier 6, L = 20 m, 350 km/h: the run does not cover")
    full = combine({**spec, "base": {}}, [])
    assert full["rows"][0]["warnings"] == [] and full["warnings"] == []
