"""Spring-dashpot "pieces": discrete springs and consistently integrated layers.

Every spring of the model is a *piece* (docs/model.md): a sparse row ``g``
over the global DOFs giving its compression ``g·u`` (upper side minus lower
side, downward positive), a stiffness ``k`` and a dashpot ``c``. The spring
matrices are ``K = Gᵀ diag(k) G`` and ``C = Gᵀ diag(c) G``.

A distributed layer between two non-matching meshes (seed §2.2.1) is cut at
the union of both sides' nodes; each sub-interval gets Gauss-Legendre points
at which each side uses its own shape functions (Hermite for beams, linear
along a soil edge) at the same physical ``x``, so that
``Σ_g w_g k N_ab(x_g)ᵀ N_ab(x_g) = k ∫ N_abᵀ N_ab dx`` (exact to polynomial
degree ``2 n_gauss - 1``). Each Gauss point is one piece.

A *side* is any object with ``rows(x) -> (dofs (n, m), weights (n, m))`` and
``segments() -> (n_seg, 2)`` (:class:`solver.line.BeamMesh`,
:class:`solver.line.SoilMesh`); ``None`` is the fixed ground.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.errors import InvalidModelError

# "fastener": the whole fastener (solver.fastener_law "linear") or its rail pad, compression
# only ("clamped"), beside its clips ("fastener_clip")
KIND_NAMES = ("fastener", "ca_mortar", "plate_girder", "plate_soil", "plate_bed", "bearing",
              "boundary", "abutment_wall", "fastener_clip")
N_GAUSS = 4  # exact for the Hermite x Hermite integrand of beam-on-beam layers up to degree 7


class Side(Protocol):
    def rows(self, x_m: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]: ...

    def segments(self) -> NDArray[np.float64]: ...

    @property
    def node_x_m(self) -> NDArray[np.float64]: ...


@dataclass(frozen=True, slots=True)
class PieceRows:
    """A group of pieces before assembly: rows as (n, m) DOFs and weights (m padded)."""

    dofs: NDArray[np.int64]
    weights: NDArray[np.float64]
    k_N_m: NDArray[np.float64]
    c_Ns_m: NDArray[np.float64]
    x_m: NDArray[np.float64]
    kind: str
    compression_only: bool
    pier: int = 0
    length_m: NDArray[np.float64] | None = None  # (n,) Gauss weights of a layer; None: discrete


@dataclass(frozen=True, slots=True)
class Pieces:
    """All springs of a model.

    G : (n, n_dof) compression rows; k_N_m, c_Ns_m, x_m : (n,);
    kind : (n,) index into ``KIND_NAMES``; compression_only : (n,) bool;
    pier : (n,) pier number 1..N+1 of a bearing, 0 for other pieces;
    length_m : (n,) length a layer piece stands for (its Gauss weight), 0 for discrete springs.
    """

    G: sp.csr_array
    k_N_m: NDArray[np.float64]
    c_Ns_m: NDArray[np.float64]
    x_m: NDArray[np.float64]
    kind: NDArray[np.int64]
    compression_only: NDArray[np.bool_]
    pier: NDArray[np.int64]
    length_m: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = self.G.shape[0]
        for name in ("k_N_m", "c_Ns_m", "x_m", "kind", "compression_only", "pier", "length_m"):
            if getattr(self, name).shape != (n,):
                raise InvalidModelError(f"pieces.{name} must have shape ({n},)")
        if np.any(self.k_N_m < 0) or np.any(self.c_Ns_m < 0):
            raise InvalidModelError("spring stiffness and damping must be non-negative")

    @property
    def n(self) -> int:
        return int(self.G.shape[0])

    def of_kind(self, *names: str) -> NDArray[np.bool_]:
        """(n,) mask of pieces of the named kinds."""
        return np.isin(self.kind, [KIND_NAMES.index(name) for name in names])

    def matrices(self, active: NDArray[np.bool_] | None = None
                 ) -> tuple[sp.csr_array, sp.csr_array]:
        """K and C of the active pieces, (n_dof, n_dof) each."""
        on = np.ones(self.n) if active is None else np.asarray(active, dtype=float)
        Gt = self.G.T.tocsr()
        K = Gt @ sp.diags_array(self.k_N_m * on) @ self.G
        C = Gt @ sp.diags_array(self.c_Ns_m * on) @ self.G
        return sp.csr_array(K), sp.csr_array(C)

    def forces_N(self, u: NDArray[np.float64], gap_m: NDArray[np.float64] | None = None,
                 active: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
        """Piece forces k (g·u - gap), compression positive, zero where inactive, (n,)."""
        e = self.G @ u - (0.0 if gap_m is None else gap_m)
        f = self.k_N_m * e
        return f if active is None else np.where(active, f, 0.0)


def assemble_pieces(groups: list[PieceRows], n_dof: int) -> Pieces:
    """Stack piece groups into one :class:`Pieces` with a CSR ``G``."""
    groups = [g for g in groups if g.k_N_m.size]
    counts = [g.k_N_m.size for g in groups]
    row = np.concatenate([np.repeat(np.arange(c), g.dofs.shape[1]) + o for g, c, o in
                          zip(groups, counts, np.cumsum([0] + counts[:-1]), strict=True)])
    col = np.concatenate([g.dofs.ravel() for g in groups])
    val = np.concatenate([g.weights.ravel() for g in groups])
    if col.size and (col.min() < 0 or col.max() >= n_dof):
        raise InvalidModelError("piece DOF outside the model")
    G = sp.csr_array(sp.coo_array((val, (row, col)), shape=(sum(counts), n_dof)))
    G.sum_duplicates()
    def per_piece(values: list) -> NDArray:
        return np.concatenate([np.full(c, v) for v, c in zip(values, counts, strict=True)])

    def joined(name: str) -> NDArray:
        return np.concatenate([getattr(g, name) for g in groups])

    lengths = np.concatenate([np.zeros(c) if g.length_m is None else g.length_m
                              for g, c in zip(groups, counts, strict=True)])
    return Pieces(G, joined("k_N_m"), joined("c_Ns_m"), joined("x_m"),
                  per_piece([KIND_NAMES.index(g.kind) for g in groups]),
                  per_piece([g.compression_only for g in groups]),
                  per_piece([g.pier for g in groups]), lengths)


def relative_rows(upper: Side | None, lower: Side | None, x_m: NDArray[np.float64]
                  ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Rows of ``w_upper(x) - w_lower(x)`` at each x: DOFs and weights, (n, m_u + m_l)."""
    parts = []
    for side, sign in ((upper, 1.0), (lower, -1.0)):
        if side is not None:
            dofs, w = side.rows(x_m)
            parts.append((dofs, sign * w))
    if not parts:
        raise InvalidModelError("a spring needs at least one side")
    return (np.concatenate([p[0] for p in parts], axis=1),
            np.concatenate([p[1] for p in parts], axis=1))


