"""Preview against full fidelity on every seed example: wall ratio and each index's difference.

Usage: ``OPENBLAS_NUM_THREADS=1 python bench/bench_preview.py`` (about 10 minutes on an idle
2-core machine; ``--cases NAME ...`` for some). Each example of ``examples/`` that is one
simulation is run at ``solver.fidelity = "full"`` and ``"preview"`` (solver.fidelity) in one
process, one after the other, after a warm-up run of each, so the ratio is measured side by
side. Targets (issue 19): the preview >= 8x faster, every summary index within 2 % of the
full run's, the wheel-load reduction rate within 0.01 absolute.

Writes bench/preview.json and, with ``--record``, the block between the preview markers of
bench/RESULTS.md. Not part of the test run.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sensitivity import put_block  # noqa: E402

from solver.fidelity import PREVIEW  # noqa: E402
from solver.scenario import scenario_from_dict  # noqa: E402
from solver.simulate import simulate  # noqa: E402

EXAMPLES = ROOT / "examples"
OUT = Path(__file__).with_name("preview.json")
RESULTS = Path(__file__).with_name("RESULTS.md")
MARKERS = ("<!-- preview:begin -->", "<!-- preview:end -->")
HEADING = "## Preview fidelity against full on the seed's examples (issue 19)"
SPEEDUP_TARGET = 8.0
REL_TARGET = 0.02
RATE_ABS_TARGET = 0.01
RATE = "wheel_load_reduction_rate_max"
QUIET_LOAD = 1.5  # one bench process and some slack
WARMUP = {"line": {"bridge": {"spans": 1}, "subgrade_length_m": 30.0},
          "run": {"start_m": 10.0, "distance_m": 10.0},
          "solver": {"soil_element_size_m": 2.0, "girder_element_length_m": 4.0},
          "outputs": {"time_histories": False}}


def simulation_examples() -> list[str]:
    """Examples that are one simulation (not a search, a mapping or a monitoring file)."""
    names = []
    for path in sorted(EXAMPLES.glob("*.json")):
        body = json.loads(path.read_text())
        if path.stem.startswith(("threshold_search", "seed_mapping")) or "base" in body:
            continue
        names.append(path.stem)
    return names


def body_at(name: str, fidelity: str) -> dict[str, Any]:
    """The example's body at ``fidelity``; the outputs that do not bear on the summary off."""
    body = copy.deepcopy(json.loads((EXAMPLES / f"{name}.json").read_text()))
    body["outputs"] = {**body.get("outputs", {}), "time_histories": False,
                       "s_transform": False, "rail_space_time": False}
    body["solver"] = {**body.get("solver", {}), "fidelity": fidelity}
    return body


def timed(body: dict[str, Any]) -> tuple[float, dict[str, Any]]:
    start = time.perf_counter()
    result = simulate(scenario_from_dict(body))
    return time.perf_counter() - start, result


