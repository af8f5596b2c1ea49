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

from tests.reliability.conftest import RUN, TINY, job_store_of, kill_tree, nodename, wait_all_end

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


SEARCH = {"base": {k: v for k, v in TINY.items() if k != "settlement"},
          "speeds_kmh": [250, 300, 350], "transition_lengths_m": [20],
          "settlements": [{"kind": "pier", "pier": 3}], "tolerance_mm": 5,
          "max_amplitude_mm": 20}


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_a_killed_worker_loses_no_run_of_a_threshold_search(make_processes, figures, backend):
    procs = make_processes(backend)
    workers = [procs.worker(), procs.worker()]
    url = procs.api()
    procs.wait_until_ready(url)
    store = job_store_of(procs)
    location = httpx.post(f"{url}/v1/threshold-searches", json=SEARCH, timeout=30).headers[
        "Location"]
    job_id = location.rsplit("/", 1)[1]

    def a_run_under_way() -> tuple[int, str] | None:
        record = store.get(job_id) or {}
        done = store.units(job_id)
        for key, claimant in record.items():
            if key.startswith("run") and key.endswith("_worker") and claimant:
                if int(key[3:-7]) not in done:
                    return int(key[3:-7]), claimant
        return None

    index, claimant = procs.wait_for(a_run_under_way, 120, "a run of the search under way",
                                     poll_s=0.05)
    victim = next(w for w in workers if claimant.startswith(nodename(w) + "@"))
    kill_tree(victim)
    workers.append(procs.worker())
    (final,) = wait_all_end(procs, [url + location], 240).values()
    figures(f"search_worker_sigkill_{backend}", runs=final["runs_planned"],
            runs_done=final["runs_done"], workers_killed=1,
            runs_lost=final["runs_planned"] - final["runs_done"], status=final["status"])
    assert final["status"] == "succeeded", (final, procs.log())
    assert final["runs_done"] == final["runs_planned"] == 3
    assert (store.get(job_id) or {})[f"run{index}_worker"] != claimant  # run again elsewhere
