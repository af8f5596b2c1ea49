"""Line description -> geometry, track layout and meshes.

Coordinates (docs/model.md): ``x = 0`` at pier 1, pier ``k`` at
``(k-1) L_span``, the abutment (pier N+1) at ``x_A = N L_span``, the
transition zone ``x_A .. x_A + L_t``, the subgrade to ``x_A + L_sub``; the
track runs on over ``extension_m`` beyond both ends. Depth ``z`` is positive
downward from the soil surface, like displacements.

Track layout (all choices stated in docs/model.md): girders end ``gap/2``
either side of a pier; slabs of about ``slab_length_m`` fill each girder
and each off-bridge stretch with free joints; each slab carries fasteners at
about ``fastener_spacing_m``, centred on it; base plates group 1 slab on the
bridge and 4 off it (seed App. I), sharing the slabs' joints.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from solver.elements.beam import hermite_shape, hermite_shape_dx
from solver.errors import InvalidModelError
from solver.materials import (
    SOIL_LAYERS,
    TRANSITION_FILL,
    WEDGE_TOP_DEPTH_M,
    SoilLayer,
    TrackParameters,
)
from solver.scenario import LineSpec

_TOL = 1e-9


@dataclass(frozen=True, slots=True)
class LineGeometry:
    """Where the structures are, m.

    pier_x_m : (N+1,) pier positions, the last is the abutment.
    girder_x_m : (N, 2) girder ends; bearing_x_m : (N, 2) its bearings (inset from the ends).
    """

    pier_x_m: NDArray[np.float64]
    girder_x_m: NDArray[np.float64]
    bearing_x_m: NDArray[np.float64]
    transition_length_m: float
    subgrade_end_x_m: float
    extension_m: tuple[float, float]
    direction: str

    @property
    def n_spans(self) -> int:
        return int(self.pier_x_m.size - 1)

    @property
    def abutment_x_m(self) -> float:
        return float(self.pier_x_m[-1])

    @property
    def transition_end_x_m(self) -> float:
        return self.abutment_x_m + self.transition_length_m

    @property
    def x_min_m(self) -> float:
        """Start of the track (bridge-side extension end)."""
        return -self.extension_m[0]

    @property
    def x_max_m(self) -> float:
        """End of the track (subgrade-side extension end)."""
        return self.subgrade_end_x_m + self.extension_m[1]


def line_geometry(line: LineSpec, track: TrackParameters,
                  extension_m: tuple[float, float] = (30.0, 30.0)) -> LineGeometry:
    """Check the line description and place piers, girders and the subgrade."""
    n, L = line.bridge.spans, line.bridge.span_length_m
    if not isinstance(n, int) or n < 1:
        raise InvalidModelError("line.bridge.spans: at least one span", field="line.bridge.spans")
    _positive(L, "line.bridge.span_length_m")
    _positive(line.subgrade_length_m, "line.subgrade_length_m")
    if not 0.0 <= line.transition.length_m <= line.subgrade_length_m:
        raise InvalidModelError("line.transition.length_m: must lie in 0 .. subgrade_length_m",
                                field="line.transition.length_m")
    if min(extension_m) < 5.0 * track.fastener_spacing_m:
        raise InvalidModelError("extension_m: too short to carry the track", field="extension_m")
    if track.girder_gap_m >= 0.5 * L:
        raise InvalidModelError("line.track.girder_gap_m: gap exceeds half a span",
                                field="line.track.girder_gap_m")
    if track.bearing_inset_m >= 0.25 * (L - track.girder_gap_m):
        raise InvalidModelError("line.track.bearing_inset_m: exceeds a quarter of the girder",
                                field="line.track.bearing_inset_m")
    piers = np.arange(n + 1, dtype=float) * L
    half_gap = 0.5 * track.girder_gap_m
    girders = np.stack([piers[:-1] + half_gap, piers[1:] - half_gap], axis=1)
    bearings = girders + np.array([track.bearing_inset_m, -track.bearing_inset_m])
    return LineGeometry(piers, girders, bearings, float(line.transition.length_m),
                        float(piers[-1] + line.subgrade_length_m),
                        (float(extension_m[0]), float(extension_m[1])), line.direction)


def _positive(value: float, name: str) -> None:
    if not value > 0.0:
        raise InvalidModelError(f"{name}: must be positive", field=name)


@dataclass(frozen=True, slots=True)
class TrackLayout:
    """Slabs, base plates and fasteners along the line.

    slab_x_m : (n_slab, 2) slab ends; plate_x_m : (n_plate, 2) base-plate ends.
    plate_region : (n_plate,) 0 bridge-side extension, 1 on a girder, 2 subgrade side.
    fastener_x_m : (n_f,) fastener positions, increasing.
    """

    slab_x_m: NDArray[np.float64]
    plate_x_m: NDArray[np.float64]
    plate_region: NDArray[np.int64]
    fastener_x_m: NDArray[np.float64]


def track_layout(geometry: LineGeometry, track: TrackParameters) -> TrackLayout:
    """Lay slabs (free joints), base plates and fasteners over every track stretch.

    Off the bridge, slabs are laid from the structure's end outward, so the track
    may run up to one slab beyond ``x_min_m`` / ``x_max_m``.
    """
    stretches = [((geometry.x_min_m, -0.5 * track.girder_gap_m), 0)]
    stretches += [((float(a), float(b)), 1) for a, b in geometry.girder_x_m]
    stretches += [((geometry.abutment_x_m + 0.5 * track.girder_gap_m, geometry.x_max_m), 2)]
    slabs, plates, regions = [], [], []
    pitch = track.slab_length_m + track.slab_joint_gap_m
    for (a, b), region in stretches:
        if region != 1:  # off the bridge: whole slabs counted from the structure's end
            n = np.ceil((b - a) / pitch - 1e-9)
            a, b = (b - n * pitch, b) if region == 0 else (a, a + n * pitch)
        s = _slabs_on(a, b, track)
        per_plate = int(round(track.slabs_per_base_plate_bridge if region == 1
                              else track.slabs_per_base_plate_subgrade))
        for i in range(0, len(s), max(per_plate, 1)):
            group = s[i:i + max(per_plate, 1)]
            plates.append((group[0][0], group[-1][1]))
            regions.append(region)
        slabs += s
    slab_x = np.array(slabs)
    return TrackLayout(slab_x, np.array(plates), np.array(regions, dtype=np.int64),
                       np.concatenate([_fasteners_on(s0, s1, track) for s0, s1 in slab_x]))


def _slabs_on(a: float, b: float, track: TrackParameters) -> list[tuple[float, float]]:
    n = max(1, int(round((b - a) / (track.slab_length_m + track.slab_joint_gap_m))))
    pitch = (b - a) / n
    g = min(track.slab_joint_gap_m, 0.5 * pitch)
    return [(a + j * pitch + 0.5 * g, a + (j + 1) * pitch - 0.5 * g) for j in range(n)]


def _fasteners_on(s0: float, s1: float, track: TrackParameters) -> NDArray[np.float64]:
    n = max(1, int(round((s1 - s0) / track.fastener_spacing_m)))
    return s0 + (np.arange(n) + 0.5) * (s1 - s0) / n


@dataclass(frozen=True, slots=True)
class BeamMesh:
    """Euler-Bernoulli beams (one or more separate segments) on global DOFs.

    x_m : (n_nodes,) node positions, non-decreasing (segments may touch).
    elements : (n_el, 2) node indices of each element, sorted by position.
    dofs : (n_nodes, 2) global (w, theta) DOFs.
    EI_Nm2, mass_kg_m : (n_el,) bending stiffness and mass per length.
    """

    x_m: NDArray[np.float64]
    elements: NDArray[np.int64]
    dofs: NDArray[np.int64]
    EI_Nm2: NDArray[np.float64]
    mass_kg_m: NDArray[np.float64]

    @property
    def node_x_m(self) -> NDArray[np.float64]:
        return self.x_m

    @property
    def lengths_m(self) -> NDArray[np.float64]:
        return self.x_m[self.elements[:, 1]] - self.x_m[self.elements[:, 0]]

    @property
    def element_dofs(self) -> NDArray[np.int64]:
        """(n_el, 4) global DOFs [w1, theta1, w2, theta2]."""
        return np.concatenate([self.dofs[self.elements[:, 0]], self.dofs[self.elements[:, 1]]], 1)

    def segments(self) -> NDArray[np.float64]:
        """(n_seg, 2) x-extent of each connected segment."""
        e = self.elements
        breaks = np.flatnonzero(e[1:, 0] != e[:-1, 1])
        starts = np.concatenate([[0], breaks + 1])
        ends = np.concatenate([breaks, [e.shape[0] - 1]])
        return np.stack([self.x_m[e[starts, 0]], self.x_m[e[ends, 1]]], axis=1)

    def locate(self, x_m: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Element (-1 where no element covers x) and local xi of each point, shape (n,)."""
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        xa, xb = self.x_m[self.elements[:, 0]], self.x_m[self.elements[:, 1]]
        el = np.clip(np.searchsorted(xa, x + _TOL, side="right") - 1, 0, xa.size - 1)
        inside = (x >= xa[el] - _TOL) & (x <= xb[el] + _TOL)
        xi = np.clip((x - xa[el]) / (xb[el] - xa[el]), 0.0, 1.0)
        return np.where(inside, el, -1), xi

    def rows(self, x_m: NDArray[np.float64], derivative: bool = False
             ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Global DOFs (n, 4) and Hermite weights (n, 4) giving w (or dw/dx) at x."""
        el, xi = self.locate(x_m)
        if np.any(el < 0):
            raise InvalidModelError("point outside the beam mesh")
        L = self.lengths_m[el]
        weights = hermite_shape_dx(xi, L) if derivative else hermite_shape(xi, L)
        return self.element_dofs[el], weights

    def values(self, u: NDArray[np.float64], x_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """w at x for displacement vector u; NaN where no element covers x, shape (n,)."""
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        el, _ = self.locate(x)
        out = np.full(x.shape, np.nan)
        if np.any(el >= 0):
            dofs, w = self.rows(x[el >= 0])
            out[el >= 0] = np.sum(w * u[dofs], axis=-1)
        return out


def beam_mesh(segments: list[NDArray[np.float64]], EI_Nm2: NDArray[np.float64],
              mass_kg_m: NDArray[np.float64], first_dof: int) -> BeamMesh:
    """Beam mesh of separate segments, each given by its increasing node positions.

    EI_Nm2, mass_kg_m : (n_seg,) properties per segment.
    """
    sizes = np.array([s.size for s in segments])
    if np.any(sizes < 2) or any(np.any(np.diff(s) <= 0) for s in segments):
        raise InvalidModelError("beam segments need at least two increasing nodes")
    x = np.concatenate(segments)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    elements = np.concatenate([np.stack([np.arange(o, o + s - 1), np.arange(o + 1, o + s)], 1)
                               for o, s in zip(offsets[:-1], sizes, strict=True)])
    seg_of_el = np.repeat(np.arange(sizes.size), sizes - 1)
    dofs = first_dof + np.arange(2 * x.size).reshape(-1, 2)
    return BeamMesh(x, elements.astype(np.int64), dofs.astype(np.int64),
                    np.asarray(EI_Nm2, float)[seg_of_el], np.asarray(mass_kg_m, float)[seg_of_el])


def subdivide(a: float, b: float, max_length_m: float, even: bool = False) -> NDArray[np.float64]:
    """Nodes a..b in equal elements no longer than ``max_length_m`` (an even count if asked)."""
    n = max(1, int(np.ceil((b - a) / max_length_m - 1e-9)))
    if even:
        n += n % 2
    return np.linspace(a, b, n + 1)


def refine(nodes: NDArray[np.float64], per_interval: int) -> NDArray[np.float64]:
    """Split every interval of ``nodes`` into ``per_interval`` equal parts."""
    t = np.arange(per_interval) / per_interval
    inner = (nodes[:-1, None] + np.diff(nodes)[:, None] * t[None, :]).ravel()
    return np.concatenate([inner, nodes[-1:]])


@dataclass(frozen=True, slots=True)
class SoilMesh:
    """Structured plane-strain quad4 mesh of the subgrade behind the abutment.

    x_nodes_m : (nx+1,) column positions; z_nodes_m : (nz+1,) depths (0 at the surface).
    material : (nz, nx) index into ``materials`` per element (row 0 at the top).
    Node (row j, column i) has id ``j (nx+1) + i`` and DOFs ``first_dof + 2 id + (0: u_x, 1: u_z)``.
    """

    x_nodes_m: NDArray[np.float64]
    z_nodes_m: NDArray[np.float64]
    material: NDArray[np.int64]
    materials: tuple[SoilLayer, ...]
    thickness_m: float
    first_dof: int

    @property
    def shape(self) -> tuple[int, int]:
        """(nz, nx) elements."""
        return self.material.shape

    @property
    def n_dof(self) -> int:
        return 2 * self.x_nodes_m.size * self.z_nodes_m.size

    @property
    def node_x_m(self) -> NDArray[np.float64]:
        """Surface node positions (the soil edge a layer couples to)."""
        return self.x_nodes_m

    def node_id(self, row: NDArray[np.int64], col: NDArray[np.int64]) -> NDArray[np.int64]:
        return np.asarray(row) * self.x_nodes_m.size + np.asarray(col)

    def element_nodes(self) -> NDArray[np.int64]:
        """(n_el, 4) node ids, counter-clockwise in the (x, z) plane."""
        nz, nx = self.shape
        j, i = np.meshgrid(np.arange(nz), np.arange(nx), indexing="ij")
        j, i = j.ravel(), i.ravel()
        return np.stack([self.node_id(j, i), self.node_id(j, i + 1),
                         self.node_id(j + 1, i + 1), self.node_id(j + 1, i)], axis=1)

    def element_coords(self) -> NDArray[np.float64]:
        """(n_el, 4, 2) node (x, z) of each element."""
        X, Z = np.meshgrid(self.x_nodes_m, self.z_nodes_m)
        xz = np.stack([X.ravel(), Z.ravel()], axis=1)
        return xz[self.element_nodes()]

    def element_dofs(self) -> NDArray[np.int64]:
        """(n_el, 8) global DOFs [ux1, uz1, ..., ux4, uz4]."""
        nodes = self.element_nodes()
        return (self.first_dof + 2 * nodes[:, :, None] + np.arange(2)).reshape(-1, 8)

    @property
    def surface_dofs(self) -> NDArray[np.int64]:
        """(nx+1,) vertical DOFs of the surface nodes."""
        return self.first_dof + 2 * np.arange(self.x_nodes_m.size) + 1

    def segments(self) -> NDArray[np.float64]:
        return np.array([[self.x_nodes_m[0], self.x_nodes_m[-1]]])

    def rows(self, x_m: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Surface DOFs (n, 2) and linear weights (n, 2) giving u_z of the surface at x."""
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        xs = self.x_nodes_m
        if np.any(x < xs[0] - _TOL) or np.any(x > xs[-1] + _TOL):
            raise InvalidModelError("point outside the soil surface")
        el = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, xs.size - 2)
        xi = np.clip((x - xs[el]) / (xs[el + 1] - xs[el]), 0.0, 1.0)
        dofs = np.stack([self.surface_dofs[el], self.surface_dofs[el + 1]], axis=1)
        return dofs, np.stack([1.0 - xi, xi], axis=1)


