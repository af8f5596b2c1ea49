"""The scenario: what one simulation or mapping run is asked to do.

Frozen dataclasses mirroring the JSON contract of SPEC section 3.1 field for
field (names carry their units). The defaults reproduce the seed's reference
case: CRH380A at 350 km/h over a 5 x 32 m simply supported bridge, a 20 m
transition and 90 m of subgrade, a 256 m run (seed section 4.1).

The service validates requests with its own pydantic models (bounds, 422
messages); :func:`scenario_from_dict` is the solver's own strict reader, used
by the command line and after validation. Physical parameter defaults do
not live here: they are in :mod:`solver.materials` and :mod:`solver.vehicle`.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

from solver.errors import InvalidModelError

Direction = Literal["bridge_to_subgrade", "subgrade_to_bridge"]
AbutmentInterface = Literal["friction", "tied", "free"]
SettlementKind = Literal["none", "pier", "bending", "profile"]
IrregularityKind = Literal["none", "harmonic", "psd", "measured"]


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """A preset name, optionally with parameter overrides (full-vehicle values).

    ``params`` keys are those of :class:`solver.vehicle.VehicleParameters`
    (e.g. ``carbody_mass_kg``); with ``preset=None`` the set must be complete.
    """

    preset: str | None = "CRH380A"  # seed section 4: CRH380A
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class TrainSpec:
    cars: int = 1  # seed: one car (10 DOF, seed section 2.1.4)


@dataclass(frozen=True, slots=True)
class BridgeSpec:
    spans: int = 5  # seed section 2: 5-span simply supported bridge
    # pier spacing: the standard 32 m box girder (Chinese HSR general reference drawings
    # Tongqiao (2008) 2322A / (2016) 2322A) is 32.6 m long on a 31.5 m calculated span, with
    # a 0.1 m gap between girder ends over a pier -> piers every 32.7 m (the seed's "32 m"
    # is the nominal span); solver.materials girder_gap_m, bearing_inset_m; docs/model.md
    span_length_m: float = 32.7


@dataclass(frozen=True, slots=True)
class TransitionSpec:
    length_m: float = 20.0  # seed section 4.3: 20 m (20-40 m studied)


@dataclass(frozen=True, slots=True)
class LineSpec:
    """The line: bridge at smaller x, the abutment (pier N+1), transition, subgrade.

    ``track`` overrides named track/structure parameters of
    :data:`solver.materials.TRACK_DEFAULTS` (e.g. ``fastener_stiffness_N_m``).
    """

    bridge: BridgeSpec = field(default_factory=BridgeSpec)
    transition: TransitionSpec = field(default_factory=TransitionSpec)
    subgrade_length_m: float = 90.0  # SPEC 3.1; 163.5 m bridge + 90 m ~ the seed's 270 m model
    direction: Direction = "bridge_to_subgrade"
    track: dict[str, float] = field(default_factory=dict)
    # the abutment's back wall against the fill (docs/model.md "Abutment wall"): "friction"
    # (compression-only contact under the at-rest earth pressure, Coulomb friction; physics
    # and NAVFAC DM-7.02 / Jaky, see solver.materials), "tied" (no-slip ties, full depth) or
    # "free" (a smooth wall: normal contact only)
    abutment_interface: AbutmentInterface = "friction"


@dataclass(frozen=True, slots=True)
class SettlementSpec:
    """Foundation settlement, amplitudes positive downward (mm).

    kind ``pier``: pier ``pier`` (1..N+1, N+1 the abutment) settles by ``amplitude_mm``.
    kind ``bending``: soil surface settles linearly from 0 at the abutment to
    ``amplitude_mm`` at the end of the transition zone, and stays there beyond.
    kind ``profile``: ``piers_mm`` (N+1 values) and ``soil_points`` [[x_m, mm], ...]
    interpolated linearly along the soil surface.
    """

    kind: SettlementKind = "none"
    pier: int | None = None
    amplitude_mm: float | None = None
    piers_mm: list[float] | None = None
    soil_points: list[list[float]] | None = None


@dataclass(frozen=True, slots=True)
class IrregularitySpec:
    """Geometric rail irregularity (positive downward, mm), added to the settlement's."""

    kind: IrregularityKind = "none"
    wavelength_m: float | None = None
    amplitude_mm: float | None = None
    spectrum: str | None = None  # "china_hsr" | "german_low" | "german_high"
    seed: int | None = None
    wavelength_band_m: list[float] | None = None
    points: list[list[float]] | None = None


@dataclass(frozen=True, slots=True)
class RunSpec:
    distance_m: float = 256.0  # seed section 4.1: running mileage 256 m
    start_m: float | None = None  # front wheel start; None: default lead-in


