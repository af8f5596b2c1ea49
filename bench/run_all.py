"""Performance suite of the dynamics (issue 8): writes bench/RESULTS.md.

Usage: ``python bench/run_all.py --quick`` (about 10 minutes on the shared 2-core machine) or
``python bench/run_all.py`` (longer runs, more steps). Everything is measured side by side in
one invocation so ratios are comparable; the machine is shared, so absolute times are noisy.

Sections: the factor candidates on the default, a refined and a long model's K_eff; the
mapping's active sets by one factor and a low-rank correction against one LU each
(bench/bench_mapping.py); the time per step against DOFs under soil refinement and line
length (bench/bench_factors.py);
batched vs one-at-a-time stepping for 1, 2, 4, 8, 16 runs; DOF*steps/s of the default
coupled run and its per-step time over one bare solve pair, with the compiled and the numpy
engine of the integrator; threshold
searches on 1 and 2 worker processes, and with the two search strategies; one unit of the map
run whole and from its shared unsettled prefix; with ``--map``, the
seed's whole threshold map measured on 2 processes (else the last such measurement, with its
date); peak memory of a worker running the default model and a batch of 16. A block of
RESULTS.md between the markers of KEPT, written by another study, is kept as it was.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import sys
import time
import tracemalloc
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "tools"))

from bench_dynamics import per_call_s  # noqa: E402
from bench_factors import factor_lines, factor_table, scaling, scaling_lines  # noqa: E402
from bench_mapping import mapping_lines, mapping_paths  # noqa: E402

from solver import kernels  # noqa: E402
from solver.batch import plan_groups, simulate_batch  # noqa: E402
from solver.factor import Factor  # noqa: E402
from solver.integrate import (  # noqa: E402
    NEWMARK,
    NewmarkCombos,
    integrate_batch,
    integrate_fast,
)
from solver.irregularity import build_irregularity  # noqa: E402
from solver.scenario import IrregularitySpec, scenario_from_dict  # noqa: E402
from solver.simulate import prepare_run, run_input, simulate  # noqa: E402
from solver.threshold import (  # noqa: E402
    coarse_amplitudes,
    plan_units,
    run_threshold_search,
    run_unit,
)

RESULTS = Path(__file__).with_name("RESULTS.md")
# A section of RESULTS.md that another study writes (bench/bench_sensitivity.py): kept as it is
MAP_RESULT = Path(__file__).with_name("threshold_map.json")  # the last whole-map measurement


def _default_setup(distance_m: float):
    sc = scenario_from_dict({"run": {"start_m": 20.0, "distance_m": distance_m},
                             "irregularity": {"kind": "psd", "spectrum": "china_hsr", "seed": 1}})
    return prepare_run(sc)


def _k_eff(setup):
    return setup.model.system.effective_stiffness(NEWMARK["average_acceleration"],
                                                  setup.geometry.dt_s)


def _profiles(setup, k: int):
    rail = setup.model.structure.rail
    return [build_irregularity(IrregularitySpec(kind="psd", spectrum="china_hsr", seed=s),
                               rail.x_min_m, rail.x_max_m - rail.x_min_m) for s in range(k)]


def batching(setup, sizes: tuple[int, ...], repeats: int) -> list[dict]:
    """Cost per run per step, batched and one at a time (same factor, same runs; best of)."""
    factor = Factor(_k_eff(setup))
    steps = setup.geometry.n_steps
    out = []
    for k in sizes:
        runs = [run_input(setup.model, p, setup.geometry, "average_acceleration", 0)
                for p in _profiles(setup, k)]
        batch_s = single_s = np.inf
        for _ in range(repeats):  # interleaved, best of: the machine is shared
            t0 = time.perf_counter()
            integrate_batch(runs, factor=factor)
            batch_s = min(batch_s, time.perf_counter() - t0)
            t0 = time.perf_counter()
            for r in runs:
                integrate_fast(r, factor=factor)
            single_s = min(single_s, time.perf_counter() - t0)
        out.append({"runs": k, "batched_ms": 1e3 * batch_s / (k * steps),
                    "single_ms": 1e3 * single_s / (k * steps), "speedup": single_s / batch_s})
    return out


def best_per_call_s(fn, repeats: int, batches: int = 10) -> float:
    """Seconds a call: the best of ``batches`` batches of ``repeats / batches`` calls.

    Short batches let a quiet moment of the shared machine show: a long mean carries every
    neighbour's burst.
    """
    return min(per_call_s(fn, max(repeats // batches, 1)) for _ in range(batches))


class PairedClock:
    """A run's progress callback that times bare solve pairs at each report, off the run's
    clock, so a step and the bare pair are measured in the same stretches of time.

    The shared machine has neighbours' bursts lasting seconds; a ratio of two figures
    measured minutes apart carries them, one of figures taken side by side does not.
    """

    def __init__(self, solve, b: np.ndarray, steps: int, per_report: int = 4) -> None:
        self.solve, self.b, self.steps, self.per_report = solve, b, steps, per_report
        self.marks: list[tuple[float, float, float]] = []  # run time, step, bare s a call
        self.off = 0.0

    def __call__(self, fraction: float) -> None:
        t0 = time.perf_counter()
        for _ in range(self.per_report):
            self.solve(self.b)
        t1 = time.perf_counter()
        self.marks.append((t0 - self.off, fraction * self.steps, (t1 - t0) / self.per_report))
        self.off += time.perf_counter() - t0

    def stretches(self, part: float = 0.1) -> list[tuple[float, float]]:
        """(s a step, bare s a call) over consecutive stretches of ``part`` of the run; a
        tenth of the default passage holds two loads of rail rows, so their cost is in it."""
        t, k, bare = (np.array(c) for c in zip(*self.marks, strict=True))
        span = max(int(round(part * (t.size - 1))), 1)
        return [(float((t[i + span] - t[i]) / (k[i + span] - k[i])),
                 float(np.median(bare[i + 1: i + span + 1])))
                for i in range(0, t.size - span, span)]


def throughput(setup, repeats: int, rounds: int = 3) -> dict:
    """DOF*steps/s of one coupled run and its per-step time over one bare solve pair.

    Both engines of the integrator run the same run with the same factor, interleaved with
    the bare solve pair and with each engine's floor (its effective-load product and the
    solve, called back to back), over ``rounds`` rounds (the machine is shared). The ratio
    of a step to the bare pair is the median over tenths of the runs of the two measured
    in the same tenth (:class:`PairedClock`); the whole-run figures are the best run's,
    against the best short batch of bare pairs.
    """
    K_eff = _k_eff(setup)
    factor = Factor(K_eff)
    run = run_input(setup.model, setup.profile, setup.geometry, "average_acceleration", 0)
    system, n = setup.model.system, setup.model.system.n_dof
    b = np.random.default_rng(1).normal(size=n)
    combos = NewmarkCombos(run, 1)
    combos.w[:-1, 0] = np.random.default_rng(2).normal(size=2 * n)
    op = kernels.LoadOperator.build(system.M, system.C, system.f_N, K_eff)
    w1, w2 = combos.w1.T.copy(), combos.w2.T.copy()
    out = np.zeros((1, n))
    floors = {"compiled": lambda: op.complete(factor.solve(op.apply(w1, w2, out)[0]), w2[0]),
              "numpy": lambda: factor.solve(combos.rhs())}
    best: dict[str, Any] = {}
    paired: dict[str, list[tuple[float, float]]] = {"compiled": [], "numpy": []}
    bare = np.inf
    steps = run.n_steps
    for _ in range(rounds):
        for engine in ("compiled", "numpy"):
            clock = PairedClock(factor.solve, b, steps)
            h = integrate_fast(run, clock, factor=factor, engine=engine)
            paired[engine] += clock.stretches()
            wall = float(h.counters["wall_s"]) - clock.off
            if engine not in best or wall < best[engine][1]:
                best[engine] = (h, wall, best.get(engine, (None, 0.0, np.inf))[2])
            best[engine] = (*best[engine][:2],
                            min(best[engine][2], best_per_call_s(floors[engine], repeats)))
        bare = min(bare, best_per_call_s(lambda: factor.solve(b), repeats))
    engines = {}
    for engine, (h, wall, floor) in best.items():
        step_s, bare_s = (np.array(c) for c in zip(*paired[engine], strict=True))
        engines[engine] = {
            "per_step_ms": 1e3 * float(np.median(step_s)), "whole_run_ms": 1e3 * wall / steps,
            "paired_bare_ms": 1e3 * float(np.median(bare_s)),
            "dof_steps_per_s": n * steps / wall,
            "ratio_bare": float(np.median(step_s / bare_s)),
            "ratio_spread": [float(q) for q in np.quantile(step_s / bare_s, [0.1, 0.9])],
            "ratio_bare_whole": wall / steps / bare,
            "floor_ms": 1e3 * floor, "ratio_floor": floor / bare,
            "in_run_solve_ms": 1e3 * float(h.counters["solve_s"]) / steps,
            "newton_per_step": h.counters["newton_iterations"] / steps}
    forces = [best[e][0].contact_force_N for e in ("compiled", "numpy")]
    return {"dofs": n, "steps": steps, "factorization": factor.method,
            "bare_solve_ms": 1e3 * bare, "engines": engines, **engines["compiled"],
            "mc_nnz": combos.MCf.nnz, "op_entries": op.entries,
            "same_forces": float(np.max(np.abs(forces[0] - forces[1])) / np.max(np.abs(forces[1])))}


def _threshold_scenario(kind: str, speed_kmh: float, length_m: float, amplitude_mm: float,
                        run: dict | None = None):
    settlement = {"kind": kind, "amplitude_mm": amplitude_mm, **({"pier": 6} if kind == "pier"
                                                                 else {})}
    return scenario_from_dict({"speed_kmh": speed_kmh, "run": run or {},
                               "line": {"transition": {"length_m": length_m}},
                               "settlement": settlement, "outputs": {"time_histories": False}})


def coarse_groups() -> dict:
    """How the seed's coarse scan (10..80 mm) splits into runs sharing a factor, per kind."""
    out = {}
    for kind in ("pier", "bending"):
        scenarios = [_threshold_scenario(kind, 350.0, 20.0, a)
                     for a in coarse_amplitudes(10.0, 80.0)]
        groups = plan_groups(scenarios)
        out[kind] = {"sizes": [len(g.indices) for g in groups],
                     "separated": [g.setups[0].mapping.separated_springs for g in groups]}
    return out


