"""Typed response models of the API (SPEC 3.2): what a client generated from the OpenAPI
schema gets instead of a bare object, and the error bodies of each status.

Results keep every key the solver writes (``extra="allow"``): the models name and type
the documented fields, a newer solver's additions still come through. The routes return
the stored JSON as it is; these models describe it (``responses=`` of each route) and the
client (app/client.py) reads results with them.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class Open(BaseModel):
    """A model that keeps unknown keys and reads like the JSON it came from:
    ``result["summary"]["safe"]`` as well as ``result.summary.safe``; ``to_dict()`` gives
    the JSON back (what the service sent, nothing added)."""

    model_config = ConfigDict(extra="allow")

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json", exclude_unset=True)

    def keys(self) -> list[str]:
        return [*(k for k in type(self).model_fields if k in self.model_fields_set),
                *(self.__pydantic_extra__ or {})]

    def __getitem__(self, key: str) -> Any:
        if key in type(self).model_fields and key in self.model_fields_set:
            return getattr(self, key)
        extra = self.__pydantic_extra__ or {}
        if key in extra:
            return extra[key]
        raise KeyError(key)

    def get(self, key: str, default: Any = None) -> Any:
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key: object) -> bool:
        return key in self.keys()

    def items(self) -> list[tuple[str, Any]]:
        return [(k, self[k]) for k in self.keys()]

    def __eq__(self, other: object) -> bool:
        if isinstance(other, dict):
            return self.to_dict() == other
        return super().__eq__(other)

    __hash__ = None  # type: ignore[assignment]


class Summary(Open):
    """The verdict and the indices (solver.safety.assess)."""

    safe: bool = Field(description="every enforced limit holds")
    governing: str | None = Field(None, description="the index nearest its limit (or over it)")
    standard: str | None = Field(None, description="the standard whose limits were applied")
    wheel_load_reduction_rate_max: float | None = Field(None, description="largest ΔP/P̄")
    wheel_rail_force_max_kN: float | None = Field(None, description="largest wheel–rail force, kN")
    wheel_rail_force_min_kN: float | None = Field(None, description="smallest wheel–rail force, kN")
    static_wheel_load_kN: float | None = Field(None, description="static wheel load P̄, kN")
    carbody_acc_max_ms2: float | None = Field(None, description="largest |car-body vertical "
                                              "acceleration| in the standard's band, m/s²")
    sperling_index: float | None = Field(None, description="Sperling ride index (vertical)")
    sperling_grade: str | None = Field(None, description="the Sperling index's grade")
    rail_displacement_max_mm: float | None = Field(None, description="largest rail "
                                                   "displacement under a wheel, mm (down +)")
    girder_displacement_max_mm: float | None = Field(None, description="largest girder "
                                                     "mid-span displacement, mm")
    soil_displacement_max_mm: float | None = Field(None, description="largest soil-surface "
                                                   "displacement, mm")
    limits: dict[str, Any] = Field(default_factory=dict, description="each limit applied "
                                   "(units in the names)")
    margins: dict[str, float | None] = Field(default_factory=dict, description="limit minus "
                                             "value of each index (negative: exceeded)")
    notes: list[str] = Field(default_factory=list, description="the standard's evaluation notes")
    not_computed: dict[str, str] = Field(default_factory=dict, description="indices not "
                                         "computed, and why")


class PerWheel(Open):
    wheel: int = Field(description="wheel number, 1 the leading one")
    force_max_kN: float
    force_min_kN: float
    reduction_rate_max: float
    static_load_kN: float | None = None


class CodeCheck(Open):
    """A post-construction settlement limit of the code checked (solver.code_checks)."""

    clause: str
    quantity: str = Field(description="what is checked, its unit in the name")
    value: float | None = None
    limit: float | None = None
    ok: bool | None = None
    status: str | None = None


class ResultWarning(Open):
    """Something the verdict does not cover (solver.coverage)."""

    code: str = Field(description="run_misses_settled_zone | run_misses_transition | "
                      "preview_fidelity | track_hangs (a kept run over a settlement that "
                      "opens an interlayer gap) | fastener_beyond_clamp (the settlement pulls "
                      "a fastener harder than its clamping force)")
    message: str


class TimeHistories(Open):
    """Recorded signals, every ``outputs.decimate``-th time level."""

    t_s: list[float] = Field(description="time, s")
    x_front_m: list[float] = Field(description="leading wheel's position, m")
    wheel_rail_force_kN: list[list[float]] = Field(description="per wheel, kN")
    carbody_acc_ms2: list[float] = Field(description="car-body vertical acceleration, m/s²")
    rail_displacement_under_wheel_mm: list[list[float]] | None = Field(
        None, description="per wheel, mm (down +)")
    girder_midspan_mm: list[list[float]] | None = Field(None, description="per span, mm")


class SettlementProfile(Open):
    """Settlement-induced change along the rail (down +, compression +)."""

    x_m: list[float]
    rail_mm: list[float | None]
    slab_mm: list[float | None] | None = None
    base_plate_mm: list[float | None] | None = None
    girder_mm: list[float | None] | None = None
    fastener_force_N: list[float | None] | None = None
    separated: list[bool] | None = None


class STransform(Open):
    signal: str | None = Field(None, description="what was transformed, its unit in the name")
    t_s: list[float]
    f_hz: list[float]
    magnitude: list[list[float]] = Field(description="|S| per frequency row, the signal's unit")


class RailSpaceTime(Open):
    x_m: list[float]
    t_s: list[float]
    rail_mm: list[list[float]]


class Meta(Open):
    solver_version: str
    steps: int
    dofs: int
    wall_s: float


class SimulationResult(Open):
    """A simulation's result (SPEC 3.2)."""

    scenario: dict[str, Any] = Field(default_factory=dict,
                                     description="the request, defaults filled in")
    summary: Summary
    per_wheel: list[PerWheel] = Field(default_factory=list)
    code_checks: list[CodeCheck] = Field(default_factory=list)
    warnings: list[ResultWarning] = Field(default_factory=list)
    time_histories: TimeHistories | None = None
    settlement_profile: SettlementProfile | None = None
    s_transform: STransform | None = None
    rail_space_time: RailSpaceTime | None = None
    meta: Meta | None = None

    def arrays(self) -> dict[str, Any]:
        """The series as NumPy arrays (app.client.result_arrays: time histories by name,
        other blocks as ``block.name``)."""
        from app.client import result_arrays

        return result_arrays(self.to_dict())

    def to_dataframe(self) -> Any:
        """The time histories as a pandas DataFrame indexed by t_s, a column per series
        (``wheel_rail_force_kN_1`` ... per wheel); needs pandas (``pip install pandas``)."""
        import pandas as pd

        th = (self.to_dict().get("time_histories") or {})
        if not th:
            raise ValueError("the result has no time histories")
        columns: dict[str, Any] = {}
        for name, values in th.items():
            if name == "t_s" or not isinstance(values, list):
                continue
            if values and isinstance(values[0], list):
                columns.update({f"{name}_{i + 1}": v for i, v in enumerate(values)})
            else:
                columns[name] = values
        return pd.DataFrame(columns, index=pd.Index(th["t_s"], name="t_s"))