@dataclass(frozen=True, slots=True)
class SolverSpec:
    dt_s: float = 1e-4  # REFERENCE section 8: usual choice to ~500 Hz at 350 km/h
    newmark: Literal["average_acceleration", "damped"] = "average_acceleration"
    rail_elements_per_bay: int = 1  # REFERENCE section 8: 1-2 elements per fastener bay
    soil_element_size_m: float = 0.5  # assumption; convergence shown in tests
    girder_element_length_m: float = 1.0  # assumption; convergence shown in tests
    max_dofs: int = 200_000  # resource guard
    max_steps: int = 2_000_000  # resource guard
    # interlayer pieces separated by the settlement, in the dynamic run: "removed" (each a
    # compression-only gap contact with its mapped opening, the mapping's own law; a hanging
    # track has nothing tying it down and touches down under the train: the physical choice)
    # or "kept" (default for now: the seed's treatment, bilateral springs about the hanging
    # shape). Not the default because the friction wall's open nodes close under the train
    # at a stiffness the default 1e-4 s step cannot integrate (docs/model.md "Separated
    # springs in the dynamic run")
    separated_springs: Literal["kept", "removed"] = "kept"
    # the fasteners: "linear" (default for now: the seed's, one spring whatever its tension)
    # or "clamped" (a rail pad in compression only, preloaded by the clips' clamping force,
    # beside the clips: pulled past line.track.fastener_clamp_force_N the rail lifts off its
    # pad and only the clips hold it, in the mapping and in the dynamic run; docs/model.md
    # "The fasteners' clamping limit")
    fastener_law: Literal["linear", "clamped"] = "linear"
    # a layer piece closed in the settled state, in a hanging run (separated_springs
    # "removed"): "bilateral" (default for now: a linear spring about the settled state, as
    # the seed's dynamic model) or "lift_off" (compression only, as the mapping has it: where
    # the train pulls it past its settled compression it lifts off, the debonded mortar's
    # law; 7x the run's cost or more; pier 6's hanging threshold 2.26 -> 2.38 mm).
    # docs/model.md "Closed layers under the train"
    closed_layers: Literal["bilateral", "lift_off"] = "bilateral"
    # "full": the discretisation above; "preview": a coarser one of the same model for
    # what-if (solver.fidelity; how close it comes: bench/bench_preview.py, bench/RESULTS.md)
    fidelity: Literal["full", "preview"] = "full"


@dataclass(frozen=True, slots=True)
class OutputSpec:
    time_histories: bool = True
    decimate: int = 10
    s_transform: bool = False
    rail_space_time: bool = False


@dataclass(frozen=True, slots=True)
class Scenario:
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)
    train: TrainSpec = field(default_factory=TrainSpec)
    speed_kmh: float = 350.0  # seed section 4.2: 350 km/h reference speed
    line: LineSpec = field(default_factory=LineSpec)
    settlement: SettlementSpec = field(default_factory=SettlementSpec)
    irregularity: IrregularitySpec = field(default_factory=IrregularitySpec)
    run: RunSpec = field(default_factory=RunSpec)
    solver: SolverSpec = field(default_factory=SolverSpec)
    limits: dict[str, Any] = field(default_factory=dict)
    outputs: OutputSpec = field(default_factory=OutputSpec)

    @property
    def speed_ms(self) -> float:
        return self.speed_kmh / 3.6


@dataclass(frozen=True, slots=True)
class SensitivitySpec:
    """How a search's thresholds respond to the model's uncertain inputs (solver.uncertain).

    method ``one_at_a_time``: each input at its low and its high end, the others nominal;
    ``sampled``: ``samples`` points of a Latin hypercube over the inputs' distributions,
    drawn with ``seed``. ``parameters``: catalogue names (None: every input that applies).
    """

    method: Literal["one_at_a_time", "sampled"] = "one_at_a_time"
    parameters: list[str] | None = None
    samples: int = 16  # assumption: a small default band; the seed study asks for 64
    seed: int = 0


@dataclass(frozen=True, slots=True)
class ThresholdSearchSpec:
    """A threshold search request (SPEC section 3.1)."""

    base: Scenario = field(default_factory=Scenario)
    speeds_kmh: list[float] = field(default_factory=lambda: [250.0, 300.0, 350.0])  # seed Fig. 11
    transition_lengths_m: list[float] = field(default_factory=lambda: [20.0, 30.0, 40.0])  # seed
    settlements: list[SettlementSpec] = field(default_factory=lambda: [
        SettlementSpec(kind="pier", pier=6), SettlementSpec(kind="bending")])
    standard: str = "TB10621-2014"
    limits: dict[str, Any] = field(default_factory=dict)
    tolerance_mm: float = 0.5  # SPEC 2.8
    max_amplitude_mm: float = 80.0  # SPEC 3.1
    n_realizations: int = 1
    # "predict": 0 mm and the bound, then pairs around the crossing predicted from the runs'
    # own signals; "scan": the coarse scan every 10 mm, then pairs (solver/threshold.py)
    strategy: str = "predict"
    sensitivity: SensitivitySpec | None = None  # solver/sensitivity.py


def _build(cls: type, data: Any, path: str) -> Any:
    """Build dataclass ``cls`` from a mapping, rejecting unknown fields by dotted path."""
    if not isinstance(data, dict):
        raise InvalidModelError(f"{path or 'scenario'}: expected an object", field=path or None)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise InvalidModelError(f"{where}: unknown field", field=where)
    kwargs = {k: _convert(hints[k], v, f"{path}.{k}" if path else k) for k, v in data.items()}
    return cls(**kwargs)


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return None if value is None else _convert(args[0], value, path)
    if origin is list:
        (item,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise InvalidModelError(f"{path}: expected a list", field=path)
        return [_convert(item, v, f"{path}[{i}]") for i, v in enumerate(value)]
    if origin is Literal:
        if value not in typing.get_args(tp):
            allowed = ", ".join(map(str, typing.get_args(tp)))
            raise InvalidModelError(f"{path}: must be one of {allowed}", field=path)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InvalidModelError(f"{path}: expected a number", field=path)
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InvalidModelError(f"{path}: expected an integer", field=path)
        return value
    if tp is bool and not isinstance(value, bool):
        raise InvalidModelError(f"{path}: expected true or false", field=path)
    if tp is str and not isinstance(value, str):
        raise InvalidModelError(f"{path}: expected a string", field=path)
    return value


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Strictly read a scenario JSON object; missing fields take their defaults."""
    return _build(Scenario, data, "")


def threshold_search_from_dict(data: dict[str, Any]) -> ThresholdSearchSpec:
    return _build(ThresholdSearchSpec, data, "")


def to_dict(obj: Any) -> dict[str, Any]:
    """The JSON echo of a scenario or search, with every default filled in."""
    return dataclasses.asdict(obj)
