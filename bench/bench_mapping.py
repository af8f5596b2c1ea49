"""Benchmark of the default mapping answer: DOFs, assembly, factorisation, solve.

Run from the repository root: ``PYTHONPATH=. python bench/bench_mapping.py``
(target: the whole default answer in < 2 s).
Prints the best of ``--repeat`` runs of each stage on this machine.
"""

from __future__ import annotations

import argparse
import time

import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver.assembly import build_line_model
from solver.mapping import mapping_from_scenario, solve_mapping
from solver.scenario import LineSpec, Scenario, SettlementSpec, SolverSpec


def best_of(repeat: int, fn):
    """(best wall time s, last result) of ``repeat`` calls."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    t_build, model = best_of(args.repeat, lambda: build_line_model(LineSpec(), SolverSpec()))
    K = sp.csc_array(model.stiffness())
    t_factor, _ = best_of(args.repeat, lambda: spla.splu(K, permc_spec="MMD_AT_PLUS_A",
                                                         diag_pivot_thresh=0.0,
                                                         options={"SymmetricMode": True}))
    cases = {"pier 3, 5 mm": SettlementSpec(kind="pier", pier=3, amplitude_mm=5.0),
             "bending, 20 mm": SettlementSpec(kind="bending", amplitude_mm=20.0)}
    print(f"DOFs {model.n_dof}, pieces {model.pieces.n}")
    print(f"assembly (build_line_model)   {t_build:7.3f} s")
    print(f"factorisation (splu, 1 set)   {t_factor:7.3f} s")
    for name, spec in cases.items():
        t, r = best_of(args.repeat, lambda spec=spec: solve_mapping(model, spec))
        print(f"mapping solve, {name:15s} {t:7.3f} s  ({r.iterations} active sets)")
        scenario = Scenario(settlement=spec)
        t, _ = best_of(args.repeat, lambda scenario=scenario: mapping_from_scenario(scenario))
        print(f"whole answer,  {name:15s} {t:7.3f} s  (target < 2 s)")


if __name__ == "__main__":
    main()
