"""Benchmark of the mapping: assembly, and each active set solved two ways side by side.

Run from the repository root: ``OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python bench/bench_mapping.py``
(target: the whole default answer in < 2 s). For each case the mapping is solved by the
default path (one Cholesky factor of the all-active line and a Woodbury correction per
active set, :class:`solver.mapping.LowRankStatics`) and by the reference path (one sparse
LU per active set), interleaved, best of ``--repeat`` each; the ratio is of those bests.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from solver import mapping
from solver.assembly import build_line_model
from solver.mapping import mapping_from_scenario
from solver.scenario import LineSpec, Scenario, SettlementSpec, SolverSpec

CASES = {"pier 3, 5 mm": SettlementSpec(kind="pier", pier=3, amplitude_mm=5.0),
         "pier 6, 20 mm": SettlementSpec(kind="pier", pier=6, amplitude_mm=20.0),
         "bending, 20 mm": SettlementSpec(kind="bending", amplitude_mm=20.0)}


def best_of(repeat: int, fn: Callable[[], Any]) -> tuple[float, Any]:
    """(best wall time s, last result) of ``repeat`` calls."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def mapping_paths(repeat: int = 3, interface: str = "friction") -> dict[str, Any]:
    """Both paths on each case of CASES (default model, ``interface`` wall)."""
    t_build, model = best_of(repeat, lambda: build_line_model(
        LineSpec(abutment_interface=interface), SolverSpec()))
    rows = []
    for name, spec in CASES.items():
        fast, slow = float("inf"), float("inf")
        for _ in range(repeat):  # interleaved: both see the same machine
            t, r_fast = best_of(1, lambda spec=spec: mapping.solve_mapping(model, spec))
            fast = min(fast, t)
            t, r_slow = best_of(1, lambda spec=spec: mapping.solve_mapping(model, spec,
                                                                           low_rank=False))
            slow = min(slow, t)
        diff = float(np.nanmax(np.abs(r_fast.rail_m - r_slow.rail_m)))
        rows.append({"case": name, "active_sets": r_fast.iterations, "low_rank_s": fast,
                     "direct_s": slow, "ratio": slow / fast, "rail_diff_m": diff,
                     "same_state": bool(np.array_equal(r_fast.active, r_slow.active))})
    whole, _ = best_of(repeat, lambda: mapping_from_scenario(
        Scenario(line=LineSpec(abutment_interface=interface), settlement=CASES["pier 6, 20 mm"])))
    return {"dofs": model.n_dof, "pieces": model.pieces.n, "interface": interface,
            "build_s": t_build, "rows": rows, "whole_answer_s": whole}


def mapping_lines(res: dict[str, Any]) -> list[str]:
    lines = [f"Default model ({res['dofs']} DOFs, {res['pieces']} pieces), the "
             f"{res['interface']} wall; assembly {res['build_s']:.3f} s. Each case solved by the "
             "default path (one Cholesky factor of the all-active line, a Woodbury correction "
             "per active set) and by one sparse LU per active set, interleaved, best of each:",
             "", "| case | active sets | one factor + low rank s | LU per set s | ratio | "
             "same state | largest rail difference m |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in res["rows"]:
        lines.append(f"| {r['case']} | {r['active_sets']} | {r['low_rank_s']:.3f} | "
                     f"{r['direct_s']:.3f} | **{r['ratio']:.2f}x** | "
                     f"{'yes' if r['same_state'] else 'no'} | {r['rail_diff_m']:.1e} |")
    lines += ["", f"Whole mapping answer (pier 6, 20 mm; model, both solves, JSON): "
              f"{res['whole_answer_s']:.3f} s (target < 2 s).", ""]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print("\n".join(mapping_lines(mapping_paths(args.repeat))))


if __name__ == "__main__":
    main()
