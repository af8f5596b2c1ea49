"""Threshold search on synthetic responses; grids, units and their combination."""

import math
from dataclasses import replace

import numpy as np
import pytest

from solver.errors import DivergenceError, InvalidModelError
from solver.scenario import (
    IrregularitySpec,
    Scenario,
    SettlementSpec,
    ThresholdSearchSpec,
    scenario_from_dict,
)
from solver.threshold import (
    Evaluation,
    combine,
    plan_units,
    run_unit,
    search_threshold,
)


def monotone(crossing_mm):
    """Wheel-load reduction rising linearly, reaching the 0.6 limit at ``crossing_mm``."""
    def evaluate(a):
        rate = 0.6 * a / crossing_mm
        return Evaluation(safe=rate <= 0.6, indices={"wheel_load_reduction_rate_max": rate},
                          governing="wheel_load_reduction_rate")
    return evaluate


@pytest.mark.parametrize("crossing, tol, expected_runs", [
    (28.3, 0.5, 8 + 5),    # 8 coarse points to 80 mm, bracket 10 mm -> ceil(log2 20) = 5
    (47.77, 0.1, 8 + 7),   # ceil(log2 100) = 7
    (61.0, 2.0, 8 + 3),    # ceil(log2 5) = 3
])
def test_monotone_response_finds_the_crossing_to_the_tolerance(crossing, tol, expected_runs):
    out = search_threshold(monotone(crossing), tolerance_mm=tol)
    assert crossing - tol <= out.threshold_mm <= crossing
    lo, hi = out.bracket_mm
    assert lo <= crossing < hi and hi - lo <= tol
    assert out.n_evaluations == expected_runs == len(out.evaluated)
    assert out.governing == "wheel_load_reduction_rate" and out.warnings == []
    amplitudes = [p["amplitude_mm"] for p in out.evaluated]
    assert amplitudes == sorted(amplitudes)
    assert all(p["safe"] == (p["amplitude_mm"] <= crossing) for p in out.evaluated)


def test_a_bound_that_is_not_a_multiple_of_the_step_is_evaluated():
    out = search_threshold(monotone(100.0), max_amplitude_mm=25.0)
    assert [p["amplitude_mm"] for p in out.evaluated] == [10.0, 20.0, 25.0]


def test_non_monotone_response_warns_and_keeps_the_first_crossing():
    def evaluate(a):  # unsafe only in a band [25, 35): the coarse 40 mm point is safe again
        return Evaluation(safe=not 25.0 <= a < 35.0, governing="carbody_acc_ms2")
    out = search_threshold(evaluate)
    assert 24.5 <= out.threshold_mm < 25.0
    assert any("not monotonic" in w and "40" in w for w in out.warnings)


def test_no_crossing_reports_the_bound():
    out = search_threshold(monotone(500.0), max_amplitude_mm=80.0)
    assert out.threshold_mm is None and out.bracket_mm is None
    assert out.n_evaluations == 8
    assert any("80 mm" in w for w in out.warnings)


def test_failing_already_at_small_amplitude_gives_zero_with_a_warning():
    out = search_threshold(monotone(0.2))  # safe only below 0.2 mm
    assert out.threshold_mm == 0.0
    assert out.bracket_mm[1] <= 0.5
    assert out.n_evaluations == 8 + 5 + 1  # and 0 mm itself, which is safe
    assert out.evaluated[0]["amplitude_mm"] == 0.0 and out.evaluated[0]["safe"]
    assert any("exceeded already at 0.3125 mm" in w for w in out.warnings)


def test_a_line_failing_without_settlement_is_named():
    def evaluate(a):
        return Evaluation(safe=False, governing="wheel_load_reduction_rate")
    out = search_threshold(evaluate)
    assert out.threshold_mm == 0.0 and out.n_evaluations == 8 + 5 + 1
    assert any("without any settlement" in w for w in out.warnings)


