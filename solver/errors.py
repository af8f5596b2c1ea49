"""Errors raised by the solver.

Every error carries a stable ``code`` that reaches the API unchanged::

    SimulationError                 code "simulation_error"
    ├── InvalidModelError           code "invalid_model"      impossible or inconsistent input
    ├── SingularSystemError         code "singular_system"    a matrix could not be factorised
    ├── DivergenceError             code "diverged"           non-finite or runaway state
    ├── ConvergenceError            code "not_converged"      an iteration did not converge
    └── ResourceLimitError          code "resource_limit"     DOF, step or memory budget exceeded

``field`` (optional) names the scenario field at fault, as a dotted path
(``"settlement.pier"``), so the service can report it next to the input.
"""

from __future__ import annotations


class SimulationError(Exception):
    """Base of all solver errors; a failure of the physics, not a bug."""

    code = "simulation_error"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    def to_dict(self) -> dict[str, str | None]:
        return {"code": self.code, "message": self.message, "field": self.field}


class InvalidModelError(SimulationError, ValueError):
    code = "invalid_model"


class SingularSystemError(SimulationError):
    code = "singular_system"


class DivergenceError(SimulationError):
    code = "diverged"

    def __init__(self, message: str, *, time_s: float | None = None, step: int | None = None,
                 field: str | None = None) -> None:
        super().__init__(message, field=field)
        self.time_s = time_s
        self.step = step


class ConvergenceError(SimulationError):
    code = "not_converged"


class ResourceLimitError(SimulationError):
    code = "resource_limit"
