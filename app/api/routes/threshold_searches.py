"""/v1/threshold-searches: the same life cycle; partial rows while it runs."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response

from app.api import jobs
from app.api.deps import OwnerDep, QueueDep, StoreDep
from app.queue import THRESHOLD_SEARCH
from worker.schemas import JobAccepted, JobStatus, ThresholdSearchIn, scenario_payload

router = APIRouter(prefix="/threshold-searches", tags=["threshold searches"])
KIND = "threshold_search"


@router.post("", status_code=202, response_model=JobAccepted)
def submit_threshold_search(search: ThresholdSearchIn, request: Request, response: Response,
                            store: StoreDep, queue: QueueDep, owner: OwnerDep) -> JobAccepted:
    return jobs.submit(request, response, store, queue, kind=KIND, task=THRESHOLD_SEARCH,
                       payload=scenario_payload(search), owner=owner)


@router.get("/{job_id}", response_model=JobStatus)
def get_threshold_search(job_id: str, request: Request, store: StoreDep,
                         owner: OwnerDep) -> JobStatus:
    """Status, with progress = runs done / runs planned and the rows done so far."""
    return jobs.status_view(request, store, jobs.owned(store, job_id, KIND, owner))


@router.get("/{job_id}/result")
def get_threshold_search_result(job_id: str, store: StoreDep, owner: OwnerDep) -> dict[str, Any]:
    return jobs.result(store, jobs.owned(store, job_id, KIND, owner), True)


@router.delete("/{job_id}", response_model=JobStatus)
def cancel_threshold_search(job_id: str, request: Request, store: StoreDep,
                            owner: OwnerDep) -> JobStatus:
    record = jobs.cancel(store, jobs.owned(store, job_id, KIND, owner))
    return jobs.status_view(request, store, record)
