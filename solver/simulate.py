"""Scenario -> coupled train-track-structure run -> SPEC section 3.2 result.

:func:`run_dynamics` is the physics run on a given structure (reused by the
threshold search: pass the same ``factor`` for runs sharing model and time
step); :func:`simulate` builds the line model, the settlement mapping, the
irregularity and the vehicle from a :class:`~solver.scenario.Scenario`, runs
the dynamics, evaluates safety and returns plain JSON.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

import solver
from solver.contact import ContactPath, contact_path, hertz_compression, hertz_constant
from solver.errors import InvalidModelError, ResourceLimitError, SingularSystemError
from solver.integrate import (
    NEWMARK,
    Factor,
    History,
    LinearSystem,
    Recording,
    RunInput,
    integrate_fast,
)
from solver.irregularity import Profile
from solver.model import Structure
from solver.reference import integrate_reference
from solver.vehicle import TrainModel


@dataclass(frozen=True, slots=True)
class CoupledModel:
    """Structure DOFs 0..n_s-1, then the train's DOFs; no coupling but the contacts."""

    structure: Structure
    train: TrainModel
    system: LinearSystem

    @property
    def n_structure(self) -> int:
        return self.structure.n_dof

    @property
    def wheel_dofs(self) -> NDArray[np.int64]:
        return self.n_structure + self.train.wheel_dofs


def couple(structure: Structure, train: TrainModel) -> CoupledModel:
    """Block-diagonal M, C, K of structure and train; the train's weight as constant load."""
    def block(a: sp.sparray, b: NDArray) -> sp.csr_array:
        return sp.csr_array(sp.block_diag([sp.csr_array(a), sp.csr_array(b)], format="csr"))

    f = np.concatenate([np.zeros(structure.n_dof), train.gravity_N])
    system = LinearSystem(block(structure.M, train.M), block(structure.C, train.C),
                          block(structure.K, train.K), f)
    return CoupledModel(structure, train, system)