def coarse_scan(run: dict) -> dict:
    """One search's coarse scan (pier 6, 350 km/h, 20 m): batched vs one at a time."""
    scenarios = [_threshold_scenario("pier", 350.0, 20.0, a, run)
                 for a in coarse_amplitudes(10.0, 80.0)]
    t0 = time.perf_counter()
    batched = simulate_batch(scenarios)
    batch_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for sc in scenarios:
        simulate(sc)
    single_s = time.perf_counter() - t0
    return {"runs": len(scenarios), "group": batched[0]["meta"]["batch"], "batched_s": batch_s,
            "single_s": single_s, "speedup": single_s / batch_s, "window": run}


def _fig11_spec(**base: Any) -> dict:
    """The seed's Fig. 11 threshold search (examples/threshold_search_fig11.json)."""
    spec = json.loads((ROOT / "examples" / "threshold_search_fig11.json").read_text())
    return {**spec, "base": {**spec.get("base", {}), **base}} if base else spec


def _search_counts(result: dict) -> dict:
    rows = result["rows"]
    runs = result.get("runs", sum(r.get("n_evaluations", 0) for r in rows))  # simulations
    return {"searches": len(rows), "runs": runs, "units": len(plan_units(result["search"])),
            "strategy": result["search"].get("strategy", "scan")}


