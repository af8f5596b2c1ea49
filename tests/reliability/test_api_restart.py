"""The API process restarted: every job is still readable, with its status and result."""

from __future__ import annotations

import httpx
import pytest

from tests.reliability.conftest import TINY, wait_all_end

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_jobs_outlive_the_api_process(make_processes, figures, backend):
    procs = make_processes(backend)
    procs.worker()
    url = procs.api()
    procs.wait_until_ready(url)
    locations = [httpx.post(f"{url}/v1/simulations", json=TINY, timeout=30).headers["Location"]
                 for _ in range(3)]
    before = wait_all_end(procs, [url + loc for loc in locations], 120)
    results = {loc: httpx.get(f"{url}{loc}/result", timeout=10).json() for loc in locations}
    (api,) = [p for p in procs.running if "uvicorn" in p.args]
    procs.stop(api)
    again = procs.api()
    after = {loc: httpx.get(again + loc, timeout=10).json() for loc in locations}
    readable = sum(after[loc]["status"] == before[url + loc]["status"] == "succeeded"
                   and httpx.get(f"{again}{loc}/result", timeout=10).json() == results[loc]
                   for loc in locations)
    figures(f"api_restart_{backend}", jobs=len(locations), readable_after_restart=readable)
    assert readable == len(locations)