def test_diverged_run_counts_as_unsafe_with_a_warning():
    def evaluate(a):
        if a > 33.0:
            raise DivergenceError("runaway", time_s=1.0, step=10)
        return Evaluation(safe=True, governing="wheel_load_reduction_rate")
    out = search_threshold(evaluate)
    assert 32.5 <= out.threshold_mm <= 33.0
    assert out.governing == "error:diverged"
    assert any("diverged" in w for w in out.warnings)


def test_progress_reaches_one_and_bad_settings_are_refused():
    seen = []
    search_threshold(monotone(28.3), progress=seen.append)
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0)
    with pytest.raises(InvalidModelError):
        search_threshold(monotone(28.3), tolerance_mm=0.0)


# ------------------------------------------------------------------ plan, units, combine

def small_spec(**kw):
    args = {"speeds_kmh": [250.0, 350.0], "transition_lengths_m": [20.0, 40.0],
            "settlements": [SettlementSpec(kind="pier", pier=6), SettlementSpec(kind="bending")]}
    return ThresholdSearchSpec(**{**args, **kw})


def fake_simulator(scenario):
    """Threshold falls with speed, rises with transition length, and varies with the seed."""
    length_m = scenario.line.transition.length_m
    crossing = 28.0 * (350.0 / scenario.speed_kmh) * math.sqrt(length_m / 20)
    crossing *= 1.0 + 0.05 * (scenario.irregularity.seed or 0)
    if scenario.settlement.kind == "bending":
        crossing *= 0.7
    rate = 0.6 * scenario.settlement.amplitude_mm / crossing
    assert scenario.outputs.time_histories is False
    return {"summary": {"safe": rate <= 0.6, "governing": "wheel_load_reduction_rate",
                        "wheel_load_reduction_rate_max": rate, "carbody_acc_max_ms2": 0.3}}


def test_plan_units_spans_the_grid_with_independent_json_units():
    units = plan_units(small_spec())
    assert len(units) == 2 * 2 * 2
    keys = [u["key"] for u in units]
    assert keys[0] == {"kind": "pier", "pier": 6, "speed_kmh": 250.0, "transition_length_m": 20.0}
    assert keys[-1] == {"kind": "bending", "pier": None, "speed_kmh": 350.0,
                        "transition_length_m": 40.0}
    sc = scenario_from_dict(units[3]["scenario"])  # JSON round trip
    assert sc.speed_kmh == 350.0 and sc.line.transition.length_m == 40.0
    assert sc.settlement.kind == "pier" and sc.settlement.pier == 6
    assert sc.outputs.time_histories is False and sc.limits["standard"] == "TB10621-2014"
    assert [u["unit"] for u in units] == list(range(8))


def test_plan_refuses_what_cannot_be_searched():
    with pytest.raises(InvalidModelError) as err:
        plan_units(small_spec(settlements=[SettlementSpec(kind="profile")]))
    assert err.value.field == "settlements[0].kind"
    with pytest.raises(InvalidModelError) as err:
        plan_units(small_spec(settlements=[SettlementSpec(kind="pier", pier=9)]))
    assert err.value.field == "settlements[0].pier"
    with pytest.raises(InvalidModelError) as err:
        plan_units(small_spec(n_realizations=3))
    assert err.value.field == "n_realizations"
    with pytest.raises(InvalidModelError) as err:
        plan_units(small_spec(limits={"wheel_unloading": 0.5}))
    assert err.value.field == "limits.wheel_unloading"


def test_units_run_and_combine_into_rows():
    spec = small_spec()
    results = [run_unit(u, simulator=fake_simulator) for u in plan_units(spec)]
    out = combine(spec, results)
    assert out["complete"] and out["units_done"] == out["units_planned"] == 8
    rows = {(r["kind"], r["speed_kmh"], r["transition_length_m"]): r for r in out["rows"]}
    pier350 = rows[("pier", 350.0, 20.0)]
    assert 27.5 <= pier350["threshold_mm"] <= 28.0
    assert pier350["governing"] == "wheel_load_reduction_rate"
    assert pier350["evaluated"][0]["indices"]["carbody_acc_max_ms2"] == 0.3
    assert rows[("pier", 250.0, 20.0)]["threshold_mm"] > pier350["threshold_mm"]
    assert rows[("pier", 350.0, 40.0)]["threshold_mm"] > pier350["threshold_mm"]
    assert rows[("bending", 350.0, 20.0)]["threshold_mm"] < pier350["threshold_mm"]


