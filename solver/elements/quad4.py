"""Plane-strain 4-node quadrilateral: stiffness and consistent mass (seed eq. 4).

Element DOFs are ``[ux1, uz1, ux2, uz2, ux3, uz3, ux4, uz4]`` with nodes
counter-clockwise in the ``(x, z)`` plane (``z`` depth, positive downward,
like the vertical displacement). Elasticity is unchanged by the reflection,
so the usual plane-strain ``D`` applies. Full 2x2 Gauss integration.
Vectorised over elements: coordinates ``(n_el, 4, 2)`` -> matrices ``(n_el, 8, 8)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.errors import InvalidModelError

_G = 1.0 / np.sqrt(3.0)
GAUSS_2X2 = np.array([[-_G, -_G], [_G, -_G], [_G, _G], [-_G, _G]])  # weights all 1
_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def shape(xi: float, eta: float) -> NDArray[np.float64]:
    """Bilinear shape functions N1..N4 at (xi, eta), shape (4,)."""
    return 0.25 * (1.0 + _CORNERS[:, 0] * xi) * (1.0 + _CORNERS[:, 1] * eta)


def shape_derivatives(xi: float, eta: float) -> NDArray[np.float64]:
    """dN/d(xi, eta), shape (2, 4)."""
    return 0.25 * np.stack([_CORNERS[:, 0] * (1.0 + _CORNERS[:, 1] * eta),
                            _CORNERS[:, 1] * (1.0 + _CORNERS[:, 0] * xi)])


def _b_and_det(coords: NDArray[np.float64], xi: float, eta: float
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Strain-displacement B (n_el, 3, 8) and det J (n_el,) at one Gauss point."""
    dN = shape_derivatives(xi, eta)  # (2, 4)
    J = np.einsum("ak,ekb->eab", dN, coords)  # (n_el, 2, 2) d(x,z)/d(xi,eta)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    if np.any(det <= 0.0):
        raise InvalidModelError("quad4 element with non-positive Jacobian (node order or shape)")
    dNdx = np.linalg.solve(J, np.broadcast_to(dN, (coords.shape[0], 2, 4)))  # (n_el, 2, 4)
    B = np.zeros((coords.shape[0], 3, 8))
    B[:, 0, 0::2] = dNdx[:, 0]
    B[:, 1, 1::2] = dNdx[:, 1]
    B[:, 2, 0::2] = dNdx[:, 1]
    B[:, 2, 1::2] = dNdx[:, 0]
    return B, det


def quad4_stiffness(coords: NDArray[np.float64], D_Pa: NDArray[np.float64],
                    thickness_m: ArrayLike) -> NDArray[np.float64]:
    """K_e = t ∫ Bᵀ D B dA, shape (n_el, 8, 8), N/m.

    coords : (n_el, 4, 2) node (x, z), m; D_Pa : (n_el, 3, 3); thickness_m : slice thickness.
    """
    K = np.zeros((coords.shape[0], 8, 8))
    for xi, eta in GAUSS_2X2:
        B, det = _b_and_det(coords, xi, eta)
        K += np.einsum("eia,eij,ejb->eab", B, D_Pa, B) * det[:, None, None]
    return K * np.asarray(thickness_m, dtype=float)


def quad4_mass(coords: NDArray[np.float64], density_kg_m3: ArrayLike,
               thickness_m: ArrayLike) -> NDArray[np.float64]:
    """Consistent mass M_e = t ∫ ρ Nᵀ N dA, shape (n_el, 8, 8), kg."""
    M = np.zeros((coords.shape[0], 8, 8))
    for xi, eta in GAUSS_2X2:
        _, det = _b_and_det(coords, xi, eta)
        N = np.zeros((2, 8))
        N[0, 0::2] = N[1, 1::2] = shape(xi, eta)
        M += (N.T @ N)[None] * det[:, None, None]
    rho = np.broadcast_to(np.asarray(density_kg_m3, dtype=float), (coords.shape[0],))
    return M * (rho * np.asarray(thickness_m, dtype=float))[:, None, None]
