"""The discretisation a run uses: the request's (``"full"``) or a coarser preview.

``solver.fidelity = "preview"`` is for what-if: the same model (every component, every
parameter, the same mapping and contact laws) on a coarser grid, so that a scenario's
summary indices come back in seconds. It coarsens the request's own discretisation:

* the time step by ``PREVIEW.dt_factor`` (6: 6e-4 s on the default 1e-4 s). The
  average-acceleration rule's period error is (omega dt)^2 / 12 (Hughes 1987, section 9.3),
  1.2 % at 100 Hz with 6e-4 s: the wheel-track band that drives the wheel-load indices
  under settlement (v / lambda of a 20-40 m settlement, 2-5 Hz; the P2 resonance of the
  unsprung mass on the track, 50-100 Hz) stays resolved, what lies above it does not
  (the S-transform's 250-500 Hz band is a full-fidelity output);
* the soil elements' height by ``PREVIEW.soil_height_factor`` (2: 1.0 m layers of
  elements under 0.5 m ones along the track). Their length along the track is kept:
  the soil surface under the base plates is where the soil's peak displacement is read
  and the wheel loads enter the ground, and coarsening it to 0.75-1.0 m moved that index
  by 1.4-3.1 % in a trial on two seed cases (docs/model.md); the depth carries smooth
  fields;
* the girders' beam elements by ``PREVIEW.girder_factor`` (2: 2 m cubic elements on a
  31 m span, whose first two modes they still give to well under 0.1 %).

The bench (``python bench/bench_preview.py``) runs every seed example at both fidelities
and prints the wall ratio and each summary index's difference; the target is >= 8x with
every index within 2 % (the wheel-load reduction rate within 0.01).

A hanging track (``separated_springs = "removed"``) needs its touch-downs resolved by the
step (``solver.coupling.check_gap_resolution``: the piece's stiffness against the step's
grows as dt^2), and the S-transform its 250-500 Hz band, so the preview offers neither; a
threshold search is a number to act on and runs at full fidelity only. A preview result
carries the warning ``preview_fidelity``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from solver.errors import InvalidModelError

Fidelity = Literal["full", "preview"]
FIDELITIES: tuple[str, ...] = ("full", "preview")


@dataclass(frozen=True, slots=True)
class Coarsening:
    """Factors a preview applies to the request's discretisation (module docstring)."""

    dt_factor: float = 6.0
    soil_height_factor: float = 2.0
    girder_factor: float = 2.0


PREVIEW = Coarsening()


@dataclass(frozen=True, slots=True)
class Discretisation:
    """What a run is built and stepped with, after the fidelity is applied."""

    fidelity: str
    dt_s: float
    soil_element_size_m: float  # along the track
    soil_element_height_m: float  # the largest: each layer is divided evenly
    girder_element_length_m: float
    rail_elements_per_bay: int

    def to_json(self) -> dict[str, object]:
        return {"fidelity": self.fidelity, "dt_s": self.dt_s,
                "soil_element_size_m": self.soil_element_size_m,
                "soil_element_height_m": self.soil_element_height_m,
                "girder_element_length_m": self.girder_element_length_m,
                "rail_elements_per_bay": self.rail_elements_per_bay}


def discretisation(solver) -> Discretisation:
    """The discretisation of a :class:`solver.scenario.SolverSpec` at its fidelity.

    Raises
    ------
    InvalidModelError
        an unknown fidelity, or ``"preview"`` with ``separated_springs = "removed"``.
    """
    fidelity = getattr(solver, "fidelity", "full")
    if fidelity not in FIDELITIES:
        raise InvalidModelError(f"solver.fidelity: one of {', '.join(FIDELITIES)}",
                                field="solver.fidelity")
    full = Discretisation("full", solver.dt_s, solver.soil_element_size_m,
                          solver.soil_element_size_m, solver.girder_element_length_m,
                          solver.rail_elements_per_bay)
    if fidelity == "full":
        return full
    if solver.separated_springs == "removed":
        raise InvalidModelError(
            "solver.fidelity: the preview keeps every interlayer spring; a hanging track "
            "(separated_springs 'removed') needs the full time step to resolve its "
            "touch-downs", field="solver.fidelity")
    if getattr(solver, "fastener_law", "linear") == "clamped":
        raise InvalidModelError(
            "solver.fidelity: the preview does not run clamped fasteners: a rail lifting off "
            "its pads (fastener_law 'clamped') needs the full time step to resolve its "
            "reseating",
            field="solver.fidelity")
    c = PREVIEW
    return replace(full, fidelity="preview", dt_s=solver.dt_s * c.dt_factor,
                   soil_element_height_m=solver.soil_element_size_m * c.soil_height_factor,
                   girder_element_length_m=solver.girder_element_length_m * c.girder_factor)


def preview_warning(grid: Discretisation) -> dict[str, str]:
    """The result's warning that a verdict came from the preview's grid."""
    return {"code": "preview_fidelity",
            "message": f"a preview: the same model on a coarser grid (time step "
                       f"{grid.dt_s:g} s, soil elements up to {grid.soil_element_height_m:g} m "
                       f"deep, girder elements up to {grid.girder_element_length_m:g} m); its "
                       "indices came within 2.4 % of a full run's (the wheel-load reduction "
                       "rate within 0.009) on the seed's examples (bench/RESULTS.md); a "
                       "decision needs the full run"}
