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
import scipy.sparse as sp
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


# Assumption: a separated interlayer piece takes part in a step's contact solve while it lies
# within 10 m of the train (ahead of the leading wheel, behind the last), while it was closed
# at the last level (its dashpot may hold it in the step, whatever its compression), or while
# it could close within GAP_LOOKAHEAD_STEPS steps at its present rate (predicted compression
# plus that many steps' change, plus GAP_FLOOR_M, above zero: a girder bending under the
# train closes pieces a span away). Any other piece counts as open; the run checks that
# (counters["gap_outside_max_m"], the largest compression a piece outside the live set
# reached after a step: zero means the windowed solution is the full one).
GAP_WINDOW_M = 10.0
GAP_LOOKAHEAD_STEPS = 8.0
GAP_FLOOR_M = 1e-9


@dataclass(frozen=True, slots=True)
class GapContacts:
    """Interlayer pieces separated in the static mapping, as compression-only gap contacts,
    and the rail pads that may lift off (solver.fastener_law "clamped").

    Piece j's compression is ``e_j = coeff_j . u[dofs_j] - opening_j`` (the same row g as
    in the mapping, about the settled state, where it is open by ``opening_j``); it
    carries ``P_j = k_j max(e_j, 0)`` in the step it closes and ``max(k_j e_j + c_j de_j/dt,
    0)`` while it stays closed: the piece's own spring and dashpot, never tensile
    (docs/model.md, "A closed gap's dashpot"); it applies ``-coeff_j P_j`` at its DOFs, as a
    wheel contact does. Sorted by position.

    A pad that may lift off (``k``, ``c`` negative: the pad's, taken off the fastener) has
    the fastener's elongation as its row and the pad's settled compression as its opening,
    so ``e > 0`` is a lift-off; it carries the change from the linear pad to the pad in
    compression only, ``max(P_lin, 0) - P_lin`` with ``P_lin = -(|k| e + |c| de/dt)``:
    ``-max(|k| e + |c| de/dt, 0)`` while it was seated at the last level, and ``-(|k| max(e,
    0) + |c| de/dt)`` while it was lifted there (reseating, the pad's spring alone, as a
    closing gap's; docs/model.md "The fasteners' clamping limit").

    dofs, coeff : (q, w) global DOFs and weights of each row (padded with weight 0).
    k_N_m, x_m, opening_m : (q,) stiffness, position and opening (m) of each piece.
    piece : (q,) index of each piece among the model's pieces.
    window_m : live window around the train (see GAP_WINDOW_M).
    c_Ns_m : (q,) dashpot of each piece, N*s/m (None: undamped).
    """

    dofs: NDArray[np.int64]
    coeff: NDArray[np.float64]
    k_N_m: NDArray[np.float64]
    x_m: NDArray[np.float64]
    opening_m: NDArray[np.float64]
    piece: NDArray[np.int64]
    window_m: float = GAP_WINDOW_M
    c_Ns_m: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        q = self.k_N_m.size
        if self.dofs.shape != self.coeff.shape or self.dofs.shape[0] != q:
            raise InvalidModelError("gap dofs/coeff must have shape (q, w)")
        for name in ("x_m", "opening_m", "piece"):
            if getattr(self, name).shape != (q,):
                raise InvalidModelError(f"gap {name} must have shape ({q},)")
        if np.any(np.diff(self.x_m) < 0):
            raise InvalidModelError("gap contacts must be sorted by position")
        if np.any(self.opening_m < 0) or np.any(self.k_N_m == 0) \
                or not np.all(np.isfinite(self.k_N_m)):
            raise InvalidModelError("gap openings must be >= 0 and stiffnesses finite, not 0")
        if self.c_Ns_m is not None and (self.c_Ns_m.shape != (q,)
                                        or np.any(self.c_Ns_m * self.k_N_m < 0)
                                        or not np.all(np.isfinite(self.c_Ns_m))):
            raise InvalidModelError(f"gap dashpots must have shape ({q},), finite and of "
                                    "their spring's sign")

    @property
    def n(self) -> int:
        return int(self.k_N_m.size)

    @property
    def damping(self) -> NDArray[np.float64]:
        """(q,) dashpot of each piece, N*s/m (zeros when undamped)."""
        return np.zeros(self.n) if self.c_Ns_m is None else self.c_Ns_m

    def same_geometry(self, other: GapContacts) -> bool:
        """The same pieces (rows, stiffness, dashpot, window), whatever their openings."""
        return (np.array_equal(self.dofs, other.dofs) and np.array_equal(self.coeff, other.coeff)
                and np.array_equal(self.k_N_m, other.k_N_m)
                and np.array_equal(self.damping, other.damping) and self.window_m == other.window_m)

    def compression(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """(q,) compression e = g . u - opening, m (u: (n,) global state)."""
        return np.einsum("ij,ij->i", self.coeff, u[self.dofs]) - self.opening_m

    def rate(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """(q,) compression rate de/dt = g . v, m/s (the openings are fixed)."""
        return np.einsum("ij,ij->i", self.coeff, v[self.dofs])

    def force(self, e_m: NDArray[np.float64], rate_m_s: NDArray[np.float64] | None = None,
              before_m: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Contact force, N: ``k max(e, 0)`` at rest (``rate_m_s`` None). With the rate, a gap
        (``k > 0``, never tensile): ``k max(e, 0)`` in the step it closes, ``max(k e + c
        de/dt, 0)`` closed at the last level too (``before_m``, its compression there > 0;
        None: where ``e > 0``); a lifting pad (``k < 0``): ``k max(e + (c/k) de/dt, 0)``
        seated at the last level, ``k max(e, 0) + c de/dt`` lifted there (class doc)."""
        spring = self.k_N_m * np.maximum(e_m, 0.0)
        if rate_m_s is None or self.c_Ns_m is None:
            return spring
        held = (e_m if before_m is None else before_m) > 0.0
        lift = self.k_N_m < 0.0
        voigt = self.k_N_m * np.maximum(e_m + self.c_Ns_m / self.k_N_m * rate_m_s, 0.0)
        return np.where(held != lift, voigt, spring + np.where(lift, self.c_Ns_m * rate_m_s, 0.0))

    def step_law(self, a1: float, opening_m: NDArray[np.float64], before_m: NDArray[np.float64],
                 g_w2: NDArray[np.float64]) -> StepLaw:
        """:func:`gap_step_law` of every piece."""
        return gap_step_law(self.k_N_m, self.damping, a1, opening_m, before_m, g_w2)

    @staticmethod
    def law(e_m: NDArray[np.float64], step: StepLaw) -> tuple[NDArray[np.float64],
                                                              NDArray[np.float64]]:
        """Force and its slope at compressions ``e`` under a step's law (:class:`StepLaw`)."""
        f = step.slope_N_m * e_m + step.offset_N
        on = f * step.slope_N_m > 0.0
        return (np.where(on, f, 0.0) + step.lin_slope_N_m * e_m + step.lin_offset_N,
                np.where(on, step.slope_N_m, 0.0) + step.lin_slope_N_m)

    def live(self, wheel_x_m: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(n_t,) first and one-past-last live piece at each level of wheels at (n_t, m)."""
        lo = np.searchsorted(self.x_m, wheel_x_m.min(axis=1) - self.window_m, side="left")
        hi = np.searchsorted(self.x_m, wheel_x_m.max(axis=1) + self.window_m, side="right")
        return lo.astype(np.int64), hi.astype(np.int64)


@dataclass(frozen=True, slots=True)
class StepLaw:
    """A piece's force in a Newmark step as a function of its compression e: ``max(slope e +
    offset, 0)`` (``min(.., 0)`` for a negative slope) plus ``lin_slope e + lin_offset``."""

    slope_N_m: NDArray[np.float64]
    offset_N: NDArray[np.float64]
    lin_slope_N_m: NDArray[np.float64]
    lin_offset_N: NDArray[np.float64]


def gap_step_law(k_N_m: NDArray[np.float64], c_Ns_m: NDArray[np.float64], a1: float,
                 opening_m: NDArray[np.float64], before_m: NDArray[np.float64],
                 g_w2: NDArray[np.float64]) -> StepLaw:
    """Each piece's force law in a Newmark step (arrays broadcast over leading run axes),
    with the new level's rate ``de/dt = a1 (e + o) - g w2`` (``g_w2``: its row times
    Newmark's ``a1 u + a4 v + a5 a`` of the last level).

    A gap closed at the last level (``before_m`` > 0) carries spring and dashpot, ``max(k e
    + c de/dt, 0)``; one that was open, its spring alone: a dashpot's force ``c de/dt`` at
    zero compression would make the force jump where the gap closes, and a step's Newton
    has no solution across a jump (docs/model.md). A lifting pad (``k < 0``) the other way
    round: seated at the last level (``before_m`` <= 0), ``k max(e + (c/k) de/dt, 0)``;
    lifted there, ``k max(e, 0) + c de/dt`` (its dashpot linear, its spring cut where it
    reseats: the pad's spring alone in the step it reseats).
    """
    lift = k_N_m < 0.0
    held = before_m > 0.0
    inside = np.where(held != lift, c_Ns_m, 0.0)  # the dashpot inside the max
    outside = np.where(held & lift, c_Ns_m, 0.0)  # a lifted pad's, beside it
    rate_offset = a1 * opening_m - g_w2
    return StepLaw(k_N_m + a1 * inside, inside * rate_offset, a1 * outside, outside * rate_offset)


def gap_contacts(G: sp.sparray, k_N_m: NDArray[np.float64], x_m: NDArray[np.float64],
                 separated: NDArray[np.bool_], opening_m: NDArray[np.float64],
                 window_m: float = GAP_WINDOW_M, c_Ns_m: NDArray[np.float64] | None = None
                 ) -> GapContacts | None:
    """The separated pieces (mask over the model's pieces) as gap contacts; None if none.

    G : (n_pieces, n) the pieces' compression rows; k_N_m, x_m, opening_m, c_Ns_m :
    (n_pieces,) (c_Ns_m: the pieces' dashpots, None for undamped gaps).
    """
    idx = np.flatnonzero(separated)
    if not idx.size:
        return None
    idx = idx[np.argsort(x_m[idx], kind="stable")]
    rows = sp.csr_array(G)[idx]
    rows.sort_indices()
    counts = np.diff(rows.indptr)
    w = int(counts.max())
    dofs = np.zeros((idx.size, w), dtype=np.int64)
    coeff = np.zeros((idx.size, w))
    pos = np.arange(rows.indices.size) - np.repeat(rows.indptr[:-1], counts)
    which = np.repeat(np.arange(idx.size), counts)
    dofs[which, pos] = rows.indices
    coeff[which, pos] = rows.data
    return GapContacts(dofs, coeff, np.asarray(k_N_m, float)[idx], np.asarray(x_m, float)[idx],
                       np.asarray(opening_m, float)[idx], idx, float(window_m),
                       None if c_Ns_m is None else np.asarray(c_Ns_m, float)[idx])
