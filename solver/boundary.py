"""Viscoelastic (spring + dashpot) absorbing boundary of the soil (REFERENCE §6).

Simplified 2D form of Liu Jingbo et al. (2006), as in seed eq. 5, per unit
boundary area and multiplied by the node's tributary area (length × slice
thickness)::

    K_N = α_N G / r,  K_T = α_T G / r,  C_N = ρ c_p,  C_T = ρ c_s

applied on the far side (``x`` normal) and the bottom (``z`` normal) of the
structured soil mesh. The near side is not an open boundary: it is the back
wall of the abutment, a massive pile-founded structure (assumption: rigid), in
contact with the fill through penalty ties (:func:`wall_penalty_stiffness`), horizontal
(normal) and vertical (tangential) at every node of the face. A ``pier``
settlement of the abutment moves it as the body it is: its bearings and the
vertical ties' anchors go down together (:func:`solver.mapping.settlement_gaps`).
How far the settled wall drags the fill is ``line.abutment_interface``:
``"friction"`` (default): the normal tie is a compression-only contact carrying the
at-rest earth pressure, the vertical tie sticks until its force reaches tan(delta)
times the normal force and then slides (:class:`WallContact`, solved in
:func:`solver.mapping.solve_contact`); ``"tied"``: both ties bilateral, no slip;
``"free"``: a smooth wall, no vertical ties. An open boundary there would leave the
soil corner behind the abutment as soft as a free edge, a stiffness step the
track does not have. ``r`` is the distance from the source to the boundary;
assumption: the source is the track load on the surface, so ``r`` is the
model depth for every boundary (``distance_m`` overrides it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from solver.elements.springs import PieceRows, Pieces, nodal_springs
from solver.errors import InvalidModelError
from solver.line import SoilMesh
from solver.materials import GRAVITY_M_S2, TrackParameters

WALL_INTERFACES = ("friction", "tied", "free")


def tributary_lengths(nodes_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Half the adjacent edge lengths of each node along a boundary line, (n,)."""
    h = np.diff(nodes_m)
    return 0.5 * (np.concatenate([h, [0.0]]) + np.concatenate([[0.0], h]))


def _edge(soil: SoilMesh, rows: NDArray[np.int64], cols: NDArray[np.int64],
          el_rows: NDArray[np.int64], el_cols: NDArray[np.int64], along_m: NDArray[np.float64],
          normal: int, track: TrackParameters, r_m: float) -> list[PieceRows]:
    """Normal and tangential springs/dashpots at the nodes of one boundary edge."""
    mats = [soil.materials[m] for m in soil.material[el_rows, el_cols]]
    G = np.array([m.shear_modulus_Pa for m in mats])
    rho = np.array([m.density_kg_m3 for m in mats])
    cp, cs = np.array([m.wave_speeds_m_s for m in mats]).T
    area = tributary_lengths(along_m) * soil.thickness_m
    node_dofs = soil.first_dof + 2 * soil.node_id(rows, cols)
    x = soil.x_nodes_m[cols]
    return [
        nodal_springs(node_dofs + normal, track.boundary_alpha_normal * G / r_m * area,
                      rho * cp * area, x, "boundary"),
        nodal_springs(node_dofs + (1 - normal), track.boundary_alpha_tangential * G / r_m * area,
                      rho * cs * area, x, "boundary"),
    ]


def wall_penalty_stiffness(soil: SoilMesh, track: TrackParameters) -> NDArray[np.float64]:
    """Penalty stiffness of each wall node's ties, (nz+1,) N/m.

    The back wall is rigid (hard contact); its ties are a penalty for that constraint, so
    their stiffness is a numerical choice, not a property of the interface: stiff enough
    that the answer does not depend on it, soft enough that the time step resolves a node's
    touch-down (:data:`solver.coupling.GAP_RESOLUTION_MAX`). Rule: per unit area of the face,
    ``track.wall_penalty_factor`` (10, Abaqus/Standard's default linear penalty) times E / h
    of the fill element against the wall (E its Young's modulus, h its length normal to the
    wall; COMSOL's default contact penalty E_char / h_min, FEBio's automatic E A / V). A node
    takes half of each adjacent element's E h_z / h_x, times the slice thickness.
    """
    E = np.array([soil.materials[m].E_Pa for m in soil.material[:, 0]])
    h_x = float(soil.x_nodes_m[1] - soil.x_nodes_m[0])
    per_element = E * np.diff(soil.z_nodes_m) / h_x  # N/m per m of slice, each element row
    node = 0.5 * (np.concatenate([per_element, [0.0]]) + np.concatenate([[0.0], per_element]))
    return track.wall_penalty_factor * node * soil.thickness_m


