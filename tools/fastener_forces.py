"""Fastener forces over a settled zone during a passage: the mapping's static change plus the
dynamic run's, at every fastener in a window of the line (docs/model.md, "Separated springs":
the fasteners' clamping limit).

The dynamic run's state is the change from the settled line (the settlement enters as a rail
profile and, hanging, as gap openings), so a fastener's force over the passage is the
mapping's static change plus ``k (g . u(t))`` of the run, ``g`` its row (rail minus slab).
Tension is negative. The self-weight state (each fastener compressed by its bay of rail,
about 0.37 kN) is not added. With ``--fastener-law clamped`` a fastener is its pad (compression
only, its spring alone here, the dashpot left out) and its clips: the pad's force over the
passage is ``k_pad max(c + g . u(t), 0)`` with ``c`` its settled compression, and the tool
also prints the largest lift-off (the pad's opening) over the passage.

Usage: python tools/fastener_forces.py --amplitude-mm 1.94 [--pier 6] [--speed 350]
       [--separated removed] [--fastener-law linear] [--bond-pa 0] [--from-m 145 --to-m 180]
       [--top 5]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from solver.assembly import build_line_model
from solver.integrate import integrate_fast
from solver.scenario import scenario_from_dict
from solver.simulate import plan_run, prepare_run, run_input
from solver.vehicle import build_train, resolve_vehicle


def fastener_forces(scenario: dict, x_from_m: float, x_to_m: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """(x (k,), static change (k,), dynamic part (n_t, k), N) of the fasteners in the window,
    and (clamped fasteners) each pad's opening over the passage (n_t, k), m (None: linear)."""
    sc = scenario_from_dict(scenario)
    setup = prepare_run(sc)
    train = build_train(resolve_vehicle(sc.vehicle), sc.train.cars)
    _, extension = plan_run(sc, train)
    line = build_line_model(sc.line, sc.solver, extension_m=extension)  # the run's line
    p = line.pieces
    at = np.flatnonzero(p.of_kind("fastener") & (p.x_m >= x_from_m) & (p.x_m <= x_to_m))
    if not at.size:
        raise SystemExit("no fastener in the window")
    rows = p.G[at]
    dofs = np.unique(rows.indices)
    run = run_input(setup.model, setup.profile, setup.geometry, sc.solver.newmark, 0,
                    gaps=setup.gaps)
    probes = np.concatenate([run.recording.probe_dofs, dofs]).astype(np.int64)
    hist = integrate_fast(replace(run, recording=replace(run.recording, probe_dofs=probes)))
    u = np.zeros((hist.probe_u.shape[0], line.K_elements.shape[0]))
    u[:, dofs] = hist.probe_u[:, probes.size - dofs.size:]
    gu = (rows @ u.T).T  # (n_t, k) the change of each row over the passage
    m = setup.mapping
    static = m.fastener_force_N[np.searchsorted(m.rail_x_m, p.x_m[at])]
    if m.pad_compression_m is None:
        return p.x_m[at], static, p.k_N_m[at] * gu, None
    # clamped: the pads ("fastener", compression only), their clips at the same positions
    clips = np.flatnonzero(p.of_kind("fastener_clip") & (p.x_m >= x_from_m) & (p.x_m <= x_to_m))
    c0 = m.pad_compression_m[at]
    pad = p.k_N_m[at] * (np.maximum(c0 + gu, 0.0) - np.maximum(c0, 0.0))
    dynamic = pad + p.k_N_m[clips] * gu
    return p.x_m[at], static, dynamic, np.maximum(-(c0 + gu), 0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--amplitude-mm", type=float, required=True)
    ap.add_argument("--pier", type=int, default=6)
    ap.add_argument("--speed", type=float, default=350.0)
    ap.add_argument("--transition-m", type=float, default=20.0)
    ap.add_argument("--separated", default="removed", choices=("kept", "removed"))
    ap.add_argument("--fastener-law", default="linear", choices=("linear", "clamped"))
    ap.add_argument("--bond-pa", type=float, default=0.0)
    ap.add_argument("--from-m", type=float, default=145.0)
    ap.add_argument("--to-m", type=float, default=180.0)
    ap.add_argument("--top", type=int, default=5)
    a = ap.parse_args()
    x, static, dynamic, lift = fastener_forces({
        "speed_kmh": a.speed,
        "line": {"transition": {"length_m": a.transition_m},
                 "track": {"ca_mortar_bond_strength_Pa": a.bond_pa}},
        "settlement": {"kind": "pier", "pier": a.pier, "amplitude_mm": a.amplitude_mm},
        "solver": {"separated_springs": a.separated, "fastener_law": a.fastener_law}},
        a.from_m, a.to_m)
    total = static[None, :] + dynamic
    print(f"pier {a.pier} at {a.amplitude_mm} mm, {a.speed} km/h, {a.separated}, "
          f"{a.fastener_law} fasteners, bond {a.bond_pa:g} Pa: the fasteners most in tension "
          "(kN; tension negative)")
    if lift is not None:
        j = int(np.argmax(lift.max(axis=0)))
        print(f"  largest lift-off over the passage: {1e3 * lift[:, j].max():.4f} mm at "
              f"x = {x[j]:.2f} m ({int(np.sum(lift.max(axis=0) > 0))} pads lift)")
    for j in np.argsort(total.min(axis=0))[:a.top]:
        print(f"  x = {x[j]:8.2f} m  static change {static[j] / 1e3:7.2f}  dynamic "
              f"{dynamic[:, j].min() / 1e3:7.2f} .. {dynamic[:, j].max() / 1e3:7.2f}  "
              f"total {total[:, j].min() / 1e3:7.2f} .. {total[:, j].max() / 1e3:7.2f}")


if __name__ == "__main__":
    main()