class MappingSummary(Open):
    rail_down_max_mm: float
    rail_up_max_mm: float
    fastener_tension_max_N: float
    fastener_compression_max_N: float
    separated_springs: int
    layer_opening_max_mm: float | None = Field(
        default=None, description="the widest interlayer gap the settlement opens, mm (the "
        "track hangs there)")
    layer_opening_x_m: float | None = Field(default=None, description="where it is, m")
    fastener_lift_max_mm: float | None = Field(
        default=None, description="solver.fastener_law 'clamped' only: the largest lift-off "
        "of the rail from a fastener's pad, mm (the clips alone hold it there)")
    fastener_lift_x_m: float | None = Field(default=None, description="where it is, m")


class MappingResult(Open):
    """Settlement -> rail deformation (SPEC 3.2 "Mapping results")."""

    summary: MappingSummary
    settlement_profile: SettlementProfile


class Evaluated(Open):
    amplitude_mm: float
    safe: bool
    indices: dict[str, float | None] = Field(default_factory=dict)


class ThresholdRow(Open):
    kind: str
    pier: int | None = None
    speed_kmh: float
    transition_length_m: float
    threshold_mm: float | None = Field(description="null: none below max_amplitude_mm (or not "
                                       "yet run)")
    governing: str | None = None
    evaluated: list[Evaluated] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)
    thresholds_by_index: dict[str, float | None] = Field(default_factory=dict)
    threshold_mean_mm: float | None = None
    threshold_p05_mm: float | None = None


