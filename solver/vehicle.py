"""Vertical 10-DOF rail vehicle (half vehicle on one rail), presets and trains.

Each car is a rigid multibody in the vertical plane (seed section 2.1.4): car
body (bounce, pitch), two bogies (bounce, pitch), four wheelsets (bounce),
linear primary (axle box) and secondary (air spring) spring-dashpots.

The model carries one rail, so it carries half the vehicle (``docs/model.md``,
REFERENCE section 1): masses and inertias are halved, with one axle-box spring
per wheelset and one air spring per bogie at their full per-unit values.

Conventions: displacements positive downward. The displacement of a point of
a rigid body at forward distance ``s`` from its centre is ``z + s * phi``
(``phi`` positive nose down). DOFs of car ``k`` start at ``10 k``::

    [z_c, phi_c, z_t1, phi_t1, z_t2, phi_t2, z_w1, z_w2, z_w3, z_w4]

bogie 1 and wheel 1 lead. Spring compression = upper minus lower displacement.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solver.errors import InvalidModelError
from solver.scenario import VehicleSpec

GRAVITY_M_S2 = 9.81  # assumption: standard gravity, as in the 61.7 kN of REFERENCE 1
DOFS_PER_CAR = 10
WHEELS_PER_CAR = 4


@dataclass(frozen=True, slots=True)
class VehicleParameters:
    """Full-vehicle parameters of one car (REFERENCE section 1 table).

    Suspension values are per axle box (primary) and per air spring
    (secondary); the solver halves masses and inertias for the per-rail model.
    """

    carbody_mass_kg: float
    carbody_pitch_inertia_kgm2: float
    bogie_mass_kg: float
    bogie_pitch_inertia_kgm2: float
    wheelset_mass_kg: float
    primary_stiffness_N_m: float
    primary_damping_Ns_m: float
    secondary_stiffness_N_m: float
    secondary_damping_Ns_m: float
    bogie_half_distance_m: float
    half_wheelbase_m: float
    wheel_radius_m: float
    car_length_m: float
    source: str

    @property
    def static_wheel_load_N(self) -> float:
        """(Mc + 2 Mt + 4 Mw) g / 8: the weight share of one wheel on one rail."""
        total = self.carbody_mass_kg + 2 * self.bogie_mass_kg + 4 * self.wheelset_mass_kg
        return total * GRAVITY_M_S2 / 8.0


PRESETS: dict[str, VehicleParameters] = {
    # REFERENCE 1: CRH380A is a CRH2 derivative; CRH2-class set of Huo & Dai,
    # Shock and Vibration 2019, Table 1.
    "CRH380A": VehicleParameters(
        carbody_mass_kg=34_500.0,
        carbody_pitch_inertia_kgm2=1.5604e6,
        bogie_mass_kg=3_500.0,
        bogie_pitch_inertia_kgm2=1_722.0,
        wheelset_mass_kg=2_200.0,
        primary_stiffness_N_m=1.173e6,
        primary_damping_Ns_m=1.96e4,
        secondary_stiffness_N_m=0.61e6,
        secondary_damping_Ns_m=9.8e3,
        bogie_half_distance_m=8.75,
        half_wheelbase_m=1.25,
        wheel_radius_m=0.43,
        car_length_m=25.0,  # assumption: 25 m intermediate car of the CRH2/CRH380A family
        source="REFERENCE 1: CRH2-class set (Huo & Dai, Shock and Vibration 2019, Table 1)",
    ),
    # REFERENCE 1: CRH3-class motor car, Struct. Control Health Monit. 2024, Table 2;
    # inertias also Shock and Vibration 2014, Table 1.
    "CRH3": VehicleParameters(
        carbody_mass_kg=48_000.0,
        carbody_pitch_inertia_kgm2=2.7e6,
        bogie_mass_kg=3_200.0,
        bogie_pitch_inertia_kgm2=7_200.0,
        wheelset_mass_kg=2_400.0,
        primary_stiffness_N_m=1.04e6,
        primary_damping_Ns_m=5e3,
        secondary_stiffness_N_m=4.0e5,
        secondary_damping_Ns_m=6e3,
        bogie_half_distance_m=8.6875,
        half_wheelbase_m=1.25,
        wheel_radius_m=0.43,  # REFERENCE 1: assumed
        car_length_m=24.775,  # assumption: Velaro-family intermediate car length
        source="REFERENCE 1: CRH3-class motor car (Struct. Control Health Monit. 2024, Table 2)",
    ),
    # REFERENCE 1: ICE3 (Velaro E), Goicolea 2014 as used in the public TTB-2D tool.
    "ICE3": VehicleParameters(
        carbody_mass_kg=47_800.0,
        carbody_pitch_inertia_kgm2=1.957888e6,
        bogie_mass_kg=3_500.0,
        bogie_pitch_inertia_kgm2=1_715.0,
        wheelset_mass_kg=1_800.0,
        primary_stiffness_N_m=1.2e6,
        primary_damping_Ns_m=1.0e4,
        secondary_stiffness_N_m=3.5e5,
        secondary_damping_Ns_m=2.0e4,
        bogie_half_distance_m=8.6875,
        half_wheelbase_m=1.25,
        wheel_radius_m=0.43,  # REFERENCE 1: assumed
        car_length_m=24.775,  # assumption: ICE3 intermediate car length
        source="REFERENCE 1: ICE3 / Velaro E (Goicolea 2014, TTB-2D)",
    ),
}

_NUMERIC_FIELDS = tuple(f.name for f in dataclasses.fields(VehicleParameters) if f.name != "source")


def resolve_vehicle(spec: VehicleSpec) -> VehicleParameters:
    """The parameter set a vehicle spec asks for: a preset, its overrides, or a full set.

    Raises
    ------
    InvalidModelError
        Unknown preset (``field="vehicle.preset"``), unknown or non-positive
        parameter, or an incomplete set without preset (``field="vehicle.<key>"``).
    """
    for key, value in spec.params.items():
        if key not in _NUMERIC_FIELDS:
            raise InvalidModelError(f"vehicle.{key}: unknown vehicle parameter",
                                    field=f"vehicle.{key}")
        if not np.isfinite(value) or value <= 0:
            raise InvalidModelError(f"vehicle.{key}: must be positive", field=f"vehicle.{key}")
    if spec.preset is None:
        missing = [k for k in _NUMERIC_FIELDS if k not in spec.params]
        if missing:
            raise InvalidModelError(
                f"vehicle.{missing[0]}: required without a preset", field=f"vehicle.{missing[0]}"
            )
        return VehicleParameters(**{k: float(spec.params[k]) for k in _NUMERIC_FIELDS},
                                 source="user-supplied parameter set")
    if spec.preset not in PRESETS:
        known = ", ".join(PRESETS)
        raise InvalidModelError(f"vehicle.preset: unknown preset (known: {known})",
                                field="vehicle.preset")
    base = PRESETS[spec.preset]
    if not spec.params:
        return base
    keys = ", ".join(sorted(spec.params))
    return dataclasses.replace(base, **{k: float(v) for k, v in spec.params.items()},
                               source=f"{base.source}; overridden: {keys}")


@dataclass(frozen=True, slots=True)
class TrainModel:
    """Linear half-vehicle train: matrices, gravity load and wheel geometry.

    M, C, K : (n, n) dense, n = 10 * n_cars, kg / N*s/m / N/m (and rotational).
    gravity_N : (n,) weight of each DOF's body (zero on pitch DOFs), N, downward.
    wheel_dofs : (m,) local DOF of each wheelset, m = 4 * n_cars, leading wheel first.
    wheel_offset_m : (m,) distance of each wheel behind the leading wheel, m.
    carbody_dofs : (n_cars, 2) local (bounce, pitch) DOFs of each car body.
    bogie_half_distance_m : lc, used to read the acceleration above the bogies.
    params : the full-vehicle parameters the model was built from.
    """

    M: NDArray[np.float64]
    C: NDArray[np.float64]
    K: NDArray[np.float64]
    gravity_N: NDArray[np.float64]
    wheel_dofs: NDArray[np.int64]
    wheel_offset_m: NDArray[np.float64]
    carbody_dofs: NDArray[np.int64]
    bogie_half_distance_m: float
    params: VehicleParameters

    @property
    def n_dof(self) -> int:
        return int(self.K.shape[0])

    @property
    def n_cars(self) -> int:
        return int(self.carbody_dofs.shape[0])

    @property
    def static_wheel_load_N(self) -> NDArray[np.float64]:
        """(m,) wheel loads in static equilibrium on a level rail, N (statically determinate)."""
        loads, _ = self.static_state(np.zeros(self.wheel_dofs.size))
        return loads

    def static_state(self, wheel_z_m: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """Static equilibrium with the wheelsets held at ``wheel_z_m`` (m,).

        Returns
        -------
        wheel_load_N : (m,) compressive contact force on each wheel, N.
        z_m : (n,) displacement of every vehicle DOF, m.
        """
        w = self.wheel_dofs
        free = np.setdiff1d(np.arange(self.n_dof), w)
        z = self.follow(wheel_z_m)
        z[free] += np.linalg.solve(self.K[np.ix_(free, free)], self.gravity_N[free])
        loads = self.gravity_N[w] - self.K[w] @ z
        return loads, z

    def follow(self, wheel_z_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n,) quasi-static motion of all DOFs when the wheelsets move by ``wheel_z_m`` (m,).

        Linear and weightless: ``z_free = -K_ff^-1 K_fw z_w``; applied to velocities it gives
        the vehicle following its wheels without suspension forces from gravity.
        """
        w = self.wheel_dofs
        free = np.setdiff1d(np.arange(self.n_dof), w)
        z = np.zeros(self.n_dof)
        z[w] = wheel_z_m
        z[free] = np.linalg.solve(self.K[np.ix_(free, free)], -self.K[np.ix_(free, w)] @ wheel_z_m)
        return z

    def carbody_acceleration(self, acc: NDArray[np.float64]) -> NDArray[np.float64]:
        """Car-body vertical acceleration at (centre, front bogie, rear bogie).

        acc : (..., n) accelerations of the vehicle DOFs; returns (..., n_cars, 3), m/s^2.
        """
        z = acc[..., self.carbody_dofs[:, 0]]
        phi = acc[..., self.carbody_dofs[:, 1]]
        lc = self.bogie_half_distance_m
        return np.stack([z, z + lc * phi, z - lc * phi], axis=-1)