def threshold_strategies(run: dict, processes: int = 2) -> dict:
    """The same real searches (350 km/h; 20/30 m; pier 6 and bending; a window of the
    passage) with the ``scan`` and ``predict`` strategies, side by side: runs, rounds' wall
    time, and whether the two brackets overlap (the same crossing to the tolerance)."""
    spec = {**_fig11_spec(run=run), "speeds_kmh": [350], "transition_lengths_m": [20, 30]}
    out: dict = {"window": run, "processes": processes, "by_strategy": {}}
    brackets = {}
    for strategy in ("scan", "predict"):
        t0 = time.perf_counter()
        result = run_threshold_search({**spec, "strategy": strategy}, processes=processes)
        wall = time.perf_counter() - t0
        brackets[strategy] = [r["bracket_mm"] for r in result["rows"]]
        out["by_strategy"][strategy] = {**_search_counts(result), "wall_s": wall,
                                        "thresholds": [r["threshold_mm"] for r in result["rows"]]}
    out["overlap"] = all(a is None and b is None or (a is not None and b is not None
                                                      and max(a[0], b[0]) < min(a[1], b[1]))
                         for a, b in zip(brackets["scan"], brackets["predict"], strict=True))
    return out


def threshold_scaling(run: dict, processes: tuple[int, ...] = (1, 2)) -> dict:
    """Throughput of real searches (350 km/h; 20/30 m; pier 6 and bending) over a short
    window of the passage with 1 and 2 worker processes, measured side by side."""
    spec = {**_fig11_spec(run=run), "speeds_kmh": [350], "transition_lengths_m": [20, 30]}
    out: dict = {"window": run, "by_processes": {}}
    for p in processes:
        t0 = time.perf_counter()
        result = run_threshold_search(spec, processes=p)
        wall = time.perf_counter() - t0
        counts = _search_counts(result)
        out["by_processes"][p] = {**counts, "wall_s": wall,
                                  "runs_per_min": 60.0 * counts["runs"] / wall,
                                  "thresholds": [r["threshold_mm"] for r in result["rows"]]}
    return out


