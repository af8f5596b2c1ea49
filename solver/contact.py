"""Wheel-rail contact: nonlinear Hertz law with loss of contact, moving contact points.

Hertz (REFERENCE section 3, after Zhai): ``P = (dz / G)^1.5`` for ``dz > 0``,
else 0, with ``G = 4.57 R^-0.149 * 1e-8 m/N^(2/3)`` (conical tread).
``dz = z_wheel - w_rail(x) - r(x)``, all downward positive, where ``w_rail``
comes from the rail element's Hermite shape functions at the contact point
(the seed's "virtual DOF" method, eq. 9-15) and ``r`` is the irregularity.

A contact's compression is a linear form of the state, ``dz = c . u[dofs] - r``
with ``dofs = [4 rail DOFs, wheel DOF]`` and ``c = [-N1..-N4, +1]``; the
contact force on the system is ``-c * P`` at the same DOFs (the rail is pushed
down, the wheel up). :class:`ContactPath` holds these forms for every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solver.errors import InvalidModelError
from solver.model import RailLine


def hertz_constant(wheel_radius_m: float, tread: str = "conical") -> float:
    """Hertz contact constant G, m/N^(2/3) (REFERENCE 3).

    ``conical``: 4.57 R^-0.149 1e-8; ``worn`` (LM tread): 3.86 R^-0.115 1e-8.
    """
    if wheel_radius_m <= 0:
        raise InvalidModelError("wheel radius must be positive", field="vehicle.wheel_radius_m")
    if tread == "conical":
        return 4.57 * wheel_radius_m**-0.149 * 1e-8
    if tread == "worn":
        return 3.86 * wheel_radius_m**-0.115 * 1e-8
    raise InvalidModelError(f"unknown tread {tread!r}")


def hertz_force(dz_m: NDArray[np.float64], G: float) -> NDArray[np.float64]:
    """Contact force P (N, compression) for compression dz (m); zero in loss of contact."""
    dz = np.maximum(dz_m, 0.0)
    return dz * np.sqrt(dz) * G**-1.5  # (dz / G)^1.5 without the slow power


def hertz_stiffness(dz_m: NDArray[np.float64], G: float) -> NDArray[np.float64]:
    """dP/d(dz) = 1.5 dz^0.5 / G^1.5 (N/m); zero in loss of contact."""
    dz = np.maximum(dz_m, 0.0)
    return np.sqrt(dz) * (1.5 * G**-1.5)


def hertz_compression(force_N: NDArray[np.float64], G: float) -> NDArray[np.float64]:
    """Inverse law: compression dz = G P^(2/3) (m) under force P >= 0 (N)."""
    return G * np.asarray(force_N, dtype=float) ** (2.0 / 3.0)


@dataclass(frozen=True, slots=True)
class ContactPath:
    """Where each wheel touches the rail at every time level.

    dofs : (n_t, m, 5) global DOFs [rail w1, theta1, w2, theta2, wheel].
    coeff : (n_t, m, 5) compression coefficients [-N1, -N2, -N3, -N4, +1].
    irregularity_m : (n_t, m) irregularity under each wheel, downward +, m.
    x_m : (n_t, m) contact positions, m.
    hertz_G : Hertz constant, m/N^(2/3).
    """

    dofs: NDArray[np.int64]
    coeff: NDArray[np.float64]
    irregularity_m: NDArray[np.float64]
    x_m: NDArray[np.float64]
    hertz_G: float

    def __post_init__(self) -> None:
        n_t, m, five = self.dofs.shape
        if five != 5 or self.coeff.shape != self.dofs.shape:
            raise InvalidModelError("contact dofs/coeff must have shape (n_t, m, 5)")
        if self.irregularity_m.shape != (n_t, m) or self.x_m.shape != (n_t, m):
            raise InvalidModelError("irregularity and positions must have shape (n_t, m)")

    @property
    def n_contacts(self) -> int:
        return int(self.dofs.shape[1])

    def compression(self, step: int, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """(m,) compression dz at time level ``step`` for global state u, m."""
        c_u = np.einsum("ij,ij->i", self.coeff[step], u[self.dofs[step]])
        return c_u - self.irregularity_m[step]

    def rail_displacement(self, step: int, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """(m,) rail displacement under each wheel (Hermite interpolation), m."""
        c, d = self.coeff[step, :, :4], self.dofs[step, :, :4]
        return -np.einsum("ij,ij->i", c, u[d])


def contact_path(rail: RailLine, x_m: NDArray[np.float64], wheel_dofs: NDArray[np.int64],
                 irregularity_m: NDArray[np.float64], hertz_G: float) -> ContactPath:
    """Build the contact forms for wheels at positions x (n_t, m) with global wheel DOFs (m,)."""
    x = np.asarray(x_m, dtype=float)
    rdofs, weights = rail.interpolation(x)
    wd = np.broadcast_to(np.asarray(wheel_dofs)[None, :, None], x.shape + (1,))
    dofs = np.concatenate([rdofs, wd], axis=-1).astype(np.int64)
    coeff = np.concatenate([-weights, np.ones(x.shape + (1,))], axis=-1)
    return ContactPath(dofs, coeff, np.asarray(irregularity_m, dtype=float), x, float(hertz_G))
