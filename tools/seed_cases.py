"""The seed's section 4 studies as request bodies (one source for examples/ and the report).

Every body is a SPEC section 3.1 request as a user would post it: scenarios to
``/v1/simulations`` (or ``/v1/mappings``), searches to ``/v1/threshold-searches``.
Only what differs from the defaults is written; the defaults are the seed's
reference case (CRH380A, 350 km/h, 5 standard 32 m girders on piers every 32.7 m, 20 m
transition, 256 m run).

``python tools/seed_cases.py`` rewrites ``examples/*.json`` from this table.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

# seed Fig. 10 gives an "initial vertical irregularity" without its spectrum; assumption:
# a draw of the Chinese ballastless spectrum (REFERENCE section 4) over 2-120 m, seed 1: the
# spectrum is defined for 2-200 m; extrapolated down to 1 m its short waves drive an ~80 Hz
# wheel-track resonance on the seed's stiff fasteners that unloads the wheels on any line
IRREGULAR = {"kind": "psd", "spectrum": "china_hsr", "seed": 1, "wavelength_band_m": [2, 120]}
PICTURES = {"time_histories": True, "decimate": 10, "s_transform": True, "rail_space_time": True}


def pier6(amplitude_mm: float, **extra: Any) -> dict[str, Any]:
    """Pier 6 (the abutment of the 5-span bridge) settled by ``amplitude_mm``, 350 km/h."""
    settlement = {"kind": "pier", "pier": 6, "amplitude_mm": amplitude_mm}
    return {"speed_kmh": 350, "settlement": settlement, **extra}


def bending(amplitude_mm: float, speed_kmh: float, length_m: float, **extra: Any) -> dict[str, Any]:
    """Transition-zone bending by ``amplitude_mm`` over ``length_m`` at ``speed_kmh``."""
    return {"speed_kmh": speed_kmh, "line": {"transition": {"length_m": length_m}},
            "settlement": {"kind": "bending", "amplitude_mm": amplitude_mm}, **extra}


def abutment_with_fill(amplitude_mm: float) -> dict[str, Any]:
    """Pier 6 (the abutment) settled by ``amplitude_mm`` and the fill's surface with it.

    Assumption for the sensitivity study: besides the abutment (bearings and back wall,
    as a ``pier`` settlement moves it), the fill's own surface settles by the same amount at
    the back wall and tapers linearly to 0 at the end of the 20 m transition.
    """
    x_abutment = 163.5  # 5 spans x 32.7 m, the default line (solver.scenario.BridgeSpec)
    settlement = {"kind": "profile", "piers_mm": [0, 0, 0, 0, 0, amplitude_mm],
                  "soil_points": [[x_abutment, amplitude_mm], [x_abutment + 20.0, 0.0]]}
    return {"speed_kmh": 350, "settlement": settlement}


SCENARIOS: dict[str, dict[str, Any]] = {
    # seed 4.2 text: 1.3 mm peak dynamic rail displacement on undisturbed track at 350 km/h
    "seed_undisturbed_350kmh": {"speed_kmh": 350, "outputs": PICTURES},
    # seed Fig. 13-15, 17: pier 6 settled 20 mm, no irregularity
    "seed_fig13_pier6_20mm_350kmh": pier6(20, outputs=PICTURES),
    # seed Fig. 12: amplitude 15 / 25 mm (20 mm above)
    "seed_fig12_pier6_15mm_350kmh": pier6(15),
    "seed_fig12_pier6_25mm_350kmh": pier6(25),
    # seed Fig. 16: wheel-rail force with irregularity, with and without the 20 mm settlement
    "seed_fig16a_pier6_20mm_irregular_350kmh": pier6(20, irregularity=IRREGULAR, outputs=PICTURES),
    "seed_fig16b_no_settlement_irregular_350kmh": {"speed_kmh": 350, "irregularity": IRREGULAR,
                                                   "outputs": PICTURES},
    # seed Fig. 19a: 18 mm bending over 20 m at 250 / 300 / 350 km/h
    "seed_fig19a_bending_18mm_250kmh": bending(18, 250, 20),
    "seed_fig19a_bending_18mm_300kmh": bending(18, 300, 20),
    "seed_fig19a_bending_18mm_350kmh": bending(18, 350, 20),
    # seed Fig. 19b: 18 mm at 350 km/h over 30 / 40 m (20 m above)
    "seed_fig19b_bending_18mm_30m": bending(18, 350, 30),
    "seed_fig19b_bending_18mm_40m": bending(18, 350, 40),
    # seed Fig. 20-21: 19 mm over 20 m (bending angle 0.95 permil) at 350 km/h
    "seed_fig20_bending_19mm_350kmh": bending(19, 350, 20, outputs=PICTURES),
    # seed Fig. 22: 15 mm bending with irregularity at 350 / 250 km/h, time-frequency
    "seed_fig22a_bending_15mm_irregular_350kmh": bending(15, 350, 20, irregularity=IRREGULAR,
                                                         outputs=PICTURES),
    "seed_fig22b_bending_15mm_irregular_250kmh": bending(15, 250, 20, irregularity=IRREGULAR,
                                                         outputs=PICTURES),
    # REFERENCE section 2: literature fastener stiffness (4-6e7 N/m) instead of the seed's 3.7e8
    "seed_fastener_6e7_pier6_20mm_350kmh": pier6(
        20, line={"track": {"fastener_stiffness_N_m": 6.0e7}}),
    # pier 6 is the abutment: as a body (its back wall drags the fill) vs the fill surface too
    "seed_pier6_10mm_350kmh": pier6(10),
    "seed_pier6_28mm_350kmh": pier6(28),
    "abutment_with_fill_10mm_350kmh": abutment_with_fill(10),
    "abutment_with_fill_28mm_350kmh": abutment_with_fill(28),
    # seed section 3.2 / Table 1: mapping of 5 mm at pier 3 (POST /v1/mappings)
    "seed_mapping_pier3_5mm": {"settlement": {"kind": "pier", "pier": 3, "amplitude_mm": 5}},
}

SEARCHES: dict[str, dict[str, Any]] = {
    # seed Fig. 11: thresholds of pier 6 and bending at 250/300/350 km/h and 20/30/40 m
    "threshold_search_fig11": {
        "speeds_kmh": [250, 300, 350], "transition_lengths_m": [20, 30, 40],
        "settlements": [{"kind": "pier", "pier": 6}, {"kind": "bending"}],
        "standard": "TB10621-2014", "tolerance_mm": 0.5, "max_amplitude_mm": 80,
    },
    # the same grid under the abutment wall's other treatments (line.abutment_interface;
    # the default is "friction"): no-slip ties over the full depth, and a smooth wall
    "threshold_search_fig11_tied": {
        "base": {"line": {"abutment_interface": "tied"}},
        "speeds_kmh": [250, 300, 350], "transition_lengths_m": [20, 30, 40],
        "settlements": [{"kind": "pier", "pier": 6}, {"kind": "bending"}],
        "standard": "TB10621-2014", "tolerance_mm": 0.5, "max_amplitude_mm": 80,
    },
    "threshold_search_fig11_free": {
        "base": {"line": {"abutment_interface": "free"}},
        "speeds_kmh": [250, 300, 350], "transition_lengths_m": [20, 30, 40],
        "settlements": [{"kind": "pier", "pier": 6}, {"kind": "bending"}],
        "standard": "TB10621-2014", "tolerance_mm": 0.5, "max_amplitude_mm": 80,
    },
    # one row of Fig. 11 (seed: pier 6 at 350 km/h -> 28 mm)
    "threshold_search_pier6_350kmh": {
        "speeds_kmh": [350], "transition_lengths_m": [20],
        "settlements": [{"kind": "pier", "pier": 6}], "tolerance_mm": 0.5, "max_amplitude_mm": 80,
    },
    # pier 6 with clamped fasteners, the rail lifting off its pads (docs/model.md "The
    # fasteners' clamping limit": bound 40 mm, against the same without its base)
    "threshold_search_pier6_350kmh_clamped": {
        "base": {"solver": {"fastener_law": "clamped"}},
        "speeds_kmh": [350], "transition_lengths_m": [20],
        "settlements": [{"kind": "pier", "pier": 6}], "tolerance_mm": 0.5, "max_amplitude_mm": 40,
    },
    # pier 6 on a hanging track whose closed layers lift off under the train (docs/model.md
    # "Closed layers under the train": against the same with closed_layers "bilateral")
    "threshold_search_pier6_350kmh_hanging_lift_off": {
        "base": {"solver": {"separated_springs": "removed", "closed_layers": "lift_off"}},
        "speeds_kmh": [350], "transition_lengths_m": [20],
        "settlements": [{"kind": "pier", "pier": 6}], "tolerance_mm": 0.5, "max_amplitude_mm": 40,
    },
    # that row's sensitivity (docs/model.md): a tornado over every input that applies
    "threshold_search_sensitivity_pier6_350kmh_tornado": {
        "speeds_kmh": [350], "transition_lengths_m": [20],
        "settlements": [{"kind": "pier", "pier": 6}], "tolerance_mm": 0.5, "max_amplitude_mm": 80,
        "sensitivity": {"method": "one_at_a_time"},
    },
    # and its band: 64 Latin-hypercube samples over the same inputs
    "threshold_search_sensitivity_pier6_350kmh_sampled": {
        "speeds_kmh": [350], "transition_lengths_m": [20],
        "settlements": [{"kind": "pier", "pier": 6}], "tolerance_mm": 0.5, "max_amplitude_mm": 80,
        "sensitivity": {"method": "sampled", "samples": 64, "seed": 0},
    },
}


def write_examples(folder: Path) -> list[Path]:
    """Write every body to ``folder/<name>.json``; returns the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, body in {**SCENARIOS, **SEARCHES}.items():
        path = folder / f"{name}.json"
        path.write_text(json.dumps(body, indent=2) + "\n")
        paths.append(path)
    return paths


if __name__ == "__main__":
    for p in write_examples(Path(__file__).resolve().parent.parent / "examples"):
        print(p)