def shared_prefix(speed_kmh: float = 350.0, transition_length_m: float = 20.0) -> dict:
    """One unit of the map (pier 6 and bending, full default passages) run in this process
    with every run whole and from the unit's shared unsettled prefix (solver/prefix.py),
    side by side: wall time, runs, and whether the searches come out the same."""
    spec = {**_fig11_spec(), "speeds_kmh": [speed_kmh],
            "transition_lengths_m": [transition_length_m]}
    unit = plan_units(spec)[0]
    out: dict = {"speed_kmh": speed_kmh, "transition_length_m": transition_length_m}
    for share in (False, True):
        t0 = time.perf_counter()
        result = run_unit(unit, share_prefix=share)
        out["shared" if share else "whole"] = {
            "wall_s": time.perf_counter() - t0, "runs": result["runs"],
            "thresholds": [None if r["threshold_mm"] is None else round(r["threshold_mm"], 3)
                           for r in result["results"]],
            "evaluated": [[round(e["amplitude_mm"], 3) for e in r["evaluated"]]
                          for r in result["results"]]}  # to the micrometre
    return out


def threshold_map(processes: int) -> dict:
    """The whole Fig. 11 map, measured: full passages, tolerance 0.5 mm, ``processes`` workers.

    Run through the validation report's cache (tools/validation_report.py), so
    ``python tools/validation_report.py --full`` reports these very searches afterwards.
    """
    import validation_report as report

    runner = report.Runner(report.DEFAULT_CACHE / "default", fresh=True, processes=processes)
    t0 = time.perf_counter()
    result = runner.search("threshold_search_fig11")
    wall = time.perf_counter() - t0
    return {"processes": processes, "wall_s": wall, **_search_counts(result),
            "rows": [{k: r.get(k) for k in ("kind", "speed_kmh", "transition_length_m",
                                             "threshold_mm", "governing", "n_evaluations")}
                     for r in result["rows"]]}


def _memory_child(k: int, distance_m: float, queue) -> None:
    setup = _default_setup(distance_m)
    runs = [run_input(setup.model, p, setup.geometry, "average_acceleration", 0)
            for p in _profiles(setup, k)]
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    tracemalloc.start()
    integrate_batch(runs)
    traced = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    queue.put({"rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
               "rss_before_mb": before, "stepping_mb": traced})


def peak_memory(distance_m: float) -> dict:
    """Peak resident set (MB) of a fresh worker process (1 run, a batch of 16) and the
    stepping's own peak of Python/numpy allocations (tracemalloc)."""
    ctx = mp.get_context("spawn")
    out = {}
    for k in (1, 16):
        q = ctx.Queue()
        p = ctx.Process(target=_memory_child, args=(k, distance_m, q))
        p.start()
        out[k] = q.get()
        p.join()
    return out


def _machine() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                if line.startswith("model name")), platform.processor())
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    return (f"{cpu}; {os.cpu_count()} cores (shared with other sessions; load average at the "
            f"end {load}); Python {platform.python_version()}, numpy {np.__version__}")


