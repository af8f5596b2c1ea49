"""What a hanging run misses by keeping its closed interlayer pieces bilateral: the same
scenario run twice, as the service runs it by default (``separated_springs: "removed"``:
separated pieces touch down, closed ones stay linear springs) and with every closed,
unbonded layer piece (CA mortar, base plate on girder, soil or bed) also free to lift off
under the train (``solver.closed_layers: "lift_off"``), then each summary index side by
side, with the contacts, the largest lift-off and the wall time of both (docs/model.md,
"Closed layers under the train").

Usage: python tools/layer_lift_off.py [--amplitude-mm 2.26] [--pier 6] [--speed 350]
       [--transition-m 20] [--bond-pa 0]
"""

from __future__ import annotations

import argparse
import time

from solver.scenario import scenario_from_dict
from solver.simulate import simulate

INDICES = ("wheel_load_reduction_rate_max", "wheel_rail_force_max_kN", "wheel_rail_force_min_kN",
           "carbody_acc_max_ms2", "sperling_index", "rail_displacement_max_mm",
           "girder_displacement_max_mm", "soil_displacement_max_mm")


def both_runs(scenario: dict) -> dict[str, dict]:
    """{"bilateral": result, "lift_off": result}: a hanging scenario's run JSON under each
    ``solver.closed_layers``, each with its ``wall_s``."""
    out = {}
    for name in ("bilateral", "lift_off"):
        body = {**scenario, "solver": {**scenario.get("solver", {}), "closed_layers": name}}
        started = time.perf_counter()
        result = simulate(scenario_from_dict(body))
        out[name] = {**result, "wall_s": time.perf_counter() - started}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--amplitude-mm", type=float, default=2.26)
    ap.add_argument("--pier", type=int, default=6)
    ap.add_argument("--speed", type=float, default=350.0)
    ap.add_argument("--transition-m", type=float, default=20.0)
    ap.add_argument("--bond-pa", type=float, default=0.0)
    a = ap.parse_args()
    runs = both_runs({
        "speed_kmh": a.speed,
        "line": {"transition": {"length_m": a.transition_m},
                 "track": {"ca_mortar_bond_strength_Pa": a.bond_pa}},
        "settlement": {"kind": "pier", "pier": a.pier, "amplitude_mm": a.amplitude_mm},
        "solver": {"separated_springs": "removed"}, "outputs": {"time_histories": False}})
    print(f"pier {a.pier} at {a.amplitude_mm} mm, {a.speed} km/h, transition "
          f"{a.transition_m} m, bond {a.bond_pa:g} Pa, hanging (separated_springs 'removed')")
    print(f"{'':32s} {'closed bilateral':>17s} {'closed lift off':>16s} {'difference':>11s}")
    b, lift = runs["bilateral"], runs["lift_off"]
    for key in INDICES:
        x, y = b["summary"][key], lift["summary"][key]
        print(f"  {key:30s} {x:17.4f} {y:16.4f} {y - x:+11.4f}")
    for name, r in runs.items():
        gaps = r["meta"].get("gap_contacts") or {}
        lifted = gaps.get("pad_lift_max_m")
        print(f"  {name}: {gaps.get('gap_contacts', 0)} gap contacts, largest lift-off "
              f"{'-' if lifted is None else f'{1e3 * lifted:.4f} mm'}, verdict "
              f"{'safe' if r['summary']['safe'] else 'unsafe'} "
              f"({r['summary']['governing']}), wall {r['wall_s']:.1f} s")


if __name__ == "__main__":
    main()
