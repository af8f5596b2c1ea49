"""Euler-Bernoulli beam: Hermite cubic shape functions, stiffness and consistent mass.

Element DOFs are ``[w1, theta1, w2, theta2]`` with ``w`` positive downward and
``theta = dw/dx`` (so theta is positive when the beam goes down with x).
All functions are vectorised over elements: lengths have shape ``(n_el,)``
and element matrices come back as ``(n_el, 4, 4)`` arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def hermite_shape(xi: ArrayLike, length_m: ArrayLike) -> NDArray[np.float64]:
    """Hermite cubic shape functions at local coordinate ``xi`` in [0, 1].

    Parameters
    ----------
    xi : (...,) local coordinate s / L.
    length_m : (...,) element length L, broadcast against ``xi``.

    Returns
    -------
    (..., 4) values of N1..N4, so that ``w(xi) = N @ [w1, theta1, w2, theta2]``.
    """
    xi = np.asarray(xi, dtype=float)
    L = np.asarray(length_m, dtype=float)
    xi2, xi3 = xi * xi, xi * xi * xi
    return np.stack(
        np.broadcast_arrays(
            1.0 - 3.0 * xi2 + 2.0 * xi3,
            L * (xi - 2.0 * xi2 + xi3),
            3.0 * xi2 - 2.0 * xi3,
            L * (xi3 - xi2),
        ),
        axis=-1,
    )


def hermite_shape_dx(xi: ArrayLike, length_m: ArrayLike) -> NDArray[np.float64]:
    """Derivative dN/dx (1/m for N1, N3; dimensionless for N2, N4), shape (..., 4)."""
    xi = np.asarray(xi, dtype=float)
    L = np.asarray(length_m, dtype=float)
    return np.stack(
        np.broadcast_arrays(
            (-6.0 * xi + 6.0 * xi * xi) / L,
            1.0 - 4.0 * xi + 3.0 * xi * xi,
            (6.0 * xi - 6.0 * xi * xi) / L,
            3.0 * xi * xi - 2.0 * xi,
        ),
        axis=-1,
    )


def hermite_stiffness(length_m: ArrayLike, EI_Nm2: ArrayLike) -> NDArray[np.float64]:
    """Bending stiffness matrices EI/L^3 [...], shape (n_el, 4, 4), N/m and N*m/rad."""
    L = np.atleast_1d(np.asarray(length_m, dtype=float))
    EI = np.broadcast_to(np.asarray(EI_Nm2, dtype=float), L.shape)
    one = np.ones_like(L)
    k = np.array(
        [
            [12 * one, 6 * L, -12 * one, 6 * L],
            [6 * L, 4 * L**2, -6 * L, 2 * L**2],
            [-12 * one, -6 * L, 12 * one, -6 * L],
            [6 * L, 2 * L**2, -6 * L, 4 * L**2],
        ]
    )  # (4, 4, n_el)
    return np.moveaxis(k, -1, 0) * (EI / L**3)[:, None, None]


def hermite_mass(length_m: ArrayLike, mass_kg_m: ArrayLike) -> NDArray[np.float64]:
    """Consistent mass matrices m L / 420 [...], shape (n_el, 4, 4), kg and kg*m^2."""
    L = np.atleast_1d(np.asarray(length_m, dtype=float))
    m = np.broadcast_to(np.asarray(mass_kg_m, dtype=float), L.shape)
    one = np.ones_like(L)
    me = np.array(
        [
            [156 * one, 22 * L, 54 * one, -13 * L],
            [22 * L, 4 * L**2, 13 * L, -3 * L**2],
            [54 * one, 13 * L, 156 * one, -22 * L],
            [-13 * L, -3 * L**2, -22 * L, 4 * L**2],
        ]
    )
    return np.moveaxis(me, -1, 0) * (m * L / 420.0)[:, None, None]


def hermite_load(length_m: ArrayLike, q_N_m: ArrayLike) -> NDArray[np.float64]:
    """Consistent nodal loads of a uniform line load q (N/m, downward), shape (n_el, 4)."""
    L = np.atleast_1d(np.asarray(length_m, dtype=float))
    q = np.broadcast_to(np.asarray(q_N_m, dtype=float), L.shape)
    return np.stack([q * L / 2, q * L**2 / 12, q * L / 2, -q * L**2 / 12], axis=-1)
