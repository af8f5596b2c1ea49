"""What each request field means, its unit and an example: the OpenAPI schema's
descriptions (applied to the models of :mod:`worker.schemas` by :func:`document`).

One entry per field: ``(description, unit or None, example)``. The default is the
field's own (shown by the schema; a nested object's default is its fields' defaults).
Sources of the defaults are next to the fields in worker/schemas.py and
solver/scenario.py.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

Doc = tuple[str, str | None, Any]

FIELD_DOCS: dict[str, dict[str, Doc]] = {
    "VehicleIn": {
        "preset": ("Vehicle preset by name (GET /v1/presets/vehicles lists them with sources); "
                   "null for a vehicle given wholly by params.", None, "CRH380A"),
        "params": ("Vehicle parameters overriding the preset's, by name (units in the names, "
                   "e.g. carbody_mass_kg, primary_stiffness_N_m); without a preset, the full "
                   "set.", None, {"carbody_mass_kg": 36000.0}),
    },
    "TrainIn": {"cars": ("Number of cars in the train, coupled one behind the other.", None, 1)},
    "BridgeIn": {
        "spans": ("Number of simply supported spans; piers are numbered 1..spans+1 from the "
                  "bridge's far end, pier spans+1 is the abutment.", None, 5),
        "span_length_m": ("Pier spacing (girder length plus the gap between girders).", "m",
                          32.7),
    },
    "TransitionIn": {"length_m": ("Length of the transition zone (graded fill) behind the "
                                  "abutment; 0 for none.", "m", 20.0)},
    "LineIn": {
        "bridge": ("The simply supported bridge.", None, {"spans": 5, "span_length_m": 32.7}),
        "transition": ("The transition zone behind the abutment.", None, {"length_m": 20.0}),
        "subgrade_length_m": ("Length of subgrade modelled behind the abutment, transition "
                              "included.", "m", 90.0),
        "direction": ("Running direction: from the bridge onto the subgrade or back.", None,
                      "bridge_to_subgrade"),
        "track": ("Track parameters overriding the defaults, by name (units in the names, e.g. "
                  "fastener_stiffness_N_m; docs/model.md lists them with sources).", None,
                  {"fastener_stiffness_N_m": 6.0e7}),
        "abutment_interface": ("How the abutment's back wall holds the fill: friction "
                               "(Coulomb, the default), tied, or free.", None, "friction"),
    },
    "SettlementBase": {
        "kind": ("Settlement shape: none, a settled pier, the transition bending, or a "
                 "profile of every pier (and the soil).", None, "pier"),
        "pier": ("The settled pier, 1..spans+1 (spans+1 is the abutment); kind 'pier'.", None,
                 6),
        "amplitude_mm": ("Settlement amplitude, downward (kind 'pier' or 'bending'; in a "
                         "threshold search the value searched, so left out).", "mm", 10.0),
        "piers_mm": ("Settlement of each pier 1..spans+1, downward (kind 'profile').", "mm",
                     [0, 0, 0, 0, 2, 5]),
        "soil_points": ("Soil surface settlement as [x_m, mm] points behind the abutment, "
                        "increasing x, linear between them (kind 'profile').", "m, mm",
                        [[163.5, 5.0], [183.5, 0.0]]),
    },
    "IrregularityIn": {
        "kind": ("Track irregularity: none, a harmonic, a random profile from a spectrum "
                 "(psd), or measured points.", None, "psd"),
        "wavelength_m": ("Wavelength of a harmonic irregularity.", "m", 20.0),
        "amplitude_mm": ("Amplitude of a harmonic irregularity.", "mm", 1.0),
        "spectrum": ("Spectrum of a random profile.", None, "china_hsr"),
        "seed": ("Random seed of a random profile (the same seed, the same profile).", None, 1),
        "wavelength_band_m": ("[shortest, longest] wavelength of a random profile (default: "
                              "the spectrum's own band).", "m", [2.0, 100.0]),
        "points": ("Measured irregularity as [x_m, mm] points, increasing x.", "m, mm",
                   [[0.0, 0.0], [1.0, 0.3]]),
    },
    "RunIn": {
        "distance_m": ("Distance the leading wheel travels.", "m", 256.0),
        "start_m": ("Leading wheel's start position on the line's x axis (x = 0 at pier 1); "
                    "null: 10 m before the line's first end in the running direction.", "m",
                    -10.0),
    },
    "SolverIn": {
        "dt_s": ("Time step of the Newmark integration.", "s", 1e-4),
        "newmark": ("Newmark scheme: average acceleration (no numerical damping) or damped.",
                    None, "average_acceleration"),
        "rail_elements_per_bay": ("Rail beam elements per fastener bay.", None, 1),
        "soil_element_size_m": ("Size of the soil's plane-strain elements.", "m", 0.5),
        "girder_element_length_m": ("Length of the girders' beam elements.", "m", 1.0),
        "max_dofs": ("Largest model accepted, degrees of freedom (a resource guard).", None,
                     200000),
        "max_steps": ("Most time steps accepted (a resource guard).", None, 2000000),
        "separated_springs": ("Interlayer springs separated by the settlement: kept "
                              "(bilateral, about the hanging shape; the seed's treatment) or "
                              "removed (each a compression-only gap contact: the track hangs "
                              "and touches down).", None, "kept"),
        "fastener_law": ("Fasteners: linear (one spring, the seed's) or clamped (a rail pad "
                         "in compression only under the clips' clamping force: pulled past "
                         "line.track.fastener_clamp_force_N the rail lifts off its pad and the "
                         "clips alone hold it).", None, "linear"),
        "closed_layers": ("Interlayer pieces closed in the settled state, in a hanging run "
                          "(separated_springs removed): bilateral (linear springs, the "
                          "seed's dynamic model) or lift_off (compression only: they lift off "
                          "where the train pulls them past their settled compression; about "
                          "7x the run's cost).", None, "bilateral"),
        "fidelity": ("full: the discretisation above; preview: the same model on a coarser "
                     "grid (time step x6, soil element height x2, girder elements x2) for "
                     "what-if; on the seed's 19 examples its indices came within 2.4 % of "
                     "the full run's (the wheel-load reduction rate within 0.009). Not for "
                     "threshold searches, monitoring or the S-transform.", None, "full"),
    },
    "OutputIn": {
        "time_histories": ("Include the time histories in the result.", None, True),
        "decimate": ("Keep every n-th time level of the time histories.", None, 10),
        "s_transform": ("Include the S-transform of wheel 1's wheel-rail force.", None, False),
        "rail_space_time": ("Include the rail displacement over space and time.", None, False),
    },
    "ScenarioIn": {
        "vehicle": ("The vehicle: a preset and parameter overrides.", None,
                    {"preset": "CRH380A"}),
        "train": ("The train: how many cars.", None, {"cars": 1}),
        "speed_kmh": ("Running speed.", "km/h", 350.0),
        "line": ("The line: bridge, transition, subgrade and track.", None,
                 {"bridge": {"spans": 5}}),
        "settlement": ("The foundation settlement.", None,
                       {"kind": "pier", "pier": 6, "amplitude_mm": 10.0}),
        "irregularity": ("The track irregularity on top of the settlement.", None,
                         {"kind": "none"}),
        "run": ("The passage: start and distance.", None, {"distance_m": 256.0}),
        "solver": ("Discretisation and resource guards.", None, {"dt_s": 1e-4}),
        "limits": ("The standard (key 'standard') and limit or rule overrides by name "
                   "(units in the names; null: not enforced).", None,
                   {"standard": "TB10621-2014", "carbody_acc_ms2": 1.3}),
        "outputs": ("What the result includes beyond the verdict.", None,
                    {"time_histories": True}),
    },
    "SensitivityIn": {
        "method": ("Each uncertain input at its range's ends (one_at_a_time), or a Latin "
                   "hypercube sample (sampled).", None, "one_at_a_time"),
        "parameters": ("Uncertain inputs to vary, by catalogue name (GET "
                       "/v1/uncertain-inputs); null: every one that applies.", None,
                       ["fastener_stiffness"]),
        "samples": ("Sample points of the Latin hypercube (method 'sampled').", None, 16),
        "seed": ("Random seed of the Latin hypercube.", None, 0),
    },
    "ThresholdSearchIn": {
        "base": ("The scenario every run starts from (its speed, transition length and "
                 "settlement are the search's).", None, {"run": {"distance_m": 256.0}}),
        "speeds_kmh": ("Speeds searched.", "km/h", [250.0, 300.0, 350.0]),
        "transition_lengths_m": ("Transition lengths searched.", "m", [20.0, 30.0, 40.0]),
        "settlements": ("Settlement shapes searched (kind 'pier' or 'bending'; the amplitude is "
                        "what is searched).", None, [{"kind": "pier", "pier": 6}]),
        "standard": ("The standard whose limits decide safe or not.", None, "TB10621-2014"),
        "limits": ("Limit or rule overrides by name, on top of the standard's.", None,
                   {"wheel_load_reduction_rate": 0.6}),
        "tolerance_mm": ("Width to which each threshold is bracketed.", "mm", 0.5),
        "max_amplitude_mm": ("Largest settlement searched; above it a threshold is 'none "
                             "below max'.", "mm", 80.0),
        "n_realizations": ("Random irregularity realisations per row (needs base.irregularity."
                           "kind 'psd'); the row's threshold is their 5th percentile.", None, 1),
        "strategy": ("predict: forecast the crossing from the runs' own signals (about four "
                     "runs a search); scan: coarse scan then bisection.", None, "predict"),
        "sensitivity": ("How far the uncertain inputs move each threshold (null: not "
                        "studied).", None, {"method": "one_at_a_time"}),
    },
}


def describe(doc: Doc) -> str:
    text, unit, _ = doc
    return f"{text} Unit: {unit}." if unit else text


def document(model: type[BaseModel], docs: dict[str, Doc]) -> None:
    """Set each field's description, example and unit (``x-unit``) from ``docs``, and a
    nested model's default (its fields' defaults) where the field has a factory."""
    for name, info in model.model_fields.items():
        doc = docs[name]  # every field is documented: a missing one is a KeyError at import
        info.description = describe(doc)
        info.examples = [doc[2]]
        extra: dict[str, Any] = {"x-unit": doc[1]} if doc[1] else {}
        if info.default_factory is not None:
            value = info.default_factory()  # type: ignore[call-arg]
            if isinstance(value, BaseModel):
                value = value.model_dump(mode="json")
            elif isinstance(value, list):
                value = [v.model_dump(mode="json") if isinstance(v, BaseModel) else v
                         for v in value]
            extra["default"] = value
        info.json_schema_extra = extra or None
    model.model_rebuild(force=True)
