"""Small structures with closed forms, from the Hermite beam element, for the dynamics tests."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from solver.elements.beam import hermite_mass, hermite_stiffness
from solver.model import RailLine, Structure

RAIL_EI_NM2 = 210e9 * 3.217e-5  # REFERENCE 2: CHN60, E 210 GPa, I 3.217e-5 m^4
RAIL_MASS_KG_M = 60.64  # REFERENCE 2: CHN60


def _assemble(element: np.ndarray, n_nodes: int) -> sp.csr_array:
    n_el = element.shape[0]
    dofs = 2 * np.arange(n_el)[:, None] + np.arange(4)
    rows = np.repeat(dofs, 4, axis=1).ravel()
    cols = np.tile(dofs, (1, 4)).ravel()
    return sp.csr_array(sp.coo_array((element.ravel(), (rows, cols)), shape=(2 * n_nodes,) * 2))


def beam_on_foundation(x_m: np.ndarray, EI: float, mass_kg_m: float, k_N_m2: float = 0.0,
                       c_Ns_m2: float = 0.0, end_springs_N_m: float = 0.0,
                       midspan: bool = False) -> Structure:
    """Euler-Bernoulli beam on a consistent Winkler bed (k, c per metre), optional end supports.

    ``end_springs_N_m`` adds vertical springs at both end nodes (simple supports).
    ``midspan`` records the node nearest to the middle as a "girder mid-span" DOF.
    """
    L = np.diff(x_m)
    n = x_m.size
    K = _assemble(hermite_stiffness(L, EI) + hermite_mass(L, k_N_m2), n)
    M = _assemble(hermite_mass(L, mass_kg_m), n)
    C = _assemble(hermite_mass(L, c_Ns_m2), n)
    if end_springs_N_m:
        ends = np.zeros(2 * n)
        ends[[0, 2 * (n - 1)]] = end_springs_N_m
        K = sp.csr_array(K + sp.diags_array(ends))
    rail = RailLine(np.asarray(x_m, dtype=float), np.arange(2 * n).reshape(n, 2))
    kwargs = {}
    if midspan:
        middle = int(np.argmin(np.abs(x_m - 0.5 * (x_m[0] + x_m[-1]))))
        kwargs = {"girder_midspan_dofs": np.array([2 * middle])}
    return Structure(M, C, K, rail, **kwargs)


def simply_supported_beam(length_m: float, n_el: int, EI: float, mass_kg_m: float) -> Structure:
    """Simply supported span: end supports as springs 1e6 x the beam's 48 EI / L^3."""
    x = np.linspace(0.0, length_m, n_el + 1)
    return beam_on_foundation(x, EI, mass_kg_m, end_springs_N_m=1e6 * 48 * EI / length_m**3,
                              midspan=True)


def assert_fast_paths_match_reference(out: dict, spring_N_m: float) -> None:
    """Gap contacts' runs ``out`` ("reference", "compiled", "numpy"): both fast engines within
    1e-6 of the static wheel load of the refactorising reference (wheel forces, and gap
    compressions times their spring), and within 1e-9 of each other."""
    ref = out["reference"]
    load = ref.static_wheel_load_N.max()
    for name in ("compiled", "numpy"):
        fast = out[name]
        assert np.max(np.abs(fast.wheel_rail_force_N - ref.wheel_rail_force_N)) < 1e-6 * load
        e_error = fast.history.gap_compression_m - ref.history.gap_compression_m
        assert spring_N_m * np.max(np.abs(e_error)) < 1e-6 * load
        assert fast.history.counters["gap_outside_max_m"] == 0.0
    a, b = out["compiled"], out["numpy"]
    assert np.max(np.abs(a.wheel_rail_force_N - b.wheel_rail_force_N)) < 1e-9 * load