class ThresholdResult(Open):
    """A threshold search's result (SPEC 3.1)."""

    rows: list[ThresholdRow]
    warnings: list[str] = Field(default_factory=list)
    standard: str | None = None
    limits: dict[str, Any] = Field(default_factory=dict)
    tolerance_mm: float | None = None
    max_amplitude_mm: float | None = None
    strategy: str | None = None
    n_realizations: int = 1
    complete: bool | None = None
    search: dict[str, Any] | None = Field(None, description="the request, defaults filled in")


class MonitoredPoint(Open):
    point: str = Field(description="the survey point: P<n> for pier n, or x=<m> for a chainage")
    law: str = Field(description="the settlement-time law chosen by AICc")
    parameters: dict[str, Any] = Field(default_factory=dict)
    final_settlement_mm: float | None = Field(None, description="null: the law has none "
                                              "(log-time keeps growing)")
    rmse_mm: float | None = None


class ForecastProfile(Open):
    date: str = Field(description="ISO date")
    profile: dict[str, Any] = Field(description="a `profile` settlement (piers_mm, soil_points)")


class ActionDate(Open):
    limit: str
    kind: str = Field(description="code | dynamic")
    date_p5: str | None = Field(None, description="early forecast (ISO date); null: not "
                                "reached within the horizon")
    date_p50: str | None = None
    date_p95: str | None = None


class MonitoringResult(Open):
    """A monitoring assessment's result: fits, forecast profiles, the limits' dates."""

    points: list[MonitoredPoint]
    forecast: list[ForecastProfile] = Field(default_factory=list)
    action_dates: list[ActionDate] = Field(default_factory=list)
    act_by: dict[str, Any] | None = Field(None, description="the earliest p5 date and its "
                                          "limit; null: no limit reached within the horizon")
    warnings: list[str] = Field(default_factory=list)


class Defaults(Open):
    """Every default a request may leave out (GET /v1/defaults)."""

    scenario: dict[str, Any] = Field(description="a simulation request with every default")
    threshold_search: dict[str, Any] = Field(description="a search's own fields (its base "
                                             "is a scenario)")
    sensitivity: dict[str, Any] = Field(description="a sensitivity study's defaults")
    standards: list[str] = Field(description="the standards a request may name")
    sperling_grades: list[dict[str, Any]] = Field(description="Sperling grades, each with its "
                                                  "upper bound (null: none)")


class Status(Open):
    """A job's status as the client reads it (worker.schemas.JobStatus, every key kept)."""

    id: str | None = None
    kind: str | None = None
    status: str | None = None
    progress: float | None = None
    error: dict[str, Any] | None = None
    created_at: float | None = None
    updated_at: float | None = None


class VehiclePreset(Open):
    source: str = Field(description="where the parameters come from")


class Example(BaseModel):
    name: str
    body: dict[str, Any] = Field(description="a ready request body")


class UncertainInput(Open):
    name: str


class Health(BaseModel):
    status: str


class Readiness(BaseModel):
    status: str
    broker: bool
    workers: int
    backend: str


# ---- errors -------------------------------------------------------------------------

class ErrorBody(BaseModel):
    detail: Any = Field(description="what went wrong (a message, or an object with one)")


class FieldError(BaseModel):
    field: str = Field(description="dotted path of the bad field (line.bridge.spans)")
    msg: str
    type: str
    loc: list[Any]
    estimate: dict[str, Any] | None = None


class ValidationErrorBody(BaseModel):
    message: str = Field(description="every bad field and its reason, joined")
    detail: list[FieldError]


ERROR_TEXT = {
    401: "a valid API key is required (Authorization: Bearer <key>)",
    404: "no such job for this key (or the result has expired)",
    409: "the job has no result yet (its status and error are given), or an Idempotency-Key "
         "was used with another body",
    413: "request body over RIDESAFE_MAX_BODY_BYTES",
    422: "bad input: each field named with its reason",
    429: "rate limit or wrong-key limit reached; see Retry-After",
    502: "the worker's task failed",
    503: "the job store, queue or call slots are unavailable or full; see Retry-After",
    504: "no worker answered in time",
    507: "the data folder's disk is full; see Retry-After",
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The ``responses=`` entries of these error statuses."""
    return {code: {"model": ValidationErrorBody if code == 422 else ErrorBody,
                   "description": ERROR_TEXT[code]} for code in codes}


V1 = (401, 422, 429, 503)  # every /v1 operation: key, bad input, limits, store down
SUBMIT = errors(*V1, 409, 413, 507)
JOB = errors(*V1, 404)
RESULT = errors(*V1, 404, 409)
CALL = errors(*V1, 413, 502, 504)
CATALOGUE = errors(*V1, 502, 504)