def abutment_wall(soil: SoilMesh, track: TrackParameters,
                  interface: str = "tied", beta_s: float = 0.0) -> list[PieceRows]:
    """Ties of the soil's near face to the abutment: horizontal and (unless the wall is
    ``"free"``) vertical groups.

    Stiffness: a penalty for the rigid wall (:func:`wall_penalty_stiffness`). It stands for
    the compliance of the fill next to the wall, so it carries the fill's stiffness-
    proportional damping: dashpots ``beta_s k`` (the soil's Rayleigh beta; an undamped
    penalty would store up to a few per cent of a soil mode's strain energy without loss).
    """
    if interface not in WALL_INTERFACES:
        raise InvalidModelError(f"line.abutment_interface: one of {', '.join(WALL_INTERFACES)}",
                                field="line.abutment_interface")
    nz = soil.shape[0]
    rows = np.arange(nz + 1)
    dofs = soil.first_dof + 2 * soil.node_id(rows, np.zeros(nz + 1, dtype=np.int64))
    k = wall_penalty_stiffness(soil, track)
    x = np.full(nz + 1, soil.x_nodes_m[0])
    groups = [nodal_springs(dofs, k, beta_s * k, x, "abutment_wall")]
    if interface != "free":
        groups.append(nodal_springs(dofs + 1, k, beta_s * k, x, "abutment_wall"))
    return groups


@dataclass(frozen=True, slots=True)
class WallContact:
    """Compression-only, Coulomb-friction contact of the fill on the abutment's back wall.

    One entry per node of the wall face. normal : (n,) piece of its horizontal tie, whose
    row is the node's u_x (away from the wall +, so the contact's compression is -g·u);
    tangential : (n,) piece of its vertical tie (-1 on a smooth wall); normal_force_N :
    (n,) compression the node carries in the reference state (the at-rest earth pressure
    on its tributary area; in equilibrium with the fill's own weight, which the model does
    not load, so it is no load here: only the contact law sees it); friction : tan(delta).
    """

    normal: NDArray[np.int64]
    tangential: NDArray[np.int64]
    normal_force_N: NDArray[np.float64]
    friction: float


def earth_pressure_forces(soil: SoilMesh, track: TrackParameters) -> NDArray[np.float64]:
    """At-rest normal force on each wall node, K0 (q + sum rho g dz) x tributary area, (n,) N.

    sigma_v from the column next to the wall (its materials by depth) under the
    surcharge q of the track's own weight (rail, half slab, half subgrade base plate per
    rail) spread over the slice thickness.
    """
    t = track
    track_kg_m = (t.rail_mass_kg_m + 0.5 * t.slab_density_kg_m3 * t.slab_width_m
                  * t.slab_thickness_m + 0.5 * t.base_plate_density_kg_m3
                  * t.base_plate_width_subgrade_m * t.base_plate_height_subgrade_m)
    q = track_kg_m * GRAVITY_M_S2 / soil.thickness_m
    rho = np.array([soil.materials[m].density_kg_m3 for m in soil.material[:, 0]])
    sigma_v = q + np.concatenate([[0.0], np.cumsum(rho * GRAVITY_M_S2 * np.diff(soil.z_nodes_m))])
    area = tributary_lengths(soil.z_nodes_m) * soil.thickness_m
    return t.wall_earth_pressure_coefficient * sigma_v * area


def wall_contact(pieces: Pieces, soil: SoilMesh, track: TrackParameters,
                 interface: str) -> WallContact | None:
    """The contact law of the wall's ties (None for ``"tied"``: plain bilateral springs)."""
    if interface == "tied":
        return None
    wall = np.flatnonzero(pieces.of_kind("abutment_wall"))
    dof = sp.csr_array(pieces.G[wall]).indices  # one DOF per tie: a soil node's x or z
    node, vertical = np.divmod(dof - soil.first_dof, 2)
    order = np.argsort(node)
    normal = wall[order][vertical[order] == 0]
    tangential = np.full(normal.size, -1, dtype=np.int64)
    if interface == "friction":
        tangential = wall[order][vertical[order] == 1]
    friction = track.wall_friction_coefficient if interface == "friction" else 0.0
    return WallContact(normal, tangential, earth_pressure_forces(soil, track), friction)


def viscoelastic_boundary(soil: SoilMesh, track: TrackParameters,
                          distance_m: float | None = None,
                          sides: tuple[str, ...] = ("left", "right", "bottom")) -> list[PieceRows]:
    """Boundary pieces of ``soil``: (normal, tangential) groups of the named sides."""
    nz, nx = soil.shape
    r = float(soil.z_nodes_m[-1]) if distance_m is None else distance_m
    z_rows = np.arange(nz + 1)
    el_rows = np.minimum(z_rows, nz - 1)
    x_cols = np.arange(nx + 1)
    groups = []
    for side, col, el_col in (("left", 0, 0), ("right", nx, nx - 1)):
        if side in sides:
            groups += _edge(soil, z_rows, np.full(nz + 1, col), el_rows,
                            np.full(nz + 1, el_col), soil.z_nodes_m, 0, track, r)
    if "bottom" not in sides:
        return groups
    r_bottom = track.soil_bottom_boundary_r_m if distance_m is None else distance_m
    groups += _edge(soil, np.full(nx + 1, nz), x_cols, np.full(nx + 1, nz - 1),
                    np.minimum(x_cols, nx - 1), soil.x_nodes_m, 1, track, r_bottom)
    return groups
