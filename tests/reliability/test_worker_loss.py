"""A whole worker SIGKILLed mid-simulation: its job runs again elsewhere, nothing is lost.

Two solo workers serve N = 5 real simulations; twice, the worker running a job that is
under way is killed with SIGKILL (no shutdown, no requeue by Celery) and a replacement
is started. The survivors' heartbeat reaper sees the dead worker go silent and queues
its job again; every job ends ``succeeded``.
"""

from __future__ import annotations

import time

import httpx
import pytest

from tests.reliability.conftest import RUN, job_store_of, kill_tree, nodename, wait_all_end

pytestmark = pytest.mark.integration
N_JOBS, KILLS = 5, 2


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_a_killed_worker_loses_no_job(make_processes, figures, backend):
    procs = make_processes(backend)
    workers = [procs.worker(), procs.worker()]
    url = procs.api()
    procs.wait_until_ready(url)
    store = job_store_of(procs)
    urls = [url + httpx.post(f"{url}/v1/simulations", json=RUN, timeout=30).headers["Location"]
            for _ in range(N_JOBS)]
    ids = [u.rsplit("/", 1)[1] for u in urls]
    started = time.monotonic()
    killed: list[str] = []
    for _ in range(KILLS):
        def under_way() -> tuple[str, str] | None:
            for job_id in ids:
                record = store.get(job_id) or {}
                if (record.get("status") == "running" and record.get("progress", 0) >= 0.1
                        and job_id not in killed):
                    return job_id, record["worker"]
            return None

        job_id, claimant = procs.wait_for(under_way, 120, "a run under way", poll_s=0.05)
        victim = next(w for w in workers if claimant.startswith(nodename(w) + "@"))
        kill_tree(victim)
        workers.remove(victim)
        killed.append(job_id)
        workers.append(procs.worker())

    final = wait_all_end(procs, urls, 240)
    statuses = [final[u]["status"] for u in urls]
    records = [store.get(i) or {} for i in ids]
    lost = sum(s != "succeeded" for s in statuses)
    figures(f"worker_sigkill_{backend}", jobs=N_JOBS, workers_killed=KILLS, jobs_lost=lost,
            jobs_requeued=sum(int(r.get("requeued") or 0) > 0 for r in records),
            seconds=round(time.monotonic() - started, 1))
    assert lost == 0, (statuses, procs.log())
    assert all(int((store.get(i) or {}).get("requeued") or 0) >= 1 for i in killed)
    for u in urls:
        assert httpx.get(f"{u}/result", timeout=10).json()["summary"]["governing"]
