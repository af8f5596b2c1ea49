"""Line description -> the assembled bridge-transition-subgrade model (sparse M, C, K).

One rail and the half cross-section below it (docs/model.md). Components,
top to bottom: rail (Hermite beam, nodes at fasteners), fasteners (discrete,
tension and compression), slabs (beam segments, free joints) on a distributed
compression-only CA-mortar layer, base plates (beam segments) on either the
girders or the soil surface through a compression-only interlayer, or, on the
two track extensions, on a compression-only Winkler bed; girders (beam per
span) on bearing springs to the piers; soil (plane-strain quad4) with a
viscoelastic boundary. Element matrices are vectorised over elements and
summed through COO into CSR.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from solver.boundary import WallContact, abutment_wall, viscoelastic_boundary, wall_contact
from solver.elements.beam import hermite_load, hermite_mass, hermite_stiffness
from solver.elements.quad4 import quad4_mass, quad4_stiffness
from solver.elements.springs import (
    PieceRows,
    Pieces,
    assemble_pieces,
    distributed_layer,
    point_springs,
)
from solver.errors import InvalidModelError, ResourceLimitError, SingularSystemError
from solver.fidelity import Discretisation, discretisation
from solver.line import (
    BeamMesh,
    LineGeometry,
    SoilMesh,
    TrackLayout,
    beam_mesh,
    line_geometry,
    refine,
    soil_mesh,
    subdivide,
    track_layout,
)
from solver.materials import (
    GRAVITY_M_S2,
    TrackParameters,
    plane_strain_D,
    rayleigh_band,
    track_parameters,
)
from solver.model import RailLine, Structure
from solver.scenario import LineSpec, SolverSpec


def to_csr(blocks: NDArray[np.float64], dofs: NDArray[np.int64], n_dof: int) -> sp.csr_array:
    """Sum element matrices (n_el, m, m) on their DOFs (n_el, m) into an (n, n) CSR array."""
    m = dofs.shape[1]
    rows = np.repeat(dofs, m, axis=1).ravel()
    cols = np.tile(dofs, (1, m)).ravel()
    return sp.csr_array(sp.coo_array((blocks.ravel(), (rows, cols)), shape=(n_dof, n_dof)))


def scatter(vectors: NDArray[np.float64], dofs: NDArray[np.int64],
            n_dof: int) -> NDArray[np.float64]:
    """Sum element vectors (n_el, m) on their DOFs into an (n_dof,) vector."""
    out = np.zeros(n_dof)
    np.add.at(out, dofs.ravel(), vectors.ravel())
    return out


def beam_matrices(beam: BeamMesh, n_dof: int) -> tuple[sp.csr_array, sp.csr_array]:
    """(K, M) of a beam mesh on the global DOFs."""
    L = beam.lengths_m
    return (to_csr(hermite_stiffness(L, beam.EI_Nm2), beam.element_dofs, n_dof),
            to_csr(hermite_mass(L, beam.mass_kg_m), beam.element_dofs, n_dof))


def beam_gravity(beam: BeamMesh, n_dof: int) -> NDArray[np.float64]:
    """Consistent self-weight loads of a beam mesh, (n_dof,), N and N·m."""
    q = hermite_load(beam.lengths_m, beam.mass_kg_m * GRAVITY_M_S2)
    return scatter(q, beam.element_dofs, n_dof)


def soil_matrices(soil: SoilMesh, n_dof: int) -> tuple[sp.csr_array, sp.csr_array]:
    """(K, M) of the plane-strain soil on the global DOFs."""
    mats = [soil.materials[i] for i in soil.material.ravel()]
    D = plane_strain_D(np.array([m.E_Pa for m in mats]), np.array([m.poisson for m in mats]))
    rho = np.array([m.density_kg_m3 for m in mats])
    xz, dofs = soil.element_coords(), soil.element_dofs()
    return (to_csr(quad4_stiffness(xz, D, soil.thickness_m), dofs, n_dof),
            to_csr(quad4_mass(xz, rho, soil.thickness_m), dofs, n_dof))


def natural_frequencies_hz(K: sp.sparray, M: sp.sparray, n_modes: int, sigma_hz: float = 0.0
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lowest ``n_modes`` frequencies above ``sigma_hz`` (Hz) and modes (n_dof, n_modes).

    Shift-invert Lanczos (ARPACK through ``scipy.sparse.linalg.eigsh``).
    """
    sigma = (2.0 * np.pi * sigma_hz) ** 2
    try:
        lam, modes = spla.eigsh(sp.csc_array(K), k=n_modes, M=sp.csc_array(M), sigma=sigma,
                                which="LM", v0=np.ones(K.shape[0]))  # fixed start: reproducible
    except RuntimeError as err:  # singular shifted matrix
        raise SingularSystemError(f"eigenvalue shift-invert failed: {err}") from err
    order = np.argsort(lam)
    return np.sqrt(np.clip(lam[order], 0.0, None)) / (2.0 * np.pi), modes[:, order]


