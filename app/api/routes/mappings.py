"""/v1/mappings: settlement -> rail deformation, answered synchronously.

The static mapping is fast, so the API waits for a worker's answer (with a
timeout) instead of creating a job; the solver still runs only in workers.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, status

from app.api.deps import OwnerDep, QueueDep, SettingsDep
from app.queue import MAPPING, QueueTimeout, QueueUnavailable
from worker.schemas import ScenarioIn, scenario_payload

router = APIRouter(prefix="/mappings", tags=["mappings"])


def call_worker(queue: QueueDep, name: str, args: list[Any], timeout_s: float) -> Any:
    """A worker's answer; 503 if the queue is down, 504 if no answer came in time."""
    try:
        return queue.call(name, args, timeout_s)
    except QueueUnavailable as exc:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE,
                            "the task queue is not reachable") from exc
    except QueueTimeout as exc:
        raise HTTPException(status.HTTP_504_GATEWAY_TIMEOUT,
                            f"no worker answered within {timeout_s:g} s") from exc


@router.post("")
def create_mapping(scenario: ScenarioIn, queue: QueueDep, settings: SettingsDep,
                   _owner: OwnerDep) -> dict[str, Any]:
    """The mapping result (SPEC 3.2); a scenario the solver rejects is a 422."""
    answer = call_worker(queue, MAPPING, [scenario_payload(scenario)], settings.mapping_timeout_s)
    if "error" in answer:
        raise HTTPException(422, answer["error"])
    result: dict[str, Any] = answer["result"]
    return result
