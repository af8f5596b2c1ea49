"""Hertz law and the moving contact forms (Hermite interpolation of the rail under a wheel)."""

from __future__ import annotations

import numpy as np
import pytest
from beam_models import RAIL_EI_NM2, RAIL_MASS_KG_M, beam_on_foundation

from solver.contact import (
    contact_path,
    hertz_compression,
    hertz_constant,
    hertz_force,
    hertz_stiffness,
)
from solver.errors import InvalidModelError


def test_hertz_constant_and_static_compression_match_reference():
    G = hertz_constant(0.43)
    assert G == pytest.approx(5.18e-8, rel=2e-3)  # REFERENCE 3
    dz = hertz_compression(61.7e3, G)
    assert dz == pytest.approx(81e-6, rel=0.01)  # REFERENCE 3: about 81 micrometres
    assert hertz_stiffness(dz, G) == pytest.approx(1.1e9, rel=0.05)  # REFERENCE 3: ~1.1 GN/m
    assert hertz_constant(0.43, "worn") == pytest.approx(3.86 * 0.43**-0.115 * 1e-8)


def test_hertz_law_inverse_derivative_and_loss_of_contact():
    G = hertz_constant(0.43)
    dz = np.array([-1e-4, 0.0, 2e-5, 8e-5])
    P = hertz_force(dz, G)
    assert P[0] == 0.0 and P[1] == 0.0
    np.testing.assert_allclose(hertz_compression(P[2:], G), dz[2:], rtol=1e-12)
    h = 1e-10
    numeric = (hertz_force(dz + h, G) - hertz_force(dz - h, G)) / (2 * h)
    np.testing.assert_allclose(hertz_stiffness(dz, G)[2:], numeric[2:], rtol=1e-6)
    assert hertz_stiffness(dz, G)[0] == 0.0
    with pytest.raises(InvalidModelError):
        hertz_constant(-0.4)


def test_contact_forms_interpolate_a_cubic_rail_exactly_and_move():
    x = np.linspace(0.0, 10.0, 17)
    rail = beam_on_foundation(x, RAIL_EI_NM2, RAIL_MASS_KG_M).rail

    def w(s):
        return 1e-3 * (0.3 + 0.2 * s - 0.05 * s**2 + 0.004 * s**3)

    def dw(s):
        return 1e-3 * (0.2 - 0.1 * s + 0.012 * s**2)

    u = np.zeros(2 * x.size + 2)
    u[rail.dofs[:, 0]], u[rail.dofs[:, 1]] = w(x), dw(x)
    u[-2:] = [5e-3, 6e-3]  # the two wheels
    xw = np.array([[1.1, 7.3], [1.2, 7.4], [9.99, 10.0]])
    irr = np.full(xw.shape, 1e-4)
    path = contact_path(rail, xw, np.array([u.size - 2, u.size - 1]), irr, hertz_constant(0.43))
    for step in range(3):
        np.testing.assert_allclose(path.rail_displacement(step, u), w(xw[step]), rtol=1e-12)
        np.testing.assert_allclose(path.compression(step, u),
                                   u[-2:] - w(xw[step]) - 1e-4, rtol=1e-12)
    assert not np.array_equal(path.dofs[0, 0], path.dofs[2, 0])  # the contact moved on
    with pytest.raises(InvalidModelError):
        contact_path(rail, np.array([[10.5]]), np.array([u.size - 1]), np.zeros((1, 1)), 5e-8)
