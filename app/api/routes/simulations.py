"""/v1/simulations: submit a scenario, follow it, fetch its result, cancel it."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response

from app.api import jobs
from app.api.deps import OwnerDep, QueueDep, StoreDep
from app.queue import SIMULATE
from worker.schemas import JobAccepted, JobStatus, ScenarioIn, scenario_payload

router = APIRouter(prefix="/simulations", tags=["simulations"])
KIND = "simulation"
TimeHistories = Annotated[bool, Query(description="false leaves out time_histories")]


@router.post("", status_code=202, response_model=JobAccepted)
def submit_simulation(scenario: ScenarioIn, request: Request, response: Response,
                      store: StoreDep, queue: QueueDep, owner: OwnerDep) -> JobAccepted:
    return jobs.submit(request, response, store, queue, kind=KIND, task=SIMULATE,
                       payload=scenario_payload(scenario), owner=owner)


@router.get("/{job_id}", response_model=JobStatus)
def get_simulation(job_id: str, request: Request, store: StoreDep, owner: OwnerDep) -> JobStatus:
    return jobs.status_view(request, store, jobs.owned(store, job_id, KIND, owner))


@router.get("/{job_id}/result")
def get_simulation_result(job_id: str, store: StoreDep, owner: OwnerDep,
                          include_time_histories: TimeHistories = True,
                          time_histories: TimeHistories = True) -> dict[str, Any]:
    record = jobs.owned(store, job_id, KIND, owner)
    return jobs.result(store, record, include_time_histories and time_histories)


@router.delete("/{job_id}", response_model=JobStatus)
def cancel_simulation(job_id: str, request: Request, store: StoreDep,
                      owner: OwnerDep) -> JobStatus:
    record = jobs.cancel(store, jobs.owned(store, job_id, KIND, owner))
    return jobs.status_view(request, store, record)