def soil_mesh(geometry: LineGeometry, track: TrackParameters, element_size_m: float,
              first_dof: int, layers: tuple[SoilLayer, ...] = SOIL_LAYERS,
              fill: SoilLayer = TRANSITION_FILL,
              element_height_m: float | None = None) -> SoilMesh:
    """Layered soil from the abutment to the subgrade end, with the graded-fill wedge.

    The wedge (inverted trapezoid against the abutment) spans depth
    ``WEDGE_TOP_DEPTH_M .. + fill.thickness_m``; its top length is the
    transition length and its far face slopes ``wedge_slope_h_per_v`` : 1.
    Elements take the wedge material when their centroid lies inside it. The layers' and
    the fill's moduli are scaled by ``track.subgrade_modulus_factor`` and
    ``track.fill_modulus_factor``. Elements are ``element_size_m`` along the track and
    ``element_height_m`` (default: the same) deep; each layer is divided evenly.
    """
    _positive(element_size_m, "solver.soil_element_size_m")
    height = element_size_m if element_height_m is None else element_height_m
    _positive(height, "solver.soil_element_size_m")
    layers = tuple(replace(layer, E_Pa=layer.E_Pa * track.subgrade_modulus_factor)
                   for layer in layers)
    fill = replace(fill, E_Pa=fill.E_Pa * track.fill_modulus_factor)
    x = subdivide(geometry.abutment_x_m, geometry.subgrade_end_x_m, element_size_m)
    tops = np.concatenate([[0.0], np.cumsum([layer.thickness_m for layer in layers])])
    z = np.unique(np.concatenate([subdivide(a, b, height)
                                  for a, b in zip(tops[:-1], tops[1:], strict=True)]))
    xc, zc = np.meshgrid(0.5 * (x[1:] + x[:-1]), 0.5 * (z[1:] + z[:-1]))
    material = np.searchsorted(tops, zc, side="right") - 1
    depth_in_fill = zc - WEDGE_TOP_DEPTH_M
    reach = geometry.transition_length_m - track.wedge_slope_h_per_v * depth_in_fill
    in_wedge = (depth_in_fill > 0) & (depth_in_fill < fill.thickness_m) & (xc - x[0] < reach)
    material = np.where(in_wedge, len(layers), material)
    return SoilMesh(x, z, material.astype(np.int64), tuple(layers) + (fill,),
                    track.soil_thickness_m, first_dof)