@dataclass(frozen=True, slots=True)
class LineMeshes:
    rail: BeamMesh
    slab: BeamMesh
    base_plate: BeamMesh
    girder: BeamMesh
    soil: SoilMesh


@dataclass(frozen=True, slots=True)
class LineModel:
    """The assembled line (one rail, half the structure), ready for statics and dynamics.

    K_elements, M, C_elements : (n_dof, n_dof) beams and soil without springs
    (C_elements: Rayleigh damping of the girders and the soil).
    pieces : every spring (docs/model.md "Springs as pieces").
    track_gravity_N : (n_dof,) self-weight of rail, slab and base plate.
    girder_frequencies_hz : (2,) first two modes of one girder on its bearings (the
    first is the lower end of the girders' damping band); rayleigh_girder,
    rayleigh_soil : (alpha 1/s, beta s); ``info`` holds each band and its ratio range.
    wall : the contact law of the abutment wall's ties (None: tied, plain springs).
    """

    geometry: LineGeometry
    layout: TrackLayout
    track: TrackParameters
    meshes: LineMeshes
    pieces: Pieces
    K_elements: sp.csr_array
    M: sp.csr_array
    C_elements: sp.csr_array
    track_gravity_N: NDArray[np.float64]
    girder_frequencies_hz: NDArray[np.float64]
    rayleigh_girder: tuple[float, float]
    rayleigh_soil: tuple[float, float]
    info: dict[str, int | float | str] = field(default_factory=dict)
    wall: WallContact | None = None

    @property
    def bond_capacity_N(self) -> NDArray[np.float64]:
        """(n_pieces,) tension a bonded piece carries before it debonds, N: the CA mortar's
        bond strength over half the slab width and the piece's length; 0 elsewhere (and
        everywhere at the default, debonded, ``line.track.ca_mortar_bond_strength_Pa`` 0)."""
        p, t = self.pieces, self.track
        return np.where(p.of_kind("ca_mortar"),
                        t.ca_mortar_bond_strength_Pa * 0.5 * t.slab_width_m * p.length_m, 0.0)

    @property
    def preload_m(self) -> NDArray[np.float64]:
        """(n_pieces,) gap each piece carries with no settlement, m: the clips' clamping force
        F over each fastener's pad and clips (solver.fastener_law "clamped"), ``-F/k`` on
        the pad (pressed by F) and ``+F/k`` on the clips (pulled by F); 0 elsewhere."""
        p, force = self.pieces, self.track.fastener_clamp_force_N
        pad = p.of_kind("fastener") & p.compression_only
        clip = p.of_kind("fastener_clip")
        out = np.zeros(p.n)
        out[pad] = -force / p.k_N_m[pad]
        out[clip] = force / p.k_N_m[clip]
        return out

    @property
    def pads(self) -> NDArray[np.bool_]:
        """(n_pieces,) the fasteners' rail pads that can lift off (none when "linear")."""
        return self.pieces.of_kind("fastener") & self.pieces.compression_only

    @property
    def n_dof(self) -> int:
        return int(self.M.shape[0])

    @property
    def rail(self) -> RailLine:
        return RailLine(self.meshes.rail.x_m, self.meshes.rail.dofs)

    @property
    def rail_x_extent_m(self) -> tuple[float, float]:
        """(first, last) rail node position; the track may overrun the requested extension."""
        return float(self.meshes.rail.x_m[0]), float(self.meshes.rail.x_m[-1])

    @property
    def girder_midspan_dofs(self) -> NDArray[np.int64]:
        """(n_spans,) w DOF at each girder's mid-span node."""
        g = self.meshes.girder
        mid = self.geometry.girder_x_m.mean(axis=1)
        nodes = np.argmin(np.abs(g.x_m[None, :] - mid[:, None]), axis=1)
        return g.dofs[nodes, 0]

    def stiffness(self, active: NDArray[np.bool_] | None = None) -> sp.csr_array:
        """K with the given active pieces (None: all)."""
        return sp.csr_array(self.K_elements + self.pieces.matrices(active)[0])

    def structure(self, active: NDArray[np.bool_] | None = None) -> Structure:
        """M, C, K with the given active pieces (None = all) and where outputs live."""
        if active is not None and np.shape(active) != (self.pieces.n,):
            raise InvalidModelError(f"active must have shape ({self.pieces.n},)")
        K_s, C_s = self.pieces.matrices(active)
        soil = self.meshes.soil
        return Structure(self.M, sp.csr_array(self.C_elements + C_s),
                         sp.csr_array(self.K_elements + K_s), self.rail,
                         girder_midspan_dofs=self.girder_midspan_dofs,
                         soil_surface_dofs=soil.surface_dofs, soil_surface_x_m=soil.x_nodes_m,
                         info=dict(self.info))


