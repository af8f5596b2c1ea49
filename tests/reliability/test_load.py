"""200 submissions from 20 concurrent clients against a real API process on Redis db 15.

The queue limit is 50 and no worker runs, so the first 50 jobs are accepted (202) and
the rest refused with 503 and Retry-After; every accepted job is then readable and
queued (none lost), and is cancelled at the end so that nothing would run.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np
import pytest

from tests.reliability.conftest import TINY, job_store_of

pytestmark = pytest.mark.integration
CLIENTS, PER_CLIENT, QUEUE_LIMIT = 20, 10, 50


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_200_submissions_are_each_accepted_or_refused_with_retry_after(make_processes, figures,
                                                                       backend):
    procs = make_processes(backend, RIDESAFE_QUEUE_LIMIT=str(QUEUE_LIMIT))
    url = procs.api()

    def client_run(_: int) -> list[tuple[int, float, str | None, str | None]]:
        out = []
        with httpx.Client(base_url=url, timeout=60) as client:
            for _ in range(PER_CLIENT):
                t0 = time.perf_counter()
                answer = client.post("/v1/simulations", json=TINY)
                elapsed = time.perf_counter() - t0
                job = answer.json().get("id") if answer.status_code == 202 else None
                out.append((answer.status_code, elapsed, answer.headers.get("Retry-After"), job))
        return out

    with ThreadPoolExecutor(CLIENTS) as pool:
        rows = [row for rows in pool.map(client_run, range(CLIENTS)) for row in rows]
    codes = [r[0] for r in rows]
    accepted = [r[3] for r in rows if r[0] == 202]
    refused = [r for r in rows if r[0] in (429, 503)]
    latency_ms = np.array([r[1] for r in rows]) * 1e3
    with httpx.Client(base_url=url, timeout=30) as client:
        readable = sum(client.get(f"/v1/simulations/{j}").json()["status"] == "queued"
                       for j in accepted)
        active = set(job_store_of(procs).active_ids())
        for job in accepted:
            client.delete(f"/v1/simulations/{job}")
    lost = len(accepted) - readable
    figures(f"load_{backend}", submissions=len(rows), clients=CLIENTS, queue_limit=QUEUE_LIMIT,
            accepted=len(accepted), refused=len(refused), jobs_lost=lost,
            submit_p50_ms=round(float(np.percentile(latency_ms, 50)), 1),
            submit_p99_ms=round(float(np.percentile(latency_ms, 99)), 1))
    assert len(rows) == CLIENTS * PER_CLIENT
    assert set(codes) <= {202, 429, 503}
    assert len(accepted) == QUEUE_LIMIT and len(set(accepted)) == QUEUE_LIMIT
    assert all(r[2] and int(r[2]) > 0 for r in refused)
    assert lost == 0 and active == set(accepted)