@dataclass(frozen=True, slots=True)
class RunGeometry:
    """Constant-speed passage: leading wheel from ``x_front_start_m`` over ``distance_m``.

    direction : +1 towards +x, -1 towards -x.
    """

    x_front_start_m: float
    direction: int
    speed_ms: float
    distance_m: float
    dt_s: float

    def __post_init__(self) -> None:
        if self.speed_ms <= 0:
            raise InvalidModelError("speed_kmh: must be positive", field="speed_kmh")
        if self.distance_m <= 0:
            raise InvalidModelError("run.distance_m: must be positive", field="run.distance_m")
        if self.dt_s <= 0:
            raise InvalidModelError("solver.dt_s: must be positive", field="solver.dt_s")
        if self.direction not in (1, -1):
            raise InvalidModelError("direction must be +1 or -1")

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.distance_m / (self.speed_ms * self.dt_s))))

    def x_front_m(self) -> NDArray[np.float64]:
        """(n_t,) leading-wheel position at each time level, m."""
        return self.x_front_start_m + self.direction * self.speed_ms * self.dt_s * np.arange(
            self.n_steps + 1)

    def wheel_x_m(self, offsets_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n_t, m) position of wheels lying ``offsets_m`` behind the leading wheel, m."""
        return self.x_front_m()[:, None] - self.direction * offsets_m[None, :]


@dataclass(frozen=True, slots=True)
class DynamicResult:
    """Signals of one run, time along the last axis; n_t = steps + 1.

    t_s, x_front_m : (n_t,).
    wheel_rail_force_N, rail_under_wheel_m, compression_m : (m, n_t).
    carbody_acc_ms2 : (n_cars, 3, n_t) at centre, above the front and the rear bogie.
    girder_midspan_m : (n_spans, n_t).
    static_wheel_load_N : (m,).
    rail_field_x_m (n_nodes,), rail_field_t_s (n_f,), rail_field_m (n_f, n_nodes): optional.
    """

    t_s: NDArray[np.float64]
    x_front_m: NDArray[np.float64]
    wheel_rail_force_N: NDArray[np.float64]
    rail_under_wheel_m: NDArray[np.float64]
    compression_m: NDArray[np.float64]
    carbody_acc_ms2: NDArray[np.float64]
    girder_midspan_m: NDArray[np.float64]
    static_wheel_load_N: NDArray[np.float64]
    rail_field_x_m: NDArray[np.float64]
    rail_field_t_s: NDArray[np.float64]
    rail_field_m: NDArray[np.float64]
    history: History


def static_start(model: CoupledModel, path: ContactPath) -> NDArray[np.float64]:
    """Static equilibrium of train + structure at the start position, (n,) m.

    The half vehicle is statically determinate: its wheel loads are known. The
    structure is solved under them, then each wheel is placed on the rail plus
    irregularity plus its Hertz compression, and the vehicle follows.
    """
    s, train = model.structure, model.train
    loads = train.static_wheel_load_N
    f = np.zeros(s.n_dof)
    np.add.at(f, path.dofs[0, :, :4], -path.coeff[0, :, :4] * loads[:, None])
    try:
        u_s = spla.splu(sp.csc_matrix(s.K)).solve(f)
    except RuntimeError as err:
        raise SingularSystemError(f"structure stiffness singular: {err}") from err
    u = np.concatenate([u_s, np.zeros(train.n_dof)])
    rail = path.rail_displacement(0, u)
    wheel_z = rail + path.irregularity_m[0] + hertz_compression(loads, path.hertz_G)
    _, z = train.static_state(wheel_z)
    u[s.n_dof:] = z
    return u


def run_dynamics(model: CoupledModel, profile: Profile, geometry: RunGeometry, *,
                 newmark: str = "average_acceleration", field_every: int = 0,
                 integrator: str = "fast", factor: Factor | None = None,
                 progress: Callable[[float], None] | None = None,
                 max_steps: int | None = None) -> DynamicResult:
    """Run the train over the structure from static equilibrium; fast or reference integrator.

    field_every : record the rail displacement at every rail node every so many steps (0: off).
    """
    if newmark not in NEWMARK:
        raise InvalidModelError(f"solver.newmark: one of {', '.join(NEWMARK)}", field="solver.newmark")
    if max_steps is not None and geometry.n_steps > max_steps:
        raise ResourceLimitError(f"{geometry.n_steps} steps exceed the limit of {max_steps}",
                                 field="solver.max_steps")
    s, train = model.structure, model.train
    x = geometry.wheel_x_m(train.wheel_offset_m)
    path = contact_path(s.rail, x, model.wheel_dofs, profile(x),
                        hertz_constant(train.params.wheel_radius_m))
    rail_w = s.rail.dofs[:, 0]
    probes = np.concatenate([model.n_structure + train.carbody_dofs.ravel(), s.girder_midspan_dofs])
    recording = Recording(probes.astype(np.int64), rail_w if field_every else rail_w[:0],
                          max(field_every, 1))
    u0 = static_start(model, path)
    run = RunInput(model.system, geometry.dt_s, geometry.n_steps, u0, np.zeros_like(u0),
                   np.zeros_like(u0), path, None, s.rail.dofs, recording, NEWMARK[newmark])
    if integrator == "fast":
        hist = integrate_fast(run, progress, factor)
    elif integrator == "reference":
        hist = integrate_reference(run, progress)
    else:
        raise InvalidModelError(f"unknown integrator {integrator!r}")
    return _result(model, geometry, hist, field_every)


def _result(model: CoupledModel, geometry: RunGeometry, hist: History,
            field_every: int) -> DynamicResult:
    train = model.train
    n_c = 2 * train.n_cars
    acc = np.zeros((hist.t_s.size, train.n_dof))
    acc[:, train.carbody_dofs.ravel()] = hist.probe_a[:, :n_c]
    carbody = np.moveaxis(train.carbody_acceleration(acc), 0, -1)  # (n_cars, 3, n_t)
    return DynamicResult(
        hist.t_s, geometry.x_front_m(), hist.contact_force_N.T, hist.rail_under_wheel_m.T,
        hist.compression_m.T, carbody, hist.probe_u[:, n_c:].T, train.static_wheel_load_N,
        model.structure.rail.x_m if field_every else np.zeros(0), hist.field_t_s, hist.field_u,
        hist)