def _check_mesh(mesh: SolverSpec) -> None:
    if not isinstance(mesh.rail_elements_per_bay, int) or mesh.rail_elements_per_bay < 1:
        raise InvalidModelError("solver.rail_elements_per_bay: a positive integer",
                                field="solver.rail_elements_per_bay")
    for name in ("soil_element_size_m", "girder_element_length_m"):
        if not getattr(mesh, name) > 0.0:
            raise InvalidModelError(f"solver.{name}: must be positive", field=f"solver.{name}")


def _beam_meshes(geometry: LineGeometry, layout: TrackLayout, track: TrackParameters,
                 mesh: Discretisation) -> tuple[BeamMesh, BeamMesh, BeamMesh, BeamMesh]:
    """Rail, slab, base-plate and girder meshes, DOFs numbered in that order."""
    f = layout.fastener_x_m
    rail = beam_mesh([refine(f, mesh.rail_elements_per_bay)], [track.rail_E_Pa * track.rail_I_m4],
                     [track.rail_mass_kg_m], 0)
    per_bay = mesh.rail_elements_per_bay
    slab_nodes = [refine(np.concatenate([[a], f[(f > a) & (f < b)], [b]]), per_bay)
                  for a, b in layout.slab_x_m]
    slab = beam_mesh(slab_nodes, np.full(len(slab_nodes), 0.5 * track.slab_E_Pa * track.slab_I_m4),
                     np.full(len(slab_nodes), 0.5 * track.slab_density_kg_m3 * track.slab_width_m
                             * track.slab_thickness_m), rail.dofs.max() + 1)
    all_slab = np.concatenate(slab_nodes)
    plate_nodes = [np.unique(all_slab[(all_slab >= a - 1e-9) & (all_slab <= b + 1e-9)])
                   for a, b in layout.plate_x_m]
    on_bridge = layout.plate_region == 1
    area = np.where(on_bridge, track.base_plate_width_bridge_m * track.base_plate_height_bridge_m,
                    track.base_plate_width_subgrade_m * track.base_plate_height_subgrade_m)
    plate = beam_mesh(plate_nodes, np.full(on_bridge.size, 0.5 * track.base_plate_E_Pa
                                           * track.base_plate_I_m4),
                      0.5 * track.base_plate_density_kg_m3 * area, slab.dofs.max() + 1)
    girder_nodes = [_girder_nodes(ends, bearings, mesh.girder_element_length_m)
                    for ends, bearings in zip(geometry.girder_x_m, geometry.bearing_x_m,
                                              strict=True)]
    n = len(girder_nodes)
    girder = beam_mesh(girder_nodes, np.full(n, 0.5 * track.girder_E_Pa * track.girder_I_m4),
                       np.full(n, 0.5 * track.girder_mass_kg_m), plate.dofs.max() + 1)
    return rail, slab, plate, girder