def test_realisations_give_mean_and_5th_percentile():
    base = Scenario(irregularity=IrregularitySpec(kind="psd", spectrum="china_hsr", seed=0))
    spec = ThresholdSearchSpec(base=base, speeds_kmh=[350.0], transition_lengths_m=[20.0],
                               settlements=[SettlementSpec(kind="pier", pier=6)], n_realizations=4)
    units = plan_units(spec)
    assert [scenario_from_dict(u["scenario"]).irregularity.seed for u in units] == [0, 1, 2, 3]
    results = [run_unit(u, simulator=fake_simulator) for u in units]
    row = combine(spec, results)["rows"][0]
    each = [r["threshold_mm"] for r in row["realizations"]]
    assert row["threshold_mean_mm"] == pytest.approx(np.mean(each))
    assert row["threshold_p05_mm"] == pytest.approx(np.percentile(each, 5))
    assert row["threshold_mm"] == row["threshold_p05_mm"] < row["threshold_mean_mm"]
    assert {p["realization"] for p in row["evaluated"]} == {0, 1, 2, 3}


def test_partial_results_mark_pending_rows():
    spec = small_spec()
    units = plan_units(spec)
    out = combine(spec, [run_unit(units[0], simulator=fake_simulator)])
    assert not out["complete"] and out["units_done"] == 1
    assert out["rows"][0]["complete"] and out["rows"][0]["threshold_mm"] is not None
    assert not out["rows"][1]["complete"] and out["rows"][1]["threshold_mm"] is None


# ------------------------------------------------------------------ the real simulator, end to end

SMALL_LINE = {  # one 24 m span, 10 m transition, coarse mesh, 40 m run: ~2 s a run
    "speed_kmh": 300, "line": {"bridge": {"spans": 1, "span_length_m": 24.0},
                               "transition": {"length_m": 10.0}, "subgrade_length_m": 20.0},
    "run": {"distance_m": 40.0},
    "solver": {"dt_s": 5e-4, "soil_element_size_m": 1.0, "girder_element_length_m": 2.0},
}


def test_real_small_model_search_end_to_end():
    from solver.simulate import simulate

    spec = ThresholdSearchSpec(base=scenario_from_dict(SMALL_LINE), speeds_kmh=[300.0],
                               transition_lengths_m=[10.0],
                               settlements=[SettlementSpec(kind="bending")],
                               tolerance_mm=10.0, max_amplitude_mm=80.0)
    (unit,) = plan_units(spec)
    unit["search"]["coarse_step_mm"] = 40.0  # coarse settings: 40, 80, then 2 bisections
    result = combine(spec, [run_unit(unit)])
    row = result["rows"][0]
    assert result["complete"] and row["n_evaluations"] == len(row["evaluated"]) == 2 + 2
    # an 8 permil kink over 10 m at 300 km/h unloads a wheel beyond the 0.6 limit
    eighty = next(p for p in row["evaluated"] if p["amplitude_mm"] == 80.0)
    assert not eighty["safe"] and eighty["indices"]["wheel_load_reduction_rate_max"] > 0.6
    lo, hi = row["bracket_mm"]
    assert row["threshold_mm"] == lo and hi - lo <= 10.0
    for p in row["evaluated"]:  # every point is the simulator's own verdict at that amplitude
        assert p["safe"] == (p["indices"]["wheel_load_reduction_rate_max"] <= 0.6
                             and p["indices"]["carbody_acc_max_ms2"] <= 1.3)
    first_unsafe = min(p["amplitude_mm"] for p in row["evaluated"] if not p["safe"])
    assert hi == first_unsafe
    # re-running the simulator at the bracket's unsafe end gives the same verdict
    again = replace(scenario_from_dict(unit["scenario"]),
                    settlement=SettlementSpec(kind="bending", amplitude_mm=hi))
    assert simulate(again)["summary"]["safe"] is False
