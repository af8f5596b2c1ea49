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

A group whose runs begin alike (their settlements are not yet under any wheel,
:mod:`solver.prefix`) runs that beginning once, unsettled, for each irregularity
among them, and steps every run together from its end; a :class:`PrefixStore`
passed in keeps such prefixes for later calls (a threshold search's rounds).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from solver.assembly import build_line_model
from solver.integrate import Factor, History, integrate_batch
from solver.mapping import MappingResult, solve_mapping
from solver.prefix import (
    PrefixState,
    PrefixStore,
    continuation,
    divergence_level,
    shared_prefix_steps,
    sliced_path,
    stitched,
)
from solver.safety import RunSignals
from solver.scenario import Scenario, to_dict
from solver.simulate import (
    RunSetup,
    answer,
    check_dynamics,
    couple,
    dynamic_result,
    field_every,
    geometric_profile,
    lifting_pads,
    plan_run,
    run_active_set,
    run_gaps,
    run_input,
    run_signals,
    scenario_profile,
    wheel_path,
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
            # runs stepped together share their gap pieces: the union of the pads that may
            # lift off in any of them (the pads differ with the amplitude, the active set not)
            lifting = np.logical_or.reduce([lifting_pads(scenarios[i], line_model, mp)
                                            for i, mp in members])
            setups = tuple(RunSetup(model, scenario_profile(scenarios[i], model.structure, mp),
                                    geometry, mp, run_gaps(scenarios[i], line_model, mp, lifting))
                           for i, mp in members)
            groups.append((members[0][0], BatchGroup(tuple(i for i, _ in members), setups)))
    return [g for _, g in sorted(groups, key=lambda item: item[0])]


def simulate_batch(scenarios: list[Scenario], method: str = "auto",
                   prefixes: PrefixStore | None = None,
                   share_prefix: bool = True) -> list[dict[str, Any]]:
    """SPEC 3.2 results of many scenarios, those sharing K_eff stepped together.

    Parameters
    ----------
    scenarios : any scenarios; grouped by :func:`plan_groups`.
    method : factorisation (see :class:`solver.factor.Factor`).
    prefixes : unsettled prefixes kept between calls (:mod:`solver.prefix`); a group's
        runs share one prefix within the call in any case.
    share_prefix : False runs every group over its whole passage (no shared prefix).

    Returns
    -------
    One result per scenario, in order, equal to :func:`solver.simulate.simulate`'s
    (``meta.wall_s`` is the group's wall time shared out; ``meta.batch`` the group size;
    ``meta.shared_prefix_steps`` the steps taken from a shared unsettled prefix, whose
    neglected settlement input is below ``PREFIX_RTOL`` of its peak).
    A diverging or non-converging run raises for its whole group.
    """
    return [doc for doc, _ in simulate_batch_signals(scenarios, method, prefixes, share_prefix)]


def simulate_batch_signals(scenarios: list[Scenario], method: str = "auto",
                           prefixes: PrefixStore | None = None, share_prefix: bool = True
                           ) -> list[tuple[dict[str, Any], RunSignals]]:
    """:func:`simulate_batch` with each run's :class:`solver.safety.RunSignals` (what its
    verdict was computed from) beside its result; the threshold search predicts from them."""
    results: list[tuple[dict[str, Any], RunSignals] | None] = [None] * len(scenarios)
    store = None if not share_prefix else PrefixStore() if prefixes is None else prefixes
    for group in plan_groups(scenarios):
        started = time.perf_counter()
        histories = _group_histories(group, scenarios, method, store)
        wall = (time.perf_counter() - started) / len(histories)
        for i, s, hist in zip(group.indices, group.setups, histories, strict=True):
            dyn = dynamic_result(s.model, s.geometry, hist, field_every(scenarios[i]))
            doc = answer(scenarios[i], s, dyn, wall)
            doc["meta"]["batch"] = len(histories)
            results[i] = (doc, run_signals(dyn, s.geometry.speed_ms))
    return [r for r in results if r is not None]


def prefix_key(scenario: Scenario, setup: RunSetup) -> str:
    """What makes two runs' unsettled prefixes the same: model and time grid, interlayer
    state of the run, irregularity (JSON text)."""
    active = run_active_set(scenario, setup.mapping)
    digest = None if active is None else hashlib.sha256(
        np.ascontiguousarray(active).tobytes()).hexdigest()
    return json.dumps({"model": model_key(scenario), "active": digest,
                       "irregularity": to_dict(scenario)["irregularity"]}, sort_keys=True)


def _group_histories(group: BatchGroup, scenarios: list[Scenario], method: str,
                     store: PrefixStore | None) -> list[History]:
    """The histories of one group's runs: stepped together over the whole passage or,
    when they begin alike for long enough, from a shared unsettled prefix on."""
    setup0, first = group.setups[0], scenarios[group.indices[0]]
    newmark, geometry, model = first.solver.newmark, setup0.geometry, setup0.model
    check_dynamics(newmark, geometry, first.solver.max_steps)
    fields = [field_every(scenarios[i]) for i in group.indices]
    paths = [wheel_path(s.model, s.profile, s.geometry) for s in group.setups]
    runs = [run_input(s.model, s.profile, s.geometry, newmark, f, p, s.gaps)
            for s, f, p in zip(group.setups, fields, paths, strict=True)]
    factor = Factor(model.system.effective_stiffness(runs[0].scheme, runs[0].dt_s), method)
    # a displacement field is recorded over the whole passage; a hanging track's runs are
    # not shared: the prefix is run without gap contacts, and a piece can close under the
    # train before any settlement reaches the rail, far from the wheels (a girder bending
    # under them), at a level only the run itself finds (docs/model.md, Cost)
    if store is None or any(fields) or any(s.gaps is not None for s in group.setups):
        return integrate_batch(runs, factor=factor)
    k = shared_prefix_steps([divergence_level(s.mapping.rail_irregularity_m(p.x_m))
                             for s, p in zip(group.setups, paths, strict=True)], geometry.n_steps)
    if not k:
        return integrate_batch(runs, factor=factor)
    keys = [prefix_key(scenarios[i], s) for i, s in zip(group.indices, group.setups, strict=True)]
    kept = {key: store.find(key, k) for key in dict.fromkeys(keys)}
    k = min((p.steps for p in kept.values() if p is not None), default=k)
    heads = {key: p for key, p in kept.items() if p is not None and p.steps == k}
    missing = [key for key in kept if key not in heads]
    if missing:  # the unsettled runs to the prefix's end, stepped together
        todo = []
        for key in missing:
            j = keys.index(key)
            geometric = geometric_profile(scenarios[group.indices[j]], model.structure)
            head = sliced_path(paths[j], 0, k)
            head = replace(head, irregularity_m=np.asarray(geometric(head.x_m), dtype=float))
            todo.append(replace(run_input(model, geometric, geometry, newmark, 0, head),
                                n_steps=k))
        for key, hist in zip(missing, integrate_batch(todo, factor=factor), strict=True):
            heads[key] = PrefixState.from_history(hist)
            store.put(key, heads[key])
    starts = [heads[key] for key in keys]
    rests = integrate_batch([continuation(run, p) for run, p in zip(runs, starts, strict=True)],
                            factor=factor)
    return [stitched(p, rest, geometry.dt_s) for p, rest in zip(starts, rests, strict=True)]