def _car_springs(p: VehicleParameters) -> tuple[NDArray, NDArray, NDArray]:
    """Compression rows G (6, 10), stiffness (6,) and damping (6,) of one half car."""
    lc, lt = p.bogie_half_distance_m, p.half_wheelbase_m
    G = np.zeros((6, DOFS_PER_CAR))
    for j, s in enumerate((lc, -lc)):  # air springs: car body at s over bogie j
        G[j, [0, 1, 2 + 2 * j]] = [1.0, s, -1.0]
    for i, (j, s) in enumerate(((0, lt), (0, -lt), (1, lt), (1, -lt))):  # axle boxes
        G[2 + i, [2 + 2 * j, 3 + 2 * j, 6 + i]] = [1.0, s, -1.0]
    k = np.array([p.secondary_stiffness_N_m] * 2 + [p.primary_stiffness_N_m] * 4)
    c = np.array([p.secondary_damping_Ns_m] * 2 + [p.primary_damping_Ns_m] * 4)
    return G, k, c


def build_train(params: VehicleParameters, n_cars: int = 1) -> TrainModel:
    """Half-vehicle train of ``n_cars`` identical cars spaced by ``car_length_m``.

    No inter-car coupling (SPEC 2.3). Masses and inertias are halved.
    """
    if n_cars < 1:
        raise InvalidModelError("train.cars: at least one car", field="train.cars")
    p = params
    mass = 0.5 * np.array([p.carbody_mass_kg, p.carbody_pitch_inertia_kgm2,
                           p.bogie_mass_kg, p.bogie_pitch_inertia_kgm2,
                           p.bogie_mass_kg, p.bogie_pitch_inertia_kgm2]
                          + [p.wheelset_mass_kg] * 4)
    G, k, c = _car_springs(p)
    eye = np.eye(n_cars)
    weight = mass * GRAVITY_M_S2 * np.array([1, 0, 1, 0, 1, 0, 1, 1, 1, 1])
    lc, lt = p.bogie_half_distance_m, p.half_wheelbase_m
    car_offsets = np.array([0.0, 2 * lt, 2 * lc, 2 * lc + 2 * lt])
    cars = np.arange(n_cars)
    return TrainModel(
        M=np.kron(eye, np.diag(mass)),
        C=np.kron(eye, G.T @ (c[:, None] * G)),
        K=np.kron(eye, G.T @ (k[:, None] * G)),
        gravity_N=np.tile(weight, n_cars),
        wheel_dofs=(DOFS_PER_CAR * cars[:, None] + np.arange(6, 10)).ravel(),
        wheel_offset_m=(p.car_length_m * cars[:, None] + car_offsets).ravel(),
        carbody_dofs=DOFS_PER_CAR * cars[:, None] + np.array([0, 1]),
        bogie_half_distance_m=lc,
        params=p,
    )
