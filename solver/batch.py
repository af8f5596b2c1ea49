"""Scenarios stepped together: one factor of K_eff, a block of right-hand sides per step.

Runs can share a factorisation only if they share the effective stiffness, so
:func:`simulate_batch` groups scenarios in two stages:

1. by everything that builds the line model, the train and the time grid
   (``line``, ``solver``, ``vehicle``, ``train``, ``speed_kmh``, ``run``): these
   share one line model and one run geometry;
2. within that, by the interlayer state of the dynamic run
   (:func:`solver.simulate.run_active_set`): by default every spring is kept and
   all settlements share K; with ``solver.separated_springs = "removed"`` a
   settlement that separates a compression-only spring changes K, so two
   amplitudes share a factor only while they separate the same springs.

Settlement kind, pier and amplitude, the irregularity (kind, seed, ...), the
limits and the outputs may differ inside a group. Each group is one call of
:func:`solver.integrate.integrate_batch`; scenarios of different speeds or
vehicles fall into different groups (their contact geometry or their K_eff
differs).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

from solver.assembly import build_line_model
from solver.integrate import Factor, integrate_batch
from solver.mapping import MappingResult, solve_mapping
from solver.safety import RunSignals
from solver.scenario import Scenario, to_dict
from solver.simulate import (
    RunSetup,
    answer,
    check_dynamics,
    couple,
    dynamic_result,
    field_every,
    plan_run,
    run_active_set,
    run_input,
    run_signals,
    scenario_profile,
)
from solver.vehicle import build_train, resolve_vehicle

MODEL_FIELDS = ("line", "solver", "vehicle", "train", "speed_kmh", "run")  # what builds K and t


def model_key(scenario: Scenario) -> str:
    """Key of the line model, train and time grid a scenario needs (JSON text)."""
    data = to_dict(scenario)
    return json.dumps({k: data[k] for k in MODEL_FIELDS}, sort_keys=True)


@dataclass(frozen=True, slots=True)
class BatchGroup:
    """Scenario indices that share one effective stiffness (model key and active set)."""

    indices: tuple[int, ...]
    setups: tuple[RunSetup, ...]


def plan_groups(scenarios: list[Scenario]) -> list[BatchGroup]:
    """Group scenarios by model key, then by the mapping's active set (see module doc).

    Builds each line model once and each mapping once; returns groups in order of
    their first scenario, each with the :class:`RunSetup` of its scenarios (one shared
    coupled model per group).
    """
    by_model: dict[str, list[int]] = {}
    for i, sc in enumerate(scenarios):
        by_model.setdefault(model_key(sc), []).append(i)
    groups: list[tuple[int, BatchGroup]] = []
    for indices in by_model.values():
        first = scenarios[indices[0]]
        train = build_train(resolve_vehicle(first.vehicle), first.train.cars)
        geometry, extension = plan_run(first, train)
        line_model = build_line_model(first.line, first.solver, extension_m=extension)
        by_active: dict[bytes, list[tuple[int, MappingResult]]] = {}
        for i in indices:
            mapping = solve_mapping(line_model, scenarios[i].settlement)
            active = run_active_set(scenarios[i], mapping)
            by_active.setdefault(b"all" if active is None else active.tobytes(), []).append(
                (i, mapping))
        for members in by_active.values():
            i0, mapping0 = members[0]
            model = couple(line_model.structure(run_active_set(scenarios[i0], mapping0)), train)
            setups = tuple(RunSetup(model, scenario_profile(scenarios[i], model.structure, mp),
                                    geometry, mp) for i, mp in members)
            groups.append((members[0][0], BatchGroup(tuple(i for i, _ in members), setups)))
    return [g for _, g in sorted(groups, key=lambda item: item[0])]


def simulate_batch(scenarios: list[Scenario], method: str = "auto") -> list[dict[str, Any]]:
    """SPEC 3.2 results of many scenarios, those sharing K_eff stepped together.

    Parameters
    ----------
    scenarios : any scenarios; grouped by :func:`plan_groups`.
    method : factorisation (see :class:`solver.integrate.Factor`).

    Returns
    -------
    One result per scenario, in order, equal to :func:`solver.simulate.simulate`'s
    (``meta.wall_s`` is the group's wall time shared out; ``meta.batch`` the group size).
    A diverging or non-converging run raises for its whole group.
    """
    return [doc for doc, _ in simulate_batch_signals(scenarios, method)]


def simulate_batch_signals(scenarios: list[Scenario], method: str = "auto"
                           ) -> list[tuple[dict[str, Any], RunSignals]]:
    """:func:`simulate_batch` with each run's :class:`solver.safety.RunSignals` (what its
    verdict was computed from) beside its result; the threshold search predicts from them."""
    results: list[tuple[dict[str, Any], RunSignals] | None] = [None] * len(scenarios)
    for group in plan_groups(scenarios):
        started = time.perf_counter()
        setup0, first = group.setups[0], scenarios[group.indices[0]]
        newmark = first.solver.newmark
        check_dynamics(newmark, setup0.geometry, first.solver.max_steps)
        runs = [run_input(s.model, s.profile, s.geometry, newmark, field_every(scenarios[i]))
                for i, s in zip(group.indices, group.setups, strict=True)]
        factor = Factor(setup0.model.system.effective_stiffness(runs[0].scheme, runs[0].dt_s),
                        method)
        histories = integrate_batch(runs, factor=factor)
        wall = (time.perf_counter() - started) / len(runs)
        for i, s, hist in zip(group.indices, group.setups, histories, strict=True):
            dyn = dynamic_result(s.model, s.geometry, hist, field_every(scenarios[i]))
            doc = answer(scenarios[i], s, dyn, wall)
            doc["meta"]["batch"] = len(runs)
            results[i] = (doc, run_signals(dyn, s.geometry.speed_ms))
    return [r for r in results if r is not None]