def _girder_nodes(ends: NDArray[np.float64], bearings: NDArray[np.float64],
                  element_length_m: float) -> NDArray[np.float64]:
    """Girder nodes: the overhangs, and an even count between the bearings (mid-span node)."""
    parts = [subdivide(ends[0], bearings[0], element_length_m) if bearings[0] > ends[0] else [],
             subdivide(bearings[0], bearings[1], element_length_m, even=True),
             subdivide(bearings[1], ends[1], element_length_m) if ends[1] > bearings[1] else []]
    return np.unique(np.concatenate(parts))


def extension_bed(soil: SoilMesh, K_soil: sp.csr_array, band_m: float) -> tuple[float, float]:
    """Winkler bed (k N/m per m, c N·s/m per m) of the subgrade-side track extension.

    Sized to the adjacent track: a uniform line load over ``band_m`` of the
    soil surface, centred ``band_m`` before the soil's far end, is solved on
    the soil alone (``K_soil`` with its boundary springs); k is that load per
    metre over the band's mean settlement. Dashpot: rho c_p of the top layer
    over the slice thickness (a 1D column's radiation damping; assumption). Soil elements
    longer than the band widen it to half an element each side, so that it holds a node.
    """
    x = soil.x_nodes_m
    centre = x[-1] - band_m
    half = max(0.5 * band_m, 0.5 * float(np.diff(x).max()) * (1.0 + 1e-9))
    q = np.where(np.abs(x - centre) <= half, 1.0, 0.0)
    load = np.zeros(K_soil.shape[0])
    load[soil.surface_dofs] = q * np.gradient(x)
    dofs = np.arange(soil.first_dof, soil.first_dof + soil.n_dof)
    u = spla.spsolve(sp.csc_array(K_soil[dofs][:, dofs]), load[dofs])
    w = u[soil.surface_dofs - soil.first_dof][q > 0].mean()
    top = soil.materials[0]
    return 1.0 / w, soil.thickness_m * top.density_kg_m3 * top.wave_speeds_m_s[0]


def _pieces(geometry: LineGeometry, layout: TrackLayout, meshes: LineMeshes,
            track: TrackParameters, beta_girder: float, beta_soil: float, K_soil: sp.csr_array,
            wall_interface: str, fastener_law: str = "linear") -> Pieces:
    rail, slab, plate, girder, soil = (meshes.rail, meshes.slab, meshes.base_plate, meshes.girder,
                                       meshes.soil)
    k_il, c_il = track.interlayer_stiffness_N_m2, track.interlayer_damping_Ns_m2
    n_dof = K_soil.shape[0]
    boundary = viscoelastic_boundary(soil, track, sides=("right", "bottom"))
    boundary += abutment_wall(soil, track, wall_interface, beta_soil)
    K_bounded = sp.csr_array(K_soil + assemble_pieces(boundary, n_dof).matrices()[0])
    k_bed, c_bed = extension_bed(soil, K_bounded, track.slab_length_m)
    groups: list[PieceRows] = [*_fasteners(rail, slab, layout.fastener_x_m, track, fastener_law),
        distributed_layer(slab, plate, track.ca_mortar_stiffness_N_m2,
                          track.ca_mortar_damping_Ns_m2, "ca_mortar", True),
        distributed_layer(plate, girder, k_il, c_il, "plate_girder", True),
        distributed_layer(plate, soil, k_il, c_il, "plate_soil", True,
                          window_m=np.array([[geometry.abutment_x_m, geometry.subgrade_end_x_m]])),
        # bridge side: rigid bed, the track continues as over a girder's bearing (assumption)
        distributed_layer(plate, None, k_il, c_il, "plate_bed", True,
                          window_m=np.array([[-np.inf, 0.0]])),
        distributed_layer(plate, None, k_bed, c_bed, "plate_bed", True,
                          window_m=np.array([[geometry.subgrade_end_x_m, np.inf]])),
    ]
    k_b = track.bearing_stiffness_N_m
    for i, bearings in enumerate(geometry.bearing_x_m):
        for x, pier in zip(bearings, (i + 1, i + 2), strict=True):
            groups.append(point_springs(girder, None, [x], k_b, beta_girder * k_b, "bearing",
                                        pier=pier))
    return assemble_pieces(groups + boundary, n_dof)