def point_springs(upper: Side | None, lower: Side | None, x_m: NDArray[np.float64],
                  k_N_m: float, c_Ns_m: float, kind: str, compression_only: bool = False,
                  pier: int = 0) -> PieceRows:
    """Discrete springs at positions x between two sides (fasteners, bearings)."""
    x = np.atleast_1d(np.asarray(x_m, dtype=float))
    dofs, w = relative_rows(upper, lower, x)
    return PieceRows(dofs, w, np.full(x.size, k_N_m), np.full(x.size, c_Ns_m), x, kind,
                     compression_only, pier)


def intersect_intervals(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pairwise overlaps of two interval sets (n, 2) and (m, 2), non-empty ones, sorted."""
    lo = np.maximum(a[:, None, 0], b[None, :, 0]).ravel()
    hi = np.minimum(a[:, None, 1], b[None, :, 1]).ravel()
    keep = hi > lo + 1e-9
    out = np.stack([lo[keep], hi[keep]], axis=1)
    return out[np.argsort(out[:, 0])]


def layer_points(breaks: NDArray[np.float64], n_gauss: int = N_GAUSS
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Legendre points and weights (m) on every interval between sorted breaks."""
    t, w = np.polynomial.legendre.leggauss(n_gauss)
    a, h = breaks[:-1, None], np.diff(breaks)[:, None]
    return (a + 0.5 * h * (t + 1.0)).ravel(), (0.5 * h * w).ravel()


def _nodes(side: Side | None) -> NDArray[np.float64]:
    return np.zeros(0) if side is None else np.asarray(side.node_x_m, dtype=float)


def distributed_layer(upper: Side, lower: Side | None, k_N_m2: float, c_Ns_m2: float,
                      kind: str, compression_only: bool,
                      window_m: NDArray[np.float64] | None = None,
                      n_gauss: int = N_GAUSS) -> PieceRows:
    """Consistently integrated spring-dashpot layer (per metre k, c) between two sides.

    The layer exists where both sides (and ``window_m``, (n_w, 2) intervals) overlap.
    """
    spans = upper.segments()
    if lower is not None:
        spans = intersect_intervals(spans, lower.segments())
    if window_m is not None:
        spans = intersect_intervals(spans, np.atleast_2d(window_m))
    nodes = np.concatenate([_nodes(upper), _nodes(lower)])
    xs, ws = [], []
    for a, b in spans:
        inner = nodes[(nodes > a + 1e-9) & (nodes < b - 1e-9)]
        x, w = layer_points(np.unique(np.concatenate([[a, b], inner])), n_gauss)
        xs.append(x)
        ws.append(w)
    x = np.concatenate(xs) if xs else np.zeros(0)
    w = np.concatenate(ws) if ws else np.zeros(0)
    if x.size == 0:
        return PieceRows(np.zeros((0, 1), np.int64), np.zeros((0, 1)), w, w, x, kind,
                         compression_only, length_m=w)
    dofs, weights = relative_rows(upper, lower, x)
    return PieceRows(dofs, weights, k_N_m2 * w, c_Ns_m2 * w, x, kind, compression_only,
                     length_m=w)


def nodal_springs(dofs: NDArray[np.int64], k_N_m: NDArray[np.float64], c_Ns_m: NDArray[np.float64],
                  x_m: NDArray[np.float64], kind: str) -> PieceRows:
    """Springs from single DOFs to the ground (boundary springs), (n,) each."""
    dofs = np.asarray(dofs, dtype=np.int64)
    return PieceRows(dofs[:, None], np.ones((dofs.size, 1)), np.asarray(k_N_m, float),
                     np.asarray(c_Ns_m, float), np.asarray(x_m, float), kind, False)
