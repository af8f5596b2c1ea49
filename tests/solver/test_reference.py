"""The fast path solves the same equations as the re-factorise-every-step reference."""

from __future__ import annotations

import numpy as np
import pytest
from beam_models import RAIL_EI_NM2, RAIL_MASS_KG_M, beam_on_foundation

from solver.contact import hertz_force
from solver.integrate import contact_load
from solver.irregularity import SampledProfile
from solver.scenario import scenario_from_dict
from solver.simulate import (
    RunGeometry,
    RunSetup,
    couple,
    prepare_run,
    run_dynamics,
    static_start,
    wheel_path,
)
from solver.vehicle import PRESETS, build_train

STEPS = 40


def _both(irregularity: dict, settlement: dict) -> tuple:
    scenario = scenario_from_dict({
        "settlement": settlement, "irregularity": irregularity,
        "run": {"start_m": 159.8, "distance_m": STEPS * 350 / 3.6 * 1e-4},  # over the abutment
    })
    setup = prepare_run(scenario)
    fast = run_dynamics(setup.model, setup.profile, setup.geometry)
    ref = run_dynamics(setup.model, setup.profile, setup.geometry, integrator="reference")
    return fast, ref


def _relative_force_error(fast, ref) -> float:
    return float(np.max(np.abs(fast.wheel_rail_force_N - ref.wheel_rail_force_N))
                 / np.max(ref.static_wheel_load_N))


def test_fast_matches_reference_with_settlement_and_psd():
    fast, ref = _both({"kind": "psd", "spectrum": "china_hsr", "seed": 5},
                      {"kind": "pier", "pier": 6, "amplitude_mm": 15.0})
    assert fast.t_s.size == STEPS + 1
    assert np.ptp(ref.wheel_rail_force_N) > 2e3  # a dynamic window, not a constant
    assert _relative_force_error(fast, ref) < 1e-6
    # Newmark accelerations carry the displacements' solver tolerance times 1/(beta dt^2)
    np.testing.assert_allclose(fast.carbody_acc_ms2, ref.carbody_acc_ms2, rtol=0, atol=1e-5)
    assert fast.history.counters["factorizations"] == 1
    assert ref.history.counters["factorizations"] >= STEPS


def _loss_of_contact_runs(setup) -> None:
    fast = run_dynamics(setup.model, setup.profile, setup.geometry)
    ref = run_dynamics(setup.model, setup.profile, setup.geometry, integrator="reference")
    lost = ref.wheel_rail_force_N[0] == 0.0
    assert lost.sum() >= 5  # the leading wheel leaves the rail ...
    assert ref.wheel_rail_force_N[0, -1] > 0.0  # ... and lands again
    np.testing.assert_array_equal(fast.wheel_rail_force_N[0] == 0.0, lost)
    assert _relative_force_error(fast, ref) < 1e-6


def test_fast_matches_reference_through_loss_of_contact():
    x = np.arange(-30.0, 40.0, 0.3125)
    track = beam_on_foundation(x, RAIL_EI_NM2, RAIL_MASS_KG_M, k_N_m2=1e8, c_Ns_m2=1e5)
    drop = SampledProfile(np.array([0.0, 10.1, 10.2, 50.0]), np.array([0.0, 0.0, 5e-4, 5e-4]))
    model = couple(track, build_train(PRESETS["CRH380A"]))
    _loss_of_contact_runs(RunSetup(model, drop, RunGeometry(10.0, 1, 350 / 3.6, 1.5, 1e-4), None))


@pytest.mark.slow
def test_fast_matches_reference_through_loss_of_contact_on_the_line_model():
    drop = [[0.0, 0.0], [159.6, 0.0], [159.7, 0.5], [400.0, 0.5]]  # a 0.5 mm step down
    scenario = scenario_from_dict({"irregularity": {"kind": "measured", "points": drop},
                                   "run": {"start_m": 159.5, "distance_m": 0.8}})
    _loss_of_contact_runs(prepare_run(scenario))


def test_static_start_is_in_equilibrium():
    scenario = scenario_from_dict({"run": {"start_m": 40.0, "distance_m": 1.0},
                                   "settlement": {"kind": "pier", "pier": 2, "amplitude_mm": 5.0}})
    setup = prepare_run(scenario)
    path = wheel_path(setup.model, setup.profile, setup.geometry)
    u0, v0, a0 = static_start(setup.model, path, setup.profile, setup.geometry)
    dz = path.compression(0, u0)
    rate = np.einsum("ij,ij->i", path.coeff[0], v0[path.dofs[0]])
    np.testing.assert_allclose(rate, (path.irregularity_m[1] - path.irregularity_m[0]) / 1e-4,
                               rtol=0.05)  # wheels ride along the profile: no start-up impact
    assert np.max(np.abs(rate)) > 1e-3  # m/s: the settled rail does slope under the wheels
    np.testing.assert_allclose(hertz_force(dz, path.hertz_G), setup.model.train.static_wheel_load_N,
                               rtol=1e-10)
    system = setup.model.system
    residual = (system.M @ a0 + system.C @ v0 + system.K @ u0 - system.f_N
                - contact_load(path, 0, dz, system.n_dof))
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(system.f_N))