def write(res: dict, args) -> str:
    mode = "--quick" if args.quick else "(full)"
    lines = ["# Benchmark results (issue 8)", "",
             "Run: `OPENBLAS_NUM_THREADS=1 python bench/run_all.py --quick` (or without `--quick` "
             "for longer runs); the suite rewrites this file.", "",
             f"- date: {datetime.now(UTC):%Y-%m-%d %H:%M UTC}; mode {mode}",
             f"- machine: {_machine()}", "",
             "## The factor of K_eff on three model sizes (bench/bench_factors.py)", "",
             *factor_lines(res["factors"]),
             "## The mapping's active sets (bench/bench_mapping.py)", "",
             *mapping_lines(res["mapping"]),
             "## Time per step against model size (bench/bench_factors.py)", "",
             *scaling_lines(res["step_scaling"]),
             f"## Batched vs one at a time ({res['batch_steps']} steps, same factor)", "",
              "| runs | batched ms/run/step | one at a time ms/run/step | speed-up |",
              "| --- | --- | --- | --- |"]
    for r in res["batching"]:
        lines.append(f"| {r['runs']} | {r['batched_ms']:.3f} | {r['single_ms']:.3f} | "
                     f"{r['speedup']:.2f} |")
    t = res["throughput"]
    e = t["engines"]
    lines += ["", f"## Default coupled run ({t['dofs']} DOFs x {t['steps']} steps, the default "
              f"scenario's whole passage, factor {t['factorization']}: what a plain install "
              "gets)", "",
              "| engine | ms/step (median tenth) | ms/step (best whole run) | M DOF*steps/s, "
              "best whole run (target >= 20) | per step / bare solve pair, side by side "
              "(target <= 1.5): median tenth [10-90 %] | best whole run / best bare | the "
              "run's own solves ms/step | floor: load product + solve, x bare |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in ("compiled", "numpy"):
        r = e[name]
        lo, hi = r["ratio_spread"]
        lines.append(f"| {name} | {r['per_step_ms']:.3f} | {r['whole_run_ms']:.3f} | "
                     f"{r['dof_steps_per_s'] / 1e6:.2f} | **{r['ratio_bare']:.2f}** "
                     f"[{lo:.2f}-{hi:.2f}] | {r['ratio_bare_whole']:.2f} | "
                     f"{r['in_run_solve_ms']:.3f} | {r['ratio_floor']:.2f} |")
    lines += ["", f"- one bare solve pair: {t['bare_solve_ms']:.3f} ms (best batch; median "
              f"beside the compiled run {e['compiled']['paired_bare_ms']:.3f} ms); compiled vs "
              "numpy "
              f"engine: **{e['numpy']['per_step_ms'] / e['compiled']['per_step_ms']:.2f}x** "
              f"faster a step; contact forces equal to {t['same_forces']:.1e} of their peak; "
              f"{e['compiled']['newton_per_step']:.2f} Newton iterations per step",
              f"- the floor is each engine's effective-load product called back to back with the "
              f"solve pair: scipy's [M C f] ({t['mc_nnz']} entries, consistent mass) for numpy, "
              f"the shifted symmetric product ({t['op_entries']} stored values) for compiled; the "
              "contacts, the rank-m update, the Newmark update and recording add the rest", ""]
    c, rz, sc = res["coarse"], res["realisations"], res["scaling"]
    lines += ["## Threshold map of the seed (pier 6 and bending; 250/300/350 km/h; 20/30/40 m; "
              "0.5 mm)", ""]
    m = res.get("map")
    if m:
        when = f" on {m['date']} (`--map`)" if "date" in m else ""
        when += f", solver of {m['solver']}" if "solver" in m else ""
        lines += [f"Measured whole{when}, full default passages (256 m, dt 1e-4 s; a unit's "
                  "unsettled beginning run once and shared by its runs, see below), "
                  f"{m['processes']} worker processes, strategy `{m.get('strategy', 'scan')}`: "
                  f"**{m['wall_s'] / 60:.1f} min** "
                  f"(target <= 2, issue 19) for {m['searches']} searches in {m['units']} units of "
                  "searches sharing a model, "
                  f"{m['runs']} runs in all ({m['runs'] / m['searches']:.1f} per search; the "
                  "runs column counts each search's own points, a unit's 0 mm run among them).",
                  "",
                  "| kind | speed km/h | transition m | threshold mm | governing | runs |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for r in m["rows"]:
            thr = "none below bound" if r["threshold_mm"] is None else f"{r['threshold_mm']:.2f}"
            lines.append(f"| {r['kind']} | {r['speed_kmh']:g} | {r['transition_length_m']:g} | "
                         f"{thr} | {r['governing']} | {r['n_evaluations']} |")
    else:
        lines += ["Not measured in this run (`--map` measures it whole, about 20 minutes)."]
    lines += ["", f"Scaling, real searches (350 km/h; 20/30 m; pier 6 and bending) over a window "
                  f"{sc['window']} of the passage:", "",
              "| processes | searches | runs | wall s | runs/min |",
              "| --- | --- | --- | --- | --- |"]
    for p, r in sc["by_processes"].items():
        lines.append(f"| {p} | {r['searches']} | {r['runs']} | {r['wall_s']:.1f} | "
                     f"{r['runs_per_min']:.1f} |")
    st = res.get("strategies")
    if st:
        lines += ["", f"Strategies side by side, the same searches (350 km/h; 20/30 m; pier 6 and "
                      f"bending) over a window {st['window']}, {st['processes']} processes:", "",
                  "| strategy | searches | runs | wall s | thresholds mm |",
                  "| --- | --- | --- | --- | --- |"]
        for name, r in st["by_strategy"].items():
            thr = ", ".join("none" if t is None else f"{t:.2f}" for t in r["thresholds"])
            lines.append(f"| {name} | {r['searches']} | {r['runs']} | {r['wall_s']:.1f} | "
                         f"{thr} |")
        a, b = st["by_strategy"]["scan"], st["by_strategy"]["predict"]
        lines += ["", f"predict vs scan: **{a['wall_s'] / b['wall_s']:.2f}x** less wall time, "
                      f"{a['runs'] / b['runs']:.2f}x fewer runs; brackets overlap (one crossing "
                      f"to the tolerance): {'yes' if st['overlap'] else 'NO'}."]
    pf = res.get("prefix")
    if pf:
        w, sh = pf["whole"], pf["shared"]
        same = "yes" if (w["thresholds"], w["evaluated"]) == (sh["thresholds"],
                                                             sh["evaluated"]) else "NO"
        thr = ", ".join("none" if t is None else f"{t:.2f}" for t in sh["thresholds"])
        lines += ["", f"Shared unsettled prefix (solver/prefix.py), one unit of the map "
                      f"({pf['speed_kmh']:g} km/h, {pf['transition_length_m']:g} m; pier 6 and "
                      f"bending; full passages) in one process, side by side: every run whole "
                      f"{w['wall_s']:.1f} s, from the unit's shared prefix {sh['wall_s']:.1f} s, "
                      f"**{w['wall_s'] / sh['wall_s']:.2f}x**; {sh['runs']} runs each; "
                      f"thresholds {thr} mm; the same amplitudes run and thresholds from both (to "
                      f"1 µm): "
                      f"{same}."]
    ps = sorted(sc["by_processes"])
    if len(ps) == 2:
        one, two = (sc["by_processes"][p] for p in ps)
        same_thr = "yes" if one["thresholds"] == two["thresholds"] else "NO"
        lines += ["", f"Throughput {ps[1]} vs {ps[0]} processes: "
                      f"**{two['runs_per_min'] / one['runs_per_min']:.2f}x** (runs/min); "
                      f"the same thresholds from both: {same_thr}."]
    same = all(len(v["sizes"]) == 1 for v in c.values())
    why = ("separated interlayer springs are kept in the dynamic run by default, so K_eff "
           "does not depend on the settlement" if same else
           "every amplitude separates a different number of interlayer springs (pier 6: "
           f"{c['pier']['separated']}; bending: {c['bending']['separated']})")
    lines += ["", "Batching in the threshold map: the coarse scan (10-80 mm, 350 km/h) forms "
                  f"groups of {c['pier']['sizes']} (pier 6) and {c['bending']['sizes']} (bending) "
                  f"runs sharing a factor: {why}. Measured coarse scan of one search (pier 6, "
                  f"{rz['runs']} amplitudes, window {rz['window']}) in a group of {rz['group']}: "
                  f"batched {rz['batched_s']:.1f} s vs one at a time {rz['single_s']:.1f} s, "
                  f"**{rz['speedup']:.2f}x** (model building and mapping included). A search "
                  "unit steps the pier-6 and bending searches of one speed and transition "
                  "length together, round by round."]
    mem = res["memory"]
    lines += ["", "## Peak memory of a worker (fresh process, ru_maxrss)", "",
              "- whole worker (model, mapping, stepping), peak RSS: one run "
              f"{mem[1]['rss_mb']:.0f} MB, batch of 16 {mem[16]['rss_mb']:.0f} MB (before stepping "
              f"{mem[1]['rss_before_mb']:.0f} / {mem[16]['rss_before_mb']:.0f} MB)",
              f"- the stepping itself (tracemalloc peak, numpy arrays; CHOLMOD's factor not "
              f"traced): one run {mem[1]['stepping_mb']:.1f} MB, batch of 16 "
              f"{mem[16]['stepping_mb']:.1f} MB", ""]
    text = "\n".join(lines) + kept_sections()
    RESULTS.write_text(text)
    return text


KEPT = (("<!-- sensitivity-study:begin -->", "<!-- sensitivity-study:end -->"),
        ("<!-- preview:begin -->", "<!-- preview:end -->"))


def kept_sections() -> str:
    """What other benches wrote into RESULTS.md between their markers (bench_sensitivity.py
    --seed-study, bench_preview.py), with the heading just above, kept when the suite
    rewrites the file."""
    old = RESULTS.read_text() if RESULTS.exists() else ""
    out = ""
    for begin, end in KEPT:
        if begin not in old or end not in old:
            continue
        head, rest = old.split(begin, 1)
        heading = head.rstrip("\n").rsplit("\n", 1)[-1]
        heading = heading + "\n\n" if heading.startswith("## ") else ""
        out += "\n" + heading + begin + rest.split(end, 1)[0] + end + "\n"
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (about 10 minutes)")
    parser.add_argument("--map", action="store_true",
                        help="also measure the whole Fig. 11 threshold map (2 processes)")
    args = parser.parse_args()
    quick = args.quick
    setup = _default_setup(4.0 if quick else 12.0)  # batching window, m
    res = {"batch_steps": setup.geometry.n_steps}
    res["factors"] = factor_table(5 if quick else 8)
    print("factor candidates done", flush=True)
    res["mapping"] = mapping_paths(3)
    print("mapping done", flush=True)
    res["step_scaling"] = scaling(8.0 if quick else 20.0)
    print("step scaling done", flush=True)
    res["batching"] = batching(setup, (1, 2, 4, 8, 16), 3)
    print("batching done", flush=True)
    res["throughput"] = throughput(prepare_run(scenario_from_dict({})), 100, 3 if quick else 5)
    print("throughput done", flush=True)
    res["coarse"] = coarse_groups()
    res["realisations"] = coarse_scan({"start_m": 150.0, "distance_m": 12.0 if quick else 40.0})
    print("coarse scan done", flush=True)
    res["scaling"] = threshold_scaling({"start_m": 110.0, "distance_m": 40.0 if quick else 80.0})
    print("threshold scaling done", flush=True)
    res["strategies"] = threshold_strategies({"start_m": 110.0,
                                              "distance_m": 40.0 if quick else 80.0})
    print("threshold strategies done", flush=True)
    res["prefix"] = shared_prefix()
    print("shared prefix done", flush=True)
    if args.map:
        import validation_report as report

        res["map"] = {**threshold_map(2), "date": f"{datetime.now(UTC):%Y-%m-%d %H:%M UTC}",
                      "solver": report.source_revision()}
        MAP_RESULT.write_text(json.dumps(res["map"], indent=1) + "\n")
        print("threshold map done", flush=True)
    elif MAP_RESULT.exists():  # not measured this time: the last measurement, with its date
        res["map"] = json.loads(MAP_RESULT.read_text())
    res["memory"] = peak_memory(2.0 if quick else 10.0)
    print(write(res, args))


if __name__ == "__main__":
    main()