def numeric(summary: dict[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in summary.items()
            if isinstance(v, int | float) and not isinstance(v, bool)}


def compare(full: dict[str, Any], prev: dict[str, Any]) -> dict[str, Any]:
    """The two summaries and whether the verdict and the governing index agree."""
    return {"full": numeric(full["summary"]), "preview": numeric(prev["summary"]),
            "same_verdict": full["summary"]["safe"] == prev["summary"]["safe"],
            "same_governing": full["summary"]["governing"] == prev["summary"]["governing"]}


def judged(case: dict[str, Any]) -> dict[str, Any]:
    """Against the targets: each index but the rate relative (preview / full - 1), the
    largest of them, and the rate's absolute difference."""
    f, p = case["full"], case["preview"]
    rel = {k: (p[k] / f[k] - 1.0) if f[k] else (0.0 if p[k] == 0 else float("inf"))
           for k in f if k in p and k != RATE}
    worst = max(rel, key=lambda k: abs(rel[k]))
    return {"relative": rel, "worst_index": worst, "worst_relative": rel[worst],
            "rate_abs": p[RATE] - f[RATE], "rate_relative": p[RATE] / f[RATE] - 1.0}


def run_cases(names: list[str]) -> dict[str, Any]:
    for fidelity in ("full", "preview"):  # compile and warm the caches before timing
        simulate(scenario_from_dict({**WARMUP, "solver": {**WARMUP["solver"],
                                                          "fidelity": fidelity}}))
    cases = {}
    for name in names:
        wall_f, full = timed(body_at(name, "full"))
        wall_p, prev = timed(body_at(name, "preview"))
        row = {"wall_full_s": wall_f, "wall_preview_s": wall_p, "speedup": wall_f / wall_p,
               "dofs": [full["meta"]["dofs"], prev["meta"]["dofs"]],
               "steps": [full["meta"]["steps"], prev["meta"]["steps"]],
               **compare(full, prev)}
        cases[name] = row
        j = judged(row)
        print(f"{name}: x{row['speedup']:.1f} ({wall_f:.1f} / {wall_p:.1f} s), worst "
              f"{j['worst_index']} {100 * j['worst_relative']:+.2f} %, rate "
              f"{j['rate_abs']:+.4f}", flush=True)
    return {"date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "load_average": os.getloadavg(), "cases": cases}


def machine(runs: list[dict[str, Any]]) -> str:
    """Whether the runs had the machine to themselves: the 5-minute load average at each
    run's end at most this bench's own process and a half (QUIET_LOAD)."""
    loads = [r["load_average"][1] for r in runs]
    if max(loads) <= QUIET_LOAD:
        return (f"The machine was otherwise idle (5-minute load average at the end "
                f"{max(loads):.1f}: this bench's own process).")
    return (f"The machine was shared (5-minute load average at the end up to {max(loads):.1f} "
            f"on {os.cpu_count()} cores), so each pair ran under the same contention but the "
            "walls vary from pair to pair.")


def block(study: dict[str, Any]) -> str:
    c = PREVIEW
    cases = {name: {**c, **judged(c)} for name, c in study["cases"].items()}
    speed = [c["speedup"] for c in cases.values()]
    worst = max(cases.values(), key=lambda c: abs(c["worst_relative"]))
    rate = max(abs(c["rate_abs"]) for c in cases.values())
    met_speed = min(speed) >= SPEEDUP_TARGET
    met_rel = all(abs(c["worst_relative"]) <= REL_TARGET for c in cases.values())
    runs = study.get("runs") or [{"date": study["date"], "load_average": study["load_average"],
                                  "cases": sorted(cases)}]
    when = "; ".join(f"{r['date']} ({len(r['cases'])} cases, load average at the end "
                     f"{r['load_average'][0]:.1f})" for r in runs)
    lines = [
        f"Measured by `python bench/bench_preview.py` (one process, full then preview for each "
        f"case after a warm-up of both): {when}. Preview: the time step x{c.dt_factor:g}, the "
        f"soil elements' height x{c.soil_height_factor:g} and the girder elements "
        f"x{c.girder_factor:g} of the request's (solver/fidelity.py). " + machine(runs),
        "",
        f"- Wall ratio full / preview: {min(speed):.1f}x to {max(speed):.1f}x "
        f"(target >= {SPEEDUP_TARGET:g}x: {'met' if met_speed else 'not met'}).",
        f"- Largest difference of an index other than ΔP/P̄: "
        f"{100 * abs(worst['worst_relative']):.2f} % ({worst['worst_index']}; target 2 %: "
        f"{'met' if met_rel else 'not met'}); ΔP/P̄ within {rate:.4f} absolute (target "
        f"0.01: {'met' if rate <= RATE_ABS_TARGET else 'not met'}; relative, at most "
        f"{100 * max(abs(c['rate_relative']) for c in cases.values()):.1f} %).",
        f"- Same verdict in {sum(c['same_verdict'] for c in cases.values())} of {len(cases)} "
        f"cases, same governing index in {sum(c['same_governing'] for c in cases.values())}.",
        "",
        "| case | full, s | preview, s | ratio | DOFs full / preview | worst other index | "
        "difference | ΔP/P̄ full / preview |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, c in cases.items():
        lines.append(
            f"| {name} | {c['wall_full_s']:.1f} | {c['wall_preview_s']:.2f} | "
            f"{c['speedup']:.1f}x | {c['dofs'][0]} / {c['dofs'][1]} | {c['worst_index']} | "
            f"{100 * c['worst_relative']:+.2f} % | {c['full'][RATE]:.3f} / "
            f"{c['preview'][RATE]:.3f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", help="example names (default: every simulation)")
    ap.add_argument("--record", action="store_true", help="write the bench/RESULTS.md block")
    ap.add_argument("--rewrite", action="store_true",
                    help="only rewrite the block from bench/preview.json")
    ap.add_argument("--merge", action="store_true",
                    help="put the cases run into bench/preview.json, keeping the others")
    args = ap.parse_args()
    if args.rewrite:
        study = json.loads(OUT.read_text())
    else:
        study = run_cases(args.cases or simulation_examples())
        if args.merge and OUT.exists():
            old = json.loads(OUT.read_text())
            runs = old.get("runs", [{"date": old["date"], "load_average": old["load_average"],
                                     "cases": sorted(old["cases"])}])
            runs.append({"date": study["date"], "load_average": study["load_average"],
                         "cases": sorted(study["cases"])})
            study = {**old, "cases": {**old["cases"], **study["cases"]}, "runs": runs}
        OUT.write_text(json.dumps(study, indent=1) + "\n")
    text = block(study)
    print(text)
    if args.record or args.rewrite:
        put_block(RESULTS, text, HEADING, MARKERS)


if __name__ == "__main__":
    main()
