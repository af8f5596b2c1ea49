"""The assembled linear structure as the dynamics sees it, and rail interpolation.

A :class:`Structure` is what every model builder returns (the full
bridge-transition-subgrade line from :mod:`solver.assembly`, or a plain beam in
tests) and what the integrators consume. It carries one rail line and the half
of the structure below it (the 2D per-rail model, see ``docs/model.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.elements.beam import hermite_shape, hermite_shape_dx
from solver.errors import InvalidModelError


@dataclass(frozen=True, slots=True)
class RailLine:
    """The rail as a chain of Hermite beam elements.

    x_m : (n_nodes,) node positions along the line, strictly increasing, m.
    dofs : (n_nodes, 2) global DOF index of (w, theta) at each node.
    """

    x_m: NDArray[np.float64]
    dofs: NDArray[np.int64]

    def __post_init__(self) -> None:
        if self.x_m.ndim != 1 or self.x_m.size < 2 or np.any(np.diff(self.x_m) <= 0):
            raise InvalidModelError("rail node positions must be strictly increasing")
        if self.dofs.shape != (self.x_m.size, 2):
            raise InvalidModelError("rail dofs must have shape (n_nodes, 2)")

    @property
    def x_min_m(self) -> float:
        return float(self.x_m[0])

    @property
    def x_max_m(self) -> float:
        return float(self.x_m[-1])

    def locate(self, x_m: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Element index and local coordinate xi in [0, 1] of each point, shape (...,)."""
        x = np.asarray(x_m, dtype=float)
        if np.any(x < self.x_m[0] - 1e-9) or np.any(x > self.x_m[-1] + 1e-9):
            raise InvalidModelError(
                f"point outside the rail [{self.x_m[0]:.3f}, {self.x_m[-1]:.3f}] m"
            )
        el = np.clip(np.searchsorted(self.x_m, x, side="right") - 1, 0, self.x_m.size - 2)
        L = self.x_m[el + 1] - self.x_m[el]
        return el, np.clip((x - self.x_m[el]) / L, 0.0, 1.0)

    def interpolation(
        self, x_m: NDArray[np.float64], derivative: bool = False
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Global DOFs (..., 4) and Hermite weights (..., 4) giving w (or dw/dx) at x.

        ``w(x) = sum(weights * u[dofs], axis=-1)``: the seed's "virtual DOF"
        interpolation of the rail under a wheel (seed eq. 13-15).
        """
        el, xi = self.locate(x_m)
        L = self.x_m[el + 1] - self.x_m[el]
        dofs = np.concatenate([self.dofs[el], self.dofs[el + 1]], axis=-1)
        weights = hermite_shape_dx(xi, L) if derivative else hermite_shape(xi, L)
        return dofs, weights


@dataclass(frozen=True, slots=True)
class Structure:
    """Linear, time-invariant structure: M, C, K and where its outputs live.

    M, C, K : (n_dof, n_dof) symmetric sparse matrices, kg, N*s/m, N/m.
    rail : the rail line (contact points are interpolated on it).
    girder_midspan_dofs : (n_spans,) w DOF at each girder's mid-span (empty off-bridge).
    soil_surface_dofs : (n,) vertical DOFs of the soil surface nodes (may be empty).
    soil_surface_x_m : (n,) their positions.
    info : free-form description for ``meta`` (counts by component), not used in numerics.
    """

    M: sp.csr_array
    C: sp.csr_array
    K: sp.csr_array
    rail: RailLine
    girder_midspan_dofs: NDArray[np.int64] = field(
        default_factory=lambda: np.zeros(0, dtype=np.int64)
    )
    soil_surface_dofs: NDArray[np.int64] = field(
        default_factory=lambda: np.zeros(0, dtype=np.int64)
    )
    soil_surface_x_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    info: dict[str, int | float | str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.K.shape[0]
        for name in ("M", "C", "K"):
            if getattr(self, name).shape != (n, n):
                raise InvalidModelError(f"{name} must be square of size {n}")
        if self.rail.dofs.max() >= n:
            raise InvalidModelError("rail DOF index outside the model")

    @property
    def n_dof(self) -> int:
        return int(self.K.shape[0])
