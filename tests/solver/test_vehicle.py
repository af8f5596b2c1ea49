"""Half-vehicle train: matrices, statics, presets, and the harmonic steady state."""

from __future__ import annotations

import numpy as np
import pytest
from beam_models import RAIL_EI_NM2, RAIL_MASS_KG_M, beam_on_foundation

from solver.errors import InvalidModelError
from solver.irregularity import HarmonicProfile
from solver.scenario import VehicleSpec
from solver.simulate import RunGeometry, couple, run_dynamics
from solver.vehicle import GRAVITY_M_S2, PRESETS, build_train, resolve_vehicle

P = PRESETS["CRH380A"]


def textbook_half_car_stiffness(p=P) -> np.ndarray:
    """K of one half car written out entry by entry (z down, displacement at s: z + s phi)."""
    ks, kp, lc, lt = (p.secondary_stiffness_N_m, p.primary_stiffness_N_m,
                      p.bogie_half_distance_m, p.half_wheelbase_m)
    K = np.zeros((10, 10))
    K[0, 0], K[1, 1] = 2 * ks, 2 * ks * lc**2
    for j, s in ((2, lc), (4, -lc)):  # bogie bounce DOFs under car-body points s
        K[j, j], K[j + 1, j + 1] = ks + 2 * kp, 2 * kp * lt**2
        K[0, j] = K[j, 0] = -ks
        K[1, j] = K[j, 1] = -ks * s
    for w, (j, s) in zip(range(6, 10), ((2, lt), (2, -lt), (4, lt), (4, -lt)), strict=True):
        K[w, w] = kp
        K[j, w] = K[w, j] = -kp
        K[j + 1, w] = K[w, j + 1] = -kp * s
    return K


def test_half_car_matrices_match_the_textbook_form():
    train = build_train(P)
    np.testing.assert_allclose(train.K, textbook_half_car_stiffness(), rtol=1e-14)
    c_ratio = P.primary_damping_Ns_m / P.primary_stiffness_N_m
    np.testing.assert_allclose(train.C[6:, 6:], c_ratio * train.K[6:, 6:])
    np.testing.assert_allclose(np.diag(train.M), 0.5 * np.array(
        [34_500, 1.5604e6, 3_500, 1_722, 3_500, 1_722, 2_200, 2_200, 2_200, 2_200]))


def test_static_wheel_load_is_the_weight_share():
    train = build_train(P, n_cars=3)
    expected = (P.carbody_mass_kg + 2 * P.bogie_mass_kg + 4 * P.wheelset_mass_kg) * GRAVITY_M_S2 / 8
    assert expected == pytest.approx(61.68e3, rel=1e-3)  # REFERENCE 1: 61.7 kN
    np.testing.assert_allclose(train.static_wheel_load_N, expected, rtol=1e-12)
    assert train.static_wheel_load_N.sum() == pytest.approx(train.gravity_N.sum(), rel=1e-12)


def test_static_suspension_deflection_with_wheels_held():
    train = build_train(P)
    _, z = train.static_state(np.zeros(4))
    g = GRAVITY_M_S2
    primary = (0.25 * P.carbody_mass_kg + 0.5 * P.bogie_mass_kg) * g / 2 / P.primary_stiffness_N_m
    secondary = 0.25 * P.carbody_mass_kg * g / P.secondary_stiffness_N_m
    assert z[2] == pytest.approx(primary, rel=1e-12)
    assert z[0] == pytest.approx(primary + secondary, rel=1e-12)
    assert abs(z[1]) < 1e-14  # symmetric car: no static pitch


def test_train_cars_are_spaced_by_car_length_and_uncoupled():
    train = build_train(P, n_cars=2)
    lc, lt, Lc = P.bogie_half_distance_m, P.half_wheelbase_m, P.car_length_m
    np.testing.assert_allclose(train.wheel_offset_m[:4], [0, 2 * lt, 2 * lc, 2 * lc + 2 * lt])
    np.testing.assert_allclose(train.wheel_offset_m[4:], train.wheel_offset_m[:4] + Lc)
    assert np.all(train.K[:10, 10:] == 0) and np.all(train.C[:10, 10:] == 0)
    # free half car (no track): bounce, pitch, and each bogie pitching with its wheelsets
    assert np.sum(np.abs(np.linalg.eigvalsh(train.K)) < 1e-6 * P.primary_stiffness_N_m) == 8


