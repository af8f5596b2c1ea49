"""Settlement threshold search (SPEC section 2.8).

The threshold δ* of one case (settlement kind and pier, speed, transition
length, irregularity draw) is the largest settlement amplitude such that every
selected limit holds for **all** δ ≤ δ*. :func:`search_threshold` finds it
with a coarse scan from ``coarse_step_mm`` up to ``max_amplitude_mm`` (every
coarse point is run, so a response that becomes safe again is seen and
flagged), brackets the first failing coarse point with the last safe one below
it (0 mm when the first point already fails) and bisects the bracket to
``tolerance_mm``; when no safe amplitude is found, 0 mm itself is run to say whether
the unsettled line already fails. The reported threshold is the bracket's safe end (at most
``tolerance_mm`` below the true first crossing). Every evaluated point is kept.

A search request (:class:`solver.scenario.ThresholdSearchSpec`) spans
settlement kinds × speeds × transition lengths × ``n_realizations`` random
irregularity draws. :func:`plan_units` splits it into independent JSON units
(one row × one realisation: a whole search), :func:`run_unit` runs one with the
real simulator, :func:`combine` assembles the SPEC section 3.1 result (with the
threshold's mean and 5th percentile over realisations), so the service can fan
units out to many workers.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from solver.errors import ConvergenceError, DivergenceError, InvalidModelError
from solver.safety import INDEX_OF_LIMIT, resolve_standard
from solver.scenario import (
    Scenario,
    SettlementSpec,
    ThresholdSearchSpec,
    scenario_from_dict,
    threshold_search_from_dict,
    to_dict,
)

COARSE_STEP_MM = 10.0  # assumption: 8 coarse runs to 80 mm, then ~5 bisections to 0.5 mm
LOW_PERCENTILE = 5.0  # SPEC 2.8 "a low percentile": the 5th, reported as threshold_p05_mm
Progress = Callable[[float], None]


@dataclass(frozen=True, slots=True)
class Evaluation:
    """The verdict of one run at one amplitude.

    indices : index name -> value (the summary's index fields, SPEC section 3.2).
    governing : the index with the smallest relative margin (the failing one if unsafe).
    """

    safe: bool
    indices: dict[str, float | None] = field(default_factory=dict)
    governing: str | None = None


@dataclass(frozen=True, slots=True)
class ThresholdOutcome:
    """Result of one search.

    threshold_mm : largest amplitude with every δ ≤ it safe (None: none fails below the bound).
    governing : the index that fails first (at the bracket's unsafe end), or the closest to
        its limit at the bound when nothing fails.
    evaluated : [{"amplitude_mm", "indices", "safe", "governing", "order"}] by amplitude.
    bracket_mm : (safe, unsafe) ends of the final bracket, or None.
    """

    threshold_mm: float | None
    governing: str | None
    evaluated: list[dict[str, Any]]
    warnings: list[str]
    bracket_mm: tuple[float, float] | None
    n_evaluations: int

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["bracket_mm"] = None if self.bracket_mm is None else list(self.bracket_mm)
        return out


def coarse_amplitudes(step_mm: float, max_mm: float) -> list[float]:
    """Coarse scan points ``step, 2 step, ..`` up to and including ``max_mm``."""
    points = [k * step_mm for k in range(1, int(math.floor(max_mm / step_mm + 1e-9)) + 1)]
    if not points or points[-1] < max_mm - 1e-9:
        points.append(max_mm)
    return points


def bisection_steps(width_mm: float, tolerance_mm: float) -> int:
    """Bisections that shrink a bracket of ``width_mm`` to at most ``tolerance_mm``."""
    return max(0, math.ceil(math.log2(width_mm / tolerance_mm) - 1e-12))


def _check_search(tolerance_mm: float, max_amplitude_mm: float, coarse_step_mm: float) -> None:
    for name, value in (("tolerance_mm", tolerance_mm), ("max_amplitude_mm", max_amplitude_mm),
                        ("coarse_step_mm", coarse_step_mm)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise InvalidModelError(f"{name} must be a positive number", field=name)


class _Recorder:
    """Runs ``evaluate`` and keeps every point, in evaluation order."""

    def __init__(self, evaluate: Callable[[float], Evaluation], planned: int,
                 progress: Progress | None) -> None:
        self.evaluate, self.planned, self.progress = evaluate, planned, progress
        self.points: list[dict[str, Any]] = []
        self.warnings: list[str] = []

    def __call__(self, amplitude_mm: float) -> Evaluation:
        try:
            ev = self.evaluate(amplitude_mm)
        except (DivergenceError, ConvergenceError) as err:
            self.warnings.append(f"run at {amplitude_mm:g} mm failed ({err.code}: {err.message}); "
                                 "counted as unsafe")
            ev = Evaluation(safe=False, governing=f"error:{err.code}")
        return self.record(amplitude_mm, ev)

    def many(self, amplitudes: list[float],
             evaluate_many: Callable[[list[float]], list[Evaluation]] | None) -> list[Evaluation]:
        """Evaluate several amplitudes together (batched runs); one at a time if one fails."""
        if evaluate_many is None:
            return [self(a) for a in amplitudes]
        try:
            evaluations = evaluate_many(amplitudes)
        except (DivergenceError, ConvergenceError):
            return [self(a) for a in amplitudes]  # so each failure is attributed to its point
        return [self.record(a, ev) for a, ev in zip(amplitudes, evaluations, strict=True)]

    def record(self, amplitude_mm: float, ev: Evaluation) -> Evaluation:
        self.points.append({"amplitude_mm": float(amplitude_mm), "indices": dict(ev.indices),
                            "safe": bool(ev.safe), "governing": ev.governing,
                            "order": len(self.points) + 1})
        if self.progress is not None:
            self.progress(min(1.0, len(self.points) / self.planned))
        return ev


def search_threshold(
    evaluate: Callable[[float], Evaluation], *, tolerance_mm: float = 0.5,
    max_amplitude_mm: float = 80.0, coarse_step_mm: float = COARSE_STEP_MM,
    progress: Progress | None = None,
    evaluate_many: Callable[[list[float]], list[Evaluation]] | None = None,
) -> ThresholdOutcome:
    """Largest amplitude δ* (mm) such that ``evaluate(δ).safe`` for every δ ≤ δ*.

    Parameters
    ----------
    evaluate : amplitude (mm) -> :class:`Evaluation`; a ``DivergenceError`` or
        ``ConvergenceError`` counts as unsafe, with a warning.
    tolerance_mm : final bracket width (SPEC 2.8 default 0.5 mm).
    max_amplitude_mm : upper bound of the search (SPEC 3.1 default 80 mm).
    coarse_step_mm : spacing of the coarse scan.
    progress : called with the fraction of the planned evaluations done.
    evaluate_many : optional amplitudes -> evaluations, used for the coarse scan (runs that
        share a factor are stepped together, :func:`solver.batch.simulate_batch`).

    Returns
    -------
    :class:`ThresholdOutcome`. Evaluations: every coarse point, plus
    ``ceil(log2(bracket / tolerance))`` bisections when one fails, plus 0 mm when every
    point fails.
    """
    _check_search(tolerance_mm, max_amplitude_mm, coarse_step_mm)
    coarse = coarse_amplitudes(coarse_step_mm, max_amplitude_mm)
    run = _Recorder(evaluate, len(coarse) + bisection_steps(coarse_step_mm, tolerance_mm), progress)
    verdicts = run.many(coarse, evaluate_many)
    first_fail = next((i for i, ev in enumerate(verdicts) if not ev.safe), None)
    if first_fail is None:
        run.warnings.append(f"no limit exceeded up to max_amplitude_mm = {max_amplitude_mm:g} mm: "
                            "the threshold lies above this bound")
        return _outcome(None, verdicts[-1].governing, run, None)
    lo = coarse[first_fail - 1] if first_fail > 0 else 0.0
    hi, governing = coarse[first_fail], verdicts[first_fail].governing
    while hi - lo > tolerance_mm:
        mid = 0.5 * (lo + hi)
        ev = run(mid)
        if ev.safe:
            lo = mid
        else:
            hi, governing = mid, ev.governing
    if lo == 0.0:
        _check_unsettled(run, hi)
    return _outcome(lo, governing, run, (lo, hi))


def _check_unsettled(run: _Recorder, hi: float) -> None:
    """No safe amplitude was found: run 0 mm once to tell a failing line from a tiny threshold."""
    ev = run(0.0)
    if ev.safe:
        run.warnings.append(f"limits exceeded already at {hi:g} mm: threshold reported as 0 mm")
    else:
        run.warnings.append(f"limits exceeded without any settlement (0 mm, governed by "
                            f"{ev.governing}): the unsettled line fails; threshold 0 mm")


def _outcome(threshold: float | None, governing: str | None, run: _Recorder,
             bracket: tuple[float, float] | None) -> ThresholdOutcome:
    points = sorted(run.points, key=lambda p: p["amplitude_mm"])
    warnings = list(run.warnings)
    unsafe = [p["amplitude_mm"] for p in points if not p["safe"]]
    back = [p["amplitude_mm"] for p in points
            if p["safe"] and unsafe and p["amplitude_mm"] > unsafe[0]]
    if back:
        listed = ", ".join(f"{a:g}" for a in back)
        warnings.insert(0, f"response not monotonic: safe again at {listed} mm after failing at "
                           f"{unsafe[0]:g} mm; the threshold is below the first failure")
    return ThresholdOutcome(threshold, governing, points, warnings, bracket, len(points))


# ----------------------------------------------------------------------------- grids and units

def _row_keys(spec: ThresholdSearchSpec) -> list[dict[str, Any]]:
    return [
        {"kind": s.kind, "pier": s.pier if s.kind == "pier" else None, "speed_kmh": float(v),
         "transition_length_m": float(length)}
        for s in spec.settlements for v in spec.speeds_kmh for length in spec.transition_lengths_m
    ]


def _check_spec(spec: ThresholdSearchSpec) -> None:
    _check_search(spec.tolerance_mm, spec.max_amplitude_mm, COARSE_STEP_MM)
    if not spec.settlements or not spec.speeds_kmh or not spec.transition_lengths_m:
        raise InvalidModelError("settlements, speeds_kmh and transition_lengths_m must be given")
    for i, s in enumerate(spec.settlements):
        if s.kind not in ("pier", "bending"):
            where = f"settlements[{i}].kind"
            raise InvalidModelError(f"{where}: a threshold search needs 'pier' or 'bending' "
                                    "(one amplitude to vary)", field=where)
        n_piers = spec.base.line.bridge.spans + 1
        if s.kind == "pier" and (s.pier is None or not 1 <= s.pier <= n_piers):
            raise InvalidModelError(f"settlements[{i}].pier: must be 1..{n_piers}",
                                    field=f"settlements[{i}].pier")
    if spec.n_realizations < 1:
        raise InvalidModelError("n_realizations must be at least 1", field="n_realizations")
    if spec.n_realizations > 1 and spec.base.irregularity.kind != "psd":
        raise InvalidModelError("n_realizations > 1 needs a random irregularity "
                                "(base.irregularity.kind = 'psd')", field="n_realizations")
    for v in spec.speeds_kmh:
        resolve_standard(spec.standard, _limits(spec), v)


def _limits(spec: ThresholdSearchSpec) -> dict[str, Any]:
    return {**spec.base.limits, **spec.limits, "standard": spec.standard}


def _unit_scenario(spec: ThresholdSearchSpec, key: dict[str, Any], realization: int) -> Scenario:
    base = spec.base
    line = replace(base.line, transition=replace(base.line.transition,
                                                 length_m=key["transition_length_m"]))
    irregularity = base.irregularity
    if irregularity.kind == "psd":
        irregularity = replace(irregularity, seed=(irregularity.seed or 0) + realization)
    outputs = replace(base.outputs, time_histories=False, s_transform=False, rail_space_time=False)
    settlement = SettlementSpec(kind=key["kind"], pier=key["pier"], amplitude_mm=0.0)
    return replace(base, speed_kmh=key["speed_kmh"], line=line, settlement=settlement,
                   irregularity=irregularity, limits=_limits(spec), outputs=outputs)


def plan_units(spec: ThresholdSearchSpec | dict[str, Any]) -> list[dict[str, Any]]:
    """Independent JSON-able units, one per row × realisation, in row order.

    Each unit: ``{"unit", "row", "realization", "key": {kind, pier, speed_kmh,
    transition_length_m}, "scenario": {...}, "search": {tolerance_mm, max_amplitude_mm,
    coarse_step_mm}}``; the scenario's settlement amplitude is set by :func:`run_unit`.
    """
    spec = _as_spec(spec)
    _check_spec(spec)
    search = {"tolerance_mm": spec.tolerance_mm, "max_amplitude_mm": spec.max_amplitude_mm,
              "coarse_step_mm": COARSE_STEP_MM}
    units = []
    for row, key in enumerate(_row_keys(spec)):
        for r in range(spec.n_realizations):
            scenario = to_dict(_unit_scenario(spec, key, r))
            units.append({"unit": len(units), "row": row, "realization": r, "key": key,
                          "scenario": scenario, "search": dict(search)})
    return units


def _as_spec(spec: ThresholdSearchSpec | dict[str, Any]) -> ThresholdSearchSpec:
    return threshold_search_from_dict(spec) if isinstance(spec, dict) else spec


def evaluation_from_summary(summary: dict[str, Any]) -> Evaluation:
    """:class:`Evaluation` from a run's SPEC 3.2 summary (its ``safe``, indices, ``governing``)."""
    names = [*INDEX_OF_LIMIT.values(), "wheel_rail_force_min_kN"]
    indices = {k: summary[k] for k in names if k in summary}
    return Evaluation(safe=bool(summary["safe"]), indices=indices, governing=summary["governing"])


def run_unit(unit: dict[str, Any], progress: Progress | None = None, *,
             simulator: Callable[[Scenario], dict[str, Any]] | None = None) -> dict[str, Any]:
    """Run one unit's search with the simulator (default :func:`solver.simulate.simulate`).

    Returns the unit's identity (``unit``, ``row``, ``realization``, ``key``, ``seed``)
    and its :class:`ThresholdOutcome` as a dict.
    """
    # The coarse scan is stepped in batches sharing a factor (solver.batch.simulate_batch
    # groups runs by the interlayer state prepare_run builds, so verdicts are simulate's own;
    # tests/solver/test_batch.py compares them, bending 40 mm included).
    evaluate_many = None
    if simulator is None:
        from solver.batch import simulate_batch  # the dynamics, imported when used
        from solver.simulate import simulate as simulator

        def evaluate_many(amplitudes_mm: list[float]) -> list[Evaluation]:
            return [evaluation_from_summary(r["summary"])
                    for r in simulate_batch([at(a) for a in amplitudes_mm])]
    scenario = scenario_from_dict(unit["scenario"])

    def at(amplitude_mm: float) -> Scenario:
        return replace(scenario, settlement=replace(scenario.settlement, amplitude_mm=amplitude_mm))

    def evaluate(amplitude_mm: float) -> Evaluation:
        return evaluation_from_summary(simulator(at(amplitude_mm))["summary"])

    outcome = search_threshold(evaluate, progress=progress, evaluate_many=evaluate_many,
                               **unit["search"])
    return {"unit": unit["unit"], "row": unit["row"], "realization": unit["realization"],
            "key": unit["key"], "seed": scenario.irregularity.seed, **outcome.to_dict()}


def combine(spec: ThresholdSearchSpec | dict[str, Any],
            unit_results: list[dict[str, Any]]) -> dict[str, Any]:
    """SPEC 3.1 threshold result from unit results (any subset: partial rows are marked).

    With ``n_realizations > 1`` a row carries ``threshold_mean_mm`` and ``threshold_p05_mm``
    (5th percentile, linear interpolation) and ``threshold_mm`` is the 5th percentile (the
    design value); a realisation with no threshold below the bound counts at the bound.
    """
    spec = _as_spec(spec)
    by_row: dict[int, list[dict[str, Any]]] = {}
    for res in unit_results:
        by_row.setdefault(res["row"], []).append(res)
    rows = [_combine_row(key, sorted(by_row.get(i, []), key=lambda r: r["realization"]), spec)
            for i, key in enumerate(_row_keys(spec))]
    n_units = len(rows) * spec.n_realizations
    return {"rows": rows, "standard": spec.standard, "limits": _limits(spec),
            "tolerance_mm": spec.tolerance_mm, "max_amplitude_mm": spec.max_amplitude_mm,
            "coarse_step_mm": COARSE_STEP_MM, "n_realizations": spec.n_realizations,
            "units_planned": n_units, "units_done": len(unit_results),
            "complete": len(unit_results) >= n_units}


def _combine_row(key: dict[str, Any], results: list[dict[str, Any]],
                 spec: ThresholdSearchSpec) -> dict[str, Any]:
    row: dict[str, Any] = {**key, "complete": len(results) == spec.n_realizations}
    if not results:
        return {**row, "threshold_mm": None, "governing": None, "evaluated": [], "warnings": []}
    if spec.n_realizations == 1:
        res = results[0]
        return {**row, **{k: res[k] for k in ("threshold_mm", "governing", "evaluated", "warnings",
                                              "bracket_mm", "n_evaluations")}}
    evaluated = [{**p, "realization": r["realization"]} for r in results for p in r["evaluated"]]
    warnings = [f"realisation {r['realization']}: {w}" for r in results for w in r["warnings"]]
    governing = Counter(r["governing"] for r in results).most_common(1)[0][0]
    stats = _realisation_stats([r["threshold_mm"] for r in results], spec.max_amplitude_mm)
    if stats["censored"]:
        warnings.append(f"{stats['censored']} of {len(results)} realisations found no threshold "
                        f"below {spec.max_amplitude_mm:g} mm; counted at the bound (lower bounds)")
    realizations = [{k: r[k] for k in ("realization", "seed", "threshold_mm", "governing",
                                       "n_evaluations")} for r in results]
    return {**row, "threshold_mm": stats["p05"], "threshold_mean_mm": stats["mean"],
            "threshold_p05_mm": stats["p05"], "governing": governing, "evaluated": evaluated,
            "warnings": warnings, "realizations": realizations}


def _realisation_stats(thresholds: list[float | None], bound_mm: float) -> dict[str, Any]:
    censored = sum(t is None for t in thresholds)
    if censored == len(thresholds):
        return {"mean": None, "p05": None, "censored": censored}
    values = np.array([bound_mm if t is None else t for t in thresholds], dtype=float)
    return {"mean": float(values.mean()), "p05": float(np.percentile(values, LOW_PERCENTILE)),
            "censored": censored}


def run_threshold_search(spec: ThresholdSearchSpec | dict[str, Any],
                         progress: Progress | None = None) -> dict[str, Any]:
    """Plan, run every unit in turn, combine (the command line's path)."""
    spec = _as_spec(spec)
    units = plan_units(spec)
    results = []
    for i, unit in enumerate(units):
        step = None if progress is None else (lambda f, i=i: progress((i + f) / len(units)))
        results.append(run_unit(unit, step))
    return {**combine(spec, results), "search": to_dict(spec)}
