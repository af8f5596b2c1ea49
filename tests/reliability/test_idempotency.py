"""The same Idempotency-Key sent twice (or ten times at once) makes one job."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from tests.reliability.conftest import TINY, job_store_of

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_duplicate_submissions_with_one_key_make_one_job(make_processes, figures, backend):
    procs = make_processes(backend)  # no worker: the jobs stay queued
    url = procs.api()

    def submit(key: str, body: dict = TINY) -> httpx.Response:
        return httpx.post(f"{url}/v1/simulations", json=body, timeout=30,
                          headers={"Idempotency-Key": key})

    with ThreadPoolExecutor(10) as pool:
        answers = list(pool.map(lambda _: submit("order-7"), range(10)))
    ids = {a.json()["id"] for a in answers}
    other = submit("order-8").json()["id"]
    reused = submit("order-7", {**TINY, "speed_kmh": 250})
    active = job_store_of(procs).active_ids()
    figures(f"idempotency_{backend}", duplicates_sent=10, jobs_created=len(ids))
    assert {a.status_code for a in answers} == {202} and len(ids) == 1
    assert sorted(active) == sorted([*ids, other])
    assert reused.status_code == 409 and "Idempotency-Key" in reused.json()["detail"]