def _fasteners(rail: BeamMesh, slab: BeamMesh, x_m: NDArray[np.float64],
               track: TrackParameters, law: str) -> list[PieceRows]:
    """The fasteners: one spring each ("linear"), or ("clamped") a rail pad in compression
    only (the fastener's stiffness less the clips', and its dashpot) beside the clips
    (bilateral, undamped: assumption, the pad's elastomer is what damps); the clamping
    force preloads both (:attr:`LineModel.preload_m`), so that, pad pressed, the pair is the
    linear fastener (docs/model.md "The fasteners' clamping limit")."""
    k, c = track.fastener_stiffness_N_m, track.fastener_damping_Ns_m
    if law == "linear":
        return [point_springs(rail, slab, x_m, k, c, "fastener")]
    if law != "clamped":
        raise InvalidModelError(f"solver.fastener_law: unknown law {law!r}",
                                field="solver.fastener_law")
    k_clip = track.fastener_clip_stiffness_N_m
    if k_clip >= k:
        raise InvalidModelError(
            "line.track.fastener_clip_stiffness_N_m: must be below fastener_stiffness_N_m "
            "under solver.fastener_law 'clamped' (the clips are part of the fastener, beside "
            "its pad)", field="line.track.fastener_clip_stiffness_N_m")
    return [point_springs(rail, slab, x_m, k - k_clip, c, "fastener", compression_only=True),
            point_springs(rail, slab, x_m, k_clip, 0.0, "fastener_clip")]


def girder_on_bearings(length_m: float, track: TrackParameters, element_length_m: float
                       ) -> tuple[sp.csr_array, sp.csr_array]:
    """(K, M) of one half girder (per rail), ``length_m`` long, on its two bearing springs."""
    ends = np.array([0.0, length_m])
    nodes = _girder_nodes(ends, ends + np.array([track.bearing_inset_m, -track.bearing_inset_m]),
                          element_length_m)
    g = beam_mesh([nodes], [0.5 * track.girder_E_Pa * track.girder_I_m4],
                  [0.5 * track.girder_mass_kg_m], 0)
    n = 2 * g.x_m.size
    K, M = beam_matrices(g, n)
    bearings = np.array([track.bearing_inset_m, length_m - track.bearing_inset_m])
    at = 2 * np.argmin(np.abs(nodes[None, :] - bearings[:, None]), axis=1)
    springs = sp.coo_array(([track.bearing_stiffness_N_m] * 2, (at, at)), shape=(n, n))
    return sp.csr_array(K + springs), M


def _element_matrices(meshes: LineMeshes, soil_KM: tuple[sp.csr_array, sp.csr_array],
                      ray_girder: tuple[float, float], ray_soil: tuple[float, float], n_dof: int
                      ) -> tuple[sp.csr_array, sp.csr_array, sp.csr_array]:
    """K, M and Rayleigh C (girders, soil) of all elements, without springs."""
    beams = [beam_matrices(b, n_dof) for b in (meshes.rail, meshes.slab, meshes.base_plate)]
    K_g, M_g = beam_matrices(meshes.girder, n_dof)
    K_s, M_s = soil_KM
    K = sp.csr_array(sum(k for k, _ in beams) + K_g + K_s)
    M = sp.csr_array(sum(m for _, m in beams) + M_g + M_s)
    C = sp.csr_array(ray_girder[0] * M_g + ray_girder[1] * K_g
                     + ray_soil[0] * M_s + ray_soil[1] * K_s)
    return K, M, C