def test_presets_carry_sources_and_resolve():
    assert set(PRESETS) >= {"CRH380A", "CRH3", "ICE3"}
    assert all("REFERENCE 1" in p.source for p in PRESETS.values())
    assert resolve_vehicle(VehicleSpec()) is PRESETS["CRH380A"]
    heavier = resolve_vehicle(VehicleSpec("ICE3", {"carbody_mass_kg": 50_000.0}))
    assert heavier.carbody_mass_kg == 50_000.0 and "overridden" in heavier.source
    full = {k: getattr(P, k) for k in P.__dataclass_fields__ if k != "source"}
    assert resolve_vehicle(VehicleSpec(None, full)).carbody_mass_kg == P.carbody_mass_kg


@pytest.mark.parametrize(("spec", "field"), [
    (VehicleSpec("TGV"), "vehicle.preset"),
    (VehicleSpec("CRH380A", {"engine_power_kW": 1.0}), "vehicle.engine_power_kW"),
    (VehicleSpec("CRH380A", {"bogie_mass_kg": -1.0}), "vehicle.bogie_mass_kg"),
    (VehicleSpec(None, {"carbody_mass_kg": 1.0}), "vehicle.carbody_pitch_inertia_kgm2"),
])
def test_bad_vehicle_names_its_field(spec, field):
    with pytest.raises(InvalidModelError) as err:
        resolve_vehicle(spec)
    assert err.value.field == field


def carbody_frf_amplitude(train, wavelength: float, speed: float, amp: float) -> np.ndarray:
    """Steady car-body acceleration amplitudes (centre, front, rear bogie), wheels on profile."""
    om = 2 * np.pi * speed / wavelength
    w = train.wheel_dofs
    f = np.setdiff1d(np.arange(train.n_dof), w)
    D = train.K + 1j * om * train.C - om**2 * train.M
    z_w = amp * np.exp(-1j * 2 * np.pi * train.wheel_offset_m / wavelength)
    z_f = np.linalg.solve(D[np.ix_(f, f)], -D[np.ix_(f, w)] @ z_w)
    z = np.zeros(train.n_dof, complex)
    z[f], z[w] = z_f, z_w
    lc = train.bogie_half_distance_m
    return om**2 * np.abs([z[0], z[0] + lc * z[1], z[0] - lc * z[1]])


def _fit_amplitude(t: np.ndarray, y: np.ndarray, om: float) -> float:
    A = np.stack([np.cos(om * t), np.sin(om * t), np.ones_like(t)], axis=1)
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(np.hypot(c[0], c[1]))


def test_carbody_acceleration_on_stiff_track_matches_frequency_response():
    wavelength, speed, amp, duration = 50.0, 70.0, 2e-3, 14.0  # 1.4 Hz, near the car-body modes
    train = build_train(P)
    rail = beam_on_foundation(np.arange(-40.0, speed * duration + 20.0, 0.5), RAIL_EI_NM2,
                              RAIL_MASS_KG_M, k_N_m2=1e10, c_Ns_m2=1e6)  # very stiff track
    result = run_dynamics(couple(rail, train), HarmonicProfile(wavelength, amp),
                          RunGeometry(0.0, 1, speed, speed * duration, 1e-3))
    om = 2 * np.pi * speed / wavelength
    tail = result.t_s > duration - 4.0
    measured = [_fit_amplitude(result.t_s[tail], result.carbody_acc_ms2[0, k, tail], om)
                for k in range(3)]
    expected = carbody_frf_amplitude(train, wavelength, speed, amp)
    assert expected.min() > 0.05  # a response worth measuring, m/s^2
    np.testing.assert_allclose(measured, expected, rtol=0.02)
