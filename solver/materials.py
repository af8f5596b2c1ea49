"""Every default parameter of the line model, each with its unit and source.

Values are per **rail** where the 2D model splits a cross-section between the
two rails (docs/model.md): the slab, base plate and girder properties below are
the full cross-section's, and :mod:`solver.assembly` halves them.

``TRACK_DEFAULTS`` lists the overridable track and structure parameters by
name (``line.track`` in a scenario); ``SOIL_LAYERS`` and ``TRANSITION_FILL``
are the subgrade (seed Appendix II).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solver.errors import InvalidModelError

GRAVITY_M_S2 = 9.81  # standard gravity (rounded as in REFERENCE §1's wheel-load formula)


# Readings of the seed's CA mortar (App. III: E 0.2 GPa and "vertical spring stiffness
# 4.5e8 N/m"), as ``ca_mortar_stiffness_N_m2`` per metre per rail. The default is the layer's
# own stiffness, E over the thickness under half the slab width: the seed's spring value has
# no stated tributary (per metre, per fastener bay or per mesh node give 4.5e8, 7.1e8, ...),
# and with E = 0.2 GPa it would imply a 0.5 m thick layer. REFERENCE §2: 30 mm (CRTS II) to
# 50 mm (CRTS I) thick.
CA_MORTAR_READINGS: dict[str, float] = {
    "layer_E_50mm": 0.2e9 * 2.4 / (2.0 * 0.05),  # default: CRTS I, the seed's App. I
    "layer_E_30mm": 0.2e9 * 2.4 / (2.0 * 0.03),  # CRTS II thickness
    "seed_spring_per_metre": 4.5e8,  # the seed's number read per metre per rail
    "seed_spring_per_fastener": 4.5e8 / 0.63,  # one seed spring per fastener bay
}


@dataclass(frozen=True, slots=True)
class TrackParameters:
    """Track, bridge and interlayer parameters (full cross-section unless noted)."""

    # --- rail CHN60 (one rail) ---
    rail_E_Pa: float = 210e9  # seed App. III
    rail_I_m4: float = 3.217e-5  # seed App. III (3217e4 mm^4), REFERENCE §2
    rail_mass_kg_m: float = 60.64  # REFERENCE §2 (confirmed x4)
    # --- fastener (one per rail per fastener position) ---
    fastener_stiffness_N_m: float = 3.7e8  # seed App. III (stiff vs. literature, REFERENCE §2)
    fastener_damping_Ns_m: float = 5.0e4  # assumption: inside REFERENCE §2 range 3.6-7.5e4
    fastener_spacing_m: float = 0.63  # REFERENCE §2: CRTS I 0.629 m
    # the tension a fastener holds before the rail lifts off its pad: a WJ-8's two W1 clips
    # at >= 9 kN each (TB/T 3395.5-2015, from a manufacturer's sheet; docs/model.md). With
    # solver.fastener_law "linear" (default) the fasteners stay linear and a run whose
    # settlement pulls one harder says so (warning fastener_beyond_clamp); "clamped" follows
    # the lift-off: pad and clip in parallel, the clips preloaded by this force
    fastener_clamp_force_N: float = 18.0e3
    # the clips' stiffness, which alone holds a rail lifted off its pad ("clamped"): two W1
    # clips, each >= 9 kN at its 14 mm spring travel (WJ-8 component sheet, as the clamp force
    # above); assumption: a clip's characteristic is linear through zero, so its stiffness is
    # its secant 9 kN / 14 mm = 0.64 kN/mm (the Skl 3's 2 x 10 kN at 13 mm gives 1.54 kN/mm
    # for the pair); the middle bend's stop after about 1 mm of lift (no figure found) is not
    # modelled: a run reports the largest lift-off
    fastener_clip_stiffness_N_m: float = 2.0 * 9.0e3 / 0.014
    # --- track slab ---
    slab_E_Pa: float = 36.5e9  # seed App. III
    slab_I_m4: float = 1.372e-3  # seed App. III; = 2.4 m x 0.19 m section (derived)
    slab_width_m: float = 2.4  # derived: b h^3/12 = 1.372e-3 for the CRTS I 2.4 x 0.19 m slab
    slab_thickness_m: float = 0.19  # derived, as slab_width_m
    slab_density_kg_m3: float = 2500.0  # REFERENCE §2
    slab_length_m: float = 6.45  # REFERENCE §2: CRTS II slab 6.45 m (confirmed)
    slab_joint_gap_m: float = 0.05  # assumption: 50 mm free joint between slabs
    # --- CA mortar (per rail, distributed along the slab) ---
    # seed App. III: E = 0.2 GPa, layer 50 mm (CRTS I, the seed's App. I; REFERENCE §2) under
    # half the 2.4 m slab: E b/(2 t) = 4.8e9 N/m per metre per rail. The seed's "4.5e8 N/m" is a
    # spring of unstated tributary length (CA_MORTAR_READINGS keeps it as an option).
    ca_mortar_stiffness_N_m2: float = CA_MORTAR_READINGS["layer_E_50mm"]
    ca_mortar_damping_Ns_m2: float = 8.3e4  # REFERENCE §2 (upper end, read per metre per rail)
    # bond of the slab to the CA mortar: the tensile stress a bonded piece carries before it
    # debonds for good (brittle: the measured critical opening 2 G_c / sigma is 28 um), over
    # half the slab width. 0 = debonded, compression only (default; assumption: contact loss
    # between slab and mortar is the main damage of CRTS II slab track in service, Liu et al.
    # 2017, so a settled line's bond is not counted on without inspection). Measured on CRTS
    # II slab-CA mortar specimens: normal cohesive strength 1.792 MPa, G_c 0.0252 N/mm (Liu
    # X., Su C., Liu D., Xiang F., Gong C., Zhao P., J. Railway Eng. Soc. 34(3), 2017, 22-28);
    # no value found for the CRTS I mortar (E 0.2 GPa) modelled here. docs/model.md "Bond".
    ca_mortar_bond_strength_Pa: float = 0.0
    # --- base plate (concrete base under the CA mortar) ---
    base_plate_E_Pa: float = 34e9  # seed App. III
    base_plate_I_m4: float = 1.867e-3  # seed App. III (= 2.8 m x 0.20 m section)
    base_plate_density_kg_m3: float = 2500.0  # assumption: plain concrete, as the slab
    base_plate_width_bridge_m: float = 3.0  # seed App. I
    base_plate_height_bridge_m: float = 0.302  # seed App. I
    base_plate_width_subgrade_m: float = 2.8  # seed App. I
    base_plate_height_subgrade_m: float = 0.281  # seed App. I
    slabs_per_base_plate_bridge: float = 1.0  # seed App. I "number of the slab": bridge 1
    slabs_per_base_plate_subgrade: float = 4.0  # seed App. I "number of the slab": subgrade 4
    # --- interlayers under the base plate (per rail, distributed) ---
    interlayer_stiffness_N_m2: float = 1.0e11  # seed App. III "strong spring" 1e11, read per metre
    interlayer_damping_Ns_m2: float = 8.3e4  # assumption: as the CA mortar
    # --- girder (32 m simply supported box; full section, halved per rail) ---
    girder_E_Pa: float = 35.5e9  # seed App. III
    girder_I_m4: float = 10.86  # seed App. III (1086e13 mm^4)
    girder_mass_kg_m: float = 2.97e4  # REFERENCE §2 (confirmed x2)
    # Damping (docs/model.md "Damping"): Rayleigh per component, fitted to its ratio at the two
    # ends of the band it must hold, 1st mode .. 500 Hz (REFERENCE §8: dt = 1e-4 s carries
    # ~500 Hz; the seed's 250-500 Hz band), checked to stay in DAMPING_BOUNDS in between.
    girder_damping_ratio: float = 0.05  # REFERENCE §2 (confirmed x2), at both band ends
    girder_damping_f2_Hz: float = 500.0  # band top; the lower end is the girder's 1st mode
    # standard 32 m box girder of Chinese HSR (general reference drawings Tongqiao (2008) 2322A,
    # (2016) 2322A): 32.6 m long, 31.5 m calculated span (bearing to bearing), 0.1 m between
    # girder ends over a pier, so piers every 32.7 m (solver.scenario.BridgeSpec). The drawings
    # were not read: the length and span have weak public sources only, the gap and inset
    # none (docs/model.md "Layout")
    girder_gap_m: float = 0.1  # standard drawing: 0.1 m between girder ends over a pier
    bearing_inset_m: float = 0.55  # standard drawing: (32.6 - 31.5) / 2 m, bearing to girder end
    bearing_stiffness_N_m: float = 3.0e9  # seed App. III; one bearing per rail per girder end
    # --- abutment back wall against the graded-gravel fill (line.abutment_interface) ---
    # interface friction tan(delta): NAVFAC DM-7.02 (1986) Table 1 (also AASHTO LRFD Table
    # 3.11.5.3-1), formed concrete against clean gravel, gravel-sand mixtures, well-graded rock
    # fill: 0.40-0.50 (delta 22-26 deg); mid value, = tan(2/3 phi') for phi' = 37 deg
    wall_friction_coefficient: float = 0.45
    # normal stress on the wall: at rest, K0 = 1 - sin(phi') (Jaky 1944) with phi' = 40 deg for
    # compacted graded gravel (assumption; phi' 35-45 deg gives 0.29-0.43, compaction more)
    wall_earth_pressure_coefficient: float = 0.36
    # penalty of the rigid wall's ties (every interface), per m2 of face, as a multiple of E/h
    # of the fill element against it (solver.boundary.wall_penalty_stiffness): 10, the default
    # linear penalty of Abaqus/Standard (Analysis User's Guide, "Contact constraint enforcement
    # methods": 10 times a representative underlying element stiffness), E/h per unit area
    # being that stiffness (COMSOL's default contact penalty E_char/h_min). The seed's strong
    # spring (1e11 per m2) is factor 167 on the default mesh (E 3e8 Pa, h 0.5 m); there a
    # touch-down of an open wall node is 1.34 times stiffer than the 1e-4 s step resolves
    # (GAP_RESOLUTION_MAX 0.5), at 10 at most 0.11 (docs/model.md "The wall's penalty")
    wall_penalty_factor: float = 10.0
    # --- subgrade slice, damping and boundary ---
    # slice thickness and the bottom springs' r: fitted to the 3D rail receptance (static to
    # 5 Hz within 1.5 %; tests/solver/test_receptance.py, docs/model.md "Soil slice")
    soil_thickness_m: float = 3.3
    soil_damping_ratio: float = 0.07  # assumption: at both band ends; 1.21 % at 43.5 Hz between
    soil_damping_f1_Hz: float = 3.79  # the line's lowest soil mode (3.785 Hz, measured)
    soil_damping_f2_Hz: float = 500.0  # band top, as the girders'
    soil_bottom_boundary_r_m: float = 4.5  # r of the bottom springs alpha G / r (fitted, above)
    boundary_alpha_normal: float = 1.0  # REFERENCE §6 simplified form (seed eq. 5)
    boundary_alpha_tangential: float = 0.5  # REFERENCE §6 simplified form (seed eq. 5)
    wedge_slope_h_per_v: float = 2.0  # REFERENCE §2: slope 1:2 common practice (unconfirmed)
    # --- soil moduli: factors on the Young's moduli of SOIL_LAYERS (the layered subgrade,
    # gravel layer to protection layer) and of TRANSITION_FILL (the graded-gravel wedge);
    # 1 = the seed's App. II values. Uncertain inputs (solver.uncertain), not calibrations.
    subgrade_modulus_factor: float = 1.0
    fill_modulus_factor: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value) or value < 0.0:
                raise InvalidModelError(
                    f"line.track.{f.name}: must be a finite non-negative number",
                    field=f"line.track.{f.name}",
                )
        for name in _MUST_BE_POSITIVE:
            if getattr(self, name) <= 0.0:
                raise InvalidModelError(f"line.track.{name}: must be positive",
                                        field=f"line.track.{name}")
        for name, top in TRACK_MAXIMA.items():
            if getattr(self, name) > top:
                raise InvalidModelError(f"line.track.{name}: at most {top:g}",
                                        field=f"line.track.{name}")


# Upper bounds (assumption): a modulus factor of 100 makes the subgrade's 60-400 MPa layers
# 6-40 GPa, concrete or rock; beyond it the layer is no soil (and 1e300 overflows to inf).
# A wall penalty factor of 1000 (6 times the seed's strong spring) is a wall 10^3 times stiffer
# than the fill element against it; beyond it only the conditioning changes (assumption).
# A bond of 10 MPa is above the tensile strength of the slab's concrete (about 3-4 MPa for
# C50-C60), which no bond to it can exceed (assumption: a margin of about 3).
TRACK_MAXIMA: dict[str, float] = {"subgrade_modulus_factor": 100.0, "fill_modulus_factor": 100.0,
                                  "wall_penalty_factor": 1000.0,
                                  "ca_mortar_bond_strength_Pa": 1.0e7}

_MUST_BE_POSITIVE = (
    "rail_E_Pa", "rail_I_m4", "rail_mass_kg_m", "fastener_stiffness_N_m", "fastener_spacing_m",
    "fastener_clamp_force_N", "fastener_clip_stiffness_N_m", "slab_E_Pa", "slab_I_m4",
    "slab_length_m", "ca_mortar_stiffness_N_m2", "base_plate_E_Pa",
    "base_plate_I_m4", "slabs_per_base_plate_bridge", "slabs_per_base_plate_subgrade",
    "interlayer_stiffness_N_m2", "girder_E_Pa", "girder_I_m4", "girder_mass_kg_m",
    "bearing_stiffness_N_m", "soil_thickness_m", "soil_damping_f1_Hz", "soil_damping_f2_Hz",
    "girder_damping_f2_Hz", "wall_penalty_factor",
    "soil_bottom_boundary_r_m", "subgrade_modulus_factor", "fill_modulus_factor",
)

TRACK_DEFAULTS: dict[str, float] = dataclasses.asdict(TrackParameters())


def track_parameters(overrides: dict[str, float] | None = None) -> TrackParameters:
    """Defaults with named overrides (``line.track`` of a scenario).

    Raises
    ------
    InvalidModelError
        unknown key (``field="line.track.<key>"``), non-number or negative value.
    """
    overrides = overrides or {}
    for key, value in overrides.items():
        where = f"line.track.{key}"
        if key not in TRACK_DEFAULTS:
            raise InvalidModelError(f"{where}: unknown parameter", field=where)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InvalidModelError(f"{where}: expected a number", field=where)
    return TrackParameters(**{k: float(v) for k, v in overrides.items()})


@dataclass(frozen=True, slots=True)
class SoilLayer:
    """An isotropic linear-elastic soil material (seed Appendix II)."""

    name: str
    E_Pa: float
    poisson: float
    density_kg_m3: float
    thickness_m: float

    @property
    def shear_modulus_Pa(self) -> float:
        return self.E_Pa / (2.0 * (1.0 + self.poisson))

    @property
    def lame_lambda_Pa(self) -> float:
        nu = self.poisson
        return self.E_Pa * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))

    @property
    def constrained_modulus_Pa(self) -> float:
        """P-wave (oedometric) modulus lambda + 2 G, Pa."""
        return self.lame_lambda_Pa + 2.0 * self.shear_modulus_Pa

    @property
    def wave_speeds_m_s(self) -> tuple[float, float]:
        """(c_p, c_s), m/s."""
        rho = self.density_kg_m3
        return math.sqrt(self.constrained_modulus_Pa / rho), math.sqrt(self.shear_modulus_Pa / rho)


# Seed Appendix II, nu = 0.25 for all. The seed does not say how the layers are
# stacked; assumption: from the top, gravel layer, subgrade bed ("subgrade
# surface"), subgrade body, protection layer at the base; the graded-fill wedge
# replaces bed and body behind the abutment (5 m = 2.7 + 2.3 m, seed's heights).
# The seed's gravel densities (1.3 and 1.2 g/cm^3) are low for gravel
# (REFERENCE §2: 1.9-2.2 usual): corrected to 2.1 g/cm^3 (assumption, mid-range).
SOIL_LAYERS: tuple[SoilLayer, ...] = (
    SoilLayer("gravel_layer", 400e6, 0.25, 2100.0, 0.4),  # seed App. II (rho corrected)
    SoilLayer("subgrade_bed", 110e6, 0.25, 1800.0, 2.7),  # seed App. II "subgrade surface"
    SoilLayer("subgrade_body", 60e6, 0.25, 1700.0, 2.3),  # seed App. II "subgrade"
    SoilLayer("protection_layer", 180e6, 0.25, 2000.0, 0.4),  # seed App. II
)
TRANSITION_FILL = SoilLayer("graded_gravel_fill", 300e6, 0.25, 2100.0, 5.0)  # seed II, rho corr.
WEDGE_TOP_DEPTH_M = 0.4  # assumption: the wedge starts under the gravel layer (0.4 + 5.0 = 5.4 m)


def plane_strain_D(E_Pa: NDArray[np.float64], poisson: NDArray[np.float64]) -> NDArray[np.float64]:
    """Plane-strain elasticity matrices, shape (n, 3, 3), Pa (seed eq. 4)."""
    E = np.atleast_1d(np.asarray(E_Pa, dtype=float))
    nu = np.broadcast_to(np.asarray(poisson, dtype=float), E.shape)
    c = E / ((1.0 + nu) * (1.0 - 2.0 * nu))
    D = np.zeros(E.shape + (3, 3))
    D[:, 0, 0] = D[:, 1, 1] = c * (1.0 - nu)
    D[:, 0, 1] = D[:, 1, 0] = c * nu
    D[:, 2, 2] = c * (1.0 - 2.0 * nu) / 2.0
    return D


def rayleigh_coefficients(zeta: float, f1_Hz: float, f2_Hz: float) -> tuple[float, float]:
    """(alpha 1/s, beta s) of C = alpha M + beta K with ratio ``zeta`` at f1 and f2."""
    w1, w2 = 2.0 * math.pi * f1_Hz, 2.0 * math.pi * f2_Hz
    return 2.0 * zeta * w1 * w2 / (w1 + w2), 2.0 * zeta / (w1 + w2)


# Bounds the default damping holds over each component's band (1st mode .. 500 Hz), in girders
# and soil: lower 1 %, EN 1991-2 Table 6.6's lower limit for prestressed concrete spans
# >= 20 m and the small-strain minimum of gravels (Rollins et al. 2020, J. Geotech.
# Geoenviron. Eng. 146(9)); upper 10 %, the top of EN 1998-6 Annex B's range for concrete
# (2-7 %) with margin, and of soils at moderate strain. A fit whose ratio leaves them is
# allowed as an override (e.g. no damping for a closed form); the model records its range.
DAMPING_BOUNDS: tuple[float, float] = (0.01, 0.10)


def rayleigh_ratio(alpha: float, beta: float, f_Hz: NDArray[np.float64] | float
                   ) -> NDArray[np.float64]:
    """Damping ratio of C = alpha M + beta K at ``f_Hz``: alpha / (2 w) + beta w / 2."""
    w = 2.0 * np.pi * np.asarray(f_Hz, dtype=float)
    return alpha / (2.0 * w) + 0.5 * beta * w


def rayleigh_band(zeta: float, f1_Hz: float, f2_Hz: float, field: str
                  ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Rayleigh fitted to ``zeta`` at the band ends, and the ratio's (min, max) over the band.

    Between the ends the ratio dips to zeta 2 sqrt(f1 f2) / (f1 + f2) at sqrt(f1 f2);
    outside it rises. Raises InvalidModelError (``field``) if the band is empty.
    """
    if not f2_Hz > f1_Hz:
        raise InvalidModelError(f"line.track.{field}: the damping band's top must lie above "
                                f"its lower end ({f1_Hz:g} Hz)", field=f"line.track.{field}")
    alpha, beta = rayleigh_coefficients(zeta, f1_Hz, f2_Hz)
    low = float(rayleigh_ratio(alpha, beta, math.sqrt(f1_Hz * f2_Hz)))
    return (alpha, beta), (low, zeta)