def damping_bands(track: TrackParameters, girder_f1_Hz: float) -> dict[str, dict]:
    """Rayleigh damping of girders and soil, each fitted at the ends of its band.

    Girders: ``girder_damping_ratio`` at their first mode (``girder_f1_Hz``) and at
    ``girder_damping_f2_Hz``; soil: ``soil_damping_ratio`` at ``soil_damping_f1_Hz`` and
    ``soil_damping_f2_Hz`` (docs/model.md "Damping"). Returns, per part, ``rayleigh``
    (alpha 1/s, beta s), ``band_Hz`` and ``range`` (min, max ratio over the band).
    """
    parts = {"girder": (track.girder_damping_ratio, girder_f1_Hz, track.girder_damping_f2_Hz,
                        "girder_damping_f2_Hz"),
             "soil": (track.soil_damping_ratio, track.soil_damping_f1_Hz,
                      track.soil_damping_f2_Hz, "soil_damping_f2_Hz")}
    out = {}
    for part, (zeta, f1, f2, name) in parts.items():
        rayleigh, ratio_range = rayleigh_band(zeta, f1, f2, name)
        out[part] = {"rayleigh": rayleigh, "band_Hz": (f1, f2), "range": ratio_range}
    return out


def build_line_model(line: LineSpec, mesh: SolverSpec, *,
                     extension_m: tuple[float, float] = (30.0, 30.0)) -> LineModel:
    """Assemble the default-parameter line model with ``line.track`` overrides.

    Raises
    ------
    InvalidModelError
        impossible geometry, parameters or mesh options (``field`` names them).
    ResourceLimitError
        the model would exceed ``mesh.max_dofs``.
    """
    _check_mesh(mesh)
    grid = discretisation(mesh)
    track = track_parameters(line.track)
    geometry = line_geometry(line, track, extension_m)
    layout = track_layout(geometry, track)
    rail, slab, plate, girder = _beam_meshes(geometry, layout, track, grid)
    soil = soil_mesh(geometry, track, grid.soil_element_size_m, int(girder.dofs.max()) + 1,
                     element_height_m=grid.soil_element_height_m)
    n_dof = soil.first_dof + soil.n_dof
    if n_dof > mesh.max_dofs:
        raise ResourceLimitError(f"model needs {n_dof} DOFs, over solver.max_dofs = "
                                 f"{mesh.max_dofs}", field="solver.max_dofs")
    meshes = LineMeshes(rail, slab, plate, girder, soil)
    f_girder, _ = natural_frequencies_hz(*girder_on_bearings(
        float(np.diff(geometry.girder_x_m[0])[0]), track, grid.girder_element_length_m), n_modes=2)
    damping = damping_bands(track, float(f_girder[0]))
    ray_g, ray_s = damping["girder"]["rayleigh"], damping["soil"]["rayleigh"]
    K_soil, M_soil = soil_matrices(soil, n_dof)
    pieces = _pieces(geometry, layout, meshes, track, ray_g[1], ray_s[1], K_soil,
                     line.abutment_interface, getattr(mesh, "fastener_law", "linear"))
    K_el, M, C_el = _element_matrices(meshes, (K_soil, M_soil), ray_g, ray_s, n_dof)
    gravity = sum(beam_gravity(b, n_dof) for b in (rail, slab, plate))
    info = {"dofs": n_dof, "rail_nodes": rail.x_m.size, "slabs": layout.slab_x_m.shape[0],
            "base_plates": layout.plate_x_m.shape[0], "girder_elements": girder.elements.shape[0],
            "soil_elements": soil.material.size, "pieces": pieces.n,
            "girder_f1_Hz": float(f_girder[0]), "girder_f2_Hz": float(f_girder[1])}
    for part, band in damping.items():
        info |= {f"{part}_damping_band_Hz": "{:.4g}-{:.4g}".format(*band["band_Hz"]),
                 f"{part}_damping_min": band["range"][0], f"{part}_damping_max": band["range"][1]}
    return LineModel(geometry, layout, track, meshes, pieces, K_el, M, C_el, gravity,
                     f_girder, ray_g, ray_s, info,
                     wall_contact(pieces, soil, track, line.abutment_interface))
